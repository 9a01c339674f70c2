//! Small fixed-size vector math, the rotation (1), Euler kinematics (2), quaternion attitude,
//! the 6-DOF rigid-body right-hand side (5) with actuator states, and the RK4 step.

pub use super::actuators::ActuatorCmd;
use super::actuators::ActuatorDynamics;
use super::fmath;
use super::params::VehicleParams;

/// 3-vector.
pub type Vec3 = [f64; 3];
/// 3x3 matrix, row-major: `m[row][col]`.
pub type Mat3 = [[f64; 3]; 3];
/// Unit quaternion `[w, x, y, z]` rotating body (FRD) vectors into NED: q_nb.
pub type Quat = [f64; 4];

/// a + b.
#[inline(always)]
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
/// a - b.
#[inline(always)]
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
/// s a.
#[inline(always)]
pub fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
/// a . b.
#[inline(always)]
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
/// a x b.
#[inline(always)]
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
/// Euclidean norm |a|.
#[inline(always)]
pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}
/// m v.
#[inline(always)]
pub fn mat_vec(m: &Mat3, v: Vec3) -> Vec3 {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}
/// m^T v without forming the transpose.
#[inline(always)]
pub fn mat_t_vec(m: &Mat3, v: Vec3) -> Vec3 {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}
/// Matrix product a b.
pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut r = [[0.0; 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    r
}
/// a^T.
pub fn transpose(a: &Mat3) -> Mat3 {
    [
        [a[0][0], a[1][0], a[2][0]],
        [a[0][1], a[1][1], a[2][1]],
        [a[0][2], a[1][2], a[2][2]],
    ]
}

/// Wraps an angle into (-pi, pi].
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::PI;
    if a > -PI && a <= PI {
        return a;
    }
    wrap_pi_far(a)
}

/// The out-of-range case of [`wrap_pi`], kept out of line: LLVM treats the `frem` behind
/// `rem_euclid` as side-effect free and hoisted the fmod call out of the test, so every SMC
/// step paid for it even with the yaw error in range.
#[cold]
#[inline(never)]
fn wrap_pi_far(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let r = (a + PI).rem_euclid(TAU) - PI;
    if r <= -PI {
        r + TAU
    } else {
        r
    }
}

/// R_e^b(eta) of (1): earth (NED) -> body (FRD), ZYX Euler sequence, eta = [phi, theta, psi].
///
/// erratum (NI_THEORY §5.1): the printed (2,2) entry `s_phi s_theta s_psi + c_phi s_psi` is not
/// orthogonal; the correct entry is `s_phi s_theta s_psi + c_phi c_psi`.
pub fn rotation_eb(eta: Vec3) -> Mat3 {
    let (sf, cf) = eta[0].sin_cos();
    let (st, ct) = eta[1].sin_cos();
    let (sp, cp) = eta[2].sin_cos();
    rotation_eb_sc(sf, cf, st, ct, sp, cp)
}

/// (1) from precomputed sines and cosines (the SMC already has them).
#[inline(always)]
pub fn rotation_eb_sc(sf: f64, cf: f64, st: f64, ct: f64, sp: f64, cp: f64) -> Mat3 {
    [
        [ct * cp, ct * sp, -st],
        [sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct],
        [cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct],
    ]
}

/// Gamma of (2): eta' = Gamma(eta) w_b (6), and the quaternion q_nb of ZYX Euler angles: the
/// workspace's one copy, in `proto::attitude` (the offboard side converts with it too).
pub use proto::attitude::{gamma as euler_rate_matrix, quat_from_euler};

/// ZYX Euler angles [phi, theta, psi] of q_nb, for the plant's own state (every step of every
/// vehicle). It stays here rather than calling `proto::attitude::euler_from_unit_quat` on
/// purpose: it uses `fmath::atan2`, a fixed polynomial that gives the same bits on every
/// platform (the core's determinism) and costs a third of libm's; the wire side wants libm's
/// last-bit accuracy instead. The two agree to 1e-13 rad (tested below).
#[inline]
pub fn euler_from_quat(q: &Quat) -> Vec3 {
    let [w, x, y, z] = *q;
    // fmath::atan2 instead of libm: deterministic and ~3x cheaper; asin(s) = atan2(s, sqrt(1-s^2)).
    let phi = fmath::atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y));
    let st = fmath::clamp(2.0 * (w * y - z * x), -1.0, 1.0);
    let theta = fmath::atan2(st, ((1.0 - st) * (1.0 + st)).sqrt());
    let psi = fmath::atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
    [phi, theta, psi]
}

