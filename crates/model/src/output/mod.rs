//! Parquet output: chunked tables that survive a killed run, and the run manifest
//! (`docs/output.md` documents every table and column).
//!
//! Each table is a directory of self-contained Parquet files `part-000000.parquet`,
//! `part-000001.parquet`, ... Rows are buffered in memory and written out as a new part when the
//! scene's flush trigger fires, when a table's buffer grows past [`MAX_PENDING_ROWS`], and when the
//! run ends (normally or not). A part is written to a hidden temporary file (`.part-....tmp`,
//! ignored by pyarrow, pandas and polars), synced, and renamed into place, so a run killed at any
//! moment leaves only complete parts behind.

mod columns;
mod read;
mod tables;
mod writer;

use std::path::{Path, PathBuf};

pub use columns::*;
pub use read::*;
pub use tables::*;
pub use writer::*;

/// A table writes a part by itself once this many rows are buffered.
pub const MAX_PENDING_ROWS: usize = 4 << 20;

/// Why output failed.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// A file system operation on a file or directory failed.
    #[error("{0}: {1}")]
    Io(PathBuf, #[source] std::io::Error),
    /// Parquet encoding or decoding of a file failed.
    #[error("{0}: {1}")]
    Parquet(PathBuf, #[source] parquet::errors::ParquetError),
    /// A batch does not match its table: the table, and what is wrong.
    #[error("table `{0}`: {1}")]
    Table(String, String),
    /// A column that should be in a batch is missing (`true`) or of another type (`false`).
    #[error("column `{0}` {what}", what = if *.1 { "is missing" } else { "has an unexpected type" })]
    Column(String, bool),
    /// A run's manifest is missing, unreadable or not a run's.
    #[error("{0}: {1}")]
    Manifest(PathBuf, String),
}

impl OutputError {
    fn table(table: &str, message: impl Into<String>) -> Self {
        Self::Table(table.to_string(), message.into())
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io(path.to_path_buf(), source)
}
