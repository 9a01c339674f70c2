//! Real polynomials (coefficients highest power first): evaluation, products, roots.
//!
//! Roots come from the eigenvalues of a balanced companion matrix, polished by Newton steps on
//! the original polynomial; degrees 1 and 2 use closed forms (the stable quadratic formula), so
//! the paper's tiny coefficients (1e-5 .. 1e-16) lose no accuracy.

use nalgebra::{Complex, DMatrix, Schur};

/// Evaluate `p` (highest power first) at a complex point by Horner's rule.
pub fn polyval(p: &[f64], s: Complex<f64>) -> Complex<f64> {
    let mut acc = Complex::new(0.0, 0.0);
    for &c in p {
        acc = acc * s + c;
    }
    acc
}

/// Evaluate `p` at a real point.
pub fn polyval_real(p: &[f64], x: f64) -> f64 {
    p.iter().fold(0.0, |acc, &c| acc * x + c)
}

/// Product of two polynomials.
pub fn polymul(a: &[f64], b: &[f64]) -> Vec<f64> {
    if a.is_empty() || b.is_empty() {
        return Vec::new();
    }
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, &x) in a.iter().enumerate() {
        for (j, &y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

/// p(-s): flip the sign of every odd-power coefficient.
pub fn reflect(p: &[f64]) -> Vec<f64> {
    let n = p.len();
    p.iter()
        .enumerate()
        .map(|(i, &c)| if (n - 1 - i) % 2 == 1 { -c } else { c })
        .collect()
}

/// Derivative.
pub fn polyder(p: &[f64]) -> Vec<f64> {
    let n = p.len();
    if n <= 1 {
        return vec![0.0];
    }
    p[..n - 1]
        .iter()
        .enumerate()
        .map(|(i, &c)| c * (n - 1 - i) as f64)
        .collect()
}

/// Drop leading coefficients that are exactly zero (keeps at least one coefficient).
pub fn strip_leading_zeros(p: &[f64]) -> Vec<f64> {
    match p.iter().position(|&c| c != 0.0) {
        Some(i) => p[i..].to_vec(),
        None => vec![0.0],
    }
}

/// All complex roots of `p` (highest power first). Leading zeros are stripped first; a constant
/// polynomial has no roots. Returns `None` only if the eigenvalue iteration fails to converge.
pub fn roots(p: &[f64]) -> Option<Vec<Complex<f64>>> {
    let p = strip_leading_zeros(p);
    // Roots at the origin: trailing zeros.
    let trailing = p.iter().rev().take_while(|&&c| c == 0.0).count();
    let core = &p[..p.len() - trailing];
    let mut out: Vec<Complex<f64>> = vec![Complex::new(0.0, 0.0); trailing];
    let deg = core.len().saturating_sub(1);
    match deg {
        0 => {}
        1 => out.push(Complex::new(-core[1] / core[0], 0.0)),
        2 => {
            let (a, b, c) = (core[0], core[1], core[2]);
            let disc = b * b - 4.0 * a * c;
            if disc >= 0.0 {
                // Stable form: no cancellation between -b and sqrt(disc).
                let q = -0.5 * (b + b.signum() * disc.sqrt());
                let q = if q == 0.0 { -0.5 * disc.sqrt() } else { q };
                out.push(Complex::new(q / a, 0.0));
                out.push(Complex::new(if q != 0.0 { c / q } else { 0.0 }, 0.0));
            } else {
                let re = -b / (2.0 * a);
                let im = (-disc).sqrt() / (2.0 * a);
                out.push(Complex::new(re, im.abs()));
                out.push(Complex::new(re, -im.abs()));
            }
        }
        _ => {
            let n = deg;
            let mut comp = DMatrix::<f64>::zeros(n, n);
            for j in 0..n {
                comp[(0, j)] = -core[j + 1] / core[0];
            }
            for i in 1..n {
                comp[(i, i - 1)] = 1.0;
            }
            balance_in_place(&mut comp);
            let schur = Schur::try_new(comp, f64::EPSILON, 100_000)?;
            let ev = schur.complex_eigenvalues();
            for z in ev.iter() {
                out.push(polish_root(core, *z));
            }
        }
    }
    Some(out)
}

/// A few Newton steps on the original polynomial; keep a step only if it lowers |p|.
fn polish_root(p: &[f64], z0: Complex<f64>) -> Complex<f64> {
    let dp = polyder(p);
    let mut z = z0;
    let mut fz = polyval(p, z).norm();
    for _ in 0..4 {
        let d = polyval(&dp, z);
        if d.norm() == 0.0 {
            break;
        }
        let cand = z - polyval(p, z) / d;
        let fc = polyval(p, cand).norm();
        if fc.is_finite() && fc < fz {
            z = cand;
            fz = fc;
        } else {
            break;
        }
    }
    // A real polynomial's real root should come out exactly real.
    if z.im.abs() <= 1e-14 * z.norm() {
        z.im = 0.0;
    }
    z
}

/// Osborne / Parlett–Reinsch balancing with radix 2 (exact in floating point): D^-1 A D with
/// row and column 1-norms equalised. Returns the diagonal of D.
pub fn balance_in_place(a: &mut DMatrix<f64>) -> Vec<f64> {
    let n = a.nrows();
    let mut d = vec![1.0; n];
    let radix = 2.0f64;
    for _sweep in 0..200 {
        let mut converged = true;
        for i in 0..n {
            let mut c = 0.0;
            let mut r = 0.0;
            for j in 0..n {
                if j != i {
                    c += a[(j, i)].abs();
                    r += a[(i, j)].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let s = c + r;
            let mut f = 1.0;
            let mut cc = c;
            let mut rr = r;
            while cc < rr / radix {
                cc *= radix;
                rr /= radix;
                f *= radix;
            }
            while cc >= rr * radix {
                cc /= radix;
                rr *= radix;
                f /= radix;
            }
            if (cc + rr) < 0.95 * s {
                converged = false;
                d[i] *= f;
                for j in 0..n {
                    a[(i, j)] /= f;
                    a[(j, i)] *= f;
                }
            }
        }
        if converged {
            break;
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quadratic_and_cubic_roots() {
        let r = roots(&[1.0, -3.0, 2.0]).unwrap();
        let mut re: Vec<f64> = r.iter().map(|z| z.re).collect();
        re.sort_by(|a, b| a.partial_cmp(b).unwrap());
        assert!((re[0] - 1.0).abs() < 1e-15 && (re[1] - 2.0).abs() < 1e-15);
        // (s+1)(s+2)(s+3)
        let r = roots(&[1.0, 6.0, 11.0, 6.0]).unwrap();
        let mut re: Vec<f64> = r.iter().map(|z| z.re).collect();
        re.sort_by(|a, b| a.partial_cmp(b).unwrap());
        for (k, want) in [-3.0, -2.0, -1.0].iter().enumerate() {
            assert!((re[k] - want).abs() < 1e-12, "{re:?}");
        }
    }

    #[test]
    fn reflect_flips_odd_powers() {
        assert_eq!(reflect(&[1.0, 2.0, 3.0]), vec![1.0, -2.0, 3.0]);
        assert_eq!(reflect(&[1.0, 2.0]), vec![-1.0, 2.0]);
    }
}
