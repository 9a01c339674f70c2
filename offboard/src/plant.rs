//! The channel and plant vocabulary every layer shares: the six channels of an agent, their
//! names, and the [`Plant`] seam the control loop talks to (a linear network, a SITL fleet, or
//! one agent's share of a fleet). It depends on nothing else in the crate, so the scenario,
//! the controller, the linear model and the runner can all use it without a module cycle.
//! docs/architecture.md shows where it sits in the data flow.

use std::fmt;

/// Channels per agent: x, y, z (NED, m), roll, pitch, yaw (rad).
pub const CHANNELS: usize = 6;

/// A per-plant failure while running.
#[derive(Debug, Clone, PartialEq)]
pub enum PlantError {
    /// The plant was asked for an instant it cannot produce.
    Timing(String),
    /// A vehicle stopped answering (SITL).
    Lost {
        /// The agent.
        agent: usize,
        /// Why it was lost.
        reason: String,
    },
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
    /// Number of agents.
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
    /// Link health of agent i as of the last [`Plant::observe`] (a simulated plant: fresh).
    fn health(&self, _i: usize) -> AgentHealth {
        AgentHealth::FRESH
    }
    /// Agent i was dropped from the formation: stop sending it setpoints (its own failsafe
    /// takes over).
    fn release(&mut self, _i: usize) {}
    /// The true outputs of every agent as of the last [`Plant::observe`], when the plant knows
    /// them apart from what it reports (a SITL fleet flying on its estimate); `None` otherwise.
    fn truth(&self) -> Option<Vec<[f64; CHANNELS]>> {
        None
    }
}

/// Channel names in file order: n1..n6 of the controller, (13)-(18) of the plant.
pub const CHANNEL_NAMES: [&str; CHANNELS] = ["x", "y", "z", "roll", "pitch", "yaw"];

/// What the plant knows about one agent's link at the last observation.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentHealth {
    /// Scenario seconds since the last telemetry from this agent (infinite: never heard).
    pub age_s: f64,
    /// A reason the agent cannot be flown any more although it answers (left OFFBOARD, ...).
    pub failure: Option<String>,
}

impl AgentHealth {
    /// A simulated agent: always fresh.
    pub const FRESH: AgentHealth = AgentHealth {
        age_s: 0.0,
        failure: None,
    };
}
