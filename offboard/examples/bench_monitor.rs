//! Benchmark: does `offboard monitor` see a whole fleet's GCS telemetry? Starts one
//! `sitl --instances N` whose GCS links all send to one port (as to QGC's 14550), silences
//! the API links (SET_MESSAGE_INTERVAL -1 of their streams: only the GCS link's default streams
//! flow), runs the real `offboard monitor --once S --listen udpin:127.0.0.1:PORT`, and prints
//! how many vehicles it listed, the frames it saw and lost (its fleet line: MAVLink sequence
//! gaps), and the datagrams the kernel dropped at the monitor's socket because its receive
//! buffer was full (`/proc/net/udp` drops column, read shortly before the monitor exits).
//!
//! `--rcvbuf B` is passed to the monitor (0: the system default buffer), so the kernel buffer's
//! share of any loss shows by comparison.
//!
//! `cargo build --release -p sitl -p offboard --bins --example bench_monitor &&
//!  target/release/examples/bench_monitor --vehicles 500 --seconds 20 --rcvbuf 0,8388608`

use anyhow::Context as _;
use proto::{Encoder, Outbound, Target};
use std::io::{BufRead as _, BufReader};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const SET_MESSAGE_INTERVAL: u16 = 511;
/// The streams of DESIGN §2 (ids), turned off on the API link.
const STREAMS: [u32; 15] = [0, 1, 245, 30, 31, 32, 33, 24, 74, 242, 147, 375, 36, 85, 83];

struct Args {
    vehicles: Vec<usize>,
    seconds: f64,
    rcvbuf: Vec<usize>,
    port_base: u16,
    bin_dir: PathBuf,
}

fn parse_args() -> anyhow::Result<Args> {
    let exe = std::env::current_exe()?;
    // target/release/examples/bench_monitor -> target/release
    let bin_dir = exe
        .parent()
        .and_then(Path::parent)
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    let mut a = Args {
        vehicles: vec![500],
        seconds: 20.0,
        rcvbuf: vec![8 << 20],
        port_base: 30000,
        bin_dir,
    };
    let mut it = std::env::args().skip(1);
    let list = |v: &str, what: &str| -> anyhow::Result<Vec<usize>> {
        v.split(',')
            .map(|x| {
                x.trim()
                    .parse::<usize>()
                    .with_context(|| format!("{what}: {x:?} is not a whole number"))
            })
            .collect()
    };
    while let Some(k) = it.next() {
        let mut v = || it.next().with_context(|| format!("{k} needs a value"));
        match k.as_str() {
            "--vehicles" => a.vehicles = list(&v()?, "--vehicles")?,
            "--seconds" => a.seconds = v()?.parse().context("--seconds")?,
            "--rcvbuf" => a.rcvbuf = list(&v()?, "--rcvbuf")?,
            "--port-base" => a.port_base = v()?.parse().context("--port-base")?,
            "--bin-dir" => a.bin_dir = PathBuf::from(v()?),
            "-h" | "--help" => {
                println!("bench_monitor [--vehicles 500] [--seconds 20] [--rcvbuf 8388608[,0,...]] [--port-base 30000] [--bin-dir target/release]");
                std::process::exit(0);
            }
            _ => anyhow::bail!("unknown argument {k}"),
        }
    }
    if a.vehicles.contains(&0) || !(a.seconds.is_finite() && a.seconds >= 2.0) {
        anyhow::bail!("--vehicles must be >= 1 and --seconds >= 2");
    }
    if a.port_base < 1024 {
        anyhow::bail!("--port-base {}: below 1024", a.port_base);
    }
    Ok(a)
}

struct Kill(Child);

impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

struct Outcome {
    listed: usize,
    stale: usize,
    received: u64,
    lost: u64,
    kernel_drops: Option<u64>,
    sitl_cpu: f64,
}

/// The fleet line's "fleet: N vehicles (S stale)" and "lost L of T frames".
fn parse_fleet_line(l: &str) -> Option<(usize, usize, u64, u64)> {
    let rest = l.strip_prefix("fleet: ")?;
    let (n, rest) = rest.split_once(" vehicles (")?;
    let (stale, rest) = rest.split_once(" stale)")?;
    let (_, lost) = rest.split_once(", lost ")?;
    let (lost, rest) = lost.split_once(" of ")?;
    let (seen, _) = rest.split_once(" frames")?;
    let (lost, seen): (u64, u64) = (lost.parse().ok()?, seen.parse().ok()?);
    Some((n.parse().ok()?, stale.parse().ok()?, seen - lost, lost))
}

fn cpu_s(pid: u32) -> f64 {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return 0.0;
    };
    let Some(rest) = stat.rsplit_once(')').map(|r| r.1) else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

