//! COM_OBL_LAND_T: the offboard-loss failsafe holds position, then lands after the configured
//! time (0 = hold forever, PX4's behaviour); taking the vehicle back into OFFBOARD within that
//! time cancels the landing. Checked just before and just after the bound.

mod autopilot_common;
use autopilot_common::*;
use proto::types::{CommandResult, FlightMode, ParamValue};
use sitl::autopilot::Config;

/// Flying in OFFBOARD at [1, -2, -3]; the stream stops after the switch.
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

/// Run until the failsafe fires, return its time.
fn until_failsafe(h: &mut Harness) -> f64 {
    assert!(h.run_until(3.0, |h| h.ap.commander().mode() != FlightMode::Offboard));
    assert_eq!(h.ap.commander().mode(), FlightMode::Posctl);
    h.t
}

#[test]
fn default_zero_holds_forever() {
    let mut h = flying_offboard(Config::default());
    until_failsafe(&mut h);
    h.run(30.0);
    assert_eq!(h.ap.commander().mode(), FlightMode::Posctl);
    assert!(h.ap.commander().armed() && !h.ap.commander().landed());
}

#[test]
fn lands_after_com_obl_land_t() {
    let mut h = flying_offboard(Config::default());
    let (i, ch) = h.ap.param_set("COM_OBL_LAND_T", ParamValue::Real32(4.0));
    assert!(i.is_some() && ch.is_some());
    let t0 = until_failsafe(&mut h);
    assert!(h.run_until(10.0, |h| h.ap.commander().mode() == FlightMode::AutoLand));
    let waited = h.t - t0;
    assert!(
        (4.0..4.0 + 3.0 * 1e-3 + 1e-9).contains(&waited),
        "landed after {waited} s"
    );
    assert!(h.events.iter().any(|e| e.contains("COM_OBL_LAND_T")));
    // ... and it really comes down and disarms (COM_DISARM_LAND).
    assert!(h.run_until(20.0, |h| !h.ap.commander().armed()));
}

#[test]
fn offboard_again_within_the_time_cancels_the_landing() {
    let mut h = flying_offboard(Config::default());
    h.ap.param_set("COM_OBL_LAND_T", ParamValue::Real32(4.0));
    until_failsafe(&mut h);
    h.run(3.0);
    assert!(h.position_sp([1.0, -2.0, -3.0], 0.5));
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    for _ in 0..40 {
        h.run(0.1);
        assert!(h.position_sp([1.0, -2.0, -3.0], 0.5));
    }
    assert_eq!(h.ap.commander().mode(), FlightMode::Offboard);
}

#[test]
fn a_mode_command_during_the_hold_stops_the_timer() {
    let mut h = flying_offboard(Config::default());
    h.ap.param_set("COM_OBL_LAND_T", ParamValue::Real32(2.0));
    until_failsafe(&mut h);
    h.run(1.0);
    // The operator takes over (Hold): their decision, no automatic landing any more.
    assert_eq!(
        h.cmd(set_mode(FlightMode::AutoLoiter)),
        CommandResult::Accepted
    );
    h.run(5.0);
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLoiter);
}
