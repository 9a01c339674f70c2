//! Command line of the `sitl` binary (DESIGN.md §5) and its validation into a [`FleetConfig`].

use crate::autopilot::{Config, ParamTable};
use clap::{Args, Parser, Subcommand};
use std::net::SocketAddr;
use std::path::PathBuf;

/// Default geodetic origin of the local NED frame (PX4 SITL's Zurich default).
pub const DEFAULT_HOME: [f64; 3] = [47.397742, 8.545594, 488.0];

/// Spawn coordinates and home altitude (m) are within this: offboard's scenario bound and
/// telemetry fence are the same (an f32 LOCAL_POSITION_NED resolves 8 mm there).
pub const MAX_POSITION_M: f64 = 1e5;
/// Vehicles per benchmark size (each is a few hundred bytes of state; more is a typo).
pub const MAX_BENCH_VEHICLES: usize = 1_000_000;
/// Steps per vehicle per repeat, and repeats, of `sitl bench`.
pub const MAX_BENCH_STEPS: usize = 10_000_000;
/// Repeats of `sitl bench` at most.
pub const MAX_BENCH_REPEATS: usize = 1000;
/// Wall seconds per size of `sitl bench-fleet`.
pub const MAX_BENCH_SECONDS: f64 = 3600.0;

#[derive(Debug, Parser)]
#[command(
    name = "sitl",
    version,
    about = "tiltswarm SITL: N multi-tilt tricopters with a PX4-like MAVLink autopilot in one process",
    long_about = "Runs N simulated multi-tilt tricopters, each with its own MAVLink sockets and sysid \
(vehicle i: sysid i+1, compid 1). Vehicle i binds the API port BIND_BASE+i and sends to API_BASE+i, \
and binds the GCS port GCS_BIND_BASE+i and sends to --gcs; each link also answers every peer heard \
from in the last 5 s. One line `READY vehicle=i sysid=.. api_bind=.. api_remote=.. gcs_bind=.. \
gcs_remote=..` is printed per vehicle once its sockets are bound. With --fleet-link (opt-in, \
docs/fleet-link.md) every API link instead travels as records on one shared UDP socket, many \
vehicles per datagram keyed by instance index (the READY lines then end in `api_link=fleet`); \
the GCS links are unchanged. SIGINT/SIGTERM exit cleanly (tlogs and ULogs flushed)."
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub command: Option<Cmd>,
    #[command(flatten)]
    pub run: RunArgs,
    /// More log detail on stderr: -v debug, -vv trace (wins over RUST_LOG).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    /// Only errors on stderr (wins over RUST_LOG and -v).
    #[arg(short, long, global = true)]
    pub quiet: bool,
}

#[derive(Debug, Subcommand)]
pub(crate) enum Cmd {
    /// Physics benchmark: vehicle steps per second (no sockets), medians over repeats.
    Bench(BenchArgs),
    /// Fleet benchmark: the largest fleet held at real time over UDP (speed-up >= 0.99) with
    /// LOCAL_POSITION_NED and ATTITUDE at 50 Hz on the API link of every vehicle.
    BenchFleet(BenchFleetArgs),
}

