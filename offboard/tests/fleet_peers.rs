//! The fleet's setpoints go to the vehicle and to no stranger: a source address becomes a
//! destination of a fleet link only once a frame of it reached the vehicle's view (CRC and
//! signature passed, the vehicle's sysid and autopilot component, plausible). A rogue that sends
//! garbage, NaN telemetry spoofing the vehicle's sysid, and a valid HEARTBEAT of another system
//! receives nothing, while the vehicle gets the setpoint stream.

mod fleet_mock;

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use fleet_mock::{spawn, MockState};
use offboard::fleet::{Endpoint, Fleet, FleetConfig, VehicleEndpoint};
use proto::types::{LocalPosition, SystemStatus, VehicleHeartbeat};
use proto::{Encoder, FlightMode, Outbound};

const T: Duration = Duration::from_secs(10);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn setpoints_reach_the_vehicle_and_no_rogue() {
    let cfg = FleetConfig::with_vehicles(vec![VehicleEndpoint {
        endpoint: Endpoint::Listen(SocketAddr::from(([127, 0, 0, 1], 0))),
        sysid: Some(4),
    }]);
    let fleet = Fleet::connect(cfg).await.unwrap();
    let at = fleet.local_addr(0).unwrap();
    let rogue = UdpSocket::bind("127.0.0.1:0").unwrap();
    rogue.set_nonblocking(true).unwrap();
    let mut spoof = Encoder::new(4, 1);
    let mut other = Encoder::new(9, 1);
    let send_rogue = |spoof: &mut Encoder, other: &mut Encoder, k: u32| {
        rogue.send_to(&[0x55; 40], at).unwrap();
        let mut d = Vec::new();
        spoof.encode(
            &Outbound::LocalPositionNed(LocalPosition {
                time_boot_ms: k,
                p_n: [f64::NAN, 0.0, -2.0],
                v_n: [0.0; 3],
            }),
            &mut d,
        );
        rogue.send_to(&d, at).unwrap();
        d.clear();
        other.encode(
            &Outbound::Heartbeat(VehicleHeartbeat {
                mode: FlightMode::Posctl,
                armed: false,
                system_status: SystemStatus::Standby,
            }),
            &mut d,
        );
        rogue.send_to(&d, at).unwrap();
    };
    // The rogue speaks first, before the vehicle was ever heard.
    for k in 0..20 {
        send_rogue(&mut spoof, &mut other, k);
    }
    let mock = spawn(
        4,
        at,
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
    let t0 = Instant::now();
    let mut got = 0usize;
    let mut buf = [0u8; 2048];
    for k in 20..220 {
        send_rogue(&mut spoof, &mut other, k);
        tokio::time::sleep(Duration::from_millis(5)).await;
        while rogue.recv_from(&mut buf).is_ok() {
            got += 1;
        }
    }
    assert!(t0.elapsed() >= Duration::from_secs(1));
    assert_eq!(
        got, 0,
        "the rogue received {got} datagrams of the setpoint stream"
    );
    assert!(
        mock.state.lock().unwrap().position_targets.len() >= 10,
        "the vehicle got no setpoints"
    );
    let v = fleet.view(0);
    assert!(
        v.telemetry_drops.non_finite >= 200,
        "{:?}",
        v.telemetry_drops
    );
    assert!(v.p_n.iter().all(|x| x.is_finite()));
}
