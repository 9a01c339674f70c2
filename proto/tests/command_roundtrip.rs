//! Typed outbound commands: every encodable [`Command`] sent as COMMAND_LONG and as COMMAND_INT
//! arrives at the vehicle as the same `Command` through parse + `translate`, and the params are
//! the ones PX4 / MAVSDK put on the wire (the `mavlink` crate decodes them as the oracle).

mod common;

use common::{encode, one, oracle};
use mavlink::dialects::common as mc;
use proto::*;

const US: u8 = 4;
const TO_US: Target = Target {
    system: US,
    component: 1,
};

fn all() -> Vec<Command> {
    vec![
        Command::ArmDisarm {
            arm: true,
            force: false,
        },
        Command::ArmDisarm {
            arm: false,
            force: true,
        },
        Command::set_mode(FlightMode::Offboard),
        Command::set_mode(FlightMode::Posctl),
        Command::set_mode(FlightMode::AutoLand),
        Command::Takeoff { alt_amsl_m: None },
        Command::Takeoff {
            alt_amsl_m: Some(490.5),
        },
        Command::Land,
        Command::ReturnToLaunch,
        Command::MissionStart { first: 0 },
        Command::MissionStart { first: 3 },
        Command::SetMissionCurrent { seq: 7 },
        Command::message_rate(ids::ATTITUDE, 50.0),
        Command::message_rate(ids::LOCAL_POSITION_NED, 0.0),
        Command::GetMessageInterval {
            message_id: ids::HEARTBEAT,
        },
        Command::RequestMessage {
            message_id: ids::AUTOPILOT_VERSION,
            param2: 0.0,
        },
    ]
}

fn received(msg: &Outbound) -> CommandRequest {
    match translate(&one(&encode(255, 190, msg)), US) {
        Ok(Inbound::Command(c)) => c,
        other => panic!("{msg:?}: {other:?}"),
    }
}

#[test]
fn every_command_round_trips_as_long_and_int() {
    for c in all() {
        let (id, _) = c.params().unwrap();
        for msg in [
            Outbound::command_long(TO_US, &c).unwrap(),
            Outbound::command_int(TO_US, &c).unwrap(),
        ] {
            let r = received(&msg);
            assert_eq!(r.command_id, id, "{c:?}");
            assert_eq!(r.command, c, "{msg:?}");
        }
    }
}

#[test]
fn unsupported_encodes_to_nothing() {
    assert_eq!(Command::Unsupported.params(), None);
    assert!(Outbound::command_long(TO_US, &Command::Unsupported).is_none());
    assert!(Outbound::command_int(TO_US, &Command::Unsupported).is_none());
}

#[test]
fn params_are_what_px4_clients_send() {
    let long = |c: &Command| {
        let bytes = encode(255, 190, &Outbound::command_long(TO_US, c).unwrap());
        match oracle(&bytes).pop().unwrap().1 {
            mc::MavMessage::COMMAND_LONG(m) => m,
            other => panic!("{other:?}"),
        }
    };
    let m = long(&Command::ArmDisarm {
        arm: true,
        force: true,
    });
    assert_eq!(m.command, mc::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
    assert_eq!((m.param1, m.param2), (1.0, 21196.0));
    assert_eq!(
        (m.target_system, m.target_component, m.confirmation),
        (US, 1, 0)
    );
    // DO_SET_MODE: custom-mode flag, PX4 main 6 (OFFBOARD), sub 0.
    let m = long(&Command::set_mode(FlightMode::Offboard));
    assert_eq!(m.command, mc::MavCmd::MAV_CMD_DO_SET_MODE);
    assert_eq!((m.param1, m.param2, m.param3), (1.0, 6.0, 0.0));
    // AUTO.LAND: main 4, sub 6.
    let m = long(&Command::set_mode(FlightMode::AutoLand));
    assert_eq!((m.param2, m.param3), (4.0, 6.0));
    let m = long(&Command::Takeoff { alt_amsl_m: None });
    assert_eq!(m.command, mc::MavCmd::MAV_CMD_NAV_TAKEOFF);
    assert!(m.param4.is_nan() && m.param7.is_nan());
    let m = long(&Command::Land);
    assert!(m.param4.is_nan() && m.param5.is_nan() && m.param6.is_nan() && m.param7.is_nan());
    // 50 Hz is 20,000 us; rate 0 disables (-1).
    let m = long(&Command::message_rate(ids::ATTITUDE, 50.0));
    assert_eq!(m.command, mc::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL);
    assert_eq!((m.param1, m.param2), (30.0, 20_000.0));
    assert_eq!(long(&Command::message_rate(30, -5.0)).param2, -1.0);
    assert_eq!(long(&Command::message_rate(30, f64::NAN)).param2, -1.0);
}
