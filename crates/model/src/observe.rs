//! What is measured of a configuration (cell geometry, tissue observables) and the schemas of
//! the run's tables; the in-run writers and `analysis` both use them.

use arrow_schema::SchemaRef;
use rayon::prelude::*;

use crate::output::{Columns, Precision};
use crate::tissue::{Beads, StepState};
use tissue_ecs_kernels::geometry;

/// Per-cell geometry of the current configuration, in cell order.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CellGeometry {
    /// Centre (mean bead position), unwrapped.
    pub centre: (f64, f64),
    /// Area (shoelace).
    pub area: f64,
    /// Perimeter.
    pub perimeter: f64,
    /// Sum of `|l_i - l0|` over the ring's bonds.
    pub tension_sum: f64,
}

/// Geometry of every cell (parallel over cells, deterministic).
#[must_use]
pub fn cell_geometry(beads: &Beads, l0: &[f64]) -> Vec<CellGeometry> {
    (0..beads.cells())
        .into_par_iter()
        .map(|a| {
            let (x, y) = beads.ring(a);
            CellGeometry {
                centre: geometry::centre(x, y),
                area: geometry::area(x, y),
                perimeter: geometry::perimeter(x, y),
                tension_sum: geometry::tension_sum(x, y, l0[a]),
            }
        })
        .collect()
}

/// Tissue-level observables of one configuration.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TissueObservables {
    /// `phi = sum A / L^2`.
    pub area_fraction: f64,
    /// Mean over cells of `P / sqrt(A)`.
    pub mean_shape_index: f64,
    /// Mean over all bonds of `|l - l0|`.
    pub mean_tension: f64,
}

/// Computes [`TissueObservables`] from cell geometry.
#[must_use]
pub fn tissue_observables(geo: &[CellGeometry], bonds: usize, side: f64) -> TissueObservables {
    let n = geo.len() as f64;
    TissueObservables {
        area_fraction: geo.iter().map(|g| g.area).sum::<f64>() / (side * side),
        mean_shape_index: geo
            .iter()
            .map(|g| g.perimeter / g.area.abs().sqrt())
            .sum::<f64>()
            / n,
        mean_tension: geo.iter().map(|g| g.tension_sum).sum::<f64>() / bonds as f64,
    }
}
/// The `observables` row after the `step`, `stage` and `time` columns `at` (one row): the
/// tissue's observables `o`, the last step's largest bead move and the list builds so far.
#[must_use]
pub fn observables_columns(at: Columns, o: &TissueObservables, state: &StepState) -> Columns {
    at.f64("area_fraction", [o.area_fraction])
        .f64("mean_shape_index", [o.mean_shape_index])
        .f64("mean_tension", [o.mean_tension])
        .f64("max_bead_step", [state.last_max_step])
        .i64("list_builds", [state.list_builds as i64])
}

/// The `frames` rows after their `step`, `stage` and `time` columns `at`: every bead's cell (its id, `ids` per slot), index in its ring and position.
#[must_use]
pub fn frames_columns(at: Columns, beads: &Beads, ids: &[u32], precision: Precision) -> Columns {
    let bead = (0..beads.cells()).flat_map(|a| 0..beads.layout().range(a).len() as i32);
    let cols = at
        .i32("cell", beads.cell.iter().map(|&c| ids[c as usize] as i32))
        .i32("bead", bead);
    match precision {
        Precision::F64 => cols
            .f64("x", beads.x.iter().copied())
            .f64("y", beads.y.iter().copied()),
        Precision::F32 => cols
            .f32("x", beads.x.iter().map(|&v| v as f32))
            .f32("y", beads.y.iter().map(|&v| v as f32)),
    }
}

/// The `cells` rows after their `step`, `stage` and `time` columns `at`: every cell's id (`ids` per slot), centre, polarity angle `theta`, area,
/// perimeter and shape index.
#[must_use]
pub fn cells_columns(at: Columns, geo: &[CellGeometry], theta: &[f64], ids: &[u32]) -> Columns {
    at.i32("cell", ids.iter().map(|&c| c as i32))
        .f64("x", geo.iter().map(|g| g.centre.0))
        .f64("y", geo.iter().map(|g| g.centre.1))
        .f64("polarity", theta.iter().copied())
        .f64("area", geo.iter().map(|g| g.area))
        .f64("perimeter", geo.iter().map(|g| g.perimeter))
        .f64(
            "shape_index",
            geo.iter().map(|g| g.perimeter / g.area.abs().sqrt()),
        )
}

/// The schemas of the built-in per-step tables, to register them before their first rows.
#[must_use]
pub fn builtin_schemas(precision: Precision) -> [(&'static str, SchemaRef); 3] {
    let at = |rows| Columns::at(0, 0, 0.0, rows);
    let o = TissueObservables::default();
    [
        (
            "observables",
            observables_columns(at(1), &o, &StepState::default()).schema(),
        ),
        (
            "frames",
            frames_columns(at(0), &Beads::default(), &[], precision).schema(),
        ),
        ("cells", cells_columns(at(0), &[], &[], &[]).schema()),
    ]
}
