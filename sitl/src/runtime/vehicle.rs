//! One simulated vehicle in the runtime: the core [`Vehicle`], its [`Autopilot`], two links
//! (API, GCS) and an optional tlog. Moves data between the wire and the pure parts: inbound
//! frames are translated and handed to the autopilot; telemetry is built from the state.

use super::link::{Link, Tlog};
use crate::autopilot::bridge::{self, Action, InboundCtx};
use crate::autopilot::{Autopilot, Config, Home, NavInput, ParamGroup, Stream};
use crate::core::Vehicle;
use proto::types::{
    estimator_flags, sensor_bits, ActuatorOutputs, AttitudeEuler, AttitudeQuaternion,
    AttitudeTarget, BatteryStatus, EstimatorStatusMsg, GlobalPosition, GpsRaw, HilStateQuaternion,
    HomePosition, LocalPosition, PositionTarget, SetpointFrame, SysStatus, VehicleHeartbeat,
    VfrHud,
};
use proto::wire::{translate, Frame, Inbound, Outbound, Rejected};
use std::net::SocketAddr;
use std::time::Instant;

/// Index of the API/offboard link.
pub const LINK_API: usize = 0;
/// Index of the GCS link.
pub const LINK_GCS: usize = 1;

const EARTH_RADIUS_M: f64 = 6_378_137.0;
/// Simulated battery: 4S pack, constant current model.
const BATTERY_CAPACITY_MAH: f64 = 5000.0;
const BATTERY_FULL_V: f64 = 16.8;
const BATTERY_EMPTY_V: f64 = 14.0;
/// Interval between STATUSTEXT reports of malformed input (sim s).
const MALFORMED_REPORT_S: f64 = 5.0;

/// Everything of one vehicle the stepping loop owns.
#[derive(Debug)]
pub struct Slot {
    /// Index of the vehicle in the fleet (0-based).
    pub index: usize,
    /// MAVLink system id.
    pub sysid: u8,
    /// The simulated vehicle (core).
    pub vehicle: Vehicle,
    /// Its autopilot.
    pub ap: Autopilot,
    /// The API link (0) and the GCS link (1).
    pub links: [Link; 2],
    /// The `.tlog` of its frames (`--tlog`).
    pub tlog: Option<Tlog>,
    /// The `.ulg` flight log (`--ulog`), sampled after every step.
    pub ulog: Option<super::ulog::Ulog>,
    /// Geodetic origin of the shared NED frame (lat, lon, alt AMSL at z = 0).
    pub origin: [f64; 3],
    consumed_mah: f64,
    frames: Vec<Frame>,
    /// The bridge's actions for the message being handled (kept to reuse its allocation).
    actions: Vec<Action>,
    due: Vec<Stream>,
    malformed_reported: u64,
    malformed_report_t: f64,
    /// Signing refusals already announced by STATUSTEXT (both links).
    signing_reported: u64,
    /// Peer evictions already announced by STATUSTEXT (both links).
    evictions_reported: u64,
    /// Wall clock of the process start in Unix µs (tlog timestamps = this + sim time).
    pub unix_start_us: u64,
    /// Lockstep clock grant (`--lockstep`; None: sim time follows the wall clock).
    pub grant: Option<super::lockstep::Grant>,
    /// Origin of the mission protocol's clock: its retries and timeouts are the ground station's
    /// wall-clock patience, whatever the speed-up.
    mission_t0: Instant,
}

/// What the autopilot navigates on: the estimate (the truth with the `ideal` profile).
fn nav_of(v: &Vehicle) -> NavInput {
    let s = v.measured();
    NavInput {
        p_n: s.p_n,
        v_n: s.v_n,
        euler: s.euler,
        on_ground: s.on_ground,
    }
}

fn ms(t: f64) -> u32 {
    (t * 1e3).max(0.0) as u64 as u32
}

fn us(t: f64) -> u64 {
    (t * 1e6).max(0.0) as u64
}

/// Sensor bits present/enabled/healthy in SYS_STATUS (MAVSDK health, QGC ready-to-fly).
fn sensors() -> u32 {
    sensor_bits::GYRO
        | sensor_bits::ACCEL
        | sensor_bits::MAG
        | sensor_bits::ABS_PRESSURE
        | sensor_bits::GPS
}

