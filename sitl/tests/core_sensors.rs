//! Sensor statistics over 60 s of hover: the noise densities, bias random walks, turn-on
//! biases, rates and latencies measured from the sensor stream (minus the truth) match the
//! parameters within 10 %.
//!
//! Estimators used (IEEE Std 952 conventions): white-noise density N = std(e_k - e_{k-1}) *
//! sqrt(dt / 2) (the first difference removes the slow bias); bias random walk B from the
//! block means m_j of blocks of tau seconds, E[(m_{j+1} - m_j)^2] = 2 B^2 tau / 3 + 2 N^2 / tau
//! (twice the Allan variance of white noise plus random walk), with the white term subtracted.

mod core_common;
use core_common::*;
use sitl::core::model::{mat_vec, rotation_eb};
use sitl::core::sensors::{SensorFrame, Truth};
use sitl::core::{Profile, SensorParams, Sensors, Setpoint, SmcGains};

const G: f64 = 9.81;

/// 60 s of hover flown on the vision estimate: the truth at every step.
fn hover_truth() -> Vec<(Truth, [f64; 3])> {
    let mut v = hovering(SmcGains::default());
    v.set_profile(Profile::Vision, 11).unwrap();
    let sp = Setpoint::hold(HOVER, 0.0);
    let mut out = Vec::with_capacity(60_000);
    for _ in 0..60_000 {
        v.step(DT, &sp);
        let s = v.state();
        out.push((
            Truth {
                t: s.t,
                p_n: s.p_n,
                v_n: s.v_n,
                a_n: s.a_n,
                q_nb: v.quaternion(),
                w_b: s.w_b,
            },
            s.euler,
        ));
    }
    out
}

/// The sensor stream of one suite over the trace.
fn stream(p: &SensorParams, trace: &[(Truth, [f64; 3])], steps: usize) -> Vec<SensorFrame> {
    let mut s = Sensors::new(p.clone(), 0.0).unwrap();
    trace
        .iter()
        .take(steps)
        .map(|(x, _)| s.sample(x, DT, G))
        .collect()
}

/// IMU errors (measured - truth) per step: [gyro xyz, accel xyz].
fn imu_errors(frames: &[SensorFrame], trace: &[(Truth, [f64; 3])]) -> Vec<[f64; 6]> {
    frames
        .iter()
        .zip(trace)
        .map(|(f, (x, eta))| {
            // Specific force in the body from the Euler angles (an independent path from the
            // sensor's quaternion rotation).
            let fb = mat_vec(&rotation_eb(*eta), [x.a_n[0], x.a_n[1], x.a_n[2] - G]);
            let mut e = [0.0; 6];
            for i in 0..3 {
                e[i] = f.imu.gyro[i] - x.w_b[i];
                e[3 + i] = f.imu.accel[i] - fb[i];
            }
            e
        })
        .collect()
}

fn white_density(e: &[f64], dt: f64) -> f64 {
    let d: Vec<f64> = e.windows(2).map(|w| w[1] - w[0]).collect();
    let var = d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64;
    (var * dt / 2.0).sqrt()
}

/// Sum of squared block-mean differences and their count, for blocks of `n` samples.
fn block_diffs(e: &[f64], n: usize) -> (f64, usize) {
    let means: Vec<f64> = e
        .chunks_exact(n)
        .map(|c| c.iter().sum::<f64>() / n as f64)
        .collect();
    let d: Vec<f64> = means.windows(2).map(|w| w[1] - w[0]).collect();
    (d.iter().map(|x| x * x).sum(), d.len())
}

fn within(name: &str, got: f64, want: f64, tol: f64) {
    println!(
        "{name}: measured {got:.4e}, parameter {want:.4e} ({:+.1} %)",
        100.0 * (got / want - 1.0)
    );
    assert!((got / want - 1.0).abs() < tol, "{name}: {got} vs {want}");
}

