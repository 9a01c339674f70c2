//! The lane kernel: SMC (Section III-C corrected) -> allocation (4) -> fault scaling ->
//! actuator lags -> RK4 of (5) -> ground contact -> Euler angles, for a chunk of `W`
//! vehicles at once (one per lane).
//! Every expression is the scalar core's (`smc::control_with_trig`, `mixer::allocate_parts`,
//! `model::rk4_step`, `Vehicle::step_once`) in the same operation order, with branches turned
//! into masks and selects; the rare branches that call libm or need iteration-free but long
//! scalar code (allocation rescaling, contact levelling) run the scalar function for the lanes
//! that take them.

#![allow(
    clippy::needless_range_loop,
    reason = "index loops over parallel per-axis / per-rotor lane arrays read like the paper's subscripts"
)]

use super::lanes::{select, unroll, V3};
use super::trig::{atan2, sin_cos};
use super::{L, M, W};
use crate::core::mixer::{allocate_parts, Allocation, Limits};
use crate::core::model::{self, Geometry, INV_S3_2, S3_2};
use crate::core::vehicle::GROUND_HYSTERESIS_M;

/// External force of one RK4 stage per lane (see `model::ExtForce`).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct ExtL {
    pub base: V3,
    pub drag: L,
}

/// The integrated plant state per lane (`model::PlantState`).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct PlantL {
    pub p: V3,
    pub v: V3,
    pub q: [L; 4],
    pub w: V3,
    pub om: V3,
    pub al: V3,
}

/// The configuration of a chunk of vehicles (gains, nominal model, geometry, limits, plant
/// constants): gathered once and kept while the vehicles' configuration id is unchanged.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct ParamLanes {
    pub lambda: [L; 6],
    pub k: [L; 6],
    pub phi: [L; 6],
    pub literal: M,
    pub smc_mass: L,
    pub smc_inertia: V3,
    pub smc_gravity: L,
    // Geometry (the plant's, which is the mixer's) and limits.
    pub kt: L,
    pub kd: L,
    pub l0: L,
    pub l1: L,
    pub l2: L,
    pub inv_kt: L,
    pub inv_l0: L,
    pub inv_l1: L,
    pub omega_min: L,
    pub omega_max: L,
    pub omega_max4: L,
    pub tilt_max: L,
    pub tan_tilt_max: L,
    // Plant.
    pub inv_mass: L,
    pub inertia: V3,
    pub inv_inertia: V3,
    pub gravity: L,
    pub inv_motor_tau: L,
    pub inv_servo_tau: L,
    pub tilt_rate_max: L,
}

/// The per-step inputs of a chunk of vehicles. Lanes a mask leaves unused may hold stale values.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct ChunkIn {
    pub dt: f64,
    pub armed: M,
    /// Some lane armed (the SMC and allocation run only then).
    pub any_armed: bool,
    /// Some armed lane flies the Literal law.
    pub any_literal: bool,
    /// The SMC flies on `smc_p/v/w` (noise or estimate) instead of the truth `x`.
    pub measured: M,
    /// ... and on the estimated attitude `smc_q` (sensor profile) instead of `x.q`.
    pub onboard: M,
    pub smc_p: V3,
    pub smc_v: V3,
    pub smc_w: V3,
    pub smc_q: [L; 4],
    /// The Euler angles the SMC flies on (truth, measurement or estimate).
    pub smc_euler: V3,
    /// Euler sines/cosines from libm of `smc_euler` (sensor noise) instead of the rotation.
    pub libm_trig: M,
    // Setpoint.
    pub sp_p: V3,
    pub sp_v: V3,
    pub sp_a: V3,
    pub sp_eul: V3,
    pub sp_erate: V3,
    pub sp_eacc: V3,
    // Faults: detected (allocation compensates), in force (plant scaled), stuck tilts.
    pub detected: M,
    pub rotor_eff: V3,
    pub omega_max_p: L,
    pub fault_on: M,
    pub fscale: V3,
    pub stuck: [M; 3],
    pub stuck_a: V3,
    pub x: PlantL,
    pub ext: [ExtL; 3],
    // Ground.
    pub ground_contact: M,
    pub ground_z: L,
    pub was_on_ground: M,
}

