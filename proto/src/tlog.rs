//! `.tlog` writer: per record an 8-byte big-endian µs Unix timestamp then one raw packet
//! (MAVLINK_CLIENTS §7.3), readable by mavlogdump.py and MAVExplorer. Signatures are stripped and
//! SETUP_SIGNING is never written (devguide message_signing.md "Logging").

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use crate::wire::frame::{strip_signature, STX_V1, STX_V2};
use crate::wire::ids;

/// Buffered tlog file.
#[derive(Debug)]
pub struct TlogWriter {
    out: BufWriter<File>,
    scratch: Vec<u8>,
    records: u64,
}

impl TlogWriter {
    /// Create (truncate) the file.
    ///
    /// # Errors
    /// The I/O error of creating the file.
    pub fn create(path: &Path) -> io::Result<TlogWriter> {
        Ok(TlogWriter {
            out: BufWriter::with_capacity(64 * 1024, File::create(path)?),
            scratch: Vec::with_capacity(300),
            records: 0,
        })
    }

    /// Append one record. `raw_packet` must be exactly one MAVLink frame (e.g. [`crate::Frame::raw`]
    /// or one frame of an encoder's output). A SETUP_SIGNING frame is skipped silently.
    ///
    /// # Errors
    /// The I/O error of writing.
    pub fn write(&mut self, unix_usec: u64, raw_packet: &[u8]) -> io::Result<()> {
        if is_setup_signing(raw_packet) {
            return Ok(());
        }
        self.scratch.clear();
        strip_signature(raw_packet, &mut self.scratch);
        self.out.write_all(&unix_usec.to_be_bytes())?;
        self.out.write_all(&self.scratch)?;
        self.records += 1;
        Ok(())
    }

    /// Write every frame of a buffer holding back-to-back frames (an encoder's output or a
    /// datagram), each as its own record. Bytes that do not start a frame are skipped.
    ///
    /// # Errors
    /// The I/O error of writing.
    pub fn write_frames(&mut self, unix_usec: u64, bytes: &[u8]) -> io::Result<()> {
        let mut i = 0;
        while i < bytes.len() {
            let Some(len) = frame_len(&bytes[i..]) else {
                i += 1;
                continue;
            };
            let frame = &bytes[i..i + len];
            i += len;
            self.write(unix_usec, frame)?;
        }
        Ok(())
    }

    /// Records written so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Flush buffered records to the file.
    ///
    /// # Errors
    /// The I/O error of writing.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

impl Drop for TlogWriter {
    fn drop(&mut self) {
        let _ = self.out.flush();
    }
}

/// Length of the frame starting at `b[0]`, if `b` holds all of it (no CRC check).
fn frame_len(b: &[u8]) -> Option<usize> {
    let len = match *b.first()? {
        STX_V1 => 8 + usize::from(*b.get(1)?),
        STX_V2 => 12 + usize::from(*b.get(1)?) + if b.get(2)? & 1 != 0 { 13 } else { 0 },
        _ => return None,
    };
    (b.len() >= len).then_some(len)
}

fn is_setup_signing(b: &[u8]) -> bool {
    b.len() >= 10
        && b[0] == STX_V2
        && u32::from_le_bytes([b[7], b[8], b[9], 0]) == ids::SETUP_SIGNING
}
