//! A minimal fake vehicle for the fleet tests, built on `proto` only: streams HEARTBEAT,
//! LOCAL_POSITION_NED, ATTITUDE, EXTENDED_SYS_STATE at 50 Hz, answers commands and params, and
//! records what it received. Behaviour knobs let tests drop commands or refuse them.
#![allow(
    dead_code,
    reason = "helpers shared by several test files; each file uses a part of them"
)]

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use proto::*;
use tokio::net::UdpSocket;

#[derive(Debug, Default)]
pub struct MockState {
    pub mode: Option<FlightMode>,
    pub armed: bool,
    pub p_n: [f64; 3],
    pub commands: Vec<(u16, u8)>,
    pub position_targets: Vec<PositionTarget>,
    pub attitude_targets: Vec<AttitudeTarget>,
    pub last_setpoint: Option<Instant>,
    pub peer_heartbeats: Vec<(u8, u8, u8)>,
    pub params: Vec<(String, ParamValue)>,
    /// Commands to ignore before answering (exercises the resend).
    pub drop_commands: usize,
    /// Answer every command with this result instead of the normal handling.
    pub force_result: Option<CommandResult>,
    /// Send IN_PROGRESS once before the final ACK.
    pub in_progress_first: bool,
    pub statustext: Option<String>,
    /// Sign outgoing frames and require signed incoming ones (except PX4's allow-list).
    pub signing_key: Option<[u8; 32]>,
    /// Incoming frames refused by the signing check.
    pub rejected_signing: usize,
    /// Incoming frames that carried a valid signature.
    pub signed_rx: usize,
}

pub struct Mock {
    pub state: Arc<Mutex<MockState>>,
    pub addr: SocketAddr,
    task: tokio::task::JoinHandle<()>,
}

impl Drop for Mock {
    fn drop(&mut self) {
        self.task.abort();
    }
}

pub async fn spawn(sysid: u8, fleet_addr: SocketAddr, init: MockState) -> Mock {
    let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let addr = sock.local_addr().unwrap();
    let state = Arc::new(Mutex::new(init));
    let st = state.clone();
    let task = tokio::spawn(async move {
        let mut enc = Encoder::new(sysid, 1);
        let key = st.lock().unwrap().signing_key;
        let mut verifier = key.map(|k| Verifier::new(SigningKey::from_bytes(k), false));
        if let Some(k) = key {
            enc.set_signer(Some(Signer::new(SigningKey::from_bytes(k), 0, 0)));
        }
        let now_us = || {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_micros() as u64
        };
        let mut tick = tokio::time::interval(Duration::from_millis(20));
        let mut buf = vec![0u8; 2048];
        let mut t_ms = 0u32;
        loop {
            tokio::select! {
                _ = tick.tick() => {
                    t_ms += 20;
                    enc.set_time_unix_usec(now_us());
                    let mut out = Vec::new();
                    let (mode, armed, p_n, text) = {
                        let mut s = st.lock().unwrap();
                        (s.mode, s.armed, s.p_n, s.statustext.take())
                    };
                    if let Some(mode) = mode {
                        enc.encode(&Outbound::Heartbeat(VehicleHeartbeat { mode, armed, system_status: SystemStatus::Standby }), &mut out);
                    }
                    enc.encode(&Outbound::LocalPositionNed(LocalPosition { time_boot_ms: t_ms, p_n, v_n: [0.0; 3] }), &mut out);
                    enc.encode(&Outbound::Attitude(AttitudeEuler { time_boot_ms: t_ms, euler: [0.0, 0.0, 0.5], w_b: [0.0; 3] }), &mut out);
                    enc.encode(&Outbound::ExtendedSysState { landed_state: if armed { LandedState::InAir } else { LandedState::OnGround } }, &mut out);
                    if let Some(text) = text {
                        enc.encode(&Outbound::StatusText { severity: Severity::Warning, text }, &mut out);
                    }
                    let _ = sock.send_to(&out, fleet_addr).await;
                }
                r = sock.recv_from(&mut buf) => {
                    let Ok((n, from)) = r else { continue };
                    let mut frames = Vec::new();
                    let mut stats = RxStats::default();
                    parse_datagram(&buf[..n], &mut frames, &mut stats);
                    let mut out = Vec::new();
                    enc.set_time_unix_usec(now_us());
                    for f in &frames {
                        if let Some(v) = verifier.as_mut() {
                            if v.check(f, now_us()).is_err() {
                                st.lock().unwrap().rejected_signing += 1;
                                continue;
                            }
                            if f.header.signed() {
                                st.lock().unwrap().signed_rx += 1;
                            }
                        }
                        handle(&st, &mut enc, f, sysid, &mut out);
                    }
                    if !out.is_empty() {
                        let _ = sock.send_to(&out, from).await;
                    }
                }
            }
        }
    });
    Mock { state, addr, task }
}

