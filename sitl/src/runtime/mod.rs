//! The runtime of the `sitl` binary: sockets, clocks, speed-up, many vehicles per process.
//!
//! Shape (for 1,000+ vehicles on 2 cores): a few stepping threads each own a batch of vehicles
//! and advance them all per physics tick, sim time = K x wall time. Between ticks each thread
//! reads the datagrams waiting on its own vehicles' sockets (Linux: one non-blocking
//! `epoll_wait` over all of them, then one `recv_from` per ready socket, into a reused buffer;
//! elsewhere a small tokio reactor receives and forwards through a channel) and sends the
//! coalesced telemetry of each vehicle with non-blocking `send_to` ([`link::Link::flush`]). No
//! per-vehicle timers, no receive thread, no allocation per datagram. Nobody sleeps on the
//! sockets, so a datagram arriving between two ticks wakes no thread (its sender's kernel path
//! is cheaper too). A thread that falls behind steps more per iteration and so coalesces more
//! telemetry per datagram (fewer, fuller datagrams at the same message rates) and prints a
//! "behind real time" line every 10 s.
//!
//! With `--fleet-link` (docs/fleet-link.md) the API links have no sockets of their own: each
//! link's datagram becomes a record in its thread's [`link::FleetTx`] (flushed at the end of
//! every iteration), and every thread reads the one shared fleet socket (`FleetRx`),
//! handing its vehicles' records to them and forwarding the others' to their threads.

pub mod cli;
pub mod faults;
pub mod link;
pub mod lockstep;
pub mod ulog;
pub mod vehicle;

use anyhow::Context;
use clap::Parser;
use cli::{Cli, Cmd, FleetConfig};
use link::{Link, Tlog};
use std::net::{SocketAddr, UdpSocket};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use vehicle::{Slot, LINK_API, LINK_GCS};

/// A datagram received for one vehicle's link.
#[derive(Debug)]
struct Datagram {
    slot: usize,
    link: usize,
    from: SocketAddr,
    data: Vec<u8>,
}

/// Most physics steps one vehicle advances per loop iteration (keeps inbound handling, and so
/// COMMAND_ACK, within a few ms of wall time even at high speed-up).
const MAX_STEPS_PER_ITER: usize = 64;
/// An iteration of a stepping thread longer than this (wall) is reported on stderr.
const STALL_REPORT: Duration = Duration::from_millis(80);
/// GCS-link coalescing window in lockstep (wall; see build_fleet).
const LOCKSTEP_GCS_COALESCE: Duration = Duration::from_millis(20);
/// Minimum wall time between two "behind real time" warnings on stderr.
const LAG_REPORT_EVERY: Duration = Duration::from_secs(10);

/// Progress shared by the stepping threads (for the fleet benchmark and the exit line).
#[derive(Debug, Default)]
pub struct Progress {
    /// Slowest thread's sim time, µs.
    pub sim_us: AtomicU64,
    /// Vehicle-steps taken by all threads.
    pub steps: AtomicU64,
    /// Stepping iterations that came more than `STALL_REPORT` after the previous one (the
    /// thread's vehicles sent nothing meanwhile), and the longest such gap, µs.
    pub stalls: AtomicU64,
    /// The longest such gap (µs).
    pub stall_max_us: AtomicU64,
    /// Largest lag of sim time behind K x wall time seen at an iteration, µs of sim time.
    pub lag_max_us: AtomicU64,
}

/// Entry point of the binary: parses `args` and runs the fleet or a subcommand.
///
/// # Errors
/// I/O failures while binding sockets or creating tlogs (bad flags return exit code 2).
pub fn run(args: Vec<std::ffi::OsString>) -> anyhow::Result<ExitCode> {
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return Ok(ExitCode::from(code));
        }
    };
    proto::logging::init(proto::logging::Verbosity {
        verbose: cli.verbose,
        quiet: cli.quiet,
    });
    match cli.command {
        Some(Cmd::Bench(b)) => bench(&b),
        Some(Cmd::BenchFleet(b)) => bench_fleet(&b),
        None => {
            let cfg = match cli.run.validate() {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("sitl: {e}");
                    return Ok(ExitCode::from(2));
                }
            };
            run_fleet(&cfg)
        }
    }
}

fn bind(host: &str, port: u16) -> anyhow::Result<UdpSocket> {
    let s = UdpSocket::bind((host, port)).with_context(|| format!("binding UDP {host}:{port}"))?;
    s.set_nonblocking(true)?;
    Ok(s)
}

fn with_port(a: SocketAddr, offset: usize) -> SocketAddr {
    let mut a = a;
    a.set_port((usize::from(a.port()) + offset) as u16);
    a
}

fn auto_threads(requested: usize, n: usize) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    let t = if requested == 0 {
        n.div_ceil(128).min(cores)
    } else {
        requested
    };
    t.clamp(1, n.max(1))
}

/// The fleet link's socket and each stepping thread's sending half (docs/fleet-link.md).
struct FleetShared {
    sock: Arc<UdpSocket>,
    txs: Vec<Arc<std::sync::Mutex<link::FleetTx>>>,
    per_thread: usize,
}

/// Receive halves of the vehicles' own sockets (API, GCS; no API socket on the fleet link).
type RxSockets = Vec<[Option<UdpSocket>; 2]>;

