//! The passive MAVLink listener: one UDP socket, one receive thread, every frame heard handed to
//! a sink. Both passive views sit on it: [`crate::fleet::Monitor`] (the runner's and the agents'
//! view of every vehicle on the GCS port) and `offboard monitor` ([`crate::monitor`]'s model and
//! TUI). It parses and counts; what a frame means is the sink's business (both fold telemetry
//! through [`crate::telemetry::TelemetryFold`]). docs/architecture.md shows where it sits.
//!
//! The thread reads with `recvmmsg` ([`proto::net::RecvBatch`]): one socket takes the whole
//! fleet's GCS telemetry (~50,000 datagrams/s at 500 vehicles), so many datagrams per wake-up
//! and one sink lock per batch, not per frame.

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use proto::{ControllerKind, Encoder, Endpoint, Frame, FrameParser, Outbound, RxStats};

/// Where the listener's 1 Hz GCS heartbeat goes (a vehicle streams its GCS link to whoever
/// sends it a heartbeat, DESIGN §2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeartbeatTo {
    /// The endpoint's remote (udpout) and every peer heard in the last
    /// [`proto::link::PEER_TIMEOUT`] (at most [`proto::link::MAX_PEERS`]).
    HeardPeers,
    /// The endpoint's remote only; a listen endpoint sends nothing.
    RemoteOnly,
}

/// What to bind and how to behave.
#[derive(Debug, Clone, Copy)]
pub struct ListenerConfig {
    /// Listen: bind there; connect: bind an ephemeral port and heartbeat the remote.
    pub endpoint: Endpoint,
    /// Receive buffer to ask the kernel for, bytes (`None`: keep the system default). Linux
    /// caps the request at net.core.rmem_max (docs/performance.md).
    pub rcvbuf: Option<usize>,
    /// Heartbeat destinations.
    pub heartbeat: HeartbeatTo,
    /// Datagrams per `recvmmsg` (clamped by [`proto::net::RecvBatch::new`]).
    pub batch: usize,
}

impl ListenerConfig {
    /// `endpoint` with the system's receive buffer, heartbeats to heard peers, 32 per batch.
    pub fn new(endpoint: Endpoint) -> ListenerConfig {
        ListenerConfig {
            endpoint,
            rcvbuf: None,
            heartbeat: HeartbeatTo::HeardPeers,
            batch: 32,
        }
    }
}

/// How often the listener sends its GCS heartbeat.
const HEARTBEAT_PERIOD: Duration = Duration::from_secs(1);
/// The receive wait's timeout: the longest a stop request or a due heartbeat waits.
const WAIT: Duration = Duration::from_millis(100);
/// Below this granted size (getsockopt's figure) a sized buffer is warned about: ~3,000
/// datagrams, 60 ms of a 500-vehicle fleet's GCS telemetry.
const RCVBUF_MIN: usize = 4 << 20;

/// A running listener; dropping it stops the thread (within 100 ms, its receive timeout) and
/// closes the socket.
#[derive(Debug)]
pub struct Listener {
    local: SocketAddr,
    start: Instant,
    stats: Arc<Mutex<RxStats>>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // Sinks and counters are plain data; a panic mid-update cannot leave them unusable.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Listener {
    /// Binds `config.endpoint` and starts the receive thread. For every frame parsed from a
    /// datagram from `peer`, `sink(&mut state, peer, &frame, now_s)` runs, with `state`
    /// locked once per received batch; `now_s` is seconds since this call ([`Listener::now_s`]).
    ///
    /// # Errors
    /// The bind error (the caller names `config.endpoint.bind_addr()`), or a socket option or
    /// thread spawn failure.
    pub fn start<T, F>(config: ListenerConfig, state: Arc<Mutex<T>>, sink: F) -> io::Result<Self>
    where
        T: Send + 'static,
        F: FnMut(&mut T, SocketAddr, &Frame, f64) + Send + 'static,
    {
        let sock = UdpSocket::bind(config.endpoint.bind_addr())?;
        sock.set_read_timeout(Some(WAIT))?;
        if let Some(bytes) = config.rcvbuf.filter(|&b| b > 0) {
            size_receive_buffer(&sock, bytes);
        }
        let local = sock.local_addr()?;
        let start = Instant::now();
        let stats: Arc<Mutex<RxStats>> = Arc::default();
        let stop = Arc::new(AtomicBool::new(false));
        let handle = {
            let (stats, stop) = (stats.clone(), stop.clone());
            std::thread::Builder::new()
                .name("listener-rx".into())
                .spawn(move || receive_loop(&sock, config, start, &stats, &stop, &state, sink))?
        };
        Ok(Listener {
            local,
            start,
            stats,
            stop,
            handle: Some(handle),
        })
    }

