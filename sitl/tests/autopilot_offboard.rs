//! Offboard rules (PX4): OFFBOARD needs a setpoint younger than COM_OF_LOSS_T, may be entered
//! disarmed; silence longer than COM_OF_LOSS_T triggers COM_OBL_RC_ACT (0 position hold, 4 land),
//! checked just inside and just outside the bound.

mod autopilot_common;
use autopilot_common::*;
use proto::types::{AttitudeTarget, CommandResult, FlightMode, ParamValue};
use sitl::autopilot::Config;

fn flying_offboard(config: Config) -> Harness {
    let mut h = Harness::new(config);
    h.cmd(arm());
    h.cmd(proto::types::Command::Takeoff { alt_amsl_m: None });
    assert!(h.run_until(5.0, |h| h.ap.commander().mode() == FlightMode::AutoLoiter));
    assert!(h.position_sp([1.0, -2.0, -3.0], 0.5));
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    h
}

#[test]
fn offboard_needs_a_fresh_setpoint() {
    let mut h = Harness::new(Config::default());
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::TemporarilyRejected
    );
    assert!(h.position_sp([0.0, 0.0, -1.0], 0.0));
    // Just inside COM_OF_LOSS_T (1.0 s) after the setpoint: accepted, and while disarmed.
    h.run(0.999);
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    assert!(!h.ap.commander().armed());
}

#[test]
fn offboard_refused_just_after_the_stream_went_stale() {
    let mut h = Harness::new(Config::default());
    assert!(h.position_sp([0.0, 0.0, -1.0], 0.0));
    h.run(1.002);
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::TemporarilyRejected
    );
    assert!(h.events.iter().any(|e| e.contains("Offboard")));
}

#[test]
fn tracks_position_and_attitude_targets() {
    let mut h = flying_offboard(Config::default());
    let (r, p, y) = (0.1f64, -0.1f64, 0.5f64);
    let (sr, cr) = (r / 2.0).sin_cos();
    let (sp, cp) = (p / 2.0).sin_cos();
    let (sy, cy) = (y / 2.0).sin_cos();
    let q = [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ];
    let att = AttitudeTarget {
        q: Some(q),
        ..AttitudeTarget::default()
    };
    assert!(h.ap.on_attitude_target(h.t, &att).is_ok());
    h.step();
    let tg = *h.ap.commander().target();
    assert_eq!(tg.p_n, [1.0, -2.0, -3.0]);
    for (a, b) in tg.euler.iter().zip([r, p, y]) {
        assert!((a - b).abs() < 1e-9);
    }
    // Attitude target stale after COM_OF_LOSS_T while positions keep coming: level, yaw from
    // the position target.
    for _ in 0..12 {
        h.run(0.1);
        assert!(h.position_sp([1.0, -2.0, -3.0], 0.25));
    }
    h.step();
    let tg = *h.ap.commander().target();
    assert_eq!(tg.euler, [0.0, 0.0, 0.25]);
    assert_eq!(h.ap.commander().mode(), FlightMode::Offboard);
}

#[test]
fn silence_triggers_position_hold_after_com_of_loss_t() {
    let mut h = flying_offboard(Config::default());
    h.run(3.0); // no further setpoints from here: the first one is 0 s old at the switch
    assert_ne!(h.ap.commander().mode(), FlightMode::Offboard);
    let mut h = flying_offboard(Config::default());
    let t_sp = h.t;
    h.run_until(2.0, |h| h.ap.commander().mode() != FlightMode::Offboard);
    let dt = h.t - t_sp;
    assert!(dt > 1.0 && dt <= 1.0 + 2.0 * DT, "failsafe after {dt} s");
    assert_eq!(h.ap.commander().mode(), FlightMode::Posctl);
    assert!(h.ap.commander().armed());
    assert!(!h.ap.commander().landed());
    // Holds where it was.
    let hold = h.ap.commander().target().p_n;
    assert!((hold[0] - 1.0).abs() < 1e-6 && (hold[2] + 3.0).abs() < 1e-6);
    assert!(h.events.iter().any(|e| e.contains("Failsafe")));
}

#[test]
fn com_obl_rc_act_4_lands() {
    let mut c = Config::default();
    c.ap.obl_rc_act = 4;
    let mut h = flying_offboard(c);
    h.run(1.1);
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLand);
}

#[test]
fn com_of_loss_t_param_moves_the_bound() {
    let mut h = flying_offboard(Config::default());
    let (i, ch) = h.ap.param_set("COM_OF_LOSS_T", ParamValue::Real32(0.5));
    assert!(i.is_some() && ch.is_some());
    assert!(h.position_sp([1.0, -2.0, -3.0], 0.5));
    h.run(0.45);
    assert_eq!(h.ap.commander().mode(), FlightMode::Offboard);
    h.run(0.1);
    assert_eq!(h.ap.commander().mode(), FlightMode::Posctl);
}

#[test]
fn stale_position_target_is_not_flown_to() {
    let mut h = Harness::new(Config::default());
    assert!(h.position_sp([5.0, 5.0, -3.0], 0.0));
    h.run(2.0);
    let att = AttitudeTarget {
        q: Some([1.0, 0.0, 0.0, 0.0]),
        ..AttitudeTarget::default()
    };
    assert!(h.ap.on_attitude_target(h.t, &att).is_ok());
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    h.step();
    assert_eq!(h.ap.commander().target().p_n, [0.0, 0.0, 0.0]);
}
