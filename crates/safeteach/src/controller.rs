//! The 1 ms step of the safety-filtered compliance controller (Sec. III), in the order of
//! its stages: dynamics → pose error → nominal impedance (22) → barrier rows (42)–(44)
//! → QP (47) → compliance variation (48)–(51) and tank (57)–(67) → joint torque (16).

use crate::barrier::sphere::{sphere_row, BarrierState};
use crate::lyapunov::{choose_alpha, estimate_k_c, lyapunov};
use crate::pose_error::pose_error;
use crate::qp::{QpStatus, QpWorkspace};
use crate::settings::{DynamicsForm, Obstacle, Settings};
use crate::status::{FaultReason, QpRecord, StepFlag, StepFlags, StepStatus};
use crate::tank::{dissipated_power, stiffness_power, Tank, TankUpdate};
use crate::variation::{damping_variation, is_force_only, stiffness_variation};
use crate::ControllerError;
use nalgebra::{Matrix3, SMatrix, UnitQuaternion, Vector3};
use safeteach_dynamics::algorithm::operational_space::ILL_CONDITIONED;
use safeteach_dynamics::{
    compute_all_terms, compute_control_terms, forward_kinematics, gravity, Data, JointVec, Mat6,
    Model, Vec6,
};

/// Most obstacles one controller handles (the record has a slot for each).
pub const MAX_OBSTACLES: usize = 8;
/// Row capacity of the QP (obstacles now; torque limits later).
pub const QP_CAPACITY: usize = 16;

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
    /// Residual `‖ΔK Δξ − ΔD ξ̇ − Δu‖` of (51) (N).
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
    /// QP outcome.
    pub qp: QpRecord,
    /// Tank energy `T` after the step (J).
    pub tank_energy: f64,
    /// `φ`, `σ`.
    pub tank_phi: f64,
    /// `σ`.
    pub tank_sigma: f64,
    /// `P_D` (58) (W).
    pub p_d: f64,
    /// `P_K` (59) (W).
    pub p_k: f64,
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
    /// Largest `|τᵢ − τᵢ,prev| / dt` (Nm/s), 0 on the first step.
    pub max_torque_rate: f64,
}

