//! Exact SISO property tests (NI_THEORY §1.3 item 1): signs of the polynomials
//! −Im[N(jω)D(−jω)] = ω q(ω²) and Re[N(jω)D(−jω)] = r(ω²) on (0, ∞) from their positive real
//! roots (companion eigenvalues) — no frequency grid decides a verdict — plus the second-order
//! closed form as a cross-check and the imaginary-axis pole conditions of Def. 3.

use super::{Method, NiReport, Property};
use crate::lti::{poly, TransferFunction};
use nalgebra::Complex;

/// An even/odd part of N(jω)D(−jω) as a polynomial in x = ω², **ascending** powers, with the
/// coefficients that are zero up to rounding set to exactly zero.
#[derive(Debug, Clone)]
pub struct XPoly {
    /// `c[m]` multiplies x^m.
    pub c: Vec<f64>,
}

impl XPoly {
    /// Value at x.
    pub fn eval(&self, x: f64) -> f64 {
        self.c.iter().rev().fold(0.0, |acc, &v| acc * x + v)
    }
    fn is_zero(&self) -> bool {
        self.c.iter().all(|&v| v == 0.0)
    }
    /// Sign as x -> 0+ (lowest non-zero coefficient).
    fn sign_at_zero(&self) -> f64 {
        self.c
            .iter()
            .find(|&&v| v != 0.0)
            .map_or(0.0, |v| v.signum())
    }
    /// Sign as x -> ∞ (highest non-zero coefficient).
    fn sign_at_inf(&self) -> f64 {
        self.c
            .iter()
            .rev()
            .find(|&&v| v != 0.0)
            .map_or(0.0, |v| v.signum())
    }
    /// Distinct positive real roots, ascending.
    pub fn positive_roots(&self) -> Vec<f64> {
        let desc: Vec<f64> = self.c.iter().rev().copied().collect();
        let mut out: Vec<f64> = poly::roots(&desc)
            .unwrap_or_default()
            .into_iter()
            .filter(|z| z.re > 0.0 && z.im.abs() <= 1e-7 * z.norm())
            .map(|z| z.re)
            .collect();
        out.sort_by(|a, b| a.total_cmp(b));
        out.dedup_by(|a, b| (*a - *b).abs() <= 1e-9 * b.abs());
        out
    }
}

/// N(s)D(−s) in ascending powers, with per-coefficient rounding bounds Σ|n_i d_j|.
fn cross_poly(g: &TransferFunction) -> (Vec<f64>, Vec<f64>) {
    cross_poly_of(&g.num, &g.den)
}

/// a(s)b(−s) in ascending powers (a, b highest power first), with the rounding bounds.
fn cross_poly_of(a: &[f64], b: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let na: Vec<f64> = a.iter().rev().copied().collect(); // ascending
    let da: Vec<f64> = b.iter().rev().copied().collect();
    let mut p = vec![0.0; na.len() + da.len() - 1];
    let mut b = vec![0.0; p.len()];
    for (i, &n) in na.iter().enumerate() {
        for (j, &d) in da.iter().enumerate() {
            let dm = if j % 2 == 1 { -d } else { d }; // D(−s)
            p[i + j] += n * dm;
            b[i + j] += (n * d).abs();
        }
    }
    (p, b)
}

fn clean(v: f64, bound: f64) -> f64 {
    if v.abs() <= 64.0 * f64::EPSILON * bound {
        0.0
    } else {
        v
    }
}

/// q with −Im[N(jω)D(−jω)] = ω q(ω²): sign of −Im G(jω) = sign of j(G − G*) for ω > 0.
pub fn imag_poly(g: &TransferFunction) -> XPoly {
    let (p, b) = cross_poly(g);
    let mut c = Vec::new();
    let mut m = 0;
    while 2 * m + 1 < p.len() {
        let sgn = if m % 2 == 0 { 1.0 } else { -1.0 };
        // (jω)^(2m+1) = j (−1)^m ω^(2m+1)  ⇒  −Im part coefficient = −(−1)^m p[2m+1].
        c.push(clean(-sgn * p[2 * m + 1], b[2 * m + 1]));
        m += 1;
    }
    if c.is_empty() {
        c.push(0.0);
    }
    XPoly { c }
}

