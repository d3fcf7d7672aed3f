//! The 1 ms step of the safety-filtered compliance controller (Sec. III) as a sequence of named
//! stages, each a method below that reads the previous stages' results from the controller's
//! per-step state (`StepState`) and writes its own:
//!
//! 1. `checks`: finite joint state (the only input defect that drops the filter), time stamp,
//!    joint limits and speeds (flags);
//! 2. `dynamics`: kinematics and the operational-space dynamics (11)–(19) at `(q, q̇)` (the
//!    damped `J⁻¹` near a singularity), the estimate `F̂_ext` (held or clamped when it is not
//!    plausible) and the reference (the last valid one held when it is not);
//! 3. `impedance`: pose error and the nominal impedance `k^d` (20)–(22);
//! 4. `rows`: the QP's rows in priority order (`docs/math.md`, "Joint limits in the QP"): the
//!    hard torque and torque-rate rows, one barrier row (42)–(44) per obstacle in the chosen
//!    dynamics form, and the joint position and velocity barriers (`barrier/joint.rs`), every
//!    barrier tightened by the robust margin of the external-torque error;
//! 5. `qp`: the projection QP (45)–(47) of the paper over the obstacle rows, then, only when
//!    that violates a limit, the smallest torque correction in the kinetic-energy metric that
//!    meets every row with the two priority levels (`qp/priority.rs`);
//! 6. `booking`: the compliance variation (48)–(51) of the paper's correction booked with the
//!    tank (57)–(67) by the ports of the impedance (the correction's power booked directly when
//!    no variation can be paid), the limits' torque by the power `q̇ᵀΔτ` it gives the arm, `α`
//!    and the Lyapunov function (52)–(54);
//! 7. `command`: the joint torque (16).
//!
//! A stage that fails returns a [`FaultReason`] and the step sends the safe command instead
//! (`fault`): only a non-finite joint state, a model whose mass matrix has no factor, or a QP or
//! torque that is not finite get there. Either way `finish` clamps the command to the
//! torque-rate and effort limits (a last net; the QP's hard rows already hold them) and adds
//! the flags.

use crate::barrier::joint::JointLimitModel;
use crate::barrier::robust::tighten;
use crate::barrier::shape::{shape_row, shape_values, PreparedShape};
use crate::barrier::sphere::{barrier_values, sphere_row};
use crate::barrier::BarrierState;
use crate::lyapunov::{choose_alpha, estimate_k_c, lyapunov};
use crate::pose_error::pose_error;
use crate::qp::{Prioritized, QpSolution, QpStatus, QpWorkspace};
use crate::settings::ProtectedSphere;
use crate::settings::{DynamicsForm, Obstacle, Settings};
use crate::status::{FaultReason, QpRecord, StepFlag, StepFlags, StepStatus};
use crate::step_io::{Command, ExternalEstimate, Reference, StepInput, StepRecord, StepTiming};
use crate::tank::{correction_power, dissipated_power, stiffness_power, Tank, TankUpdate};
use crate::variation::{damping_variation, is_force_only, stiffness_variation};
use crate::{ControllerError, MAX_JOINTS};
use nalgebra::{SMatrix, UnitQuaternion, Vector3};
use safeteach_dynamics::algorithm::cholesky::{
    lower_gram, lower_mul, lower_tr_mul, mass_inverse_times,
};
use safeteach_dynamics::algorithm::operational_space::ILL_CONDITIONED;
use safeteach_dynamics::{
    compute_all_terms, compute_control_terms, damped_inverse, forward_kinematics,
    forward_kinematics_velocity, gravity, Data, JointMat, JointVec, Mat6, Model,
    OperationalSpaceStatus, Vec6,
};
use safeteach_dynamics::{point_kinematics, FrameRef};

/// Most obstacles one controller handles (the record has a slot for each).
pub const MAX_OBSTACLES: usize = 8;
/// Beyond this `|q_j|` (rad) the joint state is not a physical arm's: a fault (the only kind of
/// finite input that drops the barriers).
pub const MAX_JOINT_POSITION: f64 = 100.0;
/// Beyond this multiple of a joint's velocity limit the joint state is not a physical arm's.
pub const MAX_SPEED_FACTOR: f64 = 100.0;
/// Most protected spheres on the arm besides the tool point ([`Controller::protect`]).
pub const MAX_PROTECTED: usize = 8;
/// Most barrier rows: one per (obstacle, protected point) pair, the tool included.
pub const MAX_BARRIER_ROWS: usize = 32;
/// Row capacity of the QP: two torque rows and two joint-limit rows per joint, and the barrier
/// rows.
pub const QP_CAPACITY: usize = 4 * MAX_JOINTS + MAX_BARRIER_ROWS;

/// The torque-rate and effort limits are applied shrunk by this relative amount, so that the
/// command as measured afterwards (`|Δτ|/dt` from two rounded torques, `|τ| = |τ_ng + G|`) stays
/// within the limits themselves: the rounding of a 100 Nm torque is ~1e-14 Nm, the shrink of a
/// 1 Nm rate step 1e-9 Nm.
const LIMIT_SHRINK: f64 = 1e-9;

/// A row counts as violated by the QP's result when `a·u − b` exceeds this fraction of
/// `|b| + ‖a‖‖u‖`: a few hundred roundings of the data's scale, as `qp::FEAS_TOL`.
const VIOLATION_RTOL: f64 = 1e-9;

/// Whether `u` violates the row `a·u ≤ b` beyond [`VIOLATION_RTOL`].
fn row_violated(a: &Vec6, b: f64, u: &Vec6) -> bool {
    let excess = a.dot(u) - b;
    // The tolerance is at least `VIOLATION_RTOL |b|` (rounding is monotone): only a row beyond
    // that needs the two norms, and the answer is the same.
    excess > VIOLATION_RTOL * b.abs() && excess > VIOLATION_RTOL * (b.abs() + a.norm() * u.norm())
}

/// The interval a joint's command may take: the effort interval `effort` and, after a first
/// command, the rate interval `rate` around the previous one, intersected. Where the two are
/// disjoint the end of the rate interval nearest the effort interval (a rate violation is what
/// the robot aborts on), or with `effort_wins` the effort interval.
fn command_interval(effort: (f64, f64), rate: Option<(f64, f64)>, effort_wins: bool) -> (f64, f64) {
    let (lo, hi) = effort;
    match rate {
        None => (lo, hi),
        Some((rlo, rhi)) if rlo > hi || rhi < lo => {
            if effort_wins {
                (lo, hi)
            } else if rlo > hi {
                (rlo, rlo)
            } else {
                (rhi, rhi)
            }
        }
        Some((rlo, rhi)) => (lo.max(rlo), hi.min(rhi)),
    }
}

/// One candidate booking of `Δu`: a split into `ΔK Δξ − ΔD e` (51), or the nominal `K`, `D`
/// with `Δu`'s power booked directly; with what the tank would do with it.
#[derive(Clone, Copy)]
struct Booking {
    k_prime: Mat6,
    d_prime: Mat6,
    alpha: f64,
    alpha_bound: f64,
    update: TankUpdate,
    share: f64,
}

/// What the stages of the current step computed so far (overwritten by every step). The
/// record is filled stage by stage; the quantities below enter it in the `command` stage, so
/// that the record of a step that faults earlier holds only what the stages before the fault
/// computed.
#[derive(Clone, Copy, Debug)]
struct StepState {
    /// The record being filled.
    rec: StepRecord,
    /// Tool position `ρ` (m).
    rho: Vector3<f64>,
    /// Tool twist `ξ̇` `[m/s; rad/s]`.
    xid: Vec6,
    /// Reference twist `ξ̇_d` `[m/s; rad/s]`.
    xid_ref: Vec6,
    /// `F̂_ext` `[N; Nm]`.
    fext_hat: Vec6,
    /// `τ̂_ext` as used (Nm; `Jᵀ F̂_ext` for a wrench estimate).
    tau_hat: [f64; MAX_JOINTS],
    /// The reference in use (the input's, or the last valid one held).
    reference: Reference,
    /// Pose error `Δξ` `[m; rad]`.
    dxi: Vec6,
    /// Nominal control `k^d` (22) `[N; Nm]`.
    kd: Vec6,
    /// QP solution `u*` `[N; Nm]`.
    u: Vec6,
    /// Correction `Δu = u* − k^d` `[N; Nm]`.
    du: Vec6,
    /// The paper's projection `u_A` (stage 5 A) `[N; Nm]`.
    u_a: Vec6,
    /// The limits' torque correction `Δτ` (stage 5 B) (Nm).
    dtau: [f64; MAX_JOINTS],
    /// The null-space posture torque `τ_ns` (Nm; 0 for six joints).
    tau_ns: [f64; MAX_JOINTS],
    /// The power the null-space torque gives the arm, `q̇ᵀτ_ns` (W), booked with the tank.
    p_ns: f64,
}

