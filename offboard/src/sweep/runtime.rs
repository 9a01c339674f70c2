//! The sweep's runtime: builds each run's scenario (the grid point written into the file's
//! TOML, validated like any scenario), flies it with the runner's library API on worker
//! threads (one port block per SITL fleet), classifies it, writes its folder, narrows the beta
//! boundary, prints `--emit-commands` lines and reads `--collect`ed folders.

use super::bisect;
use super::classify::{self, ClassifyOptions, PhaseClass};
use super::grid::{self, Axis, Param, Point};
use super::report::{self, ParamValue, RunPhase, RunRecord, Settings};
use crate::analysis::{self, AnalysisInput};
use crate::runner::{self, sitl::SitlOptions, Trace, CHANNELS};
use crate::scenario::{self, bounds, Scenario};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// Default hold after each phase for a linear plant, s. The paper model's critical loop mode
/// at beta* is slow (`offboard sweep scenarios/paper-linear.toml --bisect beta` prints its
/// growth rates): its growth rate only leaves zero by about 1.6e-5 1/s per percent of beta, so
/// the sign can only be read off a long stretch of the held phase. The exact simulation makes
/// that cheap.
pub const LINEAR_HOLD_S: f64 = 20_000.0;
/// Default attitude probe for a linear plant, rad: the paper's references and formations
/// never move roll, pitch or yaw, so without it the yaw loop (the one that sets beta*) would
/// stay exactly at zero in the exact simulation, stable or not.
pub const LINEAR_PROBE_RAD: f64 = 0.1;
/// Samples per held run at most (the log rate of the held run is lowered to fit).
const HOLD_SAMPLES: f64 = 20_000.0;

/// `offboard sweep` options (the binary's flags, `offboard sweep --help`, map onto these one to
/// one; [`SweepOptions::default`] holds the flags' defaults).
#[derive(Debug, Clone, PartialEq)]
pub struct SweepOptions {
    /// Scenario TOML file (not with --collect).
    pub scenario: Option<PathBuf>,
    /// NAME=VALUES: a list (beta=0.5,1,2) or a range LO:HI:N (beta=0.5:4:8, N points, both
    /// ends included). Several --param: the grid product. Names: beta, gain (all Sigma_c
    /// channels scaled), gain_x .. gain_yaw, loss (%), latency (ms), jitter (ms), wind (= wind_n),
    /// wind_e, wind_d (m/s); the last five for plant.kind = "sitl".
    pub params: Vec<String>,
    /// Bisect the stability boundary along this parameter (only beta), per phase, between the
    /// last converged and the first non-converged value. Without --param beta the start grid
    /// is beta* x 0.25, 0.5, 0.75, 0.9, 1.1, 1.5 (or the scenario's beta x 0.25 .. 8).
    pub bisect: Option<String>,
    /// Bisection stops when (hi - lo) / lo is at most this.
    pub bisect_tol: f64,
    /// Runs in parallel (each SITL fleet on its own port block).
    pub jobs: usize,
    /// Each grid point flown R times.
    pub repeats: usize,
    /// Set the scenario's `lockstep = true` for every run.
    pub lockstep: bool,
    /// Output folder (default: `runs/<scenario>-sweep/`); one run-NNNN/ subfolder per run. With
    /// --run-one: the run's own folder.
    pub out: Option<PathBuf>,
    /// Print one self-contained command line per run (ports and folder included) instead of
    /// running; run them anywhere, then `offboard sweep --collect DIR`.
    pub emit_commands: bool,
    /// Build sweep.json, sweep.csv and stability.svg from the run folders in DIR.
    pub collect: Option<PathBuf>,
    /// Fly one grid point (every --param with one value) into --out (what --emit-commands prints).
    pub run_one: bool,
    /// With --run-one: the run's number in the sweep.
    pub index: usize,
    /// With --run-one: the repeat number.
    pub repeat: usize,
    /// First UDP port of the SITL fleets: run slot k uses a block of 3 x agents ports from
    /// port_base + k x block (api, bind and gcs-bind bases).
    pub port_base: u16,
    /// Hold each phase this long after its end for the classification, s [default: 20000 for a
    /// linear plant, 0 for sitl: the second half of the phase as flown].
    pub hold_s: Option<f64>,
    /// Attitude formation offsets added to every phase of every run (so the classification sees
    /// the attitude loops move), rad, alternating sign per agent [default: 0.1 for a linear
    /// plant, 0 for sitl].
    pub probe_rad: Option<f64>,
    /// Relative amplitude change over the window beyond which a statistically significant
    /// trend counts as growing / decaying (the effect size; significance is tested as well).
    pub growth_tol: f64,
    /// Path of the `sitl` executable [default: beside this executable].
    pub sitl: Option<PathBuf>,
    /// Speed-up of every SITL run (overrides the file's `speedup`).
    pub speedup: Option<f64>,
}

