//! NI-constrained identification on synthetic data from a known channel (NI_THEORY §2.4 demo):
//! 43.56/(s² + 6.336 s + 43.56) (ω_n = 6.6, ζ = 0.48), Ts = 10 ms, 60 s, square waves of
//! periods 4 s and 13 s, output noise σ = 0.02 from a tiny deterministic PRNG, with and without
//! an unmodelled 30 ms input delay. Independent checks: the true poles, the exact SISO NI test of
//! the analysis module, and the closed form against the Clarabel SDP.

use nalgebra::{Complex, DMatrix};
use offboard::analysis;
#[cfg(feature = "sdp")]
use offboard::ident::ni_fit;
use offboard::ident::{self, linalg::logm, BMethod, Data, Face, FitOptions};
use offboard::lti::TransferFunction;

/// xorshift64* + Box–Muller: a deterministic Gaussian stream.
struct Rng(u64);
impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
}

const TS: f64 = 0.01;

fn truth() -> TransferFunction {
    TransferFunction::new(vec![43.56], vec![1.0, 6.336, 43.56]).unwrap()
}

/// Estimation input: the mean of square waves of 4 s and 13 s (levels −1, 0, 1), 60 s.
fn input(periods: &[f64], secs: f64) -> Vec<f64> {
    (0..(secs / TS).round() as usize)
        .map(|k| offboard::runtime::identify::excitation(k as f64 * TS, periods, 1.0))
        .collect()
}

/// ZOH simulation of the true channel, delayed by `delay` samples, plus noise.
fn data(u: &[f64], delay: usize, seed: u64) -> Data {
    let d = truth().to_state_space().discretize_zoh(TS).unwrap();
    let mut x = nalgebra::DVector::zeros(2);
    let mut rng = Rng(seed);
    let mut y = Vec::with_capacity(u.len());
    for k in 0..u.len() {
        y.push((&d.c * &x)[(0, 0)] + 0.02 * rng.gauss());
        let uk = if k >= delay { u[k - delay] } else { 0.0 };
        x = &d.ad * &x + &d.bd * uk;
    }
    Data {
        u: DMatrix::from_column_slice(u.len(), 1, u),
        y: DMatrix::from_column_slice(y.len(), 1, &y),
    }
}

fn assert_poles_close(p: &[Complex<f64>]) {
    let t = truth().poles();
    for z in &t {
        let best = p
            .iter()
            .map(|q| (q - z).norm() / z.norm())
            .fold(f64::INFINITY, f64::min);
        assert!(best < 0.05, "pole {z} not recovered within 5 %: {p:?}");
    }
}

fn opts(method: BMethod) -> FitOptions {
    FitOptions {
        method,
        offset: false,
        ..FitOptions::default()
    }
}

#[test]
fn logm_inverts_expm_on_complex_and_repeated_eigenvalues() {
    for a in [
        DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -43.56, -6.336]),
        DMatrix::from_row_slice(2, 2, &[-3.0, 1.0, 0.0, -3.0]), // defective (Jordan block)
        DMatrix::from_row_slice(3, 3, &[-1.0, 2.0, 0.0, -2.0, -1.0, 0.5, 0.0, 0.0, -0.2]),
    ] {
        let l = logm(&(&a * TS).exp()).unwrap() / TS;
        assert!((&l - &a).norm() < 1e-9 * a.norm(), "{l} vs {a}");
    }
    // No real logarithm for a sampled pole at z < 0.
    assert!(logm(&DMatrix::from_row_slice(1, 1, &[-0.5])).is_err());
}

#[test]
fn no_delay_constraint_inactive_poles_recovered_ni() {
    let u = input(&[4.0, 13.0], 60.0);
    let d = data(&u, 0, 7);
    let fit = ident::identify_channel("x", &d, None, TS, &opts(BMethod::Auto)).unwrap();
    assert_poles_close(&fit.poles());
    // Without the delay the unconstrained b1 is only noise around 0 (NI_THEORY: +0.037; here
    // −0.05 with this noise draw), so the constraint is inactive or nearly so.
    let b1_unc = fit.unconstrained_tf.num_padded()[1];
    assert!(b1_unc.abs() < 0.1, "unconstrained b1 = {b1_unc}");
    let p = analysis::properties(&fit.tf);
    assert!(
        p.stable.verdict && p.ni.verdict && p.sni.verdict,
        "{}",
        fit.tf
    );
    let b0 = fit.tf.num_padded()[2];
    assert!((b0 - fit.unconstrained_tf.num_padded()[2]).abs() < 0.02 * b0);
    assert!(fit.fit_estimation > 90.0, "fit {}", fit.fit_estimation);
    let dc = fit.tf.dc_gain();
    assert!((dc - 1.0).abs() < 0.05, "DC gain {dc}");
}

