//! Grid-free MIMO NI/SNI test by a Hamiltonian (NI_THEORY §1.3 item 4, after Mabrok, Kallapur,
//! Petersen & Lanzon 2014): with F(s) = s(G − D) realised as (A, B, C_F = CA, CB) and
//! R = CB + BᵀCᵀ invertible (> 0 for NI systems),
//!
//! ```text
//!     H = [ A − B R⁻¹ C_F          −B R⁻¹ Bᵀ         ]
//!         [ C_Fᵀ R⁻¹ C_F      −Aᵀ + C_Fᵀ R⁻¹ Bᵀ      ]
//! ```
//!
//! has an eigenvalue jω0 exactly where det(j(G − G*)(jω0)) = 0 (ω0 ≠ 0). Between consecutive
//! crossings the sign of λ_min(j(G − G*)) is constant, so one evaluation per interval decides.
//! When CB + BᵀCᵀ is singular (relative degree 2, CB = 0) the test runs on the reciprocal
//! system G_r(s) = −G(1/s) = (A⁻¹, A⁻¹B, CA⁻¹, −G(0)), whose j(G_r − G_r*) at ν has the
//! eigenvalues of j(G − G*) at 1/ν.

use super::mimo::Poles;
use super::{AnalysisError, Method, NiReport, Property};
use crate::lti::{eigenvalues_real, StateSpace};
use nalgebra::{Complex, DMatrix, SymmetricEigen};

/// Crossing frequencies and the verdicts.
#[derive(Debug, Clone)]
pub struct HamiltonianResult {
    /// NI verdict of the grid-free test.
    pub ni: NiReport,
    /// SNI verdict of the grid-free test.
    pub sni: NiReport,
    /// Frequencies (rad/s, of G) where an eigenvalue of j(G − G*) crosses or touches 0.
    pub crossings: Vec<f64>,
    /// True when the reciprocal system was used (CB + BᵀCᵀ singular).
    pub reciprocal: bool,
}

fn min_abs_sym_eig(m: &DMatrix<f64>) -> f64 {
    SymmetricEigen::new((m + m.transpose()) * 0.5)
        .eigenvalues
        .iter()
        .map(|x| x.abs())
        .fold(f64::INFINITY, f64::min)
}

/// R = CB + BᵀCᵀ if it is nonsingular relative to ‖C‖‖B‖ (1e-8), else None. R > 0 is what
/// an NI system has; an invertible R of another inertia still makes the imaginary-axis
/// eigenvalues of H the zeros of det j(G − G*), and the sign tests then reject NI.
fn usable_r(b: &DMatrix<f64>, c: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let cb = c * b;
    let r = &cb + cb.transpose();
    let scale = c.norm() * b.norm();
    (min_abs_sym_eig(&r) > 1e-8 * scale).then_some(r)
}

