//! `safeteach.Model`: a robot model of 1 to 7 degrees of freedom (`Model<N>` with its `Data<N>`),
//! chosen at run time from the URDF and the locked joints, and its rigid-body terms at a state.

use crate::convert::{finite, matrix_out, value_error, vector, vector_out};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use safeteach_dynamics::{
    coriolis_qd, forward_dynamics, forward_kinematics, forward_kinematics_velocity, fr3, gravity,
    mass_matrix, panda, tool_jacobian, Chain, Data, DynamicsError, InertiaPolicy, LoadOptions,
    Model,
};
use std::path::PathBuf;

/// Most degrees of freedom a model may have.
pub const MAX_DOF: usize = 7;

/// A model and its workspace.
pub struct Arm<const N: usize> {
    /// The model.
    pub model: Model<N>,
    data: Data<N>,
}

impl<const N: usize> Arm<N> {
    fn new(model: Model<N>) -> Self {
        Self {
            data: Data::new(&model),
            model,
        }
    }
}

/// A model of any supported number of degrees of freedom.
pub enum AnyModel {
    /// 1 DoF.
    D1(Box<Arm<1>>),
    /// 2 DoF.
    D2(Box<Arm<2>>),
    /// 3 DoF.
    D3(Box<Arm<3>>),
    /// 4 DoF.
    D4(Box<Arm<4>>),
    /// 5 DoF.
    D5(Box<Arm<5>>),
    /// 6 DoF.
    D6(Box<Arm<6>>),
    /// 7 DoF.
    D7(Box<Arm<7>>),
}

/// Runs `$body` with `$arm` bound to the `Arm<N>` inside an `AnyModel`, for whichever `N` it is.
macro_rules! with_arm {
    ($value:expr, $arm:ident => $body:expr) => {
        match $value {
            $crate::model::AnyModel::D1($arm) => $body,
            $crate::model::AnyModel::D2($arm) => $body,
            $crate::model::AnyModel::D3($arm) => $body,
            $crate::model::AnyModel::D4($arm) => $body,
            $crate::model::AnyModel::D5($arm) => $body,
            $crate::model::AnyModel::D6($arm) => $body,
            $crate::model::AnyModel::D7($arm) => $body,
        }
    };
}
pub(crate) use with_arm;

impl AnyModel {
    /// The model of a chain, with as many degrees of freedom as the chain has moving joints.
    fn from_chain(chain: &Chain) -> Result<Self, String> {
        fn arm<const N: usize>(chain: &Chain) -> Result<Box<Arm<N>>, String> {
            Model::<N>::from_chain(chain)
                .map(|m| Box::new(Arm::new(m)))
                .map_err(|e| e.to_string())
        }
        Ok(match chain.dof() {
            1 => Self::D1(arm(chain)?),
            2 => Self::D2(arm(chain)?),
            3 => Self::D3(arm(chain)?),
            4 => Self::D4(arm(chain)?),
            5 => Self::D5(arm(chain)?),
            6 => Self::D6(arm(chain)?),
            7 => Self::D7(arm(chain)?),
            n => {
                return Err(format!(
                    "the chain from `{}` to `{}` has {n} degrees of freedom after locking; \
                     safeteach handles 1 to {MAX_DOF} (lock joints with lock={{name: value}})",
                    chain.base_link, chain.tool_frame
                ))
            }
        })
    }

    fn dof(&self) -> usize {
        with_arm!(self, a => a.model.joint_names().len())
    }
}

/// A robot model: a fixed-base serial arm with revolute joints, loaded from a URDF (fixed joints
/// merged, chosen joints locked) or built in. SI units; the Jacobian is `[linear; angular]` in
/// base axes at the tool-frame origin.
#[pyclass(name = "Model", module = "safeteach")]
pub struct PyModel {
    pub(crate) inner: AnyModel,
}

impl<const N: usize> Arm<N> {
    /// Kinematics at `q` (and velocities at `dq`), both checked and named in errors.
    fn at(&mut self, q: &Bound<'_, PyAny>, dq: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let q = vector::<N>(q, "q")?;
        match dq {
            None => forward_kinematics(&self.model, &mut self.data, &q),
            Some(dq) => {
                let dq = vector::<N>(dq, "dq")?;
                forward_kinematics_velocity(&self.model, &mut self.data, &q, &dq);
            }
        }
        Ok(())
    }

    /// `q̈ = M⁻¹ (τ − C q̇ − G)`.
    fn acceleration<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        dq: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, dq, tau) = (
            vector::<N>(q, "q")?,
            vector::<N>(dq, "dq")?,
            vector::<N>(tau, "tau")?,
        );
        let qdd =
            forward_dynamics(&self.model, &mut self.data, &q, &dq, &tau).ok_or_else(|| {
                value_error(format!(
                    "forward_dynamics: an articulated inertia is not positive at q = {:?}",
                    q.as_slice()
                ))
            })?;
        Ok(vector_out(py, qdd.as_slice()))
    }
}

/// The joint limits as a dict of arrays.
fn limits<'py, const N: usize>(py: Python<'py>, a: &Arm<N>) -> PyResult<Bound<'py, PyDict>> {
    let l = a.model.limits();
    let d = PyDict::new(py);
    d.set_item("lower", vector_out(py, l.lower.as_slice()))?;
    d.set_item("upper", vector_out(py, l.upper.as_slice()))?;
    d.set_item("velocity", vector_out(py, l.velocity.as_slice()))?;
    d.set_item("effort", vector_out(py, l.effort.as_slice()))?;
    Ok(d)
}

fn load_error(e: DynamicsError) -> PyErr {
    value_error(e)
}

