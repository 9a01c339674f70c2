//! Barometer fusion in the onboard EKF (docs/sensors.md, "Height"): with `gnss` the baro is the
//! height reference and the estimate's height follows the baro (its error is the baro's own
//! drift, far below the GNSS height's metre); with the position source as the reference a baro
//! drift is absorbed by the baro's offset estimate; NEES of a gnss flight with the baro
//! reference; a baro jump and a stuck baro fail the gate and the baro is stopped; the
//! EKF2_HGT_REF fallbacks.

mod core_common;
use core_common::*;
use sitl::autopilot::params::SensorConfig;
use sitl::core::{
    BaroFault, EstimatorParams, HgtRef, Profile, SensorParams, Setpoint, SmcGains, Vehicle,
};

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

fn onboard(
    profile: Profile,
    seed: u64,
    edit: impl Fn(&mut SensorParams, &mut EstimatorParams),
) -> Vehicle {
    let mut v = hovering(SmcGains::default());
    let mut s = SensorParams {
        seed,
        ..SensorParams::for_profile(profile)
    };
    let mut e = EstimatorParams::matched(&s, 0.01);
    edit(&mut s, &mut e);
    let e = EstimatorParams { seed: e.seed, ..e };
    v.set_onboard(profile, s, e).unwrap();
    v
}

/// Per step after `skip_s`: (estimated z - true z, the baro's true drift) over `seconds` of hover.
fn hover_height(v: &mut Vehicle, seconds: f64, skip_s: f64) -> Vec<(f64, f64)> {
    let sp = Setpoint::hold(HOVER, 0.0);
    let n = (seconds / DT).round() as usize;
    let mut out = Vec::with_capacity(n);
    for k in 1..=n {
        v.step(DT, &sp);
        if k as f64 * DT >= skip_s {
            let drift = v.sensors().unwrap().baro_bias();
            out.push((v.measured().p_n[2] - v.state().p_n[2], drift));
        }
    }
    out
}