fn run(a: &Args, n: usize, rcvbuf: usize, base: u16) -> anyhow::Result<Outcome> {
    let (api, bind, gcs_bind, mon) = (
        base,
        base + n as u16,
        base + 2 * n as u16,
        base + 3 * n as u16,
    );
    let mut sitl = Command::new(a.bin_dir.join("sitl"))
        .args(["--instances", &n.to_string()])
        .args(["--api-base", &format!("127.0.0.1:{api}")])
        .args(["--bind-base", &bind.to_string()])
        .args(["--gcs-bind-base", &gcs_bind.to_string()])
        .args(["--gcs", &format!("127.0.0.1:{mon}")])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .context("starting sitl (cargo build --release -p sitl)")?;
    let out = sitl.stdout.take().context("sitl stdout")?;
    let sitl = Kill(sitl);
    let mut ready = 0;
    let deadline = Instant::now() + Duration::from_secs(60);
    for line in BufReader::new(out).lines().map_while(Result::ok) {
        ready += usize::from(line.starts_with("READY"));
        if ready == n || Instant::now() > deadline {
            break;
        }
    }
    anyhow::ensure!(ready == n, "sitl printed {ready} of {n} READY lines");

    // Only the GCS link streams: the API links' default remotes have no listener here.
    let cmd = UdpSocket::bind("127.0.0.1:0")?;
    let mut enc = Encoder::new(250, 191);
    let mut buf = Vec::new();
    for _ in 0..3 {
        for i in 0..n {
            buf.clear();
            for id in STREAMS {
                enc.encode(
                    &Outbound::CommandLong {
                        target: Target {
                            system: proto::vehicle_sysid(i),
                            component: 1,
                        },
                        command: SET_MESSAGE_INTERVAL,
                        confirmation: 0,
                        params: [id as f32, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                    },
                    &mut buf,
                );
            }
            let _ = cmd.send_to(&buf, ("127.0.0.1", bind + i as u16));
        }
        std::thread::sleep(Duration::from_millis(50));
    }

    let cpu0 = cpu_s(sitl.0.id());
    let mut monitor = Command::new(a.bin_dir.join("offboard"))
        .args(["monitor", "--listen", &format!("udpin:127.0.0.1:{mon}")])
        .args(["--once", &a.seconds.to_string()])
        .args(["--rcvbuf", &rcvbuf.to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .context("starting offboard (cargo build --release -p offboard)")?;
    let stdout = monitor.stdout.take().context("monitor stdout")?;
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut BufReader::new(stdout), &mut s);
        s
    });
    std::thread::sleep(Duration::from_secs_f64(a.seconds - 0.5));
    let kernel_drops = proto::net::kernel_drops_at_port(mon);
    let sitl_cpu = (cpu_s(sitl.0.id()) - cpu0) / (a.seconds - 0.5);
    let status = monitor.wait()?;
    let text = reader
        .join()
        .map_err(|_| anyhow::anyhow!("reader thread"))?;
    drop(sitl);
    anyhow::ensure!(status.success(), "offboard monitor exited with {status}");
    let fleet = text
        .lines()
        .find(|l| l.starts_with("fleet: "))
        .context("no fleet line in the monitor's output")?;
    let (listed, stale, received, lost) =
        parse_fleet_line(fleet).with_context(|| format!("cannot read {fleet:?}"))?;
    Ok(Outcome {
        listed,
        stale,
        received,
        lost,
        kernel_drops,
        sitl_cpu,
    })
}

fn main() -> anyhow::Result<()> {
    let a = parse_args()?;
    let rmem_max = std::fs::read_to_string("/proc/sys/net/core/rmem_max")
        .map_or_else(|_| "?".to_string(), |s| s.trim().to_string());
    println!(
        "net.core.rmem_max = {rmem_max}; monitor window {} s",
        a.seconds
    );
    println!(
        "{:>8} {:>10} {:>7} {:>6} {:>11} {:>9} {:>7} {:>13} {:>9} {:>4}",
        "vehicles",
        "rcvbuf",
        "listed",
        "stale",
        "frames_rx",
        "lost",
        "loss_%",
        "kernel_drops",
        "cpu_sitl",
        "ok"
    );
    let mut base = a.port_base;
    for &n in &a.vehicles {
        for &rb in &a.rcvbuf {
            anyhow::ensure!(
                usize::from(base) + 3 * n < 65535,
                "--port-base too high for {n} vehicles"
            );
            let o = run(&a, n, rb, base)?;
            base += 3 * n as u16 + 1;
            let seen = o.received + o.lost;
            let loss = if seen == 0 {
                100.0
            } else {
                100.0 * o.lost as f64 / seen as f64
            };
            // Sequence gaps over 127 frames count nothing (monitor.rs), so kernel drops are
            // the independent figure: both must be small.
            let drops_ok = o
                .kernel_drops
                .is_none_or(|d| (d as f64) < 0.01 * (o.received as f64));
            let ok = o.listed == n && o.stale == 0 && loss < 1.0 && drops_ok;
            println!(
                "{n:>8} {:>10} {:>7} {:>6} {:>11} {:>9} {:>7.3} {:>13} {:>9.2} {:>4}",
                if rb == 0 {
                    "default".to_string()
                } else {
                    rb.to_string()
                },
                o.listed,
                o.stale,
                o.received,
                o.lost,
                loss,
                o.kernel_drops.map_or("?".to_string(), |d| d.to_string()),
                o.sitl_cpu,
                if ok { "yes" } else { "no" }
            );
        }
    }
    println!("ok = every vehicle listed, none stale, loss < 1 % and kernel drops < 1 % of frames");
    Ok(())
}
