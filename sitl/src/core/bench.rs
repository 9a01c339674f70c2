//! Single-thread throughput benchmark of the full vehicle step (SMC, allocation, actuators,
//! RK4, ground contact) over a fleet stepped together, one vehicle at a time ([`run_profile`],
//! the scalar [`Vehicle::step`]) or in chunks of four or eight ([`run_profile_batch`],
//! [`super::batch`]).
//! Not pure: it reads the clock.

use super::batch::{self, SimdPath};
use super::sensors::Profile;
use super::smc::Setpoint;
use super::vehicle::Vehicle;
use super::{SmcGains, VehicleParams, DEFAULT_DT};
use proto::clock::thread_cpu_ns;
use std::time::Instant;

/// Medians over `repeats`; `samples` are vehicle-steps per second (wall clock) of each repeat.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchReport {
    /// Vehicles stepped together.
    pub vehicles: usize,
    /// Steps per vehicle per repeat.
    pub steps: usize,
    /// Median vehicle-steps per second (wall clock).
    pub steps_per_s_median: f64,
    /// Median wall time per vehicle-step (ns).
    pub ns_per_step_median: f64,
    /// Vehicle-steps per second of each repeat.
    pub samples: Vec<f64>,
    /// Median on-CPU time per vehicle-step (ns) of the stepping thread (Linux
    /// `CLOCK_THREAD_CPUTIME_ID`), which is not inflated when other processes share the core;
    /// None where unavailable.
    pub cpu_ns_per_step_median: Option<f64>,
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Steps `vehicles` hovering tricopters `steps` times at 1 kHz, `repeats` times, each vehicle
/// chasing a setpoint 0.5 m away (so the SMC, allocation and actuators do real work). Fleet and
/// setpoints are built before timing; the timed loop allocates nothing.
pub fn run(vehicles: usize, steps: usize, repeats: usize) -> BenchReport {
    run_profile(vehicles, steps, repeats, Profile::Ideal)
}

/// [`run`] with every vehicle flying on the sensors and estimator of `profile` (vehicle i
/// seeded with i), so the cost of the realism is the difference to `Profile::Ideal`.
pub fn run_profile(vehicles: usize, steps: usize, repeats: usize, profile: Profile) -> BenchReport {
    run_with(vehicles, steps, repeats, profile, None)
}

/// [`run_profile`] with the fleet stepped by a [`batch::Batch`] on `path` (same vehicles,
/// same setpoints, same trajectories).
pub fn run_profile_batch(
    vehicles: usize,
    steps: usize,
    repeats: usize,
    profile: Profile,
    path: SimdPath,
) -> BenchReport {
    run_with(vehicles, steps, repeats, profile, Some(path))
}

fn run_with(
    vehicles: usize,
    steps: usize,
    repeats: usize,
    profile: Profile,
    batch: Option<SimdPath>,
) -> BenchReport {
    let vehicles = vehicles.max(1);
    let steps = steps.max(1);
    let repeats = repeats.max(1);
    let mut samples = Vec::with_capacity(repeats);
    let mut cpu_samples = Vec::with_capacity(repeats);
    let mut checksum = 0.0;
    for _ in 0..repeats {
        let mut fleet: Vec<Vehicle> = (0..vehicles)
            .map(|i| {
                let p = [2.0 * (i % 100) as f64, 2.0 * (i / 100) as f64, -2.0];
                let mut v =
                    Vehicle::new_hovering(VehicleParams::default(), SmcGains::default(), p, 0.0)
                        .expect("default parameters are valid");
                v.set_profile(profile, i as u64)
                    .expect("profile defaults are valid");
                v
            })
            .collect();
        let sps: Vec<Setpoint> = fleet
            .iter()
            .map(|v| {
                let p = v.state().p_n;
                Setpoint::hold([p[0] + 0.5, p[1] - 0.3, p[2] - 0.2], 0.1)
            })
            .collect();
        let cpu0 = thread_cpu_ns();
        let start = Instant::now();
        if let Some(path) = batch {
            let mut b = batch::Batch::with_path(path);
            for _ in 0..steps {
                b.step(&mut fleet, std::hint::black_box(&sps), DEFAULT_DT);
            }
        } else {
            for _ in 0..steps {
                for (v, sp) in fleet.iter_mut().zip(sps.iter()) {
                    v.step(DEFAULT_DT, std::hint::black_box(sp));
                }
            }
        }
        let el = start.elapsed().as_secs_f64();
        if let (Some(a), Some(b)) = (cpu0, thread_cpu_ns()) {
            cpu_samples.push(b.saturating_sub(a) as f64 / (vehicles * steps) as f64);
        }
        checksum += fleet.iter().map(|v| v.state().p_n[0]).sum::<f64>();
        samples.push((vehicles * steps) as f64 / el.max(1e-12));
    }
    std::hint::black_box(checksum);
    let mut s = samples.clone();
    let med = median(&mut s);
    let cpu_ns_per_step_median = if cpu_samples.len() == repeats {
        Some(median(&mut cpu_samples))
    } else {
        None
    };
    BenchReport {
        vehicles,
        steps,
        steps_per_s_median: med,
        ns_per_step_median: 1e9 / med,
        samples,
        cpu_ns_per_step_median,
    }
}
