//! MIMO property tests by a Hermitian eigenvalue sweep (NI_THEORY §1.3 item 2): λ_min of
//! j(G − G*) (NI/SNI) and of G + G* (passivity) on an adaptive log grid from 1e-3·ω_min(poles)
//! to 1e3·ω_max(poles), refined by golden-section search around every local minimum, judged
//! with a tolerance RELATIVE to ‖G(jω)‖ (j(G − G*) ~ 1/ω³ is tiny at high ω).
//!
//! The NI-lemma LMI (Clarabel) is not available in this build (no BLAS/LAPACK); the strict LMI
//! would be the wrong SNI test anyway (§1.2), so the sweep is the MIMO method here.

use super::{Method, NiReport, Property};
use crate::lti::StateSpace;
use nalgebra::{Complex, DMatrix, SymmetricEigen};

/// Sweep settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepOptions {
    /// Grid density (log-spaced points per decade).
    pub points_per_decade: usize,
    /// Decades below the smallest pole/zero magnitude where the grid starts.
    pub decades_below: f64,
    /// Decades above the largest where it ends.
    pub decades_above: f64,
    /// Relative tolerance on λ_min / ‖G‖_F.
    pub rel_tol: f64,
}

impl Default for SweepOptions {
    fn default() -> Self {
        SweepOptions {
            points_per_decade: 40,
            decades_below: 3.0,
            decades_above: 3.0,
            rel_tol: 1e-9,
        }
    }
}

#[derive(Clone, Copy)]
enum Which {
    Ni,
    Pr,
}

/// How G(jω) is evaluated in the sweep: the full state space, or, when the transfer matrix is
/// diagonal (every state reaches exactly one input/output pair, D diagonal), one SISO block per
/// channel. For a diagonal G, j(G − G*) = diag(−2 Im g_k) and G + G* = diag(2 Re g_k), so λ_min
/// is the smallest diagonal entry: no m×m Hermitian eigen-solver and no (Σ n_k)-state complex
/// LU per frequency (a 6-channel network: six 1- or 2-state solves instead of one 12-state LU
/// plus a 6×6 complex EVD).
enum Evaluator<'a> {
    Full(&'a StateSpace),
    Diagonal(Vec<Block>),
}

