//! The flight-mode state machine: arming and pre-arm checks, PX4 modes, offboard rules
//! (MAVLINK_CLIENTS.md §3), takeoff/land/hold setpoint generation, landing detection with
//! COM_DISARM_LAND auto-disarm, the failsafes (offboard loss COM_OBL_RC_ACT, GCS data-link loss
//! COM_DL_LOSS_T / NAV_DLL_ACT / COM_DLL_EXCEPT, geofence breach GF_ACTION) and the geofence.
//!
//! Pure: every entry point takes `now` (sim time, s) and the vehicle's [`NavInput`].

use super::mission::{
    inside_zones, mission_state, FenceZone, FlightLimits, Return, ReturnPhase, Runner, RunnerCtx,
};
use super::params::{dll_act, dll_except, gf_act, ApConfig};
use proto::attitude::{euler_from_quat, euler_rates};
use proto::types::{
    AttitudeTarget, CommandResult, FlightMode, MissionItem, PositionTarget, SystemStatus,
};
pub use proto::types::{LandedState, Severity};

/// What the autopilot knows about the vehicle (from the core's state): NED, SI, radians.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NavInput {
    /// Position p_n (m, NED).
    pub p_n: [f64; 3],
    /// Velocity v_n (m/s, NED).
    pub v_n: [f64; 3],
    /// Roll, pitch, yaw (ZYX Euler).
    pub euler: [f64; 3],
    /// The vehicle rests on the ground plane.
    pub on_ground: bool,
}

/// The active x_d..psi_d with feed-forward terms: exactly what the inner loop tracks, so the
/// commander hands the core's own `Setpoint` over without a conversion.
pub type Target = crate::core::Setpoint;

/// Home: the NED origin of the local frame is where the vehicle's `home.p_n` is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Home {
    /// Home in the local frame, p_n (m, NED).
    pub p_n: [f64; 3],
    /// Heading at home (rad).
    pub yaw: f64,
    /// Latitude of home (deg).
    pub lat_deg: f64,
    /// Longitude of home (deg).
    pub lon_deg: f64,
    /// Altitude of home AMSL (m).
    pub alt_amsl_m: f64,
}

/// Something to announce on every link.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A STATUSTEXT to send.
    StatusText {
        /// MAV_SEVERITY of the text.
        severity: Severity,
        /// The text.
        text: String,
    },
}

/// Why a setpoint was not applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointReject {
    /// A field the type_mask marks as used is NaN or infinite.
    NonFinite,
    /// Nothing usable (everything ignored, or a zero quaternion).
    Empty,
    /// The position lies outside GF_MAX_HOR_DIST / GF_MAX_VER_DIST from home.
    Geofence,
    /// A value outside what the message allows (e.g. a thrust beyond [-1, 1]).
    OutOfRange,
}

impl std::fmt::Display for SetpointReject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            SetpointReject::NonFinite => "non-finite value",
            SetpointReject::Empty => "no usable field",
            SetpointReject::Geofence => "outside geofence",
            SetpointReject::OutOfRange => "value out of range",
        })
    }
}

impl std::error::Error for SetpointReject {}

#[derive(Debug, Clone, Copy)]
struct PosSp {
    t: f64,
    sp: PositionTarget,
}

#[derive(Debug, Clone, Copy)]
struct AttSp {
    t: f64,
    euler: Option<[f64; 3]>,
    rates_b: Option<[f64; 3]>,
}

/// AUTO.TAKEOFF climb: ramps z from `z0` to `z_target` at MPC_TKO_SPEED from `t0`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Climb {
    xy: [f64; 2],
    yaw: f64,
    z0: f64,
    z_target: f64,
    /// None until armed (the climb starts at arming).
    t0: Option<f64>,
}

/// Time the landed conditions must hold before the vehicle counts as landed (s).
const LAND_DEBOUNCE_S: f64 = 0.3;
/// Speed below which a vehicle on the ground counts as still (m/s).
const LAND_STILL_SPEED: f64 = 0.3;
/// Takeoff is complete within this distance of the target altitude (m).
const TAKEOFF_DONE_M: f64 = 0.1;
/// ... and slower than this vertically (m/s).
const TAKEOFF_DONE_SPEED: f64 = 0.2;
/// AUTO.LAND pushes the setpoint this far below the ground so the vehicle settles on it (m).
const LAND_BELOW_GROUND_M: f64 = 0.3;
/// PX4's force codes for COMPONENT_ARM_DISARM p2.
pub const FORCE_MAGIC: [f64; 2] = [21196.0, 2989.0];
/// HEARTBEAT.type of a ground control station (MAV_TYPE_GCS): the only sender that counts for
/// the data-link detector (an offboard computer's MAV_TYPE_ONBOARD_CONTROLLER does not).
pub const MAV_TYPE_GCS: u8 = 6;
/// A geofence hold point lies this far inside the fence (m), so tracking error at the hold does
/// not breach again; on a fence smaller than twice this, half the fence instead.
pub const GF_HOLD_INSIDE_M: f64 = 0.5;

/// What raised a failsafe: its STATUSTEXT, and whether COM_OBL_LAND_T applies to its hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FailsafeCause {
    OffboardLost,
    GcsLost,
    Geofence,
    /// The estimator diverged or lost position aiding (EKF2_NOAID_TOUT).
    Estimator,
}

impl FailsafeCause {
    fn text(self) -> &'static str {
        match self {
            FailsafeCause::OffboardLost => "offboard lost",
            FailsafeCause::GcsLost => "GCS lost",
            FailsafeCause::Geofence => "geofence",
            FailsafeCause::Estimator => "no valid local position",
        }
    }
}

/// What a failsafe does.
#[derive(Debug, Clone, Copy, PartialEq)]
enum FailsafeAction {
    /// POSCTL at the current position.
    PositionHold,
    /// AUTO.LOITER at the current position.
    Hold,
    /// AUTO.LOITER at the given point (the geofence hold).
    HoldAt([f64; 3]),
    /// AUTO.LAND where the vehicle is.
    Land,
    /// AUTO.RTL.
    Return,
}

