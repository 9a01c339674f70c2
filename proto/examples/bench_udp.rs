//! Benchmark: CPU cost per datagram of the fleet's socket patterns on loopback, one thread,
//! measured as this thread's on-CPU time (`CLOCK_THREAD_CPUTIME_ID`, so other jobs on the
//! machine inflate it less than wall time). `--sockets N` receiving sockets each get one
//! datagram per round (a 50 Hz vehicle socket drained every 1 ms holds one), then:
//!
//! - send: one `send_to` per datagram (the loopback send also runs the receiver's softirq path,
//!   so this is most of a datagram's kernel cost);
//! - recv_from drain: `recv_from` until `WouldBlock` on each socket (two calls per socket);
//! - recvmmsg drain: one [`proto::net::RecvBatch::recv`] per socket;
//! - recvmmsg of one: [`proto::net::RecvBatch::recv_up_to`] with 1 (no look for a second);
//! - sendmmsg: [`proto::net::send_batch`] of the N datagrams from one socket (the case of one
//!   link with several destinations).
//!
//! `cargo run --release -p proto --example bench_udp -- --sockets 1000 --rounds 200`

use proto::net::{send_batch, RecvBatch};
use std::net::{SocketAddr, UdpSocket};

/// This thread's on-CPU time, s (Linux; wall time elsewhere).
fn cpu_now() -> f64 {
    match proto::clock::thread_cpu_ns() {
        Some(ns) => ns as f64 * 1e-9,
        None => {
            use std::sync::OnceLock;
            static T0: OnceLock<std::time::Instant> = OnceLock::new();
            T0.get_or_init(std::time::Instant::now)
                .elapsed()
                .as_secs_f64()
        }
    }
}

fn main() -> std::io::Result<()> {
    let mut n = 1000usize;
    let mut rounds = 200usize;
    let mut len = 180usize; // LOCAL_POSITION_NED + ATTITUDE in one datagram: ~100 bytes; a setpoint pair ~110
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let v: usize = it.next().and_then(|v| v.parse().ok()).unwrap_or_else(|| {
            eprintln!("bench_udp: {k} needs a whole number");
            std::process::exit(2)
        });
        match k.as_str() {
            "--sockets" => n = v.max(1),
            "--rounds" => rounds = v.max(1),
            "--bytes" => len = v.clamp(1, 60_000),
            _ => {
                eprintln!("bench_udp [--sockets 1000] [--rounds 200] [--bytes 180]");
                std::process::exit(2)
            }
        }
    }
    let rx: Vec<UdpSocket> = (0..n)
        .map(|_| {
            let s = UdpSocket::bind("127.0.0.1:0")?;
            s.set_nonblocking(true)?;
            Ok(s)
        })
        .collect::<std::io::Result<_>>()?;
    let to: Vec<SocketAddr> = rx
        .iter()
        .map(|s| s.local_addr())
        .collect::<std::io::Result<_>>()?;
    let tx = UdpSocket::bind("127.0.0.1:0")?;
    tx.set_nonblocking(true)?;
    let payload = vec![0x5au8; len];
    let mut buf = vec![0u8; 65_536];
    let mut batch = RecvBatch::new(8, 65_536);
    let (mut t_send, mut t_recvfrom, mut t_mmsg, mut t_sendmmsg) = (0.0, 0.0, 0.0, 0.0);
    let (mut got_a, mut got_b, mut got_c) = (0usize, 0usize, 0usize);
    let mut t_one = 0.0;
    let msgs: Vec<(&[u8], SocketAddr)> = to.iter().map(|a| (payload.as_slice(), *a)).collect();
    for r in 0..rounds {
        // Each round: (send_to all, drain with recv_from) and (sendmmsg, drain with recvmmsg),
        // in alternating order so cache warmth favours neither.
        for phase in [r % 2, 1 - r % 2] {
            if phase == 0 {
                let t0 = cpu_now();
                for a in &to {
                    let _ = tx.send_to(&payload, a);
                }
                t_send += cpu_now() - t0;
                let t0 = cpu_now();
                for s in &rx {
                    while s.recv_from(&mut buf).is_ok() {
                        got_a += 1;
                    }
                }
                t_recvfrom += cpu_now() - t0;
                // Sent again, read with ONE recvmmsg of one datagram per socket (no look for a
                // second: what a reader that knows the socket holds one does).
                for a in &to {
                    let _ = tx.send_to(&payload, a);
                }
                let t0 = cpu_now();
                for s in &rx {
                    got_c += batch.recv_up_to(s, 1)?;
                }
                t_one += cpu_now() - t0;
            } else {
                let t0 = cpu_now();
                send_batch(&tx, &msgs)?;
                t_sendmmsg += cpu_now() - t0;
                let t0 = cpu_now();
                for s in &rx {
                    got_b += batch.recv(s)?;
                }
                t_mmsg += cpu_now() - t0;
            }
        }
    }
    let per = |t: f64, k: usize| t / k.max(1) as f64 * 1e9;
    let sent = n * rounds;
    println!("sockets {n}, rounds {rounds}, {len}-byte datagrams, on-CPU ns per datagram:");
    println!(
        "  send_to (one per datagram)        {:>8.0}",
        per(t_send, sent)
    );
    println!(
        "  sendmmsg (one socket, N peers)    {:>8.0}",
        per(t_sendmmsg, sent)
    );
    println!(
        "  recv_from drain (2 calls/socket)  {:>8.0}   ({got_a} of {sent} received)",
        per(t_recvfrom, got_a)
    );
    println!(
        "  recvmmsg drain (1 call/socket)    {:>8.0}   ({got_b} of {sent} received)",
        per(t_mmsg, got_b)
    );
    println!(
        "  recvmmsg of one (1 call/socket)   {:>8.0}   ({got_c} of {sent} received)",
        per(t_one, got_c)
    );
    Ok(())
}
