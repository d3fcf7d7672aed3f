use crate::algorithm::operational_space::OperationalSpaceStatus;
use crate::spatial::SpatialInertia;
use crate::{Jacobian, JointMat, JointVec, Mat6, Model, Vec6};
use nalgebra::{IsometryMatrix3, Matrix3, SMatrix, Vector3};

/// Every per-step result and scratch buffer for one [`Model`]; created once with [`Data::new`],
/// then filled by the algorithms without allocating. Each field says which algorithm fills it.
/// All vectors are in the base frame; spatial vectors `[linear; angular]` about the base origin.
#[derive(Clone, Debug)]
pub struct Data<const N: usize> {
    /// Configuration of the last kinematics call (rad) — `forward_kinematics`.
    pub q: JointVec<N>,
    /// Velocity of the last velocity-kinematics call (rad/s) — `forward_kinematics_velocity`.
    pub qd: JointVec<N>,
    /// Orientation of each joint's moving frame — `forward_kinematics`.
    pub joint_rotation: [Matrix3<f64>; N],
    /// Origin of each joint frame (m) — `forward_kinematics`.
    pub joint_origin: [Vector3<f64>; N],
    /// Unit axis of each joint — `forward_kinematics`.
    pub joint_axis: [Vector3<f64>; N],
    /// Motion subspace `Sᵢ = [pᵢ × zᵢ; zᵢ]` of each joint — `forward_kinematics`.
    pub motion_subspace: [Vec6; N],
    /// Spatial inertia of each body about the base origin — `forward_kinematics`.
    pub body_inertia: [SpatialInertia; N],
    /// Pose of the tool frame in the base frame, `ᵒT_ee` — `forward_kinematics`.
    pub o_t_ee: IsometryMatrix3<f64>,
    /// Spatial velocity of each body `Vᵢ = Vᵢ₋₁ + Sᵢ q̇ᵢ` — `forward_kinematics_velocity`.
    pub velocity: [Vec6; N],
    /// Velocity-product acceleration of each joint `Ṡᵢ q̇ᵢ = Vᵢ × Sᵢ q̇ᵢ` — `forward_kinematics_velocity`.
    pub bias: [Vec6; N],
    /// Tool twist `ξ̇ = J q̇` `[m/s; rad/s]` at the tool origin — `forward_kinematics_velocity`.
    pub tool_velocity: Vec6,
    /// Tool Jacobian `J` (6 × N) — `tool_jacobian`.
    pub jacobian: Jacobian<N>,
    /// Its time derivative `J̇` (6 × N) — `jacobian_time_variation`.
    pub jdot: Jacobian<N>,
    /// `J̇ q̇`: classical tool acceleration at `q̈ = 0` without gravity `[m/s²; rad/s²]` — `tool_jacobian_dot_qd`.
    pub jdot_qd: Vec6,
    /// Composite inertia of the sub-chain from each body to the tool — `mass_matrix`.
    pub composite: [SpatialInertia; N],
    /// Joint-space inertia `M(q)` (kg m²), both triangles — `mass_matrix`.
    pub mass: JointMat<N>,
    /// Lower-triangular Cholesky factor `L`, `M = L Lᵀ` — `cholesky_factor`.
    pub mass_chol: JointMat<N>,
    /// Whether `mass_chol` holds a valid factor.
    pub mass_chol_ok: bool,
    /// `L⁻¹` (lower triangular), valid where `mass_chol_ok` — `cholesky_factor`. With it the
    /// solves with `M` are products (`M⁻¹B = L⁻ᵀ(L⁻¹B)`): no divisions, and in vector lanes.
    pub mass_chol_inv: JointMat<N>,
    /// Coriolis matrix `C(q, q̇)` with `Ṁ = C + Cᵀ` (N m s) — `coriolis_matrix`.
    pub coriolis: JointMat<N>,
    /// `C(q, q̇) q̇` (Nm) — `coriolis_qd`.
    pub coriolis_qd: JointVec<N>,
    /// `G(q)` (Nm) — `gravity`.
    pub gravity: JointVec<N>,
    /// `C(q, q̇) q̇ + G(q)` (Nm) — `nonlinear_effects`.
    pub nle: JointVec<N>,
    /// Joint torque of the last `inverse_dynamics` (Nm).
    pub tau: JointVec<N>,
    /// Joint acceleration of the last `forward_dynamics` (rad/s²).
    pub qdd: JointVec<N>,
    /// Spatial accelerations (scratch of RNEA / ABA).
    pub(crate) acc: [Vec6; N],
    /// Spatial forces (scratch of RNEA).
    pub(crate) force: [Vec6; N],
    /// `Uᵢ = IAᵢ Sᵢ` (scratch of ABA).
    pub(crate) art_u: [Vec6; N],
    /// `Dᵢ` and `uᵢ` (scratch of ABA).
    pub(crate) art_d: [(f64, f64); N],
    /// For N = 6 the inverse Jacobian `J⁻¹`; otherwise the dynamically consistent generalized
    /// inverse `J̄ = M⁻¹ Jᵀ Λ` (N × 6) — `operational_space`.
    pub jacobian_inverse: SMatrix<f64, N, 6>,
    /// 1-norm condition number of `J` (N = 6), or `√κ₁(J Jᵀ)` (otherwise: the rectangular
    /// Jacobian's, comparable with the square one's) — `operational_space`.
    pub jacobian_condition: f64,
    /// `M_ξ⁻¹ = J M⁻¹ Jᵀ`, eq. (19) — `operational_space`.
    pub mxi_inv: Mat6,
    /// `M⁻¹ Jᵀ = L⁻ᵀ(L⁻¹Jᵀ)` (N × 6), valid where `mass_chol_ok`, also at a singular `J` —
    /// `operational_space`.
    pub minv_jt: SMatrix<f64, N, 6>,
    /// `M_ξ = J⁻ᵀ M J⁻¹`, eq. (13) (the Λ of Khatib for N ≠ 6) — `operational_space`.
    pub mxi: Mat6,
    /// `C_ξ = J⁻ᵀ (C − M J⁻¹ J̇) J⁻¹`, eq. (14) (Khatib's `Λ (J M⁻¹ C − J̇) J̄` for N ≠ 6), only
    /// with `full` — `operational_space`.
    pub cxi: Mat6,
    /// `G_ξ = J⁻ᵀ G`, eq. (15) (`J̄ᵀ G` for N ≠ 6) — `operational_space`.
    pub gxi: Vec6,
    /// `M_ξ⁻¹ C_ξ ξ̇ = J M⁻¹ C q̇ − J̇ q̇` — `operational_space`.
    pub mxi_inv_cxi_xid: Vec6,
    /// Null-space projector of the joint torques `I − Jᵀ J̄ᵀ` (zero for N = 6) — `operational_space`.
    pub nullspace: JointMat<N>,
    /// Status of the last `operational_space`.
    pub os_status: OperationalSpaceStatus,
}

