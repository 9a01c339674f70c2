//! The effectiveness matrix M of (4), its inverse, and the saturating allocation
//! U -> (omega_i, alpha_i) with a report of what was achieved and what saturated.

#![allow(
    clippy::needless_range_loop,
    reason = "index loops over parallel per-axis / per-rotor arrays read like the paper's subscripts"
)]

use super::fmath;
use super::model::{omega_from_wrench, wrench_structured, Geometry};
use super::params::VehicleParams;

/// 6x6 matrix, row-major.
pub type Mat6 = [[f64; 6]; 6];

const S3_2: f64 = 0.866_025_403_784_438_6; // sqrt(3)/2

/// M of (4): U = [F^b; T^b] = M Omega with Omega = [w_i^2 sin a_i (i=1..3); w_i^2 cos a_i].
///
/// M = [k_t Psi_t ; k_t Psi_d + k_d Psi_t], Psi_t and Psi_d of (3), for rotors at
/// (l0/2, sqrt3 l0/2), (l0/2, -sqrt3 l0/2), (-l0, 0) (NI_THEORY §5.4). The drag torque block
/// k_d Psi_t is the erratum-corrected body-frame reading, erratum (NI_THEORY §5.4).
pub fn effectiveness(k_t: f64, k_d: f64, l0: f64) -> Mat6 {
    let l1 = S3_2 * l0;
    let l2 = 0.5 * l0;
    [
        [-S3_2 * k_t, S3_2 * k_t, 0.0, 0.0, 0.0, 0.0],
        [0.5 * k_t, 0.5 * k_t, -k_t, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, -k_t, -k_t, -k_t],
        [-S3_2 * k_d, S3_2 * k_d, 0.0, -k_t * l1, k_t * l1, 0.0],
        [0.5 * k_d, 0.5 * k_d, -k_d, k_t * l2, k_t * l2, -k_t * l0],
        [k_t * l0, k_t * l0, k_t * l0, -k_d, -k_d, -k_d],
    ]
}

/// Inverse by Gauss-Jordan elimination with partial pivoting; None if singular.
pub fn invert6(m: &Mat6) -> Option<Mat6> {
    let mut a = *m;
    let mut inv = [[0.0; 6]; 6];
    for (i, row) in inv.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    // Scale-aware singularity threshold: M's entries are ~1e-5.
    let scale = m.iter().flatten().fold(0.0f64, |s, x| s.max(x.abs()));
    if !(scale.is_finite() && scale > 0.0) {
        return None;
    }
    for col in 0..6 {
        let piv = (col..6).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col].abs() <= scale * 1e-14 {
            return None;
        }
        a.swap(col, piv);
        inv.swap(col, piv);
        let d = 1.0 / a[col][col];
        for j in 0..6 {
            a[col][j] *= d;
            inv[col][j] *= d;
        }
        for r in 0..6 {
            if r != col {
                let f = a[r][col];
                if f != 0.0 {
                    for j in 0..6 {
                        a[r][j] -= f * a[col][j];
                        inv[r][j] -= f * inv[col][j];
                    }
                }
            }
        }
    }
    Some(inv)
}

/// Determinant by LU with partial pivoting.
pub fn det6(m: &Mat6) -> f64 {
    let mut a = *m;
    let mut det = 1.0;
    for col in 0..6 {
        let piv = (col..6)
            .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
            .unwrap_or(col);
        if a[piv][col] == 0.0 {
            return 0.0;
        }
        if piv != col {
            a.swap(col, piv);
            det = -det;
        }
        det *= a[col][col];
        for r in col + 1..6 {
            let f = a[r][col] / a[col][col];
            for j in col..6 {
                a[r][j] -= f * a[col][j];
            }
        }
    }
    det
}

