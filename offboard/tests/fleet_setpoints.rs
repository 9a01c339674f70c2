//! Setpoints streamed by the fleet arrive at the vehicle as the controller meant them:
//! u = [x, y, z, phi, theta, psi] becomes a LOCAL_NED position + yaw target and an attitude
//! quaternion equal to the ZYX rotation; a Connect endpoint reaches a vehicle that has not spoken;
//! both directions go to the tlog.

mod fleet_mock;

use std::time::Duration;

use fleet_mock::{spawn, MockState};
use offboard::fleet::{
    quaternion_from_euler, Endpoint, Fleet, FleetConfig, FleetError, VehicleEndpoint,
};
use proto::FlightMode;

const T: Duration = Duration::from_secs(10);

#[test]
fn quaternion_matches_closed_forms() {
    let q = quaternion_from_euler(0.0, 0.0, std::f64::consts::FRAC_PI_2);
    let h = std::f64::consts::FRAC_1_SQRT_2;
    for (a, b) in q.iter().zip([h, 0.0, 0.0, h]) {
        assert!((a - b).abs() < 1e-15);
    }
    let q = quaternion_from_euler(0.3, 0.0, 0.0);
    assert!((q[0] - 0.15f64.cos()).abs() < 1e-15 && (q[1] - 0.15f64.sin()).abs() < 1e-15);
    // Unit norm for arbitrary angles.
    let q = quaternion_from_euler(0.7, -0.4, 2.9);
    assert!((q.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-14);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pose_setpoints_arrive() {
    let dir = std::env::temp_dir().join(format!("fleet-sp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // The mock binds first; the fleet connects to it (udpout) and must be heard by it.
    let fleet_probe = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let fleet_port_guess = fleet_probe.local_addr().unwrap();
    drop(fleet_probe);
    let mock = spawn(
        5,
        fleet_port_guess,
        MockState {
            mode: Some(FlightMode::Posctl),
            ..Default::default()
        },
    )
    .await;
    let mut cfg = FleetConfig::with_vehicles(vec![VehicleEndpoint {
        endpoint: Endpoint::Connect(mock.addr),
        sysid: Some(5),
    }]);
    cfg.tlog_dir = Some(dir.clone());
    let fleet = Fleet::connect(cfg).await.unwrap();

    let u = [1.0, -2.0, -3.0, 0.1, -0.05, 0.75];
    fleet.send_pose_setpoint(0, u).unwrap();
    tokio::time::timeout(T, async {
        while mock.state.lock().unwrap().attitude_targets.is_empty() {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await
    .unwrap();
    let s = mock.state.lock().unwrap();
    let p = s.position_targets[0];
    assert_eq!(p.position, Some([1.0, -2.0, -3.0]));
    assert!((p.yaw.unwrap() - 0.75).abs() < 1e-6);
    assert_eq!((p.velocity, p.acceleration, p.yaw_rate), (None, None, None));
    let a = s.attitude_targets[0];
    let q = quaternion_from_euler(0.1, -0.05, 0.75);
    for (x, y) in a.q.unwrap().iter().zip(q) {
        assert!((x - y).abs() < 1e-6);
    }
    assert_eq!((a.thrust, a.thrust_body, a.body_rates), (None, None, None));
    drop(s);
    assert!(fleet.view(0).tx_count >= 2);
    drop(fleet);
    let tlog = std::fs::read(dir.join("vehicle-1.tlog")).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    // First record: 8-byte timestamp then a MAVLink 2 frame (our heartbeat or setpoint).
    assert!(
        tlog.len() > 20 && tlog[8] == 0xFD,
        "{:?}",
        &tlog[..tlog.len().min(24)]
    );
}

#[tokio::test]
async fn listen_endpoint_cannot_send_before_hearing() {
    let cfg = FleetConfig::with_vehicles(vec![VehicleEndpoint {
        endpoint: Endpoint::Listen("127.0.0.1:0".parse().unwrap()),
        sysid: Some(1),
    }]);
    let fleet = Fleet::connect(cfg).await.unwrap();
    assert!(matches!(
        fleet.send_pose_setpoint(0, [0.0; 6]),
        Err(FleetError::NotConnected { vehicle: 0 })
    ));
    assert!(matches!(
        fleet.send_pose_setpoint(3, [0.0; 6]),
        Err(FleetError::NoSuchVehicle(3))
    ));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stream_pose_keeps_sending_until_stopped() {
    let mut cfg = FleetConfig::with_vehicles(vec![VehicleEndpoint {
        endpoint: Endpoint::Listen("127.0.0.1:0".parse().unwrap()),
        sysid: Some(2),
    }]);
    cfg.stream_rate_hz = 50.0;
    let fleet = Fleet::connect(cfg).await.unwrap();
    let mock = spawn(
        2,
        fleet.local_addr(0).unwrap(),
        MockState {
            mode: Some(FlightMode::Posctl),
            ..Default::default()
        },
    )
    .await;
    fleet.wait_connected(T).await.unwrap();
    fleet
        .stream_pose(0, Some([0.0, 0.0, -1.5, 0.0, 0.0, 0.0].into()))
        .unwrap();
    // Many setpoints arrive with no further call from us.
    tokio::time::timeout(T, async {
        while mock.state.lock().unwrap().position_targets.len() < 10 {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await
    .unwrap();
    assert!(mock
        .state
        .lock()
        .unwrap()
        .position_targets
        .iter()
        .all(|p| p.position == Some([0.0, 0.0, -1.5])));
    fleet.stream_pose(0, None).unwrap();
    // After stopping, at most one setpoint already in flight arrives over ten stream periods
    // (an absence can only be observed over some time; the bound is generous, not a timing test).
    let n = mock.state.lock().unwrap().position_targets.len();
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert!(mock.state.lock().unwrap().position_targets.len() <= n + 1);
}