/// Everything the kernel writes back.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct ChunkOut {
    pub omega_cmd: V3,
    pub alpha_cmd: V3,
    pub u_demanded: [L; 6],
    pub u_achieved: [L; 6],
    pub saturated: [M; 6],
    pub achieved_fraction: L,
    pub literal_fallback: M,
    pub next: PlantL,
    pub euler: V3,
    /// (v(t + dt) - v(t)) / dt including the contact's velocity change.
    pub a_n: V3,
    pub contact: M,
    pub on_ground: M,
}

#[inline(always)]
fn sat(s: L, phi: L) -> L {
    let q = (s / phi).clamp(L::splat(-1.0), L::splat(1.0));
    let sg = select(
        s.gt(L::splat(0.0)),
        L::splat(1.0),
        select(s.lt(L::splat(0.0)), L::splat(-1.0), L::splat(0.0)),
    );
    select(phi.gt(L::splat(0.0)), q, sg)
}

#[inline(always)]
fn reach(p: &ParamLanes, e: L, ed: L, ff: L, i: usize) -> L {
    let s = ed + p.lambda[i] * e;
    ff - p.lambda[i] * ed - p.k[i] * sat(s, p.phi[i])
}

#[inline(always)]
fn dot(a: V3, b: V3) -> L {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `model::wrap_pi` per lane; the far case (rare) is the scalar function.
#[inline(always)]
fn wrap_pi(a: L) -> L {
    use std::f64::consts::PI;
    let inside = a.gt(L::splat(-PI)).and(a.le(L::splat(PI)));
    let mut out = a;
    if inside.invert().any() {
        for i in 0..W {
            if !inside.test(i) {
                out.0[i] = model::wrap_pi(a.0[i]);
            }
        }
    }
    out
}

/// `smc::euler_trig_from_rotation` of `rotation_be_quat(q)` per lane, or libm's sin/cos of the
/// Euler angles where the scalar uses them (gimbal lock, noisy measurements).
#[inline(always)]
fn euler_trig(c: &ChunkIn) -> [(L, L); 3] {
    let sq = |i: usize| select(c.onboard, c.smc_q[i], c.x.q[i]);
    let q = [sq(0), sq(1), sq(2), sq(3)];
    let [w, x, y, z] = q;
    let (xx, yy) = (x * x, y * y);
    let (xy, xz, yz) = (x * y, x * z, y * z);
    let (wx, wy, wz) = (w * x, w * y, w * z);
    let zz = z * z;
    let r00 = 1.0 - 2.0 * (yy + zz);
    let r10 = 2.0 * (xy + wz);
    let r20 = 2.0 * (xz - wy);
    let r21 = 2.0 * (yz + wx);
    let r22 = 1.0 - 2.0 * (xx + yy);
    let st = (-r20).clamp(L::splat(-1.0), L::splat(1.0));
    let ct = (1.0 - st * st).sqrt();
    let ic = 1.0 / ct;
    let mut out = [(r21 * ic, r22 * ic), (st, ct), (r10 * ic, r00 * ic)];
    let fb = ct.lt(L::splat(1e-6)).or(c.libm_trig);
    if fb.any() {
        for i in 0..W {
            if fb.test(i) {
                unroll!(a in 0..3 {
                    let (s, co) = c.smc_euler[a].0[i].sin_cos();
                    out[a].0 .0[i] = s;
                    out[a].1 .0[i] = co;
                });
            }
        }
    }
    out
}

/// `smc::control_with_trig` per lane: U and the Literal law's fallback flag.
#[inline(always)]
fn control(p: &ParamLanes, c: &ChunkIn) -> ([L; 6], M) {
    let [(sf, cf), (st, ct), (sp_, cp)] = euler_trig(c);
    // (1), corrected (2,2) entry.
    let r_eb: [V3; 3] = [
        [ct * cp, ct * sp_, -st],
        [sf * st * cp - cf * sp_, sf * st * sp_ + cf * cp, sf * ct],
        [cf * st * cp + sf * sp_, cf * st * sp_ - sf * cp, cf * ct],
    ];
    let mut acc = [L::default(); 3];
    unroll!(i in 0..3 {
        let e = select(c.measured, c.smc_p[i], c.x.p[i]) - c.sp_p[i];
        let ed = select(c.measured, c.smc_v[i], c.x.v[i]) - c.sp_v[i];
        acc[i] = reach(p, e, ed, c.sp_a[i], i);
    });
    let m = p.smc_mass;
    let fv = [m * acc[0], m * acc[1], m * (acc[2] - p.smc_gravity)];
    let rot = [dot(r_eb[0], fv), dot(r_eb[1], fv), dot(r_eb[2], fv)];
    let mut fallback = M::default();
    let mut f = rot;
    if c.any_literal {
        let den_z = cf * ct;
        let den_x = ct * cp;
        let den_y = sf * st * sp_ + cf * cp;
        let lim = L::splat(crate::core::smc::LITERAL_MIN_DENOMINATOR);
        let guard = den_z
            .abs()
            .lt(lim)
            .or(den_x.abs().lt(lim))
            .or(den_y.abs().lt(lim));
        fallback = p.literal.and(guard);
        let use_lit = p.literal.and(guard.invert());
        let f_z = m * (acc[2] - p.smc_gravity) / den_z;
        let f_x = -(-m * acc[0] + f_z * (cf * st * cp + sf * sp_)) / den_x;
        let f_y = -(-m * acc[1] + f_z * (cf * st * sp_ - sf * cp)) / den_y;
        f = [
            select(use_lit, f_x, rot[0]),
            select(use_lit, f_y, rot[1]),
            select(use_lit, f_z, rot[2]),
        ];
    }
    let ct_g = select(ct.ge(L::splat(1e-6)), ct, L::splat(1e-6));
    let ict = 1.0 / ct_g;
    let tt = st * ict;
    let sw = |i: usize| select(c.measured, c.smc_w[i], c.x.w[i]);
    let w = [sw(0), sw(1), sw(2)];
    let eta_d = [
        w[0] + sf * tt * w[1] + cf * tt * w[2],
        cf * w[1] - sf * w[2],
        (sf * w[1] + cf * w[2]) * ict,
    ];
    let mut eta_dd = [L::default(); 3];
    unroll!(i in 0..3 {
        let e = if i == 2 {
            wrap_pi(c.smc_euler[2] - c.sp_eul[2])
        } else {
            c.smc_euler[i] - c.sp_eul[i]
        };
        let ed = eta_d[i] - c.sp_erate[i];
        eta_dd[i] = reach(p, e, ed, c.sp_eacc[i], 3 + i);
    });
    let [ix, iy, iz] = p.smc_inertia;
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
    let mut tau = [
        ix * wd[0] + (w[1] * iw[2] - w[2] * iw[1]),
        iy * wd[1] + (w[2] * iw[0] - w[0] * iw[2]),
        iz * wd[2] + (w[0] * iw[1] - w[1] * iw[0]),
    ];
    if c.any_literal {
        let lit = [
            ix * eta_dd[0] - (iy - iz) * w[1] * w[2],
            iy * eta_dd[1] - (iz - ix) * w[0] * w[2],
            iz * eta_dd[2] - (ix - iy) * w[0] * w[1],
        ];
        unroll!(i in 0..3 {
            tau[i] = select(p.literal, lit[i], tau[i]);
        });
    }
    ([f[0], f[1], f[2], tau[0], tau[1], tau[2]], fallback)
}

/// `model::omega_from_wrench` per lane.
#[inline(always)]
fn omega_from_wrench(p: &ParamLanes, u: &[L; 6]) -> [L; 6] {
    let ikt = p.inv_kt;
    let r = p.kd * ikt;
    let (fx, fy, fz) = (u[0] * ikt, u[1] * ikt, u[2] * ikt);
    let (tx, ty, tz) = (
        (u[3] - r * u[0]) * ikt,
        (u[4] - r * u[1]) * ikt,
        (u[5] - r * u[2]) * ikt,
    );
    let a = fx * INV_S3_2;
    let d = tz * p.inv_l0;
    let pp = (2.0 / 3.0) * (fy + d);
    let s3 = d - pp;
    let e = tx * p.inv_l1;
    let h = -fz;
    let q = (2.0 / 3.0) * (ty * p.inv_l0 + h);
    let c3 = h - q;
    [
        0.5 * (pp - a),
        0.5 * (pp + a),
        s3,
        0.5 * (q - e),
        0.5 * (q + e),
        c3,
    ]
}

/// `model::wrench_structured` per lane.
#[inline(always)]
fn wrench_structured(p: &ParamLanes, o: &[L; 6]) -> [L; 6] {
    let (kt, kd) = (p.kt, p.kd);
    let pt = [
        S3_2 * (o[1] - o[0]),
        0.5 * (o[0] + o[1]) - o[2],
        -(o[3] + o[4] + o[5]),
    ];
    let pd = [
        p.l1 * (o[4] - o[3]),
        p.l2 * (o[3] + o[4]) - p.l0 * o[5],
        p.l0 * (o[0] + o[1] + o[2]),
    ];
    [
        kt * pt[0],
        kt * pt[1],
        kt * pt[2],
        kt * pd[0] + kd * pt[0],
        kt * pd[1] + kd * pt[1],
        kt * pd[2] + kd * pt[2],
    ]
}

/// `mixer::allocate_parts` per lane: the unscaled path in lanes; lanes whose demand is not
/// finite or needs the horizontal-force rescaling run the scalar function.
#[inline(always)]
fn allocate(p: &ParamLanes, c: &ChunkIn, u: &[L; 6], out: &mut ChunkOut) {
    out.u_demanded = *u;
    out.achieved_fraction = L::splat(1.0);
    let full = omega_from_wrench(p, u);
    let omega_min2 = p.omega_min * p.omega_min;
    let mut any_sat = M::default();
    let mut feasible = M::splat(true);
    let mut finite = M::splat(true);
    unroll!(i in 0..6 {
        // x * 0 is 0 exactly for finite x (as Setpoint::is_finite).
        finite = finite.and((u[i] * 0.0).eq(L::splat(0.0)));
    });
    unroll!(i in 0..3 {
        let (a, b) = (full[i], full[i + 3]);
        let w2sq = a * a + b * b;
        out.saturated[i] = w2sq
            .gt(p.omega_max4)
            .or(w2sq.lt(omega_min2 * omega_min2))
            .or(b.lt(L::splat(0.0)));
        out.saturated[i + 3] = a.abs().gt(p.tan_tilt_max * b);
        any_sat = any_sat.or(out.saturated[i]).or(out.saturated[i + 3]);
        feasible = feasible
            .and(a.abs().le(p.tan_tilt_max * b))
            .and((a * a + b * b).le(p.omega_max4));
    });
    let scalar = c
        .armed
        .and(finite.invert().or(any_sat.and(feasible.invert())));
    let mut big = [L::default(); 6];
    let mut clamped = M::default();
    let mut libm = [M::default(); 3];
    unroll!(i in 0..3 {
        let (a, b) = (full[i], full[i + 3]);
        let r = (a * a + b * b).sqrt();
        let al_raw = atan2(a, b);
        let bpos = b.gt(L::splat(0.0));
        let w = select(bpos, r.sqrt().clamp(p.omega_min, p.omega_max), p.omega_min);
        let al = select(bpos, al_raw.clamp(-p.tilt_max, p.tilt_max), L::splat(0.0));
        out.omega_cmd[i] = w;
        out.alpha_cmd[i] = al;
        let w_raw = r.sqrt();
        clamped = clamped.or(w.ne(w_raw)).or(al.ne(al_raw));
        let ratio = al.eq(al_raw).and(r.gt(L::splat(0.0)));
        let ir = 1.0 / r;
        let (mut s, mut co) = (a * ir, b * ir);
        libm[i] = ratio.invert();
        if libm[i].any() {
            for l in 0..W {
                if libm[i].test(l) {
                    (s.0[l], co.0[l]) = al.0[l].sin_cos();
                }
            }
        }
        big[i] = w * w * s;
        big[i + 3] = w * w * co;
    });
    out.u_achieved = *u;
    if clamped.any() {
        let ach = wrench_structured(p, &big);
        unroll!(i in 0..6 {
            out.u_achieved[i] = select(clamped, ach[i], u[i]);
        });
    }
    if scalar.any() {
        scalar_allocations(p, u, scalar, out);
    }
}

#[cold]
#[inline(never)]
fn scalar_allocations(p: &ParamLanes, u: &[L; 6], lanes: M, out: &mut ChunkOut) {
    for l in 0..W {
        if !lanes.test(l) {
            continue;
        }
        let g = Geometry::new(p.kt.0[l], p.kd.0[l], p.l0.0[l]);
        let lim = Limits {
            omega_min: p.omega_min.0[l],
            omega_max: p.omega_max.0[l],
            omega_max4: p.omega_max4.0[l],
            tilt_max: p.tilt_max.0[l],
            tan_tilt_max: p.tan_tilt_max.0[l],
        };
        let ul: [f64; 6] = std::array::from_fn(|i| u[i].0[l]);
        let mut a = Allocation::default();
        allocate_parts(&g, &lim, &ul, &mut a);
        unroll!(i in 0..3 {
            out.omega_cmd[i].0[l] = a.omega_cmd[i];
            out.alpha_cmd[i].0[l] = a.alpha_cmd[i];
        });
        unroll!(i in 0..6 {
            out.u_achieved[i].0[l] = a.u_achieved[i];
            out.saturated[i].0[l] = (a.saturated[i] as u64).wrapping_neg();
        });
        out.achieved_fraction.0[l] = a.achieved_fraction;
    }
}

/// `model::TiltTrig` per lane.
struct TiltTrigL {
    alpha0: V3,
    sc0: [(L, L); 3],
}

impl TiltTrigL {
    #[inline(always)]
    fn new(alpha: &V3) -> TiltTrigL {
        TiltTrigL {
            alpha0: *alpha,
            sc0: [sin_cos(alpha[0]), sin_cos(alpha[1]), sin_cos(alpha[2])],
        }
    }

    #[inline(always)]
    fn at(&self, alpha: &V3) -> [(L, L); 3] {
        let d = [
            alpha[0] - self.alpha0[0],
            alpha[1] - self.alpha0[1],
            alpha[2] - self.alpha0[2],
        ];
        let lim = L::splat(0.02);
        let near = [d[0].abs().lt(lim), d[1].abs().lt(lim), d[2].abs().lt(lim)];
        let mut out = [
            shifted_sin_cos(self.sc0[0], d[0]),
            shifted_sin_cos(self.sc0[1], d[1]),
            shifted_sin_cos(self.sc0[2], d[2]),
        ];
        let all = near[0].and(near[1]).and(near[2]);
        if all.invert().any() {
            unroll!(i in 0..3 {
                for l in 0..W {
                    if !all.test(l) && !near[i].test(l) {
                        (out[i].0 .0[l], out[i].1 .0[l]) = alpha[i].0[l].sin_cos();
                    }
                }
            });
        }
        out
    }
}

#[inline(always)]
fn shifted_sin_cos((s0, c0): (L, L), d: L) -> (L, L) {
    let d2 = d * d;
    let sd = d + d * d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 - d2 * (1.0 / 5040.0)));
    let cm = d2 * (-0.5 + d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0)));
    (s0 + (s0 * cm + c0 * sd), c0 + (c0 * cm - s0 * sd))
}

