//! The B step of the NI-constrained identification (NI_THEORY §2.2 steps 3–5): with A and C
//! fixed, y is linear in B, x0 and an output offset; B = −A Y Cᵀ (NI lemma, §1.2) makes it
//! linear in Y, and the constraints Y ⪰ εI, −(AY + YAᵀ) ⪰ 0 are two PSD cones. Solved by
//! Clarabel (§2.3), and for SISO second order by the exact active-set cone LS of §2.4.
//!
//! The Clarabel parts need the `sdp` cargo feature (BLAS/LAPACK from the system OpenBLAS); the
//! default build has the closed form and [`certificate_siso2`], which need no solver, and
//! [`fit_ni_sdp`] / [`certificate`] return [`IdentError::NeedsSdp`].

#[cfg(feature = "sdp")]
use super::linalg::unit_columns;
use super::linalg::{free_responses, lstsq, simulate};
use super::IdentError;
use crate::lti::StateSpace;
#[cfg(feature = "sdp")]
use clarabel::algebra::CscMatrix;
#[cfg(feature = "sdp")]
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector};

// clarabel's "sdp" feature calls BLAS/LAPACK through the blas/lapack binding crates with no
// backend crate (blas-src/lapack-src are enabled empty): the symbols come from the system
// OpenBLAS (Debian libopenblas-dev, which bundles LAPACK), linked here. A build-from-source
// backend (openblas-src "static") would download OpenBLAS, which this project never does.
#[cfg(feature = "sdp")]
#[link(name = "openblas")]
#[allow(
    unsafe_code,
    reason = "an empty extern block is the only way to name a link library"
)]
unsafe extern "C" {}

/// Sampled data of one experiment: inputs u (N × m) and outputs y (N × p), u_k held over
/// [kTs, (k+1)Ts) (ZOH).
#[derive(Debug, Clone)]
pub struct Data {
    /// Inputs u (N x m).
    pub u: DMatrix<f64>,
    /// Outputs y (N x p).
    pub y: DMatrix<f64>,
}

/// Regressor matrix of y (stacked sample-major, N·p rows) in vec(B) (column-major, n·m
/// columns), x0 (n) and a constant output offset (p, optional).
#[derive(Debug, Clone)]
pub struct Regressors {
    /// Φ_B: the columns multiplying vec(B).
    pub phi_b: DMatrix<f64>,
    /// The columns of x0 and the offset.
    pub phi_rest: DMatrix<f64>,
    /// y stacked sample-major.
    pub y: DVector<f64>,
}

/// Build the regressors of §2.2 step 3: Γ_int = A⁻¹(A_d − I), B_d = Γ_int B, column (r, l) of
/// Φ_B is the response of (A_d, Γ_int e_r, C) to input l; Φ_x0 column r is C A_d^k e_r.
///
/// # Errors
/// [`IdentError::Numerical`] when A is singular.
pub fn regressors(
    a: &DMatrix<f64>,
    ad: &DMatrix<f64>,
    c: &DMatrix<f64>,
    data: &Data,
    offset: bool,
) -> Result<Regressors, IdentError> {
    let n = a.nrows();
    let (big_n, m, p) = (data.u.nrows(), data.u.ncols(), c.nrows());
    let id = DMatrix::<f64>::identity(n, n);
    let gint = a.clone().lu().solve(&(ad - &id)).ok_or_else(|| {
        IdentError::Numerical("A is singular (a pole at s = 0): Γ_int undefined".into())
    })?;
    let mut phi_b = DMatrix::zeros(big_n * p, n * m);
    for l in 0..m {
        let ul: Vec<f64> = data.u.column(l).iter().copied().collect();
        for r in 0..n {
            let resp = simulate(ad, &gint.column(r).into_owned(), c, &ul);
            for (k, yk) in resp.iter().enumerate() {
                for q in 0..p {
                    phi_b[(k * p + q, l * n + r)] = yk[q];
                }
            }
        }
    }
    let extra = if offset { p } else { 0 };
    let mut phi_rest = DMatrix::zeros(big_n * p, n + extra);
    for (r, resp) in free_responses(ad, c, big_n).iter().enumerate() {
        for (k, yk) in resp.iter().enumerate() {
            for q in 0..p {
                phi_rest[(k * p + q, r)] = yk[q];
            }
        }
    }
    if offset {
        for k in 0..big_n {
            for q in 0..p {
                phi_rest[(k * p + q, n + q)] = 1.0;
            }
        }
    }
    let mut y = DVector::zeros(big_n * p);
    for k in 0..big_n {
        for q in 0..p {
            y[k * p + q] = data.y[(k, q)];
        }
    }
    Ok(Regressors { phi_b, phi_rest, y })
}

