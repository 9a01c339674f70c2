//! The offboard side's MAVLink link to N vehicles (tokio): one UDP socket per vehicle, latest
//! telemetry per vehicle ([`VehicleView`]), commands resent until their COMMAND_ACK, setpoint
//! streaming, a 1 Hz ONBOARD_CONTROLLER heartbeat, optional per-vehicle `.tlog` and signing.
//! [`Monitor`] is the passive variant: every vehicle heard on one socket, by sysid.
//!
//! Vehicle i of a PX4-style SITL fleet sends its API link to 127.0.0.1:14540+i ([`Endpoint::Listen`],
//! "udpin"); the fleet answers whoever it heard from there. [`Endpoint::Connect`] ("udpout")
//! sends first to a known vehicle address instead. With [`FleetConfig::fleet_link`] (opt-in,
//! docs/fleet-link.md) every vehicle's link is instead a record stream on ONE socket shared with
//! `sitl --fleet-link`: many vehicles' frames per datagram, demultiplexed by instance index; the
//! rest of this API is the same. Setpoints then wait (at most ~1 ms, or until
//! [`Fleet::flush`]) for the other vehicles' to share their datagrams; commands leave at once.
//!
//! Background tasks run on the tokio runtime that called [`Fleet::connect`]; with a
//! multi-thread runtime the synchronous calls ([`Fleet::view`], [`Fleet::send_pose_setpoint`])
//! can be used from plain code (e.g. the runner's `Plant`), and the async ones via `block_on`.
//!
//! ```no_run
//! # async fn demo() -> Result<(), offboard::fleet::FleetError> {
//! use offboard::fleet::{Fleet, FleetConfig};
//! use proto::FlightMode;
//! let fleet = Fleet::connect(FleetConfig::local(3, 14540)).await?;
//! fleet.wait_connected(std::time::Duration::from_secs(10)).await?;
//! for i in 0..fleet.len() {
//!     // Streamed in the background, so vehicle 0 keeps OFFBOARD while 1, 2 are set up.
//!     fleet.stream_pose(i, Some([0.0, 0.0, -2.0, 0.0, 0.0, 0.0].into()))?;
//!     fleet.set_mode(i, FlightMode::Offboard).await?;
//!     fleet.arm(i, true).await?;
//! }
//! println!("{:?}", fleet.view(0).p_n);
//! # Ok(()) }
//! ```

use std::collections::VecDeque;
use std::fmt;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use crate::control::Setpoint;
use crate::telemetry::plausibility::Plausibility;
use crate::telemetry::{Folded, TelemetryFold};
use proto::{
    AttitudeTarget, Command, CommandAck, CommandResult, ControllerKind, Encoder, FlightMode, Frame,
    FrameParser, Outbound, ParamValue, PositionTarget, RxStats, SetpointFrame, Signer, SigningKey,
    Target, TelemetryMsg, TlogWriter, UdpLink, Verifier,
};
use tokio::sync::watch;
use tokio::task::JoinHandle;

/// How to reach one vehicle: proto's endpoint grammar (`udpin:`, `udpout:`, `udp://`, `HOST:PORT`).
pub use proto::endpoint::{Endpoint, EndpointError};

/// One vehicle of the fleet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VehicleEndpoint {
    /// Where its link is.
    pub endpoint: Endpoint,
    /// Expected sysid; `None` adopts the first autopilot heartbeat heard.
    pub sysid: Option<u8>,
}

/// Fleet settings.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetConfig {
    /// The vehicles, in order.
    pub vehicles: Vec<VehicleEndpoint>,
    /// Our identity: (sysid, compid) and MAV_TYPE (ONBOARD_CONTROLLER by default).
    pub own_sysid: u8,
    /// Component id the fleet sends as.
    pub own_compid: u8,
    /// What the fleet's HEARTBEAT says it is (GCS or onboard controller).
    pub kind: ControllerKind,
    /// Wait for a COMMAND_ACK this long before resending (MAVSDK: 0.5 s, 4 sends).
    pub command_timeout: Duration,
    /// Sends of a command before it fails with no ACK.
    pub command_tries: u32,
    /// Interval of the fleet's HEARTBEAT.
    pub heartbeat_period: Duration,
    /// Rate of the background pose-setpoint stream ([`Fleet::stream_pose`]); PX4 wants >= 2 Hz.
    pub stream_rate_hz: f64,
    /// Write `vehicle-<i+1>.tlog` (both directions) here.
    pub tlog_dir: Option<PathBuf>,
    /// MAVLink 2 signing for every vehicle link (sign outgoing, verify incoming).
    pub signing: Option<FleetSigning>,
    /// Limits of the telemetry plausibility filter ([`crate::telemetry::plausibility`]); set
    /// `max_speed_mps` to [`crate::telemetry::plausibility::DEFAULT_MAX_SPEED_MPS`] times the speed-up.
    pub plausibility: Plausibility,
    /// Lockstep (docs/lockstep.md) with this clock period, ms: the fleet is the vehicles' clock
    /// master ([`Fleet::lockstep_step`]); no background setpoint stream, waits advance sim time.
    pub lockstep_period_ms: Option<u32>,
    /// The fleet link (docs/fleet-link.md) instead of one socket per vehicle: the vehicles'
    /// endpoints are then not used (not with lockstep).
    pub fleet_link: Option<FleetLinkSpec>,
}

/// Where the fleet link is: vehicle k of [`FleetConfig::vehicles`] is `sitl`'s instance
/// `first_index + k`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FleetLinkSpec {
    /// Our fleet socket (`sitl --fleet-remote` points here).
    pub bind: SocketAddr,
    /// `sitl`'s fleet socket (`sitl --fleet-link`); replies go where each vehicle is heard from.
    pub remote: SocketAddr,
    /// Largest datagram we send (bytes; [`proto::fleet_link::DEFAULT_MAX_DATAGRAM`] fits a
    /// 1,500-byte MTU).
    pub max_datagram: usize,
    /// Instance index of the first vehicle.
    pub first_index: u32,
}

/// Counters of the fleet link's offboard side ([`Fleet::fleet_link_stats`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FleetLinkStats {
    /// What the receive side read and dropped.
    pub rx: proto::fleet_link::EnvelopeStats,
    /// Datagrams sent.
    pub datagrams_sent: u64,
    /// Records sent.
    pub records_sent: u64,
    /// Sends that failed.
    pub send_errors: u64,
}

/// Signing settings of the fleet's links.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FleetSigning {
    /// Signing key.
    pub key: SigningKey,
    /// MAVLink 2 link id of the fleet's signatures.
    pub link_id: u8,
    /// Accept unsigned telemetry too. Without it every unsigned frame is dropped and counted in
    /// `rx_stats.rejected_unsigned`, HEARTBEAT included (PX4's unsigned allow-list protects a
    /// vehicle's input; a spoofed unsigned HEARTBEAT here would fake the vehicle's mode).
    pub accept_unsigned: bool,
}

impl FleetConfig {
    /// Vehicles listened for on 127.0.0.1:`api_base_port`+i, sysid i+1 (DESIGN §2).
    pub fn local(n: usize, api_base_port: u16) -> FleetConfig {
        let vehicles = (0..n)
            .map(|i| VehicleEndpoint {
                endpoint: Endpoint::Listen(SocketAddr::from((
                    [127, 0, 0, 1],
                    api_base_port.saturating_add(i as u16),
                ))),
                sysid: Some(proto::vehicle_sysid(i)),
            })
            .collect();
        FleetConfig::with_vehicles(vehicles)
    }

    /// Default settings for these vehicles.
    pub fn with_vehicles(vehicles: Vec<VehicleEndpoint>) -> FleetConfig {
        FleetConfig {
            vehicles,
            own_sysid: 250,
            own_compid: 191,
            kind: ControllerKind::OnboardController,
            command_timeout: Duration::from_millis(500),
            command_tries: crate::scenario::bounds::DEFAULT_COMMAND_TRIES,
            heartbeat_period: Duration::from_secs(1),
            stream_rate_hz: 20.0,
            tlog_dir: None,
            signing: None,
            plausibility: Plausibility::default(),
            lockstep_period_ms: None,
            fleet_link: None,
        }
    }

    /// `n` vehicles (instances 0..n, sysid i+1) over the fleet link: our socket `bind`, `sitl
    /// --fleet-link` at `remote`.
    pub fn fleet_link(n: usize, bind: SocketAddr, remote: SocketAddr) -> FleetConfig {
        let vehicles = (0..n)
            .map(|i| VehicleEndpoint {
                endpoint: Endpoint::Connect(remote),
                sysid: Some(proto::vehicle_sysid(i)),
            })
            .collect();
        FleetConfig {
            fleet_link: Some(FleetLinkSpec {
                bind,
                remote,
                max_datagram: proto::fleet_link::DEFAULT_MAX_DATAGRAM,
                first_index: 0,
            }),
            ..FleetConfig::with_vehicles(vehicles)
        }
    }
}

