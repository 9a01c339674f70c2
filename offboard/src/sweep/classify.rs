//! Classification of one phase of a run from its tracking errors e_i = r + h_i - y_i (all six
//! channels, every agent): converged, limit cycle (amplitude, frequency), diverged (growing,
//! non-finite, beyond a bound) or aborted (failsafe, lost agents, run error). Pure: samples in,
//! verdict out.
//!
//! The classifier takes its noise level from the signal itself, so the same defaults work for
//! noise-free (ideal) runs and for runs flown on an estimate (vision: mm, gnss: cm..m): per
//! series a white-noise sigma from the fourth differences, amplitudes compared with
//! max(absolute floor or tolerance, k x noise), and growth decided by the statistical
//! significance of the trend of ln(envelope) (its slope in standard errors against Student's
//! t), not by a relative change alone. docs/sweep.md gives the rule and its reasoning.

use crate::runner::Trace;
use serde::{Deserialize, Serialize};

/// Largest coefficient of variation of the half-periods between turning points for the
/// logarithmic-decrement trend: looser than a limit cycle's `period_cv` (the first small
/// cycles of a growing oscillation have noisy turning points), tighter than the 0.5..1.2 the
/// turning points of the EKF's noise show in the case study's vision runs.
const PEAK_CV: f64 = 0.4;

// Channels: x, y, z (m), roll, pitch, yaw (rad).
use crate::plant::{CHANNELS as CH, CHANNEL_NAMES as NAMES};

/// The verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Class {
    /// Settled within the tolerance (or the noise), or still decaying, nothing growing.
    Converged,
    /// A sustained motion above the tolerance and the noise, neither growing nor decaying
    /// (its frequency given when the period is consistent).
    LimitCycle,
    /// Growing, non-finite, or beyond the bound.
    Diverged,
    /// Not flown through (failsafe, lost agent, run error).
    Aborted,
}

impl Class {
    /// The name in sweep.json / sweep.csv.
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
    /// A settled position oscillation at most this is converged, m (the scenario's
    /// `checks.final_max_error_m`); the threshold is raised to `noise_k` x the series' noise.
    pub amplitude_tol: f64,
    /// Relative amplitude change between the first and the last sub-window beyond which a
    /// statistically significant trend counts as growing (> +tol) or decaying (< -tol).
    pub growth_tol: f64,
    /// Absolute amplitude floor (m or rad): envelopes below max(floor, noise_k x noise) are
    /// noise, no growth is read from them.
    pub floor: f64,
    /// How many noise sigmas an amplitude must exceed to be told apart from the noise.
    pub noise_k: f64,
    /// One-sided false-alarm probability of the growth / decay test per channel and method.
    pub alpha: f64,
    /// Largest coefficient of variation of the half-periods for a consistent period.
    pub period_cv: f64,
    /// Any position error beyond this is diverged, m.
    pub bound_m: f64,
    /// Number of sub-windows (>= 4: the trend test needs two degrees of freedom).
    pub subwindows: usize,
}

