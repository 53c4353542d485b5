//! Force kernels: plain functions over slices, callable without a `World`.
//!
//! Every formula here is written out in `docs/model.md` section 2. Positions are unwrapped
//! (see [`crate::geometry`]); the only place the periodic box enters is the neighbour list's ghost
//! images, partners shifted by whole box sides, whose positions the pair kernel reads packed
//! after the beads' ([`crate::neighbour::NeighbourList::pack_positions`]).
//!
//! Each bead's force is summed by the thread that owns that bead's cell group, in a fixed order:
//! ring neighbours, then the pair forces of its group block by block in [`GroupBlocks`] order
//! (each block of four ring beads against its partners: those in a later block of the group
//! computed once and added to both sides, those outside the group to the block only). The groups
//! depend only on the cells, never on the threads, so the result is bit-identical for any number
//! of threads.

pub(crate) mod blocks;
pub(crate) mod forces;
pub(crate) mod fused;

pub use crate::loops::data::*;
/// The Euler step of one chunk, which the integrate system runs per chunk of beads.
pub use crate::loops::portable::euler_chunk;
pub use blocks::*;
pub use forces::*;
pub use fused::*;
