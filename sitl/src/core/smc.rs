//! The sliding-mode inner loop of Section III-C (corrected, NI_THEORY §5.2-5.3): position and
//! attitude surfaces s = e' + lambda e with a boundary-layer reaching law, giving the body wrench U.

#![allow(
    clippy::needless_range_loop,
    reason = "index loops over parallel per-axis / per-rotor arrays read like the paper's subscripts"
)]

use super::model::{mat_vec, rotation_eb_sc, wrap_pi, Vec3};
use super::params::{SmcGains, SmcLaw};

/// The reference x_d..psi_d with optional feed-forward, NED (z down), radians.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Setpoint {
    /// Position p_n (m, NED).
    pub p_n: [f64; 3],
    /// Velocity feed-forward (m/s, NED).
    pub v_ff_n: [f64; 3],
    /// Acceleration feed-forward (m/s^2, NED).
    pub a_ff_n: [f64; 3],
    /// [roll, pitch, yaw] (rad).
    pub euler: [f64; 3],
    /// Euler-angle rate feed-forward (rad/s).
    pub euler_rate_ff: [f64; 3],
    /// Euler-angle acceleration feed-forward (rad/s^2).
    pub euler_acc_ff: [f64; 3],
}

impl Setpoint {
    /// Hold position `p_n` at yaw `yaw`, level.
    pub fn hold(p_n: [f64; 3], yaw: f64) -> Setpoint {
        Setpoint {
            p_n,
            euler: [0.0, 0.0, yaw],
            ..Setpoint::default()
        }
    }

    /// Every field is finite (a non-finite setpoint is never tracked).
    pub fn is_finite(&self) -> bool {
        // Branch-free (checked every step): x * 0 is 0 for finite x and NaN for inf/NaN, so
        // the sum is NaN exactly when some field is not finite.
        let mut acc = 0.0;
        for a in [
            self.p_n,
            self.v_ff_n,
            self.a_ff_n,
            self.euler,
            self.euler_rate_ff,
            self.euler_acc_ff,
        ] {
            acc += a[0] * 0.0 + a[1] * 0.0 + a[2] * 0.0;
        }
        acc == 0.0
    }
}

/// The nominal model the controller believes in (it may differ from the plant).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmcModel {
    /// Mass the controller assumes (kg).
    pub mass: f64,
    /// Principal moments of inertia it assumes (kg m^2).
    pub inertia: Vec3,
    /// Gravity it assumes (m/s^2).
    pub gravity: f64,
}

/// Measured state the controller uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmcInput {
    /// Position p_n (m, NED).
    pub p_n: Vec3,
    /// Velocity v_n (m/s, NED).
    pub v_n: Vec3,
    /// [roll, pitch, yaw] ZYX (rad).
    pub euler: Vec3,
    /// Body rates p, q, r (rad/s).
    pub w_b: Vec3,
}

/// Sines and cosines of [phi, theta, psi] as (s, c) pairs.
pub type EulerTrig = [(f64, f64); 3];

/// sin/cos of the Euler angles from the rotation matrix R_b^e, without libm: `R_b^e[2][0]` =
/// -s_theta, c_theta = sqrt(1 - s_theta^2) >= 0, the rest are ratios of entries of (1).
/// Falls back to libm within 1e-6 of gimbal lock.
pub fn euler_trig_from_rotation(r_be: &[[f64; 3]; 3], euler: &Vec3) -> EulerTrig {
    let st = super::fmath::clamp(-r_be[2][0], -1.0, 1.0);
    let ct = (1.0 - st * st).sqrt();
    if ct < 1e-6 {
        return [euler[0].sin_cos(), euler[1].sin_cos(), euler[2].sin_cos()];
    }
    let ic = 1.0 / ct;
    [
        (r_be[2][1] * ic, r_be[2][2] * ic),
        (st, ct),
        (r_be[1][0] * ic, r_be[0][0] * ic),
    ]
}

/// Below this |denominator| the Literal force laws are treated as singular (|c_theta c_psi| or
/// |s_phi s_theta s_psi + c_phi c_psi| < 0.2, i.e. yaw beyond about +-78 deg at level attitude);
/// the force then comes from the Rotated law, which has no singularity.
pub const LITERAL_MIN_DENOMINATOR: f64 = 0.2;

