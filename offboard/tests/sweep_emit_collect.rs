//! `offboard sweep --emit-commands` run through `xargs -P 2`, then `--collect`, gives the same
//! classification (and boundary) as the built-in runner on the same small grid; and the
//! sweep's bad input exits 2 with a message naming the parameter.

use std::path::PathBuf;
use std::process::{Command, Stdio};

fn offboard() -> Command {
    Command::new(env!("CARGO_BIN_EXE_offboard"))
}

fn scenario() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper-linear.toml")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("offboard-sweep-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// (index, params, per-phase class) of every run.
fn classes(dir: &std::path::Path) -> (Vec<(u64, String, Vec<String>)>, serde_json::Value) {
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sweep.json")).unwrap()).unwrap();
    let runs = rep["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["index"].as_u64().unwrap(),
                r["params"].to_string(),
                r["phases"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|p| p["class"].as_str().unwrap().to_string())
                    .collect(),
            )
        })
        .collect();
    (runs, rep["boundary"].clone())
}

#[test]
fn emitted_commands_through_xargs_then_collect_match_the_built_in_runner() {
    // A short hold keeps this small; both paths use the same settings.
    let grid = ["--param", "beta=20,28,40", "--hold-s", "2000"];
    let built = tmp("built");
    let st = offboard()
        .arg("sweep")
        .arg(scenario())
        .args(grid)
        .args(["--jobs", "2", "--out"])
        .arg(&built)
        .output()
        .unwrap();
    assert_eq!(
        st.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );

    let farmed = tmp("farmed");
    let emitted = offboard()
        .arg("sweep")
        .arg(scenario())
        .args(grid)
        .arg("--emit-commands")
        .arg("--out")
        .arg(&farmed)
        .output()
        .unwrap();
    assert_eq!(emitted.status.code(), Some(0));
    let lines = String::from_utf8(emitted.stdout).unwrap();
    assert_eq!(lines.lines().count(), 3, "{lines}");
    assert!(
        lines
            .lines()
            .all(|l| l.contains("--run-one") && l.contains("--port-base") && l.contains("run-000")),
        "{lines}"
    );
    assert!(!farmed.exists(), "--emit-commands must not run anything");
    // One line per job, each a shell command: what GNU parallel or a job array does.
    let mut xargs = Command::new("xargs")
        .args(["-d", "\n", "-P", "2", "-n", "1", "sh", "-c"])
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    std::io::Write::write_all(xargs.stdin.as_mut().unwrap(), lines.as_bytes()).unwrap();
    drop(xargs.stdin.take());
    assert!(xargs.wait().unwrap().success());
    let col = offboard()
        .arg("sweep")
        .arg("--collect")
        .arg(&farmed)
        .output()
        .unwrap();
    assert_eq!(
        col.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&col.stderr)
    );

    let (a, ba) = classes(&built);
    let (b, bb) = classes(&farmed);
    assert_eq!(a, b);
    assert_eq!(ba, bb);
    // The grid spans the boundary, so the comparison is not between two identical verdicts.
    let flat: Vec<&String> = a.iter().flat_map(|r| &r.2).collect();
    assert!(
        flat.iter().any(|c| *c == "converged") && flat.iter().any(|c| *c == "diverged"),
        "{flat:?}"
    );
    for f in ["sweep.csv", "stability.svg"] {
        assert!(farmed.join(f).is_file());
    }
    let _ = std::fs::remove_dir_all(&built);
    let _ = std::fs::remove_dir_all(&farmed);
}

#[test]
fn emitted_commands_cover_every_repeat_each_with_its_own_ports_and_folder() {
    let out = tmp("emit");
    let o = offboard()
        .arg("sweep")
        .arg(scenario())
        .args([
            "--param",
            "beta=1,2",
            "--param",
            "gain=0.5:1.5:3",
            "--repeats",
            "2",
            "--port-base",
            "30000",
            "--emit-commands",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let text = String::from_utf8(o.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 2 * 3 * 2, "{text}");
    let arg_after = |l: &str, flag: &str| {
        l.split_whitespace()
            .skip_while(|w| *w != flag)
            .nth(1)
            .unwrap()
            .to_string()
    };
    let mut ports: Vec<String> = lines.iter().map(|l| arg_after(l, "--port-base")).collect();
    let mut dirs: Vec<String> = lines.iter().map(|l| arg_after(l, "--out")).collect();
    ports.dedup();
    dirs.dedup();
    assert_eq!((ports.len(), dirs.len()), (12, 12));
    assert_eq!(arg_after(lines[1], "--repeat"), "1");
    assert!(
        lines[2].contains("--param beta=1.0 --param gain=1.0"),
        "{}",
        lines[2]
    );
}

#[test]
fn bad_sweep_input_exits_2_naming_the_problem() {
    let out = tmp("bad");
    for (args, needle) in [
        (vec!["--param", "mass=1.1"], "plant.kind = \"sitl\""),
        (vec!["--param", "mass=20"], "a scale in 0.1..10"),
        (vec!["--param", "profile=vision"], "plant.kind = \"sitl\""),
        (vec!["--param", "profile=fast"], "not a sensor profile"),
        (vec!["--param", "latency=5"], "plant.kind = \"sitl\""),
        (vec!["--param", "beta=1:2"], "LO:HI:N"),
        (vec!["--param", "beta=0,1"], "must be a finite number > 0"),
        (vec!["--bisect", "gain"], "only beta"),
        (
            vec!["--bisect", "beta", "--param", "gain=1,2"],
            "one value each",
        ),
        (vec![], "nothing to sweep"),
        (
            vec!["--param", "beta=1,2", "--run-one"],
            "--run-one flies one point",
        ),
    ] {
        let o = offboard()
            .arg("sweep")
            .arg(scenario())
            .args(&args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let o = offboard()
        .args(["sweep", "--collect"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(!out.join("sweep.json").exists());
}
