//! M of (4) equals [k_t Psi_t; k_t Psi_d + k_d Psi_t], agrees with the rotor geometry of
//! NI_THEORY §5.4, has det M = 27 k_t^6 l0^3 / 4 (independent of k_d), and M M^-1 = I; the
//! allocation's closed-form M^-1 U equals elimination's.
#![allow(
    clippy::needless_range_loop,
    reason = "matrix indices read like the math"
)]

use sitl::core::mixer::{det6, effectiveness, invert6, mat6_mul};
use sitl::core::{Mixer, VehicleParams};

fn psi_t() -> [[f64; 6]; 3] {
    let s = 3f64.sqrt() / 2.0;
    [
        [-s, s, 0.0, 0.0, 0.0, 0.0],
        [0.5, 0.5, -1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, -1.0, -1.0, -1.0],
    ]
}

fn psi_d(l0: f64) -> [[f64; 6]; 3] {
    let (l1, l2) = (3f64.sqrt() / 2.0 * l0, 0.5 * l0);
    [
        [0.0, 0.0, 0.0, -l1, l1, 0.0],
        [0.0, 0.0, 0.0, l2, l2, -l0],
        [l0, l0, l0, 0.0, 0.0, 0.0],
    ]
}

const CASES: [(f64, f64, f64); 4] = [
    (0.1081e-4, 0.1729e-6, 0.330),
    (2.0e-5, 0.0, 0.25),
    (1.0e-5, 5.0e-6, 0.5),
    (3.0e-6, 1.0e-7, 1.2),
];

#[test]
fn m_is_psi_blocks() {
    for (kt, kd, l0) in CASES {
        let m = effectiveness(kt, kd, l0);
        let (pt, pd) = (psi_t(), psi_d(l0));
        for j in 0..6 {
            for i in 0..3 {
                assert!(
                    (m[i][j] - kt * pt[i][j]).abs() <= 1e-15 * kt,
                    "F row {i} col {j}"
                );
                let want = kt * pd[i][j] + kd * pt[i][j];
                assert!(
                    (m[i + 3][j] - want).abs() <= 1e-15 * kt * l0.max(1.0),
                    "T row {i} col {j}"
                );
            }
        }
    }
}

/// Each rotor i at r_i with thrust vector f_i (tilting about its arm) gives torque
/// r_i x f_i + (k_d/k_t) f_i: column j of M is the wrench of unit Omega_j.
#[test]
fn m_matches_rotor_geometry() {
    let (kt, kd, l0) = CASES[0];
    let s3 = 3f64.sqrt();
    let r = [
        [l0 / 2.0, s3 * l0 / 2.0, 0.0],
        [l0 / 2.0, -s3 * l0 / 2.0, 0.0],
        [-l0, 0.0, 0.0],
    ];
    let m = effectiveness(kt, kd, l0);
    for j in 0..6 {
        let i = j % 3;
        // sin-part: thrust along the tilt direction (perpendicular to the arm, in-plane);
        // cos-part: thrust along -z (up in FRD).
        let f = if j < 3 {
            let pt = psi_t();
            [kt * pt[0][j], kt * pt[1][j], 0.0]
        } else {
            [0.0, 0.0, -kt]
        };
        let ri = r[i];
        let tau = [
            ri[1] * f[2] - ri[2] * f[1] + kd / kt * f[0],
            ri[2] * f[0] - ri[0] * f[2] + kd / kt * f[1],
            ri[0] * f[1] - ri[1] * f[0] + kd / kt * f[2],
        ];
        let col = [f[0], f[1], f[2], tau[0], tau[1], tau[2]];
        for k in 0..6 {
            assert!(
                (m[k][j] - col[k]).abs() < 1e-18,
                "row {k} col {j}: {} vs {}",
                m[k][j],
                col[k]
            );
        }
        // The tilt direction is perpendicular to the arm (rotor tilts about its arm).
        if j < 3 {
            assert!((f[0] * ri[0] + f[1] * ri[1]).abs() < 1e-18);
        }
    }
}

#[test]
fn det_closed_form() {
    for (kt, kd, l0) in CASES {
        let d = det6(&effectiveness(kt, kd, l0));
        let want = 27.0 * kt.powi(6) * l0.powi(3) / 4.0;
        assert!(
            ((d - want) / want).abs() < 1e-9,
            "det {d} vs {want} (k_d = {kd})"
        );
    }
    // Table I: det M = 3.87e-31 (NI_THEORY §5.4).
    let d = det6(&effectiveness(CASES[0].0, CASES[0].1, CASES[0].2));
    assert!((d - 3.87e-31).abs() < 0.01e-31, "{d}");
}

#[test]
fn inverse_is_inverse() {
    for (kt, kd, l0) in CASES {
        let m = effectiveness(kt, kd, l0);
        let mi = invert6(&m).expect("M is invertible (Remark 1)");
        for prod in [mat6_mul(&m, &mi), mat6_mul(&mi, &m)] {
            for i in 0..6 {
                for j in 0..6 {
                    let want = if i == j { 1.0 } else { 0.0 };
                    assert!(
                        (prod[i][j] - want).abs() < 1e-12,
                        "({i},{j}) = {}",
                        prod[i][j]
                    );
                }
            }
        }
    }
    // Remark 1 at the boundary: l0 = 0 makes M singular.
    assert!(invert6(&effectiveness(1e-5, 1e-7, 0.0)).is_none());
}

#[test]
fn closed_form_inverse_matches_elimination() {
    for (kt, kd, l0) in CASES {
        let p = VehicleParams {
            k_t: kt,
            k_d: kd,
            l0,
            ..VehicleParams::default()
        };
        let mx = Mixer::new(&p).unwrap();
        let mi = invert6(&effectiveness(kt, kd, l0)).unwrap();
        for u in [
            [0.0, 0.0, -14.2, 0.0, 0.0, 0.0],
            [3.0, -2.0, -20.0, 0.4, -0.3, 0.2],
            [-1.0, 5.0, 4.0, -0.1, 0.0, 1.0],
        ] {
            let a = mx.omega_of(&u);
            let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            for i in 0..6 {
                let b: f64 = (0..6).map(|j| mi[i][j] * u[j]).sum();
                assert!((a[i] - b).abs() < 1e-12 * scale, "{i}: {} vs {b}", a[i]);
            }
        }
    }
}
