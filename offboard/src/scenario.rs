//! Scenario files (owned by the run work).