/// 6x6 matrix product a b.
pub fn mat6_mul(a: &Mat6, b: &Mat6) -> Mat6 {
    let mut r = [[0.0; 6]; 6];
    for i in 0..6 {
        for j in 0..6 {
            r[i][j] = (0..6).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}

/// Result of one allocation: what was asked, what the clamped commands give, what saturated.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Allocation {
    /// Commanded motor speeds (rad/s) after limits.
    pub omega_cmd: [f64; 3],
    /// Commanded tilts (rad) after limits.
    pub alpha_cmd: [f64; 3],
    /// U asked by the controller, [f_x, f_y, f_z, tau_x, tau_y, tau_z] body FRD (N, N m).
    pub u_demanded: [f64; 6],
    /// U = M Omega(omega_cmd, alpha_cmd) that the commands produce in steady state.
    pub u_achieved: [f64; 6],
    /// Which actuator limit the unscaled demand violated: [omega1..3, alpha1..3].
    pub saturated: [bool; 6],
    /// Fraction of the demand that was kept: 1 when nothing saturates; otherwise the factor on
    /// the horizontal body force (f_x, f_y) that makes it feasible, the torques and f_z being
    /// kept in full (attitude first, so the vehicle stays upright). If even f_x = f_y = 0 is
    /// infeasible, the torques are scaled as well and this is 0.
    pub achieved_fraction: f64,
}

impl Allocation {
    /// Some actuator was clamped.
    pub fn any_saturated(&self) -> bool {
        self.saturated.iter().any(|&s| s)
    }
}

/// The rotor geometry and actuator limits, precomputed whenever the parameters change.
///
/// M Omega and M^-1 U are evaluated in closed form from the geometry (see
/// `model::omega_from_wrench`), which is exact, cheaper than a dense 6x6 product and keeps the
/// per-vehicle memory the step touches small; [`Mixer::m`] and [`Mixer::m_inv`] give the
/// matrices themselves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mixer {
    geometry: Geometry,
    lim: Limits,
}

/// The actuator limits of the allocation. A vehicle keeps these beside its plant constants,
/// whose geometry is the same, rather than a whole [`Mixer`] (80 bytes less per vehicle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Limits {
    pub(crate) omega_min: f64,
    pub(crate) omega_max: f64,
    /// omega_max^4: the bound on hypot(Omega_i, Omega_{i+3}) = omega_i^2, squared.
    pub(crate) omega_max4: f64,
    pub(crate) tilt_max: f64,
    pub(crate) tan_tilt_max: f64,
}

impl Mixer {
    /// None only if M is singular, which `VehicleParams::validate` rules out (Remark 1).
    pub fn new(p: &VehicleParams) -> Option<Mixer> {
        if !(p.k_t.is_finite()
            && p.k_t > 0.0
            && p.l0.is_finite()
            && p.l0 > 0.0
            && p.k_d.is_finite())
        {
            return None;
        }
        Some(Mixer {
            geometry: Geometry::new(p.k_t, p.k_d, p.l0),
            lim: Limits {
                omega_min: p.omega_min,
                omega_max: p.omega_max,
                omega_max4: p.omega_max.powi(4),
                tilt_max: p.tilt_max,
                tan_tilt_max: p.tilt_max.tan(),
            },
        })
    }

    pub(crate) fn limits(&self) -> Limits {
        self.lim
    }

    /// See [`allocate`].
    pub fn allocate(&self, u: &[f64; 6]) -> Allocation {
        allocate(self, u)
    }

    /// M of (4) for these parameters.
    pub fn m(&self) -> Mat6 {
        effectiveness(self.geometry.k_t, self.geometry.k_d, self.geometry.l0)
    }

    /// M^-1 by elimination (the allocation itself uses the closed form).
    pub fn m_inv(&self) -> Option<Mat6> {
        invert6(&self.m())
    }

    /// Omega = M^-1 U (closed form).
    pub fn omega_of(&self, u: &[f64; 6]) -> [f64; 6] {
        omega_from_wrench(&self.geometry, u)
    }

    /// U = M Omega (structured product).
    pub fn wrench_of(&self, omega: &[f64; 6]) -> [f64; 6] {
        wrench_structured(&self.geometry, omega)
    }
}

