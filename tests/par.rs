//! `par::fork` against what it promises: every share runs exactly once per call, whether it goes
//! to a waiting spinner or through rayon (more shares than workers, the first call of a pool, a
//! call right after a region), and a panic in any share reaches the caller after all shares
//! have finished, leaving the pool usable.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;
use tissue_ecs::par;

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

#[test]
fn fork_runs_every_share_once() {
    for threads in [1, 2, 3] {
        pool(threads).install(|| {
            let counts: Vec<AtomicUsize> = (0..6).map(|_| AtomicUsize::new(0)).collect();
            let calls = 3000;
            let mut expected = [0usize; 6];
            for call in 0..calls {
                // Shares from 1 to 6: fewer, as many and more than the pool's workers.
                let workers = 1 + call % 6;
                // A share that takes a few microseconds, so the others overlap it.
                let work = |k: usize| {
                    let s: u64 = (0..200u64).map(|i| (i * i) ^ k as u64).sum();
                    assert!(s > 0);
                    counts[k].fetch_add(1, Ordering::Relaxed);
                };
                par::fork(workers, &work);
                for e in &mut expected[..workers] {
                    *e += 1;
                }
                // Every share has finished by the time fork returns.
                for (k, c) in counts.iter().enumerate() {
                    assert_eq!(
                        c.load(Ordering::Relaxed),
                        expected[k],
                        "call {call}, share {k}"
                    );
                }
                if call % 7 == 0 {
                    // A rayon region in between stops the spinners, and the next fork finds
                    // none (or not yet new ones).
                    let s: u64 = par::region(|| (0..10_000u64).into_par_iter().sum());
                    assert_eq!(s, 10_000 * 9_999 / 2);
                }
            }
        });
    }
}

#[test]
fn fork_hands_on_a_panic_after_all_shares_finish() {
    pool(2).install(|| {
        let finished = AtomicUsize::new(0);
        for panicking in [0usize, 1, 0, 1] {
            // Spinners are waiting after a region, so share 1 goes to one.
            par::region(|| {});
            let work = |k: usize| {
                // Give the other share time to be mid-way when this one panics.
                std::thread::sleep(std::time::Duration::from_millis(2));
                if k == panicking {
                    panic!("share {k} fails");
                }
                finished.fetch_add(1, Ordering::SeqCst);
            };
            let before = finished.load(Ordering::SeqCst);
            let result = catch_unwind(AssertUnwindSafe(|| par::fork(2, &work)));
            let payload = result.expect_err("the panic of a share reaches the caller");
            let text = payload.downcast_ref::<&str>().copied().unwrap_or_default();
            let text = payload
                .downcast_ref::<String>()
                .map_or(text, String::as_str);
            assert_eq!(text, format!("share {panicking} fails"));
            assert_eq!(
                finished.load(Ordering::SeqCst),
                before + 1,
                "the other share finished before fork unwound"
            );
            // The pool and its spinners still work.
            let counts: Vec<AtomicUsize> = (0..2).map(|_| AtomicUsize::new(0)).collect();
            for _ in 0..100 {
                par::fork(2, &|k| {
                    counts[k].fetch_add(1, Ordering::Relaxed);
                });
            }
            assert!(counts.iter().all(|c| c.load(Ordering::Relaxed) == 100));
        }
    });
}
