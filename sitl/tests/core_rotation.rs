//! R_e^b(eta) of (1) with the corrected (2,2) entry is orthonormal with det +1 for random angles
//! and equals (R_z R_y R_x)^T; Gamma of (2) matches a finite difference of the Euler angles.
#![allow(
    clippy::needless_range_loop,
    reason = "matrix indices read like the math"
)]

mod core_common;
use core_common::Rng;
use sitl::core::model::{
    euler_from_quat, euler_rate_matrix, mat_mul, mat_vec, quat_from_euler, rotation_be_quat,
    rotation_eb, transpose,
};

fn det3(m: &[[f64; 3]; 3]) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

#[test]
fn rotation_is_orthonormal() {
    let mut rng = Rng(42);
    for _ in 0..1000 {
        let eta = [
            rng.uniform(-3.1, 3.1),
            rng.uniform(-1.5, 1.5),
            rng.uniform(-3.1, 3.1),
        ];
        let r = rotation_eb(eta);
        let rrt = mat_mul(&r, &transpose(&r));
        for i in 0..3 {
            for j in 0..3 {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((rrt[i][j] - want).abs() < 1e-14, "{eta:?} ({i},{j})");
            }
        }
        assert!((det3(&r) - 1.0).abs() < 1e-14);
        // Elementary rotations: R_b^e = R_z(psi) R_y(theta) R_x(phi).
        let (sf, cf) = eta[0].sin_cos();
        let (st, ct) = eta[1].sin_cos();
        let (sp, cp) = eta[2].sin_cos();
        let rx = [[1.0, 0.0, 0.0], [0.0, cf, -sf], [0.0, sf, cf]];
        let ry = [[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]];
        let rz = [[cp, -sp, 0.0], [sp, cp, 0.0], [0.0, 0.0, 1.0]];
        let r_be = mat_mul(&rz, &mat_mul(&ry, &rx));
        let q_be = rotation_be_quat(&quat_from_euler(eta));
        for i in 0..3 {
            for j in 0..3 {
                assert!((r_be[i][j] - r[j][i]).abs() < 1e-14);
                assert!((q_be[i][j] - r[j][i]).abs() < 1e-14);
            }
        }
    }
}

/// The entry as printed in (1), s_phi s_theta s_psi + c_phi s_psi, is not orthogonal at the
/// sample point of NI_THEORY §5.1 (|R R^T - I| = 0.19): the corrected entry is what we use.
#[test]
fn printed_entry_would_fail() {
    let eta = [0.3, -0.2, 0.7];
    let mut r = rotation_eb(eta);
    let (sf, cf) = eta[0].sin_cos();
    let st = eta[1].sin();
    let sp = eta[2].sin();
    r[1][1] = sf * st * sp + cf * sp;
    let rrt = mat_mul(&r, &transpose(&r));
    let mut fro: f64 = 0.0;
    for i in 0..3 {
        for j in 0..3 {
            fro += (rrt[i][j] - if i == j { 1.0 } else { 0.0 }).powi(2);
        }
    }
    assert!((fro.sqrt() - 0.19).abs() < 0.01, "{}", fro.sqrt());
}

/// Rotate by body rate w for +-h (exact quaternion exponential) and difference the angles.
#[test]
fn euler_rates_match_finite_difference() {
    let mut rng = Rng(7);
    let h = 1e-6;
    for _ in 0..500 {
        let eta = [
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.2, 1.2),
            rng.uniform(-3.0, 3.0),
        ];
        let w = [
            rng.uniform(-2.0, 2.0),
            rng.uniform(-2.0, 2.0),
            rng.uniform(-2.0, 2.0),
        ];
        let q = quat_from_euler(eta);
        let turn = |sign: f64| {
            let n = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
            let (s, c) = (0.5 * n * h * sign).sin_cos();
            let d = [c, s * w[0] / n, s * w[1] / n, s * w[2] / n];
            // q (x) d: body-frame increment.
            let qq = [
                q[0] * d[0] - q[1] * d[1] - q[2] * d[2] - q[3] * d[3],
                q[0] * d[1] + q[1] * d[0] + q[2] * d[3] - q[3] * d[2],
                q[0] * d[2] - q[1] * d[3] + q[2] * d[0] + q[3] * d[1],
                q[0] * d[3] + q[1] * d[2] - q[2] * d[1] + q[3] * d[0],
            ];
            euler_from_quat(&qq)
        };
        let (ep, em) = (turn(1.0), turn(-1.0));
        let fd: Vec<f64> = (0..3)
            .map(|i| {
                let mut d = ep[i] - em[i];
                if d > std::f64::consts::PI {
                    d -= std::f64::consts::TAU;
                } else if d < -std::f64::consts::PI {
                    d += std::f64::consts::TAU;
                }
                d / (2.0 * h)
            })
            .collect();
        let g = mat_vec(&euler_rate_matrix(eta), w);
        for i in 0..3 {
            assert!(
                (fd[i] - g[i]).abs() < 1e-6 * (1.0 + g[i].abs()),
                "{eta:?} {w:?}: {fd:?} vs {g:?}"
            );
        }
    }
}
