//! A torque-free spinning body keeps its world-frame angular momentum and its energy (relative
//! drift < 1e-9 over 10 s at 1 kHz) while the gyroscopic term makes it tumble.

mod core_common;
use core_common::DT;
use sitl::core::model::{mat_vec, rotation_be_quat};
use sitl::core::{Setpoint, SmcGains, Vehicle, VehicleParams, VehicleState};

fn floating() -> Vehicle {
    let p = VehicleParams {
        ground_contact: false,
        ..VehicleParams::default()
    };
    Vehicle::new(p, SmcGains::default(), [0.0, 0.0, -100.0], 0.3).unwrap()
}

#[test]
fn torque_free_spin_keeps_angular_momentum() {
    let p = VehicleParams::default();
    let mut v = floating();
    // Tumbling about all three axes (about 2.6 rad/s), motors off.
    let s0 = VehicleState {
        p_n: [0.0, 0.0, -100.0],
        euler: [0.2, -0.4, 1.0],
        w_b: [1.5, -1.2, 1.8],
        ..VehicleState::default()
    };
    v.set_state(&s0).unwrap();
    let inertia = [p.ix, p.iy, p.iz];
    let momentum = |v: &Vehicle| {
        let w = v.state().w_b;
        let l_b = [inertia[0] * w[0], inertia[1] * w[1], inertia[2] * w[2]];
        mat_vec(&rotation_be_quat(&v.quaternion()), l_b)
    };
    let energy = |v: &Vehicle| {
        let w = v.state().w_b;
        0.5 * (inertia[0] * w[0] * w[0] + inertia[1] * w[1] * w[1] + inertia[2] * w[2] * w[2])
    };
    let (l0, e0) = (momentum(&v), energy(&v));
    let n0 = (l0[0] * l0[0] + l0[1] * l0[1] + l0[2] * l0[2]).sqrt();
    let sp = Setpoint::default();
    let mut worst: f64 = 0.0;
    for _ in 0..10_000 {
        v.step(DT, &sp);
        let l = momentum(&v);
        let d = ((l[0] - l0[0]).powi(2) + (l[1] - l0[1]).powi(2) + (l[2] - l0[2]).powi(2)).sqrt();
        worst = worst.max(d / n0);
    }
    assert!(worst < 1e-9, "angular momentum drift {worst}");
    assert!(((energy(&v) - e0) / e0).abs() < 1e-9);
    // It really tumbled: the body rates changed (gyroscopic coupling is in the model).
    let w = v.state().w_b;
    assert!((w[0] - 1.5).abs() + (w[1] + 1.2).abs() > 0.1, "{w:?}");
}
