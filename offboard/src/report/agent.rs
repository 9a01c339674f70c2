//! The `summary.json` of one agent process of the per-agent deployment (`offboard run SCENARIO
//! --agent k`, docs/deployment.md): this agent's errors per phase, what it heard of its
//! neighbours, its own checks. The same serde types and writer ([`super::write_summary_json`])
//! as the central runner's [`super::Summary`]; the lost agents and graph events are the same
//! entries ([`LostAgentSummary`], [`GraphEventSummary`]) in this agent's view.

use super::{GraphEventSummary, LostAgentSummary};
use crate::closed_loop::Trace;
use crate::scenario::Scenario;
use serde::Serialize;

/// What an agent process's `summary.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct AgentSummary {
    /// The scenario's name.
    pub scenario: String,
    /// Always "sitl": the per-agent deployment flies vehicles.
    pub plant: &'static str,
    /// Always "per-agent" (the central runner's summary has no such key).
    pub deployment: &'static str,
    /// 1-based agent index.
    pub agent: usize,
    /// Its vehicle's MAVLink system id.
    pub sysid: u8,
    /// Agents in the scenario.
    pub agents: usize,
    /// The scenario's beta of (19).
    pub beta: f64,
    /// This agent's vehicle link (an endpoint).
    pub vehicle: String,
    /// Where its neighbours' telemetry arrives (an endpoint).
    pub listen: String,
    /// Where its own vehicle's datagrams are forwarded.
    pub forward: Vec<String>,
    /// The epoch of scenario time 0, UNIX seconds.
    pub start_epoch_unix_s: f64,
    /// Scenario time this agent joined at (> 0: it was ready after the epoch).
    pub joined_at_s: f64,
    /// This agent's errors per phase ([`agent_phase_summaries`]).
    pub phases: Vec<AgentPhaseSummary>,
    /// Its neighbours as this agent heard them.
    pub neighbours: Vec<NeighbourSummary>,
    /// Setpoint and command frames sent to its own vehicle.
    pub setpoints_sent: u64,
    /// Messages received from its own vehicle.
    pub telemetry_received: u64,
    /// Datagrams of its own vehicle forwarded (to all forward addresses together).
    pub datagrams_forwarded: u64,
    /// Every phase was flown to the scenario's end.
    pub completed: bool,
    /// Why the run stopped early, if it did.
    pub failure: Option<String>,
    /// Agents this process dropped (in its own view).
    pub lost_agents: Vec<LostAgentSummary>,
    /// Graph events in this process's view.
    pub graph_events: Vec<GraphEventSummary>,
    /// Scenario seconds flown.
    pub sim_time_s: f64,
    /// Wall seconds of the run.
    pub wall_time_s: f64,
    /// No check failed ([`agent_check_failures`]).
    pub checks_passed: bool,
    /// The checks that failed, one sentence each.
    pub check_failures: Vec<String>,
}

/// One neighbour as this agent heard it (summary.json `neighbours[]`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NeighbourSummary {
    /// 1-based agent index.
    pub agent: usize,
    /// Its MAVLink system id.
    pub sysid: u8,
    /// Any of its telemetry arrived.
    pub heard: bool,
    /// Messages of it received.
    pub telemetry_received: u64,
}

/// Final position error of one agent in one phase: |p_i - (r + h_i)| over the last second of
/// the phase (RMS and max, as the central summary's fleet-wide figures) and at its last sample.
/// NaN (written as null) where the agent has no sample.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AgentPhaseSummary {
    /// The phase's name.
    pub name: String,
    /// Phase start, scenario s.
    pub start_s: f64,
    /// Phase end, scenario s.
    pub end_s: f64,
    /// RMS over the phase's last second.
    pub final_rms_error_m: f64,
    /// Max over the phase's last second.
    pub final_max_error_m: f64,
    /// At the phase's last sample.
    pub end_error_m: f64,
    /// The phase ended before this agent joined.
    pub skipped: bool,
}

/// [`AgentPhaseSummary`] of agent `i` for every phase of `trace`. A phase without samples (or
/// where agent i was already dropped) has NaN errors.
pub fn agent_phase_summaries(scn: &Scenario, trace: &Trace, i: usize) -> Vec<AgentPhaseSummary> {
    scn.phases
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let errs: Vec<(f64, f64)> = trace
                .samples
                .iter()
                .filter(|s| s.phase == k && s.alive.get(i).copied().unwrap_or(true))
                .map(|s| {
                    let d = Trace::target(scn, s, i);
                    let e = (0..3)
                        .map(|c| (s.y[i][c] - d[c]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    (s.t, e)
                })
                .collect();
            let window: Vec<f64> = errs
                .iter()
                .filter(|(t, _)| *t >= p.end_s - 1.0 - 1e-9)
                .map(|e| e.1)
                .collect();
            let (rms, max) = if window.is_empty() {
                (f64::NAN, f64::NAN)
            } else {
                (
                    (window.iter().map(|e| e * e).sum::<f64>() / window.len() as f64).sqrt(),
                    window.iter().copied().fold(0.0, f64::max),
                )
            };
            AgentPhaseSummary {
                name: p.name.clone(),
                start_s: p.start_s,
                end_s: p.end_s,
                final_rms_error_m: rms,
                final_max_error_m: max,
                end_error_m: errs.last().map_or(f64::NAN, |e| e.1),
                skipped: p.end_s <= trace.start_s + 1e-9,
            }
        })
        .collect()
}

/// An agent's own checks: the run completed, nobody was lost in its view, and each phase it
/// flew ended within `checks.final_max_error_m`. Empty when all pass.
pub fn agent_check_failures(
    scn: &Scenario,
    trace: &Trace,
    phases: &[AgentPhaseSummary],
) -> Vec<String> {
    let mut failures: Vec<String> = Vec::new();
    if let Some(f) = &trace.failure {
        failures.push(f.clone());
    }
    for l in &trace.lost {
        failures.push(format!("agent {} lost: {}", l.agent + 1, l.reason));
    }
    for p in phases.iter().filter(|p| !p.skipped) {
        // NaN (no samples: the agent was dropped before the phase ended) fails too.
        if p.final_max_error_m.is_nan() || p.final_max_error_m > scn.checks.final_max_error_m {
            failures.push(format!(
                "{}: final max error {:.4} m > checks.final_max_error_m = {} m",
                p.name, p.final_max_error_m, scn.checks.final_max_error_m
            ));
        }
    }
    failures
}
