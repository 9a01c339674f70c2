//! Presentation: what a person reads. The live monitor ([`monitor`]: its table model, plain
//! rendering and terminal UI). Run reports and plots are computed in [`crate::report`] and
//! [`crate::analysis`]. docs/architecture.md shows the layers.

pub mod monitor;
