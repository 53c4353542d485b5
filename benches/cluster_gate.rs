//! The gate of the cluster-pair kernel (issue: a force pass on ring segments): on a frozen,
//! relaxed paper tissue (256 cells x 50 beads, box 46, K_adh~ of Fig. 2's line), the pair forces
//! of today's path against a segment-by-bead prototype, one thread, alternated in one process.
//!
//! Today's path: pack the positions with their periodic ghosts, then every bead's sum over its
//! entries of the full Verlet list (each pair computed from both sides), the production leaf
//! (`kernels::pair_forces_range`, AVX-512 where the processor has it). The prototype: blocks of
//! four consecutive beads of a ring (the last block of a ring padded with far-away lanes), a
//! half list of block-to-bead pairs (a bead is a partner of a block only when its own block comes
//! later, so each bead pair is met once), per partner four separations, the cut-off as a blend,
//! the block's forces kept in registers and the partner's added once by a horizontal sum; periodic
//! images as a per-entry shift. Both are built from the same list, whose build is not timed.
//!
//! The step itself takes its pairs by cell group (`kernels::pair_forces_group`: a group's mutual
//! pairs once, +f and -f): timed too, in the same rotation.
//!
//! Run: `cargo bench --bench cluster_gate` (rotations and calls per timing: `GATE_PAIRS`,
//! `GATE_CALLS`; `GATE_SKIP=0` computes partners with no lane inside the cut-off instead of
//! skipping them). Prints each path's median time per call and its cycles per bead at the nominal
//! clock, the ratio per pair with quartiles, and the largest force difference relative to the
//! largest force (the prototype sums in another order).

use std::time::Instant;

use tissue_ecs::kernels::{self, PairBlock, PairLaw};
use tissue_ecs::neighbour::NeighbourList;
use tissue_ecs::scene::LoadedScene;
use tissue_ecs::sim::Simulation;
use tissue_ecs::tissue::{Beads, SimBox, StepParams, Workspace};

const LANES: usize = 4;

/// The prototype's data: blocks and their partners, made from the Verlet list.
struct Blocks {
    /// Per block, its first bead and its live lanes.
    first: Vec<u32>,
    live: Vec<u8>,
    /// Block positions, `LANES` per block (padding lanes far away).
    bx: Vec<f64>,
    by: Vec<f64>,
    /// Per block, `offsets[b] .. offsets[b + 1]` index `partner` and `shift`.
    offsets: Vec<u32>,
    partner: Vec<u32>,
    shift: Vec<u8>,
    /// The image shifts, `(sx, sy)` in units of the side: index `3 (sx + 1) + (sy + 1)`.
    shifts: [[f64; 2]; 9],
}

const FAR: f64 = 1e150;

impl Blocks {
    fn new(beads: &Beads, list: &NeighbourList, side: f64) -> Self {
        let n = beads.len();
        let mut block_of = vec![0u32; n];
        let (mut first, mut live) = (Vec::new(), Vec::new());
        for a in 0..beads.cells() {
            let r = beads.layout().range(a);
            let mut s = r.start;
            while s < r.end {
                let k = (r.end - s).min(LANES);
                block_of[s..s + k].fill(first.len() as u32);
                first.push(s as u32);
                live.push(k as u8);
                s += k;
            }
        }
        let mut shifts = [[0.0; 2]; 9];
        for sx in -1i32..=1 {
            for sy in -1i32..=1 {
                shifts[(3 * (sx + 1) + (sy + 1)) as usize] =
                    [f64::from(sx) * side, f64::from(sy) * side];
            }
        }
        let code = |s: [f64; 2]| -> u8 {
            let c = |v: f64| (v / side).round() as i32 + 1;
            (3 * c(s[0]) + c(s[1])) as u8
        };
        let mut per_block: Vec<Vec<(u32, u8)>> = vec![Vec::new(); first.len()];
        for i in 0..n {
            let b = block_of[i];
            for e in list.entries(i) {
                let (j, sh) = list.partner(e);
                if block_of[j] > b {
                    per_block[b as usize].push((j as u32, code(sh)));
                }
            }
        }
        let (mut offsets, mut partner, mut shift) = (vec![0u32], Vec::new(), Vec::new());
        for mut p in per_block {
            p.sort_unstable();
            p.dedup();
            for (j, s) in p {
                partner.push(j);
                shift.push(s);
            }
            offsets.push(partner.len() as u32);
        }
        let blocks = first.len();
        Self {
            first,
            live,
            bx: vec![FAR; LANES * blocks],
            by: vec![FAR; LANES * blocks],
            offsets,
            partner,
            shift,
            shifts,
        }
    }