#[derive(Debug, Args)]
pub(crate) struct RunArgs {
    /// Number of vehicles in this process.
    #[arg(long, default_value_t = 1)]
    pub instances: usize,
    /// Sim time runs at K x wall time (telemetry timestamps are sim time; COMMAND_ACK is still
    /// sent within 0.5 s wall).
    #[arg(long, default_value_t = 1.0)]
    pub speedup: f64,
    /// Physics (and inner-loop) rate in Hz.
    #[arg(long = "rate-hz", default_value_t = 1000.0)]
    pub rate_hz: f64,
    /// Spawn points, NED metres: `grid` (3 m spacing, rows of ceil(sqrt(N))) or `x,y,z;x,y,z;...`
    /// (one per vehicle; z = 0 is the ground).
    #[arg(long, default_value = "grid")]
    pub spawn: String,
    /// TOML file of parameter overrides, `NAME = value` (names as in the PARAM protocol).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Write one `vehicle-<i>.tlog` per vehicle into this directory (every frame sent and
    /// received; timestamps are the start wall time + sim time).
    #[arg(long)]
    pub tlog: Option<PathBuf>,
    /// Write one `vehicle-<i>.ulg` per vehicle into this directory: a PX4 ULog flight log
    /// (PX4 topic names, parameters, STATUSTEXT events as logged strings; docs/ulog.md).
    #[arg(long)]
    pub ulog: Option<PathBuf>,
    /// Sampling rate of the ULog's fast topics (position, attitude, setpoints, actuators,
    /// tiltrotor_smc, tiltrotor_allocation), Hz of sim time; at most the physics rate.
    #[arg(long = "ulog-rate-hz", default_value_t = 50.0)]
    pub ulog_rate_hz: f64,
    /// Ground station address every vehicle's GCS link sends to.
    #[arg(long, default_value = "127.0.0.1:14550")]
    pub gcs: String,
    /// API/offboard link: vehicle i sends to HOST:PORT+i.
    #[arg(long = "api-base", default_value = "127.0.0.1:14540")]
    pub api_base: String,
    /// API/offboard link: vehicle i binds 127.0.0.1:PORT+i.
    #[arg(long = "bind-base", default_value_t = 14580)]
    pub bind_base: u16,
    /// GCS link: vehicle i binds 127.0.0.1:PORT+i.
    #[arg(long = "gcs-bind-base", default_value_t = 18570)]
    pub gcs_bind_base: u16,
    /// Geodetic origin of the local NED frame: LAT,LON,ALT (deg, deg, m AMSL).
    #[arg(long, default_value = "47.397742,8.545594,488.0")]
    pub home: String,
    /// Stepping threads (0 = automatic: one per 128 vehicles, at most the number of cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Fleet link (docs/fleet-link.md): carry every vehicle's API link over ONE UDP socket bound
    /// at HOST:PORT, many vehicles' frames per datagram (records keyed by the instance index
    /// i, not the sysid). The per-vehicle API ports (--bind-base, --api-base) are then not
    /// used; the GCS links are unchanged. Off by default (PX4's per-vehicle ports).
    #[arg(long = "fleet-link", value_name = "HOST:PORT")]
    pub fleet_link: Option<String>,
    /// Fleet link: where its datagrams go (the offboard side's fleet socket); it also answers
    /// every address that sent a vehicle a valid frame, as a per-vehicle link does.
    #[arg(
        long = "fleet-remote",
        value_name = "HOST:PORT",
        default_value = "127.0.0.1:14540"
    )]
    pub fleet_remote: String,
    /// Fleet link: largest datagram (bytes). The default fits a 1,500-byte MTU unfragmented;
    /// on loopback up to 65507 means fewer datagrams.
    #[arg(long = "fleet-max-datagram", default_value_t = proto::fleet_link::DEFAULT_MAX_DATAGRAM)]
    pub fleet_max_datagram: usize,
    /// Telemetry coalescing window (ms, wall): a periodic stream frame may wait this long for
    /// the link's next frames so they share one UDP datagram (replies are never held). Default:
    /// 10 with 100 or more instances (halves the datagrams of large fleets), 0 below (no added
    /// latency). 0 disables.
    #[arg(long = "coalesce-ms")]
    pub coalesce_ms: Option<f64>,
    /// Address the sockets bind to.
    #[arg(long = "bind-host", default_value = "127.0.0.1")]
    pub bind_host: String,
    /// MAVLink 2 signing key file (32 raw bytes or 64 hex characters): every link signs what it
    /// sends and drops unsigned or badly signed input (HEARTBEAT, RADIO_STATUS excepted). Off by
    /// default (MAVSDK cannot sign).
    #[arg(long = "signing-key")]
    pub signing_key: Option<PathBuf>,
    /// With --signing-key: still accept unsigned input (sign outgoing only).
    #[arg(
        long = "signing-accept-unsigned",
        requires = "signing_key",
        conflicts_with = "require_signing"
    )]
    pub signing_accept_unsigned: bool,
    /// With --signing-key: refuse unsigned, badly signed and replayed input (HEARTBEAT,
    /// RADIO_STATUS, ADSB_VEHICLE, COLLISION excepted). This is already what --signing-key alone
    /// does; the flag states it explicitly (issue 7) and cannot be combined with
    /// --signing-accept-unsigned. Refusals are counted per reason and reported by STATUSTEXT.
    #[arg(long = "require-signing", requires = "signing_key")]
    pub require_signing: bool,
    /// With --signing-key: accept unsigned input on this one link only (`api` or `gcs`), e.g.
    /// the API link of a MAVSDK script (MAVSDK cannot sign) while the GCS link stays strict.
    #[arg(long = "signing-unsigned-link", value_parser = ["api", "gcs"], requires = "signing_key")]
    pub signing_unsigned_link: Option<String>,
    /// Injected faults on the API link, both directions: datagram loss in percent (0..100).
    /// Same as PARAM SIM_API_LOSS (settable at run time); deterministic from --fault-seed.
    #[arg(long = "api-loss")]
    pub api_loss: Option<f64>,
    /// Injected latency on the API link, ms, both directions (SIM_API_LAT_MS).
    #[arg(long = "api-latency")]
    pub api_latency: Option<f64>,
    /// Injected jitter on the API link, ms: delay uniform in latency +- jitter (SIM_API_JIT_MS).
    #[arg(long = "api-jitter")]
    pub api_jitter: Option<f64>,
    /// Injected loss on the GCS link, percent (SIM_GCS_LOSS).
    #[arg(long = "gcs-loss")]
    pub gcs_loss: Option<f64>,
    /// Injected latency on the GCS link, ms (SIM_GCS_LAT_MS).
    #[arg(long = "gcs-latency")]
    pub gcs_latency: Option<f64>,
    /// Injected jitter on the GCS link, ms (SIM_GCS_JIT_MS).
    #[arg(long = "gcs-jitter")]
    pub gcs_jitter: Option<f64>,
    /// Seed of the injected-fault random streams (SIM_LINK_SEED); vehicle i uses seed + i.
    #[arg(long = "fault-seed")]
    pub fault_seed: Option<u32>,
    /// What every vehicle senses and flies on (PARAM SIM_SENS_PROF): `ideal` = the true state,
    /// no noise (default); `vision` = IMU, magnetometer, barometer and motion-capture position
    /// (50 Hz, 1 mm, 20 ms) fused by the onboard EKF; `gnss` = the same with GNSS (10 Hz, 0.5 m,
    /// 150 ms). Telemetry then reports the estimate; the truth is HIL_STATE_QUATERNION (off by
    /// default). Figures: docs/sensors.md.
    #[arg(long, value_parser = ["ideal", "vision", "gnss"])]
    pub profile: Option<String>,
    /// Lockstep (docs/lockstep.md): sim time advances only to the instant the clock master (the
    /// first sender of SYSTEM_TIME on the API link) grants with SYSTEM_TIME.time_boot_ms; each
    /// grant is answered by LOCAL_POSITION_NED + ATTITUDE stamped with the instant reached.
    /// Commands, parameters and GCS clients are served at once, never advancing the clock.
    /// Without grants the fleet holds (HEARTBEAT at 10 Hz wall until the first grant, then 1 Hz
    /// while held; a watchdog line after 2 s without one).
    /// --speedup is ignored.
    #[arg(long)]
    pub lockstep: bool,
}

