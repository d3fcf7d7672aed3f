//! Recursive Newton–Euler algorithm and its special cases `C(q, q̇) q̇` and `G(q)`
//! (Featherstone 2008, §5.3), in the base frame.

use crate::spatial::{force_cross, join};
use crate::{Data, JointVec, Model, Vec6};
use nalgebra::Vector3;

/// Backward pass of RNEA from the accelerations in `data.acc`: body forces
/// `fᵢ = Iᵢ Aᵢ + Vᵢ ×* Iᵢ Vᵢ` (velocity terms only when `with_velocity`), summed towards the base,
/// `τᵢ = Sᵢᵀ Fᵢ`.
fn backward<const N: usize>(data: &mut Data<N>, with_velocity: bool, out: &mut JointVec<N>) {
    let mut f = Vec6::zeros();
    for i in (0..N).rev() {
        let inertia = &data.body_inertia[i];
        let mut fi = inertia.apply(&data.acc[i]);
        if with_velocity {
            let v = &data.velocity[i];
            fi += force_cross(v, &inertia.apply(v));
        }
        f += fi;
        data.force[i] = f;
        out[i] = data.motion_subspace[i].dot(&f);
    }
}

fn base_acceleration<const N: usize>(model: &Model<N>) -> Vec6 {
    // A fictitious upward acceleration of the base stands for gravity.
    join(&(-model.gravity), &Vector3::zeros())
}

/// Inverse dynamics `τ = M(q) q̈ + C(q, q̇) q̇ + G(q)`, eq. (11) without external torque.
/// Runs `forward_kinematics_velocity`; fills `tau` and returns it.
pub fn inverse_dynamics<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &JointVec<N>,
    qd: &JointVec<N>,
    qdd: &JointVec<N>,
) -> JointVec<N> {
    crate::forward_kinematics_velocity(model, data, q, qd);
    let mut a = base_acceleration(model);
    for i in 0..N {
        a += data.motion_subspace[i] * qdd[i] + data.bias[i];
        data.acc[i] = a;
    }
    let mut tau = JointVec::zeros();
    backward(data, true, &mut tau);
    tau += model.armature.component_mul(qdd);
    data.tau = tau;
    tau
}

/// `C(q, q̇) q̇`: RNEA with `q̈ = 0` and no gravity. Requires `forward_kinematics_velocity`;
/// fills `coriolis_qd`.
pub fn coriolis_qd<const N: usize>(_model: &Model<N>, data: &mut Data<N>) {
    let mut a = Vec6::zeros();
    for i in 0..N {
        a += data.bias[i];
        data.acc[i] = a;
    }
    let mut c = JointVec::zeros();
    backward(data, true, &mut c);
    data.coriolis_qd = c;
}

/// `G(q) = Sᵢᵀ Iᶜᵢ [−g; 0]`: the composite inertia of the sub-chain from body `i` held against
/// gravity. Requires `forward_kinematics`; fills `gravity`.
pub fn gravity<const N: usize>(model: &Model<N>, data: &mut Data<N>) {
    let a0 = -model.gravity;
    let (mut m, mut h) = (0.0, Vector3::zeros());
    for i in (0..N).rev() {
        m += data.body_inertia[i].mass;
        h += data.body_inertia[i].h;
        let f = join(&(a0 * m), &h.cross(&a0));
        data.gravity[i] = data.motion_subspace[i].dot(&f);
    }
}

/// `C(q, q̇) q̇ + G(q)`. Requires `forward_kinematics_velocity`; fills `coriolis_qd`, `gravity`,
/// `nle`.
pub fn nonlinear_effects<const N: usize>(model: &Model<N>, data: &mut Data<N>) {
    coriolis_qd(model, data);
    gravity(model, data);
    data.nle = data.coriolis_qd + data.gravity;
}