pub use crate::telemetry::{VehicleView, STATUSTEXT_KEEP};

/// Fleet failures. Each names the vehicle (0-based index; Display shows "vehicle i+1").
#[derive(Debug)]
pub enum FleetError {
    /// A vehicle's socket could not be bound.
    Bind {
        /// The vehicle.
        vehicle: usize,
        /// The address.
        addr: SocketAddr,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A vehicle's tlog could not be created.
    Tlog {
        /// The vehicle.
        vehicle: usize,
        /// The tlog file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// No vehicle of that index.
    NoSuchVehicle(usize),
    /// Nothing heard from the vehicle yet, so there is nowhere to send (Listen endpoints).
    NotConnected {
        /// The vehicle.
        vehicle: usize,
    },
    /// The vehicle answered with a MAV_RESULT other than ACCEPTED.
    CommandRejected {
        /// The vehicle.
        vehicle: usize,
        /// MAV_CMD number.
        command: u16,
        /// MAV_RESULT it answered.
        result: u8,
    },
    /// No COMMAND_ACK after every try.
    NoAck {
        /// The vehicle.
        vehicle: usize,
        /// MAV_CMD number.
        command: u16,
        /// Sends made.
        tries: u32,
    },
    /// A wait ran out (what it waited for is named).
    Timeout {
        /// The vehicle.
        vehicle: usize,
        /// What was waited for.
        what: String,
    },
    /// The fleet's receive task ended (socket error).
    Closed {
        /// The vehicle.
        vehicle: usize,
    },
}

impl fmt::Display for FleetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FleetError::Bind {
                vehicle,
                addr,
                source,
            } => write!(f, "vehicle {}: cannot bind {addr}: {source}", vehicle + 1),
            FleetError::Tlog {
                vehicle,
                path,
                source,
            } => write!(
                f,
                "vehicle {}: tlog {}: {source}",
                vehicle + 1,
                path.display()
            ),
            FleetError::NoSuchVehicle(i) => write!(f, "no vehicle {}", i + 1),
            FleetError::NotConnected { vehicle } => write!(
                f,
                "vehicle {}: nothing heard yet, nowhere to send",
                vehicle + 1
            ),
            FleetError::CommandRejected {
                vehicle,
                command,
                result,
            } => {
                let name = match CommandResult::from_u8(*result) {
                    Some(r) => format!("{r:?}"),
                    None => format!("MAV_RESULT {result}"),
                };
                write!(
                    f,
                    "vehicle {}: command {command} refused: {name}",
                    vehicle + 1
                )
            }
            FleetError::NoAck {
                vehicle,
                command,
                tries,
            } => {
                write!(
                    f,
                    "vehicle {}: no COMMAND_ACK for command {command} after {tries} tries",
                    vehicle + 1
                )
            }
            FleetError::Timeout { vehicle, what } => {
                write!(f, "vehicle {}: timed out waiting for {what}", vehicle + 1)
            }
            FleetError::Closed { vehicle } => write!(f, "vehicle {}: link closed", vehicle + 1),
        }
    }
}

impl std::error::Error for FleetError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            FleetError::Bind { source, .. } | FleetError::Tlog { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// What the receive side keeps besides the view: ACKs and PARAM_VALUEs with arrival serials.
struct RxState {
    view: VehicleView,
    serial: u64,
    acks: VecDeque<(u64, CommandAck)>,
    params: VecDeque<(u64, String, ParamValue)>,
    fold: TelemetryFold,
}

struct TxState {
    encoder: Encoder,
    buf: Vec<u8>,
    /// Where each frame in `buf` ends (the fleet link packs whole frames).
    cuts: Vec<usize>,
}

/// The fleet link's offboard socket and its packers, shared by every vehicle (docs/fleet-link.md).
struct FleetHub {
    sock: std::net::UdpSocket,
    max: usize,
    packers: Mutex<Vec<(SocketAddr, proto::fleet_link::Packer)>>,
    stats: Mutex<FleetLinkStats>,
}

impl FleetHub {
    fn max_payload(&self) -> usize {
        self.max - proto::fleet_link::HEADER_LEN - proto::fleet_link::RECORD_HEADER_LEN
    }

    /// Queues the record (`index`, `payload`) for `to`; a full datagram leaves at once.
    fn push(&self, to: SocketAddr, index: u32, payload: &[u8]) {
        let mut packers = lock(&self.packers);
        let k = match packers.iter().position(|(a, _)| *a == to) {
            Some(k) => k,
            None => {
                let Ok(p) = proto::fleet_link::Packer::new(self.max) else {
                    return; // checked at connect
                };
                packers.push((to, p));
                packers.len() - 1
            }
        };
        let mut st = lock(&self.stats);
        let sock = &self.sock;
        let (mut sent, mut errors) = (0, 0);
        if packers[k]
            .1
            .push(index, payload, &mut |d: &[u8]| {
                sent += 1;
                if sock.send_to(d, to).is_err() {
                    errors += 1;
                }
            })
            .is_err()
        {
            errors += 1;
        } else {
            st.records_sent += 1;
        }
        st.datagrams_sent += sent;
        st.send_errors += errors;
    }

    /// Sends every partly filled datagram.
    fn flush(&self) {
        let mut packers = lock(&self.packers);
        let sock = &self.sock;
        let (mut sent, mut errors) = (0, 0);
        packers.retain_mut(|(to, p)| {
            if p.pending() == 0 {
                return false;
            }
            p.flush(&mut |d: &[u8]| {
                sent += 1;
                if sock.send_to(d, *to).is_err() {
                    errors += 1;
                }
            });
            true
        });
        drop(packers);
        let mut st = lock(&self.stats);
        st.datagrams_sent += sent;
        st.send_errors += errors;
    }
}

/// A vehicle's way to and from its autopilot.
enum SlotLink {
    /// Its own socket (PX4's per-vehicle ports).
    Own(UdpLink),
    /// Records on the fleet link: the instance index, where `sitl`'s fleet socket is, and the
    /// address this vehicle's valid frames last came from (replies go there).
    Fleet {
        hub: Arc<FleetHub>,
        index: u32,
        remote: SocketAddr,
        heard: Mutex<Option<SocketAddr>>,
    },
}

impl SlotLink {
    /// Sends (or, on the fleet link, queues unless `urgent`) one datagram's worth of frames
    /// `buf` whose frames end at `cuts`; the number of destinations (0: nowhere to send yet).
    fn send(&self, buf: &[u8], cuts: &[usize], urgent: bool) -> usize {
        match self {
            SlotLink::Own(l) => l.send_to_all(buf),
            SlotLink::Fleet {
                hub,
                index,
                remote,
                heard,
            } => {
                let to = lock(heard).unwrap_or(*remote);
                // Whole frames per record, as many as fit.
                let (max, mut from, mut last) = (hub.max_payload(), 0, 0);
                for &c in cuts {
                    if c - from > max && last > from {
                        hub.push(to, *index, &buf[from..last]);
                        from = last;
                    }
                    last = c;
                }
                if last > from {
                    hub.push(to, *index, &buf[from..last]);
                }
                if urgent {
                    hub.flush();
                }
                1
            }
        }
    }

    /// `from` sent a valid frame of this vehicle: it becomes a destination.
    fn admit(&self, from: SocketAddr) {
        match self {
            SlotLink::Own(l) => l.admit(from),
            SlotLink::Fleet { heard, .. } => *lock(heard) = Some(from),
        }
    }

    fn local_addr(&self) -> std::io::Result<SocketAddr> {
        match self {
            SlotLink::Own(l) => l.local_addr(),
            SlotLink::Fleet { hub, .. } => hub.sock.local_addr(),
        }
    }

    fn own(&self) -> Option<&UdpLink> {
        match self {
            SlotLink::Own(l) => Some(l),
            SlotLink::Fleet { .. } => None,
        }
    }
}

struct Slot {
    index: usize,
    link: SlotLink,
    expected_sysid: Option<u8>,
    rx: Mutex<RxState>,
    tx: Mutex<TxState>,
    tlog: Option<Mutex<TlogWriter>>,
    updates: watch::Sender<u64>,
    /// Pose setpoint re-sent by the stream task (None: not streaming).
    stream: Mutex<Option<Setpoint>>,
    /// Lockstep: woken after every datagram, for [`Fleet::lockstep_step`].
    arrivals: Option<Arc<Arrivals>>,
}

/// Datagram arrivals of the whole fleet (a counter and its condition variable): the lockstep
/// step sleeps on it until every vehicle answered, without polling.
#[derive(Debug, Default)]
struct Arrivals {
    count: Mutex<u64>,
    cv: std::sync::Condvar,
}

/// The fleet's lockstep clock: the instant granted to (and answered by) every vehicle.
#[derive(Debug)]
struct LockstepClock {
    period_ms: u32,
    now_ms: Mutex<u32>,
    arrivals: Arc<Arrivals>,
}

/// A vehicle that has not answered a lockstep grant gets it again after this (wall), in case a
/// datagram was lost; it is idempotent (docs/lockstep.md).
const LOCKSTEP_RESEND: Duration = Duration::from_millis(30);
/// No answer to a grant for this long (wall): the vehicle is given up ([`FleetError::Timeout`]).
const LOCKSTEP_GIVE_UP: Duration = Duration::from_secs(5);

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic while holding the lock cannot leave these plain-data states inconsistent.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn unix_usec() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0)
}

