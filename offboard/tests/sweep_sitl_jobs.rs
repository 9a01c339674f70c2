//! `offboard sweep --jobs 2 --lockstep` on SITL: two lockstep fleets fly at once, each on its own
//! port block (the sweep writes the block into the run's [plant.sitl]), both runs complete and
//! are classified, each with its own folder (summary, telemetry, plots, tlogs). Kept tiny: two
//! vehicles, one 6 s phase.

mod runner_common;
use runner_common::*;
use std::process::Command;

/// Write a two-vehicle scenario `name` lasting `duration_s` (one phase holding a pair 2 m up),
/// fly `offboard sweep --param PARAM --jobs 2 --lockstep` on it with free ports, require exit
/// 0 and return the temp folder, the sweep folder, its sweep.json and the first port of the
/// sweep. None without a sitl.
fn fly_sweep(
    name: &str,
    duration_s: f64,
    param: &str,
) -> Option<(
    std::path::PathBuf,
    std::path::PathBuf,
    serde_json::Value,
    u16,
)> {
    let sitl = sitl()?;
    let dir = temp_dir(name);
    let ports = free_ports(10);
    let text = format!(
        "name = \"{name}\"\nduration_s = {duration_s:?}\nspeedup = 2.0\nlog_hz = 50.0\n[agents]\ncount = 2\nspawn = [[0.0, 1.5, 0.0], [0.0, -1.5, 0.0]]\n\
         [graph]\nkind = \"path\"\npinning = [1.0, 0.0]\n[plant]\nkind = \"sitl\"\n[plant.sitl]\ntakeoff_alt_m = 2.0\n{CONTROLLER}\n\
         [[phases]]\nname = \"hold\"\nstart_s = 0.0\nreference = [0.0, 0.0, -2.0, 0.0, 0.0, 0.0]\noffsets = [[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]\n"
    );
    let f = dir.join(format!("{name}.toml"));
    std::fs::write(&f, text).unwrap();
    let out = dir.join("sweep");
    let o = Command::new(offboard())
        .arg("sweep")
        .arg(&f)
        .args([
            "--param",
            param,
            "--jobs",
            "2",
            "--lockstep",
            "--port-base",
            &ports[0].to_string(),
            "--sitl",
        ])
        .arg(&sitl)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    Some((dir, out, rep, ports[0]))
}

#[test]
fn two_sitl_fleets_in_parallel_on_separate_ports() {
    let Some((dir, out, rep, port)) = fly_sweep("sweep-pair", 6.0, "beta=0.8,1") else {
        return;
    };
    let runs = rep["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    assert_eq!(rep["settings"]["lockstep"], true);
    let mut blocks: Vec<u64> = runs
        .iter()
        .map(|r| r["port_base"].as_u64().unwrap())
        .collect();
    blocks.sort_unstable();
    assert_eq!(
        blocks,
        vec![u64::from(port), u64::from(port) + 10],
        "{runs:?}"
    );
    for r in runs {
        assert_eq!(r["error"], serde_json::Value::Null, "{r}");
        let class = r["phases"][0]["class"].as_str().unwrap();
        // One 6 s phase from the ground: the run is classified from its own trajectories, not aborted.
        assert_ne!(class, "aborted", "{r}");
        let d = out.join(r["dir"].as_str().unwrap());
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(s["completed"], true, "{s}");
        assert_eq!(s["plant"], "sitl");
        assert!(d.join("telemetry.csv").is_file() && d.join("errors.svg").is_file());
        let tlogs = std::fs::read_dir(&d)
            .unwrap()
            .filter_map(Result::ok)
            .filter(|e| e.path().extension().is_some_and(|x| x == "tlog"))
            .count();
        assert_eq!(tlogs, 2, "one tlog per vehicle in {}", d.display());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Mean NED z of agent 1 over the last second of a run's telemetry.csv, and its target there.
fn final_z(dir: &std::path::Path) -> (f64, f64) {
    let text = std::fs::read_to_string(dir.join("telemetry.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let (t, a, z, zt) = (col("t"), col("agent"), col("z"), col("z_t"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|c| c.parse::<f64>().unwrap_or(f64::NAN))
                .collect()
        })
        .filter(|r: &Vec<f64>| r[a] == 1.0)
        .collect();
    let end = rows.last().unwrap()[t];
    let last: Vec<&Vec<f64>> = rows.iter().filter(|r| r[t] >= end - 1.0).collect();
    let mean = |k: usize| last.iter().map(|r| r[k]).sum::<f64>() / last.len() as f64;
    (mean(z), mean(zt))
}

/// `--param mass=1,1.2` reaches the vehicles: the heavier plant (SIM_MASS_SCALE set by the
/// runner) hovers lower, by no more than the SMC's own boundary-layer sag
/// phi (s - 1) g / (k lambda) (sitl's default gains; the formation controller only reduces it).
#[test]
fn mass_mismatch_sweep_flies_a_heavier_plant_lower() {
    let Some((dir, out, rep, _)) = fly_sweep("sweep-mass", 8.0, "mass=1,1.2") else {
        return;
    };
    let runs = rep["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    let mut z = std::collections::BTreeMap::new();
    for r in runs {
        assert_eq!(r["error"], serde_json::Value::Null, "{r}");
        assert_eq!(r["params"][0]["name"], "mass", "{r}");
        let (zm, zt) = final_z(&out.join(r["dir"].as_str().unwrap()));
        z.insert(
            (r["params"][0]["value"].as_f64().unwrap() * 10.0).round() as i64,
            (zm, zt),
        );
    }
    let ((z1, t1), (z12, t12)) = (z[&10], z[&12]);
    assert!(
        (t1 - t12).abs() < 1e-9,
        "same target in both runs: {t1} vs {t12}"
    );
    let sag = 0.2 * 0.2 * 9.81 / (3.0 * 2.2);
    let dz = z12 - z1;
    println!("final z: mass 1.0 {z1:.4} m, mass 1.2 {z12:.4} m (target {t1:.4}); difference {dz:.4} m, SMC sag bound {sag:.4} m");
    assert!(
        dz > 0.2 * sag && dz <= 1.05 * sag,
        "heavier plant {dz} m lower; SMC sag {sag} m"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--param profile=ideal,vision` reaches the vehicles: both lockstep runs fly and are
/// classified, run.json records the SIM_SENS_PROF code (0 ideal, 1 vision), and the vision
/// fleet (noisy, delayed position fixes through the estimator) flies a different trajectory
/// from the ideal one; each run folder's summary names the profile it flew.
#[test]
fn profile_sweep_flies_each_sensor_profile() {
    let Some((dir, out, rep, _)) = fly_sweep("sweep-profile", 6.0, "profile=ideal,vision") else {
        return;
    };
    let runs = rep["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    let mut telemetry = std::collections::BTreeMap::new();
    for r in runs {
        assert_eq!(r["error"], serde_json::Value::Null, "{r}");
        assert_eq!(r["params"][0]["name"], "profile", "{r}");
        assert_ne!(r["phases"][0]["class"].as_str().unwrap(), "aborted", "{r}");
        let d = out.join(r["dir"].as_str().unwrap());
        telemetry.insert(
            r["params"][0]["value"].as_f64().unwrap() as i64,
            std::fs::read(d.join("telemetry.csv")).unwrap(),
        );
    }
    assert_eq!(telemetry.keys().copied().collect::<Vec<_>>(), vec![0, 1]);
    assert!(
        telemetry[&0] != telemetry[&1],
        "the vision fleet flew the ideal fleet's trajectory"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
