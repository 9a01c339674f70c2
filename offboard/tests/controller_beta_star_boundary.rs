//! The closed loop of the corrected law (19) with the paper's plant and controller is stable
//! just below beta* and unstable just above it (NI_THEORY §6: beta* = 30.43 on the path graph,
//! 26.82 on the ring; the yaw channel goes first), from the eigenvalues of the network's own
//! closed-loop matrix, independently of the frequency-domain analysis.

use offboard::linear::ExactNetwork;
use offboard::lti::eigenvalues_real;
use offboard::scenario::parse;
use std::path::Path;

const PAPER: &str = include_str!("../../scenarios/paper-linear.toml");

fn max_real_part(src: &str, beta: f64) -> f64 {
    let scn = parse(src, Path::new("paper.toml")).unwrap();
    let model = scn.plant.model.clone().unwrap();
    let net = ExactNetwork::new(
        &scn.graph,
        &model,
        &scn.controller.channels,
        beta,
        false,
        &scn.spawn,
    )
    .unwrap();
    let a = net.closed_loop_matrix();
    eigenvalues_real(&a)
        .unwrap()
        .iter()
        .map(|l| l.re)
        .fold(f64::NEG_INFINITY, f64::max)
}

#[test]
fn path_graph_boundary_at_30_43() {
    assert!(max_real_part(PAPER, 1.0) < 0.0);
    assert!(max_real_part(PAPER, 0.99 * 30.43) < 0.0);
    assert!(max_real_part(PAPER, 1.01 * 30.43) > 0.0);
}

#[test]
fn ring_graph_boundary_at_26_82() {
    let ring = PAPER.replace("kind = \"path\"", "kind = \"ring\"");
    assert!(max_real_part(&ring, 0.99 * 26.82) < 0.0);
    assert!(max_real_part(&ring, 1.01 * 26.82) > 0.0);
}
