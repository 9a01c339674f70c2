//! Lockstep (`sitl --lockstep`, docs/lockstep.md): each vehicle's sim clock advances only to
//! the instant its clock master granted with SYSTEM_TIME.time_boot_ms on the API link, and the
//! vehicle answers every grant with LOCAL_POSITION_NED + ATTITUDE stamped with the instant
//! reached. The stepping loop (`step_loop` in the runtime) reads the grants; this file holds the
//! per-vehicle state and the rules (who is master, monotone grants) with no sockets or clocks:
//! the wall instant of an arrival is passed in, for the watchdog only.

use super::vehicle::LINK_API;
use std::time::{Duration, Instant};

/// No grant for this long (wall): the fleet is "held" and says so on stderr and by STATUSTEXT.
pub const WATCHDOG: Duration = Duration::from_secs(2);
/// While held, a HEARTBEAT goes out on every link this often (wall), so a controller that
/// listens (PX4-style Listen endpoint) learns the vehicle's address, and a GCS still sees it.
pub const HELD_HEARTBEAT: Duration = Duration::from_secs(1);
/// Before any grant the HEARTBEAT is sent this often instead: a controller started with (or
/// just after) the fleet binds its sockets after sitl's READY lines, missing the first one, and
/// could otherwise wait a whole second to hear the vehicles.
pub const FIRST_HEARTBEAT: Duration = Duration::from_millis(100);
/// Minimum wall time between two watchdog messages.
pub const WATCHDOG_REPEAT: Duration = Duration::from_secs(10);

/// One vehicle's lockstep clock state.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Grant {
    /// (sysid, compid) of the clock master: the first sender of SYSTEM_TIME on the API link.
    /// A restarted controller with the same identity is the same master.
    pub master: Option<(u8, u8)>,
    /// The latest granted instant, ms of sim time (grants never move it back).
    pub granted_ms: u64,
    /// A grant arrived that has not been answered yet.
    pub reply_due: bool,
    /// Wall instant of the latest accepted grant (watchdog).
    pub last_grant: Option<Instant>,
    /// SYSTEM_TIMEs ignored: from another sender than the master, or on the GCS link.
    pub ignored: u64,
}

impl Grant {
    /// A SYSTEM_TIME from `source` on `link` at wall instant `now`. Only the master's, on the API
    /// link, moves the clock; a grant at or before the current one is answered again (the
    /// master resends a grant whose answer it lost). Returns whether it was accepted.
    pub fn on_system_time(
        &mut self,
        link: usize,
        source: (u8, u8),
        time_boot_ms: u32,
        now: Instant,
    ) -> bool {
        if link != LINK_API || self.master.is_some_and(|m| m != source) {
            self.ignored += 1;
            return false;
        }
        self.master = Some(source);
        self.granted_ms = self.granted_ms.max(u64::from(time_boot_ms));
        self.reply_due = true;
        self.last_grant = Some(now);
        true
    }

    /// Physics steps of length `dt` the vehicle may have taken: the last step at or before the
    /// granted instant (the nanosecond slack absorbs `ms * 1e-3 / dt` rounding).
    pub fn granted_steps(&self, dt: f64) -> u64 {
        ((self.granted_ms as f64 * 1e-3) / dt + 1e-6).floor() as u64
    }
}

/// time_boot_ms of physics step `k` of length `dt`, rounded to the nearest ms (the answer to a
/// grant of T ms, taken at step round(T / dt), is stamped exactly T).
pub fn step_ms(k: u64, dt: f64) -> u32 {
    ((k as f64 * dt * 1e3).round() as u64 % (1u64 << 32)) as u32
}

/// The held/watchdog state of one stepping thread.
#[derive(Debug, Default)]
pub struct Watchdog {
    /// When the last held-state HEARTBEAT went out (wall).
    pub last_heartbeat: Option<Instant>,
    /// When the last watchdog STATUSTEXT went out (wall).
    pub last_message: Option<Instant>,
}

/// What a stepping thread must do while no grant arrives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HeldActions {
    /// A HEARTBEAT is due (links stay alive while held).
    pub heartbeat: bool,
    /// Wall time since the last grant, when the watchdog message is due.
    pub message: Option<Duration>,
}

