//! A steady wind force F = c w is rejected by the SMC with the boundary-layer offset of the
//! closed form e = phi a / (k lambda) (a = c |w| / m), downwind; a gust stays bounded.

mod core_common;
use core_common::*;
use sitl::core::{Setpoint, SmcGains, Wind};

#[test]
fn steady_wind_offset_matches_boundary_layer() {
    let g = SmcGains::default();
    let mut v = hovering(g.clone());
    let (c, w) = (0.4, [3.0, -2.0, 0.0]);
    v.set_wind(Wind {
        mean_n: w,
        drag_coeff: c,
        ..Wind::default()
    });
    let traj = fly(&mut v, &Setpoint::hold(HOVER, 0.0), 15.0);
    let last = traj.last().unwrap();
    let m = v.params().mass;
    for i in 0..2 {
        // At rest: s = lambda e (e' = 0), k sat(s/phi) = a  =>  e = phi a / (k lambda).
        let want = g.phi[i] * (c * w[i] / m) / (g.k[i] * g.lambda[i]);
        let got = last.p_n[i] - HOVER[i];
        assert!(
            (got - want).abs() < 1e-4,
            "axis {i}: offset {got} vs closed form {want}"
        );
    }
    assert!((last.p_n[2] - HOVER[2]).abs() < 1e-4);
}

#[test]
fn gust_stays_bounded() {
    let mut v = hovering(SmcGains::default());
    v.set_wind(Wind {
        mean_n: [2.0, 0.0, 0.0],
        gust_amplitude: 3.0,
        gust_period_s: 4.0,
        drag_coeff: 0.3,
        seed: 5,
    });
    let traj = fly(&mut v, &Setpoint::hold(HOVER, 0.0), 20.0);
    let worst = traj
        .iter()
        .map(|s| (s.p_n[0] - HOVER[0]).abs().max((s.p_n[1] - HOVER[1]).abs()))
        .fold(0.0, f64::max);
    assert!(worst < 0.3 && worst > 1e-3, "gust excursion {worst}");
    assert!(traj
        .iter()
        .all(|s| s.euler[0].abs() < 0.01 && s.euler[1].abs() < 0.01));
}
