//! The distributed formation controller: the corrected law (19), one [`AgentController`] per
//! vehicle holding only its own channel filter states and its neighbour list, stepped at the
//! control rate with discretised channels n1..n6.
//!
//! erratum (NI_THEORY §5.5: sign and parenthesisation): the paper prints the neighbour term as
//! sum_j w_ij((y_i - h_i) - (y_j - h_j)) (positive feedback) and leaves the pinning term outside
//! beta Sigma_c. Taken literally the loop is unstable. The law implemented is
//!   u_i = beta Sigma_c(s) [ sum_j w_ij ((y_j - h_j) - (y_i - h_i)) + w_0i (r_i + h_i - y_i) ]
//! (+ the optional feed-forward r_i + h_i).

use crate::graph::Graph;
use crate::linear::Channels;
use crate::lti::{LtiError, SisoDiscrete, SisoState, SISO_MAX_ORDER};
use crate::plant::CHANNELS;
use std::sync::Arc;

/// The yaw channel's index in y, h, r and u.
pub const YAW: usize = 5;

/// `a` wrapped to (-pi, pi]; values already there are returned unchanged, NaN stays NaN.
pub fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if a > -PI && a <= PI {
        return a;
    }
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI {
        PI
    } else {
        w
    }
}

/// How the continuous channels n1..n6 become discrete ones at the control rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Discretisation {
    /// Exact for an error signal held between ticks (matrix exponential).
    Zoh,
    /// Bilinear, optionally pre-warped to match at this frequency (rad/s).
    Tustin {
        /// Pre-warp frequency (rad/s); `None`: plain bilinear.
        prewarp_rad_s: Option<f64>,
    },
}

/// One vehicle's share of the protocol: its neighbours (index, w_ij), its pinning gain w_0i,
/// and its six discretised controller channels (persistent state, reset by [`reset`]).
///
/// [`reset`]: AgentController::reset
#[derive(Debug, Clone)]
pub struct AgentController {
    index: usize,
    neighbours: Vec<(usize, f64)>,
    pin: f64,
    /// The discretised n1..n6, shared by every agent of a fleet: a copy per agent (4 KB) made a
    /// 10,000-agent cycle stream 40 MB from memory (cost per agent x12 from 100 to 10,000).
    channels: Arc<[SisoDiscrete; CHANNELS]>,
    /// This agent's filter memory.
    state: [SisoState; CHANNELS],
}

impl AgentController {
    /// The agent this controller belongs to (0-based).
    pub fn index(&self) -> usize {
        self.index
    }

    /// The agent's neighbours (index, edge weight a_ij).
    pub fn neighbours(&self) -> &[(usize, f64)] {
        &self.neighbours
    }

    /// Zero every channel state.
    pub fn reset(&mut self) {
        self.state = [[0.0; SISO_MAX_ORDER]; CHANNELS];
    }

    /// The bracket of (19) for this agent and channel c:
    /// sum_j w_ij ((y_j - h_j) - (y_i - h_i)) + w_0i (r + h_i - y_i).
    /// Reads only this agent's and its neighbours' outputs.
    ///
    /// On the yaw channel every difference is wrapped to (-pi, pi] ([`wrap_pi`]): a vehicle
    /// reports yaw in (-pi, pi], so a reference or a neighbour just past +pi would otherwise
    /// differ from it by almost 2 pi and kick the loop by a full turn. Differences already in
    /// range are unchanged (bit for bit), so the linear analysis is unaffected.
    pub fn error(
        &self,
        c: usize,
        y: &[[f64; CHANNELS]],
        h: &[[f64; CHANNELS]],
        r: &[f64; CHANNELS],
    ) -> f64 {
        let i = self.index;
        let own = y[i][c] - h[i][c];
        let mut e = 0.0;
        if c == YAW {
            for &(j, w) in &self.neighbours {
                e += w * wrap_pi((y[j][c] - h[j][c]) - own);
            }
            return e + self.pin * wrap_pi(r[c] + h[i][c] - y[i][c]);
        }
        for &(j, w) in &self.neighbours {
            e += w * ((y[j][c] - h[j][c]) - own);
        }
        e + self.pin * (r[c] + h[i][c] - y[i][c])
    }

    /// One control tick: u_i = beta `n_c[e]` (+ r + h_i). O(degree), no allocation.
    pub fn step(
        &mut self,
        beta: f64,
        feedforward: bool,
        y: &[[f64; CHANNELS]],
        h: &[[f64; CHANNELS]],
        r: &[f64; CHANNELS],
        u: &mut [f64; CHANNELS],
    ) {
        for c in 0..CHANNELS {
            let e = self.error(c, y, h, r);
            let mut uc = beta * self.channels[c].step(&mut self.state[c], e);
            if feedforward {
                uc += r[c] + h[self.index][c];
            }
            u[c] = uc;
        }
    }
}

