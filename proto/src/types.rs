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
    /// AUTO.MISSION (main 4, sub 4): flies the uploaded mission.
    AutoMission,
    /// AUTO.RTL (main 4, sub 5), "Return": climb, fly home, land, disarm.
    AutoRtl,
}

/// PX4 main modes (PX4_CUSTOM_MAIN_MODE).
#[allow(
    missing_docs,
    reason = "PX4_CUSTOM_MAIN_MODE entries under PX4's names"
)]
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
#[allow(
    missing_docs,
    reason = "PX4_CUSTOM_SUB_MODE_AUTO entries under PX4's names"
)]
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
    pub const ALL: [FlightMode; 7] = [
        FlightMode::Posctl,
        FlightMode::Offboard,
        FlightMode::AutoTakeoff,
        FlightMode::AutoLoiter,
        FlightMode::AutoLand,
        FlightMode::AutoMission,
        FlightMode::AutoRtl,
    ];

    /// (main, sub) PX4 mode numbers.
    pub fn px4_main_sub(self) -> (u8, u8) {
        match self {
            FlightMode::Posctl => (px4_main::POSCTL, 0),
            FlightMode::Offboard => (px4_main::OFFBOARD, 0),
            FlightMode::AutoTakeoff => (px4_main::AUTO, px4_auto_sub::TAKEOFF),
            FlightMode::AutoLoiter => (px4_main::AUTO, px4_auto_sub::LOITER),
            FlightMode::AutoLand => (px4_main::AUTO, px4_auto_sub::LAND),
            FlightMode::AutoMission => (px4_main::AUTO, px4_auto_sub::MISSION),
            FlightMode::AutoRtl => (px4_main::AUTO, px4_auto_sub::RTL),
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
            (px4_main::AUTO, px4_auto_sub::MISSION) => Some(FlightMode::AutoMission),
            (px4_main::AUTO, px4_auto_sub::RTL) => Some(FlightMode::AutoRtl),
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
            FlightMode::AutoMission => "MISSION",
            FlightMode::AutoRtl => "RTL",
        }
    }
}

/// SET_POSITION_TARGET_LOCAL_NED translated: NED, metres, m/s, m/s^2, rad.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PositionTarget {
    /// Position setpoint p_n (m, NED; ignored in the BODY_NED frame).
    pub position: Option<[f64; 3]>,
    /// Velocity setpoint v_n (m/s, NED, or body-yaw frame in BODY_NED).
    pub velocity: Option<[f64; 3]>,
    /// Acceleration feed-forward a_n (m/s^2, same frame as the velocity).
    pub acceleration: Option<[f64; 3]>,
    /// Heading setpoint (rad, from north, clockwise).
    pub yaw: Option<f64>,
    /// Heading rate setpoint (rad/s).
    pub yaw_rate: Option<f64>,
}

/// SET_ATTITUDE_TARGET translated. `q` is body->NED (w, x, y, z), as MAVLink sends it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AttitudeTarget {
    /// Attitude setpoint q_nb (w, x, y, z), body->NED.
    pub q: Option<[f64; 4]>,
    /// Body rates roll, pitch, yaw (rad/s) used as feed-forward.
    pub body_rates: Option<[f64; 3]>,
    /// Collective thrust, normalised 0..1 (MAVLink's `thrust`).
    pub thrust: Option<f64>,
    /// Thrust vector in the body frame, normalised -1..1 per axis (MAVLink's `thrust_body`).
    pub thrust_body: Option<[f64; 3]>,
}

/// Who sent a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Source {
    /// MAVLink system id of the sender.
    pub sysid: u8,
    /// MAVLink component id of the sender.
    pub compid: u8,
}

/// MAV_RESULT values used in COMMAND_ACK.
#[allow(missing_docs, reason = "MAV_RESULT entries under MAVLink's names")]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandResult {
    Accepted = 0,
    TemporarilyRejected = 1,
    Denied = 2,
    Unsupported = 3,
    Failed = 4,
    InProgress = 5,
}