    /// The bound address.
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// Seconds since [`Listener::start`] (the time base handed to the sink).
    pub fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// The instant [`Listener::now_s`] counts from.
    pub fn started(&self) -> Instant {
        self.start
    }

    /// Parser counters of the socket (all peers together), as of the last batch.
    pub fn rx_stats(&self) -> RxStats {
        *lock(&self.stats)
    }
}

impl Drop for Listener {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            // Joined so the port is free when the listener is gone (a new one may rebind it).
            let _ = h.join();
        }
    }
}

/// Peers heard recently, bounded as [`proto::UdpLink`]'s table is (a flood of spoofed sources
/// cannot grow it; a full table evicts the least recently heard).
#[derive(Debug, Default)]
struct Peers(Vec<(SocketAddr, Instant)>);

impl Peers {
    fn note(&mut self, from: SocketAddr, now: Instant) {
        if let Some(p) = self.0.iter_mut().find(|p| p.0 == from) {
            p.1 = now;
            return;
        }
        self.0
            .retain(|p| now.duration_since(p.1) < proto::link::PEER_TIMEOUT);
        if self.0.len() >= proto::link::MAX_PEERS {
            if let Some(oldest) = (0..self.0.len()).min_by_key(|&i| self.0[i].1) {
                self.0.swap_remove(oldest);
            }
        }
        self.0.push((from, now));
    }
}

fn receive_loop<T, F>(
    sock: &UdpSocket,
    config: ListenerConfig,
    start: Instant,
    stats: &Mutex<RxStats>,
    stop: &AtomicBool,
    state: &Mutex<T>,
    mut sink: F,
) where
    F: FnMut(&mut T, SocketAddr, &Frame, f64),
{
    let mut batch = proto::net::RecvBatch::new(config.batch, proto::link::MAX_DATAGRAM);
    let mut parser = FrameParser::new();
    let mut frames = Vec::new();
    let mut enc = Encoder::new(255, 190);
    let mut hb = Vec::new();
    let mut next_hb = Instant::now();
    let remote = config.endpoint.remote();
    let mut peers = Peers::default();
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if now >= next_hb {
            hb.clear();
            enc.encode(&Outbound::ControllerHeartbeat(ControllerKind::Gcs), &mut hb);
            send_heartbeat(sock, &hb, remote, config.heartbeat, &peers, now);
            next_hb += HEARTBEAT_PERIOD;
            if next_hb < now {
                // Late by more than a period (a stalled thread): no burst of catch-up beats.
                next_hb = now + HEARTBEAT_PERIOD;
            }
        }
        match batch.recv_wait(sock) {
            Ok(0) => continue, // read timeout
            Ok(_) => {}
            // ICMP "port unreachable" after a heartbeat nobody took: keep listening.
            Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => continue,
            Err(e) => {
                tracing::warn!("listener on {:?}: receive failed: {e}", sock.local_addr());
                break;
            }
        }
        let now_s = start.elapsed().as_secs_f64();
        if config.heartbeat == HeartbeatTo::HeardPeers {
            let now = Instant::now();
            for (_, peer) in batch.iter() {
                peers.note(peer, now);
            }
        }
        let mut st = lock(state);
        for (d, peer) in batch.iter() {
            frames.clear();
            parser.parse(d, &mut frames);
            for f in &frames {
                sink(&mut st, peer, f, now_s);
            }
        }
        drop(st);
        *lock(stats) = parser.stats;
    }
}

