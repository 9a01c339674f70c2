//! CI smoke for the `wire` and `fleet_link` fuzz targets (no nightly): the same body as fuzz/fuzz_targets/wire.rs
//! over 20,000 deterministic generated datagrams (valid, mutated with fixed CRC, bad CRC,
//! truncated, oversized, wrong versions, garbage). Set TILTSWARM_FUZZ_CORPUS=DIR to also write the
//! first 300 inputs there as a cargo-fuzz seed corpus.

#[path = "../../fuzz/bodies/fleet_link.rs"]
mod fleet_link;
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

/// The `fleet_link` body over 20,000 envelopes: valid ones (records of generated datagrams,
/// some of them MAVLink frames) and the same mutated (bytes flipped, cut, extended, header
/// fields changed).
#[test]
fn fleet_link_body_over_generated_corpus() {
    let mut r = gen::Rng::new(17);
    let mut enc = proto::wire::Encoder::new(245, 190);
    let mut delivered = 0u64;
    for _ in 0..20_000 {
        let mut p = proto::fleet_link::Packer::new(1400).unwrap();
        let mut d = Vec::new();
        for _ in 0..1 + r.below(5) {
            let mut rec = gen::datagram(&mut r, &mut enc);
            rec.truncate(p.max_payload() / 2);
            let index = r.next() as u32 % 3000;
            p.push(index, &rec, &mut |x: &[u8]| d = x.to_vec()).unwrap();
        }
        p.flush(&mut |x: &[u8]| d = x.to_vec());
        match r.below(6) {
            0 => {}
            1 => {
                let k = r.below(d.len());
                d[k] = r.byte();
            }
            2 => d.truncate(r.below(d.len())),
            3 => d.extend((0..r.below(20)).map(|_| r.byte())),
            4 => d[4] = r.byte(),
            _ => d[r.below(4)] = r.byte(),
        }
        let mut s = proto::fleet_link::EnvelopeStats::default();
        proto::fleet_link::parse(&d, &mut s, |_, _| {});
        delivered += s.records;
        fleet_link::run(&d);
    }
    assert!(delivered > 20_000, "{delivered}");
}
