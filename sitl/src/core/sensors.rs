//! Simulated onboard sensors of one vehicle: a 3-axis gyro and accelerometer at the physics
//! rate (white noise, bias random walk, turn-on bias), a magnetometer, a barometer (noise and
//! drift) and a position sensor that is either external vision / motion capture or GNSS
//! (own rate, noise and latency). Pure and seeded: the same truth and seed give the same
//! samples bit for bit.
//!
//! Noise model (IEEE Std 952 conventions): a white-noise density N (unit/sqrt(Hz)) sampled at
//! dt gives a per-sample standard deviation N / sqrt(dt); a bias random walk of density B
//! (unit/s/sqrt(Hz)) grows by B sqrt(T) over T seconds. Defaults and their sources are in
//! docs/sensors.md.

use super::model::{mat_t_vec, rotation_be_quat, Quat, Vec3};
use super::params::ParamError;
use super::ziggurat;
use serde::Deserialize;
use std::collections::VecDeque;

/// What a vehicle senses and estimates (`sitl --profile`, scenario `[plant.sitl] profile`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// Truth, no noise, no estimator: the SMC flies on the plant state.
    #[default]
    Ideal,
    /// Indoor motion capture: millimetre position at 50 Hz with 20 ms latency.
    Vision,
    /// Outdoor GNSS: metre-level position and 0.1 m/s velocity at 10 Hz with 150 ms latency.
    Gnss,
}

impl Profile {
    /// The profile names, in code order (SIM_SENS_PROF 0..2).
    pub const NAMES: [&'static str; 3] = ["ideal", "vision", "gnss"];

    /// The profile of a name (`"ideal"`, `"vision"`, `"gnss"`).
    pub fn parse(s: &str) -> Option<Profile> {
        match s {
            "ideal" => Some(Profile::Ideal),
            "vision" => Some(Profile::Vision),
            "gnss" => Some(Profile::Gnss),
            _ => None,
        }
    }

    /// The profile's name.
    pub fn name(self) -> &'static str {
        match self {
            Profile::Ideal => "ideal",
            Profile::Vision => "vision",
            Profile::Gnss => "gnss",
        }
    }
}

/// Which external position source the vehicle has (PX4: EKF2_EV_CTRL vs EKF2_GPS_CTRL).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PosSource {
    /// External vision (PX4 EKF2_EV_CTRL).
    #[default]
    Vision,
    /// GNSS (PX4 EKF2_GPS_CTRL).
    Gnss,
}

/// Sensor figures, one set per vehicle. Densities per axis; see docs/sensors.md for the PX4
/// parameter names (SIM_* / SENS_*) and the datasheet each default comes from.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorParams {
    /// Gyro white-noise density (rad/s/sqrt(Hz)).
    pub gyro_noise: f64,
    /// Gyro bias random walk (rad/s^2/sqrt(Hz)).
    pub gyro_bias_rw: f64,
    /// Gyro turn-on bias, 1 sigma per axis (rad/s).
    pub gyro_bias_on: f64,
    /// Accelerometer white-noise density (m/s^2/sqrt(Hz)).
    pub accel_noise: f64,
    /// Accelerometer bias random walk (m/s^3/sqrt(Hz)).
    pub accel_bias_rw: f64,
    /// Accelerometer turn-on bias, 1 sigma per axis (m/s^2).
    pub accel_bias_on: f64,
    /// Earth field in NED (gauss); the local frame's north is magnetic north.
    pub mag_field_n: Vec3,
    /// Magnetometer noise, 1 sigma per axis per sample (gauss).
    pub mag_noise: f64,
    /// Magnetometer sample rate (Hz).
    pub mag_rate_hz: f64,
    /// Barometric altitude noise, 1 sigma per sample (m).
    pub baro_noise: f64,
    /// Barometric altitude drift, a random walk (m/sqrt(s)).
    pub baro_drift: f64,
    /// Barometer sample rate (Hz).
    pub baro_rate_hz: f64,
    /// Which external position source the vehicle has.
    pub pos_source: PosSource,
    /// Position fix rate (Hz).
    pub pos_rate_hz: f64,
    /// Position noise, 1 sigma per sample: horizontal and vertical axes (m).
    pub pos_noise_h: f64,
    /// Vertical position noise, 1 sigma (m).
    pub pos_noise_v: f64,
    /// Velocity noise, 1 sigma per axis per sample (m/s); 0 = the source gives no velocity.
    pub vel_noise: f64,
    /// Time from the measurement to its arrival at the estimator (s).
    pub pos_delay_s: f64,
    /// Seed of every sensor's noise.
    pub seed: u64,
}

