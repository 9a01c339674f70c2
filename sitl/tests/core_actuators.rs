//! Actuator dynamics under RK4 at 1 kHz: a motor follows a speed step as 1 - e^(-t/tau), a tilt
//! servo slews at exactly its rate limit until the lag takes over, and ideal actuators (tau = 0)
//! jump (motor) or slew (servo) as documented.

use sitl::core::model::{
    quat_from_euler, rk4_step, ActuatorCmd, ExtForce, PlantConsts, PlantState,
};
use sitl::core::VehicleParams;

fn integrate(p: &VehicleParams, cmd: &ActuatorCmd, seconds: f64) -> PlantState {
    let k = PlantConsts::new(p, 1.0, 1.0);
    let dt = 1e-3;
    let mut x = PlantState {
        p_n: [0.0; 3],
        v_n: [0.0; 3],
        q_nb: quat_from_euler([0.0; 3]),
        w_b: [0.0; 3],
        omega: [0.0; 3],
        alpha: [0.0; 3],
    };
    for _ in 0..(seconds / dt).round() as usize {
        k.actuators.apply_ideal(&mut x.omega, &mut x.alpha, cmd, dt);
        x = rk4_step(&x, &k, cmd, &[ExtForce::default(); 3], dt);
    }
    x
}

#[test]
fn motor_first_order_lag() {
    let p = VehicleParams::default();
    let cmd = ActuatorCmd {
        omega: [600.0, 300.0, 900.0],
        alpha: [0.0; 3],
    };
    for t in [p.motor_tau, 3.0 * p.motor_tau] {
        let x = integrate(&p, &cmd, t);
        for i in 0..3 {
            let want = cmd.omega[i] * (1.0 - (-t / p.motor_tau).exp());
            assert!(
                (x.omega[i] - want).abs() < 1e-7 * cmd.omega[i],
                "t {t}: {} vs {want}",
                x.omega[i]
            );
        }
    }
}

#[test]
fn servo_rate_limit_then_lag() {
    let p = VehicleParams::default(); // tau 20 ms, 6 rad/s
    let cmd = ActuatorCmd {
        omega: [0.0; 3],
        alpha: [0.5, -0.5, 0.2],
    };
    // (0.5 - alpha)/tau > 6 rad/s until alpha = 0.5 - 0.12: a pure ramp for the first 50 ms.
    let x = integrate(&p, &cmd, 0.05);
    assert!(
        (x.alpha[0] - 0.3).abs() < 1e-12 && (x.alpha[1] + 0.3).abs() < 1e-12,
        "{:?}",
        x.alpha
    );
    // 0.2 rad: ramp to 0.08 rad (13.3 ms), then exponential toward 0.2.
    assert!(x.alpha[2] > 0.08 && x.alpha[2] < 0.2);
    let x = integrate(&p, &cmd, 1.0);
    for i in 0..3 {
        assert!((x.alpha[i] - cmd.alpha[i]).abs() < 1e-9, "{:?}", x.alpha);
    }
}

#[test]
fn ideal_actuators() {
    let p = VehicleParams {
        motor_tau: 0.0,
        servo_tau: 0.0,
        ..VehicleParams::default()
    };
    let cmd = ActuatorCmd {
        omega: [600.0; 3],
        alpha: [0.5; 3],
    };
    let x = integrate(&p, &cmd, 0.01);
    assert_eq!(x.omega, [600.0; 3]);
    assert!((x.alpha[0] - 0.06).abs() < 1e-12, "{:?}", x.alpha); // 6 rad/s * 10 ms
}
