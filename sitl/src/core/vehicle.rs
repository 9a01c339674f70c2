//! One simulated tricopter: SMC -> allocation -> actuator lag/limits -> RK4 of the 6-DOF body
//! -> ground contact, stepped by the caller with its own dt (pure, deterministic).

// Index loops over parallel per-axis / per-rotor arrays read like the paper's subscripts.
#![allow(clippy::needless_range_loop)]

use super::mixer::{allocate_parts, Allocation, Limits, Mixer};
use super::model::{
    self, euler_from_quat, quat_from_euler, rk4_step, ActuatorCmd, ExtForce, PlantConsts, PlantState, Vec3,
};
use super::params::{ParamError, SensorNoise, SmcGains, VehicleParams, Wind};
use super::smc::{self, Setpoint, SmcInput, SmcModel};

/// Observable state after the last step (NED, body FRD, SI).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleState {
    /// Simulation time (s).
    pub t: f64,
    pub p_n: [f64; 3],
    pub v_n: [f64; 3],
    /// NED acceleration over the last step, (v(t) - v(t - dt)) / dt (0 at rest on the ground).
    pub a_n: [f64; 3],
    /// [roll, pitch, yaw] ZYX (rad).
    pub euler: [f64; 3],
    pub w_b: [f64; 3],
    /// Motor speeds (rad/s).
    pub omega: [f64; 3],
    /// Tilt angles (rad).
    pub alpha: [f64; 3],
    /// In contact with the ground plane (sticky within `GROUND_HYSTERESIS_M` above it).
    pub on_ground: bool,
}

/// Longest single physics step (s); [`Vehicle::step`] splits longer ones.
pub const MAX_STEP_S: f64 = 0.02;

/// Height above the ground plane within which a vehicle that was on the ground is still
/// reported `on_ground` (m).
pub const GROUND_HYSTERESIS_M: f64 = 0.01;

/// Precomputed gust: three sinusoids with seeded directions and phases.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct GustModel {
    dirs: [Vec3; 3],
    phase: [f64; 3],
    omega: [f64; 3],
    amp: f64,
}

/// splitmix64: a tiny deterministic PRNG for the gust (no rand crate in a pure core).
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn unit_f64(state: &mut u64) -> f64 {
    (splitmix64(state) >> 11) as f64 / (1u64 << 53) as f64
}

/// Two independent standard normal samples (Box-Muller).
fn gauss_pair(state: &mut u64) -> (f64, f64) {
    let u1 = 1.0 - unit_f64(state); // (0, 1]
    let u2 = unit_f64(state);
    let r = (-2.0 * u1.ln()).sqrt();
    let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
    (r * c, r * s)
}

impl GustModel {
    fn new(w: &Wind) -> GustModel {
        let mut st = w.seed;
        let mut g = GustModel { amp: w.gust_amplitude, ..GustModel::default() };
        let periods = [w.gust_period_s, w.gust_period_s / 2.3, w.gust_period_s / 5.1];
        for i in 0..3 {
            // Mostly horizontal directions, some vertical content.
            let az = std::f64::consts::TAU * unit_f64(&mut st);
            let el = 0.3 * (unit_f64(&mut st) - 0.5);
            g.dirs[i] = [az.cos() * el.cos(), az.sin() * el.cos(), el.sin()];
            g.phase[i] = std::f64::consts::TAU * unit_f64(&mut st);
            g.omega[i] = std::f64::consts::TAU / periods[i];
        }
        g
    }

    /// Gust velocity at time t; the three components have weights 1, 1/2, 1/4 (sum normalised).
    fn at(&self, t: f64) -> Vec3 {
        const W: [f64; 3] = [4.0 / 7.0, 2.0 / 7.0, 1.0 / 7.0];
        let mut v = [0.0; 3];
        for i in 0..3 {
            let s = self.amp * W[i] * (self.omega[i] * t + self.phase[i]).sin();
            v = model::add(v, model::scale(self.dirs[i], s));
        }
        v
    }
}

