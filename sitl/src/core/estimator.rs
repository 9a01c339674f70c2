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
//!
//! Height, as EKF2's height control: the barometer and the position source's vertical axis are
//! both fused as vertical position observations (h = p_z, EKF2_BARO_NOISE / EKF2_BARO_GATE for
//! the baro). One of them is the height reference (EKF2_HGT_REF): it is fused as it is; every
//! other height source carries an offset estimated by a scalar Kalman filter of its own
//! (`HgtBias`, EKF2's HeightBiasEstimator: a random walk of density EKF2's `baro_bias_nsd`),
//! removed before its innovation is formed. A height source rejected by its gate for
//! [`HGT_FUSION_TIMEOUT_S`] while another one still fuses is declared faulty and stopped; a
//! faulty reference hands the reference to the next source (EKF2's fallback order).

#![allow(
    clippy::needless_range_loop,
    reason = "index loops over the 15-state covariance read like the equations"
)]

use super::model::{cross, mat_t_vec, mat_vec, rotation_be_quat, Mat3, Quat, Vec3};
use super::params::ParamError;
use super::sensors::{
    BaroSample, ImuSample, MagSample, PosSample, PosSource, SensorParams, MAX_POS_DELAY_S,
};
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

/// Which height source the filter takes as its reference (EKF2_HGT_REF, resolved against what
/// the vehicle has: docs/sensors.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum HgtRef {
    /// The barometer (EKF2_HGT_REF = 0): the position source's height gets an estimated offset.
    Baro,
    /// The position source's vertical axis (EKF2_HGT_REF = 1 GNSS, 3 vision): the barometer
    /// gets an estimated offset.
    #[default]
    Pos,
}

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
    /// EKF2_HGT_REF, resolved: the height reference.
    pub hgt_ref: HgtRef,
    /// EKF2_BARO_CTRL: fuse the barometer.
    pub baro_fusion: bool,
    /// EKF2_BARO_NOISE (m): baro height noise, 1 sigma.
    pub baro_noise: f64,
    /// EKF2_BARO_GATE (sigma).
    pub baro_gate: f64,
    /// Offset random walk of a non-reference height source (m/sqrt(s)); EKF2's `baro_bias_nsd`
    /// and `gps_hgt_bias_nsd` (constants there, 0.13).
    pub hgt_bias_nsd: f64,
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
            // Outdoors the baro is the steadier height (cm noise, slow drift, against metres
            // of GNSS height); indoors the motion capture's millimetres are.
            hgt_ref: if s.pos_source == PosSource::Gnss {
                HgtRef::Baro
            } else {
                HgtRef::Pos
            },
            baro_fusion: true,
            baro_noise: s.baro_noise.max(1e-3),
            baro_gate: 5.0,
            // The only relative drift between the height sources is the baro's.
            hgt_bias_nsd: s.baro_drift.max(1e-4),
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
            ("baro_noise", self.baro_noise),
            ("baro_gate", self.baro_gate),
            ("hgt_bias_nsd", self.hgt_bias_nsd),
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
    Baro(BaroSample),
}

impl Obs {
    fn t(&self, delay: f64) -> f64 {
        match self {
            // The filter knows only the arrival time and its delay parameter.
            Obs::Pos(p) => p.t_arrive - delay,
            Obs::Mag(m) => m.t,
            // EKF2_BARO_DELAY = 0: the baro is read when it is measured.
            Obs::Baro(b) => b.t,
        }
    }
}

