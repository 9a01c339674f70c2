//! End to end over MAVLink: lockstep (docs/lockstep.md). Two `offboard run --lockstep` flights
//! of the paper's case study (six real `sitl --lockstep` vehicles) write byte-identical
//! telemetry.csv files and pass their checks (one with offboard starting sitl itself, one
//! against vehicles started here with `--connect`), and so does a third with `offboard
//! monitor`'s [`Monitor`] on the vehicles' GCS links for the whole run (a non-master client
//! that heart-beats and is streamed telemetry), and a fourth with 1 % injected loss; killing `offboard` mid-flight stops the
//! vehicles' clock (time_boot_ms answered to a GCS request no longer advances while the
//! vehicles keep heart-beating, armed in OFFBOARD) and sitl's watchdog says so on stderr.

mod runner_common;
use proto::{Encoder, Outbound, Target, TelemetryMsg};
use runner_common::*;
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The repository's case study with its ports moved to `ports` and the model path made
/// absolute ([`case_study_on`]), written into `dir`.
fn case_study(dir: &Path, ports: [u16; 4]) -> PathBuf {
    let f = dir.join(format!("case-{}.toml", ports[0]));
    std::fs::write(&f, case_study_on(ports)).unwrap();
    f
}

/// `--profile P` when the scenario names a sensor profile (the runner passes it to the sitl it
/// starts; vehicles started here must fly the same one).
fn profile_args(scenario: &Path) -> Vec<String> {
    let scn = offboard::scenario::load(scenario).unwrap();
    match &scn.plant.kind {
        offboard::scenario::PlantKind::Sitl(s) => s
            .profile
            .iter()
            .flat_map(|p| ["--profile".to_string(), p.clone()])
            .collect(),
        _ => Vec::new(),
    }
}

fn spawn_arg(scenario: &Path) -> String {
    let scn = offboard::scenario::load(scenario).unwrap();
    scn.spawn
        .iter()
        .map(|p| format!("{},{},{}", p[0], p[1], p[2]))
        .collect::<Vec<_>>()
        .join(";")
}

/// `sitl --lockstep` with the scenario's six vehicles on `ports` (GCS link to ports[3]); its
/// stderr lines are collected (and echoed).
fn start_lockstep_sitl(
    sitl: &Path,
    scenario: &Path,
    ports: [u16; 4],
) -> (Proc, Arc<Mutex<Vec<String>>>) {
    let mut child = Command::new(sitl)
        .args([
            "--instances",
            "6",
            "--lockstep",
            "--spawn",
            &spawn_arg(scenario),
        ])
        .args(profile_args(scenario))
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
            &format!("127.0.0.1:{}", ports[3]),
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let lines = Arc::new(Mutex::new(Vec::<String>::new()));
    {
        let lines = lines.clone();
        std::thread::spawn(move || {
            use std::io::BufRead as _;
            for l in std::io::BufReader::new(stderr).lines() {
                let Ok(l) = l else { break };
                eprintln!("{l}");
                lines.lock().unwrap().push(l);
            }
        });
    }
    (Proc(child), lines)
}

/// `--connect` arguments for the six vehicles of `ports` (PX4-style listening endpoints).
fn connect_args(ports: [u16; 4]) -> Vec<String> {
    let mut a = vec!["--connect".to_string()];
    a.extend((0..6).map(|i| format!("udpin:127.0.0.1:{}", ports[0] + i)));
    a
}

/// `offboard run SCENARIO --lockstep --out OUT [extra]`, to completion; returns telemetry.csv.
fn fly(scenario: &Path, out: &Path, extra: &[String]) -> Vec<u8> {
    let mut p = Proc(
        Command::new(offboard())
            .arg("run")
            .arg(scenario)
            .arg("--lockstep")
            .arg("--out")
            .arg(out)
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(out.with_extension("stderr")).unwrap())
            .spawn()
            .unwrap(),
    );
    let status = wait_exit(&mut p, Duration::from_secs(240));
    let log = std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default();
    assert!(
        status.success(),
        "lockstep case study failed: {status:?}\n{log}"
    );
    std::fs::read(out.join("telemetry.csv")).unwrap()
}

