//! Geofence breach by the vehicle's own position (PX4 GF_ACTION, fence = cylinder over home of
//! radius GF_MAX_HOR_DIST and height GF_MAX_VER_DIST): the fence shrunk under a flying vehicle,
//! or the vehicle pushed out, gives a STATUSTEXT and Hold at the point of the fence nearest the
//! vehicle, GF_HOLD_INSIDE_M inside (closed form: the per-part projection onto the cylinder);
//! setpoints outside stay rejected, velocity streams stop at the fence, leaving the hold takes a
//! mode command. Sim time, perfect-tracker vehicle.

mod autopilot_common;
use autopilot_common::*;
use proto::types::{Command, CommandResult, FlightMode, ParamValue, PositionTarget, SetpointFrame};
use sitl::autopilot::{Config, SetpointReject, GF_HOLD_INSIDE_M};

const SP: [f64; 3] = [8.0, 6.0, -3.0]; // 10 m from home, 3 m up

fn hor(p: [f64; 3]) -> f64 {
    p[0].hypot(p[1])
}

fn set(h: &mut Harness, name: &str, v: ParamValue) -> bool {
    let (_, ch) = h.ap.param_set(name, v);
    for e in h.ap.take_events() {
        let sitl::autopilot::Event::StatusText { text, .. } = e;
        h.events.push(text);
    }
    ch.is_some()
}

/// Airborne in OFFBOARD at SP, the stream alive.
fn offboard_at_sp(config: Config) -> Harness {
    let mut h = Harness::new(config);
    assert_eq!(h.cmd(arm()), CommandResult::Accepted);
    h.cmd(Command::Takeoff { alt_amsl_m: None });
    assert!(h.run_until(5.0, |h| h.ap.commander().mode() == FlightMode::AutoLoiter));
    assert!(h.position_sp(SP, 0.3));
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    stream(&mut h, 2.0, SP);
    assert!((hor(h.nav.p_n) - 10.0).abs() < 1e-9);
    h
}

/// Armed, taken off and holding (AUTO.LOITER) over home with a `gf_max_hor` m fence.
fn hovering_after_takeoff(gf_max_hor: f64) -> Harness {
    let mut c = Config::default();
    c.ap.gf_max_hor = gf_max_hor;
    let mut h = Harness::new(c);
    h.cmd(arm());
    h.cmd(Command::Takeoff { alt_amsl_m: None });
    assert!(h.run_until(5.0, |h| h.ap.commander().mode() == FlightMode::AutoLoiter));
    h
}

/// `seconds` of flight with the setpoint `p` sent every 50 ms; returns how many were accepted.
fn stream(h: &mut Harness, seconds: f64, p: [f64; 3]) -> usize {
    let mut ok = 0;
    for k in 0..(seconds / DT).round() as usize {
        if k % 50 == 0 && h.position_sp(p, 0.3) {
            ok += 1;
        }
        h.step();
    }
    ok
}

#[test]
fn shrunk_fence_holds_at_the_nearest_fence_point() {
    let mut h = offboard_at_sp(Config::default());
    assert!(set(&mut h, "GF_MAX_HOR_DIST", ParamValue::Real32(6.0)));
    h.step();
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLoiter);
    assert!(
        h.events
            .iter()
            .any(|e| e == "Geofence breached: 10.0 m from home, max 6.0"),
        "{:?}",
        h.events
    );
    assert!(h
        .events
        .iter()
        .any(|e| e == "Failsafe: geofence, activating hold at fence"));
    // The offboard computer keeps streaming the old (now outside) setpoint: rejected, the hold stays.
    let accepted = stream(&mut h, 5.0, SP);
    assert_eq!(accepted, 0);
    let p = h.nav.p_n;
    // Closed form: same bearing from home, radius 6 - 0.5, same altitude.
    let r_in = 6.0 - GF_HOLD_INSIDE_M;
    let expect = [8.0 * r_in / 10.0, 6.0 * r_in / 10.0, -3.0];
    assert!(
        (0..3).all(|k| (p[k] - expect[k]).abs() < 1e-9),
        "{p:?} vs {expect:?}"
    );
    assert!(hor(p) <= 6.0 && 6.0 - hor(p) <= 0.6);
    assert!(h.events.iter().any(|e| e == "Geofence: back inside"));
    assert!(
        h.events.iter().all(|e| e.len() <= 50),
        "one STATUSTEXT frame each: {:?}",
        h.events
    );
    assert!(!h.ap.commander().geofence_breached());
    assert!(h.ap.commander().armed());
}

