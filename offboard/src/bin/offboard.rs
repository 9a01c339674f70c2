//! `offboard`: the command line. Glue only: parse the flags into the library's typed options
//! ([`offboard::app`]) and return its exit code (0 ok, 1 the run failed its own checks, 2 bad
//! input); docs/architecture.md shows the layers.

// The crate root of a bin resolves modules beside it; its flags live in a folder of its own.
#[path = "offboard/args.rs"]
mod args;

use args::{IdentifyArgs, MonitorArgs, RunArgs, SweepArgs};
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
    Identify(IdentifyArgs),
    /// Live terminal view of every vehicle seen (mode, armed, position, attitude, actuators,
    /// setpoint error, link rate/loss, last STATUSTEXT).
    Monitor(MonitorArgs),
    /// Fly the scenario over a parameter grid, classify every run per phase (converged / limit
    /// cycle / diverged / aborted), bisect the beta boundary beside beta*; writes sweep.json,
    /// sweep.csv, stability.svg and one run-NNNN/ folder per run (docs/sweep.md).
    Sweep(SweepArgs),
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
        Command::Identify(args) => match args.options() {
            Ok(opts) => offboard::runtime::identify::run_identify(&opts),
            Err(e) => {
                eprintln!("offboard identify: {e}");
                ExitCode::from(2)
            }
        },
        Command::Monitor(args) => offboard::monitor::run_monitor(args.into())?,
        Command::Sweep(args) => match offboard::sweep::run_sweep(args.into()) {
            Ok(()) => ExitCode::SUCCESS,
            Err(offboard::sweep::SweepError::BadInput(m)) => {
                eprintln!("offboard sweep: {m}");
                ExitCode::from(2)
            }
            Err(e) => return Err(e.into()),
        },
    })
}