/// A tricopter vehicle. See the module doc for the step pipeline.
///
/// Fields are grouped hot (what every step reads and writes) and cold (configuration); the
/// step reads only copies of the flags it needs (`ground_contact`, `wind_active`, ...).
#[derive(Debug, Clone)]
pub struct Vehicle {
    // Hot: the plant, the outputs, the controller inputs.
    state: VehicleState,
    /// Attitude truth (body -> NED); the rest of the plant state lives in `state`.
    q_nb: model::Quat,
    alloc: Allocation,
    last_sp: Setpoint,
    gains: SmcGains,
    plant: PlantConsts,
    /// The mixer's limits; its geometry is `plant.geometry` (same parameters).
    limits: Limits,
    smc_model: SmcModel,
    ground_z: f64,
    rejected_setpoints: u64,
    armed: bool,
    ground_contact: bool,
    wind_active: bool,
    noise_active: bool,
    literal_fallback: bool,
    // Cold: configuration and optional models, boxed so the fleet's stride stays small.
    cold: Box<Cold>,
}

/// Configuration and optional-model state the plain step does not touch.
#[derive(Debug, Clone)]
struct Cold {
    params: VehicleParams,
    mass_scale: f64,
    inertia_scale: f64,
    wind: Wind,
    gust: GustModel,
    noise: SensorNoise,
    noise_rng: u64,
    /// state + sensor noise, when noise is active.
    measured: VehicleState,
}

fn singular_m(p: &VehicleParams) -> ParamError {
    ParamError { field: "k_t", value: p.k_t, reason: "effectiveness matrix M is singular" }
}

impl Vehicle {
    /// A disarmed vehicle at `p0_n` with yaw `yaw0`, motors stopped, tilts zero. The ground plane
    /// is NED z = 0 (see [`Vehicle::set_ground_z`]); spawn with `p0_n[2] = 0` to stand on it.
    ///
    /// # Errors
    /// Invalid parameters or gains, or a non-finite spawn pose.
    pub fn new(params: VehicleParams, gains: SmcGains, p0_n: [f64; 3], yaw0: f64) -> Result<Vehicle, ParamError> {
        params.validate()?;
        gains.validate()?;
        for (f, v) in ["p0_n.x", "p0_n.y", "p0_n.z", "yaw0"].iter().zip([p0_n[0], p0_n[1], p0_n[2], yaw0]) {
            if !v.is_finite() {
                return Err(ParamError { field: f, value: v, reason: "must be finite" });
            }
        }
        let mixer = Mixer::new(&params).ok_or_else(|| singular_m(&params))?;
        let plant = PlantConsts::new(&params, 1.0, 1.0);
        let smc_model = SmcModel { mass: params.mass, inertia: [params.ix, params.iy, params.iz], gravity: params.gravity };
        let yaw0 = model::wrap_pi(yaw0);
        let x = PlantState {
            p_n: p0_n,
            v_n: [0.0; 3],
            q_nb: quat_from_euler([0.0, 0.0, yaw0]),
            w_b: [0.0; 3],
            omega: [0.0; 3],
            alpha: [0.0; 3],
        };
        let q_nb = x.q_nb;
        let wind = Wind::default();
        let ground_contact = params.ground_contact;
        let mut v = Vehicle {
            cold: Box::new(Cold {
                gust: GustModel::new(&wind),
                wind,
                params,
                mass_scale: 1.0,
                inertia_scale: 1.0,
                noise: SensorNoise::default(),
                noise_rng: 0,
                measured: VehicleState::default(),
            }),
            wind_active: false,
            gains,
            limits: mixer.limits(),
            smc_model,
            plant,
            armed: false,
            ground_z: 0.0,
            q_nb,
            state: VehicleState::default(),
            alloc: Allocation::default(),
            last_sp: Setpoint::hold(p0_n, yaw0),
            literal_fallback: false,
            rejected_setpoints: 0,
            noise_active: false,
            ground_contact,
        };
        v.state.on_ground = ground_contact && p0_n[2] >= v.ground_z;
        v.publish(&x, 0.0, [0.0; 3]);
        Ok(v)
    }

    /// An armed vehicle hovering at `p_n` (yaw `yaw`), actuators at the exact hover trim, so a
    /// hold setpoint at the same place is an equilibrium.
    ///
    /// # Errors
    /// As [`Vehicle::new`].
    pub fn new_hovering(params: VehicleParams, gains: SmcGains, p_n: [f64; 3], yaw: f64) -> Result<Vehicle, ParamError> {
        let mut v = Vehicle::new(params, gains, p_n, yaw)?;
        v.armed = true;
        let g = v.smc_model.mass * v.cold.params.gravity;
        let mut a = Allocation::default();
        allocate_parts(&v.plant.geometry, &v.limits, &[0.0, 0.0, -g, 0.0, 0.0, 0.0], &mut a);
        let mut x = v.plant_state();
        x.omega = a.omega_cmd;
        x.alpha = a.alpha_cmd;
        v.alloc = a;
        v.state.on_ground = false;
        v.publish(&x, 0.0, [0.0; 3]);
        Ok(v)
    }

