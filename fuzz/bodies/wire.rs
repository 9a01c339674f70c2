//! Fuzz body: one datagram through proto's stateless parser, the vehicle-side translator, the
//! offboard-side telemetry decoder and a stateful parser enforcing signing. Invariants: no panic,
//! every frame handed on re-parses alone to the same bytes, the frame counter matches.

use proto::wire::{parse_datagram, translate, translate_telemetry, FrameParser, RxStats};
use proto::{SigningKey, Verifier};

/// 2026-01-01 in Unix µs.
const NOW: u64 = 1_767_225_600_000_000;

pub fn run(data: &[u8]) {
    let mut frames = Vec::new();
    let mut stats = RxStats::default();
    parse_datagram(data, &mut frames, &mut stats);
    assert_eq!(stats.frames_ok as usize, frames.len());
    for f in &frames {
        let _ = translate(f, 1);
        let _ = translate_telemetry(f);
        let mut again = Vec::new();
        let mut s2 = RxStats::default();
        parse_datagram(f.raw(), &mut again, &mut s2);
        assert_eq!(again.len(), 1, "a good frame re-parses alone");
        assert_eq!(again[0].raw(), f.raw());
        let mut unsigned = Vec::new();
        f.unsigned_raw(&mut unsigned);
        let _ = f.signature();
    }
    let mut p = FrameParser::new();
    p.set_verifier(Some(Verifier::new(SigningKey::from_bytes([7; 32]), false)));
    p.set_time_unix_usec(NOW);
    let mut out = Vec::new();
    p.parse(data, &mut out);
    p.parse(data, &mut out);
    let s = p.stats;
    assert_eq!(
        s.rejected_signing,
        s.rejected_unsigned + s.rejected_bad_signature + s.rejected_replay
    );
}
