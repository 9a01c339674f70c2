//! LTI toolkit: transfer functions, state space, exact ZOH and Tustin discretisation, frequency
//! responses (python-control vocabulary, Rust casing).
//!
//! Polynomial coefficients are stored **highest power first**: `[1.0, 15.0]` is `s + 15`.
//! Realisations produced here are balanced by exact power-of-two diagonal scalings, so the
//! paper's stiff controller gains (1e7/(s+15), 8e7(s+2)/(s+100)) and its tiny plant
//! coefficients (1e-13 .. 1e-16) stay accurate through evaluation and discretisation.

pub mod poly;

use nalgebra::{Complex, DMatrix, DVector, Schur};
use serde::Serialize;
use std::fmt;

/// Errors of the LTI toolkit.
#[derive(Debug, Clone, PartialEq)]
pub enum LtiError {
    /// A polynomial with no coefficients.
    EmptyPolynomial,
    /// A NaN or infinite coefficient or matrix entry.
    NonFinite,
    /// The denominator is identically zero.
    ZeroDenominator,
    /// deg num > deg den.
    Improper {
        /// Numerator degree.
        num_degree: usize,
        /// Denominator degree.
        den_degree: usize,
    },
    /// Matrix shapes do not fit together.
    Dimension(String),
    /// Sample time not finite and positive.
    InvalidSampleTime(f64),
    /// Pre-warp frequency not finite, positive and below the Nyquist frequency.
    InvalidPrewarp(f64),
    /// A system that must be single-input single-output is not.
    NotSiso {
        /// Inputs of the system.
        inputs: usize,
        /// Outputs of the system.
        outputs: usize,
    },
    /// The fixed-size SISO stepper holds at most `max` states.
    OrderTooLarge {
        /// Order of the system.
        order: usize,
        /// Largest order supported.
        max: usize,
    },
    /// A linear solve met a singular matrix (e.g. a pole at z = 1 for a steady state).
    Singular(&'static str),
    /// An eigenvalue iteration did not converge.
    NoConvergence,
}

impl fmt::Display for LtiError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LtiError::EmptyPolynomial => write!(f, "polynomial has no coefficients"),
            LtiError::NonFinite => write!(f, "coefficient or matrix entry is not finite"),
            LtiError::ZeroDenominator => write!(f, "denominator polynomial is identically zero"),
            LtiError::Improper { num_degree, den_degree } => write!(
                f,
                "transfer function is improper: numerator degree {num_degree} > denominator degree {den_degree}"
            ),
            LtiError::Dimension(s) => write!(f, "dimension mismatch: {s}"),
            LtiError::InvalidSampleTime(dt) => {
                write!(f, "sample time must be finite and > 0, got {dt}")
            }
            LtiError::InvalidPrewarp(w) => write!(
                f,
                "pre-warp frequency must be finite, > 0 and below the Nyquist frequency, got {w}"
            ),
            LtiError::NotSiso { inputs, outputs } => {
                write!(f, "expected a SISO system, got {outputs} outputs x {inputs} inputs")
            }
            LtiError::OrderTooLarge { order, max } => {
                write!(f, "system order {order} exceeds the SISO stepper limit {max}")
            }
            LtiError::Singular(what) => write!(f, "singular matrix in {what}"),
            LtiError::NoConvergence => write!(f, "eigenvalue iteration did not converge"),
        }
    }
}

impl std::error::Error for LtiError {}

fn c(re: f64, im: f64) -> Complex<f64> {
    Complex::new(re, im)
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

// ------------------------------------------------------------------------------------------------
// Transfer functions
// ------------------------------------------------------------------------------------------------

/// SISO transfer function N(s)/D(s); coefficients **highest power first**, D monic after
/// [`TransferFunction::new`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TransferFunction {
    /// Numerator coefficients, highest power first.
    pub num: Vec<f64>,
    /// Denominator coefficients, highest power first (leading coefficient 1).
    pub den: Vec<f64>,
}

impl TransferFunction {
    /// Build N/D (highest power first). Leading zeros are stripped, the denominator is made
    /// monic. Errors: empty or non-finite coefficients, zero denominator, improper (deg N > deg D).
    pub fn new(num: Vec<f64>, den: Vec<f64>) -> Result<Self, LtiError> {
        if num.is_empty() || den.is_empty() {
            return Err(LtiError::EmptyPolynomial);
        }
        if !all_finite(&num) || !all_finite(&den) {
            return Err(LtiError::NonFinite);
        }
        let den = poly::strip_leading_zeros(&den);
        if den[0] == 0.0 {
            return Err(LtiError::ZeroDenominator);
        }
        let num = poly::strip_leading_zeros(&num);
        let (nd, dd) = (num.len() - 1, den.len() - 1);
        if num[0] != 0.0 && nd > dd {
            return Err(LtiError::Improper {
                num_degree: nd,
                den_degree: dd,
            });
        }
        let lead = den[0];
        let num: Vec<f64> = num.iter().map(|x| x / lead).collect();
        let den: Vec<f64> = den.iter().map(|x| x / lead).collect();
        if !all_finite(&num) || !all_finite(&den) {
            return Err(LtiError::NonFinite);
        }
        Ok(TransferFunction { num, den })
    }