/// MAV_MISSION_TYPE values.
#[allow(
    missing_docs,
    reason = "MAV_MISSION_TYPE entries under MAVLink's names"
)]
pub mod mission_type {
    pub const MISSION: u8 = 0;
    pub const FENCE: u8 = 1;
    pub const RALLY: u8 = 2;
    /// Only in MISSION_CLEAR_ALL: every type.
    pub const ALL: u8 = 255;
}

/// MAV_MISSION_RESULT values (MISSION_ACK.type).
#[allow(
    missing_docs,
    reason = "MAV_MISSION_RESULT entries under MAVLink's names"
)]
pub mod mission_result {
    pub const ACCEPTED: u8 = 0;
    pub const ERROR: u8 = 1;
    pub const UNSUPPORTED_FRAME: u8 = 2;
    pub const UNSUPPORTED: u8 = 3;
    pub const NO_SPACE: u8 = 4;
    pub const INVALID: u8 = 5;
    pub const INVALID_PARAM1: u8 = 6;
    pub const INVALID_PARAM4: u8 = 9;
    pub const INVALID_PARAM5_X: u8 = 10;
    pub const INVALID_PARAM6_Y: u8 = 11;
    pub const INVALID_PARAM7: u8 = 12;
    pub const INVALID_SEQUENCE: u8 = 13;
    pub const DENIED: u8 = 14;
    pub const OPERATION_CANCELLED: u8 = 15;
}

/// MAV_FRAME values a mission item may carry.
#[allow(missing_docs, reason = "MAV_FRAME entries under MAVLink's names")]
pub mod mav_frame {
    pub const GLOBAL: u8 = 0;
    pub const LOCAL_NED: u8 = 1;
    pub const MISSION: u8 = 2;
    pub const GLOBAL_RELATIVE_ALT: u8 = 3;
    pub const GLOBAL_INT: u8 = 5;
    pub const GLOBAL_RELATIVE_ALT_INT: u8 = 6;

    /// A global frame (x, y are latitude and longitude).
    pub fn is_global(f: u8) -> bool {
        matches!(
            f,
            GLOBAL | GLOBAL_RELATIVE_ALT | GLOBAL_INT | GLOBAL_RELATIVE_ALT_INT | 10 | 11
        )
    }

    /// A local frame (x, y in metres: LOCAL_NED, LOCAL_ENU 4, LOCAL_OFFSET_NED 7, ...).
    pub fn is_local(f: u8) -> bool {
        matches!(f, LOCAL_NED | 4 | 7 | 8 | 9 | 20 | 21)
    }
}

/// One mission item (MISSION_ITEM_INT or the legacy MISSION_ITEM) with x and y in natural units
/// whatever message carried it: degrees in a global frame, metres in a local frame, the raw
/// param5/param6 otherwise. MISSION_ITEM_INT scales them (degE7, m x 1e4, unscaled) and the legacy
/// message sends them as float; the conversion is exact both ways for the values each can carry.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MissionItem {
    /// Position of the item in its list (0-based).
    pub seq: u16,
    /// MAV_FRAME of x, y, z (see [`mav_frame`]).
    pub frame: u8,
    /// MAV_CMD of the item (e.g. NAV_WAYPOINT 16).
    pub command: u16,
    /// The item is the current one (MISSION_ITEM_INT.current != 0).
    pub current: bool,
    /// Go on to the next item when this one is done.
    pub autocontinue: bool,
    /// param1..param4, meaning per command.
    pub params: [f32; 4],
    /// param5: latitude (deg) in a global frame, north (m) in a local one, else raw.
    pub x: f64,
    /// param6: longitude (deg) in a global frame, east (m) in a local one, else raw.
    pub y: f64,
    /// param7: altitude (m, per frame) or the raw value.
    pub z: f32,
    /// MAV_MISSION_TYPE of the list the item belongs to (see [`mission_type`]).
    pub mission_type: u8,
}

