//! Classification of one phase of a run from its tracking errors e_i = r + h_i - y_i (all six
//! channels, every agent): converged, limit cycle (amplitude, frequency), diverged (growing,
//! non-finite, beyond a bound) or aborted (failsafe, lost agents, run error). Pure: samples in,
//! verdict out.
//!
//! The window is cut into sub-windows; in each the half peak-to-peak amplitude of every
//! (agent, channel) series is taken (independent of where the oscillation is centred, so a
//! steady-state offset does not count), and the growth rate sigma is the least-squares slope of
//! ln(amplitude) against time. A channel whose amplitude grows by more than `growth_tol` from the
//! first to the last sub-window is growing; a position oscillation that neither grows nor
//! decays and stays above `amplitude_tol` is a limit cycle.

use crate::runner::Trace;
use serde::{Deserialize, Serialize};

/// Channels: x, y, z (m), roll, pitch, yaw (rad).
const CH: usize = 6;
const NAMES: [&str; CH] = ["x", "y", "z", "roll", "pitch", "yaw"];

/// The verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Class {
    /// The tracking errors settle (no growth, no oscillation above the tolerance).
    Converged,
    /// A position oscillation that neither grows nor decays, above the tolerance.
    LimitCycle,
    /// Growing, non-finite or beyond a bound.
    Diverged,
    /// Failsafe, lost agents or a run error.
    Aborted,
}

impl Class {
    /// Name in run.json.
    pub fn name(self) -> &'static str {
        match self {
            Class::Converged => "converged",
            Class::LimitCycle => "limit_cycle",
            Class::Diverged => "diverged",
            Class::Aborted => "aborted",
        }
    }
}

/// Thresholds of the classification.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClassifyOptions {
    /// A position oscillation (half peak-to-peak, last sub-window) at most this is converged, m
    /// (the scenario's `checks.final_max_error_m`).
    pub amplitude_tol: f64,
    /// Relative amplitude change first -> last sub-window beyond which a channel is growing
    /// (> +tol) or decaying (< -tol).
    pub growth_tol: f64,
    /// Amplitudes below this (m or rad) are noise: no growth is read from them.
    pub floor: f64,
    /// Any position error beyond this is diverged, m.
    pub bound_m: f64,
    /// Number of sub-windows (>= 2).
    pub subwindows: usize,
}

impl ClassifyOptions {
    /// Defaults for a scenario whose check is `final_max_error_m`.
    pub fn for_tolerance(final_max_error_m: f64) -> ClassifyOptions {
        ClassifyOptions {
            amplitude_tol: final_max_error_m,
            growth_tol: 0.02,
            floor: 1e-3 * final_max_error_m,
            bound_m: 1e3,
            subwindows: 4,
        }
    }
}

/// The verdict on one phase, with the numbers it rests on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhaseClass {
    /// The verdict.
    pub class: Class,
    /// Why, in words.
    pub reason: String,
    /// Half peak-to-peak position error in the last sub-window, worst agent and axis, m.
    #[serde(with = "crate::sweep::report::nullable")]
    pub amplitude_m: f64,
    /// The same over all six channels (m or rad), and the channel it is in.
    #[serde(with = "crate::sweep::report::nullable")]
    pub amplitude_all: f64,
    /// Channel of the largest amplitude.
    pub amplitude_channel: String,
    /// Frequency of the oscillation in the reported channel (midline crossings in the second
    /// half of the window), Hz; None with fewer than two crossings.
    pub frequency_hz: Option<f64>,
    /// Largest growth rate over the channels above the floor, 1/s (negative: decaying), and
    /// its channel.
    #[serde(with = "crate::sweep::report::nullable")]
    pub growth_per_s: f64,
    /// Channel of the fastest growth.
    pub growth_channel: String,
    /// The analysis window, s.
    #[serde(with = "window")]
    pub window_s: [f64; 2],
}