    /// A static gain k.
    pub fn gain(k: f64) -> Result<Self, LtiError> {
        Self::new(vec![k], vec![1.0])
    }

    /// Order (degree of the denominator).
    pub fn order(&self) -> usize {
        self.den.len().saturating_sub(1)
    }

    /// deg D - deg N (a zero numerator counts as relative degree = order).
    pub fn relative_degree(&self) -> usize {
        if self.num.iter().all(|&x| x == 0.0) {
            return self.order();
        }
        self.order() - (self.num.len() - 1)
    }

    /// Numerator padded with leading zeros to the denominator's length.
    /// (Fields are public, so a hand-built value may be empty: it then reads as 0.)
    pub fn num_padded(&self) -> Vec<f64> {
        let len = self.den.len().max(self.num.len()).max(1);
        let mut v = vec![0.0; len - self.num.len()];
        v.extend_from_slice(&self.num);
        v
    }

    /// G(s). For |s| > 1 the reversed polynomials are used (evaluation in 1/s), which keeps
    /// high frequencies free of overflow and cancellation.
    pub fn eval(&self, s: Complex<f64>) -> Complex<f64> {
        // |jω| = |ω| exactly (what hypot returns), without the hypot call on the sweeps' path.
        let mag = if s.re == 0.0 { s.im.abs() } else { s.norm() };
        // Horner step acc·x + c for a purely imaginary x = jv: (−q v + c) + j p v, the same
        // floating-point operations the general complex product performs once its zero terms
        // (p·0, q·0) are dropped, so finite results are unchanged.
        let imag_horner = |p: &[f64], v: f64, rev: bool| {
            let step = |acc: Complex<f64>, c: f64| Complex::new(-(acc.im * v) + c, acc.re * v);
            if rev {
                p.iter()
                    .rev()
                    .fold(Complex::new(0.0, 0.0), |acc, &c| step(acc, c))
            } else {
                p.iter()
                    .fold(Complex::new(0.0, 0.0), |acc, &c| step(acc, c))
            }
        };
        if mag <= 1.0 {
            if s.re == 0.0 {
                return imag_horner(&self.num, s.im, false) / imag_horner(&self.den, s.im, false);
            }
            return poly::polyval(&self.num, s) / poly::polyval(&self.den, s);
        }
        // N(s)/D(s) = s^(dn - dd) * Nr(1/s) / Dr(1/s) with Nr, Dr the reversed polynomials.
        // Horner over the reversed coefficients in place: no allocation per evaluation (the
        // frequency sweeps of the analysis call this tens of thousands of times).
        let inv = s.inv();
        let horner_rev = |p: &[f64]| {
            p.iter()
                .rev()
                .fold(Complex::new(0.0, 0.0), |acc, &c| acc * inv + c)
        };
        let ratio = if inv.re == 0.0 {
            imag_horner(&self.num, inv.im, true) / imag_horner(&self.den, inv.im, true)
        } else {
            horner_rev(&self.num) / horner_rev(&self.den)
        };
        let excess = self.den.len() as i32 - self.num.len() as i32;
        ratio * inv.powi(excess)
    }

    /// G(jω).
    pub fn freq_response(&self, w: f64) -> Complex<f64> {
        self.eval(c(0.0, w))
    }

