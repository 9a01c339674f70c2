//! Fuzz body: one datagram through the fleet link's envelope parser (proto::fleet_link), each
//! record's payload through the frame parser as a vehicle would. Invariants: no panic; every
//! datagram is counted exactly once (valid header or bad header); records delivered never
//! exceed the bytes; repacking the delivered records and parsing again gives the same records.

use proto::fleet_link::{parse, EnvelopeStats, Packer, MAX_DATAGRAM_LIMIT};
use proto::wire::{parse_datagram, RxStats};

pub fn run(data: &[u8]) {
    let mut stats = EnvelopeStats::default();
    let mut records: Vec<(u32, Vec<u8>)> = Vec::new();
    parse(data, &mut stats, |i, p| records.push((i, p.to_vec())));
    assert_eq!(stats.datagrams + stats.bad_header, 1);
    assert_eq!(stats.records as usize, records.len());
    let bytes: usize = records.iter().map(|r| r.1.len() + 6).sum();
    assert!(bytes <= data.len());
    let mut frames = Vec::new();
    for (_, p) in &records {
        frames.clear();
        parse_datagram(p, &mut frames, &mut RxStats::default());
    }
    // Round trip: what was delivered packs and parses back to the same records.
    let Ok(mut packer) = Packer::new(MAX_DATAGRAM_LIMIT) else {
        return;
    };
    let mut out: Vec<Vec<u8>> = Vec::new();
    for (i, p) in &records {
        if packer
            .push(*i, p, &mut |d: &[u8]| out.push(d.to_vec()))
            .is_err()
        {
            return; // longer than a record of the largest datagram: not from a valid envelope
        }
    }
    packer.flush(&mut |d: &[u8]| out.push(d.to_vec()));
    let mut again = Vec::new();
    let mut s2 = EnvelopeStats::default();
    for d in &out {
        parse(d, &mut s2, |i, p| again.push((i, p.to_vec())));
    }
    assert_eq!(again, records);
    assert_eq!(s2.dropped(), 0);
}
