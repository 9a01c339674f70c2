//! One MAVLink UDP link of one vehicle: a bound socket, its default remote, the peers that sent
//! a valid frame in the last 5 s (at most [`MAX_PEERS`]), a per-link encoder (own sequence numbers), and a send buffer that coalesces the
//! frames of one stepping iteration into datagrams of at most [`MAX_DATAGRAM`] bytes (MAVSDK reads
//! 2 KiB per datagram; pymavlink and QGC parse several frames per datagram).

use proto::wire::{Encoder, Outbound};
use std::net::{SocketAddr, UdpSocket};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Largest datagram sent (bytes).
pub const MAX_DATAGRAM: usize = 1400;
/// A peer gets the link's stream while it was heard within this window (DESIGN.md §2).
pub const PEER_TIMEOUT: Duration = Duration::from_secs(5);
/// Most peers a link streams to besides its default remote. PX4 serves one partner per link; a
/// bench user here may have QGC, MAVProxy, a pymavlink script, MAVSDK and `offboard monitor` on
/// one link at once, so eight leave room for that while bounding what one vehicle sends to
/// addresses it did not choose to nine times its own stream (the least recently heard peer is
/// evicted first; the default remote is not a peer and is never evicted).
pub const MAX_PEERS: usize = 8;
/// Stream frames wait at most this long (wall) for the link's next frames before they are sent,
/// so streams of the same rate whose phases differ by less (e.g. LOCAL_POSITION_NED and ATTITUDE
/// enabled by two SET_MESSAGE_INTERVAL a round trip apart) share one datagram instead of two. A
/// loopback datagram costs its sender and receiver several µs of kernel time each, more than
/// everything else a vehicle does per message, so this halves the cost of a 1,000-vehicle
/// fleet's telemetry. Replies (COMMAND_ACK, PARAM_VALUE, STATUSTEXT, ...) are never held.
pub const STREAM_COALESCE: Duration = Duration::from_millis(10);

/// Fleets of at least this many vehicles coalesce by default ([`STREAM_COALESCE`]); smaller ones
/// send each stepping iteration's frames at its end (no added telemetry latency).
pub const COALESCE_FROM_VEHICLES: usize = 100;

/// A vehicle's `.tlog` ([`proto::TlogWriter`]: one record per frame, signatures stripped,
/// SETUP_SIGNING never written), counting write errors instead of stopping the flight.
#[derive(Debug)]
pub struct Tlog {
    w: proto::TlogWriter,
    /// Write errors so far.
    pub errors: u64,
}

impl Tlog {
    /// # Errors
    /// The file cannot be created.
    pub fn create(path: &std::path::Path) -> std::io::Result<Tlog> {
        Ok(Tlog {
            w: proto::TlogWriter::create(path)?,
            errors: 0,
        })
    }

    /// Writes each MAVLink frame in `bytes` as its own record.
    pub fn write_frames(&mut self, unix_us: u64, bytes: &[u8]) {
        if self.w.write_frames(unix_us, bytes).is_err() {
            self.errors += 1;
        }
    }

    /// Flushes the file (a failure is counted in `errors`).
    pub fn flush(&mut self) {
        if self.w.flush().is_err() {
            self.errors += 1;
        }
    }
}

/// The sending half of a stepping thread's share of the fleet link (docs/fleet-link.md): the
/// shared fleet socket and one [`proto::fleet_link::Packer`] per destination. Each vehicle's
/// link appends what it would have sent as a datagram as one record; full datagrams leave at
/// once, the rest at [`FleetTx::flush`] (the end of every stepping iteration).
#[derive(Debug)]
pub struct FleetTx {
    sock: Arc<UdpSocket>,
    max: usize,
    packers: Vec<(SocketAddr, proto::fleet_link::Packer)>,
    /// Fleet datagrams sent.
    pub datagrams_sent: u64,
    /// Fleet datagrams whose `send_to` failed.
    pub send_errors: u64,
}

