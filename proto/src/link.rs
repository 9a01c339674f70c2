//! UDP link: one socket that receives from anyone and sends to its default remote and to
//! every peer heard from in the last 5 s (DESIGN §2 "answers every peer"; rust-mavlink's `udpin`
//! answers only the last one, MAVLINK_CLIENTS §8.2). Received either with tokio ([`UdpLink::recv`])
//! or, for many links at once, by a thread polling a [`PollSet`] (Linux epoll) and reading each
//! ready link with [`UdpLink::try_recv`]: one wake-up per batch instead of one task per datagram.

use std::io;
use std::net::SocketAddr;
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use tokio::net::UdpSocket;

#[cfg(target_os = "linux")]
pub use poll::PollSet;

/// How long a peer keeps receiving the stream after its last datagram.
pub const PEER_TIMEOUT: Duration = Duration::from_secs(5);
/// Largest datagram we read (a few frames; MAVLink frames are at most 280 bytes).
pub const MAX_DATAGRAM: usize = 65_507;
/// Bound on remembered peers, so a flood of spoofed sources cannot grow memory; a full table
/// evicts its least recently heard peer (the default remote is not in it).
pub const MAX_PEERS: usize = 64;

/// A UDP MAVLink link.
#[derive(Debug)]
pub struct UdpLink {
    /// The same socket registered with tokio, made on the first async use only: a socket in a
    /// tokio reactor's epoll set wakes the reactor at every datagram even when nobody awaits it,
    /// which a [`PollSet`] reader must not pay for.
    socket: OnceLock<UdpSocket>,
    /// The socket, used for sends and non-blocking receives: a plain syscall, so a send right
    /// after bind is not dropped (tokio's `try_send_to` reports WouldBlock until the reactor has
    /// seen the socket writable once).
    tx: std::net::UdpSocket,
    default_remote: Option<SocketAddr>,
    peers: Mutex<Vec<(SocketAddr, Instant)>>,
    /// Every sender becomes a peer on receive (the default); off, only [`UdpLink::admit`] makes
    /// one, after the caller validated what it sent.
    admit_on_recv: bool,
}

impl UdpLink {
    /// Bind `bind` (port 0 for any free port); telemetry also goes to `default_remote` if given.
    ///
    /// # Errors
    /// The bind error.
    pub async fn bind(bind: SocketAddr, default_remote: Option<SocketAddr>) -> io::Result<UdpLink> {
        UdpLink::bind_std(bind, default_remote)
    }

    /// Bind synchronously (the async calls need a tokio runtime; the others do not).
    ///
    /// # Errors
    /// The bind error.
    pub fn bind_std(bind: SocketAddr, default_remote: Option<SocketAddr>) -> io::Result<UdpLink> {
        let tx = std::net::UdpSocket::bind(bind)?;
        tx.set_nonblocking(true)?;
        Ok(UdpLink {
            socket: OnceLock::new(),
            tx,
            default_remote,
            peers: Mutex::new(Vec::new()),
            admit_on_recv: true,
        })
    }

