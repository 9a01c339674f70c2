//! A Monitor on one socket tells vehicles apart by sysid: each autopilot heartbeat creates a view,
//! telemetry updates only its own vehicle, non-autopilot senders (a GCS) never appear.

mod fleet_mock;

use std::time::Duration;

use fleet_mock::{spawn, MockState};
use offboard::fleet::{Endpoint, Monitor};
use proto::{ControllerKind, Encoder, FlightMode, Outbound};

const T: Duration = Duration::from_secs(10);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn vehicles_by_sysid() {
    let mon = Monitor::bind(Endpoint::Listen("127.0.0.1:0".parse().unwrap()))
        .await
        .unwrap();
    let addr = mon.local_addr().unwrap();
    let _a = spawn(
        3,
        addr,
        MockState {
            mode: Some(FlightMode::Posctl),
            p_n: [1.0, 0.0, 0.0],
            ..Default::default()
        },
    )
    .await;
    let _b = spawn(
        1,
        addr,
        MockState {
            mode: Some(FlightMode::AutoLoiter),
            armed: true,
            p_n: [0.0, 5.0, -2.0],
            ..Default::default()
        },
    )
    .await;
    // A GCS heartbeat on the same port: not a vehicle.
    let gcs = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut out = Vec::new();
    Encoder::new(255, 190).encode(
        &Outbound::ControllerHeartbeat(ControllerKind::Gcs),
        &mut out,
    );
    gcs.send_to(&out, addr).unwrap();

    tokio::time::timeout(T, async {
        while mon.views().iter().filter(|v| v.position_valid).count() < 2 {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await
    .unwrap();
    let v = mon.views();
    assert_eq!(v.len(), 2);
    assert_eq!(
        (v[0].sysid, v[0].mode, v[0].armed, v[0].p_n),
        (1, Some(FlightMode::AutoLoiter), true, [0.0, 5.0, -2.0])
    );
    assert_eq!(
        (v[1].sysid, v[1].mode, v[1].armed, v[1].p_n),
        (3, Some(FlightMode::Posctl), false, [1.0, 0.0, 0.0])
    );
    assert!(mon.rx_stats().frames_ok > 4);
}
