//! Dynamics with known answers (docs/model.md 7): the isolated cell (Young-Laplace), an active
//! cell's speed, the active-Brownian MSD, the centre-of-mass frame, and determinism.

mod common;

use tissue_ecs::geometry;
use tissue_ecs::output::Tables;
use tissue_ecs::params::Params;
use tissue_ecs::scene::{Frame, LoadedScene};
use tissue_ecs::schedule::StepSet;
use tissue_ecs::sim::{Simulation, WorldConfig};
use tissue_ecs::tissue::{Beads, CellId, Polarity, StepParams, StepState, Workspace};

fn scene(text: &str) -> LoadedScene {
    LoadedScene::from_text("test.ron".into(), text, &[]).expect("valid scene")
}

fn check_regular_polygon(beads: &Beads, p: &Params, m: u32) {
    let (x, y) = beads.ring(0);
    let expected = p.isolated_bond_length(m);
    assert!((expected - 0.265_568).abs() < 5e-7, "formula: {expected}");
    for i in 0..x.len() {
        let j = (i + 1) % x.len();
        let l = (x[j] - x[i]).hypot(y[j] - y[i]);
        assert!(
            ((l - expected) / expected).abs() < 1e-6,
            "bond {i}: {l} vs {expected}"
        );
    }
    let s = geometry::shape_index(x, y);
    let s_exact = geometry::regular_polygon_shape_index(m);
    assert!((s - s_exact).abs() < 1e-6, "shape index {s} vs {s_exact}");
    assert!((s_exact - 3.5472).abs() < 1e-4);
}

#[test]
fn isolated_cell_relaxes_to_the_young_laplace_polygon() {
    let s = scene(
        "(seed: 3, box: Periodic(side: 12.0), cells: Random(count: 1, beads: 50),
          stages: [Passive(steps: 20000)])",
    );
    let mut sim = Simulation::new(&s, None, false).unwrap();
    let report = sim.run(&mut |_| {}).unwrap();
    assert!(report.fault.is_none(), "{:?}", report.fault);
    check_regular_polygon(sim.world.resource::<Beads>(), &s.params, 50);
}

#[test]
fn jittered_isolated_cell_also_becomes_regular() {
    let s = scene(
        "(seed: 4, box: Periodic(side: 12.0), cells: Random(count: 1, beads: 50, jitter: 0.3),
          stages: [Passive(steps: 40000)])",
    );
    let mut sim = Simulation::new(&s, None, false).unwrap();
    sim.run(&mut |_| {}).unwrap();
    check_regular_polygon(sim.world.resource::<Beads>(), &s.params, 50);
}

fn isolated_cells(per_side: usize, p: &Params, theta: impl Fn(usize) -> f64) -> Simulation {
    let conf = common::lattice_of_rings(per_side, 3.0, 10, 0.2, theta);
    let side = 3.0 * per_side as f64;
    Simulation::with_config(conf, &WorldConfig::uniform(p, side, 0.2), Tables::new(None)).unwrap()
}

fn centres(sim: &Simulation) -> Vec<(f64, f64)> {
    let b = sim.world.resource::<Beads>();
    (0..b.cells())
        .map(|a| {
            let (x, y) = b.ring(a);
            geometry::centre(x, y)
        })
        .collect()
}

#[test]
fn single_active_cell_moves_at_v0_along_its_polarity() {
    let p = Params {
        d_r: 0.0,
        ..Params::default()
    };
    let mut sim = isolated_cells(1, &p, |_| 0.7);
    sim.world.resource_mut::<StepParams>().frame = Frame::Lab;
    sim.advance(3000, false); // inflate to the regular polygon first
    let before = centres(&sim)[0];
    let steps = 2000;
    sim.advance(steps, true);
    let after = centres(&sim)[0];
    let t = steps as f64 * p.dt;
    let (ex, ey) = (p.v0() * t * 0.7f64.cos(), p.v0() * t * 0.7f64.sin());
    let (dx, dy) = (after.0 - before.0, after.1 - before.1);
    assert!(
        (dx - ex).abs() < 1e-9 && (dy - ey).abs() < 1e-9,
        "moved ({dx}, {dy}), expected ({ex}, {ey})"
    );
}

