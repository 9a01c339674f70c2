//! Dryden turbulence: the filters' statistics match MIL-F-8785C's intensities and time
//! constants, and a hover under moderate turbulence stays within the bound derived from the
//! SMC's disturbance rejection (docs/sensors.md, "Turbulence").
//!
//! Bound: inside the boundary layer each position axis is e'' + (lambda + k/phi) e' +
//! (lambda k/phi) e = d(t), i.e. e = G d with G(s) = 1 / ((s + lambda)(s + k/phi)) (DESIGN §3).
//! |G(jw)| is largest at w = 0, so for any disturbance signal RMS(e) <= RMS(d) / (lambda k/phi)
//! (Parseval), here 1/33 of the gust acceleration d = c u_g / m (the air drag -c v only adds
//! damping).

mod core_common;
use core_common::*;
use sitl::core::turbulence::W20_MODERATE;
use sitl::core::{Dryden, Setpoint, SmcGains, Turbulence, Wind};

fn moderate(seed: u64) -> Turbulence {
    Turbulence {
        w20: W20_MODERATE,
        altitude_m: 5.0,
        airspeed: 5.0,
        heading: 0.0,
        seed,
    }
}

#[test]
fn dryden_intensities_and_time_constants() {
    let t = moderate(3);
    let ([su, sw], [lu, lw]) = t.intensities();
    // MIL-F-8785C at h = 16.4 ft, W20 = 30 kt: sigma_w = 1.54 m/s, sigma_u = 3.0 m/s,
    // L_w = 5 m, L_u = 36.6 m (hand-computed from the formulas in the module doc).
    println!(
        "moderate at 5 m: sigma_u {su:.3} m/s, sigma_w {sw:.3} m/s, L_u {lu:.2} m, L_w {lw:.2} m"
    );
    assert!((sw - 1.543).abs() < 0.01 && (su - 2.997).abs() < 0.02);
    assert!((lw - 5.0).abs() < 1e-9 && (lu - 36.6).abs() < 0.2);
    let mut d = Dryden::new(&t).unwrap();
    let (sigma, tau) = d.figures();
    let dt = 1e-3;
    let n = 4_000_000; // 4000 s: > 500 time constants of the slowest component
    let mut s2 = [0.0; 3];
    let mut lagged = 0.0;
    let lag = (tau[0] / dt).round() as usize;
    let mut hist = std::collections::VecDeque::with_capacity(lag + 1);
    for _ in 0..n {
        let g = d.step(dt);
        for i in 0..3 {
            s2[i] += g[i] * g[i];
        }
        hist.push_back(g[0]);
        if hist.len() > lag {
            lagged += hist.pop_front().unwrap() * g[0];
        }
    }
    for i in 0..3 {
        let std = (s2[i] / n as f64).sqrt();
        println!(
            "component {i}: std {std:.3} m/s vs sigma {:.3} ({:+.1} %)",
            sigma[i],
            100.0 * (std / sigma[i] - 1.0)
        );
        assert!(
            (std / sigma[i] - 1.0).abs() < 0.10,
            "component {i}: {std} vs {}",
            sigma[i]
        );
    }
    // First order: autocorrelation at lag tau is 1/e.
    let rho = lagged / (n - lag) as f64 / (s2[0] / n as f64);
    println!(
        "longitudinal autocorrelation at tau_u = {:.2} s: {rho:.3} (1/e = 0.368)",
        tau[0]
    );
    assert!((rho - (-1f64).exp()).abs() < 0.06, "{rho}");
}

#[test]
fn hover_under_moderate_turbulence_within_the_smc_bound() {
    let c = 0.5; // N per m/s of air speed: about 0.35 m^2 of frontal area at C_d ~1
    let t = moderate(17);
    let mut v = hovering(SmcGains::default());
    v.set_wind(Wind {
        drag_coeff: c,
        ..Wind::default()
    });
    v.set_turbulence(&t).unwrap();
    // The same filter, same seed, stepped alongside: the gust the vehicle meets.
    let mut twin = Dryden::new(&t).unwrap();
    let g = SmcGains::default();
    let m = sitl::core::VehicleParams::default().mass;
    let sp = Setpoint::hold(HOVER, 0.0);
    let n = 120_000;
    let (mut se, mut sd, mut worst) = ([0.0; 3], [0.0; 3], 0.0f64);
    for k in 0..n {
        v.step(DT, &sp);
        let gust = twin.step(DT);
        if k < 5000 {
            continue; // the start transient of the first gusts
        }
        let p = v.state().p_n;
        for i in 0..3 {
            let e = p[i] - HOVER[i];
            se[i] += e * e;
            sd[i] += (c * gust[i] / m).powi(2);
            worst = worst.max(e.abs());
        }
    }
    let cnt = (n - 5000) as f64;
    for i in 0..3 {
        let rms_e = (se[i] / cnt).sqrt();
        let rms_d = (sd[i] / cnt).sqrt();
        let bound = rms_d / (g.lambda[i] * g.k[i] / g.phi[i]);
        println!("axis {i}: RMS error {rms_e:.4} m, gust acceleration RMS {rms_d:.3} m/s^2, bound {bound:.4} m");
        assert!(rms_e <= bound, "axis {i}: {rms_e} > {bound}");
        assert!(
            rms_e > 0.05 * bound,
            "axis {i}: the turbulence did not reach the vehicle"
        );
    }
    println!("max |error| over 115 s: {worst:.4} m");
}
