//! Rogue telemetry (issue 17): the paper case study (scenarios/paper-case-study.toml, only its
//! ports moved to free ones) flown by `offboard run` against its own `sitl` fleet while a rogue
//! socket sends LOCAL_POSITION_NED and ATTITUDE frames full of NaN, inf and 1e30, spoofing
//! every vehicle's sysid, to offboard's API ports: from before takeoff until the run ends (at
//! least 10 s). offboard exits 0, every phase meets the scenario's checks, and summary.json
//! counts the dropped frames per agent and reason.

mod runner_common;
use proto::types::{AttitudeEuler, LocalPosition};
use proto::{Encoder, Outbound};
use runner_common::*;
use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

const AGENTS: usize = 6;

/// The two flights of this file take turns (6 + 2 vehicles and two offboard processes at once
/// could starve a setpoint stream on a 2-core host: a real failure, but not the one tested).
static FLIGHTS: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// One datagram per agent: position and attitude frames with NaN, inf and 1e30 (f32 holds it).
fn rogue_datagrams(encoders: &mut [Encoder], k: u32) -> Vec<Vec<u8>> {
    let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e30, -1e30];
    encoders
        .iter_mut()
        .map(|e| {
            let mut out = Vec::new();
            for (j, &b) in bad.iter().enumerate() {
                let mut p = [1.0, 2.0, -2.5];
                p[j % 3] = b;
                let lp = LocalPosition {
                    time_boot_ms: k * 10,
                    p_n: p,
                    v_n: [0.0, b, 0.0],
                };
                e.encode(&Outbound::LocalPositionNed(lp), &mut out);
                let att = AttitudeEuler {
                    time_boot_ms: k * 10,
                    euler: [b, 0.0, b],
                    w_b: [0.0, 0.0, b],
                };
                e.encode(&Outbound::Attitude(att), &mut out);
            }
            out
        })
        .collect()
}