/// The fleet's controllers (one per agent) plus the shared gain beta and feed-forward flag.
#[derive(Debug, Clone)]
pub struct FormationController {
    beta: f64,
    feedforward: bool,
    dt: f64,
    agents: Vec<AgentController>,
}

impl FormationController {
    /// Discretise the channels at `dt` and give every agent its neighbour list from `graph`.
    ///
    /// # Errors
    /// [`LtiError`] when a channel cannot be discretised at this step.
    pub fn new(
        graph: &Graph,
        channels: &Channels,
        beta: f64,
        feedforward: bool,
        dt: f64,
        method: Discretisation,
    ) -> Result<FormationController, LtiError> {
        let mut template = Vec::with_capacity(CHANNELS);
        for g in channels {
            template.push(match method {
                Discretisation::Zoh => g.discretize_zoh(dt)?,
                Discretisation::Tustin { prewarp_rad_s } => {
                    g.discretize_tustin(dt, prewarp_rad_s)?
                }
            });
        }
        let template: [SisoDiscrete; CHANNELS] = template
            .try_into()
            .map_err(|_| LtiError::Dimension("six controller channels".into()))?;
        let template = Arc::new(template);
        let agents = (0..graph.len())
            .map(|i| AgentController {
                index: i,
                neighbours: graph.neighbours(i).to_vec(),
                pin: graph.pinning()[i],
                channels: Arc::clone(&template),
                state: [[0.0; SISO_MAX_ORDER]; CHANNELS],
            })
            .collect();
        Ok(FormationController {
            beta,
            feedforward,
            dt,
            agents,
        })
    }

    /// Control period (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Network gain β.
    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// Per-agent controllers.
    pub fn agents(&self) -> &[AgentController] {
        &self.agents
    }

    /// Zeroes every controller state.
    pub fn reset(&mut self) {
        self.agents.iter_mut().for_each(AgentController::reset);
    }

    /// Agent `lost` leaves the network: every neighbour forgets the edge to it (so (19) runs on
    /// the graph that is left), its own controller is no longer stepped by
    /// [`FormationController::step_active`]. Filter states of the others are kept: the loop
    /// continues from where it is. Out-of-range indices are ignored.
    pub fn remove_agent(&mut self, lost: usize) {
        for a in &mut self.agents {
            a.neighbours.retain(|&(j, _)| j != lost);
        }
        if let Some(a) = self.agents.get_mut(lost) {
            a.neighbours.clear();
            a.pin = 0.0;
        }
    }

    /// [`FormationController::step`] for the agents with `active[i]` only; the others keep
    /// their filter states and their last u_i (a stale or lost vehicle's setpoint is frozen).
    pub fn step_active(
        &mut self,
        y: &[[f64; CHANNELS]],
        h: &[[f64; CHANNELS]],
        r: &[f64; CHANNELS],
        active: &[bool],
        u: &mut [[f64; CHANNELS]],
    ) {
        let (beta, ff) = (self.beta, self.feedforward);
        for ((agent, ui), &on) in self.agents.iter_mut().zip(u.iter_mut()).zip(active) {
            if on {
                agent.step(beta, ff, y, h, r, ui);
            }
        }
    }

    /// One tick for the whole fleet: outputs y (all agents, as each agent's neighbours report
    /// them), offsets h, reference r -> setpoints u. O(agents + edges), no allocation.
    pub fn step(
        &mut self,
        y: &[[f64; CHANNELS]],
        h: &[[f64; CHANNELS]],
        r: &[f64; CHANNELS],
        u: &mut [[f64; CHANNELS]],
    ) {
        let (beta, ff) = (self.beta, self.feedforward);
        for (agent, ui) in self.agents.iter_mut().zip(u.iter_mut()) {
            agent.step(beta, ff, y, h, r, ui);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::wrap_pi;
    use std::f64::consts::PI;

    #[test]
    fn wrap_pi_range_and_boundaries() {
        assert_eq!(wrap_pi(PI), PI);
        assert_eq!(wrap_pi(-PI), PI);
        assert_eq!(wrap_pi(0.3), 0.3);
        assert_eq!(wrap_pi(-0.0).to_bits(), (-0.0f64).to_bits());
        assert!((wrap_pi(PI + 0.1) - (-PI + 0.1)).abs() < 1e-12);
        assert!((wrap_pi(-PI - 0.1) - (PI - 0.1)).abs() < 1e-12);
        assert!((wrap_pi(7.0 * PI + 0.25) - (-PI + 0.25)).abs() < 1e-9);
        assert!((wrap_pi(2.0 * PI)).abs() < 1e-12);
        assert!(wrap_pi(f64::NAN).is_nan());
        for k in -100..=100 {
            let w = wrap_pi(f64::from(k) * 0.37);
            assert!(w > -PI && w <= PI, "{k}: {w}");
        }
    }
}
