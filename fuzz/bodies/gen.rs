//! Deterministic input generator for the fuzz bodies: valid frames a client would send (commands,
//! modes, setpoints, params), then mutated (byte flips with the CRC fixed so the payload reaches
//! the translator, bad CRCs, truncation, oversize, wrong versions, random bytes, concatenations).
//! Used by the CI smoke tests (no nightly) and to seed the cargo-fuzz corpora.

#![allow(dead_code)]

use proto::types::{ControllerKind, ParamValue, PositionTarget, SetpointFrame, Target};
use proto::wire::{crc16, ids, Encoder, Outbound};

/// xorshift64*: small, seeded, no dependency.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    pub fn byte(&mut self) -> u8 {
        self.next() as u8
    }
    pub fn f32(&mut self) -> f32 {
        match self.below(8) {
            0 => f32::NAN,
            1 => f32::INFINITY,
            2 => -f32::MAX,
            3 => 0.0,
            4 => f32::from_bits(self.next() as u32),
            _ => (self.below(2001) as f32 - 1000.0) / 10.0,
        }
    }
}

const CMDS: [u16; 12] = [400, 176, 22, 21, 511, 512, 520, 519, 410, 20, 300, 0];

/// One valid frame a client could send to vehicle 1 (values random, some out of range).
pub fn valid_frame(r: &mut Rng, enc: &mut Encoder, out: &mut Vec<u8>) {
    let target = Target {
        system: [1, 0, 2][r.below(3)],
        component: [1, 0, 5][r.below(3)],
    };
    let mut p = [0f32; 7];
    for x in &mut p {
        *x = r.f32();
    }
    let opt3 = |r: &mut Rng| {
        if r.below(3) == 0 {
            None
        } else {
            Some([r.f32() as f64, r.f32() as f64, r.f32() as f64])
        }
    };
    let msg = match r.below(10) {
        0 => Outbound::CommandLong {
            target,
            command: CMDS[r.below(CMDS.len())],
            confirmation: r.byte(),
            params: p,
        },
        1 => Outbound::CommandLong {
            target,
            command: 400,
            confirmation: 0,
            params: [1.0, [0.0, 21196.0][r.below(2)], 0.0, 0.0, 0.0, 0.0, 0.0],
        },
        2 => Outbound::CommandLong {
            target,
            command: 176,
            confirmation: 0,
            params: [
                1.0,
                r.below(8) as f32,
                r.below(8) as f32,
                0.0,
                0.0,
                0.0,
                f32::NAN,
            ],
        },
        3 => Outbound::CommandInt {
            target,
            command: CMDS[r.below(CMDS.len())],
            frame: r.byte(),
            params: [p[0], p[1], p[2], p[3]],
            x: r.next() as i32,
            y: r.next() as i32,
            z: p[6],
        },
        4 => Outbound::SetMode {
            target_system: target.system,
            custom_mode: (r.below(8) as u32) << 16 | (r.below(8) as u32) << 24,
        },
        5 => Outbound::SetPositionTargetLocalNed {
            time_boot_ms: r.next() as u32,
            target,
            frame: if r.below(4) == 0 {
                SetpointFrame::BodyNed
            } else {
                SetpointFrame::LocalNed
            },
            setpoint: PositionTarget {
                position: opt3(r),
                velocity: opt3(r),
                acceleration: opt3(r),
                yaw: if r.below(2) == 0 {
                    None
                } else {
                    Some(r.f32() as f64)
                },
                yaw_rate: None,
            },
        },
        6 => Outbound::ParamSet {
            target,
            name: [
                "MPC_XY_CRUISE",
                "VEH_MASS",
                "SMC_X_K",
                "COM_OF_LOSS_T",
                "WIND_GUST",
                "SMC_LAW",
                "NOPE",
            ][r.below(7)]
            .to_string(),
            value: if r.below(2) == 0 {
                ParamValue::Real32(r.f32())
            } else {
                ParamValue::Int32(r.next() as i32)
            },
        },
        7 => Outbound::ParamRequestRead {
            target,
            name: Some("SMC_Z_K".into()),
            index: r.next() as i16,
        },
        8 => Outbound::ParamRequestList { target },
        _ => Outbound::ControllerHeartbeat(ControllerKind::Gcs),
    };
    enc.encode(&msg, out);
}

/// Recomputes the CRC of the v1/v2 frame at `f[0..]` (length from its header, clamped).
pub fn fix_crc(f: &mut [u8]) {
    let v2 = f.first() == Some(&0xFD);
    let hlen = if v2 { 10 } else { 6 };
    if f.len() < hlen + 2 {
        return;
    }
    let plen = usize::from(f[1]).min(f.len() - hlen - 2);
    let id = if v2 {
        u32::from_le_bytes([f[7], f[8], f[9], 0])
    } else {
        u32::from(f[5])
    };
    let crc = crc16(&f[1..hlen + plen], ids::crc_extra(id).unwrap_or(0));
    f[hlen + plen..hlen + plen + 2].copy_from_slice(&crc.to_le_bytes());
}

