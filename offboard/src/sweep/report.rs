//! The sweep's records and outputs: `run.json` per run folder, `sweep.json`, `sweep.csv`,
//! `stability.svg` (parameter on x, final RMS error and oscillation amplitude on y, beta*
//! marked, one curve per phase) and the table printed at the end. Pure except the writers.

use super::bisect::{self, Bracket};
use super::classify::{Class, PhaseClass};
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;

/// f64 fields that may be NaN or infinite (no measurement): JSON null on the way out, NaN on
/// the way back in (serde_json writes null for them but does not read it back as f64).
pub(crate) mod nullable {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// How every run of a sweep was classified (stored in each run.json so `--collect` needs
/// nothing else).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// Each phase is held this long after its end for the classification (0: the phase's
    /// own second half is the window), s.
    pub hold_s: f64,
    /// Attitude formation offsets added to every phase (alternating sign per agent), rad.
    pub probe_rad: f64,
    /// Growth tolerance of the classifier (`--growth-tol`).
    pub growth_tol: f64,
    /// Amplitude below which a phase counts as converged (m).
    pub amplitude_tol_m: f64,
    /// The runs flew in lockstep.
    pub lockstep: bool,
}

/// One parameter value of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamValue {
    /// Parameter name (as `--param` takes it).
    pub name: String,
    /// Its value.
    pub value: f64,
}

/// One phase of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunPhase {
    /// Phase name.
    pub name: String,
    /// Its classification.
    #[serde(flatten)]
    pub class: PhaseClass,
    /// From the run's summary.json (the phase as flown, last second), m.
    #[serde(with = "nullable")]
    pub final_rms_error_m: f64,
    /// Largest position error over the last second of the phase (m).
    #[serde(with = "nullable")]
    pub final_max_error_m: f64,
}

/// `run.json`: one run, its parameters and classification.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Index of the run in the sweep.
    pub index: usize,
    /// Folder name inside the sweep folder (`run-0003`).
    pub dir: String,
    /// Added by `--bisect` (not a grid point).
    pub bisection: bool,
    /// Which repeat of its grid point (0-based).
    pub repeat: usize,
    /// Its parameter values.
    pub params: Vec<ParamValue>,
    /// Scenario name.
    pub scenario: String,
    /// Scenario file.
    pub file: String,
    /// Plant kind.
    pub plant: String,
    /// beta* of the scenario's plant model as given (before the run's parameters).
    pub beta_star: Option<f64>,
    /// Per-phase classification.
    pub phases: Vec<RunPhase>,
    /// Every check of the scenario passed.
    pub checks_passed: bool,
    /// The run could not be carried out (classification: aborted).
    pub error: Option<String>,
    /// First port of the run's block (SITL), if any.
    pub port_base: Option<u16>,
    /// Wall time of the run (s).
    pub wall_time_s: f64,
    /// How it was classified.
    pub settings: Settings,
}

impl RunRecord {
    /// The value of parameter `name`, if the run set it.
    pub fn param(&self, name: &str) -> Option<f64> {
        self.params.iter().find(|p| p.name == name).map(|p| p.value)
    }
}

/// The measured boundary of one phase next to the theory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhaseBoundary {
    /// Phase name.
    pub phase: String,
    /// Last converged and first non-converged value.
    #[serde(flatten)]
    pub bracket: Bracket,
    /// The measured boundary (bracket midpoint), when both ends exist.
    pub boundary: Option<f64>,
    /// β* of the analysis, for comparison.
    pub beta_star: Option<f64>,
    /// boundary / beta*.
    pub ratio: Option<f64>,
    /// Where the measured growth rate sigma changes sign along beta: linear interpolation
    /// between the neighbouring runs with sigma < 0 and sigma > 0 (a sharper estimate than the
    /// bracket when sigma is measured cleanly, as on a linear plant); None without such a pair.
    pub growth_zero: Option<f64>,
}

/// Linear interpolation of the first sign change (- to +) of sigma(beta), from finite samples.
pub fn growth_zero(samples: &[(f64, f64)]) -> Option<f64> {
    let mut v: Vec<(f64, f64)> = samples
        .iter()
        .copied()
        .filter(|s| s.0.is_finite() && s.1.is_finite())
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    v.windows(2)
        .find(|w| w[0].1 < 0.0 && w[1].1 > 0.0)
        .map(|w| w[0].0 + (w[1].0 - w[0].0) * (-w[0].1) / (w[1].1 - w[0].1))
}

/// `sweep.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepReport {
    /// Scenario name.
    pub scenario: String,
    /// Scenario file.
    pub file: String,
    /// Plant kind.
    pub plant: String,
    /// Parameters that vary, in --param order.
    pub params: Vec<String>,
    /// β* of the analysis.
    pub beta_star: Option<f64>,
    /// How the runs were classified.
    pub settings: Settings,
    /// Every run.
    pub runs: Vec<RunRecord>,
    /// Per phase along beta (present when beta is the only parameter that varies).
    pub boundary: Vec<PhaseBoundary>,
}

