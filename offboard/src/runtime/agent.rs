//! Per-agent deployment (`offboard run SCENARIO --agent k`): one process per agent, flying only
//! its own vehicle with its own share of (19), reading only its neighbours' telemetry over
//! MAVLink, so a fleet can be spread over machines and MAVLink routers.
//!
//! Wiring of agent i (scenario `[deployment]`, defaults for one machine):
//! - its vehicle's API link (`vehicle`, default `udpin:127.0.0.1:` api_base_port + i, as the
//!   central runner) ends in a small built-in router (`Relay`): every datagram from the vehicle
//!   goes, unmodified (sysid, sequence numbers and signatures kept: what mavlink-router does on a
//!   companion computer), to this process's fleet link and to each `forward` address (default:
//!   the neighbours' `listen` addresses); what the fleet link sends goes back to the vehicle;
//! - its neighbours' telemetry arrives on `listen` (default `udpin:127.0.0.1:` 15540 + i), one
//!   socket for all of them, told apart by sysid (neighbour j is sysid j + 1). A `udpout:`
//!   listen address subscribes to a router instead (a 1 Hz heartbeat makes it send).
//!
//! The vehicle is armed, taken off, put in OFFBOARD and landed by the central runner's own code
//! (`prepare` and `land` of the SITL runtime); the control loop is the central one,
//! [`crate::closed_loop::run_with_plant_for`] with `only = Some(i)`: the same supervisor and the same (19)
//! ([`crate::control::controller::AgentController::step`]) stepped for agent i alone.
//!
//! Time: every agent runs the scenario's phase schedule from one common epoch, `--start-at
//! UNIX_SECONDS` (the same for all; clocks synchronised, e.g. NTP, across machines), or without
//! it from the moment its own vehicle and all its neighbours are seen armed in OFFBOARD (agents
//! then start within about a heartbeat period of each other). An agent ready only after the
//! epoch joins late, at the scenario time the others have reached.
//!
//! Faults: a neighbour whose telemetry stops is stale, then dropped, exactly as in the central
//! runner ([`crate::closed_loop::Supervisor`]), but in this agent's view only: Property 1 is re-checked on
//! the graph without the agents *this* process dropped (it cannot see the others); if it fails,
//! this vehicle holds where it is until the end. Other agents decide for themselves.

use super::sitl::{land, prepare, print_events, runtime, with_wall_floors, FleetPlant, Source};
use crate::closed_loop::{run_with_plant_for, RunError, Trace};
use crate::report::{
    self,
    agent::{agent_check_failures, agent_phase_summaries, AgentSummary, NeighbourSummary},
};
use crate::runtime::fleet::{Endpoint, Fleet, FleetConfig, Monitor, VehicleEndpoint};
use crate::scenario::{PlantKind, Scenario};
// Neighbour j is sysid j + 1 in the central runner's numbering, wrapping as sitl does.
use proto::vehicle_sysid as sysid;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::str::FromStr as _;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tokio::net::UdpSocket;
use tokio::task::JoinHandle;

/// How long (wall) past the common end an agent holds its vehicle before landing it: longer
/// than a neighbour on a loaded host lags behind its own last tick.
const END_GRACE: Duration = Duration::from_secs(1);
/// How long an agent waits for its own vehicle and its neighbours to be in OFFBOARD (wall).
const READY_TIMEOUT: Duration = Duration::from_secs(90);

/// What the command line gives an agent process.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AgentOptions {
    /// 0-based agent index (the command line's `--agent k` is 1-based).
    pub agent: usize,
    /// `--connect ADDR`: this agent's vehicle link (overrides `deployment.agents.vehicle`).
    pub connect: Option<String>,
    /// `--start-at UNIX_SECONDS`: the common epoch of scenario time 0.
    pub start_at_unix_s: Option<f64>,
    /// Where the vehicle's `.tlog` goes.
    pub tlog_dir: Option<PathBuf>,
}

