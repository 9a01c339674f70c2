//! GCS data-link loss (PX4 COM_DL_LOSS_T / NAV_DLL_ACT / COM_DLL_EXCEPT): the link counts as lost
//! only after a MAV_TYPE_GCS heartbeat was heard and then none for COM_DL_LOSS_T (checked one
//! physics step before and after the bound); the action is a mode change like the offboard-loss
//! failsafe; an offboard computer's own heartbeats never count; the regain is announced; values
//! this vehicle cannot do are refused. Sim time, perfect-tracker vehicle.

mod autopilot_common;
use autopilot_common::*;
use proto::types::{Command, CommandResult, FlightMode, ParamValue};
use sitl::autopilot::{Config, MAV_TYPE_GCS};

const MAV_TYPE_ONBOARD_CONTROLLER: u8 = 18;
const SP: [f64; 3] = [1.0, -2.0, -3.0];

fn set(h: &mut Harness, name: &str, v: i32) {
    let (i, ch) = h.ap.param_set(name, ParamValue::Int32(v));
    assert!(
        i.is_some() && ch.is_some(),
        "{name} = {v} refused: {:?}",
        h.ap.take_events()
    );
    h.events.extend(h.ap.take_events().into_iter().map(|e| {
        let sitl::autopilot::Event::StatusText { text, .. } = e;
        text
    }));
}

/// Steps up to and including an update at sim time `t_end`, streaming the offboard setpoint
/// every 50 ms (when `stream`) and a heartbeat of `hb_type` every second (when given).
fn fly_until(h: &mut Harness, t_end: f64, stream: bool, hb_type: Option<u8>) {
    let mut next_sp = h.t;
    let mut next_hb = h.t;
    while h.t <= t_end + 1e-9 {
        if stream && h.t >= next_sp {
            assert!(h.position_sp(SP, 0.5));
            next_sp += 0.05;
        }
        if let Some(ty) = hb_type {
            if h.t >= next_hb {
                h.ap.on_heartbeat(h.t, 1, ty);
                next_hb += 1.0;
            }
        }
        h.step();
    }
}

/// Airborne in OFFBOARD at SP with the setpoint stream alive; a GCS heartbeat is sent at the
/// returned time and never again.
fn offboard_with_gcs(config: Config, nav_dll_act: i32) -> (Harness, f64) {
    let mut h = Harness::new(config);
    set(&mut h, "NAV_DLL_ACT", nav_dll_act);
    set(&mut h, "COM_DL_LOSS_T", 5);
    h.ap.on_heartbeat(h.t, 1, MAV_TYPE_GCS);
    assert_eq!(h.cmd(arm()), CommandResult::Accepted);
    h.cmd(Command::Takeoff { alt_amsl_m: None });
    assert!(h.run_until(5.0, |h| h.ap.commander().mode() == FlightMode::AutoLoiter));
    assert!(h.position_sp(SP, 0.5));
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    let t = h.t + 0.5;
    fly_until(&mut h, t, true, Some(MAV_TYPE_GCS));
    // The last GCS heartbeat: exactly now.
    let t_last = h.t;
    h.ap.on_heartbeat(t_last, 1, MAV_TYPE_GCS);
    (h, t_last)
}

#[test]
fn hold_exactly_after_com_dl_loss_t() {
    let (mut h, t_last) = offboard_with_gcs(Config::default(), 1);
    fly_until(&mut h, t_last + 5.0 - DT, true, None);
    assert_eq!(h.ap.commander().mode(), FlightMode::Offboard);
    assert!(!h.ap.commander().data_link_lost());
    let home = *h.ap.commander().home();
    let params_before: Vec<_> = (0..h.ap.params().len())
        .map(|i| h.ap.params().get(i))
        .collect();
    fly_until(&mut h, t_last + 5.0 + DT, true, None);
    assert!(h.ap.commander().data_link_lost());
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLoiter);
    assert!(
        h.events
            .iter()
            .any(|e| e.starts_with("Connection to ground station lost")),
        "{:?}",
        h.events
    );
    assert!(
        h.events
            .iter()
            .any(|e| e == "Failsafe: GCS lost, activating hold"),
        "{:?}",
        h.events
    );
    // Each fits one STATUSTEXT frame (50 chars): pymavlink scripts do not reassemble chunks.
    assert!(h.events.iter().all(|e| e.len() <= 50), "{:?}", h.events);
    // Nothing else lost: home, params, armed, in the air, holding where it was.
    assert_eq!(*h.ap.commander().home(), home);
    let params_after: Vec<_> = (0..h.ap.params().len())
        .map(|i| h.ap.params().get(i))
        .collect();
    assert_eq!(params_before, params_after);
    h.run(10.0);
    assert!(h.ap.commander().armed() && !h.ap.commander().landed());
    let p = h.nav.p_n;
    assert!((0..3).all(|k| (p[k] - SP[k]).abs() < 1e-9), "{p:?}");
    // Leaving the hold is a mode command; the (still fresh) setpoint history takes it back.
    assert!(h.position_sp(SP, 0.5));
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
}