    /// Copies the positions into the blocks (the per-step packing, as today's ghosts).
    fn pack(&mut self, x: &[f64], y: &[f64]) {
        for b in 0..self.first.len() {
            let (s, k) = (self.first[b] as usize, self.live[b] as usize);
            self.bx[LANES * b..LANES * b + k].copy_from_slice(&x[s..s + k]);
            self.by[LANES * b..LANES * b + k].copy_from_slice(&y[s..s + k]);
        }
    }
}

/// The prototype kernel: every block against its partners. `fx`, `fy` are zeroed and filled.
/// Compiled for AVX2 (as `tissue_ecs::simd`'s levels are), hence `unsafe` to call: the caller
/// checks the processor has it.
#[allow(unsafe_code)]
#[cfg_attr(target_arch = "x86_64", target_feature(enable = "avx2"))]
unsafe fn block_pairs<const SKIP: bool>(
    blocks: &Blocks,
    x: &[f64],
    y: &[f64],
    law: &PairLaw,
    fx: &mut [f64],
    fy: &mut [f64],
) {
    fx.fill(0.0);
    fy.fill(0.0);
    let (rr, ra) = (law.rc_rep, law.rc_adh);
    let ra2 = ra * ra;
    for b in 0..blocks.first.len() {
        let bx: [f64; LANES] = blocks.bx[LANES * b..LANES * b + LANES].try_into().unwrap();
        let by: [f64; LANES] = blocks.by[LANES * b..LANES * b + LANES].try_into().unwrap();
        let (mut ax, mut ay) = ([0.0f64; LANES], [0.0f64; LANES]);
        let range = blocks.offsets[b] as usize..blocks.offsets[b + 1] as usize;
        for e in range {
            let j = blocks.partner[e] as usize;
            let s = blocks.shifts[blocks.shift[e] as usize];
            let (xj, yj) = (x[j] + s[0], y[j] + s[1]);
            let (mut dx, mut dy, mut r2) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
            let mut inside = false;
            for l in 0..LANES {
                dx[l] = xj - bx[l];
                dy[l] = yj - by[l];
                r2[l] = dx[l] * dx[l] + dy[l] * dy[l];
                inside |= r2[l] <= ra2;
            }
            if SKIP && !inside {
                continue;
            }
            let (mut sx, mut sy) = (0.0, 0.0);
            for l in 0..LANES {
                let r = r2[l].sqrt();
                let rep = -law.k_rep * (rr - r);
                let adh = law.k_adh * (ra - r);
                let mag = if r < rr { rep } else { adh };
                let c = if r2[l] <= ra2 { mag / r } else { 0.0 };
                let (gx, gy) = (c * dx[l], c * dy[l]);
                ax[l] += gx;
                ay[l] += gy;
                sx += gx;
                sy += gy;
            }
            fx[j] -= sx;
            fy[j] -= sy;
        }
        let (s, k) = (blocks.first[b] as usize, blocks.live[b] as usize);
        for l in 0..k {
            fx[s + l] += ax[l];
            fy[s + l] += ay[l];
        }
    }
}

/// Zeroes `fx`, `fy` and hands `kernel` each cell group's index, first bead and its beads'
/// force slices, as the step's pass does.
fn per_group(
    groups: &[std::ops::Range<usize>],
    layout: tissue_ecs::kernels::RingLayout<'_>,
    (fx, fy): (&mut [f64], &mut [f64]),
    mut kernel: impl FnMut(usize, usize, (&mut [f64], &mut [f64])),
) {
    fx.fill(0.0);
    fy.fill(0.0);
    for (g, cells) in groups.iter().enumerate() {
        let (a, b) = (
            layout.starts[cells.start] as usize,
            layout.starts[cells.end] as usize,
        );
        kernel(g, a, (&mut fx[a..b], &mut fy[a..b]));
    }
}

