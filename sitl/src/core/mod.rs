//! The pure vehicle core (owned by the core work).
