//! What Python does with a run directory after (or without) a run: analyse it, draw it, export
//! it for ParaView.

use std::path::PathBuf;

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use tissue_ecs::analysis::pipeline::{PhaseRule, ProbeKind};

use crate::errors::{error, require_run};

/// `tissue-ecs analyze` on a run directory; returns the summary's text. Settings left `None`
/// are the scene's (`Reanalysis`).
#[pyfunction]
#[pyo3(signature = (dir, out = None, start = None, end = None, probes = None, fluid_threshold = None, phase_rule = None, displacement_lag = None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn analyze(
    py: Python<'_>,
    dir: PathBuf,
    out: Option<PathBuf>,
    start: Option<i64>,
    end: Option<i64>,
    probes: Option<Vec<String>>,
    fluid_threshold: Option<f64>,
    phase_rule: Option<&str>,
    displacement_lag: Option<i64>,
) -> PyResult<String> {
    require_run(py, &dir)?;
    let phase_rule = match phase_rule {
        None => None,
        Some("paper") => Some(PhaseRule::Paper),
        Some("ratio") => Some(PhaseRule::Ratio),
        Some("slope") => Some(PhaseRule::Slope),
        Some(other) => {
            return Err(PyValueError::new_err(format!(
                "phase_rule {other:?}: expected \"paper\", \"ratio\" or \"slope\""
            )));
        }
    };
    let mut kinds = Vec::new();
    for p in probes.unwrap_or_default() {
        let k = <ProbeKind as clap::ValueEnum>::from_str(&p, true)
            .map_err(|e| PyValueError::new_err(format!("probe {p:?}: {e}")))?;
        kinds.push(k);
    }
    let config = tissue_ecs::analysis::run::Reanalysis {
        from: start,
        to: end,
        probes: kinds,
        fluid_threshold,
        phase_rule,
        t1_persist: None,
        displacement_lag,
    }
    .config(&dir)
    .map_err(|e| error(py, "RunError", e.to_string(), None))?;
    let summary = py
        .detach(|| tissue_ecs::analysis::run::analyze(&dir, config, out))
        .map_err(|e| error(py, "RunError", e.to_string(), None))?;
    Ok(summary.to_string())
}

/// `tissue-ecs render`: draws one frame of a run as a PNG at `out` (default as the CLI's) and
/// returns its path and the step drawn.
#[pyfunction]
#[pyo3(signature = (dir, out = None, step = None, color = "shape", size = 900, trajectories = false, arrows = false, start = None, rosettes = false))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn render(
    py: Python<'_>,
    dir: PathBuf,
    out: Option<PathBuf>,
    step: Option<i64>,
    color: &str,
    size: u32,
    trajectories: bool,
    arrows: bool,
    start: Option<i64>,
    rosettes: bool,
) -> PyResult<(String, i64)> {
    use tissue_ecs::render::{ColorBy, RenderOptions};
    require_run(py, &dir)?;
    let color = <ColorBy as clap::ValueEnum>::from_str(color, true).map_err(|_| {
        PyValueError::new_err(format!(
            "color {color:?}: expected tension, shape, mobility, z or none"
        ))
    })?;
    let opts = RenderOptions {
        step,
        color,
        size,
        trajectories,
        arrows,
        from: start,
        rosettes,
    };
    let out = out.unwrap_or_else(|| tissue_ecs::render::default_output(&dir, step, color));
    let drawn = py
        .detach(|| tissue_ecs::render::render(&dir, &opts, &out))
        .map_err(|e| error(py, "RunError", e.to_string(), None))?;
    Ok((out.display().to_string(), drawn))
}

/// `tissue-ecs export DIR --vtk OUT`: the run's frames as VTK XML PolyData and `.pvd` time
/// series; returns (frames, first step, last step, status when not completed).
#[pyfunction]
#[pyo3(signature = (dir, out, start = None, to = None, every = 1, images = false))]
pub(crate) fn export_vtk(
    py: Python<'_>,
    dir: PathBuf,
    out: PathBuf,
    start: Option<i64>,
    to: Option<i64>,
    every: usize,
    images: bool,
) -> PyResult<(usize, i64, i64, Option<String>)> {
    require_run(py, &dir)?;
    if every == 0 {
        return Err(PyValueError::new_err("every must be at least 1"));
    }
    let opts = tissue_ecs::export::VtkOptions {
        from: start,
        to,
        every,
        images,
    };
    let r = py
        .detach(|| tissue_ecs::export::export_vtk(&dir, &opts, &out, &mut |_| {}))
        .map_err(|e| error(py, "RunError", e.to_string(), None))?;
    Ok((
        r.frames,
        r.steps.0,
        r.steps.1,
        r.unfinished.map(|s| s.as_str().to_string()),
    ))
}