    /// G(jω) for every ω of `omega`, appended to `out`: the values [`Self::freq_response`]
    /// returns, by the same floating-point operations, computed four frequencies at a time
    /// where the four take the same branch of [`Self::eval`] (|ω| ≤ 1 or > 1), so their
    /// independent Horner chains overlap in the pipeline instead of running one after the other.
    pub fn freq_response_into(&self, omega: &[f64], out: &mut Vec<Complex<f64>>) {
        out.reserve(omega.len());
        // The Horner step of `eval` for a purely imaginary point jv, lane by lane.
        fn horner4(p: &[f64], v: [f64; 4], rev: bool) -> [Complex<f64>; 4] {
            let (mut re, mut im) = ([0.0f64; 4], [0.0f64; 4]);
            let mut step = |c: f64| {
                for l in 0..4 {
                    let (r, i) = (re[l], im[l]);
                    re[l] = -(i * v[l]) + c;
                    im[l] = r * v[l];
                }
            };
            if rev {
                p.iter().rev().for_each(|&c| step(c));
            } else {
                p.iter().for_each(|&c| step(c));
            }
            [0, 1, 2, 3].map(|l| Complex::new(re[l], im[l]))
        }
        let excess = self.den.len() as i32 - self.num.len() as i32;
        let mut chunks = omega.chunks_exact(4);
        for w in &mut chunks {
            let w = [w[0], w[1], w[2], w[3]];
            let low = w.map(|x| x.abs() <= 1.0);
            if low.iter().all(|&b| b) {
                let (n, d) = (horner4(&self.num, w, false), horner4(&self.den, w, false));
                out.extend((0..4).map(|l| n[l] / d[l]));
            } else if low.iter().all(|&b| !b) {
                let inv = w.map(|x| c(0.0, x).inv());
                if inv.iter().all(|z| z.re == 0.0) {
                    let v = inv.map(|z| z.im);
                    let (n, d) = (horner4(&self.num, v, true), horner4(&self.den, v, true));
                    out.extend((0..4).map(|l| (n[l] / d[l]) * inv[l].powi(excess)));
                } else {
                    out.extend(w.iter().map(|&x| self.freq_response(x)));
                }
            } else {
                out.extend(w.iter().map(|&x| self.freq_response(x)));
            }
        }
        out.extend(chunks.remainder().iter().map(|&x| self.freq_response(x)));
    }

    /// G(0); ±infinity (or NaN for 0/0) if the origin is a pole.
    pub fn dc_gain(&self) -> f64 {
        let n0 = *self.num.last().unwrap_or(&0.0);
        let d0 = *self.den.last().unwrap_or(&1.0);
        n0 / d0
    }

    /// Gain at s -> infinity (the feedthrough D).
    pub fn high_frequency_gain(&self) -> f64 {
        if self.num.len() == self.den.len() && !self.num.is_empty() {
            self.num[0] / self.den[0]
        } else {
            0.0
        }
    }

    /// Poles (roots of D).
    pub fn poles(&self) -> Vec<Complex<f64>> {
        poly::roots(&self.den).unwrap_or_default()
    }

    /// Zeros (roots of N).
    pub fn zeros(&self) -> Vec<Complex<f64>> {
        poly::roots(&self.num).unwrap_or_default()
    }

    /// All poles strictly in the open left half-plane.
    pub fn is_stable(&self) -> bool {
        self.poles().iter().all(|p| p.re < 0.0)
    }

    /// Series connection self * other.
    pub fn series(&self, other: &TransferFunction) -> TransferFunction {
        TransferFunction {
            num: poly::polymul(&self.num, &other.num),
            den: poly::polymul(&self.den, &other.den),
        }
    }

    /// k * G.
    pub fn scale(&self, k: f64) -> TransferFunction {
        TransferFunction {
            num: self.num.iter().map(|x| x * k).collect(),
            den: self.den.clone(),
        }
    }

    /// Balanced controllable-canonical realisation: companion A, then one exact power-of-two
    /// diagonal similarity on [[A, B], [C, 0]] that equalises row and column norms of A and
    /// shares the gain between B and C (for 1e7/(s+15): B = 4096, C ≈ 2441 instead of 1, 1e7).
    pub fn to_state_space(&self) -> StateSpace {
        let n = self.order();
        let np = self.num_padded();
        let lead = self.den.first().copied().unwrap_or(1.0);
        let d = np[0] / lead;
        if n == 0 {
            return StateSpace {
                a: DMatrix::zeros(0, 0),
                b: DMatrix::zeros(0, 1),
                c: DMatrix::zeros(1, 0),
                d: DMatrix::from_element(1, 1, d),
            };
        }
        // Strictly proper remainder r = N - d D (degree < n).
        let r: Vec<f64> = (1..=n).map(|i| np[i] - d * self.den[i]).collect();
        let mut aug = DMatrix::<f64>::zeros(n + 1, n + 1);
        for j in 0..n {
            aug[(0, j)] = -self.den[j + 1];
        }
        for i in 1..n {
            aug[(i, i - 1)] = 1.0;
        }
        aug[(0, n)] = 1.0; // B = e1
        for j in 0..n {
            aug[(n, j)] = r[j]; // C
        }
        // The (n, n) entry (D) is invariant under the diagonal similarity; leave it zero here.
        poly::balance_in_place(&mut aug);
        StateSpace {
            a: aug.view((0, 0), (n, n)).into_owned(),
            b: aug.view((0, n), (n, 1)).into_owned(),
            c: aug.view((n, 0), (1, n)).into_owned(),
            d: DMatrix::from_element(1, 1, d),
        }
    }

