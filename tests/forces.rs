//! Force kernels against the conservation laws and brute-force references of docs/model.md 7.

mod common;

use rand::RngExt;
use tissue_ecs::kernels::{
    PairBlock, PairLaw, PairPotential, RingConstants, RingLayout, cell_groups, pair_forces,
    pair_forces_brute_force, pair_forces_range, ring_forces, ring_forces_range,
};
use tissue_ecs::neighbour::{CellList, NeighbourList, brute_force_pairs, build_verlet_list};
use tissue_ecs::params::Params;

fn constants(p: &Params, spring: bool, pressure: bool) -> RingConstants {
    RingConstants {
        k_s: if spring { p.k_s } else { 0.0 },
        l0: p.l0,
        pressure: if pressure { p.pressure } else { 0.0 },
        motility: 0.0,
        polarity: 0.0,
    }
}

/// An irregular ring: a circle with random radial and angular noise.
fn irregular_ring(seed: u64, m: usize) -> (Vec<f64>, Vec<f64>) {
    let mut r = common::rng(seed);
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for k in 0..m {
        let phi = std::f64::consts::TAU * (k as f64 + 0.3 * (r.random::<f64>() - 0.5)) / m as f64;
        let rad = 1.0 + 0.2 * (r.random::<f64>() - 0.5);
        x.push(37.0 + rad * phi.cos());
        y.push(-12.0 + rad * phi.sin());
    }
    (x, y)
}

fn ring_force(x: &[f64], y: &[f64], c: RingConstants) -> (Vec<f64>, Vec<f64>) {
    let starts = [0, x.len() as u32];
    let layout = RingLayout { starts: &starts };
    let (mut fx, mut fy) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    ring_forces_range(
        (x, y),
        layout,
        &[c],
        0..1,
        &mut Default::default(),
        &mut fx,
        &mut fy,
    );
    (fx, fy)
}

#[test]
fn spring_part_sums_to_zero_on_every_cell() {
    let p = Params::default();
    for seed in 0..20 {
        let (x, y) = irregular_ring(seed, 50);
        let (fx, fy) = ring_force(&x, &y, constants(&p, true, false));
        let scale: f64 = fx.iter().map(|f| f.abs()).sum::<f64>();
        assert!(scale > 1.0, "the test ring must be under tension");
        let (sx, sy) = (fx.iter().sum::<f64>(), fy.iter().sum::<f64>());
        assert!(
            sx.abs() < 1e-13 * scale && sy.abs() < 1e-13 * scale,
            "{sx} {sy}"
        );
    }
}

#[test]
fn pressure_part_is_p_l0_times_the_sum_of_unit_normals() {
    let p = Params::default();
    // Regular polygon: the net pressure force vanishes.
    let m = 50;
    let x: Vec<f64> = (0..m)
        .map(|k| (std::f64::consts::TAU * k as f64 / m as f64).cos())
        .collect();
    let y: Vec<f64> = (0..m)
        .map(|k| (std::f64::consts::TAU * k as f64 / m as f64).sin())
        .collect();
    let (fx, fy) = ring_force(&x, &y, constants(&p, false, true));
    let (sx, sy) = (fx.iter().sum::<f64>(), fy.iter().sum::<f64>());
    assert!(sx.abs() < 1e-13 && sy.abs() < 1e-13, "regular: {sx} {sy}");
    // Every pressure force points outwards on a convex ring (the sign check: the ring inflates).
    for k in 0..m {
        assert!(fx[k] * x[k] + fy[k] * y[k] > 0.0);
    }
    // Irregular ring: equal to P l0 sum of outward unit normals (-d.y, d.x)/l, d = r_i - r_{i+1},
    // and clearly non-zero.
    for seed in 0..10 {
        let (x, y) = irregular_ring(100 + seed, 50);
        let (fx, fy) = ring_force(&x, &y, constants(&p, false, true));
        let (mut nx, mut ny) = (0.0, 0.0);
        for i in 0..50 {
            let j = (i + 1) % 50;
            let (dx, dy) = (x[i] - x[j], y[i] - y[j]);
            let l = dx.hypot(dy);
            nx += -dy / l;
            ny += dx / l;
        }
        let (ex, ey) = (p.pressure * p.l0 * nx, p.pressure * p.l0 * ny);
        let (sx, sy) = (fx.iter().sum::<f64>(), fy.iter().sum::<f64>());
        assert!(
            (sx - ex).abs() < 1e-12 && (sy - ey).abs() < 1e-12,
            "{sx} vs {ex}, {sy} vs {ey}"
        );
        assert!(
            ex.hypot(ey) > 1e-3,
            "an irregular ring has a net pressure force"
        );
    }
}

