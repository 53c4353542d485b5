//! What a finished run gave a search: D_eff by both estimators with their errors over cells,
//! and its CPU-hours.

use std::path::Path;

use crate::manifest::Manifest;
use crate::output;

/// What a finished run gave.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RunResult {
    /// D_eff by the ratio and its error over cells.
    pub ratio: Option<(f64, Option<f64>)>,
    /// D_eff by the paper's estimator and its error over cells.
    pub paper: Option<(f64, Option<f64>)>,
    /// The run's CPU-hours over its invocations ([`Manifest::cpu_hours`]).
    pub cpu_hours: Option<f64>,
}

/// The CPU-hours of `results` together (0.0 for none: an empty f64 sum is -0.0, which the tables
/// and messages would print as such).
pub(crate) fn total_cpu_hours<'a>(results: impl IntoIterator<Item = &'a RunResult>) -> f64 {
    results.into_iter().filter_map(|r| r.cpu_hours).sum::<f64>() + 0.0
}

/// The first non-null value of a float64 column.
fn column(batches: &[arrow_array::RecordBatch], name: &str) -> Option<f64> {
    use arrow_array::Array;
    batches.iter().find_map(|b| {
        let a = b
            .column_by_name(name)?
            .as_any()
            .downcast_ref::<arrow_array::Float64Array>()?;
        (0..a.len()).find(|&i| a.is_valid(i)).map(|i| a.value(i))
    })
}

/// The results of a completed run directory.
#[must_use]
pub fn run_result(dir: &Path) -> RunResult {
    let table = output::read_table(&dir.join("analysis").join("diffusivity")).ok();
    let pair = |v: &str, se: &str| {
        let b = table.as_deref()?;
        Some((column(b, v)?, column(b, se)))
    };
    let cpu_hours = Manifest::read(dir).ok().and_then(|m| m.cpu_hours());
    RunResult {
        ratio: pair("d_eff", "d_eff_se_cells"),
        paper: pair("d_eff_paper", "d_eff_paper_se_cells"),
        cpu_hours,
    }
}
