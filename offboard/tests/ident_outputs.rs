//! The pure parts of `offboard identify` without a vehicle: the excitation schedule (levels,
//! switching on the sample grid, equal step sizes in estimation and validation), resampling,
//! and the model file — written from six synthetic fits, it must load as a scenario's
//! `plant.model` with the same transfer functions, while the loader still rejects stray fields.

use nalgebra::DMatrix;
use offboard::ident::report::{self, ExperimentInfo};
use offboard::ident::{identify_channel, Data, FitOptions};
use offboard::lti::TransferFunction;
use offboard::runtime::identify::{excitation, resample, Schedule};
use std::collections::BTreeMap;

#[test]
fn schedule_levels_and_steps() {
    let s = Schedule::new(&[4.0, 13.0], 7.0, 0.5);
    assert_eq!((s.estimation_s, s.validation_s), (26.0, 14.0));
    let ts = 0.02;
    let u: Vec<f64> = (0..((s.total_s() / ts).round() as usize))
        .map(|k| s.offset(k as f64 * ts))
        .collect();
    let mut levels: Vec<f64> = u.iter().map(|v| (v * 1e9).round() / 1e9).collect();
    levels.sort_by(f64::total_cmp);
    levels.dedup();
    assert_eq!(levels, vec![-0.5, -0.25, 0.0, 0.25, 0.5]);
    // Every switch inside a segment is a step of exactly A = 0.5 and happens on a grid instant
    // (ZOH exact); only the hand-over from estimation (ending at 0) to validation (±A/2) is A/2.
    let n_est = (s.estimation_s / ts).round() as usize;
    for (k, w) in u.windows(2).enumerate() {
        let d = (w[1] - w[0]).abs();
        if k + 1 == n_est {
            assert!((d - 0.25).abs() < 1e-12, "hand-over step {d}");
        } else {
            assert!(
                d == 0.0 || (d - 0.5).abs() < 1e-12,
                "step {d} at sample {k}"
            );
        }
    }
    assert_eq!(excitation(1.0, &[4.0], 2.0), 2.0);
    assert_eq!(excitation(3.0, &[4.0], 2.0), -2.0);
    assert_eq!(s.offset(-1.0), 0.0);
    assert_eq!(s.offset(s.total_s() + 1.0), 0.0);
}

#[test]
fn resample_is_exact_on_linear_data_and_refuses_gaps_at_the_ends() {
    let t: Vec<f64> = (0..50)
        .map(|k| 0.013 * k as f64 + 0.001 * (k % 3) as f64)
        .collect();
    let v: Vec<f64> = t.iter().map(|x| 3.0 * x - 1.0).collect();
    let r = resample(&t, &v, 0.01, 0.02, 30).unwrap();
    for (k, y) in r.iter().enumerate() {
        assert!((y - (3.0 * (0.01 + 0.02 * k as f64) - 1.0)).abs() < 1e-12);
    }
    assert!(
        resample(&t, &v, -0.01, 0.02, 10).is_none(),
        "before the first sample"
    );
    assert!(
        resample(&t, &v, 0.01, 0.02, 100).is_none(),
        "past the last sample"
    );
}

fn synthetic(g: &TransferFunction, periods: &[f64], secs: f64, ts: f64) -> Data {
    let d = g.to_state_space().discretize_zoh(ts).unwrap();
    let n = (secs / ts).round() as usize;
    let u: Vec<f64> = (0..n)
        .map(|k| excitation(k as f64 * ts, periods, 0.5))
        .collect();
    let mut x = nalgebra::DVector::zeros(d.ad.nrows());
    let y: Vec<f64> = u
        .iter()
        .map(|&uk| {
            let yk = (&d.c * &x)[(0, 0)];
            x = &d.ad * &x + &d.bd * uk;
            yk
        })
        .collect();
    Data {
        u: DMatrix::from_column_slice(n, 1, &u),
        y: DMatrix::from_column_slice(n, 1, &y),
    }
}

#[test]
fn model_file_loads_as_plant_model() {
    let ts = 0.02;
    let names = ["x", "y", "z", "roll", "pitch", "yaw"];
    let fits: Vec<_> = names
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let wn2 = 10.0 + 5.0 * k as f64;
            let g = TransferFunction::new(vec![wn2], vec![1.0, 7.0, wn2]).unwrap();
            let est = synthetic(&g, &[4.0, 13.0], 26.0, ts);
            let val = synthetic(&g, &[7.0], 14.0, ts);
            identify_channel(name, &est, Some(&val), ts, &FitOptions::default()).unwrap()
        })
        .collect();
    for f in &fits {
        assert!(
            f.fit_validation.unwrap() > 99.0,
            "{}: noise-free fit {:?}",
            f.name,
            f.fit_validation
        );
    }
    let info = ExperimentInfo {
        source: "synthetic".into(),
        ts_s: ts,
        periods_s: vec![4.0, 13.0],
        validation_period_s: 7.0,
        amplitudes: BTreeMap::new(),
        hover_ned_m: [0.0, 0.0, -3.0],
        speedup: 1.0,
        estimation_s: 26.0,
        validation_s: 14.0,
    };
    let text = report::model_file(&fits, &info, &FitOptions::default()).unwrap();
    let dir = std::env::temp_dir().join(format!("offboard-ident-out-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("model.toml"), &text).unwrap();
    let scn_text = report::scenario_for(
        "model.toml",
        include_str!("../../scenarios/paper-linear.toml"),
    )
    .unwrap();
    let scn_path = dir.join("scn.toml");
    std::fs::write(&scn_path, &scn_text).unwrap();
    let scn = offboard::scenario::load(&scn_path).unwrap();
    let model = scn.plant.model.expect("plant.model");
    for (tf, f) in model.iter().zip(&fits) {
        assert_eq!(tf, &f.tf, "{}", f.name);
    }
    // The [identification] record is there and parses back as TOML with the certificate.
    let v: toml::Table = toml::from_str(&text).unwrap();
    let x = &v["identification"]["x"];
    assert!(x["y_certificate"].as_array().is_some_and(|a| a.len() == 2));
    assert!(x["fit_validation_percent"].as_float().unwrap() > 99.0);
    // Stray top-level fields are still refused by the loader.
    std::fs::write(dir.join("model.toml"), format!("fit_percent = 1.0\n{text}")).unwrap();
    assert!(offboard::scenario::load(&scn_path).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}