#[test]
fn centre_of_mass_frame_keeps_the_centre_of_mass_fixed() {
    let p = Params::default();
    let mut sim = isolated_cells(4, &p, |a| a as f64);
    let com = |sim: &Simulation| {
        let b = sim.world.resource::<Beads>();
        (
            b.x.iter().sum::<f64>() / b.len() as f64,
            b.y.iter().sum::<f64>() / b.len() as f64,
        )
    };
    let before = com(&sim);
    sim.advance(2000, true);
    let after = com(&sim);
    assert!((after.0 - before.0).abs() < 1e-10 && (after.1 - before.1).abs() < 1e-10);
    // ... while the cells themselves do move.
    let c = centres(&sim);
    assert!(
        c.iter()
            .any(|&(x, _)| (x - 1.5).abs() > 0.1 && (x - 4.5).abs() > 0.1)
    );
}

/// Isolated active cells (no pair forces) are active Brownian particles:
/// MSD(t) = 4 D0 (t - tau (1 - exp(-t / tau))), tau = 1 / D_r, D0 = v0^2 / (2 D_r).
/// 400 cells, seed fixed, time-origin averaged; tolerance 10% (about 4 standard errors).
#[test]
fn isolated_active_cells_follow_the_active_brownian_msd() {
    let p = Params {
        d_r: 5.0,
        k_rep: 0.0,
        k_adh: 0.0,
        ..Params::default()
    };
    let mut sim = isolated_cells(20, &p, |a| 0.37 * a as f64);
    sim.world.resource_mut::<StepParams>().frame = Frame::Lab;
    sim.advance(2000, false);
    let mut track = vec![centres(&sim)];
    let sample = 100;
    for _ in 0..200 {
        assert!(sim.advance(sample, true).is_none());
        track.push(centres(&sim));
    }
    let tau = 1.0 / p.d_r;
    for lag_samples in [10usize, 20, 50] {
        let (mut sum, mut count) = (0.0, 0usize);
        for t0 in 0..track.len() - lag_samples {
            for (a, b) in track[t0].iter().zip(&track[t0 + lag_samples]) {
                let (dx, dy) = (b.0 - a.0, b.1 - a.1);
                sum += dx * dx + dy * dy;
                count += 1;
            }
        }
        let msd = sum / count as f64;
        let t = (lag_samples as u64 * sample) as f64 * p.dt;
        let expected = 4.0 * p.d0() * (t - tau * (1.0 - (-t / tau).exp()));
        let rel = (msd - expected).abs() / expected;
        assert!(
            rel < 0.10,
            "lag {t}: MSD {msd} vs {expected} ({:.1}%)",
            100.0 * rel
        );
    }
}

const DENSE: &str = "(seed: SEED, box: Periodic(side: 32.5),
    cells: Random(count: 128, beads: 50),
    params: (k_adh: 30.0),
    stages: [Passive(steps: 1500), Active(steps: 1500)],
    output: (frames: (trigger: Periodic(period: 500)), observables: Periodic(period: 250)))";

fn run_in_pool(
    threads: usize,
    seed: u64,
    out: Option<&std::path::Path>,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let s = scene(&DENSE.replace("SEED", &seed.to_string()));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut sim = Simulation::new(&s, out, false).unwrap();
        let r = sim.run(&mut |_| {}).unwrap();
        assert!(r.fault.is_none(), "{:?}", r.fault);
        let mut q = sim.world.query::<(&CellId, &Polarity)>();
        let mut theta: Vec<(u32, f64)> = q.iter(&sim.world).map(|(c, p)| (c.0, p.theta)).collect();
        theta.sort_by_key(|t| t.0);
        let b = sim.world.resource::<Beads>();
        (
            b.x.clone(),
            b.y.clone(),
            theta.into_iter().map(|t| t.1).collect(),
        )
    })
}

#[test]
fn same_seed_gives_identical_results_with_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("one"), dir.path().join("two"));
    let one = run_in_pool(1, 11, Some(&a));
    let two = run_in_pool(2, 11, Some(&b));
    let n = one.0.len();
    assert!(
        n >= 4 * tissue_ecs::tissue::force_group_beads(n)
            && n >= 4 * tissue_ecs::tissue::BEAD_CHUNK,
        "several force groups and Euler chunks"
    );
    assert_eq!(one, two);
    let fa = tissue_ecs::output::read_table(&a.join("frames")).unwrap();
    let fb = tissue_ecs::output::read_table(&b.join("frames")).unwrap();
    assert_eq!(fa.iter().map(|b| b.num_rows()).sum::<usize>(), 7 * 6400);
    assert_eq!(fa, fb, "frames differ between thread counts");
    let other = run_in_pool(2, 12, None);
    assert_ne!(
        one.0, other.0,
        "a different seed must give a different tissue"
    );
}

