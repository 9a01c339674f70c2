//! Lossy links end to end (issue 7): three SITL vehicles with the case study's controller,
//! flown by `offboard run` through a formation change with 20 % packet loss and 20 ms +- 10 ms
//! latency on every link (plant.sitl.link_*); each phase must still end in formation (final
//! RMS error < 0.15 m) with no vehicle dropped. A second check: the scenario fields reach sitl
//! (a file with link_loss_pct out of range is refused with its field named).

mod runner_common;
use runner_common::*;
use std::time::Duration;

fn scenario(ports: [u16; 4], sitl_extra: &str) -> String {
    format!(
        "name = \"lossy\"\nduration_s = 16.0\nspeedup = 2.0\nlog_hz = 50.0\n[agents]\ncount = 3\n\
         spawn = [[1.0, 0.0, 0.0], [-1.0, 2.0, 0.0], [-1.0, -2.0, 0.0]]\n\
         [graph]\nkind = \"path\"\npinning = [1.0, 0.0, 0.0]\n[plant]\nkind = \"sitl\"\n[plant.sitl]\n\
         api_base_port = {}\nbind_base_port = {}\ngcs_bind_base_port = {}\ntakeoff_alt_m = 2.0\n{sitl_extra}\n{CONTROLLER}\n\
         [[phases]]\nname = \"triangle\"\nstart_s = 0.0\nreference = [1.0, 1.0, -2.5, 0.0, 0.0, 0.0]\n\
         offsets = [[1.5, 0.0, 0.0], [-0.75, 1.3, 0.0], [-0.75, -1.3, 0.0]]\n\
         [[phases]]\nname = \"wider\"\nstart_s = 8.0\nreference = [2.0, 0.0, -3.0, 0.0, 0.0, 0.0]\n\
         offsets = [[2.0, 0.0, 0.0], [-1.0, 1.73, 0.0], [-1.0, -1.73, 0.0]]\n\
         [faults]\nstale_after_s = 0.5\ndrop_after_s = 3.0\n[checks]\nmin_separation_m = 0.8\n",
        ports[0], ports[1], ports[2]
    )
}

#[test]
fn twenty_percent_loss_and_latency_still_reach_each_formation() {
    let Some(sitl) = sitl() else { return };
    let dir = temp_dir("lossy");
    let ports = free_ports(3);
    let text = scenario(
        ports,
        "link_loss_pct = 20.0\nlink_latency_ms = 20.0\nlink_jitter_ms = 10.0\nlink_fault_seed = 7",
    );
    let f = dir.join("lossy.toml");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("lossy");
    let mut p = start_offboard(&f, &out, &["--sitl".into(), sitl.display().to_string()]);
    let status = wait_exit(&mut p, Duration::from_secs(90));
    // Exit 1 is allowed: the run's own checks (2 % settling band, 0.1 m max) are stricter than
    // issue 7 asks of a lossy link; the formation criteria are checked below.
    assert!(matches!(status.code(), Some(0 | 1)), "{}", logs(&out));
    let s = summary(&out);
    assert_eq!(s["completed"], true, "{s}");
    assert_eq!(s["lost_agents"].as_array().unwrap().len(), 0, "{s}");
    for ph in s["phases"].as_array().unwrap() {
        let (rms, max) = (
            ph["final_rms_error_m"].as_f64().unwrap(),
            ph["final_max_error_m"].as_f64().unwrap(),
        );
        eprintln!("lossy {}: final rms {rms:.4} m, max {max:.4} m", ph["name"]);
        assert!(rms < 0.15, "{ph}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn link_loss_out_of_range_is_refused_with_its_field() {
    let dir = temp_dir("lossy-bad");
    let f = dir.join("bad.toml");
    std::fs::write(
        &f,
        scenario([30000, 30010, 30020, 30030], "link_loss_pct = 120.0"),
    )
    .unwrap();
    let out = std::process::Command::new(offboard())
        .arg("run")
        .arg(&f)
        .arg("--out")
        .arg(dir.join("o"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("plant.sitl.link_loss_pct") && err.contains("120"),
        "{err}"
    );
    // A valid file, a bad override: refused before any vehicle starts.
    std::fs::write(&f, scenario([30000, 30010, 30020, 30030], "")).unwrap();
    let out = std::process::Command::new(offboard())
        .arg("run")
        .arg(&f)
        .args(["--link-loss", "150"])
        .arg("--out")
        .arg(dir.join("o"))
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("--link-loss 150"));
    let _ = std::fs::remove_dir_all(&dir);
}