#[test]
fn ring_kernel_matches_the_component_formula() {
    // docs/model.md Eq. 1 written out per bead, against the bond-wise kernel.
    let p = Params::default();
    let (x, y) = irregular_ring(7, 23);
    let (fx, fy) = ring_force(&x, &y, constants(&p, true, true));
    let m = x.len();
    for i in 0..m {
        let (a, b) = ((i + m - 1) % m, (i + 1) % m);
        let (d1x, d1y) = (x[a] - x[i], y[a] - y[i]);
        let (d2x, d2y) = (x[i] - x[b], y[i] - y[b]);
        let (l1, l2) = (d1x.hypot(d1y), d2x.hypot(d2y));
        let h = 0.5 * p.pressure * p.l0;
        let ex = p.k_s * (l1 - p.l0) * d1x / l1
            - p.k_s * (l2 - p.l0) * d2x / l2
            - h * (d1y / l1 + d2y / l2);
        let ey = p.k_s * (l1 - p.l0) * d1y / l1 - p.k_s * (l2 - p.l0) * d2y / l2
            + h * (d1x / l1 + d2x / l2);
        assert!(
            (fx[i] - ex).abs() < 1e-12 && (fy[i] - ey).abs() < 1e-12,
            "bead {i}"
        );
    }
}

#[test]
fn parallel_ring_kernel_is_bit_identical_to_serial() {
    let p = Params::default();
    let mut x = Vec::new();
    let mut y = Vec::new();
    let mut starts = vec![0u32];
    for a in 0..200 {
        let (rx, ry) = irregular_ring(a, 20 + (a as usize % 31));
        x.extend(rx.iter().map(|v| v + a as f64));
        y.extend(ry);
        starts.push(x.len() as u32);
    }
    let layout = RingLayout { starts: &starts };
    let c: Vec<RingConstants> = (0..200)
        .map(|a| RingConstants {
            motility: 0.01 * a as f64,
            polarity: 0.3 * a as f64,
            ..constants(&p, true, true)
        })
        .collect();
    let (mut sx, mut sy) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    ring_forces_range(
        (&x, &y),
        layout,
        &c,
        0..200,
        &mut Default::default(),
        &mut sx,
        &mut sy,
    );
    let groups = cell_groups(layout, 300);
    assert!(groups.len() > 5);
    let (mut px, mut py) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    ring_forces(&x, &y, layout, &c, &groups, &mut px, &mut py);
    assert_eq!(sx, px);
    assert_eq!(sy, py);
}

fn law() -> PairLaw {
    let p = Params {
        k_adh: 30.0,
        ..Params::default()
    };
    PairLaw {
        k_rep: p.k_rep,
        rc_rep: p.rc_rep,
        k_adh: p.k_adh,
        rc_adh: p.rc_adh,
    }
}

#[test]
fn pair_law_is_eq_2() {
    let l = law();
    // Repulsion pushes i away from j (j at +x), adhesion pulls towards, nothing beyond rc_adh.
    let (f, _) = l.force(0.1, 0.0);
    assert!((f + l.k_rep * (l.rc_rep - 0.1)).abs() < 1e-12);
    let (f, _) = l.force(0.2, 0.0);
    assert!((f - l.k_adh * (l.rc_adh - 0.2)).abs() < 1e-12);
    assert_eq!(l.force(0.29, 0.0), (0.0, 0.0));
    // The published law is discontinuous at rc_rep.
    assert!(l.magnitude(l.rc_rep - 1e-12) < 0.0 && l.magnitude(l.rc_rep) > 0.0);
}

#[test]
fn verlet_list_finds_exactly_the_brute_force_pairs() {
    let side = 7.3;
    for seed in 0..8 {
        let (x, y, cell) = common::scattered_beads(seed, 900, 40, side);
        // 26, 15 and 6 bins a side (stencils computed per bin), then 3 and 2 (from a table).
        for radius in [0.28, 0.48, 1.1, 2.0, 3.6] {
            let mut list = NeighbourList::default();
            let mut bins = CellList::default();
            build_verlet_list(&mut list, &mut bins, &x, &y, &cell, side, radius);
            let expected = brute_force_pairs(&x, &y, &cell, side, radius);
            let crossing = expected
                .iter()
                .filter(|&&(i, j)| {
                    let wrap = |v: f64| v - side * (v / side).floor();
                    let (i, j) = (i as usize, j as usize);
                    ((wrap(x[i]) - wrap(x[j])).abs() > side / 2.0)
                        || ((wrap(y[i]) - wrap(y[j])).abs() > side / 2.0)
                })
                .count();
            assert!(
                crossing > 0,
                "the sample must include pairs across the periodic boundary"
            );
            assert!(!expected.is_empty());
            assert_eq!(list.sorted_pairs(), expected, "seed {seed} radius {radius}");
        }
    }
}

