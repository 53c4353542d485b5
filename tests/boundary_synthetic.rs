//! The boundary search's known answers, without the engine: a synthetic D_eff(K) with a known
//! crossing, log-normal scatter between runs of a known size and a per-run error bar of its own,
//! searched many times. Its 90% interval must contain the true crossing in 85-95% of searches,
//! and it must reach the target with fewer runs than a grid that gives intervals of the same
//! width (both analysed by the same estimator; the factor is printed).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tissue_ecs::boundary::{
    FluidSide, Observation, Scale, Settings, Stop, Target, decide, estimate,
};

/// The true crossing of search `seed`: log-uniform over 0.005 - 0.1, so that neither the search
/// nor the grid gains from where the line happens to fall.
fn k_star(seed: u64) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xABCD);
    0.005 * 20f64.powf(rng.random::<f64>())
}
/// Scatter between runs of ln D (unknown to the planner).
const TAU: f64 = 0.3;

/// log10 of the true D_eff, equal to 1e-3 at `k_star`: a tanh step with a tilt (curved in
/// log-log, odd about the crossing, -2 per decade there), the curvature of the
/// engine's Fig. 2D at 256 cells (the quadratic through the ratio's means at K_adh~ 0.025, 0.042
/// and 0.083: -1.85 per decade at the crossing, -1.2 per decade squared, steeper on the solid
/// side) flattening into a fluid plateau (-0.06 per decade) where the quadratic would turn, or
/// the measured means joined by straight lines ([`kinked`]).
fn log10_d(k: f64, k_star: f64, curve: Curve) -> f64 {
    let z = k.log10() - k_star.log10();
    match curve {
        Curve::Tanh => -3.0 - 0.6 * (z / 0.4).tanh() - 0.5 * z,
        Curve::Curved => {
            let q = |z: f64| -3.0 - 1.85 * z - 0.6 * z * z;
            if z >= -1.5 {
                q(z)
            } else {
                q(-1.5) - 0.06 * (z + 1.5)
            }
        }
        Curve::Kinked => kinked(z),
    }
}

/// Which true D_eff(K) a search runs on (see [`log10_d`]).
#[derive(Clone, Copy)]
enum Curve {
    Tanh,
    Curved,
    Kinked,
}

/// This page's Fig. 2D means at 256 cells (docs/validation/fig2_paper.csv, the ratio) as
/// (log10 K_adh~, log10 D_eff), joined by straight lines: a kink next to the crossing.
const MEANS: [(f64, f64); 7] = [
    (-4.081, -2.134),
    (-2.081, -2.220),
    (-1.602, -2.622),
    (-1.377, -2.979),
    (-1.201, -3.481),
    (-1.081, -3.624),
    (-0.602, -4.068),
];

