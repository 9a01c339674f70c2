//! Outbound encoding: typed messages to MAVLink 2 frames (vehicle telemetry and replies, and the
//! offboard controller's setpoints and commands), with sequence numbers and optional signing.

use super::frame::{write_v2, Wr, IFLAG_SIGNED};
use super::ids;
use super::inbound::{attitude_mask, position_mask};
use crate::signing::Signer;
use crate::types::{
    ActuatorOutputs, AttitudeEuler, AttitudeQuaternion, AttitudeTarget, AutopilotVersion,
    BatteryStatus, CommandResult, ControllerKind, EstimatorStatusMsg, FlightMode, GlobalPosition,
    GpsRaw, HilStateQuaternion, HomePosition, LandedState, LocalPosition, MissionItem, ParamValue,
    PositionTarget, SetpointFrame, Severity, SysStatus, Target, VehicleHeartbeat, VfrHud,
};

/// MAV_TYPE_TRICOPTER.
pub const MAV_TYPE_TRICOPTER: u8 = 15;
/// MAV_AUTOPILOT_PX4.
pub const MAV_AUTOPILOT_PX4: u8 = 12;
/// MAV_AUTOPILOT_INVALID (not an autopilot).
pub const MAV_AUTOPILOT_INVALID: u8 = 8;
/// STATUSTEXT text bytes per frame.
pub const STATUSTEXT_LEN: usize = 50;

