//! Bad input to `analyze` gets a typed error, never a panic; a graph that violates Property 1
//! is reported as such (no β*, not stable).

use nalgebra::DMatrix;
use offboard::analysis::{self, paper, AnalysisError, AnalysisInput};
use offboard::lti::TransferFunction;

fn input(k: DMatrix<f64>, beta: f64) -> AnalysisInput {
    AnalysisInput::new(paper::plant(), paper::controller(), k, beta)
}

#[test]
fn typed_errors() {
    let mut i = input(paper::path_k(), 1.0);
    i.controller.pop();
    assert!(matches!(
        analysis::analyze(&i),
        Err(AnalysisError::ChannelCount { .. })
    ));

    for b in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            analysis::analyze(&input(paper::path_k(), b)),
            Err(AnalysisError::BadBeta(_))
        ));
    }

    let mut k = paper::path_k();
    k[(0, 1)] += 0.5;
    assert!(matches!(
        analysis::analyze(&input(k, 1.0)),
        Err(AnalysisError::KMatrix(_))
    ));
    assert!(matches!(
        analysis::analyze(&input(DMatrix::zeros(2, 3), 1.0)),
        Err(AnalysisError::KMatrix(_))
    ));
    let mut k = paper::path_k();
    k[(2, 2)] = f64::NAN;
    assert!(matches!(
        analysis::analyze(&input(k, 1.0)),
        Err(AnalysisError::KMatrix(_))
    ));

    let mut i = input(paper::path_k(), 1.0);
    i.controller[0] = TransferFunction::new(vec![1.0], vec![1.0, 0.0]).unwrap(); // integrator
    let e = analysis::analyze(&i).unwrap_err();
    assert!(matches!(e, AnalysisError::ImaginaryAxisPole { .. }));
    assert!(e.to_string().contains("channel x"), "{e}");
}

#[test]
fn property1_violation_is_reported() {
    // Leader pinned to nobody: K = L is singular.
    let k = paper::k_from_edges(6, &[(0, 1), (1, 2), (2, 3), (3, 4), (4, 5)], &[0.0; 6]);
    let r = analysis::analyze(&input(k, 1.0)).unwrap();
    assert!(!r.network.property1);
    assert!(r.beta_star.is_none());
    assert!(!r.stable_at_beta);
    assert!(r.network.k_eigenvalues[0].abs() < 1e-12);
}

#[test]
fn hand_built_degenerate_tf_does_not_panic() {
    // Public fields allow an unvalidated value; the toolkit must not panic on it.
    let g = TransferFunction {
        num: vec![],
        den: vec![1.0, 1.0],
    };
    let _ = g.to_state_space();
    let _ = g.high_frequency_gain();
    let _ = analysis::properties(&g);
}