/// The joined means, moved along K so that they cross 1e-3 at z = 0.
fn kinked(z: f64) -> f64 {
    let (a, b) = (MEANS[3], MEANS[4]);
    let u = a.0 + (a.1 + 3.0) / (a.1 - b.1) * (b.0 - a.0) + z;
    let k = MEANS
        .windows(2)
        .position(|w| u <= w[1].0)
        .unwrap_or(MEANS.len() - 2);
    let (p, q) = (MEANS[k], MEANS[k + 1]);
    p.1 + (u - p.0) / (q.0 - p.0) * (q.1 - p.1)
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// One synthetic run at `k`: between-run scatter TAU, a per-run error s (known to the run,
/// reported within +-30% of its true size) and the run's own noise of that size.
fn run(rng: &mut ChaCha8Rng, k: f64, k_star: f64, curve: Curve) -> Observation {
    let s = 0.15 * (1.0 + 0.5 * rng.random::<f64>());
    let ln_d =
        log10_d(k, k_star, curve) * std::f64::consts::LN_10 + TAU * normal(rng) + s * normal(rng);
    let value = ln_d.exp();
    let reported = s * (0.7 + 0.6 * rng.random::<f64>());
    Observation {
        x: k,
        value,
        se: value * reported,
    }
}

fn settings() -> Settings {
    Settings {
        // Fig. 2D's range of K_adh~, as a user who does not know where the line is would give.
        lo: 8.3e-5,
        hi: 0.25,
        scale: Scale::Log,
        threshold: 1e-3,
        fluid: FluidSide::Below,
        target: Target::Relative(0.1),
        level: 0.9,
        batch: 2,
        max_runs: 200,
        min_runs: 0,
    }
}

struct Outcome {
    k_star: f64,
    runs: usize,
    stop: Stop,
    interval: Option<(f64, f64)>,
}

fn search(seed: u64, s: &Settings, curve: Curve) -> Outcome {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let k_star = k_star(seed);
    let mut obs: Vec<Observation> = Vec::new();
    loop {
        let d = decide(s, &obs, None);
        if let Some(stop) = d.stop {
            let e = d.estimate;
            return Outcome {
                k_star,
                runs: obs.len(),
                stop,
                interval: e.and_then(|e| Some((e.low?, e.high?))),
            };
        }
        assert!(!d.round.is_empty());
        for p in d.round {
            assert!(p.x >= s.lo * (1.0 - 1e-12) && p.x <= s.hi * (1.0 + 1e-12));
            obs.push(run(&mut rng, p.x, k_star, curve));
        }
    }
}

/// What a set of searches gave: how many converged, how many intervals contain the true
/// crossing, lie wholly below it or above it, and the runs they took (sorted).
struct Tally {
    converged: usize,
    covered: usize,
    below: usize,
    above: usize,
    runs: Vec<usize>,
}

impl Tally {
    fn of(outcomes: &[Outcome]) -> Self {
        let count = |f: &dyn Fn(&Outcome) -> bool| outcomes.iter().filter(|o| f(o)).count();
        let mut runs: Vec<usize> = outcomes.iter().map(|o| o.runs).collect();
        runs.sort_unstable();
        Self {
            converged: count(&|o| o.stop == Stop::Converged),
            covered: count(&|o| {
                o.interval
                    .is_some_and(|(l, h)| l <= o.k_star && o.k_star <= h)
            }),
            below: count(&|o| o.interval.is_some_and(|(_, h)| h < o.k_star)),
            above: count(&|o| o.interval.is_some_and(|(l, _)| l > o.k_star)),
            runs,
        }
    }

    fn median(&self) -> usize {
        self.runs[self.runs.len() / 2]
    }

    fn mean(&self) -> f64 {
        self.runs.iter().sum::<usize>() as f64 / self.runs.len() as f64
    }
}

#[test]
fn the_search_covers_the_true_crossing_at_its_level_with_few_runs() {
    let s = settings();
    let n = 400;
    // Seeds the method was not tuned on.
    let outcomes: Vec<Outcome> = (0..n)
        .map(|seed| search(9000 + seed, &s, Curve::Tanh))
        .collect();
    let t = Tally::of(&outcomes);
    let (converged, covered, runs) = (t.converged, t.covered, &t.runs);
    let coverage = covered as f64 / n as f64;
    let (median_runs, mean_runs) = (t.median(), t.mean());
    eprintln!(
        "synthetic search: {converged}/{n} converged, 90% interval covers K* in {covered}/{n} = {coverage:.3}, runs median {median_runs} (quartiles {} - {}), mean {mean_runs:.1}",
        runs[n as usize / 4],
        runs[3 * n as usize / 4]
    );
    assert!(converged as f64 >= 0.95 * n as f64, "{converged} converged");
    assert!((0.85..=0.95).contains(&coverage), "coverage {coverage}");

    // The grid: G log-spaced points over the bracket, R runs each, the same estimator; the
    // smallest grid whose median interval is within the target.
    let grid_width = |g: usize, r: usize, seeds: u64| -> (f64, f64) {
        let mut widths = Vec::new();
        let mut hits = 0;
        for seed in 0..seeds {
            let mut rng = ChaCha8Rng::seed_from_u64(50_000 + seed);
            let truth = k_star(50_000 + seed);
            let mut obs = Vec::new();
            for j in 0..g {
                let k = s.lo * (s.hi / s.lo).powf(j as f64 / (g - 1) as f64);
                for _ in 0..r {
                    obs.push(run(&mut rng, k, truth, Curve::Tanh));
                }
            }
            let e = estimate(&s, &obs);
            let w = e
                .as_ref()
                .and_then(|e| e.relative_half_width())
                .unwrap_or(f64::INFINITY);
            if e.is_some_and(|e| {
                e.low.is_some_and(|l| l <= truth) && e.high.is_some_and(|h| h >= truth)
            }) {
                hits += 1;
            }
            widths.push(w);
        }
        widths.sort_by(f64::total_cmp);
        (widths[widths.len() / 2], hits as f64 / seeds as f64)
    };
    let mut best: Option<(usize, usize, usize, f64)> = None;
    for g in [5, 9, 13, 17, 25, 33, 49] {
        for r in 1..=12 {
            let (w, cov) = grid_width(g, r, 100);
            if w <= 0.1 {
                if best.is_none_or(|b| g * r < b.0) {
                    best = Some((g * r, g, r, cov));
                }
                break;
            }
        }
    }
    let (grid_runs, g, r, cov) = best.expect("some grid reaches the target");
    // Against the mean, which counts the searches that ran to their budget.
    let factor = grid_runs as f64 / mean_runs;
    eprintln!(
        "grid: {g} points x {r} runs = {grid_runs} runs for a median +-10% interval (coverage {cov:.2}); the search needs {factor:.1}x fewer"
    );
    // A grid analysed by the same local fit wastes only the runs outside the fit's window, so
    // over Fig. 2D's 3.5 decades the gain is about 3x (docs/model.md gives the measured figure).
    assert!(factor >= 2.0, "only {factor:.1}x fewer runs than the grid");
}

#[test]
fn a_bracket_that_does_not_bracket_fails_at_once_saying_which_way() {
    let mut s = settings();
    s.lo = 0.1;
    s.hi = 0.5;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut obs = Vec::new();
    let d = decide(&s, &obs, None);
    for p in d.round {
        obs.push(run(&mut rng, p.x, 0.045, Curve::Tanh));
    }
    let d = decide(&s, &obs, None);
    match d.stop {
        Some(Stop::Failed(why)) => {
            let why = why.to_string();
            assert!(why.contains("every run is solid"), "{why}");
            assert!(why.contains("lower the bracket's low end"), "{why}");
        }
        other => panic!("expected a failure, got {other:?}"),
    }
    assert_eq!(obs.len(), 2, "no run past the two ends");
}

#[test]
fn non_monotone_data_are_said_and_never_give_a_narrow_crossing() {
    // D_eff that falls through the threshold, rises back above it and falls again: two
    // crossings, 0.02 and 0.1 apart.
    let s = settings();
    let bumpy = |k: f64| -> f64 {
        let z = k.log10();
        -3.0 - 1.5 * (z - 0.02f64.log10()) * (z - 0.05f64.log10()) * (z - 0.1f64.log10()) * 20.0
    };
    let mut obs = Vec::new();
    for &k in &[
        0.005, 0.01, 0.015, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.1, 0.2, 0.5,
    ] {
        for _ in 0..3 {
            obs.push(Observation {
                x: k,
                value: 10f64.powf(bumpy(k)),
                se: 0.0,
            });
        }
    }
    let e = estimate(&s, &obs).expect("an estimate");
    assert!(!e.monotone, "{e:?}");
    assert!(!e.note.is_empty());
    let d = decide(&s, &obs, None);
    assert!(d.stop.is_none(), "never converged on such data");
}

/// The same with the curvature of the engine's own Fig. 2D, which a local line does not
/// follow: the coverage it reaches is printed and must stay above 80% (the shortfall from 90%
/// is the curvature's bias, docs/model.md 6.2).
#[test]
fn with_the_measured_curvature_the_search_still_covers() {
    let s = settings();
    let n = 400;
    let outcomes: Vec<Outcome> = (0..n)
        .map(|seed| search(20_000 + seed, &s, Curve::Curved))
        .collect();
    let t = Tally::of(&outcomes);
    let (converged, covered, below, above) = (t.converged, t.covered, t.below, t.above);
    let (mean, coverage) = (t.mean(), covered as f64 / n as f64);
    eprintln!(
        "measured curvature: {converged}/{n} converged, 90% interval covers K* in {covered}/{n} = {coverage:.3} (misses: {below} below K*, {above} above), runs median {} mean {mean:.1}",
        t.median()
    );
    assert!(coverage >= 0.80, "coverage {coverage}");
}

/// One run a round (a one-core machine) and four (a small cluster) also converge and cover.
#[test]
fn other_round_sizes_converge_and_cover() {
    for batch in [1, 4] {
        let mut s = settings();
        s.batch = batch;
        let n = 200;
        let outcomes: Vec<Outcome> = (0..n)
            .map(|seed| search(30_000 + seed, &s, Curve::Curved))
            .collect();
        let t = Tally::of(&outcomes);
        let (converged, covered, mean) = (t.converged, t.covered, t.mean());
        eprintln!(
            "batch {batch}: {converged}/{n} converged, coverage {covered}/{n}, runs median {} mean {mean:.1}",
            t.median()
        );
        assert!(
            converged as f64 >= 0.9 * n as f64,
            "batch {batch}: {converged} converged"
        );
        assert!(
            covered as f64 >= 0.8 * n as f64,
            "batch {batch}: coverage {covered}"
        );
    }
}

/// The bias a kink at the line gives a local line (docs/model.md 6.2): prints the coverage.
/// `cargo test --release --test boundary_synthetic -- --ignored --nocapture`.
#[test]
#[ignore = "a measurement, not a check: run with --ignored"]
fn a_kink_at_the_line_biases_the_interval() {
    let s = settings();
    let n = 400;
    let outcomes: Vec<Outcome> = (0..n)
        .map(|seed| search(20_000 + seed, &s, Curve::Kinked))
        .collect();
    let t = Tally::of(&outcomes);
    let (converged, covered, below) = (t.converged, t.covered, t.below);
    eprintln!(
        "kinked curve: {converged}/{n} converged, coverage {covered}/{n}, {below} intervals below K*"
    );
}