/// A message to send. Vehicle-side variants first, then what the offboard side sends.
#[derive(Debug, Clone, PartialEq)]
pub enum Outbound {
    /// Vehicle HEARTBEAT: type TRICOPTER, autopilot PX4, PX4 custom_mode and base_mode.
    Heartbeat(VehicleHeartbeat),
    /// SYS_STATUS: sensors, load, battery, link errors.
    SysStatus(SysStatus),
    /// EXTENDED_SYS_STATE: landed state (VTOL state undefined).
    ExtendedSysState {
        /// MAV_LANDED_STATE.
        landed_state: LandedState,
    },
    /// ATTITUDE: Euler angles and body rates.
    Attitude(AttitudeEuler),
    /// ATTITUDE_QUATERNION: q_nb and body rates.
    AttitudeQuaternion(AttitudeQuaternion),
    /// LOCAL_POSITION_NED: position and velocity in the local NED frame.
    LocalPositionNed(LocalPosition),
    /// GLOBAL_POSITION_INT: geodetic position, altitudes, NED velocity, heading.
    GlobalPositionInt(GlobalPosition),
    /// GPS_RAW_INT: the raw fix.
    GpsRawInt(GpsRaw),
    /// VFR_HUD: speeds, altitude, climb, heading, throttle.
    VfrHud(VfrHud),
    /// HOME_POSITION: geodetic and local home.
    HomePosition(HomePosition),
    /// BATTERY_STATUS: voltage, current, charge used and left.
    BatteryStatus(BatteryStatus),
    /// ACTUATOR_OUTPUT_STATUS: actuator[0..3] motor speeds rad/s, [3..6] tilts rad, active 6.
    ActuatorOutputStatus(ActuatorOutputs),
    /// SERVO_OUTPUT_RAW with PWM-like values (µs) the vehicle maps from its actuators.
    ServoOutputRaw {
        /// Timestamp (us since boot, wraps: the message's field is 32-bit).
        time_usec: u32,
        /// servo1_raw..servo8_raw (us).
        pwm: [u16; 8],
    },
    /// POSITION_TARGET_LOCAL_NED echo of the active setpoint (type_mask from the `None`s).
    PositionTargetLocalNed {
        /// Sender's time since boot (ms).
        time_boot_ms: u32,
        /// Frame of the setpoint (LOCAL_NED or BODY_NED).
        frame: SetpointFrame,
        /// The active setpoint; its `None`s become type_mask ignore bits.
        target: PositionTarget,
    },
    /// ATTITUDE_TARGET echo. It has no thrust_body field: `thrust` carries the scalar, or with a
    /// 3D body thrust its upward component `-thrust_body[2]` (PX4 sends `thrust_body[0]`, issue 16465).
    AttitudeTarget {
        /// Sender's time since boot (ms).
        time_boot_ms: u32,
        /// The active setpoint; its `None`s become type_mask ignore bits.
        target: AttitudeTarget,
    },
    /// STATUSTEXT; longer than 50 bytes is chunked (id, chunk_seq), non-ASCII replaced by '?'.
    StatusText {
        /// MAV_SEVERITY.
        severity: Severity,
        /// The text (chunked when longer than [`STATUSTEXT_LEN`]).
        text: String,
    },
    /// COMMAND_ACK: the answer to one COMMAND_LONG / COMMAND_INT.
    CommandAck {
        /// MAV_CMD number being acknowledged.
        command: u16,
        /// MAV_RESULT.
        result: CommandResult,
        /// Addressed system.
        target_system: u8,
        /// Addressed component.
        target_component: u8,
    },
    /// PARAM_VALUE: one parameter with its place in the set.
    ParamValue {
        /// param_id (at most 16 bytes).
        name: String,
        /// Value with its MAV_PARAM_TYPE.
        value: ParamValue,
        /// Number of parameters in the set.
        count: u16,
        /// Index of this parameter in the set.
        index: u16,
    },
    /// MISSION_COUNT: the number of items of a plan, either direction.
    MissionCount {
        /// Number of items.
        count: u16,
        /// MAV_MISSION_TYPE of the plan (see [`crate::types::mission_type`]).
        mission_type: u8,
        /// Addressed system and component.
        target: Target,
    },
    /// MISSION_ACK: the end of a transfer, either direction.
    MissionAck {
        /// MAV_MISSION_RESULT (see [`crate::types::mission_result`]).
        result: u8,
        /// MAV_MISSION_TYPE of the plan (see [`crate::types::mission_type`]).
        mission_type: u8,
        /// Addressed system and component.
        target: Target,
    },
    /// MISSION_REQUEST_INT (`int`) or the legacy MISSION_REQUEST, either direction.
    MissionRequest {
        /// Index of the item asked for.
        seq: u16,
        /// MAV_MISSION_TYPE of the plan (see [`crate::types::mission_type`]).
        mission_type: u8,
        /// Send the _INT form of the message.
        int: bool,
        /// Addressed system and component.
        target: Target,
    },
    /// MISSION_ITEM_INT (`int`) or the legacy MISSION_ITEM, either direction; the frame is sent as
    /// the item holds it.
    MissionItem {
        /// The item, x/y in natural units.
        item: MissionItem,
        /// Send the _INT form of the message.
        int: bool,
        /// Addressed system and component.
        target: Target,
    },
    /// MISSION_CURRENT: `seq` the active item, `total` items, MISSION_STATE `state`.
    MissionCurrent {
        /// Index of the active item.
        seq: u16,
        /// Number of items in the mission.
        total: u16,
        /// MISSION_STATE.
        state: u8,
    },
    /// MISSION_ITEM_REACHED: item `seq` was reached.
    MissionItemReached {
        /// Index of the item reached.
        seq: u16,
    },
    /// MISSION_SET_CURRENT (ground side).
    MissionSetCurrent {
        /// Index of the item to make current.
        seq: u16,
        /// Addressed system and component.
        target: Target,
    },
    /// PING: a request (target 0) or the reply to one (echoing seq and time_usec).
    Ping {
        /// Timestamp (us), echoed by the reply.
        time_usec: u64,
        /// PING sequence number.
        seq: u32,
        /// Addressed system and component.
        target: Target,
    },
    /// TIMESYNC: a request (tc1 = 0) or the reply to one.
    Timesync {
        /// Time sync timestamp 1 (ns): 0 in a request, the responder's time in a reply.
        tc1: i64,
        /// Time sync timestamp 2 (ns): the requester's time, echoed.
        ts1: i64,
        /// Addressed system and component.
        target: Target,
    },
    /// AUTOPILOT_VERSION: capabilities, flight software version, uid.
    AutopilotVersion(AutopilotVersion),
    /// MESSAGE_INTERVAL: the answer to GET/SET_MESSAGE_INTERVAL.
    MessageInterval {
        /// MAVLink message id of the stream.
        message_id: u16,
        /// Interval (us); -1 disabled, 0 not available.
        interval_us: i32,
    },
    /// ESTIMATOR_STATUS: innovation test ratios, accuracies and flags.
    EstimatorStatus(EstimatorStatusMsg),
    /// The simulator's truth (off by default on the vehicle).
    HilStateQuaternion(HilStateQuaternion),

