//! The block pair kernel alone on a frozen tissue: a relaxed paper tissue (256 cells x 50 beads,
//! box 46, K_adh~ of Fig. 2's line), the step's pair forces per cell group
//! (`kernels::pair_forces_blocks`) at the processor's vector level against the portable code
//! (`kernels::pair_forces_blocks_scalar`), one thread, alternated in one process. The positions
//! are packed once: only the kernel is timed.
//!
//! Run: `cargo bench --bench block_kernel` (rounds and calls per timing: `BLOCK_ROUNDS`,
//! `BLOCK_CALLS`; `BLOCK_LEVEL=avx2` caps the level; `BLOCK_CELLS=4096` times a larger tissue
//! at the same density). Prints the blocks' make-up (partners per
//! bead, the share taken once, the share with no lane inside the cut-off), each path's median
//! time per call with its cycles per bead and per computed partner at the nominal clock, and the
//! ratio per round with quartiles, and the time to derive the blocks from the list (what the step
//! repeats after every list build; `RAYON_NUM_THREADS=1` for one thread).

use std::time::Instant;

use tissue_ecs::kernels::{self, GroupBlocks};
use tissue_ecs::scene::LoadedScene;
use tissue_ecs::sim::Simulation;
use tissue_ecs::tissue::{Beads, StepParams, Workspace};

fn relaxed_tissue(cells: u32) -> Simulation {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/fig2_paper.ron");
    // Other sizes at the paper's density: the box grows with sqrt(cells).
    let side = 46.0 * (f64::from(cells) / 256.0).sqrt();
    let sets = [
        "sweep=None".to_string(),
        "params.k_adh_tilde=0.042".to_string(),
        format!("cells.count={cells}"),
        format!("box.side={side}"),
    ];
    let scene = LoadedScene::from_file(path, &sets).expect("scene");
    let mut sim = Simulation::new(&scene, None, false).expect("setup");
    // Relaxed in the passive stage: the contacts of a confluent tissue.
    assert!(sim.advance(20_000, false).is_none());
    sim
}

/// Median and quartiles.
fn quartiles(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    (q(0.5), q(0.25), q(0.75))
}

fn main() {
    let env = |k: &str, d: usize| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let (rounds, calls) = (env("BLOCK_ROUNDS", 10), env("BLOCK_CALLS", 200));
    if std::env::var("BLOCK_LEVEL").is_ok_and(|v| v == "avx2") {
        tissue_ecs::simd::set_max_level(tissue_ecs::simd::Level::Avx2);
    }
    let mut sim = relaxed_tissue(env("BLOCK_CELLS", 256) as u32);
    let beads = sim.world.resource::<Beads>().clone();
    let StepParams { law, .. } = *sim.world.resource::<StepParams>();
    let ws = sim.world.resource_mut::<Workspace>().into_inner();
    let (list, groups, layout) = (&ws.list, &ws.groups, beads.layout());
    let n = beads.len();
    let mut blocks = GroupBlocks::default();
    blocks.rebuild(list, layout, groups);
    let mut pos = Vec::new();
    list.pack_positions(&beads.x, &beads.y, &mut pos);
    let rc2 = law.rc_adh * law.rc_adh;
    let (mut mutual, mut skipped) = (0usize, 0usize);
    for g in 0..blocks.groups() {
        for (first, live, m, o) in blocks.of_group(g) {
            mutual += m.len();
            for &j in m.iter().chain(o) {
                let pj = pos[j as usize];
                let inside = (first..first + live).any(|i| {
                    let (dx, dy) = (pj[0] - pos[i][0], pj[1] - pos[i][1]);
                    dx * dx + dy * dy < rc2
                });
                skipped += usize::from(!inside);
            }
        }
    }
    let entries = blocks.len();
    let computed = entries - skipped;
    println!(
        "{n} beads in {} groups, {} blocks; list {:.2} entries per bead; {:.2} block partners per bead, {:.2} taken once, {:.2} with no lane inside (skipped); level {}, {} code",
        groups.len(),
        blocks.blocks(),
        list.len() as f64 / n as f64,
        entries as f64 / n as f64,
        mutual as f64 / entries as f64,
        skipped as f64 / entries as f64,
        tissue_ecs::simd::level().name(),
        tissue_ecs::simd::pair_kernel_name()
    );
    type Kernel =
        fn(&[[f64; 2]], &GroupBlocks, usize, &kernels::PairLaw, usize, (&mut [f64], &mut [f64]));
    let (mut fx, mut fy) = (vec![0.0; n], vec![0.0; n]);
    let mut time = |kernel: Kernel| {
        let t = Instant::now();
        for _ in 0..calls {
            fx.fill(0.0);
            fy.fill(0.0);
            for (g, cells) in groups.iter().enumerate() {
                let a = layout.starts[cells.start] as usize;
                let b = layout.starts[cells.end] as usize;
                kernel(&pos, &blocks, g, &law, a, (&mut fx[a..b], &mut fy[a..b]));
            }
        }
        t.elapsed().as_secs_f64() / calls as f64
    };
    let (mut vector, mut portable, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..rounds {
        let v = time(kernels::pair_forces_blocks);
        let p = time(kernels::pair_forces_blocks_scalar);
        vector.push(v);
        portable.push(p);
        ratio.push(p / v);
    }
    let mhz: f64 = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("cpu MHz"))
                .and_then(|l| l.split(':').nth(1))
                .and_then(|v| v.trim().parse().ok())
        })
        .unwrap_or(f64::NAN);
    for (name, times) in [("vector", vector), ("portable", portable)] {
        let (t, ..) = quartiles(times);
        println!(
            "{name:8} {:8.1} us per call: {:5.1} cycles per bead, {:5.1} per computed partner at {mhz:.0} MHz",
            t * 1e6,
            t * mhz * 1e6 / n as f64,
            t * mhz * 1e6 / computed as f64
        );
    }
    // The blocks' derivation from the list, which the step repeats after every list build.
    let mut rebuilds = Vec::new();
    for _ in 0..rounds {
        let t = Instant::now();
        for _ in 0..calls / 10 {
            blocks.rebuild(list, layout, groups);
        }
        rebuilds.push(t.elapsed().as_secs_f64() / (calls / 10) as f64);
    }
    let (r, ..) = quartiles(rebuilds);
    println!(
        "rebuild  {:8.1} us per call: {:5.1} ns per bead, on {} thread(s)",
        r * 1e6,
        r * 1e9 / n as f64,
        rayon::current_num_threads()
    );
    let (m, lo, hi) = quartiles(ratio);
    println!("portable / vector over {rounds} rounds of {calls} calls: {m:.3} ({lo:.3}-{hi:.3})");
}
