//! End to end over MAVLink (issue 7): killing `offboard` mid-flight. The vehicles (one `sitl`
//! process, two vehicles, COM_OBL_LAND_T set by the scenario's faults.offboard_loss_land_s)
//! hold within 0.3 m of where they were; `offboard run --resume` started within that time takes
//! them back into OFFBOARD without a new take-off and continues the scenario from the time of
//! the interrupted run's checkpoint, reaching the next formation; killed again, the vehicles
//! hold and then land and disarm after the configured time. Positions are watched on the GCS
//! link with `offboard::fleet::Monitor`.

mod runner_common;
use offboard::fleet::{Monitor, VehicleView};
use proto::FlightMode;
use runner_common::*;
use std::time::{Duration, Instant};

const SPEEDUP: f64 = 2.0;
const LAND_T: f64 = 6.0;

fn views(rt: &tokio::runtime::Runtime, m: &Monitor) -> Vec<VehicleView> {
    let _g = rt.enter();
    m.views()
}

/// Watch for `wall` seconds; returns the largest distance of each vehicle from `from`.
fn max_drift(
    rt: &tokio::runtime::Runtime,
    m: &Monitor,
    from: &[[f64; 3]],
    wall: Duration,
) -> Vec<f64> {
    let t0 = Instant::now();
    let mut worst = vec![0.0f64; from.len()];
    while t0.elapsed() < wall {
        for (i, v) in views(rt, m).iter().enumerate().take(from.len()) {
            let d = ((v.p_n[0] - from[i][0]).powi(2)
                + (v.p_n[1] - from[i][1]).powi(2)
                + (v.p_n[2] - from[i][2]).powi(2))
            .sqrt();
            worst[i] = worst[i].max(d);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    worst
}

fn positions(rt: &tokio::runtime::Runtime, m: &Monitor) -> Vec<[f64; 3]> {
    views(rt, m).iter().map(|v| v.p_n).collect()
}

#[test]
fn killed_offboard_vehicles_hold_resume_continues_then_they_land() {
    let Some(sitl) = sitl() else { return };
    let dir = temp_dir("resume");
    let ports = free_ports(2);
    let (rt, monitor) = monitor_on(ports[3]);
    let _vehicles = start_sitl(&sitl, 2, SPEEDUP, "0,-1.5,0;0,1.5,0", ports, ports[3]);
    wait_until(
        "both vehicles on the GCS link",
        Duration::from_secs(10),
        || views(&rt, &monitor).len() == 2,
    );
    let text = format!(
        "name = \"resume\"\nduration_s = 16.0\nspeedup = {SPEEDUP}\nlog_hz = 50.0\n[agents]\ncount = 2\n\
         spawn = [[0.0, -1.5, 0.0], [0.0, 1.5, 0.0]]\n[graph]\nkind = \"path\"\npinning = [1.0, 0.0]\n\
         [plant]\nkind = \"sitl\"\n[plant.sitl]\ntakeoff_alt_m = 2.0\n{CONTROLLER}\n\
         [[phases]]\nname = \"first\"\nstart_s = 0.0\nreference = [1.0, 0.0, -2.5, 0.0, 0.0, 0.0]\noffsets = [[0.0, -1.0, 0.0], [0.0, 1.0, 0.0]]\n\
         [[phases]]\nname = \"second\"\nstart_s = 8.0\nreference = [-1.0, 1.0, -3.0, 0.0, 0.0, 0.0]\noffsets = [[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]\n\
         [faults]\noffboard_loss_land_s = {LAND_T}\n"
    );
    let f = dir.join("resume.toml");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("out");
    let connect: Vec<String> = std::iter::once("--connect".to_string())
        .chain((0..2).map(|i| format!("udpin:127.0.0.1:{}", ports[0] + i)))
        .collect();

    // 1. Fly phase 1 into formation, kill offboard at t >= 5 s.
    let mut a = start_offboard(&f, &out, &connect);
    wait_until("t = 5 s of run A", Duration::from_secs(60), || {
        checkpoint_t(&out).is_some_and(|t| t >= 5.0)
    });
    drop(a.0.kill());
    let _ = a.0.wait();
    let t_kill_a = checkpoint_t(&out).unwrap();
    let at_kill = positions(&rt, &monitor);
    // 2. Hold: COM_OF_LOSS_T (1 s) then the POSCTL failsafe; watch 2.5 s sim.
    let drift = max_drift(
        &rt,
        &monitor,
        &at_kill,
        Duration::from_secs_f64(2.5 / SPEEDUP),
    );
    eprintln!("run A killed at t = {t_kill_a:.2} s; drift while holding {drift:?} m");
    assert!(drift.iter().all(|&d| d < 0.3), "{drift:?}");
    for v in views(&rt, &monitor) {
        assert_eq!(v.mode, Some(FlightMode::Posctl), "failsafe hold");
        assert!(v.armed);
    }
    // 3. Resume within COM_OBL_LAND_T: continues from the checkpoint time.
    let out_b = dir.join("out");
    let mut args = connect.clone();
    args.push("--resume".into());
    let mut b = start_offboard(&f, &out_b, &args);
    wait_until("run B in OFFBOARD", Duration::from_secs(20), || {
        views(&rt, &monitor)
            .iter()
            .all(|v| v.mode == Some(FlightMode::Offboard))
    });
    for v in views(&rt, &monitor) {
        assert_ne!(v.mode, Some(FlightMode::AutoLand), "resumed before landing");
    }
    wait_until(
        "run B at t = 14 s (phase 2 settled)",
        Duration::from_secs(40),
        || checkpoint_t(&out_b).is_some_and(|t| t >= 14.0),
    );
    let at_kill_b = positions(&rt, &monitor);
    let targets = [[-2.0, 1.0, -3.0], [0.0, 1.0, -3.0]];
    for (p, t) in at_kill_b.iter().zip(&targets) {
        let e = ((p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2) + (p[2] - t[2]).powi(2)).sqrt();
        eprintln!("resumed run: phase-2 formation error {e:.3} m");
        assert!(
            e < 0.15,
            "resumed formation reached: {p:?} vs {t:?}\n{}",
            logs(&out_b)
        );
    }
    assert!(
        logs(&out_b).contains("already armed in the air"),
        "{}",
        logs(&out_b)
    );
    assert!(logs(&out_b).contains("resuming"), "{}", logs(&out_b));
    // 4. Kill again: hold, then AUTO.LAND after COM_OBL_LAND_T (+ COM_OF_LOSS_T), then disarm.
    drop(b.0.kill());
    let _ = b.0.wait();
    let t_kill_b = Instant::now();
    wait_until(
        "AUTO.LAND after COM_OBL_LAND_T",
        Duration::from_secs_f64((LAND_T + 6.0) / SPEEDUP + 5.0),
        || {
            views(&rt, &monitor)
                .iter()
                .all(|v| v.mode == Some(FlightMode::AutoLand))
        },
    );
    let waited = t_kill_b.elapsed().as_secs_f64() * SPEEDUP;
    eprintln!("landing began {waited:.2} s (sim) after the second kill (COM_OF_LOSS_T 1 s + COM_OBL_LAND_T {LAND_T} s)");
    assert!(waited > LAND_T, "{waited}");
    wait_until("disarmed on the ground", Duration::from_secs(30), || {
        views(&rt, &monitor).iter().all(|v| !v.armed)
    });
    let _ = std::fs::remove_dir_all(&dir);
}
