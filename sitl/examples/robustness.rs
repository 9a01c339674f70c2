//! Vehicle robustness figures (issue 7): hover error of the SMC inner loop under a +30 % mass
//! (and inertia) mismatch between plant and controller model, a 3 m/s gust, and both, with the
//! default gains, plus a mass sweep showing where the boundary-layer law runs out of authority
//! (the sag needs k sat(s/phi) = d with d = (scale - 1) g; no equilibrium once d > k). Prints a
//! table; the closed form phi d / (k lambda) is printed beside each windless case.
//!
//! `cargo run --release -p sitl --example robustness`

use sitl::core::{Setpoint, SmcGains, Vehicle, VehicleParams, Wind};

const HOVER: [f64; 3] = [0.0, 0.0, -5.0];
const DT: f64 = 1e-3;
/// Settling allowance before the error is measured, and the measured window (sim s).
const SETTLE_S: f64 = 5.0;
const WINDOW_S: f64 = 40.0;

/// The gust case: 3 m/s amplitude (three seeded sinusoids, main period 4 s) on a 2 m/s mean,
/// linear drag 0.3 N/(m/s) (the core_wind test's values).
pub fn gust() -> Wind {
    Wind {
        mean_n: [2.0, 0.0, 0.0],
        gust_amplitude: 3.0,
        gust_period_s: 4.0,
        drag_coeff: 0.3,
        seed: 5,
    }
}

/// (max, rms) position error |p - p_d| in the window after SETTLE_S, in metres.
pub fn hover_error(gains: &SmcGains, mass_scale: f64, wind: Option<Wind>) -> (f64, f64) {
    let mut v = Vehicle::new_hovering(VehicleParams::default(), gains.clone(), HOVER, 0.0)
        .expect("valid defaults");
    v.set_plant_mismatch(mass_scale, mass_scale)
        .expect("positive scale");
    if let Some(w) = wind {
        v.set_wind(w);
    }
    let sp = Setpoint::hold(HOVER, 0.0);
    let (mut worst, mut sq, mut n) = (0.0f64, 0.0, 0usize);
    let steps = ((SETTLE_S + WINDOW_S) / DT).round() as usize;
    for k in 0..steps {
        v.step(DT, &sp);
        if k as f64 * DT >= SETTLE_S {
            let p = v.state().p_n;
            let e =
                ((p[0] - HOVER[0]).powi(2) + (p[1] - HOVER[1]).powi(2) + (p[2] - HOVER[2]).powi(2))
                    .sqrt();
            worst = worst.max(e);
            sq += e * e;
            n += 1;
        }
    }
    (worst, (sq / n.max(1) as f64).sqrt())
}

fn main() {
    let g = SmcGains::default();
    let grav = VehicleParams::default().gravity;
    println!("hover at NED {HOVER:?}, error |p - p_d| over {WINDOW_S} s after {SETTLE_S} s (1 kHz RK4), default SmcGains");
    println!(
        "{:<30} {:>10} {:>10} {:>16}",
        "case", "max_err_m", "rms_err_m", "closed_form_m"
    );
    let mut cases: Vec<(String, f64, Option<Wind>)> = vec![
        ("nominal".into(), 1.0, None),
        ("+30% mass/inertia".into(), 1.3, None),
        ("3 m/s gust (2 m/s mean)".into(), 1.0, Some(gust())),
        ("+30% mass + 3 m/s gust".into(), 1.3, Some(gust())),
    ];
    for scale in [1.1, 1.2, 1.25, 1.35] {
        cases.push((
            format!("{:+.0}% mass/inertia", (scale - 1.0) * 100.0),
            scale,
            None,
        ));
    }
    for (name, m, w) in cases {
        let windless = w.is_none();
        let (a, b) = hover_error(&g, m, w);
        // Vertical sag inside the boundary layer: k sat(s/phi) = d, s = lambda e.
        let d = (m - 1.0) * grav;
        let cf = if !windless {
            "-".to_string()
        } else if d < g.k[2] {
            format!("{:.4}", g.phi[2] * d / (g.k[2] * g.lambda[2]))
        } else {
            "none (d > k)".to_string()
        };
        println!("{name:<30} {a:>10.4} {b:>10.4} {cf:>16}");
    }
    println!("reaching authority k_z = {} m/s^2: a plant heavier than 1 + k/g = {:.3} x nominal cannot hover", g.k[2], 1.0 + g.k[2] / grav);
}
