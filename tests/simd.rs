//! The vector code of `tissue_ecs::simd`, at every level this processor supports (AVX-512, AVX2),
//! against the portable code it replaces, switched with `simd::set_max_level` (process-wide,
//! hence this test binary of its own, whose tests take turns at switching it: the other test
//! binaries never switch it, so their own checks of which code runs are not disturbed).

mod common;

use tissue_ecs::kernels::{
    GroupBlocks, PairLaw, cell_groups, pair_forces_blocks, pair_forces_blocks_scalar,
};
use tissue_ecs::neighbour::{CellList, NeighbourList, build_verlet_list};
use tissue_ecs::simd::{Level, set_max_level};

/// Held while a test caps the level or reads it: the tests of this binary run on several threads,
/// and the cap is the process's.
static LEVEL_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn level_lock() -> std::sync::MutexGuard<'static, ()> {
    LEVEL_LOCK
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The vector levels this processor supports (none on a processor without AVX2), after checking
/// that the highest one is what runs by default.
fn vector_levels() -> Vec<Level> {
    let lock = level_lock();
    assert_eq!(
        tissue_ecs::simd::level(),
        tissue_ecs::simd::detected_level(),
        "the default level is not the highest the processor supports"
    );
    drop(lock);
    let levels: Vec<Level> = tissue_ecs::simd::supported_levels()
        .into_iter()
        .filter(|&l| l != Level::Portable)
        .collect();
    if levels.is_empty() {
        eprintln!("no AVX2 or AVX-512 here: only the portable code runs");
    }
    levels
}

/// Runs `f` with the vector code capped at `level`, then lifts the cap again; one test at a
/// time.
fn at_level<T>(level: Level, f: impl FnOnce() -> T) -> T {
    let _lock = level_lock();
    set_max_level(level);
    let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    set_max_level(Level::Avx512);
    out.unwrap_or_else(|p| std::panic::resume_unwind(p))
}

#[test]
fn vector_list_build_gives_the_portable_list() {
    let levels = vector_levels();
    let side = 7.3;
    let build = |level: Level, x: &[f64], y: &[f64], cell: &[u32], radius: f64| {
        at_level(level, || {
            let mut list = NeighbourList::default();
            let mut bins = CellList::default();
            build_verlet_list(&mut list, &mut bins, x, y, cell, side, radius);
            list
        })
    };
    let mut entries = 0;
    for seed in 0..8 {
        for (n, radius) in [(900, 0.28), (2000, 0.48), (300, 1.1), (5, 0.48)] {
            let (mut x, mut y, cell) = common::scattered_beads(seed, n, 40, side);
            (x[1], y[1]) = (x[0], y[0]);
            let s = build(Level::Portable, &x, &y, &cell, radius);
            for &level in &levels {
                let v = build(level, &x, &y, &cell, radius);
                let ctx = format!("{level:?}: seed {seed} n {n} radius {radius}");
                assert_eq!(v.offsets, s.offsets, "{ctx}");
                assert_eq!(v.pairs, s.pairs, "{ctx}");
                assert_eq!(v.ghost_source, s.ghost_source, "{ctx}");
                let bits = |l: &NeighbourList| {
                    l.ghost_shift
                        .iter()
                        .map(|s| [s[0].to_bits(), s[1].to_bits()])
                        .collect::<Vec<_>>()
                };
                assert_eq!(bits(&v), bits(&s), "{ctx}");
                entries += v.len();
            }
        }
    }
    assert!(
        levels.is_empty() || entries > 50_000 * levels.len(),
        "only {entries} entries compared"
    );
}

