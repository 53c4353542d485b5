//! What is measured of a configuration (cell geometry, tissue observables) and the schemas of
//! the run's tables; the in-run writers and `analysis` both use them.

use arrow_schema::{DataType, Field, SchemaRef};
use rayon::prelude::*;

use crate::geometry;
use crate::output;
use crate::output::Precision;
use crate::tissue::Beads;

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
#[derive(Clone, Copy, Debug, PartialEq)]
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
/// Schema of the `observables` table.
#[must_use]
pub fn observables_schema() -> SchemaRef {
    output::schema(vec![
        Field::new("step", DataType::Int64, false),
        Field::new("stage", DataType::Int32, false),
        Field::new("time", DataType::Float64, false),
        Field::new("area_fraction", DataType::Float64, false),
        Field::new("mean_shape_index", DataType::Float64, false),
        Field::new("mean_tension", DataType::Float64, false),
        Field::new("max_bead_step", DataType::Float64, false),
        Field::new("list_builds", DataType::Int64, false),
    ])
}

/// Schema of the `frames` table.
#[must_use]
pub fn frames_schema(precision: Precision) -> SchemaRef {
    let float = match precision {
        Precision::F64 => DataType::Float64,
        Precision::F32 => DataType::Float32,
    };
    output::schema(vec![
        Field::new("step", DataType::Int64, false),
        Field::new("stage", DataType::Int32, false),
        Field::new("time", DataType::Float64, false),
        Field::new("cell", DataType::Int32, false),
        Field::new("bead", DataType::Int32, false),
        Field::new("x", float.clone(), false),
        Field::new("y", float, false),
    ])
}

/// Schema of the `cells` table.
#[must_use]
pub fn cells_schema() -> SchemaRef {
    output::schema(vec![
        Field::new("step", DataType::Int64, false),
        Field::new("stage", DataType::Int32, false),
        Field::new("time", DataType::Float64, false),
        Field::new("cell", DataType::Int32, false),
        Field::new("x", DataType::Float64, false),
        Field::new("y", DataType::Float64, false),
        Field::new("polarity", DataType::Float64, false),
        Field::new("area", DataType::Float64, false),
        Field::new("perimeter", DataType::Float64, false),
        Field::new("shape_index", DataType::Float64, false),
    ])
}
