//! The block pair kernel (`kernels::GroupBlocks`, `pair_forces_blocks`) against the brute-force
//! sum over all pairs: on rings of every length modulo four, periodic images, groups from one
//! cell to the whole tissue, a law of a user's own, and the force pass of real tissues (periodic,
//! rigid walls, grown by divisions); its vector levels against its portable code, to the bit.

mod common;

use tissue_ecs::kernels::{
    self, GroupBlocks, PairLaw, PairPotential, cell_groups, pair_forces_blocks,
    pair_forces_blocks_scalar, pair_forces_brute_force,
};
use tissue_ecs::scene::LoadedScene;
use tissue_ecs::sim::Simulation;
use tissue_ecs::tissue::{Beads, SimBox, StepParams, Workspace};

fn law() -> PairLaw {
    let p = tissue_ecs::params::Params {
        k_adh: 30.0,
        ..tissue_ecs::params::Params::default()
    };
    PairLaw {
        k_rep: p.k_rep,
        rc_rep: p.rc_rep,
        k_adh: p.k_adh,
        rc_adh: p.rc_adh,
    }
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|f| f.to_bits()).collect()
}

/// The block kernel against the brute-force sum over all pairs of beads of different cells
/// (minimum image): within 1e-12 of the largest force on every bead, summing to zero within
/// 1e-12 of the total, for groups of one cell (every pair one-sided) to the whole tissue (every
/// pair mutual but those through images); the vector level's bits equal the portable code's.
fn check_against_brute_force<L: PairPotential>(law: &L, seed: u64) -> usize {
    let side = 6.1;
    let s = common::scattered_rings(seed, 1200, side);
    let layout = s.layout();
    let n = s.x.len();
    let list = common::verlet_list(&s, side, law.cutoff() + 0.2);
    let mut pos = Vec::new();
    list.pack_positions(&s.x, &s.y, &mut pos);
    let (mut bx, mut by) = (vec![0.0; n], vec![0.0; n]);
    pair_forces_brute_force(&s.x, &s.y, &s.cell, law, Some(side), &mut bx, &mut by);
    let scale = bx.iter().chain(&by).fold(0.0f64, |m, f| m.max(f.abs()));
    assert!(scale > 1.0, "configuration has contacts");
    let mut checked = 0;
    for target in [1, 20, 150, n] {
        let groups = cell_groups(layout, target);
        let mut blocks = GroupBlocks::default();
        blocks.sync(&list, layout, &groups);
        assert!(blocks.is_current(&list, &groups));
        assert_eq!(blocks.groups(), groups.len());
        let (fx, fy) = common::block_forces(
            &pos,
            &blocks,
            layout,
            &groups,
            law,
            (0.0, 0.0),
            pair_forces_blocks,
        );
        for i in 0..n {
            assert!(
                (fx[i] - bx[i]).abs() <= 1e-12 * scale && (fy[i] - by[i]).abs() <= 1e-12 * scale,
                "seed {seed}, groups of {target} beads, bead {i}: ({}, {}) against ({}, {})",
                fx[i],
                fy[i],
                bx[i],
                by[i]
            );
        }
        let total = fx.iter().chain(&fy).map(|f| f.abs()).sum::<f64>();
        let (sx, sy) = (fx.iter().sum::<f64>(), fy.iter().sum::<f64>());
        assert!(
            sx.abs() < 1e-12 * total && sy.abs() < 1e-12 * total,
            "net ({sx}, {sy})"
        );
        // Onto existing forces, vector level and portable code: the same bits.
        let init = (0.5, -0.25);
        let v = common::block_forces(
            &pos,
            &blocks,
            layout,
            &groups,
            law,
            init,
            pair_forces_blocks,
        );
        let p = common::block_forces(
            &pos,
            &blocks,
            layout,
            &groups,
            law,
            init,
            pair_forces_blocks_scalar,
        );
        assert_eq!(bits(&v.0), bits(&p.0), "seed {seed}, groups of {target}");
        assert_eq!(bits(&v.1), bits(&p.1), "seed {seed}, groups of {target}");
        checked += blocks.len();
    }
    checked
}

#[test]
fn block_kernel_matches_brute_force_on_rings_of_every_length() {
    let l = law();
    let entries: usize = (0..4)
        .map(|seed| check_against_brute_force(&l, 10 + seed))
        .sum();
    assert!(entries > 20_000, "only {entries} block entries checked");
}

