//! The paper's own model as reference data for tests, benchmarks and docs: plant (13)–(18)
//! exactly as printed (read in seconds, NI_THEORY §5.6), the Section V controller, and the
//! 6-agent graphs of NI_THEORY §3.3 as K = L + P_G.

use crate::lti::TransferFunction;
use nalgebra::DMatrix;

fn tf(num: &[f64], den: &[f64]) -> TransferFunction {
    // Literal, valid coefficients: construction cannot fail.
    TransferFunction::new(num.to_vec(), den.to_vec()).unwrap_or_else(|_| unreachable!())
}

/// Σ_1..Σ_6 of (13)–(18), as printed.
pub fn plant() -> Vec<TransferFunction> {
    vec![
        tf(&[0.237e-4, 0.352e-4], &[1.0, 0.00630, 0.436e-4]), // (13)
        tf(&[0.266e-13, 0.271e-4], &[1.0, 0.00663, 0.368e-4]), // (14)
        tf(&[0.877e-13, 0.238e-4], &[1.0, 0.00637, 0.307e-4]), // (15)
        tf(&[0.611e-16, 0.483e-4], &[1.0, 0.01231, 0.521e-4]), // (16)
        tf(&[0.762e-13, 0.568e-4], &[1.0, 0.01357, 0.585e-4]), // (17)
        tf(&[0.142e-13, 0.149e-3], &[1.0, 0.00319, 0.133e-3]), // (18)
    ]
}

/// Σc of Section V: n1 = 1e7/(s+ρ1), n2,3 = 8e7(s+2)/(s+ρ), n4..6 = 120/((s+5)(s+ρ)),
/// ρ = [15, 100, 80, 90, 20, 30].
pub fn controller() -> Vec<TransferFunction> {
    let rho = [15.0, 100.0, 80.0, 90.0, 20.0, 30.0];
    let att = |r: f64| tf(&[120.0], &[1.0, 5.0 + r, 5.0 * r]);
    vec![
        tf(&[1e7], &[1.0, rho[0]]),
        tf(&[8e7, 16e7], &[1.0, rho[1]]),
        tf(&[8e7, 16e7], &[1.0, rho[2]]),
        att(rho[3]),
        att(rho[4]),
        att(rho[5]),
    ]
}

/// K = L + P_G for `n` agents, undirected unit-weight `edges` (0-based) and pinning gains.
pub fn k_from_edges(n: usize, edges: &[(usize, usize)], pinning: &[f64]) -> DMatrix<f64> {
    let mut k = DMatrix::zeros(n, n);
    for &(i, j) in edges {
        k[(i, j)] -= 1.0;
        k[(j, i)] -= 1.0;
        k[(i, i)] += 1.0;
        k[(j, j)] += 1.0;
    }
    for (i, &p) in pinning.iter().enumerate().take(n) {
        k[(i, i)] += p;
    }
    k
}

fn leader_on_first(n: usize) -> Vec<f64> {
    let mut p = vec![0.0; n];
    p[0] = 1.0;
    p
}

/// Path 1-2-3-4-5-6, leader pinned to agent 1 with weight 1.
pub fn path_k() -> DMatrix<f64> {
    k_from_edges(
        6,
        &[(0, 1), (1, 2), (2, 3), (3, 4), (4, 5)],
        &leader_on_first(6),
    )
}

/// Ring 1-2-3-4-5-6-1, leader pinned to agent 1.
pub fn ring_k() -> DMatrix<f64> {
    k_from_edges(
        6,
        &[(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 0)],
        &leader_on_first(6),
    )
}

/// Star with hub agent 1 (pinned).
pub fn star_k() -> DMatrix<f64> {
    k_from_edges(
        6,
        &[(0, 1), (0, 2), (0, 3), (0, 4), (0, 5)],
        &leader_on_first(6),
    )
}

/// Complete graph, leader pinned to agent 1.
pub fn complete_k() -> DMatrix<f64> {
    let mut e = Vec::new();
    for i in 0..6 {
        for j in i + 1..6 {
            e.push((i, j));
        }
    }
    k_from_edges(6, &e, &leader_on_first(6))
}