/// ZYX Euler angles (roll, pitch, yaw) to the body->NED quaternion (w, x, y, z).
pub fn quaternion_from_euler(roll: f64, pitch: f64, yaw: f64) -> [f64; 4] {
    proto::attitude::quat_from_euler([roll, pitch, yaw])
}

/// A setpoint as the two frames of DESIGN §2: position + yaw, and the attitude quaternion (no
/// thrust, no rates).
fn pose_frames(sp: Setpoint, target: Target, time_boot_ms: u32) -> [Outbound; 2] {
    let pos = PositionTarget {
        position: Some(sp.pos),
        yaw: Some(sp.att[2]),
        ..PositionTarget::default()
    };
    let att = AttitudeTarget {
        q: Some(proto::attitude::quat_from_euler(sp.att)),
        ..AttitudeTarget::default()
    };
    [
        Outbound::SetPositionTargetLocalNed {
            time_boot_ms,
            target,
            frame: SetpointFrame::LocalNed,
            setpoint: pos,
        },
        Outbound::SetAttitudeTarget {
            time_boot_ms,
            target,
            setpoint: att,
        },
    ]
}

const KEEP_ACKS: usize = 32;

impl RxState {
    fn new(index: usize, sysid: Option<u8>) -> RxState {
        RxState {
            view: VehicleView::new(index, sysid),
            serial: 0,
            acks: VecDeque::new(),
            params: VecDeque::new(),
            fold: TelemetryFold::new(Plausibility::default(), STATUSTEXT_KEEP),
        }
    }

    /// Fold one telemetry message from this vehicle into the view ([`TelemetryFold`], the fold
    /// the monitor uses too), unless the plausibility filter drops it first (then nothing of
    /// the view changes but the drop counters); ACKs and PARAM_VALUEs are kept for the link.
    fn apply(&mut self, h: &proto::FrameHeader, msg: TelemetryMsg, now_s: f64) -> bool {
        let st = self;
        let folded = st.fold.apply(&mut st.view, h, msg, now_s);
        if matches!(folded, Folded::Dropped) {
            return false;
        }
        st.serial += 1;
        let serial = st.serial;
        match folded {
            Folded::Text(t) => {
                // A vehicle's warnings are ours to show; its chatter (mode changes, INFO) is detail.
                if t.severity <= proto::Severity::Warning {
                    tracing::warn!(sysid = h.sysid, severity = ?t.severity, "{}", t.text);
                } else {
                    tracing::debug!(sysid = h.sysid, severity = ?t.severity, "{}", t.text);
                }
            }
            Folded::Other(TelemetryMsg::CommandAck(a)) => {
                if st.acks.len() >= KEEP_ACKS {
                    st.acks.pop_front();
                }
                st.acks.push_back((serial, a));
            }
            Folded::Other(TelemetryMsg::ParamValue { name, value, .. }) => {
                if st.params.len() >= KEEP_ACKS {
                    st.params.pop_front();
                }
                st.params.push_back((serial, name, value));
            }
            _ => {}
        }
        true
    }
}

impl Slot {
    /// Folds `frame` into the view; true if it got there (it is this vehicle's and plausible).
    fn handle(&self, frame: &Frame, now_s: f64) -> bool {
        let h = frame.header;
        if h.compid != 1 {
            return false;
        }
        let Some(msg) = proto::translate_telemetry(frame) else {
            return false;
        };
        let mut st = lock(&self.rx);
        if let TelemetryMsg::Heartbeat(hb) = &msg {
            // Adopt the first autopilot's sysid when none was configured.
            if st.view.sysid == 0
                && self.expected_sysid.is_none()
                && hb.autopilot != proto::MAV_AUTOPILOT_INVALID
            {
                st.view.sysid = h.sysid;
            }
        }
        if st.view.sysid == 0 || h.sysid != st.view.sysid {
            return false;
        }
        st.apply(&h, msg, now_s)
    }

    fn send(&self, msg: &Outbound) -> Result<(), FleetError> {
        self.send_frames_with(std::slice::from_ref(msg), true)
    }

    fn send_frames(&self, msgs: &[Outbound]) -> Result<(), FleetError> {
        self.send_frames_with(msgs, true)
    }

    /// Encodes `msgs` back to back into ONE datagram (one `send_to` per destination). Every
    /// MAVLink receiver we talk to parses a datagram as a byte stream: PX4's mavlink_receiver
    /// (`mavlink_parse_char` over every byte read), ArduPilot, pymavlink, MAVSDK and our sitl
    /// (`parse_datagram`); PX4's own sender flushes one message per datagram, which halves
    /// nothing for us (a loopback datagram costs the sender ~3 µs of kernel time).
    /// On the fleet link a non-`urgent` send is queued to share a datagram with the other
    /// vehicles' (setpoints); urgent ones (commands, parameters) leave at once.
    fn send_frames_with(&self, msgs: &[Outbound], urgent: bool) -> Result<(), FleetError> {
        let mut tx = lock(&self.tx);
        let TxState { encoder, buf, cuts } = &mut *tx;
        buf.clear();
        cuts.clear();
        if encoder.signer().is_some() {
            encoder.set_time_unix_usec(unix_usec());
        }
        for msg in msgs {
            encoder.encode(msg, buf);
            cuts.push(buf.len());
        }
        if self.link.send(buf, cuts, urgent) == 0 {
            return Err(FleetError::NotConnected {
                vehicle: self.index,
            });
        }
        if let Some(t) = &self.tlog {
            let _ = lock(t).write_frames(unix_usec(), buf);
        }
        drop(tx);
        lock(&self.rx).view.tx_count += msgs.len() as u64;
        Ok(())
    }

    /// The two setpoints of DESIGN §2 in one datagram ([`Slot::send_frames`]; on the fleet link
    /// one record, queued).
    fn send_pose(&self, sp: Setpoint, time_boot_ms: u32) -> Result<(), FleetError> {
        self.send_frames_with(&pose_frames(sp, self.target(), time_boot_ms), false)
    }

    fn target(&self) -> Target {
        Target {
            system: lock(&self.rx).view.sysid,
            component: 1,
        }
    }
}

impl Slot {
    /// One received datagram: parse (and verify), log, fold into the view, wake the waiters.
    fn ingest(
        &self,
        parser: &mut FrameParser,
        from: SocketAddr,
        data: &[u8],
        start: Instant,
        frames: &mut Vec<Frame>,
    ) {
        frames.clear();
        if parser.verifier().is_some() {
            parser.set_time_unix_usec(unix_usec());
        }
        parser.parse(data, frames);
        // A link that requires signing takes no unsigned telemetry at all: PX4's allow-list
        // (HEARTBEAT, RADIO_STATUS, ...) is for a vehicle's input; here a spoofed unsigned
        // HEARTBEAT would set the vehicle's mode in the view and make the supervisor drop it.
        if parser.verifier().is_some_and(|v| !v.accept_unsigned) {
            let before = frames.len();
            frames.retain(|f| f.header.signed());
            for _ in frames.len()..before {
                parser.stats.count_signing(&proto::Rejected::Unsigned);
                parser.stats.frames_ok = parser.stats.frames_ok.saturating_sub(1);
            }
        }
        let now_s = start.elapsed().as_secs_f64();
        if let Some(t) = &self.tlog {
            let mut t = lock(t);
            let usec = unix_usec();
            for f in frames.iter() {
                let _ = t.write(usec, f.raw());
            }
        }
        // The sender gets our setpoints only once a frame of it reached the view (CRC and
        // signature passed, this vehicle's autopilot, plausible): a garbage or NaN datagram
        // from a spoofed source must not turn the setpoint stream towards that source.
        let mut accepted = false;
        for f in frames.iter() {
            accepted |= self.handle(f, now_s);
        }
        if accepted {
            self.link.admit(from);
        }
        lock(&self.rx).view.rx_stats = parser.stats;
        self.updates.send_modify(|c| *c += 1);
        if let Some(a) = &self.arrivals {
            *lock(&a.count) += 1;
            // The Linux receive thread wakes the lockstep step once per batch instead.
            #[cfg(not(target_os = "linux"))]
            a.cv.notify_all();
        }
    }
}

