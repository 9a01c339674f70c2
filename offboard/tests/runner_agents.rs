//! Per-agent deployment (issue 8, "beyond one machine"): the paper case study
//! (scenarios/paper-case-study.toml, only its ports moved to free ones) flown by six
//! `offboard run --agent k` processes against one real `sitl` fleet over real UDP, each agent
//! reading only its neighbours' forwarded telemetry; every agent's final position error per
//! phase must be within 2 cm of the same agent's in the central runner's flight of the same
//! scenario. Also: the `[deployment]` defaults and errors, a bad `--agent` index (exit 2).

mod runner_common;
use runner_common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// The flying tests of this file take turns: together they are 2 sitl fleets and 9 agent
/// processes on a 2-core host, enough to starve a vehicle's setpoint stream past its
/// offboard-loss timeout (the failure they would then show is real, but not what they test).
static FLIGHTS: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The case study with its sitl ports and the agents' listen ports moved to `ports`.
fn case_study_with_agents_on(ports: [u16; 4]) -> String {
    let text = case_study_on(ports);
    format!(
        "{text}\n[deployment]\nlisten_base_port = {}\n",
        ports[3] + 1
    )
}

/// Per agent and phase: (RMS, max) of |p_i - (r + h_i)| over the last second of the phase,
/// from a `telemetry.csv` (the central runner's has every agent, an agent's only its own:
/// NaN for the others).
fn final_errors(csv: &Path, agents: usize, phase_ends: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let text = std::fs::read_to_string(csv).unwrap();
    let mut acc = vec![vec![Vec::new(); phase_ends.len()]; agents];
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let t: f64 = f[0].parse().unwrap();
        let agent: usize = f[1].parse().unwrap();
        let err: f64 = f[14].parse().unwrap();
        let phase: usize = f[15].parse().unwrap();
        if t >= phase_ends[phase - 1] - 1.0 - 1e-9 {
            acc[agent - 1][phase - 1].push(err);
        }
    }
    acc.iter()
        .map(|per| {
            per.iter()
                .map(|w: &Vec<f64>| match w.len() {
                    0 => (f64::NAN, f64::NAN), // an agent (or phase) this file has no rows for
                    len => (
                        (w.iter().map(|e| e * e).sum::<f64>() / len as f64).sqrt(),
                        w.iter().copied().fold(0.0, f64::max),
                    ),
                })
                .collect()
        })
        .collect()
}

/// Largest |p_i(t) - p_i'(t)| of agent `k` (1-based) between two `telemetry.csv` files over
/// the samples both have (same scenario times, at log_hz), and when.
fn largest_gap(a: &Path, b: &Path, k: usize, log_hz: f64) -> (f64, f64) {
    let rows = |p: &Path| -> std::collections::HashMap<i64, [f64; 3]> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| {
                l.split(',')
                    .map(|x| x.parse::<f64>().unwrap())
                    .collect::<Vec<f64>>()
            })
            .filter(|f| f[1] as usize == k)
            .map(|f| ((f[0] * log_hz).round() as i64, [f[2], f[3], f[4]]))
            .collect()
    };
    let (ra, rb) = (rows(a), rows(b));
    let mut worst = (0.0, 0.0);
    for (key, pa) in &ra {
        if let Some(pb) = rb.get(key) {
            let d = (0..3).map(|c| (pa[c] - pb[c]).powi(2)).sum::<f64>().sqrt();
            if d > worst.0 {
                worst = (d, *key as f64 / log_hz);
            }
        }
    }
    worst
}