impl StepState {
    // Inlined into `step` (with `StepRecord::empty`): ~330 instructions per step fewer than
    // the calls (`tools/bench/step_instructions.sh`).
    #[inline]
    fn new(time: f64) -> Self {
        let z = Vec6::zeros();
        Self {
            rec: StepRecord::empty(time),
            rho: Vector3::zeros(),
            xid: z,
            xid_ref: z,
            fext_hat: z,
            tau_hat: [0.0; MAX_JOINTS],
            reference: Reference {
                position: Vector3::zeros(),
                orientation: UnitQuaternion::identity(),
                twist: z,
            },
            dxi: z,
            kd: z,
            u: z,
            du: z,
            u_a: z,
            dtau: [0.0; MAX_JOINTS],
            tau_ns: [0.0; MAX_JOINTS],
            p_ns: 0.0,
        }
    }
}

/// The QP part of the record: the status, rows, active rows, iterations and KKT residual of
/// the projection that decided the command.
fn qp_record<const NV: usize>(
    p: &Prioritized,
    sol: &QpSolution<NV, QP_CAPACITY>,
    rows: usize,
) -> QpRecord {
    let kkt = sol
        .residuals
        .stationarity
        .max(sol.residuals.primal)
        .max(sol.residuals.complementarity);
    QpRecord {
        status: p.status,
        rows,
        active: sol.active.as_slice().len(),
        iterations: sol.iterations,
        kkt,
    }
}

/// A protected sphere resolved on the model: the frame that carries it, its centre in that
/// frame and its radius.
#[derive(Clone, Copy, Debug)]
struct Protected<const N: usize> {
    frame: FrameRef<N>,
    offset: Vector3<f64>,
    radius: f64,
}

/// The QP instances of the last step ([`Controller::last_qp`]); not API.
///
/// Stage A, the paper's projection: `min ½‖u − kd‖²` s.t. `force_a[i]·u ≤ force_b[i]` (6
/// variables, one priority level). Stage B, the limits' projection: `min ½‖y‖²` s.t.
/// `limit_a[i]·y ≤ limit_b[i]` (`N` variables, `y = L⁻¹Δτ`), rows `[0, n_hard)` hard, the
/// rest safety rows (`QpWorkspace::solve_prioritized`).
#[doc(hidden)]
#[derive(Clone, Copy, Debug)]
pub struct LastQp<'a, const N: usize> {
    /// `k^d`, the point stage A projects.
    pub kd: Vec6,
    /// Stage A's rows.
    pub force_a: &'a [Vec6],
    /// Stage A's right-hand sides.
    pub force_b: &'a [f64],
    /// Stage B's rows (empty when B was not solved).
    pub limit_a: &'a [JointVec<N>],
    /// Stage B's right-hand sides.
    pub limit_b: &'a [f64],
    /// Number of hard rows of stage B (0 when B was not solved).
    pub n_hard: usize,
}

/// The joint torque of a step: with gravity compensation (`tau`) and without (`tau_ng`).
type Torque<const N: usize> = (JointVec<N>, JointVec<N>);

/// The safety-filtered Cartesian compliance controller for a 6-DoF arm.
///
/// Built once from a model, validated [`Settings`] and the obstacles (this may allocate);
/// [`Controller::step`] then allocates nothing, never panics and never returns a non-finite
/// torque.
#[derive(Clone, Debug)]
pub struct Controller<const N: usize> {
    model: Model<N>,
    data: Data<N>,
    settings: Settings,
    k: Mat6,
    d: Mat6,
    obstacles: Vec<Obstacle>,
    /// Each obstacle's prepared shape (`barrier::shape::PreparedShape`), kept with `obstacles`.
    shapes: [PreparedShape; MAX_OBSTACLES],
    /// Each obstacle's translational velocity (m/s, base frame); 0 unless set by
    /// [`Controller::set_obstacle`].
    obstacle_velocity: [Vector3<f64>; MAX_OBSTACLES],
    /// The limit rows' data (`None` when `settings.limits.enabled` is false).
    limits: Option<JointLimitModel<N>>,
    /// The paper's projection (obstacle rows) and the limits' projection (all rows).
    qp: QpWorkspace<6, QP_CAPACITY>,
    qp_limits: QpWorkspace<N, QP_CAPACITY>,
    /// The limits' projection's rows in `y = L⁻¹Δτ`.
    limit_a: [JointVec<N>; QP_CAPACITY],
    limit_b: [f64; QP_CAPACITY],
    /// The protected spheres besides the tool (`Controller::protect`).
    protected: Vec<Protected<N>>,
    /// `L⁻¹ J_p,linᵀ` (N × 3) of each protected sphere's centre at the current step: the
    /// limits' projection's barrier rows in `y` are `−(L⁻¹ J_p,linᵀ) Δρ`.
    protected_y: [SMatrix<f64, N, 3>; MAX_PROTECTED],
    /// The barrier state of each protected sphere's centre at the current step (the first
    /// `protected.len()` entries).
    point_states: [BarrierState; MAX_PROTECTED],
    /// Number of barrier rows of the current step (obstacles × points).
    n_barrier: usize,
    /// The coefficient on `−v̇` of each barrier row (`Δρ`, or the shape's normal), and which
    /// point the row keeps out (0 the tool, `k` protected sphere `k − 1`).
    obstacle_dr: [Vector3<f64>; MAX_BARRIER_ROWS],
    row_point: [usize; MAX_BARRIER_ROWS],
    /// The rows in `u` (all six columns), in priority order: hard rows, obstacles, joints.
    rows_a: [Vec6; QP_CAPACITY],
    rows_b: [f64; QP_CAPACITY],
    /// The obstacle rows of the paper's projection (with `u`'s moment fixed at `k^d`'s, its
    /// columns moved into `b`, except in the exact6 form).
    force_a: [Vec6; MAX_BARRIER_ROWS],
    force_b: [f64; MAX_BARRIER_ROWS],
    /// Rows of the current step's projections as solved: A's (`force_a[..]`) and B's
    /// (`limit_a[..]`, 0 when B was not needed); for [`Controller::last_qp`].
    last_rows_a: usize,
    last_rows_b: usize,
    /// Number of hard rows and of all rows of the current step.
    n_hard: usize,
    n_rows: usize,
    /// `δ_j` of `external_torque_error`, per joint (Nm; 0 beyond the arm's joints).
    torque_error: [f64; MAX_JOINTS],
    /// The null-space posture `q_ns` (set from the settings, or at the first step) and the
    /// gains `K_ns`, `D_ns`; used only with more than six joints.
    nullspace_posture: Option<JointVec<N>>,
    nullspace_gains: (f64, f64),
    tank: Tank,
    k_prime_prev: Mat6,
    k_c: f64,
    /// The last command without gravity (the torque-rate rows and clamp start from it).
    prev_tau_ng: Option<JointVec<N>>,
    prev_time: Option<f64>,
    /// The last valid reference and estimate (held when the input's are not valid).
    last_reference: Option<Reference>,
    last_tau_hat: [f64; MAX_JOINTS],
    /// The tare of the estimate (`Settings::tare_time`).
    tare: Tare<N>,
    unsafe_since_start: bool,
    /// The current step's stage results.
    state: StepState,
    timing: StepTiming,
}

impl<const N: usize> Controller<N> {
    /// Builds a controller. Validates the settings and obstacles; estimates `k_C` if not given;
    /// derives the joint-limit rows' deceleration and ramp time from the model
    /// ([`JointLimitModel::new`]).
    pub fn new(
        model: Model<N>,
        settings: Settings,
        obstacles: &[Obstacle],
    ) -> Result<Self, ControllerError> {
        if N != 6 && N != 7 {
            return Err(ControllerError::UnsupportedDof { dof: N });
        }
        settings.validate()?;
        settings.validate_for_dof(N)?;
        let tare = Tare::new(&settings);
        if obstacles.len() > MAX_OBSTACLES {
            return Err(ControllerError::TooManyObstacles {
                count: obstacles.len(),
                max: MAX_OBSTACLES,
            });
        }
        for (i, o) in obstacles.iter().enumerate() {
            o.validate(i)?;
        }
        let k = Mat6::from_diagonal(&Vec6::from(settings.stiffness));
        let d = Mat6::from_diagonal(&Vec6::from(settings.damping));
        let k_c = settings.k_c.unwrap_or_else(|| estimate_k_c(&model));
        let limits = settings
            .limits
            .enabled
            .then(|| JointLimitModel::new(&model, &settings.limits, settings.torque_rate_limit));
        if let Some(lim) = &limits {
            // The braking barrier asks for no faster torque ramp than the rate limit gives only
            // while γ_p t_r ≤ 23/27 (docs/math.md, "Reachability under the rate limit").
            let t_r = lim.ramp_time.max();
            let bound = 23.0 / 27.0;
            if settings.limits.position_gamma * t_r > bound {
                return Err(ControllerError::InvalidSetting {
                    field: "limits.position_gamma".to_string(),
                    value: format!("{:?}", settings.limits.position_gamma),
                    reason: format!(
                        "with this model's ramp time t_r = {:.1} ms the position barrier needs \
                         γ_p ≤ 23/(27 t_r) = {:.2} 1/s to stay within the torque-rate limit",
                        t_r * 1e3,
                        bound / t_r
                    ),
                });
            }
        }
        Ok(Self {
            data: Data::new(&model),
            model,
            tank: Tank::new(&settings.tank),
            torque_error: std::array::from_fn(|j| {
                if j < N {
                    settings.external_torque_error.get(j)
                } else {
                    0.0
                }
            }),
            nullspace_posture: settings
                .nullspace
                .posture
                .as_ref()
                .map(|q| JointVec::<N>::from_fn(|j, _| q[j])),
            nullspace_gains: (
                settings.nullspace.stiffness,
                settings.nullspace.damping_value(),
            ),
            settings,
            k,
            d,
            obstacles: obstacles.to_vec(),
            shapes: std::array::from_fn(|i| {
                obstacles.get(i).map_or(
                    PreparedShape::Sphere {
                        center: Vector3::zeros(),
                        radius: 0.0,
                    },
                    PreparedShape::new,
                )
            }),
            obstacle_velocity: [Vector3::zeros(); MAX_OBSTACLES],
            limits,
            qp: QpWorkspace::new(),
            qp_limits: QpWorkspace::new(),
            limit_a: [JointVec::<N>::zeros(); QP_CAPACITY],
            limit_b: [0.0; QP_CAPACITY],
            protected: Vec::new(),
            protected_y: [SMatrix::zeros(); MAX_PROTECTED],
            point_states: [BarrierState::zeros(); MAX_PROTECTED],
            n_barrier: 0,
            obstacle_dr: [Vector3::zeros(); MAX_BARRIER_ROWS],
            row_point: [0; MAX_BARRIER_ROWS],
            rows_a: [Vec6::zeros(); QP_CAPACITY],
            rows_b: [0.0; QP_CAPACITY],
            force_a: [Vec6::zeros(); MAX_BARRIER_ROWS],
            force_b: [0.0; MAX_BARRIER_ROWS],
            last_rows_a: 0,
            last_rows_b: 0,
            n_hard: 0,
            n_rows: 0,
            k_prime_prev: k,
            k_c,
            prev_tau_ng: None,
            prev_time: None,
            last_reference: None,
            last_tau_hat: [0.0; MAX_JOINTS],
            tare,
            unsafe_since_start: true,
            state: StepState::new(0.0),
            timing: StepTiming::default(),
        })
    }

