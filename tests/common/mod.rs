//! Helpers shared by the integration tests.
#![allow(dead_code)]

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tissue_ecs::init::Configuration;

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

/// The cases on which the pair kernels are compared: for each of `seeds` seeds (from
/// `seed_base`), scattered beads in a box of side 6.1 with a dense list (radius `rc_adh + 0.2`,
/// the skin's), one at the cut-off and a sparse one (radius 1: most entries beyond the cut-off),
/// two beads of different cells on top of each other (r = 0) and, for the last seed, a bead at
/// NaN; then `ranges` random bead ranges, which start and end anywhere. Calls `check(context,
/// packed positions, list, range)` for each range.
pub fn pair_kernel_cases(
    seed_base: u64,
    seeds: u64,
    ranges: usize,
    rc_adh: f64,
    mut check: impl FnMut(
        &str,
        &[[f64; 2]],
        &tissue_ecs::neighbour::NeighbourList,
        std::ops::Range<usize>,
    ),
) {
    use tissue_ecs::neighbour::{CellList, NeighbourList, build_verlet_list};
    let side = 6.1;
    for seed in 0..seeds {
        for (n, radius) in [(1200, rc_adh + 0.2), (150, rc_adh), (2500, 1.0)] {
            let (mut x, mut y, cell) = scattered_beads(seed_base + seed, n, 30, side);
            let twin = (0..n).find(|&j| cell[j] != cell[7]).unwrap();
            (x[twin], y[twin]) = (x[7], y[7]);
            let mut list = NeighbourList::default();
            let mut bins = CellList::default();
            build_verlet_list(&mut list, &mut bins, &x, &y, &cell, side, radius);
            if seed == seeds - 1 {
                x[11] = f64::NAN;
            }
            let mut pos = Vec::new();
            list.pack_positions(&x, &y, &mut pos);
            let mut r = rng(seed);
            for _ in 0..ranges {
                let a = r.random_range(0..n);
                let b = r.random_range(a..=n);
                check(
                    &format!("seed {seed} n {n} beads {a}..{b}"),
                    &pos,
                    &list,
                    a..b,
                );
            }
        }
    }
}
