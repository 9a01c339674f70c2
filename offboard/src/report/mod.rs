//! Run reports: the per-phase figures (settling, final and steady-state errors, separation),
//! `summary.json`, `telemetry.csv`, `trajectories.svg` (the paper's Fig. 5), `errors.svg` and
//! the summary table printed at the end of `offboard run`.
//!
//! Computing ([`summarise`], [`steady_state_errors`]) is separate from writing and plotting.
//! An agent process of the per-agent deployment writes the same kind of file, typed as
//! [`agent::AgentSummary`].

pub mod agent;

use crate::closed_loop::{Sample, Trace, CHANNELS};
use crate::scenario::{PlantKind, Scenario, Simulation};
use nalgebra::{DMatrix, DVector};
use plotters::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

/// The 2 % band of the settling time (of each channel's largest initial error in the phase).
pub const SETTLING_BAND: f64 = 0.02;

/// Per-channel settling times (s after the phase start), worst agent.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelSettling {
    /// x (None: did not settle).
    pub x: Option<f64>,
    /// y (None: did not settle).
    pub y: Option<f64>,
    /// z (None: did not settle).
    pub z: Option<f64>,
}

/// Figures of one phase.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PhaseSummary {
    /// Phase name.
    pub name: String,
    /// Start (s of scenario time).
    pub start_s: f64,
    /// End (s).
    pub end_s: f64,
    /// Worst over agents and x, y, z of the time after which |target - y| stays within the band
    /// max(2 % of the channel's largest error over the fleet at the phase start,
    /// checks.settling_floor_m); None if some channel is still outside at the phase end.
    pub settling_time_s: Option<f64>,
    /// Settling time per channel, worst agent.
    pub settling_by_channel_s: ChannelSettling,
    /// RMS and max over agents and samples of |p_i - (r + h_i)| in the last second of the phase.
    pub final_rms_error_m: f64,
    /// Largest position error over the last second of the phase (m).
    pub final_max_error_m: f64,
    /// max_i |p_i - (r + h_i)| at the end of the phase (the paper's e(10-)).
    pub end_error_max_m: f64,
    /// Closed-form steady-state position error max_i |E_ss,i| of the corrected law
    /// (NI_THEORY §4): E_ss = (I + beta Sigma_c(0) Sigma(0) K)^-1 (1 r + h) per channel
    /// (without feed-forward). None for a moving reference or without a plant model.
    pub steady_state_error_m: Option<f64>,
    /// The phase ended before a resumed run's start time: not flown, not checked.
    pub skipped: bool,
    /// The same two figures from the simulator's truth (vehicles flying on an estimate: the
    /// figures above are then what the vehicles report); absent without a truth stream.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_rms_error_true_m: Option<f64>,
    /// The same from the simulator's truth, when the vehicles stream it (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_max_error_true_m: Option<f64>,
}

/// An agent the run lost (summary.json `lost_agents[]`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LostAgentSummary {
    /// 1-based scenario index (equal to the sysid only up to 254: sitl gives vehicle i sysid (i mod 254) + 1).
    pub agent: usize,
    /// Last heard from, scenario s.
    pub t_lost_s: f64,
    /// Dropped from the graph, scenario s.
    pub t_dropped_s: f64,
    /// Why it was lost.
    pub reason: String,
}

/// One entry of summary.json `graph_events[]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GraphEventSummary {
    /// When (s of scenario time).
    pub t_s: f64,
    /// stale, recovered, dropped, property1_holds, graph_broken.
    pub kind: String,
    /// 1-based agents concerned.
    pub agents: Vec<usize>,
    /// What happened, in words.
    pub detail: String,
}

