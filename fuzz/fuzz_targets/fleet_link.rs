//! cargo-fuzz target `fleet_link`: the body in fuzz/bodies/fleet_link.rs (shared with the CI smoke test).
#![no_main]

#[path = "../bodies/fleet_link.rs"]
mod body;

libfuzzer_sys::fuzz_target!(|data: &[u8]| body::run(data));
