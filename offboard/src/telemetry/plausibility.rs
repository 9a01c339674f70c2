//! The telemetry plausibility filter: what a vehicle's frame must look like before the fleet
//! folds it into that vehicle's state (and so into the controller's y_i of (19)). Pure: the
//! arrival time comes in as a parameter.
//!
//! Unsigned telemetry can be sent by anyone who reaches offboard's ports, spoofing a vehicle's
//! sysid. A NaN folded into y_i makes every u_i NaN; the vehicles reject NaN setpoints, lose
//! their offboard stream and fail safe, and the formation is dropped. So a frame is dropped,
//! and counted per vehicle and reason, when it carries a non-finite value, a position beyond
//! the fence, or a position jump faster than a vehicle can move. Signing ([`crate::runtime::fleet::
//! FleetSigning`]) is what keeps out plausible lies; this filter keeps out impossible ones.

use proto::TelemetryMsg;
use serde::Serialize;

/// Positions farther than this from the origin on any axis (m) are beyond the fence. At 1e5 m
/// an f32 LOCAL_POSITION_NED still resolves 8 mm; scenario positions are bounded the same way.
pub const DEFAULT_FENCE_M: f64 = 1e5;
/// Fastest plausible vehicle speed in simulated time (m/s): above any multicopter's, so that a
/// real manoeuvre is never filtered.
pub const DEFAULT_MAX_SPEED_MPS: f64 = 50.0;
/// Slack added to every jump limit (m): arrival-time jitter, f32 rounding.
pub const JUMP_MARGIN_M: f64 = 2.0;
/// Body rates above this (rad/s) are not a vehicle's.
pub const MAX_BODY_RATE: f64 = 100.0;
/// A vehicle whose positions are all refused as jumps for this long (s of arrival time) is
/// re-anchored on the next finite position inside the fence (e.g. it was reset): the filter
/// must not lock a vehicle out forever after one lie got through.
pub const RESYNC_AFTER_S: f64 = 1.0;

/// Limits of the filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plausibility {
    /// Largest plausible |coordinate| of a position, per axis (m, NED).
    pub fence_m: f64,
    /// Fastest plausible speed per second of *arrival* time: [`DEFAULT_MAX_SPEED_MPS`] times
    /// the run's speed-up.
    pub max_speed_mps: f64,
}

impl Default for Plausibility {
    fn default() -> Plausibility {
        Plausibility {
            fence_m: DEFAULT_FENCE_M,
            max_speed_mps: DEFAULT_MAX_SPEED_MPS,
        }
    }
}

/// Why a frame was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Implausible {
    /// A NaN or infinite value.
    NonFinite,
    /// A position beyond the fence.
    BeyondFence,
    /// A jump faster than the vehicle can move.
    Jump,
}

/// Frames dropped per reason (one vehicle, or summed over a run).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct TelemetryDrops {
    /// Frames with a non-finite value.
    pub non_finite: u64,
    /// Positions beyond the fence.
    pub beyond_fence: u64,
    /// Impossible jumps.
    pub jump: u64,
    /// Refused by the signing policy (unsigned, bad signature, replay) when the fleet signs:
    /// filled in from the parser's counters by whoever reports (the filter never sees them).
    pub signing: u64,
    /// Re-anchorings after [`RESYNC_AFTER_S`] of refused jumps (not drops).
    pub resyncs: u64,
}

impl TelemetryDrops {
    /// All drops.
    pub fn total(&self) -> u64 {
        self.non_finite + self.beyond_fence + self.jump + self.signing
    }

    /// Counts one drop for `why`.
    pub fn count(&mut self, why: Implausible) {
        match why {
            Implausible::NonFinite => self.non_finite += 1,
            Implausible::BeyondFence => self.beyond_fence += 1,
            Implausible::Jump => self.jump += 1,
        }
    }

