//! x_d = 1 m at psi_d = 90 deg: the Rotated law tracks it; the Literal law's singularity
//! (c_theta c_psi -> 0 in the f_x denominator, NI_THEORY §5.2) is guarded by falling back to the
//! Rotated force, with no NaN anywhere.

mod core_common;
use core_common::*;
use sitl::core::smc::{control, SmcInput, SmcModel, LITERAL_MIN_DENOMINATOR};
use sitl::core::{Setpoint, SmcGains, SmcLaw, Vehicle, VehicleParams};
use std::f64::consts::FRAC_PI_2;

fn fly_x_at_yaw90(law: SmcLaw) -> (Vehicle, Vec<sitl::core::VehicleState>) {
    let gains = SmcGains { law, ..SmcGains::default() };
    let mut v = Vehicle::new_hovering(VehicleParams::default(), gains, HOVER, FRAC_PI_2).unwrap();
    let sp = Setpoint::hold([HOVER[0] + 1.0, HOVER[1], HOVER[2]], FRAC_PI_2);
    let traj = fly(&mut v, &sp, 8.0);
    (v, traj)
}

#[test]
fn rotated_tracks_x_at_yaw_90() {
    let (_, traj) = fly_x_at_yaw90(SmcLaw::Rotated);
    let t: Vec<f64> = traj.iter().map(|s| s.t).collect();
    let x: Vec<f64> = traj.iter().map(|s| s.p_n[0]).collect();
    let m = step_metrics(&t, &x, HOVER[0], HOVER[0] + 1.0);
    assert!(m.overshoot < 0.10 && m.settling_s < 3.0 && m.final_error < 1e-3, "{m:?}");
    for s in &traj {
        // Actuator lag makes the transient wrench slightly wrong: ~1 mrad of yaw excursion.
        assert!((s.euler[2] - FRAC_PI_2).abs() < 0.01, "yaw left 90 deg: {}", s.euler[2]);
        assert!(s.euler[0].abs() < 0.01 && s.euler[1].abs() < 0.01);
        assert!((s.p_n[1] - HOVER[1]).abs() < 1e-3);
    }
}

#[test]
fn literal_is_guarded_at_yaw_90() {
    let (v, traj) = fly_x_at_yaw90(SmcLaw::Literal);
    assert!(v.literal_fallback(), "the guard should be active at psi = 90 deg");
    for s in &traj {
        for x in s.p_n.iter().chain(&s.v_n).chain(&s.euler).chain(&s.omega).chain(&s.alpha) {
            assert!(x.is_finite());
        }
    }
    // With the fallback it still arrives.
    let last = traj.last().unwrap();
    assert!((last.p_n[0] - (HOVER[0] + 1.0)).abs() < 1e-3, "{:?}", last.p_n);
}

/// The guard boundary: just inside it the Literal f_x is used (finite and large), just outside
/// it falls back; exactly at c_psi = 0 the output is finite.
#[test]
fn literal_guard_boundary() {
    let model = SmcModel { mass: 1.449, inertia: [0.1037, 0.1031, 0.171], gravity: 9.81 };
    let g = SmcGains { law: SmcLaw::Literal, ..SmcGains::default() };
    let sp = Setpoint::hold([1.0, 0.0, 0.0], 0.0);
    let at = |psi: f64| {
        let x = SmcInput { p_n: [0.0; 3], v_n: [0.0; 3], euler: [0.0, 0.0, psi], w_b: [0.0; 3] };
        control(&model, &g, &x, &sp)
    };
    let psi_edge = LITERAL_MIN_DENOMINATOR.acos();
    assert!(!at(psi_edge - 1e-6).literal_fallback);
    assert!(at(psi_edge + 1e-6).literal_fallback);
    let o = at(FRAC_PI_2);
    assert!(o.literal_fallback && o.u.iter().all(|x| x.is_finite()), "{o:?}");
}
