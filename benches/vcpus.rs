//! Are the machine's two vCPUs two cores, or two hardware threads of one? Two loops that keep
//! one core's units busy, each timed alone and then with a copy running at the same time on
//! another thread (which the scheduler puts on the other vCPU of an otherwise idle machine):
//!
//! - *square roots*: many independent chains of `x = sqrt(x + c)`, bound by the square-root
//!   unit's throughput (the divider, which the pair kernels use);
//! - *multiply-adds*: many independent chains of `x = x * a + b`, bound by the floating-point
//!   pipes' throughput.
//!
//! On two cores each copy runs at about the speed of one alone (ratio near 1); on two hardware
//! threads of one core they share those units and each runs at about half. The figures of
//! `docs/performance.md` say which this machine is. Run with nothing else on the machine:
//! `cargo bench --bench vcpus` (`VCPU_SECONDS` per measurement, default 2).

use std::hint::black_box;
use std::time::{Duration, Instant};

const CHAINS: usize = 16;

/// `CHAINS` independent chains from `start(k)`, each stepped by `step` for `wall` seconds;
/// returns chain steps per second.
#[inline(always)]
fn chains(wall: Duration, start: impl Fn(usize) -> f64, step: impl Fn(f64) -> f64) -> f64 {
    let mut x: [f64; CHAINS] = std::array::from_fn(start);
    let (begin, mut steps) = (Instant::now(), 0u64);
    while begin.elapsed() < wall {
        for _ in 0..10_000 {
            for v in &mut x {
                *v = step(*v);
            }
        }
        steps += 10_000;
    }
    black_box(x);
    (steps * CHAINS as u64) as f64 / begin.elapsed().as_secs_f64()
}

/// Square-root chains `x = sqrt(x + c)`.
fn square_roots(wall: Duration) -> f64 {
    let c = black_box(0.75);
    chains(wall, |k| 1.0 + k as f64, |v| (v + c).sqrt())
}

/// Multiply-add chains `x = x a + b`.
fn multiply_adds(wall: Duration) -> f64 {
    let (a, b) = (black_box(0.999_999), black_box(1e-3));
    chains(wall, |k| k as f64, |v| v * a + b)
}

/// The loop alone, then two copies at once: the rate of one alone and the mean rate of the two.
fn alone_and_paired(f: fn(Duration) -> f64, wall: Duration) -> (f64, f64) {
    let alone = f(wall);
    let pair = std::thread::scope(|s| {
        let other = s.spawn(|| f(wall));
        let mine = f(wall);
        (mine + other.join().expect("the copy ran")) / 2.0
    });
    (alone, pair)
}

fn main() {
    let seconds: f64 = std::env::var("VCPU_SECONDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2.0);
    let wall = Duration::from_secs_f64(seconds);
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("{cpus} vCPUs available; {seconds} s per measurement");
    let mut verdicts = Vec::new();
    for (name, f) in [
        ("square roots", square_roots as fn(Duration) -> f64),
        ("multiply-adds", multiply_adds),
    ] {
        // Twice, alone first each time, so that a drift shows.
        for round in 0..2 {
            let (alone, paired) = alone_and_paired(f, wall);
            let ratio = paired / alone;
            println!(
                "{name}, round {round}: alone {alone:.3e} steps/s, each of two at once {paired:.3e}, ratio {ratio:.2}"
            );
            verdicts.push(ratio);
        }
    }
    let mean = verdicts.iter().sum::<f64>() / verdicts.len() as f64;
    println!(
        "mean ratio {mean:.2}: {}",
        if mean > 0.8 {
            "two cores (each copy runs about as fast as one alone)"
        } else if mean < 0.65 {
            "two hardware threads of one core (the copies share its units)"
        } else {
            "between: shared units, or other work on the machine; run again on an idle machine"
        }
    );
}
