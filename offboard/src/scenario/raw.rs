//! Stage 1 of a scenario: the serde mirror of the TOML file as written (unknown fields
//! rejected, every field optional that the file may leave out). Nothing here judges a value;
//! [`super::validate`] does.

use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawScenario {
    pub(super) name: String,
    #[serde(default)]
    pub(super) description: Option<String>,
    #[serde(default)]
    pub(super) seed: u64,
    #[serde(default)]
    pub(super) speedup: Option<f64>,
    #[serde(default)]
    pub(super) lockstep: bool,
    pub(super) duration_s: f64,
    #[serde(default)]
    pub(super) log_hz: Option<f64>,
    pub(super) agents: RawAgents,
    pub(super) graph: RawGraph,
    pub(super) plant: RawPlant,
    pub(super) controller: RawController,
    pub(super) phases: Vec<RawPhase>,
    #[serde(default)]
    pub(super) checks: Option<RawChecks>,
    #[serde(default)]
    pub(super) faults: Option<RawFaults>,
    #[serde(default)]
    pub(super) deployment: Option<RawDeployment>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDeployment {
    #[serde(default)]
    pub(super) listen_base_port: Option<u16>,
    #[serde(default)]
    pub(super) agents: Option<Vec<RawAgentDeployment>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawAgentDeployment {
    pub(super) agent: i64,
    #[serde(default)]
    pub(super) vehicle: Option<String>,
    #[serde(default)]
    pub(super) listen: Option<String>,
    #[serde(default)]
    pub(super) forward: Option<Vec<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFaults {
    #[serde(default)]
    pub(super) stale_after_s: Option<f64>,
    #[serde(default)]
    pub(super) drop_after_s: Option<f64>,
    #[serde(default)]
    pub(super) offboard_loss_land_s: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawChecks {
    #[serde(default)]
    pub(super) final_max_error_m: Option<f64>,
    #[serde(default)]
    pub(super) min_separation_m: Option<f64>,
    #[serde(default)]
    pub(super) settling_floor_m: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawAgents {
    pub(super) count: usize,
    #[serde(default)]
    pub(super) spawn: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    pub(super) spacing_m: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawGraph {
    #[serde(default)]
    pub(super) kind: Option<String>,
    #[serde(default)]
    pub(super) weight: Option<f64>,
    #[serde(default)]
    pub(super) edges: Option<Vec<Vec<f64>>>,
    pub(super) pinning: Vec<f64>,
}

#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTf {
    #[serde(default)]
    pub(super) num: Option<Vec<f64>>,
    #[serde(default)]
    pub(super) den: Option<Vec<f64>>,
    #[serde(default)]
    pub(super) gain: Option<f64>,
    #[serde(default)]
    pub(super) zeros: Option<Vec<f64>>,
    #[serde(default)]
    pub(super) poles: Option<Vec<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPlant {
    pub(super) kind: String,
    #[serde(default)]
    pub(super) simulation: Option<String>,
    #[serde(default)]
    pub(super) model: Option<String>,
    #[serde(default)]
    pub(super) x: Option<RawTf>,
    #[serde(default)]
    pub(super) y: Option<RawTf>,
    #[serde(default)]
    pub(super) z: Option<RawTf>,
    #[serde(default)]
    pub(super) roll: Option<RawTf>,
    #[serde(default)]
    pub(super) pitch: Option<RawTf>,
    #[serde(default)]
    pub(super) yaw: Option<RawTf>,
    #[serde(default)]
    pub(super) sitl: Option<RawSitl>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawModelFile {
    #[serde(default)]
    pub(super) description: Option<String>,
    /// What `offboard identify` records beside the channels (state space, NI certificate,
    /// fit %, settings); not part of the plant, so not validated here.
    #[serde(default)]
    pub(super) identification: Option<toml::Table>,
    pub(super) x: RawTf,
    pub(super) y: RawTf,
    pub(super) z: RawTf,
    pub(super) roll: RawTf,
    pub(super) pitch: RawTf,
    pub(super) yaw: RawTf,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSitl {
    #[serde(default)]
    pub(super) binary: Option<String>,
    #[serde(default)]
    pub(super) api_base_port: Option<u16>,
    #[serde(default)]
    pub(super) bind_base_port: Option<u16>,
    #[serde(default)]
    pub(super) gcs_bind_base_port: Option<u16>,
    #[serde(default)]
    pub(super) takeoff_alt_m: Option<f64>,
    #[serde(default)]
    pub(super) wind_ned_mps: Option<Vec<f64>>,
    #[serde(default)]
    pub(super) link_loss_pct: Option<f64>,
    #[serde(default)]
    pub(super) link_latency_ms: Option<f64>,
    #[serde(default)]
    pub(super) link_jitter_ms: Option<f64>,
    #[serde(default)]
    pub(super) link_fault_seed: Option<u32>,
    #[serde(default)]
    pub(super) command_tries: Option<u32>,
    #[serde(default)]
    pub(super) mass_scale: Option<f64>,
    #[serde(default)]
    pub(super) inertia_scale: Option<f64>,
    pub(super) profile: Option<String>,
    pub(super) signing_key: Option<String>,
    pub(super) ulog: Option<bool>,
    pub(super) link: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawController {
    pub(super) beta: f64,
    pub(super) rate_hz: f64,
    #[serde(default)]
    pub(super) feedforward: bool,
    #[serde(default)]
    pub(super) discretisation: Option<String>,
    #[serde(default)]
    pub(super) prewarp_hz: Option<f64>,
    #[serde(default, alias = "n1")]
    pub(super) x: Option<RawTf>,
    #[serde(default, alias = "n2")]
    pub(super) y: Option<RawTf>,
    #[serde(default, alias = "n3")]
    pub(super) z: Option<RawTf>,
    #[serde(default, alias = "n4")]
    pub(super) roll: Option<RawTf>,
    #[serde(default, alias = "n5")]
    pub(super) pitch: Option<RawTf>,
    #[serde(default, alias = "n6")]
    pub(super) yaw: Option<RawTf>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPhase {
    pub(super) start_s: f64,
    #[serde(default)]
    pub(super) name: Option<String>,
    pub(super) reference: Vec<f64>,
    #[serde(default)]
    pub(super) velocity: Option<Vec<f64>>,
    #[serde(default)]
    pub(super) offsets: Option<toml::Value>,
}
