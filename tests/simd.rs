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
