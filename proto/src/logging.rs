//! The one log subscriber of both binaries: `tracing` events to stderr, level from `-v`/`-q` or
//! `RUST_LOG` (stdout stays for the tables, READY lines and results a script parses).

use std::io::IsTerminal as _;
use tracing_subscriber::EnvFilter;

/// Verbosity flags as the binaries take them: `-v` (debug), `-vv` (trace), `-q` (errors only).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Verbosity {
    /// Count of `-v` flags (1 debug, 2 or more trace).
    pub verbose: u8,
    /// `-q`: errors only.
    pub quiet: bool,
}

impl Verbosity {
    /// The filter directive these flags ask for, or `None` to defer to `RUST_LOG` (then `info`).
    /// A flag on the command line is the user's latest word, so it wins over the environment.
    pub fn directive(self) -> Option<&'static str> {
        match (self.quiet, self.verbose) {
            (true, _) => Some("error"),
            (false, 0) => None,
            (false, 1) => Some("debug"),
            (false, _) => Some("trace"),
        }
    }
}

/// Installs the subscriber (once per process; a second call is ignored, as in tests that run a
/// command twice). Colour only on a terminal, never with `NO_COLOR` set.
///
/// A flag's level is also written into this process's `RUST_LOG`, so the `sitl` and agent
/// processes `offboard` starts log at the same level. Call it first thing in `main`'s run, before
/// any thread exists (changing the environment is only sound then).
pub fn init(v: Verbosity) {
    let filter = match v.directive() {
        Some(d) => {
            std::env::set_var("RUST_LOG", d);
            EnvFilter::new(d)
        }
        None => match std::env::var("RUST_LOG") {
            Ok(s) if !s.trim().is_empty() => EnvFilter::try_new(&s).unwrap_or_else(|e| {
                // Before any subscriber exists this is the only way to say it.
                eprintln!("RUST_LOG={s:?} is not a filter ({e}); logging at info");
                EnvFilter::new("info")
            }),
            _ => EnvFilter::new("info"),
        },
    };
    let ansi = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none();
    // No target: every message already starts with the command's name ("sitl:", "offboard:").
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(ansi)
        .with_target(false)
        .try_init();
}

#[cfg(test)]
mod tests {
    use super::Verbosity;

    #[test]
    fn flags_map_to_levels_and_quiet_wins() {
        assert_eq!(Verbosity::default().directive(), None);
        assert_eq!(
            Verbosity {
                verbose: 1,
                quiet: false
            }
            .directive(),
            Some("debug")
        );
        assert_eq!(
            Verbosity {
                verbose: 3,
                quiet: false
            }
            .directive(),
            Some("trace")
        );
        assert_eq!(
            Verbosity {
                verbose: 2,
                quiet: true
            }
            .directive(),
            Some("error")
        );
    }
}
