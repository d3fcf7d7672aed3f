//! Operational-space dynamics, eqs. (12)–(19) of the paper: the rigid-body equation written in
//! the tool pose `ξ`, `M_ξ ξ̈ + C_ξ ξ̇ + G_ξ = F + F_ext` with `ξ̇ = J q̇`, `ξ̈ = J q̈ + J̇ q̇` and
//! `τ = Jᵀ F`.
//!
//! For a square Jacobian (N = 6): `M_ξ = J⁻ᵀ M J⁻¹` (13), `C_ξ = J⁻ᵀ (C − M J⁻¹ J̇) J⁻¹` (14),
//! `G_ξ = J⁻ᵀ G` (15), `M_ξ⁻¹ = J M⁻¹ Jᵀ` (19). For N ≠ 6 (the 7-DoF arm) `M_ξ` is Khatib's
//! `Λ = (J M⁻¹ Jᵀ)⁻¹`, `J⁻¹` becomes the dynamically consistent generalized inverse
//! `J̄ = M⁻¹ Jᵀ Λ` and joint torques `Nᵀ τ₀` with `Nᵀ = I − Jᵀ J̄ᵀ` do not act on the tool.
//!
//! The controller needs `M_ξ⁻¹ C_ξ ξ̇`, which simplifies to `J M⁻¹ C q̇ − J̇ q̇` (no matrix `C`,
//! no `J⁻¹`): that is what the exact safety constraint uses.

use super::cholesky::{
    back_substitute, cholesky_in_place, forward_substitute, gram, lower_gram, lower_inverse,
    lower_mul, lower_tr_mul,
};
use super::gauss_jordan::gauss_jordan_inverse;
use crate::{Data, Mat6, Model, Vec6};
use nalgebra::{SMatrix, SVector};

/// Above this 1-norm condition number the Jacobian is reported ill-conditioned: a force error is
/// then amplified more than 10⁴ times into joint torques.
pub const ILL_CONDITIONED: f64 = 1e4;
/// Above this condition number (or when a factorization fails) the Jacobian is treated as
/// singular: the outputs that need `J⁻¹` are set to zero, never to non-finite numbers
/// (`M_ξ⁻¹ = J M⁻¹ Jᵀ` and `M_ξ⁻¹ C_ξ ξ̇` stay valid); [`damped_inverse`] then gives a
/// regularised `J⁻¹` and `M_ξ`.
pub const SINGULAR: f64 = 1e10;

/// Outcome of [`operational_space`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OperationalSpaceStatus {
    /// Not computed yet.
    NotComputed,
    /// All outputs valid.
    Regular,
    /// Outputs valid but the Jacobian is ill-conditioned (condition number given).
    IllConditioned(f64),
    /// The Jacobian is singular: outputs are zero.
    Singular,
    /// `M` has no Cholesky factor (call `cholesky_factor` first): outputs are zero.
    MassNotFactored,
}

impl OperationalSpaceStatus {
    /// Whether the outputs are valid (regular or ill-conditioned).
    pub fn is_valid(&self) -> bool {
        matches!(self, Self::Regular | Self::IllConditioned(_))
    }
}

fn norm1<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>) -> f64 {
    (0..C).map(|c| a.column(c).abs().sum()).fold(0.0, f64::max)
}

/// `M_ξ = J⁻ᵀ M J⁻¹` (13) as `Zᵀ Z` with `Z = Lᵀ J⁻¹` (`M = L Lᵀ`): symmetric and positive
/// semidefinite by construction, and with `L` triangular and only one triangle of `ZᵀZ`
/// formed, 252 multiply-adds instead of the 432 of two full 6 × 6 products (`l` is read as the
/// lower triangle of a 6 × 6 factor; for any other `N` this is not called).
fn congruence_by_factor<const N: usize>(l: &SMatrix<f64, N, N>, jinv: &Mat6) -> Mat6 {
    let mut z = [[0.0; 6]; 6];
    for (i, zi) in z.iter_mut().enumerate() {
        for k in i..6 {
            let lki = l[(k, i)];
            for (c, zic) in zi.iter_mut().enumerate() {
                *zic += lki * jinv[(k, c)];
            }
        }
    }
    let mut mxi = Mat6::zeros();
    for r in 0..6 {
        for c in r..6 {
            let mut acc = 0.0;
            for zk in &z {
                acc += zk[r] * zk[c];
            }
            mxi[(r, c)] = acc;
            mxi[(c, r)] = acc;
        }
    }
    mxi
}

