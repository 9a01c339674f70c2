//! Network analysis (NI_THEORY §1.3 item 5, §3): spectrum of K = L + P_G, Property 1,
//! characteristic loci of β K ⊗ Σc Σ(jω) by the Kronecker property, the encirclement count by the
//! winding number of det(I + β L(jω)) = Π_i det(I + β λ_i M(jω)) (exact by the argument
//! principle on each diagonal factor's Routh array, sampled with adaptive bisection otherwise),
//! β* from exact real-axis crossings (diagonal loops) or the multivariable gain margin (full
//! matrices), and the closed-loop state space of the network for cross-checks.

use super::siso::{imag_poly, PoleZero};
use super::AnalysisError;
use crate::lti::{eigenvalues_complex, eigenvalues_real, StateSpace, TransferFunction};
use nalgebra::{Complex, DMatrix, SymmetricEigen};
use serde::Serialize;

/// Spectrum of K = L + P_G and Property 1.
#[derive(Debug, Clone, Serialize)]
pub struct KSpectrum {
    /// Eigenvalues ascending.
    pub eigenvalues: Vec<f64>,
    /// Property 1: L + P_G > 0.
    pub property1: bool,
}

/// eig(K) of a symmetric K (checked: ‖K − Kᵀ‖ ≤ 1e-12‖K‖).
pub fn k_spectrum(k: &DMatrix<f64>) -> Result<KSpectrum, AnalysisError> {
    if k.nrows() != k.ncols() || k.nrows() == 0 {
        return Err(AnalysisError::KMatrix(format!(
            "K is {}x{}, must be square and non-empty",
            k.nrows(),
            k.ncols()
        )));
    }
    if !k.iter().all(|x| x.is_finite()) {
        return Err(AnalysisError::KMatrix("K has a non-finite entry".into()));
    }
    let asym = (k - k.transpose()).abs().max();
    if asym > 1e-12 * k.abs().max().max(1.0) {
        return Err(AnalysisError::KMatrix(format!(
            "K is not symmetric (max |K - Kᵀ| = {asym:.3e})"
        )));
    }
    let mut ev: Vec<f64> = SymmetricEigen::new(k.clone())
        .eigenvalues
        .iter()
        .copied()
        .collect();
    ev.sort_by(|a, b| a.total_cmp(b));
    let scale = ev.iter().map(|x| x.abs()).fold(0.0, f64::max);
    let property1 = ev[0] > 1e-12 * scale;
    Ok(KSpectrum {
        eigenvalues: ev,
        property1,
    })
}

/// L(jω) for finite ω, the feedthrough for ω = ∞.
pub fn tf_at(g: &TransferFunction, w: f64) -> Complex<f64> {
    if w.is_infinite() {
        Complex::new(g.high_frequency_gain(), 0.0)
    } else {
        g.freq_response(w)
    }
}

// ------------------------------------------------------------------------------------------------
// Exact crossings and β*
// ------------------------------------------------------------------------------------------------

/// A real-axis crossing of a SISO loop L(jω), ω > 0.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Crossing {
    /// Frequency of the crossing (rad/s).
    pub omega: f64,
    /// Re L(jω) there.
    pub re: f64,
}

/// Real-axis crossings of L(jω) for ω ∈ (0, ∞): positive real roots x of the polynomial
/// Im[N_L(jω)D_L(−jω)] / ω (in x = ω²); exact up to root-finding rounding, no grid.
/// All of (0, ∞) is searched, without assuming the loci phase stays in [−2π, 0]: a strictly
/// passive controller adds up to +π/2, erratum (NI_THEORY §5.6).
pub fn real_axis_crossings(l: &TransferFunction) -> Vec<Crossing> {
    let q = imag_poly(l);
    let mut out: Vec<Crossing> = q
        .positive_roots()
        .into_iter()
        .map(|x| {
            let w = x.sqrt();
            Crossing {
                omega: w,
                re: l.freq_response(w).re,
            }
        })
        .collect();
    out.sort_by(|a, b| a.omega.total_cmp(&b.omega));
    out
}

/// Per-channel stability margin of a SISO loop.
#[derive(Debug, Clone, Serialize)]
pub struct ChannelMargin {
    /// Channel name.
    pub channel: String,
    /// L(0).
    pub loop_dc: f64,
    /// Negative-real-axis crossings (Re L < 0), ascending ω.
    pub negative_crossings: Vec<Crossing>,
    /// The most negative crossing (sets the gain margin).
    pub critical: Option<Crossing>,
    /// 1/|Re L| at the critical crossing; None = infinite.
    pub gain_margin: Option<f64>,
    /// Range of the unwrapped phase of L(jω) over the evidence band, degrees.
    pub phase_min_deg: f64,
    /// Its upper end (deg).
    pub phase_max_deg: f64,
}

/// Gain margin of one loop from its exact crossings.
pub fn channel_margin(name: &str, l: &TransferFunction) -> ChannelMargin {
    channel_margin_of(name, l, &PoleZero::of(l))
}

/// [`channel_margin`] with the loop's poles and zeros already computed.
pub fn channel_margin_of(name: &str, l: &TransferFunction, pz: &PoleZero) -> ChannelMargin {
    let neg: Vec<Crossing> = real_axis_crossings(l)
        .into_iter()
        .filter(|c| c.re < 0.0)
        .collect();
    let critical = neg.iter().copied().min_by(|a, b| a.re.total_cmp(&b.re));
    let (pmin, pmax) = phase_range(l, pz);
    ChannelMargin {
        channel: name.to_string(),
        loop_dc: l.dc_gain(),
        negative_crossings: neg,
        critical,
        gain_margin: critical.map(|c| 1.0 / c.re.abs()),
        phase_min_deg: pmin,
        phase_max_deg: pmax,
    }
}

