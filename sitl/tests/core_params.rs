//! Parameter, gain and wind validation errors name the field and the offending value; invalid
//! updates leave the vehicle's previous settings in force.

use sitl::core::{ParamError, SensorNoise, SmcGains, Vehicle, VehicleParams, Wind};

fn err_of(p: VehicleParams) -> ParamError {
    p.validate().expect_err("should be invalid")
}

#[test]
fn errors_name_field_and_value() {
    let e = err_of(VehicleParams {
        mass: -1.0,
        ..VehicleParams::default()
    });
    assert_eq!((e.field, e.value), ("mass", -1.0));
    let msg = e.to_string();
    assert!(msg.contains("mass") && msg.contains("-1"), "{msg}");

    let e = err_of(VehicleParams {
        k_t: 0.0,
        ..VehicleParams::default()
    });
    assert_eq!(e.field, "k_t");
    let e = err_of(VehicleParams {
        l0: f64::NAN,
        ..VehicleParams::default()
    });
    assert_eq!(e.field, "l0");
    assert!(e.value.is_nan());
    let e = err_of(VehicleParams {
        tilt_max: 1.6,
        ..VehicleParams::default()
    });
    assert_eq!((e.field, e.value), ("tilt_max", 1.6));
    let e = err_of(VehicleParams {
        omega_min: 200.0,
        omega_max: 100.0,
        ..VehicleParams::default()
    });
    assert_eq!(e.field, "omega_max");
    let e = err_of(VehicleParams {
        ix: 0.1,
        iy: 0.1,
        iz: 0.5,
        ..VehicleParams::default()
    });
    assert_eq!(e.field, "iz");
    // Boundary: tilt just below pi/2 is accepted, pi/2 itself is not; k_d = 0 is accepted.
    let half_pi = std::f64::consts::FRAC_PI_2;
    VehicleParams {
        tilt_max: half_pi - 1e-9,
        k_d: 0.0,
        ..VehicleParams::default()
    }
    .validate()
    .unwrap();
    assert_eq!(
        err_of(VehicleParams {
            tilt_max: half_pi,
            ..VehicleParams::default()
        })
        .field,
        "tilt_max"
    );

    let e = SmcGains {
        k: [3.0, 3.0, 3.0, 3.0, 3.0, -2.0],
        ..SmcGains::default()
    }
    .validate()
    .unwrap_err();
    assert_eq!((e.field, e.value), ("k.yaw", -2.0));
    let e = SmcGains {
        phi: [0.5, -0.1, 0.5, 0.3, 0.3, 0.3],
        ..SmcGains::default()
    }
    .validate()
    .unwrap_err();
    assert_eq!((e.field, e.value), ("phi.y", -0.1));

    let e = Wind {
        drag_coeff: -0.5,
        ..Wind::default()
    }
    .validate()
    .unwrap_err();
    assert_eq!((e.field, e.value), ("drag_coeff", -0.5));
    let e = SensorNoise {
        att_std_rad: -1e-3,
        ..SensorNoise::default()
    }
    .validate()
    .unwrap_err();
    assert_eq!((e.field, e.value), ("att_std_rad", -1e-3));
}

#[test]
fn vehicle_rejects_and_keeps_old() {
    let bad = VehicleParams {
        mass: -1.0,
        ..VehicleParams::default()
    };
    let e = Vehicle::new(bad.clone(), SmcGains::default(), [0.0; 3], 0.0).unwrap_err();
    assert_eq!(e.field, "mass");
    assert!(Vehicle::new(
        VehicleParams::default(),
        SmcGains::default(),
        [f64::NAN, 0.0, 0.0],
        0.0
    )
    .is_err());

    let mut v = Vehicle::new(VehicleParams::default(), SmcGains::default(), [0.0; 3], 0.0).unwrap();
    assert!(v.set_params(bad).is_err());
    assert_eq!(v.params(), &VehicleParams::default());
    assert!(v
        .set_gains(SmcGains {
            lambda: [0.0; 6],
            ..SmcGains::default()
        })
        .is_err());
    assert_eq!(v.gains(), &SmcGains::default());
    assert!(v
        .try_set_wind(Wind {
            gust_period_s: 0.0,
            ..Wind::default()
        })
        .is_err());
    assert_eq!(v.wind(), &Wind::default());
    assert!(v.set_plant_mismatch(0.0, 1.0).is_err());
    assert!(v
        .set_sensor_noise(SensorNoise {
            pos_std_m: f64::NAN,
            ..SensorNoise::default()
        })
        .is_err());
    assert_eq!(v.sensor_noise(), &SensorNoise::default());
}

#[test]
fn toml_errors_are_reported() {
    assert!(toml::from_str::<VehicleParams>("mass = \"heavy\"").is_err());
    let p: VehicleParams = toml::from_str("mass = 2.0\nground_contact = false").unwrap();
    assert!(!p.ground_contact && p.mass == 2.0);
}