/// A fitted B with its nuisance parameters and residual.
#[derive(Debug, Clone)]
pub struct BFit {
    /// The fitted B (n x m).
    pub b: DMatrix<f64>,
    /// Initial state x0 and (if fitted) the output offset.
    pub rest: DVector<f64>,
    /// NI certificate: B = −A Y Cᵀ, Y ≻ 0, AY + YAᵀ ⪯ 0 (None for the unconstrained fit).
    pub y_cert: Option<DMatrix<f64>>,
    /// rms of y − ŷ.
    pub rms_residual: f64,
}

fn rms(v: &DVector<f64>) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        (v.norm_squared() / v.len() as f64).sqrt()
    }
}

/// Ordinary least squares for B (and x0, offset): no NI constraint.
///
/// # Errors
/// [`IdentError::Numerical`] from the least squares.
pub fn fit_unconstrained(reg: &Regressors, n: usize, m: usize) -> Result<BFit, IdentError> {
    let phi = concat(&reg.phi_b, &reg.phi_rest);
    let theta = lstsq(&phi, &reg.y)?;
    let nb = n * m;
    let b = DMatrix::from_column_slice(n, m, &theta.as_slice()[..nb]);
    let rest = DVector::from_column_slice(&theta.as_slice()[nb..]);
    let res = &phi * &theta - &reg.y;
    Ok(BFit {
        b,
        rest,
        y_cert: None,
        rms_residual: rms(&res),
    })
}

fn concat(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    let mut out = DMatrix::zeros(a.nrows(), a.ncols() + b.ncols());
    out.view_mut((0, 0), (a.nrows(), a.ncols())).copy_from(a);
    out.view_mut((0, a.ncols()), (b.nrows(), b.ncols()))
        .copy_from(b);
    out
}

/// Index pairs (i, j), i ≤ j, of the upper triangle in Clarabel's svec order (column-major).
#[cfg(feature = "sdp")]
fn triu_pairs(n: usize) -> Vec<(usize, usize)> {
    let mut v = Vec::with_capacity(n * (n + 1) / 2);
    for j in 0..n {
        for i in 0..=j {
            v.push((i, j));
        }
    }
    v
}

/// svec(S): upper triangle column-major, off-diagonal entries × √2 (PSDTriangleConeT).
#[cfg(feature = "sdp")]
fn svec(s: &DMatrix<f64>) -> Vec<f64> {
    triu_pairs(s.nrows())
        .iter()
        .map(|&(i, j)| {
            if i == j {
                s[(i, j)]
            } else {
                s[(i, j)] * std::f64::consts::SQRT_2
            }
        })
        .collect()
}

/// Basis E_k of symmetric matrices: e_i e_iᵀ on the diagonal, e_i e_jᵀ + e_j e_iᵀ off it.
#[cfg(feature = "sdp")]
fn basis(n: usize) -> Vec<DMatrix<f64>> {
    triu_pairs(n)
        .iter()
        .map(|&(i, j)| {
            let mut e = DMatrix::zeros(n, n);
            e[(i, j)] = 1.0;
            e[(j, i)] = 1.0;
            e
        })
        .collect()
}

