//! Batched datagram I/O for the fleet's sockets: [`RecvBatch::recv`] reads up to a batch of
//! waiting datagrams from one non-blocking UDP socket and [`send_batch`] sends a batch of
//! (datagram, destination) pairs from one socket, each in ONE syscall on Linux (`recvmmsg`,
//! `sendmmsg`), one `recv_from`/`send_to` per datagram elsewhere.
//!
//! Why it pays on a per-vehicle socket that rarely holds more than one datagram: draining a
//! ready socket with `recv_from` costs a second, empty call that returns `WouldBlock`;
//! `recvmmsg(MSG_DONTWAIT)` returns the datagrams it found with the first call. With 2,500
//! vehicles that is 125,000 syscalls per second saved on each side of the link.
//!
//! [`set_buffer_sizes`] asks for larger kernel socket buffers and reads back what the kernel
//! granted (Linux caps a request at `net.core.rmem_max` / `wmem_max` and doubles it for its own
//! bookkeeping).

use std::io;
use std::net::{SocketAddr, UdpSocket};

/// Datagrams read from one socket by one [`RecvBatch::recv`] call, at most.
pub const MAX_BATCH: usize = 64;

/// Buffers for one batched receive: `count` slots of `cap` bytes, reused across calls (no
/// allocation per datagram).
#[derive(Debug)]
pub struct RecvBatch {
    cap: usize,
    data: Vec<u8>,
    lens: Vec<usize>,
    from: Vec<SocketAddr>,
    truncated: Vec<bool>,
    n: usize,
    #[cfg(target_os = "linux")]
    sys: sys::Headers,
}

impl RecvBatch {
    /// Room for `count` datagrams (clamped to 1..=[`MAX_BATCH`]) of at most `cap` bytes each
    /// (a longer datagram is cut to `cap` and flagged [`RecvBatch::truncated`]).
    pub fn new(count: usize, cap: usize) -> RecvBatch {
        let count = count.clamp(1, MAX_BATCH);
        let cap = cap.max(1);
        RecvBatch {
            cap,
            data: vec![0u8; count * cap],
            lens: vec![0; count],
            from: vec![SocketAddr::from(([0, 0, 0, 0], 0)); count],
            truncated: vec![false; count],
            n: 0,
            #[cfg(target_os = "linux")]
            sys: sys::Headers::new(count),
        }
    }

    /// Slots (the most datagrams one call reads).
    pub fn capacity(&self) -> usize {
        self.lens.len()
    }

    /// Reads the datagrams waiting on `sock` (non-blocking: it must be in non-blocking mode, or
    /// the Linux path waits for the first one only), up to [`RecvBatch::capacity`]. Returns how
    /// many were read: 0 when none was waiting (`WouldBlock` is not an error here).
    ///
    /// # Errors
    /// The socket error of the first datagram (e.g. `ConnectionRefused` from an ICMP "port
    /// unreachable" of an earlier send; reading it clears it). An error after some datagrams
    /// returns those, and the error comes with the next call.
    pub fn recv(&mut self, sock: &UdpSocket) -> io::Result<usize> {
        self.recv_up_to(sock, usize::MAX)
    }

    /// As [`RecvBatch::recv`], reading at most `max` datagrams (at least 1). `max = 1` costs one
    /// receive and no look for a second: a socket known to hold one datagram (a 50 Hz link
    /// polled every millisecond) is read for half the kernel work of a drain, which has to find
    /// the socket empty (`recvmmsg` does that look inside the kernel, at the same cost as an
    /// empty `recv_from`; `bench_udp` measures both).
    ///
    /// # Errors
    /// As [`RecvBatch::recv`].
    pub fn recv_up_to(&mut self, sock: &UdpSocket, max: usize) -> io::Result<usize> {
        self.n = 0;
        let max = max.clamp(1, self.lens.len());
        #[cfg(target_os = "linux")]
        let r = self.recv_linux(sock, libc::MSG_DONTWAIT, max);
        #[cfg(not(target_os = "linux"))]
        let r = self.recv_portable(sock, max);
        self.finish(r)
    }

