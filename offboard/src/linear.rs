//! Linear-plant simulation: the paper's plant (13)-(18), the sampled-data linear plant (every
//! channel ZOH-discretised, exact for setpoints held between control ticks), and the exact
//! continuous closed-loop network (plant + corrected controller (19)) propagated by the matrix
//! exponential. Transfer functions, realisations and discretisation come from [`crate::lti`].

use crate::graph::Graph;
use crate::lti::{poly, LtiError, SisoDiscrete, SisoState, StateSpace, TransferFunction};
use crate::plant::{Plant, PlantError, CHANNELS};
use nalgebra::{DMatrix, DVector};

/// gain * prod(s - z) / prod(s - p) with real zeros and poles, expanded to coefficients
/// (highest power first), e.g. 120 / ((s + 5)(s + 90)) = 120 / (s^2 + 95 s + 450).
///
/// # Errors
/// As [`TransferFunction::new`] (non-finite values, more zeros than poles).
pub fn from_zpk(gain: f64, zeros: &[f64], poles: &[f64]) -> Result<TransferFunction, LtiError> {
    if !gain.is_finite() || zeros.iter().chain(poles).any(|c| !c.is_finite()) {
        return Err(LtiError::NonFinite);
    }
    let expand = |roots: &[f64]| {
        roots
            .iter()
            .fold(vec![1.0], |p, &r| poly::polymul(&p, &[1.0, -r]))
    };
    let num: Vec<f64> = expand(zeros).iter().map(|c| c * gain).collect();
    TransferFunction::new(num, expand(poles))
}

/// True when G has no direct feed-through (deg num < deg den, or num = 0).
pub fn is_strictly_proper(g: &TransferFunction) -> bool {
    g.num.len() < g.den.len() || g.num.iter().all(|&c| c == 0.0)
}

/// Matrix exponential with exact power-of-two balancing, exp(A) = D exp(D^-1 A D) D^-1: the
/// closed loop mixes the controller gains 1e7..8e7 with plant coefficients 1e-5..1e-13, and
/// balancing keeps the Pade approximant accurate.
pub fn expm(a: &DMatrix<f64>) -> DMatrix<f64> {
    let mut b = a.clone();
    let d = poly::balance_in_place(&mut b);
    let mut e = b.exp();
    let n = a.nrows();
    for i in 0..n {
        for j in 0..n {
            e[(i, j)] *= d[i] / d[j];
        }
    }
    e
}

/// The six channel transfer functions of one vehicle model, x, y, z, roll, pitch, yaw.
pub type Channels = [TransferFunction; CHANNELS];

/// The paper's identified SMC-linearised tricopter (13)-(18), coefficients as printed, seconds.
pub fn paper_plant() -> Channels {
    let tf = |n: [f64; 2], d: [f64; 3]| {
        TransferFunction::new(n.to_vec(), d.to_vec()).expect("constant paper model is valid")
    };
    [
        tf([0.237e-4, 0.352e-4], [1.0, 0.00630, 0.436e-4]), // (13)
        tf([0.266e-13, 0.271e-4], [1.0, 0.00663, 0.368e-4]), // (14)
        tf([0.877e-13, 0.238e-4], [1.0, 0.00637, 0.307e-4]), // (15)
        tf([0.611e-16, 0.483e-4], [1.0, 0.01231, 0.521e-4]), // (16)
        tf([0.762e-13, 0.568e-4], [1.0, 0.01357, 0.585e-4]), // (17)
        tf([0.142e-13, 0.149e-3], [1.0, 0.00319, 0.133e-3]), // (18)
    ]
}

/// The constant input that holds channel `g` at output `y` (y / G(0)); zero when G(0) is zero
/// or not finite, so such a channel simply starts at rest.
fn holding_input(g: &TransferFunction, y: f64) -> f64 {
    let g0 = g.dc_gain();
    if y != 0.0 && g0.is_finite() && g0 != 0.0 {
        y / g0
    } else {
        0.0
    }
}

/// Continuous equilibrium x = -A^-1 B u of a realisation (zero if A is singular).
fn equilibrium(ss: &StateSpace, u: f64) -> DVector<f64> {
    let n = ss.n_states();
    if u == 0.0 || n == 0 {
        return DVector::zeros(n);
    }
    match ss.a.clone().lu().solve(&ss.b.column(0).into_owned()) {
        Some(x) => -x * u,
        None => DVector::zeros(n),
    }
}

