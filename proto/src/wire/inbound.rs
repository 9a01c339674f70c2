//! Vehicle-side translation of received frames into typed inputs ("the receiver translates, it
//! never controls", PX4 mavlink_receiver): addressing checked, type_mask bits to `Option`s, frames
//! checked, bad values rejected with a reason. No state, no decisions.

use super::frame::{Frame, Rd};
use super::ids::{self, cmd};
use crate::signing::SigningKey;
use crate::types::{
    AttitudeTarget, Command, CommandRequest, CommandResult, MissionItem, ParamValue,
    PositionTarget, SetpointFrame, Source, SystemStatus,
};

/// Component id of the vehicle's autopilot (MAV_COMP_ID_AUTOPILOT1).
pub const AUTOPILOT_COMPID: u8 = 1;

/// Typed input for the vehicle.
#[derive(Debug, Clone, PartialEq)]
pub enum Inbound {
    /// A HEARTBEAT from anyone (GCS, offboard controller, another vehicle).
    Heartbeat {
        /// Sender of the message.
        source: Source,
        /// MAV_TYPE of the sender (6 GCS, 18 onboard controller, ...).
        mav_type: u8,
        /// MAV_AUTOPILOT of the sender (8 INVALID for a ground station).
        autopilot: u8,
        /// Autopilot-specific mode (PX4: `sub << 24 | main << 16`).
        custom_mode: u32,
        /// MAV_MODE_FLAG bits.
        base_mode: u8,
        /// MAV_STATE of the sender.
        system_status: SystemStatus,
    },
    /// COMMAND_LONG or COMMAND_INT addressed to us: answer with one COMMAND_ACK.
    Command(CommandRequest),
    /// SET_MODE (#11): the full 32-bit custom_mode (QGC's PX4 path; no ACK expected).
    SetMode {
        /// Sender of the message.
        source: Source,
        /// Autopilot-specific mode (PX4: `sub << 24 | main << 16`).
        custom_mode: u32,
        /// MAV_MODE_FLAG bits.
        base_mode: u8,
    },
    /// SET_POSITION_TARGET_LOCAL_NED. With `frame == BodyNed` position is `None` and velocity /
    /// acceleration are body-yaw-frame values the vehicle must rotate into NED.
    PositionTarget {
        /// Sender of the message.
        source: Source,
        /// Frame of the setpoint (LOCAL_NED or BODY_NED).
        frame: SetpointFrame,
        /// The used fields of the setpoint (type_mask bits clear).
        target: PositionTarget,
    },
    /// SET_ATTITUDE_TARGET (q normalised).
    AttitudeTarget {
        /// Sender of the message.
        source: Source,
        /// The used fields of the setpoint (type_mask bits clear).
        target: AttitudeTarget,
    },
    /// PARAM_REQUEST_LIST: send every parameter.
    ParamRequestList {
        /// Sender of the message.
        source: Source,
    },
    /// PARAM_REQUEST_READ: by name when `index == -1`, else by index (`name` as sent, if any).
    ParamRequestRead {
        /// Sender of the message.
        source: Source,
        /// param_id, `None` when empty.
        name: Option<String>,
        /// param_index, -1 to read by name.
        index: i16,
    },
    /// PARAM_SET: set one parameter by name (answered with PARAM_VALUE).
    ParamSet {
        /// Sender of the message.
        source: Source,
        /// param_id.
        name: String,
        /// The new value with its MAV_PARAM_TYPE.
        value: ParamValue,
    },
    /// MISSION_REQUEST_LIST: the start of a download of one plan.
    MissionRequestList {
        /// Sender of the message.
        source: Source,
        /// MAV_MISSION_TYPE of the plan (see [`crate::types::mission_type`]).
        mission_type: u8,
    },
    /// MISSION_CLEAR_ALL: delete one plan (or all, mission type 255).
    MissionClearAll {
        /// Sender of the message.
        source: Source,
        /// MAV_MISSION_TYPE of the plan (see [`crate::types::mission_type`]).
        mission_type: u8,
    },
    /// MISSION_ACK: the end of a transfer (the ground's result of our download).
    MissionAck {
        /// Sender of the message.
        source: Source,
        /// MAV_MISSION_RESULT (see [`crate::types::mission_result`]).
        result: u8,
        /// MAV_MISSION_TYPE of the plan (see [`crate::types::mission_type`]).
        mission_type: u8,
    },
    /// MISSION_COUNT from the ground: the start of an upload of `count` items.
    MissionCount {
        /// Sender of the message.
        source: Source,
        /// Number of items to follow.
        count: u16,
        /// MAV_MISSION_TYPE of the plan (see [`crate::types::mission_type`]).
        mission_type: u8,
    },
    /// MISSION_ITEM_INT (`int`) or the legacy MISSION_ITEM, x/y in natural units.
    MissionItem {
        /// Sender of the message.
        source: Source,
        /// The item, x/y in natural units.
        item: MissionItem,
        /// The _INT form of the message was used (answered in kind).
        int: bool,
    },
    /// MISSION_REQUEST_INT (`int`) or the legacy MISSION_REQUEST: a download asks for item `seq`.
    MissionRequest {
        /// Sender of the message.
        source: Source,
        /// Index of the item asked for.
        seq: u16,
        /// MAV_MISSION_TYPE of the plan (see [`crate::types::mission_type`]).
        mission_type: u8,
        /// The _INT form of the message was used (answered in kind).
        int: bool,
    },
    /// MISSION_SET_CURRENT.
    MissionSetCurrent {
        /// Sender of the message.
        source: Source,
        /// Index of the item to make current.
        seq: u16,
    },
    /// PING: a request when `target_system == 0` (answer with the same seq/time_usec addressed to
    /// the sender), else a reply to our own ping.
    Ping {
        /// Sender of the message.
        source: Source,
        /// PING sequence number.
        seq: u32,
        /// Sender's timestamp (us), echoed in the reply.
        time_usec: u64,
        /// Addressed system (0: a request to all).
        target_system: u8,
        /// Addressed component (0: all).
        target_component: u8,
    },
    /// TIMESYNC: a request when `tc1 == 0` (answer tc1 = our time ns, ts1 echoed).
    Timesync {
        /// Sender of the message.
        source: Source,
        /// Time sync timestamp 1 (ns): 0 in a request, the responder's time in a reply.
        tc1: i64,
        /// Time sync timestamp 2 (ns): the requester's time, echoed.
        ts1: i64,
    },
    /// SYSTEM_TIME: the sender's clock. In lockstep (docs/lockstep.md) the clock master's
    /// `time_boot_ms` on the API link is the grant to advance sim time to that instant.
    SystemTime {
        /// Sender of the message.
        source: Source,
        /// Sender's UNIX time (us), 0 when unknown.
        time_unix_usec: u64,
        /// Sender's time since boot (ms).
        time_boot_ms: u32,
    },
    /// SETUP_SIGNING addressed to us. Never log or forward it.
    SetupSigning {
        /// Sender of the message.
        source: Source,
        /// The 32-byte signing key.
        key: SigningKey,
        /// Signing timestamp to start from (10 us units since 2015-01-01).
        initial_timestamp: u64,
    },
    /// A valid message we deliberately ignore (REQUEST_DATA_STREAM, RADIO_STATUS, ...).
    Other(u32),
}