#[test]
fn delay_makes_unconstrained_fit_not_ni_and_constrained_fit_ni() {
    let u = input(&[4.0, 13.0], 60.0);
    let d = data(&u, 3, 11); // 30 ms unmodelled delay
    let ni = ident::identify_channel("x", &d, None, TS, &opts(BMethod::Auto)).unwrap();
    assert_poles_close(&ni.poles());
    // Unconstrained: b1 < 0 (the delay's phase lag beyond −π), shown NOT NI by the exact test.
    let unc = &ni.unconstrained_tf;
    let b1_unc = unc.num_padded()[1];
    assert!(b1_unc < 0.0, "unconstrained b1 = {b1_unc}");
    assert!(
        !analysis::properties(unc).ni.verdict,
        "{unc} should not be NI"
    );
    // Constrained: NI and SNI, on the face b1 = 0, with a valid certificate.
    let (b1, b0, face) = ni.closed_form.unwrap();
    assert_eq!(face, Face::B1Zero, "b1 = {b1}, b0 = {b0}");
    let p = analysis::properties(&ni.tf);
    assert!(
        p.stable.verdict && p.ni.verdict && p.sni.verdict,
        "{}",
        ni.tf
    );
    let y = ni.y_cert.as_ref().unwrap();
    assert!(y.clone().symmetric_eigen().eigenvalues.min() > 0.0);
    let l = -(&ni.ss.a * y + y * ni.ss.a.transpose());
    assert!(
        l.clone().symmetric_eigen().eigenvalues.min() > -1e-7 * l.norm(),
        "AY + YA' not <= 0"
    );
    assert!(
        ni.cert_residual.unwrap() < 1e-5,
        "certificate residual {:?}",
        ni.cert_residual
    );
    // Closed form and the SDP agree to 1e-6 (numerator coefficients, b0 ≈ 42). Without the
    // `sdp` feature there is no SDP to compare with, and asking for it says which feature.
    let diff = if cfg!(feature = "sdp") {
        let diff = ni.sdp_vs_closed_form.unwrap();
        assert!(diff < 1e-6, "closed form vs SDP differ by {diff}");
        let sdp = ident::identify_channel("x", &d, None, TS, &opts(BMethod::Sdp)).unwrap();
        for (a, b) in ni.tf.num_padded().iter().zip(sdp.tf.num_padded()) {
            assert!((a - b).abs() < 1e-6, "{} vs {}", ni.tf, sdp.tf);
        }
        diff
    } else {
        assert_eq!(ni.sdp_vs_closed_form, None);
        let e = ident::identify_channel("x", &d, None, TS, &opts(BMethod::Sdp)).unwrap_err();
        assert!(
            matches!(e, ident::IdentError::NeedsSdp(_))
                && e.to_string().contains("--features offboard/sdp"),
            "{e}"
        );
        f64::NAN
    };
    // The NI prior costs residual against the unconstrained fit (NI_THEORY: 0.0753 vs 0.0208).
    let plain = ident::identify_channel("x", &d, None, TS, &opts(BMethod::Unconstrained)).unwrap();
    assert!(ni.rms_residual > plain.rms_residual);
    eprintln!(
        "delay case: poles {:?}, unconstrained b1 = {b1_unc:.4}, NI b1 = {b1:.3e} b0 = {b0:.4}, rms {:.4} vs {:.4}, |cf - sdp| = {diff:.2e}",
        ni.poles(),
        ni.rms_residual,
        plain.rms_residual
    );
}

#[test]
fn validation_on_an_unused_period_fits() {
    let u = input(&[4.0, 13.0], 60.0);
    let v = input(&[7.0], 21.0);
    let fit = ident::identify_channel(
        "x",
        &data(&u, 0, 3),
        Some(&data(&v, 0, 5)),
        TS,
        &opts(BMethod::Auto),
    )
    .unwrap();
    assert!(
        fit.fit_validation.unwrap() > 90.0,
        "validation fit {:?}",
        fit.fit_validation
    );
}

#[cfg(feature = "sdp")]
#[test]
fn general_sdp_handles_third_order() {
    // A third-order NI channel, 1/(s + 5) + the demo channel (a sum of NI systems is NI); the
    // SDP path must return an NI model with a certificate.
    let g =
        TransferFunction::new(vec![1.0, 49.896, 261.36], vec![1.0, 11.336, 75.24, 217.8]).unwrap();
    let dsys = g.to_state_space().discretize_zoh(TS).unwrap();
    let u = input(&[4.0, 13.0], 60.0);
    let mut x = nalgebra::DVector::zeros(3);
    let mut rng = Rng(9);
    let y: Vec<f64> = u
        .iter()
        .map(|&uk| {
            let yk = (&dsys.c * &x)[(0, 0)] + 0.005 * rng.gauss();
            x = &dsys.ad * &x + &dsys.bd * uk;
            yk
        })
        .collect();
    let d = Data {
        u: DMatrix::from_column_slice(u.len(), 1, &u),
        y: DMatrix::from_column_slice(y.len(), 1, &y),
    };
    let fit = ident::identify_channel(
        "x",
        &d,
        None,
        TS,
        &FitOptions {
            order: 3,
            offset: false,
            ..FitOptions::default()
        },
    )
    .unwrap();
    let y = fit.y_cert.clone().unwrap();
    let l = -(&fit.ss.a * &y + &y * fit.ss.a.transpose());
    let pr = analysis::properties(&fit.tf);
    assert!(
        pr.ni.verdict,
        "{} {:?} eigY {} eigL {} poles {:?}",
        fit.tf,
        pr.ni,
        y.clone().symmetric_eigen().eigenvalues,
        l.symmetric_eigen().eigenvalues,
        fit.poles()
    );
    assert!(fit.fit_estimation > 95.0, "fit {}", fit.fit_estimation);
    // And ni_fit's certificate for the true channel exists (it is NI).
    let ss = g.to_state_space();
    let (_, r) = ni_fit::certificate(&ss.a, &ss.b, &ss.c).unwrap();
    assert!(r < 1e-6, "certificate residual {r}");
}