    /// As [`RecvBatch::recv`] on a blocking socket: waits for the first datagram (up to the
    /// socket's read timeout, which returns 0), then takes the others already waiting without
    /// waiting again (Linux `MSG_WAITFORONE`; elsewhere the first datagram only).
    ///
    /// # Errors
    /// As [`RecvBatch::recv`].
    pub fn recv_wait(&mut self, sock: &UdpSocket) -> io::Result<usize> {
        self.n = 0;
        #[cfg(target_os = "linux")]
        let r = self.recv_linux(sock, libc::MSG_WAITFORONE, self.lens.len());
        #[cfg(not(target_os = "linux"))]
        let r = {
            let slot = &mut self.data[..self.cap];
            sock.recv_from(slot).map(|(len, from)| {
                self.lens[0] = len;
                self.truncated[0] = len == self.cap;
                self.from[0] = from;
                1
            })
        };
        self.finish(r)
    }

    fn finish(&mut self, r: io::Result<usize>) -> io::Result<usize> {
        match r {
            Ok(n) => {
                self.n = n;
                Ok(n)
            }
            // A read timeout is WouldBlock or TimedOut depending on the platform.
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) =>
            {
                Ok(0)
            }
            Err(e) => Err(e),
        }
    }

    #[cfg(target_os = "linux")]
    fn recv_linux(
        &mut self,
        sock: &UdpSocket,
        flags: libc::c_int,
        max: usize,
    ) -> io::Result<usize> {
        use std::os::fd::AsRawFd;
        let n = self
            .sys
            .recv(sock.as_raw_fd(), &mut self.data, self.cap, flags, max)?;
        for k in 0..n {
            let (len, trunc, addr) = self.sys.result(k);
            self.lens[k] = len.min(self.cap);
            self.truncated[k] = trunc;
            self.from[k] = addr;
        }
        Ok(n)
    }

    #[cfg(not(target_os = "linux"))]
    fn recv_portable(&mut self, sock: &UdpSocket, max: usize) -> io::Result<usize> {
        let mut n = 0;
        while n < max {
            let slot = &mut self.data[n * self.cap..(n + 1) * self.cap];
            match sock.recv_from(slot) {
                Ok((len, from)) => {
                    // recv_from does not say whether it cut the datagram; a full slot may be.
                    self.lens[n] = len;
                    self.truncated[n] = len == self.cap;
                    self.from[n] = from;
                    n += 1;
                }
                Err(e) if n > 0 && e.kind() != io::ErrorKind::Interrupted => break,
                Err(e) => return Err(e),
            }
        }
        Ok(n)
    }

    /// Datagrams read by the last [`RecvBatch::recv`].
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the last [`RecvBatch::recv`] read nothing.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Datagram `k` of the last receive and its sender (`k` < [`RecvBatch::len`]).
    ///
    /// # Panics
    /// `k` out of range (a caller bug).
    pub fn get(&self, k: usize) -> (&[u8], SocketAddr) {
        assert!(k < self.n, "datagram {k} of {}", self.n);
        let off = k * self.cap;
        (&self.data[off..off + self.lens[k]], self.from[k])
    }

    /// Whether datagram `k` was longer than the slot and was cut (Linux: `MSG_TRUNC`; elsewhere
    /// a datagram that filled its slot exactly counts as cut).
    pub fn truncated(&self, k: usize) -> bool {
        k < self.n && self.truncated[k]
    }

    /// The datagrams of the last receive, in arrival order.
    pub fn iter(&self) -> impl Iterator<Item = (&[u8], SocketAddr)> + '_ {
        (0..self.n).map(move |k| self.get(k))
    }
}

/// Sends each `(datagram, destination)` of `msgs` from `sock` (non-blocking socket): one
/// `sendmmsg` per [`MAX_BATCH`] datagrams on Linux, one `send_to` each elsewhere. Returns how
/// many the kernel took; it stops at the first that would block (a full send buffer drops the
/// rest, as UDP may). A destination that fails (e.g. `ConnectionRefused` reported for an
/// earlier datagram, an unreachable address) is skipped, not retried, so one bad peer cannot
/// starve the others; the count then excludes it.
///
/// # Errors
/// The error of the first datagram when none was sent and the cause is not `WouldBlock` or a
/// per-destination failure (e.g. a closed socket).
pub fn send_batch(sock: &UdpSocket, msgs: &[(&[u8], SocketAddr)]) -> io::Result<usize> {
    let mut sent = 0;
    let mut i = 0;
    let mut first_err = None;
    // A connected socket reports an ICMP error of an EARLIER datagram on the next send, whatever
    // its destination (reporting clears it): datagram i gets one retry before it is skipped.
    let mut retried = usize::MAX;
    while i < msgs.len() {
        let end = (i + MAX_BATCH).min(msgs.len());
        match send_some(sock, &msgs[i..end]) {
            Ok(0) => break,
            Ok(k) => {
                sent += k;
                i += k;
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) if e.kind() == io::ErrorKind::ConnectionRefused && retried != i => {
                retried = i;
            }
            Err(e) => {
                // The datagram at i failed on its own: skip it, keep the others going.
                first_err.get_or_insert(e);
                i += 1;
            }
        }
    }
    match first_err {
        Some(e) if sent == 0 && !per_destination(&e) => Err(e),
        _ => Ok(sent),
    }
}