/// Unwrapped phase range of L(jω) over 1e-4·ω_min .. 1e4·ω_max (for the report only), on a
/// 4000-point log grid.
///
/// The phase is first followed on every 16th grid point; a coarse step that turns by more
/// than π/4 (where the coarse increment might not be the sum of the fine ones, e.g. across a
/// lightly damped pair) is followed on the full grid instead. The full grid is then evaluated
/// in the other coarse intervals where an extremum can sit: next to the coarse minimum and
/// maximum, and around every pole/zero magnitude (where a lightly damped pair can make a
/// narrow phase bump between coarse points). The result is the full-grid extremum up to the
/// rounding of the running phase sum.
fn phase_range(l: &TransferFunction, pz: &PoleZero) -> (f64, f64) {
    const N: usize = 4000;
    const STRIDE: usize = 16;
    let (lo, hi) = super::siso::evidence_band_of(pz);
    let (lo, hi) = (lo * 0.1, hi * 10.0);
    let w_at = |k: usize| {
        if k == 0 {
            lo
        } else {
            lo * (hi / lo).powf(k as f64 / (N - 1) as f64)
        }
    };
    // Arguments of L(jω) at grid indices (from, to], evaluated four frequencies at a time.
    let args_after = |from: usize, to: usize| -> Vec<f64> {
        let ws: Vec<f64> = (from + 1..=to).map(w_at).collect();
        let mut v = Vec::with_capacity(ws.len());
        l.freq_response_into(&ws, &mut v);
        v.iter().map(|z| z.arg()).collect()
    };
    let wrap_pi = |mut d: f64| {
        while d > std::f64::consts::PI {
            d -= 2.0 * std::f64::consts::PI;
        }
        while d < -std::f64::consts::PI {
            d += 2.0 * std::f64::consts::PI;
        }
        d
    };
    // Full-grid pass over grid indices (from, to], starting from unwrapped phase `acc` whose
    // principal value is `prev`; updates the extremes.
    let fine = |from: usize, to: usize, mut prev: f64, mut acc: f64, mn: &mut f64, mx: &mut f64| {
        for a in args_after(from, to) {
            acc += wrap_pi(a - prev);
            prev = a;
            *mn = mn.min(acc);
            *mx = mx.max(acc);
        }
    };
    let coarse_idx: Vec<usize> = (0..N)
        .step_by(STRIDE)
        .chain((!(N - 1).is_multiple_of(STRIDE)).then_some(N - 1))
        .collect();
    let coarse_args: Vec<f64> = {
        let ws: Vec<f64> = coarse_idx.iter().map(|&k| w_at(k)).collect();
        let mut v = Vec::with_capacity(ws.len());
        l.freq_response_into(&ws, &mut v);
        v.iter().map(|z| z.arg()).collect()
    };
    let first = coarse_args[0];
    let mut principal = Vec::with_capacity(coarse_idx.len());
    let mut unwrapped = Vec::with_capacity(coarse_idx.len());
    principal.push(first);
    unwrapped.push(first);
    let (mut mn, mut mx) = (first, first);
    let nint = coarse_idx.len() - 1;
    // Intervals already followed on the full grid (their fine extremes are in mn/mx).
    let mut done = vec![false; nint];
    for j in 1..coarse_idx.len() {
        let a = coarse_args[j];
        let d = wrap_pi(a - principal[j - 1]);
        principal.push(a);
        if d.abs() <= std::f64::consts::FRAC_PI_4 {
            unwrapped.push(unwrapped[j - 1] + d);
        } else {
            // Follow this step on the full grid, as the full-grid pass would.
            let (mut prev, mut acc) = (principal[j - 1], unwrapped[j - 1]);
            let inner = args_after(coarse_idx[j - 1], coarse_idx[j] - 1);
            for a in inner.into_iter().chain(std::iter::once(principal[j])) {
                acc += wrap_pi(a - prev);
                prev = a;
                mn = mn.min(acc);
                mx = mx.max(acc);
            }
            unwrapped.push(acc);
            done[j - 1] = true;
        }
    }
    for &u in &unwrapped {
        mn = mn.min(u);
        mx = mx.max(u);
    }
    let mut refine = vec![false; nint];
    let mark = |j: usize, refine: &mut Vec<bool>| {
        for r in refine
            .iter_mut()
            .take((j + 2).min(nint))
            .skip(j.saturating_sub(1))
        {
            *r = true;
        }
    };
    let jmin = unwrapped
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |x| x.0);
    let jmax = unwrapped
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |x| x.0);
    mark(jmin.min(nint - 1), &mut refine);
    mark(jmax.min(nint - 1), &mut refine);
    for z in pz.poles.iter().chain(pz.zeros.iter()) {
        let m = z.norm();
        if m > 0.0 {
            // Coarse interval holding ω = |z|.
            let j = coarse_idx.partition_point(|&k| w_at(k) <= m);
            if j >= 1 && j <= nint {
                mark(j - 1, &mut refine);
            }
        }
    }
    for j in 0..nint {
        if refine[j] && !done[j] {
            fine(
                coarse_idx[j],
                coarse_idx[j + 1],
                principal[j],
                unwrapped[j],
                &mut mn,
                &mut mx,
            );
        }
    }
    (mn.to_degrees(), mx.to_degrees())
}

/// β* for diagonal loops: 1/(λ_max(K) · max_k |most negative crossing|) (NI_THEORY §3.2).
/// Returns (β*, index of the critical channel) or None if no loop crosses the negative axis.
pub fn beta_star_diagonal(margins: &[ChannelMargin], lambda_max: f64) -> Option<(f64, usize)> {
    margins
        .iter()
        .enumerate()
        .filter_map(|(i, m)| m.gain_margin.map(|g| (g / lambda_max, i)))
        .min_by(|a, b| a.0.total_cmp(&b.0))
}

// ------------------------------------------------------------------------------------------------
// Characteristic loci
// ------------------------------------------------------------------------------------------------

/// Characteristic loci β λ_i(K) μ_j(jω): stored unscaled as the per-frequency eigenvalues
/// μ_j(M(jω)) (tracked across frequency) and λ_i(K); multiply by β to plot.
#[derive(Debug, Clone)]
pub struct Loci {
    /// Frequencies (rad/s).
    pub omega: Vec<f64>,
    /// λ_i(K).
    pub k_eigenvalues: Vec<f64>,
    /// Names of the μ-curves (channels for diagonal loops).
    pub names: Vec<String>,
    /// `mu[j][k]` = μ_j(M(jω_k)).
    pub mu: Vec<Vec<Complex<f64>>>,
}

impl Loci {
    /// The locus β λ_i μ_j(jω_k).
    pub fn point(&self, beta: f64, i: usize, j: usize, k: usize) -> Complex<f64> {
        self.mu[j][k] * (beta * self.k_eigenvalues[i])
    }
}

/// Log-spaced frequencies by the exponential of a linear grid in ln ω: within a few ulps of
/// [`logspace`] at a fraction of its cost (one `exp` instead of one `powf` per point), for the
/// plotted loci.
pub fn log_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let n = n.max(2);
    let (l0, l1) = (lo.ln(), hi.ln());
    let step = (l1 - l0) / (n - 1) as f64;
    (0..n)
        .map(|k| {
            if k == 0 {
                lo
            } else if k == n - 1 {
                hi
            } else {
                (l0 + step * k as f64).exp()
            }
        })
        .collect()
}

/// Log-spaced frequencies.
pub fn logspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let n = n.max(2);
    (0..n)
        .map(|k| lo * (hi / lo).powf(k as f64 / (n - 1) as f64))
        .collect()
}

/// Loci of diagonal loops L_k = n_k g_k: μ_k(jω) = L_k(jω) (no eigen-solver needed).
pub fn loci_diagonal(
    names: &[String],
    loops: &[TransferFunction],
    k_eigs: &[f64],
    omega: &[f64],
) -> Loci {
    let mu = loops
        .iter()
        .map(|l| {
            let mut v = Vec::with_capacity(omega.len());
            l.freq_response_into(omega, &mut v);
            v
        })
        .collect();
    Loci {
        omega: omega.to_vec(),
        k_eigenvalues: k_eigs.to_vec(),
        names: names.to_vec(),
        mu,
    }
}