impl ClassifyOptions {
    /// Defaults for a scenario whose check is `final_max_error_m`.
    pub fn for_tolerance(final_max_error_m: f64) -> ClassifyOptions {
        ClassifyOptions {
            amplitude_tol: final_max_error_m,
            growth_tol: 0.02,
            floor: 1e-3 * final_max_error_m,
            noise_k: 4.0,
            alpha: 1e-4,
            period_cv: 0.25,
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
    /// Settled amplitude of the position error, worst agent and axis, m: sqrt(2) x its RMS
    /// about the mean over the second half of the window with the white noise's variance
    /// taken out, or the last sub-window's half peak-to-peak less `noise_k` x the noise when
    /// that is larger.
    #[serde(with = "crate::sweep::report::nullable")]
    pub amplitude_m: f64,
    /// The same over all six channels (m or rad), and the channel it is in.
    #[serde(with = "crate::sweep::report::nullable")]
    pub amplitude_all: f64,
    /// Channel of `amplitude_all` (x, y, z, roll, pitch, yaw).
    pub amplitude_channel: String,
    /// Frequency of the oscillation in the reported channel (hysteresis crossings of its
    /// mean over the window, or its turning points), Hz; None with fewer than three, and for
    /// a limit cycle without a consistent period.
    pub frequency_hz: Option<f64>,
    /// Largest growth rate over the channels above their noise floor, 1/s (negative:
    /// decaying): slope of ln(envelope) over the sub-windows.
    #[serde(with = "crate::sweep::report::nullable")]
    pub growth_per_s: f64,
    /// Channel of `growth_per_s`.
    pub growth_channel: String,
    /// White-noise sigma of the position error (robust, from fourth differences), worst
    /// agent and axis, m.
    #[serde(default = "nan", with = "crate::sweep::report::nullable")]
    pub noise_m: f64,
    /// The analysis window, s.
    #[serde(with = "window")]
    pub window_s: [f64; 2],
}

fn nan() -> f64 {
    f64::NAN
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
            noise_m: f64::NAN,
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

/// A least-squares line y = a + b x with the standard error of its slope.
#[derive(Debug, Clone, Copy)]
struct Trend {
    slope: f64,
    se: f64,
    n: usize,
}

impl Trend {
    fn fit(x: &[f64], y: &[f64]) -> Trend {
        let n = x.len();
        let nf = n as f64;
        let (mx, my) = (x.iter().sum::<f64>() / nf, y.iter().sum::<f64>() / nf);
        let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
        let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
        if sxx.is_nan() || sxx <= 0.0 || n < 3 {
            return Trend {
                slope: 0.0,
                se: f64::INFINITY,
                n,
            };
        }
        let slope = sxy / sxx;
        let rss: f64 = x
            .iter()
            .zip(y)
            .map(|(a, b)| (b - my - slope * (a - mx)).powi(2))
            .sum();
        Trend {
            slope,
            se: (rss / (nf - 2.0) / sxx).sqrt(),
            n,
        }
    }

    /// The slope in standard errors (infinite for an exact line).
    fn t(&self) -> f64 {
        if self.se > 0.0 {
            self.slope / self.se
        } else if self.se == 0.0 && self.slope != 0.0 {
            self.slope.signum() * f64::INFINITY
        } else {
            0.0
        }
    }

    /// Whether the slope differs from 0 in its direction `sign` at one-sided level `alpha`.
    fn significant(&self, sign: f64, alpha: f64) -> bool {
        self.n >= 4 && sign * self.t() > t_quantile(self.n - 2, alpha)
    }
}

/// One-sided upper quantile of Student's t with `dof` degrees of freedom at level `alpha`
/// (tabulated for 1e-3 and 1e-4, standard tables; another alpha takes the nearer smaller
/// one). Between table rows the row of fewer degrees of freedom is used (conservative).
fn t_quantile(dof: usize, alpha: f64) -> f64 {
    const DOF: [usize; 16] = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 12, 15, 20, 30, 60, 120];
    const P1E3: [f64; 16] = [
        318.31, 22.327, 10.215, 7.173, 5.893, 5.208, 4.785, 4.501, 4.297, 4.144, 3.930, 3.733,
        3.552, 3.385, 3.232, 3.160,
    ];
    const P1E4: [f64; 16] = [
        3183.1, 70.700, 22.204, 13.034, 9.678, 8.025, 7.063, 6.442, 6.010, 5.694, 5.263, 4.880,
        4.539, 4.234, 3.955, 3.824,
    ];
    let table = if alpha >= 1e-3 { &P1E3 } else { &P1E4 };
    let row = DOF.iter().rposition(|&d| d <= dof.max(1)).unwrap_or(0);
    table[row]
}

/// Median of a copy of `v` (0 for an empty slice).
fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        (s[n / 2 - 1] + s[n / 2]) / 2.0
    }
}

/// White-noise sigma of a series: the fourth difference x[k-2] - 4x[k-1] + 6x[k] - 4x[k+1] +
/// x[k+2] of white noise has sigma sqrt(70) s, while a smooth signal of amplitude A and angular
/// frequency w sampled at dt contributes only about A (w dt)^4 (5e-4 A at 2 Hz and 50 Hz), so
/// an oscillation does not read as noise; the median absolute deviation (x 1.4826 for a normal
/// distribution) keeps single outliers and the steps of a phase change out.
fn noise_sigma(x: &[f64]) -> f64 {
    if x.len() < 5 {
        return 0.0;
    }
    let d: Vec<f64> = x
        .windows(5)
        .map(|w| w[0] - 4.0 * w[1] + 6.0 * w[2] - 4.0 * w[3] + w[4])
        .collect();
    let m = median(&d);
    let dev: Vec<f64> = d.iter().map(|v| (v - m).abs()).collect();
    1.482_6 * median(&dev) / 70f64.sqrt()
}

