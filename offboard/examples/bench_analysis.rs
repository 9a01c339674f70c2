//! Benchmark of the network analysis (paper Sections IV–V, NI_THEORY §3).
//!
//! 1. The full `analyze()` of the paper's network (6 agents on the path graph, 6 channels:
//!    channel properties, MIMO sweeps, Hamiltonian test, loop margins and β*, three winding
//!    counts by the factors' Routh arrays, 2000-point loci) — median and minimum wall time — with the time of each stage.
//! 2. `analyze()` for N agents on a path graph (leader pinned to agent 1), next to the
//!    symmetric eigen-decomposition of K = L + P_G alone: by the Kronecker property only the
//!    spectrum of K and the N·6 winding factors grow with N.
//! 3. The Kronecker/diagonal fast path (10,000 frequencies) against brute force (a full 36×36
//!    complex eigendecomposition of β K ⊗ Σc Σ(jω) per frequency), unless `--skip-brute`.
//!
//! `cargo run --release -p offboard --example bench_analysis -- [--agents 100,1000] [--skip-brute]`
//!
//! Wall times on a shared machine vary with its load: the minimum is the least disturbed run.

use nalgebra::{Complex, DMatrix};
use offboard::analysis::{self as an, hamiltonian, mimo, network, paper, siso};
use offboard::lti::{StateSpace, TransferFunction};
use std::hint::black_box;
use std::time::Instant;

/// (median, minimum) seconds of `runs` calls.
fn time<R>(runs: usize, mut f: impl FnMut() -> R) -> (f64, f64) {
    let mut v: Vec<f64> = (0..runs)
        .map(|_| {
            let t = Instant::now();
            black_box(f());
            t.elapsed().as_secs_f64()
        })
        .collect();
    v.sort_by(|a, b| a.total_cmp(b));
    (v[v.len() / 2], v[0])
}