/// r with Re[N(jω)D(−jω)] = r(ω²): sign of Re G(jω).
pub fn real_poly(g: &TransferFunction) -> XPoly {
    even_part(cross_poly(g))
}

/// The even part of a(s)b(−s) (from [`cross_poly_of`]) as a polynomial in x = ω².
fn even_part((p, b): (Vec<f64>, Vec<f64>)) -> XPoly {
    let mut c = Vec::new();
    let mut m = 0;
    while 2 * m < p.len() {
        let sgn = if m % 2 == 0 { 1.0 } else { -1.0 };
        c.push(clean(sgn * p[2 * m], b[2 * m]));
        m += 1;
    }
    XPoly { c }
}

/// Sign pattern of an x-polynomial on (0, ∞).
#[derive(Debug, Clone)]
pub struct SignPattern {
    /// Roots on (0, ∞), in increasing order.
    pub roots: Vec<f64>,
    /// Sign on each open interval between consecutive roots (roots.len() + 1 entries).
    pub interval_signs: Vec<f64>,
    /// The polynomial is 0.
    pub identically_zero: bool,
}

impl SignPattern {
    /// The sign pattern of `q` on (0, ∞).
    pub fn of(q: &XPoly) -> SignPattern {
        if q.is_zero() {
            return SignPattern {
                roots: vec![],
                interval_signs: vec![0.0],
                identically_zero: true,
            };
        }
        let roots = q.positive_roots();
        let k = roots.len();
        let mut signs = Vec::with_capacity(k + 1);
        for i in 0..=k {
            let s = if i == 0 {
                q.sign_at_zero()
            } else if i == k {
                q.sign_at_inf()
            } else {
                q.eval((roots[i - 1] * roots[i]).sqrt()).signum()
            };
            signs.push(s);
        }
        SignPattern {
            roots,
            interval_signs: signs,
            identically_zero: false,
        }
    }
    /// q(x) >= 0 on (0, ∞).
    pub fn nonnegative(&self) -> bool {
        self.interval_signs.iter().all(|&s| s >= 0.0)
    }
    /// q(x) > 0 on (0, ∞).
    pub fn positive(&self) -> bool {
        !self.identically_zero
            && self.roots.is_empty()
            && self.interval_signs.iter().all(|&s| s > 0.0)
    }
    /// A point (x = ω²) inside the first interval with a negative sign.
    pub fn negative_point(&self) -> Option<f64> {
        let k = self.roots.len();
        self.interval_signs.iter().position(|&s| s < 0.0).map(|i| {
            if k == 0 {
                1.0
            } else if i == 0 {
                self.roots[0] / 2.0
            } else if i == k {
                self.roots[k - 1] * 2.0
            } else {
                (self.roots[i - 1] * self.roots[i]).sqrt()
            }
        })
    }
}

/// Pole classification for the NI definition.
#[derive(Debug, Clone, Default)]
pub struct PoleClass {
    /// Poles in the open right half-plane.
    pub rhp: usize,
    /// Imaginary-axis poles with ω0 >= 0 (one entry per root, conjugates dropped).
    pub axis: Vec<Complex<f64>>,
}

/// Counts `g`'s right-half-plane poles and lists its imaginary-axis poles.
pub fn classify_poles(g: &TransferFunction) -> PoleClass {
    classify_pole_list(&g.poles())
}

/// [`classify_poles`] of poles already computed.
pub fn classify_pole_list(poles: &[Complex<f64>]) -> PoleClass {
    let poles = poles.iter().copied();
    let scale = poles
        .clone()
        .map(|p| p.norm())
        .fold(0.0, f64::max)
        .max(1e-300);
    let mut pc = PoleClass::default();
    for p in poles {
        if p.re.abs() <= 1e-10 * scale.max(p.norm()) {
            if p.im >= 0.0 {
                pc.axis.push(Complex::new(0.0, p.im));
            }
        } else if p.re > 0.0 {
            pc.rhp += 1;
        }
    }
    pc
}

/// Band used for evidence (never for verdicts): 1e-3·ω_min(poles, zeros) .. 1e3·ω_max.
pub fn evidence_band(g: &TransferFunction) -> (f64, f64) {
    evidence_band_of(&PoleZero::of(g))
}

