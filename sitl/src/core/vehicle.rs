//! One simulated tricopter: SMC -> allocation -> actuator lag/limits -> RK4 of the 6-DOF body
//! -> ground contact, stepped by the caller with its own dt (pure, deterministic).

#![allow(
    clippy::needless_range_loop,
    reason = "index loops over parallel per-axis / per-rotor arrays read like the paper's subscripts"
)]

use super::estimator::{Estimator, EstimatorParams, EstimatorStatus, NavState};
use super::mixer::{allocate_parts, Allocation, Limits, Mixer};
use super::model::{
    self, euler_from_quat, quat_from_euler, rk4_step, ActuatorCmd, ExtForce, PlantConsts,
    PlantState, Vec3,
};
use super::params::{ParamError, SensorNoise, SmcGains, VehicleParams, Wind};
use super::sensors::{BaroFault, Profile, SensorFrame, SensorParams, Sensors, Truth};
use super::smc::{self, Setpoint, SmcInput, SmcModel};
use super::turbulence::{Dryden, Turbulence};

/// Observable state after the last step (NED, body FRD, SI).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleState {
    /// Simulation time (s).
    pub t: f64,
    /// Position p_n (m, NED).
    pub p_n: [f64; 3],
    /// Velocity v_n (m/s, NED).
    pub v_n: [f64; 3],
    /// NED acceleration over the last step, (v(t) - v(t - dt)) / dt (0 at rest on the ground).
    pub a_n: [f64; 3],
    /// [roll, pitch, yaw] ZYX (rad).
    pub euler: [f64; 3],
    /// Body rates p, q, r (rad/s).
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

static NEXT_CFG_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

/// A fresh [`Vehicle::cfg_id`].
fn next_cfg_id() -> u64 {
    NEXT_CFG_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// Precomputed gust: three sinusoids with seeded directions and phases.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct GustModel {
    dirs: [Vec3; 3],
    phase: [f64; 3],
    omega: [f64; 3],
    amp: f64,
}

/// splitmix64: a tiny deterministic PRNG for the gust (no rand crate in a pure core).
pub(crate) fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

pub(crate) fn unit_f64(state: &mut u64) -> f64 {
    (splitmix64(state) >> 11) as f64 / (1u64 << 53) as f64
}

/// Uniform in [0, 1) from a splitmix64 state (for the runtime's per-vehicle draws).
pub fn unit_f64_pub(state: &mut u64) -> f64 {
    unit_f64(state)
}

/// Two independent standard normal samples (Box-Muller).
pub(crate) fn gauss_pair(state: &mut u64) -> (f64, f64) {
    let u1 = 1.0 - unit_f64(state); // (0, 1]
    let u2 = unit_f64(state);
    let r = (-2.0 * u1.ln()).sqrt();
    let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
    (r * c, r * s)
}

