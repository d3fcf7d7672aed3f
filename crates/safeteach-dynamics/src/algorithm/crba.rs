//! Composite-rigid-body algorithm: the joint-space inertia `M(q)` (Featherstone 2008, §6.2).

use crate::{Data, Model};

/// `M(q)` by the composite-rigid-body algorithm in the base frame:
/// `Iᶜᵢ = Σ_{k ≥ i} Iₖ`, `Mᵢⱼ = Sⱼᵀ Iᶜᵢ Sᵢ` for `j ≤ i`, `Mⱼᵢ = Mᵢⱼ`.
/// Adds the joints' armature to the diagonal ([`Model::armature`]). Requires
/// `forward_kinematics`; fills `composite` and `mass` (both triangles).
pub fn mass_matrix<const N: usize>(model: &Model<N>, data: &mut Data<N>) {
    let mut ic = crate::spatial::SpatialInertia::zero();
    for i in (0..N).rev() {
        ic.add(&data.body_inertia[i]);
        data.composite[i] = ic;
        let f = ic.apply(&data.motion_subspace[i]);
        for j in 0..=i {
            let m = data.motion_subspace[j].dot(&f);
            data.mass[(i, j)] = m;
            data.mass[(j, i)] = m;
        }
        data.mass[(i, i)] += model.armature[i];
    }
}
