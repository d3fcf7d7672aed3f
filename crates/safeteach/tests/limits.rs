//! The QP's priority levels with every robot limit in it (`docs/math.md`, "Joint limits in the
//! QP"), checked from outside the controller: the commands it sends, the model's own dynamics
//! (`safeteach_dynamics`) and the barrier formulas of `barrier/joint.rs` and (31), written out
//! here again rather than calling the controller's row code.
//!
//! 1. Hard rows (effort, torque rate) hold even where the safety rows cannot, and the step then
//!    says so (`qp_infeasible` with the kind of row relaxed);
//! 2. safety rows (joint position and velocity barriers, obstacle barriers) hold whenever they
//!    are feasible together with the hard rows: closed loops that would cross a joint limit or
//!    enter an obstacle without them, and a property test over random states and limits;
//! 3. tracking: with no row active the command is the nominal impedance itself.

mod common;
use common::*;
use nalgebra::{UnitQuaternion, Vector3};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use safeteach::barrier::joint::JointLimitModel;
use safeteach::barrier::sphere::barrier_value;
use safeteach::*;
use safeteach_dynamics::*;

const DT: f64 = 1e-3;

/// Rounding of a difference or sum of two torques of magnitude `x` (Nm): a few ulps. The
/// controller applies its limits shrunk by 1e-9 relative, far more than this, so a command
/// that holds its limits measures within them to this tolerance.
fn rounding(x: f64) -> f64 {
    4.0 * f64::EPSILON * x.abs().max(1.0)
}

/// Gravity `G(q)` computed by the dynamics crate, independently of the controller.
fn gravity_at(m: &Model<6>, d: &mut Data<6>, q: &JointVec<6>) -> JointVec<6> {
    forward_kinematics(m, d, q);
    gravity(m, d);
    d.gravity
}

/// How the hard rows came out on one command (measured from the commands).
#[derive(Debug, Default, Clone, Copy)]
struct HardCheck {
    /// Joints whose rate and effort intervals are disjoint (the rate wins by design).
    disjoint: usize,
    /// Largest `|Δ(τ − G)|/dt` (Nm/s).
    max_rate: f64,
    /// Largest `|τ_j|/τ_max,j`.
    max_effort_ratio: f64,
}

/// Asserts the hard rows on `cmd` at the joint position `q`, with `prev` the previous command
/// without gravity: `|τ_j| ≤ τ_max,j` and `|τ_ng,j − τ_ng,j,prev| ≤ τ̇_max dt`, both from the
/// command's torques, with `τ − τ_ng` equal to `G(q)` of the dynamics crate. Where the rate
/// interval around `prev` and the effort interval `[−τ_max − G, τ_max − G]` of `τ_ng` do not meet
/// (no torque satisfies both), the documented choice is checked instead: the rate holds and
/// `τ_ng` is the end of the rate interval nearest the effort interval.
fn assert_hard_rows(
    ctrl: &Controller<6>,
    d: &mut Data<6>,
    q: &JointVec<6>,
    prev: Option<&JointVec<6>>,
    cmd: &Command<6>,
    what: &str,
) -> HardCheck {
    let m = ctrl.model();
    let eff = m.limits().effort;
    let r = ctrl.settings().torque_rate_limit * ctrl.settings().dt;
    let g = gravity_at(m, d, q);
    let (tau, ng) = (cmd.tau, cmd.tau_without_gravity);
    let mut out = HardCheck::default();
    for j in 0..6 {
        // τ = τ_ng + G: the rounding of that sum (the controller's G is the same algorithm).
        assert!(
            (tau[j] - ng[j] - g[j]).abs() <= rounding(tau[j].abs() + ng[j].abs()),
            "{what}: τ − τ_ng = {} at joint {j}, G = {}",
            tau[j] - ng[j],
            g[j]
        );
        let disjoint = prev.is_some_and(|p| p[j] - r > eff[j] - g[j] || p[j] + r < -eff[j] - g[j]);
        if let Some(p) = prev {
            let dtau = (ng[j] - p[j]).abs();
            assert!(
                dtau <= r + rounding(ng[j].abs() + p[j].abs()),
                "{what}: joint {j} |Δ(τ − G)|/dt = {} Nm/s > {} Nm/s",
                dtau / DT,
                r / DT
            );
            out.max_rate = out.max_rate.max(dtau / DT);
            if disjoint {
                out.disjoint += 1;
                let end = if p[j] - r > eff[j] - g[j] {
                    p[j] - r
                } else {
                    p[j] + r
                };
                // The end itself, applied shrunk by the controller's 1e-9 relative.
                assert!(
                    (ng[j] - end).abs() <= 1e-9 * r + rounding(end),
                    "{what}: joint {j}: rate and effort disjoint, τ_ng = {} not at {end}",
                    ng[j]
                );
            }
        }
        if !disjoint {
            assert!(
                tau[j].abs() <= eff[j] + rounding(eff[j]),
                "{what}: joint {j} |τ| = {} > {}",
                tau[j].abs(),
                eff[j]
            );
        }
        out.max_effort_ratio = out.max_effort_ratio.max(tau[j].abs() / eff[j]);
    }
    out
}

/// The joint position and velocity barriers of `barrier/joint.rs`, written out from its
/// documentation: the limits of the model moved inwards by `position_margin` (the velocity
/// limits scaled by `1 − velocity_margin`), the braking
/// deceleration `a_j` and ramp time `t_r,j` as the controller derived them.
struct JointBarriers {
    lower: JointVec<6>,
    upper: JointVec<6>,
    vmax: JointVec<6>,
    a: JointVec<6>,
    tr: JointVec<6>,
    gp: f64,
    gv: f64,
}

impl JointBarriers {
    fn of(ctrl: &Controller<6>) -> Self {
        let l = ctrl.model().limits();
        let s = &ctrl.settings().limits;
        let jl = ctrl.joint_limits().expect("limit rows enabled");
        Self {
            lower: l.lower.add_scalar(s.position_margin),
            upper: l.upper.add_scalar(-s.position_margin),
            vmax: l.velocity * (1.0 - s.velocity_margin),
            a: jl.deceleration,
            tr: jl.ramp_time,
            gp: s.position_gamma,
            gv: s.velocity_gamma,
        }
    }

    /// `h = v*(s) − v` with `v*(s) = √(a² t_r² + 2 a s) − a t_r` for `s ≥ 0` and its tangent
    /// `s/t_r − v` beyond the limit, and `dh/ds`.
    fn braking(s: f64, v: f64, a: f64, tr: f64) -> (f64, f64) {
        if s >= 0.0 {
            let root = (a * a * tr * tr + 2.0 * a * s).sqrt();
            (root - a * tr - v, a / root)
        } else {
            (s / tr - v, 1.0 / tr)
        }
    }