/// Binds every vehicle's sockets (or the fleet link's one) and builds its slot; returns the
/// slots, the receive halves and the fleet link. `threads`: how many stepping threads will share
/// the vehicles (vehicle i goes to thread i / ceil(N / threads)).
fn build_fleet(
    cfg: &FleetConfig,
    unix_start_us: u64,
    threads: usize,
) -> anyhow::Result<(Vec<Slot>, RxSockets, Option<FleetShared>)> {
    if let Some(dir) = &cfg.tlog_dir {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating tlog dir {}", dir.display()))?;
    }
    if let Some(dir) = &cfg.ulog_dir {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating ulog dir {}", dir.display()))?;
    }
    let mut slots = Vec::with_capacity(cfg.instances);
    let mut rx = Vec::with_capacity(cfg.instances);
    let fleet = match &cfg.fleet_link {
        Some(fl) => {
            let s = UdpSocket::bind(fl.bind)
                .with_context(|| format!("binding the fleet link's UDP {}", fl.bind))?;
            s.set_nonblocking(true)?;
            // A whole fleet's setpoints arrive here between two reads of the stepping threads.
            let _ = proto::net::set_buffer_sizes(&s, Some(4 << 20), Some(4 << 20));
            let sock = Arc::new(s);
            let txs = (0..threads)
                .map(|_| {
                    link::FleetTx::new(sock.clone(), fl.max_datagram)
                        .map(|t| Arc::new(std::sync::Mutex::new(t)))
                        .map_err(|e| anyhow::anyhow!("--fleet-max-datagram: {e}"))
                })
                .collect::<anyhow::Result<Vec<_>>>()?;
            Some(FleetShared {
                sock,
                txs,
                per_thread: cfg.instances.div_ceil(threads),
            })
        }
        None => None,
    };
    for i in 0..cfg.instances {
        let gcs = bind(&cfg.bind_host, (usize::from(cfg.gcs_bind_base) + i) as u16)?;
        let sysid = proto::vehicle_sysid(i);
        let (api_link, api_rx) = match (&fleet, &cfg.fleet_link) {
            (Some(f), Some(fl)) => {
                let port = link::FleetPort {
                    index: i as u32,
                    tx: f.txs[i / f.per_thread].clone(),
                };
                let bind = f.sock.local_addr()?;
                (Link::new_fleet(port, bind, fl.remote, sysid), None)
            }
            _ => {
                let api = bind(&cfg.bind_host, (usize::from(cfg.bind_base) + i) as u16)?;
                let api_rx = api.try_clone()?;
                (
                    Link::new(api, with_port(cfg.api_base, i), sysid)?,
                    Some(api_rx),
                )
            }
        };
        rx.push([api_rx, Some(gcs.try_clone()?)]);
        let mut links = [api_link, Link::new(gcs, cfg.gcs, sysid)?];
        for l in &mut links {
            l.set_coalesce(cfg.coalesce);
        }
        if cfg.lockstep {
            // A lockstep period takes well under a ms of wall time: without a window the GCS
            // link would send one datagram per period, as many as the API link's answers.
            links[LINK_GCS].set_coalesce(cfg.coalesce.max(LOCKSTEP_GCS_COALESCE));
        }
        if let Some((key, accept_unsigned)) = &cfg.signing {
            for (id, l) in links.iter_mut().enumerate() {
                let unsigned_ok = *accept_unsigned || cfg.signing_unsigned_link == Some(id);
                l.enable_signing(key.clone(), id as u8, unsigned_ok, unix_start_us);
            }
        }
        let tlog = match &cfg.tlog_dir {
            Some(d) => {
                let p = d.join(format!("vehicle-{i}.tlog"));
                Some(Tlog::create(&p).with_context(|| format!("creating {}", p.display()))?)
            }
            None => None,
        };
        let mut config = cfg.config.clone();
        config.ap.sys_id = sysid;
        // Each vehicle its own fault streams (SIM_LINK_SEED reads seed + i).
        config.ap.link_faults.seed = config.ap.link_faults.seed.wrapping_add(i as u64);
        let mut slot = Slot::new(
            i,
            config,
            cfg.spawn[i],
            cfg.home,
            links,
            tlog,
            unix_start_us,
        )
        .map_err(|e| anyhow::anyhow!("vehicle {i}: {e}"))?;
        if let Some(d) = &cfg.ulog_dir {
            let p = d.join(format!("vehicle-{i}.ulg"));
            let id = crate::autopilot::LogIdentity {
                sys_id: sysid,
                unix_start_us,
            };
            slot.ulog = Some(
                ulog::Ulog::create(&p, &id, slot.ap.params(), cfg.ulog_profile)
                    .with_context(|| format!("creating {}", p.display()))?,
            );
        }
        if cfg.lockstep {
            slot.grant = Some(lockstep::Grant::default());
        }
        slots.push(slot);
    }
    Ok((slots, rx, fleet))
}

fn unix_now_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// Spawns one receive task per socket on the current tokio runtime.
#[cfg(not(target_os = "linux"))]
fn spawn_receivers(
    rx: RxSockets,
    senders: &[mpsc::Sender<Datagram>],
    per_thread: usize,
) -> anyhow::Result<Vec<tokio::task::JoinHandle<()>>> {
    let mut tasks = Vec::new();
    for (i, pair) in rx.into_iter().enumerate() {
        let thread = i / per_thread;
        let local = i % per_thread;
        for (link, s) in pair.into_iter().enumerate() {
            let Some(s) = s else { continue };
            let sock = tokio::net::UdpSocket::from_std(s)?;
            let tx = senders[thread].clone();
            tasks.push(tokio::spawn(async move {
                let mut buf = vec![0u8; 65536];
                loop {
                    match sock.recv_from(&mut buf).await {
                        Ok((n, from)) => {
                            let d = Datagram {
                                slot: local,
                                link,
                                from,
                                data: buf[..n].to_vec(),
                            };
                            if tx.send(d).is_err() {
                                break;
                            }
                        }
                        // e.g. ECONNREFUSED from an earlier send: keep listening.
                        Err(_) => tokio::task::yield_now().await,
                    }
                }
            }));
        }
    }
    Ok(tasks)
}

/// Where a stepping thread finds its inbound datagrams.
enum Inbox {
    /// Forwarded by receive tasks (platforms without [`proto::link::PollSet`]).
    #[cfg_attr(target_os = "linux", allow(dead_code))]
    Channel(mpsc::Receiver<Datagram>),
    /// Read by the thread itself from its vehicles' sockets; token = slot << 1 | link.
    #[cfg(target_os = "linux")]
    Poll {
        poll: proto::link::PollSet,
        ready: Vec<u64>,
        buf: Box<proto::net::RecvBatch>,
    },
}

/// Most datagrams read from one socket per readiness report (until WouldBlock; the
/// level-triggered poll reports the socket again at the next iteration if more are queued).
/// Draining costs one empty `recv_from` per ready socket, but reading fewer would let a flood
/// (tests/python/test_hostile.py: ~40,000 datagrams/s at one vehicle) overrun the socket
/// buffer and drop the setpoints among it.
#[cfg(target_os = "linux")]
const RX_PER_READY: usize = 256;
/// Datagrams per `recvmmsg` (slots of 64 KB each: a whole datagram always fits).
#[cfg(target_os = "linux")]
const RX_BATCH: usize = 8;
/// Datagrams per `recvmmsg` on the fleet link's socket (where many wait at once).
const RX_FLEET_BATCH: usize = 32;

