//! The scenario runner: the [`Plant`] seam (linear plant now, SITL fleet link later), the
//! control loop that steps the discrete controller against a plant, and the exact
//! continuous-time simulation of the linear network. Produces a [`Trace`] for the report.
//!
//! Time is simulation time passed in; nothing here reads a clock. The SITL fleet (sockets,
//! child process, wall clock) lives in the runtime module [`sitl`].

pub mod sitl;

use crate::linear::{Exogenous, ExactNetwork, LinearPlant};
use crate::scenario::{PlantKind, Scenario, Simulation};
use std::fmt;

/// Channels per agent: x, y, z (NED, m), roll, pitch, yaw (rad).
pub const CHANNELS: usize = 6;

/// A per-plant failure while running.
#[derive(Debug, Clone, PartialEq)]
pub enum PlantError {
    /// The plant was asked for an instant it cannot produce.
    Timing(String),
    /// A vehicle stopped answering (SITL).
    Lost { agent: usize, reason: String },
}

impl fmt::Display for PlantError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlantError::Timing(s) => write!(f, "plant timing: {s}"),
            PlantError::Lost { agent, reason } => write!(f, "agent {} lost: {reason}", agent + 1),
        }
    }
}

impl std::error::Error for PlantError {}

/// What the controller talks to: outputs y_i = [x, y, z, roll, pitch, yaw] of every agent,
/// setpoints u_i = [x_d, y_d, z_d, phi_d, theta_d, psi_d] for every agent.
pub trait Plant {
    fn agents(&self) -> usize;
    /// Outputs of every agent at time t (s). A simulated plant advances to t holding the last
    /// setpoints; a real fleet returns the latest telemetry.
    ///
    /// # Errors
    /// [`PlantError`] when t cannot be served or a vehicle is lost.
    fn observe(&mut self, t: f64, y: &mut [[f64; CHANNELS]]) -> Result<(), PlantError>;
    /// Send setpoints, held until the next call.
    ///
    /// # Errors
    /// [`PlantError`] when a vehicle is lost.
    fn apply(&mut self, t: f64, u: &[[f64; CHANNELS]]) -> Result<(), PlantError>;
}

/// Why a run could not be carried out (as opposed to a run that failed its checks).
#[derive(Debug, Clone, PartialEq)]
pub enum RunError {
    /// The model could not be built (bad transfer function, step).
    Model(String),
    /// The run could not start: missing `sitl` executable, bad --connect address, ports in
    /// use (the caller's input or environment; exit code 2).
    Setup(String),
    /// The fleet failed while flying (a vehicle refused a command, timed out, was lost).
    Fleet(String),
    Plant(PlantError),
}

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RunError::Model(s) => write!(f, "model: {s}"),
            RunError::Setup(s) => write!(f, "cannot start: {s}"),
            RunError::Fleet(s) => write!(f, "fleet: {s}"),
            RunError::Plant(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for RunError {}

impl From<PlantError> for RunError {
    fn from(e: PlantError) -> Self {
        RunError::Plant(e)
    }
}

/// One logged instant: outputs and setpoints of every agent, with the phase it belongs to.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub t: f64,
    pub phase: usize,
    pub y: Vec<[f64; CHANNELS]>,
    pub u: Vec<[f64; CHANNELS]>,
}

/// The logged run.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// "exact" or "sampled" (linear) or "sitl".
    pub method: &'static str,
    pub samples: Vec<Sample>,
    pub setpoints_sent: u64,
    pub telemetry_received: u64,
    pub sim_time_s: f64,
}

impl Trace {
    /// Position target r(t) + h_i of agent i at sample s.
    pub fn target(scn: &Scenario, s: &Sample, i: usize) -> [f64; CHANNELS] {
        let p = &scn.phases[s.phase];
        let r = p.reference_at(s.t);
        let mut d = [0.0; CHANNELS];
        for c in 0..CHANNELS {
            d[c] = r[c] + p.offsets[i][c];
        }
        d
    }
}

/// Run a scenario with its own plant (`opts` only matter for `plant = "sitl"`).
/// `progress(t, duration)` is called now and then.
///
/// # Errors
/// [`RunError::Model`] / [`RunError::Plant`] for the linear plant; for SITL also
/// [`RunError::Setup`] and [`RunError::Fleet`].
pub fn run(scn: &Scenario, opts: &sitl::SitlOptions, progress: &mut dyn FnMut(f64, f64)) -> Result<Trace, RunError> {
    let model = scn.plant.model.as_ref();
    match (&scn.plant.kind, model) {
        (PlantKind::Linear { simulation: Simulation::Exact }, Some(_)) => run_exact(scn, progress),
        (PlantKind::Linear { simulation: Simulation::Sampled }, Some(m)) => {
            let mut plant = LinearPlant::new(m, &scn.spawn, 1.0 / scn.controller.rate_hz)
                .map_err(|e| RunError::Model(e.to_string()))?;
            run_with_plant(scn, &mut plant, "sampled", progress)
        }
        (PlantKind::Linear { .. }, None) => Err(RunError::Model("linear plant without channels".into())),
        (PlantKind::Sitl(spec), _) => sitl::run_sitl(scn, spec, opts, progress),
    }
}

