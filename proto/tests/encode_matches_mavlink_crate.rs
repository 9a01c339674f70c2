//! Every `Outbound` variant encodes to a MAVLink 2 frame that the `mavlink` crate (an independent
//! codec generated from common.xml) accepts with a valid CRC and decodes to the fields we meant,
//! in the units the spec gives. Extension fields the crate does not model are checked bytewise.

#![allow(
    deprecated,
    reason = "the mavlink crate marks MISSION_ITEM / MISSION_REQUEST deprecated; the vehicle still speaks them to legacy clients and these tests compare against them"
)]

mod common;

use common::{encode, oracle};
use mavlink::dialects::common::MavMessage as M;
use proto::*;

fn dec(msg: &Outbound) -> M {
    let bytes = encode(7, 1, msg);
    let mut v = oracle(&bytes);
    assert_eq!(v.len(), 1, "crate rejected {msg:?}: {bytes:02x?}");
    let (h, m) = v.pop().unwrap();
    assert_eq!((h.system_id, h.component_id), (7, 1));
    m
}

/// Payload byte `off` of the single frame `msg` encodes to (0 past the truncated end).
fn payload_byte(msg: &Outbound, off: usize) -> u8 {
    let bytes = encode(7, 1, msg);
    let len = usize::from(bytes[1]);
    if off < len {
        bytes[10 + off]
    } else {
        0
    }
}

#[test]
fn vehicle_heartbeat_and_status() {
    let m = dec(&Outbound::Heartbeat(VehicleHeartbeat {
        mode: FlightMode::AutoLand,
        armed: false,
        system_status: SystemStatus::Standby,
    }));
    let M::HEARTBEAT(h) = m else { panic!("{m:?}") };
    assert_eq!(h.custom_mode, 0x0604_0000);
    assert_eq!(h.mavtype as u8, 15);
    assert_eq!(h.autopilot as u8, 12);
    assert_eq!(h.base_mode.bits(), 29);
    assert_eq!(h.system_status as u8, 3);

    let m = dec(&Outbound::ControllerHeartbeat(
        ControllerKind::OnboardController,
    ));
    let M::HEARTBEAT(h) = m else { panic!() };
    assert_eq!(
        (h.mavtype as u8, h.autopilot as u8, h.custom_mode),
        (18, 8, 0)
    );

    let s = SysStatus {
        sensors_present: sensor_bits::HEALTH_MIN,
        sensors_enabled: sensor_bits::HEALTH_MIN,
        sensors_health: sensor_bits::HEALTH_MIN,
        load_permille: 123,
        voltage_v: 12.6,
        current_a: -1.5,
        battery_remaining_pct: 87,
        drop_rate_comm: 250,
        errors_comm: 9,
    };
    let M::SYS_STATUS(d) = dec(&Outbound::SysStatus(s)) else {
        panic!()
    };
    assert_eq!(d.onboard_control_sensors_health.bits(), 0x1000_0027);
    assert_eq!(
        (
            d.load,
            d.voltage_battery,
            d.current_battery,
            d.battery_remaining
        ),
        (123, 12600, -150, 87)
    );
    assert_eq!((d.drop_rate_comm, d.errors_comm), (250, 9));

    let M::EXTENDED_SYS_STATE(e) = dec(&Outbound::ExtendedSysState {
        landed_state: LandedState::InAir,
    }) else {
        panic!()
    };
    assert_eq!(e.landed_state as u8, 2);
}

