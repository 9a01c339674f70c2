//! Sensor noise perturbs only what the SMC measures: measured - state has the configured
//! standard deviations, the truth stays bounded near the setpoint, and the same seed
//! reproduces the same flight bitwise.

mod core_common;
use core_common::*;
use sitl::core::{SensorNoise, Setpoint, SmcGains};

const NOISE: SensorNoise = SensorNoise {
    pos_std_m: 0.01,
    vel_std_mps: 0.02,
    att_std_rad: 0.002,
    rate_std_radps: 0.005,
    seed: 7,
};

fn noisy_flight(seed: u64) -> (Vec<[f64; 12]>, Vec<[f64; 3]>) {
    let mut v = hovering(SmcGains::default());
    v.set_sensor_noise(SensorNoise { seed, ..NOISE }).unwrap();
    let sp = Setpoint::hold(HOVER, 0.0);
    let (mut err, mut truth) = (Vec::new(), Vec::new());
    for _ in 0..10_000 {
        v.step(DT, &sp);
        let (s, m) = (v.state(), v.measured());
        let mut e = [0.0; 12];
        for i in 0..3 {
            e[i] = m.p_n[i] - s.p_n[i];
            e[3 + i] = m.v_n[i] - s.v_n[i];
            e[6 + i] = m.euler[i] - s.euler[i];
            e[9 + i] = m.w_b[i] - s.w_b[i];
        }
        err.push(e);
        truth.push(s.p_n);
    }
    (err, truth)
}

#[test]
fn noise_statistics_and_bounded_truth() {
    let (err, truth) = noisy_flight(7);
    let n = err.len() as f64;
    let want = [
        NOISE.pos_std_m,
        NOISE.vel_std_mps,
        NOISE.att_std_rad,
        NOISE.rate_std_radps,
    ];
    for k in 0..12 {
        let mean = err.iter().map(|e| e[k]).sum::<f64>() / n;
        let std = (err.iter().map(|e| (e[k] - mean).powi(2)).sum::<f64>() / n).sqrt();
        let w = want[k / 3];
        // 10^4 samples: the sample std is within ~2 % of the true one, the mean within 4 sigma/sqrt(n).
        assert!(
            (std / w - 1.0).abs() < 0.05,
            "component {k}: std {std} vs {w}"
        );
        assert!(
            mean.abs() < 4.0 * w / n.sqrt(),
            "component {k}: mean {mean}"
        );
    }
    let worst = truth
        .iter()
        .map(|p| (0..3).map(|i| (p[i] - HOVER[i]).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    assert!(worst < 0.05 && worst > 0.0, "truth wandered {worst} m");
}

#[test]
fn same_seed_same_flight() {
    let a = noisy_flight(3);
    let b = noisy_flight(3);
    let bits = |x: &(Vec<[f64; 12]>, Vec<[f64; 3]>)| -> Vec<u64> {
        x.1.iter()
            .flatten()
            .chain(x.0.iter().flatten())
            .map(|v| v.to_bits())
            .collect()
    };
    assert_eq!(bits(&a), bits(&b));
    assert_ne!(bits(&a), bits(&noisy_flight(4)));
}
