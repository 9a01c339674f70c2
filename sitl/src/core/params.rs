//! Vehicle parameters (Table I plus actuator limits), SMC gains, wind, and their validation.

use serde::Deserialize;
use std::fmt;

/// Physical and actuator parameters of one multi-tilt tricopter.
///
/// Defaults are the paper's Table I plus actuator limits chosen for a ~1.5 kg tricopter.
/// A TOML table may give any subset of the fields; unknown fields are rejected.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VehicleParams {
    /// Arm length l_0 (m), distance of each rotor from the centre of mass.
    pub l0: f64,
    /// Mass m (kg).
    pub mass: f64,
    /// Thrust coefficient k_t (N s^2 / rad^2): thrust = k_t omega^2.
    pub k_t: f64,
    /// Drag-torque coefficient k_d (N m s^2 / rad^2): drag torque = k_d omega^2.
    pub k_d: f64,
    /// Principal moments of inertia (kg m^2).
    pub ix: f64,
    /// I_y (kg m^2).
    pub iy: f64,
    /// I_z (kg m^2).
    pub iz: f64,
    /// Motor speed limits (rad/s); the allocation clamps the commanded speed to them.
    pub omega_min: f64,
    /// Upper motor speed limit (rad/s).
    pub omega_max: f64,
    /// First-order motor time constant (s); 0 means an ideal motor.
    pub motor_tau: f64,
    /// Symmetric tilt limit |alpha_i| <= tilt_max (rad), < pi/2.
    pub tilt_max: f64,
    /// Tilt servo rate limit (rad/s).
    pub tilt_rate_max: f64,
    /// First-order tilt servo time constant (s); 0 means the servo only obeys its rate limit.
    pub servo_tau: f64,
    /// Ground plane at NED z = 0 (the vehicle rests on it, no sink, no bounce).
    pub ground_contact: bool,
    /// Gravity g (m/s^2), acting along +z (NED down).
    pub gravity: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        // Table I of the paper; the actuator limits are ours (the paper has none).
        VehicleParams {
            l0: 0.330,
            mass: 1.449,
            k_t: 0.1081e-4,
            k_d: 0.1729e-6,
            ix: 0.1037,
            iy: 0.1031,
            iz: 0.171,
            omega_min: 0.0,
            omega_max: 1100.0,
            motor_tau: 0.02,
            tilt_max: 0.6,
            tilt_rate_max: 6.0,
            servo_tau: 0.02,
            ground_contact: true,
            gravity: 9.81,
        }
    }
}

/// A parameter that failed validation: which field, its value, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError {
    /// Name of the offending field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What the value violates.
    pub reason: &'static str,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "invalid parameter `{}` = {}: {}",
            self.field, self.value, self.reason
        )
    }
}

impl std::error::Error for ParamError {}

fn positive(field: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ParamError {
            field,
            value,
            reason: "must be finite and > 0",
        })
    }
}

fn non_negative(field: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ParamError {
            field,
            value,
            reason: "must be finite and >= 0",
        })
    }
}