/// A law of a user's own (soft repulsion, no adhesion) runs through the block kernel by the
/// `PairPotential` trait alone, to the same brute-force check.
#[test]
fn block_kernel_runs_a_users_pair_law() {
    struct Soft;
    impl PairPotential for Soft {
        fn cutoff(&self) -> f64 {
            0.3
        }
        fn coefficient(&self, q: f64) -> f64 {
            let r = q.sqrt();
            let c = -40.0 * (0.3 - r) / r;
            if q > 0.0 { c } else { 0.0 }
        }
    }
    for seed in 0..2 {
        check_against_brute_force(&Soft, 40 + seed);
    }
}

/// Every bead pair of different cells within the list's reach is met exactly once in a group's
/// blocks, as a mutual entry of the earlier block or as a one-sided entry of each side: the
/// blocks' entries, expanded to bead pairs, cover the list and count each in-group pair once;
/// blocks are fours of a ring from its first bead (the blocks without partners left out); the
/// partner lines name each line of one-sided partners once; `sync` follows a rebuilt list.
#[test]
fn block_entries_cover_the_list_once() {
    let side = 6.1;
    let s = common::scattered_rings(7, 900, side);
    let layout = s.layout();
    let n = s.x.len();
    let list = common::verlet_list(&s, side, law().rc_adh + 0.2);
    for target in [1, 60, n] {
        let groups = cell_groups(layout, target);
        let mut blocks = GroupBlocks::default();
        blocks.rebuild(&list, layout, &groups);
        let mut met = std::collections::HashMap::<(u32, u32), u32>::new();
        for (g, cells) in groups.iter().enumerate() {
            let beads = s.ring_start[cells.start]..s.ring_start[cells.end];
            for (first, live, mutual, one_sided) in blocks.of_group(g) {
                assert!((1..=4).contains(&live));
                let own = first as u32..(first + live) as u32;
                assert!(
                    own.clone().all(|i| s.cell[i as usize] == s.cell[first]),
                    "a block spans two cells"
                );
                // Blocks of four from the ring's first bead, the last holding what is left.
                let a = s.cell[first] as usize;
                let ring = s.ring_start[a] as usize..s.ring_start[a + 1] as usize;
                assert_eq!((first - ring.start) % 4, 0, "a block off the ring's fours");
                assert_eq!(
                    live,
                    (ring.end - first).min(4),
                    "a block of the wrong length"
                );
                for &j in mutual {
                    assert!(
                        beads.contains(&j) && j >= own.end,
                        "mutual partner {j} of block at {first}"
                    );
                    for i in own.clone() {
                        *met.entry((i, j)).or_default() += 1;
                        *met.entry((j, i)).or_default() += 1;
                    }
                }
                for &j in one_sided {
                    assert!(
                        !beads.contains(&j),
                        "one-sided partner {j} inside the group"
                    );
                    for i in own.clone() {
                        *met.entry((i, j)).or_default() += 1;
                    }
                }
            }
            // The partner lines name each run of four slots (a 64-byte line of packed
            // positions) that holds a one-sided partner, once, in order, by one such partner.
            let mut runs: Vec<u32> = blocks
                .of_group(g)
                .flat_map(|(.., one_sided)| one_sided.iter().map(|j| j / 4))
                .collect();
            runs.sort_unstable();
            runs.dedup();
            let lines = blocks.partner_lines(g);
            let line_runs: Vec<u32> = lines.iter().map(|j| j / 4).collect();
            assert_eq!(line_runs, runs, "groups of {target}, group {g}");
            assert!(lines.iter().all(|j| {
                blocks
                    .of_group(g)
                    .any(|(.., one_sided)| one_sided.contains(j))
            }));
        }
        for i in 0..n {
            for e in list.entries(i) {
                let j = list.pairs[e][1];
                assert_eq!(
                    met.get(&(i as u32, j)),
                    Some(&1),
                    "groups of {target}: entry ({i}, {j}) met other than once"
                );
            }
        }
    }
    // After a list build from moved beads, `sync` rederives the blocks, as a fresh build does.
    let groups = cell_groups(layout, 60);
    let all = |b: &GroupBlocks| {
        (0..b.groups())
            .flat_map(|g| {
                b.of_group(g)
                    .map(|(f, l, m, o)| (f, l, m.to_vec(), o.to_vec()))
            })
            .collect::<Vec<_>>()
    };
    let mut blocks = GroupBlocks::default();
    blocks.sync(&list, layout, &groups);
    let before = all(&blocks);
    // Every bead moved by its own amount, the list rebuilt in place (its build count advances).
    let x: Vec<f64> =
        s.x.iter()
            .enumerate()
            .map(|(i, v)| v + 0.3 * (i as f64).sin())
            .collect();
    let mut list = list;
    let mut bins = tissue_ecs::neighbour::CellList::default();
    let radius = law().rc_adh + 0.2;
    tissue_ecs::neighbour::build_verlet_list(&mut list, &mut bins, &x, &s.y, &s.cell, side, radius);
    assert!(!blocks.is_current(&list, &groups));
    blocks.sync(&list, layout, &groups);
    let mut fresh = GroupBlocks::default();
    fresh.rebuild(&list, layout, &groups);
    assert_eq!(all(&blocks), all(&fresh));
    assert_ne!(all(&blocks), before, "the rebuild changed nothing?");
}