impl MissionItem {
    /// MISSION_ITEM_INT's x/y integer for a natural value in `frame`.
    pub fn int_xy(frame: u8, v: f64) -> i32 {
        let scaled = if mav_frame::is_global(frame) {
            v * 1e7
        } else if mav_frame::is_local(frame) {
            v * 1e4
        } else {
            v
        };
        if scaled.is_nan() {
            0
        } else {
            scaled
                .round()
                .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
        }
    }

    /// The natural value of MISSION_ITEM_INT's x/y integer in `frame`.
    pub fn natural_xy(frame: u8, v: i32) -> f64 {
        if mav_frame::is_global(frame) {
            f64::from(v) / 1e7
        } else if mav_frame::is_local(frame) {
            f64::from(v) / 1e4
        } else {
            f64::from(v)
        }
    }
}

/// A COMMAND_LONG / COMMAND_INT translated into what it asks for. Unused params may arrive as NaN
/// (MAVSDK) or 0 (pymavlink): the translation tolerates both.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// MAV_CMD_COMPONENT_ARM_DISARM (400): p1 = 1 arm, 0 disarm; p2 = 21196 (or 2989) force.
    ArmDisarm {
        /// Arm (true) or disarm.
        arm: bool,
        /// Skip the pre-arm / in-air checks (p2's magic value).
        force: bool,
    },
    /// MAV_CMD_DO_SET_MODE (176): PX4 main/sub in p2/p3, or a packed 32-bit custom_mode in p2.
    SetMode {
        /// PX4 main mode (see [`px4_main`]).
        main: u8,
        /// PX4 sub mode (see [`px4_auto_sub`]; 0 outside AUTO).
        sub: u8,
    },
    /// MAV_CMD_NAV_TAKEOFF (22): p7 altitude AMSL, `None` when NaN (then MIS_TAKEOFF_ALT).
    Takeoff {
        /// Target altitude AMSL (m); `None`: MIS_TAKEOFF_ALT above home.
        alt_amsl_m: Option<f64>,
    },
    /// MAV_CMD_NAV_LAND (21).
    Land,
    /// MAV_CMD_NAV_RETURN_TO_LAUNCH (20): AUTO.RTL.
    ReturnToLaunch,
    /// MAV_CMD_MISSION_START (300): AUTO.MISSION from item `first` (p1; 0 = the current item).
    MissionStart {
        /// Index of the first item to fly (0: the current item).
        first: u16,
    },
    /// MAV_CMD_DO_SET_MISSION_CURRENT (224): p1 = the item to make current.
    SetMissionCurrent {
        /// Index of the item to make current.
        seq: u16,
    },
    /// MAV_CMD_SET_MESSAGE_INTERVAL (511): interval in microseconds, -1 disable, 0 default.
    SetMessageInterval {
        /// MAVLink message id whose stream is set.
        message_id: u32,
        /// Interval (us); -1 disables the stream, 0 restores its default rate.
        interval_us: i64,
    },
    /// MAV_CMD_GET_MESSAGE_INTERVAL (510).
    GetMessageInterval {
        /// MAVLink message id whose interval is asked for.
        message_id: u32,
    },
    /// MAV_CMD_REQUEST_MESSAGE (512), and the legacy 520 / 410 mapped onto it.
    RequestMessage {
        /// MAVLink message id to send once.
        message_id: u32,
        /// The request's param2, message-specific (NaN read as 0).
        param2: f64,
    },
    /// Anything else: answered MAV_RESULT_UNSUPPORTED.
    Unsupported,
}

/// A command as received, with the header needed for its ACK.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandRequest {
    /// Who sent the command (the ACK goes back to it).
    pub source: Source,
    /// The MAV_CMD number, echoed in COMMAND_ACK.
    pub command_id: u16,
    /// What the command asks for.
    pub command: Command,
}