/// Scattered beads of `seed` in a box of side `side`, their Verlet list for `law` (its cut-off
/// plus a skin of 0.2), and the pair forces from the list (`pair_forces`, chunks of 256), after
/// asserting that they match the brute-force sum over all pairs to 1e-12 of the largest force
/// (which must exceed 1: the configuration has contacts) and sum to zero to 1e-12 of the total.
struct Checked {
    x: Vec<f64>,
    y: Vec<f64>,
    list: NeighbourList,
    fx: Vec<f64>,
    fy: Vec<f64>,
}

fn pair_forces_checked_against_brute_force<L: PairPotential>(
    law: &L,
    seed: u64,
    side: f64,
) -> Checked {
    let (x, y, cell) = common::scattered_beads(seed, 1200, 30, side);
    let mut list = NeighbourList::default();
    let mut bins = CellList::default();
    build_verlet_list(
        &mut list,
        &mut bins,
        &x,
        &y,
        &cell,
        side,
        law.cutoff() + 0.2,
    );
    let n = x.len();
    let (mut fx, mut fy) = (vec![0.0; n], vec![0.0; n]);
    pair_forces(&x, &y, &list, law, 256, &mut fx, &mut fy);
    let (mut bx, mut by) = (vec![0.0; n], vec![0.0; n]);
    pair_forces_brute_force(&x, &y, &cell, law, Some(side), &mut bx, &mut by);
    let scale = fx.iter().map(|f| f.abs()).fold(0.0, f64::max);
    assert!(scale > 1.0, "configuration has contacts");
    for i in 0..n {
        assert!(
            (fx[i] - bx[i]).abs() < 1e-12 * scale && (fy[i] - by[i]).abs() < 1e-12 * scale,
            "bead {i}"
        );
    }
    let (sx, sy) = (fx.iter().sum::<f64>(), fy.iter().sum::<f64>());
    let total = fx.iter().map(|f| f.abs()).sum::<f64>();
    assert!(
        sx.abs() < 1e-12 * total && sy.abs() < 1e-12 * total,
        "{sx} {sy}"
    );
    Checked { x, y, list, fx, fy }
}

#[test]
fn pair_forces_from_the_list_match_brute_force_and_sum_to_zero() {
    let side = 6.1;
    let l = law();
    for seed in 0..6 {
        let Checked { x, y, list, fx, fy } =
            pair_forces_checked_against_brute_force(&l, 50 + seed, side);
        let n = x.len();
        // Different chunkings give the same bits.
        let (mut gx, mut gy) = (vec![0.0; n], vec![0.0; n]);
        pair_forces(&x, &y, &list, &l, 97, &mut gx, &mut gy);
        assert_eq!(fx, gx);
        assert_eq!(fy, gy);
    }
}

/// A pair law of a user's own: a soft harmonic repulsion `f(r) = -k (rc - r)` inside `rc`, with
/// no adhesion. Adding it is this type and nothing else of the engine.
struct SoftRepulsion {
    k: f64,
    rc: f64,
}

impl PairPotential for SoftRepulsion {
    fn cutoff(&self) -> f64 {
        self.rc
    }

    fn coefficient(&self, q: f64) -> f64 {
        let r = q.sqrt();
        let c = -self.k * (self.rc - r) / r;
        if q > 0.0 { c } else { 0.0 }
    }
}

/// Every pair kernel runs a law that is not the model's, through the `PairPotential` trait: the
/// list-based forces match the brute-force sum over all pairs (to 1e-12 of the largest) and sum
/// to zero, as for the model's law (`tests/block_kernel.rs` runs it through the block kernel).
#[test]
fn a_new_pair_law_is_one_type_and_every_kernel_runs_it() {
    let side = 6.1;
    let soft = SoftRepulsion { k: 40.0, rc: 0.3 };
    for seed in 0..3 {
        let Checked { x, y, list, fx, fy } =
            pair_forces_checked_against_brute_force(&soft, 70 + seed, side);
        let n = x.len();
        // It differs from the model's law on the same list (the trait is what ran).
        let (mut mx, mut my) = (vec![0.0; n], vec![0.0; n]);
        pair_forces(&x, &y, &list, &law(), 256, &mut mx, &mut my);
        assert!(fx != mx && fy != my);
    }
}