/// Y from its basis coordinates.
#[cfg(feature = "sdp")]
fn y_from(coords: &[f64], n: usize) -> DMatrix<f64> {
    basis(n)
        .iter()
        .zip(coords)
        .fold(DMatrix::zeros(n, n), |acc, (e, &c)| acc + e * c)
}

/// CSC from a dense matrix (only entries with |v| > 0; `upper` keeps i ≤ j only, as P needs).
#[cfg(feature = "sdp")]
fn csc(m: &DMatrix<f64>, upper: bool) -> CscMatrix<f64> {
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            if upper && i > j {
                continue;
            }
            let v = m[(i, j)];
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m.nrows(), m.ncols(), colptr, rowval, nzval)
}

/// Settings for the conic solves: tight tolerances so the SDP and the closed form agree to
/// ~1e-8 (NI_THEORY §2.4 reports identical results).
#[cfg(feature = "sdp")]
fn settings() -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        tol_gap_abs: 1e-11,
        tol_gap_rel: 1e-11,
        tol_feas: 1e-11,
        tol_ktratio: 1e-9,
        max_iter: 400,
        ..DefaultSettings::default()
    }
}

/// min ½ wᵀ P w + qᵀw over w = [y-coordinates of Y (scaled); other variables (scaled)] with
/// the two PSD cones of §2.3. `g_y`, `g_l` give svec(Y) and svec(AY + YAᵀ) in the Y
/// coordinates. Returns the unscaled solution.
#[cfg(feature = "sdp")]
fn solve_cones(
    hess: &DMatrix<f64>,
    lin: &DVector<f64>,
    scale: &DVector<f64>,
    g_y: &DMatrix<f64>,
    g_l: &DMatrix<f64>,
    eps: f64,
    n: usize,
) -> Result<DVector<f64>, IdentError> {
    let nv = hess.ncols();
    let ny = n * (n + 1) / 2;
    let nt = ny; // rows of each svec
                 // Variables are w with θ = D w; the cone rows act on θ's Y part: scale their columns.
    let mut ac = DMatrix::zeros(2 * nt, nv);
    for k in 0..ny {
        for r in 0..nt {
            ac[(r, k)] = -g_y[(r, k)] * scale[k];
            ac[(nt + r, k)] = g_l[(r, k)] * scale[k];
        }
    }
    let mut b = vec![0.0; 2 * nt];
    for (r, v) in svec(&(DMatrix::<f64>::identity(n, n) * eps))
        .iter()
        .enumerate()
    {
        b[r] = -v;
    }
    let p = csc(hess, true);
    let a = csc(&ac, false);
    let cones = [
        SupportedConeT::PSDTriangleConeT(n),
        SupportedConeT::PSDTriangleConeT(n),
    ];
    let mut solver = DefaultSolver::new(&p, lin.as_slice(), &a, &b, &cones, settings())
        .map_err(|e| IdentError::Solver(format!("Clarabel setup: {e:?}")))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        s => return Err(IdentError::Solver(format!("Clarabel: {s:?}"))),
    }
    Ok(DVector::from_iterator(
        nv,
        solver
            .solution
            .x
            .iter()
            .zip(scale.iter())
            .map(|(w, d)| w * d),
    ))
}

