//! The closed loop: the control loop that steps the discrete controller against any
//! [`Plant`] (observe, supervise, (19), apply), and the exact continuous-time simulation of the
//! linear network. Produces a [`Trace`] for the report.
//!
//! Time is simulation time passed in; nothing here reads a clock. The SITL fleet (sockets,
//! child process, wall clock) lives in [`crate::runtime::sitl`]; docs/architecture.md shows
//! the layers.

pub mod delay;
pub mod faults;

pub use crate::plant::{AgentHealth, Plant, PlantError, CHANNELS, CHANNEL_NAMES};
pub use faults::{EventKind, GraphEvent, LostAgent, Supervisor};

use crate::linear::{ExactNetwork, Exogenous, LinearPlant};
use crate::scenario::{PlantKind, Scenario, Simulation};
use std::fmt;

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
    /// The plant failed.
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
    /// Scenario time (s).
    pub t: f64,
    /// Index of the phase it belongs to.
    pub phase: usize,
    /// Outputs y_i of every agent.
    pub y: Vec<[f64; CHANNELS]>,
    /// Setpoints u_i of every agent.
    pub u: Vec<[f64; CHANNELS]>,
    /// Agents still in the formation (false after an agent was lost); reports skip the others.
    pub alive: Vec<bool>,
    /// The simulator's truth per agent (HIL_STATE_QUATERNION, when the vehicles fly on an
    /// estimate); `y` is then what the vehicles report (their estimate).
    pub truth: Option<Vec<[f64; CHANNELS]>>,
}

/// The logged run.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// "exact" or "sampled" (linear) or "sitl".
    pub method: &'static str,
    /// Logged samples.
    pub samples: Vec<Sample>,
    /// Setpoint frames sent.
    pub setpoints_sent: u64,
    /// Telemetry frames received.
    pub telemetry_received: u64,
    /// Telemetry dropped before it reached the fleet's state, per agent (scenario index):
    /// implausible frames ([`crate::telemetry::plausibility`]) and signing refusals. Empty for a
    /// simulated plant.
    pub telemetry_drops: Vec<crate::telemetry::plausibility::TelemetryDrops>,
    /// Scenario time flown (s).
    pub sim_time_s: f64,
    /// Scenario time the run started at (0, or the --resume time).
    pub start_s: f64,
    /// Every tick up to duration_s was flown.
    pub completed: bool,
    /// Why the run stopped early or failed after the phases (landing), if it did.
    pub failure: Option<String>,
    /// Agents lost.
    pub lost: Vec<LostAgent>,
    /// Graph events.
    pub events: Vec<GraphEvent>,
}

impl Trace {
    /// The same run seen through the truth: every sample that has one, with `y` = the truth.
    /// `None` when no sample carries a truth (an ideal-profile or linear run).
    pub fn with_truth(&self) -> Option<Trace> {
        let samples: Vec<Sample> = self
            .samples
            .iter()
            .filter_map(|s| {
                s.truth.as_ref().map(|t| Sample {
                    y: t.clone(),
                    truth: None,
                    ..s.clone()
                })
            })
            .collect();
        if samples.is_empty() {
            return None;
        }
        Some(Trace {
            samples,
            ..self.clone()
        })
    }

    /// A trace of a complete run without faults.
    pub fn new(
        method: &'static str,
        samples: Vec<Sample>,
        setpoints_sent: u64,
        telemetry_received: u64,
        sim_time_s: f64,
    ) -> Trace {
        Trace {
            method,
            samples,
            setpoints_sent,
            telemetry_received,
            telemetry_drops: Vec::new(),
            sim_time_s,
            start_s: 0.0,
            completed: true,
            failure: None,
            lost: Vec::new(),
            events: Vec::new(),
        }
    }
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

/// The control loop's schedule, fixed before it runs: ticks k0..=ticks at rate_hz, every
/// `every`-th logged, `samples` reserved. The scenario's bounds (`scenario::bounds`) keep these
/// finite and `samples` within memory; the fuzz target `scenario` computes it for every
/// scenario that loads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunPlan {
    /// Last tick of the run.
    pub ticks: u64,
    /// First tick (a joining agent starts later).
    pub k0: u64,
    /// Every `every`-th tick is logged.
    pub every: u64,
    /// Samples reserved.
    pub samples: usize,
}

