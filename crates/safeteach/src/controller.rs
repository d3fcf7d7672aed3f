//! The 1 ms step of the safety-filtered compliance controller (Sec. III) as a sequence of named
//! stages, each a method below that reads the previous stages' results from the controller's
//! per-step state (`StepState`) and writes its own:
//!
//! 1. `checks`: time stamp, finite input, joint limits, joint speeds;
//! 2. `dynamics`: kinematics and the operational-space dynamics (11)–(19) at `(q, q̇)`, the
//!    estimate `F̂_ext`, and the plausibility of the estimate and the reference;
//! 3. `impedance`: pose error and the nominal impedance `k^d` (20)–(22);
//! 4. `rows`: one barrier row (42)–(44) per obstacle, in the chosen dynamics form;
//! 5. `qp`: the projection QP (45)–(47), and its fallback when the rows contradict each other;
//! 6. `booking`: the compliance variation (48)–(51) booked with the tank (57)–(67) by the ports
//!    of the impedance (the correction's power booked directly when no variation can be paid),
//!    `α` and the Lyapunov function (52)–(54);
//! 7. `command`: the joint torque (16).
//!
//! A stage that fails returns a [`FaultReason`] and the step sends the safe command instead
//! (`fault`); either way `finish` adds the torque-rate and effort-limit flags.

use crate::barrier::robust::tighten;
use crate::barrier::sphere::{barrier_values, sphere_row};
use crate::barrier::BarrierState;
use crate::lyapunov::{choose_alpha, estimate_k_c, lyapunov};
use crate::pose_error::pose_error;
use crate::qp::{QpStatus, QpWorkspace};
use crate::settings::{DynamicsForm, Obstacle, Settings};
use crate::status::{FaultReason, QpRecord, StepFlag, StepFlags, StepStatus};
use crate::step_io::{Command, ExternalEstimate, StepInput, StepRecord, StepTiming};
use crate::tank::{correction_power, dissipated_power, stiffness_power, Tank, TankUpdate};
use crate::variation::{damping_variation, is_force_only, stiffness_variation};
use crate::ControllerError;
use nalgebra::{UnitQuaternion, Vector3};
use safeteach_dynamics::algorithm::operational_space::ILL_CONDITIONED;
use safeteach_dynamics::{
    compute_all_terms, compute_control_terms, forward_kinematics, forward_kinematics_velocity,
    gravity, Data, JointVec, Mat6, Model, Vec6,
};

/// Most obstacles one controller handles (the record has a slot for each).
pub const MAX_OBSTACLES: usize = 8;
/// Row capacity of the QP (obstacles now; torque limits later).
pub const QP_CAPACITY: usize = 16;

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
    /// Pose error `Δξ` `[m; rad]`.
    dxi: Vec6,
    /// Nominal control `k^d` (22) `[N; Nm]`.
    kd: Vec6,
    /// QP solution `u*` `[N; Nm]`.
    u: Vec6,
    /// Correction `Δu = u* − k^d` `[N; Nm]`.
    du: Vec6,
}

impl StepState {
    fn new(time: f64) -> Self {
        let z = Vec6::zeros();
        Self {
            rec: StepRecord::empty(time),
            rho: Vector3::zeros(),
            xid: z,
            xid_ref: z,
            fext_hat: z,
            dxi: z,
            kd: z,
            u: z,
            du: z,
        }
    }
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
    qp: QpWorkspace<6, QP_CAPACITY>,
    rows_a: [Vec6; QP_CAPACITY],
    rows_b: [f64; QP_CAPACITY],
    /// `δ_j` of `external_torque_error`, per joint (Nm).
    torque_error: [f64; 6],
    tank: Tank,
    k_prime_prev: Mat6,
    k_c: f64,
    prev_tau: Option<JointVec<N>>,
    prev_time: Option<f64>,
    unsafe_since_start: bool,
    /// The current step's stage results.
    state: StepState,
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
            torque_error: settings.external_torque_error.values(),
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
            state: StepState::new(0.0),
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

    /// Whether every number of the input is finite and the reference orientation a unit
    /// quaternion.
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

    /// One control step: the stages in order, the first failing one sending the safe command
    /// instead. Allocates nothing; never panics; the torque is always finite.
    pub fn step(&mut self, input: &StepInput<N>) -> Command<N> {
        self.state = StepState::new(input.time);
        self.timing = StepTiming::default();
        let torque = self
            .checks(input)
            .and_then(|()| self.dynamics(input))
            .map(|()| self.impedance(input))
            .map(|()| self.rows())
            .and_then(|()| self.qp())
            .map(|()| self.booking())
            .and_then(|()| self.command());
        match torque {
            Ok((tau, tau_ng)) => self.finish(input, tau, tau_ng),
            Err(reason) => self.fault(input, reason),
        }
    }

