//! The pure PX4-like autopilot: flight modes, arming, offboard rules, command handling,
//! parameters and telemetry rates. No sockets or clocks: every call takes sim time `now`.
//!
//! [`Autopilot`] is one vehicle's autopilot. The runtime feeds it translated inbound messages and
//! the vehicle state ([`NavInput`]), steps it with [`Autopilot::update`] (which yields the
//! [`Target`] for the inner loop), and sends what it asks for (ACKs, [`OneShot`] replies,
//! [`Event`]s as STATUSTEXT, streams from each link's [`RateScheduler`]).
//! [`FlightLogger`] turns the same state into PX4-shaped ULog topics (`sitl --ulog`).
//!
//! ```
//! use sitl::autopilot::{Autopilot, Config, Home, NavInput};
//! use proto::types::{Command, CommandResult};
//! let home = Home { p_n: [0.0; 3], yaw: 0.0, lat_deg: 47.0, lon_deg: 8.0, alt_amsl_m: 488.0 };
//! let nav = NavInput { on_ground: true, ..NavInput::default() };
//! let mut ap = Autopilot::new(Config::default(), home, &nav, 2, 0.0);
//! for k in 0..400 { ap.update(k as f64 * 1e-3, &nav); } // landing detector settles
//! let r = ap.handle_command(0.4, 0, &Command::ArmDisarm { arm: true, force: false }, &nav);
//! assert_eq!(r.result, CommandResult::Accepted);
//! assert!(ap.commander().armed());
//! ```

pub mod bridge;
pub mod commander;
pub mod logger;
pub mod mission;
pub mod params;
pub mod telemetry;

pub use commander::{
    Commander, Event, Home, LandedState, NavInput, SetpointReject, Severity, Target,
    GF_HOLD_INSIDE_M, MAV_TYPE_GCS,
};
pub use logger::{FlightLogger, LogIdentity, LogInput, LogProfile};
pub use mission::{MissionMsg, MissionProtocol, MissionReply, MissionStore};
pub use params::{
    ApConfig, Config, FaultParams, ParamChange, ParamDef, ParamGroup, ParamSetError, ParamTable,
    PlantMismatch, PosFigures, SensorConfig,
};
pub use telemetry::{IntervalError, RateScheduler, Stream};

use proto::types::{
    AttitudeTarget, Command, CommandResult, FlightMode, ParamValue, PositionTarget, SetpointFrame,
};

/// AUTOPILOT_VERSION message id (REQUEST_MESSAGE / REQUEST_AUTOPILOT_CAPABILITIES).
pub const MSG_AUTOPILOT_VERSION: u32 = 148;
/// MESSAGE_INTERVAL message id.
pub const MSG_MESSAGE_INTERVAL: u32 = 244;

/// A message to send once, on the link the request came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OneShot {
    /// One message of a stream (REQUEST_MESSAGE of a streamed id).
    Stream(Stream),
    /// AUTOPILOT_VERSION.
    AutopilotVersion,
    /// MESSAGE_INTERVAL answering GET/SET_MESSAGE_INTERVAL.
    MessageInterval {
        /// The stream's message id.
        message_id: u32,
        /// Its interval (us); -1 disabled.
        interval_us: i64,
    },
}

/// The answer to one command: the COMMAND_ACK result and what to send after it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandReply {
    /// MAV_RESULT of the COMMAND_ACK.
    pub result: CommandResult,
    /// A message to send after the ACK, if any.
    pub then: Option<OneShot>,
}

impl CommandReply {
    fn just(result: CommandResult) -> Self {
        CommandReply { result, then: None }
    }
}

/// One vehicle's autopilot: commander + parameter table + one rate scheduler per link.
#[derive(Debug, Clone)]
pub struct Autopilot {
    commander: Commander,
    params: ParamTable,
    links: Vec<RateScheduler>,
    extra_events: Vec<Event>,
    mission: MissionProtocol,
    /// The estimator was reported failed and the failsafe raised (cleared when it recovers).
    estimator_failed: bool,
}

impl Autopilot {
    /// `n_links` rate schedulers (API and GCS), default rates, first due at `now`.
    pub fn new(config: Config, home: Home, nav: &NavInput, n_links: usize, now: f64) -> Self {
        Autopilot {
            commander: Commander::new(home, nav),
            params: ParamTable::new(config),
            links: (0..n_links).map(|_| RateScheduler::new(now)).collect(),
            extra_events: Vec::new(),
            mission: MissionProtocol::default(),
            estimator_failed: false,
        }
    }

    /// The mission microservice (feed it the mission messages, with wall-clock seconds).
    pub fn mission_mut(&mut self) -> &mut MissionProtocol {
        &mut self.mission
    }

    /// The mission protocol and its stored plans.
    pub fn mission(&self) -> &MissionProtocol {
        &self.mission
    }