/// The vector binning of a cell-list build puts every bead in the portable code's bin: beads
/// scattered over several box images, beads exactly on bin edges and box edges (and just below
/// them), far images (up to 2^40 box sides away), and non-finite coordinates, which both send to
/// bin 0 of their axis. Counts of 1 to 40 beads cover the vector loop's tail.
#[test]
fn vector_binning_gives_the_portable_bins() {
    let side = 7.3f64;
    let radius = 0.48f64;
    let bins = (side / radius).floor();
    let width = side / bins;
    let mut special = vec![
        0.0,
        -0.0,
        side,
        -side,
        width,
        3.0 * width,
        side - width,
        f64::from_bits(side.to_bits() - 1),
        f64::from_bits(width.to_bits() - 1),
        -f64::MIN_POSITIVE,
        1e-300,
        side * 2f64.powi(40) + 0.1,
        -side * 2f64.powi(40) - 0.1,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    special.extend((-30..30).map(|k| f64::from(k) * width));
    let levels = vector_levels();
    let sort = |level: Level, x: &[f64], y: &[f64]| {
        at_level(level, || {
            let mut bins = CellList::default();
            bins.build(x, y, &vec![0; x.len()], side, radius);
            (bins.start, bins.order)
        })
    };
    let mut compared = 0;
    for seed in 0..4 {
        let (mut x, mut y, _) = common::scattered_beads(seed, 2000, 1, side);
        for (k, &v) in special.iter().enumerate() {
            x[7 * k] = v;
            y[7 * k + 3] = v;
            (x[5 * k + 1000], y[5 * k + 1000]) = (v, special[(k + seed as usize) % special.len()]);
        }
        for n in (1..=40).chain([x.len()]) {
            let s = sort(Level::Portable, &x[..n], &y[..n]);
            for &level in &levels {
                let v = sort(level, &x[..n], &y[..n]);
                assert_eq!(v, s, "{level:?}: seed {seed}, {n} beads");
                compared += n;
            }
        }
    }
    assert!(levels.is_empty() || compared > 8000 * levels.len());
}

/// The block pair kernel of every vector level gives the portable kernel's bits onto existing
/// forces: rings of 1 to 13 beads (blocks of one to four live lanes), periodic images, groups of
/// one cell (every pair one-sided) to the whole tissue (every pair mutual but those through
/// images), a sparse list (radius 1: most partners with no lane inside the cut-off) and two
/// coincident beads.
#[test]
fn every_level_pair_kernel_gives_the_scalar_bits() {
    let levels = vector_levels();
    let p = tissue_ecs::params::Params {
        k_adh: 30.0,
        ..Default::default()
    };
    let law = PairLaw {
        k_rep: p.k_rep,
        rc_rep: p.rc_rep,
        k_adh: p.k_adh,
        rc_adh: p.rc_adh,
    };
    let side = 6.1;
    let mut compared = 0;
    for seed in 0..3 {
        let mut s = common::scattered_rings(40 + seed, 1200, side);
        // Two beads of different cells on top of each other: no force, by both codes.
        (s.x[5], s.y[5]) = (s.x[600], s.y[600]);
        assert_ne!(s.cell[5], s.cell[600]);
        let layout = s.layout();
        let n = s.x.len();
        for radius in [law.rc_adh + 0.2, 1.0] {
            let list = common::verlet_list(&s, side, radius);
            let mut pos = Vec::new();
            list.pack_positions(&s.x, &s.y, &mut pos);
            for target in [1, 20, n] {
                let groups = cell_groups(layout, target);
                let mut blocks = GroupBlocks::default();
                blocks.rebuild(&list, layout, &groups);
                let forces = |kernel: common::BlockKernel<PairLaw>| {
                    common::block_forces(&pos, &blocks, layout, &groups, &law, (0.5, -0.25), kernel)
                };
                let (sx, sy) = forces(pair_forces_blocks_scalar);
                for &level in &levels {
                    let (vx, vy) = at_level(level, || forces(pair_forces_blocks));
                    let ctx = format!("seed {seed}, radius {radius}, groups of {target}");
                    assert_eq!(first_difference(&vx, &sx), None, "{level:?}: {ctx}, x");
                    assert_eq!(first_difference(&vy, &sy), None, "{level:?}: {ctx}, y");
                    compared += blocks.len();
                }
            }
        }
    }
    assert!(
        levels.is_empty() || compared > 50_000 * levels.len(),
        "only {compared} block entries compared"
    );
}

/// A whole run (list builds, ring and pair kernels, fused Euler steps, on two threads) ends with
/// the same bits at every vector level as with the portable code.
#[test]
fn every_level_runs_to_the_portable_bits() {
    let levels = vector_levels();
    let text = "(seed: 9, box: Periodic(side: 32.5), cells: Random(count: 128, beads: 50),
        params: (k_adh: 30.0), stages: [Passive(steps: 600), Active(steps: 900)])";
    let scene = tissue_ecs::scene::LoadedScene::from_text("levels.ron".into(), text, &[]).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let run = |level: Level| {
        at_level(level, || {
            pool.install(|| {
                let mut sim = tissue_ecs::sim::Simulation::new(&scene, None, false).unwrap();
                let r = sim.run(&mut |_| {}).unwrap();
                assert!(r.fault.is_none(), "{level:?}: {:?}", r.fault);
                let b = sim.world.resource::<tissue_ecs::tissue::Beads>();
                (b.x.clone(), b.y.clone())
            })
        })
    };
    let (px, py) = run(Level::Portable);
    for &level in &levels {
        let (x, y) = run(level);
        assert_eq!(first_difference(&x, &px), None, "{level:?}, x");
        assert_eq!(first_difference(&y, &py), None, "{level:?}, y");
    }
}

/// The first index where `a` and `b` differ in bits, with both values (`None` if they agree).
fn first_difference(a: &[f64], b: &[f64]) -> Option<(usize, f64, f64)> {
    assert_eq!(a.len(), b.len());
    (0..a.len())
        .find(|&i| a[i].to_bits() != b[i].to_bits())
        .map(|i| (i, a[i], b[i]))
}
