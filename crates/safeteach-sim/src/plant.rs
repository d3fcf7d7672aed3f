//! The simulated robot: the joint-space equation (11) of its own [`Model`] (which may differ
//! from the controller's), with viscous joint friction, integrated by classical fourth-order
//! Runge–Kutta with `substeps` steps per control period and the torque held constant over the
//! period (zero-order hold, as a real 1 kHz torque interface does).

use nalgebra::Vector3;
use safeteach_dynamics::{
    forward_dynamics_from_kinematics, forward_kinematics_velocity, tool_jacobian, Data, Jacobian,
    JointVec, Model,
};

/// The plant's state and model.
#[derive(Clone, Debug)]
pub struct Plant<const N: usize> {
    model: Model<N>,
    data: Data<N>,
    /// Joint positions (rad).
    pub q: JointVec<N>,
    /// Joint velocities (rad/s).
    pub qd: JointVec<N>,
    /// Viscous joint friction (Nm s/rad), per joint.
    pub friction: JointVec<N>,
    /// Sub-steps per control period.
    pub substeps: usize,
    /// Whether `data` holds `forward_kinematics_velocity` at the state it records (`data.q`,
    /// `data.qd`), as [`Self::tool_kinematics`] leaves it: the first Runge–Kutta stage of the
    /// next [`Self::step`] then reuses it when the state is still the same.
    kinematics_current: bool,
}

/// The plant's acceleration could not be computed (its mass matrix lost definiteness or the
/// state became non-finite).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("plant forward dynamics failed (non-finite state or singular mass matrix)")]
pub struct PlantError;

impl<const N: usize> Plant<N> {
    /// A plant at rest at `q0`.
    pub fn new(model: Model<N>, q0: JointVec<N>, substeps: usize) -> Self {
        Self {
            data: Data::new(&model),
            model,
            q: q0,
            qd: JointVec::zeros(),
            friction: JointVec::zeros(),
            substeps: substeps.max(1),
            kinematics_current: false,
        }
    }

    /// The plant's model.
    pub fn model(&self) -> &Model<N> {
        &self.model
    }

    /// Tool position (m), linear velocity (m/s) and Jacobian at the current state.
    pub fn tool_kinematics(&mut self) -> (Vector3<f64>, Vector3<f64>, Jacobian<N>) {
        forward_kinematics_velocity(&self.model, &mut self.data, &self.q, &self.qd);
        tool_jacobian(&self.model, &mut self.data);
        self.kinematics_current = true;
        let d = &self.data;
        (
            d.o_t_ee.translation.vector,
            Vector3::new(d.tool_velocity[0], d.tool_velocity[1], d.tool_velocity[2]),
            d.jacobian,
        )
    }

    fn accel(
        &mut self,
        q: &JointVec<N>,
        qd: &JointVec<N>,
        tau: &JointVec<N>,
    ) -> Result<JointVec<N>, PlantError> {
        let t = tau - self.friction.component_mul(qd);
        // The kinematics of `tool_kinematics` at this very state (the same numbers as computing
        // them again: `forward_dynamics` is these two calls).
        let reuse = self.kinematics_current && self.data.q == *q && self.data.qd == *qd;
        self.kinematics_current = false;
        if !reuse {
            forward_kinematics_velocity(&self.model, &mut self.data, q, qd);
        }
        let a =
            forward_dynamics_from_kinematics(&self.model, &mut self.data, &t).ok_or(PlantError)?;
        if a.iter().all(|x| x.is_finite()) {
            Ok(a)
        } else {
            Err(PlantError)
        }
    }

    /// Advances by `dt` under the joint torque `tau` (actuators + external), held constant.
    pub fn step(&mut self, tau: &JointVec<N>, dt: f64) -> Result<(), PlantError> {
        let h = dt / self.substeps as f64;
        for _ in 0..self.substeps {
            let (q, v) = (self.q, self.qd);
            let a1 = self.accel(&q, &v, tau)?;
            let (q2, v2) = (q + v * (0.5 * h), v + a1 * (0.5 * h));
            let a2 = self.accel(&q2, &v2, tau)?;
            let (q3, v3) = (q + v2 * (0.5 * h), v + a2 * (0.5 * h));
            let a3 = self.accel(&q3, &v3, tau)?;
            let (q4, v4) = (q + v3 * h, v + a3 * h);
            let a4 = self.accel(&q4, &v4, tau)?;
            self.q = q + (v + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
            self.qd = v + (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
        }
        Ok(())
    }

    /// Total mechanical energy `½ q̇ᵀ M q̇ + U(q)` (J), for the integrator's energy test.
    pub fn energy(&mut self) -> f64 {
        use safeteach_dynamics::{forward_kinematics, mass_matrix};
        forward_kinematics(&self.model, &mut self.data, &self.q);
        self.kinematics_current = false;
        mass_matrix(&self.model, &mut self.data);
        let kinetic = 0.5 * self.qd.dot(&(self.data.mass * self.qd));
        let g = self.model.gravity();
        let potential: f64 = self.data.body_inertia.iter().map(|b| -b.h.dot(&g)).sum();
        kinetic + potential
    }
}