#[derive(Debug, Args)]
pub(crate) struct BenchArgs {
    /// Fleet sizes to time, comma separated.
    #[arg(long, default_value = "1,1000,10000")]
    pub vehicles: String,
    /// Steps per vehicle per repeat.
    #[arg(long, default_value_t = 1000)]
    pub steps: usize,
    /// Repeats (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Sensor profiles to time, comma separated (`ideal`, `vision`, `gnss`): the cost of the
    /// sensors and the estimator per step.
    #[arg(long, default_value = "ideal,vision")]
    pub profile: String,
}

#[derive(Debug, Args)]
pub(crate) struct BenchFleetArgs {
    /// Fleet sizes to try, comma separated, ascending.
    #[arg(long, default_value = "100,250,500,750,1000,1250,1500")]
    pub vehicles: String,
    /// Wall seconds per fleet size.
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
    /// Stepping threads (0 = automatic).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// First port of the bench's sockets (vehicles bind PORT.., receivers PORT+2N..).
    #[arg(long = "port-base", default_value_t = 30000)]
    pub port_base: u16,
    /// Sensor profile of every vehicle (`ideal`, `vision`, `gnss`).
    #[arg(long, default_value = "ideal", value_parser = ["ideal", "vision", "gnss"])]
    pub profile: String,
    /// Every vehicle also writes its ULog into this directory (the logging's cost on the
    /// largest fleet held; files of one size are overwritten by the next).
    #[arg(long)]
    pub ulog: Option<PathBuf>,
}