/// MAV_PARAM_TYPE subset used (PX4 uses only these two).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamType {
    /// MAV_PARAM_TYPE_INT32 (6), sent bytewise in the float field.
    Int32,
    /// MAV_PARAM_TYPE_REAL32 (9).
    Real32,
}

/// A parameter value with its type; INT32 travels bytewise in the float field (PX4 convention).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    /// An INT32 parameter.
    Int32(i32),
    /// A REAL32 parameter.
    Real32(f32),
}

impl CommandResult {
    /// Decode a MAV_RESULT; `None` for values this crate does not model (6..=10).
    pub fn from_u8(v: u8) -> Option<CommandResult> {
        Some(match v {
            0 => CommandResult::Accepted,
            1 => CommandResult::TemporarilyRejected,
            2 => CommandResult::Denied,
            3 => CommandResult::Unsupported,
            4 => CommandResult::Failed,
            5 => CommandResult::InProgress,
            _ => return None,
        })
    }
}

impl ParamValue {
    /// The MAV_PARAM_TYPE of this value.
    pub fn param_type(self) -> ParamType {
        match self {
            ParamValue::Int32(_) => ParamType::Int32,
            ParamValue::Real32(_) => ParamType::Real32,
        }
    }

    /// Wire form: the float field and MAV_PARAM_TYPE number. INT32 is bytewise: its four bytes are
    /// reinterpreted as the float (MAVLINK_CLIENTS §9.1), never converted.
    pub fn to_wire(self) -> (f32, u8) {
        match self {
            ParamValue::Int32(i) => (f32::from_bits(i as u32), 6),
            ParamValue::Real32(f) => (f, 9),
        }
    }

    /// Inverse of [`ParamValue::to_wire`]; `None` for a type other than INT32 (6) or REAL32 (9).
    pub fn from_wire(value: f32, param_type: u8) -> Option<ParamValue> {
        match param_type {
            6 => Some(ParamValue::Int32(value.to_bits() as i32)),
            9 => Some(ParamValue::Real32(value)),
            _ => None,
        }
    }

    /// The value as f64 (either type), for display and for code that does not care.
    pub fn as_f64(self) -> f64 {
        match self {
            ParamValue::Int32(i) => f64::from(i),
            ParamValue::Real32(f) => f64::from(f),
        }
    }
}

/// Frame a SET_POSITION_TARGET_LOCAL_NED is expressed in. Only these two are accepted (as PX4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SetpointFrame {
    /// MAV_FRAME_LOCAL_NED (1).
    #[default]
    LocalNed,
    /// MAV_FRAME_BODY_NED (8): position is ignored; velocity/acceleration are in the body-yaw
    /// frame and the vehicle rotates them into NED by its current attitude.
    BodyNed,
}

impl SetpointFrame {
    /// MAV_FRAME number.
    pub fn mav_frame(self) -> u8 {
        match self {
            SetpointFrame::LocalNed => 1,
            SetpointFrame::BodyNed => 8,
        }
    }
}

/// MAV_LANDED_STATE.
#[allow(
    missing_docs,
    reason = "MAV_LANDED_STATE entries under MAVLink's names"
)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum LandedState {
    #[default]
    Undefined = 0,
    OnGround = 1,
    InAir = 2,
    Takeoff = 3,
    Landing = 4,
}

impl LandedState {
    /// Decode a MAV_LANDED_STATE; unknown values are `Undefined`.
    pub fn from_u8(v: u8) -> LandedState {
        match v {
            1 => LandedState::OnGround,
            2 => LandedState::InAir,
            3 => LandedState::Takeoff,
            4 => LandedState::Landing,
            _ => LandedState::Undefined,
        }
    }
}

