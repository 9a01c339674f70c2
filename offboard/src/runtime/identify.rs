//! The identification flight and `offboard identify` (runtime: sockets, the wall clock and the
//! `sitl` child live here; the excitation schedule and the resampling are pure functions):
//! take off, hold hover in OFFBOARD, excite one channel at a time with square waves around
//! hover while holding the others, record setpoint and output on a fixed grid of Ts seconds of
//! *sim* time (LOCAL_POSITION_NED time_boot_ms), then a validation square wave, land; identify
//! each channel and write the model file and the report.

use crate::ident::report::{self, ExperimentInfo};
use crate::ident::{identify_channel, BMethod, ChannelFit, Data, FitOptions, IdentError};
use crate::plant::CHANNEL_NAMES;
use crate::runtime::fleet::{Endpoint, Fleet, FleetConfig, FleetError, VehicleEndpoint};
use anyhow::{anyhow, bail, Context as _};
use nalgebra::DMatrix;
use proto::{FlightMode, ParamValue, PositionTarget};
use std::collections::BTreeMap;
use std::io::{BufRead as _, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::str::FromStr as _;
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Square wave of period `period` s: +1 on the first half of each period, −1 on the second.
pub fn square(t: f64, period: f64) -> f64 {
    if t.rem_euclid(period) < period / 2.0 {
        1.0
    } else {
        -1.0
    }
}

/// The excitation of NI_THEORY §2.2 step 1: `amplitude` × the mean of square waves of the
/// given periods (two periods give the levels −A, 0, +A and a richer spectrum than one).
pub fn excitation(t: f64, periods: &[f64], amplitude: f64) -> f64 {
    if periods.is_empty() {
        return 0.0;
    }
    amplitude * periods.iter().map(|&p| square(t, p)).sum::<f64>() / periods.len() as f64
}

/// The per-channel schedule: estimation (two cycles of the longest period, levels −A, 0, +A),
/// then validation (two cycles of `validation_period`, levels ±A/2), offsets from hover as a
/// function of time since start. Every switch is a step of A.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// Square-wave periods of the estimation part (s).
    pub periods: Vec<f64>,
    /// Square-wave period of the validation part (s).
    pub validation_period: f64,
    /// Step amplitude A (m for x, y, z; rad for attitude).
    pub amplitude: f64,
    /// Length of the estimation part (s).
    pub estimation_s: f64,
    /// Length of the validation part (s).
    pub validation_s: f64,
}

impl Schedule {
    /// The schedule of `periods`, `validation_period` and amplitude A.
    pub fn new(periods: &[f64], validation_period: f64, amplitude: f64) -> Schedule {
        let longest = periods.iter().copied().fold(0.0, f64::max);
        Schedule {
            periods: periods.to_vec(),
            validation_period,
            amplitude,
            estimation_s: 2.0 * longest,
            validation_s: 2.0 * validation_period,
        }
    }

    /// Offset from hover at time τ since the start of this channel's experiment.
    pub fn offset(&self, tau: f64) -> f64 {
        if tau < 0.0 {
            0.0
        } else if tau < self.estimation_s {
            excitation(tau, &self.periods, self.amplitude)
        } else if tau < self.estimation_s + self.validation_s {
            // ±A/2: every switch is a step of A, as in the estimation data. The SMC loop is only
            // linear for small steps (its boundary layer saturates and rate-limits large ones),
            // so validating with steps twice as large would test a different operating regime.
            excitation(
                tau - self.estimation_s,
                &[self.validation_period],
                self.amplitude / 2.0,
            )
        } else {
            0.0
        }
    }

    /// Length of the whole schedule (s).
    pub fn total_s(&self) -> f64 {
        self.estimation_s + self.validation_s
    }
}

