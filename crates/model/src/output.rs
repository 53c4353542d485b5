//! Parquet output: chunked tables that survive a killed run, and the run manifest
//! (`docs/output.md` documents every table and column).
//!
//! Each table is a directory of self-contained Parquet files `part-000000.parquet`,
//! `part-000001.parquet`, ... Rows are buffered in memory and written out as a new part when the
//! scene's flush trigger fires, when a table's buffer grows past [`MAX_PENDING_ROWS`], and when the
//! run ends (normally or not). A part is written to a hidden temporary file (`.part-....tmp`,
//! ignored by pyarrow, pandas and polars), synced, and renamed into place, so a run killed at any
//! moment leaves only complete parts behind.

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{
    Array, BooleanArray, Float32Array, Float64Array, Int32Array, Int64Array, RecordBatch,
    StringArray,
};
use arrow_schema::SchemaRef;
use bevy_ecs::prelude::Resource;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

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

/// One chunked Parquet table.
#[derive(Debug)]
pub struct TableWriter {
    name: String,
    dir: PathBuf,
    schema: SchemaRef,
    pending: Vec<RecordBatch>,
    pending_rows: usize,
    next_part: u32,
    rows_written: u64,
}

impl TableWriter {
    /// Table name (its directory name).
    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Part files written so far.
    #[must_use]
    pub fn parts(&self) -> u32 {
        self.next_part
    }
    /// Rows written to part files so far.
    #[must_use]
    pub fn rows_written(&self) -> u64 {
        self.rows_written
    }

    fn flush(&mut self) -> Result<(), OutputError> {
        if self.pending_rows == 0 {
            return Ok(());
        }
        self.write_part()
    }

    /// Writes the buffered rows (possibly none) as the next part; a failed write leaves no
    /// temporary file behind.
    fn write_part(&mut self) -> Result<(), OutputError> {
        let result = self.try_write_part();
        if result.is_err() {
            let _ = fs::remove_file(self.tmp_path());
        }
        result
    }

    fn tmp_path(&self) -> PathBuf {
        self.dir
            .join(format!(".part-{:06}.parquet.tmp", self.next_part))
    }

    fn try_write_part(&mut self) -> Result<(), OutputError> {
        let file_name = format!("part-{:06}.parquet", self.next_part);
        let final_path = self.dir.join(&file_name);
        let tmp_path = self.tmp_path();
        let file = File::create(&tmp_path).map_err(io(&tmp_path))?;
        let props = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .build();
        let parquet_err = |source| OutputError::Parquet(tmp_path.clone(), source);
        let mut writer =
            ArrowWriter::try_new(file, self.schema.clone(), Some(props)).map_err(parquet_err)?;
        for b in &self.pending {
            writer.write(b).map_err(parquet_err)?;
        }
        let file = writer.into_inner().map_err(parquet_err)?;
        file.sync_all().map_err(io(&tmp_path))?;
        drop(file);
        fs::rename(&tmp_path, &final_path).map_err(io(&final_path))?;
        sync_dir(&self.dir)?;
        self.next_part += 1;
        self.rows_written += self.pending_rows as u64;
        self.pending.clear();
        self.pending_rows = 0;
        Ok(())
    }
}

fn sync_dir(dir: &Path) -> Result<(), OutputError> {
    File::open(dir).and_then(|d| d.sync_all()).map_err(io(dir))
}

/// The run's tables, by name. Built-in probes and user systems write through the same resource.
#[derive(Resource, Debug)]
pub struct Tables {
    dir: Option<PathBuf>,
    tables: BTreeMap<String, TableWriter>,
    /// Tables of a checkpoint not registered when it was restored (a user's probe added after
    /// the resume): (parts, rows) they continue from once registered.
    restored: BTreeMap<String, (u32, u64)>,
}

impl Tables {
    /// Tables under the run directory `dir`; `None` keeps nothing (for tests and benchmarks).
    #[must_use]
    pub fn new(dir: Option<PathBuf>) -> Self {
        Self {
            dir,
            tables: BTreeMap::new(),
            restored: BTreeMap::new(),
        }
    }

    /// The run directory, if output is on.
    #[must_use]
    pub fn dir(&self) -> Option<&Path> {
        self.dir.as_deref()
    }

