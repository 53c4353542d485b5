//! The vector code of `tissue_ecs::simd` against the portable code it replaces, switched with
//! `simd::set_enabled` (process-wide, hence this test binary of its own: the other test binaries
//! never switch it, so their own checks of which code runs are not disturbed).

mod common;

use tissue_ecs::neighbour::{CellList, NeighbourList, build_verlet_list};

/// The list built with the vector candidate test is the portable build's, entry for entry (same
/// order, same ghost images and shifts), for scattered beads over several box images (shifts
/// of up to three box sides), coincident beads and radii from below to above the cell-list bin.
#[test]
fn vector_list_build_gives_the_portable_list() {
    if std::arch::is_x86_feature_detected!("avx512f") {
        assert!(
            tissue_ecs::simd::active(),
            "AVX-512 here, yet the vector code is off"
        );
    } else {
        eprintln!("no AVX-512 here: both builds run the portable code");
    }
    let side = 7.3;
    let build = |vector: bool, x: &[f64], y: &[f64], cell: &[u32], radius: f64| {
        tissue_ecs::simd::set_enabled(vector);
        let mut list = NeighbourList::default();
        let mut bins = CellList::default();
        build_verlet_list(&mut list, &mut bins, x, y, cell, side, radius);
        tissue_ecs::simd::set_enabled(true);
        list
    };
    let mut entries = 0;
    for seed in 0..8 {
        for (n, radius) in [(900, 0.28), (2000, 0.48), (300, 1.1), (5, 0.48)] {
            let (mut x, mut y, cell) = common::scattered_beads(seed, n, 40, side);
            (x[1], y[1]) = (x[0], y[0]);
            let v = build(true, &x, &y, &cell, radius);
            let s = build(false, &x, &y, &cell, radius);
            let ctx = format!("seed {seed} n {n} radius {radius}");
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
    assert!(entries > 50_000, "only {entries} entries compared");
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
    let sort = |vector: bool, x: &[f64], y: &[f64]| {
        tissue_ecs::simd::set_enabled(vector);
        let mut bins = CellList::default();
        bins.build(x, y, &vec![0; x.len()], side, radius);
        tissue_ecs::simd::set_enabled(true);
        (bins.start, bins.order)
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
            let (v, s) = (sort(true, &x[..n], &y[..n]), sort(false, &x[..n], &y[..n]));
            assert_eq!(v, s, "seed {seed}, {n} beads");
            compared += n;
        }
    }
    assert!(compared > 8000);
}