    /// HEARTBEAT of a GCS or onboard controller (autopilot INVALID, state ACTIVE).
    ControllerHeartbeat(ControllerKind),
    /// SET_POSITION_TARGET_LOCAL_NED: a position / velocity / acceleration setpoint.
    SetPositionTargetLocalNed {
        /// Sender's time since boot (ms).
        time_boot_ms: u32,
        /// Addressed system and component.
        target: Target,
        /// Frame of the setpoint (LOCAL_NED or BODY_NED).
        frame: SetpointFrame,
        /// The setpoint; its `None`s become type_mask ignore bits.
        setpoint: PositionTarget,
    },
    /// SET_ATTITUDE_TARGET: an attitude / rate / thrust setpoint.
    SetAttitudeTarget {
        /// Sender's time since boot (ms).
        time_boot_ms: u32,
        /// Addressed system and component.
        target: Target,
        /// The setpoint; its `None`s become type_mask ignore bits.
        setpoint: AttitudeTarget,
    },
    /// COMMAND_LONG.
    CommandLong {
        /// Addressed system and component.
        target: Target,
        /// MAV_CMD number.
        command: u16,
        /// 0 for the first transmission, incremented on each resend.
        confirmation: u8,
        /// param1..param7.
        params: [f32; 7],
    },
    /// COMMAND_INT (x/y as integers: degE7 in a global frame).
    CommandInt {
        /// Addressed system and component.
        target: Target,
        /// MAV_CMD number.
        command: u16,
        /// MAV_FRAME of x, y, z.
        frame: u8,
        /// param1..param4.
        params: [f32; 4],
        /// param5 as an integer (degE7 in a global frame).
        x: i32,
        /// param6 as an integer (degE7 in a global frame).
        y: i32,
        /// param7 (altitude, m).
        z: f32,
    },
    /// SET_MODE (#11) with base_mode = CUSTOM_MODE_ENABLED.
    SetMode {
        /// Addressed system.
        target_system: u8,
        /// Autopilot-specific mode (PX4: `sub << 24 | main << 16`).
        custom_mode: u32,
    },
    /// PARAM_SET: set one parameter by name.
    ParamSet {
        /// Addressed system and component.
        target: Target,
        /// param_id (at most 16 bytes).
        name: String,
        /// The new value with its MAV_PARAM_TYPE.
        value: ParamValue,
    },
    /// PARAM_REQUEST_READ: one parameter, by name or index.
    ParamRequestRead {
        /// Addressed system and component.
        target: Target,
        /// param_id, when reading by name.
        name: Option<String>,
        /// param_index, -1 to read by name.
        index: i16,
    },
    /// PARAM_REQUEST_LIST: every parameter.
    ParamRequestList {
        /// Addressed system and component.
        target: Target,
    },
    /// MISSION_REQUEST_LIST: start downloading one plan.
    MissionRequestList {
        /// Addressed system and component.
        target: Target,
        /// MAV_MISSION_TYPE of the plan (see [`crate::types::mission_type`]).
        mission_type: u8,
    },
    /// SYSTEM_TIME of the sender; the lockstep clock grant (docs/lockstep.md).
    SystemTime {
        /// UNIX time (us), 0 when unknown.
        time_unix_usec: u64,
        /// Time since boot (ms); the lockstep grant.
        time_boot_ms: u32,
    },
}

impl Outbound {
    /// Message id this encodes to.
    pub fn msg_id(&self) -> u32 {
        use Outbound as O;
        match self {
            O::Heartbeat(_) | O::ControllerHeartbeat(_) => ids::HEARTBEAT,
            O::SysStatus(_) => ids::SYS_STATUS,
            O::ExtendedSysState { .. } => ids::EXTENDED_SYS_STATE,
            O::Attitude(_) => ids::ATTITUDE,
            O::AttitudeQuaternion(_) => ids::ATTITUDE_QUATERNION,
            O::LocalPositionNed(_) => ids::LOCAL_POSITION_NED,
            O::GlobalPositionInt(_) => ids::GLOBAL_POSITION_INT,
            O::GpsRawInt(_) => ids::GPS_RAW_INT,
            O::VfrHud(_) => ids::VFR_HUD,
            O::HomePosition(_) => ids::HOME_POSITION,
            O::BatteryStatus(_) => ids::BATTERY_STATUS,
            O::ActuatorOutputStatus(_) => ids::ACTUATOR_OUTPUT_STATUS,
            O::ServoOutputRaw { .. } => ids::SERVO_OUTPUT_RAW,
            O::PositionTargetLocalNed { .. } => ids::POSITION_TARGET_LOCAL_NED,
            O::AttitudeTarget { .. } => ids::ATTITUDE_TARGET,
            O::StatusText { .. } => ids::STATUSTEXT,
            O::CommandAck { .. } => ids::COMMAND_ACK,
            O::ParamValue { .. } => ids::PARAM_VALUE,
            O::MissionCount { .. } => ids::MISSION_COUNT,
            O::MissionAck { .. } => ids::MISSION_ACK,
            O::MissionRequest { int: true, .. } => ids::MISSION_REQUEST_INT,
            O::MissionRequest { int: false, .. } => ids::MISSION_REQUEST,
            O::MissionItem { int: true, .. } => ids::MISSION_ITEM_INT,
            O::MissionItem { int: false, .. } => ids::MISSION_ITEM,
            O::MissionCurrent { .. } => ids::MISSION_CURRENT,
            O::MissionItemReached { .. } => ids::MISSION_ITEM_REACHED,
            O::MissionSetCurrent { .. } => ids::MISSION_SET_CURRENT,
            O::Ping { .. } => ids::PING,
            O::Timesync { .. } => ids::TIMESYNC,
            O::AutopilotVersion(_) => ids::AUTOPILOT_VERSION,
            O::MessageInterval { .. } => ids::MESSAGE_INTERVAL,
            O::EstimatorStatus(_) => ids::ESTIMATOR_STATUS,
            O::HilStateQuaternion(_) => ids::HIL_STATE_QUATERNION,
            O::SetPositionTargetLocalNed { .. } => ids::SET_POSITION_TARGET_LOCAL_NED,
            O::SetAttitudeTarget { .. } => ids::SET_ATTITUDE_TARGET,
            O::CommandLong { .. } => ids::COMMAND_LONG,
            O::CommandInt { .. } => ids::COMMAND_INT,
            O::SetMode { .. } => ids::SET_MODE,
            O::ParamSet { .. } => ids::PARAM_SET,
            O::ParamRequestRead { .. } => ids::PARAM_REQUEST_READ,
            O::ParamRequestList { .. } => ids::PARAM_REQUEST_LIST,
            O::MissionRequestList { .. } => ids::MISSION_REQUEST_LIST,
            O::SystemTime { .. } => ids::SYSTEM_TIME,
        }
    }
}