    /// Hands completed uploads and clears to the commander (call after feeding the protocol).
    pub fn apply_plan_changes(&mut self, now: f64, nav: &NavInput) {
        let changes = self.mission.take_changes();
        if changes.is_empty() {
            return;
        }
        let ap = self.params.config().ap.clone();
        for c in changes {
            if c.mission_type == proto::types::mission_type::MISSION {
                let items = self.mission.store().mission.clone();
                self.commander.set_plan(now, items, c.current, nav, &ap);
            } else if c.mission_type == proto::types::mission_type::FENCE {
                let h = *self.commander.home();
                let zones = mission::fence_zones(
                    &self.mission.store().fence,
                    h.p_n,
                    h.lat_deg,
                    h.lon_deg,
                    h.alt_amsl_m,
                );
                self.commander.set_fence_zones(zones);
            }
        }
    }

    /// MISSION_SET_CURRENT.
    pub fn set_mission_current(&mut self, seq: u16) -> bool {
        self.commander.set_mission_current(seq)
    }

    /// MISSION_ITEM_REACHED to send since the last call.
    pub fn take_reached(&mut self) -> Vec<u16> {
        self.commander.take_reached()
    }

    /// MISSION_CURRENT changed since the last call.
    pub fn take_mission_current_changed(&mut self) -> bool {
        self.commander.take_mission_current_changed()
    }

    /// The flight-mode state machine.
    pub fn commander(&self) -> &Commander {
        &self.commander
    }

    /// The parameter table.
    pub fn params(&self) -> &ParamTable {
        &self.params
    }

    /// The configuration the parameters hold.
    pub fn config(&self) -> &Config {
        self.params.config()
    }

    /// The rate scheduler of link `link` (0 API, 1 GCS), if it exists.
    pub fn scheduler_mut(&mut self, link: usize) -> Option<&mut RateScheduler> {
        self.links.get_mut(link)
    }

    /// The pre-arm verdict on the vehicle parameters.
    fn vehicle_check(&self) -> Result<(), String> {
        ParamTable::validate_config(self.params.config()).map_err(|e| format!("PreArm: {e}"))?;
        if !self.params.config().vehicle.can_hover() {
            return Err(
                "PreArm: motors cannot lift the vehicle (ACT_OMEGA_MAX too low)".to_string(),
            );
        }
        Ok(())
    }

    /// Handles one COMMAND_LONG/INT received on `link`. Every call yields exactly one result
    /// (one COMMAND_ACK); handlers are idempotent, so a resent command changes nothing more.
    pub fn handle_command(
        &mut self,
        now: f64,
        link: usize,
        cmd: &Command,
        nav: &NavInput,
    ) -> CommandReply {
        let ap = self.params.config().ap.clone();
        match *cmd {
            Command::ArmDisarm { arm, force } => {
                let check = self.vehicle_check();
                CommandReply::just(self.commander.arm_disarm(now, arm, force, nav, &ap, check))
            }
            Command::SetMode { main, sub } => match FlightMode::from_px4(main, sub) {
                Some(mode) => CommandReply::just(self.commander.set_mode(now, mode, nav, &ap)),
                None => {
                    self.commander_say(
                        Severity::Warning,
                        format!("Mode {main}.{sub} not supported"),
                    );
                    CommandReply::just(CommandResult::Denied)
                }
            },
            Command::Takeoff { alt_amsl_m } => {
                CommandReply::just(self.commander.takeoff(now, alt_amsl_m, nav, &ap))
            }
            Command::Land => CommandReply::just(self.commander.land(now, nav, &ap)),
            Command::ReturnToLaunch => {
                CommandReply::just(self.commander.set_mode(now, FlightMode::AutoRtl, nav, &ap))
            }
            Command::MissionStart { first } => {
                if first > 0 && !self.commander.set_mission_current(first) {
                    return CommandReply::just(CommandResult::Denied);
                }
                CommandReply::just(
                    self.commander
                        .set_mode(now, FlightMode::AutoMission, nav, &ap),
                )
            }
            Command::SetMissionCurrent { seq } => {
                CommandReply::just(if self.commander.set_mission_current(seq) {
                    CommandResult::Accepted
                } else {
                    CommandResult::Denied
                })
            }
            Command::SetMessageInterval {
                message_id,
                interval_us,
            } => match self.links.get_mut(link) {
                Some(s) => match s.set_interval_us(now, message_id, interval_us) {
                    Ok(()) => CommandReply::just(CommandResult::Accepted),
                    Err(_) => CommandReply::just(CommandResult::Denied),
                },
                None => CommandReply::just(CommandResult::Failed),
            },
            Command::GetMessageInterval { message_id } => {
                let interval_us = self
                    .links
                    .get(link)
                    .map_or(0, |s| s.interval_us(message_id));
                CommandReply {
                    result: CommandResult::Accepted,
                    then: Some(OneShot::MessageInterval {
                        message_id,
                        interval_us,
                    }),
                }
            }
            Command::RequestMessage { message_id, .. } => {
                let then = if message_id == MSG_AUTOPILOT_VERSION {
                    Some(OneShot::AutopilotVersion)
                } else {
                    Stream::from_message_id(message_id).map(OneShot::Stream)
                };
                match then {
                    Some(t) => CommandReply {
                        result: CommandResult::Accepted,
                        then: Some(t),
                    },
                    None => CommandReply::just(CommandResult::Denied),
                }
            }
            Command::Unsupported => CommandReply::just(CommandResult::Unsupported),
        }
    }

