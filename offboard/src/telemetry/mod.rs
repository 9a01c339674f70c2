//! The first stage of the data flow: telemetry frames in, one vehicle's latest known state
//! ([`VehicleView`]) out, by one fold ([`TelemetryFold::apply`]) that the fleet link (what the
//! runner and the controller read) and the monitor's rows both use, so the two cannot
//! disagree on what a frame means. [`plausibility`] drops impossible frames before they reach
//! the state. Pure: messages and arrival time in; nothing here reads a socket or a clock.
//! docs/architecture.md shows the layers.

pub mod plausibility;

use proto::{
    ActuatorOutputs, AttitudeTarget, FlightMode, FrameHeader, GlobalPosition, HomePosition,
    LandedState, PositionTarget, RxStats, StatusText, StatusTextAssembler, SystemStatus,
    TelemetryMsg,
};

use plausibility::{Plausibility, PlausibilityState, TelemetryDrops};

/// Latest known state of one vehicle: what [`TelemetryFold::apply`] keeps. Times are seconds
/// of the caller's clock (the fleet: since [`crate::runtime::fleet::Fleet::connect`]).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleView {
    /// Index of the vehicle in the fleet (0-based).
    pub index: usize,
    /// 0 until known.
    pub sysid: u8,
    /// Something was heard from it.
    pub connected: bool,
    /// Flight mode from HEARTBEAT, when it is one PX4 mode we know.
    pub mode: Option<FlightMode>,
    /// Raw HEARTBEAT custom_mode.
    pub custom_mode: u32,
    /// Armed (HEARTBEAT base_mode).
    pub armed: bool,
    /// MAV_STATE from HEARTBEAT.
    pub system_status: SystemStatus,
    /// MAV_LANDED_STATE from EXTENDED_SYS_STATE.
    pub landed_state: LandedState,
    /// From LOCAL_POSITION_NED (`position_valid` once one arrived); vehicle time in `time_boot_ms`.
    pub p_n: [f64; 3],
    /// Velocity v_n (m/s, NED).
    pub v_n: [f64; 3],
    /// A LOCAL_POSITION_NED arrived.
    pub position_valid: bool,
    /// Vehicle time of the latest LOCAL_POSITION_NED (ms).
    pub time_boot_ms: u32,
    /// Vehicle time of the latest ATTITUDE (lockstep: both stamps reach the granted instant).
    pub attitude_time_boot_ms: u32,
    /// roll, pitch, yaw (rad) and body rates (rad/s) from ATTITUDE (`attitude_valid` once one
    /// arrived).
    pub euler: [f64; 3],
    /// Body rates (rad/s).
    pub w_b: [f64; 3],
    /// An ATTITUDE arrived.
    pub attitude_valid: bool,
    /// Attitude q_nb from ATTITUDE_QUATERNION.
    pub q_nb: Option<[f64; 4]>,
    /// The simulator's truth (HIL_STATE_QUATERNION), when the vehicle streams it.
    pub truth: Option<proto::types::HilStateQuaternion>,
    /// Motor speeds and tilts (ACTUATOR_OUTPUT_STATUS).
    pub actuators: Option<ActuatorOutputs>,
    /// GLOBAL_POSITION_INT.
    pub global: Option<GlobalPosition>,
    /// HOME_POSITION.
    pub home: Option<HomePosition>,
    /// Battery left (%) from SYS_STATUS.
    pub battery_remaining_pct: Option<i8>,
    /// The vehicle's echo of the setpoint it is tracking.
    pub position_target: Option<PositionTarget>,
    /// The vehicle's echo of an attitude setpoint.
    pub attitude_target: Option<AttitudeTarget>,
    /// Arrival time of the latest frame (s).
    pub last_rx: Option<f64>,
    /// Arrival time of the latest LOCAL_POSITION_NED (telemetry-gap measurements).
    pub position_rx: Option<f64>,
    /// Longest wall time (s) between two LOCAL_POSITION_NED arrivals since connect or the last
    /// [`crate::runtime::fleet::Fleet::reset_position_gaps`] (stamped when the receive side read them).
    pub position_gap_max_s: f64,
    /// Arrival time of the latest HEARTBEAT (s).
    pub last_heartbeat: Option<f64>,
    /// Frames received from it.
    pub rx_count: u64,
    /// Last complete STATUSTEXTs, oldest first (at most [`STATUSTEXT_KEEP`]).
    pub statustext: Vec<StatusText>,
    /// Framing and signing counters of its link.
    pub rx_stats: RxStats,
    /// Telemetry frames from this vehicle's sysid dropped before they reached this view
    /// (non-finite, beyond the fence, impossible jumps; [`plausibility`]). Unsigned
    /// frames on a signing link are in `rx_stats.rejected_signing`.
    pub telemetry_drops: TelemetryDrops,
    /// Setpoint and command frames sent.
    pub tx_count: u64,
}

