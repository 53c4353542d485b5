//! The leaves under the kernels: the force laws' plain data ([`data`]), the portable loops over
//! it ([`portable`], and the block pair kernel's in [`blocks`]) and the cell list with its portable list-build loops ([`bins`]). They import
//! nothing of the crate; the kernels (`crate::kernels`, `crate::neighbour`) and the vector levels
//! (`crate::simd`) build on them and re-export what callers use.

pub(crate) mod bins;
pub(crate) mod blocks;
pub(crate) mod data;
pub(crate) mod portable;