/// Errors that concern one destination (or an earlier datagram), not the socket.
fn per_destination(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionRefused
            | io::ErrorKind::AddrNotAvailable
            | io::ErrorKind::HostUnreachable
            | io::ErrorKind::NetworkUnreachable
            | io::ErrorKind::PermissionDenied
            | io::ErrorKind::InvalidInput
    )
}

/// Sends a prefix of `msgs` (at most [`MAX_BATCH`]); the count sent, or the error of the first.
#[cfg(target_os = "linux")]
fn send_some(sock: &UdpSocket, msgs: &[(&[u8], SocketAddr)]) -> io::Result<usize> {
    use std::os::fd::AsRawFd;
    if let [(bytes, to)] = msgs {
        // One datagram: sendto is the same syscall with less to set up.
        return sock.send_to(bytes, to).map(|_| 1);
    }
    sys::send(sock.as_raw_fd(), msgs)
}

#[cfg(not(target_os = "linux"))]
fn send_some(sock: &UdpSocket, msgs: &[(&[u8], SocketAddr)]) -> io::Result<usize> {
    let mut k = 0;
    for (bytes, to) in msgs {
        match sock.send_to(bytes, to) {
            Ok(_) => k += 1,
            Err(e) if k == 0 => return Err(e),
            Err(_) => break,
        }
    }
    Ok(k)
}

/// Kernel socket buffer sizes as granted (bytes as `getsockopt` reports them: on Linux twice
/// the request, capped at twice `net.core.rmem_max` / `wmem_max`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BufferSizes {
    /// SO_RCVBUF after the request.
    pub recv: usize,
    /// SO_SNDBUF after the request.
    pub send: usize,
}

/// Asks for `recv` / `send` bytes of kernel buffer on `sock` (`None` leaves one as it is) and
/// returns what the kernel granted. On Linux the request is capped at `net.core.rmem_max` /
/// `wmem_max` (`sysctl -w net.core.rmem_max=...` raises the cap); elsewhere this only reports
/// zeros.
///
/// # Errors
/// `setsockopt`/`getsockopt` failed (e.g. not a socket).
pub fn set_buffer_sizes(
    sock: &UdpSocket,
    recv: Option<usize>,
    send: Option<usize>,
) -> io::Result<BufferSizes> {
    #[cfg(target_os = "linux")]
    {
        use std::os::fd::AsRawFd;
        let fd = sock.as_raw_fd();
        if let Some(r) = recv {
            sys::setsockopt_int(fd, libc::SO_RCVBUF, r)?;
        }
        if let Some(s) = send {
            sys::setsockopt_int(fd, libc::SO_SNDBUF, s)?;
        }
        Ok(BufferSizes {
            recv: sys::getsockopt_int(fd, libc::SO_RCVBUF)?,
            send: sys::getsockopt_int(fd, libc::SO_SNDBUF)?,
        })
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = (sock, recv, send);
        Ok(BufferSizes { recv: 0, send: 0 })
    }
}

/// Datagrams the kernel dropped at `sock` because its receive buffer was full, as counted by
/// `/proc/net/udp`'s `drops` column for the socket's local port (Linux; `None` elsewhere or
/// when the socket is not listed, e.g. IPv6).
pub fn kernel_drops(sock: &UdpSocket) -> Option<u64> {
    let port = sock.local_addr().ok()?.port();
    kernel_drops_at_port(port)
}

