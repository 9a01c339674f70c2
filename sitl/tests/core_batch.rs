//! The batched step (`sitl::core::batch`) against the scalar reference `Vehicle::step`: one
//! batch of vehicles in different states and with different per-lane parameters flies 10 s
//! (10,000 steps at 1 kHz) beside scalar copies of the same vehicles, on every kernel entry the
//! CPU has (AVX-512 at 8 lanes, AVX2 at 4, and the generic 4-lane one). The contract is bit-identical results
//! (tolerance 0: the batch keeps the scalar's operation order, see the module doc), so every
//! published field is compared by its bits at every step and the largest deviation printed.

use sitl::core::batch::{detected_path, Batch, SimdPath};
use sitl::core::{
    ActuatorFaults, Profile, SensorNoise, Setpoint, SmcGains, SmcLaw, Turbulence, Vehicle,
    VehicleParams, Wind,
};

const DT: f64 = 1e-3;
const STEPS: usize = 10_000;

/// The fleet: name, vehicle, and the setpoint it flies at sim time t.
type Case = (&'static str, Vehicle, fn(usize, f64) -> Setpoint);

fn hover_at(i: usize) -> [f64; 3] {
    [3.0 * i as f64, -(i as f64), -2.0]
}

fn fleet() -> Vec<Case> {
    let g = SmcGains::default();
    let p = VehicleParams::default();
    let hov = |i: usize, p: &VehicleParams, g: &SmcGains| {
        Vehicle::new_hovering(p.clone(), g.clone(), hover_at(i), 0.1 * i as f64).unwrap()
    };
    let mut out: Vec<Case> = Vec::new();
    // 0: hover hold.
    out.push(("hover", hov(0, &p, &g), |i, _| {
        Setpoint::hold(hover_at(i), 0.0)
    }));
    // 1: an aggressive step, 4 m and 2.5 rad of yaw at t = 0.5 s.
    out.push(("aggressive step", hov(1, &p, &g), |i, t| {
        let h = hover_at(i);
        if t < 0.5 {
            Setpoint::hold(h, 0.1)
        } else {
            Setpoint::hold([h[0] + 4.0, h[1] - 3.0, h[2] - 2.0], 2.5)
        }
    }));
    // 2: saturation: stiff gains and a 30 m step with feed-forward the tilt limits cannot give.
    let stiff = SmcGains {
        lambda: [6.0, 6.0, 6.0, 8.0, 8.0, 8.0],
        k: [40.0, 40.0, 40.0, 40.0, 40.0, 40.0],
        phi: [0.05; 6],
        law: SmcLaw::Rotated,
    };
    out.push(("saturation", hov(2, &p, &stiff), |i, t| {
        let h = hover_at(i);
        Setpoint {
            a_ff_n: [8.0 * (3.0 * t).sin(), 6.0, -3.0],
            ..Setpoint::hold([h[0] + 30.0, h[1], h[2] - 10.0], -2.0)
        }
    }));
    // 3: on the ground, disarmed.
    out.push((
        "ground disarmed",
        Vehicle::new(p.clone(), g.clone(), [0.0, 5.0, 0.0], 0.3).unwrap(),
        |_, _| Setpoint::hold([0.0, 5.0, 0.0], 0.3),
    ));
    // 4: on the ground, armed, taking off at 2 s and landing at 6 s.
    let mut v = Vehicle::new(p.clone(), g.clone(), [2.0, 5.0, 0.0], -0.4).unwrap();
    v.set_armed(true);
    out.push(("ground take-off", v, |_, t| {
        let z = if (2.0..6.0).contains(&t) { -1.5 } else { 0.5 };
        Setpoint::hold([2.0, 5.0, z], -0.4)
    }));
    // 5: wind with gusts and Dryden turbulence.
    let mut v = hov(5, &p, &g);
    v.set_wind(Wind {
        mean_n: [3.0, -1.0, 0.2],
        gust_amplitude: 2.0,
        gust_period_s: 3.0,
        drag_coeff: 0.4,
        seed: 11,
    });
    v.set_turbulence(&Turbulence {
        w20: 8.0,
        altitude_m: 10.0,
        airspeed: 3.0,
        heading: 0.5,
        seed: 5,
    })
    .unwrap();
    out.push(("wind + turbulence", v, |i, t| {
        Setpoint::hold(hover_at(i), 0.2 * t)
    }));
    // 6: a rotor fault at 1 s detected 0.3 s later, and a tilt servo stuck at 3 s.
    let mut v = hov(6, &p, &g);
    v.set_actuator_faults(ActuatorFaults {
        rotor_eff: [0.75, 1.0, 0.9],
        tilt_stuck: [None, None, None],
        from_t: 1.0,
        detected_after_s: Some(0.3),
    })
    .unwrap();
    out.push(("rotor fault", v, |i, _| Setpoint::hold(hover_at(i), 0.0)));
    let mut v = hov(7, &p, &g);
    v.set_actuator_faults(ActuatorFaults {
        rotor_eff: [1.0; 3],
        tilt_stuck: [None, Some(0.05), None],
        from_t: 3.0,
        detected_after_s: None,
    })
    .unwrap();
    out.push(("stuck tilt", v, |i, t| {
        let h = hover_at(i);
        Setpoint::hold([h[0] + (t * 0.7).sin(), h[1], h[2]], 0.0)
    }));
    // 8: spread plant parameters (heavier, other k_t, slower lags) and the Literal law.
    let spread = VehicleParams {
        mass: p.mass * 1.2,
        k_t: p.k_t * 0.93,
        motor_tau: p.motor_tau * 1.5,
        servo_tau: p.servo_tau * 0.7,
        ix: p.ix * 1.1,
        ..p.clone()
    };
    let lit = SmcGains {
        law: SmcLaw::Literal,
        ..g.clone()
    };
    let mut v = hov(8, &p, &lit);
    v.set_plant_params(&spread).unwrap();
    out.push(("spread + literal", v, |i, t| {
        let h = hover_at(i);
        // A yaw sweep through the Literal law's singularity guard.
        Setpoint::hold([h[0] + 1.0, h[1], h[2]], 0.4 * t)
    }));
    // 9: ideal actuators (no lag), a mass mismatch, a tilted start.
    let ideal = VehicleParams {
        motor_tau: 0.0,
        servo_tau: 0.0,
        ..p.clone()
    };
    let mut v = hov(9, &ideal, &g);
    v.set_plant_mismatch(1.15, 0.9).unwrap();
    let mut s = *v.state();
    s.euler = [0.4, -0.3, 1.0];
    s.w_b = [1.0, -0.5, 0.3];
    s.on_ground = false;
    v.set_state(&s).unwrap();
    out.push(("ideal actuators + tilted start", v, |i, _| {
        Setpoint::hold(hover_at(i), 0.0)
    }));
    // 10: measurement noise (the SMC's trig from libm of the noisy angles).
    let mut v = hov(10, &p, &g);
    v.set_sensor_noise(SensorNoise {
        pos_std_m: 0.02,
        vel_std_mps: 0.05,
        att_std_rad: 0.01,
        rate_std_radps: 0.02,
        seed: 3,
    })
    .unwrap();
    out.push(("sensor noise", v, |i, _| Setpoint::hold(hover_at(i), 0.0)));
    // 11: the vision profile (sensors + estimator per lane, scalar code).
    let mut v = hov(11, &p, &g);
    v.set_profile(Profile::Vision, 42).unwrap();
    out.push(("vision profile", v, |i, t| {
        let h = hover_at(i);
        Setpoint::hold([h[0] + (0.5 * t).sin(), h[1], h[2]], 0.0)
    }));
    // 12: a setpoint with a NaN every 1000 steps (rejected, counted), then a tail vehicle.
    out.push(("non-finite setpoints", hov(12, &p, &g), |i, t| {
        let mut s = Setpoint::hold(hover_at(i), 0.5);
        if ((t * 1e3).round() as usize) % 1000 == 7 {
            s.p_n[0] = f64::NAN;
        }
        s
    }));
    out
}

fn bits_equal(name: &str, k: usize, a: &Vehicle, b: &Vehicle, max_dev: &mut f64) -> bool {
    let (sa, sb) = (a.state(), b.state());
    let fa: Vec<f64> = [sa.p_n, sa.v_n, sa.a_n, sa.euler, sa.w_b, sa.omega, sa.alpha]
        .concat()
        .into_iter()
        .chain(a.quaternion())
        .chain(a.allocation().u_achieved)
        .chain(a.allocation().u_demanded)
        .chain([a.allocation().achieved_fraction, sa.t])
        .chain(a.measured().p_n)
        .chain(a.measured().euler)
        .collect();
    let fb: Vec<f64> = [sb.p_n, sb.v_n, sb.a_n, sb.euler, sb.w_b, sb.omega, sb.alpha]
        .concat()
        .into_iter()
        .chain(b.quaternion())
        .chain(b.allocation().u_achieved)
        .chain(b.allocation().u_demanded)
        .chain([b.allocation().achieved_fraction, sb.t])
        .chain(b.measured().p_n)
        .chain(b.measured().euler)
        .collect();
    let mut same = true;
    for (x, y) in fa.iter().zip(&fb) {
        if x.to_bits() != y.to_bits() {
            same = false;
            *max_dev = max_dev.max((x - y).abs());
        }
    }
    let flags_same = sa.on_ground == sb.on_ground
        && a.allocation().saturated == b.allocation().saturated
        && a.literal_fallback() == b.literal_fallback()
        && a.rejected_setpoints() == b.rejected_setpoints();
    if !(same && flags_same) {
        eprintln!("{name}: first difference at step {k}: {sa:?} vs {sb:?}");
    }
    same && flags_same
}

fn run(path: SimdPath) {
    let cases = fleet();
    let names: Vec<&str> = cases.iter().map(|c| c.0).collect();
    let sp_of: Vec<fn(usize, f64) -> Setpoint> = cases.iter().map(|c| c.2).collect();
    let mut batch_v: Vec<Vehicle> = cases.iter().map(|c| c.1.clone()).collect();
    let mut scalar_v: Vec<Vehicle> = cases.into_iter().map(|c| c.1).collect();
    let mut batch = Batch::with_path(path);
    let mut max_dev = 0.0f64;
    let mut seen = [false; 4];
    for k in 0..STEPS {
        let t = k as f64 * DT;
        let sps: Vec<Setpoint> = sp_of.iter().enumerate().map(|(i, f)| f(i, t)).collect();
        batch.step(&mut batch_v, &sps, DT);
        for (v, s) in scalar_v.iter_mut().zip(&sps) {
            v.step(DT, s);
        }
        for i in 0..batch_v.len() {
            assert!(
                bits_equal(names[i], k, &batch_v[i], &scalar_v[i], &mut max_dev),
                "{}: batch ({}) and scalar differ at step {k} (max deviation so far {max_dev:e})",
                names[i],
                batch.path().name()
            );
        }
        // The states the cases are meant to reach, so the comparison covers them.
        seen[0] |= batch_v[2].allocation().any_saturated();
        seen[1] |= batch_v[4].state().on_ground && batch_v[4].armed();
        seen[2] |= batch_v[8].literal_fallback();
        seen[3] |= batch_v[12].rejected_setpoints() > 0;
    }
    println!(
        "core_batch: {} vehicles x {STEPS} steps, path {}: max deviation from the scalar step {max_dev:e} (bit-identical: {})",
        batch_v.len(),
        batch.path().name(),
        max_dev == 0.0
    );
    assert_eq!(
        seen, [true; 4],
        "saturation, ground, Literal fallback, rejected setpoint"
    );
    assert!(!batch_v[4].state().on_ground || batch_v[4].state().p_n[2] >= -0.02);
    assert!(
        batch_v[3].state().on_ground,
        "the disarmed vehicle stays on the ground"
    );
    assert!(
        batch_v[1].state().p_n[0] > hover_at(1)[0] + 3.0,
        "the step was flown"
    );
}

/// Runs the comparison on `path`, or says why not (a CPU without it).
fn run_if_supported(path: SimdPath) {
    if path.supported() {
        run(path);
    } else {
        println!(
            "core_batch: this CPU lacks {}; the detected path is {}",
            path.name(),
            detected_path().name()
        );
    }
}

#[test]
fn batch_matches_scalar_bit_for_bit_on_the_avx512_path() {
    run_if_supported(SimdPath::Avx512);
}

#[test]
fn batch_matches_scalar_bit_for_bit_on_the_avx2_path() {
    run_if_supported(SimdPath::Avx2);
}

#[test]
fn batch_matches_scalar_bit_for_bit_on_the_generic_path() {
    run(SimdPath::Generic);
}

#[test]
fn every_path_the_cpu_has_is_a_batch_path() {
    let all = SimdPath::all_supported();
    assert_eq!(all[0], detected_path(), "the widest first");
    assert!(all.contains(&SimdPath::Generic));
    for p in all {
        assert_eq!(Batch::with_path(p).path(), p);
        assert_eq!(SimdPath::parse(p.name()), Some(p));
    }
}

/// Fleets of every length up to three chunks plus one, on every path: a last chunk of at least
/// half the lanes fills the others with vehicles of its own, a smaller one is stepped by the
/// scalar step, and either way every vehicle flies the scalar bits.
#[test]
fn partial_chunks_match_scalar_on_every_path() {
    let p = VehicleParams::default();
    for path in SimdPath::all_supported() {
        for n in 1..=3 * path.lanes() + 1 {
            let mk = |i: usize| {
                Vehicle::new_hovering(p.clone(), SmcGains::default(), hover_at(i), 0.0).unwrap()
            };
            let mut a: Vec<Vehicle> = (0..n).map(mk).collect();
            let mut b = a.clone();
            let sps: Vec<Setpoint> = (0..n)
                .map(|i| Setpoint::hold([hover_at(i)[0] + 1.0, 0.5, -3.0], 0.3))
                .collect();
            let mut batch = Batch::with_path(path);
            for _ in 0..200 {
                batch.step(&mut a, &sps, DT);
                for (v, s) in b.iter_mut().zip(&sps) {
                    v.step(DT, s);
                }
            }
            for (i, (x, y)) in a.iter().zip(&b).enumerate() {
                assert_eq!(x.state(), y.state(), "{} n={n} vehicle {i}", path.name());
                assert_eq!(x.quaternion(), y.quaternion());
                assert_eq!(x.allocation(), y.allocation());
            }
        }
    }
}

#[test]
fn batch_splits_long_steps_and_ignores_bad_dt_as_the_scalar() {
    let p = VehicleParams::default();
    let mk =
        |i: usize| Vehicle::new_hovering(p.clone(), SmcGains::default(), hover_at(i), 0.0).unwrap();
    let sps: Vec<Setpoint> = (0..9)
        .map(|i| Setpoint::hold([hover_at(i)[0] + 1.0, 0.0, -3.0], 0.3))
        .collect();
    for path in SimdPath::all_supported() {
        let mut a: Vec<Vehicle> = (0..9).map(mk).collect();
        let mut b = a.clone();
        let mut batch = Batch::with_path(path);
        for dt in [0.05, f64::NAN, -1.0, 0.0, 0.013, 0.02] {
            for _ in 0..20 {
                batch.step(&mut a, &sps, dt);
                for (v, s) in b.iter_mut().zip(&sps) {
                    v.step(dt, s);
                }
            }
        }
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.state(), y.state());
            assert_eq!(x.quaternion(), y.quaternion());
        }
    }
}
