//! A 20 m/s^2 lateral acceleration demand exceeds the tilt limits: the allocation reports the
//! saturated actuators and the fraction achieved, keeps the torques, and the vehicle stays upright.

mod core_common;
use core_common::*;
use sitl::core::{Setpoint, SmcGains};

#[test]
fn lateral_20_mps2_saturates_and_stays_upright() {
    let mut v = hovering(SmcGains::default());
    let mut sp = Setpoint::hold(HOVER, 0.0);
    sp.a_ff_n = [20.0, 0.0, 0.0];
    let mut saw_saturation = false;
    let mut min_fraction: f64 = 1.0;
    for _ in 0..2000 {
        v.step(DT, &sp);
        let a = v.allocation();
        if a.any_saturated() {
            saw_saturation = true;
            // The tilts of rotors 1 and 2 carry f_x (Psi_t); rotor 2's, which adds to the hover
            // tilt, hits the limit first. Rotor 3 (tilting along y) is not involved.
            assert!(a.saturated[4] && !a.saturated[5], "{:?}", a.saturated);
            // Attitude first: the torques demanded are delivered.
            for k in 3..6 {
                assert!((a.u_achieved[k] - a.u_demanded[k]).abs() < 1e-6 * (1.0 + a.u_demanded[k].abs()), "{a:?}");
            }
            assert!(a.achieved_fraction < 1.0 && a.achieved_fraction > 0.0);
            assert!(a.u_achieved[0].abs() < a.u_demanded[0].abs());
            for i in 0..3 {
                assert!(a.alpha_cmd[i].abs() <= v.params().tilt_max + 1e-12);
                assert!(a.omega_cmd[i] <= v.params().omega_max);
            }
        }
        min_fraction = min_fraction.min(a.achieved_fraction);
        let s = v.state();
        assert!(s.euler[0].abs() < 0.02 && s.euler[1].abs() < 0.02, "tipped: {:?}", s.euler);
        assert!((s.p_n[2] - HOVER[2]).abs() < 0.05, "lost altitude: {}", s.p_n[2]);
    }
    assert!(saw_saturation);
    assert!(min_fraction < 0.5, "{min_fraction}");
}