/// Sets the outputs that need `J⁻¹` or `M_ξ` to zero; `M_ξ⁻¹` and `M_ξ⁻¹ C_ξ ξ̇` (which need
/// neither) are zeroed too when the mass matrix has no factor, and kept otherwise.
fn clear<const N: usize>(
    data: &mut Data<N>,
    status: OperationalSpaceStatus,
) -> OperationalSpaceStatus {
    data.jacobian_inverse.fill(0.0);
    data.mxi.fill(0.0);
    if status == OperationalSpaceStatus::MassNotFactored {
        data.mxi_inv.fill(0.0);
        data.minv_jt.fill(0.0);
        data.mxi_inv_cxi_xid.fill(0.0);
    }
    data.cxi.fill(0.0);
    data.gxi.fill(0.0);
    data.nullspace.fill(0.0);
    data.jacobian_condition = f64::INFINITY;
    data.os_status = status;
    status
}

/// Operational-space quantities. Requires `tool_jacobian`, `tool_jacobian_dot_qd` (or
/// `jacobian_time_variation`), `mass_matrix` + `cholesky_factor`, `coriolis_qd` and `gravity`;
/// with `full` also `jacobian_time_variation` and `coriolis_matrix`, and then fills `cxi`
/// (for N ≠ 6 Khatib's `Λ (J M⁻¹ C − J̇) J̄`).
/// Fills `mxi_inv`, `minv_jt`, `mxi`, `gxi`, `mxi_inv_cxi_xid`, `jacobian_inverse`,
/// `jacobian_condition`, `nullspace`, `os_status`, and returns the status.
pub fn operational_space<const N: usize>(
    _model: &Model<N>,
    data: &mut Data<N>,
    full: bool,
) -> OperationalSpaceStatus {
    if !data.mass_chol_ok {
        return clear(data, OperationalSpaceStatus::MassNotFactored);
    }
    let li = data.mass_chol_inv;
    // X = L⁻¹ Jᵀ, so M_ξ⁻¹ = J M⁻¹ Jᵀ = Xᵀ X (19), symmetric by construction.
    let x: SMatrix<f64, N, 6> = lower_mul(&li, &data.jacobian.transpose());
    data.mxi_inv = gram(&x);
    data.minv_jt = lower_tr_mul(&li, &x);
    // M_ξ⁻¹ C_ξ ξ̇ = J M⁻¹ C q̇ − J̇ q̇.
    let mc: SVector<f64, N> = lower_tr_mul(&li, &lower_mul(&li, &data.coriolis_qd));
    data.mxi_inv_cxi_xid = data.jacobian * mc - data.jdot_qd;

    let cond;
    if N == 6 {
        let j = Mat6::from_fn(|r, c| data.jacobian[(r, c)]);
        let Some(jinv) = gauss_jordan_inverse(&j) else {
            return clear(data, OperationalSpaceStatus::Singular);
        };
        cond = norm1(&j) * norm1(&jinv);
        if cond.is_nan() || cond > SINGULAR {
            return clear(data, OperationalSpaceStatus::Singular);
        }
        let jinv_t = jinv.transpose();
        data.mxi = congruence_by_factor(&data.mass_chol, &jinv);
        let g = Vec6::from_fn(|r, _| data.gravity[r]);
        data.gxi = jinv_t * g;
        data.jacobian_inverse = SMatrix::from_fn(|r, c| jinv[(r, c)]);
        if full {
            let m = Mat6::from_fn(|r, c| data.mass[(r, c)]);
            let cm = Mat6::from_fn(|r, c| data.coriolis[(r, c)]);
            let jd = Mat6::from_fn(|r, c| data.jdot[(r, c)]);
            data.cxi = jinv_t * (cm - m * jinv * jd) * jinv;
        } else {
            data.cxi.fill(0.0);
        }
        data.nullspace.fill(0.0);
    } else {
        // Λ = (J M⁻¹ Jᵀ)⁻¹ by Cholesky of the 6×6 M_ξ⁻¹.
        let mut lc = Mat6::zeros();
        if !cholesky_in_place(&data.mxi_inv, &mut lc) {
            return clear(data, OperationalSpaceStatus::Singular);
        }
        let mut lci = Mat6::zeros();
        lower_inverse(&lc, &mut lci);
        let lam = lower_gram(&lci);
        let cond_lambda = norm1(&data.mxi_inv) * norm1(&lam);
        if cond_lambda.is_nan() || cond_lambda > SINGULAR {
            return clear(data, OperationalSpaceStatus::Singular);
        }
        // The Jacobian's own condition, comparable with the square case's: √κ₁(J Jᵀ) (κ₂(J)
        // = √κ₂(J Jᵀ), and the 1-norm estimate is within a factor 6 of the 2-norm one).
        // κ(M_ξ⁻¹) above carries the mass matrix's spread too (~10³ more on a Panda).
        let jjt = gram(&data.jacobian.transpose());
        let mut ljj = Mat6::zeros();
        cond = if cholesky_in_place(&jjt, &mut ljj) {
            let mut lji = Mat6::zeros();
            lower_inverse(&ljj, &mut lji);
            let inv = lower_gram(&lji);
            (norm1(&jjt) * norm1(&inv)).sqrt()
        } else {
            f64::INFINITY
        };
        if cond.is_nan() || cond > SINGULAR {
            return clear(data, OperationalSpaceStatus::Singular);
        }
        // (Λ = L_c⁻ᵀ L_c⁻¹ is symmetric to the bit: `lower_gram` forms one triangle.)
        data.mxi = lam;
        // J̄ = M⁻¹ Jᵀ Λ = L⁻ᵀ X Λ.
        let jbar = data.minv_jt * data.mxi;
        data.gxi = jbar.tr_mul(&data.gravity);
        data.nullspace = SMatrix::identity() - data.jacobian.tr_mul(&jbar.transpose());
        data.jacobian_inverse = jbar;
        if full {
            // Khatib's μ: C_ξ = Λ (J M⁻¹ C − J̇) J̄, the task-space Coriolis matrix of a
            // redundant arm for the joint velocity J̄ ξ̇ (no null-space motion).
            // J M⁻¹ C = (M⁻¹Jᵀ)ᵀ C: one 6 × N × N product with the M⁻¹Jᵀ at hand instead of
            // forming M⁻¹ C (two N × N × N products) and multiplying it by J.
            data.cxi = data.mxi * (data.minv_jt.tr_mul(&data.coriolis) - data.jdot) * jbar;
        } else {
            data.cxi.fill(0.0);
        }
    }
    data.jacobian_condition = cond;
    let status = if cond > ILL_CONDITIONED {
        OperationalSpaceStatus::IllConditioned(cond)
    } else {
        OperationalSpaceStatus::Regular
    };
    data.os_status = status;
    status
}

