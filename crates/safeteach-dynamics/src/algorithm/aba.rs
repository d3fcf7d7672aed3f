//! Articulated-body algorithm: forward dynamics `q̈ = M⁻¹ (τ − C q̇ − G)` in O(N)
//! (Featherstone 2008, §7.3), all quantities in the base frame so that no coordinate transform
//! is needed between bodies.

use crate::spatial::{force_cross, join};
use crate::{Data, JointVec, Mat6, Model, Vec6};
use nalgebra::Vector3;

/// Forward dynamics of eq. (11) without external torque: `q̈` such that
/// `M(q) q̈ + C(q, q̇) q̇ + G(q) = τ`.
///
/// Pass 1 (`forward_kinematics_velocity`): `Vᵢ`, `cᵢ = Vᵢ × Sᵢ q̇ᵢ`; `IAᵢ = Iᵢ`,
/// `pAᵢ = Vᵢ ×* Iᵢ Vᵢ`.
/// Pass 2, tool to base: `Uᵢ = IAᵢ Sᵢ`, `Dᵢ = Sᵢᵀ Uᵢ`, `uᵢ = τᵢ − Sᵢᵀ pAᵢ`;
/// the parent receives `IAᵢ − Uᵢ Uᵢᵀ / Dᵢ` and `pAᵢ + Ia cᵢ + Uᵢ uᵢ / Dᵢ`.
/// Pass 3, base to tool, from `A₀ = [−g; 0]`: `A' = Aᵢ₋₁ + cᵢ`, `q̈ᵢ = (uᵢ − Uᵢᵀ A') / Dᵢ`,
/// `Aᵢ = A' + Sᵢ q̈ᵢ`.
///
/// Fills `qdd` and returns it. Returns `None` (and leaves `qdd` zero) if an articulated inertia
/// `Dᵢ` is not positive, which cannot happen for a model whose mass matrix is positive definite.
pub fn forward_dynamics<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &JointVec<N>,
    qd: &JointVec<N>,
    tau: &JointVec<N>,
) -> Option<JointVec<N>> {
    crate::forward_kinematics_velocity(model, data, q, qd);
    forward_dynamics_from_kinematics(model, data, tau)
}

/// [`forward_dynamics`] at the state of the last `forward_kinematics_velocity` on `data`
/// (passes 2 and 3 only): for a caller that has just computed the kinematics at the state it
/// wants the acceleration of, such as a simulator that read the tool pose there.
pub fn forward_dynamics_from_kinematics<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    tau: &JointVec<N>,
) -> Option<JointVec<N>> {
    // Pass 2 carries the articulated inertia and bias of the subtree below the current body in
    // locals (the arm is a chain: body i's only child is i + 1) instead of accumulating every
    // parent's in an array (the same operations in the same order).
    let mut carried: Option<(Mat6, Vec6)> = None;
    for i in (0..N).rev() {
        let inertia = &data.body_inertia[i];
        let v = &data.velocity[i];
        let mut ia = inertia.matrix();
        let mut pa = force_cross(v, &inertia.apply(v));
        if let Some((ic, pc)) = &carried {
            ia += ic;
            pa += pc;
        }
        let s = &data.motion_subspace[i];
        let u_vec = ia * s;
        let d = s.dot(&u_vec) + model.armature[i];
        if d.is_nan() || d <= 0.0 {
            data.qdd = JointVec::zeros();
            return None;
        }
        let u = tau[i] - s.dot(&pa);
        data.art_u[i] = u_vec;
        data.art_d[i] = (d, u);
        if i > 0 {
            let ia_red = ia - u_vec * (u_vec.transpose() / d);
            let pa_red = pa + ia_red * data.bias[i] + u_vec * (u / d);
            carried = Some((ia_red, pa_red));
        }
    }
    let mut a: Vec6 = join(&(-model.gravity), &Vector3::zeros());
    let mut qdd = JointVec::zeros();
    for i in 0..N {
        let ap = a + data.bias[i];
        let (d, u) = data.art_d[i];
        qdd[i] = (u - data.art_u[i].dot(&ap)) / d;
        a = ap + data.motion_subspace[i] * qdd[i];
        data.acc[i] = a;
    }
    data.qdd = qdd;
    Some(qdd)
}