impl VehicleParams {
    /// Checks every field; the first offending one is returned.
    ///
    /// # Errors
    /// A [`ParamError`] naming the field, its value and the rule it breaks.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("l0", self.l0)?;
        positive("mass", self.mass)?;
        // Remark 1: M is invertible iff k_t, l0 > 0.
        positive("k_t", self.k_t)?;
        non_negative("k_d", self.k_d)?;
        positive("ix", self.ix)?;
        positive("iy", self.iy)?;
        positive("iz", self.iz)?;
        // Triangle inequality of a physical inertia tensor.
        let (ix, iy, iz) = (self.ix, self.iy, self.iz);
        if ix > iy + iz || iy > ix + iz || iz > ix + iy {
            return Err(ParamError {
                field: "iz",
                value: iz,
                reason: "inertia violates the triangle inequality (ix <= iy + iz etc.)",
            });
        }
        non_negative("omega_min", self.omega_min)?;
        positive("omega_max", self.omega_max)?;
        if self.omega_max <= self.omega_min {
            return Err(ParamError {
                field: "omega_max",
                value: self.omega_max,
                reason: "must be > omega_min",
            });
        }
        non_negative("motor_tau", self.motor_tau)?;
        positive("tilt_max", self.tilt_max)?;
        if self.tilt_max >= std::f64::consts::FRAC_PI_2 {
            return Err(ParamError {
                field: "tilt_max",
                value: self.tilt_max,
                reason: "must be < pi/2",
            });
        }
        positive("tilt_rate_max", self.tilt_rate_max)?;
        non_negative("servo_tau", self.servo_tau)?;
        non_negative("gravity", self.gravity)?;
        Ok(())
    }

    /// Hover thrust per rotor is within the motor limits (the vehicle can fly at all).
    pub fn can_hover(&self) -> bool {
        let per_rotor = self.mass * self.gravity / 3.0;
        let w2 = per_rotor / self.k_t * (1.0 + (self.k_d / (self.k_t * self.l0)).powi(2)).sqrt();
        w2.sqrt() < self.omega_max
    }
}

/// Which force law the SMC uses (Section III-C).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SmcLaw {
    /// The paper's f_z, f_x, f_y laws (corrected, NI_THEORY §5.2) from (10)-(12); singular when
    /// c_theta c_psi or s_phi s_theta s_psi + c_phi c_psi -> 0 (e.g. psi = 90 deg), guarded there by
    /// falling back to `Rotated`.
    Literal,
    /// Singularity-free: the desired world-frame force is rotated into the body with the full R.
    #[default]
    Rotated,
}

/// Sliding-mode gains per axis, indexed [x, y, z, roll, pitch, yaw].
///
/// Surface s = e' + lambda e, reaching law s' = -k sat(s / phi). Inside the boundary layer the
/// error dynamics have real poles at -lambda and -k/phi (NI_THEORY §5.3).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SmcGains {
    /// Surface slope lambda (1/s).
    pub lambda: [f64; 6],
    /// Reaching gain k (m/s^2 for x,y,z; rad/s^2 for attitude).
    pub k: [f64; 6],
    /// Boundary-layer width phi (units of s); 0 gives the literal sgn law.
    pub phi: [f64; 6],
    /// Which sliding-mode law (see [`SmcLaw`]).
    pub law: SmcLaw,
}

impl Default for SmcGains {
    fn default() -> Self {
        // Boundary-layer poles at -lambda and -k/phi: position 2.2 and 15 rad/s, attitude 3 and
        // 15 rad/s. k = 3 m/s^2 keeps the reaching phase of a 1 m step inside the ~3.9 m/s^2
        // lateral authority of the tilt limits (no overshoot, 2 % settling 2.2 s); k/phi = 15 is
        // well below the 50 rad/s actuator bandwidth, so no chattering at 1 kHz, and keeps the
        // steady offset under a constant disturbance d at phi d / (k lambda) = d / 33 m.
        SmcGains {
            lambda: [2.2, 2.2, 2.2, 3.0, 3.0, 3.0],
            k: [3.0, 3.0, 3.0, 3.0, 3.0, 3.0],
            phi: [0.2, 0.2, 0.2, 0.2, 0.2, 0.2],
            law: SmcLaw::Rotated,
        }
    }
}

const AXIS_LAMBDA: [&str; 6] = [
    "lambda.x",
    "lambda.y",
    "lambda.z",
    "lambda.roll",
    "lambda.pitch",
    "lambda.yaw",
];
const AXIS_K: [&str; 6] = ["k.x", "k.y", "k.z", "k.roll", "k.pitch", "k.yaw"];
const AXIS_PHI: [&str; 6] = [
    "phi.x",
    "phi.y",
    "phi.z",
    "phi.roll",
    "phi.pitch",
    "phi.yaw",
];

