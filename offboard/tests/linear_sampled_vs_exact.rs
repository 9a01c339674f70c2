//! The two linear simulations agree on the paper scenario: the continuous closed loop
//! propagated by the matrix exponential ("exact") and the discrete controller at rate_hz
//! driving the ZOH-discretised plant ("sampled", exact for held setpoints). The gap is the
//! sampling effect of the controller, O(dt); it shrinks when the rate goes up.

use offboard::runner::{run, Trace};
use offboard::scenario::{parse, Scenario};
use std::path::Path;

const PAPER: &str = include_str!("../../scenarios/paper-linear.toml");

fn scenario(simulation: &str, rate_hz: f64, disc: &str) -> Scenario {
    let src = PAPER
        .replace(
            "simulation = \"exact\"",
            &format!("simulation = \"{simulation}\""),
        )
        .replace("rate_hz = 1000.0", &format!("rate_hz = {rate_hz:?}"))
        .replace(
            "discretisation = \"zoh\"",
            &format!("discretisation = \"{disc}\""),
        );
    parse(&src, Path::new("paper-variant.toml")).unwrap()
}

/// Largest position gap over samples at the same (t, phase).
fn max_gap(a: &Trace, b: &Trace) -> f64 {
    let mut worst: f64 = 0.0;
    let mut matched = 0;
    for s in &a.samples {
        if let Some(o) = b
            .samples
            .iter()
            .find(|o| (o.t - s.t).abs() < 1e-9 && o.phase == s.phase)
        {
            matched += 1;
            for (p, q) in s.y.iter().zip(&o.y) {
                for c in 0..3 {
                    worst = worst.max((p[c] - q[c]).abs());
                }
            }
        }
    }
    assert!(matched > 1500, "only {matched} common samples");
    worst
}

#[test]
fn sampled_zoh_controller_agrees_with_exact_and_converges_with_rate() {
    let exact = run(
        &scenario("exact", 1000.0, "zoh"),
        &Default::default(),
        &mut |_, _| {},
    )
    .unwrap();
    let s1k = run(
        &scenario("sampled", 1000.0, "zoh"),
        &Default::default(),
        &mut |_, _| {},
    )
    .unwrap();
    let s2k = run(
        &scenario("sampled", 2000.0, "zoh"),
        &Default::default(),
        &mut |_, _| {},
    )
    .unwrap();
    let (g1, g2) = (max_gap(&exact, &s1k), max_gap(&exact, &s2k));
    println!("max |exact - sampled| position gap: 1 kHz {g1:.3e} m, 2 kHz {g2:.3e} m");
    // Trajectories span ~5 m; the held controller output is a ~half-sample delay in loops of
    // ~100 rad/s bandwidth, about 2 % of the transient at 1 kHz.
    assert!(g1 < 0.1, "1 kHz gap {g1}");
    // First order in dt: doubling the rate roughly halves the gap.
    assert!(g2 < 0.7 * g1 && g2 > 0.3 * g1, "gap 1 kHz {g1}, 2 kHz {g2}");
}

#[test]
fn tustin_controller_also_agrees() {
    let exact = run(
        &scenario("exact", 1000.0, "zoh"),
        &Default::default(),
        &mut |_, _| {},
    )
    .unwrap();
    let tus = run(
        &scenario("sampled", 1000.0, "tustin"),
        &Default::default(),
        &mut |_, _| {},
    )
    .unwrap();
    let g = max_gap(&exact, &tus);
    println!("max |exact - sampled(tustin)| position gap at 1 kHz: {g:.3e} m");
    assert!(g < 0.05, "gap {g}");
}
