//! LTI toolkit against closed forms: exact ZOH and Tustin of 1/(s+1), the paper's stiff
//! controller gains discretised at 1 kHz (DC gain and analytic step responses), and the
//! TF -> SS -> eval round trip at many frequencies (1e-9 relative).

use nalgebra::{Complex, DVector};
use offboard::lti::{SisoDiscrete, StateSpace, TransferFunction, SISO_MAX_ORDER};

fn tf(num: &[f64], den: &[f64]) -> TransferFunction {
    TransferFunction::new(num.to_vec(), den.to_vec()).expect("valid tf")
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

fn logspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| 10f64.powf(lo + (hi - lo) * k as f64 / (n - 1) as f64))
        .collect()
}

/// Paper plant (13)-(18), as printed (seconds).
fn paper_plant() -> Vec<TransferFunction> {
    vec![
        tf(&[0.237e-4, 0.352e-4], &[1.0, 0.00630, 0.436e-4]),
        tf(&[0.266e-13, 0.271e-4], &[1.0, 0.00663, 0.368e-4]),
        tf(&[0.877e-13, 0.238e-4], &[1.0, 0.00637, 0.307e-4]),
        tf(&[0.611e-16, 0.483e-4], &[1.0, 0.01231, 0.521e-4]),
        tf(&[0.762e-13, 0.568e-4], &[1.0, 0.01357, 0.585e-4]),
        tf(&[0.142e-13, 0.149e-3], &[1.0, 0.00319, 0.133e-3]),
    ]
}

/// Paper controller, Section V.
fn paper_controller() -> Vec<TransferFunction> {
    let att = |rho: f64| tf(&[120.0], &[1.0, 5.0 + rho, 5.0 * rho]);
    vec![
        tf(&[1e7], &[1.0, 15.0]),
        tf(&[8e7, 16e7], &[1.0, 100.0]),
        tf(&[8e7, 16e7], &[1.0, 80.0]),
        att(90.0),
        att(20.0),
        att(30.0),
    ]
}

#[test]
fn zoh_first_order_matches_closed_form() {
    let g = tf(&[1.0], &[1.0, 1.0]);
    for dt in [1e-3, 0.01, 0.1, 1.0] {
        let d = g.to_state_space().discretize_zoh(dt).unwrap();
        // Pole maps to e^{-dt} exactly (1x1 Ad).
        assert!(rel(d.ad[(0, 0)], (-dt).exp()) < 1e-14, "dt={dt}");
        // H(z) = (1 - e^{-dt}) / (z - e^{-dt}) at points on the unit circle.
        for th in [0.1, 0.7, 2.0, 3.0] {
            let z = Complex::from_polar(1.0, th);
            let want = Complex::new(1.0 - (-dt).exp(), 0.0) / (z - (-dt).exp());
            let got = d.eval_z(z)[(0, 0)];
            assert!(
                (got - want).norm() <= 1e-13 * want.norm(),
                "dt={dt} th={th}"
            );
        }
        // Step invariance: y[k] = 1 - e^{-k dt}.
        let mut x = DVector::zeros(1);
        let u = DVector::from_element(1, 1.0);
        for k in 0..50 {
            let y = d.step(&mut x, &u)[0];
            let want = 1.0 - (-(k as f64) * dt).exp();
            assert!((y - want).abs() < 1e-13, "k={k} y={y} want={want}");
        }
    }
}

#[test]
fn tustin_first_order_matches_closed_form() {
    let g = tf(&[1.0], &[1.0, 1.0]);
    let dt = 0.05;
    let d = g.to_state_space().discretize_tustin(dt, None).unwrap();
    for th in [0.05, 0.5, 1.5, 3.1] {
        let z = Complex::from_polar(1.0, th);
        // s = (2/dt)(z-1)/(z+1) substituted into 1/(s+1): dt(z+1) / ((2+dt) z + dt - 2).
        let want = (z + 1.0) * dt / (z * (2.0 + dt) + (dt - 2.0));
        let got = d.eval_z(z)[(0, 0)];
        assert!((got - want).norm() <= 1e-13 * want.norm(), "th={th}");
    }
    // Pre-warped at w: H(e^{jw dt}) == G(jw) exactly.
    let w = 20.0;
    let dp = g.to_state_space().discretize_tustin(dt, Some(w)).unwrap();
    let got = dp.eval_z(Complex::from_polar(1.0, w * dt))[(0, 0)];
    let want = g.freq_response(w);
    assert!((got - want).norm() <= 1e-12 * want.norm());
    // And without pre-warping it does not match (the test can fail).
    let got0 = d.eval_z(Complex::from_polar(1.0, w * dt))[(0, 0)];
    assert!((got0 - want).norm() > 1e-3 * want.norm());
    assert!(g.to_state_space().discretize_tustin(dt, Some(1e6)).is_err());
}