/// Make a solver's Y an exact certificate: clamp the (tolerance-sized) negative eigenvalues of
/// L = −(AY + YAᵀ) to 0 and solve the Lyapunov equation A Y' + Y' Aᵀ = −L⁺ (A Hurwitz, so
/// Y' = ∫ e^{At} L⁺ e^{Aᵀt} dt ⪰ 0). Then j(G − G*) = ω CΦ L⁺ Φ*Cᵀ ≥ 0 holds to round-off
/// (NI_THEORY §1.2, key identity) instead of to the interior-point tolerance, which otherwise
/// leaves a 1e-9-wide band where the exact test sees Im G > 0. Keeps Y when A is not Hurwitz.
fn project_certificate(a: &DMatrix<f64>, y: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    let l = -(a * y + y * a.transpose());
    let l = (&l + l.transpose()) * 0.5;
    let eig = l.symmetric_eigen();
    let lp = &eig.eigenvectors
        * DMatrix::from_diagonal(&eig.eigenvalues.map(|v| v.max(0.0)))
        * eig.eigenvectors.transpose();
    let id = DMatrix::<f64>::identity(n, n);
    let k = id.kronecker(a) + a.kronecker(&id);
    let rhs = DVector::from_column_slice((-lp).as_slice());
    match k.lu().solve(&rhs) {
        Some(v) => {
            let yp = DMatrix::from_column_slice(n, n, v.as_slice());
            let yp = (&yp + yp.transpose()) * 0.5;
            if yp.iter().all(|x| x.is_finite())
                && yp.clone().symmetric_eigen().eigenvalues.min() > 0.0
            {
                yp
            } else {
                y.clone()
            }
        }
        None => y.clone(),
    }
}

/// Scale of Y for the floor ε: ‖B‖/(‖A‖‖C‖) from the unconstrained fit, so ε = 1e-9 of it is
/// negligible in the fit but keeps Y ≻ 0 strictly.
#[cfg(feature = "sdp")]
fn y_scale(a: &DMatrix<f64>, c: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    let s = b.norm() / (a.norm() * c.norm()).max(1e-300);
    if s.is_finite() && s > 0.0 {
        s
    } else {
        1.0
    }
}

/// The convex NI-constrained fit (NI_THEORY §2.2 step 5, §2.3), any order and size:
/// minimise ‖Φ_B vec(−A Y Cᵀ) + Φ_rest θ − y‖² s.t. Y ⪰ εI, −(AY + YAᵀ) ⪰ 0; B = −A Y Cᵀ.
///
/// # Errors
/// [`IdentError::Solver`] when Clarabel fails, [`IdentError::Numerical`] otherwise.
#[cfg(feature = "sdp")]
pub fn fit_ni_sdp(
    a: &DMatrix<f64>,
    c: &DMatrix<f64>,
    reg: &Regressors,
    m: usize,
) -> Result<BFit, IdentError> {
    let n = a.nrows();
    let ny = n * (n + 1) / 2;
    let es = basis(n);
    // M_B: column k is vec(−A E_k Cᵀ) (column-major, n·m entries, B is n×m with m = p here).
    let mut mb = DMatrix::zeros(n * m, ny);
    let mut g_y = DMatrix::zeros(ny, ny);
    let mut g_l = DMatrix::zeros(ny, ny);
    for (k, e) in es.iter().enumerate() {
        let bk = -(a * e * c.transpose());
        if bk.ncols() != m {
            return Err(IdentError::Data(format!(
                "B = −A Y Cᵀ has {} columns but the data has {m} inputs (NI needs a square system)",
                bk.ncols()
            )));
        }
        for (r, v) in bk.iter().enumerate() {
            mb[(r, k)] = *v;
        }
        for (r, v) in svec(e).iter().enumerate() {
            g_y[(r, k)] = *v;
        }
        for (r, v) in svec(&(a * e + e * a.transpose())).iter().enumerate() {
            g_l[(r, k)] = *v;
        }
    }
    let phi = concat(&(&reg.phi_b * &mb), &reg.phi_rest);
    let (scaled, scale) = unit_columns(&phi)?;
    let qr = scaled.clone().qr();
    let r = qr.r();
    let qty = qr.q().transpose() * &reg.y;
    let hess = r.transpose() * &r * 2.0;
    let lin = -(r.transpose() * qty) * 2.0;
    let unc = fit_unconstrained(reg, n, m)?;
    let eps = 1e-9 * y_scale(a, c, &unc.b);
    let theta = solve_cones(&hess, &lin, &scale, &g_y, &g_l, eps, n)?;
    let y_cert = project_certificate(a, &y_from(&theta.as_slice()[..ny], n));
    let b = -(a * &y_cert * c.transpose());
    let rest = DVector::from_column_slice(&theta.as_slice()[ny..]);
    let res = &phi * &theta - &reg.y;
    Ok(BFit {
        b,
        rest,
        y_cert: Some(y_cert),
        rms_residual: rms(&res),
    })
}