impl Inbox {
    /// Hands every waiting datagram to its vehicle.
    fn drain(&mut self, slots: &mut [Slot], t: f64, now: Instant) {
        match self {
            Inbox::Channel(rx) => {
                while let Ok(d) = rx.try_recv() {
                    if let Some(s) = slots.get_mut(d.slot) {
                        s.on_datagram(d.link, d.from, &d.data, t, now);
                    }
                }
            }
            #[cfg(target_os = "linux")]
            Inbox::Poll { poll, ready, buf } => {
                ready.clear();
                // A full batch means more sockets are ready: look again (bounded).
                for _ in 0..16 {
                    match poll.wait(ready, 0) {
                        Ok(n) if n == proto::link::PollSet::BATCH => {}
                        _ => break,
                    }
                }
                for &token in ready.iter() {
                    let (si, link) = ((token >> 1) as usize, (token & 1) as usize);
                    let Some(s) = slots.get_mut(si) else { continue };
                    // One recvmmsg per batch: a socket holding one datagram costs one syscall,
                    // not a read plus an empty read.
                    let mut read = 0;
                    while read < RX_PER_READY {
                        match s.links[link].recv_batch(buf) {
                            Ok(0) => break,
                            Ok(k) => {
                                read += k;
                                for (d, from) in buf.iter() {
                                    s.on_datagram(link, from, d, t, now);
                                }
                                if k < buf.capacity() {
                                    break; // the socket is empty
                                }
                            }
                            // A reported error such as ECONNREFUSED from an earlier send
                            // (reading it clears it): keep listening.
                            Err(_) => break,
                        }
                    }
                }
            }
        }
    }
}

impl Inbox {
    /// Waits at most `timeout` for a datagram on any of the thread's sockets (it is read by the
    /// next [`Inbox::drain`]).
    fn block(&mut self, timeout: Duration) {
        match self {
            // The channel has no peek: a short pause instead.
            Inbox::Channel(_) => std::thread::sleep(timeout.min(Duration::from_micros(200))),
            #[cfg(target_os = "linux")]
            Inbox::Poll { poll, ready, .. } => {
                let _ = poll.wait(ready, timeout.as_millis().clamp(1, 1000) as i32);
            }
        }
    }
}

/// A fleet-link record handed to the stepping thread that owns its vehicle.
#[derive(Debug)]
struct Forwarded {
    index: usize,
    from: SocketAddr,
    data: Vec<u8>,
}

/// What the stepping threads share of the fleet link's receive side: the counters and when
/// their drops were last reported on stderr.
#[derive(Debug, Default)]
struct FleetRxShared {
    stats: proto::fleet_link::EnvelopeStats,
    reported_dropped: u64,
    last_report: Option<Instant>,
}

/// Drops of the fleet link's envelope are said on stderr at most this often.
const FLEET_DROP_REPORT_EVERY: Duration = Duration::from_secs(1);
/// Most fleet datagrams one stepping thread reads per iteration.
const FLEET_RX_PER_ITER: usize = 1024;

/// A stepping thread's receive side of the fleet link: every thread reads the shared fleet
/// socket (non-blocking, whoever comes first), hands its own vehicles' records to them and
/// forwards the others' to their threads, then takes what the others forwarded to it.
struct FleetRx {
    sock: Arc<UdpSocket>,
    batch: Box<proto::net::RecvBatch>,
    /// This thread's number, vehicles per thread, vehicles in all.
    me: usize,
    per_thread: usize,
    total: usize,
    forward: Vec<mpsc::Sender<Forwarded>>,
    inbox: mpsc::Receiver<Forwarded>,
    tx: Arc<std::sync::Mutex<link::FleetTx>>,
    shared: Arc<std::sync::Mutex<FleetRxShared>>,
}

fn lock<T>(m: &std::sync::Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // Plain counters and buffers: a panic while holding the lock leaves nothing inconsistent.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl FleetRx {
    /// Reads the waiting fleet datagrams and hands each record to its vehicle, exactly as if it
    /// had arrived on the vehicle's own API socket from the datagram's sender.
    fn drain(&mut self, slots: &mut [Slot], t: f64, now: Instant) {
        let mut stats = proto::fleet_link::EnvelopeStats::default();
        let first = self.me * self.per_thread;
        let (mut read, mut unknown) = (0, 0);
        while read < FLEET_RX_PER_ITER {
            let k = match self.batch.recv(&self.sock) {
                Ok(0) => break,
                Ok(k) => k,
                // ECONNREFUSED from an earlier send (nobody at the remote yet): keep reading.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {
                    read += 1;
                    continue;
                }
                Err(_) => break,
            };
            read += k;
            for (d, from) in self.batch.iter() {
                proto::fleet_link::parse(d, &mut stats, |index, payload| {
                    let i = index as usize;
                    if i >= self.total {
                        unknown += 1;
                        return;
                    }
                    let owner = i / self.per_thread;
                    if owner == self.me {
                        if let Some(s) = slots.get_mut(i - first) {
                            s.on_datagram(LINK_API, from, payload, t, now);
                        }
                    } else if let Some(f) = self.forward.get(owner) {
                        let _ = f.send(Forwarded {
                            index: i,
                            from,
                            data: payload.to_vec(),
                        });
                    }
                });
            }
            if k < self.batch.capacity() {
                break;
            }
        }
        stats.unknown_index += unknown;
        while let Ok(f) = self.inbox.try_recv() {
            if let Some(s) = slots.get_mut(f.index.wrapping_sub(first)) {
                s.on_datagram(LINK_API, f.from, &f.data, t, now);
            }
        }
        if stats != proto::fleet_link::EnvelopeStats::default() {
            let mut sh = lock(&self.shared);
            sh.stats.add(&stats);
            let dropped = sh.stats.dropped();
            if dropped > sh.reported_dropped
                && sh
                    .last_report
                    .is_none_or(|r| now.duration_since(r) >= FLEET_DROP_REPORT_EVERY)
            {
                sh.reported_dropped = dropped;
                sh.last_report = Some(now);
                tracing::warn!("sitl: fleet link: malformed input dropped: {}", sh.stats);
            }
        }
    }

    /// Sends this thread's partly filled fleet datagrams (end of every iteration).
    fn flush(&self) {
        lock(&self.tx).flush();
    }
}