/// Poles and zeros of a transfer function, computed once and shared by the tests and margins
/// that need them (each is a companion-matrix eigenvalue problem above degree 2).
#[derive(Debug, Clone)]
pub struct PoleZero {
    /// Roots of the denominator.
    pub poles: Vec<Complex<f64>>,
    /// Roots of the numerator.
    pub zeros: Vec<Complex<f64>>,
}

impl PoleZero {
    /// Poles and zeros of `g` (the same values [`TransferFunction::poles`] / `zeros` return).
    pub fn of(g: &TransferFunction) -> PoleZero {
        PoleZero {
            poles: g.poles(),
            zeros: g.zeros(),
        }
    }
}

/// [`evidence_band`] from poles and zeros already computed.
pub fn evidence_band_of(pz: &PoleZero) -> (f64, f64) {
    let mags: Vec<f64> = pz
        .poles
        .iter()
        .chain(pz.zeros.iter())
        .map(|z| z.norm())
        .filter(|&m| m > 0.0)
        .collect();
    let lo = mags.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = mags.iter().copied().fold(0.0, f64::max);
    if lo.is_finite() && hi > 0.0 {
        (1e-3 * lo, 1e3 * hi)
    } else {
        (1e-3, 1e3)
    }
}

/// Minimise `f` on a log grid of [lo, hi] (then golden-section on log ω around the best
/// point). Evidence only. Returns (ω, f(ω)).
pub fn minimise_log(f: &dyn Fn(f64) -> f64, lo: f64, hi: f64, n: usize) -> (f64, f64) {
    minimise_log_at(f, lo, hi, n, None)
}

/// [`minimise_log`], evaluating only the grid points that can hold the grid's minimum when
/// `turns` lists every frequency where `f` can stop being monotone (its stationary points,
/// poles, jumps). Between two listed frequencies f is monotone, so its smallest grid value
/// there sits at a grid end or next to a listed frequency: the grid ends and the two grid
/// points on either side of each listed frequency are evaluated, the first strict minimum in
/// grid order is kept as in the full scan, and the golden-section refinement is the same. The
/// result is the full scan's (ω, f(ω)) (`analysis::siso::tests` compare them on random
/// systems). `None` scans the whole grid.
pub fn minimise_log_at(
    f: &dyn Fn(f64) -> f64,
    lo: f64,
    hi: f64,
    n: usize,
    turns: Option<&[f64]>,
) -> (f64, f64) {
    let (l0, l1) = (lo.ln(), hi.ln());
    let n = n.max(3);
    let mut best = (lo, f64::INFINITY, 0usize);
    let w_at = |k: usize| (l0 + (l1 - l0) * k as f64 / (n - 1) as f64).exp();
    match turns {
        None => {
            for k in 0..n {
                let w = w_at(k);
                let v = f(w);
                if v < best.1 {
                    best = (w, v, k);
                }
            }
        }
        Some(turns) => {
            let mut idx: Vec<usize> = vec![0, n - 1];
            for &t in turns {
                if !(t > 0.0 && t.is_finite()) {
                    continue;
                }
                let kf = (t.ln() - l0) / (l1 - l0) * (n - 1) as f64;
                if !(kf > -2.0 && kf < (n + 1) as f64) {
                    continue;
                }
                let k0 = kf.floor() as i64;
                for k in k0 - 1..=k0 + 2 {
                    if k >= 0 && (k as usize) < n {
                        idx.push(k as usize);
                    }
                }
            }
            idx.sort_unstable();
            idx.dedup();
            for k in idx {
                let w = w_at(k);
                let v = f(w);
                if v < best.1 {
                    best = (w, v, k);
                }
            }
        }
    }
    let step = (l1 - l0) / (n - 1) as f64;
    let (mut a, mut b) = (best.0.ln() - step, best.0.ln() + step);
    let gr = 0.5 * (5f64.sqrt() - 1.0);
    let mut x1 = b - gr * (b - a);
    let mut x2 = a + gr * (b - a);
    let (mut f1, mut f2) = (f(x1.exp()), f(x2.exp()));
    for _ in 0..60 {
        if f1 < f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - gr * (b - a);
            f1 = f(x1.exp());
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + gr * (b - a);
            f2 = f(x2.exp());
        }
    }
    let (w, v) = if f1 < f2 {
        (x1.exp(), f1)
    } else {
        (x2.exp(), f2)
    };
    if v < best.1 {
        (w, v)
    } else {
        (best.0, best.1)
    }
}

