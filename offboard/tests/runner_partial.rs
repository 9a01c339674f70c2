//! The control loop's fault paths without sockets: a plant wrapper around the linear plant
//! (a) fails mid-run -> the trace so far is kept, `completed = false`, summary.json says so and
//! the checks fail; (b) reports the middle agent of a 3-path as failed -> it is dropped, the
//! graph breaks (agent 3 cannot reach the pinned agent 1), every remaining agent is sent a hold
//! setpoint equal to its position at the break, kept to the end.

use offboard::linear::LinearPlant;
use offboard::report;
use offboard::runner::{run_with_plant, AgentHealth, Plant, PlantError, CHANNELS};
use offboard::scenario::parse;
use std::path::Path;

const PAPER: &str = include_str!("../../scenarios/paper-linear.toml");

/// paper-linear.toml's model and controller on a 3-agent path, sampled, 4 s.
fn scenario() -> offboard::scenario::Scenario {
    let mut src = PAPER
        .replace("simulation = \"exact\"", "simulation = \"sampled\"")
        .replace("duration_s = 20.0", "duration_s = 4.0");
    // Three agents: cut the phases' six-entry offsets and the pinning to three.
    let start = src.find("[agents]").unwrap();
    let end = src[start..].find("[plant]").unwrap() + start;
    src.replace_range(
        start..end,
        "[agents]\ncount = 3\n[graph]\nkind = \"path\"\npinning = [1.0, 0.0, 0.0]\n\n",
    );
    let cut = src.find("[[phases]]").unwrap();
    src.truncate(cut);
    src.push_str("[[phases]]\nstart_s = 0.0\nreference = [1.0, 2.0, -2.0, 0.0, 0.0, 0.0]\noffsets = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]\n");
    parse(&src, Path::new("partial.toml")).unwrap()
}

struct Faulty {
    inner: LinearPlant,
    fail_at: Option<f64>,
    middle_fails_at: Option<f64>,
    t: f64,
    applied: Vec<(f64, Vec<[f64; CHANNELS]>)>,
}

impl Plant for Faulty {
    fn agents(&self) -> usize {
        self.inner.agents()
    }
    fn observe(&mut self, t: f64, y: &mut [[f64; CHANNELS]]) -> Result<(), PlantError> {
        self.t = t;
        if self.fail_at.is_some_and(|f| t >= f) {
            return Err(PlantError::Lost {
                agent: 0,
                reason: "link gone".into(),
            });
        }
        self.inner.observe(t, y)
    }
    fn apply(&mut self, t: f64, u: &[[f64; CHANNELS]]) -> Result<(), PlantError> {
        self.applied.push((t, u.to_vec()));
        self.inner.apply(t, u)
    }
    fn health(&self, i: usize) -> AgentHealth {
        if i == 1 && self.middle_fails_at.is_some_and(|f| self.t >= f) {
            AgentHealth {
                age_s: 0.0,
                failure: Some("left OFFBOARD".into()),
            }
        } else {
            AgentHealth::FRESH
        }
    }
}

fn plant(
    scn: &offboard::scenario::Scenario,
    fail_at: Option<f64>,
    middle_fails_at: Option<f64>,
) -> Faulty {
    let m = scn.plant.model.as_ref().unwrap();
    let inner = LinearPlant::new(m, &scn.spawn, 1.0 / scn.controller.rate_hz).unwrap();
    Faulty {
        inner,
        fail_at,
        middle_fails_at,
        t: 0.0,
        applied: Vec::new(),
    }
}

#[test]
fn a_failure_midway_keeps_the_results_so_far() {
    let scn = scenario();
    let mut p = plant(&scn, Some(1.5), None);
    let trace = run_with_plant(&scn, &mut p, "sampled", 0.0, &mut |_, _| {});
    assert!(!trace.completed);
    assert!(trace.failure.as_deref().unwrap().contains("link gone"));
    let last = trace.samples.last().unwrap().t;
    assert!(last < 1.5 && last > 1.4, "{last}");
    let s = report::summarise(&scn, &trace, None, 0.0);
    assert!(!s.completed && !s.checks_passed);
    let dir = std::env::temp_dir().join(format!("offboard-partial-{}", std::process::id()));
    report::write_all(&scn, &trace, &s, &dir).unwrap();
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(v["completed"], false);
    assert!(v["failure"].as_str().unwrap().contains("link gone"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn losing_the_middle_agent_breaks_the_graph_and_everyone_holds() {
    let scn = scenario();
    let mut p = plant(&scn, None, Some(2.0));
    let trace = run_with_plant(&scn, &mut p, "sampled", 0.0, &mut |_, _| {});
    assert!(trace.completed);
    assert_eq!(trace.lost.len(), 1);
    assert_eq!((trace.lost[0].agent, trace.lost[0].t_dropped_s), (1, 2.0));
    let broken = trace
        .events
        .iter()
        .find(|e| e.kind == offboard::runner::EventKind::GraphBroken)
        .unwrap();
    assert_eq!(broken.agents, vec![2]);
    // From the break on, every setpoint is the hold: the position at t = 2 s, level, its yaw.
    let at_break = trace.samples.iter().find(|s| s.t >= 2.0 - 1e-9).unwrap();
    let hold: Vec<[f64; CHANNELS]> = at_break
        .y
        .iter()
        .map(|y| [y[0], y[1], y[2], 0.0, 0.0, y[5]])
        .collect();
    let after: Vec<_> = p.applied.iter().filter(|(t, _)| *t >= 2.0 - 1e-9).collect();
    assert!(after.len() > 90);
    for (_, u) in after {
        for i in [0, 2] {
            assert_eq!(u[i], hold[i]);
        }
    }
    let s = report::summarise(&scn, &trace, None, 0.0);
    assert!(!s.checks_passed);
    assert_eq!(s.lost_agents[0].agent, 2);
    assert!(s.check_failures.iter().any(|f| f.contains("graph broken")));
}