/// A running fleet: stepping threads and the receive tasks feeding them.
struct Running {
    threads: Vec<std::thread::JoinHandle<Vec<Slot>>>,
    receivers: Vec<tokio::task::JoinHandle<()>>,
}

impl Running {
    /// Joins the stepping threads (they flush tlogs) and stops the receivers (closing sockets).
    fn join(self) {
        for h in self.threads {
            let _ = h.join();
        }
        for r in self.receivers {
            r.abort();
        }
    }
}

/// Steps a thread's vehicles: each slot's autopilot gives its setpoint, the physics of all of
/// them runs through the batch (`core::batch`, four or eight vehicles at a time, the same
/// result as `Vehicle::step`), then each slot's autopilot and links see the result.
#[derive(Default)]
struct Stepper {
    batch: crate::core::batch::Batch,
    targets: Vec<crate::core::Setpoint>,
}

impl crate::core::batch::AsVehicle for Slot {
    #[inline(always)]
    fn vehicle(&self) -> &crate::core::Vehicle {
        &self.vehicle
    }
    #[inline(always)]
    fn vehicle_mut(&mut self) -> &mut crate::core::Vehicle {
        &mut self.vehicle
    }
}

impl Stepper {
    fn step(&mut self, slots: &mut [Slot], t: f64, dt: f64, now: Instant) {
        self.targets.clear();
        for s in slots.iter_mut() {
            self.targets.push(s.pre_step(t));
        }
        self.batch.step(slots, &self.targets, dt);
        for s in slots.iter_mut() {
            s.post_step(t, dt, now);
        }
    }
}

/// Whether any link of these vehicles signs (then every iteration gives them the wall clock).
fn any_signing(slots: &[Slot]) -> bool {
    slots
        .iter()
        .any(|s| s.links.iter().any(|l| l.encoder.signer().is_some()))
}

/// The opening of every iteration of both stepping loops: the wall clock for signing
/// timestamps, then every datagram received and every delayed one now due, handled at sim time
/// `t`. Returns the iteration's wall instant.
fn begin_iteration(
    slots: &mut [Slot],
    inbox: &mut Inbox,
    fleet: &mut Option<FleetRx>,
    signing: bool,
    t: f64,
) -> Instant {
    let now = Instant::now();
    if signing {
        let unix = unix_now_us();
        for s in slots.iter_mut() {
            s.set_wall_clock(unix);
        }
    }
    inbox.drain(slots, t, now);
    if let Some(f) = fleet.as_mut() {
        f.drain(slots, t, now);
    }
    for s in slots.iter_mut() {
        s.deliver_delayed(t, now);
    }
    now
}

/// At a loop's exit: everything pending sent, tlogs and ULogs flushed.
fn finish(slots: &mut [Slot], fleet: Option<&FleetRx>) {
    for s in slots.iter_mut() {
        s.flush_now(Instant::now());
        if let Some(tl) = s.tlog.as_mut() {
            tl.flush();
        }
        close_ulog(s);
    }
    if let Some(f) = fleet {
        f.flush();
    }
}

/// The stepping loop of one thread: sim time follows K x wall time from `start`; `coalesce` is
/// the links' telemetry coalescing window (an iteration spanning it flushes at once).
#[allow(
    clippy::too_many_arguments,
    reason = "one thread's whole configuration, passed once at spawn"
)]
fn step_loop(
    mut slots: Vec<Slot>,
    mut inbox: Inbox,
    mut fleet: Option<FleetRx>,
    dt: f64,
    speedup: f64,
    coalesce: Duration,
    start: Instant,
    stop: Arc<AtomicBool>,
    progress: Arc<Progress>,
) -> Vec<Slot> {
    let mut t = 0.0f64;
    let mut k: u64 = 0;
    let mut last_lag_report = start;
    // Wall time between two iterations: a long one means this thread was not running (the
    // machine is overloaded) and every vehicle of it sent nothing meanwhile; said on stderr.
    let mut prev_iter = start;
    let mut last_stall_report: Option<Instant> = None;
    let mut stepper = Stepper::default();
    let signing = any_signing(&slots);
    while !stop.load(Ordering::Relaxed) {
        let now = begin_iteration(&mut slots, &mut inbox, &mut fleet, signing, t);
        let iter_gap = now.duration_since(prev_iter);
        prev_iter = now;
        if iter_gap > STALL_REPORT {
            progress.stalls.fetch_add(1, Ordering::Relaxed);
            progress
                .stall_max_us
                .fetch_max(iter_gap.as_micros() as u64, Ordering::Relaxed);
        }
        if iter_gap > STALL_REPORT
            && last_stall_report.is_none_or(|r| now.duration_since(r) > Duration::from_secs(1))
        {
            last_stall_report = Some(now);
            tracing::warn!(
                "sitl: {} vehicles: one stepping iteration took {:.0} ms wall at sim {t:.2} s (telemetry of these vehicles paused)",
                slots.len(),
                iter_gap.as_secs_f64() * 1e3
            );
        }
        let lag = speedup * now.duration_since(start).as_secs_f64() - t;
        progress
            .lag_max_us
            .fetch_max((lag.max(0.0) * 1e6) as u64, Ordering::Relaxed);
        if lag > 0.5 * speedup.max(1.0) && now.duration_since(last_lag_report) > LAG_REPORT_EVERY {
            // Too many vehicles (or too high a speed-up) for this machine: say so, keep going.
            last_lag_report = now;
            let wall = now.duration_since(start).as_secs_f64();
            tracing::warn!(
                "sitl: {} vehicles behind real time by {lag:.2} s sim (achieved speed-up {:.3} of {speedup})",
                slots.len(),
                t / wall.max(1e-9)
            );
        }
        let target = speedup * now.duration_since(start).as_secs_f64();
        let behind = ((target - t) / dt).floor();
        let n = if behind >= 1.0 {
            (behind as usize).min(MAX_STEPS_PER_ITER)
        } else {
            0
        };
        if n == 0 {
            for s in &mut slots {
                s.flush(now);
            }
            if let Some(f) = &fleet {
                f.flush();
            }
            let wait = ((t + dt) / speedup) - now.duration_since(start).as_secs_f64();
            std::thread::sleep(Duration::from_secs_f64(wait.clamp(50e-6, 2e-3)));
            continue;
        }
        // Steps spanning the coalescing window already put all the frames they will share a
        // datagram with together: holding them one more iteration would only add latency.
        let spans_window = Duration::from_secs_f64(n as f64 * dt / speedup) >= coalesce;
        for j in 0..n {
            // Sim time from the step count, so it does not drift with float sums.
            let tj = (k + j as u64) as f64 * dt;
            stepper.step(&mut slots, tj, dt, now);
        }
        for s in &mut slots {
            if spans_window {
                s.flush_now(now);
            } else {
                s.flush(now);
            }
        }
        if let Some(f) = &fleet {
            f.flush();
        }
        k += n as u64;
        t = k as f64 * dt;
        progress
            .steps
            .fetch_add((n * slots.len()) as u64, Ordering::Relaxed);
        progress.sim_us.store((t * 1e6) as u64, Ordering::Relaxed);
    }
    finish(&mut slots, fleet.as_ref());
    slots
}