/// HEARTBEAT.base_mode PX4 sends (MAVLINK_CLIENTS §2.2): CUSTOM_MODE_ENABLED always, AUTO |
/// GUIDED | STABILIZE for AUTO.* and OFFBOARD, MANUAL_INPUT | STABILIZE | GUIDED for POSCTL,
/// SAFETY_ARMED when armed. Disarmed OFFBOARD = 29, armed = 157.
pub fn px4_base_mode(mode: FlightMode, armed: bool) -> u8 {
    let flags = match mode {
        FlightMode::Offboard
        | FlightMode::AutoTakeoff
        | FlightMode::AutoLoiter
        | FlightMode::AutoLand
        | FlightMode::AutoMission
        | FlightMode::AutoRtl => 4 | 8 | 16,
        FlightMode::Posctl => 64 | 16 | 8,
    };
    1 | flags | if armed { 128 } else { 0 }
}

/// Stateful MAVLink 2 encoder for one (sysid, compid): sequence numbers, STATUSTEXT chunk ids,
/// optional signing (time via [`Encoder::set_time_unix_usec`], so the encoder stays pure).
#[derive(Debug)]
pub struct Encoder {
    /// System id every frame is sent from.
    pub sysid: u8,
    /// Component id every frame is sent from.
    pub compid: u8,
    seq: u8,
    statustext_id: u16,
    signer: Option<Signer>,
    now_unix_usec: u64,
}

fn f(v: f64) -> f32 {
    v as f32
}

/// Round and clamp into an integer type's range (NaN → 0).
fn sat_i32(v: f64) -> i32 {
    if v.is_nan() {
        0
    } else {
        v.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
    }
}
fn sat_i16(v: f64) -> i16 {
    if v.is_nan() {
        0
    } else {
        v.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
    }
}
fn sat_u16(v: f64) -> u16 {
    if v.is_nan() {
        0
    } else {
        v.round().clamp(0.0, f64::from(u16::MAX)) as u16
    }
}

fn position_mask_of(t: &PositionTarget) -> u16 {
    use position_mask as m;
    let mut mask = 0;
    if t.position.is_none() {
        mask |= m::POSITION;
    }
    if t.velocity.is_none() {
        mask |= m::VELOCITY;
    }
    if t.acceleration.is_none() {
        mask |= m::ACCELERATION;
    }
    if t.yaw.is_none() {
        mask |= m::YAW;
    }
    if t.yaw_rate.is_none() {
        mask |= m::YAW_RATE;
    }
    mask
}

/// Fill the 48 value bytes + type_mask shared by (SET_)POSITION_TARGET_LOCAL_NED.
fn put_position_target(w: &mut Wr, time_boot_ms: u32, t: &PositionTarget) {
    w.u32(0, time_boot_ms);
    let z3 = [0.0; 3];
    for (k, v) in t.position.unwrap_or(z3).iter().enumerate() {
        w.f32(4 + 4 * k, f(*v));
    }
    for (k, v) in t.velocity.unwrap_or(z3).iter().enumerate() {
        w.f32(16 + 4 * k, f(*v));
    }
    for (k, v) in t.acceleration.unwrap_or(z3).iter().enumerate() {
        w.f32(28 + 4 * k, f(*v));
    }
    w.f32(40, f(t.yaw.unwrap_or(0.0)));
    w.f32(44, f(t.yaw_rate.unwrap_or(0.0)));
    w.u16(48, position_mask_of(t));
}

/// Fill q, rates, thrust of (SET_)ATTITUDE_TARGET; returns the type_mask.
fn put_attitude_target(w: &mut Wr, time_boot_ms: u32, t: &AttitudeTarget) -> u8 {
    use attitude_mask as m;
    w.u32(0, time_boot_ms);
    let mut mask = 0u8;
    match t.q {
        Some(q) => {
            for (k, v) in q.iter().enumerate() {
                w.f32(4 + 4 * k, f(*v));
            }
        }
        None => {
            mask |= m::ATTITUDE;
            w.f32(4, 1.0);
        }
    }
    match t.body_rates {
        Some(r) => {
            for (k, v) in r.iter().enumerate() {
                w.f32(20 + 4 * k, f(*v));
            }
        }
        None => mask |= m::BODY_RATES,
    }
    match (t.thrust_body, t.thrust) {
        (Some(_), _) => mask |= m::THRUST_BODY_SET,
        (None, Some(th)) => {
            w.f32(32, f(th));
        }
        (None, None) => mask |= m::THROTTLE,
    }
    mask
}

