//! The robust margin of a barrier row for a bounded error of the external-torque estimate
//! (a robust CBF; derivation in `docs/math.md`, "Robust margin for the external-torque estimate").
//!
//! The command (16) subtracts `F̂_ext = J⁻ᵀ τ̂_ext`, while the arm feels the true `τ_ext`. With
//! `e = τ̂_ext − τ_ext`, the operational-space dynamics (17) give the true tool acceleration
//! `v̇ = v̇_pred(u) − P e`, `P = (M_ξ⁻¹ J⁻ᵀ)[0:3, :] = (J M⁻¹)[0:3, :]`
//! ([`BarrierState::lin_per_torque`]). A row `a u ≤ b` stands for `b − a u ≥ 0` with
//! `b − a u` affine in `v̇` with the coefficient `c_v̇` ([`BarrierRow::vdot_coefficient`]); the
//! true slack is `b − a u − cᵀ e` with the sensitivity `cᵀ = c_v̇ᵀ P`. Over the box
//! `|e_j| ≤ δ_j` the worst case is `b − a u − Σ_j |c_j| δ_j` (the dual norm of the box, a
//! weighted 1-norm), so the row becomes `a u ≤ b' = b − Σ_j |c_j| δ_j`.
//!
//! The same true-dynamics `P` is used in every dynamics form: the error enters the arm, not the
//! form's prediction.

use super::{BarrierRow, BarrierState};
use crate::MAX_JOINTS;

/// `c = Pᵀ c_v̇`, the change of the row's slack `b − a u` per Nm of estimate error on each joint
/// (sign: `slack_true = slack_pred − cᵀ e`).
pub fn torque_error_sensitivity(row: &BarrierRow, st: &BarrierState) -> [f64; MAX_JOINTS] {
    let c = st.lin_per_torque.tr_mul(&row.vdot_coefficient);
    std::array::from_fn(|j| c[j])
}

/// The worst-case loss of slack over `|e_j| ≤ δ_j`: `Σ_j |c_j| δ_j` (joints with `δ_j = 0` add
/// nothing, so that a zero bound leaves the row bit for bit).
pub fn robust_margin(row: &BarrierRow, st: &BarrierState, delta: &[f64; MAX_JOINTS]) -> f64 {
    let c = torque_error_sensitivity(row, st);
    let mut m = 0.0;
    for j in 0..MAX_JOINTS {
        if delta[j] > 0.0 {
            m += c[j].abs() * delta[j];
        }
    }
    m
}

/// The part of a margin `m` that a barrier at value `h` is charged with the linear class-K
/// term of slope `λ` (`scale` converts `λ h` into the row's units): `m` in full at and inside
/// the boundary, `m − scale λ h` above it, 0 from `h = m / (scale λ)` on. The row
/// `ḣ ≥ −γ κ(h) + m − min(m, λ h)` is the robust CBF `ḣ_est − m ≥ −α(h)` with the class-K
/// function `α(h) = γ κ(h) + min(m, λ h⁺)`: whatever the error, the true `ḣ ≥ −α(h)`, so the
/// safe set stays invariant, and the arm is held near `h = m/λ` instead of `γ κ(h) = m`.
/// `λ = 0` charges `m` everywhere.
pub fn charged_margin(m: f64, h: f64, scale: f64, lambda: f64) -> f64 {
    (m - scale * lambda * h.max(0.0)).clamp(0.0, m)
}

