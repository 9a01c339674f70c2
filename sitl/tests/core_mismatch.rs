//! Robustness: with the plant 20 % heavier (and 20 % more inertia) than the SMC's nominal model,
//! hover holds with the boundary-layer offset of the closed form e_z = phi d / (k lambda),
//! d = 0.2 g, and a 1 m x step still settles without overshoot.

mod core_common;
use core_common::*;
use sitl::core::{Setpoint, SmcGains};

#[test]
fn heavier_plant_sags_by_closed_form() {
    let g = SmcGains::default();
    let mut v = hovering(g.clone());
    v.set_plant_mismatch(1.2, 1.2).unwrap();
    let traj = fly(&mut v, &Setpoint::hold(HOVER, 0.0), 10.0);
    let last = traj.last().unwrap();
    // SMC force m (a_des - g) on a 1.2 m plant: a = (a_des - g)/1.2 + g = 0 => a_des = -0.2 g
    // = -k sat(s/phi), inside the layer => s = phi 0.2 g / k, e = s / lambda.
    let d = 0.2 * v.params().gravity;
    assert!(
        d < g.k[2],
        "disturbance must be inside the reaching authority"
    );
    let want = g.phi[2] * d / (g.k[2] * g.lambda[2]);
    let got = last.p_n[2] - HOVER[2];
    assert!((got - want).abs() < 1e-4, "sag {got} vs {want}");
    assert!(last.p_n[0].abs() < 1e-6 && last.p_n[1].abs() < 1e-6);
    assert!(last.euler.iter().all(|e| e.abs() < 1e-6));

    // A 1 m x step on the mismatched plant.
    let mut sp = Setpoint::hold([HOVER[0] + 1.0, HOVER[1], HOVER[2]], 0.0);
    sp.p_n[2] = HOVER[2];
    let start = last.t;
    let traj = fly(&mut v, &sp, 8.0);
    let t: Vec<f64> = traj.iter().map(|s| s.t - start).collect();
    let x: Vec<f64> = traj.iter().map(|s| s.p_n[0]).collect();
    let m = step_metrics(&t, &x, HOVER[0], HOVER[0] + 1.0);
    assert!(
        m.overshoot < 0.10 && m.settling_s < 3.5 && m.final_error < 1e-3,
        "{m:?}"
    );
}
