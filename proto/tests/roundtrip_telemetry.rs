//! Every vehicle-side `Outbound` comes back unchanged through parse + `translate_telemetry`
//! (values chosen exactly representable after the wire's f32 / integer scaling).

mod common;

use common::{encode, one};
use proto::*;

fn rt(msg: &Outbound) -> TelemetryMsg {
    let f = one(&encode(4, 1, msg));
    assert_eq!(f.header.sysid, 4);
    translate_telemetry(&f).unwrap_or_else(|| panic!("no telemetry for {msg:?}"))
}

#[test]
fn every_vehicle_message_round_trips() {
    for mode in FlightMode::ALL {
        for armed in [false, true] {
            let hb = VehicleHeartbeat {
                mode,
                armed,
                system_status: SystemStatus::Active,
            };
            let TelemetryMsg::Heartbeat(h) = rt(&Outbound::Heartbeat(hb)) else {
                panic!()
            };
            assert_eq!(
                (h.mode, h.armed, h.custom_mode, h.mav_type, h.autopilot),
                (Some(mode), armed, mode.custom_mode(), 15, 12)
            );
            assert_eq!(h.system_status, SystemStatus::Active);
        }
    }

    let s = SysStatus {
        sensors_present: 0x1000_0027,
        sensors_enabled: 0x1000_0027,
        sensors_health: 0x27,
        load_permille: 500,
        voltage_v: 12.5,
        current_a: 3.25,
        battery_remaining_pct: 50,
        drop_rate_comm: 1,
        errors_comm: 2,
    };
    assert_eq!(rt(&Outbound::SysStatus(s)), TelemetryMsg::SysStatus(s));
    assert_eq!(
        rt(&Outbound::ExtendedSysState {
            landed_state: LandedState::Landing
        }),
        TelemetryMsg::ExtendedSysState {
            landed_state: LandedState::Landing
        }
    );

    let a = AttitudeEuler {
        time_boot_ms: 1,
        euler: [0.5, 0.25, -0.125],
        w_b: [1.0, -2.0, 4.0],
    };
    assert_eq!(rt(&Outbound::Attitude(a)), TelemetryMsg::Attitude(a));
    let q = AttitudeQuaternion {
        time_boot_ms: 2,
        q_nb: [0.5, -0.5, 0.5, -0.5],
        w_b: [0.0, 0.5, 0.0],
    };
    assert_eq!(
        rt(&Outbound::AttitudeQuaternion(q)),
        TelemetryMsg::AttitudeQuaternion(q)
    );
    let lp = LocalPosition {
        time_boot_ms: 3,
        p_n: [10.5, -3.25, -2.0],
        v_n: [0.0, 1.0, -0.5],
    };
    assert_eq!(
        rt(&Outbound::LocalPositionNed(lp)),
        TelemetryMsg::LocalPosition(lp)
    );

    let g = GlobalPosition {
        time_boot_ms: 4,
        lat_deg: 47.5,
        lon_deg: -8.25,
        alt_m: 500.5,
        relative_alt_m: 12.25,
        v_n: [1.0, 2.0, -0.5],
        heading_deg: Some(90.5),
    };
    let TelemetryMsg::GlobalPosition(d) = rt(&Outbound::GlobalPositionInt(g)) else {
        panic!()
    };
    assert!((d.lat_deg - g.lat_deg).abs() < 1e-9 && (d.lon_deg - g.lon_deg).abs() < 1e-9);
    assert_eq!(
        (d.alt_m, d.relative_alt_m, d.v_n, d.heading_deg),
        (g.alt_m, g.relative_alt_m, g.v_n, g.heading_deg)
    );

    let gps = GpsRaw {
        time_usec: 99,
        fix_type: 3,
        lat_deg: 1.5,
        lon_deg: 2.5,
        alt_m: 3.5,
        eph: 0.5,
        epv: 0.75,
        vel_ms: 1.25,
        cog_deg: 180.0,
        satellites_visible: 10,
    };
    let TelemetryMsg::GpsRaw(d) = rt(&Outbound::GpsRawInt(gps)) else {
        panic!()
    };
    assert!((d.lat_deg - 1.5).abs() < 1e-9);
    assert_eq!(
        (
            d.fix_type,
            d.eph,
            d.epv,
            d.vel_ms,
            d.cog_deg,
            d.satellites_visible
        ),
        (3, 0.5, 0.75, 1.25, 180.0, 10)
    );

    let v = VfrHud {
        airspeed: 0.0,
        groundspeed: 1.5,
        alt_m: 10.0,
        climb: 0.25,
        heading_deg: 45,
        throttle_pct: 50,
    };
    assert_eq!(rt(&Outbound::VfrHud(v)), TelemetryMsg::VfrHud(v));
    let h = HomePosition {
        lat_deg: 0.5,
        lon_deg: 0.25,
        alt_m: 100.0,
        p_n: [0.0, 0.0, 0.0],
    };
    assert_eq!(
        rt(&Outbound::HomePosition(h)),
        TelemetryMsg::HomePosition(h)
    );
    let b = BatteryStatus {
        voltage_v: 16.5,
        current_a: 10.0,
        consumed_mah: 100.0,
        remaining_pct: 80,
    };
    assert_eq!(
        rt(&Outbound::BatteryStatus(b)),
        TelemetryMsg::BatteryStatus(b)
    );
    let act = ActuatorOutputs {
        time_usec: 5,
        omega: [662.0, 661.0, 663.0],
        alpha: [0.125, -0.0625, 0.25],
    };
    assert_eq!(
        rt(&Outbound::ActuatorOutputStatus(act)),
        TelemetryMsg::ActuatorOutputs(act)
    );
    let pwm = [1500, 1501, 1502, 1503, 1504, 1505, 0, 0];
    assert_eq!(
        rt(&Outbound::ServoOutputRaw { time_usec: 6, pwm }),
        TelemetryMsg::ServoOutputRaw { time_usec: 6, pwm }
    );

    let t = PositionTarget {
        position: Some([1.0, 2.0, -3.0]),
        velocity: Some([0.5, 0.0, 0.0]),
        acceleration: Some([0.0, 0.25, 0.0]),
        yaw: Some(0.5),
        yaw_rate: Some(0.0),
    };
    assert_eq!(
        rt(&Outbound::PositionTargetLocalNed {
            time_boot_ms: 7,
            frame: SetpointFrame::LocalNed,
            target: t
        }),
        TelemetryMsg::PositionTarget {
            time_boot_ms: 7,
            frame: SetpointFrame::LocalNed,
            target: t
        }
    );
    let at = AttitudeTarget {
        q: Some([1.0, 0.0, 0.0, 0.0]),
        body_rates: Some([0.0, 0.5, 0.0]),
        thrust: Some(0.5),
        thrust_body: None,
    };
    assert_eq!(
        rt(&Outbound::AttitudeTarget {
            time_boot_ms: 8,
            target: at
        }),
        TelemetryMsg::AttitudeTarget {
            time_boot_ms: 8,
            target: at
        }
    );

    let st = StatusText {
        severity: Severity::Critical,
        text: "Failsafe: offboard lost".into(),
    };
    assert_eq!(
        rt(&Outbound::StatusText {
            severity: st.severity,
            text: st.text.clone()
        }),
        TelemetryMsg::StatusText {
            text: st,
            id: 0,
            chunk_seq: 0
        }
    );
    assert_eq!(
        rt(&Outbound::CommandAck {
            command: 176,
            result: CommandResult::Accepted,
            target_system: 255,
            target_component: 190
        }),
        TelemetryMsg::CommandAck(CommandAck {
            command: 176,
            result: 0,
            progress: 0,
            target_system: 255,
            target_component: 190
        })
    );
    for value in [
        ParamValue::Int32(-3),
        ParamValue::Int32(0),
        ParamValue::Real32(-0.5),
        ParamValue::Int32(i32::MAX),
    ] {
        assert_eq!(
            rt(&Outbound::ParamValue {
                name: "MPC_XY_CRUISE_16".into(),
                value,
                count: 9,
                index: 8
            }),
            TelemetryMsg::ParamValue {
                name: "MPC_XY_CRUISE_16".into(),
                value,
                count: 9,
                index: 8
            }
        );
    }
    assert_eq!(
        rt(&Outbound::MissionCount {
            count: 0,
            mission_type: 2,
            target: Target::default()
        }),
        TelemetryMsg::MissionCount {
            count: 0,
            mission_type: 2
        }
    );
    assert_eq!(
        rt(&Outbound::MissionAck {
            result: 1,
            mission_type: 0,
            target: Target::default()
        }),
        TelemetryMsg::MissionAck {
            result: 1,
            mission_type: 0
        }
    );
    assert_eq!(
        rt(&Outbound::Ping {
            time_usec: 1,
            seq: 2,
            target: Target {
                system: 3,
                component: 4
            }
        }),
        TelemetryMsg::Ping {
            time_usec: 1,
            seq: 2,
            target_system: 3,
            target_component: 4
        }
    );
    assert_eq!(
        rt(&Outbound::Timesync {
            tc1: 10,
            ts1: 20,
            target: Target::default()
        }),
        TelemetryMsg::Timesync { tc1: 10, ts1: 20 }
    );
    let v = AutopilotVersion::tiltswarm(77);
    assert_eq!(
        rt(&Outbound::AutopilotVersion(v)),
        TelemetryMsg::AutopilotVersion(v)
    );
    assert_eq!(
        rt(&Outbound::MessageInterval {
            message_id: 245,
            interval_us: -1
        }),
        TelemetryMsg::MessageInterval {
            message_id: 245,
            interval_us: -1
        }
    );
}

#[test]
fn unknown_battery_values_round_trip_as_nan() {
    let s = SysStatus {
        voltage_v: f64::NAN,
        current_a: f64::NAN,
        battery_remaining_pct: -1,
        ..SysStatus::default()
    };
    let TelemetryMsg::SysStatus(d) = rt(&Outbound::SysStatus(s)) else {
        panic!()
    };
    assert!(d.voltage_v.is_nan() && d.current_a.is_nan());
    assert_eq!(d.battery_remaining_pct, -1);
}

#[test]
fn heartbeat_without_custom_flag_has_no_mode() {
    // A GCS heartbeat: base_mode 0, so custom_mode is meaningless (MAVSDK ignores it too).
    let TelemetryMsg::Heartbeat(h) = rt(&Outbound::ControllerHeartbeat(ControllerKind::Gcs)) else {
        panic!()
    };
    assert_eq!(
        (h.mode, h.armed, h.mav_type, h.autopilot),
        (None, false, 6, 8)
    );
}
