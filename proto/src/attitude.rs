//! Attitude conversions both sides of the link use: ZYX Euler angles (phi, theta, psi) =
//! (roll, pitch, yaw) <-> the body->NED quaternion (w, x, y, z) MAVLink carries, and the paper's
//! Euler-rate matrix Gamma of (2) (eta' = Gamma(eta) w_b, (6)) with its inverse.
//!
//! Plain arrays, no linear-algebra crate. The names follow the paper: [`gamma`] maps body rates
//! to Euler-angle rates, [`gamma_inv`] ("W" in PX4/MAVLink texts) maps Euler rates to body rates.
//!
//! ```
//! use proto::attitude::{euler_from_quat, quat_from_euler};
//! let e = [0.1, -0.2, 3.0];
//! let back = euler_from_quat(quat_from_euler(e)).unwrap();
//! assert!((0..3).all(|k| (back[k] - e[k]).abs() < 1e-12));
//! ```

/// Body->NED quaternion (w, x, y, z) of ZYX Euler angles [phi, theta, psi]: q = q_z(psi)
/// q_y(theta) q_x(phi), the rotation R_b^e = (R_e^b)^T of (1).
#[inline]
pub fn quat_from_euler(euler: [f64; 3]) -> [f64; 4] {
    let (sf, cf) = (0.5 * euler[0]).sin_cos();
    let (st, ct) = (0.5 * euler[1]).sin_cos();
    let (sp, cp) = (0.5 * euler[2]).sin_cos();
    [
        cf * ct * cp + sf * st * sp,
        sf * ct * cp - cf * st * sp,
        cf * st * cp + sf * ct * sp,
        cf * ct * sp - sf * st * cp,
    ]
}

/// ZYX Euler angles [phi, theta, psi] of a unit quaternion, taken as given (no normalisation;
/// theta's sine is clamped to [-1, 1] so rounding at the poles cannot give NaN). phi and psi
/// are in (-pi, pi], theta in [-pi/2, pi/2].
#[inline]
pub fn euler_from_unit_quat(q: [f64; 4]) -> [f64; 3] {
    let [w, x, y, z] = q;
    let phi = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let theta = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let psi = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    [phi, theta, psi]
}

/// ZYX Euler angles of any non-zero quaternion (normalised first); `None` for a (near-)zero or
/// NaN quaternion, which names no attitude (a setpoint carrying one is refused).
pub fn euler_from_quat(q: [f64; 4]) -> Option<[f64; 3]> {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n.is_nan() || n <= 1e-6 {
        return None;
    }
    Some(euler_from_unit_quat([
        q[0] / n,
        q[1] / n,
        q[2] / n,
        q[3] / n,
    ]))
}

/// Gamma(eta) of (2): eta' = Gamma w_b (6). Singular at theta = +-pi/2 (entries grow as
/// sec theta).
#[inline]
pub fn gamma(euler: [f64; 3]) -> [[f64; 3]; 3] {
    let (sf, cf) = euler[0].sin_cos();
    let (st, ct) = euler[1].sin_cos();
    let tt = st / ct;
    [
        [1.0, sf * tt, cf * tt],
        [0.0, cf, -sf],
        [0.0, sf / ct, cf / ct],
    ]
}

/// Gamma^-1(eta): w_b = Gamma^-1 eta'. Defined at every attitude (it loses rank at theta =
/// +-pi/2, where yaw and roll rates act about one axis).
#[inline]
pub fn gamma_inv(euler: [f64; 3]) -> [[f64; 3]; 3] {
    let (sf, cf) = euler[0].sin_cos();
    let (st, ct) = euler[1].sin_cos();
    [[1.0, 0.0, -st], [0.0, cf, sf * ct], [0.0, -sf, cf * ct]]
}

/// Euler-angle rates of body rates `w_b` (p, q, r) at attitude `euler`: Gamma w_b of (6), with
/// cos theta floored at 1e-3 so a vehicle passing through the pole gets large, finite rates.
#[inline]
pub fn euler_rates(euler: [f64; 3], w_b: [f64; 3]) -> [f64; 3] {
    let (sf, cf) = euler[0].sin_cos();
    let ct = euler[1].cos().max(1e-3);
    let tt = euler[1].sin() / ct;
    [
        w_b[0] + sf * tt * w_b[1] + cf * tt * w_b[2],
        cf * w_b[1] - sf * w_b[2],
        (sf * w_b[1] + cf * w_b[2]) / ct,
    ]
}

