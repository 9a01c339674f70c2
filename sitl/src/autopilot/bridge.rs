//! The autopilot's side of the wire, pure: one translated inbound message (or refusal) and the
//! time in, the replies to send and the state changes the runtime must carry out, as data
//! ([`Action`]s). The runtime (`runtime::vehicle`) only moves bytes around it: it parses,
//! calls [`on_inbound`] / [`on_rejected`], and executes the actions in order (building a
//! [`Stream`] frame from the plant state, sending on a link, applying a changed parameter to the
//! plant). Every protocol decision (which parameter a PARAM_REQUEST_READ names, what a mission
//! message answers, whether a PING or TIMESYNC is a request to answer) is made here, so unit
//! tests exercise it with no socket (sitl/tests/autopilot_bridge.rs).
//!
//! ```
//! use sitl::autopilot::bridge::{on_inbound, Action, InboundCtx};
//! use sitl::autopilot::{Autopilot, Config, Home, NavInput};
//! use proto::types::Source;
//! use proto::wire::{Inbound, Outbound};
//! let home = Home { p_n: [0.0; 3], yaw: 0.0, lat_deg: 47.0, lon_deg: 8.0, alt_amsl_m: 488.0 };
//! let nav = NavInput { on_ground: true, ..NavInput::default() };
//! let mut ap = Autopilot::new(Config::default(), home, &nav, 2, 0.0);
//! let ctx = InboundCtx { link: 1, t: 2.0, mission_clock_s: 2.0, nav, vehicle_index: 0 };
//! let mut out = Vec::new();
//! let gcs = Source { sysid: 255, compid: 190 };
//! on_inbound(&mut ap, Inbound::Timesync { source: gcs, tc1: 0, ts1: 7 }, &ctx, &mut out);
//! assert!(matches!(&out[..], [Action::Send { link: 1, msg: Outbound::Timesync { tc1: 2_000_000_000, ts1: 7, .. } }]));
//! ```

use super::{Autopilot, Event, MissionMsg, NavInput, OneShot, ParamChange, SetpointReject, Stream};
use proto::types::{AutopilotVersion, Severity, Source, Target};
use proto::wire::{Inbound, Outbound, Rejected};

/// What one inbound message needs besides the autopilot: where and when it arrived.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InboundCtx {
    /// The link it came on (replies go back on it).
    pub link: usize,
    /// Sim time, s.
    pub t: f64,
    /// The mission protocol's clock, s: wall-clock time since the vehicle started, because its
    /// retries and timeouts are the ground station's patience, whatever the speed-up.
    pub mission_clock_s: f64,
    /// The vehicle's navigation state (the estimate).
    pub nav: NavInput,
    /// The vehicle's 0-based index (its AUTOPILOT_VERSION uid).
    pub vehicle_index: usize,
}

/// One thing for the runtime to do, in the order given.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Send `msg` on `link`.
    Send {
        /// The link index (0 API, 1 GCS).
        link: usize,
        /// The message.
        msg: Outbound,
    },
    /// Send `msg` on every link (an announcement: PARAM_VALUE of a change, STATUSTEXT, mission
    /// progress). The runtime also logs it in the ULog where PX4 does.
    Announce(Outbound),
    /// Build the telemetry frame of `stream` from the plant state and send it on `link`.
    SendStream {
        /// The link index.
        link: usize,
        /// The stream whose frame to build.
        stream: Stream,
    },
    /// Build the telemetry frame of `stream` and send it on every link.
    AnnounceStream(Stream),
    /// The commander's armed state may have changed: mirror it into the plant.
    SyncArmed,
    /// A parameter changed: re-apply its group to the plant, the link faults, and log it.
    ParamChanged(ParamChange),
    /// SYSTEM_TIME from `source` on `link`: the lockstep master's clock (ignored without
    /// `--lockstep`).
    SystemTime {
        /// The link it came on.
        link: usize,
        /// Its sender.
        source: Source,
        /// The sender's time since boot (ms): the granted sim time.
        time_boot_ms: u32,
    },
}

/// A reply addressed to the sender of a request.
fn to(source: Source) -> Target {
    Target {
        system: source.sysid,
        component: source.compid,
    }
}

/// PARAM_VALUE of parameter `index` (`None` past the table's end).
fn param_value(ap: &Autopilot, index: usize) -> Option<Outbound> {
    let count = ap.params().len() as u16;
    ap.params()
        .get(index)
        .map(|(name, value)| Outbound::ParamValue {
            name: name.to_string(),
            value,
            count,
            index: index as u16,
        })
}

