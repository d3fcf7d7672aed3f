//! `safeteach.Controller`: the safety-filtered compliance controller of a model, its settings
//! and obstacles from plain Python data (the `[controller]` table and `[[obstacles]]` entries of
//! a scenario file, through the same serde types), and its 1 ms step from numpy arrays.

use crate::convert::{
    finite, matrix3, matrix_out, pair, serialize, to_json, value_error, vector, vector_out,
};
use crate::model::{with_arm, PyModel};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};
use safeteach::{Controller, ExternalEstimate, Obstacle, Reference, Settings, StepFlag, StepInput};
use safeteach_dynamics::Vec6;

/// A reference rotation matrix may differ from a rotation by this much (`max |RᵀR − I|`): the
/// controller's own test of a unit quaternion (`|‖q‖ − 1| < 1e-6`).
const ROTATION_TOLERANCE: f64 = 1e-6;

/// A controller of any supported number of degrees of freedom.
pub enum AnyController {
    /// 1 DoF.
    D1(Box<Controller<1>>),
    /// 2 DoF.
    D2(Box<Controller<2>>),
    /// 3 DoF.
    D3(Box<Controller<3>>),
    /// 4 DoF.
    D4(Box<Controller<4>>),
    /// 5 DoF.
    D5(Box<Controller<5>>),
    /// 6 DoF.
    D6(Box<Controller<6>>),
    /// 7 DoF.
    D7(Box<Controller<7>>),
}

macro_rules! with_controller {
    ($value:expr, $c:ident => $body:expr) => {
        match $value {
            AnyController::D1($c) => $body,
            AnyController::D2($c) => $body,
            AnyController::D3($c) => $body,
            AnyController::D4($c) => $body,
            AnyController::D5($c) => $body,
            AnyController::D6($c) => $body,
            AnyController::D7($c) => $body,
        }
    };
}

macro_rules! from_controller {
    ($($variant:ident $n:literal),*) => {$(
        impl From<Controller<$n>> for AnyController {
            fn from(c: Controller<$n>) -> Self {
                AnyController::$variant(Box::new(c))
            }
        }
    )*};
}
from_controller!(D1 1, D2 2, D3 3, D4 4, D5 5, D6 6, D7 7);

/// Settings from a dict shaped like a scenario's `[controller]` table; missing keys take the
/// defaults, unknown keys are errors (the `Settings` type that scenario files are read into).
pub fn settings_from(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Settings> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(Settings::default());
    };
    if !obj.is_instance_of::<PyDict>() {
        return Err(value_error(format!(
            "settings: expected a dict shaped like a scenario's [controller] table, got {}",
            obj.get_type().name()?
        )));
    }
    let json = to_json(obj, "settings")?;
    serde_json::from_value(json).map_err(|e| value_error(format!("settings: {e}")))
}

/// Obstacle `index` from a dict shaped like an `[[obstacles]]` entry, absolute coordinates.
pub fn obstacle_from(obj: &Bound<'_, PyAny>, index: usize) -> PyResult<Obstacle> {
    let name = format!("obstacles[{index}]");
    let Ok(d) = obj.cast::<PyDict>() else {
        return Err(value_error(format!(
            "{name}: expected a dict such as {{\"shape\": \"sphere\", \"center\": [x, y, z], \
             \"radius\": r}}, got {}",
            obj.get_type().name()?
        )));
    };
    for key in d.keys() {
        let key = key.str()?.to_string();
        if key.ends_with("_from_start") {
            return Err(value_error(format!(
                "{name}.{key}: give absolute coordinates (`{}`) here: there is no start pose",
                key.trim_end_matches("_from_start")
            )));
        }
        if key == "velocity" {
            return Err(value_error(format!(
                "{name}.velocity: a moving obstacle is given to the controller every period with \
                 Controller.set_obstacle(index, obstacle, velocity)"
            )));
        }
    }
    let json = to_json(obj, &name)?;
    let o: Obstacle =
        serde_json::from_value(json).map_err(|e| value_error(format!("{name}: {e}")))?;
    o.validate(index).map_err(value_error)?;
    Ok(o)
}

/// The obstacles of a list (or any iterable) of dicts.
fn obstacles_from(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<Obstacle>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(Vec::new());
    };
    if obj.is_instance_of::<PyDict>() || obj.is_instance_of::<PyString>() {
        return Err(value_error(
            "obstacles: expected a list of dicts (one per obstacle)",
        ));
    }
    obj.try_iter()
        .map_err(|_| value_error("obstacles: expected a list of dicts (one per obstacle)"))?
        .enumerate()
        .map(|(i, o)| obstacle_from(&o?, i))
        .collect()
}