/// The control loop against any plant: observe, (19) for every agent, apply, at rate_hz.
/// Logs every round(rate_hz / log_hz)-th tick.
///
/// # Errors
/// [`RunError::Plant`] from the plant.
pub fn run_with_plant(
    scn: &Scenario,
    plant: &mut dyn Plant,
    method: &'static str,
    progress: &mut dyn FnMut(f64, f64),
) -> Result<Trace, RunError> {
    let n = scn.agents();
    let rate = scn.controller.rate_hz;
    let ticks = (scn.duration_s * rate).round() as u64;
    let every = ((rate / scn.log_hz).round() as u64).max(1);
    let mut ctrl = scn.discrete_controller.clone();
    ctrl.reset();
    let mut y = vec![[0.0; CHANNELS]; n];
    let mut u = vec![[0.0; CHANNELS]; n];
    let mut samples = Vec::with_capacity((ticks / every + 2) as usize);
    let (mut sent, mut received) = (0u64, 0u64);
    for k in 0..=ticks {
        let t = k as f64 / rate;
        plant.observe(t, &mut y)?;
        received += n as u64;
        // A tick belongs to the phase that has started (tolerance for t = k / rate rounding).
        let phase = scn.phase_at(t + 1e-9 / rate);
        let p = &scn.phases[phase];
        let r = p.reference_at(t);
        ctrl.step(&y, &p.offsets, &r, &mut u);
        plant.apply(t, &u)?;
        sent += n as u64;
        if k % every == 0 || k == ticks {
            samples.push(Sample { t, phase, y: y.clone(), u: u.clone() });
        }
        if k % (every * 50) == 0 {
            progress(t, scn.duration_s);
        }
    }
    progress(scn.duration_s, scn.duration_s);
    Ok(Trace { method, samples, setpoints_sent: sent, telemetry_received: received, sim_time_s: scn.duration_s })
}

/// The continuous closed loop propagated exactly by the matrix exponential, logged at log_hz.
/// Each phase is logged from its start to its end inclusive, so the end-of-phase state appears
/// under the old phase and the start of the next under the new one (same t).
fn run_exact(scn: &Scenario, progress: &mut dyn FnMut(f64, f64)) -> Result<Trace, RunError> {
    let model = scn.plant.model.as_ref().ok_or_else(|| RunError::Model("no plant model".into()))?;
    let c = &scn.controller;
    let mut net = ExactNetwork::new(&scn.graph, model, &c.channels, c.beta, c.feedforward, &scn.spawn)
        .map_err(|e| RunError::Model(e.to_string()))?;
    let n = scn.agents();
    let dt = 1.0 / scn.log_hz;
    let mut y = vec![[0.0; CHANNELS]; n];
    let mut u = vec![[0.0; CHANNELS]; n];
    let mut samples = Vec::new();
    for (k, p) in scn.phases.iter().enumerate() {
        net.set_exogenous(&Exogenous { r: p.reference, v: p.velocity, h: p.offsets.clone() });
        let span = p.end_s - p.start_s;
        let steps = (span / dt).floor() as u64;
        let mut t = p.start_s;
        net.outputs(&mut y, &mut u);
        samples.push(Sample { t, phase: k, y: y.clone(), u: u.clone() });
        for s in 1..=steps {
            net.advance(dt);
            t = p.start_s + s as f64 * dt;
            net.outputs(&mut y, &mut u);
            samples.push(Sample { t, phase: k, y: y.clone(), u: u.clone() });
            if s % 50 == 0 {
                progress(t, scn.duration_s);
            }
        }
        let rest = p.end_s - t;
        if rest > 1e-9 * dt {
            net.advance(rest);
            net.outputs(&mut y, &mut u);
            samples.push(Sample { t: p.end_s, phase: k, y: y.clone(), u: u.clone() });
        }
    }
    progress(scn.duration_s, scn.duration_s);
    Ok(Trace { method: "exact", samples, setpoints_sent: 0, telemetry_received: 0, sim_time_s: scn.duration_s })
}
