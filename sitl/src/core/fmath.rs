//! Deterministic, libm-free atan/atan2 (fdlibm's s_atan.c kernel, < 1 ulp for atan) and
//! sin/cos on [-pi/4, pi/4] (fdlibm's k_sin.c/k_cos.c kernels): the step calls atan2 six times
//! and sin_cos three times, and glibc's versions were a fifth and a twelfth of its time. Also
//! [`clamp`]: `f64::clamp` without its `lo <= hi` assertion, for the step's hot paths.
//!
//! Derived from FreeBSD/fdlibm s_atan.c, k_sin.c and k_cos.c: "Copyright (C) 1993 by Sun Microsystems, Inc. All
//! rights reserved. Developed at SunPro, a Sun Microsystems, Inc. business. Permission to use,
//! copy, modify, and distribute this software is freely granted, provided that this notice is
//! preserved."

// Each of fdlibm's decimal strings parses to the intended double (atanhi[1] and [3] are pi/4
// and pi/2).
#![allow(
    clippy::excessive_precision,
    reason = "fdlibm's decimal strings, kept verbatim so they can be compared with the source"
)]

pub(crate) const ATANHI: [f64; 4] = [
    4.636_476_090_008_060_935_15e-01,
    std::f64::consts::FRAC_PI_4,
    9.827_937_232_473_290_540_82e-01,
    std::f64::consts::FRAC_PI_2,
];
pub(crate) const ATANLO: [f64; 4] = [
    2.269_877_745_296_168_709_24e-17,
    3.061_616_997_868_383_017_93e-17,
    1.390_331_103_123_099_845_16e-17,
    6.123_233_995_736_766_035_87e-17,
];
pub(crate) const AT: [f64; 11] = [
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

pub(crate) const PI_HI: f64 = std::f64::consts::PI;
pub(crate) const PI_LO: f64 = 1.224_646_799_147_353_207_2e-16;
pub(crate) const PIO2_HI: f64 = std::f64::consts::FRAC_PI_2;
pub(crate) const PIO2_LO: f64 = 6.123_233_995_736_766_035_9e-17;
/// 2^-1020 and 2^1020: outside, [`atan2`] leaves the arguments to libm.
pub(crate) const TINY: f64 = 8.900_295_434_028_806e-308;
pub(crate) const HUGE: f64 = 1.123_558_209_288_947_4e307;

/// atan2(y, x) with the same quadrant and signed-zero conventions as `f64::atan2`; zeros,
/// infinities, NaN and magnitudes beyond 2^+-1020 are delegated to it. Within 1 ulp of libm's
/// (tested over millions of points, `tests/core_fmath.rs`).
///
/// With n = min(|x|, |y|) and d = max(|x|, |y|), atan(n/d) in [0, pi/4] is fdlibm's reduction
/// of atan(n/d) written without forming the quotient first: atan(t) with t = n/d up to 7/16,
/// atan(1/2) + atan(t) with t = (2n - d)/(2d + n) up to 11/16, pi/4 + atan(t) with
/// t = (n - d)/(n + d) above (2n - d and n - d are exact there, Sterbenz), each with the same
/// |t| < 0.4375 kernel and one division; then pi/2 -+ . for |y| > |x| and pi - . for x < 0.
///
/// Branches, not selects: the step calls this six times on its critical path (published Euler
/// angles -> SMC -> allocation -> RK4), where predicted branches cost nothing while a
/// branch-free form (table lookups, blends) computes every path.
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let (n, d) = if swap { (ax, ay) } else { (ay, ax) };
    // Both zero, tiny (where 0.4375 d loses bits), huge (2d + n must not overflow), infinite
    // or NaN (not contained): libm.
    if !(TINY..HUGE).contains(&d) {
        return y.atan2(x);
    }
    let (t, hi, lo) = if n <= 0.4375 * d {
        (n / d, 0.0, 0.0)
    } else if n <= 0.6875 * d {
        ((2.0 * n - d) / (2.0 * d + n), ATANHI[0], ATANLO[0])
    } else {
        ((n - d) / (n + d), ATANHI[1], ATANLO[1])
    };
    let z = t * t;
    let w = z * z;
    let s1 = z * (AT[0] + w * (AT[2] + w * (AT[4] + w * (AT[6] + w * (AT[8] + w * AT[10])))));
    let s2 = w * (AT[1] + w * (AT[3] + w * (AT[5] + w * (AT[7] + w * AT[9]))));
    // fdlibm's hi - ((t (s1 + s2) - lo) - t); with hi = lo = 0 it is exactly t - t (s1 + s2).
    let r = hi - ((t * (s1 + s2) - lo) - t);
    let r = if swap {
        // pi/2 - r, or pi/2 + r = pi - (pi/2 - r) when also x < 0.
        let r = if x.is_sign_negative() { r } else { -r };
        (PIO2_HI + r) + PIO2_LO
    } else if x.is_sign_negative() {
        (PI_HI - r) + PI_LO
    } else {
        r
    };
    r.copysign(y)
}

/// `x.clamp(lo, hi)` without its `lo <= hi` assertion (a compare and a panic branch at each
/// of the step's two dozen clamps): the same comparisons in the same order, so the same result
/// for every x, NaN included (returned as is). Callers guarantee lo <= hi (validated limits).
#[inline(always)]
pub fn clamp(x: f64, lo: f64, hi: f64) -> f64 {
    let x = if x < lo { lo } else { x };
    if x > hi {
        hi
    } else {
        x
    }
}