/// Waits until `pick` finds what it looks for in vehicle `i`'s receive state (checked now and
/// after every datagram of the vehicle), or `deadline` passes (`Ok(None)`): the one wait under
/// [`Fleet::wait_for`], the COMMAND_ACK and the PARAM_VALUE waits.
async fn wait_rx<T>(
    slot: &Slot,
    rx: &mut watch::Receiver<u64>,
    i: usize,
    deadline: tokio::time::Instant,
    pick: impl Fn(&RxState) -> Option<T>,
) -> Result<Option<T>, FleetError> {
    loop {
        let found = pick(&lock(&slot.rx));
        if found.is_some() {
            return Ok(found);
        }
        match tokio::time::timeout_at(deadline, rx.changed()).await {
            Ok(Ok(())) => {}
            Ok(Err(_)) => return Err(FleetError::Closed { vehicle: i }),
            Err(_) => return Ok(None),
        }
    }
}

fn new_parser(config: &FleetConfig) -> FrameParser {
    let mut parser = FrameParser::new();
    parser.set_verifier(
        config
            .signing
            .as_ref()
            .map(|sg| Verifier::new(sg.key.clone(), sg.accept_unsigned)),
    );
    parser
}

/// Per-vehicle receive task (tokio; the fallback where there is no [`proto::link::PollSet`]).
#[cfg_attr(target_os = "linux", allow(dead_code))]
async fn rx_task(slot: Arc<Slot>, start: Instant, mut parser: FrameParser) {
    let mut buf = vec![0u8; proto::link::MAX_DATAGRAM];
    let mut frames = Vec::new();
    // Started only for vehicles on their own socket.
    let Some(link) = slot.link.own() else { return };
    loop {
        let (n, from) = match link.recv(&mut buf).await {
            Ok(r) => r,
            // ICMP "port unreachable" from an earlier send shows up here on Linux: not fatal.
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => continue,
            Err(e) => {
                tracing::warn!(vehicle = slot.index + 1, "receive failed: {e}");
                break;
            }
        };
        slot.ingest(&mut parser, from, &buf[..n], start, &mut frames);
    }
    // Dropping the watch sender's last update wakes waiters with an error.
    slot.updates.send_modify(|c| *c += 1);
}

/// Pause of the receive thread after each batch: datagrams that arrive meanwhile wait in their
/// sockets (waking nobody) and are read by the next `epoll_wait` together, so the whole fleet
/// costs at most ~1,000 wake-ups per second instead of one per datagram (50,000/s at 1,000
/// vehicles). It adds at most this much to the telemetry latency.
#[cfg(target_os = "linux")]
const RX_BATCH: Duration = Duration::from_millis(1);
/// Most datagrams read from one socket per readiness report (until WouldBlock; the
/// level-triggered poll reports the socket again if more are queued). Draining costs one
/// empty `recv_from` per ready socket, but reading one datagram per report would let a burst
/// or a flood overrun the socket buffer and drop the datagrams that matter.
#[cfg(target_os = "linux")]
const RX_PER_READY: usize = 256;

/// The receive thread of the whole fleet (Linux): every vehicle socket in one epoll set.
#[cfg(target_os = "linux")]
struct RxThread {
    stop: Arc<std::sync::atomic::AtomicBool>,
    /// Sending anything here ends the thread's current wait at once (shutdown).
    wake: std::net::UdpSocket,
    handle: Option<std::thread::JoinHandle<()>>,
}

#[cfg(target_os = "linux")]
impl RxThread {
    const WAKE_TOKEN: u64 = u64::MAX;

    fn start(
        slots: &[Arc<Slot>],
        start: Instant,
        parsers: Vec<FrameParser>,
        batch: Duration,
    ) -> std::io::Result<RxThread> {
        let mut poll = proto::link::PollSet::new()?;
        for (i, s) in slots.iter().enumerate() {
            if let Some(l) = s.link.own() {
                poll.add(l.raw_fd(), i as u64)?;
            }
        }
        let wake_rx = std::net::UdpSocket::bind(("127.0.0.1", 0))?;
        wake_rx.set_nonblocking(true)?;
        let wake = std::net::UdpSocket::bind(("127.0.0.1", 0))?;
        wake.connect(wake_rx.local_addr()?)?;
        {
            use std::os::fd::AsRawFd;
            poll.add(wake_rx.as_raw_fd(), RxThread::WAKE_TOKEN)?;
        }
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (slots, stop2) = (slots.to_vec(), stop.clone());
        let handle = std::thread::Builder::new()
            .name("fleet-rx".into())
            .spawn(move || rx_loop(&slots, start, parsers, poll, &wake_rx, &stop2, batch))?;
        Ok(RxThread {
            stop,
            wake,
            handle: Some(handle),
        })
    }
}

#[cfg(target_os = "linux")]
impl Drop for RxThread {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        let _ = self.wake.send(&[0]);
        if let Some(h) = self.handle.take() {
            // Joined so the sockets are closed when the fleet is gone (a new fleet may rebind
            // the same ports at once).
            let _ = h.join();
        }
    }
}

#[cfg(target_os = "linux")]
fn rx_loop(
    slots: &[Arc<Slot>],
    start: Instant,
    mut parsers: Vec<FrameParser>,
    mut poll: proto::link::PollSet,
    wake: &std::net::UdpSocket,
    stop: &std::sync::atomic::AtomicBool,
    batch: Duration,
) {
    let mut buf = proto::net::RecvBatch::new(8, proto::link::MAX_DATAGRAM);
    let mut wake_buf = [0u8; 16];
    let mut frames = Vec::new();
    let mut ready = Vec::new();
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        ready.clear();
        match poll.wait(&mut ready, 1000) {
            // A full batch means more sockets are ready: collect them too (bounded).
            Ok(proto::link::PollSet::BATCH) => {
                for _ in 0..16 {
                    if !matches!(poll.wait(&mut ready, 0), Ok(proto::link::PollSet::BATCH)) {
                        break;
                    }
                }
            }
            Ok(_) => {}
            Err(e) => {
                tracing::warn!("fleet receive poll failed: {e}");
                break;
            }
        }
        for &token in &ready {
            if token == RxThread::WAKE_TOKEN {
                let _ = wake.recv(&mut wake_buf);
                continue;
            }
            let (Some(slot), Some(parser)) =
                (slots.get(token as usize), parsers.get_mut(token as usize))
            else {
                continue;
            };
            let Some(link) = slot.link.own() else {
                continue;
            };
            // One recvmmsg per batch: a socket holding one datagram costs one syscall, not a
            // read plus an empty read.
            let mut read = 0;
            while read < RX_PER_READY {
                match link.try_recv_batch(&mut buf) {
                    Ok(0) => break,
                    Ok(k) => {
                        read += k;
                        for (d, from) in buf.iter() {
                            slot.ingest(parser, from, d, start, &mut frames);
                        }
                        if k < buf.capacity() {
                            break; // the socket is empty
                        }
                    }
                    // ICMP "port unreachable" from an earlier send shows up here on Linux: not fatal.
                    Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => read += 1,
                    Err(e) => {
                        tracing::warn!(vehicle = slot.index + 1, "receive failed: {e}");
                        let _ = poll.remove(link.raw_fd());
                        break;
                    }
                }
            }
        }
        if let Some(a) = slots.first().and_then(|s| s.arrivals.as_ref()) {
            a.cv.notify_all();
        }
        // Lockstep (batch 0): every round trip waits for this thread, so no pause.
        if !batch.is_zero() {
            std::thread::sleep(batch);
        }
    }
}

async fn heartbeat_task(
    slots: Vec<Arc<Slot>>,
    kind: ControllerKind,
    period: Duration,
    hub: Option<Arc<FleetHub>>,
) {
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        for s in &slots {
            // Before a Listen endpoint has heard its vehicle there is nobody to tell.
            let _ = s.send_frames_with(&[Outbound::ControllerHeartbeat(kind)], false);
        }
        if let Some(h) = &hub {
            h.flush();
        }
    }
}

async fn stream_task(
    slots: Vec<Arc<Slot>>,
    rate_hz: f64,
    start: Instant,
    hub: Option<Arc<FleetHub>>,
) {
    let period = Duration::from_secs_f64(1.0 / rate_hz.clamp(0.1, 1000.0));
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        let t_ms = (start.elapsed().as_millis() % u128::from(u32::MAX)) as u32;
        for s in &slots {
            let u = *lock(&s.stream);
            if let Some(u) = u {
                let _ = s.send_pose(u, t_ms);
            }
        }
        if let Some(h) = &hub {
            h.flush();
        }
    }
}

/// Pause of the fleet link's receive thread between two reads of its socket (at most ~1,000
/// wake-ups per second; setpoints queued meanwhile leave at the end of each round).
const FLEET_RX_PAUSE: Duration = Duration::from_millis(1);
/// Most fleet datagrams read per round.
const FLEET_RX_PER_ROUND: usize = 4096;

