//! The command line's parts that are not a thin call into the library.

pub mod bench;
pub mod boundary;
pub mod jobs;
pub mod sweep;
