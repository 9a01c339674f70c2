//! The autopilot's pure wire bridge, with no socket: PARAM_REQUEST_READ by name and by index,
//! PARAM_REQUEST_LIST, PARAM_SET (accepted, refused, unknown), PING and TIMESYNC requests and
//! replies, the mission count replies (download of an empty and of an uploaded plan, upload of
//! zero items), commands with their ACK and one-shot reply, refused frames.

mod autopilot_common;

use autopilot_common::Harness;
use proto::types::{
    mav_frame, mission_result, mission_type, Command, CommandRequest, CommandResult, MissionItem,
    ParamValue, Severity, Source, Target,
};
use proto::wire::{ids, Inbound, Outbound, Rejected};
use sitl::autopilot::bridge::{on_inbound, on_rejected, Action, InboundCtx};
use sitl::autopilot::Config;

const GCS: Source = Source {
    sysid: 255,
    compid: 190,
};
const TO_GCS: Target = Target {
    system: 255,
    component: 190,
};
const LINK: usize = 1;

fn ctx(h: &Harness) -> InboundCtx {
    InboundCtx {
        link: LINK,
        t: h.t,
        mission_clock_s: h.t,
        nav: h.nav,
        vehicle_index: 6,
    }
}

fn handle(h: &mut Harness, msg: Inbound) -> Vec<Action> {
    let c = ctx(h);
    let mut out = Vec::new();
    on_inbound(&mut h.ap, msg, &c, &mut out);
    out
}

fn read(h: &mut Harness, name: Option<&str>, index: i16) -> Vec<Action> {
    handle(
        h,
        Inbound::ParamRequestRead {
            source: GCS,
            name: name.map(str::to_string),
            index,
        },
    )
}

fn param_value(name: &str, value: ParamValue, count: usize, index: usize) -> Outbound {
    Outbound::ParamValue {
        name: name.to_string(),
        value,
        count: count as u16,
        index: index as u16,
    }
}

fn send(msg: Outbound) -> Action {
    Action::Send { link: LINK, msg }
}

#[test]
fn param_read_by_name_and_by_index() {
    let mut h = Harness::new(Config::default());
    let n = h.ap.params().len();
    let i = h.ap.params().index_of("MIS_TAKEOFF_ALT").unwrap();
    let v = h.ap.params().get(i).unwrap().1;
    assert_eq!(
        v,
        ParamValue::Real32(Config::default().ap.takeoff_alt as f32)
    );
    let want = vec![send(param_value("MIS_TAKEOFF_ALT", v, n, i))];
    // index -1: by name.
    assert_eq!(read(&mut h, Some("MIS_TAKEOFF_ALT"), -1), want);
    // index >= 0: by index, whatever the name field says.
    assert_eq!(read(&mut h, None, i as i16), want);
    assert_eq!(read(&mut h, Some("NO_SUCH"), i as i16), want);
    // The last index and one past it.
    let (last, lv) = h.ap.params().get(n - 1).unwrap();
    let last = last.to_string();
    assert_eq!(
        read(&mut h, None, (n - 1) as i16),
        vec![send(param_value(&last, lv, n, n - 1))]
    );
    let not_found = |name: &str| {
        vec![send(Outbound::StatusText {
            severity: Severity::Warning,
            text: format!("Param not found: {name}"),
        })]
    };
    assert_eq!(read(&mut h, None, n as i16), not_found("?"));
    assert_eq!(read(&mut h, Some("NO_SUCH"), -1), not_found("NO_SUCH"));
}

#[test]
fn param_list_sends_every_parameter_in_order_on_the_asking_link() {
    let mut h = Harness::new(Config::default());
    let n = h.ap.params().len();
    let out = handle(&mut h, Inbound::ParamRequestList { source: GCS });
    assert_eq!(out.len(), n);
    for (k, a) in out.iter().enumerate() {
        let (name, value) = h.ap.params().get(k).unwrap();
        assert_eq!(*a, send(param_value(name, value, n, k)));
    }
}

