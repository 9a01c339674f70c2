//! The mission microservice as PX4's MavlinkMissionManager runs it (upload, download, clear,
//! set-current; three stored plan types), item validation with PX4's MAV_MISSION_RESULT codes,
//! and the pure trajectory pieces that AUTO.MISSION and AUTO.RTL fly ([`Leg`], [`Runner`]).
//!
//! Pure: every entry point takes `now` in seconds. The protocol's timeouts are about the ground
//! station's patience, so the runtime gives [`MissionProtocol`] wall-clock seconds; the flight
//! pieces get sim time from the commander.

use proto::types::{mav_frame, mission_result, mission_type, MissionItem, Source};
use proto::wire::ids::cmd;

/// PX4 MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT: a request unanswered this long is sent again (s).
pub const RETRY_S: f64 = 0.25;
/// PX4 MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT: a transfer silent this long is abandoned (s).
pub const TIMEOUT_S: f64 = 5.0;
/// Most items of one plan type an upload may carry (MAV_MISSION_NO_SPACE beyond).
pub const MAX_ITEMS: u16 = 1000;

/// MISSION_STATE values (MISSION_CURRENT.mission_state).
#[allow(missing_docs, reason = "MISSION_STATE entries under MAVLink's names")]
pub mod mission_state {
    pub const NO_MISSION: u8 = 1;
    pub const NOT_STARTED: u8 = 2;
    pub const ACTIVE: u8 = 3;
    pub const PAUSED: u8 = 4;
    pub const COMPLETE: u8 = 5;
}

/// A message the protocol asks the runtime to send, to `to` on `link`.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionReply {
    /// Link index the reply goes out on (0 API, 1 GCS).
    pub link: usize,
    /// The ground station it answers.
    pub to: Source,
    /// The message.
    pub msg: MissionMsg,
}

/// What to send (each maps to one MAVLink message; `int` picks the _INT variant).
#[derive(Debug, Clone, PartialEq)]
pub enum MissionMsg {
    /// MISSION_COUNT of a plan being downloaded.
    Count {
        /// Number of items.
        count: u16,
        /// MAV_MISSION_TYPE of the plan.
        mission_type: u8,
    },
    /// MISSION_REQUEST(_INT) of the next item of an upload.
    Request {
        /// Index of the item asked for.
        seq: u16,
        /// MAV_MISSION_TYPE of the plan.
        mission_type: u8,
        /// Ask with MISSION_REQUEST_INT (the upload used MISSION_ITEM_INT).
        int: bool,
    },
    /// MISSION_ITEM(_INT) of a download.
    Item {
        /// The item.
        item: MissionItem,
        /// Send MISSION_ITEM_INT (the request was MISSION_REQUEST_INT).
        int: bool,
    },
    /// MISSION_ACK ending an upload.
    Ack {
        /// MAV_MISSION_RESULT.
        result: u8,
        /// MAV_MISSION_TYPE of the plan.
        mission_type: u8,
    },
    /// A STATUSTEXT (critical), as PX4's "WPM: ..." texts.
    Text(String),
}

/// The three stored plans.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MissionStore {
    /// The mission (MAV_MISSION_TYPE_MISSION).
    pub mission: Vec<MissionItem>,
    /// The geofence plan (MAV_MISSION_TYPE_FENCE).
    pub fence: Vec<MissionItem>,
    /// The rally points (MAV_MISSION_TYPE_RALLY).
    pub rally: Vec<MissionItem>,
}

impl MissionStore {
    /// The list of mission type `ty`, `None` for a type not stored.
    pub fn get(&self, ty: u8) -> Option<&Vec<MissionItem>> {
        match ty {
            mission_type::MISSION => Some(&self.mission),
            mission_type::FENCE => Some(&self.fence),
            mission_type::RALLY => Some(&self.rally),
            _ => None,
        }
    }

