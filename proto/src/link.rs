//! UDP link (tokio): one socket that receives from anyone and sends to its default remote and to
//! every peer heard from in the last 5 s (DESIGN §2 "answers every peer"; rust-mavlink's `udpin`
//! answers only the last one, MAVLINK_CLIENTS §8.2).

use std::io;
use std::net::SocketAddr;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use tokio::net::UdpSocket;

/// How long a peer keeps receiving the stream after its last datagram.
pub const PEER_TIMEOUT: Duration = Duration::from_secs(5);
/// Largest datagram we read (a few frames; MAVLink frames are at most 280 bytes).
pub const MAX_DATAGRAM: usize = 65_507;
/// Bound on remembered peers, so a flood of spoofed sources cannot grow memory.
const MAX_PEERS: usize = 64;

/// A UDP MAVLink link.
#[derive(Debug)]
pub struct UdpLink {
    socket: UdpSocket,
    /// Same socket, used for sends: a plain non-blocking syscall, so a send right after bind is
    /// not dropped (tokio's `try_send_to` reports WouldBlock until the reactor has seen the
    /// socket writable once).
    tx: std::net::UdpSocket,
    default_remote: Option<SocketAddr>,
    peers: Mutex<Vec<(SocketAddr, Instant)>>,
}

impl UdpLink {
    /// Bind `bind` (port 0 for any free port); telemetry also goes to `default_remote` if given.
    ///
    /// # Errors
    /// The bind error.
    pub async fn bind(bind: SocketAddr, default_remote: Option<SocketAddr>) -> io::Result<UdpLink> {
        UdpLink::bind_std(bind, default_remote)
    }

    /// Bind synchronously (must run inside a tokio runtime).
    ///
    /// # Errors
    /// The bind error.
    pub fn bind_std(bind: SocketAddr, default_remote: Option<SocketAddr>) -> io::Result<UdpLink> {
        let std_socket = std::net::UdpSocket::bind(bind)?;
        std_socket.set_nonblocking(true)?;
        let tx = std_socket.try_clone()?;
        let socket = UdpSocket::from_std(std_socket)?;
        Ok(UdpLink { socket, tx, default_remote, peers: Mutex::new(Vec::new()) })
    }

    /// The bound address (useful after binding port 0).
    ///
    /// # Errors
    /// The socket error.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    pub fn default_remote(&self) -> Option<SocketAddr> {
        self.default_remote
    }

    /// Receive one datagram into `buf`; the sender becomes (or stays) a peer.
    ///
    /// # Errors
    /// The socket error (on Linux an ICMP "port unreachable" of an earlier send can show up here
    /// as `ConnectionRefused`; callers should log and continue).
    pub async fn recv(&self, buf: &mut [u8]) -> io::Result<(usize, SocketAddr)> {
        let (n, from) = self.socket.recv_from(buf).await?;
        self.note_peer(from, Instant::now());
        Ok((n, from))
    }

    /// Non-blocking receive for polling loops: `Ok(None)` when nothing is waiting.
    ///
    /// # Errors
    /// The socket error other than `WouldBlock`.
    pub fn try_recv(&self, buf: &mut [u8]) -> io::Result<Option<(usize, SocketAddr)>> {
        match self.socket.try_recv_from(buf) {
            Ok((n, from)) => {
                self.note_peer(from, Instant::now());
                Ok(Some((n, from)))
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(None),
            Err(e) => Err(e),
        }
    }

    fn note_peer(&self, from: SocketAddr, now: Instant) {
        let Ok(mut peers) = self.peers.lock() else { return };
        if let Some(p) = peers.iter_mut().find(|p| p.0 == from) {
            p.1 = now;
            return;
        }
        peers.retain(|p| now.duration_since(p.1) < PEER_TIMEOUT);
        if peers.len() < MAX_PEERS {
            peers.push((from, now));
        }
    }

    /// Peers heard from in the last [`PEER_TIMEOUT`].
    pub fn peers(&self) -> Vec<SocketAddr> {
        let now = Instant::now();
        match self.peers.lock() {
            Ok(p) => p.iter().filter(|p| now.duration_since(p.1) < PEER_TIMEOUT).map(|p| p.0).collect(),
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
        let mut n = 0;
        if let Some(d) = self.default_remote {
            let _ = self.send_to(d, bytes);
            n += 1;
        }
        if let Ok(peers) = self.peers.lock() {
            for (addr, seen) in peers.iter() {
                if Some(*addr) != self.default_remote && now.duration_since(*seen) < PEER_TIMEOUT {
                    let _ = self.send_to(*addr, bytes);
                    n += 1;
                }
            }
        }
        n
    }

    /// The underlying socket (e.g. for `readable().await`).
    pub fn socket(&self) -> &UdpSocket {
        &self.socket
    }
}
