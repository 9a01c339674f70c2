//! MAVLink v1/v2 framing: datagram parsing with counted errors, frame writing, CRC, and the
//! little-endian payload reader/writer the codecs use.
//!
//! We frame and decode payloads ourselves (the `mavlink` crate supplies the CRC_EXTRA table and
//! names, and is the independent oracle in the tests) because its typed decoder rejects whole
//! messages for an enum value it does not know (an unknown MAV_CMD must still be ACKed
//! UNSUPPORTED) and, without its `mav2-message-extensions` feature, drops extension fields such as
//! SET_ATTITUDE_TARGET.thrust_body and COMMAND_ACK.target_system.

use super::ids;
use crate::signing::Verifier;
use crate::types::Source;

/// MAVLink 1 start byte.
pub const STX_V1: u8 = 0xFE;
/// MAVLink 2 start byte.
pub const STX_V2: u8 = 0xFD;
/// MAVLink 2 incompat flag: the frame carries a 13-byte signature.
pub const IFLAG_SIGNED: u8 = 0x01;
/// Signature length (link id 1 + timestamp 6 + signature 6).
pub const SIGNATURE_LEN: usize = 13;
/// Longest possible frame (v2 header 10 + payload 255 + CRC 2 + signature 13).
pub const MAX_FRAME_LEN: usize = 10 + 255 + 2 + SIGNATURE_LEN;

const V1_HEADER_LEN: usize = 6;
const V2_HEADER_LEN: usize = 10;

/// Protocol version of a received frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WireVersion {
    /// MAVLink 1 (start byte 0xFE).
    V1,
    /// MAVLink 2 (start byte 0xFD).
    V2,
}

/// Header fields of a received frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameHeader {
    /// MAVLink 1 or 2.
    pub version: WireVersion,
    /// Sender's packet sequence number.
    pub seq: u8,
    /// Sender's system id.
    pub sysid: u8,
    /// Sender's component id.
    pub compid: u8,
    /// Message id.
    pub msg_id: u32,
    /// v2 incompat flags (0 for v1).
    pub incompat_flags: u8,
    /// v2 compat flags (0 for v1).
    pub compat_flags: u8,
}

impl FrameHeader {
    /// True when the frame carries a MAVLink 2 signature.
    pub fn signed(&self) -> bool {
        self.incompat_flags & IFLAG_SIGNED != 0
    }

    /// Sender (sysid, compid).
    pub fn source(&self) -> Source {
        Source {
            sysid: self.sysid,
            compid: self.compid,
        }
    }
}

/// The 13-byte MAVLink 2 signature block of a signed frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SignatureBlock {
    /// Link id of the signer.
    pub link_id: u8,
    /// 48-bit timestamp, 10 µs units since 2015-01-01 00:00 UTC.
    pub timestamp: u64,
    /// First 48 bits of the SHA-256 signature.
    pub signature: [u8; 6],
}

/// One received, CRC-checked frame of a known message. The raw bytes are kept (inline, no heap)
/// for logging and signature checks; the payload is decoded by `translate*`.
#[derive(Clone)]
pub struct Frame {
    /// The frame's header fields.
    pub header: FrameHeader,
    raw: [u8; MAX_FRAME_LEN],
    raw_len: u16,
    payload_off: u8,
    payload_len: u8,
}

impl std::fmt::Debug for Frame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Frame")
            .field("header", &self.header)
            .field("name", &self.name())
            .field("payload_len", &self.payload_len)
            .finish()
    }
}

impl Frame {
    /// The whole frame as received (with signature if any).
    pub fn raw(&self) -> &[u8] {
        &self.raw[..usize::from(self.raw_len)]
    }

    /// The payload as received (MAVLink 2 may have truncated trailing zeros).
    pub fn payload(&self) -> &[u8] {
        let o = usize::from(self.payload_off);
        &self.raw[o..o + usize::from(self.payload_len)]
    }

    /// Message id (from the header).
    pub fn msg_id(&self) -> u32 {
        self.header.msg_id
    }

