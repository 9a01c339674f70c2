//! The pure autopilot (owned by the autopilot work).
