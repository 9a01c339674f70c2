//! The runtime side of `plant = "sitl"`: start the `sitl` fleet (or connect to running
//! vehicles), arm, take off, enter OFFBOARD, fly every phase with the discrete controller
//! through the [`Plant`] seam, land and disarm. Sockets and the wall clock live here only.
//!
//! Faults: a vehicle that stops answering or leaves OFFBOARD is handled by the pure
//! [`crate::closed_loop::Supervisor`] (stale, then dropped, Property 1 re-checked); this module reports the
//! link age per vehicle, stops streaming to dropped vehicles, and lands whoever is left.
//!
//! Resume: vehicles found armed and in the air (in the POSCTL / AUTO.LOITER hold of their
//! offboard-loss failsafe, or still in OFFBOARD) are not armed or taken off again: they get a
//! hold setpoint at their current position, then DO_SET_MODE OFFBOARD, and the scenario goes on
//! from `--resume-at S`, or with `--resume` from the scenario time of the last checkpoint the
//! interrupted run wrote (`resume.json` in its output directory, every 0.25 s wall), or from 0.

use crate::closed_loop::{run_with_plant, RunError, Trace};
use crate::plant::{AgentHealth, Plant, PlantError, CHANNELS};
use crate::runtime::fleet::{Endpoint, Fleet, FleetConfig, Monitor, VehicleEndpoint};
use crate::runtime::sitl_process::{find_sitl, SitlProcess};
use crate::scenario::{Scenario, SitlSpec};
use proto::{FlightMode, LandedState, ParamValue, PositionTarget};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::str::FromStr as _;
use std::time::{Duration, Instant};

/// What the command line adds to a SITL scenario.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SitlOptions {
    /// `--sitl PATH` (else the scenario's `plant.sitl.binary`, else beside this executable).
    pub binary: Option<PathBuf>,
    /// `--connect ADDR...`: vehicles already running, one endpoint per agent.
    pub connect: Vec<String>,
    /// Where the per-vehicle `.tlog` files go.
    pub tlog_dir: Option<PathBuf>,
    /// Where the scenario-time checkpoint (`resume.json`) is written during the flight.
    pub checkpoint: Option<PathBuf>,
    /// `--resume`: continue from the time in `checkpoint` (if it exists).
    pub resume: bool,
    /// `--resume-at S`: continue from scenario time S (overrides the checkpoint).
    pub resume_at: Option<f64>,
}

/// Staleness and drop bounds are scenario seconds, but never shorter than these wall times,
/// so a host hiccup at a high speed-up does not drop a healthy vehicle.
const MIN_STALE_WALL_S: f64 = 0.3;
const MIN_DROP_WALL_S: f64 = 1.0;
/// Checkpoint period, wall time.
const CHECKPOINT_EVERY: Duration = Duration::from_millis(250);

