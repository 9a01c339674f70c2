//! `Scenario` (offboard's two-stage loader, its errors raised as `ScenarioError`) and
//! `analyze` (offboard's analysis, the object `offboard analyze --json` prints).

use crate::arrays::{rows_to_numpy, to_numpy};
use crate::ScenarioError;
use offboard::scenario::{self as scn, PlantKind, Scenario as Inner};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A built-in scenario: name, file text, and the model files it names (relative path, text).
type Builtin = (
    &'static str,
    &'static str,
    &'static [(&'static str, &'static str)],
);

/// Scenarios compiled into the extension (so the environments have a default without the
/// repository).
const BUILTIN: [Builtin; 2] = [
    (
        "paper-case-study",
        include_str!("../../scenarios/paper-case-study.toml"),
        &[(
            "models/sitl-identified.toml",
            include_str!("../../scenarios/models/sitl-identified.toml"),
        )],
    ),
    (
        "paper-linear",
        include_str!("../../scenarios/paper-linear.toml"),
        &[],
    ),
];

/// The Python exception for a scenario error: message as the CLI prints it, plus attributes.
pub fn scenario_err(py: Python<'_>, e: &scn::ScenarioError) -> PyErr {
    let err = ScenarioError::new_err(e.to_string());
    let v = err.value(py);
    let set = |k: &str, val: Py<PyAny>| {
        let _ = v.setattr(k, val);
    };
    let none = || py.None();
    let s = |x: &str| PyString::new(py, x).into_any().unbind();
    match e {
        scn::ScenarioError::Io { file, reason } => {
            set("file", s(&file.display().to_string()));
            set("field", s(""));
            set("value", none());
            set("reason", s(reason));
            set("line", none());
            set("column", none());
        }
        scn::ScenarioError::Parse {
            file,
            line,
            column,
            field,
            reason,
        } => {
            set("file", s(&file.display().to_string()));
            set("field", s(field));
            set("value", none());
            set("reason", s(reason));
            set(
                "line",
                line.into_pyobject(py)
                    .map(|o| o.into_any().unbind())
                    .unwrap_or_else(|_| none()),
            );
            set(
                "column",
                column
                    .into_pyobject(py)
                    .map(|o| o.into_any().unbind())
                    .unwrap_or_else(|_| none()),
            );
        }
        scn::ScenarioError::Invalid {
            file,
            field,
            value,
            reason,
        } => {
            set("file", s(&file.display().to_string()));
            set("field", s(field));
            set("value", s(value));
            set("reason", s(reason));
            set("line", none());
            set("column", none());
        }
    }
    err
}

/// A Python value as TOML (dicts -> tables, lists/tuples/arrays -> arrays); `at` is the dotted
/// key for errors.
fn to_toml(v: &Bound<'_, PyAny>, at: &str) -> PyResult<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract().map_err(|_| {
            PyValueError::new_err(format!("scenario dict: `{at}`: integer out of range"))
        })?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, val) in d.iter() {
            let key: String = k.extract().map_err(|_| {
                PyTypeError::new_err(format!("scenario dict: `{at}`: keys must be str, got {k}"))
            })?;
            let path = if at.is_empty() {
                key.clone()
            } else {
                format!("{at}.{key}")
            };
            t.insert(key, to_toml(&val, &path)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut out = Vec::new();
        for (i, item) in v.try_iter()?.enumerate() {
            out.push(to_toml(&item?, &format!("{at}[{i}]"))?);
        }
        return Ok(toml::Value::Array(out));
    }
    // NumPy arrays and scalars: their plain Python form.
    if v.hasattr("tolist")? {
        return to_toml(&v.call_method0("tolist")?, at);
    }
    let ty = v
        .get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_default();
    Err(PyTypeError::new_err(format!(
        "scenario dict: `{at}`: a {ty} has no TOML form (use dict, list, str, int, float, bool)"
    )))
}

/// Load from a path (str / os.PathLike) or a dict laid out as the TOML file.
pub fn load_any(py: Python<'_>, source: &Bound<'_, PyAny>) -> PyResult<Inner> {
    if let Ok(s) = source.cast::<Scenario>() {
        return Ok((*s.borrow().inner).clone());
    }
    if source.is_instance_of::<PyDict>() {
        let toml::Value::Table(t) = to_toml(source, "")? else {
            unreachable!("a dict converts to a table")
        };
        let text = toml::to_string(&t)
            .map_err(|e| PyValueError::new_err(format!("scenario dict: {e}")))?;
        // Relative model paths in a dict resolve against the current directory.
        return scn::parse(&text, Path::new("<dict>")).map_err(|e| scenario_err(py, &e));
    }
    let path: PathBuf = source.extract().map_err(|_| {
        PyTypeError::new_err(
            "scenario: expected a path (str or os.PathLike), a dict or a tiltswarm.Scenario",
        )
    })?;
    scn::load(&path).map_err(|e| scenario_err(py, &e))
}