fn put_param_id(w: &mut Wr, off: usize, name: &str) {
    let b = name.as_bytes();
    let n = b.len().min(16);
    w.put(off, &b[..n]);
}

impl Encoder {
    /// An encoder for (sysid, compid), sequence from 0, unsigned.
    pub fn new(sysid: u8, compid: u8) -> Encoder {
        Encoder {
            sysid,
            compid,
            seq: 0,
            statustext_id: 0,
            signer: None,
            now_unix_usec: 0,
        }
    }

    /// Sign every outgoing frame with this signer (or stop signing with `None`).
    pub fn set_signer(&mut self, signer: Option<Signer>) {
        self.signer = signer;
    }

    /// The signer, when frames are signed.
    pub fn signer(&self) -> Option<&Signer> {
        self.signer.as_ref()
    }

    /// Wall clock for signature timestamps (µs since the Unix epoch).
    pub fn set_time_unix_usec(&mut self, now: u64) {
        self.now_unix_usec = now;
    }

    /// Sequence number the next frame will carry.
    pub fn seq(&self) -> u8 {
        self.seq
    }

    /// Append one frame from a raw payload (full length; trailing zeros are truncated here).
    pub fn encode_payload(&mut self, msg_id: u32, payload: &[u8], out: &mut Vec<u8>) {
        let incompat = if self.signer.is_some() {
            IFLAG_SIGNED
        } else {
            0
        };
        let start = write_v2(
            out,
            self.seq,
            self.sysid,
            self.compid,
            msg_id,
            payload,
            incompat,
        );
        self.seq = self.seq.wrapping_add(1);
        if let Some(s) = self.signer.as_mut() {
            s.append_signature(out, start, self.now_unix_usec);
        }
    }

