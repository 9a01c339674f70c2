//! Small dense linear-algebra helpers of the identification: the real matrix logarithm
//! (inverse scaling and squaring), least squares, and simulation of sampled responses.

use super::IdentError;
use nalgebra::{DMatrix, DVector};

/// Principal real logarithm of a real square matrix by inverse scaling and squaring: take
/// Denman–Beavers square roots until ‖X − I‖₁ < 1/4, sum the series of log(I + E) there, and
/// multiply by 2^k. General for any size and for repeated or real eigenvalues (where an
/// eigendecomposition would be ill-conditioned); fails only when the matrix has an eigenvalue
/// on the closed negative real axis (no real logarithm: a sampled pole at z ≤ 0).
///
/// # Errors
/// [`IdentError::Logm`] for a singular matrix, a non-convergent square root or a non-finite result.
pub fn logm(m: &DMatrix<f64>) -> Result<DMatrix<f64>, IdentError> {
    let n = m.nrows();
    if n != m.ncols() {
        return Err(IdentError::Logm("matrix is not square".into()));
    }
    let id = DMatrix::<f64>::identity(n, n);
    let mut x = m.clone();
    let mut k = 0u32;
    while (&x - &id).abs().column_sum().max() >= 0.25 {
        if k > 60 {
            return Err(IdentError::Logm(
                "square roots do not approach I (eigenvalue on the negative real axis?)".into(),
            ));
        }
        x = sqrtm_db(&x)?;
        k += 1;
    }
    // log(I + E) = Σ (−1)^{j+1} E^j / j, ‖E‖ < 1/4: 40 terms reach 1e-24.
    let e = &x - &id;
    let mut term = e.clone();
    let mut sum = e.clone();
    for j in 2..=40 {
        term = &term * &e;
        let sign = if j % 2 == 0 { -1.0 } else { 1.0 };
        sum += &term * (sign / f64::from(j));
    }
    let out = sum * 2f64.powi(k as i32);
    if out.iter().all(|v| v.is_finite()) {
        Ok(out)
    } else {
        Err(IdentError::Logm("non-finite logarithm".into()))
    }
}

/// Principal square root by the Denman–Beavers iteration Y ← (Y + Z⁻¹)/2, Z ← (Z + Y⁻¹)/2.
fn sqrtm_db(a: &DMatrix<f64>) -> Result<DMatrix<f64>, IdentError> {
    let n = a.nrows();
    let mut y = a.clone();
    let mut z = DMatrix::<f64>::identity(n, n);
    for _ in 0..100 {
        let yi = y
            .clone()
            .try_inverse()
            .ok_or_else(|| IdentError::Logm("singular matrix in a square root".into()))?;
        let zi = z
            .clone()
            .try_inverse()
            .ok_or_else(|| IdentError::Logm("singular matrix in a square root".into()))?;
        let y1 = (&y + &zi) * 0.5;
        let z1 = (&z + &yi) * 0.5;
        let delta = (&y1 - &y).abs().column_sum().max();
        let scale = y1.abs().column_sum().max().max(1e-300);
        y = y1;
        z = z1;
        if delta <= 1e-15 * scale {
            return Ok(y);
        }
    }
    Err(IdentError::Logm(
        "square-root iteration did not converge".into(),
    ))
}

/// Least squares min ‖Φ θ − y‖ by SVD (rank tolerance relative to σ_max), with columns
/// scaled to unit norm first so regressors of very different size are treated alike.
///
/// # Errors
/// [`IdentError::Numerical`] when the SVD fails or Φ has a zero column.
pub fn lstsq(phi: &DMatrix<f64>, y: &DVector<f64>) -> Result<DVector<f64>, IdentError> {
    let (scaled, scale) = unit_columns(phi)?;
    let svd = scaled.svd(true, true);
    let smax = svd.singular_values.max();
    let w = svd
        .solve(y, smax * 1e-12)
        .map_err(|e| IdentError::Numerical(format!("least squares: {e}")))?;
    Ok(w.component_mul(&scale))
}

/// Φ with unit-norm columns, and the factors that undo it (θ = D w).
pub fn unit_columns(phi: &DMatrix<f64>) -> Result<(DMatrix<f64>, DVector<f64>), IdentError> {
    let mut scaled = phi.clone();
    let mut scale = DVector::zeros(phi.ncols());
    for j in 0..phi.ncols() {
        let nrm = phi.column(j).norm();
        if !(nrm.is_finite() && nrm > 0.0) {
            return Err(IdentError::Numerical(format!(
                "regressor {j} is identically zero or not finite (no excitation?)"
            )));
        }
        scale[j] = 1.0 / nrm;
        scaled.column_mut(j).scale_mut(1.0 / nrm);
    }
    Ok((scaled, scale))
}

/// Response y_k = C x_k of x_{k+1} = A_d x_k + b u_k from x_0 = 0 (sample-major, p outputs).
pub fn simulate(
    ad: &DMatrix<f64>,
    b: &DVector<f64>,
    c: &DMatrix<f64>,
    u: &[f64],
) -> Vec<DVector<f64>> {
    let mut x = DVector::zeros(ad.nrows());
    let mut out = Vec::with_capacity(u.len());
    for &uk in u {
        out.push(c * &x);
        x = ad * &x + b * uk;
    }
    out
}

/// Free response C A_d^k e_r, k = 0..len, of each state direction r (one vector per r).
pub fn free_responses(ad: &DMatrix<f64>, c: &DMatrix<f64>, len: usize) -> Vec<Vec<DVector<f64>>> {
    let n = ad.nrows();
    (0..n)
        .map(|r| {
            let mut x = DVector::zeros(n);
            x[r] = 1.0;
            let mut out = Vec::with_capacity(len);
            for _ in 0..len {
                out.push(c * &x);
                x = ad * &x;
            }
            out
        })
        .collect()
}