#[test]
fn imu_noise_density_and_bias_random_walk_match_the_parameters() {
    let trace = hover_truth();
    let base = SensorParams::for_profile(Profile::Vision);
    // White-noise density from one suite's 60 s.
    let f = stream(
        &SensorParams {
            seed: 1,
            ..base.clone()
        },
        &trace,
        trace.len(),
    );
    let e = imu_errors(&f, &trace);
    let col = |k: usize| e.iter().map(|r| r[k]).collect::<Vec<f64>>();
    let mut ng = 0.0;
    let mut na = 0.0;
    for i in 0..3 {
        ng += white_density(&col(i), DT) / 3.0;
        na += white_density(&col(3 + i), DT) / 3.0;
    }
    within(
        "gyro noise density (rad/s/sqrt(Hz))",
        ng,
        base.gyro_noise,
        0.10,
    );
    within(
        "accel noise density (m/s^2/sqrt(Hz))",
        na,
        base.accel_noise,
        0.10,
    );

    // Bias random walk: 40 suites over the same 60 s, blocks of 5 s.
    let tau = 5.0;
    let n = (tau / DT) as usize;
    let (mut sg, mut sa, mut cnt) = (0.0, 0.0, 0usize);
    for seed in 100..140 {
        let f = stream(
            &SensorParams {
                seed,
                ..base.clone()
            },
            &trace,
            trace.len(),
        );
        let e = imu_errors(&f, &trace);
        for i in 0..3 {
            let (s, c) = block_diffs(&e.iter().map(|r| r[i]).collect::<Vec<_>>(), n);
            let (s2, _) = block_diffs(&e.iter().map(|r| r[3 + i]).collect::<Vec<_>>(), n);
            sg += s;
            sa += s2;
            cnt += c;
        }
    }
    let rw = |ms: f64, nd: f64| ((ms - 2.0 * nd * nd / tau) * 3.0 / (2.0 * tau)).sqrt();
    within(
        "gyro bias random walk (rad/s^2/sqrt(Hz))",
        rw(sg / cnt as f64, ng),
        base.gyro_bias_rw,
        0.10,
    );
    within(
        "accel bias random walk (m/s^3/sqrt(Hz))",
        rw(sa / cnt as f64, na),
        base.accel_bias_rw,
        0.10,
    );
}

#[test]
fn turn_on_bias_spread_matches_the_parameters() {
    let trace = hover_truth();
    let base = SensorParams::for_profile(Profile::Vision);
    // The mean error over the first 0.1 s is the turn-on bias (white noise averages to 1/30
    // of it, the walk is 1e-5 rad/s): 300 suites x 3 axes.
    let (mut sg, mut sa, mut k) = (0.0, 0.0, 0.0);
    for seed in 1000..1300 {
        let f = stream(
            &SensorParams {
                seed,
                ..base.clone()
            },
            &trace,
            100,
        );
        let e = imu_errors(&f, &trace);
        for i in 0..3 {
            let mg = e.iter().map(|r| r[i]).sum::<f64>() / 100.0;
            let ma = e.iter().map(|r| r[3 + i]).sum::<f64>() / 100.0;
            sg += mg * mg;
            sa += ma * ma;
            k += 1.0;
        }
    }
    within(
        "gyro turn-on bias (rad/s)",
        (sg / k).sqrt(),
        base.gyro_bias_on,
        0.10,
    );
    within(
        "accel turn-on bias (m/s^2)",
        (sa / k).sqrt(),
        base.accel_bias_on,
        0.10,
    );
}

/// Position fixes: rate, latency (arrival - measurement, and the step they arrive at), noise
/// against the truth at the measurement time; GNSS velocity noise too.
fn check_position(profile: Profile) {
    let trace = hover_truth();
    let p = SensorParams {
        seed: 5,
        ..SensorParams::for_profile(profile)
    };
    let f = stream(&p, &trace, trace.len());
    let (mut sh, mut sv, mut svel, mut n) = (0.0, 0.0, 0.0, 0usize);
    for (k, fr) in f.iter().enumerate() {
        let Some(s) = fr.pos else { continue };
        let lat = trace[k].0.t - s.t_meas;
        assert!(
            (lat - p.pos_delay_s).abs() < 0.6 * DT,
            "latency {lat} vs {}",
            p.pos_delay_s
        );
        let km = ((s.t_meas / DT).round() as usize).checked_sub(1).unwrap();
        let x = &trace[km].0;
        assert!((x.t - s.t_meas).abs() < 1e-9);
        sh += (s.p_n[0] - x.p_n[0]).powi(2) + (s.p_n[1] - x.p_n[1]).powi(2);
        sv += (s.p_n[2] - x.p_n[2]).powi(2);
        if let Some(v) = s.v_n {
            svel += (0..3).map(|i| (v[i] - x.v_n[i]).powi(2)).sum::<f64>();
        }
        n += 1;
    }
    let name = profile.name();
    let expect = ((60.0 - p.pos_delay_s) * p.pos_rate_hz).floor() as usize;
    println!(
        "{name}: {n} fixes in 60 s (rate {} Hz, delay {} s)",
        p.pos_rate_hz, p.pos_delay_s
    );
    assert!(n.abs_diff(expect) <= 1, "{n} fixes, expected {expect}");
    within(
        &format!("{name} horizontal position noise (m)"),
        (sh / (2 * n) as f64).sqrt(),
        p.pos_noise_h,
        0.10,
    );
    within(
        &format!("{name} vertical position noise (m)"),
        (sv / n as f64).sqrt(),
        p.pos_noise_v,
        0.10,
    );
    if p.vel_noise > 0.0 {
        within(
            &format!("{name} velocity noise (m/s)"),
            (svel / (3 * n) as f64).sqrt(),
            p.vel_noise,
            0.10,
        );
    }
}