/// Loci of a full square loop M(jω) (StateSpace): m×m eigenvalues per frequency, tracked by
/// greedy nearest-neighbour assignment (for plotting only — the verdict comes from the winding
/// number).
pub fn loci_matrix(m: &StateSpace, k_eigs: &[f64], omega: &[f64]) -> Result<Loci, AnalysisError> {
    let p = m.n_outputs();
    let mut mu: Vec<Vec<Complex<f64>>> = vec![Vec::with_capacity(omega.len()); p];
    let mut prev: Option<Vec<Complex<f64>>> = None;
    for &w in omega {
        let ev = eigenvalues_complex(&m.freq_response(w)).map_err(AnalysisError::Lti)?;
        let ordered = match &prev {
            None => ev,
            Some(pv) => {
                let mut used = vec![false; ev.len()];
                let mut out = vec![Complex::new(0.0, 0.0); ev.len()];
                for (j, old) in pv.iter().enumerate() {
                    let best = (0..ev.len())
                        .filter(|&i| !used[i])
                        .min_by(|&a, &b| (ev[a] - old).norm().total_cmp(&(ev[b] - old).norm()));
                    if let Some(b) = best {
                        used[b] = true;
                        out[j] = ev[b];
                    }
                }
                out
            }
        };
        for (j, v) in ordered.iter().enumerate() {
            mu[j].push(*v);
        }
        prev = Some(ordered);
    }
    Ok(Loci {
        omega: omega.to_vec(),
        k_eigenvalues: k_eigs.to_vec(),
        names: (0..p).map(|j| format!("mu{}", j + 1)).collect(),
        mu,
    })
}

/// Kronecker eigenvalues of β K ⊗ M for a given M: {β λ_i μ_j} (λ_i from one symmetric EVD).
pub fn kron_eigenvalues(
    k_eigs: &[f64],
    m: &DMatrix<Complex<f64>>,
    beta: f64,
) -> Result<Vec<Complex<f64>>, AnalysisError> {
    let mu = if is_diagonal(m) {
        (0..m.nrows()).map(|i| m[(i, i)]).collect()
    } else {
        eigenvalues_complex(m).map_err(AnalysisError::Lti)?
    };
    let mut out = Vec::with_capacity(k_eigs.len() * mu.len());
    for &l in k_eigs {
        for &u in &mu {
            out.push(u * (beta * l));
        }
    }
    Ok(out)
}

fn is_diagonal(m: &DMatrix<Complex<f64>>) -> bool {
    (0..m.nrows()).all(|i| (0..m.ncols()).all(|j| i == j || m[(i, j)].norm() == 0.0))
}

/// Brute force: eigenvalues of the full (Nm)×(Nm) complex matrix β K ⊗ M.
pub fn brute_force_eigenvalues(
    k: &DMatrix<f64>,
    m: &DMatrix<Complex<f64>>,
    beta: f64,
) -> Result<Vec<Complex<f64>>, AnalysisError> {
    let kc = k.map(|x| Complex::new(beta * x, 0.0));
    eigenvalues_complex(&kc.kronecker(m)).map_err(AnalysisError::Lti)
}

// ------------------------------------------------------------------------------------------------
// Winding number
// ------------------------------------------------------------------------------------------------

/// Settings for the winding-number count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindingOptions {
    /// Initial grid density (points per decade).
    pub points_per_decade: usize,
    /// Decades below the slowest pole/zero magnitude.
    pub decades_below: f64,
    /// Decades above the fastest.
    pub decades_above: f64,
    /// Bisect an interval while some factor's phase increment exceeds this (π/16).
    pub max_phase_step: f64,
    /// Deepest bisection of one grid interval.
    pub max_depth: usize,
}

impl Default for WindingOptions {
    fn default() -> Self {
        WindingOptions {
            points_per_decade: 10,
            decades_below: 3.0,
            decades_above: 3.0,
            max_phase_step: std::f64::consts::PI / 16.0,
            max_depth: 60,
        }
    }
}

/// Result of the encirclement count.
#[derive(Debug, Clone, Serialize)]
pub struct WindingReport {
    /// β of the count.
    pub beta: f64,
    /// Phase change of det(I + βL(jω)) over ω ∈ (−∞, ∞), radians (twice that over (0, ∞)).
    pub delta_arg: f64,
    /// Counter-clockwise encirclements of the origin by det(I + βL) (of −1 by the loci).
    pub n_ccw: i64,
    /// Open-loop RHP poles.
    pub p_open: usize,
    /// Closed-loop RHP poles Z = P_open − N_ccw.
    pub z_closed: i64,
    /// Z = 0: no closed-loop pole in the right half-plane.
    pub stable: bool,
    /// |Δarg/2π − N_ccw| (should be ~0).
    pub non_integer: f64,
    /// Loop evaluations the sampled count took (0 for the exact count).
    pub evaluations: usize,
    /// Smallest |factor| met (a factor near 0 means β sits on a locus): over the sampled
    /// frequencies, or for the exact count over the real-axis points of the loci
    /// ([`winding_diagonal_betas`]).
    pub min_factor_abs: f64,
    /// The count came from the Routh arrays of the factors (argument principle, no sampling);
    /// false: from the sampled phase.
    pub exact: bool,
}

fn wrap(d: f64) -> f64 {
    let tp = 2.0 * std::f64::consts::PI;
    let mut d = d % tp;
    if d > std::f64::consts::PI {
        d -= tp;
    } else if d < -std::f64::consts::PI {
        d += tp;
    }
    d
}

fn midpoint(a: f64, b: f64) -> f64 {
    if a == 0.0 {
        b / 2.0
    } else if b.is_infinite() {
        2.0 * a
    } else {
        (a * b).sqrt()
    }
}