    fn get_mut(&mut self, ty: u8) -> Option<&mut Vec<MissionItem>> {
        match ty {
            mission_type::MISSION => Some(&mut self.mission),
            mission_type::FENCE => Some(&mut self.fence),
            mission_type::RALLY => Some(&mut self.rally),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
struct Upload {
    link: usize,
    partner: Source,
    mission_type: u8,
    count: u16,
    /// The next item expected (PX4 `_transfer_seq`).
    next: u16,
    items: Vec<MissionItem>,
    last_sent: f64,
    last_recv: f64,
}

#[derive(Debug, Clone, PartialEq)]
struct Download {
    link: usize,
    partner: Source,
    mission_type: u8,
    count: u16,
    /// The next request expected (PX4 `_transfer_seq`).
    next: u16,
    last_recv: f64,
}

#[derive(Debug, Clone, PartialEq)]
enum Transfer {
    Idle,
    Receiving(Upload),
    Sending(Download),
}

/// A finished upload or a clear: what changed, so the commander can act on a new mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlanChange {
    /// MAV_MISSION_TYPE of the plan that changed.
    pub mission_type: u8,
    /// The item flagged `current` in the upload (mission type only).
    pub current: Option<u16>,
}

/// The mission microservice state machine, one per vehicle (both links share it, as PX4 shares
/// one mission between its MAVLink instances).
#[derive(Debug, Clone)]
pub struct MissionProtocol {
    store: MissionStore,
    transfer: Transfer,
    /// PX4's `_int_mode`: MISSION_REQUEST_INT and _INT items unless the partner spoke legacy.
    int_mode: bool,
    out: Vec<MissionReply>,
    changes: Vec<PlanChange>,
    /// The last completed upload (partner, type, count): a resent last item gets its ACK again.
    last_upload: Option<(Source, u8, u16)>,
}

impl Default for MissionProtocol {
    fn default() -> Self {
        MissionProtocol {
            store: MissionStore::default(),
            transfer: Transfer::Idle,
            int_mode: true,
            out: Vec::new(),
            changes: Vec::new(),
            last_upload: None,
        }
    }
}

/// The frame as sent in the chosen message: as stored in MISSION_ITEM_INT (current MAVLink
/// prefers the plain global frames there and deprecates the _INT ones, so both come back as
/// uploaded), and the float frames in the legacy MISSION_ITEM, whose x/y are floats.
fn frame_for(frame: u8, int: bool) -> u8 {
    use mav_frame as f;
    match (frame, int) {
        (f::GLOBAL_INT, false) => f::GLOBAL,
        (f::GLOBAL_RELATIVE_ALT_INT, false) => f::GLOBAL_RELATIVE_ALT,
        (other, _) => other,
    }
}

/// True for the navigation commands that carry a position.
fn is_positional(command: u16) -> bool {
    matches!(
        command,
        cmd::NAV_WAYPOINT
            | cmd::NAV_LOITER_UNLIM
            | cmd::NAV_LOITER_TIME
            | cmd::NAV_LAND
            | cmd::NAV_TAKEOFF
    )
}

/// PX4's parse_mavlink_mission_item verdict for one item of plan type `ty`: `Ok` or the
/// MAV_MISSION_RESULT to answer.
///
/// # Errors
/// The MAV_MISSION_RESULT code: UNSUPPORTED (command), UNSUPPORTED_FRAME, INVALID_PARAM*.
pub fn validate_item(ty: u8, it: &MissionItem) -> Result<(), u8> {
    use mission_result as r;
    let supported = match ty {
        mission_type::MISSION => matches!(
            it.command,
            cmd::NAV_WAYPOINT
                | cmd::NAV_LOITER_UNLIM
                | cmd::NAV_LOITER_TIME
                | cmd::NAV_RETURN_TO_LAUNCH
                | cmd::NAV_LAND
                | cmd::NAV_TAKEOFF
                | cmd::DO_CHANGE_SPEED
        ),
        mission_type::FENCE => matches!(
            it.command,
            cmd::NAV_FENCE_RETURN_POINT
                | cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION
                | cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION
                | cmd::NAV_FENCE_CIRCLE_INCLUSION
                | cmd::NAV_FENCE_CIRCLE_EXCLUSION
        ),
        mission_type::RALLY => it.command == cmd::NAV_RALLY_POINT,
        _ => false,
    };
    if !supported {
        return Err(r::UNSUPPORTED);
    }
    let positional = is_positional(it.command) || ty != mission_type::MISSION;
    let global = mav_frame::is_global(it.frame) && !matches!(it.frame, 10 | 11);
    if positional {
        if !(global || it.frame == mav_frame::LOCAL_NED) {
            return Err(r::UNSUPPORTED_FRAME);
        }
        if !it.x.is_finite() || (global && it.x.abs() > 90.0) {
            return Err(r::INVALID_PARAM5_X);
        }
        if !it.y.is_finite() || (global && it.y.abs() > 180.0) {
            return Err(r::INVALID_PARAM6_Y);
        }
        if !it.z.is_finite() {
            return Err(r::INVALID_PARAM7);
        }
    } else if !(global || it.frame == mav_frame::LOCAL_NED || it.frame == mav_frame::MISSION) {
        return Err(r::UNSUPPORTED_FRAME);
    }
    match it.command {
        cmd::NAV_WAYPOINT | cmd::NAV_LOITER_TIME
            if !(it.params[0].is_nan() || it.params[0] >= 0.0) =>
        {
            Err(r::INVALID_PARAM1)
        }
        cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION | cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION
            if it.params[0].is_nan() || it.params[0] < 3.0 =>
        {
            // PX4: "Fence: too few vertices", answered MAV_MISSION_ERROR.
            Err(r::ERROR)
        }
        cmd::NAV_FENCE_CIRCLE_INCLUSION | cmd::NAV_FENCE_CIRCLE_EXCLUSION
            if it.params[0].is_nan() || it.params[0] <= 0.0 =>
        {
            Err(r::INVALID_PARAM1)
        }
        _ => Ok(()),
    }
}

impl MissionProtocol {
    /// The stored plans.
    pub fn store(&self) -> &MissionStore {
        &self.store
    }

    /// True while an upload or download is in progress.
    pub fn busy(&self) -> bool {
        self.transfer != Transfer::Idle
    }

    /// Replies to send since the last call.
    pub fn take_replies(&mut self) -> Vec<MissionReply> {
        std::mem::take(&mut self.out)
    }

    /// Plans replaced or cleared since the last call.
    pub fn take_changes(&mut self) -> Vec<PlanChange> {
        std::mem::take(&mut self.changes)
    }

    fn send(&mut self, link: usize, to: Source, msg: MissionMsg) {
        self.out.push(MissionReply { link, to, msg });
    }

    fn ack(&mut self, link: usize, to: Source, result: u8, mission_type: u8) {
        self.send(
            link,
            to,
            MissionMsg::Ack {
                result,
                mission_type,
            },
        );
    }

    fn text(&mut self, link: usize, to: Source, text: &str) {
        self.send(link, to, MissionMsg::Text(text.to_string()));
    }

    /// MISSION_COUNT from the ground: start an upload (count 0 clears the plan).
    pub fn on_count(&mut self, now: f64, link: usize, from: Source, count: u16, ty: u8) {
        if matches!(&self.transfer, Transfer::Sending(d) if d.next == d.count) {
            // Every item of a download went out and only its MISSION_ACK is missing (some
            // clients never send it): that download is over, as PX4 treats a new list request.
            self.transfer = Transfer::Idle;
        }
        match &mut self.transfer {
            Transfer::Idle => {}
            Transfer::Receiving(u) if u.partner == from && u.next == 0 => {
                // Our first MISSION_REQUEST was lost (PX4: "MISSION_COUNT again"): ask again.
                u.last_recv = now;
                u.last_sent = now;
                let (seq, mission_type, int) = (0, u.mission_type, self.int_mode);
                self.send(
                    link,
                    from,
                    MissionMsg::Request {
                        seq,
                        mission_type,
                        int,
                    },
                );
                return;
            }
            _ => {
                self.text(link, from, "WPM: IGN MISSION_COUNT: Busy");
                self.ack(link, from, mission_result::ERROR, ty);
                return;
            }
        }
        if self.store.get(ty).is_none() {
            self.ack(link, from, mission_result::INVALID, ty);
            return;
        }
        if count > MAX_ITEMS {
            self.ack(link, from, mission_result::NO_SPACE, ty);
            return;
        }
        if count == 0 {
            self.replace(ty, Vec::new(), None);
            self.ack(link, from, mission_result::ACCEPTED, ty);
            return;
        }
        self.transfer = Transfer::Receiving(Upload {
            link,
            partner: from,
            mission_type: ty,
            count,
            next: 0,
            items: Vec::with_capacity(usize::from(count)),
            last_sent: now,
            last_recv: now,
        });
        let int = self.int_mode;
        self.send(
            link,
            from,
            MissionMsg::Request {
                seq: 0,
                mission_type: ty,
                int,
            },
        );
    }

    fn replace(&mut self, ty: u8, items: Vec<MissionItem>, current: Option<u16>) {
        if let Some(v) = self.store.get_mut(ty) {
            *v = items;
        }
        self.changes.push(PlanChange {
            mission_type: ty,
            current,
        });
    }

    /// MISSION_ITEM_INT (`int`) or MISSION_ITEM. Out-of-sequence items are ignored (the retry
    /// timer asks for the expected one again), as PX4 does; an invalid item ends the upload with
    /// its MAV_MISSION_RESULT and leaves the stored plan as it was.
    pub fn on_item(&mut self, now: f64, link: usize, from: Source, item: &MissionItem, int: bool) {
        self.int_mode = int;
        let Transfer::Receiving(u) = &mut self.transfer else {
            // PX4: a duplicate of the last item after the final ACK was lost gets the ACK again.
            if self.last_upload == Some((from, item.mission_type, item.seq.wrapping_add(1))) {
                self.ack(link, from, mission_result::ACCEPTED, item.mission_type);
                return;
            }
            self.text(link, from, "IGN MISSION_ITEM: No transfer");
            self.ack(link, from, mission_result::ERROR, item.mission_type);
            return;
        };
        if u.partner != from {
            self.text(link, from, "REJ. MIS ITEM: partner id mismatch");
            return;
        }
        let ty = u.mission_type;
        if item.mission_type != ty {
            self.ack(link, from, mission_result::ERROR, ty);
            return;
        }
        u.last_recv = now;
        if item.seq != u.next {
            return;
        }
        if let Err(code) = validate_item(ty, item) {
            self.transfer = Transfer::Idle;
            self.text(link, from, "IGN MISSION_ITEM: Invalid item");
            self.ack(link, from, code, ty);
            return;
        }
        u.items.push(*item);
        u.next += 1;
        if u.next == u.count {
            let items = std::mem::take(&mut u.items);
            let current = items.iter().find(|i| i.current).map(|i| i.seq);
            let (partner, count) = (u.partner, u.count);
            self.transfer = Transfer::Idle;
            self.last_upload = Some((partner, ty, count));
            self.replace(ty, items, current);
            self.ack(link, partner, mission_result::ACCEPTED, ty);
        } else {
            u.last_sent = now;
            let seq = u.next;
            self.send(
                link,
                from,
                MissionMsg::Request {
                    seq,
                    mission_type: ty,
                    int,
                },
            );
        }
    }

    /// MISSION_REQUEST_LIST: start a download (MISSION_COUNT, then items on request).
    pub fn on_request_list(&mut self, now: f64, link: usize, from: Source, ty: u8) {
        if let Transfer::Sending(d) = &self.transfer {
            // PX4: a new list request after every item was sent (the ACK lost) or from the same
            // partner for the same type restarts the download.
            if d.next == d.count || (d.partner == from && d.mission_type == ty) {
                self.transfer = Transfer::Idle;
            }
        }
        if self.transfer != Transfer::Idle {
            self.text(
                link,
                from,
                "Mission download request ignored, already active",
            );
            return;
        }
        let Some(count) = self.store.get(ty).map(|v| v.len() as u16) else {
            self.ack(link, from, mission_result::INVALID, ty);
            return;
        };
        if count > 0 {
            self.transfer = Transfer::Sending(Download {
                link,
                partner: from,
                mission_type: ty,
                count,
                next: 0,
                last_recv: now,
            });
        }
        self.send(
            link,
            from,
            MissionMsg::Count {
                count,
                mission_type: ty,
            },
        );
    }

    /// MISSION_REQUEST_INT (`int`) or MISSION_REQUEST during a download: the item, or (a request
    /// out of order) MAV_MISSION_ERROR and the end of the download, as PX4.
    pub fn on_request(&mut self, now: f64, link: usize, from: Source, seq: u16, ty: u8, int: bool) {
        self.int_mode = int;
        let Transfer::Sending(d) = &mut self.transfer else {
            // PX4 ignores a stray request silently (some OSDs send them).
            return;
        };
        if d.partner != from || d.mission_type != ty {
            return;
        }
        d.last_recv = now;
        if seq == d.next && d.next < d.count {
            d.next += 1;
        } else if d.next == 0 || seq != d.next - 1 {
            self.transfer = Transfer::Idle;
            self.ack(link, from, mission_result::ERROR, ty);
            self.text(link, from, "WPM: REJ. CMD: Req. WP was unexpected");
            return;
        }
        let Some(mut item) = self
            .store
            .get(ty)
            .and_then(|v| v.get(usize::from(seq)))
            .copied()
        else {
            self.transfer = Transfer::Idle;
            self.ack(link, from, mission_result::ERROR, ty);
            return;
        };
        item.frame = frame_for(item.frame, int);
        item.mission_type = ty;
        self.send(link, from, MissionMsg::Item { item, int });
    }

    /// MISSION_ACK from the ground: ends a download; during an upload UNSUPPORTED switches
    /// between the _INT and legacy messages and CANCELLED abandons it (the old plan stays).
    pub fn on_ack(&mut self, now: f64, link: usize, from: Source, result: u8, ty: u8) {
        match &mut self.transfer {
            Transfer::Sending(d) if d.partner == from && d.mission_type == ty => {
                self.transfer = Transfer::Idle
            }
            Transfer::Receiving(u) if u.partner == from => {
                u.last_recv = now;
                if result == mission_result::UNSUPPORTED {
                    self.int_mode = !self.int_mode;
                    u.last_sent = now;
                    let (seq, mission_type, int) = (u.next, u.mission_type, self.int_mode);
                    self.send(
                        link,
                        from,
                        MissionMsg::Request {
                            seq,
                            mission_type,
                            int,
                        },
                    );
                } else if result == mission_result::OPERATION_CANCELLED {
                    self.transfer = Transfer::Idle;
                }
            }
            _ => {}
        }
    }

    /// MISSION_CLEAR_ALL (type 255 clears all three).
    pub fn on_clear_all(&mut self, link: usize, from: Source, ty: u8) {
        if self.busy() {
            self.ack(link, from, mission_result::ERROR, ty);
            return;
        }
        let types: &[u8] = match ty {
            mission_type::ALL => &[
                mission_type::MISSION,
                mission_type::FENCE,
                mission_type::RALLY,
            ],
            mission_type::MISSION => &[mission_type::MISSION],
            mission_type::FENCE => &[mission_type::FENCE],
            mission_type::RALLY => &[mission_type::RALLY],
            _ => {
                self.ack(link, from, mission_result::INVALID, ty);
                return;
            }
        };
        for &t in types {
            self.replace(t, Vec::new(), None);
        }
        self.ack(link, from, mission_result::ACCEPTED, ty);
    }

    /// Retries and timeouts (call often, with the same clock as the handlers): an upload
    /// re-requests its expected item every [`RETRY_S`]; any transfer silent for [`TIMEOUT_S`] is
    /// abandoned ("Operation timeout"), and an abandoned upload leaves the stored plan intact.
    pub fn tick(&mut self, now: f64) {
        let (link, partner, last_recv) = match &self.transfer {
            Transfer::Idle => return,
            Transfer::Receiving(u) => (u.link, u.partner, u.last_recv),
            Transfer::Sending(d) => (d.link, d.partner, d.last_recv),
        };
        if now - last_recv > TIMEOUT_S {
            self.transfer = Transfer::Idle;
            self.text(link, partner, "Operation timeout");
            return;
        }
        if let Transfer::Receiving(u) = &mut self.transfer {
            if now - u.last_sent > RETRY_S {
                u.last_sent = now;
                let (seq, mission_type, int) = (u.next, u.mission_type, self.int_mode);
                self.send(
                    link,
                    partner,
                    MissionMsg::Request {
                        seq,
                        mission_type,
                        int,
                    },
                );
            }
        }
    }
}

/// Straight-line trajectory at a cruise speed with bounded acceleration: the setpoint moves
/// along the segment, speeding up at `accel`, and slows down so that it stops at the end
/// (v <= sqrt(2 a d) with d the distance left), with consistent velocity and acceleration
/// feed-forward. Pure and deterministic for a given sequence of `dt`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leg {
    /// Start of the segment (m, NED).
    pub from: [f64; 3],
    /// End of the segment (m, NED).
    pub to: [f64; 3],
    len: f64,
    dir: [f64; 3],
    s: f64,
    v: f64,
    speed: f64,
    accel: f64,
}

impl Leg {
    /// A leg at up to `speed` (m/s), limited so the vertical part stays under `v_up` climbing
    /// and `v_down` descending.
    pub fn new(
        from: [f64; 3],
        to: [f64; 3],
        speed: f64,
        v_up: f64,
        v_down: f64,
        accel: f64,
    ) -> Leg {
        let d = [to[0] - from[0], to[1] - from[1], to[2] - from[2]];
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let dir = if len > 1e-9 {
            [d[0] / len, d[1] / len, d[2] / len]
        } else {
            [0.0; 3]
        };
        let vz_max = if dir[2] < 0.0 { v_up } else { v_down };
        let mut speed = speed.max(0.1);
        if dir[2].abs() > 1e-9 {
            speed = speed.min(vz_max / dir[2].abs());
        }
        Leg {
            from,
            to,
            len,
            dir,
            s: 0.0,
            v: 0.0,
            speed,
            accel: accel.max(0.1),
        }
    }

