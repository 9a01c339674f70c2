//! A 20 m/s^2 lateral acceleration demand exceeds the tilt limits: the allocation reports the
//! saturated actuators and the fraction achieved, keeps the torques, and the vehicle stays upright;
//! a downward demand beyond g idles the rotors (never lifts) and the vehicle recovers.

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
                assert!(
                    (a.u_achieved[k] - a.u_demanded[k]).abs()
                        < 1e-6 * (1.0 + a.u_demanded[k].abs()),
                    "{a:?}"
                );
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
        assert!(
            s.euler[0].abs() < 0.02 && s.euler[1].abs() < 0.02,
            "tipped: {:?}",
            s.euler
        );
        assert!(
            (s.p_n[2] - HOVER[2]).abs() < 0.05,
            "lost altitude: {}",
            s.p_n[2]
        );
    }
    assert!(saw_saturation);
    assert!(min_fraction < 0.5, "{min_fraction}");
}

#[test]
fn downward_demand_beyond_g_idles_rotors() {
    let mut v = hovering(SmcGains::default());
    let mut sp = Setpoint::hold(HOVER, 0.0);
    sp.a_ff_n = [0.0, 0.0, 30.0]; // down, much faster than gravity: f_z demand > 0
    for k in 0..300 {
        v.step(DT, &sp);
        let a = v.allocation();
        assert!(a.u_demanded[2] > 0.0, "step {k}: {a:?}");
        assert!(a.saturated[0] && a.saturated[1] && a.saturated[2], "{a:?}");
        assert!(a.u_achieved[2] >= 0.0, "asked down, got lift: {a:?}");
        assert_eq!(a.omega_cmd, [0.0; 3]);
    }
    let s = *v.state();
    assert!(s.v_n[2] > 2.0, "should be falling: {s:?}");
    assert!(s.euler[0].abs() < 1e-6 && s.euler[1].abs() < 1e-6);
    // Released: it brakes, climbs back and holds.
    let traj = fly(&mut v, &Setpoint::hold(HOVER, 0.0), 8.0);
    let last = traj.last().unwrap();
    assert!((last.p_n[2] - HOVER[2]).abs() < 1e-3, "{last:?}");
    assert!(traj
        .iter()
        .all(|s| s.euler[0].abs() < 0.01 && s.euler[1].abs() < 0.01));
}