/// What `summary.json` holds (DESIGN.md §5).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Scenario file.
    pub file: String,
    /// Plant kind ("linear" or "sitl").
    pub plant: String,
    /// How the plant was simulated: "exact" or "sampled" (linear), "sitl".
    pub simulation: String,
    /// Number of agents.
    pub agents: usize,
    /// The run's seed.
    pub seed: u64,
    /// Network gain β.
    pub beta: f64,
    /// From `analysis::analyze` on the scenario's plant model; None without a model or without
    /// a finite gain margin.
    pub beta_star: Option<f64>,
    /// Eigenvalues of K = L + P_G, ascending.
    pub k_eigenvalues: Vec<f64>,
    /// Per-phase figures.
    pub phases: Vec<PhaseSummary>,
    /// Smallest distance between two agents over the run (m).
    pub min_separation_m: f64,
    /// Setpoint frames sent.
    pub setpoints_sent: u64,
    /// Telemetry frames received.
    pub telemetry_received: u64,
    /// Telemetry frames dropped before they reached any state (implausible or refused by
    /// signing; `crate::telemetry::plausibility`), in total, per reason and per agent (scenario order).
    pub telemetry_dropped: u64,
    /// Telemetry frames dropped as implausible, by reason.
    pub telemetry_dropped_by_reason: crate::telemetry::plausibility::TelemetryDrops,
    /// Telemetry frames dropped as implausible, per agent.
    pub telemetry_dropped_by_agent: Vec<u64>,
    /// Scenario time flown (s).
    pub sim_time_s: f64,
    /// Wall time of the run (s).
    pub wall_time_s: f64,
    /// Scenario time the run started at (> 0 for a resumed run).
    pub start_s: f64,
    /// Every phase was flown to duration_s (false: the results gathered until the failure).
    pub completed: bool,
    /// Why the run stopped early, if it did.
    pub failure: Option<String>,
    /// Agents the run lost.
    pub lost_agents: Vec<LostAgentSummary>,
    /// What happened to the graph.
    pub graph_events: Vec<GraphEventSummary>,
    /// Every check of the scenario passed.
    pub checks_passed: bool,
    /// The checks that failed, in words.
    pub check_failures: Vec<String>,
}