    /// Append the frame(s) for `msg` to `out` (several only for a chunked STATUSTEXT).
    pub fn encode(&mut self, msg: &Outbound, out: &mut Vec<u8>) {
        use Outbound as O;
        let id = msg.msg_id();
        let mut w;
        match msg {
            O::Heartbeat(h) => {
                w = Wr::new(9);
                w.u32(0, h.mode.custom_mode())
                    .u8(4, MAV_TYPE_TRICOPTER)
                    .u8(5, MAV_AUTOPILOT_PX4)
                    .u8(6, px4_base_mode(h.mode, h.armed))
                    .u8(7, h.system_status as u8)
                    .u8(8, 3);
            }
            O::ControllerHeartbeat(kind) => {
                w = Wr::new(9);
                let ty = match kind {
                    ControllerKind::Gcs => 6,
                    ControllerKind::OnboardController => 18,
                };
                w.u8(4, ty).u8(5, MAV_AUTOPILOT_INVALID).u8(7, 4).u8(8, 3);
            }
            O::SysStatus(s) => {
                w = Wr::new(31);
                let mv = if s.voltage_v.is_finite() {
                    sat_u16(s.voltage_v * 1000.0)
                } else {
                    u16::MAX
                };
                let ca = if s.current_a.is_finite() {
                    sat_i16(s.current_a * 100.0)
                } else {
                    -1
                };
                w.u32(0, s.sensors_present)
                    .u32(4, s.sensors_enabled)
                    .u32(8, s.sensors_health)
                    .u16(12, s.load_permille)
                    .u16(14, mv)
                    .i16(16, ca)
                    .u16(18, s.drop_rate_comm)
                    .u16(20, s.errors_comm)
                    .i8(30, s.battery_remaining_pct);
            }
            O::ExtendedSysState { landed_state } => {
                w = Wr::new(2);
                w.u8(1, *landed_state as u8);
            }
            O::EstimatorStatus(e) => {
                w = Wr::new(42);
                w.u64(0, e.time_usec)
                    .f32(8, f(e.vel_ratio))
                    .f32(12, f(e.pos_horiz_ratio))
                    .f32(16, f(e.pos_vert_ratio))
                    .f32(20, f(e.mag_ratio))
                    .f32(24, f(e.hagl_ratio))
                    .f32(28, f(e.tas_ratio))
                    .f32(32, f(e.pos_horiz_accuracy))
                    .f32(36, f(e.pos_vert_accuracy))
                    .u16(40, e.flags);
            }
            O::HilStateQuaternion(h) => {
                w = Wr::new(64);
                w.u64(0, h.time_usec);
                for k in 0..4 {
                    w.f32(8 + 4 * k, f(h.q_nb[k]));
                }
                for k in 0..3 {
                    w.f32(24 + 4 * k, f(h.w_b[k]));
                }
                w.i32(36, (h.lat_deg * 1e7).round() as i32)
                    .i32(40, (h.lon_deg * 1e7).round() as i32)
                    .i32(44, (h.alt_m * 1e3).round() as i32);
                let sat16 = |v: f64| v.round().clamp(-32768.0, 32767.0) as i16;
                for k in 0..3 {
                    w.i16(48 + 2 * k, sat16(h.v_n[k] * 100.0));
                    // mG: 1 g = 9.80665 m/s^2.
                    w.i16(58 + 2 * k, sat16(h.acc_b[k] / 9.80665 * 1000.0));
                }
                let speed = (h.v_n[0].hypot(h.v_n[1]) * 100.0)
                    .round()
                    .clamp(0.0, 65535.0) as u16;
                w.u16(54, speed).u16(56, speed);
            }
            O::Attitude(a) => {
                w = Wr::new(28);
                w.u32(0, a.time_boot_ms);
                for k in 0..3 {
                    w.f32(4 + 4 * k, f(a.euler[k])).f32(16 + 4 * k, f(a.w_b[k]));
                }
            }
            O::AttitudeQuaternion(a) => {
                w = Wr::new(32);
                w.u32(0, a.time_boot_ms);
                for k in 0..4 {
                    w.f32(4 + 4 * k, f(a.q_nb[k]));
                }
                for k in 0..3 {
                    w.f32(20 + 4 * k, f(a.w_b[k]));
                }
            }
            O::LocalPositionNed(p) => {
                w = Wr::new(28);
                w.u32(0, p.time_boot_ms);
                for k in 0..3 {
                    w.f32(4 + 4 * k, f(p.p_n[k])).f32(16 + 4 * k, f(p.v_n[k]));
                }
            }
            O::GlobalPositionInt(g) => {
                w = Wr::new(28);
                let hdg = match g.heading_deg {
                    Some(h) if h.is_finite() => sat_u16(h.rem_euclid(360.0) * 100.0).min(35999),
                    _ => u16::MAX,
                };
                w.u32(0, g.time_boot_ms)
                    .i32(4, sat_i32(g.lat_deg * 1e7))
                    .i32(8, sat_i32(g.lon_deg * 1e7))
                    .i32(12, sat_i32(g.alt_m * 1000.0))
                    .i32(16, sat_i32(g.relative_alt_m * 1000.0))
                    .i16(20, sat_i16(g.v_n[0] * 100.0))
                    .i16(22, sat_i16(g.v_n[1] * 100.0))
                    .i16(24, sat_i16(g.v_n[2] * 100.0))
                    .u16(26, hdg);
            }
            O::GpsRawInt(g) => {
                w = Wr::new(30);
                w.u64(0, g.time_usec)
                    .i32(8, sat_i32(g.lat_deg * 1e7))
                    .i32(12, sat_i32(g.lon_deg * 1e7))
                    .i32(16, sat_i32(g.alt_m * 1000.0))
                    .u16(20, sat_u16(g.eph * 100.0))
                    .u16(22, sat_u16(g.epv * 100.0))
                    .u16(24, sat_u16(g.vel_ms * 100.0))
                    .u16(26, sat_u16(g.cog_deg.rem_euclid(360.0) * 100.0).min(35999))
                    .u8(28, g.fix_type)
                    .u8(29, g.satellites_visible);
            }
            O::VfrHud(v) => {
                w = Wr::new(20);
                w.f32(0, f(v.airspeed))
                    .f32(4, f(v.groundspeed))
                    .f32(8, f(v.alt_m))
                    .f32(12, f(v.climb))
                    .i16(16, v.heading_deg)
                    .u16(18, v.throttle_pct);
            }
            O::HomePosition(h) => {
                w = Wr::new(60);
                w.i32(0, sat_i32(h.lat_deg * 1e7))
                    .i32(4, sat_i32(h.lon_deg * 1e7))
                    .i32(8, sat_i32(h.alt_m * 1000.0))
                    .f32(12, f(h.p_n[0]))
                    .f32(16, f(h.p_n[1]))
                    .f32(20, f(h.p_n[2]))
                    .f32(24, 1.0);
            }
            O::BatteryStatus(b) => {
                w = Wr::new(36);
                let ca = if b.current_a.is_finite() {
                    sat_i16(b.current_a * 100.0)
                } else {
                    -1
                };
                let consumed = if b.consumed_mah.is_finite() {
                    sat_i32(b.consumed_mah)
                } else {
                    -1
                };
                w.i32(0, consumed).i32(4, -1).i16(8, i16::MAX);
                // One pack: the total voltage in the first cell slot, the rest "unknown" (PX4 does the same).
                let mv = if b.voltage_v.is_finite() {
                    sat_u16(b.voltage_v * 1000.0).min(u16::MAX - 1)
                } else {
                    u16::MAX
                };
                w.u16(10, mv);
                for k in 1..10 {
                    w.u16(10 + 2 * k, u16::MAX);
                }
                w.i16(30, ca)
                    .u8(32, 0)
                    .u8(33, 1)
                    .u8(34, 1)
                    .i8(35, b.remaining_pct);
            }
            O::ActuatorOutputStatus(a) => {
                w = Wr::new(140);
                w.u64(0, a.time_usec).u32(8, 6);
                for k in 0..3 {
                    w.f32(12 + 4 * k, f(a.omega[k]))
                        .f32(24 + 4 * k, f(a.alpha[k]));
                }
            }
            O::ServoOutputRaw { time_usec, pwm } => {
                w = Wr::new(21);
                w.u32(0, *time_usec);
                for (k, v) in pwm.iter().enumerate() {
                    w.u16(4 + 2 * k, *v);
                }
            }
            O::PositionTargetLocalNed {
                time_boot_ms,
                frame,
                target,
            } => {
                w = Wr::new(51);
                put_position_target(&mut w, *time_boot_ms, target);
                w.u8(50, frame.mav_frame());
            }
            O::AttitudeTarget {
                time_boot_ms,
                target,
            } => {
                w = Wr::new(37);
                let mut mask = put_attitude_target(&mut w, *time_boot_ms, target);
                if let Some(tb) = target.thrust_body {
                    mask &= !attitude_mask::THRUST_BODY_SET;
                    w.f32(32, f(-tb[2]));
                }
                w.u8(36, mask);
            }
            O::StatusText { severity, text } => {
                self.encode_statustext(*severity, text, out);
                return;
            }
            O::CommandAck {
                command,
                result,
                target_system,
                target_component,
            } => {
                w = Wr::new(10);
                w.u16(0, *command)
                    .u8(2, *result as u8)
                    .u8(8, *target_system)
                    .u8(9, *target_component);
            }
            O::ParamValue {
                name,
                value,
                count,
                index,
            } => {
                w = Wr::new(25);
                let (v, ty) = value.to_wire();
                w.f32(0, v).u16(4, *count).u16(6, *index).u8(24, ty);
                put_param_id(&mut w, 8, name);
            }
            O::MissionCount {
                count,
                mission_type,
                target,
            } => {
                w = Wr::new(5);
                w.u16(0, *count)
                    .u8(2, target.system)
                    .u8(3, target.component)
                    .u8(4, *mission_type);
            }
            O::MissionAck {
                result,
                mission_type,
                target,
            } => {
                w = Wr::new(4);
                w.u8(0, target.system)
                    .u8(1, target.component)
                    .u8(2, *result)
                    .u8(3, *mission_type);
            }
            O::MissionRequest {
                seq,
                mission_type,
                target,
                ..
            } => {
                w = Wr::new(5);
                w.u16(0, *seq)
                    .u8(2, target.system)
                    .u8(3, target.component)
                    .u8(4, *mission_type);
            }
            O::MissionItem { item, int, target } => {
                w = Wr::new(38);
                for (k, p) in item.params.iter().enumerate() {
                    w.f32(4 * k, *p);
                }
                if *int {
                    w.i32(16, MissionItem::int_xy(item.frame, item.x))
                        .i32(20, MissionItem::int_xy(item.frame, item.y));
                } else {
                    w.f32(16, item.x as f32).f32(20, item.y as f32);
                }
                w.f32(24, item.z)
                    .u16(28, item.seq)
                    .u16(30, item.command)
                    .u8(32, target.system)
                    .u8(33, target.component)
                    .u8(34, item.frame)
                    .u8(35, u8::from(item.current))
                    .u8(36, u8::from(item.autocontinue))
                    .u8(37, item.mission_type);
            }
            O::MissionCurrent { seq, total, state } => {
                // seq, then the extensions in declaration order: total, mission_state, mission_mode
                // (1 = in mission mode is not tracked: 0 unknown).
                w = Wr::new(6);
                w.u16(0, *seq).u16(2, *total).u8(4, *state);
            }
            O::MissionItemReached { seq } => {
                w = Wr::new(2);
                w.u16(0, *seq);
            }
            O::MissionSetCurrent { seq, target } => {
                w = Wr::new(4);
                w.u16(0, *seq).u8(2, target.system).u8(3, target.component);
            }
            O::Ping {
                time_usec,
                seq,
                target,
            } => {
                w = Wr::new(14);
                w.u64(0, *time_usec)
                    .u32(8, *seq)
                    .u8(12, target.system)
                    .u8(13, target.component);
            }
            O::SystemTime {
                time_unix_usec,
                time_boot_ms,
            } => {
                w = Wr::new(12);
                w.u64(0, *time_unix_usec).u32(8, *time_boot_ms);
            }
            O::Timesync { tc1, ts1, target } => {
                w = Wr::new(18);
                w.i64(0, *tc1)
                    .i64(8, *ts1)
                    .u8(16, target.system)
                    .u8(17, target.component);
            }
            O::AutopilotVersion(v) => {
                w = Wr::new(60);
                w.u64(0, v.capabilities)
                    .u64(8, v.uid)
                    .u32(16, v.flight_sw_version);
            }
            O::MessageInterval {
                message_id,
                interval_us,
            } => {
                w = Wr::new(6);
                w.i32(0, *interval_us).u16(4, *message_id);
            }
            O::SetPositionTargetLocalNed {
                time_boot_ms,
                target,
                frame,
                setpoint,
            } => {
                w = Wr::new(53);
                put_position_target(&mut w, *time_boot_ms, setpoint);
                w.u8(50, target.system)
                    .u8(51, target.component)
                    .u8(52, frame.mav_frame());
            }
            O::SetAttitudeTarget {
                time_boot_ms,
                target,
                setpoint,
            } => {
                w = Wr::new(51);
                let mask = put_attitude_target(&mut w, *time_boot_ms, setpoint);
                w.u8(36, target.system)
                    .u8(37, target.component)
                    .u8(38, mask);
                if let Some(tb) = setpoint.thrust_body {
                    for (k, v) in tb.iter().enumerate() {
                        w.f32(39 + 4 * k, f(*v));
                    }
                }
            }
            O::CommandLong {
                target,
                command,
                confirmation,
                params,
            } => {
                w = Wr::new(33);
                for (k, v) in params.iter().enumerate() {
                    w.f32(4 * k, *v);
                }
                w.u16(28, *command)
                    .u8(30, target.system)
                    .u8(31, target.component)
                    .u8(32, *confirmation);
            }
            O::CommandInt {
                target,
                command,
                frame,
                params,
                x,
                y,
                z,
            } => {
                w = Wr::new(35);
                for (k, v) in params.iter().enumerate() {
                    w.f32(4 * k, *v);
                }
                w.i32(16, *x)
                    .i32(20, *y)
                    .f32(24, *z)
                    .u16(28, *command)
                    .u8(30, target.system)
                    .u8(31, target.component)
                    .u8(32, *frame);
            }
            O::SetMode {
                target_system,
                custom_mode,
            } => {
                w = Wr::new(6);
                w.u32(0, *custom_mode).u8(4, *target_system).u8(5, 1);
            }
            O::ParamSet {
                target,
                name,
                value,
            } => {
                w = Wr::new(23);
                let (v, ty) = value.to_wire();
                w.f32(0, v)
                    .u8(4, target.system)
                    .u8(5, target.component)
                    .u8(22, ty);
                put_param_id(&mut w, 6, name);
            }
            O::ParamRequestRead {
                target,
                name,
                index,
            } => {
                w = Wr::new(20);
                w.i16(0, *index)
                    .u8(2, target.system)
                    .u8(3, target.component);
                if let Some(n) = name {
                    put_param_id(&mut w, 4, n);
                }
            }
            O::ParamRequestList { target } => {
                w = Wr::new(2);
                w.u8(0, target.system).u8(1, target.component);
            }
            O::MissionRequestList {
                target,
                mission_type,
            } => {
                w = Wr::new(3);
                w.u8(0, target.system)
                    .u8(1, target.component)
                    .u8(2, *mission_type);
            }
        }
        self.encode_payload(id, w.payload(), out);
    }

