//! The wire layer, pure and byte-level tested: framing ([`frame`]), vehicle-side translation
//! ([`inbound`]), encoding ([`outbound`]), typed outbound commands ([`command`]), offboard-side telemetry decoding ([`telemetry`]) and
//! message ids ([`ids`]).

pub mod command;
pub mod frame;
pub mod ids;
pub mod inbound;
pub mod outbound;
pub mod telemetry;

pub use command::FORCE_ARM_MAGIC;
pub use frame::{
    crc16, parse_datagram, strip_signature, Frame, FrameHeader, FrameParser, RxStats,
    SignatureBlock, WireVersion, MAX_FRAME_LEN,
};
pub use ids::message_name;
pub use inbound::{addressed_to, translate, Inbound, Rejected, AUTOPILOT_COMPID};
pub use outbound::{
    px4_base_mode, Encoder, Outbound, MAV_AUTOPILOT_INVALID, MAV_AUTOPILOT_PX4, MAV_TYPE_TRICOPTER,
};
pub use telemetry::{translate_telemetry, StatusTextAssembler, TelemetryMsg};
