//! Engine errors as the package's exception classes (`tissue_ecs.errors`), with a Python
//! exception's traceback as text.

use std::path::Path;

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use tissue_ecs::scene::SceneError as EngineSceneError;
use tissue_ecs::sim::{LaunchError, SetupError};

/// An instance of one of the package's exception classes (`tissue_ecs.errors`).
pub(crate) fn error(
    py: Python<'_>,
    class: &str,
    message: String,
    extra: Option<Bound<'_, PyDict>>,
) -> PyErr {
    let made = (|| -> PyResult<PyErr> {
        let cls = py.import("tissue_ecs.errors")?.getattr(class)?;
        let obj = cls.call((message.clone(),), extra.as_ref())?;
        Ok(PyErr::from_value(obj))
    })();
    made.unwrap_or_else(|e| e)
}

/// A scene error as `SceneError` with the file and, for a field error, line, column and field
/// (the first of them; `errors` holds all as dicts).
pub(crate) fn scene_error(py: Python<'_>, e: &EngineSceneError) -> PyErr {
    let kw = PyDict::new(py);
    let fill = || -> PyResult<()> {
        match e {
            EngineSceneError::NotFound { file, .. }
            | EngineSceneError::Io(file, _)
            | EngineSceneError::Unstable { file, .. } => {
                kw.set_item("file", file.display().to_string())?;
            }
            EngineSceneError::Set { file, arg, .. } => {
                kw.set_item("file", file.display().to_string())?;
                kw.set_item("field", arg.split_once('=').map_or(arg.as_str(), |p| p.0))?;
            }
            EngineSceneError::Invalid { file, errors } => {
                kw.set_item("file", file.display().to_string())?;
                if let Some(first) = errors.first() {
                    kw.set_item("line", first.line)?;
                    kw.set_item("column", first.column)?;
                    kw.set_item("field", &first.field)?;
                }
                let all = PyList::empty(py);
                for f in errors {
                    let d = PyDict::new(py);
                    d.set_item("line", f.line)?;
                    d.set_item("column", f.column)?;
                    d.set_item("field", &f.field)?;
                    d.set_item("message", &f.message)?;
                    all.append(d)?;
                }
                kw.set_item("errors", all)?;
            }
        }
        Ok(())
    };
    if let Err(e) = fill() {
        return e;
    }
    error(py, "SceneError", e.to_string(), Some(kw))
}

/// A setup error under its class: a lock as `LockError`, unusable output as `OutputError`,
/// the rest as `RunError`.
pub(crate) fn setup_error(py: Python<'_>, e: &SetupError) -> PyErr {
    let class = match e {
        SetupError::Locked(_) => "LockError",
        SetupError::Output(_) => "OutputError",
        _ => "RunError",
    };
    error(py, class, e.to_string(), None)
}

/// A run that could not be launched: an unstable scene as `SceneError`, no threads as
/// `ValueError`, the rest as [`setup_error`] maps them.
pub(crate) fn launch_error(py: Python<'_>, e: &LaunchError) -> PyErr {
    match e {
        LaunchError::Scene(e) => scene_error(py, e),
        LaunchError::NoThreads | LaunchError::Threads(_) => PyValueError::new_err(e.to_string()),
        LaunchError::Setup(e) => setup_error(py, e),
    }
}

/// The text of a Python exception with its traceback.
pub(crate) fn traceback(py: Python<'_>, e: &PyErr) -> String {
    let formatted = (|| -> PyResult<String> {
        let lines: Vec<String> = py
            .import("traceback")?
            .getattr("format_exception")?
            .call1((e.get_type(py), e.value(py), e.traceback(py)))?
            .extract()?;
        Ok(lines.concat())
    })();
    formatted.unwrap_or_else(|_| e.to_string())
}

/// `RunError` unless `dir` holds a run (its manifest.json).
pub(crate) fn require_run(py: Python<'_>, dir: &Path) -> PyResult<()> {
    if dir.join("manifest.json").exists() {
        return Ok(());
    }
    let message = format!("{}: not a run directory (no manifest.json)", dir.display());
    Err(error(py, "RunError", message, None))
}