    /// Message name, e.g. "HEARTBEAT".
    pub fn name(&self) -> &'static str {
        ids::message_name(self.header.msg_id).unwrap_or("UNKNOWN")
    }

    /// The signature block of a signed frame.
    pub fn signature(&self) -> Option<SignatureBlock> {
        if !self.header.signed() {
            return None;
        }
        let s = &self.raw[usize::from(self.raw_len) - SIGNATURE_LEN..usize::from(self.raw_len)];
        let mut ts = [0u8; 8];
        ts[..6].copy_from_slice(&s[1..7]);
        let mut signature = [0u8; 6];
        signature.copy_from_slice(&s[7..13]);
        Some(SignatureBlock {
            link_id: s[0],
            timestamp: u64::from_le_bytes(ts),
            signature,
        })
    }

    /// Append the frame without its signature (for logs): see [`strip_signature`].
    pub fn unsigned_raw(&self, out: &mut Vec<u8>) {
        strip_signature(self.raw(), out);
    }

    /// Payload reader (reads past the received length give zeros, as MAVLink 2 truncation means).
    pub(crate) fn rd(&self) -> Rd<'_> {
        Rd { p: self.payload() }
    }

    /// A frame from raw bytes that must hold exactly one valid frame (tests, tools).
    pub fn from_bytes(bytes: &[u8]) -> Option<Frame> {
        let mut out = Vec::new();
        let mut stats = RxStats::default();
        parse_datagram(bytes, &mut out, &mut stats);
        if out.len() == 1 && stats.garbage_bytes == 0 {
            out.pop()
        } else {
            None
        }
    }
}

/// Copy `raw` (one frame) to `out` without its signature. MAVLink 2 covers the incompat flags
/// with the CRC, so clearing the flag means recomputing it; v1 and unsigned frames are copied.
pub fn strip_signature(raw: &[u8], out: &mut Vec<u8>) {
    if raw.len() < V2_HEADER_LEN + 2 + SIGNATURE_LEN
        || raw[0] != STX_V2
        || raw[2] & IFLAG_SIGNED == 0
    {
        out.extend_from_slice(raw);
        return;
    }
    let start = out.len();
    let body = raw.len() - SIGNATURE_LEN - 2;
    out.extend_from_slice(&raw[..body]);
    out[start + 2] &= !IFLAG_SIGNED;
    let msg_id = u32::from_le_bytes([raw[7], raw[8], raw[9], 0]);
    let extra = ids::crc_extra(msg_id).unwrap_or(0);
    let crc = crc16(&out[start + 1..], extra);
    out.extend_from_slice(&crc.to_le_bytes());
}

/// Receive counters. Every dropped byte or frame lands in exactly one counter; nothing panics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RxStats {
    /// Datagrams received.
    pub datagrams: u64,
    /// Bytes received.
    pub bytes: u64,
    /// Frames with a valid CRC of a known message, handed on.
    pub frames_ok: u64,
    /// Of those, MAVLink 1 frames.
    pub v1_frames: u64,
    /// Of those, signed frames.
    pub signed_frames: u64,
    /// Frames of a known message whose CRC did not match.
    pub bad_crc: u64,
    /// A start byte whose frame runs past the end of the datagram.
    pub truncated: u64,
    /// Bytes skipped while looking for a start byte.
    pub garbage_bytes: u64,
    /// Complete frames whose message id the common dialect does not know (CRC unverifiable).
    pub unknown_msg: u64,
    /// v2 frames with incompat flags we do not understand (the spec says drop them).
    pub bad_flags: u64,
    /// Frames with a payload the translator could not use (e.g. a bad param id, unknown enum).
    pub bad_payload: u64,
    /// Messages addressed to another system or component.
    pub wrong_target: u64,
    /// Setpoints or commands rejected for their values (non-finite, out of range, frame).
    pub rejected_values: u64,
    /// Frames refused by the signing policy (unsigned, bad signature, replay): the sum of the
    /// three per-reason counters below.
    pub rejected_signing: u64,
    /// Of those: unsigned frames on a link that requires signing.
    pub rejected_unsigned: u64,
    /// Of those: a signature that does not match the key (no key, wrong key, tampered frame).
    pub rejected_bad_signature: u64,
    /// Of those: a timestamp not newer than its stream's last, or a new stream over 1 min old.
    pub rejected_replay: u64,
    /// Frames missing according to per-sender sequence numbers.
    pub seq_lost: u64,
}