#[test]
fn attitude_position_gps() {
    let M::ATTITUDE(a) = dec(&Outbound::Attitude(AttitudeEuler {
        time_boot_ms: 1234,
        euler: [0.5, -0.25, 3.0],
        w_b: [0.125, 0.0, -1.0],
    })) else {
        panic!()
    };
    assert_eq!(
        (a.time_boot_ms, a.roll, a.pitch, a.yaw),
        (1234, 0.5, -0.25, 3.0)
    );
    assert_eq!((a.rollspeed, a.pitchspeed, a.yawspeed), (0.125, 0.0, -1.0));

    let M::ATTITUDE_QUATERNION(q) = dec(&Outbound::AttitudeQuaternion(AttitudeQuaternion {
        time_boot_ms: 5,
        q_nb: [0.5, 0.5, -0.5, 0.5],
        w_b: [1.0, 2.0, 3.0],
    })) else {
        panic!()
    };
    assert_eq!([q.q1, q.q2, q.q3, q.q4], [0.5, 0.5, -0.5, 0.5]);
    assert_eq!([q.rollspeed, q.pitchspeed, q.yawspeed], [1.0, 2.0, 3.0]);

    let M::LOCAL_POSITION_NED(p) = dec(&Outbound::LocalPositionNed(LocalPosition {
        time_boot_ms: 99,
        p_n: [1.0, -2.0, -3.5],
        v_n: [0.25, 0.5, -0.75],
    })) else {
        panic!()
    };
    assert_eq!(
        [p.x, p.y, p.z, p.vx, p.vy, p.vz],
        [1.0, -2.0, -3.5, 0.25, 0.5, -0.75]
    );

    let g = GlobalPosition {
        time_boot_ms: 7,
        lat_deg: 47.397742,
        lon_deg: 8.545594,
        alt_m: 488.25,
        relative_alt_m: 2.5,
        v_n: [1.0, -0.5, 0.25],
        heading_deg: Some(270.5),
    };
    let M::GLOBAL_POSITION_INT(d) = dec(&Outbound::GlobalPositionInt(g)) else {
        panic!()
    };
    assert_eq!(
        (d.lat, d.lon, d.alt, d.relative_alt),
        (473977420, 85455940, 488250, 2500)
    );
    assert_eq!((d.vx, d.vy, d.vz, d.hdg), (100, -50, 25, 27050));
    let M::GLOBAL_POSITION_INT(d) = dec(&Outbound::GlobalPositionInt(GlobalPosition {
        heading_deg: None,
        ..g
    })) else {
        panic!()
    };
    assert_eq!(d.hdg, u16::MAX);

    let gps = GpsRaw {
        time_usec: 1_700_000_000_000_000,
        fix_type: 3,
        lat_deg: -33.5,
        lon_deg: 151.25,
        alt_m: 10.0,
        eph: 0.8,
        epv: 1.2,
        vel_ms: 2.5,
        cog_deg: 90.0,
        satellites_visible: 12,
    };
    let M::GPS_RAW_INT(d) = dec(&Outbound::GpsRawInt(gps)) else {
        panic!()
    };
    assert_eq!(
        (d.time_usec, d.lat, d.lon, d.alt),
        (1_700_000_000_000_000, -335000000, 1512500000, 10000)
    );
    assert_eq!(
        (
            d.eph,
            d.epv,
            d.vel,
            d.cog,
            d.fix_type as u8,
            d.satellites_visible
        ),
        (80, 120, 250, 9000, 3, 12)
    );

    let M::VFR_HUD(v) = dec(&Outbound::VfrHud(VfrHud {
        airspeed: 1.5,
        groundspeed: 2.5,
        alt_m: 490.0,
        climb: -0.5,
        heading_deg: 359,
        throttle_pct: 42,
    })) else {
        panic!()
    };
    assert_eq!(
        (
            v.airspeed,
            v.groundspeed,
            v.alt,
            v.climb,
            v.heading,
            v.throttle
        ),
        (1.5, 2.5, 490.0, -0.5, 359, 42)
    );
}