/// The fleet link's receive thread: reads the one fleet socket, hands each record to its
/// vehicle (by instance index) as if it had arrived on that vehicle's own socket, and sends
/// the setpoints queued since the last round.
struct FleetRxThread {
    stop: Arc<std::sync::atomic::AtomicBool>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl FleetRxThread {
    fn start(
        hub: Arc<FleetHub>,
        slots: &[Arc<Slot>],
        first_index: u32,
        start: Instant,
        mut parsers: Vec<FrameParser>,
    ) -> std::io::Result<FleetRxThread> {
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (slots, stop2) = (slots.to_vec(), stop.clone());
        let handle = std::thread::Builder::new()
            .name("fleet-link-rx".into())
            .spawn(move || {
                let mut batch = proto::net::RecvBatch::new(32, 65536);
                let mut frames = Vec::new();
                while !stop2.load(std::sync::atomic::Ordering::Relaxed) {
                    let mut stats = proto::fleet_link::EnvelopeStats::default();
                    let (mut read, mut unknown) = (0, 0);
                    while read < FLEET_RX_PER_ROUND {
                        let k = match batch.recv(&hub.sock) {
                            Ok(0) => break,
                            Ok(k) => k,
                            // ICMP "port unreachable" from an earlier send: not fatal.
                            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {
                                read += 1;
                                continue;
                            }
                            Err(e) => {
                                tracing::warn!("fleet link receive failed: {e}");
                                break;
                            }
                        };
                        read += k;
                        for (d, from) in batch.iter() {
                            proto::fleet_link::parse(d, &mut stats, |index, payload| {
                                let k = index.wrapping_sub(first_index) as usize;
                                match (slots.get(k), parsers.get_mut(k)) {
                                    (Some(slot), Some(parser)) => {
                                        slot.ingest(parser, from, payload, start, &mut frames)
                                    }
                                    _ => unknown += 1,
                                }
                            });
                        }
                        if k < batch.capacity() {
                            break;
                        }
                    }
                    stats.unknown_index += unknown;
                    if stats != proto::fleet_link::EnvelopeStats::default() {
                        lock(&hub.stats).rx.add(&stats);
                    }
                    hub.flush();
                    std::thread::sleep(FLEET_RX_PAUSE);
                }
            })?;
        Ok(FleetRxThread {
            stop,
            handle: Some(handle),
        })
    }
}

impl Drop for FleetRxThread {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            // Joined so the socket is closed when the fleet is gone.
            let _ = h.join();
        }
    }
}

/// The fleet link. Dropping it stops its tasks and flushes the tlogs.
pub struct Fleet {
    slots: Vec<Arc<Slot>>,
    start: Instant,
    config: FleetConfig,
    tasks: Vec<JoinHandle<()>>,
    /// The receive thread (Linux; elsewhere one receive task per vehicle is in `tasks`).
    #[cfg(target_os = "linux")]
    _rx: Option<RxThread>,
    /// The fleet link's socket and receive thread, when on.
    hub: Option<Arc<FleetHub>>,
    _fleet_rx: Option<FleetRxThread>,
    lockstep: Option<LockstepClock>,
}

impl fmt::Debug for Fleet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Fleet")
            .field("vehicles", &self.slots.len())
            .finish()
    }
}

impl Drop for Fleet {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
        for s in &self.slots {
            if let Some(t) = &s.tlog {
                let _ = lock(t).flush();
            }
        }
    }
}

impl Fleet {
    /// Bind one socket per vehicle and start receiving, heart-beating and streaming. Must run
    /// inside a tokio runtime (it spawns tasks there).
    ///
    /// # Errors
    /// [`FleetError::Bind`] (e.g. the port is taken) or [`FleetError::Tlog`].
    pub async fn connect(config: FleetConfig) -> Result<Fleet, FleetError> {
        let start = Instant::now();
        let lockstep = config.lockstep_period_ms.map(|period_ms| LockstepClock {
            period_ms: period_ms.max(1),
            now_ms: Mutex::new(0),
            arrivals: Arc::default(),
        });
        let hub = match &config.fleet_link {
            Some(fl) => Some(Arc::new(Fleet::bind_hub(fl, lockstep.is_some())?)),
            None => None,
        };
        let mut slots = Vec::with_capacity(config.vehicles.len());
        for (index, v) in config.vehicles.iter().enumerate() {
            let link = match (&hub, &config.fleet_link) {
                (Some(hub), Some(fl)) => SlotLink::Fleet {
                    hub: hub.clone(),
                    index: fl.first_index.wrapping_add(index as u32),
                    remote: fl.remote,
                    heard: Mutex::new(None),
                },
                _ => {
                    let (bind, remote) = (v.endpoint.bind_addr(), v.endpoint.remote());
                    let mut link =
                        UdpLink::bind(bind, remote)
                            .await
                            .map_err(|source| FleetError::Bind {
                                vehicle: index,
                                addr: bind,
                                source,
                            })?;
                    link.set_admit_on_recv(false);
                    SlotLink::Own(link)
                }
            };
            let tlog = match &config.tlog_dir {
                Some(dir) => {
                    let path = dir.join(format!("vehicle-{}.tlog", index + 1));
                    let w = TlogWriter::create(&path).map_err(|source| FleetError::Tlog {
                        vehicle: index,
                        path,
                        source,
                    })?;
                    Some(Mutex::new(w))
                }
                None => None,
            };
            slots.push(Arc::new(Slot {
                index,
                link,
                expected_sysid: v.sysid,
                rx: Mutex::new(RxState {
                    fold: TelemetryFold::new(config.plausibility, STATUSTEXT_KEEP),
                    ..RxState::new(index, v.sysid)
                }),
                tx: Mutex::new(TxState {
                    encoder: {
                        let mut e = Encoder::new(config.own_sysid, config.own_compid);
                        if let Some(sg) = &config.signing {
                            e.set_signer(Some(Signer::new(
                                sg.key.clone(),
                                sg.link_id,
                                proto::signing_timestamp(unix_usec()),
                            )));
                        }
                        e
                    },
                    buf: Vec::with_capacity(512),
                    cuts: Vec::with_capacity(4),
                }),
                tlog,
                updates: watch::channel(0).0,
                stream: Mutex::new(None),
                arrivals: lockstep.as_ref().map(|l| l.arrivals.clone()),
            }));
        }
        let parsers: Vec<FrameParser> = slots.iter().map(|_| new_parser(&config)).collect();
        let (parsers, fleet_rx) = match (&hub, &config.fleet_link) {
            (Some(h), Some(fl)) => {
                let t = FleetRxThread::start(h.clone(), &slots, fl.first_index, start, parsers)
                    .map_err(|source| FleetError::Bind {
                        vehicle: 0,
                        addr: fl.bind,
                        source,
                    })?;
                (Vec::new(), Some(t))
            }
            _ => (parsers, None),
        };
        #[cfg(target_os = "linux")]
        let (mut tasks, rx) = if fleet_rx.is_some() {
            (Vec::new(), None)
        } else {
            let batch = if lockstep.is_some() {
                Duration::ZERO
            } else {
                RX_BATCH
            };
            let rx = RxThread::start(&slots, start, parsers, batch).map_err(|source| {
                FleetError::Bind {
                    vehicle: 0,
                    addr: SocketAddr::from(([127, 0, 0, 1], 0)),
                    source,
                }
            })?;
            (Vec::new(), Some(rx))
        };
        #[cfg(not(target_os = "linux"))]
        let mut tasks: Vec<JoinHandle<()>> = slots
            .iter()
            .filter(|s| s.link.own().is_some())
            .zip(parsers)
            .map(|(s, p)| tokio::spawn(rx_task(s.clone(), start, p)))
            .collect();
        tasks.push(tokio::spawn(heartbeat_task(
            slots.clone(),
            config.kind,
            config.heartbeat_period,
            hub.clone(),
        )));
        // Lockstep: the streamed setpoint goes out with each clock grant instead (a resend at a
        // wall instant would land at whatever sim instant the clock is held at).
        if lockstep.is_none() {
            tasks.push(tokio::spawn(stream_task(
                slots.clone(),
                config.stream_rate_hz,
                start,
                hub.clone(),
            )));
        }
        Ok(Fleet {
            slots,
            start,
            config,
            tasks,
            #[cfg(target_os = "linux")]
            _rx: rx,
            hub,
            _fleet_rx: fleet_rx,
            lockstep,
        })
    }

    /// The fleet link's socket (checked settings: datagram size, no lockstep).
    fn bind_hub(fl: &FleetLinkSpec, lockstep: bool) -> Result<FleetHub, FleetError> {
        let invalid = |msg: String| FleetError::Bind {
            vehicle: 0,
            addr: fl.bind,
            source: std::io::Error::new(std::io::ErrorKind::InvalidInput, msg),
        };
        if lockstep {
            return Err(invalid(
                "the fleet link does not run lockstep (use per-vehicle links)".into(),
            ));
        }
        proto::fleet_link::Packer::new(fl.max_datagram).map_err(|e| invalid(e.to_string()))?;
        let bind_err = |source| FleetError::Bind {
            vehicle: 0,
            addr: fl.bind,
            source,
        };
        let sock = std::net::UdpSocket::bind(fl.bind).map_err(bind_err)?;
        sock.set_nonblocking(true).map_err(bind_err)?;
        // The whole fleet's telemetry arrives here between two rounds of the receive thread.
        let _ = proto::net::set_buffer_sizes(&sock, Some(8 << 20), Some(4 << 20));
        Ok(FleetHub {
            sock,
            max: fl.max_datagram,
            packers: Mutex::new(Vec::new()),
            stats: Mutex::new(FleetLinkStats::default()),
        })
    }

