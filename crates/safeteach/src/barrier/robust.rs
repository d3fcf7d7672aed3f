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

/// `c = Pᵀ c_v̇`, the change of the row's slack `b − a u` per Nm of estimate error on each joint
/// (sign: `slack_true = slack_pred − cᵀ e`).
pub fn torque_error_sensitivity(row: &BarrierRow, st: &BarrierState) -> [f64; 6] {
    let c = st.lin_per_torque.tr_mul(&row.vdot_coefficient);
    std::array::from_fn(|j| c[j])
}

/// The worst-case loss of slack over `|e_j| ≤ δ_j`: `Σ_j |c_j| δ_j` (joints with `δ_j = 0` add
/// nothing, so that a zero bound leaves the row bit for bit).
pub fn robust_margin(row: &BarrierRow, st: &BarrierState, delta: &[f64; 6]) -> f64 {
    let c = torque_error_sensitivity(row, st);
    let mut m = 0.0;
    for j in 0..6 {
        if delta[j] > 0.0 {
            m += c[j].abs() * delta[j];
        }
    }
    m
}

/// Tightens the row by its robust margin: `b' = b − Σ_j |c_j| δ_j`; records the margin. With
/// every `δ_j = 0` the row is unchanged.
pub fn tighten(row: &mut BarrierRow, st: &BarrierState, delta: &[f64; 6]) {
    if delta.iter().all(|d| *d == 0.0) {
        return;
    }
    let m = robust_margin(row, st, delta);
    row.b -= m;
    row.robust_margin = m;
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
            rho: Vector3::zeros(),
            v: Vector3::zeros(),
            w: SMatrix::zeros(),
            c: Vector3::zeros(),
            phi_v: Vector3::zeros(),
            kd: Vec6::zeros(),
            lin_per_torque: SMatrix::<f64, 3, 6>::from_fn(|i, j| {
                ((i * 5 + j * 3) % 7) as f64 * 0.3 - 0.8
            }),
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
        let delta = [0.5, 0.2, 0.0, 1.0, 0.3, 0.7];
        let mut worst = f64::NEG_INFINITY;
        for corner in 0..64u32 {
            let e = Vec6::from_fn(|j, _| {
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
        // Both are sums of 6 products of O(1) numbers: agreement to rounding.
        assert!((m - worst).abs() < 1e-12, "{m} vs {worst}");
        let mut tight = row;
        tighten(&mut tight, &st, &delta);
        assert_eq!(tight.b, row.b - m);
        let mut same = row;
        tighten(&mut same, &st, &[0.0; 6]);
        assert_eq!(same, row);
    }
}
