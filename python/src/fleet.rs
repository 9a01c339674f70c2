//! `Fleet`: N vehicles of the pure core (`sitl::core::Vehicle`) stepped together. Inputs and
//! outputs are float64 NumPy arrays, one row per vehicle; the stepping runs with the GIL released.

use crate::arrays::{bools_to_numpy, matrix, rows_to_numpy, vector};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyString};
use sitl::autopilot::{Config, ParamTable, SensorConfig};
use sitl::core::{Profile, Setpoint, Vehicle, VehicleState};
use std::path::PathBuf;

/// Columns of `Fleet.state` (NED position and velocity, ZYX Euler angles, FRD body rates,
/// motor speeds, tilt angles).
pub const STATE_COLUMNS: [&str; 18] = [
    "x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r", "omega1", "omega2",
    "omega3", "alpha1", "alpha2", "alpha3",
];

/// Columns of a full setpoint row; a (N, 6) setpoint array gives the first block and the
/// feed-forward blocks are zero.
pub const SETPOINT_COLUMNS: [&str; 18] = [
    "x_d",
    "y_d",
    "z_d",
    "roll_d",
    "pitch_d",
    "yaw_d",
    "vx_ff",
    "vy_ff",
    "vz_ff",
    "ax_ff",
    "ay_ff",
    "az_ff",
    "roll_rate_ff",
    "pitch_rate_ff",
    "yaw_rate_ff",
    "roll_acc_ff",
    "pitch_acc_ff",
    "yaw_acc_ff",
];

/// The sensor profiles of `sitl --profile` (docs/sensors.md): `ideal` is truth, no noise;
/// `vision` and `gnss` fly on the EKF's estimate from simulated sensors.
const PROFILES: [&str; 3] = ["ideal", "vision", "gnss"];

/// Default hover height of a spawned fleet, NED z (m): 2 m above the ground plane.
const DEFAULT_HOVER_Z: f64 = -2.0;

/// Spacing of the default spawn grid (m), as `sitl --spawn grid`.
const GRID_SPACING_M: f64 = 3.0;

fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// The value of one params-dict entry as the f64 the parameter table takes (bool as 0/1, as a
/// params file's `true`).
fn param_value(name: &str, v: &Bound<'_, PyAny>) -> PyResult<f64> {
    if v.is_instance_of::<PyBool>() {
        return Ok(f64::from(u8::from(v.extract::<bool>()?)));
    }
    if v.is_instance_of::<PyInt>() || v.is_instance_of::<PyFloat>() {
        return v.extract::<f64>();
    }
    // NumPy scalars and other numbers: anything with __float__, but never a string.
    if !v.is_instance_of::<PyString>() {
        if let Ok(f) = v.extract::<f64>() {
            return Ok(f);
        }
    }
    Err(PyTypeError::new_err(format!(
        "params[{name:?}]: expected a number, got {}",
        v.get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_default()
    )))
}

/// `params=`: None (defaults), a dict {PARAM_NAME: value}, or the path of a TOML params file
/// (`sitl --params FILE`, same parser and errors).
fn config_from(params: Option<&Bound<'_, PyAny>>) -> PyResult<Config> {
    let Some(p) = params else {
        return Ok(Config::default());
    };
    if p.is_none() {
        return Ok(Config::default());
    }
    if let Ok(d) = p.cast::<PyDict>() {
        let mut table = ParamTable::new(Config::default());
        for (k, v) in d.iter() {
            let name: String = k.extract().map_err(|_| {
                PyTypeError::new_err(format!("params: keys are parameter names (str), got {k}"))
            })?;
            let value = param_value(&name, &v)?;
            let index = table
                .index_of(&name)
                .ok_or_else(|| value_error(format!("params: {name}: unknown parameter (names as in `sitl --params` and the PARAM protocol; see tiltswarm.param_names())")))?;
            table
                .set_f64(index, value)
                .map_err(|e| value_error(format!("params: {e}")))?;
        }
        return Ok(table.config().clone());
    }
    let path: PathBuf = p.extract().map_err(|_| {
        PyTypeError::new_err(
            "params: expected None, a dict {NAME: value} or the path of a TOML params file",
        )
    })?;
    sitl::runtime::cli::load_params_file(&path, Config::default()).map_err(|e| value_error(e.0))
}

