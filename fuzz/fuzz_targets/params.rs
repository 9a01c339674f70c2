//! cargo-fuzz target `params`: the body in fuzz/bodies/params.rs (shared with the CI smoke test).
#![no_main]

#[path = "../bodies/params.rs"]
mod body;

libfuzzer_sys::fuzz_target!(|data: &[u8]| body::run(data));