/// MAV_STATE (HEARTBEAT.system_status).
#[allow(missing_docs, reason = "MAV_STATE entries under MAVLink's names")]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum SystemStatus {
    #[default]
    Uninit = 0,
    Boot = 1,
    Calibrating = 2,
    Standby = 3,
    Active = 4,
    Critical = 5,
    Emergency = 6,
    Poweroff = 7,
    FlightTermination = 8,
}

impl SystemStatus {
    /// Decode a MAV_STATE; unknown values are `Uninit`.
    pub fn from_u8(v: u8) -> SystemStatus {
        match v {
            1 => SystemStatus::Boot,
            2 => SystemStatus::Calibrating,
            3 => SystemStatus::Standby,
            4 => SystemStatus::Active,
            5 => SystemStatus::Critical,
            6 => SystemStatus::Emergency,
            7 => SystemStatus::Poweroff,
            8 => SystemStatus::FlightTermination,
            _ => SystemStatus::Uninit,
        }
    }
}

/// MAV_SEVERITY for STATUSTEXT (syslog order: 0 most severe).
#[allow(missing_docs, reason = "MAV_SEVERITY entries under MAVLink's names")]
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default, Hash)]
pub enum Severity {
    Emergency = 0,
    Alert = 1,
    Critical = 2,
    Error = 3,
    Warning = 4,
    Notice = 5,
    #[default]
    Info = 6,
    Debug = 7,
}

impl Severity {
    /// Decode a MAV_SEVERITY; values above 7 are `Debug`.
    pub fn from_u8(v: u8) -> Severity {
        match v {
            0 => Severity::Emergency,
            1 => Severity::Alert,
            2 => Severity::Critical,
            3 => Severity::Error,
            4 => Severity::Warning,
            5 => Severity::Notice,
            6 => Severity::Info,
            _ => Severity::Debug,
        }
    }
}

/// SYS_STATUS sensor bits (MAV_SYS_STATUS_SENSOR) the vehicle reports.
#[allow(
    missing_docs,
    reason = "MAV_SYS_STATUS_SENSOR bits under MAVLink's names"
)]
pub mod sensor_bits {
    pub const GYRO: u32 = 0x01;
    pub const ACCEL: u32 = 0x02;
    pub const MAG: u32 = 0x04;
    pub const ABS_PRESSURE: u32 = 0x08;
    pub const GPS: u32 = 0x20;
    pub const ANGULAR_RATE_CONTROL: u32 = 0x400;
    pub const ATTITUDE_STABILIZATION: u32 = 0x800;
    pub const YAW_POSITION: u32 = 0x1000;
    pub const Z_ALTITUDE_CONTROL: u32 = 0x2000;
    pub const XY_POSITION_CONTROL: u32 = 0x4000;
    pub const MOTOR_OUTPUTS: u32 = 0x8000;
    pub const BATTERY: u32 = 0x0200_0000;
    pub const PREARM_CHECK: u32 = 0x1000_0000;
    /// What MAVSDK's health and QGC's "Ready to fly" need (MAVLINK_CLIENTS §0.6).
    pub const HEALTH_MIN: u32 = GYRO | ACCEL | MAG | GPS | PREARM_CHECK;
}

/// Vehicle HEARTBEAT content. type TRICOPTER (15), autopilot PX4 (12) are fixed by the encoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VehicleHeartbeat {
    /// Flight mode, encoded into custom_mode.
    pub mode: FlightMode,
    /// Armed (base_mode's SAFETY_ARMED bit).
    pub armed: bool,
    /// MAV_STATE.
    pub system_status: SystemStatus,
}

