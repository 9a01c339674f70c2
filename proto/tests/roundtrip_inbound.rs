//! Every offboard/GCS-side `Outbound` arrives at the vehicle as the matching `Inbound` through
//! parse + `translate` (our own encoder), and frames written by the `mavlink` crate, MAVLink 1 and
//! 2, translate the same way.

#![allow(
    deprecated,
    reason = "the mavlink crate marks MISSION_ITEM / MISSION_REQUEST deprecated; the vehicle still speaks them to legacy clients and these tests compare against them"
)]

mod common;

use common::{encode, mav_v1, mav_v2, one};
use mavlink::dialects::common as mc;
use proto::*;

const GCS: Source = Source {
    sysid: 255,
    compid: 190,
};
const US: u8 = 3;
const TO_US: Target = Target {
    system: US,
    component: 1,
};

fn tr(msg: &Outbound) -> Result<Inbound, Rejected> {
    translate(&one(&encode(GCS.sysid, GCS.compid, msg)), US)
}

#[test]
fn offboard_messages_round_trip() {
    assert_eq!(
        tr(&Outbound::ControllerHeartbeat(ControllerKind::Gcs)),
        Ok(Inbound::Heartbeat {
            source: GCS,
            mav_type: 6,
            autopilot: 8,
            custom_mode: 0,
            base_mode: 0,
            system_status: SystemStatus::Active
        })
    );
    let sp = PositionTarget {
        position: Some([1.0, 2.0, -2.0]),
        velocity: Some([0.5, -0.5, 0.0]),
        acceleration: Some([0.0, 0.0, 0.25]),
        yaw: Some(1.5),
        yaw_rate: None,
    };
    assert_eq!(
        tr(&Outbound::SetPositionTargetLocalNed {
            time_boot_ms: 1,
            target: TO_US,
            frame: SetpointFrame::LocalNed,
            setpoint: sp
        }),
        Ok(Inbound::PositionTarget {
            source: GCS,
            frame: SetpointFrame::LocalNed,
            target: sp
        })
    );
    for at in [
        AttitudeTarget {
            q: Some([1.0, 0.0, 0.0, 0.0]),
            body_rates: None,
            thrust: Some(0.5),
            thrust_body: None,
        },
        AttitudeTarget {
            q: Some([0.5, 0.5, 0.5, 0.5]),
            body_rates: Some([0.25, 0.0, -0.25]),
            thrust: None,
            thrust_body: Some([0.25, 0.0, -0.5]),
        },
        AttitudeTarget {
            q: None,
            body_rates: Some([0.0, 0.0, 1.0]),
            thrust: Some(0.5),
            thrust_body: None,
        },
        AttitudeTarget {
            q: Some([1.0, 0.0, 0.0, 0.0]),
            body_rates: None,
            thrust: None,
            thrust_body: None,
        },
    ] {
        assert_eq!(
            tr(&Outbound::SetAttitudeTarget {
                time_boot_ms: 2,
                target: TO_US,
                setpoint: at
            }),
            Ok(Inbound::AttitudeTarget {
                source: GCS,
                target: at
            })
        );
    }
    assert_eq!(
        tr(&Outbound::SetMode {
            target_system: US,
            custom_mode: FlightMode::AutoLoiter.custom_mode()
        }),
        Ok(Inbound::SetMode {
            source: GCS,
            custom_mode: 0x0304_0000,
            base_mode: 1
        })
    );
    assert_eq!(
        tr(&Outbound::ParamSet {
            target: TO_US,
            name: "COM_OF_LOSS_T".into(),
            value: ParamValue::Real32(2.5)
        }),
        Ok(Inbound::ParamSet {
            source: GCS,
            name: "COM_OF_LOSS_T".into(),
            value: ParamValue::Real32(2.5)
        })
    );
    assert_eq!(
        tr(&Outbound::ParamRequestRead {
            target: TO_US,
            name: Some("MIS_TAKEOFF_ALT".into()),
            index: -1
        }),
        Ok(Inbound::ParamRequestRead {
            source: GCS,
            name: Some("MIS_TAKEOFF_ALT".into()),
            index: -1
        })
    );
    assert_eq!(
        tr(&Outbound::ParamRequestRead {
            target: TO_US,
            name: None,
            index: 7
        }),
        Ok(Inbound::ParamRequestRead {
            source: GCS,
            name: None,
            index: 7
        })
    );
    assert_eq!(
        tr(&Outbound::ParamRequestList {
            target: Target {
                system: US,
                component: 0
            }
        }),
        Ok(Inbound::ParamRequestList { source: GCS })
    );
    assert_eq!(
        tr(&Outbound::MissionRequestList {
            target: TO_US,
            mission_type: 0
        }),
        Ok(Inbound::MissionRequestList {
            source: GCS,
            mission_type: 0
        })
    );
    assert_eq!(
        tr(&Outbound::MissionAck {
            result: 0,
            mission_type: 1,
            target: TO_US
        }),
        Ok(Inbound::MissionAck {
            source: GCS,
            result: 0,
            mission_type: 1
        })
    );
    assert_eq!(
        tr(&Outbound::Ping {
            time_usec: 42,
            seq: 9,
            target: Target::default()
        }),
        Ok(Inbound::Ping {
            source: GCS,
            seq: 9,
            time_usec: 42,
            target_system: 0,
            target_component: 0
        })
    );
    assert_eq!(
        tr(&Outbound::Timesync {
            tc1: 0,
            ts1: 123,
            target: Target::default()
        }),
        Ok(Inbound::Timesync {
            source: GCS,
            tc1: 0,
            ts1: 123
        })
    );
    assert_eq!(
        tr(&Outbound::SystemTime {
            time_unix_usec: 0,
            time_boot_ms: 20
        }),
        Ok(Inbound::SystemTime {
            source: GCS,
            time_unix_usec: 0,
            time_boot_ms: 20
        })
    );
    let arm = Outbound::CommandLong {
        target: TO_US,
        command: 400,
        confirmation: 0,
        params: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    };
    assert_eq!(
        tr(&arm),
        Ok(Inbound::Command(CommandRequest {
            source: GCS,
            command_id: 400,
            command: Command::ArmDisarm {
                arm: true,
                force: false
            }
        }))
    );
    let takeoff = Outbound::CommandInt {
        target: TO_US,
        command: 22,
        frame: 6,
        params: [0.0, 0.0, 0.0, f32::NAN],
        x: 0,
        y: 0,
        z: 500.0,
    };
    assert_eq!(
        tr(&takeoff),
        Ok(Inbound::Command(CommandRequest {
            source: GCS,
            command_id: 22,
            command: Command::Takeoff {
                alt_amsl_m: Some(500.0)
            }
        }))
    );
}

