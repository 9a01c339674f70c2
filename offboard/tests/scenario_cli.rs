//! The `offboard` binary's exit codes and messages: 2 and a file/field/value message for bad
//! input (no panic, no backtrace), 2 and "not implemented yet" for the placeholder
//! `identify`, 2 and a hint for a missing `sitl` executable, 0 for a passing linear run with
//! its output files.

use std::path::PathBuf;
use std::process::Command;

fn offboard() -> Command {
    Command::new(env!("CARGO_BIN_EXE_offboard"))
}

fn scenarios() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("offboard-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn bad_scenario_exits_2_naming_file_field_value() {
    let d = tmp("bad");
    let src = std::fs::read_to_string(scenarios().join("paper-linear.toml"))
        .unwrap()
        .replace("beta = 1.0", "beta = -3.0");
    let f = d.join("bad.toml");
    std::fs::write(&f, src).unwrap();
    let out = offboard()
        .arg("run")
        .arg(&f)
        .arg("--out")
        .arg(d.join("o"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("controller.beta") && err.contains("-3"),
        "{err}"
    );
    assert!(
        !err.contains("panicked") && !err.contains("backtrace"),
        "{err}"
    );
}

#[test]
fn missing_file_exits_2() {
    let out = offboard()
        .args(["analyze", "/nonexistent/x.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/x.toml"));
}

#[test]
fn placeholders_do_not_pretend() {
    // `identify` has landed: without a `sitl` executable it exits 2 and says what to do.
    let out = offboard()
        .args(["identify", "--sitl", "/nonexistent/sitl"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cargo build --release -p sitl"));
    // A SITL scenario without a `sitl` executable: exit 2 and say what to do.
    let out = offboard()
        .arg("run")
        .arg(scenarios().join("paper-case-study.toml"))
        .arg("--sitl")
        .arg("/nonexistent/sitl")
        .arg("--out")
        .arg(tmp("sitl"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("/nonexistent/sitl") && err.contains("cargo build --release -p sitl"),
        "{err}"
    );
}

#[test]
fn linear_run_writes_its_outputs() {
    let d = tmp("run");
    let out = offboard()
        .arg("run")
        .arg(scenarios().join("weighted-heterogeneous.toml"))
        .arg("--out")
        .arg(&d)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("checks: passed"), "{table}");
    for f in [
        "summary.json",
        "telemetry.csv",
        "trajectories.svg",
        "errors.svg",
    ] {
        assert!(d.join(f).is_file(), "{f} missing");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
    for key in [
        "scenario",
        "plant",
        "agents",
        "beta",
        "beta_star",
        "phases",
        "min_separation_m",
        "setpoints_sent",
        "telemetry_received",
        "sim_time_s",
        "wall_time_s",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}");
    }
    let p = &summary["phases"][0];
    for key in [
        "start_s",
        "end_s",
        "settling_time_s",
        "final_rms_error_m",
        "final_max_error_m",
        "steady_state_error_m",
    ] {
        assert!(p.get(key).is_some(), "phase lacks {key}");
    }
    let csv = std::fs::read_to_string(d.join("telemetry.csv")).unwrap();
    assert!(csv.starts_with("t,agent,x,y,z,phi,theta,psi,x_d,y_d,z_d,phi_d,theta_d,psi_d,error"));
    let _ = std::fs::remove_dir_all(&d);
}