/// NI certificate for a given B: min ‖A Y Cᵀ + B‖² s.t. Y ⪰ εI, −(AY + YAᵀ) ⪰ 0. Returns Y and
/// the relative residual ‖B + A Y Cᵀ‖/‖B‖ (≈ 0 when the certificate is exact).
///
/// # Errors
/// [`IdentError::Solver`] when Clarabel fails.
#[cfg(feature = "sdp")]
pub fn certificate(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, f64), IdentError> {
    let n = a.nrows();
    let ny = n * (n + 1) / 2;
    let es = basis(n);
    let nb = b.len();
    let mut mb = DMatrix::zeros(nb, ny);
    let mut g_y = DMatrix::zeros(ny, ny);
    let mut g_l = DMatrix::zeros(ny, ny);
    for (k, e) in es.iter().enumerate() {
        for (r, v) in (a * e * c.transpose()).iter().enumerate() {
            if r < nb {
                mb[(r, k)] = *v;
            }
        }
        for (r, v) in svec(e).iter().enumerate() {
            g_y[(r, k)] = *v;
        }
        for (r, v) in svec(&(a * e + e * a.transpose())).iter().enumerate() {
            g_l[(r, k)] = *v;
        }
    }
    let target = DVector::from_iterator(nb, b.iter().map(|v| -v));
    let (scaled, scale) =
        unit_columns(&mb).unwrap_or_else(|_| (mb.clone(), DVector::from_element(ny, 1.0)));
    let hess = scaled.transpose() * &scaled * 2.0;
    let lin = -(scaled.transpose() * &target) * 2.0;
    let eps = 1e-9 * y_scale(a, c, b);
    let theta = solve_cones(&hess, &lin, &scale, &g_y, &g_l, eps, n)?;
    let y = project_certificate(a, &y_from(theta.as_slice(), n));
    let resid = (b + a * &y * c.transpose()).norm() / b.norm().max(1e-300);
    Ok((y, resid))
}

/// [`fit_ni_sdp`] in a build without the `sdp` feature: the request names what needed it.
///
/// # Errors
/// Always [`IdentError::NeedsSdp`].
#[cfg(not(feature = "sdp"))]
pub fn fit_ni_sdp(
    a: &DMatrix<f64>,
    _c: &DMatrix<f64>,
    _reg: &Regressors,
    m: usize,
) -> Result<BFit, IdentError> {
    Err(IdentError::NeedsSdp(format!(
        "the NI-constrained fit of a {}-state, {m}-input model",
        a.nrows()
    )))
}

/// [`certificate`] in a build without the `sdp` feature.
///
/// # Errors
/// Always [`IdentError::NeedsSdp`].
#[cfg(not(feature = "sdp"))]
pub fn certificate(
    a: &DMatrix<f64>,
    _b: &DMatrix<f64>,
    _c: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, f64), IdentError> {
    Err(IdentError::NeedsSdp(format!(
        "the NI certificate of a {}-state model",
        a.nrows()
    )))
}

