//! End to end over MAVLink: `offboard run` starts the `sitl` fleet itself, arms, takes off,
//! enters OFFBOARD, flies a two-vehicle formation with the corrected law (19), lands, disarms,
//! and reports the formation reached (exit 0) with one tlog per vehicle.
//!
//! Needs the `sitl` executable beside `offboard` (built by `cargo test --workspace` or
//! `cargo build -p sitl`); without it the test says so and skips, and fails in strict mode (TILTSWARM_STRICT or CI set).

mod runner_common;
use runner_common::*;
use std::process::Command;

#[test]
fn two_vehicles_fly_a_formation_and_land() {
    let Some(sitl) = sitl() else { return };
    // Not the default 18570 for the GCS link: tests run in parallel with other SITL tests.
    let [api, bind, gcs_bind, _] = free_ports(2);
    let dir = temp_dir("sitl-flight");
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
    let f = dir.join("two-sitl.toml");
    std::fs::write(&f, scn).unwrap();
    let out = Command::new(offboard())
        .arg("run")
        .arg(&f)
        .arg("--out")
        .arg(dir.join("out"))
        .arg("--sitl")
        .arg(&sitl)
        .output()
        .unwrap();
    let (so, se) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert_eq!(out.status.code(), Some(0), "stdout:\n{so}\nstderr:\n{se}");
    assert!(so.contains("checks: passed"), "{so}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["plant"], "sitl");
    assert!(s["setpoints_sent"].as_u64().unwrap() > 400, "{s}");
    assert!(s["telemetry_received"].as_u64().unwrap() > 400, "{s}");
    assert!(
        s["phases"][0]["final_max_error_m"].as_f64().unwrap() < 0.2,
        "{s}"
    );
    for k in 1..=2 {
        assert!(
            dir.join(format!("out/vehicle-{k}.tlog"))
                .metadata()
                .unwrap()
                .len()
                > 1000
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
