//! Every number of a scenario has a bound (offboard::scenario::bounds, docs/hardening.md): a
//! value outside it, a negative zero where zero is not allowed, NaN / inf (as TOML floats or as
//! strings) make `offboard run` exit 2 with a message naming the file and the field, never a
//! panic or a run that cannot end (`duration_s = 1e18` would reach Vec::with_capacity unbounded).
//! The bounds themselves are tested at the boundary through the library.

use offboard::scenario::{bounds, parse};
use std::path::Path;
use std::process::Command;

const PAPER: &str = include_str!("../../scenarios/paper-linear.toml");

/// (what to replace in paper-linear.toml, its replacement, the field the error must name).
const CASES: &[(&str, &str, &str)] = &[
    ("duration_s = 20.0", "duration_s = 1e18", "duration_s"),
    ("duration_s = 20.0", "duration_s = -0.0", "duration_s"),
    ("duration_s = 20.0", "duration_s = nan", "duration_s"),
    ("duration_s = 20.0", "duration_s = \"NaN\"", "duration_s"),
    ("duration_s = 20.0", "duration_s = inf", "duration_s"),
    ("count = 6 ", "count = 1e9 ", "agents.count"),
    ("count = 6 ", "count = 1000000000 ", "agents.count"),
    ("count = 6 ", "count = -0.0 ", "agents.count"),
    ("rate_hz = 1000.0", "rate_hz = 1e12", "controller.rate_hz"),
    ("rate_hz = 1000.0", "rate_hz = -0.0", "controller.rate_hz"),
    (
        "rate_hz = 1000.0",
        "rate_hz = \"nan\"",
        "controller.rate_hz",
    ),
    ("log_hz = 100.0", "log_hz = 1e-300", "log_hz"),
    ("log_hz = 100.0", "log_hz = -inf", "log_hz"),
    ("seed = 1\n", "seed = 1\nspeedup = 1e12\n", "speedup"),
    ("seed = 1\n", "seed = 1.5e30\n", "seed"),
    ("beta = 1.0", "beta = 1e300", "controller.beta"),
    ("weight = 1.0", "weight = 1e300", "graph.weight"),
    ("pinning = [1.0,", "pinning = [1e300,", "graph.pinning[0]"),
    ("gain = 1e7", "gain = 1e300", "controller.x.gain"),
    (
        "poles = [-15.0]",
        "poles = [-1e300]",
        "controller.x.poles[0]",
    ),
    (
        "reference = [4.0,",
        "reference = [1e30,",
        "phases[0].reference[0]",
    ),
    (
        "reference = [4.0, 3.0, -2.0, 0.0, 0.0, 0.0]",
        "reference = [4.0, 3.0, -2.0, 0.0, 0.0, 0.0]\nvelocity = [1e12, 0.0, 0.0, 0.0, 0.0, 0.0]",
        "phases[0].velocity[0]",
    ),
    (
        "radius = [2.0, 1.3333333333333333,",
        "radius = [1e30, 1.3333333333333333,",
        "phases[0].offsets[0]",
    ),
    (
        "final_max_error_m = 0.25",
        "final_max_error_m = 1e300",
        "checks.final_max_error_m",
    ),
    (
        "count = 6 ",
        "count = 6\nspacing_m = 1e12 ",
        "agents.spacing_m",
    ),
    (
        "[checks]",
        "[faults]\nstale_after_s = 1e18\n[checks]",
        "faults.stale_after_s",
    ),
];