#[test]
fn six_agent_processes_fly_the_case_study_like_the_central_runner() {
    let Some(sitl) = sitl() else { return };
    let _turn = FLIGHTS.lock().unwrap_or_else(|e| e.into_inner());
    let dir = temp_dir("agents");
    // 7 free ports per block: the fourth block holds the GCS port and the six listen ports.
    let ports = free_ports(7);
    let scn = dir.join("case-study.toml");
    std::fs::write(&scn, case_study_with_agents_on(ports)).unwrap();
    let loaded = offboard::scenario::load(&scn).unwrap();
    let n = loaded.agents();
    assert_eq!(n, 6);
    let ends: Vec<f64> = loaded.phases.iter().map(|p| p.end_s).collect();

    // The central runner (it starts its own sitl, on the same ports, and stops it).
    let central = dir.join("central");
    let mut p = start_offboard(
        &scn,
        &central,
        &["--sitl".into(), sitl.display().to_string()],
    );
    assert_eq!(
        wait_exit(&mut p, Duration::from_secs(150)).code(),
        Some(0),
        "{}",
        logs(&central)
    );
    let reference = final_errors(&central.join("telemetry.csv"), n, &ends);
    // The case study flies the `vision` profile (docs/sensors.md): the true formation error
    // (HIL_STATE_QUATERNION) per phase is within 5 cm RMS and 10 cm max.
    for p in summary(&central)["phases"].as_array().unwrap() {
        let (rms, max) = (
            p["final_rms_error_true_m"].as_f64().unwrap(),
            p["final_max_error_true_m"].as_f64().unwrap(),
        );
        eprintln!(
            "central {}: true final rms {rms:.3e} m, max {max:.3e} m",
            p["name"]
        );
        assert!(rms < 0.05 && max < 0.1, "{p}");
    }

    // One sitl fleet, six agent processes with a common epoch 8 s ahead.
    let spawn: Vec<String> = loaded
        .spawn
        .iter()
        .map(|s| format!("{},{},{}", s[0], s[1], s[2]))
        .collect();
    // The same sensor profile as the central runner's sitl (`[plant.sitl] profile`), so the
    // agents fly what the central run flew (vision for the case study), not sitl's ideal.
    let profile: Vec<String> = match &loaded.plant.kind {
        offboard::scenario::PlantKind::Sitl(spec) => spec
            .profile
            .iter()
            .flat_map(|p| ["--profile".to_string(), p.clone()])
            .collect(),
        offboard::scenario::PlantKind::Linear { .. } => Vec::new(),
    };
    assert!(
        profile.len() == 2,
        "the case study names its profile: {profile:?}"
    );
    let _fleet = start_sitl_with(
        &sitl,
        n,
        loaded.speedup,
        &spawn.join(";"),
        ports,
        ports[3],
        &profile,
    );
    let start_at = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
        + 8.0;
    let mut agents: Vec<(PathBuf, Proc)> = (1..=n)
        .map(|k| {
            let out = dir.join(format!("agent-{k}"));
            let extra = [
                "--agent".to_string(),
                k.to_string(),
                "--start-at".into(),
                format!("{start_at:.3}"),
            ];
            let p = start_offboard(&scn, &out, &extra);
            (out, p)
        })
        .collect();
    for (out, p) in &mut agents {
        assert_eq!(
            wait_exit(p, Duration::from_secs(150)).code(),
            Some(0),
            "{}",
            logs(out)
        );
    }
    for (k, (out, _)) in agents.iter().enumerate() {
        let s = summary(out);
        assert_eq!(s["agent"], k + 1);
        assert_eq!(s["completed"], true, "{s}");
        assert_eq!(
            s["joined_at_s"],
            0.0,
            "agent {} was late for the common start: {s}",
            k + 1
        );
        assert!(s["lost_agents"].as_array().unwrap().is_empty(), "{s}");
        assert!(
            s["setpoints_sent"].as_u64().unwrap() > 0
                && s["telemetry_received"].as_u64().unwrap() > 0,
            "{s}"
        );
        // Path graph: end agents have one neighbour, the others two; each was heard.
        let nbs = s["neighbours"].as_array().unwrap();
        assert_eq!(nbs.len(), if k == 0 || k == n - 1 { 1 } else { 2 }, "{s}");
        for nb in nbs {
            assert!(
                nb["heard"] == true && nb["telemetry_received"].as_u64().unwrap() > 100,
                "{s}"
            );
        }
        let own = final_errors(&out.join("telemetry.csv"), n, &ends);
        // Not asserted (it depends on scheduling): how far apart the two flights ever were.
        let (gap, at) = largest_gap(
            &out.join("telemetry.csv"),
            &central.join("telemetry.csv"),
            k + 1,
            loaded.log_hz,
        );
        eprintln!("agent {}: largest distance to its central-runner trajectory {gap:.4} m (t = {at:.2} s)", k + 1);
        for (ph, p) in s["phases"].as_array().unwrap().iter().enumerate() {
            let (rms, max) = (
                p["final_rms_error_m"].as_f64().unwrap(),
                p["final_max_error_m"].as_f64().unwrap(),
            );
            let (c_rms, c_max) = reference[k][ph];
            assert!(
                c_rms.is_finite() && own[k][ph].0.is_finite(),
                "no samples in phase {}'s last second",
                ph + 1
            );
            eprintln!("agent {} phase {}: final rms {rms:.3e} m / max {max:.3e} m; central {c_rms:.3e} / {c_max:.3e} m", k + 1, ph + 1);
            // The summary says what its own telemetry says, and matches the central flight.
            assert!((own[k][ph].0 - rms).abs() < 1e-9 && (own[k][ph].1 - max).abs() < 1e-9);
            assert!(
                (rms - c_rms).abs() < 0.02 && (max - c_max).abs() < 0.02,
                "agent {} phase {}",
                k + 1,
                ph + 1
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn run_offboard(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(offboard())
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("run offboard");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_bad_agent_index_exits_2_naming_the_range() {
    let scn = case_study_path();
    for k in ["0", "7", "-1"] {
        let (code, err) = run_offboard(&["run", scn.to_str().unwrap(), "--agent", k]);
        assert_eq!(code, Some(2), "--agent {k}: {err}");
        assert!(
            err.contains(&format!("--agent {k}")) && err.contains("agents 1..=6"),
            "{err}"
        );
    }
}

#[test]
fn agents_local_checks_its_link_faults_before_starting_anything() {
    // --link-* go to the sitl fleet --agents-local starts: an impossible one is bad input (exit
    // 2) before any process is started; they were once ignored without a word.
    let scn = case_study_path();
    for (flag, v) in [
        ("--link-loss", "200"),
        ("--link-jitter", "inf"),
        ("--speedup", "0"),
    ] {
        let (code, err) = run_offboard(&["run", scn.to_str().unwrap(), "--agents-local", flag, v]);
        assert_eq!(code, Some(2), "{flag} {v}: {err}");
        assert!(err.contains(&format!("{flag} {v}")), "{err}");
    }
}

#[test]
fn deployment_defaults_wire_each_agent_to_its_neighbours() {
    let s = offboard::scenario::load(&case_study_path()).unwrap();
    let d = &s.deployment.agents;
    assert_eq!(d.len(), 6);
    assert_eq!(d[1].listen, "udpin:127.0.0.1:15541");
    assert_eq!(d[1].vehicle, None);
    // Path 1-2-3-4-5-6: agent 2 forwards its vehicle to agents 1 and 3, agent 6 to agent 5.
    assert_eq!(
        d[1].forward,
        vec!["127.0.0.1:15540".to_string(), "127.0.0.1:15542".to_string()]
    );
    assert_eq!(d[5].forward, vec!["127.0.0.1:15544".to_string()]);

    // Overrides: a router in front of agent 3 (nothing forwarded to it by default), agent 2
    // listening on every interface (its neighbours forward to 127.0.0.1), an explicit forward.
    let text = std::fs::read_to_string(case_study_path()).unwrap()
        + "\n[deployment]\nlisten_base_port = 16000\n[[deployment.agents]]\nagent = 3\nlisten = \"udpout:router.example:5760\"\n\
           [[deployment.agents]]\nagent = 2\nlisten = \"udpin:0.0.0.0:17000\"\nvehicle = \"udpin:0.0.0.0:14541\"\n\
           [[deployment.agents]]\nagent = 6\nforward = [\"udpout:10.0.0.5:16004\", \"10.0.0.6:9\"]\n";
    let s = offboard::scenario::parse(&text, &case_study_path()).unwrap();
    let d = &s.deployment.agents;
    assert_eq!(d[0].listen, "udpin:127.0.0.1:16000");
    assert_eq!(d[0].forward, vec!["127.0.0.1:17000".to_string()]);
    assert_eq!(d[1].forward, vec!["127.0.0.1:16000".to_string()]);
    assert_eq!(d[3].forward, vec!["127.0.0.1:16004".to_string()]);
    assert_eq!(d[1].vehicle.as_deref(), Some("udpin:0.0.0.0:14541"));
    assert_eq!(
        d[5].forward,
        vec![
            "udpout:10.0.0.5:16004".to_string(),
            "10.0.0.6:9".to_string()
        ]
    );
}

#[test]
fn a_deployment_field_error_names_file_field_and_value() {
    let base = case_study_text();
    let cases = [
        ("[[deployment.agents]]\nagent = 7\n", "deployment.agents[0].agent", "7"),
        ("[[deployment.agents]]\nagent = 2\nlisten = \"udpin:127.0.0.1:notaport\"\n", "deployment.agents[0].listen", "\"udpin:127.0.0.1:notaport\""),
        ("[[deployment.agents]]\nagent = 1\n[[deployment.agents]]\nagent = 4\nforward = [\"udpin:0.0.0.0:1\"]\n", "deployment.agents[1].forward[0]", "\"udpin:0.0.0.0:1\""),
        ("[[deployment.agents]]\nagent = 1\nlisten = \"udpin:127.0.0.1:15541\"\n", "deployment.agents.listen", "\"udpin:127.0.0.1:15541\""),
    ];
    let dir = temp_dir("deployment-errors");
    for (k, (extra, field, value)) in cases.iter().enumerate() {
        let text = format!("{base}\n{extra}");
        let e = offboard::scenario::parse(&text, Path::new("x.toml")).unwrap_err();
        assert_eq!(e.field(), *field, "{e}");
        let msg = e.to_string();
        assert!(msg.starts_with("x.toml: ") && msg.contains(value), "{msg}");
        // Through the command line: exit 2, the same message.
        let f = dir.join(format!("bad-{k}.toml"));
        std::fs::write(&f, &text).unwrap();
        let (code, err) = run_offboard(&["run", f.to_str().unwrap(), "--agent", "1"]);
        assert_eq!(code, Some(2), "{err}");
        assert!(
            err.contains(&format!("field `{field}`")) && err.contains(&f.display().to_string()),
            "{err}"
        );
    }
    // An unknown field is caught by the first stage, with its dotted path.
    let e = offboard::scenario::parse(
        &format!("{base}\n[deployment]\nlisten_port = 1\n"),
        Path::new("x.toml"),
    )
    .unwrap_err();
    assert_eq!(e.field(), "deployment.listen_port", "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// An agent process dies mid-flight (killed): its vehicle's telemetry is no longer forwarded,
/// so its neighbour sees it stale, then drops it from its own view of the graph, re-checks
/// Property 1 there (path 1-2-3 without 3 still reaches the pinned agent 1) and flies on; the
/// agent that never saw it is not affected.
#[test]
fn a_dead_agent_process_is_dropped_by_its_neighbour_only() {
    let Some(sitl) = sitl() else { return };
    let _turn = FLIGHTS.lock().unwrap_or_else(|e| e.into_inner());
    let dir = temp_dir("agents-dead");
    let ports = free_ports(4);
    let text = format!(
        "name = \"agents-dead\"\nduration_s = 14.0\nspeedup = 2.0\nlog_hz = 50.0\n[agents]\ncount = 3\n\
         spawn = [[1.0, 0.0, 0.0], [-1.0, 2.0, 0.0], [-1.0, -2.0, 0.0]]\n[graph]\nkind = \"path\"\npinning = [1.0, 0.0, 0.0]\n\
         [plant]\nkind = \"sitl\"\n[plant.sitl]\napi_base_port = {}\nbind_base_port = {}\ngcs_bind_base_port = {}\ntakeoff_alt_m = 2.0\n\
         [deployment]\nlisten_base_port = {}\n{CONTROLLER}\n[[phases]]\nstart_s = 0.0\nreference = [1.0, 1.0, -2.5, 0.0, 0.0, 0.0]\n\
         offsets = [[1.5, 0.0, 0.0], [-0.75, 1.3, 0.0], [-0.75, -1.3, 0.0]]\n[checks]\nfinal_max_error_m = 0.1\n",
        ports[0],
        ports[1],
        ports[2],
        ports[3] + 1
    );
    let scn = dir.join("dead.toml");
    std::fs::write(&scn, text).unwrap();
    let _fleet = start_sitl(&sitl, 3, 2.0, "1,0,0;-1,2,0;-1,-2,0", ports, ports[3]);
    let start_at = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
        + 8.0;
    let mut agents: Vec<(PathBuf, Proc)> = (1..=3)
        .map(|k| {
            let out = dir.join(format!("agent-{k}"));
            let p = start_offboard(
                &scn,
                &out,
                &[
                    "--agent".into(),
                    k.to_string(),
                    "--start-at".into(),
                    format!("{start_at:.3}"),
                ],
            );
            (out, p)
        })
        .collect();
    // Kill agent 3 two seconds (wall) into the flight: scenario t = 4 s.
    wait_until("the flight to be 2 s old", Duration::from_secs(30), || {
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap()
            .as_secs_f64()
            > start_at + 2.0
    });
    let _ = agents[2].1 .0.kill();
    let codes: Vec<Option<i32>> = agents
        .iter_mut()
        .take(2)
        .map(|(_, p)| wait_exit(p, Duration::from_secs(90)).code())
        .collect();
    let (s1, s2) = (summary(&agents[0].0), summary(&agents[1].0));
    assert_eq!(codes[0], Some(0), "{}", logs(&agents[0].0));
    assert!(s1["lost_agents"].as_array().unwrap().is_empty(), "{s1}");
    // Agent 2: lost its neighbour 3 (exit 1: a run that lost an agent failed its checks), kept
    // flying with agent 1 and ended in formation.
    assert_eq!(codes[1], Some(1), "{}", logs(&agents[1].0));
    assert_eq!(s2["completed"], true, "{s2}");
    let lost = s2["lost_agents"].as_array().unwrap();
    assert_eq!(lost.len(), 1, "{s2}");
    assert_eq!(lost[0]["agent"], 3);
    let t_lost = lost[0]["t_lost_s"].as_f64().unwrap();
    assert!(
        (3.0..6.0).contains(&t_lost),
        "last heard at t = {t_lost} s, killed at about 4 s: {s2}"
    );
    let kinds: Vec<&str> = s2["graph_events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["kind"].as_str().unwrap())
        .collect();
    assert_eq!(kinds, ["stale", "dropped", "property1_holds"], "{s2}");
    let max = s2["phases"][0]["final_max_error_m"].as_f64().unwrap();
    assert!(max < 0.1, "{s2}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Records what the control loop saw and sent at every tick, around another plant.
struct Recorder<'a> {
    inner: &'a mut dyn offboard::runner::Plant,
    y: Vec<Vec<[f64; 6]>>,
    u: Vec<Vec<[f64; 6]>>,
}

impl offboard::runner::Plant for Recorder<'_> {
    fn agents(&self) -> usize {
        self.inner.agents()
    }
    fn observe(&mut self, t: f64, y: &mut [[f64; 6]]) -> Result<(), offboard::runner::PlantError> {
        self.inner.observe(t, y)?;
        self.y.push(y.to_vec());
        Ok(())
    }
    fn apply(&mut self, t: f64, u: &[[f64; 6]]) -> Result<(), offboard::runner::PlantError> {
        self.u.push(u.to_vec());
        self.inner.apply(t, u)
    }
}

/// Plays recorded outputs back tick by tick; keeps what it is sent.
struct Replay<'a> {
    y: &'a [Vec<[f64; 6]>],
    tick: usize,
    u: Vec<Vec<[f64; 6]>>,
}

impl offboard::runner::Plant for Replay<'_> {
    fn agents(&self) -> usize {
        self.y[0].len()
    }
    fn observe(&mut self, _t: f64, y: &mut [[f64; 6]]) -> Result<(), offboard::runner::PlantError> {
        y.copy_from_slice(&self.y[self.tick]);
        self.tick += 1;
        Ok(())
    }
    fn apply(&mut self, _t: f64, u: &[[f64; 6]]) -> Result<(), offboard::runner::PlantError> {
        self.u.push(u.to_vec());
        Ok(())
    }
}

/// The per-agent path cannot diverge from the central one: fed the outputs the central loop
/// saw (a weighted 8-agent graph with two pinned agents, Tustin at 500 Hz, linear plant), each
/// agent's own loop (`only = Some(i)`) sends bit for bit the central u_i at every tick.
#[test]
fn each_agents_own_loop_sends_the_central_setpoints_bit_for_bit() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/weighted-heterogeneous.toml");
    let scn = offboard::scenario::load(&path).unwrap();
    let model = scn.plant.model.as_ref().unwrap();
    let mut plant =
        offboard::linear::LinearPlant::new(model, &scn.spawn, 1.0 / scn.controller.rate_hz)
            .unwrap();
    let mut rec = Recorder {
        inner: &mut plant,
        y: Vec::new(),
        u: Vec::new(),
    };
    let central = offboard::runner::run_with_plant(&scn, &mut rec, "sampled", 0.0, &mut |_, _| {});
    assert!(central.completed);
    let (ys, us) = (rec.y, rec.u);
    assert!(ys.len() > 1000 && ys.len() == us.len());
    let moved = us.last().unwrap().iter().zip(&us[0]).any(|(a, b)| a != b);
    assert!(
        moved,
        "the setpoints must change during the run for this test to mean anything"
    );
    for i in 0..scn.agents() {
        let mut replay = Replay {
            y: &ys,
            tick: 0,
            u: Vec::new(),
        };
        let own = offboard::runner::run_with_plant_for(
            &scn,
            &mut replay,
            "sampled",
            0.0,
            Some(i),
            &mut |_, _| {},
        );
        assert!(own.completed);
        assert_eq!(
            own.setpoints_sent,
            us.len() as u64,
            "one setpoint per tick for agent {}",
            i + 1
        );
        for (k, (a, c)) in replay.u.iter().zip(&us).enumerate() {
            assert_eq!(a[i], c[i], "agent {} tick {k}", i + 1);
        }
    }
}