    /// Armed: the SMC flies the setpoint. Disarmed: zero commands, the motors spin down with
    /// their lag, tilts return to 0.
    pub fn set_armed(&mut self, armed: bool) {
        self.armed = armed;
    }

    pub fn armed(&self) -> bool {
        self.armed
    }

    /// Ground plane height (NED z, default 0).
    pub fn set_ground_z(&mut self, z: f64) {
        if z.is_finite() {
            self.ground_z = z;
        }
    }

    pub fn state(&self) -> &VehicleState {
        &self.state
    }

    pub fn allocation(&self) -> &Allocation {
        &self.alloc
    }

    /// The setpoint the SMC tracked at the last step (the last finite one it was given).
    pub fn setpoint(&self) -> &Setpoint {
        &self.last_sp
    }

    pub fn params(&self) -> &VehicleParams {
        &self.cold.params
    }

    pub fn gains(&self) -> &SmcGains {
        &self.gains
    }

    pub fn wind(&self) -> &Wind {
        &self.cold.wind
    }

    /// Whether the Literal law fell back to the Rotated force at the last step (singularity guard).
    pub fn literal_fallback(&self) -> bool {
        self.literal_fallback
    }

    /// Noise on the SMC's measurements from the next step on (the PRNG restarts from the seed).
    ///
    /// # Errors
    /// A negative or non-finite standard deviation; the previous noise stays.
    pub fn set_sensor_noise(&mut self, n: SensorNoise) -> Result<(), ParamError> {
        n.validate()?;
        self.cold.noise_rng = n.seed;
        self.cold.noise = n;
        self.noise_active = self.cold.noise.is_active();
        if self.noise_active {
            self.measure_noisy();
        }
        Ok(())
    }

    pub fn sensor_noise(&self) -> &SensorNoise {
        &self.cold.noise
    }

    /// [`Vehicle::state`] plus the sensor noise, drawn once per step; the next step's SMC
    /// works from it. Without noise it is the state itself. Telemetry can report it as the
    /// estimate.
    pub fn measured(&self) -> &VehicleState {
        if self.noise_active {
            &self.cold.measured
        } else {
            &self.state
        }
    }

    /// Steps whose setpoint had a non-finite value (the previous setpoint was kept instead).
    pub fn rejected_setpoints(&self) -> u64 {
        self.rejected_setpoints
    }

    /// New parameters, used from the next step on (M^-1 recomputed here, not per step).
    ///
    /// # Errors
    /// Invalid parameters; the old ones stay in force.
    pub fn set_params(&mut self, p: VehicleParams) -> Result<(), ParamError> {
        p.validate()?;
        let mixer = Mixer::new(&p).ok_or_else(|| singular_m(&p))?;
        self.plant = PlantConsts::new(&p, self.cold.mass_scale, self.cold.inertia_scale);
        self.smc_model = SmcModel { mass: p.mass, inertia: [p.ix, p.iy, p.iz], gravity: p.gravity };
        self.limits = mixer.limits();
        self.ground_contact = p.ground_contact;
        self.cold.params = p;
        Ok(())
    }

    /// # Errors
    /// Invalid gains; the old ones stay in force.
    pub fn set_gains(&mut self, g: SmcGains) -> Result<(), ParamError> {
        g.validate()?;
        self.gains = g;
        Ok(())
    }

    /// Wind disturbance from the next step on. An invalid wind is ignored (the previous one stays);
    /// use [`Vehicle::try_set_wind`] to see why.
    pub fn set_wind(&mut self, w: Wind) {
        let _ = self.try_set_wind(w);
    }

    /// As [`Vehicle::set_wind`], reporting an invalid wind.
    ///
    /// # Errors
    /// The validation error of [`Wind::validate`]; the previous wind stays.
    pub fn try_set_wind(&mut self, w: Wind) -> Result<(), ParamError> {
        w.validate()?;
        self.cold.gust = GustModel::new(&w);
        self.wind_active = w.drag_coeff > 0.0;
        self.cold.wind = w;
        Ok(())
    }

