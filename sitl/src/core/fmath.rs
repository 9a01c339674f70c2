//! Deterministic, libm-free atan/atan2 (fdlibm's s_atan.c kernel, < 1 ulp for atan): the step
//! calls atan2 five times, and glibc's correctly-rounded version was a fifth of its time.
//!
//! Derived from FreeBSD/fdlibm s_atan.c: "Copyright (C) 1993 by Sun Microsystems, Inc. All
//! rights reserved. Developed at SunPro, a Sun Microsystems, Inc. business. Permission to use,
//! copy, modify, and distribute this software is freely granted, provided that this notice is
//! preserved."

// fdlibm's decimal strings, kept verbatim so they can be compared with the source; each parses
// to the intended double (atanhi[1] and [3] are pi/4 and pi/2).
#![allow(clippy::excessive_precision)]

const ATANHI: [f64; 4] =
    [4.636_476_090_008_060_935_15e-01, std::f64::consts::FRAC_PI_4, 9.827_937_232_473_290_540_82e-01, std::f64::consts::FRAC_PI_2];
const ATANLO: [f64; 4] = [2.269_877_745_296_168_709_24e-17, 3.061_616_997_868_383_017_93e-17, 1.390_331_103_123_099_845_16e-17, 6.123_233_995_736_766_035_87e-17];
const AT: [f64; 11] = [
    3.333_333_333_333_293_180_27e-01,
    -1.999_999_999_987_648_324_76e-01,
    1.428_571_427_250_346_637_11e-01,
    -1.111_111_040_546_235_578_80e-01,
    9.090_887_133_436_506_561_96e-02,
    -7.691_876_205_044_829_994_95e-02,
    6.661_073_137_387_531_206_69e-02,
    -5.833_570_133_790_573_486_45e-02,
    4.976_877_994_615_932_360_17e-02,
    -3.653_157_274_421_691_552_70e-02,
    1.628_582_011_536_578_236_23e-02,
];

/// atan(x) for finite x.
#[inline]
pub fn atan(x: f64) -> f64 {
    let ax = x.abs();
    if ax.is_nan() {
        return x;
    }
    if ax >= 7.378_697_629_483_820_6e19 {
        // 2^66: atan = +-pi/2 to the last bit.
        return (ATANHI[3] + ATANLO[3]).copysign(x);
    }
    let (id, t) = if ax < 0.4375 {
        if ax < 7.450_580_596_923_828e-9 {
            return x; // |x| < 2^-27
        }
        (usize::MAX, x)
    } else if ax < 1.1875 {
        if ax < 0.6875 {
            (0, (2.0 * ax - 1.0) / (2.0 + ax))
        } else {
            (1, (ax - 1.0) / (ax + 1.0))
        }
    } else if ax < 2.4375 {
        (2, (ax - 1.5) / (1.0 + 1.5 * ax))
    } else {
        (3, -1.0 / ax)
    };
    let z = t * t;
    let w = z * z;
    let s1 = z * (AT[0] + w * (AT[2] + w * (AT[4] + w * (AT[6] + w * (AT[8] + w * AT[10])))));
    let s2 = w * (AT[1] + w * (AT[3] + w * (AT[5] + w * (AT[7] + w * AT[9]))));
    if id == usize::MAX {
        return t - t * (s1 + s2);
    }
    let r = ATANHI[id] - ((t * (s1 + s2) - ATANLO[id]) - t);
    r.copysign(x)
}

const PI_HI: f64 = std::f64::consts::PI;
const PI_LO: f64 = 1.224_646_799_147_353_207_2e-16;
const PIO2_HI: f64 = std::f64::consts::FRAC_PI_2;
const PIO2_LO: f64 = 6.123_233_995_736_766_035_9e-17;

/// atan2(y, x) with the same quadrant and signed-zero conventions as `f64::atan2`; zeros,
/// infinities and NaN are delegated to it. A few ulp from the correctly rounded value.
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    if !(x.is_finite() && y.is_finite()) || x == 0.0 || y == 0.0 {
        return y.atan2(x);
    }
    let (ax, ay) = (x.abs(), y.abs());
    let r = if ay <= ax { atan(ay / ax) } else { (PIO2_HI - atan(ax / ay)) + PIO2_LO };
    let r = if x < 0.0 { (PI_HI - r) + PI_LO } else { r };
    r.copysign(y)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 4.0 * f64::EPSILON * b.abs().max(f64::MIN_POSITIVE)
    }

    #[test]
    fn atan2_matches_libm() {
        let mut s: u64 = 12345;
        let mut next = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..200_000 {
            let e = (next() * 40.0 - 20.0).exp2();
            let y = (next() - 0.5) * e;
            let x = (next() - 0.5) * (next() * 40.0 - 20.0).exp2();
            assert!(close(atan2(y, x), y.atan2(x)), "atan2({y}, {x}) = {} vs {}", atan2(y, x), y.atan2(x));
            assert!(close(atan(y), y.atan()), "atan({y})");
        }
        for (y, x) in [(0.0, 1.0), (-0.0, 1.0), (0.0, -1.0), (-0.0, -1.0), (1.0, 0.0), (-1.0, 0.0), (1e300, 1e-300), (1.0, 1.0), (-1.0, -1.0)] {
            let (a, b) = (atan2(y, x), f64::atan2(y, x));
            assert!(close(a, b) && a.is_sign_negative() == b.is_sign_negative(), "({y}, {x}): {a} vs {b}");
        }
        assert!(atan2(f64::NAN, 1.0).is_nan());
        // Table I hover tilt.
        let t = 0.1729e-6 / (0.1081e-4 * 0.330);
        assert!(close(atan2(t, 1.0), t.atan()));
    }
}