    /// The setpoint reached the end of the leg.
    pub fn done(&self) -> bool {
        self.s >= self.len
    }

    /// Advances by `dt`: (position, velocity feed-forward, acceleration feed-forward).
    pub fn step(&mut self, dt: f64) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let left = (self.len - self.s).max(0.0);
        let v_goal = self.speed.min((2.0 * self.accel * left).sqrt());
        let v_new = if v_goal > self.v {
            (self.v + self.accel * dt).min(v_goal)
        } else {
            v_goal
        };
        let a = if dt > 0.0 { (v_new - self.v) / dt } else { 0.0 };
        self.v = v_new;
        self.s = (self.s + self.v * dt).min(self.len);
        if self.s >= self.len {
            self.v = 0.0;
        }
        let p = [0, 1, 2].map(|k| self.from[k] + self.dir[k] * self.s);
        (p, self.dir.map(|c| c * self.v), self.dir.map(|c| c * a))
    }
}

/// Horizontal acceleration of mission and Return legs (PX4 MPC_ACC_HOR default, m/s^2).
pub const ACCEL: f64 = 3.0;
/// Yaw rate limit towards an item's heading (PX4 MPC_YAWRAUTO_MAX default 45 deg/s).
pub const YAW_RATE_MAX: f64 = std::f64::consts::FRAC_PI_4;

