//! Scenario files: the serde mirror of the TOML file (stage 1, `raw`, unknown fields rejected)
//! and the validated [`Scenario`] with derived values (Laplacian, K = L + P_G, discretised
//! controller, ports) (stage 2, `validate`). Every error ([`ScenarioError`], `errors`) names the
//! file, the field (dotted path) and the value. This module is the public face: the validated
//! types, [`load`] and [`parse`].
//!
//! Frames: positions NED (x north, y east, z down) in m, attitude roll/pitch/yaw in rad, time in
//! s. Agents are numbered 1..=N in files (agent k is MAVLink sysid k); 0-based in code.
//! `scenarios/README.md` documents every field.

use crate::control::controller::{Discretisation, FormationController};
use crate::graph::Graph;
use crate::linear::Channels;
use crate::plant::CHANNELS;
use nalgebra::DMatrix;
use std::path::{Path, PathBuf};

pub use crate::plant::CHANNEL_NAMES;

mod errors;
mod raw;
mod validate;

use errors::toml_error;
pub use errors::ScenarioError;
use raw::RawScenario;
pub use validate::bounds;
use validate::Validator;

/// How the linear plant is simulated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Simulation {
    /// Continuous closed loop (continuous controller), matrix exponential per output sample.
    Exact,
    /// Discrete controller at `rate_hz`, plant ZOH-discretised at the same step.
    Sampled,
}

/// SITL fleet settings (`[plant]` with `kind = "sitl"`).
#[derive(Debug, Clone, PartialEq)]
pub struct SitlSpec {
    /// `sitl` executable; `None` means "beside the offboard executable".
    pub binary: Option<PathBuf>,
    /// Vehicle i sends its API link to api_base_port + i (PX4: 14540).
    pub api_base_port: u16,
    /// Vehicle i binds bind_base_port + i (PX4: 14580).
    pub bind_base_port: u16,
    /// Vehicle i binds its GCS link on gcs_bind_base_port + i (PX4: 18570).
    pub gcs_bind_base_port: u16,
    /// Take-off altitude above home, m (positive up; NED z = -takeoff_alt_m).
    pub takeoff_alt_m: f64,
    /// Steady wind, NED, m/s.
    pub wind_ned_mps: [f64; 3],
    /// Injected datagram loss on every link (API and GCS, both directions), percent 0..100;
    /// passed to `sitl` as --api-loss / --gcs-loss.
    pub link_loss_pct: f64,
    /// Injected one-way latency on every link, ms (--api-latency / --gcs-latency).
    pub link_latency_ms: f64,
    /// Injected jitter on every link, ms: delay uniform in latency +- jitter (--*-jitter).
    pub link_jitter_ms: f64,
    /// Seed of the injected-fault streams (--fault-seed); `None` is sitl's default.
    pub link_fault_seed: Option<u32>,
    /// How often each set-up request (COMMAND_LONG, PARAM_SET, SET_MESSAGE_INTERVAL) is sent
    /// before the set-up gives up on a vehicle (`FleetConfig::command_tries`); default
    /// [`bounds::DEFAULT_COMMAND_TRIES`], more for links with heavy loss.
    pub command_tries: u32,
    /// The true plant's mass as a multiple of the model mass the vehicles' SMC uses (sitl's
    /// SIM_MASS_SCALE, set on every vehicle before take-off); 1 = no mismatch.
    pub mass_scale: f64,
    /// The same for the inertia (SIM_INERT_SCALE).
    pub inertia_scale: f64,
    /// Sensor profile of every vehicle (`sitl --profile`): `ideal`, `vision` or `gnss`; `None`
    /// is sitl's default (`ideal`).
    pub profile: Option<String>,
    /// MAVLink 2 signing key file (32 raw bytes or 64 hex characters; relative paths from the
    /// scenario's directory) and the key read from it at load. When set, the runner starts
    /// `sitl --signing-key FILE --require-signing`, signs its own frames and drops every
    /// unsigned or badly signed frame it receives (counted; docs/hardening.md).
    pub signing_key: Option<(PathBuf, proto::SigningKey)>,
    /// The fleet the runner starts writes one ULog per vehicle into the run folder (sitl --ulog).
    pub ulog: bool,
    /// `link = "fleet"`: the runner starts `sitl --fleet-link` and flies every vehicle's API
    /// link over one socket pair (docs/fleet-link.md): sitl's fleet socket at
    /// `bind_base_port`, ours at `api_base_port`. `"ports"` (default): one socket per vehicle.
    pub fleet_link: bool,
}