    /// Sends the setpoints queued on the fleet link now (they would leave within ~1 ms
    /// anyway); a control loop calls it after its tick's setpoints so they share datagrams and
    /// leave together. Nothing to do on per-vehicle links.
    pub fn flush(&self) {
        if let Some(h) = &self.hub {
            h.flush();
        }
    }

    /// The fleet link's counters (None on per-vehicle links).
    pub fn fleet_link_stats(&self) -> Option<FleetLinkStats> {
        self.hub.as_ref().map(|h| *lock(&h.stats))
    }

    /// Number of vehicles.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// The fleet has no vehicles.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Seconds since [`Fleet::connect`] (the time base of [`VehicleView`]).
    pub fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn slot(&self, i: usize) -> Result<&Arc<Slot>, FleetError> {
        self.slots.get(i).ok_or(FleetError::NoSuchVehicle(i))
    }

    /// The local address of vehicle i's socket (useful after binding port 0).
    ///
    /// # Errors
    /// [`FleetError::NoSuchVehicle`].
    pub fn local_addr(&self, i: usize) -> Result<SocketAddr, FleetError> {
        let s = self.slot(i)?;
        s.link
            .local_addr()
            .map_err(|_| FleetError::Closed { vehicle: i })
    }

    /// Snapshot of vehicle i (panics on a bad index; see [`Fleet::try_view`]).
    pub fn view(&self, i: usize) -> VehicleView {
        lock(&self.slots[i].rx).view.clone()
    }

    /// Snapshot of vehicle i.
    pub fn try_view(&self, i: usize) -> Option<VehicleView> {
        self.slots.get(i).map(|s| lock(&s.rx).view.clone())
    }

    /// A snapshot of every vehicle's view.
    pub fn views(&self) -> Vec<VehicleView> {
        self.slots
            .iter()
            .map(|s| lock(&s.rx).view.clone())
            .collect()
    }

    /// Wait until `pred` holds for vehicle i (checked at every received datagram).
    ///
    /// # Errors
    /// [`FleetError::Timeout`] naming `what`, [`FleetError::NoSuchVehicle`].
    pub async fn wait_for(
        &self,
        i: usize,
        what: &str,
        timeout: Duration,
        pred: impl Fn(&VehicleView) -> bool,
    ) -> Result<VehicleView, FleetError> {
        if self.lockstep.is_some() {
            return self.lockstep_wait_for(i, what, timeout, pred).await;
        }
        let slot = self.slot(i)?;
        let mut rx = slot.updates.subscribe();
        let deadline = tokio::time::Instant::now() + timeout;
        let pick = |st: &RxState| pred(&st.view).then(|| st.view.clone());
        wait_rx(slot, &mut rx, i, deadline, pick)
            .await?
            .ok_or_else(|| FleetError::Timeout {
                vehicle: i,
                what: what.to_string(),
            })
    }

    /// [`Fleet::wait_for`] in lockstep: the clock is advanced one period at a time until `pred`
    /// holds, so the instant it first holds (and what the caller does next) is the same in every
    /// run. `timeout` counts sim time; before every vehicle was heard (nowhere to send the grant
    /// yet) it counts wall time.
    async fn lockstep_wait_for(
        &self,
        i: usize,
        what: &str,
        timeout: Duration,
        pred: impl Fn(&VehicleView) -> bool,
    ) -> Result<VehicleView, FleetError> {
        let slot = self.slot(i)?;
        let t0 = self.lockstep_now_ms();
        let wall_deadline = Instant::now() + timeout;
        loop {
            {
                let st = lock(&slot.rx);
                if pred(&st.view) {
                    return Ok(st.view.clone());
                }
            }
            match self.lockstep_step() {
                Ok(now) if u128::from(now.wrapping_sub(t0)) > timeout.as_millis() => {
                    return Err(FleetError::Timeout {
                        vehicle: i,
                        what: what.to_string(),
                    });
                }
                Ok(_) => {}
                Err(FleetError::NotConnected { vehicle }) => {
                    if Instant::now() > wall_deadline {
                        return Err(FleetError::Timeout {
                            vehicle,
                            what: format!("{what} (vehicle never heard)"),
                        });
                    }
                    tokio::time::sleep(Duration::from_millis(5)).await;
                }
                Err(e) => return Err(e),
            }
        }
    }

    /// Lockstep: the instant (ms of vehicle time) every vehicle has reached and answered; 0
    /// before the first step, and the wall time since connect without lockstep.
    pub fn lockstep_now_ms(&self) -> u32 {
        self.time_boot_ms()
    }

    /// Lockstep: the clock period (ms), None without lockstep.
    pub fn lockstep_period_ms(&self) -> Option<u32> {
        self.lockstep.as_ref().map(|l| l.period_ms)
    }

    /// One lockstep period (docs/lockstep.md): every vehicle gets, in one datagram, its streamed
    /// pose setpoint stamped with the current instant T (if it is streaming one) and the clock
    /// grant SYSTEM_TIME(T + period); then this waits (on datagram arrivals, no polling) until
    /// each vehicle's LOCAL_POSITION_NED and ATTITUDE are stamped T + period or later, resending
    /// to the silent ones every 30 ms wall. Returns the new instant. Without lockstep it does
    /// nothing and returns [`Fleet::lockstep_now_ms`].
    ///
    /// # Errors
    /// [`FleetError::NotConnected`] while a vehicle was never heard (the clock stays; those heard
    /// may already have run the period, which a repeat grants again without effect),
    /// [`FleetError::Timeout`] naming the first vehicle that did not answer within 5 s wall.
    pub fn lockstep_step(&self) -> Result<u32, FleetError> {
        let Some(clock) = &self.lockstep else {
            return Ok(self.time_boot_ms());
        };
        let now_ms = *lock(&clock.now_ms);
        let t = now_ms.wrapping_add(clock.period_ms);
        let grant = |s: &Slot| {
            let mut msgs = Vec::with_capacity(3);
            if let Some(sp) = *lock(&s.stream) {
                msgs.extend(pose_frames(sp, s.target(), now_ms));
            }
            msgs.push(Outbound::SystemTime {
                time_unix_usec: 0,
                time_boot_ms: t,
            });
            s.send_frames(&msgs)
        };
        // Reached: both stamps at t or later (wrapping compare: the clock may pass 2^32 ms).
        let reached = |s: &Slot| {
            let v = &lock(&s.rx).view;
            let at = |ms: u32| ms.wrapping_sub(t) < u32::MAX / 2;
            (at(v.time_boot_ms) && at(v.attitude_time_boot_ms))
                .then(|| v.time_boot_ms.min(v.attitude_time_boot_ms))
        };
        let mut not_connected = None;
        for s in &self.slots {
            match grant(s) {
                Ok(()) => {}
                Err(FleetError::NotConnected { vehicle }) => {
                    not_connected = not_connected.or(Some(vehicle))
                }
                Err(e) => return Err(e),
            }
        }
        if let Some(vehicle) = not_connected {
            return Err(FleetError::NotConnected { vehicle });
        }
        let started = Instant::now();
        let mut resend = started + LOCKSTEP_RESEND;
        let mut seen = *lock(&clock.arrivals.count);
        let new_ms = loop {
            let mut missing = None;
            let mut reached_min = u32::MAX;
            for s in &self.slots {
                match reached(s) {
                    Some(ms) => reached_min = reached_min.min(ms),
                    None => {
                        missing = Some(s);
                        break;
                    }
                }
            }
            let Some(m) = missing else { break reached_min };
            let now = Instant::now();
            if now >= started + LOCKSTEP_GIVE_UP {
                return Err(FleetError::Timeout {
                    vehicle: m.index,
                    what: format!("its answer to the lockstep clock grant t = {t} ms"),
                });
            }
            if now >= resend {
                for s in self.slots.iter().filter(|s| reached(s).is_none()) {
                    let _ = grant(s);
                }
                resend = now + LOCKSTEP_RESEND;
            }
            let mut count = lock(&clock.arrivals.count);
            if *count == seen {
                count = clock
                    .arrivals
                    .cv
                    .wait_timeout(count, resend.saturating_duration_since(now))
                    .map_or_else(|e| e.into_inner().0, |r| r.0);
            }
            seen = *count;
        };
        // Vehicles already past t (a controller restarted against a running fleet) move the
        // clock to the instant they all reached.
        let new_ms = if new_ms.wrapping_sub(t) < u32::MAX / 2 {
            new_ms
        } else {
            t
        };
        *lock(&clock.now_ms) = new_ms;
        Ok(new_ms)
    }