impl GustModel {
    fn new(w: &Wind) -> GustModel {
        let mut st = w.seed;
        let mut g = GustModel {
            amp: w.gust_amplitude,
            ..GustModel::default()
        };
        let periods = [
            w.gust_period_s,
            w.gust_period_s / 2.3,
            w.gust_period_s / 5.1,
        ];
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
    pub(crate) state: VehicleState,
    /// Attitude truth (body -> NED); the rest of the plant state lives in `state`.
    pub(crate) q_nb: model::Quat,
    pub(crate) alloc: Allocation,
    pub(crate) last_sp: Setpoint,
    pub(crate) gains: SmcGains,
    pub(crate) plant: PlantConsts,
    /// The mixer's limits; its geometry is `plant.geometry` (same parameters).
    pub(crate) limits: Limits,
    pub(crate) smc_model: SmcModel,
    pub(crate) ground_z: f64,
    pub(crate) rejected_setpoints: u64,
    pub(crate) armed: bool,
    pub(crate) ground_contact: bool,
    pub(crate) wind_active: bool,
    pub(crate) noise_active: bool,
    /// Sensors + estimator in the loop (profile other than `ideal`).
    pub(crate) onboard_active: bool,
    /// Actuator faults injected ([`Vehicle::set_actuator_faults`]).
    pub(crate) faults_active: bool,
    pub(crate) literal_fallback: bool,
    /// Changes whenever gains, nominal model, limits or plant constants change (unique across
    /// vehicles; a clone shares it until either changes): the batch step keeps its lanes of the
    /// configuration while the id stays.
    pub(crate) cfg_id: u64,
    // Cold: configuration and optional models, boxed so the fleet's stride stays small.
    pub(crate) cold: Box<Cold>,
}

/// Configuration and optional-model state the plain step does not touch.
#[derive(Debug, Clone)]
pub(crate) struct Cold {
    pub(crate) params: VehicleParams,
    pub(crate) mass_scale: f64,
    pub(crate) inertia_scale: f64,
    pub(crate) wind: Wind,
    pub(crate) gust: GustModel,
    pub(crate) noise: SensorNoise,
    pub(crate) noise_rng: u64,
    /// state + sensor noise, when noise is active; the estimate with a sensor profile.
    pub(crate) measured: VehicleState,
    /// The estimated attitude, with a sensor profile.
    pub(crate) measured_q: model::Quat,
    pub(crate) onboard: Option<Onboard>,
    pub(crate) faults: ActuatorFaults,
    pub(crate) turbulence: Option<Dryden>,
}

/// Injected actuator faults, in force from `from_t` (sim s) on. The autopilot is not told: the
/// SMC meets them as a disturbance, as an undetected fault on a real vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorFaults {
    /// Per-rotor effectiveness in (0, 1]: thrust and drag torque are eta k omega^2.
    pub rotor_eff: [f64; 3],
    /// A tilt servo stuck at this angle (rad), or free.
    pub tilt_stuck: [Option<f64>; 3],
    /// Sim time the faults start (s).
    pub from_t: f64,
    /// The autopilot learns the effectiveness this long after the fault (a failure detector's
    /// latency) and the allocation then asks rotor i for Omega_i / eta_i (speed / sqrt(eta_i)),
    /// which restores the wrench while within the speed limit. `None`: never told.
    pub detected_after_s: Option<f64>,
}

impl Default for ActuatorFaults {
    fn default() -> Self {
        ActuatorFaults {
            rotor_eff: [1.0; 3],
            tilt_stuck: [None; 3],
            from_t: 0.0,
            detected_after_s: None,
        }
    }
}

impl ActuatorFaults {
    fn is_active(&self) -> bool {
        self.rotor_eff != [1.0; 3] || self.tilt_stuck.iter().any(Option::is_some)
    }
}

/// The simulated sensors and the estimator that flies on them.
#[derive(Debug, Clone)]
pub(crate) struct Onboard {
    profile: Profile,
    sensors: Sensors,
    est: Estimator,
    last: SensorFrame,
}

fn singular_m(p: &VehicleParams) -> ParamError {
    ParamError {
        field: "k_t",
        value: p.k_t,
        reason: "effectiveness matrix M is singular",
    }
}

