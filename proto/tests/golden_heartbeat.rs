//! A vehicle HEARTBEAT encodes to exactly the bytes the MAVLink 2 spec gives (computed here from
//! the header layout, the payload layout and CRC-16/MCRF4XX with CRC_EXTRA 50), and the
//! `mavlink` crate produces the same bytes.

mod common;

use mavlink::dialects::common::{
    MavAutopilot, MavMessage, MavModeFlag, MavState, MavType, HEARTBEAT_DATA,
};
use proto::{FlightMode, Outbound, SystemStatus, VehicleHeartbeat};

#[test]
fn crc_check_value() {
    // CRC-16/MCRF4XX check value for "123456789" is 0x6F91; with no extra byte appended we test
    // the bitwise reference itself, then the production CRC against it on random data.
    let mut crc: u16 = 0xFFFF;
    for &b in b"123456789" {
        crc ^= u16::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0x8408
            } else {
                crc >> 1
            };
        }
    }
    assert_eq!(crc, 0x6F91);
    let data: Vec<u8> = (0u32..300)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    for n in [0, 1, 9, 100, 300] {
        assert_eq!(
            proto::crc16(&data[..n], 77),
            common::crc_bitwise(&data[..n], 77)
        );
    }
}

#[test]
fn heartbeat_armed_offboard_golden_bytes() {
    let mut enc = proto::Encoder::new(3, 1);
    let mut out = Vec::new();
    // Burn 6 sequence numbers so seq is non-trivial.
    for _ in 0..6 {
        out.clear();
        enc.encode(
            &Outbound::Heartbeat(VehicleHeartbeat {
                mode: FlightMode::Posctl,
                armed: false,
                system_status: SystemStatus::Standby,
            }),
            &mut out,
        );
    }
    out.clear();
    enc.encode(
        &Outbound::Heartbeat(VehicleHeartbeat {
            mode: FlightMode::Offboard,
            armed: true,
            system_status: SystemStatus::Active,
        }),
        &mut out,
    );

    // Header: STX, len 9, incompat 0, compat 0, seq 6, sysid 3, compid 1, msgid 0 (3 bytes LE).
    let mut expect = vec![0xFD, 9, 0, 0, 6, 3, 1, 0, 0, 0];
    // Payload: custom_mode u32 LE = 6 << 16, type 15, autopilot 12, base_mode 1|4|8|16|128 = 157,
    // system_status ACTIVE 4, mavlink_version 3.
    expect.extend_from_slice(&[0x00, 0x00, 0x06, 0x00, 15, 12, 157, 4, 3]);
    let crc = common::crc_bitwise(&expect[1..], 50);
    expect.extend_from_slice(&crc.to_le_bytes());
    assert_eq!(out, expect);

    // The mavlink crate, given the same fields, writes the same bytes.
    let m = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 393216,
        mavtype: MavType::MAV_TYPE_TRICOPTER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::from_bits_truncate(157),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    assert_eq!(common::mav_v2(3, 1, 6, &m), expect);
}

#[test]
fn base_mode_per_mode() {
    use proto::px4_base_mode as b;
    // MAVLINK_CLIENTS §2.2: disarmed OFFBOARD 29, armed 157; POSCTL has MANUAL_INPUT.
    assert_eq!(b(FlightMode::Offboard, false), 29);
    assert_eq!(b(FlightMode::Offboard, true), 157);
    assert_eq!(b(FlightMode::AutoLand, false), 29);
    assert_eq!(b(FlightMode::Posctl, false), 1 | 64 | 16 | 8);
    assert_eq!(b(FlightMode::Posctl, true), 1 | 64 | 16 | 8 | 128);
}