/// Controller output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SmcOutput {
    /// [f_x, f_y, f_z, tau_phi, tau_theta, tau_psi], body FRD.
    pub u: [f64; 6],
    /// The Literal law hit its singularity guard this step and used the Rotated force.
    pub literal_fallback: bool,
}

/// Boundary-layer saturation sat(s/phi); phi = 0 is the literal sgn (with sgn(0) = 0).
#[inline(always)]
pub fn sat(s: f64, phi: f64) -> f64 {
    if phi > 0.0 {
        (s / phi).clamp(-1.0, 1.0)
    } else if s > 0.0 {
        1.0
    } else if s < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// The reaching-law target of one axis: e'' = ff - lambda e' - k sat(s/phi), s = e' + lambda e.
#[inline(always)]
fn reach(e: f64, ed: f64, ff_acc: f64, g: &SmcGains, i: usize) -> f64 {
    let s = ed + g.lambda[i] * e;
    ff_acc - g.lambda[i] * ed - g.k[i] * sat(s, g.phi[i])
}

/// The six sliding surfaces of [`control`] at one state, for logging: axes x, y, z, roll,
/// pitch, yaw; e = state - setpoint (yaw wrapped), e' = rate - feed-forward (Euler rates from
/// body rates by (2)), s = e' + lambda e, and the reaching term sat(s/phi) the law applies.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Surfaces {
    /// Tracking errors e per axis.
    pub e: [f64; 6],
    /// Error rates e' per axis.
    pub e_dot: [f64; 6],
    /// Sliding variables s = e' + lambda e.
    pub s: [f64; 6],
    /// Reaching terms sat(s / phi), in -1..1.
    pub sat: [f64; 6],
}

/// [`Surfaces`] of `x` against `sp`, with the same error definitions as [`control_with_trig`].
pub fn sliding_surfaces(g: &SmcGains, x: &SmcInput, sp: &Setpoint) -> Surfaces {
    let (sf, cf) = x.euler[0].sin_cos();
    let (st, ct) = x.euler[1].sin_cos();
    let ict = 1.0 / ct.max(1e-6);
    let w = x.w_b;
    let eta_d = [
        w[0] + sf * st * ict * w[1] + cf * st * ict * w[2],
        cf * w[1] - sf * w[2],
        (sf * w[1] + cf * w[2]) * ict,
    ];
    let mut out = Surfaces::default();
    for i in 0..6 {
        let (e, ed) = if i < 3 {
            (x.p_n[i] - sp.p_n[i], x.v_n[i] - sp.v_ff_n[i])
        } else {
            let j = i - 3;
            let e = if j == 2 {
                wrap_pi(x.euler[2] - sp.euler[2])
            } else {
                x.euler[j] - sp.euler[j]
            };
            (e, eta_d[j] - sp.euler_rate_ff[j])
        };
        out.e[i] = e;
        out.e_dot[i] = ed;
        out.s[i] = ed + g.lambda[i] * e;
        out.sat[i] = sat(out.s[i], g.phi[i]);
    }
    out
}

/// One evaluation of the SMC. Pure function of its inputs.
pub fn control(model: &SmcModel, g: &SmcGains, x: &SmcInput, sp: &Setpoint) -> SmcOutput {
    let trig = [
        x.euler[0].sin_cos(),
        x.euler[1].sin_cos(),
        x.euler[2].sin_cos(),
    ];
    control_with_trig(model, g, x, &trig, sp)
}