impl BenchArgs {
    /// # Errors
    /// [`CliError`] naming the flag whose value is out of bounds.
    pub fn validate(&self) -> Result<Vec<usize>, CliError> {
        if !(1..=MAX_BENCH_STEPS).contains(&self.steps) {
            return Err(err(format!(
                "--steps {}: must be in 1..={MAX_BENCH_STEPS}",
                self.steps
            )));
        }
        if !(1..=MAX_BENCH_REPEATS).contains(&self.repeats) {
            return Err(err(format!(
                "--repeats {}: must be in 1..={MAX_BENCH_REPEATS}",
                self.repeats
            )));
        }
        parse_counts("vehicles", &self.vehicles)
    }
}

impl BenchFleetArgs {
    /// # Errors
    /// [`CliError`] naming the flag whose value is out of bounds.
    pub fn validate(&self) -> Result<Vec<usize>, CliError> {
        if !(self.seconds.is_finite() && self.seconds > 0.0 && self.seconds <= MAX_BENCH_SECONDS) {
            return Err(err(format!(
                "--seconds {}: must be in (0, {MAX_BENCH_SECONDS}]",
                self.seconds
            )));
        }
        parse_counts("vehicles", &self.vehicles)
    }
}

/// Validated settings of a fleet run.
#[derive(Debug, Clone)]
pub struct FleetConfig {
    /// Number of vehicles.
    pub instances: usize,
    /// Sim seconds per wall second (`--speedup`).
    pub speedup: f64,
    /// Physics step (s).
    pub dt: f64,
    /// Start position of each vehicle (m, NED).
    pub spawn: Vec<[f64; 3]>,
    /// Parameters every vehicle starts from.
    pub config: Config,
    /// `--tlog`: where the `.tlog` files go.
    pub tlog_dir: Option<PathBuf>,
    /// `--ulog`: where the `.ulg` files go.
    pub ulog_dir: Option<PathBuf>,
    /// The logger's sampling profile (`--ulog-rate-hz`).
    pub ulog_profile: crate::autopilot::LogProfile,
    /// `--gcs`: where every GCS link sends.
    pub gcs: SocketAddr,
    /// `--api-base`: vehicle i's API link sends to this port + i.
    pub api_base: SocketAddr,
    /// Address the vehicles bind.
    pub bind_host: String,
    /// Vehicle i binds its API link at this port + i.
    pub bind_base: u16,
    /// Vehicle i binds its GCS link at this port + i.
    pub gcs_bind_base: u16,
    /// Geodetic origin of the local frame: lat, lon (deg), alt AMSL (m).
    pub home: [f64; 3],
    /// Stepping threads.
    pub threads: usize,
    /// Telemetry coalescing window of every link (see `--coalesce-ms`).
    pub coalesce: std::time::Duration,
    /// Signing key and whether unsigned input is still accepted.
    pub signing: Option<(proto::SigningKey, bool)>,
    /// Link index (0 API, 1 GCS) that accepts unsigned input although signing is required.
    pub signing_unsigned_link: Option<usize>,
    /// `--lockstep`: the clock follows the master's grants instead of the wall clock.
    pub lockstep: bool,
    /// `--fleet-link`: every API link over one shared socket (None: per-vehicle ports).
    pub fleet_link: Option<FleetLinkConfig>,
}

/// The fleet link's settings (`--fleet-link`, `--fleet-remote`, `--fleet-max-datagram`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FleetLinkConfig {
    /// Where the fleet socket binds.
    pub bind: SocketAddr,
    /// Where its datagrams go.
    pub remote: SocketAddr,
    /// Largest datagram, bytes.
    pub max_datagram: usize,
}

/// A bad command-line value or params file: the message names the flag/file, the field and why.
#[derive(Debug, Clone, PartialEq)]
pub struct CliError(pub String);

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for CliError {}

fn err(s: impl Into<String>) -> CliError {
    CliError(s.into())
}

/// A send-to address flag (`--gcs`, `--api-base`) in proto's endpoint grammar: `HOST:PORT` or
/// `udpout:HOST:PORT`, resolved to its first IPv4 address.
fn resolve(flag: &str, s: &str) -> Result<SocketAddr, CliError> {
    proto::endpoint::parse_remote(s).map_err(|e| err(format!("--{flag} {s}: {}", e.reason)))
}

fn floats(flag: &str, s: &str, n: usize) -> Result<Vec<f64>, CliError> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|x| x.trim().parse::<f64>()).collect();
    let v = v.map_err(|e| err(format!("--{flag} {s}: {e}")))?;
    if v.len() != n || v.iter().any(|x| !x.is_finite()) {
        return Err(err(format!(
            "--{flag} {s}: expected {n} finite comma-separated numbers"
        )));
    }
    Ok(v)
}