    /// `ḣ + γ h` of the four barriers of joint `j` (upper and lower position, upper and lower
    /// velocity) at `(q, q̇, q̈)`, with `ḣ = h'(s) ṡ − v̇`; and the smaller position `h`.
    fn slacks(&self, j: usize, q: f64, qd: f64, qdd: f64) -> ([f64; 4], [f64; 2]) {
        let (a, tr) = (self.a[j], self.tr[j]);
        // Upper: s = q_max − q (ṡ = −q̇), v = q̇ (v̇ = q̈).
        let (hu, du) = Self::braking(self.upper[j] - q, qd, a, tr);
        // Lower: s = q − q_min (ṡ = q̇), v = −q̇ (v̇ = −q̈).
        let (hl, dl) = Self::braking(q - self.lower[j], -qd, a, tr);
        let pos_up = -du * qd - qdd + self.gp * hu;
        let pos_lo = dl * qd + qdd + self.gp * hl;
        // h = v_max ∓ q̇, ḣ = ∓q̈.
        let vel_up = -qdd + self.gv * (self.vmax[j] - qd);
        let vel_lo = qdd + self.gv * (self.vmax[j] + qd);
        ([pos_up, pos_lo, vel_up, vel_lo], [hu, hl])
    }

    /// The largest `q̈_j` that the upper rows of joint `j` allow (from [`Self::slacks`]).
    fn upper_bound(&self, j: usize, q: f64, qd: f64) -> f64 {
        let s = self.slacks(j, q, qd, 0.0).0;
        s[0].min(s[2])
    }
}

/// `M(q)⁻¹`, `C(q, q̇) q̇` and `G(q)` of the dynamics crate (nalgebra's inverse of `M`).
fn joint_dynamics(
    m: &Model<6>,
    d: &mut Data<6>,
    q: &JointVec<6>,
    qd: &JointVec<6>,
) -> (JointMat<6>, JointVec<6>, JointVec<6>) {
    compute_all_terms(m, d, q, qd);
    let minv = d.mass.try_inverse().expect("M is positive definite");
    (minv, d.coriolis_qd, d.gravity)
}

/// The arm at one step, as the checks of the safety rows see it: the state the command was
/// computed from, the command's torque `τ`, the external torque the arm really feels, and the
/// safety relaxation `t_S` the step reported (0: every safety row must hold).
struct ArmStep {
    q: JointVec<6>,
    qd: JointVec<6>,
    tau: JointVec<6>,
    tau_ext: JointVec<6>,
    relaxation: f64,
    /// Whether the relaxation is the second projection's (the limits, in `y = L⁻¹Δτ`, `M = LLᵀ`:
    /// the QP had every row) rather than the paper's projection over the obstacle rows.
    limits_projection: bool,
    /// `‖u‖₁ + ‖k^d‖₁` of the step's QP (N, Nm), the scale its tolerances are relative to.
    qp_scale: f64,
    /// Whether to check the velocity barriers (they carry no robust margin, so they are not
    /// checked under an estimate error).
    velocity: bool,
    /// Under an estimate error bounded by `δ` (the second field) with the margin's slope `λ`
    /// (the first): the robust rows certify `ḣ ≥ −γκ(h) − min(m, λ h⁺)`, `m` the worst case of
    /// the error in the row's units, computed here from the model (`docs/math.md`, "Robust
    /// margin for the external-torque estimate").
    robust: Option<(f64, JointVec<6>)>,
}

impl ArmStep {
    fn of(q: &JointVec<6>, qd: &JointVec<6>, cmd: &Command<6>, tau_ext: &JointVec<6>) -> Self {
        Self {
            q: *q,
            qd: *qd,
            tau: cmd.tau,
            tau_ext: *tau_ext,
            relaxation: cmd.record.safety_relaxation,
            limits_projection: cmd.record.qp.rows > cmd.record.obstacles,
            qp_scale: cmd.record.u.abs().sum() + cmd.record.kd.abs().sum(),
            velocity: true,
            robust: None,
        }
    }
}

/// Asserts every joint barrier (`ḣ + γ h ≥ 0`) for the arm of `st`: `q̈` from the model's
/// forward dynamics (ABA) under `τ + τ_ext`. A step relaxed in the limits' projection may miss a
/// row by `t_S ‖a‖` (`qp/priority.rs`), `a = L⁻¹ e_j` the row of `Δq̈_j = (L⁻ᵀ y)_j` in `y`: in
/// `q̈` units `t_S √((M⁻¹)_jj)`; a relaxation of the paper's projection leaves the joint rows
/// exact (they are not in it, and the limits' projection runs when `u_A` misses one). Returns the largest ratio of a violation (beyond that allowance) to its
/// tolerance (≤ 1 when all hold; negative when all hold with slack).
///
/// Tolerance: the QP holds a row (and the hard rows, which the last clamp then enforces
/// exactly) to `FEAS_TOL` (~1e-12) relative to its data, whose size in joint torque is
/// `‖J_i‖ (‖u‖₁ + ‖k^d‖₁)` (near a singular `J`, `u` is huge and `Jᵀu` cancels to a small `τ`);
/// the controller builds `q̈` by a Cholesky solve while ABA is another route, both exact up to
/// rounding amplified by the condition of `M` (≲ 1e3 for the Panda's wrist): 1e-9 of the scale
/// `Σ_i |M⁻¹_ji| (|τ_i| + |τ_ext,i| + |(C q̇)_i| + |G_i| + ‖J_i‖ (‖u‖₁ + ‖k^d‖₁)) + γ|h| + |h' q̇|`
/// of the terms summed.
fn assert_joint_barriers(
    jb: &JointBarriers,
    m: &Model<6>,
    d: &mut Data<6>,
    st: &ArmStep,
    what: &str,
) -> f64 {
    let (q, qd) = (&st.q, &st.qd);
    let (minv, cqd, g) = joint_dynamics(m, d, q, qd);
    let qp_data = JointVec::<6>::from_fn(|i, _| d.jacobian.column(i).norm() * st.qp_scale);
    let qdd = forward_dynamics(m, d, q, qd, &(st.tau + st.tau_ext)).expect("ABA");
    let terms = st.tau.abs() + st.tau_ext.abs() + cqd.abs() + g.abs() + qp_data;
    let mut worst = f64::NEG_INFINITY;
    for j in 0..6 {
        let (s, h) = jb.slacks(j, q[j], qd[j], qdd[j]);
        // The class-K term that the robust margin forgives above the boundary: the error moves
        // q̈_j by at most m_j = Σ_i |M⁻¹_ji| δ_i.
        let forgiven = |k: usize| match (&st.robust, k) {
            (Some((lambda, delta)), 0 | 1) => {
                let m_j = (0..6).map(|i| minv[(j, i)].abs() * delta[i]).sum::<f64>();
                m_j.min(lambda * h[k].max(0.0))
            }
            _ => 0.0,
        };
        let lin = (0..6).map(|i| minv[(j, i)].abs() * terms[i]).sum::<f64>();
        let scale = lin + (jb.gp + jb.gv) * (jb.vmax[j] + qd[j].abs()) + qd[j].abs() / jb.tr[j];
        let tol = 1e-9 * scale.max(1.0);
        let allowance = if st.limits_projection {
            st.relaxation * minv[(j, j)].sqrt()
        } else {
            0.0
        };
        let n = if st.velocity { 4 } else { 2 };
        for (k, slack) in s.iter().take(n).enumerate() {
            let name = [
                "upper position",
                "lower position",
                "upper velocity",
                "lower velocity",
            ][k];
            let allowance = allowance + forgiven(k);
            worst = worst.max(-(slack + allowance) / tol);
            assert!(
                slack + allowance >= -tol,
                "{what}: joint {j} {name} barrier violated: ḣ + γh = {slack} (allowed −{allowance:e}, \
                 tol {tol:.1e}) at q = {}, q̇ = {}, q̈ = {}",
                q[j],
                qd[j],
                qdd[j]
            );
        }
    }
    worst
}

