//! The winding-number verdict agrees with the eigenvalues of the closed-loop network state
//! space (N plants in negative feedback with β K ⊗ Σc, corrected (19)) at 0.99 β* (stable) and
//! 1.01 β* (unstable), for path, ring and star; and Z equals the count of RHP eigenvalues. The
//! exact count (the factors' Routh arrays) flips exactly at β*: Z = 0 at β*(1 − ε) and Z > 0 at
//! β*(1 + ε) down to ε = 1e-7, as the sampled count on a denser grid says.

use offboard::analysis::{network, paper};
use offboard::lti::{eigenvalues_real, TransferFunction};

/// β* from the exact per-channel crossings (what `analyze` reports, without its sweeps).
fn beta_star(
    plant: &[TransferFunction],
    ctrl: &[TransferFunction],
    k: &nalgebra::DMatrix<f64>,
) -> f64 {
    let margins: Vec<_> = plant
        .iter()
        .zip(ctrl)
        .map(|(g, n)| network::channel_margin("", &n.series(g)))
        .collect();
    let lmax = *network::k_spectrum(k).unwrap().eigenvalues.last().unwrap();
    network::beta_star_diagonal(&margins, lmax).unwrap().0
}

#[test]
fn winding_matches_closed_loop_eigenvalues_around_beta_star() {
    let plant = paper::plant();
    let ctrl = paper::controller();
    let loops: Vec<_> = plant.iter().zip(&ctrl).map(|(g, n)| n.series(g)).collect();
    for (name, k) in [
        ("path", paper::path_k()),
        ("ring", paper::ring_k()),
        ("star", paper::star_k()),
    ] {
        let bs = beta_star(&plant, &ctrl, &k);
        let ks = network::k_spectrum(&k).unwrap();
        for (factor, stable) in [(0.99, true), (1.01, false), (0.5, true)] {
            let beta = factor * bs;
            let cl = network::closed_loop_check(&plant, &ctrl, &k, beta).unwrap();
            let w = network::winding_diagonal(&loops, &ks.eigenvalues, beta, &Default::default());
            println!(
                "{name} β = {factor}·β*: max Re λ per channel {:?}, Z = {}",
                cl.max_real_per_channel, w.z_closed
            );
            assert_eq!(cl.stable, stable, "{name} state space at {factor} β*");
            assert_eq!(w.stable, stable, "{name} winding at {factor} β*");
            assert!(
                w.non_integer < 1e-6,
                "winding not integral: {}",
                w.non_integer
            );
            // Z equals the number of RHP closed-loop eigenvalues, channel by channel summed.
            assert_eq!(w.z_closed, cl.rhp_count as i64, "{name} at {factor} β*");
            if !stable {
                // Only yaw goes unstable just past β*.
                let worst = cl
                    .max_real_per_channel
                    .iter()
                    .enumerate()
                    .max_by(|a, b| a.1.total_cmp(b.1))
                    .unwrap()
                    .0;
                assert_eq!(worst, 5);
            }
        }
        // Far past β*: more locus pairs cross (path, ring), still counted right.
        let beta = 3.0 * bs;
        let w = network::winding_diagonal(&loops, &ks.eigenvalues, beta, &Default::default());
        let z = network::closed_loop_check(&plant, &ctrl, &k, beta)
            .unwrap()
            .rhp_count as i64;
        assert!(z >= 2);
        assert_eq!(w.z_closed, z, "{name} at 3 β*");
    }
}

#[test]
fn winding_matrix_path_agrees_with_diagonal_path() {
    // The generic det(I + β λ_i M(jω)) path on the block-diagonal loop realisation.
    let loops: Vec<_> = paper::plant()
        .iter()
        .zip(paper::controller().iter())
        .map(|(g, n)| n.series(g))
        .collect();
    // Attitude channels only (their crossings set β*); x, y, z are covered by the test above.
    let att: Vec<_> = loops[3..].to_vec();
    let ss = offboard::lti::StateSpace::block_diag(
        &att.iter().map(|l| l.to_state_space()).collect::<Vec<_>>(),
    )
    .unwrap();
    let ks = network::k_spectrum(&paper::path_k()).unwrap();
    for beta in [1.0, 29.0, 32.0, 200.0] {
        let a = network::winding_diagonal(&att, &ks.eigenvalues, beta, &Default::default());
        let b = network::winding_matrix(&ss, &ks.eigenvalues, beta, &Default::default());
        assert_eq!(a.z_closed, b.z_closed, "β = {beta}");
    }
    // Multivariable gain margin of the 3×3 loop equals the smallest SISO margin (yaw, 114.76).
    let omega = network::logspace(1e-3, 10.0, 4000);
    let (kappa, w) = network::multivariable_gain_margin(&ss, &omega)
        .unwrap()
        .unwrap();
    let gm = network::channel_margin("yaw", &att[2]).gain_margin.unwrap();
    assert!((kappa - gm).abs() < 1e-6 * gm, "κ* {kappa} vs {gm}");
    assert!((w - 0.1175).abs() < 1e-3);
}