/// [`control`] with the Euler sines/cosines supplied (the vehicle gets them from its quaternion).
#[inline(always)]
pub fn control_with_trig(
    model: &SmcModel,
    g: &SmcGains,
    x: &SmcInput,
    trig: &EulerTrig,
    sp: &Setpoint,
) -> SmcOutput {
    let [(sf, cf), (st, ct), (sp_, cp)] = *trig;
    let r_eb = rotation_eb_sc(sf, cf, st, ct, sp_, cp); // (1), corrected (2,2)

    // Translational sliding surfaces, e = xi - xi_d (NED).
    let mut acc = [0.0; 3];
    for i in 0..3 {
        let e = x.p_n[i] - sp.p_n[i];
        let ed = x.v_n[i] - sp.v_ff_n[i];
        acc[i] = reach(e, ed, sp.a_ff_n[i], g, i);
    }
    let m = model.mass;
    let rotated_force = || {
        // m xi'' = R_b^e F^b + m g e3  =>  F^b = R_e^b m (xi''_des - g e3).
        mat_vec(
            &r_eb,
            [m * acc[0], m * acc[1], m * (acc[2] - model.gravity)],
        )
    };
    let mut out = SmcOutput::default();
    let f = match g.law {
        SmcLaw::Rotated => rotated_force(),
        SmcLaw::Literal => {
            // (10)-(12): x'' = [r13 f_z + c_t c_p f_x]/m etc. with rows of R_b^e = (R_e^b)^T.
            let den_z = cf * ct;
            let den_x = ct * cp; // erratum (NI_THEORY §5.2): printed c_psi c_phi
            let den_y = sf * st * sp_ + cf * cp; // erratum (NI_THEORY §5.1) entry (2,2)
            if den_z.abs() < LITERAL_MIN_DENOMINATOR
                || den_x.abs() < LITERAL_MIN_DENOMINATOR
                || den_y.abs() < LITERAL_MIN_DENOMINATOR
            {
                out.literal_fallback = true;
                rotated_force()
            } else {
                // f_z first; acc[i] = xi''_d - lambda e' - k sat(s) is the same bracket.
                let f_z = m * (acc[2] - model.gravity) / den_z;
                // erratum (NI_THEORY §5.2): the f_z term enters with + inside the bracket.
                let f_x = -(-m * acc[0] + f_z * (cf * st * cp + sf * sp_)) / den_x;
                let f_y = -(-m * acc[1] + f_z * (cf * st * sp_ - sf * cp)) / den_y;
                [f_x, f_y, f_z]
            }
        }
    };

    // Attitude surfaces: e_eta = eta - eta_d (yaw wrapped), eta' = Gamma w (2). Gamma is singular
    // at theta = +-90 deg; c_theta is floored there so a tumbling vehicle gets huge but finite
    // commands (which saturate) instead of NaN.
    let ct_g = ct.max(1e-6);
    let ict = 1.0 / ct_g; // one division for both uses
    let tt = st * ict;
    let w = x.w_b;
    let eta_d = [
        w[0] + sf * tt * w[1] + cf * tt * w[2],
        cf * w[1] - sf * w[2],
        (sf * w[1] + cf * w[2]) * ict,
    ];
    let mut eta_dd = [0.0; 3];
    for i in 0..3 {
        let e = if i == 2 {
            wrap_pi(x.euler[2] - sp.euler[2])
        } else {
            x.euler[i] - sp.euler[i]
        };
        let ed = eta_d[i] - sp.euler_rate_ff[i];
        eta_dd[i] = reach(e, ed, sp.euler_acc_ff[i], g, 3 + i);
    }
    let [ix, iy, iz] = model.inertia;
    let tau = match g.law {
        SmcLaw::Literal => {
            // (7)-(9) small-angle laws, tau = I eta''_des minus the gyroscopic term, with body rates.
            // erratum (NI_THEORY §5.3): tau_phi cancels (I_y - I_z) q r (printed phi' psi'),
            // tau_theta cancels (I_z - I_x) p r (printed theta' psi').
            [
                ix * eta_dd[0] - (iy - iz) * w[1] * w[2],
                iy * eta_dd[1] - (iz - ix) * w[0] * w[2],
                iz * eta_dd[2] - (ix - iy) * w[0] * w[1],
            ]
        }
        SmcLaw::Rotated => {
            // Exact: w = W eta', w' = W eta'' + W' eta', tau = I w' + w x I w (5). The full
            // w x I w cancels the gyroscopic coupling of every axis, erratum (NI_THEORY §5.3).
            let (fd, td) = (eta_d[0], eta_d[1]);
            let wd = [
                eta_dd[0] - st * eta_dd[2] - ct * td * eta_d[2],
                cf * eta_dd[1] + sf * ct * eta_dd[2] - sf * fd * eta_d[1]
                    + (cf * ct * fd - sf * st * td) * eta_d[2],
                -sf * eta_dd[1] + cf * ct * eta_dd[2]
                    - cf * fd * eta_d[1]
                    - (sf * ct * fd + cf * st * td) * eta_d[2],
            ];
            let iw = [ix * w[0], iy * w[1], iz * w[2]];
            [
                ix * wd[0] + (w[1] * iw[2] - w[2] * iw[1]),
                iy * wd[1] + (w[2] * iw[0] - w[0] * iw[2]),
                iz * wd[2] + (w[0] * iw[1] - w[1] * iw[0]),
            ]
        }
    };
    out.u = [f[0], f[1], f[2], tau[0], tau[1], tau[2]];
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::model::{euler_rate_matrix, mat_t_vec, rotation_eb};

    /// The Rotated torque law makes the rigid body (5) realise the demanded Euler acceleration
    /// exactly: eta'' = d/dt (Gamma(eta) w), by central difference, equals the reaching target.
    #[test]
    fn rotated_torque_realises_euler_acceleration() {
        let model = SmcModel {
            mass: 1.449,
            inertia: [0.1037, 0.1031, 0.171],
            gravity: 9.81,
        };
        let g = SmcGains::default();
        let eta = [0.25, -0.35, 1.1];
        let w = [0.4, -0.7, 0.9];
        let x = SmcInput {
            p_n: [0.0; 3],
            v_n: [0.0; 3],
            euler: eta,
            w_b: w,
        };
        let sp = Setpoint {
            euler: [0.1, 0.05, 0.8],
            euler_rate_ff: [0.2, -0.1, 0.3],
            euler_acc_ff: [0.5, 0.2, -0.4],
            ..Setpoint::default()
        };
        let tau = &control(&model, &g, &x, &sp).u[3..];
        let [ix, iy, iz] = model.inertia;
        let iw = [ix * w[0], iy * w[1], iz * w[2]];
        let wd = [
            (tau[0] - (w[1] * iw[2] - w[2] * iw[1])) / ix,
            (tau[1] - (w[2] * iw[0] - w[0] * iw[2])) / iy,
            (tau[2] - (w[0] * iw[1] - w[1] * iw[0])) / iz,
        ];
        let eta_dot = mat_vec(&euler_rate_matrix(eta), w);
        let h = 1e-6;
        let at = |sgn: f64| {
            let e: Vec3 = std::array::from_fn(|i| eta[i] + sgn * h * eta_dot[i]);
            let ww: Vec3 = std::array::from_fn(|i| w[i] + sgn * h * wd[i]);
            mat_vec(&euler_rate_matrix(e), ww)
        };
        let (p, m) = (at(1.0), at(-1.0));
        for i in 0..3 {
            let fd = (p[i] - m[i]) / (2.0 * h);
            let e = if i == 2 {
                wrap_pi(eta[2] - sp.euler[2])
            } else {
                eta[i] - sp.euler[i]
            };
            let want = reach(
                e,
                eta_dot[i] - sp.euler_rate_ff[i],
                sp.euler_acc_ff[i],
                &g,
                3 + i,
            );
            assert!((fd - want).abs() < 1e-6, "axis {i}: {fd} vs {want}");
        }
    }

    /// The logged surfaces are the ones the law acts on: at level attitude and zero yaw the
    /// Rotated force is m (ff - lambda e' - k sat(s/phi)) per horizontal axis (R = I), so the
    /// surface recovered from the force equals [`sliding_surfaces`]' s inside the boundary layer.
    #[test]
    fn surfaces_match_the_force_law() {
        let model = SmcModel {
            mass: 1.449,
            inertia: [0.1037, 0.1031, 0.171],
            gravity: 9.81,
        };
        let g = SmcGains::default();
        let x = SmcInput {
            p_n: [0.01, -0.02, -1.0],
            v_n: [0.005, 0.01, 0.0],
            euler: [0.0; 3],
            w_b: [0.0; 3],
        };
        let sp = Setpoint {
            p_n: [0.0, 0.0, -1.0],
            ..Setpoint::default()
        };
        let f = control(&model, &g, &x, &sp).u;
        let srf = sliding_surfaces(&g, &x, &sp);
        for i in 0..2 {
            assert!(srf.s[i].abs() < g.phi[i], "axis {i} inside the layer");
            let s_from_force =
                (-g.lambda[i] * srf.e_dot[i] - f[i] / model.mass) * g.phi[i] / g.k[i];
            assert!(
                (s_from_force - srf.s[i]).abs() < 1e-12,
                "axis {i}: {s_from_force} vs {}",
                srf.s[i]
            );
            assert!((srf.sat[i] - srf.s[i] / g.phi[i]).abs() < 1e-15);
        }
        // Yaw error wraps: 179 deg against -179 deg is -2 deg, not 358.
        let x2 = SmcInput {
            euler: [0.0, 0.0, 179f64.to_radians()],
            ..x
        };
        let sp2 = Setpoint {
            euler: [0.0, 0.0, -179f64.to_radians()],
            ..sp
        };
        assert!((sliding_surfaces(&g, &x2, &sp2).e[5] + 2f64.to_radians()).abs() < 1e-12);
    }

    /// The Literal law reproduces the target accelerations of (10)-(12) exactly (residual 0),
    /// which the printed f_x / f_y do not (NI_THEORY §5.2: -4.23 and 0.72 m/s^2).
    #[test]
    fn literal_force_matches_10_to_12() {
        let model = SmcModel {
            mass: 1.449,
            inertia: [0.1037, 0.1031, 0.171],
            gravity: 9.81,
        };
        let g = SmcGains {
            law: SmcLaw::Literal,
            ..SmcGains::default()
        };
        let x = SmcInput {
            p_n: [0.3, -0.2, -1.0],
            v_n: [0.1, 0.2, -0.1],
            euler: [0.3, -0.2, 0.7],
            w_b: [0.0; 3],
        };
        let sp = Setpoint::default();
        let out = control(&model, &g, &x, &sp);
        assert!(!out.literal_fallback);
        let r_be = {
            let r = rotation_eb(x.euler);
            crate::core::model::transpose(&r)
        };
        let (fx, fy, fz) = (out.u[0], out.u[1], out.u[2]);
        // (10), (11), (12): only the f_x (f_y) and f_z columns.
        let xdd = (r_be[0][2] * fz + r_be[0][0] * fx) / model.mass;
        let ydd = (r_be[1][2] * fz + r_be[1][1] * fy) / model.mass;
        let zdd = r_be[2][2] * fz / model.mass + model.gravity;
        let target = |i: usize| {
            let e = x.p_n[i] - sp.p_n[i];
            let ed = x.v_n[i];
            -g.lambda[i] * ed - g.k[i] * sat(ed + g.lambda[i] * e, g.phi[i])
        };
        assert!((xdd - target(0)).abs() < 1e-12);
        assert!((ydd - target(1)).abs() < 1e-12);
        assert!((zdd - target(2)).abs() < 1e-12);
        // Trig from the quaternion's R equals libm's.
        let q = crate::core::model::quat_from_euler(x.euler);
        let tr = euler_trig_from_rotation(&crate::core::model::rotation_be_quat(&q), &x.euler);
        for i in 0..3 {
            let (s, c) = x.euler[i].sin_cos();
            assert!((tr[i].0 - s).abs() < 1e-15 && (tr[i].1 - c).abs() < 1e-15);
        }
        // Rotated law: full R, exact world acceleration.
        let g2 = SmcGains::default();
        let o2 = control(&model, &g2, &x, &sp);
        let f_n = mat_t_vec(&rotation_eb(x.euler), [o2.u[0], o2.u[1], o2.u[2]]);
        for i in 0..3 {
            let a = f_n[i] / model.mass + if i == 2 { model.gravity } else { 0.0 };
            assert!((a - target(i)).abs() < 1e-12);
        }
    }
}