/// R_b^e = (R_e^b)^T from a unit quaternion (body -> NED), trig-free.
#[inline(always)]
pub fn rotation_be_quat(q: &Quat) -> Mat3 {
    let [w, x, y, z] = *q;
    let (xx, yy, zz) = (x * x, y * y, z * z);
    let (xy, xz, yz) = (x * y, x * z, y * z);
    let (wx, wy, wz) = (w * x, w * y, w * z);
    [
        [1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)],
        [2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)],
        [2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)],
    ]
}

#[inline(always)]
fn quat_normalize(q: Quat) -> Quat {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let s = if n > 0.0 { 1.0 / n } else { 1.0 };
    [q[0] * s, q[1] * s, q[2] * s, q[3] * s]
}

/// The integrated plant state: rigid body plus the six actuator states.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState {
    /// Position p_n (m, NED).
    pub p_n: Vec3,
    /// Velocity v_n (m/s, NED).
    pub v_n: Vec3,
    /// Attitude q_nb, body->NED.
    pub q_nb: Quat,
    /// Body rates p, q, r (rad/s).
    pub w_b: Vec3,
    /// Motor speeds omega_i (rad/s).
    pub omega: Vec3,
    /// Tilt angles alpha_i (rad).
    pub alpha: Vec3,
}

/// Constants of the plant RHS, derived once from the (possibly mismatched) parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantConsts {
    /// Rotor geometry and coefficients: U = M Omega of (4).
    pub geometry: Geometry,
    /// Mass (kg).
    pub mass: f64,
    /// 1 / mass (1/kg).
    pub inv_mass: f64,
    /// Principal moments of inertia (kg m^2).
    pub inertia: Vec3,
    /// Their inverses (1/(kg m^2)).
    pub inv_inertia: Vec3,
    /// Gravity (m/s^2, down).
    pub gravity: f64,
    /// Lag and rate-limit constants of the actuators.
    pub actuators: ActuatorDynamics,
}

impl PlantConsts {
    /// The plant as `p` with mass and inertia scaled (plant mismatch; 1.0 = nominal).
    pub fn new(p: &VehicleParams, mass_scale: f64, inertia_scale: f64) -> PlantConsts {
        let mass = p.mass * mass_scale;
        let inertia = [
            p.ix * inertia_scale,
            p.iy * inertia_scale,
            p.iz * inertia_scale,
        ];
        PlantConsts {
            geometry: Geometry::new(p.k_t, p.k_d, p.l0),
            mass,
            inv_mass: 1.0 / mass,
            inertia,
            inv_inertia: [1.0 / inertia[0], 1.0 / inertia[1], 1.0 / inertia[2]],
            gravity: p.gravity,
            actuators: ActuatorDynamics::new(p),
        }
    }
}

/// External force on the body in NED (wind), linear in velocity: f = base + gain * (-v).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ExtForce {
    /// drag_coeff * wind velocity at the stage time (N).
    pub base_n: Vec3,
    /// drag coefficient (N per m/s), multiplies -v.
    pub drag: f64,
}

/// Body wrench U = [F^b; T^b] = M Omega (4) from the actuator states, with
/// Omega = [w_i^2 sin a_i ; w_i^2 cos a_i]. The drag torque is (k_d/k_t) times each rotor's
/// thrust vector in the body frame, erratum (NI_THEORY §5.4), which is what M's lower-left
/// k_d Psi_t block encodes.
#[inline(always)]
pub fn wrench(m: &[[f64; 6]; 6], omega: &Vec3, alpha: &Vec3) -> [f64; 6] {
    let sc = [alpha[0].sin_cos(), alpha[1].sin_cos(), alpha[2].sin_cos()];
    wrench_sc(m, omega, &sc)
}

#[inline(always)]
fn wrench_sc(m: &[[f64; 6]; 6], omega: &Vec3, sc: &[(f64, f64); 3]) -> [f64; 6] {
    mat6_vec(m, &omega_vec(omega, sc))
}

#[inline(always)]
fn omega_vec(omega: &Vec3, sc: &[(f64, f64); 3]) -> [f64; 6] {
    let mut big = [0.0; 6];
    for i in 0..3 {
        let w2 = omega[i] * omega[i];
        big[i] = w2 * sc[i].0;
        big[i + 3] = w2 * sc[i].1;
    }
    big
}

