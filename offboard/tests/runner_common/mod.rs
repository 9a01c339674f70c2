//! Shared helpers of the `runner_*` end-to-end tests: find the real `sitl` beside the test's
//! `offboard`, pick free UDP ports, write scenarios, start processes, wait with timeouts.
#![allow(
    dead_code,
    reason = "helpers shared by several test files; each file uses a part of them"
)]

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub fn offboard() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_offboard"))
}

/// Strict mode (tests/run.sh sets TILTSWARM_STRICT=1; CI=true counts too): a missing tool is a
/// failure, never a skip.
pub fn strict() -> bool {
    let on = |k: &str| std::env::var(k).is_ok_and(|v| !v.is_empty() && v != "0" && v != "false");
    on("TILTSWARM_STRICT") || on("CI")
}

/// The `sitl` executable beside `offboard`. None (test skipped, with a loud message) when it is
/// not built; a failure instead in [`strict`] mode, so the test command cannot pass without flying.
pub fn sitl() -> Option<PathBuf> {
    let p = offboard().with_file_name(format!("sitl{}", std::env::consts::EXE_SUFFIX));
    if p.is_file() {
        return Some(p);
    }
    assert!(!strict(), "{} not built (strict mode: TILTSWARM_STRICT or CI set): build it (cargo build --release -p sitl)", p.display());
    eprintln!("SKIPPED (not a pass): {} not built (cargo build --release -p sitl); TILTSWARM_STRICT=1 makes this a failure", p.display());
    None
}

/// A base port with `n` free consecutive ports in each of four blocks (api, bind, gcs bind, gcs).
pub fn free_ports(n: u16) -> [u16; 4] {
    // Tests of one binary run in parallel threads: each call starts elsewhere, so two callers
    // never pick the same still-unbound block.
    static CALLS: std::sync::atomic::AtomicU16 = std::sync::atomic::AtomicU16::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let seed = (std::process::id() as u16)
        .wrapping_mul(7919)
        .wrapping_add(call.wrapping_mul(211));
    for k in 0..400u16 {
        let base = 20000 + (seed.wrapping_add(k.wrapping_mul(97)) % 900) * 40;
        let blocks = [base, base + 10, base + 20, base + 30];
        let ok = blocks
            .iter()
            .all(|&b| (0..n.max(1)).all(|i| UdpSocket::bind(("127.0.0.1", b + i)).is_ok()));
        if ok {
            return blocks;
        }
    }
    panic!("no free UDP ports");
}

pub fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("offboard-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Kill (by handle) and reap on drop.
pub struct Proc(pub Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `sitl` with `instances` vehicles; waits for its READY lines (20 s at most).
pub fn start_sitl(
    bin: &Path,
    instances: usize,
    speedup: f64,
    spawn: &str,
    ports: [u16; 4],
    gcs: u16,
) -> Proc {
    start_sitl_with(bin, instances, speedup, spawn, ports, gcs, &[])
}

/// [`start_sitl`] with extra command-line arguments (e.g. `--profile vision`, so a fleet flies
/// the profile the scenario names, as the runner's own `sitl` does).
pub fn start_sitl_with(
    bin: &Path,
    instances: usize,
    speedup: f64,
    spawn: &str,
    ports: [u16; 4],
    gcs: u16,
    extra: &[String],
) -> Proc {
    let mut child = Command::new(bin)
        .args([
            "--instances",
            &instances.to_string(),
            "--speedup",
            &speedup.to_string(),
            "--spawn",
            spawn,
        ])
        .args([
            "--api-base",
            &format!("127.0.0.1:{}", ports[0]),
            "--bind-base",
            &ports[1].to_string(),
        ])
        .args([
            "--gcs-bind-base",
            &ports[2].to_string(),
            "--gcs",
            &format!("127.0.0.1:{gcs}"),
        ])
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start sitl");
    let out = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use std::io::BufRead as _;
        for line in std::io::BufReader::new(out).lines() {
            let Ok(l) = line else { break };
            if l.starts_with("READY") && tx.send(()).is_err() {
                break;
            }
        }
    });
    let p = Proc(child);
    for _ in 0..instances {
        rx.recv_timeout(Duration::from_secs(20))
            .expect("sitl READY within 20 s");
    }
    p
}