fn send_heartbeat(
    sock: &UdpSocket,
    hb: &[u8],
    remote: Option<SocketAddr>,
    to: HeartbeatTo,
    peers: &Peers,
    now: Instant,
) {
    let mut dest: Vec<(&[u8], SocketAddr)> = remote.map(|r| (hb, r)).into_iter().collect();
    if to == HeartbeatTo::HeardPeers {
        dest.extend(
            peers
                .0
                .iter()
                .filter(|p| Some(p.0) != remote)
                .filter(|p| now.duration_since(p.1) < proto::link::PEER_TIMEOUT)
                .map(|p| (hb, p.0)),
        );
    }
    // Per-destination errors (nobody listening yet) are ignored, as for any UDP stream.
    let _ = proto::net::send_batch(sock, &dest);
}

/// Asks for `bytes` of receive buffer and logs what the kernel granted (it caps the request at
/// net.core.rmem_max; docs/performance.md says how to raise it).
fn size_receive_buffer(sock: &UdpSocket, bytes: usize) {
    match proto::net::set_buffer_sizes(sock, Some(bytes), None) {
        // Linux reports twice the usable size it grants.
        Ok(b) if b.recv > 0 && b.recv < RCVBUF_MIN.min(2 * bytes) => tracing::warn!(
            "offboard monitor: receive buffer {} bytes (asked {bytes}; capped by net.core.rmem_max = {}): a large fleet may lose telemetry; see docs/performance.md",
            b.recv,
            std::fs::read_to_string("/proc/sys/net/core/rmem_max")
                .map_or_else(|_| "?".to_string(), |s| s.trim().to_string())
        ),
        Ok(b) => tracing::info!("offboard monitor: receive buffer {} bytes", b.recv),
        Err(e) => tracing::warn!("offboard monitor: cannot size the receive buffer: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn heartbeat_bytes(sysid: u8) -> Vec<u8> {
        let mut out = Vec::new();
        Encoder::new(sysid, 1).encode(
            &Outbound::ControllerHeartbeat(ControllerKind::Gcs),
            &mut out,
        );
        out
    }

    /// Frames reach the sink with their sender, and a listener heartbeats the peer it heard
    /// (HeardPeers) but not with RemoteOnly on a listen endpoint.
    #[test]
    fn frames_reach_the_sink_and_heartbeats_follow_the_policy() {
        for policy in [HeartbeatTo::HeardPeers, HeartbeatTo::RemoteOnly] {
            let mut cfg = ListenerConfig::new(Endpoint::Listen("127.0.0.1:0".parse().unwrap()));
            cfg.heartbeat = policy;
            let seen: Arc<Mutex<Vec<(SocketAddr, u8)>>> = Arc::default();
            let l = Listener::start(cfg, seen.clone(), |v, peer, f, _| {
                v.push((peer, f.header.sysid))
            })
            .unwrap();
            let peer = UdpSocket::bind("127.0.0.1:0").unwrap();
            peer.set_read_timeout(Some(Duration::from_millis(2500)))
                .unwrap();
            peer.send_to(&heartbeat_bytes(7), l.local_addr()).unwrap();
            let mut buf = [0u8; 300];
            // The next beat is at most a second away (plus slack for a loaded machine); the peer is
            // in the table by then.
            let got = peer.recv_from(&mut buf).is_ok();
            assert_eq!(got, policy == HeartbeatTo::HeardPeers, "{policy:?}");
            assert_eq!(&*lock(&seen), &[(peer.local_addr().unwrap(), 7)]);
            assert_eq!(l.rx_stats().frames_ok, 1);
        }
    }

    /// A connect endpoint heartbeats its remote at once, before hearing anything.
    #[test]
    fn connect_endpoint_heartbeats_the_remote() {
        let remote = UdpSocket::bind("127.0.0.1:0").unwrap();
        remote
            .set_read_timeout(Some(Duration::from_secs(2)))
            .unwrap();
        let mut cfg = ListenerConfig::new(Endpoint::Connect(remote.local_addr().unwrap()));
        cfg.heartbeat = HeartbeatTo::RemoteOnly;
        let l = Listener::start(cfg, Arc::new(Mutex::new(())), |_, _, _, _| {}).unwrap();
        let mut buf = [0u8; 300];
        let (n, from) = remote.recv_from(&mut buf).unwrap();
        assert_eq!(from.port(), l.local_addr().port());
        let mut frames = Vec::new();
        FrameParser::new().parse(&buf[..n], &mut frames);
        assert_eq!(frames.len(), 1);
        assert_eq!(frames[0].header.sysid, 255);
    }
}