/// [`kernel_drops`] by local port: the sum over every IPv4 UDP socket bound to `port`.
pub fn kernel_drops_at_port(port: u16) -> Option<u64> {
    let table = std::fs::read_to_string("/proc/net/udp").ok()?;
    parse_proc_net_udp_drops(&table, port)
}

/// The `drops` column (the last) of the `/proc/net/udp` rows whose local address has `port`,
/// summed; `None` when no row has it.
pub fn parse_proc_net_udp_drops(table: &str, port: u16) -> Option<u64> {
    let mut found = None;
    for line in table.lines().skip(1) {
        let mut f = line.split_whitespace();
        let (Some(_sl), Some(local)) = (f.next(), f.next()) else {
            continue;
        };
        let Some(p) = local
            .rsplit_once(':')
            .and_then(|(_, p)| u16::from_str_radix(p, 16).ok())
        else {
            continue;
        };
        if p != port {
            continue;
        }
        if let Some(d) = line
            .split_whitespace()
            .last()
            .and_then(|d| d.parse::<u64>().ok())
        {
            *found.get_or_insert(0) += d;
        }
    }
    found
}

#[cfg(target_os = "linux")]
#[allow(
    unsafe_code,
    reason = "recvmmsg(2) and sendmmsg(2) have no std API; libc FFI"
)]
mod sys {
    //! The libc calls (Linux).
    use std::io;
    use std::net::{Ipv4Addr, Ipv6Addr, SocketAddr, SocketAddrV4, SocketAddrV6};
    use std::os::fd::RawFd;

    /// The per-slot headers of `recvmmsg`. They hold raw pointers into the caller's buffers
    /// only for the duration of one [`Headers::recv`] call (set at its start).
    pub(super) struct Headers {
        hdrs: Vec<libc::mmsghdr>,
        iovs: Vec<libc::iovec>,
        addrs: Vec<libc::sockaddr_storage>,
    }

    // SAFETY: the raw pointers in `hdrs`/`iovs` are written at the start of every `recv` from
    // `&mut` borrows held for that call and never dereferenced outside it, so moving the
    // struct to another thread cannot leave a pointer in use across threads.
    unsafe impl Send for Headers {}