/// Wait for `cond` (polled every 20 ms) at most `timeout`; panics naming `what` otherwise.
pub fn wait_until(what: &str, timeout: Duration, mut cond: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !cond() {
        assert!(
            t0.elapsed() < timeout,
            "timed out after {timeout:?} waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Wait for a child to exit, at most `timeout` (killed and a panic otherwise).
pub fn wait_exit(p: &mut Proc, timeout: Duration) -> std::process::ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(s) = p.0.try_wait().unwrap() {
            return s;
        }
        if t0.elapsed() > timeout {
            let _ = p.0.kill();
            panic!("process still running after {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The scenario time in `dir/resume.json` (the runner's checkpoint), if any.
pub fn checkpoint_t(dir: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(dir.join("resume.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    v["t_s"].as_f64()
}

pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written");
    serde_json::from_str(&text).unwrap()
}

/// The outer-loop part of a SITL scenario shared by these tests: gains of
/// scenarios/paper-case-study.toml (feed-forward on), 50 Hz.
pub const CONTROLLER: &str = r#"
[controller]
beta = 1.0
rate_hz = 50.0
feedforward = true
[controller.x]
gain = 2.0
poles = [-2.0]
[controller.y]
gain = 2.0
zeros = [-1.0]
poles = [-4.0]
[controller.z]
gain = 2.0
zeros = [-1.0]
poles = [-4.0]
[controller.roll]
gain = 5.0
poles = [-5.0, -10.0]
[controller.pitch]
gain = 5.0
poles = [-5.0, -10.0]
[controller.yaw]
gain = 5.0
poles = [-5.0, -10.0]
"#;

/// `offboard run` with extra args, stdout/stderr captured to files in `dir`.
pub fn start_offboard(scn: &Path, out: &Path, extra: &[String]) -> Proc {
    let log = |n: &str| {
        std::fs::File::create(out.with_file_name(format!(
            "{}.{n}",
            out.file_name().unwrap().to_string_lossy()
        )))
        .unwrap()
    };
    let child = Command::new(offboard())
        .arg("run")
        .arg(scn)
        .arg("--out")
        .arg(out)
        .args(extra)
        .stdin(Stdio::null())
        .stdout(log("stdout"))
        .stderr(log("stderr"))
        .spawn()
        .expect("start offboard");
    Proc(child)
}

pub fn logs(out: &Path) -> String {
    let read = |n: &str| {
        std::fs::read_to_string(out.with_file_name(format!(
            "{}.{n}",
            out.file_name().unwrap().to_string_lossy()
        )))
        .unwrap_or_default()
    };
    format!("stdout:\n{}\nstderr:\n{}", read("stdout"), read("stderr"))
}

/// The paper case study (scenarios/paper-case-study.toml).
pub fn case_study_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper-case-study.toml")
}

/// The case study's text, its model file named by absolute path (so a copy loads anywhere).
pub fn case_study_text() -> String {
    let models =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/models/sitl-identified.toml");
    let text = std::fs::read_to_string(case_study_path()).unwrap();
    let out = text.replace(
        "model = \"models/sitl-identified.toml\"",
        &format!("model = {:?}", models.display().to_string()),
    );
    assert_ne!(out, text, "the case study's plant.model line moved");
    out
}

/// The case study (as [`case_study_text`]) with its sitl ports moved to `ports` (api, bind,
/// gcs-bind bases).
pub fn case_study_on(ports: [u16; 4]) -> String {
    let text = case_study_text()
        .replace(
            "api_base_port = 14540",
            &format!("api_base_port = {}", ports[0]),
        )
        .replace(
            "bind_base_port = 14580",
            &format!(
                "bind_base_port = {}\ngcs_bind_base_port = {}",
                ports[1], ports[2]
            ),
        );
    assert!(
        text.contains(&format!("api_base_port = {}", ports[0]))
            && text.contains(&format!("bind_base_port = {}", ports[1])),
        "the case study's port lines moved"
    );
    text
}

/// A one-worker tokio runtime and an `offboard monitor` listener on 127.0.0.1:`port` in it
/// (keep the runtime alive as long as the monitor).
pub fn monitor_on(port: u16) -> (tokio::runtime::Runtime, offboard::fleet::Monitor) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let monitor = rt
        .block_on(offboard::fleet::Monitor::bind(
            offboard::fleet::Endpoint::Listen(std::net::SocketAddr::from(([127, 0, 0, 1], port))),
        ))
        .unwrap();
    (rt, monitor)
}