impl FleetTx {
    /// Sends on `sock` in datagrams of at most `max` bytes.
    ///
    /// # Errors
    /// `max` is outside the sizes [`proto::fleet_link::Packer::new`] accepts.
    pub fn new(sock: Arc<UdpSocket>, max: usize) -> Result<FleetTx, proto::fleet_link::PackError> {
        proto::fleet_link::Packer::new(max)?;
        Ok(FleetTx {
            sock,
            max,
            packers: Vec::new(),
            datagrams_sent: 0,
            send_errors: 0,
        })
    }

    /// The longest record payload (what a vehicle's link may put in one record).
    pub fn max_payload(&self) -> usize {
        self.max - proto::fleet_link::HEADER_LEN - proto::fleet_link::RECORD_HEADER_LEN
    }

    /// Appends vehicle `index`'s `payload` for `to`, sending the datagram for `to` first if it
    /// is full.
    pub fn push(&mut self, to: SocketAddr, index: u32, payload: &[u8]) {
        let k = match self.packers.iter().position(|(a, _)| *a == to) {
            Some(k) => k,
            None => {
                let Ok(p) = proto::fleet_link::Packer::new(self.max) else {
                    return; // the size was checked in FleetTx::new
                };
                self.packers.push((to, p));
                self.packers.len() - 1
            }
        };
        let (sock, sent, errors) = (&self.sock, &mut self.datagrams_sent, &mut self.send_errors);
        let mut send = |d: &[u8]| {
            *sent += 1;
            if sock.send_to(d, to).is_err() {
                *errors += 1;
            }
        };
        if self.packers[k].1.push(index, payload, &mut send).is_err() {
            // Longer than a record: the links cut their datagrams to max_payload, so only a
            // single frame longer than that (none: MIN_DATAGRAM holds the largest) gets here.
            *errors += 1;
        }
    }

    /// Sends every partly filled datagram; forgets destinations that had nothing to send.
    pub fn flush(&mut self) {
        let (sock, sent, errors) = (&self.sock, &mut self.datagrams_sent, &mut self.send_errors);
        self.packers.retain_mut(|(to, p)| {
            if p.pending() == 0 {
                return false;
            }
            p.flush(&mut |d: &[u8]| {
                *sent += 1;
                if sock.send_to(d, *to).is_err() {
                    *errors += 1;
                }
            });
            true
        });
    }
}

/// A vehicle's link on the fleet link: its instance index and its thread's [`FleetTx`].
#[derive(Debug, Clone)]
pub struct FleetPort {
    /// The vehicle's instance index (the record key).
    pub index: u32,
    /// The stepping thread's sending half (locked only by that thread).
    pub tx: Arc<Mutex<FleetTx>>,
}

/// How a link's datagrams travel.
#[derive(Debug)]
enum Transport {
    /// Its own UDP socket (PX4's per-vehicle ports).
    Socket(UdpSocket),
    /// Records on the fleet link.
    Fleet(FleetPort),
}