impl<const N: usize> Data<N> {
    /// Workspace for `model`, all fields zero.
    pub fn new(_model: &Model<N>) -> Self {
        let z6 = Vec6::zeros();
        Self {
            q: JointVec::zeros(),
            qd: JointVec::zeros(),
            joint_rotation: [Matrix3::identity(); N],
            joint_origin: [Vector3::zeros(); N],
            joint_axis: [Vector3::zeros(); N],
            motion_subspace: [z6; N],
            body_inertia: [SpatialInertia::zero(); N],
            o_t_ee: IsometryMatrix3::identity(),
            velocity: [z6; N],
            bias: [z6; N],
            tool_velocity: z6,
            jacobian: Jacobian::zeros(),
            jdot: Jacobian::zeros(),
            jdot_qd: z6,
            composite: [SpatialInertia::zero(); N],
            mass: JointMat::zeros(),
            mass_chol: JointMat::zeros(),
            mass_chol_ok: false,
            mass_chol_inv: JointMat::zeros(),
            coriolis: JointMat::zeros(),
            coriolis_qd: JointVec::zeros(),
            gravity: JointVec::zeros(),
            nle: JointVec::zeros(),
            tau: JointVec::zeros(),
            qdd: JointVec::zeros(),
            acc: [z6; N],
            force: [z6; N],
            art_u: [z6; N],
            art_d: [(0.0, 0.0); N],
            jacobian_inverse: SMatrix::zeros(),
            jacobian_condition: f64::INFINITY,
            mxi_inv: Mat6::zeros(),
            minv_jt: SMatrix::zeros(),
            mxi: Mat6::zeros(),
            cxi: Mat6::zeros(),
            gxi: z6,
            mxi_inv_cxi_xid: z6,
            nullspace: JointMat::zeros(),
            os_status: OperationalSpaceStatus::NotComputed,
        }
    }

    /// Tool pose as a 4×4 homogeneous matrix.
    pub fn tool_pose_matrix(&self) -> nalgebra::Matrix4<f64> {
        self.o_t_ee.to_homogeneous()
    }
}