/// The scenario time a resumed run starts at (see the module docs).
///
/// # Errors
/// [`RunError::Setup`] for a bad time or an unreadable checkpoint.
pub fn resume_time(scn: &Scenario, opts: &SitlOptions) -> Result<f64, RunError> {
    let t = match (opts.resume_at, opts.resume, &opts.checkpoint) {
        (Some(t), _, _) => t,
        (None, true, Some(path)) => match std::fs::read_to_string(path) {
            Ok(text) => {
                let v: serde_json::Value = serde_json::from_str(&text)
                    .map_err(|e| RunError::Setup(format!("--resume: {}: {e}", path.display())))?;
                v.get("t_s")
                    .and_then(serde_json::Value::as_f64)
                    .ok_or_else(|| {
                        RunError::Setup(format!("--resume: {}: no number `t_s`", path.display()))
                    })?
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => 0.0,
            Err(e) => {
                return Err(RunError::Setup(format!(
                    "--resume: {}: {e}",
                    path.display()
                )))
            }
        },
        _ => 0.0,
    };
    if !(t.is_finite() && t >= 0.0 && t < scn.duration_s) {
        return Err(RunError::Setup(format!(
            "resume time {t} s is outside the scenario [0, {} s) (nothing left to fly)",
            scn.duration_s
        )));
    }
    Ok(t)
}

fn write_checkpoint(path: &Path, scenario: &str, t_s: f64, completed: bool) {
    // Write then rename, so a kill in the middle never leaves half a file.
    let tmp = path.with_extension("json.tmp");
    let text =
        serde_json::json!({ "scenario": scenario, "t_s": t_s, "completed": completed }).to_string();
    if std::fs::write(&tmp, text + "\n").is_ok() {
        let _ = std::fs::rename(&tmp, path);
    }
}

/// Find the `sitl` executable: explicit path, scenario path, or beside `offboard`.
pub(super) fn find_binary(opts: &SitlOptions, spec: &SitlSpec) -> Result<PathBuf, RunError> {
    find_sitl(opts.binary.as_deref().or(spec.binary.as_deref()))
        .map_err(|e| RunError::Setup(e.to_string()))
}

/// `sitl` flags for the scenario's injected link faults: the same loss, latency and jitter on
/// the API and GCS links; none when the links are clean, so sitl keeps its defaults. In lockstep
/// latency and jitter stay out of sitl (they would only be wall time there): the runner delays
/// the setpoints in sim time instead (runner::delay).
fn link_fault_args(spec: &SitlSpec, lockstep: bool) -> Vec<String> {
    let mut a = Vec::new();
    let (latency, jitter) = if lockstep {
        (0.0, 0.0)
    } else {
        (spec.link_latency_ms, spec.link_jitter_ms)
    };
    if spec.link_loss_pct > 0.0 || latency > 0.0 || jitter > 0.0 {
        for link in ["api", "gcs"] {
            a.push(format!("--{link}-loss"));
            a.push(spec.link_loss_pct.to_string());
            a.push(format!("--{link}-latency"));
            a.push(latency.to_string());
            a.push(format!("--{link}-jitter"));
            a.push(jitter.to_string());
        }
    }
    if let Some(seed) = spec.link_fault_seed {
        a.push("--fault-seed".into());
        a.push(seed.to_string());
    }
    a
}

/// Start `sitl --instances N` with the scenario's spawn points, ports and speed-up (and
/// `--ulog ULOG_DIR` when given), and wait for its N READY lines.
pub(super) fn start_sitl(
    binary: &Path,
    scn: &Scenario,
    spec: &SitlSpec,
    ulog_dir: Option<&Path>,
) -> Result<SitlProcess, RunError> {
    let spawn: Vec<String> = scn
        .spawn
        .iter()
        .map(|p| format!("{},{},{}", p[0], p[1], p[2]))
        .collect();
    let mut args: Vec<OsString> = [
        "--instances".into(),
        scn.agents().to_string(),
        "--speedup".into(),
        scn.speedup.to_string(),
        "--spawn".into(),
        spawn.join(";"),
        "--api-base".into(),
        format!("127.0.0.1:{}", spec.api_base_port),
        "--bind-base".into(),
        spec.bind_base_port.to_string(),
        "--gcs-bind-base".into(),
        spec.gcs_bind_base_port.to_string(),
    ]
    .into_iter()
    .chain(link_fault_args(spec, scn.lockstep))
    .chain(
        spec.profile
            .iter()
            .flat_map(|p| ["--profile".to_string(), p.clone()]),
    )
    .map(OsString::from)
    .collect();
    args.extend(signing_args(spec));
    if let Some(d) = ulog_dir {
        args.push("--ulog".into());
        args.push(d.into());
    }
    if scn.lockstep {
        args.push("--lockstep".into());
    }
    if spec.fleet_link {
        // The API links on one socket pair: sitl's at bind_base_port, ours at api_base_port.
        args.push("--fleet-link".into());
        args.push(format!("127.0.0.1:{}", spec.bind_base_port).into());
        args.push("--fleet-remote".into());
        args.push(format!("127.0.0.1:{}", spec.api_base_port).into());
    }
    SitlProcess::start(binary, args, scn.agents()).map_err(|e| RunError::Setup(e.to_string()))
}

/// Where the plant reads agent k's outputs y_k from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Source {
    /// Vehicle `index` of the fleet link: flown (setpoints streamed) and observed.
    Fleet(usize),
    /// A neighbour heard on the monitor socket with this sysid: observed only (per-agent
    /// deployment; its own agent process flies it).
    Neighbour(u8),
    /// Not read by this process's (19) (per-agent deployment: not a neighbour); always fresh.
    Unread,
}

