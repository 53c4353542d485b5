//! `Scene`: a scene file, a shipped scene or RON text, with `set` edits as the command line's
//! `--set`, and Python values as the RON text those edits take.

use std::path::PathBuf;

use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use tissue_ecs::params::{Severity, stability};
use tissue_ecs::scene::LoadedScene;

use crate::errors::{error, scene_error};

/// A Python value as the RON text `--set` takes: numbers, booleans, lists and tuples of them;
/// a string is RON text as it stands (`"Periodic(side: 46.0)"`, `"Paper"`).
pub(crate) fn ron_value(v: &Bound<'_, PyAny>) -> PyResult<String> {
    if v.is_instance_of::<PyBool>() {
        return Ok(if v.extract::<bool>()? {
            "true"
        } else {
            "false"
        }
        .into());
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(v.extract::<i64>()?.to_string());
    }
    if v.is_instance_of::<PyFloat>() {
        let x: f64 = v.extract()?;
        if !x.is_finite() {
            return Err(PyValueError::new_err(format!("{x} is not a finite number")));
        }
        // `{:?}` keeps a decimal point (30.0, not 30), which RON's float fields need.
        return Ok(format!("{x:?}"));
    }
    if v.is_instance_of::<PyString>() {
        return v.extract::<String>();
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<String> = v
            .try_iter()?
            .map(|x| x.and_then(|x| ron_value(&x)))
            .collect::<PyResult<_>>()?;
        return Ok(format!("[{}]", items.join(", ")));
    }
    Err(PyTypeError::new_err(format!(
        "a scene value must be a bool, int, float, str (RON text) or a list of them, not {}",
        v.get_type().name()?
    )))
}

/// A scene: a RON scene file, a shipped scene or RON text, with `set` edits applied as the
/// command line's `--set`.
#[pyclass(name = "Scene", module = "tissue_ecs._native", from_py_object)]
#[derive(Clone)]
pub(crate) struct Scene {
    /// The text before the edits.
    original: String,
    pub(crate) loaded: LoadedScene,
}

impl Scene {
    fn reload(&self, py: Python<'_>, sets: &[String]) -> PyResult<LoadedScene> {
        let mut next = LoadedScene::from_text(self.loaded.file.clone(), &self.original, sets)
            .map_err(|e| scene_error(py, &e))?;
        next.base_dir.clone_from(&self.loaded.base_dir);
        Ok(next)
    }
}

#[pymethods]
impl Scene {
    /// A shipped scene by name (`"quickstart"`), or a scene file if one of that name exists.
    #[staticmethod]
    fn load(py: Python<'_>, name: PathBuf) -> PyResult<Self> {
        let (loaded, _) = LoadedScene::load(&name, &[]).map_err(|e| scene_error(py, &e))?;
        Ok(Self {
            original: loaded.text.clone(),
            loaded,
        })
    }

    /// A scene file.
    #[staticmethod]
    fn from_file(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let loaded = LoadedScene::from_file(&path, &[]).map_err(|e| scene_error(py, &e))?;
        Ok(Self {
            original: loaded.text.clone(),
            loaded,
        })
    }

    /// RON scene text; `name` names it in messages and gives the default run directory.
    #[staticmethod]
    #[pyo3(signature = (text, name = "scene.ron"))]
    fn from_ron(py: Python<'_>, text: &str, name: &str) -> PyResult<Self> {
        let loaded =
            LoadedScene::from_text(name.into(), text, &[]).map_err(|e| scene_error(py, &e))?;
        Ok(Self {
            original: text.to_string(),
            loaded,
        })
    }

    /// Sets a scene path (`"params.k_adh_tilde"`, `"stages[1].steps"`) as `--set` does; the
    /// edited scene is validated at once.
    fn set(&mut self, py: Python<'_>, path: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut sets = self.loaded.sets.clone();
        sets.push(format!("{path}={}", ron_value(value)?));
        self.loaded = self.reload(py, &sets)?;
        Ok(())
    }

    /// The report of `tissue-ecs check`: raises `SceneError` when the explicit step is
    /// unstable, else returns the report's text.
    fn check(&self, py: Python<'_>) -> PyResult<String> {
        let report = tissue_ecs::check::report(&self.loaded);
        if report.unstable {
            let kw = PyDict::new(py);
            kw.set_item("file", self.loaded.file.display().to_string())?;
            kw.set_item("report", &report.text)?;
            return Err(error(
                py,
                "SceneError",
                format!(
                    "{}: the scene is numerically unstable (see ERROR in the report)\n{}",
                    self.loaded.file.display(),
                    report.text
                ),
                Some(kw),
            ));
        }
        Ok(report.text)
    }

    /// The warnings of the stability check, one line each.
    fn warnings(&self) -> Vec<String> {
        stability(&self.loaded.params)
            .into_iter()
            .filter(|r| r.severity == Severity::Warning)
            .map(|r| format!("{} = {:.4}: {}", r.name, r.value, r.note))
            .collect()
    }

    /// The scene's RON text after the edits.
    #[getter]
    fn text(&self) -> String {
        self.loaded.text.clone()
    }

    /// The file the scene came from (a shipped scene: its file name).
    #[getter]
    fn file(&self) -> String {
        self.loaded.file.display().to_string()
    }

    /// The `set` edits as `path=value` strings.
    #[getter]
    fn sets(&self) -> Vec<String> {
        self.loaded.sets.clone()
    }

    /// Whether the scene has a `sweep` section.
    #[getter]
    fn is_sweep(&self) -> bool {
        self.loaded.scene.sweep.is_some()
    }

    /// Total steps of its stages.
    #[getter]
    fn steps(&self) -> u64 {
        self.loaded.scene.stages.iter().map(|s| s.steps()).sum()
    }

    fn __repr__(&self) -> String {
        format!(
            "Scene({:?}, sets={:?})",
            self.loaded.file.display().to_string(),
            self.loaded.sets
        )
    }
}