    /// Registers a table (idempotent for the same schema) and creates its directory.
    ///
    /// # Errors
    /// The directory cannot be created, or the name is taken with another schema.
    pub fn register(&mut self, name: &str, schema: SchemaRef) -> Result<(), OutputError> {
        if let Some(t) = self.tables.get(name) {
            if t.schema != schema {
                return Err(OutputError::table(
                    name,
                    "registered twice with different schemas",
                ));
            }
            return Ok(());
        }
        if !valid_name(name) {
            return Err(OutputError::table(
                name,
                "table names use letters, digits and `_` only (`analysis/NAME` for a table beside the analysis tables)",
            ));
        }
        let dir = self
            .dir
            .as_ref()
            .map_or_else(PathBuf::new, |d| d.join(name));
        if self.dir.is_some() {
            fs::create_dir_all(&dir).map_err(io(&dir))?;
        }
        self.tables.insert(
            name.to_string(),
            TableWriter {
                name: name.into(),
                dir,
                schema,
                pending: Vec::new(),
                pending_rows: 0,
                next_part: self.restored.get(name).map_or(0, |r| r.0),
                rows_written: self.restored.get(name).map_or(0, |r| r.1),
            },
        );
        self.restored.remove(name);
        Ok(())
    }

    /// Whether table `name` is registered.
    #[must_use]
    pub fn has(&self, name: &str) -> bool {
        self.tables.contains_key(name)
    }

    /// Buffers a batch for table `name`.
    ///
    /// # Errors
    /// Unknown table, schema mismatch, or a failed write when the buffer is full.
    pub fn append(&mut self, name: &str, batch: RecordBatch) -> Result<(), OutputError> {
        let has_dir = self.dir.is_some();
        let t = self
            .tables
            .get_mut(name)
            .ok_or_else(|| OutputError::table(name, "not registered"))?;
        if batch.schema() != t.schema {
            return Err(OutputError::table(
                name,
                format!(
                    "batch schema {:?} differs from the table's {:?}",
                    batch.schema(),
                    t.schema
                ),
            ));
        }
        if !has_dir {
            t.rows_written += batch.num_rows() as u64;
            return Ok(());
        }
        t.pending_rows += batch.num_rows();
        t.pending.push(batch);
        if t.pending_rows >= MAX_PENDING_ROWS {
            t.flush()?;
        }
        Ok(())
    }

    /// Builds a batch of `schema` from `columns` and buffers it for table `name`, registering the
    /// table on first use.
    ///
    /// # Errors
    /// Columns that do not fit the schema, a schema clash, or a failed write.
    pub fn append_columns(
        &mut self,
        name: &str,
        schema: SchemaRef,
        columns: Vec<arrow_array::ArrayRef>,
    ) -> Result<(), OutputError> {
        self.register(name, schema.clone())?;
        let batch = RecordBatch::try_new(schema, columns)
            .map_err(|e| OutputError::table(name, e.to_string()))?;
        self.append(name, batch)
    }

    /// Writes every table's buffered rows as a new part.
    ///
    /// # Errors
    /// The first failed write (the other tables are still attempted).
    pub fn flush_all(&mut self) -> Result<(), OutputError> {
        let mut first = None;
        for t in self.tables.values_mut() {
            if let Err(e) = t.flush() {
                first.get_or_insert(e);
            }
        }
        first.map_or(Ok(()), Err)
    }

    /// Writes every table's buffered rows, and a part with the schema and no rows for every
    /// table that has no part yet, so that a table without rows (no T1 events, say) still reads
    /// as a table: `pl.read_parquet("RUN/analysis/t1_events/*.parquet")` gives zero rows rather
    /// than "no files". Call it when the run or analysis ends.
    ///
    /// # Errors
    /// The first failed write (the other tables are still attempted).
    pub fn finish(&mut self) -> Result<(), OutputError> {
        let mut first = self.flush_all().err();
        if self.dir.is_some() {
            for t in self.tables.values_mut().filter(|t| t.next_part == 0) {
                if let Err(e) = t.write_part() {
                    first.get_or_insert(e);
                }
            }
        }
        first.map_or(Ok(()), Err)
    }