impl Default for SensorParams {
    fn default() -> Self {
        SensorParams::for_profile(Profile::Vision)
    }
}

impl SensorParams {
    /// The figures of a profile (`Ideal` gets the vision figures; it does not use them).
    pub fn for_profile(p: Profile) -> SensorParams {
        let vision = SensorParams {
            // ICM-42688-P datasheet: gyro 0.0028 deg/s/sqrt(Hz), accel 70 ug/sqrt(Hz),
            // zero-rate offset +-0.5 deg/s, zero-g offset +-20 mg (taken as about 2 sigma).
            gyro_noise: 0.0028_f64.to_radians(),
            gyro_bias_rw: 1.0e-4,
            gyro_bias_on: 0.25_f64.to_radians(),
            accel_noise: 70e-6 * 9.80665,
            accel_bias_rw: 1.0e-3,
            accel_bias_on: 0.05,
            // About Zurich (WMM 2020): 0.216 G north, 0.423 G down.
            mag_field_n: [0.216, 0.0, 0.423],
            // LIS3MDL: 3.2 mgauss RMS (ultra-high-performance mode) at 100 Hz; PX4 publishes
            // the average of the samples of each SENS_MAG_RATE interval (15 Hz default), so
            // the estimator sees 15 Hz samples of 3.2 / sqrt(100 / 15) = 1.24 mgauss.
            mag_noise: 0.0032 / (100.0_f64 / 15.0).sqrt(),
            mag_rate_hz: 15.0,
            // BMP388: 0.03 m RMS at ultra-high resolution; drift as a slow random walk.
            baro_noise: 0.03,
            baro_drift: 0.005,
            baro_rate_hz: 50.0,
            pos_source: PosSource::Vision,
            // Vicon / OptiTrack class: sub-millimetre jitter, streamed at 50 Hz through a
            // companion computer with about 20 ms end-to-end latency.
            pos_rate_hz: 50.0,
            pos_noise_h: 0.001,
            pos_noise_v: 0.001,
            vel_noise: 0.0,
            pos_delay_s: 0.020,
            seed: 0,
        };
        match p {
            Profile::Ideal | Profile::Vision => vision,
            // u-blox M9N class (standalone): 10 Hz, CEP 1.5 m, velocity 0.05 m/s, about
            // 150 ms from epoch to the estimator (PX4's EKF2_GPS_DELAY default is 110 ms).
            Profile::Gnss => SensorParams {
                pos_source: PosSource::Gnss,
                pos_rate_hz: 10.0,
                pos_noise_h: 0.5,
                pos_noise_v: 1.0,
                vel_noise: 0.1,
                pos_delay_s: 0.150,
                ..vision
            },
        }
    }

    /// # Errors
    /// The first non-finite or negative figure, or a rate <= 0.
    pub fn validate(&self) -> Result<(), ParamError> {
        let nonneg = [
            ("gyro_noise", self.gyro_noise),
            ("gyro_bias_rw", self.gyro_bias_rw),
            ("gyro_bias_on", self.gyro_bias_on),
            ("accel_noise", self.accel_noise),
            ("accel_bias_rw", self.accel_bias_rw),
            ("accel_bias_on", self.accel_bias_on),
            ("mag_noise", self.mag_noise),
            ("baro_noise", self.baro_noise),
            ("baro_drift", self.baro_drift),
            ("pos_noise_h", self.pos_noise_h),
            ("pos_noise_v", self.pos_noise_v),
            ("vel_noise", self.vel_noise),
            ("pos_delay_s", self.pos_delay_s),
        ];
        for (f, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ParamError {
                    field: f,
                    value: v,
                    reason: "must be finite and >= 0",
                });
            }
        }
        for (f, v) in [
            ("mag_rate_hz", self.mag_rate_hz),
            ("baro_rate_hz", self.baro_rate_hz),
            ("pos_rate_hz", self.pos_rate_hz),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ParamError {
                    field: f,
                    value: v,
                    reason: "must be finite and > 0",
                });
            }
        }
        for (f, v) in ["mag_field_n.x", "mag_field_n.y", "mag_field_n.z"]
            .iter()
            .zip(self.mag_field_n)
        {
            if !v.is_finite() {
                return Err(ParamError {
                    field: f,
                    value: v,
                    reason: "must be finite",
                });
            }
        }
        if self.pos_delay_s > MAX_POS_DELAY_S {
            return Err(ParamError {
                field: "pos_delay_s",
                value: self.pos_delay_s,
                reason: "must be <= 0.5 s",
            });
        }
        Ok(())
    }
}

