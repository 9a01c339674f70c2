//! The runtime shell: everything that owns a socket, a child process, a thread or the wall
//! clock. The MAVLink link to the vehicles ([`fleet`]), the `sitl` fleet run ([`sitl`]), the
//! per-agent deployment ([`agent`]), the identification flight ([`identify`]), the `sitl`
//! child process the last three start ([`sitl_process`]) and the one passive listener under
//! `fleet::Monitor` and `offboard monitor` ([`listener`]). The pure
//! layers it drives (telemetry fold, closed loop, controller, report) take time as a
//! parameter. docs/architecture.md shows the layers and the data flow.

pub mod agent;
pub mod fleet;
pub mod identify;
pub mod listener;
pub mod sitl;
pub mod sitl_process;

use crate::closed_loop::{run_linear, RunError, Trace};
use crate::scenario::{PlantKind, Scenario};

/// Run a scenario with its own plant (`opts` only matter for `plant = "sitl"`).
/// `progress(t, duration)` is called now and then.
///
/// # Errors
/// [`RunError::Model`] / [`RunError::Plant`] for the linear plant; for SITL also
/// [`RunError::Setup`] and [`RunError::Fleet`].
pub fn run(
    scn: &Scenario,
    opts: &sitl::SitlOptions,
    progress: &mut dyn FnMut(f64, f64),
) -> Result<Trace, RunError> {
    match &scn.plant.kind {
        PlantKind::Sitl(spec) => sitl::run_sitl(scn, spec, opts, progress),
        PlantKind::Linear { .. } => run_linear(scn, progress),
    }
}