/// A decoded HEARTBEAT from anyone (vehicle or GCS).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HeartbeatInfo {
    /// PX4 mode, when base_mode bit 0 is set and the custom_mode is one we implement.
    pub mode: Option<FlightMode>,
    /// base_mode's SAFETY_ARMED bit (128) is set.
    pub armed: bool,
    /// Raw custom_mode (PX4: `sub << 24 | main << 16`).
    pub custom_mode: u32,
    /// Raw MAV_MODE_FLAG bits.
    pub base_mode: u8,
    /// MAV_STATE.
    pub system_status: SystemStatus,
    /// MAV_TYPE of the sender (e.g. 6 GCS, 15 tricopter).
    pub mav_type: u8,
    /// MAV_AUTOPILOT of the sender (12 PX4, 8 none).
    pub autopilot: u8,
}

/// Role of a non-vehicle sender of HEARTBEAT (autopilot is MAV_AUTOPILOT_INVALID, 8).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControllerKind {
    /// MAV_TYPE_GCS (6).
    Gcs,
    /// MAV_TYPE_ONBOARD_CONTROLLER (18).
    OnboardController,
}

/// SYS_STATUS. Bits are MAV_SYS_STATUS_SENSOR (see [`sensor_bits`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SysStatus {
    /// Sensors present (see [`sensor_bits`]).
    pub sensors_present: u32,
    /// Sensors enabled (see [`sensor_bits`]).
    pub sensors_enabled: u32,
    /// Sensors healthy (see [`sensor_bits`]).
    pub sensors_health: u32,
    /// CPU load, 0..1000 (permille).
    pub load_permille: u16,
    /// Battery voltage, V (wire: mV, u16::MAX unknown).
    pub voltage_v: f64,
    /// Battery current, A (wire: cA, -1 unknown).
    pub current_a: f64,
    /// Remaining battery 0..100 %, -1 unknown.
    pub battery_remaining_pct: i8,
    /// Communication drop rate, 0..10000 (centi-percent).
    pub drop_rate_comm: u16,
    /// Communication errors (dropped or corrupted packets) counted by the sender.
    pub errors_comm: u16,
}

/// ATTITUDE: Euler angles (rad) and body rates (rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AttitudeEuler {
    /// Time since boot (ms).
    pub time_boot_ms: u32,
    /// roll, pitch, yaw (rad).
    pub euler: [f64; 3],
    /// body rates p, q, r (rad/s).
    pub w_b: [f64; 3],
}

/// ATTITUDE_QUATERNION: q_nb (w, x, y, z) and body rates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AttitudeQuaternion {
    /// Time since boot (ms).
    pub time_boot_ms: u32,
    /// Attitude q_nb (w, x, y, z), body->NED.
    pub q_nb: [f64; 4],
    /// Body rates p, q, r (rad/s).
    pub w_b: [f64; 3],
}

/// ESTIMATOR_STATUS (#230): innovation test ratios (> 1: the measurement was rejected), the
/// estimate's 1-sigma accuracies and ESTIMATOR_STATUS_FLAGS.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EstimatorStatusMsg {
    /// Timestamp (us since boot).
    pub time_usec: u64,
    /// ESTIMATOR_STATUS_FLAGS (see [`estimator_flags`]).
    pub flags: u16,
    /// Velocity innovation test ratio.
    pub vel_ratio: f64,
    /// Horizontal position innovation test ratio.
    pub pos_horiz_ratio: f64,
    /// Vertical position innovation test ratio.
    pub pos_vert_ratio: f64,
    /// Magnetometer innovation test ratio.
    pub mag_ratio: f64,
    /// Height-above-ground innovation test ratio.
    pub hagl_ratio: f64,
    /// True-airspeed innovation test ratio.
    pub tas_ratio: f64,
    /// Horizontal position 1-sigma accuracy (m).
    pub pos_horiz_accuracy: f64,
    /// Vertical position 1-sigma accuracy (m).
    pub pos_vert_accuracy: f64,
}

