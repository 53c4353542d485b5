//! # tissue-ecs
//!
//! A simulation engine for 2D active tissue monolayers: each cell is a closed ring of beads joined
//! by springs and inflated by a constant pressure, with short-range adhesion and repulsion between
//! beads of different cells, self-propulsion along a diffusing polarity, and overdamped Euler
//! dynamics in a periodic box. The model is written out in `docs/model.md`.
//!
//! The engine is a bevy_ecs [`World`](bevy_ecs::world::World) stepped by one schedule of ordered
//! sets ([`schedule::StepSet`]): `Bin -> Forces -> Integrate -> Constrain -> Topology -> Observe ->
//! Write`. Cells are entities ([`tissue::CellId`], [`tissue::Slot`], [`tissue::Ring`],
//! [`tissue::Polarity`], [`tissue::Mechanics`], [`tissue::Motility`]); bead positions live in the
//! structure-of-arrays resource [`tissue::Beads`]. Cells grow, divide and are removed through
//! [`topology`] ([`growth`] holds the law). The force kernels ([`kernels`]) are plain functions over slices.
//!
//! A tiny run, from scene text to a relaxed cell:
//!
//! ```
//! use tissue_ecs::scene::LoadedScene;
//! use tissue_ecs::sim::Simulation;
//!
//! let text = "(seed: 1, box: Periodic(side: 12.0),
//!              cells: Random(count: 1, beads: 50), stages: [Passive(steps: 200)])";
//! let scene = LoadedScene::from_text("doc.ron".into(), text, &[]).unwrap();
//! let mut sim = Simulation::new(&scene, None, false).unwrap();
//! let report = sim.run(&mut |_| {}).unwrap();
//! assert_eq!(report.steps, 200);
//! ```

pub mod analysis;
pub mod boundary;
pub mod check;
pub mod checkpoint;
pub mod export;
pub mod geometry;
pub mod growth;
pub mod init;
pub mod kernels;
pub mod lock;
pub(crate) mod loops;
pub mod manifest;
pub mod neighbour;
pub mod observe;
pub mod output;
pub mod overlap;
pub mod par;
pub mod params;
pub mod render;
pub mod ronpath;
pub mod scene;
pub mod schedule;
pub mod shipped;
pub mod sim;
pub mod simd;
pub mod slurm;
pub mod state;
pub mod sweep;
pub mod sweep_plan;
pub mod systems;
pub mod tissue;
pub mod topology;
pub mod trigger;
