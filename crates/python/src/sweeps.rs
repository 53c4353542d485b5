//! Sweeps and boundary searches from Python: a sweep's plan, its runs, its summary and its
//! Slurm scripts, and a boundary search's rounds.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{error, scene_error};
use crate::scene::Scene;

/// The runs of a sweep scene, point-major with repeats innermost: dicts of `index`, `dir`
/// (relative), `label`, `seed`, `repeat` and `values` (column name to value).
#[pyfunction]
pub(crate) fn sweep_plan<'py>(py: Python<'py>, scene: &Scene) -> PyResult<Vec<Bound<'py, PyDict>>> {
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

pub(crate) fn plan_of(py: Python<'_>, scene: &Scene) -> PyResult<Vec<tissue_ecs::sweep::SweepRun>> {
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
pub(crate) fn sweep_run(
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
pub(crate) fn boundary_run(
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
pub(crate) fn sweep_summarize(py: Python<'_>, scene: &Scene, out: PathBuf) -> PyResult<String> {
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
pub(crate) fn sweep_slurm(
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
