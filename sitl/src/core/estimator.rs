//! The onboard estimator: a 15-state error-state EKF (position, velocity, attitude, gyro bias,
//! accelerometer bias) fusing the IMU, the magnetometer and a delayed position (and velocity)
//! source, structured as PX4's EKF2:
//!
//! - IMU samples are accumulated into delta angles / delta velocities and the filter predicts
//!   once per `predict_period_s` (EKF2_PREDICT_US, 10 ms), not at the IMU rate.
//! - The filter runs on a delayed time horizon, `pos_delay_s` (EKF2_EV_DELAY / EKF2_GPS_DELAY)
//!   behind now, so a late fix is fused at the time it was measured; what remains of the
//!   measurement-to-filter offset (under one prediction period) enters the measurement model
//!   as h = p + v (t_meas - t_filter).
//! - An output predictor carries the estimate to the current time at the IMU rate; after each
//!   filter cycle it is rebuilt exactly by replaying the buffered deltas from the delayed state.
//!
//! Error state dx = [dp, dv, dtheta, dbg, dba] with the attitude error in the NED frame,
//! R_true = (I + `[dtheta]x`) R_est. Continuous error dynamics (Sola, "Quaternion kinematics for
//! the error-state Kalman filter", 2017, eq. 262 in global-error form):
//!   dp' = dv,  dv' = -[R f]x dtheta - R dba - R n_a,  dtheta' = -R dbg - R n_g,
//!   dbg' = n_wg,  dba' = n_wa.
//! Noise figures are PX4's: a per-axis standard deviation at the prediction rate (EKF2_GYR_NOISE,
//! EKF2_ACC_NOISE) and bias process noises (EKF2_GYR_B_NOISE, EKF2_ACC_B_NOISE), so the delta
//! variance per prediction is (sigma dt)^2 as in EKF2's covariance prediction.

#![allow(
    clippy::needless_range_loop,
    reason = "index loops over the 15-state covariance read like the equations"
)]

use super::model::{cross, mat_t_vec, mat_vec, rotation_be_quat, Mat3, Quat, Vec3};
use super::params::ParamError;
use super::sensors::{ImuSample, MagSample, PosSample, SensorParams, MAX_POS_DELAY_S};
use super::vehicle::gauss_pair;
use serde::Deserialize;
use std::collections::VecDeque;

const NX: usize = 15;
type Cov = [[f64; NX]; NX];

const IP: usize = 0;
const IV: usize = 3;
const ITH: usize = 6;
const IBG: usize = 9;
const IBA: usize = 12;

/// Filter tuning, PX4 EKF2 names in docs/sensors.md.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorParams {
    /// EKF2_PREDICT_US (s).
    pub predict_period_s: f64,
    /// EKF2_GYR_NOISE (rad/s): delta-angle noise, 1 sigma at the prediction rate.
    pub gyr_noise: f64,
    /// EKF2_ACC_NOISE (m/s^2).
    pub acc_noise: f64,
    /// EKF2_GYR_B_NOISE (rad/s^2).
    pub gyr_b_noise: f64,
    /// EKF2_ACC_B_NOISE (m/s^3).
    pub acc_b_noise: f64,
    /// EKF2_GBIAS_INIT / EKF2_ABIAS_INIT: 1 sigma of the bias at start.
    pub gbias_init: f64,
    /// EKF2_ABIAS_INIT (m/s^2).
    pub abias_init: f64,
    /// Initial 1 sigma of position (m), velocity (m/s) and tilt/heading (rad).
    pub pos_init: f64,
    /// Initial 1 sigma of velocity (m/s).
    pub vel_init: f64,
    /// Initial 1 sigma of tilt and heading (rad).
    pub att_init: f64,
    /// EKF2_EV_DELAY / EKF2_GPS_DELAY (s): the latency the filter assumes for position fixes.
    pub pos_delay_s: f64,
    /// EKF2_EVP_NOISE / EKF2_GPS_P_NOISE (m), horizontal and vertical.
    pub pos_noise_h: f64,
    /// Vertical position noise (m).
    pub pos_noise_v: f64,
    /// EKF2_GPS_V_NOISE (m/s).
    pub vel_noise: f64,
    /// EKF2_MAG_NOISE (gauss).
    pub mag_noise: f64,
    /// Innovation gates in standard deviations: EKF2_EVP_GATE / EKF2_GPS_P_GATE, EKF2_GPS_V_GATE,
    /// EKF2_MAG_GATE.
    pub pos_gate: f64,
    /// Velocity innovation gate (sigma).
    pub vel_gate: f64,
    /// Magnetometer innovation gate (sigma).
    pub mag_gate: f64,
    /// EKF2_NOAID_TOUT (s): without a fused position for this long, position aiding is lost.
    pub noaid_tout_s: f64,
    /// Earth field the magnetometer model assumes (gauss, NED).
    pub mag_field_n: Vec3,
    /// Seed of the filter's random initial errors.
    pub seed: u64,
}

