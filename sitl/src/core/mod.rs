//! The pure vehicle core: parameters, rigid-body model and RK4, mixer/allocation, actuators,
//! the SMC inner loop and the stepped vehicle, plus a single-thread benchmark.
//!
//! Everything here takes `dt` as an argument, owns no clock or socket, and is bitwise
//! deterministic for the same inputs (except [`bench`], which times itself).
//!
//! ```
//! use sitl::core::{Setpoint, SmcGains, Vehicle, VehicleParams};
//! let mut v = Vehicle::new_hovering(VehicleParams::default(), SmcGains::default(), [0.0, 0.0, -2.0], 0.0).unwrap();
//! let sp = Setpoint::hold([1.0, 0.0, -2.0], 0.0);
//! for _ in 0..3000 { v.step(1e-3, &sp); }
//! assert!((v.state().p_n[0] - 1.0).abs() < 0.02);
//! ```

pub mod bench;
pub mod mixer;
pub mod model;
pub mod params;
pub mod smc;
pub mod vehicle;

pub use bench::BenchReport;
pub use mixer::{allocate, effectiveness, Allocation, Mixer};
pub use params::{ParamError, SmcGains, SmcLaw, VehicleParams, Wind};
pub use smc::Setpoint;
pub use vehicle::{Vehicle, VehicleState};

/// The default physics step (1 kHz).
pub const DEFAULT_DT: f64 = 1e-3;
