//! The run's tables: `TableWriter`, one chunked table, and `Tables`, all of them by name, each
//! registered on first use and flushed as a part.

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::path::{Path, PathBuf};

use arrow_array::RecordBatch;
use arrow_schema::SchemaRef;
use bevy_ecs::prelude::Resource;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

use super::columns::Columns;
use super::writer::sync_dir;
use super::{MAX_PENDING_ROWS, OutputError, io};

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
