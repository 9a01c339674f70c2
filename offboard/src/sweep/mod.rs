//! `offboard sweep`: fly a scenario over a parameter grid, classify every run per phase from
//! its trajectories, bisect the stability boundary along beta and put it beside the analysis'
//! beta*. Pure parts: [`grid`] (parameters, grid product, writing a point into the scenario),
//! [`classify`](mod@classify) (converged / limit cycle / diverged / aborted), [`bisect`] (the bracket) and
//! [`report`] (sweep.json, sweep.csv, stability.svg). [`runtime`] runs the jobs (threads, one
//! port block per SITL fleet), prints `--emit-commands` and reads `--collect` folders.
//! docs/sweep.md describes the method and the outputs.

pub mod bisect;
pub mod classify;
pub mod grid;
pub mod report;
pub mod runtime;

pub use classify::{classify, Class, ClassifyOptions, PhaseClass};
pub use report::{RunRecord, SweepReport};
pub use runtime::{
    run_sweep, SweepError, SweepOptions, DEFAULT_BISECT_TOL, DEFAULT_GROWTH_TOL, DEFAULT_PORT_BASE,
};
