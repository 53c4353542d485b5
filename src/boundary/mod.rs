//! The boundary search: where a phase line crosses an axis, with an interval, from as few runs
//! as the interval needs (`docs/model.md`, "Locating the phase line"; `docs/scenes.md`,
//! `boundary`).
//!
//! [`plan`] decides from finished runs alone (so a search stopped and started again makes the
//! same choices); [`fit`] holds the statistics and [`spec`] the scene's section;
//! [`crate::sweep::search`] runs the rounds on disk.

pub mod fit;
pub mod plan;
pub mod spec;

pub use fit::{Observation, Scale};
pub use plan::{Decision, Estimate, FluidSide, Proposal, Settings, Stop, Target, decide, estimate};
pub use spec::{BoundarySpec, Estimator};