    /// Protects spheres on the arm besides the tool point: every obstacle gets one barrier row
    /// per sphere, built from the sphere centre's Jacobian and `J̇ q̇` with the same braking
    /// barrier (25)–(44) as the tool's (its acceleration `J_p q̈ + J̇_p q̇`, `q̈` affine in `u`:
    /// `docs/math.md`, "Protected spheres on the arm"). Needs the exact forms (the paper's and
    /// the kinematic form model the tool alone). Refused, naming the sphere and field, for a link
    /// not on the chain from the base to the tool, a negative or non-finite value, or more than
    /// [`MAX_PROTECTED`] spheres or [`MAX_BARRIER_ROWS`] rows. May allocate (call it once, after
    /// [`Controller::new`]).
    pub fn protect(mut self, spheres: &[ProtectedSphere]) -> Result<Self, ControllerError> {
        let bad = |index: usize, field: &'static str, value: String, reason: String| {
            ControllerError::InvalidProtected {
                index,
                field,
                value,
                reason,
            }
        };
        if spheres.len() > MAX_PROTECTED {
            return Err(bad(
                spheres.len() - 1,
                "link",
                format!("{} spheres", spheres.len()),
                format!("at most {MAX_PROTECTED} protected spheres"),
            ));
        }
        let rows = self.obstacles.len() * (1 + spheres.len());
        if rows > MAX_BARRIER_ROWS {
            return Err(bad(
                spheres.len().saturating_sub(1),
                "link",
                format!(
                    "{} obstacles × {} points",
                    self.obstacles.len(),
                    1 + spheres.len()
                ),
                format!("{rows} barrier rows, at most {MAX_BARRIER_ROWS}"),
            ));
        }
        if !spheres.is_empty()
            && !matches!(
                self.settings.form,
                DynamicsForm::Exact | DynamicsForm::Exact6
            )
        {
            return Err(bad(
                0,
                "link",
                spheres[0].link.clone(),
                format!(
                    "protected spheres need the exact forms (exact, exact6); the {} form \
                     models the tool alone",
                    self.settings.form.as_str()
                ),
            ));
        }
        let mut out = Vec::with_capacity(spheres.len());
        for (i, p) in spheres.iter().enumerate() {
            let frame = self
                .model
                .frame(&p.link)
                .map_err(|e| bad(i, "link", p.link.clone(), e.to_string()))?;
            if !p.offset.iter().all(|x| x.is_finite()) {
                return Err(bad(
                    i,
                    "offset",
                    format!("{:?}", p.offset),
                    "must be finite (m)".into(),
                ));
            }
            if !(p.radius.is_finite() && p.radius >= 0.0) {
                return Err(bad(
                    i,
                    "radius",
                    p.radius.to_string(),
                    "must be finite and ≥ 0 (m)".into(),
                ));
            }
            out.push(Protected {
                frame,
                offset: Vector3::from(p.offset),
                radius: p.radius,
            });
        }
        self.protected = out;
        Ok(self)
    }

    /// Number of points kept out of the obstacles: the tool and the protected spheres.
    pub fn protected_points(&self) -> usize {
        1 + self.protected.len()
    }

    /// The model.
    pub fn model(&self) -> &Model<N> {
        &self.model
    }
    /// The settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }
    /// The obstacles.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Moves obstacle `index` (a tracked object, a hand): its geometry now, and its velocity
    /// `velocity` (m/s, base frame), which the barrier takes into account (the relative
    /// velocity `v − v_o` in (29)–(40); exact for an obstacle that translates at constant
    /// velocity, `docs/math.md` "Moving obstacles"). Call it before [`Controller::step`] in
    /// every period in which the obstacle moved; allocates nothing. Refused, leaving the
    /// obstacle as it was, for an index beyond the obstacles given to [`Controller::new`], an
    /// obstacle that does not validate, or a velocity that is not finite.
    pub fn set_obstacle(
        &mut self,
        index: usize,
        obstacle: Obstacle,
        velocity: [f64; 3],
    ) -> Result<(), ControllerError> {
        if index >= self.obstacles.len() {
            return Err(ControllerError::InvalidObstacle {
                index,
                field: "index",
                value: index.to_string(),
                reason: "no such obstacle (the controller was built with fewer)",
            });
        }
        obstacle.validate(index)?;
        if !velocity.iter().all(|v| v.is_finite()) {
            return Err(ControllerError::InvalidObstacle {
                index,
                field: "velocity",
                value: format!("{velocity:?}"),
                reason: "must be finite",
            });
        }
        self.obstacles[index] = obstacle;
        self.shapes[index] = PreparedShape::new(&obstacle);
        self.obstacle_velocity[index] = Vector3::from(velocity);
        Ok(())
    }

    /// The command without gravity that the robot last received (Nm; a Franka's `tau_J_d`),
    /// for the torque-rate rows of the next [`Controller::step`]: the robot checks the rate
    /// against what it received (libfranka's `limit_rate`, the `controller_torque_discontinuity`
    /// reflex), which after a lost or late packet is not this controller's last output. Call it
    /// before every step on a robot; without it the rows start from the last output. Refused,
    /// leaving the rows' start as it was, for a non-finite value. Allocates nothing.
    pub fn set_previous_command(
        &mut self,
        tau_without_gravity: &JointVec<N>,
    ) -> Result<(), ControllerError> {
        if let Some(j) = (0..N).find(|&j| !tau_without_gravity[j].is_finite()) {
            return Err(ControllerError::InvalidSetting {
                field: format!("previous command[{j}]"),
                value: format!("{}", tau_without_gravity[j]),
                reason: "the last command the robot received must be finite (Nm)".into(),
            });
        }
        self.prev_tau_ng = Some(*tau_without_gravity);
        Ok(())
    }

    /// Obstacle `index`'s velocity (m/s), as last set by [`Controller::set_obstacle`].
    pub fn obstacle_velocity(&self, index: usize) -> Option<Vector3<f64>> {
        (index < self.obstacles.len()).then(|| self.obstacle_velocity[index])
    }
    /// `k_C` of (54) in use.
    pub fn k_c(&self) -> f64 {
        self.k_c
    }
    /// Tank energy (J).
    pub fn tank_energy(&self) -> f64 {
        self.tank.energy()
    }
    /// The dynamics workspace of the last step (pose, J, M, … at the last input).
    pub fn data(&self) -> &Data<N> {
        &self.data
    }
    /// The torque of the nominal impedance at the last step's state, with gravity:
    /// `Jᵀ(k^d − F̂_ext) + G`, plus on a redundant arm the null-space posture torque of the
    /// step — what [`Self::step`] commands when nothing changes the nominal command (the
    /// paper's τ_un of Fig. 5, "for a constant virtual stiffness K' = K"). `record` is that
    /// step's record.
    pub fn nominal_torque(&self, record: &StepRecord) -> JointVec<N> {
        let d = &self.data;
        let ns = JointVec::<N>::from_fn(|j, _| record.tau_nullspace[j]);
        d.jacobian.tr_mul(&(record.kd - record.fext_hat)) + d.gravity + ns
    }
    /// The joint-limit rows' data (deceleration and ramp time per joint); `None` when the
    /// limits are not in the QP.
    pub fn joint_limits(&self) -> Option<&JointLimitModel<N>> {
        self.limits.as_ref()
    }

    /// The QP instances that the last step solved, borrowed from the controller's own buffers
    /// (no copy, no allocation): stage A always when the step reached the QP, stage B only
    /// when `u_A` violated one of its rows (else its slices are empty). For comparing the
    /// solver with others on the controller's own problems (`examples/dump_qp.rs`); not API.
    #[doc(hidden)]
    pub fn last_qp(&self) -> LastQp<'_, N> {
        let (na, nb) = (self.last_rows_a, self.last_rows_b);
        LastQp {
            kd: self.state.kd,
            force_a: &self.force_a[..na],
            force_b: &self.force_b[..na],
            limit_a: &self.limit_a[..nb],
            limit_b: &self.limit_b[..nb],
            n_hard: if nb > 0 { self.n_hard } else { 0 },
        }
    }

    /// The effort limits and the largest change of the command per period, both shrunk by
    /// [`LIMIT_SHRINK`]: what the hard rows and the last clamp hold the command to.
    fn shrunk_limits(&self) -> (JointVec<N>, f64) {
        let s = &self.settings;
        (
            self.model.limits().effort * (1.0 - LIMIT_SHRINK),
            s.torque_rate_limit * s.dt * (1.0 - LIMIT_SHRINK),
        )
    }

    /// Whether the reference is usable: finite, a unit quaternion, within
    /// `max_reference_distance` of the tool at `rho` and slower than `max_reference_speed`.
    fn reference_valid(&self, r: &Reference, rho: &Vector3<f64>) -> bool {
        let s = &self.settings;
        let finite = r.position.iter().all(|x| x.is_finite())
            && r.orientation.coords.iter().all(|x| x.is_finite())
            && r.twist.iter().all(|x| x.is_finite());
        finite
            && (r.orientation.norm() - 1.0).abs() < 1e-6
            && (r.position - rho).norm() <= s.max_reference_distance
            && r.twist.fixed_rows::<3>(0).norm() <= s.max_reference_speed[0]
            && r.twist.fixed_rows::<3>(3).norm() <= s.max_reference_speed[1]
    }

    /// One control step: the stages in order, the first failing one sending the safe command
    /// instead. Allocates nothing; never panics; the torque is always finite.
    pub fn step(&mut self, input: &StepInput<N>) -> Command<N> {
        self.state = StepState::new(input.time);
        self.timing = StepTiming::default();
        (self.last_rows_a, self.last_rows_b) = (0, 0);
        let torque = self
            .checks(input)
            .and_then(|()| self.dynamics(input))
            .map(|()| self.impedance())
            .map(|()| self.rows())
            .and_then(|()| self.qp())
            .map(|()| self.booking())
            .and_then(|()| self.command());
        match torque {
            Ok((tau, tau_ng)) => self.finish(input, tau, tau_ng),
            Err(reason) => self.fault(input, reason),
        }
    }

    /// Stage 1, checks of the raw input: a joint state that is not finite or beyond any arm's
    /// ([`FaultReason::InvalidState`]) is the one fault; the time
    /// stamp, the position limits and the speeds are flagged (the limit rows act on them).
    fn checks(&mut self, input: &StepInput<N>) -> Result<(), FaultReason> {
        let dt = self.settings.dt;
        let flags = &mut self.state.rec.flags;
        match self.prev_time {
            Some(t0) if ((input.time - t0) - dt).abs() <= 0.5 * dt => {}
            Some(_) => flags.insert(StepFlag::TimeIrregular),
            None if !input.time.is_finite() => flags.insert(StepFlag::TimeIrregular),
            None => {}
        }
        let lim = self.model.limits();
        let valid = (0..N).all(|j| {
            input.q[j].abs() <= MAX_JOINT_POSITION
                && input.qd[j].abs() <= MAX_SPEED_FACTOR * lim.velocity[j]
        });
        if !valid {
            return Err(FaultReason::InvalidState);
        }
        let outside = !self.model.within_limits(&input.q, 0.0)
            || (0..N).any(|i| input.qd[i].abs() > lim.velocity[i]);
        if outside {
            flags.insert(StepFlag::OutsideJointLimits);
        }
        Ok(())
    }

    /// Stage 2, kinematics and dynamics: the tool pose and twist, `J`, `M_ξ⁻¹`, `M_ξ`,
    /// `C_ξ ξ̇` (11)–(19) at `(q, q̇)` (the whole `C_ξ` for the paper form's `Φ` (35)), with the
    /// damped `J⁻¹` and `M_ξ` beyond `max_jacobian_condition`; the estimate
    /// `F̂_ext = J⁻ᵀ τ̂_ext` (the last valid `τ̂_ext` if this one is not finite, clamped to
    /// `max_external_factor` times the effort limits); the reference (the last valid one if
    /// this one is not). Faults only when the mass matrix has no factor.
    fn dynamics(&mut self, input: &StepInput<N>) -> Result<(), FaultReason> {
        let s = &self.settings;
        let os = if s.form == DynamicsForm::Paper {
            compute_all_terms(&self.model, &mut self.data, &input.q, &input.qd)
        } else {
            compute_control_terms(&self.model, &mut self.data, &input.q, &input.qd)
        };
        if !self.data.mass_chol_ok || os == OperationalSpaceStatus::MassNotFactored {
            return Err(FaultReason::MassMatrix);
        }
        let st = &mut self.state;
        st.rec.jacobian_condition = self.data.jacobian_condition;
        if !os.is_valid() || self.data.jacobian_condition > s.max_jacobian_condition {
            if !damped_inverse(&mut self.data, s.max_jacobian_condition) {
                return Err(FaultReason::MassMatrix);
            }
            st.rec.flags.insert(StepFlag::SingularJacobian);
        }
        if self.data.jacobian_condition > ILL_CONDITIONED.min(s.max_jacobian_condition) * 0.1 {
            st.rec.flags.insert(StepFlag::IllConditioned);
        }
        let d = &self.data;
        st.xid = d.tool_velocity;
        st.rho = d.o_t_ee.translation.vector;
        // τ̂_ext (or the wrench's joint torques), checked and held or clamped.
        let eff = self.model.limits().effort;
        let raw = match &input.external {
            ExternalEstimate::JointTorque(t) => *t,
            ExternalEstimate::Wrench(w) => d.jacobian.tr_mul(w),
        };
        let mut tau_hat = JointVec::<N>::from_fn(|j, _| self.last_tau_hat[j]);
        if raw.iter().all(|x| x.is_finite()) {
            if let Some(flag) = self.tare.push(&raw) {
                st.rec.flags.insert(flag);
            }
            tau_hat = raw - self.tare.offset;
        } else {
            st.rec.flags.insert(StepFlag::EstimateClamped);
        }
        let mut clamped = false;
        for j in 0..N {
            let lim = s.max_external_factor * eff[j];
            if tau_hat[j].abs() > lim {
                tau_hat[j] = tau_hat[j].clamp(-lim, lim);
                clamped = true;
            }
        }
        if clamped {
            st.rec.flags.insert(StepFlag::EstimateClamped);
        }
        st.fext_hat = match &input.external {
            ExternalEstimate::Wrench(w) if tau_hat == raw => *w,
            _ => d.jacobian_inverse.tr_mul(&tau_hat),
        };
        for j in 0..N {
            st.tau_hat[j] = tau_hat[j];
            self.last_tau_hat[j] = tau_hat[j];
        }
        // Holding the arm still against the estimated push takes `τ = G − τ̂_ext`: beyond the
        // effort box no command resists it (docs/findings.md, "Forces beyond the arm's
        // strength").
        if (0..N).any(|j| (d.gravity[j] - tau_hat[j]).abs() > eff[j]) {
            st.rec.flags.insert(StepFlag::BeyondStrength);
        }
        // The reference: the input's if valid, else the last valid one, else the tool at rest.
        let rho = st.rho;
        if self.reference_valid(&input.reference, &rho) {
            self.last_reference = Some(input.reference);
            self.state.reference = input.reference;
        } else {
            self.state.rec.flags.insert(StepFlag::ReferenceHeld);
            let here = Reference {
                position: rho,
                orientation: UnitQuaternion::from_rotation_matrix(&self.data.o_t_ee.rotation),
                twist: Vec6::zeros(),
            };
            let held = *self.last_reference.get_or_insert(here);
            self.state.reference = held;
        }
        self.nullspace_torque();
        Ok(())
    }

    /// The null-space posture impedance of a redundant arm (part of stage 2):
    /// `τ_ns = β (I − Jᵀ J̄ᵀ)(K_ns (q_ns − q) − D_ns q̇)` with the dynamically consistent `J̄`
    /// (`Data::nullspace`), the posture taken at the first step unless the settings give one.
    /// The projection makes the posture spring non-conservative (the torque it removes does
    /// work), so the tank holds the spring's energy: it books the power `P_ns = q̇ᵀτ_ns` (paid
    /// when positive, credited when negative), and `β ∈ [0, 1]` scales the torque down, before
    /// any row is built, so that it never draws the tank below `δ + nullspace.tank_reserve`
    /// (`docs/math.md`, "Seven joints: the null space"). Nothing for six joints.
    fn nullspace_torque(&mut self) {
        if N <= 6 {
            return;
        }
        let (q, qd) = (self.data.q, self.data.qd);
        let q_ns = *self.nullspace_posture.get_or_insert(q);
        let (k, d) = self.nullspace_gains;
        let mut tau = self.data.nullspace * ((q_ns - q) * k - qd * d);
        let mut p = qd.dot(&tau);
        let mut beta = 1.0;
        if p > 0.0 {
            let s = &self.settings;
            let floor = s.tank.lower_bound + s.nullspace.tank_reserve;
            let affordable = ((self.tank.energy() - floor) / s.dt).max(0.0);
            if p > affordable {
                beta = affordable / p;
                tau *= beta;
                p = qd.dot(&tau);
            }
        }
        let st = &mut self.state;
        st.tau_ns = std::array::from_fn(|j| if j < N { tau[j] } else { 0.0 });
        st.p_ns = p;
        st.rec.nullspace_scale = beta;
    }

    /// Sets the null-space posture `q_ns` (rad) of a redundant arm; allocates nothing. Refused
    /// for a posture that is not finite.
    pub fn set_nullspace_posture(&mut self, q: &JointVec<N>) -> Result<(), ControllerError> {
        if !q.iter().all(|x| x.is_finite()) {
            return Err(ControllerError::InvalidSetting {
                field: "nullspace.posture".to_string(),
                value: format!("{:?}", q.as_slice()),
                reason: "must be finite".to_string(),
            });
        }
        self.nullspace_posture = Some(*q);
        Ok(())
    }

    /// The null-space posture `q_ns` in use (`None` before the first step when the settings
    /// give none).
    pub fn nullspace_posture(&self) -> Option<JointVec<N>> {
        self.nullspace_posture
    }

    /// Stage 3, the nominal impedance (22): the pose error `Δξ` (20)–(21) and
    /// `k^d = K Δξ − D (ξ̇ − ξ̇_d) + F̂_ext`.
    fn impedance(&mut self) {
        let st = &mut self.state;
        let r = st.reference;
        let rot = UnitQuaternion::from_rotation_matrix(&self.data.o_t_ee.rotation);
        st.dxi = pose_error(&r.position, &r.orientation, &st.rho, &rot);
        st.xid_ref = r.twist;
        st.kd = self.k * st.dxi - self.d * (st.xid - r.twist) + st.fext_hat;
    }

    /// Stage 4, the QP's rows in priority order, all in `u` (the command is
    /// `τ = Jᵀ(u − F̂_ext) + G`, affine in `u` without `J⁻¹`):
    /// 1. hard: `lo_j ≤ (Jᵀu)_j ≤ hi_j`, the intersection of the effort limits `|τ_j| ≤ τ_max,j`
    ///    and the torque-rate limit `|τ_ng,j − τ_ng,j,prev| ≤ τ̇_max dt` on the command without
    ///    gravity (the rate interval where the two are disjoint: the robot rejects a rate
    ///    violation);
    /// 2. safety: one barrier row (42)–(44) per obstacle, from the tool acceleration that the
    ///    dynamics form predicts ([`BarrierState::new`]); the joint position and velocity
    ///    barriers as bounds on `q̈ = M⁻¹(Jᵀu − JᵀF̂_ext + τ̂_ext − C q̇)` (`barrier/joint.rs`);
    ///    every barrier tightened by the worst case of the declared external-torque error
    ///    (`barrier/robust.rs`; unchanged when it is 0).
    ///
    /// Flags the boundary, an unsafe state (`h < 0`) and a start outside the safe set.
    fn rows(&mut self) {
        let (eff, r) = self.shrunk_limits();
        // Whether an estimate error bound is set (each is ≥ 0): the barrier rows' `tighten`
        // and the joint-limit rows' margin act only then.
        let robust = self.torque_error.iter().any(|d| *d > 0.0);
        let s = &self.settings;
        let st = &mut self.state;
        let tau_hat = JointVec::<N>::from_fn(|j, _| st.tau_hat[j]);
        let bs = BarrierState::new(
            s.form,
            s.kinematic_mass,
            &self.data,
            st.kd,
            &st.fext_hat,
            &tau_hat,
        );
        let jac = self.data.jacobian;
        let tau_ns = JointVec::<N>::from_fn(|j, _| st.tau_ns[j]);
        let jt_fext = jac.tr_mul(&st.fext_hat);
        // The joint torque besides Jᵀu that accelerates the arm, r = τ̂_ext − JᵀF̂_ext − C q̇ +
        // τ_ns (q̈ = M⁻¹(Jᵀu + r)): the protected spheres' rows and the joint-limit rows.
        let r_q = tau_hat - jt_fext - self.data.coriolis_qd + tau_ns;
        let mut n = 0;
        // 1. Hard rows.
        if self.limits.is_some() {
            let g = self.data.gravity;
            for j in 0..N {
                // In units of (Jᵀu)_j: τ_j = (Jᵀu)_j + G_j − (JᵀF̂)_j + τ_ns,j,
                // τ_ng,j = (Jᵀu)_j − (JᵀF̂)_j + τ_ns,j.
                let tau0 = g[j] - jt_fext[j] + tau_ns[j];
                let off = jt_fext[j] - tau_ns[j];
                let rate = self.prev_tau_ng.map(|p| (p[j] - r + off, p[j] + r + off));
                let (lo, hi) = command_interval((-eff[j] - tau0, eff[j] - tau0), rate, false);
                let col = Vec6::from_fn(|i, _| jac[(i, j)]);
                self.rows_a[n] = col;
                self.rows_b[n] = hi;
                self.rows_a[n + 1] = -col;
                self.rows_b[n + 1] = -lo;
                n += 2;
            }
        }
        self.n_hard = n;
        // 2. Barrier rows: for each obstacle the tool's row, then one per protected sphere.
        // A sphere's centre p has v̇_p = J_p q̈ + J̇_p q̇ with q̈ = M⁻¹(Jᵀu + r),
        // r = τ̂_ext − JᵀF̂_ext − C q̇ + τ_ns: W_p = J_p,lin M⁻¹Jᵀ, c_p = −(J_p,lin M⁻¹ r + (J̇_p q̇)_lin).
        let np = self.protected.len();
        if np > 0 {
            // With `P = M⁻¹ J_p,linᵀ` (two triangular products with `L⁻¹`, M symmetric):
            // W_p = Pᵀ Jᵀ and J_p,lin M⁻¹ r = Pᵀ r; P is also the row's sensitivity to a
            // joint-torque error.
            for (k, p) in self.protected.iter().enumerate() {
                let pk = point_kinematics(&self.model, &self.data, &p.frame, &p.offset);
                let jlin: SMatrix<f64, 3, N> = pk.jacobian.fixed_rows::<3>(0).into_owned();
                // M⁻¹ J_p,linᵀ = L⁻ᵀ (L⁻¹ J_p,linᵀ), the inner product kept for stage B.
                let li = &self.data.mass_chol_inv;
                let y = lower_mul(li, &jlin.transpose());
                let minv_jlin_t: SMatrix<f64, N, 3> = lower_tr_mul(li, &y);
                self.protected_y[k] = y;
                self.point_states[k] = BarrierState {
                    rho: pk.position,
                    v: pk.velocity.fixed_rows::<3>(0).into_owned(),
                    w: minv_jlin_t.tr_mul(&jac.transpose()),
                    c: -(minv_jlin_t.tr_mul(&r_q) + pk.jdot_qd.fixed_rows::<3>(0)),
                    phi_v: Vector3::zeros(),
                    kd: st.kd,
                    lin_per_torque: SMatrix::<f64, 3, MAX_JOINTS>::from_fn(|i, j| {
                        if j < N {
                            minv_jlin_t[(j, i)]
                        } else {
                            0.0
                        }
                    }),
                };
            }
        }
        let rec = &mut st.rec;
        rec.obstacles = self.obstacles.len();
        let mut r = 0;
        for (i, o) in self.obstacles.iter().enumerate() {
            let mut best = f64::INFINITY;
            for point in 0..=np {
                // The barrier in the obstacle's frame: the point's velocity relative to it (a
                // static obstacle's is 0, and `v − 0 = v` to the bit).
                let own = if point == 0 {
                    &bs
                } else {
                    &self.point_states[point - 1]
                };
                // (A copy only for a moving obstacle: the state is ~0.5 kB.)
                let moved;
                let rel = if self.obstacle_velocity[i] == Vector3::zeros() {
                    own
                } else {
                    moved = BarrierState {
                        v: own.v - self.obstacle_velocity[i],
                        ..*own
                    };
                    &moved
                };
                let mut row = match (o, point) {
                    (Obstacle::Sphere(sp), 0) => sphere_row(sp, s.a_br, s.gamma, s.z, s.form, rel),
                    (_, 0) => shape_row(&self.shapes[i], 0.0, s.a_br, s.gamma, s.z, s.form, rel),
                    (_, k) => shape_row(
                        &self.shapes[i],
                        self.protected[k - 1].radius,
                        s.a_br,
                        s.gamma,
                        s.z,
                        s.form,
                        rel,
                    ),
                };
                if robust {
                    tighten(&mut row, own, &self.torque_error, s.robust_gamma);
                }
                self.obstacle_dr[r] = row.vdot_coefficient;
                self.row_point[r] = point;
                self.rows_a[n] = row.a;
                self.rows_b[n] = row.b;
                n += 1;
                r += 1;
                // The record keeps, per obstacle, the row of the point closest to it (in h).
                if row.h < best {
                    best = row.h;
                    rec.h[i] = row.h;
                    rec.distance[i] = row.distance;
                    rec.margin[i] = row.margin;
                    rec.a_cbf[i] = row.a;
                    rec.b_cbf[i] = row.b;
                    rec.closest_point[i] = point as u8;
                }
                if row.at_boundary {
                    rec.flags.insert(StepFlag::AtBoundary);
                }
                if row.h < 0.0 {
                    rec.flags.insert(StepFlag::Unsafe);
                }
            }
        }
        self.n_barrier = r;
        // 3. Joint-limit rows: q̈ = B u + q̈₀, B = M⁻¹Jᵀ, q̈₀ = M⁻¹(τ̂_ext − JᵀF̂_ext − C q̇ + τ_ns).
        // B is `operational_space`'s M⁻¹Jᵀ.
        if let Some(lim) = &self.limits {
            let minv_jt = &self.data.minv_jt;
            let qdd0 = mass_inverse_times(&self.data, &r_q);
            // The robust margin: q̈ moves by −M⁻¹e for an estimate error e, |e_i| ≤ δ_i.
            let minv = if robust {
                let li = &self.data.mass_chol_inv;
                lower_gram(li)
            } else {
                JointMat::<N>::identity()
            };
            let (q, qd) = (self.data.q, self.data.qd);
            let mut h_min = f64::INFINITY;
            for j in 0..N {
                let margin = if robust {
                    (0..N)
                        .map(|i| minv[(j, i)].abs() * self.torque_error[i])
                        .sum()
                } else {
                    0.0
                };
                let (lo, hi, h) = lim.acceleration_bounds(j, q[j], qd[j], margin, s.robust_gamma);
                h_min = h_min.min(h);
                let row: Vec6 = minv_jt.row(j).transpose();
                self.rows_a[n] = row;
                self.rows_b[n] = hi - qdd0[j];
                self.rows_a[n + 1] = -row;
                self.rows_b[n + 1] = -(lo - qdd0[j]);
                n += 2;
            }
            rec.joint_h_min = h_min;
        }
        self.n_rows = n;
        if self.unsafe_since_start && rec.flags.contains(StepFlag::Unsafe) {
            rec.flags.insert(StepFlag::StartedUnsafe);
        } else {
            self.unsafe_since_start = false;
        }
    }

    /// Stage 5, the QP (47) in two projections.
    ///
    /// A, the paper's filter: `u_A = argmin ½‖u − k^d‖²` (`Q = I` of (46)) over the obstacle rows,
    /// the force corrected with `u`'s moment held at `k^d`'s (the rows' moment columns moved into
    /// `b`; all six components in the exact6 form), the rows relaxed by the smallest uniform
    /// amount if they contradict each other (`qp/priority.rs`).
    ///
    /// B, the robot's limits and the protected spheres, only when `u_A` violates one of their
    /// rows: the smallest torque
    /// correction `Δτ` in the metric `Δτᵀ M⁻¹ Δτ` (Gauss's principle of least constraint: the
    /// smallest change of the joint accelerations in the kinetic-energy metric) that meets the
    /// hard rows and, with priority below them, every safety row (obstacles and joint limits)
    /// again. In that metric a joint-limit row corrects its own joint only (`Δτ = −λ e_j`), so a
    /// braking correction takes energy out of the joint it brakes; with `Q = I` in `u` the
    /// correction is spread over the arm and can do positive work. Variable `y = L⁻¹Δτ`
    /// (`M = LLᵀ`), `Δτ = L y`, `Δq̈ = L⁻ᵀ y`, `Δv̇ = J_lin L⁻ᵀ y`, all without `J⁻¹` except for
    /// the rows of the approximate forms (paper, kinematic), which are written in `u`.
    ///
    /// Timed; invalid input or the iteration bound is a fault.
    fn qp(&mut self) -> Result<(), FaultReason> {
        let kd = self.state.kd;
        let (m, nh) = (self.n_rows, self.n_hard);
        // The barrier rows (obstacles × points), and how many points each obstacle has.
        let n_obst = self.n_barrier;
        let points = 1 + self.protected.len();
        let clock = std::time::Instant::now();
        // A: the paper's projection over the tool's obstacle rows (one per obstacle, the first
        // of each obstacle's group in [nh, nh + n_obst)). The protected spheres' rows are met
        // in B, in the kinetic-energy metric (docs/math.md, "Protected spheres on the arm").
        let n_tool = self.obstacles.len();
        let tool_rows = (0..n_tool).map(|k| nh + k * points);
        if self.settings.form == DynamicsForm::Exact6 {
            for (k, i) in tool_rows.enumerate() {
                self.force_a[k] = self.rows_a[i];
                self.force_b[k] = self.rows_b[i];
            }
        } else {
            let km = Vec6::new(0.0, 0.0, 0.0, kd[3], kd[4], kd[5]);
            for (k, i) in tool_rows.enumerate() {
                let a = self.rows_a[i];
                self.force_a[k] = Vec6::new(a[0], a[1], a[2], 0.0, 0.0, 0.0);
                self.force_b[k] = self.rows_b[i] - a.dot(&km);
            }
        }
        self.last_rows_a = n_tool;
        let pa =
            self.qp
                .solve_prioritized(&kd, &self.force_a[..n_tool], &self.force_b[..n_tool], 0);
        // The solutions are read in place (each is ~1.7 kB: its multipliers and active set).
        let sol = self.qp.solution();
        if !matches!(pa.status, QpStatus::Solved) {
            self.state.rec.qp = qp_record(&pa, sol, n_tool);
            return Err(FaultReason::Qp);
        }
        let u_a = sol.u;
        let mut u = u_a;
        let mut dtau = JointVec::<N>::zeros();
        let mut p = pa;
        let mut sol_b = None;
        // B: the limits and the protected spheres, if u_A violates one of their rows.
        let mut limit_rows = (0..nh).chain(nh + n_obst..m);
        let mut sphere_rows = (nh..nh + n_obst).filter(|i| (i - nh) % points != 0);
        if (self.limits.is_some()
            && limit_rows.any(|i| row_violated(&self.rows_a[i], self.rows_b[i], &u_a)))
            || sphere_rows.any(|i| row_violated(&self.rows_a[i], self.rows_b[i], &u_a))
        {
            let l = &self.data.mass_chol;
            let linv = &self.data.mass_chol_inv;
            let exact = matches!(
                self.settings.form,
                DynamicsForm::Exact | DynamicsForm::Exact6
            );
            // The hard and the joint-limit rows come in pairs ±a (upper and lower bound): one
            // product a·u_A per pair (−a·u_A is its exact negation).
            let mut pair = |i: usize, coef: JointVec<N>| {
                let au = self.rows_a[i].dot(&u_a);
                self.limit_a[i] = coef;
                self.limit_b[i] = self.rows_b[i] - au;
                self.limit_a[i + 1] = -coef;
                self.limit_b[i + 1] = self.rows_b[i + 1] + au;
            };
            // ±(Jᵀ)_j · Δu = ±Δτ_j = ±(L y)_j.
            for j in 0..nh / 2 {
                pair(2 * j, l.row(j).transpose());
            }
            // ±Δq̈_j = ±(L⁻ᵀ y)_j = ±(L⁻¹ e_j) · y.
            for j in 0..(m - nh - n_obst) / 2 {
                pair(nh + n_obst + 2 * j, linv.column(j).into_owned());
            }
            for i in nh..nh + n_obst {
                let a = self.rows_a[i];
                self.limit_b[i] = self.rows_b[i] - a.dot(&u_a);
                self.limit_a[i] = if exact {
                    // a Δu = −Δρᵀ Δv̇ = −Δρᵀ J_lin L⁻ᵀ y = −((L⁻¹ J_linᵀ) Δρ) · y.
                    let dr = self.obstacle_dr[i - nh];
                    match self.row_point[i - nh] {
                        // The tool: L⁻¹ (J_linᵀ Δρ), one row per obstacle (forming L⁻¹ J_linᵀ
                        // would cost as much as three rows).
                        0 => -lower_mul(linv, &self.data.jacobian.fixed_rows::<3>(0).tr_mul(&dr)),
                        // A protected sphere: its L⁻¹ J_p,linᵀ is at hand from stage 4.
                        k => -(self.protected_y[k - 1] * dr),
                    }
                } else {
                    // a Δu with Δu = J⁻ᵀ Δτ = J⁻ᵀ L y: (Lᵀ J⁻¹ aᵀ) · y.
                    l.tr_mul(&(self.data.jacobian_inverse * a))
                };
            }
            self.last_rows_b = m;
            let pb = self.qp_limits.solve_prioritized(
                &JointVec::<N>::zeros(),
                &self.limit_a[..m],
                &self.limit_b[..m],
                nh,
            );
            let solb = self.qp_limits.solution();
            if !matches!(pb.status, QpStatus::Solved) {
                self.state.rec.qp = qp_record(&pb, solb, m);
                return Err(FaultReason::Qp);
            }
            dtau = lower_mul(l, &solb.u);
            let du = self.data.jacobian_inverse.tr_mul(&dtau);
            u = u_a + du;
            p = pb;
            sol_b = Some(solb);
            let rec = &mut self.state.rec;
            for &i in solb.active.as_slice() {
                if i < nh {
                    rec.torque_rows_active += 1;
                } else if i < nh + n_obst {
                    rec.row_active[(i - nh) / points] = true;
                } else {
                    rec.joint_rows_active += 1;
                }
            }
            if rec.joint_rows_active > 0 {
                rec.flags.insert(StepFlag::JointLimitActive);
            }
            if rec.torque_rows_active > 0 {
                rec.flags.insert(StepFlag::TorqueLimitActive);
            }
        } else {
            let rec = &mut self.state.rec;
            for &i in sol.active.as_slice() {
                rec.row_active[i] = true;
            }
        }
        self.timing.qp_ns = clock.elapsed().as_nanos().min(u32::MAX as u128) as u32;
        let rec = &mut self.state.rec;
        rec.qp = match sol_b {
            Some(solb) => qp_record(&p, solb, m),
            None => qp_record(&p, sol, 0),
        };
        rec.hard_relaxation = p.hard_relaxation;
        rec.safety_relaxation = p.safety_relaxation;
        if p.hard_relaxation > 0.0 {
            rec.flags.insert(StepFlag::HardRelaxed);
        }
        if p.safety_relaxation > 0.0 {
            rec.flags.insert(StepFlag::QpInfeasible);
            // Name the kinds of row that the command violates (measured in u, which is as exact
            // as J⁻¹; the torque of stage B is exact).
            for i in nh..m {
                if row_violated(&self.rows_a[i], self.rows_b[i], &u) {
                    rec.flags.insert(if i < nh + n_obst {
                        StepFlag::ObstacleRelaxed
                    } else {
                        StepFlag::JointLimitRelaxed
                    });
                }
            }
        }
        let st = &mut self.state;
        st.u_a = u_a;
        st.dtau = std::array::from_fn(|j| if j < N { dtau[j] } else { 0.0 });
        st.u = u;
        st.du = u - kd;
        Ok(())
    }

    /// Stage 6, booking the correction: the paper's correction `Δu_A = u_A − k^d` split into the
    /// stiffness and damping variations `ΔK Δξ − ΔD e = Δu_A` (48)–(51), `e = ξ̇ − ξ̇_d`, that the
    /// tank (57)–(67) can pay for, or its power booked directly ([`Self::book`]); the limits'
    /// torque `Δτ` (stage 5 B) booked by the power it delivers to the arm, `q̇ᵀΔτ` (paid when
    /// positive, credited like the damper's when negative: a braking row takes energy out of the
    /// joint it brakes); the tank updated, `α` (53) and the Lyapunov function (52) with `K` and
    /// with `K'`.
    fn booking(&mut self) {
        let st = &self.state;
        let (dxi, xid) = (st.dxi, st.xid);
        // The paper's correction Δu_A, explained by (51); the limits' torque Δτ booked by the
        // power it delivers to the arm, q̇ᵀΔτ (`docs/math.md`, "Joint limits in the QP").
        let du = st.u_a - st.kd;
        let p_limits: f64 = (0..N).map(|j| self.data.qd[j] * st.dtau[j]).sum();
        // The null-space torque's power (0 for six joints).
        let p_ns = st.p_ns;
        let e = xid - st.xid_ref;
        let mut flags = st.rec.flags;
        let b = self.book(&du, &dxi, &e, p_limits + p_ns, &mut flags);
        self.tank.commit(&b.update);
        self.k_prime_prev = b.k_prime;
        let (dk, dd) = (b.k_prime - self.k, b.d_prime - self.d);
        let mxi = self.data.mxi;
        let rec = &mut self.state.rec;
        rec.flags = flags;
        rec.decomposition_residual = (dk * dxi - dd * e - du).norm();
        rec.lyapunov_v = lyapunov(&xid, &dxi, &mxi, &self.k, b.alpha);
        rec.lyapunov_h = lyapunov(&xid, &dxi, &mxi, &b.k_prime, b.alpha);
        rec.k_prime = b.k_prime;
        rec.d_prime = b.d_prime;
        rec.stiffness_share = b.share;
        rec.tank_energy = self.tank.energy();
        rec.tank_phi = b.update.phi;
        rec.tank_sigma = b.update.sigma;
        rec.p_d = b.update.p_d;
        rec.p_k = b.update.p_k;
        // The tank booked P_u + q̇ᵀΔτ + P_ns together; the record keeps them apart.
        rec.p_u = b.update.p_u - p_limits - p_ns;
        rec.p_limits = p_limits;
        rec.p_nullspace = p_ns;
        rec.tank_balance = b.update.energy;
        rec.alpha = b.alpha;
        rec.alpha_bound = b.alpha_bound;
    }

    /// Stage 7, the command (16): `F = u* − F̂_ext + G_ξ`, `τ = Jᵀ F = Jᵀ(u_A − F̂_ext) + Δτ + G`
    /// (written without `G_ξ = J⁻ᵀG` and with the limits' correction `Δτ` in joint space, so that
    /// it is exact with the damped `J⁻¹` too), and `τ − G(q)`; the status is `Constrained` when
    /// the QP changed `k^d`. A non-finite torque is a fault.
    fn command(&mut self) -> Result<Torque<N>, FaultReason> {
        let st = &mut self.state;
        let g = self.data.gravity;
        let dtau = JointVec::<N>::from_fn(|j, _| st.dtau[j]);
        let tau_ns = JointVec::<N>::from_fn(|j, _| st.tau_ns[j]);
        let tau_ng = self.data.jacobian.tr_mul(&(st.u_a - st.fext_hat)) + dtau + tau_ns;
        let tau = tau_ng + g;
        let constrained = st.du.iter().any(|x| *x != 0.0);
        let rec = &mut st.rec;
        rec.status = if constrained {
            StepStatus::Constrained
        } else {
            StepStatus::Nominal
        };
        rec.rho = st.rho;
        rec.xid = st.xid;
        rec.xid_ref = st.xid_ref;
        rec.dxi = st.dxi;
        rec.fext_hat = st.fext_hat;
        rec.kd = st.kd;
        rec.u = st.u;
        rec.du = st.du;
        rec.u_paper = st.u_a;
        rec.dtau_limits = st.dtau;
        rec.tau_nullspace = st.tau_ns;
        if !tau.iter().all(|x| x.is_finite()) {
            return Err(FaultReason::NonFiniteTorque);
        }
        Ok((tau, tau_ng))
    }

    /// The safe command of a fault: gravity compensation (when `q` is finite) and joint damping
    /// `−d q̇` (when `q̇` is finite); `finish` clamps it to the rate and effort limits.
    fn fault(&mut self, input: &StepInput<N>, reason: FaultReason) -> Command<N> {
        let qd_finite = input.qd.iter().all(|x| x.is_finite());
        let g = if input.q.iter().all(|x| x.is_finite()) {
            if qd_finite {
                // The record keeps where the tool is and each obstacle's barrier value, so that
                // a log shows what happened while the fault command (no barrier) was sent. The
                // velocity pass includes the forward kinematics that gravity needs.
                forward_kinematics_velocity(&self.model, &mut self.data, &input.q, &input.qd);
                self.record_barriers();
            } else {
                forward_kinematics(&self.model, &mut self.data, &input.q);
            }
            gravity(&self.model, &mut self.data);
            self.data.gravity
        } else {
            JointVec::zeros()
        };
        let g = if g.iter().all(|x| x.is_finite()) {
            g
        } else {
            JointVec::zeros()
        };
        // Damping only for a speed an arm can have (a huge one would overflow), each joint's
        // command within its effort limit.
        let vmax = self.model.limits().velocity;
        let eff = self.model.limits().effort;
        let damp = JointVec::<N>::from_fn(|j, _| {
            let v = input.qd[j];
            if v.abs() <= MAX_SPEED_FACTOR * vmax[j] {
                let lim = if eff[j].is_finite() { eff[j] } else { f64::MAX };
                (g[j] - v * self.settings.fault_damping).clamp(-lim, lim) - g[j]
            } else {
                0.0
            }
        });
        self.state.rec.status = StepStatus::Fault(reason);
        self.state.rec.tank_energy = self.tank.energy();
        self.state.rec.tank_balance = self.tank.energy();
        self.finish(input, g + damp, damp)
    }

    /// The tool position and, per obstacle, `h` (31), the distance and the margin of the point
    /// (the tool or a protected sphere) with the smallest `h`, in `self.data` (forward
    /// kinematics with velocity done), with the boundary and unsafe flags: the part of stage 4
    /// that a fault record keeps (no rows are built).
    fn record_barriers(&mut self) {
        let a_br = self.settings.a_br;
        let rho = self.data.o_t_ee.translation.vector;
        let v = self.data.tool_velocity.fixed_rows::<3>(0).into_owned();
        // Each protected sphere's centre and velocity (no Jacobian is needed here, but
        // `point_kinematics` is the one definition of the point).
        let mut points = [(rho, v, 0.0); MAX_PROTECTED + 1];
        for (k, p) in self.protected.iter().enumerate() {
            let pk = point_kinematics(&self.model, &self.data, &p.frame, &p.offset);
            points[k + 1] = (
                pk.position,
                pk.velocity.fixed_rows::<3>(0).into_owned(),
                p.radius,
            );
        }
        let np = 1 + self.protected.len();
        let rec = &mut self.state.rec;
        rec.rho = rho;
        rec.obstacles = self.obstacles.len();
        for (i, o) in self.obstacles.iter().enumerate() {
            let mut best = f64::INFINITY;
            for (point, (p, pv, radius)) in points.iter().take(np).enumerate() {
                let v = pv - self.obstacle_velocity[i];
                let (h, d, s) = match (o, point) {
                    (Obstacle::Sphere(sp), 0) => barrier_values(sp, a_br, p, &v),
                    (other, _) => shape_values(other, *radius, a_br, p, &v),
                };
                if h < best {
                    best = h;
                    rec.h[i] = h;
                    rec.distance[i] = d;
                    rec.margin[i] = s;
                    rec.closest_point[i] = point as u8;
                }
                if s <= 0.0 {
                    rec.flags.insert(StepFlag::AtBoundary);
                }
                if h < 0.0 {
                    rec.flags.insert(StepFlag::Unsafe);
                }
            }
        }
    }

    /// The end of every step: the last net (the command without gravity clamped to the
    /// intersection of the torque-rate interval around the previous one and the effort limits;
    /// where they are disjoint, to the rate interval, or in a fault to the effort limits; a
    /// change beyond rounding is flagged `torque_clamped`), the
    /// rate and effort flags, and what the next step compares with.
    fn finish(
        &mut self,
        input: &StepInput<N>,
        tau: JointVec<N>,
        tau_ng: JointVec<N>,
    ) -> Command<N> {
        let s = &self.settings;
        let dt = s.dt;
        let g = tau - tau_ng;
        let eff = self.model.limits().effort;
        let mut out = tau_ng;
        // Without the limit rows (the paper's QP) the command is only flagged, never clamped.
        if self.limits.is_some() {
            let (eff_in, r) = self.shrunk_limits();
            // In a fault the effort interval wins: the fault command must stay within it.
            let fault = matches!(self.state.rec.status, StepStatus::Fault(_));
            for j in 0..N {
                let rate = self.prev_tau_ng.map(|p| (p[j] - r, p[j] + r));
                let (lo, hi) = command_interval((-eff_in[j] - g[j], eff_in[j] - g[j]), rate, fault);
                if lo <= hi {
                    out[j] = out[j].clamp(lo, hi);
                }
            }
        }
        let rec = &mut self.state.rec;
        // The QP's hard rows hold to its feasibility tolerance (~1e-12 relative): a clamp
        // larger than 1e-9 Nm is the net at work.
        if (out - tau_ng).amax() > 1e-9 {
            rec.flags.insert(StepFlag::TorqueClamped);
        }
        let tau_ng = out;
        let tau = tau_ng + g;
        if let Some(prev) = self.prev_tau_ng {
            rec.max_torque_rate = (tau_ng - prev).amax() / dt;
            if rec.max_torque_rate > s.torque_rate_limit {
                rec.flags.insert(StepFlag::TorqueRateLimit);
            }
        }
        if (0..N).any(|i| tau[i].abs() > eff[i]) {
            rec.flags.insert(StepFlag::EffortLimit);
        }
        self.prev_tau_ng = Some(tau_ng);
        self.prev_time = Some(input.time);
        Command {
            tau,
            tau_without_gravity: tau_ng,
            record: self.state.rec,
            timing: self.timing,
        }
    }

    /// Books `Δu` with the tank (`docs/math.md`, "Passivity by ports"), in this order:
    /// 1. the largest share `θ` of `Δu` explained by stiffness such that `K', D' ≻ 0` and
    ///    `T ≥ δ` (`θ = 1` whenever the tank can pay; lowered by bisection (65)–(67) otherwise,
    ///    `damping_increased`), paying `P_K` (59) and credited `P_D` (58) of `D'` on `e`;
    /// 2. when no such split exists: `K' = K`, `D' = D` and the correction's port power
    ///    `P_u = eᵀ Δu` paid directly (`decomposition_failed`, passive);
    /// 3. when the tank cannot pay that either: `tank_limit`, the cheaper of the two bookings
    ///    with the tank held at `δ` (passivity not certified for the step).
    ///
    /// `p_extra` (W), the power of the limits' correction and of the null-space torque, is
    /// added to what every candidate pays.
    fn book(
        &self,
        du: &Vec6,
        dxi: &Vec6,
        e: &Vec6,
        p_extra: f64,
        flags: &mut StepFlags,
    ) -> Booking {
        let s = &self.settings;
        let force_only = is_force_only(du);
        let mxi = self.data.mxi;
        let ndxi = dxi.norm();
        // ΔD may add at most `max_damping_factor` times the largest nominal damping.
        let max_dd = s.max_damping_factor * s.damping.iter().copied().fold(0.0, f64::max);
        let booking = |k_prime: Mat6, d_prime: Mat6, p_u: f64, share: f64| -> Booking {
            let alpha = choose_alpha(&k_prime, &d_prime, &mxi, self.k_c, ndxi, s.alpha_fraction);
            let p_d = dissipated_power(e, &d_prime);
            let p_k = stiffness_power(dxi, &k_prime, &self.k_prime_prev, s.dt);
            Booking {
                k_prime,
                d_prime,
                alpha,
                alpha_bound: alpha / s.alpha_fraction,
                update: self.tank.predict(p_d, p_k, p_u + p_extra, s.dt),
                share,
            }
        };
        let eval = |theta: f64| -> Option<Booking> {
            let dk = if theta > 0.0 {
                stiffness_variation(&(du * theta), dxi, &self.k, force_only)?.0
            } else {
                Mat6::zeros()
            };
            let dd = if theta < 1.0 {
                damping_variation(&(du * (1.0 - theta)), e, force_only, max_dd)?
            } else {
                Mat6::zeros()
            };
            Some(booking(self.k + dk, self.d + dd, 0.0, theta))
        };
        let full = eval(1.0);
        if let Some(b) = full.filter(|b| self.tank.admits(&b.update)) {
            return b;
        }
        if let Some(b0) = eval(0.0).filter(|b| self.tank.admits(&b.update)) {
            // (65)–(67): more damping, less stiffness, until the tank holds.
            let (mut lo, mut hi, mut best) = (0.0, 1.0, b0);
            for _ in 0..24 {
                let mid = 0.5 * (lo + hi);
                match eval(mid).filter(|b| self.tank.admits(&b.update)) {
                    Some(b) => {
                        lo = mid;
                        best = b;
                    }
                    None => hi = mid,
                }
            }
            flags.insert(StepFlag::DampingIncreased);
            return best;
        }
        // No payable split: the nominal impedance plus Δu as a force whose power through the
        // impedance's port is paid as it flows.
        let direct = booking(self.k, self.d, correction_power(e, du), 1.0);
        if self.tank.admits(&direct.update) {
            flags.insert(StepFlag::DecompositionFailed);
            return direct;
        }
        flags.insert(StepFlag::TankLimit);
        // Neither can be paid: the one that needs less of the missing energy (the tank is held
        // at δ by `Tank::commit`).
        match full {
            Some(b) if b.update.energy > direct.update.energy => b,
            _ => {
                flags.insert(StepFlag::DecompositionFailed);
                direct
            }
        }
    }
}

