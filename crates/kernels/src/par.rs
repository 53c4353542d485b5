//! Keeping rayon's idle workers awake between the parallel regions of a step, and handing the
//! force pass to them directly.
//!
//! A step has a few short parallel regions (forces, the Euler step, now and then a neighbour-list
//! build) separated by short serial stretches (the ECS schedule, polarity noise, observables).
//! Rayon puts an idle worker to sleep almost at once, and waking it takes tens of microseconds on
//! this kind of virtual machine, a large part of a paper-size step (~100 us on two threads). So
//! every region run through [`region`] leaves behind one *spinner* job per other worker: a loop
//! that keeps that worker busy until the next region starts (or [`SPIN_LIMIT`] passes), after
//! which the worker finds the region's work at once.
//!
//! A spinner also takes work handed to it by [`fork`], which runs `f(0)` on the caller and
//! `f(1)`, `f(2)`, ... on the waiting spinners, without going through rayon's queues: the caller
//! writes the task into the spinner's slot and the spinner runs it as soon as it sees it. That is
//! the fused force pass's hand-over, every step. Through `rayon::scope` the second worker of a
//! 64-cell tissue began its share 0.9 us after the first, and the scope returned 1.0 us after the
//! last share ended, of a 26 us pass (throwaway timers, two threads).
//!
//! Spinners compute nothing of their own, and a task computes the same whichever thread runs it,
//! so results are unaffected; with one thread nothing is spawned.

use std::cell::{RefCell, UnsafeCell};
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Counts region starts; a spinner stops when it changes.
static EPOCH: AtomicU64 = AtomicU64::new(0);

/// The longest a spinner keeps its worker busy waiting for the next region.
pub const SPIN_LIMIT: Duration = Duration::from_micros(400);

/// A slot without a spinner.
const IDLE: u8 = 0;
/// A spinner waits in the slot.
const WAITING: u8 = 1;
/// A task was handed to the slot's spinner and has not finished.
const TASK: u8 = 2;

/// The task of a [`fork`], with its lifetime erased: `fork` waits for every slot it handed the
/// task to before it returns (or unwinds), so the reference outlives every use.
type Task = *const (dyn Fn(usize) + Sync + 'static);

/// Where one spinner waits for a task.
struct Slot {
    state: AtomicU8,
    /// The task and the worker index to run it with; written by the caller before `state`
    /// becomes [`TASK`], read by the spinner after it sees [`TASK`].
    task: UnsafeCell<(Task, usize)>,
    /// A panic of the task, handed on by the caller.
    panic: Mutex<Option<Box<dyn std::any::Any + Send>>>,
}

// SAFETY: `task` is written only by the slot's caller while no task is pending (state not TASK)
// and read only by the spinner while one is (the TASK store and load order the two), and the
// task itself is `Sync`.
#[allow(unsafe_code)]
unsafe impl Sync for Slot {}
#[allow(unsafe_code)]
unsafe impl Send for Slot {}

/// The spinner slots of one caller: one per other worker of its pool.
struct Crew {
    /// The thread that calls [`fork`] with this crew: a spinner job it pops itself (waiting in a
    /// rayon scope) returns at once, as it would otherwise hold up its own caller.
    caller: std::thread::ThreadId,
    slots: Vec<Slot>,
}

thread_local! {
    /// The crew of the rayon worker thread that calls [`region`] and [`fork`] (a worker belongs
    /// to one pool for its life, so this is per pool and per caller).
    static CREW: RefCell<Option<Arc<Crew>>> = const { RefCell::new(None) };
}

/// The calling worker's crew, made on first use; `None` outside a rayon pool or with one thread.
fn crew() -> Option<Arc<Crew>> {
    rayon::current_thread_index()?;
    let others = rayon::current_num_threads().saturating_sub(1);
    if others == 0 {
        return None;
    }
    CREW.with_borrow_mut(|c| {
        Some(Arc::clone(c.get_or_insert_with(|| {
            let empty: Task = &nothing;
            Arc::new(Crew {
                caller: std::thread::current().id(),
                slots: (0..others)
                    .map(|_| Slot {
                        state: AtomicU8::new(IDLE),
                        task: UnsafeCell::new((empty, 0)),
                        panic: Mutex::new(None),
                    })
                    .collect(),
            })
        })))
    })
}

/// The placeholder task of a fresh slot.
fn nothing(_: usize) {}

/// Runs `f` (which uses rayon inside) as one parallel region of the step: tells the spinners
/// left by the previous region to stop, runs `f`, and leaves a spinner for each other worker of
/// the current pool.
pub fn region<R>(f: impl FnOnce() -> R) -> R {
    EPOCH.fetch_add(1, Ordering::AcqRel);
    let result = f();
    if let Some(crew) = crew() {
        leave_spinners(&crew);
    }
    result
}

/// Runs `f(0)` on the caller and `f(1)` to `f(workers - 1)` on other workers of the pool, and
/// returns when all have: on the spinners waiting since the last region or fork (no rayon
/// queue in between), and through `rayon::scope` for any worker without one. Leaves spinners
/// behind as [`region`] does. A panic in any `f(k)` is handed on after all have finished.
///
/// `f(k)` must compute the same whichever thread runs it, as the force pass's shares do.
#[allow(unsafe_code)]
pub fn fork(workers: usize, f: &(dyn Fn(usize) + Sync)) {
    let crew = match crew() {
        Some(crew) if workers > 1 => crew,
        _ => {
            // One thread, or a caller outside a pool: rayon decides.
            scoped(f, 1..workers);
            return;
        }
    };
    // SAFETY (of the transmute): every slot handed this task is waited for below, by the guard
    // on unwinding too, before `f`'s borrow ends.
    let task: Task = unsafe {
        std::mem::transmute::<&(dyn Fn(usize) + Sync), &'static (dyn Fn(usize) + Sync)>(f)
    };
    // Bit s: slot s was handed the task (slots beyond 64 never are).
    let mut handed = 0u64;
    let mut left = false;
    for k in 1..workers {
        let s = k - 1;
        match crew.slots.get(s) {
            Some(slot) if s < 64 && slot.state.load(Ordering::Acquire) == WAITING => {
                // SAFETY: no task is pending in the slot (it is WAITING), so its spinner does not
                // read `task` until the exchange below publishes it.
                unsafe { *slot.task.get() = (task, k) };
                if slot
                    .state
                    .compare_exchange(WAITING, TASK, Ordering::AcqRel, Ordering::Acquire)
                    .is_ok()
                {
                    handed |= 1 << s;
                } else {
                    left = true;
                }
            }
            _ => left = true,
        }
    }
    {
        let _wait = WaitFor {
            crew: &crew,
            handed,
        };
        if left {
            // A spinner job this thread pops while it waits in the scope returns at once (see
            // `spin`); the handed spinners go on waiting for the next fork.
            scoped(
                f,
                (1..workers).filter(|&k| k > 64 || handed & (1 << (k - 1)) == 0),
            );
        } else {
            f(0);
        }
    }
    for (s, slot) in crew.slots.iter().enumerate().take(64) {
        if handed & (1 << s) != 0
            && let Ok(Some(payload)) = slot.panic.lock().map(|mut p| p.take())
        {
            std::panic::resume_unwind(payload);
        }
    }
    leave_spinners(&crew);
}

/// Waits, when dropped, until the spinners of the slots in `handed` (bit s: slot s) have
/// finished their tasks.
struct WaitFor<'a> {
    crew: &'a Crew,
    handed: u64,
}