/// Flushes a vehicle's ULog at exit and says on stderr if it lost writes or samples.
fn close_ulog(s: &mut Slot) {
    if let Some(u) = s.ulog.as_mut() {
        u.flush();
        if u.errors + u.logger.errors > 0 {
            tracing::warn!(
                "sitl: vehicle {}: ULog incomplete: {} write errors, {} samples refused",
                s.index,
                u.errors,
                u.logger.errors
            );
        }
    }
}

/// The stepping loop of one thread in lockstep (docs/lockstep.md): sim time is `k * dt` and
/// advances only to the smallest instant granted to this thread's vehicles; at that instant the
/// vehicles with a grant pending answer it. Inbound datagrams (commands, parameters, GCS
/// traffic) are handled between steps as in [`step_loop`], so they are served at once and the
/// sim instant they act at is the one the clock is held at. Waiting blocks in `epoll_wait`, so
/// a grant is acted on as soon as it arrives.
fn lockstep_loop(
    mut slots: Vec<Slot>,
    mut inbox: Inbox,
    dt: f64,
    stop: Arc<AtomicBool>,
    progress: Arc<Progress>,
) -> Vec<Slot> {
    let mut k: u64 = 0;
    let mut watchdog = lockstep::Watchdog::default();
    let mut stepper = Stepper::default();
    let signing = any_signing(&slots);
    let faults = slots
        .iter()
        .any(|s| s.links.iter().any(|l| l.faults.is_some()));
    while !stop.load(Ordering::Relaxed) {
        let t = k as f64 * dt;
        let now = begin_iteration(&mut slots, &mut inbox, &mut None, signing, t);
        let target = slots
            .iter()
            .map(|s| s.grant.as_ref().map_or(0, |g| g.granted_steps(dt)))
            .min()
            .unwrap_or(0);
        if target > k {
            let n = (target - k).min(MAX_STEPS_PER_ITER as u64);
            for j in 0..n {
                stepper.step(&mut slots, (k + j) as f64 * dt, dt, now);
            }
            for s in &mut slots {
                s.flush(now);
            }
            k += n;
            progress
                .steps
                .fetch_add(n * slots.len() as u64, Ordering::Relaxed);
            progress
                .sim_us
                .store(((k as f64 * dt) * 1e6) as u64, Ordering::Relaxed);
            if k < target {
                continue;
            }
        }
        let t = k as f64 * dt;
        for s in &mut slots {
            s.lockstep_idle(t, now);
            if s.grant
                .as_ref()
                .is_some_and(|g| g.reply_due && g.granted_steps(dt) <= k)
            {
                s.lockstep_reply(t, lockstep::step_ms(k, dt), now);
            }
        }
        let last_grant = slots
            .iter()
            .filter_map(|s| s.grant.as_ref().and_then(|g| g.last_grant))
            .max();
        let held = watchdog.poll(last_grant, now);
        let text = held.message.map(|silent| {
            tracing::warn!(
                "sitl: lockstep: no clock grant from the controller for {:.1} s wall: {} vehicle(s) held at sim {t:.3} s (sim time does not run without it)",
                silent.as_secs_f64(),
                slots.len()
            );
            format!("Lockstep: no clock grant for {:.0} s, held at {t:.2} s", silent.as_secs_f64())
        });
        if held.heartbeat || text.is_some() {
            for s in &mut slots {
                s.lockstep_held(t, text.as_deref(), now);
            }
        }
        for s in &mut slots {
            // The answer goes out now; the GCS link's streams may share datagrams (its window).
            s.links[LINK_API].flush_now(now);
            s.links[LINK_GCS].flush(now);
        }
        // Delayed inbound frames (injected latency) are due at wall instants: look often.
        inbox.block(if faults {
            Duration::from_millis(1)
        } else {
            Duration::from_millis(50)
        });
    }
    finish(&mut slots, None);
    slots
}