#[test]
fn stiff_paper_gains_at_1khz_step_responses() {
    let dt = 1e-3;
    // n1 = 1e7/(s+15): y(t) = (1e7/15)(1 - e^{-15 t}).
    let n1 = tf(&[1e7], &[1.0, 15.0]).discretize_zoh(dt).unwrap();
    assert!(rel(n1.dc_gain().unwrap(), 1e7 / 15.0) < 1e-12);
    let mut x = [0.0; SISO_MAX_ORDER];
    for k in 0..3000 {
        let y = n1.step(&mut x, 1.0);
        let want = 1e7 / 15.0 * (1.0 - (-15.0 * k as f64 * dt).exp());
        assert!(
            (y - want).abs() <= 1e-10 * 1e7 / 15.0,
            "k={k} y={y} want={want}"
        );
    }
    // n2 = 8e7(s+2)/(s+100): y(t) = 8e7 (0.02 + 0.98 e^{-100 t}); n3 with 80.
    for rho in [100.0, 80.0] {
        let n = tf(&[8e7, 16e7], &[1.0, rho]).discretize_zoh(dt).unwrap();
        assert!(rel(n.dc_gain().unwrap(), 16e7 / rho) < 1e-12);
        let mut x = [0.0; SISO_MAX_ORDER];
        for k in 0..1000 {
            let y = n.step(&mut x, 1.0);
            let t = k as f64 * dt;
            let want = 8e7 * (2.0 / rho + (1.0 - 2.0 / rho) * (-rho * t).exp());
            assert!((y - want).abs() <= 1e-10 * 8e7, "rho={rho} k={k}");
        }
    }
    // Tustin keeps the DC gain exactly as well.
    let t1 = tf(&[1e7], &[1.0, 15.0])
        .discretize_tustin(dt, None)
        .unwrap();
    assert!(rel(t1.dc_gain().unwrap(), 1e7 / 15.0) < 1e-12);
    // Plant channels with 1e-5 .. 1e-16 coefficients: DC gains b0/a0 survive.
    for g in paper_plant() {
        let d = g.discretize_zoh(dt).unwrap();
        assert!(rel(d.dc_gain().unwrap(), g.dc_gain()) < 1e-8, "{g}");
    }
}

#[test]
fn second_order_zoh_matches_modal_step_response() {
    // ψ plant channel (18): y(t) = G(0) + Σ_p r_p e^{pt}/p  with residues r_p of G at its poles.
    let g = &paper_plant()[5];
    let poles = g.poles();
    let dt = 1.0; // the channel is slow (ω_n = 0.0115 rad/s)
    let d = g.discretize_zoh(dt).unwrap();
    let mut x = [0.0; SISO_MAX_ORDER];
    let dden = offboard::lti::poly::polyder(&g.den);
    for k in 0..3000 {
        let y = d.step(&mut x, 1.0);
        let t = k as f64 * dt;
        let mut want = Complex::new(g.dc_gain(), 0.0);
        for &p in &poles {
            let r =
                offboard::lti::poly::polyval(&g.num, p) / offboard::lti::poly::polyval(&dden, p);
            want += r * (p * t).exp() / p;
        }
        assert!((y - want.re).abs() < 1e-11, "k={k} y={y} want={}", want.re);
    }
}

#[test]
fn tf_to_ss_round_trip_many_frequencies() {
    let mut systems = paper_plant();
    systems.extend(paper_controller());
    // Loop transfers (orders 3 and 4, coefficients spanning 20 decades).
    for (g, n) in paper_plant().iter().zip(paper_controller().iter()) {
        systems.push(g.series(n));
    }
    systems.push(tf(&[1.0, -1.0], &[1.0, 2.0, 1.0]));
    systems.push(tf(&[2.0, 1.0, 3.0], &[1.0, 0.01, 1.0]));
    for g in &systems {
        let ss = g.to_state_space();
        for w in logspace(-6.0, 6.0, 241) {
            let a = g.freq_response(w);
            let b = ss.freq_response(w)[(0, 0)];
            assert!(
                (a - b).norm() <= 1e-9 * a.norm(),
                "{g} at w={w}: tf {a} ss {b}"
            );
        }
        // Poles agree.
        let mut p1: Vec<_> = g.poles();
        let mut p2: Vec<_> = ss.poles();
        let key = |z: &Complex<f64>| (z.re, z.im);
        p1.sort_by(|a, b| key(a).partial_cmp(&key(b)).unwrap());
        p2.sort_by(|a, b| key(a).partial_cmp(&key(b)).unwrap());
        for (a, b) in p1.iter().zip(p2.iter()) {
            assert!(
                (a - b).norm() <= 1e-8 * a.norm().max(1e-12),
                "{g}: {a} vs {b}"
            );
        }
        assert_eq!(g.is_stable(), ss.is_stable());
    }
}

#[test]
fn block_diag_is_diagonal_transfer_matrix() {
    let chans = paper_controller();
    let ss: Vec<StateSpace> = chans.iter().map(|g| g.to_state_space()).collect();
    let big = StateSpace::block_diag(&ss).unwrap();
    assert_eq!((big.n_outputs(), big.n_inputs(), big.n_states()), (6, 6, 9));
    let w = 0.3;
    let m = big.freq_response(w);
    for i in 0..6 {
        for j in 0..6 {
            if i == j {
                let want = chans[i].freq_response(w);
                assert!((m[(i, j)] - want).norm() <= 1e-10 * want.norm());
            } else {
                assert_eq!(m[(i, j)].norm(), 0.0);
            }
        }
    }
    let d = big.discretize_zoh(1e-3).unwrap();
    let dc = d.dc_gain().unwrap();
    for i in 0..6 {
        assert!(rel(dc[(i, i)], chans[i].dc_gain()) < 1e-9);
    }
    // SISO stepper refuses a MIMO system.
    assert!(SisoDiscrete::from_discrete(&d).is_err());
}