/// `yaw` moved towards `goal` along the shorter way by at most `max_step`.
pub fn yaw_towards(yaw: f64, goal: f64, max_step: f64) -> f64 {
    let mut d = (goal - yaw) % std::f64::consts::TAU;
    if d > std::f64::consts::PI {
        d -= std::f64::consts::TAU;
    } else if d < -std::f64::consts::PI {
        d += std::f64::consts::TAU;
    }
    yaw + d.clamp(-max_step, max_step)
}

/// Earth radius of the flat-earth conversion the runtime uses for GLOBAL_POSITION_INT (m).
pub const EARTH_RADIUS_M: f64 = 6_378_137.0;

/// Where a positional item is in local NED, given home (NED position, lat, lon, AMSL altitude);
/// components the item leaves open (lat/lon both 0, NaN altitude) are `None`.
pub fn item_position(
    it: &MissionItem,
    home_p: [f64; 3],
    home_lat: f64,
    home_lon: f64,
    home_alt: f64,
) -> [Option<f64>; 3] {
    let z = f64::from(it.z);
    match it.frame {
        mav_frame::LOCAL_NED => [Some(it.x), Some(it.y), z.is_finite().then_some(z)],
        f if mav_frame::is_global(f) => {
            let xy = if it.x == 0.0 && it.y == 0.0 {
                [None, None]
            } else {
                let n = (it.x - home_lat).to_radians() * EARTH_RADIUS_M;
                let e = (it.y - home_lon).to_radians()
                    * EARTH_RADIUS_M
                    * home_lat.to_radians().cos().max(1e-6);
                [Some(home_p[0] + n), Some(home_p[1] + e)]
            };
            let up = if matches!(f, mav_frame::GLOBAL | mav_frame::GLOBAL_INT) {
                z - home_alt
            } else {
                z
            };
            [xy[0], xy[1], up.is_finite().then_some(home_p[2] - up)]
        }
        _ => [None, None, None],
    }
}

/// One zone of an uploaded geofence plan, in local NED (north, east), metres.
#[derive(Debug, Clone, PartialEq)]
pub enum FenceZone {
    /// A polygon given by its vertices.
    Polygon {
        /// The vehicle must stay inside (true) or outside.
        inclusion: bool,
        /// Vertices (north, east), in order.
        vertices: Vec<[f64; 2]>,
    },
    /// A circle.
    Circle {
        /// The vehicle must stay inside (true) or outside.
        inclusion: bool,
        /// Centre (north, east).
        center: [f64; 2],
        /// Radius (m).
        radius: f64,
    },
}

/// The zones of a fence plan (PX4's grouping: a polygon is `param1` consecutive vertex items of
/// the same kind; a circle is one item with its radius in `param1`). Return points and items that
/// do not form a whole polygon are skipped.
pub fn fence_zones(
    items: &[MissionItem],
    home_p: [f64; 3],
    home_lat: f64,
    home_lon: f64,
    home_alt: f64,
) -> Vec<FenceZone> {
    let ne = |it: &MissionItem| {
        let p = item_position(it, home_p, home_lat, home_lon, home_alt);
        [p[0].unwrap_or(home_p[0]), p[1].unwrap_or(home_p[1])]
    };
    let mut zones = Vec::new();
    let mut k = 0;
    while k < items.len() {
        let it = &items[k];
        match it.command {
            cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION | cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION => {
                let n = it.params[0].max(0.0) as usize;
                let group = items
                    .get(k..k + n)
                    .filter(|g| n >= 3 && g.iter().all(|v| v.command == it.command));
                if let Some(g) = group {
                    let inclusion = it.command == cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION;
                    zones.push(FenceZone::Polygon {
                        inclusion,
                        vertices: g.iter().map(ne).collect(),
                    });
                    k += n;
                    continue;
                }
            }
            cmd::NAV_FENCE_CIRCLE_INCLUSION | cmd::NAV_FENCE_CIRCLE_EXCLUSION => {
                let inclusion = it.command == cmd::NAV_FENCE_CIRCLE_INCLUSION;
                zones.push(FenceZone::Circle {
                    inclusion,
                    center: ne(it),
                    radius: f64::from(it.params[0]),
                });
            }
            _ => {}
        }
        k += 1;
    }
    zones
}

/// Even-odd ray casting: `p` strictly inside the polygon (a point on an edge may go either way).
pub fn in_polygon(vertices: &[[f64; 2]], p: [f64; 2]) -> bool {
    let mut inside = false;
    let mut j = vertices.len().wrapping_sub(1);
    for (i, a) in vertices.iter().enumerate() {
        let b = vertices[j];
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if p[0] < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// PX4's rule for fence zones: inside at least one inclusion zone (when there is one) and outside
/// every exclusion zone. No zones: everywhere is allowed.
pub fn inside_zones(zones: &[FenceZone], p: [f64; 2]) -> bool {
    let inside = |z: &FenceZone| match z {
        FenceZone::Polygon { vertices, .. } => in_polygon(vertices, p),
        FenceZone::Circle { center, radius, .. } => {
            (p[0] - center[0]).hypot(p[1] - center[1]) <= *radius
        }
    };
    let inclusion = |z: &FenceZone| {
        matches!(
            z,
            FenceZone::Polygon {
                inclusion: true,
                ..
            } | FenceZone::Circle {
                inclusion: true,
                ..
            }
        )
    };
    let mut any_inclusion = false;
    let mut in_inclusion = false;
    for z in zones {
        if inclusion(z) {
            any_inclusion = true;
            in_inclusion |= inside(z);
        } else if inside(z) {
            return false;
        }
    }
    !any_inclusion || in_inclusion
}

/// What one tick of a [`Runner`] asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunnerOut {
    /// Position setpoint p_n (m, NED).
    pub p_n: [f64; 3],
    /// Velocity feed-forward (m/s, NED).
    pub v_ff_n: [f64; 3],
    /// Acceleration feed-forward (m/s^2, NED).
    pub a_ff_n: [f64; 3],
    /// Heading setpoint (rad).
    pub yaw: f64,
}

/// Return (AUTO.RTL, and a NAV_RETURN_TO_LAUNCH item): climb to RTL_RETURN_ALT above home (or
/// stay higher), fly home at MPC_XY_CRUISE, descend at MPC_LAND_SPEED onto the ground; the
/// landing detector and COM_DISARM_LAND then disarm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Return {
    phase: ReturnPhase,
    leg: Leg,
    yaw: f64,
    home: [f64; 3],
    z_sp: f64,
}

/// Where a [`Return`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReturnPhase {
    /// Climbing to the return altitude.
    Climb,
    /// Flying home at the return altitude.
    Home,
    /// Descending onto home.
    Descend,
}

/// Speeds and limits the flight pieces need (from the parameter table).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightLimits {
    /// Horizontal cruise speed, MPC_XY_CRUISE (m/s).
    pub cruise: f64,
    /// Climb speed (m/s).
    pub v_up: f64,
    /// Descent speed (m/s).
    pub v_down: f64,
    /// RTL_RETURN_ALT: return altitude above home (m).
    pub rtl_alt: f64,
    /// NED z the landing descent pushes towards (below the ground, so the vehicle settles).
    pub land_floor: f64,
}

impl Return {
    /// Starts from setpoint/position `from` with heading `yaw`, home at `home` (NED).
    pub fn new(from: [f64; 3], yaw: f64, home: [f64; 3], lim: &FlightLimits) -> Return {
        // "or stay higher": the return altitude is the higher of RTL_RETURN_ALT and now.
        let z_ret = from[2].min(home[2] - lim.rtl_alt);
        let top = [from[0], from[1], z_ret];
        Return {
            phase: ReturnPhase::Climb,
            leg: Leg::new(from, top, lim.cruise, lim.v_up, lim.v_down, ACCEL),
            yaw,
            home,
            z_sp: z_ret,
        }
    }