#[pymethods]
impl PyModel {
    /// Loads a URDF file: the chain from `base` (default: the URDF's root link) to the link
    /// `tool`, fixed joints merged, the joints in `lock` held at their values (rad).
    #[staticmethod]
    #[pyo3(signature = (path, tool, lock = None, base = None, inertia = "physical"))]
    fn from_urdf(
        py: Python<'_>,
        path: PathBuf,
        tool: &str,
        lock: Option<&Bound<'_, PyDict>>,
        base: Option<String>,
        inertia: &str,
    ) -> PyResult<Self> {
        let inertia_policy = match inertia {
            "physical" => InertiaPolicy::Physical,
            "base-parameters" => InertiaPolicy::BaseParameters,
            other => {
                return Err(value_error(format!(
                    "inertia = {other:?}: expected \"physical\" or \"base-parameters\""
                )))
            }
        };
        let mut locks = Vec::new();
        if let Some(lock) = lock {
            for (k, v) in lock.iter() {
                let joint: String = k.extract().map_err(|_| {
                    value_error(format!("lock: joint names must be strings, got {}", k))
                })?;
                let value: f64 = v.extract().map_err(|_| {
                    value_error(format!("lock[{joint:?}] = {v}: expected a number (rad)"))
                })?;
                locks.push((joint.clone(), finite(value, &format!("lock[{joint:?}]"))?));
            }
        }
        let options = LoadOptions {
            base_link: base,
            inertia_policy,
            ..LoadOptions::tool(tool)
        };
        let inner = py.detach(|| -> Result<AnyModel, String> {
            let mut chain = Chain::from_urdf_file(&path, &options).map_err(|e| e.to_string())?;
            for (joint, value) in &locks {
                chain
                    .lock(joint, *value)
                    .map_err(|e| format!("lock: {e}"))?;
            }
            AnyModel::from_chain(&chain)
        });
        inner.map(|inner| Self { inner }).map_err(value_error)
    }

    /// A built-in robot: `"panda6"` (the paper's Panda, joint 7 locked at −π/2), `"panda7"`,
    /// `"fr3"` (the Franka Research 3 with the hand, tool frame `hand_tcp`).
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        let inner = match name {
            "panda6" => AnyModel::D6(Box::new(Arm::new(panda::panda6().map_err(load_error)?))),
            "panda7" => AnyModel::D7(Box::new(Arm::new(panda::panda7().map_err(load_error)?))),
            "fr3" => AnyModel::D7(Box::new(Arm::new(fr3::fr3().map_err(load_error)?))),
            other => {
                return Err(value_error(format!(
                    "Model.builtin({other:?}): unknown robot; built in: panda6, panda7, fr3"
                )))
            }
        };
        Ok(Self { inner })
    }

    /// Number of degrees of freedom.
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }

    /// Robot name from the URDF.
    #[getter]
    fn name(&self) -> String {
        with_arm!(&self.inner, a => a.model.name().to_owned())
    }

    /// Names of the degrees of freedom, base to tool.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        with_arm!(&self.inner, a => a.model.joint_names().to_vec())
    }

    /// Tool frame (link) name.
    #[getter]
    fn tool_frame(&self) -> String {
        with_arm!(&self.inner, a => a.model.tool_frame().to_owned())
    }

    /// Base link name.
    #[getter]
    fn base_link(&self) -> String {
        with_arm!(&self.inner, a => a.model.base_link().to_owned())
    }

    /// Joint limits: a dict of arrays `lower`, `upper` (rad), `velocity` (rad/s), `effort` (Nm).
    #[getter]
    fn limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        with_arm!(&self.inner, a => limits(py, a))
    }

    /// Joint-space inertia `M(q)`, `(N, N)`.
    fn mass_matrix<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        with_arm!(&mut self.inner, a => {
            a.at(q, None)?;
            mass_matrix(&a.model, &mut a.data);
            matrix_out(py, &a.data.mass)
        })
    }

    /// Gravity torque `G(q)`, `(N,)`.
    fn gravity<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        with_arm!(&mut self.inner, a => {
            a.at(q, None)?;
            gravity(&a.model, &mut a.data);
            Ok(vector_out(py, a.data.gravity.as_slice()))
        })
    }

    /// Coriolis and centrifugal torque `C(q, q̇) q̇`, `(N,)`.
    fn coriolis<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        dq: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        with_arm!(&mut self.inner, a => {
            a.at(q, Some(dq))?;
            coriolis_qd(&a.model, &mut a.data);
            Ok(vector_out(py, a.data.coriolis_qd.as_slice()))
        })
    }

    /// Tool Jacobian `(6, N)`: rows `[vx, vy, vz, wx, wy, wz]`, base axes at the tool origin.
    fn jacobian<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        with_arm!(&mut self.inner, a => {
            a.at(q, None)?;
            tool_jacobian(&a.model, &mut a.data);
            matrix_out(py, &a.data.jacobian)
        })
    }

    /// Tool pose in the base frame: `(p (3,), R (3, 3))`.
    fn pose<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        with_arm!(&mut self.inner, a => {
            a.at(q, None)?;
            let t = &a.data.o_t_ee;
            let p = vector_out(py, t.translation.vector.as_slice());
            let r = matrix_out(py, t.rotation.matrix())?;
            PyTuple::new(py, [p.into_any(), r.into_any()])
        })
    }

    /// Joint acceleration `q̈ = M⁻¹ (τ − C q̇ − G)`, `(N,)`.
    fn forward_dynamics<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        dq: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        with_arm!(&mut self.inner, a => a.acceleration(py, q, dq, tau))
    }

    fn __repr__(&self) -> String {
        with_arm!(&self.inner, a => format!(
            "Model({:?}, dof={}, tool={:?})",
            a.model.name(),
            a.model.joint_names().len(),
            a.model.tool_frame()
        ))
    }
}
