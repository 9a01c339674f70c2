//! Benchmark: the paper's case study (six SITL vehicles, `scenarios/paper-case-study.toml`)
//! flown on the wall clock at each `--speedups` value and in lockstep (`--repeats` times), the
//! whole `offboard run` each time (sitl start, take-off, both phases, landing, disarm). Prints
//! the wall time, whether the scenario's checks passed, the final max error per phase, and for
//! lockstep whether every repeat wrote the same telemetry (a hash of telemetry.csv's rows).
//!
//! `cargo build --release -p sitl -p offboard --bin sitl --example bench_lockstep &&
//!  target/release/examples/bench_lockstep --speedups 2,16,32 --repeats 5`
//! (`--example` alone does not rebuild target/release/sitl, which this runs.) Ports: the
//! vehicles use --port-base .. +130.

use offboard::report;
use offboard::runner::{self, sitl::SitlOptions};
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::time::Instant;

struct Args {
    speedups: Vec<f64>,
    repeats: usize,
    port_base: u16,
    scenario: PathBuf,
}

fn args() -> anyhow::Result<Args> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut a = Args {
        speedups: vec![2.0, 16.0, 32.0],
        repeats: 5,
        port_base: 25000,
        scenario: root.join("scenarios/paper-case-study.toml"),
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut val = || {
            it.next()
                .ok_or_else(|| anyhow::anyhow!("{flag} needs a value"))
        };
        match flag.as_str() {
            "--speedups" => a.speedups = val()?.split(',').filter(|s| !s.is_empty()).map(str::parse).collect::<Result<_, _>>()?,
            "--repeats" => a.repeats = val()?.parse()?,
            "--port-base" => a.port_base = val()?.parse()?,
            "--scenario" => a.scenario = PathBuf::from(val()?),
            _ => anyhow::bail!("unknown flag {flag} (--speedups LIST --repeats N --port-base PORT --scenario FILE)"),
        }
    }
    Ok(a)
}

struct Outcome {
    wall_s: f64,
    passed: bool,
    max_err: Vec<f64>,
    samples_hash: u64,
}

fn fly(scn: &offboard::scenario::Scenario, sitl: &Path, out: &Path) -> anyhow::Result<Outcome> {
    std::fs::create_dir_all(out)?;
    let opts = SitlOptions {
        binary: Some(sitl.to_path_buf()),
        ..SitlOptions::default()
    };
    let t0 = Instant::now();
    let trace = runner::run(scn, &opts, &mut |_, _| {}).map_err(|e| anyhow::anyhow!("{e}"))?;
    let wall_s = t0.elapsed().as_secs_f64();
    let summary = report::summarise(scn, &trace, None, wall_s);
    report::write_all(scn, &trace, &summary, out)?;
    let csv = std::fs::read(out.join("telemetry.csv"))?;
    let mut h = std::collections::hash_map::DefaultHasher::new();
    csv.hash(&mut h);
    Ok(Outcome {
        wall_s,
        passed: summary.checks_passed,
        max_err: summary.phases.iter().map(|p| p.final_max_error_m).collect(),
        samples_hash: h.finish(),
    })
}

fn main() -> anyhow::Result<()> {
    let a = args()?;
    let sitl = std::env::current_exe()?
        .parent()
        .and_then(Path::parent)
        .map(|d| d.join("sitl"))
        .filter(|p| p.is_file());
    let Some(sitl) = sitl else {
        anyhow::bail!(
            "sitl not found beside target/release/examples: cargo build --release -p sitl"
        )
    };
    let mut scn = offboard::scenario::load(&a.scenario).map_err(|e| anyhow::anyhow!("{e}"))?;
    if let offboard::scenario::PlantKind::Sitl(spec) = &mut scn.plant.kind {
        spec.api_base_port = a.port_base;
        spec.bind_base_port = a.port_base + 40;
        spec.gcs_bind_base_port = a.port_base + 80;
    } else {
        anyhow::bail!("{}: not a sitl scenario", a.scenario.display());
    }
    let dir = std::env::temp_dir().join(format!("bench-lockstep-{}", std::process::id()));
    println!(
        "scenario {} ({} agents, {} s), whole run: sitl start, take-off, phases, landing",
        scn.name,
        scn.agents(),
        scn.duration_s
    );
    // The machine's load: on a shared machine the lockstep time is mostly scheduling delay.
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "load average (1, 5, 15 min) {} on {} cores",
        load.split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" "),
        std::thread::available_parallelism().map_or(1, |c| c.get())
    );
    println!("mode                wall_s  checks  final_max_err_m per phase");
    let row = |mode: &str, o: &Outcome| {
        let errs: Vec<String> = o.max_err.iter().map(|e| format!("{e:.3e}")).collect();
        println!(
            "{mode:<18}  {:>6.2}  {:<6}  {}",
            o.wall_s,
            if o.passed { "passed" } else { "FAILED" },
            errs.join(" ")
        );
    };
    for &k in &a.speedups {
        let mut s = scn.clone();
        s.speedup = k;
        s.lockstep = false;
        match fly(&s, &sitl, &dir.join(format!("speedup-{k}"))) {
            Ok(o) => row(&format!("wall clock x{k}"), &o),
            Err(e) => println!("{:<18}  run failed: {e}", format!("wall clock x{k}")),
        }
    }
    let mut s = scn.clone();
    s.lockstep = true;
    let mut walls = Vec::new();
    let mut hashes = Vec::new();
    for r in 0..a.repeats.max(1) {
        let o = fly(&s, &sitl, &dir.join(format!("lockstep-{r}")))?;
        row(&format!("lockstep #{}", r + 1), &o);
        walls.push(o.wall_s);
        hashes.push(o.samples_hash);
    }
    walls.sort_by(f64::total_cmp);
    let same = hashes.windows(2).all(|w| w[0] == w[1]);
    println!(
        "lockstep: median {:.2} s, min {:.2} s wall over {} runs; telemetry.csv identical in all: {}",
        walls[walls.len() / 2],
        walls[0],
        walls.len(),
        if same { "yes" } else { "NO" }
    );
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
