//! The SMC holds hover: < 1 mm drift and level attitude over 10 s.

mod core_common;
use core_common::*;
use sitl::core::{Setpoint, SmcGains};

#[test]
fn smc_holds_hover() {
    let mut v = hovering(SmcGains::default());
    let traj = fly(&mut v, &Setpoint::hold(HOVER, 0.0), 10.0);
    let worst = traj
        .iter()
        .map(|s| {
            ((s.p_n[0] - HOVER[0]).powi(2)
                + (s.p_n[1] - HOVER[1]).powi(2)
                + (s.p_n[2] - HOVER[2]).powi(2))
            .sqrt()
        })
        .fold(0.0, f64::max);
    assert!(worst < 1e-3, "drifted {worst} m");
    let last = traj.last().unwrap();
    assert!(
        last.euler.iter().all(|e| e.abs() < 1e-6),
        "{:?}",
        last.euler
    );
}
