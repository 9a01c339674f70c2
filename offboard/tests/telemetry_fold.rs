//! One telemetry fold: the same frames fed to the fleet link's fold (what the runner and the
//! controller read, [`VehicleView`]) and to the monitor's model ([`MonitorModel`], what
//! `offboard monitor` shows) leave the two agreeing field by field, including frames the
//! plausibility filter drops, an "unknown" battery value and a STATUSTEXT.

use std::net::SocketAddr;

use offboard::monitor::{MonitorModel, VehicleKey, TEXTS_KEEP};
use offboard::telemetry::plausibility::Plausibility;
use offboard::telemetry::{Folded, TelemetryFold, VehicleView, STATUSTEXT_KEEP};
use proto::{
    ActuatorOutputs, AttitudeEuler, BatteryStatus, FlightMode, FrameHeader, HeartbeatInfo,
    LandedState, LocalPosition, PositionTarget, SetpointFrame, Severity, StatusText, SysStatus,
    SystemStatus, TelemetryMsg, WireVersion,
};

const SYSID: u8 = 3;

fn hdr(seq: u8) -> FrameHeader {
    FrameHeader {
        version: WireVersion::V2,
        seq,
        sysid: SYSID,
        compid: 1,
        msg_id: 0,
        incompat_flags: 0,
        compat_flags: 0,
    }
}

fn hb(mode: FlightMode, armed: bool) -> TelemetryMsg {
    TelemetryMsg::Heartbeat(HeartbeatInfo {
        mode: Some(mode),
        armed,
        custom_mode: mode.custom_mode(),
        base_mode: 1 | if armed { 128 } else { 0 },
        system_status: SystemStatus::Active,
        mav_type: 15,
        autopilot: 12,
    })
}

fn pos(t_ms: u32, p: [f64; 3], v: [f64; 3]) -> TelemetryMsg {
    TelemetryMsg::LocalPosition(LocalPosition {
        time_boot_ms: t_ms,
        p_n: p,
        v_n: v,
    })
}

fn att(t_ms: u32, euler: [f64; 3]) -> TelemetryMsg {
    TelemetryMsg::Attitude(AttitudeEuler {
        time_boot_ms: t_ms,
        euler,
        w_b: [0.01, -0.02, 0.03],
    })
}

fn battery(pct: i8) -> TelemetryMsg {
    TelemetryMsg::SysStatus(SysStatus {
        battery_remaining_pct: pct,
        ..SysStatus::default()
    })
}

fn text(s: &str) -> TelemetryMsg {
    TelemetryMsg::StatusText {
        text: StatusText {
            severity: Severity::Warning,
            text: s.into(),
        },
        id: 0,
        chunk_seq: 0,
    }
}

/// A flight's worth of frames at 50 Hz, with the kinds of frames that must not reach the state.
fn frames() -> Vec<(f64, TelemetryMsg)> {
    let mut out = Vec::new();
    out.push((0.0, hb(FlightMode::Posctl, false)));
    out.push((
        0.01,
        TelemetryMsg::ExtendedSysState {
            landed_state: LandedState::OnGround,
        },
    ));
    out.push((0.015, battery(87)));
    for k in 0..100u32 {
        let t = 0.02 * f64::from(k + 1);
        let p = [0.1 * t, -0.2 * t, -t];
        out.push((t, pos(20 * k, p, [0.1, -0.2, -1.0])));
        out.push((t + 0.001, att(20 * k, [0.01 * t, -0.02 * t, 0.5 * t])));
        if k % 10 == 0 {
            out.push((t + 0.002, hb(FlightMode::Offboard, true)));
            out.push((
                t + 0.003,
                TelemetryMsg::PositionTarget {
                    time_boot_ms: 20 * k,
                    frame: SetpointFrame::LocalNed,
                    target: PositionTarget {
                        position: Some([1.0, 2.0, -3.0 - f64::from(k)]),
                        ..PositionTarget::default()
                    },
                },
            ));
            out.push((
                t + 0.004,
                TelemetryMsg::ActuatorOutputs(ActuatorOutputs {
                    time_usec: u64::from(k) * 20_000,
                    omega: [500.0, 510.0, 520.0 + f64::from(k)],
                    alpha: [0.1, -0.1, 0.0],
                }),
            ));
            out.push((t + 0.005, text(&format!("warning {k}"))));
        }
        if k == 40 {
            // Not finite, then a jump no vehicle can make: both dropped by the filter.
            out.push((t + 0.006, pos(20 * k, [f64::NAN, 0.0, 0.0], [0.0; 3])));
            out.push((t + 0.007, pos(20 * k, [9_000.0, 0.0, -1.0], [0.0; 3])));
            // MAVLink's "unknown" battery leaves the last known value.
            out.push((t + 0.008, battery(-1)));
            out.push((
                t + 0.009,
                TelemetryMsg::BatteryStatus(BatteryStatus {
                    remaining_pct: 64,
                    ..BatteryStatus::default()
                }),
            ));
        }
    }
    out
}

