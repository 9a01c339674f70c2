//! Stage 2 of a scenario: the checks that turn the file as written ([`super::raw`]) into a
//! [`Scenario`], each refusal naming the file, the field and the value, and the derived values
//! (Laplacian, K = L + P_G, discretised controller, ports, the deployment's endpoints).

use super::errors::{toml_error, ScenarioError};
use super::raw::*;
use super::*;
use crate::control::controller::{Discretisation, FormationController};
use crate::graph::{Edge, Graph, GraphError, Topology};
use crate::linear::{from_zpk, is_strictly_proper, Channels};
use crate::lti::{TransferFunction, SISO_MAX_ORDER};
use crate::plant::CHANNELS;
use proto::endpoint::{self, EndpointSyntax};
use std::path::{Path, PathBuf};

pub(super) struct Validator<'a> {
    pub(super) file: &'a Path,
}

fn show(v: &[f64]) -> String {
    format!("{v:?}")
}

/// Bounds on the numbers of a scenario (docs/hardening.md has the table): each keeps the run's
/// memory and time sane, so a number outside is an error naming the field, never a panic
/// (`Vec::with_capacity` of 1e18 samples) or a run that cannot end.
pub mod bounds {
    /// One day of scenario time.
    pub const MAX_DURATION_S: f64 = 86_400.0;
    /// Control and logging rates (Hz).
    pub const MIN_RATE_HZ: f64 = 0.01;
    /// Highest control and logging rate (Hz).
    pub const MAX_RATE_HZ: f64 = 10_000.0;
    /// Logged values: duration_s x log_hz x agents (one sample of one agent is ~100 bytes, so
    /// this caps the trace at about 1 GB).
    pub const MAX_AGENT_SAMPLES: f64 = 1e7;
    /// Most agents.
    pub const MAX_AGENTS: usize = 1000;
    /// Most phases.
    pub const MAX_PHASES: usize = 1000;
    /// Highest speed-up.
    pub const MAX_SPEEDUP: f64 = 1000.0;
    /// Positions, offsets and references on x, y, z (m). At 1e5 m an f32 LOCAL_POSITION_NED
    /// still resolves 8 mm; the offboard telemetry filter's fence is the same.
    pub const MAX_POSITION_M: f64 = 1e5;
    /// Angles of references and offsets (rad; a yaw reference may be several turns).
    pub const MAX_ANGLE_RAD: f64 = 100.0;
    /// Reference velocities: m/s on x, y, z, rad/s on the angles.
    pub const MAX_SPEED_MPS: f64 = 1e3;
    /// Fastest reference angular velocity (rad/s).
    pub const MAX_RATE_RADPS: f64 = 100.0;
    /// Graph weights, pinning gains and beta.
    pub const MAX_GAIN: f64 = 1e6;
    /// Transfer-function coefficients and gains (the paper's controllers reach 8e7), and the
    /// magnitude of a zero or pole (rad/s).
    pub const MAX_COEFFICIENT: f64 = 1e15;
    /// Largest zero or pole magnitude (rad/s).
    pub const MAX_ROOT_RADPS: f64 = 1e6;
    /// Time constants of the fault supervisor and checks (s), link faults (ms), wind (m/s),
    /// take-off height (m), error limits (m).
    pub const MAX_FAULT_S: f64 = 3600.0;
    /// Largest link latency or jitter (ms).
    pub const MAX_LINK_MS: f64 = 60_000.0;
    /// Sends of one set-up request before the runner gives up on a vehicle (`plant.sitl.
    /// command_tries`) when the scenario does not say.
    pub const DEFAULT_COMMAND_TRIES: u32 = 5;
    /// Most `plant.sitl.command_tries`: each try waits for its reply up to the fleet's command
    /// timeout, so this bounds how long a lost vehicle holds up the set-up.
    pub const MAX_COMMAND_TRIES: u32 = 20;
    /// Strongest wind (m/s).
    pub const MAX_WIND_MPS: f64 = 100.0;
    /// Highest take-off (m).
    pub const MAX_TAKEOFF_M: f64 = 1000.0;
    /// `offboard sweep`: values of one `--param` (a list or a range), runs of one sweep (grid
    /// product x repeats; each is validated as a scenario before anything flies and gets a
    /// run-NNNN folder), parallel jobs (each a fleet of sitl processes and threads), repeats.
    pub const MAX_SWEEP_VALUES: usize = 10_000;
    /// Most runs of one sweep.
    pub const MAX_SWEEP_RUNS: usize = 10_000;
    /// Most parallel sweep jobs.
    pub const MAX_SWEEP_JOBS: usize = 64;
    /// Most repeats per grid point.
    pub const MAX_SWEEP_REPEATS: usize = 1000;
    /// `offboard sweep --bisect-tol`: below 1e-9 the bracket is a few ulps of beta wide and
    /// the 40 bisection rounds end it anyway; above 1 the bracket is wider than its low end.
    pub const MIN_SWEEP_TOL: f64 = 1e-9;
    /// `--growth-tol`: a relative amplitude change (100 = a hundredfold).
    pub const MAX_SWEEP_GROWTH_TOL: f64 = 100.0;
    /// `--port-base`: no privileged ports (and never 0, which asks the OS for any port).
    pub const MIN_SWEEP_PORT: u16 = 1024;
}

