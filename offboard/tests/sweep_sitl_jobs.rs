//! `offboard sweep --jobs 2 --lockstep` on SITL: two lockstep fleets fly at once, each on its own
//! port block (the sweep writes the block into the run's [plant.sitl]), both runs complete and
//! are classified, each with its own folder (summary, telemetry, plots, tlogs). Kept tiny: two
//! vehicles, one 6 s phase.

mod runner_common;
use runner_common::*;
use std::process::Command;

#[test]
fn two_sitl_fleets_in_parallel_on_separate_ports() {
    let Some(sitl) = sitl() else { return };
    let dir = temp_dir("sweep-sitl");
    let ports = free_ports(10);
    let phases = r#"
[[phases]]
name = "pair"
start_s = 0.0
reference = [1.0, 0.0, -2.0, 0.0, 0.0, 0.0]
offsets = [[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]
"#;
    let text = format!(
        "name = \"sweep-pair\"\nduration_s = 6.0\nspeedup = 2.0\nlog_hz = 50.0\n[agents]\ncount = 2\nspawn = [[0.0, 1.5, 0.0], [0.0, -1.5, 0.0]]\n\
         [graph]\nkind = \"path\"\npinning = [1.0, 0.0]\n[plant]\nkind = \"sitl\"\n[plant.sitl]\ntakeoff_alt_m = 2.0\n{CONTROLLER}\n{phases}\n[checks]\nfinal_max_error_m = 0.1\n"
    );
    let f = dir.join("pair.toml");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("sweep");
    let o = Command::new(offboard())
        .arg("sweep")
        .arg(&f)
        .args(["--param", "beta=0.8,1", "--jobs", "2", "--lockstep", "--port-base", &ports[0].to_string(), "--sitl"])
        .arg(&sitl)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    let rep: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    let runs = rep["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    assert_eq!(rep["settings"]["lockstep"], true);
    let mut blocks: Vec<u64> = runs.iter().map(|r| r["port_base"].as_u64().unwrap()).collect();
    blocks.sort_unstable();
    assert_eq!(blocks, vec![u64::from(ports[0]), u64::from(ports[0]) + 10], "{runs:?}");
    for r in runs {
        assert_eq!(r["error"], serde_json::Value::Null, "{r}");
        let class = r["phases"][0]["class"].as_str().unwrap();
        // One 6 s phase from the ground: the run is classified from its own trajectories, not aborted.
        assert_ne!(class, "aborted", "{r}");
        let d = out.join(r["dir"].as_str().unwrap());
        let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
        assert_eq!(s["completed"], true, "{s}");
        assert_eq!(s["plant"], "sitl");
        assert!(d.join("telemetry.csv").is_file() && d.join("errors.svg").is_file());
        let tlogs = std::fs::read_dir(&d).unwrap().filter_map(Result::ok).filter(|e| e.path().extension().is_some_and(|x| x == "tlog")).count();
        assert_eq!(tlogs, 2, "one tlog per vehicle in {}", d.display());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
