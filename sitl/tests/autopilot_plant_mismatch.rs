//! SIM_MASS_SCALE / SIM_INERT_SCALE through the parameter table: the value set by name is what the
//! vehicle's plant gets (Config::apply_plant, the path the runtime takes at start and on every
//! PARAM_SET), and the hover it produces is the closed form of the SMC's boundary layer.
//!
//! Closed form (z channel, NED): the SMC commands the force m0 (a_des - g) for its nominal mass
//! m0; on a plant of mass s m0 the acceleration is (a_des - g)/s + g, zero at a_des = -(s - 1) g
//! = -k sat(sigma/phi). Inside the layer sigma = phi (s - 1) g / k and the steady position error
//! is sigma / lambda: e_z = phi (s - 1) g / (k lambda), down (NED +) for a heavier plant, up for a
//! lighter one, zero for s = 1. Inertia does not enter a level hover.

mod core_common;
use core_common::*;
use proto::types::ParamValue;
use sitl::autopilot::{Config, ParamGroup, ParamSetError, ParamTable};
use sitl::core::Setpoint;

fn hover_offset(table: &ParamTable) -> f64 {
    let c = table.config();
    let mut v = hovering(c.gains.clone());
    c.apply_plant(&mut v).unwrap();
    let traj = fly(&mut v, &Setpoint::hold(HOVER, 0.0), 10.0);
    let last = traj.last().unwrap();
    assert!(
        last.p_n[0].abs() < 1e-6 && last.p_n[1].abs() < 1e-6,
        "{last:?}"
    );
    last.p_n[2] - HOVER[2]
}

#[test]
fn mass_scale_set_by_name_gives_the_closed_form_hover_offset() {
    for s in [0.8, 1.0, 1.2, 1.25] {
        let mut t = ParamTable::new(Config::default());
        let ch = t
            .set("SIM_MASS_SCALE", ParamValue::Real32(s as f32))
            .unwrap();
        assert_eq!(ch.group, ParamGroup::Plant);
        let s = f64::from(s as f32);
        assert_eq!(t.config().plant.mass_scale, s);
        let c = t.config();
        let (g, phi, k, lambda) = (
            c.vehicle.gravity,
            c.gains.phi[2],
            c.gains.k[2],
            c.gains.lambda[2],
        );
        let d = (s - 1.0) * g;
        assert!(
            d.abs() < k,
            "s = {s}: the disturbance must be inside the reaching authority"
        );
        let want = phi * d / (k * lambda);
        let got = hover_offset(&t);
        assert!(
            (got - want).abs() < 1e-4,
            "s = {s}: offset {got} m vs closed form {want} m"
        );
    }
}

#[test]
fn inertia_scale_alone_leaves_the_level_hover_where_it_was() {
    let mut t = ParamTable::new(Config::default());
    t.set("SIM_INERT_SCALE", ParamValue::Real32(2.0)).unwrap();
    assert_eq!(t.config().plant.inertia_scale, 2.0);
    assert!(hover_offset(&t).abs() < 1e-6);
}

#[test]
fn scales_outside_their_range_or_not_finite_are_refused_and_the_old_value_stays() {
    let mut t = ParamTable::new(Config::default());
    for (name, bad) in [
        ("SIM_MASS_SCALE", 0.05f32),
        ("SIM_MASS_SCALE", 11.0),
        ("SIM_INERT_SCALE", 0.0),
        ("SIM_INERT_SCALE", f32::NAN),
    ] {
        let e = t.set(name, ParamValue::Real32(bad)).unwrap_err();
        assert!(
            matches!(
                e,
                ParamSetError::OutOfRange { .. } | ParamSetError::NotFinite { .. }
            ),
            "{name} = {bad}: {e:?}"
        );
    }
    assert_eq!(t.config().plant, sitl::autopilot::PlantMismatch::default());
}