fn parse_profile(profile: &str) -> PyResult<Profile> {
    Profile::parse(profile).ok_or_else(|| {
        value_error(format!(
            "profile {profile:?}: unknown sensor profile; accepted: {}",
            PROFILES.join(", ")
        ))
    })
}

/// Sensors, estimator and plant spread of vehicle `i` by the sitl runtime's own
/// `apply_sensors` (seeded SIM_SENS_SEED + i), the fleet's `seed` added to SIM_SENS_SEED, so
/// that seed 0 gives the streams of `sitl` instance i.
fn apply_sensors(v: &mut Vehicle, c: &SensorConfig, seed: u64, i: usize) -> PyResult<()> {
    let c = SensorConfig {
        seed: c.seed.wrapping_add(seed),
        ..c.clone()
    };
    sitl::runtime::vehicle::apply_sensors(v, &c, i)
        .map_err(|e| value_error(format!("vehicle {i}: sensors: {e}")))
}

fn state_row(s: &VehicleState) -> [f64; 18] {
    let mut r = [0.0; 18];
    for (k, block) in [s.p_n, s.v_n, s.euler, s.w_b, s.omega, s.alpha]
        .iter()
        .enumerate()
    {
        r[3 * k..3 * k + 3].copy_from_slice(block);
    }
    r
}

fn output_row(s: &VehicleState) -> [f64; 6] {
    [
        s.p_n[0], s.p_n[1], s.p_n[2], s.euler[0], s.euler[1], s.euler[2],
    ]
}

fn setpoint_row(r: &[f64]) -> Setpoint {
    let b = |k: usize| -> [f64; 3] { [r[3 * k], r[3 * k + 1], r[3 * k + 2]] };
    if r.len() == 6 {
        Setpoint {
            p_n: b(0),
            euler: b(1),
            ..Setpoint::default()
        }
    } else {
        Setpoint {
            p_n: b(0),
            euler: b(1),
            v_ff_n: b(2),
            a_ff_n: b(3),
            euler_rate_ff: b(4),
            euler_acc_ff: b(5),
        }
    }
}

/// N tricopters of the pure vehicle core, stepped together.
///
/// Fleet(n, params=None, profile="ideal", seed=0, dt=0.001, positions=None, yaw=None, hovering=True)
///
/// - params: None, a dict {PARAM_NAME: value} or the path of a TOML params file: the names,
///   ranges and validation of `sitl --params` (see `tiltswarm.param_names()`). Autopilot
///   parameters (COM_*, MIS_*, MPC_*, GF_*, NAV_*, SIM_*) are validated and kept but have no
///   effect: the pure core has no autopilot.
/// - profile: what the SMC flies on, as `sitl --profile`: "ideal" (truth, no noise), "vision"
///   or "gnss" (simulated sensors and the EKF; `Fleet.estimate`). None: the params'
///   SIM_SENS_PROF (default ideal).
/// - seed: base of the random streams; vehicle i's gust stream is WIND_SEED + seed + i (only
///   used when WIND_GUST > 0 and WIND_DRAG > 0), its sensor noise and SIM_SPREAD draw
///   SIM_SENS_SEED + seed + i (seed 0: those of `sitl` instance i). For a given seed the fleet
///   is bit-for-bit deterministic; with the ideal profile and no gust nothing is random.
/// - dt: physics step in s (1e-5 .. 0.02; `sitl --rate-hz` 50 .. 100000).
/// - positions (n, 3) NED m, yaw (n,) rad: initial poses (default: a 3 m grid, rows of
///   ceil(sqrt(n)), at NED z = -2 when hovering, on the ground otherwise).
/// - hovering: start armed at the exact hover trim (a hold setpoint there is an equilibrium);
///   False starts disarmed with the motors stopped.
#[pyclass(module = "tiltswarm._core")]
pub struct Fleet {
    vehicles: Vec<Vehicle>,
    config: Config,
    dt: f64,
    seed: u64,
    /// The constructor's `hovering` and the poses it was given: the defaults of `reset`.
    hovering: bool,
    spawn: Option<Vec<[f64; 3]>>,
    yaw0: Option<Vec<f64>>,
    setpoints: Vec<Setpoint>,
}

