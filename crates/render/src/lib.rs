//! # tissue-ecs-render
//!
//! What a run's frames become outside the engine: pictures and movies drawn from its tables
//! ([`render`]), and ParaView's VTK files ([`export`]). Both read a finished (or stopped) run
//! directory and never step a tissue.

mod error;
pub mod export;
pub mod render;