/// `ḣ` of the sphere barrier (31) along the true trajectory of the arm of `st` under its
/// constant joint torque `τ + τ_ext`, by central differences over `±δ` and `±δ/2` with RK4
/// (10 sub-steps) combined by Richardson extrapolation, as `tests/barrier_derivative.rs`.
///
/// `δ = min(1e-4 s, 0.01 |s| / ‖v‖)`: the tool moves at most 1 % of its distance `|s|` to the
/// sphere's surface, where `√(2 a_br |s|)` bends, so the truncation after extrapolation is of
/// order `(‖v‖δ/|s|)⁴ |ḣ| ≤ 1e-8 |ḣ|`; the rounding `ε |h| / δ` stays below 1e-8 m/s² for
/// `|s| ≥ 1 mm` (the caller's floor).
fn hdot_along_dynamics(
    m: &Model<6>,
    d: &mut Data<6>,
    sphere: &Sphere,
    a_br: f64,
    st: &ArmStep,
) -> f64 {
    let (rho, v) = tool_state(m, d, &st.q, &st.qd);
    let s = (rho - Vector3::from(sphere.center)).norm() - sphere.safety_distance;
    let delta = 1e-4f64.min(0.01 * s.abs() / v.norm().max(1e-9));
    let tau = st.tau + st.tau_ext;
    let h_at = |dt: f64, d: &mut Data<6>| {
        let (mut qa, mut va) = (st.q, st.qd);
        rk4(m, d, &mut qa, &mut va, &tau, dt, 10);
        forward_kinematics_velocity(m, d, &qa, &va);
        let rho = d.o_t_ee.translation.vector;
        let v = d.tool_velocity.fixed_rows::<3>(0).into_owned();
        barrier_value(sphere, a_br, &rho, &v)
    };
    let f1 = (h_at(delta, d) - h_at(-delta, d)) / (2.0 * delta);
    let f2 = (h_at(delta / 2.0, d) - h_at(-delta / 2.0, d)) / delta;
    (4.0 * f2 - f1) / 3.0
}

fn sphere_of(o: &Obstacle) -> Sphere {
    match o {
        Obstacle::Sphere(s) => *s,
        other => panic!("these property tests draw spheres, not {other:?}"),
    }
}

/// Asserts the barrier condition `ḣ + γ h^Z ≥ 0` of every obstacle for the arm of `st` along
/// its true dynamics (exact forms only: the paper and kinematic forms approximate `v̇` by
/// design); a relaxed step may miss it by `t_S ‖a‖ / ‖Δρ‖` (the row is (41) multiplied by
/// `‖Δρ‖`), `a` the row in the relaxed projection's variable: in the paper's projection the
/// force part of `A_CBF` (all of it in exact6; from the record, for its norm only), in the
/// limits' projection `−L⁻¹ J_linᵀ Δρ`, `‖a‖ = √(Δρᵀ J_lin M⁻¹ J_linᵀ Δρ)`. Skips an obstacle whose
/// surface is within 1 mm of the tool (where `h` has the square root's singularity,
/// unresolvable by differences). Returns how many obstacles were checked.
///
/// Tolerance: the difference's error (`1e-7 max(1, |ḣ|)`, see [`hdot_along_dynamics`], with a
/// factor 10 for the RK4 error of 10 sub-steps over `δ`) plus the QP's tolerance on the row,
/// 1e-9 of `(|b| + ‖a‖ ‖u‖) / ‖Δρ‖`.
fn assert_obstacle_barriers(
    ctrl: &Controller<6>,
    d: &mut Data<6>,
    st: &ArmStep,
    rec: &StepRecord,
    what: &str,
) -> usize {
    let s = ctrl.settings();
    let m = ctrl.model();
    let (rho, v) = tool_state(m, d, &st.q, &st.qd);
    let mut checked = 0;
    for (i, o) in ctrl.obstacles().iter().enumerate() {
        let sp = sphere_of(o);
        let dr = rho - Vector3::from(sp.center);
        let margin = dr.norm() - sp.safety_distance;
        if margin.abs() < 1e-3 {
            continue;
        }
        let h = barrier_value(&sp, s.a_br, &rho, &v);
        let hdot = hdot_along_dynamics(m, d, &sp, s.a_br, st);
        let slack = hdot + s.gamma * h.powi(s.z as i32);
        let (a, b) = (rec.a_cbf[i], rec.b_cbf[i]);
        let row_norm = if st.limits_projection {
            let (minv, _, _) = joint_dynamics(m, d, &st.q, &st.qd);
            let x = d.jacobian.fixed_rows::<3>(0).tr_mul(&dr);
            x.dot(&(minv * x)).sqrt()
        } else if s.form == DynamicsForm::Exact6 {
            a.norm()
        } else {
            a.fixed_rows::<3>(0).norm()
        };
        let mut allowance = st.relaxation * row_norm / dr.norm();
        if let Some((lambda, delta)) = &st.robust {
            // ḣ moves with v̇ along n = (ρ − c)/‖ρ − c‖, and v̇ by (J M⁻¹)[0:3] per Nm of error.
            let (minv, _, _) = joint_dynamics(m, d, &st.q, &st.qd);
            let per_nm = (d.jacobian.fixed_rows::<3>(0) * minv).tr_mul(&(dr / dr.norm()));
            let m_h = per_nm.abs().dot(delta);
            allowance += m_h.min(lambda * h.max(0.0));
        }
        let qp_tol = 1e-9 * (b.abs() + a.norm() * rec.u.norm()) / dr.norm();
        let tol = 1e-6 * hdot.abs().max(1.0) + qp_tol;
        assert!(
            slack + allowance >= -tol,
            "{what}: obstacle {i} barrier violated: ḣ + γh^Z = {slack} (allowed −{allowance:.3e}, \
             tol {tol:.1e}), h = {h}, ḣ = {hdot}, margin {margin} m"
        );
        checked += 1;
    }
    checked
}

/// What every step of a test of the hard rows checks: the hard rows (the largest rate and
/// effort ratio so far kept in `worst`), never relaxed. Returns the step's name for messages.
fn check_hard_step(
    ctrl: &Controller<6>,
    d: &mut Data<6>,
    st: &Step<'_>,
    worst: &mut HardCheck,
) -> String {
    let what = format!("step {}", st.k);
    let hc = assert_hard_rows(ctrl, d, &st.q, st.prev.as_ref(), st.cmd, &what);
    worst.max_rate = worst.max_rate.max(hc.max_rate);
    worst.max_effort_ratio = worst.max_effort_ratio.max(hc.max_effort_ratio);
    let rec = &st.cmd.record;
    assert!(!rec.flags.contains(StepFlag::HardRelaxed), "{what}");
    assert_eq!(rec.hard_relaxation, 0.0, "{what}");
    what
}

