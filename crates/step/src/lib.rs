//! # tissue-ecs-step
//!
//! One step of the tissue: the schedule of ordered system sets ([`schedule`]), the systems in them
//! ([`systems`]), cells added, divided and removed between steps ([`topology`]), the overlap check
//! that stops a run whose cells interpenetrate ([`overlap`]), and the saved state a run resumes
//! from ([`state`], written and read by [`checkpoint`]).

pub mod checkpoint;
pub mod overlap;
pub mod schedule;
pub mod state;
pub mod systems;
pub mod topology;