/// The 0-based index of command-line agent `k` (1-based), or why not.
///
/// # Errors
/// A message naming the flag, the value and the valid range.
pub fn agent_index(scn: &Scenario, k: i64) -> Result<usize, String> {
    let n = scn.agents();
    per_agent_fits(scn)?;
    match usize::try_from(k) {
        Ok(k) if (1..=n).contains(&k) => Ok(k - 1),
        _ => Err(format!(
            "--agent {k}: {} has agents 1..={n} (agent k is sysid k)",
            scn.file.display()
        )),
    }
}

/// Most agents the per-agent deployment can tell apart: neighbours share one socket and are
/// known by sysid (agent k is sysid k), and sysids 1..=254 do not repeat only up to here.
pub const MAX_PER_AGENT: usize = 254;

/// Refuses a scenario whose agents' sysids would repeat ([`MAX_PER_AGENT`]).
///
/// # Errors
/// A message naming the scenario, its agent count and what to do instead.
pub fn per_agent_fits(scn: &Scenario) -> Result<(), String> {
    let n = scn.agents();
    if n > MAX_PER_AGENT {
        return Err(format!(
            "{} has {n} agents: the per-agent deployment tells neighbours apart by sysid (agent k is sysid k), \
             which repeats past {MAX_PER_AGENT}; fly it with the central runner (offboard run without --agent / --agents-local)",
            scn.file.display()
        ));
    }
    Ok(())
}

/// What one neighbour looked like from this agent.
#[derive(Debug, Clone, PartialEq)]
pub struct NeighbourReport {
    /// 0-based.
    pub agent: usize,
    /// The neighbour's sysid.
    pub sysid: u8,
    /// Its telemetry arrived.
    pub heard: bool,
    /// Frames of it received.
    pub telemetry_received: u64,
}

/// Result of one agent process's flight.
#[derive(Debug, Clone)]
pub struct AgentRun {
    /// 0-based.
    pub agent: usize,
    /// The agent's logged run.
    pub trace: Trace,
    /// What each neighbour looked like.
    pub neighbours: Vec<NeighbourReport>,
    /// Setpoint and command frames sent to its own vehicle.
    pub setpoints_sent: u64,
    /// Messages received from its own vehicle.
    pub telemetry_received: u64,
    /// Datagrams of its own vehicle forwarded (to all forward addresses together).
    pub datagrams_forwarded: u64,
    /// Its vehicle's endpoint.
    pub vehicle: String,
    /// Where it listened for neighbours.
    pub listen: String,
    /// Where it forwarded its vehicle's telemetry.
    pub forward: Vec<String>,
    /// The epoch of scenario time 0 (UNIX seconds) and how late this agent joined (scenario s).
    pub start_epoch_unix_s: f64,
    /// Scenario time it joined at (s).
    pub joined_at_s: f64,
}

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The built-in router between the vehicle and this process (see the module docs).
struct Relay {
    /// Where the fleet link sends (it is a `udpout` to here).
    inner: SocketAddr,
    forwarded: Arc<AtomicU64>,
    tasks: Vec<JoinHandle<()>>,
}

