//! The kernel at 4 lanes (the AVX2 and generic paths): the width-generic sources
//! (`chunk.rs`, `kernel.rs`, `lanes.rs`, `trig.rs`) compiled with `W = 4`.

/// Lanes per chunk.
pub const W: usize = 4;

/// Four f64 lanes (one per vehicle of a chunk).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C, align(32))]
pub struct L(pub [f64; W]);

/// A lane mask: all bits set (true) or clear (false) per lane, so a select is bit logic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(C, align(32))]
pub struct M(pub [u64; W]);

#[path = "chunk.rs"]
pub(crate) mod chunk;
#[path = "kernel.rs"]
pub(crate) mod kernel;
#[path = "lanes.rs"]
pub mod lanes;
#[path = "trig.rs"]
pub mod trig;
