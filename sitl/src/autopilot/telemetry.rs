//! Telemetry streams and the per-link rate scheduler (SET_MESSAGE_INTERVAL), in sim time.

/// A periodic telemetry message (DESIGN.md §2 "Telemetry").
#[allow(
    missing_docs,
    reason = "each variant is the MAVLink message it streams, under its name"
)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stream {
    Heartbeat,
    SysStatus,
    ExtendedSysState,
    Attitude,
    AttitudeQuaternion,
    LocalPositionNed,
    GlobalPositionInt,
    GpsRawInt,
    VfrHud,
    HomePosition,
    BatteryStatus,
    ActuatorOutputStatus,
    ServoOutputRaw,
    PositionTargetLocalNed,
    AttitudeTarget,
    MissionCurrent,
    /// Innovation test ratios and health of the onboard estimator.
    EstimatorStatus,
    /// The simulator's truth (off by default; enable with SET_MESSAGE_INTERVAL 115).
    HilStateQuaternion,
}

impl Stream {
    /// Every stream, in the order the schedulers keep them.
    pub const ALL: [Stream; 18] = [
        Stream::Heartbeat,
        Stream::SysStatus,
        Stream::ExtendedSysState,
        Stream::Attitude,
        Stream::AttitudeQuaternion,
        Stream::LocalPositionNed,
        Stream::GlobalPositionInt,
        Stream::GpsRawInt,
        Stream::VfrHud,
        Stream::HomePosition,
        Stream::BatteryStatus,
        Stream::ActuatorOutputStatus,
        Stream::ServoOutputRaw,
        Stream::PositionTargetLocalNed,
        Stream::AttitudeTarget,
        Stream::MissionCurrent,
        Stream::EstimatorStatus,
        Stream::HilStateQuaternion,
    ];

    /// MAVLink message id (common.xml).
    pub fn message_id(self) -> u32 {
        match self {
            Stream::Heartbeat => 0,
            Stream::SysStatus => 1,
            Stream::ExtendedSysState => 245,
            Stream::Attitude => 30,
            Stream::AttitudeQuaternion => 31,
            Stream::LocalPositionNed => 32,
            Stream::GlobalPositionInt => 33,
            Stream::GpsRawInt => 24,
            Stream::VfrHud => 74,
            Stream::HomePosition => 242,
            Stream::BatteryStatus => 147,
            Stream::ActuatorOutputStatus => 375,
            Stream::ServoOutputRaw => 36,
            Stream::PositionTargetLocalNed => 85,
            Stream::AttitudeTarget => 83,
            Stream::MissionCurrent => 42,
            Stream::EstimatorStatus => 230,
            Stream::HilStateQuaternion => 115,
        }
    }

    /// The stream of a MAVLink message id, `None` for one that is not streamed.
    pub fn from_message_id(id: u32) -> Option<Stream> {
        Stream::ALL.into_iter().find(|s| s.message_id() == id)
    }

    /// Default rate (Hz) on every link; PX4-like, with the 50 Hz position/attitude the swarm
    /// controller needs. 0 = off until a SET_MESSAGE_INTERVAL asks for it.
    pub fn default_rate_hz(self) -> f64 {
        match self {
            Stream::Heartbeat => 1.0,
            Stream::SysStatus => 1.0,
            Stream::ExtendedSysState => 2.0,
            Stream::Attitude => 50.0,
            Stream::AttitudeQuaternion => 50.0,
            Stream::LocalPositionNed => 50.0,
            Stream::GlobalPositionInt => 10.0,
            Stream::GpsRawInt => 5.0,
            Stream::VfrHud => 4.0,
            Stream::HomePosition => 0.5,
            Stream::BatteryStatus => 1.0,
            Stream::ActuatorOutputStatus => 10.0,
            Stream::ServoOutputRaw => 10.0,
            Stream::PositionTargetLocalNed => 10.0,
            Stream::AttitudeTarget => 10.0,
            Stream::MissionCurrent => 1.0,
            Stream::EstimatorStatus => 1.0,
            Stream::HilStateQuaternion => 0.0,
        }
    }

    /// The default interval (s), `None` for a stream off by default.
    pub fn default_interval_s(self) -> Option<f64> {
        let hz = self.default_rate_hz();
        (hz > 0.0).then(|| 1.0 / hz)
    }

    fn index(self) -> usize {
        Stream::ALL.iter().position(|s| *s == self).unwrap_or(0)
    }
}

const N: usize = Stream::ALL.len();