/// Total phase change over [0, ∞] of Π_f factor_f(ω), where `factors(ω)` returns the factors
/// at ω (ω = ∞ allowed). Adaptive: an interval is bisected while any single factor turns by
/// more than `max_phase_step`; the increment is the sum of the factors' principal increments.
/// Returns (Δarg over (0, ∞), evaluations, min |factor|).
pub fn winding_phase(
    factors: &mut dyn FnMut(f64) -> Vec<Complex<f64>>,
    grid: &[f64],
    opts: &WindingOptions,
) -> (f64, usize, f64) {
    let mut total = 0.0;
    let mut evals = 0;
    // The smallest factor is tracked by |z|² (no hypot per factor and evaluation); its |z| is
    // taken once at the end.
    let mut min_abs = (f64::INFINITY, Complex::new(f64::INFINITY, 0.0));
    let track = |v: &Vec<Complex<f64>>, m: &mut (f64, Complex<f64>)| {
        for z in v {
            let q = z.norm_sqr();
            if q < m.0 {
                *m = (q, *z);
            }
        }
    };
    // Factor vectors live in an arena and the stack holds indices, so a bisection copies no
    // vectors; the per-interval increments go into one reused buffer, and an interval that
    // will be bisected stops computing increments at the first one over the limit (the same
    // decision, since the limit test is on each increment alone).
    let mut arena: Vec<Vec<Complex<f64>>> = Vec::new();
    let mut incs: Vec<f64> = Vec::new();
    let mut ratios: Vec<Complex<f64>> = Vec::new();
    // Below the depth limit every accepted increment is at most `max_phase_step` < π/2, so the
    // limit test needs no atan2 (|arg z| ≤ θ ⇔ Re z > 0 and |Im z| ≤ tan θ · Re z) and up to
    // `chunk` increments (chunk · θ < π) sum to the principal argument of the product of their
    // ratios: one atan2 per chunk instead of one per factor.
    let fast = (opts.max_phase_step > 0.0 && opts.max_phase_step < std::f64::consts::FRAC_PI_2)
        .then(|| {
            let chunk = ((std::f64::consts::PI / opts.max_phase_step).ceil() as usize)
                .saturating_sub(1)
                .clamp(1, 15);
            (opts.max_phase_step.tan(), chunk)
        });
    let first = factors(grid[0]);
    evals += 1;
    track(&first, &mut min_abs);
    arena.push(first);
    let mut ia = 0usize;
    let mut stack: Vec<(f64, f64, usize, usize, usize)> = Vec::new();
    for win in grid.windows(2) {
        let fb = factors(win[1]);
        evals += 1;
        track(&fb, &mut min_abs);
        // Only the left end of the next window survives from this one.
        let left = std::mem::take(&mut arena[ia]);
        arena.clear();
        arena.push(left);
        arena.push(fb);
        ia = 0;
        let ib = 1;
        stack.push((win[0], win[1], ia, ib, 0usize));
        while let Some((a, b, xa, xb, depth)) = stack.pop() {
            incs.clear();
            let mut split = false;
            if depth < opts.max_depth && fast.is_some() {
                let (tan_step, chunk) = fast.unwrap_or((0.0, 1));
                ratios.clear();
                for (x, y) in arena[xa].iter().zip(arena[xb].iter()) {
                    // y·x̄ has the argument of y/x without a division; the 1e-12 band around
                    // the limit is decided on y/x itself, as the atan2 test does.
                    let z = y * x.conj();
                    let over = match over_step(z, tan_step) {
                        Some(o) => o,
                        None => wrap((y / x).arg()).abs() > opts.max_phase_step,
                    };
                    if over {
                        split = true;
                        break;
                    }
                    ratios.push(z);
                }
                if !split {
                    total += chunked_arg_sum(&ratios, chunk);
                    continue;
                }
            } else {
                for (x, y) in arena[xa].iter().zip(arena[xb].iter()) {
                    let d = wrap((y / x).arg());
                    if d.abs() > opts.max_phase_step && depth < opts.max_depth {
                        split = true;
                        break;
                    }
                    incs.push(d);
                }
            }
            if split {
                let m = midpoint(a, b);
                let vm = factors(m);
                evals += 1;
                track(&vm, &mut min_abs);
                arena.push(vm);
                let xm = arena.len() - 1;
                // Right half pushed first so the left half is summed first (the traversal
                // stays monotone in ω).
                stack.push((m, b, xm, xb, depth + 1));
                stack.push((a, m, xa, xm, depth + 1));
            } else {
                total += incs.iter().sum::<f64>();
            }
        }
        ia = ib;
    }
    (
        total,
        evals,
        if min_abs.0.is_finite() {
            min_abs.1.norm()
        } else {
            f64::INFINITY
        },
    )
}

/// Whether |arg z| exceeds θ (given tan θ, 0 < θ < π/2) without atan2; None within 1e-12
/// (relative) of the limit, where the caller decides with atan2 so the bisection takes the same
/// decisions as the atan2 test everywhere.
fn over_step(z: Complex<f64>, tan_step: f64) -> Option<bool> {
    if z.re > 0.0 {
        let t = z.im.abs();
        let lim = tan_step * z.re;
        if t < lim * (1.0 - 1e-12) {
            Some(false)
        } else if t > lim * (1.0 + 1e-12) {
            Some(true)
        } else {
            None
        }
    } else if z.re <= 0.0 && (z.re != 0.0 || z.im != 0.0) {
        // |arg z| ≥ π/2 > θ.
        Some(true)
    } else {
        None
    }
}

/// Σ arg(z_f) for increments each in (−π/2, π/2): the principal argument of each chunk's
/// product (exact while the chunk's total stays inside (−π, π)). The running product is
/// rescaled by powers of two (which leave its argument untouched) to stay in range; one that
/// is still not finite or is zero is summed factor by factor.
fn chunked_arg_sum(ratios: &[Complex<f64>], chunk: usize) -> f64 {
    const BIG: f64 = 1.2676506002282294e30; // 2^100
    const SMALL: f64 = 7.888609052210118e-31; // 2^-100
    let mut total = 0.0;
    for c in ratios.chunks(chunk) {
        let p = c.iter().fold(Complex::new(1.0, 0.0), |acc, z| {
            let q = acc * z;
            let m = q.re.abs().max(q.im.abs());
            if m > BIG {
                q * SMALL
            } else if m < SMALL && m > 0.0 {
                q * BIG
            } else {
                q
            }
        });
        let m = p.norm_sqr();
        if m.is_finite() && m > 1e-280 && m < 1e280 {
            total += p.arg();
        } else {
            total += c.iter().map(|z| z.arg()).sum::<f64>();
        }
    }
    total
}

/// Starting grid: 0, a log grid over the loops' pole/zero band widened by decades, ∞.
pub fn winding_grid(loops: &[TransferFunction], opts: &WindingOptions) -> Vec<f64> {
    let pz: Vec<PoleZero> = loops.iter().map(PoleZero::of).collect();
    winding_grid_of(&pz, opts)
}

/// [`winding_grid`] from the loops' poles and zeros already computed.
pub fn winding_grid_of(pz: &[PoleZero], opts: &WindingOptions) -> Vec<f64> {
    grid_over_band(
        pz.iter()
            .flat_map(|p| p.poles.iter().chain(p.zeros.iter()))
            .map(|z| z.norm()),
        opts,
    )
}

/// 0, a log grid over [min, max] of the nonzero magnitudes (1 rad/s if none) widened by
/// `opts.decades_below/above` at `opts.points_per_decade`, then ∞. Shared by the diagonal and
/// the full-matrix winding counts so both see the same frequencies for the same band.
fn grid_over_band(mags: impl Iterator<Item = f64>, opts: &WindingOptions) -> Vec<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for m in mags.filter(|&m| m > 0.0) {
        lo = lo.min(m);
        hi = hi.max(m);
    }
    if !lo.is_finite() {
        lo = 1.0;
        hi = 1.0;
    }
    let lo = lo * 10f64.powf(-opts.decades_below);
    let hi = hi * 10f64.powf(opts.decades_above);
    let n = (((hi / lo).log10() * opts.points_per_decade as f64).ceil() as usize).max(4);
    let mut g = vec![0.0];
    g.extend(logspace(lo, hi, n));
    g.push(f64::INFINITY);
    g
}

fn finish(beta: f64, delta_half: f64, p_open: usize, evals: usize, min_abs: f64) -> WindingReport {
    let delta = 2.0 * delta_half; // real system: (−∞, 0) mirrors (0, ∞)
    let turns = delta / (2.0 * std::f64::consts::PI);
    let n_ccw = turns.round() as i64;
    let z = p_open as i64 - n_ccw;
    WindingReport {
        beta,
        delta_arg: delta,
        n_ccw,
        p_open,
        z_closed: z,
        stable: z == 0 && min_abs > 0.0,
        non_integer: (turns - n_ccw as f64).abs(),
        evaluations: evals,
        min_factor_abs: min_abs,
        exact: false,
    }
}