#[test]
fn frames_from_the_mavlink_crate_v1_and_v2() {
    let cmd = mc::MavMessage::COMMAND_LONG(mc::COMMAND_LONG_DATA {
        param1: 1.0,
        param2: 4.0,
        param3: 6.0,
        command: mc::MavCmd::MAV_CMD_DO_SET_MODE,
        target_system: US,
        target_component: 0,
        ..Default::default()
    });
    for bytes in [mav_v1(255, 190, 17, &cmd), mav_v2(255, 190, 17, &cmd)] {
        let f = one(&bytes);
        assert_eq!(
            (f.header.seq, f.header.sysid, f.header.compid, f.msg_id()),
            (17, 255, 190, 76)
        );
        assert_eq!(
            translate(&f, US),
            Ok(Inbound::Command(CommandRequest {
                source: GCS,
                command_id: 176,
                command: Command::SetMode { main: 4, sub: 6 }
            }))
        );
    }
    let (_, stats) = common::parse(&mav_v1(255, 190, 0, &cmd));
    assert_eq!((stats.frames_ok, stats.v1_frames), (1, 1));

    let hb = mc::MavMessage::HEARTBEAT(mc::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: mc::MavType::MAV_TYPE_GCS,
        autopilot: mc::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: mc::MavModeFlag::empty(),
        system_status: mc::MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let f = one(&mav_v1(255, 190, 0, &hb));
    assert_eq!(f.header.version, WireVersion::V1);
    assert!(matches!(
        translate(&f, US),
        Ok(Inbound::Heartbeat {
            mav_type: 6,
            autopilot: 8,
            ..
        })
    ));

    // A v2 SET_POSITION_TARGET_LOCAL_NED as MAVSDK's set_position_ned sends it (mask 2552).
    let sp =
        mc::MavMessage::SET_POSITION_TARGET_LOCAL_NED(mc::SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: 5.0,
            y: -5.0,
            z: -10.0,
            yaw: 0.25,
            type_mask: mc::PositionTargetTypemask::from_bits_truncate(2552),
            target_system: US,
            target_component: 1,
            coordinate_frame: mc::MavFrame::MAV_FRAME_LOCAL_NED,
            ..Default::default()
        });
    assert_eq!(
        translate(&one(&mav_v2(1, 1, 0, &sp)), US),
        Ok(Inbound::PositionTarget {
            source: Source {
                sysid: 1,
                compid: 1
            },
            frame: SetpointFrame::LocalNed,
            target: PositionTarget {
                position: Some([5.0, -5.0, -10.0]),
                velocity: None,
                acceleration: None,
                yaw: Some(0.25),
                yaw_rate: None
            },
        })
    );
}

#[test]
fn ignored_messages_are_other() {
    let rds = mc::MavMessage::REQUEST_DATA_STREAM(mc::REQUEST_DATA_STREAM_DATA {
        target_system: US,
        ..Default::default()
    });
    assert_eq!(
        translate(&one(&mav_v2(255, 190, 0, &rds)), US),
        Ok(Inbound::Other(66))
    );
    let radio = mc::MavMessage::RADIO_STATUS(mc::RADIO_STATUS_DATA {
        rssi: 200,
        ..Default::default()
    });
    assert_eq!(
        translate(&one(&mav_v1(51, 68, 0, &radio)), US),
        Ok(Inbound::Other(109))
    );
}

#[test]
fn setup_signing_only_when_addressed() {
    let key = [7u8; 32];
    let m = |ts| {
        mc::MavMessage::SETUP_SIGNING(mc::SETUP_SIGNING_DATA {
            initial_timestamp: 99,
            target_system: ts,
            target_component: 1,
            secret_key: key,
        })
    };
    match translate(&one(&mav_v2(255, 190, 0, &m(US))), US) {
        Ok(Inbound::SetupSigning {
            key: k,
            initial_timestamp: 99,
            ..
        }) => {
            assert_eq!(k.expose_secret(), &key);
            assert_eq!(format!("{k:?}"), "SigningKey(<redacted>)");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(
        translate(&one(&mav_v2(255, 190, 0, &m(0))), US),
        Err(Rejected::NotForUs)
    );
    assert_eq!(
        translate(&one(&mav_v2(255, 190, 0, &m(9))), US),
        Err(Rejected::NotForUs)
    );
}