/// The fleet as a [`Plant`]: observe waits for the wall-clock instant of sim time t (at the
/// scenario's speed-up) and returns the latest LOCAL_POSITION_NED / ATTITUDE of every vehicle
/// with its link age; apply streams the setpoints (resent in the background so OFFBOARD never
/// starves) to every fleet vehicle not released. The central runner has every agent on the
/// fleet; an agent process has itself on the fleet and its neighbours on a [`Monitor`].
pub(super) struct FleetPlant<'a> {
    pub fleet: &'a Fleet,
    pub monitor: Option<&'a Monitor>,
    pub sources: Vec<Source>,
    /// Wall instant of scenario time `t0` (a common epoch for agent processes).
    pub start: Instant,
    pub t0: f64,
    pub speedup: f64,
    pub health: Vec<AgentHealth>,
    pub released: Vec<bool>,
    pub checkpoint: Option<(PathBuf, String)>,
    pub last_checkpoint: Option<Instant>,
    /// True poses of the last observe (`None` per agent without HIL_STATE_QUATERNION).
    pub truth: Vec<Option<[f64; CHANNELS]>>,
    /// Lockstep: the fleet instant (ms) of scenario time `t0`; observe(t) advances the fleet's
    /// clock to it + (t - t0) instead of waiting for the wall clock.
    pub lockstep_t0_ms: Option<u32>,
    /// Lockstep with link latency/jitter: each agent's setpoints in flight (sim time, see
    /// [`crate::closed_loop::delay`]) and the control period, ms; empty otherwise.
    pub delays: Vec<crate::closed_loop::delay::SetpointDelay>,
    pub delay_period_ms: f64,
}

impl FleetPlant<'_> {
    pub(super) fn new<'a>(
        fleet: &'a Fleet,
        monitor: Option<&'a Monitor>,
        sources: Vec<Source>,
        start: Instant,
        t0: f64,
        speedup: f64,
    ) -> FleetPlant<'a> {
        let n = sources.len();
        FleetPlant {
            fleet,
            monitor,
            sources,
            start,
            t0,
            speedup,
            health: vec![AgentHealth::FRESH; n],
            released: vec![false; n],
            checkpoint: None,
            last_checkpoint: None,
            truth: vec![None; n],
            lockstep_t0_ms: None,
            delays: Vec::new(),
            delay_period_ms: 0.0,
        }
    }
}