/// Initial outputs of an agent at spawn point `p_n` (NED), attitude zero.
pub fn spawn_outputs(p_n: [f64; 3]) -> [f64; CHANNELS] {
    [p_n[0], p_n[1], p_n[2], 0.0, 0.0, 0.0]
}

/// The sampled-data linear plant: every agent's six channels ZOH-discretised at `dt`, exact
/// for setpoints held between control ticks. Agents start at equilibrium at their spawn point.
#[derive(Debug, Clone)]
pub struct LinearPlant {
    dt: f64,
    /// Whole steps taken (time is steps * dt, so it never drifts).
    steps: u64,
    channels: [SisoDiscrete; CHANNELS],
    x: Vec<[SisoState; CHANNELS]>,
    u: Vec<[f64; CHANNELS]>,
}

impl LinearPlant {
    /// # Errors
    /// [`LtiError`] when a channel cannot be discretised at `dt`.
    pub fn new(model: &Channels, spawn: &[[f64; 3]], dt: f64) -> Result<LinearPlant, LtiError> {
        let mut chans = Vec::with_capacity(CHANNELS);
        for g in model {
            chans.push(g.discretize_zoh(dt)?);
        }
        let channels: [SisoDiscrete; CHANNELS] = chans
            .try_into()
            .map_err(|_| LtiError::Dimension("six plant channels".into()))?;
        let mut x = Vec::with_capacity(spawn.len());
        let mut u = Vec::with_capacity(spawn.len());
        for p in spawn {
            let y0 = spawn_outputs(*p);
            let mut xi = [[0.0; crate::lti::SISO_MAX_ORDER]; CHANNELS];
            let mut ui = [0.0; CHANNELS];
            for c in 0..CHANNELS {
                ui[c] = holding_input(&model[c], y0[c]);
                if ui[c] != 0.0 {
                    xi[c] = channels[c].steady_state(ui[c])?;
                }
            }
            x.push(xi);
            u.push(ui);
        }
        Ok(LinearPlant {
            dt,
            steps: 0,
            channels,
            x,
            u,
        })
    }

    /// Step (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }
}

impl Plant for LinearPlant {
    fn agents(&self) -> usize {
        self.x.len()
    }

    fn observe(&mut self, t: f64, y: &mut [[f64; CHANNELS]]) -> Result<(), PlantError> {
        // Advance with the held input up to t, in whole steps (the runner ticks at dt).
        let target = (t / self.dt).round();
        if target < self.steps as f64 || (t - target * self.dt).abs() > 1e-6 * self.dt {
            return Err(PlantError::Timing(format!(
                "linear plant at t = {} s was asked for t = {t} s (step {} s)",
                self.steps as f64 * self.dt,
                self.dt
            )));
        }
        while (self.steps as f64) < target {
            for (xi, ui) in self.x.iter_mut().zip(&self.u) {
                for c in 0..CHANNELS {
                    self.channels[c].step(&mut xi[c], ui[c]);
                }
            }
            self.steps += 1;
        }
        for (out, xi) in y.iter_mut().zip(&self.x) {
            for c in 0..CHANNELS {
                // Strictly proper plant (checked at load): no feed-through of the new input.
                out[c] = self.channels[c].output(&xi[c], 0.0);
            }
        }
        Ok(())
    }

    fn apply(&mut self, _t: f64, u: &[[f64; CHANNELS]]) -> Result<(), PlantError> {
        for (held, new) in self.u.iter_mut().zip(u) {
            *held = *new;
        }
        Ok(())
    }
}

/// The exogenous signals of one phase: reference r (moving at constant velocity v) and the
/// formation offsets h_i, all in the scenario frame (NED, attitude in rad).
#[derive(Debug, Clone, PartialEq)]
pub struct Exogenous {
    /// Reference r per channel.
    pub r: [f64; CHANNELS],
    /// Reference velocity per channel.
    pub v: [f64; CHANNELS],
    /// Offsets h_i per agent and channel.
    pub h: Vec<[f64; CHANNELS]>,
}

