//! The linear paper scenario (Section V, corrected law (19), path graph) reproduces the
//! closed-loop figures of NI_THEORY §6: 2 % settling x 8.6 / 8.6 s, y 6.1 / 4.7 s,
//! z 6.1 / 6.1 s, |e(10-)| <= 3.8e-2 m per channel, beta* = 30.43, and each formation reached.

use offboard::report::{errors_at, summarise};
use offboard::runner::{run, Trace};
use offboard::scenario::load;
use std::path::PathBuf;

fn paper() -> offboard::scenario::Scenario {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper-linear.toml");
    load(&p).expect("paper-linear.toml loads")
}

fn close(got: Option<f64>, want: f64, tol: f64, what: &str) {
    let g = got.unwrap_or_else(|| panic!("{what}: not settled"));
    assert!(
        (g - want).abs() <= tol,
        "{what}: {g} s, NI_THEORY §6 says {want} s"
    );
}

#[test]
fn settling_times_and_final_errors_match_ni_theory() {
    let scn = paper();
    let trace = run(&scn, &Default::default(), &mut |_, _| {}).unwrap();
    let s = summarise(&scn, &trace, None, 0.0);
    assert!(s.checks_passed, "{:?}", s.check_failures);
    let (p1, p2) = (&s.phases[0], &s.phases[1]);
    // Resolution of the settling time is the 0.01 s log step; NI_THEORY rounds to 0.1 s.
    close(p1.settling_by_channel_s.x, 8.6, 0.06, "phase 1 x");
    close(p1.settling_by_channel_s.y, 6.1, 0.06, "phase 1 y");
    close(p1.settling_by_channel_s.z, 6.1, 0.06, "phase 1 z");
    close(p2.settling_by_channel_s.x, 8.6, 0.06, "phase 2 x");
    close(p2.settling_by_channel_s.y, 4.7, 0.06, "phase 2 y");
    close(p2.settling_by_channel_s.z, 6.1, 0.06, "phase 2 z");

    // |e(t = 10-)| per channel (the last sample of phase 1 is t = 10 with phase-1 targets).
    let end1 = trace.samples.iter().rfind(|x| x.phase == 0).unwrap();
    assert!((end1.t - 10.0).abs() < 1e-12);
    let worst = (0..6)
        .flat_map(|i| {
            let t = Trace::target(&scn, end1, i);
            (0..3).map(move |c| (t[c] - end1.y[i][c]).abs())
        })
        .fold(0.0, f64::max);
    assert!(worst <= 3.85e-2 && worst > 3.0e-2, "|e(10-)| = {worst}");

    // The formation is reached: every agent within 5 cm of r + h_i at the end of each phase.
    for k in 0..2 {
        let last = trace.samples.iter().rfind(|x| x.phase == k).unwrap();
        for (i, e) in errors_at(&scn, last).iter().enumerate() {
            assert!(*e < 0.05, "phase {} agent {}: error {e} m", k + 1, i + 1);
        }
    }
}

#[test]
fn beta_star_from_the_analysis_is_30_43() {
    let scn = paper();
    let input = offboard::analysis::AnalysisInput::new(
        scn.plant.model.clone().unwrap().to_vec(),
        scn.controller.channels.to_vec(),
        scn.k_matrix.clone(),
        1.0,
    );
    let rep = offboard::analysis::analyze(&input).unwrap();
    let b = rep.beta_star.unwrap();
    assert!((b - 30.43).abs() < 0.01, "beta* = {b}");
}
