//! The core's libm-free atan2 against `f64::atan2` (glibc, correctly rounded in practice): an
//! ulp bound over millions of points in every octant and at every magnitude, the octant and
//! reduction boundaries, signed zeros, infinities and NaN; and `fmath::clamp` bit for bit equal
//! to `f64::clamp` wherever the latter does not panic.

use sitl::core::fmath::atan2;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// Distance in units in the last place between two finite doubles of the same sign.
fn ulps(a: f64, b: f64) -> u64 {
    assert_eq!(
        a.is_sign_negative(),
        b.is_sign_negative(),
        "sign: {a} vs {b}"
    );
    a.to_bits().abs_diff(b.to_bits())
}

struct Lcg(u64);
impl Lcg {
    fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The bound the tests assert; the measured maximum is printed (`--nocapture`).
const MAX_ULPS: u64 = 1;

fn check(y: f64, x: f64, worst: &mut (u64, f64, f64)) {
    let (a, b) = (atan2(y, x), y.atan2(x));
    let u = ulps(a, b);
    if u > worst.0 {
        *worst = (u, y, x);
    }
    assert!(
        u <= MAX_ULPS,
        "atan2({y:e}, {x:e}) = {a:e}, libm {b:e}: {u} ulp"
    );
}

#[test]
fn ulp_bound_over_all_octants_and_scales() {
    let mut g = Lcg(2026);
    let mut worst = (0, 0.0, 0.0);
    // Uniform on the unit circle (every octant, both reduction branches)...
    for _ in 0..2_000_000 {
        let th = (2.0 * g.unit() - 1.0) * PI;
        let (s, c) = th.sin_cos();
        let r = (g.unit() * 60.0 - 30.0).exp2();
        check(r * s, r * c, &mut worst);
    }
    // ...random magnitudes of both arguments over 2^-500..2^500 (tiny and huge ratios)...
    for _ in 0..1_000_000 {
        let y = (g.unit() - 0.5) * (g.unit() * 1000.0 - 500.0).exp2();
        let x = (g.unit() - 0.5) * (g.unit() * 1000.0 - 500.0).exp2();
        check(y, x, &mut worst);
    }
    // ...and the ranges the step uses: tilts |alpha| <= 0.6 from (Omega_i, Omega_{i+3}) ~ 1e5,
    // small Euler angles from quaternion components.
    for _ in 0..1_000_000 {
        let b = 1e5 + 4e5 * g.unit();
        check((2.0 * g.unit() - 1.0) * 0.7 * b, b, &mut worst);
        check(
            (2.0 * g.unit() - 1.0) * 1e-3,
            1.0 - 1e-6 * g.unit(),
            &mut worst,
        );
    }
    println!("max {} ulp at atan2({:e}, {:e})", worst.0, worst.1, worst.2);
}

#[test]
fn reduction_and_octant_boundaries() {
    let mut worst = (0, 0.0, 0.0);
    let tan_pi_8 = 2f64.sqrt() - 1.0;
    // Ratios within 64 ulp of 1 and of tan(pi/8) (the two reductions), both ways round (the
    // |y| > |x| swap), in all four quadrants, at tiny, unit and huge magnitudes.
    for base in [1.0, tan_pi_8] {
        for k in -64i64..=64 {
            let r = f64::from_bits(base.to_bits().wrapping_add_signed(k));
            for scale in [1e-300, 1.0, 1e300] {
                for (sy, sx) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                    check(sy * r * scale, sx * scale, &mut worst);
                    check(sy * scale, sx * r * scale, &mut worst);
                }
            }
        }
    }
    // Subnormal pairs: ratios of small integers times the least subnormal.
    for i in 0..40u64 {
        for j in 0..40u64 {
            let (y, x) = (f64::from_bits(i), f64::from_bits(j));
            for (sy, sx) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                check(sy * y, sx * x, &mut worst);
            }
        }
    }
    // Exact axes and diagonals.
    assert_eq!(atan2(1.0, 1.0), FRAC_PI_4);
    assert_eq!(atan2(-1.0, -1.0), -3.0 * FRAC_PI_4);
    assert_eq!(atan2(1.0, 0.0), FRAC_PI_2);
    assert_eq!(atan2(-1.0, 0.0), -FRAC_PI_2);
    assert_eq!(atan2(1.0, -0.0), FRAC_PI_2);
    assert_eq!(atan2(0.0, -1.0), PI);
    assert_eq!(atan2(-0.0, -1.0), -PI);
    println!("max {} ulp at atan2({:e}, {:e})", worst.0, worst.1, worst.2);
}

#[test]
fn signed_zeros_infinities_nan_match_libm() {
    let inf = f64::INFINITY;
    let vals = [
        0.0,
        -0.0,
        1.0,
        -1.0,
        5e-324,
        -5e-324,
        1e308,
        -1.7e308,
        f64::MAX,
        -f64::MAX,
        inf,
        -inf,
    ];
    for &y in &vals {
        for &x in &vals {
            let (a, b) = (atan2(y, x), y.atan2(x));
            assert_eq!(
                a.is_sign_negative(),
                b.is_sign_negative(),
                "sign of atan2({y:e}, {x:e}): {a} vs {b}"
            );
            assert!(
                ulps(a, b) <= MAX_ULPS,
                "atan2({y:e}, {x:e}) = {a:e}, libm {b:e}"
            );
        }
        assert!(atan2(y, f64::NAN).is_nan() && atan2(f64::NAN, y).is_nan());
    }
    assert!(atan2(f64::NAN, f64::NAN).is_nan());
    // Signed zeros exactly: +-0 on the positive x axis, +-pi on the negative one.
    assert_eq!(atan2(0.0, 1.0).to_bits(), 0.0f64.to_bits());
    assert_eq!(atan2(-0.0, 1.0).to_bits(), (-0.0f64).to_bits());
    assert_eq!(atan2(0.0, 0.0).to_bits(), 0.0f64.to_bits());
    assert_eq!(atan2(-0.0, 0.0).to_bits(), (-0.0f64).to_bits());
    assert_eq!(atan2(0.0, -0.0), PI);
    assert_eq!(atan2(-0.0, -0.0), -PI);
}

#[test]
fn clamp_is_f64_clamp_bit_for_bit() {
    use sitl::core::fmath::clamp;
    let xs = [
        f64::NAN,
        -f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        0.0,
        -0.0,
        1.0,
        -1.0,
        0.5,
        -0.5,
        2.0,
        -2.0,
        f64::MIN_POSITIVE,
        -f64::MIN_POSITIVE,
        5e-324,
        f64::MAX,
        f64::MIN,
        1.0 + f64::EPSILON,
        -1.0 - f64::EPSILON,
    ];
    let bounds = [
        (-1.0, 1.0),
        (0.0, 0.0),
        (-0.0, 0.0),
        (0.0, 1.0),
        (-1.0, -0.0),
        (0.5, 0.5),
        (f64::NEG_INFINITY, f64::INFINITY),
    ];
    for &(lo, hi) in &bounds {
        for &x in &xs {
            assert_eq!(
                clamp(x, lo, hi).to_bits(),
                x.clamp(lo, hi).to_bits(),
                "clamp({x:e}, {lo:e}, {hi:e})"
            );
        }
    }
}