impl RxStats {
    /// Count a translation rejection in the matching counter.
    pub fn count_rejection(&mut self, r: &crate::wire::Rejected) {
        use crate::wire::Rejected as R;
        match r {
            R::NotForUs => self.wrong_target += 1,
            R::BadPayload(_) => self.bad_payload += 1,
            R::Unsigned | R::BadSignature | R::Replay => self.count_signing(r),
            R::NonFinite { .. }
            | R::UnsupportedFrame(_)
            | R::OutOfRange { .. }
            | R::Unsupported(_)
            | R::BadCommand { .. } => self.rejected_values += 1,
        }
    }

    /// Count a signing refusal in `rejected_signing` and its per-reason counter.
    pub fn count_signing(&mut self, r: &crate::wire::Rejected) {
        use crate::wire::Rejected as R;
        self.rejected_signing += 1;
        match r {
            R::Unsigned => self.rejected_unsigned += 1,
            R::BadSignature => self.rejected_bad_signature += 1,
            R::Replay => self.rejected_replay += 1,
            _ => {}
        }
    }

    /// Drop rate in SYS_STATUS units (centi-percent, 0..10000) from sequence gaps.
    pub fn drop_rate_comm(&self) -> u16 {
        let total = self.frames_ok + self.seq_lost;
        if total == 0 {
            0
        } else {
            ((self.seq_lost as f64 / total as f64) * 10000.0)
                .round()
                .min(10000.0) as u16
        }
    }

    /// All receive errors, for SYS_STATUS.errors_comm (saturating): malformed frames (CRC,
    /// truncated, unknown id, incompat flags, unusable payload) and signing refusals (unsigned,
    /// bad signature, replay). Garbage bytes between frames, frames for another target and
    /// rejected values are not communication errors.
    pub fn errors_comm(&self) -> u16 {
        let e = self.bad_crc
            + self.truncated
            + self.unknown_msg
            + self.bad_flags
            + self.bad_payload
            + self.rejected_signing;
        e.min(u64::from(u16::MAX)) as u16
    }
}

/// Parse one UDP datagram holding any number of v1/v2 frames, appending good frames to `out`.
/// Stateless: no sequence tracking, no signature checks (see [`FrameParser`]).
pub fn parse_datagram(buf: &[u8], out: &mut Vec<Frame>, stats: &mut RxStats) {
    stats.datagrams += 1;
    stats.bytes += buf.len() as u64;
    let mut i = 0;
    while i < buf.len() {
        let stx = buf[i];
        if stx != STX_V1 && stx != STX_V2 {
            stats.garbage_bytes += 1;
            i += 1;
            continue;
        }
        match parse_one(&buf[i..]) {
            One::Frame {
                header,
                hlen,
                plen,
                flen,
            } => {
                stats.frames_ok += 1;
                if header.version == WireVersion::V1 {
                    stats.v1_frames += 1;
                }
                if header.signed() {
                    stats.signed_frames += 1;
                }
                let mut raw = [0u8; MAX_FRAME_LEN];
                raw[..flen].copy_from_slice(&buf[i..i + flen]);
                out.push(Frame {
                    header,
                    raw,
                    raw_len: flen as u16,
                    payload_off: hlen as u8,
                    payload_len: plen as u8,
                });
                i += flen;
            }
            One::Truncated => {
                stats.truncated += 1;
                return;
            }
            One::Unknown(len) => {
                stats.unknown_msg += 1;
                i += len;
            }
            One::BadFlags(len) => {
                stats.bad_flags += 1;
                i += len;
            }
            One::BadCrc => {
                // The start byte may have been payload of garbage: resync one byte later.
                stats.bad_crc += 1;
                i += 1;
            }
        }
    }
}

/// Outcome of looking at one start byte; a good frame is copied straight into the caller's Vec.
enum One {
    Frame {
        header: FrameHeader,
        hlen: usize,
        plen: usize,
        flen: usize,
    },
    Truncated,
    Unknown(usize),
    BadFlags(usize),
    BadCrc,
}

