//! Setpoint translation: type_mask bits to `Option`s (MAVSDK's masks), frames 1 and 8 only, a
//! non-finite value in any used field rejects the whole setpoint while NaN in ignored fields is
//! fine, partial masks and force setpoints are refused, quaternions are normalised within 10 %.

mod common;

use common::{encode, one};
use proto::*;

const US: u8 = 1;

/// A SET_POSITION_TARGET_LOCAL_NED built bytewise so any mask/value combination can be sent.
fn raw_position(mask: u16, frame: u8, vals: [f32; 11]) -> Vec<u8> {
    let mut p = vec![0u8; 53];
    for (k, v) in vals.iter().enumerate() {
        p[4 + 4 * k..8 + 4 * k].copy_from_slice(&v.to_le_bytes());
    }
    p[48..50].copy_from_slice(&mask.to_le_bytes());
    p[50] = US;
    p[51] = 1;
    p[52] = frame;
    let mut e = Encoder::new(255, 190);
    let mut out = Vec::new();
    e.encode_payload(84, &p, &mut out);
    out
}

fn pos(mask: u16, frame: u8, vals: [f32; 11]) -> Result<(SetpointFrame, PositionTarget), Rejected> {
    match translate(&one(&raw_position(mask, frame, vals)), US)? {
        Inbound::PositionTarget { frame, target, .. } => Ok((frame, target)),
        other => panic!("{other:?}"),
    }
}

const V: [f32; 11] = [1.0, 2.0, -3.0, 0.5, 0.25, -0.5, 0.125, 0.0, 0.0, 1.5, 0.0];
const NAN: f32 = f32::NAN;

#[test]
fn mavsdk_masks() {
    // set_position_ned
    let (_, t) = pos(2552, 1, V).unwrap();
    assert_eq!(
        t,
        PositionTarget {
            position: Some([1.0, 2.0, -3.0]),
            velocity: None,
            acceleration: None,
            yaw: Some(1.5),
            yaw_rate: None
        }
    );
    // set_velocity_ned
    let (_, t) = pos(2503, 1, V).unwrap();
    assert_eq!(
        (t.position, t.velocity, t.acceleration, t.yaw),
        (None, Some([0.5, 0.25, -0.5]), None, Some(1.5))
    );
    // set_position_velocity_ned
    let (_, t) = pos(2496, 1, V).unwrap();
    assert!(t.position.is_some() && t.velocity.is_some() && t.acceleration.is_none());
    // set_position_velocity_acceleration_ned
    let (_, t) = pos(2048, 1, V).unwrap();
    assert_eq!(t.acceleration, Some([0.125, 0.0, 0.0]));
    assert_eq!(t.yaw_rate, None);
    // set_acceleration_ned: ignore pos, V, yaw, yaw_rate
    let (_, t) = pos(3135, 1, V).unwrap();
    assert_eq!(
        t,
        PositionTarget {
            acceleration: Some([0.125, 0.0, 0.0]),
            ..PositionTarget::default()
        }
    );
    // set_velocity_body (BODY_NED, mask 1479: uses V and yaw_rate)
    let (f, t) = pos(1479, 8, V).unwrap();
    assert_eq!(f, SetpointFrame::BodyNed);
    assert_eq!(
        (t.position, t.velocity, t.yaw, t.yaw_rate),
        (None, Some([0.5, 0.25, -0.5]), None, Some(0.0))
    );
}

#[test]
fn body_ned_ignores_position() {
    // Everything marked used, but PX4 drops position in BODY_NED; a position-only one is empty.
    let (f, t) = pos(0, 8, V).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(f, SetpointFrame::BodyNed);
    assert_eq!((t.position, t.velocity), (None, Some([0.5, 0.25, -0.5])));
    assert!(matches!(
        pos(2552 | 1024, 8, V),
        Err(Rejected::Unsupported(_))
    ));
}

#[test]
fn other_frames_rejected() {
    for frame in [0u8, 7, 9, 5, 255] {
        assert_eq!(pos(2552, frame, V), Err(Rejected::UnsupportedFrame(frame)));
    }
}

#[test]
fn nan_in_used_field_rejects_whole_setpoint() {
    let names = [
        "x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz", "yaw", "yaw_rate",
    ];
    for k in 0..11 {
        let mut v = V;
        v[k] = NAN;
        // Everything used: each NaN is named.
        assert_eq!(pos(0, 1, v), Err(Rejected::NonFinite { field: names[k] }));
        let mut v = V;
        v[k] = f32::INFINITY;
        assert_eq!(pos(0, 1, v), Err(Rejected::NonFinite { field: names[k] }));
    }
    // NaN where the mask says "ignore" is fine (MAVSDK may fill ignored fields with NaN).
    let v = [1.0, 2.0, 3.0, NAN, NAN, NAN, NAN, NAN, NAN, 0.0, NAN];
    assert!(pos(2552, 1, v).is_ok());
}

#[test]
fn partial_force_and_empty_masks_refused() {
    // Ignore only z: a partial position group.
    assert!(matches!(
        pos(4 | 0xFF8, 1, V),
        Err(Rejected::Unsupported(_))
    ));
    // FORCE_SET with acceleration used.
    assert!(matches!(
        pos(512 | 0b111_111 | 1024 | 2048, 1, V),
        Err(Rejected::Unsupported(_))
    ));
    // Everything ignored (PX4 logs "invalid").
    assert!(matches!(
        pos(0xDFF | 0x0200, 1, V),
        Err(Rejected::Unsupported(_))
    ));
}