/// The whole network in continuous time: for every agent and channel, plant (13)-(18) and
/// controller channel n_c in the corrected law (19), erratum (NI_THEORY §5.5: sign and
/// parenthesisation):
///   u_i = beta Sigma_c(s) [ sum_j w_ij((y_j - h_j) - (y_i - h_i)) + w_0i (r + h_i - y_i) ]
///       = beta Sigma_c(s) [ -(K (y - h))_i + w_0i r ]  (+ r + h_i with feed-forward),
/// augmented with r' = v, v' = 0, h' = 0, so z' = A z is autonomous within a phase and
/// z(t + dt) = exp(A dt) z(t) is exact.
#[derive(Debug, Clone)]
pub struct ExactNetwork {
    n_agents: usize,
    nx: usize,
    /// Offsets of the r, v, h blocks in z.
    r0: usize,
    v0: usize,
    h0: usize,
    z: DVector<f64>,
    phi: DMatrix<f64>,
    phi_dt: f64,
    a: DMatrix<f64>,
    /// y = Cy z, u = Cu z: rows agent * 6 + channel.
    cy: DMatrix<f64>,
    cu: DMatrix<f64>,
    scratch: DVector<f64>,
}

impl ExactNetwork {
    /// Build the closed loop. Plant channels must be strictly proper (otherwise the loop with
    /// the controller's feed-through would be algebraic); agents start at equilibrium at their
    /// spawn points with zero controller state.
    ///
    /// # Errors
    /// [`LtiError::Improper`] for a plant channel with feed-through.
    pub fn new(
        graph: &Graph,
        plant: &Channels,
        controller: &Channels,
        beta: f64,
        feedforward: bool,
        spawn: &[[f64; 3]],
    ) -> Result<ExactNetwork, LtiError> {
        let n = graph.len();
        let ps: Vec<StateSpace> = plant.iter().map(TransferFunction::to_state_space).collect();
        let cs: Vec<StateSpace> = controller
            .iter()
            .map(TransferFunction::to_state_space)
            .collect();
        for (g, ss) in plant.iter().zip(&ps) {
            if ss.d[(0, 0)] != 0.0 {
                return Err(LtiError::Improper {
                    num_degree: g.num.len() - 1,
                    den_degree: g.order(),
                });
            }
        }
        // State layout: agent-major, then channel, then [plant states, controller states].
        let per_ch: Vec<usize> = (0..CHANNELS)
            .map(|c| ps[c].n_states() + cs[c].n_states())
            .collect();
        let per_agent: usize = per_ch.iter().sum();
        let nx = n * per_agent;
        let (r0, v0, h0) = (nx, nx + CHANNELS, nx + 2 * CHANNELS);
        let nz = h0 + n * CHANNELS;
        let xp = |i: usize, c: usize| i * per_agent + per_ch[..c].iter().sum::<usize>();
        let xc = |i: usize, c: usize| xp(i, c) + ps[c].n_states();

        let k = graph.k_matrix();
        let pin = graph.pinning();
        // e_ic as a row over z: -sum_j K_ij y_jc + sum_j K_ij h_jc + w_0i r_c.
        let e_row = |i: usize, c: usize| {
            let mut row = DVector::<f64>::zeros(nz);
            for j in 0..n {
                let kij = k[(i, j)];
                if kij == 0.0 {
                    continue;
                }
                for s in 0..ps[c].n_states() {
                    row[xp(j, c) + s] -= kij * ps[c].c[(0, s)];
                }
                row[h0 + j * CHANNELS + c] += kij;
            }
            row[r0 + c] += pin[i];
            row
        };

        let mut a = DMatrix::<f64>::zeros(nz, nz);
        let mut cy = DMatrix::<f64>::zeros(n * CHANNELS, nz);
        let mut cu = DMatrix::<f64>::zeros(n * CHANNELS, nz);
        for i in 0..n {
            for c in 0..CHANNELS {
                let (p, q) = (&ps[c], &cs[c]);
                let (np, nc) = (p.n_states(), q.n_states());
                let e = e_row(i, c);
                // u_ic = beta (Cc xc + Dc e) + ff (r_c + h_ic)   (19)
                let mut u = &e * (beta * q.d[(0, 0)]);
                for s in 0..nc {
                    u[xc(i, c) + s] += beta * q.c[(0, s)];
                }
                if feedforward {
                    u[r0 + c] += 1.0;
                    u[h0 + i * CHANNELS + c] += 1.0;
                }
                let row = i * CHANNELS + c;
                for s in 0..np {
                    cy[(row, xp(i, c) + s)] = p.c[(0, s)];
                }
                cu.row_mut(row).copy_from(&u.transpose());
                // Plant: xp' = Ap xp + Bp u.
                for r in 0..np {
                    for s in 0..np {
                        a[(xp(i, c) + r, xp(i, c) + s)] += p.a[(r, s)];
                    }
                    let b = p.b[(r, 0)];
                    if b != 0.0 {
                        for col in 0..nz {
                            a[(xp(i, c) + r, col)] += b * u[col];
                        }
                    }
                }
                // Controller: xc' = Ac xc + Bc e.
                for r in 0..nc {
                    for s in 0..nc {
                        a[(xc(i, c) + r, xc(i, c) + s)] += q.a[(r, s)];
                    }
                    let b = q.b[(r, 0)];
                    if b != 0.0 {
                        for col in 0..nz {
                            a[(xc(i, c) + r, col)] += b * e[col];
                        }
                    }
                }
            }
        }
        for c in 0..CHANNELS {
            a[(r0 + c, v0 + c)] = 1.0; // r' = v
        }
        let mut z = DVector::zeros(nz);
        for (i, p) in spawn.iter().enumerate().take(n) {
            let y0 = spawn_outputs(*p);
            for c in 0..CHANNELS {
                let x = equilibrium(&ps[c], holding_input(&plant[c], y0[c]));
                for (s, v) in x.iter().enumerate() {
                    z[xp(i, c) + s] = *v;
                }
            }
        }
        Ok(ExactNetwork {
            n_agents: n,
            nx,
            r0,
            v0,
            h0,
            z,
            phi: DMatrix::identity(nz, nz),
            phi_dt: 0.0,
            a,
            cy,
            cu,
            scratch: DVector::zeros(nz),
        })
    }

