//! The clap flags of `offboard run`, `offboard monitor` and `offboard identify`, turned into
//! the library's typed options.

use offboard::monitor::{MonitorOptions, SortColumn, MONITOR_RCVBUF};
use offboard::runtime::identify::IdentifyOptions;
use offboard::sweep::SweepOptions;
use std::path::PathBuf;

/// `offboard run` flags (clap), turned into [`offboard::app::RunOptions`].
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// Scenario TOML file (see scenarios/README.md).
    scenario: PathBuf,
    /// Output directory [default: runs/<scenario name>/].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Simulation speed-up for the SITL fleet (overrides the file's `speedup`; the linear
    /// plant always runs as fast as it can).
    #[arg(long)]
    speedup: Option<f64>,
    /// Connect to vehicles already running (e.g. udpin:0.0.0.0:14540), one per agent,
    /// instead of starting `sitl`.
    #[arg(long, num_args = 1..)]
    connect: Vec<String>,
    /// Path of the `sitl` executable [default: beside this executable].
    #[arg(long)]
    sitl: Option<PathBuf>,
    /// Continue an interrupted run: from the scenario time in DIR/resume.json (written by
    /// the interrupted run), or from 0 if there is none. Vehicles found armed in the air
    /// (holding in their offboard-loss failsafe) are taken back into OFFBOARD where they
    /// are, without a new take-off (that happens with or without this flag).
    #[arg(long)]
    resume: bool,
    /// Continue from this scenario time (s) instead (implies --resume).
    #[arg(long, value_name = "SECONDS")]
    resume_at: Option<f64>,
    /// Injected packet loss on every sitl link, percent (overrides plant.sitl.link_loss_pct).
    #[arg(long, value_name = "PCT")]
    link_loss: Option<f64>,
    /// Injected latency on every sitl link, ms (overrides plant.sitl.link_latency_ms).
    #[arg(long, value_name = "MS")]
    link_latency: Option<f64>,
    /// Injected jitter on every sitl link, ms (overrides plant.sitl.link_jitter_ms).
    #[arg(long, value_name = "MS")]
    link_jitter: Option<f64>,
    /// Per-agent deployment: fly only agent K (1..=N, sysid K) with its own share of (19),
    /// reading its neighbours' telemetry from `deployment.agents.listen` (one process per
    /// agent; start `sitl` yourself). --connect then gives this agent's vehicle link only.
    /// Writes summary.json into --out [default: runs/<scenario>/agent-<K>/].
    #[arg(long, value_name = "K", allow_negative_numbers = true)]
    agent: Option<i64>,
    /// With --agent: the common epoch of scenario time 0, UNIX seconds (the same for every
    /// agent; clocks synchronised, e.g. NTP). Without it each agent starts once its vehicle
    /// and all its neighbours are seen armed in OFFBOARD.
    #[arg(long, value_name = "UNIX_SECONDS", requires = "agent")]
    start_at: Option<f64>,
    /// One-machine launcher of the per-agent deployment: start the `sitl` fleet and one
    /// `offboard run SCENARIO --agent K --start-at T` process per agent (T = now +
    /// --start-delay), results in --out/agent-K/ and logs in --out/agent-K.log. --link-* apply
    /// to the sitl fleet it starts.
    #[arg(long, conflicts_with_all = ["agent", "connect", "resume", "resume_at"])]
    agents_local: bool,
    /// With --agents-local: seconds from launch to the common start [default: 8; take-off and OFFBOARD take about 3 s at speed-up 2].
    #[arg(long, value_name = "SECONDS", requires = "agents_local")]
    start_delay: Option<f64>,
    /// The sitl fleet this run starts writes one PX4 ULog per vehicle (vehicle-<i>.ulg, i
    /// from 0) into the output directory, beside the tlogs (sets plant.sitl.ulog = true;
    /// docs/ulog.md). Vehicles reached with --connect log only if their sitl has --ulog.
    #[arg(long, conflicts_with_all = ["agent", "connect"])]
    ulog: bool,
    /// Lockstep (same as `lockstep = true` in the scenario; docs/lockstep.md): the SITL
    /// fleet's clock advances one control period at a time, granted by this runner, so the
    /// flight is bit-for-bit reproducible and runs as fast as the CPU allows (--speedup is
    /// unused). Starts `sitl --lockstep`; with --connect the vehicles must run with it.
    #[arg(long, conflicts_with_all = ["agent", "agents_local"])]
    lockstep: bool,
}

impl From<RunArgs> for offboard::app::RunOptions {
    fn from(a: RunArgs) -> Self {
        offboard::app::RunOptions {
            scenario: a.scenario,
            out: a.out,
            speedup: a.speedup,
            connect: a.connect,
            sitl: a.sitl,
            resume: a.resume,
            resume_at: a.resume_at,
            link_loss: a.link_loss,
            link_latency: a.link_latency,
            link_jitter: a.link_jitter,
            agent: a.agent,
            start_at: a.start_at,
            agents_local: a.agents_local,
            start_delay: a.start_delay,
            ulog: a.ulog,
            lockstep: a.lockstep,
        }
    }
}