impl Inbound {
    /// Sender, for the variants that carry one.
    pub fn source(&self) -> Option<Source> {
        Some(match self {
            Inbound::Heartbeat { source, .. }
            | Inbound::SetMode { source, .. }
            | Inbound::PositionTarget { source, .. }
            | Inbound::AttitudeTarget { source, .. }
            | Inbound::ParamRequestList { source }
            | Inbound::ParamRequestRead { source, .. }
            | Inbound::ParamSet { source, .. }
            | Inbound::MissionRequestList { source, .. }
            | Inbound::MissionClearAll { source, .. }
            | Inbound::MissionAck { source, .. }
            | Inbound::MissionCount { source, .. }
            | Inbound::MissionItem { source, .. }
            | Inbound::MissionRequest { source, .. }
            | Inbound::MissionSetCurrent { source, .. }
            | Inbound::Ping { source, .. }
            | Inbound::Timesync { source, .. }
            | Inbound::SystemTime { source, .. }
            | Inbound::SetupSigning { source, .. } => *source,
            Inbound::Command(c) => c.source,
            Inbound::Other(_) => return None,
        })
    }
}

/// Why a frame was not turned into an input. Count it ([`crate::RxStats::count_rejection`]);
/// setpoint rejections are reported once by STATUSTEXT (DESIGN §2).
#[derive(Debug, Clone, PartialEq)]
pub enum Rejected {
    /// Addressed to another system or component.
    NotForUs,
    /// A field the sender marked as used is NaN or infinite: the whole setpoint is rejected.
    NonFinite {
        /// Name of the offending field.
        field: &'static str,
    },
    /// MAV_FRAME other than LOCAL_NED (1) or BODY_NED (8).
    UnsupportedFrame(u8),
    /// A value outside what the message allows.
    OutOfRange {
        /// Name of the offending field.
        field: &'static str,
        /// The value sent.
        value: f64,
    },
    /// A valid message asking for something not implemented (e.g. force setpoints, a partial
    /// position mask).
    Unsupported(&'static str),
    /// A COMMAND_LONG/INT with invalid parameters: still answer it, with [`Rejected::command_ack`].
    BadCommand {
        /// Sender of the message.
        source: Source,
        /// MAV_CMD number, echoed in the ACK.
        command_id: u16,
        /// Name of the offending parameter (e.g. "param2").
        field: &'static str,
        /// The value sent.
        value: f64,
    },
    /// Malformed content (e.g. a param id that is not ASCII, an unknown param type).
    BadPayload(&'static str),
    /// Unsigned frame on a link that requires signing.
    Unsigned,
    /// Signature does not match the key.
    BadSignature,
    /// Signature timestamp not newer than the last one of its stream (or a stale new stream).
    Replay,
}

impl Rejected {
    /// For a rejected command, the COMMAND_ACK it still deserves: (to, command, DENIED).
    pub fn command_ack(&self) -> Option<(Source, u16, CommandResult)> {
        match self {
            Rejected::BadCommand {
                source, command_id, ..
            } => Some((*source, *command_id, CommandResult::Denied)),
            _ => None,
        }
    }
}

impl std::fmt::Display for Rejected {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Rejected::NotForUs => write!(f, "addressed to another system/component"),
            Rejected::NonFinite { field } => write!(f, "non-finite value in used field {field}"),
            Rejected::UnsupportedFrame(fr) => write!(
                f,
                "coordinate frame {fr} unsupported (use 1 LOCAL_NED or 8 BODY_NED)"
            ),
            Rejected::OutOfRange { field, value } => write!(f, "{field} = {value} out of range"),
            Rejected::Unsupported(what) => write!(f, "unsupported: {what}"),
            Rejected::BadCommand {
                command_id,
                field,
                value,
                ..
            } => {
                write!(f, "command {command_id}: invalid {field} = {value}")
            }
            Rejected::BadPayload(what) => write!(f, "malformed payload: {what}"),
            Rejected::Unsigned => write!(f, "unsigned frame on a signed link"),
            Rejected::BadSignature => write!(f, "bad signature"),
            Rejected::Replay => write!(f, "signature timestamp replayed or stale"),
        }
    }
}

