//! `Formation`: the scenario's discretised distributed law (19) (`offboard::controller`) with its
//! phases, stepped once per control period from the agents' outputs, as `offboard run` does.

use crate::arrays::{matrix, rows_to_numpy};
use crate::scenario::{load_any, Scenario};
use offboard::controller::FormationController;
use offboard::runner::CHANNELS;
use offboard::scenario::Scenario as Inner;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::sync::Arc;

/// The corrected law (19) for every agent of a scenario:
///   u_i = beta Sigma_c [ sum_j w_ij ((y_j - h_j) - (y_i - h_i)) + w_0i (r + h_i - y_i) ] (+ r + h_i
/// with feed-forward), each channel discretised at the control rate (ZOH or Tustin, as the file
/// says). Outputs y and setpoints u are (agents, 6) [x, y, z (NED m), roll, pitch, yaw (rad)].
///
/// Formation(scenario): a Scenario, a path or a dict. `step(outputs, t)` is one control tick at
/// scenario time t (s), in the phase active at t; call it every `dt` seconds.
#[pyclass(module = "tiltswarm._core")]
pub struct Formation {
    scn: Arc<Inner>,
    ctrl: FormationController,
    y: Vec<[f64; CHANNELS]>,
    u: Vec<[f64; CHANNELS]>,
}

impl Formation {
    fn phase(&self, t: f64) -> usize {
        // A tick belongs to the phase that has started (t = k / rate rounding), as the runner.
        self.scn.phase_at(t + 1e-9 / self.scn.controller.rate_hz)
    }

    fn check_t(t: f64) -> PyResult<()> {
        if t.is_finite() {
            Ok(())
        } else {
            Err(PyValueError::new_err(format!("t = {t}: must be finite")))
        }
    }
}

#[pymethods]
impl Formation {
    #[new]
    fn new(py: Python<'_>, scenario: &Bound<'_, PyAny>) -> PyResult<Formation> {
        let scn = match scenario.cast::<Scenario>() {
            Ok(s) => Arc::clone(&s.get().inner),
            Err(_) => Arc::new(load_any(py, scenario)?),
        };
        let mut ctrl = scn.discrete_controller.clone();
        ctrl.reset();
        let n = scn.agents();
        Ok(Formation {
            scn,
            ctrl,
            y: vec![[0.0; CHANNELS]; n],
            u: vec![[0.0; CHANNELS]; n],
        })
    }

    /// Zero every controller state (the start of an episode).
    fn reset(&mut self) {
        self.ctrl.reset();
    }

    /// step(outputs, t) -> (agents, 6) setpoints u_i of (19) at scenario time t.
    /// outputs: float64 (agents, 6) [x, y, z, roll, pitch, yaw]; non-finite values raise.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        outputs: &Bound<'py, PyAny>,
        t: f64,
    ) -> PyResult<Bound<'py, PyAny>> {
        Self::check_t(t)?;
        let n = self.y.len();
        let (_, flat) = matrix(py, "outputs", outputs, n, &[CHANNELS])?;
        for (yi, row) in self.y.iter_mut().zip(flat.chunks(CHANNELS)) {
            yi.copy_from_slice(row);
        }
        let p = &self.scn.phases[self.phase(t)];
        let r = p.reference_at(t);
        self.ctrl.step(&self.y, &p.offsets, &r, &mut self.u);
        rows_to_numpy(py, &self.u)
    }

    /// Index of the phase active at t.
    fn phase_at(&self, t: f64) -> PyResult<usize> {
        Self::check_t(t)?;
        Ok(self.phase(t))
    }

    /// Reference r(t) (6,) of the active phase.
    fn reference(&self, t: f64) -> PyResult<Vec<f64>> {
        Self::check_t(t)?;
        Ok(self.scn.phases[self.phase(t)].reference_at(t).to_vec())
    }

    /// Offsets h_i (agents, 6) of the active phase.
    fn offsets<'py>(&self, py: Python<'py>, t: f64) -> PyResult<Bound<'py, PyAny>> {
        Self::check_t(t)?;
        rows_to_numpy(py, &self.scn.phases[self.phase(t)].offsets)
    }

    /// Formation targets r(t) + h_i (agents, 6): where each agent should be.
    fn targets<'py>(&self, py: Python<'py>, t: f64) -> PyResult<Bound<'py, PyAny>> {
        Self::check_t(t)?;
        let p = &self.scn.phases[self.phase(t)];
        let r = p.reference_at(t);
        let d: Vec<[f64; CHANNELS]> = p
            .offsets
            .iter()
            .map(|h| std::array::from_fn(|c| r[c] + h[c]))
            .collect();
        rows_to_numpy(py, &d)
    }

    /// Control period (s) = 1 / controller.rate_hz.
    #[getter]
    fn dt(&self) -> f64 {
        self.ctrl.dt()
    }

    #[getter]
    fn beta(&self) -> f64 {
        self.ctrl.beta()
    }

    #[getter]
    fn agents(&self) -> usize {
        self.y.len()
    }

    /// The scenario this formation flies.
    #[getter]
    fn scenario(&self) -> Scenario {
        Scenario {
            inner: Arc::clone(&self.scn),
        }
    }
}
