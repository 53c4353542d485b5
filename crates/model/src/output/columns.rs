//! `Columns`: a batch built column by column after the step, stage and time columns.

use std::sync::Arc;

use arrow_array::{
    Array, BooleanArray, Float32Array, Float64Array, Int32Array, Int64Array, StringArray,
};
use arrow_schema::SchemaRef;

/// Floating-point width of written coordinates.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize, PartialEq, Eq)]
pub enum Precision {
    /// float64 (default).
    #[default]
    F64,
    /// float32 (half the size).
    F32,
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
    pub(super) arrays: Vec<arrow_array::ArrayRef>,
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

/// Shared helper: an `Arc`'d schema from fields.
#[must_use]
pub fn schema(fields: Vec<arrow_schema::Field>) -> SchemaRef {
    Arc::new(arrow_schema::Schema::new(fields))
}
