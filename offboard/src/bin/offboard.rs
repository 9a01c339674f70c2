//! `offboard`: the command line (thin: parse, call the library, map outcomes to exit codes
//! 0 ok, 1 the run failed its own checks, 2 bad input).

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use offboard::analysis::{self, AnalysisInput};
use offboard::report;
use offboard::runner::{self, sitl::SitlOptions, RunError};
use offboard::scenario::{self, Scenario};
use std::io::IsTerminal as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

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
    Run {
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
    },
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
    match cli.command {
        Command::Run {
            scenario,
            out,
            speedup,
            connect,
            sitl,
            resume,
            resume_at,
            link_loss,
            link_latency,
            link_jitter,
            agent,
            start_at,
            agents_local,
            start_delay,
            ulog,
            lockstep,
        } => {
            if agents_local {
                return cmd_agents_local(
                    scenario,
                    out,
                    speedup,
                    sitl,
                    [link_loss, link_latency, link_jitter],
                    start_delay.unwrap_or(8.0),
                    ulog,
                );
            }
            match agent {
                Some(k) => {
                    if resume
                        || resume_at.is_some()
                        || sitl.is_some()
                        || link_loss.is_some()
                        || link_latency.is_some()
                        || link_jitter.is_some()
                    {
                        eprintln!("offboard: --agent does not take --resume / --resume-at / --sitl / --link-*: start sitl yourself, or use --agents-local");
                        return Ok(ExitCode::from(2));
                    }
                    cmd_run_agent(scenario, out, speedup, connect, k, start_at)
                }
                None => cmd_run(
                    scenario,
                    out,
                    speedup,
                    connect,
                    sitl,
                    resume,
                    resume_at,
                    [link_loss, link_latency, link_jitter],
                    ulog,
                    lockstep,
                ),
            }
        }
        Command::Analyze {
            scenario,
            json,
            out,
        } => cmd_analyze(scenario, json, out),
        Command::Identify(args) => offboard::runtime::identify::run_identify(args),
        Command::Monitor(opts) => offboard::monitor::run_monitor(opts),
        Command::Sweep(args) => offboard::sweep::run_sweep(args),
    }
}

/// Load a scenario or report why not (exit code 2).
fn load(path: &std::path::Path) -> Result<Scenario, ExitCode> {
    scenario::load(path).map_err(|e| {
        eprintln!("offboard: bad scenario: {e}");
        ExitCode::from(2)
    })
}

/// [`load`], then `--speedup` and `--link-*` written into it (the `offboard run` flags that
/// override scenario fields); any refusal is exit code 2.
fn load_with_overrides(
    path: &std::path::Path,
    speedup: Option<f64>,
    link: [Option<f64>; 3],
) -> Result<Scenario, ExitCode> {
    let mut scn = load(path)?;
    if let Some(code) =
        speedup_override(&mut scn, speedup).or_else(|| link_overrides(&mut scn, link))
    {
        return Err(code);
    }
    Ok(scn)
}

/// `offboard run --ulog`: sets plant.sitl.ulog (exit 2 for a linear plant).
fn ulog_override(scn: &mut Scenario, ulog: bool) -> Option<ExitCode> {
    if !ulog {
        return None;
    }
    let scenario::PlantKind::Sitl(spec) = &mut scn.plant.kind else {
        eprintln!(
            "offboard: --ulog applies to plant.kind = \"sitl\"; {} has a linear plant",
            scn.file.display()
        );
        return Some(ExitCode::from(2));
    };
    spec.ulog = true;
    None
}

fn analysis_input(scn: &Scenario) -> Option<AnalysisInput> {
    scn.analysis_input()
}

