//! Benchmark: full network analysis (6 agents, 6 channels, 10,000 frequencies: loci + winding +
//! β*) by the Kronecker/diagonal fast path versus brute force (a full 36×36 complex
//! eigendecomposition of β K ⊗ Σc Σ(jω) per frequency). Prints medians and their ratio.
//!
//! `cargo run --release -p offboard --example bench_analysis`

use nalgebra::{Complex, DMatrix};
use offboard::analysis::{network, paper};
use std::hint::black_box;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    let plant = paper::plant();
    let ctrl = paper::controller();
    let k = paper::path_k();
    let names: Vec<String> = offboard::analysis::CHANNEL_NAMES.iter().map(|s| s.to_string()).collect();
    let loops: Vec<_> = plant.iter().zip(&ctrl).map(|(g, n)| n.series(g)).collect();
    let omega = network::logspace(1e-6, 1e5, 10_000);
    let beta = 1.0;

    // Fast path: one symmetric EVD of K, per-channel SISO evaluations, exact crossings,
    // adaptive winding.
    let fast = || {
        let ks = network::k_spectrum(&k).expect("K");
        let loci = network::loci_diagonal(&names, &loops, &ks.eigenvalues, &omega);
        let margins: Vec<_> = names.iter().zip(&loops).map(|(n, l)| network::channel_margin(n, l)).collect();
        let bs = network::beta_star_diagonal(&margins, *ks.eigenvalues.last().unwrap());
        let w = network::winding_diagonal(&loops, &ks.eigenvalues, beta, &Default::default());
        (loci.mu.len(), bs, w.z_closed)
    };
    // Brute force: 36×36 complex eigenvalues per frequency; det(I + βL) = Π(1 + eig) for the
    // winding on the same grid; negative-axis crossings from sign changes of Im of the
    // eigenvalues (sorted by real part) for β*.
    let brute = || {
        let kc = k.map(|x| Complex::new(x, 0.0));
        let mut prev_arg = 0.0f64;
        let mut total = 0.0;
        let mut prev_eigs: Vec<Complex<f64>> = Vec::new();
        let mut most_negative: f64 = 0.0;
        for &w in &omega {
            let m = DMatrix::from_fn(6, 6, |i, j| if i == j { loops[i].freq_response(w) } else { Complex::new(0.0, 0.0) });
            let big = kc.kronecker(&m);
            let mut ev = offboard::lti::eigenvalues_complex(&big).expect("eig");
            ev.sort_by(|a, b| a.re.total_cmp(&b.re));
            let det: Complex<f64> = ev.iter().fold(Complex::new(1.0, 0.0), |acc, z| acc * (z * beta + 1.0));
            let a = det.arg();
            let mut d = a - prev_arg;
            while d > std::f64::consts::PI { d -= 2.0 * std::f64::consts::PI; }
            while d < -std::f64::consts::PI { d += 2.0 * std::f64::consts::PI; }
            total += d;
            prev_arg = a;
            for (z, p) in ev.iter().zip(prev_eigs.iter()) {
                if z.re < 0.0 && z.im.signum() != p.im.signum() {
                    most_negative = most_negative.min(z.re);
                }
            }
            prev_eigs = ev;
        }
        (total, 1.0 / most_negative.abs())
    };

    let r = fast();
    let b = brute();
    match r.1 {
        Some((bs, k)) => println!("fast path: beta* = {bs:.4} (critical channel {}), Z(beta = 1) = {}", names[k], r.2),
        None => println!("fast path: no finite beta*, Z(beta = 1) = {}", r.2),
    }
    println!(
        "brute force: beta* ~ {:.4} (from sampled crossings, grid-limited), det(I + L) phase change {:.3} rad",
        b.1, b.0
    );

    let mut tf = Vec::new();
    for _ in 0..21 {
        let t = Instant::now();
        black_box(fast());
        tf.push(t.elapsed().as_secs_f64());
    }
    let mut tb = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        black_box(brute());
        tb.push(t.elapsed().as_secs_f64());
    }
    // The whole `analyze` (what `offboard analyze` runs): exact channel tests, MIMO sweep,
    // Hamiltonian test, β*, three winding counts, 2000-point loci.
    let input = offboard::analysis::AnalysisInput::new(plant.clone(), ctrl.clone(), k.clone(), beta);
    let mut ta = Vec::new();
    for _ in 0..11 {
        let t = Instant::now();
        black_box(offboard::analysis::analyze(&input).expect("analyze"));
        ta.push(t.elapsed().as_secs_f64());
    }
    println!("analyze() end to end: median {:.3} ms over 11 runs", median(ta) * 1e3);
    let (mf, mb) = (median(tf), median(tb));
    println!("fast (Kronecker + exact crossings + adaptive winding): median {:.3} ms over 21 runs", mf * 1e3);
    println!("brute force (36x36 complex EVD per frequency):         median {:.3} ms over 5 runs", mb * 1e3);
    println!("speed-up: {:.0}x", mb / mf);
}