/// A list whose partner index lies beyond the packed positions panics instead of reading outside
/// them (the list's fields are public).
#[test]
fn pair_kernel_refuses_an_entry_beyond_the_positions() {
    let side = 6.1;
    let l = law();
    let (x, y, cell) = common::scattered_beads(3, 400, 10, side);
    let mut list = NeighbourList::default();
    let mut bins = CellList::default();
    build_verlet_list(&mut list, &mut bins, &x, &y, &cell, side, l.rc_adh + 0.2);
    let mut pos = Vec::new();
    list.pack_positions(&x, &y, &mut pos);
    let e = list.offsets[100] as usize;
    list.pairs[e][1] = pos.len() as u32 + 5;
    let caught = std::panic::catch_unwind(|| {
        let (mut fx, mut fy) = (vec![0.0; 400], vec![0.0; 400]);
        let mut block = PairBlock::default();
        pair_forces_range(&pos, &list, &l, 0..400, &mut block, &mut fx, &mut fy);
    });
    assert!(caught.is_err(), "no panic");
}

/// Sixty irregular rings of 25 beads in a box of side 9, overlapping across the periodic
/// boundary, with their ring constants, layout prefix offsets and Verlet list (skin 0.2).
fn overlapping_rings() -> (
    Vec<f64>,
    Vec<f64>,
    Vec<u32>,
    Vec<RingConstants>,
    NeighbourList,
) {
    let p = Params {
        k_adh: 30.0,
        ..Params::default()
    };
    let side = 9.0;
    let mut x = Vec::new();
    let mut y = Vec::new();
    let mut starts = vec![0u32];
    for a in 0..60u64 {
        let (rx, ry) = irregular_ring(300 + a, 25);
        let (cx, cy) = ((a % 8) as f64 * 1.13 - 37.0, (a / 8) as f64 * 1.17 + 12.0);
        x.extend(rx.iter().map(|v| v + cx));
        y.extend(ry.iter().map(|v| v + cy));
        starts.push(x.len() as u32);
    }
    let cell: Vec<u32> = (0..60u32)
        .flat_map(|a| std::iter::repeat_n(a, 25))
        .collect();
    let c: Vec<RingConstants> = (0..60)
        .map(|a| RingConstants {
            motility: 0.1,
            polarity: -0.2 * a as f64,
            ..constants(&p, true, true)
        })
        .collect();
    let mut list = NeighbourList::default();
    let mut bins = CellList::default();
    build_verlet_list(
        &mut list,
        &mut bins,
        &x,
        &y,
        &cell,
        side,
        law().rc_adh + 0.2,
    );
    assert!(!list.is_empty());
    (x, y, starts, c, list)
}

/// The force pass over cell groups (ring kernel, then the ring blocks: pairs in a group once) against
/// the separate kernels over the full list: equal to rounding, for groups from a few cells to the
/// whole tissue, and its net force is the sum of its forces.
#[test]
fn grouped_force_pass_matches_the_separate_kernels() {
    let (x, y, starts, c, list) = overlapping_rings();
    let layout = RingLayout { starts: &starts };
    let l = law();
    let n = x.len();
    let (mut ax, mut ay) = (vec![0.0; n], vec![0.0; n]);
    ring_forces(
        &x,
        &y,
        layout,
        &c,
        &cell_groups(layout, 200),
        &mut ax,
        &mut ay,
    );
    pair_forces(&x, &y, &list, &l, 333, &mut ax, &mut ay);
    let scale = ax.iter().chain(&ay).map(|f| f.abs()).fold(0.0, f64::max);
    for target in [50, 200, 700, n] {
        let groups = cell_groups(layout, target);
        let mut blocks = tissue_ecs::kernels::GroupBlocks::default();
        blocks.sync(&list, layout, &groups);
        let (mut bx, mut by) = (vec![0.0; n], vec![0.0; n]);
        let inputs = tissue_ecs::kernels::ForceInputs {
            layout,
            constants: &c,
            groups: &groups,
            list: &list,
            blocks: &blocks,
            law: &l,
        };
        let forces = (&mut bx[..], &mut by[..]);
        let net =
            tissue_ecs::kernels::all_forces((&x, &y), inputs, &mut Default::default(), forces);
        for i in 0..n {
            assert!(
                (ax[i] - bx[i]).abs() < 1e-12 * scale && (ay[i] - by[i]).abs() < 1e-12 * scale,
                "groups of {target} beads, bead {i}: {} {} vs {} {}",
                ax[i],
                ay[i],
                bx[i],
                by[i]
            );
        }
        let (sx, sy) = (bx.iter().sum::<f64>(), by.iter().sum::<f64>());
        assert!(
            (net.0 - sx).abs() < 1e-10 && (net.1 - sy).abs() < 1e-10,
            "{net:?} vs ({sx}, {sy})"
        );
    }
}