/// NI certificate of a SISO second-order (A, B, C) without a conic solver: Y with B = −A Y Cᵀ
/// (NI lemma, NI_THEORY §1.2), Y ≻ 0, AY + YAᵀ ⪯ 0, and the relative residual
/// ‖B + A Y Cᵀ‖/‖B‖. `None` when none exists (not NI, A singular, C = 0, B = 0).
///
/// B = −A Y Cᵀ fixes Y Cᵀ = w := −A⁻¹B, two of Y's three entries: Y(t) = Y₀ + t c⊥c⊥ᵀ with
/// Y₀ the symmetric solution of least norm and c⊥ ⟂ Cᵀ. λ_min(Y(t)) and λ_min(−(AY(t) + Y(t)Aᵀ))
/// are concave in t (smallest eigenvalue of an affine symmetric matrix), so their minimum is
/// maximised exactly by a ternary search; a non-negative maximum is the certificate.
pub fn certificate_siso2(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
) -> Option<(DMatrix<f64>, f64)> {
    if a.shape() != (2, 2) || b.shape() != (2, 1) || c.shape() != (1, 2) || b.norm() == 0.0 {
        return None;
    }
    let w = a.clone().lu().solve(&(-b))?;
    let cv = c.transpose();
    let cc = cv.norm_squared();
    if !(cc > 0.0 && w.iter().all(|v| v.is_finite())) {
        return None;
    }
    let wc = w.dot(&cv);
    let y0 =
        (&w * cv.transpose() + &cv * w.transpose()) / cc - &cv * cv.transpose() * (wc / (cc * cc));
    let perp = DMatrix::from_column_slice(2, 1, &[-cv[1], cv[0]]) / cc.sqrt();
    let nn = &perp * perp.transpose();
    let a_norm = a.norm().max(1e-300);
    // The two eigenvalue floors on one scale: ‖AY + YAᵀ‖ ≤ 2‖A‖‖Y‖.
    let score = |t: f64| {
        let y = &y0 + &nn * t;
        let l = -(a * &y + &y * a.transpose());
        let ly = y.symmetric_eigen().eigenvalues.min();
        let ll = l.symmetric_eigen().eigenvalues.min() / (2.0 * a_norm);
        ly.min(ll)
    };
    let scale = y0.norm().max(w.norm() / cc.sqrt());
    let (mut lo, mut hi) = (-1e6 * scale, 1e6 * scale);
    for _ in 0..300 {
        let m1 = lo + (hi - lo) / 3.0;
        let m2 = hi - (hi - lo) / 3.0;
        if score(m1) < score(m2) {
            lo = m1;
        } else {
            hi = m2;
        }
    }
    let t = 0.5 * (lo + hi);
    // On a face of the NI cone the feasible t is one point: accept round-off below zero there.
    let best = score(t);
    if best.is_nan() || best < -1e-9 * scale {
        return None;
    }
    let y = project_certificate(a, &(&y0 + &nn * t));
    let y_min = y.clone().symmetric_eigen().eigenvalues.min();
    if y_min.is_nan() || y_min <= 0.0 {
        return None;
    }
    let resid = (b + a * &y * c.transpose()).norm() / b.norm();
    Some((y, resid))
}

/// Which face of the NI cone the closed form ended on (NI_THEORY §2.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Face {
    /// Interior: the unconstrained least squares is NI already.
    Unconstrained,
    /// b1 = 0.
    B1Zero,
    /// a1 b0 = a0 b1.
    Ratio,
    /// b0 = b1 = 0.
    Origin,
}

/// Result of the SISO second-order closed form: numerator (b1, b0) of
/// (b1 s + b0)/(s² + a1 s + a0), the face, and the corresponding B for the (A, C) basis.
#[derive(Debug, Clone)]
pub struct ClosedForm {
    /// Numerator coefficient of s.
    pub b1: f64,
    /// Numerator constant.
    pub b0: f64,
    /// Which face of the NI cone the optimum lies on.
    pub face: Face,
    /// The corresponding B and residual.
    pub fit: BFit,
}