/// Longest position latency the sensor and the estimator's buffers accept (s).
pub const MAX_POS_DELAY_S: f64 = 0.5;

/// The true kinematic state the sensors sample (from the plant, after a step).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    /// Time (s).
    pub t: f64,
    /// Position p_n (m, NED).
    pub p_n: Vec3,
    /// Velocity v_n (m/s, NED).
    pub v_n: Vec3,
    /// Mean NED acceleration over the step that ended at `t`.
    pub a_n: Vec3,
    /// Attitude q_nb, body->NED.
    pub q_nb: Quat,
    /// Body rates (rad/s).
    pub w_b: Vec3,
}

/// One IMU sample: the gyro and the specific force, body FRD, held over the step `dt`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuSample {
    /// Time of the sample (s).
    pub t: f64,
    /// Interval the sample is held over (s).
    pub dt: f64,
    /// Angular rate, body FRD (rad/s).
    pub gyro: Vec3,
    /// Specific force, body FRD (m/s^2).
    pub accel: Vec3,
}

/// A position (and optionally velocity) fix, NED.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PosSample {
    /// When it was measured (the estimator sees only `t_arrive` and assumes its delay).
    pub t_meas: f64,
    /// When it reaches the estimator (s).
    pub t_arrive: f64,
    /// Measured position p_n (m, NED).
    pub p_n: Vec3,
    /// Measured velocity v_n (m/s, NED), if the source gives one.
    pub v_n: Option<Vec3>,
}

/// One magnetometer sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MagSample {
    /// Time of the sample (s).
    pub t: f64,
    /// Body-frame field (gauss).
    pub m_b: Vec3,
}

/// One barometer sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaroSample {
    /// Time of the sample (s).
    pub t: f64,
    /// Altitude above the start (m, up).
    pub alt_m: f64,
}

/// An injected barometer fault (PX4 SITL's `failure baro stuck` / a static-pressure step).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum BaroFault {
    /// No fault.
    #[default]
    None,
    /// Every sample repeats the last good one.
    Stuck,
    /// Every sample reads this much higher (m).
    Offset(f64),
}

/// What arrived at the estimator during one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorFrame {
    /// The IMU sample of the step.
    pub imu: ImuSample,
    /// A magnetometer sample, if one was due.
    pub mag: Option<MagSample>,
    /// A barometer sample, if one was due.
    pub baro: Option<BaroSample>,
    /// A position fix, if one arrived.
    pub pos: Option<PosSample>,
}

/// Steps between bias random-walk updates: the walk is drawn with the variance of the whole
/// interval (B^2 T), statistically the same walk at 10 ms resolution for a sixth of the cost.
const BIAS_EVERY: u32 = 10;

/// One vehicle's sensor suite and its random state.
#[derive(Debug, Clone)]
pub struct Sensors {
    p: SensorParams,
    rng: u64,
    gyro_bias: Vec3,
    accel_bias: Vec3,
    baro_bias: f64,
    bias_steps: u32,
    bias_dt: f64,
    /// The step the IMU sigmas below were computed for, and the gyro / accel sigmas.
    sigma_dt: f64,
    sigma_ga: (f64, f64),
    t_next_mag: f64,
    t_next_baro: f64,
    t_next_pos: f64,
    /// Measured fixes travelling to the estimator.
    in_flight: VecDeque<PosSample>,
    /// The position source delivers nothing (a motion-capture dropout, a GNSS outage).
    pos_dropout: bool,
    baro_fault: BaroFault,
    /// Last baro altitude delivered before a fault (what a stuck sensor repeats).
    baro_last: f64,
}

impl Sensors {
    /// A suite with turn-on biases drawn from `p.seed`; the first samples are due at `t0`.
    ///
    /// # Errors
    /// Invalid parameters ([`SensorParams::validate`]).
    pub fn new(p: SensorParams, t0: f64) -> Result<Sensors, ParamError> {
        p.validate()?;
        // Distinct streams for distinct seeds; splitmix64 decorrelates neighbouring seeds.
        let rng = p.seed ^ 0x5EED_5E45_0000_0001;
        let mut s = Sensors {
            rng,
            gyro_bias: [0.0; 3],
            accel_bias: [0.0; 3],
            baro_bias: 0.0,
            bias_steps: 0,
            bias_dt: 0.0,
            sigma_dt: f64::NAN,
            sigma_ga: (0.0, 0.0),
            t_next_mag: t0,
            t_next_baro: t0,
            t_next_pos: t0,
            in_flight: VecDeque::with_capacity(64),
            pos_dropout: false,
            baro_fault: BaroFault::None,
            baro_last: 0.0,
            p,
        };
        for i in 0..3 {
            s.gyro_bias[i] = s.p.gyro_bias_on * s.normal();
            s.accel_bias[i] = s.p.accel_bias_on * s.normal();
        }
        Ok(s)
    }

