//! The variation of stiffness and damping that the QP's correction implies, eqs. (48)–(51):
//! `Δu = ΔK Δξ − ΔD e` with `K' = K + ΔK` symmetric positive definite and `D' = D + ΔD`,
//! `ΔD ⪰ 0`, where `e = ξ̇ − ξ̇_d` is the velocity that the impedance (22) damps (the paper's
//! (51) writes `ξ̇`, for a fixed reference; `docs/math.md`, "Passivity by ports").
//!
//! (51) alone does not determine `ΔK`; we take (see `docs/math.md`):
//! - the minimum-Frobenius-norm symmetric `ΔK` with `ΔK x = y`:
//!   `ΔK = (y xᵀ + x yᵀ)/‖x‖² − (xᵀy) x xᵀ/‖x‖⁴`, if `K + ΔK ≻ 0`;
//! - otherwise, when `xᵀy > 0` (the correction stiffens), the positive-semidefinite secant
//!   `ΔK = y yᵀ / (xᵀy)`, which keeps `K' ≻ 0` for any size;
//! - the damping part, for a residual `r` to be produced by damping (`−ΔD e = r`), is the
//!   positive-semidefinite `ΔD = r rᵀ / (−eᵀ r)`, possible when `eᵀ r < 0` (the correction
//!   opposes the motion relative to the reference).
//!
//! When the correction has no moment part (the `exact` and `paper` forms), `ΔK` and `ΔD` act on
//! the translational block only, `x = Δρ`, so the rotational stiffness stays as set.

use nalgebra::{SMatrix, SVector};
use safeteach_dynamics::algorithm::cholesky::cholesky_in_place;
use safeteach_dynamics::Mat6;
use safeteach_dynamics::Vec6;

/// Whether a symmetric matrix is numerically positive definite (it has a Cholesky factor).
pub fn is_positive_definite(m: &Mat6) -> bool {
    let mut l = Mat6::zeros();
    cholesky_in_place(m, &mut l)
}

/// How a stiffness variation explains a force.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StiffnessKind {
    /// No force to explain.
    Zero,
    /// Minimum-norm symmetric solution.
    MinimumNorm,
    /// Positive-semidefinite secant solution.
    Secant,
}

fn embed<const D: usize>(m: &SMatrix<f64, D, D>) -> Mat6 {
    let mut out = Mat6::zeros();
    out.fixed_view_mut::<D, D>(0, 0).copy_from(m);
    out
}

fn part<const D: usize>(v: &Vec6) -> SVector<f64, D> {
    SVector::<f64, D>::from_fn(|i, _| v[i])
}

/// Whether `v` has no angular part (to round-off relative to its linear part).
pub fn is_force_only(v: &Vec6) -> bool {
    let lin = v.fixed_rows::<3>(0).norm();
    let ang = v.fixed_rows::<3>(3).norm();
    ang <= 1e-12 * lin || ang == 0.0
}

fn min_norm<const D: usize>(x: &SVector<f64, D>, y: &SVector<f64, D>) -> SMatrix<f64, D, D> {
    let xx = x.norm_squared();
    (y * x.transpose() + x * y.transpose()) / xx - x * x.transpose() * (x.dot(y) / (xx * xx))
}

/// A symmetric `ΔK` with `ΔK x = y` and `K + ΔK ≻ 0`, where `x = Δξ` and `y` the force to
/// explain (translational block only when `force_only`), or `None` if none of the documented
/// choices applies (`x ≈ 0`, or a softening beyond what `K` allows).
pub fn stiffness_variation(
    y: &Vec6,
    x: &Vec6,
    k: &Mat6,
    force_only: bool,
) -> Option<(Mat6, StiffnessKind)> {
    if y.iter().all(|v| *v == 0.0) {
        return Some((Mat6::zeros(), StiffnessKind::Zero));
    }
    let (dk_min, xy, ok_x) = if force_only {
        let (x3, y3) = (part::<3>(x), part::<3>(y));
        let ok = x3.norm() > 1e-9;
        (
            if ok {
                embed(&min_norm(&x3, &y3))
            } else {
                Mat6::zeros()
            },
            x3.dot(&y3),
            ok,
        )
    } else {
        let ok = x.norm() > 1e-9;
        (
            if ok { min_norm(x, y) } else { Mat6::zeros() },
            x.dot(y),
            ok,
        )
    };
    if !ok_x {
        return None;
    }
    if is_positive_definite(&(k + dk_min)) {
        return Some((dk_min, StiffnessKind::MinimumNorm));
    }
    if xy > 0.0 {
        let dk = if force_only {
            let y3 = part::<3>(y);
            embed(&(y3 * y3.transpose() / xy))
        } else {
            y * y.transpose() / xy
        };
        return Some((dk, StiffnessKind::Secant));
    }
    None
}