/// SISO second-order closed form (NI_THEORY §2.4): fit y = b0·y0 + b1·y1 + x0/offset terms,
/// y0, y1 the ZOH responses of 1/den and s/den, under the cone {b1 ≥ 0, a1 b0 − a0 b1 ≥ 0};
/// four candidates (interior, face b1 = 0, face b1 = (a1/a0) b0, origin), the feasible one with
/// the least residual is the exact optimum (convex problem). B follows from b1 = C B and
/// b0 = C A B + a1 C B (Cayley–Hamilton).
///
/// # Errors
/// [`IdentError::Data`] unless n = 2 and SISO; [`IdentError::Numerical`] for an unobservable
/// (A, C) or a non-stable denominator (a0, a1 ≤ 0).
pub fn fit_ni_closed_form(
    a: &DMatrix<f64>,
    ad: &DMatrix<f64>,
    c: &DMatrix<f64>,
    data: &Data,
    ts: f64,
    offset: bool,
) -> Result<ClosedForm, IdentError> {
    if a.nrows() != 2 || c.nrows() != 1 || data.u.ncols() != 1 {
        return Err(IdentError::Data(
            "the closed form is for SISO second-order models".into(),
        ));
    }
    let a1 = -(a[(0, 0)] + a[(1, 1)]);
    let a0 = a.determinant();
    if !(a1 > 0.0 && a0 > 0.0) {
        return Err(IdentError::Numerical(format!(
            "denominator s² + {a1} s + {a0} is not stable"
        )));
    }
    // Controllable canonical form of 1/den (C0) and s/den (C1).
    let ac = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -a0, -a1]);
    let bc = DMatrix::from_column_slice(2, 1, &[0.0, 1.0]);
    let sys = StateSpace::new(
        ac,
        bc,
        DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]),
        DMatrix::zeros(2, 1),
    )
    .map_err(|e| IdentError::Numerical(e.to_string()))?;
    let d = sys
        .discretize_zoh(ts)
        .map_err(|e| IdentError::Numerical(e.to_string()))?;
    let u: Vec<f64> = data.u.column(0).iter().copied().collect();
    let resp = simulate(&d.ad, &d.bd.column(0).into_owned(), &d.c, &u);
    let big_n = u.len();
    let y0 = DVector::from_iterator(big_n, resp.iter().map(|v| v[0]));
    let y1 = DVector::from_iterator(big_n, resp.iter().map(|v| v[1]));
    // x0 / offset regressors from the (A_d, C) realisation (same span as any basis).
    let reg = regressors(a, ad, c, data, offset)?;
    let rest = &reg.phi_rest;
    let y = &reg.y;
    let solve = |cols: &[&DVector<f64>]| -> Result<(Vec<f64>, DVector<f64>, f64), IdentError> {
        let mut phi = DMatrix::zeros(big_n, cols.len() + rest.ncols());
        for (j, col) in cols.iter().enumerate() {
            phi.set_column(j, col);
        }
        phi.view_mut((0, cols.len()), (big_n, rest.ncols()))
            .copy_from(rest);
        let th = lstsq(&phi, y)?;
        let res = &phi * &th - y;
        Ok((
            th.as_slice()[..cols.len()].to_vec(),
            DVector::from_column_slice(&th.as_slice()[cols.len()..]),
            rms(&res),
        ))
    };
    let tol = 1e-12;
    let feasible = |b1: f64, b0: f64| {
        let scale = (a1 * b0.abs() + a0 * b1.abs()).max(1e-300);
        b1 >= -tol * b0.abs().max(1.0) && a1 * b0 - a0 * b1 >= -tol * scale
    };
    let mut best: Option<(f64, f64, Face, DVector<f64>, f64)> = None;
    let mut consider = |b1: f64, b0: f64, face: Face, rest: DVector<f64>, r: f64| {
        if feasible(b1, b0) && best.as_ref().is_none_or(|bst| r < bst.4) {
            best = Some((b1, b0, face, rest, r));
        }
    };
    let (th, re, r) = solve(&[&y0, &y1])?;
    consider(th[1], th[0], Face::Unconstrained, re, r);
    let (th, re, r) = solve(&[&y0])?;
    consider(0.0, th[0], Face::B1Zero, re, r);
    let ratio = a1 / a0;
    let comb = &y0 + &y1 * ratio;
    let (th, re, r) = solve(&[&comb])?;
    consider(ratio * th[0], th[0], Face::Ratio, re, r);
    let (_, re, r) = solve(&[])?;
    consider(0.0, 0.0, Face::Origin, re, r);
    let (b1, b0, face, rest, r) = best.ok_or_else(|| {
        IdentError::Numerical("no feasible candidate (cannot happen: the origin is)".into())
    })?;
    let b = b_from_numerator(a, c, a1, b1, b0)?;
    Ok(ClosedForm {
        b1,
        b0,
        face,
        fit: BFit {
            b,
            rest,
            y_cert: None,
            rms_residual: r,
        },
    })
}

