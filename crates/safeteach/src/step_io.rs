//! What a step takes and gives: the input (joint state, external-force estimate, reference),
//! the command, the record of everything the step computed, and its wall-clock timing.

use crate::controller::MAX_OBSTACLES;
use crate::qp::QpStatus;
use crate::status::{QpRecord, StepFlags, StepStatus};
use crate::MAX_JOINTS;
use nalgebra::{UnitQuaternion, Vector3};
use safeteach_dynamics::{JointVec, Mat6, Vec6};

/// The external-force estimate given to the step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ExternalEstimate<const N: usize> {
    /// Estimated external joint torque `τ̂_ext` (Nm); `F̂_ext = J⁻ᵀ τ̂_ext`.
    JointTorque(JointVec<N>),
    /// Estimated external wrench at the tool `F̂_ext` `[N; Nm]`, base frame.
    Wrench(Vec6),
}

/// The reference pose `ξ_d` and twist `ξ̇_d` of the impedance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference {
    /// Position `ρ_d` (m, base frame).
    pub position: Vector3<f64>,
    /// Orientation (base frame).
    pub orientation: UnitQuaternion<f64>,
    /// Twist `ξ̇_d` `[m/s; rad/s]` (zero for a set-point).
    pub twist: Vec6,
}

/// Input of one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepInput<const N: usize> {
    /// Time (s).
    pub time: f64,
    /// Joint positions (rad).
    pub q: JointVec<N>,
    /// Joint velocities (rad/s).
    pub qd: JointVec<N>,
    /// External force estimate.
    pub external: ExternalEstimate<N>,
    /// Reference.
    pub reference: Reference,
}

/// Everything one step computed, for logs and figures (`Copy`, fixed size).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepRecord {
    /// Time (s).
    pub time: f64,
    /// Status.
    pub status: StepStatus,
    /// Flags.
    pub flags: StepFlags,
    /// Tool position `ρ` (m).
    pub rho: Vector3<f64>,
    /// Tool twist `ξ̇` `[m/s; rad/s]`.
    pub xid: Vec6,
    /// Reference twist `ξ̇_d` of the step's input `[m/s; rad/s]` (zero until the impedance
    /// stage has run).
    pub xid_ref: Vec6,
    /// Pose error `Δξ` `[m; rad]`.
    pub dxi: Vec6,
    /// `F̂_ext` `[N; Nm]`.
    pub fext_hat: Vec6,
    /// Nominal control `k^d` (22) `[N; Nm]`.
    pub kd: Vec6,
    /// QP solution `u*` `[N; Nm]`.
    pub u: Vec6,
    /// Correction `Δu = u* − k^d` `[N; Nm]`.
    pub du: Vec6,
    /// Varied stiffness `K'` (49).
    pub k_prime: Mat6,
    /// Varied damping `D'` (50).
    pub d_prime: Mat6,
    /// Share of `Δu` explained by stiffness (1: only `ΔK`, as in the paper's experiment).
    pub stiffness_share: f64,
    /// Residual `‖ΔK Δξ − ΔD (ξ̇ − ξ̇_d) − Δu‖` of (51) (N): 0 to round-off when a variation
    /// explains `Δu`, `‖Δu‖` when it was booked directly (`P_u`).
    pub decomposition_residual: f64,
    /// Number of obstacles (valid entries of the arrays below).
    pub obstacles: usize,
    /// `h` (31) per obstacle (m/s).
    pub h: [f64; MAX_OBSTACLES],
    /// `‖Δρ‖` per obstacle (m).
    pub distance: [f64; MAX_OBSTACLES],
    /// `‖Δρ‖ − D_s` per obstacle (m).
    pub margin: [f64; MAX_OBSTACLES],
    /// `A_CBF` per obstacle.
    pub a_cbf: [Vec6; MAX_OBSTACLES],
    /// `b_CBF` per obstacle.
    pub b_cbf: [f64; MAX_OBSTACLES],
    /// Whether each row is active at the QP solution.
    pub row_active: [bool; MAX_OBSTACLES],
    /// Which point `h`, `distance`, `margin`, `a_cbf`, `b_cbf` of each obstacle belong to: the
    /// point closest to it in `h` (0 the tool, `k` the `k`-th protected sphere).
    pub closest_point: [u8; MAX_OBSTACLES],
    /// QP outcome.
    pub qp: QpRecord,
    /// Tank energy `T` after the step (J).
    pub tank_energy: f64,
    /// `φ`, `σ`.
    pub tank_phi: f64,
    /// `σ`.
    pub tank_sigma: f64,
    /// `P_D = ½ eᵀ D' e` (58) on the relative velocity `e = ξ̇ − ξ̇_d` (W).
    pub p_d: f64,
    /// `P_K` (59) (W).
    pub p_k: f64,
    /// `P_u = (ξ̇ − ξ̇_d)ᵀ Δu_A`, the power of the paper's correction booked directly (W); 0 when
    /// a variation (51) explains it.
    pub p_u: f64,
    /// `q̇ᵀΔτ`, the power the limits' torque correction gives the arm, booked directly with
    /// `P_u` (W; 0 when the limits did not correct the command).
    pub p_limits: f64,
    /// The tank's balance before any clamp, `T_prev + dt (φ P_D − σ (P_K + P_u))` (J): below `δ`
    /// exactly on the steps flagged `tank_limit` (the tank then holds `δ`).
    pub tank_balance: f64,
    /// `α` (53).
    pub alpha: f64,
    /// The bound of (53) that `α` stays below.
    pub alpha_bound: f64,
    /// `V` (52) with `K` (J).
    pub lyapunov_v: f64,
    /// `H`: (52) with `K'` (J).
    pub lyapunov_h: f64,
    /// Condition number of `J`.
    pub jacobian_condition: f64,
    /// Largest `|(τ − G)ᵢ − (τ − G)ᵢ,prev| / dt` (Nm/s) of the command without gravity (as
    /// Franka measures it), 0 on the first step.
    pub max_torque_rate: f64,
    /// Smallest position-barrier value over the joints and both limits (rad/s,
    /// `barrier/joint.rs`); `+∞` without limit rows.
    pub joint_h_min: f64,
    /// Relaxation `t_H` of the hard rows (units of `u`; 0 unless they contradict each other).
    pub hard_relaxation: f64,
    /// Relaxation `t_S` of the safety rows (units of `u`; 0 unless they contradict the hard rows).
    pub safety_relaxation: f64,
    /// Active joint-limit rows (position or velocity).
    pub joint_rows_active: usize,
    /// Active torque or torque-rate rows.
    pub torque_rows_active: usize,
    /// `u_A`, the paper's projection over the obstacle rows (stage 5 A) `[N; Nm]`; `u` differs
    /// from it by `J⁻ᵀΔτ` when the limits corrected it.
    pub u_paper: Vec6,
    /// `Δτ`, the limits' torque correction (stage 5 B) (Nm; entries beyond the arm's joints 0).
    pub dtau_limits: [f64; MAX_JOINTS],
    /// `τ_ns`, the null-space posture torque of a redundant arm (Nm; 0 for six joints).
    pub tau_nullspace: [f64; MAX_JOINTS],
    /// `q̇ᵀτ_ns`, the null-space torque's power (W), booked with the tank (0 for six joints).
    pub p_nullspace: f64,
    /// `β`, the share of the null-space torque that the tank could pay (1 unless its energy
    /// is near `δ + nullspace.tank_reserve`).
    pub nullspace_scale: f64,
}