/// The tare of the external-torque estimate (`Settings::tare_time`): the first `n` finite
/// estimates are kept (in storage allocated by [`Controller::new`]), then each joint's median is
/// the offset if every one lies within `external_torque_error`. The median, not the mean: an
/// impulse shorter than half the window does not move it.
#[derive(Clone, Debug)]
struct Tare<const N: usize> {
    /// Estimates to collect (0: off).
    n: usize,
    samples: Vec<JointVec<N>>,
    scratch: Vec<f64>,
    bound: [f64; MAX_JOINTS],
    done: bool,
    /// Subtracted from every estimate (zero until a tare is applied).
    offset: JointVec<N>,
}

impl<const N: usize> Tare<N> {
    fn new(s: &Settings) -> Self {
        let n = if s.tare_time > 0.0 {
            ((s.tare_time / s.dt).round() as usize).clamp(1, crate::settings::MAX_TARE_STEPS)
        } else {
            0
        };
        Tare {
            n,
            samples: Vec::with_capacity(n),
            scratch: Vec::with_capacity(n),
            bound: s.external_torque_error.values(),
            done: n == 0,
            offset: JointVec::zeros(),
        }
    }

    /// Takes a finite estimate; at the last one of the window, sets the offset or rejects it
    /// and returns the flag to raise. Allocates nothing (the storage has its capacity).
    fn push(&mut self, raw: &JointVec<N>) -> Option<StepFlag> {
        if self.done {
            return None;
        }
        self.samples.push(*raw);
        if self.samples.len() < self.n {
            return None;
        }
        self.done = true;
        let mut median = JointVec::<N>::zeros();
        for j in 0..N {
            self.scratch.clear();
            self.scratch.extend(self.samples.iter().map(|x| x[j]));
            let k = self.scratch.len() / 2;
            let (_, hi, _) = self.scratch.select_nth_unstable_by(k, f64::total_cmp);
            let hi = *hi;
            median[j] = if self.scratch.len().is_multiple_of(2) {
                let lo = self.scratch[..k]
                    .iter()
                    .fold(f64::NEG_INFINITY, |m, x| m.max(*x));
                0.5 * (lo + hi)
            } else {
                hi
            };
        }
        if (0..N).all(|j| median[j].abs() <= self.bound[j]) {
            self.offset = median;
            Some(StepFlag::TareApplied)
        } else {
            Some(StepFlag::TareRejected)
        }
    }
}