    /// Number of agents.
    pub fn agents(&self) -> usize {
        self.n_agents
    }

    /// Number of plant + controller states (without the exogenous block).
    pub fn states(&self) -> usize {
        self.nx
    }

    /// The closed-loop matrix restricted to plant + controller states (its eigenvalues decide
    /// stability; the exogenous block only adds zeros).
    pub fn closed_loop_matrix(&self) -> DMatrix<f64> {
        self.a.view((0, 0), (self.nx, self.nx)).into_owned()
    }

    /// Enter a phase: overwrite r, v and h (the loop states carry over).
    pub fn set_exogenous(&mut self, ex: &Exogenous) {
        for c in 0..CHANNELS {
            self.z[self.r0 + c] = ex.r[c];
            self.z[self.v0 + c] = ex.v[c];
        }
        for (i, h) in ex.h.iter().enumerate().take(self.n_agents) {
            let at = self.h0 + i * CHANNELS;
            self.z.rows_mut(at, CHANNELS).copy_from_slice(h);
        }
    }

    /// Advance by dt exactly (exp(A dt) is cached for the last distinct dt).
    pub fn advance(&mut self, dt: f64) {
        if dt != self.phi_dt {
            self.phi = expm(&(&self.a * dt));
            self.phi_dt = dt;
        }
        self.phi.mul_to(&self.z, &mut self.scratch);
        std::mem::swap(&mut self.z, &mut self.scratch);
    }

    /// Outputs y_i and the setpoints u_i (x_d..psi_d) now.
    pub fn outputs(&self, y: &mut [[f64; CHANNELS]], u: &mut [[f64; CHANNELS]]) {
        for i in 0..self.n_agents {
            for c in 0..CHANNELS {
                let row = i * CHANNELS + c;
                y[i][c] = self.cy.row(row).transpose().dot(&self.z);
                u[i][c] = self.cu.row(row).transpose().dot(&self.z);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zpk_expands_products() {
        let t = from_zpk(120.0, &[], &[-5.0, -90.0]).unwrap();
        assert_eq!(t.den, vec![1.0, 95.0, 450.0]);
        assert_eq!(t.num, vec![120.0]);
        let t = from_zpk(8e7, &[-2.0], &[-100.0]).unwrap();
        assert_eq!(t.num, vec![8e7, 16e7]);
        assert!(from_zpk(1.0, &[-1.0, -2.0], &[-3.0]).is_err());
    }

    #[test]
    fn expm_of_diagonal_and_stiff_block() {
        // exp of [[-1e3, 1e7], [0, -2]] has the closed form off-diagonal
        // 1e7 (e^{-2} - e^{-1e3}) / (1e3 - 2).
        let a = DMatrix::from_row_slice(2, 2, &[-1e3, 1e7, 0.0, -2.0]);
        let e = expm(&a);
        let want = 1e7 * ((-2.0f64).exp() - (-1e3f64).exp()) / (1e3 - 2.0);
        assert!((e[(0, 1)] / want - 1.0).abs() < 1e-12, "{}", e[(0, 1)]);
        assert!((e[(1, 1)] / (-2.0f64).exp() - 1.0).abs() < 1e-13);
    }
}
