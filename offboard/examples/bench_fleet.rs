//! Benchmark: the largest fleet that `sitl` + `offboard` fly in formation at real time over UDP
//! on loopback. For each N: start one `sitl --instances N`, connect with [`Fleet`] (one socket
//! per vehicle at API_BASE+i, vehicles keyed by link, so sysids may repeat past 254), trim the
//! API link to HEARTBEAT + LOCAL_POSITION_NED 50 Hz + ATTITUDE 50 Hz and silence the GCS link,
//! take every vehicle into OFFBOARD and armed, then fly the corrected law (19) (channels, beta
//! and feed-forward of `scenarios/paper-case-study.toml`; ring graph, agent 0 pinned, the
//! reference moving on a 1 m circle) at 50 Hz for `--seconds`. Reports the sim speed-up (from
//! LOCAL_POSITION_NED time_boot_ms against the wall clock, slowest vehicle), the largest
//! telemetry gap of any vehicle (wall time between two LOCAL_POSITION_NED arrivals, stamped by
//! the fleet's receive thread: `VehicleView::position_gap_max_s`), the setpoint latency of a few
//! probe vehicles (below), and the CPU (cores) each process used over the window.
//!
//! Held = speed-up >= 0.99 and no gap > 100 ms.
//!
//! Latency (setpoint leaving offboard -> vehicle applying it): the probes echo
//! POSITION_TARGET_LOCAL_NED at 1 kHz (every physics step). Each probe setpoint carries a unique
//! x_d (rounded to 1 mm, plus a 50 µm dither cycling over 16 values); the time from
//! `send_to` to the first echo carrying that exact f32 is reported. The vehicle applies a
//! setpoint at the first physics step after it arrives and sends the echo at the end of that
//! same step (1 kHz echo = every step), so this is an upper bound on send -> applied: it also
//! contains the echo's way back over loopback (tens of µs) and the offboard wake-up (the
//! receive thread polls every 1 ms).
//!
//! `--link fleet` runs the same flight over the fleet link (docs/fleet-link.md: `sitl
//! --fleet-link`, every vehicle's API link as records on one socket pair, many vehicles per
//! datagram; the GCS links stay per vehicle); `--link ports` (default) is PX4's one socket per
//! vehicle. Datagrams/s are printed both ways (offboard rx and tx).
//!
//! `cargo build --release -p sitl -p offboard --bin sitl --example bench_fleet &&
//!  target/release/examples/bench_fleet --vehicles 1000,1250,1500,2000 --seconds 60`
//! (`--example` alone does not rebuild target/release/sitl, which this runs.)

use anyhow::Context as _;
use offboard::controller::FormationController;
use offboard::fleet::{Fleet, FleetConfig};
use offboard::graph::{Edge, Graph};
use offboard::runner::CHANNELS;
use proto::{Encoder, FlightMode, Outbound, Target};
use std::io::{BufRead as _, BufReader};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const SET_MESSAGE_INTERVAL: u16 = 511;
/// Streams of DESIGN §2 that the bench turns off (ids), beside the three it keeps.
const OFF_STREAMS: [u32; 12] = [1, 245, 31, 33, 24, 74, 242, 147, 375, 36, 85, 83];
const PROBES: usize = 8;
const DITHER_M: f64 = 5e-5;

struct Args {
    vehicles: Vec<usize>,
    seconds: f64,
    sitl: PathBuf,
    port_base: u16,
    threads: usize,
    /// Seconds of flight before the measurement window (takeoff, formation forming).
    settle_s: f64,
    /// Print every control cycle in which over 10 % of the vehicles had no position for 100 ms.
    stale_log: bool,
    /// `sitl --profile` of every vehicle (ideal, vision, gnss; sitl checks the name).
    profile: String,
    /// The API links over the fleet link (`--link fleet`) instead of one socket per vehicle.
    fleet_link: bool,
    /// `--fleet-max-datagram` of both sides (bytes).
    fleet_max_datagram: usize,
}

