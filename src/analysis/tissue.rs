//! Tissue-level structure of one configuration: packing (phi, phi'), shape index statistics, edge
//! tension and coordination numbers (`docs/model.md` 6). Used by `tissue-ecs analyze` on frames.

use crate::neighbour::{CellList, NeighbourList, build_verlet_list};
use crate::sim::{cell_geometry, tissue_observables};
use crate::tissue::Beads;

/// Structure of one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TissueRow {
    /// Area fraction `sum A / L^2`.
    pub phi: f64,
    /// `phi + M N pi rc_rep^2 / (8 L^2)`, with M N the number of beads.
    pub phi_prime: f64,
    /// Mean shape index.
    pub mean_shape_index: f64,
    /// Standard deviation of the shape index over cells.
    pub sigma_shape_index: f64,
    /// Mean edge tension `|l - l0|` over all bonds.
    pub mean_tension: f64,
    /// Mean coordination number.
    pub mean_z: f64,
}

/// Coordination number of every cell: the number of other cells with at least one bead pair
/// closer than `rc_adh` (minimum image).
#[must_use]
pub fn coordination(beads: &Beads, side: f64, rc_adh: f64) -> Vec<u32> {
    let mut list = NeighbourList::default();
    let mut bins = CellList::default();
    build_verlet_list(
        &mut list,
        &mut bins,
        &beads.x,
        &beads.y,
        &beads.cell,
        side,
        rc_adh,
    );
    (0..beads.cells())
        .map(|a| {
            let mut others: Vec<u32> = beads
                .layout()
                .range(a)
                .flat_map(|i| {
                    list.entries(i)
                        .map(|e| beads.cell[list.partner[e] as usize])
                })
                .collect();
            others.sort_unstable();
            others.dedup();
            others.len() as u32
        })
        .collect()
}

/// Structure of the configuration `beads` with per-cell rest lengths `l0`.
#[must_use]
pub fn tissue_row(beads: &Beads, l0: &[f64], side: f64, rc_adh: f64, rc_rep: f64) -> TissueRow {
    let geo = cell_geometry(beads, l0);
    let o = tissue_observables(&geo, beads.len(), side);
    let s: Vec<f64> = geo
        .iter()
        .map(|g| g.perimeter / g.area.abs().sqrt())
        .collect();
    let n = s.len() as f64;
    let var = s
        .iter()
        .map(|v| (v - o.mean_shape_index).powi(2))
        .sum::<f64>()
        / n;
    let z = coordination(beads, side, rc_adh);
    TissueRow {
        phi: o.area_fraction,
        phi_prime: o.area_fraction
            + beads.len() as f64 * std::f64::consts::PI * rc_rep * rc_rep / (8.0 * side * side),
        mean_shape_index: o.mean_shape_index,
        sigma_shape_index: var.sqrt(),
        mean_tension: o.mean_tension,
        mean_z: z.iter().map(|&v| f64::from(v)).sum::<f64>() / n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rings on a triangular lattice, neighbours `gap` apart at their closest: every cell has
    /// exactly six neighbours within rc_adh, and identical shape indices.
    #[test]
    fn triangular_lattice_of_rings_has_z_six() {
        let (m, radius, gap) = (60usize, 1.0, 0.15);
        let a = 2.0 * radius + gap;
        // 7 x 8 cells: 8 rows of height a sqrt(3)/2 nearly match 7 columns of width a, so a
        // square periodic box holds the lattice with rows stretched by 1%.
        let (nx, ny) = (7usize, 8usize);
        let side_x = a * nx as f64;
        let h = a * 3f64.sqrt() / 2.0;
        let side = side_x;
        let scale_y = side / (ny as f64 * h);
        let mut b = Beads {
            ring_start: vec![0],
            ..Beads::default()
        };
        for j in 0..ny {
            for i in 0..nx {
                let cx = a * (i as f64 + 0.5 * (j % 2) as f64);
                let cy = h * scale_y * j as f64;
                let id = (j * nx + i) as u32;
                for k in 0..m {
                    let phi = std::f64::consts::TAU * k as f64 / m as f64;
                    b.x.push(cx + radius * phi.cos());
                    b.y.push(cy + radius * phi.sin());
                    b.cell.push(id);
                }
                b.ring_start.push(b.x.len() as u32);
            }
        }
        // scale_y stretches rows apart by (scale_y - 1) h; keep it small enough for contact.
        assert!(scale_y >= 1.0 && (scale_y - 1.0) * h < 0.1, "{scale_y}");
        let z = coordination(&b, side, 0.28);
        assert!(z.iter().all(|&v| v == 6), "{z:?}");
        let l0 = vec![0.1; nx * ny];
        let row = tissue_row(&b, &l0, side, 0.28, 0.18);
        assert!((row.mean_z - 6.0).abs() < 1e-12);
        assert!(row.sigma_shape_index < 1e-9);
        let s = crate::geometry::regular_polygon_shape_index(m as u32);
        assert!((row.mean_shape_index - s).abs() < 1e-9);
    }
}