impl std::error::Error for Rejected {}

/// True when (target_system, target_component) addresses vehicle `own_sysid`, component 1.
/// 0 is "everyone" for both (pymavlink sends component 0 on commands, QGC on param requests).
pub fn addressed_to(target_system: u8, target_component: u8, own_sysid: u8) -> bool {
    (target_system == 0 || target_system == own_sysid)
        && (target_component == 0 || target_component == AUTOPILOT_COMPID)
}

fn check_target(ts: u8, tc: u8, own: u8) -> Result<(), Rejected> {
    if addressed_to(ts, tc, own) {
        Ok(())
    } else {
        Err(Rejected::NotForUs)
    }
}

/// Translate one frame for vehicle `own_sysid` (compid 1).
///
/// # Errors
/// [`Rejected`] says why the frame is not an input; nothing here panics on any payload.
pub fn translate(frame: &Frame, own_sysid: u8) -> Result<Inbound, Rejected> {
    let r = frame.rd();
    let source = frame.header.source();
    match frame.msg_id() {
        ids::HEARTBEAT => Ok(Inbound::Heartbeat {
            source,
            custom_mode: r.u32(0),
            mav_type: r.u8(4),
            autopilot: r.u8(5),
            base_mode: r.u8(6),
            system_status: SystemStatus::from_u8(r.u8(7)),
        }),
        ids::COMMAND_LONG => {
            check_target(r.u8(30), r.u8(31), own_sysid)?;
            let p = [
                r.f32(0),
                r.f32(4),
                r.f32(8),
                r.f32(12),
                r.f32(16),
                r.f32(20),
                r.f32(24),
            ]
            .map(f64::from);
            command(source, r.u16(28), p).map(Inbound::Command)
        }
        ids::COMMAND_INT => {
            check_target(r.u8(30), r.u8(31), own_sysid)?;
            // x, y are scaled integers (degE7 for lat/lon); none of our commands use them.
            let p = [
                f64::from(r.f32(0)),
                f64::from(r.f32(4)),
                f64::from(r.f32(8)),
                f64::from(r.f32(12)),
                f64::from(r.i32(16)),
                f64::from(r.i32(20)),
                f64::from(r.f32(24)),
            ];
            command(source, r.u16(28), p).map(Inbound::Command)
        }
        ids::SET_MODE => {
            let ts = r.u8(4);
            if ts != own_sysid && ts != 0 {
                return Err(Rejected::NotForUs);
            }
            Ok(Inbound::SetMode {
                source,
                custom_mode: r.u32(0),
                base_mode: r.u8(5),
            })
        }
        ids::SET_POSITION_TARGET_LOCAL_NED => {
            check_target(r.u8(50), r.u8(51), own_sysid)?;
            let (frame, target) = position_target(&r, 52)?;
            Ok(Inbound::PositionTarget {
                source,
                frame,
                target,
            })
        }
        ids::SET_ATTITUDE_TARGET => {
            check_target(r.u8(36), r.u8(37), own_sysid)?;
            Ok(Inbound::AttitudeTarget {
                source,
                target: attitude_target(&r)?,
            })
        }
        ids::PARAM_REQUEST_LIST => {
            check_target(r.u8(0), r.u8(1), own_sysid)?;
            Ok(Inbound::ParamRequestList { source })
        }
        ids::PARAM_REQUEST_READ => {
            check_target(r.u8(2), r.u8(3), own_sysid)?;
            let index = r.i16(0);
            let name = param_id(&r.bytes::<16>(4))?;
            let name = if name.is_empty() { None } else { Some(name) };
            if index == -1 && name.is_none() {
                return Err(Rejected::BadPayload("param_id empty with param_index -1"));
            }
            Ok(Inbound::ParamRequestRead {
                source,
                name,
                index,
            })
        }
        ids::PARAM_SET => {
            check_target(r.u8(4), r.u8(5), own_sysid)?;
            let name = param_id(&r.bytes::<16>(6))?;
            if name.is_empty() {
                return Err(Rejected::BadPayload("param_id empty"));
            }
            let value =
                param_value_any(r.f32(0), r.u8(22)).ok_or(Rejected::BadPayload("param_type"))?;
            Ok(Inbound::ParamSet {
                source,
                name,
                value,
            })
        }
        ids::MISSION_REQUEST_LIST => {
            check_target(r.u8(0), r.u8(1), own_sysid)?;
            Ok(Inbound::MissionRequestList {
                source,
                mission_type: r.u8(2),
            })
        }
        ids::MISSION_CLEAR_ALL => {
            check_target(r.u8(0), r.u8(1), own_sysid)?;
            Ok(Inbound::MissionClearAll {
                source,
                mission_type: r.u8(2),
            })
        }
        ids::MISSION_ACK => {
            check_target(r.u8(0), r.u8(1), own_sysid)?;
            Ok(Inbound::MissionAck {
                source,
                result: r.u8(2),
                mission_type: r.u8(3),
            })
        }
        ids::MISSION_COUNT => {
            check_target(r.u8(2), r.u8(3), own_sysid)?;
            Ok(Inbound::MissionCount {
                source,
                count: r.u16(0),
                mission_type: r.u8(4),
            })
        }
        ids::MISSION_ITEM | ids::MISSION_ITEM_INT => {
            check_target(r.u8(32), r.u8(33), own_sysid)?;
            let int = frame.msg_id() == ids::MISSION_ITEM_INT;
            let fr = r.u8(34);
            let (x, y) = if int {
                (
                    MissionItem::natural_xy(fr, r.i32(16)),
                    MissionItem::natural_xy(fr, r.i32(20)),
                )
            } else {
                (f64::from(r.f32(16)), f64::from(r.f32(20)))
            };
            let item = MissionItem {
                seq: r.u16(28),
                frame: fr,
                command: r.u16(30),
                current: r.u8(35) != 0,
                autocontinue: r.u8(36) != 0,
                params: [r.f32(0), r.f32(4), r.f32(8), r.f32(12)],
                x,
                y,
                z: r.f32(24),
                mission_type: r.u8(37),
            };
            Ok(Inbound::MissionItem { source, item, int })
        }
        ids::MISSION_REQUEST | ids::MISSION_REQUEST_INT => {
            check_target(r.u8(2), r.u8(3), own_sysid)?;
            let int = frame.msg_id() == ids::MISSION_REQUEST_INT;
            Ok(Inbound::MissionRequest {
                source,
                seq: r.u16(0),
                mission_type: r.u8(4),
                int,
            })
        }
        ids::MISSION_SET_CURRENT => {
            check_target(r.u8(2), r.u8(3), own_sysid)?;
            Ok(Inbound::MissionSetCurrent {
                source,
                seq: r.u16(0),
            })
        }
        ids::PING => {
            let (ts, tc) = (r.u8(12), r.u8(13));
            if ts != 0 {
                check_target(ts, tc, own_sysid)?;
            }
            Ok(Inbound::Ping {
                source,
                time_usec: r.u64(0),
                seq: r.u32(8),
                target_system: ts,
                target_component: tc,
            })
        }
        ids::TIMESYNC => {
            // target fields are a v2 extension; 0 (or absent) is a broadcast.
            let (ts, tc) = (r.u8(16), r.u8(17));
            if ts != 0 {
                check_target(ts, tc, own_sysid)?;
            }
            Ok(Inbound::Timesync {
                source,
                tc1: r.i64(0),
                ts1: r.i64(8),
            })
        }
        ids::SYSTEM_TIME => Ok(Inbound::SystemTime {
            source,
            time_unix_usec: r.u64(0),
            time_boot_ms: r.u32(8),
        }),
        ids::SETUP_SIGNING => {
            // Only an explicit system address: a broadcast key change is refused.
            if r.u8(8) != own_sysid || !addressed_to(r.u8(8), r.u8(9), own_sysid) {
                return Err(Rejected::NotForUs);
            }
            Ok(Inbound::SetupSigning {
                source,
                initial_timestamp: r.u64(0),
                key: SigningKey::from_bytes(r.bytes::<32>(10)),
            })
        }
        other => Ok(Inbound::Other(other)),
    }
}