fn relaxed_tissue() -> Simulation {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/fig2_paper.ron");
    let sets = [
        "sweep=None".to_string(),
        "params.k_adh_tilde=0.042".to_string(),
    ];
    let scene = LoadedScene::from_file(path, &sets).expect("scene");
    let mut sim = Simulation::new(&scene, None, false).expect("setup");
    // Relaxed in the passive stage: the contacts of a confluent tissue.
    assert!(sim.advance(20_000, false).is_none());
    sim
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let env = |k: &str, d: usize| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let (pairs, calls) = (env("GATE_PAIRS", 10), env("GATE_CALLS", 200));
    // Whether a partner with no lane inside the cut-off is skipped (a branch) or computed.
    let skip = env("GATE_SKIP", 1) == 1;
    if std::env::var("GATE_LEVEL").is_ok_and(|v| v == "avx2") {
        tissue_ecs::simd::set_max_level(tissue_ecs::simd::Level::Avx2);
    }
    let mut sim = relaxed_tissue();
    let beads = sim.world.resource::<Beads>().clone();
    let StepParams { law, .. } = *sim.world.resource::<StepParams>();
    let side = sim.world.resource::<SimBox>().side;
    let ws = sim.world.resource_mut::<Workspace>().into_inner();
    // The step runs the block kernel, so the group pairs are derived here.
    ws.pairs.sync(&ws.list, beads.layout(), &ws.groups);
    let list = &ws.list;
    let n = beads.len();
    let mut blocks = Blocks::new(&beads, list, side);
    let partners = blocks.partner.len();
    {
        blocks.pack(&beads.x, &beads.y);
        let ra2 = law.rc_adh * law.rc_adh;
        let mut skipped = 0;
        for b in 0..blocks.first.len() {
            for e in blocks.offsets[b] as usize..blocks.offsets[b + 1] as usize {
                let j = blocks.partner[e] as usize;
                let s = blocks.shifts[blocks.shift[e] as usize];
                let (xj, yj) = (beads.x[j] + s[0], beads.y[j] + s[1]);
                let inside = (0..LANES).any(|l| {
                    let (dx, dy) = (xj - blocks.bx[LANES * b + l], yj - blocks.by[LANES * b + l]);
                    dx * dx + dy * dy <= ra2
                });
                skipped += usize::from(!inside);
            }
        }
        eprintln!(
            "prototype entries {partners}, skipped {:.2}",
            skipped as f64 / partners as f64
        );
    }
    eprintln!(
        "{n} beads, {} blocks of {LANES}; Verlet list {:.2} entries per bead; {:.2} block-bead pairs per bead",
        blocks.first.len(),
        list.len() as f64 / n as f64,
        partners as f64 / n as f64
    );
    // Today's path, one thread.
    let (mut fx0, mut fy0) = (vec![0.0; n], vec![0.0; n]);
    let mut pos = Vec::new();
    let mut block = PairBlock::default();
    let mut today = |fx: &mut [f64], fy: &mut [f64]| {
        list.pack_positions(&beads.x, &beads.y, &mut pos);
        kernels::pair_forces_range(&pos, list, &law, 0..n, &mut block, fx, fy);
    };
    // The production step's pair path: per cell group, its mutual pairs once (+f and -f) and
    // its one-sided entries (`kernels::pair_forces_group`, inside `forces_and_euler`).
    let (groups, layout, group_pairs) = (&ws.groups, beads.layout(), &ws.pairs);
    assert_eq!(
        group_pairs.groups(),
        groups.len(),
        "group pairs are current"
    );
    let mut pos2 = Vec::new();
    let mut block2 = PairBlock::default();
    let mut production = |fx: &mut [f64], fy: &mut [f64]| {
        list.pack_positions(&beads.x, &beads.y, &mut pos2);
        per_group(groups, layout, (fx, fy), |g, a, slices| {
            kernels::pair_forces_group(&pos2, group_pairs, g, &law, a, &mut block2, slices);
        });
    };
    // The production block kernel (`kernels::pair_forces_blocks`, per group), from the same list.
    let mut group_blocks = kernels::GroupBlocks::default();
    group_blocks.rebuild(list, layout, groups);
    eprintln!(
        "production blocks: {} blocks, {:.2} block-partner entries per bead",
        group_blocks.blocks(),
        group_blocks.len() as f64 / n as f64
    );
    {
        // How often a partner has no lane inside the cut-off (skipped), per block entries.
        let mut pos = Vec::new();
        list.pack_positions(&beads.x, &beads.y, &mut pos);
        let rc2 = law.rc_adh * law.rc_adh;
        let (mut total, mut skipped, mut mutual, mut hist) = (0usize, 0usize, 0usize, [0usize; 16]);
        for g in 0..group_blocks.groups() {
            for (first, live, m, o) in group_blocks.of_group(g) {
                hist[(m.len() + o.len()).min(15)] += 1;
                mutual += m.len();
                for &j in m.iter().chain(o) {
                    total += 1;
                    let pj = pos[j as usize];
                    let inside = (first..first + live).any(|i| {
                        let (dx, dy) = (pj[0] - pos[i][0], pj[1] - pos[i][1]);
                        dx * dx + dy * dy < rc2
                    });
                    skipped += usize::from(!inside);
                }
            }
        }
        eprintln!(
            "block entries: {total}, mutual {:.2}, skipped {:.2}; partners per block {hist:?}",
            mutual as f64 / total as f64,
            skipped as f64 / total as f64
        );
    }
    let mut pos3 = Vec::new();
    let mut production_blocks = |fx: &mut [f64], fy: &mut [f64]| {
        list.pack_positions(&beads.x, &beads.y, &mut pos3);
        per_group(groups, layout, (fx, fy), |g, a, slices| {
            kernels::pair_forces_blocks(&pos3, &group_blocks, g, &law, a, slices);
        });
    };
    let (mut fx1, mut fy1) = (vec![0.0; n], vec![0.0; n]);
    let (mut fx2, mut fy2) = (vec![0.0; n], vec![0.0; n]);
    #[allow(unsafe_code)]
    let mut proto = |fx: &mut [f64], fy: &mut [f64]| {
        blocks.pack(&beads.x, &beads.y);
        // SAFETY: the binary runs where AVX2 is (checked below).
        unsafe {
            if skip {
                block_pairs::<true>(&blocks, &beads.x, &beads.y, &law, fx, fy);
            } else {
                block_pairs::<false>(&blocks, &beads.x, &beads.y, &law, fx, fy);
            }
        };
    };
    #[cfg(target_arch = "x86_64")]
    assert!(
        std::is_x86_feature_detected!("avx2"),
        "the prototype needs AVX2"
    );
    today(&mut fx0, &mut fy0);
    proto(&mut fx1, &mut fy1);
    production(&mut fx2, &mut fy2);
    let scale = fx0.iter().chain(&fy0).fold(0.0f64, |m, v| m.max(v.abs()));
    let diff = fx0
        .iter()
        .zip(&fx1)
        .chain(fy0.iter().zip(&fy1))
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    eprintln!(
        "largest force {scale:.3e}; largest difference {diff:.3e} ({:.2e} of it)",
        diff / scale
    );
    assert!(diff <= 1e-12 * scale, "the prototype's forces differ");
    let diff2 = fx0
        .iter()
        .zip(&fx2)
        .chain(fy0.iter().zip(&fy2))
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(
        diff2 <= 1e-12 * scale,
        "the production path's forces differ"
    );
    let mhz: f64 = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("cpu MHz"))
                .and_then(|l| l.split(':').nth(1))
                .and_then(|v| v.trim().parse().ok())
        })
        .unwrap_or(f64::NAN);
    let (mut ta, mut tb, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
    let (mut tc, mut ratio_c) = (Vec::new(), Vec::new());
    let (mut td, mut ratio_d) = (Vec::new(), Vec::new());
    let (mut fx3, mut fy3) = (vec![0.0; n], vec![0.0; n]);
    production_blocks(&mut fx3, &mut fy3);
    let diff3 = fx0
        .iter()
        .zip(&fx3)
        .chain(fy0.iter().zip(&fy3))
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(diff3 <= 1e-12 * scale, "the block kernel's forces differ");
    let time = |f: &mut dyn FnMut(&mut [f64], &mut [f64]), fx: &mut [f64], fy: &mut [f64]| {
        let t = Instant::now();
        for _ in 0..calls {
            f(fx, fy);
        }
        t.elapsed().as_secs_f64() / calls as f64
    };
    for _ in 0..pairs {
        let a = time(&mut today, &mut fx0, &mut fy0);
        let b = time(&mut proto, &mut fx1, &mut fy1);
        let c = time(&mut production, &mut fx2, &mut fy2);
        let d = time(&mut production_blocks, &mut fx3, &mut fy3);
        td.push(d);
        ratio_d.push(d / c);
        ta.push(a);
        tb.push(b);
        tc.push(c);
        ratio.push(b / a);
        ratio_c.push(b / c);
    }
    let cycles = |t: f64| t * mhz * 1e6 / n as f64;
    let (a, b, c) = (median(&mut ta), median(&mut tb), median(&mut tc));
    let quartiles = |mut r: Vec<f64>| {
        r.sort_by(f64::total_cmp);
        let q = |p: f64| r[((r.len() - 1) as f64 * p).round() as usize];
        (q(0.5), q(0.25), q(0.75))
    };
    let (m, lo, hi) = quartiles(ratio);
    let (mc, loc, hic) = quartiles(ratio_c);
    println!(
        "today     {:8.1} us per call, {:5.1} cycles per bead at {mhz:.0} MHz",
        a * 1e6,
        cycles(a)
    );
    println!(
        "step's   {:8.1} us per call, {:5.1} cycles per bead (the group path of the step)",
        c * 1e6,
        cycles(c)
    );
    println!(
        "prototype {:8.1} us per call, {:5.1} cycles per bead",
        b * 1e6,
        cycles(b)
    );
    let (md, lod, hid) = quartiles(ratio_d);
    let d = median(&mut td);
    println!(
        "blocks    {:8.1} us per call, {:5.1} cycles per bead (the production block kernel); against the step's group path {md:.3} ({lod:.3}-{hid:.3})",
        d * 1e6,
        cycles(d)
    );
    println!(
        "prototype / today over {pairs} triples of {calls} calls: median {m:.3} (quartiles {lo:.3}-{hi:.3}); against the step's group path {mc:.3} ({loc:.3}-{hic:.3}); the gate asks at most 0.5"
    );
}