impl<'a> Evaluator<'a> {
    fn new(sys: &'a StateSpace) -> Evaluator<'a> {
        match diagonal_blocks(sys) {
            Some(b) => Evaluator::Diagonal(b.iter().map(Block::of).collect()),
            None => Evaluator::Full(sys),
        }
    }
}

/// Largest SISO block solved in place by [`siso_block_response`].
const BLOCK_MAX: usize = 4;

/// A SISO block of at most [`BLOCK_MAX`] states copied into fixed arrays, so the per-frequency
/// solve reads no matrix through bounds-checked indexing; a larger block keeps its state space.
#[derive(Debug, Clone)]
struct Block {
    n: usize,
    big: Option<StateSpace>,
    a: [[f64; BLOCK_MAX]; BLOCK_MAX],
    b: [f64; BLOCK_MAX],
    c: [f64; BLOCK_MAX],
    d: f64,
}

impl Block {
    fn of(sys: &StateSpace) -> Block {
        let n = sys.n_states();
        let mut blk = Block {
            n,
            big: (n > BLOCK_MAX).then(|| sys.clone()),
            a: [[0.0; BLOCK_MAX]; BLOCK_MAX],
            b: [0.0; BLOCK_MAX],
            c: [0.0; BLOCK_MAX],
            d: sys.d[(0, 0)],
        };
        for i in 0..n.min(BLOCK_MAX) {
            for j in 0..n.min(BLOCK_MAX) {
                blk.a[i][j] = sys.a[(i, j)];
            }
            blk.b[i] = sys.b[(i, 0)];
            blk.c[i] = sys.c[(0, i)];
        }
        blk
    }
}

/// Poles of a system and whether they are all in Re s < 0 ([`StateSpace::poles`] and
/// [`StateSpace::is_stable`] from one eigenvalue computation), for callers that test the same
/// system several times.
#[derive(Debug, Clone)]
pub struct Poles {
    /// Eigenvalues of A (empty if the iteration failed).
    pub poles: Vec<Complex<f64>>,
    /// All eigenvalues of A in the open left half-plane (false if the iteration failed).
    pub stable: bool,
}

impl Poles {
    /// Eigenvalues of `sys.a`, once.
    pub fn of(sys: &StateSpace) -> Poles {
        match crate::lti::eigenvalues_real(&sys.a) {
            Ok(p) => Poles {
                stable: p.iter().all(|z| z.re < 0.0),
                poles: p,
            },
            Err(_) => Poles {
                poles: Vec::new(),
                stable: false,
            },
        }
    }
}

/// The SISO blocks of a system whose transfer matrix is diagonal, or None. States are grouped
/// by reachability through A from the inputs/outputs they couple to: channel k's block holds
/// the states connected to B[:, k] or C[k, :]; a state connected to two channels, an off-diagonal
/// D entry or a non-square system means "not diagonal". States coupled to no channel do not
/// affect G(jω) and are left out.
#[allow(
    clippy::needless_range_loop,
    reason = "row and column indices of A read like the graph search over its sparsity"
)]
fn diagonal_blocks(sys: &StateSpace) -> Option<Vec<StateSpace>> {
    let (n, m) = (sys.n_states(), sys.n_inputs());
    if m != sys.n_outputs() || m < 2 {
        return None;
    }
    if (0..m).any(|i| (0..m).any(|j| i != j && sys.d[(i, j)] != 0.0)) {
        return None;
    }
    let mut owner: Vec<Option<usize>> = vec![None; n];
    for k in 0..m {
        let mut stack: Vec<usize> = (0..n)
            .filter(|&s| sys.b[(s, k)] != 0.0 || sys.c[(k, s)] != 0.0)
            .collect();
        while let Some(s) = stack.pop() {
            match owner[s] {
                Some(o) if o == k => continue,
                Some(_) => return None,
                None => owner[s] = Some(k),
            }
            for t in 0..n {
                if (sys.a[(s, t)] != 0.0 || sys.a[(t, s)] != 0.0) && owner[t] != Some(k) {
                    stack.push(t);
                }
            }
        }
    }
    (0..m)
        .map(|k| {
            let idx: Vec<usize> = (0..n).filter(|&s| owner[s] == Some(k)).collect();
            let q = idx.len();
            StateSpace::new(
                DMatrix::from_fn(q, q, |i, j| sys.a[(idx[i], idx[j])]),
                DMatrix::from_fn(q, 1, |i, _| sys.b[(idx[i], k)]),
                DMatrix::from_fn(1, q, |_, j| sys.c[(k, idx[j])]),
                DMatrix::from_element(1, 1, sys.d[(k, k)]),
            )
            .ok()
        })
        .collect()
}

/// g(jω) = c (jωI − a)⁻¹ b + d of a single-input single-output block of up to
/// [`BLOCK_MAX`] states: Gaussian elimination with partial pivoting on a stack array (no
/// allocation per frequency), its size a constant so the loops unroll. Larger blocks go
/// through [`StateSpace::freq_response`].
fn siso_block_response(blk: &Block, w: f64) -> Complex<f64> {
    if let Some(sys) = &blk.big {
        return sys.freq_response(w)[(0, 0)];
    }
    match blk.n {
        0 => Complex::new(blk.d, 0.0),
        1 => solve_block::<1>(blk, w),
        2 => solve_block::<2>(blk, w),
        3 => solve_block::<3>(blk, w),
        _ => solve_block::<4>(blk, w),
    }
}

fn solve_block<const N: usize>(blk: &Block, w: f64) -> Complex<f64> {
    let zero = Complex::new(0.0, 0.0);
    let mut m = [[zero; N]; N];
    let mut x = [zero; N];
    for (i, (row, xi)) in m.iter_mut().zip(x.iter_mut()).enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = Complex::new(-blk.a[i][j], if i == j { w } else { 0.0 });
        }
        *xi = Complex::new(blk.b[i], 0.0);
    }
    for col in 0..N {
        let p = (col..N)
            .max_by(|&r, &q| m[r][col].norm_sqr().total_cmp(&m[q][col].norm_sqr()))
            .unwrap_or(col);
        if m[p][col] == zero {
            // jω is an eigenvalue of a: the same NaN the full evaluation returns.
            return Complex::new(f64::NAN, f64::NAN);
        }
        m.swap(col, p);
        x.swap(col, p);
        let (pivot_rows, rest) = m.split_at_mut(col + 1);
        let prow = &pivot_rows[col];
        for (r, row) in rest.iter_mut().enumerate() {
            let f = row[col] / prow[col];
            for (v, &pv) in row[col..].iter_mut().zip(&prow[col..]) {
                *v -= f * pv;
            }
            let v = x[col];
            x[col + 1 + r] -= f * v;
        }
    }
    for i in (0..N).rev() {
        let mut acc = x[i];
        for j in i + 1..N {
            acc -= m[i][j] * x[j];
        }
        x[i] = acc / m[i][i];
    }
    (0..N).fold(Complex::new(blk.d, 0.0), |acc, j| acc + x[j] * blk.c[j])
}