fn is_unset(v: f64) -> bool {
    v.is_nan() || v == 0.0
}

/// An integer-valued param in `lo..=hi`, or `None`.
fn int_param(v: f64, lo: f64, hi: f64) -> Option<i64> {
    if v.is_finite() && v.fract() == 0.0 && v >= lo && v <= hi {
        Some(v as i64)
    } else {
        None
    }
}

/// COMMAND_LONG/INT params to a [`Command`]. Unused params may be NaN (MAVSDK) or 0 (pymavlink).
fn command(source: Source, command_id: u16, p: [f64; 7]) -> Result<CommandRequest, Rejected> {
    let bad = |field: &'static str, value: f64| Rejected::BadCommand {
        source,
        command_id,
        field,
        value,
    };
    let c = match command_id {
        cmd::COMPONENT_ARM_DISARM => {
            let arm = if p[0] == 1.0 {
                true
            } else if p[0] == 0.0 {
                false
            } else {
                return Err(bad("param1", p[0]));
            };
            // 21196 is PX4's (and MAVSDK's) force; 2989 the ArduPilot value QGC/MAVProxy send.
            let force = p[1] == 21196.0 || p[1] == 2989.0;
            Command::ArmDisarm { arm, force }
        }
        cmd::DO_SET_MODE => {
            // p1 = MAV_MODE flags (bit 0 = custom); some tools leave it 0/NaN: tolerate that.
            let raw = p[1];
            let v = int_param(raw, 0.0, f64::from(u32::MAX)).ok_or_else(|| bad("param2", raw))?;
            if v <= 255 {
                let sub = if is_unset(p[2]) {
                    0
                } else {
                    int_param(p[2], 0.0, 255.0).ok_or_else(|| bad("param3", p[2]))?
                };
                Command::SetMode {
                    main: v as u8,
                    sub: sub as u8,
                }
            } else {
                // A packed 32-bit custom_mode in p2 (QGC's APM path, some tools); exact in f32
                // because PX4 modes use only bits 16..31.
                let cm = v as u32;
                Command::SetMode {
                    main: ((cm >> 16) & 0xFF) as u8,
                    sub: ((cm >> 24) & 0xFF) as u8,
                }
            }
        }
        cmd::NAV_TAKEOFF => {
            let alt = p[6];
            if alt.is_infinite() {
                return Err(bad("param7", alt));
            }
            Command::Takeoff {
                alt_amsl_m: if alt.is_nan() { None } else { Some(alt) },
            }
        }
        cmd::NAV_LAND => Command::Land,
        cmd::NAV_RETURN_TO_LAUNCH => Command::ReturnToLaunch,
        cmd::MISSION_START => {
            let first = if is_unset(p[0]) {
                0
            } else {
                int_param(p[0], 0.0, 65535.0).ok_or_else(|| bad("param1", p[0]))?
            };
            Command::MissionStart {
                first: first as u16,
            }
        }
        cmd::DO_SET_MISSION_CURRENT => {
            let seq = if p[0].is_nan() {
                0
            } else {
                int_param(p[0], 0.0, 65535.0).ok_or_else(|| bad("param1", p[0]))?
            };
            Command::SetMissionCurrent { seq: seq as u16 }
        }
        cmd::SET_MESSAGE_INTERVAL => {
            let id = int_param(p[0], 0.0, 16_777_215.0).ok_or_else(|| bad("param1", p[0]))?;
            let iv = if p[1].is_nan() {
                0
            } else {
                int_param(p[1], -1.0, 1e12).ok_or_else(|| bad("param2", p[1]))?
            };
            Command::SetMessageInterval {
                message_id: id as u32,
                interval_us: iv,
            }
        }
        cmd::GET_MESSAGE_INTERVAL => {
            let id = int_param(p[0], 0.0, 16_777_215.0).ok_or_else(|| bad("param1", p[0]))?;
            Command::GetMessageInterval {
                message_id: id as u32,
            }
        }
        cmd::REQUEST_MESSAGE => {
            let id = int_param(p[0], 0.0, 16_777_215.0).ok_or_else(|| bad("param1", p[0]))?;
            Command::RequestMessage {
                message_id: id as u32,
                param2: if p[1].is_nan() { 0.0 } else { p[1] },
            }
        }
        // Legacy requests mapped onto REQUEST_MESSAGE (MAVLINK_CLIENTS §9.2).
        cmd::REQUEST_AUTOPILOT_CAPABILITIES => Command::RequestMessage {
            message_id: ids::AUTOPILOT_VERSION,
            param2: 0.0,
        },
        cmd::GET_HOME_POSITION => Command::RequestMessage {
            message_id: ids::HOME_POSITION,
            param2: 0.0,
        },
        cmd::REQUEST_PROTOCOL_VERSION => Command::RequestMessage {
            message_id: 300,
            param2: 0.0,
        },
        _ => Command::Unsupported,
    };
    Ok(CommandRequest {
        source,
        command_id,
        command: c,
    })
}