#[test]
fn home_battery_actuators() {
    let msg = Outbound::HomePosition(HomePosition {
        lat_deg: 47.5,
        lon_deg: 8.25,
        alt_m: 488.0,
        p_n: [0.0, 0.0, 0.0],
    });
    let M::HOME_POSITION(h) = dec(&msg) else {
        panic!()
    };
    assert_eq!(
        (h.latitude, h.longitude, h.altitude),
        (475000000, 82500000, 488000)
    );
    assert_eq!(h.q, [1.0, 0.0, 0.0, 0.0]);

    let M::BATTERY_STATUS(b) = dec(&Outbound::BatteryStatus(BatteryStatus {
        voltage_v: 16.8,
        current_a: 12.5,
        consumed_mah: 321.0,
        remaining_pct: 64,
    })) else {
        panic!()
    };
    assert_eq!(
        (
            b.voltages[0],
            b.voltages[1],
            b.current_battery,
            b.current_consumed,
            b.battery_remaining
        ),
        (16800, u16::MAX, 1250, 321, 64)
    );

    let a = ActuatorOutputs {
        time_usec: 42,
        omega: [660.0, 661.5, 662.25],
        alpha: [0.0484, -0.25, 0.5],
    };
    let M::ACTUATOR_OUTPUT_STATUS(d) = dec(&Outbound::ActuatorOutputStatus(a)) else {
        panic!()
    };
    assert_eq!((d.time_usec, d.active), (42, 6));
    assert_eq!(
        &d.actuator[..6],
        &[660.0, 661.5, 662.25, 0.0484f64 as f32, -0.25, 0.5]
    );

    let M::SERVO_OUTPUT_RAW(s) = dec(&Outbound::ServoOutputRaw {
        time_usec: 9,
        pwm: [1000, 1100, 1200, 1300, 1400, 1500, 1600, 1700],
    }) else {
        panic!()
    };
    assert_eq!(
        (s.servo1_raw, s.servo6_raw, s.servo8_raw),
        (1000, 1500, 1700)
    );
}

#[test]
fn setpoint_echoes() {
    let t = PositionTarget {
        position: Some([1.0, 2.0, -3.0]),
        velocity: None,
        acceleration: None,
        yaw: Some(0.5),
        yaw_rate: None,
    };
    let M::POSITION_TARGET_LOCAL_NED(p) = dec(&Outbound::PositionTargetLocalNed {
        time_boot_ms: 3,
        frame: SetpointFrame::LocalNed,
        target: t,
    }) else {
        panic!()
    };
    // MAVSDK's set_position_ned mask: ignore V, A, yaw_rate = 8|16|32|64|128|256|2048 = 2552.
    assert_eq!(p.type_mask.bits(), 2552);
    assert_eq!(
        (p.x, p.y, p.z, p.yaw, p.coordinate_frame as u8),
        (1.0, 2.0, -3.0, 0.5, 1)
    );

    let at = AttitudeTarget {
        q: Some([1.0, 0.0, 0.0, 0.0]),
        body_rates: None,
        thrust: Some(0.5),
        thrust_body: None,
    };
    let M::ATTITUDE_TARGET(a) = dec(&Outbound::AttitudeTarget {
        time_boot_ms: 4,
        target: at,
    }) else {
        panic!()
    };
    assert_eq!(
        (a.type_mask.bits(), a.thrust, a.q),
        (7, 0.5, [1.0, 0.0, 0.0, 0.0])
    );
    // With a 3D body thrust the echo reports its upward part in `thrust`.
    let at3 = AttitudeTarget {
        thrust: None,
        thrust_body: Some([0.25, 0.0, -0.75]),
        ..at
    };
    let M::ATTITUDE_TARGET(a) = dec(&Outbound::AttitudeTarget {
        time_boot_ms: 4,
        target: at3,
    }) else {
        panic!()
    };
    assert_eq!((a.type_mask.bits(), a.thrust), (7, 0.75));
}