impl Plant for FleetPlant<'_> {
    fn agents(&self) -> usize {
        self.sources.len()
    }

    fn observe(&mut self, t: f64, y: &mut [[f64; CHANNELS]]) -> Result<(), PlantError> {
        if let Some(t0_ms) = self.lockstep_t0_ms {
            return self.observe_lockstep(t0_ms, t, y);
        }
        let due = self.start + Duration::from_secs_f64(((t - self.t0) / self.speedup).max(0.0));
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        let now_s = self.fleet.now_s();
        let heard = self.monitor.map(|m| (m.now_s(), m.views()));
        for (i, out) in y.iter_mut().enumerate() {
            let (v, now_s) = match self.sources[i] {
                Source::Fleet(k) => (self.fleet.try_view(k), now_s),
                Source::Neighbour(sysid) => match &heard {
                    Some((t, views)) => (views.iter().find(|v| v.sysid == sysid).cloned(), *t),
                    None => (None, 0.0),
                },
                Source::Unread => {
                    self.health[i] = AgentHealth::FRESH;
                    continue;
                }
            };
            let Some(v) = v else {
                self.health[i] = AgentHealth {
                    age_s: f64::INFINITY,
                    failure: None,
                };
                continue;
            };
            let age_s = v
                .last_rx
                .map_or(f64::INFINITY, |t| (now_s - t).max(0.0) * self.speedup);
            let failure = agent_failure(self.released[i], &v);
            self.health[i] = AgentHealth { age_s, failure };
            *out = v.pose();
            self.truth[i] = v.truth_pose();
        }
        self.checkpoint_due(t);
        Ok(())
    }

    fn apply(&mut self, t: f64, u: &[[f64; CHANNELS]]) -> Result<(), PlantError> {
        // Scenario period index of t (the delay counts whole periods of sim time).
        let period = if self.delays.is_empty() {
            0
        } else {
            (t * 1e3 / self.delay_period_ms).round().max(0.0) as u64
        };
        for (i, ui) in u.iter().enumerate() {
            if let (Source::Fleet(k), false) = (self.sources[i], self.released[i]) {
                let due = match self.delays.get_mut(i) {
                    Some(d) => d.push(period, *ui),
                    None => Some(*ui),
                };
                if let Some(due) = due {
                    self.fleet
                        .stream_pose(k, Some(due.into()))
                        .map_err(|e| PlantError::Lost {
                            agent: i,
                            reason: e.to_string(),
                        })?;
                }
            }
        }
        Ok(())
    }

    fn health(&self, i: usize) -> AgentHealth {
        self.health.get(i).cloned().unwrap_or(AgentHealth::FRESH)
    }

    /// Every agent's truth, once every agent has one (else the estimate stands in for none).
    fn truth(&self) -> Option<Vec<[f64; CHANNELS]>> {
        self.truth.iter().copied().collect()
    }

    fn release(&mut self, i: usize) {
        if let Some(d) = self.delays.get_mut(i) {
            d.clear();
        }
        if let Some(r) = self.released.get_mut(i) {
            *r = true;
            match self.sources[i] {
                Source::Fleet(k) => {
                    let _ = self.fleet.stream_pose(k, None);
                    tracing::warn!(
                        agent = i + 1,
                        "agent dropped from the formation; no more setpoints"
                    );
                }
                _ => tracing::warn!(
                    agent = i + 1,
                    "neighbour dropped from this agent's view of the formation"
                ),
            }
        }
    }
}

impl FleetPlant<'_> {
    /// Write the resume checkpoint for scenario time `t` when one is due (every
    /// [`CHECKPOINT_EVERY`] of wall time).
    fn checkpoint_due(&mut self, t: f64) {
        if let Some((path, name)) = &self.checkpoint {
            if self
                .last_checkpoint
                .is_none_or(|c| c.elapsed() >= CHECKPOINT_EVERY)
            {
                write_checkpoint(path, name, t, false);
                self.last_checkpoint = Some(Instant::now());
            }
        }
    }

    /// observe(t) in lockstep: step the fleet's clock to the instant of t (each step carries the
    /// setpoints of the period it ends, sent by `apply`), then read the telemetry every vehicle
    /// stamped with that instant. Link age is the stamp's age in sim time, so it is the same in
    /// every run (0 while the vehicles answer).
    fn observe_lockstep(
        &mut self,
        t0_ms: u32,
        t: f64,
        y: &mut [[f64; CHANNELS]],
    ) -> Result<(), PlantError> {
        let target = t0_ms.wrapping_add(((t - self.t0) * 1e3).round().max(0.0) as u32);
        while target.wrapping_sub(self.fleet.lockstep_now_ms()) as i32 > 0 {
            self.fleet.lockstep_step().map_err(|e| {
                let agent = match e {
                    crate::runtime::fleet::FleetError::Timeout { vehicle, .. }
                    | crate::runtime::fleet::FleetError::NotConnected { vehicle } => self
                        .sources
                        .iter()
                        .position(|s| *s == Source::Fleet(vehicle))
                        .unwrap_or(vehicle),
                    _ => 0,
                };
                PlantError::Lost {
                    agent,
                    reason: e.to_string(),
                }
            })?;
        }
        let now_ms = self.fleet.lockstep_now_ms();
        for (i, out) in y.iter_mut().enumerate() {
            let Source::Fleet(k) = self.sources[i] else {
                self.health[i] = AgentHealth::FRESH;
                continue;
            };
            let Some(v) = self.fleet.try_view(k) else {
                self.health[i] = AgentHealth {
                    age_s: f64::INFINITY,
                    failure: None,
                };
                continue;
            };
            let stamp = v.time_boot_ms.min(v.attitude_time_boot_ms);
            let age_s = f64::from(now_ms.wrapping_sub(stamp).min(u32::MAX / 2)) * 1e-3;
            let failure = agent_failure(self.released[i], &v);
            self.health[i] = AgentHealth { age_s, failure };
            *out = v.pose();
        }
        self.checkpoint_due(t);
        Ok(())
    }
}