/// Per-cell overrides: two isolated cells, one with a higher pressure, each relaxes to its own
/// Young-Laplace bond length.
#[test]
fn per_cell_pressure_override_gives_each_cell_its_own_young_laplace_size() {
    let s = scene(
        "(seed: 9, box: Periodic(side: 16.0), cells: Random(count: 2, beads: 40, radius: 0.8),
          overrides: [(first: 1, count: 1, pressure: 40.0)],
          stages: [Passive(steps: 20000)])",
    );
    let mut sim = Simulation::new(&s, None, false).unwrap();
    sim.run(&mut |_| {}).unwrap();
    let b = sim.world.resource::<Beads>();
    for (cell, pressure) in [(0usize, 25.0), (1, 40.0)] {
        let p = Params {
            pressure,
            ..s.params
        };
        let expected = p.isolated_bond_length(40);
        let (x, y) = b.ring(cell);
        let mean = geometry::perimeter(x, y) / 40.0;
        assert!(
            ((mean - expected) / expected).abs() < 1e-6,
            "cell {cell}: {mean} vs {expected}"
        );
    }
}

#[test]
fn crowded_placement_is_a_clear_error() {
    let mut r = common::rng(1);
    let e = tissue_ecs::init::random_circles(
        &mut r,
        10.0,
        &tissue_ecs::init::Circles {
            count: 40,
            beads: 10,
            radius: 1.0,
            gap: 0.1,
            jitter: 0.0,
            walls: false,
            placement: tissue_ecs::init::Placement::Uniform,
        },
    )
    .unwrap_err();
    let m = e.to_string();
    assert!(
        m.contains("could place only") && m.contains("of 40 cells"),
        "{m}"
    );
}

/// The published code's placement: 256 centres in [1.05, sqrt(7.3 * 256) = 43.23]^2 of the 46
/// box, so the strips beyond 43.23 on two edges start empty, and every pair is 2 r + 0.2 apart
/// (tested without the periodic images, which at this size never come closer).
#[test]
fn the_published_placement_leaves_a_strip_empty_and_ignores_images() {
    let mut r = common::rng(3);
    let conf = tissue_ecs::init::random_circles(
        &mut r,
        46.0,
        &tissue_ecs::init::Circles {
            count: 256,
            beads: 50,
            radius: 1.0,
            gap: 0.2,
            jitter: 0.0,
            walls: false,
            placement: tissue_ecs::init::Placement::Published,
        },
    )
    .unwrap();
    let centres: Vec<(f64, f64)> = (0..256)
        .map(|a| {
            let s = conf.ring_start[a] as usize..conf.ring_start[a + 1] as usize;
            tissue_ecs::geometry::centre(&conf.x[s.clone()], &conf.y[s])
        })
        .collect();
    let hi = (7.3f64 * 256.0).sqrt();
    for &(x, y) in &centres {
        assert!(
            (1.05..=hi).contains(&x) && (1.05..=hi).contains(&y),
            "({x}, {y})"
        );
    }
    for i in 0..256 {
        for j in 0..i {
            let d = (centres[i].0 - centres[j].0).hypot(centres[i].1 - centres[j].1);
            assert!(d >= 2.2 - 1e-9, "cells {i} and {j} {d} apart");
        }
    }
    // The strip along the far edges is empty at the start.
    assert!(centres.iter().all(|&(x, y)| x <= hi && y <= hi));
}

/// The Hilbert index is a walk: on grids of 1 to 64 squares a side it numbers every square once,
/// from `(0, 0)` to `(grid - 1, 0)`, and consecutive squares share a side.
#[test]
fn the_hilbert_index_walks_the_grid_square_by_square() {
    for grid in [1u32, 2, 4, 8, 64] {
        let mut at = vec![None; (grid * grid) as usize];
        for x in 0..grid {
            for y in 0..grid {
                let d = tissue_ecs::init::hilbert_index(grid, x, y) as usize;
                assert!(at[d].is_none(), "grid {grid}: index {d} twice");
                at[d] = Some((x, y));
            }
        }
        let at: Vec<(u32, u32)> = at.into_iter().map(Option::unwrap).collect();
        assert_eq!((at[0], at[at.len() - 1]), ((0, 0), (grid - 1, 0)));
        for w in at.windows(2) {
            let step = w[0].0.abs_diff(w[1].0) + w[0].1.abs_diff(w[1].1);
            assert_eq!(step, 1, "grid {grid}: {:?} to {:?}", w[0], w[1]);
        }
    }
}

