//! cargo-fuzz target `scenario`: the body in fuzz/bodies/scenario.rs (shared with the CI smoke test).
#![no_main]

#[path = "../bodies/scenario.rs"]
mod body;

libfuzzer_sys::fuzz_target!(|data: &[u8]| body::run(data));