/// Starts the fleet's threads; returns their join handles.
fn start_threads(
    slots: Vec<Slot>,
    rx: RxSockets,
    fleet: Option<(FleetShared, Arc<std::sync::Mutex<FleetRxShared>>)>,
    cfg: &FleetConfig,
    stop: &Arc<AtomicBool>,
    progress: &[Arc<Progress>],
) -> anyhow::Result<Running> {
    let threads = progress.len();
    let per_thread = slots.len().div_ceil(threads);
    let total = slots.len();
    // The fleet link's receive side of each thread (None without --fleet-link).
    let mut fleet_rx: Vec<Option<FleetRx>> = match fleet {
        Some((f, shared)) => {
            let (senders, receivers): (Vec<_>, Vec<_>) =
                (0..threads).map(|_| mpsc::channel()).unzip();
            receivers
                .into_iter()
                .enumerate()
                .map(|(me, inbox)| {
                    Some(FleetRx {
                        sock: f.sock.clone(),
                        batch: Box::new(proto::net::RecvBatch::new(RX_FLEET_BATCH, 65536)),
                        me,
                        per_thread: f.per_thread,
                        total,
                        forward: senders.clone(),
                        inbox,
                        tx: f.txs[me].clone(),
                        shared: shared.clone(),
                    })
                })
                .collect()
        }
        None => (0..threads).map(|_| None).collect(),
    };
    let mut inboxes = Vec::new();
    #[cfg(target_os = "linux")]
    let receivers = {
        drop(rx); // each thread reads its vehicles' own sockets
        for ti in 0..threads {
            // Same split as the threads below (a thread may get no vehicle).
            let chunk = &slots
                [(ti * per_thread).min(slots.len())..((ti + 1) * per_thread).min(slots.len())];
            let mut poll = proto::link::PollSet::new().context("epoll_create1")?;
            for (si, s) in chunk.iter().enumerate() {
                for (li, l) in s.links.iter().enumerate() {
                    if let Some(fd) = l.raw_fd() {
                        poll.add(fd, ((si as u64) << 1) | li as u64)
                            .context("epoll_ctl")?;
                    }
                }
            }
            inboxes.push(Inbox::Poll {
                poll,
                ready: Vec::new(),
                buf: Box::new(proto::net::RecvBatch::new(RX_BATCH, 65536)),
            });
        }
        Vec::new()
    };
    #[cfg(not(target_os = "linux"))]
    let receivers = {
        let mut senders = Vec::new();
        for _ in 0..threads {
            let (tx, rx) = mpsc::channel();
            senders.push(tx);
            inboxes.push(Inbox::Channel(rx));
        }
        spawn_receivers(rx, &senders, per_thread)?
    };
    let start = Instant::now();
    let mut handles = Vec::new();
    let mut slots = slots;
    for (ti, inbox) in inboxes.into_iter().enumerate() {
        let rest = slots.split_off(per_thread.min(slots.len()));
        let mine = std::mem::replace(&mut slots, rest);
        let (stop, prog) = (stop.clone(), progress[ti].clone());
        let (dt, k, coalesce, lockstep) = (cfg.dt, cfg.speedup, cfg.coalesce, cfg.lockstep);
        let fleet = fleet_rx[ti].take();
        handles.push(
            std::thread::Builder::new()
                .name(format!("step-{ti}"))
                .spawn(move || {
                    if lockstep {
                        lockstep_loop(mine, inbox, dt, stop, prog)
                    } else {
                        step_loop(mine, inbox, fleet, dt, k, coalesce, start, stop, prog)
                    }
                })?,
        );
    }
    Ok(Running {
        threads: handles,
        receivers,
    })
}

/// SIGINT/SIGTERM, installed before the READY lines (so a signal right after READY is handled).
struct Signals {
    #[cfg(unix)]
    int: tokio::signal::unix::Signal,
    #[cfg(unix)]
    term: tokio::signal::unix::Signal,
}

impl Signals {
    /// Must run inside the tokio runtime.
    fn install() -> std::io::Result<Signals> {
        #[cfg(unix)]
        {
            use tokio::signal::unix::{signal, SignalKind};
            Ok(Signals {
                int: signal(SignalKind::interrupt())?,
                term: signal(SignalKind::terminate())?,
            })
        }
        #[cfg(not(unix))]
        {
            Ok(Signals {})
        }
    }

    async fn wait(mut self) {
        #[cfg(unix)]
        {
            tokio::select! {
                _ = self.int.recv() => {}
                _ = self.term.recv() => {}
            }
        }
        #[cfg(not(unix))]
        {
            let _ = tokio::signal::ctrl_c().await;
        }
    }
}