#[test]
fn protocol_replies() {
    let ack = Outbound::CommandAck {
        command: 400,
        result: CommandResult::TemporarilyRejected,
        target_system: 255,
        target_component: 190,
    };
    let M::COMMAND_ACK(a) = dec(&ack) else {
        panic!()
    };
    assert_eq!((a.command as u16, a.result as u8), (400, 1));
    // Extension fields (not in the crate without mav2-message-extensions): target at bytes 8, 9.
    assert_eq!((payload_byte(&ack, 8), payload_byte(&ack, 9)), (255, 190));

    let pv = Outbound::ParamValue {
        name: "COM_OF_LOSS_T".into(),
        value: ParamValue::Real32(1.5),
        count: 40,
        index: 3,
    };
    let M::PARAM_VALUE(p) = dec(&pv) else {
        panic!()
    };
    assert_eq!(
        (
            p.param_id.to_str().unwrap(),
            p.param_value,
            p.param_count,
            p.param_index,
            p.param_type as u8
        ),
        ("COM_OF_LOSS_T", 1.5, 40, 3, 9)
    );

    let M::MISSION_COUNT(c) = dec(&Outbound::MissionCount {
        count: 0,
        mission_type: 0,
        target: Target {
            system: 255,
            component: 0,
        },
    }) else {
        panic!()
    };
    assert_eq!((c.count, c.target_system, c.target_component), (0, 255, 0));
    let mc = Outbound::MissionCount {
        count: 2,
        mission_type: 1,
        target: Target {
            system: 255,
            component: 190,
        },
    };
    assert_eq!(payload_byte(&mc, 4), 1);

    let M::MISSION_ACK(a) = dec(&Outbound::MissionAck {
        result: 0,
        mission_type: 0,
        target: Target {
            system: 255,
            component: 190,
        },
    }) else {
        panic!()
    };
    assert_eq!(
        (a.target_system, a.target_component, a.mavtype as u8),
        (255, 190, 0)
    );

    let M::PING(p) = dec(&Outbound::Ping {
        time_usec: 123456789,
        seq: 77,
        target: Target {
            system: 255,
            component: 0,
        },
    }) else {
        panic!()
    };
    assert_eq!(
        (p.time_usec, p.seq, p.target_system, p.target_component),
        (123456789, 77, 255, 0)
    );

    let M::TIMESYNC(t) = dec(&Outbound::Timesync {
        tc1: 5_000_000_000,
        ts1: -7,
        target: Target::default(),
    }) else {
        panic!()
    };
    assert_eq!((t.tc1, t.ts1), (5_000_000_000, -7));

    // The lockstep clock grant (docs/lockstep.md).
    let M::SYSTEM_TIME(st) = dec(&Outbound::SystemTime {
        time_unix_usec: 1_700_000_000_123_456,
        time_boot_ms: 4_000_000_020,
    }) else {
        panic!()
    };
    assert_eq!(
        (st.time_unix_usec, st.time_boot_ms),
        (1_700_000_000_123_456, 4_000_000_020)
    );

    let M::AUTOPILOT_VERSION(v) = dec(&Outbound::AutopilotVersion(AutopilotVersion::tiltswarm(
        0xABCD,
    ))) else {
        panic!()
    };
    assert_eq!(
        v.capabilities.bits(),
        8192 | 4 | 8 | 16 | 64 | 128 | 16384 | 32768
    );
    assert_eq!((v.uid, v.flight_sw_version), (0xABCD, 0x010F_00FF));

    let M::MESSAGE_INTERVAL(i) = dec(&Outbound::MessageInterval {
        message_id: 32,
        interval_us: 20000,
    }) else {
        panic!()
    };
    assert_eq!((i.message_id, i.interval_us), (32, 20000));

    let M::STATUSTEXT(s) = dec(&Outbound::StatusText {
        severity: Severity::Warning,
        text: "Offboard lost: holding position".into(),
    }) else {
        panic!()
    };
    assert_eq!(
        (s.severity as u8, s.text.to_str().unwrap()),
        (4, "Offboard lost: holding position")
    );
}

