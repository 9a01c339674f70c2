//! MAVLink message and command ids used by tiltswarm (common dialect numbers), and names.
#![allow(
    missing_docs,
    reason = "each constant is the common dialect's message or MAV_CMD name; its doc is common.xml's"
)]

use mavlink::Message;

pub const HEARTBEAT: u32 = 0;
pub const SYS_STATUS: u32 = 1;
pub const SYSTEM_TIME: u32 = 2;
pub const PING: u32 = 4;
pub const SET_MODE: u32 = 11;
pub const PARAM_REQUEST_READ: u32 = 20;
pub const PARAM_REQUEST_LIST: u32 = 21;
pub const PARAM_VALUE: u32 = 22;
pub const PARAM_SET: u32 = 23;
pub const GPS_RAW_INT: u32 = 24;
pub const ATTITUDE: u32 = 30;
pub const ATTITUDE_QUATERNION: u32 = 31;
pub const LOCAL_POSITION_NED: u32 = 32;
pub const GLOBAL_POSITION_INT: u32 = 33;
pub const SERVO_OUTPUT_RAW: u32 = 36;
pub const MISSION_ITEM: u32 = 39;
pub const MISSION_REQUEST: u32 = 40;
pub const MISSION_SET_CURRENT: u32 = 41;
pub const MISSION_CURRENT: u32 = 42;
pub const MISSION_REQUEST_LIST: u32 = 43;
pub const MISSION_COUNT: u32 = 44;
pub const MISSION_CLEAR_ALL: u32 = 45;
pub const MISSION_ITEM_REACHED: u32 = 46;
pub const MISSION_ACK: u32 = 47;
pub const MISSION_REQUEST_INT: u32 = 51;
pub const MISSION_ITEM_INT: u32 = 73;
pub const REQUEST_DATA_STREAM: u32 = 66;
pub const MANUAL_CONTROL: u32 = 69;
pub const VFR_HUD: u32 = 74;
pub const COMMAND_INT: u32 = 75;
pub const COMMAND_LONG: u32 = 76;
pub const COMMAND_ACK: u32 = 77;
pub const SET_ATTITUDE_TARGET: u32 = 82;
pub const ATTITUDE_TARGET: u32 = 83;
pub const SET_POSITION_TARGET_LOCAL_NED: u32 = 84;
pub const POSITION_TARGET_LOCAL_NED: u32 = 85;
pub const SET_POSITION_TARGET_GLOBAL_INT: u32 = 86;
pub const RADIO_STATUS: u32 = 109;
pub const TIMESYNC: u32 = 111;
pub const HIL_STATE_QUATERNION: u32 = 115;
pub const BATTERY_STATUS: u32 = 147;
pub const AUTOPILOT_VERSION: u32 = 148;
pub const ESTIMATOR_STATUS: u32 = 230;
pub const HOME_POSITION: u32 = 242;
pub const MESSAGE_INTERVAL: u32 = 244;
pub const EXTENDED_SYS_STATE: u32 = 245;
pub const ADSB_VEHICLE: u32 = 246;
pub const COLLISION: u32 = 247;
pub const STATUSTEXT: u32 = 253;
pub const SETUP_SIGNING: u32 = 256;
pub const ACTUATOR_OUTPUT_STATUS: u32 = 375;

/// MAV_CMD numbers used.
pub mod cmd {
    pub const NAV_WAYPOINT: u16 = 16;
    pub const NAV_LOITER_UNLIM: u16 = 17;
    pub const NAV_LOITER_TIME: u16 = 19;
    pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
    pub const NAV_LAND: u16 = 21;
    pub const NAV_TAKEOFF: u16 = 22;
    pub const DO_SET_MODE: u16 = 176;
    pub const DO_CHANGE_SPEED: u16 = 178;
    pub const DO_SET_MISSION_CURRENT: u16 = 224;
    pub const MISSION_START: u16 = 300;
    pub const NAV_FENCE_RETURN_POINT: u16 = 5000;
    pub const NAV_FENCE_POLYGON_VERTEX_INCLUSION: u16 = 5001;
    pub const NAV_FENCE_POLYGON_VERTEX_EXCLUSION: u16 = 5002;
    pub const NAV_FENCE_CIRCLE_INCLUSION: u16 = 5003;
    pub const NAV_FENCE_CIRCLE_EXCLUSION: u16 = 5004;
    pub const NAV_RALLY_POINT: u16 = 5100;
    pub const GET_HOME_POSITION: u16 = 410;
    pub const COMPONENT_ARM_DISARM: u16 = 400;
    pub const GET_MESSAGE_INTERVAL: u16 = 510;
    pub const SET_MESSAGE_INTERVAL: u16 = 511;
    pub const REQUEST_MESSAGE: u16 = 512;
    pub const REQUEST_PROTOCOL_VERSION: u16 = 519;
    pub const REQUEST_AUTOPILOT_CAPABILITIES: u16 = 520;
}

/// Name of a common-dialect message ("HEARTBEAT"), `None` for an id the dialect does not know.
pub fn message_name(id: u32) -> Option<&'static str> {
    mavlink::dialects::common::MavMessage::default_message_from_id(id).map(|m| m.message_name())
}

/// CRC_EXTRA of a known message, `None` for an unknown id.
pub fn crc_extra(id: u32) -> Option<u8> {
    let extra = mavlink::dialects::common::MavMessage::extra_crc(id);
    // The generated table answers 0 for unknown ids, and one real message has extra 0: only then
    // pay for the full lookup.
    if extra != 0 || mavlink::dialects::common::MavMessage::default_message_from_id(id).is_some() {
        Some(extra)
    } else {
        None
    }
}
