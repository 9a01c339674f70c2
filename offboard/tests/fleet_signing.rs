//! With `FleetConfig::signing` the fleet signs what it sends and drops unsigned or wrongly signed
//! telemetry (unsigned HEARTBEATs too: a rogue's would fake the vehicle's mode): a vehicle with
//! the same key flies commands; a vehicle signing with another key is refused frame by frame (no
//! position, no ACK) and, never having sent a valid frame, gets nothing from us; a rogue spoofing the vehicle's sysid with
//! unsigned, plausible telemetry changes nothing in the view.

mod fleet_mock;

use std::net::SocketAddr;
use std::time::Duration;

use fleet_mock::{spawn, MockState};
use offboard::fleet::{Endpoint, Fleet, FleetConfig, FleetError, FleetSigning, VehicleEndpoint};
use proto::{FlightMode, SigningKey};

const T: Duration = Duration::from_secs(10);
const KEY: [u8; 32] = [0x5A; 32];

async fn fleet() -> Fleet {
    let mut cfg = FleetConfig::with_vehicles(vec![VehicleEndpoint {
        endpoint: Endpoint::Listen(SocketAddr::from(([127, 0, 0, 1], 0))),
        sysid: Some(4),
    }]);
    cfg.command_timeout = Duration::from_millis(200);
    cfg.command_tries = 3;
    cfg.signing = Some(FleetSigning {
        key: SigningKey::from_bytes(KEY),
        link_id: 1,
        accept_unsigned: false,
    });
    Fleet::connect(cfg).await.unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn same_key_works() {
    let fleet = fleet().await;
    let mock = spawn(
        4,
        fleet.local_addr(0).unwrap(),
        MockState {
            mode: Some(FlightMode::Posctl),
            signing_key: Some(KEY),
            ..Default::default()
        },
    )
    .await;
    fleet.wait_connected(T).await.unwrap();
    tokio::time::timeout(T, fleet.arm(0, true))
        .await
        .unwrap()
        .unwrap();
    let s = mock.state.lock().unwrap();
    assert!(
        s.signed_rx >= 1 && s.rejected_signing == 0,
        "signed {} rejected {}",
        s.signed_rx,
        s.rejected_signing
    );
    drop(s);
    let v = fleet.view(0);
    assert_eq!(v.rx_stats.rejected_signing, 0);
    assert!(v.rx_stats.signed_frames > 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn other_key_is_refused_both_ways() {
    let fleet = fleet().await;
    let mock = spawn(
        4,
        fleet.local_addr(0).unwrap(),
        MockState {
            mode: Some(FlightMode::Posctl),
            signing_key: Some([0x11; 32]),
            ..Default::default()
        },
    )
    .await;
    // Its frames are signed, so the unsigned allow-list does not apply: all are refused.
    let v = fleet
        .wait_for(0, "rejections", T, |v| v.rx_stats.rejected_signing > 20)
        .await
        .unwrap();
    assert!(!v.position_valid && !v.connected);
    // Nothing it sent was valid, so it is not a destination: our commands do not even reach it.
    assert!(matches!(
        tokio::time::timeout(T, fleet.arm(0, true)).await.unwrap(),
        Err(FleetError::NoAck { .. })
    ));
    let s = mock.state.lock().unwrap();
    assert!(
        s.commands.is_empty() && s.rejected_signing == 0 && s.signed_rx == 0,
        "{:?}",
        s.commands
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unsigned_spoofed_telemetry_is_dropped_heartbeat_included() {
    use proto::types::{LocalPosition, SystemStatus, VehicleHeartbeat};
    use proto::{Encoder, Outbound};
    let fleet = fleet().await;
    let at = fleet.local_addr(0).unwrap();
    let mock = spawn(
        4,
        at,
        MockState {
            mode: Some(FlightMode::Posctl),
            p_n: [1.0, 2.0, -3.0],
            signing_key: Some(KEY),
            ..Default::default()
        },
    )
    .await;
    fleet
        .wait_for(0, "a signed position", T, |v| {
            v.position_valid && v.connected
        })
        .await
        .unwrap();
    // The rogue: sysid 4, compid 1, plausible values, unsigned; HEARTBEAT says Hold.
    let rogue = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut enc = Encoder::new(4, 1);
    for k in 0..200u32 {
        let mut out = Vec::new();
        enc.encode(
            &Outbound::Heartbeat(VehicleHeartbeat {
                mode: FlightMode::AutoLoiter,
                armed: true,
                system_status: SystemStatus::Active,
            }),
            &mut out,
        );
        enc.encode(
            &Outbound::LocalPositionNed(LocalPosition {
                time_boot_ms: k,
                p_n: [1.5, 2.0, -3.0],
                v_n: [0.0; 3],
            }),
            &mut out,
        );
        rogue.send_to(&out, at).unwrap();
        tokio::time::sleep(Duration::from_millis(2)).await;
        let v = fleet.view(0);
        assert_eq!(
            v.mode,
            Some(FlightMode::Posctl),
            "a spoofed HEARTBEAT changed the mode"
        );
        assert!(!v.armed);
        assert_eq!(
            v.p_n,
            [1.0, 2.0, -3.0],
            "a spoofed position reached the view"
        );
    }
    let v = fleet
        .wait_for(0, "the rogue's frames counted", T, |v| {
            v.rx_stats.rejected_unsigned >= 400
        })
        .await
        .unwrap();
    assert_eq!(v.rx_stats.rejected_unsigned, 400);
    drop(mock);
}
