//! Prints single-thread vehicle-steps per second of the full core step for fleets of 1, 100
//! and 10000 vehicles: `cargo run --release -p sitl --example bench_core [-- --quick]`.
//! Wall-clock figures are medians over repeats; the cpu columns count only the time the thread
//! was on a core (Linux `CLOCK_THREAD_CPUTIME_ID`), which is what matters on a shared machine.

use sitl::core::bench;

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    // Keep every fleet at about the same total work (5e6 vehicle-steps) per repeat.
    let total: usize = if quick { 1_000_000 } else { 5_000_000 };
    let repeats = if quick { 3 } else { 5 };
    println!(
        "size_of::<Vehicle>() = {} bytes",
        std::mem::size_of::<sitl::core::Vehicle>()
    );
    println!(
        "{:>9} {:>8} {:>8} {:>16} {:>12} {:>16} {:>22}",
        "vehicles",
        "steps",
        "repeats",
        "veh-steps/s",
        "ns/step",
        "cpu ns/step",
        "veh-steps/s (cpu)"
    );
    for vehicles in [1usize, 100, 10_000] {
        let steps = (total / vehicles).max(1);
        let r = bench::run(vehicles, steps, repeats);
        let cpu = r.cpu_ns_per_step_median;
        println!(
            "{:>9} {:>8} {:>8} {:>16.0} {:>12.1} {:>16} {:>22}",
            r.vehicles,
            r.steps,
            repeats,
            r.steps_per_s_median,
            r.ns_per_step_median,
            cpu.map_or("n/a".into(), |c| format!("{c:.1}")),
            cpu.map_or("n/a".into(), |c| format!("{:.0}", 1e9 / c)),
        );
    }
}
