//! Two runs with the same inputs (including gusty wind and a parameter change mid-flight) give
//! bitwise identical trajectories.

mod core_common;
use core_common::*;
use sitl::core::{Setpoint, SmcGains, SmcLaw, Vehicle, VehicleParams, Wind};

fn run(law: SmcLaw, seed: u64) -> Vec<u64> {
    let mut v = Vehicle::new(
        VehicleParams::default(),
        SmcGains {
            law,
            ..SmcGains::default()
        },
        [0.0; 3],
        0.4,
    )
    .unwrap();
    v.set_wind(Wind {
        mean_n: [2.0, -1.0, 0.0],
        gust_amplitude: 1.5,
        gust_period_s: 3.0,
        drag_coeff: 0.3,
        seed,
    });
    v.set_armed(true);
    let mut bits = Vec::new();
    for k in 0..6000 {
        let t = k as f64 * DT;
        let sp = Setpoint::hold(
            [(t * 0.7).sin(), 0.5 * t.min(2.0), -2.0 - 0.1 * t],
            0.4 + 0.2 * (t * 0.3).sin(),
        );
        if k == 3000 {
            v.set_params(VehicleParams {
                mass: 1.5,
                ..VehicleParams::default()
            })
            .unwrap();
        }
        v.step(DT, &sp);
        let s = v.state();
        for x in s
            .p_n
            .iter()
            .chain(&s.v_n)
            .chain(&s.euler)
            .chain(&s.w_b)
            .chain(&s.omega)
            .chain(&s.alpha)
        {
            bits.push(x.to_bits());
        }
    }
    bits
}

#[test]
fn bitwise_identical() {
    for law in [SmcLaw::Rotated, SmcLaw::Literal] {
        let (a, b) = (run(law, 99), run(law, 99));
        assert_eq!(a.len(), b.len());
        assert!(a == b, "{law:?}: trajectories differ");
    }
    // Different seeds do give different gusts (the check is not vacuous).
    assert!(run(SmcLaw::Rotated, 99) != run(SmcLaw::Rotated, 100));
}
