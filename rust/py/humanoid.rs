//! Python bindings of the Experiment 2 world (`rust/world/humanoid/`). Thin: validation and
//! errors come from the core (mapped by `errors::to_py`); nothing here panics on user input.

use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::convert::{int_arg, nonneg, nonneg_u64, opt_real_arg, real_arg, real_list_arg};
use super::errors::IntoPy;
use super::interrupt;
use crate::error::Error;
use crate::world::humanoid::dataset::{
    generate_until, teach, Dataset, GenConfig, Trajectory, N_DIMS,
};
use crate::world::humanoid::robot::{JOINTS, N_CMD, N_JOINTS};
use crate::world::humanoid::scene;
use crate::world::humanoid::teacher::SEQ_LEN;
use crate::world::humanoid::{Goal, HumanoidWorld, WorldConfig, CONTROL_HZ, SUBSTEPS};

fn goal_of(goal: Option<f64>) -> Goal {
    match goal {
        Some(a) => Goal::Place(a),
        None => Goal::Swing,
    }
}

fn xy(v: &[f64]) -> PyResult<[f64; 2]> {
    if v.len() != 2 {
        return Err(Error::shape("object_xy", [2], [v.len()])).py_err();
    }
    Ok([v[0], v[1]])
}

/// The simulated humanoid (rapier3d). `goal`: g_alpha in [-1, 1] for grasp-place, None for swing.
#[pyclass(name = "HumanoidWorld", module = "tglean_rs._core")]
pub struct PyHumanoidWorld {
    inner: HumanoidWorld,
}

#[pymethods]
impl PyHumanoidWorld {
    #[new]
    #[pyo3(signature = (object_xy, goal=None, tracking_noise=0.0, noise_seed=0))]
    fn new(
        #[pyo3(from_py_with = real_list_arg)] object_xy: Vec<f64>,
        #[pyo3(from_py_with = opt_real_arg)] goal: Option<f64>,
        #[pyo3(from_py_with = real_arg)] tracking_noise: f64,
        #[pyo3(from_py_with = int_arg)] noise_seed: i128,
    ) -> PyResult<Self> {
        let noise_seed = nonneg_u64("noise_seed", noise_seed)?;
        if !tracking_noise.is_finite() || tracking_noise < 0.0 {
            return Err(Error::Config(format!(
                "tracking_noise must be >= 0, got {tracking_noise}"
            )))
            .py_err();
        }
        let cfg = WorldConfig {
            tracking_noise,
            noise_seed,
            ..Default::default()
        };
        let inner = HumanoidWorld::new(cfg, xy(&object_xy)?, goal_of(goal)).py_err()?;
        Ok(Self { inner })
    }

    /// One control step (0.1 s) toward 14 joint targets (radians; clamped to the limits).
    fn step(&mut self, #[pyo3(from_py_with = real_list_arg)] targets: Vec<f64>) -> PyResult<()> {
        self.inner.step(&targets).py_err()
    }

    /// The observation: dict of joints (14), head (2), object_position (3),
    /// object_quaternion (4, xyzw), object_speed, grasped.
    fn observe<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let o = self.inner.observe();
        let d = PyDict::new(py);
        d.set_item("joints", PyArray1::from_vec(py, o.joints.to_vec()))?;
        d.set_item("head", PyArray1::from_vec(py, o.head.to_vec()))?;
        d.set_item(
            "object_position",
            PyArray1::from_vec(py, o.object_position.to_vec()),
        )?;
        d.set_item(
            "object_quaternion",
            PyArray1::from_vec(py, o.object_quaternion.to_vec()),
        )?;
        d.set_item("object_speed", o.object_speed)?;
        d.set_item("grasped", o.grasped)?;
        Ok(d)
    }

    /// World poses of the 16 links: array (16, 7) of position xyz + quaternion xyzw.
    fn link_poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        let mut v = Vec::with_capacity(N_JOINTS * 7);
        for i in 0..N_JOINTS {
            let p = self.inner.link_pose(i);
            let t = p.translation.vector;
            let q = p.rotation.quaternion();
            v.extend_from_slice(&[t.x, t.y, t.z, q.i, q.j, q.k, q.w]);
        }
        PyArray1::from_vec(py, v).reshape([N_JOINTS, 7])
    }

    /// Measured angles of all 16 joints (14 commanded, then head pan, tilt).
    fn joint_angles<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.joint_angles().to_vec())
    }

    /// Control steps since the reset.
    #[getter]
    fn steps(&self) -> usize {
        self.inner.steps()
    }

    /// Worst hand-object and object-surface penetrations since the reset, metres.
    fn diagnostics(&self) -> (f64, f64) {
        let d = self.inner.diagnostics();
        (d.max_hand_penetration, d.max_surface_penetration)
    }

    /// (control step, grasped) at every grasp/release event.
    fn grasp_events(&self) -> Vec<(usize, bool)> {
        self.inner.grasp_events().to_vec()
    }
}

