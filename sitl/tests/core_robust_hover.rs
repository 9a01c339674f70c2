//! Robustness figure (issue 7): a plant 30 % heavier (and with 30 % more inertia) than the SMC's
//! model, and a 3 m/s gust, together leave the hover error below 0.2 m with the default gains.
//! The mass part is checked against the boundary-layer closed form e_z = phi d / (k lambda),
//! d = 0.3 g; the margin to the authority limit (d = k, no equilibrium) is checked too.
//! Figures: `cargo run --release -p sitl --example robustness`.

mod core_common;
use core_common::*;
use sitl::core::{Setpoint, SmcGains, Wind};

/// 3 m/s gust amplitude on a 2 m/s mean, drag 0.3 N/(m/s) (as core_wind).
fn gust() -> Wind {
    Wind {
        mean_n: [2.0, 0.0, 0.0],
        gust_amplitude: 3.0,
        gust_period_s: 4.0,
        drag_coeff: 0.3,
        seed: 5,
    }
}

/// Largest |p - p_d| between 5 s and 25 s of hover.
fn worst_error(mass_scale: f64, wind: Option<Wind>) -> f64 {
    let mut v = hovering(SmcGains::default());
    v.set_plant_mismatch(mass_scale, mass_scale).unwrap();
    if let Some(w) = wind {
        v.set_wind(w);
    }
    let traj = fly(&mut v, &Setpoint::hold(HOVER, 0.0), 25.0);
    traj[5000..]
        .iter()
        .map(|s| {
            ((s.p_n[0] - HOVER[0]).powi(2)
                + (s.p_n[1] - HOVER[1]).powi(2)
                + (s.p_n[2] - HOVER[2]).powi(2))
            .sqrt()
        })
        .fold(0.0, f64::max)
}

#[test]
fn heavier_plant_in_gusts_hovers_within_20_cm() {
    let g = SmcGains::default();
    let grav = sitl::core::VehicleParams::default().gravity;
    let d = 0.3 * grav;
    // The +30 % case is inside the reaching authority, barely (2.94 < 3 m/s^2).
    assert!(d < g.k[2]);
    let want = g.phi[2] * d / (g.k[2] * g.lambda[2]);
    let mass_only = worst_error(1.3, None);
    assert!(
        (mass_only - want).abs() < 1e-3,
        "sag {mass_only} vs closed form {want}"
    );
    let gust_only = worst_error(1.0, Some(gust()));
    assert!(gust_only > 1e-3 && gust_only < 0.05, "gust {gust_only}");
    let both = worst_error(1.3, Some(gust()));
    assert!(both < 0.2, "hover error {both}");
    // The errors do not simply add (the gust is lateral, the sag vertical): bounded by the sum.
    assert!(both <= mass_only + gust_only + 1e-9);
}

#[test]
fn beyond_the_reaching_authority_there_is_no_hover() {
    // d = 0.35 g > k: no boundary-layer equilibrium, the vehicle sinks (the limit the +30 % case
    // sits 0.6 % below).
    assert!(0.35 * sitl::core::VehicleParams::default().gravity > SmcGains::default().k[2]);
    assert!(worst_error(1.35, None) > 1.0);
}
