//! `Simulation`: one run stepped from Python, on a thread pool of its own, with Python probes
//! as systems of its schedule.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyDict};

use bevy_ecs::prelude::{Query, Res, ResMut};
use tissue_ecs::output::Tables;
use tissue_ecs::schedule::StepSet;
use tissue_ecs::sim::{
    Existing, OpenOptions, Progress, RunMeta, RunReport, Simulation, Status, launch, relaunch,
};
use tissue_ecs::tissue::{Beads, Clock, Fault, Health, Now, Polarity, Slot, StepParams};
use tissue_ecs::trigger::Trigger;

use crate::errors::{error, launch_error, require_run, traceback};
use crate::probe::{ArrayView, polarity_bytes, probe_columns};
use crate::scene::Scene;

/// The fields of a run report a Python caller uses.
pub(crate) fn report_dict<'py>(py: Python<'py>, r: &RunReport) -> PyResult<Bound<'py, PyDict>> {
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

/// A run of one scene, stepped from Python; see `tissue_ecs.Simulation`.
#[pyclass(name = "Simulation", module = "tissue_ecs._native", unsendable)]
pub(crate) struct Sim {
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
pub(crate) fn closed() -> PyErr {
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
        let options = OpenOptions {
            existing: if overwrite {
                Existing::Replace
            } else {
                Existing::Refuse
            },
            break_lock,
        };
        let run = py
            .detach(|| launch(loaded, out.as_deref(), &options, threads))
            .map_err(|e| launch_error(py, &e))?;
        Self::wrap(py, run.sim, run.pool, run.threads, out)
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
        let run = py
            .detach(|| relaunch(&dir, break_lock, threads))
            .map_err(|e| launch_error(py, &e))?;
        Self::wrap(py, run.sim, run.pool, run.threads, Some(dir))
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