#[test]
fn case_study_flies_through_nan_inf_and_huge_telemetry_spoofing_every_sysid() {
    let Some(sitl) = sitl() else { return };
    let _turn = FLIGHTS.lock().unwrap_or_else(|e| e.into_inner());
    let ports = free_ports(AGENTS as u16);
    let dir = temp_dir("rogue-telemetry");
    let scn = dir.join("case-study.toml");
    std::fs::write(&scn, case_study_on(ports)).unwrap();
    let out = dir.join("out");
    let mut off = start_offboard(&scn, &out, &["--sitl".into(), sitl.display().to_string()]);

    // Offboard's API ports are taken once its fleet is up: the rogue starts then.
    wait_until(
        "offboard's API ports bound",
        Duration::from_secs(30),
        || (0..AGENTS as u16).all(|i| UdpSocket::bind(("127.0.0.1", ports[0] + i)).is_err()),
    );
    let stop = Arc::new(AtomicBool::new(false));
    let rogue = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
            let mut encoders: Vec<Encoder> =
                (0..AGENTS).map(|i| Encoder::new(i as u8 + 1, 1)).collect();
            let (t0, mut k, mut sent) = (Instant::now(), 0u32, 0u64);
            while !stop.load(Ordering::Relaxed) {
                for (i, d) in rogue_datagrams(&mut encoders, k).iter().enumerate() {
                    let _ = sock.send_to(d, ("127.0.0.1", ports[0] + i as u16));
                    sent += 10;
                }
                k += 1;
                std::thread::sleep(Duration::from_millis(10));
            }
            (sent, t0.elapsed())
        })
    };
    let status = wait_exit(&mut off, Duration::from_secs(240));
    stop.store(true, Ordering::Relaxed);
    let (sent, rogue_for) = rogue.join().unwrap();
    eprintln!("rogue: {sent} frames over {:.1} s", rogue_for.as_secs_f64());
    assert!(
        rogue_for >= Duration::from_secs(10),
        "the rogue ran {rogue_for:?} only"
    );
    assert_eq!(status.code(), Some(0), "{}", logs(&out));
    let s = summary(&out);
    assert_eq!(s["checks_passed"], true, "{s}");
    assert!(s["lost_agents"].as_array().unwrap().is_empty(), "{s}");
    for p in s["phases"].as_array().unwrap() {
        let e = p["final_max_error_m"].as_f64().unwrap();
        assert!(e <= 0.1, "{}: {e}", p["name"]);
    }
    let by_agent: Vec<u64> = s["telemetry_dropped_by_agent"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    eprintln!(
        "telemetry dropped per agent: {by_agent:?}, by reason {}",
        s["telemetry_dropped_by_reason"]
    );
    assert_eq!(by_agent.len(), AGENTS);
    // Each agent got 10 rogue frames per 10 ms for the whole run: thousands each.
    assert!(by_agent.iter().all(|&n| n > 1000), "{by_agent:?}");
    let r = &s["telemetry_dropped_by_reason"];
    assert!(
        r["non_finite"].as_u64().unwrap() > 0 && r["beyond_fence"].as_u64().unwrap() > 0,
        "{r}"
    );
    assert_eq!(
        s["telemetry_dropped"].as_u64().unwrap(),
        by_agent.iter().sum::<u64>()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The rogue's frames are plausible here (a position 0.5 m off, finite, inside the fence): only
/// signing can tell them from the vehicle's. With `plant.sitl.signing_key` the runner starts
/// `sitl --require-signing` with the key, signs its own frames and drops every unsigned one.
#[test]
fn with_a_signing_key_plausible_unsigned_telemetry_is_dropped() {
    let Some(sitl) = sitl() else { return };
    let _turn = FLIGHTS.lock().unwrap_or_else(|e| e.into_inner());
    let [api, bind, gcs_bind, _] = free_ports(2);
    let dir = temp_dir("rogue-signed");
    std::fs::write(
        dir.join("key.hex"),
        "9f3b7c21e4a05d88c6f1027b3e9a4d5c0b8e7f6a1d2c3b4a59687766554433a1\n",
    )
    .unwrap();
    let scn = format!(
        r#"
name = "two-signed"
duration_s = 12.0
log_hz = 20.0
[agents]
count = 2
spawn = [[0.0, 0.0, 0.0], [0.0, 3.0, 0.0]]
[graph]
kind = "path"
pinning = [1.0, 0.0]
[plant]
kind = "sitl"
[plant.sitl]
api_base_port = {api}
bind_base_port = {bind}
gcs_bind_base_port = {gcs_bind}
takeoff_alt_m = 2.0
signing_key = "key.hex"
{CONTROLLER}
[[phases]]
start_s = 0.0
reference = [2.0, 1.5, -3.0, 0.0, 0.0, 0.0]
offsets = [[0.0, -1.5, 0.0], [0.0, 1.5, 0.0]]
[checks]
final_max_error_m = 0.2
min_separation_m = 1.0
"#
    );
    let f = dir.join("two-signed.toml");
    std::fs::write(&f, scn).unwrap();
    let out = dir.join("out");
    let mut off = start_offboard(&f, &out, &["--sitl".into(), sitl.display().to_string()]);
    wait_until(
        "offboard's API ports bound",
        Duration::from_secs(30),
        || (0..2u16).all(|i| UdpSocket::bind(("127.0.0.1", api + i)).is_err()),
    );
    let stop = Arc::new(AtomicBool::new(false));
    let rogue = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
            let mut enc: Vec<Encoder> = (0..2).map(|i| Encoder::new(i as u8 + 1, 1)).collect();
            let (t0, mut k) = (Instant::now(), 0u32);
            while !stop.load(Ordering::Relaxed) {
                for (i, e) in enc.iter_mut().enumerate() {
                    let mut d = Vec::new();
                    let lp = LocalPosition {
                        time_boot_ms: k * 10,
                        p_n: [2.5, 1.5 * (2.0 * i as f64 - 1.0), -3.0],
                        v_n: [0.0; 3],
                    };
                    e.encode(&Outbound::LocalPositionNed(lp), &mut d);
                    let _ = sock.send_to(&d, ("127.0.0.1", api + i as u16));
                }
                k += 1;
                std::thread::sleep(Duration::from_millis(10));
            }
            t0.elapsed()
        })
    };
    let status = wait_exit(&mut off, Duration::from_secs(180));
    stop.store(true, Ordering::Relaxed);
    let rogue_for = rogue.join().unwrap();
    assert!(
        rogue_for >= Duration::from_secs(10),
        "the rogue ran {rogue_for:?} only"
    );
    assert_eq!(status.code(), Some(0), "{}", logs(&out));
    let s = summary(&out);
    assert_eq!(s["checks_passed"], true, "{s}");
    let signing = s["telemetry_dropped_by_reason"]["signing"]
        .as_u64()
        .unwrap();
    eprintln!(
        "unsigned frames dropped: {signing} over {:.1} s",
        rogue_for.as_secs_f64()
    );
    assert!(signing > 1000, "{s}");
    let _ = std::fs::remove_dir_all(&dir);
}