/// Body rates (p, q, r) of Euler-angle rates `eta_dot` at attitude `euler`: Gamma^-1 eta'.
#[inline]
pub fn body_rates(euler: [f64; 3], eta_dot: [f64; 3]) -> [f64; 3] {
    let (sf, cf) = euler[0].sin_cos();
    let (st, ct) = euler[1].sin_cos();
    [
        eta_dot[0] - st * eta_dot[2],
        cf * eta_dot[1] + sf * ct * eta_dot[2],
        -sf * eta_dot[1] + cf * ct * eta_dot[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    fn mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
        let mut m = [[0.0; 3]; 3];
        for (i, row) in m.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        m
    }

    /// R_b^e of a quaternion (the standard closed form), to compare with (1) transposed.
    fn r_be_of_quat(q: [f64; 4]) -> [[f64; 3]; 3] {
        let [w, x, y, z] = q;
        [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - w * z),
                2.0 * (x * z + w * y),
            ],
            [
                2.0 * (x * y + w * z),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - w * x),
            ],
            [
                2.0 * (x * z - w * y),
                2.0 * (y * z + w * x),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ]
    }

    /// R_e^b of (1) with the (2,2) entry corrected (NI_THEORY §5.1).
    fn r_eb(e: [f64; 3]) -> [[f64; 3]; 3] {
        let (sf, cf) = e[0].sin_cos();
        let (st, ct) = e[1].sin_cos();
        let (sp, cp) = e[2].sin_cos();
        [
            [ct * cp, ct * sp, -st],
            [sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct],
            [cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct],
        ]
    }

    #[test]
    fn single_axis_closed_forms() {
        let h = 0.5f64.sqrt();
        assert!(close(
            &quat_from_euler([0.0; 3]),
            &[1.0, 0.0, 0.0, 0.0],
            0.0
        ));
        // A rotation by a about one axis is (cos a/2, sin a/2 * axis).
        assert!(close(
            &quat_from_euler([FRAC_PI_2, 0.0, 0.0]),
            &[h, h, 0.0, 0.0],
            1e-15
        ));
        assert!(close(
            &quat_from_euler([0.0, FRAC_PI_2, 0.0]),
            &[h, 0.0, h, 0.0],
            1e-15
        ));
        assert!(close(
            &quat_from_euler([0.0, 0.0, FRAC_PI_2]),
            &[h, 0.0, 0.0, h],
            1e-15
        ));
        assert!(close(
            &quat_from_euler([0.0, 0.0, PI]),
            &[0.0, 0.0, 0.0, 1.0],
            1e-15
        ));
        assert!(close(
            &euler_from_unit_quat([h, 0.0, 0.0, h]),
            &[0.0, 0.0, FRAC_PI_2],
            1e-15
        ));
        assert!(close(
            &euler_from_unit_quat([0.0, 1.0, 0.0, 0.0]),
            &[PI, 0.0, 0.0],
            1e-15
        ));
    }

    #[test]
    fn quaternion_is_the_transpose_of_rotation_1() {
        for e in [
            [0.3, -0.4, 2.0],
            [-1.2, 0.7, -2.9],
            [0.0, 1.5, 0.1],
            [3.0, -0.1, -0.5],
        ] {
            let q = quat_from_euler(e);
            let norm: f64 = q.iter().map(|v| v * v).sum();
            assert!((norm - 1.0).abs() < 1e-14);
            let a = r_be_of_quat(q);
            let b = r_eb(e);
            for i in 0..3 {
                for j in 0..3 {
                    assert!((a[i][j] - b[j][i]).abs() < 1e-14, "{e:?} [{i}][{j}]");
                }
            }
        }
    }

    #[test]
    fn euler_round_trip_and_normalisation() {
        for e in [
            [0.1, -0.2, 3.0],
            [-3.0, 1.4, -3.1],
            [0.0, 0.0, 0.0],
            [1.0, -1.5, 0.5],
        ] {
            let q = quat_from_euler(e);
            assert!(close(&euler_from_unit_quat(q), &e, 1e-12), "{e:?}");
            let scaled = q.map(|v| 7.5 * v);
            assert!(close(&euler_from_quat(scaled).unwrap(), &e, 1e-12), "{e:?}");
            // -q is the same attitude.
            assert!(
                close(&euler_from_quat(q.map(|v| -v)).unwrap(), &e, 1e-12),
                "{e:?}"
            );
        }
        assert_eq!(euler_from_quat([0.0; 4]), None);
        assert_eq!(euler_from_quat([1e-7, 0.0, 0.0, 0.0]), None);
        assert_eq!(euler_from_quat([f64::NAN, 0.0, 0.0, 1.0]), None);
        // A pole: theta's sine rounds past 1 without the clamp.
        let p = euler_from_unit_quat([0.5f64.sqrt() * (1.0 + 1e-15), 0.0, 0.5f64.sqrt(), 0.0]);
        assert!(p.iter().all(|v| v.is_finite()) && (p[1] - FRAC_PI_2).abs() < 1e-7);
    }

    #[test]
    fn gamma_times_its_inverse_is_identity() {
        for e in [
            [0.3, -0.4, 2.0],
            [-1.2, 1.1, 0.0],
            [FRAC_PI_4, -FRAC_PI_4, 1.0],
        ] {
            let m = mul(&gamma(e), &gamma_inv(e));
            let n = mul(&gamma_inv(e), &gamma(e));
            for i in 0..3 {
                for j in 0..3 {
                    let id = if i == j { 1.0 } else { 0.0 };
                    assert!((m[i][j] - id).abs() < 1e-12 && (n[i][j] - id).abs() < 1e-12);
                }
            }
        }
        // Level: both are the identity; yaw never enters.
        assert_eq!(
            gamma([0.0, 0.0, 1.3]),
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        );
        assert_eq!(gamma_inv([0.0, 0.0, -2.0])[2], [0.0, 0.0, 1.0]);
    }

    #[test]
    fn rates_are_the_matrices_applied() {
        let e = [0.4, -0.6, 1.0];
        let w = [0.3, -0.2, 0.5];
        let g = gamma(e);
        let want: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|k| g[i][k] * w[k]).sum())
            .collect();
        assert!(close(&euler_rates(e, w), &want, 1e-14));
        let gi = gamma_inv(e);
        let want: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|k| gi[i][k] * w[k]).sum())
            .collect();
        assert!(close(&body_rates(e, w), &want, 1e-14));
        assert!(close(&body_rates(e, euler_rates(e, w)), &w, 1e-12));
        // Pure yaw rate at roll phi, pitch 0: body rates (0, sin phi, cos phi) * psi'.
        let b = body_rates([0.5, 0.0, 0.0], [0.0, 0.0, 2.0]);
        assert!(close(
            &b,
            &[0.0, 2.0 * 0.5f64.sin(), 2.0 * 0.5f64.cos()],
            1e-15
        ));
        // At the pole the floored cosine keeps the rates finite.
        assert!(euler_rates([0.0, FRAC_PI_2, 0.0], [0.0, 1.0, 1.0])
            .iter()
            .all(|v| v.is_finite()));
    }

    #[test]
    fn euler_rates_match_a_finite_difference() {
        // Rotate by w_b over a short dt in the body frame and compare the Euler-angle change.
        let e = [0.2, 0.3, -0.7];
        let w = [0.4, -0.3, 0.8];
        let dt = 1e-6;
        let q = quat_from_euler(e);
        let h = 0.5 * dt;
        let dq = [1.0, w[0] * h, w[1] * h, w[2] * h];
        // q * dq (Hamilton product, body-frame increment).
        let [a0, a1, a2, a3] = q;
        let [b0, b1, b2, b3] = dq;
        let q2 = [
            a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
        ];
        let e2 = euler_from_quat(q2).unwrap();
        let fd: Vec<f64> = (0..3).map(|k| (e2[k] - e[k]) / dt).collect();
        assert!(close(&euler_rates(e, w), &fd, 1e-5), "{fd:?}");
    }
}