impl PhaseClass {
    /// A phase the run did not fly to its end (failsafe, lost agent, run error).
    pub fn aborted(reason: impl Into<String>) -> PhaseClass {
        PhaseClass {
            class: Class::Aborted,
            reason: reason.into(),
            amplitude_m: f64::NAN,
            amplitude_all: f64::NAN,
            amplitude_channel: String::new(),
            frequency_hz: None,
            growth_per_s: f64::NAN,
            growth_channel: String::new(),
            window_s: [f64::NAN, f64::NAN],
        }
    }
}

/// [f64; 2] with nullable entries (an aborted phase has no window).
mod window {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[f64; 2], s: S) -> Result<S::Ok, S::Error> {
        v.map(|x| x.is_finite().then_some(x)).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
        Ok(<[Option<f64>; 2]>::deserialize(d)?.map(|x| x.unwrap_or(f64::NAN)))
    }
}

/// Least-squares slope of y against x.
fn slope(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    if sxx > 0.0 {
        sxy / sxx
    } else {
        0.0
    }
}

/// Midline crossings of one series over the sample range: frequency in Hz.
fn frequency(t: &[f64], x: &[f64]) -> Option<f64> {
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let mid = (lo + hi) / 2.0;
    let mut crossings = Vec::new();
    for k in 1..x.len() {
        let (a, b) = (x[k - 1] - mid, x[k] - mid);
        if (a < 0.0) != (b < 0.0) {
            // Linear interpolation of the crossing instant.
            let f = if b != a { a / (a - b) } else { 0.0 };
            crossings.push(t[k - 1] + f * (t[k] - t[k - 1]));
        }
    }
    if crossings.len() < 3 {
        return None;
    }
    let span = crossings[crossings.len() - 1] - crossings[0];
    (span > 0.0).then(|| (crossings.len() - 1) as f64 / (2.0 * span))
}