    /// Exact ZOH discretisation as an allocation-free SISO stepper.
    pub fn discretize_zoh(&self, dt: f64) -> Result<SisoDiscrete, LtiError> {
        SisoDiscrete::from_discrete(&self.to_state_space().discretize_zoh(dt)?)
    }

    /// Tustin (optionally pre-warped at `prewarp_w` rad/s) as an allocation-free SISO stepper.
    pub fn discretize_tustin(
        &self,
        dt: f64,
        prewarp_w: Option<f64>,
    ) -> Result<SisoDiscrete, LtiError> {
        SisoDiscrete::from_discrete(&self.to_state_space().discretize_tustin(dt, prewarp_w)?)
    }
}

impl fmt::Display for TransferFunction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fn p(v: &[f64]) -> String {
            let n = v.len();
            let terms: Vec<String> = v
                .iter()
                .enumerate()
                .filter(|(_, &c)| c != 0.0)
                .map(|(i, &c)| match n - 1 - i {
                    0 => format!("{c:.4e}"),
                    1 => format!("{c:.4e} s"),
                    k => format!("{c:.4e} s^{k}"),
                })
                .collect();
            if terms.is_empty() {
                "0".into()
            } else {
                terms.join(" + ")
            }
        }
        write!(f, "({}) / ({})", p(&self.num), p(&self.den))
    }
}

// ------------------------------------------------------------------------------------------------
// State space
// ------------------------------------------------------------------------------------------------

/// Continuous-time state space ẋ = A x + B u, y = C x + D u.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    /// A (n x n).
    pub a: DMatrix<f64>,
    /// B (n x m).
    pub b: DMatrix<f64>,
    /// C (p x n).
    pub c: DMatrix<f64>,
    /// D (p x m).
    pub d: DMatrix<f64>,
}

impl StateSpace {
    /// Check shapes (A n×n, B n×m, C p×n, D p×m) and finiteness.
    pub fn new(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        d: DMatrix<f64>,
    ) -> Result<Self, LtiError> {
        let n = a.nrows();
        if a.ncols() != n {
            return Err(LtiError::Dimension(format!(
                "A is {}x{}",
                a.nrows(),
                a.ncols()
            )));
        }
        if b.nrows() != n {
            return Err(LtiError::Dimension(format!(
                "B has {} rows, A has {n}",
                b.nrows()
            )));
        }
        if c.ncols() != n {
            return Err(LtiError::Dimension(format!(
                "C has {} columns, A has {n}",
                c.ncols()
            )));
        }
        if d.nrows() != c.nrows() || d.ncols() != b.ncols() {
            return Err(LtiError::Dimension(format!(
                "D is {}x{}, expected {}x{}",
                d.nrows(),
                d.ncols(),
                c.nrows(),
                b.ncols()
            )));
        }
        for m in [&a, &b, &c, &d] {
            if !m.iter().all(|x| x.is_finite()) {
                return Err(LtiError::NonFinite);
            }
        }
        Ok(StateSpace { a, b, c, d })
    }

    /// n, the number of states.
    pub fn n_states(&self) -> usize {
        self.a.nrows()
    }
    /// m, the number of inputs.
    pub fn n_inputs(&self) -> usize {
        self.b.ncols()
    }
    /// p, the number of outputs.
    pub fn n_outputs(&self) -> usize {
        self.c.nrows()
    }

    /// G(s) = C (sI - A)^-1 B + D; entries are NaN if s is an eigenvalue of A.
    pub fn eval(&self, s: Complex<f64>) -> DMatrix<Complex<f64>> {
        let n = self.n_states();
        let (p, m) = (self.n_outputs(), self.n_inputs());
        let dc = self.d.map(|x| c(x, 0.0));
        if n == 0 {
            return dc;
        }
        let mut si_a = self.a.map(|x| c(-x, 0.0));
        for i in 0..n {
            si_a[(i, i)] += s;
        }
        let bc = self.b.map(|x| c(x, 0.0));
        match si_a.lu().solve(&bc) {
            Some(x) => self.c.map(|v| c(v, 0.0)) * x + dc,
            None => DMatrix::from_element(p, m, c(f64::NAN, f64::NAN)),
        }
    }

    /// G(jω).
    pub fn freq_response(&self, w: f64) -> DMatrix<Complex<f64>> {
        self.eval(c(0.0, w))
    }

    /// G(0) = D - C A^-1 B; `None` if A is singular.
    pub fn dc_gain(&self) -> Option<DMatrix<f64>> {
        if self.n_states() == 0 {
            return Some(self.d.clone());
        }
        let x = self.a.clone().lu().solve(&self.b)?;
        Some(&self.d - &self.c * x)
    }