fn pos_err(a: &[f64; CHANNELS], b: &[f64; CHANNELS]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Position error |p_i - (r + h_i)| of every agent at a sample.
pub fn errors_at(scn: &Scenario, s: &Sample) -> Vec<f64> {
    (0..s.y.len())
        .map(|i| pos_err(&s.y[i], &Trace::target(scn, s, i)))
        .collect()
}

/// The same for the agents still in the formation at that sample (lost agents excluded).
fn alive_errors_at(scn: &Scenario, s: &Sample) -> Vec<f64> {
    (0..s.y.len())
        .filter(|&i| s.alive.get(i).copied().unwrap_or(true))
        .map(|i| pos_err(&s.y[i], &Trace::target(scn, s, i)))
        .collect()
}

/// Steady-state error vectors e_i = r + h_i - y_i of every agent for a phase held forever, in
/// closed form from the DC gains: per channel, (I + beta n(0) g(0) K) y = beta n(0) g(0)
/// (K h + P 1 r) (+ g(0)(1 r + h) with feed-forward). Equals NI_THEORY §4's
/// E_ss = (I + beta Sigma_c(0) Sigma(0) K)^-1 (1 r + h) without feed-forward. None for a moving
/// reference, without a plant model, or for a singular system.
pub fn steady_state_errors(scn: &Scenario, phase: usize) -> Option<Vec<[f64; CHANNELS]>> {
    let p = &scn.phases[phase];
    let model = scn.plant.model.as_ref()?;
    if p.velocity.iter().any(|&v| v != 0.0) {
        return None;
    }
    let n = scn.agents();
    let k = &scn.k_matrix;
    let pin = scn.graph.pinning();
    let beta = scn.controller.beta;
    let mut e = vec![[0.0; CHANNELS]; n];
    for c in 0..CHANNELS {
        let g = model[c].dc_gain();
        let nc = scn.controller.channels[c].dc_gain();
        let gain = beta * nc * g;
        if !gain.is_finite() {
            return None;
        }
        let m = DMatrix::<f64>::identity(n, n) + k * gain;
        let h = DVector::from_fn(n, |i, _| p.offsets[i][c]);
        let r1 = DVector::from_fn(n, |i, _| pin[i] * p.reference[c]);
        let mut rhs = (k * &h + r1) * gain;
        if scn.controller.feedforward {
            rhs += DVector::from_fn(n, |i, _| g * (p.reference[c] + p.offsets[i][c]));
        }
        let y = m.lu().solve(&rhs)?;
        for i in 0..n {
            e[i][c] = p.reference[c] + p.offsets[i][c] - y[i];
        }
    }
    Some(e)
}

/// Time (s after the phase start) after which |e| stays within `band`; None if the last
/// sample is still outside.
/// A NaN error counts as outside (it compares false with everything, so `e.abs() > band`
/// would call it settled).
fn settling(samples: &[(f64, f64)], start: f64, band: f64) -> Option<f64> {
    match samples.iter().rposition(|&(_, e)| {
        !matches!(
            e.abs().partial_cmp(&band),
            Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
        )
    }) {
        None => Some(0.0),
        Some(k) if k + 1 == samples.len() => None,
        Some(k) => Some(samples[k + 1].0 - start),
    }
}

/// The largest error, NaN when there is none (an empty window: every agent lost, or no sample
/// in the last second) or when any is NaN: `fold(0.0, f64::max)` would report 0 for the first
/// and skip NaNs, so a check on it could not fail. summary.json writes NaN as `null`.
fn max_or_nan(errors: &[f64]) -> f64 {
    if errors.is_empty() || errors.iter().any(|e| e.is_nan()) {
        return f64::NAN;
    }
    errors.iter().copied().fold(f64::NEG_INFINITY, f64::max)
}

fn phase_summary(scn: &Scenario, trace: &Trace, k: usize) -> PhaseSummary {
    let p = &scn.phases[k];
    let samples: Vec<&Sample> = trace.samples.iter().filter(|s| s.phase == k).collect();
    let n = scn.agents();
    let mut by_channel = [Some(0.0f64); 3];
    for (c, slot) in by_channel.iter_mut().enumerate() {
        let series: Vec<Vec<(f64, f64)>> = (0..n)
            .map(|i| {
                samples
                    .iter()
                    .filter(|s| s.alive.get(i).copied().unwrap_or(true))
                    .map(|s| (s.t, Trace::target(scn, s, i)[c] - s.y[i][c]))
                    .collect()
            })
            .collect();
        // One band per channel for the whole fleet: 2 % of the largest initial error of that
        // channel (an agent whose own target barely moves still has to follow its neighbours).
        if series.iter().all(Vec::is_empty) {
            // No agent of the formation left in this phase: nothing settled.
            *slot = None;
            continue;
        }
        let e0 = series
            .iter()
            .filter_map(|v| v.first())
            .map(|p| p.1.abs())
            .fold(0.0, f64::max);
        let band = (SETTLING_BAND * e0).max(scn.checks.settling_floor_m);
        if e0.is_nan() {
            *slot = None;
            continue;
        }
        if band <= 0.0 {
            continue; // no floor and this channel does not move in this phase
        }
        for v in &series {
            let t = settling(v, p.start_s, band);
            *slot = match (*slot, t) {
                (Some(a), Some(b)) => Some(a.max(b)),
                _ => None,
            };
        }
    }
    let settling_time_s = by_channel
        .iter()
        .try_fold(0.0f64, |acc, t| t.map(|t| acc.max(t)));
    let window: Vec<f64> = samples
        .iter()
        .filter(|s| s.t >= p.end_s - 1.0 - 1e-9)
        .flat_map(|s| alive_errors_at(scn, s))
        .collect();
    let rms = if window.is_empty() {
        f64::NAN
    } else {
        (window.iter().map(|e| e * e).sum::<f64>() / window.len() as f64).sqrt()
    };
    let max = max_or_nan(&window);
    let end = samples
        .last()
        .map_or(f64::NAN, |s| max_or_nan(&alive_errors_at(scn, s)));
    let ess = steady_state_errors(scn, k).map(|e| {
        e.iter()
            .map(|ei| (ei[0] * ei[0] + ei[1] * ei[1] + ei[2] * ei[2]).sqrt())
            .fold(0.0, f64::max)
    });
    PhaseSummary {
        name: p.name.clone(),
        start_s: p.start_s,
        end_s: p.end_s,
        settling_time_s,
        settling_by_channel_s: ChannelSettling {
            x: by_channel[0],
            y: by_channel[1],
            z: by_channel[2],
        },
        final_rms_error_m: rms,
        final_max_error_m: max,
        end_error_max_m: end,
        steady_state_error_m: ess,
        skipped: p.end_s <= trace.start_s + 1e-9,
        final_rms_error_true_m: None,
        final_max_error_true_m: None,
    }
}

/// Smallest distance between two agents over the whole run (0 when they start stacked).
pub fn min_separation(trace: &Trace) -> f64 {
    let mut best = f64::INFINITY;
    for s in &trace.samples {
        let alive = |i: usize| s.alive.get(i).copied().unwrap_or(true);
        for i in (0..s.y.len()).filter(|&i| alive(i)) {
            for j in (i + 1..s.y.len()).filter(|&j| alive(j)) {
                best = best.min(pos_err(&s.y[i], &s.y[j]));
            }
        }
    }
    best
}

/// summary.json `lost_agents[]` of a trace (1-based agents).
pub fn lost_agent_summaries(trace: &Trace) -> Vec<LostAgentSummary> {
    trace
        .lost
        .iter()
        .map(|l| LostAgentSummary {
            agent: l.agent + 1,
            t_lost_s: l.t_lost_s,
            t_dropped_s: l.t_dropped_s,
            reason: l.reason.clone(),
        })
        .collect()
}

/// summary.json `graph_events[]` of a trace (1-based agents).
pub fn graph_event_summaries(trace: &Trace) -> Vec<GraphEventSummary> {
    trace
        .events
        .iter()
        .map(|e| GraphEventSummary {
            t_s: e.t_s,
            kind: e.kind.name().to_string(),
            agents: e.agents.iter().map(|a| a + 1).collect(),
            detail: e.detail.clone(),
        })
        .collect()
}

/// Every figure of the run, and the run's own checks: each phase settles, its final max error
/// is within `checks.final_max_error_m`, and agents keep `checks.min_separation_m` apart.
pub fn summarise(
    scn: &Scenario,
    trace: &Trace,
    beta_star: Option<f64>,
    wall_time_s: f64,
) -> Summary {
    let mut phases: Vec<PhaseSummary> = (0..scn.phases.len())
        .map(|k| phase_summary(scn, trace, k))
        .collect();
    if let Some(truth) = trace.with_truth() {
        for (k, p) in phases.iter_mut().enumerate() {
            let t = phase_summary(scn, &truth, k);
            p.final_rms_error_true_m = Some(t.final_rms_error_m);
            p.final_max_error_true_m = Some(t.final_max_error_m);
        }
    }
    let min_sep = min_separation(trace);
    let mut failures = Vec::new();
    if let Some(f) = &trace.failure {
        failures.push(format!("run failed: {f}"));
    }
    if !trace.completed {
        failures.push(format!(
            "not completed: stopped at t = {:.2} s of {} s",
            trace.start_s + trace.sim_time_s,
            scn.duration_s
        ));
    }
    for l in &trace.lost {
        failures.push(format!(
            "agent {} lost at t = {:.2} s (dropped at {:.2} s): {}",
            l.agent + 1,
            l.t_lost_s,
            l.t_dropped_s,
            l.reason
        ));
    }
    for e in trace
        .events
        .iter()
        .filter(|e| e.kind == crate::closed_loop::EventKind::GraphBroken)
    {
        failures.push(format!("graph broken at t = {:.2} s: {}", e.t_s, e.detail));
    }
    for p in phases.iter().filter(|p| !p.skipped) {
        if p.settling_time_s.is_none() {
            failures.push(format!(
                "{}: not settled within 2 % by {} s",
                p.name, p.end_s
            ));
        }
        // NaN (no agent left, no sample in the last second, or a NaN error) fails too.
        if p.final_max_error_m.is_nan() {
            failures.push(format!(
                "{}: no final error (no agent in the formation, or a non-finite error, in the phase's last second)",
                p.name
            ));
        } else if p.final_max_error_m > scn.checks.final_max_error_m {
            failures.push(format!(
                "{}: final max error {:.3e} m exceeds checks.final_max_error_m = {} m",
                p.name, p.final_max_error_m, scn.checks.final_max_error_m
            ));
        }
    }
    if let Some(limit) = scn.checks.min_separation_m {
        if min_sep < limit {
            failures.push(format!(
                "min separation {min_sep:.3} m below checks.min_separation_m = {limit} m"
            ));
        }
    }
    let simulation = match scn.plant.kind {
        PlantKind::Linear {
            simulation: Simulation::Exact,
        } => "exact",
        PlantKind::Linear {
            simulation: Simulation::Sampled,
        } => "sampled",
        PlantKind::Sitl(_) => "sitl",
    };
    Summary {
        scenario: scn.name.clone(),
        file: scn.file.display().to_string(),
        plant: scn.plant.kind_name().to_string(),
        simulation: simulation.to_string(),
        agents: scn.agents(),
        seed: scn.seed,
        beta: scn.controller.beta,
        beta_star,
        k_eigenvalues: scn.graph.k_eigenvalues(),
        phases,
        min_separation_m: min_sep,
        setpoints_sent: trace.setpoints_sent,
        telemetry_received: trace.telemetry_received,
        telemetry_dropped: trace
            .telemetry_drops
            .iter()
            .map(crate::telemetry::plausibility::TelemetryDrops::total)
            .sum(),
        telemetry_dropped_by_reason: trace.telemetry_drops.iter().fold(
            Default::default(),
            |mut a, d| {
                a.add(d);
                a
            },
        ),
        telemetry_dropped_by_agent: trace
            .telemetry_drops
            .iter()
            .map(crate::telemetry::plausibility::TelemetryDrops::total)
            .collect(),
        sim_time_s: trace.sim_time_s,
        wall_time_s,
        start_s: trace.start_s,
        completed: trace.completed,
        failure: trace.failure.clone(),
        lost_agents: lost_agent_summaries(trace),
        graph_events: graph_event_summaries(trace),
        checks_passed: failures.is_empty(),
        check_failures: failures,
    }
}

fn opt(v: Option<f64>, prec: usize) -> String {
    v.map_or_else(|| "-".to_string(), |x| format!("{x:.prec$}"))
}

/// The table printed at the end of a run.
pub fn render_summary(s: &Summary) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "scenario {}  plant {} ({})  agents {}  beta {}  beta* {}",
        s.scenario,
        s.plant,
        s.simulation,
        s.agents,
        s.beta,
        opt(s.beta_star, 2)
    );
    let _ = writeln!(
        out,
        "{:<10} {:>7} {:>7} {:>9} {:>20} {:>11} {:>11} {:>11} {:>11}",
        "phase",
        "start_s",
        "end_s",
        "settle_s",
        "settle x/y/z s",
        "rms_err_m",
        "max_err_m",
        "end_err_m",
        "e_ss_m"
    );
    for p in &s.phases {
        if p.skipped {
            let _ = writeln!(
                out,
                "{:<10} {:>7.2} {:>7.2}   (before the resume time: not flown)",
                p.name, p.start_s, p.end_s
            );
            continue;
        }
        let c = &p.settling_by_channel_s;
        let _ = writeln!(
            out,
            "{:<10} {:>7.2} {:>7.2} {:>9} {:>20} {:>11.3e} {:>11.3e} {:>11.3e} {:>11}",
            p.name,
            p.start_s,
            p.end_s,
            opt(p.settling_time_s, 2),
            format!("{}/{}/{}", opt(c.x, 2), opt(c.y, 2), opt(c.z, 2)),
            p.final_rms_error_m,
            p.final_max_error_m,
            p.end_error_max_m,
            p.steady_state_error_m
                .map_or("-".into(), |e| format!("{e:.3e}")),
        );
        if let (Some(r), Some(m)) = (p.final_rms_error_true_m, p.final_max_error_true_m) {
            let _ = writeln!(
                out,
                "{:<10} {:>50} {:>11.3e} {:>11.3e}   (truth: HIL_STATE_QUATERNION)",
                "", "true error", r, m
            );
        }
    }
    let _ = writeln!(
        out,
        "min separation {:.3} m  setpoints sent {}  telemetry received {}  sim {:.1} s  wall {:.2} s",
        s.min_separation_m, s.setpoints_sent, s.telemetry_received, s.sim_time_s, s.wall_time_s
    );
    if s.telemetry_dropped > 0 {
        let r = &s.telemetry_dropped_by_reason;
        let _ = writeln!(
            out,
            "telemetry dropped {} (non-finite {}, beyond fence {}, jumps {}, signing {})",
            s.telemetry_dropped, r.non_finite, r.beyond_fence, r.jump, r.signing
        );
    }
    for l in &s.lost_agents {
        let _ = writeln!(
            out,
            "LOST agent {} at t = {:.2} s (dropped at {:.2} s): {}",
            l.agent, l.t_lost_s, l.t_dropped_s, l.reason
        );
    }
    for e in &s.graph_events {
        let _ = writeln!(
            out,
            "graph event t = {:.2} s {} {:?}: {}",
            e.t_s, e.kind, e.agents, e.detail
        );
    }
    if s.checks_passed {
        let _ = writeln!(out, "checks: passed");
    } else {
        for f in &s.check_failures {
            let _ = writeln!(out, "check FAILED: {f}");
        }
    }
    out
}

