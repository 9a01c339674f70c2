//! The paper's model (13)–(18) as printed and its Section V controller reproduce NI_THEORY §3.3
//! and §6: channel properties, loop crossings, eig(L+P), β* on path / ring / star / complete,
//! and the verdict at β = 1. Numbers are computed; the expected values are the paper's.

use offboard::analysis::{self, paper, AnalysisInput};

fn report(k: nalgebra::DMatrix<f64>) -> analysis::AnalysisReport {
    let input = AnalysisInput::new(paper::plant(), paper::controller(), k, 1.0);
    analysis::analyze(&input).expect("analysis runs")
}

/// |x − want| < half a unit of the last printed digit (2 decimals).
fn rounds_to(x: f64, want: f64) -> bool {
    (x - want).abs() < 0.005
}

fn sig3(x: f64) -> f64 {
    let e = 10f64.powf(x.abs().log10().floor() - 2.0);
    (x / e).round() * e
}

#[test]
fn plant_channels_stable_ni_sni_not_passive() {
    for (k, g) in paper::plant().iter().enumerate() {
        let p = analysis::properties(g);
        assert!(p.stable.verdict, "channel {k} stable");
        assert!(p.ni.verdict, "channel {k} NI: {}", p.ni.detail);
        assert!(p.sni.verdict, "channel {k} SNI: {}", p.sni.detail);
        assert_eq!(
            p.ni.closed_form,
            Some(true),
            "closed form agrees (NI) ch {k}"
        );
        assert_eq!(
            p.sni.closed_form,
            Some(true),
            "closed form agrees (SNI) ch {k}"
        );
        assert!(!p.passive.verdict, "channel {k} must not be passive");
        assert!(!p.strictly_passive.verdict);
        // Evidence of non-passivity: Re G < 0 near ω_n.
        assert!(p.passive.min_eig < 0.0);
        let wn = g.den[2].sqrt();
        assert!(
            p.passive.worst_omega > wn / 10.0 && p.passive.worst_omega < wn * 100.0,
            "ch {k}: {}",
            p.passive.worst_omega
        );
    }
}

#[test]
fn controller_channels_as_labelled() {
    let c = paper::controller();
    let n1 = analysis::properties(&c[0]);
    assert!(n1.stable.verdict && n1.ni.verdict && n1.sni.verdict);
    assert!(n1.passive.verdict && n1.strictly_passive.verdict);
    for g in &c[1..3] {
        let p = analysis::properties(g);
        assert!(p.stable.verdict && p.passive.verdict && p.strictly_passive.verdict);
        assert!(!p.ni.verdict && !p.sni.verdict, "phase lead is not NI");
        // Worst point: min j(G − G*) is negative, near ω = sqrt(2 ρ) .. ρ.
        assert!(p.ni.min_eig < 0.0);
    }
    // NI_THEORY §6: n2 min j(G−G*) = −7.8e7 at ω = ρ. Exactly: −2 Im n2(jω) =
    // −2·8e7·ω(ρ−2)/(ω²+ρ²), minimised at ω = ρ: −2·8e7(ρ−2)/(2ρ) = −7.84e7.
    let p2 = analysis::properties(&c[1]);
    let want = -2.0 * 8e7 * (100.0 - 2.0) / (2.0 * 100.0);
    assert!(
        (p2.ni.min_eig - want).abs() < 1e-6 * want.abs(),
        "{} vs {want}",
        p2.ni.min_eig
    );
    assert!((p2.ni.worst_omega - 100.0).abs() < 1e-3);
    for g in &c[3..6] {
        let p = analysis::properties(g);
        assert!(p.stable.verdict && p.ni.verdict && p.sni.verdict);
        assert!(!p.passive.verdict && !p.strictly_passive.verdict);
    }
}

