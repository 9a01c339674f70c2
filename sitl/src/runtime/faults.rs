//! Injectable link faults (issue 7): packet loss (%), latency and jitter (ms) per link and per
//! direction, deterministic from a seed. The runtime passes every inbound datagram through one
//! [`FaultChannel`] before the parser and every outbound datagram (per destination) through
//! another before `send_to`; delayed datagrams wait in a queue ordered by release time. No
//! sockets or clocks here: the caller gives `now`.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

/// Fault settings of one link (both directions get the same, each with its own random stream).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaultSpec {
    /// Probability of dropping a datagram, percent (0..=100).
    pub loss_pct: f64,
    /// Fixed delay added to every datagram that is not dropped, ms.
    pub latency_ms: f64,
    /// Extra delay, uniform in [-jitter, +jitter] ms around the latency (clamped at 0), so
    /// datagrams may be reordered as on a real network.
    pub jitter_ms: f64,
}

impl FaultSpec {
    /// True when the spec changes nothing (the runtime then skips the queue entirely).
    pub fn is_clean(&self) -> bool {
        self.loss_pct <= 0.0 && self.latency_ms <= 0.0 && self.jitter_ms <= 0.0
    }
}

/// Upper bound on queued datagrams per channel: beyond it new ones are dropped (and counted),
/// so a huge latency under a flood cannot grow memory without bound.
pub const MAX_QUEUED: usize = 4096;

/// One direction of one link: decides drop/delay from a seeded stream and holds the delayed
/// datagrams.
#[derive(Debug, Clone)]
pub struct FaultChannel {
    /// Loss, latency and jitter of this direction.
    pub spec: FaultSpec,
    rng: u64,
    /// (release time, destination or source, bytes), sorted by release time.
    queue: Vec<(Instant, SocketAddr, Vec<u8>)>,
    /// Datagrams dropped by the loss model (or a full queue).
    pub dropped: u64,
    /// Datagrams passed on (at once or after their delay).
    pub passed: u64,
}

impl FaultChannel {
    /// A channel with its own random stream: `seed` and `stream` (e.g. link*2 + direction) give
    /// independent, reproducible decision sequences.
    pub fn new(spec: FaultSpec, seed: u64, stream: u64) -> FaultChannel {
        // splitmix64 of (seed, stream): distinct non-zero xorshift states.
        let mut z = seed
            ^ stream
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(0x6A09_E667_F3BC_C909);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        FaultChannel {
            spec,
            rng: z | 1,
            queue: Vec::new(),
            dropped: 0,
            passed: 0,
        }
    }

