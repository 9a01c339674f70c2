//! The pure vehicle core: parameters, rigid-body model and RK4, mixer/allocation, actuators,
//! the SMC inner loop and the stepped vehicle, plus a single-thread benchmark.
//!
//! Everything here takes `dt` as an argument, owns no clock or socket, and is bitwise
//! deterministic for the same inputs (except [`mod@bench`], which times itself).
//!
//! One [`Vehicle::step`] is: SMC ([`smc`], Section III-C corrected) -> allocation
//! ([`mixer`], Omega = M^-1 U (4), saturation reported in [`Allocation`]) -> zero-order-hold
//! actuator commands -> RK4 ([`model`]) of the 6-DOF body plus the six actuator states (motor
//! lag, rate-limited tilt servo lag) -> ground contact. Frames: NED world, FRD body, z down;
//! attitude is integrated as a quaternion and reported as ZYX Euler angles (1).
//!
//! Optional models, all off by default: [`Wind`] (mean + seeded gusts, as a drag force),
//! [`SensorNoise`] (Gaussian noise on what the SMC measures), plant mass/inertia mismatch
//! ([`Vehicle::set_plant_mismatch`]). Steps longer than [`vehicle::MAX_STEP_S`] are split.
//!
//! Behaviour worth knowing (default [`SmcGains`]):
//! - Inside the boundary layer each axis is linear with real poles at -lambda and -k/phi
//!   (2.2 and 15 rad/s for position, 3 and 15 rad/s for attitude): 1 m steps settle in 2.2 s,
//!   0.2 rad steps in 1.5 s, no overshoot.
//! - Far from the setpoint the reaching law limits the approach speed to k/lambda
//!   (1.4 m/s, 1 rad/s): large steps are slow and safe rather than saturating.
//! - A constant disturbance acceleration d leaves an offset phi d / (k lambda) (no integrator,
//!   as in the paper); set phi = 0 for the literal sgn law (chatters with actuator lag).
//! - The `Literal` law drops the cross terms of (10)-(12) as the paper assumes; it is exact only
//!   at zero roll/pitch/yaw and falls back to `Rotated` near its singularity (|c_theta c_psi|,
//!   |s_phi s_theta s_psi + c_phi c_psi| or |c_phi c_theta| < 0.2).
//!
//! ```
//! use sitl::core::{Setpoint, SmcGains, Vehicle, VehicleParams};
//! let mut v = Vehicle::new_hovering(VehicleParams::default(), SmcGains::default(), [0.0, 0.0, -2.0], 0.0).unwrap();
//! let sp = Setpoint::hold([1.0, 0.0, -2.0], 0.0);
//! for _ in 0..3000 { v.step(1e-3, &sp); }
//! assert!((v.state().p_n[0] - 1.0).abs() < 0.02);
//! ```

pub mod actuators;
pub mod batch;
pub mod bench;
pub mod estimator;
pub mod fmath;
pub mod mixer;
pub mod model;
pub mod params;
pub mod sensors;
pub mod smc;
pub mod turbulence;
pub mod vehicle;
mod ziggurat;

pub use bench::BenchReport;
pub use estimator::{Estimator, EstimatorParams, EstimatorStatus, HgtRef, NavState};
pub use mixer::{allocate, effectiveness, Allocation, Mixer};
pub use params::{ParamError, SensorNoise, SmcGains, SmcLaw, VehicleParams, Wind};
pub use sensors::{BaroFault, PosSource, Profile, SensorParams, Sensors};
pub use smc::Setpoint;
pub use turbulence::{Dryden, Turbulence};
pub use vehicle::{ActuatorFaults, Vehicle, VehicleState};

/// The default physics step (1 kHz).
pub const DEFAULT_DT: f64 = 1e-3;
