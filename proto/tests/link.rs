//! UdpLink answers every peer: `send_to_all` reaches the default remote and every address heard
//! from (each once), `try_recv` polls without blocking. Loopback only, free ports, every wait
//! under a timeout.

use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::time::Duration;

use proto::UdpLink;

fn any() -> SocketAddr {
    SocketAddr::from((Ipv4Addr::LOCALHOST, 0))
}

fn recv(s: &UdpSocket) -> Vec<u8> {
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut b = [0u8; 64];
    let n = s.recv(&mut b).expect("datagram within 5 s");
    b[..n].to_vec()
}

#[tokio::test]
async fn send_to_all_reaches_default_remote_and_peers() {
    let remote = UdpSocket::bind(any()).unwrap();
    let link = UdpLink::bind(any(), Some(remote.local_addr().unwrap()))
        .await
        .unwrap();
    let addr = link.local_addr().unwrap();
    let a = UdpSocket::bind(any()).unwrap();
    let b = UdpSocket::bind(any()).unwrap();
    let mut buf = [0u8; 64];
    for (s, msg) in [(&a, b"from a"), (&b, b"from b")] {
        s.send_to(msg, addr).unwrap();
        let (n, from) = tokio::time::timeout(Duration::from_secs(5), link.recv(&mut buf))
            .await
            .unwrap()
            .unwrap();
        assert_eq!((&buf[..n], from), (&msg[..], s.local_addr().unwrap()));
    }
    // A peer heard twice is still one peer.
    a.send_to(b"again", addr).unwrap();
    tokio::time::timeout(Duration::from_secs(5), link.recv(&mut buf))
        .await
        .unwrap()
        .unwrap();
    let mut peers = link.peers();
    peers.sort();
    let mut expect = vec![a.local_addr().unwrap(), b.local_addr().unwrap()];
    expect.sort();
    assert_eq!(peers, expect);

    assert_eq!(link.send_to_all(b"telemetry"), 3);
    for s in [&remote, &a, &b] {
        assert_eq!(recv(s), b"telemetry");
    }
    link.send_to(a.local_addr().unwrap(), b"only a").unwrap();
    assert_eq!(recv(&a), b"only a");
}

#[tokio::test]
async fn default_remote_that_is_also_a_peer_gets_one_copy() {
    let remote = UdpSocket::bind(any()).unwrap();
    let link = UdpLink::bind(any(), Some(remote.local_addr().unwrap()))
        .await
        .unwrap();
    remote.send_to(b"hi", link.local_addr().unwrap()).unwrap();
    let mut buf = [0u8; 16];
    tokio::time::timeout(Duration::from_secs(5), link.recv(&mut buf))
        .await
        .unwrap()
        .unwrap();
    assert_eq!(link.send_to_all(b"x"), 1);
    assert_eq!(recv(&remote), b"x");
}

#[tokio::test]
async fn try_recv_polls() {
    let link = UdpLink::bind(any(), None).await.unwrap();
    let mut buf = [0u8; 16];
    assert!(link.try_recv(&mut buf).unwrap().is_none());
    assert_eq!(link.send_to_all(b"nobody"), 0);
    let s = UdpSocket::bind(any()).unwrap();
    s.send_to(b"poll", link.local_addr().unwrap()).unwrap();
    tokio::time::timeout(Duration::from_secs(5), link.socket().unwrap().readable())
        .await
        .unwrap()
        .unwrap();
    let got = link.try_recv(&mut buf).unwrap().expect("readable");
    assert_eq!(&buf[..got.0], b"poll");
}

#[tokio::test]
async fn first_send_right_after_bind_is_not_dropped() {
    // tokio's try_send_to answers WouldBlock until the reactor has polled the new socket; the
    // link must not lose a command sent at once.
    let remote = UdpSocket::bind(any()).unwrap();
    let link = UdpLink::bind(any(), Some(remote.local_addr().unwrap()))
        .await
        .unwrap();
    assert_eq!(link.send_to_all(b"first"), 1);
    assert_eq!(recv(&remote), b"first");
}

#[cfg(target_os = "linux")]
#[test]
fn poll_set_reports_exactly_the_ready_links() {
    use proto::link::PollSet;
    let rt = tokio::runtime::Builder::new_current_thread()
        .build()
        .unwrap();
    let _g = rt.enter();
    let links: Vec<UdpLink> = (0..3)
        .map(|_| UdpLink::bind_std(any(), None).unwrap())
        .collect();
    let mut poll = PollSet::new().unwrap();
    for (i, l) in links.iter().enumerate() {
        poll.add(l.raw_fd(), 10 + i as u64).unwrap();
    }
    let mut ready = Vec::new();
    poll.wait(&mut ready, 0).unwrap();
    assert!(ready.is_empty(), "{ready:?}");
    let s = UdpSocket::bind(any()).unwrap();
    s.send_to(b"a", links[2].local_addr().unwrap()).unwrap();
    s.send_to(b"b", links[2].local_addr().unwrap()).unwrap();
    poll.wait(&mut ready, 5000).unwrap();
    assert_eq!(ready, vec![12]);
    // Level-triggered: still ready while a datagram is queued, quiet once both are read.
    let mut buf = [0u8; 8];
    assert_eq!(links[2].try_recv(&mut buf).unwrap().map(|r| r.0), Some(1));
    ready.clear();
    poll.wait(&mut ready, 0).unwrap();
    assert_eq!(ready, vec![12]);
    assert_eq!(links[2].try_recv(&mut buf).unwrap().map(|r| r.0), Some(1));
    assert!(links[2].try_recv(&mut buf).unwrap().is_none());
    ready.clear();
    poll.wait(&mut ready, 0).unwrap();
    assert!(ready.is_empty(), "{ready:?}");
    // The sender became a peer of the link it wrote to (try_recv notes peers as recv does).
    assert_eq!(links[2].peers(), vec![s.local_addr().unwrap()]);
    poll.remove(links[2].raw_fd()).unwrap();
    s.send_to(b"c", links[2].local_addr().unwrap()).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    poll.wait(&mut ready, 0).unwrap();
    assert!(ready.is_empty(), "{ready:?}");
}