/// Default of [`SweepOptions::bisect_tol`].
pub const DEFAULT_BISECT_TOL: f64 = 0.002;
/// Default of [`SweepOptions::port_base`].
pub const DEFAULT_PORT_BASE: u16 = 20000;
/// Default of [`SweepOptions::growth_tol`].
pub const DEFAULT_GROWTH_TOL: f64 = 0.02;

impl Default for SweepOptions {
    fn default() -> Self {
        SweepOptions {
            scenario: None,
            params: Vec::new(),
            bisect: None,
            bisect_tol: DEFAULT_BISECT_TOL,
            jobs: 1,
            repeats: 1,
            lockstep: false,
            out: None,
            emit_commands: false,
            collect: None,
            run_one: false,
            index: 0,
            repeat: 0,
            port_base: DEFAULT_PORT_BASE,
            hold_s: None,
            probe_rad: None,
            growth_tol: DEFAULT_GROWTH_TOL,
            sitl: None,
            speedup: None,
        }
    }
}

/// Why a sweep stopped.
#[derive(Debug)]
pub enum SweepError {
    /// Bad input (flags, scenario, collected folders): the message names what and why; the
    /// binary prints it and exits with 2.
    BadInput(String),
    /// Reading or writing the sweep's files failed.
    Io(std::io::Error),
}

impl std::fmt::Display for SweepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SweepError::BadInput(m) => f.write_str(m),
            SweepError::Io(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for SweepError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SweepError::BadInput(_) => None,
            SweepError::Io(e) => Some(e),
        }
    }
}

impl From<std::io::Error> for SweepError {
    fn from(e: std::io::Error) -> Self {
        SweepError::Io(e)
    }
}

/// What every run of a sweep shares.
struct Ctx {
    path: PathBuf,
    base: toml::Table,
    agents: usize,
    is_sitl: bool,
    settings: Settings,
    classify: ClassifyOptions,
    beta_star: Option<f64>,
    sitl: Option<PathBuf>,
    speedup: Option<f64>,
    port_base: u16,
}

/// One run to do.
#[derive(Debug, Clone)]
struct Job {
    index: usize,
    repeat: usize,
    bisection: bool,
    point: Point,
}

impl Ctx {
    fn block(&self) -> u16 {
        let n = 3 * self.agents as u32;
        (n.div_ceil(10) * 10).min(u32::from(u16::MAX)) as u16
    }

    fn port_for(&self, slot: usize) -> Result<u16, String> {
        let p = u64::from(self.port_base) + slot as u64 * u64::from(self.block());
        if p + u64::from(self.block()) > 65_535 {
            return Err(format!(
                "--port-base {}: run slot {slot} would need ports above 65535",
                self.port_base
            ));
        }
        Ok(p as u16)
    }

