//! Logging reaches stderr at the level asked for (issue 13): `RUST_LOG=debug offboard run` on a
//! one-vehicle SITL scenario prints debug events of both processes (offboard's COMMAND_LONG, the
//! vehicle's handling of it), and `offboard -q run` with the same RUST_LOG prints nothing on
//! stderr at all (the flag wins over the environment and reaches the sitl it starts), while the
//! result table still appears on stdout.

mod runner_common;
use runner_common::*;
use std::process::{Command, Stdio};
use std::time::Duration;

fn scenario(ports: [u16; 4]) -> String {
    format!(
        "name = \"logging\"\nduration_s = 2.0\nspeedup = 4.0\nlog_hz = 20.0\n[agents]\ncount = 1\nspawn = [[0.0, 0.0, 0.0]]\n\
         [graph]\nkind = \"path\"\npinning = [1.0]\n[plant]\nkind = \"sitl\"\n[plant.sitl]\napi_base_port = {}\n\
         bind_base_port = {}\ngcs_bind_base_port = {}\ntakeoff_alt_m = 2.0\n{CONTROLLER}\n\
         [[phases]]\nname = \"hover\"\nstart_s = 0.0\nreference = [0.0, 0.0, -2.0, 0.0, 0.0, 0.0]\noffsets = [[0.0, 0.0, 0.0]]\n",
        ports[0], ports[1], ports[2]
    )
}

/// `offboard [flags] run` with RUST_LOG=debug; returns (exit code, stdout, stderr).
fn run(
    flags: &[&str],
    sitl: &std::path::Path,
    dir: &std::path::Path,
    tag: &str,
) -> (Option<i32>, String, String) {
    let scn = dir.join(format!("{tag}.toml"));
    std::fs::write(&scn, scenario(free_ports(1))).unwrap();
    let child = Command::new(offboard())
        .args(flags)
        .arg("run")
        .arg(&scn)
        .arg("--out")
        .arg(dir.join(tag))
        .arg("--sitl")
        .arg(sitl)
        .env("RUST_LOG", "debug")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start offboard");
    let mut p = Proc(child);
    // Read both pipes on threads so neither fills while we wait with a timeout.
    let take = |r: Option<Box<dyn std::io::Read + Send>>| {
        std::thread::spawn(move || {
            let mut s = String::new();
            if let Some(mut r) = r {
                let _ = r.read_to_string(&mut s);
            }
            s
        })
    };
    let out = take(
        p.0.stdout
            .take()
            .map(|r| Box::new(r) as Box<dyn std::io::Read + Send>),
    );
    let err = take(
        p.0.stderr
            .take()
            .map(|r| Box::new(r) as Box<dyn std::io::Read + Send>),
    );
    let status = wait_exit(&mut p, Duration::from_secs(90));
    (status.code(), out.join().unwrap(), err.join().unwrap())
}

#[test]
fn rust_log_debug_prints_debug_events_and_quiet_prints_nothing() {
    let Some(sitl) = sitl() else { return };
    let dir = temp_dir("logging");

    let (code, out, err) = run(&[], &sitl, &dir, "debug");
    assert_eq!(code, Some(0), "stdout:\n{out}\nstderr:\n{err}");
    let debug: Vec<&str> = err.lines().filter(|l| l.contains(" DEBUG ")).collect();
    assert!(
        debug
            .iter()
            .any(|l| l.contains("offboard: vehicle 1: COMMAND_LONG")),
        "no offboard debug event:\n{err}"
    );
    assert!(
        debug
            .iter()
            .any(|l| l.contains("sitl: vehicle 1 link 0: command")),
        "no sitl debug event:\n{err}"
    );
    assert!(
        err.lines()
            .any(|l| l.contains(" INFO ") && l.contains("sitl: 1 vehicle(s)")),
        "no info line:\n{err}"
    );

    let (code, out, err) = run(&["-q"], &sitl, &dir, "quiet");
    assert_eq!(code, Some(0), "stdout:\n{out}\nstderr:\n{err}");
    assert!(err.is_empty(), "-q left this on stderr:\n{err}");
    assert!(
        out.contains("results in"),
        "the result table is not silenced:\n{out}"
    );
}