#[test]
fn fleet_view_and_monitor_row_agree_field_by_field() {
    // The fleet link's fold: as `Fleet` keeps it for one vehicle with default limits.
    let mut view = VehicleView::new(0, Some(SYSID));
    let mut fold = TelemetryFold::new(Plausibility::default(), STATUSTEXT_KEEP);
    let mut monitor = MonitorModel::new();
    let peer: SocketAddr = "127.0.0.1:48001".parse().unwrap();
    let (mut dropped, mut texts) = (0, 0);
    for (seq, (t, msg)) in frames().into_iter().enumerate() {
        let h = hdr(seq as u8);
        monitor.on_message(peer, &h, Some(msg.clone()), t);
        match fold.apply(&mut view, &h, msg, t) {
            Folded::Dropped => dropped += 1,
            Folded::Text(_) => texts += 1,
            _ => {}
        }
    }
    assert_eq!((dropped, texts), (2, 10));
    let row = monitor
        .get(&VehicleKey { peer, sysid: SYSID })
        .expect("the monitor saw the vehicle");

    // The runner's view, as the controller reads it.
    assert_eq!(view.pose()[..3], [2.0 * 0.1, 2.0 * -0.2, -2.0]);
    assert_eq!(view.mode, Some(FlightMode::Offboard));
    assert_eq!(view.battery_remaining_pct, Some(64));
    assert_eq!(view.telemetry_drops.total(), 2);

    // Field by field, the monitor's row shows the same state.
    assert_eq!(row.heartbeat_seen(), view.connected);
    assert_eq!(row.mode(), view.mode);
    assert_eq!(row.custom_mode(), view.custom_mode);
    assert_eq!(row.armed(), view.armed);
    assert_eq!(row.landed(), view.landed_state);
    assert_eq!(row.p_n(), Some(view.p_n));
    assert_eq!(row.v_n(), view.v_n);
    assert_eq!(row.euler(), Some(view.euler));
    assert_eq!(row.actuators(), view.actuators.as_ref());
    assert_eq!(
        row.target_p_n(),
        view.position_target.and_then(|t| t.position)
    );
    assert_eq!(row.battery_pct(), view.battery_remaining_pct);
    assert_eq!(row.plausibility().drops, view.telemetry_drops);
    assert_eq!(row.view.telemetry_drops, view.telemetry_drops);
    // The monitor keeps fewer texts for its detail view: the newest ones, the same.
    assert_eq!(row.texts().len(), TEXTS_KEEP);
    assert_eq!(
        row.texts(),
        &view.statustext[view.statustext.len() - TEXTS_KEEP..]
    );
    assert_eq!(row.last_text().map(|t| t.text.as_str()), Some("warning 90"));
    // Everything else of the view is identical too.
    let mut same = row.view.clone();
    same.statustext = view.statustext.clone();
    assert_eq!(same, view);
}

#[test]
fn dropped_frames_change_nothing_but_the_counters() {
    let mut view = VehicleView::new(0, Some(SYSID));
    let mut fold = TelemetryFold::new(Plausibility::default(), STATUSTEXT_KEEP);
    let h = hdr(0);
    assert_eq!(
        fold.apply(&mut view, &h, pos(0, [1.0, 2.0, -3.0], [0.0; 3]), 0.0),
        Folded::Stored
    );
    let before = view.clone();
    let nan = pos(20, [f64::NAN, 2.0, -3.0], [0.0; 3]);
    assert_eq!(fold.apply(&mut view, &h, nan, 0.02), Folded::Dropped);
    assert_eq!(view.telemetry_drops.total(), 1);
    let mut rest = view.clone();
    rest.telemetry_drops = before.telemetry_drops;
    assert_eq!(rest, before);
}
