//! Textbook boundary cases of the property tests: 1/(s+1) NI; (s−1)/(s+1)² not NI; a lightly
//! damped mode NI/SNI; relative-degree-2 SNI; imaginary-axis poles (Def. 3 residues); cases that
//! hold at a parameter value x and fail at x + ε; the MIMO sweep agreeing with the exact test.

use nalgebra::DMatrix;
use offboard::analysis::{self, siso, sweep_ni, sweep_passive, SweepOptions};
use offboard::lti::{StateSpace, TransferFunction};

fn tf(num: &[f64], den: &[f64]) -> TransferFunction {
    TransferFunction::new(num.to_vec(), den.to_vec()).unwrap()
}

#[test]
fn first_order_lag_is_sni_and_strictly_passive() {
    let p = analysis::properties(&tf(&[1.0], &[1.0, 1.0]));
    assert!(p.stable.verdict && p.ni.verdict && p.sni.verdict);
    assert!(p.passive.verdict && p.strictly_passive.verdict);
}

#[test]
fn non_minimum_phase_is_not_ni() {
    let g = tf(&[1.0, -1.0], &[1.0, 2.0, 1.0]);
    let p = analysis::properties(&g);
    assert!(p.stable.verdict);
    assert!(!p.ni.verdict && !p.sni.verdict);
    assert_eq!(p.ni.closed_form, Some(false));
    // Evidence: Im G > 0 where reported.
    assert!(p.ni.min_eig < 0.0);
    assert!(g.freq_response(p.ni.worst_omega).im > 0.0);
}

#[test]
fn lightly_damped_mode_is_sni() {
    let g = tf(&[1.0], &[1.0, 0.01, 1.0]);
    let p = analysis::properties(&g);
    assert!(p.ni.verdict && p.sni.verdict && !p.passive.verdict);
    assert_eq!(p.sni.closed_form, Some(true));
    let (ni, sni) = sweep_ni(&g.to_state_space(), &SweepOptions::default());
    assert!(ni.verdict && sni.verdict, "{}", sni.detail);
}

#[test]
fn relative_degree_two_is_sni() {
    // 1/(s+1)², and (s+3)/((s+1)(s+2)(s+4)) whose phase tends to −π from above
    // (−π + 4/ω), checked independently on a fine grid: max Im G = −4e-12 < 0.
    for g in [
        tf(&[1.0], &[1.0, 2.0, 1.0]),
        tf(&[1.0, 3.0], &[1.0, 7.0, 14.0, 8.0]),
    ] {
        let p = analysis::properties(&g);
        assert!(p.ni.verdict && p.sni.verdict, "{g}: {}", p.sni.detail);
    }
    // Moving the zero to −8 (beyond the pole sum 1+2+4) gives phase −π + (7−8)/ω < −π at
    // high ω: not NI (fine grid: max Im G = +1.6e-4).
    assert!(
        !analysis::properties(&tf(&[1.0, 8.0], &[1.0, 7.0, 14.0, 8.0]))
            .ni
            .verdict
    );
    // Relative degree 3 with a lag chain: 1/(s+1)^3 is NOT NI (phase passes −π).
    let g3 = tf(&[1.0], &[1.0, 3.0, 3.0, 1.0]);
    let p = analysis::properties(&g3);
    assert!(!p.ni.verdict);
    // The crossing of −Im G = 0 is at ω = √3 (phase −π of 1/(s+1)^3).
    let q = siso::imag_poly(&g3);
    let roots = q.positive_roots();
    assert_eq!(roots.len(), 1);
    assert!((roots[0].sqrt() - 3f64.sqrt()).abs() < 1e-12);
}

#[test]
fn second_order_boundary_holds_at_x_fails_at_x_plus_eps() {
    // G = (b1 s + 1)/(s² + s + 1): NI ⇔ a1 b0 − a0 b1 = 1 − b1 ≥ 0, i.e. b1 ≤ 1.
    let at = |b1: f64| analysis::properties(&tf(&[b1, 1.0], &[1.0, 1.0, 1.0]));
    let p = at(1.0);
    assert!(
        p.ni.verdict && p.sni.verdict,
        "b1 = 1: q(x) = x > 0 on (0, ∞)"
    );
    for eps in [1e-6, 1e-9] {
        let p = at(1.0 + eps);
        assert!(!p.ni.verdict, "b1 = 1 + {eps}");
        assert_eq!(p.ni.closed_form, Some(false));
    }
    let p = at(1.0 - 1e-9);
    assert!(p.ni.verdict && p.sni.verdict);
    // b1 ≥ 0 boundary: (b1 s + 1)/(s²+s+1) with b1 = 0 is SNI; b1 = −ε is not NI (q(x) < 0 for
    // large x).
    assert!(at(0.0).sni.verdict);
    assert!(!at(-1e-9).ni.verdict);
    // Passivity boundary: (s + c)/(s² + s + 1): Re ∝ c + (1 − c)ω² ... ≥ 0 ⇔ 0 ≤ c ≤ 1.
    let pr = |c: f64| analysis::properties(&tf(&[1.0, c], &[1.0, 1.0, 1.0]));
    assert!(pr(1.0).passive.verdict);
    assert!(!pr(1.0 + 1e-9).passive.verdict);
    assert!(pr(1e-9).strictly_passive.verdict);
    assert!(
        pr(0.0).passive.verdict && !pr(0.0).strictly_passive.verdict,
        "Re G(0) = 0"
    );
    assert!(!pr(-1e-9).passive.verdict);
}