    /// Cuts every table back to the state of a checkpoint: `counts` holds (name, parts, rows) as
    /// [`Self::summary`] gave them then. Parts written after it, and hidden temporary files, are
    /// removed; numbering continues from there. Buffered rows are dropped.
    ///
    /// A table of the checkpoint that is not registered (a probe's, added after a resume) is
    /// cut back on disk the same way and continues from there when it is registered.
    ///
    /// # Errors
    /// A table name of the checkpoint is invalid, or a file cannot be removed.
    pub fn restore(&mut self, counts: &[(String, u32, u64)]) -> Result<(), OutputError> {
        for (name, parts, rows) in counts {
            let dir = match self.tables.get_mut(name) {
                Some(t) => {
                    t.pending.clear();
                    t.pending_rows = 0;
                    t.next_part = *parts;
                    t.rows_written = *rows;
                    t.dir.clone()
                }
                None if valid_name(name) => {
                    self.restored.insert(name.clone(), (*parts, *rows));
                    self.dir
                        .as_ref()
                        .map_or_else(PathBuf::new, |d| d.join(name))
                }
                None => return Err(OutputError::table(name, "is not a valid table name")),
            };
            if self.dir.is_none() || !dir.is_dir() {
                continue;
            }
            let entries = fs::read_dir(&dir).map_err(io(&dir))?;
            for e in entries.filter_map(Result::ok) {
                let path = e.path();
                let Some(file) = path.file_name().and_then(|n| n.to_str()) else {
                    continue;
                };
                let stale = if file.starts_with('.') {
                    true
                } else {
                    file.strip_prefix("part-")
                        .and_then(|r| r.strip_suffix(".parquet"))
                        .and_then(|k| k.parse::<u32>().ok())
                        .is_some_and(|k| k >= *parts)
                };
                if stale {
                    fs::remove_file(&path).map_err(io(&path))?;
                }
            }
        }
        Ok(())
    }

    /// Summary per table: (name, parts, rows).
    #[must_use]
    pub fn summary(&self) -> Vec<(String, u32, u64)> {
        let mut all: Vec<(String, u32, u64)> = self
            .tables
            .values()
            .map(|t| (t.name.clone(), t.parts(), t.rows_written()))
            .collect();
        // Restored tables not written again since: a later resume still cuts them back.
        all.extend(self.restored.iter().map(|(n, r)| (n.clone(), r.0, r.1)));
        all.sort();
        all
    }
}

/// Whether `name` may name a table: letters, digits and `_`, or `analysis/` followed by such a
/// name (a user's table beside the analysis tables).
fn valid_name(name: &str) -> bool {
    let word = |w: &str| !w.is_empty() && w.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    word(name) || name.strip_prefix("analysis/").is_some_and(word)
}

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

/// Writes `value` as pretty JSON to `path` atomically (temporary file, sync, rename).
///
/// # Errors
/// Any failed file operation.
pub fn write_json_atomic(path: &Path, value: &serde_json::Value) -> Result<(), OutputError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("manifest.json");
    let tmp = dir.join(format!(".{name}.tmp"));
    let text = serde_json::to_string_pretty(value).unwrap_or_default() + "\n";
    write_via_temporary(&tmp, path, text.as_bytes())
        .map_err(|(path, source)| OutputError::Io(path, source))?;
    sync_dir(dir)
}

/// Writes `bytes` to `path` through the temporary `tmp` (written, synced, then renamed), so that
/// `path` is complete or untouched; on failure the temporary is removed (a full disk leaves
/// nothing behind). The error names the file that failed.
///
/// # Errors
/// The failed file operation, with its file.
pub fn write_via_temporary(
    tmp: &Path,
    path: &Path,
    bytes: &[u8],
) -> Result<(), (PathBuf, std::io::Error)> {
    use std::io::Write;
    let written = File::create(tmp)
        .and_then(|mut f| {
            f.write_all(bytes)?;
            f.sync_all()
        })
        .map_err(|e| (tmp.to_path_buf(), e))
        .and_then(|()| fs::rename(tmp, path).map_err(|e| (path.to_path_buf(), e)));
    if written.is_err() {
        let _ = fs::remove_file(tmp);
    }
    written
}

/// Floating-point width of written coordinates.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize, PartialEq, Eq)]
pub enum Precision {
    /// float64 (default).
    #[default]
    F64,
    /// float32 (half the size).
    F32,
}

/// Removes the directory `dir` and everything in it, if it exists.
///
/// # Errors
/// The removal failed, with the directory.
pub fn remove_dir(dir: &Path) -> Result<(), OutputError> {
    if dir.exists() {
        fs::remove_dir_all(dir).map_err(io(dir))?;
    }
    Ok(())
}

