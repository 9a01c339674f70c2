//! Wire throughput benchmark: encode the vehicle's 50 Hz telemetry mix, then parse + translate
//! it, and print frames per second (median of 5 runs). `cargo run --release -p proto --example wire_bench`

use std::time::Instant;

use proto::*;

fn main() {
    let msgs = [
        Outbound::LocalPositionNed(LocalPosition {
            time_boot_ms: 1,
            p_n: [1.0, 2.0, -3.0],
            v_n: [0.1, 0.2, 0.3],
        }),
        Outbound::Attitude(AttitudeEuler {
            time_boot_ms: 1,
            euler: [0.01, 0.02, 0.3],
            w_b: [0.0; 3],
        }),
        Outbound::AttitudeQuaternion(AttitudeQuaternion {
            time_boot_ms: 1,
            q_nb: [1.0, 0.0, 0.0, 0.0],
            w_b: [0.0; 3],
        }),
        Outbound::ActuatorOutputStatus(ActuatorOutputs {
            time_usec: 1,
            omega: [662.0; 3],
            alpha: [0.0485; 3],
        }),
        Outbound::SetPositionTargetLocalNed {
            time_boot_ms: 1,
            target: Target {
                system: 1,
                component: 1,
            },
            frame: SetpointFrame::LocalNed,
            setpoint: PositionTarget {
                position: Some([1.0, 2.0, -2.0]),
                yaw: Some(0.0),
                ..Default::default()
            },
        },
    ];
    let n = 200_000;
    let mut enc_rates = Vec::new();
    let mut dec_rates = Vec::new();
    for _ in 0..5 {
        let mut e = Encoder::new(1, 1);
        let mut buf = Vec::with_capacity(64 * n);
        let t = Instant::now();
        for k in 0..n {
            e.encode(&msgs[k % msgs.len()], &mut buf);
        }
        enc_rates.push(n as f64 / t.elapsed().as_secs_f64());

        let mut p = FrameParser::new();
        let mut frames = Vec::with_capacity(64);
        let mut ok = 0usize;
        // Datagrams of 8 frames, as a telemetry tick would send.
        let mut i = 0;
        let mut chunk_end = Vec::new();
        let mut pos = 0;
        while pos < buf.len() {
            let len = 12 + usize::from(buf[pos + 1]);
            pos += len;
            i += 1;
            if i % 8 == 0 {
                chunk_end.push(pos);
            }
        }
        chunk_end.push(buf.len());
        let t = Instant::now();
        let mut start = 0;
        for &end in &chunk_end {
            frames.clear();
            p.parse(&buf[start..end], &mut frames);
            for f in &frames {
                if translate(f, 1).is_ok() || translate_telemetry(f).is_some() {
                    ok += 1;
                }
            }
            start = end;
        }
        assert_eq!(ok, n);
        dec_rates.push(n as f64 / t.elapsed().as_secs_f64());
    }
    enc_rates.sort_by(f64::total_cmp);
    dec_rates.sort_by(f64::total_cmp);
    println!(
        "encode:            {:>12.0} frames/s (median of 5, {n} frames each)",
        enc_rates[2]
    );
    println!(
        "parse + translate: {:>12.0} frames/s (median of 5, datagrams of 8 frames)",
        dec_rates[2]
    );
}
