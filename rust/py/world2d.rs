//! Python bindings of the 2D mobile agent world (issue 3): the `Mobile2D` class and the dataset
//! generator. Every input is validated by the core, whose errors map to Python exceptions.

use numpy::prelude::*;
use numpy::{PyArray1, PyArray2, PyArray3};
use pyo3::prelude::*;

use super::convert::{int_arg, nonneg_u64, real_arg};
use super::errors::IntoPy;
use crate::world::mobile2d::{self, Mobile2D};
use crate::world::mobile2d_controller::{Controller, CRUISE};
use crate::world::mobile2d_dataset::{dataset, DATASET_NAMES, DIMS};

/// The rapier2d world of Experiment 1 with the agent, the obstacle and the walls.
#[pyclass(name = "Mobile2D", module = "tglean_rs._core", subclass)]
pub struct PyMobile2D {
    world: Mobile2D,
    controller: Controller,
}

#[pymethods]
impl PyMobile2D {
    #[new]
    fn new() -> Self {
        Self {
            world: Mobile2D::new(),
            controller: Controller::new(),
        }
    }

    /// Puts the agent at (x, y) with `heading`, at rest; clears the history and the controller.
    #[pyo3(signature = (x = mobile2d::START[0], y = mobile2d::START[1], heading = 0.0), text_signature = "($self, x=0.5, y=0.1, heading=0.0)")]
    fn reset(
        &mut self,
        #[pyo3(from_py_with = real_arg)] x: f64,
        #[pyo3(from_py_with = real_arg)] y: f64,
        #[pyo3(from_py_with = real_arg)] heading: f64,
    ) -> PyResult<()> {
        self.world.reset([x, y], heading).py_err()?;
        self.controller = Controller::new();
        Ok(())
    }

    /// Moves with absolute `heading` (radians, 0 = +y) and `speed` (distance this step);
    /// returns the new (bearing, distance).
    fn step_heading<'py>(
        &mut self,
        py: Python<'py>,
        #[pyo3(from_py_with = real_arg)] heading: f64,
        #[pyo3(from_py_with = real_arg)] speed: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.world.step_heading(heading, speed).py_err()?;
        Ok(self.observe(py))
    }

    /// Plan-following mode: straight toward (x, y) by at most `max_step` (the target may lie
    /// past a wall: the walls stop the agent); returns the observation.
    #[pyo3(signature = (x, y, max_step = CRUISE), text_signature = "($self, x, y, max_step=0.025)")]
    fn step_toward<'py>(
        &mut self,
        py: Python<'py>,
        #[pyo3(from_py_with = real_arg)] x: f64,
        #[pyo3(from_py_with = real_arg)] y: f64,
        #[pyo3(from_py_with = real_arg)] max_step: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.world.step_toward([x, y], max_step).py_err()?;
        Ok(self.observe(py))
    }

    /// One step of the teacher's PI controller toward (x, y) at requested `speed`; with
    /// `slow_to_stop` the speed is divided by 1.4. Returns the observation.
    #[pyo3(signature = (x, y, speed = CRUISE, slow_to_stop = false), text_signature = "($self, x, y, speed=0.025, slow_to_stop=False)")]
    fn step_goto<'py>(
        &mut self,
        py: Python<'py>,
        #[pyo3(from_py_with = real_arg)] x: f64,
        #[pyo3(from_py_with = real_arg)] y: f64,
        #[pyo3(from_py_with = real_arg)] speed: f64,
        slow_to_stop: bool,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        mobile2d::check_in_workspace("target", [x, y]).py_err()?;
        mobile2d::check_speed(speed).py_err()?;
        let s = self.world.state();
        let cmd =
            self.controller
                .command(s.position, s.heading, s.speed, [x, y], speed, slow_to_stop);
        self.world.step_heading(cmd.heading, cmd.speed).py_err()?;
        Ok(self.observe(py))
    }

    /// The agent's exteroception (bearing, distance) relative to (0, 0.5).
    fn observe<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.world.observe())
    }

    /// Positions since the last reset, shape (steps + 1, 2).
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let h = self.world.history();
        let flat: Vec<f64> = h.iter().flatten().copied().collect();
        PyArray1::from_vec(py, flat).reshape([h.len(), 2])
    }

    /// Whether the agent's ball cannot be at (x, y): it would overlap the obstacle or a wall,
    /// or lie outside the workspace (where `reset` refuses it too).
    fn overlaps_at(
        &self,
        #[pyo3(from_py_with = real_arg)] x: f64,
        #[pyo3(from_py_with = real_arg)] y: f64,
    ) -> PyResult<bool> {
        crate::error::check_finite("position", &[x, y]).py_err()?;
        Ok(self.world.overlaps_at([x, y]))
    }

    /// The agent's position (x, y).
    #[getter]
    fn position(&self) -> (f64, f64) {
        let [x, y] = self.world.position();
        (x, y)
    }

    /// The agent's heading (radians, 0 = +y, not wrapped).
    #[getter]
    fn heading(&self) -> f64 {
        self.world.state().heading
    }

    /// The speed of the last step (0 after a blocked step).
    #[getter]
    fn speed(&self) -> f64 {
        self.world.state().speed
    }

    /// Whether the last step was blocked by the obstacle or a wall.
    #[getter]
    fn collided(&self) -> bool {
        self.world.collided()
    }

    fn __repr__(&self) -> String {
        let s = self.world.state();
        format!(
            "Mobile2D(position=({:.4}, {:.4}), heading={:.4}, speed={:.4}, collided={})",
            s.position[0],
            s.position[1],
            s.heading,
            s.speed,
            self.world.collided()
        )
    }
}

/// The named Experiment 1 dataset as a float64 array (sequences, steps, 5).
#[pyfunction]
#[pyo3(signature = (name, seed = 0))]
fn mobile2d_dataset<'py>(
    py: Python<'py>,
    name: &str,
    #[pyo3(from_py_with = int_arg)] seed: i128,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let seed = nonneg_u64("seed", seed)?;
    let d = dataset(name, seed).py_err()?;
    PyArray1::from_vec(py, d.data).reshape([d.sequences, d.steps, DIMS])
}

/// Names of the datasets `mobile2d_dataset` knows.
#[pyfunction]
fn mobile2d_dataset_names() -> Vec<&'static str> {
    DATASET_NAMES.to_vec()
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyMobile2D>()?;
    m.add_function(wrap_pyfunction!(mobile2d_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(mobile2d_dataset_names, m)?)?;
    Ok(())
}
