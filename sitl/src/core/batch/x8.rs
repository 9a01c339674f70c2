//! The kernel at 8 lanes (the AVX-512 path): the width-generic sources (`chunk.rs`,
//! `kernel.rs`, `lanes.rs`, `trig.rs`) compiled with `W = 8`.

/// Lanes per chunk.
pub const W: usize = 8;

/// Eight f64 lanes (one per vehicle of a chunk), one 64-byte line.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C, align(64))]
pub struct L(pub [f64; W]);

/// A lane mask: all bits set (true) or clear (false) per lane, so a select is bit logic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(C, align(64))]
pub struct M(pub [u64; W]);

#[path = "chunk.rs"]
#[allow(
    clippy::duplicate_mod,
    reason = "the width-generic source compiled a second time, at W = 8"
)]
pub(crate) mod chunk;
#[path = "kernel.rs"]
#[allow(
    clippy::duplicate_mod,
    reason = "the width-generic source compiled a second time, at W = 8"
)]
pub(crate) mod kernel;
#[path = "lanes.rs"]
#[allow(
    clippy::duplicate_mod,
    reason = "the width-generic source compiled a second time, at W = 8"
)]
pub mod lanes;
#[path = "trig.rs"]
#[allow(
    clippy::duplicate_mod,
    reason = "the width-generic source compiled a second time, at W = 8"
)]
pub mod trig;
