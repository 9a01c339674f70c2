//! Ground contact: a disarmed vehicle rests on z = 0 without sinking or bouncing, a dropped one
//! lands and stays, an armed one trimmed at ground level does not flicker between landed and
//! airborne, and an armed one lifts off to its setpoint and lands again.

mod core_common;
use core_common::DT;
use sitl::core::{Setpoint, SmcGains, Vehicle, VehicleParams, VehicleState};

#[test]
fn disarmed_rests_on_ground() {
    let mut v = Vehicle::new(
        VehicleParams::default(),
        SmcGains::default(),
        [1.0, 2.0, 0.0],
        0.5,
    )
    .unwrap();
    assert!(v.state().on_ground);
    let sp = Setpoint::hold([1.0, 2.0, -3.0], 0.5); // ignored while disarmed
    for _ in 0..5000 {
        v.step(DT, &sp);
        let s = v.state();
        assert_eq!(s.p_n, [1.0, 2.0, 0.0]);
        assert_eq!(s.v_n, [0.0; 3]);
        assert!(s.on_ground);
        assert!((s.euler[2] - 0.5).abs() < 1e-12);
    }
    assert_eq!(v.allocation().omega_cmd, [0.0; 3]);
}

#[test]
fn drop_lands_without_bounce() {
    let mut v = Vehicle::new(
        VehicleParams::default(),
        SmcGains::default(),
        [0.0, 0.0, -1.0],
        0.0,
    )
    .unwrap();
    let sp = Setpoint::default();
    let mut landed_at = None;
    for k in 0..3000 {
        v.step(DT, &sp);
        let s = v.state();
        assert!(s.p_n[2] <= 0.0, "sank to {}", s.p_n[2]);
        if s.on_ground && landed_at.is_none() {
            landed_at = Some(k);
        }
        if landed_at.is_some() {
            assert!(
                s.on_ground && s.p_n[2] == 0.0,
                "bounced at step {k}: {:?}",
                s.p_n
            );
        }
    }
    // Free fall from 1 m takes sqrt(2/g) = 0.4515 s.
    let k = landed_at.expect("never landed");
    assert!(
        (k as f64 * DT - (2.0f64 / 9.81).sqrt()).abs() < 2e-3,
        "landed after {k} steps"
    );
}

#[test]
fn takeoff_and_land() {
    let mut v = Vehicle::new(VehicleParams::default(), SmcGains::default(), [0.0; 3], 0.0).unwrap();
    v.set_armed(true);
    let up = Setpoint::hold([0.0, 0.0, -2.0], 0.0);
    for _ in 0..5000 {
        v.step(DT, &up);
    }
    let s = *v.state();
    assert!(!s.on_ground && (s.p_n[2] + 2.0).abs() < 1e-3, "{s:?}");
    let down = Setpoint::hold([0.0, 0.0, 0.3], 0.0); // below the ground: it sits down
    for _ in 0..5000 {
        v.step(DT, &down);
    }
    assert!(v.state().on_ground && v.state().p_n[2] == 0.0);
    v.set_armed(false);
    for _ in 0..1000 {
        v.step(DT, &down);
    }
    let s: VehicleState = *v.state();
    assert!(
        s.on_ground && s.omega.iter().all(|w| *w < 1.0),
        "motors still at {:?}",
        s.omega
    );
}

#[test]
fn armed_at_ground_level_does_not_flicker() {
    let mut v = Vehicle::new(VehicleParams::default(), SmcGains::default(), [0.0; 3], 0.0).unwrap();
    v.set_armed(true);
    let sp = Setpoint::hold([0.0; 3], 0.0); // hover trim exactly at z = 0
    for k in 0..5000 {
        v.step(DT, &sp);
        assert!(
            v.state().on_ground,
            "reported airborne at step {k}: z = {}",
            v.state().p_n[2]
        );
        assert!(v.state().p_n[2].abs() < 1e-6);
    }
}