fn run_fleet(cfg: &FleetConfig) -> anyhow::Result<ExitCode> {
    use std::io::Write;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("rx")
        .enable_all()
        .build()?;
    let _guard = rt.enter();
    let signals = Signals::install()?;
    let threads = auto_threads(cfg.threads, cfg.instances);
    let (slots, rx, fleet) = build_fleet(cfg, unix_now_us(), threads)?;
    let mut out = std::io::stdout().lock();
    for s in &slots {
        writeln!(
            out,
            "READY vehicle={} sysid={} api_bind={} api_remote={} gcs_bind={} gcs_remote={}{}",
            s.index,
            s.sysid,
            s.links[LINK_API].bind,
            s.links[LINK_API].default_remote,
            s.links[LINK_GCS].bind,
            s.links[LINK_GCS].default_remote,
            if s.links[LINK_API].is_fleet() {
                " api_link=fleet"
            } else {
                ""
            }
        )?;
    }
    out.flush()?;
    drop(out);
    let fleet_shared = Arc::new(std::sync::Mutex::new(FleetRxShared::default()));
    let fleet_txs: Vec<_> = fleet.as_ref().map(|f| f.txs.clone()).unwrap_or_default();
    if let Some(fl) = &cfg.fleet_link {
        tracing::info!(
            "sitl: fleet link on {} -> {} (datagrams up to {} bytes), the API links of all {} vehicles",
            fl.bind,
            fl.remote,
            fl.max_datagram,
            slots.len()
        );
    }
    // Each vehicle socket keeps the system default buffers: it holds at most a few datagrams
    // between two reads of its stepping thread (docs/performance.md, fleet I/O).
    if let Some(b) = slots
        .first()
        .and_then(|s| s.links[LINK_API].buffer_sizes().ok())
    {
        tracing::debug!(
            "sitl: socket buffers (getsockopt) receive {} send {} bytes",
            b.recv,
            b.send
        );
    }
    tracing::info!(
        "sitl: {} vehicle(s), {threads} stepping thread(s), physics {:.0} Hz, {}{}",
        slots.len(),
        1.0 / cfg.dt,
        if cfg.lockstep {
            "lockstep (clock granted by SYSTEM_TIME on the API link)".to_string()
        } else {
            format!("speed-up {}", cfg.speedup)
        },
        if cfg.signing.is_some() {
            ", MAVLink 2 signing on"
        } else {
            ""
        }
    );
    let stop = Arc::new(AtomicBool::new(false));
    let progress: Vec<Arc<Progress>> = (0..threads)
        .map(|_| Arc::new(Progress::default()))
        .collect();
    let running = start_threads(
        slots,
        rx,
        fleet.map(|f| (f, fleet_shared.clone())),
        cfg,
        &stop,
        &progress,
    )?;
    let wall0 = Instant::now();
    rt.block_on(signals.wait());
    stop.store(true, Ordering::Relaxed);
    running.join();
    let sim = progress
        .iter()
        .map(|p| p.sim_us.load(Ordering::Relaxed))
        .min()
        .unwrap_or(0) as f64
        * 1e-6;
    let wall = wall0.elapsed().as_secs_f64();
    let stalls: u64 = progress
        .iter()
        .map(|p| p.stalls.load(Ordering::Relaxed))
        .sum();
    let max_of = |f: fn(&Progress) -> &AtomicU64| {
        progress
            .iter()
            .map(|p| f(p).load(Ordering::Relaxed))
            .max()
            .unwrap_or(0) as f64
            * 1e-3
    };
    let (stall_max_ms, lag_max_ms) = (max_of(|p| &p.stall_max_us), max_of(|p| &p.lag_max_us));
    tracing::info!(
        "sitl: stopped after sim {sim:.2} s, wall {wall:.2} s (speed-up {:.3}); stepping iterations over {} ms apart: {stalls} (longest {stall_max_ms:.0} ms), largest lag behind real time {lag_max_ms:.0} ms sim",
        sim / wall.max(1e-9),
        STALL_REPORT.as_millis()
    );
    if cfg.fleet_link.is_some() {
        let (mut sent, mut errors) = (0, 0);
        for t in &fleet_txs {
            let t = lock(t);
            sent += t.datagrams_sent;
            errors += t.send_errors;
        }
        tracing::info!(
            "sitl: fleet link: received {}; sent {sent} datagrams ({errors} send errors)",
            lock(&fleet_shared).stats
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn bench(b: &cli::BenchArgs) -> anyhow::Result<ExitCode> {
    let counts = match b.validate() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("sitl bench: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    // The cpu columns count only the thread's on-CPU time (`proto::clock`): on a shared
    // machine they are the per-core figure, the wall-clock ones include time spent descheduled.
    let mut profiles = Vec::new();
    for p in b.profile.split(',') {
        match crate::core::Profile::parse(p.trim()) {
            Some(p) => profiles.push(p),
            None => {
                eprintln!("sitl bench: --profile {p}: expected ideal, vision or gnss");
                return Ok(ExitCode::from(2));
            }
        }
    }
    // Scalar (one vehicle at a time) and batch (four or eight at a time, SIMD) columns side by
    // side; the leading columns are the scalar step's. TILTSWARM_SIMD chooses the batch's path.
    let path = crate::core::batch::default_path();
    println!("profile  vehicles  steps  repeats  steps_per_s_median  ns_per_step_median  cpu_ns_per_step_median  cpu_steps_per_s  batch_cpu_ns_per_step  batch_cpu_steps_per_s  batch_speedup  simd");
    for (profile, n) in profiles
        .iter()
        .flat_map(|p| counts.iter().map(move |n| (*p, *n)))
    {
        let (steps, repeats) = (b.steps.max(1), b.repeats.max(1));
        let r = crate::core::bench::run_profile(n, steps, repeats, profile);
        let rb = crate::core::bench::run_profile_batch(n, steps, repeats, profile, path);
        // No figure where the clock is unavailable (None) or read nothing (0).
        let cpu = r.cpu_ns_per_step_median.filter(|c| *c > 0.0);
        let bcpu = rb.cpu_ns_per_step_median.filter(|c| *c > 0.0);
        let speedup = match (cpu, bcpu) {
            (Some(a), Some(b)) => format!("{:.2}", a / b),
            _ => "n/a".into(),
        };
        println!(
            "{:>7}  {:>8}  {:>5}  {:>7}  {:>18.0}  {:>18.1}  {:>22}  {:>15}  {:>21}  {:>21}  {:>13}  {}",
            profile.name(),
            r.vehicles,
            r.steps,
            repeats,
            r.steps_per_s_median,
            r.ns_per_step_median,
            cpu.map_or("n/a".into(), |c| format!("{c:.1}")),
            cpu.map_or("n/a".into(), |c| format!("{:.0}", 1e9 / c)),
            bcpu.map_or("n/a".into(), |c| format!("{c:.1}")),
            bcpu.map_or("n/a".into(), |c| format!("{:.0}", 1e9 / c)),
            speedup,
            path.name(),
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Indices of the bench-fleet sinks to read now.
#[cfg(target_os = "linux")]
fn sink_ready(poll: &mut proto::link::PollSet, _n: usize) -> Vec<usize> {
    let mut ready = Vec::new();
    for _ in 0..16 {
        match poll.wait(&mut ready, 5) {
            Ok(k) if k == proto::link::PollSet::BATCH => {}
            _ => break,
        }
    }
    ready.into_iter().map(|t| t as usize).collect()
}

#[cfg(not(target_os = "linux"))]
fn sink_ready(_poll: &mut (), n: usize) -> Vec<usize> {
    (0..n).collect()
}

/// Fleet benchmark: for each N, run the fleet over loopback UDP with only LOCAL_POSITION_NED and
/// ATTITUDE at 50 Hz on the API link (received and counted by a sink socket), and report the
/// achieved speed-up; the answer is the largest N with speed-up >= 0.99.
fn bench_fleet(b: &cli::BenchFleetArgs) -> anyhow::Result<ExitCode> {
    let counts = match b.validate() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("sitl bench-fleet: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("rx")
        .enable_all()
        .build()?;
    let _guard = rt.enter();
    println!("vehicles  threads  wall_s  sim_s  speed_up  api_msgs_per_s  ack_ms_median  ack_ms_max  acks_lost  held");
    let mut best = 0;
    // Each size gets its own port range: sockets of the previous size may still be closing.
    let mut base = usize::from(b.port_base);
    for n in counts {
        let bind_base = base as u16;
        let sink_base = base + n;
        let gcs_sink = (base + 3 * n) as u16;
        let gcs_bind = (base + 2 * n) as u16;
        base += 3 * n + 1;
        if base > 65535 {
            eprintln!("sitl bench-fleet: --port-base too high for {n} vehicles");
            return Ok(ExitCode::from(2));
        }
        let sinks: Vec<UdpSocket> = (0..n)
            .map(|i| bind("127.0.0.1", (sink_base + i) as u16))
            .collect::<Result<_, _>>()?;
        let args = cli::RunArgs {
            instances: n,
            speedup: 1.0,
            rate_hz: 1000.0,
            spawn: "grid".into(),
            params: None,
            tlog: None,
            ulog: b.ulog.clone(),
            ulog_rate_hz: 50.0,
            gcs: format!("127.0.0.1:{gcs_sink}"),
            api_base: format!("127.0.0.1:{sink_base}"),
            bind_base,
            gcs_bind_base: gcs_bind,
            home: "47.397742,8.545594,488.0".into(),
            threads: b.threads,
            coalesce_ms: None,
            bind_host: "127.0.0.1".into(),
            signing_key: None,
            signing_accept_unsigned: false,
            require_signing: false,
            signing_unsigned_link: None,
            api_loss: None,
            api_latency: None,
            api_jitter: None,
            gcs_loss: None,
            gcs_latency: None,
            gcs_jitter: None,
            fault_seed: None,
            profile: Some(b.profile.clone()),
            lockstep: false,
            fleet_link: None,
            fleet_remote: "127.0.0.1:14540".into(),
            fleet_max_datagram: proto::fleet_link::DEFAULT_MAX_DATAGRAM,
        };
        let cfg = args.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
        let threads = auto_threads(b.threads, n);
        let (mut slots, rx, _) = build_fleet(&cfg, unix_now_us(), threads)?;
        for s in &mut slots {
            // Only the two 50 Hz streams on the API link, nothing on the GCS link.
            for link in [LINK_API, LINK_GCS] {
                if let Some(sch) = s.ap.scheduler_mut(link) {
                    *sch = crate::autopilot::RateScheduler::silent(0.0);
                    if link == LINK_API {
                        let _ = sch.set_interval_us(0.0, 32, 20_000);
                        let _ = sch.set_interval_us(0.0, 30, 20_000);
                    }
                }
            }
        }
        let stop = Arc::new(AtomicBool::new(false));
        let progress: Vec<Arc<Progress>> = (0..threads)
            .map(|_| Arc::new(Progress::default()))
            .collect();
        #[cfg(target_os = "linux")]
        let mut sink_poll = {
            use std::os::fd::AsRawFd;
            let mut p = proto::link::PollSet::new().context("epoll_create1")?;
            for (i, s) in sinks.iter().enumerate() {
                p.add(s.as_raw_fd(), i as u64).context("epoll_ctl")?;
            }
            p
        };
        #[cfg(not(target_os = "linux"))]
        let mut sink_poll = ();
        let running = start_threads(slots, rx, None, &cfg, &stop, &progress)?;
        let wall0 = Instant::now();
        let mut received = 0u64;
        let mut buf = vec![0u8; 65536];
        // COMMAND_ACK round trips (wall): a GET_MESSAGE_INTERVAL to one vehicle every 250 ms.
        let mut enc = proto::wire::Encoder::new(255, 190);
        let mut pending: Option<(usize, Instant)> = None;
        let mut next_cmd = wall0 + Duration::from_millis(500);
        let mut ack_ms: Vec<f64> = Vec::new();
        let mut lost_acks = 0usize;
        let mut frames = Vec::new();
        let mut stats = proto::wire::RxStats::default();
        while wall0.elapsed().as_secs_f64() < b.seconds {
            let now = Instant::now();
            if now >= next_cmd {
                if pending.is_some() {
                    lost_acks += 1;
                }
                let target = (ack_ms.len() + lost_acks) * 7919 % n;
                let mut out = Vec::new();
                enc.encode(
                    &proto::wire::Outbound::CommandLong {
                        target: proto::types::Target {
                            system: proto::vehicle_sysid(target),
                            component: 1,
                        },
                        command: proto::wire::ids::cmd::GET_MESSAGE_INTERVAL,
                        confirmation: 0,
                        params: [32.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                    },
                    &mut out,
                );
                let _ = sinks[target].send_to(
                    &out,
                    ("127.0.0.1", (usize::from(bind_base) + target) as u16),
                );
                pending = Some((target, now));
                next_cmd = now + Duration::from_millis(250);
            }
            // Only the sinks with a datagram waiting (Linux: one epoll_wait, then a 1 ms pause
            // so they batch up; elsewhere every sink is tried), so the reader's own cost does
            // not grow with N and steal the stepping threads' cores.
            let mut any = false;
            let ready: Vec<usize> = sink_ready(&mut sink_poll, sinks.len());
            for i in ready {
                let s = &sinks[i];
                while let Ok((len, _)) = s.recv_from(&mut buf) {
                    frames.clear();
                    proto::wire::parse_datagram(&buf[..len], &mut frames, &mut stats);
                    received += frames.len() as u64;
                    if let Some((t, sent)) = pending {
                        if t == i && frames.iter().any(|f| f.msg_id() == 77) {
                            ack_ms.push(sent.elapsed().as_secs_f64() * 1e3);
                            pending = None;
                        }
                    }
                    any = true;
                }
            }
            if !any || cfg!(target_os = "linux") {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        ack_ms.sort_by(f64::total_cmp);
        let ack_max = ack_ms.last().copied().unwrap_or(f64::NAN);
        let ack_med = ack_ms.get(ack_ms.len() / 2).copied().unwrap_or(f64::NAN);
        stop.store(true, Ordering::Relaxed);
        running.join();
        // Sim time is read after the threads stopped, so wall time is taken at the same point.
        let wall = wall0.elapsed().as_secs_f64();
        // Let the runtime drop the aborted receive tasks (and close their sockets).
        rt.block_on(tokio::time::sleep(Duration::from_millis(20)));
        let sim = progress
            .iter()
            .map(|p| p.sim_us.load(Ordering::Relaxed))
            .min()
            .unwrap_or(0) as f64
            * 1e-6;
        let k = sim / wall;
        let held = k >= 0.99;
        if held {
            best = n;
        }
        println!(
            "{n:>8}  {threads:>7}  {wall:>6.2}  {sim:>5.2}  {k:>8.3}  {:>14.0}  {ack_med:>13.2}  {ack_max:>10.2}  {lost_acks:>9}  {}",
            received as f64 / wall,
            if held { "yes" } else { "no" }
        );
    }
    println!("largest fleet held at real time: {best}");
    Ok(ExitCode::SUCCESS)
}
