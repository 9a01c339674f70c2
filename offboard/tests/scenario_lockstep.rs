//! `lockstep = true` / `offboard run --lockstep` input checks (docs/lockstep.md): the grant
//! travels in whole ms, so a control rate whose period is not a whole number of ms is refused
//! (exit 2, naming the file, controller.rate_hz and its value), at the boundary 1000 Hz is
//! accepted and 1000.5 Hz is not; the per-agent deployment refuses lockstep (one clock master
//! per fleet). No vehicle is started: every case fails before.

use offboard::scenario::lockstep_period_ms;
use std::path::{Path, PathBuf};
use std::process::Command;

fn offboard() -> Command {
    Command::new(env!("CARGO_BIN_EXE_offboard"))
}

fn case_study(dir: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let text = std::fs::read_to_string(root.join("paper-case-study.toml")).unwrap();
    let model = root.join("models/sitl-identified.toml");
    let text = text.replace(
        "model = \"models/sitl-identified.toml\"",
        &format!("model = {:?}", model.display().to_string()),
    );
    let f = dir.join("case.toml");
    std::fs::write(&f, edit(text)).unwrap();
    f
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "offboard-lockstep-cli-{}-{name}",
        std::process::id()
    ));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn period_must_be_whole_ms() {
    assert_eq!(lockstep_period_ms(50.0), Ok(20));
    assert_eq!(lockstep_period_ms(1000.0), Ok(1));
    assert_eq!(lockstep_period_ms(0.5), Ok(2000));
    for bad in [30.0, 1000.5, 2000.0, 0.0, f64::NAN] {
        assert!(lockstep_period_ms(bad).is_err(), "{bad} Hz accepted");
    }
}

#[test]
fn scenario_field_parses_and_a_bad_rate_is_refused_naming_the_field() {
    let d = tmp("field");
    let ok = case_study(&d, |t| {
        t.replace("speedup = 2.0", "speedup = 2.0\nlockstep = true")
    });
    assert!(offboard::scenario::load(&ok).unwrap().lockstep);
    let plain = case_study(&d, |t| t);
    assert!(!offboard::scenario::load(&plain).unwrap().lockstep);

    let bad = case_study(&d, |t| {
        t.replace("speedup = 2.0", "speedup = 2.0\nlockstep = true")
            .replace("rate_hz = 50.0", "rate_hz = 30.0")
    });
    let out = offboard()
        .arg("run")
        .arg(&bad)
        .arg("--out")
        .arg(d.join("o"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("case.toml") && err.contains("controller.rate_hz") && err.contains("30"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn flag_with_a_bad_rate_exits_2_and_per_agent_refuses_lockstep() {
    let d = tmp("flag");
    let f = case_study(&d, |t| t.replace("rate_hz = 50.0", "rate_hz = 30.0"));
    let out = offboard()
        .arg("run")
        .arg(&f)
        .arg("--lockstep")
        .arg("--out")
        .arg(d.join("o"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--lockstep") && err.contains("controller.rate_hz = 30"),
        "{err}"
    );

    // clap refuses the combination of flags; the scenario field is refused by the agent path.
    let out = offboard()
        .arg("run")
        .arg(&f)
        .args(["--lockstep", "--agent", "1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let g = case_study(&d, |t| {
        t.replace("speedup = 2.0", "speedup = 2.0\nlockstep = true")
    });
    let out = offboard()
        .arg("run")
        .arg(&g)
        .args(["--agent", "1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("lockstep") && err.contains("one clock master"),
        "{err}"
    );
}