/// Classify a phase from the samples of its window: `t[k]` and, per sample, every agent's error
/// vector `e[k][i]` (r + h_i - y_i; lost agents already left out by the caller).
pub fn classify(t: &[f64], e: &[Vec<[f64; CH]>], o: &ClassifyOptions) -> PhaseClass {
    let window_s = [
        t.first().copied().unwrap_or(f64::NAN),
        t.last().copied().unwrap_or(f64::NAN),
    ];
    let mut out = PhaseClass {
        class: Class::Converged,
        reason: String::new(),
        amplitude_m: 0.0,
        amplitude_all: 0.0,
        amplitude_channel: String::new(),
        frequency_hz: None,
        growth_per_s: f64::NEG_INFINITY,
        growth_channel: String::new(),
        window_s,
    };
    let m = o.subwindows.max(2);
    if t.len() < 2 * m || e.is_empty() {
        return PhaseClass::aborted(format!("too few samples in the window ({})", t.len()));
    }
    let agents = e[0].len();
    if let Some(k) = e
        .iter()
        .position(|s| s.iter().flatten().any(|v| !v.is_finite()))
    {
        out.class = Class::Diverged;
        out.reason = format!("non-finite error at t = {:.3} s", t[k]);
        return out;
    }
    let worst_pos = e
        .iter()
        .flatten()
        .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
        .fold(0.0, f64::max);
    if worst_pos > o.bound_m {
        out.class = Class::Diverged;
        out.reason = format!(
            "position error {worst_pos:.3e} m beyond the bound {} m",
            o.bound_m
        );
        out.amplitude_m = worst_pos;
        return out;
    }
    // Sub-window boundaries by sample time.
    let (t0, t1) = (window_s[0], window_s[1]);
    let width = (t1 - t0) / m as f64;
    let sub = |k: usize| (((t[k] - t0) / width) as usize).min(m - 1);
    // amp[c][w] = max over agents of half peak-to-peak in sub-window w; arg = (agent) of the last.
    let mut lo = vec![vec![[f64::INFINITY; CH]; m]; agents];
    let mut hi = vec![vec![[f64::NEG_INFINITY; CH]; m]; agents];
    for (k, s) in e.iter().enumerate() {
        let w = sub(k);
        for (i, v) in s.iter().enumerate() {
            for c in 0..CH {
                lo[i][w][c] = lo[i][w][c].min(v[c]);
                hi[i][w][c] = hi[i][w][c].max(v[c]);
            }
        }
    }
    let centres: Vec<f64> = (0..m).map(|w| t0 + (w as f64 + 0.5) * width).collect();
    let span = centres[m - 1] - centres[0];
    let mut rel = [f64::NAN; CH];
    let mut last_amp = [0.0f64; CH];
    let mut last_agent = [0usize; CH];
    for c in 0..CH {
        let amps: Vec<f64> = (0..m)
            .map(|w| {
                (0..agents)
                    .map(|i| (hi[i][w][c] - lo[i][w][c]).max(0.0) / 2.0)
                    .fold(0.0, f64::max)
            })
            .collect();
        last_amp[c] = amps[m - 1];
        last_agent[c] = (0..agents)
            .max_by(|&a, &b| {
                (hi[a][m - 1][c] - lo[a][m - 1][c]).total_cmp(&(hi[b][m - 1][c] - lo[b][m - 1][c]))
            })
            .unwrap_or(0);
        if amps[m - 1] < o.floor {
            continue;
        }
        let sigma = if amps.iter().all(|&a| a > 0.0) {
            slope(&centres, &amps.iter().map(|a| a.ln()).collect::<Vec<_>>())
        } else {
            // An exactly flat stretch earlier on and motion now: growing.
            f64::INFINITY
        };
        rel[c] = (sigma * span).exp() - 1.0;
        if sigma > out.growth_per_s {
            out.growth_per_s = sigma;
            out.growth_channel = NAMES[c].to_string();
        }
    }
    let pos_c = (0..3)
        .max_by(|&a, &b| last_amp[a].total_cmp(&last_amp[b]))
        .unwrap_or(0);
    let all_c = (0..CH)
        .max_by(|&a, &b| last_amp[a].total_cmp(&last_amp[b]))
        .unwrap_or(0);
    out.amplitude_m = last_amp[pos_c];
    out.amplitude_all = last_amp[all_c];
    out.amplitude_channel = NAMES[all_c].to_string();
    let series = |c: usize| {
        let i = last_agent[c];
        let half = t0 + (t1 - t0) / 2.0;
        let ks: Vec<usize> = (0..t.len()).filter(|&k| t[k] >= half).collect();
        let tt: Vec<f64> = ks.iter().map(|&k| t[k]).collect();
        let xx: Vec<f64> = ks.iter().map(|&k| e[k][i][c]).collect();
        frequency(&tt, &xx)
    };
    let growing = (0..CH)
        .filter(|&c| rel[c] > o.growth_tol)
        .max_by(|&a, &b| rel[a].total_cmp(&rel[b]));
    if let Some(c) = growing {
        out.class = Class::Diverged;
        out.frequency_hz = series(c);
        out.reason = format!(
            "{} amplitude grows {:+.1} % over the window (sigma = {:.3e} 1/s, last {:.3e})",
            NAMES[c],
            100.0 * rel[c],
            out.growth_per_s,
            last_amp[c]
        );
        return out;
    }
    if out.amplitude_m <= o.amplitude_tol {
        out.reason = format!(
            "position oscillation {:.3e} m within {} m, nothing growing",
            out.amplitude_m, o.amplitude_tol
        );
        return out;
    }
    out.frequency_hz = series(pos_c);
    if rel[pos_c] < -o.growth_tol {
        out.reason = format!(
            "{} still decaying ({:+.1} % over the window), {:.3e} m",
            NAMES[pos_c],
            100.0 * rel[pos_c],
            out.amplitude_m
        );
        return out;
    }
    out.class = Class::LimitCycle;
    out.reason = format!(
        "sustained {} oscillation {:.3e} m ({:+.1} % over the window){}",
        NAMES[pos_c],
        out.amplitude_m,
        100.0 * rel[pos_c],
        out.frequency_hz
            .map_or(String::new(), |f| format!(" at {f:.3} Hz"))
    );
    out
}