/// Count the RHP poles of the network loop with diagonal channels L_k = n_k g_k:
/// det(I + β K ⊗ diag L) = Π_i Π_k (1 + β λ_i L_k(jω)).
pub fn winding_diagonal(
    loops: &[TransferFunction],
    k_eigs: &[f64],
    beta: f64,
    opts: &WindingOptions,
) -> WindingReport {
    let pz: Vec<PoleZero> = loops.iter().map(PoleZero::of).collect();
    winding_diagonal_betas(loops, &pz, k_eigs, &[beta], opts)
        .pop()
        .unwrap_or_else(|| unreachable!("one report per beta"))
}

/// [`winding_diagonal`] at several gains, with the loops' poles and zeros already computed.
///
/// Each factor 1 + β λ L_k(s) = c(s)/d_k(s) with c = d_k + β λ n_k (L_k = n_k/d_k,
/// NI_THEORY §3) is a ratio of polynomials, so its phase change along the imaginary axis
/// follows from the argument principle without sampling: for a real polynomial p of degree m
/// with R roots in the open right half-plane and none on the axis, Δarg p(jω) over
/// ω ∈ (−∞, ∞) is π (m − 2R). With deg c = deg d_k the factor turns by 2π (R_d − R_c), so
/// N_ccw = Σ (R_d − R_c) and Z = P_open − N_ccw = Σ_{i,k} R_c. R_c is the number of sign
/// changes in the first column of c's Routh array (the Cauchy index of its odd over its even
/// part, i.e. the same winding computed by Sturm's sequence), used only where each
/// first-column entry exceeds 8 times its first-order rounding bound. If a factor's array is
/// not decided that way (a closed-loop root on or within rounding of the axis, a singular
/// array, a degree drop), that gain is counted by the sampled phase instead
/// ([`winding_sampled_diagonal`], `exact` false).
///
/// For the exact count `delta_arg` is 2π N_ccw, `evaluations` 0, and `min_factor_abs` the
/// smallest |1 + β λ_i L_k(jω)| at the points where the loci are real (ω = 0, ∞ and each
/// loop's real-axis crossings ω_c): |1 − β λ_i / g| for g = −1/L_k(jω_c), the relative
/// distance of β λ_i to the nearest gain at which a locus passes through −1 (0.01 at
/// 0.99 β* and 1.01 β*). It is not the minimum over all ω, which is smaller where a locus
/// crosses the axis at an angle.
pub fn winding_diagonal_betas(
    loops: &[TransferFunction],
    pz: &[PoleZero],
    k_eigs: &[f64],
    betas: &[f64],
    opts: &WindingOptions,
) -> Vec<WindingReport> {
    let p_open = open_loop_rhp(pz, k_eigs);
    let mut scratch = RouthScratch::default();
    // R_d by the same rule must agree with the open-loop poles' count (P_open), else (a pole on
    // or within rounding of the axis) every gain is counted by the sampled phase.
    let open_decided = loops.iter().zip(pz).all(|(l, p)| {
        let e: Vec<f64> = l.den.iter().map(|x| f64::EPSILON * x.abs()).collect();
        routh_rhp(&l.den, &e, &mut scratch) == Some(rhp_count(&p.poles))
    });
    if !open_decided {
        return betas
            .iter()
            .map(|&beta| winding_sampled_diagonal(loops, pz, k_eigs, beta, opts))
            .collect();
    }
    // The values of each loop where its locus is real: L(0), L at each real-axis crossing,
    // L(∞).
    let real_points: Vec<Vec<f64>> = loops
        .iter()
        .map(|l| {
            let mut v = vec![l.dc_gain()];
            v.extend(real_axis_crossings(l).iter().map(|c| c.re));
            v.push(l.high_frequency_gain());
            v
        })
        .collect();
    let nums: Vec<Vec<f64>> = loops.iter().map(|l| l.num_padded()).collect();
    let mut c = Vec::new();
    let mut e = Vec::new();
    betas
        .iter()
        .map(|&beta| {
            let mut z = 0usize;
            let mut decided = true;
            let mut min_abs = f64::INFINITY;
            'factors: for &lam in k_eigs {
                let g = beta * lam;
                for ((l, n), rp) in loops.iter().zip(&nums).zip(&real_points) {
                    // c = d + g n and its rounding bound (g, g·n_i and the sum each rounded
                    // once).
                    c.clear();
                    e.clear();
                    for (&di, &ni) in l.den.iter().zip(n) {
                        let gn = g * ni;
                        c.push(di + gn);
                        e.push(f64::EPSILON * (di.abs() + 3.0 * gn.abs()));
                    }
                    // The numerator padded to the denominator's length (not improper, D not
                    // empty), so c lines up with d coefficient by coefficient.
                    if !(n.len() == l.den.len() && c[0].abs() > ROUTH_SAFETY * e[0]) {
                        decided = false;
                        break 'factors;
                    }
                    match routh_rhp(&c, &e, &mut scratch) {
                        Some(r) => z += r,
                        None => {
                            decided = false;
                            break 'factors;
                        }
                    }
                    for &x in rp {
                        min_abs = min_abs.min((1.0 + g * x).abs());
                    }
                }
            }
            if !decided {
                return winding_sampled_diagonal(loops, pz, k_eigs, beta, opts);
            }
            let n_ccw = p_open as i64 - z as i64;
            let delta_half = std::f64::consts::PI * n_ccw as f64;
            let mut r = finish(beta, delta_half, p_open, 0, min_abs);
            r.exact = true;
            r
        })
        .collect()
}

/// Poles in the open right half-plane.
fn rhp_count(poles: &[Complex<f64>]) -> usize {
    poles.iter().filter(|p| p.re > 0.0).count()
}

/// P_open of the diagonal network: each of the `k_eigs.len()` factors carries every loop's
/// right-half-plane poles.
fn open_loop_rhp(pz: &[PoleZero], k_eigs: &[f64]) -> usize {
    k_eigs.len() * pz.iter().map(|p| rhp_count(&p.poles)).sum::<usize>()
}

/// Safety factor on the first-order rounding bound of a Routh entry: its sign is used only
/// when |entry| exceeds this many bounds.
const ROUTH_SAFETY: f64 = 8.0;

/// Reused rows of [`routh_rhp`].
#[derive(Default)]
struct RouthScratch {
    rows: [Vec<f64>; 4],
}

