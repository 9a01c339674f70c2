//! The onboard estimator against the truth: NEES consistency on a scripted flight (Monte
//! Carlo over seeds, 95 % chi-square bounds), RMS errors printed for `vision` and `gnss`,
//! delay compensation (100 ms position latency, estimate lag < 10 ms), determinism.

// Index loops over 3x3 matrices and aligned series read like the formulas.
#![allow(
    clippy::needless_range_loop,
    reason = "axis and matrix indices read like the paper's equations"
)]

mod core_common;
use core_common::*;
use sitl::core::estimator::attitude_error;
use sitl::core::{EstimatorParams, Profile, SensorParams, Setpoint, SmcGains, Vehicle};

/// The scripted flight: hover, 1 m north, 1 m east, 1 m up, yaw 0.6 rad, back (setpoint at t).
fn script(t: f64) -> Setpoint {
    let [x, y, z] = HOVER;
    match t {
        t if t < 3.0 => Setpoint::hold(HOVER, 0.0),
        t if t < 7.0 => Setpoint::hold([x + 1.0, y, z], 0.0),
        t if t < 11.0 => Setpoint::hold([x + 1.0, y + 1.0, z], 0.0),
        t if t < 15.0 => Setpoint::hold([x + 1.0, y + 1.0, z - 1.0], 0.6),
        _ => Setpoint::hold(HOVER, 0.0),
    }
}

fn inv3(m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let c = |i: usize, j: usize| {
        let (a, b) = ((i + 1) % 3, (i + 2) % 3);
        let (d, e) = ((j + 1) % 3, (j + 2) % 3);
        m[a][d] * m[b][e] - m[a][e] * m[b][d]
    };
    let det = m[0][0] * c(0, 0) + m[0][1] * c(0, 1) + m[0][2] * c(0, 2);
    let mut o = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            o[j][i] = c(i, j) / det;
        }
    }
    o
}

fn quad(m: &[[f64; 3]; 3], e: [f64; 3]) -> f64 {
    let mi = inv3(m);
    (0..3)
        .map(|i| (0..3).map(|j| e[i] * mi[i][j] * e[j]).sum::<f64>())
        .sum()
}

