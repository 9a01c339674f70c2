//! sitl: the tiltswarm vehicle — a multi-tilt tricopter (three tilting rotors, six actuators,
//! fully actuated) with the paper's nonlinear model and sliding-mode inner loop, wrapped in a
//! PX4-like MAVLink autopilot.
//!
//! - [`core`]: the pure vehicle (parameters, rigid-body dynamics, RK4, allocation, actuators, SMC).
//! - [`autopilot`]: the pure flight-mode state machine, parameters and telemetry decisions.
//! - [`runtime`]: sockets, clocks and speed-up (the only part that does I/O).

pub mod autopilot;
pub mod core;
pub mod runtime;