#[test]
fn lockstep_case_study_is_bit_identical_with_and_without_a_monitor() {
    let Some(sitl) = sitl() else { return };
    let dir = temp_dir("lockstep-det");
    // The user's command: offboard starts sitl --lockstep itself.
    let a = fly(&case_study(&dir, free_ports(6)), &dir.join("a"), &[]);
    assert!(a.len() > 100_000, "telemetry.csv of {} bytes", a.len());
    // Vehicles started here (GCS link to a port nobody listens on), flown with --connect.
    let ports = free_ports(6);
    let (_vehicles, _) = start_lockstep_sitl(&sitl, &case_study(&dir, ports), ports);
    let b = fly(
        &case_study(&dir, ports),
        &dir.join("b"),
        &connect_args(ports),
    );
    assert!(
        a == b,
        "two lockstep runs differ (telemetry.csv {} vs {} bytes)",
        a.len(),
        b.len()
    );

    // The same with `offboard monitor`'s Monitor where the vehicles' GCS links send, from before
    // the vehicles start: it hears all six from their first heartbeat and heart-beats back as
    // a GCS (so each vehicle streams to it and runs its GCS-loss detector) the whole run.
    let ports = free_ports(6);
    let (rt, monitor) = monitor_on(ports[3]);
    let (_vehicles, _) = start_lockstep_sitl(&sitl, &case_study(&dir, ports), ports);
    let c = fly(
        &case_study(&dir, ports),
        &dir.join("c"),
        &connect_args(ports),
    );
    let views = {
        let _g = rt.enter();
        monitor.views()
    };
    assert_eq!(
        views.iter().filter(|v| v.position_valid).count(),
        6,
        "the monitor saw every vehicle's position"
    );
    assert!(
        views.iter().all(|v| v.rx_count > 1000),
        "the monitor was streamed telemetry: {:?}",
        views.iter().map(|v| v.rx_count).collect::<Vec<_>>()
    );
    assert!(
        a == c,
        "the monitored lockstep run differs (telemetry.csv {} vs {} bytes)",
        a.len(),
        c.len()
    );

    // 1 % of the datagrams lost both ways on both links: grants and answers are resent, the
    // answer carries everything the runner decides on, so the flight is the same.
    let d = fly(
        &case_study(&dir, free_ports(6)),
        &dir.join("d"),
        &["--link-loss".to_string(), "1".to_string()],
    );
    assert!(
        a == d,
        "the lockstep run with injected loss differs (telemetry.csv {} vs {} bytes)",
        a.len(),
        d.len()
    );
}

/// A GCS-side probe: asks vehicle `addr` for LOCAL_POSITION_NED (REQUEST_MESSAGE) and returns
/// its time_boot_ms; also counts the vehicle's HEARTBEATs it read.
struct Probe {
    sock: UdpSocket,
    enc: Encoder,
    heartbeats: usize,
}

impl Probe {
    fn new() -> Probe {
        let sock = UdpSocket::bind(("127.0.0.1", 0)).unwrap();
        sock.set_read_timeout(Some(Duration::from_millis(100)))
            .unwrap();
        Probe {
            sock,
            enc: Encoder::new(255, 190),
            heartbeats: 0,
        }
    }

    /// Reads for at most `wall`, until `stop` holds for a message.
    fn read_until(&mut self, wall: Duration, mut stop: impl FnMut(&TelemetryMsg) -> bool) -> bool {
        let t0 = Instant::now();
        let mut buf = [0u8; 2048];
        let mut frames = Vec::new();
        let mut stats = proto::RxStats::default();
        while t0.elapsed() < wall {
            let Ok((n, _)) = self.sock.recv_from(&mut buf) else {
                continue;
            };
            frames.clear();
            proto::parse_datagram(&buf[..n], &mut frames, &mut stats);
            for f in &frames {
                let Some(m) = proto::translate_telemetry(f) else {
                    continue;
                };
                if matches!(m, TelemetryMsg::Heartbeat(_)) {
                    self.heartbeats += 1;
                }
                if stop(&m) {
                    return true;
                }
            }
        }
        false
    }