/// Chi-square quantile by Wilson-Hilferty (within 0.1 % of the tables at these dof:
/// chi2(60): 40.48 at 2.5 %, 83.30 at 97.5 %).
fn chi2_quantile(k: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

struct Run {
    /// NEES of position and attitude at each check time (delayed horizon vs the truth then).
    nees: Vec<(f64, f64)>,
    /// NEES of the horizontal position (2 dof) and of the height (1 dof) at the same times.
    nees_hv: Vec<(f64, f64)>,
    /// Output-predictor errors at every step: position (m) and attitude (rad) norms.
    pos_err: Vec<f64>,
    att_err: Vec<f64>,
}

fn fly_scripted(profile: Profile, seed: u64, seconds: f64) -> Run {
    let mut v = hovering(SmcGains::default());
    v.set_profile(profile, seed).unwrap();
    let n = (seconds / DT).round() as usize;
    let mut truth = Vec::with_capacity(n + 1);
    truth.push((v.state().p_n, v.quaternion()));
    let mut run = Run {
        nees: Vec::new(),
        nees_hv: Vec::new(),
        pos_err: Vec::with_capacity(n),
        att_err: Vec::with_capacity(n),
    };
    for k in 1..=n {
        let t = k as f64 * DT;
        v.step(DT, &script(t));
        truth.push((v.state().p_n, v.quaternion()));
        let m = v.measured();
        let e: Vec<f64> = (0..3).map(|i| m.p_n[i] - v.state().p_n[i]).collect();
        run.pos_err
            .push(e.iter().map(|x| x * x).sum::<f64>().sqrt());
        let th = attitude_error(&v.quaternion(), &v.measured_quaternion());
        run.att_err
            .push(th.iter().map(|x| x * x).sum::<f64>().sqrt());
        if k % 500 == 0 && t >= 1.0 {
            let est = v.estimator().unwrap();
            let d = est.delayed();
            let kd = (d.t / DT).round() as usize;
            let (tp, tq) = truth[kd];
            let (pp, pa) = est.cov_blocks();
            let ep = [tp[0] - d.p_n[0], tp[1] - d.p_n[1], tp[2] - d.p_n[2]];
            let ea = attitude_error(&tq, &d.q_nb);
            run.nees.push((quad(&pp, ep), quad(&pa, ea)));
            let det = pp[0][0] * pp[1][1] - pp[0][1] * pp[1][0];
            let h = (pp[1][1] * ep[0] * ep[0] - 2.0 * pp[0][1] * ep[0] * ep[1]
                + pp[0][0] * ep[1] * ep[1])
                / det;
            run.nees_hv.push((h, ep[2] * ep[2] / pp[2][2]));
        }
    }
    run
}

/// ANEES of position and attitude over `M` seeded runs of the scripted flight: (bounds, mean
/// position, mean attitude, check times inside for each, check times).
fn anees(profile: Profile) -> ((f64, f64), f64, f64, usize, usize, usize) {
    const M: usize = 20;
    let runs: Vec<Run> = (0..M as u64)
        .map(|s| fly_scripted(profile, 500 + s, 20.0))
        .collect();
    let k = runs[0].nees.len();
    let dof = 3.0 * M as f64;
    let (lo, hi) = (
        chi2_quantile(dof, -1.959_964) / M as f64,
        chi2_quantile(dof, 1.959_964) / M as f64,
    );
    let (mut inside_p, mut inside_a) = (0, 0);
    let (mut mean_p, mut mean_a) = (0.0, 0.0);
    for j in 0..k {
        let ap = runs.iter().map(|r| r.nees[j].0).sum::<f64>() / M as f64;
        let aa = runs.iter().map(|r| r.nees[j].1).sum::<f64>() / M as f64;
        inside_p += usize::from((lo..=hi).contains(&ap));
        inside_a += usize::from((lo..=hi).contains(&aa));
        mean_p += ap / k as f64;
        mean_a += aa / k as f64;
    }
    println!(
        "{}: ANEES bounds (95 %, {M} runs x 3 dof): [{lo:.3}, {hi:.3}]",
        profile.name()
    );
    println!(
        "{}: position: mean ANEES {mean_p:.3}, {inside_p}/{k} check times inside",
        profile.name()
    );
    println!(
        "{}: attitude: mean ANEES {mean_a:.3}, {inside_a}/{k} check times inside",
        profile.name()
    );
    ((lo, hi), mean_p, mean_a, inside_p, inside_a, k)
}

#[test]
fn nees_of_position_and_attitude_within_95_percent_bounds() {
    // Vision: the motion capture is the height reference, the baro fused with its offset
    // estimated.
    let ((lo, hi), mean_p, mean_a, inside_p, inside_a, k) = anees(Profile::Vision);
    // 95 % bounds: about 1 check time in 20 falls outside for a consistent filter.
    assert!(
        inside_p as f64 >= 0.85 * k as f64,
        "position NEES inside at {inside_p}/{k}"
    );
    assert!(
        inside_a as f64 >= 0.85 * k as f64,
        "attitude NEES inside at {inside_a}/{k}"
    );
    assert!((lo..=hi).contains(&mean_p) && (lo..=hi).contains(&mean_a));
}

#[test]
fn nees_with_the_baro_height_reference_gnss() {
    // Attitude (3 dof) and horizontal position (2 dof) must be consistent. The height is
    // reported: the filter takes the reference baro as unbiased white noise (as EKF2, which
    // covers the drift with EKF2_BARO_NOISE = 3.5 m), so its drift (SIM_BARO_DRIFT, 2.2 cm
    // after 20 s) makes the height overconfident (docs/sensors.md).
    const M: usize = 20;
    let runs: Vec<Run> = (0..M as u64)
        .map(|s| fly_scripted(Profile::Gnss, 500 + s, 20.0))
        .collect();
    let k = runs[0].nees.len();
    let bounds = |dof: f64| {
        let d = dof * M as f64;
        (
            chi2_quantile(d, -1.959_964) / M as f64,
            chi2_quantile(d, 1.959_964) / M as f64,
        )
    };
    let (b2, b3, b1) = (bounds(2.0), bounds(3.0), bounds(1.0));
    let mut inside = [0usize; 2];
    let mut mean = [0.0; 3];
    for j in 0..k {
        let h = runs.iter().map(|r| r.nees_hv[j].0).sum::<f64>() / M as f64;
        let v = runs.iter().map(|r| r.nees_hv[j].1).sum::<f64>() / M as f64;
        let a = runs.iter().map(|r| r.nees[j].1).sum::<f64>() / M as f64;
        inside[0] += usize::from((b2.0..=b2.1).contains(&h));
        inside[1] += usize::from((b3.0..=b3.1).contains(&a));
        mean[0] += h / k as f64;
        mean[1] += a / k as f64;
        mean[2] += v / k as f64;
    }
    println!(
        "gnss, baro height reference: horizontal position mean ANEES {:.3} (bounds [{:.3}, {:.3}], {}/{k} inside), attitude {:.3} ([{:.3}, {:.3}], {}/{k}), height {:.3} (1 dof, bounds [{:.3}, {:.3}]: overconfident by the unmodelled baro drift)",
        mean[0], b2.0, b2.1, inside[0], mean[1], b3.0, b3.1, inside[1], mean[2], b1.0, b1.1
    );
    assert!(inside[0] as f64 >= 0.85 * k as f64 && (b2.0..=b2.1).contains(&mean[0]));
    assert!(inside[1] as f64 >= 0.85 * k as f64 && (b3.0..=b3.1).contains(&mean[1]));
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn rms_estimation_error_vision_and_gnss() {
    for (profile, pos_bound, att_bound) in
        [(Profile::Vision, 0.005, 0.01), (Profile::Gnss, 1.0, 0.02)]
    {
        let r = fly_scripted(profile, 3, 20.0);
        let (pe, ae) = (rms(&r.pos_err[1000..]), rms(&r.att_err[1000..]));
        let pmax = r.pos_err[1000..].iter().cloned().fold(0.0, f64::max);
        println!(
            "{}: estimate vs truth over the scripted flight: position RMS {:.4} m (max {:.4} m), attitude RMS {:.5} rad",
            profile.name(),
            pe,
            pmax,
            ae
        );
        assert!(
            pe.is_finite() && pe < pos_bound && ae < att_bound,
            "{}: {pe} m, {ae} rad",
            profile.name()
        );
    }
}

/// The lag (s) that best aligns the estimate with the delayed truth: argmin over tau of
/// sum |p_est(t) - p_true(t - tau)|^2, tau in 1 ms steps over [-50, 400] ms.
fn best_lag(est: &[[f64; 3]], truth: &[[f64; 3]]) -> f64 {
    let mut best = (f64::INFINITY, 0i64);
    for lag in -50i64..=400 {
        let mut s = 0.0;
        for k in 500..est.len() - 60 {
            let kt = (k as i64 - lag) as usize;
            s += (0..3)
                .map(|i| (est[k][i] - truth[kt][i]).powi(2))
                .sum::<f64>();
        }
        if s < best.0 {
            best = (s, lag);
        }
    }
    best.1 as f64 * DT
}

/// (lag of the estimate, RMS of estimate - truth) on the circle.
fn circle_lag(assumed_delay: f64) -> (f64, f64) {
    let mut v: Vehicle = hovering(SmcGains::default());
    let s = SensorParams {
        pos_delay_s: 0.1,
        seed: 21,
        ..SensorParams::for_profile(Profile::Vision)
    };
    let e = EstimatorParams {
        pos_delay_s: assumed_delay,
        ..EstimatorParams::matched(&s, 0.01)
    };
    v.set_onboard(Profile::Vision, s, e).unwrap();
    // A 1 m radius circle at 1 rad/s: 1 m/s, so 10 ms of lag is 1 cm.
    let (mut est, mut truth) = (Vec::new(), Vec::new());
    for k in 1..=12_000 {
        let t = k as f64 * DT;
        let (s, c) = t.sin_cos();
        let sp = Setpoint {
            p_n: [HOVER[0] + c, HOVER[1] + s, HOVER[2]],
            v_ff_n: [-s, c, 0.0],
            a_ff_n: [-c, -s, 0.0],
            ..Setpoint::hold(HOVER, 0.0)
        };
        v.step(DT, &sp);
        est.push(v.measured().p_n);
        truth.push(v.state().p_n);
    }
    let err: Vec<f64> = est[2000..]
        .iter()
        .zip(&truth[2000..])
        .map(|(a, b)| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt())
        .collect();
    (best_lag(&est[2000..], &truth[2000..]), rms(&err))
}

#[test]
fn delay_compensation_100_ms_latency_lag_under_10_ms() {
    let (lag, err) = circle_lag(0.1);
    let (naive, naive_err) = circle_lag(0.0);
    println!(
        "100 ms position latency, 1 m/s circle: estimate lags truth by {:.1} ms (RMS error {:.4} m) with EKF2_EV_DELAY = 100 ms; with EKF2_EV_DELAY = 0 the best alignment is {} (RMS {:.4} m: stale fixes fail the gate, the estimate dead-reckons and is reset)",
        lag * 1e3,
        err,
        if naive >= 0.3995 { ">= 400 ms (none in the search range)".to_string() } else { format!("{:.1} ms", naive * 1e3) },
        naive_err
    );
    assert!(lag.abs() < 0.010, "compensated lag {lag} s");
    assert!(
        naive > 0.05 && naive_err > 10.0 * err,
        "uncompensated: lag {naive} s, RMS {naive_err} m"
    );
}

#[test]
fn same_seed_same_estimate() {
    let a = fly_scripted(Profile::Gnss, 8, 3.0);
    let b = fly_scripted(Profile::Gnss, 8, 3.0);
    let bits = |r: &Run| {
        r.pos_err
            .iter()
            .chain(&r.att_err)
            .map(|x| x.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&a), bits(&b));
    assert_ne!(bits(&a), bits(&fly_scripted(Profile::Gnss, 9, 3.0)));
}

#[test]
fn a_non_finite_imu_sample_is_reported_as_divergence() {
    use sitl::core::sensors::ImuSample;
    use sitl::core::{Estimator, NavState};
    let s = SensorParams::for_profile(Profile::Vision);
    let truth = NavState {
        t: 0.0,
        p_n: HOVER,
        v_n: [0.0; 3],
        q_nb: [1.0, 0.0, 0.0, 0.0],
        gyro_bias: [0.0; 3],
        accel_bias: [0.0; 3],
    };
    let mut e = Estimator::new(EstimatorParams::matched(&s, 0.01), &truth, 9.81).unwrap();
    for k in 1..=50 {
        e.imu_sample(&ImuSample {
            t: k as f64 * DT,
            dt: DT,
            gyro: [0.0; 3],
            accel: [0.0, 0.0, -9.81],
        });
    }
    assert!(e.status().healthy);
    for k in 51..=70 {
        e.imu_sample(&ImuSample {
            t: k as f64 * DT,
            dt: DT,
            gyro: [f64::NAN, 0.0, 0.0],
            accel: [0.0, 0.0, -9.81],
        });
    }
    assert!(!e.status().healthy);
}
