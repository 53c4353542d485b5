//! `tissue_ecs._native`: the engine's library crate seen from Python. The Python package
//! (`python/tissue_ecs/`) wraps these classes with progress bars, polars readers and the
//! documented exception classes; nothing here runs a second engine or calls the binary.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyByteArray, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use bevy_ecs::prelude::{Query, Res, ResMut};
use tissue_ecs::analysis::pipeline::{PhaseRule, ProbeKind};
use tissue_ecs::output::{Columns, Tables};
use tissue_ecs::params::{Severity, stability};
use tissue_ecs::scene::{LoadedScene, SceneError as EngineSceneError};
use tissue_ecs::schedule::StepSet;
use tissue_ecs::sim::{
    Existing, OpenOptions, Progress, RunMeta, RunReport, SetupError, Simulation, Status,
};
use tissue_ecs::tissue::{Beads, Clock, Fault, Health, Now, Polarity, Slot, StepParams};
use tissue_ecs::trigger::Trigger;

/// An instance of one of the package's exception classes (`tissue_ecs.errors`).
fn error(py: Python<'_>, class: &str, message: String, extra: Option<Bound<'_, PyDict>>) -> PyErr {
    let made = (|| -> PyResult<PyErr> {
        let cls = py.import("tissue_ecs.errors")?.getattr(class)?;
        let obj = cls.call((message.clone(),), extra.as_ref())?;
        Ok(PyErr::from_value(obj))
    })();
    made.unwrap_or_else(|e| e)
}