    fn commander_say(&mut self, severity: Severity, text: String) {
        self.extra_events.push(Event::StatusText { severity, text });
    }

    /// SET_MODE (#11): the full PX4 custom_mode, no ACK (QGC's PX4 path).
    pub fn set_mode_message(
        &mut self,
        now: f64,
        custom_mode: u32,
        nav: &NavInput,
    ) -> CommandResult {
        let ap = self.params.config().ap.clone();
        match FlightMode::from_custom_mode(custom_mode) {
            Some(mode) => self.commander.set_mode(now, mode, nav, &ap),
            None => CommandResult::Denied,
        }
    }

    /// SET_POSITION_TARGET_LOCAL_NED.
    ///
    /// # Errors
    /// [`SetpointReject`] when not applied (counted, announced once).
    pub fn on_position_target(
        &mut self,
        now: f64,
        frame: SetpointFrame,
        sp: &PositionTarget,
        nav: &NavInput,
    ) -> Result<(), SetpointReject> {
        let ap = self.params.config().ap.clone();
        let mut sp = *sp;
        if frame == SetpointFrame::BodyNed {
            // BODY_NED: velocity/acceleration are in the body-yaw frame; position is ignored
            // (MAVLINK_CLIENTS.md §3.3).
            let (s, c) = nav.euler[2].sin_cos();
            let rot = |v: [f64; 3]| [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]];
            sp.position = None;
            sp.velocity = sp.velocity.map(rot);
            sp.acceleration = sp.acceleration.map(rot);
        }
        self.commander.on_position_target(now, &sp, &ap)
    }

    /// Counts and announces a setpoint the receiver refused.
    pub fn note_rejected_setpoint(&mut self, why: SetpointReject) {
        self.commander.note_rejected(why);
    }

    /// SET_ATTITUDE_TARGET.
    ///
    /// # Errors
    /// [`SetpointReject`] when not applied.
    pub fn on_attitude_target(
        &mut self,
        now: f64,
        sp: &AttitudeTarget,
    ) -> Result<(), SetpointReject> {
        self.commander.on_attitude_target(now, sp)
    }

    /// PARAM_SET. Returns the index to echo in PARAM_VALUE (the new value on success, the old
    /// one on a refused write; `None` for an unknown name, which gets only a STATUSTEXT) and the
    /// change, if any, that the runtime must apply to the vehicle.
    pub fn param_set(
        &mut self,
        name: &str,
        value: ParamValue,
    ) -> (Option<usize>, Option<ParamChange>) {
        match self.params.set(name, value) {
            Ok(change) => (Some(change.index), Some(change)),
            Err(e) => {
                self.extra_events.push(Event::StatusText {
                    severity: Severity::Warning,
                    text: format!("Param set refused: {e}"),
                });
                (self.params.index_of(name), None)
            }
        }
    }

    /// HEARTBEAT from a peer on `link` (`mav_type` = its HEARTBEAT.type): GCS heartbeats
    /// (MAV_TYPE_GCS) drive the COM_DL_LOSS_T / NAV_DLL_ACT data-link-loss failsafe.
    pub fn on_heartbeat(&mut self, now: f64, link: usize, mav_type: u8) {
        self.commander.on_heartbeat(now, link, mav_type);
    }

    /// One physics tick of the autopilot: yields the inner loop's setpoint.
    pub fn update(&mut self, now: f64, nav: &NavInput) -> Target {
        let ap = &self.params.config().ap;
        self.commander.update(now, nav, ap)
    }

    /// The estimator's verdict after a step (`None`: fine). A failure raises the land failsafe
    /// once; a recovery is announced and re-arms the check.
    pub fn on_estimator(&mut self, now: f64, failure: Option<&str>, nav: &NavInput) {
        match (failure, self.estimator_failed) {
            (Some(why), false) => {
                self.estimator_failed = true;
                self.commander_say(Severity::Critical, format!("Estimator: {why}"));
                let ap = self.params.config().ap.clone();
                self.commander.estimator_failsafe(now, nav, &ap, why);
            }
            (None, true) => {
                self.estimator_failed = false;
                self.commander_say(
                    Severity::Notice,
                    "Estimator: position valid again".to_string(),
                );
            }
            _ => {}
        }
    }

    /// STATUSTEXT events since the last call.
    pub fn take_events(&mut self) -> Vec<Event> {
        let mut e = self.commander.take_events();
        e.append(&mut self.extra_events);
        e
    }
}
