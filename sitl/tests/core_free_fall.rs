//! Without thrust the vehicle falls at g: z = z0 + g t^2 / 2 and v = g t (RK4 is exact on
//! polynomials, so to 1e-9), with no lateral motion.

mod core_common;
use core_common::DT;
use sitl::core::{Setpoint, SmcGains, Vehicle, VehicleParams};

fn floating() -> Vehicle {
    let p = VehicleParams {
        ground_contact: false,
        ..VehicleParams::default()
    };
    Vehicle::new(p, SmcGains::default(), [0.0, 0.0, -100.0], 0.3).unwrap()
}

#[test]
fn falls_at_g() {
    let mut v = floating();
    let sp = Setpoint::default();
    for k in 1..=3000 {
        v.step(DT, &sp);
        let t = k as f64 * DT;
        let s = v.state();
        assert!(
            (s.p_n[2] - (-100.0 + 0.5 * 9.81 * t * t)).abs() < 1e-9,
            "t {t}: z {}",
            s.p_n[2]
        );
        assert!((s.v_n[2] - 9.81 * t).abs() < 1e-9);
        assert!((s.a_n[2] - 9.81).abs() < 1e-6);
        assert_eq!(s.omega, [0.0; 3]);
        assert!(s.p_n[0] == 0.0 && s.p_n[1] == 0.0);
    }
}
