//! Fuzz body: `sitl --params FILE` parsing (TOML of NAME = value over the PARAM table).
//! Invariant: no panic; an accepted file gives a configuration the validator accepts.

use sitl::autopilot::{Config, ParamTable};
use std::path::Path;

pub fn run(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(c) = sitl::runtime::cli::parse_params(text, Path::new("fuzz.toml"), Config::default())
    {
        assert!(
            ParamTable::validate_config(&c).is_ok(),
            "accepted params fail validation: {text}"
        );
    }
}