/// (λ_min raw, λ_min / ‖G‖_F) of j(G − G*) or G + G* at ω.
fn lambda_min(ev: &Evaluator, w: f64, which: Which) -> (f64, f64) {
    let sys = match ev {
        Evaluator::Full(sys) => sys,
        Evaluator::Diagonal(blocks) => {
            let mut lmin = f64::INFINITY;
            let mut sq = 0.0;
            for b in blocks {
                let g = siso_block_response(b, w);
                // The diagonal entry of j(G − G*) resp. G + G* for this channel.
                let l = match which {
                    Which::Ni => -2.0 * g.im,
                    Which::Pr => 2.0 * g.re,
                };
                lmin = lmin.min(l);
                sq += g.norm_sqr();
            }
            return (lmin, lmin / sq.sqrt().max(1e-300));
        }
    };
    let g = sys.freq_response(w);
    let gh = g.adjoint();
    let h: DMatrix<Complex<f64>> = match which {
        Which::Ni => (&g - &gh) * Complex::new(0.0, 1.0),
        Which::Pr => &g + &gh,
    };
    // Force exact Hermitian symmetry against rounding before the Hermitian EVD.
    let h = (&h + h.adjoint()) * Complex::new(0.5, 0.0);
    let ev = SymmetricEigen::new(h).eigenvalues;
    let lmin = ev.iter().copied().fold(f64::INFINITY, f64::min);
    let scale = g
        .iter()
        .map(|z| z.norm_sqr())
        .sum::<f64>()
        .sqrt()
        .max(1e-300);
    (lmin, lmin / scale)
}

/// Frequency band from the poles of A.
pub fn pole_band(sys: &StateSpace, opts: &SweepOptions) -> (f64, f64) {
    pole_band_of(&sys.poles(), opts)
}

/// [`pole_band`] from poles already computed.
pub fn pole_band_of(poles: &[Complex<f64>], opts: &SweepOptions) -> (f64, f64) {
    let mags: Vec<f64> = poles
        .iter()
        .map(|p| p.norm())
        .filter(|&m| m > 0.0)
        .collect();
    let lo = mags.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = mags.iter().copied().fold(0.0, f64::max);
    let (lo, hi) = if lo.is_finite() && hi > 0.0 {
        (lo, hi)
    } else {
        (1.0, 1.0)
    };
    (
        lo * 10f64.powf(-opts.decades_below),
        hi * 10f64.powf(opts.decades_above),
    )
}

struct SweepMin {
    w: f64,
    raw: f64,
    rel: f64,
    evaluations: usize,
}

fn sweep_min(ev: &Evaluator, poles: &Poles, which: Which, opts: &SweepOptions) -> SweepMin {
    let (lo, hi) = pole_band_of(&poles.poles, opts);
    let decades = (hi / lo).log10().max(1.0);
    let n = ((decades * opts.points_per_decade as f64).ceil() as usize).max(16);
    let (l0, l1) = (lo.ln(), hi.ln());
    let ws: Vec<f64> = (0..n)
        .map(|k| (l0 + (l1 - l0) * k as f64 / (n - 1) as f64).exp())
        .collect();
    let vals: Vec<(f64, f64)> = ws.iter().map(|&w| lambda_min(ev, w, which)).collect();
    let mut evaluations = n;
    let mut best = SweepMin {
        w: ws[0],
        raw: vals[0].0,
        rel: vals[0].1,
        evaluations: 0,
    };
    for (k, (&w, &(raw, rel))) in ws.iter().zip(vals.iter()).enumerate() {
        if rel < best.rel {
            best = SweepMin {
                w,
                raw,
                rel,
                evaluations: 0,
            };
        }
        // Refine every interior local minimum of the relative measure.
        let interior = k > 0 && k + 1 < n;
        if interior && rel <= vals[k - 1].1 && rel <= vals[k + 1].1 {
            let (mut a, mut b) = (ws[k - 1].ln(), ws[k + 1].ln());
            let gr = 0.5 * (5f64.sqrt() - 1.0);
            let mut x1 = b - gr * (b - a);
            let mut x2 = a + gr * (b - a);
            let mut f1 = lambda_min(ev, x1.exp(), which).1;
            let mut f2 = lambda_min(ev, x2.exp(), which).1;
            evaluations += 2;
            for _ in 0..50 {
                if f1 < f2 {
                    b = x2;
                    x2 = x1;
                    f2 = f1;
                    x1 = b - gr * (b - a);
                    f1 = lambda_min(ev, x1.exp(), which).1;
                } else {
                    a = x1;
                    x1 = x2;
                    f1 = f2;
                    x2 = a + gr * (b - a);
                    f2 = lambda_min(ev, x2.exp(), which).1;
                }
                evaluations += 1;
            }
            let wm = if f1 < f2 { x1.exp() } else { x2.exp() };
            let (raw_m, rel_m) = lambda_min(ev, wm, which);
            evaluations += 1;
            if rel_m < best.rel {
                best = SweepMin {
                    w: wm,
                    raw: raw_m,
                    rel: rel_m,
                    evaluations: 0,
                };
            }
        }
    }
    best.evaluations = evaluations;
    best
}

