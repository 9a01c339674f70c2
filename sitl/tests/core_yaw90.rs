//! x_d = 1 m at psi_d = 90 deg: the Rotated law tracks it; the Literal law's singularity
//! (c_theta c_psi -> 0 in the f_x denominator, NI_THEORY §5.2) is guarded by falling back to the
//! Rotated force, with no NaN anywhere.

mod core_common;
use core_common::*;
use sitl::core::smc::{control, SmcInput, SmcModel, LITERAL_MIN_DENOMINATOR};
use sitl::core::{Setpoint, SmcGains, SmcLaw, Vehicle, VehicleParams};
use std::f64::consts::FRAC_PI_2;

fn fly_x_at_yaw90(law: SmcLaw) -> (Vehicle, Vec<sitl::core::VehicleState>) {
    let gains = SmcGains {
        law,
        ..SmcGains::default()
    };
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
    assert!(
        m.overshoot < 0.10 && m.settling_s < 3.0 && m.final_error < 1e-3,
        "{m:?}"
    );
    for s in &traj {
        // Actuator lag makes the transient wrench slightly wrong: ~1 mrad of yaw excursion.
        assert!(
            (s.euler[2] - FRAC_PI_2).abs() < 0.01,
            "yaw left 90 deg: {}",
            s.euler[2]
        );
        assert!(s.euler[0].abs() < 0.01 && s.euler[1].abs() < 0.01);
        assert!((s.p_n[1] - HOVER[1]).abs() < 1e-3);
    }
}

/// Turning from 0 to 90 deg while stepping 1 m in x: the Rotated law's x response is unchanged
/// by the turn (the world-frame force is rotated exactly), the Literal law passes through its
/// singularity on the guard.
#[test]
fn x_step_while_turning_to_90() {
    for law in [SmcLaw::Rotated, SmcLaw::Literal] {
        let mut v = Vehicle::new_hovering(
            VehicleParams::default(),
            SmcGains {
                law,
                ..SmcGains::default()
            },
            HOVER,
            0.0,
        )
        .unwrap();
        let sp = Setpoint::hold([HOVER[0] + 1.0, HOVER[1], HOVER[2]], FRAC_PI_2);
        let mut fell_back = false;
        let mut traj = Vec::new();
        for _ in 0..8000 {
            v.step(DT, &sp);
            fell_back |= v.literal_fallback();
            traj.push(*v.state());
        }
        let t: Vec<f64> = traj.iter().map(|s| s.t).collect();
        let x: Vec<f64> = traj.iter().map(|s| s.p_n[0]).collect();
        let psi: Vec<f64> = traj.iter().map(|s| s.euler[2]).collect();
        let mx = step_metrics(&t, &x, HOVER[0], HOVER[0] + 1.0);
        let mp = step_metrics(&t, &psi, 0.0, FRAC_PI_2);
        assert!(
            mx.overshoot < 0.10 && mx.settling_s < 3.0 && mx.final_error < 1e-3,
            "{law:?} x: {mx:?}"
        );
        assert!(
            mp.overshoot < 0.10 && mp.final_error < 1e-3,
            "{law:?} yaw: {mp:?}"
        );
        let drift = traj
            .iter()
            .map(|s| (s.p_n[1] - HOVER[1]).abs())
            .fold(0.0, f64::max);
        // The Literal law neglects the f_y term of (10) and f_x of (11), exact only at psi = 0:
        // mid-turn it couples x into y (about 1 cm here); the Rotated law does not.
        let tol = if law == SmcLaw::Rotated { 1e-3 } else { 0.03 };
        assert!(drift < tol, "{law:?}: y drifted {drift} m during the turn");
        assert_eq!(fell_back, law == SmcLaw::Literal, "{law:?}");
    }
}

#[test]
fn literal_is_guarded_at_yaw_90() {
    let (v, traj) = fly_x_at_yaw90(SmcLaw::Literal);
    assert!(
        v.literal_fallback(),
        "the guard should be active at psi = 90 deg"
    );
    for s in &traj {
        for x in s
            .p_n
            .iter()
            .chain(&s.v_n)
            .chain(&s.euler)
            .chain(&s.omega)
            .chain(&s.alpha)
        {
            assert!(x.is_finite());
        }
    }
    // With the fallback it still arrives.
    let last = traj.last().unwrap();
    assert!(
        (last.p_n[0] - (HOVER[0] + 1.0)).abs() < 1e-3,
        "{:?}",
        last.p_n
    );
}

/// The guard boundary: just inside it the Literal f_x is used (finite and large), just outside
/// it falls back; exactly at c_psi = 0 the output is finite.
#[test]
fn literal_guard_boundary() {
    let model = SmcModel {
        mass: 1.449,
        inertia: [0.1037, 0.1031, 0.171],
        gravity: 9.81,
    };
    let g = SmcGains {
        law: SmcLaw::Literal,
        ..SmcGains::default()
    };
    let sp = Setpoint::hold([1.0, 0.0, 0.0], 0.0);
    let at = |psi: f64| {
        let x = SmcInput {
            p_n: [0.0; 3],
            v_n: [0.0; 3],
            euler: [0.0, 0.0, psi],
            w_b: [0.0; 3],
        };
        control(&model, &g, &x, &sp)
    };
    let psi_edge = LITERAL_MIN_DENOMINATOR.acos();
    assert!(!at(psi_edge - 1e-6).literal_fallback);
    assert!(at(psi_edge + 1e-6).literal_fallback);
    let o = at(FRAC_PI_2);
    assert!(
        o.literal_fallback && o.u.iter().all(|x| x.is_finite()),
        "{o:?}"
    );
}