#[test]
fn param_write_by_name_is_applied_announced_and_read_back_by_index() {
    let mut h = Harness::new(Config::default());
    let n = h.ap.params().len();
    let i = h.ap.params().index_of("MIS_TAKEOFF_ALT").unwrap();
    let set = |value| Inbound::ParamSet {
        source: GCS,
        name: "MIS_TAKEOFF_ALT".to_string(),
        value,
    };
    let out = handle(&mut h, set(ParamValue::Real32(4.5)));
    let new = param_value("MIS_TAKEOFF_ALT", ParamValue::Real32(4.5), n, i);
    assert!(
        matches!(&out[..], [Action::ParamChanged(c), Action::Announce(m)] if c.index == i && *m == new),
        "{out:?}"
    );
    assert_eq!(h.ap.config().ap.takeoff_alt, 4.5);
    assert_eq!(read(&mut h, None, i as i16), vec![send(new.clone())]);
    // A refused write changes nothing: the old value is echoed, the reason announced.
    let out = handle(&mut h, set(ParamValue::Real32(-1.0)));
    assert!(
        matches!(&out[..], [Action::Announce(m), Action::Announce(Outbound::StatusText { text, .. })]
            if *m == new && text.starts_with("Param set refused")),
        "{out:?}"
    );
    assert_eq!(h.ap.config().ap.takeoff_alt, 4.5);
    // An unknown name: only the refusal.
    let out = handle(
        &mut h,
        Inbound::ParamSet {
            source: GCS,
            name: "NO_SUCH".to_string(),
            value: ParamValue::Int32(1),
        },
    );
    assert!(
        matches!(&out[..], [Action::Announce(Outbound::StatusText { text, .. })] if text.contains("NO_SUCH")),
        "{out:?}"
    );
}

#[test]
fn ping_requests_are_answered_and_replies_are_not() {
    let mut h = Harness::new(Config::default());
    let ping = |target_system| Inbound::Ping {
        source: GCS,
        seq: 42,
        time_usec: 123_456,
        target_system,
        target_component: 0,
    };
    assert_eq!(
        handle(&mut h, ping(0)),
        vec![send(Outbound::Ping {
            time_usec: 123_456,
            seq: 42,
            target: TO_GCS
        })]
    );
    // Addressed to someone: it is a reply to a ping, not a request.
    assert_eq!(handle(&mut h, ping(7)), vec![]);
}

#[test]
fn timesync_requests_are_answered_with_sim_time_in_ns() {
    let mut h = Harness::new(Config::default());
    h.run(0.25);
    let t = h.t;
    let out = handle(
        &mut h,
        Inbound::Timesync {
            source: GCS,
            tc1: 0,
            ts1: 987,
        },
    );
    assert_eq!(
        out,
        vec![send(Outbound::Timesync {
            tc1: (t * 1e9) as i64,
            ts1: 987,
            target: TO_GCS
        })]
    );
    assert!((t - 0.75).abs() < 1e-9, "{t}");
    // tc1 != 0 is someone's answer: nothing to send.
    let out = handle(
        &mut h,
        Inbound::Timesync {
            source: GCS,
            tc1: 5,
            ts1: 987,
        },
    );
    assert_eq!(out, vec![]);
}

fn waypoint(seq: u16, lat: f64, lon: f64) -> MissionItem {
    MissionItem {
        seq,
        frame: mav_frame::GLOBAL_RELATIVE_ALT_INT,
        command: proto::wire::ids::cmd::NAV_WAYPOINT,
        current: seq == 0,
        autocontinue: true,
        params: [0.0; 4],
        x: lat,
        y: lon,
        z: 5.0,
        mission_type: mission_type::MISSION,
    }
}