/// A `ΔD ⪰ 0` with `−ΔD e = r` for the relative velocity `e = xd = ξ̇ − ξ̇_d` (translational
/// block only when `force_only`) whose norm `‖r‖² / (−eᵀ r)` is at most `max_norm`, or `None`:
/// when the residual does not oppose the relative velocity (`eᵀ r ≥ 0`; damping can only
/// dissipate), or when explaining it would need a damping beyond `max_norm` (near `e → 0` any
/// force would be "explained" by an unbounded ΔD, which would book fictitious dissipation into
/// the tank).
pub fn damping_variation(r: &Vec6, xd: &Vec6, force_only: bool, max_norm: f64) -> Option<Mat6> {
    if r.iter().all(|v| *v == 0.0) {
        return Some(Mat6::zeros());
    }
    let (rr, p) = if force_only {
        let (r3, v3) = (part::<3>(r), part::<3>(xd));
        (r3.norm_squared(), -v3.dot(&r3))
    } else {
        (r.norm_squared(), -xd.dot(r))
    };
    if p.is_nan() || p <= 0.0 || rr > max_norm * p {
        return None;
    }
    Some(if force_only {
        let r3 = part::<3>(r);
        embed(&(r3 * r3.transpose() / p))
    } else {
        r * r.transpose() / p
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k() -> Mat6 {
        Mat6::from_diagonal(&Vec6::new(250.0, 250.0, 250.0, 10.0, 10.0, 10.0))
    }

    #[test]
    fn minimum_norm_solves_51_and_is_symmetric() {
        let x = Vec6::new(0.05, -0.02, 0.01, 0.1, 0.0, -0.05);
        let y = Vec6::new(3.0, 1.0, -2.0, 0.0, 0.0, 0.0);
        let (dk, kind) = stiffness_variation(&y, &x, &k(), true).unwrap();
        assert!((dk * x - y).norm() < 1e-12 * y.norm());
        assert!((dk - dk.transpose()).norm() == 0.0);
        assert!(is_positive_definite(&(k() + dk)));
        assert_eq!(kind, StiffnessKind::MinimumNorm);
        // Rotational stiffness untouched.
        assert!(dk.fixed_view::<3, 3>(3, 3).norm() == 0.0);
    }

    #[test]
    fn large_stiffening_falls_back_to_the_secant() {
        let x = Vec6::new(0.001, 0.0, 0.0, 0.0, 0.0, 0.0);
        let y = Vec6::new(5.0, 3.0, 0.0, 0.0, 0.0, 0.0);
        let (dk, kind) = stiffness_variation(&y, &x, &k(), true).unwrap();
        assert_eq!(kind, StiffnessKind::Secant);
        assert!((dk * x - y).norm() < 1e-12 * y.norm());
        assert!(is_positive_definite(&(k() + dk)));
    }

    #[test]
    fn softening_beyond_k_has_no_stiffness_solution_but_damping_can_take_it() {
        let x = Vec6::new(0.001, 0.0, 0.0, 0.0, 0.0, 0.0);
        let y = Vec6::new(-5.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        assert!(stiffness_variation(&y, &x, &k(), true).is_none());
        let xd = Vec6::new(0.2, 0.0, 0.1, 0.0, 0.0, 0.0);
        let dd = damping_variation(&y, &xd, true, 1e6).unwrap();
        assert!((-dd * xd - y).norm() < 1e-12 * y.norm());
        assert!(dd.symmetric_eigenvalues().min() >= -1e-12);
        assert!(damping_variation(&y, &(-xd), true, 1e6).is_none());
        // At rest any force would need an unbounded damping: refused above the cap.
        assert!(damping_variation(&y, &(xd * 1e-6), true, 1e6).is_none());
    }
}
