//! End to end over MAVLink (issue 4): three vehicles, each its own `sitl` process so one can be
//! killed mid-flight. Path graph 1-2-3 pinned at 1: losing vehicle 3 leaves 1-2 connected to
//! the leader (Property 1 still holds), so 1 and 2 finish the formation and land; the summary
//! names agent 3 and when it was lost, and the run exits 1.

mod runner_common;
use runner_common::*;
use std::time::{Duration, Instant};

#[test]
fn killing_one_vehicle_mid_flight_the_others_finish_and_exit_is_1() {
    let Some(sitl) = sitl() else { return };
    let dir = temp_dir("lost");
    let speedup = 2.0;
    let spawn = [[0.0, -2.0], [0.0, 0.0], [0.0, 2.0]];
    let mut ports = Vec::new();
    let mut procs = Vec::new();
    for s in spawn {
        let p = free_ports(1);
        procs.push(Some(start_sitl(
            &sitl,
            1,
            speedup,
            &format!("{},{},0", s[0], s[1]),
            p,
            p[3],
        )));
        ports.push(p);
    }
    let text = format!(
        "name = \"lost\"\nduration_s = 12.0\nspeedup = {speedup}\nlog_hz = 50.0\n[agents]\ncount = 3\n\
         spawn = [[0.0, -2.0, 0.0], [0.0, 0.0, 0.0], [0.0, 2.0, 0.0]]\n[graph]\nkind = \"path\"\npinning = [1.0, 0.0, 0.0]\n\
         [plant]\nkind = \"sitl\"\n[plant.sitl]\ntakeoff_alt_m = 2.0\n{CONTROLLER}\n[[phases]]\nstart_s = 0.0\n\
         reference = [1.0, 0.0, -2.5, 0.0, 0.0, 0.0]\noffsets = [[0.0, -1.5, 0.0], [0.0, 0.0, 0.0], [0.0, 1.5, 0.0]]\n\
         [faults]\nstale_after_s = 0.5\ndrop_after_s = 2.0\n"
    );
    let f = dir.join("lost.toml");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("out");
    // Each vehicle process has sysid 1 on its own ports: --connect adopts it per link.
    let mut args = vec!["--connect".to_string()];
    args.extend(ports.iter().map(|p| format!("udpin:127.0.0.1:{}", p[0])));
    let mut off = start_offboard(&f, &out, &args);
    // Kill vehicle 3 four scenario seconds into the formation (the runner's checkpoint).
    wait_until("t = 4 s of the flight", Duration::from_secs(60), || {
        checkpoint_t(&out).is_some_and(|t| t >= 4.0)
    });
    let killed_at = checkpoint_t(&out).unwrap();
    let t_kill = Instant::now();
    drop(procs[2].take());
    let status = wait_exit(&mut off, Duration::from_secs(60));
    eprintln!(
        "offboard exited {:?} {:.1} s after the kill",
        status.code(),
        t_kill.elapsed().as_secs_f64()
    );
    assert_eq!(status.code(), Some(1), "{}", logs(&out));
    let s = summary(&out);
    assert_eq!(s["completed"], true, "{s}");
    let lost = s["lost_agents"].as_array().unwrap();
    assert_eq!(lost.len(), 1, "{s}");
    assert_eq!(lost[0]["agent"], 3);
    let t_lost = lost[0]["t_lost_s"].as_f64().unwrap();
    let t_drop = lost[0]["t_dropped_s"].as_f64().unwrap();
    eprintln!("agent 3 killed near t = {killed_at:.2} s; lost at {t_lost:.2} s, dropped at {t_drop:.2} s: {}", lost[0]["reason"]);
    // Killed a little after the checkpoint we read (it is written every 0.25 s wall).
    assert!(
        t_lost >= killed_at - 0.2 && t_lost <= killed_at + 1.5,
        "{s}"
    );
    assert!(t_drop - t_lost >= 2.0 - 0.1 && t_drop - t_lost < 3.5, "{s}");
    let kinds: Vec<&str> = s["graph_events"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|e| e["kind"].as_str())
        .collect();
    assert!(
        kinds.contains(&"stale")
            && kinds.contains(&"dropped")
            && kinds.contains(&"property1_holds"),
        "{kinds:?}"
    );
    // The two left finish the formation (agent 3 is not counted after its loss).
    let p = &s["phases"][0];
    assert!(p["final_max_error_m"].as_f64().unwrap() < 0.10, "{p}");
    assert!(logs(&out).contains("LOST agent 3"), "{}", logs(&out));
    let _ = std::fs::remove_dir_all(&dir);
}
