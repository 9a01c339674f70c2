//! Each agent's controller uses only its own and its neighbours' outputs, and its bracket is the
//! corrected (19) (erratum NI_THEORY §5.5): sum_j w_ij((y_j - h_j) - (y_i - h_i))
//! + w_0i (r + h_i - y_i) = -(K (y - h))_i + w_0i r, i.e. negative feedback with K = L + P_G.
//!
//! On the yaw channel each difference is wrapped to (-pi, pi] first.

use offboard::scenario::parse;
use std::path::Path;

const PAPER: &str = include_str!("../../scenarios/paper-linear.toml");

fn weighted() -> offboard::scenario::Scenario {
    let src = PAPER.replace(
        "kind = \"path\"\nweight = 1.0\npinning = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
        "edges = [[1, 2, 0.5], [2, 3, 2.0], [3, 4, 1.0], [4, 5, 1.5], [5, 6, 1.0], [6, 1, 0.25], [2, 5, 3.0]]\npinning = [1.0, 0.0, 0.5, 0.0, 0.0, 0.0]",
    );
    parse(&src, Path::new("weighted.toml")).unwrap()
}

/// Deterministic "random" numbers (no RNG dependency).
fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 10.0 - 5.0
}

#[test]
fn bracket_equals_minus_k_times_y_minus_h_plus_pinned_reference() {
    let scn = weighted();
    let mut seed = 7;
    let n = scn.agents();
    let y: Vec<[f64; 6]> = (0..n)
        .map(|_| std::array::from_fn(|_| lcg(&mut seed)))
        .collect();
    let h: Vec<[f64; 6]> = (0..n)
        .map(|_| std::array::from_fn(|_| lcg(&mut seed)))
        .collect();
    let r: [f64; 6] = std::array::from_fn(|_| lcg(&mut seed));
    let k = &scn.k_matrix;
    let pin = scn.graph.pinning();
    for agent in scn.discrete_controller.agents() {
        let i = agent.index();
        for c in 0..5 {
            let want: f64 =
                -(0..n).map(|j| k[(i, j)] * (y[j][c] - h[j][c])).sum::<f64>() + pin[i] * r[c];
            let got = agent.error(c, &y, &h, &r);
            assert!(
                (got - want).abs() < 1e-12,
                "agent {} ch {c}: {got} vs {want}",
                i + 1
            );
        }
        // Yaw: the same sum with every difference wrapped to (-pi, pi] (w_ij = -K_ij, j != i).
        let wrap = |a: f64| {
            let w =
                (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            if w <= -std::f64::consts::PI {
                std::f64::consts::PI
            } else {
                w
            }
        };
        let own = y[i][5] - h[i][5];
        let want: f64 = (0..n)
            .filter(|&j| j != i)
            .map(|j| -k[(i, j)] * wrap((y[j][5] - h[j][5]) - own))
            .sum::<f64>()
            + pin[i] * wrap(r[5] + h[i][5] - y[i][5]);
        let got = agent.error(5, &y, &h, &r);
        assert!(
            (got - want).abs() < 1e-12,
            "agent {} yaw: {got} vs {want}",
            i + 1
        );
    }
}

#[test]
fn a_non_neighbour_output_does_not_change_the_setpoint() {
    let scn = weighted();
    let n = scn.agents();
    let h = vec![[0.0; 6]; n];
    let r = [1.0, 2.0, -3.0, 0.0, 0.0, 0.0];
    let y = vec![[0.5, -0.5, 0.25, 0.01, 0.02, 0.03]; n];
    for i in 0..n {
        let neighbours: Vec<usize> = scn.graph.neighbours(i).iter().map(|p| p.0).collect();
        for j in 0..n {
            let mut ctrl_a = scn.discrete_controller.clone();
            let mut ctrl_b = scn.discrete_controller.clone();
            let mut y2 = y.clone();
            y2[j] = [9.0, 9.0, 9.0, 1.0, 1.0, 1.0];
            let (mut ua, mut ub) = (vec![[0.0; 6]; n], vec![[0.0; 6]; n]);
            ctrl_a.step(&y, &h, &r, &mut ua);
            ctrl_b.step(&y2, &h, &r, &mut ub);
            let changed = ua[i] != ub[i];
            let expected = i == j || neighbours.contains(&j);
            assert_eq!(
                changed,
                expected,
                "agent {} reacting to agent {}",
                i + 1,
                j + 1
            );
        }
    }
}

#[test]
fn pinned_agent_alone_is_negative_feedback() {
    // One agent, pinned with w = 1, at y = 0 with r = 1: every position setpoint moves towards
    // r (n1(0), n2(0), n3(0) > 0 and the bracket is r - y, not y - r).
    let src = PAPER
        .replace("count = 6", "count = 1")
        .replace("kind = \"path\"\nweight = 1.0\npinning = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]", "kind = \"path\"\npinning = [1.0]")
        .replace("radius = [2.0, 1.3333333333333333, 2.0, 1.0, 2.0, 1.3333333333333333]", "radius = [0.0]")
        .replace("angle_rad = [0.7853981633974483, 1.5707963267948966, 2.356194490192345, 3.141592653589793, 4.71238898038469, 6.283185307179586]", "angle_rad = [0.0]")
        .replace("radius = [2.0, 2.0, 1.0, 2.0, 2.0, 1.0]", "radius = [0.0]")
        .replace("angle_rad = [1.5707963267948966, 2.6179938779914944, 3.6651914291880923, 4.71238898038469, 5.759586531581288, 6.806784082777885]", "angle_rad = [0.0]");
    let scn = parse(&src, Path::new("one.toml")).unwrap();
    let mut ctrl = scn.discrete_controller.clone();
    let mut u = vec![[0.0; 6]; 1];
    let (y, h) = (vec![[0.0; 6]], vec![[0.0; 6]]);
    for _ in 0..3 {
        ctrl.step(&y, &h, &[1.0, 1.0, 1.0, 0.0, 0.0, 0.0], &mut u);
    }
    assert!(
        u[0][0] > 0.0 && u[0][1] > 0.0 && u[0][2] > 0.0,
        "{:?}",
        u[0]
    );
}