/// The columns of one batch for [`Tables::write`], named and typed, each non-nullable; the schema
/// follows from them, so a probe writes a table without building one.
///
/// ```
/// use tissue_ecs_model::output::{Columns, Tables};
/// let mut tables = Tables::new(None);
/// let cols = Columns::at(100, 1, 0.1, 2).i32("cell", [0, 1]).f64("area", [3.1, 2.9]);
/// tables.write("areas", cols).unwrap();
/// assert_eq!(tables.summary()[0], ("areas".to_string(), 0, 2));
/// ```
#[derive(Debug, Default)]
pub struct Columns {
    fields: Vec<arrow_schema::Field>,
    arrays: Vec<arrow_array::ArrayRef>,
}

impl Columns {
    /// No columns yet.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// The `step`, `stage` and `time` columns every built-in table starts with, repeated for
    /// `rows` rows.
    #[must_use]
    pub fn at(step: u64, stage: u32, time: f64, rows: usize) -> Self {
        Self::new()
            .i64("step", std::iter::repeat_n(step as i64, rows))
            .i32("stage", std::iter::repeat_n(stage as i32, rows))
            .f64("time", std::iter::repeat_n(time, rows))
    }

    fn push(mut self, name: &str, array: impl Array + 'static, nullable: bool) -> Self {
        let field = arrow_schema::Field::new(name, array.data_type().clone(), nullable);
        self.fields.push(field);
        self.arrays.push(Arc::new(array));
        self
    }

    /// A float64 column.
    #[must_use]
    pub fn f64(self, name: &str, values: impl IntoIterator<Item = f64>) -> Self {
        self.push(name, Float64Array::from_iter_values(values), false)
    }

    /// A float32 column.
    #[must_use]
    pub fn f32(self, name: &str, values: impl IntoIterator<Item = f32>) -> Self {
        self.push(name, Float32Array::from_iter_values(values), false)
    }

    /// An int64 column.
    #[must_use]
    pub fn i64(self, name: &str, values: impl IntoIterator<Item = i64>) -> Self {
        self.push(name, Int64Array::from_iter_values(values), false)
    }

    /// An int32 column.
    #[must_use]
    pub fn i32(self, name: &str, values: impl IntoIterator<Item = i32>) -> Self {
        self.push(name, Int32Array::from_iter_values(values), false)
    }

    /// A float64 column with nulls (`None`).
    #[must_use]
    pub fn opt_f64(self, name: &str, values: impl IntoIterator<Item = Option<f64>>) -> Self {
        self.push(name, values.into_iter().collect::<Float64Array>(), true)
    }

    /// An int64 column with nulls.
    #[must_use]
    pub fn opt_i64(self, name: &str, values: impl IntoIterator<Item = Option<i64>>) -> Self {
        self.push(name, values.into_iter().collect::<Int64Array>(), true)
    }

    /// An int32 column with nulls.
    #[must_use]
    pub fn opt_i32(self, name: &str, values: impl IntoIterator<Item = Option<i32>>) -> Self {
        self.push(name, values.into_iter().collect::<Int32Array>(), true)
    }

    /// A string column.
    #[must_use]
    pub fn str<S: AsRef<str>>(self, name: &str, values: impl IntoIterator<Item = S>) -> Self {
        self.push(name, StringArray::from_iter_values(values), false)
    }

    /// A string column with nulls.
    #[must_use]
    pub fn opt_str<S: AsRef<str>>(
        self,
        name: &str,
        v: impl IntoIterator<Item = Option<S>>,
    ) -> Self {
        self.push(name, v.into_iter().collect::<StringArray>(), true)
    }

    /// A boolean column.
    #[must_use]
    pub fn bool(self, name: &str, values: impl IntoIterator<Item = bool>) -> Self {
        let values: Vec<bool> = values.into_iter().collect();
        self.push(name, BooleanArray::from(values), false)
    }

    /// The schema these columns make.
    #[must_use]
    pub fn schema(&self) -> SchemaRef {
        schema(self.fields.clone())
    }
}

impl Tables {
    /// Buffers `columns` as a batch of table `name`, registering the table on first use.
    ///
    /// # Errors
    /// Columns of different lengths, a schema that differs from the table's, or a failed write.
    pub fn write(&mut self, name: &str, columns: Columns) -> Result<(), OutputError> {
        let schema = columns.schema();
        self.append_columns(name, schema, columns.arrays)
    }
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

/// Shared helper: an `Arc`'d schema from fields.
#[must_use]
pub fn schema(fields: Vec<arrow_schema::Field>) -> SchemaRef {
    Arc::new(arrow_schema::Schema::new(fields))
}
