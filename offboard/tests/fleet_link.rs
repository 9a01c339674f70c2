//! The fleet link (docs/fleet-link.md) end to end against the real `sitl`: more than 254
//! vehicles on one socket pair, commanded and flown through [`Fleet`], vehicles with the same
//! sysid kept apart by their instance index; and hostile envelopes at sitl's fleet socket,
//! counted and dropped while the fleet keeps flying.

mod runner_common;

use offboard::fleet::{Fleet, FleetConfig, VehicleView};
use proto::FlightMode;
use std::io::Read as _;
use std::net::{SocketAddr, UdpSocket};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// `n` consecutive free UDP ports (for the GCS links of a large fleet), plus two more for the
/// fleet sockets right after them.
fn free_block(n: u16) -> u16 {
    // The tests of this file run in parallel: each call starts its search elsewhere.
    static CALLS: std::sync::atomic::AtomicU16 = std::sync::atomic::AtomicU16::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let seed = (std::process::id() as u16)
        .wrapping_mul(7919)
        .wrapping_add(call.wrapping_mul(17));
    for k in 0..200u16 {
        let base = 30000 + (seed.wrapping_add(k.wrapping_mul(613)) % 40) * 700;
        if (0..n + 3).all(|i| UdpSocket::bind(("127.0.0.1", base + i)).is_ok()) {
            return base;
        }
    }
    panic!("no {n} free consecutive UDP ports");
}

/// Kill (by handle) and reap on drop.
struct Sitl(Child);

impl Drop for Sitl {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `sitl --instances n --fleet-link` with its GCS links at `base`..: returns the process and
/// (sitl's fleet socket, ours). Waits for the n READY lines and checks they name the fleet link.
fn start(bin: &std::path::Path, n: u16, base: u16) -> (Sitl, SocketAddr, SocketAddr) {
    start_with(bin, n, base, &[])
}

/// [`start`] with more sitl flags.
fn start_with(
    bin: &std::path::Path,
    n: u16,
    base: u16,
    extra: &[&str],
) -> (Sitl, SocketAddr, SocketAddr) {
    let addr = |p: u16| SocketAddr::from(([127, 0, 0, 1], p));
    let (sitl_fl, ours, gcs) = (addr(base + n), addr(base + n + 1), addr(base + n + 2));
    let mut child = Command::new(bin)
        .args(["--instances", &n.to_string(), "--profile", "ideal"])
        .args(["--fleet-link", &sitl_fl.to_string()])
        .args(["--fleet-remote", &ours.to_string()])
        .args(["--gcs-bind-base", &base.to_string()])
        .args(["--gcs", &gcs.to_string()])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start sitl");
    let mut out = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut s = String::new();
        let mut buf = [0u8; 65536];
        while let Ok(k) = out.read(&mut buf) {
            if k == 0 {
                break;
            }
            s.push_str(&String::from_utf8_lossy(&buf[..k]));
            let ready = s.lines().filter(|l| l.starts_with("READY")).count();
            if ready >= usize::from(n) {
                let _ = tx.send(s.clone());
                break;
            }
        }
        // Keep draining so sitl never blocks on a full pipe.
        while matches!(out.read(&mut buf), Ok(k) if k > 0) {}
    });
    let text = rx
        .recv_timeout(Duration::from_secs(30))
        .expect("sitl READY lines");
    let last = text
        .lines()
        .find(|l| l.starts_with(&format!("READY vehicle={} ", n - 1)))
        .expect("READY of the last vehicle");
    assert!(last.contains(&format!("api_bind={sitl_fl}")), "{last}");
    assert!(last.contains(&format!("api_remote={ours}")), "{last}");
    assert!(last.ends_with("api_link=fleet"), "{last}");
    (Sitl(child), sitl_fl, ours)
}

/// sitl's stderr after SIGINT (its exit lines), within 10 s.
fn interrupt_and_read_stderr(mut s: Sitl) -> String {
    let pid = s.0.id().to_string();
    let _ = Command::new("kill").args(["-INT", &pid]).status();
    let mut err = s.0.stderr.take().unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        if let Ok(Some(_)) = s.0.try_wait() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut text = String::new();
    let _ = err.read_to_string(&mut text);
    text
}

/// A two-worker runtime and a Fleet over `cfg`, every vehicle heard within `timeout` (keep the
/// runtime as long as the fleet).
fn connect(cfg: FleetConfig, timeout: Duration) -> (tokio::runtime::Runtime, Fleet) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let fleet = rt.block_on(Fleet::connect(cfg)).unwrap();
    rt.block_on(fleet.wait_connected(timeout)).unwrap();
    (rt, fleet)
}

