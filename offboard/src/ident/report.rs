//! What `offboard identify` writes: the model file (TOML, loadable as a scenario's
//! `plant.model`), the measured-vs-model SVG per channel and the properties table.
//!
//! Model file format (TOML, NED, SI units, seconds): top-level `description`; one table per
//! channel `[x] [y] [z] [roll] [pitch] [yaw]` with `num`/`den` (highest power first) — exactly
//! what a scenario's `plant.x..yaw` takes; and `[identification]` (ignored by the scenario
//! loader) with the experiment settings and, per channel `[identification.<ch>]`: `a`, `b`, `c`,
//! `d` (row-major arrays of rows), `y_certificate` (B = −A Y Cᵀ), `certificate_residual`,
//! `poles_re`/`poles_im`, `fit_estimation_percent`, `fit_validation_percent`,
//! `unconstrained_num`, `closed_form_face`, `sdp_vs_closed_form`, `singular_values`.

use super::{ChannelFit, Data, FitOptions};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Experiment settings recorded in the model file.
#[derive(Debug, Clone, Serialize)]
pub struct ExperimentInfo {
    /// Which vehicle flew it ("vehicle at ADDR" or "a spawned sitl vehicle").
    pub source: String,
    /// Sample period (s).
    pub ts_s: f64,
    /// Square-wave periods of the estimation part (s).
    pub periods_s: Vec<f64>,
    /// Square-wave period of the validation part (s).
    pub validation_period_s: f64,
    /// Step amplitude per channel (m or rad).
    pub amplitudes: BTreeMap<String, f64>,
    /// Hover point the offsets are about (m, NED).
    pub hover_ned_m: [f64; 3],
    /// Speed-up of the vehicle's clock.
    pub speedup: f64,
    /// Length of the estimation part (s).
    pub estimation_s: f64,
    /// Length of the validation part (s).
    pub validation_s: f64,
}

#[derive(Serialize)]
struct TfOut {
    num: Vec<f64>,
    den: Vec<f64>,
}

#[derive(Serialize)]
struct ChannelOut {
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
    c: Vec<Vec<f64>>,
    d: Vec<Vec<f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    y_certificate: Option<Vec<Vec<f64>>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    certificate_residual: Option<f64>,
    poles_re: Vec<f64>,
    poles_im: Vec<f64>,
    fit_estimation_percent: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    fit_validation_percent: Option<f64>,
    rms_residual: f64,
    unconstrained_num: Vec<f64>,
    unconstrained_den: Vec<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    closed_form_face: Option<super::Face>,
    #[serde(skip_serializing_if = "Option::is_none")]
    sdp_vs_closed_form: Option<f64>,
    singular_values: Vec<f64>,
    stable: bool,
    ni: bool,
    sni: bool,
}

#[derive(Serialize)]
struct IdentOut {
    experiment: ExperimentInfo,
    options: FitOptions,
    #[serde(flatten)]
    channels: BTreeMap<String, ChannelOut>,
}

fn rows(m: &nalgebra::DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

/// The model file text (TOML). `fits` must hold the six channels in order x..yaw for a
/// scenario to load it; fewer channels still give a valid record (not loadable as a plant).
///
/// # Errors
/// A TOML serialisation failure (non-finite numbers are written as nan/inf, which TOML allows).
pub fn model_file(
    fits: &[ChannelFit],
    info: &ExperimentInfo,
    opts: &FitOptions,
) -> Result<String, toml::ser::Error> {
    let mut tfs = BTreeMap::new();
    let mut channels = BTreeMap::new();
    for f in fits {
        tfs.insert(
            f.name.clone(),
            TfOut {
                num: f.tf.num.clone(),
                den: f.tf.den.clone(),
            },
        );
        let p = f.properties();
        let poles = f.poles();
        channels.insert(
            f.name.clone(),
            ChannelOut {
                a: rows(&f.ss.a),
                b: rows(&f.ss.b),
                c: rows(&f.ss.c),
                d: rows(&f.ss.d),
                y_certificate: f.y_cert.as_ref().map(rows),
                certificate_residual: f.cert_residual,
                poles_re: poles.iter().map(|z| z.re).collect(),
                poles_im: poles.iter().map(|z| z.im).collect(),
                fit_estimation_percent: f.fit_estimation,
                fit_validation_percent: f.fit_validation,
                rms_residual: f.rms_residual,
                unconstrained_num: f.unconstrained_tf.num.clone(),
                unconstrained_den: f.unconstrained_tf.den.clone(),
                closed_form_face: f.closed_form.map(|c| c.2),
                sdp_vs_closed_form: f.sdp_vs_closed_form,
                singular_values: f.singular_values.clone(),
                stable: p.stable.verdict,
                ni: p.ni.verdict,
                sni: p.sni.verdict,
            },
        );
    }
    // Channel tables are written in x..yaw order by hand (a map would sort them).
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# tiltswarm identified plant model (offboard identify). NED, SI units, time in SECONDS."
    );
    let _ = writeln!(
        out,
        "# [x]..[yaw]: x_d -> x, ..., psi_d -> psi transfer functions (highest power first),"
    );
    let _ = writeln!(out, "# usable as a scenario's plant.model; [identification]: state space, NI certificate, fit %.");
    let _ = writeln!(
        out,
        "description = {}",
        toml::Value::String(format!(
            "identified from {} (Ts = {} s)",
            info.source, info.ts_s
        ))
    );
    for f in fits {
        let t = tfs.remove(&f.name).unwrap_or(TfOut {
            num: vec![],
            den: vec![],
        });
        let _ = writeln!(out, "\n[{}]\n{}", f.name, toml::to_string(&t)?.trim_end());
    }
    let ident = IdentOut {
        experiment: info.clone(),
        options: *opts,
        channels,
    };
    let mut wrapper = BTreeMap::new();
    wrapper.insert("identification", ident);
    let _ = write!(out, "\n{}", toml::to_string(&wrapper)?);
    Ok(out)
}

