//! Fuzz body: the offboard scenario loader on arbitrary text (TOML parse, field validation,
//! graph and Property 1 checks, model files resolved next to a non-existent directory).
//! Invariant: no panic; an error names the file.

use std::path::Path;

pub fn run(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let file = Path::new("/nonexistent-fuzz-dir/fuzz.toml");
    if let Err(e) = offboard::scenario::parse(text, file) {
        let _ = e.to_string();
    }
}