    /// The plant's mass and inertia become nominal x scale while the SMC keeps the nominal
    /// values (robustness studies).
    ///
    /// # Errors
    /// A scale that is not finite and > 0.
    pub fn set_plant_mismatch(&mut self, mass_scale: f64, inertia_scale: f64) -> Result<(), ParamError> {
        for (f, v) in [("mass_scale", mass_scale), ("inertia_scale", inertia_scale)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ParamError { field: f, value: v, reason: "must be finite and > 0" });
            }
        }
        self.cold.mass_scale = mass_scale;
        self.cold.inertia_scale = inertia_scale;
        self.plant = PlantConsts::new(&self.cold.params, mass_scale, inertia_scale);
        Ok(())
    }

    /// Overwrite the kinematic and actuator state (tests, resets). `t` and `on_ground` are taken
    /// as given; `a_n` is cleared. Non-finite entries are rejected.
    ///
    /// # Errors
    /// The first non-finite field.
    pub fn set_state(&mut self, s: &VehicleState) -> Result<(), ParamError> {
        let fields: [(&'static str, [f64; 3]); 6] =
            [("p_n", s.p_n), ("v_n", s.v_n), ("euler", s.euler), ("w_b", s.w_b), ("omega", s.omega), ("alpha", s.alpha)];
        for (f, v) in fields {
            if let Some(bad) = v.iter().find(|x| !x.is_finite()) {
                return Err(ParamError { field: f, value: *bad, reason: "must be finite" });
            }
        }
        if !s.t.is_finite() {
            return Err(ParamError { field: "t", value: s.t, reason: "must be finite" });
        }
        let x = PlantState {
            p_n: s.p_n,
            v_n: s.v_n,
            q_nb: quat_from_euler(s.euler),
            w_b: s.w_b,
            omega: s.omega,
            alpha: s.alpha,
        };
        self.state.on_ground = s.on_ground;
        self.publish(&x, s.t, [0.0; 3]);
        if self.noise_active {
            self.measure_noisy();
        }
        Ok(())
    }

    /// The attitude quaternion q_nb (body -> NED) the plant integrates.
    pub fn quaternion(&self) -> [f64; 4] {
        self.q_nb
    }

    /// The integrated state, assembled from `state` and the quaternion.
    #[inline(always)]
    fn plant_state(&self) -> PlantState {
        let s = &self.state;
        PlantState { p_n: s.p_n, v_n: s.v_n, q_nb: self.q_nb, w_b: s.w_b, omega: s.omega, alpha: s.alpha }
    }

    fn publish(&mut self, x: &PlantState, t: f64, a_n: Vec3) {
        let on_ground = self.state.on_ground;
        self.q_nb = x.q_nb;
        self.state = VehicleState {
            t,
            p_n: x.p_n,
            v_n: x.v_n,
            a_n,
            euler: euler_from_quat(&x.q_nb),
            w_b: x.w_b,
            omega: x.omega,
            alpha: x.alpha,
            on_ground,
        };
    }

    /// measured = state + N(0, std^2) per component (12 normals, 6 Box-Muller pairs).
    fn measure_noisy(&mut self) {
        let mut m = self.state;
        let n = &self.cold.noise;
        let stds = [n.pos_std_m, n.vel_std_mps, n.att_std_rad, n.rate_std_radps];
        let mut fields = [m.p_n, m.v_n, m.euler, m.w_b];
        let mut draws = [0.0; 12];
        for k in 0..6 {
            let (a, b) = gauss_pair(&mut self.cold.noise_rng);
            draws[2 * k] = a;
            draws[2 * k + 1] = b;
        }
        for (f, (field, std)) in fields.iter_mut().zip(stds).enumerate() {
            for i in 0..3 {
                field[i] += std * draws[3 * f + i];
            }
        }
        [m.p_n, m.v_n, m.euler, m.w_b] = fields;
        m.euler[2] = model::wrap_pi(m.euler[2]);
        self.cold.measured = m;
    }

    fn ext_force(&self, t: f64) -> ExtForce {
        if !self.wind_active {
            return ExtForce::default();
        }
        let c = self.cold.wind.drag_coeff;
        let w = model::add(self.cold.wind.mean_n, self.cold.gust.at(t));
        ExtForce { base_n: model::scale(w, c), drag: c }
    }

    /// One full step of length `dt` (s): SMC -> allocation -> actuators -> RK4 -> ground.
    /// A non-positive or non-finite dt does nothing; a dt above [`MAX_STEP_S`] is split into
    /// equal sub-steps; a non-finite setpoint is replaced by the last valid one (and counted).
    /// The default physics rate is 1 kHz ([`super::DEFAULT_DT`]).
    pub fn step(&mut self, dt: f64, sp: &Setpoint) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        if dt > MAX_STEP_S {
            // Longer steps are split: RK4 with 20 ms actuator lags and the SMC's 15 rad/s poles
            // are only validated up to 20 ms (50 Hz, core_rates).
            let n = (dt / MAX_STEP_S).ceil();
            let h = dt / n;
            for _ in 0..n as u64 {
                self.step_once(h, sp);
            }
        } else {
            self.step_once(dt, sp);
        }
    }

    fn step_once(&mut self, dt: f64, sp: &Setpoint) {
        if sp.is_finite() {
            // Field by field: a whole-struct copy became a memcpy call (144 bytes) every step.
            // (Comparing first and storing only changes dirtied fewer cache lines but timed
            // slower at 1 vehicle and no faster at 10,000.) The pattern names every field, so a
            // field added to Setpoint fails to compile here instead of never being copied.
            let Setpoint { p_n, v_ff_n, a_ff_n, euler, euler_rate_ff, euler_acc_ff } = sp;
            let l = &mut self.last_sp;
            (l.p_n, l.v_ff_n, l.a_ff_n) = (*p_n, *v_ff_n, *a_ff_n);
            (l.euler, l.euler_rate_ff, l.euler_acc_ff) = (*euler, *euler_rate_ff, *euler_acc_ff);
        } else {
            self.rejected_setpoints += 1;
        }
        let t0 = self.state.t;
        let cmd = if self.armed {
            let (input, trig) = if self.noise_active {
                let m = &self.cold.measured;
                let input = SmcInput { p_n: m.p_n, v_n: m.v_n, euler: m.euler, w_b: m.w_b };
                (input, [m.euler[0].sin_cos(), m.euler[1].sin_cos(), m.euler[2].sin_cos()])
            } else {
                let s = &self.state;
                let input = SmcInput { p_n: s.p_n, v_n: s.v_n, euler: s.euler, w_b: s.w_b };
                let r_be = model::rotation_be_quat(&self.q_nb);
                (input, smc::euler_trig_from_rotation(&r_be, &self.state.euler))
            };
            let out = smc::control_with_trig(&self.smc_model, &self.gains, &input, &trig, &self.last_sp);
            self.literal_fallback = out.literal_fallback;
            allocate_parts(&self.plant.geometry, &self.limits, &out.u, &mut self.alloc);
            ActuatorCmd { omega: self.alloc.omega_cmd, alpha: self.alloc.alpha_cmd }
        } else {
            self.literal_fallback = false;
            self.alloc = Allocation { achieved_fraction: 1.0, ..Allocation::default() };
            ActuatorCmd::default()
        };

        let mut x = self.plant_state();
        self.plant.actuators.apply_ideal(&mut x.omega, &mut x.alpha, &cmd, dt);

        let ext = if self.wind_active {
            [self.ext_force(t0), self.ext_force(t0 + 0.5 * dt), self.ext_force(t0 + dt)]
        } else {
            [ExtForce::default(); 3]
        };
        let v_prev = x.v_n;
        let mut next = rk4_step(&x, &self.plant, &cmd, &ext, dt);

        // Ground contact: a rigid, perfectly inelastic plane with sticking friction. Penetration
        // is removed, velocity and rates zeroed and the body levelled (keeping yaw), so a resting
        // vehicle neither sinks nor bounces; it lifts off as soon as thrust exceeds weight.
        let mut contact = false;
        if self.ground_contact && next.p_n[2] >= self.ground_z {
            contact = true;
            next.p_n[2] = self.ground_z;
            next.v_n = [0.0; 3];
            next.w_b = [0.0; 3];
            let yaw = euler_from_quat(&next.q_nb)[2];
            next.q_nb = quat_from_euler([0.0, 0.0, yaw]);
        }
        // Reported contact has a 1 cm hysteresis: a vehicle trimmed to hover exactly at ground
        // level would otherwise toggle every few steps on rounding, and "landed" would flicker.
        let was = self.state.on_ground;
        let on_ground = contact
            || (self.ground_contact && was && next.p_n[2] >= self.ground_z - GROUND_HYSTERESIS_M);
        self.state.on_ground = on_ground;
        let inv_dt = 1.0 / dt;
        let a_n = [
            (next.v_n[0] - v_prev[0]) * inv_dt,
            (next.v_n[1] - v_prev[1]) * inv_dt,
            (next.v_n[2] - v_prev[2]) * inv_dt,
        ];
        self.publish(&next, t0 + dt, if contact { [0.0; 3] } else { a_n });
        if self.noise_active {
            self.measure_noisy();
        }
    }
}