impl StepRecord {
    /// A record with nothing computed yet (what a step fills stage by stage; also the record
    /// of a cycle that ran no controller step, such as the robot's plumbing law).
    #[doc(hidden)]
    #[inline]
    pub fn empty(time: f64) -> Self {
        let z = Vec6::zeros();
        Self {
            time,
            status: StepStatus::Nominal,
            flags: StepFlags::default(),
            rho: Vector3::zeros(),
            xid: z,
            xid_ref: z,
            dxi: z,
            fext_hat: z,
            kd: z,
            u: z,
            du: z,
            k_prime: Mat6::zeros(),
            d_prime: Mat6::zeros(),
            stiffness_share: 1.0,
            decomposition_residual: 0.0,
            obstacles: 0,
            h: [0.0; MAX_OBSTACLES],
            distance: [0.0; MAX_OBSTACLES],
            margin: [0.0; MAX_OBSTACLES],
            a_cbf: [z; MAX_OBSTACLES],
            b_cbf: [0.0; MAX_OBSTACLES],
            row_active: [false; MAX_OBSTACLES],
            closest_point: [0; MAX_OBSTACLES],
            qp: QpRecord {
                status: QpStatus::Solved,
                rows: 0,
                active: 0,
                iterations: 0,
                kkt: 0.0,
            },
            tank_energy: 0.0,
            tank_phi: 0.0,
            tank_sigma: 0.0,
            p_d: 0.0,
            p_k: 0.0,
            p_u: 0.0,
            p_limits: 0.0,
            tank_balance: 0.0,
            alpha: 0.0,
            alpha_bound: 0.0,
            lyapunov_v: 0.0,
            lyapunov_h: 0.0,
            jacobian_condition: 0.0,
            max_torque_rate: 0.0,
            joint_h_min: f64::INFINITY,
            hard_relaxation: 0.0,
            safety_relaxation: 0.0,
            joint_rows_active: 0,
            torque_rows_active: 0,
            u_paper: z,
            dtau_limits: [0.0; MAX_JOINTS],
            tau_nullspace: [0.0; MAX_JOINTS],
            p_nullspace: 0.0,
            nullspace_scale: 1.0,
        }
    }

    /// Smallest `h` over the obstacles (`+∞` without obstacles).
    pub fn min_h(&self) -> f64 {
        self.h[..self.obstacles]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
    }

    /// Smallest margin `‖Δρ‖ − D_s` over the obstacles (`+∞` without obstacles).
    pub fn min_margin(&self) -> f64 {
        self.margin[..self.obstacles]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether a safety constraint changed the command.
    pub fn active(&self) -> bool {
        self.status == StepStatus::Constrained
    }
}

/// The command of one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command<const N: usize> {
    /// Joint torque `τ = Jᵀ F` (16) including gravity compensation (Nm). Always finite.
    pub tau: JointVec<N>,
    /// `τ − G(q)`: what a Franka robot takes (it adds gravity itself) (Nm). Always finite.
    pub tau_without_gravity: JointVec<N>,
    /// The step's record (a function of the inputs alone: equal across runs).
    pub record: StepRecord,
    /// Wall-clock measurements of the step, kept beside the record.
    pub timing: StepTiming,
}

/// Wall-clock measurements of one step (they differ from run to run, unlike the record).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StepTiming {
    /// Wall time of the QP solve (ns), measured with the monotonic clock; 0 when the step
    /// ended before the QP.
    pub qp_ns: u32,
}