/// The recorded arrays of `trajs`, each flattened in order: motor targets ((rows - 1) x
/// N_CMD per trajectory) and the object's path (rows x 3).
fn targets_and_paths<'a>(trajs: impl IntoIterator<Item = &'a Trajectory>) -> (Vec<f64>, Vec<f64>) {
    let (mut targets, mut path) = (Vec::new(), Vec::new());
    for t in trajs {
        targets.extend(t.episode.targets.iter().flatten());
        path.extend(
            t.episode
                .observations
                .iter()
                .flat_map(|o| o.object_position),
        );
    }
    (targets, path)
}

/// The scripted teacher's trajectory for one object position and goal (a fresh world, no
/// tracking noise): a dict of `raw` (100, 20), `targets` (99, 14), `object_path` (100, 3),
/// `success`, `reason`, `place_error` (m, NaN for a swing) and `distal_step` (or None).
#[pyfunction]
#[pyo3(signature = (object_xy, goal=None))]
fn humanoid_teach<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = real_list_arg)] object_xy: Vec<f64>,
    #[pyo3(from_py_with = opt_real_arg)] goal: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let (at, goal) = (xy(&object_xy)?, goal_of(goal));
    let t = py
        .detach(|| teach(&WorldConfig::default(), at, goal, 0))
        .py_err()?;
    let d = PyDict::new(py);
    let raw: Vec<f64> = t.raw.iter().flatten().copied().collect();
    d.set_item(
        "raw",
        PyArray1::from_vec(py, raw).reshape([SEQ_LEN, N_DIMS])?,
    )?;
    let (targets, path) = targets_and_paths([&t]);
    d.set_item(
        "targets",
        PyArray1::from_vec(py, targets).reshape([SEQ_LEN - 1, N_CMD])?,
    )?;
    d.set_item(
        "object_path",
        PyArray1::from_vec(py, path).reshape([SEQ_LEN, 3])?,
    )?;
    d.set_item("success", t.outcome.success)?;
    d.set_item("reason", t.outcome.reason)?;
    d.set_item("place_error", t.outcome.place_error)?;
    d.set_item("distal_step", t.distal_step)?;
    Ok(d)
}

/// Generates the Experiment 2 dataset; returns a dict (see `_core.pyi`).
#[pyfunction]
#[pyo3(signature = (seed=0, n_place=120, n_swing=80, threads=2, tracking_noise=0.0))]
fn humanoid_dataset<'py>(
    py: Python<'py>,
    #[pyo3(from_py_with = int_arg)] seed: i128,
    #[pyo3(from_py_with = int_arg)] n_place: i128,
    #[pyo3(from_py_with = int_arg)] n_swing: i128,
    #[pyo3(from_py_with = int_arg)] threads: i128,
    #[pyo3(from_py_with = real_arg)] tracking_noise: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let cfg = dataset_config(seed, n_place, n_swing, threads, tracking_noise)?;
    let ds = generate_interruptibly(py, &cfg)?;
    dataset_dict(py, &ds, cfg.seed)
}

/// The generator's settings from `humanoid_dataset`'s arguments, checked.
fn dataset_config(
    seed: i128,
    n_place: i128,
    n_swing: i128,
    threads: i128,
    tracking_noise: f64,
) -> PyResult<GenConfig> {
    let seed = nonneg_u64("seed", seed)?;
    let n_place = nonneg("n_place", n_place)?;
    let n_swing = nonneg("n_swing", n_swing)?;
    let threads = nonneg("threads", threads)?;
    if !tracking_noise.is_finite() || tracking_noise < 0.0 {
        return Err(Error::Config(format!(
            "tracking_noise must be >= 0, got {tracking_noise}"
        )))
        .py_err();
    }
    if n_place.saturating_add(n_swing) == 0 {
        return Err(Error::Config("n_place + n_swing must be >= 1".into())).py_err();
    }
    Ok(GenConfig {
        seed,
        n_place,
        n_swing,
        threads,
        world: WorldConfig {
            tracking_noise,
            noise_seed: seed,
            ..Default::default()
        },
    })
}

/// Runs the generator without the GIL. Ctrl-C ends it about 50 ms after each worker's current
/// trajectory, raising the error the signal handler raised.
fn generate_interruptibly(py: Python<'_>, cfg: &GenConfig) -> PyResult<Dataset> {
    let mut signal = None;
    let mut stop = || {
        signal = interrupt::pending();
        signal.is_some()
    };
    let ds = py.detach(|| generate_until(cfg, &mut stop));
    if let Some(e) = signal {
        return Err(e);
    }
    ds.py_err()
}

