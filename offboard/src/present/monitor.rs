//! `offboard monitor`: a live view of every vehicle heard on one UDP socket (by default the GCS
//! port 14550 every SITL vehicle sends to). [`MonitorModel`] is the pure part (frames in, rows
//! out, time as a parameter); [`render_plain`] and the ratatui view only read it; [`run_monitor`]
//! runs the terminal over a [`Listener`] (runtime/listener.rs, the socket and its thread).
//!
//! Vehicles are keyed by (sender address, sysid), not by sysid alone: a fleet of more than 254
//! vehicles repeats sysids, and each vehicle has its own UDP source port, so the pair stays
//! unique.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::io::IsTerminal as _;
use std::net::SocketAddr;
use std::process::ExitCode;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use proto::{
    ActuatorOutputs, FlightMode, Frame, FrameHeader, LandedState, StatusText, TelemetryMsg,
};

use crate::runtime::fleet::Endpoint;
use crate::runtime::listener::{HeartbeatTo, Listener, ListenerConfig};
use crate::telemetry::plausibility::{Plausibility, PlausibilityState};
use crate::telemetry::{TelemetryFold, VehicleView};

/// A vehicle is told apart by the address its datagrams come from and its sysid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct VehicleKey {
    /// Address the datagrams come from.
    pub peer: SocketAddr,
    /// MAVLink system id.
    pub sysid: u8,
}

/// Seconds without any frame after which a vehicle is shown as stale (QGC: 3.5 s "comm lost").
pub const STALE_S: f64 = 3.5;
/// STATUSTEXTs kept per vehicle for the detail view.
pub const TEXTS_KEEP: usize = 8;
/// Most vehicles tracked, so a flood of forged sysids/ports cannot grow memory without bound.
pub const MAX_VEHICLES: usize = 4096;
/// Length of the window over which message rate and loss are computed.
const RATE_WINDOW_S: f64 = 1.0;

/// Latest known state of one vehicle, as the monitor shows it: the same [`VehicleView`] and
/// [`TelemetryFold`] the fleet link keeps, plus what only the monitor measures (link, rate and
/// loss from sequence numbers).
#[derive(Debug)]
pub struct VehicleRow {
    /// Which vehicle.
    pub key: VehicleKey,
    /// When it was first heard (s since the monitor started).
    pub first_seen_s: f64,
    /// Arrival of the latest autopilot frame of any kind (staleness).
    pub last_rx_s: f64,
    /// The vehicle's state, folded by [`TelemetryFold::apply`].
    pub view: VehicleView,
    /// Frames from the autopilot component, all time.
    pub rx_total: u64,
    /// Frames missing from sequence-number gaps, all time.
    pub lost_total: u64,
    /// Messages per second and loss fraction over the last complete window.
    pub rate_hz: f64,
    /// Fraction of frames lost (sequence gaps) over the last rate window, 0..1.
    pub loss: f64,
    fold: TelemetryFold,
    last_seq: Option<u8>,
    win_start_s: f64,
    win_rx: u64,
    win_lost: u64,
}

impl VehicleRow {
    fn new(key: VehicleKey, now_s: f64) -> VehicleRow {
        VehicleRow {
            key,
            first_seen_s: now_s,
            last_rx_s: now_s,
            view: VehicleView::new(0, Some(key.sysid)),
            rx_total: 0,
            lost_total: 0,
            rate_hz: 0.0,
            loss: 0.0,
            fold: TelemetryFold::new(Plausibility::default(), TEXTS_KEEP),
            last_seq: None,
            win_start_s: now_s,
            win_rx: 0,
            win_lost: 0,
        }
    }

    /// An autopilot HEARTBEAT arrived.
    pub fn heartbeat_seen(&self) -> bool {
        self.view.connected
    }

    /// Flight mode of the last HEARTBEAT.
    pub fn mode(&self) -> Option<FlightMode> {
        self.view.mode
    }

    /// PX4 custom mode of the last HEARTBEAT.
    pub fn custom_mode(&self) -> u32 {
        self.view.custom_mode
    }

    /// Armed in the last HEARTBEAT.
    pub fn armed(&self) -> bool {
        self.view.armed
    }

    /// EXTENDED_SYS_STATE landed state.
    pub fn landed(&self) -> LandedState {
        self.view.landed_state
    }

    /// LOCAL_POSITION_NED position (m), once one arrived.
    pub fn p_n(&self) -> Option<[f64; 3]> {
        self.view.position_valid.then_some(self.view.p_n)
    }

    /// LOCAL_POSITION_NED velocity (m/s).
    pub fn v_n(&self) -> [f64; 3] {
        self.view.v_n
    }

    /// ATTITUDE roll, pitch, yaw (rad), once one arrived.
    pub fn euler(&self) -> Option<[f64; 3]> {
        self.view.attitude_valid.then_some(self.view.euler)
    }

    /// ACTUATOR_OUTPUT_STATUS: motor speeds (rad/s) and tilts (rad).
    pub fn actuators(&self) -> Option<&ActuatorOutputs> {
        self.view.actuators.as_ref()
    }

    /// The echoed POSITION_TARGET_LOCAL_NED position (NED m), if it carries one.
    pub fn target_p_n(&self) -> Option<[f64; 3]> {
        self.view.position_target.and_then(|t| t.position)
    }

    /// Battery remaining (%), once known.
    pub fn battery_pct(&self) -> Option<i8> {
        self.view.battery_remaining_pct
    }

    /// The newest STATUSTEXTs, oldest first (at most [`TEXTS_KEEP`]).
    pub fn texts(&self) -> &[StatusText] {
        &self.view.statustext
    }

