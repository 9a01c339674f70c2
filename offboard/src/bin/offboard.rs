//! `offboard`: the command line. Glue only: parse the flags into the library's typed options
//! ([`offboard::app`]) and return its exit code (0 ok, 1 the run failed its own checks, 2 bad
//! input); docs/architecture.md shows the layers.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "offboard",
    version,
    about = "tiltswarm swarm controller: run scenarios, analyse NI loops"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// More log detail on stderr: -v debug, -vv trace (wins over RUST_LOG).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// Only errors on stderr (wins over RUST_LOG and -v).
    #[arg(short, long, global = true)]
    quiet: bool,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Fly (plant = "sitl") or simulate (plant = "linear") a scenario; writes summary.json,
    /// telemetry.csv, trajectories.svg and errors.svg into --out.
    Run(RunArgs),
    /// Property table of plant and controller channels, graph check, eig(L + P_G), beta*, the
    /// verdict at the scenario's beta; writes loci.svg into --out.
    Analyze {
        scenario: PathBuf,
        /// Print the report as JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Output directory for loci.svg [default: runs/<scenario name>/].
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// NI-constrained identification of a live vehicle: square waves per channel around hover,
    /// MOESP + NI-lemma fit; writes the model file (--out) and a report (--report).
    Identify(offboard::runtime::identify::IdentifyArgs),
    /// Live terminal view of every vehicle seen (mode, armed, position, attitude, actuators,
    /// setpoint error, link rate/loss, last STATUSTEXT).
    Monitor(offboard::monitor::MonitorOptions),
    /// Fly the scenario over a parameter grid, classify every run per phase (converged / limit
    /// cycle / diverged / aborted), bisect the beta boundary beside beta*; writes sweep.json,
    /// sweep.csv, stability.svg and one run-NNNN/ folder per run (docs/sweep.md).
    Sweep(offboard::sweep::SweepArgs),
}

/// `offboard run` flags (clap), turned into [`offboard::app::RunOptions`].
#[derive(clap::Args, Debug)]
struct RunArgs {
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

fn main() -> ExitCode {
    match run(std::env::args_os()) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("offboard: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn run(args: impl IntoIterator<Item = std::ffi::OsString>) -> anyhow::Result<ExitCode> {
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return Ok(ExitCode::from(code));
        }
    };
    proto::logging::init(proto::logging::Verbosity {
        verbose: cli.verbose,
        quiet: cli.quiet,
    });
    Ok(match cli.command {
        Command::Run(args) => offboard::app::run(args.into())?,
        Command::Analyze {
            scenario,
            json,
            out,
        } => offboard::app::analyze(scenario, json, out)?,
        Command::Identify(args) => offboard::runtime::identify::run_identify(args)?,
        Command::Monitor(opts) => offboard::monitor::run_monitor(opts)?,
        Command::Sweep(args) => offboard::sweep::run_sweep(args)?,
    })
}