impl SmcGains {
    /// lambda and k must be > 0 (Lyapunov decrease needs k > 0), phi >= 0, all finite.
    ///
    /// # Errors
    /// A [`ParamError`] naming the axis field (e.g. `k.yaw`) and its value.
    pub fn validate(&self) -> Result<(), ParamError> {
        for i in 0..6 {
            positive(AXIS_LAMBDA[i], self.lambda[i])?;
            positive(AXIS_K[i], self.k[i])?;
            non_negative(AXIS_PHI[i], self.phi[i])?;
        }
        Ok(())
    }
}

/// Wind as a force disturbance F = drag_coeff (w(t) - v_n), w(t) = mean + gust.
///
/// The gust is a deterministic sum of sinusoids (periods T, T/2.3, T/5.1) with amplitude
/// `gust_amplitude` (m/s) along directions and phases drawn from `seed`. With drag_coeff = 0
/// (the default) there is no wind force and no air drag.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Wind {
    /// Mean wind velocity, NED (m/s).
    pub mean_n: [f64; 3],
    /// Gust amplitude (m/s).
    pub gust_amplitude: f64,
    /// Main gust period (s).
    pub gust_period_s: f64,
    /// Linear drag coefficient (N per m/s of relative air speed).
    pub drag_coeff: f64,
    /// Seed of the gusts' random phases.
    pub seed: u64,
}

impl Default for Wind {
    fn default() -> Self {
        Wind {
            mean_n: [0.0; 3],
            gust_amplitude: 0.0,
            gust_period_s: 5.0,
            drag_coeff: 0.0,
            seed: 0,
        }
    }
}

impl Wind {
    /// # Errors
    /// A [`ParamError`] for a non-finite component, a negative drag/amplitude or a period <= 0.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (f, v) in ["mean_n.x", "mean_n.y", "mean_n.z"].iter().zip(self.mean_n) {
            if !v.is_finite() {
                return Err(ParamError {
                    field: f,
                    value: v,
                    reason: "must be finite",
                });
            }
        }
        non_negative("gust_amplitude", self.gust_amplitude)?;
        positive("gust_period_s", self.gust_period_s)?;
        non_negative("drag_coeff", self.drag_coeff)?;
        Ok(())
    }
}

/// Gaussian noise on the state the SMC measures (the plant and [`crate::core::Vehicle::state`]
/// stay exact). Standard deviations per component; all zero (the default) means no noise.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct SensorNoise {
    /// Position noise, 1 sigma per axis (m).
    pub pos_std_m: f64,
    /// Velocity noise, 1 sigma per axis (m/s).
    pub vel_std_mps: f64,
    /// Euler-angle noise, 1 sigma per axis (rad).
    pub att_std_rad: f64,
    /// Body-rate noise, 1 sigma per axis (rad/s).
    pub rate_std_radps: f64,
    /// Seed of the noise.
    pub seed: u64,
}

impl SensorNoise {
    /// # Errors
    /// A [`ParamError`] for a negative or non-finite standard deviation.
    pub fn validate(&self) -> Result<(), ParamError> {
        non_negative("pos_std_m", self.pos_std_m)?;
        non_negative("vel_std_mps", self.vel_std_mps)?;
        non_negative("att_std_rad", self.att_std_rad)?;
        non_negative("rate_std_radps", self.rate_std_radps)?;
        Ok(())
    }

    /// Some standard deviation is non-zero.
    pub fn is_active(&self) -> bool {
        self.pos_std_m > 0.0
            || self.vel_std_mps > 0.0
            || self.att_std_rad > 0.0
            || self.rate_std_radps > 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        VehicleParams::default().validate().unwrap();
        SmcGains::default().validate().unwrap();
        Wind::default().validate().unwrap();
        assert!(VehicleParams::default().can_hover());
    }

    #[test]
    fn toml_subset_parses_and_unknown_field_fails() {
        let p: VehicleParams = toml::from_str("mass = 2.0\n").unwrap();
        assert_eq!(p.mass, 2.0);
        assert_eq!(p.l0, 0.330);
        assert!(toml::from_str::<VehicleParams>("masss = 2.0\n").is_err());
        let g: SmcGains = toml::from_str("law = \"literal\"\n").unwrap();
        assert_eq!(g.law, SmcLaw::Literal);
    }
}
