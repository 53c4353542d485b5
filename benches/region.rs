//! What `tissue_ecs::par::region` saves: steps made of one parallel region (32 tasks of 4 us) and
//! a serial stretch (30 us, like the schedule's serial systems), on 2 threads, with the region run
//! plainly and through `par::region` (which leaves a spinner on the idle worker). Prints the time
//! per step of each and the ideal (no overhead). Run: `cargo bench --bench region`.

use std::hint::black_box;
use std::time::Instant;

use rayon::prelude::*;

fn busy(us: f64) -> f64 {
    let t = Instant::now();
    let mut x = 1.0f64;
    while t.elapsed().as_secs_f64() * 1e6 < us {
        x = (x * 1.000_000_1).sqrt() + 0.5;
    }
    x
}

fn per_step(spinner: bool, steps: usize) -> f64 {
    let t = Instant::now();
    for _ in 0..steps {
        let work = || -> Vec<f64> { (0..32).into_par_iter().map(|_| busy(4.0)).collect() };
        let v = if spinner {
            tissue_ecs::par::region(work)
        } else {
            work()
        };
        black_box(v);
        black_box(busy(30.0));
    }
    t.elapsed().as_secs_f64() / steps as f64 * 1e6
}

fn main() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("pool");
    pool.install(|| {
        for round in 0..3 {
            let plain = per_step(false, 4000);
            let spun = per_step(true, 4000);
            println!(
                "round {round}: plain region {plain:.1} us per step, par::region {spun:.1} us (ideal {:.1})",
                32.0 * 4.0 / 2.0 + 30.0
            );
        }
    });
}
