//! The `sitl` binary: N simulated tricopters with a PX4-like MAVLink autopilot (see `sitl --help`).

use std::process::ExitCode;

fn main() -> ExitCode {
    match sitl::runtime::run(std::env::args_os().collect()) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("sitl: {e:#}");
            ExitCode::FAILURE
        }
    }
}