/// [`RunPlan`] of `scn` from scenario time `t0_s`.
pub fn plan(scn: &Scenario, t0_s: f64) -> RunPlan {
    let rate = scn.controller.rate_hz;
    let ticks = (scn.duration_s * rate).round() as u64;
    let k0 = ((t0_s * rate - 1e-9).ceil().max(0.0) as u64).min(ticks);
    let every = ((rate / scn.log_hz).round() as u64).max(1);
    // Reserved, not a limit: a bound keeps a hostile number from reserving terabytes.
    let samples = usize::try_from((ticks - k0) / every + 2)
        .unwrap_or(usize::MAX)
        .min(1 << 24);
    RunPlan {
        ticks,
        k0,
        every,
        samples,
    }
}

/// Run a scenario on its linear plant (exact or sampled); a SITL scenario runs through
/// [`crate::runtime::run`], which owns the sockets. `progress(t, duration)` is called now and
/// then.
///
/// # Errors
/// [`RunError::Model`] / [`RunError::Plant`].
pub fn run_linear(scn: &Scenario, progress: &mut dyn FnMut(f64, f64)) -> Result<Trace, RunError> {
    let model = scn.plant.model.as_ref();
    match (&scn.plant.kind, model) {
        (
            PlantKind::Linear {
                simulation: Simulation::Exact,
            },
            Some(_),
        ) => run_exact(scn, progress),
        (
            PlantKind::Linear {
                simulation: Simulation::Sampled,
            },
            Some(m),
        ) => {
            let mut plant = LinearPlant::new(m, &scn.spawn, 1.0 / scn.controller.rate_hz)
                .map_err(|e| RunError::Model(e.to_string()))?;
            Ok(run_with_plant(scn, &mut plant, "sampled", 0.0, progress))
        }
        (PlantKind::Linear { .. }, None) => {
            Err(RunError::Model("linear plant without channels".into()))
        }
        (PlantKind::Sitl(_), _) => Err(RunError::Model(
            "plant = \"sitl\" needs the runtime (offboard::runtime::run)".into(),
        )),
    }
}

/// The control loop against any plant: observe, fault supervision ([`Supervisor`]), (19) for
/// every active agent (or the hold setpoints once the graph broke), apply, at rate_hz, from
/// scenario time `t0_s` (0, or where a resumed run continues) to duration_s.
/// Logs every round(rate_hz / log_hz)-th tick.
///
/// A plant error (e.g. the fleet link died) ends the loop early: the trace gathered so far is
/// returned with `completed = false` and the error in `failure`.
pub fn run_with_plant(
    scn: &Scenario,
    plant: &mut dyn Plant,
    method: &'static str,
    t0_s: f64,
    progress: &mut dyn FnMut(f64, f64),
) -> Trace {
    run_with_plant_for(scn, plant, method, t0_s, None, progress)
}