/// Roots with Re > 0 of the real polynomial `c` (highest power first) with absolute
/// coefficient error bounds `e`: the sign changes of the first column of its Routh array. The
/// variable is first scaled by a power of two near the geometric mean of the root magnitudes
/// (exact in floating point; the root signs are unchanged) so the coefficients are balanced.
/// Each entry carries a first-order bound on its rounding error propagated from `e`; None if
/// some first-column entry is not larger than [`ROUTH_SAFETY`] times its bound (a root on or
/// within rounding of the imaginary axis, or a singular array: the regular Routh rule does not
/// apply, or its sign is not decided), or if c(0) = 0 (a root at 0); None also for an empty
/// `c`, a zero `c[0]` or a coefficient that is not finite.
fn routh_rhp(c: &[f64], e: &[f64], s: &mut RouthScratch) -> Option<usize> {
    if c.is_empty() || c[0] == 0.0 || !c.iter().all(|x| x.is_finite()) {
        return None;
    }
    let n = c.len() - 1;
    if n == 0 {
        return Some(0);
    }
    if c[n] == 0.0 {
        return None;
    }
    // σ = s / 2^k: coefficient i (of s^(n−i)) becomes c_i 2^(−k i) after dividing by 2^(kn).
    let k = ((c[n] / c[0]).abs().log2() / n as f64).round() as i32;
    let w = n / 2 + 1;
    let [r0, r1, e0, e1] = &mut s.rows;
    for v in [&mut *r0, &mut *r1, &mut *e0, &mut *e1] {
        v.clear();
        v.resize(w + 1, 0.0);
    }
    let mut scale = 1.0f64;
    let step = 2f64.powi(-k);
    for i in 0..=n {
        let (r, er) = if i % 2 == 0 {
            (&mut *r0, &mut *e0)
        } else {
            (&mut *r1, &mut *e1)
        };
        r[i / 2] = c[i] * scale;
        er[i / 2] = e[i] * scale;
        scale *= step;
    }
    if !r0.iter().chain(r1.iter()).all(|x| x.is_finite()) {
        return None;
    }
    let decided = |x: f64, b: f64| x.abs() > ROUTH_SAFETY * b;
    let u = f64::EPSILON;
    let mut changes = 0usize;
    let mut prev_pos = r0[0] > 0.0;
    for _ in 0..n {
        let p = r1[0];
        if !decided(p, e1[0]) {
            return None;
        }
        if (p > 0.0) != prev_pos {
            changes += 1;
        }
        prev_pos = p > 0.0;
        // Next row: r0[j+1] − m r1[j+1], m = r0[0]/p, with the bound of each entry.
        let m = r0[0] / p;
        let em = (e0[0] + m.abs() * e1[0]) / p.abs() + u * m.abs();
        for j in 0..w {
            let (a, b) = (r0[j + 1], r1[j + 1]);
            let mb = m * b;
            let v = a - mb;
            e0[j] = e0[j + 1] + m.abs() * e1[j + 1] + b.abs() * em + u * (a.abs() + 2.0 * mb.abs());
            r0[j] = v;
        }
        r0[w] = 0.0;
        e0[w] = 0.0;
        std::mem::swap(r0, r1);
        std::mem::swap(e0, e1);
    }
    Some(changes)
}

/// The sampled count of [`winding_diagonal`] for one gain: the phase change of
/// Π_i Π_k (1 + β λ_i L_k(jω)) by [`winding_phase`] on [`winding_grid_of`]'s grid (each
/// interval bisected while a factor turns by more than `opts.max_phase_step`). The reference
/// for the exact count, and its fallback where the Routh arrays are not decided.
pub fn winding_sampled_diagonal(
    loops: &[TransferFunction],
    pz: &[PoleZero],
    k_eigs: &[f64],
    beta: f64,
    opts: &WindingOptions,
) -> WindingReport {
    let grid = winding_grid_of(pz, opts);
    let p_open = open_loop_rhp(pz, k_eigs);
    let mut lk: Vec<Complex<f64>> = vec![Complex::new(0.0, 0.0); loops.len()];
    let mut f = |w: f64| {
        for (x, l) in lk.iter_mut().zip(loops) {
            *x = tf_at(l, w);
        }
        let mut v = Vec::with_capacity(k_eigs.len() * loops.len());
        for &lam in k_eigs {
            for &x in lk.iter() {
                v.push(Complex::new(1.0, 0.0) + x * (beta * lam));
            }
        }
        v
    };
    let (d, evals, min_abs) = winding_phase(&mut f, &grid, opts);
    finish(beta, d, p_open, evals, min_abs)
}

/// The same count for a full square loop M(jω) (StateSpace): factors det(I + β λ_i M(jω)).
pub fn winding_matrix(
    m: &StateSpace,
    k_eigs: &[f64],
    beta: f64,
    opts: &WindingOptions,
) -> WindingReport {
    let poles = m.poles();
    let p_open = k_eigs.len() * rhp_count(&poles);
    let grid = grid_over_band(poles.iter().map(|p| p.norm()), opts);
    let p = m.n_outputs();
    let mut f = |w: f64| {
        let mw = if w.is_infinite() {
            m.d.map(|x| Complex::new(x, 0.0))
        } else {
            m.freq_response(w)
        };
        k_eigs
            .iter()
            .map(|&lam| {
                let mut a = mw.clone() * Complex::new(beta * lam, 0.0);
                for i in 0..p {
                    a[(i, i)] += Complex::new(1.0, 0.0);
                }
                a.determinant()
            })
            .collect()
    };
    let (d, evals, min_abs) = winding_phase(&mut f, &grid, opts);
    finish(beta, d, p_open, evals, min_abs)
}

// ------------------------------------------------------------------------------------------------
// Multivariable gain margin
// ------------------------------------------------------------------------------------------------

/// Multivariable gain margin κ* of a full square loop M: the smallest κ > 0 for which some
/// eigenvalue of κ M(jω) equals −1, i.e. 1/max|x| over negative-real-axis eigenvalue crossings
/// x. Crossings are located as sign changes of Im μ_j along tracked loci and refined by
/// bisection on ω. Returns (κ*, ω at the crossing) or None if no eigenvalue crosses.
pub fn multivariable_gain_margin(
    m: &StateSpace,
    omega: &[f64],
) -> Result<Option<(f64, f64)>, AnalysisError> {
    let loci = loci_matrix(m, &[1.0], omega)?;
    let mut best: Option<(f64, f64)> = None; // (|x|, ω)
    let consider = |x: Complex<f64>, w: f64, best: &mut Option<(f64, f64)>| {
        if x.re < 0.0 && best.is_none_or(|(bx, _)| x.re.abs() > bx) {
            *best = Some((x.re.abs(), w));
        }
    };
    for curve in &loci.mu {
        for k in 1..omega.len() {
            let (a, b) = (curve[k - 1], curve[k]);
            if a.im == 0.0 && a.re < 0.0 {
                consider(a, omega[k - 1], &mut best);
            }
            if a.im.signum() != b.im.signum() && (a.re < 0.0 || b.re < 0.0) {
                // Bisection on ω, following the eigenvalue nearest to the previous estimate.
                let (mut wl, mut wr) = (omega[k - 1], omega[k]);
                let (mut zl, mut zr) = (a, b);
                for _ in 0..80 {
                    let wm = (wl * wr).sqrt();
                    let ev =
                        eigenvalues_complex(&m.freq_response(wm)).map_err(AnalysisError::Lti)?;
                    let guess = (zl + zr) * 0.5;
                    let zm = ev
                        .iter()
                        .copied()
                        .min_by(|p, q| (p - guess).norm().total_cmp(&(q - guess).norm()))
                        .unwrap_or(guess);
                    if zm.im.signum() == zl.im.signum() {
                        wl = wm;
                        zl = zm;
                    } else {
                        wr = wm;
                        zr = zm;
                    }
                    if (wr - wl) <= 1e-14 * wr {
                        break;
                    }
                }
                let z = if zl.im.abs() < zr.im.abs() { zl } else { zr };
                consider(Complex::new(z.re, 0.0), (wl * wr).sqrt(), &mut best);
            }
        }
    }
    Ok(best.map(|(x, w)| (1.0 / x, w)))
}

// ------------------------------------------------------------------------------------------------
// Closed-loop state space of the network
// ------------------------------------------------------------------------------------------------