/// M Omega exploiting M's sparsity (24 of 36 entries non-zero, see (3)-(4)): about a third of
/// the flops of the dense product, evaluated four times per RK4 step. Same M as
/// `mixer::effectiveness` (unit test `structured_wrench_is_m_omega`). The torque includes each
/// rotor's drag torque as (k_d/k_t) times its body-frame thrust vector (the k_d Psi_t term),
/// erratum (NI_THEORY §5.4), not a rotation by R_e^b(eta) as printed.
#[inline(always)]
pub fn wrench_structured(g: &Geometry, o: &[f64; 6]) -> [f64; 6] {
    let (kt, kd) = (g.k_t, g.k_d);
    // Psi_t Omega and Psi_d Omega of (3).
    let pt = [
        S3_2 * (o[1] - o[0]),
        0.5 * (o[0] + o[1]) - o[2],
        -(o[3] + o[4] + o[5]),
    ];
    let pd = [
        g.l1 * (o[4] - o[3]),
        g.l2 * (o[3] + o[4]) - g.l0 * o[5],
        g.l0 * (o[0] + o[1] + o[2]),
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

/// Omega = M^-1 U in closed form. With T' = T - (k_d/k_t) F the system splits into
/// k_t Psi_t Omega = F and k_t Psi_d Omega = T' (3), and those decouple into the sine parts
/// S_i (f_x, f_y, tau'_z) and the cosine parts C_i (f_z, tau'_x, tau'_y), each a 3x3 system with
/// an explicit solution. Exact (no pivoting), about 30 flops, no stored inverse.
#[inline(always)]
pub fn omega_from_wrench(g: &Geometry, u: &[f64; 6]) -> [f64; 6] {
    // Reciprocals come precomputed from Geometry (the allocation runs every step).
    let ikt = g.inv_k_t;
    let r = g.k_d * ikt;
    let (fx, fy, fz) = (u[0] * ikt, u[1] * ikt, u[2] * ikt);
    let (tx, ty, tz) = (
        (u[3] - r * u[0]) * ikt,
        (u[4] - r * u[1]) * ikt,
        (u[5] - r * u[2]) * ikt,
    );
    // S: s3/2 (S2 - S1) = fx, (S1 + S2)/2 - S3 = fy, l0 (S1 + S2 + S3) = tz.
    let a = fx * INV_S3_2;
    let d = tz * g.inv_l0;
    let p = (2.0 / 3.0) * (fy + d);
    let s3 = d - p;
    // C: l1 (C2 - C1) = tx, l2 (C1 + C2) - l0 C3 = ty, -(C1 + C2 + C3) = fz.
    let e = tx * g.inv_l1;
    let h = -fz;
    let q = (2.0 / 3.0) * (ty * g.inv_l0 + h);
    let c3 = h - q;
    [
        0.5 * (p - a),
        0.5 * (p + a),
        s3,
        0.5 * (q - e),
        0.5 * (q + e),
        c3,
    ]
}

/// sqrt(3)/2 (the rotors' arm direction cosines; the value of `3f64.sqrt() / 2.0`) and its
/// reciprocal, as constants rather than per-vehicle fields.
pub(crate) const S3_2: f64 = 0.866_025_403_784_438_6;
pub(crate) const INV_S3_2: f64 = 1.0 / S3_2;

/// Rotor geometry and coefficients for [`wrench_structured`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// Thrust coefficient k_t (N s^2 / rad^2).
    pub k_t: f64,
    /// Drag-torque coefficient k_d (N m s^2 / rad^2).
    pub k_d: f64,
    /// Arm length l_0 (m).
    pub l0: f64,
    pub(crate) l1: f64,
    pub(crate) l2: f64,
    pub(crate) inv_k_t: f64,
    pub(crate) inv_l0: f64,
    pub(crate) inv_l1: f64,
}

impl Geometry {
    /// The geometry of coefficients k_t, k_d and arm length l0 (derived lengths precomputed).
    pub fn new(k_t: f64, k_d: f64, l0: f64) -> Geometry {
        let l1 = S3_2 * l0;
        Geometry {
            k_t,
            k_d,
            l0,
            l1,
            l2: 0.5 * l0,
            inv_k_t: 1.0 / k_t,
            inv_l0: 1.0 / l0,
            inv_l1: 1.0 / l1,
        }
    }
}

/// sin/cos of the tilts at the start of a step. The RK4 stages move a tilt by at most
/// tilt_rate_max * dt (a few mrad), so their sin/cos follow from the angle-addition formula
/// with a short Taylor series of the increment (truncation < 1e-19 for |d| < 0.02 rad) instead
/// of four libm calls per tilt per step. Larger increments use libm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltTrig {
    pub(crate) alpha0: Vec3,
    pub(crate) sc0: [(f64, f64); 3],
}