    /// The run's scenario: the point written into the file's TOML, lockstep, repeat seed and
    /// port block, then validated; the probe added to the phases.
    fn scenario(
        &self,
        point: &[(Param, f64)],
        repeat: usize,
        port: Option<u16>,
        edit: impl FnOnce(&mut toml::Table),
    ) -> Result<Scenario, String> {
        let mut t = self.base.clone();
        grid::apply(&mut t, point)?;
        if self.settings.lockstep {
            t.insert("lockstep".into(), toml::Value::Boolean(true));
        }
        if repeat > 0 {
            let seed = t.get("seed").and_then(toml::Value::as_integer).unwrap_or(0);
            t.insert("seed".into(), toml::Value::Integer(seed + repeat as i64));
        }
        if let (true, Some(p)) = (self.is_sitl, port) {
            let n = self.agents as i64;
            if let Some(s) = t
                .get_mut("plant")
                .and_then(|p| p.as_table_mut())
                .map(|p| {
                    p.entry("sitl")
                        .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                })
                .and_then(|s| s.as_table_mut())
            {
                s.insert("api_base_port".into(), toml::Value::Integer(i64::from(p)));
                s.insert(
                    "bind_base_port".into(),
                    toml::Value::Integer(i64::from(p) + n),
                );
                s.insert(
                    "gcs_bind_base_port".into(),
                    toml::Value::Integer(i64::from(p) + 2 * n),
                );
            }
        }
        edit(&mut t);
        let text = toml::to_string(&t).map_err(|e| format!("{}: {e}", self.path.display()))?;
        let mut scn = scenario::parse(&text, &self.path).map_err(|e| e.to_string())?;
        if let Some(k) = self.speedup {
            scn.speedup = k;
        }
        let probe = self.settings.probe_rad;
        if probe != 0.0 {
            for p in &mut scn.phases {
                for (i, h) in p.offsets.iter_mut().enumerate() {
                    let s = if i % 2 == 0 { probe } else { -probe };
                    for c in h.iter_mut().skip(3) {
                        *c += s;
                    }
                }
            }
        }
        Ok(scn)
    }
}

fn sitl_opts(ctx: &Ctx, dir: Option<&Path>) -> SitlOptions {
    SitlOptions {
        binary: ctx.sitl.clone(),
        tlog_dir: dir.map(Path::to_path_buf),
        ..SitlOptions::default()
    }
}

/// Errors e = r + h_i - y_i of the alive agents at the samples of `phase` within [t0, t1].
fn window(
    scn: &Scenario,
    trace: &Trace,
    phase: usize,
    t0: f64,
    t1: f64,
) -> (Vec<f64>, Vec<Vec<[f64; CHANNELS]>>) {
    let mut t = Vec::new();
    let mut e = Vec::new();
    for s in trace
        .samples
        .iter()
        .filter(|s| s.phase == phase && s.t >= t0 - 1e-9 && s.t <= t1 + 1e-9)
    {
        let errs: Vec<[f64; CHANNELS]> = (0..s.y.len())
            .filter(|&i| s.alive.get(i).copied().unwrap_or(true))
            .map(|i| {
                let tg = Trace::target(scn, s, i);
                std::array::from_fn(|c| tg[c] - s.y[i][c])
            })
            .collect();
        t.push(s.t);
        e.push(errs);
    }
    (t, e)
}