    /// Eigenvalues of A (after exact balancing).
    pub fn poles(&self) -> Vec<Complex<f64>> {
        eigenvalues_real(&self.a).unwrap_or_default()
    }

    /// All poles in the open left half-plane.
    pub fn is_stable(&self) -> bool {
        match eigenvalues_real(&self.a) {
            Ok(p) => p.iter().all(|z| z.re < 0.0),
            Err(_) => false,
        }
    }

    /// Block-diagonal connection: the diagonal transfer matrix diag(G_1, ..., G_k).
    pub fn block_diag(systems: &[StateSpace]) -> Result<StateSpace, LtiError> {
        if systems.is_empty() {
            return Err(LtiError::Dimension("block_diag of no systems".into()));
        }
        let n: usize = systems.iter().map(|s| s.n_states()).sum();
        let m: usize = systems.iter().map(|s| s.n_inputs()).sum();
        let p: usize = systems.iter().map(|s| s.n_outputs()).sum();
        let mut a = DMatrix::zeros(n, n);
        let mut b = DMatrix::zeros(n, m);
        let mut cm = DMatrix::zeros(p, n);
        let mut d = DMatrix::zeros(p, m);
        let (mut i0, mut j0, mut k0) = (0, 0, 0);
        for s in systems {
            let (ni, mi, pi) = (s.n_states(), s.n_inputs(), s.n_outputs());
            a.view_mut((i0, i0), (ni, ni)).copy_from(&s.a);
            b.view_mut((i0, j0), (ni, mi)).copy_from(&s.b);
            cm.view_mut((k0, i0), (pi, ni)).copy_from(&s.c);
            d.view_mut((k0, j0), (pi, mi)).copy_from(&s.d);
            i0 += ni;
            j0 += mi;
            k0 += pi;
        }
        StateSpace::new(a, b, cm, d)
    }

    /// Exact zero-order-hold discretisation: exp([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]].
    /// The B block is rescaled by a power of two before the exponential (the top-right block
    /// is linear in B), so a huge gain does not inflate the Padé scaling.
    pub fn discretize_zoh(&self, dt: f64) -> Result<DiscreteStateSpace, LtiError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(LtiError::InvalidSampleTime(dt));
        }
        let (n, m) = (self.n_states(), self.n_inputs());
        if n == 0 {
            return Ok(DiscreteStateSpace {
                ad: DMatrix::zeros(0, 0),
                bd: DMatrix::zeros(0, m),
                c: self.c.clone(),
                d: self.d.clone(),
                dt,
            });
        }
        let a_norm = (self.a.abs() * dt).column_sum().max().max(1e-300);
        let b_norm = (self.b.abs() * dt).column_sum().max();
        let target = a_norm.max(1.0);
        let scale = if b_norm > 0.0 {
            2f64.powi((b_norm / target).log2().round() as i32)
        } else {
            1.0
        };
        let mut mtx = DMatrix::<f64>::zeros(n + m, n + m);
        mtx.view_mut((0, 0), (n, n)).copy_from(&(&self.a * dt));
        mtx.view_mut((0, n), (n, m))
            .copy_from(&(&self.b * (dt / scale)));
        let e = mtx.exp();
        let ad = e.view((0, 0), (n, n)).into_owned();
        let bd = e.view((0, n), (n, m)).into_owned() * scale;
        if !ad.iter().chain(bd.iter()).all(|x| x.is_finite()) {
            return Err(LtiError::NonFinite);
        }
        Ok(DiscreteStateSpace {
            ad,
            bd,
            c: self.c.clone(),
            d: self.d.clone(),
            dt,
        })
    }

    /// Bilinear (Tustin) discretisation s = (2/h)(z-1)/(z+1), with h = dt, or with pre-warping
    /// at ω (exact match of G at jω): h = 2 tan(ω dt/2)/ω. Realisation as scipy's `gbt`
    /// (alpha = 1/2): Ad = (I - Ah/2)^-1 (I + Ah/2), Bd = (I - Ah/2)^-1 B h, Cd = C (I - Ah/2)^-1,
    /// Dd = D + C Bd / 2.
    pub fn discretize_tustin(
        &self,
        dt: f64,
        prewarp_w: Option<f64>,
    ) -> Result<DiscreteStateSpace, LtiError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(LtiError::InvalidSampleTime(dt));
        }
        let h = match prewarp_w {
            None => dt,
            Some(w) => {
                if !(w.is_finite() && w > 0.0 && w * dt / 2.0 < std::f64::consts::FRAC_PI_2) {
                    return Err(LtiError::InvalidPrewarp(w));
                }
                2.0 * (w * dt / 2.0).tan() / w
            }
        };
        let n = self.n_states();
        if n == 0 {
            return Ok(DiscreteStateSpace {
                ad: DMatrix::zeros(0, 0),
                bd: DMatrix::zeros(0, self.n_inputs()),
                c: self.c.clone(),
                d: self.d.clone(),
                dt,
            });
        }
        let eye = DMatrix::<f64>::identity(n, n);
        let ima = &eye - &self.a * (h / 2.0);
        let lu = ima.clone().lu();
        let ad = lu
            .solve(&(&eye + &self.a * (h / 2.0)))
            .ok_or(LtiError::Singular("Tustin"))?;
        let bd = lu
            .solve(&(&self.b * h))
            .ok_or(LtiError::Singular("Tustin"))?;
        let cd_t = ima
            .transpose()
            .lu()
            .solve(&self.c.transpose())
            .ok_or(LtiError::Singular("Tustin"))?;
        let cd = cd_t.transpose();
        let dd = &self.d + (&self.c * &bd) * 0.5;
        Ok(DiscreteStateSpace {
            ad,
            bd,
            c: cd,
            d: dd,
            dt,
        })
    }
}