impl Default for EstimatorParams {
    fn default() -> Self {
        EstimatorParams::matched(&SensorParams::default(), 0.01)
    }
}

impl EstimatorParams {
    /// Tuning consistent with the sensors `s` at prediction period `dt` (what a well-tuned
    /// PX4 setup approximates): noise densities converted to per-prediction sigmas
    /// (sigma = N / sqrt(dt)), initial bias sigmas = the turn-on sigmas, assumed delay = the
    /// true one.
    pub fn matched(s: &SensorParams, dt: f64) -> EstimatorParams {
        let sq = dt.sqrt();
        EstimatorParams {
            predict_period_s: dt,
            gyr_noise: s.gyro_noise / sq,
            acc_noise: s.accel_noise / sq,
            gyr_b_noise: s.gyro_bias_rw / sq,
            acc_b_noise: s.accel_bias_rw / sq,
            gbias_init: s.gyro_bias_on.max(1e-6),
            abias_init: s.accel_bias_on.max(1e-6),
            pos_init: s.pos_noise_h.max(s.pos_noise_v).max(1e-4),
            vel_init: 0.01,
            att_init: 0.01,
            pos_delay_s: s.pos_delay_s,
            pos_noise_h: s.pos_noise_h.max(1e-4),
            pos_noise_v: s.pos_noise_v.max(1e-4),
            vel_noise: s.vel_noise.max(1e-3),
            mag_noise: s.mag_noise.max(1e-4),
            pos_gate: 5.0,
            vel_gate: 5.0,
            mag_gate: 3.0,
            noaid_tout_s: 5.0,
            mag_field_n: s.mag_field_n,
            seed: s.seed ^ 0xE5_71AA_70E0,
        }
    }

    /// # Errors
    /// A non-finite or non-positive figure (the delay may be 0, at most 0.5 s).
    pub fn validate(&self) -> Result<(), ParamError> {
        let pos = [
            ("predict_period_s", self.predict_period_s),
            ("gyr_noise", self.gyr_noise),
            ("acc_noise", self.acc_noise),
            ("gyr_b_noise", self.gyr_b_noise),
            ("acc_b_noise", self.acc_b_noise),
            ("gbias_init", self.gbias_init),
            ("abias_init", self.abias_init),
            ("pos_init", self.pos_init),
            ("vel_init", self.vel_init),
            ("att_init", self.att_init),
            ("pos_noise_h", self.pos_noise_h),
            ("pos_noise_v", self.pos_noise_v),
            ("vel_noise", self.vel_noise),
            ("mag_noise", self.mag_noise),
            ("pos_gate", self.pos_gate),
            ("vel_gate", self.vel_gate),
            ("mag_gate", self.mag_gate),
            ("noaid_tout_s", self.noaid_tout_s),
        ];
        for (f, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(ParamError {
                    field: f,
                    value: v,
                    reason: "must be finite and > 0",
                });
            }
        }
        if !(self.pos_delay_s.is_finite() && (0.0..=MAX_POS_DELAY_S).contains(&self.pos_delay_s)) {
            return Err(ParamError {
                field: "pos_delay_s",
                value: self.pos_delay_s,
                reason: "must be in [0, 0.5] s",
            });
        }
        if self.predict_period_s > 0.05 {
            return Err(ParamError {
                field: "predict_period_s",
                value: self.predict_period_s,
                reason: "must be <= 0.05 s",
            });
        }
        Ok(())
    }
}

