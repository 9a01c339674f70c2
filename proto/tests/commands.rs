//! COMMAND_LONG / COMMAND_INT translation: addressing (target 0 or own, component 0 or 1), NaN/0
//! tolerance, DO_SET_MODE as p2/p3 and as a packed custom_mode, force values, legacy requests,
//! unknown commands kept (to be ACKed UNSUPPORTED), invalid params rejected with an ACK to send.

mod common;

use common::{encode, one};
use proto::*;

const US: u8 = 2;

fn long(ts: u8, tc: u8, command: u16, params: [f32; 7]) -> Result<Inbound, Rejected> {
    let m = Outbound::CommandLong {
        target: Target {
            system: ts,
            component: tc,
        },
        command,
        confirmation: 0,
        params,
    };
    translate(&one(&encode(255, 190, &m)), US)
}

fn cmd(command: u16, params: [f32; 7]) -> Result<Command, Rejected> {
    match long(US, 1, command, params)? {
        Inbound::Command(c) => {
            assert_eq!(c.command_id, command);
            assert_eq!(
                c.source,
                Source {
                    sysid: 255,
                    compid: 190
                }
            );
            Ok(c.command)
        }
        other => panic!("{other:?}"),
    }
}

const N: f32 = f32::NAN;

#[test]
fn addressing() {
    let p = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    for (ts, tc, ok) in [
        (US, 1, true),
        (0, 0, true),
        (US, 0, true),
        (0, 1, true),
        (US + 1, 1, false),
        (US, 2, false),
        (US, 190, false),
    ] {
        let r = long(ts, tc, 400, p);
        assert_eq!(r.is_ok(), ok, "target ({ts},{tc}): {r:?}");
        if !ok {
            assert_eq!(r, Err(Rejected::NotForUs));
        }
    }
}