/// Why an agent can no longer be flown although it answers: it left OFFBOARD or disarmed. A
/// `released` agent (dropped from the formation, its own failsafe in charge) has none. The same
/// rule for the wall-clock and the lockstep observation.
fn agent_failure(released: bool, v: &crate::runtime::fleet::VehicleView) -> Option<String> {
    if released || v.mode == Some(FlightMode::Offboard) && v.armed {
        None
    } else {
        Some(format!(
            "left OFFBOARD (mode {}, {})",
            v.mode.map_or("unknown", |m| m.name()),
            if v.armed { "armed" } else { "disarmed" }
        ))
    }
}

/// Armed, in the air, and in a mode a resumed run can take over from.
fn airborne(v: &crate::runtime::fleet::VehicleView) -> bool {
    v.armed
        && v.landed_state == LandedState::InAir
        && matches!(
            v.mode,
            Some(FlightMode::Posctl | FlightMode::AutoLoiter | FlightMode::Offboard)
        )
}

fn fleet_err(e: impl std::fmt::Display) -> RunError {
    RunError::Fleet(e.to_string())
}

/// The scenario with its fault bounds floored in wall time (see MIN_*_WALL_S).
pub(super) fn with_wall_floors(scn: &Scenario) -> Scenario {
    let mut f = scn.clone();
    f.faults.stale_after_s = scn.faults.stale_after_s.max(MIN_STALE_WALL_S * scn.speedup);
    f.faults.drop_after_s = scn
        .faults
        .drop_after_s
        .max(MIN_DROP_WALL_S * scn.speedup)
        .max(f.faults.stale_after_s * 1.5);
    f
}

/// The tokio runtime the fleet link runs on.
pub(super) fn runtime() -> Result<tokio::runtime::Runtime, RunError> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| RunError::Setup(format!("tokio runtime: {e}")))
}

/// Sim-time waits become wall-time waits divided by the speed-up (plus slack).
fn wall(scn: &Scenario, sim_s: f64) -> Duration {
    Duration::from_secs_f64(sim_s / scn.speedup + 5.0)
}