/// Linear interpolation of samples (t ascending) onto t0 + k·ts, k = 0..n; None when the
/// samples do not cover the grid.
pub fn resample(t: &[f64], v: &[f64], t0: f64, ts: f64, n: usize) -> Option<Vec<f64>> {
    if t.len() < 2 || t.len() != v.len() {
        return None;
    }
    let mut out = Vec::with_capacity(n);
    let mut j = 0;
    for k in 0..n {
        let tk = t0 + k as f64 * ts;
        if tk < t[0] || tk > t[t.len() - 1] {
            return None;
        }
        while j + 2 < t.len() && t[j + 1] < tk {
            j += 1;
        }
        let (ta, tb) = (t[j], t[j + 1]);
        let w = if tb > ta {
            ((tk - ta) / (tb - ta)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push(v[j] + w * (v[j + 1] - v[j]));
    }
    Some(out)
}

/// Everything `offboard identify` takes from its command line.
#[derive(Debug, Clone, PartialEq)]
pub struct IdentifyOptions {
    /// Vehicle already running (its API link, e.g. udpin:0.0.0.0:14540).
    pub connect: Option<String>,
    /// Start one `sitl` (the default when `connect` is None).
    pub spawn: bool,
    /// Path of the `sitl` executable [default: beside this executable].
    pub sitl: Option<PathBuf>,
    /// Channel names (subset of x,y,z,roll,pitch,yaw).
    pub channels: Vec<String>,
    /// One amplitude for all or one per channel (m for x, y, z; rad for attitude).
    pub amplitude: Vec<f64>,
    /// Square-wave periods of the estimation part (s).
    pub periods: Vec<f64>,
    /// Square-wave period of the validation part (s).
    pub validation_period: f64,
    /// Sample period of the recorded data (s).
    pub ts: f64,
    /// Model order n per channel.
    pub order: usize,
    /// Model file to write (TOML).
    pub out: PathBuf,
    /// Folder of the report (plots, tables).
    pub report: PathBuf,
    /// Speed-up of the spawned `sitl`.
    pub speedup: f64,
    /// Hover altitude (NED z, m, negative up).
    pub hover_z: f64,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        IdentifyOptions {
            connect: None,
            spawn: true,
            sitl: None,
            channels: CHANNEL_NAMES.iter().map(|s| s.to_string()).collect(),
            amplitude: vec![0.5, 0.5, 0.5, 0.1, 0.1, 0.1],
            periods: vec![4.0, 13.0],
            validation_period: 7.0,
            ts: 0.02,
            order: 2,
            out: PathBuf::from("identified-model.toml"),
            report: PathBuf::from("runs/identify"),
            speedup: 5.0,
            hover_z: -3.0,
        }
    }
}

/// `offboard identify` flags (clap), turned into [`IdentifyOptions`] by [`run_identify`].
#[derive(Debug, Clone, clap::Args)]
pub struct IdentifyArgs {
    /// Identify a vehicle already running: its API link (e.g. udpin:0.0.0.0:14540).
    #[arg(long, conflicts_with = "spawn")]
    pub connect: Option<String>,
    /// Start one `sitl` vehicle on free ports (the default without --connect).
    #[arg(long)]
    pub spawn: bool,
    /// Path of the `sitl` executable [default: beside this executable].
    #[arg(long)]
    pub sitl: Option<PathBuf>,
    /// Channels to excite, one at a time.
    #[arg(long, default_value = "x,y,z,roll,pitch,yaw")]
    pub channels: String,
    /// Square-wave amplitude around hover: one value, one per channel, or six (m for x, y, z;
    /// rad for roll, pitch, yaw).
    #[arg(long, default_value = "0.5,0.5,0.5,0.1,0.1,0.1")]
    pub amplitude: String,
    /// Estimation square-wave periods, s (their mean is applied; two cycles of the longest).
    #[arg(long, default_value = "4,13")]
    pub periods: String,
    /// Validation square-wave period, s (not one of --periods; two cycles).
    #[arg(long, default_value_t = 7.0)]
    pub validation_period: f64,
    /// Sample time of the recorded data, s (vehicle time).
    #[arg(long, default_value_t = 0.02)]
    pub ts: f64,
    /// Model order per channel.
    #[arg(long, default_value_t = 2)]
    pub order: usize,
    /// Model file (TOML; loadable as a scenario's plant.model).
    #[arg(long, default_value = "identified-model.toml")]
    pub out: PathBuf,
    /// Report directory (fit_<ch>.svg, data_<ch>.csv, properties.txt, scenario.toml).
    #[allow(
        rustdoc::invalid_html_tags,
        reason = "clap prints this doc as the flag's help: <ch> is a placeholder"
    )]
    #[arg(long, default_value = "runs/identify")]
    pub report: PathBuf,
    /// Simulation speed-up of the spawned sitl (with --connect: the vehicle's own speed-up).
    #[arg(long, default_value_t = 5.0)]
    pub speedup: f64,
    /// Hover altitude as NED z, m (negative is up).
    #[arg(long, default_value_t = -3.0, allow_hyphen_values = true)]
    pub hover_z: f64,
}