#[test]
fn lowered_ceiling_holds_under_it() {
    let mut h = offboard_at_sp(Config::default());
    assert!(set(&mut h, "GF_MAX_VER_DIST", ParamValue::Real32(2.0)));
    h.run(3.0);
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLoiter);
    let p = h.nav.p_n;
    assert!(
        (p[0] - 8.0).abs() < 1e-9 && (p[1] - 6.0).abs() < 1e-9,
        "{p:?}"
    );
    assert!((-p[2] - (2.0 - GF_HOLD_INSIDE_M)).abs() < 1e-9, "{p:?}");
}

#[test]
fn pushed_out_while_holding_moves_the_hold_to_the_fence() {
    let mut h = hovering_after_takeoff(6.0);
    h.run(1.0);
    // A gust carries the vehicle 7 m east (outside) within one step.
    h.nav.p_n = [0.0, 7.0, h.nav.p_n[2]];
    h.step();
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLoiter);
    h.run(1.0);
    let p = h.nav.p_n;
    assert!(
        p[0].abs() < 1e-9 && (p[1] - (6.0 - GF_HOLD_INSIDE_M)).abs() < 1e-9,
        "{p:?}"
    );
    assert_eq!(
        h.events
            .iter()
            .filter(|e| e.starts_with("Geofence breached"))
            .count(),
        1
    );
}

#[test]
fn leaving_the_hold_takes_a_mode_command_and_outside_setpoints_stay_rejected() {
    let mut h = offboard_at_sp(Config::default());
    assert!(set(&mut h, "GF_MAX_HOR_DIST", ParamValue::Real32(6.0)));
    // Fresh setpoints inside keep arriving but the vehicle holds until told otherwise.
    stream(&mut h, 10.0, [3.0, 0.0, -3.0]);
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLoiter);
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    stream(&mut h, 1.0, [3.0, 0.0, -3.0]);
    assert!((h.nav.p_n[0] - 3.0).abs() < 1e-9);
    // Outside: rejected (counted), the vehicle stays at the last valid one.
    let before = h.ap.commander().rejected_setpoints();
    let sp = PositionTarget {
        position: Some([6.5, 0.0, -3.0]),
        yaw: Some(0.0),
        ..PositionTarget::default()
    };
    let nav = h.nav;
    assert_eq!(
        h.ap.on_position_target(h.t, SetpointFrame::LocalNed, &sp, &nav),
        Err(SetpointReject::Geofence)
    );
    assert_eq!(h.ap.commander().rejected_setpoints(), before + 1);
    h.run(0.5);
    assert!((h.nav.p_n[0] - 3.0).abs() < 1e-9);
    assert_eq!(h.ap.commander().mode(), FlightMode::Offboard);
}

