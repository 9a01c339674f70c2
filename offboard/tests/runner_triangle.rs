//! End to end over MAVLink (issue 4): three SITL vehicles in a triangle through one formation
//! change, flown by `offboard run` (which starts `sitl` itself); each phase must end in
//! formation (final RMS error < 5 cm, max < 10 cm over its last second), all land, exit 0.
//! Then (issue 4, speed-up) a short two-vehicle scenario flown at --speedup 1 and at the
//! largest speed-up supported (MAX_SPEEDUP, see scenarios/README.md) must end with final
//! errors within 1 cm of each other.

mod runner_common;
use runner_common::*;
use std::time::Duration;

/// The largest speed-up `offboard run` supports on a 2-core CI host for a few vehicles
/// (vehicle loop and 50 Hz control loop still at the requested real-time factor).
const MAX_SPEEDUP: f64 = 8.0;

fn scenario(
    name: &str,
    n: usize,
    ports: [u16; 4],
    spawn: &str,
    speedup: f64,
    duration: f64,
    phases: &str,
) -> String {
    let pin: Vec<&str> = (0..n).map(|i| if i == 0 { "1.0" } else { "0.0" }).collect();
    format!(
        "name = \"{name}\"\nduration_s = {duration}\nspeedup = {speedup}\nlog_hz = 50.0\n[agents]\ncount = {n}\nspawn = {spawn}\n\
         [graph]\nkind = \"path\"\npinning = [{}]\n[plant]\nkind = \"sitl\"\n[plant.sitl]\napi_base_port = {}\n\
         bind_base_port = {}\ngcs_bind_base_port = {}\ntakeoff_alt_m = 2.0\n{CONTROLLER}\n{phases}\n[checks]\nfinal_max_error_m = 0.1\nmin_separation_m = 0.8\n",
        pin.join(", "),
        ports[0],
        ports[1],
        ports[2]
    )
}

fn fly(dir: &std::path::Path, tag: &str, text: &str, sitl: &std::path::Path) -> serde_json::Value {
    let f = dir.join(format!("{tag}.toml"));
    std::fs::write(&f, text).unwrap();
    let out = dir.join(tag);
    let mut p = start_offboard(&f, &out, &["--sitl".into(), sitl.display().to_string()]);
    let status = wait_exit(&mut p, Duration::from_secs(90));
    assert_eq!(status.code(), Some(0), "{}", logs(&out));
    summary(&out)
}

#[test]
fn three_vehicles_triangle_through_a_formation_change() {
    let Some(sitl) = sitl() else { return };
    let dir = temp_dir("triangle");
    let ports = free_ports(3);
    let phases = r#"
[[phases]]
name = "triangle"
start_s = 0.0
reference = [1.0, 1.0, -2.5, 0.0, 0.0, 0.0]
offsets = [[1.5, 0.0, 0.0], [-0.75, 1.3, 0.0], [-0.75, -1.3, 0.0]]
[[phases]]
name = "wider"
start_s = 8.0
reference = [2.0, 0.0, -3.0, 0.0, 0.0, 0.0]
offsets = [[2.0, 0.0, 0.0], [-1.0, 1.73, 0.0], [-1.0, -1.73, 0.0]]
"#;
    let text = scenario(
        "triangle",
        3,
        ports,
        "[[1.0, 0.0, 0.0], [-1.0, 2.0, 0.0], [-1.0, -2.0, 0.0]]",
        2.0,
        18.0,
        phases,
    );
    let s = fly(&dir, "triangle", &text, &sitl);
    assert_eq!(s["completed"], true);
    assert_eq!(s["lost_agents"].as_array().unwrap().len(), 0);
    for p in s["phases"].as_array().unwrap() {
        let (rms, max) = (
            p["final_rms_error_m"].as_f64().unwrap(),
            p["final_max_error_m"].as_f64().unwrap(),
        );
        eprintln!(
            "triangle {}: final rms {rms:.4} m, max {max:.4} m, settling {:?} s",
            p["name"], p["settling_time_s"]
        );
        assert!(rms < 0.05 && max < 0.10, "{p}");
    }
    assert!(s["min_separation_m"].as_f64().unwrap() > 0.8, "{s}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn speedup_1_and_max_speedup_give_the_same_final_errors() {
    let Some(sitl) = sitl() else { return };
    let dir = temp_dir("speedup");
    let phases = r#"
[[phases]]
start_s = 0.0
reference = [1.0, 0.5, -2.5, 0.0, 0.0, 0.0]
offsets = [[0.0, -1.0, 0.0], [0.0, 1.0, 0.0]]
"#;
    let mut finals = Vec::new();
    for (tag, k) in [("k1", 1.0), ("kmax", MAX_SPEEDUP)] {
        let ports = free_ports(2);
        let text = scenario(
            tag,
            2,
            ports,
            "[[0.0, -1.5, 0.0], [0.0, 1.5, 0.0]]",
            k,
            10.0,
            phases,
        );
        let s = fly(&dir, tag, &text, &sitl);
        let p = &s["phases"][0];
        let (rms, max) = (
            p["final_rms_error_m"].as_f64().unwrap(),
            p["final_max_error_m"].as_f64().unwrap(),
        );
        eprintln!(
            "speed-up {k}: final rms {rms:.5} m, max {max:.5} m, wall {:.2} s",
            s["wall_time_s"].as_f64().unwrap()
        );
        finals.push((rms, max));
    }
    assert!((finals[0].0 - finals[1].0).abs() < 0.01, "{finals:?}");
    assert!((finals[0].1 - finals[1].1).abs() < 0.01, "{finals:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