fn parse_one(b: &[u8]) -> One {
    let v2 = b[0] == STX_V2;
    let hlen = if v2 { V2_HEADER_LEN } else { V1_HEADER_LEN };
    if b.len() < hlen {
        return One::Truncated;
    }
    let plen = usize::from(b[1]);
    let (incompat, compat, seq, sysid, compid, msg_id) = if v2 {
        (
            b[2],
            b[3],
            b[4],
            b[5],
            b[6],
            u32::from_le_bytes([b[7], b[8], b[9], 0]),
        )
    } else {
        (0, 0, b[2], b[3], b[4], u32::from(b[5]))
    };
    let sig = if incompat & IFLAG_SIGNED != 0 {
        SIGNATURE_LEN
    } else {
        0
    };
    let flen = hlen + plen + 2 + sig;
    if b.len() < flen {
        return One::Truncated;
    }
    let Some(extra) = ids::crc_extra(msg_id) else {
        return One::Unknown(flen);
    };
    let crc = u16::from_le_bytes([b[hlen + plen], b[hlen + plen + 1]]);
    if crc16(&b[1..hlen + plen], extra) != crc {
        return One::BadCrc;
    }
    if incompat & !IFLAG_SIGNED != 0 {
        return One::BadFlags(flen);
    }
    let header = FrameHeader {
        version: if v2 { WireVersion::V2 } else { WireVersion::V1 },
        seq,
        sysid,
        compid,
        msg_id,
        incompat_flags: incompat,
        compat_flags: compat,
    };
    One::Frame {
        header,
        hlen,
        plen,
        flen,
    }
}

/// Stateful receiver for one link: [`parse_datagram`] plus per-sender sequence-gap counting and,
/// when configured, the signing policy. Time comes in through [`FrameParser::set_time_unix_usec`].
#[derive(Debug, Default)]
pub struct FrameParser {
    /// What the parser received and dropped, by reason.
    pub stats: RxStats,
    last_seq: Vec<((u8, u8), u8)>,
    verifier: Option<Verifier>,
    now_unix_usec: u64,
    scratch: Vec<Frame>,
}

impl FrameParser {
    /// A parser with no signing policy.
    pub fn new() -> FrameParser {
        FrameParser::default()
    }

    /// Enforce a signing policy on every received frame (refused frames are counted in
    /// `stats.rejected_signing` and dropped).
    pub fn set_verifier(&mut self, verifier: Option<Verifier>) {
        self.verifier = verifier;
    }

    /// The signing policy, if any.
    pub fn verifier(&self) -> Option<&Verifier> {
        self.verifier.as_ref()
    }

    /// The clock the signing checks use (wall time, µs since the Unix epoch).
    pub fn set_time_unix_usec(&mut self, now: u64) {
        self.now_unix_usec = now;
    }

    /// Parse one datagram, appending accepted frames to `out`.
    pub fn parse(&mut self, buf: &[u8], out: &mut Vec<Frame>) {
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.clear();
        parse_datagram(buf, &mut scratch, &mut self.stats);
        for frame in scratch.drain(..) {
            if let Some(v) = self.verifier.as_mut() {
                if let Err(r) = v.check(&frame, self.now_unix_usec) {
                    self.stats.count_signing(&r);
                    self.stats.frames_ok -= 1;
                    continue;
                }
            }
            self.track_seq(&frame.header);
            out.push(frame);
        }
        self.scratch = scratch;
    }

    fn track_seq(&mut self, h: &FrameHeader) {
        let key = (h.sysid, h.compid);
        match self.last_seq.iter_mut().find(|(k, _)| *k == key) {
            Some((_, last)) => {
                let gap = h.seq.wrapping_sub(*last).wrapping_sub(1);
                // A huge "gap" is a duplicate, reordering or a restarted sender, not loss.
                if gap < 128 {
                    self.stats.seq_lost += u64::from(gap);
                }
                *last = h.seq;
            }
            None => {
                if self.last_seq.len() < 64 {
                    self.last_seq.push((key, h.seq));
                }
            }
        }
    }
}

/// CRC-16/MCRF4XX (X.25 polynomial 0x1021 reflected, init 0xFFFF) over `data` then `extra`.
pub fn crc16(data: &[u8], extra: u8) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in data.iter().chain(std::iter::once(&extra)) {
        let mut tmp = b ^ (crc & 0xFF) as u8;
        tmp ^= tmp << 4;
        crc = (crc >> 8) ^ (u16::from(tmp) << 8) ^ (u16::from(tmp) << 3) ^ (u16::from(tmp) >> 4);
    }
    crc
}

