//! `offboard analyze` works on every scenario shipped in scenarios/: each has an analysis model,
//! a finite beta* and a stable verdict at its own beta; the case study is analysed with the model
//! identified from the SITL vehicle (scenarios/models/sitl-identified.toml).

use offboard::analysis::{self, AnalysisInput};
use offboard::scenario::load;
use std::path::PathBuf;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

fn report(name: &str) -> analysis::AnalysisReport {
    let s = load(&dir().join(name)).unwrap_or_else(|e| panic!("{e}"));
    let model = s
        .plant
        .model
        .as_ref()
        .unwrap_or_else(|| panic!("{name}: no analysis model"));
    let input = AnalysisInput::new(
        model.to_vec(),
        s.controller.channels.to_vec(),
        s.k_matrix.clone(),
        s.controller.beta,
    );
    analysis::analyze(&input).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn every_shipped_scenario_analyses_stable_at_its_beta() {
    let mut n = 0;
    for entry in std::fs::read_dir(dir()).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            let name = p.file_name().unwrap().to_str().unwrap().to_string();
            let rep = report(&name);
            let beta_star = rep.beta_star.unwrap_or(f64::INFINITY);
            assert!(beta_star > 1.0, "{name}: beta* = {beta_star}");
            assert!(rep.stable_at_beta, "{name}: unstable at its beta");
            n += 1;
        }
    }
    assert!(n >= 5, "only {n} scenario files");
}

#[test]
fn case_study_beta_star_comes_from_the_identified_model() {
    let beta_star = report("paper-case-study.toml")
        .beta_star
        .expect("finite beta*");
    // The identified x channel (second order, poles about -2.8 and -4.3) crosses the negative
    // real axis; the first-order guess lambda/(s + lambda) never would, so this value is the
    // identified model's (scenario file comment: 2.39).
    assert!((beta_star - 2.39).abs() < 0.01, "beta* = {beta_star}");
}