fn parse_args() -> anyhow::Result<Args> {
    let exe = std::env::current_exe()?;
    // target/release/examples/bench_fleet -> target/release/sitl
    let default_sitl = exe
        .parent()
        .and_then(Path::parent)
        .map(|d| d.join("sitl"))
        .unwrap_or_else(|| PathBuf::from("sitl"));
    let mut a = Args {
        vehicles: vec![100, 250, 500, 750, 1000, 1250],
        seconds: 60.0,
        sitl: default_sitl,
        port_base: 20000,
        threads: 0,
        settle_s: 5.0,
        stale_log: false,
        profile: "ideal".to_string(),
        fleet_link: false,
        fleet_max_datagram: proto::fleet_link::DEFAULT_MAX_DATAGRAM,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || it.next().with_context(|| format!("{k} needs a value"));
        match k.as_str() {
            "--vehicles" => {
                a.vehicles = v()?
                    .split(',')
                    .map(|s| s.trim().parse())
                    .collect::<Result<_, _>>()?
            }
            "--seconds" => a.seconds = v()?.parse()?,
            "--sitl" => a.sitl = PathBuf::from(v()?),
            "--port-base" => a.port_base = v()?.parse()?,
            "--threads" => a.threads = v()?.parse()?,
            "--settle" => a.settle_s = v()?.parse()?,
            "--stale-log" => a.stale_log = true,
            "--profile" => a.profile = v()?,
            "--link" => {
                a.fleet_link = match v()?.as_str() {
                    "ports" => false,
                    "fleet" => true,
                    other => anyhow::bail!("--link {other}: expected ports or fleet"),
                }
            }
            "--fleet-max-datagram" => a.fleet_max_datagram = v()?.parse()?,
            "-h" | "--help" => {
                println!(
                    "bench_fleet [--vehicles 100,250,...] [--seconds 60] [--sitl PATH] [--port-base 20000] [--threads 0] [--settle 5] [--stale-log] [--profile ideal|vision|gnss] [--link ports|fleet] [--fleet-max-datagram 1400]"
                );
                std::process::exit(0);
            }
            _ => anyhow::bail!("unknown argument {k}"),
        }
    }
    if a.port_base < 1024 {
        anyhow::bail!(
            "--port-base {}: below 1024 (privileged ports, and 0 would bind any port)",
            a.port_base
        );
    }
    Ok(a)
}

/// Per-vehicle measurements, fed by the receive side through `Fleet::wait_for` wake-ups.
#[derive(Debug, Clone, Copy, Default)]
struct Track {
    /// (wall s, time_boot_ms) of the first and last LOCAL_POSITION_NED in the window.
    first: Option<(f64, u32)>,
    last: Option<(f64, u32)>,
    max_gap_s: f64,
    /// Window time (s) at which the largest gap was first seen (within a 20 ms loop period).
    max_gap_at: f64,
}

fn median_p99(v: &mut [f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    v.sort_by(f64::total_cmp);
    (
        v[v.len() / 2],
        v[((v.len() as f64 * 0.99) as usize).min(v.len() - 1)],
    )
}

struct SitlChild(Child);

impl Drop for SitlChild {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// sitl's stderr of the size-n run (its "behind real time" lines say when it degraded).
fn sitl_log(n: usize) -> PathBuf {
    std::env::temp_dir().join(format!("bench_fleet_sitl_{n}.log"))
}

fn start_sitl(
    a: &Args,
    n: usize,
    api: u16,
    bind: u16,
    gcs_bind: u16,
    gcs_sink: u16,
) -> anyhow::Result<SitlChild> {
    let mut child = Command::new(&a.sitl)
        .args([
            "--instances",
            &n.to_string(),
            "--api-base",
            &format!("127.0.0.1:{api}"),
        ])
        .args([
            "--bind-base",
            &bind.to_string(),
            "--gcs-bind-base",
            &gcs_bind.to_string(),
        ])
        .args([
            "--gcs",
            &format!("127.0.0.1:{gcs_sink}"),
            "--threads",
            &a.threads.to_string(),
        ])
        .args(["--profile", &a.profile])
        .args(if a.fleet_link {
            vec![
                "--fleet-link".to_string(),
                format!("127.0.0.1:{bind}"),
                "--fleet-remote".to_string(),
                format!("127.0.0.1:{api}"),
                "--fleet-max-datagram".to_string(),
                a.fleet_max_datagram.to_string(),
            ]
        } else {
            Vec::new()
        })
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(sitl_log(n))?)
        .spawn()
        .with_context(|| {
            format!(
                "starting {} (build it: cargo build --release -p sitl)",
                a.sitl.display()
            )
        })?;
    let out = child.stdout.take().context("sitl stdout")?;
    let child = SitlChild(child);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if line.starts_with("READY") && tx.send(()).is_err() {
                break;
            }
        }
    });
    let deadline = Instant::now() + Duration::from_secs(60);
    for k in 0..n {
        let left = deadline.saturating_duration_since(Instant::now());
        rx.recv_timeout(left)
            .map_err(|_| anyhow::anyhow!("sitl printed {k} of {n} READY lines within 60 s"))?;
    }
    Ok(child)
}