impl IdentifyArgs {
    /// The options these flags give.
    ///
    /// # Errors
    /// A message naming the malformed flag.
    pub fn options(&self) -> Result<IdentifyOptions, String> {
        Ok(IdentifyOptions {
            connect: self.connect.clone(),
            spawn: self.connect.is_none(),
            sitl: self.sitl.clone(),
            channels: self
                .channels
                .split(',')
                .map(|c| c.trim().to_string())
                .filter(|c| !c.is_empty())
                .collect(),
            amplitude: parse_list(&self.amplitude, "amplitude")?,
            periods: parse_list(&self.periods, "periods")?,
            validation_period: self.validation_period,
            ts: self.ts,
            order: self.order,
            out: self.out.clone(),
            report: self.report.clone(),
            speedup: self.speedup,
            hover_z: self.hover_z,
        })
    }
}

/// What one identification run produced.
#[derive(Debug, Clone)]
pub struct IdentifyOutcome {
    /// One fit per channel identified.
    pub fits: Vec<ChannelFit>,
    /// The model file written.
    pub model_file: PathBuf,
    /// The report folder written.
    pub report_dir: PathBuf,
}

/// Recorded data of one channel.
#[derive(Debug, Clone)]
pub struct ChannelRecord {
    /// Channel index (0 x .. 5 yaw).
    pub channel: usize,
    /// Data of the estimation part.
    pub estimation: Data,
    /// Data of the validation part.
    pub validation: Data,
}

/// The `sitl` child; killed (by its own handle) and reaped when dropped.
struct SitlChild(Child);

impl Drop for SitlChild {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_udp_port() -> anyhow::Result<u16> {
    let s = std::net::UdpSocket::bind("127.0.0.1:0").context("finding a free UDP port")?;
    Ok(s.local_addr()?.port())
}

fn find_sitl(explicit: Option<&Path>) -> anyhow::Result<PathBuf> {
    let p = match explicit {
        Some(p) => p.to_path_buf(),
        None => std::env::current_exe()
            .context("locating offboard")?
            .with_file_name(format!("sitl{}", std::env::consts::EXE_SUFFIX)),
    };
    if p.is_file() {
        Ok(p)
    } else {
        bail!(
            "the `sitl` executable was not found at {}; build it with `cargo build --release -p sitl` \
             (it lands beside offboard), pass --sitl PATH, or --connect to a running vehicle",
            p.display()
        )
    }
}

/// Start one vehicle on free ports; returns the child and the API port offboard listens on.
fn spawn_sitl(binary: &Path, speedup: f64) -> anyhow::Result<(SitlChild, u16)> {
    let (api, bind, gcs, gcs_bind) = (
        free_udp_port()?,
        free_udp_port()?,
        free_udp_port()?,
        free_udp_port()?,
    );
    let mut child = Command::new(binary)
        .args(["--instances", "1", "--speedup", &speedup.to_string()])
        .args([
            "--api-base",
            &format!("127.0.0.1:{api}"),
            "--bind-base",
            &bind.to_string(),
        ])
        .args([
            "--gcs",
            &format!("127.0.0.1:{gcs}"),
            "--gcs-bind-base",
            &gcs_bind.to_string(),
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("starting {}", binary.display()))?;
    let stdout = child
        .stdout
        .take()
        .ok_or_else(|| anyhow!("sitl: no stdout"))?;
    let guard = SitlChild(child);
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if line.starts_with("READY") && tx.send(line).is_err() {
                break;
            }
        }
    });
    rx.recv_timeout(Duration::from_secs(20))
        .map_err(|_| anyhow!("sitl printed no READY line within 20 s"))?;
    Ok((guard, api))
}

/// Sim time (s) of the latest LOCAL_POSITION_NED. Not extrapolated by wall time × speed-up:
/// a vehicle that cannot keep its nominal speed-up (a debug build) would then be commanded early;
/// this way a switch lags its grid instant by at most one telemetry period (10 ms at 100 Hz).
fn sim_now(fleet: &Fleet, _speedup: f64) -> (f64, u32) {
    let v = fleet.view(0);
    (f64::from(v.time_boot_ms) / 1000.0, v.time_boot_ms)
}