fn builtin(py: Python<'_>, name: &str) -> PyResult<Inner> {
    let Some((_, text, models)) = BUILTIN.iter().find(|(n, _, _)| *n == name) else {
        let names: Vec<&str> = BUILTIN.iter().map(|b| b.0).collect();
        return Err(PyValueError::new_err(format!(
            "builtin scenario {name:?}: unknown; accepted: {}",
            names.join(", ")
        )));
    };
    let file = PathBuf::from(format!("{name}.toml (built into tiltswarm)"));
    let mut text = text.to_string();
    if !models.is_empty() {
        // The model file goes inline as plant.x..yaw, so nothing is read from disk.
        let mut t: toml::Table = text
            .parse()
            .map_err(|e| PyValueError::new_err(format!("{}: {e}", file.display())))?;
        if let Some(toml::Value::Table(plant)) = t.get_mut("plant") {
            if let Some(toml::Value::String(m)) = plant.get("model").cloned() {
                if let Some((_, mtext)) = models.iter().find(|(p, _)| *p == m) {
                    let mt: toml::Table = mtext
                        .parse()
                        .map_err(|e| PyValueError::new_err(format!("{m}: {e}")))?;
                    plant.remove("model");
                    for ch in scn::CHANNEL_NAMES {
                        if let Some(toml::Value::Table(c)) = mt.get(ch) {
                            let mut c2 = toml::Table::new();
                            for k in ["num", "den"] {
                                if let Some(v) = c.get(k) {
                                    c2.insert(k.to_string(), v.clone());
                                }
                            }
                            plant.insert(ch.to_string(), toml::Value::Table(c2));
                        }
                    }
                }
            }
        }
        text = toml::to_string(&t)
            .map_err(|e| PyValueError::new_err(format!("{}: {e}", file.display())))?;
    }
    scn::parse(&text, &file).map_err(|e| scenario_err(py, &e))
}

fn matrix<'py>(py: Python<'py>, m: &nalgebra::DMatrix<f64>) -> PyResult<Bound<'py, PyAny>> {
    let (r, c) = m.shape();
    let flat: Vec<f64> = (0..r)
        .flat_map(|i| (0..c).map(move |j| m[(i, j)]))
        .collect();
    to_numpy(py, &flat, &[r, c])
}

fn json_loads<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

fn analyze_inner<'py>(py: Python<'py>, s: &Inner) -> PyResult<Bound<'py, PyAny>> {
    let Some(input) = s.analysis_input() else {
        return Err(PyValueError::new_err(format!(
            "{}: field `plant`: no channel model to analyse (give plant.x..yaw or plant.model)",
            s.file.display()
        )));
    };
    let rep = py
        .detach(|| offboard::analysis::analyze(&input))
        .map_err(|e| {
            PyValueError::new_err(format!("{}: analysis failed: {e}", s.file.display()))
        })?;
    let text = serde_json::to_string(&rep)
        .map_err(|e| PyValueError::new_err(format!("serialising the report: {e}")))?;
    json_loads(py, &text)
}

/// analyze(scenario) -> dict
///
/// The analysis `offboard analyze SCENARIO --json` prints (channel properties, eig(L + P_G),
/// beta_star, critical channel, winding counts, stable_at_beta), as Python objects. `scenario`
/// is a path, a dict laid out as the TOML file, or a `Scenario`. Raises `ScenarioError` for a bad
/// scenario (as the CLI's exit 2) and ValueError when there is no model to analyse.
#[pyfunction]
pub fn analyze<'py>(py: Python<'py>, scenario: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let s = load_any(py, scenario)?;
    analyze_inner(py, &s)
}

/// A validated scenario file (offboard's loader: unknown fields, bad values and unreachable
/// agents are refused with `ScenarioError` naming file, field and value).
///
/// Scenario(source): a path (str / os.PathLike), a dict laid out as the TOML file, or a
/// Scenario. `Scenario.builtin(name)` gives a scenario compiled into the package.
/// Frames NED (m), radians, seconds; agents 0-based here (agent k of the file is index k - 1).
#[pyclass(module = "tiltswarm._core", frozen)]
pub struct Scenario {
    pub inner: Arc<Inner>,
}

#[pymethods]
impl Scenario {
    #[new]
    fn new(py: Python<'_>, source: &Bound<'_, PyAny>) -> PyResult<Scenario> {
        Ok(Scenario {
            inner: Arc::new(load_any(py, source)?),
        })
    }

