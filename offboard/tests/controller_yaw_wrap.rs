//! Yaw through +-pi: a plant that reports yaw in (-pi, pi], as every vehicle does, flies a
//! formation whose yaw targets straddle +pi (3.0, 3.1, 3.2 rad) exactly like the same plant
//! reporting its unwrapped yaw (the linear model): every sample equal modulo 2 pi, no 2 pi
//! transient, and it converges to the closed-form steady state (zero error with feed-forward and
//! a unit-DC yaw plant; `report::steady_state_errors`).

use offboard::linear::LinearPlant;
use offboard::report;
use offboard::runner::{run_with_plant, Plant, PlantError, Trace, CHANNELS};
use offboard::scenario::parse;
use std::f64::consts::PI;
use std::path::Path;

const PAPER: &str = include_str!("../../scenarios/paper-linear.toml");

fn wrap(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI {
        PI
    } else {
        w
    }
}

/// paper-linear.toml's x..pitch on a 3-agent path, sampled, with a fast unit-DC yaw plant
/// 4 / (s + 4) and yaw controller 40 / (s + 20), feed-forward on, yaw target 3.1 + h_i.
fn scenario() -> offboard::scenario::Scenario {
    let mut src = PAPER
        .replace("simulation = \"exact\"", "simulation = \"sampled\"")
        .replace("duration_s = 20.0", "duration_s = 6.0")
        .replace("feedforward = false", "feedforward = true")
        .replace(
            "num = [0.142e-13, 0.149e-3]\nden = [1.0, 0.00319, 0.133e-3]",
            "num = [4.0]\nden = [1.0, 4.0]",
        );
    let yaw_ctrl = src.find("[controller.yaw]").unwrap();
    let after = src[yaw_ctrl..].find("[[phases]]").unwrap() + yaw_ctrl;
    src.replace_range(
        yaw_ctrl..after,
        "[controller.yaw]\ngain = 40.0\npoles = [-20.0]\n\n",
    );
    assert!(src.contains("num = [4.0]"), "yaw plant not replaced");
    let start = src.find("[agents]").unwrap();
    let end = src[start..].find("[plant]").unwrap() + start;
    src.replace_range(
        start..end,
        "[agents]\ncount = 3\n[graph]\nkind = \"path\"\npinning = [1.0, 0.0, 0.0]\n\n",
    );
    let cut = src.find("[[phases]]").unwrap();
    src.truncate(cut);
    src.push_str(
        "[[phases]]\nstart_s = 0.0\nreference = [0.0, 0.0, 0.0, 0.0, 0.0, 3.1]\n\
         offsets = [[0.0, 0.0, 0.0, 0.0, 0.0, -0.1], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.1]]\n",
    );
    parse(&src, Path::new("yaw-wrap.toml")).unwrap()
}

/// The linear plant; with `wrapped` its yaw output is reported in (-pi, pi].
struct Reported {
    inner: LinearPlant,
    wrapped: bool,
}

impl Plant for Reported {
    fn agents(&self) -> usize {
        self.inner.agents()
    }
    fn observe(&mut self, t: f64, y: &mut [[f64; CHANNELS]]) -> Result<(), PlantError> {
        self.inner.observe(t, y)?;
        if self.wrapped {
            for yi in y.iter_mut() {
                yi[5] = wrap(yi[5]);
            }
        }
        Ok(())
    }
    fn apply(&mut self, t: f64, u: &[[f64; CHANNELS]]) -> Result<(), PlantError> {
        self.inner.apply(t, u)
    }
}

fn fly(scn: &offboard::scenario::Scenario, wrapped: bool) -> Trace {
    let m = scn.plant.model.as_ref().unwrap();
    let inner = LinearPlant::new(m, &scn.spawn, 1.0 / scn.controller.rate_hz).unwrap();
    let mut p = Reported { inner, wrapped };
    run_with_plant(scn, &mut p, "sampled", 0.0, &mut |_, _| {})
}

#[test]
fn yaw_targets_across_pi_converge_without_a_full_turn() {
    let scn = scenario();
    let plain = fly(&scn, false);
    let wrapped = fly(&scn, true);
    assert_eq!(plain.samples.len(), wrapped.samples.len());
    // Agent 3's unwrapped yaw passes +pi on its way to 3.2 rad (the case being tested).
    let last = plain.samples.last().unwrap();
    assert!(last.y[2][5] > PI + 0.03, "{}", last.y[2][5]);
    let mut worst = 0.0f64;
    for (a, b) in plain.samples.iter().zip(&wrapped.samples) {
        for i in 0..3 {
            worst = worst
                .max(wrap(a.y[i][5] - b.y[i][5]).abs())
                .max(wrap(a.u[i][5] - b.u[i][5]).abs());
        }
    }
    assert!(
        worst < 1e-9,
        "wrapped-yaw run departs from the unwrapped one by {worst} rad"
    );
    // Converged to the closed-form steady state (zero with feed-forward and a unit-DC plant).
    let ess = report::steady_state_errors(&scn, 0).unwrap();
    let end = wrapped.samples.last().unwrap();
    for (i, ess_i) in ess.iter().enumerate() {
        let target = Trace::target(&scn, end, i)[5];
        let e = wrap(target - end.y[i][5]);
        assert!(ess_i[5].abs() < 1e-9, "{ess_i:?}");
        assert!(
            (e - ess_i[5]).abs() < 1e-3,
            "agent {}: yaw error {e} rad at the end",
            i + 1
        );
    }
}