/// Write `telemetry.csv`: t, agent (1-based), x..psi, x_d..psi_d, error, then phase and the
/// target x_t, y_t, z_t (NED m, rad), and alive (0 once the agent was lost).
///
/// # Errors
/// I/O errors.
pub fn write_telemetry_csv(scn: &Scenario, trace: &Trace, path: &Path) -> std::io::Result<()> {
    write_telemetry_rows(scn, trace, None, path)
}

/// Write `telemetry.csv` with the rows of one agent (0-based index) only, in the columns of
/// [`write_telemetry_csv`] (a distributed agent's own results folder).
///
/// # Errors
/// I/O errors.
pub fn write_agent_telemetry_csv(
    scn: &Scenario,
    trace: &Trace,
    agent: usize,
    path: &Path,
) -> std::io::Result<()> {
    write_telemetry_rows(scn, trace, Some(agent), path)
}

/// The one telemetry.csv writer: every agent's rows, or only those of `only`.
fn write_telemetry_rows(
    scn: &Scenario,
    trace: &Trace,
    only: Option<usize>,
    path: &Path,
) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    // With a truth stream, x..psi are the vehicles' estimates and *_true the simulator's truth
    // (empty where a sample has none).
    let has_truth = trace.samples.iter().any(|s| s.truth.is_some());
    let extra = if has_truth {
        ",x_true,y_true,z_true,phi_true,theta_true,psi_true,error_true"
    } else {
        ""
    };
    writeln!(w, "t,agent,x,y,z,phi,theta,psi,x_d,y_d,z_d,phi_d,theta_d,psi_d,error,phase,x_t,y_t,z_t,alive{extra}")?;
    for s in &trace.samples {
        let agents = match only {
            Some(i) => i..(i + 1).min(s.y.len()),
            None => 0..s.y.len(),
        };
        for i in agents {
            let tgt = Trace::target(scn, s, i);
            let err = pos_err(&s.y[i], &tgt);
            write!(w, "{:.6},{}", s.t, i + 1)?;
            for v in s.y[i].iter().chain(&s.u[i]) {
                write!(w, ",{v:.9e}")?;
            }
            let alive = u8::from(s.alive.get(i).copied().unwrap_or(true));
            write!(
                w,
                ",{err:.9e},{},{:.6},{:.6},{:.6},{alive}",
                s.phase + 1,
                tgt[0],
                tgt[1],
                tgt[2]
            )?;
            if has_truth {
                match s.truth.as_ref().and_then(|t| t.get(i)) {
                    Some(t) => {
                        for v in t {
                            write!(w, ",{v:.9e}")?;
                        }
                        write!(w, ",{:.9e}", pos_err(t, &tgt))?;
                    }
                    None => write!(w, ",,,,,,,")?,
                }
            }
            writeln!(w)?;
        }
    }
    w.flush()
}

