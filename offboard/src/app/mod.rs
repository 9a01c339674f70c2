//! The `offboard` commands with typed options: `offboard run` ([`run`]) in its three forms
//! (central, `--agent K`, `--agents-local`) and `offboard analyze` ([`analyze`]). The bin
//! parses flags into these options and maps the returned exit code (0 ok, 1 the run failed its
//! own checks, 2 bad input, reported on stderr here). docs/architecture.md shows the layers.

use crate::analysis::{self, AnalysisInput};
use crate::report;
use crate::runner::{self, sitl::SitlOptions, RunError};
use crate::scenario::{self, Scenario};
use std::io::{self, IsTerminal as _};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// `offboard run` options (the flags, typed; docs in the bin's `--help`).
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Scenario TOML file.
    pub scenario: PathBuf,
    /// Output directory (default: `runs/<scenario name>/`).
    pub out: Option<PathBuf>,
    /// Overrides the scenario's SITL speed-up.
    pub speedup: Option<f64>,
    /// Vehicles already running, one per agent (or this agent's vehicle with `agent`).
    pub connect: Vec<String>,
    /// Path of the `sitl` executable.
    pub sitl: Option<PathBuf>,
    /// Continue an interrupted run from its checkpoint.
    pub resume: bool,
    /// Continue from this scenario time (s); implies `resume`.
    pub resume_at: Option<f64>,
    /// Injected loss (%), latency (ms) and jitter (ms) on every sitl link.
    pub link_loss: Option<f64>,
    /// See `link_loss`.
    pub link_latency: Option<f64>,
    /// See `link_loss`.
    pub link_jitter: Option<f64>,
    /// Per-agent deployment: fly only agent K (1-based).
    pub agent: Option<i64>,
    /// With `agent`: the common epoch of scenario time 0 (UNIX s).
    pub start_at: Option<f64>,
    /// One-machine launcher of the per-agent deployment.
    pub agents_local: bool,
    /// With `agents_local`: seconds from launch to the common start [default 8].
    pub start_delay: Option<f64>,
    /// The sitl fleet writes one ULog per vehicle.
    pub ulog: bool,
    /// Lockstep: the fleet's clock advances one control period at a time.
    pub lockstep: bool,
}

/// `offboard run`: the central runner, one agent (`agent`), or the local per-agent launcher.
///
/// # Errors
/// Creating the output directory or writing results failed.
pub fn run(o: RunOptions) -> io::Result<ExitCode> {
    let link = [o.link_loss, o.link_latency, o.link_jitter];
    if o.agents_local {
        return cmd_agents_local(
            o.scenario,
            o.out,
            o.speedup,
            o.sitl,
            link,
            o.start_delay.unwrap_or(8.0),
            o.ulog,
        );
    }
    match o.agent {
        Some(k) => {
            if o.resume
                || o.resume_at.is_some()
                || o.sitl.is_some()
                || link.iter().any(Option::is_some)
            {
                eprintln!("offboard: --agent does not take --resume / --resume-at / --sitl / --link-*: start sitl yourself, or use --agents-local");
                return Ok(ExitCode::from(2));
            }
            cmd_run_agent(o.scenario, o.out, o.speedup, o.connect, k, o.start_at)
        }
        None => cmd_run(
            o.scenario,
            o.out,
            o.speedup,
            o.connect,
            o.sitl,
            o.resume,
            o.resume_at,
            link,
            o.ulog,
            o.lockstep,
        ),
    }
}

/// `offboard analyze SCENARIO [--json] [--out DIR]`.
///
/// # Errors
/// Creating the output directory or writing loci.svg failed.
pub fn analyze(path: PathBuf, json: bool, out: Option<PathBuf>) -> io::Result<ExitCode> {
    cmd_analyze(path, json, out)
}

/// `e` with what was being done in front, as the bin prints it.
fn context(e: io::Error, what: String) -> io::Error {
    io::Error::new(e.kind(), format!("{what}: {e}"))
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

#[allow(
    clippy::too_many_arguments,
    reason = "one parameter per `offboard run` flag group; a struct would only rename them"
)]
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
) -> io::Result<ExitCode> {
    let mut scn = match load_with_overrides(&path, speedup, link) {
        Ok(s) => s,
        Err(code) => return Ok(code),
    };
    if let Some(code) = ulog_override(&mut scn, ulog) {
        return Ok(code);
    }
    if lockstep {
        if let Err(why) = scenario::lockstep_period_ms(scn.controller.rate_hz) {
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
    std::fs::create_dir_all(&dir).map_err(|e| context(e, format!("creating {}", dir.display())))?;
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
        .map_err(|e| context(e, format!("writing results into {}", dir.display())))?;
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
) -> io::Result<ExitCode> {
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
    std::fs::create_dir_all(&dir).map_err(|e| context(e, format!("creating {}", dir.display())))?;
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
) -> io::Result<ExitCode> {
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
    std::fs::create_dir_all(&dir).map_err(|e| context(e, format!("creating {}", dir.display())))?;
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
    let summary = runner::agent::agent_summary(&scn, &run, started.elapsed().as_secs_f64());
    let ok = summary.checks_passed;
    runner::agent::write_agent_outputs(&scn, &run, &summary, &dir)
        .map_err(|e| context(e, format!("writing results into {}", dir.display())))?;
    println!("agent {} of {} ({}):", agent + 1, scn.agents(), scn.name);
    for p in &summary.phases {
        println!(
            "  {:<12} final rms {:>10.3e} m  max {:>10.3e} m",
            p.name, p.final_rms_error_m, p.final_max_error_m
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
    for f in &summary.check_failures {
        println!("  check failed: {f}");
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

fn cmd_analyze(path: PathBuf, json: bool, out: Option<PathBuf>) -> io::Result<ExitCode> {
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
    std::fs::create_dir_all(&dir).map_err(|e| context(e, format!("creating {}", dir.display())))?;
    let loci = dir.join("loci.svg");
    analysis::plot::plot_loci_svg(&rep.loci, &loci, scn.controller.beta)
        .map_err(|e| context(e, format!("writing {}", loci.display())))?;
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
