//! How each [`DynamicsForm`] predicts the tool's linear acceleration `v̇` from the control `u`,
//! the prediction the barrier rows (42)–(44) are built on:
//!
//! - exact, exact6: `v̇ = W u − c` with `W = (M_ξ⁻¹)[0:3, 0:6]`, `c = (M_ξ⁻¹ C_ξ ξ̇)[0:3]`, the
//!   first three rows of the operational-space dynamics (17);
//! - paper: `v̇ = Γ f − Φ v` with `Γ = (M_ξ⁻¹)[0:3,0:3]` (36), `Φ = (M_ξ⁻¹ C_ξ)[0:3,0:3]` (35);
//! - kinematic: a point mass, `v̇ = f / m_k` (`W = [I₃/m_k, 0]`, `c = 0`), which ignores the
//!   robot's dynamics like the kinematic barriers the paper contrasts itself with.
//!
//! Whatever the form, the state also holds the true dynamics' map from an error of the
//! external-torque estimate to the tool's linear acceleration, `(M_ξ⁻¹ J⁻ᵀ)[0:3, :] = (J M⁻¹)[0:3, :]`
//! (from (16) and (17)), which the robust margin of every row is built on (`robust.rs`).

use crate::settings::DynamicsForm;
use crate::MAX_JOINTS;
use nalgebra::{Matrix3, SMatrix, Vector3};
use safeteach_dynamics::{Data, JointVec, Vec6};

/// State of the tool and its predicted dynamics for the barrier.
#[derive(Clone, Copy, Debug)]
pub struct BarrierState {
    /// Tool position `ρ` (m).
    pub rho: Vector3<f64>,
    /// Tool linear velocity `v` (m/s).
    pub v: Vector3<f64>,
    /// `W` of `v̇ = W u − c` (m/s² per N or Nm): `(M_ξ⁻¹)[0:3, 0:6]`, or `[I₃/m_k, 0]` in the
    /// kinematic form.
    pub w: SMatrix<f64, 3, 6>,
    /// Bias `c = (M_ξ⁻¹ C_ξ ξ̇)[0:3]` (m/s²); zero in the kinematic form.
    pub c: Vector3<f64>,
    /// Paper bias `Φ v = (M_ξ⁻¹ C_ξ)[0:3,0:3] v` (35) (m/s²); only used by the paper form (zero
    /// otherwise).
    pub phi_v: Vector3<f64>,
    /// Nominal control `k^d` (22); its moments enter `b` in the exact form.
    pub kd: Vec6,
    /// `P = (M_ξ⁻¹ J⁻ᵀ)[0:3, :] = (J M⁻¹)[0:3, :]` (m/s² per Nm), the change of the tool's true
    /// linear acceleration per Nm of joint torque that the arm feels but the command does not
    /// expect, in every form (the true dynamics (11), (17)). Columns beyond the arm's joints are 0.
    pub lin_per_torque: SMatrix<f64, 3, MAX_JOINTS>,
}

impl BarrierState {
    /// Every field zero: storage to be filled.
    pub fn zeros() -> Self {
        BarrierState {
            rho: Vector3::zeros(),
            v: Vector3::zeros(),
            w: SMatrix::zeros(),
            c: Vector3::zeros(),
            phi_v: Vector3::zeros(),
            kd: Vec6::zeros(),
            lin_per_torque: SMatrix::zeros(),
        }
    }

    /// The prediction `form` makes at the dynamics in `data` (filled by
    /// `compute_control_terms`; by `compute_all_terms` for the paper form, which needs `C_ξ`),
    /// with the nominal control `kd`, the estimate as the command uses it (`fext_hat`, and
    /// `tau_hat` = `τ̂_ext` or `Jᵀ F̂_ext`) and the point mass `kinematic_mass` (kg) of the
    /// kinematic form.
    ///
    /// Built without `J⁻¹`, so that it stays exact at and near a singularity: the command
    /// `τ = Jᵀ(u − F̂_ext) + G` and the arm `M q̈ + C q̇ + G = τ + τ_ext` give, with
    /// `τ_ext = τ̂_ext`, `v̇ = [J q̈ + J̇ q̇]_lin = W u − c` with `W = (J M⁻¹ Jᵀ)[0:3, :]`
    /// `= (M_ξ⁻¹)[0:3, :]` (19) and `c = (J M⁻¹ C q̇ − J̇ q̇)[0:3] + W F̂_ext − P τ̂_ext`,
    /// `P = (J M⁻¹)[0:3, :]`. The last two terms cancel when `F̂_ext = J⁻ᵀ τ̂_ext` exactly
    /// (then `c = (M_ξ⁻¹ C_ξ ξ̇)[0:3]` of (17)); with the damped inverse they carry what the
    /// damping leaves out.
    pub fn new<const N: usize>(
        form: DynamicsForm,
        kinematic_mass: f64,
        data: &Data<N>,
        kd: Vec6,
        fext_hat: &Vec6,
        tau_hat: &JointVec<N>,
    ) -> Self {
        let xid = data.tool_velocity;
        let v = Vector3::new(xid[0], xid[1], xid[2]);
        let phi_v = if form == DynamicsForm::Paper {
            let prod = data.mxi_inv * data.cxi;
            let phi: Matrix3<f64> = prod.fixed_view::<3, 3>(0, 0).into();
            phi * v
        } else {
            Vector3::zeros()
        };
        // Pᵀ = M⁻¹ J_linᵀ: the linear columns of `operational_space`'s M⁻¹Jᵀ.
        let pt: SMatrix<f64, N, 3> = data.minv_jt.fixed_columns::<3>(0).into_owned();
        let (w, c) = if form == DynamicsForm::Kinematic {
            // A point mass: v̇ = f / m_k, nothing else.
            let inv_m = 1.0 / kinematic_mass;
            (
                SMatrix::<f64, 3, 6>::from_fn(|i, j| if i == j { inv_m } else { 0.0 }),
                Vector3::zeros(),
            )
        } else {
            let m = &data.mxi_inv_cxi_xid;
            let w = SMatrix::<f64, 3, 6>::from_fn(|i, j| data.mxi_inv[(i, j)]);
            let c = Vector3::new(m[0], m[1], m[2]) + w * fext_hat - pt.tr_mul(tau_hat);
            (w, c)
        };
        let lin_per_torque =
            SMatrix::<f64, 3, MAX_JOINTS>::from_fn(|i, j| if j < N { pt[(j, i)] } else { 0.0 });
        Self {
            rho: data.o_t_ee.translation.vector,
            v,
            w,
            c,
            phi_v,
            kd,
            lin_per_torque,
        }
    }

    /// The tool's linear acceleration `v̇` that `form` predicts for the control `u` (m/s²).
    pub fn vdot(&self, form: DynamicsForm, u: &Vec6) -> Vector3<f64> {
        match form {
            DynamicsForm::Exact | DynamicsForm::Exact6 | DynamicsForm::Kinematic => {
                self.w * u - self.c
            }
            DynamicsForm::Paper => {
                let gamma: Matrix3<f64> = self.w.fixed_view::<3, 3>(0, 0).into();
                gamma * u.fixed_rows::<3>(0) - self.phi_v
            }
        }
    }
}
