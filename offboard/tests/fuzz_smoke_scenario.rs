//! CI smoke for the `scenario` fuzz target (no nightly): the body of
//! fuzz/fuzz_targets/scenario.rs over deterministic mutations of every file in scenarios/,
//! numbers included (1e18, 1e-300, u32::MAX agents, ...: every number has a bound, and the
//! body prepares `offboard run` for each scenario that loads).
//! Set TILTSWARM_FUZZ_CORPUS=DIR to also write the first 300 as a seed corpus.

#[path = "../../fuzz/bodies/gen.rs"]
mod gen; // gen.rs allows its own dead code (each user takes a part)
#[path = "../../fuzz/bodies/scenario.rs"]
mod scenario;

/// Mutations per run (each parse validates a whole scenario; debug builds are slow).
const N: usize = 300;

#[test]
fn scenario_body_over_generated_corpus() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut bases: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    bases.sort();
    assert!(!bases.is_empty());
    let corpus = std::env::var_os("TILTSWARM_FUZZ_CORPUS").map(std::path::PathBuf::from);
    let mut r = gen::Rng::new(17);
    for i in 0..N {
        let d = gen::mutate_text(&mut r, &bases[i % bases.len()], i % 2 == 1);
        if let (Some(c), true) = (&corpus, i < 300) {
            std::fs::create_dir_all(c).unwrap();
            std::fs::write(c.join(format!("gen-{i:05}")), &d).unwrap();
        }
        scenario::run(&d);
    }
}
