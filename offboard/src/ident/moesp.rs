//! Ordinary MOESP (Verhaegen & Verdult 2007, ch. 9; NI_THEORY §2.2 step 2): A and C of a
//! sampled system from input/output data through the column space of the extended
//! observability matrix Γ, and the continuous-time A = logm(A_d)/Ts (Ts in seconds).

use super::linalg::logm;
use super::IdentError;
use nalgebra::DMatrix;

/// What MOESP returns: the sampled pair (A_d, C), the continuous A and the singular values of
/// L22 (their drop after `order` is the evidence for the chosen order).
#[derive(Debug, Clone)]
pub struct MoespResult {
    /// A_d, the sampled state matrix.
    pub ad: DMatrix<f64>,
    /// A, the continuous state matrix (matrix logarithm of A_d over Ts).
    pub a: DMatrix<f64>,
    /// C.
    pub c: DMatrix<f64>,
    /// Singular values of L22, descending.
    pub singular_values: Vec<f64>,
}

/// MOESP on u (N × m) and y (N × p), `rows` block rows of the Hankel matrices, model order
/// `order`, sample time `ts` in seconds.
///
/// H = [U_f; Y_f] (block Hankel, `rows` block rows, j = N − rows + 1 columns); its LQ
/// factorisation is taken as the QR of Hᵀ (L = Rᵀ). The SVD of L22 gives Γ = U1 S1^{1/2},
/// C_d = Γ(1:p, :), A_d = Γ_up^† Γ_down, and A = logm(A_d)/Ts: **divide by Ts in seconds**, or
/// the coefficients come out per sample (NI_THEORY §5.6, the paper's per-ms reading).
///
/// # Errors
/// [`IdentError::Data`] for too little data or a bad order, [`IdentError::Numerical`] /
/// [`IdentError::Logm`] for failed factorisations.
pub fn moesp(
    u: &DMatrix<f64>,
    y: &DMatrix<f64>,
    order: usize,
    rows: usize,
    ts: f64,
) -> Result<MoespResult, IdentError> {
    let (big_n, m) = (u.nrows(), u.ncols());
    let p = y.ncols();
    if y.nrows() != big_n {
        return Err(IdentError::Data(format!(
            "u has {big_n} samples, y has {}",
            y.nrows()
        )));
    }
    if !(ts.is_finite() && ts > 0.0) {
        return Err(IdentError::Data(format!(
            "sample time {ts} s must be finite and > 0"
        )));
    }
    if order == 0 || order >= rows * p {
        return Err(IdentError::Data(format!(
            "order {order} must be in 1..{} (block rows × outputs)",
            rows * p
        )));
    }
    if big_n < 2 * rows * (m + p) + rows {
        return Err(IdentError::Data(format!(
            "{big_n} samples are too few for {rows} block rows"
        )));
    }
    if !u.iter().chain(y.iter()).all(|v| v.is_finite()) {
        return Err(IdentError::Data("non-finite sample".into()));
    }
    let j = big_n - rows + 1;
    let hr = rows * (m + p);
    // Hᵀ directly: row t is [u_t .. u_{t+rows-1}, y_t .. y_{t+rows-1}].
    let mut ht = DMatrix::<f64>::zeros(j, hr);
    for t in 0..j {
        for k in 0..rows {
            for a in 0..m {
                ht[(t, k * m + a)] = u[(t + k, a)];
            }
            for b in 0..p {
                ht[(t, rows * m + k * p + b)] = y[(t + k, b)];
            }
        }
    }
    let r = ht.qr().r(); // hr × hr upper triangular; L = Rᵀ
    let l = r.transpose();
    let l22 = l
        .view((rows * m, rows * m), (rows * p, rows * p))
        .into_owned();
    let svd = l22.svd(true, false);
    let uu = svd
        .u
        .ok_or_else(|| IdentError::Numerical("SVD of L22 gave no U".into()))?;
    // nalgebra does not sort singular values: order them descending.
    let mut idx: Vec<usize> = (0..svd.singular_values.len()).collect();
    idx.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let sv: Vec<f64> = idx.iter().map(|&k| svd.singular_values[k]).collect();
    if sv.len() < order || sv[order - 1] <= 0.0 {
        return Err(IdentError::Numerical(
            "L22 has rank below the model order (no excitation?)".into(),
        ));
    }
    let mut gamma = DMatrix::<f64>::zeros(rows * p, order);
    for (col, &k) in idx.iter().take(order).enumerate() {
        let s = svd.singular_values[k].sqrt();
        for row in 0..rows * p {
            gamma[(row, col)] = uu[(row, k)] * s;
        }
    }
    let c = gamma.rows(0, p).into_owned();
    let up = gamma.rows(0, (rows - 1) * p).into_owned();
    let down = gamma.rows(p, (rows - 1) * p).into_owned();
    let ad = up
        .svd(true, true)
        .solve(&down, 1e-12 * sv[0].max(1e-300))
        .map_err(|e| IdentError::Numerical(format!("Γ_up pseudo-inverse: {e}")))?;
    let a = logm(&ad)? / ts;
    Ok(MoespResult {
        ad,
        a,
        c,
        singular_values: sv,
    })
}