    /// Telemetry dropped by the plausibility filter before it reached this row
    /// ([`crate::telemetry::plausibility`]: NaN/inf, beyond the fence, impossible jumps).
    pub fn plausibility(&self) -> &PlausibilityState {
        self.fold.plausibility()
    }

    /// |p - p_target| (m): how far the vehicle is from the setpoint it echoes.
    pub fn setpoint_error(&self) -> Option<f64> {
        let (p, t) = (self.p_n()?, self.target_p_n()?);
        let e = ((p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2) + (p[2] - t[2]).powi(2)).sqrt();
        e.is_finite().then_some(e)
    }

    /// Nothing heard for longer than the stale limit at `now_s`.
    pub fn stale(&self, now_s: f64) -> bool {
        now_s - self.last_rx_s > STALE_S
    }

    /// The latest STATUSTEXT.
    pub fn last_text(&self) -> Option<&StatusText> {
        self.view.statustext.last()
    }

    /// Mode name as pymavlink/PX4 print it; unknown modes as `M<main>.<sub>`.
    pub fn mode_name(&self) -> ModeName {
        ModeName(self.view.mode, self.view.custom_mode, self.view.connected)
    }

    /// Count one frame's sequence number. A gap of up to 127 counts as lost frames; a larger
    /// jump is a reordered or duplicated frame (or a restarted sender) and counts nothing.
    fn count_seq(&mut self, seq: u8) {
        if let Some(last) = self.last_seq {
            let gap = seq.wrapping_sub(last.wrapping_add(1));
            if gap < 128 {
                self.lost_total += u64::from(gap);
                self.win_lost += u64::from(gap);
            }
        }
        self.last_seq = Some(seq);
        self.rx_total += 1;
        self.win_rx += 1;
    }

    /// Close the rate/loss window when it is complete (several windows of silence give 0).
    fn tick(&mut self, now_s: f64) {
        let dt = now_s - self.win_start_s;
        if dt >= RATE_WINDOW_S {
            self.rate_hz = self.win_rx as f64 / dt;
            let seen = self.win_rx + self.win_lost;
            self.loss = if seen == 0 {
                0.0
            } else {
                self.win_lost as f64 / seen as f64
            };
            self.win_start_s = now_s;
            self.win_rx = 0;
            self.win_lost = 0;
        }
    }
}

/// Displays a mode without allocating.
#[derive(Debug, Clone, Copy)]
pub struct ModeName(Option<FlightMode>, u32, bool);

impl std::fmt::Display for ModeName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ModeName(Some(m), _, _) => f.pad(m.name()),
            ModeName(None, _, false) => f.pad("-"),
            ModeName(None, cm, true) => {
                f.pad(&format!("M{}.{}", (cm >> 16) & 0xFF, (cm >> 24) & 0xFF))
            }
        }
    }
}

/// Table columns; `s` cycles through them as the sort key.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SortColumn {
    /// Order of first appearance.
    Seen,
    /// By sysid.
    Sysid,
    /// By flight mode.
    Mode,
    /// Armed first.
    Armed,
    /// Altitude (-z).
    Alt,
    /// Setpoint error.
    Err,
    /// By frame rate.
    Rate,
    /// By loss.
    Loss,
}

impl SortColumn {
    /// Every column, in cycling order.
    pub const ALL: [SortColumn; 8] = [
        SortColumn::Seen,
        SortColumn::Sysid,
        SortColumn::Mode,
        SortColumn::Armed,
        SortColumn::Alt,
        SortColumn::Err,
        SortColumn::Rate,
        SortColumn::Loss,
    ];

    /// The next column in the cycle.
    pub fn next(self) -> SortColumn {
        let i = SortColumn::ALL.iter().position(|&c| c == self).unwrap_or(0);
        SortColumn::ALL[(i + 1) % SortColumn::ALL.len()]
    }

    /// Column header.
    pub fn name(self) -> &'static str {
        match self {
            SortColumn::Seen => "seen",
            SortColumn::Sysid => "sysid",
            SortColumn::Mode => "mode",
            SortColumn::Armed => "armed",
            SortColumn::Alt => "alt",
            SortColumn::Err => "err",
            SortColumn::Rate => "rate",
            SortColumn::Loss => "loss",
        }
    }
}

/// Index of the "other/unknown" mode count in [`FleetSummary::modes`]: sized from
/// [`FlightMode::ALL`], so a mode added there cannot index past the array.
pub const OTHER_MODE: usize = FlightMode::ALL.len();

/// Fleet-wide figures for the summary line (no heap).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FleetSummary {
    /// Vehicles heard.
    pub vehicles: usize,
    /// Of those, stale.
    pub stale: usize,
    /// Of those, armed.
    pub armed: usize,
    /// Vehicles per mode in [`FlightMode::ALL`] order, then "other/unknown" (index [`OTHER_MODE`]).
    pub modes: [usize; OTHER_MODE + 1],
    /// Mean and max setpoint error (m) over the vehicles that echo a position target.
    pub mean_err: Option<f64>,
    /// Largest setpoint error (m) over the vehicles that echo a position target.
    pub max_err: Option<f64>,
    /// Frames per second, all vehicles.
    pub rate_hz: f64,
    /// Telemetry frames dropped as implausible, all vehicles.
    pub dropped: u64,
    /// Frames received, all vehicles, all time.
    pub rx_total: u64,
    /// Frames missing from sequence gaps, all vehicles, all time.
    pub lost_total: u64,
}

/// Every vehicle heard, in order of first appearance. Pure: the caller passes frames and time.
#[derive(Debug, Default)]
pub struct MonitorModel {
    rows: Vec<VehicleRow>,
    index: HashMap<VehicleKey, usize>,
    /// Frames dropped because [`MAX_VEHICLES`] was reached.
    pub overflow: u64,
}