/// Build the report from run records (sorted by index). The boundary is read from the runs
/// alone ([`bisect::bracket`]), so the built-in runner and `--collect` agree.
pub fn build(mut runs: Vec<RunRecord>, params: Vec<String>) -> SweepReport {
    runs.sort_by_key(|r| r.index);
    let first = runs.first();
    let beta_star = first.and_then(|r| r.beta_star);
    let only_beta =
        params.iter().all(|p| p == "beta") && runs.iter().all(|r| r.param("beta").is_some());
    let phase_names: Vec<String> = first
        .map(|r| r.phases.iter().map(|p| p.name.clone()).collect())
        .unwrap_or_default();
    let boundary = if only_beta && !runs.is_empty() {
        phase_names
            .iter()
            .enumerate()
            .map(|(k, name)| {
                let results: Vec<(f64, Class)> = runs
                    .iter()
                    .filter_map(|r| {
                        Some((
                            r.param("beta")?,
                            r.phases.get(k).map_or(Class::Aborted, |p| p.class.class),
                        ))
                    })
                    .collect();
                let b = bisect::bracket(&results);
                let boundary = b.boundary();
                let sigma: Vec<(f64, f64)> = runs
                    .iter()
                    .filter_map(|r| Some((r.param("beta")?, r.phases.get(k)?.class.growth_per_s)))
                    .collect();
                PhaseBoundary {
                    phase: name.clone(),
                    bracket: b,
                    boundary,
                    beta_star,
                    ratio: boundary.zip(beta_star).map(|(m, s)| m / s),
                    growth_zero: growth_zero(&sigma),
                }
            })
            .collect()
    } else {
        Vec::new()
    };
    SweepReport {
        scenario: first.map(|r| r.scenario.clone()).unwrap_or_default(),
        file: first.map(|r| r.file.clone()).unwrap_or_default(),
        plant: first.map(|r| r.plant.clone()).unwrap_or_default(),
        params,
        beta_star,
        settings: first.map(|r| r.settings.clone()).unwrap_or(Settings {
            hold_s: 0.0,
            probe_rad: 0.0,
            growth_tol: 0.0,
            amplitude_tol_m: 0.0,
            lockstep: false,
        }),
        runs,
        boundary,
    }
}

fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.6e}")
    } else {
        String::new()
    }
}

/// `sweep.csv`: one row per run and phase.
pub fn csv(r: &SweepReport) -> String {
    let mut out = String::from("run,dir,bisection,repeat");
    for p in &r.params {
        let _ = write!(out, ",{p}");
    }
    out.push_str(",phase,class,final_rms_error_m,final_max_error_m,amplitude_m,amplitude_all,amplitude_channel,frequency_hz,growth_per_s,growth_channel,reason\n");
    for run in &r.runs {
        for p in &run.phases {
            let _ = write!(
                out,
                "{},{},{},{}",
                run.index,
                run.dir,
                u8::from(run.bisection),
                run.repeat
            );
            for name in &r.params {
                let _ = write!(
                    out,
                    ",{}",
                    run.param(name).map_or(String::new(), |v| format!("{v}"))
                );
            }
            let c = &p.class;
            let _ = writeln!(
                out,
                ",{},{},{},{},{},{},{},{},{},{},\"{}\"",
                p.name,
                c.class.name(),
                num(p.final_rms_error_m),
                num(p.final_max_error_m),
                num(c.amplitude_m),
                num(c.amplitude_all),
                c.amplitude_channel,
                c.frequency_hz.map_or(String::new(), num),
                num(c.growth_per_s),
                c.growth_channel,
                c.reason.replace('"', "'")
            );
        }
    }
    out
}

fn opt(v: Option<f64>, prec: usize) -> String {
    v.map_or_else(|| "-".to_string(), |x| format!("{x:.prec$}"))
}

