//! MAVLink 2 message signing (MAVLINK_CLIENTS §8): keys (file: 32 raw bytes or 64 hex chars),
//! signing outgoing frames, verifying incoming ones with per-stream replay protection. Pure: the
//! wall clock comes in as a parameter. The key never appears in Debug output or logs.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::wire::frame::{crc16, Frame, IFLAG_SIGNED, MAX_FRAME_LEN};
use crate::wire::{ids, Rejected};

/// Seconds from the Unix epoch to 2015-01-01 00:00 UTC, the signing timestamp origin.
pub const SIGNING_EPOCH_UNIX_S: u64 = 1_420_070_400;

/// Signing timestamp (10 µs units since 2015-01-01) of a Unix time in µs.
pub fn signing_timestamp(unix_usec: u64) -> u64 {
    unix_usec.saturating_sub(SIGNING_EPOCH_UNIX_S * 1_000_000) / 10
}

/// A 32-byte MAVLink 2 secret key. `Debug` prints no key material.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey([u8; 32]);

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SigningKey(<redacted>)")
    }
}

/// Why a key could not be loaded.
#[derive(Debug)]
pub enum KeyError {
    /// The key file could not be read.
    Io {
        /// The key file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Neither 32 raw bytes nor 64 hex characters (length after trimming whitespace).
    BadLength {
        /// The key file.
        path: PathBuf,
        /// Its length in bytes after trimming.
        len: usize,
    },
    /// 64 characters, but not all hex digits.
    BadHex {
        /// The key file.
        path: PathBuf,
    },
}

impl std::fmt::Display for KeyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            KeyError::Io { path, source } => write!(f, "signing key {}: {source}", path.display()),
            KeyError::BadLength { path, len } => write!(
                f,
                "signing key {}: {len} bytes; expected 32 raw bytes or 64 hex characters",
                path.display()
            ),
            KeyError::BadHex { path } => write!(
                f,
                "signing key {}: 64 characters but not all hex digits",
                path.display()
            ),
        }
    }
}

impl std::error::Error for KeyError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            KeyError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

impl SigningKey {
    /// A key from its 32 raw bytes.
    pub fn from_bytes(key: [u8; 32]) -> SigningKey {
        SigningKey(key)
    }

    /// The key bytes, for persisting a key received by SETUP_SIGNING. Never log them.
    pub fn expose_secret(&self) -> &[u8; 32] {
        &self.0
    }

    /// An all-zero key means "signing disabled" (SETUP_SIGNING convention).
    pub fn is_zero(&self) -> bool {
        self.0.iter().all(|&b| b == 0)
    }

    /// Parse file contents: exactly 32 raw bytes, or 64 hex characters (surrounding whitespace,
    /// e.g. a trailing newline, ignored).
    ///
    /// # Errors
    /// [`KeyError::BadLength`] / [`KeyError::BadHex`] (with `path` as given for the message).
    pub fn parse(bytes: &[u8], path: &Path) -> Result<SigningKey, KeyError> {
        if bytes.len() == 32 {
            let mut k = [0u8; 32];
            k.copy_from_slice(bytes);
            return Ok(SigningKey(k));
        }
        let t = bytes.trim_ascii();
        if t.len() != 64 {
            return Err(KeyError::BadLength {
                path: path.to_path_buf(),
                len: t.len(),
            });
        }
        let mut k = [0u8; 32];
        for (i, pair) in t.chunks(2).enumerate() {
            let hex = |c: u8| (c as char).to_digit(16);
            match (hex(pair[0]), hex(pair[1])) {
                (Some(h), Some(l)) => k[i] = (h * 16 + l) as u8,
                _ => {
                    return Err(KeyError::BadHex {
                        path: path.to_path_buf(),
                    })
                }
            }
        }
        Ok(SigningKey(k))
    }

    /// Read a key file (32 raw bytes or 64 hex characters).
    ///
    /// # Errors
    /// [`KeyError`] naming the file.
    pub fn from_file(path: &Path) -> Result<SigningKey, KeyError> {
        let bytes = std::fs::read(path).map_err(|source| KeyError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        SigningKey::parse(&bytes, path)
    }
}

/// The 6-byte signature of one signed frame (STX .. CRC, link_id, timestamp[6], signature[6]);
/// the signature bytes themselves are not read.
fn signature_of(key: &SigningKey, frame: &[u8]) -> [u8; 6] {
    // The crate's MAVLinkV2MessageRaw computes sha256(key | header | payload | crc | link | ts).
    let mut raw = [0u8; mavlink::consts::MAX_FRAME_SIZE];
    let n = frame.len().min(MAX_FRAME_LEN);
    raw[..n].copy_from_slice(&frame[..n]);
    let msg = mavlink::MAVLinkV2MessageRaw::from_bytes_unparsed(raw);
    let mut out = [0u8; 6];
    msg.calculate_signature(key.expose_secret(), &mut out);
    out
}

/// `a == b` in time independent of where they differ: a comparison that stops at the first
/// differing byte tells a forger with a stopwatch how many leading signature bytes are right.
/// `black_box` keeps the optimiser from turning the fold back into an early exit.
pub fn ct_eq(a: &[u8; 6], b: &[u8; 6]) -> bool {
    let diff = a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y));
    std::hint::black_box(diff) == 0
}

