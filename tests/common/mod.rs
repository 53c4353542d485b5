//! Helpers shared by the integration tests.
#![allow(dead_code)]

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tissue_ecs::init::Configuration;
use tissue_ecs::kernels::{GroupBlocks, PairPotential, RingLayout};
use tissue_ecs::neighbour::NeighbourList;
use tissue_ecs::tissue::Beads;

/// A seeded generator.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// `cells` rings of `beads` beads of radius `radius` centred on a square lattice of spacing
/// `spacing` (so they are isolated when `spacing > 2 radius + cut-off`), polarity `theta`.
pub fn lattice_of_rings(
    per_side: usize,
    spacing: f64,
    beads: usize,
    radius: f64,
    theta: impl Fn(usize) -> f64,
) -> Configuration {
    let mut c = Configuration {
        ring_start: vec![0],
        ..Configuration::default()
    };
    for a in 0..per_side * per_side {
        let (cx, cy) = (
            spacing * (0.5 + (a % per_side) as f64),
            spacing * (0.5 + (a / per_side) as f64),
        );
        for k in 0..beads {
            let phi = std::f64::consts::TAU * k as f64 / beads as f64;
            c.x.push(cx + radius * phi.cos());
            c.y.push(cy + radius * phi.sin());
        }
        c.ring_start.push(c.x.len() as u32);
        c.theta.push(theta(a));
    }
    c
}

/// Random points for pair tests: `n` beads in `cells` cells, scattered uniformly in the box and
/// then shifted by random whole box images (unwrapped coordinates).
pub fn scattered_beads(
    seed: u64,
    n: usize,
    cells: u32,
    side: f64,
) -> (Vec<f64>, Vec<f64>, Vec<u32>) {
    let mut r = rng(seed);
    let mut x = Vec::with_capacity(n);
    let mut y = Vec::with_capacity(n);
    let mut cell = Vec::with_capacity(n);
    for _ in 0..n {
        let kx = r.random_range(-3i32..=3) as f64;
        let ky = r.random_range(-3i32..=3) as f64;
        x.push(r.random::<f64>() * side + kx * side);
        y.push(r.random::<f64>() * side + ky * side);
        cell.push(r.random_range(0..cells));
    }
    (x, y, cell)
}

/// Beads scattered over a periodic box of side `side` (shifted by whole sides, so positions are
/// unwrapped), owned by consecutive "rings" of 1 to 13 beads: every length modulo four, so
/// blocks with one to four live lanes. A ring's beads are scattered too, so a block's lanes lie
/// far apart and a partner is often inside the cut-off of one lane only.
pub fn scattered_rings(seed: u64, beads: usize, side: f64) -> Beads {
    let mut r = rand::rngs::StdRng::seed_from_u64(seed);
    let mut b = Beads {
        ring_start: vec![0],
        ..Beads::default()
    };
    while b.x.len() < beads {
        let m = r.random_range(1..=13);
        let a = b.ring_start.len() as u32 - 1;
        for _ in 0..m {
            let k = |r: &mut rand::rngs::StdRng| f64::from(r.random_range(-2i32..=2)) * side;
            let (kx, ky) = (k(&mut r), k(&mut r));
            b.x.push(r.random_range(0.0..side) + kx);
            b.y.push(r.random_range(0.0..side) + ky);
            b.cell.push(a);
        }
        b.ring_start.push(b.x.len() as u32);
    }
    b
}

/// The Verlet list of `beads` within `radius` in the periodic box of side `side`.
pub fn verlet_list(beads: &Beads, side: f64, radius: f64) -> NeighbourList {
    tissue_ecs::analysis::contacts::inter_cell_list(beads, side, radius)
}

/// A block kernel's signature (`pair_forces_blocks` or its portable reference).
pub type BlockKernel<L> = fn(&[[f64; 2]], &GroupBlocks, usize, &L, usize, (&mut [f64], &mut [f64]));

/// The block kernel's pair forces over every group of `groups`, starting from `init` on every
/// bead (so that the additions onto existing forces are checked too), with `kernel`.
pub fn block_forces<L: PairPotential>(
    pos: &[[f64; 2]],
    blocks: &GroupBlocks,
    layout: RingLayout<'_>,
    groups: &[std::ops::Range<usize>],
    law: &L,
    init: (f64, f64),
    kernel: BlockKernel<L>,
) -> (Vec<f64>, Vec<f64>) {
    let n = layout.starts[layout.cells()] as usize;
    let (mut fx, mut fy) = (vec![init.0; n], vec![init.1; n]);
    for (g, cells) in groups.iter().enumerate() {
        let (a, b) = (
            layout.starts[cells.start] as usize,
            layout.starts[cells.end] as usize,
        );
        kernel(pos, blocks, g, law, a, (&mut fx[a..b], &mut fy[a..b]));
    }
    (fx, fy)
}
