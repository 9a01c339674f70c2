//! `.tlog` records are [8-byte big-endian µs][one raw frame]; signatures are stripped (flag
//! cleared, CRC still valid) and SETUP_SIGNING is never written.

mod common;

use proto::*;

fn tmp(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("proto-tlog-{}-{name}", std::process::id()))
}

#[test]
fn records_and_signature_stripping() {
    let path = tmp("a.tlog");
    let hb = common::encode(
        1,
        1,
        &Outbound::Heartbeat(VehicleHeartbeat {
            mode: FlightMode::Offboard,
            armed: true,
            system_status: SystemStatus::Active,
        }),
    );
    let mut enc = Encoder::new(1, 1);
    enc.set_signer(Some(Signer::new(SigningKey::from_bytes([3; 32]), 0, 0)));
    enc.set_time_unix_usec(1_767_225_600_000_000);
    let mut signed = Vec::new();
    enc.encode(
        &Outbound::LocalPositionNed(LocalPosition {
            time_boot_ms: 9,
            p_n: [1.0, 2.0, 3.0],
            v_n: [0.0; 3],
        }),
        &mut signed,
    );
    let setup = common::mav_v2(
        255,
        190,
        0,
        &mavlink::dialects::common::MavMessage::SETUP_SIGNING(
            mavlink::dialects::common::SETUP_SIGNING_DATA {
                secret_key: [7; 32],
                target_system: 1,
                ..Default::default()
            },
        ),
    );
    {
        let mut w = TlogWriter::create(&path).unwrap();
        w.write(1_000_000_000_000_001, &hb).unwrap();
        w.write(1_000_000_000_000_002, &signed).unwrap();
        w.write(1_000_000_000_000_003, &setup).unwrap();
        let mut both = hb.clone();
        both.extend_from_slice(&signed);
        w.write_frames(1_000_000_000_000_004, &both).unwrap();
        assert_eq!(w.records(), 4);
        w.flush().unwrap();
    }
    let data = std::fs::read(&path).unwrap();
    let _ = std::fs::remove_file(&path);

    let mut i = 0;
    let mut recs = Vec::new();
    while i < data.len() {
        let ts = u64::from_be_bytes(data[i..i + 8].try_into().unwrap());
        i += 8;
        let len = 12 + usize::from(data[i + 1]) + if data[i + 2] & 1 != 0 { 13 } else { 0 };
        recs.push((ts, data[i..i + len].to_vec()));
        i += len;
    }
    assert_eq!(
        recs.iter().map(|r| r.0).collect::<Vec<_>>(),
        vec![
            1_000_000_000_000_001,
            1_000_000_000_000_002,
            1_000_000_000_000_004,
            1_000_000_000_000_004
        ]
    );
    assert_eq!(recs[0].1, hb);
    // The signed frame is logged unsigned, 13 bytes shorter, and still CRC-valid for the crate.
    assert_eq!(recs[1].1.len(), signed.len() - 13);
    assert_eq!(recs[1].1[2] & 1, 0);
    let decoded = common::oracle(&recs[1].1);
    assert_eq!(decoded.len(), 1);
    assert!(matches!(
        decoded[0].1,
        mavlink::dialects::common::MavMessage::LOCAL_POSITION_NED(_)
    ));
    assert_eq!(recs[3].1, recs[1].1);
    // No trace of the key anywhere in the file.
    assert!(!data.windows(32).any(|w| w == [7u8; 32]));
}
