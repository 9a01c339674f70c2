//! AUTO.MISSION and AUTO.RTL over the perfect-tracker vehicle: a mission uploaded through the
//! protocol is flown item by item (MISSION_ITEM_REACHED in order, each waypoint reached inside
//! its acceptance radius and held for its hold time), Return climbs to RTL_RETURN_ALT (or stays
//! higher) before flying home, lands on home and disarms; mission mode is refused without a
//! mission, Return when disarmed. Sim time throughout.

mod autopilot_common;
use autopilot_common::*;
use proto::types::{
    mav_frame, Command, CommandResult, FlightMode, MissionItem, ParamValue, Source,
};
use proto::wire::ids::cmd;
use sitl::autopilot::mission::ReturnPhase;
use sitl::autopilot::Config;

const GCS: Source = Source {
    sysid: 255,
    compid: 190,
};

fn item(seq: u16, command: u16, frame: u8, p: [f32; 4], x: f64, y: f64, z: f32) -> MissionItem {
    MissionItem {
        seq,
        frame,
        command,
        current: seq == 0,
        autocontinue: true,
        params: p,
        x,
        y,
        z,
        mission_type: 0,
    }
}

/// Takeoff to 5 m, three local waypoints (the second held 2 s), speed change, Return.
fn six_items() -> Vec<MissionItem> {
    let l = mav_frame::LOCAL_NED;
    vec![
        item(
            0,
            cmd::NAV_TAKEOFF,
            mav_frame::GLOBAL_RELATIVE_ALT_INT,
            [0.0, 0.0, 0.0, f32::NAN],
            0.0,
            0.0,
            5.0,
        ),
        item(
            1,
            cmd::NAV_WAYPOINT,
            l,
            [0.0, 1.0, 0.0, f32::NAN],
            10.0,
            0.0,
            -5.0,
        ),
        item(
            2,
            cmd::NAV_WAYPOINT,
            l,
            [2.0, 1.0, 0.0, 90.0],
            10.0,
            10.0,
            -6.0,
        ),
        item(
            3,
            cmd::DO_CHANGE_SPEED,
            mav_frame::MISSION,
            [1.0, 3.0, -1.0, 0.0],
            0.0,
            0.0,
            0.0,
        ),
        item(
            4,
            cmd::NAV_WAYPOINT,
            l,
            [0.0, 0.5, 0.0, f32::NAN],
            0.0,
            10.0,
            -5.0,
        ),
        item(
            5,
            cmd::NAV_RETURN_TO_LAUNCH,
            mav_frame::MISSION,
            [0.0; 4],
            0.0,
            0.0,
            0.0,
        ),
    ]
}

fn upload(h: &mut Harness, items: &[MissionItem]) {
    let p = h.ap.mission_mut();
    p.on_count(0.0, 1, GCS, items.len() as u16, 0);
    for it in items {
        p.on_item(0.0, 1, GCS, it, true);
    }
    p.take_replies();
    let nav = h.nav;
    let t = h.t;
    h.ap.apply_plan_changes(t, &nav);
}

fn set_real(h: &mut Harness, name: &str, v: f32) {
    assert!(h.ap.param_set(name, ParamValue::Real32(v)).1.is_some());
}

