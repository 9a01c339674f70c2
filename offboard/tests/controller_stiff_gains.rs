//! The paper's stiff channels (1e7/(s+15), 8e7(s+2)/(s+100), ...) discretised at the control
//! rate stay exact: the ZOH step response of n1 equals its closed form at every sample, and
//! both ZOH and Tustin keep the continuous DC gains, at 1 kHz and at 50 Hz.

use offboard::controller::{Discretisation, FormationController};
use offboard::scenario::parse;
use std::path::Path;

const PAPER: &str = include_str!("../../scenarios/paper-linear.toml");

#[test]
fn zoh_step_response_of_n1_is_the_closed_form() {
    let scn = parse(PAPER, Path::new("paper.toml")).unwrap();
    let dt = 1e-3;
    let d = scn.controller.channels[0].discretize_zoh(dt).unwrap();
    let mut x = [0.0; offboard::lti::SISO_MAX_ORDER];
    for k in 0..=5000 {
        let t = k as f64 * dt;
        let y = d.step(&mut x, 1.0);
        let want = 1e7 / 15.0 * (1.0 - (-15.0 * t).exp());
        assert!(
            (y - want).abs() <= 1e-9 * 1e7 / 15.0,
            "t = {t}: {y} vs {want}"
        );
    }
}

#[test]
fn dc_gains_survive_discretisation() {
    let scn = parse(PAPER, Path::new("paper.toml")).unwrap();
    for rate in [1000.0, 50.0] {
        for method in [
            Discretisation::Zoh,
            Discretisation::Tustin {
                prewarp_rad_s: None,
            },
        ] {
            let ctrl = FormationController::new(
                &scn.graph,
                &scn.controller.channels,
                1.0,
                false,
                1.0 / rate,
                method,
            )
            .unwrap();
            // Agent 1 alone has w_01 = 1: hold e = 1 on every channel (y = 0, h = 0, r = 1 for the
            // pinned agent, all its neighbours at 0 too) and wait for the DC value.
            let mut c = ctrl.clone();
            let n = scn.agents();
            let y = vec![[0.0; 6]; n];
            let h = vec![[0.0; 6]; n];
            let mut u = vec![[0.0; 6]; n];
            for _ in 0..(60.0 * rate) as usize {
                c.step(&y, &h, &[1.0; 6], &mut u);
            }
            for (ch, g) in scn.controller.channels.iter().enumerate() {
                let want = g.dc_gain();
                assert!(u[0][ch].is_finite());
                assert!(
                    (u[0][ch] / want - 1.0).abs() < 1e-9,
                    "{method:?} {rate} Hz ch {ch}: {} vs {want}",
                    u[0][ch]
                );
                // Unpinned agents see e = 0 here.
                assert_eq!(u[1][ch], 0.0);
            }
        }
    }
}
