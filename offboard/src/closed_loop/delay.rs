//! Link latency and jitter in simulation time, for lockstep runs (docs/lockstep.md, "Link
//! latency and jitter"). Pure: the caller passes the control period index; nothing here reads a
//! clock.
//!
//! A wall-clock run injects latency L and jitter J on every sitl link, both directions: the
//! telemetry a setpoint is computed from left the vehicle L +- J earlier, and the setpoint
//! reaches the vehicle L +- J later. The controller (19) is time-invariant, so a delay on its
//! input acts on the loop like the same delay on its output; here both legs are put on the
//! setpoint: the setpoint computed at period k takes effect at period k + round((d1 + d2) / P),
//! d1, d2 drawn independently, uniform in [L - J, L + J] and clamped at 0 (sitl's
//! `runtime::faults` rule per datagram), P the control period. The draws come from a seeded
//! SplitMix64 stream per agent, so a lockstep run with latency is reproducible bit for bit.
//!
//! Which setpoint a vehicle flies: the one that arrived last (a UDP receiver keeps the newest
//! datagram, not the newest stamp): among the setpoints due by period m, the one with the
//! latest arrival period, ties to the later computed one. Jitter can therefore reorder
//! setpoints, as on a real link. Until the first one arrives the vehicle keeps what it had.

use crate::plant::CHANNELS;
use std::collections::VecDeque;

/// One agent's link: the setpoints in flight.
#[derive(Debug, Clone)]
pub struct SetpointDelay {
    latency_ms: f64,
    jitter_ms: f64,
    period_ms: f64,
    rng: u64,
    /// (arrival period, computed period, setpoint), in the order computed.
    in_flight: VecDeque<(u64, u64, [f64; CHANNELS])>,
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl SetpointDelay {
    /// `latency_ms`, `jitter_ms` one-way per leg (the scenario's `plant.sitl.link_*_ms`),
    /// `period_ms` the control period; `seed` and `agent` pick the draw stream.
    pub fn new(
        latency_ms: f64,
        jitter_ms: f64,
        period_ms: f64,
        seed: u64,
        agent: usize,
    ) -> SetpointDelay {
        let mut rng = seed ^ (agent as u64).wrapping_mul(0xD1B5_4A32_D192_ED03);
        // Decorrelate nearby seeds before the first draw.
        splitmix64(&mut rng);
        SetpointDelay {
            latency_ms: latency_ms.max(0.0),
            jitter_ms: jitter_ms.max(0.0),
            period_ms,
            rng,
            in_flight: VecDeque::new(),
        }
    }

    /// Whether this link delays anything.
    pub fn is_zero(&self) -> bool {
        self.latency_ms <= 0.0 && self.jitter_ms <= 0.0
    }

    fn leg_ms(&mut self) -> f64 {
        if self.jitter_ms <= 0.0 {
            return self.latency_ms;
        }
        // 53 random bits -> uniform in [0, 1).
        let u = (splitmix64(&mut self.rng) >> 11) as f64 / (1u64 << 53) as f64;
        (self.latency_ms + self.jitter_ms * (2.0 * u - 1.0)).max(0.0)
    }

    /// Delay of the next setpoint, whole periods.
    fn draw_periods(&mut self) -> u64 {
        let ms = self.leg_ms() + self.leg_ms();
        (ms / self.period_ms).round() as u64
    }

    /// The setpoint `u` computed at period `k`; returns the one that takes effect at period `k`
    /// (`None`: nothing arrives at `k`, the vehicle keeps flying what it had). Periods must not
    /// go backwards.
    pub fn push(&mut self, k: u64, u: [f64; CHANNELS]) -> Option<[f64; CHANNELS]> {
        let d = self.draw_periods();
        self.in_flight.push_back((k + d, k, u));
        let mut best: Option<(u64, u64, [f64; CHANNELS])> = None;
        self.in_flight.retain(|&(arrive, computed, u)| {
            if arrive > k {
                return true;
            }
            if best.is_none_or(|(a, c, _)| (arrive, computed) > (a, c)) {
                best = Some((arrive, computed, u));
            }
            false
        });
        best.map(|b| b.2)
    }

    /// Forget the setpoints in flight (the agent was released).
    pub fn clear(&mut self) {
        self.in_flight.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sp(k: u64) -> [f64; CHANNELS] {
        [k as f64, 0.0, 0.0, 0.0, 0.0, 0.0]
    }

    #[test]
    fn no_delay_is_the_identity() {
        let mut d = SetpointDelay::new(0.0, 0.0, 20.0, 1, 0);
        assert!(d.is_zero());
        for k in 0..50 {
            assert_eq!(d.push(k, sp(k)), Some(sp(k)));
        }
    }

    #[test]
    fn constant_latency_shifts_by_the_round_trip_in_whole_periods() {
        // 25 ms each way at a 20 ms period: 50 ms = 2.5 periods, rounds to 3 (half away from 0).
        for (lat, period, shift) in [
            (25.0, 20.0, 3u64),
            (20.0, 20.0, 2),
            (4.0, 20.0, 0),
            (6.0, 20.0, 1),
            (100.0, 10.0, 20),
        ] {
            let mut d = SetpointDelay::new(lat, 0.0, period, 7, 1);
            for k in 0..100u64 {
                let got = d.push(k, sp(k));
                let want = k.checked_sub(shift).map(sp);
                assert_eq!(got, want, "latency {lat} ms, period {period} ms, k = {k}");
            }
        }
    }

    #[test]
    fn jitter_stays_in_its_bounds_and_is_reproducible_per_seed() {
        let run = |seed: u64, agent: usize| {
            let mut d = SetpointDelay::new(30.0, 20.0, 10.0, seed, agent);
            let mut flying = None;
            (0..2000u64)
                .map(|k| {
                    flying = d.push(k, sp(k)).map(|u| u[0] as u64).or(flying);
                    flying
                })
                .collect::<Vec<_>>()
        };
        let a = run(3, 0);
        assert_eq!(a, run(3, 0));
        assert_ne!(a, run(4, 0));
        assert_ne!(a, run(3, 1));
        // Round trip in [2 (30 - 20), 2 (30 + 20)] ms = [20, 100] ms = 2..=10 periods. The setpoint
        // in effect at k arrived by k, so it is at least 2 periods old; the one computed at k - 10
        // has arrived by k (at k - 8 or later), and the one in effect arrived no earlier, at most
        // 10 periods after it was computed: at most 18 periods old.
        let mut ages = Vec::new();
        for (k, u) in a.iter().enumerate().skip(20) {
            let age = k as u64 - u.unwrap();
            assert!((2..=18).contains(&age), "k = {k}: age {age}");
            ages.push(age);
        }
        let mean = ages.iter().sum::<u64>() as f64 / ages.len() as f64;
        assert!(
            ages.iter().any(|&a| a <= 4) && ages.iter().any(|&a| a >= 8),
            "jitter spreads the delay: mean {mean}"
        );
    }
}