/// POSITION_TARGET_TYPEMASK bits (set = ignore).
#[allow(
    missing_docs,
    reason = "POSITION_TARGET_TYPEMASK bits under MAVLink's names"
)]
pub mod position_mask {
    pub const X: u16 = 1;
    pub const Y: u16 = 2;
    pub const Z: u16 = 4;
    pub const VX: u16 = 8;
    pub const VY: u16 = 16;
    pub const VZ: u16 = 32;
    pub const AX: u16 = 64;
    pub const AY: u16 = 128;
    pub const AZ: u16 = 256;
    pub const FORCE_SET: u16 = 512;
    pub const YAW: u16 = 1024;
    pub const YAW_RATE: u16 = 2048;
    pub const POSITION: u16 = X | Y | Z;
    pub const VELOCITY: u16 = VX | VY | VZ;
    pub const ACCELERATION: u16 = AX | AY | AZ;
}

/// ATTITUDE_TARGET_TYPEMASK bits (set = ignore, except THRUST_BODY_SET).
#[allow(
    missing_docs,
    reason = "ATTITUDE_TARGET_TYPEMASK bits under MAVLink's names"
)]
pub mod attitude_mask {
    pub const ROLL_RATE: u8 = 1;
    pub const PITCH_RATE: u8 = 2;
    pub const YAW_RATE: u8 = 4;
    pub const BODY_RATES: u8 = ROLL_RATE | PITCH_RATE | YAW_RATE;
    pub const THRUST_BODY_SET: u8 = 32;
    pub const THROTTLE: u8 = 64;
    pub const ATTITUDE: u8 = 128;
}