/// The navigation state (nominal, not the error).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavState {
    /// Time of the state (s).
    pub t: f64,
    /// Position p_n (m, NED).
    pub p_n: Vec3,
    /// Velocity v_n (m/s, NED).
    pub v_n: Vec3,
    /// Body -> NED.
    pub q_nb: Quat,
    /// Estimated gyro bias (rad/s, body).
    pub gyro_bias: Vec3,
    /// Estimated accelerometer bias (m/s^2, body).
    pub accel_bias: Vec3,
}

/// Accumulated IMU data over one prediction interval (body frame, raw, biases not removed).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Delta {
    t_end: f64,
    dt: f64,
    dang: Vec3,
    dvel: Vec3,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Obs {
    Pos(PosSample),
    Mag(MagSample),
}

impl Obs {
    fn t(&self, delay: f64) -> f64 {
        match self {
            // The filter knows only the arrival time and its delay parameter.
            Obs::Pos(p) => p.t_arrive - delay,
            Obs::Mag(m) => m.t,
        }
    }
}

/// Health and innovation test ratios (ESTIMATOR_STATUS): a ratio is innovation^2 /
/// (gate^2 * innovation variance), > 1 means the measurement was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EstimatorStatus {
    /// Position innovation test ratio of the last fix.
    pub pos_test_ratio: f64,
    /// Velocity innovation test ratio of the last fix.
    pub vel_test_ratio: f64,
    /// Magnetometer innovation test ratio of the last sample.
    pub mag_test_ratio: f64,
    /// Time of the last fused position (s), NaN before the first.
    pub last_pos_fused_t: f64,
    /// Position fixes fused.
    pub pos_fused: u64,
    /// Position fixes rejected by the gate.
    pub pos_rejected: u64,
    /// Magnetometer samples fused.
    pub mag_fused: u64,
    /// Magnetometer samples rejected by the gate.
    pub mag_rejected: u64,
    /// A position was fused within EKF2_NOAID_TOUT.
    pub pos_aided: bool,
    /// Position resets to the measurement after [`POS_RESET_TIMEOUT_S`] of rejections.
    pub pos_resets: u64,
    /// Start of the current run of rejected position fixes (NaN while they are accepted).
    pub rejecting_since: f64,
    /// Every state and covariance entry finite, the covariance's diagonal positive and bounded.
    pub healthy: bool,
}

/// Delta-angle rotation as a quaternion (exact for a constant rate over the interval).
fn quat_exp(r: Vec3) -> Quat {
    let a2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
    if a2 < 1e-4 {
        // |r| < 0.01 rad (every IMU step, most filter steps): Taylor series of cos(a/2) and
        // sin(a/2)/a to a^4, truncation below 1e-16; no sqrt, no libm.
        let c = 1.0 - a2 / 8.0 + a2 * a2 / 384.0;
        let k = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0;
        return [c, k * r[0], k * r[1], k * r[2]];
    }
    let a = a2.sqrt();
    let (s, c) = (0.5 * a).sin_cos();
    let k = s / a;
    [c, k * r[0], k * r[1], k * r[2]]
}