/// Why a phase ending at `phase_end_s` was not flown through, from the run's outcome: the run
/// stopped early, or an agent was lost (silent, or out of OFFBOARD: its failsafe took over)
/// before the phase end.
pub fn abort_reason(trace: &Trace, phase_end_s: f64) -> Option<String> {
    if let Some(l) = trace
        .lost
        .iter()
        .filter(|l| l.t_lost_s < phase_end_s)
        .min_by(|a, b| a.t_lost_s.total_cmp(&b.t_lost_s))
    {
        return Some(format!(
            "agent {} lost at t = {:.2} s: {}",
            l.agent + 1,
            l.t_lost_s,
            l.reason
        ));
    }
    let stopped = trace.start_s + trace.sim_time_s;
    if !trace.completed && stopped < phase_end_s - 1e-9 {
        return Some(format!(
            "run stopped at t = {stopped:.2} s: {}",
            trace.failure.as_deref().unwrap_or("not completed")
        ));
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runner::LostAgent;
    use std::f64::consts::TAU;

    /// Two agents, the first with x error f(t), the second a tenth of it; others zero.
    fn signal(f: impl Fn(f64) -> f64) -> (Vec<f64>, Vec<Vec<[f64; CH]>>) {
        let t: Vec<f64> = (0..=1000).map(|k| 10.0 + k as f64 * 0.01).collect();
        let e = t
            .iter()
            .map(|&t| {
                let v = f(t);
                vec![
                    [v, 0.0, 0.0, 0.0, 0.0, 0.0],
                    [0.1 * v, 0.0, 0.0, 0.0, 0.0, 0.0],
                ]
            })
            .collect();
        (t, e)
    }

    fn opts() -> ClassifyOptions {
        ClassifyOptions::for_tolerance(0.1)
    }

    #[test]
    fn decaying_oscillation_converges() {
        let (t, e) = signal(|t| 1.0 * (-0.5 * t).exp() * (TAU * 1.0 * t).sin());
        let c = classify(&t, &e, &opts());
        assert_eq!(c.class, Class::Converged, "{c:?}");
        // Closed form: the amplitude envelope decays at 0.5 1/s.
        assert!((c.growth_per_s + 0.5).abs() < 0.05, "{}", c.growth_per_s);
    }

    #[test]
    fn slow_decay_above_tolerance_is_still_converging() {
        let (t, e) = signal(|t| 2.0 * (-0.05 * t).exp() * (TAU * 0.5 * t).sin());
        let c = classify(&t, &e, &opts());
        assert_eq!(c.class, Class::Converged, "{c:?}");
        assert!(c.reason.contains("decaying"), "{}", c.reason);
        assert!(c.amplitude_m > 0.1);
    }

    #[test]
    fn sustained_oscillation_is_a_limit_cycle_with_its_amplitude_and_frequency() {
        let (t, e) = signal(|t| 0.1 + 0.3 * (TAU * 0.8 * t + 0.3).sin());
        let c = classify(&t, &e, &opts());
        assert_eq!(c.class, Class::LimitCycle, "{c:?}");
        assert!((c.amplitude_m - 0.3).abs() < 0.005, "{}", c.amplitude_m);
        let f = c.frequency_hz.unwrap();
        assert!((f - 0.8).abs() < 0.02, "{f}");
        assert!(c.growth_per_s.abs() < 0.01);
    }

    #[test]
    fn the_same_oscillation_below_tolerance_converges() {
        let (t, e) = signal(|t| 0.05 * (TAU * 0.8 * t).sin());
        assert_eq!(classify(&t, &e, &opts()).class, Class::Converged);
    }

    #[test]
    fn growing_oscillation_diverges_even_while_small() {
        let (t, e) = signal(|t| 1e-3 * (0.2 * t).exp() * (TAU * 0.3 * t).sin());
        let c = classify(&t, &e, &opts());
        assert_eq!(c.class, Class::Diverged, "{c:?}");
        assert!((c.growth_per_s - 0.2).abs() < 0.02, "{}", c.growth_per_s);
        assert_eq!(c.growth_channel, "x");
        assert!((c.frequency_hz.unwrap() - 0.3).abs() < 0.03);
    }

    #[test]
    fn growth_in_an_attitude_channel_is_seen() {
        let (t, mut e) = signal(|_| 0.0);
        for (k, s) in e.iter_mut().enumerate() {
            s[0][5] = 0.01 * (0.05 * t[k]).exp() * (TAU * 0.02 * t[k] * 10.0).sin();
        }
        let c = classify(&t, &e, &opts());
        assert_eq!(c.class, Class::Diverged, "{c:?}");
        assert_eq!(c.growth_channel, "yaw");
    }

    #[test]
    fn growth_below_the_tolerance_boundary() {
        // sigma * span just inside and outside ln(1.02): span = 7.5 s here.
        let span = 7.5;
        for (sigma, want) in [
            (0.98 * 1.02f64.ln() / span, Class::Converged),
            (1.02 * 1.02f64.ln() / span, Class::Diverged),
        ] {
            let (t, e) = signal(|t| 0.01 * (sigma * t).exp() * (TAU * 2.0 * t).sin());
            assert_eq!(classify(&t, &e, &opts()).class, want, "sigma {sigma}");
        }
    }

    #[test]
    fn non_finite_and_out_of_bounds_diverge() {
        let (t, mut e) = signal(|t| t.sin());
        e[500][1][2] = f64::NAN;
        assert_eq!(classify(&t, &e, &opts()).class, Class::Diverged);
        let (t, e) = signal(|t| 5e3 * t.sin());
        assert!(classify(&t, &e, &opts())
            .reason
            .contains("beyond the bound"));
    }

    #[test]
    fn steady_offset_is_not_an_oscillation() {
        let (t, e) = signal(|_| 3.0);
        let c = classify(&t, &e, &opts());
        assert_eq!(c.class, Class::Converged);
        assert_eq!(c.amplitude_m, 0.0);
    }

    #[test]
    fn failsafe_and_lost_agents_abort_the_phases_they_reach() {
        // Vehicle 3 drops into its offboard-loss failsafe (Hold) at 12.5 s: the runner loses it.
        // Phase 1 (ends 10 s) was flown; phase 2 (ends 20 s) is aborted.
        let mut tr = Trace::new("sitl", Vec::new(), 0, 0, 20.0);
        tr.lost.push(LostAgent {
            agent: 2,
            t_lost_s: 12.5,
            t_dropped_s: 15.5,
            reason: "left OFFBOARD (mode Hold, armed)".into(),
        });
        assert_eq!(abort_reason(&tr, 10.0), None);
        let r = abort_reason(&tr, 20.0).unwrap();
        assert!(
            r.contains("agent 3 lost at t = 12.50 s") && r.contains("Hold"),
            "{r}"
        );
        // A run that stopped at 14 s (the fleet link died).
        let mut tr = Trace::new("sitl", Vec::new(), 0, 0, 14.0);
        tr.completed = false;
        tr.failure = Some("fleet: vehicle 1 silent".into());
        assert_eq!(abort_reason(&tr, 10.0), None);
        let r = abort_reason(&tr, 20.0).unwrap();
        assert!(
            r.contains("stopped at t = 14.00 s") && r.contains("silent"),
            "{r}"
        );
        assert_eq!(
            abort_reason(&Trace::new("sitl", Vec::new(), 0, 0, 20.0), 20.0),
            None
        );
    }
}
