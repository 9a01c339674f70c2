//! Lanes of f64 ([`L`]) and lane masks ([`M`]), `W` of them (4 in the 256-bit build of the
//! kernel, 8 in the 512-bit one; the types are the width module's): plain IEEE operations
//! applied lane by lane, written as straight-line code over `[f64; W]` so that LLVM turns each
//! into one vector instruction inside a SIMD entry (256-bit AVX2 or 512-bit AVX-512) and into
//! scalar (or SSE2) code elsewhere. No operation here is fused or reassociated (Rust never
//! contracts `a * b + c` into an FMA), so every path gives the same bits, and the same bits as
//! the scalar core's expressions written in the same order.

use super::{L, M, W};
use std::ops::{Add, Div, Mul, Neg, Sub};

const SIGN: u64 = 1 << 63;

/// `for $i in 0..3 $body` (or `0..6`) written out as three (six) copies of the body: the
/// per-axis and per-rotor loops of the kernel are straight-line code across lanes, and left as
/// loops LLVM's loop vectoriser (with AVX-512's masked gathers) vectorises them across the
/// axes, transposing the lanes through memory.
macro_rules! unroll {
    ($i:ident in 0..3 $b:block) => {{
        {
            let $i: usize = 0;
            $b
        }
        {
            let $i: usize = 1;
            $b
        }
        {
            let $i: usize = 2;
            $b
        }
    }};
    ($i:ident in 0..6 $b:block) => {{
        unroll!($i in 0..3 $b);
        {
            let $i: usize = 3;
            $b
        }
        {
            let $i: usize = 4;
            $b
        }
        {
            let $i: usize = 5;
            $b
        }
    }};
}
pub(crate) use unroll;

/// `[f(0), .., f(W - 1)]` as a loop of constant trip count, which LLVM unrolls and turns into
/// vector code (`std::array::from_fn` left a call in the kernel).
#[inline(always)]
fn lanes<T: Copy + Default>(mut f: impl FnMut(usize) -> T) -> [T; W] {
    let mut r = [T::default(); W];
    for (i, x) in r.iter_mut().enumerate() {
        *x = f(i);
    }
    r
}

#[inline(always)]
fn mask(b: bool) -> u64 {
    (b as u64).wrapping_neg()
}

impl L {
    /// All lanes `x`.
    #[inline(always)]
    pub fn splat(x: f64) -> L {
        L([x; W])
    }

    /// Lane i from `f(i)`.
    #[inline(always)]
    pub fn from_fn(f: impl FnMut(usize) -> f64) -> L {
        L(lanes(f))
    }

    /// Correctly rounded square root per lane.
    #[inline(always)]
    pub fn sqrt(self) -> L {
        let a = self.0;
        L(lanes(|i| a[i].sqrt()))
    }

    /// |x| per lane (sign bit cleared, as `f64::abs`).
    #[inline(always)]
    pub fn abs(self) -> L {
        self.bits_map(|b| b & !SIGN)
    }

    /// `self` with the sign of `s` (as `f64::copysign`).
    #[inline(always)]
    pub fn copysign(self, s: L) -> L {
        let (a, b) = (self.0, s.0);
        L(lanes(|i| {
            f64::from_bits((a[i].to_bits() & !SIGN) | (b[i].to_bits() & SIGN))
        }))
    }

    /// Sign bit set (as `f64::is_sign_negative`).
    #[inline(always)]
    pub fn sign_negative(self) -> M {
        let a = self.0;
        M(lanes(|i| ((a[i].to_bits() as i64) >> 63) as u64))
    }

    #[inline(always)]
    fn bits_map(self, f: impl Fn(u64) -> u64) -> L {
        let a = self.0;
        L(lanes(|i| f64::from_bits(f(a[i].to_bits()))))
    }

    #[inline(always)]
    fn cmp(self, o: L, f: impl Fn(f64, f64) -> bool) -> M {
        let (a, b) = (self.0, o.0);
        M(lanes(|i| mask(f(a[i], b[i]))))
    }

