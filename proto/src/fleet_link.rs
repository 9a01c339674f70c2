//! The fleet link's envelope (docs/fleet-link.md): many vehicles' MAVLink bytes in one UDP
//! datagram, so a fleet of N vehicles moves a few datagrams per telemetry period instead of N.
//! This module is the one place that writes ([`Packer`]) and reads ([`parse`]) it (pure).
//!
//! Version 1, all integers little-endian:
//!
//! ```text
//! datagram = header record*count
//! header   = "TSF" (3 bytes)  version (u8 = 1)  count (u16)
//! record   = index (u32: the vehicle's instance i of `sitl --instances`, not its sysid)
//!            len (u16)  payload (len bytes: whole MAVLink frames, unchanged, signed ones too)
//! ```
//!
//! A record's payload is exactly what the vehicle's link would have sent as one datagram on its
//! own port, so the per-vehicle link logic (sequence numbers, signing, framing, peers) does not
//! change. Records never straddle datagrams.
//!
//! ```
//! use proto::fleet_link::{parse, EnvelopeStats, Packer};
//! let mut p = Packer::new(1400).unwrap();
//! let mut out = Vec::new();
//! p.push(300, b"frame bytes", &mut |d: &[u8]| out.push(d.to_vec())).unwrap();
//! p.flush(&mut |d: &[u8]| out.push(d.to_vec()));
//! let mut stats = EnvelopeStats::default();
//! let mut got = Vec::new();
//! parse(&out[0], &mut stats, |i, payload| got.push((i, payload.to_vec())));
//! assert_eq!(got, vec![(300, b"frame bytes".to_vec())]);
//! assert_eq!((stats.datagrams, stats.records, stats.dropped()), (1, 1, 0));
//! ```

use std::fmt;

/// First three bytes of every fleet-link datagram (never a MAVLink start byte, 0xFD or 0xFE, so
/// a plain MAVLink datagram sent to a fleet socket is refused at its first byte).
pub const MAGIC: [u8; 3] = *b"TSF";
/// The envelope version this build writes and reads.
pub const VERSION: u8 = 1;
/// Bytes of the datagram header (magic, version, count).
pub const HEADER_LEN: usize = 6;
/// Bytes of a record's header (index, len).
pub const RECORD_HEADER_LEN: usize = 6;
/// Default largest datagram (bytes): fits a 1,500-byte Ethernet MTU with IP/UDP headers, so a
/// fleet link across a real network does not fragment.
pub const DEFAULT_MAX_DATAGRAM: usize = 1400;
/// Largest datagram a configuration may ask for (the UDP payload limit over IPv4).
pub const MAX_DATAGRAM_LIMIT: usize = 65507;
/// Smallest configurable datagram: one record of the largest MAVLink 2 frame (280 bytes) fits.
pub const MIN_DATAGRAM: usize = HEADER_LEN + RECORD_HEADER_LEN + 280;

/// Counters of the receive side, one set per fleet socket (docs/fleet-link.md, "Counters").
/// A datagram with a bad header is dropped whole; a bad record drops it and the rest of its
/// datagram (the records before it were whole and are delivered).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct EnvelopeStats {
    /// Datagrams whose header was valid.
    pub datagrams: u64,
    /// Records delivered.
    pub records: u64,
    /// Datagrams dropped for a bad header: shorter than the header, wrong magic or version.
    pub bad_header: u64,
    /// Datagrams cut short: a record header or payload runs past the end, or fewer records
    /// than the header's count.
    pub truncated: u64,
    /// Datagrams with bytes after the header's count of records (the extra bytes are dropped).
    pub trailing: u64,
    /// Records for a vehicle index this receiver does not have (counted by the caller, who
    /// knows the range: [`EnvelopeStats::unknown_index`]).
    pub unknown_index: u64,
}

impl EnvelopeStats {
    /// Everything dropped: bad headers, truncated and trailing datagrams, unknown indices.
    pub fn dropped(&self) -> u64 {
        self.bad_header + self.truncated + self.trailing + self.unknown_index
    }

    /// Adds `other`'s counts to these.
    pub fn add(&mut self, other: &EnvelopeStats) {
        self.datagrams += other.datagrams;
        self.records += other.records;
        self.bad_header += other.bad_header;
        self.truncated += other.truncated;
        self.trailing += other.trailing;
        self.unknown_index += other.unknown_index;
    }
}

