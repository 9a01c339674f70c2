//! Write one MAVLink 2 frame of every `Outbound` variant, unsigned then signed, to a file, for
//! checking the encoding with another decoder (e.g. pymavlink, key = 32 bytes of 0x42, link 0):
//! `cargo run -p proto --example dump_frames -- OUT.bin`

use proto::*;

fn main() -> std::io::Result<()> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "frames.bin".into());
    let t = Target {
        system: 1,
        component: 1,
    };
    let pt = PositionTarget {
        position: Some([1.0, 2.0, -3.0]),
        velocity: Some([0.5, 0.0, 0.0]),
        acceleration: None,
        yaw: Some(0.5),
        yaw_rate: None,
    };
    let at = AttitudeTarget {
        q: Some([1.0, 0.0, 0.0, 0.0]),
        body_rates: None,
        thrust: None,
        thrust_body: Some([0.1, 0.0, -0.5]),
    };
    let msgs = vec![
        Outbound::Heartbeat(VehicleHeartbeat {
            mode: FlightMode::Offboard,
            armed: true,
            system_status: SystemStatus::Active,
        }),
        Outbound::SysStatus(SysStatus {
            sensors_present: sensor_bits::HEALTH_MIN,
            sensors_enabled: sensor_bits::HEALTH_MIN,
            sensors_health: sensor_bits::HEALTH_MIN,
            voltage_v: 12.6,
            current_a: 1.0,
            battery_remaining_pct: 90,
            ..Default::default()
        }),
        Outbound::ExtendedSysState {
            landed_state: LandedState::InAir,
        },
        Outbound::Attitude(AttitudeEuler {
            time_boot_ms: 10,
            euler: [0.1, 0.2, 0.3],
            w_b: [0.0; 3],
        }),
        Outbound::AttitudeQuaternion(AttitudeQuaternion {
            time_boot_ms: 10,
            q_nb: [1.0, 0.0, 0.0, 0.0],
            w_b: [0.0; 3],
        }),
        Outbound::LocalPositionNed(LocalPosition {
            time_boot_ms: 10,
            p_n: [1.0, 2.0, -3.0],
            v_n: [0.1, 0.2, 0.3],
        }),
        Outbound::GlobalPositionInt(GlobalPosition {
            time_boot_ms: 10,
            lat_deg: 47.397742,
            lon_deg: 8.545594,
            alt_m: 491.0,
            relative_alt_m: 3.0,
            v_n: [0.0; 3],
            heading_deg: Some(90.0),
        }),
        Outbound::GpsRawInt(GpsRaw {
            time_usec: 1,
            fix_type: 3,
            lat_deg: 47.4,
            lon_deg: 8.5,
            alt_m: 488.0,
            eph: 0.8,
            epv: 1.0,
            vel_ms: 0.0,
            cog_deg: 0.0,
            satellites_visible: 12,
        }),
        Outbound::VfrHud(VfrHud {
            airspeed: 0.0,
            groundspeed: 1.0,
            alt_m: 491.0,
            climb: 0.5,
            heading_deg: 90,
            throttle_pct: 50,
        }),
        Outbound::HomePosition(HomePosition {
            lat_deg: 47.397742,
            lon_deg: 8.545594,
            alt_m: 488.0,
            p_n: [0.0; 3],
        }),
        Outbound::BatteryStatus(BatteryStatus {
            voltage_v: 12.6,
            current_a: 1.0,
            consumed_mah: 10.0,
            remaining_pct: 90,
        }),
        Outbound::ActuatorOutputStatus(ActuatorOutputs {
            time_usec: 1,
            omega: [662.0; 3],
            alpha: [0.05; 3],
        }),
        Outbound::ServoOutputRaw {
            time_usec: 1,
            pwm: [1500; 8],
        },
        Outbound::PositionTargetLocalNed {
            time_boot_ms: 10,
            frame: SetpointFrame::LocalNed,
            target: pt,
        },
        Outbound::AttitudeTarget {
            time_boot_ms: 10,
            target: at,
        },
        Outbound::StatusText {
            severity: Severity::Info,
            text: "a statustext longer than fifty characters, so it is sent in chunks".into(),
        },
        Outbound::CommandAck {
            command: 400,
            result: CommandResult::Accepted,
            target_system: 255,
            target_component: 190,
        },
        Outbound::ParamValue {
            name: "COM_OF_LOSS_T".into(),
            value: ParamValue::Real32(1.0),
            count: 10,
            index: 0,
        },
        Outbound::ParamValue {
            name: "COM_OBL_RC_ACT".into(),
            value: ParamValue::Int32(5),
            count: 10,
            index: 1,
        },
        Outbound::MissionCount {
            count: 0,
            mission_type: 0,
            target: Target {
                system: 255,
                component: 190,
            },
        },
        Outbound::MissionAck {
            result: 0,
            mission_type: 0,
            target: Target {
                system: 255,
                component: 190,
            },
        },
        Outbound::Ping {
            time_usec: 5,
            seq: 6,
            target: Target {
                system: 255,
                component: 190,
            },
        },
        Outbound::Timesync {
            tc1: 7,
            ts1: 8,
            target: Target::default(),
        },
        Outbound::AutopilotVersion(AutopilotVersion::tiltswarm(1)),
        Outbound::MessageInterval {
            message_id: 32,
            interval_us: 20000,
        },
        Outbound::ControllerHeartbeat(ControllerKind::Gcs),
        Outbound::SetPositionTargetLocalNed {
            time_boot_ms: 10,
            target: t,
            frame: SetpointFrame::LocalNed,
            setpoint: pt,
        },
        Outbound::SetAttitudeTarget {
            time_boot_ms: 10,
            target: t,
            setpoint: at,
        },
        Outbound::CommandLong {
            target: t,
            command: 176,
            confirmation: 0,
            params: [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        },
        Outbound::CommandInt {
            target: t,
            command: 22,
            frame: 6,
            params: [0.0; 4],
            x: 0,
            y: 0,
            z: 10.0,
        },
        Outbound::SetMode {
            target_system: 1,
            custom_mode: FlightMode::Offboard.custom_mode(),
        },
        Outbound::ParamSet {
            target: t,
            name: "COM_OF_LOSS_T".into(),
            value: ParamValue::Real32(2.0),
        },
        Outbound::ParamRequestRead {
            target: t,
            name: Some("COM_OF_LOSS_T".into()),
            index: -1,
        },
        Outbound::ParamRequestList { target: t },
        Outbound::MissionRequestList {
            target: t,
            mission_type: 0,
        },
    ];
    let mut out = Vec::new();
    let mut plain = Encoder::new(1, 1);
    for m in &msgs {
        plain.encode(m, &mut out);
    }
    let mut signed = Encoder::new(1, 1);
    signed.set_signer(Some(Signer::new(SigningKey::from_bytes([0x42; 32]), 0, 0)));
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0);
    signed.set_time_unix_usec(now);
    for m in &msgs {
        signed.encode(m, &mut out);
    }
    std::fs::write(&path, &out)?;
    println!(
        "{} messages x2 (unsigned, signed), {} bytes -> {path}",
        msgs.len(),
        out.len()
    );
    Ok(())
}