    /// Stage 1, checks of the raw input: the time stamp (flag only), finite numbers, the joint
    /// limits and the joint speeds.
    fn checks(&mut self, input: &StepInput<N>) -> Result<(), FaultReason> {
        let s = &self.settings;
        let dt = s.dt;
        let flags = &mut self.state.rec.flags;
        match self.prev_time {
            Some(t0) if ((input.time - t0) - dt).abs() <= 0.5 * dt => {}
            Some(_) => flags.insert(StepFlag::TimeIrregular),
            None => {}
        }
        if !Self::input_finite(input) {
            return Err(FaultReason::NonFiniteInput);
        }
        if !self.model.within_limits(&input.q, s.position_limit_margin) {
            return Err(FaultReason::OutsideJointLimits);
        }
        let vmax = self.model.limits().velocity;
        if (0..N).any(|i| input.qd[i].abs() > s.max_velocity_factor * vmax[i]) {
            return Err(FaultReason::ImplausibleInput);
        }
        Ok(())
    }

    /// Stage 2, kinematics and dynamics: the tool pose and twist, `J`, `M_ξ`, `C_ξ ξ̇`, `G_ξ`
    /// (11)–(19) at `(q, q̇)` (the whole `C_ξ` for the paper form's `Φ` (35)), and
    /// `F̂_ext = J⁻ᵀ τ̂_ext`. Faults when the mass matrix has no Cholesky factor, the Jacobian is
    /// singular or too ill-conditioned, or the estimate or the reference is implausible.
    fn dynamics(&mut self, input: &StepInput<N>) -> Result<(), FaultReason> {
        let s = &self.settings;
        let os = if s.form == DynamicsForm::Paper {
            compute_all_terms(&self.model, &mut self.data, &input.q, &input.qd)
        } else {
            compute_control_terms(&self.model, &mut self.data, &input.q, &input.qd)
        };
        if !self.data.mass_chol_ok {
            return Err(FaultReason::MassMatrix);
        }
        let st = &mut self.state;
        st.rec.jacobian_condition = self.data.jacobian_condition;
        if !os.is_valid() || self.data.jacobian_condition > s.max_jacobian_condition {
            return Err(FaultReason::SingularJacobian);
        }
        if self.data.jacobian_condition > ILL_CONDITIONED.min(s.max_jacobian_condition) * 0.1 {
            st.rec.flags.insert(StepFlag::IllConditioned);
        }
        let d = &self.data;
        st.xid = d.tool_velocity;
        st.rho = d.o_t_ee.translation.vector;
        st.fext_hat = match &input.external {
            ExternalEstimate::JointTorque(t) => d.jacobian_inverse.tr_mul(t),
            ExternalEstimate::Wrench(w) => *w,
        };
        let ext_tau = d.jacobian.tr_mul(&st.fext_hat);
        let eff = self.model.limits().effort;
        let r = &input.reference;
        let (lin_ref, ang_ref) = (
            r.twist.fixed_rows::<3>(0).norm(),
            r.twist.fixed_rows::<3>(3).norm(),
        );
        if (0..N).any(|i| ext_tau[i].abs() > s.max_external_factor * eff[i])
            || (r.position - st.rho).norm() > s.max_reference_distance
            || lin_ref > s.max_reference_speed[0]
            || ang_ref > s.max_reference_speed[1]
        {
            return Err(FaultReason::ImplausibleInput);
        }
        Ok(())
    }

    /// Stage 3, the nominal impedance (22): the pose error `Δξ` (20)–(21) and
    /// `k^d = K Δξ − D (ξ̇ − ξ̇_d) + F̂_ext`.
    fn impedance(&mut self, input: &StepInput<N>) {
        let r = &input.reference;
        let st = &mut self.state;
        let rot = UnitQuaternion::from_rotation_matrix(&self.data.o_t_ee.rotation);
        st.dxi = pose_error(&r.position, &r.orientation, &st.rho, &rot);
        st.xid_ref = r.twist;
        st.kd = self.k * st.dxi - self.d * (st.xid - r.twist) + st.fext_hat;
    }