/// The commander: mode, arming, and the setpoint it feeds the inner loop.
#[derive(Debug, Clone)]
pub struct Commander {
    mode: FlightMode,
    armed: bool,
    home: Home,
    hold: Target,
    climb: Option<Climb>,
    land_xy_yaw: ([f64; 2], f64),
    land_z_sp: f64,
    pos_sp: Option<PosSp>,
    att_sp: Option<AttSp>,
    /// Offboard position integrated from velocity-only setpoints, and the held yaw.
    of_p: [f64; 3],
    of_yaw: f64,
    landed: bool,
    landed_cond_since: Option<f64>,
    landed_since: Option<f64>,
    taken_off_since_arming: bool,
    rejected_setpoints: u64,
    reject_reported: bool,
    events: Vec<Event>,
    target: Target,
    last_t: f64,
    /// When the offboard-loss failsafe started holding (cleared by any other mode change):
    /// COM_OBL_LAND_T counts from here.
    failsafe_hold_since: Option<f64>,
    /// Sim time of the last GCS HEARTBEAT; None until one is heard (the detector is off until then).
    gcs_last_hb: Option<f64>,
    /// The data link counts as lost (silence > COM_DL_LOSS_T after a GCS was heard).
    gcs_lost: bool,
    /// NAV_DLL_ACT was applied (or had nothing to do) for the current loss.
    dll_handled: bool,
    /// The COM_DLL_EXCEPT exemption was announced for the current loss.
    dll_except_reported: bool,
    /// The vehicle's own position is outside the fence and GF_ACTION has acted on it; cleared
    /// when it is back inside.
    gf_breached: bool,
    /// An OFFBOARD target held at the fence was announced (cleared when the target is inside).
    gf_target_reported: bool,
    /// The failsafe whose action the vehicle is flying (set by [`Commander::failsafe`] and by
    /// COM_OBL_LAND_T's landing; cleared by any other mode change and by disarming): HEARTBEAT
    /// says MAV_STATE_CRITICAL while it is set and the vehicle is armed.
    failsafe_cause: Option<FailsafeCause>,
    /// The stored mission (MISSION_TYPE_MISSION), as the mission protocol last completed it.
    plan: Vec<MissionItem>,
    /// The active mission item, kept across mode changes (PX4 resumes there).
    mission_seq: u16,
    /// The last item was done; entering AUTO.MISSION again starts from item 0.
    mission_finished: bool,
    /// AUTO.MISSION's progress (only while in that mode).
    runner: Option<Runner>,
    /// AUTO.RTL's progress (only while in that mode).
    rtl: Option<Return>,
    /// MISSION_ITEM_REACHED to send, in order.
    reached: Vec<u16>,
    /// MISSION_CURRENT changed since the last [`Commander::take_mission_current_changed`].
    mission_current_changed: bool,
    /// Polygons and circles of the uploaded geofence plan, on top of the GF_MAX_* cylinder.
    fence_zones: Vec<FenceZone>,
}