/// Random placement numbers the cells along the Hilbert curve: runs of 32 consecutive cells
/// (a force group at the paper size) are compact patches, their centres within a few cell
/// diameters of their mean (a strip across the box would span half its side).
#[test]
fn random_placement_numbers_cells_in_compact_patches() {
    let side = 92.0;
    let conf = tissue_ecs::init::random_circles(
        &mut common::rng(3),
        side,
        &tissue_ecs::init::Circles {
            count: 1024,
            beads: 10,
            radius: 1.0,
            gap: 0.2,
            jitter: 0.0,
            walls: false,
            placement: tissue_ecs::init::Placement::Uniform,
        },
    )
    .unwrap();
    let centres: Vec<(f64, f64)> = conf
        .ring_start
        .windows(2)
        .map(|r| {
            let (a, b) = (r[0] as usize, r[1] as usize);
            let m = (b - a) as f64;
            (
                conf.x[a..b].iter().sum::<f64>() / m,
                conf.y[a..b].iter().sum::<f64>() / m,
            )
        })
        .collect();
    let mut widest: f64 = 0.0;
    for run in centres.chunks(32) {
        let m = run.len() as f64;
        let (mx, my) = run
            .iter()
            .fold((0.0, 0.0), |a, c| (a.0 + c.0 / m, a.1 + c.1 / m));
        let r = run
            .iter()
            .map(|c| (c.0 - mx).hypot(c.1 - my))
            .fold(0.0, f64::max);
        widest = widest.max(r);
    }
    // 32 cells of area 8.3 cover a disc of radius 9.2; a Hilbert patch is at most a 2:1 block.
    assert!(
        widest < 16.0,
        "a run of 32 cells spans {widest} from its centre"
    );
}

/// Final bead positions of `text` run on two threads, with the force pass and the Euler step
/// fused into one parallel pass (the default) or as separate systems. On a processor with
/// AVX-512 the fused pass runs the ring kernel and the Euler step compiled for it
/// (`tissue_ecs::simd`) and the separate systems the portable code, so equal bits also show that
/// the vector builds compute the same thing.
fn final_positions(text: &str, fused: bool) -> (Vec<f64>, Vec<f64>, [u64; 2]) {
    final_positions_nudged(text, fused, 0)
}

/// [`final_positions`] (with the step statistics), with the beads moved by 0 to 0.008 in x from outside the schedule every
/// `nudge` steps (never if 0): the fused pass keeps the packed positions it moved the beads to between
/// steps, and must see such a change.
fn final_positions_nudged(text: &str, fused: bool, nudge: u64) -> (Vec<f64>, Vec<f64>, [u64; 2]) {
    let s = scene(text);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    pool.install(|| {
        let mut sim = Simulation::new(&s, None, false).unwrap();
        assert!(sim.world.resource::<StepParams>().fused, "fused by default");
        sim.world.resource_mut::<StepParams>().fused = fused;
        if nudge == 0 {
            let r = sim.run(&mut |_| {}).unwrap();
            assert!(r.fault.is_none(), "{:?}", r.fault);
        } else {
            for _ in 0..10 {
                assert!(sim.advance(nudge, true).is_none());
                let mut beads = sim.world.resource_mut::<Beads>();
                for (i, x) in beads.x.iter_mut().enumerate() {
                    *x += 0.002 * (i % 5) as f64;
                }
            }
        }
        let b = sim.world.resource::<Beads>();
        // The last step's largest move and the largest drift since the list build, as bits.
        let state = sim.world.resource::<StepState>();
        let stats = [
            state.last_max_step.to_bits(),
            state.max_drift_squared.to_bits(),
        ];
        (b.x.clone(), b.y.clone(), stats)
    })
}

#[test]
fn fused_force_and_euler_pass_matches_the_separate_systems() {
    // Centre-of-mass frame in a periodic box (the mean force is subtracted), and the lab frame
    // with rigid walls (beads near a wall are frozen).
    let periodic = DENSE.replace("SEED", "5");
    let walls = "(seed: 4, box: Rigid(side: 12.0), cells: Random(count: 24, beads: 20, radius: 0.7),
        params: (k_adh: 3.0, f_mot: 0.5, d_r: 1.0), stages: [Passive(steps: 500), Active(steps: 3000)])";
    for text in [periodic.as_str(), walls] {
        let fused = final_positions(text, true);
        let separate = final_positions(text, false);
        assert_eq!(
            fused, separate,
            "fused and separate passes differ for {text}"
        );
    }
    // Beads moved from outside the schedule between steps: the fused pass must not reuse the
    // positions it packed.
    let nudged = final_positions_nudged(&periodic, true, 37);
    assert_eq!(nudged, final_positions_nudged(&periodic, false, 37));
    // A system between the forces and the step turns the fusion off; an observer does not.
    let mut sim = Simulation::new(&scene(&DENSE.replace("SEED", "1")), None, false).unwrap();
    sim.add_systems(StepSet::Observe, || {});
    assert!(sim.world.resource::<StepParams>().fused);
    sim.add_systems(StepSet::Forces, || {});
    assert!(!sim.world.resource::<StepParams>().fused);
}

