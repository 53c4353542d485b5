//! The bridge of a Python probe: read-only numpy views of engine memory, the rows a probe
//! returns as table columns, the cells' polarity angles as bytes.

use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString};

use tissue_ecs::output::Columns;
use tissue_ecs::tissue::{Now, Polarity, Slot};

/// A read-only numpy view of engine memory (`numpy.asarray(view)`), through numpy's array
/// interface: no copy. It is valid only while the probe that received it runs.
#[pyclass(module = "tissue_ecs._native", frozen)]
pub(crate) struct ArrayView {
    pub(crate) ptr: usize,
    pub(crate) len: usize,
}

#[pymethods]
impl ArrayView {
    #[getter]
    fn __array_interface__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("shape", (self.len,))?;
        d.set_item("typestr", "<f8")?;
        d.set_item("data", (self.ptr, true))?;
        d.set_item("version", 3)?;
        Ok(d)
    }
}

/// The rows a Python probe returned (`tissue_ecs._probe.rows`: a dict of equal-length lists
/// of int, float, str or bool) as table columns after `step`, `stage` and `time`.
pub(crate) fn probe_columns(now: &Now<'_>, rows: &Bound<'_, PyDict>) -> PyResult<Columns> {
    let n = rows.values().iter().next().map_or(Ok(0), |v| v.len())?;
    let mut cols = now.columns(n);
    for (k, v) in rows.iter() {
        let name: String = k.extract()?;
        let list = v.cast::<PyList>()?;
        if list.len() != n {
            return Err(PyValueError::new_err(format!(
                "column `{name}` has {} rows, the first column {n}",
                list.len()
            )));
        }
        let all = |f: &dyn Fn(&Bound<'_, PyAny>) -> bool| list.iter().all(|x| f(&x));
        cols = if all(&|x| x.is_instance_of::<PyBool>()) {
            cols.i64(
                &name,
                list.iter()
                    .map(|x| i64::from(x.extract::<bool>().unwrap_or(false))),
            )
        } else if all(&|x| x.is_instance_of::<PyInt>() && !x.is_instance_of::<PyBool>()) {
            let v: Vec<i64> = list.extract()?;
            cols.i64(&name, v)
        } else if all(&|x| {
            x.is_instance_of::<PyFloat>() || x.is_instance_of::<PyInt>() || x.is_none()
        }) {
            let v: Vec<Option<f64>> = list.extract()?;
            cols.opt_f64(&name, v)
        } else if all(&|x| x.is_instance_of::<PyString>()) {
            let v: Vec<String> = list.extract()?;
            cols.str(&name, v)
        } else {
            return Err(PyTypeError::new_err(format!(
                "column `{name}` mixes types or holds something other than int, float, str or bool"
            )));
        };
    }
    Ok(cols)
}

/// The cells' polarity angles in slot order (the beads' order) as little-endian f64 bytes (the query's order is
/// the ECS's, not the cells').
pub(crate) fn polarity_bytes<'a>(cells: impl Iterator<Item = (&'a Slot, &'a Polarity)>) -> Vec<u8> {
    let mut theta: Vec<(u32, f64)> = cells.map(|(c, p)| (c.0, p.theta)).collect();
    theta.sort_by_key(|c| c.0);
    theta.iter().flat_map(|c| c.1.to_le_bytes()).collect()
}