/// Largest s in [0, 1] keeping Omega0 + s dOmega within the tilt cone and the speed ball,
/// given that s = 0 is feasible. Tilt: |Omega_i| <= tan(tilt_max) Omega_{i+3} (linear in s);
/// speed: |(Omega_i, Omega_{i+3})|^2 <= omega_max^4 (quadratic in s). Exact, no iteration.
fn max_feasible_scale(mx: &Limits, o0: &[f64; 6], d: &[f64; 6]) -> f64 {
    let mut s_max: f64 = 1.0;
    let t = mx.tan_tilt_max;
    for i in 0..3 {
        let (a, b) = (o0[i], o0[i + 3]);
        let (da, db) = (d[i], d[i + 3]);
        // g(s) = +-(a + s da) - t (b + s db) <= 0, g(0) <= 0.
        for sign in [1.0, -1.0] {
            let g0 = sign * a - t * b;
            let g1 = sign * da - t * db;
            if g1 > 0.0 {
                s_max = s_max.min((-g0 / g1).max(0.0));
            }
        }
        // |A + s D|^2 <= R^2.
        let dd = da * da + db * db;
        if dd > 0.0 {
            let ad = a * da + b * db;
            let c = a * a + b * b - mx.omega_max4;
            let disc = (ad * ad - dd * c).max(0.0);
            let root = (-ad + disc.sqrt()) / dd;
            s_max = s_max.min(root.max(0.0));
        }
    }
    s_max
}

fn feasible(mx: &Limits, o: &[f64; 6]) -> bool {
    (0..3).all(|i| {
        let (a, b) = (o[i], o[i + 3]);
        a.abs() <= mx.tan_tilt_max * b && a * a + b * b <= mx.omega_max4
    })
}

/// Allocation: Omega = M^-1 U, omega_i^2 = hypot(Omega_i, Omega_{i+3}),
/// alpha_i = atan2(Omega_i, Omega_{i+3}) (NI_THEORY §5.4), then limits.
///
/// When the demand violates a tilt or speed-max limit, the horizontal body force is scaled by
/// the largest feasible factor (exact, see `max_feasible_scale`) so the torques and the vertical
/// force survive; the result is clamped to the limits in any case and `saturated` names the
/// actuators whose unscaled demand was out of range. Non-finite input gives zero commands.
pub fn allocate(mx: &Mixer, u: &[f64; 6]) -> Allocation {
    let mut out = Allocation::default();
    allocate_into(mx, u, &mut out);
    out
}

/// [`allocate`] writing into `out` (every field), so the vehicle's step fills its own
/// allocation in place instead of copying a 160-byte result.
#[inline]
pub fn allocate_into(mx: &Mixer, u: &[f64; 6], out: &mut Allocation) {
    allocate_parts(&mx.geometry, &mx.lim, u, out);
}

