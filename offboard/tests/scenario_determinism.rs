//! Same scenario and seed give the same trajectory, bit for bit, in both linear simulations.

use offboard::runner::run;
use offboard::scenario::parse;
use std::path::Path;

const PAPER: &str = include_str!("../../scenarios/paper-linear.toml");

#[test]
fn repeated_runs_are_identical() {
    for sim in ["exact", "sampled"] {
        let src = PAPER
            .replace("simulation = \"exact\"", &format!("simulation = \"{sim}\""))
            .replace("duration_s = 20.0", "duration_s = 12.0");
        let scn = parse(&src, Path::new("det.toml")).unwrap();
        let a = run(&scn, &Default::default(), &mut |_, _| {}).unwrap();
        let b = run(&scn, &Default::default(), &mut |_, _| {}).unwrap();
        assert_eq!(a, b, "{sim} run not reproducible");
        assert!(a.samples.len() > 1000);
    }
}