/// The dataset as `humanoid_dataset`'s dict: arrays, per-trajectory lists and the report.
fn dataset_dict<'py>(py: Python<'py>, ds: &Dataset, seed: u64) -> PyResult<Bound<'py, PyDict>> {
    let n = ds.trajectories.len();
    let d = PyDict::new(py);
    d.set_item(
        "raw",
        PyArray1::from_vec(py, ds.raw_flat()).reshape([n, SEQ_LEN, N_DIMS])?,
    )?;
    d.set_item(
        "scaled",
        PyArray1::from_vec(py, ds.scaled_flat()).reshape([n, SEQ_LEN, N_DIMS])?,
    )?;
    d.set_item("lo", PyArray1::from_vec(py, ds.scaling.lo.to_vec()))?;
    d.set_item("hi", PyArray1::from_vec(py, ds.scaling.hi.to_vec()))?;
    let starts: Vec<f64> = ds
        .trajectories
        .iter()
        .flat_map(|t| t.outcome.object_start)
        .collect();
    d.set_item(
        "object_start",
        PyArray1::from_vec(py, starts).reshape([n, 2])?,
    )?;
    let (targets, path) = targets_and_paths(&ds.trajectories);
    d.set_item(
        "targets",
        PyArray1::from_vec(py, targets).reshape([n, SEQ_LEN - 1, N_CMD])?,
    )?;
    d.set_item(
        "object_path",
        PyArray1::from_vec(py, path).reshape([n, SEQ_LEN, 3])?,
    )?;
    let goals: Vec<Option<f64>> = ds
        .trajectories
        .iter()
        .map(|t| match t.outcome.goal {
            Goal::Place(a) => Some(a),
            Goal::Swing => None,
        })
        .collect();
    d.set_item("goal", goals)?;
    let success: Vec<bool> = ds.trajectories.iter().map(|t| t.outcome.success).collect();
    d.set_item("success", success)?;
    let reason: Vec<&str> = ds
        .trajectories
        .iter()
        .map(|t| t.outcome.reason.as_ref())
        .collect();
    d.set_item("reason", reason)?;
    let place_error: Vec<f64> = ds
        .trajectories
        .iter()
        .map(|t| t.outcome.place_error)
        .collect();
    d.set_item("place_error", place_error)?;
    let distal: Vec<Option<usize>> = ds.trajectories.iter().map(|t| t.distal_step).collect();
    d.set_item("distal_step", distal)?;
    let r = ds.report();
    d.set_item("report", r.to_string())?;
    d.set_item("place_rate", r.place_rate())?;
    d.set_item("swing_rate", r.swing_rate())?;
    d.set_item("seed", seed)?;
    Ok(d)
}

/// Geometry and timing constants of the world (for renderers and scripts).
#[pyfunction]
fn humanoid_constants(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("control_hz", CONTROL_HZ)?;
    d.set_item("substeps", SUBSTEPS)?;
    d.set_item("seq_len", SEQ_LEN)?;
    // the teacher's swinging phase, rows [start, end): the rows the swing metric compares
    d.set_item(
        "swing_rows",
        (
            crate::world::humanoid::teacher::SWING_CARRY_END + 1,
            SEQ_LEN,
        ),
    )?;
    d.set_item("table_x", scene::TABLE_X.to_vec())?;
    d.set_item("table_half_y", scene::TABLE_HALF_Y)?;
    d.set_item("workspace_x", scene::WORKSPACE_X.to_vec())?;
    d.set_item("workspace_y", scene::WORKSPACE_Y.to_vec())?;
    d.set_item("platform_x", scene::PLATFORM_X.to_vec())?;
    d.set_item("platform_half_y", scene::PLATFORM_HALF_Y)?;
    d.set_item("platform_height", scene::PLATFORM_HEIGHT)?;
    d.set_item("goal_x", scene::GOAL_X)?;
    d.set_item("goal_y_max", scene::GOAL_Y_MAX)?;
    d.set_item("object_radius", scene::OBJ_RADIUS)?;
    d.set_item("object_half_height", scene::OBJ_HALF_HEIGHT)?;
    d.set_item(
        "hand_half",
        crate::world::humanoid::robot::HAND_HALF.to_vec(),
    )?;
    d.set_item("hand_offset", crate::world::humanoid::robot::HAND_OFFSET)?;
    d.set_item(
        "joint_names",
        JOINTS.iter().map(|j| j.name).collect::<Vec<_>>(),
    )?;
    d.set_item(
        "joint_parents",
        JOINTS.iter().map(|j| j.parent).collect::<Vec<_>>(),
    )?;
    d.set_item(
        "joint_limits",
        JOINTS.iter().map(|j| j.limits.to_vec()).collect::<Vec<_>>(),
    )?;
    d.set_item("base", crate::world::humanoid::robot::BASE.to_vec())?;
    d.set_item("home", crate::world::humanoid::sim::HOME.to_vec())?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyHumanoidWorld>()?;
    m.add_function(wrap_pyfunction!(humanoid_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(humanoid_teach, m)?)?;
    m.add_function(wrap_pyfunction!(humanoid_constants, m)?)?;
    Ok(())
}