#[test]
fn each_bad_number_exits_2_naming_its_field() {
    let dir = std::env::temp_dir().join(format!("offboard-bad-numbers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (k, (from, to, field)) in CASES.iter().enumerate() {
        assert!(
            PAPER.contains(from),
            "case {k}: {from:?} not in paper-linear.toml"
        );
        let file = dir.join(format!("case-{k}.toml"));
        std::fs::write(&file, PAPER.replacen(from, to, 1)).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_offboard"))
            .arg("run")
            .arg(&file)
            .arg("--out")
            .arg(dir.join("out"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(2),
            "case {k} ({to}): exit {:?}, stderr: {err}",
            out.status.code()
        );
        assert!(
            err.contains(&format!("case-{k}.toml")),
            "case {k}: the file is not named: {err}"
        );
        assert!(
            err.contains(field),
            "case {k} ({to}): field {field} not named: {err}"
        );
        assert!(!err.contains("panicked"), "case {k}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn load(src: &str) -> Result<offboard::scenario::Scenario, offboard::scenario::ScenarioError> {
    parse(src, Path::new("bounds.toml"))
}

#[test]
fn bounds_hold_just_inside_and_fail_just_outside() {
    let at = |from: &str, v: f64| {
        PAPER.replacen(
            from,
            &format!("{} = {v:?}", from.split(" = ").next().unwrap()),
            1,
        )
    };
    // duration_s: a day is allowed (at log_hz = 10: 6 agents x 864,000 samples < 1e7), a day and a bit not.
    let day = at("log_hz = 100.0", 10.0).replacen(
        "duration_s = 20.0",
        &format!("duration_s = {:?}", bounds::MAX_DURATION_S),
        1,
    );
    assert!(load(&day).is_ok());
    let over = day.replacen(
        &format!("duration_s = {:?}", bounds::MAX_DURATION_S),
        &format!("duration_s = {:?}", bounds::MAX_DURATION_S * (1.0 + 1e-9)),
        1,
    );
    assert_eq!(load(&over).unwrap_err().field(), "duration_s");
    // The logged-values budget: 6 agents x 20 s x log_hz.
    let limit = bounds::MAX_AGENT_SAMPLES / (6.0 * 20.0);
    let fits = at("log_hz = 100.0", limit.min(bounds::MAX_RATE_HZ));
    assert!(load(&fits).is_ok(), "{:?}", load(&fits).err());
    let many = PAPER
        .replacen("duration_s = 20.0", "duration_s = 2000.0", 1)
        .replacen("log_hz = 100.0", "log_hz = 1000.0", 1);
    assert_eq!(
        load(&many).unwrap_err().field(),
        "log_hz",
        "6 x 2000 s x 1000 Hz = 1.2e7 > 1e7"
    );
    // Rates.
    assert!(load(&at("rate_hz = 1000.0", bounds::MAX_RATE_HZ)).is_ok());
    assert_eq!(
        load(&at("rate_hz = 1000.0", bounds::MAX_RATE_HZ * (1.0 + 1e-12)))
            .unwrap_err()
            .field(),
        "controller.rate_hz"
    );
    assert!(load(&at("log_hz = 100.0", bounds::MIN_RATE_HZ)).is_ok());
    assert_eq!(
        load(&at("log_hz = 100.0", bounds::MIN_RATE_HZ * (1.0 - 1e-12)))
            .unwrap_err()
            .field(),
        "log_hz"
    );
    // Positions.
    let r = |x: f64| PAPER.replacen("reference = [4.0,", &format!("reference = [{x:?},"), 1);
    assert!(load(&r(bounds::MAX_POSITION_M)).is_ok());
    assert_eq!(
        load(&r(-bounds::MAX_POSITION_M * (1.0 + 1e-12)))
            .unwrap_err()
            .field(),
        "phases[0].reference[0]"
    );
    // A moving reference within the speed bound that would leave the position bounds before its
    // phase ends: phase 2 runs from 10 s to 200 s, from x = -1 m.
    let v = |vx: f64| {
        PAPER.replacen("duration_s = 20.0", "duration_s = 200.0", 1).replacen(
            "reference = [-1.0, 5.0, -3.2, 0.0, 0.0, 0.0]",
            &format!("reference = [-1.0, 5.0, -3.2, 0.0, 0.0, 0.0]\nvelocity = [{vx:?}, 0.0, 0.0, 0.0, 0.0, 0.0]"),
            1,
        )
    };
    assert!(load(&v(500.0)).is_ok(), "{:?}", load(&v(500.0)).err());
    assert_eq!(
        load(&v(600.0)).unwrap_err().field(),
        "phases[1].velocity",
        "-1 + 600 x 190 m > 1e5 m"
    );
    assert_eq!(
        load(&v(bounds::MAX_SPEED_MPS * (1.0 + 1e-12)))
            .unwrap_err()
            .field(),
        "phases[1].velocity[0]"
    );
}

/// A path of `n` agents pinned at agent 1, no offsets.
fn fleet_of(n: usize) -> offboard::scenario::Scenario {
    let mut src = PAPER.to_string();
    let start = src.find("[agents]").unwrap();
    let end = src[start..].find("[plant]").unwrap() + start;
    let pins: Vec<&str> = (0..n).map(|i| if i == 0 { "1.0" } else { "0.0" }).collect();
    src.replace_range(
        start..end,
        &format!(
            "[agents]\ncount = {n}\n[graph]\nkind = \"path\"\npinning = [{}]\n\n",
            pins.join(", ")
        ),
    );
    let cut = src.find("[[phases]]").unwrap();
    src.truncate(cut);
    src.push_str("[[phases]]\nstart_s = 0.0\nreference = [1.0, 0.0, -2.0, 0.0, 0.0, 0.0]\n");
    load(&src).unwrap()
}

#[test]
fn per_agent_deployment_refuses_agents_whose_sysids_would_repeat() {
    use offboard::runner::agent::{agent_index, MAX_PER_AGENT};
    assert_eq!(
        agent_index(&fleet_of(MAX_PER_AGENT), MAX_PER_AGENT as i64),
        Ok(MAX_PER_AGENT - 1)
    );
    let e = agent_index(&fleet_of(MAX_PER_AGENT + 1), 1).unwrap_err();
    assert!(
        e.contains("255 agents") && e.contains("sysid") && e.contains("central runner"),
        "{e}"
    );
}