/// The plant a scenario flies.
#[derive(Debug, Clone, PartialEq)]
pub enum PlantKind {
    /// The channels' linear model (`plant.model`).
    Linear {
        /// Exact or sampled simulation.
        simulation: Simulation,
    },
    /// SITL vehicles over MAVLink.
    Sitl(SitlSpec),
}

/// The scenario's `[plant]`.
#[derive(Debug, Clone)]
pub struct PlantSpec {
    /// Linear model or SITL vehicles.
    pub kind: PlantKind,
    /// Plant channel models: the simulated plant for `linear`, the nominal model used by the
    /// analysis for `sitl` (may be absent there).
    pub model: Option<Channels>,
}

impl PlantSpec {
    /// "linear" or "sitl".
    pub fn kind_name(&self) -> &'static str {
        match self.kind {
            PlantKind::Linear { .. } => "linear",
            PlantKind::Sitl(_) => "sitl",
        }
    }
}

/// The scenario's `[controller]`.
#[derive(Debug, Clone)]
pub struct ControllerSpec {
    /// Network gain β.
    pub beta: f64,
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// Send the reference velocity as feed-forward.
    pub feedforward: bool,
    /// How the channels are discretised at the control rate.
    pub discretisation: Discretisation,
    /// n1..n6 (x, y, z, roll, pitch, yaw).
    pub channels: Channels,
}

/// One phase: reference r(t) = reference + velocity (t - start_s), offsets h_i, all NED.
#[derive(Debug, Clone, PartialEq)]
pub struct Phase {
    /// Phase name.
    pub name: String,
    /// Start (s).
    pub start_s: f64,
    /// End (s).
    pub end_s: f64,
    /// r at the phase start.
    pub reference: [f64; CHANNELS],
    /// Velocity of r.
    pub velocity: [f64; CHANNELS],
    /// Offsets h_i per agent.
    pub offsets: Vec<[f64; CHANNELS]>,
}

impl Phase {
    /// r(t) within this phase.
    pub fn reference_at(&self, t: f64) -> [f64; CHANNELS] {
        let mut r = self.reference;
        for (rc, vc) in r.iter_mut().zip(&self.velocity) {
            *rc += vc * (t - self.start_s);
        }
        r
    }
}

/// The run's own pass/fail criteria (exit code 1 when one fails).
#[derive(Debug, Clone, PartialEq)]
pub struct Checks {
    /// Every phase's max position error over its last second must be at most this, m.
    pub final_max_error_m: f64,
    /// Agents must keep at least this distance, m (None: not checked).
    pub min_separation_m: Option<f64>,
    /// The settling band is max(2 % of the phase's largest initial error, this), m: a phase
    /// that starts already in formation (only the velocity changes) counts as settled while
    /// its errors stay below this floor.
    pub settling_floor_m: f64,
}

/// What the runner does when a vehicle stops answering (SITL), and what the vehicles do when
/// the runner stops (their offboard-loss failsafe). Times in scenario (simulation) seconds.
#[derive(Debug, Clone, PartialEq)]
pub struct Faults {
    /// Telemetry older than this: the agent is stale. Its setpoint is frozen and its
    /// neighbours use its last known output.
    pub stale_after_s: f64,
    /// Telemetry older than this: the agent is lost and dropped from the graph; Property 1 is
    /// re-checked on the agents left (> stale_after_s).
    pub drop_after_s: f64,
    /// COM_OBL_LAND_T given to every vehicle: after the runner went silent the vehicles hold
    /// position this long, then land. None leaves the vehicle's own value (default 0: hold).
    pub offboard_loss_land_s: Option<f64>,
}

/// Default for [`Faults::stale_after_s`], s.
pub const DEFAULT_STALE_AFTER_S: f64 = 0.5;
/// Default for [`Faults::drop_after_s`], s.
pub const DEFAULT_DROP_AFTER_S: f64 = 3.0;

/// Default for [`Checks::settling_floor_m`], m.
pub const DEFAULT_SETTLING_FLOOR_M: f64 = 0.01;

/// Default for [`Checks::final_max_error_m`], m.
pub const DEFAULT_FINAL_MAX_ERROR_M: f64 = 0.25;

