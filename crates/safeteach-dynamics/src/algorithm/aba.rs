//! Articulated-body algorithm: forward dynamics `q̈ = M⁻¹ (τ − C q̇ − G)` in O(N)
//! (Featherstone 2008, §7.3), all quantities in the base frame so that no coordinate transform
//! is needed between bodies.

use crate::spatial::{force_cross, join};
use crate::{Data, JointVec, Model, Vec6};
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
    for i in 0..N {
        let inertia = &data.body_inertia[i];
        let v = &data.velocity[i];
        data.art_inertia[i] = inertia.matrix();
        data.art_bias[i] = force_cross(v, &inertia.apply(v));
    }
    for i in (0..N).rev() {
        let s = data.motion_subspace[i];
        let ia = data.art_inertia[i];
        let u_vec = ia * s;
        let d = s.dot(&u_vec) + model.armature[i];
        if d.is_nan() || d <= 0.0 {
            data.qdd = JointVec::zeros();
            return None;
        }
        let u = tau[i] - s.dot(&data.art_bias[i]);
        data.art_u[i] = u_vec;
        data.art_d[i] = (d, u);
        if i > 0 {
            let ia_red = ia - u_vec * (u_vec.transpose() / d);
            let pa = data.art_bias[i] + ia_red * data.bias[i] + u_vec * (u / d);
            data.art_inertia[i - 1] += ia_red;
            data.art_bias[i - 1] += pa;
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