/// [`allocate_into`] from the geometry and the limits separately (the vehicle's step).
#[inline]
pub(crate) fn allocate_parts(g: &Geometry, mx: &Limits, u: &[f64; 6], out: &mut Allocation) {
    out.u_demanded = *u;
    out.achieved_fraction = 1.0;
    if !u.iter().all(|x| x.is_finite()) {
        out.achieved_fraction = 0.0;
        out.saturated = [true; 6];
        out.omega_cmd = [0.0; 3];
        out.alpha_cmd = [0.0; 3];
        out.u_achieved = [0.0; 6];
        return;
    }
    let full = omega_from_wrench(g, u);
    let omega_min2 = mx.omega_min * mx.omega_min;
    for i in 0..3 {
        let (a, b) = (full[i], full[i + 3]);
        let w2sq = a * a + b * b; // omega_i^4
                                  // b < 0 asks the rotor to push downwards, which a propeller cannot do.
        out.saturated[i] = w2sq > mx.omega_max4 || w2sq < omega_min2 * omega_min2 || b < 0.0;
        out.saturated[i + 3] = a.abs() > mx.tan_tilt_max * b;
    }
    let mut omega_vec = full;
    if out.saturated.iter().any(|&s| s) && !feasible(mx, &full) {
        // Omega is linear in U: Omega(s) = Omega(U with f_x, f_y scaled by s).
        let u0 = [0.0, 0.0, u[2], u[3], u[4], u[5]];
        let o0 = omega_from_wrench(g, &u0);
        if feasible(mx, &o0) {
            let d: [f64; 6] = std::array::from_fn(|i| full[i] - o0[i]);
            let s = max_feasible_scale(mx, &o0, &d);
            out.achieved_fraction = s;
            omega_vec = std::array::from_fn(|i| o0[i] + s * d[i]);
        } else {
            // Torques and f_z alone are out of range: keep f_z (with f_x = f_y = 0), scale torques.
            let o00 = omega_from_wrench(g, &[0.0, 0.0, u[2], 0.0, 0.0, 0.0]);
            out.achieved_fraction = 0.0;
            if feasible(mx, &o00) {
                let d: [f64; 6] = std::array::from_fn(|i| o0[i] - o00[i]);
                let s = max_feasible_scale(mx, &o00, &d);
                omega_vec = std::array::from_fn(|i| o00[i] + s * d[i]);
            } else {
                omega_vec = o00; // clamped below
            }
        }
    }
    let mut big = [0.0; 6];
    let mut clamped = false;
    for i in 0..3 {
        let (a, b) = (omega_vec[i], omega_vec[i + 3]);
        // |Omega| ~ 1e5..1e6 here, so a plain sqrt of the squares cannot overflow (cheaper than hypot).
        let r = (a * a + b * b).sqrt();
        let al_raw = fmath::atan2(a, b);
        let (w, al) = if b > 0.0 {
            (
                fmath::clamp(r.sqrt(), mx.omega_min, mx.omega_max),
                fmath::clamp(al_raw, -mx.tilt_max, mx.tilt_max),
            )
        } else {
            // Downward thrust (b <= 0) is beyond any tilt within +-pi/2: the closest the rotor
            // gets is no thrust. Clamping atan2 instead would spin it up and lift.
            (mx.omega_min, 0.0)
        };
        out.omega_cmd[i] = w;
        out.alpha_cmd[i] = al;
        // sin/cos of an unclamped atan2 are the ratios themselves.
        let w_raw = r.sqrt();
        clamped |= w != w_raw || al != al_raw;
        let (s, c) = if al == al_raw && r > 0.0 {
            let ir = 1.0 / r;
            (a * ir, b * ir)
        } else {
            al.sin_cos()
        };
        big[i] = w * w * s;
        big[i + 3] = w * w * c;
    }
    // Nothing clamped and nothing scaled: M Omega(cmd) = M M^-1 U = U up to rounding.
    out.u_achieved = if clamped || out.achieved_fraction < 1.0 {
        wrench_structured(g, &big)
    } else {
        *u
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_allocation_is_unsaturated() {
        let p = VehicleParams::default();
        let mx = Mixer::new(&p).unwrap();
        let a = mx.allocate(&[0.0, 0.0, -p.mass * p.gravity, 0.0, 0.0, 0.0]);
        assert!(!a.any_saturated());
        assert_eq!(a.achieved_fraction, 1.0);
        for i in 0..6 {
            assert!((a.u_achieved[i] - a.u_demanded[i]).abs() < 1e-9);
        }
    }

    #[test]
    fn push_down_demand_never_lifts() {
        let p = VehicleParams::default();
        let mx = Mixer::new(&p).unwrap();
        for fz in [5.0, 20.0, 1e3] {
            let a = mx.allocate(&[0.0, 0.0, fz, 0.0, 0.0, 0.0]);
            assert_eq!(a.omega_cmd, [p.omega_min; 3]);
            assert!(a.u_achieved[2] >= -1e-12, "{a:?}");
            assert!(a.any_saturated());
        }
    }

    #[test]
    fn non_finite_demand_commands_nothing() {
        let mx = Mixer::new(&VehicleParams::default()).unwrap();
        let a = mx.allocate(&[f64::NAN, 0.0, -10.0, 0.0, 0.0, 0.0]);
        assert_eq!(a.omega_cmd, [0.0; 3]);
        assert!(a.u_achieved.iter().all(|x| x.is_finite()));
    }
}