/// Spawn points for `n` vehicles from `grid` or `x,y,z;x,y,z;...`.
///
/// # Errors
/// [`CliError`] for a malformed point, a count that does not match, or a point below ground.
pub fn parse_spawn(s: &str, n: usize) -> Result<Vec<[f64; 3]>, CliError> {
    if s.trim() == "grid" {
        let cols = (n as f64).sqrt().ceil().max(1.0) as usize;
        return Ok((0..n)
            .map(|i| [(i / cols) as f64 * 3.0, (i % cols) as f64 * 3.0, 0.0])
            .collect());
    }
    let pts: Result<Vec<[f64; 3]>, CliError> = s
        .split(';')
        .filter(|p| !p.trim().is_empty())
        .map(|p| floats("spawn", p, 3).map(|v| [v[0], v[1], v[2]]))
        .collect();
    let pts = pts?;
    if pts.len() != n {
        return Err(err(format!(
            "--spawn: {} points given for --instances {n}",
            pts.len()
        )));
    }
    if let Some(p) = pts.iter().find(|p| p[2] > 0.0) {
        return Err(err(format!(
            "--spawn: point {p:?} is below the ground (NED z > 0)"
        )));
    }
    if let Some(p) = pts
        .iter()
        .find(|p| p.iter().any(|c| c.abs() > MAX_POSITION_M))
    {
        return Err(err(format!(
            "--spawn: point {p:?} is farther than {MAX_POSITION_M} m from the origin on an axis"
        )));
    }
    Ok(pts)
}

/// Applies a TOML file of `NAME = value` overrides to `config`.
///
/// # Errors
/// [`CliError`] naming the file, the parameter and the reason.
pub fn load_params_file(path: &std::path::Path, config: Config) -> Result<Config, CliError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| err(format!("{}: {e}", path.display())))?;
    parse_params(&text, path, config)
}

/// [`load_params_file`] on text already read (`path` only names it in errors; fuzzed in
/// fuzz/bodies/params.rs).
///
/// # Errors
/// [`CliError`] naming the file, the parameter and the reason.
pub fn parse_params(
    text: &str,
    path: &std::path::Path,
    config: Config,
) -> Result<Config, CliError> {
    let table: toml::Table = text
        .parse()
        .map_err(|e| err(format!("{}: {e}", path.display())))?;
    let mut params = ParamTable::new(config);
    for (name, value) in &table {
        let v = match value {
            toml::Value::Integer(i) => *i as f64,
            toml::Value::Float(f) => *f,
            toml::Value::Boolean(b) => f64::from(u8::from(*b)),
            other => {
                return Err(err(format!(
                    "{}: {name}: expected a number, found {}",
                    path.display(),
                    other.type_str()
                )))
            }
        };
        let index = params
            .index_of(name)
            .ok_or_else(|| err(format!("{}: {name}: unknown parameter", path.display())))?;
        params
            .set_f64(index, v)
            .map_err(|e| err(format!("{}: {e}", path.display())))?;
    }
    Ok(params.config().clone())
}

