//! The corrected law (19) has a small non-zero steady-state error, and the simulation converges
//! to the closed form of NI_THEORY §4: E_ss = (I + beta Sigma_c(0) Sigma(0) K)^-1 (1 r + h)
//! per channel (no integrator in the loop).

use nalgebra::{DMatrix, DVector};
use offboard::report::steady_state_errors;
use offboard::runner::run;
use offboard::scenario::{parse, Scenario};
use std::path::Path;

const PAPER: &str = include_str!("../../scenarios/paper-linear.toml");

/// The paper scenario with phases of 40 s (position modes decay at >= 0.44 /s, so after 40 s
/// the transient is about 1e-8 m, far below E_ss = 1e-5 .. 2e-4 m).
fn long_paper() -> Scenario {
    let src = PAPER
        .replace("duration_s = 20.0", "duration_s = 80.0")
        .replace("start_s = 10.0", "start_s = 40.0")
        .replace("log_hz = 100.0", "log_hz = 20.0");
    parse(&src, Path::new("long-paper.toml")).unwrap()
}

/// E_ss for channel c of phase k, computed here from the DC gains (independently of the
/// library's report code).
fn e_ss(scn: &Scenario, k: usize, c: usize) -> DVector<f64> {
    let n = scn.agents();
    let g0 = scn.plant.model.as_ref().unwrap()[c].dc_gain();
    let n0 = scn.controller.channels[c].dc_gain();
    let m = DMatrix::<f64>::identity(n, n) + &scn.k_matrix * (scn.controller.beta * n0 * g0);
    let p = &scn.phases[k];
    let rhs = DVector::from_fn(n, |i, _| p.reference[c] + p.offsets[i][c]);
    m.lu().solve(&rhs).unwrap()
}

#[test]
fn x_channel_closed_form_matches_ni_theory_numbers() {
    // NI_THEORY §4: r = 4, h = 0 on the path graph: y_ss = 3.99996 ... 3.99984.
    let src = PAPER.replace(
        "radius = [2.0, 1.3333333333333333, 2.0, 1.0, 2.0, 1.3333333333333333]",
        "radius = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
    );
    let scn = parse(&src, Path::new("zero-offsets.toml")).unwrap();
    let e = e_ss(&scn, 0, 0);
    let y: Vec<f64> = e.iter().map(|e| 4.0 - e).collect();
    let (lo, hi) = y
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
    assert!(
        (hi - 3.99996).abs() < 5e-6 && (lo - 3.99984).abs() < 5e-6,
        "y_ss = {y:?}"
    );
}

#[test]
#[allow(
    clippy::needless_range_loop,
    reason = "agent and channel indices mirror the formula"
)]
fn simulation_converges_to_the_closed_form() {
    let scn = long_paper();
    let trace = run(&scn, &Default::default(), &mut |_, _| {}).unwrap();
    for k in 0..2 {
        let last = trace.samples.iter().rfind(|s| s.phase == k).unwrap();
        let lib = steady_state_errors(&scn, k).unwrap();
        for c in 0..3 {
            let want = e_ss(&scn, k, c);
            for i in 0..scn.agents() {
                let p = &scn.phases[k];
                let got = p.reference[c] + p.offsets[i][c] - last.y[i][c];
                assert!(want[i].abs() > 1e-6, "E_ss is non-zero: {}", want[i]);
                assert!(
                    (got - want[i]).abs() < 1e-3 * want[i].abs() + 1e-7,
                    "phase {} agent {} ch {c}: simulated {got:e}, closed form {:e}",
                    k + 1,
                    i + 1,
                    want[i]
                );
                assert!((lib[i][c] - want[i]).abs() < 1e-12 + 1e-9 * want[i].abs());
            }
        }
    }
}