/// Replaces `J⁻¹` by the damped least-squares inverse `Jᵀ(JJᵀ + λ²I)⁻¹` with
/// `λ = ‖J‖_F / max_condition`, `M_ξ` by `(M_ξ⁻¹ + μI)⁻¹` with `μ = ‖M_ξ⁻¹‖_F / max_condition`,
/// and `G_ξ` by `J⁻ᵀG` with that inverse (Nakamura and Hanafusa, *Inverse kinematic solutions
/// with singularity robustness*, J. Dyn. Sys. Meas. Control 108 (1986)). Near a singularity these
/// bound the gains `‖J⁻¹‖ ≲ max_condition/‖J‖` that a force error is amplified by; far from one
/// they differ from the exact inverse by a relative `1/max_condition²`. `M_ξ⁻¹` and
/// `M_ξ⁻¹ C_ξ ξ̇` (filled by [`operational_space`], also for a singular Jacobian) are kept.
/// Returns `false` (outputs unchanged) if the mass matrix has no factor or the data are not
/// finite.
pub fn damped_inverse<const N: usize>(data: &mut Data<N>, max_condition: f64) -> bool {
    if !data.mass_chol_ok || max_condition.is_nan() || max_condition <= 1.0 {
        return false;
    }
    let j = data.jacobian;
    let lambda = j.norm() / max_condition;
    let mut jjt = j * j.transpose();
    let mut mi = data.mxi_inv;
    let mu = mi.norm() / max_condition;
    for i in 0..6 {
        jjt[(i, i)] += lambda * lambda;
        mi[(i, i)] += mu;
    }
    let (mut l1, mut l2) = (Mat6::zeros(), Mat6::zeros());
    if !cholesky_in_place(&jjt, &mut l1) || !cholesky_in_place(&mi, &mut l2) {
        return false;
    }
    // J⁻¹ = Jᵀ (JJᵀ + λ²I)⁻¹: solve (JJᵀ + λ²I) X = J, then J⁻¹ = Xᵀ.
    let mut x: SMatrix<f64, 6, N> = j;
    forward_substitute(&l1, &mut x);
    back_substitute(&l1, &mut x);
    let mut lam = Mat6::identity();
    forward_substitute(&l2, &mut lam);
    back_substitute(&l2, &mut lam);
    if !x.iter().chain(lam.iter()).all(|v| v.is_finite()) {
        return false;
    }
    data.jacobian_inverse = x.transpose();
    data.mxi = (lam + lam.transpose()) * 0.5;
    data.gxi = x * data.gravity;
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `M_ξ = ZᵀZ`, `Z = LᵀJ⁻¹`, equals the product `J⁻ᵀ M J⁻¹` of (13) to rounding, on random
    /// well-conditioned `J` and random positive definite `M = LLᵀ`, and is symmetric to the bit.
    #[test]
    fn the_congruence_by_the_factor_is_j_inv_t_m_j_inv() {
        let mut seed = 7u64;
        let mut rnd = || super::super::test_uniform(&mut seed);
        for _ in 0..100 {
            let mut l = Mat6::from_fn(|r, c| if r >= c { rnd() } else { 0.0 });
            for i in 0..6 {
                l[(i, i)] = 1.0 + l[(i, i)].abs();
            }
            let jinv = Mat6::identity() * 2.0 + Mat6::from_fn(|_, _| 0.3 * rnd());
            let m = l * l.transpose();
            let reference = jinv.transpose() * m * jinv;
            let ours = congruence_by_factor(&l, &jinv);
            // Both are two stages of sums of at most six products (ours L then Z, the reference
            // M J⁻¹ then J⁻ᵀ(·), and M = LLᵀ formed once more), each stage within 6ε of the
            // sum of its terms' magnitudes: entry-wise within 4 · 6ε |J⁻¹|ᵀ|L||L|ᵀ|J⁻¹| of the
            // exact value each, so apart by twice that at most.
            let abs = |a: &Mat6| a.map(f64::abs);
            let bound = abs(&jinv).transpose() * abs(&l) * abs(&l).transpose() * abs(&jinv);
            let tol = 2.0 * 4.0 * 6.0 * f64::EPSILON * bound.amax();
            assert!((ours - reference).amax() <= tol);
            assert_eq!(ours, ours.transpose());
        }
    }
}