/// B with C(sI − A)⁻¹B = (b1 s + b0)/(s² + a1 s + a0): solve [C; CA + a1 C] B = [b1; b0].
fn b_from_numerator(
    a: &DMatrix<f64>,
    c: &DMatrix<f64>,
    a1: f64,
    b1: f64,
    b0: f64,
) -> Result<DMatrix<f64>, IdentError> {
    let ca = c * a + c * a1;
    let o = DMatrix::from_row_slice(2, 2, &[c[(0, 0)], c[(0, 1)], ca[(0, 0)], ca[(0, 1)]]);
    o.lu()
        .solve(&DMatrix::from_column_slice(2, 1, &[b1, b0]))
        .ok_or_else(|| IdentError::Numerical("(A, C) is not observable".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn companion(a1: f64, a0: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        (
            DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -a0, -a1]),
            DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
        )
    }

    /// (b1 s + b0)/(s² + a1 s + a0) is NI iff b1 ≥ 0 and a1 b0 − a0 b1 ≥ 0 (NI_THEORY §2.4);
    /// B of the companion form with C = [1 0] is [b1; b0 − a1 b1].
    fn b_of(a1: f64, b1: f64, b0: f64) -> DMatrix<f64> {
        DMatrix::from_column_slice(2, 1, &[b1, b0 - a1 * b1])
    }

    fn check(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>) {
        let (y, r) = certificate_siso2(a, b, c).expect("certificate");
        assert!(r < 1e-6, "residual {r}");
        assert!(
            y.clone().symmetric_eigen().eigenvalues.min() > 0.0,
            "Y not positive definite: {y}"
        );
        let l = -(a * &y + &y * a.transpose());
        assert!(
            l.clone().symmetric_eigen().eigenvalues.min() > -1e-9 * l.norm(),
            "AY + YAᵀ not ⪯ 0: {l}"
        );
    }

    #[test]
    fn certificate_siso2_inside_on_the_faces_and_outside() {
        let (a1, a0) = (3.0, 2.0);
        let (a, c) = companion(a1, a0);
        // Interior: b1 = 1, b0 = 2 (a1 b0 − a0 b1 = 4 > 0).
        check(&a, &b_of(a1, 1.0, 2.0), &c);
        // Face b1 = 0 (1/((s+1)(s+2)), the paper's form) and face a1 b0 = a0 b1.
        check(&a, &b_of(a1, 0.0, 1.0), &c);
        check(&a, &b_of(a1, 1.5, 1.0), &c);
        // Just outside each face: no certificate.
        assert!(certificate_siso2(&a, &b_of(a1, -1e-3, 1.0), &c).is_none());
        assert!(certificate_siso2(&a, &b_of(a1, 1.5, 1.0 - 1e-3), &c).is_none());
        // In another basis (A' = T A T⁻¹, B' = T B, C' = C T⁻¹) the same system still has one.
        let t = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, -0.5, 3.0]);
        let ti = t.clone().try_inverse().unwrap();
        check(&(&t * &a * &ti), &(&t * b_of(a1, 0.0, 1.0)), &(&c * &ti));
    }
}