    /// The phase of the return.
    pub fn phase(&self) -> ReturnPhase {
        self.phase
    }

    /// The altitude (NED z) the return flies home at.
    pub fn return_z(&self) -> f64 {
        self.leg.to[2]
    }

    /// One tick; `descending` false (landed or disarmed) holds the descent where it is.
    pub fn step(&mut self, dt: f64, lim: &FlightLimits, descending: bool) -> RunnerOut {
        match self.phase {
            ReturnPhase::Climb | ReturnPhase::Home => {
                let (p, v, a) = self.leg.step(dt);
                if self.leg.done() {
                    if self.phase == ReturnPhase::Climb {
                        let z = self.leg.to[2];
                        self.leg = Leg::new(
                            p,
                            [self.home[0], self.home[1], z],
                            lim.cruise,
                            lim.v_up,
                            lim.v_down,
                            ACCEL,
                        );
                        self.phase = ReturnPhase::Home;
                    } else {
                        self.phase = ReturnPhase::Descend;
                        self.z_sp = p[2];
                    }
                }
                RunnerOut {
                    p_n: p,
                    v_ff_n: v,
                    a_ff_n: a,
                    yaw: self.yaw,
                }
            }
            ReturnPhase::Descend => {
                let mut vz = 0.0;
                if descending && self.z_sp < lim.land_floor {
                    self.z_sp = (self.z_sp + lim.v_down * dt).min(lim.land_floor);
                    vz = lim.v_down;
                }
                RunnerOut {
                    p_n: [self.home[0], self.home[1], self.z_sp],
                    v_ff_n: [0.0, 0.0, vz],
                    a_ff_n: [0.0; 3],
                    yaw: self.yaw,
                }
            }
        }
    }
}

/// Progress of AUTO.MISSION through the stored items (PX4 navigator's Mission), reported as
/// MISSION_CURRENT (`current`) and MISSION_ITEM_REACHED.
#[derive(Debug, Clone, PartialEq)]
pub struct Runner {
    /// The active item.
    pub current: u16,
    step: Step,
    /// DO_CHANGE_SPEED's ground speed (None: MPC_XY_CRUISE).
    speed: Option<f64>,
    yaw: f64,
    finished: bool,
    reached: Vec<u16>,
    current_changed: bool,
}

#[derive(Debug, Clone, PartialEq)]
enum Step {
    /// Not started on `current` yet (planned at the next tick from where the vehicle is).
    Start,
    Fly {
        leg: Leg,
        goal: [f64; 3],
        yaw_goal: Option<f64>,
    },
    Hold {
        at: [f64; 3],
        since: Option<f64>,
    },
    Land {
        xy: [f64; 2],
        z_sp: f64,
    },
    Return(Return),
    /// The mission is over: hold here.
    Done {
        at: [f64; 3],
    },
}

/// What the runner needs of the vehicle and home each tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunnerCtx {
    /// Sim time (s).
    pub now: f64,
    /// Tick length (s).
    pub dt: f64,
    /// Vehicle position p_n (m, NED).
    pub p_n: [f64; 3],
    /// The previous setpoint (legs start there, so a new item does not jump).
    pub sp: [f64; 3],
    /// The landed conditions hold.
    pub landed: bool,
    /// Armed.
    pub armed: bool,
    /// Home in the local frame (m, NED).
    pub home_p: [f64; 3],
    /// Latitude of home (deg).
    pub home_lat: f64,
    /// Longitude of home (deg).
    pub home_lon: f64,
    /// Altitude of home AMSL (m).
    pub home_alt: f64,
    /// NAV_ACC_RAD: acceptance radius for items whose param2 is 0 (m).
    pub acc_rad: f64,
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

impl Runner {
    /// A runner starting at item `current`, holding heading `yaw`.
    pub fn new(current: u16, yaw: f64) -> Runner {
        Runner {
            current,
            step: Step::Start,
            speed: None,
            yaw,
            finished: false,
            reached: Vec::new(),
            current_changed: true,
        }
    }

    /// The last item is done.
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// Items reached since the last call, in order.
    pub fn take_reached(&mut self) -> Vec<u16> {
        std::mem::take(&mut self.reached)
    }

    /// The active item changed since the last call.
    pub fn take_current_changed(&mut self) -> bool {
        std::mem::replace(&mut self.current_changed, false)
    }

    /// Plans the active item afresh at the next tick (from wherever the vehicle is then).
    pub fn restart(&mut self) {
        if !self.finished {
            self.step = Step::Start;
        }
    }

    /// Jump to item `seq` (MISSION_SET_CURRENT): planned afresh from where the vehicle is.
    pub fn set_current(&mut self, seq: u16) {
        self.current = seq;
        self.step = Step::Start;
        self.finished = false;
        self.current_changed = true;
    }

    fn advance(&mut self, items: &[MissionItem]) {
        self.reached.push(self.current);
        if usize::from(self.current) + 1 < items.len() {
            self.current += 1;
            self.current_changed = true;
            self.step = Step::Start;
        } else {
            self.finished = true;
            self.step = Step::Start;
        }
    }

    /// One tick along `items`: the setpoint to track.
    pub fn step(&mut self, items: &[MissionItem], c: &RunnerCtx, lim: &FlightLimits) -> RunnerOut {
        // Several zero-time items (DO_CHANGE_SPEED) may pass in one tick; bounded by the count.
        for _ in 0..=items.len() {
            if self.finished || usize::from(self.current) >= items.len() {
                self.finished = true;
                let at = match self.step {
                    Step::Done { at } => at,
                    _ => c.sp,
                };
                self.step = Step::Done { at };
                return RunnerOut {
                    p_n: at,
                    v_ff_n: [0.0; 3],
                    a_ff_n: [0.0; 3],
                    yaw: self.yaw,
                };
            }
            let it = items[usize::from(self.current)];
            if self.step == Step::Start && !self.plan(&it, c, lim) {
                self.advance(items);
                continue;
            }
            return self.fly(items, &it, c, lim);
        }
        RunnerOut {
            p_n: c.sp,
            v_ff_n: [0.0; 3],
            a_ff_n: [0.0; 3],
            yaw: self.yaw,
        }
    }

    /// Sets up the active item; false for an item done at once (DO_CHANGE_SPEED).
    fn plan(&mut self, it: &MissionItem, c: &RunnerCtx, lim: &FlightLimits) -> bool {
        let cruise = self.speed.unwrap_or(lim.cruise);
        let pos = item_position(it, c.home_p, c.home_lat, c.home_lon, c.home_alt);
        let yaw_goal = (it.params[3].is_finite()
            && is_positional(it.command)
            && it.command != cmd::NAV_LOITER_TIME)
            .then(|| f64::from(it.params[3]).to_radians());
        let from = c.sp;
        let goal = |keep_z: bool| {
            [
                pos[0].unwrap_or(from[0]),
                pos[1].unwrap_or(from[1]),
                if keep_z {
                    from[2]
                } else {
                    pos[2].unwrap_or(from[2])
                },
            ]
        };
        self.step = match it.command {
            cmd::DO_CHANGE_SPEED => {
                // param2 speed (m/s); -1 (or any negative) back to the default.
                let v = f64::from(it.params[1]);
                self.speed = if v.is_finite() && v > 0.0 {
                    Some(v)
                } else {
                    None
                };
                return false;
            }
            cmd::NAV_TAKEOFF => {
                // Straight up from here to the item's altitude (PX4 multicopter takeoff).
                let to = [from[0], from[1], pos[2].unwrap_or(from[2])];
                Step::Fly {
                    leg: Leg::new(from, to, cruise, lim.v_up, lim.v_down, ACCEL),
                    goal: to,
                    yaw_goal,
                }
            }
            cmd::NAV_LAND => {
                let to = goal(true);
                if dist(to, from) < 1e-3 {
                    Step::Land {
                        xy: [to[0], to[1]],
                        z_sp: from[2],
                    }
                } else {
                    Step::Fly {
                        leg: Leg::new(from, to, cruise, lim.v_up, lim.v_down, ACCEL),
                        goal: to,
                        yaw_goal,
                    }
                }
            }
            cmd::NAV_RETURN_TO_LAUNCH => Step::Return(Return::new(from, self.yaw, c.home_p, lim)),
            _ => {
                let to = goal(false);
                Step::Fly {
                    leg: Leg::new(from, to, cruise, lim.v_up, lim.v_down, ACCEL),
                    goal: to,
                    yaw_goal,
                }
            }
        };
        true
    }