impl fmt::Display for EnvelopeStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} datagrams, {} records; dropped: bad header {}, truncated {}, trailing {}, unknown index {}",
            self.datagrams,
            self.records,
            self.bad_header,
            self.truncated,
            self.trailing,
            self.unknown_index
        )
    }
}

/// Reads one fleet-link datagram: calls `each(index, payload)` for every whole record, in
/// order, and counts what it drops in `stats`. Never panics, whatever the bytes.
pub fn parse(datagram: &[u8], stats: &mut EnvelopeStats, mut each: impl FnMut(u32, &[u8])) {
    if datagram.len() < HEADER_LEN || datagram[..3] != MAGIC || datagram[3] != VERSION {
        stats.bad_header += 1;
        return;
    }
    stats.datagrams += 1;
    let count = u16::from_le_bytes([datagram[4], datagram[5]]);
    let mut rest = &datagram[HEADER_LEN..];
    for _ in 0..count {
        let Some((head, tail)) = rest.split_first_chunk::<RECORD_HEADER_LEN>() else {
            stats.truncated += 1;
            return;
        };
        let index = u32::from_le_bytes([head[0], head[1], head[2], head[3]]);
        let len = usize::from(u16::from_le_bytes([head[4], head[5]]));
        if tail.len() < len {
            stats.truncated += 1;
            return;
        }
        let (payload, tail) = tail.split_at(len);
        stats.records += 1;
        each(index, payload);
        rest = tail;
    }
    if !rest.is_empty() {
        stats.trailing += 1;
    }
}

/// A record that cannot be packed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PackError {
    /// The payload is longer than [`Packer::max_payload`].
    TooLong {
        /// Its length.
        len: usize,
        /// The most a record of this packer holds.
        max: usize,
    },
    /// The datagram size asked for is outside [`MIN_DATAGRAM`]..=[`MAX_DATAGRAM_LIMIT`].
    BadSize(usize),
}

impl fmt::Display for PackError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PackError::TooLong { len, max } => {
                write!(f, "fleet-link record of {len} bytes (at most {max})")
            }
            PackError::BadSize(n) => write!(
                f,
                "fleet-link datagram size {n} outside {MIN_DATAGRAM}..={MAX_DATAGRAM_LIMIT} bytes"
            ),
        }
    }
}

impl std::error::Error for PackError {}

/// Builds fleet-link datagrams of at most `max` bytes: records are appended until the next one
/// would not fit, then the datagram is handed to the caller's send function.
#[derive(Debug, Clone)]
pub struct Packer {
    buf: Vec<u8>,
    count: u16,
    max: usize,
}

impl Packer {
    /// A packer of datagrams of at most `max` bytes.
    ///
    /// # Errors
    /// `max` outside [`MIN_DATAGRAM`]..=[`MAX_DATAGRAM_LIMIT`].
    pub fn new(max: usize) -> Result<Packer, PackError> {
        if !(MIN_DATAGRAM..=MAX_DATAGRAM_LIMIT).contains(&max) {
            return Err(PackError::BadSize(max));
        }
        let mut buf = Vec::with_capacity(max);
        buf.extend_from_slice(&MAGIC);
        buf.extend_from_slice(&[VERSION, 0, 0]);
        Ok(Packer { buf, count: 0, max })
    }

    /// The largest datagram this packer builds.
    pub fn max_datagram(&self) -> usize {
        self.max
    }

    /// The longest payload one record can carry.
    pub fn max_payload(&self) -> usize {
        self.max - HEADER_LEN - RECORD_HEADER_LEN
    }

    /// Records waiting in the current datagram.
    pub fn pending(&self) -> usize {
        usize::from(self.count)
    }

    /// Appends the record (`index`, `payload`), first handing the current datagram to `send`
    /// if the record would not fit in it.
    ///
    /// # Errors
    /// The payload is longer than [`Packer::max_payload`] (nothing is appended).
    pub fn push(
        &mut self,
        index: u32,
        payload: &[u8],
        send: &mut impl FnMut(&[u8]),
    ) -> Result<(), PackError> {
        if payload.len() > self.max_payload() {
            return Err(PackError::TooLong {
                len: payload.len(),
                max: self.max_payload(),
            });
        }
        if self.buf.len() + RECORD_HEADER_LEN + payload.len() > self.max || self.count == u16::MAX {
            self.flush(send);
        }
        self.buf.extend_from_slice(&index.to_le_bytes());
        self.buf
            .extend_from_slice(&(payload.len() as u16).to_le_bytes());
        self.buf.extend_from_slice(payload);
        self.count += 1;
        Ok(())
    }

