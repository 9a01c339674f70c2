//! Identification of the real `sitl` vehicle over MAVLink: spawn one vehicle (free ports),
//! fly the square-wave experiment on all six channels at a speed-up, identify, and check every
//! channel with the analysis module's exact tests (stable, NI, SNI) and a validation fit
//! ≥ 90 % on a square wave of a period not used for estimation. The model file must load as a
//! scenario's `plant.model`.
//!
//! Needs the `sitl` executable (beside the test's `offboard`, i.e. target/debug, or in
//! target/release; built by `cargo build -p sitl` or `cargo test --workspace`); without it the
//! test says so loudly and does nothing, and fails in strict mode (TILTSWARM_STRICT=1 or CI set,
//! as tests/run.sh does).

use offboard::analysis;
use offboard::runtime::identify::{identify, IdentifyOptions};
use std::path::PathBuf;

fn find_sitl() -> Option<PathBuf> {
    let offboard = PathBuf::from(env!("CARGO_BIN_EXE_offboard"));
    let name = format!("sitl{}", std::env::consts::EXE_SUFFIX);
    let here = offboard.with_file_name(&name);
    let release = offboard.parent()?.parent()?.join("release").join(&name);
    [release, here].into_iter().find(|p| p.is_file())
}

#[test]
fn sitl_vehicle_channels_are_stable_ni_sni_and_fit_validation() {
    let Some(sitl) = find_sitl() else {
        let on =
            |k: &str| std::env::var(k).is_ok_and(|v| !v.is_empty() && v != "0" && v != "false");
        let msg = format!(
            "no sitl executable beside {} or in target/release (cargo build --release -p sitl)",
            env!("CARGO_BIN_EXE_offboard")
        );
        assert!(
            !(on("TILTSWARM_STRICT") || on("CI")),
            "{msg} (strict mode: TILTSWARM_STRICT or CI set)"
        );
        eprintln!("SKIPPED (not a pass): {msg}; TILTSWARM_STRICT=1 makes this a failure");
        return;
    };
    let dir = std::env::temp_dir().join(format!("offboard-ident-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let opts = IdentifyOptions {
        sitl: Some(sitl),
        out: dir.join("model.toml"),
        report: dir.join("report"),
        speedup: 10.0,
        ..IdentifyOptions::default()
    };
    let outcome = identify(&opts).unwrap();
    assert_eq!(outcome.fits.len(), 6);
    for f in &outcome.fits {
        let p = analysis::properties(&f.tf);
        let val = f.fit_validation.unwrap();
        eprintln!(
            "{:<6} fit est {:6.2} % val {:6.2} %  poles {:?}  {}",
            f.name,
            f.fit_estimation,
            val,
            f.poles(),
            f.tf
        );
        assert!(p.stable.verdict, "{}: not stable: {}", f.name, f.tf);
        assert!(
            p.ni.verdict,
            "{}: not NI: {} ({})",
            f.name, f.tf, p.ni.detail
        );
        assert!(
            p.sni.verdict,
            "{}: not SNI: {} ({})",
            f.name, f.tf, p.sni.detail
        );
        assert!(val >= 90.0, "{}: validation fit {val:.2} % < 90 %", f.name);
        // The certificate proves it too: B = −A Y Cᵀ, Y ≻ 0.
        let y = f.y_cert.clone().expect("certificate");
        assert!(
            y.symmetric_eigen().eigenvalues.min() > 0.0,
            "{}: Y not positive definite",
            f.name
        );
        assert!(
            f.cert_residual.unwrap() < 1e-4,
            "{}: certificate residual {:?}",
            f.name,
            f.cert_residual
        );
    }
    // The model file loads as a plant model, channel for channel.
    let scn = std::fs::read_to_string(dir.join("report").join("scenario.toml")).unwrap();
    let loaded =
        offboard::scenario::parse(&scn, &dir.join("report").join("scenario.toml")).unwrap();
    let model = loaded.plant.model.expect("plant.model");
    for (tf, f) in model.iter().zip(&outcome.fits) {
        assert_eq!(tf, &f.tf, "{}", f.name);
    }
    assert!(dir.join("report").join("fit_x.svg").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}