/// STATUSTEXTs kept per vehicle.
pub const STATUSTEXT_KEEP: usize = 32;

impl VehicleView {
    /// Nothing heard yet from vehicle `index` (sysid known in advance, or learnt from its frames).
    pub fn new(index: usize, sysid: Option<u8>) -> VehicleView {
        VehicleView {
            index,
            sysid: sysid.unwrap_or(0),
            connected: false,
            mode: None,
            custom_mode: 0,
            armed: false,
            system_status: SystemStatus::Uninit,
            landed_state: LandedState::Undefined,
            p_n: [0.0; 3],
            v_n: [0.0; 3],
            position_valid: false,
            time_boot_ms: 0,
            attitude_time_boot_ms: 0,
            euler: [0.0; 3],
            w_b: [0.0; 3],
            attitude_valid: false,
            q_nb: None,
            truth: None,
            actuators: None,
            global: None,
            home: None,
            battery_remaining_pct: None,
            position_target: None,
            attitude_target: None,
            last_rx: None,
            position_rx: None,
            position_gap_max_s: 0.0,
            last_heartbeat: None,
            rx_count: 0,
            statustext: Vec::new(),
            rx_stats: RxStats::default(),
            telemetry_drops: TelemetryDrops::default(),
            tx_count: 0,
        }
    }

    /// The six outputs y_i = [x, y, z, roll, pitch, yaw] (NED m, rad) the controller uses.
    pub fn pose(&self) -> [f64; 6] {
        [
            self.p_n[0],
            self.p_n[1],
            self.p_n[2],
            self.euler[0],
            self.euler[1],
            self.euler[2],
        ]
    }

    /// The true pose in the local NED frame, from HIL_STATE_QUATERNION placed by HOME_POSITION
    /// (its lat/lon/alt and local x, y, z; flat earth over the fleet's extent). The wire
    /// resolution is 1e-7 deg (about 1.1 cm north, 0.8 cm east at 47 deg) and 1 mm up.
    pub fn truth_pose(&self) -> Option<[f64; 6]> {
        const R: f64 = 6_378_137.0;
        let (t, h) = (self.truth.as_ref()?, self.home.as_ref()?);
        let north = (t.lat_deg - h.lat_deg).to_radians() * R;
        let east = (t.lon_deg - h.lon_deg).to_radians() * R * h.lat_deg.to_radians().cos();
        let down = -(t.alt_m - h.alt_m);
        let q = t.q_nb;
        let [w, x, y, z] = q;
        let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
        let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
        let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
        Some([
            h.p_n[0] + north,
            h.p_n[1] + east,
            h.p_n[2] + down,
            roll,
            pitch,
            yaw,
        ])
    }
}

/// What [`TelemetryFold::apply`] did with one message.
#[derive(Debug, Clone, PartialEq)]
pub enum Folded {
    /// The plausibility filter refused it: only the view's drop counters changed.
    Dropped,
    /// Folded into the view.
    Stored,
    /// It completed a STATUSTEXT, now the newest in the view's `statustext`.
    Text(StatusText),
    /// Accepted but not part of the view (COMMAND_ACK, PARAM_VALUE, ...): the link's business.
    Other(TelemetryMsg),
}

