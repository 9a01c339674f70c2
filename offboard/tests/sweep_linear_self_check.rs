//! The method's self-check: `offboard sweep scenarios/paper-linear.toml --bisect beta` flies the
//! paper's linear network over beta, classifies every run from its trajectories and bisects the
//! boundary per phase; for a linear plant it must land within 1 % of the analysis' beta* = 30.43
//! (NI_THEORY §6), in every phase. Also checks the outputs the sweep promises.

use std::path::PathBuf;
use std::process::Command;

#[test]
fn linear_boundary_matches_beta_star_within_one_percent() {
    let out = std::env::temp_dir().join(format!("offboard-sweep-linear-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let scn = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper-linear.toml");
    let run = Command::new(env!("CARGO_BIN_EXE_offboard"))
        .arg("sweep")
        .arg(&scn)
        .args(["--bisect", "beta", "--jobs", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert_eq!(
        run.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    let beta_star = rep["beta_star"].as_f64().unwrap();
    assert!((beta_star - 30.43).abs() < 0.01, "beta* {beta_star}");
    let bounds = rep["boundary"].as_array().unwrap();
    assert_eq!(bounds.len(), 2, "{bounds:?}");
    for b in bounds {
        let m = b["boundary"].as_f64().unwrap_or(f64::NAN);
        let ratio = b["ratio"].as_f64().unwrap_or(f64::NAN);
        assert!(
            (m / 30.43 - 1.0).abs() < 0.01,
            "{}: boundary {m}",
            b["phase"]
        );
        assert!((ratio - m / beta_star).abs() < 1e-12);
        // The measured growth rates change sign closer still to beta*.
        let z = b["growth_zero"].as_f64().unwrap();
        assert!(
            (z / beta_star - 1.0).abs() < 0.002,
            "{}: growth rate zero at {z}",
            b["phase"]
        );
        // The bracket is real: a converged run below it, a non-converged one above it.
        assert!(
            b["last_converged"].as_f64().unwrap() < m
                && m < b["first_non_converged"].as_f64().unwrap()
        );
    }
    assert!(
        stdout.contains("boundary beta") && stdout.contains("ratio"),
        "{stdout}"
    );
    // Runs on both sides, each with its own folder and outputs.
    let runs = rep["runs"].as_array().unwrap();
    let classes: Vec<&str> = runs
        .iter()
        .flat_map(|r| {
            r["phases"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| p["class"].as_str().unwrap())
        })
        .collect();
    assert!(
        classes.contains(&"converged") && classes.contains(&"diverged"),
        "{classes:?}"
    );
    assert!(runs.iter().any(|r| r["bisection"] == true));
    for f in ["sweep.csv", "stability.svg"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * runs.len());
    let svg = std::fs::read_to_string(out.join("stability.svg")).unwrap();
    assert!(
        svg.contains("beta* = 30.43") && svg.contains("phase 2, boundary"),
        "stability.svg lacks its labels"
    );
    for f in [
        "run.json",
        "summary.json",
        "telemetry.csv",
        "trajectories.svg",
        "errors.svg",
    ] {
        assert!(out.join("run-0000").join(f).is_file(), "run-0000/{f}");
    }
    let _ = std::fs::remove_dir_all(&out);
}
