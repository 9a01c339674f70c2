//! CI smoke for the `wire` fuzz target (no nightly): the same body as fuzz/fuzz_targets/wire.rs
//! over 20,000 deterministic generated datagrams (valid, mutated with fixed CRC, bad CRC,
//! truncated, oversized, wrong versions, garbage). Set TILTSWARM_FUZZ_CORPUS=DIR to also write the
//! first 300 inputs there as a cargo-fuzz seed corpus.

#[path = "../../fuzz/bodies/gen.rs"]
mod gen;
#[path = "../../fuzz/bodies/wire.rs"]
mod wire;

#[test]
fn wire_body_over_generated_corpus() {
    let mut r = gen::Rng::new(7);
    let mut enc = proto::wire::Encoder::new(245, 190);
    let corpus = std::env::var_os("TILTSWARM_FUZZ_CORPUS").map(std::path::PathBuf::from);
    let mut frames_seen = 0usize;
    for i in 0..20_000 {
        let d = gen::datagram(&mut r, &mut enc);
        if let (Some(dir), true) = (&corpus, i < 300) {
            std::fs::create_dir_all(dir).unwrap();
            std::fs::write(dir.join(format!("gen-{i:05}")), &d).unwrap();
        }
        let mut frames = Vec::new();
        proto::wire::parse_datagram(&d, &mut frames, &mut proto::wire::RxStats::default());
        frames_seen += frames.len();
        wire::run(&d);
    }
    // The generator is not all garbage: a good share of the inputs carry frames to translate.
    assert!(frames_seen > 5_000, "{frames_seen}");
}
