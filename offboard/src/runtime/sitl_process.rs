//! The `sitl` child process, one way for every part of offboard that starts vehicles (the fleet
//! run [`super::sitl`], the per-agent launcher [`super::agent::launch_local`], the
//! identification flight [`super::identify`]): find the executable, start it with the caller's
//! arguments, wait for its `READY` lines (one per vehicle, printed once its sockets are bound;
//! docs/sitl.md), and stop it when the guard is dropped. docs/architecture.md shows where this
//! sits in the runtime layer.

use std::ffi::OsStr;
use std::fmt;
use std::io::{BufRead as _, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// How long a started `sitl` may take to print all its READY lines.
pub const READY_TIMEOUT: Duration = Duration::from_secs(20);

/// How long a SIGTERMed sitl may take to flush its tlogs/ULogs and exit before it is killed.
const EXIT_GRACE: Duration = Duration::from_secs(5);

/// Most lines of other stdout output kept for the error of a start that failed.
const KEEP_PRINTED: usize = 8;

/// Why `sitl` could not be found or started.
#[derive(Debug)]
pub enum SitlProcessError {
    /// The path of this executable (beside which `sitl` is looked for) is unknown.
    OwnPath(std::io::Error),
    /// No file at the path looked at.
    NotFound(PathBuf),
    /// The operating system refused to start it.
    Spawn {
        /// The executable.
        binary: PathBuf,
        /// What the OS said.
        error: std::io::Error,
    },
    /// Fewer READY lines than vehicles within [`READY_TIMEOUT`], or it exited first.
    NotReady {
        /// The executable.
        binary: PathBuf,
        /// READY lines seen.
        ready: usize,
        /// READY lines expected (one per vehicle).
        expected: usize,
        /// Its exit status if it has exited (else it was still running at the timeout).
        exited: Option<ExitStatus>,
        /// Its last lines on stdout other than READY (its log goes to our stderr).
        printed: Vec<String>,
    },
}

impl fmt::Display for SitlProcessError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SitlProcessError::OwnPath(e) => write!(f, "cannot locate offboard: {e}"),
            SitlProcessError::NotFound(p) => write!(
                f,
                "the `sitl` executable was not found at {}; build it with `cargo build --release \
                 -p sitl` (it lands beside offboard), pass --sitl PATH, or --connect to running \
                 vehicles",
                p.display()
            ),
            SitlProcessError::Spawn { binary, error } => {
                write!(f, "cannot start {}: {error}", binary.display())
            }
            SitlProcessError::NotReady {
                binary,
                ready,
                expected,
                exited,
                printed,
            } => {
                match exited {
                    Some(status) => write!(
                        f,
                        "{} exited ({status}) after {ready} of {expected} READY lines",
                        binary.display()
                    )?,
                    None => write!(
                        f,
                        "{} printed {ready} of {expected} READY lines within {} s (ports in use?)",
                        binary.display(),
                        READY_TIMEOUT.as_secs()
                    )?,
                }
                if !printed.is_empty() {
                    write!(f, "; it printed: {}", printed.join(" | "))?;
                }
                Ok(())
            }
        }
    }
}

impl std::error::Error for SitlProcessError {}

/// The `sitl` executable: `explicit` if given, else `sitl` beside this executable.
///
/// # Errors
/// [`SitlProcessError::NotFound`] (with how to build it) when there is no file there.
pub fn find_sitl(explicit: Option<&Path>) -> Result<PathBuf, SitlProcessError> {
    let candidate = match explicit {
        Some(p) => p.to_path_buf(),
        None => std::env::current_exe()
            .map_err(SitlProcessError::OwnPath)?
            .with_file_name(format!("sitl{}", std::env::consts::EXE_SUFFIX)),
    };
    if candidate.is_file() {
        Ok(candidate)
    } else {
        Err(SitlProcessError::NotFound(candidate))
    }
}

/// A running `sitl` child. Dropping it stops it: SIGTERM first (sitl's clean exit writes the
/// end of its --tlog/--ulog files, which a kill would lose), SIGKILL if it has not exited
/// within a grace time, then it is reaped.
#[derive(Debug)]
pub struct SitlProcess {
    child: Child,
}

impl SitlProcess {
    /// Start `binary` with `args` (stdin closed, stderr inherited, stdout read here) and wait
    /// until it has printed `vehicles` READY lines.
    ///
    /// # Errors
    /// [`SitlProcessError::Spawn`], or [`SitlProcessError::NotReady`] naming the binary, how
    /// many READY lines it printed and what else it printed (the child is stopped).
    pub fn start<I, S>(binary: &Path, args: I, vehicles: usize) -> Result<Self, SitlProcessError>
    where
        I: IntoIterator<Item = S>,
        S: AsRef<OsStr>,
    {
        let mut child = Command::new(binary)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|error| SitlProcessError::Spawn {
                binary: binary.to_path_buf(),
                error,
            })?;
        let stdout = child.stdout.take();
        let mut proc = SitlProcess { child };
        let Some(stdout) = stdout else {
            return Err(proc.not_ready(binary, false, 0, vehicles, Vec::new()));
        };
        // Lines are read on a thread so that the wait has a timeout; it ends with sitl's stdout.
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let deadline = Instant::now() + READY_TIMEOUT;
        let (mut ready, mut printed) = (0, Vec::new());
        while ready < vehicles {
            let left = deadline.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left) {
                Ok(line) if line.starts_with("READY") => ready += 1,
                Ok(line) => {
                    if printed.len() == KEEP_PRINTED {
                        printed.remove(0);
                    }
                    printed.push(line);
                }
                Err(e) => {
                    let closed = e == mpsc::RecvTimeoutError::Disconnected;
                    return Err(proc.not_ready(binary, closed, ready, vehicles, printed));
                }
            }
        }
        Ok(proc)
    }

    fn not_ready(
        &mut self,
        binary: &Path,
        stdout_closed: bool,
        ready: usize,
        expected: usize,
        printed: Vec<String>,
    ) -> SitlProcessError {
        // A closed stdout usually means it exited: give it a moment to be reapable, so the
        // error can say how it ended.
        let tries = if stdout_closed { 20 } else { 1 };
        let mut exited = None;
        for _ in 0..tries {
            if let Ok(Some(status)) = self.child.try_wait() {
                exited = Some(status);
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        SitlProcessError::NotReady {
            binary: binary.to_path_buf(),
            ready,
            expected,
            exited,
            printed,
        }
    }
}

impl Drop for SitlProcess {
    fn drop(&mut self) {
        if let Ok(Some(_)) = self.child.try_wait() {
            return;
        }
        #[cfg(unix)]
        #[allow(
            unsafe_code,
            reason = "std has no way to send SIGTERM to a child; kill(2) via libc"
        )]
        if let Ok(pid) = libc::pid_t::try_from(self.child.id()) {
            // SAFETY: kill(2) on our own child's pid, which is not reaped yet (so not reused).
            if unsafe { libc::kill(pid, libc::SIGTERM) } == 0 {
                let deadline = Instant::now() + EXIT_GRACE;
                while Instant::now() < deadline {
                    match self.child.try_wait() {
                        Ok(Some(_)) => return,
                        Ok(None) => std::thread::sleep(Duration::from_millis(10)),
                        Err(_) => break,
                    }
                }
            }
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
