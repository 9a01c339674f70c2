//! `tiltswarm._core`: the Python extension over the existing crates, no second implementation.
//!
//! - `fleet::Fleet`: N vehicles of `sitl::core` stepped together with the GIL released;
//!   parameters by their PARAM names, validated by `sitl`'s own parameter table.
//! - `scenario::Scenario`, `analyze`: `offboard::scenario` loading/validation and
//!   `offboard::analysis` (the `offboard analyze --json` object).
//! - `formation::Formation`: `offboard::controller`'s distributed law (19) with the
//!   scenario's phases (reference r(t), offsets h_i), for the environments and baselines.
//! - `identify_channel`: `offboard::ident`'s NI-constrained fit of one channel.
//!
//! Frames and units are the project's: NED world, FRD body, SI, radians.

use pyo3::prelude::*;

mod arrays;
mod fleet;
mod formation;
mod ident;
mod scenario;

pyo3::create_exception!(
    _core,
    ScenarioError,
    pyo3::exceptions::PyValueError,
    "A scenario that cannot be used; attributes `file`, `field`, `value`, `reason` (and `line`, `column` for syntax errors)."
);

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<fleet::Fleet>()?;
    m.add_class::<scenario::Scenario>()?;
    m.add_class::<formation::Formation>()?;
    m.add("ScenarioError", m.py().get_type::<ScenarioError>())?;
    m.add_function(wrap_pyfunction!(scenario::analyze, m)?)?;
    m.add_function(wrap_pyfunction!(ident::identify_channel, m)?)?;
    m.add_function(wrap_pyfunction!(fleet::param_names, m)?)?;
    m.add("CHANNELS", offboard::runner::CHANNELS)?;
    m.add("DEFAULT_DT", sitl::core::DEFAULT_DT)?;
    Ok(())
}