/// `(p, R)` and `(v, ω)` as a reference.
fn reference_from(
    reference: &Bound<'_, PyAny>,
    velocity: Option<&Bound<'_, PyAny>>,
) -> PyResult<Reference> {
    let (p, r) = pair(
        reference,
        "reference",
        "(p, R) of a position (3,) and a rotation matrix (3, 3)",
    )?;
    let p = vector::<3>(&p, "reference[0] (p)")?;
    let r = matrix3(&r, "reference[1] (R)")?;
    let off = (r.transpose() * r - nalgebra::Matrix3::identity())
        .abs()
        .max();
    let det = r.determinant();
    if off > ROTATION_TOLERANCE || det <= 0.0 {
        return Err(value_error(format!(
            "reference[1] (R): not a rotation matrix (max |RᵀR − I| = {off:.3e}, det R = {det})"
        )));
    }
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let mut twist = Vec6::zeros();
    if let Some(vel) = velocity.filter(|v| !v.is_none()) {
        let (v, w) = pair(
            vel,
            "reference_velocity",
            "(v, w) of a linear (3,) and an angular (3,) velocity",
        )?;
        let v: Vector3<f64> = vector::<3>(&v, "reference_velocity[0] (v)")?;
        let w: Vector3<f64> = vector::<3>(&w, "reference_velocity[1] (w)")?;
        twist = Vec6::new(v.x, v.y, v.z, w.x, w.y, w.z);
    }
    Ok(Reference {
        position: p,
        // Renormalised: `from_rotation_matrix` of an R within the tolerance is a unit quaternion
        // only to that tolerance.
        orientation: UnitQuaternion::new_normalize(*q.quaternion()),
        twist,
    })
}

/// One step of a controller of `N` joints with the joint state `[q, dq, tau_ext]`; the output
/// dict.
fn step<'py, const N: usize>(
    py: Python<'py>,
    c: &mut Controller<N>,
    t: f64,
    [q, dq, tau_ext]: [&Bound<'py, PyAny>; 3],
    reference: Reference,
) -> PyResult<Bound<'py, PyDict>> {
    let input = StepInput {
        time: finite(t, "t")?,
        q: vector::<N>(q, "q")?,
        qd: vector::<N>(dq, "dq")?,
        external: ExternalEstimate::JointTorque(vector::<N>(tau_ext, "tau_ext")?),
        reference,
    };
    let cmd = c.step(&input);
    let rec = &cmd.record;
    let out = PyDict::new(py);
    out.set_item(intern!(py, "tau"), vector_out(py, cmd.tau.as_slice()))?;
    out.set_item(
        intern!(py, "tau_without_gravity"),
        vector_out(py, cmd.tau_without_gravity.as_slice()),
    )?;
    out.set_item(
        intern!(py, "status"),
        PyString::intern(py, rec.status.as_str()),
    )?;
    let flags = PyList::empty(py);
    for f in StepFlag::ALL {
        if rec.flags.contains(f) {
            flags.append(PyString::intern(py, f.as_str()))?;
        }
    }
    out.set_item(intern!(py, "flags"), flags)?;
    out.set_item(intern!(py, "h"), vector_out(py, &rec.h[..rec.obstacles]))?;
    out.set_item(intern!(py, "u"), vector_out(py, rec.u.as_slice()))?;
    out.set_item(intern!(py, "k"), matrix_out(py, &rec.k_prime)?)?;
    out.set_item(intern!(py, "d"), matrix_out(py, &rec.d_prime)?)?;
    out.set_item(intern!(py, "tank_energy"), rec.tank_energy)?;
    Ok(out)
}

/// The safety-filtered Cartesian compliance controller of a model.
#[pyclass(name = "Controller", module = "safeteach")]
pub struct PyController {
    inner: AnyController,
}

#[pymethods]
impl PyController {
    /// Builds the controller of `model` with `settings` (a dict shaped like a scenario's
    /// `[controller]` table; missing keys take the defaults) and `obstacles` (dicts shaped like
    /// `[[obstacles]]` entries, absolute coordinates).
    #[new]
    #[pyo3(signature = (model, settings = None, obstacles = None))]
    fn new(
        model: PyRef<'_, PyModel>,
        settings: Option<&Bound<'_, PyAny>>,
        obstacles: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let settings = settings_from(settings)?;
        let obstacles = obstacles_from(obstacles)?;
        let inner =
            with_arm!(&model.inner, a => Controller::new(a.model.clone(), settings, &obstacles)
            .map(AnyController::from))
            .map_err(value_error)?;
        Ok(Self { inner })
    }