/// Eigenvalues of a real square matrix after exact balancing.
pub fn eigenvalues_real(a: &DMatrix<f64>) -> Result<Vec<Complex<f64>>, LtiError> {
    if a.nrows() == 0 {
        return Ok(Vec::new());
    }
    let mut m = a.clone();
    poly::balance_in_place(&mut m);
    // nalgebra's Schur iteration deflates only when a subdiagonal entry falls below `eps`
    // relative to its neighbours; with eps = f64::EPSILON it can stall on the network
    // closed loops (measured: about half of the x/y/z channel matrices of the star graph), so
    // relax the deflation tolerance step by step (1e-14 relative is far below the eigenvalue
    // condition numbers involved).
    for eps in SCHUR_EPS_LADDER {
        if let Some(schur) = Schur::try_new(m.clone(), eps, 10_000) {
            return Ok(schur.complex_eigenvalues().iter().copied().collect());
        }
    }
    // Last resort: a deterministic pseudo-random orthogonal similarity (a product of Householder
    // reflectors) leaves the spectrum unchanged but breaks the structure that stalls the shifts.
    let n = m.nrows();
    let mut seed: u64 = 0x9E37_79B9_7F4A_7C15;
    for _attempt in 0..4 {
        let mut q = DMatrix::<f64>::identity(n, n);
        for _ in 0..3 {
            let v = DVector::from_fn(n, |_, _| {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            });
            let h =
                DMatrix::<f64>::identity(n, n) - (&v * v.transpose()) * (2.0 / v.norm_squared());
            q = h * q;
        }
        let rotated = &q * &m * q.transpose();
        if let Some(schur) = Schur::try_new(rotated, 1e-13, 10_000) {
            return Ok(schur.complex_eigenvalues().iter().copied().collect());
        }
    }
    Err(LtiError::NoConvergence)
}

/// Eigenvalues of a complex square matrix (complex Schur form).
pub fn eigenvalues_complex(m: &DMatrix<Complex<f64>>) -> Result<Vec<Complex<f64>>, LtiError> {
    if m.nrows() == 0 {
        return Ok(Vec::new());
    }
    for eps in SCHUR_EPS_LADDER {
        if let Some(schur) = Schur::try_new(m.clone(), eps, 10_000) {
            let (_, t) = schur.unpack();
            return Ok((0..t.nrows()).map(|i| t[(i, i)]).collect());
        }
    }
    Err(LtiError::NoConvergence)
}

/// Deflation tolerances tried in turn by the eigenvalue routines.
const SCHUR_EPS_LADDER: [f64; 4] = [f64::EPSILON, 1e-14, 1e-13, 1e-12];

/// Frequency response indexed `[output][input][k]` (python-control layout) at `omega` rad/s.
pub fn frequency_response(sys: &StateSpace, omega: &[f64]) -> Vec<Vec<Vec<Complex<f64>>>> {
    let (p, m) = (sys.n_outputs(), sys.n_inputs());
    let mut out = vec![vec![Vec::with_capacity(omega.len()); m]; p];
    for &w in omega {
        let g = sys.freq_response(w);
        for (i, row) in out.iter_mut().enumerate() {
            for (j, col) in row.iter_mut().enumerate() {
                col.push(g[(i, j)]);
            }
        }
    }
    out
}

// ------------------------------------------------------------------------------------------------
// Discrete time
// ------------------------------------------------------------------------------------------------

