//! Idempotent commands: a resent command gets its own result but no second action (clients
//! resend with confirmation 0, MAVLINK_CLIENTS.md §0.5).

mod autopilot_common;
use autopilot_common::*;
use proto::types::{Command, CommandResult, FlightMode};
use sitl::autopilot::Config;

#[test]
fn resent_arm_and_mode_change_nothing() {
    let mut h = Harness::new(Config::default());
    assert_eq!(h.cmd(arm()), CommandResult::Accepted);
    let events = h.events.len();
    assert_eq!(h.cmd(arm()), CommandResult::Accepted);
    assert_eq!(
        h.events.len(),
        events,
        "second arm announced again: {:?}",
        h.events
    );
    assert_eq!(h.cmd(set_mode(FlightMode::Posctl)), CommandResult::Accepted);
    assert_eq!(h.events.len(), events);
}

#[test]
fn resent_takeoff_does_not_restart_the_climb() {
    let mut h = Harness::new(Config::default());
    h.cmd(arm());
    h.cmd(Command::Takeoff { alt_amsl_m: None });
    h.run(1.0);
    let z = h.ap.commander().target().p_n[2];
    assert_eq!(
        h.cmd(Command::Takeoff { alt_amsl_m: None }),
        CommandResult::Accepted
    );
    h.step();
    let z2 = h.ap.commander().target().p_n[2];
    assert!(z2 <= z, "climb restarted: {z} -> {z2}");
    assert!(h.run_until(5.0, |h| h.ap.commander().mode() == FlightMode::AutoLoiter));
    // After completion a resent takeoff stays in LOITER.
    assert_eq!(
        h.cmd(Command::Takeoff { alt_amsl_m: None }),
        CommandResult::Accepted
    );
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLoiter);
}

#[test]
fn resent_land_keeps_descending_from_where_it_was() {
    let mut h = Harness::new(Config::default());
    h.cmd(arm());
    h.cmd(Command::Takeoff { alt_amsl_m: None });
    assert!(h.run_until(5.0, |h| h.ap.commander().mode() == FlightMode::AutoLoiter));
    h.cmd(Command::Land);
    h.run(1.0);
    let z = h.ap.commander().target().p_n[2];
    assert_eq!(h.cmd(Command::Land), CommandResult::Accepted);
    h.step();
    assert!(h.ap.commander().target().p_n[2] >= z);
}