/// A Cartesian reference at the tool pose of `q`.
fn reference_at(q: &JointVec<6>) -> Reference {
    let (p, r) = tool_pose(&model(), q);
    Reference {
        position: p,
        orientation: r,
        twist: Vec6::zeros(),
    }
}

/// What a closed loop hands to its per-step check.
struct Step<'a> {
    k: usize,
    q: JointVec<6>,
    qd: JointVec<6>,
    tau_ext: JointVec<6>,
    prev: Option<JointVec<6>>,
    cmd: &'a Command<6>,
}

/// A closed loop from `(q, q̇)` (the previous command `prev`, if the controller took a step at
/// `t = −dt`): the RK4 plant of `tests/common` (the controller's model, a
/// perfect torque sensor, 4 sub-steps), `push(t, ρ, v)` the operator's force on the tool (N);
/// `check` sees every step with the state it was computed from and the previous command.
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
fn run(
    ctrl: &mut Controller<6>,
    mut q: JointVec<6>,
    mut qd: JointVec<6>,
    mut prev: Option<JointVec<6>>,
    steps: usize,
    reference: Reference,
    push: &dyn Fn(f64, &Vector3<f64>, &Vector3<f64>) -> Vector3<f64>,
    check: &mut dyn FnMut(&Controller<6>, &mut Data<6>, Step<'_>),
) {
    let m = ctrl.model().clone();
    let mut d = Data::new(&m);
    for k in 0..steps {
        let t = k as f64 * DT;
        let tau_ext = operator_torque(&m, &mut d, &q, &qd, |rho, v| push(t, rho, v));
        let cmd = ctrl.step(&StepInput {
            time: t,
            q,
            qd,
            external: ExternalEstimate::JointTorque(tau_ext),
            reference,
        });
        assert!(
            !matches!(cmd.record.status, StepStatus::Fault(_)),
            "step {k}: {:?}",
            cmd.record.status
        );
        check(
            ctrl,
            &mut d,
            Step {
                k,
                q,
                qd,
                tau_ext,
                prev,
                cmd: &cmd,
            },
        );
        prev = Some(cmd.tau_without_gravity);
        rk4(&m, &mut d, &mut q, &mut qd, &(cmd.tau + tau_ext), DT, 4);
        assert!(q.iter().chain(qd.iter()).all(|x| x.is_finite()));
    }
}

fn no_push(_: f64, _: &Vector3<f64>, _: &Vector3<f64>) -> Vector3<f64> {
    Vector3::zeros()
}

fn settings_with(limits: bool, rate: f64) -> Settings {
    Settings {
        torque_rate_limit: rate,
        limits: LimitSettings {
            enabled: limits,
            ..LimitSettings::default()
        },
        ..Settings::default()
    }
}

// ---------------------------------------------------------------------------------------------
// 1. Hard rows.

/// Joint 4 (index 3) 0.02 rad below its upper limit, held at rest by the previous command, then
/// moving toward the limit at 2 rad/s (an impact), with Franka's torque rate of 1000 Nm/s
/// (1 Nm per step): no torque within the rate box can brake it as the barrier asks (shown below
/// from the model's `M⁻¹` alone), so the safety rows are relaxed, the step says so, and the
/// torque rate and effort still hold on every step.
#[test]
fn hard_rows_hold_when_the_joint_barrier_cannot() {
    let rate = 1000.0;
    let mut ctrl = Controller::new(model(), settings_with(true, rate), &[]).unwrap();
    let jb = JointBarriers::of(&ctrl);
    let m = model();
    let mut q = q0();
    q[3] = jb.upper[3] - 0.02;
    let hold = ctrl.step(&StepInput {
        time: -DT,
        q,
        qd: JointVec::zeros(),
        external: ExternalEstimate::JointTorque(JointVec::zeros()),
        reference: reference_at(&q),
    });
    let mut qd = JointVec::<6>::zeros();
    qd[3] = 2.0;
    let (mut relaxed, mut proven, mut steps) = (0, 0, 0);
    let mut worst = HardCheck::default();
    run(
        &mut ctrl,
        q,
        qd,
        Some(hold.tau_without_gravity),
        60,
        reference_at(&q),
        &no_push,
        &mut |ctrl, d, st| {
            let what = check_hard_step(ctrl, d, &st, &mut worst);
            let rec = &st.cmd.record;
            steps += 1;
            let Some(prev) = st.prev else { return };
            // The smallest q̈₃ that any τ_ng in the rate box [prev − r, prev + r] gives,
            // q̈ = M⁻¹(τ_ng + τ_ext − C q̇): beyond the barrier's bound, no hard-feasible command
            // meets the safety rows (the effort rows only shrink the box further).
            let (minv, cqd, _) = joint_dynamics(&m, d, &st.q, &st.qd);
            let r = rate * DT;
            let centre = (minv * (prev + st.tau_ext - cqd))[3];
            let spread: f64 = (0..6).map(|i| minv[(3, i)].abs() * r).sum();
            let bound = jb.upper_bound(3, st.q[3], st.qd[3]);
            let infeasible = centre - spread > bound + 1e-9 * centre.abs().max(1.0);
            if infeasible {
                proven += 1;
                assert!(
                    rec.flags.contains(StepFlag::QpInfeasible)
                        && rec.flags.contains(StepFlag::JointLimitRelaxed),
                    "{what}: no command in the rate box brakes joint 4 (q̈ ≥ {} > {bound}), \
                     flags {}",
                    centre - spread,
                    rec.flags
                );
                assert!(rec.safety_relaxation > 0.0, "{what}");
            }
            if rec.flags.contains(StepFlag::QpInfeasible) {
                relaxed += 1;
            }
        },
    );
    println!(
        "joint barrier vs rate {rate} Nm/s: {relaxed}/{steps} steps relaxed, {proven} proven \
         infeasible; max |Δ(τ−G)|/dt {:.6} Nm/s, max |τ|/τ_max {:.3}",
        worst.max_rate, worst.max_effort_ratio
    );
    assert!(proven > 0, "the scenario never made the barrier infeasible");
}

/// An abrupt operator push of 200 N toward an egg whose surface is 1 cm from the tool: the
/// torque-rate limit (1000 Nm/s) lets the command answer by only ~1 Nm per step, so the
/// obstacle row cannot hold (proven from the model below); the rate and effort hold on every
/// step and the relaxed steps are flagged `obstacle_relaxed`.
#[test]
fn hard_rows_hold_when_the_obstacle_barrier_cannot() {
    let egg = egg([0.0, 0.06, 0.0]);
    let mut ctrl = Controller::new(model(), Settings::default(), &[egg]).unwrap();
    let m = model();
    let s = ctrl.settings().clone();
    let sp = sphere_of(&egg);
    let centre = Vector3::from(sp.center);
    let push = move |t: f64, rho: &Vector3<f64>, _: &Vector3<f64>| {
        if t >= 0.05 {
            (centre - rho).normalize() * 200.0
        } else {
            Vector3::zeros()
        }
    };
    let (mut relaxed, mut proven, mut steps) = (0, 0, 0);
    let mut worst = HardCheck::default();
    let mut min_margin = f64::INFINITY;
    run(
        &mut ctrl,
        q0(),
        JointVec::zeros(),
        None,
        250,
        hold_start(),
        &push,
        &mut |ctrl, d, st| {
            let what = check_hard_step(ctrl, d, &st, &mut worst);
            let rec = &st.cmd.record;
            steps += 1;
            if rec.flags.contains(StepFlag::QpInfeasible) {
                relaxed += 1;
            }
            let (rho, v) = tool_state(&m, d, &st.q, &st.qd);
            let dr = rho - centre;
            let margin = dr.norm() - sp.safety_distance;
            min_margin = min_margin.min(margin);
            let Some(prev) = st.prev else { return };
            if margin.abs() < 1e-3 {
                return;
            }
            // ḣ is affine in the torque: ḣ(τ) = ḣ(τ_cmd) + gᵀ(τ − τ_cmd) with
            // g = ∂(n̂ᵀ v̇)/∂τ = n̂ᵀ (J M⁻¹)_lin. Its largest value over the rate box: if even
            // that misses −γ h^Z, no hard-feasible command meets the row.
            let (minv, _, _) = joint_dynamics(&m, d, &st.q, &st.qd);
            tool_jacobian(&m, d);
            let n = dr / dr.norm();
            let gvec = (d.jacobian.fixed_rows::<3>(0) * minv).tr_mul(&n);
            let r = s.torque_rate_limit * DT;
            let ng = st.cmd.tau_without_gravity;
            let best: f64 = (0..6)
                .map(|i| (gvec[i] * (prev[i] + r - ng[i])).max(gvec[i] * (prev[i] - r - ng[i])))
                .sum();
            let arm = ArmStep::of(&st.q, &st.qd, st.cmd, &st.tau_ext);
            let hdot = hdot_along_dynamics(&m, d, &sp, s.a_br, &arm);
            let h = barrier_value(&sp, s.a_br, &rho, &v);
            let need = -s.gamma * h.powi(s.z as i32);
            // 1e-6 max(1, |ḣ|): the difference's tolerance (`assert_obstacle_barriers`).
            if hdot + best < need - 1e-6 * hdot.abs().max(1.0) {
                proven += 1;
                assert!(
                    rec.flags.contains(StepFlag::QpInfeasible)
                        && rec.flags.contains(StepFlag::ObstacleRelaxed),
                    "{what}: no command in the rate box meets the egg's row (ḣ ≤ {} < {need}), \
                     flags {}",
                    hdot + best,
                    rec.flags
                );
            }
        },
    );
    println!(
        "200 N push vs 1000 Nm/s: {relaxed}/{steps} steps relaxed, {proven} proven infeasible; \
         max |Δ(τ−G)|/dt {:.3} Nm/s, max |τ|/τ_max {:.3}, min margin {:.4} m",
        worst.max_rate, worst.max_effort_ratio, min_margin
    );
    assert!(proven > 0, "the push never made the egg's row infeasible");
}

// ---------------------------------------------------------------------------------------------
// 2. Safety rows, where they are feasible with the hard rows.

/// The largest excursion of `q` beyond the position limits over a closed loop that pulls joint
/// 4 (index 3) toward a tool pose whose joint 4 is 0.17 rad past its upper limit, with and
/// without the limit rows; and the per-step checks of the hard rows and of `q̈` against the
/// barriers when the limits are on.
fn joint_limit_pull(limits: bool) -> (f64, usize, usize) {
    let mut ctrl = Controller::new(model(), settings_with(limits, 1000.0), &[]).unwrap();
    let lim = *ctrl.model().limits();
    let jb = limits.then(|| JointBarriers::of(&ctrl));
    let m = model();
    let mut start = q0();
    start[3] = -0.4;
    let mut target = start;
    target[3] = 0.1;
    let (mut worst_excursion, mut active, mut relaxed) = (f64::NEG_INFINITY, 0, 0);
    run(
        &mut ctrl,
        start,
        JointVec::zeros(),
        None,
        2000,
        reference_at(&target),
        &no_push,
        &mut |ctrl, d, st| {
            for j in 0..6 {
                let out = (st.q[j] - lim.upper[j]).max(lim.lower[j] - st.q[j]);
                worst_excursion = worst_excursion.max(out);
            }
            let Some(jb) = &jb else { return };
            let rec = &st.cmd.record;
            let what = format!("step {}", st.k);
            assert_hard_rows(ctrl, d, &st.q, st.prev.as_ref(), st.cmd, &what);
            if rec.flags.contains(StepFlag::JointLimitActive) {
                active += 1;
            }
            if rec.flags.contains(StepFlag::QpInfeasible) {
                relaxed += 1;
            } else {
                let arm = ArmStep::of(&st.q, &st.qd, st.cmd, &st.tau_ext);
                assert_joint_barriers(jb, &m, d, &arm, &what);
            }
        },
    );
    (worst_excursion, active, relaxed)
}

/// A reference beyond joint 4's upper limit: without the limit rows the impedance drives the
/// joint past it; with them, `q̈` meets every joint barrier on every step and `q` stays within
/// the limits.
#[test]
fn joint_barrier_keeps_q_within_its_limits() {
    let (free, _, _) = joint_limit_pull(false);
    let (limited, active, relaxed) = joint_limit_pull(true);
    println!(
        "largest excursion beyond a position limit: {free:.4} rad without the limit rows, \
         {limited:.3e} rad with them ({active} steps joint_limit_active, {relaxed} relaxed)"
    );
    assert!(
        free > 0.1,
        "the reference does not pull past the limit: {free}"
    );
    assert!(active > 0);
    assert_eq!(relaxed, 0);
    assert!(limited <= 0.0, "q beyond its limit by {limited} rad");
}

/// The smallest margin `‖ρ − ρ_o‖ − D_s` of the tool (recomputed from the plant's `q`) while an
/// operator pushes it with 30 N (ramped in over 0.2 s) toward the centre of an egg whose surface
/// is 7 cm away, with the egg as an obstacle or without (the push alone); with it, every step
/// is checked: hard rows, and the obstacle and joint barriers along the true dynamics.
fn egg_push(with_obstacle: bool) -> (f64, usize, usize, usize) {
    let egg = egg([0.0, 0.12, 0.0]);
    let sp = sphere_of(&egg);
    let centre = Vector3::from(sp.center);
    let obstacles: &[Obstacle] = if with_obstacle { &[egg] } else { &[] };
    let mut ctrl = Controller::new(model(), Settings::default(), obstacles).unwrap();
    let jb = JointBarriers::of(&ctrl);
    let m = model();
    let push = move |t: f64, rho: &Vector3<f64>, _: &Vector3<f64>| {
        (centre - rho).normalize() * (30.0 * (t / 0.2).min(1.0))
    };
    let (mut min_margin, mut active, mut relaxed, mut checked) = (f64::INFINITY, 0, 0, 0);
    run(
        &mut ctrl,
        q0(),
        JointVec::zeros(),
        None,
        1500,
        hold_start(),
        &push,
        &mut |ctrl, d, st| {
            let (rho, _) = tool_state(&m, d, &st.q, &st.qd);
            min_margin = min_margin.min((rho - centre).norm() - sp.safety_distance);
            if !with_obstacle {
                return;
            }
            let rec = &st.cmd.record;
            let what = format!("step {}", st.k);
            assert_hard_rows(ctrl, d, &st.q, st.prev.as_ref(), st.cmd, &what);
            if rec.row_active[0] {
                active += 1;
            }
            if rec.flags.contains(StepFlag::QpInfeasible) {
                relaxed += 1;
                return;
            }
            let arm = ArmStep::of(&st.q, &st.qd, st.cmd, &st.tau_ext);
            checked += assert_obstacle_barriers(ctrl, d, &arm, rec, &what);
            assert_joint_barriers(&jb, &m, d, &arm, &what);
        },
    );
    (min_margin, active, relaxed, checked)
}

/// A steady 30 N push toward an egg: without the obstacle the tool enters the safety sphere;
/// with it the barrier holds along the true dynamics on every step and the tool stays out.
#[test]
fn obstacle_barrier_keeps_the_tool_out() {
    let (free, _, _, _) = egg_push(false);
    let (kept, active, relaxed, checked) = egg_push(true);
    println!(
        "smallest margin to D_s: {free:.4} m pushed without the obstacle, {kept:.3e} m with it \
         ({active} steps with the row active, {relaxed} relaxed, {checked} checked along the \
         dynamics)"
    );
    assert!(free < -0.01, "the push does not reach the sphere: {free}");
    assert!(active > 0);
    assert_eq!(relaxed, 0);
    assert!(kept >= 0.0, "the tool entered the sphere by {} m", -kept);
}

// ---------------------------------------------------------------------------------------------
// 3. Tracking.

/// No row active (a state well inside every limit, slow, the egg 0.5 m away, an external
/// torque that accelerates no joint near its barriers' bounds: 0.5 Nm, 0.05 Nm on the wrist,
/// whose inertia is small; the same input twice, so that the rate rows of the second step are
/// centred on the first command): the QP returns `k^d` itself, the status is nominal, and the
/// command is the impedance (22) sent by (16), `τ = Jᵀ k^d − τ̂_ext + G`, as computed here from
/// the dynamics crate.
#[test]
fn with_no_row_active_the_command_is_the_nominal_impedance() {
    let m = model();
    let s = Settings::default();
    let mut ctrl = Controller::new(m.clone(), s.clone(), &[egg([0.0, 0.5, 0.0])]).unwrap();
    let mut g = Gen(9);
    let q = q0() + g.vec6(0.05);
    let qd = g.vec6(0.02);
    let tau_ext = g
        .vec6(0.5)
        .component_mul(&Vec6::new(1.0, 1.0, 1.0, 1.0, 0.1, 0.1));
    let (rho, rot) = tool_pose(&m, &q);
    let offset = Vector3::new(0.01, -0.005, 0.008);
    let reference = Reference {
        position: rho + offset,
        orientation: rot,
        twist: Vec6::new(0.01, 0.0, -0.01, 0.0, 0.0, 0.0),
    };
    // The impedance (22) at (q, q̇): Δξ = [ρ_d − ρ; 0] (same orientation), ξ̇ = J q̇,
    // F̂_ext = J⁻ᵀ τ̂_ext.
    let mut d = Data::new(&m);
    forward_kinematics_velocity(&m, &mut d, &q, &qd);
    tool_jacobian(&m, &mut d);
    gravity(&m, &mut d);
    let jac = d.jacobian;
    let xid = jac * qd;
    let fext = jac.transpose().try_inverse().unwrap() * tau_ext;
    let kmat = Mat6::from_diagonal(&Vec6::from(s.stiffness));
    let dmat = Mat6::from_diagonal(&Vec6::from(s.damping));
    let dxi = Vec6::new(offset.x, offset.y, offset.z, 0.0, 0.0, 0.0);
    let kd = kmat * dxi - dmat * (xid - reference.twist) + fext;
    let tau = jac.tr_mul(&kd) - tau_ext + d.gravity;
    for k in 0..2 {
        let cmd = ctrl.step(&StepInput {
            time: k as f64 * DT,
            q,
            qd,
            external: ExternalEstimate::JointTorque(tau_ext),
            reference,
        });
        let r = &cmd.record;
        assert_eq!(r.status, StepStatus::Nominal, "step {k}: flags {}", r.flags);
        assert_eq!(r.u, r.kd, "step {k}");
        assert_eq!(r.du, Vec6::zeros(), "step {k}");
        assert_eq!(r.qp.active, 0, "step {k}");
        assert_eq!((r.safety_relaxation, r.hard_relaxation), (0.0, 0.0));
        for f in [
            StepFlag::JointLimitActive,
            StepFlag::TorqueLimitActive,
            StepFlag::TorqueClamped,
            StepFlag::QpInfeasible,
        ] {
            assert!(!r.flags.contains(f), "step {k}: {}", r.flags);
        }
        // Two routes to J⁻ᵀ τ̂_ext (nalgebra's LU here, the controller's own inverse), both
        // exact to the rounding cond(J) ε |F̂| with cond(J) ≈ 10: 1e-10 relative is ample.
        let tol_kd = 1e-10 * (1.0 + kd.amax());
        assert!((r.kd - kd).amax() < tol_kd, "k^d {:?} vs {:?}", r.kd, kd);
        // τ: the same rounding through Jᵀ (‖J‖ ≈ 1).
        let tol_tau = 1e-10 * (1.0 + tau.amax() + kd.amax());
        assert!(
            (cmd.tau - tau).amax() < tol_tau,
            "τ {:?} vs {:?}",
            cmd.tau,
            tau
        );
    }
}

// ---------------------------------------------------------------------------------------------
// 4. Property: random states with random stacked limits.

/// Uniform in `[lo, hi)` from the test generator.
fn uniform(g: &mut Gen, lo: f64, hi: f64) -> f64 {
    lo + (g.next() + 1.0) / 2.0 * (hi - lo)
}

/// A joint state drawn per joint inside (60 %), near (within 0.05 rad, 25 %) or outside (up to
/// 0.1 rad, 15 %) the position limits, the speed up to the velocity limit (up to a third of it
/// for half the joints).
fn random_state(g: &mut Gen, lim: &JointLimits<6>) -> (JointVec<6>, JointVec<6>) {
    let mut q = JointVec::<6>::zeros();
    for j in 0..6 {
        let (lo, hi) = (lim.lower[j], lim.upper[j]);
        let side = if g.next() < 0.0 { lo } else { hi };
        let inward = if side == lo { 1.0 } else { -1.0 };
        let mode = g.next();
        q[j] = if mode < 0.2 {
            uniform(g, lo, hi)
        } else if mode < 0.7 {
            side + inward * uniform(g, 0.0, 0.05)
        } else {
            side - inward * uniform(g, 0.0, 0.1)
        };
    }
    let qd = JointVec::<6>::from_fn(|j, _| {
        let share = if g.next() < 0.0 { 1.0 / 3.0 } else { 1.0 };
        g.next() * share * lim.velocity[j]
    });
    (q, qd)
}

/// The largest `γ_p` the controller accepts with `settings`: `23/(27 t_r)` for the longest ramp
/// time `t_r` (`docs/math.md`, "Reachability under the rate limit").
fn position_gamma_bound(settings: &Settings) -> f64 {
    let lim = JointLimitModel::new(&model(), &settings.limits, settings.torque_rate_limit);
    23.0 / 27.0 / lim.ramp_time.max()
}

/// Random settings of every limit row: the braking share, the deceleration (derived, one value,
/// or one per joint), both γ (`γ_p` up to its bound), the position margin, the torque rate (10
/// to 5000 Nm/s), the dynamics form and the external-torque error bound.
fn random_settings(g: &mut Gen, k_c: f64) -> Settings {
    let pick = g.next();
    let joint_deceleration = if pick < -0.33 {
        None
    } else if pick < 0.33 {
        Some(PerJoint::All(uniform(g, 2.0, 60.0)))
    } else {
        Some(PerJoint::Each(
            (0..6).map(|_| uniform(g, 2.0, 150.0)).collect(),
        ))
    };
    let form = DynamicsForm::ALL[((g.next() + 1.0) * 2.0) as usize % 4];
    let position_margin = if g.next() < 0.0 {
        0.0
    } else {
        uniform(g, 0.0, 0.1)
    };
    let delta = if g.next() < 0.0 {
        0.0
    } else {
        uniform(g, 0.0, 0.5)
    };
    let mut s = Settings {
        form,
        k_c: Some(k_c),
        torque_rate_limit: 10f64.powf(uniform(g, 1.0, 3.7)),
        external_torque_error: PerJoint::All(delta),
        robust_gamma: if g.next() < 0.0 {
            0.0
        } else {
            uniform(g, 1.0, 100.0)
        },
        limits: LimitSettings {
            enabled: true,
            braking_torque_share: uniform(g, 0.1, 1.0),
            joint_deceleration,
            position_gamma: 1.0,
            velocity_gamma: uniform(g, 1.0, 50.0),
            position_margin,
            velocity_margin: if g.next() < 0.0 {
                0.0
            } else {
                uniform(g, 0.0, 0.05)
            },
        },
        ..Settings::default()
    };
    s.limits.position_gamma = uniform(g, 0.05, 1.0) * position_gamma_bound(&s);
    s
}

/// What the property test saw over all cases (to show that every kind of row was exercised).
#[derive(Debug, Default)]
struct Seen {
    steps: usize,
    relaxed: usize,
    relaxed_first_step: usize,
    joint_limit_relaxed: usize,
    obstacle_relaxed: usize,
    hard_relaxed: usize,
    safety_checked: usize,
    /// Steps not relaxed with some joint or obstacle row active.
    checked_with_rows_active: usize,
    /// Steps whose command the last clamp changed by more than 1e-9 Nm without `hard_relaxed`.
    clamped_without_hard_relaxed: usize,
    obstacle_checks: usize,
    joint_rows_active: usize,
    torque_rows_active: usize,
    obstacle_rows_active: usize,
    disjoint: usize,
    robust_checked: usize,
    worst_joint_ratio: f64,
}

/// One case: a random controller, a first step at a random state (which leaves the previous
/// command of the rate rows), then a step at the state that the plant reached from it in 1 ms
/// (semi-implicit Euler on the forward dynamics) or at an unrelated random state (a previous
/// command that the next step's rate rows must still hold to). Both steps are checked.
fn stacked_limits_case(seed: u64, k_c: f64, seen: &mut Seen) {
    let m = model();
    let lim = *m.limits();
    let mut g = Gen(seed);
    let settings = random_settings(&mut g, k_c);
    let (q1, qd1) = random_state(&mut g, &lim);
    let scale = JointVec::<6>::from_fn(|j, _| 0.2 * lim.effort[j]);
    let tau1 = g.vec6(1.0).component_mul(&scale);
    let mut d = Data::new(&m);
    let (rho, rot) = tool_pose(&m, &q1);
    let n_obstacles = ((g.next() + 1.0) * 2.0) as usize;
    let obstacles: Vec<Obstacle> = (0..n_obstacles)
        .map(|_| {
            let dir = Vector3::new(g.next(), g.next(), g.next()).normalize();
            Obstacle::Sphere(Sphere {
                center: (rho + dir * uniform(&mut g, 0.0, 0.3)).into(),
                safety_distance: uniform(&mut g, 0.03, 0.1),
            })
        })
        .collect();
    let turn = UnitQuaternion::from_scaled_axis(Vector3::new(g.next(), g.next(), g.next()) * 0.1);
    let reference = Reference {
        position: rho + Vector3::new(g.next(), g.next(), g.next()) * 0.05,
        orientation: turn * rot,
        twist: g.vec6(0.1),
    };
    let what = format!("seed {seed:#x}, {settings:?}");
    let mut ctrl = Controller::new(m.clone(), settings, &obstacles).unwrap();
    let jb = JointBarriers::of(&ctrl);
    let input = |t: f64, q: JointVec<6>, qd: JointVec<6>, tau: JointVec<6>| StepInput {
        time: t,
        q,
        qd,
        external: ExternalEstimate::JointTorque(tau),
        reference,
    };
    let consistent = g.next() < 0.0;
    let (q2, qd2, tau2, first) = if consistent {
        let cmd = ctrl.step(&input(0.0, q1, qd1, tau1));
        let qdd = forward_dynamics(&m, &mut d, &q1, &qd1, &(cmd.tau + tau1)).expect("ABA");
        let qd2 = qd1 + qdd * DT;
        (q1 + qd2 * DT, qd2, tau1 + g.vec6(0.5), (q1, qd1, tau1, cmd))
    } else {
        let q0 = q1 + g.vec6(0.05);
        let qd0 = qd1 + g.vec6(0.2);
        let tau0 = g.vec6(1.0).component_mul(&scale);
        let cmd = ctrl.step(&input(0.0, q0, qd0, tau0));
        (q1, qd1, tau1, (q0, qd0, tau0, cmd))
    };
    let second = ctrl.step(&input(DT, q2, qd2, tau2));
    let steps = [
        (first.0, first.1, first.2, None, first.3),
        (q2, qd2, tau2, Some(first.3.tau_without_gravity), second),
    ];
    let exact = matches!(
        ctrl.settings().form,
        DynamicsForm::Exact | DynamicsForm::Exact6
    );
    let delta = ctrl.settings().external_torque_error.values();
    for (k, (q, qd, tau_hat, prev, cmd)) in steps.iter().enumerate() {
        let what = format!("{what}, step {k}");
        let rec = &cmd.record;
        assert!(
            !matches!(rec.status, StepStatus::Fault(_)),
            "{what}: {:?}",
            rec.status
        );
        seen.steps += 1;
        let hc = assert_hard_rows(&ctrl, &mut d, q, prev.as_ref(), cmd, &what);
        seen.disjoint += hc.disjoint;
        seen.joint_rows_active += rec.joint_rows_active;
        seen.torque_rows_active += rec.torque_rows_active;
        seen.obstacle_rows_active += rec.row_active.iter().filter(|a| **a).count();
        if rec.flags.contains(StepFlag::HardRelaxed) {
            seen.hard_relaxed += 1;
            continue;
        }
        let relaxed = rec.flags.contains(StepFlag::QpInfeasible);
        if relaxed {
            seen.relaxed += 1;
            seen.relaxed_first_step += (k == 0) as usize;
            seen.joint_limit_relaxed += rec.flags.contains(StepFlag::JointLimitRelaxed) as usize;
            seen.obstacle_relaxed += rec.flags.contains(StepFlag::ObstacleRelaxed) as usize;
        } else {
            assert_eq!(rec.safety_relaxation, 0.0, "{what}");
            seen.safety_checked += 1;
            let any_obstacle = rec.row_active.iter().any(|a| *a);
            seen.checked_with_rows_active += (rec.joint_rows_active > 0 || any_obstacle) as usize;
        }
        seen.clamped_without_hard_relaxed += rec.flags.contains(StepFlag::TorqueClamped) as usize;
        // The safety rows along the true dynamics with an exact estimate (a relaxed step: to
        // within its relaxation).
        let arm = ArmStep::of(q, qd, cmd, tau_hat);
        let r = assert_joint_barriers(&jb, &m, &mut d, &arm, &what);
        seen.worst_joint_ratio = seen.worst_joint_ratio.max(r);
        if exact {
            seen.obstacle_checks += assert_obstacle_barriers(&ctrl, &mut d, &arm, rec, &what);
        }
        // With a declared error bound δ the position and obstacle rows are tightened by its
        // worst case: they hold for a true external torque τ̂ − e at a random corner e of the
        // box |e_j| ≤ δ_j (the velocity rows are not tightened, `barrier/joint.rs`).
        if delta.iter().any(|x| *x > 0.0) {
            let e =
                JointVec::<6>::from_fn(|j, _| if g.next() < 0.0 { -delta[j] } else { delta[j] });
            let truth = ArmStep {
                tau_ext: tau_hat - e,
                velocity: false,
                robust: Some((
                    ctrl.settings().robust_gamma,
                    JointVec::<6>::from_fn(|j, _| delta[j]),
                )),
                ..arm
            };
            assert_joint_barriers(&jb, &m, &mut d, &truth, &format!("{what}, error {e:?}"));
            if exact {
                assert_obstacle_barriers(
                    &ctrl,
                    &mut d,
                    &truth,
                    rec,
                    &format!("{what}, error {e:?}"),
                );
            }
            seen.robust_checked += 1;
        }
    }
}

/// Every hard row holds on every step (`|τ_j| ≤ τ_max,j` and `|Δ(τ − G)_j| ≤ τ̇_max dt`
/// measured from the commands), and on every step not flagged `qp_infeasible` or
/// `hard_relaxed` every safety row holds along the arm's true dynamics: the joint barriers from
/// `q̈` of the forward dynamics, the obstacle barriers (exact forms) by differences of `h`; on
/// a step flagged `qp_infeasible` each safety row holds to within the reported relaxation.
#[test]
fn every_hard_row_and_every_feasible_safety_row_holds() {
    let k_c = Controller::new(model(), Settings::default(), &[])
        .unwrap()
        .k_c();
    let seen = std::cell::RefCell::new(Seen::default());
    let mut runner = proptest::test_runner::TestRunner::new(Config {
        cases: 1000,
        rng_seed: RngSeed::Fixed(0x5afe_11a1),
        failure_persistence: None,
        ..Config::default()
    });
    runner
        .run(&any::<u64>(), |seed| {
            stacked_limits_case(seed, k_c, &mut seen.borrow_mut());
            Ok(())
        })
        .unwrap();
    let seen = seen.into_inner();
    println!("{seen:#?}");
    // Every kind of row was at work, and most steps were checked.
    assert!(seen.joint_rows_active > 0 && seen.torque_rows_active > 0);
    assert!(seen.obstacle_rows_active > 0 && seen.obstacle_checks > 0);
    assert!(seen.relaxed > 0 && seen.robust_checked > 0);
    // Coverage, not correctness: the random states include many outside the safe set (moving
    // toward a limit faster than its braking allows), whose steps are relaxed; at least a fifth
    // of the steps must still be checked unrelaxed.
    assert!(seen.safety_checked * 5 > seen.steps, "{seen:?}");
    assert!(
        seen.checked_with_rows_active * 4 > seen.safety_checked,
        "{seen:?}"
    );
}

/// The torque-rate rows start from the command the robot last received when it is given
/// (`set_previous_command`, a Franka's `tau_J_d`), not from the controller's own last output:
/// after a lost packet the next command moves at most `τ̇_max dt` from what the robot has.
#[test]
fn the_rate_rows_start_from_the_command_the_robot_received() {
    let m = model();
    let input = |t: f64| StepInput {
        time: t,
        q: q0(),
        qd: JointVec::zeros(),
        external: ExternalEstimate::JointTorque(JointVec::zeros()),
        reference: hold_start(),
    };
    let step_max = Settings::default().torque_rate_limit * Settings::default().dt; // 1 Nm
                                                                                   // Rounding of the QP's rows (relative 1e-12 of torques of tens of Nm).
    let tol = 1e-9;
    let mut own = Controller::new(m.clone(), Settings::default(), &[]).unwrap();
    let mut told = Controller::new(m.clone(), Settings::default(), &[]).unwrap();
    let first = own.step(&input(0.0)).tau_without_gravity;
    assert_eq!(told.step(&input(0.0)).tau_without_gravity, first);
    // The robot did not get `first`: it still applies `first` + 3 Nm on joint 2 (say).
    let mut received = first;
    received[1] += 3.0;
    told.set_previous_command(&received).unwrap();
    let (a, b) = (
        own.step(&input(1e-3)).tau_without_gravity,
        told.step(&input(1e-3)).tau_without_gravity,
    );
    for j in 0..6 {
        assert!((a[j] - first[j]).abs() <= step_max + tol, "own, joint {j}");
        assert!(
            (b[j] - received[j]).abs() <= step_max + tol,
            "told, joint {j}"
        );
    }
    // Held at the start pose, the command stays near `first`: from `received` it can come back
    // by at most 1 Nm, so joint 2 is at least 2 Nm above it.
    assert!(
        b[1] >= first[1] + 3.0 - step_max - tol,
        "{} {}",
        b[1],
        first[1]
    );
    // A non-finite value is refused, naming the joint, and changes nothing.
    let mut bad = received;
    bad[2] = f64::NAN;
    let e = told.set_previous_command(&bad).unwrap_err();
    assert!(e.to_string().contains("previous command[2]"), "{e}");
}
