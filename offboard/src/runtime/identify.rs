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
use crate::runtime::sitl_process::{find_sitl, SitlProcess};
use nalgebra::DMatrix;
use proto::{FlightMode, ParamValue, PositionTarget};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::str::FromStr as _;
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
    /// Estimation square-wave periods, s.
    pub periods: Vec<f64>,
    /// Validation square-wave period, s.
    pub validation_period: f64,
    /// Step size A (m for x, y, z; rad for attitude).
    pub amplitude: f64,
    /// Length of the estimation part, s (two cycles of the longest period).
    pub estimation_s: f64,
    /// Length of the validation part, s (two cycles of its period).
    pub validation_s: f64,
}

impl Schedule {
    /// The schedule of these periods and this amplitude.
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

    /// Estimation and validation together, s.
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

/// Everything `offboard identify` takes from its command line (the bin's clap flags fill it
/// in; [`identify`] checks every field before flying).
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
    /// Estimation square-wave periods, s (their mean is applied; two cycles of the longest).
    pub periods: Vec<f64>,
    /// Validation square-wave period, s (not one of `periods`; two cycles).
    pub validation_period: f64,
    /// Sample time of the recorded data, s (vehicle time).
    pub ts: f64,
    /// Model order per channel.
    pub order: usize,
    /// Model file (TOML; loadable as a scenario's plant.model).
    pub out: PathBuf,
    /// Report directory (`fit_<ch>.svg`, `data_<ch>.csv`, `properties.txt`, `scenario.toml`).
    pub report: PathBuf,
    /// Simulation speed-up of the spawned sitl (with `connect`: the vehicle's own speed-up).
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

/// What one identification run produced.
#[derive(Debug, Clone)]
pub struct IdentifyOutcome {
    /// One fit per channel, in the order flown.
    pub fits: Vec<ChannelFit>,
    /// The model file written.
    pub model_file: PathBuf,
    /// The report directory written.
    pub report_dir: PathBuf,
}

/// Recorded data of one channel.
#[derive(Debug, Clone)]
pub struct ChannelRecord {
    /// Channel index (0..6: x, y, z, roll, pitch, yaw).
    pub channel: usize,
    /// The estimation part, offsets from hover on the Ts grid.
    pub estimation: Data,
    /// The validation part, likewise.
    pub validation: Data,
}

fn free_udp_port() -> Result<u16, IdentifyError> {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .map_err(|e| IdentifyError::Setup(format!("finding a free UDP port: {e}")))
}

/// Start one vehicle on free ports; returns the child and the API port offboard listens on.
fn spawn_sitl(binary: &Path, speedup: f64) -> Result<(SitlProcess, u16), IdentifyError> {
    let (api, bind, gcs, gcs_bind) = (
        free_udp_port()?,
        free_udp_port()?,
        free_udp_port()?,
        free_udp_port()?,
    );
    let args = [
        "--instances".to_string(),
        "1".into(),
        "--speedup".into(),
        speedup.to_string(),
        "--api-base".into(),
        format!("127.0.0.1:{api}"),
        "--bind-base".into(),
        bind.to_string(),
        "--gcs".into(),
        format!("127.0.0.1:{gcs}"),
        "--gcs-bind-base".into(),
        gcs_bind.to_string(),
    ];
    let child =
        SitlProcess::start(binary, args, 1).map_err(|e| IdentifyError::Setup(e.to_string()))?;
    Ok((child, api))
}

/// Sim time (s) of the latest LOCAL_POSITION_NED. Not extrapolated by wall time × speed-up:
/// a vehicle that cannot keep its nominal speed-up (a debug build) would then be commanded early;
/// this way a switch lags its grid instant by at most one telemetry period (10 ms at 100 Hz).
fn sim_now(fleet: &Fleet, _speedup: f64) -> (f64, u32) {
    let v = fleet.view(0);
    (f64::from(v.time_boot_ms) / 1000.0, v.time_boot_ms)
}

/// Wait (polling) until `sim` seconds of vehicle time have passed, streaming `hold`.
fn wait_sim(fleet: &Fleet, sim: f64, speedup: f64) -> Result<(), IdentifyError> {
    let (t0, _) = sim_now(fleet, speedup);
    let deadline = Instant::now() + Duration::from_secs_f64(sim / speedup + 10.0);
    while sim_now(fleet, speedup).0 < t0 + sim {
        if Instant::now() > deadline {
            return Err(flight("vehicle time does not advance (telemetry lost?)"));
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
) -> Result<ChannelRecord, IdentifyError> {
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
    last.ok_or_else(|| flight("no recording"))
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
) -> Result<(ChannelRecord, f64), IdentifyError> {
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
            return Err(flight(format!(
                "vehicle left OFFBOARD during the {} experiment (mode {:?}, armed {})",
                CHANNEL_NAMES[channel],
                v.mode.map(|m| m.name()),
                v.armed
            )));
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
            fleet.stream_pose(0, Some(sp.into())).map_err(fleet_err)?;
            last_sent = off;
        }
        if times.last().is_some_and(|&t| t > t_end) {
            break;
        }
        if Instant::now() > deadline {
            return Err(flight(format!(
                "telemetry stopped during the {} experiment",
                CHANNEL_NAMES[channel]
            )));
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    fleet
        .stream_pose(0, Some(hover.into()))
        .map_err(fleet_err)?;
    let n_est = (schedule.estimation_s / ts).round() as usize;
    let n_val = (schedule.validation_s / ts).round() as usize;
    let y = resample(&times, &vals, t0, ts, n_est + n_val).ok_or_else(|| {
        flight(format!(
            "telemetry of the {} experiment does not cover its time span",
            CHANNEL_NAMES[channel]
        ))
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

fn fleet_err(e: FleetError) -> IdentifyError {
    IdentifyError::Flight(e.to_string())
}

fn flight(msg: impl Into<String>) -> IdentifyError {
    IdentifyError::Flight(msg.into())
}

/// Fly the experiment on vehicle 0 of `fleet`: take off, OFFBOARD hover, each channel, land.
fn fly(
    fleet: &Fleet,
    rt: &tokio::runtime::Runtime,
    opts: &IdentifyOptions,
    channels: &[(usize, f64)],
) -> Result<(Vec<ChannelRecord>, [f64; 6]), IdentifyError> {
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
        Ok::<_, IdentifyError>(out)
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

/// Every option checked (first the hover altitude, then the numbers, the channels, and last
/// whether this build can fit the order); returns the channels to excite with their
/// amplitudes. The message names the flag and its value.
fn validate(opts: &IdentifyOptions) -> Result<Vec<(usize, f64)>, String> {
    if !(opts.hover_z.is_finite()
        && opts.hover_z < -0.5
        && opts.hover_z >= -crate::scenario::bounds::MAX_TAKEOFF_M)
    {
        return Err(format!(
            "--hover-z {}: must be below -0.5 m and above -{} m (NED z is negative up)",
            opts.hover_z,
            crate::scenario::bounds::MAX_TAKEOFF_M
        ));
    }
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
    // Refused before flying: only the SISO second order has a solver-free NI fit (§2.4).
    if opts.order != 2 && !cfg!(feature = "sdp") {
        return Err(IdentError::NeedsSdp(format!(
            "--order {} (an NI-constrained fit of order other than 2)",
            opts.order
        ))
        .to_string());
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
) -> Result<Vec<ChannelFit>, IdentifyError> {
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
            .map_err(|error| IdentifyError::Channel {
                channel: CHANNEL_NAMES[r.channel],
                error,
            })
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
) -> Result<String, IdentifyError> {
    let fo = FitOptions {
        order,
        ..FitOptions::default()
    };
    let text = report::model_file(fits, info, &fo).map_err(IdentifyError::ModelFile)?;
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| output("creating", parent, e))?;
    }
    std::fs::write(out, text).map_err(|e| output("writing", out, e))?;
    std::fs::create_dir_all(dir).map_err(|e| output("creating", dir, e))?;
    for (f, r) in fits.iter().zip(records) {
        let est_hat = f.predict(&r.estimation, true).unwrap_or_default();
        let val_hat = f.predict(&r.validation, false).unwrap_or_default();
        let svg = report::fit_svg(f, &r.estimation, &est_hat, Some((&r.validation, &val_hat)));
        let p = dir.join(format!("fit_{}.svg", f.name));
        std::fs::write(&p, svg).map_err(|e| output("writing", &p, e))?;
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
        std::fs::write(&p, csv).map_err(|e| output("writing", &p, e))?;
    }
    let table = report::properties_table(fits);
    std::fs::write(dir.join("properties.txt"), &table)
        .map_err(|e| output("writing", &dir.join("properties.txt"), e))?;
    if fits.len() == 6 {
        let abs = std::fs::canonicalize(out).unwrap_or_else(|_| out.to_path_buf());
        if let Some(scn) = report::scenario_for(
            &abs.to_string_lossy(),
            include_str!("../../../scenarios/paper-linear.toml"),
        ) {
            std::fs::write(dir.join("scenario.toml"), scn)
                .map_err(|e| output("writing", &dir.join("scenario.toml"), e))?;
        }
    }
    Ok(table)
}

/// Why `offboard identify` failed; [`IdentifyError::exit_code`] is the command's exit code.
#[derive(Debug)]
pub enum IdentifyError {
    /// A bad option, named with its value; nothing was started (exit 2).
    Options(String),
    /// Before the flight: the `sitl` child, a free port, the vehicle link (exit 2, as bad
    /// input).
    Setup(String),
    /// The flight: a command refused, the vehicle left OFFBOARD, telemetry stopped (exit 1).
    Flight(String),
    /// Identifying a channel failed (exit 2 when the fit needs the SDP this build leaves out,
    /// else 1).
    Channel {
        /// The channel's name (x, y, z, roll, pitch, yaw).
        channel: &'static str,
        /// What the identification said.
        error: IdentError,
    },
    /// The model file could not be serialised (exit 1).
    ModelFile(toml::ser::Error),
    /// An output could not be written (exit 1).
    Output {
        /// "creating" (a directory) or "writing" (a file).
        action: &'static str,
        /// The path.
        path: PathBuf,
        /// What the OS said.
        error: std::io::Error,
    },
    /// The async runtime of the MAVLink link could not be started (exit 1).
    Runtime(std::io::Error),
}

impl IdentifyError {
    /// The exit code of `offboard identify` for this failure: 2 for bad input and what this
    /// build or host cannot do before flying, 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        match self {
            IdentifyError::Options(_) | IdentifyError::Setup(_) => 2,
            IdentifyError::Channel {
                error: IdentError::NeedsSdp(_),
                ..
            } => 2,
            _ => 1,
        }
    }
}

impl std::fmt::Display for IdentifyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            IdentifyError::Options(s) | IdentifyError::Setup(s) | IdentifyError::Flight(s) => {
                f.write_str(s)
            }
            IdentifyError::Channel { channel, error } => {
                write!(f, "identifying channel {channel}: {error}")
            }
            IdentifyError::ModelFile(e) => write!(f, "serialising the model file: {e}"),
            IdentifyError::Output {
                action,
                path,
                error,
            } => write!(f, "{action} {}: {error}", path.display()),
            IdentifyError::Runtime(e) => write!(f, "tokio runtime: {e}"),
        }
    }
}

impl std::error::Error for IdentifyError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            IdentifyError::Channel { error, .. } => Some(error),
            IdentifyError::ModelFile(e) => Some(e),
            IdentifyError::Output { error, .. } | IdentifyError::Runtime(error) => Some(error),
            _ => None,
        }
    }
}