/// ESTIMATOR_STATUS_FLAGS bits.
#[allow(
    missing_docs,
    reason = "ESTIMATOR_STATUS_FLAGS bits under MAVLink's names"
)]
pub mod estimator_flags {
    pub const ATTITUDE: u16 = 1;
    pub const VELOCITY_HORIZ: u16 = 2;
    pub const VELOCITY_VERT: u16 = 4;
    pub const POS_HORIZ_REL: u16 = 8;
    pub const POS_HORIZ_ABS: u16 = 16;
    pub const POS_VERT_ABS: u16 = 32;
    pub const CONST_POS_MODE: u16 = 128;
    pub const ACCEL_ERROR: u16 = 2048;
}

/// HIL_STATE_QUATERNION (#115) in SI units (wire: degE7, mm, cm/s, mG): the simulator's truth.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HilStateQuaternion {
    /// Timestamp (us since boot).
    pub time_usec: u64,
    /// True attitude q_nb (w, x, y, z), body->NED.
    pub q_nb: [f64; 4],
    /// True body rates p, q, r (rad/s).
    pub w_b: [f64; 3],
    /// Latitude (deg).
    pub lat_deg: f64,
    /// Longitude (deg).
    pub lon_deg: f64,
    /// Altitude AMSL (m).
    pub alt_m: f64,
    /// True velocity v_n (m/s, NED).
    pub v_n: [f64; 3],
    /// Body-frame specific force (m/s^2).
    pub acc_b: [f64; 3],
}

/// LOCAL_POSITION_NED.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LocalPosition {
    /// Time since boot (ms).
    pub time_boot_ms: u32,
    /// Position p_n (m, NED, from the local origin).
    pub p_n: [f64; 3],
    /// Velocity v_n (m/s, NED).
    pub v_n: [f64; 3],
}

/// GLOBAL_POSITION_INT in SI units (wire: degE7, mm, cm/s, cdeg).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GlobalPosition {
    /// Time since boot (ms).
    pub time_boot_ms: u32,
    /// Latitude (deg).
    pub lat_deg: f64,
    /// Longitude (deg).
    pub lon_deg: f64,
    /// Altitude AMSL, m.
    pub alt_m: f64,
    /// Altitude above home, m.
    pub relative_alt_m: f64,
    /// Ground velocity v_n (m/s, NED).
    pub v_n: [f64; 3],
    /// Heading 0..360 deg, `None` unknown.
    pub heading_deg: Option<f64>,
}

/// GPS_RAW_INT in SI units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GpsRaw {
    /// Timestamp (us since boot).
    pub time_usec: u64,
    /// GPS_FIX_TYPE: 3 = 3D fix.
    pub fix_type: u8,
    /// Latitude (deg).
    pub lat_deg: f64,
    /// Longitude (deg).
    pub lon_deg: f64,
    /// Altitude AMSL (m).
    pub alt_m: f64,
    /// HDOP, VDOP (wire: x100).
    pub eph: f64,
    /// VDOP (wire: x100).
    pub epv: f64,
    /// Ground speed m/s.
    pub vel_ms: f64,
    /// Course over ground deg.
    pub cog_deg: f64,
    /// Satellites visible.
    pub satellites_visible: u8,
}

/// VFR_HUD.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VfrHud {
    /// Airspeed (m/s).
    pub airspeed: f64,
    /// Ground speed (m/s).
    pub groundspeed: f64,
    /// Altitude AMSL, m.
    pub alt_m: f64,
    /// Climb rate m/s (up positive).
    pub climb: f64,
    /// Heading deg 0..360.
    pub heading_deg: i16,
    /// Throttle 0..100 %.
    pub throttle_pct: u16,
}

/// HOME_POSITION: geodetic origin and local position of home.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HomePosition {
    /// Latitude of home (deg).
    pub lat_deg: f64,
    /// Longitude of home (deg).
    pub lon_deg: f64,
    /// Altitude of home AMSL (m).
    pub alt_m: f64,
    /// Home in the local frame, p_n (m, NED).
    pub p_n: [f64; 3],
}