    /// `self < o` per lane (false with NaN).
    #[inline(always)]
    pub fn lt(self, o: L) -> M {
        self.cmp(o, |a, b| a < b)
    }
    /// `self <= o` per lane.
    #[inline(always)]
    pub fn le(self, o: L) -> M {
        self.cmp(o, |a, b| a <= b)
    }
    /// `self > o` per lane.
    #[inline(always)]
    pub fn gt(self, o: L) -> M {
        self.cmp(o, |a, b| a > b)
    }
    /// `self >= o` per lane.
    #[inline(always)]
    pub fn ge(self, o: L) -> M {
        self.cmp(o, |a, b| a >= b)
    }
    /// `self == o` per lane.
    #[inline(always)]
    pub fn eq(self, o: L) -> M {
        self.cmp(o, |a, b| a == b)
    }
    /// `self != o` per lane (true with NaN).
    #[inline(always)]
    pub fn ne(self, o: L) -> M {
        self.cmp(o, |a, b| a != b)
    }

    /// `fmath::clamp(self, lo, hi)` per lane: the same two comparisons in the same order.
    #[inline(always)]
    pub fn clamp(self, lo: L, hi: L) -> L {
        let x = select(self.lt(lo), lo, self);
        select(x.gt(hi), hi, x)
    }
}

/// `if m { a } else { b }` per lane.
#[inline(always)]
pub fn select(m: M, a: L, b: L) -> L {
    let (m, a, b) = (m.0, a.0, b.0);
    L(lanes(|i| {
        f64::from_bits((m[i] & a[i].to_bits()) | (!m[i] & b[i].to_bits()))
    }))
}

impl M {
    /// All lanes `b`.
    #[inline(always)]
    pub fn splat(b: bool) -> M {
        M([mask(b); W])
    }
    /// Lane i from `f(i)`.
    #[inline(always)]
    pub fn from_fn(mut f: impl FnMut(usize) -> bool) -> M {
        M(lanes(|i| mask(f(i))))
    }
    /// Lane i set.
    #[inline(always)]
    pub fn test(self, i: usize) -> bool {
        self.0[i] != 0
    }
    /// Some lane set.
    #[inline(always)]
    pub fn any(self) -> bool {
        self.0.iter().fold(0, |a, b| a | b) != 0
    }
    /// Lane-wise and.
    #[inline(always)]
    pub fn and(self, o: M) -> M {
        M(lanes(|i| self.0[i] & o.0[i]))
    }
    /// Lane-wise or.
    #[inline(always)]
    pub fn or(self, o: M) -> M {
        M(lanes(|i| self.0[i] | o.0[i]))
    }
    /// Lane-wise not.
    #[inline(always)]
    pub fn invert(self) -> M {
        M(lanes(|i| !self.0[i]))
    }
}

macro_rules! lane_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl $tr for L {
            type Output = L;
            #[inline(always)]
            fn $f(self, o: L) -> L {
                let (a, b) = (self.0, o.0);
                L(lanes(|i| a[i] $op b[i]))
            }
        }
        impl $tr<f64> for L {
            type Output = L;
            #[inline(always)]
            fn $f(self, o: f64) -> L {
                self $op L::splat(o)
            }
        }
        impl $tr<L> for f64 {
            type Output = L;
            #[inline(always)]
            fn $f(self, o: L) -> L {
                L::splat(self) $op o
            }
        }
    };
}
lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);
lane_op!(Div, div, /);

impl Neg for L {
    type Output = L;
    #[inline(always)]
    fn neg(self) -> L {
        self.bits_map(|b| b ^ SIGN)
    }
}

/// A 3-vector of lanes.
pub type V3 = [L; 3];

#[cfg(test)]
mod tests {
    use super::*;

    /// A lane vector repeating `v` (four values) over the width.
    fn rep(v: [f64; 4]) -> L {
        L::from_fn(|i| v[i % 4])
    }

    #[test]
    fn select_clamp_copysign_match_scalar() {
        let x = rep([-2.0, 0.5, f64::NAN, 3.0]);
        let c = x.clamp(L::splat(-1.0), L::splat(1.0));
        for i in 0..W {
            let want = crate::core::fmath::clamp(x.0[i], -1.0, 1.0);
            assert_eq!(c.0[i].to_bits(), want.to_bits());
        }
        let s = rep([1.0, -0.0, 2.0, -3.0]).copysign(rep([-1.0, 1.0, -0.0, 0.0]));
        assert_eq!(s, rep([-1.0, 0.0, -2.0, 3.0]));
        assert_eq!((-L([0.0; W])).0[0].to_bits(), (-0.0f64).to_bits());
        let m = rep([1.0, -0.0, 0.0, -2.0]).sign_negative();
        for i in 0..W {
            assert_eq!(m.0[i], [0, u64::MAX][i % 2]);
        }
    }
}