    /// Stage 4, the barrier rows (42)–(44): one row `a u ≤ b` per obstacle, from the tool
    /// acceleration that the dynamics form predicts ([`BarrierState::new`]), tightened by the
    /// worst case of the declared external-torque error (`barrier/robust.rs`; unchanged when it
    /// is 0); flags the boundary, an unsafe state (`h < 0`) and a start outside the safe set.
    fn rows(&mut self) {
        let s = &self.settings;
        let st = &mut self.state;
        let bs = BarrierState::new(s.form, s.kinematic_mass, &self.data, st.kd);
        let rec = &mut st.rec;
        rec.obstacles = self.obstacles.len();
        for (i, o) in self.obstacles.iter().enumerate() {
            let mut row = match o {
                Obstacle::Sphere(sp) => sphere_row(sp, s.a_br, s.gamma, s.z, s.form, &bs),
            };
            tighten(&mut row, &bs, &self.torque_error);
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
    }

    /// Stage 5, the QP (47): `u* = argmin ½‖u − k^d‖²` s.t. `A u ≤ b` (`Q = I` of (46)), warm
    /// started from the last active set and timed. When the rows contradict each other the most
    /// critical one (smallest `h`) alone is enforced; invalid input or the iteration bound is a
    /// fault.
    fn qp(&mut self) -> Result<(), FaultReason> {
        let st = &mut self.state;
        let rec = &mut st.rec;
        let m = rec.obstacles;
        let kd = st.kd;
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
        st.u = match sol.status {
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
            QpStatus::InvalidInput | QpStatus::MaxIterations => return Err(FaultReason::Qp),
        };
        st.du = st.u - kd;
        Ok(())
    }

    /// Stage 6, booking the correction: `Δu` split into the stiffness and damping variations
    /// `ΔK Δξ − ΔD e = Δu` (48)–(51), `e = ξ̇ − ξ̇_d`, that the tank (57)–(67) can pay for, or its
    /// power booked directly ([`Self::book`]); the tank updated, `α` (53) and the Lyapunov
    /// function (52) with `K` and with `K'`.
    fn booking(&mut self) {
        let (du, dxi, xid) = (self.state.du, self.state.dxi, self.state.xid);
        let e = xid - self.state.xid_ref;
        let mut flags = self.state.rec.flags;
        let b = self.book(&du, &dxi, &e, &mut flags);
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
        rec.p_u = b.update.p_u;
        rec.tank_balance = b.update.energy;
        rec.alpha = b.alpha;
        rec.alpha_bound = b.alpha_bound;
    }

    /// Stage 7, the command (16): `F = u* − F̂_ext + G_ξ`, `τ = Jᵀ F`, and `τ − G(q)`; the status
    /// is `Constrained` when the QP changed `k^d`. A non-finite torque is a fault.
    fn command(&mut self) -> Result<Torque<N>, FaultReason> {
        let st = &mut self.state;
        let f = st.u - st.fext_hat + self.data.gxi;
        let tau = self.data.jacobian.tr_mul(&f);
        let g = self.data.gravity;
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
        if !tau.iter().all(|x| x.is_finite()) {
            return Err(FaultReason::NonFiniteTorque);
        }
        Ok((tau, tau - g))
    }

    /// The safe command of a fault: gravity compensation (when `q` is finite) and joint damping
    /// `−d q̇` (when `q̇` is finite), each joint clamped to its effort limit.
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
        let damp = if qd_finite {
            -input.qd * self.settings.fault_damping
        } else {
            JointVec::zeros()
        };
        let eff = self.model.limits().effort;
        let tau = JointVec::<N>::from_fn(|i, _| {
            let lim = if eff[i].is_finite() { eff[i] } else { f64::MAX };
            (g[i] + damp[i]).clamp(-lim, lim)
        });
        self.state.rec.status = StepStatus::Fault(reason);
        self.state.rec.tank_energy = self.tank.energy();
        self.state.rec.tank_balance = self.tank.energy();
        self.finish(input, tau, tau - g)
    }

    /// The tool position and, per obstacle, `h` (31), the distance and the margin of the tool
    /// in `self.data` (forward kinematics with velocity done), with the boundary and unsafe
    /// flags: the part of stage 4 that a fault record keeps (no rows are built).
    fn record_barriers(&mut self) {
        let a_br = self.settings.a_br;
        let rho = self.data.o_t_ee.translation.vector;
        let v = self.data.tool_velocity.fixed_rows::<3>(0).into_owned();
        let rec = &mut self.state.rec;
        rec.rho = rho;
        rec.obstacles = self.obstacles.len();
        for (i, o) in self.obstacles.iter().enumerate() {
            let (h, d, s) = match o {
                Obstacle::Sphere(sp) => barrier_values(sp, a_br, &rho, &v),
            };
            rec.h[i] = h;
            rec.distance[i] = d;
            rec.margin[i] = s;
            if s <= 0.0 {
                rec.flags.insert(StepFlag::AtBoundary);
            }
            if h < 0.0 {
                rec.flags.insert(StepFlag::Unsafe);
            }
        }
    }

    /// The end of every step: the torque-rate and effort-limit flags, and what the next step
    /// compares with.
    fn finish(
        &mut self,
        input: &StepInput<N>,
        tau: JointVec<N>,
        tau_ng: JointVec<N>,
    ) -> Command<N> {
        let dt = self.settings.dt;
        let rec = &mut self.state.rec;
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
    fn book(&self, du: &Vec6, dxi: &Vec6, e: &Vec6, flags: &mut StepFlags) -> Booking {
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
                update: self.tank.predict(p_d, p_k, p_u, s.dt),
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