#[test]
fn full_network_state_space_flips_at_beta_star() {
    // All six channels in one (6·N·4-ish)-state matrix, eigenvalues computed together.
    let plant = paper::plant();
    let ctrl = paper::controller();
    let k = paper::path_k();
    let bs = beta_star(&plant, &ctrl, &k);
    let max_re = |beta: f64| {
        let a = network::network_closed_loop(&plant, &ctrl, &k, beta).unwrap();
        assert_eq!(a.nrows(), 6 * (3 * 3 + 3 * 4));
        eigenvalues_real(&a)
            .unwrap()
            .iter()
            .map(|z| z.re)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let below = max_re(0.99 * bs);
    let above = max_re(1.01 * bs);
    println!("full network: max Re λ at 0.99 β* = {below:e}, at 1.01 β* = {above:e}");
    assert!(below < 0.0 && above > 0.0);
    // NI_THEORY §6: +1.6e-5 in the ψ channel at 1.01 β*.
    assert!((above - 1.6e-5).abs() < 0.1e-5, "{above}");
}

#[test]
fn exact_winding_agrees_with_the_dense_count_on_either_side_of_beta_star() {
    // Holds at β*(1 − ε), fails at β*(1 + ε): the exact count (Routh arrays of the factors)
    // against the sampled count on a four times denser grid with a four times finer phase step,
    // for ε down to 1e-7.
    let plant = paper::plant();
    let ctrl = paper::controller();
    let loops: Vec<_> = plant.iter().zip(&ctrl).map(|(g, n)| n.series(g)).collect();
    let pz: Vec<_> = loops
        .iter()
        .map(offboard::analysis::siso::PoleZero::of)
        .collect();
    let dense = network::WindingOptions {
        points_per_decade: 40,
        max_phase_step: std::f64::consts::PI / 64.0,
        ..Default::default()
    };
    for (name, k) in [
        ("path", paper::path_k()),
        ("ring", paper::ring_k()),
        ("star", paper::star_k()),
    ] {
        let bs = beta_star(&plant, &ctrl, &k);
        let ev = network::k_spectrum(&k).unwrap().eigenvalues;
        // The factors with the largest λ (one on path and ring, several on the star) cross.
        let lmax = *ev.last().unwrap();
        let crossing = 2 * ev
            .iter()
            .filter(|&&l| (l - lmax).abs() < 1e-9 * lmax)
            .count() as i64;
        for eps in [1e-2, 1e-4, 1e-7] {
            let betas = [bs * (1.0 - eps), bs * (1.0 + eps)];
            let exact =
                network::winding_diagonal_betas(&loops, &pz, &ev, &betas, &Default::default());
            for (r, (&b, z)) in exact.iter().zip(betas.iter().zip([0, crossing])) {
                let d = network::winding_sampled_diagonal(&loops, &pz, &ev, b, &dense);
                println!(
                    "{name} ε = {eps:e} β = {b}: exact Z = {} (smallest factor {:.2e}), dense Z = {} ({} evaluations, smallest factor {:.2e})",
                    r.z_closed, r.min_factor_abs, d.z_closed, d.evaluations, d.min_factor_abs
                );
                assert!(r.exact, "{name} at {b}: Routh arrays undecided");
                assert_eq!(r.z_closed, z, "{name} exact at {b}");
                assert_eq!(d.z_closed, z, "{name} dense at {b}");
                assert_eq!(r.stable, z == 0);
                assert!(d.non_integer < 1e-6);
            }
        }
        // At β* itself a closed-loop pair sits on the axis (within rounding): the Routh
        // arrays do not decide it and the sampled count is used.
        let at = network::winding_diagonal_betas(&loops, &pz, &ev, &[bs], &Default::default());
        println!(
            "{name} at β*: exact {}, smallest factor {:.2e}",
            at[0].exact, at[0].min_factor_abs
        );
        assert!(
            !at[0].exact,
            "{name}: the Routh count decided a pole on the axis"
        );
    }
}