#[test]
fn offboard_side_messages() {
    let sp = PositionTarget {
        position: Some([1.0, -1.0, -2.0]),
        velocity: Some([0.5, 0.0, 0.0]),
        acceleration: None,
        yaw: Some(1.0),
        yaw_rate: None,
    };
    let m = dec(&Outbound::SetPositionTargetLocalNed {
        time_boot_ms: 10,
        target: Target {
            system: 2,
            component: 1,
        },
        frame: SetpointFrame::LocalNed,
        setpoint: sp,
    });
    let M::SET_POSITION_TARGET_LOCAL_NED(p) = m else {
        panic!()
    };
    assert_eq!(
        (
            p.target_system,
            p.target_component,
            p.coordinate_frame as u8
        ),
        (2, 1, 1)
    );
    // MAVSDK's set_position_velocity_ned mask: ignore A, yaw_rate = 2496.
    assert_eq!(p.type_mask.bits(), 2496);
    assert_eq!((p.x, p.y, p.z, p.vx, p.yaw), (1.0, -1.0, -2.0, 0.5, 1.0));

    let at = AttitudeTarget {
        q: Some([0.5, 0.5, 0.5, 0.5]),
        body_rates: Some([0.25, 0.0, 0.0]),
        thrust: None,
        thrust_body: Some([0.25, -0.5, -0.75]),
    };
    let sat = Outbound::SetAttitudeTarget {
        time_boot_ms: 11,
        target: Target {
            system: 2,
            component: 1,
        },
        setpoint: at,
    };
    let M::SET_ATTITUDE_TARGET(a) = dec(&sat) else {
        panic!()
    };
    assert_eq!(
        (a.type_mask.bits(), a.q, a.body_roll_rate),
        (32, [0.5, 0.5, 0.5, 0.5], 0.25)
    );
    // thrust_body is an extension at payload offset 39.
    let tb: Vec<u8> = (39..51).map(|o| payload_byte(&sat, o)).collect();
    let tb: Vec<f32> = tb
        .chunks(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    assert_eq!(tb, vec![0.25, -0.5, -0.75]);

    let cl = Outbound::CommandLong {
        target: Target {
            system: 2,
            component: 1,
        },
        command: 176,
        confirmation: 0,
        params: [1.0, 6.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
    };
    let M::COMMAND_LONG(c) = dec(&cl) else {
        panic!()
    };
    assert_eq!(
        (
            c.command as u16,
            c.param1,
            c.param2,
            c.target_system,
            c.target_component
        ),
        (176, 1.0, 6.0, 2, 1)
    );
    assert!(c.param7.is_nan());

    let ci = Outbound::CommandInt {
        target: Target {
            system: 2,
            component: 1,
        },
        command: 22,
        frame: 6,
        params: [0.0; 4],
        x: 473977420,
        y: 85455940,
        z: 10.0,
    };
    let M::COMMAND_INT(c) = dec(&ci) else {
        panic!()
    };
    assert_eq!(
        (c.command as u16, c.x, c.y, c.z, c.frame as u8),
        (22, 473977420, 85455940, 10.0, 6)
    );

    let M::SET_MODE(s) = dec(&Outbound::SetMode {
        target_system: 2,
        custom_mode: 0x0006_0000,
    }) else {
        panic!()
    };
    assert_eq!(
        (s.custom_mode, s.target_system, s.base_mode.bits()),
        (393216, 2, 1)
    );

    let M::PARAM_SET(p) = dec(&Outbound::ParamSet {
        target: Target {
            system: 2,
            component: 1,
        },
        name: "COM_OBL_RC_ACT".into(),
        value: ParamValue::Int32(4),
    }) else {
        panic!()
    };
    assert_eq!(
        (
            p.param_id.to_str().unwrap(),
            p.param_value.to_bits(),
            p.param_type as u8
        ),
        ("COM_OBL_RC_ACT", 4, 6)
    );

    let M::PARAM_REQUEST_READ(p) = dec(&Outbound::ParamRequestRead {
        target: Target {
            system: 2,
            component: 1,
        },
        name: None,
        index: 5,
    }) else {
        panic!()
    };
    assert_eq!((p.param_index, p.param_id.to_str().unwrap()), (5, ""));

    let M::PARAM_REQUEST_LIST(p) = dec(&Outbound::ParamRequestList {
        target: Target {
            system: 2,
            component: 0,
        },
    }) else {
        panic!()
    };
    assert_eq!((p.target_system, p.target_component), (2, 0));

    let M::MISSION_REQUEST_LIST(p) = dec(&Outbound::MissionRequestList {
        target: Target {
            system: 2,
            component: 1,
        },
        mission_type: 0,
    }) else {
        panic!()
    };
    assert_eq!(p.target_system, 2);
}

#[test]
fn sequence_numbers_increase_and_wrap() {
    let mut e = Encoder::new(1, 1);
    let mut out = Vec::new();
    for i in 0..300u32 {
        out.clear();
        e.encode(
            &Outbound::ExtendedSysState {
                landed_state: LandedState::OnGround,
            },
            &mut out,
        );
        assert_eq!(out[4], (i % 256) as u8);
    }
}