    /// Hands the current datagram to `send` if it holds a record, and starts a new one.
    pub fn flush(&mut self, send: &mut impl FnMut(&[u8])) {
        if self.count == 0 {
            return;
        }
        self.buf[4..6].copy_from_slice(&self.count.to_le_bytes());
        send(&self.buf);
        self.buf.truncate(HEADER_LEN);
        self.count = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn packed(max: usize, records: &[(u32, Vec<u8>)]) -> Vec<Vec<u8>> {
        let mut p = Packer::new(max).unwrap();
        let mut out = Vec::new();
        for (i, r) in records {
            p.push(*i, r, &mut |d: &[u8]| out.push(d.to_vec())).unwrap();
        }
        p.flush(&mut |d: &[u8]| out.push(d.to_vec()));
        out
    }

    #[test]
    fn round_trips_and_never_splits_a_record_or_exceeds_the_size() {
        let records: Vec<(u32, Vec<u8>)> = (0..500u32)
            .map(|i| (i * 7, vec![(i % 251) as u8; (i as usize * 13) % 300]))
            .collect();
        let dgs = packed(DEFAULT_MAX_DATAGRAM, &records);
        assert!(dgs.iter().all(|d| d.len() <= DEFAULT_MAX_DATAGRAM));
        let (mut stats, mut got) = (EnvelopeStats::default(), Vec::new());
        for d in &dgs {
            parse(d, &mut stats, |i, p| got.push((i, p.to_vec())));
        }
        assert_eq!(got, records);
        assert_eq!(stats.datagrams, dgs.len() as u64);
        assert_eq!(stats.dropped(), 0);
        // Packed tightly: every datagram but the last would not have taken the next record.
        let total: usize = records.iter().map(|r| r.1.len() + RECORD_HEADER_LEN).sum();
        assert!(dgs.len() <= total / (DEFAULT_MAX_DATAGRAM - HEADER_LEN - 300) + 1);
    }

    #[test]
    fn refuses_oversized_records_and_sizes() {
        let mut p = Packer::new(MIN_DATAGRAM).unwrap();
        let err = p.push(0, &[0; 281], &mut |_: &[u8]| {}).unwrap_err();
        assert_eq!(err, PackError::TooLong { len: 281, max: 280 });
        assert!(Packer::new(MIN_DATAGRAM - 1).is_err());
        assert!(Packer::new(MAX_DATAGRAM_LIMIT + 1).is_err());
    }

    #[test]
    fn counts_every_kind_of_malformed_envelope() {
        let good = packed(1400, &[(1, vec![1, 2, 3]), (2, vec![4, 5])]).remove(0);
        let mut stats = EnvelopeStats::default();
        let mut n = 0;
        let mut run = |d: &[u8], stats: &mut EnvelopeStats| parse(d, stats, |_, _| n += 1);
        run(&[], &mut stats);
        run(b"TSF", &mut stats);
        run(&[0xFD, 9, 0, 0, 0, 0, 1, 1], &mut stats);
        let mut v2 = good.clone();
        v2[3] = 2;
        run(&v2, &mut stats);
        assert_eq!(stats.bad_header, 4);
        // Cut inside the second record: the first is delivered.
        run(&good[..good.len() - 1], &mut stats);
        // Cut inside the second record's header.
        run(&good[..HEADER_LEN + RECORD_HEADER_LEN + 3 + 2], &mut stats);
        // A count larger than the records present.
        let mut more = good.clone();
        more[4] = 3;
        run(&more, &mut stats);
        assert_eq!(stats.truncated, 3);
        let mut extra = good.clone();
        extra.push(0);
        run(&extra, &mut stats);
        assert_eq!(stats.trailing, 1);
        assert_eq!(n, 1 + 1 + 2 + 2);
    }

    #[test]
    fn arbitrary_bytes_never_panic() {
        // A deterministic byte soup, with the valid magic in front half the time.
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut stats = EnvelopeStats::default();
        for k in 0..20_000 {
            let len = (k * 31) % 200;
            let mut d: Vec<u8> = (0..len)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    x as u8
                })
                .collect();
            if k % 2 == 0 && d.len() >= HEADER_LEN {
                d[..3].copy_from_slice(&MAGIC);
                d[3] = VERSION;
            }
            parse(&d, &mut stats, |_, p| assert!(p.len() <= len));
        }
        assert!(stats.bad_header > 0 && stats.truncated > 0);
    }
}