impl Drop for WaitFor<'_> {
    fn drop(&mut self) {
        for (s, slot) in self.crew.slots.iter().enumerate().take(64) {
            if self.handed & (1 << s) == 0 {
                continue;
            }
            wait_while(|| slot.state.load(Ordering::Acquire) == TASK);
        }
    }
}

/// Waits while `busy()` holds for work another running worker is finishing: spins briefly, then
/// yields the core (on a host with more runnable threads than cores, that worker may be waiting
/// for this one's core).
pub(crate) fn wait_while(mut busy: impl FnMut() -> bool) {
    let mut spins = 0u32;
    while busy() {
        if spins < 4096 {
            spins += 1;
            std::hint::spin_loop();
        } else {
            std::thread::yield_now();
        }
    }
}

/// Runs `f(0)` on the caller and `f(k)` for each of `others` through `rayon::scope`.
fn scoped(f: &(dyn Fn(usize) + Sync), others: impl Iterator<Item = usize> + Send) {
    rayon::scope(|scope| {
        for k in others {
            scope.spawn(move |_| f(k));
        }
        f(0);
    });
}

/// Spawns a spinner for every slot of `crew` without one.
fn leave_spinners(crew: &Arc<Crew>) {
    let epoch = EPOCH.load(Ordering::Acquire);
    for (s, slot) in crew.slots.iter().enumerate() {
        if slot.state.load(Ordering::Acquire) == IDLE {
            let crew = Arc::clone(crew);
            rayon::spawn(move || spin(&crew, s, epoch));
        }
    }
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

/// A spinner in slot `s`: claims the slot (unless another spinner holds it, a region began since
/// it was spawned, or it runs on the crew's caller), then runs the tasks handed to it until a region begins or
/// [`SPIN_LIMIT`] passes without a task.
fn spin(crew: &Crew, s: usize, epoch: u64) {
    let slot = &crew.slots[s];
    if std::thread::current().id() == crew.caller
        || EPOCH.load(Ordering::Acquire) != epoch
        || slot
            .state
            .compare_exchange(IDLE, WAITING, Ordering::AcqRel, Ordering::Acquire)
            .is_err()
    {
        return;
    }
    let mut start = Instant::now();
    'waiting: loop {
        for _ in 0..64 {
            if slot.state.load(Ordering::Acquire) == TASK {
                run_task(slot);
                slot.state.store(WAITING, Ordering::Release);
                start = Instant::now();
            }
            if EPOCH.load(Ordering::Relaxed) != epoch {
                break 'waiting;
            }
            std::hint::spin_loop();
        }
        if start.elapsed() > SPIN_LIMIT {
            break;
        }
    }
    // A task handed over meanwhile is run before the slot is given up.
    if slot
        .state
        .compare_exchange(WAITING, IDLE, Ordering::AcqRel, Ordering::Acquire)
        .is_err()
    {
        run_task(slot);
        slot.state.store(IDLE, Ordering::Release);
    }
}

/// Runs the task of a slot whose state is [`TASK`], keeping a panic for the caller.
#[allow(unsafe_code)]
fn run_task(slot: &Slot) {
    // SAFETY: the state is TASK, so the caller wrote `task` before publishing it and waits for
    // the state to change before its borrow ends.
    let (task, k) = unsafe { *slot.task.get() };
    let run = std::panic::AssertUnwindSafe(|| unsafe { (*task)(k) });
    if let Err(payload) = std::panic::catch_unwind(run)
        && let Ok(mut p) = slot.panic.lock()
    {
        *p = Some(payload);
    }
}
