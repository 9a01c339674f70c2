//! Helpers shared by the proto integration tests: parsing shortcuts and the `mavlink` crate as an
//! independent oracle.
#![allow(
    dead_code,
    reason = "helpers shared by several test files; each file uses a part of them"
)]

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkReader};
use proto::{Encoder, Frame, FrameParser, Outbound, RxStats};

/// Encode with a fresh (sysid, compid) encoder.
pub fn encode(sysid: u8, compid: u8, msg: &Outbound) -> Vec<u8> {
    let mut e = Encoder::new(sysid, compid);
    let mut out = Vec::new();
    e.encode(msg, &mut out);
    out
}

/// Parse a buffer with a fresh parser.
pub fn parse(bytes: &[u8]) -> (Vec<Frame>, RxStats) {
    let mut p = FrameParser::new();
    let mut out = Vec::new();
    p.parse(bytes, &mut out);
    (out, p.stats)
}

/// Exactly one frame, or panic with the stats.
pub fn one(bytes: &[u8]) -> Frame {
    let (mut f, s) = parse(bytes);
    assert_eq!(f.len(), 1, "expected one frame, stats {s:?}");
    f.pop().unwrap()
}

/// Decode every frame of `bytes` with the mavlink crate (checks CRC itself).
pub fn oracle(bytes: &[u8]) -> Vec<(MavHeader, MavMessage)> {
    let mut r = MavlinkReader::new(bytes);
    let mut v = Vec::new();
    while let Ok(m) = r.read_any_message::<MavMessage>() {
        v.push(m);
    }
    v
}

/// Encode a mavlink-crate message as MAVLink 2.
pub fn mav_v2(sysid: u8, compid: u8, seq: u8, msg: &MavMessage) -> Vec<u8> {
    let mut out = Vec::new();
    let h = MavHeader {
        system_id: u32::from(sysid),
        component_id: compid,
        sequence: seq,
    };
    mavlink::write_v2_msg(&mut out, h, msg).unwrap();
    out
}

/// Encode a mavlink-crate message as MAVLink 1.
pub fn mav_v1(sysid: u8, compid: u8, seq: u8, msg: &MavMessage) -> Vec<u8> {
    let mut out = Vec::new();
    let h = MavHeader {
        system_id: u32::from(sysid),
        component_id: compid,
        sequence: seq,
    };
    mavlink::write_v1_msg(&mut out, h, msg).unwrap();
    out
}

/// CRC-16/MCRF4XX computed bit by bit (reflected polynomial 0x8408), independent of the crate's
/// table-free byte formulation.
pub fn crc_bitwise(data: &[u8], extra: u8) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in data.iter().chain(std::iter::once(&extra)) {
        crc ^= u16::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0x8408
            } else {
                crc >> 1
            };
        }
    }
    crc
}