#[test]
fn gnss_hover_height_follows_the_baro_reference() {
    const T: f64 = 60.0;
    let (mut rms_baro, mut rms_gnss, mut rms_resid) = (Vec::new(), Vec::new(), Vec::new());
    for seed in 0..4 {
        // Default gnss tuning: EKF2_HGT_REF falls back to the baro.
        let mut v = onboard(Profile::Gnss, 40 + seed, |_, _| {});
        assert_eq!(v.estimator_status().unwrap().hgt_ref, HgtRef::Baro);
        let h = hover_height(&mut v, T, 5.0);
        let ez: Vec<f64> = h.iter().map(|x| x.0).collect();
        // The baro reads drift metres high, so the estimate sits drift above the truth:
        // z_est - z_true = -(drift(t) - drift(0)), drift(0) = 0; what remains is filtered noise.
        let resid: Vec<f64> = h.iter().map(|x| x.0 + x.1).collect();
        rms_baro.push(rms(&ez));
        rms_resid.push(rms(&resid));
        let st = v.estimator_status().unwrap();
        assert!(st.baro_fused > 2900 && !st.baro_faulty, "{st:?}");
        // The same flight with the GNSS height as the reference (EKF2_HGT_REF = 1).
        let mut g = onboard(Profile::Gnss, 40 + seed, |_, e| e.hgt_ref = HgtRef::Pos);
        let hg = hover_height(&mut g, T, 5.0);
        rms_gnss.push(rms(&hg.iter().map(|x| x.0).collect::<Vec<_>>()));
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (b, g, r) = (mean(&rms_baro), mean(&rms_gnss), mean(&rms_resid));
    // Bound: the drift is a random walk B sqrt(t) (SIM_BARO_DRIFT B = 0.005 m/sqrt(s)); its RMS
    // over [0, T] is B sqrt(T / 2) = 2.7 cm in expectation; three times that for one seed.
    let b_drift = SensorParams::default().baro_drift;
    let bound = 3.0 * b_drift * (T / 2.0).sqrt();
    println!(
        "gnss hover {T} s, 4 seeds: height error RMS {:.4} m with the baro reference (bound {bound:.4}; per seed {:?}), {:.4} m once the baro drift is removed, {:.4} m with the GNSS height reference",
        b,
        rms_baro.iter().map(|x| (x * 1e4).round() / 1e4).collect::<Vec<_>>(),
        r,
        g
    );
    for (x, y) in rms_baro.iter().zip(&rms_gnss) {
        assert!(*x < bound, "baro-referenced height RMS {x} m");
        assert!(
            x < y,
            "baro reference {x} m not better than GNSS height {y} m"
        );
    }
    // The baro's white noise (3 cm at 50 Hz) averaged by the filter: well under 1 cm.
    assert!(r < 0.01, "height error less the baro drift: {r} m");
}

/// (RMS of offset estimate - true offset, RMS of the true offset, RMS height error) over a hover.
fn absorbed(profile: Profile, seed: u64, drift: f64) -> (f64, f64, f64, u64, u64) {
    let mut v = onboard(profile, seed, |s, e| {
        s.baro_drift = drift;
        e.hgt_bias_nsd = drift;
        e.hgt_ref = HgtRef::Pos;
    });
    let sp = Setpoint::hold(HOVER, 0.0);
    let (mut d, mut truth, mut ez) = (Vec::new(), Vec::new(), Vec::new());
    for k in 1..=60_000 {
        v.step(DT, &sp);
        if k >= 10_000 {
            let st = v.estimator_status().unwrap();
            let b = v.sensors().unwrap().baro_bias();
            d.push(st.baro_offset - b);
            truth.push(b);
            ez.push(v.measured().p_n[2] - v.state().p_n[2]);
        }
    }
    let st = v.estimator_status().unwrap();
    (
        rms(&d),
        rms(&truth),
        rms(&ez),
        st.baro_fused,
        st.baro_rejected,
    )
}

#[test]
fn a_baro_drift_is_absorbed_by_its_offset_estimate() {
    // Ten times the default drift: 0.05 m/sqrt(s), 0.35 m after 50 s. The offset estimator's
    // steady 1-sigma is about (nsd^2 dt R)^(1/4) = 1.5 cm (random walk nsd, R = (3 cm)^2, 50 Hz):
    // bound 2 sigma; the height error stays the vision's (1 mm fixes): bound 3 mm.
    let (off, drift, h, fused, rejected) = absorbed(Profile::Vision, 7, 0.05);
    println!(
        "vision: baro drift RMS {drift:.3} m, offset estimate - truth RMS {off:.4} m, height error RMS {h:.4} m; baro fused {fused}, rejected {rejected}"
    );
    assert!(off < 0.03 && h < 0.003);
    assert!(
        drift > 3.0 * off,
        "the offset estimate does not follow the drift"
    );
    assert!(rejected * 100 < fused, "{rejected} of {fused} rejected");
    // GNSS height as the reference (EKF2_HGT_REF = 1): the offset is measured at each 10 Hz fix
    // against its 1 m height, so its steady 1-sigma is (nsd^2 0.1 s (1 m^2 + R))^(1/4) = 12.6 cm:
    // bound 2 sigma for the offset and for the height (which the baro carries at that offset).
    let (off, drift, h, fused, rejected) = absorbed(Profile::Gnss, 7, 0.05);
    println!(
        "gnss with EKF2_HGT_REF = GNSS: baro drift RMS {drift:.3} m, offset estimate - truth RMS {off:.4} m, height error RMS {h:.4} m; baro fused {fused}, rejected {rejected}"
    );
    let sigma = (0.05_f64.powi(2) * 0.1 * (1.0 + 0.03_f64.powi(2))).powf(0.25);
    assert!(
        off < 2.0 * sigma && h < 2.0 * sigma,
        "{off} m, {h} m (sigma {sigma})"
    );
    assert!(rejected * 100 < fused, "{rejected} of {fused} rejected");
}

#[test]
fn a_baro_jump_fails_the_gate_and_the_baro_is_stopped() {
    for profile in [Profile::Vision, Profile::Gnss] {
        let mut v = onboard(profile, 11, |_, _| {});
        let before = hover_height(&mut v, 10.0, 5.0);
        let e0 = rms(&before.iter().map(|x| x.0).collect::<Vec<_>>());
        let ref0 = v.estimator_status().unwrap().hgt_ref;
        v.set_baro_fault(BaroFault::Offset(2.0));
        let sp = Setpoint::hold(HOVER, 0.0);
        let mut worst: f64 = 0.0;
        let mut max_ratio: f64 = 0.0;
        for _ in 0..2_000 {
            v.step(DT, &sp);
            worst = worst.max((v.measured().p_n[2] - v.state().p_n[2]).abs());
            max_ratio = max_ratio.max(v.estimator_status().unwrap().hgt_test_ratio);
        }
        let st = *v.estimator_status().unwrap();
        assert!(max_ratio > 1.0 && st.baro_rejected >= 90, "{st:?}");
        assert!(
            !st.baro_faulty,
            "stopped before {} s",
            sitl::core::estimator::HGT_FUSION_TIMEOUT_S
        );
        // Rejected: the 2 m jump does not reach the estimate (it moves less than a tenth of it).
        assert!(
            worst < 0.2,
            "{}: height error {worst} m after a 2 m baro jump",
            profile.name()
        );
        for _ in 0..5_000 {
            v.step(DT, &sp);
            worst = worst.max((v.measured().p_n[2] - v.state().p_n[2]).abs());
        }
        let st = *v.estimator_status().unwrap();
        assert!(st.baro_faulty, "{st:?}");
        assert_eq!(st.hgt_ref, HgtRef::Pos);
        println!(
            "{}: height error RMS {e0:.4} m before a 2 m baro jump, max {worst:.4} m after it; hgt ratio up to {max_ratio:.0}; baro stopped after {} rejections, reference {:?} -> {:?}",
            profile.name(),
            st.baro_rejected,
            ref0,
            st.hgt_ref
        );
        assert!(worst < 0.2);
        // Still flying on the position source's height afterwards.
        let after = hover_height(&mut v, 5.0, 0.0);
        assert!(after
            .iter()
            .all(|x| x.0.abs() < 0.2 + 3.0 * SensorParams::for_profile(profile).pos_noise_v));
    }
}

#[test]
fn a_stuck_baro_fails_the_gate_on_a_climb() {
    let mut v = onboard(Profile::Vision, 12, |_, _| {});
    hover_height(&mut v, 5.0, 5.0);
    v.set_baro_fault(BaroFault::Stuck);
    let up = Setpoint::hold([HOVER[0], HOVER[1], HOVER[2] - 1.0], 0.0);
    let mut worst: f64 = 0.0;
    for _ in 0..10_000 {
        v.step(DT, &up);
        worst = worst.max((v.measured().p_n[2] - v.state().p_n[2]).abs());
    }
    let st = *v.estimator_status().unwrap();
    println!(
        "vision, baro stuck then a 1 m climb: {} baro samples rejected, stopped {}, height error max {worst:.4} m",
        st.baro_rejected, st.baro_faulty
    );
    assert!(st.baro_faulty && st.baro_rejected > 250, "{st:?}");
    assert!(worst < 0.005, "{worst} m");
    assert!((v.state().p_n[2] - (HOVER[2] - 1.0)).abs() < 0.02);
}

#[test]
fn ekf2_hgt_ref_falls_back_as_ekf2() {
    let of = |profile, hgt_ref: u8, baro_ctrl| {
        let c = SensorConfig {
            profile,
            hgt_ref,
            baro_ctrl,
            ..SensorConfig::default()
        };
        let (s, e) = c.for_vehicle(0).unwrap();
        let v = {
            let mut v = hovering(SmcGains::default());
            v.set_onboard(profile, s, e.clone()).unwrap();
            v
        };
        (e.hgt_ref, v.estimator_status().unwrap().hgt_ref)
    };
    use HgtRef::{Baro, Pos};
    // Default 3 (vision): vision flies on its own height, gnss falls back to the baro.
    assert_eq!(of(Profile::Vision, 3, true), (Pos, Pos));
    assert_eq!(of(Profile::Gnss, 3, true), (Baro, Baro));
    assert_eq!(of(Profile::Gnss, 1, true), (Pos, Pos));
    assert_eq!(of(Profile::Vision, 1, true), (Baro, Baro));
    assert_eq!(of(Profile::Vision, 0, true), (Baro, Baro));
    // No baro fusion: the position source's height.
    assert_eq!(of(Profile::Gnss, 0, false), (Baro, Pos));
    // With EKF2_BARO_CTRL = 0 no baro sample is fused.
    let mut c = SensorConfig {
        profile: Profile::Gnss,
        baro_ctrl: false,
        ..SensorConfig::default()
    };
    c.seed = 3;
    let (s, e) = c.for_vehicle(0).unwrap();
    let mut v = hovering(SmcGains::default());
    v.set_onboard(Profile::Gnss, s, e).unwrap();
    hover_height(&mut v, 2.0, 0.0);
    assert_eq!(v.estimator_status().unwrap().baro_fused, 0);
}

/// Largest |height error| and |horizontal error| over a motion-capture dropout of `secs`.
fn dropout(baro: bool, secs: f64) -> (f64, f64) {
    let mut v = onboard(Profile::Vision, 13, |_, e| e.baro_fusion = baro);
    hover_height(&mut v, 10.0, 10.0);
    v.set_position_dropout(true);
    let sp = Setpoint::hold(HOVER, 0.0);
    let (mut ez, mut eh): (f64, f64) = (0.0, 0.0);
    for _ in 0..(secs / DT) as usize {
        v.step(DT, &sp);
        let (m, s) = (v.measured().p_n, v.state().p_n);
        ez = ez.max((m[2] - s[2]).abs());
        eh = eh.max((m[0] - s[0]).hypot(m[1] - s[1]));
    }
    (ez, eh)
}

#[test]
fn the_baro_holds_the_height_through_a_vision_dropout() {
    // 4 s without fixes (under EKF2_NOAID_TOUT): the horizontal estimate dead-reckons on the
    // IMU; the height keeps the baro, whose offset was learnt against the motion capture.
    let (ez, eh) = dropout(true, 4.0);
    let (ez0, eh0) = dropout(false, 4.0);
    println!(
        "vision dropout 4 s: height error max {ez:.4} m with the baro ({ez0:.4} m without), horizontal {eh:.4} m ({eh0:.4} m)"
    );
    // Bound: the baro's 3 cm noise averaged at 50 Hz by the filter plus the offset's 1.5 cm
    // sigma (the drift over 4 s, 1 cm, is within it): 5 cm.
    assert!(ez < 0.05 && ez < ez0, "{ez} m vs {ez0} m");
}