#[test]
fn arm_disarm_force_and_nan_tolerance() {
    assert_eq!(
        cmd(400, [1.0, N, N, N, N, N, N]),
        Ok(Command::ArmDisarm {
            arm: true,
            force: false
        })
    );
    assert_eq!(
        cmd(400, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Ok(Command::ArmDisarm {
            arm: false,
            force: false
        })
    );
    assert_eq!(
        cmd(400, [0.0, 21196.0, N, N, N, N, N]),
        Ok(Command::ArmDisarm {
            arm: false,
            force: true
        })
    );
    assert_eq!(
        cmd(400, [1.0, 2989.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Ok(Command::ArmDisarm {
            arm: true,
            force: true
        })
    );
    assert_eq!(
        cmd(400, [1.0, 21195.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Ok(Command::ArmDisarm {
            arm: true,
            force: false
        })
    );
    // p1 must be exactly 0 or 1; anything else is DENIED (with the ACK details).
    for bad in [N, 0.5, 2.0] {
        let r = cmd(400, [bad, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let Err(e) = r else { panic!("{r:?}") };
        assert_eq!(
            e.command_ack(),
            Some((
                Source {
                    sysid: 255,
                    compid: 190
                },
                400,
                CommandResult::Denied
            ))
        );
    }
}

#[test]
fn set_mode_forms() {
    // MAVSDK / pymavlink: p1 = 1 (custom), p2 = main, p3 = sub; unused params NaN or 0.
    assert_eq!(
        cmd(176, [1.0, 6.0, 0.0, N, N, N, N]),
        Ok(Command::SetMode { main: 6, sub: 0 })
    );
    assert_eq!(
        cmd(176, [1.0, 6.0, N, N, N, N, N]),
        Ok(Command::SetMode { main: 6, sub: 0 })
    );
    assert_eq!(
        cmd(176, [1.0, 4.0, 6.0, 0.0, 0.0, 0.0, 0.0]),
        Ok(Command::SetMode { main: 4, sub: 6 })
    );
    assert_eq!(
        cmd(176, [157.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Ok(Command::SetMode { main: 3, sub: 0 })
    );
    // Packed 32-bit custom_mode in p2 (QGC's APM path): AUTO.LAND = 0x06040000.
    assert_eq!(
        cmd(176, [1.0, 100925440.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Ok(Command::SetMode { main: 4, sub: 6 })
    );
    assert_eq!(
        cmd(176, [1.0, 393216.0, N, N, N, N, N]),
        Ok(Command::SetMode { main: 6, sub: 0 })
    );
    // The boundary between the forms: 255 is a main mode number, 256 a packed value.
    assert_eq!(
        cmd(176, [1.0, 255.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Ok(Command::SetMode { main: 255, sub: 0 })
    );
    assert_eq!(
        cmd(176, [1.0, 256.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Ok(Command::SetMode { main: 0, sub: 0 })
    );
    for bad in [N, -1.0, 6.5, f32::INFINITY] {
        assert!(matches!(
            cmd(176, [1.0, bad, 0.0, 0.0, 0.0, 0.0, 0.0]),
            Err(Rejected::BadCommand {
                field: "param2",
                ..
            })
        ));
    }
    assert!(matches!(
        cmd(176, [1.0, 4.0, 300.0, 0.0, 0.0, 0.0, 0.0]),
        Err(Rejected::BadCommand {
            field: "param3",
            ..
        })
    ));
}

#[test]
fn takeoff_land_intervals_requests() {
    assert_eq!(
        cmd(22, [N, N, N, N, N, N, N]),
        Ok(Command::Takeoff { alt_amsl_m: None })
    );
    assert_eq!(
        cmd(22, [0.0, 0.0, 0.0, N, 0.0, 0.0, 510.5]),
        Ok(Command::Takeoff {
            alt_amsl_m: Some(510.5)
        })
    );
    assert_eq!(cmd(21, [0.0, 0.0, 0.0, N, N, N, N]), Ok(Command::Land));
    assert_eq!(
        cmd(511, [32.0, 20000.0, N, N, N, N, N]),
        Ok(Command::SetMessageInterval {
            message_id: 32,
            interval_us: 20000
        })
    );
    assert_eq!(
        cmd(511, [0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Ok(Command::SetMessageInterval {
            message_id: 0,
            interval_us: -1
        })
    );
    assert!(matches!(
        cmd(511, [32.0, -2.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Err(Rejected::BadCommand {
            field: "param2",
            ..
        })
    ));
    assert_eq!(
        cmd(510, [245.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Ok(Command::GetMessageInterval { message_id: 245 })
    );
    assert_eq!(
        cmd(512, [242.0, N, N, N, N, N, N]),
        Ok(Command::RequestMessage {
            message_id: 242,
            param2: 0.0
        })
    );
    assert_eq!(
        cmd(512, [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Ok(Command::RequestMessage {
            message_id: 148,
            param2: 0.0
        })
    );
    // Legacy forms map onto REQUEST_MESSAGE.
    assert_eq!(
        cmd(520, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Ok(Command::RequestMessage {
            message_id: 148,
            param2: 0.0
        })
    );
    assert_eq!(
        cmd(410, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Ok(Command::RequestMessage {
            message_id: 242,
            param2: 0.0
        })
    );
}

#[test]
fn unknown_commands_still_translate() {
    // 42006 is no MAV_CMD the common dialect defines (its typed decoder would drop the frame);
    // it must still reach the vehicle to get MAV_RESULT_UNSUPPORTED.
    assert_eq!(cmd(42006, [0.0; 7]), Ok(Command::Unsupported));
    assert_eq!(
        cmd(183, [1.0, 1500.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Ok(Command::Unsupported)
    );
}

#[test]
fn command_int_uses_z_as_altitude() {
    let m = Outbound::CommandInt {
        target: Target {
            system: US,
            component: 1,
        },
        command: 22,
        frame: 6,
        params: [N, N, N, N],
        x: 0,
        y: 0,
        z: f32::NAN,
    };
    let r = translate(&one(&encode(255, 190, &m)), US);
    assert!(
        matches!(
            r,
            Ok(Inbound::Command(CommandRequest {
                command: Command::Takeoff { alt_amsl_m: None },
                ..
            }))
        ),
        "{r:?}"
    );
    let m = Outbound::CommandInt {
        target: Target {
            system: 0,
            component: 0,
        },
        command: 176,
        frame: 0,
        params: [1.0, 6.0, 0.0, 0.0],
        x: 0,
        y: 0,
        z: 0.0,
    };
    let r = translate(&one(&encode(255, 190, &m)), US);
    assert!(
        matches!(
            r,
            Ok(Inbound::Command(CommandRequest {
                command: Command::SetMode { main: 6, sub: 0 },
                ..
            }))
        ),
        "{r:?}"
    );
}