    /// The sensor figures.
    pub fn params(&self) -> &SensorParams {
        &self.p
    }

    /// The current true biases (gyro, accel), for tests and reports.
    pub fn biases(&self) -> (Vec3, Vec3) {
        (self.gyro_bias, self.accel_bias)
    }

    /// Starts or ends a position-source outage (fixes measured during it are never delivered).
    pub fn set_pos_dropout(&mut self, on: bool) {
        self.pos_dropout = on;
    }

    /// A position-source outage is on.
    pub fn pos_dropout(&self) -> bool {
        self.pos_dropout
    }

    /// The barometer's current drift (m).
    pub fn baro_bias(&self) -> f64 {
        self.baro_bias
    }

    /// Injects (or, with [`BaroFault::None`], clears) a barometer fault from the next sample.
    pub fn set_baro_fault(&mut self, f: BaroFault) {
        self.baro_fault = f;
    }

    /// The barometer fault in effect.
    pub fn baro_fault(&self) -> BaroFault {
        self.baro_fault
    }

    #[inline(always)]
    fn normal(&mut self) -> f64 {
        ziggurat::normal(&mut self.rng)
    }

    // Inlined: a call per triple cost as much as the three draws.
    #[inline(always)]
    fn normal3(&mut self, sigma: Vec3) -> Vec3 {
        [
            sigma[0] * self.normal(),
            sigma[1] * self.normal(),
            sigma[2] * self.normal(),
        ]
    }

    /// Samples every sensor due in the step of length `dt` that ended at `x.t`.
    pub fn sample(&mut self, x: &Truth, dt: f64, g: f64) -> SensorFrame {
        let mut f = SensorFrame::default();
        self.sample_into(x, dt, g, &mut f);
        f
    }

    /// [`Sensors::sample`] written into `frame` (every field overwritten): the vehicle keeps
    /// its last frame in place instead of copying one out per step.
    ///
    /// On a CPU with AVX2 the same code runs compiled for it; it gives the same bits (see
    /// [`super::Estimator::imu_sample`]).
    pub fn sample_into(&mut self, x: &Truth, dt: f64, g: f64, frame: &mut SensorFrame) {
        #[cfg(target_arch = "x86_64")]
        if super::batch::has_avx2() {
            self.sample_into_avx2_entry(x, dt, g, frame);
            return;
        }
        self.sample_into_impl(x, dt, g, frame);
    }

