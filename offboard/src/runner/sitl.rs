//! The runtime side of `plant = "sitl"`: start the `sitl` fleet (or connect to running
//! vehicles), arm, take off, enter OFFBOARD, fly every phase with the discrete controller
//! through the [`Plant`] seam, land and disarm. Sockets and the wall clock live here only.

use super::{run_with_plant, Plant, PlantError, RunError, Trace, CHANNELS};
use crate::fleet::{Endpoint, Fleet, FleetConfig, VehicleEndpoint};
use crate::scenario::{Scenario, SitlSpec};
use proto::{FlightMode, ParamValue, PositionTarget};
use std::io::{BufRead as _, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::str::FromStr as _;
use std::sync::mpsc;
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
}

/// A vehicle silent for this long (wall time) is lost.
const LINK_TIMEOUT: Duration = Duration::from_secs(3);

/// The `sitl` child process; killed (by its handle) and reaped when dropped.
struct SitlProcess {
    child: Child,
}

impl Drop for SitlProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Find the `sitl` executable: explicit path, scenario path, or beside `offboard`.
fn find_binary(opts: &SitlOptions, spec: &SitlSpec) -> Result<PathBuf, RunError> {
    let candidate = match (&opts.binary, &spec.binary) {
        (Some(p), _) | (None, Some(p)) => p.clone(),
        (None, None) => {
            let exe = std::env::current_exe().map_err(|e| RunError::Setup(format!("cannot locate offboard: {e}")))?;
            exe.with_file_name(format!("sitl{}", std::env::consts::EXE_SUFFIX))
        }
    };
    if candidate.is_file() {
        Ok(candidate)
    } else {
        Err(RunError::Setup(format!(
            "the `sitl` executable was not found at {}; build it with `cargo build --release -p sitl` \
             (it lands beside offboard), pass --sitl PATH, or --connect to running vehicles",
            candidate.display()
        )))
    }
}

/// Start `sitl --instances N` with the scenario's spawn points, ports and speed-up, and wait for
/// its N READY lines.
fn start_sitl(binary: &Path, scn: &Scenario, spec: &SitlSpec) -> Result<SitlProcess, RunError> {
    let spawn: Vec<String> = scn.spawn.iter().map(|p| format!("{},{},{}", p[0], p[1], p[2])).collect();
    let mut child = Command::new(binary)
        .arg("--instances")
        .arg(scn.agents().to_string())
        .arg("--speedup")
        .arg(scn.speedup.to_string())
        .arg("--spawn")
        .arg(spawn.join(";"))
        .arg("--api-base")
        .arg(format!("127.0.0.1:{}", spec.api_base_port))
        .arg("--bind-base")
        .arg(spec.bind_base_port.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|e| RunError::Setup(format!("cannot start {}: {e}", binary.display())))?;
    let stdout = child.stdout.take().ok_or_else(|| RunError::Setup("sitl: no stdout".into()))?;
    let proc = SitlProcess { child };
    // Count READY lines on a reader thread so the wait has a timeout.
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if line.starts_with("READY") && tx.send(line).is_err() {
                break;
            }
        }
    });
    let deadline = Instant::now() + Duration::from_secs(20);
    for k in 0..scn.agents() {
        let left = deadline.saturating_duration_since(Instant::now());
        rx.recv_timeout(left).map_err(|_| {
            RunError::Setup(format!("sitl printed {k} of {} READY lines within 20 s (ports in use?)", scn.agents()))
        })?;
    }
    Ok(proc)
}

/// The fleet as a [`Plant`]: observe waits for the wall-clock instant of sim time t (at the
/// scenario's speed-up) and returns the latest LOCAL_POSITION_NED / ATTITUDE of every vehicle;
/// apply streams the setpoints (resent in the background so OFFBOARD never starves).
struct FleetPlant<'a> {
    fleet: &'a Fleet,
    start: Instant,
    speedup: f64,
}

impl Plant for FleetPlant<'_> {
    fn agents(&self) -> usize {
        self.fleet.len()
    }

    fn observe(&mut self, t: f64, y: &mut [[f64; CHANNELS]]) -> Result<(), PlantError> {
        let due = self.start + Duration::from_secs_f64((t / self.speedup).max(0.0));
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        let now_s = self.fleet.now_s();
        for (i, out) in y.iter_mut().enumerate() {
            let v = self.fleet.view(i);
            let silent = v.last_rx.map_or(f64::INFINITY, |t| now_s - t);
            if silent > LINK_TIMEOUT.as_secs_f64() {
                return Err(PlantError::Lost { agent: i, reason: format!("no telemetry for {silent:.1} s") });
            }
            if v.mode != Some(FlightMode::Offboard) || !v.armed {
                return Err(PlantError::Lost {
                    agent: i,
                    reason: format!("left OFFBOARD (mode {:?}, armed {})", v.mode.map(|m| m.name()), v.armed),
                });
            }
            *out = v.pose();
        }
        Ok(())
    }

    fn apply(&mut self, _t: f64, u: &[[f64; CHANNELS]]) -> Result<(), PlantError> {
        for (i, ui) in u.iter().enumerate() {
            self.fleet
                .stream_pose(i, Some(*ui))
                .map_err(|e| PlantError::Lost { agent: i, reason: e.to_string() })?;
        }
        Ok(())
    }
}