fn raw_attitude(
    mask: u8,
    q: [f32; 4],
    rates: [f32; 3],
    thrust: f32,
    tb: [f32; 3],
) -> Result<AttitudeTarget, Rejected> {
    let mut p = vec![0u8; 51];
    for (k, v) in q
        .iter()
        .chain(rates.iter())
        .chain(std::iter::once(&thrust))
        .enumerate()
    {
        p[4 + 4 * k..8 + 4 * k].copy_from_slice(&v.to_le_bytes());
    }
    p[36] = US;
    p[37] = 1;
    p[38] = mask;
    for (k, v) in tb.iter().enumerate() {
        p[39 + 4 * k..43 + 4 * k].copy_from_slice(&v.to_le_bytes());
    }
    let mut e = Encoder::new(255, 190);
    let mut out = Vec::new();
    e.encode_payload(82, &p, &mut out);
    match translate(&one(&out), US)? {
        Inbound::AttitudeTarget { target, .. } => Ok(target),
        other => panic!("{other:?}"),
    }
}

#[test]
fn attitude_masks() {
    let q = [1.0, 0.0, 0.0, 0.0];
    let w = [0.5, -0.5, 0.25];
    let tb = [0.25, 0.0, -0.5];
    // MAVSDK set_attitude: 7 (ignore rates): q + scalar thrust.
    assert_eq!(
        raw_attitude(7, q, w, 0.5, tb),
        Ok(AttitudeTarget {
            q: Some([1.0, 0.0, 0.0, 0.0]),
            body_rates: None,
            thrust: Some(0.5),
            thrust_body: None
        })
    );
    // MAVSDK set_attitude_rate: 128 (ignore attitude).
    assert_eq!(
        raw_attitude(128, q, w, 0.5, tb),
        Ok(AttitudeTarget {
            q: None,
            body_rates: Some([0.5, -0.5, 0.25]),
            thrust: Some(0.5),
            thrust_body: None
        })
    );
    // 3D body thrust (bit 32) replaces the scalar.
    assert_eq!(
        raw_attitude(32 | 7, q, w, 0.5, tb),
        Ok(AttitudeTarget {
            q: Some(q.map(f64::from)),
            body_rates: None,
            thrust: None,
            thrust_body: Some([0.25, 0.0, -0.5])
        })
    );
    // Throttle ignored.
    assert_eq!(raw_attitude(64 | 7, q, w, 0.5, tb).unwrap().thrust, None);
    // NaN in an ignored group is fine; in a used one it rejects.
    assert!(raw_attitude(7, q, [NAN; 3], 0.5, [NAN; 3]).is_ok());
    assert_eq!(
        raw_attitude(7, [1.0, NAN, 0.0, 0.0], w, 0.5, tb),
        Err(Rejected::NonFinite { field: "q[1]" })
    );
    assert_eq!(
        raw_attitude(128, q, [0.0, NAN, 0.0], 0.5, tb),
        Err(Rejected::NonFinite {
            field: "body_pitch_rate"
        })
    );
    assert_eq!(
        raw_attitude(7, q, w, NAN, tb),
        Err(Rejected::NonFinite { field: "thrust" })
    );
    assert_eq!(
        raw_attitude(32 | 7, q, w, NAN, [0.0, 0.0, NAN]),
        Err(Rejected::NonFinite {
            field: "thrust_body[2]"
        })
    );
    // Partial rate mask, nothing used.
    assert!(matches!(
        raw_attitude(1 | 128, q, w, 0.5, tb),
        Err(Rejected::Unsupported(_))
    ));
    assert!(matches!(
        raw_attitude(7 | 64 | 128, q, w, 0.5, tb),
        Err(Rejected::Unsupported(_))
    ));
}

#[test]
fn quaternion_norm_and_thrust_bounds() {
    let w = [0.0; 3];
    // Within 10 %: normalised.
    let t = raw_attitude(7, [1.09, 0.0, 0.0, 0.0], w, 0.5, [0.0; 3]).unwrap();
    assert!((t.q.unwrap()[0] - 1.0).abs() < 1e-12);
    // Just outside: rejected with the norm.
    assert!(matches!(
        raw_attitude(7, [1.11, 0.0, 0.0, 0.0], w, 0.5, [0.0; 3]),
        Err(Rejected::OutOfRange {
            field: "q (norm)",
            ..
        })
    ));
    assert!(matches!(
        raw_attitude(7, [0.0; 4], w, 0.5, [0.0; 3]),
        Err(Rejected::OutOfRange { .. })
    ));
    // Thrust in [-1, 1] at the boundary, rejected beyond.
    assert!(raw_attitude(7, [1.0, 0.0, 0.0, 0.0], w, 1.0, [0.0; 3]).is_ok());
    assert!(matches!(
        raw_attitude(7, [1.0, 0.0, 0.0, 0.0], w, 1.001, [0.0; 3]),
        Err(Rejected::OutOfRange {
            field: "thrust",
            ..
        })
    ));
    assert!(matches!(
        raw_attitude(32 | 7, [1.0, 0.0, 0.0, 0.0], w, 0.0, [0.0, -1.01, 0.0]),
        Err(Rejected::OutOfRange {
            field: "thrust_body",
            ..
        })
    ));
}

#[test]
fn setpoints_for_others_are_not_ours() {
    let m = Outbound::SetPositionTargetLocalNed {
        time_boot_ms: 0,
        target: Target {
            system: US + 1,
            component: 1,
        },
        frame: SetpointFrame::LocalNed,
        setpoint: PositionTarget {
            position: Some([0.0; 3]),
            ..PositionTarget::default()
        },
    };
    assert_eq!(
        translate(&one(&encode(255, 190, &m)), US),
        Err(Rejected::NotForUs)
    );
}