    #[cfg(target_arch = "x86_64")]
    #[allow(
        unsafe_code,
        reason = "calls the AVX2 build of sample_into, a target_feature function"
    )]
    fn sample_into_avx2_entry(&mut self, x: &Truth, dt: f64, g: f64, frame: &mut SensorFrame) {
        // SAFETY: called only when the runtime detection found AVX2 (and FMA) on this CPU
        // (`batch::detected_path`), or by the test that checks it does.
        unsafe { self.sample_into_avx2(x, dt, g, frame) }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn sample_into_avx2(&mut self, x: &Truth, dt: f64, g: f64, frame: &mut SensorFrame) {
        self.sample_into_impl(x, dt, g, frame);
    }

    #[inline(always)]
    fn sample_into_impl(&mut self, x: &Truth, dt: f64, g: f64, frame: &mut SensorFrame) {
        let r_be = rotation_be_quat(&x.q_nb);
        // Specific force f = R^T (a - g e3): what an accelerometer reads (-g up at rest).
        let f_b = mat_t_vec(&r_be, [x.a_n[0], x.a_n[1], x.a_n[2] - g]);
        // The per-sample sigmas change only with dt (two sqrt and two divisions saved a step).
        if dt != self.sigma_dt {
            self.sigma_dt = dt;
            self.sigma_ga = (
                self.p.gyro_noise / dt.sqrt(),
                self.p.accel_noise / dt.sqrt(),
            );
        }
        let (sg, sa) = self.sigma_ga;
        let ng = self.normal3([sg; 3]);
        let na = self.normal3([sa; 3]);
        let mut imu = ImuSample {
            t: x.t,
            dt,
            gyro: [0.0; 3],
            accel: [0.0; 3],
        };
        for i in 0..3 {
            imu.gyro[i] = x.w_b[i] + self.gyro_bias[i] + ng[i];
            imu.accel[i] = f_b[i] + self.accel_bias[i] + na[i];
        }
        self.bias_steps += 1;
        self.bias_dt += dt;
        if self.bias_steps >= BIAS_EVERY {
            let sq = self.bias_dt.sqrt();
            let dg = self.normal3([self.p.gyro_bias_rw * sq; 3]);
            let da = self.normal3([self.p.accel_bias_rw * sq; 3]);
            for i in 0..3 {
                self.gyro_bias[i] += dg[i];
                self.accel_bias[i] += da[i];
            }
            self.baro_bias += self.p.baro_drift * sq * self.normal();
            self.bias_steps = 0;
            self.bias_dt = 0.0;
        }
        frame.imu = imu;
        frame.mag = None;
        frame.baro = None;
        frame.pos = None;
        if x.t >= self.t_next_mag {
            self.t_next_mag = next_due(self.t_next_mag, 1.0 / self.p.mag_rate_hz, x.t);
            let m = mat_t_vec(&r_be, self.p.mag_field_n);
            let n = self.normal3([self.p.mag_noise; 3]);
            frame.mag = Some(MagSample {
                t: x.t,
                m_b: [m[0] + n[0], m[1] + n[1], m[2] + n[2]],
            });
        }
        if x.t >= self.t_next_baro {
            self.t_next_baro = next_due(self.t_next_baro, 1.0 / self.p.baro_rate_hz, x.t);
            // The noise is drawn whatever the fault, so a fault changes no other stream.
            let good = -x.p_n[2] + self.baro_bias + self.p.baro_noise * self.normal();
            let alt_m = match self.baro_fault {
                BaroFault::None => {
                    self.baro_last = good;
                    good
                }
                BaroFault::Stuck => self.baro_last,
                BaroFault::Offset(d) => good + d,
            };
            frame.baro = Some(BaroSample { t: x.t, alt_m });
        }
        if x.t >= self.t_next_pos {
            self.t_next_pos = next_due(self.t_next_pos, 1.0 / self.p.pos_rate_hz, x.t);
            let (h, v) = (self.p.pos_noise_h, self.p.pos_noise_v);
            let n = self.normal3([h, h, v]);
            let p_n = [x.p_n[0] + n[0], x.p_n[1] + n[1], x.p_n[2] + n[2]];
            let v_n = if self.p.vel_noise > 0.0 {
                let nv = self.normal3([self.p.vel_noise; 3]);
                Some([x.v_n[0] + nv[0], x.v_n[1] + nv[1], x.v_n[2] + nv[2]])
            } else {
                None
            };
            // The bound keeps a hostile rate/delay pair from growing the queue without limit.
            if self.in_flight.len() < 1024 && !self.pos_dropout {
                self.in_flight.push_back(PosSample {
                    t_meas: x.t,
                    t_arrive: x.t + self.p.pos_delay_s,
                    p_n,
                    v_n,
                });
            }
        }
        // Arrival times are increasing, so only the front can be due; a half-step tolerance
        // keeps a delay that is a whole number of steps from slipping one step on rounding.
        if self
            .in_flight
            .front()
            .is_some_and(|s| s.t_arrive <= x.t + 0.5 * dt)
        {
            frame.pos = self.in_flight.pop_front();
        }
    }
}

/// Next due time on a fixed grid; after a stall it restarts from now instead of bursting.
fn next_due(due: f64, period: f64, now: f64) -> f64 {
    let n = due + period;
    if n <= now {
        now + period
    } else {
        n
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use crate::core::batch::has_avx2;

    /// The AVX2 build of the sampling against the baseline build, every frame and the final
    /// random state equal.
    #[test]
    fn avx2_and_baseline_agree_bit_for_bit() {
        if !has_avx2() {
            println!("no AVX2 on this CPU: nothing to compare");
            return;
        }
        let p = SensorParams {
            seed: 3,
            ..SensorParams::for_profile(Profile::Gnss)
        };
        let mut a = Sensors::new(p, 0.0).unwrap();
        let mut b = a.clone();
        let (mut fa, mut fb) = (SensorFrame::default(), SensorFrame::default());
        for k in 1..=5000 {
            let t = k as f64 * 1e-3;
            let x = Truth {
                t,
                p_n: [t.sin(), 0.0, -2.0],
                v_n: [t.cos(), 0.0, 0.0],
                a_n: [-t.sin(), 0.0, 0.0],
                q_nb: [0.999, 0.0, 0.0447, 0.0],
                w_b: [0.0, 0.1, 0.0],
            };
            a.sample_into_impl(&x, 1e-3, 9.80665, &mut fa);
            b.sample_into_avx2_entry(&x, 1e-3, 9.80665, &mut fb);
            assert_eq!(format!("{fa:?}"), format!("{fb:?}"), "step {k}");
        }
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
    }
}