fn handle(st: &Arc<Mutex<MockState>>, enc: &mut Encoder, f: &Frame, sysid: u8, out: &mut Vec<u8>) {
    let mut s = st.lock().unwrap();
    match translate(f, sysid) {
        Ok(Inbound::Heartbeat {
            source, mav_type, ..
        }) => s
            .peer_heartbeats
            .push((source.sysid, source.compid, mav_type)),
        Ok(Inbound::PositionTarget { target, .. }) => {
            s.position_targets.push(target);
            s.last_setpoint = Some(Instant::now());
        }
        Ok(Inbound::AttitudeTarget { target, .. }) => s.attitude_targets.push(target),
        Ok(Inbound::Command(c)) => {
            s.commands.push((c.command_id, 0));
            if s.drop_commands > 0 {
                s.drop_commands -= 1;
                return;
            }
            if s.in_progress_first {
                s.in_progress_first = false;
                enc.encode(&ack(c, CommandResult::InProgress), out);
            }
            let result = match (s.force_result, c.command) {
                (Some(r), _) => r,
                (None, Command::ArmDisarm { arm, .. }) => {
                    s.armed = arm;
                    CommandResult::Accepted
                }
                (None, Command::SetMode { main, sub }) => match FlightMode::from_px4(main, sub) {
                    Some(FlightMode::Offboard)
                        if s.last_setpoint
                            .is_none_or(|t| t.elapsed() > Duration::from_secs(1)) =>
                    {
                        CommandResult::TemporarilyRejected
                    }
                    Some(m) => {
                        s.mode = Some(m);
                        CommandResult::Accepted
                    }
                    None => CommandResult::Denied,
                },
                (None, Command::Takeoff { .. }) => {
                    s.mode = Some(FlightMode::AutoTakeoff);
                    CommandResult::Accepted
                }
                (None, Command::Land) => {
                    s.mode = Some(FlightMode::AutoLand);
                    CommandResult::Accepted
                }
                (None, Command::SetMessageInterval { .. }) => CommandResult::Accepted,
                _ => CommandResult::Unsupported,
            };
            enc.encode(&ack(c, result), out);
        }
        Ok(Inbound::ParamSet { name, value, .. }) => {
            // Refuse negative values: echo the current one (the protocol's "failed write").
            let cur = s.params.iter().position(|p| p.0 == name);
            let accepted = value.as_f64() >= 0.0;
            let v = match (cur, accepted) {
                (Some(k), true) => {
                    s.params[k].1 = value;
                    value
                }
                (Some(k), false) => s.params[k].1,
                (None, _) => return,
            };
            enc.encode(
                &Outbound::ParamValue {
                    name,
                    value: v,
                    count: 1,
                    index: 0,
                },
                out,
            );
        }
        Ok(Inbound::ParamRequestRead {
            name: Some(name), ..
        }) => {
            if let Some(p) = s.params.iter().find(|p| p.0 == name) {
                enc.encode(
                    &Outbound::ParamValue {
                        name: p.0.clone(),
                        value: p.1,
                        count: 1,
                        index: 0,
                    },
                    out,
                );
            }
        }
        _ => {}
    }
}

fn ack(c: CommandRequest, result: CommandResult) -> Outbound {
    Outbound::CommandAck {
        command: c.command_id,
        result,
        target_system: c.source.sysid,
        target_component: c.source.compid,
    }
}
