//! Parameter table invariants: stable names/order/count, round trip, refused writes keep the old
//! value (range bounds checked just inside and just outside), read-only identity params.

use proto::types::ParamValue;
use sitl::autopilot::{Config, ParamSetError, ParamTable};

#[test]
fn order_and_count_are_stable_and_names_unique() {
    let a = ParamTable::new(Config::default());
    let b = ParamTable::new(Config::default());
    assert_eq!(a.len(), b.len());
    for i in 0..a.len() {
        assert_eq!(a.get(i).map(|g| g.0), b.get(i).map(|g| g.0));
        assert_eq!(a.index_of(a.get(i).unwrap().0), Some(i));
    }
    for name in [
        "COM_OF_LOSS_T",
        "COM_OBL_RC_ACT",
        "COM_DISARM_LAND",
        "MIS_TAKEOFF_ALT",
        "GF_MAX_HOR_DIST",
        "GF_MAX_VER_DIST",
        "MAV_SYS_ID",
        "MAV_TYPE",
        "COM_RC_IN_MODE",
        "SYS_AUTOSTART",
        "SMC_X_LAMBDA",
        "SMC_YAW_PHI",
        "SMC_LAW",
        "VEH_MASS",
        "VEH_K_T",
        "ACT_OMEGA_MAX",
        "WIND_N",
    ] {
        assert!(a.index_of(name).is_some(), "{name} missing");
    }
    assert_eq!(a.get(a.len()), None);
}

#[test]
fn px4_defaults() {
    let t = ParamTable::new(Config::default());
    assert_eq!(t.value("COM_OF_LOSS_T"), Some(1.0));
    assert_eq!(t.value("COM_OBL_RC_ACT"), Some(0.0));
    assert_eq!(t.value("COM_DISARM_LAND"), Some(2.0));
    assert_eq!(t.value("MIS_TAKEOFF_ALT"), Some(2.5));
    assert_eq!(t.value("MAV_TYPE"), Some(15.0));
    assert_eq!(t.value("COM_RC_IN_MODE"), Some(4.0));
    assert!(matches!(
        t.get(t.index_of("MAV_TYPE").unwrap()),
        Some((_, ParamValue::Int32(15)))
    ));
}

#[test]
fn range_boundaries() {
    let mut t = ParamTable::new(Config::default());
    assert!(t.set("COM_OF_LOSS_T", ParamValue::Real32(60.0)).is_ok());
    assert_eq!(t.value("COM_OF_LOSS_T"), Some(60.0));
    assert!(matches!(
        t.set("COM_OF_LOSS_T", ParamValue::Real32(60.01)),
        Err(ParamSetError::OutOfRange { .. })
    ));
    assert_eq!(t.value("COM_OF_LOSS_T"), Some(60.0));
    assert!(matches!(
        t.set("COM_OBL_RC_ACT", ParamValue::Int32(8)),
        Err(ParamSetError::OutOfRange { .. })
    ));
    assert!(t.set("COM_OBL_RC_ACT", ParamValue::Int32(7)).is_ok());
    assert!(matches!(
        t.set("COM_OBL_RC_ACT", ParamValue::Real32(4.5)),
        Err(ParamSetError::NotInteger { .. })
    ));
    // A C-cast client sending REAL32 4.0 for an INT32 param is accepted.
    assert!(t.set("COM_OBL_RC_ACT", ParamValue::Real32(4.0)).is_ok());
    assert_eq!(t.value("COM_OBL_RC_ACT"), Some(4.0));
    assert!(matches!(
        t.set("MIS_TAKEOFF_ALT", ParamValue::Real32(f32::NAN)),
        Err(ParamSetError::NotFinite { .. })
    ));
    assert!(matches!(
        t.set("NO_SUCH_PARAM", ParamValue::Real32(1.0)),
        Err(ParamSetError::UnknownName(_))
    ));
}

#[test]
fn cross_field_validation_keeps_old_value() {
    let mut t = ParamTable::new(Config::default());
    let min = t.value("ACT_OMEGA_MIN").unwrap();
    let max = t.value("ACT_OMEGA_MAX").unwrap();
    assert!(matches!(
        t.set("ACT_OMEGA_MIN", ParamValue::Real32(max as f32 + 1.0)),
        Err(ParamSetError::Invalid { .. })
    ));
    assert_eq!(t.value("ACT_OMEGA_MIN"), Some(min));
}

#[test]
fn read_only_identity() {
    let mut t = ParamTable::new(Config::default());
    assert!(matches!(
        t.set("MAV_TYPE", ParamValue::Int32(2)),
        Err(ParamSetError::ReadOnly { .. })
    ));
    assert!(t.set("MAV_TYPE", ParamValue::Int32(15)).is_ok());
}

#[test]
fn gains_reach_the_config() {
    let mut t = ParamTable::new(Config::default());
    t.set("SMC_PITCH_K", ParamValue::Real32(4.5)).unwrap();
    assert_eq!(t.config().gains.k[4], 4.5);
    t.set("SMC_LAW", ParamValue::Int32(0)).unwrap();
    assert_eq!(t.config().gains.law, sitl::core::SmcLaw::Literal);
}