/// Second-order closed form (NI_THEORY §1.3): G = (b1 s + b0)/(s² + a1 s + a0) + d with
/// a0, a1 > 0: NI ⇔ b1 ≥ 0 and a1 b0 − a0 b1 ≥ 0; SNI additionally (b0, b1) ≠ 0.
/// Returns (NI, SNI), or None when G is not of that form.
pub fn second_order_closed_form(g: &TransferFunction) -> Option<(bool, bool)> {
    if g.order() != 2 {
        return None;
    }
    let (a1, a0) = (g.den[1], g.den[2]);
    if !(a1 > 0.0 && a0 > 0.0) {
        return None;
    }
    let np = g.num_padded();
    let d = np[0];
    let b1 = np[1] - d * a1;
    let b0 = np[2] - d * a0;
    let ni = b1 >= 0.0 && a1 * b0 - a0 * b1 >= 0.0;
    Some((ni, ni && (b0 != 0.0 || b1 != 0.0)))
}

fn fmt_roots(r: &[f64]) -> String {
    if r.is_empty() {
        "none".into()
    } else {
        r.iter()
            .map(|x| format!("{:.6e}", x.sqrt()))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// j(G − G*) = −2 Im G for SISO, and its scale-free version −sin(arg G).
fn ni_value(g: &TransferFunction, w: f64) -> (f64, f64) {
    let v = g.freq_response(w);
    (-2.0 * v.im, -v.im / v.norm().max(1e-300))
}
fn pr_value(g: &TransferFunction, w: f64) -> (f64, f64) {
    let v = g.freq_response(w);
    (2.0 * v.re, v.re / v.norm().max(1e-300))
}

/// Evidence: (worst ω, raw value there). The worst point minimises the scale-free measure
/// (for a failing test, inside the first negative interval).
fn evidence(
    g: &TransferFunction,
    pz: &PoleZero,
    val: fn(&TransferFunction, f64) -> (f64, f64),
    pat: &SignPattern,
    which: Measure,
) -> (f64, f64) {
    let (lo, hi) = evidence_band_of(pz);
    let (lo, hi) = match pat.negative_point() {
        Some(x) => {
            // Search the failing interval only.
            let k = pat.roots.len();
            let i = pat
                .interval_signs
                .iter()
                .position(|&s| s < 0.0)
                .unwrap_or(0);
            let a = if i == 0 {
                lo.min(x.sqrt() / 10.0)
            } else {
                pat.roots[i - 1].sqrt()
            };
            let b = if i == k {
                hi.max(x.sqrt() * 10.0)
            } else {
                pat.roots[i].sqrt()
            };
            (a, b)
        }
        None => (lo, hi),
    };
    // A failing test reports the raw minimum inside the failing band (the eigenvalue of
    // j(G − G*) or G + G* that is most negative); a passing one the point of smallest
    // scale-free margin (raw values of relative-degree-2 channels just decay at the band edges).
    let failing = pat.negative_point().is_some();
    let f = |w: f64| if failing { val(g, w).0 } else { val(g, w).1 };
    let turns = evidence_turns(g, pz, which, failing);
    let (w, _) = minimise_log_at(&f, lo, hi, 400, turns.as_deref());
    (w, val(g, w).0)
}

/// Which evidence measure: NI (−Im G) or passivity (Re G).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Measure {
    Ni,
    Pr,
}

/// Ascending-coefficient polynomial helpers (in x = ω²) for [`evidence_turns`].
fn xmul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; (a.len() + b.len()).saturating_sub(1).max(1)];
    for (i, &x) in a.iter().enumerate() {
        for (j, &y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}
fn xder(a: &[f64]) -> Vec<f64> {
    if a.len() <= 1 {
        return vec![0.0];
    }
    a[1..]
        .iter()
        .enumerate()
        .map(|(i, &c)| c * (i + 1) as f64)
        .collect()
}
fn xlin(a: &[f64], ka: f64, b: &[f64], kb: f64) -> Vec<f64> {
    (0..a.len().max(b.len()))
        .map(|i| ka * a.get(i).copied().unwrap_or(0.0) + kb * b.get(i).copied().unwrap_or(0.0))
        .collect()
}
fn xtimes_x(a: &[f64]) -> Vec<f64> {
    let mut v = vec![0.0];
    v.extend_from_slice(a);
    v
}

/// Every ω > 0 where the evidence measure of [`evidence`] can turn, for
/// [`minimise_log_at`]; None when the measure is degenerate (constant phase) or a root
/// finder fails, and the whole grid is scanned.
///
/// With N(jω)D(−jω) = r(x) − jω q(x) and |D(jω)|² = e(x) (x = ω²; [`real_poly`],
/// [`imag_poly`]): the phase φ of G turns where φ' ∝ r q + 2x (r q' − q r') vanishes, so the
/// scale-free measures −sin φ (NI) and cos φ (PR) turn there and where cos φ = 0 (r = 0) resp.
/// sin φ = 0 (q = 0); the raw measures 2ωq/e (NI) and 2r/e (PR) of a failing test turn
/// where q e + 2x (q' e − q e') resp. r' e − r e' vanish. Pole and zero magnitudes are added
/// for the jumps at imaginary-axis poles and zeros. Roots with a small imaginary part (a
/// multiple root blurred by rounding) are kept: an extra frequency costs four evaluations, a
/// missed one could move the minimum.
fn evidence_turns(
    g: &TransferFunction,
    pz: &PoleZero,
    which: Measure,
    failing: bool,
) -> Option<Vec<f64>> {
    let q = imag_poly(g).c;
    let r = real_poly(g).c;
    let mut polys: Vec<Vec<f64>> = Vec::new();
    if failing {
        let e = even_part(cross_poly_of(&g.den, &g.den)).c;
        let (e1, q1, r1) = (xder(&e), xder(&q), xder(&r));
        match which {
            Measure::Ni => polys.push(xlin(
                &xmul(&q, &e),
                1.0,
                &xtimes_x(&xlin(&xmul(&q1, &e), 1.0, &xmul(&q, &e1), -1.0)),
                2.0,
            )),
            Measure::Pr => polys.push(xlin(&xmul(&r1, &e), 1.0, &xmul(&r, &e1), -1.0)),
        }
    } else {
        let (q1, r1) = (xder(&q), xder(&r));
        polys.push(xlin(
            &xmul(&r, &q),
            1.0,
            &xtimes_x(&xlin(&xmul(&r, &q1), 1.0, &xmul(&q, &r1), -1.0)),
            2.0,
        ));
        polys.push(match which {
            Measure::Ni => r.clone(),
            Measure::Pr => q.clone(),
        });
    }
    if polys[0].iter().all(|&c| c == 0.0) {
        return None;
    }
    let mut out: Vec<f64> = pz
        .poles
        .iter()
        .chain(&pz.zeros)
        .map(|z| z.norm())
        .filter(|&m| m > 0.0)
        .collect();
    for p in &polys {
        if p.iter().all(|&c| c == 0.0) {
            continue;
        }
        let desc: Vec<f64> = p.iter().rev().copied().collect();
        for z in poly::roots(&desc)? {
            if z.re > 0.0 && z.im.abs() <= 0.1 * z.norm() {
                out.push(z.re.sqrt());
            }
        }
    }
    Some(out)
}

/// Stability (all poles in Re s < 0).
pub fn check_stable(g: &TransferFunction) -> NiReport {
    check_stable_of(&g.poles())
}

/// [`check_stable`] from poles already computed.
pub fn check_stable_of(poles: &[Complex<f64>]) -> NiReport {
    let worst = poles.iter().map(|p| p.re).fold(f64::NEG_INFINITY, f64::max);
    let ok = poles.iter().all(|p| p.re < 0.0);
    NiReport {
        property: Property::Stable,
        verdict: ok,
        worst_omega: poles
            .iter()
            .max_by(|a, b| a.re.total_cmp(&b.re))
            .map_or(0.0, |p| p.im.abs()),
        min_eig: if poles.is_empty() {
            f64::NEG_INFINITY
        } else {
            -worst
        },
        min_rel: f64::NAN,
        method: Method::Poles,
        closed_form: None,
        detail: if poles.is_empty() {
            "static gain".into()
        } else {
            format!("max Re(pole) = {worst:.6e}")
        },
    }
}

/// NI (Def. 3) and SNI (Def. 4) by the exact polynomial test. Returns (NI, SNI).
pub fn check_ni(g: &TransferFunction) -> (NiReport, NiReport) {
    check_ni_of(g, &PoleZero::of(g))
}

/// [`check_ni`] with the poles and zeros of `g` already computed.
pub fn check_ni_of(g: &TransferFunction, pz: &PoleZero) -> (NiReport, NiReport) {
    let q = imag_poly(g);
    let pat = SignPattern::of(&q);
    let pc = classify_pole_list(&pz.poles);
    let cf = second_order_closed_form(g);
    let mut why = Vec::new();
    let mut ni = pat.nonnegative();
    if !ni {
        why.push(format!(
            "Im G(jω) > 0 on an interval (q(ω²) < 0); q roots at ω = {}",
            fmt_roots(&pat.roots)
        ));
    }
    if pc.rhp > 0 {
        ni = false;
        why.push(format!("{} pole(s) in Re s > 0", pc.rhp));
    }
    // Imaginary-axis poles: simple with Hermitian ≥ 0 residue of jG (ω0 > 0); at 0, order ≤ 2
    // and lim s²G ≥ 0 — "≥", which the paper's Def. 3 prints without the "=", erratum
    // (NI_THEORY §1.1).
    let dden = poly::polyder(&g.den);
    let mut axis_ok = true;
    let mut counted: Vec<(Complex<f64>, usize)> = Vec::new();
    for p in &pc.axis {
        if let Some(e) = counted
            .iter_mut()
            .find(|(z, _)| (z - p).norm() <= 1e-8 * p.norm().max(1e-8))
        {
            e.1 += 1;
        } else {
            counted.push((*p, 1));
        }
    }
    for (p, mult) in &counted {
        if p.im == 0.0 || p.norm() <= 1e-12 {
            if *mult > 2 {
                axis_ok = false;
                why.push("pole at s = 0 of order > 2".into());
            } else if *mult == 2 {
                // lim s² G(s) = N(0) / (D(s)/s²)(0); D monic ascending coefficient 2.
                let d2 = g.den[g.den.len() - 3];
                let l = g.num.last().copied().unwrap_or(0.0) / d2;
                if l < 0.0 {
                    axis_ok = false;
                    why.push(format!("lim s²G(s) = {l:.3e} < 0"));
                }
            }
        } else if *mult > 1 {
            axis_ok = false;
            why.push(format!("repeated imaginary-axis pole at {p}"));
        } else {
            let k0 = Complex::new(0.0, 1.0) * poly::polyval(&g.num, *p) / poly::polyval(&dden, *p);
            if k0.re < -1e-12 * k0.norm() || k0.im.abs() > 1e-8 * k0.norm().max(1e-300) {
                axis_ok = false;
                why.push(format!("residue of jG at {p} is {k0:.3e}, not real ≥ 0"));
            }
        }
    }
    ni = ni && axis_ok;
    let stable = pc.rhp == 0 && pc.axis.is_empty();
    let sni = ni && stable && pat.positive();
    let mut why_sni = why.clone();
    if ni && !stable {
        why_sni.push("not in RH∞ (imaginary-axis poles)".into());
    }
    if ni && !pat.positive() {
        if pat.identically_zero {
            why_sni.push("Im G ≡ 0".into());
        } else {
            why_sni.push(format!("j(G − G*) = 0 at ω = {}", fmt_roots(&pat.roots)));
        }
    }
    let (w, v) = evidence(g, pz, ni_value, &pat, Measure::Ni);
    let rel = ni_value(g, w).1;
    let mk = |prop, verdict: bool, why: &Vec<String>, cf: Option<bool>| NiReport {
        property: prop,
        verdict,
        worst_omega: w,
        min_eig: v,
        min_rel: rel,
        method: Method::ExactPolynomial,
        closed_form: cf,
        detail: if why.is_empty() {
            format!(
                "q(ω²) has no positive root; sign {:+}",
                pat.interval_signs[0]
            )
        } else {
            why.join("; ")
        },
    };
    (
        mk(Property::NegativeImaginary, ni, &why, cf.map(|c| c.0)),
        mk(
            Property::StrictlyNegativeImaginary,
            sni,
            &why_sni,
            cf.map(|c| c.1),
        ),
    )
}

/// Passive / PR (Def. 1: stable and Re G(jω) ≥ 0) and strictly passive (Def. 2: Re G(jω) > 0
/// for every finite ω ≥ 0), by the exact even-polynomial test. Returns (PR, SP).
pub fn check_passive(g: &TransferFunction) -> (NiReport, NiReport) {
    check_passive_of(g, &PoleZero::of(g))
}

/// [`check_passive`] with the poles and zeros of `g` already computed.
pub fn check_passive_of(g: &TransferFunction, pz: &PoleZero) -> (NiReport, NiReport) {
    let r = real_poly(g);
    let pat = SignPattern::of(&r);
    let pc = classify_pole_list(&pz.poles);
    let stable = pc.rhp == 0 && pc.axis.is_empty();
    let mut why = Vec::new();
    if !stable {
        why.push("not in RH∞".to_string());
    }
    if !pat.nonnegative() {
        why.push(format!(
            "Re G(jω) < 0 on an interval; roots at ω = {}",
            fmt_roots(&pat.roots)
        ));
    }
    let pr = stable && pat.nonnegative();
    let r0 = r.c[0];
    let sp = pr && pat.positive() && r0 > 0.0;
    let mut why_sp = why.clone();
    if pr && !sp {
        if r0 <= 0.0 {
            why_sp.push("Re G(0) = 0".into());
        }
        if !pat.roots.is_empty() {
            why_sp.push(format!("Re G(jω) = 0 at ω = {}", fmt_roots(&pat.roots)));
        }
    }
    let (w, v) = evidence(g, pz, pr_value, &pat, Measure::Pr);
    let rel = pr_value(g, w).1;
    let mk = |prop, verdict: bool, why: &Vec<String>| NiReport {
        property: prop,
        verdict,
        worst_omega: w,
        min_eig: v,
        min_rel: rel,
        method: Method::ExactPolynomial,
        closed_form: None,
        detail: if why.is_empty() {
            "r(ω²) has no positive root".into()
        } else {
            why.join("; ")
        },
    };
    (
        mk(Property::Passive, pr, &why),
        mk(Property::StrictlyPassive, sp, &why_sp),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Small deterministic generator (xorshift) for the random systems.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        /// 10^u, u uniform in [lo, hi].
        fn mag(&mut self, lo: f64, hi: f64) -> f64 {
            10f64.powf(lo + (hi - lo) * self.next())
        }
        /// Monic polynomial of the given degree with random real and complex roots (real
        /// parts of either sign when `unstable`), highest power first.
        fn poly(&mut self, deg: usize, unstable: bool) -> Vec<f64> {
            let mut p = vec![1.0];
            let mut left = deg;
            while left > 0 {
                let m = self.mag(-3.0, 3.0);
                let sign = if unstable && self.next() < 0.3 {
                    1.0
                } else {
                    -1.0
                };
                if left >= 2 && self.next() < 0.5 {
                    // Complex pair at magnitude m, damping from 1e-3 to 1.
                    let zeta = self.mag(-3.0, 0.0).min(0.999);
                    p = crate::lti::poly::polymul(&p, &[1.0, -2.0 * sign * zeta * m, m * m]);
                    left -= 2;
                } else {
                    p = crate::lti::poly::polymul(&p, &[1.0, -sign * m]);
                    left -= 1;
                }
            }
            p
        }
    }

    fn ref_and_fast(g: &TransferFunction) -> [((f64, f64), (f64, f64)); 2] {
        let pz = PoleZero::of(g);
        let out = [Measure::Ni, Measure::Pr].map(|which| {
            let pat = SignPattern::of(&match which {
                Measure::Ni => imag_poly(g),
                Measure::Pr => real_poly(g),
            });
            let val = match which {
                Measure::Ni => ni_value,
                Measure::Pr => pr_value,
            };
            let fast = evidence(g, &pz, val, &pat, which);
            // The reference: the same band and measure, the whole 400-point grid.
            let failing = pat.negative_point().is_some();
            let (lo, hi) = evidence_band_of(&pz);
            let (lo, hi) = match pat.negative_point() {
                Some(x) => {
                    let k = pat.roots.len();
                    let i = pat.interval_signs.iter().position(|&s| s < 0.0).unwrap();
                    let a = if i == 0 {
                        lo.min(x.sqrt() / 10.0)
                    } else {
                        pat.roots[i - 1].sqrt()
                    };
                    let b = if i == k {
                        hi.max(x.sqrt() * 10.0)
                    } else {
                        pat.roots[i].sqrt()
                    };
                    (a, b)
                }
                None => (lo, hi),
            };
            let f = |w: f64| if failing { val(g, w).0 } else { val(g, w).1 };
            let (w, _) = minimise_log(&f, lo, hi, 400);
            (fast, (w, val(g, w).0))
        });
        out
    }

    /// The evidence found from the measure's turning points is the full grid scan's, bit for
    /// bit, on random stable and unstable systems of order 1..5 (lightly damped pairs,
    /// non-minimum-phase zeros, feedthrough), on the paper's channels and on boundary cases.
    #[test]
    fn evidence_from_turning_points_equals_the_grid_scan() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let mut systems: Vec<TransferFunction> = Vec::new();
        for _ in 0..400 {
            let nd = 1 + (rng.next() * 5.0) as usize;
            let nn = (rng.next() * (nd + 1) as f64) as usize;
            let unstable = rng.next() < 0.3;
            let den = rng.poly(nd, unstable);
            let mut num = rng.poly(nn, true);
            let k = rng.mag(-4.0, 4.0) * if rng.next() < 0.3 { -1.0 } else { 1.0 };
            num.iter_mut().for_each(|c| *c *= k);
            systems.push(TransferFunction::new(num, den).unwrap());
        }
        systems.extend(crate::analysis::paper::plant());
        systems.extend(crate::analysis::paper::controller());
        let tf = |n: &[f64], d: &[f64]| TransferFunction::new(n.to_vec(), d.to_vec()).unwrap();
        systems.extend([
            tf(&[1.0], &[1.0, 1.0]),
            tf(&[1.0, -1.0], &[1.0, 2.0, 1.0]),
            tf(&[1.0], &[1.0, 0.01, 1.0]),
            tf(&[1.0, 3.0], &[1.0, 7.0, 14.0, 8.0]),
            tf(&[1.0, 8.0], &[1.0, 7.0, 14.0, 8.0]),
            tf(&[1.0, 0.0, 1.0], &[1.0, 3.0, 3.0, 1.0]),
            tf(&[1.0], &[1.0, 0.0]),
            tf(&[1.0], &[1.0, 0.0, 1.0]),
            tf(&[2.0], &[1.0]),
            tf(&[1.0, 1.0], &[1.0, 1.0, 1.0]),
            tf(&[1.0 + 1e-9, 1.0], &[1.0, 1.0, 1.0]),
        ]);
        // The turning points exist for all but the constant-phase systems (static gain,
        // integrator, undamped mode), so the comparison is of the fast path, not the fallback.
        let with_turns = systems
            .iter()
            .filter(|g| {
                let pz = PoleZero::of(g);
                [
                    (Measure::Ni, false),
                    (Measure::Pr, false),
                    (Measure::Ni, true),
                ]
                .iter()
                .all(|&(m, f)| evidence_turns(g, &pz, m, f).is_some())
            })
            .count();
        assert!(
            with_turns + 3 >= systems.len(),
            "{with_turns} of {}",
            systems.len()
        );
        for g in &systems {
            for (fast, full) in ref_and_fast(g) {
                assert!(
                    fast.0.to_bits() == full.0.to_bits() && fast.1.to_bits() == full.1.to_bits(),
                    "{g}: turning points {fast:?}, grid scan {full:?}"
                );
            }
        }
    }
}
