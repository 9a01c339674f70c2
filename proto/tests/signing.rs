//! MAVLink 2 signing: key files (32 raw bytes or 64 hex), frames we sign verify in the `mavlink`
//! crate and frames it signs verify here; tampering, wrong keys, replays, stale new streams and
//! unsigned frames (outside PX4's allow-list) are refused.

mod common;

use std::path::Path;

use common::{mav_v2, parse};
use mavlink::dialects::common::{MavMessage, COMMAND_LONG_DATA};
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion, SigningConfig, SigningData};
use proto::*;

const KEY: [u8; 32] = [
    1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26,
    27, 28, 29, 30, 31, 32,
];
/// 2026-01-01 00:00 UTC in µs.
const NOW: u64 = 1_767_225_600_000_000;

fn signed(msg: &Outbound, now: u64, signer: Signer) -> (Vec<u8>, Encoder) {
    let mut e = Encoder::new(1, 1);
    e.set_signer(Some(signer));
    e.set_time_unix_usec(now);
    let mut out = Vec::new();
    e.encode(msg, &mut out);
    (out, e)
}

fn lp() -> Outbound {
    Outbound::LocalPositionNed(LocalPosition {
        time_boot_ms: 1,
        p_n: [1.0, 2.0, 3.0],
        v_n: [0.0; 3],
    })
}

#[test]
fn key_files() {
    let p = Path::new("key.bin");
    assert_eq!(SigningKey::parse(&KEY, p).unwrap().expose_secret(), &KEY);
    let hex: String = KEY.iter().map(|b| format!("{b:02x}")).collect();
    assert_eq!(
        SigningKey::parse(hex.as_bytes(), p)
            .unwrap()
            .expose_secret(),
        &KEY
    );
    assert_eq!(
        SigningKey::parse(format!("{}\n", hex.to_uppercase()).as_bytes(), p)
            .unwrap()
            .expose_secret(),
        &KEY
    );
    assert!(matches!(
        SigningKey::parse(&KEY[..31], p),
        Err(KeyError::BadLength { len: 31, .. })
    ));
    assert!(matches!(
        SigningKey::parse(&[b'a'; 63], p),
        Err(KeyError::BadLength { .. })
    ));
    let mut bad = hex.into_bytes();
    bad[10] = b'g';
    assert!(matches!(
        SigningKey::parse(&bad, p),
        Err(KeyError::BadHex { .. })
    ));
    let e = SigningKey::from_file(Path::new("/nonexistent/key")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/key"));
    // The key never shows in Debug output.
    let dbg = format!("{:?}", Signer::new(SigningKey::from_bytes(KEY), 0, 0));
    assert!(!dbg.contains("1, 2, 3"), "{dbg}");
}

#[test]
fn our_signature_verifies_in_the_mavlink_crate() {
    // The crate checks new streams against its own wall clock, so sign at the real time.
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_micros() as u64;
    let (bytes, _) = signed(&lp(), now, Signer::new(SigningKey::from_bytes(KEY), 7, 0));
    assert_eq!(bytes[2] & 1, 1);
    let sd = SigningData::from_config(SigningConfig::new(KEY, 0, false, false));
    let mut r = MavlinkReader::new(&bytes[..]);
    let (h, m) = r
        .read_message_signed::<MavMessage>(MavlinkVersion::V2, Some(&sd))
        .expect("crate accepts our signature");
    assert_eq!(h.system_id, 1);
    assert!(matches!(m, MavMessage::LOCAL_POSITION_NED(_)));
    // And rejects it with another key.
    let sd = SigningData::from_config(SigningConfig::new([9u8; 32], 0, false, false));
    let mut r = MavlinkReader::new(&bytes[..]);
    assert!(r
        .read_message_signed::<MavMessage>(MavlinkVersion::V2, Some(&sd))
        .is_err());
}

#[test]
fn crate_signature_verifies_here() {
    let sd = SigningData::from_config(SigningConfig::new(KEY, 3, true, false));
    let msg = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        target_system: 1,
        target_component: 1,
        param1: 1.0,
        command: mavlink::dialects::common::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        ..Default::default()
    });
    let mut bytes = Vec::new();
    mavlink::write_v2_msg_signed(
        &mut bytes,
        MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        },
        &msg,
        Some(&sd),
    )
    .unwrap();
    let (frames, _) = parse(&bytes);
    assert_eq!(frames.len(), 1);
    let sig = frames[0].signature().unwrap();
    assert_eq!(sig.link_id, 3);
    // The crate stamps wall-clock time: verify at that time.
    let now = (sig.timestamp * 10) + 1_420_070_400 * 1_000_000;
    let mut v = Verifier::new(SigningKey::from_bytes(KEY), false);
    assert_eq!(v.check(&frames[0], now), Ok(()));
    // Same frame again: replay.
    assert_eq!(v.check(&frames[0], now), Err(Rejected::Replay));
}

