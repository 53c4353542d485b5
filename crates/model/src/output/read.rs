//! Reading a table back: its parts in order, their batches, and columns by name.

use std::fs::{self, File};
use std::path::{Path, PathBuf};

use arrow_array::{Array, Float32Array, Float64Array, RecordBatch};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use super::{OutputError, io};

/// The part files of a table directory (`part-*.parquet`), in part order; hidden temporaries
/// are skipped.
///
/// # Errors
/// The directory cannot be listed.
pub fn table_parts(dir: &Path) -> Result<Vec<PathBuf>, OutputError> {
    let mut parts: Vec<PathBuf> = fs::read_dir(dir)
        .map_err(io(dir))?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("part-") && n.ends_with(".parquet"))
        })
        .collect();
    parts.sort();
    Ok(parts)
}

/// Reads one Parquet part file.
///
/// # Errors
/// The file cannot be opened or decoded.
pub fn read_part(path: &Path) -> Result<Vec<RecordBatch>, OutputError> {
    let file = File::open(path).map_err(io(path))?;
    let perr = |source| OutputError::Parquet(path.to_path_buf(), source);
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(perr)?
        .build()
        .map_err(perr)?;
    reader.map(|b| b.map_err(|e| perr(e.into()))).collect()
}

/// Reads every part of a table directory, in part order.
///
/// # Errors
/// A part that cannot be opened or decoded.
pub fn read_table(dir: &Path) -> Result<Vec<RecordBatch>, OutputError> {
    let mut out = Vec::new();
    for p in table_parts(dir)? {
        out.extend(read_part(&p)?);
    }
    Ok(out)
}

/// A column of a batch by name, downcast to its array type; the message names what is wrong.
///
/// # Errors
/// The column is missing or of another type.
pub fn column<'a, T: 'static>(b: &'a RecordBatch, name: &str) -> Result<&'a T, OutputError> {
    let err = |missing| OutputError::Column(name.into(), missing);
    b.column_by_name(name)
        .ok_or_else(|| err(true))?
        .as_any()
        .downcast_ref::<T>()
        .ok_or_else(|| err(false))
}

/// A float column as f64 values, whether stored as float64 or float32 (frames written with
/// `precision: F32`).
///
/// # Errors
/// The column is missing or not a float column.
pub fn floats(b: &RecordBatch, name: &str) -> Result<Vec<f64>, OutputError> {
    let c = b
        .column_by_name(name)
        .ok_or_else(|| OutputError::Column(name.to_string(), true))?;
    if let Some(a) = c.as_any().downcast_ref::<Float64Array>() {
        Ok(a.values().to_vec())
    } else if let Some(a) = c.as_any().downcast_ref::<Float32Array>() {
        Ok(a.values().iter().map(|&v| f64::from(v)).collect())
    } else {
        Err(OutputError::Column(name.to_string(), false))
    }
}
