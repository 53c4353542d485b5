//! Opening a run as every front-end opens one (the command line, the sweep runner, Python): the
//! refusal of numerically unstable parameters, a worker pool of the asked-for size, the run
//! directory's lock and what to do with a run already there, in one place. [`Simulation::open`]
//! and [`Simulation::resume`] are the mechanism beneath, for a library user who wants none of
//! this policy (a test of a run that blows up, say).

use std::path::Path;

use super::{OpenOptions, SetupError, Simulation};
use crate::scene::{LoadedScene, SceneError};

/// A run opened by [`launch`] or [`relaunch`], with the pool it steps on.
pub struct Launched {
    /// The run.
    pub sim: Simulation,
    /// Its worker threads: step it inside `pool.install`.
    pub pool: rayon::ThreadPool,
    /// How many.
    pub threads: usize,
    /// Warnings about the scene's parameters that did not refuse it.
    pub warnings: Vec<String>,
    /// Checkpoints a resume passed over, with why (newest first).
    pub refused: Vec<String>,
}

/// Why a run could not be launched.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The scene's parameters make the step numerically unstable.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// Zero worker threads were asked for.
    #[error("--threads must be at least 1")]
    NoThreads,
    /// The worker threads could not be started.
    #[error("cannot start the worker threads: {0}")]
    Threads(#[from] rayon::ThreadPoolBuildError),
    /// The run could not be opened or resumed.
    #[error(transparent)]
    Setup(#[from] SetupError),
}

/// The number of worker threads asked for: `threads`, or every core.
///
/// # Errors
/// Zero threads.
pub fn thread_count(threads: Option<usize>) -> Result<usize, LaunchError> {
    let all = || std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    match threads.unwrap_or_else(all) {
        0 => Err(LaunchError::NoThreads),
        n => Ok(n),
    }
}

/// A pool of `threads` workers (default: every core); the count it has.
///
/// # Errors
/// Zero threads, or threads that cannot be started.
pub fn worker_pool(threads: Option<usize>) -> Result<(rayon::ThreadPool, usize), LaunchError> {
    let threads = thread_count(threads)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    Ok((pool, threads))
}

/// Opens a new run of `scene` in `dir` (or none) on `threads` workers, refusing numerically
/// unstable parameters as a single run, a sweep's run and Python's `Simulation` all do.
///
/// # Errors
/// Unstable parameters, no threads, or a run that cannot be opened (the directory holds one,
/// another process writes it, the initial configuration fails).
pub fn launch(
    scene: &LoadedScene,
    dir: Option<&Path>,
    options: &OpenOptions,
    threads: Option<usize>,
) -> Result<Launched, LaunchError> {
    let warnings = scene.refuse_unstable()?;
    let (pool, threads) = worker_pool(threads)?;
    let sim = pool.install(|| Simulation::open(scene, dir, options))?;
    Ok(Launched {
        sim,
        pool,
        threads,
        warnings,
        refused: Vec::new(),
    })
}

/// Resumes the run in `dir` from its newest intact checkpoint on `threads` workers. Its scene
/// passed the refusal when it started.
///
/// # Errors
/// No threads, or a run that cannot be resumed.
pub fn relaunch(
    dir: &Path,
    break_lock: bool,
    threads: Option<usize>,
) -> Result<Launched, LaunchError> {
    let (pool, threads) = worker_pool(threads)?;
    let (sim, refused) = pool.install(|| Simulation::resume(dir, break_lock))?;
    Ok(Launched {
        sim,
        pool,
        threads,
        warnings: Vec::new(),
        refused,
    })
}
