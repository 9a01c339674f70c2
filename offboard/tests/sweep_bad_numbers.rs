//! Every number `offboard sweep` takes has a bound (offboard::scenario::bounds, docs/hardening.md,
//! docs/sweep.md): a flag or a `--param` value just outside it makes the sweep exit 2 with a
//! message naming the flag or parameter and the value, never a panic and never a grid built
//! before its size is known; just inside it the sweep goes ahead (`--emit-commands`, which
//! validates every point as a scenario and prints its command line without flying it).

use std::process::Command;

const LINEAR: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../scenarios/paper-linear.toml"
);
const SITL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/wind-sitl.toml");

/// `offboard sweep SCENARIO ARGS... --emit-commands`: exit code, stdout line count, stderr.
fn sweep(scenario: &str, args: &[&str]) -> (Option<i32>, usize, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_offboard"));
    cmd.arg("sweep").arg(scenario).args(args);
    // --run-one flies instead of printing; its case is refused before anything flies.
    if !args.contains(&"--run-one") {
        cmd.arg("--emit-commands");
    }
    let out = cmd.output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).lines().count(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn list(n: usize) -> String {
    let v: Vec<String> = (0..n)
        .map(|k| format!("{}", 1.0 + k as f64 * 1e-4))
        .collect();
    format!("beta={}", v.join(","))
}

/// (scenario, arguments, what the error must name). Each is just outside a bound.
fn outside() -> Vec<(&'static str, Vec<String>, Vec<&'static str>)> {
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    vec![
        (
            LINEAR,
            s(&["--param", "beta=1", "--jobs", "0"]),
            vec!["--jobs", "0"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--jobs", "65"]),
            vec!["--jobs", "65"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--jobs", "1e9"]),
            vec!["--jobs", "1e9"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--jobs", "nan"]),
            vec!["--jobs", "nan"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--repeats", "0"]),
            vec!["--repeats", "0"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--repeats", "1001"]),
            vec!["--repeats", "1001"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--repeats", "18446744073709551616"]),
            vec!["--repeats", "18446744073709551616"],
        ),
        (
            LINEAR,
            s(&["--bisect", "beta", "--bisect-tol", "1e-10"]),
            vec!["--bisect-tol", "0.0000000001"],
        ),
        (
            LINEAR,
            s(&["--bisect", "beta", "--bisect-tol", "1.5"]),
            vec!["--bisect-tol", "1.5"],
        ),
        (
            LINEAR,
            s(&["--bisect", "beta", "--bisect-tol", "NaN"]),
            vec!["--bisect-tol", "NaN"],
        ),
        (
            LINEAR,
            s(&["--bisect", "beta", "--bisect-tol=-0.0"]),
            vec!["--bisect-tol", "-0"],
        ),
        (
            LINEAR,
            s(&["--bisect", "beta", "--bisect-tol", "inf"]),
            vec!["--bisect-tol", "inf"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--hold-s", "86401"]),
            vec!["--hold-s", "86401"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--hold-s", "1e18"]),
            vec!["--hold-s", "1000000000000000000"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--hold-s=-1"]),
            vec!["--hold-s", "-1"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--hold-s", "nan"]),
            vec!["--hold-s", "NaN"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--probe-rad", "1.01"]),
            vec!["--probe-rad", "1.01"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--probe-rad=-inf"]),
            vec!["--probe-rad", "-inf"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--growth-tol", "100.5"]),
            vec!["--growth-tol", "100.5"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--growth-tol", "0"]),
            vec!["--growth-tol", "0"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--speedup", "1001"]),
            vec!["--speedup", "1001"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--port-base", "1023"]),
            vec!["--port-base", "1023"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--port-base", "0"]),
            vec!["--port-base", "0"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--port-base", "65536"]),
            vec!["--port-base", "65536"],
        ),
        // paper-linear has 6 agents: a block of 20 ports.
        (
            LINEAR,
            s(&["--param", "beta=1", "--port-base", "65516"]),
            vec!["--port-base", "65516"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1", "--jobs", "3", "--port-base", "65476"]),
            vec!["--port-base", "65476"],
        ),
        (
            LINEAR,
            s(&[
                "--param",
                "beta=1",
                "--run-one",
                "--out",
                "/nonexistent/never",
                "--index",
                "10000",
            ]),
            vec!["--index", "10000"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=0.5:4:1000000000"]),
            vec!["beta", "1000000000"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=0.5:4:1e9"]),
            vec!["beta", "1e9"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=0.5:4:10001"]),
            vec!["beta", "10001"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=nan:4:3"]),
            vec!["beta", "nan:4:3"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=0.5:inf:3"]),
            vec!["beta", "0.5:inf:3"],
        ),
        (LINEAR, s(&["--param", "beta=0"]), vec!["beta", "value 0"]),
        (
            LINEAR,
            s(&["--param", "beta=-0.0"]),
            vec!["beta", "value -0"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1000001"]),
            vec!["beta", "value 1000001"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=NaN"]),
            vec!["beta", "value NaN"],
        ),
        (
            LINEAR,
            s(&["--param", "gain=1e7"]),
            vec!["gain", "value 10000000"],
        ),
        (
            LINEAR,
            s(&["--param", "gain_yaw=inf"]),
            vec!["gain_yaw", "value inf"],
        ),
        (
            LINEAR,
            vec!["--param".into(), list(10_001)],
            vec!["beta", "10001 values"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1:2:100", "--param", "gain=1:2:101"]),
            vec!["100 beta x 101 gain", "10000"],
        ),
        (
            LINEAR,
            s(&["--param", "beta=1:2:11", "--repeats", "1000"]),
            vec!["11 beta", "--repeats 1000"],
        ),
        (
            LINEAR,
            s(&[
                "--param",
                "beta=1:2:10000",
                "--param",
                "gain=1:2:10000",
                "--param",
                "gain_x=1:2:10000",
                "--param",
                "gain_y=1:2:10000",
                "--param",
                "gain_z=1:2:10000",
            ]),
            vec!["10000 gain_z", "--repeats 1"],
        ),
        // Two phases: 40 rounds x 2 x 64 jobs x 2 repeats = 10240 bisection runs.
        (
            LINEAR,
            s(&["--bisect", "beta", "--jobs", "64", "--repeats", "2"]),
            vec!["bisection up to 10240", "--repeats 2"],
        ),
        // Every emitted SITL command has its own port block: 3000 blocks do not fit above 20000.
        (
            SITL,
            s(&["--param", "latency=0:100:3000"]),
            vec!["--port-base 20000", "run slot 2999"],
        ),
        (
            SITL,
            s(&["--param", "latency=60001"]),
            vec!["latency", "value 60001"],
        ),
        (
            SITL,
            s(&["--param", "jitter=inf"]),
            vec!["jitter", "value inf"],
        ),
        (
            SITL,
            s(&["--param", "loss=100.1"]),
            vec!["loss", "value 100.1"],
        ),
        (
            SITL,
            s(&["--param", "wind_e=100.5"]),
            vec!["wind_e", "value 100.5"],
        ),
        (
            SITL,
            s(&["--param", "wind_d=-1e300"]),
            vec!["wind_d", "value -1"],
        ),
    ]
}

#[test]
fn each_number_outside_its_bound_exits_2_naming_flag_and_value() {
    for (k, (scn, args, needles)) in outside().iter().enumerate() {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, lines, err) = sweep(scn, &args);
        let shown: String = args.join(" ").chars().take(120).collect();
        assert_eq!(
            code,
            Some(2),
            "case {k} ({shown}): exit {code:?}, stderr: {err}"
        );
        assert_eq!(
            lines, 0,
            "case {k} ({shown}): printed commands before refusing"
        );
        for n in needles {
            assert!(
                err.contains(n),
                "case {k} ({shown}): {n:?} not named: {err}"
            );
        }
        assert!(!err.contains("panicked"), "case {k}: {err}");
    }
}

/// Emitted commands each get their own port block (3 x agents ports, rounded up to 10): with 6
/// agents at --port-base 20000, 2276 blocks of 20 fit below 65536, so a grid of 10000 runs passes the
/// run-count bound and is then refused by the port range instead, with nothing printed.
const PORT_LIMITED: usize = usize::MAX;

/// (scenario, arguments, commands printed). Each is at a bound, or just inside it.
#[test]
fn each_number_at_its_bound_is_accepted() {
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<String>>();
    let cases: Vec<(&str, Vec<String>, usize)> = vec![
        (LINEAR, s(&["--param", "beta=1", "--jobs", "64"]), 1),
        (LINEAR, s(&["--param", "beta=1", "--repeats", "1000"]), 1000),
        (LINEAR, s(&["--bisect", "beta", "--bisect-tol", "1e-9"]), 6),
        (LINEAR, s(&["--bisect", "beta", "--bisect-tol", "1"]), 6),
        (LINEAR, s(&["--param", "beta=1", "--hold-s", "86400"]), 1),
        (LINEAR, s(&["--param", "beta=1", "--hold-s", "0"]), 1),
        (LINEAR, s(&["--param", "beta=1", "--probe-rad=-1"]), 1),
        (LINEAR, s(&["--param", "beta=1", "--growth-tol", "100"]), 1),
        (LINEAR, s(&["--param", "beta=1", "--speedup", "1000"]), 1),
        (LINEAR, s(&["--param", "beta=1", "--port-base", "1024"]), 1),
        (LINEAR, s(&["--param", "beta=1", "--port-base", "65515"]), 1),
        (
            LINEAR,
            s(&["--param", "beta=1", "--jobs", "3", "--port-base", "65475"]),
            1,
        ),
        (LINEAR, s(&["--param", "beta=0.5:4:2276"]), 2276),
        (LINEAR, s(&["--param", "beta=0.5:4:2277"]), PORT_LIMITED),
        (LINEAR, s(&["--param", "beta=0.5:4:10000"]), PORT_LIMITED),
        (LINEAR, vec!["--param".into(), list(10_000)], PORT_LIMITED),
        (LINEAR, s(&["--param", "beta=1000000"]), 1),
        (
            LINEAR,
            s(&["--param", "beta=1:2:100", "--param", "gain=1:2:100"]),
            PORT_LIMITED,
        ),
        (
            LINEAR,
            s(&["--param", "beta=1:2:10", "--repeats", "1000"]),
            PORT_LIMITED,
        ),
        // 40 rounds x 2 phases x 62 jobs x 2 repeats + 6 x 2 = 9932 runs.
        (
            LINEAR,
            s(&["--bisect", "beta", "--jobs", "62", "--repeats", "2"]),
            12,
        ),
        (SITL, s(&["--param", "latency=60000"]), 1),
        (SITL, s(&["--param", "loss=100"]), 1),
        (SITL, s(&["--param", "wind_e=-100"]), 1),
    ];
    for (k, (scn, args, want)) in cases.iter().enumerate() {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, lines, err) = sweep(scn, &args);
        let shown: String = args.join(" ").chars().take(120).collect();
        if *want == PORT_LIMITED {
            assert_eq!(
                code,
                Some(2),
                "case {k} ({shown}): exit {code:?}, stderr: {err}"
            );
            assert!(
                err.contains("--port-base 20000") && err.contains("would need ports above 65535"),
                "case {k} ({shown}): {err}"
            );
            assert!(
                !err.contains("runs"),
                "case {k} ({shown}): refused by the run-count bound: {err}"
            );
            assert_eq!(
                lines, 0,
                "case {k} ({shown}): printed commands before refusing"
            );
            continue;
        }
        assert_eq!(
            code,
            Some(0),
            "case {k} ({shown}): exit {code:?}, stderr: {err}"
        );
        assert_eq!(lines, *want, "case {k} ({shown}): commands printed");
    }
}
