//! HEARTBEAT.system_status as PX4 sets it (mavlink HEARTBEAT stream): STANDBY disarmed, ACTIVE
//! armed, CRITICAL armed while a failsafe's action is being flown (offboard loss, GCS data-link
//! loss, geofence hold or land), back to ACTIVE when the operator's mode command takes over and
//! to STANDBY at the disarm. A loss that triggers no action (NAV_DLL_ACT 0, GF_ACTION 1) stays
//! ACTIVE. Sim time, perfect-tracker vehicle.

mod autopilot_common;
use autopilot_common::*;
use proto::types::{Command, CommandResult, FlightMode, ParamValue, SystemStatus};
use sitl::autopilot::{Config, MAV_TYPE_GCS};

const SP: [f64; 3] = [10.0, 0.0, -3.0];

fn status(h: &Harness) -> SystemStatus {
    h.ap.commander().system_status()
}

fn set(h: &mut Harness, name: &str, v: ParamValue) {
    let (_, ch) = h.ap.param_set(name, v);
    assert!(
        ch.is_some(),
        "{name} = {v:?} refused: {:?}",
        h.ap.take_events()
    );
}

/// `seconds` of flight, the setpoint SP sent every 50 ms (when `stream`) and a GCS heartbeat
/// every second (when `gcs`).
fn fly(h: &mut Harness, seconds: f64, stream: bool, gcs: bool) {
    for k in 0..(seconds / DT).round() as usize {
        if stream && k % 50 == 0 {
            assert!(h.position_sp(SP, 0.0));
        }
        if gcs && k % 1000 == 0 {
            h.ap.on_heartbeat(h.t, 1, MAV_TYPE_GCS);
        }
        h.step();
    }
}

/// Armed in the air in OFFBOARD at SP, the stream alive.
fn offboard(config: Config) -> Harness {
    let mut h = Harness::new(config);
    assert_eq!(status(&h), SystemStatus::Standby);
    assert_eq!(h.cmd(arm()), CommandResult::Accepted);
    assert_eq!(status(&h), SystemStatus::Active);
    h.cmd(Command::Takeoff { alt_amsl_m: None });
    assert!(h.run_until(5.0, |h| h.ap.commander().mode() == FlightMode::AutoLoiter));
    assert!(h.position_sp(SP, 0.0));
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    fly(&mut h, 2.0, true, false);
    assert_eq!(status(&h), SystemStatus::Active);
    h
}

#[test]
fn offboard_loss_is_critical_until_the_operator_takes_over() {
    let mut h = offboard(Config::default());
    // COM_OF_LOSS_T = 1 s from the last setpoint (sent 50 ms before the stream's end at most).
    fly(&mut h, 0.9, false, false);
    assert_eq!(h.ap.commander().mode(), FlightMode::Offboard);
    assert_eq!(status(&h), SystemStatus::Active);
    fly(&mut h, 0.2, false, false);
    assert_eq!(
        h.ap.commander().mode(),
        FlightMode::Posctl,
        "{:?}",
        h.events
    );
    assert_eq!(status(&h), SystemStatus::Critical);
    // It stays critical while holding: the failsafe is still what flies the vehicle.
    fly(&mut h, 5.0, false, false);
    assert_eq!(status(&h), SystemStatus::Critical);
    // The operator's OFFBOARD (fresh stream) ends it.
    assert!(h.position_sp(SP, 0.0));
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    assert_eq!(status(&h), SystemStatus::Active);
}

#[test]
fn a_land_failsafe_is_critical_until_the_disarm() {
    let mut c = Config::default();
    c.ap.obl_rc_act = 4; // land
    let mut h = offboard(c);
    fly(&mut h, 1.2, false, false);
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLand);
    assert_eq!(status(&h), SystemStatus::Critical);
    assert!(h.run_until(60.0, |h| !h.ap.commander().armed()));
    assert_eq!(status(&h), SystemStatus::Standby);
    // Armed again (Hold on the ground), nothing is inherited from the old failsafe.
    assert_eq!(h.cmd(arm()), CommandResult::Accepted);
    assert_eq!(status(&h), SystemStatus::Active);
}

#[test]
fn a_failsafe_while_disarmed_leaves_nothing_for_the_arming() {
    // OFFBOARD entered on the ground (as PX4 allows), then the stream stops: the failsafe is a
    // mode change only, and arming afterwards is ACTIVE.
    let mut h = Harness::new(Config::default());
    assert!(h.position_sp([0.0, 0.0, 0.0], 0.0));
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    h.run(1.5);
    assert_eq!(h.ap.commander().mode(), FlightMode::Posctl);
    assert_eq!(status(&h), SystemStatus::Standby);
    assert_eq!(h.cmd(arm()), CommandResult::Accepted);
    assert_eq!(status(&h), SystemStatus::Active);
}

#[test]
fn gcs_loss_is_critical_only_with_an_action() {
    for (act, want) in [(1, SystemStatus::Critical), (0, SystemStatus::Active)] {
        let mut h = offboard(Config::default());
        set(&mut h, "NAV_DLL_ACT", ParamValue::Int32(act));
        set(&mut h, "COM_DL_LOSS_T", ParamValue::Int32(5));
        fly(&mut h, 3.0, true, true);
        assert_eq!(status(&h), SystemStatus::Active);
        // The last GCS heartbeat was 1 s before the end of those 3 s: 3.5 s more (4.5 s of
        // silence) is within COM_DL_LOSS_T = 5 s, 1 s after that (5.5 s) is past it.
        fly(&mut h, 3.5 - 2.0 * DT, true, false);
        assert!(!h.ap.commander().data_link_lost());
        assert_eq!(status(&h), SystemStatus::Active);
        fly(&mut h, 1.0 + 2.0 * DT, true, false);
        assert!(h.ap.commander().data_link_lost());
        assert_eq!(status(&h), want, "NAV_DLL_ACT {act}");
        // The regain alone does not end the failsafe's hold (the mode stays); OFFBOARD does.
        fly(&mut h, 1.0, true, true);
        assert!(!h.ap.commander().data_link_lost());
        assert_eq!(status(&h), want, "NAV_DLL_ACT {act}, regained");
        assert_eq!(
            h.cmd(set_mode(FlightMode::Offboard)),
            CommandResult::Accepted
        );
        assert_eq!(status(&h), SystemStatus::Active);
    }
}

#[test]
fn geofence_hold_is_critical_and_warning_only_is_not() {
    for (action, want) in [(2, SystemStatus::Critical), (1, SystemStatus::Active)] {
        let mut h = offboard(Config::default());
        set(&mut h, "GF_ACTION", ParamValue::Int32(action));
        set(&mut h, "GF_MAX_HOR_DIST", ParamValue::Real32(6.0));
        h.step();
        assert!(h.ap.commander().geofence_breached());
        assert_eq!(status(&h), want, "GF_ACTION {action}");
        // Back inside (the hold is 0.5 m inside the fence): still the failsafe's hold.
        if action == 2 {
            h.run(5.0);
            assert!(!h.ap.commander().geofence_breached());
            assert_eq!(h.ap.commander().mode(), FlightMode::AutoLoiter);
            assert_eq!(status(&h), SystemStatus::Critical);
            assert_eq!(h.cmd(set_mode(FlightMode::Posctl)), CommandResult::Accepted);
            assert_eq!(status(&h), SystemStatus::Active);
        }
    }
}