    /// The bound address (useful after binding port 0).
    ///
    /// # Errors
    /// The socket error.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.tx.local_addr()
    }

    /// The tokio registration of the socket (made once; must run inside a tokio runtime).
    fn tokio_socket(&self) -> io::Result<&UdpSocket> {
        if let Some(s) = self.socket.get() {
            return Ok(s);
        }
        let s = UdpSocket::from_std(self.tx.try_clone()?)?;
        // A concurrent first use may have won; its registration is the one kept.
        let _ = self.socket.set(s);
        self.socket
            .get()
            .ok_or_else(|| io::Error::other("tokio socket registration lost"))
    }

    /// The socket's file descriptor, for a [`PollSet`].
    #[cfg(unix)]
    pub fn raw_fd(&self) -> std::os::fd::RawFd {
        use std::os::fd::AsRawFd;
        self.tx.as_raw_fd()
    }

    /// The address telemetry also goes to besides the peers heard (`bind`'s `default_remote`).
    pub fn default_remote(&self) -> Option<SocketAddr> {
        self.default_remote
    }

    /// Whether receiving from an address makes it a peer. Turn it off and call
    /// [`UdpLink::admit`] for a sender whose frame passed your checks (CRC, signature, the
    /// expected system): otherwise one garbage datagram from a spoofed source earns that
    /// source everything [`UdpLink::send_to_all`] sends.
    pub fn set_admit_on_recv(&mut self, on: bool) {
        self.admit_on_recv = on;
    }

    /// `from` becomes (or stays) a peer for [`PEER_TIMEOUT`].
    pub fn admit(&self, from: SocketAddr) {
        self.note_peer(from, Instant::now());
    }

    /// Receive one datagram into `buf`; the sender becomes (or stays) a peer.
    ///
    /// # Errors
    /// The socket error (on Linux an ICMP "port unreachable" of an earlier send can show up here
    /// as `ConnectionRefused`; callers should log and continue).
    pub async fn recv(&self, buf: &mut [u8]) -> io::Result<(usize, SocketAddr)> {
        let (n, from) = self.tokio_socket()?.recv_from(buf).await?;
        if self.admit_on_recv {
            self.note_peer(from, Instant::now());
        }
        Ok((n, from))
    }

    /// Non-blocking receive for polling loops: `Ok(None)` when nothing is waiting.
    ///
    /// # Errors
    /// The socket error other than `WouldBlock`.
    pub fn try_recv(&self, buf: &mut [u8]) -> io::Result<Option<(usize, SocketAddr)>> {
        match self.tx.recv_from(buf) {
            Ok((n, from)) => {
                if self.admit_on_recv {
                    self.note_peer(from, Instant::now());
                }
                Ok(Some((n, from)))
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(None),
            Err(e) => Err(e),
        }
    }

    /// Non-blocking receive of the waiting datagrams into `batch` (one `recvmmsg` on Linux, up
    /// to its capacity); every sender becomes (or stays) a peer as with [`UdpLink::try_recv`].
    /// Returns how many were read, 0 when none was waiting.
    ///
    /// # Errors
    /// As [`UdpLink::try_recv`].
    pub fn try_recv_batch(&self, batch: &mut crate::net::RecvBatch) -> io::Result<usize> {
        let n = batch.recv(&self.tx)?;
        if self.admit_on_recv && n > 0 {
            let now = Instant::now();
            for (_, from) in batch.iter() {
                self.note_peer(from, now);
            }
        }
        Ok(n)
    }

    fn note_peer(&self, from: SocketAddr, now: Instant) {
        let Ok(mut peers) = self.peers.lock() else {
            return;
        };
        if let Some(p) = peers.iter_mut().find(|p| p.0 == from) {
            p.1 = now;
            return;
        }
        peers.retain(|p| now.duration_since(p.1) < PEER_TIMEOUT);
        if peers.len() >= MAX_PEERS {
            if let Some(oldest) = peers
                .iter()
                .enumerate()
                .min_by_key(|(_, p)| p.1)
                .map(|(i, _)| i)
            {
                peers.swap_remove(oldest);
            }
        }
        peers.push((from, now));
    }

    /// Peers heard from in the last [`PEER_TIMEOUT`].
    pub fn peers(&self) -> Vec<SocketAddr> {
        let now = Instant::now();
        match self.peers.lock() {
            Ok(p) => p
                .iter()
                .filter(|p| now.duration_since(p.1) < PEER_TIMEOUT)
                .map(|p| p.0)
                .collect(),
            Err(_) => Vec::new(),
        }
    }

    /// Send to one address (non-blocking; a full socket buffer drops the datagram, as UDP may).
    ///
    /// # Errors
    /// The socket error other than `WouldBlock`.
    pub fn send_to(&self, peer: SocketAddr, bytes: &[u8]) -> io::Result<()> {
        match self.tx.send_to(bytes, peer) {
            Ok(_) => Ok(()),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(()),
            Err(e) => Err(e),
        }
    }

    /// Send to the default remote and every live peer (each once). Returns how many sends were
    /// attempted; per-destination errors (e.g. nobody listening yet) are ignored, as for any UDP
    /// telemetry stream.
    pub fn send_to_all(&self, bytes: &[u8]) -> usize {
        if bytes.is_empty() {
            return 0;
        }
        let now = Instant::now();
        // Every destination in one sendmmsg (Linux); at most MAX_PEERS + 1 of them.
        let mut to: [(&[u8], SocketAddr); MAX_PEERS + 1] =
            [(&[], SocketAddr::from(([0, 0, 0, 0], 0))); MAX_PEERS + 1];
        let mut n = 0;
        if let Some(d) = self.default_remote {
            to[n] = (bytes, d);
            n += 1;
        }
        if let Ok(peers) = self.peers.lock() {
            for (addr, seen) in peers.iter() {
                if Some(*addr) != self.default_remote
                    && now.duration_since(*seen) < PEER_TIMEOUT
                    && n < to.len()
                {
                    to[n] = (bytes, *addr);
                    n += 1;
                }
            }
        }
        let _ = crate::net::send_batch(&self.tx, &to[..n]);
        n
    }

    /// The underlying socket registered with tokio (e.g. for `readable().await`).
    ///
    /// # Errors
    /// Registration with the runtime failed (e.g. called outside a tokio runtime).
    pub fn socket(&self) -> io::Result<&UdpSocket> {
        self.tokio_socket()
    }
}