fn output(action: &'static str, path: &Path, error: std::io::Error) -> IdentifyError {
    IdentifyError::Output {
        action,
        path: path.to_path_buf(),
        error,
    }
}

/// Fly, identify, write. The library side of `offboard identify`.
///
/// # Errors
/// Bad options, setup failures (no sitl, ports), flight failures, identification failures,
/// output failures ([`IdentifyError`]).
pub fn identify(opts: &IdentifyOptions) -> Result<IdentifyOutcome, IdentifyError> {
    let channels = validate(opts).map_err(IdentifyError::Options)?;
    let (_child, config) = match &opts.connect {
        Some(addr) => {
            let endpoint = Endpoint::from_str(addr)
                .map_err(|e| IdentifyError::Setup(format!("--connect: {e}")))?;
            (
                None,
                FleetConfig::with_vehicles(vec![VehicleEndpoint {
                    endpoint,
                    sysid: None,
                }]),
            )
        }
        None => {
            let binary =
                find_sitl(opts.sitl.as_deref()).map_err(|e| IdentifyError::Setup(e.to_string()))?;
            let (child, api) = spawn_sitl(&binary, opts.speedup)?;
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
        .map_err(IdentifyError::Runtime)?;
    let fleet = rt
        .block_on(Fleet::connect(config))
        .map_err(|e| IdentifyError::Setup(e.to_string()))?;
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

/// `offboard identify`: fly, identify and write ([`identify`]), then print the properties
/// table and where the files are. Exit 0 when every channel is stable, NI and SNI; 1 when one
/// is not or the flight failed; 2 for bad input or a setup failure (e.g. no `sitl` executable),
/// with one line on stderr ([`IdentifyError::exit_code`]).
pub fn run_identify(opts: &IdentifyOptions) -> ExitCode {
    let outcome = match identify(opts) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("offboard identify: {e}");
            return ExitCode::from(e.exit_code());
        }
    };
    print!("{}", report::properties_table(&outcome.fits));
    println!("model: {}", outcome.model_file.display());
    println!("report: {}", outcome.report_dir.display());
    let ok = outcome.fits.iter().all(|f| {
        let p = f.properties();
        p.stable.verdict && p.ni.verdict && p.sni.verdict
    });
    if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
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