impl TiltTrig {
    /// sin/cos of the tilts `alpha` at the start of a step.
    pub fn new(alpha: &Vec3) -> TiltTrig {
        let sc = |a: f64| fmath::sin_cos(a);
        TiltTrig {
            alpha0: *alpha,
            sc0: [sc(alpha[0]), sc(alpha[1]), sc(alpha[2])],
        }
    }

    #[inline(always)]
    fn at(&self, alpha: &Vec3) -> [(f64, f64); 3] {
        let d: Vec3 = std::array::from_fn(|i| alpha[i] - self.alpha0[i]);
        // One test for the three tilts, then straight-line series (d = 0 gives sc0 exactly).
        if !(d[0].abs() < 0.02 && d[1].abs() < 0.02 && d[2].abs() < 0.02) {
            return self.at_far(alpha, &d);
        }
        std::array::from_fn(|i| shifted_sin_cos(self.sc0[i], d[i]))
    }

    /// Some increment is 0.02 rad or more (steps much longer than 1 ms): libm for those.
    #[cold]
    #[inline(never)]
    fn at_far(&self, alpha: &Vec3, d: &Vec3) -> [(f64, f64); 3] {
        std::array::from_fn(|i| {
            if d[i].abs() < 0.02 {
                shifted_sin_cos(self.sc0[i], d[i])
            } else {
                alpha[i].sin_cos()
            }
        })
    }
}

/// (sin, cos)(a + d) from (sin a, cos a) and |d| < 0.02 by the angle-addition formula.
#[inline(always)]
fn shifted_sin_cos((s0, c0): (f64, f64), d: f64) -> (f64, f64) {
    let d2 = d * d;
    // Horner in d^2 with the reciprocal factorials (no divisions: three stages x three tilts x
    // six divisions were a tenth of the step); the terms past the first are below 1e-4 of the
    // result, so the reciprocals' rounding is far below its last bit. cos d - 1 is kept apart
    // and added last, which loses nothing to the 1.
    let sd = d + d * d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 - d2 * (1.0 / 5040.0)));
    let cm = d2 * (-0.5 + d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0)));
    (s0 + (s0 * cm + c0 * sd), c0 + (c0 * cm - s0 * sd))
}

/// 6x6 matrix times vector, m v.
#[inline(always)]
pub fn mat6_vec(m: &[[f64; 6]; 6], v: &[f64; 6]) -> [f64; 6] {
    let mut r = [0.0; 6];
    for (ri, row) in r.iter_mut().zip(m.iter()) {
        *ri = row[0] * v[0]
            + row[1] * v[1]
            + row[2] * v[2]
            + row[3] * v[3]
            + row[4] * v[4]
            + row[5] * v[5];
    }
    r
}

/// d/dt of the plant state: m xi'' = R_b^e F^b + m g e3 + f_ext (5, NED), I w' = T - w x I w,
/// q' = q (x) (0, w)/2, and the actuator states ([`super::actuators`]).
#[inline(always)]
pub fn derivative(
    x: &PlantState,
    k: &PlantConsts,
    cmd: &ActuatorCmd,
    ext: &ExtForce,
    trig: &TiltTrig,
) -> PlantState {
    derivative_sc(x, k, cmd, ext, &trig.at(&x.alpha))
}

