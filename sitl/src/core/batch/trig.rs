//! Lane versions of [`crate::core::fmath`]'s `sin_cos` and `atan2`: the same fdlibm
//! polynomials in the same operation order, with the scalar's range tests turned into lane
//! masks and selects, so every lane gets the bits the scalar function returns (< 1 ulp of libm,
//! the contract of `fmath`). Where the scalar hands an argument to libm (sin/cos outside
//! [-pi/4, pi/4], atan2 of zeros, infinities, NaN, magnitudes past 2^+-1020) the lane does the
//! same, one lane at a time, after the vector code: those arguments do not occur in flight.

// fdlibm's constants are the scalar module's.
use super::lanes::select;
use super::{L, M, W};
use crate::core::fmath::{
    AT, ATANHI, ATANLO, C1, C2, C3, C4, C5, C6, HUGE, PIO2_HI, PIO2_LO, PI_HI, PI_LO, S1, S2, S3,
    S4, S5, S6, TINY,
};

/// (sin x, cos x) per lane, bit for bit `fmath::sin_cos`.
#[inline(always)]
pub fn sin_cos(x: L) -> (L, L) {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let mut s = x + z * x * (S1 + z * r);
    let rc = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let one_hz = 1.0 - hz;
    let mut c = one_hz + (((1.0 - one_hz) - hz) + z * rc);
    // NaN fails `<=`, so it goes to libm with the large arguments, as in the scalar.
    let inside = x.abs().le(L::splat(std::f64::consts::FRAC_PI_4));
    if inside.invert().any() {
        libm_sin_cos(x, inside, &mut s, &mut c);
    }
    (s, c)
}

#[cold]
#[inline(never)]
fn libm_sin_cos(x: L, inside: M, s: &mut L, c: &mut L) {
    for i in 0..W {
        if !inside.test(i) {
            (s.0[i], c.0[i]) = x.0[i].sin_cos();
        }
    }
}

/// atan2(y, x) per lane, bit for bit `fmath::atan2`: fdlibm's three reduction ranges chosen
/// by masks (t = n/d, (2n - d)/(2d + n), (n - d)/(n + d), one division), the same kernel, then
/// the quadrant by selects.
#[inline(always)]
pub fn atan2(y: L, x: L) -> L {
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay.gt(ax);
    let n = select(swap, ax, ay);
    let d = select(swap, ay, ax);
    let r1 = n.le(0.4375 * d);
    let r2 = n.le(0.6875 * d);
    let num = select(r1, n, select(r2, 2.0 * n - d, n - d));
    let den = select(r1, d, select(r2, 2.0 * d + n, n + d));
    let hi = select(
        r1,
        L::splat(0.0),
        select(r2, L::splat(ATANHI[0]), L::splat(ATANHI[1])),
    );
    let lo = select(
        r1,
        L::splat(0.0),
        select(r2, L::splat(ATANLO[0]), L::splat(ATANLO[1])),
    );
    let t = num / den;
    let z = t * t;
    let w = z * z;
    let s1 = z * (AT[0] + w * (AT[2] + w * (AT[4] + w * (AT[6] + w * (AT[8] + w * AT[10])))));
    let s2 = w * (AT[1] + w * (AT[3] + w * (AT[5] + w * (AT[7] + w * AT[9]))));
    let r = hi - ((t * (s1 + s2) - lo) - t);
    let xneg = x.sign_negative();
    let rs = select(xneg, r, -r);
    let swapped = (PIO2_HI + rs) + PIO2_LO;
    let plain = select(xneg, (PI_HI - r) + PI_LO, r);
    let mut out = select(swap, swapped, plain).copysign(y);
    let contained = d.ge(L::splat(TINY)).and(d.lt(L::splat(HUGE)));
    if contained.invert().any() {
        libm_atan2(y, x, contained, &mut out);
    }
    out
}

#[cold]
#[inline(never)]
fn libm_atan2(y: L, x: L, contained: M, out: &mut L) {
    for i in 0..W {
        if !contained.test(i) {
            out.0[i] = y.0[i].atan2(x.0[i]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::fmath;

    #[test]
    fn lanes_are_the_scalar_bits() {
        let mut st = 0x1234_5678_u64;
        let mut u = || crate::core::vehicle::unit_f64_pub(&mut st);
        let special = [
            0.0,
            -0.0,
            1e-310,
            -1e-310,
            f64::INFINITY,
            f64::NAN,
            1e308,
            std::f64::consts::FRAC_PI_4,
        ];
        for k in 0..200_000 {
            let pick = |u: &mut dyn FnMut() -> f64, k: usize| {
                if k.is_multiple_of(17) {
                    special[(u() * special.len() as f64) as usize % special.len()]
                } else {
                    (u() - 0.5) * 10f64.powf(8.0 * u() - 4.0)
                }
            };
            let y = L::from_fn(|_| pick(&mut u, k));
            let x = L::from_fn(|_| pick(&mut u, k + 1));
            let a = atan2(y, x);
            let (s, c) = sin_cos(x);
            for i in 0..W {
                assert_eq!(
                    a.0[i].to_bits(),
                    fmath::atan2(y.0[i], x.0[i]).to_bits(),
                    "atan2({}, {})",
                    y.0[i],
                    x.0[i]
                );
                let (ws, wc) = fmath::sin_cos(x.0[i]);
                assert_eq!(s.0[i].to_bits(), ws.to_bits(), "sin {}", x.0[i]);
                assert_eq!(c.0[i].to_bits(), wc.to_bits(), "cos {}", x.0[i]);
            }
        }
    }
}
