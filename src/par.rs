//! Keeping rayon's idle workers awake between the parallel regions of a step.
//!
//! A step has a few short parallel regions (forces, the Euler step, now and then a neighbour-list
//! build) separated by short serial stretches (the ECS schedule, polarity noise, observables).
//! Rayon puts an idle worker to sleep almost at once, and waking it takes tens of microseconds on
//! this kind of virtual machine, a large part of a paper-size step (~150 us on two threads). So
//! every region run through [`region`] leaves behind one *spinner* job per other worker: a loop
//! that keeps that worker busy until the next region starts (or [`SPIN_LIMIT`] passes), after
//! which the worker finds the region's work at once. The spinner computes nothing, so results
//! are unaffected; with one thread nothing is spawned.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Counts region starts; a spinner stops when it changes.
static EPOCH: AtomicU64 = AtomicU64::new(0);

/// The longest a spinner keeps its worker busy waiting for the next region.
pub const SPIN_LIMIT: Duration = Duration::from_micros(400);

/// Runs `f` (which uses rayon inside) as one parallel region of the step: tells the spinners
/// left by the previous region to stop, runs `f`, and leaves a spinner for each other worker of
/// the current pool.
pub fn region<R>(f: impl FnOnce() -> R) -> R {
    EPOCH.fetch_add(1, Ordering::AcqRel);
    let result = f();
    let workers = rayon::current_num_threads();
    if workers > 1 {
        let epoch = EPOCH.load(Ordering::Acquire);
        for _ in 1..workers {
            rayon::spawn(move || spin(epoch));
        }
    }
    result
}

/// The most items of a region's parallel loop that one rayon job takes: `parallel` with several
/// workers, so that a worker that runs out of work can steal small pieces (rayon otherwise splits
/// a loop into a few large jobs per worker, and a core slowed by other work on the host holds up
/// the whole step), and no limit with one worker, which then runs the loop without splitting it.
/// The split never changes results: each item is computed the same way by whichever worker.
#[must_use]
pub fn job_len(parallel: usize) -> usize {
    if rayon::current_num_threads() > 1 {
        parallel
    } else {
        usize::MAX
    }
}

fn spin(epoch: u64) {
    let start = Instant::now();
    loop {
        for _ in 0..64 {
            if EPOCH.load(Ordering::Relaxed) != epoch {
                return;
            }
            std::hint::spin_loop();
        }
        if start.elapsed() > SPIN_LIMIT {
            return;
        }
    }
}