/// A scenario that loads `model_path` as its linear plant with the paper's controller and
/// graph (for `offboard analyze` and `offboard run`): the paper-linear scenario with its
/// `[plant.*]` tables replaced by `model = "..."`.
pub fn scenario_for(model_path: &str, paper_scenario: &str) -> Option<String> {
    let a = paper_scenario.find("[plant.x]")?;
    let b = paper_scenario.find("[controller]")?;
    let head = paper_scenario[..a].replace("name = \"paper-linear\"", "name = \"identified\"");
    Some(format!(
        "{head}model = {}\n\n{}",
        toml::Value::String(model_path.to_string()),
        &paper_scenario[b..]
    ))
}

/// Hand-written SVG (no fonts needed) of the measured output (black), the model (red) and the
/// input (grey) of one channel over time; estimation and validation side by side.
pub fn fit_svg(
    fit: &ChannelFit,
    est: &Data,
    est_hat: &[f64],
    val: Option<(&Data, &[f64])>,
) -> String {
    let (w, h) = (900.0, 300.0);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}">"##
    );
    let _ = writeln!(s, r##"<rect width="{w}" height="{h}" fill="white"/>"##);
    let panels: Vec<(&Data, &[f64], &str, Option<f64>)> =
        std::iter::once((est, est_hat, "estimation", Some(fit.fit_estimation)))
            .chain(val.map(|(d, y)| (d, y, "validation", fit.fit_validation)))
            .collect();
    let pw = w / panels.len() as f64;
    for (k, (d, yhat, label, pct)) in panels.iter().enumerate() {
        let x0 = k as f64 * pw + 40.0;
        let (pw_in, top, ph) = (pw - 60.0, 30.0, h - 60.0);
        let y: Vec<f64> = d.y.column(0).iter().copied().collect();
        let u: Vec<f64> = d.u.column(0).iter().copied().collect();
        let all = y
            .iter()
            .chain(yhat.iter())
            .chain(u.iter())
            .copied()
            .filter(|v| v.is_finite());
        let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
        let (lo, hi) = if hi > lo {
            (lo, hi)
        } else {
            (lo - 1.0, lo + 1.0)
        };
        let n = y.len().max(2) as f64;
        let path = |v: &[f64]| -> String {
            v.iter()
                .enumerate()
                .map(|(i, &val)| {
                    format!(
                        "{:.1},{:.1}",
                        x0 + pw_in * i as f64 / (n - 1.0),
                        top + ph * (hi - val) / (hi - lo)
                    )
                })
                .collect::<Vec<_>>()
                .join(" ")
        };
        let _ = writeln!(
            s,
            r##"<rect x="{x0}" y="{top}" width="{pw_in}" height="{ph}" fill="none" stroke="#888"/>"##
        );
        let _ = writeln!(
            s,
            r##"<polyline fill="none" stroke="#bbb" stroke-width="1" points="{}"/>"##,
            path(&u)
        );
        let _ = writeln!(
            s,
            r##"<polyline fill="none" stroke="black" stroke-width="1" points="{}"/>"##,
            path(&y)
        );
        let _ = writeln!(
            s,
            r##"<polyline fill="none" stroke="red" stroke-width="1" points="{}"/>"##,
            path(yhat)
        );
        let pct = pct.map_or(String::new(), |p| format!(", fit {p:.1} %"));
        let _ = writeln!(
            s,
            r##"<text x="{x0}" y="20" font-family="sans-serif" font-size="13">{} {label}{pct} (black measured, red model, grey input; {:.1} s)</text>"##,
            fit.name,
            n * fit.ts
        );
    }
    let _ = writeln!(s, "</svg>");
    s
}

/// Property table of the identified channels (exact SISO tests of the analysis module).
pub fn properties_table(fits: &[ChannelFit]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<6} {:>9} {:>9} {:>24} {:>7} {:>5} {:>5} {:>8} {:>8}  transfer function",
        "chan", "fit_est%", "fit_val%", "poles", "stable", "NI", "SNI", "passive", "b1_unc"
    );
    for f in fits {
        let p = f.properties();
        let poles = f.poles();
        let pole = poles.first().map_or("-".to_string(), |z| {
            format!("{:.3} ± {:.3}j", z.re, z.im.abs())
        });
        let pole = if poles.len() == 2 && poles[0].im == 0.0 {
            format!("{:.3}, {:.3}", poles[0].re, poles[1].re)
        } else {
            pole
        };
        let b1u = f
            .unconstrained_tf
            .num_padded()
            .get(1)
            .copied()
            .unwrap_or(f64::NAN);
        let _ = writeln!(
            s,
            "{:<6} {:>9.2} {:>9} {:>24} {:>7} {:>5} {:>5} {:>8} {:>8.4}  {}",
            f.name,
            f.fit_estimation,
            f.fit_validation
                .map_or("-".to_string(), |v| format!("{v:.2}")),
            pole,
            p.stable.verdict,
            p.ni.verdict,
            p.sni.verdict,
            p.passive.verdict,
            b1u,
            f.tf
        );
    }
    s
}