/// Amplitude of the oscillation in `x`: sqrt(2) x the RMS about the mean (exact for a
/// sinusoid over whole periods), with the white noise's variance `noise`^2 taken out so that
/// noise alone reads as about zero instead of as its own spread.
fn amplitude(x: &[f64], noise: f64) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    // About the first sample, so a constant series gives exactly 0.
    let n = x.len() as f64;
    let m = x.iter().map(|v| v - x[0]).sum::<f64>() / n;
    let var = x.iter().map(|v| (v - x[0] - m).powi(2)).sum::<f64>() / n;
    (2.0 * (var - noise * noise).max(0.0)).sqrt()
}

/// Crossings of the mean of `x` with hysteresis `h` (a crossing counts once the series is
/// beyond mean +- h on the other side, so noise below h adds none): (sample index, time
/// interpolated at the threshold), and the mean.
fn crossings(t: &[f64], x: &[f64], h: f64) -> (Vec<(usize, f64)>, f64) {
    let mid = x.iter().sum::<f64>() / x.len().max(1) as f64;
    let mut state = 0i8;
    let mut out = Vec::new();
    for k in 0..x.len() {
        let v = x[k] - mid;
        let s = if v > h {
            1
        } else if v < -h {
            -1
        } else {
            continue;
        };
        if s != state {
            if state != 0 && k > 0 {
                // Linear interpolation of the instant the threshold s h was passed.
                let (a, b) = (x[k - 1] - mid - f64::from(s) * h, v - f64::from(s) * h);
                let f = if b != a { a / (a - b) } else { 0.0 };
                out.push((k, t[k - 1] + f.clamp(0.0, 1.0) * (t[k] - t[k - 1])));
            }
            state = s;
        }
    }
    (out, mid)
}

/// Frequency from crossings or turning points (Hz; consecutive ones half a period apart) and whether the period is consistent (coefficient of
/// variation of the half-periods within `cv`; needs three half-periods).
fn period(cr: &[(usize, f64)], cv: f64) -> (Option<f64>, bool) {
    if cr.len() < 3 {
        return (None, false);
    }
    let span = cr[cr.len() - 1].1 - cr[0].1;
    if span.is_nan() || span <= 0.0 {
        return (None, false);
    }
    let f = (cr.len() - 1) as f64 / (2.0 * span);
    let iv: Vec<f64> = cr.windows(2).map(|w| w[1].1 - w[0].1).collect();
    let mean = iv.iter().sum::<f64>() / iv.len() as f64;
    let sd = (iv.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / iv.len() as f64).sqrt();
    (Some(f), iv.len() >= 3 && sd <= cv * mean)
}

/// Hysteresis for the crossings of a series: above its noise, and a quarter of its half
/// peak-to-peak (so an oscillation's own small ripples do not count twice).
fn hysteresis(x: &[f64], noise: f64) -> f64 {
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    (3.0 * noise).max(0.25 * (hi - lo).max(0.0) / 2.0)
}

/// Turning points of `x` with hysteresis `h` (the zigzag: a maximum is confirmed once the
/// series has fallen 2h below it, a minimum once it has risen 2h above it), so noise below h
/// adds none and no midline is needed (a growing oscillation's mean is off its centre).
fn turning_points(x: &[f64], h: f64) -> Vec<usize> {
    let mut out = Vec::new();
    let (mut lo, mut hi) = (0usize, 0usize);
    let mut dir = 0i8;
    for k in 1..x.len() {
        match dir {
            0 => {
                if x[k] < x[lo] {
                    lo = k;
                }
                if x[k] > x[hi] {
                    hi = k;
                }
                // The first departure sets the direction; where it started is not a turn.
                if x[hi] - x[lo] > 2.0 * h {
                    dir = if hi == k { 1 } else { -1 };
                }
            }
            1 => {
                if x[k] > x[hi] {
                    hi = k;
                } else if x[hi] - x[k] > 2.0 * h {
                    out.push(hi);
                    (lo, dir) = (k, -1);
                }
            }
            _ => {
                if x[k] < x[lo] {
                    lo = k;
                } else if x[k] - x[lo] > 2.0 * h {
                    out.push(lo);
                    (hi, dir) = (k, 1);
                }
            }
        }
    }
    out
}