/// Bring every vehicle of `fleet` into OFFBOARD, holding where it is: wait for heartbeats and
/// positions, set the scenario's parameters, arm and take off (vehicles already armed in the
/// air are taken over where they are), stream a hold setpoint, DO_SET_MODE OFFBOARD. `names[k]`
/// is the agent number fleet vehicle k flies (for messages). Returns which vehicles were
/// already flying. The central runner and each agent process use this one path.
///
/// # Errors
/// [`RunError::Setup`] when the vehicles are not heard, [`RunError::Fleet`] when one refuses.
pub(super) fn prepare(
    rt: &tokio::runtime::Runtime,
    fleet: &Fleet,
    scn: &Scenario,
    spec: &SitlSpec,
    names: &[usize],
) -> Result<Vec<bool>, RunError> {
    let n = fleet.len();
    rt.block_on(fleet.wait_connected(Duration::from_secs(30)))
        .map_err(|e| RunError::Setup(e.to_string()))?;
    // Resume needs the landed state (EXTENDED_SYS_STATE); a vehicle that does not say counts
    // as on the ground and takes off as usual.
    for i in 0..n {
        let _ = rt.block_on(
            fleet.wait_for(i, "EXTENDED_SYS_STATE", Duration::from_secs(3), |v| {
                v.landed_state != LandedState::Undefined
            }),
        );
    }
    let flying: Vec<bool> = (0..n).map(|i| airborne(&fleet.view(i))).collect();
    if flying.iter().any(|&f| f) {
        let who: Vec<String> = (0..n)
            .filter(|&i| flying[i])
            .map(|i| names.get(i).map_or(i + 1, |a| a + 1).to_string())
            .collect();
        tracing::warn!("offboard: vehicle(s) {} already armed in the air: taking them over where they are (no take-off)", who.join(", "));
    }
    rt.block_on(async {
        for i in 0..n {
            fleet
                .set_param(
                    i,
                    "MIS_TAKEOFF_ALT",
                    ParamValue::Real32(spec.takeoff_alt_m as f32),
                )
                .await?;
            for (k, name) in ["WIND_N", "WIND_E", "WIND_D"].iter().enumerate() {
                fleet
                    .set_param(i, name, ParamValue::Real32(spec.wind_ned_mps[k] as f32))
                    .await?;
            }
            // Only when mismatched: a vehicle that is not tiltswarm's sitl (a PX4 the fleet
            // connects to) has no such parameter and still flies the nominal scenario.
            if spec.mass_scale != 1.0 || spec.inertia_scale != 1.0 {
                fleet
                    .set_param(
                        i,
                        "SIM_MASS_SCALE",
                        ParamValue::Real32(spec.mass_scale as f32),
                    )
                    .await?;
                fleet
                    .set_param(
                        i,
                        "SIM_INERT_SCALE",
                        ParamValue::Real32(spec.inertia_scale as f32),
                    )
                    .await?;
            }
            if let Some(t) = scn.faults.offboard_loss_land_s {
                fleet
                    .set_param(i, "COM_OBL_LAND_T", ParamValue::Real32(t as f32))
                    .await?;
            }
            // Vehicles flying on an estimate report it; the truth (HIL_STATE_QUATERNION, off by
            // default) is streamed for the reports at the control rate.
            if spec.profile.as_deref().is_some_and(|p| p != "ideal") {
                fleet
                    .set_message_rate(i, 115, scn.controller.rate_hz)
                    .await?;
            }
        }
        for i in (0..n).filter(|&i| !flying[i]) {
            fleet.arm(i, true).await?;
            fleet.takeoff(i, None).await?;
        }
        for i in (0..n).filter(|&i| !flying[i]) {
            fleet
                .wait_for(i, "take-off (AUTO.LOITER)", wall(scn, 60.0), |v| {
                    v.mode == Some(FlightMode::AutoLoiter)
                })
                .await?;
        }
        // Hold where each vehicle is, stream it, then switch every vehicle to OFFBOARD.
        for i in 0..n {
            let v = fleet.view(i);
            let hold = [v.p_n[0], v.p_n[1], v.p_n[2], 0.0, 0.0, v.euler[2]];
            fleet.stream_pose(i, Some(hold.into()))?;
            let sp = PositionTarget {
                position: Some([hold[0], hold[1], hold[2]]),
                yaw: Some(hold[5]),
                ..PositionTarget::default()
            };
            // On a lossy link the setpoint sent before DO_SET_MODE may be lost, and the vehicle
            // then refuses OFFBOARD as temporarily rejected: retry while the stream catches up.
            let mut tries = 0;
            loop {
                match fleet.enter_offboard(i, &sp).await {
                    Err(crate::runtime::fleet::FleetError::CommandRejected {
                        result: 1, ..
                    }) if tries < 20 => {
                        tries += 1;
                        tokio::time::sleep(Duration::from_millis(100)).await;
                    }
                    r => break r?,
                }
            }
        }
        Ok::<(), crate::runtime::fleet::FleetError>(())
    })
    .map_err(fleet_err)?;
    Ok(flying)
}

/// Land whatever happened in flight, then wait for the disarm (AUTO.LAND disarms on the
/// ground). The vehicles still in the formation must land; a `lost` one (fleet indices) is
/// asked too (it may still answer, e.g. after leaving OFFBOARD), but its silence is not a
/// second failure.
pub(super) fn land(
    rt: &tokio::runtime::Runtime,
    fleet: &Fleet,
    scn: &Scenario,
    lost: &[usize],
) -> Result<(), crate::runtime::fleet::FleetError> {
    let n = fleet.len();
    rt.block_on(async {
        for i in 0..n {
            fleet.stream_pose(i, None)?;
        }
        for i in (0..n).filter(|i| !lost.contains(i)) {
            fleet.land(i).await?;
        }
        for &i in lost {
            if fleet.now_s() - fleet.view(i).last_rx.unwrap_or(f64::NEG_INFINITY) < 1.0 {
                let _ = fleet.land(i).await;
            }
        }
        for i in (0..n).filter(|i| !lost.contains(i)) {
            fleet
                .wait_for(i, "landing and disarm", wall(scn, 60.0), |v| !v.armed)
                .await?;
        }
        Ok::<(), crate::runtime::fleet::FleetError>(())
    })
}

