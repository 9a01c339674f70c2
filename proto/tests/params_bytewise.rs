//! Parameters travel PX4-style: INT32 bytewise in the float field (never converted), REAL32 as
//! is; 16-character names carry no NUL; smaller integer types are accepted bytewise on PARAM_SET.

mod common;

use common::{encode, one};
use proto::*;

#[test]
fn int32_is_bytewise_on_the_wire() {
    for i in [0i32, 1, 4, -1, 15, i32::MIN, i32::MAX, 0x7F80_0001] {
        let bytes = encode(
            1,
            1,
            &Outbound::ParamValue {
                name: "MAV_TYPE".into(),
                value: ParamValue::Int32(i),
                count: 1,
                index: 0,
            },
        );
        // param_value is the first 4 payload bytes: the integer's own little-endian bytes
        // (the payload may be truncated of trailing zeros, so pad).
        let mut v = bytes[10..14.min(bytes.len() - 2)].to_vec();
        v.resize(4, 0);
        if bytes[1] >= 4 {
            assert_eq!(v, i.to_le_bytes(), "{i}");
        }
        let TelemetryMsg::ParamValue { value, .. } = translate_telemetry(&one(&bytes)).unwrap()
        else {
            panic!()
        };
        assert_eq!(value, ParamValue::Int32(i));
    }
    // 4 as a float would be 0x40800000; bytewise it is the denormal 0x00000004.
    assert_eq!(ParamValue::Int32(4).to_wire(), (f32::from_bits(4), 6));
    assert_eq!(ParamValue::Real32(4.0).to_wire(), (4.0, 9));
    assert_eq!(
        ParamValue::from_wire(f32::from_bits(4), 6),
        Some(ParamValue::Int32(4))
    );
    assert_eq!(ParamValue::from_wire(1.0, 10), None);
}

#[test]
fn sixteen_char_names_have_no_terminator() {
    let name = "ABCDEFGHIJKLMNOP";
    let bytes = encode(
        1,
        1,
        &Outbound::ParamValue {
            name: name.into(),
            value: ParamValue::Real32(1.0),
            count: 1,
            index: 0,
        },
    );
    assert_eq!(&bytes[10 + 8..10 + 24], name.as_bytes());
    let TelemetryMsg::ParamValue { name: n, .. } = translate_telemetry(&one(&bytes)).unwrap()
    else {
        panic!()
    };
    assert_eq!(n, name);
}

fn param_set(value: f32, ty: u8, id: &[u8]) -> Result<Inbound, Rejected> {
    let mut p = vec![0u8; 23];
    p[0..4].copy_from_slice(&value.to_le_bytes());
    p[4] = 1;
    p[5] = 1;
    p[6..6 + id.len()].copy_from_slice(id);
    p[22] = ty;
    let mut e = Encoder::new(255, 190);
    let mut out = Vec::new();
    e.encode_payload(23, &p, &mut out);
    translate(&one(&out), 1)
}

#[test]
fn param_set_types() {
    let v = |r: Result<Inbound, Rejected>| match r {
        Ok(Inbound::ParamSet { value, .. }) => value,
        other => panic!("{other:?}"),
    };
    assert_eq!(
        v(param_set(f32::from_bits(4), 6, b"COM_OBL_RC_ACT")),
        ParamValue::Int32(4)
    );
    assert_eq!(
        v(param_set(f32::from_bits(0xFFFF_FFFF), 6, b"X")),
        ParamValue::Int32(-1)
    );
    assert_eq!(
        v(param_set(f32::from_bits(0xFF), 2, b"X")),
        ParamValue::Int32(-1)
    );
    assert_eq!(
        v(param_set(f32::from_bits(0xFF), 1, b"X")),
        ParamValue::Int32(255)
    );
    assert_eq!(
        v(param_set(f32::from_bits(0x8000), 4, b"X")),
        ParamValue::Int32(-32768)
    );
    assert_eq!(
        v(param_set(2.5, 9, b"COM_OF_LOSS_T")),
        ParamValue::Real32(2.5)
    );
    assert_eq!(
        param_set(1.0, 10, b"X"),
        Err(Rejected::BadPayload("param_type"))
    );
    assert_eq!(
        param_set(1.0, 9, b""),
        Err(Rejected::BadPayload("param_id empty"))
    );
    assert!(matches!(
        param_set(1.0, 9, b"BAD\x01NAME"),
        Err(Rejected::BadPayload(_))
    ));
}