/// Handles one translated inbound message: autopilot state changes happen on `ap`, what the
/// runtime must do is appended to `out`.
pub fn on_inbound(ap: &mut Autopilot, msg: Inbound, ctx: &InboundCtx, out: &mut Vec<Action>) {
    let (link, t, nav) = (ctx.link, ctx.t, &ctx.nav);
    match msg {
        Inbound::Command(req) => {
            let reply = ap.handle_command(t, link, &req.command, nav);
            out.push(Action::Send {
                link,
                msg: Outbound::CommandAck {
                    command: req.command_id,
                    result: reply.result,
                    target_system: req.source.sysid,
                    target_component: req.source.compid,
                },
            });
            match reply.then {
                Some(OneShot::Stream(stream)) => out.push(Action::SendStream { link, stream }),
                Some(OneShot::AutopilotVersion) => out.push(Action::Send {
                    link,
                    msg: Outbound::AutopilotVersion(AutopilotVersion::tiltswarm(
                        0x7417_0000_0000_0000 | ctx.vehicle_index as u64,
                    )),
                }),
                Some(OneShot::MessageInterval {
                    message_id,
                    interval_us,
                }) => out.push(Action::Send {
                    link,
                    msg: Outbound::MessageInterval {
                        message_id: message_id.min(u32::from(u16::MAX)) as u16,
                        interval_us: interval_us.clamp(i64::from(i32::MIN), i64::from(i32::MAX))
                            as i32,
                    },
                }),
                None => {}
            }
            out.push(Action::SyncArmed);
        }
        // SET_MODE has no ACK; the heartbeat shows the outcome.
        Inbound::SetMode { custom_mode, .. } => {
            let _ = ap.set_mode_message(t, custom_mode, nav);
        }
        Inbound::PositionTarget { frame, target, .. } => {
            let _ = ap.on_position_target(t, frame, &target, nav);
        }
        Inbound::AttitudeTarget { target, .. } => {
            let _ = ap.on_attitude_target(t, &target);
        }
        Inbound::ParamRequestList { .. } => {
            out.extend(
                (0..ap.params().len())
                    .filter_map(|i| param_value(ap, i).map(|msg| Action::Send { link, msg })),
            );
        }
        Inbound::ParamRequestRead { name, index, .. } => {
            // index -1 reads by name (MAVLink's PARAM_REQUEST_READ rule); otherwise by index.
            let i = if index < 0 {
                name.as_deref().and_then(|n| ap.params().index_of(n))
            } else {
                Some(index as usize).filter(|i| *i < ap.params().len())
            };
            match i.and_then(|i| param_value(ap, i)) {
                Some(msg) => out.push(Action::Send { link, msg }),
                None => out.push(Action::Send {
                    link,
                    msg: Outbound::StatusText {
                        severity: Severity::Warning,
                        text: format!("Param not found: {}", name.as_deref().unwrap_or("?")),
                    },
                }),
            }
        }
        Inbound::ParamSet { name, value, .. } => {
            let (index, change) = ap.param_set(&name, value);
            if let Some(c) = change {
                out.push(Action::ParamChanged(c));
            }
            // Echoed on every link, the new value or (refused) the old one: the devguide's
            // PARAM_VALUE on any change, and the ground station's confirmation.
            if let Some(msg) = index.and_then(|i| param_value(ap, i)) {
                out.push(Action::Announce(msg));
            }
            event_actions(ap, out);
        }
        Inbound::MissionRequestList {
            source,
            mission_type,
        } => {
            ap.mission_mut()
                .on_request_list(ctx.mission_clock_s, link, source, mission_type);
            mission_actions(ap, t, nav, out);
        }
        Inbound::MissionClearAll {
            source,
            mission_type,
        } => {
            ap.mission_mut().on_clear_all(link, source, mission_type);
            mission_actions(ap, t, nav, out);
        }
        Inbound::MissionAck {
            source,
            result,
            mission_type,
        } => {
            ap.mission_mut()
                .on_ack(ctx.mission_clock_s, link, source, result, mission_type);
            mission_actions(ap, t, nav, out);
        }
        Inbound::MissionCount {
            source,
            count,
            mission_type,
        } => {
            ap.mission_mut()
                .on_count(ctx.mission_clock_s, link, source, count, mission_type);
            mission_actions(ap, t, nav, out);
        }
        Inbound::MissionItem { source, item, int } => {
            ap.mission_mut()
                .on_item(ctx.mission_clock_s, link, source, &item, int);
            mission_actions(ap, t, nav, out);
        }
        Inbound::MissionRequest {
            source,
            seq,
            mission_type,
            int,
        } => {
            ap.mission_mut()
                .on_request(ctx.mission_clock_s, link, source, seq, mission_type, int);
            mission_actions(ap, t, nav, out);
        }
        Inbound::MissionSetCurrent { seq, .. } => {
            ap.set_mission_current(seq);
            mission_actions(ap, t, nav, out);
            event_actions(ap, out);
        }
        Inbound::Ping {
            source,
            seq,
            time_usec,
            target_system,
            ..
        } => {
            // target_system 0 is a request (answered to its sender); anything else is a reply
            // to someone's request (MAVLink PING protocol).
            if target_system == 0 {
                out.push(Action::Send {
                    link,
                    msg: Outbound::Ping {
                        time_usec,
                        seq,
                        target: to(source),
                    },
                });
            }
        }
        Inbound::Timesync { source, tc1, ts1 } => {
            // tc1 0 is a request: answered with our clock (sim time, ns) in tc1, ts1 echoed.
            if tc1 == 0 {
                out.push(Action::Send {
                    link,
                    msg: Outbound::Timesync {
                        tc1: (t * 1e9) as i64,
                        ts1,
                        target: to(source),
                    },
                });
            }
        }
        Inbound::SystemTime {
            source,
            time_boot_ms,
            ..
        } => out.push(Action::SystemTime {
            link,
            source,
            time_boot_ms,
        }),
        // A GCS heartbeat on any link feeds the data-link-loss detector (COM_DL_LOSS_T).
        Inbound::Heartbeat { mav_type, .. } => ap.on_heartbeat(t, link, mav_type),
        // SETUP_SIGNING is ignored on every link, signed or not: the key comes only from
        // --signing-key (a key sent over UDP would travel in clear text; §8.1 wants a secure
        // link, and the tlog never records it).
        Inbound::SetupSigning { .. } | Inbound::Other(_) => {}
    }
}