    /// Wait until every vehicle has sent a heartbeat and a local position.
    ///
    /// # Errors
    /// [`FleetError::Timeout`] for the first vehicle still silent.
    pub async fn wait_connected(&self, timeout: Duration) -> Result<(), FleetError> {
        let deadline = tokio::time::Instant::now() + timeout;
        for i in 0..self.len() {
            let left = deadline.saturating_duration_since(tokio::time::Instant::now());
            self.wait_for(i, "heartbeat and local position", left, |v| {
                v.connected && v.position_valid
            })
            .await?;
        }
        Ok(())
    }

    /// Send any message to vehicle i (and its tlog).
    ///
    /// # Errors
    /// [`FleetError::NotConnected`] before a Listen endpoint heard its vehicle.
    pub fn send(&self, i: usize, msg: &Outbound) -> Result<(), FleetError> {
        self.slot(i)?.send(msg)
    }

    /// Restart every vehicle's [`VehicleView::position_gap_max_s`] from now (e.g. at the start
    /// of a measurement window).
    pub fn reset_position_gaps(&self) {
        let now_s = self.now_s();
        for s in &self.slots {
            let v = &mut lock(&s.rx).view;
            v.position_gap_max_s = 0.0;
            // The first arrival after the reset counts from the reset.
            if v.position_rx.is_some() {
                v.position_rx = Some(now_s);
            }
        }
    }

    /// Send several messages to vehicle i in one datagram (receivers parse every frame of a
    /// datagram). E.g. two SET_MESSAGE_INTERVAL that must take effect in the same vehicle step,
    /// so their streams share phase (and datagrams).
    ///
    /// # Errors
    /// As [`Fleet::send`].
    pub fn send_batch(&self, i: usize, msgs: &[Outbound]) -> Result<(), FleetError> {
        self.slot(i)?.send_frames(msgs)
    }

    /// The target (sysid, component 1) of vehicle i's messages: its configured or adopted sysid.
    ///
    /// # Errors
    /// [`FleetError::NoSuchVehicle`].
    pub fn target(&self, i: usize) -> Result<Target, FleetError> {
        Ok(self.slot(i)?.target())
    }

    fn time_boot_ms(&self) -> u32 {
        match &self.lockstep {
            Some(l) => *lock(&l.now_ms),
            None => (self.start.elapsed().as_millis() % u128::from(u32::MAX)) as u32,
        }
    }

    /// Stream one SET_POSITION_TARGET_LOCAL_NED (LOCAL_NED).
    ///
    /// # Errors
    /// As [`Fleet::send`].
    pub fn send_position_target(&self, i: usize, sp: &PositionTarget) -> Result<(), FleetError> {
        let s = self.slot(i)?;
        s.send(&Outbound::SetPositionTargetLocalNed {
            time_boot_ms: self.time_boot_ms(),
            target: s.target(),
            frame: SetpointFrame::LocalNed,
            setpoint: *sp,
        })
    }

    /// Stream one SET_ATTITUDE_TARGET.
    ///
    /// # Errors
    /// As [`Fleet::send`].
    pub fn send_attitude_target(&self, i: usize, sp: &AttitudeTarget) -> Result<(), FleetError> {
        let s = self.slot(i)?;
        s.send(&Outbound::SetAttitudeTarget {
            time_boot_ms: self.time_boot_ms(),
            target: s.target(),
            setpoint: *sp,
        })
    }

    /// The controller output u_i = [x_d, y_d, z_d, phi_d, theta_d, psi_d] (NED m, rad) as the two
    /// setpoints of DESIGN §2: position + yaw, and the attitude quaternion (no thrust, no rates).
    ///
    /// # Errors
    /// As [`Fleet::send`].
    pub fn send_pose_setpoint(&self, i: usize, u: impl Into<Setpoint>) -> Result<(), FleetError> {
        self.slot(i)?.send_pose(u.into(), self.time_boot_ms())
    }