#[test]
fn six_item_mission_reached_in_order_within_radius_and_ends_disarmed_at_home() {
    let items = six_items();
    let mut reached: Vec<(u16, f64, [f64; 3])> = Vec::new();
    let mut max_up = 0.0f64;
    let mut h = Harness::new(Config::default());
    set_real(&mut h, "RTL_RETURN_ALT", 8.0);
    upload(&mut h, &items);
    assert_eq!(h.ap.commander().plan().len(), 6);
    assert_eq!(h.cmd(arm()), CommandResult::Accepted);
    assert_eq!(
        h.cmd(set_mode(FlightMode::AutoMission)),
        CommandResult::Accepted
    );
    let mut hold_start = None;
    let mut yaws = Vec::new();
    for _ in 0..(200.0 / DT) as usize {
        h.step();
        max_up = max_up.max(-h.nav.p_n[2]);
        for s in h.ap.take_reached() {
            reached.push((s, h.t, h.nav.p_n));
            yaws.push(h.nav.euler[2]);
        }
        if hold_start.is_none() && (h.nav.p_n[0] - 10.0).hypot(h.nav.p_n[1] - 10.0) < 1e-6 {
            hold_start = Some(h.t);
        }
        if !h.ap.commander().armed() && h.ap.commander().landed() {
            break;
        }
    }
    let seqs: Vec<u16> = reached.iter().map(|r| r.0).collect();
    assert_eq!(seqs, vec![0, 1, 2, 3, 4, 5], "{:?}", h.events);
    for (seq, _, p) in &reached {
        let it = items[usize::from(*seq)];
        if it.command == cmd::NAV_WAYPOINT {
            let d =
                ((p[0] - it.x).powi(2) + (p[1] - it.y).powi(2) + (p[2] - f64::from(it.z)).powi(2))
                    .sqrt();
            assert!(
                d <= f64::from(it.params[1]),
                "item {seq} reached {d} m away"
            );
        }
    }
    // Item 2's yaw (p4 = 90 deg), turned at up to 45 deg/s; NaN yaws keep the heading.
    assert!(
        (yaws[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-9,
        "{yaws:?}"
    );
    assert_eq!(yaws[1], 0.0);
    assert!(
        (yaws[4] - std::f64::consts::FRAC_PI_2).abs() < 1e-9,
        "{yaws:?}"
    );
    // Item 2's hold: reached no earlier than 2 s after arriving there.
    let t2 = reached[2].1;
    assert!(
        t2 - hold_start.unwrap() >= 2.0 - 1e-6,
        "hold {}",
        t2 - hold_start.unwrap()
    );
    // Return climbed to RTL_RETURN_ALT (8 m) from the 5 m waypoint, landed at home, disarmed.
    assert!((max_up - 8.0).abs() < 1e-6, "{max_up}");
    assert!(h.nav.p_n[0].hypot(h.nav.p_n[1]) < 1e-6, "{:?}", h.nav.p_n);
    assert!(!h.ap.commander().armed());
    assert_eq!(
        h.ap.commander().mission_current().2,
        sitl::autopilot::mission::mission_state::COMPLETE
    );
}

/// Hovering at (x, 0, -alt) in Hold.
fn hovering_at(x: f64, alt: f64) -> Harness {
    let mut h = Harness::new(Config::default());
    assert_eq!(h.cmd(arm()), CommandResult::Accepted);
    h.cmd(Command::Takeoff {
        alt_amsl_m: Some(488.0 + alt),
    });
    assert!(h.run_until(30.0, |h| h.ap.commander().mode() == FlightMode::AutoLoiter));
    assert!(h.position_sp([x, 0.0, -alt], 0.0));
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    for _ in 0..40 {
        assert!(h.position_sp([x, 0.0, -alt], 0.0));
        h.run(0.05);
    }
    assert!(h.run_until(30.0, |h| (h.nav.p_n[0] - x).abs() < 1e-6));
    h
}

/// Flies the Return to the end: (highest altitude, altitude when horizontal motion began).
fn fly_return(h: &mut Harness) -> (f64, f64) {
    let x0 = h.nav.p_n[0];
    let mut max_up = 0.0f64;
    let mut up_at_leave = None;
    for _ in 0..(200.0 / DT) as usize {
        h.step();
        max_up = max_up.max(-h.nav.p_n[2]);
        if up_at_leave.is_none() && (h.nav.p_n[0] - x0).abs() > 1e-9 {
            up_at_leave = Some(-h.nav.p_n[2]);
        }
        if !h.ap.commander().armed() {
            break;
        }
    }
    (max_up, up_at_leave.unwrap_or(f64::NAN))
}

#[test]
fn return_climbs_to_rtl_return_alt_then_flies_home_lands_and_disarms() {
    let mut h = hovering_at(20.0, 3.0);
    set_real(&mut h, "RTL_RETURN_ALT", 10.0);
    assert_eq!(h.cmd(Command::ReturnToLaunch), CommandResult::Accepted);
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoRtl);
    assert_eq!(h.ap.commander().return_phase(), Some(ReturnPhase::Climb));
    let (max_up, up_at_leave) = fly_return(&mut h);
    assert!((max_up - 10.0).abs() < 1e-6, "{max_up}");
    assert!(
        (up_at_leave - 10.0).abs() < 1e-3,
        "left before the climb was done: {up_at_leave}"
    );
    assert!(
        h.nav.p_n[0].hypot(h.nav.p_n[1]) < 1e-6 && h.nav.p_n[2] == 0.0,
        "{:?}",
        h.nav.p_n
    );
    assert!(!h.ap.commander().armed());
    assert!(
        h.events.iter().any(|e| e == "Return: landing"),
        "{:?}",
        h.events
    );
}

#[test]
fn return_from_higher_stays_higher_and_do_set_mode_starts_it() {
    let mut h = hovering_at(20.0, 6.0);
    set_real(&mut h, "RTL_RETURN_ALT", 4.0);
    let (main, sub) = FlightMode::AutoRtl.px4_main_sub();
    assert_eq!((main, sub), (4, 5));
    assert_eq!(
        h.cmd(Command::SetMode { main, sub }),
        CommandResult::Accepted
    );
    let (max_up, up_at_leave) = fly_return(&mut h);
    assert!(
        (max_up - 6.0).abs() < 1e-6 && (up_at_leave - 6.0).abs() < 1e-3,
        "{max_up} {up_at_leave}"
    );
    assert!(!h.ap.commander().armed());
}

#[test]
fn com_obl_rc_act_3_returns() {
    let mut c = Config::default();
    c.ap.obl_rc_act = 3;
    let mut h = Harness::new(c);
    assert_eq!(h.cmd(arm()), CommandResult::Accepted);
    h.cmd(Command::Takeoff { alt_amsl_m: None });
    assert!(h.run_until(30.0, |h| h.ap.commander().mode() == FlightMode::AutoLoiter));
    assert!(h.position_sp([5.0, 0.0, -3.0], 0.0));
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    // No more setpoints: after COM_OF_LOSS_T the failsafe returns.
    assert!(
        h.run_until(3.0, |h| h.ap.commander().mode() == FlightMode::AutoRtl),
        "{:?}",
        h.events
    );
    assert!(
        h.events
            .iter()
            .any(|e| e == "Failsafe: offboard lost, activating return"),
        "{:?}",
        h.events
    );
    assert!(h.run_until(120.0, |h| !h.ap.commander().armed()));
}

#[test]
fn mission_mode_needs_a_mission_and_return_needs_arming() {
    let mut h = Harness::new(Config::default());
    assert_eq!(
        h.cmd(set_mode(FlightMode::AutoMission)),
        CommandResult::TemporarilyRejected
    );
    assert_eq!(
        h.cmd(Command::ReturnToLaunch),
        CommandResult::TemporarilyRejected
    );
    assert_eq!(
        h.cmd(Command::MissionStart { first: 0 }),
        CommandResult::TemporarilyRejected
    );
    upload(&mut h, &six_items());
    assert_eq!(
        h.cmd(Command::SetMissionCurrent { seq: 6 }),
        CommandResult::Denied
    );
    assert_eq!(
        h.cmd(Command::SetMissionCurrent { seq: 5 }),
        CommandResult::Accepted
    );
    assert_eq!(h.ap.commander().mission_current().0, 5);
    // Mission mode may be entered disarmed (it starts at arming), as PX4.
    assert_eq!(
        h.cmd(Command::MissionStart { first: 1 }),
        CommandResult::Accepted
    );
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoMission);
    assert_eq!(h.ap.commander().mission_current().0, 1);
    h.run(1.0);
    assert_eq!(h.nav.p_n, [0.0; 3], "nothing flies before arming");
}

#[test]
fn mission_flight_is_deterministic() {
    let run = || {
        let mut h = Harness::new(Config::default());
        upload(&mut h, &six_items());
        h.cmd(arm());
        h.cmd(set_mode(FlightMode::AutoMission));
        let mut trace = Vec::new();
        for k in 0..40_000 {
            h.step();
            if k % 1000 == 0 {
                trace.push(h.nav.p_n.map(f64::to_bits));
            }
        }
        trace
    };
    assert_eq!(run(), run());
}

#[test]
fn return_altitude_stays_inside_the_vertical_fence() {
    let mut h = hovering_at(10.0, 3.0);
    set_real(&mut h, "GF_MAX_VER_DIST", 6.0);
    set_real(&mut h, "RTL_RETURN_ALT", 30.0);
    assert_eq!(h.cmd(Command::ReturnToLaunch), CommandResult::Accepted);
    let (max_up, _) = fly_return(&mut h);
    assert!(
        (max_up - (6.0 - sitl::autopilot::GF_HOLD_INSIDE_M)).abs() < 1e-6,
        "{max_up}"
    );
    assert!(!h.ap.commander().armed());
}