/// Write `summary.json`: a [`Summary`] or an [`agent::AgentSummary`], pretty-printed, one
/// trailing newline.
///
/// # Errors
/// I/O or serialisation errors.
pub fn write_summary_json<S: Serialize>(s: &S, path: &Path) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(s).map_err(std::io::Error::other)?;
    std::fs::write(path, text + "\n")
}

// ---------------------------------------------------------------------------------------------
// Plots. plotters draws the data; fonts are not compiled in (no `ttf`), so the few labels are
// hand-written SVG <text> elements placed with the chart's own coordinate mapping.

const W: u32 = 900;
const H: u32 = 700;
const MARGIN: i32 = 60;

fn agent_colour(i: usize) -> RGBColor {
    let c = Palette99::pick(i).to_rgba();
    RGBColor(c.0, c.1, c.2)
}

fn svg_text(x: i32, y: i32, size: u32, anchor: &str, text: &str) -> String {
    let esc = text
        .replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;");
    format!(
        "<text x=\"{x}\" y=\"{y}\" font-family=\"sans-serif\" font-size=\"{size}\" text-anchor=\"{anchor}\">{esc}</text>\n"
    )
}

fn insert_texts(svg: String, texts: &str) -> String {
    match svg.rfind("</svg>") {
        Some(k) => format!("{}{}{}", &svg[..k], texts, &svg[k..]),
        None => svg + texts,
    }
}

fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let span = (hi - lo).abs().max(1e-12);
    let raw = span / n as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= n as f64)
        .unwrap_or(mag * 10.0);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + 1e-9 * step {
        out.push(if t.abs() < 1e-12 * step { 0.0 } else { t });
        t += step;
    }
    out
}

fn plot_error(e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

/// The paper's Fig. 5: x-y paths of every agent, the reference and targets r + h_i, and the
/// formation at the end of each phase. Axes as in the paper: x (north) right, y (east) up.
pub fn trajectories_svg(scn: &Scenario, trace: &Trace) -> std::io::Result<String> {
    let mut svg = String::new();
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    let mut grow = |x: f64, y: f64| {
        xmin = xmin.min(x);
        xmax = xmax.max(x);
        ymin = ymin.min(y);
        ymax = ymax.max(y);
    };
    for s in &trace.samples {
        for (i, y) in s.y.iter().enumerate() {
            grow(y[0], y[1]);
            let t = Trace::target(scn, s, i);
            grow(t[0], t[1]);
        }
    }
    if !xmin.is_finite() {
        (xmin, xmax, ymin, ymax) = (-1.0, 1.0, -1.0, 1.0);
    }
    // Equal scales on both axes so the formation shapes are not distorted.
    let (cx, cy) = ((xmin + xmax) / 2.0, (ymin + ymax) / 2.0);
    let plot_w = (W as i32 - 2 * MARGIN) as f64;
    let plot_h = (H as i32 - 2 * MARGIN) as f64;
    let scale = ((xmax - xmin).max(1e-3) / plot_w).max((ymax - ymin).max(1e-3) / plot_h) * 1.1;
    let (hx, hy) = (scale * plot_w / 2.0, scale * plot_h / 2.0);
    let (x0, x1, y0, y1) = (cx - hx, cx + hx, cy - hy, cy + hy);
    let mut texts = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .margin(MARGIN as u32)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(plot_error)?;
        let grey = RGBColor(200, 200, 200);
        for t in nice_ticks(x0, x1, 8) {
            chart
                .draw_series(LineSeries::new(
                    vec![(t, y0), (t, y1)],
                    grey.stroke_width(1),
                ))
                .map_err(plot_error)?;
            let (px, py) = chart.backend_coord(&(t, y0));
            texts.push_str(&svg_text(px, py + 18, 12, "middle", &format!("{t}")));
        }
        for t in nice_ticks(y0, y1, 8) {
            chart
                .draw_series(LineSeries::new(
                    vec![(x0, t), (x1, t)],
                    grey.stroke_width(1),
                ))
                .map_err(plot_error)?;
            let (px, py) = chart.backend_coord(&(x0, t));
            texts.push_str(&svg_text(px - 6, py + 4, 12, "end", &format!("{t}")));
        }
        chart
            .draw_series(LineSeries::new(
                vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)],
                BLACK.stroke_width(1),
            ))
            .map_err(plot_error)?;
        let n = scn.agents();
        for i in 0..n {
            let col = agent_colour(i);
            chart
                .draw_series(LineSeries::new(
                    trace.samples.iter().map(|s| (s.y[i][0], s.y[i][1])),
                    col.stroke_width(2),
                ))
                .map_err(plot_error)?;
        }
        // End of each phase: formation polygon (agent order), agents (dots), targets (crosses),
        // reference (large circle).
        for k in 0..scn.phases.len() {
            let Some(last) = trace.samples.iter().rfind(|s| s.phase == k) else {
                continue;
            };
            let mut poly: Vec<(f64, f64)> = last.y.iter().map(|y| (y[0], y[1])).collect();
            if let Some(&first) = poly.first() {
                poly.push(first);
            }
            chart
                .draw_series(LineSeries::new(poly, BLACK.mix(0.5).stroke_width(1)))
                .map_err(plot_error)?;
            for i in 0..n {
                let t = Trace::target(scn, last, i);
                chart
                    .draw_series(PointSeries::of_element(
                        vec![(t[0], t[1])],
                        7,
                        BLACK.stroke_width(2),
                        &|c, s, st| Cross::new(c, s, st),
                    ))
                    .map_err(plot_error)?;
                chart
                    .draw_series(PointSeries::of_element(
                        vec![(last.y[i][0], last.y[i][1])],
                        4,
                        agent_colour(i).filled(),
                        &|c, s, st| Circle::new(c, s, st),
                    ))
                    .map_err(plot_error)?;
                let (px, py) = chart.backend_coord(&(last.y[i][0], last.y[i][1]));
                texts.push_str(&svg_text(
                    px + 7,
                    py - 7,
                    11,
                    "start",
                    &format!("{}", i + 1),
                ));
            }
            let r = scn.phases[k].reference_at(last.t);
            chart
                .draw_series(PointSeries::of_element(
                    vec![(r[0], r[1])],
                    9,
                    RED.stroke_width(2),
                    &|c, s, st| Circle::new(c, s, st),
                ))
                .map_err(plot_error)?;
            let (px, py) = chart.backend_coord(&(r[0], r[1]));
            texts.push_str(&svg_text(
                px + 12,
                py + 16,
                12,
                "start",
                &format!("r, {} (t = {:.1} s)", scn.phases[k].name, last.t),
            ));
        }
        root.present().map_err(plot_error)?;
    }
    texts.push_str(&svg_text(
        W as i32 / 2,
        30,
        16,
        "middle",
        &format!(
            "{}: x-y paths, targets r + h_i (x), formation at each phase end",
            scn.name
        ),
    ));
    texts.push_str(&svg_text(
        W as i32 / 2,
        H as i32 - 15,
        13,
        "middle",
        "x (north) [m]",
    ));
    texts.push_str(&format!(
        "<text x=\"18\" y=\"{}\" font-family=\"sans-serif\" font-size=\"13\" text-anchor=\"middle\" transform=\"rotate(-90 18 {})\">y (east) [m]</text>\n",
        H / 2,
        H / 2
    ));
    Ok(insert_texts(svg, &texts))
}

