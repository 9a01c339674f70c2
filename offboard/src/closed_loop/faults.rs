//! The fault supervisor of the control loop (pure: time is passed in): per-agent telemetry
//! staleness, dropping a lost agent from the graph, re-checking Property 1 on the agents that
//! are left, and the fleet-wide hold when the graph broke.
//!
//! Policy (scenario `[faults]`, scenario seconds):
//! - telemetry older than `stale_after_s`: the agent is *stale*: its setpoint is frozen and
//!   its neighbours use its last known output y_j in (19);
//! - fresh again before `drop_after_s`: *recovered*, it rejoins as it was;
//! - older than `drop_after_s`, or the vehicle left OFFBOARD / disarmed (it no longer follows
//!   setpoints): *lost*. It is removed from the graph and Property 1 (K > 0 on the induced
//!   graph, with the remaining agents' pinning gains) is re-checked. If it holds, (19) goes on
//!   with the rest. If not (some remaining agent can no longer reach a pinned agent), every
//!   remaining vehicle holds where it is (hold setpoint = current position, level, current yaw)
//!   until the end of the run: flying a formation without the reference is not safe.

use crate::graph::Graph;
use crate::plant::CHANNELS;
use crate::scenario::Faults;

pub use crate::plant::AgentHealth;

/// An agent the run lost.
#[derive(Debug, Clone, PartialEq)]
pub struct LostAgent {
    /// 0-based (reports print agent + 1 = sysid).
    pub agent: usize,
    /// When it was last heard from (scenario s): when it stopped answering.
    pub t_lost_s: f64,
    /// When it was dropped from the graph (scenario s).
    pub t_dropped_s: f64,
    /// Why it was lost.
    pub reason: String,
}

/// What happened to the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// An agent's telemetry went stale: its neighbours hold it.
    Stale,
    /// A stale agent is heard again.
    Recovered,
    /// A stale agent is dropped from the graph.
    Dropped,
    /// Property 1 still holds on the agents left.
    Property1Holds,
    /// Property 1 fails on the agents left: everyone holds.
    GraphBroken,
}

impl EventKind {
    /// Name in summary.json.
    pub fn name(self) -> &'static str {
        match self {
            EventKind::Stale => "stale",
            EventKind::Recovered => "recovered",
            EventKind::Dropped => "dropped",
            EventKind::Property1Holds => "property1_holds",
            EventKind::GraphBroken => "graph_broken",
        }
    }
}

/// One change of the graph during a run.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphEvent {
    /// When (s of scenario time).
    pub t_s: f64,
    /// What happened.
    pub kind: EventKind,
    /// 0-based agents concerned (the stale/dropped one, or the ones cut off).
    pub agents: Vec<usize>,
    /// Which agents, in words.
    pub detail: String,
}

/// Per-run state of the policy above.
#[derive(Debug, Clone)]
pub struct Supervisor {
    stale_after_s: f64,
    drop_after_s: f64,
    alive: Vec<bool>,
    stale: Vec<bool>,
    last_y: Vec<[f64; CHANNELS]>,
    hold: Option<Vec<[f64; CHANNELS]>>,
    lost: Vec<LostAgent>,
    events: Vec<GraphEvent>,
}

