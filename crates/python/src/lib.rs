//! `tissue_ecs._native`: the engine's library crate seen from Python. The Python package
//! (`python/tissue_ecs/`) wraps these classes with progress bars, polars readers and the
//! documented exception classes; nothing here runs a second engine or calls the binary.

mod errors;
mod probe;
mod runs;
mod scene;
mod simulation;
mod sweeps;

use std::path::{Path, PathBuf};

use pyo3::prelude::*;

use runs::{analyze, export_vtk, render};
use scene::Scene;
use simulation::Sim;
use sweeps::{boundary_run, sweep_plan, sweep_run, sweep_slurm, sweep_summarize};

/// The names of the shipped scenes.
#[pyfunction]
fn shipped_scenes() -> Vec<String> {
    tissue_ecs::shipped::SCENES
        .iter()
        .map(|s| s.name.to_string())
        .collect()
}

/// The status of a run directory (`running`, `interrupted`, `completed`, `failed`, or
/// `missing`).
#[pyfunction]
fn run_status(dir: PathBuf) -> String {
    tissue_ecs::manifest::RunStatus::of(Path::new(&dir))
        .as_str()
        .to_string()
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Scene>()?;
    m.add_class::<Sim>()?;
    m.add_function(wrap_pyfunction!(analyze, m)?)?;
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(export_vtk, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_plan, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_summarize, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_run, m)?)?;
    m.add_function(wrap_pyfunction!(boundary_run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_slurm, m)?)?;
    m.add_function(wrap_pyfunction!(shipped_scenes, m)?)?;
    m.add_function(wrap_pyfunction!(run_status, m)?)?;
    Ok(())
}