/// Wait (polling) until `sim` seconds of vehicle time have passed, streaming `hold`.
fn wait_sim(fleet: &Fleet, sim: f64, speedup: f64) -> anyhow::Result<()> {
    let (t0, _) = sim_now(fleet, speedup);
    let deadline = Instant::now() + Duration::from_secs_f64(sim / speedup + 10.0);
    while sim_now(fleet, speedup).0 < t0 + sim {
        if Instant::now() > deadline {
            bail!("vehicle time does not advance (telemetry lost?)");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

/// ZYX Euler angles (roll, pitch, yaw) of a body→NED quaternion (w, x, y, z).
fn euler_of(q: [f64; 4]) -> [f64; 3] {
    let [w, x, y, z] = q;
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    [roll, pitch, yaw]
}

/// The setpoint of `channel` the vehicle reports as active (POSITION_TARGET_LOCAL_NED /
/// ATTITUDE_TARGET echo), if it reported one.
fn echoed_setpoint(v: &crate::runtime::fleet::VehicleView, channel: usize) -> Option<f64> {
    match channel {
        0..=2 => v
            .position_target
            .and_then(|p| p.position)
            .map(|p| p[channel]),
        _ => v
            .attitude_target
            .and_then(|a| a.q)
            .map(|q| euler_of(q)[channel - 3]),
    }
}

/// Wrap an angle difference into (−π, π].
fn wrap(d: f64) -> f64 {
    (d + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

/// The largest gap between consecutive recorded vehicle times inside [t0, t1].
fn largest_gap(times: &[f64], t0: f64, t1: f64) -> f64 {
    times
        .windows(2)
        .filter(|w| w[1] >= t0 && w[0] <= t1)
        .map(|w| w[1] - w[0])
        .fold(0.0, f64::max)
}

/// [`record_channel_once`], repeated once if the recording has a telemetry gap longer than
/// 0.25 s of vehicle time: on a loaded host at a high speed-up our process can stall for tens of
/// wall ms, i.e. hundreds of ms of vehicle time, and the interpolated output would be poor.
/// Shorter gaps are harmless: the output is smooth and the input is the vehicle's echo.
fn record_channel(
    fleet: &Fleet,
    channel: usize,
    hover: [f64; 6],
    schedule: &Schedule,
    ts: f64,
    speedup: f64,
) -> anyhow::Result<ChannelRecord> {
    let mut last = None;
    for attempt in 0..2 {
        let (rec, gap) = record_channel_once(fleet, channel, hover, schedule, ts, speedup)?;
        if gap <= 0.25f64.max(4.0 * ts) {
            return Ok(rec);
        }
        tracing::warn!(
            "identify: {} recording had a {:.0} ms telemetry gap (attempt {}), repeating",
            CHANNEL_NAMES[channel],
            gap * 1e3,
            attempt + 1
        );
        wait_sim(fleet, 3.0, speedup)?;
        last = Some(rec);
    }
    last.ok_or_else(|| anyhow!("no recording"))
}

/// Excite `channel` by `schedule` around `hover` and record it (one vehicle, index 0). The
/// input recorded is the vehicle's echo of its active setpoint, so a late setpoint (host
/// jitter) is recorded when it took effect. Returns the record and its largest telemetry gap.
fn record_channel_once(
    fleet: &Fleet,
    channel: usize,
    hover: [f64; 6],
    schedule: &Schedule,
    ts: f64,
    speedup: f64,
) -> anyhow::Result<(ChannelRecord, f64)> {
    let (t0, _) = sim_now(fleet, speedup);
    // Start on a sample boundary of the vehicle clock a little ahead, so switching instants fall on
    // grid points (exact ZOH, NI_THEORY §2.2 step 1).
    let t0 = (t0 / ts).ceil() * ts + 10.0 * ts;
    let t_end = t0 + schedule.total_s() + 0.5;
    let (mut times, mut vals, mut inputs) = (Vec::new(), Vec::new(), Vec::new());
    let mut last_tbm = u32::MAX;
    let mut last_sent = f64::NAN;
    let deadline = Instant::now() + Duration::from_secs_f64((t_end - t0) / speedup + 20.0);
    loop {
        let v = fleet.view(0);
        if v.mode != Some(FlightMode::Offboard) || !v.armed {
            bail!(
                "vehicle left OFFBOARD during the {} experiment (mode {:?}, armed {})",
                CHANNEL_NAMES[channel],
                v.mode.map(|m| m.name()),
                v.armed
            );
        }
        if v.time_boot_ms != last_tbm {
            last_tbm = v.time_boot_ms;
            let pose = v.pose();
            let rel = |x: f64| {
                if channel == 5 {
                    wrap(x - hover[5])
                } else {
                    x - hover[channel]
                }
            };
            times.push(f64::from(v.time_boot_ms) / 1000.0);
            vals.push(rel(pose[channel]));
            inputs.push(echoed_setpoint(&v, channel).map(rel));
        }
        let (now, _) = sim_now(fleet, speedup);
        let off = schedule.offset(now - t0);
        if off != last_sent {
            let mut sp = hover;
            sp[channel] += off;
            fleet
                .stream_pose(0, Some(sp.into()))
                .map_err(|e| anyhow!("{e}"))?;
            last_sent = off;
        }
        if times.last().is_some_and(|&t| t > t_end) {
            break;
        }
        if Instant::now() > deadline {
            bail!(
                "telemetry stopped during the {} experiment",
                CHANNEL_NAMES[channel]
            );
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    fleet
        .stream_pose(0, Some(hover.into()))
        .map_err(|e| anyhow!("{e}"))?;
    let n_est = (schedule.estimation_s / ts).round() as usize;
    let n_val = (schedule.validation_s / ts).round() as usize;
    let y = resample(&times, &vals, t0, ts, n_est + n_val).ok_or_else(|| {
        anyhow!(
            "telemetry of the {} experiment does not cover its time span",
            CHANNEL_NAMES[channel]
        )
    })?;
    // u_k: the echoed setpoint at the first telemetry sample at or after kTs (the value held
    // over [kTs, (k+1)Ts)); the commanded schedule where the vehicle sent no echo.
    let mut u = Vec::with_capacity(n_est + n_val);
    let mut j = 0;
    for k in 0..n_est + n_val {
        let tk = t0 + k as f64 * ts;
        while j + 1 < times.len() && times[j] < tk - 1e-9 {
            j += 1;
        }
        u.push(
            inputs
                .get(j)
                .copied()
                .flatten()
                .unwrap_or_else(|| schedule.offset(k as f64 * ts)),
        );
    }
    let gap = largest_gap(&times, t0, t0 + schedule.total_s());
    let col = |v: &[f64]| DMatrix::from_column_slice(v.len(), 1, v);
    let rec = ChannelRecord {
        channel,
        estimation: Data {
            u: col(&u[..n_est]),
            y: col(&y[..n_est]),
        },
        validation: Data {
            u: col(&u[n_est..]),
            y: col(&y[n_est..]),
        },
    };
    Ok((rec, gap))
}

fn fleet_err(e: FleetError) -> anyhow::Error {
    anyhow!("{e}")
}

/// Fly the experiment on vehicle 0 of `fleet`: take off, OFFBOARD hover, each channel, land.
fn fly(
    fleet: &Fleet,
    rt: &tokio::runtime::Runtime,
    opts: &IdentifyOptions,
    channels: &[(usize, f64)],
) -> anyhow::Result<(Vec<ChannelRecord>, [f64; 6])> {
    let speedup = opts.speedup;
    let wall = |sim_s: f64| Duration::from_secs_f64(sim_s / speedup + 5.0);
    rt.block_on(async {
        fleet.wait_connected(Duration::from_secs(30)).await?;
        // 100 Hz position and attitude (sim time) so the Ts grid interpolates between fresh samples.
        let _ = fleet.set_message_rate(0, 32, 100.0).await;
        let _ = fleet.set_message_rate(0, 30, 100.0).await;
        // The active-setpoint echoes (POSITION_TARGET_LOCAL_NED 85, ATTITUDE_TARGET 83): the input.
        let _ = fleet.set_message_rate(0, 85, 100.0).await;
        let _ = fleet.set_message_rate(0, 83, 100.0).await;
        fleet
            .set_param(0, "MIS_TAKEOFF_ALT", ParamValue::Real32(2.5))
            .await?;
        if opts.connect.is_none() {
            // Our own vehicle: tolerate host stalls of a few wall ms at a high speed-up (the
            // offboard-loss failsafe would end the experiment); a --connect vehicle keeps its own.
            fleet
                .set_param(0, "COM_OF_LOSS_T", ParamValue::Real32(3.0))
                .await?;
        }
        fleet.arm(0, true).await?;
        fleet.takeoff(0, None).await?;
        fleet
            .wait_for(0, "take-off (AUTO.LOITER)", wall(60.0), |v| {
                v.mode == Some(FlightMode::AutoLoiter)
            })
            .await?;
        Ok::<(), FleetError>(())
    })
    .map_err(fleet_err)?;
    let v = fleet.view(0);
    let hover = [v.p_n[0], v.p_n[1], opts.hover_z, 0.0, 0.0, v.euler[2]];
    fleet
        .stream_pose(0, Some(hover.into()))
        .map_err(fleet_err)?;
    let sp = PositionTarget {
        position: Some([hover[0], hover[1], hover[2]]),
        yaw: Some(hover[5]),
        ..PositionTarget::default()
    };
    rt.block_on(fleet.enter_offboard(0, &sp))
        .map_err(fleet_err)?;
    let flown = (|| {
        wait_sim(fleet, 4.0, speedup)?;
        let mut out = Vec::new();
        for &(ch, amp) in channels {
            let schedule = Schedule::new(&opts.periods, opts.validation_period, amp);
            tracing::info!(
                "identify: exciting {} ({} {} around hover, {:.0} s of vehicle time)",
                CHANNEL_NAMES[ch],
                amp,
                if ch < 3 { "m" } else { "rad" },
                schedule.total_s()
            );
            out.push(record_channel(
                fleet, ch, hover, &schedule, opts.ts, speedup,
            )?);
            wait_sim(fleet, 3.0, speedup)?;
        }
        Ok::<_, anyhow::Error>(out)
    })();
    let landed = rt.block_on(async {
        fleet.stream_pose(0, None)?;
        fleet.land(0).await?;
        fleet
            .wait_for(0, "landing and disarm", wall(60.0), |v| !v.armed)
            .await?;
        Ok::<(), FleetError>(())
    });
    let records = flown?;
    landed.map_err(fleet_err)?;
    Ok((records, hover))
}

/// Parse a comma list of numbers.
pub fn parse_list(s: &str, what: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|t| {
            t.trim()
                .parse::<f64>()
                .map_err(|_| format!("--{what} {s:?}: {t:?} is not a number"))
        })
        .collect()
}

fn validate(opts: &IdentifyOptions) -> Result<Vec<(usize, f64)>, String> {
    // Below the vehicle's 1 kHz physics a sample repeats the last; the recording is
    // (experiment length / ts) samples long.
    if !(opts.ts.is_finite() && (0.001..=0.2).contains(&opts.ts)) {
        return Err(format!(
            "--ts {}: the sample time must be in [0.001, 0.2] seconds",
            opts.ts
        ));
    }
    use crate::scenario::bounds;
    if !(opts.speedup.is_finite() && opts.speedup > 0.0 && opts.speedup <= bounds::MAX_SPEEDUP) {
        return Err(format!(
            "--speedup {}: must be a finite number in (0, {}]",
            opts.speedup,
            bounds::MAX_SPEEDUP
        ));
    }
    // An experiment is a few periods long: an hour-long period is already a day of flight.
    let period_ok = |p: f64| p.is_finite() && p >= 4.0 * opts.ts && p <= bounds::MAX_FAULT_S;
    if opts.periods.is_empty()
        || opts.periods.len() > 16
        || opts.periods.iter().any(|&p| !period_ok(p))
    {
        return Err(format!(
            "--periods {:?}: need 1 to 16 periods of at least 4 Ts and at most {} s",
            opts.periods,
            bounds::MAX_FAULT_S
        ));
    }
    if !period_ok(opts.validation_period) {
        return Err(format!(
            "--validation-period {}: must be at least 4 Ts and at most {} s",
            opts.validation_period,
            bounds::MAX_FAULT_S
        ));
    }
    if opts.periods.contains(&opts.validation_period) {
        return Err(format!(
            "the validation period {} s must not be one of the estimation periods",
            opts.validation_period
        ));
    }
    if !(1..=6).contains(&opts.order) {
        return Err(format!("--order {}: must be in 1..=6", opts.order));
    }
    let mut chans = Vec::new();
    for (k, name) in opts.channels.iter().enumerate() {
        let ch = CHANNEL_NAMES
            .iter()
            .position(|c| c == name)
            .ok_or_else(|| {
                format!("--channels: unknown channel {name:?} (expected x, y, z, roll, pitch, yaw)")
            })?;
        let amp = match opts.amplitude.len() {
            1 => opts.amplitude[0],
            6 => opts.amplitude[ch],
            n if n == opts.channels.len() => opts.amplitude[k],
            n => {
                return Err(format!(
                    "--amplitude: {n} values for {} channels (give 1, one per channel, or 6)",
                    opts.channels.len()
                ))
            }
        };
        if !(amp.is_finite() && amp > 0.0) || (ch >= 3 && amp > 0.5) || amp > 100.0 {
            return Err(format!(
                "--amplitude {amp} for {name}: must be > 0 and <= 100 m (<= 0.5 rad for attitude)"
            ));
        }
        chans.push((ch, amp));
    }
    if chans.is_empty() {
        return Err("--channels: no channel given".into());
    }
    Ok(chans)
}

/// Identify every recorded channel.
///
/// # Errors
/// The first channel whose identification fails, named.
pub fn identify_records(
    records: &[ChannelRecord],
    ts: f64,
    order: usize,
) -> anyhow::Result<Vec<ChannelFit>> {
    let fo = FitOptions {
        order,
        method: BMethod::Auto,
        ..FitOptions::default()
    };
    records
        .iter()
        .map(|r| {
            identify_channel(
                CHANNEL_NAMES[r.channel],
                &r.estimation,
                Some(&r.validation),
                ts,
                &fo,
            )
            .with_context(|| format!("identifying channel {}", CHANNEL_NAMES[r.channel]))
        })
        .collect()
}

/// Write the model file and the report directory; returns the properties table.
///
/// # Errors
/// I/O failures, named by path.
pub fn write_outputs(
    fits: &[ChannelFit],
    records: &[ChannelRecord],
    info: &ExperimentInfo,
    order: usize,
    out: &Path,
    dir: &Path,
) -> anyhow::Result<String> {
    let fo = FitOptions {
        order,
        ..FitOptions::default()
    };
    let text = report::model_file(fits, info, &fo).context("serialising the model file")?;
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    std::fs::write(out, text).with_context(|| format!("writing {}", out.display()))?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for (f, r) in fits.iter().zip(records) {
        let est_hat = f.predict(&r.estimation, true).unwrap_or_default();
        let val_hat = f.predict(&r.validation, false).unwrap_or_default();
        let svg = report::fit_svg(f, &r.estimation, &est_hat, Some((&r.validation, &val_hat)));
        let p = dir.join(format!("fit_{}.svg", f.name));
        std::fs::write(&p, svg).with_context(|| format!("writing {}", p.display()))?;
        let mut csv = String::from("t_s,u,y,y_model,segment\n");
        for (seg, d, yh) in [
            ("estimation", &r.estimation, &est_hat),
            ("validation", &r.validation, &val_hat),
        ] {
            let off = if seg == "estimation" {
                0
            } else {
                r.estimation.u.nrows()
            };
            for k in 0..d.u.nrows() {
                csv.push_str(&format!(
                    "{:.4},{},{},{},{seg}\n",
                    (off + k) as f64 * f.ts,
                    d.u[(k, 0)],
                    d.y[(k, 0)],
                    yh.get(k).copied().unwrap_or(f64::NAN)
                ));
            }
        }
        let p = dir.join(format!("data_{}.csv", f.name));
        std::fs::write(&p, csv).with_context(|| format!("writing {}", p.display()))?;
    }
    let table = report::properties_table(fits);
    std::fs::write(dir.join("properties.txt"), &table)
        .with_context(|| format!("writing {}", dir.join("properties.txt").display()))?;
    if fits.len() == 6 {
        let abs = std::fs::canonicalize(out).unwrap_or_else(|_| out.to_path_buf());
        if let Some(scn) = report::scenario_for(
            &abs.to_string_lossy(),
            include_str!("../../../scenarios/paper-linear.toml"),
        ) {
            std::fs::write(dir.join("scenario.toml"), scn)
                .with_context(|| format!("writing {}", dir.join("scenario.toml").display()))?;
        }
    }
    Ok(table)
}

/// A failure before the flight (no `sitl`, ports, a bad endpoint): exit code 2, as bad input.
#[derive(Debug)]
pub struct SetupFailure(pub String);

impl std::fmt::Display for SetupFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SetupFailure {}

/// Fly, identify, write. The library side of `offboard identify`.
///
/// # Errors
/// Setup failures (no sitl, ports), flight failures, identification failures.
pub fn identify(opts: &IdentifyOptions) -> anyhow::Result<IdentifyOutcome> {
    let setup = |e: anyhow::Error| anyhow::Error::new(SetupFailure(format!("{e:#}")));
    let channels = validate(opts).map_err(|e| setup(anyhow!(e)))?;
    let (_child, config) = match &opts.connect {
        Some(addr) => {
            let endpoint =
                Endpoint::from_str(addr).map_err(|e| setup(anyhow!("--connect: {e}")))?;
            (
                None,
                FleetConfig::with_vehicles(vec![VehicleEndpoint {
                    endpoint,
                    sysid: None,
                }]),
            )
        }
        None => {
            let (child, api) = spawn_sitl(
                &find_sitl(opts.sitl.as_deref()).map_err(setup)?,
                opts.speedup,
            )
            .map_err(setup)?;
            (Some(child), FleetConfig::local(1, api))
        }
    };
    // The setpoint stream must beat COM_OF_LOSS_T (1 s of *vehicle* time): at a speed-up K that is
    // 1/K s of wall time, so resend at 20·K Hz (PX4 wants >= 2 Hz of vehicle time).
    let mut config = config;
    config.stream_rate_hz = (20.0 * opts.speedup).clamp(20.0, 500.0);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("tokio runtime")?;
    let fleet = rt
        .block_on(Fleet::connect(config))
        .map_err(|e| setup(fleet_err(e)))?;
    let started = Instant::now();
    let (records, hover) = fly(&fleet, &rt, opts, &channels)?;
    tracing::info!(
        "identify: flight done in {:.1} s wall",
        started.elapsed().as_secs_f64()
    );
    drop(fleet);
    let fits = identify_records(&records, opts.ts, opts.order)?;
    let schedule = Schedule::new(&opts.periods, opts.validation_period, 1.0);
    let info = ExperimentInfo {
        source: match &opts.connect {
            Some(a) => format!("vehicle at {a}"),
            None => "a spawned sitl vehicle".into(),
        },
        ts_s: opts.ts,
        periods_s: opts.periods.clone(),
        validation_period_s: opts.validation_period,
        amplitudes: channels
            .iter()
            .map(|&(c, a)| (CHANNEL_NAMES[c].to_string(), a))
            .collect::<BTreeMap<_, _>>(),
        hover_ned_m: [hover[0], hover[1], hover[2]],
        speedup: opts.speedup,
        estimation_s: schedule.estimation_s,
        validation_s: schedule.validation_s,
    };
    write_outputs(&fits, &records, &info, opts.order, &opts.out, &opts.report)?;
    Ok(IdentifyOutcome {
        fits,
        model_file: opts.out.clone(),
        report_dir: opts.report.clone(),
    })
}

/// `offboard identify`: exit 0 when every channel is stable, NI and SNI; 1 when one is not or
/// the flight failed; 2 for bad input or a setup failure (e.g. no `sitl` executable).
///
/// # Errors
/// Only failures after the flight started (writing outputs); everything else maps to an exit code.
pub fn run_identify(args: IdentifyArgs) -> anyhow::Result<ExitCode> {
    let opts = match args.options() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("offboard identify: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    if !(opts.hover_z.is_finite()
        && opts.hover_z < -0.5
        && opts.hover_z >= -crate::scenario::bounds::MAX_TAKEOFF_M)
    {
        eprintln!(
            "offboard identify: --hover-z {}: must be below -0.5 m and above -{} m (NED z is negative up)",
            opts.hover_z,
            crate::scenario::bounds::MAX_TAKEOFF_M
        );
        return Ok(ExitCode::from(2));
    }
    if let Err(e) = validate(&opts) {
        eprintln!("offboard identify: {e}");
        return Ok(ExitCode::from(2));
    }
    // Refused before flying: only the SISO second order has a solver-free NI fit (§2.4).
    if opts.order != 2 && !cfg!(feature = "sdp") {
        eprintln!(
            "offboard identify: {}",
            IdentError::NeedsSdp(format!(
                "--order {} (an NI-constrained fit of order other than 2)",
                opts.order
            ))
        );
        return Ok(ExitCode::from(2));
    }
    let outcome = match identify(&opts) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("offboard identify: {e:#}");
            let needs_sdp = e.chain().any(|c| {
                matches!(
                    c.downcast_ref::<IdentError>(),
                    Some(IdentError::NeedsSdp(_))
                )
            });
            let code = if needs_sdp || e.downcast_ref::<SetupFailure>().is_some() {
                2
            } else {
                1
            };
            return Ok(ExitCode::from(code));
        }
    };
    print!("{}", report::properties_table(&outcome.fits));
    println!("model: {}", outcome.model_file.display());
    println!("report: {}", outcome.report_dir.display());
    let ok = outcome.fits.iter().all(|f| {
        let p = f.properties();
        p.stable.verdict && p.ni.verdict && p.sni.verdict
    });
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

#[cfg(test)]
mod tests {
    use super::{validate, IdentifyOptions};

    #[test]
    fn every_number_of_identify_is_bounded() {
        assert!(validate(&IdentifyOptions::default()).is_ok());
        type Mutate = fn(&mut IdentifyOptions);
        let bad: [(&str, Mutate); 7] = [
            ("--speedup", |o| o.speedup = 1e12),
            ("--speedup", |o| o.speedup = -0.0),
            ("--periods", |o| o.periods = vec![4.0, 1e18]),
            ("--periods", |o| o.periods = vec![f64::NAN]),
            ("--validation-period", |o| o.validation_period = 1e18),
            ("--ts", |o| o.ts = 1e-300),
            ("--amplitude", |o| o.amplitude = vec![1e30]),
        ];
        for (flag, f) in bad {
            let mut o = IdentifyOptions::default();
            f(&mut o);
            let e = validate(&o).expect_err(flag);
            assert!(e.contains(flag), "{flag}: {e}");
        }
    }
}
