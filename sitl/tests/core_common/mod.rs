//! Shared helpers for the core_* integration tests: a tiny PRNG and step-response metrics.
#![allow(
    dead_code,
    reason = "helpers shared by several test files; each file uses a part of them"
)]

use sitl::core::{Setpoint, SmcGains, Vehicle, VehicleParams, VehicleState};

/// splitmix64, deterministic, no rand crate.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
}

pub const DT: f64 = 1e-3;
pub const HOVER: [f64; 3] = [0.0, 0.0, -5.0];

pub fn hovering(gains: SmcGains) -> Vehicle {
    Vehicle::new_hovering(VehicleParams::default(), gains, HOVER, 0.0).expect("valid defaults")
}

/// Runs `seconds` of sim time at 1 kHz and returns every state.
pub fn fly(v: &mut Vehicle, sp: &Setpoint, seconds: f64) -> Vec<VehicleState> {
    let n = (seconds / DT).round() as usize;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        v.step(DT, sp);
        out.push(*v.state());
    }
    out
}

/// Step-response figures of a signal that starts at y0 and is asked to go to y1.
#[derive(Debug)]
pub struct StepMetrics {
    /// Largest excursion beyond y1, as a fraction of |y1 - y0|.
    pub overshoot: f64,
    /// Last time outside the +-2 % band (s from the step).
    pub settling_s: f64,
    /// |y(end) - y1| / |y1 - y0|.
    pub final_error: f64,
}

pub fn step_metrics(t: &[f64], y: &[f64], y0: f64, y1: f64) -> StepMetrics {
    let span = (y1 - y0).abs();
    let dir = (y1 - y0).signum();
    let mut overshoot: f64 = 0.0;
    let mut settling_s = 0.0;
    for (ti, yi) in t.iter().zip(y) {
        overshoot = overshoot.max(dir * (yi - y1) / span);
        if (yi - y1).abs() > 0.02 * span {
            settling_s = *ti;
        }
    }
    let final_error = (y.last().copied().unwrap_or(y0) - y1).abs() / span;
    StepMetrics {
        overshoot,
        settling_s,
        final_error,
    }
}