/// The ghost images of the list: each is a distinct (bead, non-zero shift), its packed position
/// is the source's plus the shift, and every entry's separation through its slot is the minimum
/// image of the unwrapped separation (beads here are scattered over +-3 box images).
#[test]
fn ghost_images_are_distinct_in_source_order_and_give_the_minimum_image() {
    let side = 6.1;
    for seed in 0..4 {
        let (x, y, cell) = common::scattered_beads(70 + seed, 1500, 30, side);
        let mut list = NeighbourList::default();
        let mut bins = CellList::default();
        build_verlet_list(&mut list, &mut bins, &x, &y, &cell, side, 0.48);
        let n = x.len();
        assert!(list.ghost_source.len() > 100, "unwrapped beads need ghosts");
        let mut seen = std::collections::HashSet::new();
        for (g, (&j, sh)) in list.ghost_source.iter().zip(&list.ghost_shift).enumerate() {
            assert!(*sh != [0.0; 2], "ghost {g} has no shift");
            assert!(
                seen.insert((j, sh[0].to_bits(), sh[1].to_bits())),
                "ghost {g} repeated"
            );
        }
        // Numbered by source bead, so a bead range's ghosts are one run.
        assert!(list.ghost_source.is_sorted(), "ghosts not in source order");
        for (lo, hi) in [(0, n), (0, 1), (17, 400), (400, 1213), (n - 3, n), (9, 9)] {
            let run = list.ghosts_of(lo..hi);
            let expected: Vec<usize> = (0..list.ghost_source.len())
                .filter(|&g| (lo..hi).contains(&(list.ghost_source[g] as usize)))
                .collect();
            assert_eq!(
                run.clone().collect::<Vec<_>>(),
                expected,
                "ghosts of {lo}..{hi}"
            );
        }
        let mut pos = Vec::new();
        list.pack_positions(&x, &y, &mut pos);
        assert_eq!(pos.len(), n + list.ghost_source.len());
        for i in 0..n {
            for e in list.entries(i) {
                let [owner, slot] = list.pairs[e];
                assert_eq!(owner as usize, i);
                let (j, sh) = list.partner(e);
                let p = pos[slot as usize];
                assert_eq!(p, [x[j] + sh[0], y[j] + sh[1]]);
                let (dx, dy) = (p[0] - x[i], p[1] - y[i]);
                let (mut mx, mut my) = (x[j] - x[i], y[j] - y[i]);
                mx -= side * (mx / side).round();
                my -= side * (my / side).round();
                assert!(
                    (dx - mx).abs() < 1e-12 && (dy - my).abs() < 1e-12,
                    "entry {e}"
                );
            }
        }
    }
}

/// The two-pass (vectorised) ring kernel against the bead-by-bead formula of Eq. 1 written out
/// with explicit neighbours, on rings of several sizes (3 beads up) with motility.
#[test]
fn ring_kernel_matches_the_bead_by_bead_formula() {
    let p = Params::default();
    for (seed, m) in [(1u64, 3usize), (2, 4), (3, 7), (4, 50), (5, 129)] {
        let (x, y) = irregular_ring(seed, m);
        let c = RingConstants {
            motility: 0.148,
            polarity: -0.49,
            ..constants(&p, true, true)
        };
        let (fx, fy) = ring_force(&x, &y, c);
        let half_p = 0.5 * c.pressure * c.l0;
        for b in 0..m {
            let (prev, next) = ((b + m - 1) % m, (b + 1) % m);
            let mut f = [c.motility * c.polarity.cos(), c.motility * c.polarity.sin()];
            // Bond prev -> b (d = r_prev - r_b) and bond b -> next (d = r_b - r_next).
            for (from, to, sign) in [(prev, b, 1.0), (b, next, -1.0)] {
                let (dx, dy) = (x[from] - x[to], y[from] - y[to]);
                let l = dx.hypot(dy);
                let s = c.k_s * (l - c.l0) / l;
                f[0] += sign * s * dx - half_p * dy / l;
                f[1] += sign * s * dy + half_p * dx / l;
            }
            let scale = c.k_s * c.l0;
            assert!(
                (fx[b] - f[0]).abs() < 1e-12 * scale && (fy[b] - f[1]).abs() < 1e-12 * scale,
                "ring of {m}, bead {b}: ({}, {}) vs {f:?}",
                fx[b],
                fy[b]
            );
        }
    }
}
