//! Setpoint validation: a non-finite used field or a position outside the geofence is rejected
//! whole (the last valid setpoint stays), counted, and announced once.

mod autopilot_common;
use autopilot_common::*;
use proto::types::{AttitudeTarget, CommandResult, FlightMode, PositionTarget, SetpointFrame};
use sitl::autopilot::Config;

#[test]
fn nan_setpoint_is_rejected_and_last_valid_kept() {
    let mut h = Harness::new(Config::default());
    assert!(h.position_sp([0.5, 0.5, -1.0], 0.0));
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    h.step();
    for _ in 0..5 {
        assert!(!h.position_sp([f64::NAN, 0.0, -1.0], 0.0));
    }
    h.step();
    assert_eq!(h.ap.commander().target().p_n, [0.5, 0.5, -1.0]);
    assert_eq!(h.ap.commander().rejected_setpoints(), 5);
    assert_eq!(
        h.events.iter().filter(|e| e.contains("rejected")).count(),
        1
    );
    // A NaN in a field the mask ignores is fine.
    let sp = PositionTarget {
        position: Some([0.0, 0.0, -1.0]),
        velocity: None,
        ..PositionTarget::default()
    };
    let nav = h.nav;
    assert!(h
        .ap
        .on_position_target(h.t, SetpointFrame::LocalNed, &sp, &nav)
        .is_ok());
    let bad_q = AttitudeTarget {
        q: Some([f64::NAN, 0.0, 0.0, 0.0]),
        ..AttitudeTarget::default()
    };
    assert!(h.ap.on_attitude_target(h.t, &bad_q).is_err());
}

#[test]
fn geofence_boundary() {
    let mut c = Config::default();
    c.ap.gf_max_hor = 10.0;
    c.ap.gf_max_ver = 5.0;
    let mut h = Harness::new(c);
    assert!(h.position_sp([10.0 - 1e-6, 0.0, -1.0], 0.0));
    assert!(!h.position_sp([10.0 + 1e-6, 0.0, -1.0], 0.0));
    assert!(h.position_sp([0.0, 0.0, -5.0 + 1e-6], 0.0));
    assert!(!h.position_sp([0.0, 0.0, -5.0 - 1e-6], 0.0));
}

#[test]
fn body_ned_velocity_is_rotated_by_yaw() {
    let mut h = Harness::new(Config::default());
    h.nav.euler[2] = std::f64::consts::FRAC_PI_2;
    let sp = PositionTarget {
        velocity: Some([1.0, 0.0, 0.0]),
        ..PositionTarget::default()
    };
    let nav = h.nav;
    assert!(h
        .ap
        .on_position_target(h.t, SetpointFrame::BodyNed, &sp, &nav)
        .is_ok());
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    h.step();
    let v = h.ap.commander().target().v_ff_n;
    assert!(v[0].abs() < 1e-12 && (v[1] - 1.0).abs() < 1e-12);
}