#[test]
fn tamper_wrong_key_replay_stale() {
    let key = SigningKey::from_bytes(KEY);
    let (bytes, mut enc) = signed(&lp(), NOW, Signer::new(key.clone(), 0, 0));
    let (frames, _) = parse(&bytes);
    let mut v = Verifier::new(key.clone(), false);
    assert_eq!(v.check(&frames[0], NOW), Ok(()));
    assert_eq!(v.check(&frames[0], NOW), Err(Rejected::Replay));
    // The next frame from the same encoder has a larger timestamp even at the same clock.
    let mut next = Vec::new();
    enc.encode(&lp(), &mut next);
    let (f2, _) = parse(&next);
    assert!(f2[0].signature().unwrap().timestamp > frames[0].signature().unwrap().timestamp);
    assert_eq!(v.check(&f2[0], NOW), Ok(()));

    // Wrong key.
    let mut w = Verifier::new(SigningKey::from_bytes([0xAA; 32]), false);
    assert_eq!(w.check(&frames[0], NOW), Err(Rejected::BadSignature));

    // Tampered payload with a recomputed CRC: the CRC passes, the signature does not.
    let mut t = bytes.clone();
    t[12] ^= 0x01;
    let body_end = t.len() - 13 - 2;
    let crc = crc16(&t[1..body_end], 185);
    t[body_end..body_end + 2].copy_from_slice(&crc.to_le_bytes());
    let (tf, s) = parse(&t);
    assert_eq!((tf.len(), s.bad_crc), (1, 0));
    assert_eq!(
        Verifier::new(key.clone(), false).check(&tf[0], NOW),
        Err(Rejected::BadSignature)
    );

    // A new stream more than a minute behind our clock is refused; just inside is accepted.
    let old = NOW - 61_000_000;
    let (ob, _) = signed(&lp(), old, Signer::new(key.clone(), 5, 0));
    let (of, _) = parse(&ob);
    assert_eq!(
        Verifier::new(key.clone(), false).check(&of[0], NOW),
        Err(Rejected::Replay)
    );
    let (ib, _) = signed(&lp(), NOW - 59_000_000, Signer::new(key.clone(), 5, 0));
    let (inf, _) = parse(&ib);
    assert_eq!(Verifier::new(key, false).check(&inf[0], NOW), Ok(()));
}

#[test]
fn unsigned_policy() {
    let key = SigningKey::from_bytes(KEY);
    let unsigned_lp = common::encode(1, 1, &lp());
    let unsigned_hb = common::encode(1, 1, &Outbound::ControllerHeartbeat(ControllerKind::Gcs));
    let (lpf, _) = parse(&unsigned_lp);
    let (hbf, _) = parse(&unsigned_hb);
    let mut strict = Verifier::new(key.clone(), false);
    assert_eq!(strict.check(&lpf[0], NOW), Err(Rejected::Unsigned));
    // HEARTBEAT is on PX4's always-accepted list.
    assert_eq!(strict.check(&hbf[0], NOW), Ok(()));
    let mut lax = Verifier::new(key.clone(), true);
    assert_eq!(lax.check(&lpf[0], NOW), Ok(()));
    // A v1 frame can never be signed.
    let v1 = common::mav_v1(1, 1, 0, &MavMessage::COMMAND_LONG(Default::default()));
    let (v1f, _) = parse(&v1);
    assert_eq!(strict.check(&v1f[0], NOW), Err(Rejected::Unsigned));

    // A parser with a verifier drops and counts.
    let mut p = FrameParser::new();
    p.set_verifier(Some(Verifier::new(key, false)));
    p.set_time_unix_usec(NOW);
    let mut out = Vec::new();
    let mut d = unsigned_lp.clone();
    d.extend(unsigned_hb);
    d.extend(mav_v2(
        2,
        1,
        0,
        &MavMessage::COMMAND_LONG(Default::default()),
    ));
    p.parse(&d, &mut out);
    assert_eq!(out.len(), 1);
    assert_eq!((p.stats.frames_ok, p.stats.rejected_signing), (1, 2));
}

#[test]
fn timestamp_origin() {
    assert_eq!(signing_timestamp(1_420_070_400_000_000), 0);
    assert_eq!(signing_timestamp(1_420_070_400_000_010), 1);
    assert_eq!(signing_timestamp(0), 0);
}