fn sent_to_gcs(out: &[Action]) -> Vec<Outbound> {
    out.iter()
        .filter_map(|a| match a {
            Action::Send { link: LINK, msg } => Some(msg.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn mission_count_replies() {
    let mut h = Harness::new(Config::default());
    let list = Inbound::MissionRequestList {
        source: GCS,
        mission_type: mission_type::MISSION,
    };
    // An empty plan downloads as MISSION_COUNT 0 (and nothing follows).
    assert_eq!(
        sent_to_gcs(&handle(&mut h, list.clone())),
        vec![Outbound::MissionCount {
            count: 0,
            mission_type: mission_type::MISSION,
            target: TO_GCS
        }]
    );
    // Uploading a count of 0 clears the plan: MISSION_ACK ACCEPTED at once.
    let count = |count| Inbound::MissionCount {
        source: GCS,
        count,
        mission_type: mission_type::MISSION,
    };
    assert_eq!(
        sent_to_gcs(&handle(&mut h, count(0))),
        vec![Outbound::MissionAck {
            result: mission_result::ACCEPTED,
            mission_type: mission_type::MISSION,
            target: TO_GCS
        }]
    );
    // A two-item upload: MISSION_REQUEST for 0, then 1, then the ACK.
    let out = sent_to_gcs(&handle(&mut h, count(2)));
    assert!(
        matches!(
            &out[..],
            [Outbound::MissionRequest {
                seq: 0,
                target: TO_GCS,
                ..
            }]
        ),
        "{out:?}"
    );
    let home = autopilot_common::home();
    for seq in 0..2u16 {
        let item = waypoint(seq, home.lat_deg + 1e-5 * f64::from(seq), home.lon_deg);
        let out = sent_to_gcs(&handle(
            &mut h,
            Inbound::MissionItem {
                source: GCS,
                item,
                int: true,
            },
        ));
        if seq == 0 {
            assert!(
                matches!(&out[..], [Outbound::MissionRequest { seq: 1, .. }]),
                "{out:?}"
            );
        } else {
            assert_eq!(
                out,
                vec![Outbound::MissionAck {
                    result: mission_result::ACCEPTED,
                    mission_type: mission_type::MISSION,
                    target: TO_GCS
                }]
            );
        }
    }
    // The stored plan now downloads as MISSION_COUNT 2.
    let out = sent_to_gcs(&handle(&mut h, list));
    assert!(
        matches!(
            &out[..],
            [Outbound::MissionCount {
                count: 2,
                target: TO_GCS,
                ..
            }]
        ),
        "{out:?}"
    );
}

fn command(h: &mut Harness, command_id: u16, command: Command) -> Vec<Action> {
    handle(
        h,
        Inbound::Command(CommandRequest {
            source: GCS,
            command_id,
            command,
        }),
    )
}

#[test]
fn commands_are_acked_on_their_link_with_the_one_shot_after() {
    let mut h = Harness::new(Config::default());
    let ack = |command, result| {
        send(Outbound::CommandAck {
            command,
            result,
            target_system: 255,
            target_component: 190,
        })
    };
    let arm = Command::ArmDisarm {
        arm: true,
        force: false,
    };
    let out = command(&mut h, ids::cmd::COMPONENT_ARM_DISARM, arm);
    assert_eq!(
        out,
        vec![
            ack(ids::cmd::COMPONENT_ARM_DISARM, CommandResult::Accepted),
            Action::SyncArmed
        ]
    );
    assert!(h.ap.commander().armed());
    let out = command(
        &mut h,
        ids::cmd::REQUEST_MESSAGE,
        Command::RequestMessage {
            message_id: ids::AUTOPILOT_VERSION,
            param2: 0.0,
        },
    );
    assert!(
        matches!(&out[..], [a, Action::Send { link: LINK, msg: Outbound::AutopilotVersion(v) }, Action::SyncArmed]
            if *a == ack(ids::cmd::REQUEST_MESSAGE, CommandResult::Accepted)
            && v.uid == 0x7417_0000_0000_0006),
        "{out:?}"
    );
    let out = command(
        &mut h,
        ids::cmd::REQUEST_MESSAGE,
        Command::RequestMessage {
            message_id: ids::HOME_POSITION,
            param2: 0.0,
        },
    );
    assert!(
        matches!(
            &out[..],
            [_, Action::SendStream { link: LINK, .. }, Action::SyncArmed]
        ),
        "{out:?}"
    );
    let out = command(&mut h, 31_000, Command::Unsupported);
    assert_eq!(
        out,
        vec![ack(31_000, CommandResult::Unsupported), Action::SyncArmed]
    );
}

#[test]
fn refused_frames_and_the_lockstep_clock() {
    let mut h = Harness::new(Config::default());
    let mut out = Vec::new();
    let bad = Rejected::BadCommand {
        source: GCS,
        command_id: ids::cmd::COMPONENT_ARM_DISARM,
        field: "param1",
        value: 3.0,
    };
    on_rejected(&mut h.ap, LINK, &bad, &mut out);
    assert_eq!(
        out,
        vec![send(Outbound::CommandAck {
            command: ids::cmd::COMPONENT_ARM_DISARM,
            result: CommandResult::Denied,
            target_system: 255,
            target_component: 190,
        })]
    );
    out.clear();
    on_rejected(
        &mut h.ap,
        LINK,
        &Rejected::NonFinite { field: "x" },
        &mut out,
    );
    on_rejected(&mut h.ap, LINK, &Rejected::NotForUs, &mut out);
    assert_eq!(out, vec![]);
    let st = handle(
        &mut h,
        Inbound::SystemTime {
            source: GCS,
            time_unix_usec: 0,
            time_boot_ms: 1500,
        },
    );
    assert_eq!(
        st,
        vec![Action::SystemTime {
            link: LINK,
            source: GCS,
            time_boot_ms: 1500
        }]
    );
}