impl Slot {
    /// One vehicle: its core and autopilot from `config` at `spawn`, with its two links.
    #[allow(
        clippy::too_many_arguments,
        reason = "one vehicle's whole set-up, passed once at fleet start"
    )]
    pub fn new(
        index: usize,
        config: Config,
        spawn: [f64; 3],
        origin: [f64; 3],
        links: [Link; 2],
        tlog: Option<Tlog>,
        unix_start_us: u64,
    ) -> Result<Slot, crate::core::ParamError> {
        let sysid = config.ap.sys_id;
        let vehicle = Vehicle::new(config.vehicle.clone(), config.gains.clone(), spawn, 0.0)?;
        let mut vehicle = vehicle;
        vehicle.set_wind(config.wind.clone());
        // Before the sensors: the mismatch rebuilds the plant from the nominal parameters and
        // SIM_SPREAD's draw (set in apply_sensors) goes on top of it.
        config.apply_plant(&mut vehicle)?;
        apply_sensors(&mut vehicle, &config.sensors, index)?;
        vehicle.set_turbulence(&turbulence_of(&config, index))?;
        vehicle.set_actuator_faults(config.faults.to_faults())?;
        let nav = nav_of(&vehicle);
        let (lat, lon) = geodetic(origin, spawn);
        let home = Home {
            p_n: spawn,
            yaw: 0.0,
            lat_deg: lat,
            lon_deg: lon,
            alt_amsl_m: origin[2] - spawn[2],
        };
        let ap = Autopilot::new(config, home, &nav, 2, 0.0);
        let mut slot = Slot {
            index,
            sysid,
            vehicle,
            ap,
            links,
            tlog,
            ulog: None,
            origin,
            consumed_mah: 0.0,
            frames: Vec::new(),
            actions: Vec::new(),
            due: Vec::new(),
            malformed_reported: 0,
            malformed_report_t: 0.0,
            signing_reported: 0,
            evictions_reported: 0,
            unix_start_us,
            grant: None,
            mission_t0: Instant::now(),
        };
        slot.apply_link_faults();
        Ok(slot)
    }

    fn unix_us(&self, t: f64) -> u64 {
        self.unix_start_us + us(t)
    }

    fn send(&mut self, link: usize, msg: &Outbound, t: f64, now: Instant) {
        let u = self.unix_us(t);
        self.links[link].push(msg, self.tlog.as_mut(), u, now);
    }

    /// A periodic stream frame: the link may hold it briefly to share a datagram
    /// ([`super::link::STREAM_COALESCE`]).
    fn send_stream(&mut self, link: usize, msg: &Outbound, t: f64, now: Instant) {
        let u = self.unix_us(t);
        self.links[link].push_stream(msg, self.tlog.as_mut(), u, now);
    }

    fn send_all(&mut self, msg: &Outbound, t: f64, now: Instant) {
        // Every announcement (failsafes, mode changes, refusals, link reports) is also a
        // logged string of the ULog, as PX4 logs its mavlink_log messages.
        // Mission progress goes out the same way: mission_result is logged at once.
        if let Some(u) = self.ulog.as_mut() {
            match msg {
                Outbound::StatusText { severity, text } => {
                    u.logger.log_text(t, *severity as u8, text)
                }
                Outbound::MissionItemReached { seq } => {
                    u.logger.mission_changed(t, Some(*seq), &self.ap)
                }
                Outbound::MissionCurrent { .. } => u.logger.mission_changed(t, None, &self.ap),
                _ => {}
            }
        }
        for l in 0..self.links.len() {
            self.send(l, msg, t, now);
        }
    }

    /// Handles one datagram received on `link` at sim time `t` (after the link's injected
    /// faults, if any: then it may be dropped, or handled later by [`Slot::deliver_delayed`]).
    pub fn on_datagram(
        &mut self,
        link: usize,
        from: SocketAddr,
        data: &[u8],
        t: f64,
        now: Instant,
    ) {
        if let Some(f) = self.links[link].faults.as_mut() {
            f.inbound.push(now, from, data);
            self.deliver_delayed(t, now);
            return;
        }
        self.handle_datagram(link, from, data, t, now);
    }

    /// Handles the inbound datagrams whose injected delay has passed (call every iteration).
    pub fn deliver_delayed(&mut self, t: f64, now: Instant) {
        for link in 0..self.links.len() {
            while let Some((from, d)) = self.links[link]
                .faults
                .as_mut()
                .and_then(|f| f.inbound.pop_due(now))
            {
                self.handle_datagram(link, from, &d, t, now);
            }
        }
    }

    /// Injected link faults from the SIM_* params (at start and after every PARAM_SET).
    fn apply_link_faults(&mut self) {
        let lf = self.ap.config().ap.link_faults;
        for (i, l) in self.links.iter_mut().enumerate() {
            let spec = super::faults::FaultSpec {
                loss_pct: lf.loss_pct[i],
                latency_ms: lf.latency_ms[i],
                jitter_ms: lf.jitter_ms[i],
            };
            match l.faults.as_mut() {
                Some(f) => f.set_spec(spec),
                None if !spec.is_clean() => {
                    l.faults = Some(super::faults::LinkFaults::new(spec, lf.seed, i))
                }
                None => {}
            }
        }
    }

    fn handle_datagram(
        &mut self,
        link: usize,
        from: SocketAddr,
        data: &[u8],
        t: f64,
        now: Instant,
    ) {
        let mut frames = std::mem::take(&mut self.frames);
        frames.clear();
        self.links[link].parser.parse(data, &mut frames);
        // Only a valid frame earns the stream (DESIGN §2): garbage, bad CRCs and refused
        // signatures are answered with nothing, so the vehicle cannot be aimed at a spoofed
        // source. Admitted before the frames are handled so that a new peer sees its own ACK.
        if frames.iter().any(|f| self.links[link].admits(f)) {
            self.links[link].heard(from, now);
        }
        for f in &frames {
            // Logged without signatures and never a SETUP_SIGNING key (the writer sees to both).
            if let Some(tl) = self.tlog.as_mut() {
                tl.write_frames(self.unix_start_us + us(t), f.raw());
            }
            match translate(f, self.sysid) {
                Ok(msg) => self.on_inbound(link, msg, t, now),
                Err(r) => {
                    self.links[link].parser.stats.count_rejection(&r);
                    self.on_rejected(link, &r, t, now);
                }
            }
        }
        self.frames = frames;
    }

    fn on_rejected(&mut self, link: usize, r: &Rejected, t: f64, now: Instant) {
        if !matches!(r, Rejected::NotForUs) {
            tracing::debug!(
                "sitl: vehicle {} link {link}: input refused at sim {t:.3} s: {r:?}",
                self.sysid
            );
        }
        let mut actions = std::mem::take(&mut self.actions);
        bridge::on_rejected(&mut self.ap, link, r, &mut actions);
        self.execute(actions, t, now);
    }

    /// Hands one translated message to the autopilot's bridge, which decides; this only
    /// carries out what it returns.
    fn on_inbound(&mut self, link: usize, msg: Inbound, t: f64, now: Instant) {
        let ctx = InboundCtx {
            link,
            t,
            mission_clock_s: self.mission_clock(now),
            nav: nav_of(&self.vehicle),
            vehicle_index: self.index,
        };
        let mut actions = std::mem::take(&mut self.actions);
        bridge::on_inbound(&mut self.ap, msg, &ctx, &mut actions);
        self.execute(actions, t, now);
    }

    /// Carries out the bridge's actions in order (moving bytes and applying parameter changes
    /// to the plant), then keeps the emptied buffer for the next message.
    fn execute(&mut self, mut actions: Vec<Action>, t: f64, now: Instant) {
        for a in actions.drain(..) {
            match a {
                Action::Send { link, msg } => {
                    if let Outbound::CommandAck {
                        command,
                        result,
                        target_system,
                        target_component,
                    } = &msg
                    {
                        tracing::debug!(
                            "sitl: vehicle {} link {link}: command {command} from \
                             {target_system}/{target_component} at sim {t:.3} s -> {result:?}",
                            self.sysid
                        );
                    }
                    self.send(link, &msg, t, now)
                }
                Action::Announce(msg) => {
                    if let Outbound::StatusText { severity, text } = &msg {
                        tracing::debug!(
                            "sitl: vehicle {} at sim {t:.3} s: STATUSTEXT {severity:?} {text}",
                            self.sysid
                        );
                    }
                    self.send_all(&msg, t, now)
                }
                Action::SendStream { link, stream } => {
                    let msg = self.build(stream, t);
                    self.send(link, &msg, t, now);
                }
                Action::AnnounceStream(stream) => {
                    let msg = self.build(stream, t);
                    self.send_all(&msg, t, now);
                }
                Action::SyncArmed => self.sync_armed(),
                Action::ParamChanged(c) => {
                    self.apply(c.group);
                    self.apply_link_faults();
                    if let (Some(u), Some((name, v))) =
                        (self.ulog.as_mut(), self.ap.params().get(c.index))
                    {
                        u.logger.param_changed(name, v);
                    }
                }
                Action::SystemTime {
                    link,
                    source,
                    time_boot_ms,
                } => {
                    if let Some(g) = self.grant.as_mut() {
                        g.on_system_time(link, (source.sysid, source.compid), time_boot_ms, now);
                    }
                }
            }
        }
        self.actions = actions;
    }

    fn mission_clock(&self, now: Instant) -> f64 {
        now.saturating_duration_since(self.mission_t0).as_secs_f64()
    }

    /// Sends what the mission protocol asked for and announces mission progress
    /// ([`bridge::mission_actions`]).
    fn flush_mission(&mut self, t: f64, now: Instant) {
        let nav = nav_of(&self.vehicle);
        let mut actions = std::mem::take(&mut self.actions);
        bridge::mission_actions(&mut self.ap, t, &nav, &mut actions);
        self.execute(actions, t, now);
    }

    /// Re-applies the part of the configuration a PARAM_SET changed (takes effect next step).
    fn apply(&mut self, group: ParamGroup) {
        let c = self.ap.config().clone();
        match group {
            ParamGroup::Vehicle => {
                // The plant keeps its SIM_SPREAD draw around the new nominal parameters.
                let plant = spread_params(
                    &c.vehicle,
                    c.sensors.spread,
                    c.sensors.seed.wrapping_add(self.index as u64),
                );
                if self.vehicle.set_params(c.vehicle).is_ok() {
                    let _ = self.vehicle.set_plant_params(&plant);
                }
            }
            ParamGroup::Gains => {
                let _ = self.vehicle.set_gains(c.gains);
            }
            ParamGroup::Wind => {
                self.vehicle.set_wind(c.wind.clone());
                let _ = self.vehicle.set_turbulence(&turbulence_of(&c, self.index));
            }
            ParamGroup::Faults => {
                let _ = self.vehicle.set_actuator_faults(c.faults.to_faults());
                self.vehicle.set_position_dropout(c.faults.pos_dropout);
                self.vehicle.set_baro_fault(c.faults.baro());
            }
            ParamGroup::Sensors => {
                let _ = apply_sensors(&mut self.vehicle, &c.sensors, self.index);
                self.vehicle.set_position_dropout(c.faults.pos_dropout);
                self.vehicle.set_baro_fault(c.faults.baro());
            }
            ParamGroup::Plant => {
                // The mismatch rebuilds the plant from the nominal parameters; the SIM_SPREAD
                // draw goes on top again.
                let plant = spread_params(
                    &c.vehicle,
                    c.sensors.spread,
                    c.sensors.seed.wrapping_add(self.index as u64),
                );
                if c.apply_plant(&mut self.vehicle).is_ok() {
                    let _ = self.vehicle.set_plant_params(&plant);
                }
            }
            ParamGroup::Autopilot => {}
        }
    }

    fn sync_armed(&mut self) {
        let armed = self.ap.commander().armed();
        if self.vehicle.armed() != armed {
            self.vehicle.set_armed(armed);
        }
    }

    fn flush_events(&mut self, t: f64, now: Instant) {
        let mut actions = std::mem::take(&mut self.actions);
        bridge::event_actions(&mut self.ap, &mut actions);
        self.execute(actions, t, now);
    }

    /// Advances the vehicle by one physics step from sim time `t` and emits what is due.
    pub fn step(&mut self, t: f64, dt: f64, now: Instant) {
        let target = self.pre_step(t);
        self.vehicle.step(dt, &target);
        self.post_step(t, dt, now);
    }

    /// The autopilot's part before a physics step from `t`: the setpoint the vehicle flies.
    /// [`Slot::step`] is `pre_step`, `vehicle.step`, `post_step`; the stepping threads step
    /// their vehicles in between through the batch (`core::batch`, the same result).
    pub fn pre_step(&mut self, t: f64) -> crate::core::Setpoint {
        let nav = nav_of(&self.vehicle);
        let target = self.ap.update(t, &nav);
        self.sync_armed();
        target
    }

    /// The autopilot's and the links' part after the physics step from `t` to `t + dt`.
    pub fn post_step(&mut self, t: f64, dt: f64, now: Instant) {
        let t1 = t + dt;
        if let Some(st) = self.vehicle.estimator_status() {
            let failure = if !st.healthy {
                Some("estimate diverged")
            } else if !st.pos_aided {
                Some("position aiding lost")
            } else {
                None
            };
            let nav = nav_of(&self.vehicle);
            self.ap.on_estimator(t1, failure, &nav);
        }
        let current = if self.vehicle.armed() { 10.0 } else { 0.3 };
        self.consumed_mah += current * dt / 3.6;
        let w = self.mission_clock(now);
        self.ap.mission_mut().tick(w);
        self.flush_mission(t1, now);
        self.flush_events(t1, now);
        for link in 0..self.links.len() {
            let mut due = std::mem::take(&mut self.due);
            due.clear();
            if let Some(s) = self.ap.scheduler_mut(link) {
                s.poll(t1, &mut due);
            }
            for s in &due {
                let msg = self.build(*s, t1);
                self.send_stream(link, &msg, t1, now);
            }
            self.due = due;
        }
        self.report_malformed(t1, now);
        if self.ulog.is_some() {
            self.log_step(t1);
        }
    }

    /// Samples the ULog topics due at `t` (after the step that reached it).
    fn log_step(&mut self, t: f64) {
        // The reported (estimated) position, as GLOBAL_POSITION_INT: vehicle_gps_position and
        // vehicle_global_position are the estimate's topics.
        let st = self.vehicle.measured();
        let (lat, lon) = geodetic(self.origin, st.p_n);
        let x = crate::autopilot::LogInput {
            t,
            unix_us: self.unix_us(t),
            global: [lat, lon, self.origin[2] - st.p_n[2]],
            origin: self.origin,
            battery_v: self.battery_v(),
            battery_a: if self.ap.commander().armed() {
                10.0
            } else {
                0.3
            },
            discharged_mah: self.consumed_mah,
            battery_remaining: (1.0 - self.consumed_mah / BATTERY_CAPACITY_MAH).clamp(0.0, 1.0),
        };
        if let Some(u) = self.ulog.as_mut() {
            u.logger.log(&x, &self.vehicle, &self.ap);
            u.poll();
        }
    }

    /// The answer to a lockstep grant, at sim time `t`: after every frame the steps produced,
    /// one datagram of its own on the API link with HEARTBEAT, EXTENDED_SYS_STATE, then
    /// LOCAL_POSITION_NED and ATTITUDE stamped `time_boot_ms` = the instant reached. Whatever a
    /// controller decides on (mode, armed, landed state, pose) is in it, so a lost stream frame
    /// cannot delay what the controller sees: a resent grant brings the whole answer again.
    pub fn lockstep_reply(&mut self, t: f64, time_boot_ms: u32, now: Instant) {
        self.links[LINK_API].flush_now(now);
        // The estimate, as the periodic LOCAL_POSITION_NED / ATTITUDE (the truth with `ideal`).
        let st = self.vehicle.measured();
        let hb = self.build(Stream::Heartbeat, t);
        let ess = self.build(Stream::ExtendedSysState, t);
        let pos = Outbound::LocalPositionNed(LocalPosition {
            time_boot_ms,
            p_n: st.p_n,
            v_n: st.v_n,
        });
        let att = Outbound::Attitude(AttitudeEuler {
            time_boot_ms,
            euler: st.euler,
            w_b: st.w_b,
        });
        // A client that asked for the truth (HIL_STATE_QUATERNION) gets it, and the home that
        // places it, in the same answer: what it logs then does not depend on stream timing.
        let truth = self
            .ap
            .scheduler_mut(LINK_API)
            .is_some_and(|s| s.interval_us(115) > 0);
        if truth {
            let home = self.build(Stream::HomePosition, t);
            let hil = self.build(Stream::HilStateQuaternion, t);
            for m in [&hb, &ess, &home, &hil] {
                self.send(LINK_API, m, t, now);
            }
            for m in [&pos, &att] {
                self.send(LINK_API, m, t, now);
            }
        } else {
            for m in [&hb, &ess, &pos, &att] {
                self.send(LINK_API, m, t, now);
            }
        }
        if let Some(g) = self.grant.as_mut() {
            g.reply_due = false;
        }
    }

    /// Between lockstep periods (the clock held at `t`): the mission protocol's retries and
    /// timeouts run on the wall clock (as [`Slot::step`] runs them), so an upload or download
    /// by a ground station completes even while no grant comes.
    pub fn lockstep_idle(&mut self, t: f64, now: Instant) {
        let w = self.mission_clock(now);
        self.ap.mission_mut().tick(w);
        self.flush_mission(t, now);
    }

    /// While the lockstep clock is held: a HEARTBEAT on every link (a listening controller
    /// learns where the vehicle is, a GCS still sees it) and, if given, a STATUSTEXT warning.
    pub fn lockstep_held(&mut self, t: f64, text: Option<&str>, now: Instant) {
        let hb = self.build(Stream::Heartbeat, t);
        self.send_all(&hb, t, now);
        if let Some(text) = text {
            self.send_all(
                &Outbound::StatusText {
                    severity: proto::types::Severity::Warning,
                    text: text.to_string(),
                },
                t,
                now,
            );
        }
    }

    /// SYS_STATUS errors_comm (both links) and drop_rate_comm (worst link).
    fn rx_total(&self) -> (u16, u16) {
        let (a, b) = (&self.links[0].parser.stats, &self.links[1].parser.stats);
        (
            a.errors_comm().saturating_add(b.errors_comm()),
            a.drop_rate_comm().max(b.drop_rate_comm()),
        )
    }

    fn report_malformed(&mut self, t: f64, now: Instant) {
        if t - self.malformed_report_t < MALFORMED_REPORT_S {
            return;
        }
        self.malformed_report_t = t;
        let a = self.links[0].parser.stats;
        let b = self.links[1].parser.stats;
        let bad = a.bad_crc
            + a.truncated
            + a.unknown_msg
            + a.bad_flags
            + a.bad_payload
            + a.garbage_bytes
            + b.bad_crc
            + b.truncated
            + b.unknown_msg
            + b.bad_flags
            + b.bad_payload
            + b.garbage_bytes;
        if bad > self.malformed_reported {
            self.malformed_reported = bad;
            let text = format!(
                "Link: malformed input dropped: crc {} trunc {} unknown {} garbage {}B",
                a.bad_crc + b.bad_crc,
                a.truncated + b.truncated,
                a.unknown_msg + b.unknown_msg,
                a.garbage_bytes + b.garbage_bytes
            );
            self.send_all(
                &Outbound::StatusText {
                    severity: proto::types::Severity::Notice,
                    text,
                },
                t,
                now,
            );
        }
        self.report_signing(t, now);
        self.report_peers(t, now);
    }

    /// Peer-table evictions (both links) by STATUSTEXT when they grew: a link that keeps
    /// evicting is being flooded with new source addresses (or has more clients than
    /// [`super::link::MAX_PEERS`]).
    fn report_peers(&mut self, t: f64, now: Instant) {
        let evicted = self.links[0].peers_evicted + self.links[1].peers_evicted;
        if evicted > self.evictions_reported {
            self.evictions_reported = evicted;
            let text = format!(
                "Peers: admitted {} evicted {} live {}/{} max {}",
                self.links[0].peers_admitted + self.links[1].peers_admitted,
                evicted,
                self.links[0].peer_count(now),
                self.links[1].peer_count(now),
                super::link::MAX_PEERS
            );
            self.send_all(
                &Outbound::StatusText {
                    severity: proto::types::Severity::Warning,
                    text,
                },
                t,
                now,
            );
        }
    }

    /// Signing refusals per reason (both links), by STATUSTEXT when they grew: the only place
    /// their reasons are visible to a client (SYS_STATUS errors_comm counts them in its total,
    /// with malformed input: [`proto::wire::RxStats::errors_comm`]).
    fn report_signing(&mut self, t: f64, now: Instant) {
        let (a, b) = (self.links[0].parser.stats, self.links[1].parser.stats);
        let total = a.rejected_signing + b.rejected_signing;
        if total > self.signing_reported {
            self.signing_reported = total;
            let text = format!(
                "Sign rej: unsigned {} badsig {} replay {}",
                a.rejected_unsigned + b.rejected_unsigned,
                a.rejected_bad_signature + b.rejected_bad_signature,
                a.rejected_replay + b.rejected_replay
            );
            self.send_all(
                &Outbound::StatusText {
                    severity: proto::types::Severity::Warning,
                    text,
                },
                t,
                now,
            );
        }
    }

    /// Builds telemetry message `s` at sim time `t`. Position, velocity and attitude are the
    /// estimate (as PX4 reports EKF2's); HIL_STATE_QUATERNION is the truth.
    pub fn build(&self, s: Stream, t: f64) -> Outbound {
        let st = self.vehicle.measured();
        let c = self.ap.commander();
        let (lat, lon) = geodetic(self.origin, st.p_n);
        let alt = self.origin[2] - st.p_n[2];
        let home = c.home();
        let yaw_deg = st.euler[2].to_degrees().rem_euclid(360.0);
        match s {
            Stream::Heartbeat => Outbound::Heartbeat(VehicleHeartbeat {
                mode: c.mode(),
                armed: c.armed(),
                // STANDBY / ACTIVE, CRITICAL while a failsafe acts (as PX4).
                system_status: c.system_status(),
            }),
            Stream::SysStatus => {
                let (errors_comm, drop_rate_comm) = self.rx_total();
                let prearm = if crate::autopilot::ParamTable::validate_config(self.ap.config())
                    .is_ok()
                    && self.ap.config().vehicle.can_hover()
                {
                    sensor_bits::PREARM_CHECK
                } else {
                    0
                };
                let remaining = 1.0 - self.consumed_mah / BATTERY_CAPACITY_MAH;
                let status = SysStatus {
                    sensors_present: sensors() | sensor_bits::PREARM_CHECK,
                    sensors_enabled: sensors() | sensor_bits::PREARM_CHECK,
                    sensors_health: sensors() | prearm,
                    load_permille: 100,
                    voltage_v: self.battery_v(),
                    current_a: if c.armed() { 10.0 } else { 0.3 },
                    battery_remaining_pct: (remaining * 100.0).clamp(0.0, 100.0) as i8,
                    drop_rate_comm,
                    errors_comm,
                };
                Outbound::SysStatus(status)
            }
            Stream::ExtendedSysState => Outbound::ExtendedSysState {
                landed_state: c.landed_state(),
            },
            Stream::MissionCurrent => {
                let (seq, total, state) = c.mission_current();
                Outbound::MissionCurrent { seq, total, state }
            }
            Stream::Attitude => Outbound::Attitude(AttitudeEuler {
                time_boot_ms: ms(t),
                euler: st.euler,
                w_b: st.w_b,
            }),
            Stream::AttitudeQuaternion => Outbound::AttitudeQuaternion(AttitudeQuaternion {
                time_boot_ms: ms(t),
                q_nb: self.vehicle.measured_quaternion(),
                w_b: st.w_b,
            }),
            Stream::LocalPositionNed => Outbound::LocalPositionNed(LocalPosition {
                time_boot_ms: ms(t),
                p_n: st.p_n,
                v_n: st.v_n,
            }),
            Stream::GlobalPositionInt => Outbound::GlobalPositionInt(GlobalPosition {
                time_boot_ms: ms(t),
                lat_deg: lat,
                lon_deg: lon,
                alt_m: alt,
                relative_alt_m: home.p_n[2] - st.p_n[2],
                v_n: st.v_n,
                heading_deg: Some(yaw_deg),
            }),
            Stream::GpsRawInt => Outbound::GpsRawInt(GpsRaw {
                time_usec: us(t),
                fix_type: 3,
                lat_deg: lat,
                lon_deg: lon,
                alt_m: alt,
                eph: 0.8,
                epv: 1.2,
                vel_ms: st.v_n[0].hypot(st.v_n[1]),
                cog_deg: st.v_n[1].atan2(st.v_n[0]).to_degrees().rem_euclid(360.0),
                satellites_visible: 12,
            }),
            Stream::VfrHud => {
                let omax = self.ap.config().vehicle.omega_max.max(1.0);
                let mean = (st.omega[0] + st.omega[1] + st.omega[2]) / 3.0;
                Outbound::VfrHud(VfrHud {
                    airspeed: st.v_n[0].hypot(st.v_n[1]),
                    groundspeed: st.v_n[0].hypot(st.v_n[1]),
                    alt_m: alt,
                    climb: -st.v_n[2],
                    heading_deg: yaw_deg as i16,
                    throttle_pct: (mean / omax * 100.0).clamp(0.0, 100.0) as u16,
                })
            }
            Stream::HomePosition => Outbound::HomePosition(HomePosition {
                lat_deg: home.lat_deg,
                lon_deg: home.lon_deg,
                alt_m: home.alt_amsl_m,
                p_n: home.p_n,
            }),
            Stream::BatteryStatus => Outbound::BatteryStatus(BatteryStatus {
                voltage_v: self.battery_v(),
                current_a: if c.armed() { 10.0 } else { 0.3 },
                consumed_mah: self.consumed_mah,
                remaining_pct: ((1.0 - self.consumed_mah / BATTERY_CAPACITY_MAH) * 100.0)
                    .clamp(0.0, 100.0) as i8,
            }),
            Stream::ActuatorOutputStatus => Outbound::ActuatorOutputStatus(ActuatorOutputs {
                time_usec: us(t),
                omega: st.omega,
                alpha: st.alpha,
            }),
            Stream::ServoOutputRaw => {
                let v = &self.ap.config().vehicle;
                let mut pwm = [0u16; 8];
                for i in 0..3 {
                    pwm[i] = (1000.0 + st.omega[i] / v.omega_max.max(1.0) * 1000.0)
                        .clamp(1000.0, 2000.0) as u16;
                    pwm[i + 3] = (1500.0 + st.alpha[i] / v.tilt_max.max(1e-3) * 500.0)
                        .clamp(1000.0, 2000.0) as u16;
                }
                Outbound::ServoOutputRaw {
                    time_usec: us(t) as u32,
                    pwm,
                }
            }
            Stream::PositionTargetLocalNed => {
                let tg = c.target();
                Outbound::PositionTargetLocalNed {
                    time_boot_ms: ms(t),
                    frame: SetpointFrame::LocalNed,
                    target: PositionTarget {
                        position: Some(tg.p_n),
                        velocity: Some(tg.v_ff_n),
                        acceleration: Some(tg.a_ff_n),
                        yaw: Some(tg.euler[2]),
                        yaw_rate: Some(tg.euler_rate_ff[2]),
                    },
                }
            }
            Stream::EstimatorStatus => Outbound::EstimatorStatus(self.estimator_status_msg(t)),
            Stream::HilStateQuaternion => {
                let tr = self.vehicle.state();
                let (lat, lon) = geodetic(self.origin, tr.p_n);
                let q = self.vehicle.quaternion();
                let r = crate::core::model::rotation_be_quat(&q);
                let g = self.ap.config().vehicle.gravity;
                let acc_b =
                    crate::core::model::mat_t_vec(&r, [tr.a_n[0], tr.a_n[1], tr.a_n[2] - g]);
                Outbound::HilStateQuaternion(HilStateQuaternion {
                    time_usec: us(t),
                    q_nb: q,
                    w_b: tr.w_b,
                    lat_deg: lat,
                    lon_deg: lon,
                    alt_m: self.origin[2] - tr.p_n[2],
                    v_n: tr.v_n,
                    acc_b,
                })
            }
            Stream::AttitudeTarget => {
                let tg = c.target();
                let v = &self.ap.config().vehicle;
                // Collective thrust as a fraction of the maximum (PX4 reports 0 for multicopters,
                // PX4 issue #16465; this reports the real value).
                let thrust: f64 = st.omega.iter().map(|w| v.k_t * w * w).sum::<f64>()
                    / (3.0 * v.k_t * v.omega_max * v.omega_max).max(1e-9);
                Outbound::AttitudeTarget {
                    time_boot_ms: ms(t),
                    target: AttitudeTarget {
                        q: Some(proto::attitude::quat_from_euler(tg.euler)),
                        body_rates: Some(proto::attitude::body_rates(tg.euler, tg.euler_rate_ff)),
                        thrust: Some(thrust.clamp(0.0, 1.0)),
                        thrust_body: None,
                    },
                }
            }
        }
    }

    /// ESTIMATOR_STATUS: the `ideal` profile reports a perfect estimate (every solution flag,
    /// ratios 0, accuracy 0).
    fn estimator_status_msg(&self, t: f64) -> EstimatorStatusMsg {
        use estimator_flags as f;
        let all = f::ATTITUDE
            | f::VELOCITY_HORIZ
            | f::VELOCITY_VERT
            | f::POS_HORIZ_REL
            | f::POS_HORIZ_ABS
            | f::POS_VERT_ABS;
        let mut m = EstimatorStatusMsg {
            time_usec: us(t),
            flags: all,
            ..EstimatorStatusMsg::default()
        };
        if let (Some(st), Some(est)) = (self.vehicle.estimator_status(), self.vehicle.estimator()) {
            let (sp, _) = est.sigmas();
            m.pos_horiz_ratio = st.pos_h_test_ratio;
            // PX4 streams estimator_status.hgt_test_ratio here: the height sources in use
            // (baro and the position source's height).
            m.pos_vert_ratio = st.hgt_test_ratio;
            m.vel_ratio = st.vel_test_ratio;
            m.mag_ratio = st.mag_test_ratio;
            m.pos_horiz_accuracy = sp[0].hypot(sp[1]);
            m.pos_vert_accuracy = sp[2];
            m.flags = if !st.healthy {
                f::ACCEL_ERROR
            } else if st.pos_aided {
                all
            } else {
                // Dead reckoning: attitude and velocity only (PX4 sets CONST_POS_MODE then).
                f::ATTITUDE | f::VELOCITY_HORIZ | f::VELOCITY_VERT | f::CONST_POS_MODE
            };
        }
        m
    }

    fn battery_v(&self) -> f64 {
        let frac = (1.0 - self.consumed_mah / BATTERY_CAPACITY_MAH).clamp(0.0, 1.0);
        BATTERY_EMPTY_V + (BATTERY_FULL_V - BATTERY_EMPTY_V) * frac
    }

    /// Wall clock (Unix µs) for signing on both links.
    pub fn set_wall_clock(&mut self, unix_us: u64) {
        for l in &mut self.links {
            l.set_wall_clock(unix_us);
        }
    }

    /// Sends pending datagrams of both links (stream frames may be held briefly, see
    /// [`super::link::Link::flush`]).
    pub fn flush(&mut self, now: Instant) {
        for l in &mut self.links {
            l.flush(now);
        }
    }

    /// Sends everything pending now (at shutdown).
    pub fn flush_now(&mut self, now: Instant) {
        for l in &mut self.links {
            l.flush_now(now);
        }
    }
}