impl StepRecord {
    fn empty(time: f64) -> Self {
        let z = Vec6::zeros();
        Self {
            time,
            status: StepStatus::Nominal,
            flags: StepFlags::default(),
            rho: Vector3::zeros(),
            xid: z,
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
            alpha: 0.0,
            alpha_bound: 0.0,
            lyapunov_v: 0.0,
            lyapunov_h: 0.0,
            jacobian_condition: 0.0,
            max_torque_rate: 0.0,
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

/// One candidate split of `Δu` into `ΔK Δξ − ΔD ξ̇`, with what the tank would do with it.
#[derive(Clone, Copy)]
struct Booking {
    k_prime: Mat6,
    d_prime: Mat6,
    alpha: f64,
    alpha_bound: f64,
    update: TankUpdate,
    share: f64,
}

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
    qp: QpWorkspace<6, QP_CAPACITY>,
    rows_a: [Vec6; QP_CAPACITY],
    rows_b: [f64; QP_CAPACITY],
    tank: Tank,
    k_prime_prev: Mat6,
    k_c: f64,
    prev_tau: Option<JointVec<N>>,
    prev_time: Option<f64>,
    unsafe_since_start: bool,
    timing: StepTiming,
}

impl<const N: usize> Controller<N> {
    /// Builds a controller. Validates the settings and obstacles; estimates `k_C` if not given.
    pub fn new(
        model: Model<N>,
        settings: Settings,
        obstacles: &[Obstacle],
    ) -> Result<Self, ControllerError> {
        if N != 6 {
            return Err(ControllerError::UnsupportedDof { dof: N });
        }
        settings.validate()?;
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
        Ok(Self {
            data: Data::new(&model),
            model,
            tank: Tank::new(&settings.tank),
            settings,
            k,
            d,
            obstacles: obstacles.to_vec(),
            qp: QpWorkspace::new(),
            rows_a: [Vec6::zeros(); QP_CAPACITY],
            rows_b: [0.0; QP_CAPACITY],
            k_prime_prev: k,
            k_c,
            prev_tau: None,
            prev_time: None,
            unsafe_since_start: true,
            timing: StepTiming::default(),
        })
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

    fn input_finite(input: &StepInput<N>) -> bool {
        let ext = match &input.external {
            ExternalEstimate::JointTorque(t) => t.iter().all(|x| x.is_finite()),
            ExternalEstimate::Wrench(w) => w.iter().all(|x| x.is_finite()),
        };
        let r = &input.reference;
        input.time.is_finite()
            && input.q.iter().all(|x| x.is_finite())
            && input.qd.iter().all(|x| x.is_finite())
            && ext
            && r.position.iter().all(|x| x.is_finite())
            && r.orientation.coords.iter().all(|x| x.is_finite())
            && (r.orientation.norm() - 1.0).abs() < 1e-6
            && r.twist.iter().all(|x| x.is_finite())
    }

    /// The safe command of a fault: gravity compensation (when `q` is finite) and joint damping
    /// `−d q̇` (when `q̇` is finite), each joint clamped to its effort limit.
    fn fault(
        &mut self,
        input: &StepInput<N>,
        reason: FaultReason,
        mut rec: StepRecord,
    ) -> Command<N> {
        let g = if input.q.iter().all(|x| x.is_finite()) {
            forward_kinematics(&self.model, &mut self.data, &input.q);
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
        let damp = if input.qd.iter().all(|x| x.is_finite()) {
            -input.qd * self.settings.fault_damping
        } else {
            JointVec::zeros()
        };
        let eff = self.model.limits().effort;
        let tau = JointVec::<N>::from_fn(|i, _| {
            let lim = if eff[i].is_finite() { eff[i] } else { f64::MAX };
            (g[i] + damp[i]).clamp(-lim, lim)
        });
        rec.status = StepStatus::Fault(reason);
        rec.tank_energy = self.tank.energy();
        self.finish(input, tau, tau - g, rec)
    }

    fn finish(
        &mut self,
        input: &StepInput<N>,
        tau: JointVec<N>,
        tau_ng: JointVec<N>,
        mut rec: StepRecord,
    ) -> Command<N> {
        let dt = self.settings.dt;
        if let Some(prev) = self.prev_tau {
            rec.max_torque_rate = (tau - prev).amax() / dt;
            if rec.max_torque_rate > self.settings.torque_rate_limit {
                rec.flags.insert(StepFlag::TorqueRateLimit);
            }
        }
        let eff = self.model.limits().effort;
        if (0..N).any(|i| tau[i].abs() > eff[i]) {
            rec.flags.insert(StepFlag::EffortLimit);
        }
        self.prev_tau = Some(tau);
        self.prev_time = Some(input.time);
        Command {
            tau,
            tau_without_gravity: tau_ng,
            record: rec,
            timing: self.timing,
        }
    }

    /// Splits `Δu` into stiffness and damping variations and books the tank: the largest share
    /// `θ` of `Δu` explained by stiffness such that `K', D' ≻ 0` and `T ≥ δ`.
    fn book(&self, du: &Vec6, dxi: &Vec6, xid: &Vec6, flags: &mut StepFlags) -> Booking {
        let s = &self.settings;
        let force_only = is_force_only(du);
        let mxi = self.data.mxi;
        let ndxi = dxi.norm();
        // ΔD may add at most `max_damping_factor` times the largest nominal damping.
        let max_dd = s.max_damping_factor * s.damping.iter().copied().fold(0.0, f64::max);
        let eval = |theta: f64| -> Option<Booking> {
            let dk = if theta > 0.0 {
                stiffness_variation(&(du * theta), dxi, &self.k, force_only)?.0
            } else {
                Mat6::zeros()
            };
            let dd = if theta < 1.0 {
                damping_variation(&(du * (1.0 - theta)), xid, force_only, max_dd)?
            } else {
                Mat6::zeros()
            };
            let k_prime = self.k + dk;
            let d_prime = self.d + dd;
            let alpha = choose_alpha(&k_prime, &d_prime, &mxi, self.k_c, ndxi, s.alpha_fraction);
            let p_d = dissipated_power(xid, dxi, alpha, &d_prime);
            let p_k = stiffness_power(dxi, &k_prime, &self.k_prime_prev, s.dt);
            let update = self.tank.predict(p_d, p_k, s.dt);
            Some(Booking {
                k_prime,
                d_prime,
                alpha,
                alpha_bound: alpha / s.alpha_fraction,
                update,
                share: theta,
            })
        };
        let full = eval(1.0);
        if let Some(b) = full {
            if self.tank.admits(&b.update) {
                return b;
            }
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
        if let Some(mut b) = full {
            // Stiffness explains Δu but the tank cannot pay and damping cannot help.
            flags.insert(StepFlag::TankLimit);
            b.update.energy = b.update.energy.max(self.tank.lower_bound());
            return b;
        }
        flags.insert(StepFlag::DecompositionFailed);
        let k_prime = self.k;
        let alpha = choose_alpha(&k_prime, &self.d, &mxi, self.k_c, ndxi, s.alpha_fraction);
        let p_d = dissipated_power(xid, dxi, alpha, &self.d);
        let p_k = stiffness_power(dxi, &k_prime, &self.k_prime_prev, s.dt);
        let mut update = self.tank.predict(p_d, p_k, s.dt);
        update.energy = update.energy.max(self.tank.lower_bound());
        Booking {
            k_prime,
            d_prime: self.d,
            alpha,
            alpha_bound: alpha / s.alpha_fraction,
            update,
            share: 1.0,
        }
    }

    /// One control step. Allocates nothing; never panics; the torque is always finite.
    pub fn step(&mut self, input: &StepInput<N>) -> Command<N> {
        let mut rec = StepRecord::empty(input.time);
        self.timing = StepTiming::default();
        let s = &self.settings;
        let dt = s.dt;
        match self.prev_time {
            Some(t0) if ((input.time - t0) - dt).abs() <= 0.5 * dt => {}
            Some(_) => rec.flags.insert(StepFlag::TimeIrregular),
            None => {}
        }
        if !Self::input_finite(input) {
            return self.fault(input, FaultReason::NonFiniteInput, rec);
        }
        if !self.model.within_limits(&input.q, s.position_limit_margin) {
            return self.fault(input, FaultReason::OutsideJointLimits, rec);
        }
        let vmax = self.model.limits().velocity;
        if (0..N).any(|i| input.qd[i].abs() > s.max_velocity_factor * vmax[i]) {
            return self.fault(input, FaultReason::ImplausibleInput, rec);
        }
        // 1. Kinematics and dynamics.
        let form = s.form;
        let os = if form == DynamicsForm::Paper {
            compute_all_terms(&self.model, &mut self.data, &input.q, &input.qd)
        } else {
            compute_control_terms(&self.model, &mut self.data, &input.q, &input.qd)
        };
        if !self.data.mass_chol_ok {
            return self.fault(input, FaultReason::MassMatrix, rec);
        }
        rec.jacobian_condition = self.data.jacobian_condition;
        if !os.is_valid() || self.data.jacobian_condition > self.settings.max_jacobian_condition {
            return self.fault(input, FaultReason::SingularJacobian, rec);
        }
        if self.data.jacobian_condition
            > ILL_CONDITIONED.min(self.settings.max_jacobian_condition) * 0.1
        {
            rec.flags.insert(StepFlag::IllConditioned);
        }
        let d = &self.data;
        let xid = d.tool_velocity;
        let fext_hat = match &input.external {
            ExternalEstimate::JointTorque(t) => d.jacobian_inverse.tr_mul(t),
            ExternalEstimate::Wrench(w) => *w,
        };
        let ext_tau = d.jacobian.tr_mul(&fext_hat);
        let eff = self.model.limits().effort;
        let r = &input.reference;
        let (lin_ref, ang_ref) = (
            r.twist.fixed_rows::<3>(0).norm(),
            r.twist.fixed_rows::<3>(3).norm(),
        );
        if (0..N).any(|i| ext_tau[i].abs() > s.max_external_factor * eff[i])
            || (r.position - d.o_t_ee.translation.vector).norm() > s.max_reference_distance
            || lin_ref > s.max_reference_speed[0]
            || ang_ref > s.max_reference_speed[1]
        {
            return self.fault(input, FaultReason::ImplausibleInput, rec);
        }
        // 2. Pose error.
        let rho = d.o_t_ee.translation.vector;
        let rot = UnitQuaternion::from_rotation_matrix(&d.o_t_ee.rotation);
        let dxi = pose_error(&r.position, &r.orientation, &rho, &rot);
        // 3. Nominal impedance (22): k^d = K Δξ − D (ξ̇ − ξ̇_d) + F̂_ext.
        let kd = self.k * dxi - self.d * (xid - r.twist) + fext_hat;
        // 4. Barrier rows (42)–(44).
        let v = Vector3::new(xid[0], xid[1], xid[2]);
        let phi_v = if form == DynamicsForm::Paper {
            let prod = d.mxi_inv * d.cxi;
            let phi: Matrix3<f64> = prod.fixed_view::<3, 3>(0, 0).into();
            phi * v
        } else {
            Vector3::zeros()
        };
        let (w, c) = if form == DynamicsForm::Kinematic {
            // A point mass: v̇ = f / m_k, nothing else.
            let inv_m = 1.0 / s.kinematic_mass;
            (
                SMatrix::<f64, 3, 6>::from_fn(|i, j| if i == j { inv_m } else { 0.0 }),
                Vector3::zeros(),
            )
        } else {
            let c = Vector3::new(
                d.mxi_inv_cxi_xid[0],
                d.mxi_inv_cxi_xid[1],
                d.mxi_inv_cxi_xid[2],
            );
            (SMatrix::<f64, 3, 6>::from_fn(|i, j| d.mxi_inv[(i, j)]), c)
        };
        let st = BarrierState {
            rho,
            v,
            w,
            c,
            phi_v,
            kd,
        };
        let m = self.obstacles.len();
        rec.obstacles = m;
        for (i, o) in self.obstacles.iter().enumerate() {
            let row = match o {
                Obstacle::Sphere(sp) => sphere_row(sp, s.a_br, s.gamma, s.z, form, &st),
            };
            self.rows_a[i] = row.a;
            self.rows_b[i] = row.b;
            rec.h[i] = row.h;
            rec.distance[i] = row.distance;
            rec.margin[i] = row.margin;
            rec.a_cbf[i] = row.a;
            rec.b_cbf[i] = row.b;
            if row.at_boundary {
                rec.flags.insert(StepFlag::AtBoundary);
            }
            if row.h < 0.0 {
                rec.flags.insert(StepFlag::Unsafe);
            }
        }
        if self.unsafe_since_start && rec.flags.contains(StepFlag::Unsafe) {
            rec.flags.insert(StepFlag::StartedUnsafe);
        } else {
            self.unsafe_since_start = false;
        }
        // 5. The QP (47): min ½‖u − k^d‖² s.t. A u ≤ b.
        let clock = std::time::Instant::now();
        let sol = self
            .qp
            .solve_warm(&kd, &self.rows_a[..m], &self.rows_b[..m]);
        self.timing.qp_ns = clock.elapsed().as_nanos().min(u32::MAX as u128) as u32;
        let kkt = sol
            .residuals
            .stationarity
            .max(sol.residuals.primal)
            .max(sol.residuals.complementarity);
        rec.qp = QpRecord {
            status: sol.status,
            rows: m,
            active: sol.active.as_slice().len(),
            iterations: sol.iterations,
            kkt,
        };
        for &i in sol.active.as_slice() {
            if i < MAX_OBSTACLES {
                rec.row_active[i] = true;
            }
        }
        let u = match sol.status {
            QpStatus::Solved => sol.u,
            QpStatus::Infeasible => {
                // Enforce the most critical constraint alone (its row is never infeasible: a
                // sphere's row is non-zero away from the centre).
                rec.flags.insert(StepFlag::QpInfeasible);
                let worst = (0..m)
                    .min_by(|&a, &b| rec.h[a].total_cmp(&rec.h[b]))
                    .unwrap_or(0);
                let (a, b) = (self.rows_a[worst], self.rows_b[worst]);
                let viol = a.dot(&kd) - b;
                let an = a.norm_squared();
                if viol > 0.0 && an > 0.0 {
                    rec.row_active[worst] = true;
                    kd - a * (viol / an)
                } else {
                    kd
                }
            }
            QpStatus::InvalidInput | QpStatus::MaxIterations => {
                return self.fault(input, FaultReason::Qp, rec)
            }
        };
        let du = u - kd;
        let constrained = du.iter().any(|x| *x != 0.0);
        // 6.–7. Compliance variation and tank.
        let b = self.book(&du, &dxi, &xid, &mut rec.flags);
        self.tank.commit(&b.update);
        self.k_prime_prev = b.k_prime;
        let (dk, dd) = (b.k_prime - self.k, b.d_prime - self.d);
        rec.decomposition_residual = (dk * dxi - dd * xid - du).norm();
        let mxi = self.data.mxi;
        rec.lyapunov_v = lyapunov(&xid, &dxi, &mxi, &self.k, b.alpha);
        rec.lyapunov_h = lyapunov(&xid, &dxi, &mxi, &b.k_prime, b.alpha);
        // 8. Output: F = u* − F̂_ext + G_ξ (16), τ = Jᵀ F.
        let f = u - fext_hat + self.data.gxi;
        let tau = self.data.jacobian.tr_mul(&f);
        let g = self.data.gravity;
        rec.status = if constrained {
            StepStatus::Constrained
        } else {
            StepStatus::Nominal
        };
        rec.rho = rho;
        rec.xid = xid;
        rec.dxi = dxi;
        rec.fext_hat = fext_hat;
        rec.kd = kd;
        rec.u = u;
        rec.du = du;
        rec.k_prime = b.k_prime;
        rec.d_prime = b.d_prime;
        rec.stiffness_share = b.share;
        rec.tank_energy = self.tank.energy();
        rec.tank_phi = b.update.phi;
        rec.tank_sigma = b.update.sigma;
        rec.p_d = b.update.p_d;
        rec.p_k = b.update.p_k;
        rec.alpha = b.alpha;
        rec.alpha_bound = b.alpha_bound;
        if !tau.iter().all(|x| x.is_finite()) {
            return self.fault(input, FaultReason::NonFiniteTorque, rec);
        }
        self.finish(input, tau, tau - g, rec)
    }
}