/// Signs outgoing frames: link id, and a timestamp strictly increasing per frame.
#[derive(Debug, Clone)]
pub struct Signer {
    key: SigningKey,
    /// MAVLink 2 link id put into each signature block.
    pub link_id: u8,
    last_timestamp: u64,
}

impl Signer {
    /// `initial_timestamp` (signing units) lets a restart continue above a persisted value.
    pub fn new(key: SigningKey, link_id: u8, initial_timestamp: u64) -> Signer {
        Signer {
            key,
            link_id,
            last_timestamp: initial_timestamp,
        }
    }

    /// Last timestamp used (persist it to survive restarts).
    pub fn last_timestamp(&self) -> u64 {
        self.last_timestamp
    }

    /// `out[start..]` is one frame with the signed flag set: append the 13-byte signature block.
    pub(crate) fn append_signature(&mut self, out: &mut Vec<u8>, start: usize, now_unix_usec: u64) {
        let ts = signing_timestamp(now_unix_usec).max(self.last_timestamp + 1);
        self.last_timestamp = ts;
        out.push(self.link_id);
        out.extend_from_slice(&ts.to_le_bytes()[..6]);
        out.extend_from_slice(&[0u8; 6]);
        let sig = signature_of(&self.key, &out[start..]);
        let n = out.len();
        out[n - 6..].copy_from_slice(&sig);
    }
}

/// Receive-side signing policy for one link.
#[derive(Debug, Clone)]
pub struct Verifier {
    key: SigningKey,
    /// Accept every unsigned frame (e.g. a local MAVSDK link; MAVSDK cannot sign).
    pub accept_unsigned: bool,
    /// Last accepted timestamp per (link_id, sysid, compid).
    streams: HashMap<(u8, u8, u8), u64>,
}

/// Messages accepted unsigned even when signing is enforced (PX4's list, MAVLINK_CLIENTS §8.4).
pub const UNSIGNED_ALLOWED: [u32; 4] = [
    ids::HEARTBEAT,
    ids::RADIO_STATUS,
    ids::ADSB_VEHICLE,
    ids::COLLISION,
];

impl Verifier {
    /// Checks signatures with `key`; `accept_unsigned` lets unsigned frames through as well.
    pub fn new(key: SigningKey, accept_unsigned: bool) -> Verifier {
        Verifier {
            key,
            accept_unsigned,
            streams: HashMap::new(),
        }
    }

    /// Check one frame at wall time `now_unix_usec`; a valid signature advances its stream.
    ///
    /// # Errors
    /// [`Rejected::Unsigned`], [`Rejected::BadSignature`] or [`Rejected::Replay`].
    pub fn check(&mut self, frame: &Frame, now_unix_usec: u64) -> Result<(), Rejected> {
        let Some(sig) = frame.signature() else {
            return if self.accept_unsigned || UNSIGNED_ALLOWED.contains(&frame.msg_id()) {
                Ok(())
            } else {
                Err(Rejected::Unsigned)
            };
        };
        let key = (sig.link_id, frame.header.sysid, frame.header.compid);
        match self.streams.get(&key) {
            Some(&last) if sig.timestamp <= last => return Err(Rejected::Replay),
            None if sig.timestamp + 6_000_000 < signing_timestamp(now_unix_usec) => {
                return Err(Rejected::Replay)
            }
            _ => {}
        }
        let raw = frame.raw();
        let expect = signature_of(&self.key, raw);
        if !ct_eq(&expect, &sig.signature) {
            return Err(Rejected::BadSignature);
        }
        self.streams.insert(key, sig.timestamp);
        Ok(())
    }
}

/// Re-sign a frame (tests, tools): set the signed flag, fix the CRC and append a signature.
pub fn sign_frame(unsigned: &[u8], signer: &mut Signer, now_unix_usec: u64, out: &mut Vec<u8>) {
    let start = out.len();
    out.extend_from_slice(unsigned);
    if unsigned.len() < 12 || unsigned[0] != crate::wire::frame::STX_V2 {
        return;
    }
    out[start + 2] |= IFLAG_SIGNED;
    let n = out.len();
    let msg_id = u32::from_le_bytes([out[start + 7], out[start + 8], out[start + 9], 0]);
    let crc = crc16(&out[start + 1..n - 2], ids::crc_extra(msg_id).unwrap_or(0));
    out[n - 2..].copy_from_slice(&crc.to_le_bytes());
    signer.append_signature(out, start, now_unix_usec);
}

#[cfg(test)]
mod tests {
    use super::ct_eq;

    #[test]
    fn ct_eq_finds_a_difference_in_every_byte_and_bit() {
        let a = [0x5a, 0x00, 0xff, 0x13, 0x80, 0x01];
        assert!(ct_eq(&a, &a));
        for i in 0..6 {
            for bit in 0..8 {
                let mut b = a;
                b[i] ^= 1 << bit;
                assert!(!ct_eq(&a, &b), "byte {i} bit {bit}");
            }
        }
    }
}