fn near(v: &VehicleView, p: [f64; 3], tol: f64) -> bool {
    v.position_valid && (0..3).all(|k| (v.p_n[k] - p[k]).abs() < tol)
}

#[test]
fn fleet_link_flies_260_vehicles_and_keeps_repeated_sysids_apart() {
    let Some(bin) = runner_common::sitl() else {
        return;
    };
    const N: u16 = 260;
    let base = free_block(N);
    let (sitl, sitl_fl, ours) = start(&bin, N, base);
    // Every one of the 260 is heard through the one socket, under its own index.
    let (rt, fleet) = connect(
        FleetConfig::fleet_link(usize::from(N), ours, sitl_fl),
        Duration::from_secs(30),
    );
    assert_eq!(fleet.view(0).sysid, fleet.view(254).sysid, "sysid repeats");
    assert_eq!(fleet.view(1).sysid, fleet.view(255).sysid);
    // Vehicles 0 and 254 (both sysid 1), 1 and 259: each to its own setpoint.
    let flown = [0usize, 254, 1, 259];
    let mut targets = Vec::new();
    for (k, &i) in flown.iter().enumerate() {
        let p0 = fleet.view(i).p_n;
        let t = [
            p0[0] + 0.5 + 0.4 * k as f64,
            p0[1] - 0.3 * k as f64,
            -1.5 - 0.25 * k as f64,
        ];
        fleet
            .stream_pose(i, Some([t[0], t[1], t[2], 0.0, 0.0, 0.0].into()))
            .unwrap();
        targets.push(t);
    }
    for &i in &flown {
        rt.block_on(async {
            fleet.set_mode(i, FlightMode::Offboard).await?;
            fleet.arm(i, true).await
        })
        .unwrap_or_else(|e| panic!("vehicle {i}: {e}"));
    }
    for (&i, t) in flown.iter().zip(&targets) {
        let v = rt
            .block_on(
                fleet.wait_for(i, "at its setpoint", Duration::from_secs(40), |v| {
                    near(v, *t, 0.1)
                }),
            )
            .unwrap_or_else(|e| panic!("vehicle {i}: {e}; view {:?}", fleet.view(i).p_n));
        assert!(
            v.armed && v.mode == Some(FlightMode::Offboard),
            "vehicle {i}"
        );
        // The echo of the active setpoint is its own, not its sysid twin's.
        let echo = v.position_target.and_then(|p| p.position).unwrap();
        assert!(
            (0..3).all(|k| (echo[k] - t[k]).abs() < 1e-3),
            "vehicle {i}: echo {echo:?} vs {t:?}"
        );
    }
    // Their twins and neighbours were never commanded: on the ground, disarmed, not in OFFBOARD.
    for i in [2usize, 253, 255, 256, 258] {
        let v = fleet.view(i);
        assert!(!v.armed, "vehicle {i} armed");
        assert_ne!(v.mode, Some(FlightMode::Offboard), "vehicle {i}");
        assert!(v.p_n[2] > -0.2, "vehicle {i} in the air: {:?}", v.p_n);
    }
    let st = fleet.fleet_link_stats().unwrap();
    assert_eq!(st.rx.dropped(), 0, "{:?}", st.rx);
    // Many vehicles per datagram: far fewer datagrams than records.
    assert!(st.rx.records > 4 * st.rx.datagrams, "{:?}", st.rx);
    drop(fleet);
    let err = interrupt_and_read_stderr(sitl);
    assert!(
        err.contains("dropped: bad header 0, truncated 0, trailing 0, unknown index 0"),
        "{err}"
    );
}