/// The positions and yaws a caller gave (None: defaulted).
type GivenPoses = (Option<Vec<[f64; 3]>>, Option<Vec<f64>>);

impl Fleet {
    fn grid(n: usize, z: f64) -> Vec<[f64; 3]> {
        let cols = (n as f64).sqrt().ceil().max(1.0) as usize;
        (0..n)
            .map(|i| {
                [
                    (i / cols) as f64 * GRID_SPACING_M,
                    (i % cols) as f64 * GRID_SPACING_M,
                    z,
                ]
            })
            .collect()
    }

    fn build(
        &mut self,
        py: Python<'_>,
        n: usize,
        positions: Option<&Bound<'_, PyAny>>,
        yaw: Option<&Bound<'_, PyAny>>,
        states: Option<&Bound<'_, PyAny>>,
        hovering: bool,
    ) -> PyResult<GivenPoses> {
        let given_p: Option<Vec<[f64; 3]>> = match positions.filter(|a| !a.is_none()) {
            Some(a) => Some(
                matrix(py, "positions", a, n, &[3])?
                    .1
                    .chunks(3)
                    .map(|c| [c[0], c[1], c[2]])
                    .collect(),
            ),
            None => None,
        };
        let given_yaw = match yaw.filter(|a| !a.is_none()) {
            Some(a) => Some(vector(py, "yaw", a, Some(n))?),
            None => None,
        };
        let p = given_p
            .clone()
            .or_else(|| self.spawn.clone())
            .unwrap_or_else(|| Self::grid(n, if hovering { DEFAULT_HOVER_Z } else { 0.0 }));
        let yaw = given_yaw
            .clone()
            .or_else(|| self.yaw0.clone())
            .unwrap_or_else(|| vec![0.0; n]);
        let states = match states.filter(|a| !a.is_none()) {
            Some(a) => Some(matrix(py, "states", a, n, &[18])?.1),
            None => None,
        };
        let c = &self.config;
        let mut vehicles = Vec::with_capacity(n);
        type Make = fn(
            sitl::core::VehicleParams,
            sitl::core::SmcGains,
            [f64; 3],
            f64,
        ) -> Result<Vehicle, sitl::core::ParamError>;
        let make: Make = if hovering {
            Vehicle::new_hovering
        } else {
            Vehicle::new
        };
        for i in 0..n {
            let mut v = make(c.vehicle.clone(), c.gains.clone(), p[i], yaw[i])
                .map_err(|e| value_error(format!("vehicle {i}: {e}")))?;
            let mut wind = c.wind.clone();
            wind.seed = wind.seed.wrapping_add(self.seed).wrapping_add(i as u64);
            v.try_set_wind(wind)
                .map_err(|e| value_error(format!("vehicle {i}: wind: {e}")))?;
            c.apply_plant(&mut v)
                .map_err(|e| value_error(format!("vehicle {i}: plant mismatch: {e}")))?;
            if let Some(s) = &states {
                let r = &s[18 * i..18 * i + 18];
                let b = |k: usize| -> [f64; 3] { [r[3 * k], r[3 * k + 1], r[3 * k + 2]] };
                let st = VehicleState {
                    t: 0.0,
                    p_n: b(0),
                    v_n: b(1),
                    a_n: [0.0; 3],
                    euler: b(2),
                    w_b: b(3),
                    omega: b(4),
                    alpha: b(5),
                    on_ground: false,
                };
                v.set_state(&st)
                    .map_err(|e| value_error(format!("states[{i}]: {e}")))?;
            }
            // After the state: the estimator starts from the truth it is given.
            apply_sensors(&mut v, &c.sensors, self.seed, i)?;
            vehicles.push(v);
        }
        self.setpoints = vehicles
            .iter()
            .map(|v| Setpoint::hold(v.state().p_n, v.state().euler[2]))
            .collect();
        self.vehicles = vehicles;
        Ok((given_p, given_yaw))
    }