#[test]
fn vision_position_rate_latency_and_noise() {
    check_position(Profile::Vision);
}

#[test]
fn gnss_position_rate_latency_and_noise() {
    check_position(Profile::Gnss);
}

#[test]
fn magnetometer_and_barometer_noise_and_drift() {
    let trace = hover_truth();
    let p = SensorParams {
        seed: 9,
        ..SensorParams::for_profile(Profile::Vision)
    };
    let f = stream(&p, &trace, trace.len());
    let (mut sm, mut nm) = (0.0, 0usize);
    for (fr, (_, eta)) in f.iter().zip(&trace) {
        if let Some(m) = fr.mag {
            let want = mat_vec(&rotation_eb(*eta), p.mag_field_n);
            sm += (0..3).map(|i| (m.m_b[i] - want[i]).powi(2)).sum::<f64>();
            nm += 3;
        }
    }
    let want_n = (60.0 * p.mag_rate_hz).round() as usize;
    assert!((nm / 3).abs_diff(want_n) <= 1, "{} mag samples", nm / 3);
    within(
        "mag noise (gauss)",
        (sm / nm as f64).sqrt(),
        p.mag_noise,
        0.10,
    );
    // Baro: noise from first differences, drift from 5 s block means, 40 suites.
    let baro_err = |f: &[SensorFrame]| -> Vec<f64> {
        f.iter()
            .zip(&trace)
            .filter_map(|(fr, (x, _))| fr.baro.map(|b| b.alt_m + x.p_n[2]))
            .collect()
    };
    let e = baro_err(&f);
    assert!(e.len().abs_diff(3000) <= 1, "{} baro samples", e.len());
    let bdt = 1.0 / p.baro_rate_hz;
    let white = white_density(&e, bdt) / bdt.sqrt();
    within("baro noise (m)", white, p.baro_noise, 0.10);
    let tau = 5.0;
    let (mut s, mut c) = (0.0, 0usize);
    for seed in 200..240 {
        let f = stream(&SensorParams { seed, ..p.clone() }, &trace, trace.len());
        let (a, b) = block_diffs(&baro_err(&f), (tau * p.baro_rate_hz) as usize);
        s += a;
        c += b;
    }
    let ms = s / c as f64;
    let drift = ((ms - 2.0 * white * white * bdt / tau) * 3.0 / (2.0 * tau)).sqrt();
    within("baro drift (m/sqrt(s))", drift, p.baro_drift, 0.10);
}

#[test]
fn same_seed_same_samples_and_bad_figures_are_refused() {
    let trace = hover_truth();
    let p = SensorParams::for_profile(Profile::Gnss);
    let a = stream(&p, &trace, 5000);
    let b = stream(&p, &trace, 5000);
    assert_eq!(a, b);
    assert_ne!(
        a,
        stream(
            &SensorParams {
                seed: 1,
                ..p.clone()
            },
            &trace,
            5000
        )
    );
    let e = Sensors::new(
        SensorParams {
            gyro_noise: f64::NAN,
            ..p.clone()
        },
        0.0,
    )
    .unwrap_err();
    assert_eq!(e.field, "gyro_noise");
    let e = Sensors::new(
        SensorParams {
            pos_rate_hz: 0.0,
            ..p.clone()
        },
        0.0,
    )
    .unwrap_err();
    assert_eq!(e.field, "pos_rate_hz");
    let e = Sensors::new(
        SensorParams {
            pos_delay_s: 2.0,
            ..p
        },
        0.0,
    )
    .unwrap_err();
    assert_eq!(e.field, "pos_delay_s");
}