/// Position error |p_i - (r + h_i)| against time per agent, log scale.
pub fn errors_svg(scn: &Scenario, trace: &Trace) -> std::io::Result<String> {
    let floor = 1e-6;
    let series: Vec<Vec<(f64, f64)>> = (0..scn.agents())
        .map(|i| {
            trace
                .samples
                .iter()
                .map(|s| (s.t, pos_err(&s.y[i], &Trace::target(scn, s, i)).max(floor)))
                .collect()
        })
        .collect();
    let true_series: Vec<Vec<(f64, f64)>> = match trace.with_truth() {
        Some(tt) => (0..scn.agents())
            .map(|i| {
                tt.samples
                    .iter()
                    .map(|s| (s.t, pos_err(&s.y[i], &Trace::target(scn, s, i)).max(floor)))
                    .collect()
            })
            .collect(),
        None => Vec::new(),
    };
    let title = if true_series.is_empty() {
        format!("{}: position error |p_i - (r + h_i)| [m]", scn.name)
    } else {
        format!(
            "{}: position error, reported (thick) and true (thin) [m]",
            scn.name
        )
    };
    let emax = series
        .iter()
        .chain(&true_series)
        .flatten()
        .map(|p| p.1)
        .fold(floor * 10.0, f64::max)
        * 2.0;
    let t1 = scn.duration_s;
    let mut svg = String::new();
    let mut texts = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (W, H / 2 + 100)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .margin(MARGIN as u32)
            .build_cartesian_2d(0.0..t1, (floor..emax).log_scale())
            .map_err(plot_error)?;
        let grey = RGBColor(210, 210, 210);
        let mut decade = 10f64.powf(floor.log10().ceil());
        while decade <= emax {
            chart
                .draw_series(LineSeries::new(
                    vec![(0.0, decade), (t1, decade)],
                    grey.stroke_width(1),
                ))
                .map_err(plot_error)?;
            let (px, py) = chart.backend_coord(&(0.0, decade));
            texts.push_str(&svg_text(
                px - 6,
                py + 4,
                12,
                "end",
                &format!("1e{}", decade.log10().round()),
            ));
            decade *= 10.0;
        }
        for t in nice_ticks(0.0, t1, 10) {
            let (px, py) = chart.backend_coord(&(t, floor));
            texts.push_str(&svg_text(px, py + 18, 12, "middle", &format!("{t}")));
        }
        for p in &scn.phases[1..] {
            chart
                .draw_series(LineSeries::new(
                    vec![(p.start_s, floor), (p.start_s, emax)],
                    BLACK.mix(0.4).stroke_width(1),
                ))
                .map_err(plot_error)?;
        }
        chart
            .draw_series(LineSeries::new(
                vec![
                    (0.0, floor),
                    (t1, floor),
                    (t1, emax),
                    (0.0, emax),
                    (0.0, floor),
                ],
                BLACK.stroke_width(1),
            ))
            .map_err(plot_error)?;
        // With a truth stream: the true error of each agent, thin, under the reported one.
        for (i, s) in true_series.into_iter().enumerate() {
            chart
                .draw_series(LineSeries::new(
                    s,
                    agent_colour(i).mix(0.45).stroke_width(1),
                ))
                .map_err(plot_error)?;
        }
        for (i, s) in series.into_iter().enumerate() {
            chart
                .draw_series(LineSeries::new(s, agent_colour(i).stroke_width(2)))
                .map_err(plot_error)?;
            let (px, py) = chart.backend_coord(&(t1, emax));
            texts.push_str(&format!(
                "<text x=\"{}\" y=\"{}\" font-family=\"sans-serif\" font-size=\"12\" fill=\"#{:02x}{:02x}{:02x}\">agent {}</text>\n",
                px + 6,
                py + 14 + 16 * i as i32,
                agent_colour(i).0,
                agent_colour(i).1,
                agent_colour(i).2,
                i + 1
            ));
        }
        root.present().map_err(plot_error)?;
    }
    texts.push_str(&svg_text(W as i32 / 2, 30, 16, "middle", &title));
    texts.push_str(&svg_text(
        W as i32 / 2,
        (H / 2 + 100) as i32 - 15,
        13,
        "middle",
        "t [s]",
    ));
    Ok(insert_texts(svg, &texts))
}

/// Write every output file into `dir` (created if needed).
///
/// # Errors
/// I/O errors.
pub fn write_all(
    scn: &Scenario,
    trace: &Trace,
    summary: &Summary,
    dir: &Path,
) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    write_summary_json(summary, &dir.join("summary.json"))?;
    write_telemetry_csv(scn, trace, &dir.join("telemetry.csv"))?;
    std::fs::write(dir.join("trajectories.svg"), trajectories_svg(scn, trace)?)?;
    std::fs::write(dir.join("errors.svg"), errors_svg(scn, trace)?)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settling_finds_last_exit_from_band() {
        let s = [
            (0.0, 1.0),
            (1.0, 0.5),
            (2.0, 0.01),
            (3.0, 0.03),
            (4.0, 0.01),
            (5.0, 0.0),
        ];
        assert_eq!(settling(&s, 0.0, 0.02), Some(4.0));
        assert_eq!(settling(&s[..4], 0.0, 0.02), None);
    }

    #[test]
    fn ticks_are_round() {
        assert_eq!(
            nice_ticks(0.0, 20.0, 10),
            vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0, 20.0]
        );
    }
}