/// [`derivative`] with the tilts' (sin, cos) given.
#[inline(always)]
fn derivative_sc(
    x: &PlantState,
    k: &PlantConsts,
    cmd: &ActuatorCmd,
    ext: &ExtForce,
    sc: &[(f64, f64); 3],
) -> PlantState {
    let u = wrench_structured(&k.geometry, &omega_vec(&x.omega, sc));
    // R_b^e from q is independent of the wrench, so it is computed off the critical path and
    // R F costs three latencies; the rotation as q (x) F (x) q* has fewer flops but chains two
    // cross products after F, a longer dependency chain.
    let f_n = mat_vec(&rotation_be_quat(&x.q_nb), [u[0], u[1], u[2]]);
    let a_n = [
        (f_n[0] + ext.base_n[0] - ext.drag * x.v_n[0]) * k.inv_mass,
        (f_n[1] + ext.base_n[1] - ext.drag * x.v_n[1]) * k.inv_mass,
        (f_n[2] + ext.base_n[2] - ext.drag * x.v_n[2]) * k.inv_mass + k.gravity,
    ];
    let w = x.w_b;
    let iw = [
        k.inertia[0] * w[0],
        k.inertia[1] * w[1],
        k.inertia[2] * w[2],
    ];
    let gyro = cross(w, iw);
    let dw = [
        (u[3] - gyro[0]) * k.inv_inertia[0],
        (u[4] - gyro[1]) * k.inv_inertia[1],
        (u[5] - gyro[2]) * k.inv_inertia[2],
    ];
    let [qw, qx, qy, qz] = x.q_nb;
    let dq = [
        0.5 * (-qx * w[0] - qy * w[1] - qz * w[2]),
        0.5 * (qw * w[0] + qy * w[2] - qz * w[1]),
        0.5 * (qw * w[1] + qz * w[0] - qx * w[2]),
        0.5 * (qw * w[2] + qx * w[1] - qy * w[0]),
    ];
    let (dom, dal) = k.actuators.rates(&x.omega, &x.alpha, cmd);
    PlantState {
        p_n: x.v_n,
        v_n: a_n,
        q_nb: dq,
        w_b: dw,
        omega: dom,
        alpha: dal,
    }
}

#[inline(always)]
fn axpy(x: &PlantState, d: &PlantState, h: f64) -> PlantState {
    let v3 = |a: Vec3, b: Vec3| [a[0] + h * b[0], a[1] + h * b[1], a[2] + h * b[2]];
    PlantState {
        p_n: v3(x.p_n, d.p_n),
        v_n: v3(x.v_n, d.v_n),
        q_nb: [
            x.q_nb[0] + h * d.q_nb[0],
            x.q_nb[1] + h * d.q_nb[1],
            x.q_nb[2] + h * d.q_nb[2],
            x.q_nb[3] + h * d.q_nb[3],
        ],
        w_b: v3(x.w_b, d.w_b),
        omega: v3(x.omega, d.omega),
        alpha: v3(x.alpha, d.alpha),
    }
}