impl MonitorModel {
    /// An empty model.
    pub fn new() -> MonitorModel {
        MonitorModel::default()
    }

    /// One row per vehicle.
    pub fn rows(&self) -> &[VehicleRow] {
        &self.rows
    }

    /// Number of vehicles.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// No vehicle heard.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The row of `key`.
    pub fn get(&self, key: &VehicleKey) -> Option<&VehicleRow> {
        self.index.get(key).map(|&i| &self.rows[i])
    }

    /// Feed one parsed frame from `peer`. Only the autopilot component (compid 1) counts, and a
    /// vehicle appears with its first autopilot HEARTBEAT (GCS and companion heartbeats on the
    /// same port are not vehicles).
    pub fn on_frame(&mut self, peer: SocketAddr, frame: &Frame, now_s: f64) {
        let h = frame.header;
        if h.compid != 1 {
            return;
        }
        let msg = proto::translate_telemetry(frame);
        self.on_message(peer, &h, msg, now_s);
    }

    /// Feed one frame's header and its translation (`None` for a message not modelled; it
    /// still counts for rate and loss).
    pub fn on_message(
        &mut self,
        peer: SocketAddr,
        header: &FrameHeader,
        msg: Option<TelemetryMsg>,
        now_s: f64,
    ) {
        let key = VehicleKey {
            peer,
            sysid: header.sysid,
        };
        let i = match self.index.get(&key) {
            Some(&i) => i,
            None => {
                let vehicle_hb = matches!(&msg, Some(TelemetryMsg::Heartbeat(hb)) if hb.autopilot != proto::MAV_AUTOPILOT_INVALID);
                if !vehicle_hb {
                    return;
                }
                if self.rows.len() >= MAX_VEHICLES {
                    self.overflow += 1;
                    return;
                }
                self.index.insert(key, self.rows.len());
                self.rows.push(VehicleRow::new(key, now_s));
                self.rows.len() - 1
            }
        };
        let row = &mut self.rows[i];
        row.last_rx_s = now_s;
        row.count_seq(header.seq);
        if let Some(m) = msg {
            row.fold.apply(&mut row.view, header, m, now_s);
        }
        row.tick(now_s);
    }

    /// Advance the rate/loss windows to `now_s` (call before showing).
    pub fn tick(&mut self, now_s: f64) {
        for r in &mut self.rows {
            r.tick(now_s);
        }
    }

    /// The fleet-wide figures at `now_s`.
    pub fn summary(&self, now_s: f64) -> FleetSummary {
        let mut s = FleetSummary {
            vehicles: self.rows.len(),
            stale: 0,
            armed: 0,
            modes: [0; OTHER_MODE + 1],
            mean_err: None,
            max_err: None,
            rate_hz: 0.0,
            dropped: 0,
            rx_total: 0,
            lost_total: 0,
        };
        let (mut sum, mut n, mut max) = (0.0, 0usize, f64::NEG_INFINITY);
        for r in &self.rows {
            s.stale += usize::from(r.stale(now_s));
            s.armed += usize::from(r.armed());
            let m = r
                .mode()
                .and_then(|m| FlightMode::ALL.iter().position(|&x| x == m))
                .unwrap_or(OTHER_MODE);
            s.modes[m] += 1;
            s.rate_hz += r.rate_hz;
            s.dropped += r.plausibility().drops.total();
            s.rx_total += r.rx_total;
            s.lost_total += r.lost_total;
            if let Some(e) = r.setpoint_error() {
                sum += e;
                n += 1;
                max = max.max(e);
            }
        }
        if n > 0 {
            s.mean_err = Some(sum / n as f64);
            s.max_err = Some(max);
        }
        s
    }