impl Validator<'_> {
    fn invalid(
        &self,
        field: impl Into<String>,
        value: impl Into<String>,
        reason: impl Into<String>,
    ) -> ScenarioError {
        ScenarioError::Invalid {
            file: self.file.to_path_buf(),
            field: field.into(),
            value: value.into(),
            reason: reason.into(),
        }
    }

    fn positive(&self, field: &str, v: f64) -> Result<f64, ScenarioError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(self.invalid(field, v.to_string(), "must be a finite number > 0"))
        }
    }

    /// A finite value in `[lo, hi]` (a negative zero is only accepted where 0 is).
    fn within(
        &self,
        field: &str,
        v: f64,
        lo: f64,
        hi: f64,
        unit: &str,
    ) -> Result<f64, ScenarioError> {
        if v.is_finite() && v >= lo && v <= hi && !(v == 0.0 && lo == 0.0 && v.is_sign_negative()) {
            Ok(v)
        } else {
            Err(self.invalid(
                field,
                v.to_string(),
                format!("must be a finite number in [{lo}, {hi}]{unit}"),
            ))
        }
    }

    /// A finite value in `(0, hi]`.
    fn positive_max(&self, field: &str, v: f64, hi: f64, unit: &str) -> Result<f64, ScenarioError> {
        if v.is_finite() && v > 0.0 && v <= hi {
            Ok(v)
        } else {
            Err(self.invalid(
                field,
                v.to_string(),
                format!("must be a finite number in (0, {hi}]{unit}"),
            ))
        }
    }

    /// Every entry finite and within +-`max` (entry k of `field` named in the error).
    fn bounded_vec(
        &self,
        field: &str,
        v: &[f64],
        max: impl Fn(usize) -> f64,
        unit: &str,
    ) -> Result<(), ScenarioError> {
        self.finite_vec(field, v)?;
        match v.iter().enumerate().position(|(k, c)| c.abs() > max(k)) {
            Some(k) => Err(self.invalid(
                format!("{field}[{k}]"),
                v[k].to_string(),
                format!("must be within +-{}{unit}", max(k)),
            )),
            None => Ok(()),
        }
    }

    /// A 6-channel value: x, y, z within +-`lin`, the angles within +-`ang`.
    fn bounded6(&self, field: &str, v: &[f64], lin: f64, ang: f64) -> Result<(), ScenarioError> {
        self.bounded_vec(
            field,
            v,
            |k| if k < 3 { lin } else { ang },
            " (m or m/s on x, y, z; rad or rad/s on the angles)",
        )
    }

    /// An optional finite value >= 0 (absent: 0).
    fn non_negative_opt(&self, field: &str, v: Option<f64>) -> Result<f64, ScenarioError> {
        match v {
            Some(x) if !(x.is_finite() && x >= 0.0) => {
                Err(self.invalid(field, x.to_string(), "must be a finite number >= 0"))
            }
            Some(x) => Ok(x),
            None => Ok(0.0),
        }
    }

    fn finite_vec(&self, field: &str, v: &[f64]) -> Result<(), ScenarioError> {
        match v.iter().position(|c| !c.is_finite()) {
            Some(k) => {
                Err(self.invalid(format!("{field}[{k}]"), v[k].to_string(), "must be finite"))
            }
            None => Ok(()),
        }
    }

    fn vec6(&self, field: &str, v: &[f64]) -> Result<[f64; CHANNELS], ScenarioError> {
        self.finite_vec(field, v)?;
        if v.len() != CHANNELS {
            return Err(self.invalid(
                field,
                show(v),
                format!(
                    "needs 6 entries [x, y, z, roll, pitch, yaw] (NED m, rad), got {}",
                    v.len()
                ),
            ));
        }
        let mut a = [0.0; CHANNELS];
        a.copy_from_slice(v);
        Ok(a)
    }

    pub(super) fn scenario(&self, raw: RawScenario) -> Result<Scenario, ScenarioError> {
        if raw.name.trim().is_empty() || raw.name.contains(['/', '\\']) {
            return Err(self.invalid(
                "name",
                format!("{:?}", raw.name),
                "must be non-empty and contain no path separator",
            ));
        }
        let duration_s =
            self.positive_max("duration_s", raw.duration_s, bounds::MAX_DURATION_S, " s")?;
        let speedup = match raw.speedup {
            Some(s) => self.positive_max("speedup", s, bounds::MAX_SPEEDUP, "")?,
            None => 1.0,
        };
        let log_hz = match raw.log_hz {
            Some(h) => self.within("log_hz", h, bounds::MIN_RATE_HZ, bounds::MAX_RATE_HZ, " Hz")?,
            None => 100.0,
        };
        let spawn = self.agents(&raw.agents)?;
        let n = spawn.len();
        let logged = duration_s * log_hz * n as f64;
        if logged > bounds::MAX_AGENT_SAMPLES {
            return Err(self.invalid(
                "log_hz",
                log_hz.to_string(),
                format!(
                    "duration_s x log_hz x agents = {logged:.3e} logged values, more than {:.0e}: lower log_hz or duration_s",
                    bounds::MAX_AGENT_SAMPLES
                ),
            ));
        }
        let graph = self.graph(&raw.graph, n)?;
        let plant = self.plant(&raw.plant)?;
        let controller = self.controller(&raw.controller)?;
        let phases = self.phases(&raw.phases, n, duration_s)?;
        let checks = self.checks(raw.checks.as_ref())?;
        let faults = self.faults(raw.faults.as_ref())?;
        let deployment = self.deployment(raw.deployment.as_ref(), &graph)?;
        let dt = 1.0 / controller.rate_hz;
        let discrete_controller = FormationController::new(
            &graph,
            &controller.channels,
            controller.beta,
            controller.feedforward,
            dt,
            controller.discretisation,
        )
        .map_err(|e| {
            self.invalid(
                "controller.rate_hz",
                controller.rate_hz.to_string(),
                e.to_string(),
            )
        })?;
        if raw.lockstep {
            lockstep_period_ms(controller.rate_hz).map_err(|why| {
                self.invalid("controller.rate_hz", controller.rate_hz.to_string(), why)
            })?;
        }
        Ok(Scenario {
            file: self.file.to_path_buf(),
            name: raw.name,
            description: raw.description.unwrap_or_default(),
            seed: raw.seed,
            speedup,
            lockstep: raw.lockstep,
            duration_s,
            log_hz,
            spawn,
            laplacian: graph.laplacian(),
            k_matrix: graph.k_matrix(),
            graph,
            plant,
            controller,
            discrete_controller,
            phases,
            checks,
            faults,
            deployment,
        })
    }

    /// `[deployment]`: per-agent overrides on top of the one-machine defaults (agent k listens
    /// on udpin:127.0.0.1:(listen_base_port + k - 1) and forwards to its neighbours' listen
    /// addresses).
    fn deployment(
        &self,
        d: Option<&RawDeployment>,
        graph: &Graph,
    ) -> Result<Deployment, ScenarioError> {
        let n = graph.len();
        let base = d
            .and_then(|d| d.listen_base_port)
            .unwrap_or(DEFAULT_LISTEN_BASE_PORT);
        if usize::from(base) + n > usize::from(u16::MAX) + 1 || base == 0 {
            return Err(self.invalid(
                "deployment.listen_base_port",
                base.to_string(),
                format!("leaves no room for {n} consecutive ports"),
            ));
        }
        let mut vehicle: Vec<Option<String>> = vec![None; n];
        let mut listen: Vec<String> = (0..n)
            .map(|i| format!("udpin:127.0.0.1:{}", usize::from(base) + i))
            .collect();
        let mut forward: Vec<Option<Vec<String>>> = vec![None; n];
        let mut seen = vec![false; n];
        for (k, a) in d
            .and_then(|d| d.agents.as_ref())
            .map_or(&[][..], |v| &v[..])
            .iter()
            .enumerate()
        {
            let f = |s: &str| format!("deployment.agents[{k}].{s}");
            let i = match usize::try_from(a.agent) {
                Ok(i) if (1..=n).contains(&i) => i - 1,
                _ => {
                    return Err(self.invalid(
                        f("agent"),
                        a.agent.to_string(),
                        format!("must be an agent number in 1..={n}"),
                    ))
                }
            };
            if std::mem::replace(&mut seen[i], true) {
                return Err(self.invalid(
                    f("agent"),
                    a.agent.to_string(),
                    "this agent already has a [[deployment.agents]] entry",
                ));
            }
            if let Some(v) = &a.vehicle {
                endpoint::check(v).map_err(|r| self.invalid(f("vehicle"), format!("{v:?}"), r))?;
                vehicle[i] = Some(v.clone());
            }
            if let Some(l) = &a.listen {
                endpoint::check(l).map_err(|r| self.invalid(f("listen"), format!("{l:?}"), r))?;
                listen[i] = l.clone();
            }
            if let Some(fw) = &a.forward {
                for (m, addr) in fw.iter().enumerate() {
                    let field = format!("deployment.agents[{k}].forward[{m}]");
                    match endpoint::check(addr) {
                        Ok(e) if e.host.is_empty() || e.host == "0.0.0.0" => {
                            return Err(self.invalid(
                                field,
                                format!("{addr:?}"),
                                "a forward address needs a host to send to",
                            ))
                        }
                        Ok(e) if e.listen && e.prefixed => return Err(self.invalid(
                            field,
                            format!("{addr:?}"),
                            "forward addresses are sent to: write udpout:HOST:PORT or HOST:PORT",
                        )),
                        Ok(_) => {}
                        Err(r) => return Err(self.invalid(field, format!("{addr:?}"), r)),
                    }
                }
                forward[i] = Some(fw.clone());
            }
        }
        // Two agents cannot listen on one local address (one map pass: a scenario may have
        // thousands of agents, and every load checks this).
        let mut bound: std::collections::HashMap<(&str, u16), usize> =
            std::collections::HashMap::with_capacity(n);
        for (i, l) in listen.iter().enumerate() {
            if let Ok(e @ EndpointSyntax { listen: true, .. }) = endpoint::check(l) {
                if let Some(j) = bound.insert((e.host, e.port), i) {
                    return Err(self.invalid(
                        "deployment.agents.listen",
                        format!("{l:?}"),
                        format!(
                            "agents {} and {} would listen on the same address",
                            j + 1,
                            i + 1
                        ),
                    ));
                }
            }
        }
        let agents = (0..n)
            .map(|i| {
                let forward = forward[i].clone().unwrap_or_else(|| {
                    graph
                        .neighbours(i)
                        .iter()
                        .filter_map(|&(j, _)| match endpoint::check(&listen[j]) {
                            Ok(EndpointSyntax {
                                listen: true,
                                host,
                                port,
                                ..
                            }) => Some(format!(
                                "{}:{port}",
                                if host.is_empty() || host == "0.0.0.0" {
                                    "127.0.0.1"
                                } else {
                                    host
                                }
                            )),
                            _ => None,
                        })
                        .collect()
                });
                AgentDeployment {
                    vehicle: vehicle[i].clone(),
                    listen: listen[i].clone(),
                    forward,
                }
            })
            .collect();
        Ok(Deployment { agents })
    }

    fn faults(&self, f: Option<&RawFaults>) -> Result<Faults, ScenarioError> {
        let stale_after_s = match f.and_then(|f| f.stale_after_s) {
            Some(v) => self.positive_max("faults.stale_after_s", v, bounds::MAX_FAULT_S, " s")?,
            None => DEFAULT_STALE_AFTER_S,
        };
        let drop_after_s = match f.and_then(|f| f.drop_after_s) {
            Some(v) => self.positive_max("faults.drop_after_s", v, bounds::MAX_FAULT_S, " s")?,
            None => DEFAULT_DROP_AFTER_S.max(stale_after_s * 2.0),
        };
        if drop_after_s <= stale_after_s {
            return Err(self.invalid(
                "faults.drop_after_s",
                drop_after_s.to_string(),
                format!("must be longer than faults.stale_after_s ({stale_after_s} s)"),
            ));
        }
        let offboard_loss_land_s = match f.and_then(|f| f.offboard_loss_land_s) {
            Some(v) if v.is_finite() && (0.0..=3600.0).contains(&v) => Some(v),
            Some(v) => {
                return Err(self.invalid(
                    "faults.offboard_loss_land_s",
                    v.to_string(),
                    "must be in [0, 3600] s (0 = hold forever)",
                ))
            }
            None => None,
        };
        Ok(Faults {
            stale_after_s,
            drop_after_s,
            offboard_loss_land_s,
        })
    }

    fn checks(&self, c: Option<&RawChecks>) -> Result<Checks, ScenarioError> {
        let final_max_error_m = match c.and_then(|c| c.final_max_error_m) {
            Some(v) => {
                self.positive_max("checks.final_max_error_m", v, bounds::MAX_POSITION_M, " m")?
            }
            None => DEFAULT_FINAL_MAX_ERROR_M,
        };
        let min_separation_m = match c.and_then(|c| c.min_separation_m) {
            Some(v) => Some(self.within(
                "checks.min_separation_m",
                v,
                0.0,
                bounds::MAX_POSITION_M,
                " m",
            )?),
            None => None,
        };
        let settling_floor_m = match c.and_then(|c| c.settling_floor_m) {
            Some(v) => self.within(
                "checks.settling_floor_m",
                v,
                0.0,
                bounds::MAX_POSITION_M,
                " m",
            )?,
            None => DEFAULT_SETTLING_FLOOR_M,
        };
        Ok(Checks {
            final_max_error_m,
            min_separation_m,
            settling_floor_m,
        })
    }

    fn agents(&self, a: &RawAgents) -> Result<Vec<[f64; 3]>, ScenarioError> {
        if a.count == 0 {
            return Err(self.invalid("agents.count", "0", "need at least one agent"));
        }
        if a.count > bounds::MAX_AGENTS {
            return Err(self.invalid(
                "agents.count",
                a.count.to_string(),
                format!("at most {} agents", bounds::MAX_AGENTS),
            ));
        }
        match (&a.spawn, a.spacing_m) {
            (Some(_), Some(_)) => Err(self.invalid(
                "agents.spacing_m",
                "given with agents.spawn",
                "give spawn points or a spacing, not both",
            )),
            (Some(list), None) => {
                if list.len() != a.count {
                    return Err(self.invalid(
                        "agents.spawn",
                        format!("{} points", list.len()),
                        format!(
                            "needs one [x, y, z] point per agent (agents.count = {})",
                            a.count
                        ),
                    ));
                }
                let mut out = Vec::with_capacity(list.len());
                for (k, p) in list.iter().enumerate() {
                    let field = format!("agents.spawn[{k}]");
                    self.bounded_vec(&field, p, |_| bounds::MAX_POSITION_M, " m")?;
                    if p.len() != 3 {
                        return Err(self.invalid(
                            field,
                            show(p),
                            format!("needs 3 entries [x, y, z] (NED m), got {}", p.len()),
                        ));
                    }
                    out.push([p[0], p[1], p[2]]);
                }
                Ok(out)
            }
            (None, spacing) => {
                // A row along east at the origin height; all at the origin when spacing is 0.
                let s = spacing.unwrap_or(0.0);
                let row = bounds::MAX_POSITION_M / (a.count.max(2) - 1) as f64;
                self.within(
                    "agents.spacing_m",
                    s,
                    0.0,
                    row,
                    &format!(
                        " m (the row of {} agents within +-{} m)",
                        a.count,
                        bounds::MAX_POSITION_M
                    ),
                )?;
                Ok((0..a.count).map(|i| [0.0, s * i as f64, 0.0]).collect())
            }
        }
    }

    fn graph(&self, g: &RawGraph, n: usize) -> Result<Graph, ScenarioError> {
        let edges = match (&g.kind, &g.edges) {
            (Some(_), Some(_)) => {
                return Err(self.invalid(
                    "graph.edges",
                    "given with graph.kind",
                    "give `kind` or `edges`, not both",
                ))
            }
            (None, None) => {
                return Err(self.invalid(
                    "graph",
                    "{}",
                    "needs `kind` (path, ring, star, complete) or `edges`",
                ))
            }
            (Some(kind), None) => {
                let topo = match kind.as_str() {
                    "path" => Topology::Path,
                    "ring" => Topology::Ring,
                    "star" => Topology::Star,
                    "complete" => Topology::Complete,
                    other => {
                        return Err(self.invalid(
                            "graph.kind",
                            format!("{other:?}"),
                            "expected one of \"path\", \"ring\", \"star\", \"complete\"",
                        ))
                    }
                };
                let w = self.positive_max(
                    "graph.weight",
                    g.weight.unwrap_or(1.0),
                    bounds::MAX_GAIN,
                    "",
                )?;
                topo.edges(n, w)
            }
            (None, Some(list)) => {
                if g.weight.is_some() {
                    return Err(self.invalid(
                        "graph.weight",
                        "given with graph.edges",
                        "weights go in each edge [i, j, w]",
                    ));
                }
                let mut out = Vec::with_capacity(list.len());
                for (k, e) in list.iter().enumerate() {
                    let field = format!("graph.edges[{k}]");
                    if e.len() != 3 {
                        return Err(self.invalid(
                            field,
                            show(e),
                            "an edge is [i, j, w] (agents numbered from 1, weight > 0)",
                        ));
                    }
                    let agent = |v: f64| -> Result<usize, ScenarioError> {
                        if v.fract() == 0.0 && v >= 1.0 && v <= n as f64 {
                            Ok(v as usize - 1)
                        } else {
                            Err(self.invalid(
                                field.clone(),
                                show(e),
                                format!("agent {v} is not one of 1..={n}"),
                            ))
                        }
                    };
                    if e[2].is_finite() && e[2] > bounds::MAX_GAIN {
                        return Err(self.invalid(
                            field.clone(),
                            show(e),
                            format!("weight {} above {}", e[2], bounds::MAX_GAIN),
                        ));
                    }
                    out.push(Edge {
                        i: agent(e[0])?,
                        j: agent(e[1])?,
                        w: e[2],
                    });
                }
                out
            }
        };
        if let Some(k) = g
            .pinning
            .iter()
            .position(|p| p.is_finite() && *p > bounds::MAX_GAIN)
        {
            return Err(self.invalid(
                format!("graph.pinning[{k}]"),
                g.pinning[k].to_string(),
                format!("above {}", bounds::MAX_GAIN),
            ));
        }
        Graph::new(n, edges, g.pinning.clone()).map_err(|err| {
            let field = match &err {
                GraphError::PinningLength { .. }
                | GraphError::BadPinning { .. }
                | GraphError::Unreachable { .. } => "graph.pinning".to_string(),
                GraphError::AgentOutOfRange { edge, .. }
                | GraphError::SelfLoop { edge, .. }
                | GraphError::BadWeight { edge, .. }
                | GraphError::DuplicateEdge { edge, .. } => format!("graph.edges[{edge}]"),
            };
            let value = match &err {
                GraphError::PinningLength { .. }
                | GraphError::BadPinning { .. }
                | GraphError::Unreachable { .. } => show(&g.pinning),
                _ => match &g.edges {
                    Some(list) => match &err {
                        GraphError::SelfLoop { edge, .. }
                        | GraphError::BadWeight { edge, .. }
                        | GraphError::DuplicateEdge { edge, .. }
                        | GraphError::AgentOutOfRange { edge, .. } => {
                            list.get(*edge).map(|e| show(e)).unwrap_or_default()
                        }
                        _ => String::new(),
                    },
                    None => format!("kind = {:?}", g.kind.clone().unwrap_or_default()),
                },
            };
            self.invalid(field, value, err.to_string())
        })
    }

    fn tf(&self, field: &str, t: &RawTf) -> Result<TransferFunction, ScenarioError> {
        for (name, v, max) in [
            ("num", &t.num, bounds::MAX_COEFFICIENT),
            ("den", &t.den, bounds::MAX_COEFFICIENT),
            ("zeros", &t.zeros, bounds::MAX_ROOT_RADPS),
            ("poles", &t.poles, bounds::MAX_ROOT_RADPS),
        ] {
            if let Some(v) = v {
                if v.len() > SISO_MAX_ORDER + 1 {
                    return Err(self.invalid(
                        format!("{field}.{name}"),
                        format!("{} entries", v.len()),
                        format!("at most {} (order {SISO_MAX_ORDER})", SISO_MAX_ORDER + 1),
                    ));
                }
                self.bounded_vec(&format!("{field}.{name}"), v, |_| max, "")?;
            }
        }
        if let Some(g) = t.gain {
            self.bounded_vec(
                &format!("{field}.gain"),
                &[g],
                |_| bounds::MAX_COEFFICIENT,
                "",
            )
            .map_err(|_| {
                self.invalid(
                    format!("{field}.gain"),
                    g.to_string(),
                    format!("must be finite and within +-{}", bounds::MAX_COEFFICIENT),
                )
            })?;
        }
        let result = match (&t.num, &t.den, t.gain, &t.zeros, &t.poles) {
            (Some(num), Some(den), None, None, None) => TransferFunction::new(num.clone(), den.clone()),
            (None, None, Some(gain), zeros, poles) => {
                from_zpk(gain, zeros.as_deref().unwrap_or(&[]), poles.as_deref().unwrap_or(&[]))
            }
            _ => {
                return Err(self.invalid(
                    field,
                    "{..}",
                    "give either `num` and `den` (highest power first) or `gain` with optional `zeros`/`poles`",
                ))
            }
        };
        result.map_err(|e| {
            let value = match (&t.num, &t.den) {
                (Some(n), Some(d)) => format!("num = {}, den = {}", show(n), show(d)),
                _ => format!(
                    "gain = {:?}, zeros = {:?}, poles = {:?}",
                    t.gain,
                    t.zeros.clone().unwrap_or_default(),
                    t.poles.clone().unwrap_or_default()
                ),
            };
            self.invalid(field, value, e.to_string())
        })
    }

    fn channels(
        &self,
        prefix: &str,
        chans: [&Option<RawTf>; CHANNELS],
    ) -> Result<Option<Channels>, ScenarioError> {
        let given = chans.iter().filter(|c| c.is_some()).count();
        if given == 0 {
            return Ok(None);
        }
        let mut out = Vec::with_capacity(CHANNELS);
        for (c, raw) in chans.iter().enumerate() {
            let field = format!("{prefix}.{}", CHANNEL_NAMES[c]);
            match raw {
                Some(t) => out.push(self.tf(&field, t)?),
                None => {
                    return Err(self.invalid(
                        field,
                        "missing",
                        "all six channels x, y, z, roll, pitch, yaw are needed",
                    ))
                }
            }
        }
        Ok(Some(
            out.try_into()
                .map_err(|_| self.invalid(prefix, "", "six channels"))?,
        ))
    }

    fn plant(&self, p: &RawPlant) -> Result<PlantSpec, ScenarioError> {
        let inline = self.channels("plant", [&p.x, &p.y, &p.z, &p.roll, &p.pitch, &p.yaw])?;
        let model = match (&p.model, inline) {
            (Some(_), Some(_)) => {
                return Err(self.invalid(
                    "plant.model",
                    "given with plant.x..yaw",
                    "give a model file or inline channels, not both",
                ))
            }
            (Some(m), None) => Some(self.model_file(m)?),
            (None, inline) => inline,
        };
        if let Some(chs) = &model {
            for (c, tf) in chs.iter().enumerate() {
                if !is_strictly_proper(tf) {
                    return Err(self.invalid(
                        format!("plant.{}", CHANNEL_NAMES[c]),
                        format!("num = {}, den = {}", show(&tf.num), show(&tf.den)),
                        "the plant must be strictly proper (no feed-through), or the loop is algebraic",
                    ));
                }
            }
        }
        let kind = match p.kind.as_str() {
            "linear" => {
                if p.sitl.is_some() {
                    return Err(self.invalid("plant.sitl", "{..}", "only for kind = \"sitl\""));
                }
                if model.is_none() {
                    return Err(self.invalid(
                        "plant",
                        "no channels",
                        "a linear plant needs plant.x..yaw or plant.model",
                    ));
                }
                let simulation = match p.simulation.as_deref().unwrap_or("exact") {
                    "exact" => Simulation::Exact,
                    "sampled" => Simulation::Sampled,
                    other => {
                        return Err(self.invalid(
                            "plant.simulation",
                            format!("{other:?}"),
                            "expected \"exact\" or \"sampled\"",
                        ))
                    }
                };
                PlantKind::Linear { simulation }
            }
            "sitl" => {
                if let Some(s) = &p.simulation {
                    return Err(self.invalid(
                        "plant.simulation",
                        format!("{s:?}"),
                        "only for kind = \"linear\"",
                    ));
                }
                PlantKind::Sitl(self.sitl(p.sitl.as_ref())?)
            }
            other => {
                return Err(self.invalid(
                    "plant.kind",
                    format!("{other:?}"),
                    "expected \"linear\" or \"sitl\"",
                ))
            }
        };
        Ok(PlantSpec { kind, model })
    }

    fn model_file(&self, m: &str) -> Result<Channels, ScenarioError> {
        let path = match self.file.parent() {
            Some(dir) if Path::new(m).is_relative() => dir.join(m),
            _ => PathBuf::from(m),
        };
        let src = std::fs::read_to_string(&path).map_err(|e| {
            self.invalid(
                "plant.model",
                format!("{m:?}"),
                format!("cannot read {}: {e}", path.display()),
            )
        })?;
        let raw: RawModelFile = toml::from_str(&src).map_err(|e| toml_error(&src, &path, &e))?;
        let _ = (raw.description, raw.identification);
        let inner = Validator { file: &path };
        let chans = [&raw.x, &raw.y, &raw.z, &raw.roll, &raw.pitch, &raw.yaw];
        let mut out = Vec::with_capacity(CHANNELS);
        for (c, t) in chans.iter().enumerate() {
            out.push(inner.tf(CHANNEL_NAMES[c], t)?);
        }
        out.try_into()
            .map_err(|_| self.invalid("plant.model", format!("{m:?}"), "six channels"))
    }

    fn sitl(&self, s: Option<&RawSitl>) -> Result<SitlSpec, ScenarioError> {
        let default = RawSitl {
            binary: None,
            api_base_port: None,
            bind_base_port: None,
            gcs_bind_base_port: None,
            takeoff_alt_m: None,
            wind_ned_mps: None,
            link_loss_pct: None,
            link_latency_ms: None,
            link_jitter_ms: None,
            link_fault_seed: None,
            command_tries: None,
            mass_scale: None,
            inertia_scale: None,
            profile: None,
            signing_key: None,
            ulog: None,
            link: None,
        };
        let s = s.unwrap_or(&default);
        let fleet_link =
            match s.link.as_deref() {
                None | Some("ports") => false,
                Some("fleet") => true,
                Some(l) => return Err(self.invalid(
                    "plant.sitl.link",
                    format!("{l:?}"),
                    "must be \"ports\" (one socket per vehicle) or \"fleet\" (docs/fleet-link.md)",
                )),
            };
        if let Some(p) = &s.profile {
            if !["ideal", "vision", "gnss"].contains(&p.as_str()) {
                return Err(self.invalid(
                    "plant.sitl.profile",
                    format!("{p:?}"),
                    "must be \"ideal\", \"vision\" or \"gnss\"",
                ));
            }
        }
        let signing_key = match &s.signing_key {
            Some(k) => {
                let path = match self.file.parent() {
                    Some(dir) if Path::new(k).is_relative() => dir.join(k),
                    _ => PathBuf::from(k),
                };
                let key = proto::SigningKey::from_file(&path).map_err(|e| {
                    self.invalid("plant.sitl.signing_key", format!("{k:?}"), e.to_string())
                })?;
                Some((path, key))
            }
            None => None,
        };
        let takeoff_alt_m = match s.takeoff_alt_m {
            Some(h) => {
                self.positive_max("plant.sitl.takeoff_alt_m", h, bounds::MAX_TAKEOFF_M, " m")?
            }
            None => 2.5,
        };
        let wind = match &s.wind_ned_mps {
            Some(w) => {
                self.bounded_vec(
                    "plant.sitl.wind_ned_mps",
                    w,
                    |_| bounds::MAX_WIND_MPS,
                    " m/s",
                )?;
                if w.len() != 3 {
                    return Err(self.invalid(
                        "plant.sitl.wind_ned_mps",
                        show(w),
                        "needs 3 entries [north, east, down] m/s",
                    ));
                }
                [w[0], w[1], w[2]]
            }
            None => [0.0; 3],
        };
        let link_loss_pct = match s.link_loss_pct {
            Some(p) if !(p.is_finite() && (0.0..=100.0).contains(&p)) => {
                return Err(self.invalid(
                    "plant.sitl.link_loss_pct",
                    p.to_string(),
                    "must be a percentage in 0..100",
                ));
            }
            Some(p) => p,
            None => 0.0,
        };
        let link_latency_ms =
            self.non_negative_opt("plant.sitl.link_latency_ms", s.link_latency_ms)?;
        let link_jitter_ms =
            self.non_negative_opt("plant.sitl.link_jitter_ms", s.link_jitter_ms)?;
        self.within(
            "plant.sitl.link_latency_ms",
            link_latency_ms,
            0.0,
            bounds::MAX_LINK_MS,
            " ms",
        )?;
        self.within(
            "plant.sitl.link_jitter_ms",
            link_jitter_ms,
            0.0,
            bounds::MAX_LINK_MS,
            " ms",
        )?;
        let scale = |field: &str, v: Option<f64>| match v {
            // sitl's SIM_MASS_SCALE / SIM_INERT_SCALE range.
            Some(x) if !(x.is_finite() && (0.1..=10.0).contains(&x)) => Err(self.invalid(
                field,
                x.to_string(),
                "must be a scale in 0.1..10 (sitl's SIM_*_SCALE range)",
            )),
            Some(x) => Ok(x),
            None => Ok(1.0),
        };
        let command_tries = match s.command_tries {
            Some(k) if !(1..=bounds::MAX_COMMAND_TRIES).contains(&k) => {
                return Err(self.invalid(
                    "plant.sitl.command_tries",
                    k.to_string(),
                    format!("must be in 1..={}", bounds::MAX_COMMAND_TRIES),
                ));
            }
            Some(k) => k,
            None => bounds::DEFAULT_COMMAND_TRIES,
        };
        let mass_scale = scale("plant.sitl.mass_scale", s.mass_scale)?;
        let inertia_scale = scale("plant.sitl.inertia_scale", s.inertia_scale)?;
        Ok(SitlSpec {
            binary: s.binary.as_ref().map(PathBuf::from),
            api_base_port: s.api_base_port.unwrap_or(14540),
            bind_base_port: s.bind_base_port.unwrap_or(14580),
            gcs_bind_base_port: s.gcs_bind_base_port.unwrap_or(18570),
            takeoff_alt_m,
            wind_ned_mps: wind,
            link_loss_pct,
            link_latency_ms,
            link_jitter_ms,
            link_fault_seed: s.link_fault_seed,
            command_tries,
            mass_scale,
            inertia_scale,
            profile: s.profile.clone(),
            signing_key,
            ulog: s.ulog.unwrap_or(false),
            fleet_link,
        })
    }

    fn controller(&self, c: &RawController) -> Result<ControllerSpec, ScenarioError> {
        let beta = self.positive_max("controller.beta", c.beta, bounds::MAX_GAIN, "")?;
        let rate_hz = self.within(
            "controller.rate_hz",
            c.rate_hz,
            bounds::MIN_RATE_HZ,
            bounds::MAX_RATE_HZ,
            " Hz",
        )?;
        let discretisation = match c.discretisation.as_deref().unwrap_or("zoh") {
            "zoh" => {
                if let Some(p) = c.prewarp_hz {
                    return Err(self.invalid(
                        "controller.prewarp_hz",
                        p.to_string(),
                        "only for discretisation = \"tustin\"",
                    ));
                }
                Discretisation::Zoh
            }
            "tustin" => {
                let prewarp_rad_s = match c.prewarp_hz {
                    Some(p) => {
                        let p = self.positive("controller.prewarp_hz", p)?;
                        if p >= rate_hz / 2.0 {
                            return Err(self.invalid(
                                "controller.prewarp_hz",
                                p.to_string(),
                                format!("must be below the Nyquist frequency {} Hz", rate_hz / 2.0),
                            ));
                        }
                        Some(2.0 * std::f64::consts::PI * p)
                    }
                    None => None,
                };
                Discretisation::Tustin { prewarp_rad_s }
            }
            other => {
                return Err(self.invalid(
                    "controller.discretisation",
                    format!("{other:?}"),
                    "expected \"zoh\" or \"tustin\"",
                ))
            }
        };
        let channels = self
            .channels("controller", [&c.x, &c.y, &c.z, &c.roll, &c.pitch, &c.yaw])?
            .ok_or_else(|| {
                self.invalid(
                    "controller",
                    "no channels",
                    "needs controller.x..yaw (alias n1..n6)",
                )
            })?;
        Ok(ControllerSpec {
            beta,
            rate_hz,
            feedforward: c.feedforward,
            discretisation,
            channels,
        })
    }

    fn offsets(
        &self,
        field: &str,
        v: &Option<toml::Value>,
        n: usize,
    ) -> Result<Vec<[f64; CHANNELS]>, ScenarioError> {
        let Some(v) = v else {
            return Ok(vec![[0.0; CHANNELS]; n]);
        };
        let num = |field: &str, x: &toml::Value| -> Result<f64, ScenarioError> {
            match x {
                toml::Value::Float(f) if f.is_finite() => Ok(*f),
                toml::Value::Integer(i) => Ok(*i as f64),
                other => Err(self.invalid(field, other.to_string(), "must be a finite number")),
            }
        };
        let list = |field: &str, x: &toml::Value| -> Result<Vec<f64>, ScenarioError> {
            match x {
                toml::Value::Array(a) => a
                    .iter()
                    .enumerate()
                    .map(|(k, e)| num(&format!("{field}[{k}]"), e))
                    .collect(),
                other => Err(self.invalid(field, other.to_string(), "must be an array of numbers")),
            }
        };
        match v {
            toml::Value::Array(rows) => {
                if rows.len() != n {
                    return Err(self.invalid(field, format!("{} entries", rows.len()), format!("needs one offset per agent ({n})")));
                }
                let mut out = Vec::with_capacity(n);
                for (k, row) in rows.iter().enumerate() {
                    let f = format!("{field}[{k}]");
                    let r = list(&f, row)?;
                    if r.len() != 3 && r.len() != CHANNELS {
                        return Err(self.invalid(f, show(&r), format!("needs 3 entries [x, y, z] or 6 [x, y, z, roll, pitch, yaw], got {}", r.len())));
                    }
                    let mut h = [0.0; CHANNELS];
                    h[..r.len()].copy_from_slice(&r);
                    out.push(h);
                }
                Ok(out)
            }
            toml::Value::Table(t) => {
                // Polar form of Section V: h_i = [radius_i cos(angle_i), radius_i sin(angle_i), z_i].
                for key in t.keys() {
                    if !["radius", "angle_rad", "z"].contains(&key.as_str()) {
                        return Err(self.invalid(format!("{field}.{key}"), t[key].to_string(), "unknown field; polar offsets take radius, angle_rad and optional z"));
                    }
                }
                let get = |key: &str| -> Result<Option<Vec<f64>>, ScenarioError> {
                    match t.get(key) {
                        Some(x) => {
                            let f = format!("{field}.{key}");
                            let v = list(&f, x)?;
                            if v.len() != n {
                                return Err(self.invalid(f, show(&v), format!("needs one entry per agent ({n}), got {}", v.len())));
                            }
                            Ok(Some(v))
                        }
                        None => Ok(None),
                    }
                };
                let radius = get("radius")?.ok_or_else(|| self.invalid(format!("{field}.radius"), "missing", "polar offsets need radius (m)"))?;
                let angle = get("angle_rad")?.ok_or_else(|| self.invalid(format!("{field}.angle_rad"), "missing", "polar offsets need angle_rad (rad from north towards east)"))?;
                let z = get("z")?.unwrap_or_else(|| vec![0.0; n]);
                Ok((0..n)
                    .map(|i| [radius[i] * angle[i].cos(), radius[i] * angle[i].sin(), z[i], 0.0, 0.0, 0.0])
                    .collect())
            }
            other => Err(self.invalid(field, other.to_string(), "offsets are a list of [x, y, z(, roll, pitch, yaw)] or a polar table { radius, angle_rad }")),
        }
    }

    fn phases(
        &self,
        raw: &[RawPhase],
        n: usize,
        duration_s: f64,
    ) -> Result<Vec<Phase>, ScenarioError> {
        if raw.is_empty() {
            return Err(self.invalid("phases", "[]", "need at least one phase"));
        }
        if raw.len() > bounds::MAX_PHASES {
            return Err(self.invalid(
                "phases",
                format!("{} phases", raw.len()),
                format!("at most {}", bounds::MAX_PHASES),
            ));
        }
        let mut out: Vec<Phase> = Vec::with_capacity(raw.len());
        for (k, p) in raw.iter().enumerate() {
            let f = |s: &str| format!("phases[{k}].{s}");
            if !p.start_s.is_finite() {
                return Err(self.invalid(f("start_s"), p.start_s.to_string(), "must be finite"));
            }
            if k == 0 && p.start_s != 0.0 {
                return Err(self.invalid(
                    f("start_s"),
                    p.start_s.to_string(),
                    "the first phase starts at 0 s",
                ));
            }
            if let Some(prev) = out.last() {
                if p.start_s <= prev.start_s {
                    return Err(self.invalid(
                        f("start_s"),
                        p.start_s.to_string(),
                        format!(
                            "must be after the previous phase's start ({} s)",
                            prev.start_s
                        ),
                    ));
                }
            }
            if p.start_s >= duration_s {
                return Err(self.invalid(
                    f("start_s"),
                    p.start_s.to_string(),
                    format!("must be before duration_s ({duration_s} s)"),
                ));
            }
            let reference = self.vec6(&f("reference"), &p.reference)?;
            self.bounded6(
                &f("reference"),
                &reference,
                bounds::MAX_POSITION_M,
                bounds::MAX_ANGLE_RAD,
            )?;
            let velocity = match &p.velocity {
                Some(v) => self.vec6(&f("velocity"), v)?,
                None => [0.0; CHANNELS],
            };
            self.bounded6(
                &f("velocity"),
                &velocity,
                bounds::MAX_SPEED_MPS,
                bounds::MAX_RATE_RADPS,
            )?;
            let offsets = self.offsets(&f("offsets"), &p.offsets, n)?;
            for (i, h) in offsets.iter().enumerate() {
                self.bounded6(
                    &format!("{}[{i}]", f("offsets")),
                    h,
                    bounds::MAX_POSITION_M,
                    bounds::MAX_ANGLE_RAD,
                )?;
            }
            out.push(Phase {
                name: p.name.clone().unwrap_or_else(|| format!("phase {}", k + 1)),
                start_s: p.start_s,
                end_s: duration_s,
                reference,
                velocity,
                offsets,
            });
        }
        for k in 1..out.len() {
            out[k - 1].end_s = out[k].start_s;
        }
        // A moving reference must stay within the bounds up to its phase's end.
        for (k, p) in out.iter().enumerate() {
            let end = p.reference_at(p.end_s);
            self.bounded6(&format!("phases[{k}].velocity"), &end, bounds::MAX_POSITION_M, bounds::MAX_ANGLE_RAD).map_err(|_| {
                self.invalid(
                    format!("phases[{k}].velocity"),
                    show(&p.velocity),
                    format!("the reference reaches {} at the phase end ({} s), beyond +-{} m / +-{} rad", show(&end), p.end_s, bounds::MAX_POSITION_M, bounds::MAX_ANGLE_RAD),
                )
            })?;
        }
        Ok(out)
    }
}
