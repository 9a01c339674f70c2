//! Offboard-side translation of vehicle telemetry frames into typed domain structs (the reverse
//! of the vehicle's [`crate::Outbound`] encoding). The sender is the frame's header.

use super::frame::Frame;
use super::ids;
use super::inbound::{attitude_fields, param_id, position_target};
use crate::types::{
    ActuatorOutputs, AttitudeEuler, AttitudeQuaternion, AttitudeTarget, AutopilotVersion,
    BatteryStatus, CommandAck, EstimatorStatusMsg, FlightMode, GlobalPosition, GpsRaw,
    HeartbeatInfo, HilStateQuaternion, HomePosition, LandedState, LocalPosition, ParamValue,
    PositionTarget, SetpointFrame, Severity, StatusText, SysStatus, SystemStatus, VfrHud,
};

/// A telemetry message as the offboard side (or a monitor) sees it.
#[derive(Debug, Clone, PartialEq)]
pub enum TelemetryMsg {
    /// HEARTBEAT of any sender.
    Heartbeat(HeartbeatInfo),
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
    LocalPosition(LocalPosition),
    /// GLOBAL_POSITION_INT: geodetic position, altitudes, NED velocity, heading.
    GlobalPosition(GlobalPosition),
    /// GPS_RAW_INT: the raw fix.
    GpsRaw(GpsRaw),
    /// VFR_HUD: speeds, altitude, climb, heading, throttle.
    VfrHud(VfrHud),
    /// HOME_POSITION: geodetic and local home.
    HomePosition(HomePosition),
    /// BATTERY_STATUS: voltage, current, charge used and left.
    BatteryStatus(BatteryStatus),
    /// ACTUATOR_OUTPUT_STATUS: motor speeds and tilts.
    ActuatorOutputs(ActuatorOutputs),
    /// SERVO_OUTPUT_RAW: PWM-like outputs.
    ServoOutputRaw {
        /// Timestamp (us since boot, wraps: the message's field is 32-bit).
        time_usec: u32,
        /// servo1_raw..servo8_raw (us).
        pwm: [u16; 8],
    },
    /// POSITION_TARGET_LOCAL_NED echo (`None` if its mask/frame is one we do not model).
    PositionTarget {
        /// Sender's time since boot (ms).
        time_boot_ms: u32,
        /// Frame of the setpoint (LOCAL_NED or BODY_NED).
        frame: SetpointFrame,
        /// The echoed setpoint (ignored fields `None`).
        target: PositionTarget,
    },
    /// ATTITUDE_TARGET echo (scalar thrust only: the message has no thrust_body).
    AttitudeTarget {
        /// Sender's time since boot (ms).
        time_boot_ms: u32,
        /// The echoed setpoint (ignored fields `None`).
        target: AttitudeTarget,
    },
    /// One STATUSTEXT frame; `id`/`chunk_seq` non-zero for a chunk of a longer text.
    StatusText {
        /// Severity and text of this frame.
        text: StatusText,
        /// Text id shared by the chunks of one text (0: not chunked).
        id: u16,
        /// Index of this chunk within its text.
        chunk_seq: u8,
    },
    /// COMMAND_ACK: the vehicle's answer to a command.
    CommandAck(CommandAck),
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
    /// MISSION_COUNT: the number of items of a plan being downloaded.
    MissionCount {
        /// Number of items.
        count: u16,
        /// MAV_MISSION_TYPE of the plan (see [`crate::types::mission_type`]).
        mission_type: u8,
    },
    /// MISSION_ACK: the vehicle's end of an upload.
    MissionAck {
        /// MAV_MISSION_RESULT (see [`crate::types::mission_result`]).
        result: u8,
        /// MAV_MISSION_TYPE of the plan (see [`crate::types::mission_type`]).
        mission_type: u8,
    },
    /// PING: a reply to our ping, or the vehicle's own request.
    Ping {
        /// Timestamp (us), echoed by the reply.
        time_usec: u64,
        /// PING sequence number.
        seq: u32,
        /// Addressed system (0: a request).
        target_system: u8,
        /// Addressed component.
        target_component: u8,
    },
    /// TIMESYNC: a request (tc1 = 0) or the reply to ours.
    Timesync {
        /// Time sync timestamp 1 (ns): 0 in a request, the responder's time in a reply.
        tc1: i64,
        /// Time sync timestamp 2 (ns): the requester's time, echoed.
        ts1: i64,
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
    /// HIL_STATE_QUATERNION: the simulator's truth.
    HilStateQuaternion(HilStateQuaternion),
}

fn hb(r: &super::frame::Rd<'_>) -> HeartbeatInfo {
    let custom_mode = r.u32(0);
    let base_mode = r.u8(6);
    // Clients decode custom_mode only when base_mode bit 0 says it is valid (MAVSDK does).
    let mode = if base_mode & 1 != 0 {
        FlightMode::from_custom_mode(custom_mode)
    } else {
        None
    };
    HeartbeatInfo {
        mode,
        armed: base_mode & 128 != 0,
        custom_mode,
        base_mode,
        system_status: SystemStatus::from_u8(r.u8(7)),
        mav_type: r.u8(4),
        autopilot: r.u8(5),
    }
}

fn f3(r: &super::frame::Rd<'_>, off: usize) -> [f64; 3] {
    [r.f32(off), r.f32(off + 4), r.f32(off + 8)].map(f64::from)
}

/// Translate a vehicle telemetry frame; `None` for messages not modelled here (or malformed).
pub fn translate_telemetry(frame: &Frame) -> Option<TelemetryMsg> {
    use TelemetryMsg as T;
    let r = frame.rd();
    Some(match frame.msg_id() {
        ids::HEARTBEAT => T::Heartbeat(hb(&r)),
        ids::SYS_STATUS => {
            let mv = r.u16(14);
            let ca = r.i16(16);
            T::SysStatus(SysStatus {
                sensors_present: r.u32(0),
                sensors_enabled: r.u32(4),
                sensors_health: r.u32(8),
                load_permille: r.u16(12),
                voltage_v: if mv == u16::MAX {
                    f64::NAN
                } else {
                    f64::from(mv) / 1000.0
                },
                current_a: if ca == -1 {
                    f64::NAN
                } else {
                    f64::from(ca) / 100.0
                },
                drop_rate_comm: r.u16(18),
                errors_comm: r.u16(20),
                battery_remaining_pct: r.i8(30),
            })
        }
        ids::ESTIMATOR_STATUS => T::EstimatorStatus(EstimatorStatusMsg {
            time_usec: r.u64(0),
            vel_ratio: f64::from(r.f32(8)),
            pos_horiz_ratio: f64::from(r.f32(12)),
            pos_vert_ratio: f64::from(r.f32(16)),
            mag_ratio: f64::from(r.f32(20)),
            hagl_ratio: f64::from(r.f32(24)),
            tas_ratio: f64::from(r.f32(28)),
            pos_horiz_accuracy: f64::from(r.f32(32)),
            pos_vert_accuracy: f64::from(r.f32(36)),
            flags: r.u16(40),
        }),
        ids::HIL_STATE_QUATERNION => T::HilStateQuaternion(HilStateQuaternion {
            time_usec: r.u64(0),
            q_nb: [r.f32(8), r.f32(12), r.f32(16), r.f32(20)].map(f64::from),
            w_b: f3(&r, 24),
            lat_deg: f64::from(r.i32(36)) * 1e-7,
            lon_deg: f64::from(r.i32(40)) * 1e-7,
            alt_m: f64::from(r.i32(44)) * 1e-3,
            v_n: [r.i16(48), r.i16(50), r.i16(52)].map(|v| f64::from(v) / 100.0),
            acc_b: [r.i16(58), r.i16(60), r.i16(62)].map(|v| f64::from(v) * 9.80665e-3),
        }),
        ids::EXTENDED_SYS_STATE => T::ExtendedSysState {
            landed_state: LandedState::from_u8(r.u8(1)),
        },
        ids::ATTITUDE => T::Attitude(AttitudeEuler {
            time_boot_ms: r.u32(0),
            euler: f3(&r, 4),
            w_b: f3(&r, 16),
        }),
        ids::ATTITUDE_QUATERNION => T::AttitudeQuaternion(AttitudeQuaternion {
            time_boot_ms: r.u32(0),
            q_nb: [r.f32(4), r.f32(8), r.f32(12), r.f32(16)].map(f64::from),
            w_b: f3(&r, 20),
        }),
        ids::LOCAL_POSITION_NED => T::LocalPosition(LocalPosition {
            time_boot_ms: r.u32(0),
            p_n: f3(&r, 4),
            v_n: f3(&r, 16),
        }),
        ids::GLOBAL_POSITION_INT => {
            let hdg = r.u16(26);
            T::GlobalPosition(GlobalPosition {
                time_boot_ms: r.u32(0),
                lat_deg: f64::from(r.i32(4)) * 1e-7,
                lon_deg: f64::from(r.i32(8)) * 1e-7,
                alt_m: f64::from(r.i32(12)) * 1e-3,
                relative_alt_m: f64::from(r.i32(16)) * 1e-3,
                v_n: [r.i16(20), r.i16(22), r.i16(24)].map(|v| f64::from(v) * 0.01),
                heading_deg: if hdg == u16::MAX {
                    None
                } else {
                    Some(f64::from(hdg) * 0.01)
                },
            })
        }
        ids::GPS_RAW_INT => T::GpsRaw(GpsRaw {
            time_usec: r.u64(0),
            lat_deg: f64::from(r.i32(8)) * 1e-7,
            lon_deg: f64::from(r.i32(12)) * 1e-7,
            alt_m: f64::from(r.i32(16)) * 1e-3,
            eph: f64::from(r.u16(20)) * 0.01,
            epv: f64::from(r.u16(22)) * 0.01,
            vel_ms: f64::from(r.u16(24)) * 0.01,
            cog_deg: f64::from(r.u16(26)) * 0.01,
            fix_type: r.u8(28),
            satellites_visible: r.u8(29),
        }),
        ids::VFR_HUD => T::VfrHud(VfrHud {
            airspeed: f64::from(r.f32(0)),
            groundspeed: f64::from(r.f32(4)),
            alt_m: f64::from(r.f32(8)),
            climb: f64::from(r.f32(12)),
            heading_deg: r.i16(16),
            throttle_pct: r.u16(18),
        }),
        ids::HOME_POSITION => T::HomePosition(HomePosition {
            lat_deg: f64::from(r.i32(0)) * 1e-7,
            lon_deg: f64::from(r.i32(4)) * 1e-7,
            alt_m: f64::from(r.i32(8)) * 1e-3,
            p_n: f3(&r, 12),
        }),
        ids::BATTERY_STATUS => {
            let mv = r.u16(10);
            let ca = r.i16(30);
            let consumed = r.i32(0);
            T::BatteryStatus(BatteryStatus {
                voltage_v: if mv == u16::MAX {
                    f64::NAN
                } else {
                    f64::from(mv) / 1000.0
                },
                current_a: if ca == -1 {
                    f64::NAN
                } else {
                    f64::from(ca) / 100.0
                },
                consumed_mah: if consumed == -1 {
                    f64::NAN
                } else {
                    f64::from(consumed)
                },
                remaining_pct: r.i8(35),
            })
        }
        ids::ACTUATOR_OUTPUT_STATUS => T::ActuatorOutputs(ActuatorOutputs {
            time_usec: r.u64(0),
            omega: f3(&r, 12),
            alpha: f3(&r, 24),
        }),
        ids::SERVO_OUTPUT_RAW => {
            let mut pwm = [0u16; 8];
            for (k, p) in pwm.iter_mut().enumerate() {
                *p = r.u16(4 + 2 * k);
            }
            T::ServoOutputRaw {
                time_usec: r.u32(0),
                pwm,
            }
        }
        ids::POSITION_TARGET_LOCAL_NED => {
            let (frame, target) = position_target(&r, 50).ok()?;
            T::PositionTarget {
                time_boot_ms: r.u32(0),
                frame,
                target,
            }
        }
        ids::ATTITUDE_TARGET => T::AttitudeTarget {
            time_boot_ms: r.u32(0),
            target: attitude_fields(&r, r.u8(36), None).ok()?,
        },
        ids::STATUSTEXT => {
            let raw = r.bytes::<50>(1);
            let n = raw.iter().position(|&c| c == 0).unwrap_or(50);
            let text = String::from_utf8_lossy(&raw[..n]).into_owned();
            T::StatusText {
                text: StatusText {
                    severity: Severity::from_u8(r.u8(0)),
                    text,
                },
                id: r.u16(51),
                chunk_seq: r.u8(53),
            }
        }
        ids::COMMAND_ACK => T::CommandAck(CommandAck {
            command: r.u16(0),
            result: r.u8(2),
            progress: r.u8(3),
            target_system: r.u8(8),
            target_component: r.u8(9),
        }),
        ids::PARAM_VALUE => T::ParamValue {
            name: param_id(&r.bytes::<16>(8)).ok()?,
            value: ParamValue::from_wire(r.f32(0), r.u8(24))?,
            count: r.u16(4),
            index: r.u16(6),
        },
        ids::MISSION_COUNT => T::MissionCount {
            count: r.u16(0),
            mission_type: r.u8(4),
        },
        ids::MISSION_ACK => T::MissionAck {
            result: r.u8(2),
            mission_type: r.u8(3),
        },
        ids::PING => T::Ping {
            time_usec: r.u64(0),
            seq: r.u32(8),
            target_system: r.u8(12),
            target_component: r.u8(13),
        },
        ids::TIMESYNC => T::Timesync {
            tc1: r.i64(0),
            ts1: r.i64(8),
        },
        ids::AUTOPILOT_VERSION => T::AutopilotVersion(AutopilotVersion {
            capabilities: r.u64(0),
            uid: r.u64(8),
            flight_sw_version: r.u32(16),
        }),
        ids::MESSAGE_INTERVAL => T::MessageInterval {
            interval_us: r.i32(0),
            message_id: r.u16(4),
        },
        _ => return None,
    })
}

/// Reassembles chunked STATUSTEXT (same sender and id, chunk_seq 0, 1, ...; a chunk shorter than
/// 50 bytes ends it). Unchunked texts (id 0) come out at once.
#[derive(Debug, Default)]
pub struct StatusTextAssembler {
    pending: Vec<Pending>,
}

/// A text being reassembled: (sysid, compid, id), severity, text so far, next chunk_seq.
type Pending = ((u8, u8, u16), Severity, String, u8);

impl StatusTextAssembler {
    /// An assembler with no partial text.
    pub fn new() -> StatusTextAssembler {
        StatusTextAssembler::default()
    }