#[test]
fn land_action_lands_and_disarms() {
    let (mut h, t_last) = offboard_with_gcs(Config::default(), 3);
    fly_until(&mut h, t_last + 5.0 + DT, true, None);
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLand);
    assert!(h
        .events
        .iter()
        .any(|e| e == "Failsafe: GCS lost, activating land"));
    assert!(h.run_until(30.0, |h| !h.ap.commander().armed()));
}

#[test]
fn return_action_returns_home_lands_and_disarms() {
    let (mut h, t_last) = offboard_with_gcs(Config::default(), 2);
    fly_until(&mut h, t_last + 5.0 + DT, true, None);
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoRtl);
    assert!(
        h.events
            .iter()
            .any(|e| e == "Failsafe: GCS lost, activating return"),
        "{:?}",
        h.events
    );
    assert!(h.run_until(120.0, |h| !h.ap.commander().armed()));
    let p = h.nav.p_n;
    assert!(p[0].hypot(p[1]) < 1e-6, "landed at home: {p:?}");
}

#[test]
fn terminate_lockdown_and_non_px4_values_are_refused() {
    let mut h = Harness::new(Config::default());
    for v in [4, 5, 6] {
        let (i, ch) = h.ap.param_set("NAV_DLL_ACT", ParamValue::Int32(v));
        assert!(i.is_some(), "the old value is echoed");
        assert!(ch.is_none(), "NAV_DLL_ACT = {v} accepted");
        assert_eq!(h.ap.params().value("NAV_DLL_ACT"), Some(0.0));
    }
    let texts: Vec<String> =
        h.ap.take_events()
            .into_iter()
            .map(|e| {
                let sitl::autopilot::Event::StatusText { text, .. } = e;
                text
            })
            .collect();
    assert_eq!(
        texts
            .iter()
            .filter(|t| t.starts_with("Param set refused: NAV_DLL_ACT"))
            .count(),
        3,
        "{texts:?}"
    );
    assert!(
        texts.iter().any(|t| t.contains("terminate"))
            && texts.iter().any(|t| t.contains("lockdown"))
    );
}

#[test]
fn disabled_announces_but_does_nothing() {
    let (mut h, t_last) = offboard_with_gcs(Config::default(), 0);
    fly_until(&mut h, t_last + 30.0, true, None);
    assert!(h.ap.commander().data_link_lost());
    assert_eq!(h.ap.commander().mode(), FlightMode::Offboard);
    assert!(h
        .events
        .iter()
        .any(|e| e.starts_with("Connection to ground station lost")));
    assert!(
        !h.events.iter().any(|e| e.contains("Failsafe")),
        "{:?}",
        h.events
    );
}

#[test]
fn onboard_controller_heartbeats_never_arm_the_detector() {
    let mut h = Harness::new(Config::default());
    set(&mut h, "NAV_DLL_ACT", 3);
    set(&mut h, "COM_DL_LOSS_T", 2);
    assert_eq!(h.cmd(arm()), CommandResult::Accepted);
    h.cmd(Command::Takeoff { alt_amsl_m: None });
    assert!(h.run_until(5.0, |h| h.ap.commander().mode() == FlightMode::AutoLoiter));
    assert!(h.position_sp(SP, 0.5));
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    let t = h.t + 5.0;
    fly_until(&mut h, t, true, Some(MAV_TYPE_ONBOARD_CONTROLLER));
    // The offboard computer falls silent too (its setpoints keep the vehicle in OFFBOARD here).
    let t = h.t + 20.0;
    fly_until(&mut h, t, true, None);
    assert_eq!(h.ap.commander().gcs_last_heartbeat(), None);
    assert!(!h.ap.commander().data_link_lost());
    assert_eq!(h.ap.commander().mode(), FlightMode::Offboard);
    assert!(
        !h.events.iter().any(|e| e.contains("ground station")),
        "{:?}",
        h.events
    );
}