#[test]
fn hostile_envelopes_are_counted_and_dropped_and_the_fleet_keeps_flying() {
    let Some(bin) = runner_common::sitl() else {
        return;
    };
    const N: u16 = 4;
    let base = free_block(N);
    let (sitl, sitl_fl, ours) = start(&bin, N, base);
    let (rt, fleet) = connect(
        FleetConfig::fleet_link(usize::from(N), ours, sitl_fl),
        Duration::from_secs(20),
    );
    let p0 = fleet.view(0).p_n;
    let t = [p0[0] + 0.5, p0[1], -1.5];
    fleet
        .stream_pose(0, Some([t[0], t[1], t[2], 0.0, 0.0, 0.0].into()))
        .unwrap();
    rt.block_on(async {
        fleet.set_mode(0, FlightMode::Offboard).await?;
        fleet.arm(0, true).await
    })
    .unwrap();
    rt.block_on(
        fleet.wait_for(0, "at its setpoint", Duration::from_secs(30), |v| {
            near(v, t, 0.1)
        }),
    )
    .unwrap();

    // A rogue sender at sitl's fleet socket.
    let rogue = UdpSocket::bind("127.0.0.1:0").unwrap();
    let good = {
        let mut p = proto::fleet_link::Packer::new(1400).unwrap();
        let mut d = Vec::new();
        p.push(1, &[1, 2, 3], &mut |_: &[u8]| {}).unwrap();
        p.push(2, &[4, 5], &mut |_: &[u8]| {}).unwrap();
        p.flush(&mut |x: &[u8]| d = x.to_vec());
        d
    };
    let mut bad_version = good.clone();
    bad_version[3] = 9;
    let mut too_many = good.clone();
    too_many[4] = 200;
    let mut trailing = good.clone();
    trailing.extend_from_slice(&[0xAA; 7]);
    let unknown = {
        let mut p = proto::fleet_link::Packer::new(1400).unwrap();
        let mut d = Vec::new();
        p.push(99_999, &[0xFD, 0, 0], &mut |_: &[u8]| {}).unwrap();
        p.flush(&mut |x: &[u8]| d = x.to_vec());
        d
    };
    // A plain MAVLink HEARTBEAT start (no envelope), garbage, an empty datagram.
    let plain = vec![0xFD, 9, 0, 0, 0, 1, 1, 0, 0, 0];
    let rounds = 50u64;
    for _ in 0..rounds {
        for d in [
            &bad_version,
            &too_many,
            &trailing,
            &unknown,
            &plain,
            &b"garbage"[..].to_vec(),
            &Vec::new(),
            &good[..good.len() - 1].to_vec(),
        ] {
            rogue.send_to(d, sitl_fl).unwrap();
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    // Still flying its setpoint, telemetry still arriving.
    std::thread::sleep(Duration::from_millis(300));
    let rx_before = fleet.view(0).rx_count;
    let v = rt
        .block_on(
            fleet.wait_for(0, "fresh telemetry", Duration::from_secs(5), |v| {
                v.rx_count > rx_before + 20
            }),
        )
        .unwrap();
    assert!(v.armed && near(&v, t, 0.1), "{:?}", v.p_n);
    drop(fleet);
    let err = interrupt_and_read_stderr(sitl);
    let line = err
        .lines()
        .find(|l| l.contains("sitl: fleet link: received"))
        .unwrap_or_else(|| panic!("no fleet-link exit line in\n{err}"));
    // bad header: wrong version, plain MAVLink, garbage, empty; truncated: count too large,
    // cut short; trailing; unknown index.
    let want = format!(
        "dropped: bad header {}, truncated {}, trailing {}, unknown index {}",
        4 * rounds,
        2 * rounds,
        rounds,
        rounds
    );
    assert!(line.contains(&want), "want `{want}` in {line}");
    assert!(
        err.contains("sitl: fleet link: malformed input dropped"),
        "{err}"
    );
}

/// `[plant.sitl] link = "fleet"`: `offboard run` starts `sitl --fleet-link` itself and flies a
/// three-vehicle triangle over it to formation (the same checks as runner_triangle.rs).
#[test]
fn offboard_run_flies_a_scenario_over_the_fleet_link() {
    let Some(bin) = runner_common::sitl() else {
        return;
    };
    let dir = runner_common::temp_dir("fleet-link-run");
    let ports = runner_common::free_ports(3);
    let text = format!(
        "name = \"fleet-link\"\nduration_s = 10.0\nspeedup = 2.0\nlog_hz = 50.0\n[agents]\ncount = 3\n\
         spawn = [[1.0, 0.0, 0.0], [-1.0, 2.0, 0.0], [-1.0, -2.0, 0.0]]\n\
         [graph]\nkind = \"path\"\npinning = [1.0, 0.0, 0.0]\n[plant]\nkind = \"sitl\"\n[plant.sitl]\n\
         link = \"fleet\"\napi_base_port = {}\nbind_base_port = {}\ngcs_bind_base_port = {}\ntakeoff_alt_m = 2.0\n{}\n\
         [[phases]]\nname = \"triangle\"\nstart_s = 0.0\nreference = [1.0, 1.0, -2.5, 0.0, 0.0, 0.0]\n\
         offsets = [[1.5, 0.0, 0.0], [-0.75, 1.3, 0.0], [-0.75, -1.3, 0.0]]\n\
         [checks]\nfinal_max_error_m = 0.1\nmin_separation_m = 0.8\n",
        ports[0],
        ports[1],
        ports[2],
        runner_common::CONTROLLER
    );
    let f = dir.join("fleet-link.toml");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("out");
    let mut p =
        runner_common::start_offboard(&f, &out, &["--sitl".into(), bin.display().to_string()]);
    let status = runner_common::wait_exit(&mut p, Duration::from_secs(90));
    assert_eq!(status.code(), Some(0), "{}", runner_common::logs(&out));
    let s = runner_common::summary(&out);
    assert_eq!(s["completed"], true);
    assert_eq!(s["lost_agents"].as_array().unwrap().len(), 0);
    for ph in s["phases"].as_array().unwrap() {
        let (rms, max) = (
            ph["final_rms_error_m"].as_f64().unwrap(),
            ph["final_max_error_m"].as_f64().unwrap(),
        );
        assert!(
            rms < 0.05 && max < 0.1,
            "phase {}: rms {rms} max {max}",
            ph["name"]
        );
    }
}

/// Signed frames stay signed on the fleet link: with `sitl --require-signing` a signing Fleet
/// arms a vehicle through the envelope (its frames verified per vehicle, as on its own port),
/// while an unsigned arm command for another vehicle, in a well-formed envelope, is refused.
#[test]
fn signed_frames_stay_signed_and_unsigned_commands_are_refused_on_the_fleet_link() {
    let Some(bin) = runner_common::sitl() else {
        return;
    };
    let dir = runner_common::temp_dir("fleet-link-signing");
    let key_file = dir.join("key.hex");
    std::fs::write(&key_file, "5a".repeat(32)).unwrap();
    const N: u16 = 3;
    let base = free_block(N);
    let key = key_file.display().to_string();
    let (sitl, sitl_fl, ours) =
        start_with(&bin, N, base, &["--signing-key", &key, "--require-signing"]);
    let mut cfg = FleetConfig::fleet_link(usize::from(N), ours, sitl_fl);
    cfg.signing = Some(offboard::fleet::FleetSigning {
        key: proto::SigningKey::from_bytes([0x5A; 32]),
        link_id: 0,
        accept_unsigned: false,
    });
    let (rt, fleet) = connect(cfg, Duration::from_secs(20));
    rt.block_on(fleet.arm(0, true)).unwrap();
    // An unsigned COMMAND_LONG arm for vehicle 1, in a valid envelope, from a rogue.
    let mut enc = proto::Encoder::new(250, 191);
    let mut frame = Vec::new();
    enc.encode(
        &proto::Outbound::CommandLong {
            target: fleet.target(1).unwrap(),
            command: 400,
            confirmation: 0,
            params: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        },
        &mut frame,
    );
    let mut p = proto::fleet_link::Packer::new(1400).unwrap();
    let mut d = Vec::new();
    p.push(1, &frame, &mut |_: &[u8]| {}).unwrap();
    p.flush(&mut |x: &[u8]| d = x.to_vec());
    let rogue = UdpSocket::bind("127.0.0.1:0").unwrap();
    for _ in 0..10 {
        rogue.send_to(&d, sitl_fl).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    // Armed state comes with the 1 Hz HEARTBEAT: wait for one sent after the rogue's commands.
    let after = fleet.now_s();
    let v0 = rt
        .block_on(fleet.wait_for(0, "armed", Duration::from_secs(5), |v| v.armed))
        .unwrap();
    let v1 = rt
        .block_on(fleet.wait_for(
            1,
            "a heartbeat after the rogue",
            Duration::from_secs(5),
            |v| v.last_heartbeat.is_some_and(|t| t > after + 0.1),
        ))
        .unwrap();
    assert!(!v1.armed, "the unsigned arm was refused");
    // Everything the fleet took from the vehicles was signed.
    assert!(
        v0.rx_stats.signed_frames > 0 && v0.rx_stats.rejected_signing == 0,
        "{:?}",
        v0.rx_stats
    );
    // The vehicle says what it refused (STATUSTEXT `Sign rej: unsigned N ...`).
    let v1 = rt
        .block_on(
            fleet.wait_for(1, "signing refusal report", Duration::from_secs(5), |v| {
                v.statustext
                    .iter()
                    .any(|t| t.text.starts_with("Sign rej: unsigned"))
            }),
        )
        .unwrap();
    assert!(!v1.armed);
    drop(fleet);
    drop(sitl);
}
