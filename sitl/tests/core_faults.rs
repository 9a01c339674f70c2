//! Actuator faults injected mid-hover, unknown to the controller (the SMC meets them as a
//! disturbance): a rotor at 70 % effectiveness, a tilt servo stuck, and what the fully actuated
//! tricopter does with them.

mod core_common;
use core_common::*;
use sitl::core::{ActuatorFaults, Setpoint, SmcGains};

/// Hover 5 s, inject `f` at t = 5 s, fly 20 s more: (max distance from the hover point after
/// the injection, distance at the end, final tilts (rad), final motor speeds (rad/s)).
fn hover_with_fault(f: ActuatorFaults) -> (f64, f64, [f64; 3], [f64; 3]) {
    let mut v = hovering(SmcGains::default());
    v.set_actuator_faults(ActuatorFaults { from_t: 5.0, ..f })
        .unwrap();
    let sp = Setpoint::hold(HOVER, 0.0);
    let mut worst: f64 = 0.0;
    for k in 0..25_000 {
        v.step(DT, &sp);
        let p = v.state().p_n;
        let d = ((p[0] - HOVER[0]).powi(2) + (p[1] - HOVER[1]).powi(2) + (p[2] - HOVER[2]).powi(2))
            .sqrt();
        assert!(d.is_finite());
        if k >= 5000 {
            worst = worst.max(d);
        }
    }
    let s = v.state();
    let p = s.p_n;
    let end =
        ((p[0] - HOVER[0]).powi(2) + (p[1] - HOVER[1]).powi(2) + (p[2] - HOVER[2]).powi(2)).sqrt();
    (worst, end, s.alpha, s.omega)
}

#[test]
fn rotor_at_70_percent_mid_hover_stays_within_0_3_m() {
    // Detected after 100 ms (a failure detector's latency), the allocation asks the weak rotor
    // for 1/0.7 of its thrust: the vehicle stays within 0.3 m.
    let f = ActuatorFaults {
        rotor_eff: [0.7, 1.0, 1.0],
        detected_after_s: Some(0.1),
        ..ActuatorFaults::default()
    };
    let (worst, end, alpha, omega) = hover_with_fault(f);
    println!(
        "rotor 1 at 70 %, detected after 0.1 s: max excursion {worst:.4} m, final offset {end:.4} m, tilts {:.2?} deg, motor speeds {:.0?} rad/s",
        alpha.map(f64::to_degrees),
        omega
    );
    assert!(worst < 0.3, "max excursion {worst} m");
    // The weak rotor spins faster than the healthy ones (its thrust must still carry a third).
    assert!(omega[0] > omega[1] && omega[0] > omega[2], "{omega:?}");
    // Never detected, the SMC alone meets a roll/pitch torque deficit of 0.3 k_t omega^2 l_0
    // (about 4.6 rad/s^2) above its reaching gain k = 3 rad/s^2: attitude and position settle
    // far off (docs/sensors.md, "Faults").
    let (worst_u, end_u, _, _) = hover_with_fault(ActuatorFaults {
        rotor_eff: [0.7, 1.0, 1.0],
        ..ActuatorFaults::default()
    });
    println!(
        "rotor 1 at 70 %, never detected: max excursion {worst_u:.3} m, final offset {end_u:.3} m"
    );
    assert!(worst_u > 1.0 && worst_u.is_finite());
}

#[test]
fn tilt_servo_stuck_at_its_hover_angle_and_far_from_it() {
    // Stuck where hover has it (tan alpha = k_d / (k_t l_0), DESIGN §3): nothing to notice.
    let p = sitl::core::VehicleParams::default();
    let hover_tilt = (p.k_d / (p.k_t * p.l0)).atan();
    let (worst, _, _, _) = hover_with_fault(ActuatorFaults {
        tilt_stuck: [Some(hover_tilt), None, None],
        ..ActuatorFaults::default()
    });
    println!(
        "tilt 1 stuck at its hover angle {:.2} deg: max excursion {worst:.4} m",
        hover_tilt.to_degrees()
    );
    assert!(worst < 0.05, "{worst}");
    // Stuck at 10 deg: the rotor's side force and its yaw torque must be cancelled by the other
    // two tilts.
    let (worst, end, alpha, _) = hover_with_fault(ActuatorFaults {
        tilt_stuck: [Some(10f64.to_radians()), None, None],
        ..ActuatorFaults::default()
    });
    println!(
        "tilt 1 stuck at 10 deg: max excursion {worst:.4} m, final offset {end:.4} m, tilts {:.2?} deg",
        alpha.map(f64::to_degrees)
    );
    // Not fully actuated any more (five free inputs for six wrench components) and the
    // allocation is not told: it holds, off station, bounded and not diverging.
    assert!(worst < 3.0 && end <= worst, "{worst} {end}");
}

#[test]
fn bad_faults_are_refused() {
    let mut v = hovering(SmcGains::default());
    let e = v
        .set_actuator_faults(ActuatorFaults {
            rotor_eff: [0.0, 1.0, 1.0],
            ..ActuatorFaults::default()
        })
        .unwrap_err();
    assert_eq!(e.field, "rotor_eff");
    let e = v
        .set_actuator_faults(ActuatorFaults {
            tilt_stuck: [Some(f64::NAN), None, None],
            ..ActuatorFaults::default()
        })
        .unwrap_err();
    assert_eq!(e.field, "tilt_stuck");
    let e = v
        .set_actuator_faults(ActuatorFaults {
            tilt_stuck: [None, Some(2.0), None],
            ..ActuatorFaults::default()
        })
        .unwrap_err();
    assert_eq!(e.field, "tilt_stuck");
    assert_eq!(*v.actuator_faults(), ActuatorFaults::default());
}
