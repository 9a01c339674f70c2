//! Flight-mode transitions: arm in POSCTL, takeoff to MIS_TAKEOFF_ALT then LOITER, land, landing
//! detection and auto-disarm exactly COM_DISARM_LAND after touchdown; pre-arm refusals.

mod autopilot_common;
use autopilot_common::*;
use proto::types::{Command, CommandResult, FlightMode, LandedState};
use sitl::autopilot::Config;

#[test]
fn takeoff_hold_land_auto_disarm() {
    let mut h = Harness::new(Config::default());
    assert_eq!(h.ap.commander().mode(), FlightMode::Posctl);
    assert_eq!(h.cmd(arm()), CommandResult::Accepted);
    assert!(h.ap.commander().armed());
    assert_eq!(
        h.cmd(Command::Takeoff { alt_amsl_m: None }),
        CommandResult::Accepted
    );
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoTakeoff);
    h.step();
    assert_eq!(h.ap.commander().landed_state(), LandedState::Takeoff);
    // 2.5 m at MPC_TKO_SPEED 1.5 m/s: about 1.67 s.
    assert!(h.run_until(5.0, |h| h.ap.commander().mode() == FlightMode::AutoLoiter));
    assert!((h.nav.p_n[2] + 2.5).abs() < 0.1, "z = {}", h.nav.p_n[2]);
    assert_eq!(h.ap.commander().landed_state(), LandedState::InAir);
    h.run(1.0);
    assert!((h.ap.commander().target().p_n[2] + 2.5).abs() < 1e-9);
    assert_eq!(h.cmd(Command::Land), CommandResult::Accepted);
    assert_eq!(h.ap.commander().landed_state(), LandedState::Landing);
    assert!(h.run_until(10.0, |h| h.ap.commander().landed()));
    let touchdown = h.t;
    assert!(h.ap.commander().armed());
    // Still armed just before COM_DISARM_LAND (2 s) ...
    h.run(2.0 - 0.01);
    assert!(
        h.ap.commander().armed(),
        "disarmed early at {}",
        h.t - touchdown
    );
    // ... and disarmed just after.
    h.run(0.02);
    assert!(!h.ap.commander().armed());
    assert_eq!(h.ap.commander().landed_state(), LandedState::OnGround);
    assert!(h.events.iter().any(|e| e.contains("COM_DISARM_LAND")));
    // Arming again after the landing re-arms in Hold, ready for the next takeoff.
    assert_eq!(h.cmd(arm()), CommandResult::Accepted);
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLoiter);
    assert_eq!(
        h.cmd(Command::Takeoff { alt_amsl_m: None }),
        CommandResult::Accepted
    );
    assert!(h.run_until(5.0, |h| h.ap.commander().mode() == FlightMode::AutoLoiter));
    assert!((h.nav.p_n[2] + 2.5).abs() < 0.1);
}

#[test]
fn finite_takeoff_altitude_is_amsl() {
    let mut h = Harness::new(Config::default());
    h.cmd(arm());
    assert_eq!(
        h.cmd(Command::Takeoff {
            alt_amsl_m: Some(488.0 + 4.0)
        }),
        CommandResult::Accepted
    );
    assert!(h.run_until(8.0, |h| h.ap.commander().mode() == FlightMode::AutoLoiter));
    assert!((h.nav.p_n[2] + 4.0).abs() < 0.1);
}

#[test]
fn mis_takeoff_alt_param_changes_takeoff_height() {
    let mut h = Harness::new(Config::default());
    h.ap.param_set("MIS_TAKEOFF_ALT", proto::types::ParamValue::Real32(1.5));
    h.cmd(arm());
    h.cmd(Command::Takeoff { alt_amsl_m: None });
    assert!(h.run_until(8.0, |h| h.ap.commander().mode() == FlightMode::AutoLoiter));
    assert!((h.nav.p_n[2] + 1.5).abs() < 0.1);
}

#[test]
fn prearm_refuses_land_mode_and_disarm_in_air_is_denied() {
    let mut h = Harness::new(Config::default());
    h.cmd(arm());
    h.cmd(Command::Takeoff { alt_amsl_m: None });
    assert!(h.run_until(5.0, |h| h.ap.commander().mode() == FlightMode::AutoLoiter));
    assert_eq!(
        h.cmd(Command::ArmDisarm {
            arm: false,
            force: false
        }),
        CommandResult::Denied
    );
    assert!(h.ap.commander().armed());
    // Forced disarm works in the air (PX4 21196).
    assert_eq!(
        h.cmd(Command::ArmDisarm {
            arm: false,
            force: true
        }),
        CommandResult::Accepted
    );
    assert!(!h.ap.commander().armed());
}

#[test]
fn unsupported_mode_is_denied_and_mode_kept() {
    let mut h = Harness::new(Config::default());
    assert_eq!(
        h.cmd(Command::SetMode { main: 1, sub: 0 }),
        CommandResult::Denied
    );
    assert_eq!(h.ap.commander().mode(), FlightMode::Posctl);
    assert_eq!(h.cmd(Command::Unsupported), CommandResult::Unsupported);
}

#[test]
fn land_when_disarmed_is_rejected() {
    let mut h = Harness::new(Config::default());
    assert_eq!(h.cmd(Command::Land), CommandResult::TemporarilyRejected);
    assert_eq!(
        h.cmd(set_mode(FlightMode::AutoLand)),
        CommandResult::TemporarilyRejected
    );
    assert_eq!(h.ap.commander().mode(), FlightMode::Posctl);
}
