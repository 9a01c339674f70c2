//! Fuzz body: the vehicle's packet handling, as the runtime does it (runtime::vehicle::Slot:
//! parse -> translate -> autopilot/commander input -> physics steps -> telemetry). The first byte
//! may arm and enter OFFBOARD with valid frames first, so hostile input meets a flying state.
//! Invariants: no panic, the vehicle state stays finite.

use sitl::autopilot::Config;
use sitl::runtime::link::Link;
use sitl::runtime::vehicle::Slot;
use std::net::{SocketAddr, UdpSocket};
use std::sync::OnceLock;
use std::time::Instant;

fn sockets() -> &'static (UdpSocket, UdpSocket, SocketAddr) {
    static S: OnceLock<(UdpSocket, UdpSocket, SocketAddr)> = OnceLock::new();
    S.get_or_init(|| {
        let a = UdpSocket::bind("127.0.0.1:0").expect("bind");
        let b = UdpSocket::bind("127.0.0.1:0").expect("bind");
        a.set_nonblocking(true).expect("nonblocking");
        b.set_nonblocking(true).expect("nonblocking");
        // Telemetry goes to a socket nobody reads (its buffer fills; sends are best effort).
        let sink = UdpSocket::bind("127.0.0.1:0").expect("bind");
        let to = sink.local_addr().expect("addr");
        std::mem::forget(sink);
        (a, b, to)
    })
}

fn frame(msg: &proto::wire::Outbound) -> Vec<u8> {
    let mut enc = proto::wire::Encoder::new(245, 190);
    let mut v = Vec::new();
    enc.encode(msg, &mut v);
    v
}

pub fn run(data: &[u8]) {
    let Some((&flags, mut rest)) = data.split_first() else {
        return;
    };
    let (a, b, to) = sockets();
    let links = [
        Link::new(a.try_clone().expect("clone"), *to, 1).expect("link"),
        Link::new(b.try_clone().expect("clone"), *to, 1).expect("link"),
    ];
    let Ok(mut slot) = Slot::new(
        0,
        Config::default(),
        [0.0, 0.0, 0.0],
        [47.0, 8.0, 488.0],
        links,
        None,
        0,
    ) else {
        return;
    };
    let from: SocketAddr = "127.0.0.1:9".parse().expect("addr");
    let now = Instant::now();
    let dt = 1e-3;
    let mut t = 0.0;
    if flags & 1 == 1 {
        use proto::types::{PositionTarget, SetpointFrame, Target};
        use proto::wire::Outbound as O;
        let target = Target {
            system: 1,
            component: 1,
        };
        let sp = O::SetPositionTargetLocalNed {
            time_boot_ms: 0,
            target,
            frame: SetpointFrame::LocalNed,
            setpoint: PositionTarget {
                position: Some([0.0, 0.0, -1.0]),
                yaw: Some(0.0),
                ..Default::default()
            },
        };
        let arm = O::CommandLong {
            target,
            command: 400,
            confirmation: 0,
            params: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        };
        let offboard = O::CommandLong {
            target,
            command: 176,
            confirmation: 0,
            params: [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        };
        for m in [&sp, &arm, &offboard] {
            slot.on_datagram(0, from, &frame(m), t, now);
        }
        for _ in 0..20 {
            slot.step(t, dt, now);
            t += dt;
        }
    }
    while rest.len() >= 3 {
        let len = usize::from(u16::from_le_bytes([rest[0], rest[1]]));
        let ctl = rest[2];
        rest = &rest[3..];
        let d = &rest[..len.min(rest.len())];
        rest = &rest[d.len()..];
        slot.on_datagram(usize::from(ctl & 1), from, d, t, now);
        for _ in 0..(ctl >> 1) % 8 {
            slot.step(t, dt, now);
            t += dt;
        }
    }
    slot.step(t, dt, now);
    slot.flush(now);
    let s = slot.vehicle.state();
    assert!(
        s.p_n
            .iter()
            .chain(&s.v_n)
            .chain(&s.euler)
            .chain(&s.w_b)
            .all(|x| x.is_finite()),
        "state {s:?}"
    );
}