/// Append one MAVLink 2 frame (unsigned, incompat 0) to `out`; returns the frame's start index.
/// `payload` is truncated of trailing zeros (keeping the first byte) as MAVLink 2 requires.
pub(crate) fn write_v2(
    out: &mut Vec<u8>,
    seq: u8,
    sysid: u8,
    compid: u8,
    msg_id: u32,
    payload: &[u8],
    incompat: u8,
) -> usize {
    let mut len = payload.len().min(255);
    while len > 1 && payload[len - 1] == 0 {
        len -= 1;
    }
    let start = out.len();
    let id = msg_id.to_le_bytes();
    out.extend_from_slice(&[
        STX_V2, len as u8, incompat, 0, seq, sysid, compid, id[0], id[1], id[2],
    ]);
    out.extend_from_slice(&payload[..len]);
    let extra = ids::crc_extra(msg_id).unwrap_or(0);
    let crc = crc16(&out[start + 1..], extra);
    out.extend_from_slice(&crc.to_le_bytes());
    start
}

/// Little-endian payload reader; reading past the end yields zeros (MAVLink 2 truncation).
#[derive(Clone, Copy)]
pub(crate) struct Rd<'a> {
    pub p: &'a [u8],
}

impl Rd<'_> {
    fn arr<const N: usize>(&self, off: usize) -> [u8; N] {
        let mut a = [0u8; N];
        for (k, slot) in a.iter_mut().enumerate() {
            *slot = self.p.get(off + k).copied().unwrap_or(0);
        }
        a
    }
    pub fn u8(&self, off: usize) -> u8 {
        self.p.get(off).copied().unwrap_or(0)
    }
    pub fn i8(&self, off: usize) -> i8 {
        self.u8(off) as i8
    }
    pub fn u16(&self, off: usize) -> u16 {
        u16::from_le_bytes(self.arr(off))
    }
    pub fn i16(&self, off: usize) -> i16 {
        i16::from_le_bytes(self.arr(off))
    }
    pub fn u32(&self, off: usize) -> u32 {
        u32::from_le_bytes(self.arr(off))
    }
    pub fn i32(&self, off: usize) -> i32 {
        i32::from_le_bytes(self.arr(off))
    }
    pub fn u64(&self, off: usize) -> u64 {
        u64::from_le_bytes(self.arr(off))
    }
    pub fn i64(&self, off: usize) -> i64 {
        i64::from_le_bytes(self.arr(off))
    }
    pub fn f32(&self, off: usize) -> f32 {
        f32::from_le_bytes(self.arr(off))
    }
    pub fn bytes<const N: usize>(&self, off: usize) -> [u8; N] {
        self.arr(off)
    }
}

/// Little-endian payload writer over a fixed full-length buffer.
pub(crate) struct Wr {
    pub buf: [u8; 255],
    pub len: usize,
}

impl Wr {
    pub fn new(len: usize) -> Wr {
        Wr {
            buf: [0u8; 255],
            len: len.min(255),
        }
    }
    pub fn put(&mut self, off: usize, bytes: &[u8]) -> &mut Self {
        let end = (off + bytes.len()).min(255);
        if off < end {
            self.buf[off..end].copy_from_slice(&bytes[..end - off]);
        }
        self
    }
    pub fn u8(&mut self, off: usize, v: u8) -> &mut Self {
        self.put(off, &[v])
    }
    pub fn i8(&mut self, off: usize, v: i8) -> &mut Self {
        self.put(off, &v.to_le_bytes())
    }
    pub fn u16(&mut self, off: usize, v: u16) -> &mut Self {
        self.put(off, &v.to_le_bytes())
    }
    pub fn i16(&mut self, off: usize, v: i16) -> &mut Self {
        self.put(off, &v.to_le_bytes())
    }
    pub fn u32(&mut self, off: usize, v: u32) -> &mut Self {
        self.put(off, &v.to_le_bytes())
    }
    pub fn i32(&mut self, off: usize, v: i32) -> &mut Self {
        self.put(off, &v.to_le_bytes())
    }
    pub fn u64(&mut self, off: usize, v: u64) -> &mut Self {
        self.put(off, &v.to_le_bytes())
    }
    pub fn i64(&mut self, off: usize, v: i64) -> &mut Self {
        self.put(off, &v.to_le_bytes())
    }
    pub fn f32(&mut self, off: usize, v: f32) -> &mut Self {
        self.put(off, &v.to_le_bytes())
    }
    pub fn payload(&self) -> &[u8] {
        &self.buf[..self.len]
    }
}