/// Tightens the row by its robust margin, [`charged_margin`] of `m = Σ_j |c_j| δ_j` with the
/// slope `lambda` (1/s): `b' = b − m + min(m, d λ h)`, the row's slack being `d` times that of
/// (41) (`d = ‖c_v̇‖`); records the charged margin. With every `δ_j = 0` the row is unchanged.
pub fn tighten(row: &mut BarrierRow, st: &BarrierState, delta: &[f64; MAX_JOINTS], lambda: f64) {
    if delta.iter().all(|d| *d == 0.0) {
        return;
    }
    let m = robust_margin(row, st, delta);
    let charged = charged_margin(m, row.h, row.vdot_coefficient.norm(), lambda);
    row.b -= charged;
    row.robust_margin = charged;
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{SMatrix, Vector3};
    use safeteach_dynamics::Vec6;

    /// The margin is the largest loss of slack over the corners of the error box (brute force
    /// over all 2⁶ corners, which hold the maximum of a linear function on a box).
    #[test]
    fn margin_is_the_worst_corner_of_the_box() {
        let st = BarrierState {
            lin_per_torque: SMatrix::<f64, 3, MAX_JOINTS>::from_fn(|i, j| {
                ((i * 5 + j * 3) % 7) as f64 * 0.3 - 0.8
            }),
            ..BarrierState::zeros()
        };
        let row = BarrierRow {
            h: 0.1,
            distance: 0.2,
            margin: 0.05,
            a: Vec6::zeros(),
            b: 1.0,
            at_boundary: false,
            vdot_coefficient: Vector3::new(0.1, -0.15, 0.05),
            robust_margin: 0.0,
        };
        let delta = [0.5, 0.2, 0.0, 1.0, 0.3, 0.7, 0.4];
        let mut worst = f64::NEG_INFINITY;
        for corner in 0..(1u32 << MAX_JOINTS) {
            let e = nalgebra::SVector::<f64, MAX_JOINTS>::from_fn(|j, _| {
                if corner & (1 << j) != 0 {
                    delta[j]
                } else {
                    -delta[j]
                }
            });
            // Loss of slack: c_v̇ᵀ (P e), the v̇ error applied to the row's coefficient.
            let loss = row.vdot_coefficient.dot(&(st.lin_per_torque * e));
            worst = worst.max(loss);
        }
        let m = robust_margin(&row, &st, &delta);
        // Both are sums of 7 products of O(1) numbers: agreement to rounding.
        assert!((m - worst).abs() < 1e-12, "{m} vs {worst}");
        // λ = 0: the margin in full, whatever h.
        let mut tight = row;
        tighten(&mut tight, &st, &delta, 0.0);
        assert_eq!(tight.b, row.b - m);
        let mut same = row;
        tighten(&mut same, &st, &[0.0; MAX_JOINTS], 50.0);
        assert_eq!(same, row);
        // λ > 0 at h = 0.1 m/s, d = ‖c_v̇‖: charged m − d λ h (or 0), never more than m.
        let d = row.vdot_coefficient.norm();
        let mut faded = row;
        tighten(&mut faded, &st, &delta, 5.0);
        let expect = (m - d * 5.0 * row.h).max(0.0);
        assert!((row.b - faded.b - expect).abs() < 1e-15);
        // `b − (b − c)` recovers `c` to one rounding of `b` (b = 1).
        assert!((faded.robust_margin - (row.b - faded.b)).abs() <= f64::EPSILON);
    }

    /// The charged margin: `m` at and inside the boundary, 0 from `h = m/(scale λ)` on, linear in
    /// between; what it forgives, `m − charged`, is the class-K term `min(m, scale λ h⁺)`:
    /// 0 at `h ≤ 0`, nondecreasing, never above `scale λ h` (so that the true `ḣ ≥ −α(h)` with
    /// `α(0) = 0`, which is what keeps the safe set invariant).
    #[test]
    fn the_charged_margin_fades_linearly_above_the_boundary() {
        let (m, scale, lambda) = (0.8, 0.3, 50.0);
        let h_free = m / (scale * lambda);
        assert_eq!(charged_margin(m, -0.5, scale, lambda), m);
        assert_eq!(charged_margin(m, 0.0, scale, lambda), m);
        assert_eq!(charged_margin(m, h_free, scale, lambda), 0.0);
        assert_eq!(charged_margin(m, 10.0 * h_free, scale, lambda), 0.0);
        let mid = charged_margin(m, 0.5 * h_free, scale, lambda);
        assert!((mid - 0.5 * m).abs() < 1e-15, "{mid}");
        let mut prev = 0.0;
        for i in 0..=400 {
            let h = -0.1 + i as f64 * 1e-3;
            let forgiven = m - charged_margin(m, h, scale, lambda);
            assert!(forgiven >= prev && forgiven >= 0.0);
            assert!(forgiven <= scale * lambda * h.max(0.0) + 1e-15);
            prev = forgiven;
        }
        assert_eq!(charged_margin(m, 0.3, scale, 0.0), m);
    }
}
