//! Typed outbound commands: a [`Command`] (the same type the vehicle side translates
//! COMMAND_LONG / COMMAND_INT into) encoded to its MAV_CMD number and seven params, so a sender
//! writes `Command::ArmDisarm { arm: true, force: false }` instead of a command number and a
//! param array. Encoding then translating gives the command back (tests/command_roundtrip.rs).
//!
//! ```
//! use proto::{Command, FlightMode, Outbound, Target};
//! let (id, p) = Command::set_mode(FlightMode::Offboard).params().unwrap();
//! assert_eq!((id, p[0], p[1]), (176, 1.0, 6.0));
//! let t = Target { system: 1, component: 1 };
//! assert!(Outbound::command_long(t, &Command::Land).is_some());
//! assert!(Outbound::command_long(t, &Command::Unsupported).is_none());
//! ```

use super::ids::cmd;
use super::outbound::Outbound;
use crate::types::{Command, FlightMode, Target};

/// PX4's (and MAVSDK's) COMPONENT_ARM_DISARM param2 that forces the arm/disarm.
pub const FORCE_ARM_MAGIC: f32 = 21196.0;

/// MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, DO_SET_MODE's param1 when p2/p3 carry a PX4 mode.
const CUSTOM_MODE_ENABLED: f32 = 1.0;

impl Command {
    /// DO_SET_MODE to a PX4 mode (main in param2, sub in param3).
    pub fn set_mode(mode: FlightMode) -> Command {
        let (main, sub) = mode.px4_main_sub();
        Command::SetMode { main, sub }
    }

    /// SET_MESSAGE_INTERVAL for `message_id` at `rate_hz` (rounded to whole microseconds);
    /// `rate_hz <= 0` (or NaN) disables the stream (interval -1).
    pub fn message_rate(message_id: u32, rate_hz: f64) -> Command {
        let interval_us = if rate_hz > 0.0 {
            (1e6 / rate_hz).round() as i64
        } else {
            -1
        };
        Command::SetMessageInterval {
            message_id,
            interval_us,
        }
    }

    /// The MAV_CMD number and COMMAND_LONG's seven params; `None` for [`Command::Unsupported`],
    /// which names no command. Params a command does not use are 0, or NaN where MAVLink
    /// reserves NaN for "unset" (takeoff/land yaw and position: the vehicle keeps its own).
    pub fn params(&self) -> Option<(u16, [f32; 7])> {
        let n = f32::NAN;
        Some(match *self {
            Command::ArmDisarm { arm, force } => (
                cmd::COMPONENT_ARM_DISARM,
                [
                    if arm { 1.0 } else { 0.0 },
                    if force { FORCE_ARM_MAGIC } else { 0.0 },
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                ],
            ),
            Command::SetMode { main, sub } => (
                cmd::DO_SET_MODE,
                [
                    CUSTOM_MODE_ENABLED,
                    f32::from(main),
                    f32::from(sub),
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                ],
            ),
            Command::Takeoff { alt_amsl_m } => (
                cmd::NAV_TAKEOFF,
                [0.0, 0.0, 0.0, n, n, n, alt_amsl_m.map_or(n, |a| a as f32)],
            ),
            Command::Land => (cmd::NAV_LAND, [0.0, 0.0, 0.0, n, n, n, n]),
            Command::ReturnToLaunch => (cmd::NAV_RETURN_TO_LAUNCH, [0.0; 7]),
            Command::MissionStart { first } => (
                cmd::MISSION_START,
                [f32::from(first), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            Command::SetMissionCurrent { seq } => (
                cmd::DO_SET_MISSION_CURRENT,
                [f32::from(seq), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            Command::SetMessageInterval {
                message_id,
                interval_us,
            } => (
                cmd::SET_MESSAGE_INTERVAL,
                [
                    message_id as f32,
                    interval_us as f32,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                ],
            ),
            Command::GetMessageInterval { message_id } => (
                cmd::GET_MESSAGE_INTERVAL,
                [message_id as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            Command::RequestMessage { message_id, param2 } => (
                cmd::REQUEST_MESSAGE,
                [message_id as f32, param2 as f32, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            Command::Unsupported => return None,
        })
    }
}

impl Outbound {
    /// COMMAND_LONG (first transmission, confirmation 0) carrying `command` to `target`;
    /// `None` for [`Command::Unsupported`].
    pub fn command_long(target: Target, command: &Command) -> Option<Outbound> {
        let (command, params) = command.params()?;
        Some(Outbound::CommandLong {
            target,
            command,
            confirmation: 0,
            params,
        })
    }

    /// COMMAND_INT carrying `command` to `target` in MAV_FRAME_GLOBAL (0): params 1..4 as
    /// given, param5/6 in x/y (an unset NaN as 0, none of these commands reads them) and
    /// param7 in z. `None` for [`Command::Unsupported`].
    pub fn command_int(target: Target, command: &Command) -> Option<Outbound> {
        let (command, p) = command.params()?;
        let int = |v: f32| if v.is_nan() { 0 } else { v.round() as i32 };
        Some(Outbound::CommandInt {
            target,
            command,
            frame: 0,
            params: [p[0], p[1], p[2], p[3]],
            x: int(p[4]),
            y: int(p[5]),
            z: p[6],
        })
    }
}