/// A 3-vector group: `None` when all three ignore bits are set, the values when none is; a
/// partial mask is not representable in [`PositionTarget`] and is refused.
fn group3(
    mask: u16,
    bits: u16,
    v: [f32; 3],
    names: [&'static str; 3],
    what: &'static str,
) -> Result<Option<[f64; 3]>, Rejected> {
    let ign = mask & bits;
    if ign == bits {
        return Ok(None);
    }
    if ign != 0 {
        return Err(Rejected::Unsupported(what));
    }
    for (k, x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(Rejected::NonFinite { field: names[k] });
        }
    }
    Ok(Some(v.map(f64::from)))
}

fn scalar(mask: u16, bit: u16, v: f32, name: &'static str) -> Result<Option<f64>, Rejected> {
    if mask & bit != 0 {
        return Ok(None);
    }
    if !v.is_finite() {
        return Err(Rejected::NonFinite { field: name });
    }
    Ok(Some(f64::from(v)))
}

/// Shared by SET_POSITION_TARGET_LOCAL_NED and POSITION_TARGET_LOCAL_NED (same first 50 bytes).
pub(crate) fn position_target(
    r: &Rd<'_>,
    frame_off: usize,
) -> Result<(SetpointFrame, PositionTarget), Rejected> {
    use position_mask as m;
    let mask = r.u16(48);
    let frame = match r.u8(frame_off) {
        1 => SetpointFrame::LocalNed,
        8 => SetpointFrame::BodyNed,
        other => return Err(Rejected::UnsupportedFrame(other)),
    };
    let pos = [r.f32(4), r.f32(8), r.f32(12)];
    let vel = [r.f32(16), r.f32(20), r.f32(24)];
    let acc = [r.f32(28), r.f32(32), r.f32(36)];
    let mut t = PositionTarget {
        position: group3(
            mask,
            m::POSITION,
            pos,
            ["x", "y", "z"],
            "partial position mask",
        )?,
        velocity: group3(
            mask,
            m::VELOCITY,
            vel,
            ["vx", "vy", "vz"],
            "partial velocity mask",
        )?,
        acceleration: group3(
            mask,
            m::ACCELERATION,
            acc,
            ["afx", "afy", "afz"],
            "partial acceleration mask",
        )?,
        yaw: scalar(mask, m::YAW, r.f32(40), "yaw")?,
        yaw_rate: scalar(mask, m::YAW_RATE, r.f32(44), "yaw_rate")?,
    };
    if mask & m::FORCE_SET != 0 && t.acceleration.is_some() {
        return Err(Rejected::Unsupported("force setpoints (FORCE_SET)"));
    }
    if frame == SetpointFrame::BodyNed {
        // PX4: position is ignored in BODY_NED.
        t.position = None;
    }
    if t == PositionTarget::default() {
        return Err(Rejected::Unsupported("setpoint ignores every field"));
    }
    Ok((frame, t))
}