fn fleet_err(e: impl std::fmt::Display) -> RunError {
    RunError::Fleet(e.to_string())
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
    let vehicles = if opts.connect.is_empty() {
        None
    } else {
        if opts.connect.len() != n {
            return Err(RunError::Setup(format!("--connect gives {} endpoints for {n} agents", opts.connect.len())));
        }
        let mut v = Vec::with_capacity(n);
        for (i, s) in opts.connect.iter().enumerate() {
            let endpoint = Endpoint::from_str(s).map_err(|e| RunError::Setup(format!("--connect #{}: {e}", i + 1)))?;
            v.push(VehicleEndpoint { endpoint, sysid: None });
        }
        Some(v)
    };
    let _sitl = match vehicles {
        Some(_) => None,
        None => Some(start_sitl(&find_binary(opts, spec)?, scn, spec)?),
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| RunError::Setup(format!("tokio runtime: {e}")))?;
    let mut config = match vehicles {
        Some(v) => FleetConfig::with_vehicles(v),
        None => FleetConfig::local(n, spec.api_base_port),
    };
    config.tlog_dir = opts.tlog_dir.clone();
    let fleet = rt.block_on(Fleet::connect(config)).map_err(|e| RunError::Setup(e.to_string()))?;
    // Sim-time waits become wall-time waits divided by the speed-up (plus slack).
    let wall = |sim_s: f64| Duration::from_secs_f64(sim_s / scn.speedup + 5.0);
    rt.block_on(fleet.wait_connected(Duration::from_secs(30))).map_err(|e| RunError::Setup(e.to_string()))?;

    rt.block_on(async {
        for i in 0..n {
            fleet.set_param(i, "MIS_TAKEOFF_ALT", ParamValue::Real32(spec.takeoff_alt_m as f32)).await?;
            for (k, name) in ["WIND_N", "WIND_E", "WIND_D"].iter().enumerate() {
                fleet.set_param(i, name, ParamValue::Real32(spec.wind_ned_mps[k] as f32)).await?;
            }
        }
        for i in 0..n {
            fleet.arm(i, true).await?;
            fleet.takeoff(i, None).await?;
        }
        for i in 0..n {
            fleet.wait_for(i, "take-off (AUTO.LOITER)", wall(60.0), |v| v.mode == Some(FlightMode::AutoLoiter)).await?;
        }
        // Hold where each vehicle is, stream it, then switch every vehicle to OFFBOARD.
        for i in 0..n {
            let v = fleet.view(i);
            let hold = [v.p_n[0], v.p_n[1], v.p_n[2], 0.0, 0.0, v.euler[2]];
            fleet.stream_pose(i, Some(hold))?;
            let sp = PositionTarget { position: Some([hold[0], hold[1], hold[2]]), yaw: Some(hold[5]), ..PositionTarget::default() };
            fleet.enter_offboard(i, &sp).await?;
        }
        Ok::<(), crate::fleet::FleetError>(())
    })
    .map_err(fleet_err)?;

    let flown = {
        let mut plant = FleetPlant { fleet: &fleet, start: Instant::now(), speedup: scn.speedup };
        run_with_plant(scn, &mut plant, "sitl", progress)
    };

    // Land whatever happened in flight, then disarm (AUTO.LAND disarms on the ground; make sure).
    let landed = rt.block_on(async {
        for i in 0..n {
            fleet.stream_pose(i, None)?;
            fleet.land(i).await?;
        }
        for i in 0..n {
            fleet.wait_for(i, "landing and disarm", wall(60.0), |v| !v.armed).await?;
        }
        Ok::<(), crate::fleet::FleetError>(())
    });
    let views = fleet.views();
    fleet.flush_tlogs();
    let mut trace = flown?;
    landed.map_err(fleet_err)?;
    trace.setpoints_sent = views.iter().map(|v| v.tx_count).sum();
    trace.telemetry_received = views.iter().map(|v| v.rx_count).sum();
    Ok(trace)
}