/// Discrete-time state space `x[k+1] = Ad x[k] + Bd u[k]`, `y[k] = C x[k] + D u[k]`, period `dt` s.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteStateSpace {
    /// Ad (n x n).
    pub ad: DMatrix<f64>,
    /// Bd (n x m).
    pub bd: DMatrix<f64>,
    /// C (p x n).
    pub c: DMatrix<f64>,
    /// D (p x m).
    pub d: DMatrix<f64>,
    /// Sample period (s).
    pub dt: f64,
}

impl DiscreteStateSpace {
    /// Returns y = C x + D u, then advances x to Ad x + Bd u.
    pub fn step(&self, x: &mut DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        let y = &self.c * &*x + &self.d * u;
        let xn = &self.ad * &*x + &self.bd * u;
        *x = xn;
        y
    }

    /// Allocation-free step: writes y, uses `scratch` (length n) for the new state.
    pub fn step_into(
        &self,
        x: &mut DVector<f64>,
        u: &DVector<f64>,
        y: &mut DVector<f64>,
        scratch: &mut DVector<f64>,
    ) {
        y.gemv(1.0, &self.c, x, 0.0);
        y.gemv(1.0, &self.d, u, 1.0);
        scratch.gemv(1.0, &self.ad, x, 0.0);
        scratch.gemv(1.0, &self.bd, u, 1.0);
        x.copy_from(scratch);
    }

    /// H(z) = C (zI - Ad)^-1 Bd + D.
    pub fn eval_z(&self, z: Complex<f64>) -> DMatrix<Complex<f64>> {
        let ss = StateSpace {
            a: self.ad.clone(),
            b: self.bd.clone(),
            c: self.c.clone(),
            d: self.d.clone(),
        };
        ss.eval(z)
    }

    /// H(1) = C (I - Ad)^-1 Bd + D; `None` if a pole sits at z = 1.
    pub fn dc_gain(&self) -> Option<DMatrix<f64>> {
        let n = self.ad.nrows();
        if n == 0 {
            return Some(self.d.clone());
        }
        let ima = DMatrix::<f64>::identity(n, n) - &self.ad;
        let x = ima.lu().solve(&self.bd)?;
        Some(&self.c * x + &self.d)
    }
}

/// Largest state dimension of [`SisoDiscrete`].
pub const SISO_MAX_ORDER: usize = 8;

/// Allocation-free SISO discrete system (fixed arrays) for per-channel, per-agent stepping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SisoDiscrete {
    /// State dimension (≤ [`SISO_MAX_ORDER`]).
    pub n: usize,
    /// Ad, upper-left order x order used.
    pub ad: [[f64; SISO_MAX_ORDER]; SISO_MAX_ORDER],
    /// Bd, first `order` entries used.
    pub bd: [f64; SISO_MAX_ORDER],
    /// C, first `order` entries used.
    pub c: [f64; SISO_MAX_ORDER],
    /// D.
    pub d: f64,
    /// Sample period (s).
    pub dt: f64,
}

/// State of a [`SisoDiscrete`] (only the first `n` entries are used).
pub type SisoState = [f64; SISO_MAX_ORDER];

impl SisoDiscrete {
    /// From a 1×1 discrete system of order ≤ [`SISO_MAX_ORDER`].
    pub fn from_discrete(sys: &DiscreteStateSpace) -> Result<Self, LtiError> {
        let (p, m, n) = (sys.c.nrows(), sys.bd.ncols(), sys.ad.nrows());
        if p != 1 || m != 1 {
            return Err(LtiError::NotSiso {
                inputs: m,
                outputs: p,
            });
        }
        if n > SISO_MAX_ORDER {
            return Err(LtiError::OrderTooLarge {
                order: n,
                max: SISO_MAX_ORDER,
            });
        }
        let mut out = SisoDiscrete {
            n,
            ad: [[0.0; SISO_MAX_ORDER]; SISO_MAX_ORDER],
            bd: [0.0; SISO_MAX_ORDER],
            c: [0.0; SISO_MAX_ORDER],
            d: sys.d[(0, 0)],
            dt: sys.dt,
        };
        for i in 0..n {
            for j in 0..n {
                out.ad[i][j] = sys.ad[(i, j)];
            }
            out.bd[i] = sys.bd[(i, 0)];
            out.c[i] = sys.c[(0, i)];
        }
        Ok(out)
    }

    /// Returns y = C x + D u, then advances x.
    #[inline]
    pub fn step(&self, x: &mut SisoState, u: f64) -> f64 {
        let n = self.n;
        let mut y = self.d * u;
        let mut xn = [0.0; SISO_MAX_ORDER];
        for i in 0..n {
            y += self.c[i] * x[i];
            let row = &self.ad[i][..n];
            xn[i] = row
                .iter()
                .zip(&x[..n])
                .fold(self.bd[i] * u, |acc, (a, xj)| acc + a * xj);
        }
        *x = xn;
        y
    }