/// Closed-loop A of one channel of the network: N plants g in negative feedback with β K ⊗ n
/// (corrected (19), erratum (NI_THEORY §5.5): u = −β (K ⊗ Σc) y for zero reference).
/// States: [N plant realisations; N controller realisations].
pub fn channel_closed_loop(
    plant: &TransferFunction,
    ctrl: &TransferFunction,
    k: &DMatrix<f64>,
    beta: f64,
) -> Result<DMatrix<f64>, AnalysisError> {
    let n = k.nrows();
    let p = plant.to_state_space();
    let c = ctrl.to_state_space();
    let (np, nc) = (p.n_states(), c.n_states());
    let eye = DMatrix::<f64>::identity(n, n);
    let dp = p.d[(0, 0)];
    let dc = c.d[(0, 0)];
    // u = W [β (I⊗c_c) x_c − β d_c K (I⊗c_p) x_p],  W = (I + β d_c d_p K)^-1.
    let w = (&eye + k * (beta * dc * dp))
        .try_inverse()
        .ok_or(AnalysisError::IllPosed)?;
    let icp = eye.kronecker(&p.c); // N × N np
    let icc = eye.kronecker(&c.c); // N × N nc
    let u_p = &w * (k * &icp) * (-beta * dc);
    let u_c = &w * &icc * beta;
    // y = (I⊗c_p) x_p + d_p u
    let y_p = &icp + &u_p * dp;
    let y_c = &u_c * dp;
    let iap = eye.kronecker(&p.a);
    let ibp = eye.kronecker(&p.b);
    let iac = eye.kronecker(&c.a);
    let ibc = eye.kronecker(&c.b);
    let dim = n * (np + nc);
    let mut a = DMatrix::<f64>::zeros(dim, dim);
    let (sp, sc) = (n * np, n * nc);
    // ẋ_p = (I⊗a_p) x_p + (I⊗b_p) u
    a.view_mut((0, 0), (sp, sp))
        .copy_from(&(&iap + &ibp * &u_p));
    a.view_mut((0, sp), (sp, sc)).copy_from(&(&ibp * &u_c));
    // ẋ_c = (I⊗a_c) x_c − (I⊗b_c) K y
    a.view_mut((sp, 0), (sc, sp))
        .copy_from(&(-(&ibc * k * &y_p)));
    a.view_mut((sp, sp), (sc, sc))
        .copy_from(&(&iac - &ibc * k * &y_c));
    Ok(a)
}

/// Closed-loop A of the whole network: the six (or m) channel loops decouple, so it is the
/// block diagonal of [`channel_closed_loop`] (N(n_p + n_c) states per channel).
pub fn network_closed_loop(
    plant: &[TransferFunction],
    ctrl: &[TransferFunction],
    k: &DMatrix<f64>,
    beta: f64,
) -> Result<DMatrix<f64>, AnalysisError> {
    let blocks: Vec<DMatrix<f64>> = plant
        .iter()
        .zip(ctrl)
        .map(|(g, n)| channel_closed_loop(g, n, k, beta))
        .collect::<Result<_, _>>()?;
    let dim: usize = blocks.iter().map(|b| b.nrows()).sum();
    let mut a = DMatrix::zeros(dim, dim);
    let mut o = 0;
    for b in &blocks {
        a.view_mut((o, o), (b.nrows(), b.nrows())).copy_from(b);
        o += b.nrows();
    }
    Ok(a)
}

/// Closed-loop eigenvalue summary per channel: max Re λ.
#[derive(Debug, Clone, Serialize)]
pub struct ClosedLoopCheck {
    /// β of the check.
    pub beta: f64,
    /// max Re λ of the closed loop per channel.
    pub max_real_per_channel: Vec<f64>,
    /// Number of closed-loop eigenvalues with Re λ > 0, all channels (compare with Z).
    pub rhp_count: usize,
    /// Every max Re λ < 0.
    pub stable: bool,
}