    fn fly(
        &mut self,
        items: &[MissionItem],
        it: &MissionItem,
        c: &RunnerCtx,
        lim: &FlightLimits,
    ) -> RunnerOut {
        let hold = |p: [f64; 3], yaw: f64| RunnerOut {
            p_n: p,
            v_ff_n: [0.0; 3],
            a_ff_n: [0.0; 3],
            yaw,
        };
        match self.step.clone() {
            Step::Fly {
                mut leg,
                goal,
                yaw_goal,
            } => {
                let (p, v, a) = leg.step(c.dt);
                if let Some(y) = yaw_goal {
                    self.yaw = yaw_towards(self.yaw, y, YAW_RATE_MAX * c.dt);
                }
                let radius = if it.params[1].is_finite() && it.params[1] > 0.0 {
                    f64::from(it.params[1])
                } else {
                    c.acc_rad
                };
                let radius = if it.command == cmd::NAV_TAKEOFF {
                    radius.min(0.5)
                } else {
                    radius
                };
                let arrived = leg.done() && dist(c.p_n, goal) <= radius;
                self.step = Step::Fly {
                    leg,
                    goal,
                    yaw_goal,
                };
                if arrived {
                    match it.command {
                        cmd::NAV_LAND => {
                            self.step = Step::Land {
                                xy: [goal[0], goal[1]],
                                z_sp: goal[2],
                            }
                        }
                        cmd::NAV_WAYPOINT | cmd::NAV_LOITER_TIME | cmd::NAV_LOITER_UNLIM => {
                            self.step = Step::Hold {
                                at: goal,
                                since: None,
                            };
                            return self.fly(items, it, c, lim);
                        }
                        _ => self.advance(items),
                    }
                }
                RunnerOut {
                    p_n: p,
                    v_ff_n: v,
                    a_ff_n: a,
                    yaw: self.yaw,
                }
            }
            Step::Hold { at, since } => {
                let t0 = since.unwrap_or(c.now);
                self.step = Step::Hold {
                    at,
                    since: Some(t0),
                };
                let wait = match it.command {
                    cmd::NAV_LOITER_UNLIM => f64::INFINITY,
                    _ if it.params[0].is_finite() => f64::from(it.params[0]).max(0.0),
                    _ => 0.0,
                };
                if c.now - t0 >= wait {
                    self.advance(items);
                }
                hold(at, self.yaw)
            }
            Step::Land { xy, mut z_sp } => {
                let mut vz = 0.0;
                if c.armed && !c.landed && z_sp < lim.land_floor {
                    z_sp = (z_sp + lim.v_down * c.dt).min(lim.land_floor);
                    vz = lim.v_down;
                }
                self.step = Step::Land { xy, z_sp };
                if c.landed && !c.armed {
                    self.advance(items);
                }
                RunnerOut {
                    p_n: [xy[0], xy[1], z_sp],
                    v_ff_n: [0.0, 0.0, vz],
                    a_ff_n: [0.0; 3],
                    yaw: self.yaw,
                }
            }
            Step::Return(mut r) => {
                let out = r.step(c.dt, lim, c.armed && !c.landed);
                self.step = Step::Return(r);
                if c.landed && !c.armed {
                    self.advance(items);
                }
                out
            }
            Step::Start | Step::Done { .. } => hold(c.sp, self.yaw),
        }
    }

