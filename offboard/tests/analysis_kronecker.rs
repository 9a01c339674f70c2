//! The Kronecker path (one symmetric EVD of K times per-channel loop values) gives the same
//! eigenvalues as a brute-force complex eigendecomposition of the full (Nm)×(Nm) matrix
//! β K ⊗ Σc Σ(jω), at sample frequencies across the band: 1e-9 relative to the spectral radius
//! is asked (measured ~1e-14). Element by element the brute-force values of the smallest
//! eigenvalues are the less accurate ones (|λ|/ρ down to 1e-8 for the diagonal loops), so the
//! elementwise 1e-9 bound is checked on the coupled 2×2 case, whose spread is small.

use nalgebra::{Complex, DMatrix};
use offboard::analysis::{network, paper};
use offboard::lti::StateSpace;

/// Greedy nearest matching, largest eigenvalues first; returns (largest distance, largest
/// distance / |eigenvalue|).
fn match_sets(a: &[Complex<f64>], b: &[Complex<f64>]) -> (f64, f64) {
    assert_eq!(a.len(), b.len());
    let mut a = a.to_vec();
    a.sort_by(|x, y| y.norm().total_cmp(&x.norm()));
    let mut used = vec![false; b.len()];
    let (mut worst, mut worst_rel) = (0.0f64, 0.0f64);
    for x in &a {
        let (j, d) = b
            .iter()
            .enumerate()
            .filter(|(j, _)| !used[*j])
            .map(|(j, y)| (j, (x - y).norm()))
            .min_by(|p, q| p.1.total_cmp(&q.1))
            .unwrap();
        used[j] = true;
        worst = worst.max(d);
        worst_rel = worst_rel.max(d / x.norm());
    }
    (worst, worst_rel)
}

#[test]
fn kronecker_equals_brute_force_diagonal_loops() {
    let loops: Vec<_> = paper::plant()
        .iter()
        .zip(paper::controller().iter())
        .map(|(g, n)| n.series(g))
        .collect();
    for (name, k) in [
        ("path", paper::path_k()),
        ("ring", paper::ring_k()),
        ("star", paper::star_k()),
    ] {
        let ks = network::k_spectrum(&k).unwrap();
        for &w in &[1e-4, 3e-3, 0.01, 0.1175, 0.25, 1.0, 17.0, 300.0] {
            let m = DMatrix::from_fn(6, 6, |i, j| {
                if i == j {
                    loops[i].freq_response(w)
                } else {
                    Complex::new(0.0, 0.0)
                }
            });
            let fast = network::kron_eigenvalues(&ks.eigenvalues, &m, 1.3).unwrap();
            let brute = network::brute_force_eigenvalues(&k, &m, 1.3).unwrap();
            let rho = brute.iter().map(|z| z.norm()).fold(0.0, f64::max);
            let (err, rel) = match_sets(&fast, &brute);
            println!(
                "{name} ω={w}: max abs err / ρ = {:.1e}, max elementwise rel err = {rel:.1e}",
                err / rho
            );
            assert!(err <= 1e-9 * rho, "{name} ω={w}: err {err:e}, ρ {rho:e}");
        }
    }
}

#[test]
fn kronecker_equals_brute_force_full_matrix() {
    // A genuinely coupled 2×2 loop: M = diag(loops) + coupling, realised in state space.
    let a = DMatrix::from_row_slice(3, 3, &[-1.0, 0.5, 0.0, -0.5, -1.0, 0.2, 0.0, 0.0, -3.0]);
    let b = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
    let c = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 2.0, 0.0, 1.0, -1.0]);
    let d = DMatrix::zeros(2, 2);
    let m = StateSpace::new(a, b, c, d).unwrap();
    let k = paper::ring_k();
    let ks = network::k_spectrum(&k).unwrap();
    for &w in &[0.01, 0.3, 1.0, 4.0, 50.0] {
        let mw = m.freq_response(w);
        let fast = network::kron_eigenvalues(&ks.eigenvalues, &mw, 0.7).unwrap();
        let brute = network::brute_force_eigenvalues(&k, &mw, 0.7).unwrap();
        let rho = brute.iter().map(|z| z.norm()).fold(0.0, f64::max);
        let (err, rel) = match_sets(&fast, &brute);
        assert!(err <= 1e-9 * rho, "ω={w}: err {err:e}");
        assert!(rel <= 1e-9, "ω={w}: elementwise {rel:e}");
    }
}
