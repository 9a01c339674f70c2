//! A heterogeneous fleet (SIM_SPREAD): each vehicle's plant parameters drawn within +- spread
//! of nominal from its seed, deterministic, distinct per vehicle; the SMC (nominal model) still
//! hovers every one of them.

mod core_common;
use core_common::*;
use sitl::core::{Setpoint, SmcGains, VehicleParams};
use sitl::runtime::vehicle::spread_params;

#[test]
fn spread_draws_are_bounded_seeded_and_distinct() {
    let p = VehicleParams::default();
    assert_eq!(spread_params(&p, 0.0, 7), p);
    let a = spread_params(&p, 0.1, 7);
    assert_eq!(a, spread_params(&p, 0.1, 7));
    assert_ne!(a, spread_params(&p, 0.1, 8));
    let mut masses = Vec::new();
    for seed in 0..200 {
        let q = spread_params(&p, 0.1, seed);
        q.validate().unwrap();
        for (got, nominal) in [
            (q.mass, p.mass),
            (q.ix, p.ix),
            (q.k_t, p.k_t),
            (q.motor_tau, p.motor_tau),
            (q.servo_tau, p.servo_tau),
        ] {
            assert!(
                (got / nominal - 1.0).abs() <= 0.1 + 1e-12,
                "{got} vs {nominal}"
            );
        }
        // One factor for the whole inertia tensor: its ratios (and triangle inequality) stay.
        assert!((q.iz / q.ix - p.iz / p.ix).abs() < 1e-12);
        masses.push(q.mass / p.mass - 1.0);
    }
    // Uniform on [-0.1, 0.1]: mean 0, std 0.1 / sqrt(3) = 0.0577 (200 draws: +-15 %).
    let mean = masses.iter().sum::<f64>() / 200.0;
    let std = (masses.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / 200.0).sqrt();
    assert!(
        mean.abs() < 0.015 && (std / 0.0577 - 1.0).abs() < 0.15,
        "mean {mean} std {std}"
    );
}

#[test]
fn the_nominal_smc_hovers_every_drawn_plant() {
    let p = VehicleParams::default();
    let sp = Setpoint::hold([HOVER[0] + 1.0, HOVER[1], HOVER[2]], 0.0);
    let mut worst: f64 = 0.0;
    for seed in 0..10 {
        let mut v = hovering(SmcGains::default());
        v.set_plant_params(&spread_params(&p, 0.1, seed)).unwrap();
        let s = fly(&mut v, &sp, 8.0);
        let e = s.last().unwrap().p_n;
        let d =
            ((e[0] - sp.p_n[0]).powi(2) + (e[1] - sp.p_n[1]).powi(2) + (e[2] - sp.p_n[2]).powi(2))
                .sqrt();
        worst = worst.max(d);
    }
    // A 10 % mass error is a constant disturbance 0.1 g: offset phi d / (k lambda) = 3 cm.
    println!("10 vehicles at +-10 % spread, 1 m step: worst final error {worst:.4} m");
    assert!(worst < 0.05, "{worst}");
}