    fn encode_statustext(&mut self, severity: Severity, text: &str, out: &mut Vec<u8>) {
        let bytes: Vec<u8> = text
            .chars()
            .map(|c| if c.is_ascii() { c as u8 } else { b'?' })
            .collect();
        if bytes.len() <= STATUSTEXT_LEN {
            let mut w = Wr::new(54);
            w.u8(0, severity as u8).put(1, &bytes);
            self.encode_payload(ids::STATUSTEXT, w.payload(), out);
            return;
        }
        // Chunked (common.xml STATUSTEXT.id/chunk_seq): same non-zero id, chunk_seq 0, 1, ...;
        // a text that fills its last chunk exactly gets an empty terminating chunk.
        self.statustext_id = self.statustext_id.wrapping_add(1).max(1);
        let id = self.statustext_id;
        let mut chunks: Vec<&[u8]> = bytes.chunks(STATUSTEXT_LEN).collect();
        if bytes.len().is_multiple_of(STATUSTEXT_LEN) {
            chunks.push(&[]);
        }
        for (k, c) in chunks.iter().enumerate().take(256) {
            let mut w = Wr::new(54);
            w.u8(0, severity as u8)
                .put(1, c)
                .u16(51, id)
                .u8(53, k as u8);
            self.encode_payload(ids::STATUSTEXT, w.payload(), out);
        }
    }
}