// fdlibm k_sin.c / k_cos.c (FreeBSD revision) minimax coefficients, bit patterns in the test.
pub(crate) const S1: f64 = -1.666_666_666_666_663_243_48e-01;
pub(crate) const S2: f64 = 8.333_333_333_322_489_461_24e-03;
pub(crate) const S3: f64 = -1.984_126_982_985_794_931_34e-04;
pub(crate) const S4: f64 = 2.755_731_370_707_006_767_89e-06;
pub(crate) const S5: f64 = -2.505_076_025_340_686_341_95e-08;
pub(crate) const S6: f64 = 1.589_690_995_211_550_102_21e-10;
pub(crate) const C1: f64 = 4.166_666_666_666_660_190_37e-02;
pub(crate) const C2: f64 = -1.388_888_888_887_410_957_49e-03;
pub(crate) const C3: f64 = 2.480_158_728_947_672_941_78e-05;
pub(crate) const C4: f64 = -2.755_731_435_139_066_330_35e-07;
pub(crate) const C5: f64 = 2.087_572_321_298_174_827_90e-09;
pub(crate) const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// (sin x, cos x): fdlibm's kernels (no range reduction, < 1 ulp) for |x| <= pi/4, where the
/// tilts live (tilt_max < pi/4 by default); libm's `sin_cos` elsewhere. Deterministic either way.
/// The step evaluates the three tilts' sin/cos once per step, and libm's range reduction is
/// wasted work there.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    // NaN and infinities go to libm too (the comparison is false for NaN).
    if x.is_nan() || x.abs() > std::f64::consts::FRAC_PI_4 {
        return x.sin_cos();
    }
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let s = x + z * x * (S1 + z * r);
    let rc = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let one_hz = 1.0 - hz;
    let c = one_hz + (((1.0 - one_hz) - hz) + z * rc);
    (s, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 4.0 * f64::EPSILON * b.abs().max(f64::MIN_POSITIVE)
    }

    #[test]
    fn kernel_coefficients_are_fdlibm_bits() {
        let want: [(f64, u64); 12] = [
            (S1, 0xBFC5_5555_5555_5549),
            (S2, 0x3F81_1111_1110_F8A6),
            (S3, 0xBF2A_01A0_19C1_61D5),
            (S4, 0x3EC7_1DE3_57B1_FE7D),
            (S5, 0xBE5A_E5E6_8A2B_9CEB),
            (S6, 0x3DE5_D93A_5ACF_D57C),
            (C1, 0x3FA5_5555_5555_554C),
            (C2, 0xBF56_C16C_16C1_5177),
            (C3, 0x3EFA_01A0_19CB_1590),
            (C4, 0xBE92_7E4F_809C_52AD),
            (C5, 0x3E21_EE9E_BDB4_B1C4),
            (C6, 0xBDA8_FAE9_BE88_38D4),
        ];
        for (i, (c, bits)) in want.iter().enumerate() {
            assert_eq!(c.to_bits(), *bits, "coefficient {i}");
        }
    }

    #[test]
    fn sin_cos_matches_libm() {
        let mut s: u64 = 777;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let pio4 = std::f64::consts::FRAC_PI_4;
        let mut xs: Vec<f64> = (0..200_000).map(|_| (2.0 * next() - 1.0) * pio4).collect();
        xs.extend([
            0.0, -0.0, 1e-300, -1e-12, pio4, -pio4, 0.6, -0.6, 0.0484, 2.0, -7.5, 1e6,
        ]);
        for x in xs {
            let (a, b) = sin_cos(x);
            let (sa, cb) = x.sin_cos();
            // 1 ulp of the result (sin x may be subnormal-small; compare to x's scale there).
            assert!(
                (a - sa).abs() <= f64::EPSILON * sa.abs().max(f64::MIN_POSITIVE),
                "sin({x}) {a} vs {sa}"
            );
            assert!(
                (b - cb).abs() <= f64::EPSILON * cb.abs(),
                "cos({x}) {b} vs {cb}"
            );
        }
        assert!(sin_cos(f64::NAN).0.is_nan() && sin_cos(f64::INFINITY).1.is_nan());
    }

    #[test]
    fn atan2_matches_libm() {
        let mut s: u64 = 12345;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..200_000 {
            let e = (next() * 40.0 - 20.0).exp2();
            let y = (next() - 0.5) * e;
            let x = (next() - 0.5) * (next() * 40.0 - 20.0).exp2();
            assert!(
                close(atan2(y, x), y.atan2(x)),
                "atan2({y}, {x}) = {} vs {}",
                atan2(y, x),
                y.atan2(x)
            );
            assert!(close(atan(y), y.atan()), "atan({y})");
        }
        for (y, x) in [
            (0.0, 1.0),
            (-0.0, 1.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (1.0, 0.0),
            (-1.0, 0.0),
            (1e300, 1e-300),
            (1.0, 1.0),
            (-1.0, -1.0),
        ] {
            let (a, b) = (atan2(y, x), f64::atan2(y, x));
            assert!(
                close(a, b) && a.is_sign_negative() == b.is_sign_negative(),
                "({y}, {x}): {a} vs {b}"
            );
        }
        assert!(atan2(f64::NAN, 1.0).is_nan());
        // Table I hover tilt.
        let t = 0.1729e-6 / (0.1081e-4 * 0.330);
        assert!(close(atan2(t, 1.0), t.atan()));
    }
}