impl Transport {
    /// Sends `data` to `to` (a fleet record is queued in its thread's [`FleetTx`]); false if
    /// the send failed.
    fn transmit(&self, data: &[u8], to: SocketAddr) -> bool {
        match self {
            Transport::Socket(s) => s.send_to(data, to).is_ok(),
            Transport::Fleet(p) => {
                lock(&p.tx).push(to, p.index, data);
                true
            }
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // Plain buffers and counters: a panic while holding the lock leaves nothing inconsistent.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// A vehicle's link.
#[derive(Debug)]
pub struct Link {
    sock: Transport,
    /// Largest datagram (or fleet-link record payload) this link sends.
    max_datagram: usize,
    /// Local address of the socket.
    pub bind: SocketAddr,
    /// Where the link's telemetry goes besides the peers heard.
    pub default_remote: SocketAddr,
    peers: Vec<(SocketAddr, Instant)>,
    /// Peers admitted (a new address that sent a valid frame) and evicted to keep [`MAX_PEERS`].
    pub peers_admitted: u64,
    /// Peers evicted to keep [`MAX_PEERS`].
    pub peers_evicted: u64,
    out: Vec<u8>,
    /// When the oldest frame in `out` was queued, and whether `out` holds a reply (not held).
    pending_since: Option<Instant>,
    /// How long a stream frame may wait for the link's next frames (0 = never held).
    coalesce: Duration,
    urgent: bool,
    /// Sender: sysid/compid, sequence numbers, optional signing.
    pub encoder: Encoder,
    /// Receiver: framing, per-sender sequence gaps (drop_rate_comm), optional signing policy.
    pub parser: proto::wire::FrameParser,
    /// `send_to` failures.
    pub send_errors: u64,
    /// Datagrams sent.
    pub datagrams_sent: u64,
    /// Injected loss/latency/jitter (runtime::faults), both directions; `None` = a clean link.
    pub faults: Option<super::faults::LinkFaults>,
}

impl Link {
    /// A link on the bound socket `sock` sending to `default_remote` as vehicle `sysid`.
    pub fn new(sock: UdpSocket, default_remote: SocketAddr, sysid: u8) -> std::io::Result<Link> {
        let bind = sock.local_addr()?;
        Ok(Link::with_transport(
            Transport::Socket(sock),
            MAX_DATAGRAM,
            bind,
            default_remote,
            sysid,
        ))
    }

    /// A link carried by the fleet link as vehicle `port.index` (`bind` = the fleet socket's
    /// address, for the READY line), sending to `default_remote` as vehicle `sysid`.
    pub fn new_fleet(
        port: FleetPort,
        bind: SocketAddr,
        default_remote: SocketAddr,
        sysid: u8,
    ) -> Link {
        let max = lock(&port.tx).max_payload().min(MAX_DATAGRAM);
        Link::with_transport(Transport::Fleet(port), max, bind, default_remote, sysid)
    }

    fn with_transport(
        sock: Transport,
        max_datagram: usize,
        bind: SocketAddr,
        default_remote: SocketAddr,
        sysid: u8,
    ) -> Link {
        Link {
            sock,
            max_datagram,
            bind,
            default_remote,
            peers: Vec::new(),
            peers_admitted: 0,
            peers_evicted: 0,
            out: Vec::with_capacity(2 * MAX_DATAGRAM),
            pending_since: None,
            coalesce: STREAM_COALESCE,
            urgent: false,
            encoder: Encoder::new(sysid, proto::wire::AUTOPILOT_COMPID),
            parser: proto::wire::FrameParser::new(),
            send_errors: 0,
            datagrams_sent: 0,
            faults: None,
        }
    }

    /// Whether this link travels on the fleet link.
    pub fn is_fleet(&self) -> bool {
        matches!(self.sock, Transport::Fleet(_))
    }

    /// MAVLink 2 signing on this link: sign every outgoing frame with `link_id`, and verify
    /// incoming frames (unsigned ones accepted only with `accept_unsigned`, besides PX4's list).
    pub fn enable_signing(
        &mut self,
        key: proto::SigningKey,
        link_id: u8,
        accept_unsigned: bool,
        unix_us: u64,
    ) {
        let ts = proto::signing_timestamp(unix_us);
        self.encoder
            .set_signer(Some(proto::Signer::new(key.clone(), link_id, ts)));
        self.parser
            .set_verifier(Some(proto::Verifier::new(key, accept_unsigned)));
        self.set_wall_clock(unix_us);
    }

    /// Wall clock for signature timestamps and replay checks (only used when signing).
    pub fn set_wall_clock(&mut self, unix_us: u64) {
        if self.encoder.signer().is_some() {
            self.encoder.set_time_unix_usec(unix_us);
            self.parser.set_time_unix_usec(unix_us);
        }
    }

    /// Non-blocking receive of one datagram; `Ok(None)` when none is waiting.
    ///
    /// # Errors
    /// The socket error (e.g. ECONNREFUSED after an earlier send to a closed port).
    pub fn try_recv(&self, buf: &mut [u8]) -> std::io::Result<Option<(usize, SocketAddr)>> {
        let Transport::Socket(sock) = &self.sock else {
            return Ok(None);
        };
        match sock.recv_from(buf) {
            Ok(r) => Ok(Some(r)),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(None),
            Err(e) => Err(e),
        }
    }

    /// Non-blocking receive of the waiting datagrams into `batch` (up to its capacity, one
    /// `recvmmsg` on Linux); 0 when none is waiting.
    ///
    /// # Errors
    /// As [`Link::try_recv`].
    pub fn recv_batch(&self, batch: &mut proto::net::RecvBatch) -> std::io::Result<usize> {
        match &self.sock {
            Transport::Socket(s) => batch.recv(s),
            Transport::Fleet(_) => Ok(0),
        }
    }

    /// The kernel buffer sizes of the socket (getsockopt's figures), for the start-up log.
    ///
    /// # Errors
    /// getsockopt failed.
    pub fn buffer_sizes(&self) -> std::io::Result<proto::net::BufferSizes> {
        match &self.sock {
            Transport::Socket(s) => proto::net::set_buffer_sizes(s, None, None),
            Transport::Fleet(p) => proto::net::set_buffer_sizes(&lock(&p.tx).sock, None, None),
        }
    }

    /// The socket's descriptor, for a [`proto::link::PollSet`] (None on the fleet link: its
    /// thread reads the fleet socket instead).
    #[cfg(unix)]
    pub fn raw_fd(&self) -> Option<std::os::fd::RawFd> {
        use std::os::fd::AsRawFd;
        match &self.sock {
            Transport::Socket(s) => Some(s.as_raw_fd()),
            Transport::Fleet(_) => None,
        }
    }

    /// Sets the coalescing window (see [`Link::push_stream`]); `Duration::ZERO` disables holding.
    pub fn set_coalesce(&mut self, window: Duration) {
        self.coalesce = window;
    }

    /// Records that `from` sent a valid frame (CRC passed, and its signature where the link
    /// requires one: the caller decides, see [`Link::admits`]): it joins the destinations for
    /// [`PEER_TIMEOUT`]. A full table evicts its least recently heard peer.
    pub fn heard(&mut self, from: SocketAddr, now: Instant) {
        if from == self.default_remote {
            return;
        }
        // `peers` is kept in the order last heard (oldest first), so frames handled in one
        // stepping iteration (one `now`) are still told apart by arrival.
        if let Some(i) = self.peers.iter().position(|(a, _)| *a == from) {
            self.peers.remove(i);
            self.peers.push((from, now));
            return;
        }
        self.peers
            .retain(|(_, t)| now.duration_since(*t) <= PEER_TIMEOUT);
        if self.peers.len() >= MAX_PEERS {
            self.peers.remove(0);
            self.peers_evicted += 1;
        }
        self.peers.push((from, now));
        self.peers_admitted += 1;
    }

    /// Whether `frame` (already through the parser: CRC and signing policy passed) earns its
    /// sender the stream. On a link that requires signing, only a signed frame does: the
    /// unsigned HEARTBEAT that PX4's allow-list lets through proves nothing about the sender.
    pub fn admits(&self, frame: &proto::wire::Frame) -> bool {
        let signing_required = self.parser.verifier().is_some_and(|v| !v.accept_unsigned);
        !signing_required || frame.header.signed()
    }

    /// Live peers (not counting the default remote).
    pub fn peer_count(&self, now: Instant) -> usize {
        self.peers
            .iter()
            .filter(|(_, t)| now.duration_since(*t) <= PEER_TIMEOUT)
            .count()
    }

    /// Encodes reply `msg` into the pending datagram (and the tlog), sending first if it would
    /// overflow; the next [`Link::flush`] sends it.
    pub fn push(&mut self, msg: &Outbound, tlog: Option<&mut Tlog>, unix_us: u64, now: Instant) {
        self.push_stream(msg, tlog, unix_us, now);
        self.urgent = true;
    }

    /// As [`Link::push`] for a periodic stream frame: [`Link::flush`] may hold it for up to
    /// the link's coalescing window ([`STREAM_COALESCE`] unless set) so that the link's next frames share its datagram.
    pub fn push_stream(
        &mut self,
        msg: &Outbound,
        tlog: Option<&mut Tlog>,
        unix_us: u64,
        now: Instant,
    ) {
        if self.out.is_empty() {
            self.pending_since = Some(now);
        }
        let start = self.out.len();
        self.encoder.encode(msg, &mut self.out);
        if let Some(t) = tlog {
            t.write_frames(unix_us, &self.out[start..]);
        }
        if self.out.len() > self.max_datagram {
            // Send what was there before this frame, keep the frame for the next datagram.
            let tail = self.out.split_off(start);
            self.flush_now(now);
            self.out = tail;
            self.pending_since = Some(now);
            if self.out.len() > self.max_datagram {
                self.flush_now(now);
            }
        }
    }

    /// Sends the pending datagram unless it holds only stream frames younger than the
    /// coalescing window (call at the end of every stepping iteration).
    pub fn flush(&mut self, now: Instant) {
        let hold = !self.urgent
            && self
                .pending_since
                .is_some_and(|t| now.duration_since(t) < self.coalesce);
        if hold {
            self.send_delayed(now);
            return;
        }
        self.flush_now(now);
    }

    /// Sends the pending datagram to the default remote and every live peer.
    pub fn flush_now(&mut self, now: Instant) {
        self.send_delayed(now);
        self.urgent = false;
        self.pending_since = None;
        if self.out.is_empty() {
            return;
        }
        self.peers
            .retain(|(_, t)| now.duration_since(*t) <= PEER_TIMEOUT);
        if let Some(f) = self.faults.as_mut() {
            // Each destination gets its own drop/delay draw; send_delayed sends what is due.
            f.outbound.push(now, self.default_remote, &self.out);
            for (peer, _) in &self.peers {
                f.outbound.push(now, *peer, &self.out);
            }
            self.send_delayed(now);
            self.datagrams_sent += 1;
            self.out.clear();
            return;
        }
        match &self.sock {
            Transport::Fleet(p) => {
                // One record per destination, each in that destination's fleet datagram.
                let mut tx = lock(&p.tx);
                tx.push(self.default_remote, p.index, &self.out);
                for (peer, _) in &self.peers {
                    tx.push(*peer, p.index, &self.out);
                }
            }
            Transport::Socket(sock) if self.peers.is_empty() => {
                if sock.send_to(&self.out, self.default_remote).is_err() {
                    // Nobody listening yet (or a full buffer): telemetry is best effort.
                    self.send_errors += 1;
                }
            }
            Transport::Socket(sock) => {
                // The default remote and every peer in one sendmmsg (Linux).
                let out = self.out.as_slice();
                let mut to = Vec::with_capacity(1 + self.peers.len());
                to.push((out, self.default_remote));
                to.extend(self.peers.iter().map(|(p, _)| (out, *p)));
                let sent = proto::net::send_batch(sock, &to).unwrap_or(0);
                self.send_errors += (to.len() - sent) as u64;
            }
        }
        self.datagrams_sent += 1;
        self.out.clear();
    }
}

impl Link {
    /// Sends the outbound datagrams whose injected delay has passed.
    fn send_delayed(&mut self, now: Instant) {
        let Some(f) = self.faults.as_mut() else {
            return;
        };
        while let Some((to, d)) = f.outbound.pop_due(now) {
            if !self.sock.transmit(&d, to) {
                self.send_errors += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proto::types::{FlightMode, SystemStatus, VehicleHeartbeat};

    /// A stream frame for the tests (any periodic message would do).
    fn heartbeat() -> Outbound {
        Outbound::Heartbeat(VehicleHeartbeat {
            mode: FlightMode::Offboard,
            armed: true,
            system_status: SystemStatus::Active,
        })
    }

    #[test]
    fn coalesces_into_bounded_datagrams_and_loses_no_frame() {
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        rx.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut link = Link::new(tx, rx.local_addr().unwrap(), 7).unwrap();
        let hb = heartbeat();
        let now = Instant::now();
        for _ in 0..200 {
            link.push(&hb, None, 0, now);
        }
        link.flush(now);
        let (mut frames, mut seen, mut buf) = (Vec::new(), 0, [0u8; 65536]);
        let mut stats = proto::wire::RxStats::default();
        while seen < 200 {
            let (n, _) = rx.recv_from(&mut buf).unwrap();
            assert!(n <= MAX_DATAGRAM, "datagram of {n} bytes");
            frames.clear();
            proto::wire::parse_datagram(&buf[..n], &mut frames, &mut stats);
            seen += frames.len();
        }
        assert_eq!(seen, 200);
        assert_eq!(stats.bad_crc + stats.truncated + stats.garbage_bytes, 0);
    }

    #[test]
    fn stream_frames_wait_for_company_replies_do_not() {
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        rx.set_nonblocking(true).unwrap();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut link = Link::new(tx, rx.local_addr().unwrap(), 7).unwrap();
        let hb = heartbeat();
        let t0 = Instant::now();
        let datagrams = |rx: &UdpSocket| -> Vec<usize> {
            std::thread::sleep(Duration::from_millis(30));
            let (mut v, mut buf) = (Vec::new(), [0u8; 2048]);
            while let Ok((n, _)) = rx.recv_from(&mut buf) {
                v.push(n);
            }
            v
        };
        // Two stream frames 3 ms apart, flushed after each: held, then sent together.
        link.push_stream(&hb, None, 0, t0);
        link.flush(t0);
        link.push_stream(&hb, None, 0, t0 + Duration::from_millis(3));
        link.flush(t0 + Duration::from_millis(3));
        assert!(datagrams(&rx).is_empty());
        link.flush(t0 + STREAM_COALESCE);
        let one = datagrams(&rx);
        assert_eq!(one.len(), 1);
        assert_eq!(one[0] % 2, 0, "two frames of equal length");
        // A reply goes out at the next flush, taking the held stream frame with it.
        let t1 = t0 + Duration::from_secs(1);
        link.push_stream(&hb, None, 0, t1);
        link.push(&hb, None, 0, t1);
        link.flush(t1);
        assert_eq!(datagrams(&rx), vec![one[0]]);
    }

    #[test]
    fn peer_table_is_bounded_evicts_least_recently_heard_and_never_the_default_remote() {
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        let remote: SocketAddr = "127.0.0.1:9".parse().unwrap();
        let mut link = Link::new(tx, remote, 7).unwrap();
        let t0 = Instant::now();
        let addr = |i: u16| -> SocketAddr { SocketAddr::from(([127, 0, 0, 1], 40_000 + i)) };
        // Peer 0 is heard again after peers 1..MAX_PEERS joined: it is the most recent, so the
        // next newcomer evicts peer 1, not peer 0.
        for i in 0..MAX_PEERS as u16 {
            link.heard(addr(i), t0 + Duration::from_millis(u64::from(i)));
        }
        link.heard(addr(0), t0 + Duration::from_millis(100));
        link.heard(remote, t0 + Duration::from_millis(101));
        assert_eq!((link.peer_count(t0), link.peers_evicted), (MAX_PEERS, 0));
        link.heard(addr(500), t0 + Duration::from_millis(102));
        assert_eq!(link.peers_evicted, 1);
        assert!(link.peers.iter().any(|(a, _)| *a == addr(0)));
        assert!(!link.peers.iter().any(|(a, _)| *a == addr(1)));
        // A flood of new addresses, all in one iteration (one `now`): the table stays at the
        // bound, holds the last ones heard, and the default remote is not in it.
        for i in 1000..1300 {
            link.heard(addr(i), t0 + Duration::from_secs(1));
        }
        assert_eq!(link.peer_count(t0 + Duration::from_secs(1)), MAX_PEERS);
        let mut last: Vec<SocketAddr> = link.peers.iter().map(|p| p.0).collect();
        last.sort();
        assert_eq!(
            last,
            (1300 - MAX_PEERS as u16..1300)
                .map(addr)
                .collect::<Vec<_>>()
        );
        assert!(!link.peers.iter().any(|(a, _)| *a == remote));
        assert_eq!(link.peers_admitted, MAX_PEERS as u64 + 1 + 300);
        // Expired peers make room without counting as evictions.
        let evicted = link.peers_evicted;
        link.heard(
            addr(2000),
            t0 + Duration::from_secs(1) + PEER_TIMEOUT + Duration::from_millis(1),
        );
        assert_eq!((link.peers.len(), link.peers_evicted), (1, evicted));
    }
}