    /// Adds another set of counts.
    pub fn add(&mut self, o: &TelemetryDrops) {
        self.non_finite += o.non_finite;
        self.beyond_fence += o.beyond_fence;
        self.jump += o.jump;
        self.signing += o.signing;
        self.resyncs += o.resyncs;
    }
}

/// One vehicle's filter memory: the last accepted position and when it arrived.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlausibilityState {
    last: Option<([f64; 3], f64)>,
    /// Arrival time of the first position refused as a jump since the last accepted one.
    jumping_since: Option<f64>,
    /// Frames dropped so far.
    pub drops: TelemetryDrops,
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn opt_finite<const N: usize>(v: Option<[f64; N]>) -> bool {
    v.is_none_or(|a| finite(&a))
}

impl PlausibilityState {
    /// Checks `msg` arriving at `now_s`; `Err` means drop it (already counted).
    ///
    /// # Errors
    /// The reason the frame is not plausible.
    pub fn check(
        &mut self,
        limits: &Plausibility,
        msg: &TelemetryMsg,
        now_s: f64,
    ) -> Result<(), Implausible> {
        let r = self.judge(limits, msg, now_s);
        if let Err(why) = r {
            self.drops.count(why);
        }
        r
    }

    fn judge(
        &mut self,
        limits: &Plausibility,
        msg: &TelemetryMsg,
        now_s: f64,
    ) -> Result<(), Implausible> {
        use TelemetryMsg as T;
        let rates_ok = |w: &[f64; 3]| w.iter().all(|w| w.abs() <= MAX_BODY_RATE);
        let (finite_ok, in_range) = match msg {
            T::LocalPosition(p) => return self.position(limits, p.p_n, p.v_n, now_s),
            // Euler angles of a rotation are within pi.
            T::Attitude(a) => (
                finite(&a.euler) && finite(&a.w_b),
                a.euler
                    .iter()
                    .all(|x| x.abs() <= std::f64::consts::PI + 1e-3)
                    && rates_ok(&a.w_b),
            ),
            T::AttitudeQuaternion(q) => {
                let n = q.q_nb.iter().map(|x| x * x).sum::<f64>().sqrt();
                (
                    finite(&q.q_nb) && finite(&q.w_b),
                    (n - 1.0).abs() <= 0.1 && rates_ok(&q.w_b),
                )
            }
            T::HomePosition(h) => (
                finite(&h.p_n)
                    && h.lat_deg.is_finite()
                    && h.lon_deg.is_finite()
                    && h.alt_m.is_finite(),
                self.fence(limits, h.p_n).is_ok(),
            ),
            T::ActuatorOutputs(a) => (finite(&a.omega) && finite(&a.alpha), true),
            T::PositionTarget { target, .. } => (
                opt_finite(target.position)
                    && opt_finite(target.velocity)
                    && opt_finite(target.acceleration)
                    && opt_finite(target.yaw.map(|y| [y]))
                    && opt_finite(target.yaw_rate.map(|y| [y])),
                true,
            ),
            T::AttitudeTarget { target, .. } => (
                opt_finite(target.q)
                    && opt_finite(target.body_rates)
                    && opt_finite(target.thrust.map(|t| [t])),
                true,
            ),
            _ => (true, true),
        };
        match (finite_ok, in_range) {
            (false, _) => Err(Implausible::NonFinite),
            (true, false) => Err(Implausible::BeyondFence),
            (true, true) => Ok(()),
        }
    }

    fn fence(&self, limits: &Plausibility, p: [f64; 3]) -> Result<(), Implausible> {
        if p.iter().all(|x| x.abs() <= limits.fence_m) {
            Ok(())
        } else {
            Err(Implausible::BeyondFence)
        }
    }