/// `model::derivative_sc` per lane.
#[inline(always)]
fn derivative(p: &ParamLanes, x: &PlantL, cmd: &(V3, V3), ext: &ExtL, sc: &[(L, L); 3]) -> PlantL {
    let mut o = [L::default(); 6];
    unroll!(i in 0..3 {
        let w2 = x.om[i] * x.om[i];
        o[i] = w2 * sc[i].0;
        o[i + 3] = w2 * sc[i].1;
    });
    let u = wrench_structured(p, &o);
    let [w, qx, qy, qz] = x.q;
    let (xx, yy, zz) = (qx * qx, qy * qy, qz * qz);
    let (xy, xz, yz) = (qx * qy, qx * qz, qy * qz);
    let (wx, wy, wz) = (w * qx, w * qy, w * qz);
    let r: [V3; 3] = [
        [1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)],
        [2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)],
        [2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)],
    ];
    let fb = [u[0], u[1], u[2]];
    let f_n = [dot(r[0], fb), dot(r[1], fb), dot(r[2], fb)];
    let a_n = [
        (f_n[0] + ext.base[0] - ext.drag * x.v[0]) * p.inv_mass,
        (f_n[1] + ext.base[1] - ext.drag * x.v[1]) * p.inv_mass,
        (f_n[2] + ext.base[2] - ext.drag * x.v[2]) * p.inv_mass + p.gravity,
    ];
    let wb = x.w;
    let iw = [
        p.inertia[0] * wb[0],
        p.inertia[1] * wb[1],
        p.inertia[2] * wb[2],
    ];
    let gyro = [
        wb[1] * iw[2] - wb[2] * iw[1],
        wb[2] * iw[0] - wb[0] * iw[2],
        wb[0] * iw[1] - wb[1] * iw[0],
    ];
    let dw = [
        (u[3] - gyro[0]) * p.inv_inertia[0],
        (u[4] - gyro[1]) * p.inv_inertia[1],
        (u[5] - gyro[2]) * p.inv_inertia[2],
    ];
    let dq = [
        0.5 * (-qx * wb[0] - qy * wb[1] - qz * wb[2]),
        0.5 * (w * wb[0] + qy * wb[2] - qz * wb[1]),
        0.5 * (w * wb[1] + qz * wb[0] - qx * wb[2]),
        0.5 * (w * wb[2] + qx * wb[1] - qy * wb[0]),
    ];
    let mut dom = [L::default(); 3];
    let mut dal = [L::default(); 3];
    let servo = p.inv_servo_tau.gt(L::splat(0.0));
    unroll!(i in 0..3 {
        dom[i] = (cmd.0[i] - x.om[i]) * p.inv_motor_tau;
        let r = ((cmd.1[i] - x.al[i]) * p.inv_servo_tau).clamp(-p.tilt_rate_max, p.tilt_rate_max);
        dal[i] = select(servo, r, L::splat(0.0));
    });
    PlantL {
        p: x.v,
        v: a_n,
        q: dq,
        w: dw,
        om: dom,
        al: dal,
    }
}

