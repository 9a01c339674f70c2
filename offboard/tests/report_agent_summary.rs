//! An agent process's `summary.json` (per-agent deployment) from a hand-made trace, against the
//! file written out by hand: every key of the agent case, errors from 3-4-5 triangles, a phase
//! after the agent was dropped as `null` errors and a failed check, the lost agent and the graph
//! event 1-based, and the file as `offboard run --agent k` writes it (pretty JSON, one newline).

use offboard::runner::agent::{agent_summary, write_agent_outputs, AgentRun, NeighbourReport};
use offboard::runner::{EventKind, GraphEvent, LostAgent, Sample, Trace, CHANNELS};
use offboard::scenario::parse;
use serde_json::json;
use std::path::Path;

const PAPER: &str = include_str!("../../scenarios/paper-linear.toml");

/// paper-linear.toml's model and controller on a 3-agent path, two phases of 2 s.
fn scenario() -> offboard::scenario::Scenario {
    let mut src = PAPER.replace("duration_s = 20.0", "duration_s = 4.0");
    let start = src.find("[agents]").unwrap();
    let end = src[start..].find("[plant]").unwrap() + start;
    src.replace_range(
        start..end,
        "[agents]\ncount = 3\n[graph]\nkind = \"path\"\npinning = [1.0, 0.0, 0.0]\n\n",
    );
    let cut = src.find("[[phases]]").unwrap();
    src.truncate(cut);
    for (t, x) in [(0.0, 1.0), (2.0, 2.0)] {
        src.push_str(&format!(
            "[[phases]]\nstart_s = {t}\nreference = [{x}, 2.0, -2.0, 0.0, 0.0, 0.0]\noffsets = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]\n"
        ));
    }
    parse(&src, Path::new("agent-summary.toml")).unwrap()
}

/// A sample where agent 1 (0-based) is `err` away from its target r + h_1 of `phase`.
fn sample(t: f64, phase: usize, err: [f64; 3], alive1: bool) -> Sample {
    let target = [[1.0, 3.0, -2.0], [2.0, 3.0, -2.0]][phase];
    let mut y = vec![[0.0; CHANNELS]; 3];
    for c in 0..3 {
        y[1][c] = target[c] + err[c];
    }
    Sample {
        t,
        phase,
        u: y.clone(),
        y,
        alive: vec![true, alive1, true],
        truth: None,
    }
}

#[test]
fn agent_summary_json_has_the_agent_keys_and_hand_computed_values() {
    let scn = scenario();
    let samples = vec![
        sample(0.5, 0, [9.0, 0.0, 0.0], true), // before the phase's last second: not counted
        sample(1.5, 0, [3.0, 4.0, 0.0], true), // |e| = 5
        sample(1.9, 0, [0.0, 0.0, 1.0], true), // |e| = 1, the phase's last sample
        sample(3.5, 1, [0.0, 0.0, 0.0], false), // agent 1 dropped: no error in phase 2
    ];
    let mut trace = Trace::new("sitl", samples, 0, 0, 4.0);
    trace.lost.push(LostAgent {
        agent: 1,
        t_lost_s: 2.5,
        t_dropped_s: 3.0,
        reason: "silent".into(),
    });
    trace.events.push(GraphEvent {
        t_s: 3.0,
        kind: EventKind::Dropped,
        agents: vec![1],
        detail: "agent 2 dropped".into(),
    });
    let run = AgentRun {
        agent: 1,
        trace,
        neighbours: vec![
            NeighbourReport {
                agent: 0,
                sysid: 1,
                heard: true,
                telemetry_received: 40,
            },
            NeighbourReport {
                agent: 2,
                sysid: 3,
                heard: false,
                telemetry_received: 0,
            },
        ],
        setpoints_sent: 7,
        telemetry_received: 11,
        datagrams_forwarded: 13,
        vehicle: "udpin:127.0.0.1:45041".into(),
        listen: "udpin:127.0.0.1:15541".into(),
        forward: vec!["127.0.0.1:15540".into(), "127.0.0.1:15542".into()],
        start_epoch_unix_s: 1000.25,
        joined_at_s: 0.0,
    };
    let s = agent_summary(&scn, &run, 12.5);
    let limit = scn.checks.final_max_error_m;
    let (p1, p2) = (scn.phases[0].name.clone(), scn.phases[1].name.clone());
    let expected = json!({
        "scenario": scn.name,
        "plant": "sitl",
        "deployment": "per-agent",
        "agent": 2,
        "sysid": 2,
        "agents": 3,
        "beta": scn.controller.beta,
        "vehicle": "udpin:127.0.0.1:45041",
        "listen": "udpin:127.0.0.1:15541",
        "forward": ["127.0.0.1:15540", "127.0.0.1:15542"],
        "start_epoch_unix_s": 1000.25,
        "joined_at_s": 0.0,
        "phases": [
            {
                "name": p1, "start_s": 0.0, "end_s": 2.0,
                "final_rms_error_m": 13f64.sqrt(), "final_max_error_m": 5.0,
                "end_error_m": 1.0, "skipped": false,
            },
            {
                "name": p2, "start_s": 2.0, "end_s": 4.0,
                "final_rms_error_m": null, "final_max_error_m": null,
                "end_error_m": null, "skipped": false,
            },
        ],
        "neighbours": [
            {"agent": 1, "sysid": 1, "heard": true, "telemetry_received": 40},
            {"agent": 3, "sysid": 3, "heard": false, "telemetry_received": 0},
        ],
        "setpoints_sent": 7,
        "telemetry_received": 11,
        "datagrams_forwarded": 13,
        "completed": true,
        "failure": null,
        "lost_agents": [
            {"agent": 2, "t_lost_s": 2.5, "t_dropped_s": 3.0, "reason": "silent"},
        ],
        "graph_events": [
            {"t_s": 3.0, "kind": "dropped", "agents": [2], "detail": "agent 2 dropped"},
        ],
        "sim_time_s": 4.0,
        "wall_time_s": 12.5,
        "checks_passed": false,
        "check_failures": [
            "agent 2 lost: silent",
            format!("{p1}: final max error 5.0000 m > checks.final_max_error_m = {limit} m"),
            format!("{p2}: final max error NaN m > checks.final_max_error_m = {limit} m"),
        ],
    });
    assert!(limit < 5.0, "the check must fail on phase 1: limit {limit}");
    assert_eq!(serde_json::to_value(&s).unwrap(), expected);
    assert!(!s.checks_passed);

    // The file: the same value, pretty-printed, with one trailing newline.
    let dir = std::env::temp_dir().join(format!("offboard-agent-summary-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    write_agent_outputs(&scn, &run, &s, &dir).unwrap();
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    assert!(text.ends_with("}\n") && !text.ends_with("\n\n"), "{text:?}");
    assert!(
        text.contains("\n  \"agent\": 2,\n"),
        "pretty-printed: {text}"
    );
    let read: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(read, expected);
    let csv = std::fs::read_to_string(dir.join("telemetry.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + 4,
        "header and agent 2's four rows: {csv}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
