//! From hover, 1 m steps in x, y, z and 0.2 rad steps in roll, pitch, yaw settle within 2 % in
//! < 3 s with < 10 % overshoot and no steady-state error; roll and pitch stay within 0.01 rad
//! during the x step. Both SMC laws are checked.
#![allow(
    clippy::needless_range_loop,
    reason = "matrix indices read like the math"
)]

mod core_common;
use core_common::*;
use sitl::core::{Setpoint, SmcGains, SmcLaw};

fn check_axis(law: SmcLaw, axis: usize) {
    let gains = SmcGains {
        law,
        ..SmcGains::default()
    };
    let mut v = hovering(gains);
    let mut sp = Setpoint::hold(HOVER, 0.0);
    let (y0, y1) = if axis < 3 {
        sp.p_n[axis] += 1.0;
        (HOVER[axis], HOVER[axis] + 1.0)
    } else {
        sp.euler[axis - 3] = 0.2;
        (0.0, 0.2)
    };
    let traj = fly(&mut v, &sp, 8.0);
    let t: Vec<f64> = traj.iter().map(|s| s.t).collect();
    let y: Vec<f64> = traj
        .iter()
        .map(|s| {
            if axis < 3 {
                s.p_n[axis]
            } else {
                s.euler[axis - 3]
            }
        })
        .collect();
    let m = step_metrics(&t, &y, y0, y1);
    eprintln!("{law:?} axis {axis}: {m:?}");
    assert!(m.overshoot < 0.10, "{law:?} axis {axis}: overshoot {m:?}");
    assert!(m.settling_s < 3.0, "{law:?} axis {axis}: settling {m:?}");
    assert!(
        m.final_error < 1e-3,
        "{law:?} axis {axis}: steady-state {m:?}"
    );
    // The other five channels stay put. The Literal law drops the f_y (f_x) terms of (10)-(12)
    // by the paper's assumption, so at a non-zero roll/pitch reference its position holds only
    // to a few cm (measured 1.2 cm in z at roll or pitch 0.2 rad); the Rotated law is exact.
    let tol = if law == SmcLaw::Literal && axis >= 3 {
        0.02
    } else {
        1e-3
    };
    let last = traj.last().unwrap();
    for j in 0..6 {
        if j == axis {
            continue;
        }
        let (val, rest) = if j < 3 {
            (last.p_n[j], HOVER[j])
        } else {
            (last.euler[j - 3], 0.0)
        };
        assert!(
            (val - rest).abs() < tol,
            "{law:?} axis {axis}: channel {j} ended at {val}"
        );
    }
    if axis == 0 {
        let worst = traj
            .iter()
            .map(|s| s.euler[0].abs().max(s.euler[1].abs()))
            .fold(0.0, f64::max);
        assert!(
            worst < 0.01,
            "{law:?}: roll/pitch reached {worst} rad during the x step"
        );
    }
}

#[test]
fn steps_rotated() {
    for axis in 0..6 {
        check_axis(SmcLaw::Rotated, axis);
    }
}

#[test]
fn steps_literal() {
    for axis in 0..6 {
        check_axis(SmcLaw::Literal, axis);
    }
}