#[inline(always)]
fn axpy(x: &PlantL, d: &PlantL, h: f64) -> PlantL {
    let v3 = |a: V3, b: V3| [a[0] + h * b[0], a[1] + h * b[1], a[2] + h * b[2]];
    PlantL {
        p: v3(x.p, d.p),
        v: v3(x.v, d.v),
        q: [
            x.q[0] + h * d.q[0],
            x.q[1] + h * d.q[1],
            x.q[2] + h * d.q[2],
            x.q[3] + h * d.q[3],
        ],
        w: v3(x.w, d.w),
        om: v3(x.om, d.om),
        al: v3(x.al, d.al),
    }
}

/// `model::rk4_step` per lane.
#[inline(always)]
fn rk4(p: &ParamLanes, c: &ChunkIn, x: &PlantL, cmd: &(V3, V3), dt: f64) -> PlantL {
    let h2 = 0.5 * dt;
    let trig = TiltTrigL::new(&x.al);
    let k1 = derivative(p, x, cmd, &c.ext[0], &trig.sc0);
    let x2 = axpy(x, &k1, h2);
    let k2 = derivative(p, &x2, cmd, &c.ext[1], &trig.at(&x2.al));
    let x3 = axpy(x, &k2, h2);
    let k3 = derivative(p, &x3, cmd, &c.ext[1], &trig.at(&x3.al));
    let a = |a: L, b: L, c: L| a + 2.0 * (b + c);
    let a3 = |x: V3, y: V3, z: V3| {
        [
            a(x[0], y[0], z[0]),
            a(x[1], y[1], z[1]),
            a(x[2], y[2], z[2]),
        ]
    };
    let acc = PlantL {
        p: a3(k1.p, k2.p, k3.p),
        v: a3(k1.v, k2.v, k3.v),
        q: [
            a(k1.q[0], k2.q[0], k3.q[0]),
            a(k1.q[1], k2.q[1], k3.q[1]),
            a(k1.q[2], k2.q[2], k3.q[2]),
            a(k1.q[3], k2.q[3], k3.q[3]),
        ],
        w: a3(k1.w, k2.w, k3.w),
        om: a3(k1.om, k2.om, k3.om),
        al: a3(k1.al, k2.al, k3.al),
    };
    let x4 = axpy(x, &k3, dt);
    let k4 = derivative(p, &x4, cmd, &c.ext[2], &trig.at(&x4.al));
    let s = dt / 6.0;
    let c3 = |x0: V3, a: V3, d: V3| {
        [
            x0[0] + s * (a[0] + d[0]),
            x0[1] + s * (a[1] + d[1]),
            x0[2] + s * (a[2] + d[2]),
        ]
    };
    let qn = |i: usize| x.q[i] + s * (acc.q[i] + k4.q[i]);
    let q = [qn(0), qn(1), qn(2), qn(3)];
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let sc = select(n.gt(L::splat(0.0)), 1.0 / n, L::splat(1.0));
    PlantL {
        p: c3(x.p, acc.p, k4.p),
        v: c3(x.v, acc.v, k4.v),
        q: [q[0] * sc, q[1] * sc, q[2] * sc, q[3] * sc],
        w: c3(x.w, acc.w, k4.w),
        om: c3(x.om, acc.om, k4.om),
        al: c3(x.al, acc.al, k4.al),
    }
}