/// Trend of ln(swing) over the half-cycles between turning points, the swing being half the
/// difference of two consecutive turning points (the logarithmic decrement: for
/// A e^(sigma t) sin(w t) consecutive peaks and troughs are half a period apart, so the
/// swings lie on a line of slope sigma); swings below `floor` raised to it; None with fewer
/// than four half-cycles or half-periods less regular than `cv` (coefficient of variation). The hysteresis is only the noise (or the floor), so the small early
/// cycles of a growing oscillation count.
fn peak_trend(t: &[f64], x: &[f64], noise: f64, floor: f64, cv: f64) -> Option<Trend> {
    let tp = turning_points(x, (3.0 * noise).max(floor));
    let at: Vec<(usize, f64)> = tp.iter().map(|&k| (k, t[k])).collect();
    // Only an oscillation has a logarithmic decrement: the turning points of coloured noise
    // are irregular, and their swings are not read as a trend.
    if tp.len() < 5 || !period(&at, cv).1 {
        return None;
    }
    let (mut ts, mut ls) = (Vec::new(), Vec::new());
    for w in tp.windows(2) {
        ts.push((t[w[0]] + t[w[1]]) / 2.0);
        ls.push(((x[w[0]] - x[w[1]]).abs() / 2.0).max(floor).ln());
    }
    Some(Trend::fit(&ts, &ls))
}

