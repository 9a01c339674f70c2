//! Per-reason signing counters: an unsigned command, a frame signed with a foreign key and a
//! replayed signed frame each land in their own RxStats counter (and in `rejected_signing`),
//! and SYS_STATUS errors_comm counts them with the malformed frames.

use proto::*;

const NOW: u64 = 1_767_225_600_000_000;

fn cmd() -> Outbound {
    Outbound::CommandLong {
        target: Target {
            system: 1,
            component: 1,
        },
        command: 400,
        confirmation: 0,
        params: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    }
}

fn encode(signer: Option<Signer>) -> Vec<u8> {
    let mut e = Encoder::new(245, 190);
    e.set_signer(signer);
    e.set_time_unix_usec(NOW);
    let mut out = Vec::new();
    e.encode(&cmd(), &mut out);
    out
}

#[test]
fn each_refusal_has_its_counter() {
    let key = SigningKey::from_bytes([7u8; 32]);
    let good = encode(Some(Signer::new(key.clone(), 0, 0)));
    let foreign = encode(Some(Signer::new(SigningKey::from_bytes([8u8; 32]), 0, 0)));
    let unsigned = encode(None);
    let mut p = FrameParser::new();
    p.set_verifier(Some(Verifier::new(key, false)));
    p.set_time_unix_usec(NOW);
    let mut out = Vec::new();
    // The foreign frame comes first: after the good one it would already count as a replay
    // (the timestamp check precedes the signature check, so it costs no hash).
    for d in [&foreign, &unsigned, &good, &good, &good] {
        p.parse(d, &mut out);
    }
    // Only the first copy of the good frame passes; its two replays are refused.
    assert_eq!(out.len(), 1);
    let s = p.stats;
    assert_eq!(
        (
            s.rejected_unsigned,
            s.rejected_bad_signature,
            s.rejected_replay
        ),
        (1, 1, 2)
    );
    assert_eq!(s.rejected_signing, 4);
    assert_eq!(s.frames_ok, 1);
    assert_eq!(s.errors_comm(), 4);
    // A frame with a broken CRC adds one more (the frame is whole, so it is not garbage).
    let mut broken = good.clone();
    broken[10] ^= 0xff;
    p.parse(&broken, &mut out);
    assert_eq!(p.stats.bad_crc, 1);
    assert_eq!(p.stats.errors_comm(), 5);
}