    impl std::fmt::Debug for Headers {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "Headers({})", self.hdrs.len())
        }
    }

    fn zeroed_storage() -> libc::sockaddr_storage {
        // SAFETY: sockaddr_storage is plain old data; all-zero is a valid (AF_UNSPEC) value.
        unsafe { std::mem::zeroed() }
    }

    fn zeroed_mmsghdr() -> libc::mmsghdr {
        // SAFETY: mmsghdr is plain old data (null pointers, zero lengths are valid values).
        unsafe { std::mem::zeroed() }
    }

    impl Headers {
        pub(super) fn new(count: usize) -> Headers {
            Headers {
                hdrs: (0..count).map(|_| zeroed_mmsghdr()).collect(),
                iovs: (0..count)
                    .map(|_| libc::iovec {
                        iov_base: std::ptr::null_mut(),
                        iov_len: 0,
                    })
                    .collect(),
                addrs: (0..count).map(|_| zeroed_storage()).collect(),
            }
        }

        /// recvmmsg into `data` (count slots of `cap` bytes).
        pub(super) fn recv(
            &mut self,
            fd: RawFd,
            data: &mut [u8],
            cap: usize,
            flags: libc::c_int,
            max: usize,
        ) -> io::Result<usize> {
            let count = self.hdrs.len().min(max);
            debug_assert!(data.len() >= count * cap);
            let base = data.as_mut_ptr();
            for k in 0..count {
                // SAFETY: k * cap + cap <= data.len(), so the slot lies inside `data`.
                self.iovs[k].iov_base = unsafe { base.add(k * cap) }.cast();
                self.iovs[k].iov_len = cap;
                let h = &mut self.hdrs[k].msg_hdr;
                h.msg_name = (&mut self.addrs[k] as *mut libc::sockaddr_storage).cast();
                h.msg_namelen = std::mem::size_of::<libc::sockaddr_storage>() as libc::socklen_t;
                h.msg_iov = &mut self.iovs[k];
                h.msg_iovlen = 1;
                h.msg_control = std::ptr::null_mut();
                h.msg_controllen = 0;
                h.msg_flags = 0;
                self.hdrs[k].msg_len = 0;
            }
            // SAFETY: every header points at live, exclusively borrowed buffers of the sizes
            // given (slots of `data`, `addrs`, `iovs`) for the duration of the call; no timeout.
            let n = unsafe {
                libc::recvmmsg(
                    fd,
                    self.hdrs.as_mut_ptr(),
                    count as libc::c_uint,
                    flags,
                    std::ptr::null_mut(),
                )
            };
            if n < 0 {
                return Err(io::Error::last_os_error());
            }
            Ok(n as usize)
        }

        /// (length copied, truncated, sender) of slot k after a recv.
        pub(super) fn result(&self, k: usize) -> (usize, bool, SocketAddr) {
            let h = &self.hdrs[k];
            let trunc = h.msg_hdr.msg_flags & libc::MSG_TRUNC != 0;
            (h.msg_len as usize, trunc, from_storage(&self.addrs[k]))
        }
    }

    fn from_storage(s: &libc::sockaddr_storage) -> SocketAddr {
        match i32::from(s.ss_family) {
            libc::AF_INET => {
                // SAFETY: ss_family says the storage holds a sockaddr_in; storage is larger
                // and suitably aligned for it.
                let a =
                    unsafe { &*(s as *const libc::sockaddr_storage).cast::<libc::sockaddr_in>() };
                SocketAddr::V4(SocketAddrV4::new(
                    Ipv4Addr::from(u32::from_be(a.sin_addr.s_addr)),
                    u16::from_be(a.sin_port),
                ))
            }
            libc::AF_INET6 => {
                // SAFETY: as above, for sockaddr_in6.
                let a =
                    unsafe { &*(s as *const libc::sockaddr_storage).cast::<libc::sockaddr_in6>() };
                SocketAddr::V6(SocketAddrV6::new(
                    Ipv6Addr::from(a.sin6_addr.s6_addr),
                    u16::from_be(a.sin6_port),
                    a.sin6_flowinfo,
                    a.sin6_scope_id,
                ))
            }
            _ => SocketAddr::from(([0, 0, 0, 0], 0)),
        }
    }

    /// Encodes `a` for the kernel; the length to pass with it.
    fn to_storage(a: &SocketAddr, s: &mut libc::sockaddr_storage) -> libc::socklen_t {
        match a {
            SocketAddr::V4(v4) => {
                // SAFETY: storage is larger and suitably aligned for a sockaddr_in.
                let p =
                    unsafe { &mut *(s as *mut libc::sockaddr_storage).cast::<libc::sockaddr_in>() };
                p.sin_family = libc::AF_INET as libc::sa_family_t;
                p.sin_port = v4.port().to_be();
                p.sin_addr = libc::in_addr {
                    s_addr: u32::from(*v4.ip()).to_be(),
                };
                std::mem::size_of::<libc::sockaddr_in>() as libc::socklen_t
            }
            SocketAddr::V6(v6) => {
                // SAFETY: as above, for sockaddr_in6.
                let p = unsafe {
                    &mut *(s as *mut libc::sockaddr_storage).cast::<libc::sockaddr_in6>()
                };
                p.sin6_family = libc::AF_INET6 as libc::sa_family_t;
                p.sin6_port = v6.port().to_be();
                p.sin6_addr = libc::in6_addr {
                    s6_addr: v6.ip().octets(),
                };
                p.sin6_flowinfo = v6.flowinfo();
                p.sin6_scope_id = v6.scope_id();
                std::mem::size_of::<libc::sockaddr_in6>() as libc::socklen_t
            }
        }
    }

    /// sendmmsg of up to MAX_BATCH datagrams. Headers on the stack, only the used ones
    /// written (no allocation and no 13 KB memset per call: most calls carry 1-3 datagrams).
    pub(super) fn send(fd: RawFd, msgs: &[(&[u8], SocketAddr)]) -> io::Result<usize> {
        use std::mem::MaybeUninit;
        const N: usize = super::MAX_BATCH;
        let count = msgs.len().min(N);
        let mut addrs = [const { MaybeUninit::<libc::sockaddr_storage>::uninit() }; N];
        let mut iovs = [const { MaybeUninit::<libc::iovec>::uninit() }; N];
        let mut hdrs = [const { MaybeUninit::<libc::mmsghdr>::uninit() }; N];
        for (k, (bytes, to)) in msgs[..count].iter().enumerate() {
            let addr = addrs[k].write(zeroed_storage());
            let len = to_storage(to, addr);
            let iov = iovs[k].write(libc::iovec {
                // The kernel only reads through iov_base on send (the *mut is the C type).
                iov_base: bytes.as_ptr() as *mut libc::c_void,
                iov_len: bytes.len(),
            });
            let mut h = zeroed_mmsghdr();
            h.msg_hdr.msg_name = (addr as *mut libc::sockaddr_storage).cast();
            h.msg_hdr.msg_namelen = len;
            h.msg_hdr.msg_iov = iov;
            h.msg_hdr.msg_iovlen = 1;
            hdrs[k].write(h);
        }
        // SAFETY: the first `count` headers are initialised and point at live buffers (the
        // caller's datagrams, read only, and the local address/iovec slots written above) for
        // the duration of the call; the kernel reads only `count` headers.
        let n = unsafe {
            libc::sendmmsg(
                fd,
                hdrs.as_mut_ptr().cast::<libc::mmsghdr>(),
                count as libc::c_uint,
                libc::MSG_DONTWAIT,
            )
        };
        if n < 0 {
            return Err(io::Error::last_os_error());
        }
        Ok(n as usize)
    }

    pub(super) fn setsockopt_int(fd: RawFd, opt: libc::c_int, v: usize) -> io::Result<()> {
        let v = libc::c_int::try_from(v).unwrap_or(libc::c_int::MAX);
        // SAFETY: v is a live c_int and its size is passed.
        let r = unsafe {
            libc::setsockopt(
                fd,
                libc::SOL_SOCKET,
                opt,
                (&v as *const libc::c_int).cast(),
                std::mem::size_of::<libc::c_int>() as libc::socklen_t,
            )
        };
        if r < 0 {
            return Err(io::Error::last_os_error());
        }
        Ok(())
    }

    pub(super) fn getsockopt_int(fd: RawFd, opt: libc::c_int) -> io::Result<usize> {
        let mut v: libc::c_int = 0;
        let mut len = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
        // SAFETY: v and len are live and len holds v's size.
        let r = unsafe {
            libc::getsockopt(
                fd,
                libc::SOL_SOCKET,
                opt,
                (&mut v as *mut libc::c_int).cast(),
                &mut len,
            )
        };
        if r < 0 {
            return Err(io::Error::last_os_error());
        }
        Ok(v.max(0) as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    fn bound() -> UdpSocket {
        let s = UdpSocket::bind("127.0.0.1:0").unwrap();
        s.set_nonblocking(true).unwrap();
        s
    }

    /// Waits until `sock` has something to read (loopback delivery is synchronous on Linux, but
    /// not promised elsewhere).
    fn recv_all(b: &mut RecvBatch, sock: &UdpSocket, want: usize) -> Vec<(Vec<u8>, SocketAddr)> {
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut got = Vec::new();
        while got.len() < want && Instant::now() < deadline {
            let n = b.recv(sock).unwrap();
            got.extend(b.iter().map(|(d, a)| (d.to_vec(), a)));
            if n == 0 {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        got
    }

    #[test]
    fn send_batch_reaches_n_addresses_in_order() {
        let tx = bound();
        let rxs: Vec<UdpSocket> = (0..10).map(|_| bound()).collect();
        let payloads: Vec<Vec<u8>> = (0..10u8).map(|i| vec![i; 10 + i as usize]).collect();
        let msgs: Vec<(&[u8], SocketAddr)> = payloads
            .iter()
            .zip(&rxs)
            .map(|(p, r)| (p.as_slice(), r.local_addr().unwrap()))
            .collect();
        assert_eq!(send_batch(&tx, &msgs).unwrap(), 10);
        let mut b = RecvBatch::new(8, 2048);
        for (i, r) in rxs.iter().enumerate() {
            let got = recv_all(&mut b, r, 1);
            assert_eq!(got.len(), 1, "receiver {i}");
            assert_eq!(got[0].0, payloads[i]);
            assert_eq!(got[0].1, tx.local_addr().unwrap());
        }
    }

    #[test]
    fn more_than_one_sendmmsg_worth_arrives_whole() {
        // 150 > MAX_BATCH: send_batch loops over several calls.
        let (tx, rx) = (bound(), bound());
        let to = rx.local_addr().unwrap();
        let payloads: Vec<[u8; 4]> = (0..150u32).map(|i| i.to_le_bytes()).collect();
        let msgs: Vec<(&[u8], SocketAddr)> = payloads.iter().map(|p| (&p[..], to)).collect();
        assert_eq!(send_batch(&tx, &msgs).unwrap(), 150);
        let mut b = RecvBatch::new(MAX_BATCH, 16);
        let got = recv_all(&mut b, &rx, 150);
        let seq: Vec<u32> = got
            .iter()
            .map(|(d, _)| u32::from_le_bytes(d[..4].try_into().unwrap()))
            .collect();
        assert_eq!(seq, (0..150).collect::<Vec<_>>());
    }

    #[test]
    fn a_batch_reads_at_most_its_capacity_then_the_rest() {
        let (tx, rx) = (bound(), bound());
        let to = rx.local_addr().unwrap();
        for i in 0..5u8 {
            tx.send_to(&[i], to).unwrap();
        }
        std::thread::sleep(Duration::from_millis(20));
        let mut b = RecvBatch::new(3, 64);
        assert_eq!(b.capacity(), 3);
        assert_eq!(b.recv(&rx).unwrap(), 3, "a full batch");
        assert_eq!(b.iter().map(|(d, _)| d[0]).collect::<Vec<_>>(), [0, 1, 2]);
        assert_eq!(b.recv(&rx).unwrap(), 2, "a partial batch: what is left");
        assert_eq!(b.iter().map(|(d, _)| d[0]).collect::<Vec<_>>(), [3, 4]);
        // Nothing waiting: 0, not an error (EAGAIN / WouldBlock).
        assert_eq!(b.recv(&rx).unwrap(), 0);
        assert!(b.is_empty());
    }

    #[test]
    fn recv_up_to_reads_no_more_than_asked() {
        let (tx, rx) = (bound(), bound());
        let to = rx.local_addr().unwrap();
        for i in 0..3u8 {
            tx.send_to(&[i], to).unwrap();
        }
        std::thread::sleep(Duration::from_millis(20));
        let mut b = RecvBatch::new(8, 64);
        assert_eq!(b.recv_up_to(&rx, 1).unwrap(), 1);
        assert_eq!(b.get(0).0, [0]);
        assert_eq!(b.recv_up_to(&rx, 0).unwrap(), 1, "0 reads one, as 1");
        assert_eq!(b.get(0).0, [1]);
        assert_eq!(
            b.recv_up_to(&rx, 100).unwrap(),
            1,
            "more than waiting: what is there"
        );
        assert_eq!(b.get(0).0, [2]);
        assert_eq!(b.recv_up_to(&rx, 1).unwrap(), 0);
    }

    #[test]
    fn an_empty_socket_reads_zero_not_an_error() {
        let rx = bound();
        let mut b = RecvBatch::new(4, 64);
        assert_eq!(b.recv(&rx).unwrap(), 0);
        assert_eq!(b.len(), 0);
    }

    #[test]
    fn a_long_datagram_is_cut_to_the_slot_and_flagged() {
        let (tx, rx) = (bound(), bound());
        let to = rx.local_addr().unwrap();
        tx.send_to(&[7u8; 100], to).unwrap();
        tx.send_to(&[9u8; 10], to).unwrap();
        let mut b = RecvBatch::new(4, 32);
        let got = recv_all(&mut b, &rx, 2);
        assert_eq!(got.len(), 2);
        assert_eq!(got[0].0, vec![7u8; 32]);
        assert_eq!(got[1].0, vec![9u8; 10]);
        // The flags of the last call (both came in one call on Linux).
        if b.len() == 2 {
            assert!(b.truncated(0));
            assert!(!b.truncated(1));
        }
    }

    #[test]
    fn a_refused_destination_does_not_stop_the_others() {
        let tx = bound();
        // A port nobody listens on: Linux reports ECONNREFUSED on a later call for it.
        let dead = bound().local_addr().unwrap(); // socket dropped at once: port closed
        let rx = bound();
        let live = rx.local_addr().unwrap();
        tx.send_to(b"x", dead).unwrap();
        std::thread::sleep(Duration::from_millis(10));
        let msgs: [(&[u8], SocketAddr); 3] = [(b"a", live), (b"b", dead), (b"c", live)];
        let n = send_batch(&tx, &msgs).unwrap();
        assert!(n >= 2, "sent {n}");
        let mut b = RecvBatch::new(8, 16);
        let got = recv_all(&mut b, &rx, 2);
        let bodies: Vec<u8> = got.iter().map(|(d, _)| d[0]).collect();
        assert!(
            bodies.contains(&b'a') && bodies.contains(&b'c'),
            "{bodies:?}"
        );
    }

    #[test]
    fn a_pending_socket_error_is_reported_then_cleared() {
        // recv after a refused send: Linux reports ECONNREFUSED once, then reads normally.
        let s = bound();
        let dead = bound().local_addr().unwrap();
        s.connect(dead).unwrap();
        let _ = s.send(b"x");
        std::thread::sleep(Duration::from_millis(10));
        let mut b = RecvBatch::new(4, 16);
        match b.recv(&s) {
            Ok(0) => {}
            Err(e) => assert_eq!(e.kind(), io::ErrorKind::ConnectionRefused),
            Ok(n) => panic!("read {n} datagrams from nobody"),
        }
        assert_eq!(b.recv(&s).unwrap(), 0);
    }

    #[test]
    fn recv_wait_waits_for_the_first_then_takes_what_is_there() {
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        rx.set_read_timeout(Some(Duration::from_millis(50)))
            .unwrap();
        let to = rx.local_addr().unwrap();
        let mut b = RecvBatch::new(8, 64);
        let t0 = Instant::now();
        assert_eq!(
            b.recv_wait(&rx).unwrap(),
            0,
            "timeout: nothing, not an error"
        );
        assert!(t0.elapsed() >= Duration::from_millis(40));
        let tx = bound();
        for i in 0..3u8 {
            tx.send_to(&[i], to).unwrap();
        }
        let mut got = Vec::new();
        while got.len() < 3 {
            assert!(b.recv_wait(&rx).unwrap() > 0);
            got.extend(b.iter().map(|(d, _)| d[0]));
        }
        assert_eq!(got, [0, 1, 2]);
    }

    #[test]
    fn empty_batch_sends_nothing() {
        assert_eq!(send_batch(&bound(), &[]).unwrap(), 0);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn buffer_sizes_read_back_what_the_kernel_granted() {
        let s = bound();
        let before = set_buffer_sizes(&s, None, None).unwrap();
        assert!(before.recv > 0 && before.send > 0);
        // Small requests are granted (doubled by Linux); a huge one is capped, not an error.
        let small = set_buffer_sizes(&s, Some(8192), Some(8192)).unwrap();
        assert_eq!(small.recv, 2 * 8192);
        assert_eq!(small.send, 2 * 8192);
        let huge = set_buffer_sizes(&s, Some(1 << 30), None).unwrap();
        let cap: usize = std::fs::read_to_string("/proc/sys/net/core/rmem_max")
            .unwrap()
            .trim()
            .parse()
            .unwrap();
        assert_eq!(huge.recv, 2 * cap);
    }

    #[test]
    fn proc_net_udp_drops_column_parsed_by_port() {
        let table = "   sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode ref pointer drops\n\
            \x20 12: 0100007F:36B0 00000000:0000 07 00000000:00000000 00:00000000 00000000  1000        0 123 2 0000000000000000 17\n\
            \x20 13: 00000000:36B1 00000000:0000 07 00000000:00000000 00:00000000 00000000  1000        0 124 2 0000000000000000 0\n";
        assert_eq!(parse_proc_net_udp_drops(table, 0x36B0), Some(17));
        assert_eq!(parse_proc_net_udp_drops(table, 0x36B1), Some(0));
        assert_eq!(parse_proc_net_udp_drops(table, 1), None);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn kernel_drops_count_an_overrun_receive_buffer() {
        let (tx, rx) = (bound(), bound());
        set_buffer_sizes(&rx, Some(4096), None).unwrap();
        let to = rx.local_addr().unwrap();
        let before = kernel_drops(&rx).unwrap();
        let p = [0u8; 1000];
        for _ in 0..200 {
            let _ = tx.send_to(&p, to);
        }
        let after = kernel_drops(&rx).unwrap();
        assert!(after > before, "drops {before} -> {after}");
    }
}