fn hold_at(p_n: [f64; 3], yaw: f64) -> Target {
    Target {
        p_n,
        euler: [0.0, 0.0, yaw],
        ..Target::default()
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Commander {
    /// Disarmed, in POSCTL, holding the current position.
    pub fn new(home: Home, nav: &NavInput) -> Self {
        let hold = hold_at(nav.p_n, nav.euler[2]);
        Commander {
            mode: FlightMode::Posctl,
            armed: false,
            home,
            hold,
            climb: None,
            land_xy_yaw: ([nav.p_n[0], nav.p_n[1]], nav.euler[2]),
            land_z_sp: nav.p_n[2],
            pos_sp: None,
            att_sp: None,
            of_p: nav.p_n,
            of_yaw: nav.euler[2],
            landed: nav.on_ground,
            landed_cond_since: None,
            landed_since: None,
            taken_off_since_arming: false,
            rejected_setpoints: 0,
            reject_reported: false,
            events: Vec::new(),
            target: hold,
            last_t: 0.0,
            failsafe_hold_since: None,
            gcs_last_hb: None,
            gcs_lost: false,
            dll_handled: true,
            dll_except_reported: false,
            gf_breached: false,
            gf_target_reported: false,
            failsafe_cause: None,
            plan: Vec::new(),
            mission_seq: 0,
            mission_finished: false,
            runner: None,
            rtl: None,
            reached: Vec::new(),
            mission_current_changed: false,
            fence_zones: Vec::new(),
        }
    }

    /// The zones of a new geofence plan (checked with the GF_MAX_* cylinder from now on).
    pub fn set_fence_zones(&mut self, zones: Vec<FenceZone>) {
        self.fence_zones = zones;
    }

    /// A new mission from the protocol (`current` = the item flagged current, if any). In
    /// AUTO.MISSION the vehicle flies on with the new plan from that item (or item 0); an empty
    /// plan there ends the mission in Hold.
    pub fn set_plan(
        &mut self,
        now: f64,
        items: Vec<MissionItem>,
        current: Option<u16>,
        nav: &NavInput,
        cfg: &ApConfig,
    ) {
        self.plan = items;
        self.mission_seq = current
            .filter(|c| usize::from(*c) < self.plan.len())
            .unwrap_or(0);
        self.mission_finished = false;
        self.mission_current_changed = true;
        if self.mode == FlightMode::AutoMission {
            if self.plan.is_empty() {
                self.say(Severity::Warning, "Mission cleared, holding");
                self.enter(now, FlightMode::AutoLoiter, nav, cfg);
            } else {
                self.runner = Some(Runner::new(self.mission_seq, self.target.euler[2]));
            }
        }
    }

    /// MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: false when `seq` is not in the mission.
    pub fn set_mission_current(&mut self, seq: u16) -> bool {
        if usize::from(seq) >= self.plan.len() {
            self.say(Severity::Critical, "WPM: WP CURR CMD: Not in list");
            return false;
        }
        self.mission_seq = seq;
        self.mission_finished = false;
        self.mission_current_changed = true;
        if let Some(r) = self.runner.as_mut() {
            r.set_current(seq);
        }
        true
    }

    /// The stored mission.
    pub fn plan(&self) -> &[MissionItem] {
        &self.plan
    }

    /// MISSION_CURRENT fields: (seq, total, MISSION_STATE).
    pub fn mission_current(&self) -> (u16, u16, u8) {
        let total = self.plan.len().min(usize::from(u16::MAX)) as u16;
        let state = if self.plan.is_empty() {
            mission_state::NO_MISSION
        } else if self.mission_finished {
            mission_state::COMPLETE
        } else if self.mode == FlightMode::AutoMission && self.armed {
            mission_state::ACTIVE
        } else if self.mission_seq > 0 {
            mission_state::PAUSED
        } else {
            mission_state::NOT_STARTED
        };
        (self.mission_seq, total, state)
    }

    /// Items reached since the last call (MISSION_ITEM_REACHED), in order.
    pub fn take_reached(&mut self) -> Vec<u16> {
        std::mem::take(&mut self.reached)
    }

    /// MISSION_CURRENT changed since the last call (send it at once, not only at its rate).
    pub fn take_mission_current_changed(&mut self) -> bool {
        std::mem::replace(&mut self.mission_current_changed, false)
    }

    /// The phase of the active Return (AUTO.RTL), if any.
    pub fn return_phase(&self) -> Option<ReturnPhase> {
        self.rtl.as_ref().map(Return::phase)
    }

    fn limits(&self, cfg: &ApConfig) -> FlightLimits {
        FlightLimits {
            cruise: cfg.xy_cruise.max(0.1),
            v_up: cfg.takeoff_speed,
            v_down: cfg.land_speed,
            // A Return never climbs out of the fence (GF_MAX_VER_DIST less the hold margin).
            rtl_alt: if cfg.gf_max_ver > 0.0 {
                cfg.rtl_return_alt
                    .min((cfg.gf_max_ver - GF_HOLD_INSIDE_M).max(0.5 * cfg.gf_max_ver))
            } else {
                cfg.rtl_return_alt
            },
            land_floor: self.home.p_n[2].max(0.0) + LAND_BELOW_GROUND_M,
        }
    }

    /// The flight mode.
    pub fn mode(&self) -> FlightMode {
        self.mode
    }

    /// Armed.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// Home.
    pub fn home(&self) -> &Home {
        &self.home
    }

    /// The setpoint computed by the last [`Commander::update`].
    pub fn target(&self) -> &Target {
        &self.target
    }

    /// The landing detector says landed (on the ground and still for the debounce time).
    pub fn landed(&self) -> bool {
        self.landed
    }

    /// A GCS was heard and then silent for more than COM_DL_LOSS_T (until it is heard again).
    pub fn data_link_lost(&self) -> bool {
        self.gcs_lost
    }

    /// Sim time of the last GCS HEARTBEAT (None: no GCS heard yet, loss detection off).
    pub fn gcs_last_heartbeat(&self) -> Option<f64> {
        self.gcs_last_hb
    }

    /// The vehicle is outside the geofence and GF_ACTION acted (until it is back inside).
    pub fn geofence_breached(&self) -> bool {
        self.gf_breached
    }

    /// Armed and flying a failsafe's action (offboard loss, GCS data-link loss, geofence
    /// breach), until a mode command or the disarm ends it. A loss that triggers no action
    /// (NAV_DLL_ACT 0, a COM_DLL_EXCEPT mode, GF_ACTION 0/1) is not a failsafe.
    pub fn failsafe_active(&self) -> bool {
        self.armed && self.failsafe_cause.is_some()
    }

    /// HEARTBEAT.system_status as PX4's HEARTBEAT stream sets it: STANDBY disarmed, ACTIVE armed,
    /// CRITICAL armed while a failsafe is active ([`Commander::failsafe_active`]).
    pub fn system_status(&self) -> SystemStatus {
        if !self.armed {
            SystemStatus::Standby
        } else if self.failsafe_active() {
            SystemStatus::Critical
        } else {
            SystemStatus::Active
        }
    }

    /// Setpoints rejected so far (non-finite, empty, outside the geofence).
    pub fn rejected_setpoints(&self) -> u64 {
        self.rejected_setpoints
    }

    /// MAV_LANDED_STATE for EXTENDED_SYS_STATE, from landed, mode and armed.
    pub fn landed_state(&self) -> LandedState {
        match (self.landed, self.mode, self.armed) {
            (true, FlightMode::AutoTakeoff, true) => LandedState::Takeoff,
            (true, _, _) => LandedState::OnGround,
            (false, FlightMode::AutoTakeoff, true) => LandedState::Takeoff,
            (false, FlightMode::AutoLand, true) => LandedState::Landing,
            (false, FlightMode::AutoMission, true)
                if self.runner.as_ref().is_some_and(Runner::landing) =>
            {
                LandedState::Landing
            }
            (false, FlightMode::AutoRtl, true)
                if self.return_phase() == Some(ReturnPhase::Descend) =>
            {
                LandedState::Landing
            }
            (false, _, _) => LandedState::InAir,
        }
    }

    /// Events (STATUSTEXT) since the last call.
    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }

    fn say(&mut self, severity: Severity, text: impl Into<String>) {
        self.events.push(Event::StatusText {
            severity,
            text: text.into(),
        });
    }

    /// True when a valid setpoint (position or attitude) arrived within COM_OF_LOSS_T.
    pub fn offboard_signal(&self, now: f64, cfg: &ApConfig) -> bool {
        let last = self.last_setpoint_time();
        last.is_some_and(|t| now - t <= cfg.of_loss_t)
    }

    fn last_setpoint_time(&self) -> Option<f64> {
        match (self.pos_sp.map(|p| p.t), self.att_sp.map(|a| a.t)) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        }
    }

    /// Counts a setpoint the receiver already refused (e.g. a NaN in a used field), and
    /// announces it once, like the ones refused here.
    pub fn note_rejected(&mut self, why: SetpointReject) {
        let _ = self.reject(why);
    }

    fn reject(&mut self, why: SetpointReject) -> Result<(), SetpointReject> {
        self.rejected_setpoints += 1;
        if !self.reject_reported {
            self.reject_reported = true;
            let n = self.rejected_setpoints;
            // Short enough for one STATUSTEXT frame (50 chars): pymavlink does not reassemble.
            self.say(
                Severity::Warning,
                format!("Setpoint rejected ({why}), {n} so far"),
            );
        }
        Err(why)
    }

    fn in_geofence(&self, p: [f64; 3], cfg: &ApConfig) -> bool {
        let dn = p[0] - self.home.p_n[0];
        let de = p[1] - self.home.p_n[1];
        let up = self.home.p_n[2] - p[2];
        (cfg.gf_max_hor <= 0.0 || dn.hypot(de) <= cfg.gf_max_hor)
            && (cfg.gf_max_ver <= 0.0 || up <= cfg.gf_max_ver)
            && inside_zones(&self.fence_zones, [p[0], p[1]])
    }

    /// `p` limited to the fence shrunk by the hold margin (radius R', height H' below): the
    /// fence is a cylinder over home, a product of a disk and an interval, so the nearest point
    /// of it is the per-part projection; a point already inside R', H' is returned unchanged.
    fn clamp_inside(&self, p: [f64; 3], cfg: &ApConfig) -> [f64; 3] {
        let inner = |max: f64| (max - GF_HOLD_INSIDE_M).max(0.5 * max);
        let mut q = p;
        if cfg.gf_max_hor > 0.0 {
            let (dn, de) = (p[0] - self.home.p_n[0], p[1] - self.home.p_n[1]);
            let r = dn.hypot(de);
            let r_in = inner(cfg.gf_max_hor);
            if r > r_in {
                q[0] = self.home.p_n[0] + dn * r_in / r;
                q[1] = self.home.p_n[1] + de * r_in / r;
            }
        }
        if cfg.gf_max_ver > 0.0 {
            let h_in = inner(cfg.gf_max_ver);
            if self.home.p_n[2] - p[2] > h_in {
                q[2] = self.home.p_n[2] - h_in;
            }
        }
        q
    }

    /// GF_ACTION: the vehicle's own position outside GF_MAX_HOR_DIST / GF_MAX_VER_DIST (pushed
    /// by wind, or the fence shrunk by PARAM_SET) while armed in the air. Acts once per breach;
    /// a landing (AUTO.LAND) is not interrupted.
    fn check_geofence(&mut self, now: f64, nav: &NavInput, cfg: &ApConfig) {
        if self.in_geofence(nav.p_n, cfg) {
            if self.gf_breached {
                self.gf_breached = false;
                self.say(Severity::Info, "Geofence: back inside");
            }
            return;
        }
        if self.gf_breached || cfg.gf_action == gf_act::NONE || !self.armed || self.landed {
            return;
        }
        if matches!(self.mode, FlightMode::AutoLand | FlightMode::AutoRtl) {
            return;
        }
        self.gf_breached = true;
        let r = (nav.p_n[0] - self.home.p_n[0]).hypot(nav.p_n[1] - self.home.p_n[1]);
        let up = self.home.p_n[2] - nav.p_n[2];
        // One STATUSTEXT frame (50 chars), so pymavlink scripts see it whole.
        let text = if !inside_zones(&self.fence_zones, [nav.p_n[0], nav.p_n[1]]) {
            // The uploaded polygons/circles: the hold point below is where the vehicle is (the
            // projection onto the cylinder does not apply to them).
            "Geofence breached: outside the fence plan".to_string()
        } else if cfg.gf_max_hor > 0.0 && r > cfg.gf_max_hor {
            format!(
                "Geofence breached: {r:.1} m from home, max {:.1}",
                cfg.gf_max_hor
            )
        } else {
            format!("Geofence breached: {up:.1} m up, max {:.1}", cfg.gf_max_ver)
        };
        self.say(Severity::Critical, text);
        match cfg.gf_action {
            gf_act::HOLD => {
                let at = self.clamp_inside(nav.p_n, cfg);
                self.failsafe(
                    now,
                    nav,
                    cfg,
                    FailsafeCause::Geofence,
                    FailsafeAction::HoldAt(at),
                    "hold at fence",
                );
            }
            gf_act::RETURN => self.failsafe(
                now,
                nav,
                cfg,
                FailsafeCause::Geofence,
                FailsafeAction::Return,
                "return",
            ),
            gf_act::LAND => self.failsafe(
                now,
                nav,
                cfg,
                FailsafeCause::Geofence,
                FailsafeAction::Land,
                "land",
            ),
            // WARNING: the text above is the whole action.
            _ => {}
        }
    }

    /// HEARTBEAT received on `link`. Only a ground station's (MAV_TYPE_GCS) feeds the data-link
    /// detector: the first one switches it on, one after a loss is announced as the regain.
    pub fn on_heartbeat(&mut self, now: f64, link: usize, mav_type: u8) {
        if mav_type != MAV_TYPE_GCS {
            return;
        }
        if self.gcs_last_hb.is_none() {
            self.say(
                Severity::Info,
                format!("GCS heard (link {link}): data link loss check on"),
            );
        }
        self.gcs_last_hb = Some(self.gcs_last_hb.map_or(now, |t| t.max(now)));
        if self.gcs_lost {
            self.gcs_lost = false;
            self.dll_handled = true;
            self.say(Severity::Info, "Data link regained");
        }
    }

    /// COM_DL_LOSS_T / NAV_DLL_ACT / COM_DLL_EXCEPT, evaluated every tick while the link is
    /// lost (as PX4's failsafe state machine): the action is taken once, when the vehicle is
    /// armed in the air, not landing and not in an excepted mode; a later mode command is the
    /// operator's decision and stands.
    fn check_data_link(&mut self, now: f64, nav: &NavInput, cfg: &ApConfig) {
        let Some(last) = self.gcs_last_hb else { return };
        if !self.gcs_lost && now - last > cfg.dl_loss_t {
            self.gcs_lost = true;
            self.dll_handled = cfg.nav_dll_act == dll_act::NONE;
            self.dll_except_reported = false;
            // PX4's text, with the silence measured.
            self.say(
                Severity::Critical,
                format!("Connection to ground station lost ({:.1} s)", now - last),
            );
        }
        if !self.gcs_lost || self.dll_handled {
            return;
        }
        if !self.armed
            || self.landed
            || matches!(self.mode, FlightMode::AutoLand | FlightMode::AutoRtl)
        {
            return;
        }
        let excepted = match self.mode {
            FlightMode::Offboard => cfg.dll_except & dll_except::OFFBOARD != 0,
            FlightMode::AutoMission => cfg.dll_except & dll_except::MISSION != 0,
            FlightMode::AutoLoiter | FlightMode::AutoTakeoff => {
                cfg.dll_except & dll_except::AUTO_MODES != 0
            }
            _ => false,
        };
        if excepted {
            if !self.dll_except_reported {
                self.dll_except_reported = true;
                let text = format!("DL loss ignored in {} (COM_DLL_EXCEPT)", self.mode.name());
                self.say(Severity::Warning, text);
            }
            return;
        }
        self.dll_handled = true;
        let (action, what) = match cfg.nav_dll_act {
            dll_act::HOLD => (FailsafeAction::Hold, "hold"),
            dll_act::RETURN => (FailsafeAction::Return, "return"),
            dll_act::LAND => (FailsafeAction::Land, "land"),
            // NONE is handled above; the others are refused by the parameter table.
            _ => return,
        };
        self.failsafe(now, nav, cfg, FailsafeCause::GcsLost, action, what);
    }

    /// SET_POSITION_TARGET_LOCAL_NED (already translated; frame checked by the receiver).
    ///
    /// # Errors
    /// [`SetpointReject`]: the setpoint is not applied and the last valid one stays.
    pub fn on_position_target(
        &mut self,
        now: f64,
        sp: &PositionTarget,
        cfg: &ApConfig,
    ) -> Result<(), SetpointReject> {
        let used_finite = sp.position.is_none_or(|v| finite(&v))
            && sp.velocity.is_none_or(|v| finite(&v))
            && sp.acceleration.is_none_or(|v| finite(&v))
            && sp.yaw.is_none_or(f64::is_finite)
            && sp.yaw_rate.is_none_or(f64::is_finite);
        if !used_finite {
            return self.reject(SetpointReject::NonFinite);
        }
        if sp.position.is_none()
            && sp.velocity.is_none()
            && sp.acceleration.is_none()
            && sp.yaw.is_none()
            && sp.yaw_rate.is_none()
        {
            return self.reject(SetpointReject::Empty);
        }
        if let Some(p) = sp.position {
            if !self.in_geofence(p, cfg) {
                return self.reject(SetpointReject::Geofence);
            }
        }
        self.reject_reported = false;
        if self.mode != FlightMode::Offboard || self.pos_sp.is_none() {
            // Velocity-only streams integrate from where the vehicle is when they start.
            if sp.position.is_none() {
                self.of_p = self.target.p_n;
            }
        }
        if let Some(p) = sp.position {
            self.of_p = p;
        }
        if let Some(y) = sp.yaw {
            self.of_yaw = y;
        }
        self.pos_sp = Some(PosSp { t: now, sp: *sp });
        Ok(())
    }

    /// SET_ATTITUDE_TARGET. The thrust fields are ignored: this vehicle is fully actuated and
    /// takes its force from the position loop.
    ///
    /// # Errors
    /// [`SetpointReject`]: not applied.
    pub fn on_attitude_target(
        &mut self,
        now: f64,
        sp: &AttitudeTarget,
    ) -> Result<(), SetpointReject> {
        if !sp.q.is_none_or(|q| finite(&q)) || !sp.body_rates.is_none_or(|r| finite(&r)) {
            return self.reject(SetpointReject::NonFinite);
        }
        let euler = match sp.q {
            Some(q) => match euler_from_quat(q) {
                Some(e) => Some(e),
                None => return self.reject(SetpointReject::Empty),
            },
            None => None,
        };
        if euler.is_none() && sp.body_rates.is_none() {
            return self.reject(SetpointReject::Empty);
        }
        self.reject_reported = false;
        self.att_sp = Some(AttSp {
            t: now,
            euler,
            rates_b: sp.body_rates,
        });
        Ok(())
    }

    fn capture_hold(&mut self, nav: &NavInput) {
        self.hold = hold_at(nav.p_n, nav.euler[2]);
    }

    fn enter(&mut self, now: f64, mode: FlightMode, nav: &NavInput, cfg: &ApConfig) {
        match mode {
            FlightMode::Posctl | FlightMode::AutoLoiter => self.capture_hold(nav),
            FlightMode::Offboard => {
                // A stale position target (older than COM_OF_LOSS_T) does not count: start from here.
                let fresh = self.pos_sp.filter(|p| now - p.t <= cfg.of_loss_t);
                if fresh.is_none_or(|p| p.sp.position.is_none()) {
                    self.of_p = nav.p_n;
                }
                if fresh.is_none_or(|p| p.sp.yaw.is_none()) {
                    self.of_yaw = nav.euler[2];
                }
            }
            FlightMode::AutoTakeoff => {
                // Only reached through `takeoff`, which sets the climb first.
                if self.climb.is_none() {
                    self.climb = Some(self.plan_climb(nav, self.home.p_n[2] - cfg.takeoff_alt));
                }
                if self.armed {
                    if let Some(c) = self.climb.as_mut() {
                        c.t0 = Some(now);
                        c.z0 = nav.p_n[2];
                    }
                }
            }
            FlightMode::AutoLand => {
                self.land_xy_yaw = ([nav.p_n[0], nav.p_n[1]], nav.euler[2]);
                self.land_z_sp = nav.p_n[2];
            }
            FlightMode::AutoMission => {
                if self.mission_finished {
                    self.mission_seq = 0;
                    self.mission_finished = false;
                    self.mission_current_changed = true;
                }
                // Legs start from the setpoint being flown, so the switch does not jump.
                self.target = if self.armed && !self.landed {
                    self.target
                } else {
                    hold_at(nav.p_n, nav.euler[2])
                };
                self.runner = Some(Runner::new(self.mission_seq, self.target.euler[2]));
            }
            FlightMode::AutoRtl => {
                let lim = self.limits(cfg);
                self.rtl = Some(Return::new(nav.p_n, nav.euler[2], self.home.p_n, &lim));
            }
        }
        if mode != FlightMode::AutoTakeoff {
            self.climb = None;
        }
        if mode != FlightMode::AutoMission {
            self.runner = None;
        }
        if mode != FlightMode::AutoRtl {
            self.rtl = None;
        }
        // Any mode change (a command, or the failsafe itself, which sets it again) ends the
        // failsafe hold timer and the failsafe state.
        self.failsafe_hold_since = None;
        self.failsafe_cause = None;
        if self.mode != mode {
            self.mode = mode;
            self.say(Severity::Info, format!("Mode: {}", mode.name()));
        }
    }

    fn plan_climb(&self, nav: &NavInput, z_target: f64) -> Climb {
        Climb {
            xy: [nav.p_n[0], nav.p_n[1]],
            yaw: nav.euler[2],
            z0: nav.p_n[2],
            z_target,
            t0: None,
        }
    }

    /// DO_SET_MODE / SET_MODE. Setting the current mode again is a no-op (idempotent resends).
    pub fn set_mode(
        &mut self,
        now: f64,
        mode: FlightMode,
        nav: &NavInput,
        cfg: &ApConfig,
    ) -> CommandResult {
        if mode == self.mode {
            return CommandResult::Accepted;
        }
        match mode {
            FlightMode::Offboard if !self.offboard_signal(now, cfg) => {
                self.say(
                    Severity::Critical,
                    "Switching to Offboard is currently not available: no setpoint stream",
                );
                CommandResult::TemporarilyRejected
            }
            FlightMode::AutoTakeoff => self.takeoff(now, None, nav, cfg),
            FlightMode::AutoLand if !self.armed => {
                self.say(Severity::Warning, "Land denied: disarmed");
                CommandResult::TemporarilyRejected
            }
            FlightMode::AutoRtl if !self.armed => {
                self.say(Severity::Warning, "Return denied: disarmed");
                CommandResult::TemporarilyRejected
            }
            FlightMode::AutoMission if self.plan.is_empty() => {
                self.say(Severity::Critical, "Mission mode not available: no mission");
                CommandResult::TemporarilyRejected
            }
            _ => {
                self.enter(now, mode, nav, cfg);
                CommandResult::Accepted
            }
        }
    }

    /// COMPONENT_ARM_DISARM. `vehicle_check` is the caller's verdict on the vehicle parameters
    /// (pre-arm "PreArm: ..." text on failure). Re-arming an armed vehicle is a no-op.
    pub fn arm_disarm(
        &mut self,
        now: f64,
        arm: bool,
        force: bool,
        nav: &NavInput,
        cfg: &ApConfig,
        vehicle_check: Result<(), String>,
    ) -> CommandResult {
        if arm == self.armed {
            return CommandResult::Accepted;
        }
        if !arm {
            if !self.landed && !force {
                self.say(Severity::Critical, "Disarming denied: not landed");
                return CommandResult::Denied;
            }
            self.disarm("Disarmed");
            return CommandResult::Accepted;
        }
        let done_here = match self.mode {
            FlightMode::AutoLand | FlightMode::AutoRtl => true,
            FlightMode::AutoMission => self.mission_finished,
            _ => false,
        };
        if done_here && self.landed {
            // After an auto-disarm the vehicle sits in AUTO.LAND (or a finished Return or
            // mission); arming again means "fly from here", so it re-arms in Hold (MAVSDK/QGC
            // scripts arm again without a mode change; PX4 sets Hold before arming there).
            self.enter(now, FlightMode::AutoLoiter, nav, cfg);
        }
        if !force {
            let state_ok = finite(&nav.p_n) && finite(&nav.v_n) && finite(&nav.euler);
            let why = if let Err(e) = vehicle_check {
                Some(e)
            } else if !state_ok {
                Some("PreArm: vehicle state not valid".to_string())
            } else if !self.landed {
                Some("PreArm: vehicle not landed".to_string())
            } else if self.mode == FlightMode::AutoLand {
                Some("PreArm: not in an armable mode (LAND)".to_string())
            } else if self.mode == FlightMode::Offboard && !self.offboard_signal(now, cfg) {
                Some("PreArm: no offboard setpoint stream".to_string())
            } else if self.gcs_lost && cfg.nav_dll_act != dll_act::NONE {
                // As PX4: with a data-link-loss action configured, no take-off without the GCS
                // that was connected (a vehicle that never heard a GCS arms as before).
                Some("PreArm: no connection to the GCS (NAV_DLL_ACT)".to_string())
            } else {
                None
            };
            if let Some(text) = why {
                self.say(Severity::Critical, text);
                return CommandResult::TemporarilyRejected;
            }
        }
        self.armed = true;
        self.taken_off_since_arming = false;
        self.landed_since = None;
        match self.mode {
            FlightMode::AutoTakeoff => {
                if let Some(c) = self.climb.as_mut() {
                    c.t0 = Some(now);
                    c.z0 = nav.p_n[2];
                }
            }
            FlightMode::Posctl | FlightMode::AutoLoiter => self.capture_hold(nav),
            _ => {}
        }
        self.say(Severity::Info, "Armed");
        CommandResult::Accepted
    }

    fn disarm(&mut self, why: &str) {
        self.armed = false;
        self.failsafe_cause = None;
        self.taken_off_since_arming = false;
        self.landed_since = None;
        self.say(Severity::Info, why.to_string());
    }

    /// NAV_TAKEOFF: `alt_amsl_m` None (NaN) means MIS_TAKEOFF_ALT above home; a finite value is
    /// AMSL as in PX4. A requested altitude less than 0.1 m above home (e.g. the 0 that
    /// pymavlink sends in unused params) falls back to MIS_TAKEOFF_ALT, as PX4 clamps it.
    /// Resending the same takeoff does not restart the climb.
    pub fn takeoff(
        &mut self,
        now: f64,
        alt_amsl_m: Option<f64>,
        nav: &NavInput,
        cfg: &ApConfig,
    ) -> CommandResult {
        let mut height = alt_amsl_m.map_or(cfg.takeoff_alt, |a| a - self.home.alt_amsl_m);
        if height < 0.1 {
            height = cfg.takeoff_alt;
        }
        if cfg.gf_max_ver > 0.0 && height > cfg.gf_max_ver {
            self.say(
                Severity::Critical,
                "Takeoff denied: altitude outside geofence",
            );
            return CommandResult::Denied;
        }
        let z_target = self.home.p_n[2] - height;
        if self.mode == FlightMode::AutoTakeoff {
            if let Some(c) = self.climb.as_mut() {
                if (c.z_target - z_target).abs() < 1e-6 {
                    return CommandResult::Accepted;
                }
                c.z_target = z_target;
                return CommandResult::Accepted;
            }
        }
        if self.mode == FlightMode::AutoLoiter
            && (self.hold.p_n[2] - z_target).abs() < TAKEOFF_DONE_M
        {
            // Already up there (a resent takeoff after completion).
            return CommandResult::Accepted;
        }
        self.climb = Some(self.plan_climb(nav, z_target));
        self.enter(now, FlightMode::AutoTakeoff, nav, cfg);
        CommandResult::Accepted
    }

    /// NAV_LAND: AUTO.LAND at the current horizontal position.
    pub fn land(&mut self, now: f64, nav: &NavInput, cfg: &ApConfig) -> CommandResult {
        if self.mode == FlightMode::AutoLand {
            return CommandResult::Accepted;
        }
        if !self.armed {
            self.say(Severity::Warning, "Land denied: disarmed");
            return CommandResult::TemporarilyRejected;
        }
        self.enter(now, FlightMode::AutoLand, nav, cfg);
        CommandResult::Accepted
    }

    fn detect_landing(&mut self, now: f64, nav: &NavInput, cfg: &ApConfig) {
        let speed = (nav.v_n[0].powi(2) + nav.v_n[1].powi(2) + nav.v_n[2].powi(2)).sqrt();
        let cond = nav.on_ground && speed < LAND_STILL_SPEED;
        if cond {
            let since = *self.landed_cond_since.get_or_insert(now);
            if !self.landed && now - since >= LAND_DEBOUNCE_S {
                self.landed = true;
                self.landed_since = Some(now);
                if self.armed && self.taken_off_since_arming {
                    self.say(Severity::Info, "Landing detected");
                }
            }
        } else {
            self.landed_cond_since = None;
            if !nav.on_ground && self.landed {
                self.landed = false;
                self.landed_since = None;
                if self.armed {
                    self.taken_off_since_arming = true;
                }
            }
        }
        if !self.landed && self.armed {
            self.taken_off_since_arming = true;
        }
        // COM_DISARM_LAND: only after a flight, as PX4 (arming on the ground does not time out here).
        if self.armed && self.landed && self.taken_off_since_arming && cfg.disarm_land > 0.0 {
            if let Some(t) = self.landed_since {
                if now - t >= cfg.disarm_land {
                    self.disarm("Disarmed by landing (COM_DISARM_LAND)");
                }
            }
        }
    }

    fn offboard_failsafe(&mut self, now: f64, nav: &NavInput, cfg: &ApConfig) {
        let (action, what) = match cfg.obl_rc_act {
            3 => (FailsafeAction::Return, "return"),
            4 | 6 | 7 => (FailsafeAction::Land, "land"),
            5 => (FailsafeAction::Hold, "hold"),
            _ => (FailsafeAction::PositionHold, "position hold"),
        };
        self.failsafe(now, nav, cfg, FailsafeCause::OffboardLost, action, what);
    }

    /// Every failsafe goes through here: announce, switch mode (a landing when disarmed becomes
    /// a position hold), and start COM_OBL_LAND_T for an offboard-loss hold. A hold replacing a
    /// hold (POSCTL or Hold) keeps the COM_OBL_LAND_T timer running, and a hold in the mode
    /// already active keeps the hold point unless one is given, so a second failsafe does not
    /// undo the first one's landing timer. Home, parameters, arming and the setpoint history are
    /// untouched.
    fn failsafe(
        &mut self,
        now: f64,
        nav: &NavInput,
        cfg: &ApConfig,
        cause: FailsafeCause,
        action: FailsafeAction,
        what: &str,
    ) {
        self.say(
            Severity::Critical,
            format!("Failsafe: {}, activating {what}", cause.text()),
        );
        let is_hold = |m: FlightMode| matches!(m, FlightMode::Posctl | FlightMode::AutoLoiter);
        let mode = match action {
            FailsafeAction::PositionHold => FlightMode::Posctl,
            FailsafeAction::Hold | FailsafeAction::HoldAt(_) => FlightMode::AutoLoiter,
            FailsafeAction::Land | FailsafeAction::Return if !self.armed => FlightMode::Posctl,
            FailsafeAction::Land => FlightMode::AutoLand,
            FailsafeAction::Return => FlightMode::AutoRtl,
        };
        if !(is_hold(mode) && mode == self.mode) {
            let timer = self.failsafe_hold_since;
            let was_hold = is_hold(self.mode);
            self.enter(now, mode, nav, cfg);
            if was_hold && is_hold(mode) {
                self.failsafe_hold_since = timer;
            }
        }
        if let FailsafeAction::HoldAt(p) = action {
            self.hold = hold_at(p, nav.euler[2]);
        }
        if cause == FailsafeCause::OffboardLost
            && matches!(self.mode, FlightMode::Posctl | FlightMode::AutoLoiter)
        {
            self.failsafe_hold_since = Some(now);
        }
        // Disarmed (OFFBOARD entered on the ground), the action is only a mode change: no failsafe
        // state for a later arming to inherit.
        if self.armed {
            self.failsafe_cause = Some(cause);
        }
    }

    /// The estimator cannot give a position any more (diverged, or no position fused within
    /// EKF2_NOAID_TOUT): as PX4 without a local position, land where the vehicle is, announced.
    /// Only while armed and in the air; once per loss (the caller tracks the transition).
    pub fn estimator_failsafe(&mut self, now: f64, nav: &NavInput, cfg: &ApConfig, why: &str) {
        if !self.armed || self.landed() {
            return;
        }
        self.failsafe(
            now,
            nav,
            cfg,
            FailsafeCause::Estimator,
            FailsafeAction::Land,
            &format!("land ({why})"),
        );
    }

    /// COM_OBL_LAND_T: a failsafe hold that nobody ended (no new OFFBOARD, no mode command)
    /// turns into AUTO.LAND after that many seconds, so a vehicle whose offboard computer died
    /// does not hover until the battery is empty.
    fn failsafe_land_timeout(&mut self, now: f64, nav: &NavInput, cfg: &ApConfig) {
        let Some(t0) = self.failsafe_hold_since else {
            return;
        };
        if cfg.obl_land_t <= 0.0 || now - t0 < cfg.obl_land_t {
            return;
        }
        if self.armed && !self.landed {
            self.say(
                Severity::Critical,
                format!(
                    "Failsafe: offboard still lost after {:.1} s, landing (COM_OBL_LAND_T)",
                    now - t0
                ),
            );
            self.enter(now, FlightMode::AutoLand, nav, cfg);
            self.failsafe_cause = Some(FailsafeCause::OffboardLost);
        } else {
            self.failsafe_hold_since = None;
        }
    }

    /// One physics tick: failsafe, takeoff/landing progress, landing detection, and the setpoint.
    pub fn update(&mut self, now: f64, nav: &NavInput, cfg: &ApConfig) -> Target {
        let dt = (now - self.last_t).clamp(0.0, 0.1);
        self.last_t = now;
        self.detect_landing(now, nav, cfg);
        if self.mode == FlightMode::Offboard && !self.offboard_signal(now, cfg) {
            self.offboard_failsafe(now, nav, cfg);
        }
        self.check_data_link(now, nav, cfg);
        self.check_geofence(now, nav, cfg);
        self.failsafe_land_timeout(now, nav, cfg);
        let target = match self.mode {
            FlightMode::Posctl | FlightMode::AutoLoiter => self.hold,
            FlightMode::AutoTakeoff => self.takeoff_target(now, nav, cfg),
            FlightMode::AutoLand => self.land_target(dt, cfg),
            FlightMode::Offboard => self.offboard_target(now, dt, cfg),
            FlightMode::AutoMission => self.mission_target(now, dt, nav, cfg),
            FlightMode::AutoRtl => self.rtl_target(dt, cfg),
        };
        self.target = target;
        target
    }

    fn takeoff_target(&mut self, now: f64, nav: &NavInput, cfg: &ApConfig) -> Target {
        let Some(c) = self.climb else {
            return self.hold;
        };
        let Some(t0) = c.t0.filter(|_| self.armed) else {
            return hold_at([c.xy[0], c.xy[1], c.z0], c.yaw);
        };
        // Cosine climb profile z0 -> z_target with peak speed MPC_TKO_SPEED: position, velocity
        // and acceleration feed-forward are consistent and zero at both ends, so the vehicle
        // arrives without overshoot. Duration T = pi |dz| / (2 v_max).
        let dz = c.z_target - c.z0;
        let dur = (std::f64::consts::PI * dz.abs() / (2.0 * cfg.takeoff_speed)).max(1e-3);
        let tau = (now - t0).clamp(0.0, dur);
        let w = std::f64::consts::PI / dur;
        let z = c.z0 + dz * 0.5 * (1.0 - (w * tau).cos());
        let vz = dz * 0.5 * w * (w * tau).sin();
        let az = if tau < dur {
            dz * 0.5 * w * w * (w * tau).cos()
        } else {
            0.0
        };
        if tau >= dur
            && (nav.p_n[2] - c.z_target).abs() < TAKEOFF_DONE_M
            && nav.v_n[2].abs() < TAKEOFF_DONE_SPEED
        {
            self.hold = hold_at([c.xy[0], c.xy[1], c.z_target], c.yaw);
            self.say(Severity::Info, "Takeoff complete");
            self.climb = None;
            self.mode = FlightMode::AutoLoiter;
            self.say(
                Severity::Info,
                format!("Mode: {}", FlightMode::AutoLoiter.name()),
            );
            return self.hold;
        }
        Target {
            p_n: [c.xy[0], c.xy[1], z],
            v_ff_n: [0.0, 0.0, vz],
            a_ff_n: [0.0, 0.0, az],
            euler: [0.0, 0.0, c.yaw],
            ..Target::default()
        }
    }

    /// AUTO.MISSION: the runner's setpoint. Disarmed on the ground it waits where the vehicle
    /// is and plans the active item afresh at arming; a landing item keeps running so that it
    /// sees the disarm that completes it.
    fn mission_target(&mut self, now: f64, dt: f64, nav: &NavInput, cfg: &ApConfig) -> Target {
        let lim = self.limits(cfg);
        let ctx = RunnerCtx {
            now,
            dt,
            p_n: nav.p_n,
            sp: self.target.p_n,
            landed: self.landed,
            armed: self.armed,
            home_p: self.home.p_n,
            home_lat: self.home.lat_deg,
            home_lon: self.home.lon_deg,
            home_alt: self.home.alt_amsl_m,
            acc_rad: cfg.nav_acc_rad,
        };
        let Some(r) = self.runner.as_mut() else {
            return self.hold;
        };
        if !self.armed && !r.landing() {
            r.restart();
            return hold_at(nav.p_n, nav.euler[2]);
        }
        let out = r.step(&self.plan, &ctx, &lim);
        let reached = r.take_reached();
        let changed = r.take_current_changed();
        let (seq, finished) = (r.current, r.finished());
        for s in &reached {
            let text = format!("Mission item {s} reached");
            self.say(Severity::Info, text);
        }
        self.reached.extend(reached);
        if changed || seq != self.mission_seq || finished != self.mission_finished {
            self.mission_current_changed = true;
        }
        if finished && !self.mission_finished {
            self.say(Severity::Info, "Mission finished");
        }
        self.mission_seq = seq;
        self.mission_finished = finished;
        Target {
            p_n: out.p_n,
            v_ff_n: out.v_ff_n,
            a_ff_n: out.a_ff_n,
            euler: [0.0, 0.0, out.yaw],
            ..Target::default()
        }
    }

    /// AUTO.RTL: climb, home, descend ([`Return`]).
    fn rtl_target(&mut self, dt: f64, cfg: &ApConfig) -> Target {
        let lim = self.limits(cfg);
        let descending = self.armed && !self.landed;
        let Some(r) = self.rtl.as_mut() else {
            return self.hold;
        };
        let before = r.phase();
        let out = r.step(dt, &lim, descending);
        let after = r.phase();
        if before != after {
            let text = match after {
                ReturnPhase::Home => "Return: flying home",
                ReturnPhase::Descend => "Return: landing",
                ReturnPhase::Climb => "Return: climbing",
            };
            self.say(Severity::Info, text);
        }
        Target {
            p_n: out.p_n,
            v_ff_n: out.v_ff_n,
            a_ff_n: out.a_ff_n,
            euler: [0.0, 0.0, out.yaw],
            ..Target::default()
        }
    }

    fn land_target(&mut self, dt: f64, cfg: &ApConfig) -> Target {
        let (xy, yaw) = self.land_xy_yaw;
        let floor = self.home.p_n[2].max(0.0) + LAND_BELOW_GROUND_M;
        let mut vz = 0.0;
        if self.armed && !self.landed && self.land_z_sp < floor {
            self.land_z_sp = (self.land_z_sp + cfg.land_speed * dt).min(floor);
            vz = cfg.land_speed;
        }
        Target {
            p_n: [xy[0], xy[1], self.land_z_sp],
            v_ff_n: [0.0, 0.0, vz],
            euler: [0.0, 0.0, yaw],
            ..Target::default()
        }
    }

    fn offboard_target(&mut self, now: f64, dt: f64, cfg: &ApConfig) -> Target {
        let mut t = Target {
            p_n: self.of_p,
            ..Target::default()
        };
        let mut yaw_rate = 0.0;
        // Feed-forward only from a fresh position target; a stale one just holds its position.
        if let Some(ps) = self.pos_sp.filter(|p| now - p.t <= cfg.of_loss_t) {
            if let Some(v) = ps.sp.velocity {
                t.v_ff_n = v;
                if ps.sp.position.is_none() {
                    for (p, vi) in self.of_p.iter_mut().zip(v) {
                        *p += vi * dt;
                    }
                    // A velocity stream stops at the fence (less the hold margin) instead of
                    // flying the vehicle out of it; the feed-forward would push on outwards.
                    let limited = self.clamp_inside(self.of_p, cfg);
                    if limited != self.of_p {
                        self.of_p = limited;
                        t.v_ff_n = [0.0; 3];
                    }
                    t.p_n = self.of_p;
                }
            }
            if let Some(a) = ps.sp.acceleration {
                t.a_ff_n = a;
            }
            if ps.sp.yaw.is_none() {
                if let Some(r) = ps.sp.yaw_rate {
                    self.of_yaw += r * dt;
                    yaw_rate = r;
                }
            }
        }
        if !self.in_geofence(t.p_n, cfg) {
            // A target the fence no longer contains (GF_MAX_* shrunk under a held setpoint):
            // fly to the fence, not out of it. New setpoints outside are rejected on arrival.
            t.p_n = self.clamp_inside(t.p_n, cfg);
            t.v_ff_n = [0.0; 3];
            t.a_ff_n = [0.0; 3];
            self.of_p = t.p_n;
            if !self.gf_target_reported {
                self.gf_target_reported = true;
                self.say(
                    Severity::Warning,
                    "Geofence: offboard target held at the fence",
                );
            }
        } else {
            self.gf_target_reported = false;
        }
        t.euler = [0.0, 0.0, self.of_yaw];
        t.euler_rate_ff = [0.0, 0.0, yaw_rate];
        if let Some(a) = self.att_sp.filter(|a| now - a.t <= cfg.of_loss_t) {
            if let Some(e) = a.euler {
                t.euler = e;
                t.euler_rate_ff = [0.0; 3];
            }
            if let Some(w) = a.rates_b {
                t.euler_rate_ff = euler_rates(t.euler, w);
            }
        }
        t
    }
}