/// The table printed at the end of a sweep.
pub fn render(r: &SweepReport) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "sweep {} ({}, plant {}): {} runs, beta* {}",
        r.scenario,
        r.file,
        r.plant,
        r.runs.len(),
        opt(r.beta_star, 4)
    );
    let _ = write!(out, "{:>4} ", "run");
    for p in &r.params {
        let _ = write!(out, "{p:>10} ");
    }
    let _ = writeln!(
        out,
        " phase        class        rms_err_m   amplitude   freq_Hz  growth_1/s"
    );
    for run in &r.runs {
        for p in &run.phases {
            let _ = write!(out, "{:>4} ", run.index);
            for name in &r.params {
                let _ = write!(
                    out,
                    "{:>10} ",
                    run.param(name).map_or("-".into(), |v| format!("{v:.5}"))
                );
            }
            let c = &p.class;
            let e = |v: f64| {
                if v.is_finite() {
                    format!("{v:.3e}")
                } else {
                    "-".into()
                }
            };
            let _ = writeln!(
                out,
                " {:<12} {:<11} {:>10} {:>11} {:>9} {:>11}",
                p.name,
                c.class.name(),
                e(p.final_rms_error_m),
                e(c.amplitude_all),
                opt(c.frequency_hz, 4),
                e(c.growth_per_s)
            );
        }
    }
    for b in &r.boundary {
        let _ = writeln!(
            out,
            "{}: boundary beta = {} (last converged {}, first non-converged {}), beta* = {}, ratio {}; growth rate crosses 0 at beta = {}",
            b.phase,
            opt(b.boundary, 4),
            opt(b.bracket.last_converged, 4),
            opt(b.bracket.first_non_converged, 4),
            opt(b.beta_star, 4),
            opt(b.ratio, 4),
            opt(b.growth_zero, 4)
        );
    }
    out
}

fn svg_text(x: i32, y: i32, size: u32, anchor: &str, colour: &str, text: &str) -> String {
    let esc = text
        .replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;");
    format!("<text x=\"{x}\" y=\"{y}\" font-family=\"sans-serif\" font-size=\"{size}\" fill=\"{colour}\" text-anchor=\"{anchor}\">{esc}</text>\n")
}