/// Classify phase k: from the main run's second half of the phase, or a held run.
fn classify_phase(
    ctx: &Ctx,
    job: &Job,
    port: Option<u16>,
    scn: &Scenario,
    trace: &Trace,
    k: usize,
) -> PhaseClass {
    let p = &scn.phases[k];
    if let Some(why) = classify::abort_reason(trace, p.end_s) {
        return PhaseClass::aborted(why);
    }
    let hold = ctx.settings.hold_s;
    if hold <= 0.0 {
        let (t, e) = window(
            scn,
            trace,
            k,
            p.start_s + (p.end_s - p.start_s) / 2.0,
            p.end_s,
        );
        return classify::classify(&t, &e, &ctx.classify);
    }
    // The scenario up to phase k, phase k held for `hold` s, logged coarsely enough to fit.
    let end = p.end_s + hold;
    let log_hz = scn.log_hz.min(HOLD_SAMPLES / end);
    let held = ctx.scenario(&job.point, job.repeat, port, |t| {
        if let Some(ph) = t.get_mut("phases").and_then(toml::Value::as_array_mut) {
            ph.truncate(k + 1);
        }
        t.insert("duration_s".into(), toml::Value::Float(end));
        t.insert("log_hz".into(), toml::Value::Float(log_hz));
    });
    let held = match held {
        Ok(s) => s,
        Err(e) => return PhaseClass::aborted(format!("held run: {e}")),
    };
    let tr = match runner::run(&held, &sitl_opts(ctx, None), &mut |_, _| {}) {
        Ok(t) => t,
        Err(e) => return PhaseClass::aborted(format!("held run: {e}")),
    };
    if let Some(why) = classify::abort_reason(&tr, end) {
        return PhaseClass::aborted(format!("held run: {why}"));
    }
    let (t, e) = window(&held, &tr, k, p.end_s + hold / 2.0, end);
    classify::classify(&t, &e, &ctx.classify)
}

/// Fly one job into `dir` and write its run.json.
fn run_job(ctx: &Ctx, job: &Job, port: Option<u16>, dir: &Path) -> RunRecord {
    let started = Instant::now();
    let name = dir.file_name().map_or_else(
        || dir.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let mut rec = RunRecord {
        index: job.index,
        dir: name,
        bisection: job.bisection,
        repeat: job.repeat,
        params: job
            .point
            .iter()
            .map(|(p, v)| ParamValue {
                name: p.name(),
                value: *v,
            })
            .collect(),
        scenario: String::new(),
        file: ctx.path.display().to_string(),
        plant: if ctx.is_sitl {
            "sitl".into()
        } else {
            "linear".into()
        },
        beta_star: ctx.beta_star,
        phases: Vec::new(),
        checks_passed: false,
        error: None,
        port_base: port.filter(|_| ctx.is_sitl),
        wall_time_s: 0.0,
        settings: ctx.settings.clone(),
    };
    let _ = std::fs::create_dir_all(dir);
    let scn = match ctx.scenario(&job.point, job.repeat, port, |_| {}) {
        Ok(s) => s,
        Err(e) => {
            rec.error = Some(e);
            return finish(rec, dir, started);
        }
    };
    rec.scenario = scn.name.clone();
    let trace = match runner::run(&scn, &sitl_opts(ctx, Some(dir)), &mut |_, _| {}) {
        Ok(t) => t,
        Err(e) => {
            rec.error = Some(e.to_string());
            rec.phases = scn
                .phases
                .iter()
                .map(|p| aborted_phase(&p.name, &e.to_string()))
                .collect();
            return finish(rec, dir, started);
        }
    };
    let summary =
        crate::report::summarise(&scn, &trace, ctx.beta_star, started.elapsed().as_secs_f64());
    if let Err(e) = crate::report::write_all(&scn, &trace, &summary, dir) {
        rec.error = Some(format!("writing {}: {e}", dir.display()));
    }
    rec.checks_passed = summary.checks_passed;
    rec.phases = (0..scn.phases.len())
        .map(|k| RunPhase {
            name: scn.phases[k].name.clone(),
            class: classify_phase(ctx, job, port, &scn, &trace, k),
            final_rms_error_m: summary.phases[k].final_rms_error_m,
            final_max_error_m: summary.phases[k].final_max_error_m,
        })
        .collect();
    finish(rec, dir, started)
}

fn aborted_phase(name: &str, why: &str) -> RunPhase {
    RunPhase {
        name: name.to_string(),
        class: PhaseClass::aborted(why),
        final_rms_error_m: f64::NAN,
        final_max_error_m: f64::NAN,
    }
}

fn finish(mut rec: RunRecord, dir: &Path, started: Instant) -> RunRecord {
    rec.wall_time_s = started.elapsed().as_secs_f64();
    if let Ok(text) = serde_json::to_string_pretty(&rec) {
        let _ = std::fs::write(dir.join("run.json"), text + "\n");
    }
    rec
}

fn run_dir(out: &Path, index: usize) -> PathBuf {
    out.join(format!("run-{index:04}"))
}

fn describe(rec: &RunRecord) -> String {
    let params: Vec<String> = rec
        .params
        .iter()
        .map(|p| format!("{}={}", p.name, p.value))
        .collect();
    let phases: Vec<String> = rec
        .phases
        .iter()
        .map(|p| format!("{} {}", p.name, p.class.class.name()))
        .collect();
    format!(
        "{} [{}]: {}{}",
        rec.dir,
        params.join(" "),
        phases.join(", "),
        rec.error
            .as_ref()
            .map_or(String::new(), |e| format!(" (error: {e})"))
    )
}

/// Run the jobs on `workers` threads; worker w flies on port block w.
fn run_all(ctx: &Ctx, jobs: &[Job], workers: usize, out: &Path) -> Vec<RunRecord> {
    let next = AtomicUsize::new(0);
    let done = Mutex::new(Vec::with_capacity(jobs.len()));
    let workers = workers.clamp(1, jobs.len().max(1));
    std::thread::scope(|s| {
        for w in 0..workers {
            let (next, done) = (&next, &done);
            s.spawn(move || loop {
                let k = next.fetch_add(1, Ordering::SeqCst);
                let Some(job) = jobs.get(k) else { break };
                let port = ctx.port_for(w).ok();
                let rec = run_job(ctx, job, port, &run_dir(out, job.index));
                println!("{}", describe(&rec));
                done.lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner)
                    .push(rec);
            });
        }
    });
    let mut v = done
        .into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    v.sort_by_key(|r| r.index);
    v
}