/// One classical RK4 step of length `dt`. `ext` gives the external force at t, t+dt/2, t+dt.
/// The quaternion is renormalised afterwards (keeps R orthonormal, deterministic).
///
/// x + dt/6 (k1 + 2 (k2 + k3) + k4), with k1 + 2 (k2 + k3) formed as soon as k3 exists so that
/// fewer stage derivatives are live at once (fewer register spills; same expression, same bits).
/// Not inlined into the vehicle step: on its own it gets all sixteen SSE registers (fewer
/// spills), and the step stays small.
#[inline(never)]
pub fn rk4_step(
    x: &PlantState,
    k: &PlantConsts,
    cmd: &ActuatorCmd,
    ext: &[ExtForce; 3],
    dt: f64,
) -> PlantState {
    let h2 = 0.5 * dt;
    let trig = TiltTrig::new(&x.alpha);
    // Stage 1 is at the step's own tilts: their sin/cos are exactly trig's.
    let k1 = derivative_sc(x, k, cmd, &ext[0], &trig.sc0);
    let k2 = derivative(&axpy(x, &k1, h2), k, cmd, &ext[1], &trig);
    let k3 = derivative(&axpy(x, &k2, h2), k, cmd, &ext[1], &trig);
    let a = |a: f64, b: f64, c: f64| a + 2.0 * (b + c);
    let a3 = |x: Vec3, y: Vec3, z: Vec3| {
        [
            a(x[0], y[0], z[0]),
            a(x[1], y[1], z[1]),
            a(x[2], y[2], z[2]),
        ]
    };
    let acc = PlantState {
        p_n: a3(k1.p_n, k2.p_n, k3.p_n),
        v_n: a3(k1.v_n, k2.v_n, k3.v_n),
        q_nb: std::array::from_fn(|i| a(k1.q_nb[i], k2.q_nb[i], k3.q_nb[i])),
        w_b: a3(k1.w_b, k2.w_b, k3.w_b),
        omega: a3(k1.omega, k2.omega, k3.omega),
        alpha: a3(k1.alpha, k2.alpha, k3.alpha),
    };
    let k4 = derivative(&axpy(x, &k3, dt), k, cmd, &ext[2], &trig);
    let s = dt / 6.0;
    let c3 = |x0: Vec3, a: Vec3, d: Vec3| {
        [
            x0[0] + s * (a[0] + d[0]),
            x0[1] + s * (a[1] + d[1]),
            x0[2] + s * (a[2] + d[2]),
        ]
    };
    let q: Quat = std::array::from_fn(|i| x.q_nb[i] + s * (acc.q_nb[i] + k4.q_nb[i]));
    PlantState {
        p_n: c3(x.p_n, acc.p_n, k4.p_n),
        v_n: c3(x.v_n, acc.v_n, k4.v_n),
        q_nb: quat_normalize(q),
        w_b: c3(x.w_b, acc.w_b, k4.w_b),
        omega: c3(x.omega, acc.omega, k4.omega),
        alpha: c3(x.alpha, acc.alpha, k4.alpha),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quat_matches_rotation_1() {
        let eta = [0.3, -0.2, 0.7];
        let r_be = rotation_be_quat(&quat_from_euler(eta));
        let r_eb = rotation_eb(eta);
        for i in 0..3 {
            for j in 0..3 {
                assert!((r_be[i][j] - r_eb[j][i]).abs() < 1e-15, "{i}{j}");
            }
        }
        let back = euler_from_quat(&quat_from_euler(eta));
        for i in 0..3 {
            assert!((back[i] - eta[i]).abs() < 1e-14);
        }
    }

    #[test]
    fn euler_from_quat_agrees_with_protos_libm_version() {
        // A grid over the whole attitude space short of the poles.
        for i in 0..40 {
            for j in 0..40 {
                let eta = [
                    -3.1 + 0.155 * f64::from(i),
                    -1.55 + 0.0775 * f64::from(j),
                    3.0 - 0.15 * f64::from(i + j) / 2.0,
                ];
                let q = quat_from_euler(eta);
                let a = euler_from_quat(&q);
                let b = proto::attitude::euler_from_unit_quat(q);
                for k in 0..3 {
                    assert!((a[k] - b[k]).abs() < 1e-13, "{eta:?}: {a:?} vs {b:?}");
                }
            }
        }
    }

    #[test]
    fn tilt_trig_matches_libm() {
        let a0 = [0.3, -0.55, 0.0];
        let t = TiltTrig::new(&a0);
        for d in [0.0, 1e-6, -3e-3, 0.0199, -0.0199, 0.05, -0.4] {
            let a = [a0[0] + d, a0[1] - d, a0[2] + 0.5 * d];
            let got = t.at(&a);
            for i in 0..3 {
                let (s, c) = a[i].sin_cos();
                assert!(
                    (got[i].0 - s).abs() < 4e-16 && (got[i].1 - c).abs() < 4e-16,
                    "d {d}: {:?} vs {s} {c}",
                    got[i]
                );
            }
        }
    }

    #[test]
    fn s3_2_constants_are_the_computed_values() {
        assert_eq!(S3_2.to_bits(), (3f64.sqrt() / 2.0).to_bits());
        assert_eq!(INV_S3_2.to_bits(), (1.0 / (3f64.sqrt() / 2.0)).to_bits());
    }

    #[test]
    fn structured_wrench_is_m_omega() {
        let (kt, kd, l0) = (1.081e-5, 1.729e-7, 0.33);
        let m = crate::core::mixer::effectiveness(kt, kd, l0);
        let o = [1.3e4, -2.2e4, 0.7e4, 4.1e5, 3.9e5, 4.4e5];
        let a = mat6_vec(&m, &o);
        let b = wrench_structured(&Geometry::new(kt, kd, l0), &o);
        for i in 0..6 {
            assert!(
                (a[i] - b[i]).abs() < 1e-12 * (1.0 + a[i].abs()),
                "{i}: {} vs {}",
                a[i],
                b[i]
            );
        }
    }

    #[test]
    fn structured_inverse_is_m_inverse() {
        let g = Geometry::new(1.081e-5, 1.729e-7, 0.33);
        let u = [1.2, -0.7, -14.2, 0.05, -0.08, 0.02];
        let o = omega_from_wrench(&g, &u);
        let back = wrench_structured(&g, &o);
        for i in 0..6 {
            assert!(
                (back[i] - u[i]).abs() < 1e-12,
                "{i}: {} vs {}",
                back[i],
                u[i]
            );
        }
    }

    #[test]
    fn wrap() {
        use std::f64::consts::PI;
        assert!((wrap_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-15);
        assert_eq!(wrap_pi(PI), PI);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-15);
        assert_eq!(wrap_pi(0.1), 0.1);
    }
}
