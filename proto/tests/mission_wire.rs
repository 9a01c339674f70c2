//! Mission microservice messages on the wire: what we encode decodes in the `mavlink` crate (an
//! independent codec from common.xml) with the fields and scalings the spec gives (degE7 for
//! global x/y, m x 1e4 for local, floats in the legacy MISSION_ITEM), and frames the crate writes
//! (MAVLink 1 and 2, both item messages) translate into the same `MissionItem`.

#![allow(
    deprecated,
    reason = "the mavlink crate marks MISSION_ITEM / MISSION_REQUEST deprecated; the vehicle still speaks them to legacy clients and these tests compare against them"
)]

mod common;

use common::{encode, mav_v1, mav_v2, one, oracle};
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

fn dec(msg: &Outbound) -> mc::MavMessage {
    let mut v = oracle(&encode(US, 1, msg));
    assert_eq!(v.len(), 1, "crate rejected {msg:?}");
    v.pop().unwrap().1
}

fn wp() -> MissionItem {
    MissionItem {
        seq: 4,
        frame: mav_frame::GLOBAL_RELATIVE_ALT_INT,
        command: 16,
        current: false,
        autocontinue: true,
        params: [2.0, 0.5, 0.0, 90.0],
        x: 47.397_742_1,
        y: -8.545_594_9,
        z: 12.5,
        mission_type: 0,
    }
}

#[test]
fn mission_item_int_scales_and_round_trips_exactly() {
    let it = wp();
    let msg = Outbound::MissionItem {
        item: it,
        int: true,
        target: Target {
            system: 255,
            component: 190,
        },
    };
    let mc::MavMessage::MISSION_ITEM_INT(m) = dec(&msg) else {
        panic!()
    };
    assert_eq!(
        (m.x, m.y, m.z, m.seq, m.command as u16, m.frame as u8),
        (473_977_421, -85_455_949, 12.5, 4, 16, 6)
    );
    assert_eq!(
        (m.param1, m.param2, m.param4, m.current, m.autocontinue),
        (2.0, 0.5, 90.0, 0, 1)
    );
    assert_eq!((m.target_system, m.target_component), (255, 190));
    // Our own frame back through translate: identical item.
    let back = translate(
        &one(&encode(
            GCS.sysid,
            GCS.compid,
            &Outbound::MissionItem {
                item: it,
                int: true,
                target: TO_US,
            },
        )),
        US,
    );
    assert_eq!(
        back,
        Ok(Inbound::MissionItem {
            source: GCS,
            item: it,
            int: true
        })
    );
    // Local frame: metres x 1e4.
    let local = MissionItem {
        frame: mav_frame::LOCAL_NED,
        x: 10.25,
        y: -3.5,
        z: -5.0,
        ..it
    };
    let mc::MavMessage::MISSION_ITEM_INT(m) = dec(&Outbound::MissionItem {
        item: local,
        int: true,
        target: TO_US,
    }) else {
        panic!()
    };
    assert_eq!((m.x, m.y), (102_500, -35_000));
    // Boundary: the largest latitude and longitude survive the scaling.
    for (x, y) in [(90.0, 180.0), (-90.0, -180.0), (0.000_000_1, -0.000_000_1)] {
        let e = MissionItem { x, y, ..it };
        let back = translate(
            &one(&encode(
                GCS.sysid,
                GCS.compid,
                &Outbound::MissionItem {
                    item: e,
                    int: true,
                    target: TO_US,
                },
            )),
            US,
        );
        assert_eq!(
            back,
            Ok(Inbound::MissionItem {
                source: GCS,
                item: e,
                int: true
            })
        );
    }
}

#[test]
fn legacy_mission_item_carries_floats() {
    let it = MissionItem {
        frame: mav_frame::GLOBAL_RELATIVE_ALT,
        x: 47.25,
        y: 8.5,
        ..wp()
    };
    let mc::MavMessage::MISSION_ITEM(m) = dec(&Outbound::MissionItem {
        item: it,
        int: false,
        target: TO_US,
    }) else {
        panic!()
    };
    assert_eq!(
        (m.x, m.y, m.z, m.frame as u8, m.seq),
        (47.25, 8.5, 12.5, 3, 4)
    );
}

#[test]
fn requests_current_reached_and_count_decode_in_the_crate() {
    let mc::MavMessage::MISSION_REQUEST_INT(r) = dec(&Outbound::MissionRequest {
        seq: 7,
        mission_type: 0,
        int: true,
        target: TO_US,
    }) else {
        panic!()
    };
    assert_eq!((r.seq, r.target_system, r.target_component), (7, US, 1));
    let mc::MavMessage::MISSION_REQUEST(r) = dec(&Outbound::MissionRequest {
        seq: 2,
        mission_type: 0,
        int: false,
        target: TO_US,
    }) else {
        panic!()
    };
    assert_eq!(r.seq, 2);
    let mc::MavMessage::MISSION_CURRENT(c) = dec(&Outbound::MissionCurrent {
        seq: 3,
        total: 6,
        state: 3,
    }) else {
        panic!()
    };
    assert_eq!(c.seq, 3);
    // total and mission_state are v2 extensions at bytes 2..5 (the crate here reads only seq).
    let bytes = encode(
        US,
        1,
        &Outbound::MissionCurrent {
            seq: 3,
            total: 6,
            state: 3,
        },
    );
    assert_eq!(&bytes[10..15], &[3, 0, 6, 0, 3]);
    let mc::MavMessage::MISSION_ITEM_REACHED(r) = dec(&Outbound::MissionItemReached { seq: 5 })
    else {
        panic!()
    };
    assert_eq!(r.seq, 5);
    let mc::MavMessage::MISSION_SET_CURRENT(s) = dec(&Outbound::MissionSetCurrent {
        seq: 1,
        target: TO_US,
    }) else {
        panic!()
    };
    assert_eq!((s.seq, s.target_system), (1, US));
}