/// The fold's memory besides the view: the STATUSTEXT chunk assembler and the plausibility
/// filter's limits and state.
#[derive(Debug)]
pub struct TelemetryFold {
    limits: Plausibility,
    plausibility: PlausibilityState,
    texts: StatusTextAssembler,
    texts_keep: usize,
}

impl TelemetryFold {
    /// A fold with these plausibility `limits` that keeps the newest `texts_keep` STATUSTEXTs.
    pub fn new(limits: Plausibility, texts_keep: usize) -> TelemetryFold {
        TelemetryFold {
            limits,
            plausibility: PlausibilityState::default(),
            texts: StatusTextAssembler::new(),
            texts_keep: texts_keep.max(1),
        }
    }

    /// The plausibility filter's state (drop counters by reason).
    pub fn plausibility(&self) -> &PlausibilityState {
        &self.plausibility
    }

    /// Fold one telemetry message `msg` (header `h`) that arrived at `now_s` into `v`, unless
    /// the plausibility filter drops it first. A negative battery percentage is MAVLink's
    /// "unknown" and leaves the last known one.
    pub fn apply(
        &mut self,
        v: &mut VehicleView,
        h: &FrameHeader,
        msg: TelemetryMsg,
        now_s: f64,
    ) -> Folded {
        let ok = self.plausibility.check(&self.limits, &msg, now_s).is_ok();
        v.telemetry_drops = self.plausibility.drops;
        if !ok {
            return Folded::Dropped;
        }
        v.last_rx = Some(now_s);
        v.rx_count += 1;
        match msg {
            TelemetryMsg::Heartbeat(hb) => {
                v.connected = true;
                v.last_heartbeat = Some(now_s);
                v.mode = hb.mode;
                v.custom_mode = hb.custom_mode;
                v.armed = hb.armed;
                v.system_status = hb.system_status;
            }
            TelemetryMsg::ExtendedSysState { landed_state } => v.landed_state = landed_state,
            TelemetryMsg::LocalPosition(p) => {
                v.p_n = p.p_n;
                v.v_n = p.v_n;
                v.time_boot_ms = p.time_boot_ms;
                v.position_valid = true;
                if let Some(prev) = v.position_rx {
                    v.position_gap_max_s = v.position_gap_max_s.max(now_s - prev);
                }
                v.position_rx = Some(now_s);
            }
            TelemetryMsg::Attitude(a) => {
                v.attitude_time_boot_ms = a.time_boot_ms;
                v.euler = a.euler;
                v.w_b = a.w_b;
                v.attitude_valid = true;
            }
            TelemetryMsg::AttitudeQuaternion(q) => v.q_nb = Some(q.q_nb),
            TelemetryMsg::HilStateQuaternion(t) => v.truth = Some(t),
            TelemetryMsg::ActuatorOutputs(a) => v.actuators = Some(a),
            TelemetryMsg::GlobalPosition(g) => v.global = Some(g),
            TelemetryMsg::HomePosition(hp) => v.home = Some(hp),
            TelemetryMsg::SysStatus(s) => {
                if s.battery_remaining_pct >= 0 {
                    v.battery_remaining_pct = Some(s.battery_remaining_pct);
                }
            }
            TelemetryMsg::BatteryStatus(b) => {
                if b.remaining_pct >= 0 {
                    v.battery_remaining_pct = Some(b.remaining_pct);
                }
            }
            TelemetryMsg::PositionTarget { target, .. } => v.position_target = Some(target),
            TelemetryMsg::AttitudeTarget { target, .. } => v.attitude_target = Some(target),
            TelemetryMsg::StatusText {
                text,
                id,
                chunk_seq,
            } => {
                if let Some(t) = self.texts.push((h.sysid, h.compid), text, id, chunk_seq) {
                    if v.statustext.len() >= self.texts_keep {
                        v.statustext.remove(0);
                    }
                    v.statustext.push(t.clone());
                    return Folded::Text(t);
                }
            }
            other => return Folded::Other(other),
        }
        Folded::Stored
    }
}
