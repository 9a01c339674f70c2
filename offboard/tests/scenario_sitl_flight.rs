//! End to end over MAVLink: `offboard run` starts the `sitl` fleet itself, arms, takes off,
//! enters OFFBOARD, flies a two-vehicle formation with the corrected law (19), lands, disarms,
//! and reports the formation reached (exit 0) with one tlog per vehicle.
//!
//! Needs the `sitl` executable beside `offboard` (built by `cargo test --workspace` or
//! `cargo build -p sitl`); without it the test says so and does nothing.

use std::net::UdpSocket;
use std::path::PathBuf;
use std::process::Command;

fn free_base(n: u16) -> (u16, u16) {
    let start = 30000 + (std::process::id() % 500) as u16 * 20;
    for k in 0..200u16 {
        let api = start.wrapping_add(k * 20) % 20000 + 30000;
        let bind = api + 10;
        let ok = (0..n).all(|i| {
            UdpSocket::bind(("127.0.0.1", api + i)).is_ok()
                && UdpSocket::bind(("127.0.0.1", bind + i)).is_ok()
                && UdpSocket::bind(("127.0.0.1", bind + 5 + i)).is_ok()
        });
        if ok {
            return (api, bind);
        }
    }
    panic!("no free UDP ports");
}

#[test]
fn two_vehicles_fly_a_formation_and_land() {
    let offboard = PathBuf::from(env!("CARGO_BIN_EXE_offboard"));
    let sitl = offboard.with_file_name(format!("sitl{}", std::env::consts::EXE_SUFFIX));
    if !sitl.is_file() {
        eprintln!("skipped: {} not built (cargo build -p sitl)", sitl.display());
        return;
    }
    let (api, bind) = free_base(2);
    // Not the default 18570: tests run in parallel with other SITL tests.
    let gcs_bind = bind + 5;
    let dir = std::env::temp_dir().join(format!("offboard-sitl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scn = format!(
        r#"
name = "two-sitl"
duration_s = 10.0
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
[[phases]]
start_s = 0.0
reference = [2.0, 1.5, -3.0, 0.0, 0.0, 0.0]
offsets = [[0.0, -1.5, 0.0], [0.0, 1.5, 0.0]]
[checks]
final_max_error_m = 0.2
min_separation_m = 1.0
"#
    );
    let f = dir.join("two-sitl.toml");
    std::fs::write(&f, scn).unwrap();
    let out = Command::new(&offboard)
        .arg("run")
        .arg(&f)
        .arg("--out")
        .arg(dir.join("out"))
        .arg("--sitl")
        .arg(&sitl)
        .output()
        .unwrap();
    let (so, se) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert_eq!(out.status.code(), Some(0), "stdout:\n{so}\nstderr:\n{se}");
    assert!(so.contains("checks: passed"), "{so}");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("out/summary.json")).unwrap()).unwrap();
    assert_eq!(s["plant"], "sitl");
    assert!(s["setpoints_sent"].as_u64().unwrap() > 400, "{s}");
    assert!(s["telemetry_received"].as_u64().unwrap() > 400, "{s}");
    assert!(s["phases"][0]["final_max_error_m"].as_f64().unwrap() < 0.2, "{s}");
    for k in 1..=2 {
        assert!(dir.join(format!("out/vehicle-{k}.tlog")).metadata().unwrap().len() > 1000);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
