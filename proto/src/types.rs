//! Domain types that `sitl` and `offboard` see instead of MAVLink wire types.
//!
//! Frames: local NED (x north, y east, z down), body FRD, SI units, radians. Every `Option` is a
//! field the sender marked as used (type_mask bit clear); `None` means "ignore".

/// PX4 flight modes this vehicle implements. Encoded PX4-style in HEARTBEAT.custom_mode as
/// `sub << 24 | main << 16` (MAVLINK_CLIENTS.md §2.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FlightMode {
    /// POSCTL (main 3): "position hold" without sticks.
    Posctl,
    /// OFFBOARD (main 6).
    Offboard,
    /// AUTO.TAKEOFF (main 4, sub 2).
    AutoTakeoff,
    /// AUTO.LOITER (main 4, sub 3), "Hold".
    AutoLoiter,
    /// AUTO.LAND (main 4, sub 6).
    AutoLand,
}

/// PX4 main modes (PX4_CUSTOM_MAIN_MODE).
pub mod px4_main {
    pub const MANUAL: u8 = 1;
    pub const ALTCTL: u8 = 2;
    pub const POSCTL: u8 = 3;
    pub const AUTO: u8 = 4;
    pub const ACRO: u8 = 5;
    pub const OFFBOARD: u8 = 6;
    pub const STABILIZED: u8 = 7;
}

/// PX4 AUTO sub modes (PX4_CUSTOM_SUB_MODE_AUTO).
pub mod px4_auto_sub {
    pub const READY: u8 = 1;
    pub const TAKEOFF: u8 = 2;
    pub const LOITER: u8 = 3;
    pub const MISSION: u8 = 4;
    pub const RTL: u8 = 5;
    pub const LAND: u8 = 6;
}

impl FlightMode {
    /// All modes, in a stable order.
    pub const ALL: [FlightMode; 5] = [
        FlightMode::Posctl,
        FlightMode::Offboard,
        FlightMode::AutoTakeoff,
        FlightMode::AutoLoiter,
        FlightMode::AutoLand,
    ];

    /// (main, sub) PX4 mode numbers.
    pub fn px4_main_sub(self) -> (u8, u8) {
        match self {
            FlightMode::Posctl => (px4_main::POSCTL, 0),
            FlightMode::Offboard => (px4_main::OFFBOARD, 0),
            FlightMode::AutoTakeoff => (px4_main::AUTO, px4_auto_sub::TAKEOFF),
            FlightMode::AutoLoiter => (px4_main::AUTO, px4_auto_sub::LOITER),
            FlightMode::AutoLand => (px4_main::AUTO, px4_auto_sub::LAND),
        }
    }

    /// HEARTBEAT.custom_mode: `sub << 24 | main << 16`.
    pub fn custom_mode(self) -> u32 {
        let (main, sub) = self.px4_main_sub();
        (u32::from(sub) << 24) | (u32::from(main) << 16)
    }

    /// Decode PX4 (main, sub). Sub mode 0 of POSCTL/OFFBOARD is the only sub accepted for them;
    /// `None` for a mode this vehicle does not implement.
    pub fn from_px4(main: u8, sub: u8) -> Option<FlightMode> {
        match (main, sub) {
            (px4_main::POSCTL, 0) => Some(FlightMode::Posctl),
            (px4_main::OFFBOARD, _) => Some(FlightMode::Offboard),
            (px4_main::AUTO, px4_auto_sub::TAKEOFF) => Some(FlightMode::AutoTakeoff),
            (px4_main::AUTO, px4_auto_sub::LOITER) => Some(FlightMode::AutoLoiter),
            (px4_main::AUTO, px4_auto_sub::LAND) => Some(FlightMode::AutoLand),
            _ => None,
        }
    }

    /// Decode a full 32-bit custom_mode.
    pub fn from_custom_mode(custom_mode: u32) -> Option<FlightMode> {
        let main = ((custom_mode >> 16) & 0xFF) as u8;
        let sub = ((custom_mode >> 24) & 0xFF) as u8;
        FlightMode::from_px4(main, sub)
    }

    /// PX4 / pymavlink name of the mode.
    pub fn name(self) -> &'static str {
        match self {
            FlightMode::Posctl => "POSCTL",
            FlightMode::Offboard => "OFFBOARD",
            FlightMode::AutoTakeoff => "TAKEOFF",
            FlightMode::AutoLoiter => "LOITER",
            FlightMode::AutoLand => "LAND",
        }
    }
}

/// SET_POSITION_TARGET_LOCAL_NED translated: NED, metres, m/s, m/s^2, rad.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PositionTarget {
    pub position: Option<[f64; 3]>,
    pub velocity: Option<[f64; 3]>,
    pub acceleration: Option<[f64; 3]>,
    pub yaw: Option<f64>,
    pub yaw_rate: Option<f64>,
}

/// SET_ATTITUDE_TARGET translated. `q` is body->NED (w, x, y, z), as MAVLink sends it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AttitudeTarget {
    pub q: Option<[f64; 4]>,
    /// Body rates roll, pitch, yaw (rad/s) used as feed-forward.
    pub body_rates: Option<[f64; 3]>,
    pub thrust: Option<f64>,
    pub thrust_body: Option<[f64; 3]>,
}

/// Who sent a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Source {
    pub sysid: u8,
    pub compid: u8,
}

/// MAV_RESULT values used in COMMAND_ACK.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandResult {
    Accepted = 0,
    TemporarilyRejected = 1,
    Denied = 2,
    Unsupported = 3,
    Failed = 4,
    InProgress = 5,
}

/// A COMMAND_LONG / COMMAND_INT translated into what it asks for. Unused params may arrive as NaN
/// (MAVSDK) or 0 (pymavlink): the translation tolerates both.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// MAV_CMD_COMPONENT_ARM_DISARM (400): p1 = 1 arm, 0 disarm; p2 = 21196 (or 2989) force.
    ArmDisarm { arm: bool, force: bool },
    /// MAV_CMD_DO_SET_MODE (176): PX4 main/sub in p2/p3, or a packed 32-bit custom_mode in p2.
    SetMode { main: u8, sub: u8 },
    /// MAV_CMD_NAV_TAKEOFF (22): p7 altitude AMSL, `None` when NaN (then MIS_TAKEOFF_ALT).
    Takeoff { alt_amsl_m: Option<f64> },
    /// MAV_CMD_NAV_LAND (21).
    Land,
    /// MAV_CMD_SET_MESSAGE_INTERVAL (511): interval in microseconds, -1 disable, 0 default.
    SetMessageInterval { message_id: u32, interval_us: i64 },
    /// MAV_CMD_GET_MESSAGE_INTERVAL (510).
    GetMessageInterval { message_id: u32 },
    /// MAV_CMD_REQUEST_MESSAGE (512), and the legacy 520 / 410 mapped onto it.
    RequestMessage { message_id: u32, param2: f64 },
    /// Anything else: answered MAV_RESULT_UNSUPPORTED.
    Unsupported,
}

/// A command as received, with the header needed for its ACK.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandRequest {
    pub source: Source,
    /// The MAV_CMD number, echoed in COMMAND_ACK.
    pub command_id: u16,
    pub command: Command,
}

/// MAV_PARAM_TYPE subset used (PX4 uses only these two).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamType {
    Int32,
    Real32,
}

/// A parameter value with its type; INT32 travels bytewise in the float field (PX4 convention).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    Int32(i32),
    Real32(f32),
}
