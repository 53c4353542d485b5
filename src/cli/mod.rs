//! The command line's parts that are not a thin call into the library.

pub mod args;
pub mod bench;
pub mod boundary;
pub mod jobs;
pub mod run;
pub mod sweep;
pub mod tools;
