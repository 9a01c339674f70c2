//! The default gains work over the physics rates the CLI accepts (50 Hz to kHz): a 1 m x step
//! and a 0.2 rad roll step still settle in < 3 s without overshoot at 50 Hz and 4 kHz; a 0.1 s
//! step is split into 20 ms sub-steps and lands on the same state as five 20 ms steps.

mod core_common;
use core_common::*;
use sitl::core::{Setpoint, SmcGains, Vehicle, VehicleParams};

#[test]
fn steps_at_50_hz_and_4_khz() {
    for hz in [50.0, 4000.0] {
        let dt = 1.0 / hz;
        for axis in [0usize, 3] {
            let mut v =
                Vehicle::new_hovering(VehicleParams::default(), SmcGains::default(), HOVER, 0.0)
                    .unwrap();
            let mut sp = Setpoint::hold(HOVER, 0.0);
            let (y0, y1) = if axis == 0 {
                sp.p_n[0] += 1.0;
                (HOVER[0], HOVER[0] + 1.0)
            } else {
                sp.euler[0] = 0.2;
                (0.0, 0.2)
            };
            let (mut t, mut y) = (Vec::new(), Vec::new());
            for _ in 0..(6.0 * hz) as usize {
                v.step(dt, &sp);
                let s = v.state();
                t.push(s.t);
                y.push(if axis == 0 { s.p_n[0] } else { s.euler[0] });
            }
            let m = step_metrics(&t, &y, y0, y1);
            assert!(
                m.overshoot < 0.10 && m.settling_s < 3.0 && m.final_error < 1e-3,
                "{hz} Hz axis {axis}: {m:?}"
            );
        }
    }
}

#[test]
fn long_step_is_split() {
    let mk = || {
        Vehicle::new_hovering(VehicleParams::default(), SmcGains::default(), HOVER, 0.0).unwrap()
    };
    let sp = Setpoint::hold([HOVER[0] + 1.0, HOVER[1], HOVER[2]], 0.0);
    let (mut a, mut b) = (mk(), mk());
    for _ in 0..30 {
        a.step(0.1, &sp);
        for _ in 0..5 {
            b.step(0.02, &sp);
        }
    }
    assert_eq!(a.state(), b.state());
    assert!((a.state().t - 3.0).abs() < 1e-9);
    assert!(a.state().p_n[0] > HOVER[0] + 0.9);
}