impl RunArgs {
    /// Validates the flags into a [`FleetConfig`].
    ///
    /// # Errors
    /// [`CliError`] naming the flag and the problem.
    pub fn validate(&self) -> Result<FleetConfig, CliError> {
        if self.instances == 0 {
            return Err(err("--instances must be >= 1"));
        }
        if !(self.speedup.is_finite() && self.speedup > 0.0 && self.speedup <= 1000.0) {
            return Err(err(format!(
                "--speedup {}: must be in (0, 1000]",
                self.speedup
            )));
        }
        if !(self.rate_hz.is_finite() && (50.0..=100_000.0).contains(&self.rate_hz)) {
            return Err(err(format!(
                "--rate-hz {}: must be in [50, 100000]",
                self.rate_hz
            )));
        }
        let last = |base: u16, flag: &str| {
            usize::from(base)
                .checked_add(self.instances - 1)
                .filter(|p| *p <= 65535)
                .map(|_| ())
                .ok_or_else(|| {
                    err(format!(
                        "--{flag} {base} + {} instances exceeds port 65535",
                        self.instances
                    ))
                })
        };
        last(self.bind_base, "bind-base")?;
        last(self.gcs_bind_base, "gcs-bind-base")?;
        let api_base = resolve("api-base", &self.api_base)?;
        last(api_base.port(), "api-base")?;
        let gcs = resolve("gcs", &self.gcs)?;
        let h = floats("home", &self.home, 3)?;
        if h[0].abs() > 90.0 || h[1].abs() > 180.0 {
            return Err(err(format!(
                "--home {}: latitude/longitude out of range",
                self.home
            )));
        }
        if h[2].abs() > MAX_POSITION_M {
            return Err(err(format!(
                "--home {}: altitude beyond +-{MAX_POSITION_M} m",
                self.home
            )));
        }
        let mut config = Config::default();
        if let Some(p) = &self.params {
            config = load_params_file(p, config)?;
        }
        config = self.apply_fault_flags(config)?;
        if let Some(p) = &self.profile {
            config.sensors.profile = crate::core::Profile::parse(p)
                .ok_or_else(|| err(format!("--profile {p}: expected ideal, vision or gnss")))?;
        }
        let signing = match &self.signing_key {
            Some(p) => Some((
                proto::SigningKey::from_file(p).map_err(|e| err(format!("--signing-key: {e}")))?,
                self.signing_accept_unsigned,
            )),
            None => None,
        };
        Ok(FleetConfig {
            signing,
            signing_unsigned_link: self
                .signing_unsigned_link
                .as_deref()
                .map(|l| usize::from(l == "gcs")),
            instances: self.instances,
            speedup: self.speedup,
            dt: 1.0 / self.rate_hz,
            spawn: parse_spawn(&self.spawn, self.instances)?,
            config,
            tlog_dir: self.tlog.clone(),
            ulog_dir: self.ulog.clone(),
            ulog_profile: self.ulog_profile()?,
            gcs,
            api_base,
            bind_host: self.bind_host.clone(),
            bind_base: self.bind_base,
            gcs_bind_base: self.gcs_bind_base,
            home: [h[0], h[1], h[2]],
            threads: self.threads,
            coalesce: self.coalesce()?,
            lockstep: self.lockstep,
            fleet_link: self.fleet_link()?,
        })
    }
}

impl RunArgs {
    /// `--fleet-link`, `--fleet-remote`, `--fleet-max-datagram` (None without `--fleet-link`).
    fn fleet_link(&self) -> Result<Option<FleetLinkConfig>, CliError> {
        let Some(b) = &self.fleet_link else {
            return Ok(None);
        };
        if self.lockstep {
            return Err(err(
                "--fleet-link: not available with --lockstep (the lockstep clock runs on per-vehicle API links)",
            ));
        }
        let bind = resolve("fleet-link", b)?;
        let remote = resolve("fleet-remote", &self.fleet_remote)?;
        let n = self.fleet_max_datagram;
        if !(proto::fleet_link::MIN_DATAGRAM..=proto::fleet_link::MAX_DATAGRAM_LIMIT).contains(&n) {
            return Err(err(format!(
                "--fleet-max-datagram {n}: must be in {}..={} bytes",
                proto::fleet_link::MIN_DATAGRAM,
                proto::fleet_link::MAX_DATAGRAM_LIMIT
            )));
        }
        if self.instances > u32::MAX as usize {
            return Err(err("--fleet-link: too many instances for a u32 index"));
        }
        Ok(Some(FleetLinkConfig {
            bind,
            remote,
            max_datagram: n,
        }))
    }

    /// `--ulog-rate-hz` into the logger's profile (the slow topics keep their rates).
    fn ulog_profile(&self) -> Result<crate::autopilot::LogProfile, CliError> {
        let hz = self.ulog_rate_hz;
        if !(hz.is_finite() && hz > 0.0 && hz <= self.rate_hz) {
            return Err(err(format!(
                "--ulog-rate-hz {hz}: must be > 0 and at most --rate-hz ({})",
                self.rate_hz
            )));
        }
        Ok(crate::autopilot::LogProfile {
            fast_hz: hz,
            ..crate::autopilot::LogProfile::default()
        })
    }

    /// `--coalesce-ms`, or its default for `--instances` (see the flag's help).
    fn coalesce(&self) -> Result<std::time::Duration, CliError> {
        let ms = match self.coalesce_ms {
            Some(ms) if !(ms.is_finite() && (0.0..=1000.0).contains(&ms)) => {
                return Err(CliError(format!(
                    "--coalesce-ms: {ms} is not a number of milliseconds in 0..=1000"
                )));
            }
            Some(ms) => ms,
            None if self.instances >= super::link::COALESCE_FROM_VEHICLES => {
                super::link::STREAM_COALESCE.as_secs_f64() * 1e3
            }
            None => 0.0,
        };
        Ok(std::time::Duration::from_secs_f64(ms * 1e-3))
    }

