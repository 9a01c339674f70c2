//! The six actuator states: first-order motor lag and first-order tilt-servo lag with a rate
//! limit, driven by commands held over each step (the allocation has already applied the speed
//! and tilt limits to them, so the states stay within the limits too).

#![allow(
    clippy::needless_range_loop,
    reason = "per-rotor index loops over parallel arrays"
)]

use super::fmath::clamp;
use super::model::Vec3;
use super::params::VehicleParams;

/// Actuator commands held constant over one step (zero-order hold from the allocation).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorCmd {
    /// Motor speeds (rad/s).
    pub omega: Vec3,
    /// Tilt angles (rad).
    pub alpha: Vec3,
}

/// Lag and rate-limit constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorDynamics {
    /// 1/tau of motor and servo; 0 marks an ideal actuator (state set directly, no lag).
    pub inv_motor_tau: f64,
    /// 1/tau of the tilt servos (1/s); 0: ideal.
    pub inv_servo_tau: f64,
    /// Tilt rate limit (rad/s).
    pub tilt_rate_max: f64,
}

impl ActuatorDynamics {
    /// The constants of `p`'s time constants and rate limit.
    pub fn new(p: &VehicleParams) -> ActuatorDynamics {
        let inv = |t: f64| if t > 0.0 { 1.0 / t } else { 0.0 };
        ActuatorDynamics {
            inv_motor_tau: inv(p.motor_tau),
            inv_servo_tau: inv(p.servo_tau),
            tilt_rate_max: p.tilt_rate_max,
        }
    }

    /// omega' = (omega_cmd - omega)/tau_m, alpha' = clamp((alpha_cmd - alpha)/tau_s, +-rate).
    /// Ideal actuators have zero rate here (see [`ActuatorDynamics::apply_ideal`]).
    #[inline(always)]
    pub fn rates(&self, omega: &Vec3, alpha: &Vec3, cmd: &ActuatorCmd) -> (Vec3, Vec3) {
        let mut dom = [0.0; 3];
        let mut dal = [0.0; 3];
        for i in 0..3 {
            dom[i] = (cmd.omega[i] - omega[i]) * self.inv_motor_tau;
            if self.inv_servo_tau > 0.0 {
                dal[i] = clamp(
                    (cmd.alpha[i] - alpha[i]) * self.inv_servo_tau,
                    -self.tilt_rate_max,
                    self.tilt_rate_max,
                );
            }
        }
        (dom, dal)
    }

    /// Before integrating a step of `dt`: an ideal motor jumps to its command; an ideal servo
    /// moves toward it by at most tilt_rate_max * dt.
    #[inline]
    pub fn apply_ideal(&self, omega: &mut Vec3, alpha: &mut Vec3, cmd: &ActuatorCmd, dt: f64) {
        if self.inv_motor_tau == 0.0 {
            *omega = cmd.omega;
        }
        if self.inv_servo_tau == 0.0 {
            let max = self.tilt_rate_max * dt;
            for i in 0..3 {
                alpha[i] += clamp(cmd.alpha[i] - alpha[i], -max, max);
            }
        }
    }
}