/// Health and innovation test ratios (ESTIMATOR_STATUS): a ratio is innovation^2 /
/// (gate^2 * innovation variance), > 1 means the measurement was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EstimatorStatus {
    /// Worst axis of the last position fix (x, y and, when it was fused, z).
    pub pos_test_ratio: f64,
    /// Worst horizontal axis of the last position fix.
    pub pos_h_test_ratio: f64,
    /// Height: the larger of the last baro and the last position-z ratios among the height
    /// sources in use (ESTIMATOR_STATUS pos_vert_ratio, estimator_status hgt_test_ratio).
    pub hgt_test_ratio: f64,
    /// Last baro ratio (0 before the first, or with EKF2_BARO_CTRL = 0).
    pub baro_test_ratio: f64,
    /// Last position-z ratio.
    pub pos_v_test_ratio: f64,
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
    /// Barometer samples fused.
    pub baro_fused: u64,
    /// Barometer samples rejected by the gate.
    pub baro_rejected: u64,
    /// The baro was rejected for [`HGT_FUSION_TIMEOUT_S`] while another height fused: stopped.
    pub baro_faulty: bool,
    /// The height reference in use (EKF2_HGT_REF, after any fallback).
    pub hgt_ref: HgtRef,
    /// Estimated offset of the baro (m, up: baro altitude = height + offset) and of the
    /// position source's height (m, NED down); 0, or frozen, while that source is the reference.
    pub baro_offset: f64,
    /// Estimated offset of the position source's height (m, NED down).
    pub pos_hgt_offset: f64,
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
#[inline(always)]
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
#[inline(always)]
pub fn quat_mul(a: &Quat, b: &Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

#[inline(always)]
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
#[inline(always)]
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
    /// Offsets of the non-reference height sources.
    baro_bias: HgtBias,
    pos_hgt_bias: HgtBias,
    /// Time of the last fused baro / position height, and the start of the baro's current
    /// run of rejections (NaN while accepted).
    baro_last_fused: f64,
    pos_hgt_last_fused: f64,
    baro_rejecting_since: f64,
    /// The last baro sample's altitude plus the filter's height then, and its time: paired with
    /// the next reference fix to measure the baro's offset.
    baro_resid: Option<(f64, f64)>,
}

/// Position fixes rejected by the gate for this long reset the position to the fix (s).
pub const POS_RESET_TIMEOUT_S: f64 = 1.0;

/// A height source rejected for this long is stopped, or resets the height when no other
/// height source fuses (s): EKF2's hgt_fusion_timeout_max, 5 s.
pub const HGT_FUSION_TIMEOUT_S: f64 = 5.0;

/// Gate of the offset estimators (sigma).
const HGT_BIAS_GATE: f64 = 3.0;

/// The offset of a height source that is not the reference: a scalar Kalman filter with a
/// random-walk state (EKF2's BiasEstimator), measured against the filter's height (the position
/// source's offset) or against the reference's fixes (the baro's, see `fuse_pos`); the state
/// variance is capped at its measurement's (EKF2: setMaxStateNoise).
#[derive(Debug, Clone, Copy, PartialEq)]
struct HgtBias {
    b: f64,
    var: f64,
    t: f64,
    started: bool,
}

impl HgtBias {
    const NONE: HgtBias = HgtBias {
        b: 0.0,
        var: 0.0,
        t: 0.0,
        started: false,
    };

    fn start(b: f64, var: f64, t: f64) -> HgtBias {
        HgtBias {
            b,
            var,
            t,
            started: true,
        }
    }

