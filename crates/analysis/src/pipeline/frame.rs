//! The analyses of one bead frame: per-frame tables and the samples of the window histograms.

use super::{Analyzer, FrameRow, LastFrame, PipelineError, ProbeKind, Roster, S_RANGE};
use crate::contacts::{T1Event, contact_pairs, coordination_from_pairs};
use crate::distributions::Histogram;
use crate::voronoi::{bounded_voronoi, hexatic_order, periodic_voronoi};
use tissue_ecs_kernels::geometry;
use tissue_ecs_model::observe::tissue_observables;
use tissue_ecs_model::output::Columns;
use tissue_ecs_model::tissue::Beads;

impl Analyzer {
    fn write_rosettes(
        &mut self,
        step: i64,
        beads: &Beads,
        ids: &[u32],
    ) -> Result<(), PipelineError> {
        let side = self.info.side;
        let search =
            tissue_ecs_kernels::geometry::search_side(side, self.info.rigid, self.info.rc_adh);
        let found = crate::rosettes::junctions(beads, search, self.info.rc_adh);
        let count = |k: usize| found.iter().filter(|j| j.cells.len() == k).count() as i32;
        let rosettes = found.iter().filter(|j| j.is_rosette()).count() as i32;
        let largest = found.iter().map(|j| j.cells.len()).max().unwrap_or(0) as i32;
        self.tables.write(
            "rosettes",
            Columns::new()
                .i64("step", [step])
                .i32("junctions_3", [count(3)])
                .i32("junctions_4", [count(4)])
                .i32("rosettes", [rosettes])
                .i32("largest", [largest]),
        )?;
        let big: Vec<&crate::rosettes::Junction> =
            found.iter().filter(|j| j.cells.len() >= 4).collect();
        let wrap = |v: f64| {
            if self.info.rigid {
                v
            } else {
                v.rem_euclid(side)
            }
        };
        self.tables.write(
            "junctions",
            Columns::new()
                .i64("step", big.iter().map(|_| step))
                .f64("x", big.iter().map(|j| wrap(j.x)))
                .f64("y", big.iter().map(|j| wrap(j.y)))
                .i32("cells", big.iter().map(|j| j.cells.len() as i32))
                .str(
                    "members",
                    big.iter().map(|j| {
                        j.cells
                            .iter()
                            .map(|&a| ids[a as usize].to_string())
                            .collect::<Vec<_>>()
                            .join(",")
                    }),
                ),
        )?;
        Ok(())
    }