    /// Uniform in [0, 1) (xorshift64*, 53 bits).
    fn uniform(&mut self) -> f64 {
        self.rng ^= self.rng >> 12;
        self.rng ^= self.rng << 25;
        self.rng ^= self.rng >> 27;
        (self.rng.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The fate of the next datagram: `None` = dropped, `Some(delay)`. Two draws per datagram
    /// whatever the spec, so changing only the latency does not change which datagrams are lost.
    pub fn decide(&mut self) -> Option<Duration> {
        let (u_loss, u_jit) = (self.uniform(), self.uniform());
        if u_loss * 100.0 < self.spec.loss_pct {
            self.dropped += 1;
            return None;
        }
        let ms = (self.spec.latency_ms + self.spec.jitter_ms * (2.0 * u_jit - 1.0)).max(0.0);
        Some(Duration::from_secs_f64(ms * 1e-3))
    }

    /// Offers one datagram at `now`; it is dropped, or queued until `now + delay`. Collect what
    /// is due with [`FaultChannel::pop_due`].
    pub fn push(&mut self, now: Instant, addr: SocketAddr, data: &[u8]) {
        let Some(delay) = self.decide() else { return };
        if self.queue.len() >= MAX_QUEUED {
            self.dropped += 1;
            return;
        }
        let at = now + delay;
        // After every entry released no later than `at`: equal delays keep their order.
        let i = self.queue.partition_point(|(t, _, _)| *t <= at);
        self.queue.insert(i, (at, addr, data.to_vec()));
    }

    /// The next datagram whose release time has come, oldest first.
    pub fn pop_due(&mut self, now: Instant) -> Option<(SocketAddr, Vec<u8>)> {
        if self.queue.first().is_some_and(|(t, _, _)| *t <= now) {
            let (_, a, d) = self.queue.remove(0);
            self.passed += 1;
            Some((a, d))
        } else {
            None
        }
    }

    /// Datagrams waiting.
    pub fn queued(&self) -> usize {
        self.queue.len()
    }
}

/// Both directions of one link.
#[derive(Debug, Clone)]
pub struct LinkFaults {
    /// Received datagrams, before the parser.
    pub inbound: FaultChannel,
    /// Datagrams to send, per destination, before `send_to`.
    pub outbound: FaultChannel,
}

impl LinkFaults {
    /// Faults of link `link` (0 API, 1 GCS) with `spec`, streams derived from `seed`.
    pub fn new(spec: FaultSpec, seed: u64, link: usize) -> LinkFaults {
        LinkFaults {
            inbound: FaultChannel::new(spec, seed, 2 * link as u64),
            outbound: FaultChannel::new(spec, seed, 2 * link as u64 + 1),
        }
    }

    /// Changes the spec of both directions (PARAM_SET); the random streams continue.
    pub fn set_spec(&mut self, spec: FaultSpec) {
        self.inbound.spec = spec;
        self.outbound.spec = spec;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn addr() -> SocketAddr {
        "127.0.0.1:1".parse().unwrap()
    }

    #[test]
    fn loss_rate_matches_spec_within_binomial_bounds() {
        let spec = FaultSpec {
            loss_pct: 20.0,
            ..Default::default()
        };
        let mut c = FaultChannel::new(spec, 42, 0);
        let n = 100_000;
        let lost = (0..n).filter(|_| c.decide().is_none()).count() as f64;
        // sigma = sqrt(n p (1-p)) = 126.5; 5 sigma.
        assert!((lost - 0.2 * n as f64).abs() < 5.0 * 126.5, "{lost}");
        assert_eq!(c.dropped as f64, lost);
    }

    #[test]
    fn same_seed_same_decisions_other_seed_other_decisions() {
        let spec = FaultSpec {
            loss_pct: 50.0,
            latency_ms: 10.0,
            jitter_ms: 5.0,
        };
        let run = |seed, stream| {
            let mut c = FaultChannel::new(spec, seed, stream);
            (0..64).map(|_| c.decide()).collect::<Vec<_>>()
        };
        assert_eq!(run(1, 0), run(1, 0));
        assert_ne!(run(1, 0), run(2, 0));
        assert_ne!(run(1, 0), run(1, 1));
    }

    #[test]
    fn latency_and_jitter_bounds() {
        let spec = FaultSpec {
            loss_pct: 0.0,
            latency_ms: 30.0,
            jitter_ms: 10.0,
        };
        let mut c = FaultChannel::new(spec, 3, 0);
        let d: Vec<f64> = (0..10_000)
            .map(|_| c.decide().unwrap().as_secs_f64() * 1e3)
            .collect();
        assert!(d.iter().all(|x| (20.0 - 1e-9..=40.0 + 1e-9).contains(x)));
        let mean = d.iter().sum::<f64>() / d.len() as f64;
        // Uniform on [20, 40]: sigma of the mean = (20 / sqrt 12) / 100 = 0.058 ms.
        assert!((mean - 30.0).abs() < 0.3, "{mean}");
        // Jitter larger than the latency clamps at zero, never negative.
        let mut z = FaultChannel::new(
            FaultSpec {
                jitter_ms: 5.0,
                ..Default::default()
            },
            3,
            0,
        );
        assert!((0..1000).all(|_| z.decide().is_some()));
    }

    #[test]
    fn queue_releases_in_time_order_and_only_when_due() {
        let spec = FaultSpec {
            latency_ms: 10.0,
            ..Default::default()
        };
        let mut c = FaultChannel::new(spec, 0, 0);
        let t0 = Instant::now();
        c.push(t0, addr(), b"a");
        c.push(t0 + Duration::from_millis(1), addr(), b"b");
        assert!(c.pop_due(t0 + Duration::from_millis(9)).is_none());
        assert_eq!(c.pop_due(t0 + Duration::from_millis(10)).unwrap().1, b"a");
        assert!(c.pop_due(t0 + Duration::from_millis(10)).is_none());
        assert_eq!(c.pop_due(t0 + Duration::from_millis(11)).unwrap().1, b"b");
        assert_eq!((c.passed, c.queued()), (2, 0));
    }

    #[test]
    fn clean_spec_passes_at_once_and_full_queue_drops() {
        let mut c = FaultChannel::new(FaultSpec::default(), 0, 0);
        let t0 = Instant::now();
        c.push(t0, addr(), b"x");
        assert_eq!(c.pop_due(t0).unwrap().1, b"x");
        let mut slow = FaultChannel::new(
            FaultSpec {
                latency_ms: 1e6,
                ..Default::default()
            },
            0,
            0,
        );
        for _ in 0..MAX_QUEUED + 10 {
            slow.push(t0, addr(), b"y");
        }
        assert_eq!((slow.queued(), slow.dropped), (MAX_QUEUED, 10));
    }
}
