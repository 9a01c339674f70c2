//! The default build (no `sdp` feature, no system library) refuses what needs the SDP in one
//! line naming the feature and the command that builds it, with exit code 2, before flying:
//! `offboard identify --order 3`. (With the feature on this file holds no test: the request is
//! then valid and would fly.)
#![cfg(not(feature = "sdp"))]

use std::process::Command;

#[test]
fn identify_order_3_without_the_sdp_feature_exits_2_naming_the_feature_and_command() {
    // --connect to a port nobody serves: were the refusal missing, the command would wait for a
    // vehicle (and fail later, with another message), not spawn one.
    let out = Command::new(env!("CARGO_BIN_EXE_offboard"))
        .args([
            "identify",
            "--order",
            "3",
            "--connect",
            "udpin:127.0.0.1:9",
            "--out",
            "/nonexistent/model.toml",
        ])
        .output()
        .expect("run offboard");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "one line, got: {err}");
    assert!(lines[0].contains("--order 3"), "{err}");
    assert!(lines[0].contains("feature `sdp`"), "{err}");
    assert!(
        lines[0].contains("`cargo build --release --features offboard/sdp`"),
        "{err}"
    );
    assert!(
        out.stdout.is_empty(),
        "stdout: {}",
        String::from_utf8_lossy(&out.stdout)
    );
}

#[test]
fn identify_order_2_is_not_refused_in_the_default_build() {
    // Same flags with the default order: past the refusal, a bad --ts is what it reports (the
    // boundary of the check above: only order != 2 needs the SDP).
    let out = Command::new(env!("CARGO_BIN_EXE_offboard"))
        .args([
            "identify",
            "--order",
            "2",
            "--ts",
            "0",
            "--connect",
            "udpin:127.0.0.1:9",
        ])
        .output()
        .expect("run offboard");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert!(err.contains("--ts 0") && !err.contains("sdp"), "{err}");
}