    fn time_boot_ms(&mut self, addr: SocketAddr) -> u32 {
        let mut out = Vec::new();
        let req = Outbound::CommandLong {
            target: Target {
                system: 1,
                component: 1,
            },
            command: 512, // REQUEST_MESSAGE
            confirmation: 0,
            params: [32.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        };
        self.enc.encode(&req, &mut out);
        self.sock.send_to(&out, addr).unwrap();
        let mut t = None;
        let got = self.read_until(Duration::from_secs(3), |m| match m {
            TelemetryMsg::LocalPosition(p) => {
                t = Some(p.time_boot_ms);
                true
            }
            _ => false,
        });
        assert!(got, "no LOCAL_POSITION_NED answer to REQUEST_MESSAGE");
        t.unwrap()
    }
}

#[test]
fn killing_offboard_stops_the_lockstep_clock_and_the_watchdog_says_so() {
    let Some(sitl) = sitl() else { return };
    let dir = temp_dir("lockstep-kill");
    let ports = free_ports(6);
    // A long second phase, so the kill certainly lands mid-flight however fast the machine.
    let scenario = case_study(&dir, ports);
    let text = std::fs::read_to_string(&scenario)
        .unwrap()
        .replace("duration_s = 40.0", "duration_s = 400.0");
    std::fs::write(&scenario, text).unwrap();
    let (_vehicles, lines) = start_lockstep_sitl(&sitl, &scenario, ports);
    let out = dir.join("run");
    let mut controller = Proc(
        Command::new(offboard())
            .arg("run")
            .arg(&scenario)
            .arg("--lockstep")
            .arg("--out")
            .arg(&out)
            .args(connect_args(ports))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap(),
    );
    wait_until(
        "the lockstep flight at scenario time 2 s",
        Duration::from_secs(120),
        || checkpoint_t(&out).is_some_and(|t| t >= 2.0),
    );
    controller.0.kill().unwrap();
    let _ = controller.0.wait();
    wait_until(
        "sitl's lockstep watchdog line",
        Duration::from_secs(15),
        || {
            lines
                .lock()
                .unwrap()
                .iter()
                .any(|l| l.contains("lockstep: no clock grant from the controller"))
        },
    );
    let vehicle = SocketAddr::from(([127, 0, 0, 1], ports[2]));
    let mut probe = Probe::new();
    let t1 = probe.time_boot_ms(vehicle);
    // Wall time passes (the vehicle's held 1 Hz HEARTBEAT comes twice), sim time does not.
    // ... and the held vehicle is still armed in OFFBOARD: no failsafe ran, its timer is frozen.
    let mut beats = 0;
    let alive = probe.read_until(Duration::from_secs(10), |m| {
        if let TelemetryMsg::Heartbeat(hb) = m {
            assert!(
                hb.armed && hb.mode == Some(proto::FlightMode::Offboard),
                "held vehicle left OFFBOARD: {hb:?}"
            );
            beats += 1;
        }
        beats >= 2
    });
    assert!(alive, "the held vehicle heart-beats ({beats} in 10 s)");
    let t2 = probe.time_boot_ms(vehicle);
    assert!(t1 > 2000, "the flight had run (time_boot_ms {t1})");
    assert_eq!(t1, t2, "sim time ran without the controller");
}

/// Link latency and jitter in lockstep are sim time (runner::delay): two lockstep runs of the
/// case study with 20 ms latency and 10 ms jitter on every link write byte-identical
/// telemetry.csv files, and they differ from the run without (the delay changes the flight).
#[test]
fn lockstep_latency_and_jitter_are_sim_time_and_reproducible() {
    let Some(_sitl) = sitl() else { return };
    let dir = temp_dir("lockstep-latency");
    let delay: Vec<String> = ["--link-latency", "20", "--link-jitter", "10"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let a = fly(&case_study(&dir, free_ports(6)), &dir.join("a"), &delay);
    let b = fly(&case_study(&dir, free_ports(6)), &dir.join("b"), &delay);
    assert!(a.len() > 100_000, "telemetry.csv of {} bytes", a.len());
    assert!(
        a == b,
        "two lockstep runs with the same latency differ (telemetry.csv {} vs {} bytes)",
        a.len(),
        b.len()
    );
    let clean = fly(&case_study(&dir, free_ports(6)), &dir.join("clean"), &[]);
    assert!(a != clean, "latency did not change the lockstep flight");
    let _ = std::fs::remove_dir_all(&dir);
}
