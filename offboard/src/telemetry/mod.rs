//! The first stage of the data flow: telemetry frames in, one vehicle's latest known state
//! out. [`plausibility`] drops impossible frames before they reach the state. Pure: frames
//! and arrival time in, nothing reads a socket or a clock. docs/architecture.md shows the
//! layers.

pub mod plausibility;
