//! Running a sweep's runs: a few at a time, each on its own rayon pool, each resumed from its
//! checkpoint when it was interrupted or killed, skipped when another process holds or finished
//! it. The command line draws the progress and prints the outcomes.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use crate::manifest::RunStatus;
use crate::output::OutputError;
use crate::scene::LoadedScene;
use crate::sim::{
    Existing, LaunchError, Launched, OpenOptions, Progress, RunMeta, SetupError, Status, launch,
    relaunch,
};
use crate::sweep_plan::SweepRun;
use crate::tissue::Fault;

/// How the runs are executed.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Threads in all; `runs at a time x threads per run` share them.
    pub threads: usize,
    /// Re-run completed runs.
    pub overwrite: bool,
    /// Take over locks held from another host.
    pub break_lock: bool,
    /// Recorded in each run's manifest.
    pub command_line: Vec<String>,
}

/// What became of one run.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// All stages ran.
    Completed {
        /// Wall time of this call.
        seconds: f64,
        /// The step it resumed from, if it did.
        resumed_from: Option<u64>,
        /// Why its analysis did not complete, if it did not.
        analysis_error: Option<String>,
    },
    /// Stopped on request, after a checkpoint.
    Interrupted,
    /// Stopped by a fault or an error.
    Failed(RunFailure),
    /// Another process writes its directory.
    Locked(String),
    /// Another process completed it meanwhile.
    Skipped,
}

/// Why a run of a sweep failed.
#[derive(Clone, Debug, thiserror::Error)]
pub enum RunFailure {
    /// It could not be opened or resumed (or its scene is refused).
    #[error(transparent)]
    Setup(Arc<LaunchError>),
    /// Writing its tables failed.
    #[error(transparent)]
    Output(Arc<OutputError>),
    /// A fault stopped it (a NaN, a bead escaping, cells interpenetrating): when and where.
    #[error("{0}")]
    Fault(Fault),
    /// It stopped as failed without a fault of its own.
    #[error("the run failed")]
    Unknown,
}

/// Two failures are the same when they say the same (the errors inside are not comparable).
impl PartialEq for RunFailure {
    fn eq(&self, other: &Self) -> bool {
        self.to_string() == other.to_string()
    }
}

impl Outcome {
    /// Whether the sweep should end with a failure for it.
    #[must_use]
    pub fn is_failure(&self) -> bool {
        matches!(self, Self::Failed(_) | Self::Locked(_))
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Completed {
                seconds,
                resumed_from,
                analysis_error,
            } => {
                write!(f, "completed in {seconds:.1} s")?;
                if let Some(step) = resumed_from {
                    write!(f, " (resumed from step {step})")?;
                }
                if let Some(e) = analysis_error {
                    write!(f, "; analysis not completed: {e}")?;
                }
                Ok(())
            }
            Self::Interrupted => write!(f, "interrupted"),
            Self::Failed(m) => write!(f, "FAILED: {m}"),
            Self::Locked(m) => write!(f, "LOCKED: {m}"),
            Self::Skipped => write!(f, "skipped: completed meanwhile by another process"),
        }
    }
}

/// Runs `todo` (indices into `runs`, whose scenes are `scenes`) into `out`, `runs at a time =
/// min(threads, todo)` with the threads shared out, until they are done or `stop` is set.
/// `advanced` is told every step count a run advances by; `finished` each run's outcome.
pub fn execute(
    (runs, scenes): (&[SweepRun], &[LoadedScene]),
    todo: &[usize],
    out: &Path,
    options: &RunOptions,
    stop: &Arc<AtomicBool>,
    advanced: &(dyn Fn(u64) + Sync),
    finished: &(dyn Fn(&SweepRun, &Outcome) + Sync),
) {
    let (workers, per_run) = shares(options.threads, todo.len());
    let next = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    if k >= todo.len() || stop.load(Ordering::Relaxed) {
                        return;
                    }
                    let r = &runs[todo[k]];
                    let dir = out.join(&r.dir);
                    let scene = &scenes[r.index];
                    let outcome = run_one(scene, &dir, options, per_run, stop, advanced);
                    finished(r, &outcome);
                }
            });
        }
    });
}

/// How `threads` are shared out over `runs` runs: (runs at a time, threads per run).
#[must_use]
pub fn shares(threads: usize, runs: usize) -> (usize, usize) {
    let workers = threads.min(runs).max(1);
    (workers, (threads / workers).max(1))
}

/// One run: resumed when it was interrupted or killed and has a usable checkpoint, else started
/// afresh (replacing a run that did not complete).
fn run_one(
    scene: &LoadedScene,
    dir: &Path,
    options: &RunOptions,
    threads: usize,
    stop: &Arc<AtomicBool>,
    advanced: &(dyn Fn(u64) + Sync),
) -> Outcome {
    let fresh = OpenOptions {
        existing: if options.overwrite {
            Existing::Replace
        } else {
            Existing::ReplaceUnlessCompleted
        },
        break_lock: options.break_lock,
    };
    // The same policy as a single run (stability refusal, lock, existing runs), on a pool of
    // this run's share of the threads.
    let start = || launch(scene, Some(dir), &fresh, Some(threads));
    let opened = if RunStatus::of(dir).resumable() {
        match relaunch(dir, options.break_lock, Some(threads)) {
            Ok(run) => Ok((run, true)),
            Err(e @ LaunchError::Setup(SetupError::Locked(_) | SetupError::Completed(_))) => Err(e),
            Err(_) => start().map(|run| (run, false)),
        }
    } else {
        start().map(|run| (run, false))
    };
    let (Launched { mut sim, pool, .. }, resumed) = match opened {
        Ok(x) => x,
        Err(LaunchError::Setup(SetupError::Completed(_))) => return Outcome::Skipped,
        Err(LaunchError::Setup(SetupError::Locked(e))) => return Outcome::Locked(e.to_string()),
        Err(e) => return Outcome::Failed(RunFailure::Setup(Arc::new(e))),
    };
    if let Some(note) = sim.lock_note() {
        eprintln!("note: {note}");
    }
    let first = sim.world.resource::<crate::tissue::Clock>().step;
    sim.set_meta(RunMeta {
        command_line: options.command_line.clone(),
        threads,
    });
    sim.set_stop_flag(Arc::clone(stop));
    advanced(first);
    let mut last = first;
    let report = pool.install(|| {
        sim.run(&mut |p: &Progress| {
            advanced(p.step - last);
            last = p.step;
        })
    });
    let report = match report {
        Ok(r) => r,
        Err(e) => return Outcome::Failed(RunFailure::Output(Arc::new(e))),
    };
    advanced(report.final_step.saturating_sub(last));
    match report.status {
        Status::Completed => Outcome::Completed {
            seconds: report.wall.as_secs_f64(),
            resumed_from: resumed.then_some(first),
            analysis_error: match &report.analysis {
                Some(Err(e)) => Some(e.to_string()),
                _ => None,
            },
        },
        Status::Interrupted => Outcome::Interrupted,
        Status::Failed => {
            Outcome::Failed(report.fault.map_or(RunFailure::Unknown, RunFailure::Fault))
        }
    }
}
