//! Benchmark: cost of one control cycle of the distributed law (19) ([`FormationController::step`],
//! all agents, six channels each) for 10 / 100 / 1,000 / 10,000 agents on sparse graphs (a ring
//! plus N/4 random chords from a fixed-seed generator, agent 0 pinned), with the paper's
//! controller channels n1..n6 discretised by ZOH at 1 kHz. Prints the median ns per cycle and
//! per agent, and the log-log slope of ns/cycle from 100 to 10,000 agents (1.0 = linear).
//!
//! `cargo run --release -p offboard --example bench_controller [-- --quick]`
//!
//! Also times the one-off graph construction (`Graph::new`), which is not per cycle.

use offboard::analysis::paper;
use offboard::controller::{Discretisation, FormationController};
use offboard::graph::{Edge, Graph};
use offboard::linear::Channels;
use offboard::runner::CHANNELS;
use std::collections::HashSet;
use std::hint::black_box;
use std::time::Instant;

/// splitmix64: deterministic chords without a rand dependency.
fn splitmix64(s: &mut u64) -> u64 {
    *s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *s;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Ring 0-1-...-(n-1)-0 plus n/4 distinct random chords (seeded): mean degree 2.5.
fn sparse_edges(n: usize, seed: u64) -> Vec<Edge> {
    let mut edges: Vec<Edge> = (0..n)
        .map(|k| Edge {
            i: k,
            j: (k + 1) % n,
            w: 1.0,
        })
        .collect();
    if n < 3 {
        edges.truncate(n.saturating_sub(1));
        return edges;
    }
    let mut seen: HashSet<(usize, usize)> =
        edges.iter().map(|e| (e.i.min(e.j), e.i.max(e.j))).collect();
    let mut s = seed;
    let mut chords = n / 4;
    let mut tries = 0;
    while chords > 0 && tries < 100 * n {
        tries += 1;
        let a = (splitmix64(&mut s) % n as u64) as usize;
        let b = (splitmix64(&mut s) % n as u64) as usize;
        let key = (a.min(b), a.max(b));
        if a != b && seen.insert(key) {
            edges.push(Edge {
                i: key.0,
                j: key.1,
                w: 1.0,
            });
            chords -= 1;
        }
    }
    edges
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> anyhow::Result<()> {
    let quick = std::env::args().any(|a| a == "--quick");
    let ctrl: Channels = paper::controller()
        .try_into()
        .map_err(|_| anyhow::anyhow!("six controller channels"))?;
    let dt = 1e-3;
    let sizes = [10usize, 100, 1_000, 10_000];
    // About the same number of agent-cycles per repeat for every size.
    let agent_cycles: usize = if quick { 2_000_000 } else { 10_000_000 };
    let repeats = if quick { 3 } else { 7 };
    println!(
        "{:>7} {:>7} {:>8} {:>8} {:>14} {:>12} {:>14}",
        "agents", "edges", "cycles", "repeats", "ns/cycle", "ns/agent", "graph_new_ms"
    );
    let mut per_cycle = Vec::new();
    for &n in &sizes {
        let edges = sparse_edges(n, 0x5EED ^ n as u64);
        let n_edges = edges.len();
        let mut pin = vec![0.0; n];
        pin[0] = 1.0;
        let t0 = Instant::now();
        let graph = Graph::new(n, edges, pin)?;
        let graph_ms = t0.elapsed().as_secs_f64() * 1e3;
        let mut fc = FormationController::new(&graph, &ctrl, 1.0, false, dt, Discretisation::Zoh)?;
        // Outputs near the formation, fixed over the run (the cost does not depend on values).
        let y: Vec<[f64; CHANNELS]> = (0..n)
            .map(|i| std::array::from_fn(|c| 0.01 * ((i * 7 + c * 3) % 11) as f64))
            .collect();
        let h: Vec<[f64; CHANNELS]> = (0..n)
            .map(|i| std::array::from_fn(|c| if c < 2 { i as f64 } else { 0.0 }))
            .collect();
        let r = [1.0, 2.0, -2.0, 0.0, 0.0, 0.0];
        let mut u = vec![[0.0; CHANNELS]; n];
        let cycles = (agent_cycles / n).max(10);
        let mut samples = Vec::with_capacity(repeats);
        for _ in 0..repeats {
            fc.reset();
            let start = Instant::now();
            for _ in 0..cycles {
                fc.step(black_box(&y), &h, &r, &mut u);
                black_box(&mut u);
            }
            samples.push(start.elapsed().as_secs_f64() * 1e9 / cycles as f64);
        }
        let ns = median(&mut samples);
        per_cycle.push(ns);
        println!(
            "{n:>7} {n_edges:>7} {cycles:>8} {repeats:>8} {ns:>14.1} {:>12.2} {graph_ms:>14.2}",
            ns / n as f64
        );
    }
    let slope = (per_cycle[3] / per_cycle[1]).ln() / (10_000f64 / 100.0).ln();
    println!("log-log slope of ns/cycle, 100 -> 10,000 agents: {slope:.3} (1.0 = linear)");
    Ok(())
}