#[test]
fn ni_but_not_sni_when_im_part_touches_zero() {
    // A static gain: Im G ≡ 0, so NI holds with equality everywhere and SNI fails.
    let p = analysis::properties(&tf(&[2.0], &[1.0]));
    assert!(p.ni.verdict && !p.sni.verdict);
    // (s + 1)/(s + 1)-type feedthrough plus lag: G = 1 + 1/(s+1) is SNI (Im < 0).
    assert!(
        analysis::properties(&tf(&[1.0, 2.0], &[1.0, 1.0]))
            .sni
            .verdict
    );
}

#[test]
fn imaginary_axis_poles_follow_def_3() {
    // 1/s: NI (simple pole at 0), not SNI (not stable), not passive (not in RH∞).
    let p = analysis::properties(&tf(&[1.0], &[1.0, 0.0]));
    assert!(p.ni.verdict && !p.sni.verdict && !p.stable.verdict);
    // 1/(s² + 1): residue of jG at j is 1/2 ≥ 0: NI.
    assert!(
        analysis::properties(&tf(&[1.0], &[1.0, 0.0, 1.0]))
            .ni
            .verdict
    );
    // −1/(s² + 1): residue −1/2: not NI.
    assert!(
        !analysis::properties(&tf(&[-1.0], &[1.0, 0.0, 1.0]))
            .ni
            .verdict
    );
    // 1/s²: double pole at 0 with lim s²G = 1 ≥ 0: NI; −1/s² is not.
    assert!(
        analysis::properties(&tf(&[1.0], &[1.0, 0.0, 0.0]))
            .ni
            .verdict
    );
    assert!(
        !analysis::properties(&tf(&[-1.0], &[1.0, 0.0, 0.0]))
            .ni
            .verdict
    );
    // Unstable pole: not NI.
    assert!(!analysis::properties(&tf(&[1.0], &[1.0, -1.0])).ni.verdict);
}

#[test]
fn mimo_sweep_agrees_with_exact_test_and_detects_coupling() {
    let cases = [
        tf(&[1.0], &[1.0, 1.0]),
        tf(&[1.0, -1.0], &[1.0, 2.0, 1.0]),
        tf(&[1.0], &[1.0, 0.01, 1.0]),
        tf(&[1.0], &[1.0, 3.0, 3.0, 1.0]),
        tf(&[8e7, 16e7], &[1.0, 100.0]),
        tf(&[0.266e-13, 0.271e-4], &[1.0, 0.00663, 0.368e-4]),
    ];
    let opts = SweepOptions::default();
    for g in &cases {
        let exact = analysis::properties(g);
        let (ni, sni) = sweep_ni(&g.to_state_space(), &opts);
        let (pr, _) = sweep_passive(&g.to_state_space(), &opts);
        assert_eq!(ni.verdict, exact.ni.verdict, "{g}: {}", ni.detail);
        assert_eq!(sni.verdict, exact.sni.verdict, "{g}: {}", sni.detail);
        assert_eq!(pr.verdict, exact.passive.verdict, "{g}: {}", pr.detail);
    }
    // 2×2 symmetric-coupled SNI system G = C (sI − A)^-1 B with B = −A Y Cᵀ, Y > 0, A Hurwitz
    // and A Y + Y Aᵀ < 0 (NI lemma, §1.2): SNI by construction.
    let a = DMatrix::from_row_slice(2, 2, &[-1.0, 2.0, -2.0, -1.0]);
    // A Y + Y Aᵀ = [[-1.2, -0.4], [-0.4, -2.8]] < 0.
    let y = DMatrix::from_row_slice(2, 2, &[1.0, 0.2, 0.2, 1.0]);
    let c = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.3, 1.0]);
    let b = -(&a * &y * c.transpose());
    let g = StateSpace::new(a.clone(), b, c.clone(), DMatrix::zeros(2, 2)).unwrap();
    let (ni, sni) = sweep_ni(&g, &opts);
    assert!(ni.verdict && sni.verdict, "{}", sni.detail);
    // Break it with an antisymmetric-in-phase coupling: B' = B + [[0, 3], [−3, 0]]-ish — the
    // sweep must find a frequency with a negative eigenvalue.
    let b_bad = -(&a * &y * c.transpose()) + DMatrix::from_row_slice(2, 2, &[0.0, 3.0, -3.0, 0.0]);
    let g_bad = StateSpace::new(a, b_bad, c, DMatrix::zeros(2, 2)).unwrap();
    let (ni, _) = sweep_ni(&g_bad, &opts);
    assert!(!ni.verdict, "{}", ni.detail);
    assert!(ni.min_eig < 0.0);
}