    fn rows<'py, const C: usize>(
        &self,
        py: Python<'py>,
        f: impl Fn(&Vehicle) -> [f64; C],
    ) -> PyResult<Bound<'py, PyAny>> {
        let rows: Vec<[f64; C]> = self.vehicles.iter().map(f).collect();
        rows_to_numpy(py, &rows)
    }

    fn flags<'py>(
        &self,
        py: Python<'py>,
        f: impl Fn(&Vehicle) -> bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<bool> = self.vehicles.iter().map(f).collect();
        bools_to_numpy(py, &v, &[v.len()])
    }
}

#[pymethods]
impl Fleet {
    #[new]
    #[pyo3(signature = (n, params=None, profile=None, seed=0, dt=sitl::core::DEFAULT_DT, positions=None, yaw=None, hovering=true))]
    #[allow(
        clippy::too_many_arguments,
        reason = "the Python constructor's keyword arguments"
    )]
    fn new(
        py: Python<'_>,
        n: i64,
        params: Option<&Bound<'_, PyAny>>,
        profile: Option<&str>,
        seed: u64,
        dt: f64,
        positions: Option<&Bound<'_, PyAny>>,
        yaw: Option<&Bound<'_, PyAny>>,
        hovering: bool,
    ) -> PyResult<Fleet> {
        if n < 1 {
            return Err(value_error(format!(
                "n = {n}: a fleet has at least one vehicle"
            )));
        }
        let profile = profile.map(parse_profile).transpose()?;
        // `sitl --rate-hz` accepts 50 .. 100000 Hz.
        if !(dt.is_finite() && (1e-5..=0.02).contains(&dt)) {
            return Err(value_error(format!(
                "dt = {dt}: the physics step must be in [1e-5, 0.02] s (50 .. 100000 Hz)"
            )));
        }
        let mut config = config_from(params)?;
        // As `sitl --profile` over the params file's SIM_SENS_PROF.
        if let Some(p) = profile {
            config.sensors.profile = p;
        }
        let mut f = Fleet {
            vehicles: Vec::new(),
            config,
            dt,
            seed,
            hovering,
            spawn: None,
            yaw0: None,
            setpoints: Vec::new(),
        };
        let (given_p, given_yaw) = f.build(py, n as usize, positions, yaw, None, hovering)?;
        (f.spawn, f.yaw0) = (given_p, given_yaw);
        Ok(f)
    }

    /// reset(positions=None, yaw=None, states=None, hovering=None, seed=None)
    ///
    /// New vehicles with the fleet's parameters at time 0, at `positions` / `yaw`, else at the
    /// poses the constructor was given, else the default grid; then,
    /// if `states` (n, 18) is given (columns `Fleet.STATE_COLUMNS`), each vehicle's kinematic and
    /// actuator state is overwritten with its row (attitude from the Euler angles). `hovering`
    /// None keeps the constructor's choice. `seed` replaces the fleet's seed (None keeps it: the
    /// same sensor noise and gusts as the previous episode). The sensors and the estimator
    /// restart from the new truth.
    #[pyo3(signature = (positions=None, yaw=None, states=None, hovering=None, seed=None))]
    fn reset(
        &mut self,
        py: Python<'_>,
        positions: Option<&Bound<'_, PyAny>>,
        yaw: Option<&Bound<'_, PyAny>>,
        states: Option<&Bound<'_, PyAny>>,
        hovering: Option<bool>,
        seed: Option<u64>,
    ) -> PyResult<()> {
        let n = self.vehicles.len();
        if let Some(s) = seed {
            self.seed = s;
        }
        let hovering = hovering.unwrap_or(self.hovering);
        self.build(py, n, positions, yaw, states, hovering)
            .map(|_| ())
    }

    /// step(setpoints, steps=1)
    ///
    /// Hold `setpoints` for `steps` physics steps of `dt` each. setpoints: float64 (n, 6)
    /// [x_d, y_d, z_d (NED m), roll_d, pitch_d, yaw_d (rad)] or (n, 18) with the feed-forward
    /// blocks of `Fleet.SETPOINT_COLUMNS`. A non-finite entry raises ValueError and nothing is
    /// stepped. The GIL is released while stepping.
    #[pyo3(signature = (setpoints, steps=1))]
    fn step(&mut self, py: Python<'_>, setpoints: &Bound<'_, PyAny>, steps: i64) -> PyResult<()> {
        if steps < 1 {
            return Err(value_error(format!("steps = {steps}: must be >= 1")));
        }
        let n = self.vehicles.len();
        let (cols, flat) = matrix(py, "setpoints", setpoints, n, &[6, 18])?;
        for (sp, row) in self.setpoints.iter_mut().zip(flat.chunks(cols)) {
            *sp = setpoint_row(row);
        }
        let dt = self.dt;
        let (vehicles, sps) = (&mut self.vehicles, &self.setpoints);
        // Vehicle-major: the vehicles are independent, so k steps of one vehicle in a row give
        // the same bits as k fleet-wide sweeps while that vehicle stays in cache.
        py.detach(|| {
            for (v, sp) in vehicles.iter_mut().zip(sps) {
                for _ in 0..steps {
                    v.step(dt, sp);
                }
            }
        });
        Ok(())
    }

    /// Arm (True) or disarm (False) every vehicle, or per vehicle with a bool array of shape (n,).
    fn set_armed(&mut self, armed: &Bound<'_, PyAny>) -> PyResult<()> {
        if let Ok(b) = armed.extract::<bool>() {
            self.vehicles.iter_mut().for_each(|v| v.set_armed(b));
            return Ok(());
        }
        let a: Vec<bool> = armed
            .call_method0("tolist")
            .and_then(|l| l.extract())
            .map_err(|_| {
                PyTypeError::new_err("set_armed: expected a bool or a bool array of shape (n,)")
            })?;
        if a.len() != self.vehicles.len() {
            return Err(value_error(format!(
                "armed: expected shape ({},), got ({},)",
                self.vehicles.len(),
                a.len()
            )));
        }
        for (v, b) in self.vehicles.iter_mut().zip(a) {
            v.set_armed(b);
        }
        Ok(())
    }

    fn __len__(&self) -> usize {
        self.vehicles.len()
    }

    /// Number of vehicles.
    #[getter]
    fn n(&self) -> usize {
        self.vehicles.len()
    }

    /// Physics step (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.dt
    }

    #[getter]
    fn seed(&self) -> u64 {
        self.seed
    }

    #[getter]
    fn profile(&self) -> &'static str {
        self.config.sensors.profile.name()
    }

    /// Simulation time (s) since the last reset.
    #[getter]
    fn time(&self) -> f64 {
        self.vehicles.first().map_or(0.0, |v| v.state().t)
    }

    /// (n, 18) float64, columns `Fleet.STATE_COLUMNS`: position, velocity (NED m, m/s), roll,
    /// pitch, yaw (ZYX, rad), body rates (FRD rad/s), motor speeds (rad/s), tilts (rad). A copy.
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.rows(py, |v| state_row(v.state()))
    }

    /// (n, 18) float64, columns `Fleet.STATE_COLUMNS`: what the SMC flies on at the next step.
    /// With "vision" / "gnss" the EKF's position, velocity and attitude and the gyro minus its
    /// estimated bias; motor speeds and tilts are the plant's (the autopilot knows its outputs).
    /// With "ideal" it equals `Fleet.state`. A copy.
    #[getter]
    fn estimate<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.rows(py, |v| state_row(v.measured()))
    }

    /// (n, 6) float64 [x, y, z, roll, pitch, yaw]: the true outputs y_i of the formation law (19).
    #[getter]
    fn outputs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.rows(py, |v| output_row(v.state()))
    }

    /// (n, 6) float64: `Fleet.outputs` from `Fleet.estimate`, what an agent knows of y_i and
    /// sends its neighbours (equal to `outputs` with "ideal").
    #[getter]
    fn estimated_outputs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.rows(py, |v| output_row(v.measured()))
    }

    /// (n, 3) float64: NED acceleration over the last step (m/s^2).
    #[getter]
    fn accel<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.rows(py, |v| v.state().a_n)
    }

    /// (n, 4) float64: attitude quaternion q_nb (body -> NED), [w, x, y, z].
    #[getter]
    fn quaternion<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.rows(py, |v| v.quaternion())
    }

    /// (n, 6) float64: actuator commands of the last step after limits, [omega1..3 (rad/s),
    /// alpha1..3 (rad)].
    #[getter]
    fn actuators<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.rows(py, |v| {
            let a = v.allocation();
            [
                a.omega_cmd[0],
                a.omega_cmd[1],
                a.omega_cmd[2],
                a.alpha_cmd[0],
                a.alpha_cmd[1],
                a.alpha_cmd[2],
            ]
        })
    }

    /// (n, 6) float64: the body wrench U the SMC demanded at the last step, [f_x, f_y, f_z (N),
    /// tau_x, tau_y, tau_z (N m)], body FRD.
    #[getter]
    fn wrench<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.rows(py, |v| v.allocation().u_demanded)
    }

    /// (n, 6) bool: which actuator limit the last demand violated, [omega1..3, alpha1..3].
    #[getter]
    fn saturated<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v: Vec<bool> = self
            .vehicles
            .iter()
            .flat_map(|v| v.allocation().saturated)
            .collect();
        bools_to_numpy(py, &v, &[self.vehicles.len(), 6])
    }

    /// (n,) bool: in contact with the ground plane.
    #[getter]
    fn on_ground<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.flags(py, |v| v.state().on_ground)
    }

    /// (n,) bool.
    #[getter]
    fn armed<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.flags(py, Vehicle::armed)
    }

    /// Every parameter of the fleet by PARAM name (all vehicles share them).
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let t = ParamTable::new(self.config.clone());
        let d = PyDict::new(py);
        for def in t.defs() {
            d.set_item(def.name, t.value(def.name).unwrap_or(f64::NAN))?;
        }
        Ok(d)
    }

    #[classattr]
    #[allow(
        non_snake_case,
        reason = "a Python class constant, upper case by convention"
    )]
    fn STATE_COLUMNS() -> Vec<&'static str> {
        STATE_COLUMNS.to_vec()
    }

    #[classattr]
    #[allow(
        non_snake_case,
        reason = "a Python class constant, upper case by convention"
    )]
    fn SETPOINT_COLUMNS() -> Vec<&'static str> {
        SETPOINT_COLUMNS.to_vec()
    }

    #[classattr]
    #[allow(
        non_snake_case,
        reason = "a Python class constant, upper case by convention"
    )]
    fn PROFILES() -> Vec<&'static str> {
        PROFILES.to_vec()
    }

    fn __repr__(&self) -> String {
        format!(
            "Fleet(n={}, profile=\"{}\", seed={}, dt={}, t={})",
            self.vehicles.len(),
            self.profile(),
            self.seed,
            self.dt,
            self.time()
        )
    }
}

/// The names `params=` accepts (those of `sitl --params` and the PARAM protocol), in table order.
#[pyfunction]
pub fn param_names() -> Vec<&'static str> {
    ParamTable::new(Config::default())
        .defs()
        .iter()
        .map(|d| d.name)
        .collect()
}