    /// Row indices in display order for `col` (descending for armed/alt/err/rate/loss, so the
    /// interesting vehicles come first), written into `out` (reused: no allocation per frame).
    pub fn sorted(&self, col: SortColumn, out: &mut Vec<usize>) {
        out.clear();
        out.extend(0..self.rows.len());
        let rows = &self.rows;
        let key_f = |r: &VehicleRow| -> f64 {
            match col {
                SortColumn::Alt => r.p_n().map_or(f64::NEG_INFINITY, |p| -p[2]),
                SortColumn::Err => r.setpoint_error().unwrap_or(f64::NEG_INFINITY),
                SortColumn::Rate => r.rate_hz,
                SortColumn::Loss => r.loss,
                _ => 0.0,
            }
        };
        match col {
            SortColumn::Seen => {}
            SortColumn::Sysid => out.sort_by_key(|&i| (rows[i].key.sysid, rows[i].key.peer)),
            SortColumn::Mode => out.sort_by_key(|&i| (rows[i].custom_mode(), rows[i].key.sysid)),
            SortColumn::Armed => out.sort_by_key(|&i| (!rows[i].armed(), rows[i].key.sysid)),
            _ => out.sort_by(|&a, &b| key_f(&rows[b]).total_cmp(&key_f(&rows[a])).then(a.cmp(&b))),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Text rendering (shared by the plain mode and the TUI's cells).

/// Column headers of the table (plain and TUI).
pub const COLUMNS: [&str; 13] = [
    "LINK",
    "SYS",
    "MODE",
    "ARM",
    "LAND",
    "X",
    "Y",
    "Z",
    "RPY deg",
    "MOTORS rad/s",
    "TILT deg",
    "ERR m",
    "RATE LOSS",
];

fn landed_name(l: LandedState) -> &'static str {
    match l {
        LandedState::Undefined => "-",
        LandedState::OnGround => "GROUND",
        LandedState::InAir => "AIR",
        LandedState::Takeoff => "TAKEOFF",
        LandedState::Landing => "LANDING",
    }
}

/// Write one cell of `row` for column `c` into `out` (cleared first).
pub fn cell(row: &VehicleRow, c: usize, now_s: f64, out: &mut String) {
    out.clear();
    let deg = f64::to_degrees;
    let _ = match c {
        0 => write!(out, "{}", row.key.peer.port()),
        1 => write!(out, "{}", row.key.sysid),
        2 => write!(out, "{}", row.mode_name()),
        3 => write!(out, "{}", if row.armed() { "ARMED" } else { "disarm" }),
        4 => write!(
            out,
            "{}",
            if row.stale(now_s) {
                "STALE"
            } else {
                landed_name(row.landed())
            }
        ),
        5..=7 => match row.p_n() {
            Some(p) => write!(out, "{:.2}", p[c - 5]),
            None => write!(out, "-"),
        },
        8 => match row.euler() {
            Some(e) => write!(out, "{:.1},{:.1},{:.1}", deg(e[0]), deg(e[1]), deg(e[2])),
            None => write!(out, "-"),
        },
        9 => match row.actuators() {
            Some(a) => write!(out, "{:.0},{:.0},{:.0}", a.omega[0], a.omega[1], a.omega[2]),
            None => write!(out, "-"),
        },
        10 => match row.actuators() {
            Some(a) => write!(
                out,
                "{:.1},{:.1},{:.1}",
                deg(a.alpha[0]),
                deg(a.alpha[1]),
                deg(a.alpha[2])
            ),
            None => write!(out, "-"),
        },
        11 => match row.setpoint_error() {
            Some(e) => write!(out, "{e:.2}"),
            None => write!(out, "-"),
        },
        12 => write!(out, "{:.0}/s {:.1}%", row.rate_hz, 100.0 * row.loss),
        _ => Ok(()),
    };
}

/// Column widths (characters) for the plain table.
const WIDTHS: [usize; 13] = [6, 4, 9, 7, 8, 8, 8, 8, 17, 14, 16, 7, 12];

/// The fleet line: count, armed, modes, mean/max setpoint error; the runner publishes no
/// formation error on the wire, so the line says the error shown is the setpoint error.
pub fn fleet_line(s: &FleetSummary, out: &mut String) {
    let _ = write!(
        out,
        "fleet: {} vehicles ({} stale), {} armed, modes:",
        s.vehicles, s.stale, s.armed
    );
    for (k, m) in FlightMode::ALL.iter().enumerate() {
        if s.modes[k] > 0 {
            let _ = write!(out, " {}={}", m.name(), s.modes[k]);
        }
    }
    if s.modes[OTHER_MODE] > 0 {
        let _ = write!(out, " other={}", s.modes[OTHER_MODE]);
    }
    match (s.mean_err, s.max_err) {
        (Some(mean), Some(max)) => {
            let _ = write!(out, ", setpoint error mean {mean:.2} m max {max:.2} m");
        }
        _ => out.push_str(", setpoint error -"),
    }
    if s.dropped > 0 {
        let _ = write!(out, ", {} implausible telemetry frames dropped", s.dropped);
    }
    let seen = s.rx_total + s.lost_total;
    let _ = write!(
        out,
        ", lost {} of {seen} frames ({:.2} %)",
        s.lost_total,
        if seen == 0 {
            0.0
        } else {
            100.0 * s.lost_total as f64 / seen as f64
        }
    );
    let _ = write!(out, ", {:.0} msg/s (formation error: not published by the runner; ERR is |p - echoed setpoint|)", s.rate_hz);
}

/// The whole table as text, one line per vehicle in `order`, then the fleet line.
pub fn render_plain(model: &MonitorModel, order: &[usize], now_s: f64, out: &mut String) {
    for (h, &w) in COLUMNS.iter().zip(WIDTHS.iter()) {
        let _ = write!(out, "{h:<w$} ");
    }
    out.push_str("LAST TEXT\n");
    let mut buf = String::new();
    for &i in order {
        let Some(r) = model.rows.get(i) else { continue };
        for (c, &w) in WIDTHS.iter().enumerate() {
            cell(r, c, now_s, &mut buf);
            let _ = write!(out, "{buf:<w$} ");
        }
        if let Some(t) = r.last_text() {
            out.push_str(&t.text);
        }
        out.push('\n');
    }
    fleet_line(&model.summary(now_s), out);
    out.push('\n');
}

// ---------------------------------------------------------------------------------------------
// The terminal loop over the shared model ([`Listener`] receives into it).

/// `offboard monitor` options (the bin's flags, typed).
#[derive(Debug, Clone)]
pub struct MonitorOptions {
    /// Where to listen: udpin:HOST:PORT (bind and wait) or udpout:HOST:PORT (send a GCS
    /// heartbeat there first).
    pub listen: String,
    /// Print the table as plain text once after this many seconds and exit (exit 1 if no
    /// vehicle was heard).
    pub once: Option<f64>,
    /// Plain text instead of the terminal UI, every second.
    pub plain: bool,
    /// Initial sort column.
    pub sort: SortColumn,
    /// Receive buffer to ask the kernel for, bytes (0: keep the system default). The whole
    /// fleet's GCS telemetry arrives on this one socket; Linux caps the request at
    /// net.core.rmem_max (docs/performance.md). Default [`MONITOR_RCVBUF`].
    pub rcvbuf: usize,
}

fn lock(m: &Mutex<MonitorModel>) -> MutexGuard<'_, MonitorModel> {
    // The model is plain data; a panic mid-update cannot leave it unusable.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Receive buffer the monitor asks for: the whole fleet's GCS telemetry arrives on one socket
/// (~50,000 datagrams/s at 500 vehicles), and the default (212,992 bytes on Linux, ~200 such
/// datagrams) overflows whenever the receive thread is off the CPU for ~4 ms.
pub const MONITOR_RCVBUF: usize = 8 << 20;

/// Run `offboard monitor` until `q` (TUI), after `--once` seconds, or until interrupted (plain).
///
/// # Errors
/// A malformed `--listen`, a socket that cannot be bound, or a terminal that cannot be set up.
pub fn run_monitor(opts: MonitorOptions) -> std::io::Result<ExitCode> {
    let endpoint: Endpoint = match opts.listen.parse() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("offboard monitor: --listen: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    if let Some(s) = opts.once {
        if !(s.is_finite() && s >= 0.0) {
            eprintln!("offboard monitor: --once: {s} is not a number of seconds >= 0");
            return Ok(ExitCode::from(2));
        }
    }
    let model = Arc::new(Mutex::new(MonitorModel::new()));
    // udpin: the vehicles send here unasked, so nothing is sent; udpout: a 1 Hz GCS heartbeat
    // to the remote so the vehicle learns this peer.
    let config = ListenerConfig {
        rcvbuf: (opts.rcvbuf > 0).then_some(opts.rcvbuf),
        heartbeat: HeartbeatTo::RemoteOnly,
        ..ListenerConfig::new(endpoint)
    };
    let bind = endpoint.bind_addr();
    let listener = Listener::start(
        config,
        model.clone(),
        |m: &mut MonitorModel, peer, f, now_s| m.on_frame(peer, f, now_s),
    )
    .map_err(|e| std::io::Error::new(e.kind(), format!("cannot bind {bind}: {e}")))?;
    let start = listener.started();
    let result = if let Some(secs) = opts.once {
        std::thread::sleep(Duration::from_secs_f64(secs));
        let now_s = start.elapsed().as_secs_f64();
        let mut m = lock(&model);
        m.tick(now_s);
        let mut order = Vec::new();
        m.sorted(opts.sort, &mut order);
        let mut out = String::new();
        render_plain(&m, &order, now_s, &mut out);
        print!("{out}");
        if m.is_empty() {
            eprintln!(
                "offboard monitor: no vehicle heard on {} in {secs} s",
                opts.listen
            );
            Ok(ExitCode::from(1))
        } else {
            Ok(ExitCode::SUCCESS)
        }
    } else if opts.plain || !std::io::stdout().is_terminal() {
        let mut order = Vec::new();
        let mut out = String::new();
        loop {
            std::thread::sleep(Duration::from_secs(1));
            let now_s = start.elapsed().as_secs_f64();
            out.clear();
            {
                let mut m = lock(&model);
                m.tick(now_s);
                m.sorted(opts.sort, &mut order);
                render_plain(&m, &order, now_s, &mut out);
            }
            use std::io::Write as _;
            let mut so = std::io::stdout().lock();
            if so
                .write_all(out.as_bytes())
                .and_then(|_| so.write_all(b"\n"))
                .and_then(|_| so.flush())
                .is_err()
            {
                break Ok(ExitCode::SUCCESS);
            }
        }
    } else {
        tui::run(&model, start, opts.sort, &opts.listen).map(|_| ExitCode::SUCCESS)
    };
    drop(listener);
    result
}

mod tui {
    //! The ratatui view: fleet line, scrolling table (only the visible rows are formatted),
    //! detail view of one vehicle, key help.

    use super::*;
    use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind};
    use ratatui::layout::{Constraint, Layout, Rect};
    use ratatui::style::{Modifier, Style};
    use ratatui::text::Line;
    use ratatui::widgets::{Block, Borders, Paragraph, Row, Table};
    use ratatui::Frame as TuiFrame;

    /// Redraw period (~5 Hz).
    const FRAME: Duration = Duration::from_millis(200);

    struct Ui {
        sort: SortColumn,
        order: Vec<usize>,
        /// Selected row (index into the model's rows, stable while re-sorting).
        selected: Option<usize>,
        focus: bool,
        offset: usize,
        cells: Vec<String>,
    }

    pub(super) fn run(
        model: &Mutex<MonitorModel>,
        start: Instant,
        sort: SortColumn,
        listen: &str,
    ) -> std::io::Result<()> {
        let mut term = ratatui::try_init()?;
        let mut ui = Ui {
            sort,
            order: Vec::new(),
            selected: None,
            focus: false,
            offset: 0,
            cells: vec![String::new(); COLUMNS.len()],
        };
        let res = (|| -> std::io::Result<()> {
            loop {
                let now_s = start.elapsed().as_secs_f64();
                {
                    let mut m = lock(model);
                    m.tick(now_s);
                    m.sorted(ui.sort, &mut ui.order);
                    if ui.selected.is_none() && !ui.order.is_empty() {
                        ui.selected = Some(ui.order[0]);
                    }
                    term.draw(|f| draw(f, &m, &mut ui, now_s, listen))?;
                }
                let deadline = Instant::now() + FRAME;
                while let Some(left) = deadline.checked_duration_since(Instant::now()) {
                    if !event::poll(left)? {
                        break;
                    }
                    if let Event::Key(k) = event::read()? {
                        if k.kind != KeyEventKind::Press {
                            continue;
                        }
                        let pos = ui
                            .selected
                            .and_then(|s| ui.order.iter().position(|&i| i == s));
                        match k.code {
                            KeyCode::Char('q') => return Ok(()),
                            KeyCode::Char('s') => ui.sort = ui.sort.next(),
                            KeyCode::Up => {
                                if let Some(p) = pos {
                                    ui.selected = Some(ui.order[p.saturating_sub(1)]);
                                }
                            }
                            KeyCode::Down => {
                                if let Some(p) = pos {
                                    ui.selected = Some(ui.order[(p + 1).min(ui.order.len() - 1)]);
                                }
                            }
                            KeyCode::PageUp => {
                                if let Some(p) = pos {
                                    ui.selected = Some(ui.order[p.saturating_sub(20)]);
                                }
                            }
                            KeyCode::PageDown => {
                                if let Some(p) = pos {
                                    ui.selected = Some(ui.order[(p + 20).min(ui.order.len() - 1)]);
                                }
                            }
                            KeyCode::Enter => ui.focus = ui.selected.is_some(),
                            KeyCode::Esc => ui.focus = false,
                            _ => {}
                        }
                        break;
                    }
                }
            }
        })();
        ratatui::restore();
        res
    }

    fn draw(f: &mut TuiFrame<'_>, m: &MonitorModel, ui: &mut Ui, now_s: f64, listen: &str) {
        let [top, body, help] = Layout::vertical([
            Constraint::Length(2),
            Constraint::Min(3),
            Constraint::Length(1),
        ])
        .areas(f.area());
        let mut line = String::new();
        fleet_line(&m.summary(now_s), &mut line);
        if m.overflow > 0 {
            let _ = write!(
                line,
                " [{} frames from vehicles beyond {MAX_VEHICLES} ignored]",
                m.overflow
            );
        }
        let title = format!("tiltswarm monitor on {listen}  sort: {}", ui.sort.name());
        f.render_widget(
            Paragraph::new(vec![Line::from(title), Line::from(line)]),
            top,
        );
        if ui.focus {
            if let Some(r) = ui.selected.and_then(|i| m.rows().get(i)) {
                detail(f, body, r, now_s);
            }
        } else {
            table(f, body, m, ui, now_s);
        }
        let keys = if ui.focus {
            "Esc back  q quit"
        } else {
            "q quit  s sort  up/down select  PgUp/PgDn  Enter detail"
        };
        f.render_widget(
            Paragraph::new(keys).style(Style::default().add_modifier(Modifier::DIM)),
            help,
        );
    }

    fn table(f: &mut TuiFrame<'_>, area: Rect, m: &MonitorModel, ui: &mut Ui, now_s: f64) {
        // Rows that fit: area minus border (2) and header (1).
        let visible = usize::from(area.height).saturating_sub(3).max(1);
        let pos = ui
            .selected
            .and_then(|s| ui.order.iter().position(|&i| i == s))
            .unwrap_or(0);
        if pos < ui.offset {
            ui.offset = pos;
        } else if pos >= ui.offset + visible {
            ui.offset = pos + 1 - visible;
        }
        ui.offset = ui.offset.min(ui.order.len().saturating_sub(visible));
        let end = (ui.offset + visible).min(ui.order.len());
        let rows = ui.order[ui.offset..end].iter().map(|&i| {
            let r = &m.rows()[i];
            let mut cells: Vec<String> = Vec::with_capacity(COLUMNS.len() + 1);
            for (c, buf) in ui.cells.iter_mut().enumerate() {
                cell(r, c, now_s, buf);
                cells.push(buf.clone());
            }
            cells.push(r.last_text().map(|t| t.text.clone()).unwrap_or_default());
            let style = if Some(i) == ui.selected {
                Style::default().add_modifier(Modifier::REVERSED)
            } else if r.stale(now_s) {
                Style::default().add_modifier(Modifier::DIM)
            } else {
                Style::default()
            };
            Row::new(cells).style(style)
        });
        let widths = WIDTHS
            .iter()
            .map(|&w| Constraint::Length(w as u16))
            .chain(std::iter::once(Constraint::Min(10)));
        let header = Row::new(COLUMNS.iter().copied().chain(std::iter::once("LAST TEXT")))
            .style(Style::default().add_modifier(Modifier::BOLD));
        let title = format!(
            " vehicles {}-{} of {} ",
            if end > 0 { ui.offset + 1 } else { 0 },
            end,
            ui.order.len()
        );
        let t = Table::new(rows, widths)
            .header(header)
            .column_spacing(1)
            .block(Block::default().borders(Borders::ALL).title(title));
        f.render_widget(t, area);
    }

    fn detail(f: &mut TuiFrame<'_>, area: Rect, r: &VehicleRow, now_s: f64) {
        let mut lines: Vec<Line> = Vec::new();
        let mut s = String::new();
        let push = |lines: &mut Vec<Line>, s: String| lines.push(Line::from(s));
        push(
            &mut lines,
            format!(
                "sysid {}  link {}  seen for {:.0} s, last frame {:.1} s ago",
                r.key.sysid,
                r.key.peer,
                now_s - r.first_seen_s,
                now_s - r.last_rx_s
            ),
        );
        push(
            &mut lines,
            format!(
                "mode {}  {}  landed {}  battery {}",
                r.mode_name(),
                if r.armed() { "ARMED" } else { "disarmed" },
                landed_name(r.landed()),
                r.battery_pct().map_or("-".to_string(), |b| format!("{b}%"))
            ),
        );
        if let Some(p) = r.p_n() {
            push(
                &mut lines,
                format!(
                    "position NED  x {:.3}  y {:.3}  z {:.3} m   velocity {:.2} {:.2} {:.2} m/s",
                    p[0],
                    p[1],
                    p[2],
                    r.v_n()[0],
                    r.v_n()[1],
                    r.v_n()[2]
                ),
            );
        }
        if let Some(t) = r.target_p_n() {
            push(
                &mut lines,
                format!(
                    "setpoint NED  x {:.3}  y {:.3}  z {:.3} m   error {}",
                    t[0],
                    t[1],
                    t[2],
                    r.setpoint_error()
                        .map_or("-".to_string(), |e| format!("{e:.3} m"))
                ),
            );
        }
        if let Some(e) = r.euler() {
            push(
                &mut lines,
                format!(
                    "attitude  roll {:.2}  pitch {:.2}  yaw {:.2} deg",
                    e[0].to_degrees(),
                    e[1].to_degrees(),
                    e[2].to_degrees()
                ),
            );
        }
        if let Some(a) = r.actuators() {
            push(
                &mut lines,
                format!(
                    "motors  {:.1} {:.1} {:.1} rad/s   tilts {:.2} {:.2} {:.2} deg",
                    a.omega[0],
                    a.omega[1],
                    a.omega[2],
                    a.alpha[0].to_degrees(),
                    a.alpha[1].to_degrees(),
                    a.alpha[2].to_degrees()
                ),
            );
        }
        cell(r, 12, now_s, &mut s);
        push(
            &mut lines,
            format!("link  {s}   frames {}  lost {}", r.rx_total, r.lost_total),
        );
        push(&mut lines, "last STATUSTEXTs:".to_string());
        for t in r.texts() {
            push(&mut lines, format!("  [{:?}] {}", t.severity, t.text));
        }
        let title = format!(" vehicle {} ({}) ", r.key.sysid, r.key.peer);
        f.render_widget(
            Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(title)),
            area,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proto::{
        HeartbeatInfo, LocalPosition, PositionTarget, Severity, SystemStatus, WireVersion,
    };

    fn hdr(sysid: u8, seq: u8) -> FrameHeader {
        FrameHeader {
            version: WireVersion::V2,
            seq,
            sysid,
            compid: 1,
            msg_id: 0,
            incompat_flags: 0,
            compat_flags: 0,
        }
    }

    fn hb(mode: FlightMode, armed: bool, autopilot: u8) -> TelemetryMsg {
        TelemetryMsg::Heartbeat(HeartbeatInfo {
            mode: Some(mode),
            armed,
            custom_mode: mode.custom_mode(),
            base_mode: 1 | if armed { 128 } else { 0 },
            system_status: SystemStatus::Active,
            mav_type: 15,
            autopilot,
        })
    }

    fn pos(p: [f64; 3]) -> TelemetryMsg {
        TelemetryMsg::LocalPosition(LocalPosition {
            time_boot_ms: 0,
            p_n: p,
            v_n: [0.0; 3],
        })
    }

    fn addr(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    #[test]
    fn same_sysid_on_two_links_are_two_vehicles_and_gcs_is_none() {
        let mut m = MonitorModel::new();
        m.on_message(
            addr(18570),
            &hdr(1, 0),
            Some(hb(FlightMode::Posctl, false, 12)),
            0.0,
        );
        // Vehicle 255 of a large fleet wraps to sysid 1 again, from its own port.
        m.on_message(
            addr(18824),
            &hdr(1, 0),
            Some(hb(FlightMode::Offboard, true, 12)),
            0.0,
        );
        // A GCS heartbeat (autopilot INVALID) is not a vehicle; telemetry before a heartbeat neither.
        m.on_message(
            addr(40000),
            &hdr(255, 0),
            Some(hb(FlightMode::Posctl, false, proto::MAV_AUTOPILOT_INVALID)),
            0.0,
        );
        m.on_message(addr(40001), &hdr(7, 0), Some(pos([1.0, 2.0, 3.0])), 0.0);
        assert_eq!(m.len(), 2);
        let a = m
            .get(&VehicleKey {
                peer: addr(18570),
                sysid: 1,
            })
            .unwrap();
        let b = m
            .get(&VehicleKey {
                peer: addr(18824),
                sysid: 1,
            })
            .unwrap();
        assert_eq!((a.mode(), a.armed()), (Some(FlightMode::Posctl), false));
        assert_eq!((b.mode(), b.armed()), (Some(FlightMode::Offboard), true));
    }

    #[test]
    fn five_hundred_vehicles_with_wrapped_sysids_stay_apart() {
        let mut m = MonitorModel::new();
        // sitl --instances 500: vehicle i sends from 18570+i with sysid vehicle_sysid(i).
        for round in 0..3u8 {
            for i in 0..500u16 {
                let (p, s) = (addr(18570 + i), proto::vehicle_sysid(usize::from(i)));
                m.on_message(
                    p,
                    &hdr(s, round),
                    Some(hb(FlightMode::Posctl, i % 2 == 0, 12)),
                    0.0,
                );
                m.on_message(p, &hdr(s, round), Some(pos([f64::from(i), 0.0, 0.0])), 0.0);
            }
        }
        assert_eq!(m.len(), 500);
        for i in [0u16, 253, 254, 499] {
            let r = m
                .get(&VehicleKey {
                    peer: addr(18570 + i),
                    sysid: proto::vehicle_sysid(usize::from(i)),
                })
                .unwrap();
            assert_eq!(r.p_n(), Some([f64::from(i), 0.0, 0.0]));
        }
        assert_eq!(m.summary(0.0).armed, 250);
        let mut order = Vec::new();
        m.sorted(SortColumn::Sysid, &mut order);
        // Sysid 1 comes from vehicles 0 and 254, ordered by port.
        assert_eq!(order[..2], [0, 254]);
        let mut out = String::new();
        render_plain(&m, &order, 0.0, &mut out);
        assert_eq!(out.lines().count(), 502);
    }

    #[test]
    fn vehicle_table_is_bounded() {
        let mut m = MonitorModel::new();
        for i in 0..(MAX_VEHICLES + 10) {
            let p = SocketAddr::from((
                [127, 0, (i >> 16) as u8, (i >> 8) as u8],
                (i & 0xFF) as u16 + 1,
            ));
            m.on_message(p, &hdr(1, 0), Some(hb(FlightMode::Posctl, false, 12)), 0.0);
        }
        assert_eq!((m.len(), m.overflow), (MAX_VEHICLES, 10));
    }

    #[test]
    fn setpoint_error_is_the_distance_to_the_echoed_target() {
        let mut m = MonitorModel::new();
        let p = addr(18570);
        m.on_message(p, &hdr(1, 0), Some(hb(FlightMode::Offboard, true, 12)), 0.0);
        m.on_message(p, &hdr(1, 1), Some(pos([1.0, 2.0, -2.0])), 0.0);
        let target = PositionTarget {
            position: Some([4.0, 6.0, -2.0]),
            ..PositionTarget::default()
        };
        m.on_message(
            p,
            &hdr(1, 2),
            Some(TelemetryMsg::PositionTarget {
                time_boot_ms: 0,
                frame: proto::SetpointFrame::LocalNed,
                target,
            }),
            0.0,
        );
        let r = &m.rows()[0];
        assert!(
            (r.setpoint_error().unwrap() - 5.0).abs() < 1e-12,
            "3-4-5 triangle"
        );
        // A velocity-only target has no position: no error, not a stale one.
        let vel = PositionTarget {
            velocity: Some([1.0, 0.0, 0.0]),
            ..PositionTarget::default()
        };
        m.on_message(
            p,
            &hdr(1, 3),
            Some(TelemetryMsg::PositionTarget {
                time_boot_ms: 0,
                frame: proto::SetpointFrame::LocalNed,
                target: vel,
            }),
            0.0,
        );
        assert_eq!(m.rows()[0].setpoint_error(), None);
    }

    #[test]
    fn rate_and_loss_from_sequence_gaps() {
        let mut m = MonitorModel::new();
        let p = addr(18570);
        m.on_message(
            p,
            &hdr(1, 250),
            Some(hb(FlightMode::Posctl, false, 12)),
            0.0,
        );
        // 250 -> 251..=255, 0..=9 with 3, 4, 5 missing (wrap-around included): 12 received, 3 lost.
        let mut seqs: Vec<u8> = (251..=255)
            .chain(0..=9)
            .filter(|s| !(3..=5).contains(s))
            .collect();
        let n = seqs.len();
        for (k, s) in seqs.drain(..).enumerate() {
            m.on_message(p, &hdr(1, s), None, 0.9 * (k + 1) as f64 / n as f64);
        }
        // A duplicate (seq 9 again) is a jump of 255: not counted as loss.
        m.on_message(p, &hdr(1, 9), None, 0.95);
        m.tick(1.0);
        let r = &m.rows()[0];
        assert_eq!(r.rx_total, 1 + 12 + 1);
        assert_eq!(r.lost_total, 3);
        assert!((r.rate_hz - 14.0).abs() < 1e-9, "{}", r.rate_hz);
        assert!((r.loss - 3.0 / 17.0).abs() < 1e-12, "{}", r.loss);
        // A silent window gives zero rate.
        m.tick(2.5);
        assert_eq!(m.rows()[0].rate_hz, 0.0);
        assert!(m.rows()[0].stale(5.0) && !m.rows()[0].stale(3.0));
    }

    #[test]
    fn summary_sort_and_plain_table() {
        let mut m = MonitorModel::new();
        for (k, (mode, armed, z)) in [
            (FlightMode::Posctl, false, 0.0),
            (FlightMode::Offboard, true, -3.0),
            (FlightMode::Offboard, true, -1.0),
        ]
        .into_iter()
        .enumerate()
        {
            let p = addr(18570 + k as u16);
            let s = k as u8 + 1;
            m.on_message(p, &hdr(s, 0), Some(hb(mode, armed, 12)), 0.0);
            m.on_message(p, &hdr(s, 1), Some(pos([k as f64, 0.0, z])), 0.0);
            let target = PositionTarget {
                position: Some([k as f64, 0.0, z - 1.0 - k as f64]),
                ..PositionTarget::default()
            };
            m.on_message(
                p,
                &hdr(s, 2),
                Some(TelemetryMsg::PositionTarget {
                    time_boot_ms: 0,
                    frame: proto::SetpointFrame::LocalNed,
                    target,
                }),
                0.0,
            );
        }
        m.on_message(
            addr(18571),
            &hdr(2, 3),
            Some(TelemetryMsg::StatusText {
                text: StatusText {
                    severity: Severity::Info,
                    text: "hello".into(),
                },
                id: 0,
                chunk_seq: 0,
            }),
            0.0,
        );
        let s = m.summary(0.5);
        assert_eq!((s.vehicles, s.armed, s.stale), (3, 2, 0));
        assert_eq!(s.modes[0], 1);
        assert_eq!(s.modes[1], 2);
        assert!(
            (s.mean_err.unwrap() - 2.0).abs() < 1e-12 && (s.max_err.unwrap() - 3.0).abs() < 1e-12
        );
        let mut order = Vec::new();
        m.sorted(SortColumn::Alt, &mut order);
        assert_eq!(order, [1, 2, 0]);
        m.sorted(SortColumn::Err, &mut order);
        assert_eq!(order, [2, 1, 0]);
        let mut out = String::new();
        m.sorted(SortColumn::Sysid, &mut order);
        render_plain(&m, &order, 0.5, &mut out);
        let lines: Vec<&str> = out.lines().collect();
        assert_eq!(lines.len(), 5);
        assert!(lines[0].starts_with("LINK"));
        let f: Vec<&str> = lines[2].split_whitespace().collect();
        assert_eq!(
            &f[..8],
            ["18571", "2", "OFFBOARD", "ARMED", "-", "1.00", "0.00", "-3.00"]
        );
        assert!(lines[2].ends_with("hello"));
        assert!(
            lines[4]
                .starts_with("fleet: 3 vehicles (0 stale), 2 armed, modes: POSCTL=1 OFFBOARD=2"),
            "{}",
            lines[4]
        );
    }
}
