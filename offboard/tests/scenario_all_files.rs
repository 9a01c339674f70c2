//! Every scenario shipped in scenarios/ loads and validates, and the paper file's derived
//! values are the paper's: six agents, path graph with eig(L + P_G) of NI_THEORY §3.3, the
//! expanded controller polynomials, and the Section V offsets.

use offboard::scenario::{load, PlantKind, Simulation};
use std::path::PathBuf;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

#[test]
fn all_shipped_scenarios_validate() {
    let mut n = 0;
    for entry in std::fs::read_dir(dir()).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            load(&p).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 5, "only {n} scenario files");
}

#[test]
fn paper_linear_derived_values() {
    let s = load(&dir().join("paper-linear.toml")).unwrap();
    assert_eq!(s.agents(), 6);
    assert_eq!(
        s.plant.kind,
        PlantKind::Linear {
            simulation: Simulation::Exact
        }
    );
    let ev = s.graph.k_eigenvalues();
    for (a, b) in ev.iter().zip([0.058, 0.503, 1.291, 2.241, 3.136, 3.771]) {
        assert!((a - b).abs() < 1e-3, "{ev:?}");
    }
    let c = &s.controller.channels;
    assert_eq!(c[0].den, vec![1.0, 15.0]);
    assert_eq!(c[1].num, vec![8e7, 16e7]);
    assert_eq!(c[2].den, vec![1.0, 80.0]);
    assert_eq!(c[3].den, vec![1.0, 95.0, 450.0]);
    assert_eq!(c[4].den, vec![1.0, 25.0, 100.0]);
    assert_eq!(c[5].den, vec![1.0, 35.0, 150.0]);
    // Sigma_c(0) = diag(6.67e5, 1.6e6, 2e6, 0.267, 1.2, 0.8) (NI_THEORY §6).
    let dc: Vec<f64> = c.iter().map(|g| g.dc_gain()).collect();
    for (a, b) in dc
        .iter()
        .zip([1e7 / 15.0, 1.6e6, 2e6, 120.0 / 450.0, 1.2, 0.8])
    {
        assert!((a / b - 1.0).abs() < 1e-12, "{dc:?}");
    }
    // Phase 2, agent 3: radius delta/2 = 1 at angle 7 pi / 6; z offset 0; paper z = 3.2 up.
    let h = s.phases[1].offsets[2];
    let a = 7.0 * std::f64::consts::PI / 6.0;
    assert!((h[0] - a.cos()).abs() < 1e-12 && (h[1] - a.sin()).abs() < 1e-12 && h[2] == 0.0);
    assert_eq!(s.phases[1].reference, [-1.0, 5.0, -3.2, 0.0, 0.0, 0.0]);
    assert_eq!(
        (s.phases[0].end_s, s.phases[1].start_s, s.phases[1].end_s),
        (10.0, 10.0, 20.0)
    );
}