    /// The link-fault flags written into their SIM_* params (range-checked like a PARAM_SET).
    fn apply_fault_flags(&self, config: Config) -> Result<Config, CliError> {
        let flags = [
            ("api-loss", "SIM_API_LOSS", self.api_loss),
            ("api-latency", "SIM_API_LAT_MS", self.api_latency),
            ("api-jitter", "SIM_API_JIT_MS", self.api_jitter),
            ("gcs-loss", "SIM_GCS_LOSS", self.gcs_loss),
            ("gcs-latency", "SIM_GCS_LAT_MS", self.gcs_latency),
            ("gcs-jitter", "SIM_GCS_JIT_MS", self.gcs_jitter),
            (
                "fault-seed",
                "SIM_LINK_SEED",
                self.fault_seed.map(f64::from),
            ),
        ];
        let mut params = ParamTable::new(config);
        for (flag, name, value) in flags {
            let Some(v) = value else { continue };
            let i = params
                .index_of(name)
                .ok_or_else(|| err(format!("--{flag}: no parameter {name}")))?;
            params
                .set_f64(i, v)
                .map_err(|e| err(format!("--{flag} {v}: {e}")))?;
        }
        Ok(params.config().clone())
    }
}

/// Comma-separated positive integers (`--vehicles 1,1000`).
///
/// # Errors
/// [`CliError`] for anything else.
pub fn parse_counts(flag: &str, s: &str) -> Result<Vec<usize>, CliError> {
    let v: Result<Vec<usize>, _> = s.split(',').map(|x| x.trim().parse::<usize>()).collect();
    let v = v.map_err(|e| err(format!("--{flag} {s}: {e}")))?;
    if v.is_empty() || v.contains(&0) {
        return Err(err(format!("--{flag} {s}: expected positive integers")));
    }
    if let Some(n) = v.iter().find(|&&n| n > MAX_BENCH_VEHICLES) {
        return Err(err(format!("--{flag} {n}: at most {MAX_BENCH_VEHICLES}")));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn remote_address_flags_use_protos_endpoint_grammar() {
        use clap::Parser;
        let run = |argv: &[&str]| {
            Cli::try_parse_from(std::iter::once("sitl").chain(argv.iter().copied()))
                .unwrap()
                .run
                .validate()
        };
        let c = run(&[
            "--gcs",
            "udpout:127.0.0.1:14551",
            "--api-base",
            "localhost:15540",
        ])
        .unwrap();
        assert_eq!(c.gcs, "127.0.0.1:14551".parse().unwrap());
        assert_eq!(c.api_base, "127.0.0.1:15540".parse().unwrap());
        for (argv, want) in [
            (["--gcs", "127.0.0.1"], "--gcs 127.0.0.1: not HOST:PORT"),
            (
                ["--gcs", ":14550"],
                "--gcs :14550: a remote address needs a host",
            ),
            (
                ["--api-base", "udpin:0.0.0.0:14540"],
                "--api-base udpin:0.0.0.0:14540: a remote address is sent to",
            ),
            (
                ["--gcs", "127.0.0.1:70000"],
                "--gcs 127.0.0.1:70000: the port is not a number in 1..65535",
            ),
        ] {
            let e = run(&argv).unwrap_err().0;
            assert!(e.starts_with(want), "{e}");
        }
    }

    #[test]
    fn grid_spawn_rows_of_ceil_sqrt() {
        let p = parse_spawn("grid", 5).unwrap();
        assert_eq!(p.len(), 5);
        assert_eq!(p[0], [0.0, 0.0, 0.0]);
        assert_eq!(p[2], [0.0, 6.0, 0.0]);
        assert_eq!(p[3], [3.0, 0.0, 0.0]);
    }

    #[test]
    fn explicit_spawn_checked() {
        assert_eq!(
            parse_spawn("1,2,0;3,4,-1", 2).unwrap(),
            vec![[1.0, 2.0, 0.0], [3.0, 4.0, -1.0]]
        );
        assert!(parse_spawn("1,2,0", 2).is_err());
        assert!(parse_spawn("1,2", 1).is_err());
        assert!(parse_spawn("0,0,0.1", 1)
            .unwrap_err()
            .0
            .contains("below the ground"));
        assert!(parse_spawn("0,0,nan", 1).is_err());
    }

    #[test]
    fn coalescing_window_default_follows_the_fleet_size_and_the_flag_is_checked() {
        use clap::Parser;
        let window = |argv: &[&str]| {
            let cli =
                Cli::try_parse_from(std::iter::once("sitl").chain(argv.iter().copied())).unwrap();
            cli.run.coalesce()
        };
        let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
        // Boundary: 99 instances send at once, 100 coalesce 10 ms.
        assert_eq!(ms(window(&["--instances", "99"]).unwrap()), 0.0);
        assert_eq!(ms(window(&["--instances", "100"]).unwrap()), 10.0);
        assert_eq!(
            ms(window(&["--instances", "1", "--coalesce-ms", "4"]).unwrap()),
            4.0
        );
        assert_eq!(
            ms(window(&["--instances", "500", "--coalesce-ms", "0"]).unwrap()),
            0.0
        );
        for bad in ["-1", "NaN", "inf", "1000.5"] {
            let e = window(&[&format!("--coalesce-ms={bad}")]).unwrap_err();
            assert!(e.0.contains("--coalesce-ms"), "{e}");
        }
    }

    #[test]
    fn counts() {
        assert_eq!(parse_counts("vehicles", "1, 1000").unwrap(), vec![1, 1000]);
        assert!(parse_counts("vehicles", "0").is_err());
        assert!(parse_counts("vehicles", "x").is_err());
        assert!(parse_counts("vehicles", &MAX_BENCH_VEHICLES.to_string()).is_ok());
        assert!(
            parse_counts("vehicles", &(MAX_BENCH_VEHICLES + 1).to_string())
                .unwrap_err()
                .0
                .contains("--vehicles")
        );
    }

    #[test]
    fn every_numeric_flag_is_bounded() {
        use clap::Parser;
        let run = |argv: &[&str]| {
            let cli =
                Cli::try_parse_from(std::iter::once("sitl").chain(argv.iter().copied())).unwrap();
            cli.run.validate().map(|_| ())
        };
        for (argv, flag) in [
            (&["--speedup", "1e12"][..], "--speedup"),
            (&["--speedup=-0.0"][..], "--speedup"),
            (&["--speedup", "NaN"][..], "--speedup"),
            (&["--rate-hz", "1e12"][..], "--rate-hz"),
            (&["--rate-hz", "1e-300"][..], "--rate-hz"),
            (&["--instances", "1000000000"][..], "--bind-base"),
            (&["--spawn", "1e30,0,0"][..], "--spawn"),
            (&["--spawn", "nan,0,0"][..], "--spawn"),
            (&["--home", "47,8,1e18"][..], "--home"),
            (&["--coalesce-ms", "1e18"][..], "--coalesce-ms"),
            (&["--api-latency", "1e18"][..], "--api-latency"),
            (&["--api-loss", "NaN"][..], "--api-loss"),
        ] {
            let e = run(argv).expect_err(&format!("{argv:?} accepted"));
            assert!(e.0.contains(flag), "{argv:?}: {e}");
        }
        assert!(run(&["--spawn", "1e5,0,0"]).is_ok());
        let bench = |argv: &[&str]| match Cli::try_parse_from(
            std::iter::once("sitl").chain(argv.iter().copied()),
        )
        .unwrap()
        .command
        {
            Some(Cmd::Bench(b)) => b.validate().map(|_| ()),
            Some(Cmd::BenchFleet(b)) => b.validate().map(|_| ()),
            None => unreachable!(),
        };
        for (argv, flag) in [
            (&["bench", "--steps", "1000000000000"][..], "--steps"),
            (&["bench", "--repeats", "0"][..], "--repeats"),
            (&["bench", "--vehicles", "1000000000"][..], "--vehicles"),
            (&["bench-fleet", "--seconds", "NaN"][..], "--seconds"),
            (&["bench-fleet", "--seconds", "1e18"][..], "--seconds"),
            (&["bench-fleet", "--seconds=-0.0"][..], "--seconds"),
        ] {
            let e = bench(argv).expect_err(&format!("{argv:?} accepted"));
            assert!(e.0.contains(flag), "{argv:?}: {e}");
        }
        assert!(bench(&[
            "bench",
            "--steps",
            "10",
            "--repeats",
            "1",
            "--vehicles",
            "1"
        ])
        .is_ok());
    }
}
