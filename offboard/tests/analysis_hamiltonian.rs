//! The grid-free Hamiltonian NI test agrees with the exact SISO polynomial test (same crossing
//! frequencies, same verdicts), uses the reciprocal system for relative degree 2, and certifies
//! the paper's 6×6 plant SNI; a coupled 2×2 case agrees with the frequency sweep.

use nalgebra::DMatrix;
use offboard::analysis::{self, hamiltonian::hamiltonian_ni, paper, siso, sweep_ni, SweepOptions};
use offboard::lti::{StateSpace, TransferFunction};

fn tf(num: &[f64], den: &[f64]) -> TransferFunction {
    TransferFunction::new(num.to_vec(), den.to_vec()).unwrap()
}

#[test]
fn crossings_equal_exact_polynomial_roots() {
    let cases = [
        tf(&[1.0, -1.0], &[1.0, 2.0, 1.0]), // rel. degree 1, crossing at √3
        tf(&[1.0], &[1.0, 3.0, 3.0, 1.0]),  // rel. degree 3, crossing at √3
        tf(&[1.0, 8.0], &[1.0, 7.0, 14.0, 8.0]), // rel. degree 2, not NI
        tf(&[1.0], &[1.0, 0.01, 1.0]),      // SNI, lightly damped
        tf(&[1.0, 3.0], &[1.0, 7.0, 14.0, 8.0]), // rel. degree 2, SNI
        tf(&[1.0], &[1.0, 1.0]),
    ];
    for g in &cases {
        let exact = analysis::properties(g);
        let roots: Vec<f64> = siso::imag_poly(g)
            .positive_roots()
            .iter()
            .map(|x| x.sqrt())
            .collect();
        let h = hamiltonian_ni(&g.to_state_space(), 1e-9).unwrap();
        assert_eq!(
            h.crossings.len(),
            roots.len(),
            "{g}: {:?} vs {roots:?}",
            h.crossings
        );
        for (a, b) in h.crossings.iter().zip(&roots) {
            assert!((a - b).abs() < 1e-6 * b, "{g}: {a} vs {b}");
        }
        assert_eq!(h.ni.verdict, exact.ni.verdict, "{g}: {}", h.ni.detail);
        assert_eq!(h.sni.verdict, exact.sni.verdict, "{g}: {}", h.sni.detail);
    }
    // √3 for the first two.
    let h = hamiltonian_ni(&cases[1].to_state_space(), 1e-9).unwrap();
    assert!(h.reciprocal && (h.crossings[0] - 3f64.sqrt()).abs() < 1e-9);
}

#[test]
fn paper_plant_is_sni_by_hamiltonian() {
    for g in paper::plant() {
        let h = hamiltonian_ni(&g.to_state_space(), 1e-9).unwrap();
        assert!(
            h.crossings.is_empty() && h.sni.verdict,
            "{g}: {}",
            h.sni.detail
        );
    }
    let ss = StateSpace::block_diag(
        &paper::plant()
            .iter()
            .map(|g| g.to_state_space())
            .collect::<Vec<_>>(),
    )
    .unwrap();
    let h = hamiltonian_ni(&ss, 1e-9).unwrap();
    assert!(h.reciprocal, "CB is ~1e-13 for five channels");
    assert!(h.ni.verdict && h.sni.verdict, "{}", h.sni.detail);
    // The controllers n2, n3 are not NI: crossings found, verdict false.
    let n2 = &paper::controller()[1];
    let h = hamiltonian_ni(&n2.to_state_space(), 1e-9).unwrap();
    assert!(!h.ni.verdict, "{}", h.ni.detail);
}

#[test]
fn coupled_mimo_agrees_with_sweep() {
    let a = DMatrix::from_row_slice(2, 2, &[-1.0, 2.0, -2.0, -1.0]);
    let y = DMatrix::from_row_slice(2, 2, &[1.0, 0.2, 0.2, 1.0]);
    let c = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.3, 1.0]);
    let good = StateSpace::new(
        a.clone(),
        -(&a * &y * c.transpose()),
        c.clone(),
        DMatrix::zeros(2, 2),
    )
    .unwrap();
    let bad_b = -(&a * &y * c.transpose()) + DMatrix::from_row_slice(2, 2, &[0.0, 3.0, -3.0, 0.0]);
    let bad = StateSpace::new(a, bad_b, c, DMatrix::zeros(2, 2)).unwrap();
    for sys in [&good, &bad] {
        let h = hamiltonian_ni(sys, 1e-9).unwrap();
        let (ni, sni) = sweep_ni(sys, &SweepOptions::default());
        assert_eq!(h.ni.verdict, ni.verdict, "{} / {}", h.ni.detail, ni.detail);
        assert_eq!(h.sni.verdict, sni.verdict);
    }
    assert!(hamiltonian_ni(&good, 1e-9).unwrap().sni.verdict);
    // Every Hamiltonian crossing of the bad case is a zero of det j(G − G*).
    let h = hamiltonian_ni(&bad, 1e-9).unwrap();
    assert!(!h.crossings.is_empty());
    for &w in &h.crossings {
        let g = bad.freq_response(w);
        let m = (&g - g.adjoint()) * nalgebra::Complex::new(0.0, 1.0);
        let det = m.determinant().norm();
        let scale = m.norm().powi(2);
        assert!(det <= 1e-8 * scale, "ω={w}: det {det:e}");
    }
}
