//! offboard: the tiltswarm swarm controller and the theory tools — the distributed "mixed"
//! negative-imaginary + strictly-passive formation protocol (paper eq. (19), corrected), NI /
//! passivity checks, characteristic loci and beta*, and the scenario runner.
//!
//! The modules are layers along the data flow (docs/architecture.md draws it): [`telemetry`]
//! (frames -> one vehicle's state) -> [`plant`] (the seam: outputs y, setpoints u) ->
//! [`control`] (law (19) -> a [`control::Setpoint`]) -> [`closed_loop`] (the loop over any
//! plant), with the pure models beside them ([`scenario`], [`graph`], [`linear`], [`lti`],
//! [`analysis`], [`ident`], [`report`], [`sweep`]'s grid and classification). Sockets, child
//! processes and the wall clock live only in [`runtime`]; [`present`] is what a person reads;
//! [`app`] holds the commands the `offboard` bin runs.

pub mod analysis;
pub mod app;
pub mod closed_loop;
pub mod control;
pub mod graph;
pub mod ident;
pub mod linear;
pub mod lti;
pub mod plant;
pub mod present;
pub mod report;
pub mod runtime;
pub mod scenario;
pub mod sweep;
pub mod telemetry;

pub use control::controller;
pub use present::monitor;
pub use runtime::fleet;
pub use telemetry::plausibility;

/// The run API under the path the bin, the examples and the tests use: the closed loop
/// ([`crate::closed_loop`]), [`run`](crate::runtime::run) (any plant), and the SITL and
/// per-agent runtimes.
pub mod runner {
    pub use crate::closed_loop::*;
    pub use crate::runtime::{agent, run, sitl};
}