/// A validated scenario with its derived values.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The file it was loaded from.
    pub file: PathBuf,
    /// Scenario name.
    pub name: String,
    /// What it is for.
    pub description: String,
    /// Seed of every random stream.
    pub seed: u64,
    /// Sim seconds per wall second.
    pub speedup: f64,
    /// `lockstep = true` (or `offboard run --lockstep`): a SITL fleet's clock advances one
    /// control period at a time, granted by the runner (docs/lockstep.md); `speedup` is then
    /// unused. The linear plant is simulated as fast as the CPU allows either way.
    pub lockstep: bool,
    /// Length of the run (s).
    pub duration_s: f64,
    /// Logging rate (Hz).
    pub log_hz: f64,
    /// Spawn points, NED, m.
    pub spawn: Vec<[f64; 3]>,
    /// The communication graph.
    pub graph: Graph,
    /// Its Laplacian L.
    pub laplacian: DMatrix<f64>,
    /// K = L + P_G (Property 1: K > 0, checked).
    pub k_matrix: DMatrix<f64>,
    /// The plant.
    pub plant: PlantSpec,
    /// The controller.
    pub controller: ControllerSpec,
    /// The controller discretised at rate_hz, one agent controller per vehicle.
    pub discrete_controller: FormationController,
    /// The phases, in time order.
    pub phases: Vec<Phase>,
    /// What the run must achieve.
    pub checks: Checks,
    /// Fault settings (stale limits, link faults).
    pub faults: Faults,
    /// Where each agent's process finds its vehicle and its neighbours in a per-agent
    /// deployment (`offboard run --agent k`); defaults for one machine.
    pub deployment: Deployment,
}

/// The lockstep clock period for a control rate: 1000 / rate_hz ms, which must be a whole
/// number (the grant travels in SYSTEM_TIME.time_boot_ms, in ms).
///
/// # Errors
/// Why the rate does not fit (the caller names the field).
pub fn lockstep_period_ms(rate_hz: f64) -> Result<u32, String> {
    let p = 1000.0 / rate_hz;
    if p.is_finite() && p >= 1.0 && (p - p.round()).abs() < 1e-9 && p <= 60_000.0 {
        Ok(p.round() as u32)
    } else {
        Err(format!("lockstep needs a control period of a whole number of ms (1000 / rate_hz = {p}), e.g. 50 or 100 Hz"))
    }
}

/// Default first port agents listen on for their neighbours' telemetry (agent k: base + k - 1).
pub const DEFAULT_LISTEN_BASE_PORT: u16 = 15540;

/// The per-agent deployment (`[deployment]`): one entry per agent, defaults filled in.
/// Endpoints are kept as validated text (`udpin:HOST:PORT`, `udpout:HOST:PORT`, `HOST:PORT`) and
/// resolved by the runner, so loading a scenario never does a name lookup.
#[derive(Debug, Clone, PartialEq)]
pub struct Deployment {
    /// One entry per agent.
    pub agents: Vec<AgentDeployment>,
}

/// How agent i's process is wired.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentDeployment {
    /// Its own vehicle's API link; None: as the central runner (`udpin:127.0.0.1:` api_base_port + i).
    pub vehicle: Option<String>,
    /// Where its neighbours' telemetry arrives: `udpin:` (forwarded to it) or `udpout:` (a
    /// router it subscribes to with a heartbeat).
    pub listen: String,
    /// `HOST:PORT` addresses its own vehicle's raw datagrams are forwarded to (default: the
    /// `udpin` listen address of each neighbour, wildcard hosts read as 127.0.0.1).
    pub forward: Vec<String>,
}

impl Scenario {
    /// What `offboard analyze` (and `tiltswarm.analyze`) analyses: the plant channel models,
    /// the controller channels n1..n6, K = L + P_G and beta. None when the scenario gives no
    /// plant model (a `sitl` plant without `plant.model`).
    pub fn analysis_input(&self) -> Option<crate::analysis::AnalysisInput> {
        let model = self.plant.model.as_ref()?;
        Some(crate::analysis::AnalysisInput::new(
            model.to_vec(),
            self.controller.channels.to_vec(),
            self.k_matrix.clone(),
            self.controller.beta,
        ))
    }

    /// Number of agents.
    pub fn agents(&self) -> usize {
        self.spawn.len()
    }

    /// Index of the phase active at t.
    pub fn phase_at(&self, t: f64) -> usize {
        self.phases
            .iter()
            .rposition(|p| p.start_s <= t)
            .unwrap_or(0)
    }
}

/// Read and validate a scenario file.
///
/// # Errors
/// [`ScenarioError`] naming the file, the field and the value.
pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
    let src = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
        file: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    parse(&src, path)
}

/// Validate scenario text; `file` names it in errors and anchors relative paths.
///
/// # Errors
/// [`ScenarioError`] naming the file, the field and the value.
pub fn parse(src: &str, file: &Path) -> Result<Scenario, ScenarioError> {
    let raw: RawScenario = toml::from_str(src).map_err(|e| toml_error(src, file, &e))?;
    Validator { file }.scenario(raw)
}