/// On-CPU seconds (user + system) of a process so far, from /proc/<pid>/stat (Linux; 0 elsewhere).
fn cpu_s(pid: &str) -> f64 {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return 0.0;
    };
    // Fields after the ")" closing the command name: state is field 3, utime 14, stime 15.
    let Some(rest) = stat.rsplit_once(')').map(|r| r.1) else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // USER_HZ is 100 on every Linux configuration that matters here.
    (tick(11) + tick(12)) / 100.0
}

struct Outcome {
    /// Fraction of one core used over the window by sitl and by this (offboard) process.
    cpu_sitl: f64,
    cpu_offboard: f64,
    /// Datagrams per second the offboard side received over the window.
    rx_datagrams_per_s: f64,
    /// Datagrams per second the offboard side sent over the window.
    tx_datagrams_per_s: f64,
    speedup_min: f64,
    speedup_median: f64,
    max_gap_ms: f64,
    worst_vehicle: usize,
    lat: (f64, f64, usize),
    rx_per_s: f64,
}

fn run_size(
    a: &Args,
    rt: &tokio::runtime::Runtime,
    n: usize,
    base: u16,
) -> anyhow::Result<Outcome> {
    // Ports: four blocks of n (API remote, API bind, GCS bind, GCS sink); the fleet link needs
    // one port each for the two fleet sockets and a block of n for the GCS binds.
    let (api, bind, gcs_bind, gcs_sink) = if a.fleet_link {
        (base, base + 1, base + 2, base + 2 + n as u16)
    } else {
        (
            base,
            base + n as u16,
            base + 2 * n as u16,
            base + 3 * n as u16,
        )
    };
    let sitl = start_sitl(a, n, api, bind, gcs_bind, gcs_sink)?;
    let sitl_pid = sitl.0.id().to_string();
    let _sink = UdpSocket::bind(("127.0.0.1", gcs_sink))?; // the GCS link's default remote
    let config = if a.fleet_link {
        let addr = |p: u16| std::net::SocketAddr::from(([127, 0, 0, 1], p));
        let mut c = FleetConfig::fleet_link(n, addr(api), addr(bind));
        if let Some(fl) = c.fleet_link.as_mut() {
            fl.max_datagram = a.fleet_max_datagram;
        }
        c
    } else {
        FleetConfig::local(n, api)
    };
    let fleet = Arc::new(rt.block_on(Fleet::connect(config))?);
    rt.block_on(fleet.wait_connected(Duration::from_secs(60)))?;

    // Silence the GCS link (idempotent commands, sent three times; acks are not needed).
    let gcs_cmd = UdpSocket::bind("127.0.0.1:0")?;
    let mut enc = Encoder::new(250, 191);
    let mut buf = Vec::new();
    for _ in 0..3 {
        for i in 0..n {
            for id in OFF_STREAMS.iter().chain(&[0, 30, 32]) {
                buf.clear();
                let target = Target {
                    system: proto::vehicle_sysid(i),
                    component: 1,
                };
                let params = [*id as f32, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
                enc.encode(
                    &Outbound::CommandLong {
                        target,
                        command: SET_MESSAGE_INTERVAL,
                        confirmation: 0,
                        params,
                    },
                    &mut buf,
                );
                let _ = gcs_cmd.send_to(&buf, ("127.0.0.1", gcs_bind + i as u16));
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }

    // Formation: the spawn grid (3 m, rows of ceil(sqrt N)) at 2.5 m height; ring graph.
    let views = fleet.views();
    let h: Vec<[f64; CHANNELS]> = views
        .iter()
        .map(|v| [v.p_n[0], v.p_n[1], -2.5, 0.0, 0.0, 0.0])
        .collect();
    let scn = offboard::scenario::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/paper-case-study.toml"
    )))
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    let edges: Vec<Edge> = if n >= 3 {
        (0..n)
            .map(|k| Edge {
                i: k,
                j: (k + 1) % n,
                w: 1.0,
            })
            .collect()
    } else {
        (1..n)
            .map(|k| Edge {
                i: k - 1,
                j: k,
                w: 1.0,
            })
            .collect()
    };
    let mut pin = vec![0.0; n];
    pin[0] = 1.0;
    let graph = Graph::new(n, edges, pin)?;
    let dt = 0.02;
    let c = &scn.controller;
    let mut ctrl = FormationController::new(
        &graph,
        &c.channels,
        c.beta,
        c.feedforward,
        dt,
        c.discretisation,
    )?;

    // API link streams, OFFBOARD, arm: every vehicle at once (tasks), resent by the fleet.
    for (i, hi) in h.iter().enumerate() {
        fleet.stream_pose(i, Some((*hi).into()))?;
    }
    let set: Vec<_> = (0..n)
        .map(|i| {
            let f = fleet.clone();
            rt.spawn(async move {
                for id in OFF_STREAMS {
                    let hz = if i < PROBES && id == 85 { 1000.0 } else { 0.0 };
                    f.set_message_rate(i, id, hz).await?;
                }
                f.set_message_rate(i, 32, 50.0).await?;
                f.set_message_rate(i, 30, 50.0).await?;
                // Again, both in one datagram: the vehicle sets both intervals in the same step,
                // so the two streams share phase and one datagram per 20 ms (the acked pair
                // above came a round trip apart). Acks of this pair are not awaited.
                let target = f.target(i)?;
                let interval = |id: u32| Outbound::CommandLong {
                    target,
                    command: SET_MESSAGE_INTERVAL,
                    confirmation: 0,
                    params: [id as f32, 20_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                };
                f.send_batch(i, &[interval(32), interval(30)])?;
                // A loaded machine can stall sitl for seconds while thousands of vehicles
                // answer at once: a timed-out mode change or arm is asked again (both are
                // idempotent), up to 3 times.
                let mut tries = 0;
                loop {
                    tries += 1;
                    let r = match f.set_mode(i, FlightMode::Offboard).await {
                        Ok(()) => f.arm(i, true).await,
                        Err(e) => Err(e),
                    };
                    if r.is_ok() || tries >= 3 {
                        break r;
                    }
                }
            })
        })
        .collect();
    for (i, t) in set.into_iter().enumerate() {
        rt.block_on(t)?
            .with_context(|| format!("vehicle {i}: OFFBOARD / arm"))?;
    }
    for i in 0..n {
        fleet.stream_pose(i, None)?;
    }

    // Per-vehicle telemetry tracking from the views the control loop reads anyway (no task per
    // vehicle, no extra clone). Gaps: the fleet's receive side keeps each vehicle's longest
    // interval between two LOCAL_POSITION_NED arrivals (`position_gap_max_s`, reset at the
    // window start). Speed-up: (arrival time, time_boot_ms) of the first and last position the
    // loop saw in the window.
    let wall0 = Instant::now();
    let fleet_t0 = fleet.now_s();
    let mut tracks = vec![Track::default(); n];

    // Latency probes: the first echo carrying the marker.
    let lat: Arc<Mutex<Vec<f64>>> = Arc::new(Mutex::new(Vec::new()));

    // The 50 Hz control loop on this thread.
    let settle_s = a.settle_s;
    let mut y = vec![[0.0; CHANNELS]; n];
    let mut u = vec![[0.0; CHANNELS]; n];
    let mut tick = Instant::now();
    let mut k: u64 = 0;
    let t_end = settle_s + a.seconds;
    let mut window_wall0: Option<f64> = None;
    // Datagrams received and sent by offboard: on the fleet link its counters; on the ports,
    // the per-vehicle parsers' datagram counts and one datagram per setpoint sent.
    let mut setpoints_sent: u64 = 0;
    let rx_datagrams = |f: &Fleet| -> u64 {
        match f.fleet_link_stats() {
            Some(s) => s.rx.datagrams,
            None => f.views().iter().map(|v| v.rx_stats.datagrams).sum(),
        }
    };
    let tx_datagrams = |f: &Fleet, setpoints: u64| -> u64 {
        f.fleet_link_stats().map_or(setpoints, |s| s.datagrams_sent)
    };
    let mut cpu0 = (0.0, 0.0, 0u64, 0u64);
    loop {
        let t = wall0.elapsed().as_secs_f64();
        if t >= t_end {
            break;
        }
        if t >= settle_s && window_wall0.is_none() {
            window_wall0 = Some(t);
            fleet.reset_position_gaps();
            cpu0 = (
                cpu_s(&sitl_pid),
                cpu_s("self"),
                rx_datagrams(&fleet),
                tx_datagrams(&fleet, setpoints_sent),
            );
        }
        let in_window = window_wall0.is_some();
        let mut stale = 0usize;
        let mut stale_half = [0usize; 2];
        for (i, (yi, tr)) in y.iter_mut().zip(&mut tracks).enumerate() {
            let v = fleet.view(i);
            *yi = v.pose();
            // Arrival times on the bench's clock (the fleet's clock started fleet_t0 earlier).
            if v.position_rx.is_some_and(|r| t - (r - fleet_t0) > 0.1) {
                stale += 1;
                stale_half[usize::from(2 * i >= n)] += 1;
            }
            if let (true, Some(rx)) = (in_window, v.position_rx.map(|r| r - fleet_t0)) {
                if v.position_gap_max_s > tr.max_gap_s {
                    tr.max_gap_s = v.position_gap_max_s;
                    tr.max_gap_at = rx - window_wall0.unwrap_or(0.0);
                }
                if tr.last.is_none_or(|(w, _)| rx > w) {
                    if tr.first.is_none() && rx >= window_wall0.unwrap_or(0.0) {
                        tr.first = Some((rx, v.time_boot_ms));
                    }
                    if tr.first.is_some() {
                        tr.last = Some((rx, v.time_boot_ms));
                    }
                }
            }
        }
        let w = std::f64::consts::TAU / 30.0;
        let r = [(w * t).cos() - 1.0, (w * t).sin(), 0.0, 0.0, 0.0, 0.0];
        if a.stale_log && stale > n / 10 {
            eprintln!("  t={t:.2} s: {stale} vehicles without a position for 100 ms (first/second half {stale_half:?})");
        }
        ctrl.step(&y, &h, &r, &mut u);
        for (i, ui) in u.iter_mut().enumerate() {
            if i < PROBES {
                // Unique marker over 16 ticks (320 ms, beyond the 200 ms wait): x_d rounded to
                // 1 mm plus (k mod 16) x 50 µm, compared as the f32 on the wire.
                ui[0] = (ui[0] * 1e3).round() * 1e-3 + (k % 16) as f64 * DITHER_M;
                let marker = ui[0] as f32;
                let sent = Instant::now();
                let _ = fleet.send_pose_setpoint(i, *ui);
                let (f, l) = (fleet.clone(), lat.clone());
                rt.spawn(async move {
                    let echo = |v: &offboard::fleet::VehicleView| {
                        v.position_target
                            .and_then(|p| p.position)
                            .is_some_and(|p| p[0] as f32 == marker)
                    };
                    if f.wait_for(i, "echo", Duration::from_millis(200), echo)
                        .await
                        .is_ok()
                    {
                        let ms = sent.elapsed().as_secs_f64() * 1e3;
                        l.lock().unwrap_or_else(|e| e.into_inner()).push(ms);
                    }
                });
            } else {
                let _ = fleet.send_pose_setpoint(i, *ui);
            }
        }
        // The tick's setpoints leave together (fleet link: packed into few datagrams).
        fleet.flush();
        setpoints_sent += n as u64;
        k += 1;
        tick += Duration::from_secs_f64(dt);
        let now = Instant::now();
        if tick > now {
            std::thread::sleep(tick - now);
        } else if now - tick > Duration::from_millis(100) {
            tick = now; // fell far behind: do not burst
        }
    }
    let win_s = wall0.elapsed().as_secs_f64() - window_wall0.unwrap_or(0.0);
    let cpu_sitl = (cpu_s(&sitl_pid) - cpu0.0) / win_s;
    let cpu_offboard = (cpu_s("self") - cpu0.1) / win_s;
    let rx_datagrams_per_s = (rx_datagrams(&fleet) - cpu0.2) as f64 / win_s;
    let tx_datagrams_per_s = (tx_datagrams(&fleet, setpoints_sent) - cpu0.3) as f64 / win_s;
    if let Some(s) = fleet.fleet_link_stats() {
        eprintln!(
            "  {n} vehicles: fleet link (offboard side): received {}; sent {} datagrams, {} records, {} send errors",
            s.rx, s.datagrams_sent, s.records_sent, s.send_errors
        );
    }
    let rx_total: u64 = fleet.views().iter().map(|v| v.rx_count).sum();
    let elapsed = wall0.elapsed().as_secs_f64();
    let mut speedups = Vec::with_capacity(n);
    let (mut max_gap, mut worst) = (0.0f64, 0usize);
    for (i, t) in tracks.iter().enumerate() {
        let s = match (t.first, t.last) {
            (Some((w0, b0)), Some((w1, b1))) if w1 > w0 => {
                f64::from(b1.wrapping_sub(b0)) * 1e-3 / (w1 - w0)
            }
            _ => 0.0,
        };
        speedups.push(s);
        // A vehicle silent since its last datagram counts its silence too.
        let tail = t
            .last
            .map_or(a.seconds, |(w, _)| (settle_s + a.seconds) - w);
        let g = t.max_gap_s.max(tail);
        if g > max_gap {
            max_gap = g;
            worst = i;
        }
    }
    // How widespread the gaps are: one stalled process shows in every vehicle at once.
    let mut gaps: Vec<f64> = tracks.iter().map(|t| t.max_gap_s * 1e3).collect();
    let over = gaps.iter().filter(|g| **g > 100.0).count();
    let (gap_med, gap_p99) = median_p99(&mut gaps);
    // When the largest gaps ended (window s): all at once = one stall of a whole process.
    let mut at: Vec<f64> = tracks
        .iter()
        .filter(|t| t.max_gap_s > 0.1)
        .map(|t| t.max_gap_at)
        .collect();
    let (at_med, _) = median_p99(&mut at);
    let at_span = at.last().copied().unwrap_or(f64::NAN) - at.first().copied().unwrap_or(f64::NAN);
    let speedup_min = speedups.iter().copied().fold(f64::INFINITY, f64::min);
    let (speedup_median, _) = median_p99(&mut speedups);
    let mut l = lat.lock().unwrap_or_else(|e| e.into_inner()).clone();
    let count = l.len();
    let (m, p) = median_p99(&mut l);
    // Land nobody: killing sitl ends the run (this is a benchmark, not a flight).
    drop(fleet);
    drop(sitl);
    eprintln!("  {n} vehicles: per-vehicle max gap median {gap_med:.1} ms, p99 {gap_p99:.1} ms, {over} vehicles with a gap > 100 ms (ending at window s {at_med:.2}, spread {at_span:.2} s)");
    Ok(Outcome {
        cpu_sitl,
        cpu_offboard,
        rx_datagrams_per_s,
        tx_datagrams_per_s,
        speedup_min,
        speedup_median,
        max_gap_ms: max_gap * 1e3,
        worst_vehicle: worst,
        lat: (m, p, count),
        rx_per_s: rx_total as f64 / elapsed,
    })
}

fn main() -> anyhow::Result<()> {
    let a = parse_args()?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?;
    println!(
        "{:>8} {:>8} {:>11} {:>14} {:>11} {:>13} {:>14} {:>11} {:>8} {:>5}",
        "vehicles",
        "window_s",
        "speedup_min",
        "speedup_median",
        "max_gap_ms",
        "worst_vehicle",
        "latency_med_ms",
        "latency_p99",
        "samples",
        "held"
    );
    let mut best = 0;
    let mut base = a.port_base;
    for &n in &a.vehicles {
        let span = if a.fleet_link { n + 3 } else { 4 * n } + 1;
        if usize::from(base) + span > 65535 {
            anyhow::bail!("--port-base too high for {n} vehicles");
        }
        let o = run_size(&a, &rt, n, base)?;
        base += span as u16;
        let held = o.speedup_min >= 0.99 && o.max_gap_ms <= 100.0;
        let log = std::fs::read_to_string(sitl_log(n)).unwrap_or_default();
        let lag_lines = log
            .lines()
            .filter(|l| l.contains("behind real time"))
            .count();
        // sitl's rate-limited (1/s) report of a stepping iteration that came > 80 ms late.
        let stall_lines = log
            .lines()
            .filter(|l| l.contains("one stepping iteration took"))
            .count();
        if held {
            best = n;
        }
        println!(
            "{n:>8} {:>8.0} {:>11.3} {:>14.3} {:>11.1} {:>13} {:>14.2} {:>11.2} {:>8} {:>5}   (rx {:.0} msg/s, {:.0} datagrams/s; tx {:.0} datagrams/s; cpu sitl {:.2} offboard {:.2} cores; sitl lag lines {}, stall lines {})",
            a.seconds,
            o.speedup_min,
            o.speedup_median,
            o.max_gap_ms,
            o.worst_vehicle,
            o.lat.0,
            o.lat.1,
            o.lat.2,
            if held { "yes" } else { "no" },
            o.rx_per_s,
            o.rx_datagrams_per_s,
            o.tx_datagrams_per_s,
            o.cpu_sitl,
            o.cpu_offboard,
            lag_lines,
            stall_lines
        );
    }
    println!("largest fleet held at real time (speed-up >= 0.99, no gap > 100 ms): {best}");
    Ok(())
}
