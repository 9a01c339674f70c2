//! Hover allocation at Table I: U = [0, 0, -mg, 0, 0, 0] gives omega_i = 662.4 rad/s and
//! alpha_i = 2.775 deg, i.e. tan alpha = k_d/(k_t l0) (NI_THEORY §5.4), unsaturated.

use sitl::core::{Mixer, VehicleParams};

#[test]
fn hover_allocation_table_1() {
    let p = VehicleParams::default();
    let mx = Mixer::new(&p).unwrap();
    let a = mx.allocate(&[0.0, 0.0, -p.mass * p.gravity, 0.0, 0.0, 0.0]);
    let alpha_closed = (p.k_d / (p.k_t * p.l0)).atan();
    for i in 0..3 {
        assert!(
            (a.omega_cmd[i] - 662.4).abs() < 0.1,
            "omega_{i} = {}",
            a.omega_cmd[i]
        );
        assert!(
            (a.alpha_cmd[i].to_degrees() - 2.775).abs() < 0.01,
            "alpha_{i} = {}",
            a.alpha_cmd[i].to_degrees()
        );
        assert!((a.alpha_cmd[i] - alpha_closed).abs() < 1e-12);
    }
    assert!(!a.any_saturated());
}
