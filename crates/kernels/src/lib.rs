//! # tissue-ecs-kernels
//!
//! The numerical floor of tissue-ecs: plain functions over slices, with no `World`, no tables and
//! no scene. Ring geometry ([`geometry`]), the neighbour search ([`neighbour`]), the force kernels
//! ([`kernels`]) with their portable loops and their AVX2 and AVX-512 levels ([`simd`]), and the
//! thread regions they run in ([`par`]). Everything above (the tissue, the step, analysis) calls
//! into these; nothing here knows about cells as entities.

pub mod geometry;
pub mod kernels;
pub(crate) mod loops;
pub mod neighbour;
pub mod par;
pub mod simd;
