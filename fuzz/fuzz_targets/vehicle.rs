//! cargo-fuzz target `vehicle`: the body in fuzz/bodies/vehicle.rs (shared with the CI smoke test).
#![no_main]

#[path = "../bodies/vehicle.rs"]
mod body;

libfuzzer_sys::fuzz_target!(|data: &[u8]| body::run(data));