/// The fused pass's streaming stores of the next packed positions (`STREAM_BEADS_PER_WORKER`,
/// used only for tissues beyond the caches) store the same values as its ordinary stores: the
/// threshold lowered to every tissue gives the same final positions and statistics, to the bit,
/// as the default (under which a tissue this small never streams) and as the separate systems.
/// Other tests in this binary may run meanwhile with the lowered threshold: the same bits is
/// what this test shows.
#[test]
fn streaming_stores_give_the_same_bits() {
    use std::sync::atomic::Ordering;
    use tissue_ecs::kernels::STREAM_BEADS_PER_WORKER;
    let text = DENSE.replace("SEED", "6");
    let default = STREAM_BEADS_PER_WORKER.load(Ordering::Relaxed);
    assert!(default > 10_000, "a small tissue streams by default");
    let cached = final_positions(&text, true);
    STREAM_BEADS_PER_WORKER.store(0, Ordering::Relaxed);
    let streamed = final_positions(&text, true);
    STREAM_BEADS_PER_WORKER.store(default, Ordering::Relaxed);
    assert_eq!(streamed, cached, "streaming stores changed the run");
    assert_eq!(streamed, final_positions(&text, false));
}

/// The list's references rounded to f32 (what the Euler step reads to measure drift) lie within
/// `ref_error` of the build's positions, and `ref_error` is the rounding's size (the largest
/// `|dx| + |dy|`, at most a relative 2^-24 of the coordinates), so the rebuild test's allowance for it is both safe and small.
#[test]
fn rounded_references_are_within_the_stated_error() {
    let mut sim = Simulation::new(&scene(&DENSE.replace("SEED", "7")), None, false).unwrap();
    assert!(sim.advance(300, true).is_none());
    let list = &sim.world.resource::<Workspace>().list;
    let state = sim.world.resource::<StepState>();
    assert!(state.list_builds > 0 && state.ref_x.len() == list.ref32_x.len());
    let mut largest = 0.0f64;
    let mut widest = 0.0f64;
    for i in 0..state.ref_x.len() {
        let (dx, dy) = (
            state.ref_x[i] - f64::from(list.ref32_x[i]),
            state.ref_y[i] - f64::from(list.ref32_y[i]),
        );
        let d = dx.hypot(dy);
        assert!(
            d <= list.ref_error,
            "bead {i}: {d} beyond {}",
            list.ref_error
        );
        largest = largest.max(dx.abs() + dy.abs());
        widest = widest.max(state.ref_x[i].abs() + state.ref_y[i].abs());
    }
    assert_eq!(
        largest, list.ref_error,
        "ref_error is the largest |dx| + |dy|"
    );
    assert!(
        list.ref_error > 0.0 && list.ref_error <= widest * 2f64.powi(-24),
        "ref_error {} for coordinates up to {widest}",
        list.ref_error
    );
}

/// The force pass's groups, as the simulation cuts them (`cell_groups` with
/// `force_group_beads`) from tissues of 50-bead cells: two from 32 to 64 cells, four from 65
/// cells to the paper size, at least eight above it up to 8 x 8192 beads.
#[test]
fn force_groups_leave_two_threads_something_to_balance() {
    use tissue_ecs::kernels::{RingLayout, cell_groups};
    use tissue_ecs::tissue::force_group_beads;
    for cells in 2..14_000u32 {
        let starts: Vec<u32> = (0..=cells).map(|a| 50 * a).collect();
        let beads = 50 * cells as usize;
        let size = force_group_beads(beads);
        let groups = cell_groups(RingLayout { starts: &starts }, size).len();
        assert!(
            (800..=8192).contains(&size),
            "{beads} beads: groups of {size}"
        );
        if (1600..=3200).contains(&beads) {
            assert!(groups == 2, "{beads} beads in {groups} groups of {size}");
        }
        if (3201..=12_800).contains(&beads) {
            assert!(groups == 4, "{beads} beads in {groups} groups of {size}");
        }
        if (12_801..=8 * 8192).contains(&beads) {
            assert!(groups >= 8, "{beads} beads in {groups} groups of {size}");
        }
    }
}