/// Classify a phase from the samples of its window: `t[k]` and, per sample, every agent's error
/// vector `e[k][i]` (r + h_i - y_i; lost agents already left out by the caller).
///
/// Per channel (x, y, z, roll, pitch, yaw) and agent: the white-noise sigma of the series
/// (fourth differences); the envelope (half peak-to-peak) in each of `subwindows` sub-windows,
/// worst agent; the settled amplitude (RMS over the second half, or half peak-to-peak of the
/// last sub-window, noise taken out of both). A channel is
/// growing when its envelope ends above the noise floor max(floor, noise_k x noise), grows by
/// more than `growth_tol` between the first and the last sub-window, and the trend is
/// significant at `alpha`: the slope of ln(envelope) over the sub-windows, or of ln(peak) over
/// the half-cycles of the worst agent, in units of its standard error, beyond Student's t
/// quantile. Not growing: converged if the settled position amplitude is within
/// max(amplitude_tol, noise_k x noise), or it is still decaying (the same test, downwards);
/// otherwise a limit cycle, with its frequency when the period is consistent (an irregular
/// sustained motion has none).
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
        noise_m: 0.0,
        window_s,
    };
    let m = o.subwindows.max(4);
    if t.len() < 2 * m.max(5) || e.is_empty() {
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
    let (t0, t1) = (window_s[0], window_s[1]);
    let width = (t1 - t0) / m as f64;
    let sub = |k: usize| (((t[k] - t0) / width) as usize).min(m - 1);
    let half = t0 + (t1 - t0) / 2.0;
    let second: Vec<usize> = (0..t.len()).filter(|&k| t[k] >= half).collect();
    let centres: Vec<f64> = (0..m).map(|w| t0 + (w as f64 + 0.5) * width).collect();
    let span = centres[m - 1] - centres[0];
    let rel = |s: f64| (s * span).exp() - 1.0;

    /// What one channel shows.
    #[derive(Clone, Copy)]
    struct Chan {
        noise: f64,
        floor: f64,
        settled: f64,
        last_env: f64,
        agent: usize,
        sub: Option<Trend>,
        peaks: Option<Trend>,
    }
    let mut ch = Vec::with_capacity(CH);
    for c in 0..CH {
        let mut lo = vec![vec![f64::INFINITY; m]; agents];
        let mut hi = vec![vec![f64::NEG_INFINITY; m]; agents];
        for (k, s) in e.iter().enumerate() {
            let w = sub(k);
            for (i, v) in s.iter().enumerate() {
                lo[i][w] = lo[i][w].min(v[c]);
                hi[i][w] = hi[i][w].max(v[c]);
            }
        }
        let env: Vec<f64> = (0..m)
            .map(|w| {
                (0..agents)
                    .map(|i| (hi[i][w] - lo[i][w]).max(0.0) / 2.0)
                    .fold(0.0, f64::max)
            })
            .collect();
        let series = |i: usize| -> Vec<f64> { e.iter().map(|s| s[i][c]).collect() };
        let mut noise = 0.0f64;
        let (mut settled, mut agent) = (0.0f64, 0usize);
        for i in 0..agents {
            let x = series(i);
            let n = noise_sigma(&x);
            noise = noise.max(n);
            let x2: Vec<f64> = second.iter().map(|&k| x[k]).collect();
            // The settled envelope: the oscillation's amplitude from its RMS (accurate under
            // white noise), or the last sub-window's half peak-to-peak less the white noise's
            // share of it when larger (a non-sinusoidal motion peaks above its RMS amplitude,
            // and the tolerance is on the largest error).
            let last = (hi[i][m - 1] - lo[i][m - 1]).max(0.0) / 2.0 - o.noise_k * n;
            let a = amplitude(&x2, n).max(last);
            if a > settled || i == 0 {
                (settled, agent) = (a, i);
            }
        }
        let floor = o.floor.max(o.noise_k * noise);
        let (st, pk) = if env[m - 1] > floor {
            let l: Vec<f64> = env.iter().map(|a| a.max(floor).ln()).collect();
            let x = series(agent);
            (
                Some(Trend::fit(&centres, &l)),
                peak_trend(t, &x, noise_sigma(&x), floor, PEAK_CV),
            )
        } else {
            (None, None)
        };
        ch.push(Chan {
            noise,
            floor,
            settled,
            last_env: env[m - 1],
            agent,
            sub: st,
            peaks: pk,
        });
    }
    // Growth per channel: the sub-window slope (the rate reported), or the half-cycle one when
    // that is the significant one; `sign` +1 tests growth, -1 decay.
    let trend = |c: &Chan, sign: f64| -> Option<Trend> {
        [c.sub, c.peaks]
            .into_iter()
            .flatten()
            .find(|tr| tr.significant(sign, o.alpha) && sign * rel(tr.slope) > o.growth_tol)
    };
    for (c, x) in ch.iter().enumerate() {
        if let Some(s) = x.sub {
            if s.slope > out.growth_per_s {
                out.growth_per_s = s.slope;
                out.growth_channel = NAMES[c].to_string();
            }
        }
    }
    let pos_c = (0..3)
        .max_by(|&a, &b| ch[a].settled.total_cmp(&ch[b].settled))
        .unwrap_or(0);
    let all_c = (0..CH)
        .max_by(|&a, &b| ch[a].settled.total_cmp(&ch[b].settled))
        .unwrap_or(0);
    out.amplitude_m = ch[pos_c].settled;
    out.amplitude_all = ch[all_c].settled;
    out.amplitude_channel = NAMES[all_c].to_string();
    out.noise_m = ch[..3].iter().map(|c| c.noise).fold(0.0, f64::max);
    // The period over the whole window (a slow oscillation has only a few half-periods in
    // half of it), of the channel's worst agent.
    let freq = |c: usize| {
        let x: Vec<f64> = e.iter().map(|s| s[ch[c].agent][c]).collect();
        let h = hysteresis(&x, noise_sigma(&x));
        let (cr, _) = crossings(t, &x, h);
        if cr.len() >= 3 {
            return period(&cr, o.period_cv);
        }
        // Too few crossings of the mean (a growing oscillation's mean is off its centre): the
        // turning points, half a period apart as well.
        let tp: Vec<(usize, f64)> = turning_points(&x, h)
            .into_iter()
            .map(|k| (k, t[k]))
            .collect();
        period(&tp, o.period_cv)
    };
    let growing = (0..CH)
        .filter_map(|c| trend(&ch[c], 1.0).map(|tr| (c, tr)))
        .max_by(|a, b| rel(a.1.slope).total_cmp(&rel(b.1.slope)));
    if let Some((c, tr)) = growing {
        out.class = Class::Diverged;
        out.frequency_hz = freq(c).0;
        out.reason = format!(
            "{} amplitude grows {:+.1} % over the window (sigma = {:.3e} 1/s, {:.1} standard \
             errors; last envelope {:.3e}, noise floor {:.3e})",
            NAMES[c],
            100.0 * rel(tr.slope),
            tr.slope,
            tr.t(),
            ch[c].last_env,
            ch[c].floor
        );
        return out;
    }
    let thr = o.amplitude_tol.max(o.noise_k * ch[pos_c].noise);
    if out.amplitude_m <= thr {
        out.reason = format!(
            "position oscillation {:.3e} m within {:.3e} m (tolerance {}, noise {:.2e}), \
             nothing growing",
            out.amplitude_m, thr, o.amplitude_tol, ch[pos_c].noise
        );
        return out;
    }
    let (f, consistent) = freq(pos_c);
    out.frequency_hz = f;
    if let Some(tr) = trend(&ch[pos_c], -1.0) {
        out.reason = format!(
            "{} still decaying ({:+.1} % over the window, {:.1} standard errors), {:.3e} m",
            NAMES[pos_c],
            100.0 * rel(tr.slope),
            tr.t(),
            out.amplitude_m
        );
        return out;
    }
    out.class = Class::LimitCycle;
    // The period: of the largest position channel, or of the largest other one above the
    // threshold that has a consistent one (an irregular axis beside a periodic one).
    let mut above: Vec<usize> = (0..3)
        .filter(|&c| c != pos_c && ch[c].settled > o.amplitude_tol.max(o.noise_k * ch[c].noise))
        .collect();
    above.sort_by(|&a, &b| ch[b].settled.total_cmp(&ch[a].settled));
    let periodic = if consistent {
        Some((pos_c, f))
    } else {
        above.into_iter().find_map(|c| match freq(c) {
            (f, true) => Some((c, f)),
            _ => None,
        })
    };
    let Some((pc, f)) = periodic else {
        // Clearly above the tolerance and the white noise, neither growing nor decaying, but
        // without a period: not settled, so not converged; no frequency to report.
        out.frequency_hz = None;
        out.reason = format!(
            "sustained irregular {} motion {:.3e} m (no consistent period), nothing growing",
            NAMES[pos_c], out.amplitude_m
        );
        return out;
    };
    out.frequency_hz = f;
    let irregular = if pc == pos_c {
        String::new()
    } else {
        format!(", {} {:.3e} m irregular", NAMES[pos_c], out.amplitude_m)
    };
    out.reason = format!(
        "sustained {} oscillation {:.3e} m ({:+.1} % over the window){}{irregular}",
        NAMES[pc],
        ch[pc].settled,
        100.0 * ch[pc].sub.map_or(0.0, |s| rel(s.slope)),
        f.map_or(String::new(), |f| format!(" at {f:.3} Hz"))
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

    /// Deterministic standard normal draws (xorshift64*, Box-Muller): the tests need noise
    /// that is the same on every run.
    struct Gauss(u64);

    impl Gauss {
        fn uniform(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            ((self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }

        fn next(&mut self) -> f64 {
            let (u, v) = (self.uniform(), self.uniform());
            (-2.0 * u.ln()).sqrt() * (TAU * v).cos()
        }
    }

    /// Vision (motion capture into the EKF): about 1 mm of position and 0.3 mrad of attitude
    /// noise; GNSS: 0.5 m and 5 mrad.
    const VISION: (f64, f64) = (1e-3, 3e-4);
    const GNSS: (f64, f64) = (0.5, 5e-3);

    /// `signal` with white noise of sigma (position, attitude) on every channel of both
    /// agents.
    fn noisy(
        f: impl Fn(f64) -> f64,
        (sp, sa): (f64, f64),
        seed: u64,
    ) -> (Vec<f64>, Vec<Vec<[f64; CH]>>) {
        let (t, mut e) = signal(f);
        let mut g = Gauss(0x9e37_79b9_7f4a_7c15 ^ seed.wrapping_mul(0x1000_0000_01b3));
        for s in &mut e {
            for v in s.iter_mut() {
                for (c, x) in v.iter_mut().enumerate() {
                    *x += if c < 3 { sp } else { sa } * g.next();
                }
            }
        }
        (t, e)
    }

    #[test]
    fn noise_estimate_is_the_white_sigma_and_ignores_an_oscillation() {
        let mut g = Gauss(7);
        let w: Vec<f64> = (0..2000).map(|_| 1e-3 * g.next()).collect();
        let s = noise_sigma(&w);
        assert!((s / 1e-3 - 1.0).abs() < 0.1, "{s}");
        // A 0.3 m oscillation at 2 Hz sampled at 100 Hz adds about 0.3 (0.126)^4 / sqrt(70)
        // = 9e-6 to the fourth differences: the estimate stays the noise's.
        let x: Vec<f64> = w
            .iter()
            .enumerate()
            .map(|(k, n)| n + 0.3 * (TAU * 2.0 * k as f64 * 0.01).sin())
            .collect();
        let s = noise_sigma(&x);
        assert!((s / 1e-3 - 1.0).abs() < 0.1, "{s}");
        // Noise-corrected amplitude: sqrt(2 (0.3^2 / 2 + s^2 - s^2)) = 0.3.
        assert!(
            (amplitude(&x, s) - 0.3).abs() < 0.003,
            "{}",
            amplitude(&x, s)
        );
    }

    #[test]
    fn decaying_oscillation_with_noise_converges() {
        for (noise, seed) in [(VISION, 1), (GNSS, 2)] {
            let (t, e) = noisy(
                |t| 5.0 * (-0.5 * (t - 10.0)).exp() * (TAU * t).sin(),
                noise,
                seed,
            );
            let c = classify(&t, &e, &opts());
            assert_eq!(c.class, Class::Converged, "{noise:?}: {c:?}");
        }
    }

    #[test]
    fn sustained_oscillation_with_noise_is_a_limit_cycle_with_its_amplitude_and_frequency() {
        for (noise, a, f, seed) in [
            (VISION, 0.3, 0.8, 3),
            (VISION, 0.15, 0.45, 4),
            (GNSS, 3.0, 0.5, 5),
        ] {
            let (t, e) = noisy(|t| 0.2 + a * (TAU * f * t + 0.3).sin(), noise, seed);
            let c = classify(&t, &e, &opts());
            assert_eq!(c.class, Class::LimitCycle, "{noise:?} {a} {f}: {c:?}");
            assert!((c.amplitude_m / a - 1.0).abs() < 0.1, "{a}: {c:?}");
            let fm = c.frequency_hz.unwrap();
            assert!((fm / f - 1.0).abs() < 0.1, "{f}: {c:?}");
            assert!((c.noise_m / noise.0 - 1.0).abs() < 0.15, "{c:?}");
        }
    }

    #[test]
    fn growing_oscillation_with_noise_diverges() {
        for (noise, a0, f, seed) in [
            (VISION, 2e-3, 0.7, 6),
            (VISION, 1e-2, 0.3, 7),
            (GNSS, 1.0, 1.0, 8),
        ] {
            let (t, e) = noisy(
                |t| a0 * (0.3 * (t - 10.0)).exp() * (TAU * f * t).sin(),
                noise,
                seed,
            );
            let c = classify(&t, &e, &opts());
            assert_eq!(c.class, Class::Diverged, "{noise:?} {f}: {c:?}");
            assert_eq!(c.growth_channel, "x", "{c:?}");
            assert!(c.reason.contains("x amplitude grows"), "{c:?}");
        }
    }

    #[test]
    fn noise_alone_converges_white_or_coloured_over_many_seeds() {
        for seed in 0..20 {
            for noise in [VISION, GNSS] {
                let (t, e) = noisy(|_| 0.0, noise, 100 + seed);
                let c = classify(&t, &e, &opts());
                assert_eq!(c.class, Class::Converged, "seed {seed} {noise:?}: {c:?}");
            }
            // Coloured noise as an estimator leaves it (low-pass, here AR(1) with a 0.2 s time
            // constant at 1 mm RMS): the fourth differences see only a small part of it, the
            // rest is an irregular mm wobble that neither grows nor has a period.
            let (t, mut e) = signal(|_| 0.0);
            let mut g = Gauss(500 + seed);
            let a: f64 = (-0.01f64 / 0.2).exp();
            let mut st = [[0.0f64; CH]; 2];
            for s in &mut e {
                for (i, v) in s.iter_mut().enumerate() {
                    for c in 0..CH {
                        let sd = if c < 3 { VISION.0 } else { VISION.1 };
                        st[i][c] = a * st[i][c] + sd * (1.0 - a * a).sqrt() * g.next();
                        v[c] += st[i][c];
                    }
                }
            }
            let c = classify(&t, &e, &opts());
            assert_eq!(c.class, Class::Converged, "coloured seed {seed}: {c:?}");
        }
    }

    #[test]
    fn amplitude_just_below_and_above_the_threshold() {
        // With vision noise the threshold is the tolerance (0.1 m > 4 x 1 mm); with GNSS noise
        // it is 4 x 0.5 m = 2 m.
        for (noise, a, want) in [
            (VISION, 0.09, Class::Converged),
            (VISION, 0.11, Class::LimitCycle),
            (GNSS, 1.6, Class::Converged),
            (GNSS, 2.5, Class::LimitCycle),
        ] {
            let (t, e) = noisy(|t| a * (TAU * 0.6 * t).sin(), noise, 9);
            let c = classify(&t, &e, &opts());
            assert_eq!(c.class, want, "{noise:?} {a}: {c:?}");
        }
    }

    #[test]
    fn a_noisy_failsafe_run_is_aborted_not_classified() {
        // The runner classifies a phase only when abort_reason says it was flown through; a
        // vehicle that fell into its failsafe mid-phase aborts it however its noise looks.
        let mut tr = Trace::new("sitl", Vec::new(), 0, 0, 20.0);
        tr.lost.push(LostAgent {
            agent: 0,
            t_lost_s: 15.0,
            t_dropped_s: 18.0,
            reason: "left OFFBOARD (mode Hold, armed)".into(),
        });
        let why = abort_reason(&tr, 20.0).unwrap();
        let c = PhaseClass::aborted(why);
        assert_eq!(c.class, Class::Aborted);
        assert!(c.amplitude_m.is_nan() && c.noise_m.is_nan());
        let j = serde_json::to_string(&c).unwrap();
        assert!(j.contains("\"noise_m\":null"), "{j}");
        assert_eq!(
            serde_json::from_str::<PhaseClass>(&j).unwrap().class,
            Class::Aborted
        );
    }

    #[test]
    fn irregular_motion_above_tolerance_is_not_converged_and_takes_a_periodic_axis_frequency() {
        // y: coloured noise of 0.3 m RMS (AR(1), 0.2 s): far above the tolerance and the white
        // noise, no period; x: a 0.25 m oscillation at 0.5 Hz, or nothing.
        for with_x in [true, false] {
            let (t, mut e) = signal(|t| {
                if with_x {
                    0.25 * (TAU * 0.5 * t).sin()
                } else {
                    0.0
                }
            });
            let mut g = Gauss(77);
            let a: f64 = (-0.01f64 / 0.2).exp();
            let mut y = 0.0;
            for s in &mut e {
                y = a * y + 0.3 * (1.0 - a * a).sqrt() * g.next();
                s[0][1] = y;
            }
            let c = classify(&t, &e, &opts());
            assert_eq!(c.class, Class::LimitCycle, "{c:?}");
            if with_x {
                assert!((c.frequency_hz.unwrap() - 0.5).abs() < 0.05, "{c:?}");
                assert!(c.reason.contains("sustained x oscillation"), "{c:?}");
                assert!(
                    c.reason.contains("y") && c.reason.contains("irregular"),
                    "{c:?}"
                );
            } else {
                assert_eq!(c.frequency_hz, None, "{c:?}");
                assert!(c.reason.contains("irregular y motion"), "{c:?}");
            }
        }
    }

    #[test]
    fn growth_must_be_significant_against_the_noise() {
        // A 5 cm oscillation at 0.8 Hz whose envelope grows 5 % between the first and the
        // last sub-window (beyond the 2 % effect size): growing without noise (an exact
        // exponential, t = infinity), not growing under 5 mm of white noise, whose scatter of
        // the half-cycle swings (about 0.1 in ln) leaves the slope within a standard error or
        // so of 0.
        let sigma = 1.05f64.ln() / 7.5;
        let f = |t: f64| 0.05 * (sigma * (t - 10.0)).exp() * (TAU * 0.8 * t).sin();
        let (t, e) = signal(f);
        let c = classify(&t, &e, &opts());
        assert_eq!(c.class, Class::Diverged, "{c:?}");
        let (t, e) = noisy(f, (5e-3, 0.0), 11);
        let c = classify(&t, &e, &opts());
        assert_eq!(c.class, Class::Converged, "{c:?}");
        assert!((c.amplitude_m - 0.05).abs() < 0.01, "{c:?}");
    }
}