/// `model::euler_from_quat` per lane.
#[inline(always)]
pub(crate) fn euler_from_quat(q: &[L; 4]) -> V3 {
    let [w, x, y, z] = *q;
    let phi = atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y));
    let st = (2.0 * (w * y - z * x)).clamp(L::splat(-1.0), L::splat(1.0));
    let theta = atan2(st, ((1.0 - st) * (1.0 + st)).sqrt());
    let psi = atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
    [phi, theta, psi]
}

/// One step of a chunk of vehicles (the body of `Vehicle::step_once` after the setpoint bookkeeping
/// and before the sensors).
#[inline(always)]
pub(crate) fn step(p: &ParamLanes, c: &ChunkIn, out: &mut ChunkOut) {
    let zero = L::splat(0.0);
    out.literal_fallback = M::default();
    let mut cmd: (V3, V3) = ([zero; 3], [zero; 3]);
    if c.any_armed {
        let (u, fallback) = control(p, c);
        out.literal_fallback = fallback.and(c.armed);
        allocate(p, c, &u, out);
        unroll!(i in 0..3 {
            let w = out.omega_cmd[i] / c.rotor_eff[i].sqrt();
            let w = select(w.lt(c.omega_max_p), w, c.omega_max_p);
            out.omega_cmd[i] = select(c.detected, w, out.omega_cmd[i]);
            cmd.0[i] = select(c.armed, out.omega_cmd[i], zero);
            cmd.1[i] = select(c.armed, out.alpha_cmd[i], zero);
        });
    }
    let mut x = c.x;
    unroll!(i in 0..3 {
        x.om[i] = select(c.fault_on, x.om[i] * c.fscale[i], x.om[i]);
        cmd.0[i] = select(c.fault_on, cmd.0[i] * c.fscale[i], cmd.0[i]);
        let st = c.stuck[i].and(c.fault_on);
        x.al[i] = select(st, c.stuck_a[i], x.al[i]);
        cmd.1[i] = select(st, c.stuck_a[i], cmd.1[i]);
    });
    // Ideal actuators (`ActuatorDynamics::apply_ideal`).
    let dt = c.dt;
    let ideal_m = p.inv_motor_tau.eq(zero);
    let ideal_s = p.inv_servo_tau.eq(zero);
    let max = p.tilt_rate_max * dt;
    unroll!(i in 0..3 {
        x.om[i] = select(ideal_m, cmd.0[i], x.om[i]);
        let moved = x.al[i] + (cmd.1[i] - x.al[i]).clamp(-max, max);
        x.al[i] = select(ideal_s, moved, x.al[i]);
    });
    let v_prev = x.v;
    let mut next = rk4(p, c, &x, &cmd, dt);
    unroll!(i in 0..3 {
        next.om[i] = select(c.fault_on, next.om[i] / c.fscale[i], next.om[i]);
        next.al[i] = select(c.stuck[i].and(c.fault_on), c.stuck_a[i], next.al[i]);
    });
    // Ground contact (see `Vehicle::step_once`): levelling keeps the yaw, scalar per lane.
    let contact = c.ground_contact.and(next.p[2].ge(c.ground_z));
    if contact.any() {
        next.p[2] = select(contact, c.ground_z, next.p[2]);
        unroll!(i in 0..3 {
            next.v[i] = select(contact, zero, next.v[i]);
            next.w[i] = select(contact, zero, next.w[i]);
        });
        for l in 0..W {
            if contact.test(l) {
                let q = [
                    next.q[0].0[l],
                    next.q[1].0[l],
                    next.q[2].0[l],
                    next.q[3].0[l],
                ];
                let yaw = model::euler_from_quat(&q)[2];
                let lv = model::quat_from_euler([0.0, 0.0, yaw]);
                for i in 0..4 {
                    next.q[i].0[l] = lv[i];
                }
            }
        }
    }
    out.contact = contact;
    out.on_ground = contact.or(c
        .ground_contact
        .and(c.was_on_ground)
        .and(next.p[2].ge(c.ground_z - GROUND_HYSTERESIS_M)));
    let inv_dt = 1.0 / dt;
    out.a_n = [
        (next.v[0] - v_prev[0]) * inv_dt,
        (next.v[1] - v_prev[1]) * inv_dt,
        (next.v[2] - v_prev[2]) * inv_dt,
    ];
    out.euler = euler_from_quat(&next.q);
    out.next = next;
}