/// Latitude/longitude (deg) of local NED point `p_n` given the frame origin (flat earth).
/// Turbulence of vehicle `index`: each vehicle its own realisation (WIND_SEED + i), the
/// longitudinal axis along the mean wind.
fn turbulence_of(c: &Config, index: usize) -> crate::core::Turbulence {
    let w = c.wind.mean_n;
    let heading = if w[0] == 0.0 && w[1] == 0.0 {
        0.0
    } else {
        w[1].atan2(w[0])
    };
    crate::core::Turbulence {
        seed: c.wind.seed.wrapping_add(index as u64),
        heading,
        ..c.turbulence.clone()
    }
}

/// Sensors and estimator of vehicle `index` from the configuration (none for `ideal`), and the
/// plant spread (SIM_SPREAD) drawn from the same seed. Public so the pure-core users
/// (python's Fleet, the core_trajectory example) seed vehicle `index` exactly as sitl does.
pub fn apply_sensors(
    v: &mut Vehicle,
    c: &crate::autopilot::SensorConfig,
    index: usize,
) -> Result<(), crate::core::ParamError> {
    let nominal = v.params().clone();
    v.set_plant_params(&spread_params(
        &nominal,
        c.spread,
        c.seed.wrapping_add(index as u64),
    ))?;
    match c.for_vehicle(index) {
        Some((s, e)) => v.set_onboard(c.profile, s, e),
        None => v.set_profile(crate::core::Profile::Ideal, 0),
    }
}