#[test]
fn onboard_heartbeats_do_not_keep_a_silent_gcs_alive() {
    let (mut h, t_last) = offboard_with_gcs(Config::default(), 1);
    // Only the offboard computer's heartbeats from here on.
    fly_until(
        &mut h,
        t_last + 5.0 - DT,
        true,
        Some(MAV_TYPE_ONBOARD_CONTROLLER),
    );
    assert_eq!(h.ap.commander().mode(), FlightMode::Offboard);
    fly_until(
        &mut h,
        t_last + 5.0 + DT,
        true,
        Some(MAV_TYPE_ONBOARD_CONTROLLER),
    );
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLoiter);
}

#[test]
fn regain_is_announced_and_the_failsafe_mode_stays() {
    let (mut h, t_last) = offboard_with_gcs(Config::default(), 1);
    fly_until(&mut h, t_last + 6.0, true, None);
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLoiter);
    h.ap.on_heartbeat(h.t, 0, MAV_TYPE_GCS); // any link counts
    h.step();
    assert!(!h.ap.commander().data_link_lost());
    assert!(
        h.events.iter().any(|e| e == "Data link regained"),
        "{:?}",
        h.events
    );
    let t = h.t + 3.0;
    fly_until(&mut h, t, true, Some(MAV_TYPE_GCS));
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLoiter);
    // A second loss acts again.
    let t_last = h.t;
    h.ap.on_heartbeat(t_last, 1, MAV_TYPE_GCS);
    assert!(h.position_sp(SP, 0.5));
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    fly_until(&mut h, t_last + 7.0, true, None);
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLoiter);
    assert_eq!(
        h.events
            .iter()
            .filter(|e| e.starts_with("Connection to ground station lost"))
            .count(),
        2
    );
}

#[test]
fn offboard_exception_then_the_action_once_out_of_offboard() {
    let mut c = Config::default();
    c.ap.dll_except = 4; // bit 2: Offboard
    let (mut h, t_last) = offboard_with_gcs(c, 3);
    fly_until(&mut h, t_last + 10.0, true, None);
    assert!(h.ap.commander().data_link_lost());
    assert_eq!(h.ap.commander().mode(), FlightMode::Offboard);
    assert!(
        h.events.iter().any(|e| e.contains("COM_DLL_EXCEPT")),
        "{:?}",
        h.events
    );
    // The offboard computer dies as well: offboard-loss hold, then the data-link action applies.
    let t = h.t + 1.5;
    fly_until(&mut h, t, false, None);
    assert_eq!(
        h.ap.commander().mode(),
        FlightMode::AutoLand,
        "{:?}",
        h.events
    );
    let fs: Vec<_> = h
        .events
        .iter()
        .filter(|e| e.starts_with("Failsafe"))
        .collect();
    assert_eq!(fs.len(), 2, "{fs:?}");
    assert!(fs[0].contains("offboard lost") && fs[1].contains("GCS lost"));
}

#[test]
fn arming_refused_while_the_gcs_is_lost() {
    let mut h = Harness::new(Config::default());
    set(&mut h, "NAV_DLL_ACT", 1);
    set(&mut h, "COM_DL_LOSS_T", 2);
    h.ap.on_heartbeat(h.t, 1, MAV_TYPE_GCS);
    h.run(2.5);
    assert!(h.ap.commander().data_link_lost());
    assert_eq!(h.cmd(arm()), CommandResult::TemporarilyRejected);
    assert!(h
        .events
        .iter()
        .any(|e| e.contains("PreArm: no connection to the GCS")));
    h.ap.on_heartbeat(h.t, 1, MAV_TYPE_GCS);
    assert_eq!(h.cmd(arm()), CommandResult::Accepted);
}

#[test]
fn never_heard_a_gcs_arms_and_flies_as_before() {
    let mut h = Harness::new(Config::default());
    set(&mut h, "NAV_DLL_ACT", 3);
    assert_eq!(h.cmd(arm()), CommandResult::Accepted);
    h.cmd(Command::Takeoff { alt_amsl_m: None });
    assert!(h.run_until(5.0, |h| h.ap.commander().mode() == FlightMode::AutoLoiter));
    h.run(60.0);
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLoiter);
}