    /// builtin(name): "paper-case-study" (six SITL tricopters, the default of the
    /// environments) or "paper-linear" (the paper's Section V).
    #[staticmethod]
    #[pyo3(name = "builtin")]
    fn builtin_py(py: Python<'_>, name: &str) -> PyResult<Scenario> {
        Ok(Scenario {
            inner: Arc::new(builtin(py, name)?),
        })
    }

    /// Names of the built-in scenarios.
    #[staticmethod]
    fn builtins() -> Vec<&'static str> {
        BUILTIN.iter().map(|b| b.0).collect()
    }

    /// The analysis of `offboard analyze --json` (see `tiltswarm.analyze`).
    fn analyze<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        analyze_inner(py, &self.inner)
    }

    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }
    #[getter]
    fn description(&self) -> &str {
        &self.inner.description
    }
    #[getter]
    fn file(&self) -> String {
        self.inner.file.display().to_string()
    }
    #[getter]
    fn agents(&self) -> usize {
        self.inner.agents()
    }
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed
    }
    #[getter]
    fn duration_s(&self) -> f64 {
        self.inner.duration_s
    }
    #[getter]
    fn speedup(&self) -> f64 {
        self.inner.speedup
    }
    #[getter]
    fn log_hz(&self) -> f64 {
        self.inner.log_hz
    }
    /// "linear" or "sitl".
    #[getter]
    fn plant_kind(&self) -> &'static str {
        self.inner.plant.kind_name()
    }
    /// Take-off height above home (m, positive up) of a sitl plant; None for a linear plant.
    #[getter]
    fn takeoff_alt_m(&self) -> Option<f64> {
        match &self.inner.plant.kind {
            PlantKind::Sitl(s) => Some(s.takeoff_alt_m),
            PlantKind::Linear { .. } => None,
        }
    }
    /// Steady wind of a sitl plant, NED m/s.
    #[getter]
    fn wind_ned_mps(&self) -> Option<[f64; 3]> {
        match &self.inner.plant.kind {
            PlantKind::Sitl(s) => Some(s.wind_ned_mps),
            PlantKind::Linear { .. } => None,
        }
    }
    #[getter]
    fn beta(&self) -> f64 {
        self.inner.controller.beta
    }
    /// Control rate of (19) (Hz).
    #[getter]
    fn rate_hz(&self) -> f64 {
        self.inner.controller.rate_hz
    }
    #[getter]
    fn feedforward(&self) -> bool {
        self.inner.controller.feedforward
    }
    /// (agents, 3) spawn points, NED m.
    #[getter]
    fn spawn<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        rows_to_numpy(py, &self.inner.spawn)
    }
    /// Graph Laplacian L (agents x agents).
    #[getter]
    fn laplacian<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix(py, &self.inner.laplacian)
    }
    /// K = L + P_G (Property 1: K > 0).
    #[getter]
    fn k_matrix<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        matrix(py, &self.inner.k_matrix)
    }
    /// Pinning gains w_0i (the leader's edge to each agent).
    #[getter]
    fn pinning(&self) -> Vec<f64> {
        self.inner.graph.pinning().to_vec()
    }
    /// neighbours[i] = [(j, w_ij), ...], 0-based.
    #[getter]
    fn neighbours(&self) -> Vec<Vec<(usize, f64)>> {
        (0..self.inner.graph.len())
            .map(|i| self.inner.graph.neighbours(i).to_vec())
            .collect()
    }
    /// [{name, start_s, end_s, reference (6,), velocity (6,), offsets (agents, 6)}], NED, rad.
    #[getter]
    fn phases<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let mut out = Vec::new();
        for p in &self.inner.phases {
            let d = PyDict::new(py);
            d.set_item("name", &p.name)?;
            d.set_item("start_s", p.start_s)?;
            d.set_item("end_s", p.end_s)?;
            d.set_item("reference", p.reference.to_vec())?;
            d.set_item("velocity", p.velocity.to_vec())?;
            d.set_item("offsets", rows_to_numpy(py, &p.offsets)?)?;
            out.push(d);
        }
        Ok(out)
    }
    /// checks.final_max_error_m (m).
    #[getter]
    fn final_max_error_m(&self) -> f64 {
        self.inner.checks.final_max_error_m
    }
    /// checks.min_separation_m (m), None when not checked.
    #[getter]
    fn min_separation_m(&self) -> Option<f64> {
        self.inner.checks.min_separation_m
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario({:?}, agents={}, plant={:?}, file={:?})",
            self.inner.name,
            self.inner.agents(),
            self.inner.plant.kind_name(),
            self.inner.file.display().to_string()
        )
    }
}
