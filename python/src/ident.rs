//! `identify_channel`: offboard's NI-constrained identification of one SISO channel (MOESP for
//! A and C, B under the NI lemma; paper §III-D, NI_THEORY §2) on data sampled in Python.

use crate::arrays::vector;
use nalgebra::DMatrix;
use offboard::ident::{identify_channel as fit, BMethod, Data, FitOptions};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn data(
    py: Python<'_>,
    names: [&str; 2],
    u: &Bound<'_, PyAny>,
    y: &Bound<'_, PyAny>,
) -> PyResult<Data> {
    let u = vector(py, names[0], u, None)?;
    let y = vector(py, names[1], y, None)?;
    if u.len() != y.len() {
        return Err(PyValueError::new_err(format!(
            "{} has {} samples, {} has {}",
            names[0],
            u.len(),
            names[1],
            y.len()
        )));
    }
    Ok(Data {
        u: DMatrix::from_column_slice(u.len(), 1, &u),
        y: DMatrix::from_column_slice(y.len(), 1, &y),
    })
}

/// identify_channel(u, y, ts, u_val=None, y_val=None, order=2, name="x") -> dict
///
/// u, y: float64 (N,) samples of the setpoint and the output of one channel, u[k] held over
/// [k ts, (k + 1) ts) (ZOH), ts in s. Optional validation data of another experiment. Returns
/// {name, ts, num, den (continuous time, highest power first, seconds), fit_estimation,
/// fit_validation (NRMSE %), ni_certificate_residual, unconstrained_num, properties (the exact
/// NI / SNI / passivity verdicts, as in `analyze`)}: what `offboard identify` writes per channel.
#[pyfunction]
#[pyo3(signature = (u, y, ts, u_val=None, y_val=None, order=2, name="x"))]
#[allow(
    clippy::too_many_arguments,
    reason = "the Python function's keyword arguments"
)]
pub fn identify_channel<'py>(
    py: Python<'py>,
    u: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
    ts: f64,
    u_val: Option<&Bound<'py, PyAny>>,
    y_val: Option<&Bound<'py, PyAny>>,
    order: usize,
    name: &str,
) -> PyResult<Bound<'py, PyDict>> {
    if !(ts.is_finite() && ts > 0.0) {
        return Err(PyValueError::new_err(format!(
            "ts = {ts}: the sample time must be finite and > 0 (s)"
        )));
    }
    if !(1..=4).contains(&order) {
        return Err(PyValueError::new_err(format!(
            "order = {order}: must be in 1..=4"
        )));
    }
    let est = data(py, ["u", "y"], u, y)?;
    let val = match (&u_val, &y_val) {
        (Some(a), Some(b)) => Some(data(py, ["u_val", "y_val"], a, b)?),
        (None, None) => None,
        _ => {
            return Err(PyValueError::new_err(
                "give both u_val and y_val, or neither",
            ))
        }
    };
    let opts = FitOptions {
        order,
        method: BMethod::Auto,
        ..FitOptions::default()
    };
    let f = py
        .detach(|| fit(name, &est, val.as_ref(), ts, &opts))
        .map_err(|e| PyValueError::new_err(format!("identifying channel {name}: {e}")))?;
    let d = PyDict::new(py);
    d.set_item("name", &f.name)?;
    d.set_item("ts", f.ts)?;
    d.set_item("num", f.tf.num.clone())?;
    d.set_item("den", f.tf.den.clone())?;
    d.set_item("fit_estimation", f.fit_estimation)?;
    d.set_item("fit_validation", f.fit_validation)?;
    d.set_item("ni_certificate_residual", f.cert_residual)?;
    d.set_item("unconstrained_num", f.unconstrained_tf.num.clone())?;
    let props =
        serde_json::to_string(&f.properties()).map_err(|e| PyValueError::new_err(e.to_string()))?;
    d.set_item(
        "properties",
        py.import("json")?.call_method1("loads", (props,))?,
    )?;
    Ok(d)
}