/// Shared by SET_ATTITUDE_TARGET (mask at 38, thrust_body at 39) and ATTITUDE_TARGET (mask at 36).
pub(crate) fn attitude_fields(
    r: &Rd<'_>,
    mask: u8,
    thrust_body_off: Option<usize>,
) -> Result<AttitudeTarget, Rejected> {
    use attitude_mask as m;
    let mut t = AttitudeTarget::default();
    if mask & m::ATTITUDE == 0 {
        let q = [r.f32(4), r.f32(8), r.f32(12), r.f32(16)];
        for (k, x) in q.iter().enumerate() {
            if !x.is_finite() {
                return Err(Rejected::NonFinite {
                    field: ["q[0]", "q[1]", "q[2]", "q[3]"][k],
                });
            }
        }
        let q = q.map(f64::from);
        let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        // f32 senders are never exactly unit; anything far off is not a rotation.
        if (n - 1.0).abs() > 0.1 {
            return Err(Rejected::OutOfRange {
                field: "q (norm)",
                value: n,
            });
        }
        t.q = Some(q.map(|x| x / n));
    }
    let rates = mask & m::BODY_RATES;
    if rates == 0 {
        let w = [r.f32(20), r.f32(24), r.f32(28)];
        for (k, x) in w.iter().enumerate() {
            if !x.is_finite() {
                return Err(Rejected::NonFinite {
                    field: ["body_roll_rate", "body_pitch_rate", "body_yaw_rate"][k],
                });
            }
        }
        t.body_rates = Some(w.map(f64::from));
    } else if rates != m::BODY_RATES {
        return Err(Rejected::Unsupported("partial body-rate mask"));
    }
    if mask & m::THRUST_BODY_SET != 0 {
        if let Some(off) = thrust_body_off {
            let tb = [r.f32(off), r.f32(off + 4), r.f32(off + 8)];
            for (k, x) in tb.iter().enumerate() {
                if !x.is_finite() {
                    return Err(Rejected::NonFinite {
                        field: ["thrust_body[0]", "thrust_body[1]", "thrust_body[2]"][k],
                    });
                }
                if x.abs() > 1.0 {
                    return Err(Rejected::OutOfRange {
                        field: "thrust_body",
                        value: f64::from(*x),
                    });
                }
            }
            t.thrust_body = Some(tb.map(f64::from));
        }
    } else if mask & m::THROTTLE == 0 {
        let th = r.f32(32);
        if !th.is_finite() {
            return Err(Rejected::NonFinite { field: "thrust" });
        }
        if th.abs() > 1.0 {
            return Err(Rejected::OutOfRange {
                field: "thrust",
                value: f64::from(th),
            });
        }
        t.thrust = Some(f64::from(th));
    }
    Ok(t)
}