/// `offboard monitor` flags (clap), turned into [`MonitorOptions`].
#[derive(clap::Args, Debug)]
pub struct MonitorArgs {
    /// Where to listen: udpin:HOST:PORT (bind and wait) or udpout:HOST:PORT (send a GCS heartbeat
    /// there first, e.g. to one vehicle's GCS port 18570+i).
    #[arg(long, default_value = "udpin:0.0.0.0:14550")]
    listen: String,
    /// Print the table as plain text once after SECS seconds and exit (exit 1 if no vehicle was heard).
    #[arg(long, value_name = "SECS")]
    once: Option<f64>,
    /// Plain text instead of the terminal UI: print the table every second (the default when
    /// stdout is not a terminal).
    #[arg(long)]
    plain: bool,
    /// Initial sort column (`s` cycles it in the UI).
    #[arg(long, value_enum, default_value = "sysid")]
    sort: Sort,
    /// Receive buffer to ask the kernel for, bytes (0: keep the system default). The whole
    /// fleet's GCS telemetry arrives on this one socket; Linux caps the request at
    /// net.core.rmem_max (docs/performance.md).
    #[arg(long, value_name = "BYTES", default_value_t = MONITOR_RCVBUF)]
    rcvbuf: usize,
}

/// [`SortColumn`] as a flag value.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Sort {
    /// Order of first appearance.
    Seen,
    Sysid,
    Mode,
    Armed,
    /// Altitude (-z).
    Alt,
    /// Setpoint error.
    Err,
    Rate,
    Loss,
}

impl From<MonitorArgs> for MonitorOptions {
    fn from(a: MonitorArgs) -> Self {
        let sort = match a.sort {
            Sort::Seen => SortColumn::Seen,
            Sort::Sysid => SortColumn::Sysid,
            Sort::Mode => SortColumn::Mode,
            Sort::Armed => SortColumn::Armed,
            Sort::Alt => SortColumn::Alt,
            Sort::Err => SortColumn::Err,
            Sort::Rate => SortColumn::Rate,
            Sort::Loss => SortColumn::Loss,
        };
        MonitorOptions {
            listen: a.listen,
            once: a.once,
            plain: a.plain,
            sort,
            rcvbuf: a.rcvbuf,
        }
    }
}

/// `offboard identify` flags (clap), turned into [`IdentifyOptions`] by
/// [`IdentifyArgs::options`].
#[derive(Debug, Clone, clap::Args)]
pub struct IdentifyArgs {
    /// Identify a vehicle already running: its API link (e.g. udpin:0.0.0.0:14540).
    #[arg(long, conflicts_with = "spawn")]
    connect: Option<String>,
    /// Start one `sitl` vehicle on free ports (the default without --connect).
    #[arg(long)]
    spawn: bool,
    /// Path of the `sitl` executable [default: beside this executable].
    #[arg(long)]
    sitl: Option<PathBuf>,
    /// Channels to excite, one at a time.
    #[arg(long, default_value = "x,y,z,roll,pitch,yaw")]
    channels: String,
    /// Square-wave amplitude around hover: one value, one per channel, or six (m for x, y, z;
    /// rad for roll, pitch, yaw).
    #[arg(long, default_value = "0.5,0.5,0.5,0.1,0.1,0.1")]
    amplitude: String,
    /// Estimation square-wave periods, s (their mean is applied; two cycles of the longest).
    #[arg(long, default_value = "4,13")]
    periods: String,
    /// Validation square-wave period, s (not one of --periods; two cycles).
    #[arg(long, default_value_t = 7.0)]
    validation_period: f64,
    /// Sample time of the recorded data, s (vehicle time).
    #[arg(long, default_value_t = 0.02)]
    ts: f64,
    /// Model order per channel.
    #[arg(long, default_value_t = 2)]
    order: usize,
    /// Model file (TOML; loadable as a scenario's plant.model).
    #[arg(long, default_value = "identified-model.toml")]
    out: PathBuf,
    /// Report directory (fit_<ch>.svg, data_<ch>.csv, properties.txt, scenario.toml).
    #[allow(
        rustdoc::invalid_html_tags,
        reason = "clap prints this doc as the flag's help: <ch> is a placeholder"
    )]
    #[arg(long, default_value = "runs/identify")]
    report: PathBuf,
    /// Simulation speed-up of the spawned sitl (with --connect: the vehicle's own speed-up).
    #[arg(long, default_value_t = 5.0)]
    speedup: f64,
    /// Hover altitude as NED z, m (negative is up).
    #[arg(long, default_value_t = -3.0, allow_hyphen_values = true)]
    hover_z: f64,
}

impl IdentifyArgs {
    /// The options these flags give (the library checks their values before flying).
    ///
    /// # Errors
    /// A message naming a comma list that is not all numbers.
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

/// A comma list of numbers; the message names the flag `--what`, the list and the bad item.
fn parse_list(s: &str, what: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|t| {
            t.trim()
                .parse::<f64>()
                .map_err(|_| format!("--{what} {s:?}: {t:?} is not a number"))
        })
        .collect()
}