#[test]
fn ground_side_messages_translate() {
    let tr = |m: &Outbound| translate(&one(&encode(GCS.sysid, GCS.compid, m)), US);
    assert_eq!(
        tr(&Outbound::MissionCount {
            count: 6,
            mission_type: 2,
            target: TO_US
        }),
        Ok(Inbound::MissionCount {
            source: GCS,
            count: 6,
            mission_type: 2
        })
    );
    assert_eq!(
        tr(&Outbound::MissionRequest {
            seq: 3,
            mission_type: 1,
            int: false,
            target: TO_US
        }),
        Ok(Inbound::MissionRequest {
            source: GCS,
            seq: 3,
            mission_type: 1,
            int: false
        })
    );
    assert_eq!(
        tr(&Outbound::MissionSetCurrent {
            seq: 2,
            target: TO_US
        }),
        Ok(Inbound::MissionSetCurrent {
            source: GCS,
            seq: 2
        })
    );
    // Addressed elsewhere: not for us.
    assert_eq!(
        tr(&Outbound::MissionCount {
            count: 1,
            mission_type: 0,
            target: Target {
                system: 9,
                component: 1
            }
        }),
        Err(Rejected::NotForUs)
    );
    let cmd = |id: u16, p1: f32| Outbound::CommandLong {
        target: TO_US,
        command: id,
        confirmation: 0,
        params: [p1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    };
    let c = |r: Result<Inbound, Rejected>| match r {
        Ok(Inbound::Command(c)) => Ok(c.command),
        Ok(other) => panic!("{other:?}"),
        Err(e) => Err(e),
    };
    assert_eq!(c(tr(&cmd(20, 0.0))), Ok(Command::ReturnToLaunch));
    assert_eq!(
        c(tr(&cmd(300, 0.0))),
        Ok(Command::MissionStart { first: 0 })
    );
    assert_eq!(
        c(tr(&cmd(300, 2.0))),
        Ok(Command::MissionStart { first: 2 })
    );
    assert_eq!(
        c(tr(&cmd(224, 3.0))),
        Ok(Command::SetMissionCurrent { seq: 3 })
    );
    assert!(matches!(
        c(tr(&cmd(224, 1.5))),
        Err(Rejected::BadCommand {
            field: "param1",
            ..
        })
    ));
    assert!(matches!(
        c(tr(&cmd(224, -1.0))),
        Err(Rejected::BadCommand { .. })
    ));
}

#[test]
fn items_written_by_the_mavlink_crate_v1_and_v2() {
    let int = mc::MavMessage::MISSION_ITEM_INT(mc::MISSION_ITEM_INT_DATA {
        param1: 1.0,
        param2: 2.0,
        x: 473_977_420,
        y: 85_455_940,
        z: 10.0,
        seq: 1,
        command: mc::MavCmd::MAV_CMD_NAV_WAYPOINT,
        target_system: US,
        target_component: 1,
        frame: mc::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        current: 0,
        autocontinue: 1,
        ..Default::default()
    });
    let legacy = mc::MavMessage::MISSION_ITEM(mc::MISSION_ITEM_DATA {
        param1: 1.0,
        param2: 2.0,
        x: 47.397_742,
        y: 8.545_594,
        z: 10.0,
        seq: 1,
        command: mc::MavCmd::MAV_CMD_NAV_WAYPOINT,
        target_system: US,
        target_component: 1,
        frame: mc::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        current: 0,
        autocontinue: 1,
        ..Default::default()
    });
    for bytes in [mav_v1(255, 190, 0, &int), mav_v2(255, 190, 0, &int)] {
        let Ok(Inbound::MissionItem {
            item, int: true, ..
        }) = translate(&one(&bytes), US)
        else {
            panic!()
        };
        assert_eq!(
            (item.x, item.y, item.z, item.frame, item.seq, item.command),
            (47.397_742, 8.545_594, 10.0, 6, 1, 16)
        );
        assert_eq!(item.params, [1.0, 2.0, 0.0, 0.0]);
    }
    for bytes in [mav_v1(255, 190, 0, &legacy), mav_v2(255, 190, 0, &legacy)] {
        let Ok(Inbound::MissionItem {
            item, int: false, ..
        }) = translate(&one(&bytes), US)
        else {
            panic!()
        };
        assert_eq!(
            (item.x, item.y, item.frame),
            (f64::from(47.397_742f32), f64::from(8.545_594f32), 3)
        );
    }
}
