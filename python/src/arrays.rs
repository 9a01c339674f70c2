//! NumPy arrays in and out through the buffer protocol and `numpy.frombuffer`.
//!
//! The `numpy` crate would pull in ndarray, which turns on features of num-complex and
//! matrixmultiply that the workspace does not use: nalgebra, clarabel and offboard would then
//! be compiled a second time for `pip install ./python` instead of reused from the workspace
//! build. Reading a float64 buffer and handing back bytes to `numpy.frombuffer` needs neither.

use pyo3::buffer::PyBuffer;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyList, PyTuple};

/// A shape as NumPy prints it: (3, 6), (6,).
fn shape_str(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_default()
}

/// `obj` as a C-contiguous float64 array: NumPy arrays must already be float64 (a wrong dtype
/// is a TypeError naming it, never a silent cast); lists and tuples are converted.
fn as_f64_array<'py>(
    py: Python<'py>,
    name: &str,
    obj: &Bound<'py, PyAny>,
) -> PyResult<PyBuffer<f64>> {
    let np = py.import("numpy")?;
    let arr = if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        np.call_method1("asarray", (obj, "float64")).map_err(|e| {
            PyTypeError::new_err(format!("{name}: cannot read as float64 numbers: {e}"))
        })?
    } else if obj.is_instance(&np.getattr("ndarray")?)? {
        let dtype = obj.getattr("dtype")?;
        if dtype.getattr("name")?.extract::<String>()? != "float64" {
            return Err(PyTypeError::new_err(format!(
                "{name}: expected a float64 array, got dtype {}",
                dtype.getattr("name")?
            )));
        }
        np.call_method1("ascontiguousarray", (obj,))?
    } else {
        return Err(PyTypeError::new_err(format!(
            "{name}: expected a float64 NumPy array, got {}",
            type_name(obj)
        )));
    };
    PyBuffer::<f64>::get(&arr).map_err(|e| PyTypeError::new_err(format!("{name}: {e}")))
}

/// A (rows, c) float64 matrix with c one of `cols`, row-major, every entry finite.
///
/// # Errors
/// TypeError for a wrong type or dtype, ValueError for a wrong shape or a non-finite entry,
/// each naming the argument (and the entry).
pub fn matrix(
    py: Python<'_>,
    name: &str,
    obj: &Bound<'_, PyAny>,
    rows: usize,
    cols: &[usize],
) -> PyResult<(usize, Vec<f64>)> {
    let buf = as_f64_array(py, name, obj)?;
    let shape = buf.shape().to_vec();
    let want = || {
        cols.iter()
            .map(|c| format!("({rows}, {c})"))
            .collect::<Vec<_>>()
            .join(" or ")
    };
    if shape.len() != 2 || shape[0] != rows || !cols.contains(&shape[1]) {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape {}, got {}",
            want(),
            shape_str(&shape)
        )));
    }
    let v = buf.to_vec(py)?;
    let c = shape[1];
    if let Some(k) = v.iter().position(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}[{}, {}] = {}: every entry must be finite",
            k / c,
            k % c,
            v[k]
        )));
    }
    Ok((c, v))
}

/// A (len,) float64 vector, every entry finite (`len` None: any length).
///
/// # Errors
/// As [`matrix`].
pub fn vector(
    py: Python<'_>,
    name: &str,
    obj: &Bound<'_, PyAny>,
    len: Option<usize>,
) -> PyResult<Vec<f64>> {
    let buf = as_f64_array(py, name, obj)?;
    let shape = buf.shape().to_vec();
    if shape.len() != 1 || len.is_some_and(|n| shape[0] != n) {
        let want = len.map_or("(N,)".to_string(), |n| format!("({n},)"));
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape {want}, got {}",
            shape_str(&shape)
        )));
    }
    let v = buf.to_vec(py)?;
    if let Some(k) = v.iter().position(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}[{k}] = {}: every entry must be finite",
            v[k]
        )));
    }
    Ok(v)
}

/// A new float64 NumPy array of `shape` holding `data` (row-major).
pub fn to_numpy<'py>(
    py: Python<'py>,
    data: &[f64],
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let bytes: Vec<u8> = data.iter().flat_map(|x| x.to_ne_bytes()).collect();
    let ba = PyByteArray::new(py, &bytes);
    let np = py.import("numpy")?;
    np.call_method1("frombuffer", (ba, "float64"))?
        .call_method1("reshape", (PyTuple::new(py, shape)?,))
}

/// A new bool NumPy array of `shape`.
pub fn bools_to_numpy<'py>(
    py: Python<'py>,
    data: &[bool],
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let bytes: Vec<u8> = data.iter().map(|&b| u8::from(b)).collect();
    let ba = PyByteArray::new(py, &bytes);
    let np = py.import("numpy")?;
    np.call_method1("frombuffer", (ba, "bool"))?
        .call_method1("reshape", (PyTuple::new(py, shape)?,))
}

/// Rows of fixed width as one row-major array.
pub fn rows_to_numpy<'py, const C: usize>(
    py: Python<'py>,
    rows: &[[f64; C]],
) -> PyResult<Bound<'py, PyAny>> {
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    to_numpy(py, &flat, &[rows.len(), C])
}
