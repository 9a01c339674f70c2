//! The report's checks fail when there is nothing to check: a run in which every agent is lost
//! reports NaN (`null` in summary.json) final errors and fails its checks for that reason, and
//! a NaN error in the last second is not skipped by the max (it fails the check too).

use offboard::linear::LinearPlant;
use offboard::report;
use offboard::runner::{run_with_plant, AgentHealth, Plant, PlantError, Sample, Trace, CHANNELS};
use offboard::scenario::parse;
use std::path::Path;

const PAPER: &str = include_str!("../../scenarios/paper-linear.toml");

/// paper-linear.toml's model and controller on a 3-agent path, sampled, two phases of 2 s.
fn scenario() -> offboard::scenario::Scenario {
    let mut src = PAPER
        .replace("simulation = \"exact\"", "simulation = \"sampled\"")
        .replace("duration_s = 20.0", "duration_s = 4.0");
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
    parse(&src, Path::new("all-lost.toml")).unwrap()
}

/// The linear plant, with every agent reporting a failure from `fail_at` on.
struct AllFail {
    inner: LinearPlant,
    fail_at: f64,
    t: f64,
}

impl Plant for AllFail {
    fn agents(&self) -> usize {
        self.inner.agents()
    }
    fn observe(&mut self, t: f64, y: &mut [[f64; CHANNELS]]) -> Result<(), PlantError> {
        self.t = t;
        self.inner.observe(t, y)
    }
    fn apply(&mut self, t: f64, u: &[[f64; CHANNELS]]) -> Result<(), PlantError> {
        self.inner.apply(t, u)
    }
    fn health(&self, _i: usize) -> AgentHealth {
        if self.t >= self.fail_at {
            AgentHealth {
                age_s: 0.0,
                failure: Some("left OFFBOARD".into()),
            }
        } else {
            AgentHealth::FRESH
        }
    }
}

#[test]
fn every_agent_lost_reports_null_errors_and_fails_for_that_reason() {
    let scn = scenario();
    let m = scn.plant.model.as_ref().unwrap();
    let inner = LinearPlant::new(m, &scn.spawn, 1.0 / scn.controller.rate_hz).unwrap();
    let mut p = AllFail {
        inner,
        fail_at: 1.0,
        t: 0.0,
    };
    let trace = run_with_plant(&scn, &mut p, "sampled", 0.0, &mut |_, _| {});
    assert_eq!(trace.lost.len(), 3, "{:?}", trace.lost);
    assert!(trace.samples.last().unwrap().alive.iter().all(|a| !a));
    let s = report::summarise(&scn, &trace, None, 0.0);
    assert!(!s.checks_passed);
    for ph in &s.phases {
        assert!(
            ph.final_max_error_m.is_nan(),
            "{}: {}",
            ph.name,
            ph.final_max_error_m
        );
        assert!(ph.final_rms_error_m.is_nan());
        assert!(ph.end_error_max_m.is_nan());
        assert_eq!(
            ph.settling_time_s, None,
            "{}: nobody left to settle",
            ph.name
        );
        assert!(
            s.check_failures
                .iter()
                .any(|f| f.starts_with(&format!("{}: no final error", ph.name))),
            "{:?}",
            s.check_failures
        );
    }
    let dir = std::env::temp_dir().join(format!("offboard-all-lost-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    report::write_summary_json(&s, &dir.join("summary.json")).unwrap();
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    for ph in v["phases"].as_array().unwrap() {
        assert!(ph["final_max_error_m"].is_null(), "{ph}");
        assert!(ph["final_rms_error_m"].is_null(), "{ph}");
    }
    assert_eq!(v["checks_passed"], false);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_nan_error_in_the_last_second_is_not_skipped() {
    let scn = scenario();
    let target = |t: f64, i: usize| -> [f64; CHANNELS] {
        let probe = Sample {
            t,
            phase: scn.phase_at(t),
            y: vec![[0.0; CHANNELS]; 3],
            u: vec![[0.0; CHANNELS]; 3],
            alive: vec![true; 3],
            truth: None,
        };
        Trace::target(&scn, &probe, i)
    };
    // Every agent exactly on target, except agent 2 whose x is NaN in one sample near the end.
    let samples: Vec<Sample> = (0..=400)
        .map(|k| {
            let t = k as f64 / 100.0;
            let mut y: Vec<[f64; CHANNELS]> = (0..3).map(|i| target(t, i)).collect();
            if k == 395 {
                y[1][0] = f64::NAN;
            }
            Sample {
                t,
                phase: scn.phase_at(t + 1e-9),
                y,
                u: vec![[0.0; CHANNELS]; 3],
                alive: vec![true; 3],
                truth: None,
            }
        })
        .collect();
    let trace = Trace::new("sampled", samples, 0, 0, 4.0);
    let s = report::summarise(&scn, &trace, None, 0.0);
    assert_eq!(s.phases[0].final_max_error_m, 0.0, "the clean phase");
    assert!(s.phases[1].final_max_error_m.is_nan());
    assert!(!s.checks_passed);
    assert!(
        s.check_failures
            .iter()
            .any(|f| f.contains("no final error")),
        "{:?}",
        s.check_failures
    );
}