/// `offboard sweep` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct SweepArgs {
    /// Scenario TOML file (not with --collect).
    #[arg(required_unless_present = "collect")]
    pub scenario: Option<PathBuf>,
    /// NAME=VALUES: a list (beta=0.5,1,2) or a range LO:HI:N (beta=0.5:4:8, N points, both
    /// ends included). Several --param: the grid product. Names: beta, gain (all Sigma_c
    /// channels scaled), gain_x .. gain_yaw, loss (%), latency (ms), jitter (ms), wind (= wind_n),
    /// wind_e, wind_d (m/s), mass and inertia (plant scale factors), profile (ideal, vision,
    /// gnss); the ones after gain_yaw for plant.kind = "sitl".
    #[arg(long = "param", value_name = "NAME=VALUES")]
    pub params: Vec<String>,
    /// Bisect the stability boundary along this parameter (only beta), per phase, between the
    /// last converged and the first non-converged value. Without --param beta the start grid
    /// is beta* x 0.25, 0.5, 0.75, 0.9, 1.1, 1.5 (or the scenario's beta x 0.25 .. 8).
    #[arg(long, value_name = "beta")]
    pub bisect: Option<String>,
    /// Bisection stops when (hi - lo) / lo is at most this.
    #[arg(long, default_value_t = offboard::sweep::DEFAULT_BISECT_TOL)]
    pub bisect_tol: f64,
    /// Runs in parallel (each SITL fleet on its own port block).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Each grid point flown R times.
    #[arg(long, default_value_t = 1)]
    pub repeats: usize,
    /// Set the scenario's `lockstep = true` for every run.
    #[arg(long)]
    pub lockstep: bool,
    #[allow(
        rustdoc::invalid_html_tags,
        reason = "clap prints this doc as the flag's help: <scenario> is a placeholder"
    )]
    /// Output folder [default: runs/<scenario>-sweep/]; one run-NNNN/ subfolder per run. With
    /// --run-one: the run's own folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print one self-contained command line per run (ports and folder included) instead of
    /// running; run them anywhere, then `offboard sweep --collect DIR`.
    #[arg(long, conflicts_with_all = ["collect", "run_one"])]
    pub emit_commands: bool,
    /// Build sweep.json, sweep.csv and stability.svg from the run folders in DIR.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["run_one", "bisect"])]
    pub collect: Option<PathBuf>,
    /// Fly one grid point (every --param with one value) into --out (what --emit-commands prints).
    #[arg(long, requires = "out")]
    pub run_one: bool,
    /// With --run-one: the run's number in the sweep.
    #[arg(long, default_value_t = 0, requires = "run_one")]
    pub index: usize,
    /// With --run-one: the repeat number.
    #[arg(long, default_value_t = 0, requires = "run_one")]
    pub repeat: usize,
    /// First UDP port of the SITL fleets: run slot k uses a block of 3 x agents ports from
    /// port_base + k x block (api, bind and gcs-bind bases).
    #[arg(long, default_value_t = offboard::sweep::DEFAULT_PORT_BASE)]
    pub port_base: u16,
    /// Hold each phase this long after its end for the classification, s [default: 20000 for a
    /// linear plant, 0 for sitl: the second half of the phase as flown].
    #[arg(long)]
    pub hold_s: Option<f64>,
    /// Attitude formation offsets added to every phase of every run (so the classification sees
    /// the attitude loops move), rad, alternating sign per agent [default: 0.1 for a linear
    /// plant, 0 for sitl].
    #[arg(long)]
    pub probe_rad: Option<f64>,
    /// Relative amplitude change over the window beyond which a statistically significant
    /// trend counts as growing / decaying (the effect size; significance is tested as well).
    #[arg(long, default_value_t = offboard::sweep::DEFAULT_GROWTH_TOL)]
    pub growth_tol: f64,
    /// Path of the `sitl` executable [default: beside this executable].
    #[arg(long)]
    pub sitl: Option<PathBuf>,
    /// Speed-up of every SITL run (overrides the file's `speedup`).
    #[arg(long)]
    pub speedup: Option<f64>,
}

impl From<SweepArgs> for SweepOptions {
    fn from(a: SweepArgs) -> Self {
        SweepOptions {
            scenario: a.scenario,
            params: a.params,
            bisect: a.bisect,
            bisect_tol: a.bisect_tol,
            jobs: a.jobs,
            repeats: a.repeats,
            lockstep: a.lockstep,
            out: a.out,
            emit_commands: a.emit_commands,
            collect: a.collect,
            run_one: a.run_one,
            index: a.index,
            repeat: a.repeat,
            port_base: a.port_base,
            hold_s: a.hold_s,
            probe_rad: a.probe_rad,
            growth_tol: a.growth_tol,
            sitl: a.sitl,
            speedup: a.speedup,
        }
    }
}