/// Hamilton product a b.
pub fn quat_mul(a: &Quat, b: &Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

fn quat_normalized(q: Quat) -> Quat {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// The NED-frame attitude error theta with q_true = exp(theta) q_est (small-angle: 2 vec(dq)).
pub fn attitude_error(q_true: &Quat, q_est: &Quat) -> Vec3 {
    let inv = [q_est[0], -q_est[1], -q_est[2], -q_est[3]];
    let mut d = quat_mul(q_true, &inv);
    if d[0] < 0.0 {
        d = [-d[0], -d[1], -d[2], -d[3]];
    }
    [2.0 * d[1], 2.0 * d[2], 2.0 * d[3]]
}

/// Strapdown propagation of a nominal state by one delta (trapezoidal position).
fn propagate(x: &mut NavState, d: &Delta, g: f64) {
    let dang = [
        d.dang[0] - x.gyro_bias[0] * d.dt,
        d.dang[1] - x.gyro_bias[1] * d.dt,
        d.dang[2] - x.gyro_bias[2] * d.dt,
    ];
    let dvel = [
        d.dvel[0] - x.accel_bias[0] * d.dt,
        d.dvel[1] - x.accel_bias[1] * d.dt,
        d.dvel[2] - x.accel_bias[2] * d.dt,
    ];
    // Rotation over the interval taken at its midpoint (first-order sculling).
    let c = cross(dang, dvel);
    let dv_b = [
        dvel[0] + 0.5 * c[0],
        dvel[1] + 0.5 * c[1],
        dvel[2] + 0.5 * c[2],
    ];
    let dv_n = mat_vec(&rotation_be_quat(&x.q_nb), dv_b);
    let v0 = x.v_n;
    x.v_n = [v0[0] + dv_n[0], v0[1] + dv_n[1], v0[2] + dv_n[2] + g * d.dt];
    for i in 0..3 {
        x.p_n[i] += 0.5 * (v0[i] + x.v_n[i]) * d.dt;
    }
    x.q_nb = quat_normalized(quat_mul(&x.q_nb, &quat_exp(dang)));
    x.t = d.t_end;
}

/// The error-state EKF with its delayed horizon and output predictor.
#[derive(Debug, Clone)]
pub struct Estimator {
    cfg: EstimatorParams,
    gravity: f64,
    /// Filter state at the delayed horizon and its covariance.
    x: NavState,
    p: Box<Cov>,
    /// IMU deltas newer than the filter's horizon, oldest first.
    buf: VecDeque<Delta>,
    acc: Delta,
    obs: VecDeque<Obs>,
    /// The estimate at the current time.
    out: NavState,
    /// Latest gyro minus the estimated bias (body rate for the controller).
    rate_b: Vec3,
    status: EstimatorStatus,
}

/// Position fixes rejected by the gate for this long reset the position to the fix (s).
pub const POS_RESET_TIMEOUT_S: f64 = 1.0;

/// Covariance entries beyond this are taken as divergence (m^2, (m/s)^2, rad^2 ...).
const P_MAX: f64 = 1e6;

impl Estimator {
    /// Starts at `truth` plus an initial error drawn from the initial covariance (so the
    /// filter is consistent from its first step), biases estimated at 0.
    ///
    /// # Errors
    /// Invalid parameters ([`EstimatorParams::validate`]).
    pub fn new(
        cfg: EstimatorParams,
        truth: &NavState,
        gravity: f64,
    ) -> Result<Estimator, ParamError> {
        cfg.validate()?;
        let mut rng = cfg.seed;
        let mut n = || gauss_pair(&mut rng).0;
        let mut x = *truth;
        x.gyro_bias = [0.0; 3];
        x.accel_bias = [0.0; 3];
        let th = [cfg.att_init * n(), cfg.att_init * n(), cfg.att_init * n()];
        for i in 0..3 {
            x.p_n[i] += cfg.pos_init * n();
            x.v_n[i] += cfg.vel_init * n();
        }
        x.q_nb = quat_normalized(quat_mul(&quat_exp([-th[0], -th[1], -th[2]]), &x.q_nb));
        let mut p: Box<Cov> = Box::new([[0.0; NX]; NX]);
        for i in 0..3 {
            p[IP + i][IP + i] = cfg.pos_init.powi(2);
            p[IV + i][IV + i] = cfg.vel_init.powi(2);
            p[ITH + i][ITH + i] = cfg.att_init.powi(2);
            p[IBG + i][IBG + i] = cfg.gbias_init.powi(2);
            p[IBA + i][IBA + i] = cfg.abias_init.powi(2);
        }
        let cap = (cfg.pos_delay_s / cfg.predict_period_s).ceil() as usize + 4;
        Ok(Estimator {
            gravity,
            x,
            p,
            buf: VecDeque::with_capacity(cap),
            acc: Delta {
                t_end: x.t,
                ..Delta::default()
            },
            obs: VecDeque::with_capacity(64),
            out: x,
            rate_b: [0.0; 3],
            status: EstimatorStatus {
                last_pos_fused_t: f64::NAN,
                rejecting_since: f64::NAN,
                healthy: true,
                pos_aided: true,
                ..Default::default()
            },
            cfg,
        })
    }

    /// The filter's parameters.
    pub fn params(&self) -> &EstimatorParams {
        &self.cfg
    }

    /// The estimate at the current time (output predictor).
    pub fn output(&self) -> &NavState {
        &self.out
    }

    /// Body rate for the controller: the latest gyro sample minus the estimated bias.
    pub fn rate_b(&self) -> Vec3 {
        self.rate_b
    }

    /// The filter state on its delayed horizon.
    pub fn delayed(&self) -> &NavState {
        &self.x
    }

    /// Health and innovation test ratios.
    pub fn status(&self) -> &EstimatorStatus {
        &self.status
    }

    /// 1-sigma of position (m) and attitude (rad) per axis at the delayed horizon.
    pub fn sigmas(&self) -> (Vec3, Vec3) {
        let s = |i: usize| self.p[i][i].max(0.0).sqrt();
        (
            [s(IP), s(IP + 1), s(IP + 2)],
            [s(ITH), s(ITH + 1), s(ITH + 2)],
        )
    }

    /// Position and attitude covariance blocks (3x3 each) at the delayed horizon.
    pub fn cov_blocks(&self) -> (Mat3, Mat3) {
        let mut a = [[0.0; 3]; 3];
        let mut b = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                a[i][j] = self.p[IP + i][IP + j];
                b[i][j] = self.p[ITH + i][ITH + j];
            }
        }
        (a, b)
    }

    /// Queues a magnetometer sample for fusion at its time.
    pub fn mag_sample(&mut self, m: MagSample) {
        if self.obs.len() < 256 {
            self.obs.push_back(Obs::Mag(m));
        }
    }

    /// Queues a position fix for fusion at its arrival time minus the assumed delay.
    pub fn pos_sample(&mut self, p: PosSample) {
        if self.obs.len() < 256 {
            self.obs.push_back(Obs::Pos(p));
        }
    }

    /// One IMU sample: output predictor step, and a filter cycle when a prediction interval
    /// is complete.
    pub fn imu_sample(&mut self, s: &ImuSample) {
        let dt = s.dt;
        let dang = [s.gyro[0] * dt, s.gyro[1] * dt, s.gyro[2] * dt];
        let dvel = [s.accel[0] * dt, s.accel[1] * dt, s.accel[2] * dt];
        for i in 0..3 {
            self.acc.dang[i] += dang[i];
            self.acc.dvel[i] += dvel[i];
        }
        self.acc.dt += dt;
        self.acc.t_end = s.t;
        let one = Delta {
            t_end: s.t,
            dt,
            dang,
            dvel,
        };
        propagate(&mut self.out, &one, self.gravity);
        let bg = self.out.gyro_bias;
        self.rate_b = [s.gyro[0] - bg[0], s.gyro[1] - bg[1], s.gyro[2] - bg[2]];
        if self.acc.dt >= self.cfg.predict_period_s - 0.5 * dt {
            self.buf.push_back(self.acc);
            self.acc = Delta {
                t_end: s.t,
                ..Delta::default()
            };
            self.cycle(s.t);
        }
    }

    /// Advances the delayed horizon to now - delay, fusing what was measured on the way, then
    /// rebuilds the output from the new delayed state.
    fn cycle(&mut self, now: f64) {
        let horizon = now - self.cfg.pos_delay_s;
        let mut changed = false;
        while let Some(d) = self.buf.front().copied() {
            if d.t_end > horizon + 1e-9 {
                break;
            }
            self.buf.pop_front();
            self.predict(&d);
            self.fuse_due(0.5 * d.dt);
            changed = true;
        }
        // Keep the buffer bounded if the delay were larger than it was sized for.
        while self.buf.len() > 64 {
            if let Some(d) = self.buf.pop_front() {
                self.predict(&d);
            }
        }
        if changed {
            let mut o = self.x;
            for d in &self.buf {
                propagate(&mut o, d, self.gravity);
            }
            self.out = o;
        }
        self.check_health(now);
    }

    fn predict(&mut self, d: &Delta) {
        let r = rotation_be_quat(&self.x.q_nb);
        let dt = d.dt;
        let dvel = [
            d.dvel[0] - self.x.accel_bias[0] * dt,
            d.dvel[1] - self.x.accel_bias[1] * dt,
            d.dvel[2] - self.x.accel_bias[2] * dt,
        ];
        let dv_n = mat_vec(&r, dvel);
        propagate(&mut self.x, d, self.gravity);
        // F = I + A dt (see the module doc); P <- F P F^T + Q, with F applied as row
        // operations on its non-identity blocks (about 900 multiply-adds instead of 2 x 3375),
        // in place: each block's new value reads only blocks not yet overwritten (position
        // from velocity, velocity from itself, attitude and accel bias, attitude from itself
        // and gyro bias, in that order).
        let s = [
            [0.0, dv_n[2], -dv_n[1]],
            [-dv_n[2], 0.0, dv_n[0]],
            [dv_n[1], -dv_n[0], 0.0],
        ]; // -[dv_n]x
        let rdt = r.map(|row| row.map(|e| -e * dt));
        let p = &mut *self.p;
        // F P: row operations.
        for c in 0..NX {
            for i in 0..3 {
                p[IP + i][c] += dt * p[IV + i][c];
            }
            for i in 0..3 {
                let mut dv = 0.0;
                for k in 0..3 {
                    dv += s[i][k] * p[ITH + k][c] + rdt[i][k] * p[IBA + k][c];
                }
                p[IV + i][c] += dv;
            }
            for i in 0..3 {
                let mut dth = 0.0;
                for k in 0..3 {
                    dth += rdt[i][k] * p[IBG + k][c];
                }
                p[ITH + i][c] += dth;
            }
        }
        // (F P) F^T: the same operations on the columns.
        for row in p.iter_mut() {
            for j in 0..3 {
                row[IP + j] += dt * row[IV + j];
            }
            for j in 0..3 {
                let mut dv = 0.0;
                for k in 0..3 {
                    dv += s[j][k] * row[ITH + k] + rdt[j][k] * row[IBA + k];
                }
                row[IV + j] += dv;
            }
            for j in 0..3 {
                let mut dth = 0.0;
                for k in 0..3 {
                    dth += rdt[j][k] * row[IBG + k];
                }
                row[ITH + j] += dth;
            }
        }
        let np = p;
        let c = &self.cfg;
        let qv = (c.acc_noise * dt).powi(2);
        let qth = (c.gyr_noise * dt).powi(2);
        let qbg = (c.gyr_b_noise * dt).powi(2);
        let qba = (c.acc_b_noise * dt).powi(2);
        for i in 0..3 {
            np[IV + i][IV + i] += qv;
            np[ITH + i][ITH + i] += qth;
            np[IBG + i][IBG + i] += qbg;
            np[IBA + i][IBA + i] += qba;
        }
        for i in 0..NX {
            for j in 0..i {
                let a = 0.5 * (np[i][j] + np[j][i]);
                np[i][j] = a;
                np[j][i] = a;
            }
        }
    }

    /// Fuses every queued observation measured up to the filter time + `slack`.
    fn fuse_due(&mut self, slack: f64) {
        let delay = self.cfg.pos_delay_s;
        let mut k = 0;
        while k < self.obs.len() {
            let o = self.obs[k];
            let t = o.t(delay);
            if t <= self.x.t + slack {
                self.obs.remove(k);
                match o {
                    Obs::Pos(p) => self.fuse_pos(&p, t),
                    Obs::Mag(m) => self.fuse_mag(&m),
                }
            } else {
                k += 1;
            }
        }
    }

    /// Scalar update with a sparse H row; `dx` is the error accumulated by earlier scalars of
    /// the same measurement. Returns the test ratio and whether it was fused.
    fn fuse_scalar(
        &mut self,
        h: &[(usize, f64)],
        innov: f64,
        r: f64,
        gate: f64,
        dx: &mut [f64; NX],
    ) -> (f64, bool) {
        let innov = innov - h.iter().map(|&(j, hj)| hj * dx[j]).sum::<f64>();
        let mut pht = [0.0; NX];
        for i in 0..NX {
            pht[i] = h.iter().map(|&(j, hj)| self.p[i][j] * hj).sum();
        }
        let s = h.iter().map(|&(j, hj)| hj * pht[j]).sum::<f64>() + r;
        let ratio = innov * innov / (gate * gate * s);
        // NaN (a diverged filter) fails the gate too.
        if ratio.is_nan() || ratio > 1.0 {
            return (ratio, false);
        }
        let inv = 1.0 / s;
        for i in 0..NX {
            let ki = pht[i] * inv;
            dx[i] += ki * innov;
            for j in 0..NX {
                self.p[i][j] -= ki * pht[j];
            }
        }
        (ratio, true)
    }

    fn fuse_pos(&mut self, m: &PosSample, t_meas: f64) {
        let tau = t_meas - self.x.t;
        let mut dx = [0.0; NX];
        let c = self.cfg.clone();
        let mut worst: f64 = 0.0;
        let mut any = false;
        let mut all = true;
        let mut innov = [0.0; 3];
        for i in 0..3 {
            let pred = self.x.p_n[i] + self.x.v_n[i] * tau;
            innov[i] = m.p_n[i] - pred;
            let sig = if i == 2 { c.pos_noise_v } else { c.pos_noise_h };
            let (ratio, ok) = self.fuse_scalar(
                &[(IP + i, 1.0), (IV + i, tau)],
                m.p_n[i] - pred,
                sig * sig,
                c.pos_gate,
                &mut dx,
            );
            worst = worst.max(ratio);
            any |= ok;
            all &= ok;
        }
        self.status.pos_test_ratio = worst;
        if all {
            self.status.rejecting_since = f64::NAN;
        } else if self.status.rejecting_since.is_nan() {
            self.status.rejecting_since = t_meas;
        } else if t_meas - self.status.rejecting_since >= POS_RESET_TIMEOUT_S {
            // As EKF2 after a persistent innovation-gate failure: take the measurement, with
            // its own uncertainty, and forget the position's correlations.
            self.reset_position(m, &innov);
            return;
        }
        if let Some(v) = m.v_n {
            let mut wv: f64 = 0.0;
            for i in 0..3 {
                let (ratio, _) = self.fuse_scalar(
                    &[(IV + i, 1.0)],
                    v[i] - self.x.v_n[i],
                    c.vel_noise * c.vel_noise,
                    c.vel_gate,
                    &mut dx,
                );
                wv = wv.max(ratio);
            }
            self.status.vel_test_ratio = wv;
        }
        if any {
            self.status.pos_fused += 1;
            self.status.last_pos_fused_t = t_meas;
        } else {
            self.status.pos_rejected += 1;
        }
        self.inject(&dx);
    }

    fn fuse_mag(&mut self, m: &MagSample) {
        // h = R^T m_n; with R = (I + [th]x) R_est, dh/dth = R_est^T [m_n]x.
        let r = rotation_be_quat(&self.x.q_nb);
        let mn = self.cfg.mag_field_n;
        let pred = mat_t_vec(&r, mn);
        let mx = [
            [0.0, -mn[2], mn[1]],
            [mn[2], 0.0, -mn[0]],
            [-mn[1], mn[0], 0.0],
        ];
        let mut hth = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                hth[i][j] = (0..3).map(|k| r[k][i] * mx[k][j]).sum();
            }
        }
        let mut dx = [0.0; NX];
        let sig = self.cfg.mag_noise;
        let gate = self.cfg.mag_gate;
        let mut worst: f64 = 0.0;
        let mut any = false;
        for i in 0..3 {
            let h = [(ITH, hth[i][0]), (ITH + 1, hth[i][1]), (ITH + 2, hth[i][2])];
            let (ratio, ok) = self.fuse_scalar(&h, m.m_b[i] - pred[i], sig * sig, gate, &mut dx);
            worst = worst.max(ratio);
            any |= ok;
        }
        self.status.mag_test_ratio = worst;
        if any {
            self.status.mag_fused += 1;
        } else {
            self.status.mag_rejected += 1;
        }
        self.inject(&dx);
    }

    fn reset_position(&mut self, m: &PosSample, innov: &[f64; 3]) {
        let c = &self.cfg;
        for i in 0..3 {
            self.x.p_n[i] += innov[i];
            if let Some(v) = m.v_n {
                self.x.v_n[i] = v[i];
            }
            for j in 0..NX {
                self.p[IP + i][j] = 0.0;
                self.p[j][IP + i] = 0.0;
            }
            let s = if i == 2 { c.pos_noise_v } else { c.pos_noise_h };
            self.p[IP + i][IP + i] = s * s;
        }
        self.status.pos_resets += 1;
        self.status.rejecting_since = f64::NAN;
    }

    /// Adds the error estimate to the nominal state (and resets it to zero).
    fn inject(&mut self, dx: &[f64; NX]) {
        let x = &mut self.x;
        for i in 0..3 {
            x.p_n[i] += dx[IP + i];
            x.v_n[i] += dx[IV + i];
            x.gyro_bias[i] += dx[IBG + i];
            x.accel_bias[i] += dx[IBA + i];
        }
        let th = [dx[ITH], dx[ITH + 1], dx[ITH + 2]];
        x.q_nb = quat_normalized(quat_mul(&quat_exp(th), &x.q_nb));
    }

    fn check_health(&mut self, now: f64) {
        let ok = |x: &NavState| {
            x.p_n
                .iter()
                .chain(&x.v_n)
                .chain(&x.q_nb)
                .chain(&x.gyro_bias)
                .chain(&x.accel_bias)
                .all(|v| v.is_finite())
        };
        let finite = ok(&self.x) && ok(&self.out);
        let cov_ok = (0..NX)
            .all(|i| self.p[i][i].is_finite() && self.p[i][i] >= 0.0 && self.p[i][i] < P_MAX);
        self.status.healthy = finite && cov_ok;
        let last = self.status.last_pos_fused_t;
        self.status.pos_aided = if last.is_nan() {
            now < self.cfg.noaid_tout_s
        } else {
            now - last < self.cfg.noaid_tout_s
        };
    }
}