/// The parameters whose value differs between runs, in the first run's order (all of them for a
/// single run). The built-in runner and `--collect` both use it.
fn varying(runs: &[RunRecord]) -> Vec<String> {
    let Some(first) = runs.first() else {
        return Vec::new();
    };
    first
        .params
        .iter()
        .map(|p| p.name.clone())
        .filter(|n| runs.iter().any(|r| r.param(n) != first.param(n)) || runs.len() == 1)
        .collect()
}

fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

fn bad(msg: impl std::fmt::Display) -> Result<(), SweepError> {
    Err(SweepError::BadInput(msg.to_string()))
}

fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

/// `offboard sweep`.
///
/// # Errors
/// [`SweepError::BadInput`] for bad flags, scenarios or collected folders (nothing is flown);
/// [`SweepError::Io`] when the report cannot be written.
pub fn run_sweep(a: SweepOptions) -> Result<(), SweepError> {
    if let Some(dir) = &a.collect {
        return collect(dir, a.out.as_deref());
    }
    let Some(path) = a.scenario.clone() else {
        return bad("a scenario file is needed (or --collect DIR)");
    };
    let scn = match scenario::load(&path) {
        Ok(s) => s,
        Err(e) => return bad(format!("bad scenario: {e}")),
    };
    let text = std::fs::read_to_string(&path)?;
    let base: toml::Table = match toml::from_str(&text) {
        Ok(t) => t,
        Err(e) => return bad(format!("{}: {e}", path.display())),
    };
    let mut axes: Vec<Axis> = Vec::new();
    for p in &a.params {
        match grid::parse_axis(p) {
            Ok(ax) => axes.push(ax),
            Err(e) => return bad(e),
        }
    }
    if let Some(b) = &a.bisect {
        if b != "beta" {
            return bad(format!("--bisect {b}: only beta can be bisected"));
        }
        if axes
            .iter()
            .any(|ax| ax.param != Param::Beta && ax.values.len() > 1)
        {
            return bad("--bisect beta: the other --param must have one value each");
        }
        if !(a.bisect_tol.is_finite() && (bounds::MIN_SWEEP_TOL..=1.0).contains(&a.bisect_tol)) {
            return bad(format!(
                "--bisect-tol {}: must be a finite number in [{}, 1]",
                a.bisect_tol,
                bounds::MIN_SWEEP_TOL
            ));
        }
    }
    if !(1..=bounds::MAX_SWEEP_JOBS).contains(&a.jobs) {
        return bad(format!(
            "--jobs {}: must be in 1..={}",
            a.jobs,
            bounds::MAX_SWEEP_JOBS
        ));
    }
    if !(1..=bounds::MAX_SWEEP_REPEATS).contains(&a.repeats) {
        return bad(format!(
            "--repeats {}: must be in 1..={}",
            a.repeats,
            bounds::MAX_SWEEP_REPEATS
        ));
    }
    if a.index >= bounds::MAX_SWEEP_RUNS || a.repeat >= bounds::MAX_SWEEP_REPEATS {
        return bad(format!(
            "--index {} / --repeat {}: must be below {} / {}",
            a.index,
            a.repeat,
            bounds::MAX_SWEEP_RUNS,
            bounds::MAX_SWEEP_REPEATS
        ));
    }
    if a.port_base < bounds::MIN_SWEEP_PORT {
        return bad(format!(
            "--port-base {}: must be in {}..=65535",
            a.port_base,
            bounds::MIN_SWEEP_PORT
        ));
    }
    if let Some(k) = a.speedup {
        if !(k.is_finite() && k > 0.0 && k <= bounds::MAX_SPEEDUP) {
            return bad(format!(
                "--speedup {k}: must be a finite number in (0, {}]",
                bounds::MAX_SPEEDUP
            ));
        }
    }
    if !(a.growth_tol.is_finite()
        && a.growth_tol > 0.0
        && a.growth_tol <= bounds::MAX_SWEEP_GROWTH_TOL)
    {
        return bad(format!(
            "--growth-tol {}: must be a finite number in (0, {}]",
            a.growth_tol,
            bounds::MAX_SWEEP_GROWTH_TOL
        ));
    }
    let is_sitl = scn.plant.kind_name() == "sitl";
    let hold_s = a
        .hold_s
        .unwrap_or(if is_sitl { 0.0 } else { LINEAR_HOLD_S });
    let probe_rad = a
        .probe_rad
        .unwrap_or(if is_sitl { 0.0 } else { LINEAR_PROBE_RAD });
    // The held run lasts the phase end plus hold_s: the scenario's duration bound applies.
    if !(hold_s.is_finite() && (0.0..=bounds::MAX_DURATION_S).contains(&hold_s)) {
        return bad(format!(
            "--hold-s {hold_s}: must be a finite number of seconds in [0, {}]",
            bounds::MAX_DURATION_S
        ));
    }
    if !(probe_rad.is_finite() && probe_rad.abs() <= 1.0) {
        return bad(format!(
            "--probe-rad {probe_rad}: must be finite, at most 1 rad"
        ));
    }
    let analysis = scn.plant.model.as_ref().and_then(|m| {
        analysis::analyze(&AnalysisInput::new(
            m.to_vec(),
            scn.controller.channels.to_vec(),
            scn.k_matrix.clone(),
            scn.controller.beta,
        ))
        .ok()
    });
    let beta_star = analysis.as_ref().and_then(|r| r.beta_star);
    // Start grid of a bisection without --param beta.
    if a.bisect.is_some() && !axes.iter().any(|ax| ax.param == Param::Beta) {
        let values = match beta_star {
            Some(bs) => [0.25, 0.5, 0.75, 0.9, 1.1, 1.5]
                .iter()
                .map(|f| f * bs)
                .collect(),
            None => [0.25, 0.5, 1.0, 2.0, 4.0, 8.0]
                .iter()
                .map(|f| f * scn.controller.beta)
                .collect(),
        };
        axes.insert(
            0,
            Axis {
                param: Param::Beta,
                values,
            },
        );
    }
    if axes.is_empty() {
        return bad("nothing to sweep: give --param NAME=VALUES or --bisect beta");
    }
    // Refused before the product is built: its size is the product of the list lengths.
    // A bisection adds at most 40 rounds x phases x jobs points, each flown --repeats times.
    let bisection = if a.bisect.is_some() {
        40 * scn.phases.len() * a.jobs * a.repeats
    } else {
        0
    };
    let runs = axes
        .iter()
        .try_fold(a.repeats, |n, ax| n.checked_mul(ax.values.len()))
        .and_then(|n| n.checked_add(bisection));
    if runs.is_none_or(|n| n > bounds::MAX_SWEEP_RUNS) {
        let sizes: Vec<String> = axes
            .iter()
            .map(|ax| format!("{} {}", ax.values.len(), ax.param))
            .collect();
        return bad(format!(
            "--param grid {} x --repeats {}{}: more than {} runs",
            sizes.join(" x "),
            a.repeats,
            if bisection > 0 {
                format!(" + bisection up to {bisection}")
            } else {
                String::new()
            },
            bounds::MAX_SWEEP_RUNS
        ));
    }
    let points = match grid::product(&axes) {
        Ok(p) => p,
        Err(e) => return bad(e),
    };
    let ctx = Ctx {
        path: path.clone(),
        base,
        agents: scn.agents(),
        is_sitl,
        settings: Settings {
            hold_s,
            probe_rad,
            growth_tol: a.growth_tol,
            amplitude_tol_m: scn.checks.final_max_error_m,
            lockstep: a.lockstep,
        },
        classify: ClassifyOptions {
            growth_tol: a.growth_tol,
            ..ClassifyOptions::for_tolerance(scn.checks.final_max_error_m)
        },
        beta_star,
        sitl: a.sitl.clone(),
        speedup: a.speedup,
        port_base: a.port_base,
    };
    // Every point must make a valid scenario before anything flies.
    for p in &points {
        if let Err(e) = ctx.scenario(p, 0, ctx.port_for(0).ok(), |_| {}) {
            return bad(e);
        }
    }
    if let Err(e) = ctx.port_for(a.jobs.saturating_sub(1)) {
        return bad(e);
    }
    let mut jobs: Vec<Job> = Vec::new();
    for p in &points {
        for r in 0..a.repeats {
            jobs.push(Job {
                index: jobs.len(),
                repeat: r,
                bisection: false,
                point: p.clone(),
            });
        }
    }
    if a.run_one {
        if jobs.len() != 1 {
            return bad(format!(
                "--run-one flies one point; the --param grid has {} runs",
                jobs.len()
            ));
        }
        let out = a.out.clone().unwrap_or_default();
        let job = Job {
            index: a.index,
            repeat: a.repeat,
            ..jobs.remove(0)
        };
        if a.repeat > 0 && a.repeats > 1 {
            return bad("--run-one takes --repeat K, not --repeats");
        }
        // Emitted commands pass their own block through --port-base.
        let rec = run_job(&ctx, &job, Some(a.port_base), &out);
        println!("{}", describe(&rec));
        return Ok(());
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-sweep", scn.name)));
    if a.emit_commands {
        let exe = std::env::current_exe()
            .map_or_else(|_| "offboard".to_string(), |p| p.display().to_string());
        let out = absolute(&out);
        let scn_path = absolute(&path);
        // Each command gets its own port block: the last one is checked before any line is
        // printed, so a grid that does not fit prints nothing.
        if let Err(e) = ctx.port_for(jobs.len().saturating_sub(1)) {
            return bad(format!("{e} (lower --port-base or split the sweep)"));
        }
        for job in &jobs {
            let port = ctx.port_for(job.index).unwrap_or(a.port_base);
            let mut cmd = vec![
                shell_quote(&exe),
                "sweep".into(),
                shell_quote(&scn_path.display().to_string()),
            ];
            for arg in grid::point_args(&job.point) {
                cmd.push("--param".into());
                cmd.push(shell_quote(&arg));
            }
            cmd.extend([
                "--run-one".into(),
                "--index".into(),
                job.index.to_string(),
                "--repeat".into(),
                job.repeat.to_string(),
            ]);
            cmd.extend([
                "--out".into(),
                shell_quote(&run_dir(&out, job.index).display().to_string()),
            ]);
            cmd.extend(["--port-base".into(), port.to_string()]);
            cmd.extend([
                "--hold-s".into(),
                format!("{hold_s:?}"),
                "--probe-rad".into(),
                format!("{probe_rad:?}"),
                "--growth-tol".into(),
                format!("{:?}", a.growth_tol),
            ]);
            if a.lockstep {
                cmd.push("--lockstep".into());
            }
            if let Some(s) = &a.sitl {
                cmd.extend([
                    "--sitl".into(),
                    shell_quote(&absolute(s).display().to_string()),
                ]);
            }
            if let Some(k) = a.speedup {
                cmd.extend(["--speedup".into(), format!("{k:?}")]);
            }
            println!("{}", cmd.join(" "));
        }
        return Ok(());
    }
    std::fs::create_dir_all(&out)?;
    let mut runs = run_all(&ctx, &jobs, a.jobs, &out);
    if a.bisect.is_some() {
        let others: Vec<(Param, f64)> = points[0]
            .iter()
            .copied()
            .filter(|(p, _)| *p != Param::Beta)
            .collect();
        let nphase = scn.phases.len();
        for _round in 0..40 {
            let mut want: Vec<f64> = Vec::new();
            for k in 0..nphase {
                let results: Vec<(f64, classify::Class)> = runs
                    .iter()
                    .filter_map(|r| {
                        Some((
                            r.param("beta")?,
                            r.phases
                                .get(k)
                                .map_or(classify::Class::Aborted, |p| p.class.class),
                        ))
                    })
                    .collect();
                let b = bisect::bracket(&results);
                if b.relative_width() > a.bisect_tol {
                    want.extend(bisect::interior(&b, a.jobs.max(1)));
                }
            }
            want.sort_by(f64::total_cmp);
            want.dedup_by(|x, y| (*x - *y).abs() <= 1e-12 * y.abs());
            if want.is_empty() {
                break;
            }
            let mut more = Vec::new();
            for v in want {
                let mut point = vec![(Param::Beta, v)];
                point.extend(others.iter().copied());
                for r in 0..a.repeats {
                    more.push(Job {
                        index: runs.len() + more.len(),
                        repeat: r,
                        bisection: true,
                        point: point.clone(),
                    });
                }
            }
            runs.extend(run_all(&ctx, &more, a.jobs, &out));
        }
    }
    let params = varying(&runs);
    let rep = report::build(runs, params);
    report::write_all(&rep, &out)?;
    print!("{}", report::render(&rep));
    println!(
        "sweep results in {} (sweep.json, sweep.csv, stability.svg, run-NNNN/)",
        out.display()
    );
    Ok(())
}

/// `--collect DIR`: the report from DIR/run-*/run.json.
fn collect(dir: &Path, out: Option<&Path>) -> Result<(), SweepError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) => return bad(format!("--collect {}: {e}", dir.display())),
    };
    let mut runs = Vec::new();
    let mut names: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.join("run.json").is_file())
        .collect();
    names.sort();
    for p in names {
        let f = p.join("run.json");
        let text = std::fs::read_to_string(&f)?;
        match serde_json::from_str::<RunRecord>(&text) {
            Ok(r) => runs.push(r),
            Err(e) => return bad(format!("{}: not a sweep run record: {e}", f.display())),
        }
    }
    if runs.is_empty() {
        return bad(format!(
            "--collect {}: no run-*/run.json inside",
            dir.display()
        ));
    }
    let params = varying(&runs);
    let rep = report::build(runs, params);
    let out = out.unwrap_or(dir);
    report::write_all(&rep, out)?;
    print!("{}", report::render(&rep));
    println!(
        "sweep results in {} (sweep.json, sweep.csv, stability.svg)",
        out.display()
    );
    Ok(())
}