    /// Feed one STATUSTEXT frame's content from sender (sysid, compid); returns a complete text.
    pub fn push(
        &mut self,
        sender: (u8, u8),
        text: StatusText,
        id: u16,
        chunk_seq: u8,
    ) -> Option<StatusText> {
        if id == 0 {
            return Some(text);
        }
        let key = (sender.0, sender.1, id);
        let last = text.text.len() < super::outbound::STATUSTEXT_LEN;
        let pos = self.pending.iter().position(|p| p.0 == key);
        match pos {
            None if chunk_seq == 0 => {
                if last {
                    return Some(text);
                }
                // Bound the memory a misbehaving sender can take.
                if self.pending.len() >= 16 {
                    self.pending.remove(0);
                }
                self.pending.push((key, text.severity, text.text, 1));
                None
            }
            None => None,
            Some(i) => {
                if self.pending[i].3 != chunk_seq {
                    // A lost chunk: give up on this text.
                    self.pending.remove(i);
                    return None;
                }
                self.pending[i].2.push_str(&text.text);
                self.pending[i].3 = chunk_seq.wrapping_add(1);
                if last {
                    let (_, severity, text, _) = self.pending.remove(i);
                    Some(StatusText { severity, text })
                } else {
                    None
                }
            }
        }
    }
}