    /// Output y = C x + D u without advancing the state.
    pub fn output(&self, x: &SisoState, u: f64) -> f64 {
        (0..self.n).fold(self.d * u, |acc, i| acc + self.c[i] * x[i])
    }

    /// Equilibrium state for a constant input u: x = (I - Ad)^-1 Bd u (for a bumpless start).
    pub fn steady_state(&self, u: f64) -> Result<SisoState, LtiError> {
        let n = self.n;
        let mut x = [0.0; SISO_MAX_ORDER];
        if n == 0 {
            return Ok(x);
        }
        let ima = DMatrix::from_fn(n, n, |i, j| if i == j { 1.0 } else { 0.0 } - self.ad[i][j]);
        let rhs = DVector::from_fn(n, |i, _| self.bd[i] * u);
        let sol = ima
            .lu()
            .solve(&rhs)
            .ok_or(LtiError::Singular("steady state"))?;
        x[..n].copy_from_slice(sol.as_slice());
        Ok(x)
    }

    /// DC gain of the discrete system, C (I - Ad)^-1 Bd + D.
    pub fn dc_gain(&self) -> Result<f64, LtiError> {
        let x = self.steady_state(1.0)?;
        Ok(self.output(&x, 1.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn new_normalises_and_rejects() {
        let g = TransferFunction::new(vec![0.0, 2.0], vec![2.0, 4.0]).unwrap();
        assert_eq!(g.num, vec![1.0]);
        assert_eq!(g.den, vec![1.0, 2.0]);
        assert!(matches!(
            TransferFunction::new(vec![1.0, 0.0, 0.0], vec![1.0, 1.0]),
            Err(LtiError::Improper { .. })
        ));
        assert_eq!(
            TransferFunction::new(vec![1.0], vec![0.0, 0.0]),
            Err(LtiError::ZeroDenominator)
        );
        assert_eq!(
            TransferFunction::new(vec![f64::NAN], vec![1.0]),
            Err(LtiError::NonFinite)
        );
        assert_eq!(
            TransferFunction::new(vec![], vec![1.0]),
            Err(LtiError::EmptyPolynomial)
        );
    }

    /// The four-lane evaluation is `freq_response` bit for bit, on grids crossing ω = 1, with
    /// ω = 0, negative, huge and infinite frequencies and a remainder chunk.
    #[test]
    fn freq_response_into_is_freq_response() {
        let tfs = [
            TransferFunction::new(vec![1e7], vec![1.0, 15.0]).unwrap(),
            TransferFunction::new(vec![0.266e-13, 0.271e-4], vec![1.0, 0.00663, 0.368e-4]).unwrap(),
            TransferFunction::new(vec![3.0, 1.0], vec![1.0, 0.2, 1.0, 0.05, 0.3]).unwrap(),
            TransferFunction::new(vec![2.0, 0.0, 1.0], vec![1.0, 3.0, 3.0]).unwrap(),
            TransferFunction::gain(2.5).unwrap(),
        ];
        let mut omega: Vec<f64> = (0..203)
            .map(|k| 10f64.powf(-6.0 + 0.06 * k as f64))
            .collect();
        omega.extend([
            0.0,
            -0.5,
            -3.0,
            1.0,
            1e300,
            f64::INFINITY,
            0.999,
            1.001,
            7.0,
        ]);
        for g in &tfs {
            let mut out = Vec::new();
            g.freq_response_into(&omega, &mut out);
            assert_eq!(out.len(), omega.len());
            for (&w, z) in omega.iter().zip(&out) {
                let want = g.freq_response(w);
                let same =
                    |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
                assert!(
                    same(z.re, want.re) && same(z.im, want.im),
                    "{g} at {w}: {z} vs {want}"
                );
            }
        }
    }

    #[test]
    fn siso_stepper_matches_dmatrix_stepper() {
        let g = TransferFunction::new(vec![8e7, 16e7], vec![1.0, 100.0]).unwrap();
        let dss = g.to_state_space().discretize_zoh(1e-3).unwrap();
        let siso = SisoDiscrete::from_discrete(&dss).unwrap();
        let mut x1 = DVector::zeros(1);
        let mut x2 = [0.0; SISO_MAX_ORDER];
        for k in 0..50 {
            let u = (k as f64 * 0.3).sin();
            let y1 = dss.step(&mut x1, &DVector::from_element(1, u))[0];
            let y2 = siso.step(&mut x2, u);
            assert!((y1 - y2).abs() <= 1e-12 * y1.abs().max(1.0));
        }
    }
}