#[test]
fn loop_crossings_match_reference_table() {
    let r = report(paper::path_k());
    // x, y, z never cross the negative real axis.
    for k in 0..3 {
        assert!(
            r.channels[k].margin.gain_margin.is_none(),
            "{:?}",
            r.channels[k].margin
        );
    }
    // (ω, Re L, GM) for roll, pitch, yaw (NI_THEORY §3.3), 3-4 significant figures.
    let want = [
        (0.2416, -2.204e-4, 4538.0),
        (0.2330, -1.253e-3, 798.2),
        (0.1175, -8.714e-3, 114.76),
    ];
    for (k, (w, re, gm)) in (3..6).zip(want) {
        let m = &r.channels[k].margin;
        let c = m.critical.expect("crossing");
        assert!((c.omega - w).abs() < 1e-4, "{}: ω {}", m.channel, c.omega);
        assert!(
            (c.re - re).abs() < 1e-3 * re.abs(),
            "{}: Re {}",
            m.channel,
            c.re
        );
        let g = m.gain_margin.unwrap();
        assert!((g - gm).abs() < 1e-3 * gm, "{}: GM {g}", m.channel);
    }
    // Loop DC gains L_k(0) (§3.3 column 2).
    let dc = [5.38e5, 1.18e6, 1.55e6, 0.247, 1.165, 0.896];
    for (c, want) in r.channels.iter().zip(dc) {
        assert!(
            (sig3(c.margin.loop_dc) - want).abs() <= 0.006 * want,
            "{}: {}",
            c.name,
            c.margin.loop_dc
        );
    }
}

#[test]
fn beta_star_on_the_paper_graphs() {
    let cases = [
        (
            "path",
            paper::path_k(),
            30.43,
            vec![0.058, 0.503, 1.291, 2.241, 3.136, 3.771],
        ),
        (
            "ring",
            paper::ring_k(),
            26.82,
            vec![0.109, 1.0, 1.295, 3.0, 3.317, 4.278],
        ),
        ("star", paper::star_k(), 16.74, vec![]),
        ("complete", paper::complete_k(), 16.74, vec![]),
    ];
    for (name, k, bs, eig) in cases {
        let r = report(k);
        let b = r.beta_star.expect("finite beta*");
        println!(
            "{name}: beta* = {b:.6}  critical {:?} at ω {:?}",
            r.critical_channel, r.critical_omega
        );
        assert!(rounds_to(b, bs), "{name}: beta* {b} vs {bs}");
        assert_eq!(r.critical_channel.as_deref(), Some("yaw"));
        assert!(r.network.property1);
        for (got, want) in r.network.k_eigenvalues.iter().zip(eig.iter()) {
            assert!((got - want).abs() < 1.5e-3, "{name}: eig {got} vs {want}");
        }
        if name == "star" || name == "complete" {
            let lmax = r.network.k_eigenvalues.last().unwrap();
            assert!((lmax - 6.854).abs() < 1e-3);
        }
        // β = 1 is stable; the winding count flips across β*.
        assert!(r.stable_at_beta, "{name} at beta = 1");
        assert_eq!(r.winding.z_closed, 0);
        assert_eq!(r.winding_below_beta_star.as_ref().unwrap().z_closed, 0);
        assert_eq!(
            r.winding_above_beta_star.as_ref().unwrap().z_closed,
            2,
            "{name}: one locus pair crosses"
        );
        assert!(r.network.plant_dc_positive && r.network.controller_dc_positive);
        assert!(r.network.k_kron_plant_ni && r.network.k_kron_plant_sni);
        assert!(r.network.plant_mimo_ni.verdict && r.network.plant_mimo_sni.verdict);
        assert!(
            !r.network.controller_mimo_passive.verdict,
            "roll..yaw controllers are not PR"
        );
        assert!(r
            .network
            .plant_hamiltonian_sni
            .as_ref()
            .is_some_and(|h| h.verdict));
    }
}

#[test]
fn report_renders_and_serialises() {
    let r = report(paper::path_k());
    let t = analysis::render_table(&r);
    assert!(t.contains("beta* = 30.4"), "{t}");
    assert!(t.contains("yaw"));
    let j = serde_json::to_string(&r).expect("json");
    assert!(j.contains("\"beta_star\":30.4"));
    let svg = analysis::plot::loci_svg(&r.loci, r.beta);
    assert!(svg.starts_with("<svg") && svg.contains("polyline"));
}

#[test]
fn print_table_and_write_loci_svg() {
    // Writes the report and the loci plot for inspection (target dir, not the source tree).
    let r = report(paper::path_k());
    println!("{}", analysis::render_table(&r));
    let dir = std::env::temp_dir().join("tiltswarm-analysis-test");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("loci.svg");
    analysis::plot::plot_loci_svg(&r.loci, &path, r.beta).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("critical point -1/beta"));
    // 6 channels × 6 eigenvalues × 2 (mirror) polylines per panel, 2 panels.
    assert_eq!(text.matches("<polyline").count(), 2 * 2 * 36);
}
