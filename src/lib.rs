//! # tissue-ecs
//!
//! A simulation engine for 2D active tissue monolayers: each cell is a closed ring of beads joined
//! by springs and inflated by a constant pressure, with short-range adhesion and repulsion between
//! beads of different cells, self-propulsion along a diffusing polarity, and overdamped Euler
//! dynamics in a periodic box. The model is written out in `docs/model.md`.
//!
//! This crate is the top of a workspace cut by layer (`docs/architecture.md`), each crate importing
//! only those below it: `tissue-ecs-kernels` (geometry, neighbour search, force kernels),
//! `tissue-ecs-model` (the tissue, parameters, observables, the run directory),
//! `tissue-ecs-analysis`, `tissue-ecs-step` (the schedule, systems, topology, saved state) and
//! `tissue-ecs-render` (pictures, movies, VTK). Their modules are re-exported here under the
//! names they have always had (`tissue_ecs::tissue`, `tissue_ecs::analysis::msd`, ...); this
//! crate itself holds the scene, the run driver ([`sim`]), sweeps, boundary searches and Slurm.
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

// The layers below, re-exported so a user (and the command line) names one crate.
pub use tissue_ecs_analysis as analysis;
pub use tissue_ecs_kernels::{geometry, kernels, neighbour, par, simd};
pub use tissue_ecs_model::{growth, manifest, observe, output, params, tissue, trigger};
pub use tissue_ecs_render::{export, render};
pub use tissue_ecs_step::{checkpoint, overlap, schedule, state, systems, topology};

// The scene and everything that runs one.
pub mod boundary;
pub mod check;
pub mod init;
pub mod lock;
pub mod ronpath;
pub mod scene;
pub mod shipped;
pub mod sim;
pub mod slurm;
pub mod sweep;
pub mod sweep_plan;
