//! offboard: the tiltswarm swarm controller and the theory tools — the distributed "mixed"
//! negative-imaginary + strictly-passive formation protocol (paper eq. (19), corrected), NI /
//! passivity checks, characteristic loci and beta*, and the scenario runner.

pub mod analysis;
pub mod controller;
pub mod fleet;
pub mod graph;
pub mod ident;
pub mod linear;
pub mod lti;
pub mod monitor;
pub mod plant;
pub mod plausibility;
pub mod report;
pub mod runner;
pub mod scenario;
pub mod sweep;
