//! Loss sweep (issue 7): the six-vehicle paper case study flown over SITL at 0, 10, 20 and 30 %
//! packet loss on every link with 20 ms +- 10 ms latency; prints one row per loss level.
//!
//! `cargo build --release -p sitl && cargo run --release -p offboard --example loss_sweep
//! [SCENARIO]` (default scenarios/paper-case-study.toml). The `sitl` used is the one in the same
//! target profile directory as this example (target/release/sitl).

use offboard::report;
use offboard::runner::{self, sitl::SitlOptions, RunError};
use offboard::scenario::{self, PlantKind};
use std::path::PathBuf;
use std::time::Instant;

const LOSS_PCT: [f64; 4] = [0.0, 10.0, 20.0, 30.0];
const LATENCY_MS: f64 = 20.0;
const JITTER_MS: f64 = 10.0;
const COMMAND_TRIES: u32 = 10;

fn main() -> anyhow::Result<()> {
    let path = std::env::args_os().nth(1).map_or_else(
        || PathBuf::from("scenarios/paper-case-study.toml"),
        PathBuf::from,
    );
    let base = scenario::load(&path).map_err(|e| anyhow::anyhow!("{e}"))?;
    // target/<profile>/examples/loss_sweep -> target/<profile>/sitl
    let exe = std::env::current_exe()?;
    let sitl = exe
        .parent()
        .and_then(|d| d.parent())
        .map(|d| d.join(format!("sitl{}", std::env::consts::EXE_SUFFIX)))
        .ok_or_else(|| anyhow::anyhow!("no directory above {}", exe.display()))?;
    anyhow::ensure!(
        sitl.is_file(),
        "{} not built: cargo build --release -p sitl",
        sitl.display()
    );

    let mut rows = Vec::new();
    for loss in LOSS_PCT {
        let mut scn = base.clone();
        let PlantKind::Sitl(spec) = &mut scn.plant.kind else {
            anyhow::bail!("{}: plant.kind must be \"sitl\"", path.display());
        };
        spec.link_loss_pct = loss;
        spec.link_latency_ms = LATENCY_MS;
        spec.link_jitter_ms = JITTER_MS;
        // The set-up's request/reply exchanges each succeed with (1 - p)^2 per try at loss p
        // both ways: ten tries keep the 54 exchanges of six vehicles likely to succeed at 30 %
        // (docs/reliability.md).
        spec.command_tries = COMMAND_TRIES;
        let dir = std::env::temp_dir().join(format!("loss-sweep-{}-{loss}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let opts = SitlOptions {
            binary: Some(sitl.clone()),
            tlog_dir: Some(dir.clone()),
            ..SitlOptions::default()
        };
        eprintln!("loss {loss} %: flying {} ...", scn.name);
        let started = Instant::now();
        let row = match runner::run(&scn, &opts, &mut |_, _| {}) {
            Ok(trace) => {
                let s = report::summarise(&scn, &trace, None, started.elapsed().as_secs_f64());
                let phase = |k: usize| {
                    s.phases.get(k).map_or((f64::NAN, f64::NAN), |p| {
                        (p.final_rms_error_m, p.final_max_error_m)
                    })
                };
                let lost: Vec<String> = s.lost_agents.iter().map(|l| l.agent.to_string()).collect();
                let code = if s.checks_passed { 0 } else { 1 };
                (
                    loss,
                    phase(0),
                    phase(1),
                    if lost.is_empty() {
                        "-".to_string()
                    } else {
                        lost.join(",")
                    },
                    code,
                    s.wall_time_s,
                )
            }
            Err(e) => {
                eprintln!("loss {loss} %: {e}");
                let code = if matches!(e, RunError::Setup(_)) {
                    2
                } else {
                    1
                };
                (
                    loss,
                    (f64::NAN, f64::NAN),
                    (f64::NAN, f64::NAN),
                    "?".to_string(),
                    code,
                    started.elapsed().as_secs_f64(),
                )
            }
        };
        let _ = std::fs::remove_dir_all(&dir);
        rows.push(row);
    }

    println!(
        "{} at {LATENCY_MS} +- {JITTER_MS} ms latency on every link, {COMMAND_TRIES} tries per set-up request ({})",
        base.name,
        path.display()
    );
    println!("loss %  p1 rms m   p1 max m   p2 rms m   p2 max m   lost  exit  wall s");
    for (loss, p1, p2, lost, code, wall) in rows {
        println!(
            "{loss:>6.0}  {:>8.4}  {:>9.4}  {:>9.4}  {:>9.4}  {lost:>4}  {code:>4}  {wall:>6.1}",
            p1.0, p1.1, p2.0, p2.1
        );
    }
    Ok(())
}