    fn position(
        &mut self,
        limits: &Plausibility,
        p: [f64; 3],
        v: [f64; 3],
        now_s: f64,
    ) -> Result<(), Implausible> {
        if !(finite(&p) && finite(&v)) {
            return Err(Implausible::NonFinite);
        }
        self.fence(limits, p)?;
        if v.iter().any(|x| x.abs() > DEFAULT_MAX_SPEED_MPS) {
            return Err(Implausible::BeyondFence);
        }
        if let Some((q, t)) = self.last {
            let dt = (now_s - t).max(0.0);
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            if d > limits.max_speed_mps * dt + JUMP_MARGIN_M {
                let since = *self.jumping_since.get_or_insert(now_s);
                if now_s - since < RESYNC_AFTER_S {
                    return Err(Implausible::Jump);
                }
                self.drops.resyncs += 1;
            }
        }
        self.last = Some((p, now_s));
        self.jumping_since = None;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proto::types::{AttitudeEuler, LocalPosition};

    fn pos(p: [f64; 3]) -> TelemetryMsg {
        TelemetryMsg::LocalPosition(LocalPosition {
            time_boot_ms: 0,
            p_n: p,
            v_n: [0.0; 3],
        })
    }

    #[test]
    fn drops_nan_inf_huge_and_jumps_keeps_motion() {
        let l = Plausibility::default();
        let mut s = PlausibilityState::default();
        assert_eq!(s.check(&l, &pos([0.0, 0.0, -2.0]), 0.0), Ok(()));
        assert_eq!(
            s.check(&l, &pos([f64::NAN, 0.0, -2.0]), 0.01),
            Err(Implausible::NonFinite)
        );
        assert_eq!(
            s.check(&l, &pos([0.0, f64::INFINITY, -2.0]), 0.01),
            Err(Implausible::NonFinite)
        );
        assert_eq!(
            s.check(&l, &pos([1e30, 0.0, -2.0]), 0.01),
            Err(Implausible::BeyondFence)
        );
        // The fence boundary: exactly at it passes the fence (then is a jump), just past it not.
        assert_eq!(
            s.check(&l, &pos([DEFAULT_FENCE_M * (1.0 + 1e-12), 0.0, 0.0]), 0.01),
            Err(Implausible::BeyondFence)
        );
        assert_eq!(
            s.check(&l, &pos([DEFAULT_FENCE_M, 0.0, 0.0]), 0.01),
            Err(Implausible::Jump)
        );
        // 50 m/s for 0.1 s + 2 m margin = 7 m: 6.9 m passes, 7.1 m is a jump.
        assert_eq!(
            s.check(&l, &pos([7.1, 0.0, -2.0]), 0.1),
            Err(Implausible::Jump)
        );
        assert_eq!(s.check(&l, &pos([6.9, 0.0, -2.0]), 0.1), Ok(()));
        let att = TelemetryMsg::Attitude(AttitudeEuler {
            time_boot_ms: 0,
            euler: [0.0, f64::NAN, 0.0],
            w_b: [0.0; 3],
        });
        assert_eq!(s.check(&l, &att, 0.2), Err(Implausible::NonFinite));
        assert_eq!(
            s.drops,
            TelemetryDrops {
                non_finite: 3,
                beyond_fence: 2,
                jump: 2,
                signing: 0,
                resyncs: 0
            }
        );
    }

    #[test]
    fn a_vehicle_that_really_moved_is_re_anchored_after_a_second() {
        let l = Plausibility::default();
        let mut s = PlausibilityState::default();
        assert!(s.check(&l, &pos([0.0; 3]), 0.0).is_ok());
        for k in 1..50 {
            assert_eq!(
                s.check(&l, &pos([500.0, 0.0, 0.0]), 0.001 + f64::from(k) * 0.02),
                Err(Implausible::Jump)
            );
        }
        // The first refusal was at 0.021 s: still refused just under a second later.
        assert_eq!(
            s.check(&l, &pos([500.0, 0.0, 0.0]), 1.0),
            Err(Implausible::Jump)
        );
        assert!(s.check(&l, &pos([500.0, 0.0, 0.0]), 1.03).is_ok());
        assert_eq!((s.drops.jump, s.drops.resyncs), (50, 1));
        assert!(s.check(&l, &pos([500.1, 0.0, 0.0]), 1.05).is_ok());
    }
}
