//! SVG plot of the characteristic loci λ_i(K) μ_j(jω) (μ_j = eigenvalues of Σc Σ(jω)) with the
//! critical point −1/β, written by hand (the workspace's plotters build has no font feature,
//! and hand-written SVG keeps text labels).
//!
//! Two panels: a radially compressed global view (|z| -> log10(1 + |z|/r0), argument kept; the
//! loci span 1e-3 .. 1e6) and a linear zoom around −1/β. Dashed: the mirror image (ω < 0).

use super::network::Loci;
use std::fmt::Write as _;
use std::path::Path;

const COLOURS: [&str; 8] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];

/// The SVG text of the loci with the critical point −1/β (pure).
pub fn loci_svg(loci: &Loci, beta: f64) -> String {
    let (w, h) = (1200.0, 600.0);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    // A non-positive or non-finite β has no critical point; draw as for β = 1.
    let beta = if beta.is_finite() && beta > 0.0 {
        beta
    } else {
        1.0
    };
    let crit = -1.0 / beta;
    // Panel 1: compressed global view, unit radius at |−1/β| so the critical point sits at
    // log10(2) from the origin.
    let r0 = 1.0 / beta;
    let compress = |re: f64, im: f64| {
        let r = (re * re + im * im).sqrt();
        if r == 0.0 {
            (0.0, 0.0)
        } else {
            let k = (1.0 + r / r0).log10() / r;
            (re * k, im * k)
        }
    };
    let mut rmax: f64 = 1.0;
    for mu in &loci.mu {
        for z in mu {
            for &l in &loci.k_eigenvalues {
                let (x, y) = compress(z.re * l, z.im * l);
                rmax = rmax.max(x.abs()).max(y.abs());
            }
        }
    }
    let rmax = rmax * 1.05;
    panel(
        &mut s,
        0.0,
        loci,
        &|re, im| compress(re, im),
        (-rmax, rmax, -rmax, rmax),
        crit,
        "loci, radius compressed: log10(1 + beta |z|)",
    );
    // Panel 2: linear zoom around −1/β.
    let span = 2.0 / beta;
    panel(
        &mut s,
        600.0,
        loci,
        &|re, im| (re, im),
        (crit - span, crit + span, -span, span),
        crit,
        "zoom around -1/beta (linear)",
    );
    let _ = writeln!(
        s,
        r#"<text x="600" y="590" text-anchor="middle">characteristic loci lambda_i(L+P) mu_j(Sc S(jw)); red cross: critical point -1/beta, beta = {beta}; colour: channel</text>"#
    );
    let _ = writeln!(s, "</svg>");
    s
}

type Map<'a> = &'a dyn Fn(f64, f64) -> (f64, f64);

#[allow(
    clippy::too_many_arguments,
    reason = "one SVG panel's geometry, data and labels"
)]
fn panel(
    s: &mut String,
    x0: f64,
    loci: &Loci,
    map: Map,
    bounds: (f64, f64, f64, f64),
    crit: f64,
    title: &str,
) {
    let (xmin, xmax, ymin, ymax) = bounds;
    let (pw, ph, pad) = (560.0, 520.0, 20.0);
    let px = |x: f64| x0 + pad + (x - xmin) / (xmax - xmin) * pw;
    let py = |y: f64| pad + 20.0 + (ymax - y) / (ymax - ymin) * ph;
    let _ = writeln!(
        s,
        r#"<g><text x="{}" y="22" text-anchor="middle">{title}</text>"#,
        x0 + pad + pw / 2.0
    );
    let _ = writeln!(
        s,
        r#"<rect x="{}" y="{}" width="{pw}" height="{ph}" fill="none" stroke="grey"/>"#,
        x0 + pad,
        pad + 20.0
    );
    let _ = writeln!(
        s,
        r##"<defs><clipPath id="c{x0}"><rect x="{}" y="{}" width="{pw}" height="{ph}"/></clipPath></defs>"##,
        x0 + pad,
        pad + 20.0
    );
    // Axes through the origin.
    if xmin < 0.0 && xmax > 0.0 {
        let _ = writeln!(
            s,
            r#"<line x1="{0}" y1="{1}" x2="{0}" y2="{2}" stroke="lightgrey"/>"#,
            px(0.0),
            py(ymin),
            py(ymax)
        );
    }
    if ymin < 0.0 && ymax > 0.0 {
        let _ = writeln!(
            s,
            r#"<line x1="{1}" y1="{0}" x2="{2}" y2="{0}" stroke="lightgrey"/>"#,
            py(0.0),
            px(xmin),
            px(xmax)
        );
    }
    let _ = writeln!(s, r#"<g clip-path="url(#c{x0})">"#);
    for (j, mu) in loci.mu.iter().enumerate() {
        let col = COLOURS[j % COLOURS.len()];
        for &l in &loci.k_eigenvalues {
            for sign in [1.0, -1.0] {
                let mut pts = String::new();
                for z in mu {
                    let (x, y) = map(z.re * l, sign * z.im * l);
                    if x.is_finite() && y.is_finite() {
                        let _ = write!(
                            pts,
                            "{:.2},{:.2} ",
                            px(x).clamp(-1e5, 1e5),
                            py(y).clamp(-1e5, 1e5)
                        );
                    }
                }
                let dash = if sign < 0.0 {
                    r#" stroke-dasharray="4 3""#
                } else {
                    ""
                };
                let _ = writeln!(
                    s,
                    r#"<polyline points="{pts}" fill="none" stroke="{col}" stroke-width="1"{dash}/>"#
                );
            }
        }
    }
    let (cx, cy) = map(crit, 0.0);
    let _ = writeln!(
        s,
        r#"<path d="M{} {} l10 10 m-10 0 l10 -10" stroke="red" stroke-width="2"/>"#,
        px(cx) - 5.0,
        py(cy) - 5.0
    );
    let _ = writeln!(s, "</g>");
    for (j, name) in loci.names.iter().enumerate() {
        let col = COLOURS[j % COLOURS.len()];
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" fill="{col}">{name}</text>"#,
            x0 + pad + 8.0,
            pad + 38.0 + 14.0 * j as f64
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="{}" y="{}" font-size="10">re [{xmin:.3}, {xmax:.3}]  im [{ymin:.3}, {ymax:.3}]</text>"#,
        x0 + pad,
        pad + 20.0 + ph + 14.0
    );
    let _ = writeln!(s, "</g>");
}

/// Write the loci SVG to `path`.
pub fn plot_loci_svg(loci: &Loci, path: &Path, beta: f64) -> std::io::Result<()> {
    std::fs::write(path, loci_svg(loci, beta))
}