    /// One control period: joint positions `q` (rad), velocities `dq` (rad/s), the estimated
    /// external joint torque `tau_ext` (Nm), the reference pose `(p, R)` and optionally its
    /// velocity `(v, w)`. Returns a dict: `tau` (with gravity), `tau_without_gravity`, `status`,
    /// `flags`, `h` (per obstacle), `u`, `k` (K′), `d` (D′), `tank_energy`.
    #[pyo3(signature = (t, q, dq, tau_ext, reference, reference_velocity = None))]
    #[allow(clippy::too_many_arguments)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        q: &Bound<'py, PyAny>,
        dq: &Bound<'py, PyAny>,
        tau_ext: &Bound<'py, PyAny>,
        reference: &Bound<'py, PyAny>,
        reference_velocity: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let reference = reference_from(reference, reference_velocity)?;
        with_controller!(&mut self.inner, c => step(py, c, t, [q, dq, tau_ext], reference))
    }

    /// For the overhead benchmark (examples/python/bench_step.py): `repeat` steps of the input
    /// `(t + k dt, q, dq, tau_ext, reference)` in a Rust loop, timed there; the mean wall time
    /// of one step (ns). Not API.
    #[pyo3(signature = (t, q, dq, tau_ext, reference, repeat))]
    #[allow(clippy::too_many_arguments)]
    fn _rust_step_ns(
        &mut self,
        t: f64,
        q: &Bound<'_, PyAny>,
        dq: &Bound<'_, PyAny>,
        tau_ext: &Bound<'_, PyAny>,
        reference: &Bound<'_, PyAny>,
        repeat: usize,
    ) -> PyResult<f64> {
        let reference = reference_from(reference, None)?;
        with_controller!(&mut self.inner, c => {
            let dt = c.settings().dt;
            let mut input = StepInput {
                time: finite(t, "t")?,
                q: vector(q, "q")?,
                qd: vector(dq, "dq")?,
                external: ExternalEstimate::JointTorque(vector(tau_ext, "tau_ext")?),
                reference,
            };
            let start = std::time::Instant::now();
            for k in 0..repeat {
                input.time = t + k as f64 * dt;
                std::hint::black_box(c.step(std::hint::black_box(&input)));
            }
            Ok(start.elapsed().as_nanos() as f64 / repeat.max(1) as f64)
        })
    }

    /// Moves obstacle `index` to `obstacle` (a dict, absolute coordinates) with `velocity`
    /// (m/s, base frame), which the barrier takes into account; call it before `step` in every
    /// period in which the obstacle moved.
    #[pyo3(signature = (index, obstacle, velocity = None))]
    fn set_obstacle(
        &mut self,
        index: usize,
        obstacle: &Bound<'_, PyAny>,
        velocity: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let o = obstacle_from(obstacle, index)?;
        let v = match velocity.filter(|v| !v.is_none()) {
            Some(v) => vector::<3>(v, "velocity")?,
            None => Vector3::zeros(),
        };
        with_controller!(&mut self.inner, c => c.set_obstacle(index, o, v.into()))
            .map_err(value_error)
    }

    /// Number of degrees of freedom.
    #[getter]
    fn dof(&self) -> usize {
        with_controller!(&self.inner, c => c.model().joint_names().len())
    }

    /// Energy in the tank (J).
    #[getter]
    fn tank_energy(&self) -> f64 {
        with_controller!(&self.inner, c => c.tank_energy())
    }

    /// `k_C` of (54) in use.
    #[getter]
    fn k_c(&self) -> f64 {
        with_controller!(&self.inner, c => c.k_c())
    }

    /// Every setting, defaults filled in, as a dict shaped like the `[controller]` table.
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        with_controller!(&self.inner, c => serialize(py, c.settings()))
    }

    /// The obstacles, as dicts.
    #[getter]
    fn obstacles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        with_controller!(&self.inner, c => serialize(py, &c.obstacles()))
    }

    fn __repr__(&self) -> String {
        format!(
            "Controller(dof={}, obstacles={})",
            self.dof(),
            with_controller!(&self.inner, c => c.obstacles().len())
        )
    }
}