/// A real tissue's force pass (the production [`kernels::all_forces`], ring forces plus the
/// block kernel), minus its ring forces, against the brute-force pair sum: `sets` change the
/// shipped `scene`, which runs `steps` steps first (2000 passive, the rest active).
fn tissue_pairs_match_brute_force(scene: &str, sets: &[&str], steps: u64) -> Vec<usize> {
    let path = format!("{}/scenes/{scene}", env!("CARGO_MANIFEST_DIR"));
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let scene = LoadedScene::from_file(&path, &sets).expect("scene");
    let mut sim = Simulation::new(&scene, None, false).expect("setup");
    // Passive first (the cells inflate into contact), then active (motility, growth).
    let passive = steps.min(2000);
    assert!(
        sim.advance(passive, false).is_none(),
        "{path}: the run failed"
    );
    assert!(
        sim.advance(steps - passive, true).is_none(),
        "{path}: the run failed"
    );
    let beads = sim.world.resource::<Beads>().clone();
    let law = sim.world.resource::<StepParams>().law;
    let sbox = *sim.world.resource::<SimBox>();
    let ws = sim.world.resource_mut::<Workspace>().into_inner();
    let layout = beads.layout();
    let n = beads.len();
    let mut blocks = GroupBlocks::default();
    blocks.sync(&ws.list, layout, &ws.groups);
    let inputs = kernels::ForceInputs {
        layout,
        constants: &ws.constants,
        groups: &ws.groups,
        list: &ws.list,
        blocks: &blocks,
        law: &law,
    };
    let (mut fx, mut fy) = (vec![0.0; n], vec![0.0; n]);
    let mut scratch = kernels::ForceScratch::default();
    kernels::all_forces(
        (&beads.x, &beads.y),
        inputs,
        &mut scratch,
        (&mut fx, &mut fy),
    );
    let (mut rx, mut ry) = (vec![0.0; n], vec![0.0; n]);
    // One group of every cell: the ring forces alone.
    #[allow(clippy::single_range_in_vec_init)]
    let all = [0..layout.cells()];
    kernels::ring_forces(
        &beads.x,
        &beads.y,
        layout,
        &ws.constants,
        &all,
        &mut rx,
        &mut ry,
    );
    let (mut bx, mut by) = (vec![0.0; n], vec![0.0; n]);
    let side = (!sbox.rigid).then_some(sbox.side);
    pair_forces_brute_force(
        &beads.x,
        &beads.y,
        &beads.cell,
        &law,
        side,
        &mut bx,
        &mut by,
    );
    let scale = bx.iter().chain(&by).fold(0.0f64, |m, f| m.max(f.abs()));
    let contacts = bx.iter().filter(|f| **f != 0.0).count();
    assert!(contacts > n / 4, "{path}: only {contacts} beads in contact");
    let ring_scale = rx.iter().chain(&ry).fold(0.0f64, |m, f| m.max(f.abs()));
    for i in 0..n {
        let (px, py) = (fx[i] - rx[i], fy[i] - ry[i]);
        let tol = 1e-12 * scale + 1e-15 * ring_scale;
        assert!(
            (px - bx[i]).abs() <= tol && (py - by[i]).abs() <= tol,
            "{path}: bead {i}: pair force ({px}, {py}) against ({}, {})",
            bx[i],
            by[i]
        );
    }
    (0..layout.cells()).map(|a| layout.range(a).len()).collect()
}

#[test]
fn a_periodic_tissues_pair_forces_match_brute_force() {
    tissue_pairs_match_brute_force(
        "quickstart.ron",
        &["stages=[Passive(steps: 3000), Active(steps: 2000)]"],
        5000,
    );
}

#[test]
fn a_walled_tissues_pair_forces_match_brute_force() {
    tissue_pairs_match_brute_force(
        "passive_jamming.ron",
        &[
            "sweep=None",
            "cells=Random(count: 64, beads: 50, radius: 1.0)",
            "box=Rigid(side: 23.0)",
        ],
        4000,
    );
}

/// Divisions leave rings of other lengths than 50 (and so other block tails).
#[test]
fn a_grown_tissues_pair_forces_match_brute_force() {
    tissue_pairs_match_brute_force(
        "proliferation.ron",
        &[
            "growth.rate=0.35",
            "stages=[Passive(steps: 2000), Active(steps: 20000)]",
        ],
        22_000,
    );
}
