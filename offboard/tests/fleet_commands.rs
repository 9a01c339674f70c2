//! Fleet commands are resent until their COMMAND_ACK: a dropped command is retried, IN_PROGRESS
//! extends the wait, a refusal is an error naming the result, silence ends in NoAck after the
//! configured tries; set_mode waits for the heartbeat to show the mode; OFFBOARD gets a setpoint
//! ahead of each try. Loopback, port 0, every wait bounded.

mod fleet_mock;

use std::net::SocketAddr;
use std::time::Duration;

use fleet_mock::{spawn, MockState};
use offboard::fleet::{Endpoint, Fleet, FleetConfig, FleetError, VehicleEndpoint};
use proto::{CommandResult, FlightMode, PositionTarget};

const T: Duration = Duration::from_secs(10);

async fn fleet_and_mock(init: MockState) -> (Fleet, fleet_mock::Mock) {
    let mut cfg = FleetConfig::with_vehicles(vec![VehicleEndpoint {
        endpoint: Endpoint::Listen(SocketAddr::from(([127, 0, 0, 1], 0))),
        sysid: Some(7),
    }]);
    cfg.command_timeout = Duration::from_millis(200);
    cfg.command_tries = 4;
    let fleet = Fleet::connect(cfg).await.unwrap();
    let mock = spawn(7, fleet.local_addr(0).unwrap(), init).await;
    fleet.wait_connected(T).await.unwrap();
    (fleet, mock)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn arm_retries_until_ack() {
    let (fleet, mock) = fleet_and_mock(MockState {
        mode: Some(FlightMode::Posctl),
        drop_commands: 2,
        ..Default::default()
    })
    .await;
    tokio::time::timeout(T, fleet.arm(0, true))
        .await
        .unwrap()
        .unwrap();
    let sent = mock.state.lock().unwrap().commands.clone();
    assert_eq!(sent.iter().filter(|c| c.0 == 400).count(), 3, "{sent:?}");
    fleet.wait_for(0, "armed", T, |v| v.armed).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn in_progress_then_accepted() {
    let (fleet, _mock) = fleet_and_mock(MockState {
        mode: Some(FlightMode::Posctl),
        in_progress_first: true,
        ..Default::default()
    })
    .await;
    let ack = tokio::time::timeout(
        T,
        fleet.command_long(0, 400, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
    )
    .await
    .unwrap()
    .unwrap();
    assert_eq!(ack.result, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refusal_and_silence_are_errors() {
    let (fleet, mock) = fleet_and_mock(MockState {
        mode: Some(FlightMode::Posctl),
        force_result: Some(CommandResult::Denied),
        ..Default::default()
    })
    .await;
    match tokio::time::timeout(T, fleet.arm(0, true)).await.unwrap() {
        Err(FleetError::CommandRejected {
            vehicle: 0,
            command: 400,
            result: 2,
        }) => {}
        other => panic!("{other:?}"),
    }
    {
        let mut s = mock.state.lock().unwrap();
        s.force_result = None;
        s.drop_commands = usize::MAX;
        s.commands.clear();
    }
    match tokio::time::timeout(T, fleet.land(0)).await.unwrap() {
        Err(
            e @ FleetError::NoAck {
                vehicle: 0,
                command: 21,
                tries: 4,
            },
        ) => assert!(e.to_string().contains("vehicle 1")),
        other => panic!("{other:?}"),
    }
    assert_eq!(mock.state.lock().unwrap().commands.len(), 4);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn set_mode_and_offboard_entry() {
    let (fleet, mock) = fleet_and_mock(MockState {
        mode: Some(FlightMode::Posctl),
        ..Default::default()
    })
    .await;
    tokio::time::timeout(T, fleet.set_mode(0, FlightMode::AutoLoiter))
        .await
        .unwrap()
        .unwrap();
    assert_eq!(fleet.view(0).mode, Some(FlightMode::AutoLoiter));
    // Without a setpoint the (PX4-like) vehicle refuses OFFBOARD...
    match tokio::time::timeout(T, fleet.set_mode(0, FlightMode::Offboard))
        .await
        .unwrap()
    {
        Err(FleetError::CommandRejected { result: 1, .. }) => {}
        other => panic!("{other:?}"),
    }
    // ...enter_offboard sends one first.
    let sp = PositionTarget {
        position: Some([0.0, 0.0, -2.0]),
        yaw: Some(0.0),
        ..Default::default()
    };
    tokio::time::timeout(T, fleet.enter_offboard(0, &sp))
        .await
        .unwrap()
        .unwrap();
    assert_eq!(fleet.view(0).mode, Some(FlightMode::Offboard));
    assert_eq!(
        mock.state.lock().unwrap().position_targets.last(),
        Some(&sp)
    );
    tokio::time::timeout(T, fleet.takeoff(0, None))
        .await
        .unwrap()
        .unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn params_echo() {
    let (fleet, _mock) = fleet_and_mock(MockState {
        mode: Some(FlightMode::Posctl),
        params: vec![("COM_OF_LOSS_T".into(), proto::ParamValue::Real32(1.0))],
        ..Default::default()
    })
    .await;
    let v = tokio::time::timeout(
        T,
        fleet.set_param(0, "COM_OF_LOSS_T", proto::ParamValue::Real32(2.5)),
    )
    .await
    .unwrap()
    .unwrap();
    assert_eq!(v, proto::ParamValue::Real32(2.5));
    // A refused write echoes the current value.
    let v = tokio::time::timeout(
        T,
        fleet.set_param(0, "COM_OF_LOSS_T", proto::ParamValue::Real32(-1.0)),
    )
    .await
    .unwrap()
    .unwrap();
    assert_eq!(v, proto::ParamValue::Real32(2.5));
    assert_eq!(
        tokio::time::timeout(T, fleet.get_param(0, "COM_OF_LOSS_T"))
            .await
            .unwrap()
            .unwrap(),
        proto::ParamValue::Real32(2.5)
    );
    assert!(matches!(
        tokio::time::timeout(T, fleet.get_param(0, "NOPE"))
            .await
            .unwrap(),
        Err(FleetError::Timeout { .. })
    ));
}