fn names(agents: &[usize]) -> String {
    agents
        .iter()
        .map(|a| (a + 1).to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

impl Supervisor {
    /// A supervisor of `n` agents with the scenario's fault settings.
    pub fn new(n: usize, faults: &Faults) -> Supervisor {
        Supervisor {
            stale_after_s: faults.stale_after_s,
            drop_after_s: faults.drop_after_s,
            alive: vec![true; n],
            stale: vec![false; n],
            last_y: vec![[0.0; CHANNELS]; n],
            hold: None,
            lost: Vec::new(),
            events: Vec::new(),
        }
    }

    /// Agents still in the graph.
    pub fn alive(&self) -> &[bool] {
        &self.alive
    }

    /// Agents whose controller is stepped this tick: alive and fresh.
    pub fn active(&self) -> Vec<bool> {
        self.alive
            .iter()
            .zip(&self.stale)
            .map(|(&a, &s)| a && !s)
            .collect()
    }

    /// Hold setpoints of every agent once the graph broke.
    pub fn hold(&self) -> Option<&[[f64; CHANNELS]]> {
        self.hold.as_deref()
    }

    /// Agents lost so far.
    pub fn lost(&self) -> &[LostAgent] {
        &self.lost
    }

    /// Graph events so far.
    pub fn events(&self) -> &[GraphEvent] {
        &self.events
    }

    /// Fold one tick at scenario time `t`: outputs `y` as observed, `health` per agent.
    /// Replaces the outputs of stale agents in `y` by their last known ones (what their
    /// neighbours use), and returns the agents dropped at this tick (the caller removes them
    /// from the controller and stops streaming to them).
    pub fn update(
        &mut self,
        t: f64,
        y: &mut [[f64; CHANNELS]],
        health: &[AgentHealth],
        graph: &Graph,
    ) -> Vec<usize> {
        let mut dropped = Vec::new();
        for (i, h) in health.iter().enumerate().take(self.alive.len()) {
            if !self.alive[i] {
                continue;
            }
            let reason = match (&h.failure, h.age_s > self.drop_after_s) {
                (Some(f), _) => Some(f.clone()),
                (None, true) => Some(if h.age_s.is_finite() {
                    format!(
                        "no telemetry for {:.1} s (faults.drop_after_s = {} s)",
                        h.age_s, self.drop_after_s
                    )
                } else {
                    "never heard".to_string()
                }),
                (None, false) => None,
            };
            if let Some(reason) = reason {
                self.alive[i] = false;
                let t_lost_s = if h.age_s.is_finite() { t - h.age_s } else { t };
                self.events.push(GraphEvent {
                    t_s: t,
                    kind: EventKind::Dropped,
                    agents: vec![i],
                    detail: reason.clone(),
                });
                self.lost.push(LostAgent {
                    agent: i,
                    t_lost_s,
                    t_dropped_s: t,
                    reason,
                });
                dropped.push(i);
            } else if h.age_s > self.stale_after_s {
                if !self.stale[i] {
                    self.stale[i] = true;
                    self.events.push(GraphEvent {
                        t_s: t,
                        kind: EventKind::Stale,
                        agents: vec![i],
                        detail: format!(
                            "no telemetry for {:.2} s: neighbours use its last known output",
                            h.age_s
                        ),
                    });
                }
                y[i] = self.last_y[i];
            } else {
                if self.stale[i] {
                    self.stale[i] = false;
                    self.events.push(GraphEvent {
                        t_s: t,
                        kind: EventKind::Recovered,
                        agents: vec![i],
                        detail: "telemetry again".into(),
                    });
                }
                self.last_y[i] = y[i];
            }
        }
        if !dropped.is_empty() && self.hold.is_none() {
            let cut = graph.unreachable_among(&self.alive);
            let left: Vec<usize> = (0..self.alive.len()).filter(|&i| self.alive[i]).collect();
            if left.is_empty() {
                self.events.push(GraphEvent {
                    t_s: t,
                    kind: EventKind::GraphBroken,
                    agents: vec![],
                    detail: "no agent left".into(),
                });
                self.hold = Some(y.to_vec());
            } else if cut.is_empty() {
                let ev = graph.k_eigenvalues_among(&self.alive);
                self.events.push(GraphEvent {
                    t_s: t,
                    kind: EventKind::Property1Holds,
                    agents: left.clone(),
                    detail: format!(
                        "Property 1 holds on agents {} (lambda_min(L + P_G) = {:.4}): the formation continues",
                        names(&left),
                        ev.first().copied().unwrap_or(f64::NAN)
                    ),
                });
            } else {
                self.events.push(GraphEvent {
                    t_s: t,
                    kind: EventKind::GraphBroken,
                    agents: cut.clone(),
                    detail: format!(
                        "Property 1 fails on the agents left: agent(s) {} can no longer reach a pinned agent; every vehicle holds its position",
                        names(&cut)
                    ),
                });
                self.hold = Some(
                    y.iter()
                        .map(|p| [p[0], p[1], p[2], 0.0, 0.0, p[5]])
                        .collect(),
                );
            }
        }
        dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::Topology;

    fn faults() -> Faults {
        Faults {
            stale_after_s: 0.5,
            drop_after_s: 3.0,
            offboard_loss_land_s: None,
        }
    }

    fn silent(age_s: f64) -> AgentHealth {
        AgentHealth {
            age_s,
            failure: None,
        }
    }

    #[test]
    fn stale_then_recovered_keeps_the_last_output() {
        let g = Graph::new(3, Topology::Path.edges(3, 1.0), vec![1.0, 0.0, 0.0]).unwrap();
        let mut s = Supervisor::new(3, &faults());
        let mut y = vec![[1.0; CHANNELS], [2.0; CHANNELS], [3.0; CHANNELS]];
        let fresh = vec![AgentHealth::FRESH; 3];
        assert!(s.update(0.0, &mut y, &fresh, &g).is_empty());
        let mut y2 = vec![[1.0; CHANNELS], [9.0; CHANNELS], [3.0; CHANNELS]];
        // Just past the stale bound: agent 2's old output stands in for the new one.
        assert!(s
            .update(
                1.0,
                &mut y2,
                &[AgentHealth::FRESH, silent(0.51), AgentHealth::FRESH],
                &g
            )
            .is_empty());
        assert_eq!(y2[1], [2.0; CHANNELS]);
        assert_eq!(s.active(), vec![true, false, true]);
        // Exactly at the drop bound it is still only stale; fresh again: recovered.
        assert!(s
            .update(
                3.5,
                &mut y2,
                &[AgentHealth::FRESH, silent(3.0), AgentHealth::FRESH],
                &g
            )
            .is_empty());
        let mut y3 = vec![[1.0; CHANNELS], [9.0; CHANNELS], [3.0; CHANNELS]];
        assert!(s.update(3.6, &mut y3, &fresh, &g).is_empty());
        assert_eq!(y3[1], [9.0; CHANNELS]);
        assert_eq!(s.active(), vec![true; 3]);
        let kinds: Vec<EventKind> = s.events().iter().map(|e| e.kind).collect();
        assert_eq!(kinds, vec![EventKind::Stale, EventKind::Recovered]);
        assert!(s.lost().is_empty());
    }

    #[test]
    fn losing_a_leaf_continues_losing_the_middle_holds_everyone() {
        let g = Graph::new(3, Topology::Path.edges(3, 1.0), vec![1.0, 0.0, 0.0]).unwrap();
        let mut s = Supervisor::new(3, &faults());
        let mut y = vec![[0.0; CHANNELS], [1.0; CHANNELS], [2.0; CHANNELS]];
        let h = [AgentHealth::FRESH, AgentHealth::FRESH, silent(3.01)];
        assert_eq!(s.update(10.0, &mut y, &h, &g), vec![2]);
        assert!(s.hold().is_none());
        assert_eq!(s.lost()[0].agent, 2);
        assert!((s.lost()[0].t_lost_s - 6.99).abs() < 1e-9);
        assert_eq!(
            s.events().last().map(|e| e.kind),
            Some(EventKind::Property1Holds)
        );

        let mut s = Supervisor::new(3, &faults());
        let h = [
            AgentHealth::FRESH,
            AgentHealth {
                age_s: 0.0,
                failure: Some("left OFFBOARD".into()),
            },
            AgentHealth::FRESH,
        ];
        assert_eq!(s.update(5.0, &mut y, &h, &g), vec![1]);
        let last = s.events().last().unwrap();
        assert_eq!(
            (last.kind, last.agents.clone()),
            (EventKind::GraphBroken, vec![2])
        );
        // Hold where each vehicle is, level, at its yaw.
        let hold = s.hold().unwrap();
        assert_eq!(hold[2], [2.0, 2.0, 2.0, 0.0, 0.0, 2.0]);
        assert_eq!(s.lost()[0].t_lost_s, 5.0);
    }
}