/// Imaginary-axis eigenvalue frequencies ω0 > 0 of the Hamiltonian of (A, B, C).
fn hamiltonian_crossings(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<Vec<f64>, AnalysisError> {
    let n = a.nrows();
    let ri = r
        .clone()
        .try_inverse()
        .ok_or(AnalysisError::NotApplicable("R singular"))?;
    let cf = c * a;
    let mut h = DMatrix::<f64>::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(&(a - b * &ri * &cf));
    h.view_mut((0, n), (n, n))
        .copy_from(&(-(b * &ri * b.transpose())));
    h.view_mut((n, 0), (n, n))
        .copy_from(&(cf.transpose() * &ri * &cf));
    h.view_mut((n, n), (n, n))
        .copy_from(&(-a.transpose() + cf.transpose() * &ri * b.transpose()));
    let ev = eigenvalues_by_blocks(&h)?;
    let hn = h.norm();
    let mut w: Vec<f64> = ev
        .iter()
        .filter(|z| z.re.abs() <= 1e-7 * z.norm() + 1e-13 * hn && z.im.abs() > 1e-9 * hn)
        .map(|z| z.im.abs())
        .collect();
    w.sort_by(|x, y| x.total_cmp(y));
    w.dedup_by(|x, y| (*x - *y).abs() <= 1e-6 * y.abs());
    Ok(w)
}

/// Eigenvalues of a real square matrix that may be block diagonal up to a symmetric
/// permutation (the Hamiltonian of a block-diagonal system is: each channel's states couple only
/// to its own costates): the index sets connected through non-zero entries are found, and each
/// diagonal block is solved on its own, which is the same spectrum for a fraction of the work
/// (six 4×4 problems instead of one 24×24 for the paper's Σ). A matrix with one connected
/// block goes to [`eigenvalues_real`] whole.
pub fn eigenvalues_by_blocks(h: &DMatrix<f64>) -> Result<Vec<Complex<f64>>, AnalysisError> {
    let n = h.nrows();
    // Union-find over the non-zero pattern of H + Hᵀ.
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for i in 0..n {
        for j in 0..n {
            if i != j && h[(i, j)] != 0.0 {
                let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                if a != b {
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
    }
    let roots: Vec<usize> = (0..n).map(|i| root(&mut parent, i)).collect();
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut group_of = vec![usize::MAX; n];
    for (i, &r) in roots.iter().enumerate() {
        if group_of[r] == usize::MAX {
            group_of[r] = groups.len();
            groups.push(Vec::new());
        }
        groups[group_of[r]].push(i);
    }
    if groups.len() <= 1 {
        return Ok(eigenvalues_real(h)?);
    }
    let mut out = Vec::with_capacity(n);
    for g in &groups {
        let sub = DMatrix::from_fn(g.len(), g.len(), |i, j| h[(g[i], g[j])]);
        out.extend(eigenvalues_real(&sub)?);
    }
    Ok(out)
}

/// λ_min(j(G − G*)) and its ratio to ‖G‖_F at ω.
fn ni_eig(sys: &StateSpace, w: f64) -> (f64, f64) {
    let g = sys.freq_response(w);
    let h = (&g - g.adjoint()) * Complex::new(0.0, 1.0);
    let h = (&h + h.adjoint()) * Complex::new(0.5, 0.0);
    let l = SymmetricEigen::new(h)
        .eigenvalues
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    let s = g
        .iter()
        .map(|z| z.norm_sqr())
        .sum::<f64>()
        .sqrt()
        .max(1e-300);
    (l, l / s)
}

/// The Hamiltonian NI / SNI test of a stable square system. Errors: not square, not stable,
/// D ≠ Dᵀ, or neither R nor the reciprocal R positive definite ([`AnalysisError::NotApplicable`]).
pub fn hamiltonian_ni(sys: &StateSpace, rel_tol: f64) -> Result<HamiltonianResult, AnalysisError> {
    hamiltonian_ni_of(sys, &Poles::of(sys), rel_tol)
}

/// [`hamiltonian_ni`] with the poles of `sys` already computed.
pub fn hamiltonian_ni_of(
    sys: &StateSpace,
    poles: &Poles,
    rel_tol: f64,
) -> Result<HamiltonianResult, AnalysisError> {
    if sys.n_inputs() != sys.n_outputs() {
        return Err(AnalysisError::NotApplicable("system not square"));
    }
    if !poles.stable {
        return Err(AnalysisError::NotApplicable("system not stable"));
    }
    if (&sys.d - sys.d.transpose()).abs().max() > 1e-12 * sys.d.abs().max().max(1.0) {
        return Err(AnalysisError::NotApplicable("D not symmetric"));
    }
    let (crossings, reciprocal) = match usable_r(&sys.b, &sys.c) {
        Some(r) => (hamiltonian_crossings(&sys.a, &sys.b, &sys.c, &r)?, false),
        None => {
            let ai = sys
                .a
                .clone()
                .try_inverse()
                .ok_or(AnalysisError::NotApplicable("A singular"))?;
            let (ar, br, cr) = (ai.clone(), &ai * &sys.b, &sys.c * &ai);
            let r = usable_r(&br, &cr).ok_or(AnalysisError::NotApplicable(
                "CB + BᵀCᵀ singular for G and for −G(1/s)",
            ))?;
            let mut w: Vec<f64> = hamiltonian_crossings(&ar, &br, &cr, &r)?
                .into_iter()
                .map(|v| 1.0 / v)
                .collect();
            w.sort_by(|x, y| x.total_cmp(y));
            (w, true)
        }
    };
    // One sign test per interval between crossings (and beyond the ends).
    let mut tests = Vec::new();
    if crossings.is_empty() {
        let mags: Vec<f64> = poles
            .poles
            .iter()
            .map(|p| p.norm())
            .filter(|&m| m > 0.0)
            .collect();
        let gm = if mags.is_empty() {
            1.0
        } else {
            (mags.iter().map(|m| m.ln()).sum::<f64>() / mags.len() as f64).exp()
        };
        tests.push(gm);
    } else {
        tests.push(crossings[0] / 2.0);
        for p in crossings.windows(2) {
            tests.push((p[0] * p[1]).sqrt());
        }
        tests.push(crossings[crossings.len() - 1] * 2.0);
    }
    let vals: Vec<(f64, f64, f64)> = tests
        .iter()
        .map(|&w| {
            let (l, r) = ni_eig(sys, w);
            (w, l, r)
        })
        .collect();
    let worst = vals
        .iter()
        .copied()
        .min_by(|x, y| x.2.total_cmp(&y.2))
        .unwrap_or((0.0, 0.0, 0.0));
    let ni = vals.iter().all(|v| v.2 >= -rel_tol);
    let sni = ni && crossings.is_empty() && vals.iter().all(|v| v.2 > rel_tol);
    let detail = format!(
        "{}Hamiltonian crossings at ω = [{}]; {} sign test(s), worst λ_min/‖G‖ = {:.3e} at ω = {:.4e}",
        if reciprocal { "reciprocal system −G(1/s); " } else { "" },
        crossings.iter().map(|w| format!("{w:.6e}")).collect::<Vec<_>>().join(", "),
        vals.len(),
        worst.2,
        worst.0
    );
    let mk = |p, v| NiReport {
        property: p,
        verdict: v,
        worst_omega: worst.0,
        min_eig: worst.1,
        min_rel: worst.2,
        method: Method::Hamiltonian,
        closed_form: None,
        detail: detail.clone(),
    };
    Ok(HamiltonianResult {
        ni: mk(Property::NegativeImaginary, ni),
        sni: mk(Property::StrictlyNegativeImaginary, sni),
        crossings,
        reciprocal,
    })
}
