//! ESTIMATOR_STATUS and HIL_STATE_QUATERNION encode to frames the `mavlink` crate accepts and
//! decodes to the fields meant (units of the spec), and our own telemetry decoder reads them back.

mod common;

use common::{encode, one, oracle};
use mavlink::dialects::common::MavMessage as M;
use proto::*;

fn dec(msg: &Outbound) -> M {
    let bytes = encode(7, 1, msg);
    let mut v = oracle(&bytes);
    assert_eq!(v.len(), 1, "crate rejected {msg:?}: {bytes:02x?}");
    v.pop().unwrap().1
}

#[test]
fn estimator_status_fields() {
    let e = EstimatorStatusMsg {
        time_usec: 123_456_789,
        flags: estimator_flags::ATTITUDE | estimator_flags::POS_HORIZ_REL,
        vel_ratio: 0.25,
        pos_horiz_ratio: 0.5,
        pos_vert_ratio: 0.75,
        mag_ratio: 0.125,
        hagl_ratio: 0.0,
        tas_ratio: 0.0,
        pos_horiz_accuracy: 0.001,
        pos_vert_accuracy: 0.002,
    };
    let M::ESTIMATOR_STATUS(d) = dec(&Outbound::EstimatorStatus(e)) else {
        panic!()
    };
    assert_eq!(d.time_usec, 123_456_789);
    assert_eq!(
        (
            d.vel_ratio,
            d.pos_horiz_ratio,
            d.pos_vert_ratio,
            d.mag_ratio
        ),
        (0.25, 0.5, 0.75, 0.125)
    );
    assert_eq!((d.pos_horiz_accuracy, d.pos_vert_accuracy), (0.001, 0.002));
    assert_eq!(d.flags.bits(), 1 | 8);
    let f = one(&encode(7, 1, &Outbound::EstimatorStatus(e)));
    let Some(TelemetryMsg::EstimatorStatus(back)) = translate_telemetry(&f) else {
        panic!()
    };
    assert_eq!(back.flags, e.flags);
    assert_eq!(back.pos_vert_ratio, 0.75);
}

#[test]
fn hil_state_quaternion_fields() {
    let h = HilStateQuaternion {
        time_usec: 42,
        q_nb: [0.5, 0.5, -0.5, 0.5],
        w_b: [0.125, -0.25, 1.0],
        lat_deg: 47.397_742_1,
        lon_deg: 8.545_594_4,
        alt_m: 490.123,
        v_n: [1.23, -0.5, 0.07],
        acc_b: [0.0, 0.0, -9.80665],
    };
    let M::HIL_STATE_QUATERNION(d) = dec(&Outbound::HilStateQuaternion(h)) else {
        panic!()
    };
    assert_eq!(d.attitude_quaternion, [0.5, 0.5, -0.5, 0.5]);
    assert_eq!((d.rollspeed, d.pitchspeed, d.yawspeed), (0.125, -0.25, 1.0));
    assert_eq!((d.lat, d.lon, d.alt), (473_977_421, 85_455_944, 490_123));
    assert_eq!((d.vx, d.vy, d.vz), (123, -50, 7));
    assert_eq!((d.xacc, d.yacc, d.zacc), (0, 0, -1000));
    assert_eq!(d.true_airspeed, 133);
    let Some(TelemetryMsg::HilStateQuaternion(back)) =
        translate_telemetry(&one(&encode(7, 1, &Outbound::HilStateQuaternion(h))))
    else {
        panic!()
    };
    assert!((back.lat_deg - h.lat_deg).abs() < 1e-7 && (back.alt_m - h.alt_m).abs() < 1e-3);
    assert_eq!(back.v_n, [1.23, -0.5, 0.07]);
}