impl Vehicle {
    /// A disarmed vehicle at `p0_n` with yaw `yaw0`, motors stopped, tilts zero. The ground plane
    /// is NED z = 0 (see [`Vehicle::set_ground_z`]); spawn with `p0_n[2] = 0` to stand on it.
    ///
    /// # Errors
    /// Invalid parameters or gains, or a non-finite spawn pose.
    pub fn new(
        params: VehicleParams,
        gains: SmcGains,
        p0_n: [f64; 3],
        yaw0: f64,
    ) -> Result<Vehicle, ParamError> {
        params.validate()?;
        gains.validate()?;
        for (f, v) in ["p0_n.x", "p0_n.y", "p0_n.z", "yaw0"]
            .iter()
            .zip([p0_n[0], p0_n[1], p0_n[2], yaw0])
        {
            if !v.is_finite() {
                return Err(ParamError {
                    field: f,
                    value: v,
                    reason: "must be finite",
                });
            }
        }
        let mixer = Mixer::new(&params).ok_or_else(|| singular_m(&params))?;
        let plant = PlantConsts::new(&params, 1.0, 1.0);
        let smc_model = SmcModel {
            mass: params.mass,
            inertia: [params.ix, params.iy, params.iz],
            gravity: params.gravity,
        };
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
                measured_q: q_nb,
                onboard: None,
                faults: ActuatorFaults::default(),
                turbulence: None,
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
            cfg_id: next_cfg_id(),
            rejected_setpoints: 0,
            noise_active: false,
            onboard_active: false,
            faults_active: false,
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
    pub fn new_hovering(
        params: VehicleParams,
        gains: SmcGains,
        p_n: [f64; 3],
        yaw: f64,
    ) -> Result<Vehicle, ParamError> {
        let mut v = Vehicle::new(params, gains, p_n, yaw)?;
        v.armed = true;
        let g = v.smc_model.mass * v.cold.params.gravity;
        let mut a = Allocation::default();
        allocate_parts(
            &v.plant.geometry,
            &v.limits,
            &[0.0, 0.0, -g, 0.0, 0.0, 0.0],
            &mut a,
        );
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

    /// Armed (motors spinning).
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// Ground plane height (NED z, default 0).
    pub fn set_ground_z(&mut self, z: f64) {
        if z.is_finite() {
            self.ground_z = z;
        }
    }

    /// The true state after the last step (NED, body FRD, SI).
    pub fn state(&self) -> &VehicleState {
        &self.state
    }

    /// The last allocation: commands, achieved wrench, saturation.
    pub fn allocation(&self) -> &Allocation {
        &self.alloc
    }

    /// The setpoint the SMC tracked at the last step (the last finite one it was given).
    pub fn setpoint(&self) -> &Setpoint {
        &self.last_sp
    }

    /// The plant's parameters.
    pub fn params(&self) -> &VehicleParams {
        &self.cold.params
    }

    /// The SMC gains.
    pub fn gains(&self) -> &SmcGains {
        &self.gains
    }

    /// The wind.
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

    /// The measurement noise on the state the SMC sees.
    pub fn sensor_noise(&self) -> &SensorNoise {
        &self.cold.noise
    }

    /// Flies on simulated sensors and the onboard estimator with the profile's default figures
    /// ([`SensorParams::for_profile`], [`EstimatorParams::matched`]) seeded by `seed`;
    /// `Profile::Ideal` removes them (the SMC flies on the truth again).
    ///
    /// # Errors
    /// As [`Vehicle::set_onboard`].
    pub fn set_profile(&mut self, profile: Profile, seed: u64) -> Result<(), ParamError> {
        if profile == Profile::Ideal {
            self.cold.onboard = None;
            self.onboard_active = false;
            return Ok(());
        }
        let s = SensorParams {
            seed,
            ..SensorParams::for_profile(profile)
        };
        let e = EstimatorParams::matched(&s, 0.01);
        self.set_onboard(profile, s, e)
    }

    /// Sensors and estimator with explicit figures; both restart from the current truth.
    ///
    /// # Errors
    /// Invalid sensor or estimator parameters; the previous setup stays.
    pub fn set_onboard(
        &mut self,
        profile: Profile,
        s: SensorParams,
        e: EstimatorParams,
    ) -> Result<(), ParamError> {
        let sensors = Sensors::new(s, self.state.t)?;
        let est = Estimator::new(e, &self.nav_truth(), self.cold.params.gravity)?;
        self.cold.onboard = Some(Onboard {
            profile,
            sensors,
            est,
            last: SensorFrame::default(),
        });
        self.onboard_active = true;
        self.measure_estimate();
        Ok(())
    }

    /// The sensor profile (`Ideal` when there is no onboard estimation).
    pub fn profile(&self) -> Profile {
        self.cold
            .onboard
            .as_ref()
            .map_or(Profile::Ideal, |o| o.profile)
    }

    /// The onboard estimator, with a sensor profile.
    pub fn estimator(&self) -> Option<&Estimator> {
        self.cold.onboard.as_ref().map(|o| &o.est)
    }

    /// The estimator's health and test ratios, with a sensor profile.
    pub fn estimator_status(&self) -> Option<&EstimatorStatus> {
        self.cold.onboard.as_ref().map(|o| o.est.status())
    }

    /// The simulated sensors, with a sensor profile.
    pub fn sensors(&self) -> Option<&Sensors> {
        self.cold.onboard.as_ref().map(|o| &o.sensors)
    }

    /// A position-source outage from now on (`false` ends it); nothing without a sensor profile.
    pub fn set_position_dropout(&mut self, on: bool) {
        if let Some(o) = self.cold.onboard.as_mut() {
            o.sensors.set_pos_dropout(on);
        }
    }

    /// A barometer fault from now on ([`BaroFault::None`] ends it); nothing without a sensor
    /// profile.
    pub fn set_baro_fault(&mut self, f: BaroFault) {
        if let Some(o) = self.cold.onboard.as_mut() {
            o.sensors.set_baro_fault(f);
        }
    }

    /// What the sensors delivered during the last step (with a sensor profile).
    pub fn last_sensor_frame(&self) -> Option<&SensorFrame> {
        self.cold.onboard.as_ref().map(|o| &o.last)
    }

    /// The attitude the controller flies on: the estimate with a sensor profile, else the truth.
    pub fn measured_quaternion(&self) -> [f64; 4] {
        if self.onboard_active {
            self.cold.measured_q
        } else {
            self.q_nb
        }
    }

    /// Injects actuator faults (effectiveness loss, stuck tilt servos) from `f.from_t` on;
    /// `ActuatorFaults::default()` clears them.
    ///
    /// # Errors
    /// An effectiveness outside (0, 1] or a non-finite stuck angle; nothing changes.
    pub fn set_actuator_faults(&mut self, f: ActuatorFaults) -> Result<(), ParamError> {
        for e in f.rotor_eff {
            if !(e.is_finite() && e > 0.0 && e <= 1.0) {
                return Err(ParamError {
                    field: "rotor_eff",
                    value: e,
                    reason: "must be in (0, 1]",
                });
            }
        }
        for a in f.tilt_stuck.iter().flatten() {
            if !(a.is_finite() && a.abs() <= self.cold.params.tilt_max) {
                return Err(ParamError {
                    field: "tilt_stuck",
                    value: *a,
                    reason: "must be finite and within the tilt limit",
                });
            }
        }
        if !f.from_t.is_finite() {
            return Err(ParamError {
                field: "from_t",
                value: f.from_t,
                reason: "must be finite",
            });
        }
        if let Some(d) = f.detected_after_s {
            if !(d.is_finite() && d >= 0.0) {
                return Err(ParamError {
                    field: "detected_after_s",
                    value: d,
                    reason: "must be finite and >= 0",
                });
            }
        }
        self.cold.faults = f;
        self.faults_active = f.is_active();
        Ok(())
    }

    /// The actuator faults in force.
    pub fn actuator_faults(&self) -> &ActuatorFaults {
        &self.cold.faults
    }

    /// Dryden turbulence on top of the wind from the next step on (W20 = 0 removes it). It acts
    /// through the wind's drag coefficient (no force while that is 0).
    ///
    /// # Errors
    /// As [`Turbulence::validate`]; the previous turbulence stays.
    pub fn set_turbulence(&mut self, t: &Turbulence) -> Result<(), ParamError> {
        let d = Dryden::new(t)?;
        self.cold.turbulence = (t.w20 > 0.0).then_some(d);
        Ok(())
    }

    /// The Dryden turbulence, when W20 > 0.
    pub fn turbulence(&self) -> Option<&Dryden> {
        self.cold.turbulence.as_ref()
    }

    /// The plant's physical parameters differ from the nominal ones the SMC and the allocation
    /// use (a heterogeneous fleet: mass, inertia, k_t, time constants drawn per vehicle).
    ///
    /// # Errors
    /// Invalid parameters; nothing changes.
    pub fn set_plant_params(&mut self, p: &VehicleParams) -> Result<(), ParamError> {
        p.validate()?;
        self.plant = PlantConsts::new(p, self.cold.mass_scale, self.cold.inertia_scale);
        self.cfg_id = next_cfg_id();
        Ok(())
    }

    fn nav_truth(&self) -> NavState {
        let s = &self.state;
        NavState {
            t: s.t,
            p_n: s.p_n,
            v_n: s.v_n,
            q_nb: self.q_nb,
            gyro_bias: [0.0; 3],
            accel_bias: [0.0; 3],
        }
    }

    /// measured = the estimator's output (rates: gyro minus estimated bias); the actuator
    /// states and contact flag stay the plant's (the autopilot knows its own outputs).
    fn measure_estimate(&mut self) {
        let Some(o) = self.cold.onboard.as_ref() else {
            return;
        };
        let n = o.est.output();
        let r = o.est.rate_b();
        // A diverged (non-finite) estimate must not reach the SMC and the plant: the last
        // finite one stays (the runtime raises the estimator failsafe from the status).
        let mut acc = 0.0;
        for v in n.p_n.iter().chain(&n.v_n).chain(&n.q_nb).chain(&r) {
            acc += v * 0.0;
        }
        if acc != 0.0 {
            return;
        }
        let mut m = self.state;
        m.p_n = n.p_n;
        m.v_n = n.v_n;
        m.euler = euler_from_quat(&n.q_nb);
        m.w_b = o.est.rate_b();
        self.cold.measured_q = n.q_nb;
        self.cold.measured = m;
    }

    /// Samples the sensors from the truth of the step just taken and runs the estimator.
    pub(crate) fn sense_and_estimate(&mut self, dt: f64, a_n: Vec3) {
        let truth = {
            let s = &self.state;
            Truth {
                t: s.t,
                p_n: s.p_n,
                v_n: s.v_n,
                a_n,
                q_nb: self.q_nb,
                w_b: s.w_b,
            }
        };
        let g = self.cold.params.gravity;
        let Some(o) = self.cold.onboard.as_mut() else {
            return;
        };
        o.sensors.sample_into(&truth, dt, g, &mut o.last);
        let f = &o.last;
        if let Some(m) = f.mag {
            o.est.mag_sample(m);
        }
        if let Some(b) = f.baro {
            o.est.baro_sample(b);
        }
        if let Some(p) = f.pos {
            o.est.pos_sample(p);
        }
        o.est.imu_sample(&f.imu);
        self.measure_estimate();
    }

    /// [`Vehicle::state`] plus the sensor noise, drawn once per step; the next step's SMC
    /// works from it. Without noise it is the state itself. Telemetry can report it as the
    /// estimate.
    pub fn measured(&self) -> &VehicleState {
        if self.noise_active || self.onboard_active {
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
        self.smc_model = SmcModel {
            mass: p.mass,
            inertia: [p.ix, p.iy, p.iz],
            gravity: p.gravity,
        };
        self.limits = mixer.limits();
        self.cfg_id = next_cfg_id();
        self.ground_contact = p.ground_contact;
        self.cold.params = p;
        Ok(())
    }

    /// # Errors
    /// Invalid gains; the old ones stay in force.
    pub fn set_gains(&mut self, g: SmcGains) -> Result<(), ParamError> {
        g.validate()?;
        self.gains = g;
        self.cfg_id = next_cfg_id();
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
    pub fn set_plant_mismatch(
        &mut self,
        mass_scale: f64,
        inertia_scale: f64,
    ) -> Result<(), ParamError> {
        for (f, v) in [("mass_scale", mass_scale), ("inertia_scale", inertia_scale)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ParamError {
                    field: f,
                    value: v,
                    reason: "must be finite and > 0",
                });
            }
        }
        self.cold.mass_scale = mass_scale;
        self.cold.inertia_scale = inertia_scale;
        self.plant = PlantConsts::new(&self.cold.params, mass_scale, inertia_scale);
        self.cfg_id = next_cfg_id();
        Ok(())
    }

    /// Overwrite the kinematic and actuator state (tests, resets). `t` and `on_ground` are taken
    /// as given; `a_n` is cleared. Non-finite entries are rejected.
    ///
    /// # Errors
    /// The first non-finite field.
    pub fn set_state(&mut self, s: &VehicleState) -> Result<(), ParamError> {
        let fields: [(&'static str, [f64; 3]); 6] = [
            ("p_n", s.p_n),
            ("v_n", s.v_n),
            ("euler", s.euler),
            ("w_b", s.w_b),
            ("omega", s.omega),
            ("alpha", s.alpha),
        ];
        for (f, v) in fields {
            if let Some(bad) = v.iter().find(|x| !x.is_finite()) {
                return Err(ParamError {
                    field: f,
                    value: *bad,
                    reason: "must be finite",
                });
            }
        }
        if !s.t.is_finite() {
            return Err(ParamError {
                field: "t",
                value: s.t,
                reason: "must be finite",
            });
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
        if let Some(o) = self.cold.onboard.as_ref() {
            // A state reset is a new start for the estimator (same figures).
            let (p, sp, ep) = (
                o.profile,
                o.sensors.params().clone(),
                o.est.params().clone(),
            );
            self.set_onboard(p, sp, ep)?;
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
        PlantState {
            p_n: s.p_n,
            v_n: s.v_n,
            q_nb: self.q_nb,
            w_b: s.w_b,
            omega: s.omega,
            alpha: s.alpha,
        }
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
    pub(crate) fn measure_noisy(&mut self) {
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

    pub(crate) fn ext_force(&self, t: f64) -> ExtForce {
        if !self.wind_active {
            return ExtForce::default();
        }
        let c = self.cold.wind.drag_coeff;
        let w = model::add(self.cold.wind.mean_n, self.cold.gust.at(t));
        ExtForce {
            base_n: model::scale(w, c),
            drag: c,
        }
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

    /// The setpoint acceptance of a step (this one and the batch's): a finite setpoint becomes
    /// the one flown, a non-finite one is counted in `rejected_setpoints` and the last one is
    /// held.
    #[inline(always)]
    pub(crate) fn accept_setpoint(&mut self, sp: &Setpoint) {
        if sp.is_finite() {
            // Field by field: a whole-struct copy compiles to a memcpy call (144 bytes) every
            // step. The pattern names every field, so a field added to Setpoint fails to
            // compile here instead of never being copied.
            let Setpoint {
                p_n,
                v_ff_n,
                a_ff_n,
                euler,
                euler_rate_ff,
                euler_acc_ff,
            } = sp;
            let l = &mut self.last_sp;
            (l.p_n, l.v_ff_n, l.a_ff_n) = (*p_n, *v_ff_n, *a_ff_n);
            (l.euler, l.euler_rate_ff, l.euler_acc_ff) = (*euler, *euler_rate_ff, *euler_acc_ff);
        } else {
            self.rejected_setpoints += 1;
        }
    }

    fn step_once(&mut self, dt: f64, sp: &Setpoint) {
        self.accept_setpoint(sp);
        let t0 = self.state.t;
        let cmd = if self.armed {
            let (input, trig) = if self.onboard_active {
                let m = &self.cold.measured;
                let input = SmcInput {
                    p_n: m.p_n,
                    v_n: m.v_n,
                    euler: m.euler,
                    w_b: m.w_b,
                };
                let r_be = model::rotation_be_quat(&self.cold.measured_q);
                (input, smc::euler_trig_from_rotation(&r_be, &m.euler))
            } else if self.noise_active {
                let m = &self.cold.measured;
                let input = SmcInput {
                    p_n: m.p_n,
                    v_n: m.v_n,
                    euler: m.euler,
                    w_b: m.w_b,
                };
                (
                    input,
                    [
                        m.euler[0].sin_cos(),
                        m.euler[1].sin_cos(),
                        m.euler[2].sin_cos(),
                    ],
                )
            } else {
                let s = &self.state;
                let input = SmcInput {
                    p_n: s.p_n,
                    v_n: s.v_n,
                    euler: s.euler,
                    w_b: s.w_b,
                };
                let r_be = model::rotation_be_quat(&self.q_nb);
                (
                    input,
                    smc::euler_trig_from_rotation(&r_be, &self.state.euler),
                )
            };
            let out =
                smc::control_with_trig(&self.smc_model, &self.gains, &input, &trig, &self.last_sp);
            self.literal_fallback = out.literal_fallback;
            allocate_parts(&self.plant.geometry, &self.limits, &out.u, &mut self.alloc);
            if self.faults_active {
                let f = &self.cold.faults;
                if f.detected_after_s.is_some_and(|d| t0 >= f.from_t + d) {
                    for i in 0..3 {
                        let w = self.alloc.omega_cmd[i] / f.rotor_eff[i].sqrt();
                        self.alloc.omega_cmd[i] = w.min(self.cold.params.omega_max);
                    }
                }
            }
            ActuatorCmd {
                omega: self.alloc.omega_cmd,
                alpha: self.alloc.alpha_cmd,
            }
        } else {
            self.literal_fallback = false;
            self.alloc = Allocation {
                achieved_fraction: 1.0,
                ..Allocation::default()
            };
            ActuatorCmd::default()
        };

        let mut x = self.plant_state();
        let mut cmd = cmd;
        // A rotor at effectiveness eta gives eta k omega^2 of thrust and drag torque: exactly a
        // rotor at sqrt(eta) omega. The motor lag is linear, so state and command are scaled
        // into that equivalent rotor for the step and back after it.
        let fault_scale = if self.faults_active && t0 >= self.cold.faults.from_t {
            let f = self.cold.faults;
            let s = f.rotor_eff.map(f64::sqrt);
            for i in 0..3 {
                x.omega[i] *= s[i];
                cmd.omega[i] *= s[i];
                if let Some(a) = f.tilt_stuck[i] {
                    x.alpha[i] = a;
                    cmd.alpha[i] = a;
                }
            }
            Some((s, f.tilt_stuck))
        } else {
            None
        };
        self.plant
            .actuators
            .apply_ideal(&mut x.omega, &mut x.alpha, &cmd, dt);

        let mut ext = if self.wind_active {
            [
                self.ext_force(t0),
                self.ext_force(t0 + 0.5 * dt),
                self.ext_force(t0 + dt),
            ]
        } else {
            [ExtForce::default(); 3]
        };
        if self.wind_active {
            if let Some(d) = self.cold.turbulence.as_mut() {
                // One draw per step, held over the RK4 stages (the filters' bandwidth is far
                // below 1 kHz).
                let g = d.step(dt);
                let c = self.cold.wind.drag_coeff;
                for e in &mut ext {
                    for i in 0..3 {
                        e.base_n[i] += c * g[i];
                    }
                }
            }
        }
        let v_prev = x.v_n;
        let mut next = rk4_step(&x, &self.plant, &cmd, &ext, dt);
        if let Some((s, stuck)) = fault_scale {
            for i in 0..3 {
                next.omega[i] /= s[i];
                if let Some(a) = stuck[i] {
                    next.alpha[i] = a;
                }
            }
        }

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
        if self.onboard_active {
            // The accelerometer feels the touchdown: the velocity change over the step including
            // the contact's (the published a_n is 0 at rest on the ground).
            self.sense_and_estimate(dt, a_n);
        }
    }
}
