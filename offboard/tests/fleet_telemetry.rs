//! The fleet keeps each vehicle's latest telemetry (mode, armed, landed state, position,
//! attitude, STATUSTEXT, counters), ignores frames from unexpected sysids, adopts the sysid when
//! none was configured, and answers with a 1 Hz ONBOARD_CONTROLLER heartbeat.

mod fleet_mock;

use std::net::SocketAddr;
use std::time::Duration;

use fleet_mock::{spawn, MockState};
use offboard::fleet::{Endpoint, Fleet, FleetConfig, VehicleEndpoint};
use proto::{FlightMode, LandedState};

const T: Duration = Duration::from_secs(10);

fn listen(sysid: Option<u8>) -> VehicleEndpoint {
    VehicleEndpoint {
        endpoint: Endpoint::Listen(SocketAddr::from(([127, 0, 0, 1], 0))),
        sysid,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn views_follow_telemetry() {
    let mut cfg = FleetConfig::with_vehicles(vec![listen(Some(1)), listen(None), listen(Some(3))]);
    cfg.heartbeat_period = Duration::from_millis(100);
    let fleet = Fleet::connect(cfg).await.unwrap();
    let m0 = spawn(
        1,
        fleet.local_addr(0).unwrap(),
        MockState {
            mode: Some(FlightMode::Posctl),
            p_n: [1.0, 2.0, -3.0],
            ..Default::default()
        },
    )
    .await;
    let _m1 = spawn(
        42,
        fleet.local_addr(1).unwrap(),
        MockState {
            mode: Some(FlightMode::AutoLoiter),
            armed: true,
            ..Default::default()
        },
    )
    .await;
    // Vehicle 3 expects sysid 3 but a sysid-9 sender talks to its port: ignored.
    let _m2 = spawn(
        9,
        fleet.local_addr(2).unwrap(),
        MockState {
            mode: Some(FlightMode::Posctl),
            ..Default::default()
        },
    )
    .await;

    let v0 = fleet
        .wait_for(0, "position", T, |v| v.connected && v.position_valid)
        .await
        .unwrap();
    assert_eq!(
        (v0.sysid, v0.mode, v0.armed, v0.p_n, v0.landed_state),
        (
            1,
            Some(FlightMode::Posctl),
            false,
            [1.0, 2.0, -3.0],
            LandedState::OnGround
        )
    );
    assert_eq!(v0.euler, [0.0, 0.0, 0.5]);
    assert_eq!(v0.pose(), [1.0, 2.0, -3.0, 0.0, 0.0, 0.5]);

    let v1 = fleet
        .wait_for(1, "landed state", T, |v| {
            v.landed_state == LandedState::InAir
        })
        .await
        .unwrap();
    assert_eq!(
        (v1.sysid, v1.mode, v1.armed),
        (42, Some(FlightMode::AutoLoiter), true)
    );

    // The fleet heart-beats to every vehicle it heard, as an onboard controller (type 18).
    tokio::time::timeout(T, async {
        while m0.state.lock().unwrap().peer_heartbeats.is_empty() {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await
    .unwrap();
    assert_eq!(m0.state.lock().unwrap().peer_heartbeats[0], (250, 191, 18));

    // STATUSTEXT arrives whole (chunked on the wire when long).
    let long = "Failsafe: offboard lost, holding position (COM_OBL_RC_ACT = 0) for now".to_string();
    m0.state.lock().unwrap().statustext = Some(long.clone());
    let v0 = fleet
        .wait_for(0, "statustext", T, |v| !v.statustext.is_empty())
        .await
        .unwrap();
    assert_eq!(v0.statustext[0].text, long);

    // Counters move; the ignored vehicle never connects.
    let before = fleet.view(0).rx_count;
    fleet
        .wait_for(0, "more telemetry", T, |v| v.rx_count > before + 10)
        .await
        .unwrap();
    assert!(fleet.view(0).rx_stats.frames_ok >= fleet.view(0).rx_count);
    let v2 = fleet.view(2);
    assert!(!v2.connected && v2.rx_count == 0);
    assert!(fleet
        .wait_for(2, "never", Duration::from_millis(300), |v| v.connected)
        .await
        .is_err());
}

#[tokio::test]
async fn endpoint_strings() {
    use std::str::FromStr;
    let l = |s: &str| Endpoint::from_str(s).unwrap();
    assert_eq!(
        l("udpin:0.0.0.0:14540"),
        Endpoint::Listen("0.0.0.0:14540".parse().unwrap())
    );
    assert_eq!(
        l("udp://:14541"),
        Endpoint::Listen("0.0.0.0:14541".parse().unwrap())
    );
    assert_eq!(
        l("127.0.0.1:14542"),
        Endpoint::Listen("127.0.0.1:14542".parse().unwrap())
    );
    assert_eq!(
        l("udpout:127.0.0.1:14580"),
        Endpoint::Connect("127.0.0.1:14580".parse().unwrap())
    );
    assert_eq!(
        l("udpout://localhost:14581"),
        Endpoint::Connect("127.0.0.1:14581".parse().unwrap())
    );
    for bad in ["udpout::14580", "nonsense", "udpin:1.2.3.4", ""] {
        let e = Endpoint::from_str(bad).unwrap_err();
        assert!(e.to_string().contains("endpoint"), "{e}");
    }
    let cfg = FleetConfig::local(3, 14540);
    assert_eq!(
        cfg.vehicles[2].endpoint,
        Endpoint::Listen("127.0.0.1:14542".parse().unwrap())
    );
    assert_eq!(cfg.vehicles[2].sysid, Some(3));
}