/// Print the graph events of a run.
pub(super) fn print_events(trace: &Trace) {
    for e in &trace.events {
        let who: Vec<String> = e.agents.iter().map(|a| (a + 1).to_string()).collect();
        tracing::warn!(
            "offboard: t = {:.2} s: {} [{}]: {}",
            e.t_s,
            e.kind.name(),
            who.join(", "),
            e.detail
        );
    }
}

/// Fly the scenario on SITL vehicles.
///
/// # Errors
/// [`RunError::Setup`] when the fleet cannot be started or reached, [`RunError::Fleet`] /
/// [`RunError::Plant`] when a vehicle fails during the flight.
pub fn run_sitl(
    scn: &Scenario,
    spec: &SitlSpec,
    opts: &SitlOptions,
    progress: &mut dyn FnMut(f64, f64),
) -> Result<Trace, RunError> {
    let n = scn.agents();
    let t0 = resume_time(scn, opts)?;
    let lockstep = if scn.lockstep {
        Some(
            crate::scenario::lockstep_period_ms(scn.controller.rate_hz).map_err(|why| {
                RunError::Setup(format!(
                    "--lockstep: controller.rate_hz = {}: {why}",
                    scn.controller.rate_hz
                ))
            })?,
        )
    } else {
        None
    };
    let mut scn = with_wall_floors(scn);
    if lockstep.is_some() {
        // Waits count sim time in lockstep (Fleet::wait_for): the speed-up must not shorten them.
        scn.speedup = 1.0;
    }
    let scn = &scn;
    let vehicles = if opts.connect.is_empty() {
        None
    } else {
        if opts.connect.len() != n {
            return Err(RunError::Setup(format!(
                "--connect gives {} endpoints for {n} agents",
                opts.connect.len()
            )));
        }
        let mut v = Vec::with_capacity(n);
        for (i, s) in opts.connect.iter().enumerate() {
            let endpoint = Endpoint::from_str(s)
                .map_err(|e| RunError::Setup(format!("--connect #{}: {e}", i + 1)))?;
            v.push(VehicleEndpoint {
                endpoint,
                sysid: None,
            });
        }
        Some(v)
    };
    if spec.fleet_link && (vehicles.is_some() || lockstep.is_some()) {
        return Err(RunError::Setup(format!(
            "plant.sitl.link = \"fleet\": not with {} (the fleet link is between the sitl the runner starts and the runner, without lockstep)",
            if vehicles.is_some() { "--connect" } else { "--lockstep" }
        )));
    }
    if vehicles.is_some() && spec.ulog {
        tracing::warn!("offboard: plant.sitl.ulog applies to the fleet the runner starts; with --connect, start sitl with --ulog DIR yourself");
    }
    let _sitl = match vehicles {
        Some(_) => None,
        // ULogs beside the tlogs, in the run folder.
        None => Some(start_sitl(
            &find_binary(opts, spec)?,
            scn,
            spec,
            opts.tlog_dir.as_deref().filter(|_| spec.ulog),
        )?),
    };
    let rt = runtime()?;
    let addr = |p: u16| std::net::SocketAddr::from(([127, 0, 0, 1], p));
    let mut config = match vehicles {
        Some(v) => FleetConfig::with_vehicles(v),
        None if spec.fleet_link => {
            FleetConfig::fleet_link(n, addr(spec.api_base_port), addr(spec.bind_base_port))
        }
        None => FleetConfig::local(n, spec.api_base_port),
    };
    config.tlog_dir = opts.tlog_dir.clone();
    config.command_tries = spec.command_tries;
    config.signing =
        spec.signing_key
            .as_ref()
            .map(|(_, key)| crate::runtime::fleet::FleetSigning {
                key: key.clone(),
                link_id: 0,
                accept_unsigned: false,
            });
    // A position may move this fast per wall second (the plausibility filter's jump limit);
    // in lockstep sim time runs as fast as the CPU allows, so there is no wall-time bound.
    config.plausibility.max_speed_mps = if lockstep.is_some() {
        f64::INFINITY
    } else {
        crate::telemetry::plausibility::DEFAULT_MAX_SPEED_MPS * scn.speedup
    };
    config.lockstep_period_ms = lockstep;
    let fleet = rt
        .block_on(Fleet::connect(config))
        .map_err(|e| RunError::Setup(e.to_string()))?;
    let names: Vec<usize> = (0..n).collect();
    prepare(&rt, &fleet, scn, spec, &names)?;
    if t0 > 0.0 {
        tracing::info!(
            "offboard: resuming {} at t = {t0:.2} s (phase {})",
            scn.name,
            scn.phase_at(t0) + 1
        );
    }

    let mut trace = {
        let mut plant = FleetPlant::new(
            &fleet,
            None,
            (0..n).map(Source::Fleet).collect(),
            Instant::now(),
            t0,
            scn.speedup,
        );
        plant.checkpoint = opts.checkpoint.clone().map(|p| (p, scn.name.clone()));
        plant.lockstep_t0_ms = lockstep.map(|_| fleet.lockstep_now_ms());
        if let (Some(period_ms), true) = (
            lockstep,
            spec.link_latency_ms > 0.0 || spec.link_jitter_ms > 0.0,
        ) {
            // Lockstep: latency and jitter are sim time, applied here (sitl got none, see
            // link_fault_args); the seed is the scenario's link fault seed.
            let seed = u64::from(spec.link_fault_seed.unwrap_or(0));
            plant.delay_period_ms = f64::from(period_ms);
            plant.delays = (0..n)
                .map(|i| {
                    crate::closed_loop::delay::SetpointDelay::new(
                        spec.link_latency_ms,
                        spec.link_jitter_ms,
                        f64::from(period_ms),
                        seed,
                        i,
                    )
                })
                .collect();
        }
        run_with_plant(scn, &mut plant, "sitl", t0, progress)
    };
    if let Some(path) = &opts.checkpoint {
        let t_end = trace.samples.last().map_or(t0, |s| s.t);
        write_checkpoint(path, &scn.name, t_end, trace.completed);
    }
    print_events(&trace);

    let lost: Vec<usize> = trace.lost.iter().map(|l| l.agent).collect();
    let landed = land(&rt, &fleet, scn, &lost);
    let views = fleet.views();
    fleet.flush_tlogs();
    if let Err(e) = landed {
        let msg = format!("landing: {e}");
        trace.failure = Some(match trace.failure.take() {
            Some(f) => format!("{f}; {msg}"),
            None => msg,
        });
    }
    trace.setpoints_sent = views.iter().map(|v| v.tx_count).sum();
    trace.telemetry_received = views.iter().map(|v| v.rx_count).sum();
    trace.telemetry_drops = views.iter().map(telemetry_drops).collect();
    Ok(trace)
}

/// What the fleet dropped of one vehicle's telemetry: the plausibility filter's counts and the
/// signing refusals of its link.
pub(crate) fn telemetry_drops(
    v: &crate::runtime::fleet::VehicleView,
) -> crate::telemetry::plausibility::TelemetryDrops {
    crate::telemetry::plausibility::TelemetryDrops {
        signing: v.rx_stats.rejected_signing,
        ..v.telemetry_drops
    }
}

/// `sitl` flags of the scenario's signing key: sign everything, refuse unsigned input.
fn signing_args(spec: &SitlSpec) -> Vec<std::ffi::OsString> {
    match &spec.signing_key {
        Some((path, _)) => vec![
            "--signing-key".into(),
            path.clone().into_os_string(),
            "--require-signing".into(),
        ],
        None => Vec::new(),
    }
}