/// BATTERY_STATUS (one cell group reported as the total voltage).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BatteryStatus {
    /// Total voltage (V).
    pub voltage_v: f64,
    /// Current drawn (A).
    pub current_a: f64,
    /// Charge consumed (mAh).
    pub consumed_mah: f64,
    /// Remaining charge 0..100 %, -1 unknown.
    pub remaining_pct: i8,
}

/// The six actuator states: motor speeds (rad/s) and tilt angles (rad). Sent as
/// ACTUATOR_OUTPUT_STATUS with actuator[0..3] = omega, actuator[3..6] = alpha, active = 6.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorOutputs {
    /// Timestamp (us since boot).
    pub time_usec: u64,
    /// Motor speeds omega_1..3 (rad/s).
    pub omega: [f64; 3],
    /// Tilt angles alpha_1..3 (rad).
    pub alpha: [f64; 3],
}

/// STATUSTEXT (text up to 50 bytes per frame; longer texts are chunked on the wire).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StatusText {
    /// MAV_SEVERITY of the message.
    pub severity: Severity,
    /// The text (any length; chunked on the wire).
    pub text: String,
}

/// COMMAND_ACK as received.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandAck {
    /// MAV_CMD number being acknowledged.
    pub command: u16,
    /// Raw MAV_RESULT; [`CommandResult::from_u8`] decodes the common ones.
    pub result: u8,
    /// Progress 0..100 % for IN_PROGRESS, else 0.
    pub progress: u8,
    /// System the ACK is addressed to.
    pub target_system: u8,
    /// Component the ACK is addressed to.
    pub target_component: u8,
}

/// AUTOPILOT_VERSION content.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AutopilotVersion {
    /// MAV_PROTOCOL_CAPABILITY bits (see [`capability`]).
    pub capabilities: u64,
    /// PX4 encoding: major << 24 | minor << 16 | patch << 8 | type (255 official).
    pub flight_sw_version: u32,
    /// Unique hardware id of the vehicle.
    pub uid: u64,
}

/// MAV_PROTOCOL_CAPABILITY bits.
#[allow(
    missing_docs,
    reason = "MAV_PROTOCOL_CAPABILITY bits under MAVLink's names"
)]
pub mod capability {
    pub const MISSION_INT: u64 = 4;
    pub const COMMAND_INT: u64 = 8;
    pub const PARAM_ENCODE_BYTEWISE: u64 = 16;
    pub const SET_ATTITUDE_TARGET: u64 = 64;
    pub const SET_POSITION_TARGET_LOCAL_NED: u64 = 128;
    pub const MAVLINK2: u64 = 8192;
    pub const MISSION_FENCE: u64 = 16384;
    pub const MISSION_RALLY: u64 = 32768;
}

impl AutopilotVersion {
    /// What this vehicle advertises: MAVLINK2 | MISSION_INT | COMMAND_INT | PARAM_ENCODE_BYTEWISE |
    /// SET_ATTITUDE_TARGET | SET_POSITION_TARGET_LOCAL_NED | MISSION_FENCE | MISSION_RALLY (the
    /// geofence and rally plans are stored, so QGC transfers them too), flight software "1.15.0
    /// official".
    pub fn tiltswarm(uid: u64) -> AutopilotVersion {
        AutopilotVersion {
            capabilities: capability::MAVLINK2
                | capability::MISSION_INT
                | capability::COMMAND_INT
                | capability::PARAM_ENCODE_BYTEWISE
                | capability::SET_ATTITUDE_TARGET
                | capability::SET_POSITION_TARGET_LOCAL_NED
                | capability::MISSION_FENCE
                | capability::MISSION_RALLY,
            flight_sw_version: (1 << 24) | (15 << 16) | 255,
            uid,
        }
    }
}

/// Who a message is addressed to (target_system, target_component); 0 means "all".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct Target {
    /// target_system (0: all).
    pub system: u8,
    /// target_component (0: all).
    pub component: u8,
}