/// [`run_with_plant`], optionally for one agent only (`only = Some(i)`, the per-agent
/// deployment): the same loop, supervisor and (19), but only agent i's controller is stepped
/// and its setpoint counted; the plant fills in y_j for i's neighbours (the other outputs are
/// never read by agent i's (19)) and sends only u_i.
pub fn run_with_plant_for(
    scn: &Scenario,
    plant: &mut dyn Plant,
    method: &'static str,
    t0_s: f64,
    only: Option<usize>,
    progress: &mut dyn FnMut(f64, f64),
) -> Trace {
    let n = scn.agents();
    let stepped = if only.is_some() { 1 } else { n as u64 };
    let rate = scn.controller.rate_hz;
    let RunPlan {
        ticks,
        k0,
        every,
        samples: capacity,
    } = plan(scn, t0_s);
    let mut ctrl = scn.discrete_controller.clone();
    ctrl.reset();
    let mut sup = Supervisor::new(n, &scn.faults);
    let mut y = vec![[0.0; CHANNELS]; n];
    let mut u = vec![[0.0; CHANNELS]; n];
    let mut health = vec![AgentHealth::FRESH; n];
    let mut samples = Vec::with_capacity(capacity);
    let (mut sent, mut received) = (0u64, 0u64);
    let mut failure = None;
    let mut last_t = t0_s;
    for k in k0..=ticks {
        let t = k as f64 / rate;
        if let Err(e) = plant.observe(t, &mut y) {
            failure = Some(e.to_string());
            break;
        }
        received += n as u64;
        for (i, h) in health.iter_mut().enumerate() {
            *h = plant.health(i);
        }
        for d in sup.update(t, &mut y, &health, &scn.graph) {
            ctrl.remove_agent(d);
            plant.release(d);
        }
        // A tick belongs to the phase that has started (tolerance for t = k / rate rounding).
        let phase = scn.phase_at(t + 1e-9 / rate);
        let p = &scn.phases[phase];
        match sup.hold() {
            Some(hold) => u.copy_from_slice(hold),
            None => {
                let r = p.reference_at(t);
                let mut active = sup.active();
                if let Some(me) = only {
                    active
                        .iter_mut()
                        .enumerate()
                        .for_each(|(i, a)| *a &= i == me);
                }
                ctrl.step_active(&y, &p.offsets, &r, &active, &mut u);
            }
        }
        if let Err(e) = plant.apply(t, &u) {
            failure = Some(e.to_string());
            break;
        }
        sent += stepped;
        last_t = t;
        if (k - k0).is_multiple_of(every) || k == ticks {
            samples.push(Sample {
                t,
                phase,
                y: y.clone(),
                u: u.clone(),
                alive: sup.alive().to_vec(),
                truth: plant.truth(),
            });
        }
        if (k - k0).is_multiple_of(every * 50) {
            progress(t, scn.duration_s);
        }
    }
    progress(last_t, scn.duration_s);
    Trace {
        method,
        samples,
        setpoints_sent: sent,
        telemetry_received: received,
        telemetry_drops: Vec::new(),
        sim_time_s: last_t - t0_s,
        start_s: t0_s,
        completed: failure.is_none(),
        failure,
        lost: sup.lost().to_vec(),
        events: sup.events().to_vec(),
    }
}

/// The continuous closed loop propagated exactly by the matrix exponential, logged at log_hz.
/// Each phase is logged from its start to its end inclusive, so the end-of-phase state appears
/// under the old phase and the start of the next under the new one (same t).
fn run_exact(scn: &Scenario, progress: &mut dyn FnMut(f64, f64)) -> Result<Trace, RunError> {
    let model = scn
        .plant
        .model
        .as_ref()
        .ok_or_else(|| RunError::Model("no plant model".into()))?;
    let c = &scn.controller;
    let mut net = ExactNetwork::new(
        &scn.graph,
        model,
        &c.channels,
        c.beta,
        c.feedforward,
        &scn.spawn,
    )
    .map_err(|e| RunError::Model(e.to_string()))?;
    let n = scn.agents();
    let dt = 1.0 / scn.log_hz;
    let mut y = vec![[0.0; CHANNELS]; n];
    let mut u = vec![[0.0; CHANNELS]; n];
    let mut samples = Vec::new();
    for (k, p) in scn.phases.iter().enumerate() {
        net.set_exogenous(&Exogenous {
            r: p.reference,
            v: p.velocity,
            h: p.offsets.clone(),
        });
        let span = p.end_s - p.start_s;
        let steps = (span / dt).floor() as u64;
        let mut t = p.start_s;
        net.outputs(&mut y, &mut u);
        samples.push(Sample {
            t,
            phase: k,
            y: y.clone(),
            u: u.clone(),
            alive: vec![true; n],
            truth: None,
        });
        for s in 1..=steps {
            net.advance(dt);
            t = p.start_s + s as f64 * dt;
            net.outputs(&mut y, &mut u);
            samples.push(Sample {
                t,
                phase: k,
                y: y.clone(),
                u: u.clone(),
                alive: vec![true; n],
                truth: None,
            });
            if s % 50 == 0 {
                progress(t, scn.duration_s);
            }
        }
        let rest = p.end_s - t;
        if rest > 1e-9 * dt {
            net.advance(rest);
            net.outputs(&mut y, &mut u);
            samples.push(Sample {
                t: p.end_s,
                phase: k,
                y: y.clone(),
                u: u.clone(),
                alive: vec![true; n],
                truth: None,
            });
        }
    }
    progress(scn.duration_s, scn.duration_s);
    Ok(Trace::new("exact", samples, 0, 0, scn.duration_s))
}
