//! The algorithms, one file each, and the two bundles the controller and the tools use.

pub mod aba;
pub mod cholesky;
pub mod coriolis;
pub mod crba;
pub mod gauss_jordan;
pub mod jacobian;
pub mod kinematics;
pub mod operational_space;
pub mod point;
pub mod rnea;

use crate::{Data, JointVec, Model};
use operational_space::OperationalSpaceStatus;

/// Uniform numbers in [−1, 1) from a 64-bit LCG (Knuth's MMIX constants): the unit tests'
/// reproducible random matrices, without a dependency.
#[cfg(test)]
pub(crate) fn test_uniform(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

/// Everything one step of the safety filter needs in its exact form, and nothing more:
/// pose, `J`, `ξ̇`, `J̇ q̇`, `M` and its Cholesky factor, `C q̇`, `G`, then `M_ξ⁻¹`, `M_ξ`,
/// `M_ξ⁻¹ C_ξ ξ̇`, `G_ξ` and `J⁻¹` (or `J̄`). No matrix `C` or `J̇`.
pub fn compute_control_terms<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &JointVec<N>,
    qd: &JointVec<N>,
) -> OperationalSpaceStatus {
    terms(model, data, q, qd, false)
}

/// Every quantity of this crate at `(q, q̇)` (as Pinocchio's `computeAllTerms` plus the
/// operational space): [`compute_control_terms`] plus the matrices `J̇` and `C` and `C_ξ`.
pub fn compute_all_terms<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &JointVec<N>,
    qd: &JointVec<N>,
) -> OperationalSpaceStatus {
    terms(model, data, q, qd, true)
}

/// The two bundles: `full` adds the matrices `J̇`, `C` and `C_ξ`.
fn terms<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &JointVec<N>,
    qd: &JointVec<N>,
    full: bool,
) -> OperationalSpaceStatus {
    kinematics::forward_kinematics_velocity(model, data, q, qd);
    jacobian::tool_jacobian(model, data);
    if full {
        jacobian::jacobian_time_variation(model, data);
    } else {
        jacobian::tool_jacobian_dot_qd(model, data);
    }
    crba::mass_matrix(model, data);
    cholesky::cholesky_factor(data);
    rnea::nonlinear_effects(model, data);
    if full {
        coriolis::coriolis_matrix(model, data);
    }
    operational_space::operational_space(model, data, full)
}