fn attitude_target(r: &Rd<'_>) -> Result<AttitudeTarget, Rejected> {
    let t = attitude_fields(r, r.u8(38), Some(39))?;
    if t == AttitudeTarget::default() {
        return Err(Rejected::Unsupported("attitude target ignores every field"));
    }
    Ok(t)
}

/// A param_id (16 bytes, NUL-terminated only when shorter) as a String; printable ASCII only.
pub(crate) fn param_id(b: &[u8; 16]) -> Result<String, Rejected> {
    let n = b.iter().position(|&c| c == 0).unwrap_or(16);
    let s = &b[..n];
    if s.iter().all(|c| c.is_ascii_graphic()) {
        Ok(s.iter().map(|&c| c as char).collect())
    } else {
        Err(Rejected::BadPayload("param_id not printable ASCII"))
    }
}

/// PARAM_SET value of any integer width, bytewise (MAV_PARAM_TYPE 1..=6), or REAL32 (9).
fn param_value_any(v: f32, ty: u8) -> Option<ParamValue> {
    let bits = v.to_bits();
    Some(match ty {
        1 => ParamValue::Int32(i32::from(bits as u8)),
        2 => ParamValue::Int32(i32::from(bits as u8 as i8)),
        3 => ParamValue::Int32(i32::from(bits as u16)),
        4 => ParamValue::Int32(i32::from(bits as u16 as i16)),
        5 | 6 => ParamValue::Int32(bits as i32),
        9 => ParamValue::Real32(v),
        _ => return None,
    })
}