fn plot_error(e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

fn colour(k: usize) -> RGBColor {
    let c = Palette99::pick(k).to_rgba();
    RGBColor(c.0, c.1, c.2)
}

/// `stability.svg`: x = the first parameter, y (log) = final RMS position error (solid) and
/// oscillation amplitude (dashed, all channels) per phase; filled markers converged, hollow
/// not; beta* (black) and each phase's measured boundary (its colour) as vertical lines.
pub fn stability_svg(r: &SweepReport) -> std::io::Result<String> {
    const W: u32 = 900;
    const H: u32 = 560;
    let Some(xname) = r.params.first().cloned().or_else(|| {
        r.runs
            .first()
            .and_then(|x| x.params.first())
            .map(|p| p.name.clone())
    }) else {
        return Err(std::io::Error::other("no parameter to plot"));
    };
    let nphase = r.runs.first().map_or(0, |x| x.phases.len());
    let floor = 1e-9;
    let mut pts: Vec<Vec<(f64, f64, f64, bool)>> = vec![Vec::new(); nphase];
    for run in &r.runs {
        let Some(x) = run.param(&xname) else { continue };
        for (k, p) in run.phases.iter().enumerate().take(nphase) {
            let y1 = if p.final_rms_error_m.is_finite() {
                p.final_rms_error_m.max(floor)
            } else {
                f64::NAN
            };
            let y2 = if p.class.amplitude_all.is_finite() {
                p.class.amplitude_all.max(floor)
            } else {
                f64::NAN
            };
            pts[k].push((x, y1, y2, p.class.class == Class::Converged));
        }
    }
    for v in &mut pts {
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    let xs = pts
        .iter()
        .flatten()
        .map(|p| p.0)
        .chain(r.beta_star.filter(|_| xname == "beta"));
    let (mut x0, mut x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    if !(x0.is_finite() && x1 > x0) {
        (x0, x1) = (x0 - 1.0, x0 + 1.0);
        if !x0.is_finite() {
            (x0, x1) = (0.0, 1.0);
        }
    }
    let pad = (x1 - x0) * 0.05;
    let (x0, x1) = (x0 - pad, x1 + pad);
    let ys = pts
        .iter()
        .flatten()
        .flat_map(|p| [p.1, p.2])
        .filter(|y| y.is_finite());
    let (mut y0, mut y1) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
        (a.min(y), b.max(y))
    });
    if !(y0.is_finite() && y1 > y0) {
        (y0, y1) = (1e-6, 1.0);
    }
    let (y0, y1) = (
        10f64.powf(y0.log10().floor()),
        10f64.powf(y1.log10().ceil()).max(y0 * 10.0),
    );
    let mut svg = String::new();
    let mut texts = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .margin(70)
            .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
            .map_err(plot_error)?;
        let grey = RGBColor(215, 215, 215);
        let mut d = y0;
        while d <= y1 * 1.0001 {
            chart
                .draw_series(LineSeries::new(
                    vec![(x0, d), (x1, d)],
                    grey.stroke_width(1),
                ))
                .map_err(plot_error)?;
            let (px, py) = chart.backend_coord(&(x0, d));
            texts.push_str(&svg_text(
                px - 6,
                py + 4,
                12,
                "end",
                "black",
                &format!("1e{}", d.log10().round()),
            ));
            d *= 10.0;
        }
        let step = (x1 - x0) / 8.0;
        for k in 0..=8 {
            let x = x0 + step * k as f64;
            let (px, py) = chart.backend_coord(&(x, y0));
            texts.push_str(&svg_text(
                px,
                py + 18,
                12,
                "middle",
                "black",
                &format!("{x:.3}"),
            ));
        }
        chart
            .draw_series(LineSeries::new(
                vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)],
                BLACK.stroke_width(1),
            ))
            .map_err(plot_error)?;
        if let Some(bs) = r.beta_star.filter(|_| xname == "beta") {
            chart
                .draw_series(LineSeries::new(
                    vec![(bs, y0), (bs, y1)],
                    BLACK.stroke_width(2),
                ))
                .map_err(plot_error)?;
            let (px, py) = chart.backend_coord(&(bs, y1));
            texts.push_str(&svg_text(
                px + 4,
                py + 14,
                13,
                "start",
                "black",
                &format!("beta* = {bs:.4}"),
            ));
        }
        for (k, v) in pts.iter().enumerate() {
            let col = colour(k);
            chart
                .draw_series(LineSeries::new(
                    v.iter().filter(|p| p.1.is_finite()).map(|p| (p.0, p.1)),
                    col.stroke_width(2),
                ))
                .map_err(plot_error)?;
            chart
                .draw_series(DashedLineSeries::new(
                    v.iter().filter(|p| p.2.is_finite()).map(|p| (p.0, p.2)),
                    6,
                    4,
                    col.stroke_width(1),
                ))
                .map_err(plot_error)?;
            for p in v.iter().filter(|p| p.1.is_finite()) {
                let style = if p.3 {
                    col.filled()
                } else {
                    col.stroke_width(2)
                };
                chart
                    .draw_series(std::iter::once(Circle::new((p.0, p.1), 4, style)))
                    .map_err(plot_error)?;
            }
            if let Some(b) = r.boundary.get(k).and_then(|b| b.boundary) {
                chart
                    .draw_series(DashedLineSeries::new(
                        vec![(b, y0), (b, y1)],
                        3,
                        3,
                        col.stroke_width(2),
                    ))
                    .map_err(plot_error)?;
            }
            let name = r
                .runs
                .first()
                .and_then(|x| x.phases.get(k))
                .map_or(String::new(), |p| p.name.clone());
            let bound = r
                .boundary
                .get(k)
                .and_then(|b| b.boundary)
                .map_or(String::new(), |b| format!(", boundary {b:.4}"));
            let hex = format!("#{:02x}{:02x}{:02x}", col.0, col.1, col.2);
            texts.push_str(&svg_text(
                80,
                86 + 16 * k as i32,
                13,
                "start",
                &hex,
                &format!("{name}{bound}"),
            ));
        }
        root.present().map_err(plot_error)?;
    }
    texts.push_str(&svg_text(
        W as i32 / 2,
        28,
        16,
        "middle",
        "black",
        &format!("{}: stability map over {xname}", r.scenario),
    ));
    texts.push_str(&svg_text(
        W as i32 / 2,
        H as i32 - 18,
        13,
        "middle",
        "black",
        &xname,
    ));
    texts.push_str(&svg_text(
        W as i32 - 75,
        50,
        12,
        "end",
        "black",
        "solid: final RMS position error [m]; dashed: oscillation amplitude [m or rad]",
    ));
    texts.push_str(&svg_text(
        W as i32 - 75,
        64,
        12,
        "end",
        "black",
        "filled: converged; hollow: limit cycle / diverged / aborted",
    ));
    Ok(match svg.rfind("</svg>") {
        Some(k) => format!("{}{}{}", &svg[..k], texts, &svg[k..]),
        None => svg + &texts,
    })
}

/// Write sweep.json, sweep.csv and stability.svg into `dir`.
///
/// # Errors
/// I/O and serialisation errors.
pub fn write_all(r: &SweepReport, dir: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let json = serde_json::to_string_pretty(r).map_err(std::io::Error::other)?;
    std::fs::write(dir.join("sweep.json"), json + "\n")?;
    std::fs::write(dir.join("sweep.csv"), csv(r))?;
    std::fs::write(dir.join("stability.svg"), stability_svg(r)?)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn growth_zero_interpolates_the_sign_change() {
        // sigma = 2 (beta - 3): zero at 3 exactly.
        let s: Vec<(f64, f64)> = [1.0, 2.5, 3.5, 5.0, f64::NAN]
            .iter()
            .map(|&b| (b, 2.0 * (b - 3.0)))
            .collect();
        assert!((growth_zero(&s).unwrap() - 3.0).abs() < 1e-12);
        assert_eq!(growth_zero(&[(1.0, -1.0), (2.0, f64::NEG_INFINITY)]), None);
        assert_eq!(growth_zero(&[(1.0, 1.0), (2.0, 2.0)]), None);
    }
}