/// NI and SNI of a square MIMO system by the sweep. Requires a stable A (RH∞); for systems
/// with imaginary-axis poles use the SISO test per channel.
pub fn sweep_ni(sys: &StateSpace, opts: &SweepOptions) -> (NiReport, NiReport) {
    sweep_ni_of(sys, &Poles::of(sys), opts)
}

/// [`sweep_ni`] with the poles of `sys` already computed.
pub fn sweep_ni_of(sys: &StateSpace, poles: &Poles, opts: &SweepOptions) -> (NiReport, NiReport) {
    let square = sys.n_inputs() == sys.n_outputs();
    let stable = poles.stable;
    let dsym = (&sys.d - sys.d.transpose()).abs().max() <= 1e-12 * sys.d.abs().max().max(1.0);
    let m = sweep_min(&Evaluator::new(sys), poles, Which::Ni, opts);
    let ni = square && stable && dsym && m.rel >= -opts.rel_tol;
    let sni = ni && m.rel > opts.rel_tol;
    let mut why = Vec::new();
    if !square {
        why.push("not square".to_string());
    }
    if !stable {
        why.push("not stable: sweep needs RH∞".into());
    }
    if !dsym {
        why.push("D ≠ Dᵀ".into());
    }
    let detail = format!(
        "{}min λ(j(G−G*))/‖G‖ = {:.3e} at ω = {:.4e} ({} evaluations, rel tol {:.0e})",
        if why.is_empty() {
            String::new()
        } else {
            why.join("; ") + "; "
        },
        m.rel,
        m.w,
        m.evaluations,
        opts.rel_tol
    );
    let mk = |p, v| NiReport {
        property: p,
        verdict: v,
        worst_omega: m.w,
        min_eig: m.raw,
        min_rel: m.rel,
        method: Method::FrequencySweep,
        closed_form: None,
        detail: detail.clone(),
    };
    (
        mk(Property::NegativeImaginary, ni),
        mk(Property::StrictlyNegativeImaginary, sni),
    )
}

/// Passive (G + G* ≥ 0) and strictly passive (> 0 on the band) by the sweep.
pub fn sweep_passive(sys: &StateSpace, opts: &SweepOptions) -> (NiReport, NiReport) {
    sweep_passive_of(sys, &Poles::of(sys), opts)
}