impl Drop for Relay {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Relay {
    async fn start(vehicle: Endpoint, forward: Vec<SocketAddr>) -> std::io::Result<Relay> {
        let (bind, peer0) = (vehicle.bind_addr(), vehicle.remote());
        let outer = Arc::new(UdpSocket::bind(bind).await?);
        let inner = Arc::new(UdpSocket::bind(SocketAddr::from(([127, 0, 0, 1], 0))).await?);
        // Forwarded datagrams leave from their own socket, so whatever the receivers send back
        // (a monitor's heartbeat) is never taken for the vehicle.
        let fwd = Arc::new(UdpSocket::bind(SocketAddr::from(([0, 0, 0, 0], 0))).await?);
        let vehicle_peer = Arc::new(Mutex::new(peer0));
        let fleet_peer: Arc<Mutex<Option<SocketAddr>>> = Arc::default();
        let forwarded = Arc::new(AtomicU64::new(0));
        let inner_addr = inner.local_addr()?;
        let up = {
            let (outer, inner, fwd, vp, fp, count) = (
                outer.clone(),
                inner.clone(),
                fwd.clone(),
                vehicle_peer.clone(),
                fleet_peer.clone(),
                forwarded.clone(),
            );
            tokio::spawn(async move {
                let mut buf = vec![0u8; 65536];
                loop {
                    let (n, from) = match outer.recv_from(&mut buf).await {
                        Ok(r) => r,
                        Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => continue,
                        Err(e) => {
                            tracing::warn!("relay: vehicle socket: {e}");
                            break;
                        }
                    };
                    *lock(&vp) = Some(from);
                    let to_fleet = *lock(&fp);
                    if let Some(p) = to_fleet {
                        let _ = inner.send_to(&buf[..n], p).await;
                    }
                    for a in &forward {
                        if fwd.send_to(&buf[..n], a).await.is_ok() {
                            count.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                }
            })
        };
        let down = {
            let (outer, inner, vp, fp) = (
                outer.clone(),
                inner.clone(),
                vehicle_peer.clone(),
                fleet_peer.clone(),
            );
            tokio::spawn(async move {
                let mut buf = vec![0u8; 65536];
                loop {
                    let (n, from) = match inner.recv_from(&mut buf).await {
                        Ok(r) => r,
                        Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => continue,
                        Err(_) => break,
                    };
                    *lock(&fp) = Some(from);
                    let to_vehicle = *lock(&vp);
                    if let Some(p) = to_vehicle {
                        let _ = outer.send_to(&buf[..n], p).await;
                    }
                }
            })
        };
        let drain = tokio::spawn(async move {
            let mut buf = vec![0u8; 2048];
            loop {
                if let Err(e) = fwd.recv_from(&mut buf).await {
                    if e.kind() != std::io::ErrorKind::ConnectionRefused {
                        break;
                    }
                }
            }
        });
        Ok(Relay {
            inner: inner_addr,
            forwarded,
            tasks: vec![up, down, drain],
        })
    }
}

/// Fly agent `opts.agent` of a SITL scenario (see the module docs).
///
/// # Errors
/// [`RunError::Setup`] for a bad address, a port in use, vehicles not heard or an epoch long
/// past; [`RunError::Fleet`] when the vehicle refuses a command.
pub fn run_agent(
    scn: &Scenario,
    opts: &AgentOptions,
    progress: &mut dyn FnMut(f64, f64),
) -> Result<AgentRun, RunError> {
    let PlantKind::Sitl(spec) = &scn.plant.kind else {
        return Err(RunError::Setup(format!(
            "--agent: {} has a linear plant; per-agent deployment flies plant.kind = \"sitl\"",
            scn.file.display()
        )));
    };
    per_agent_fits(scn).map_err(|e| RunError::Setup(format!("--agent: {e}")))?;
    let n = scn.agents();
    let i = opts.agent;
    let dep = scn.deployment.agents.get(i).ok_or_else(|| {
        RunError::Setup(format!("--agent {}: the scenario has {n} agents", i + 1))
    })?;
    // Checked before anything flies (the wait would also overflow the clock).
    if let Some(t) = opts.start_at_unix_s {
        if !(t - unix_now()).is_finite() || t - unix_now() > 86_400.0 {
            return Err(RunError::Setup(format!("agent {}: --start-at {t} is more than a day ahead (UNIX seconds, e.g. $(($(date +%s) + 20)))", i + 1)));
        }
    }
    let scn = &with_wall_floors(scn);
    let vehicle = opts
        .connect
        .clone()
        .or_else(|| dep.vehicle.clone())
        .unwrap_or_else(|| format!("udpin:127.0.0.1:{}", usize::from(spec.api_base_port) + i));
    let vehicle_ep = Endpoint::from_str(&vehicle)
        .map_err(|e| RunError::Setup(format!("agent {} vehicle link: {e}", i + 1)))?;
    let listen_ep = Endpoint::from_str(&dep.listen)
        .map_err(|e| RunError::Setup(format!("deployment.agents (agent {}).listen: {e}", i + 1)))?;
    let forward: Vec<SocketAddr> = dep
        .forward
        .iter()
        .map(|s| proto::endpoint::parse_remote(s))
        .collect::<Result<_, _>>()
        .map_err(|e| {
            RunError::Setup(format!("deployment.agents (agent {}).forward: {e}", i + 1))
        })?;
    let neighbours: Vec<usize> = scn.graph.neighbours(i).iter().map(|&(j, _)| j).collect();

    let rt = runtime()?;
    let relay = rt
        .block_on(Relay::start(vehicle_ep, forward))
        .map_err(|e| RunError::Setup(format!("agent {} vehicle link {vehicle}: {e}", i + 1)))?;
    let mut config = FleetConfig::with_vehicles(vec![VehicleEndpoint {
        endpoint: Endpoint::Connect(relay.inner),
        sysid: Some(sysid(i)),
    }]);
    config.tlog_dir = opts.tlog_dir.clone();
    // The same set-up requests as the central runner's (`prepare`), so the same tries.
    config.command_tries = spec.command_tries;
    let fleet = rt
        .block_on(Fleet::connect(config))
        .map_err(|e| RunError::Setup(e.to_string()))?;
    let monitor = rt
        .block_on(Monitor::bind(listen_ep))
        .map_err(|e| RunError::Setup(format!("agent {} listen {}: {e}", i + 1, dep.listen)))?;

    prepare(&rt, &fleet, scn, spec, &[i])?;
    // Wait until every neighbour is seen armed in OFFBOARD (their agents are doing the same).
    let ready = |m: &Monitor| {
        let views = m.views();
        neighbours.iter().all(|&j| {
            views.iter().any(|v| {
                v.sysid == sysid(j) && v.armed && v.mode == Some(proto::FlightMode::Offboard)
            })
        })
    };
    let waited = Instant::now();
    while !ready(&monitor) {
        if waited.elapsed() > READY_TIMEOUT {
            tracing::warn!(
                "offboard: agent {}: not every neighbour was seen in OFFBOARD within {} s on {}; starting anyway (the silent ones will be dropped)",
                i + 1,
                READY_TIMEOUT.as_secs(),
                dep.listen
            );
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // The common epoch: scenario time 0 at start_at (wall), or now.
    let now_unix = unix_now();
    let epoch = opts.start_at_unix_s.unwrap_or(now_unix);
    let rate = scn.controller.rate_hz;
    let (start, t0) = if epoch >= now_unix {
        if opts.start_at_unix_s.is_some() {
            tracing::info!(
                "offboard: agent {}: ready, {:.2} s before the common start",
                i + 1,
                epoch - now_unix
            );
        }
        (
            Instant::now() + Duration::from_secs_f64(epoch - now_unix),
            0.0,
        )
    } else {
        let late = (now_unix - epoch) * scn.speedup;
        let t0 = (late * rate).ceil() / rate;
        if t0 >= scn.duration_s {
            // The vehicle is already armed in OFFBOARD (prepare): bring it down before refusing.
            let landed = land(&rt, &fleet, scn, &[]);
            fleet.flush_tlogs();
            return Err(RunError::Setup(format!(
                "agent {}: --start-at {epoch} was {:.1} s ago: the scenario ({} s at speed-up {}) is already over{}",
                i + 1,
                now_unix - epoch,
                scn.duration_s,
                scn.speedup,
                landed.err().map_or(String::new(), |e| format!(" (landing: {e})"))
            )));
        }
        tracing::warn!(
            "offboard: agent {}: ready {:.2} s after the common start: joining at t = {t0:.2} s",
            i + 1,
            now_unix - epoch
        );
        (Instant::now(), t0)
    };
    let sources: Vec<Source> = (0..n)
        .map(|k| {
            if k == i {
                Source::Fleet(0)
            } else if neighbours.contains(&k) {
                Source::Neighbour(sysid(k))
            } else {
                Source::Unread
            }
        })
        .collect();
    let mut trace = {
        let mut plant = FleetPlant::new(&fleet, Some(&monitor), sources, start, t0, scn.speedup);
        run_with_plant_for(scn, &mut plant, "sitl-agent", t0, Some(i), progress)
    };
    print_events(&trace);
    let lost_self: Vec<usize> = if trace.lost.iter().any(|l| l.agent == i) {
        vec![0]
    } else {
        vec![]
    };
    // Every agent flies its last tick at the common end (scenario time duration_s, wall
    // start + (duration_s - t0) / speed-up). Landing at once would let a neighbour still at its
    // own last tick see this vehicle leave OFFBOARD and count it lost; the vehicle holds its
    // last setpoint (the fleet's pose stream) for END_GRACE past the common end first.
    if trace.completed {
        let end = start
            + Duration::from_secs_f64(((scn.duration_s - t0) / scn.speedup).max(0.0))
            + END_GRACE;
        if let Some(wait) = end.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
    }
    if let Err(e) = land(&rt, &fleet, scn, &lost_self) {
        let msg = format!("landing: {e}");
        trace.failure = Some(match trace.failure.take() {
            Some(f) => format!("{f}; {msg}"),
            None => msg,
        });
    }
    let own = fleet.view(0);
    let heard = monitor.views();
    fleet.flush_tlogs();
    let neighbours = neighbours
        .iter()
        .map(|&j| {
            let v = heard.iter().find(|v| v.sysid == sysid(j));
            NeighbourReport {
                agent: j,
                sysid: sysid(j),
                heard: v.is_some(),
                telemetry_received: v.map_or(0, |v| v.rx_count),
            }
        })
        .collect();
    trace.setpoints_sent = own.tx_count;
    trace.telemetry_received = own.rx_count;
    let datagrams_forwarded = relay.forwarded.load(Ordering::Relaxed);
    drop(fleet);
    drop(relay);
    // The fleet link names its one vehicle's log vehicle-1.tlog: give it the agent's number.
    if let (Some(dir), true) = (&opts.tlog_dir, i > 0) {
        let _ = std::fs::rename(
            dir.join("vehicle-1.tlog"),
            dir.join(format!("vehicle-{}.tlog", i + 1)),
        );
    }
    Ok(AgentRun {
        agent: i,
        setpoints_sent: own.tx_count,
        telemetry_received: own.rx_count,
        trace,
        neighbours,
        datagrams_forwarded,
        vehicle,
        listen: dep.listen.clone(),
        forward: dep.forward.clone(),
        start_epoch_unix_s: epoch,
        joined_at_s: t0,
    })
}

/// The agent's `summary.json` ([`AgentSummary`]): its errors per phase, its neighbours, its
/// own checks ([`agent_check_failures`]: the run completed, nobody was lost in its view, and
/// each phase it flew ended within `checks.final_max_error_m`).
pub fn agent_summary(scn: &Scenario, run: &AgentRun, wall_time_s: f64) -> AgentSummary {
    let i = run.agent;
    let phases = agent_phase_summaries(scn, &run.trace, i);
    let failures = agent_check_failures(scn, &run.trace, &phases);
    AgentSummary {
        scenario: scn.name.clone(),
        plant: "sitl",
        deployment: "per-agent",
        agent: i + 1,
        sysid: sysid(i),
        agents: scn.agents(),
        beta: scn.controller.beta,
        vehicle: run.vehicle.clone(),
        listen: run.listen.clone(),
        forward: run.forward.clone(),
        start_epoch_unix_s: run.start_epoch_unix_s,
        joined_at_s: run.joined_at_s,
        phases,
        neighbours: run
            .neighbours
            .iter()
            .map(|nb| NeighbourSummary {
                agent: nb.agent + 1,
                sysid: nb.sysid,
                heard: nb.heard,
                telemetry_received: nb.telemetry_received,
            })
            .collect(),
        setpoints_sent: run.setpoints_sent,
        telemetry_received: run.telemetry_received,
        datagrams_forwarded: run.datagrams_forwarded,
        completed: run.trace.completed,
        failure: run.trace.failure.clone(),
        lost_agents: report::lost_agent_summaries(&run.trace),
        graph_events: report::graph_event_summaries(&run.trace),
        sim_time_s: run.trace.sim_time_s,
        wall_time_s,
        checks_passed: failures.is_empty(),
        check_failures: failures,
    }
}

/// Write `summary.json` and `telemetry.csv` (this agent's rows only, the central runner's
/// columns) into `dir`.
///
/// # Errors
/// I/O errors.
pub fn write_agent_outputs(
    scn: &Scenario,
    run: &AgentRun,
    summary: &AgentSummary,
    dir: &Path,
) -> std::io::Result<()> {
    report::write_summary_json(summary, &dir.join("summary.json"))?;
    report::write_agent_telemetry_csv(scn, &run.trace, run.agent, &dir.join("telemetry.csv"))
}

/// One agent child of [`launch_local`]: its exit code (None: killed by a signal) and where its
/// results and log are.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalAgent {
    /// Agent index (0-based).
    pub agent: usize,
    /// Exit code, `None` when a signal ended it.
    pub exit_code: Option<i32>,
    /// Its results folder.
    pub out_dir: PathBuf,
    /// Its log file.
    pub log: PathBuf,
}

/// The one-machine launcher (`offboard run SCENARIO --agents-local`): start the scenario's
/// `sitl` fleet as the central runner does, then one `offboard run SCENARIO --agent k
/// --start-at T` child per agent (this executable), T = now + `start_delay_s`, each writing
/// into `out/agent-k/` and its log into `out/agent-k.log`; wait for all of them.
///
/// # Errors
/// [`RunError::Setup`] when `sitl` or a child cannot be started.
pub fn launch_local(
    scn: &Scenario,
    scenario_path: &Path,
    sitl: &super::sitl::SitlOptions,
    out: &Path,
    start_delay_s: f64,
) -> Result<Vec<LocalAgent>, RunError> {
    let PlantKind::Sitl(spec) = &scn.plant.kind else {
        return Err(RunError::Setup(format!(
            "--agents-local: {} has a linear plant",
            scn.file.display()
        )));
    };
    per_agent_fits(scn).map_err(|e| RunError::Setup(format!("--agents-local: {e}")))?;
    let _sitl = super::sitl::start_sitl(
        &super::sitl::find_binary(sitl, spec)?,
        scn,
        spec,
        spec.ulog.then_some(out),
    )?;
    let exe = std::env::current_exe()
        .map_err(|e| RunError::Setup(format!("cannot locate offboard: {e}")))?;
    let start_at = unix_now() + start_delay_s;
    let mut children: Vec<(usize, std::process::Child, PathBuf, PathBuf)> = Vec::new();
    for i in 0..scn.agents() {
        let dir = out.join(format!("agent-{}", i + 1));
        let log = out.join(format!("agent-{}.log", i + 1));
        std::fs::create_dir_all(&dir)
            .map_err(|e| RunError::Setup(format!("{}: {e}", dir.display())))?;
        let file = std::fs::File::create(&log)
            .map_err(|e| RunError::Setup(format!("{}: {e}", log.display())))?;
        let err = file
            .try_clone()
            .map_err(|e| RunError::Setup(format!("{}: {e}", log.display())))?;
        let child = std::process::Command::new(&exe)
            .arg("run")
            .arg(scenario_path)
            .args([
                "--agent",
                &(i + 1).to_string(),
                "--start-at",
                &format!("{start_at:.3}"),
                "--speedup",
                &scn.speedup.to_string(),
            ])
            .arg("--out")
            .arg(&dir)
            .stdin(std::process::Stdio::null())
            .stdout(file)
            .stderr(err)
            .spawn();
        let child = match child {
            Ok(c) => c,
            Err(e) => {
                // Not one agent without the others: stop those already started.
                for (_, c, _, _) in &mut children {
                    let _ = c.kill();
                    let _ = c.wait();
                }
                return Err(RunError::Setup(format!(
                    "cannot start agent {}: {e}",
                    i + 1
                )));
            }
        };
        children.push((i, child, dir, log));
    }
    let mut done = Vec::new();
    for (agent, mut child, out_dir, log) in children {
        let exit_code = child.wait().ok().and_then(|s| s.code());
        done.push(LocalAgent {
            agent,
            exit_code,
            out_dir,
            log,
        });
    }
    Ok(done)
}
