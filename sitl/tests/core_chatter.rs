//! With the default boundary layer the SMC commands do not chatter at 1 kHz with first-order
//! actuator lag, while the literal sgn law (phi = 0) does.

mod core_common;
use core_common::*;
use sitl::core::{Setpoint, SmcGains};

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
    assert!(
        smooth < 0.01,
        "default gains: motor command jumps {smooth} rad/s per step"
    );
    // phi = 0 is the literal sgn law: it must chatter (proves the check can fail).
    let sgn = command_jitter(SmcGains {
        phi: [0.0; 6],
        ..SmcGains::default()
    });
    assert!(sgn > 1.0, "sgn law jitter only {sgn}");
}