#[test]
fn a_velocity_stream_stops_at_the_fence() {
    let mut h = hovering_after_takeoff(6.0);
    let vel = PositionTarget {
        velocity: Some([2.0, 0.0, 0.0]),
        ..PositionTarget::default()
    };
    let nav = h.nav;
    assert!(h
        .ap
        .on_position_target(h.t, SetpointFrame::LocalNed, &vel, &nav)
        .is_ok());
    assert_eq!(
        h.cmd(set_mode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    let mut r_max: f64 = 0.0;
    for k in 0..10_000 {
        if k % 50 == 0 {
            let nav = h.nav;
            assert!(h
                .ap
                .on_position_target(h.t, SetpointFrame::LocalNed, &vel, &nav)
                .is_ok());
        }
        h.step();
        r_max = r_max.max(hor(h.nav.p_n));
    }
    // 20 m of commanded travel; it stops GF_HOLD_INSIDE_M inside and never breaches.
    assert!((r_max - (6.0 - GF_HOLD_INSIDE_M)).abs() < 1e-9, "{r_max}");
    assert_eq!(h.ap.commander().mode(), FlightMode::Offboard);
    assert!(!h.events.iter().any(|e| e.starts_with("Geofence breached")));
}

#[test]
fn warning_only_and_none_keep_the_mode() {
    for (action, texts) in [(1, 1), (0, 0)] {
        let mut h = offboard_at_sp(Config::default());
        assert!(set(&mut h, "GF_ACTION", ParamValue::Int32(action)));
        assert!(set(&mut h, "GF_MAX_HOR_DIST", ParamValue::Real32(9.0)));
        // The held setpoint (now outside) is pulled to the fence, and the vehicle with it. (The
        // stream's repeats of it are rejected, so after COM_OF_LOSS_T offboard loss would act.)
        stream(&mut h, 0.5, SP);
        assert!(h
            .events
            .iter()
            .any(|e| e == "Geofence: offboard target held at the fence"));
        assert_eq!(
            h.ap.commander().mode(),
            FlightMode::Offboard,
            "GF_ACTION {action}"
        );
        assert_eq!(
            h.events
                .iter()
                .filter(|e| e.starts_with("Geofence breached"))
                .count(),
            texts,
            "{:?}",
            h.events
        );
        assert!(hor(h.nav.p_n) <= 9.0);
    }
}

#[test]
fn land_lands_there_and_return_returns_home() {
    for action in [5, 3] {
        let mut h = offboard_at_sp(Config::default());
        assert!(set(&mut h, "GF_ACTION", ParamValue::Int32(action)));
        assert!(set(&mut h, "GF_MAX_HOR_DIST", ParamValue::Real32(6.0)));
        h.step();
        let want = if action == 5 {
            FlightMode::AutoLand
        } else {
            FlightMode::AutoRtl
        };
        assert_eq!(h.ap.commander().mode(), want, "GF_ACTION {action}");
        let xy = [h.nav.p_n[0], h.nav.p_n[1]];
        // Return: RTL_RETURN_ALT (30 m) up at 1.5 m/s, home, down at 0.7 m/s.
        assert!(h.run_until(120.0, |h| !h.ap.commander().armed()));
        if action == 5 {
            assert!(
                (h.nav.p_n[0] - xy[0]).hypot(h.nav.p_n[1] - xy[1]) < 1e-6,
                "landed where it was"
            );
        } else {
            assert!(hor(h.nav.p_n) < 1e-6, "returned home: {:?}", h.nav.p_n);
            assert!(
                h.events
                    .iter()
                    .any(|e| e == "Failsafe: geofence, activating return"),
                "{:?}",
                h.events
            );
        }
    }
}

#[test]
fn terminate_is_refused() {
    let mut h = Harness::new(Config::default());
    assert!(!set(&mut h, "GF_ACTION", ParamValue::Int32(4)));
    assert_eq!(h.ap.params().value("GF_ACTION"), Some(2.0));
    assert!(h
        .events
        .iter()
        .any(|e| e.starts_with("Param set refused: GF_ACTION") && e.contains("terminate")));
}

#[test]
fn on_the_ground_outside_nothing_happens() {
    // Disarmed (and landed) vehicles are not failsafed: the fence acts in flight only.
    let mut c = Config::default();
    c.ap.gf_max_hor = 1.0;
    let mut h = Harness::new(c);
    h.nav.p_n = [3.0, 0.0, 0.0];
    h.run(1.0);
    assert_eq!(h.ap.commander().mode(), FlightMode::Posctl);
    assert!(!h.events.iter().any(|e| e.starts_with("Geofence")));
}

#[test]
fn steady_wind_pushes_the_real_vehicle_out_and_the_hold_brings_it_back() {
    use sitl::autopilot::{Autopilot, Event, NavInput};
    use sitl::core::{Vehicle, Wind};
    // Full dynamics (RK4, SMC, actuators) hovering 2 cm inside a 6 m fence; a steady 6 m/s wind
    // with drag 0.5 N s/m gives the SMC's boundary-layer offset e = phi a / (k lambda),
    // a = c |w| / m (core_wind.rs), about 6 cm downwind: out of the fence.
    let mut c = Config::default();
    c.ap.gf_max_hor = 6.0;
    let mut v =
        Vehicle::new_hovering(c.vehicle.clone(), c.gains.clone(), [5.98, 0.0, -3.0], 0.0).unwrap();
    v.set_armed(true);
    let nav_of = |v: &Vehicle| {
        let s = v.state();
        NavInput {
            p_n: s.p_n,
            v_n: s.v_n,
            euler: s.euler,
            on_ground: s.on_ground,
        }
    };
    let mut ap = Autopilot::new(c.clone(), home(), &nav_of(&v), 2, 0.0);
    let mut t = 0.0;
    let nav = nav_of(&v);
    let r = ap.handle_command(
        t,
        0,
        &Command::ArmDisarm {
            arm: true,
            force: true,
        },
        &nav,
    );
    assert_eq!(r.result, CommandResult::Accepted);
    let mut texts = Vec::new();
    let run = |ap: &mut Autopilot,
               v: &mut Vehicle,
               t: &mut f64,
               seconds: f64,
               texts: &mut Vec<String>| {
        for _ in 0..(seconds / DT).round() as usize {
            let target = ap.update(*t, &nav_of(v));
            v.step(DT, &target);
            *t += DT;
            texts.extend(ap.take_events().into_iter().map(|e| {
                let Event::StatusText { text, .. } = e;
                text
            }));
        }
    };
    run(&mut ap, &mut v, &mut t, 1.0, &mut texts);
    assert_eq!(ap.commander().mode(), FlightMode::Posctl);
    let (w, drag) = (6.0, 0.5);
    v.set_wind(Wind {
        mean_n: [w, 0.0, 0.0],
        drag_coeff: drag,
        ..Wind::default()
    });
    run(&mut ap, &mut v, &mut t, 20.0, &mut texts);
    assert!(
        texts.iter().any(|e| e.starts_with("Geofence breached")),
        "{texts:?}"
    );
    assert!(
        texts.iter().any(|e| e == "Geofence: back inside"),
        "{texts:?}"
    );
    assert_eq!(ap.commander().mode(), FlightMode::AutoLoiter);
    let g = &c.gains;
    let e = g.phi[0] * (drag * w / c.vehicle.mass) / (g.k[0] * g.lambda[0]);
    let p = v.state().p_n;
    let want = 6.0 - GF_HOLD_INSIDE_M + e;
    println!(
        "wind offset e = {e:.4} m; holding at x = {:.4} m (closed form {want:.4}), fence 6 m",
        p[0]
    );
    assert!((p[0] - want).abs() < 2e-3, "x = {} vs {want}", p[0]);
    assert!(hor(p) <= 6.0 && 6.0 - hor(p) <= 0.6);
}

#[test]
fn a_fence_hold_during_the_offboard_loss_hold_keeps_its_landing_timer() {
    let mut h = offboard_at_sp(Config::default());
    assert!(set(&mut h, "COM_OBL_LAND_T", ParamValue::Real32(4.0)));
    // The offboard computer dies: position hold (POSCTL), COM_OBL_LAND_T starts.
    assert!(h.run_until(3.0, |h| h.ap.commander().mode() == FlightMode::Posctl));
    let t0 = h.t;
    h.run(1.0);
    assert!(set(&mut h, "GF_MAX_HOR_DIST", ParamValue::Real32(6.0)));
    h.step();
    assert_eq!(h.ap.commander().mode(), FlightMode::AutoLoiter);
    assert!(h.run_until(10.0, |h| h.ap.commander().mode() == FlightMode::AutoLand));
    let waited = h.t - t0;
    assert!(
        (4.0..4.0 + 3.0 * DT + 1e-9).contains(&waited),
        "landed {waited} s after the offboard loss"
    );
    assert!(hor(h.nav.p_n) <= 6.0);
}

#[test]
fn uploaded_polygon_fence_is_enforced() {
    use proto::types::{mav_frame, MissionItem, Source};
    use proto::wire::ids::cmd;
    let mut h = offboard_at_sp(Config::default());
    let here = h.nav.p_n;
    // A square inclusion polygon 4 m around home (SP lies outside it), uploaded as a fence plan.
    let home = autopilot_common::home();
    let deg_n = |m: f64| home.lat_deg + (m / 6_378_137.0f64).to_degrees();
    let deg_e =
        |m: f64| home.lon_deg + (m / (6_378_137.0 * home.lat_deg.to_radians().cos())).to_degrees();
    let corners = [(-4.0, -4.0), (4.0, -4.0), (4.0, 4.0), (-4.0, 4.0)];
    let gcs = Source {
        sysid: 255,
        compid: 190,
    };
    let p = h.ap.mission_mut();
    p.on_count(0.0, 1, gcs, 4, 1);
    for (k, (n, e)) in corners.iter().enumerate() {
        let it = MissionItem {
            seq: k as u16,
            frame: mav_frame::GLOBAL_INT,
            command: cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            params: [4.0, 0.0, 0.0, 0.0],
            x: deg_n(*n),
            y: deg_e(*e),
            mission_type: 1,
            autocontinue: true,
            ..MissionItem::default()
        };
        p.on_item(0.0, 1, gcs, &it, true);
    }
    assert_eq!(p.store().fence.len(), 4);
    let (t, nav) = (h.t, h.nav);
    h.ap.apply_plan_changes(t, &nav);
    h.step();
    assert!(
        hor(here) > 4.0 * 2f64.sqrt(),
        "SP is outside the square: {here:?}"
    );
    assert_eq!(
        h.ap.commander().mode(),
        FlightMode::AutoLoiter,
        "{:?}",
        h.events
    );
    assert!(
        h.events
            .iter()
            .any(|e| e == "Geofence breached: outside the fence plan"),
        "{:?}",
        h.events
    );
    // Setpoints outside the plan are refused, inside accepted.
    assert!(!h.position_sp([5.0, 0.0, -3.0], 0.0));
    assert!(h.position_sp([3.0, 0.0, -3.0], 0.0));
}