fn path_k(n: usize) -> DMatrix<f64> {
    let edges: Vec<(usize, usize)> = (1..n).map(|i| (i - 1, i)).collect();
    let mut pin = vec![0.0; n];
    pin[0] = 1.0;
    paper::k_from_edges(n, &edges, &pin)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let skip_brute = args.iter().any(|a| a == "--skip-brute");
    let agents: Vec<usize> = match args.iter().position(|a| a == "--agents") {
        Some(i) => match args.get(i + 1).map(|s| {
            s.split(',')
                .map(|x| x.trim().parse::<usize>())
                .collect::<Result<Vec<_>, _>>()
        }) {
            Some(Ok(v)) if v.iter().all(|&n| n >= 1) => v,
            _ => {
                eprintln!("bench_analysis: --agents needs a comma-separated list of agent counts >= 1, e.g. 100,1000");
                std::process::exit(2);
            }
        },
        None => vec![100, 1000],
    };

    let plant = paper::plant();
    let ctrl = paper::controller();
    let k = paper::path_k();
    let names: Vec<String> = an::CHANNEL_NAMES.iter().map(|s| s.to_string()).collect();
    let loops: Vec<TransferFunction> = plant.iter().zip(&ctrl).map(|(g, n)| n.series(g)).collect();
    let beta = 1.0;

    // ---- 1. the paper's network, end to end and by stage ----
    let input = an::AnalysisInput::new(plant.clone(), ctrl.clone(), k.clone(), beta);
    let report = an::analyze(&input).expect("analyze");
    println!(
        "paper network (6 agents, path graph, 6 channels): beta* = {:.4} (critical channel {}), Z(beta = 1) = {}",
        report.beta_star.unwrap_or(f64::INFINITY),
        report.critical_channel.as_deref().unwrap_or("-"),
        report.winding.z_closed
    );
    let runs = 101;
    let (med, min) = time(runs, || an::analyze(&input).expect("analyze"));
    println!(
        "analyze() end to end: median {:.3} ms, min {:.3} ms over {runs} runs",
        med * 1e3,
        min * 1e3
    );

    // Each stage as `analyze` runs it (shared poles/zeros computed inside the stage that
    // first needs them).
    let ks = network::k_spectrum(&k).expect("K");
    let pss = StateSpace::block_diag(&plant.iter().map(|g| g.to_state_space()).collect::<Vec<_>>())
        .expect("ss");
    let css = StateSpace::block_diag(&ctrl.iter().map(|g| g.to_state_space()).collect::<Vec<_>>())
        .expect("ss");
    let so = mimo::SweepOptions::default();
    let wo = network::WindingOptions::default();
    let bs = report.beta_star.unwrap_or(1.0);
    let loop_pz: Vec<siso::PoleZero> = loops.iter().map(siso::PoleZero::of).collect();
    let plant_poles = mimo::Poles::of(&pss);
    let grid = network::winding_grid_of(&loop_pz, &wo);
    let stage_runs = 31;
    let stages: Vec<(&str, (f64, f64))> = vec![
        (
            "channel properties (12 SISO, exact)",
            time(stage_runs, || {
                plant
                    .iter()
                    .chain(&ctrl)
                    .map(an::properties)
                    .collect::<Vec<_>>()
            }),
        ),
        (
            "K spectrum (symmetric EVD)",
            time(stage_runs, || network::k_spectrum(&k).expect("K")),
        ),
        (
            "loop poles/zeros + margins (6)",
            time(stage_runs, || {
                names
                    .iter()
                    .zip(&loops)
                    .map(|(n, l)| network::channel_margin_of(n, l, &siso::PoleZero::of(l)))
                    .collect::<Vec<_>>()
            }),
        ),
        (
            "MIMO sweeps (Σ NI/SNI, Σc PR)",
            time(stage_runs, || {
                let (pp, cp) = (mimo::Poles::of(&pss), mimo::Poles::of(&css));
                (
                    mimo::sweep_ni_of(&pss, &pp, &so),
                    mimo::sweep_passive_of(&css, &cp, &so),
                )
            }),
        ),
        (
            "Hamiltonian test of Σ",
            time(stage_runs, || {
                hamiltonian::hamiltonian_ni_of(&pss, &plant_poles, so.rel_tol).ok()
            }),
        ),
        (
            "winding at beta, 0.99/1.01 beta* (Routh)",
            time(stage_runs, || {
                network::winding_diagonal_betas(
                    &loops,
                    &loop_pz,
                    &ks.eigenvalues,
                    &[beta, 0.99 * bs, 1.01 * bs],
                    &wo,
                )
                .len()
            }),
        ),
        (
            "  the same by the sampled reference count",
            time(stage_runs, || {
                [beta, 0.99 * bs, 1.01 * bs]
                    .iter()
                    .map(|&b| {
                        network::winding_sampled_diagonal(&loops, &loop_pz, &ks.eigenvalues, b, &wo)
                            .z_closed
                    })
                    .sum::<i64>()
            }),
        ),
        (
            "loci (2000 frequencies)",
            time(stage_runs, || {
                let om = network::log_grid(grid[1], grid[grid.len() - 2], input.omega.loci_points);
                network::loci_diagonal(&names, &loops, &ks.eigenvalues, &om)
            }),
        ),
    ];
    for (name, (m, n)) in &stages {
        println!(
            "  {name:<42} median {:8.1} us  min {:8.1} us",
            m * 1e6,
            n * 1e6
        );
    }

    // ---- 2. scaling with the number of agents ----
    println!(
        "agents  eig(K) median [ms]  analyze() median [ms]  min [ms]  analyze/eig  winding x3 [ms]  runs"
    );
    for &n in &agents {
        let kn = path_k(n);
        let r = if n <= 100 { 21 } else { 3 };
        let (me, _) = time(r, || network::k_spectrum(&kn).expect("K"));
        let inp = an::AnalysisInput::new(plant.clone(), ctrl.clone(), kn.clone(), beta);
        let (ma, mi) = time(r, || an::analyze(&inp).expect("analyze"));
        // The three winding counts of this network alone (β, 0.99 β*, 1.01 β*).
        let rep = an::analyze(&inp).expect("analyze");
        let (kev, bn) = (rep.network.k_eigenvalues, rep.beta_star.unwrap_or(1.0));
        let (mw, _) = time(r, || {
            network::winding_diagonal_betas(
                &loops,
                &loop_pz,
                &kev,
                &[beta, 0.99 * bn, 1.01 * bn],
                &wo,
            )
            .len()
        });
        println!(
            "{n:>6}  {:>18.3}  {:>21.3}  {:>8.3}  {:>11.2}  {:>15.3}  {r:>4}",
            me * 1e3,
            ma * 1e3,
            mi * 1e3,
            ma / me,
            mw * 1e3
        );
    }

    // ---- 3. fast path against brute force ----
    if skip_brute {
        return;
    }
    let omega = network::logspace(1e-6, 1e5, 10_000);
    // Fast path: one symmetric EVD of K, per-channel SISO evaluations, exact crossings,
    // winding from the factors' Routh arrays.
    let fast = || {
        let ks = network::k_spectrum(&k).expect("K");
        let loci = network::loci_diagonal(&names, &loops, &ks.eigenvalues, &omega);
        let margins: Vec<_> = names
            .iter()
            .zip(&loops)
            .map(|(n, l)| network::channel_margin(n, l))
            .collect();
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
            let m = DMatrix::from_fn(6, 6, |i, j| {
                if i == j {
                    loops[i].freq_response(w)
                } else {
                    Complex::new(0.0, 0.0)
                }
            });
            let big = kc.kronecker(&m);
            let mut ev = offboard::lti::eigenvalues_complex(&big).expect("eig");
            ev.sort_by(|a, b| a.re.total_cmp(&b.re));
            let det: Complex<f64> = ev
                .iter()
                .fold(Complex::new(1.0, 0.0), |acc, z| acc * (z * beta + 1.0));
            let a = det.arg();
            let mut d = a - prev_arg;
            while d > std::f64::consts::PI {
                d -= 2.0 * std::f64::consts::PI;
            }
            while d < -std::f64::consts::PI {
                d += 2.0 * std::f64::consts::PI;
            }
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
        Some((bs, k)) => println!(
            "fast path: beta* = {bs:.4} (critical channel {}), Z(beta = 1) = {}",
            names[k], r.2
        ),
        None => println!("fast path: no finite beta*, Z(beta = 1) = {}", r.2),
    }
    println!(
        "brute force: beta* ~ {:.4} (from sampled crossings, grid-limited), det(I + L) phase change {:.3} rad",
        b.1, b.0
    );
    let (mf, _) = time(21, fast);
    let (mb, _) = time(3, brute);
    println!("fast (Kronecker + exact crossings + Routh winding, 10,000 frequencies):    median {:.3} ms over 21 runs", mf * 1e3);
    println!("brute force (36x36 complex EVD per frequency):                           median {:.3} ms over 3 runs", mb * 1e3);
    println!("speed-up: {:.0}x", mb / mf);
}