/// [`sweep_passive`] with the poles of `sys` already computed.
pub fn sweep_passive_of(
    sys: &StateSpace,
    poles: &Poles,
    opts: &SweepOptions,
) -> (NiReport, NiReport) {
    let square = sys.n_inputs() == sys.n_outputs();
    let stable = poles.stable;
    let ev = Evaluator::new(sys);
    let m = sweep_min(&ev, poles, Which::Pr, opts);
    // λ_min(G(0) + G(0)*) as well: the paper's strict passivity includes ω = 0.
    let (raw0, rel0) = lambda_min(&ev, 0.0, Which::Pr);
    let (w, raw, rel) = if rel0 < m.rel {
        (0.0, raw0, rel0)
    } else {
        (m.w, m.raw, m.rel)
    };
    let pr = square && stable && rel >= -opts.rel_tol;
    let sp = pr && rel > opts.rel_tol;
    let detail = format!(
        "{}min λ(G+G*)/‖G‖ = {:.3e} at ω = {:.4e} ({} evaluations)",
        if stable { "" } else { "not stable; " },
        rel,
        w,
        m.evaluations + 1
    );
    let mk = |p, v| NiReport {
        property: p,
        verdict: v,
        worst_omega: w,
        min_eig: raw,
        min_rel: rel,
        method: Method::FrequencySweep,
        closed_form: None,
        detail: detail.clone(),
    };
    (mk(Property::Passive, pr), mk(Property::StrictlyPassive, sp))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::paper;

    fn block_diag(tfs: &[crate::lti::TransferFunction]) -> StateSpace {
        StateSpace::block_diag(&tfs.iter().map(|g| g.to_state_space()).collect::<Vec<_>>()).unwrap()
    }

    fn log_grid() -> Vec<f64> {
        (0..121)
            .map(|k| 10f64.powf(-6.0 + 0.1 * k as f64))
            .collect()
    }

    /// The per-channel evaluator gives the full evaluator's λ_min (a 6×6 Hermitian EVD of the
    /// 12- or 9-state response) to rounding, for Σ and Σc, NI and PR, over 12 decades.
    #[test]
    fn diagonal_evaluator_matches_the_full_evd() {
        for sys in [
            block_diag(&paper::plant()),
            block_diag(&paper::controller()),
        ] {
            let blocks = diagonal_blocks(&sys).expect("block diagonal");
            assert_eq!(blocks.len(), 6);
            let (full, diag) = (
                Evaluator::Full(&sys),
                Evaluator::Diagonal(blocks.iter().map(Block::of).collect()),
            );
            for w in log_grid() {
                for which in [Which::Ni, Which::Pr] {
                    let (a, ar) = lambda_min(&full, w, which);
                    let (b, br) = lambda_min(&diag, w, which);
                    let scale = a.abs().max(1e-300);
                    assert!(
                        (a - b).abs() <= 1e-9 * scale,
                        "w = {w}: full {a:e}, diagonal {b:e}"
                    );
                    assert!(
                        (ar - br).abs() <= 1e-9 * ar.abs().max(1e-300),
                        "w = {w}: rel {ar:e} vs {br:e}"
                    );
                }
            }
        }
    }

    /// The stack solver against the nalgebra LU path for 1..4-state blocks, including a
    /// lightly damped 4th-order one, and the NaN at a pole on the axis.
    #[test]
    fn siso_block_response_matches_freq_response() {
        let tfs = [
            crate::lti::TransferFunction::new(vec![2.0], vec![1.0, 3.0]).unwrap(),
            crate::lti::TransferFunction::new(vec![1.0, 0.5, 2.0], vec![1.0, 0.01, 4.0]).unwrap(),
            crate::lti::TransferFunction::new(vec![3.0, 1.0], vec![1.0, 0.2, 1.0, 0.05, 0.3])
                .unwrap(),
        ];
        for g in &tfs {
            let ss = g.to_state_space();
            for w in log_grid() {
                let a = ss.freq_response(w)[(0, 0)];
                let b = siso_block_response(&Block::of(&ss), w);
                assert!(
                    (a - b).norm() <= 1e-12 * a.norm().max(1e-300),
                    "{g}: w = {w}: {a} vs {b}"
                );
            }
        }
        let osc = crate::lti::TransferFunction::new(vec![1.0], vec![1.0, 0.0, 4.0])
            .unwrap()
            .to_state_space();
        assert!(siso_block_response(&Block::of(&osc), 2.0).re.is_nan());
    }

    /// A coupled 2×2 system (one state feeding both outputs) is not split.
    #[test]
    fn coupled_system_is_not_diagonal() {
        let a = DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, -2.0]);
        let b = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]);
        let c = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0]);
        let sys = StateSpace::new(a, b, c, DMatrix::zeros(2, 2)).unwrap();
        assert!(diagonal_blocks(&sys).is_none());
        let sys_d = StateSpace::new(
            DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, -2.0]),
            DMatrix::identity(2, 2),
            DMatrix::identity(2, 2),
            DMatrix::from_row_slice(2, 2, &[0.0, 0.1, 0.0, 0.0]),
        )
        .unwrap();
        assert!(diagonal_blocks(&sys_d).is_none());
    }
}
