//! The per-cell and per-bond values a picture colours by, and the centre samples they need.

use std::path::Path;

use tissue_ecs_analysis::contacts::{contact_pairs, coordination_from_pairs};
use tissue_ecs_analysis::pipeline::RunInfo;
use tissue_ecs_analysis::run::{AnalyzeError, Lineage, for_each_cells_sample};
use tissue_ecs_model::tissue::Beads;

use super::{ColorBy, RenderOptions};

/// The centre samples the picture needs, keyed by cell id as the analysis keys them (a growing
/// tissue's cells come and go).
pub(super) type Track = tissue_ecs_analysis::pipeline::track::Track;

/// The samples of a [`Track`] up to a frame.
#[derive(Clone, Copy)]
pub(super) struct TrackView<'a> {
    rows: &'a [Vec<(f64, f64)>],
    track: &'a Track,
}

/// The samples up to and including `step`.
pub(super) fn up_to(track: &Track, step: i64) -> TrackView<'_> {
    TrackView {
        rows: &track.rows[..track.steps.partition_point(|&s| s <= step)],
        track,
    }
}

impl TrackView<'_> {
    pub(super) fn len(&self) -> usize {
        self.rows.len()
    }

    /// The centres of cell `id` where it is present, in sample order.
    pub(super) fn path(&self, id: i32) -> impl Iterator<Item = (f64, f64)> + '_ {
        let k = self.track.column_of(id as u32);
        self.rows.iter().filter_map(move |r| {
            k.and_then(|k| r.get(k).copied())
                .filter(|&p| tissue_ecs_analysis::msd::present(p))
        })
    }
}

/// Per-cell values with the quantity's name.
type PerCell = (Vec<f64>, &'static str);

/// One frame to draw.
pub(super) struct Frame<'a> {
    pub(super) step: i64,
    pub(super) time: f64,
    pub(super) beads: &'a Beads,
    /// The cell id of each ring.
    pub(super) ids: &'a [i32],
}

pub(super) fn needs_track(opts: &RenderOptions) -> bool {
    opts.trajectories || opts.arrows || opts.color == ColorBy::Mobility
}

/// The centre samples from `opts.from` to `to` when the picture needs them (mobility,
/// trajectories, arrows).
pub(super) fn read_track(
    dir: &Path,
    opts: &RenderOptions,
    to: Option<i64>,
) -> Result<Track, AnalyzeError> {
    let mut track = Track::default();
    if needs_track(opts) {
        for_each_cells_sample(dir, opts.from, to, |s, ids, c, _, _| {
            track.push(s, ids, &c);
            Ok(())
        })?;
    }
    Ok(track)
}

/// The colouring's values of a frame: per cell (with the quantity's name; NaN where the
/// lineage is not known) or per bond.
pub(super) fn values(
    info: &RunInfo,
    lineage: Option<&Lineage>,
    frame: &Frame<'_>,
    track: TrackView<'_>,
    color: ColorBy,
) -> (Option<PerCell>, Option<Vec<f64>>) {
    let (beads, ids) = (frame.beads, frame.ids);
    let n = beads.cells();
    let rings = || (0..n).map(|a| (a, beads.ring(a)));
    let root = |a: usize| lineage.map_or(Some(ids[a]), |l| l.root(ids[a]));
    // A cell's rest length is its first ancestor's (daughters inherit their mother's).
    let fallback = info.l0.first().copied().unwrap_or(0.0);
    let l0 = |a: usize| {
        root(a)
            .and_then(|r| info.l0.get(r as usize).copied())
            .unwrap_or(fallback)
    };
    let per_cell: Option<PerCell> = match color {
        ColorBy::Shape => {
            let shape = rings().map(|(_, (x, y))| tissue_ecs_kernels::geometry::shape_index(x, y));
            Some((shape.collect(), "shape index"))
        }
        ColorBy::Z => {
            let search =
                tissue_ecs_kernels::geometry::search_side(info.side, info.rigid, info.rc_adh);
            let z = coordination_from_pairs(&contact_pairs(beads, search, info.rc_adh), n);
            Some((z.iter().map(|&z| f64::from(z)).collect(), "Z"))
        }
        ColorBy::Mobility => {
            // Each cell's path over the samples it lived in, over the sum of every cell's.
            let path = tissue_ecs_analysis::msd::path_lengths(track.rows);
            let total: f64 = path.iter().sum::<f64>().max(1e-300);
            let of = |a: usize| {
                let k = track.track.column_of(ids[a] as u32);
                k.and_then(|k| path.get(k)).map_or(0.0, |p| p / total)
            };
            Some(((0..n).map(of).collect(), "mobility"))
        }
        ColorBy::Lineage => {
            let roots = (0..n).map(|a| root(a).map_or(f64::NAN, f64::from));
            Some((roots.collect(), "lineage"))
        }
        ColorBy::Generation => {
            let generation = |a: usize| {
                let known = lineage.and_then(|l| l.generation(ids[a]));
                known.map_or(f64::NAN, f64::from)
            };
            Some(((0..n).map(generation).collect(), "generation"))
        }
        ColorBy::Tension | ColorBy::None => None,
    };
    let bond_tension = (color == ColorBy::Tension).then(|| {
        let bonds = rings().flat_map(|(a, (x, y))| {
            let l0 = l0(a);
            tissue_ecs_kernels::geometry::bond_lengths(x, y).map(move |l| (l - l0).abs())
        });
        bonds.collect()
    });
    (per_cell, bond_tension)
}

/// The range of the colouring's values in a frame (`None` without a colouring).
pub(super) fn value_range(
    per_cell: Option<&(Vec<f64>, &str)>,
    bonds: Option<&Vec<f64>>,
) -> Option<(f64, f64)> {
    let values: Option<&[f64]> = per_cell
        .map(|v| v.0.as_slice())
        .or(bonds.map(Vec::as_slice));
    values.map(|v| {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    })
}