/// Readiness of many sockets at once (Linux epoll, level-triggered), for threads that serve
/// hundreds of links: one `epoll_wait` reports every link with a datagram waiting, so a reader
/// that polls, drains and then sleeps ~1 ms pays one wake-up per batch, and a datagram that
/// arrives while it sleeps wakes nobody (no waiter on the socket: the sender's kernel path skips
/// the wake-up too).
#[cfg(target_os = "linux")]
#[allow(
    unsafe_code,
    reason = "epoll(7) has no safe std API; each call is a libc FFI call"
)]
mod poll {
    use std::io;
    use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};

    /// An epoll(7) set of UDP sockets: one wait for many links.
    #[derive(Debug)]
    pub struct PollSet {
        fd: OwnedFd,
        events: Vec<libc::epoll_event>,
    }

    impl PollSet {
        /// Most sockets one [`PollSet::wait`] reports.
        pub const BATCH: usize = 1024;

        /// # Errors
        /// `epoll_create1` failed (out of file descriptors).
        pub fn new() -> io::Result<PollSet> {
            // SAFETY: plain syscall; the returned descriptor is owned from here on.
            let fd = unsafe { libc::epoll_create1(libc::EPOLL_CLOEXEC) };
            if fd < 0 {
                return Err(io::Error::last_os_error());
            }
            // SAFETY: fd is a fresh descriptor nobody else owns.
            let fd = unsafe { OwnedFd::from_raw_fd(fd) };
            Ok(PollSet {
                fd,
                events: vec![libc::epoll_event { events: 0, u64: 0 }; PollSet::BATCH],
            })
        }

        /// Watch `fd` for input; [`PollSet::wait`] reports it as `token`.
        ///
        /// # Errors
        /// `epoll_ctl` failed (e.g. a closed descriptor).
        pub fn add(&mut self, fd: RawFd, token: u64) -> io::Result<()> {
            let mut ev = libc::epoll_event {
                events: libc::EPOLLIN as u32,
                u64: token,
            };
            // SAFETY: ev is a valid epoll_event for the duration of the call.
            let r =
                unsafe { libc::epoll_ctl(self.fd.as_raw_fd(), libc::EPOLL_CTL_ADD, fd, &mut ev) };
            if r < 0 {
                return Err(io::Error::last_os_error());
            }
            Ok(())
        }

        /// Stop watching `fd`.
        ///
        /// # Errors
        /// `epoll_ctl` failed (e.g. `fd` was not added).
        pub fn remove(&mut self, fd: RawFd) -> io::Result<()> {
            let mut ev = libc::epoll_event { events: 0, u64: 0 };
            // SAFETY: as in add (the event is ignored for DEL on current kernels).
            let r =
                unsafe { libc::epoll_ctl(self.fd.as_raw_fd(), libc::EPOLL_CTL_DEL, fd, &mut ev) };
            if r < 0 {
                return Err(io::Error::last_os_error());
            }
            Ok(())
        }

        /// Waits up to `timeout_ms` (0: just look, -1: forever) and appends the tokens of the
        /// ready sockets to `ready`; returns how many (at most [`PollSet::BATCH`]: when it
        /// returns that many, call again for the rest).
        ///
        /// # Errors
        /// `epoll_wait` failed other than by a signal (EINTR returns no tokens).
        pub fn wait(&mut self, ready: &mut Vec<u64>, timeout_ms: i32) -> io::Result<usize> {
            let cap = self.events.len() as i32;
            // SAFETY: events has room for cap entries and lives across the call.
            let n = unsafe {
                libc::epoll_wait(
                    self.fd.as_raw_fd(),
                    self.events.as_mut_ptr(),
                    cap,
                    timeout_ms,
                )
            };
            if n < 0 {
                let e = io::Error::last_os_error();
                return if e.kind() == io::ErrorKind::Interrupted {
                    Ok(0)
                } else {
                    Err(e)
                };
            }
            ready.extend(self.events[..n as usize].iter().map(|e| e.u64));
            Ok(n as usize)
        }
    }
}