/// `p` with mass, inertia, k_t and the two time constants scaled by 1 + spread u, u uniform in
/// [-1, 1) from `seed` (spread 0: `p` itself).
pub fn spread_params(
    p: &crate::core::VehicleParams,
    spread: f64,
    seed: u64,
) -> crate::core::VehicleParams {
    if spread <= 0.0 {
        return p.clone();
    }
    let mut st = seed ^ 0x5B2E_AD00_0000_0007;
    let mut f = || 1.0 + spread * (2.0 * crate::core::vehicle::unit_f64_pub(&mut st) - 1.0);
    let mut q = p.clone();
    q.mass *= f();
    // One factor for the inertia keeps the tensor physical (triangle inequality).
    let fi = f();
    q.ix *= fi;
    q.iy *= fi;
    q.iz *= fi;
    q.k_t *= f();
    q.motor_tau *= f();
    q.servo_tau *= f();
    q
}

/// Latitude and longitude (deg) of local position `p_n` (m, NED) about geodetic `origin` (flat earth).
pub fn geodetic(origin: [f64; 3], p_n: [f64; 3]) -> (f64, f64) {
    let lat0 = origin[0].to_radians();
    let lat = origin[0] + (p_n[0] / EARTH_RADIUS_M).to_degrees();
    let lon = origin[1] + (p_n[1] / (EARTH_RADIUS_M * lat0.cos().max(1e-6))).to_degrees();
    (lat, lon)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geodetic_offsets() {
        let o = [47.0, 8.0, 488.0];
        let (lat, lon) = geodetic(o, [0.0, 0.0, 0.0]);
        assert_eq!((lat, lon), (47.0, 8.0));
        // 1 km north is 1000 / R rad of latitude.
        let (lat, _) = geodetic(o, [1000.0, 0.0, 0.0]);
        assert!((lat - 47.0 - (1000.0 / EARTH_RADIUS_M).to_degrees()).abs() < 1e-12);
    }
}