// One parameter per `offboard run` flag group; a struct would only rename them.
#[allow(clippy::too_many_arguments)]
fn cmd_run(
    path: PathBuf,
    out: Option<PathBuf>,
    speedup: Option<f64>,
    connect: Vec<String>,
    sitl: Option<PathBuf>,
    resume: bool,
    resume_at: Option<f64>,
    link: [Option<f64>; 3],
    ulog: bool,
    lockstep: bool,
) -> anyhow::Result<ExitCode> {
    let mut scn = match load_with_overrides(&path, speedup, link) {
        Ok(s) => s,
        Err(code) => return Ok(code),
    };
    if let Some(code) = ulog_override(&mut scn, ulog) {
        return Ok(code);
    }
    if lockstep {
        if let Err(why) = offboard::scenario::lockstep_period_ms(scn.controller.rate_hz) {
            eprintln!(
                "offboard: --lockstep: {}: controller.rate_hz = {}: {why}",
                path.display(),
                scn.controller.rate_hz
            );
            return Ok(ExitCode::from(2));
        }
        scn.lockstep = true;
    }
    if (!connect.is_empty() || sitl.is_some() || resume || resume_at.is_some())
        && scn.plant.kind_name() != "sitl"
    {
        eprintln!("offboard: --connect / --sitl / --resume apply to plant.kind = \"sitl\"; {} has a linear plant", path.display());
        return Ok(ExitCode::from(2));
    }
    let beta_star = analysis_input(&scn).and_then(|input| match analysis::analyze(&input) {
        Ok(r) => r.beta_star,
        Err(e) => {
            tracing::warn!("offboard: analysis failed, beta* unknown: {e}");
            None
        }
    });
    let bar = if std::io::stdout().is_terminal() {
        let b = indicatif::ProgressBar::new(1000);
        b.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {msg} [{bar:40}] {percent}%")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b.set_message(format!("{} (t = 0.0 s)", scn.name));
        Some(b)
    } else {
        None
    };
    let dir = out.unwrap_or_else(|| PathBuf::from("runs").join(&scn.name));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let opts = SitlOptions {
        binary: sitl,
        connect,
        tlog_dir: Some(dir.clone()),
        checkpoint: Some(dir.join("resume.json")),
        resume: resume || resume_at.is_some(),
        resume_at,
    };
    let started = Instant::now();
    let mut progress = |t: f64, total: f64| {
        if let Some(b) = &bar {
            b.set_position(((t / total).clamp(0.0, 1.0) * 1000.0) as u64);
            b.set_message(format!("{} (t = {t:.1} s)", scn.name));
        }
    };
    let trace = match runner::run(&scn, &opts, &mut progress) {
        Ok(t) => t,
        Err(e @ RunError::Setup(_)) => {
            if let Some(b) = &bar {
                b.finish_and_clear();
            }
            eprintln!("offboard: {e}");
            return Ok(ExitCode::from(2));
        }
        Err(e) => {
            if let Some(b) = &bar {
                b.finish_and_clear();
            }
            eprintln!("offboard: run failed: {e}");
            return Ok(ExitCode::from(1));
        }
    };
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let wall = started.elapsed().as_secs_f64();
    let summary = report::summarise(&scn, &trace, beta_star, wall);
    report::write_all(&scn, &trace, &summary, &dir)
        .with_context(|| format!("writing results into {}", dir.display()))?;
    print!("{}", report::render_summary(&summary));
    println!("results in {}", dir.display());
    Ok(if summary.checks_passed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// `offboard run SCENARIO --agents-local`: sitl plus one agent process per agent.
/// The --link-* faults go to the sitl fleet it starts (the agents take none).
fn cmd_agents_local(
    path: PathBuf,
    out: Option<PathBuf>,
    speedup: Option<f64>,
    sitl: Option<PathBuf>,
    link: [Option<f64>; 3],
    delay: f64,
    ulog: bool,
) -> anyhow::Result<ExitCode> {
    let mut scn = match load_with_overrides(&path, speedup, link) {
        Ok(s) => s,
        Err(code) => return Ok(code),
    };
    if let Some(code) = ulog_override(&mut scn, ulog) {
        return Ok(code);
    }
    if scn.lockstep {
        return Ok(refuse_lockstep_per_agent(&path));
    }
    if !(delay.is_finite() && (0.0..=scenario::bounds::MAX_FAULT_S).contains(&delay)) {
        eprintln!(
            "offboard: --start-delay {delay}: must be a finite number of seconds in [0, {}]",
            scenario::bounds::MAX_FAULT_S
        );
        return Ok(ExitCode::from(2));
    }
    let dir = out.unwrap_or_else(|| PathBuf::from("runs").join(&scn.name));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let opts = SitlOptions {
        binary: sitl,
        ..SitlOptions::default()
    };
    let agents = match runner::agent::launch_local(&scn, &path, &opts, &dir, delay) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("offboard: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    let mut worst = 0;
    for a in &agents {
        let code = a.exit_code.unwrap_or(1);
        worst = worst.max(code);
        // Each agent's own summary lines (its stdout), then where everything is.
        let log = std::fs::read_to_string(&a.log).unwrap_or_default();
        for line in log.lines().filter(|l| {
            l.starts_with("  ")
                || l.starts_with("offboard:")
                || l.contains(" WARN ")
                || l.contains(" ERROR ")
        }) {
            println!("{line}");
        }
        println!(
            "agent {}: exit {code}, results in {}, log {}",
            a.agent + 1,
            a.out_dir.display(),
            a.log.display()
        );
    }
    Ok(ExitCode::from(u8::try_from(worst).unwrap_or(1)))
}

/// Lockstep has one clock master for the fleet; agents in separate processes cannot share it.
fn refuse_lockstep_per_agent(path: &std::path::Path) -> ExitCode {
    eprintln!("offboard: {}: lockstep = true needs one clock master for the whole fleet; the per-agent deployment (--agent / --agents-local) runs on the wall clock: remove `lockstep` or run without --agent", path.display());
    ExitCode::from(2)
}

/// `offboard run SCENARIO --agent K`: one agent of a per-agent deployment.
fn cmd_run_agent(
    path: PathBuf,
    out: Option<PathBuf>,
    speedup: Option<f64>,
    connect: Vec<String>,
    k: i64,
    start_at: Option<f64>,
) -> anyhow::Result<ExitCode> {
    let mut scn = match load(&path) {
        Ok(s) => s,
        Err(code) => return Ok(code),
    };
    if scn.lockstep {
        return Ok(refuse_lockstep_per_agent(&path));
    }
    let agent = match runner::agent::agent_index(&scn, k) {
        Ok(i) => i,
        Err(msg) => {
            eprintln!("offboard: {msg}");
            return Ok(ExitCode::from(2));
        }
    };
    if scn.plant.kind_name() != "sitl" {
        eprintln!("offboard: --agent: {} has a linear plant; per-agent deployment flies plant.kind = \"sitl\"", path.display());
        return Ok(ExitCode::from(2));
    }
    if let Some(code) = speedup_override(&mut scn, speedup) {
        return Ok(code);
    }
    if connect.len() > 1 {
        eprintln!(
            "offboard: --agent {k} --connect: one endpoint (this agent's vehicle), got {}",
            connect.len()
        );
        return Ok(ExitCode::from(2));
    }
    if let Some(t) = start_at {
        if !(t.is_finite() && t > 0.0) {
            eprintln!(
                "offboard: --start-at {t}: must be UNIX seconds (e.g. $(($(date +%s) + 20)))"
            );
            return Ok(ExitCode::from(2));
        }
    }
    let dir = out.unwrap_or_else(|| {
        PathBuf::from("runs")
            .join(&scn.name)
            .join(format!("agent-{}", agent + 1))
    });
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let opts = runner::agent::AgentOptions {
        agent,
        connect: connect.into_iter().next(),
        start_at_unix_s: start_at,
        tlog_dir: Some(dir.clone()),
    };
    let started = Instant::now();
    let run = match runner::agent::run_agent(&scn, &opts, &mut |_, _| {}) {
        Ok(r) => r,
        Err(e @ RunError::Setup(_)) => {
            eprintln!("offboard: {e}");
            return Ok(ExitCode::from(2));
        }
        Err(e) => {
            eprintln!("offboard: agent {}: run failed: {e}", agent + 1);
            return Ok(ExitCode::from(1));
        }
    };
    let (summary, ok) = runner::agent::agent_summary(&scn, &run, started.elapsed().as_secs_f64());
    runner::agent::write_agent_outputs(&scn, &run, &summary, &dir)
        .with_context(|| format!("writing results into {}", dir.display()))?;
    println!("agent {} of {} ({}):", agent + 1, scn.agents(), scn.name);
    for p in summary["phases"].as_array().into_iter().flatten() {
        println!(
            "  {:<12} final rms {:>10.3e} m  max {:>10.3e} m",
            p["name"].as_str().unwrap_or(""),
            p["final_rms_error_m"].as_f64().unwrap_or(f64::NAN),
            p["final_max_error_m"].as_f64().unwrap_or(f64::NAN)
        );
    }
    let heard: Vec<String> = run
        .neighbours
        .iter()
        .map(|nb| {
            format!(
                "{}{}",
                nb.agent + 1,
                if nb.heard { "" } else { " (never heard)" }
            )
        })
        .collect();
    println!(
        "  neighbours {} | setpoints sent {} | telemetry received {} | datagrams forwarded {}",
        heard.join(", "),
        run.setpoints_sent,
        run.telemetry_received,
        run.datagrams_forwarded
    );
    for f in summary["check_failures"].as_array().into_iter().flatten() {
        println!("  check failed: {}", f.as_str().unwrap_or(""));
    }
    println!("results in {}", dir.display());
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// --speedup into the scenario (exit 2 unless finite and > 0).
fn speedup_override(scn: &mut Scenario, speedup: Option<f64>) -> Option<ExitCode> {
    let k = speedup?;
    if !(k.is_finite() && k > 0.0 && k <= scenario::bounds::MAX_SPEEDUP) {
        eprintln!(
            "offboard: --speedup {k}: must be a finite number in (0, {}]",
            scenario::bounds::MAX_SPEEDUP
        );
        return Some(ExitCode::from(2));
    }
    scn.speedup = k;
    None
}

/// --link-loss / --link-latency / --link-jitter into the scenario's plant.sitl (exit 2 if out of
/// range or the plant is not sitl).
fn link_overrides(
    scn: &mut Scenario,
    [loss, latency, jitter]: [Option<f64>; 3],
) -> Option<ExitCode> {
    if loss.is_none() && latency.is_none() && jitter.is_none() {
        return None;
    }
    let scenario::PlantKind::Sitl(spec) = &mut scn.plant.kind else {
        eprintln!(
            "offboard: --link-loss / --link-latency / --link-jitter apply to plant.kind = \"sitl\""
        );
        return Some(ExitCode::from(2));
    };
    if let Some(p) = loss {
        if !(p.is_finite() && (0.0..=100.0).contains(&p)) {
            eprintln!("offboard: --link-loss {p}: must be a percentage in 0..100");
            return Some(ExitCode::from(2));
        }
        spec.link_loss_pct = p;
    }
    for (flag, v, dst) in [
        ("--link-latency", latency, &mut spec.link_latency_ms),
        ("--link-jitter", jitter, &mut spec.link_jitter_ms),
    ] {
        if let Some(ms) = v {
            if !(ms.is_finite() && (0.0..=scenario::bounds::MAX_LINK_MS).contains(&ms)) {
                eprintln!(
                    "offboard: {flag} {ms}: must be a finite number of ms in [0, {}]",
                    scenario::bounds::MAX_LINK_MS
                );
                return Some(ExitCode::from(2));
            }
            *dst = ms;
        }
    }
    None
}

fn cmd_analyze(path: PathBuf, json: bool, out: Option<PathBuf>) -> anyhow::Result<ExitCode> {
    let scn = match load(&path) {
        Ok(s) => s,
        Err(code) => return Ok(code),
    };
    let Some(input) = analysis_input(&scn) else {
        eprintln!(
            "offboard: {}: field `plant`: no channel model to analyse (give plant.x..yaw or plant.model)",
            path.display()
        );
        return Ok(ExitCode::from(2));
    };
    let rep = match analysis::analyze(&input) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("offboard: {}: analysis failed: {e}", path.display());
            return Ok(ExitCode::from(2));
        }
    };
    let dir = out.unwrap_or_else(|| PathBuf::from("runs").join(&scn.name));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let loci = dir.join("loci.svg");
    analysis::plot::plot_loci_svg(&rep.loci, &loci, scn.controller.beta)
        .with_context(|| format!("writing {}", loci.display()))?;
    if json {
        println!("{}", serde_json::to_string_pretty(&rep)?);
    } else {
        println!(
            "scenario {} ({}), {} agents",
            scn.name,
            path.display(),
            scn.agents()
        );
        print!("{}", analysis::render_table(&rep));
        println!("loci: {}", loci.display());
    }
    Ok(if rep.stable_at_beta {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