    /// The runner is landing (a NAV_LAND or a Return's descent): the landed state reads Landing.
    pub fn landing(&self) -> bool {
        matches!(self.step, Step::Land { .. })
            || matches!(self.step, Step::Return(r) if r.phase() == ReturnPhase::Descend)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GCS: Source = Source {
        sysid: 255,
        compid: 190,
    };

    fn wp(seq: u16, n: f64) -> MissionItem {
        MissionItem {
            seq,
            frame: mav_frame::LOCAL_NED,
            command: cmd::NAV_WAYPOINT,
            autocontinue: true,
            x: n,
            y: 0.0,
            z: -5.0,
            ..MissionItem::default()
        }
    }

    fn requests(p: &mut MissionProtocol) -> Vec<u16> {
        p.take_replies()
            .into_iter()
            .filter_map(|r| match r.msg {
                MissionMsg::Request { seq, .. } => Some(seq),
                _ => None,
            })
            .collect()
    }

    fn acks(p: &mut MissionProtocol) -> Vec<u8> {
        p.take_replies()
            .into_iter()
            .filter_map(|r| match r.msg {
                MissionMsg::Ack { result, .. } => Some(result),
                _ => None,
            })
            .collect()
    }

    fn upload(p: &mut MissionProtocol, items: &[MissionItem], t: f64) {
        p.on_count(t, 1, GCS, items.len() as u16, 0);
        for it in items {
            p.on_item(t, 1, GCS, it, true);
        }
    }

    #[test]
    fn upload_requests_each_item_then_acks_and_stores() {
        let mut p = MissionProtocol::default();
        p.on_count(0.0, 1, GCS, 3, 0);
        assert_eq!(requests(&mut p), vec![0]);
        p.on_item(0.1, 1, GCS, &wp(0, 1.0), true);
        assert_eq!(requests(&mut p), vec![1]);
        p.on_item(0.2, 1, GCS, &wp(1, 2.0), true);
        p.on_item(0.3, 1, GCS, &wp(2, 3.0), true);
        let r = p.take_replies();
        assert_eq!(
            r.last().unwrap().msg,
            MissionMsg::Ack {
                result: mission_result::ACCEPTED,
                mission_type: 0
            }
        );
        assert_eq!(r.last().unwrap().link, 1);
        assert_eq!(p.store().mission.len(), 3);
        assert_eq!(
            p.take_changes(),
            vec![PlanChange {
                mission_type: 0,
                current: None
            }]
        );
        assert!(!p.busy());
    }

    #[test]
    fn lost_item_is_requested_again_after_the_retry_time_and_only_then() {
        let mut p = MissionProtocol::default();
        p.on_count(0.0, 1, GCS, 2, 0);
        requests(&mut p);
        p.tick(RETRY_S - 1e-3);
        assert_eq!(requests(&mut p), Vec::<u16>::new());
        p.tick(RETRY_S + 1e-3);
        assert_eq!(requests(&mut p), vec![0]);
        p.on_item(0.3, 1, GCS, &wp(0, 1.0), true);
        assert_eq!(requests(&mut p), vec![1]);
        // Item 1 lost: re-requested while the partner is silent, until the protocol timeout.
        p.tick(0.3 + RETRY_S + 1e-3);
        assert_eq!(requests(&mut p), vec![1]);
    }

    #[test]
    fn out_of_sequence_item_is_ignored_and_the_expected_one_re_requested() {
        let mut p = MissionProtocol::default();
        p.on_count(0.0, 1, GCS, 3, 0);
        requests(&mut p);
        p.on_item(0.1, 1, GCS, &wp(0, 1.0), true);
        requests(&mut p);
        p.on_item(0.2, 1, GCS, &wp(2, 3.0), true);
        assert!(
            p.take_replies().is_empty(),
            "PX4 answers nothing to an unexpected seq"
        );
        p.tick(0.2 + RETRY_S + 1e-3);
        assert_eq!(requests(&mut p), vec![1]);
        p.on_item(0.5, 1, GCS, &wp(1, 2.0), true);
        p.on_item(0.6, 1, GCS, &wp(2, 3.0), true);
        assert_eq!(acks(&mut p), vec![mission_result::ACCEPTED]);
    }

    #[test]
    fn interrupted_upload_times_out_and_keeps_the_previous_mission() {
        let mut p = MissionProtocol::default();
        let old = [wp(0, 1.0), wp(1, 2.0)];
        upload(&mut p, &old, 0.0);
        p.take_replies();
        p.on_count(1.0, 1, GCS, 3, 0);
        p.on_item(1.1, 1, GCS, &wp(0, 9.0), true);
        p.tick(1.1 + TIMEOUT_S - 1e-3);
        assert!(p.busy());
        p.tick(1.1 + TIMEOUT_S + 1e-3);
        assert!(!p.busy());
        assert!(p
            .take_replies()
            .iter()
            .any(|r| r.msg == MissionMsg::Text("Operation timeout".into())));
        assert_eq!(p.store().mission, old.to_vec());
    }

    #[test]
    fn unsupported_command_is_rejected_and_the_old_mission_kept() {
        let mut p = MissionProtocol::default();
        upload(&mut p, &[wp(0, 1.0)], 0.0);
        p.take_replies();
        let mut bad = wp(1, 2.0);
        bad.command = 183; // DO_SET_SERVO
        p.on_count(1.0, 1, GCS, 2, 0);
        p.on_item(1.0, 1, GCS, &wp(0, 5.0), true);
        p.on_item(1.0, 1, GCS, &bad, true);
        assert_eq!(acks(&mut p), vec![mission_result::UNSUPPORTED]);
        assert_eq!(p.store().mission, vec![wp(0, 1.0)]);
        assert!(!p.busy());
    }

    #[test]
    fn item_validation_codes() {
        let mut it = wp(0, 1.0);
        assert_eq!(validate_item(0, &it), Ok(()));
        it.frame = 8; // BODY_NED
        assert_eq!(
            validate_item(0, &it),
            Err(mission_result::UNSUPPORTED_FRAME)
        );
        it.frame = mav_frame::GLOBAL_RELATIVE_ALT_INT;
        it.x = 90.0;
        assert_eq!(validate_item(0, &it), Ok(()));
        it.x = 90.000_001;
        assert_eq!(validate_item(0, &it), Err(mission_result::INVALID_PARAM5_X));
        it.x = 47.0;
        it.y = -180.000_001;
        assert_eq!(validate_item(0, &it), Err(mission_result::INVALID_PARAM6_Y));
        it.y = 8.0;
        it.z = f32::NAN;
        assert_eq!(validate_item(0, &it), Err(mission_result::INVALID_PARAM7));
        it.z = 5.0;
        it.params[0] = -1.0;
        assert_eq!(validate_item(0, &it), Err(mission_result::INVALID_PARAM1));
        let rtl = MissionItem {
            command: cmd::NAV_RETURN_TO_LAUNCH,
            frame: mav_frame::MISSION,
            ..MissionItem::default()
        };
        assert_eq!(validate_item(0, &rtl), Ok(()));
        // A waypoint in a fence plan, a fence vertex in a mission: unsupported there.
        assert_eq!(
            validate_item(1, &wp(0, 1.0)),
            Err(mission_result::UNSUPPORTED)
        );
        let mut v = MissionItem {
            command: cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            frame: 5,
            x: 47.0,
            y: 8.0,
            ..MissionItem::default()
        };
        assert_eq!(validate_item(0, &v), Err(mission_result::UNSUPPORTED));
        v.params[0] = 2.0;
        assert_eq!(validate_item(1, &v), Err(mission_result::ERROR));
        v.params[0] = 3.0;
        assert_eq!(validate_item(1, &v), Ok(()));
    }

    #[test]
    fn download_sends_count_items_on_request_and_ends_on_ack() {
        let mut p = MissionProtocol::default();
        let mut items = [wp(0, 1.0), wp(1, 2.0)];
        items[0].frame = mav_frame::GLOBAL_RELATIVE_ALT;
        items[0].x = 47.1;
        upload(&mut p, &items, 0.0);
        p.take_replies();
        p.on_request_list(1.0, 0, GCS, 0);
        assert_eq!(
            p.take_replies()[0].msg,
            MissionMsg::Count {
                count: 2,
                mission_type: 0
            }
        );
        p.on_request(1.1, 0, GCS, 0, 0, true);
        let r = p.take_replies();
        let MissionMsg::Item { item, int: true } = r[0].msg else {
            panic!("{r:?}")
        };
        // MISSION_ITEM_INT carries the frame as uploaded.
        assert_eq!(item.frame, mav_frame::GLOBAL_RELATIVE_ALT);
        assert_eq!(item.x, 47.1);
        // A repeated request (our item lost) is answered again; a jump aborts.
        p.on_request(1.2, 0, GCS, 0, 0, true);
        assert_eq!(p.take_replies().len(), 1);
        p.on_request(1.3, 0, GCS, 1, 0, false);
        let r = p.take_replies();
        assert!(matches!(r[0].msg, MissionMsg::Item { int: false, .. }));
        let mut p2 = MissionProtocol::default();
        let mut g = wp(0, 47.0);
        g.frame = mav_frame::GLOBAL_RELATIVE_ALT_INT;
        upload(&mut p2, &[g], 0.0);
        p2.take_replies();
        p2.on_request_list(0.0, 0, GCS, 0);
        p2.on_request(0.0, 0, GCS, 0, 0, false);
        let r = p2.take_replies();
        // The legacy float message gets the float frame.
        assert!(
            matches!(
                r[1].msg,
                MissionMsg::Item {
                    item: MissionItem {
                        frame: mav_frame::GLOBAL_RELATIVE_ALT,
                        ..
                    },
                    int: false
                }
            ),
            "{r:?}"
        );
        p.on_ack(1.4, 0, GCS, 0, 0);
        assert!(!p.busy());
        p.on_request_list(2.0, 0, GCS, 0);
        p.take_replies();
        p.on_request(2.1, 0, GCS, 1, 0, true);
        assert_eq!(acks(&mut p), vec![mission_result::ERROR]);
        assert!(!p.busy());
    }

    #[test]
    fn empty_plans_and_clear_all_and_other_types() {
        let mut p = MissionProtocol::default();
        for ty in [0, 1, 2] {
            p.on_request_list(0.0, 1, GCS, ty);
            assert_eq!(
                p.take_replies()[0].msg,
                MissionMsg::Count {
                    count: 0,
                    mission_type: ty
                }
            );
            assert!(!p.busy());
        }
        p.on_request_list(0.0, 1, GCS, 7);
        assert_eq!(acks(&mut p), vec![mission_result::INVALID]);
        let rally = MissionItem {
            command: cmd::NAV_RALLY_POINT,
            frame: 6,
            x: 47.0,
            y: 8.0,
            z: 10.0,
            mission_type: 2,
            ..MissionItem::default()
        };
        p.on_count(0.0, 1, GCS, 1, 2);
        p.on_item(0.0, 1, GCS, &rally, true);
        assert_eq!(acks(&mut p), vec![mission_result::ACCEPTED]);
        assert_eq!(p.store().rally.len(), 1);
        upload(&mut p, &[wp(0, 1.0)], 0.0);
        p.on_clear_all(1, GCS, mission_type::ALL);
        assert!(p.store().mission.is_empty() && p.store().rally.is_empty());
        // MISSION_COUNT 0 clears too.
        upload(&mut p, &[wp(0, 1.0)], 0.0);
        p.on_count(0.0, 1, GCS, 0, 0);
        assert!(p.store().mission.is_empty());
    }

    #[test]
    fn upload_after_a_download_whose_ack_was_lost() {
        let mut p = MissionProtocol::default();
        upload(&mut p, &[wp(0, 1.0)], 0.0);
        p.on_request_list(0.0, 1, GCS, 0);
        p.on_request(0.0, 1, GCS, 0, 0, true);
        p.take_replies();
        // No MISSION_ACK: a new upload still starts.
        p.on_count(0.1, 1, GCS, 1, 0);
        assert_eq!(requests(&mut p), vec![0]);
        // While items are still to be sent, an upload is refused (busy), as PX4.
        let mut q = MissionProtocol::default();
        upload(&mut q, &[wp(0, 1.0), wp(1, 2.0)], 0.0);
        q.on_request_list(0.0, 1, GCS, 0);
        q.on_request(0.0, 1, GCS, 0, 0, true);
        q.take_replies();
        q.on_count(0.1, 1, GCS, 1, 0);
        assert_eq!(acks(&mut q), vec![mission_result::ERROR]);
    }

    #[test]
    fn unsupported_ack_switches_to_the_legacy_request() {
        let mut p = MissionProtocol::default();
        p.on_count(0.0, 1, GCS, 1, 0);
        p.take_replies();
        p.on_ack(0.1, 1, GCS, mission_result::UNSUPPORTED, 0);
        assert_eq!(
            p.take_replies()[0].msg,
            MissionMsg::Request {
                seq: 0,
                mission_type: 0,
                int: false
            }
        );
    }

    #[test]
    fn leg_stops_at_its_end_with_bounded_speed_and_acceleration() {
        let mut leg = Leg::new([0.0; 3], [10.0, 0.0, 0.0], 4.0, 1.0, 1.0, 2.0);
        let dt = 1e-3;
        let mut prev_v = 0.0f64;
        let mut vmax = 0.0f64;
        let mut steps = 0;
        while !leg.done() {
            let (p, v, _) = leg.step(dt);
            assert!(p[0] <= 10.0 + 1e-12);
            vmax = vmax.max(v[0]);
            assert!((v[0] - prev_v) / dt <= 2.0 + 1e-6, "acceleration bound");
            prev_v = v[0];
            steps += 1;
            assert!(steps < 100_000);
        }
        assert!(vmax <= 4.0 + 1e-12 && vmax > 3.9);
        // Trapezoid: 2 s up, 1 s at 4 m/s... total distance 10 m = 4^2/2 + 4 t_c => t_c = 0.5 s, T = 4.5 s.
        let t = steps as f64 * dt;
        assert!((t - 4.5).abs() < 0.05, "{t}");
        // A climb limited by v_up: 10 m straight up at 1 m/s.
        let leg = Leg::new([0.0; 3], [0.0, 0.0, -10.0], 4.0, 1.0, 0.5, 2.0);
        assert_eq!(leg.speed, 1.0);
    }

    #[test]
    fn polygon_and_circle_zones() {
        // A concave "U": the notch (x in 1..2, y in 1..3) is outside.
        let u = [
            [0.0, 0.0],
            [3.0, 0.0],
            [3.0, 3.0],
            [2.0, 3.0],
            [2.0, 1.0],
            [1.0, 1.0],
            [1.0, 3.0],
            [0.0, 3.0],
        ];
        assert!(
            in_polygon(&u, [0.5, 2.0]) && in_polygon(&u, [2.5, 2.0]) && in_polygon(&u, [1.5, 0.5])
        );
        assert!(
            !in_polygon(&u, [1.5, 2.0])
                && !in_polygon(&u, [-0.1, 1.0])
                && !in_polygon(&u, [1.5, 3.1])
        );
        // Just inside and just outside an edge (x = 3).
        assert!(in_polygon(&u, [3.0 - 1e-9, 0.5]) && !in_polygon(&u, [3.0 + 1e-9, 0.5]));
        let square = FenceZone::Polygon {
            inclusion: true,
            vertices: vec![[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]],
        };
        let hole = FenceZone::Circle {
            inclusion: false,
            center: [5.0, 0.0],
            radius: 2.0,
        };
        let zones = [square, hole];
        assert!(inside_zones(&zones, [0.0, 0.0]));
        assert!(!inside_zones(&zones, [5.0, 1.99]) && inside_zones(&zones, [5.0, 2.01]));
        assert!(!inside_zones(&zones, [10.01, 0.0]));
        assert!(inside_zones(&[], [1e6, 1e6]));
    }

    #[test]
    fn fence_items_group_into_zones() {
        let v = |lat: f64, lon: f64| MissionItem {
            command: cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            frame: mav_frame::GLOBAL_INT,
            params: [4.0, 0.0, 0.0, 0.0],
            x: lat,
            y: lon,
            mission_type: 1,
            ..MissionItem::default()
        };
        let d = (10.0 / EARTH_RADIUS_M).to_degrees();
        let mut items = vec![
            v(47.0 - d, 8.0 - d),
            v(47.0 + d, 8.0 - d),
            v(47.0 + d, 8.0 + d),
            v(47.0 - d, 8.0 + d),
        ];
        items.push(MissionItem {
            command: cmd::NAV_FENCE_CIRCLE_EXCLUSION,
            frame: 5,
            params: [1.0, 0.0, 0.0, 0.0],
            x: 47.0,
            y: 8.0,
            ..items[0]
        });
        let z = fence_zones(&items, [0.0; 3], 47.0, 8.0, 488.0);
        assert_eq!(z.len(), 2);
        let FenceZone::Polygon {
            inclusion: true,
            vertices,
        } = &z[0]
        else {
            panic!("{z:?}")
        };
        assert!((vertices[2][0] - 10.0).abs() < 1e-9 && (vertices[0][0] + 10.0).abs() < 1e-9);
        assert!(
            !inside_zones(&z, [0.0, 0.0])
                && inside_zones(&z, [5.0, 5.0])
                && !inside_zones(&z, [10.5, 0.0])
        );
    }

    #[test]
    fn yaw_takes_the_short_way() {
        let y = yaw_towards(3.0, -3.0, 1.0);
        assert!(y > 3.0 && (y - (3.0 + (std::f64::consts::TAU - 6.0))).abs() < 1e-12);
        assert_eq!(yaw_towards(0.0, 0.5, 0.1), 0.1);
    }

    #[test]
    fn global_item_position_inverts_the_runtime_geodetic() {
        let it = MissionItem {
            frame: mav_frame::GLOBAL_RELATIVE_ALT_INT,
            x: 47.0 + (20.0 / EARTH_RADIUS_M).to_degrees(),
            y: 8.0,
            z: 10.0,
            ..MissionItem::default()
        };
        let p = item_position(&it, [0.0, 0.0, 0.0], 47.0, 8.0, 488.0);
        assert!(
            (p[0].unwrap() - 20.0).abs() < 1e-9
                && p[1].unwrap().abs() < 1e-9
                && p[2] == Some(-10.0)
        );
        let amsl = MissionItem {
            frame: mav_frame::GLOBAL,
            z: 498.0,
            ..it
        };
        assert!((item_position(&amsl, [0.0; 3], 47.0, 8.0, 488.0)[2].unwrap() + 10.0).abs() < 1e-9);
        // lat = lon = 0: "here" (PX4 semantics for takeoff/land without coordinates).
        let here = MissionItem {
            x: 0.0,
            y: 0.0,
            ..it
        };
        assert_eq!(
            item_position(&here, [1.0, 2.0, 0.0], 47.0, 8.0, 488.0)[..2],
            [None, None]
        );
    }
}
