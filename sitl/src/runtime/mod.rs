//! The runtime: sockets, clocks, speed-up (owned by the autopilot work).
