//! Receive robustness: several frames per datagram, and garbage, truncation, bad CRC, unknown
//! message ids and unknown incompat flags each land in their own counter; no input panics.

mod common;

use common::{encode, parse};
use proto::*;

fn hb() -> Vec<u8> {
    encode(
        1,
        1,
        &Outbound::Heartbeat(VehicleHeartbeat {
            mode: FlightMode::Posctl,
            armed: false,
            system_status: SystemStatus::Standby,
        }),
    )
}

fn lp() -> Vec<u8> {
    encode(
        1,
        1,
        &Outbound::LocalPositionNed(LocalPosition {
            time_boot_ms: 1,
            p_n: [1.0, 2.0, 3.0],
            v_n: [0.0; 3],
        }),
    )
}

#[test]
fn several_frames_in_one_datagram() {
    let mut d = hb();
    d.extend(lp());
    d.extend(common::mav_v1(
        9,
        9,
        0,
        &mavlink::dialects::common::MavMessage::HEARTBEAT(Default::default()),
    ));
    let (f, s) = parse(&d);
    assert_eq!(
        f.iter().map(|f| f.msg_id()).collect::<Vec<_>>(),
        vec![0, 32, 0]
    );
    assert_eq!(
        (
            s.frames_ok,
            s.v1_frames,
            s.garbage_bytes,
            s.bad_crc,
            s.truncated
        ),
        (3, 1, 0, 0, 0)
    );
}

#[test]
fn garbage_between_frames_is_counted_and_skipped() {
    let mut d = vec![0x00, 0x11, 0x22];
    d.extend(hb());
    d.extend([0x55, 0xAA]);
    d.extend(lp());
    let (f, s) = parse(&d);
    assert_eq!(f.len(), 2);
    assert_eq!(s.garbage_bytes, 5);
}

#[test]
fn truncated_frame_counted() {
    let full = lp();
    for cut in 1..full.len() {
        let mut d = hb();
        d.extend_from_slice(&full[..cut]);
        let (f, s) = parse(&d);
        assert_eq!(f.len(), 1, "cut {cut}");
        assert_eq!((s.truncated, s.frames_ok), (1, 1), "cut {cut}");
    }
}

#[test]
fn bad_crc_counted_then_resynchronised() {
    let mut bad = lp();
    let n = bad.len();
    bad[n - 1] ^= 0x01;
    let mut d = bad.clone();
    d.extend(hb());
    let (f, s) = parse(&d);
    assert_eq!(f.len(), 1);
    assert_eq!(f[0].msg_id(), 0);
    assert_eq!(s.bad_crc, 1);
    // A flipped payload bit is caught too.
    let mut bad = lp();
    bad[12] ^= 0x80;
    let (f, s) = parse(&bad);
    assert!(f.is_empty());
    assert_eq!(s.bad_crc, 1);
}

#[test]
fn unknown_message_id_skipped_whole() {
    // A well-formed v2 frame with message id 0x00ABCD (not in common): skipped by its length.
    let mut d = vec![
        0xFD, 3, 0, 0, 0, 1, 1, 0xCD, 0xAB, 0x00, 1, 2, 3, 0x12, 0x34,
    ];
    d.extend(hb());
    let (f, s) = parse(&d);
    assert_eq!(f.len(), 1);
    assert_eq!((s.unknown_msg, s.garbage_bytes), (1, 0));
}

#[test]
fn unknown_incompat_flags_dropped() {
    let mut d = hb();
    d[2] = 0x02;
    let crc = common::crc_bitwise(&d[1..d.len() - 2], 50);
    let n = d.len();
    d[n - 2..].copy_from_slice(&crc.to_le_bytes());
    let (f, s) = parse(&d);
    assert!(f.is_empty());
    assert_eq!(s.bad_flags, 1);
}

#[test]
fn sequence_gaps_counted() {
    let mut e = Encoder::new(5, 1);
    let mut p = FrameParser::new();
    let mut frames = Vec::new();
    for i in 0..20 {
        let mut out = Vec::new();
        e.encode(
            &Outbound::ExtendedSysState {
                landed_state: LandedState::OnGround,
            },
            &mut out,
        );
        if i % 5 != 4 {
            p.parse(&out, &mut frames);
        }
    }
    assert_eq!((p.stats.frames_ok, p.stats.seq_lost), (16, 3));
    // 3 lost of 19 spanned (the last loss is not visible yet): 3 / (16 + 3).
    assert_eq!(
        p.stats.drop_rate_comm(),
        (3.0f64 / 19.0 * 10000.0).round() as u16
    );
}

#[test]
fn random_bytes_never_panic() {
    // Deterministic pseudo-random input, plus valid frames mutated at every byte.
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    for _ in 0..2000 {
        let len = (next() % 600) as usize;
        let mut d: Vec<u8> = (0..len).map(|_| next() as u8).collect();
        // Sprinkle start bytes so the frame paths are exercised.
        for k in (0..len).step_by(37) {
            d[k] = if next() & 1 == 0 { 0xFD } else { 0xFE };
        }
        let (frames, _) = parse(&d);
        for f in &frames {
            let _ = translate(f, 1);
            let _ = translate_telemetry(f);
        }
    }
    let base = lp();
    for k in 0..base.len() {
        for v in [0x00, 0xFF, 0xFD, 0xFE] {
            let mut d = base.clone();
            d[k] = v;
            let _ = parse(&d);
        }
    }
}

#[test]
fn rejection_counters() {
    let mut s = RxStats::default();
    s.count_rejection(&Rejected::NotForUs);
    s.count_rejection(&Rejected::NonFinite { field: "x" });
    s.count_rejection(&Rejected::BadPayload("param_id"));
    s.count_rejection(&Rejected::Replay);
    assert_eq!(
        (
            s.wrong_target,
            s.rejected_values,
            s.bad_payload,
            s.rejected_signing
        ),
        (1, 1, 1, 1)
    );
}