    /// Keep sending pose setpoint `u` (as [`Fleet::send_pose_setpoint`]) at `stream_rate_hz` in
    /// the background until replaced or stopped with `None`, so OFFBOARD survives pauses of the
    /// caller (e.g. while other vehicles are being armed). Sends once at once when connected.
    ///
    /// # Errors
    /// [`FleetError::NoSuchVehicle`].
    pub fn stream_pose(&self, i: usize, u: Option<Setpoint>) -> Result<(), FleetError> {
        let s = self.slot(i)?;
        *lock(&s.stream) = u;
        if self.lockstep.is_some() {
            return Ok(()); // sent with the next clock grant
        }
        if let Some(u) = u {
            match s.send_pose(u, self.time_boot_ms()) {
                Ok(()) | Err(FleetError::NotConnected { .. }) => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// COMMAND_LONG resent every `command_timeout` until a COMMAND_ACK for it arrives
    /// (IN_PROGRESS extends the wait). `before_each` (e.g. a setpoint) is sent ahead of every try.
    ///
    /// # Errors
    /// [`FleetError::CommandRejected`] for a final result other than ACCEPTED,
    /// [`FleetError::NoAck`] after `command_tries` sends.
    pub async fn command_long_with(
        &self,
        i: usize,
        command: u16,
        params: [f32; 7],
        before_each: Option<&Outbound>,
    ) -> Result<CommandAck, FleetError> {
        let slot = self.slot(i)?;
        let mut rx = slot.updates.subscribe();
        let start_serial = lock(&slot.rx).serial;
        let own = self.config.own_sysid;
        for attempt in 0..self.config.command_tries {
            if let Some(m) = before_each {
                let _ = slot.send(m);
            }
            let msg = Outbound::CommandLong {
                target: slot.target(),
                command,
                confirmation: attempt.min(255) as u8,
                params,
            };
            if attempt == 0 {
                tracing::debug!("offboard: vehicle {}: COMMAND_LONG {command}", i + 1);
            } else {
                tracing::debug!(
                    "offboard: vehicle {}: no COMMAND_ACK for {command} in {:?}, resending ({}/{})",
                    i + 1,
                    self.config.command_timeout,
                    attempt + 1,
                    self.config.command_tries
                );
            }
            match slot.send(&msg) {
                Ok(()) | Err(FleetError::NotConnected { .. }) => {}
                Err(e) => return Err(e),
            }
            let mut deadline = tokio::time::Instant::now() + self.config.command_timeout;
            // ACKs newer than the send (or than the last IN_PROGRESS one) for this command to us.
            let mut after = start_serial;
            loop {
                let pick = |st: &RxState| {
                    st.acks
                        .iter()
                        .rev()
                        .find(|(s, a)| {
                            *s > after
                                && a.command == command
                                && (a.target_system == own || a.target_system == 0)
                        })
                        .copied()
                };
                let Some((serial, a)) = wait_rx(slot, &mut rx, i, deadline, pick).await? else {
                    break;
                };
                match CommandResult::from_u8(a.result) {
                    Some(CommandResult::Accepted) => {
                        tracing::debug!(
                            "offboard: vehicle {}: COMMAND_ACK {command} accepted",
                            i + 1
                        );
                        return Ok(a);
                    }
                    Some(CommandResult::InProgress) => {
                        after = serial;
                        deadline = tokio::time::Instant::now() + self.config.command_timeout;
                    }
                    _ => {
                        tracing::debug!(
                            "offboard: vehicle {}: COMMAND_ACK {command} result {}",
                            i + 1,
                            a.result
                        );
                        return Err(FleetError::CommandRejected {
                            vehicle: i,
                            command,
                            result: a.result,
                        });
                    }
                }
            }
        }
        Err(FleetError::NoAck {
            vehicle: i,
            command,
            tries: self.config.command_tries,
        })
    }

    /// [`Fleet::command_long_with`] without a preceding message.
    ///
    /// # Errors
    /// As [`Fleet::command_long_with`].
    pub async fn command_long(
        &self,
        i: usize,
        command: u16,
        params: [f32; 7],
    ) -> Result<CommandAck, FleetError> {
        self.command_long_with(i, command, params, None).await
    }

    /// [`Fleet::command_long_with`] of a typed command (proto encodes its MAV_CMD number and
    /// params). [`Command::Unsupported`] names no command: it is not sent and reads as the
    /// vehicle's MAV_RESULT_UNSUPPORTED for command 0.
    async fn command(
        &self,
        i: usize,
        command: &Command,
        before_each: Option<&Outbound>,
    ) -> Result<CommandAck, FleetError> {
        let Some((id, params)) = command.params() else {
            return Err(FleetError::CommandRejected {
                vehicle: i,
                command: 0,
                result: CommandResult::Unsupported as u8,
            });
        };
        self.command_long_with(i, id, params, before_each).await
    }

    /// Arm or disarm (COMPONENT_ARM_DISARM, not forced).
    ///
    /// # Errors
    /// As [`Fleet::command_long`].
    pub async fn arm(&self, i: usize, arm: bool) -> Result<(), FleetError> {
        let c = Command::ArmDisarm { arm, force: false };
        self.command(i, &c, None).await.map(|_| ())
    }

    /// Change mode (DO_SET_MODE, p2 main / p3 sub) and wait until the heartbeat shows it.
    ///
    /// # Errors
    /// As [`Fleet::command_long`], or [`FleetError::Timeout`] if the heartbeat never shows it.
    pub async fn set_mode(&self, i: usize, mode: FlightMode) -> Result<(), FleetError> {
        self.set_mode_with(i, mode, None).await
    }

    async fn set_mode_with(
        &self,
        i: usize,
        mode: FlightMode,
        before_each: Option<&Outbound>,
    ) -> Result<(), FleetError> {
        self.command(i, &Command::set_mode(mode), before_each)
            .await?;
        // Heartbeats come at 1 Hz: allow three of them.
        self.wait_for(
            i,
            &format!("mode {}", mode.name()),
            Duration::from_secs(3),
            |v| v.mode == Some(mode),
        )
        .await
        .map(|_| ())
    }

    /// Enter OFFBOARD: `setpoint` goes out right before each DO_SET_MODE so the vehicle has a
    /// fresh setpoint (PX4 refuses OFFBOARD without one). Keep streaming afterwards.
    ///
    /// # Errors
    /// As [`Fleet::set_mode`].
    pub async fn enter_offboard(
        &self,
        i: usize,
        setpoint: &PositionTarget,
    ) -> Result<(), FleetError> {
        let slot = self.slot(i)?;
        let sp = Outbound::SetPositionTargetLocalNed {
            time_boot_ms: self.time_boot_ms(),
            target: slot.target(),
            frame: SetpointFrame::LocalNed,
            setpoint: *setpoint,
        };
        self.set_mode_with(i, FlightMode::Offboard, Some(&sp)).await
    }

    /// NAV_TAKEOFF; `alt_amsl_m = None` sends NaN (the vehicle's MIS_TAKEOFF_ALT above home).
    ///
    /// # Errors
    /// As [`Fleet::command_long`].
    pub async fn takeoff(&self, i: usize, alt_amsl_m: Option<f64>) -> Result<(), FleetError> {
        let c = Command::Takeoff { alt_amsl_m };
        self.command(i, &c, None).await.map(|_| ())
    }

    /// NAV_LAND.
    ///
    /// # Errors
    /// As [`Fleet::command_long`].
    pub async fn land(&self, i: usize) -> Result<(), FleetError> {
        self.command(i, &Command::Land, None).await.map(|_| ())
    }

    /// SET_MESSAGE_INTERVAL for one message id (`rate_hz <= 0` disables it).
    ///
    /// # Errors
    /// As [`Fleet::command_long`].
    pub async fn set_message_rate(
        &self,
        i: usize,
        message_id: u32,
        rate_hz: f64,
    ) -> Result<(), FleetError> {
        let c = Command::message_rate(message_id, rate_hz);
        self.command(i, &c, None).await.map(|_| ())
    }

    /// PARAM_SET resent until the PARAM_VALUE echo; returns the echoed (current) value, which
    /// differs from `value` when the vehicle refused it.
    ///
    /// # Errors
    /// [`FleetError::Timeout`] when no echo came after every try.
    pub async fn set_param(
        &self,
        i: usize,
        name: &str,
        value: ParamValue,
    ) -> Result<ParamValue, FleetError> {
        let slot = self.slot(i)?;
        let msg = Outbound::ParamSet {
            target: slot.target(),
            name: name.to_string(),
            value,
        };
        self.param_exchange(i, name, &msg).await
    }

    /// PARAM_REQUEST_READ by name.
    ///
    /// # Errors
    /// [`FleetError::Timeout`] when no PARAM_VALUE came after every try.
    pub async fn get_param(&self, i: usize, name: &str) -> Result<ParamValue, FleetError> {
        let slot = self.slot(i)?;
        let msg = Outbound::ParamRequestRead {
            target: slot.target(),
            name: Some(name.to_string()),
            index: -1,
        };
        self.param_exchange(i, name, &msg).await
    }

    async fn param_exchange(
        &self,
        i: usize,
        name: &str,
        msg: &Outbound,
    ) -> Result<ParamValue, FleetError> {
        let slot = self.slot(i)?;
        let mut rx = slot.updates.subscribe();
        let start_serial = lock(&slot.rx).serial;
        for _ in 0..self.config.command_tries {
            match slot.send(msg) {
                Ok(()) | Err(FleetError::NotConnected { .. }) => {}
                Err(e) => return Err(e),
            }
            let deadline = tokio::time::Instant::now() + self.config.command_timeout;
            let pick = |st: &RxState| {
                st.params
                    .iter()
                    .rev()
                    .find(|(s, n, _)| *s > start_serial && n == name)
                    .map(|p| p.2)
            };
            if let Some(v) = wait_rx(slot, &mut rx, i, deadline, pick).await? {
                return Ok(v);
            }
        }
        Err(FleetError::Timeout {
            vehicle: i,
            what: format!("PARAM_VALUE {name}"),
        })
    }

    /// Flush every vehicle's tlog.
    pub fn flush_tlogs(&self) {
        for s in &self.slots {
            if let Some(t) = &s.tlog {
                let _ = lock(t).flush();
            }
        }
    }
}

/// A passive view of every vehicle heard on one socket (e.g. the GCS port 14550 all vehicles
/// send to, told apart by sysid), as [`VehicleView`]s: what the runner and the agents read the
/// whole fleet through. `offboard monitor` is a different user of the same
/// [`Listener`](crate::runtime::listener::Listener): its rows tell vehicles apart by sysid
/// and sender address and feed the TUI. This one sends a 1 Hz GCS heartbeat to the peers it
/// heard and nothing else.
pub struct Monitor {
    listener: crate::runtime::listener::Listener,
    vehicles: Arc<Mutex<std::collections::BTreeMap<u8, RxState>>>,
}

impl fmt::Debug for Monitor {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Monitor")
            .field("vehicles", &lock(&self.vehicles).len())
            .finish()
    }
}

/// Most vehicles a monitor tracks (one per sysid, 1..=255).
const MONITOR_MAX: usize = 255;

impl Monitor {
    /// Listen on `endpoint` (usually `Endpoint::Listen(0.0.0.0:14550)`). The receive thread is
    /// its own; async so callers in a tokio runtime keep their shape.
    ///
    /// # Errors
    /// [`FleetError::Bind`] (reported as vehicle 1).
    pub async fn bind(endpoint: Endpoint) -> Result<Monitor, FleetError> {
        use crate::runtime::listener::{HeartbeatTo, Listener, ListenerConfig};
        let mut config = ListenerConfig::new(endpoint);
        config.heartbeat = HeartbeatTo::HeardPeers;
        let vehicles: Arc<Mutex<std::collections::BTreeMap<u8, RxState>>> = Arc::default();
        let listener = Listener::start(config, vehicles.clone(), |vs, _peer, f, now_s| {
            let h = f.header;
            if h.compid != 1 {
                return;
            }
            let Some(msg) = proto::translate_telemetry(f) else {
                return;
            };
            let known = vs.contains_key(&h.sysid);
            // A vehicle appears with its first autopilot heartbeat.
            let is_autopilot = matches!(&msg, TelemetryMsg::Heartbeat(hb) if hb.autopilot != proto::MAV_AUTOPILOT_INVALID);
            if !known && (!is_autopilot || vs.len() >= MONITOR_MAX) {
                return;
            }
            let index = vs.len();
            let _ = vs
                .entry(h.sysid)
                .or_insert_with(|| RxState::new(index, Some(h.sysid)))
                .apply(&h, msg, now_s);
        })
        .map_err(|source| FleetError::Bind {
            vehicle: 0,
            addr: endpoint.bind_addr(),
            source,
        })?;
        Ok(Monitor { listener, vehicles })
    }

    /// Bound address.
    ///
    /// # Errors
    /// None today (the address is read at bind); kept fallible for the API's callers.
    pub fn local_addr(&self) -> Result<SocketAddr, FleetError> {
        Ok(self.listener.local_addr())
    }

    /// Seconds since [`Monitor::bind`] (the time base of the views).
    pub fn now_s(&self) -> f64 {
        self.listener.now_s()
    }

    /// Every vehicle heard so far, by sysid.
    pub fn views(&self) -> Vec<VehicleView> {
        lock(&self.vehicles)
            .values()
            .map(|s| s.view.clone())
            .collect()
    }

    /// Receive counters of the socket (all vehicles together).
    pub fn rx_stats(&self) -> RxStats {
        self.listener.rx_stats()
    }
}