/// Why a SET_MESSAGE_INTERVAL was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IntervalError {
    /// Not a stream this vehicle sends periodically.
    UnknownMessage(u32),
    /// interval_us < -1.
    BadInterval(i64),
}

impl std::fmt::Display for IntervalError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            IntervalError::UnknownMessage(id) => write!(f, "message {id} is not streamed"),
            IntervalError::BadInterval(us) => write!(f, "interval {us} us is invalid"),
        }
    }
}

impl std::error::Error for IntervalError {}

/// Per-link scheduler: each stream has an interval (None = disabled) and a next due time.
///
/// Due times advance by whole intervals (not "now + interval"), so the mean rate is exact in sim
/// time even though polls happen only at physics steps.
#[derive(Debug, Clone)]
pub struct RateScheduler {
    interval_s: [Option<f64>; N],
    next_due: [f64; N],
    next_any: f64,
}

impl RateScheduler {
    /// Default rates, every stream first due at `now`.
    pub fn new(now: f64) -> Self {
        let mut s = RateScheduler {
            interval_s: [None; N],
            next_due: [now; N],
            next_any: now,
        };
        for st in Stream::ALL {
            s.interval_s[st.index()] = st.default_interval_s();
        }
        s.recompute_next_any();
        s
    }

    /// A scheduler with every stream disabled (used by benchmarks and by `--telemetry none`).
    pub fn silent(now: f64) -> Self {
        RateScheduler {
            interval_s: [None; N],
            next_due: [now; N],
            next_any: f64::INFINITY,
        }
    }

    /// SET_MESSAGE_INTERVAL semantics: -1 disables, 0 restores the default, > 0 sets (µs).
    ///
    /// # Errors
    /// [`IntervalError`] for a message that is not a stream or an interval below -1.
    pub fn set_interval_us(
        &mut self,
        now: f64,
        message_id: u32,
        interval_us: i64,
    ) -> Result<(), IntervalError> {
        let st =
            Stream::from_message_id(message_id).ok_or(IntervalError::UnknownMessage(message_id))?;
        let i = st.index();
        self.interval_s[i] = match interval_us {
            -1 => None,
            0 => st.default_interval_s(),
            us if us > 0 => Some(us as f64 * 1e-6),
            us => return Err(IntervalError::BadInterval(us)),
        };
        self.next_due[i] = now;
        self.recompute_next_any();
        Ok(())
    }

    /// MESSAGE_INTERVAL semantics: the interval in µs, -1 when disabled, 0 when not a stream.
    pub fn interval_us(&self, message_id: u32) -> i64 {
        match Stream::from_message_id(message_id) {
            None => 0,
            Some(st) => match self.interval_s[st.index()] {
                None => -1,
                Some(s) => (s * 1e6).round() as i64,
            },
        }
    }

    /// Appends every stream due at `now` to `out` and schedules its next emission.
    pub fn poll(&mut self, now: f64, out: &mut Vec<Stream>) {
        if now < self.next_any {
            return;
        }
        for (i, st) in Stream::ALL.iter().enumerate() {
            let Some(dt) = self.interval_s[i] else {
                continue;
            };
            if now >= self.next_due[i] {
                out.push(*st);
                self.next_due[i] += dt;
                // After a stall (or an interval change) do not burst to catch up.
                if self.next_due[i] <= now {
                    self.next_due[i] = now + dt;
                }
            }
        }
        self.recompute_next_any();
    }

    fn recompute_next_any(&mut self) {
        self.next_any = (0..N)
            .filter(|&i| self.interval_s[i].is_some())
            .map(|i| self.next_due[i])
            .fold(f64::INFINITY, f64::min);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ten_hz_gives_ten_per_second_at_1khz_polls() {
        let mut s = RateScheduler::silent(0.0);
        s.set_interval_us(0.0, 32, 100_000).unwrap();
        let mut out = Vec::new();
        for k in 0..10_000 {
            s.poll(k as f64 * 1e-3, &mut out);
        }
        assert_eq!(out.len(), 100);
    }

    #[test]
    fn disable_and_default() {
        let mut s = RateScheduler::new(0.0);
        s.set_interval_us(0.0, 0, -1).unwrap();
        assert_eq!(s.interval_us(0), -1);
        s.set_interval_us(0.0, 0, 0).unwrap();
        assert_eq!(s.interval_us(0), 1_000_000);
        assert_eq!(
            s.set_interval_us(0.0, 9999, 1000),
            Err(IntervalError::UnknownMessage(9999))
        );
        assert_eq!(
            s.set_interval_us(0.0, 32, -2),
            Err(IntervalError::BadInterval(-2))
        );
    }
}