/// A scene error as `SceneError` with the file and, for a field error, line, column and field
/// (the first of them; `errors` holds all as dicts).
fn scene_error(py: Python<'_>, e: &EngineSceneError) -> PyErr {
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
fn setup_error(py: Python<'_>, e: &SetupError) -> PyErr {
    let class = match e {
        SetupError::Locked(_) => "LockError",
        SetupError::Output(_) => "OutputError",
        _ => "RunError",
    };
    error(py, class, e.to_string(), None)
}

/// A Python value as the RON text `--set` takes: numbers, booleans, lists and tuples of them;
/// a string is RON text as it stands (`"Periodic(side: 46.0)"`, `"Paper"`).
fn ron_value(v: &Bound<'_, PyAny>) -> PyResult<String> {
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
struct Scene {
    /// The text before the edits.
    original: String,
    loaded: LoadedScene,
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

/// A read-only numpy view of engine memory (`numpy.asarray(view)`), through numpy's array
/// interface: no copy. It is valid only while the probe that received it runs.
#[pyclass(module = "tissue_ecs._native", frozen)]
struct ArrayView {
    ptr: usize,
    len: usize,
}

#[pymethods]
impl ArrayView {
    #[getter]
    fn __array_interface__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("shape", (self.len,))?;
        d.set_item("typestr", "<f8")?;
        d.set_item("data", (self.ptr, true))?;
        d.set_item("version", 3)?;
        Ok(d)
    }
}

/// The rows a Python probe returned (`tissue_ecs._probe.rows`: a dict of equal-length lists
/// of int, float, str or bool) as table columns after `step`, `stage` and `time`.
fn probe_columns(now: &Now<'_>, rows: &Bound<'_, PyDict>) -> PyResult<Columns> {
    let n = rows.values().iter().next().map_or(Ok(0), |v| v.len())?;
    let mut cols = now.columns(n);
    for (k, v) in rows.iter() {
        let name: String = k.extract()?;
        let list = v.cast::<PyList>()?;
        if list.len() != n {
            return Err(PyValueError::new_err(format!(
                "column `{name}` has {} rows, the first column {n}",
                list.len()
            )));
        }
        let all = |f: &dyn Fn(&Bound<'_, PyAny>) -> bool| list.iter().all(|x| f(&x));
        cols = if all(&|x| x.is_instance_of::<PyBool>()) {
            cols.i64(
                &name,
                list.iter()
                    .map(|x| i64::from(x.extract::<bool>().unwrap_or(false))),
            )
        } else if all(&|x| x.is_instance_of::<PyInt>() && !x.is_instance_of::<PyBool>()) {
            let v: Vec<i64> = list.extract()?;
            cols.i64(&name, v)
        } else if all(&|x| {
            x.is_instance_of::<PyFloat>() || x.is_instance_of::<PyInt>() || x.is_none()
        }) {
            let v: Vec<Option<f64>> = list.extract()?;
            cols.opt_f64(&name, v)
        } else if all(&|x| x.is_instance_of::<PyString>()) {
            let v: Vec<String> = list.extract()?;
            cols.str(&name, v)
        } else {
            return Err(PyTypeError::new_err(format!(
                "column `{name}` mixes types or holds something other than int, float, str or bool"
            )));
        };
    }
    Ok(cols)
}

/// The cells' polarity angles in slot order (the beads' order) as little-endian f64 bytes (the query's order is
/// the ECS's, not the cells').
fn polarity_bytes<'a>(cells: impl Iterator<Item = (&'a Slot, &'a Polarity)>) -> Vec<u8> {
    let mut theta: Vec<(u32, f64)> = cells.map(|(c, p)| (c.0, p.theta)).collect();
    theta.sort_by_key(|c| c.0);
    theta.iter().flat_map(|c| c.1.to_le_bytes()).collect()
}

/// The text of a Python exception with its traceback.
fn traceback(py: Python<'_>, e: &PyErr) -> String {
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
fn require_run(py: Python<'_>, dir: &Path) -> PyResult<()> {
    if dir.join("manifest.json").exists() {
        return Ok(());
    }
    let message = format!("{}: not a run directory (no manifest.json)", dir.display());
    Err(error(py, "RunError", message, None))
}

/// The fields of a run report a Python caller uses.
fn report_dict<'py>(py: Python<'py>, r: &RunReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item(
        "status",
        match r.status {
            Status::Completed => "completed",
            Status::Interrupted => "interrupted",
            Status::Failed => "failed",
        },
    )?;
    d.set_item("steps", r.steps)?;
    d.set_item("final_step", r.final_step)?;
    d.set_item("wall_seconds", r.wall.as_secs_f64())?;
    d.set_item("bead_steps_per_second", r.bead_steps_per_second())?;
    d.set_item("fault", r.fault.as_ref().map(ToString::to_string))?;
    d.set_item("timing", r.timing_table())?;
    d.set_item(
        "analysis",
        match &r.analysis {
            Some(Ok(s)) => Some(s.to_string()),
            Some(Err(e)) => Some(format!("not completed: {e}")),
            None => None,
        },
    )?;
    Ok(d)
}

fn pool(threads: Option<usize>) -> PyResult<(rayon::ThreadPool, usize)> {
    let all = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let threads = threads.unwrap_or(all);
    if threads == 0 {
        return Err(PyValueError::new_err("threads must be at least 1"));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| PyValueError::new_err(format!("cannot start the worker threads: {e}")))?;
    Ok((pool, threads))
}

/// A run of one scene, stepped from Python; see `tissue_ecs.Simulation`.
#[pyclass(name = "Simulation", module = "tissue_ecs._native", unsendable)]
struct Sim {
    sim: Option<Simulation>,
    pool: rayon::ThreadPool,
    threads: usize,
    out: Option<PathBuf>,
    stop: Arc<AtomicBool>,
    report: Option<Py<PyDict>>,
    /// Nanoseconds spent in this object's probes (call, views, rows), shared with their systems.
    probe_nanos: Arc<AtomicU64>,
}

/// The error of a method called after `close`.
fn closed() -> PyErr {
    PyValueError::new_err("the simulation is closed")
}

impl Sim {
    fn wrap(
        py: Python<'_>,
        mut sim: Simulation,
        pool: rayon::ThreadPool,
        threads: usize,
        out: Option<PathBuf>,
    ) -> PyResult<Self> {
        let argv: Vec<String> = py
            .import("sys")?
            .getattr("argv")?
            .extract()
            .unwrap_or_default();
        let mut command_line = vec!["python".to_string()];
        command_line.extend(argv);
        sim.set_meta(RunMeta {
            command_line,
            threads,
        });
        let stop = Arc::new(AtomicBool::new(false));
        sim.set_stop_flag(Arc::clone(&stop));
        Ok(Self {
            sim: Some(sim),
            pool,
            threads,
            out,
            stop,
            probe_nanos: Arc::new(AtomicU64::new(0)),
            report: None,
        })
    }

    fn sim(&self) -> PyResult<&Simulation> {
        self.sim.as_ref().ok_or_else(closed)
    }
}

#[pymethods]
impl Sim {
    /// Opens a new run of `scene` writing to `out` (a directory; `None` writes nothing).
    #[new]
    #[pyo3(signature = (scene, out = None, threads = None, overwrite = false, break_lock = false))]
    fn new(
        py: Python<'_>,
        scene: &Scene,
        out: Option<PathBuf>,
        threads: Option<usize>,
        overwrite: bool,
        break_lock: bool,
    ) -> PyResult<Self> {
        let loaded = &scene.loaded;
        if loaded.scene.sweep.is_some() {
            return Err(error(
                py,
                "SceneError",
                format!(
                    "{}: the scene is a sweep; run it with tissue_ecs.sweep()",
                    loaded.file.display()
                ),
                None,
            ));
        }
        if let Err(e) = loaded.refuse_unstable() {
            return Err(scene_error(py, &e));
        }
        let (pool, threads) = pool(threads)?;
        let options = OpenOptions {
            existing: if overwrite {
                Existing::Replace
            } else {
                Existing::Refuse
            },
            break_lock,
        };
        let sim = py
            .detach(|| pool.install(|| Simulation::open(loaded, out.as_deref(), &options)))
            .map_err(|e| setup_error(py, &e))?;
        Self::wrap(py, sim, pool, threads, out)
    }

    /// Reopens a killed or interrupted run at its newest intact checkpoint.
    #[staticmethod]
    #[pyo3(signature = (dir, threads = None, break_lock = false))]
    fn resume(
        py: Python<'_>,
        dir: PathBuf,
        threads: Option<usize>,
        break_lock: bool,
    ) -> PyResult<Self> {
        require_run(py, &dir)?;
        let (pool, threads) = pool(threads)?;
        let (sim, _refused) = py
            .detach(|| pool.install(|| Simulation::resume(&dir, break_lock)))
            .map_err(|e| setup_error(py, &e))?;
        Self::wrap(py, sim, pool, threads, Some(dir))
    }

    /// Steps the run: `steps` more steps (`None`: to the end of its stages), calling
    /// `progress(step, total, stage_name)` about twice a second. The GIL is released while it
    /// steps. Returns the run's report (a dict) when the run ended, else `None`. A
    /// KeyboardInterrupt stops the run cleanly (checkpoint, status `interrupted`) and is raised
    /// again; a run that fails raises `RunError` with everything written before kept.
    #[pyo3(signature = (steps = None, progress = None))]
    fn run(
        &mut self,
        py: Python<'_>,
        steps: Option<u64>,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<Option<Py<PyDict>>> {
        if let Some(r) = &self.report {
            return Ok(Some(r.clone_ref(py)));
        }
        let sim = self.sim.as_mut().ok_or_else(closed)?;
        let until = steps.map(|n| sim.world.resource::<Clock>().step + n);
        let stop = Arc::clone(&self.stop);
        let pool = &self.pool;
        let mut pending: Option<PyErr> = None;
        // The stepping runs on a worker of the pool while this (the main) thread, detached from
        // Python, wakes every 100 ms to run Python's signal handlers (they run on the main
        // thread only) and the progress callback with the latest step.
        let latest: Mutex<Option<(u64, u64, &'static str)>> = Mutex::new(None);
        let result = py.detach(|| {
            std::thread::scope(|scope| {
                let (done, finished) = std::sync::mpsc::channel();
                let latest = &latest;
                scope.spawn(move || {
                    let mut observe = |p: &Progress| {
                        if let Ok(mut l) = latest.lock() {
                            *l = Some((p.step, p.total, p.stage_name));
                        }
                    };
                    let _ = done.send(pool.install(|| sim.run_to(until, &mut observe)));
                });
                loop {
                    match finished.recv_timeout(Duration::from_millis(100)) {
                        Ok(r) => return r,
                        Err(RecvTimeoutError::Disconnected) => {
                            return Err(tissue_ecs::output::OutputError::Io(
                                PathBuf::from("(run)"),
                                std::io::Error::other("the stepping thread panicked"),
                            ));
                        }
                        Err(RecvTimeoutError::Timeout) => {}
                    }
                    Python::attach(|py| {
                        if let Err(e) = py.check_signals() {
                            stop.store(true, Ordering::Relaxed);
                            pending.get_or_insert(e);
                        }
                        let now = latest.lock().ok().and_then(|mut l| l.take());
                        if let (Some(cb), Some(p), None) = (&progress, now, &pending)
                            && let Err(e) = cb.call1(py, p)
                        {
                            stop.store(true, Ordering::Relaxed);
                            pending = Some(e);
                        }
                    });
                }
            })
        });
        let report = result.map_err(|e| error(py, "OutputError", e.to_string(), None))?;
        // A signal between the last check and the end still counts.
        if pending.is_none()
            && let Err(e) = py.check_signals()
        {
            pending = Some(e);
        }
        let Some(report) = report else {
            return match pending {
                Some(e) => Err(e),
                None => Ok(None),
            };
        };
        let d = report_dict(py, &report)?;
        self.report = Some(d.clone().unbind());
        if let Some(e) = pending {
            return Err(e);
        }
        if report.status == Status::Failed {
            let where_ = self.out.as_ref().map_or(String::new(), |o| {
                format!("; everything written before is in {}", o.display())
            });
            let kw = PyDict::new(py);
            kw.set_item("report", &d)?;
            return Err(error(
                py,
                "RunError",
                format!(
                    "the run stopped at {}{where_}",
                    report
                        .fault
                        .map_or_else(|| "an unknown fault".into(), |f| f.to_string())
                ),
                Some(kw),
            ));
        }
        Ok(Some(d.unbind()))
    }

    /// Global step.
    #[getter]
    fn step(&self) -> PyResult<u64> {
        Ok(self.sim()?.world.resource::<Clock>().step)
    }

    /// Time since the start of the current stage (`step` in the stage times dt).
    #[getter]
    fn time(&self) -> PyResult<f64> {
        let world = &self.sim()?.world;
        Ok(world
            .resource::<Clock>()
            .time(world.resource::<StepParams>().dt))
    }

    /// Total steps of the scene's stages.
    #[getter]
    fn total_steps(&self) -> PyResult<u64> {
        Ok(self.sim()?.stages().iter().map(|s| s.steps()).sum())
    }

    /// Index of the current stage.
    #[getter]
    fn stage(&self) -> PyResult<u32> {
        Ok(self.sim()?.world.resource::<Clock>().stage)
    }

    /// Number of cells.
    #[getter]
    fn n_cells(&self) -> PyResult<usize> {
        Ok(self.sim()?.world.resource::<Beads>().cells())
    }

    /// Beads of each cell, in cell order.
    fn beads_per_cell(&self) -> PyResult<Vec<u32>> {
        let b = self.sim()?.world.resource::<Beads>();
        Ok(b.ring_start.windows(2).map(|w| w[1] - w[0]).collect())
    }

    /// Worker threads.
    #[getter]
    fn threads(&self) -> usize {
        self.threads
    }

    /// The run directory, if it writes one.
    #[getter]
    fn out(&self) -> Option<String> {
        self.out.as_ref().map(|p| p.display().to_string())
    }

    /// The final report once the run ended.
    #[getter]
    fn report(&self, py: Python<'_>) -> Option<Py<PyDict>> {
        self.report.as_ref().map(|r| r.clone_ref(py))
    }

    /// Bead positions (unwrapped) as little-endian f64 pairs x, y, bead after bead in cell
    /// order: one copy into a new bytearray that numpy views without copying again.
    fn _positions_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyByteArray>> {
        let b = self.sim()?.world.resource::<Beads>();
        let mut bytes = Vec::with_capacity(b.len() * 16);
        for (x, y) in b.x.iter().zip(&b.y) {
            bytes.extend_from_slice(&x.to_le_bytes());
            bytes.extend_from_slice(&y.to_le_bytes());
        }
        Ok(PyByteArray::new(py, &bytes))
    }

    /// Polarity angles theta of the cells in cell order, as little-endian f64.
    fn _polarity_bytes<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyByteArray>> {
        let sim = self.sim.as_mut().ok_or_else(closed)?;
        let mut q = sim.world.query::<(&Slot, &Polarity)>();
        Ok(PyByteArray::new(py, &polarity_bytes(q.iter(&sim.world))))
    }

    /// Adds a Python probe: `call(step, time, stage, x, y, polarity)` runs every `every` steps
    /// in the `Observe` set with `x` and `y` zero-copy views of the bead coordinates and the
    /// polarity angles as bytes; the dict of columns it returns is written to the run's table
    /// `analysis/NAME`, which checkpoints and resumes like the others. An exception or rows that
    /// do not fit stop the run with a fault naming the probe.
    fn add_probe(&mut self, name: &str, every: u64, call: Py<PyAny>) -> PyResult<()> {
        let sim = self.sim.as_mut().ok_or_else(closed)?;
        if every == 0 {
            return Err(PyValueError::new_err("every must be at least 1"));
        }
        let word = !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !word || tissue_ecs::analysis::pipeline::TABLES.contains(&name) {
            return Err(PyValueError::new_err(format!(
                "probe name {name:?}: letters, digits and `_`, and not one of the analysis's tables ({})",
                tissue_ecs::analysis::pipeline::TABLES.join(", ")
            )));
        }
        let table = format!("analysis/{name}");
        let name = name.to_string();
        let trigger = Trigger::every(every);
        let nanos = Arc::clone(&self.probe_nanos);
        let system = move |now: Now,
                           beads: Res<Beads>,
                           cells: Query<(&Slot, &Polarity)>,
                           mut tables: ResMut<Tables>,
                           mut health: ResMut<Health>| {
            if !trigger.fires(now.step()) {
                return;
            }
            let started = std::time::Instant::now();
            let polarity = polarity_bytes(cells.iter());
            let columns = Python::attach(|py| {
                let x = ArrayView {
                    ptr: beads.x.as_ptr() as usize,
                    len: beads.x.len(),
                };
                let y = ArrayView {
                    ptr: beads.y.as_ptr() as usize,
                    len: beads.y.len(),
                };
                let pol = PyByteArray::new(py, &polarity);
                let rows = call
                    .call1(py, (now.step(), now.time(), now.clock.stage, x, y, pol))
                    .and_then(|r| {
                        if r.is_none(py) {
                            Ok(None)
                        } else {
                            probe_columns(&now, r.bind(py).cast::<PyDict>()?).map(Some)
                        }
                    });
                rows.map_err(|e| traceback(py, &e))
            });
            let result = columns.and_then(|c| match c {
                Some(c) => tables.write(&table, c).map_err(|e| e.to_string()),
                None => Ok(()),
            });
            let spent = u64::try_from(started.elapsed().as_nanos()).unwrap_or(u64::MAX);
            nanos.fetch_add(spent, Ordering::Relaxed);
            if let Err(message) = result {
                health.raise(Fault::Probe {
                    step: now.step(),
                    name: name.clone(),
                    message,
                });
            }
        };
        sim.add_systems(StepSet::Observe, system);
        Ok(())
    }

    /// Steps `steps` steps as the binary does, on the calling thread (detached) inside the pool,
    /// with no signal checks and no progress: the reference for `tools/python_speed.py`, which
    /// alternates it with `run` on one simulation to measure what driving from Python costs.
    /// Returns whether the run has finished.
    fn _step_unattended(&mut self, py: Python<'_>, steps: u64) -> PyResult<bool> {
        let sim = self.sim.as_mut().ok_or_else(closed)?;
        let until = Some(sim.world.resource::<Clock>().step + steps);
        let pool = &self.pool;
        let report = py
            .detach(|| pool.install(|| sim.run_to(until, &mut |_| {})))
            .map_err(|e| error(py, "OutputError", e.to_string(), None))?;
        Ok(report.is_some())
    }

    /// Wall seconds spent so far in this object's probes: the calls, their views and the
    /// writing of their rows.
    #[getter]
    fn probe_seconds(&self) -> f64 {
        self.probe_nanos.load(Ordering::Relaxed) as f64 * 1e-9
    }

    /// Ends the run's hold on its directory (its lock); the object is unusable after.
    fn close(&mut self) {
        self.sim = None;
    }
}

/// `tissue-ecs analyze` on a run directory; returns the summary's text. Settings left `None`
/// are the scene's (`Reanalysis`).
#[pyfunction]
#[pyo3(signature = (dir, out = None, start = None, end = None, probes = None, fluid_threshold = None, phase_rule = None, displacement_lag = None))]
#[allow(clippy::too_many_arguments)]
fn analyze(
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
fn render(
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
fn export_vtk(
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

/// The runs of a sweep scene, point-major with repeats innermost: dicts of `index`, `dir`
/// (relative), `label`, `seed`, `repeat` and `values` (column name to value).
#[pyfunction]
fn sweep_plan<'py>(py: Python<'py>, scene: &Scene) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let runs = plan_of(py, scene)?;
    runs.iter()
        .map(|r| {
            let d = PyDict::new(py);
            d.set_item("index", r.index)?;
            d.set_item("dir", r.dir.display().to_string())?;
            d.set_item("label", r.label())?;
            d.set_item("seed", r.seed)?;
            d.set_item("repeat", r.repeat)?;
            let values = PyDict::new(py);
            for (name, _, v) in &r.values {
                values.set_item(name, v)?;
            }
            d.set_item("values", values)?;
            Ok(d)
        })
        .collect()
}

fn plan_of(py: Python<'_>, scene: &Scene) -> PyResult<Vec<tissue_ecs::sweep::SweepRun>> {
    let loaded = &scene.loaded;
    let spec = loaded.scene.sweep.clone().ok_or_else(|| {
        error(
            py,
            "SceneError",
            format!(
                "{}: not a sweep (no `sweep` section)",
                loaded.file.display()
            ),
            None,
        )
    })?;
    tissue_ecs::sweep::runs(&spec, loaded.scene.seed).map_err(|e| {
        error(
            py,
            "SceneError",
            format!("{}: {e}", loaded.file.display()),
            None,
        )
    })
}

/// Runs the sweep's runs `todo` (indices) into `out` through the library's sweep runner (the
/// CLI's: completed runs skipped by the caller, interrupted or killed ones resumed, several at
/// once on `threads`), calling `finished(index, status)` as each ends; returns (index, status,
/// message) per run. The main thread runs
/// Python's signal handlers every 100 ms; Ctrl-C stops every run with a checkpoint and raises.
#[pyfunction]
#[pyo3(signature = (scene, out, todo, threads, overwrite, finished = None))]
fn sweep_run(
    py: Python<'_>,
    scene: &Scene,
    out: PathBuf,
    todo: Vec<usize>,
    threads: usize,
    overwrite: bool,
    finished: Option<Py<PyAny>>,
) -> PyResult<Vec<(usize, String, String)>> {
    use tissue_ecs::sweep::runner::{Outcome, RunOptions, execute};
    let runs = plan_of(py, scene)?;
    let scenes = runs
        .iter()
        .map(|r| tissue_ecs::sweep::run_scene(&scene.loaded, &[], r))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| scene_error(py, &e))?;
    let options = RunOptions {
        threads: threads.max(1),
        overwrite,
        break_lock: false,
        command_line: vec!["python".into(), "tissue_ecs.sweep".into()],
    };
    let stop = Arc::new(AtomicBool::new(false));
    let done: Mutex<Vec<(usize, String, String)>> = Mutex::new(Vec::new());
    let mut pending: Option<PyErr> = None;
    let mut reported = 0;
    py.detach(|| {
        std::thread::scope(|scope| {
            let worker = scope.spawn(|| {
                let report = |r: &tissue_ecs::sweep::SweepRun, o: &Outcome| {
                    let status = match o {
                        Outcome::Completed { .. } => "completed",
                        Outcome::Interrupted => "interrupted",
                        Outcome::Failed(_) => "failed",
                        Outcome::Locked(_) => "locked",
                        Outcome::Skipped => "skipped",
                    };
                    if let Ok(mut d) = done.lock() {
                        d.push((r.index, status.to_string(), o.to_string()));
                    }
                };
                execute(
                    (&runs, &scenes),
                    &todo,
                    &out,
                    &options,
                    &stop,
                    &|_| {},
                    &report,
                );
            });
            loop {
                let finished_now = worker.is_finished();
                Python::attach(|py| {
                    if pending.is_none()
                        && let Err(e) = py.check_signals()
                    {
                        stop.store(true, Ordering::Relaxed);
                        pending = Some(e);
                    }
                    let new: Vec<(usize, String, String)> = done
                        .lock()
                        .map(|d| d[reported..].to_vec())
                        .unwrap_or_default();
                    reported += new.len();
                    if let Some(cb) = &finished {
                        for (k, status, _) in new {
                            if let Err(e) = cb.call1(py, (k, status)) {
                                stop.store(true, Ordering::Relaxed);
                                pending.get_or_insert(e);
                            }
                        }
                    }
                });
                if finished_now {
                    break;
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        });
    });
    if let Some(e) = pending {
        return Err(e);
    }
    Ok(done.into_inner().unwrap_or_default())
}

/// Runs (or continues) the boundary search of `scene` into `out` on `threads` threads, after
/// taking the completed runs under `seed_from` into it (`--seed-from`); returns
/// `("done" | "interrupted", the search's news lines)`. Ctrl-C stops it with every run
/// checkpointed and raises KeyboardInterrupt.
#[pyfunction]
#[pyo3(signature = (scene, out, threads, seed_from = Vec::new()))]
fn boundary_run(
    py: Python<'_>,
    scene: &Scene,
    out: PathBuf,
    threads: usize,
    seed_from: Vec<PathBuf>,
) -> PyResult<(String, Vec<String>)> {
    use tissue_ecs::sweep::runner::RunOptions;
    use tissue_ecs::sweep::search::{self, Ended, Hooks};
    let mut taken_news = Vec::new();
    if !seed_from.is_empty() {
        let got = tissue_ecs::sweep::import::import(&scene.loaded, &[], &out, &seed_from)
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        for (dir, why) in &got.left_out {
            taken_news.push(format!("seed_from: left out {}: {why}", dir.display()));
        }
        if !got.already {
            if got.taken.is_empty() {
                return Err(PyValueError::new_err(format!(
                    "seed_from: no run can be taken into this search: {}",
                    taken_news.join("; ")
                )));
            }
            taken_news.push(format!("seed_from: {} run(s) taken", got.taken.len()));
        }
    }
    let options = RunOptions {
        threads: threads.max(1),
        overwrite: false,
        break_lock: false,
        command_line: vec!["python".into(), "tissue_ecs.boundary".into()],
    };
    let stop = Arc::new(AtomicBool::new(false));
    let news: Mutex<Vec<String>> = Mutex::new(taken_news);
    let mut pending: Option<PyErr> = None;
    let result = py.detach(|| {
        std::thread::scope(|scope| {
            let worker = scope.spawn(|| {
                let say = |m: &str| {
                    if let Ok(mut n) = news.lock() {
                        n.push(m.to_string());
                    }
                };
                let hooks = Hooks {
                    advanced: &|_| {},
                    finished: &|_, _| {},
                    say: &say,
                    round_started: &|_, _| {},
                };
                search::run(&scene.loaded, &[], &out, &options, &stop, &hooks)
            });
            while !worker.is_finished() {
                Python::attach(|py| {
                    if pending.is_none()
                        && let Err(e) = py.check_signals()
                    {
                        stop.store(true, Ordering::Relaxed);
                        pending = Some(e);
                    }
                });
                std::thread::sleep(Duration::from_millis(100));
            }
            worker.join()
        })
    });
    if let Some(e) = pending {
        return Err(e);
    }
    let news = news.into_inner().unwrap_or_default();
    match result {
        Ok(Ok(Ended::Done(_))) => Ok(("done".into(), news)),
        Ok(Ok(Ended::Interrupted)) => Ok(("interrupted".into(), news)),
        Ok(Err(e)) => Err(error(py, "RunError", e.to_string(), None)),
        Err(_) => Err(error(
            py,
            "RunError",
            "the boundary search panicked".into(),
            None,
        )),
    }
}

/// Writes a sweep's `summary/`, `points/` and `points_msd/` from the runs in `out`.
#[pyfunction]
fn sweep_summarize(py: Python<'_>, scene: &Scene, out: PathBuf) -> PyResult<String> {
    let runs = plan_of(py, scene)?;
    let dir = py
        .detach(|| tissue_ecs::sweep::write_summary(&out, &runs))
        .map_err(|e| error(py, "OutputError", e.to_string(), None))?;
    Ok(dir.display().to_string())
}

/// Writes the Slurm job array of a sweep (`tissue-ecs slurm`): the scene's text goes to
/// `OUT/slurm/scene.ron`, which every task of `binary` runs with `--point`. Returns the two
/// scripts' paths.
#[pyfunction]
#[pyo3(signature = (scene, out, binary, time = "04:00:00", cpus_per_task = 1, partition = None, max_parallel = None, name = None))]
#[allow(clippy::too_many_arguments)]
fn sweep_slurm(
    py: Python<'_>,
    scene: &Scene,
    out: PathBuf,
    binary: PathBuf,
    time: &str,
    cpus_per_task: u32,
    partition: Option<String>,
    max_parallel: Option<u32>,
    name: Option<String>,
) -> PyResult<(String, String)> {
    let runs = plan_of(py, scene)?;
    for r in &runs {
        tissue_ecs::sweep::run_scene(&scene.loaded, &[], r).map_err(|e| scene_error(py, &e))?;
    }
    let io = |e: std::io::Error| error(py, "OutputError", e.to_string(), None);
    let cwd = std::env::current_dir().map_err(io)?;
    let out = cwd.join(out);
    let binary = cwd.join(binary);
    let file = out.join("slurm").join("scene.ron");
    std::fs::create_dir_all(out.join("slurm")).map_err(io)?;
    std::fs::write(&file, &scene.loaded.text).map_err(io)?;
    let stem = scene
        .loaded
        .file
        .file_stem()
        .map_or_else(|| "sweep".into(), |s| s.to_string_lossy().into_owned());
    let job = tissue_ecs::slurm::SlurmJob {
        binary,
        scene: file.display().to_string(),
        sets: Vec::new(),
        out,
        points: runs.len(),
        name: name.unwrap_or_else(|| format!("tissue-{stem}")),
        time: time.to_string(),
        cpus_per_task: cpus_per_task.max(1),
        partition,
        max_parallel,
        signal_lead: 120,
        tasks: None,
    };
    let (array, summary) = job.write().map_err(io)?;
    Ok((array.display().to_string(), summary.display().to_string()))
}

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