    fn update(&mut self, meas: f64, meas_var: f64, src_var: f64, nsd: f64, t: f64) {
        self.var = (self.var + nsd * nsd * (t - self.t).max(0.0)).min(src_var.max(self.var));
        self.t = t;
        let s = self.var + meas_var;
        let innov = meas - self.b;
        if innov * innov <= HGT_BIAS_GATE * HGT_BIAS_GATE * s {
            let k = self.var / s;
            self.b += k * innov;
            self.var -= k * self.var;
        }
    }
}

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
                // A baro reference without baro fusion falls back to the position source.
                hgt_ref: if cfg.baro_fusion {
                    cfg.hgt_ref
                } else {
                    HgtRef::Pos
                },
                ..Default::default()
            },
            baro_bias: HgtBias::NONE,
            pos_hgt_bias: HgtBias::NONE,
            baro_last_fused: f64::NAN,
            pos_hgt_last_fused: f64::NAN,
            baro_rejecting_since: f64::NAN,
            baro_resid: None,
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

    /// A barometer sample (ignored with EKF2_BARO_CTRL = 0).
    pub fn baro_sample(&mut self, b: BaroSample) {
        if self.cfg.baro_fusion && self.obs.len() < 256 {
            self.obs.push_back(Obs::Baro(b));
        }
    }

    /// One IMU sample: output predictor step, and a filter cycle when a prediction interval
    /// is complete.
    ///
    /// On a CPU with AVX2 the same code runs compiled for it (4-wide vectors instead of SSE2's
    /// 2): every operation is still a single IEEE one in the same order (Rust contracts
    /// nothing into an FMA), so both give the same bits (`avx2_and_baseline_agree_bit_for_bit`).
    pub fn imu_sample(&mut self, s: &ImuSample) {
        #[cfg(target_arch = "x86_64")]
        if super::batch::has_avx2() {
            self.imu_sample_avx2_entry(s);
            return;
        }
        self.imu_sample_impl(s);
    }

    #[cfg(target_arch = "x86_64")]
    #[allow(
        unsafe_code,
        reason = "calls the AVX2 build of imu_sample, a target_feature function"
    )]
    fn imu_sample_avx2_entry(&mut self, s: &ImuSample) {
        // SAFETY: called only when the runtime detection found AVX2 (and FMA) on this CPU
        // (`batch::detected_path`), or by the test that checks it does.
        unsafe { self.imu_sample_avx2(s) }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn imu_sample_avx2(&mut self, s: &ImuSample) {
        self.imu_sample_impl(s);
    }

    #[inline(always)]
    fn imu_sample_impl(&mut self, s: &ImuSample) {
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
    #[inline(always)]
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

    #[inline(always)]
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
        // F P: row operations, whole rows at a time (the inner loops run along a row, so they
        // vectorise; each element sees the same operations in the same order as column by
        // column).
        for i in 0..3 {
            let v = p[IV + i];
            for (e, &vc) in p[IP + i].iter_mut().zip(&v) {
                *e += dt * vc;
            }
        }
        for i in 0..3 {
            let mut dv = [0.0; NX];
            for k in 0..3 {
                let (a, b) = (s[i][k], rdt[i][k]);
                let (th, ba) = (&p[ITH + k], &p[IBA + k]);
                for c in 0..NX {
                    dv[c] += a * th[c] + b * ba[c];
                }
            }
            for (e, d) in p[IV + i].iter_mut().zip(dv) {
                *e += d;
            }
        }
        for i in 0..3 {
            let mut dth = [0.0; NX];
            for k in 0..3 {
                let b = rdt[i][k];
                for (d, &bg) in dth.iter_mut().zip(&p[IBG + k]) {
                    *d += b * bg;
                }
            }
            for (e, d) in p[ITH + i].iter_mut().zip(dth) {
                *e += d;
            }
        }
        // (F P) F^T: the same operations on the columns. Only the columns of position,
        // velocity and attitude change, so rows of the bias blocks are the transposes of the
        // bias columns of the rows above (symmetry): copied below instead of computed.
        for row in p[..IBG].iter_mut() {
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
        for r in IBG..NX {
            for c in 0..IBG {
                p[r][c] = p[c][r];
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
        // Only the position/velocity/attitude block can be asymmetric (by rounding); the bias
        // blocks are symmetric by construction (copies, identity rows of F).
        for i in 0..IBG {
            for j in 0..i {
                let a = 0.5 * (np[i][j] + np[j][i]);
                np[i][j] = a;
                np[j][i] = a;
            }
        }
    }

    /// Fuses every queued observation measured up to the filter time + `slack`.
    #[inline(always)]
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
                    Obs::Baro(b) => self.fuse_baro(&b),
                }
            } else {
                k += 1;
            }
        }
    }

    /// Scalar update with a sparse H row; `dx` is the error accumulated by earlier scalars of
    /// the same measurement. Returns the test ratio and whether it was fused.
    #[inline(always)]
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
        for (ph, row) in pht.iter_mut().zip(self.p.iter()) {
            *ph = h.iter().map(|&(j, hj)| row[j] * hj).sum();
        }
        let s = h.iter().map(|&(j, hj)| hj * pht[j]).sum::<f64>() + r;
        let ratio = innov * innov / (gate * gate * s);
        // NaN (a diverged filter) fails the gate too.
        if ratio.is_nan() || ratio > 1.0 {
            return (ratio, false);
        }
        let inv = 1.0 / s;
        // Iterators, not indices: no bounds checks, so the rank-1 update vectorises.
        for ((row, &phti), dxi) in self.p.iter_mut().zip(&pht).zip(dx.iter_mut()) {
            let ki = phti * inv;
            *dxi += ki * innov;
            for (e, &phtj) in row.iter_mut().zip(&pht) {
                *e -= ki * phtj;
            }
        }
        (ratio, true)
    }

    #[inline(always)]
    fn fuse_pos(&mut self, m: &PosSample, t_meas: f64) {
        let tau = t_meas - self.x.t;
        let mut dx = [0.0; NX];
        let (nh, nv, gate) = (
            self.cfg.pos_noise_h,
            self.cfg.pos_noise_v,
            self.cfg.pos_gate,
        );
        let (vel_noise, vel_gate) = (self.cfg.vel_noise, self.cfg.vel_gate);
        // The source's height less its estimated offset (0 while it has always been the
        // reference); the offset is updated before the main filter, from the innovation it
        // had (as EKF2's height bias estimators).
        let rv = nv * nv;
        let pred_z = self.x.p_n[2] + self.x.v_n[2] * tau;
        let (z_off, z_off_var) = (self.pos_hgt_bias.b, self.pos_hgt_bias.var);
        if self.status.hgt_ref != HgtRef::Pos {
            let meas = m.p_n[2] - pred_z;
            if self.pos_hgt_bias.started {
                let pzz = self.p[IP + 2][IP + 2];
                let nsd = self.cfg.hgt_bias_nsd;
                self.pos_hgt_bias.update(meas, rv + pzz, rv, nsd, t_meas);
            } else {
                let pzz = self.p[IP + 2][IP + 2];
                self.pos_hgt_bias = HgtBias::start(meas, rv + pzz, t_meas);
            }
            self.status.pos_hgt_offset = self.pos_hgt_bias.b;
        }
        let meas = [m.p_n[0], m.p_n[1], m.p_n[2] - z_off];
        let mut ratios = [0.0; 3];
        let mut oks = [false; 3];
        let mut innov = [0.0; 3];
        for i in 0..3 {
            let pred = self.x.p_n[i] + self.x.v_n[i] * tau;
            innov[i] = meas[i] - pred;
            let var = if i == 2 { rv + z_off_var } else { nh * nh };
            (ratios[i], oks[i]) = self.fuse_scalar(
                &[(IP + i, 1.0), (IV + i, tau)],
                meas[i] - pred,
                var,
                gate,
                &mut dx,
            );
        }
        let (any, all) = (oks.iter().any(|&o| o), oks.iter().all(|&o| o));
        self.status.pos_h_test_ratio = ratios[0].max(ratios[1]);
        self.status.pos_v_test_ratio = ratios[2];
        self.status.pos_test_ratio = ratios[0].max(ratios[1]).max(ratios[2]);
        if oks[2] {
            self.pos_hgt_last_fused = t_meas;
        }
        // The reference's fix measures the baro's offset: the last baro altitude plus the
        // filter's height then, plus the fix's height innovation now (the filter's motion in
        // between cancels). Each baro sample is paired once; variance R_baro + R_fix.
        if self.status.hgt_ref == HgtRef::Pos && !self.status.baro_faulty {
            if let Some((resid, tb)) = self.baro_resid.take() {
                if (t_meas - tb).abs() < 0.1 {
                    let rb = self.cfg.baro_noise * self.cfg.baro_noise;
                    let nsd = self.cfg.hgt_bias_nsd;
                    let meas = resid + (m.p_n[2] - pred_z);
                    self.baro_bias.update(meas, rb + rv, rb + rv, nsd, t_meas);
                    self.status.baro_offset = self.baro_bias.b;
                }
            }
        }
        self.update_hgt_ratio();
        if all {
            self.status.rejecting_since = f64::NAN;
        } else if self.status.rejecting_since.is_nan() {
            self.status.rejecting_since = t_meas;
        } else if t_meas - self.status.rejecting_since >= POS_RESET_TIMEOUT_S {
            // As EKF2 after a persistent innovation-gate failure: take the measurement, with
            // its own uncertainty, and forget the position's correlations.
            self.reset_position(m, &innov);
            self.pos_hgt_last_fused = t_meas;
            return;
        }
        if let Some(v) = m.v_n {
            let mut wv: f64 = 0.0;
            for i in 0..3 {
                let (ratio, _) = self.fuse_scalar(
                    &[(IV + i, 1.0)],
                    v[i] - self.x.v_n[i],
                    vel_noise * vel_noise,
                    vel_gate,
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

    /// Barometer height, h = p_z, measurement -(alt - offset) (EKF2's baro height fusion).
    #[inline(always)]
    fn fuse_baro(&mut self, b: &BaroSample) {
        if self.status.baro_faulty {
            return;
        }
        let r = self.cfg.baro_noise * self.cfg.baro_noise;
        let gate = self.cfg.baro_gate;
        let is_ref = self.status.hgt_ref == HgtRef::Baro;
        let t = b.t;
        // The offset's measurement: baro altitude minus the filter's altitude.
        let meas = b.alt_m + self.x.p_n[2];
        if !self.baro_bias.started {
            if is_ref {
                // EKF2 starting baro fusion as the reference: the height is reset to the baro
                // (whose datum is then the local frame's); the other height sources' offsets
                // restart against it.
                self.reset_height(-b.alt_m, r);
                self.baro_bias = HgtBias::start(0.0, 0.0, t);
                self.pos_hgt_bias = HgtBias::NONE;
                self.status.pos_hgt_offset = 0.0;
            } else {
                let pzz = self.p[IP + 2][IP + 2];
                self.baro_bias = HgtBias::start(meas, r + pzz, t);
            }
            self.baro_last_fused = t;
            self.status.baro_offset = self.baro_bias.b;
            return;
        }
        let innov = -(b.alt_m - self.baro_bias.b) - self.x.p_n[2];
        // The offset's uncertainty is part of the measurement's (EKF2 adds the bias variance).
        let r_eff = r + self.baro_bias.var;
        if !is_ref {
            // The offset is measured against the reference's next fix (fuse_pos), not against
            // the filter's height: the baro itself dominates that height when it is the more
            // precise source, and the offset would then learn only its own measurements.
            self.baro_resid = Some((meas, t));
        }
        let mut dx = [0.0; NX];
        let (ratio, ok) = self.fuse_scalar(&[(IP + 2, 1.0)], innov, r_eff, gate, &mut dx);
        self.status.baro_test_ratio = ratio;
        if ok {
            self.status.baro_fused += 1;
            self.baro_last_fused = t;
            self.baro_rejecting_since = f64::NAN;
            self.inject(&dx);
        } else {
            self.status.baro_rejected += 1;
            if self.baro_rejecting_since.is_nan() {
                self.baro_rejecting_since = t;
            } else if t - self.baro_rejecting_since >= HGT_FUSION_TIMEOUT_S {
                let other = self.pos_hgt_last_fused;
                if !other.is_nan() && t - other < HGT_FUSION_TIMEOUT_S {
                    // EKF2: "stopping baro fusion, fusion failing" while another height works;
                    // a faulty reference hands the reference over (the position height keeps
                    // its current offset as its datum).
                    self.status.baro_faulty = true;
                    self.status.baro_test_ratio = 0.0;
                    if is_ref {
                        self.status.hgt_ref = HgtRef::Pos;
                    }
                } else {
                    // No other height: dead-reckoned too long, reset to the baro (EKF2's
                    // isHeightResetRequired).
                    self.reset_height(-(b.alt_m - self.baro_bias.b), r);
                    self.baro_rejecting_since = f64::NAN;
                    self.baro_last_fused = t;
                }
            }
        }
        self.update_hgt_ratio();
    }

    fn update_hgt_ratio(&mut self) {
        let st = &mut self.status;
        st.hgt_test_ratio = st.pos_v_test_ratio.max(st.baro_test_ratio);
    }

    /// Height reset: the vertical position to `z` with variance `var`, its correlations gone.
    fn reset_height(&mut self, z: f64, var: f64) {
        self.x.p_n[2] = z;
        for j in 0..NX {
            self.p[IP + 2][j] = 0.0;
            self.p[j][IP + 2] = 0.0;
        }
        self.p[IP + 2][IP + 2] = var;
    }

    #[inline(always)]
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
    #[inline(always)]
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

    #[inline(always)]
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

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use crate::core::batch::has_avx2;
    use crate::core::model::quat_from_euler;
    use crate::core::sensors::{Profile, Sensors, Truth};

    /// The AVX2 build of the filter step against the baseline build: every field (state,
    /// covariance, buffers, status) equal at every step of a moving, turning flight.
    #[test]
    fn avx2_and_baseline_agree_bit_for_bit() {
        if !has_avx2() {
            println!("no AVX2 on this CPU: nothing to compare");
            return;
        }
        let g = 9.80665;
        let truth_at = |t: f64| Truth {
            t,
            p_n: [t.sin(), 0.5 * t, -2.0],
            v_n: [t.cos(), 0.5, 0.0],
            a_n: [-t.sin(), 0.0, 0.0],
            q_nb: quat_from_euler([0.05, -0.02, 0.3 * t]),
            w_b: [0.0, 0.0, 0.3],
        };
        for profile in [Profile::Vision, Profile::Gnss] {
            let sp = SensorParams {
                seed: 7,
                ..SensorParams::for_profile(profile)
            };
            let mut sens = Sensors::new(sp.clone(), 0.0).unwrap();
            let x0 = truth_at(0.0);
            let nav = NavState {
                t: 0.0,
                p_n: x0.p_n,
                v_n: x0.v_n,
                q_nb: x0.q_nb,
                gyro_bias: [0.0; 3],
                accel_bias: [0.0; 3],
            };
            let mut a = Estimator::new(EstimatorParams::matched(&sp, 0.01), &nav, g).unwrap();
            let mut b = a.clone();
            for k in 1..=3000 {
                let f = sens.sample(&truth_at(k as f64 * 1e-3), 1e-3, g);
                for e in [&mut a, &mut b] {
                    if let Some(m) = f.mag {
                        e.mag_sample(m);
                    }
                    if let Some(x) = f.baro {
                        e.baro_sample(x);
                    }
                    if let Some(p) = f.pos {
                        e.pos_sample(p);
                    }
                }
                a.imu_sample_impl(&f.imu);
                b.imu_sample_avx2_entry(&f.imu);
                // Debug prints each f64 as its shortest round-trip form: equal text, equal bits.
                assert_eq!(format!("{a:?}"), format!("{b:?}"), "{profile:?}, step {k}");
            }
            assert!(a.status().pos_fused > 0 && a.status().mag_fused > 0);
        }
    }
}