/// One datagram: valid, mutated, or garbage.
pub fn datagram(r: &mut Rng, enc: &mut Encoder) -> Vec<u8> {
    let mut d = Vec::new();
    match r.below(10) {
        0 => d.extend((0..r.below(300)).map(|_| r.byte())),
        1 => {
            // Several valid frames in one datagram.
            for _ in 0..1 + r.below(5) {
                valid_frame(r, enc, &mut d);
            }
        }
        kind => {
            valid_frame(r, enc, &mut d);
            let n = d.len();
            match kind {
                2 | 3 => {
                    // Payload bytes changed, CRC fixed: reaches the translator.
                    for _ in 0..1 + r.below(4) {
                        let i = 10.min(n - 1) + r.below(n.saturating_sub(12).max(1));
                        d[i.min(n - 1)] = r.byte();
                    }
                    fix_crc(&mut d);
                }
                4 => {
                    let i = r.below(n);
                    d[i] ^= 1 << r.below(8); // bad CRC (or header)
                }
                5 => d.truncate(r.below(n)),
                6 => d.extend((0..r.below(2000)).map(|_| r.byte())), // oversized
                7 => {
                    d[0] = [0xFE, 0x00, 0xFD][r.below(3)]; // wrong version
                    d[2] = r.byte(); // incompat flags (signed bit: a signature that is not there)
                    fix_crc(&mut d);
                }
                8 => {
                    d[1] = r.byte(); // lying length
                    fix_crc(&mut d);
                }
                _ => {
                    let cut = r.below(n);
                    let tail = d.split_off(cut);
                    d.extend((0..r.below(20)).map(|_| r.byte()));
                    d.extend(tail);
                }
            }
        }
    }
    d
}

/// Input for the vehicle body: flags byte, then (u16 length, datagram) records.
pub fn vehicle_input(r: &mut Rng, enc: &mut Encoder) -> Vec<u8> {
    let mut v = vec![r.byte()];
    for _ in 0..1 + r.below(6) {
        let d = datagram(r, enc);
        let len = d.len().min(u16::MAX as usize);
        v.extend_from_slice(&(len as u16).to_le_bytes());
        v.push(r.byte()); // link and steps
        v.extend_from_slice(&d[..len]);
    }
    v
}

/// A text mutation of `base` (TOML): flipped bytes, deleted or duplicated lines, odd numbers.
/// `big` allows huge integers (2^20, 2^32 - 1); off for scenarios, where an agent count of 2^20
/// is a (bounded-by-nothing) eigenvalue problem rather than a parser test.
pub fn mutate_text(r: &mut Rng, base: &str, big: bool) -> Vec<u8> {
    const ODD: [&str; 17] = [
        "nan",
        "inf",
        "-inf",
        "1e308",
        "-1e308",
        "0",
        "-0.0",
        "1e-320",
        "\"x\"",
        "[]",
        "1e18",
        "1e9",
        "1e12",
        "1e-300",
        "1e30",
        "\"NaN\"",
        "18446744073709551615",
    ];
    let mut lines: Vec<String> = base.lines().map(str::to_string).collect();
    for _ in 0..1 + r.below(4) {
        if lines.is_empty() {
            break;
        }
        let i = r.below(lines.len());
        match r.below(5) {
            0 => {
                lines.remove(i);
            }
            1 => {
                let l = lines[i].clone();
                lines.insert(i, l);
            }
            2 => {
                if let Some(eq) = lines[i].find('=') {
                    lines[i] = format!("{}= {}", &lines[i][..eq], ODD[r.below(ODD.len())]);
                }
            }
            3 => {
                let mut b = lines[i].clone().into_bytes();
                if !b.is_empty() {
                    let j = r.below(b.len());
                    b[j] = r.byte();
                }
                lines[i] = String::from_utf8_lossy(&b).into_owned();
            }
            _ => {
                // Replace a number by a random one (sizes, counts, gains).
                let l = &lines[i];
                if let Some(p) = l.find(|c: char| c.is_ascii_digit()) {
                    let end = l[p..]
                        .find(|c: char| !c.is_ascii_digit() && c != '.')
                        .map_or(l.len(), |e| p + e);
                    let n = if big {
                        [0u64, 1, 2, 1000, 1 << 20, u32::MAX as u64][r.below(6)]
                    } else {
                        [0u64, 1, 2, 3, 7, 12][r.below(6)]
                    };
                    lines[i] = format!("{}{}{}", &l[..p], n, &l[end..]);
                }
            }
        }
    }
    lines.join("\n").into_bytes()
}