    /// The analyses of one frame whose rings `roster` names (checked), from its cell geometry.
    pub(super) fn push_frame_geometry(
        &mut self,
        step: i64,
        stage: i32,
        time: f64,
        beads: &Beads,
        roster: Roster<'_>,
        geo: &[tissue_ecs_model::observe::CellGeometry],
    ) -> Result<(), PipelineError> {
        let n = beads.cells();
        let ids = roster.ids;
        let side = self.info.side;
        let o = tissue_observables(geo, beads.len(), side);
        let s: Vec<f64> = geo
            .iter()
            .map(|g| g.perimeter / g.area.abs().sqrt())
            .collect();
        let var = s
            .iter()
            .map(|v| (v - o.mean_shape_index).powi(2))
            .sum::<f64>()
            / n as f64;
        let mut row = FrameRow {
            step,
            stage,
            time,
            phi: o.area_fraction,
            phi_prime: o.area_fraction
                + beads.len() as f64 * std::f64::consts::PI * self.info.rc_rep.powi(2)
                    / (8.0 * side * side),
            mean_s: o.mean_shape_index,
            sigma_s: var.sqrt(),
            mean_tension: o.mean_tension,
            ..FrameRow::default()
        };
        let c = self.config.clone();
        let mut z: Option<Vec<u32>> = None;
        if c.wants(ProbeKind::Contacts) {
            let search =
                tissue_ecs_kernels::geometry::search_side(side, self.info.rigid, self.info.rc_adh);
            let rings = contact_pairs(beads, search, self.info.rc_adh);
            let zz = coordination_from_pairs(&rings, n);
            row.mean_z = Some(zz.iter().map(|&v| f64::from(v)).sum::<f64>() / n as f64);
            z = Some(zz);
            // Ids ascend with the rings, so the pairs of ids stay ordered and sorted.
            let pairs: Vec<(u32, u32)> = rings
                .iter()
                .map(|&(a, b)| (ids[a as usize], ids[b as usize]))
                .collect();
            self.t1.push_present(step, &pairs, ids);
            self.tables.write(
                "contacts",
                Columns::new()
                    .i64("step", pairs.iter().map(|_| step))
                    .i32("cell_a", pairs.iter().map(|p| p.0 as i32))
                    .i32("cell_b", pairs.iter().map(|p| p.1 as i32)),
            )?;
            self.write_new_t1_events()?;
        }
        if c.wants(ProbeKind::Rosettes) {
            self.write_rosettes(step, beads, ids)?;
        }
        let mut vor = None;
        if c.wants(ProbeKind::Voronoi) || c.wants(ProbeKind::Hexatic) || c.wants(ProbeKind::Packing)
        {
            let centres: Vec<(f64, f64)> = geo.iter().map(|g| g.centre).collect();
            let cells = if self.info.rigid {
                bounded_voronoi(&centres, side)
            } else {
                periodic_voronoi(&centres, side, side)
            }
            .map_err(|e| PipelineError::Samples(format!("step {step}: Voronoi: {e}")))?;
            let mean_s = cells.iter().map(|v| v.shape_index()).sum::<f64>() / n as f64;
            for v in &cells {
                self.voronoi_s.add(v.shape_index());
                self.sides.add(f64::from(v.sides));
            }
            row.voronoi_s = Some(mean_s);
            if c.wants(ProbeKind::Hexatic) {
                let (m, g) = hexatic_order(&cells);
                row.psi6 = Some(m);
                row.psi6_global = Some(g);
            }
            vor = Some(cells);
        }
        let want_tension = c.wants(ProbeKind::Tension);
        if want_tension {
            for a in 0..n {
                let (x, y) = beads.ring(a);
                let l0 = roster.l0[a];
                geometry::bond_lengths(x, y).for_each(|l| self.stretch.add(l - l0));
            }
        }
        // Mean |l - l0| over the cell's bonds.
        let cell_tension: Vec<f64> = (0..n)
            .map(|a| geo[a].tension_sum / beads.layout().range(a).len() as f64)
            .collect();
        // Bulk cells: with walls, those with no bead within the margin of a wall; all otherwise.
        let margin = c.bulk_margin.unwrap_or(self.info.rc_rep);
        let bulk: Vec<bool> = (0..n)
            .map(|a| {
                !self.info.rigid || {
                    let (x, y) = beads.ring(a);
                    x.iter().zip(y).all(|(&x, &y)| {
                        tissue_ecs_kernels::geometry::wall_distance(x, y, side) >= margin
                    })
                }
            })
            .collect();
        let nb = bulk.iter().filter(|&&b| b).count();
        row.bulk_cells = nb as i64;
        if nb > 0 {
            let over_bulk =
                |f: &dyn Fn(usize) -> f64| (0..n).filter(|&a| bulk[a]).map(f).sum::<f64>();
            row.bulk_s = Some(over_bulk(&|a| s[a]) / nb as f64);
            row.bulk_z = z
                .as_ref()
                .map(|z| over_bulk(&|a| f64::from(z[a])) / nb as f64);
            if c.wants(ProbeKind::Packing) {
                row.bulk_phi = vor
                    .as_ref()
                    .map(|v| over_bulk(&|a| geo[a].area) / over_bulk(&|a| v[a].area));
            }
        }
        if !(c.wants(ProbeKind::Voronoi) || c.wants(ProbeKind::Hexatic)) {
            vor = None;
        }
        if c.wants(ProbeKind::Shape) {
            let h = {
                let mut h = Histogram::new(S_RANGE.0, S_RANGE.1, S_RANGE.2);
                s.iter().for_each(|&v| h.add(v));
                h
            };
            let edges = h.edges();
            self.tables.write(
                "shape_histograms",
                Columns::new()
                    .i64("step", edges.iter().map(|_| step))
                    .f64("low", edges.iter().map(|e| e.0))
                    .f64("high", edges.iter().map(|e| e.1))
                    .f64("density", h.density()),
            )?;
        }
        self.tables.write(
            "cell_structure",
            Columns::new()
                .i64("step", (0..n).map(|_| step))
                .i32("cell", ids.iter().map(|&id| id as i32))
                .f64("area", geo.iter().map(|g| g.area))
                .f64("perimeter", geo.iter().map(|g| g.perimeter))
                .f64("shape_index", s.iter().copied())
                .opt_f64(
                    "tension",
                    cell_tension.iter().map(|&t| want_tension.then_some(t)),
                )
                .opt_i32("z", (0..n).map(|a| z.as_ref().map(|z| z[a] as i32)))
                .opt_i32(
                    "voronoi_sides",
                    (0..n).map(|a| vor.as_ref().map(|v| v[a].sides as i32)),
                )
                .opt_f64(
                    "voronoi_area",
                    (0..n).map(|a| vor.as_ref().map(|v| v[a].area)),
                )
                .opt_f64(
                    "voronoi_shape_index",
                    (0..n).map(|a| vor.as_ref().map(|v| v[a].shape_index())),
                )
                .opt_f64("psi6_re", (0..n).map(|a| vor.as_ref().map(|v| v[a].psi6.0)))
                .opt_f64("psi6_im", (0..n).map(|a| vor.as_ref().map(|v| v[a].psi6.1)))
                .bool("bulk", bulk.clone()),
        )?;
        self.rows.push(row);
        if want_tension {
            self.last = Some(LastFrame {
                step,
                beads: beads.clone(),
                ids: ids.to_vec(),
                l0: roster.l0.to_vec(),
            });
        }
        Ok(())
    }

    /// Writes the T1 events found since the last call.
    fn write_new_t1_events(&mut self) -> Result<(), PipelineError> {
        let new = &self.t1.events()[self.t1_events_written..];
        if new.is_empty() {
            return Ok(());
        }
        let cols = t1_columns(new);
        self.t1_events_written += new.len();
        self.tables.write("t1_events", cols)?;
        Ok(())
    }
}

/// The `t1_events` rows of `events`.
pub(super) fn t1_columns(events: &[T1Event]) -> Columns {
    Columns::new()
        .i64("step", events.iter().map(|e| e.step))
        .i64("gain_step", events.iter().map(|e| e.gain_step))
        .i32("lost_a", events.iter().map(|e| e.lost.0 as i32))
        .i32("lost_b", events.iter().map(|e| e.lost.1 as i32))
        .i32("gained_a", events.iter().map(|e| e.gained.0 as i32))
        .i32("gained_b", events.iter().map(|e| e.gained.1 as i32))
}
