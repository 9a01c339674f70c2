//! A vehicle's `.ulg` file: the pure [`FlightLogger`] encodes, this moves its bytes to the file
//! (buffered, in chunks) and counts write errors instead of stopping the flight, as [`super::link::Tlog`].

use crate::autopilot::{FlightLogger, LogIdentity, LogProfile, ParamTable};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

/// Pending encoded bytes moved to the file's buffer once they reach this size.
const CHUNK: usize = 16 * 1024;

/// A vehicle's `.ulg` flight log, counting write errors instead of stopping the flight.
#[derive(Debug)]
pub struct Ulog {
    /// The logger that samples the vehicle and autopilot.
    pub logger: FlightLogger,
    out: BufWriter<File>,
    /// Write errors so far.
    pub errors: u64,
}

impl Ulog {
    /// Creates the file and writes the definitions section.
    ///
    /// # Errors
    /// The file cannot be created, or the logger refused its own definitions.
    pub fn create(
        path: &Path,
        id: &LogIdentity,
        params: &ParamTable,
        profile: LogProfile,
    ) -> anyhow::Result<Ulog> {
        let logger = FlightLogger::new(id, params, profile, 0.0)?;
        let out = BufWriter::with_capacity(64 * 1024, File::create(path)?);
        let mut u = Ulog {
            logger,
            out,
            errors: 0,
        };
        u.write_pending();
        Ok(u)
    }

    fn write_pending(&mut self) {
        if self.logger.encoder_mut().write_to(&mut self.out).is_err() {
            self.errors += 1;
        }
    }

    /// Moves encoded bytes to the file buffer when a chunk is ready (call after each step).
    pub fn poll(&mut self) {
        if self.logger.encoder_mut().pending().len() >= CHUNK {
            self.write_pending();
        }
    }

    /// Everything encoded so far onto disk (at exit).
    pub fn flush(&mut self) {
        self.write_pending();
        if self.out.flush().is_err() {
            self.errors += 1;
        }
    }
}

impl Drop for Ulog {
    fn drop(&mut self) {
        self.flush();
    }
}