impl Watchdog {
    /// Decides at wall instant `now`, given the latest grant any vehicle of the thread got.
    pub fn poll(&mut self, last_grant: Option<Instant>, now: Instant) -> HeldActions {
        let silent = last_grant.map(|g| now.duration_since(g));
        let held = silent.is_none_or(|s| s >= HELD_HEARTBEAT);
        let every = if last_grant.is_some() {
            HELD_HEARTBEAT
        } else {
            FIRST_HEARTBEAT
        };
        let heartbeat = held
            && self
                .last_heartbeat
                .is_none_or(|h| now.duration_since(h) >= every);
        if heartbeat {
            self.last_heartbeat = Some(now);
        }
        // Only once a master has driven the clock: before that the fleet simply waits for one.
        let message = match silent {
            Some(s)
                if s >= WATCHDOG
                    && self
                        .last_message
                        .is_none_or(|m| now.duration_since(m) >= WATCHDOG_REPEAT) =>
            {
                self.last_message = Some(now);
                Some(s)
            }
            _ => None,
        };
        HeldActions { heartbeat, message }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_first_master_on_the_api_link_moves_the_clock() {
        let now = Instant::now();
        let mut g = Grant::default();
        assert!(
            !g.on_system_time(1, (255, 190), 100, now),
            "GCS link never grants"
        );
        assert_eq!((g.master, g.granted_ms), (None, 0));
        assert!(g.on_system_time(LINK_API, (250, 191), 20, now));
        assert!(
            !g.on_system_time(LINK_API, (255, 190), 1000, now),
            "a second sender is not master"
        );
        assert_eq!(
            (g.master, g.granted_ms, g.ignored),
            (Some((250, 191)), 20, 2)
        );
        // A resent (older) grant is answered again but does not move the clock back.
        g.reply_due = false;
        assert!(g.on_system_time(LINK_API, (250, 191), 0, now));
        assert_eq!((g.granted_ms, g.reply_due), (20, true));
    }

    #[test]
    fn steps_and_stamps_are_exact_on_the_ms_grid() {
        let g = Grant {
            granted_ms: 29,
            ..Grant::default()
        };
        // 29 * 0.001 * 1e3 = 28.999999999999996 in f64: the floor would be one step short.
        assert_eq!(g.granted_steps(1e-3), 29);
        assert_eq!(step_ms(29, 1e-3), 29);
        for ms in 0..5000u32 {
            let g = Grant {
                granted_ms: u64::from(ms),
                ..Grant::default()
            };
            assert_eq!(step_ms(g.granted_steps(1e-3), 1e-3), ms);
        }
        // 400 Hz physics: a 20 ms grant is 8 steps, a 1 ms grant none.
        assert_eq!(
            Grant {
                granted_ms: 20,
                ..Grant::default()
            }
            .granted_steps(2.5e-3),
            8
        );
        assert_eq!(
            Grant {
                granted_ms: 1,
                ..Grant::default()
            }
            .granted_steps(2.5e-3),
            0
        );
    }

    #[test]
    fn watchdog_heartbeats_while_held_and_speaks_after_a_master_fell_silent() {
        let t0 = Instant::now();
        let mut w = Watchdog::default();
        // No master yet: heartbeat at once and every 100 ms, no message.
        assert_eq!(
            w.poll(None, t0),
            HeldActions {
                heartbeat: true,
                message: None
            }
        );
        assert_eq!(
            w.poll(None, t0 + Duration::from_millis(50)),
            HeldActions {
                heartbeat: false,
                message: None
            }
        );
        assert_eq!(
            w.poll(None, t0 + FIRST_HEARTBEAT),
            HeldActions {
                heartbeat: true,
                message: None
            }
        );
        // Grants flowing: nothing.
        let g = t0 + Duration::from_secs(3);
        assert_eq!(
            w.poll(Some(g), g + Duration::from_millis(10)),
            HeldActions {
                heartbeat: false,
                message: None
            }
        );
        // Held after a master: once a second only.
        assert!(w.poll(Some(g), g + HELD_HEARTBEAT).heartbeat);
        assert!(
            !w.poll(Some(g), g + HELD_HEARTBEAT + FIRST_HEARTBEAT)
                .heartbeat
        );
        // Silent for 2 s: heartbeat and the message, then the message not again for 10 s.
        let a = w.poll(Some(g), g + WATCHDOG);
        assert!(a.heartbeat && a.message == Some(WATCHDOG));
        assert_eq!(
            w.poll(Some(g), g + WATCHDOG + Duration::from_secs(1))
                .message,
            None
        );
        assert!(w
            .poll(Some(g), g + WATCHDOG + WATCHDOG_REPEAT)
            .message
            .is_some());
    }
}