/// Max real part of the closed-loop eigenvalues of each channel at β.
pub fn closed_loop_check(
    plant: &[TransferFunction],
    ctrl: &[TransferFunction],
    k: &DMatrix<f64>,
    beta: f64,
) -> Result<ClosedLoopCheck, AnalysisError> {
    let mut mx = Vec::with_capacity(plant.len());
    let mut rhp = 0;
    for (g, n) in plant.iter().zip(ctrl.iter()) {
        let a = channel_closed_loop(g, n, k, beta)?;
        let ev = eigenvalues_real(&a).map_err(AnalysisError::Lti)?;
        mx.push(ev.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max));
        rhp += ev.iter().filter(|z| z.re > 0.0).count();
    }
    let stable = mx.iter().all(|&x| x < 0.0);
    Ok(ClosedLoopCheck {
        beta,
        max_real_per_channel: mx,
        rhp_count: rhp,
        stable,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::paper;

    fn xorshift(seed: &mut u64) -> f64 {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Monic real polynomial (highest power first) with the given roots (conjugates paired).
    fn poly_of_roots(roots: &[Complex<f64>]) -> Vec<f64> {
        let mut p = vec![Complex::new(1.0, 0.0)];
        for r in roots {
            let mut q = vec![Complex::new(0.0, 0.0); p.len() + 1];
            for (i, &c) in p.iter().enumerate() {
                q[i] += c;
                q[i + 1] -= c * r;
            }
            p = q;
        }
        p.iter().map(|c| c.re).collect()
    }

    /// The Routh count equals the number of right-half-plane roots of 2,000 random real
    /// polynomials of degree 1–8 with roots 1e-3..1e3 in magnitude, at least 1e-3 of their
    /// magnitude off the axis; a root on the axis gives no count.
    #[test]
    fn routh_count_is_the_number_of_rhp_roots() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut scratch = RouthScratch::default();
        for _ in 0..2000 {
            let mut roots = Vec::new();
            let deg = 1 + (xorshift(&mut seed) * 8.0) as usize;
            while roots.len() < deg {
                let mag = 10f64.powf((xorshift(&mut seed) - 0.5) * 6.0);
                let mut re = (xorshift(&mut seed) - 0.5) * 2.0;
                if re.abs() < 1e-3 {
                    re = 1e-3f64.copysign(re);
                }
                if roots.len() + 2 <= deg && xorshift(&mut seed) < 0.6 {
                    let im = (1.0 - re * re).max(0.0).sqrt();
                    roots.push(Complex::new(re * mag, im * mag));
                    roots.push(Complex::new(re * mag, -im * mag));
                } else {
                    roots.push(Complex::new(re.signum() * mag, 0.0));
                }
            }
            let c = poly_of_roots(&roots);
            let e: Vec<f64> = c.iter().map(|x| f64::EPSILON * x.abs()).collect();
            let want = roots.iter().filter(|r| r.re > 0.0).count();
            assert_eq!(routh_rhp(&c, &e, &mut scratch), Some(want), "{roots:?}");
        }
        // s² + 1, s (s + 1), (s² + 1)(s + 2): roots on the axis, not decided.
        for c in [
            vec![1.0f64, 0.0, 1.0],
            vec![1.0, 1.0, 0.0],
            vec![1.0, 2.0, 1.0, 2.0],
        ] {
            let e: Vec<f64> = c.iter().map(|x| f64::EPSILON * x.abs()).collect();
            assert_eq!(routh_rhp(&c, &e, &mut scratch), None, "{c:?}");
        }
    }

    /// The exact count gives the sampled count's N, P and Z for the paper's loops on three
    /// graphs at gains around β* and far from it, for unstable loops, and for 300 random loops
    /// (stable and unstable, order 1–5) at gains 0.01..100; where the sampled count is itself
    /// unsure (non-integer phase or a factor within 1e-6 of 0) the case is skipped.
    #[test]
    fn exact_winding_equals_the_sampled_count() {
        let loops: Vec<TransferFunction> = paper::plant()
            .iter()
            .zip(paper::controller().iter())
            .map(|(g, n)| n.series(g))
            .collect();
        let unstable = vec![
            TransferFunction::new(vec![2.0], vec![1.0, -1.0, 3.0]).unwrap(),
            TransferFunction::new(vec![1.0, 1.0], vec![1.0, 2.0, 0.5, 0.1]).unwrap(),
        ];
        let opts = WindingOptions::default();
        let check = |ls: &[TransferFunction], ev: &[f64], betas: &[f64], must_be_exact: bool| {
            let pz: Vec<PoleZero> = ls.iter().map(PoleZero::of).collect();
            let exact = winding_diagonal_betas(ls, &pz, ev, betas, &opts);
            let mut compared = 0;
            for (r, &b) in exact.iter().zip(betas) {
                let g = winding_sampled_diagonal(ls, &pz, ev, b, &opts);
                if must_be_exact {
                    assert!(r.exact, "β = {b}");
                }
                if g.non_integer > 1e-6 || g.min_factor_abs < 1e-6 {
                    continue;
                }
                assert_eq!(
                    (r.n_ccw, r.z_closed, r.p_open, r.stable),
                    (g.n_ccw, g.z_closed, g.p_open, g.stable),
                    "β = {b}, {ls:?}"
                );
                compared += 1;
            }
            compared
        };
        let betas = [1.0, 0.99 * 30.43, 1.01 * 30.43, 3.0 * 26.8, 0.05, 500.0];
        for k in [paper::path_k(), paper::ring_k(), paper::star_k()] {
            let ev = k_spectrum(&k).unwrap().eigenvalues;
            assert_eq!(check(&loops, &ev, &betas, true), betas.len());
            assert_eq!(check(&unstable, &ev, &betas, true), betas.len());
        }
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut compared = 0;
        for _ in 0..300 {
            let order = 1 + (xorshift(&mut seed) * 5.0) as usize;
            let mut roots = Vec::new();
            while roots.len() < order {
                let mag = 10f64.powf((xorshift(&mut seed) - 0.5) * 4.0);
                let re = -(xorshift(&mut seed) - 0.15);
                if roots.len() + 2 <= order && xorshift(&mut seed) < 0.5 {
                    let im = (1.0 - re * re).max(0.0).sqrt();
                    roots.push(Complex::new(re * mag, im * mag));
                    roots.push(Complex::new(re * mag, -im * mag));
                } else {
                    roots.push(Complex::new(re.signum() * mag, 0.0));
                }
            }
            let den = poly_of_roots(&roots);
            let num: Vec<f64> = (0..order)
                .map(|_| (xorshift(&mut seed) - 0.3) * den[order])
                .collect();
            let l = TransferFunction::new(num, den).unwrap();
            let gains: Vec<f64> = (0..4)
                .map(|_| 10f64.powf((xorshift(&mut seed) - 0.5) * 4.0))
                .collect();
            compared += check(&[l], &[0.5, 2.0], &gains, false);
        }
        assert!(compared > 1000, "{compared} random cases compared");
        // Open-loop poles on the axis (an integrator, an undamped mode): not decided by the
        // Routh rule, so the sampled count is used.
        for den in [vec![1.0, 1.0, 0.0], vec![1.0, 1.0, 4.0, 4.0]] {
            let l = vec![TransferFunction::new(vec![1.0], den).unwrap()];
            let pz: Vec<PoleZero> = l.iter().map(PoleZero::of).collect();
            assert!(!winding_diagonal_betas(&l, &pz, &[1.0], &[0.5], &opts)[0].exact);
        }
    }

    /// Hand-built loops the constructor would reject (the fields are public) are left to the
    /// sampled count, not given a wrong exact count or a panic: an improper loop, whose
    /// numerator does not line up with its denominator coefficient by coefficient, and empty or
    /// zero denominators.
    #[test]
    fn hand_built_loops_are_not_counted_by_routh() {
        let opts = WindingOptions::default();
        // (s² − 3 s + 1)/(s + 2) at gain 1: 1 + L = (s² − 2 s + 3)/(s + 2), two RHP roots.
        let improper = vec![TransferFunction {
            num: vec![1.0, -3.0, 1.0],
            den: vec![1.0, 2.0],
        }];
        let pz: Vec<PoleZero> = improper.iter().map(PoleZero::of).collect();
        let r = &winding_diagonal_betas(&improper, &pz, &[1.0], &[1.0], &opts)[0];
        let s = winding_sampled_diagonal(&improper, &pz, &[1.0], 1.0, &opts);
        assert!(!r.exact);
        assert_eq!((r.z_closed, s.z_closed), (2, 2));
        for den in [vec![], vec![0.0]] {
            let l = vec![TransferFunction {
                num: vec![1.0],
                den,
            }];
            let pz: Vec<PoleZero> = l.iter().map(PoleZero::of).collect();
            assert!(
                !winding_diagonal_betas(&l, &pz, &[1.0], &[1.0], &opts)[0].exact,
                "{l:?}"
            );
        }
        let mut scratch = RouthScratch::default();
        assert_eq!(routh_rhp(&[], &[], &mut scratch), None);
        assert_eq!(routh_rhp(&[0.0], &[0.0], &mut scratch), None);
        assert_eq!(routh_rhp(&[0.0, 1.0, 1.0], &[0.0; 3], &mut scratch), None);
        assert_eq!(routh_rhp(&[-2.0], &[0.0], &mut scratch), Some(0));
    }

    /// The chunk products sum the same arguments as atan2 factor by factor, with factors of
    /// any scale (1e-300 .. 1e300), and fall back for a zero one.
    #[test]
    fn chunked_arg_sum_matches_the_sum_of_arguments() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for n in [1usize, 2, 7, 15, 16, 31, 36, 100] {
            let zs: Vec<Complex<f64>> = (0..n)
                .map(|_| {
                    let th = (next() - 0.5) * std::f64::consts::PI / 8.0;
                    let r = 10f64.powf((next() - 0.5) * 600.0);
                    Complex::from_polar(r, th)
                })
                .collect();
            let want: f64 = zs.iter().map(|z| z.arg()).sum();
            let got = chunked_arg_sum(&zs, 15);
            assert!(
                (got - want).abs() <= 1e-13 * (1.0 + want.abs()),
                "{n}: {got} vs {want}"
            );
        }
        let z = [
            Complex::new(1.0, 0.1),
            Complex::new(0.0, 0.0),
            Complex::new(2.0, -0.1),
        ];
        let want: f64 = z.iter().map(|z| z.arg()).sum();
        assert_eq!(chunked_arg_sum(&z, 15), want);
    }
}