/// Handles one refused frame: a malformed command is still answered (COMMAND_ACK DENIED on the
/// link it came on), a refused setpoint is counted by the autopilot; the rest is dropped.
pub fn on_rejected(ap: &mut Autopilot, link: usize, r: &Rejected, out: &mut Vec<Action>) {
    if let Some((source, command, result)) = r.command_ack() {
        out.push(Action::Send {
            link,
            msg: Outbound::CommandAck {
                command,
                result,
                target_system: source.sysid,
                target_component: source.compid,
            },
        });
        return;
    }
    match r {
        Rejected::NonFinite { .. } => ap.note_rejected_setpoint(SetpointReject::NonFinite),
        Rejected::OutOfRange { .. } => ap.note_rejected_setpoint(SetpointReject::OutOfRange),
        _ => {}
    }
}

/// What the mission protocol asked for (each reply on the link its partner used), after a
/// completed upload is handed to the commander; then mission progress, announced on every link.
pub fn mission_actions(ap: &mut Autopilot, t: f64, nav: &NavInput, out: &mut Vec<Action>) {
    ap.apply_plan_changes(t, nav);
    for r in ap.mission_mut().take_replies() {
        let target = to(r.to);
        let msg = match r.msg {
            MissionMsg::Count {
                count,
                mission_type,
            } => Outbound::MissionCount {
                count,
                mission_type,
                target,
            },
            MissionMsg::Request {
                seq,
                mission_type,
                int,
            } => Outbound::MissionRequest {
                seq,
                mission_type,
                int,
                target,
            },
            MissionMsg::Item { item, int } => Outbound::MissionItem { item, int, target },
            MissionMsg::Ack {
                result,
                mission_type,
            } => Outbound::MissionAck {
                result,
                mission_type,
                target,
            },
            MissionMsg::Text(text) => Outbound::StatusText {
                severity: Severity::Critical,
                text,
            },
        };
        out.push(Action::Send { link: r.link, msg });
    }
    for seq in ap.take_reached() {
        out.push(Action::Announce(Outbound::MissionItemReached { seq }));
    }
    if ap.take_mission_current_changed() {
        out.push(Action::AnnounceStream(Stream::MissionCurrent));
    }
}

/// The autopilot's pending events, each a STATUSTEXT on every link.
pub fn event_actions(ap: &mut Autopilot, out: &mut Vec<Action>) {
    for e in ap.take_events() {
        let Event::StatusText { severity, text } = e;
        out.push(Action::Announce(Outbound::StatusText { severity, text }));
    }
}
