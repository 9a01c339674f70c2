//! Hover: the allocation of U = [0, 0, -mg, 0, 0, 0] at Table I gives omega_i = 662.4 rad/s and
//! alpha_i = 2.775 deg (tan alpha = k_d/(k_t l0)); the SMC holds hover with < 1 mm drift over
//! 10 s, and recovering from an offset its commands do not chatter (but the literal sgn law does).

mod core_common;
use core_common::*;
use sitl::core::{Mixer, Setpoint, SmcGains, VehicleParams};

#[test]
fn hover_allocation_table_1() {
    let p = VehicleParams::default();
    let mx = Mixer::new(&p).unwrap();
    let a = mx.allocate(&[0.0, 0.0, -p.mass * p.gravity, 0.0, 0.0, 0.0]);
    let alpha_closed = (p.k_d / (p.k_t * p.l0)).atan();
    for i in 0..3 {
        assert!((a.omega_cmd[i] - 662.4).abs() < 0.1, "omega_{i} = {}", a.omega_cmd[i]);
        assert!((a.alpha_cmd[i].to_degrees() - 2.775).abs() < 0.01, "alpha_{i} = {}", a.alpha_cmd[i].to_degrees());
        assert!((a.alpha_cmd[i] - alpha_closed).abs() < 1e-12);
    }
    assert!(!a.any_saturated());
}

#[test]
fn smc_holds_hover() {
    let mut v = hovering(SmcGains::default());
    let traj = fly(&mut v, &Setpoint::hold(HOVER, 0.0), 10.0);
    let worst = traj
        .iter()
        .map(|s| ((s.p_n[0] - HOVER[0]).powi(2) + (s.p_n[1] - HOVER[1]).powi(2) + (s.p_n[2] - HOVER[2]).powi(2)).sqrt())
        .fold(0.0, f64::max);
    assert!(worst < 1e-3, "drifted {worst} m");
    let last = traj.last().unwrap();
    assert!(last.euler.iter().all(|e| e.abs() < 1e-6), "{:?}", last.euler);
}

/// Largest step-to-step change of the motor command over t in [2, 5] s after a 0.3 m offset.
fn command_jitter(gains: SmcGains) -> f64 {
    let mut v = hovering(gains);
    let sp = Setpoint::hold([HOVER[0] + 0.3, HOVER[1] - 0.3, HOVER[2] + 0.3], 0.1);
    let mut prev = v.allocation().omega_cmd;
    let mut worst: f64 = 0.0;
    for k in 0..5000 {
        v.step(DT, &sp);
        let cmd = v.allocation().omega_cmd;
        if k >= 2000 {
            for i in 0..3 {
                worst = worst.max((cmd[i] - prev[i]).abs());
            }
        }
        prev = cmd;
    }
    worst
}

#[test]
fn no_chattering_with_boundary_layer() {
    let smooth = command_jitter(SmcGains::default());
    eprintln!("jitter default {smooth}");
    assert!(smooth < 0.01, "default gains: motor command jumps {smooth} rad/s per step");
    // phi = 0 is the literal sgn law: it must chatter (proves the check can fail).
    let sgn = command_jitter(SmcGains { phi: [0.0; 6], ..SmcGains::default() });
    eprintln!("jitter sgn {sgn}");
    assert!(sgn > 1.0, "sgn law jitter only {sgn}");
}
