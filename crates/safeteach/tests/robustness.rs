//! The bad-input matrix of `docs/robustness.md`, one test per row: poisoned inputs (NaN, ±∞,
//! huge values in every field, several at once, long sequences), a start inside the obstacle,
//! singular and near-singular Jacobians, a tank that would run dry, irregular time stamps and
//! invalid control periods.
//!
//! What every step must give, whatever the input: a finite command; within the effort limits
//! whenever the status is `Fault`; a tank never below `δ`; and the next valid input is handled
//! normally again (`Nominal` or `Constrained`).

mod common;
use common::*;
use nalgebra::{Quaternion, UnitQuaternion, Vector3, Vector4};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use safeteach::*;
use safeteach_dynamics::*;

const DT: f64 = 1e-3;

// ---------------------------------------------------------------------------------------------
// Helpers.
// ---------------------------------------------------------------------------------------------

/// A valid input near the start pose: small random `q` offset, moderate `q̇` and external
/// torque (or wrench), the reference at the start pose.
fn valid_input(t: f64, g: &mut Gen, wrench: bool) -> StepInput<6> {
    StepInput {
        time: t,
        q: q0() + g.vec6(0.1),
        qd: g.vec6(0.5),
        external: if wrench {
            ExternalEstimate::Wrench(g.vec6(10.0))
        } else {
            ExternalEstimate::JointTorque(g.vec6(5.0))
        },
        reference: hold_start(),
    }
}

/// The fields of a [`StepInput`]: q (6), q̇ (6), external torque or wrench (6), reference
/// position (3), reference orientation quaternion coordinates i, j, k, w (4), reference twist
/// (6), time (1).
const FIELDS: usize = 32;

fn field_name(field: usize) -> String {
    match field {
        0..=5 => format!("q[{field}]"),
        6..=11 => format!("qd[{}]", field - 6),
        12..=17 => format!("external[{}]", field - 12),
        18..=20 => format!("reference.position[{}]", field - 18),
        21..=24 => format!("reference.orientation.coords[{}]", field - 21),
        25..=30 => format!("reference.twist[{}]", field - 25),
        _ => "time".into(),
    }
}

fn set_field(inp: &mut StepInput<6>, field: usize, v: f64) {
    match field {
        0..=5 => inp.q[field] = v,
        6..=11 => inp.qd[field - 6] = v,
        12..=17 => match &mut inp.external {
            ExternalEstimate::JointTorque(t) => t[field - 12] = v,
            ExternalEstimate::Wrench(w) => w[field - 12] = v,
        },
        18..=20 => inp.reference.position[field - 18] = v,
        21..=24 => {
            let mut c: Vector4<f64> = inp.reference.orientation.into_inner().coords;
            c[field - 21] = v;
            inp.reference.orientation = UnitQuaternion::new_unchecked(Quaternion::from(c));
        }
        25..=30 => inp.reference.twist[field - 25] = v,
        _ => inp.time = v,
    }
}

/// The poison values: non-finite, the extremes of `f64`, and huge-but-finite values (whose
/// squares overflow, or not).
const POISON: [f64; 13] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    1e300,
    -1e300,
    f64::MAX,
    f64::MIN,
    1e154,
    -1e154,
    1e20,
    -1e20,
    1e6,
    -1e6,
];

/// What any step must give: finite torques, within the effort limits when the status is Fault,
/// and a tank that needed its clamp at `δ` only on a step flagged `tank_limit` (the unclamped
/// balance of every other step is ≥ δ; the tank energy itself is clamped, so `T ≥ δ` would
/// assert nothing).
fn check_command(ctrl: &Controller<6>, cmd: &Command<6>, what: &str) {
    assert!(
        cmd.tau.iter().all(|x| x.is_finite()),
        "{what}: τ = {:?}",
        cmd.tau.as_slice()
    );
    assert!(
        cmd.tau_without_gravity.iter().all(|x| x.is_finite()),
        "{what}: τ − G = {:?}",
        cmd.tau_without_gravity.as_slice()
    );
    let eff = ctrl.model().limits().effort;
    if matches!(cmd.record.status, StepStatus::Fault(_)) {
        for i in 0..6 {
            assert!(
                cmd.tau[i].abs() <= eff[i],
                "{what}: fault command τ[{i}] = {} beyond the effort limit {}",
                cmd.tau[i],
                eff[i]
            );
        }
    }
    let delta = ctrl.settings().tank.lower_bound;
    let r = &cmd.record;
    assert!(
        r.tank_balance >= delta || r.flags.contains(StepFlag::TankLimit),
        "{what}: balance {} < δ = {delta} without tank_limit",
        r.tank_balance
    );
    assert_eq!(r.tank_energy, ctrl.tank_energy(), "{what}");
}

fn is_fault(s: StepStatus) -> bool {
    matches!(s, StepStatus::Fault(_))
}

// ---------------------------------------------------------------------------------------------
// Poisoned inputs.
// ---------------------------------------------------------------------------------------------

/// Every field × every poison value, one at a time, in both forms of the external estimate:
/// the exhaustive version of `step_robustness.rs`'s sampled one (32 × 13 × 2 = 832 cases),
/// with the recovery on the next valid input.
#[test]
fn every_field_poisoned_with_every_value_gives_a_safe_command_and_recovers() {
    let mut huge_accepted = std::collections::BTreeSet::new();
    for wrench in [false, true] {
        for field in 0..FIELDS {
            for (pi, &v) in POISON.iter().enumerate() {
                let mut ctrl =
                    Controller::new(model(), Settings::default(), &[egg([0.0, 0.1, 0.0])]).unwrap();
                let mut g = Gen((field * 100 + pi) as u64);
                for k in 0..3 {
                    let c = ctrl.step(&valid_input(k as f64 * DT, &mut g, wrench));
                    assert!(!is_fault(c.record.status));
                }
                let mut inp = valid_input(3.0 * DT, &mut g, wrench);
                set_field(&mut inp, field, v);
                let what = format!("{} = {v:e} (wrench: {wrench})", field_name(field));
                let cmd = ctrl.step(&inp);
                check_command(&ctrl, &cmd, &what);
                let status = cmd.record.status;
                if !v.is_finite() {
                    assert_eq!(
                        status,
                        StepStatus::Fault(FaultReason::NonFiniteInput),
                        "{what}"
                    );
                } else if (21..=24).contains(&field) {
                    // |v| ≥ 10⁶: the quaternion is not a unit one.
                    assert_eq!(
                        status,
                        StepStatus::Fault(FaultReason::NonFiniteInput),
                        "{what}"
                    );
                } else if field < 6 {
                    assert_eq!(
                        status,
                        StepStatus::Fault(FaultReason::OutsideJointLimits),
                        "{what}"
                    );
                } else if !is_fault(status) {
                    huge_accepted.insert(field_name(field));
                }
                if field == 31 && v.is_finite() {
                    assert!(cmd.record.flags.contains(StepFlag::TimeIrregular), "{what}");
                }
                // Recovery: the next valid input is handled normally.
                for k in 4..6 {
                    let c = ctrl.step(&valid_input(k as f64 * DT, &mut g, wrench));
                    check_command(&ctrl, &c, &format!("{what}, then valid input {k}"));
                    assert!(
                        !is_fault(c.record.status),
                        "{what}: no recovery, status {} at step {k}",
                        c.record.status.as_str()
                    );
                }
            }
        }
    }
    // The fields where a huge finite value is taken as valid input (see the open finding on
    // plausibility checks in docs/robustness.md).
    println!("huge finite values accepted as valid input in: {huge_accepted:?}");
}

fn poisoned_step(
    ctrl: &mut Controller<6>,
    base: StepInput<6>,
    poison: &[(usize, usize)],
) -> (StepStatus, String) {
    let mut inp = base;
    for &(f, p) in poison {
        set_field(&mut inp, f, POISON[p]);
    }
    let what: Vec<String> = poison
        .iter()
        .map(|&(f, p)| format!("{} = {:e}", field_name(f), POISON[p]))
        .collect();
    let what = what.join(", ");
    let cmd = ctrl.step(&inp);
    check_command(ctrl, &cmd, &what);
    // The value each field ends up with (a later write to the same field wins).
    let mut last = std::collections::BTreeMap::new();
    for &(f, p) in poison {
        last.insert(f, POISON[p]);
    }
    let non_finite = last.values().any(|v| !v.is_finite());
    let orientation = last.keys().any(|f| (21..=24).contains(f));
    if non_finite || orientation {
        assert_eq!(
            cmd.record.status,
            StepStatus::Fault(FaultReason::NonFiniteInput),
            "{what}"
        );
    } else if last.keys().any(|f| *f < 6) {
        assert_eq!(
            cmd.record.status,
            StepStatus::Fault(FaultReason::OutsideJointLimits),
            "{what}"
        );
    }
    (cmd.record.status, what)
}

proptest! {
    #![proptest_config(Config {
        cases: 512,
        rng_seed: RngSeed::Fixed(0x5afe_7eac),
        failure_persistence: None,
        ..Config::default()
    })]

    /// Several fields poisoned at once (1 to 12, any values): a safe command, the right fault,
    /// recovery on the next valid input.
    #[test]
    fn several_poisoned_fields_at_once(
        poison in prop::collection::vec((0..FIELDS, 0..POISON.len()), 1..=12),
        wrench in any::<bool>(),
        seed in 0u64..1_000_000,
    ) {
        let mut ctrl = Controller::new(
            model(),
            Settings::default(),
            &[egg([0.0, 0.08, 0.0]), egg([0.0, -0.3, 0.0])],
        )
        .unwrap();
        let mut g = Gen(seed);
        let c = ctrl.step(&valid_input(0.0, &mut g, wrench));
        prop_assert!(!is_fault(c.record.status));
        let base = valid_input(DT, &mut g, wrench);
        let (_, what) = poisoned_step(&mut ctrl, base, &poison);
        let c = ctrl.step(&valid_input(2.0 * DT, &mut g, wrench));
        check_command(&ctrl, &c, &format!("valid input after {what}"));
        prop_assert!(!is_fault(c.record.status), "no recovery after {}: {}", what, c.record.status.as_str());
    }
}

proptest! {
    #![proptest_config(Config {
        cases: 64,
        rng_seed: RngSeed::Fixed(0x0109_e5e9),
        failure_persistence: None,
        ..Config::default()
    })]

    /// Long sequences (up to 600 steps) where a random share of the steps (up to a half) carry
    /// 1–6 poisoned fields, in bursts: every command safe, every valid step after a poisoned
    /// one handled normally.
    #[test]
    fn long_sequences_with_poisoned_steps(
        seed in 0u64..1_000_000,
        len in 100usize..600,
        rate in 0.0f64..0.5,
        plan in prop::collection::vec(prop::collection::vec((0..FIELDS, 0..POISON.len()), 1..=6), 64),
    ) {
        let mut ctrl = Controller::new(model(), Settings::default(), &[egg([0.0, 0.08, 0.0])]).unwrap();
        let mut g = Gen(seed);
        let mut prev_poisoned = false;
        for k in 0..len {
            let wrench = k % 7 == 3;
            let base = valid_input(k as f64 * DT, &mut g, wrench);
            let roll = 0.5 * (g.next() + 1.0);
            if roll < rate {
                let p = &plan[(k * 31 + seed as usize) % plan.len()];
                poisoned_step(&mut ctrl, base, p);
                prev_poisoned = true;
            } else {
                let c = ctrl.step(&base);
                check_command(&ctrl, &c, &format!("valid step {k}"));
                prop_assert!(
                    !is_fault(c.record.status),
                    "valid step {} (after a poisoned one: {}) gave {}",
                    k, prev_poisoned, c.record.status.as_str()
                );
                prev_poisoned = false;
            }
        }
    }
}

/// Sensor dropouts in closed loop: while the operator pushes toward the egg, one step in 37
/// carries a NaN (in a field that cycles through all 32) and one in 53 a joint-velocity spike
/// (q̇ᵢ = 3 rad/s, above the Panda's limits). The loop goes on, the tool stays out of the egg.
/// (A *huge* finite spike is not survivable by the plant: see the open finding on plausibility
/// checks in docs/robustness.md.)
#[test]
fn closed_loop_with_sensor_dropouts_stays_out_of_the_obstacle() {
    let egg = egg([0.0, 0.1, 0.0]);
    let c = center(&egg);
    let mut ctrl = Controller::new(model(), Settings::default(), &[egg]).unwrap();
    let (mut faults, mut constrained, mut min_margin) = (0, 0, f64::INFINITY);
    closed_loop(
        &mut ctrl,
        q0(),
        4000,
        |_| hold_start(),
        |t, rho, _| {
            let f = if (0.5..3.0).contains(&t) {
                (c - rho) * 600.0
            } else {
                Vector3::zeros()
            };
            f * (80.0 / f.norm().max(80.0))
        },
        |k, inp| {
            if k % 37 == 36 {
                set_field(inp, (k / 37) % FIELDS, f64::NAN);
            }
            if k % 53 == 52 {
                inp.qd[k % 6] = 3.0;
            }
        },
        |k, cmd, ctrl| {
            check_command(ctrl, cmd, &format!("step {k}"));
            let r = &cmd.record;
            if is_fault(r.status) {
                faults += 1;
            } else {
                min_margin = min_margin.min(r.min_margin());
                if r.active() {
                    constrained += 1;
                }
            }
            if k % 37 == 0 && k > 0 {
                assert!(!is_fault(r.status), "no recovery at step {k}");
            }
        },
    );
    println!("{faults} faults, {constrained} constrained steps, min margin {min_margin:e} m");
    // (A spike step that falls on a NaN step in q̇ overwrites the NaN: ≥ 100, not 108.)
    assert!(faults >= 100 && constrained > 500);
    // The filter lets the pushed tool settle on the boundary (h → 0 with s → 0⁺); sampling
    // and the 1 ms fault steps leave it within a micrometre of it (measured: −2.8·10⁻⁷ m).
    assert!(
        min_margin >= -1e-5,
        "the tool entered the egg: margin {min_margin}"
    );
}

/// BUG (open, see docs/robustness.md): a huge but finite input is taken as valid and can charge
/// the tank far above `T̄` (or to +∞) in one step, which voids the passivity budget for the rest
/// of the run. What we want: the tank stays within `[δ, T̄ + one period's storage]`.
#[test]
fn huge_finite_inputs_keep_the_tank_bounded() {
    let tank_max = |s: &Settings| s.tank.upper_bound.max(s.tank.initial_energy) + 0.1;
    let mut r = hold_start();
    r.position.y -= 0.01;
    let mut failures = Vec::new();
    // (a) one sample of q̇₁ = 100 rad/s (46× the Panda's limit), nothing else.
    // (b) one sample of a 10⁶ N wrench estimate toward the egg, the tool at rest 1 cm from its
    //     reference: K' is raised without payment (tank_limit), and the release on the next
    //     step is refunded.
    // (c) one sample of a 10²⁰ N wrench: λ_min(K') is computed negative by round-off, α < 0,
    //     P_D ∝ α² charges the tank.
    // (d) below.
    for (name, qd, wrench) in [
        (
            "q̇₁ = 100 rad/s",
            JointVec::<6>::new(100.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            Vec6::zeros(),
        ),
        (
            "F̂_y = 1e6 N",
            JointVec::zeros(),
            Vec6::new(0.0, 1e6, 0.0, 0.0, 0.0, 0.0),
        ),
        (
            "F̂_y = 1e20 N",
            JointVec::zeros(),
            Vec6::new(0.0, 1e20, 0.0, 0.0, 0.0, 0.0),
        ),
    ] {
        let s = Settings::default();
        let mut ctrl = Controller::new(model(), s.clone(), &[egg([0.0, 0.1, 0.0])]).unwrap();
        for (k, (qd, w)) in [(qd, wrench), (JointVec::zeros(), Vec6::zeros())]
            .into_iter()
            .enumerate()
        {
            ctrl.step(&StepInput {
                time: k as f64 * DT,
                q: q0(),
                qd,
                external: ExternalEstimate::Wrench(w),
                reference: r,
            });
            let bounded = ctrl.tank_energy() <= tank_max(&s);
            if !bounded {
                failures.push(format!(
                    "{name}: T = {:e} J after step {k}",
                    ctrl.tank_energy()
                ));
            }
        }
    }
    // (d) the states of `Gen(16)` near the start pose, one sample with τ̂₅ = 10¹⁵⁴: tank_limit
    //     with T capped at δ, then T = +∞ on the next (valid) step.
    let s = Settings::default();
    let mut ctrl = Controller::new(model(), s.clone(), &[egg([0.0, 0.1, 0.0])]).unwrap();
    let mut g = Gen(16);
    for k in 0..3 {
        let mut inp = StepInput {
            time: k as f64 * DT,
            q: q0() + g.vec6(0.1),
            qd: g.vec6(0.5),
            external: ExternalEstimate::JointTorque(g.vec6(5.0)),
            reference: hold_start(),
        };
        if k == 0 {
            set_field(&mut inp, 16, 1e154);
        }
        ctrl.step(&inp);
        let bounded = ctrl.tank_energy() <= tank_max(&s);
        if !bounded {
            failures.push(format!(
                "τ̂₅ = 1e154 (Gen(16)): T = {:e} J after step {k}",
                ctrl.tank_energy()
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

// ---------------------------------------------------------------------------------------------
// A start inside the obstacle.
// ---------------------------------------------------------------------------------------------

/// Tolerance of "h increases monotonically" from the sampling period. Over one period the QP
/// makes `ḣ(t_k) ≥ γ |h_k|^Z > 0` with the exact model (the plant here *is* the model, so the
/// prediction is exact up to the QP's KKT residual ε_qp ≤ 1e-9); the torque is held for `dt`
/// (zero-order hold), so `h_{k+1} − h_k = dt ḣ(t_k) + R` with `R ≥ ½ dt² min ḧ` (Taylor with
/// the Lagrange remainder). Hence `h_{k+1} ≥ h_k − ½ dt² Ḧ − dt ε_qp` with Ḧ a bound on `−ḧ`
/// over the step (only a negative ḧ can make h fall; the square root of (31) is convex inside
/// the sphere and only adds). The largest `−ḧ` comes from the first milliseconds when the
/// impedance pulls the tool out: the tool accelerates from rest at ~13 m/s² and the damping
/// `D` cuts that acceleration with the time constant `m/D` ≈ 20 ms, `ḧ ≈ −a D/m` ~ −10³ m/s³
/// (measured: 4.2·10³ m/s³). We take Ḧ = 10⁴ m/s³ and check the premise on the run (the
/// largest `−(h_{k+1} − 2h_k + h_{k−1}) / dt²` measured until h ≥ 0 must stay below it), so
/// the tolerance is ½ · 10⁻⁶ · 10⁴ + 10⁻¹² ≈ 5·10⁻³ m/s. (Measured: h never decreased at all,
/// the largest decrease is reported.)
const HDDOT_BOUND: f64 = 1e4;
const H_TOL: f64 = 0.5 * DT * DT * HDDOT_BOUND + DT * 1e-9;

/// The per-step checks while the tool starts inside: flags, monotone `h` until `h ≥ 0`,
/// effort limits. Returns (step at which h ≥ 0, largest measured |ḧ| inside, largest |τᵢ|/limit).
struct InsideRun {
    h: Vec<f64>,
    margin: Vec<f64>,
    crossed: Option<usize>,
    max_hddot: f64,
    max_decrease: f64,
    max_effort_ratio: f64,
}

fn run_started_inside(
    form: DynamicsForm,
    reference: impl Fn(f64) -> Reference,
    steps: usize,
) -> InsideRun {
    let egg = egg([0.0, 0.03, 0.0]); // D_s = 0.05: the tool starts 2 cm inside.
    let mut ctrl = Controller::new(
        model(),
        Settings {
            form,
            ..Settings::default()
        },
        &[egg],
    )
    .unwrap();
    let mut run = InsideRun {
        h: Vec::new(),
        margin: Vec::new(),
        crossed: None,
        max_hddot: 0.0,
        max_decrease: 0.0,
        max_effort_ratio: 0.0,
    };
    let eff = ctrl.model().limits().effort;
    closed_loop(
        &mut ctrl,
        q0(),
        steps,
        reference,
        |_, _, _| Vector3::zeros(),
        |_, _| {},
        |k, cmd, ctrl| {
            check_command(ctrl, cmd, &format!("{form:?} step {k}"));
            let r = &cmd.record;
            assert!(
                !is_fault(r.status),
                "{form:?}: {} at step {k}",
                r.status.as_str()
            );
            let (h, s) = (r.h[0], r.margin[0]);
            if k == 0 {
                assert!((s + 0.02).abs() < 1e-12, "start margin {s}");
                // "Started unsafe": both flags on the very first record.
                assert!(
                    r.flags.contains(StepFlag::Unsafe) && r.flags.contains(StepFlag::AtBoundary),
                    "first record: {}",
                    r.flags
                );
            }
            assert_eq!(r.flags.contains(StepFlag::AtBoundary), s <= 0.0, "step {k}");
            assert_eq!(r.flags.contains(StepFlag::Unsafe), h < 0.0, "step {k}");
            assert!(!r.flags.contains(StepFlag::EffortLimit), "step {k}");
            for i in 0..6 {
                run.max_effort_ratio = run.max_effort_ratio.max(cmd.tau[i].abs() / eff[i]);
            }
            if run.crossed.is_none() {
                if let Some(&prev) = run.h.last() {
                    run.max_decrease = run.max_decrease.max(prev - h);
                    assert!(
                        h >= prev - H_TOL,
                        "{form:?}: h fell from {prev} to {h} at step {k} while inside"
                    );
                }
                if run.h.len() >= 2 {
                    let n = run.h.len();
                    // Only a negative ḧ can make h fall: track −ḧ.
                    let dd = -(h - 2.0 * run.h[n - 1] + run.h[n - 2]) / (DT * DT);
                    run.max_hddot = run.max_hddot.max(dd);
                }
                if h >= 0.0 {
                    run.crossed = Some(k);
                }
            }
            run.h.push(h);
            run.margin.push(s);
        },
    );
    assert!(
        run.max_hddot < HDDOT_BOUND,
        "{form:?}: the premise of the tolerance fails: −ḧ up to {}",
        run.max_hddot
    );
    assert!(run.max_effort_ratio <= 1.0);
    run
}

/// Started 2 cm inside, no operator, the reference held at the start (inside, so the
/// impedance pulls the tool in): the filter alone pushes it out. `h` increases monotonically
/// at the rate the barrier condition asks, `ḣ = γ |h|^Z`, i.e. along
/// `h(t) = −(h₀⁻² + 2γt)^{−1/2}` for Z = 3 — an asymptotic approach: `h` → 0⁻ and the tool
/// does not leave the safe-set complement in finite time while the reference stays inside
/// (open finding in docs/robustness.md). The flags say `unsafe|at_boundary` on every step.
#[test]
fn started_inside_with_the_reference_inside_is_pushed_out_at_the_barrier_rate() {
    let s = Settings::default();
    assert_eq!((s.z, s.gamma), (3, 1.0));
    // Exact6 is left out: it corrects the moments too, and the rotation that adds lets the tool
    // leave (h ≥ 0 after about 2.6 s), so the asymptotic approach asserted here is that of the
    // forms that correct the force only.
    for form in DynamicsForm::ALL
        .into_iter()
        .filter(|f| *f != DynamicsForm::Exact6)
    {
        let steps = 3000;
        let run = run_started_inside(form, |_| hold_start(), steps);
        let h0 = run.h[0];
        assert!(
            (h0 + (2.0 * 10.0 * 0.02f64).sqrt()).abs() < 1e-9,
            "h₀ = {h0}"
        );
        // The paper form predicts v̇ from the 3×3 blocks only, so the true ḣ is not the one the
        // QP asked for: it is only checked for monotonicity.
        for k in (0..steps)
            .step_by(100)
            .filter(|_| form == DynamicsForm::Exact)
        {
            let t = k as f64 * DT;
            let ode = -1.0 / (1.0 / (h0 * h0) + 2.0 * s.gamma * t).sqrt();
            // The QP keeps ḣ ≥ γ|h|³: h stays above the ODE's solution (to the discretisation).
            assert!(
                run.h[k] >= ode - 1e-3,
                "{form:?}: h({t}) = {} below the barrier rate {ode}",
                run.h[k]
            );
            // …and the filter does no more than it must (within 5 %).
            assert!(run.h[k] <= ode * 0.95, "{form:?}: h({t}) = {}", run.h[k]);
        }
        let last = *run.h.last().unwrap();
        let m_last = *run.margin.last().unwrap();
        assert!(run.crossed.is_none() && last < 0.0 && m_last < 0.0);
        assert!(
            m_last > -0.01,
            "{form:?}: the tool moved out only to margin {m_last}"
        );
        println!(
            "{form:?}: h {h0:.4} → {last:.4} m/s in {} s, margin −0.02 → {m_last:.5} m, \
             max −ḧ inside {:.3} m/s³, largest decrease of h {:.1e} m/s, max |τᵢ|/limit {:.3}",
            steps as f64 * DT,
            run.max_hddot,
            run.max_decrease,
            run.max_effort_ratio
        );
    }
}

/// Started 2 cm inside, no operator, the reference 1 cm outside the sphere on the far side:
/// `h` increases monotonically until `h ≥ 0` (within 1 s), then stays ≥ 0 (to the tolerance);
/// the margin becomes ≥ 0 and stays so; the flags clear once out.
#[test]
fn started_inside_with_the_reference_outside_exits_and_stays_out() {
    let (p0, r0) = tool_pose(&model(), &q0());
    // Centre at p0 + 0.03 y: the nearest safe point is p0 − 0.02 y; the reference is 1 cm
    // beyond it.
    let outside = Reference {
        position: p0 - Vector3::new(0.0, 0.03, 0.0),
        orientation: r0,
        twist: Vec6::zeros(),
    };
    for form in DynamicsForm::ALL {
        let run = run_started_inside(form, |_| outside, 2000);
        let crossed = run.crossed.expect("h never reached 0");
        assert!(crossed < 1000, "{form:?}: h ≥ 0 only at step {crossed}");
        let after_h = run.h[crossed..]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        assert!(after_h >= -H_TOL, "{form:?}: h = {after_h} after crossing");
        let out = run
            .margin
            .iter()
            .position(|s| *s >= 0.0)
            .expect("never left");
        let after_m = run.margin[out..]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        assert!(after_m >= -1e-6, "{form:?}: re-entered, margin {after_m}");
        assert!(*run.margin.last().unwrap() > 0.005);
        println!(
            "{form:?}: h ≥ 0 at step {crossed}, margin ≥ 0 at step {out}, min h after {after_h:.2e}, \
             max −ḧ inside {:.3} m/s³, largest decrease of h until h ≥ 0 {:.1e} m/s, max |τᵢ|/limit {:.3}",
            run.max_hddot, run.max_decrease, run.max_effort_ratio
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Singular and near-singular Jacobians.
// ---------------------------------------------------------------------------------------------

/// One state sweep `q(t) = q_a + (q_b − q_a) t/T` (q̇ consistent) through a singularity of
/// panda6: every command safe, the status and flags follow the condition number of J, and the
/// status is normal again once past it.
fn sweep_through(name: &str, qa: JointVec<6>, qb: JointVec<6>, exact: Option<JointVec<6>>) {
    let s = Settings::default();
    let (fault_above, flag_above) = (
        s.max_jacobian_condition,
        s.max_jacobian_condition.min(1e4) * 0.1,
    );
    let mut ctrl = Controller::new(model(), s, &[egg([0.0, 0.1, 0.0])]).unwrap();
    let steps = 1000;
    let qd = (qb - qa) / (steps as f64 * DT);
    let (mut faults, mut ill, mut worst) = (0, 0, 0.0f64);
    let mut inputs: Vec<JointVec<6>> = (0..=steps)
        .map(|k| qa + (qb - qa) * (k as f64 / steps as f64))
        .collect();
    if let Some(q) = exact {
        inputs.insert(steps / 2, q);
    }
    for (k, q) in inputs.iter().enumerate() {
        let inp = StepInput {
            time: k as f64 * DT,
            q: *q,
            qd,
            external: ExternalEstimate::JointTorque(JointVec::repeat(0.5)),
            reference: hold_start(),
        };
        let cmd = ctrl.step(&inp);
        let what = format!("{name}: step {k}, q = {:?}", q.as_slice());
        check_command(&ctrl, &cmd, &what);
        let r = &cmd.record;
        let cond = ctrl.data().jacobian_condition;
        worst = worst.max(cond);
        if cond > fault_above {
            assert_eq!(
                r.status,
                StepStatus::Fault(FaultReason::SingularJacobian),
                "{what}: cond {cond:e}"
            );
            faults += 1;
        } else {
            assert!(
                !is_fault(r.status),
                "{what}: {} at cond {cond:e}",
                r.status.as_str()
            );
            assert_eq!(
                r.flags.contains(StepFlag::IllConditioned),
                cond > flag_above,
                "{what}: cond {cond:e}, flags {}",
                r.flags
            );
            if cond > flag_above {
                ill += 1;
            }
            assert!(r.h[0].is_finite() && r.kd.iter().all(|x| x.is_finite()));
        }
    }
    println!("{name}: max cond {worst:.2e}, {faults} faults, {ill} ill-conditioned steps");
    assert!(
        faults > 0 && ill > 0,
        "{name}: the sweep missed the singularity"
    );
    // Past the singularity: normal again, and back at the start pose too.
    let back = ctrl.step(&StepInput {
        time: (inputs.len() + 1) as f64 * DT,
        q: q0(),
        qd: JointVec::zeros(),
        external: ExternalEstimate::JointTorque(JointVec::zeros()),
        reference: hold_start(),
    });
    assert!(!is_fault(back.record.status), "{name}: no recovery");
}

/// panda6's singularities within its joint limits (cond(J) found by sweeping each joint from
/// the start pose): q2 = 0 (joints 1 and 3 aligned: rank 5, cond = ∞ exactly at 0), q5 = ±π/2
/// (the wrist, cond 6·10⁸: with joint 7 locked, joint 6's axis then lines up with joint 4's
/// offset) and q4 ≈ −0.468 (the elbow stretched to where the wrist centre lines up with the
/// shoulder, cond 3.4·10⁴). q5 = 0 is *not* singular for panda6 (cond 15).
#[test]
fn state_sweeps_through_the_singularities_fault_or_flag_and_recover() {
    let q = q0();
    let with = |i: usize, v: f64| {
        let mut x = q;
        x[i] = v;
        x
    };
    sweep_through(
        "q2 through 0 (joints 1 and 3 aligned)",
        with(1, -0.3),
        with(1, 0.3),
        Some(with(1, 0.0)),
    );
    sweep_through(
        "q5 through π/2 (wrist)",
        with(4, std::f64::consts::FRAC_PI_2 - 0.3),
        with(4, std::f64::consts::FRAC_PI_2 + 0.3),
        Some(with(4, std::f64::consts::FRAC_PI_2)),
    );
    sweep_through(
        "q4 through −0.468 (stretched elbow)",
        with(3, -0.9),
        with(3, -0.2),
        None,
    );
    // q5 = 0 is regular on panda6.
    let mut ctrl = Controller::new(model(), Settings::default(), &[]).unwrap();
    let mut x = q;
    x[4] = 0.0;
    let c = ctrl.step(&StepInput {
        time: 0.0,
        q: x,
        qd: JointVec::zeros(),
        external: ExternalEstimate::JointTorque(JointVec::zeros()),
        reference: hold_start(),
    });
    assert!(!is_fault(c.record.status) && !c.record.flags.contains(StepFlag::IllConditioned));
}

/// Closed loop: the reference is driven 0.8 m up, out of reach, over 2 s; the impedance
/// stretches the arm into the elbow singularity: ILL_CONDITIONED, then Fault(SingularJacobian)
/// with the safe command (gravity compensation + joint damping, finite, within the limits).
/// The safe command holds the arm where it is: it stays in the fault even after the reference
/// has come back (open finding: the fault does not lead out of the singularity by itself). The
/// operator then pulls the tool back toward the start (hand-guiding, which the fault's
/// gravity compensation allows): the controller recovers and holds the start again.
#[test]
fn closed_loop_into_the_stretched_arm_singularity_faults_safely_and_recovers_by_hand() {
    let m = model();
    let (p0, r0) = tool_pose(&m, &q0());
    let mut ctrl = Controller::new(m, Settings::default(), &[]).unwrap();
    let up = Vector3::new(0.0, 0.0, 0.8);
    let reference = move |t: f64| {
        let s = if t < 2.0 {
            t / 2.0
        } else if t < 4.0 {
            1.0
        } else if t < 6.0 {
            (6.0 - t) / 2.0
        } else {
            0.0
        };
        Reference {
            position: p0 + up * s,
            orientation: r0,
            twist: Vec6::zeros(),
        }
    };
    // The operator grasps the tool at 7 s and pulls it to the start for 2 s.
    let hand = move |t: f64, rho: &Vector3<f64>, v: &Vector3<f64>| {
        if (7.0..9.0).contains(&t) {
            let f = (p0 - rho) * 150.0 - v * 30.0;
            f * (40.0 / f.norm().max(40.0))
        } else {
            Vector3::zeros()
        }
    };
    let mut first_ill = None;
    let mut first_fault = None;
    let mut stuck_at_6_9 = true;
    let mut statuses = Vec::new();
    let mut last = None;
    closed_loop(
        &mut ctrl,
        q0(),
        12000,
        reference,
        hand,
        |_, _| {},
        |k, cmd, ctrl| {
            check_command(ctrl, cmd, &format!("step {k}"));
            let r = &cmd.record;
            if r.flags.contains(StepFlag::IllConditioned) && first_ill.is_none() {
                first_ill = Some(k);
            }
            if r.status == StepStatus::Fault(FaultReason::SingularJacobian) && first_fault.is_none()
            {
                first_fault = Some(k);
            }
            if (6000..6900).contains(&k) && !is_fault(r.status) {
                stuck_at_6_9 = false;
            }
            statuses.push(r.status);
            last = Some(*r);
        },
    );
    let (ill, fault) = (
        first_ill.expect("never ill"),
        first_fault.expect("never faulted"),
    );
    assert!(ill < fault, "ill-conditioned at {ill}, fault at {fault}");
    println!("ill-conditioned from step {ill}, fault from step {fault}");
    // Documented behaviour (open finding): still in the fault after the reference came back.
    assert!(
        stuck_at_6_9,
        "the safe command left the singularity by itself"
    );
    // Recovery by hand: normal for the last 2 s, back at the start.
    assert!(statuses[10000..].iter().all(|s| !is_fault(*s)));
    let last = last.unwrap();
    let err = (last.rho - p0).norm();
    assert!(err < 0.01, "tool {err} m from the start at the end");
}

// ---------------------------------------------------------------------------------------------
// A tank that would run dry.
// ---------------------------------------------------------------------------------------------

fn tiny_tank() -> Settings {
    Settings {
        tank: TankSettings {
            initial_energy: 0.11,
            lower_bound: 0.1,
            upper_bound: 0.2,
        },
        ..Settings::default()
    }
}

/// One step with the tiny tank and the egg at 10 cm: the tool at `q0` moving at `v_y` (m/s)
/// along y (toward the egg for `v_y > 0`), its reference 1 cm behind it (fixed), and a wrench
/// estimate of `f_y` (N) toward the egg.
fn one_step_on_the_tiny_tank(v_y: f64, f_y: f64) -> (Controller<6>, Command<6>) {
    let m = model();
    let mut d = Data::new(&m);
    compute_all_terms(&m, &mut d, &q0(), &JointVec::zeros());
    let qd = d.jacobian_inverse * Vec6::new(0.0, v_y, 0.0, 0.0, 0.0, 0.0);
    let mut ctrl = Controller::new(m, tiny_tank(), &[egg([0.0, 0.1, 0.0])]).unwrap();
    let mut r = hold_start();
    r.position.y -= 0.01;
    let cmd = ctrl.step(&StepInput {
        time: 0.0,
        q: q0(),
        qd,
        external: ExternalEstimate::Wrench(Vec6::new(0.0, f_y, 0.0, 0.0, 0.0, 0.0)),
        reference: r,
    });
    (ctrl, cmd)
}

/// A tiny tank (T₀ = 0.11 J, δ = 0.1 J, T̄ = 0.2 J) and an operator hammering the tool toward
/// the egg (150 N, then 45 N, alternating every 50 ms, for 4 s): the stiffenings cost more than
/// the tank holds, so the steps report the fallbacks — damping_increased where more damping can
/// take the correction, decomposition_failed where the correction's power is booked directly
/// (the mechanisms are pinned one by one by the next tests) — and no step needs the clamp at δ
/// (its unclamped balance stays ≥ δ, no tank_limit); every status is reported (constrained
/// while pushed), and the egg is never entered.
#[test]
fn a_tank_that_would_run_dry_never_needs_its_clamp() {
    let s = tiny_tank();
    let delta = s.tank.lower_bound;
    let egg = egg([0.0, 0.1, 0.0]);
    let c = center(&egg);
    let mut ctrl = Controller::new(model(), s.clone(), &[egg]).unwrap();
    let mut counts = std::collections::BTreeMap::<&str, usize>::new();
    let (mut t_min, mut t_max, mut m_min) = (f64::INFINITY, 0.0f64, f64::INFINITY);
    let mut prev_t = s.tank.initial_energy;
    let mut worst_rise = (0.0, 0.0, 0.0, 0);
    closed_loop(
        &mut ctrl,
        q0(),
        4000,
        |_| hold_start(),
        |t, rho, _| {
            let k = (t / DT).round() as usize;
            let size = if (k / 50).is_multiple_of(2) {
                150.0
            } else {
                45.0
            };
            (c - rho).normalize() * size
        },
        |_, _| {},
        |k, cmd, ctrl| {
            check_command(ctrl, cmd, &format!("step {k}"));
            let r = &cmd.record;
            assert!(
                r.tank_balance >= delta && !r.flags.contains(StepFlag::TankLimit),
                "balance {} < δ at step {k} ({})",
                r.tank_balance,
                r.flags
            );
            for f in [
                StepFlag::DampingIncreased,
                StepFlag::TankLimit,
                StepFlag::DecompositionFailed,
            ] {
                if r.flags.contains(f) {
                    *counts.entry(f.as_str()).or_default() += 1;
                }
            }
            *counts.entry(r.status.as_str()).or_default() += 1;
            t_min = t_min.min(r.tank_energy);
            t_max = t_max.max(r.tank_energy);
            m_min = m_min.min(r.min_margin());
            if r.tank_energy - prev_t > worst_rise.0 {
                worst_rise = (r.tank_energy - prev_t, r.p_k, r.p_d, k);
            }
            prev_t = r.tank_energy;
        },
    );
    println!(
        "T ∈ [{t_min}, {t_max}] J (δ = 0.1, T̄ = 0.2), min margin {m_min:.4} m, {counts:?}; \
         largest one-step rise {:.4} J at step {} (P_K = {:.1} W, P_D = {:.3} W)",
        worst_rise.0, worst_rise.3, worst_rise.1, worst_rise.2
    );
    // Which of the two answers a dry tank gets depends on how much damping may be added
    // (`max_damping_factor`) and on the motion: both are reported, together on many steps.
    let count = |k: &str| counts.get(k).copied().unwrap_or(0);
    assert!(
        count("damping_increased") + count("decomposition_failed") > 100,
        "the stiffenings were affordable: {counts:?}"
    );
    assert_eq!(count("tank_limit"), 0, "{counts:?}");
    assert!(count("constrained") > 3000);
    assert!(m_min >= 0.0, "entered the egg: margin {m_min}");
    assert!(t_min >= delta, "T = {t_min} < δ");
}

/// The tool at rest, the tiny tank, a 500 N wrench estimate toward the egg: the stiffening that
/// explains the correction would cost ~2.4 J, the tank holds 0.01 J above δ and no damping can
/// act on a tool at rest; but a correction on a tool at rest (fixed reference) does no work:
/// booked directly (`P_u = eᵀΔu = 0`), decomposition_failed without tank_limit, status
/// constrained, and the tank keeps its 0.11 J exactly (nothing dissipated, nothing drawn).
#[test]
fn a_push_at_rest_on_a_dry_tank_books_the_correction_directly() {
    let (ctrl, cmd) = one_step_on_the_tiny_tank(0.0, 500.0);
    check_command(&ctrl, &cmd, "500 N at rest");
    let r = &cmd.record;
    assert_eq!(r.status, StepStatus::Constrained);
    assert!(
        r.flags.contains(StepFlag::DecompositionFailed) && !r.flags.contains(StepFlag::TankLimit),
        "{}",
        r.flags
    );
    assert!(r.du.norm() > 100.0, "|Δu| = {}", r.du.norm());
    assert_eq!((r.p_u, r.p_d, r.p_k), (0.0, 0.0, 0.0));
    assert_eq!(ctrl.tank_energy(), 0.11);
}

/// The tool moving away from the egg at 0.3 m/s (fixed reference), the tiny tank, a 500 N
/// wrench estimate toward the egg: the correction pushes the tool along its motion, so it does
/// work on the arm, `P_u dt = eᵀΔu dt ≈ 0.3 · |Δu| · 1 ms` ≫ the 0.01 J above δ, and no damping can
/// produce a force along the motion: tank_limit, the only case in which the clamp holds T at δ.
#[test]
fn a_push_along_the_motion_on_a_dry_tank_reports_tank_limit() {
    let (ctrl, cmd) = one_step_on_the_tiny_tank(-0.3, 500.0);
    check_command(&ctrl, &cmd, "500 N along the motion");
    let r = &cmd.record;
    assert_eq!(r.status, StepStatus::Constrained);
    assert!(r.flags.contains(StepFlag::TankLimit), "{}", r.flags);
    assert!(r.tank_balance < 0.1, "balance {}", r.tank_balance);
    assert_eq!(ctrl.tank_energy(), 0.1);
}

/// The tool moving toward the egg at 0.3 m/s, the tiny tank, a 60 N wrench estimate toward the
/// egg: the stiffening would cost more than the 0.01 J the tank holds above δ, but the motion
/// opposes the correction, so damping takes the rest: damping_increased, T ≥ δ, constrained.
#[test]
fn a_push_while_moving_on_a_dry_tank_increases_the_damping() {
    let (ctrl, cmd) = one_step_on_the_tiny_tank(0.3, 60.0);
    check_command(&ctrl, &cmd, "60 N while moving");
    assert_eq!(cmd.record.status, StepStatus::Constrained);
    assert!(
        cmd.record.flags.contains(StepFlag::DampingIncreased),
        "{}",
        cmd.record.flags
    );
    assert!(cmd.record.stiffness_share < 1.0);
    assert!(ctrl.tank_energy() >= 0.1);
}

/// BUG/finding (open, see docs/robustness.md): `T̄` is only a storage switch (φ = 0 at or above
/// it); below it a whole step's refund of a stiffness release (σ = φ = 1, −P_K dt) is credited
/// at once, so the tank overshoots `T̄` by that refund: with the tiny tank of the previous tests
/// T reaches ~2 J = 10 T̄. What we want: `T ≤ T̄` plus at most one period's dissipation.
#[test]
fn the_tank_stays_below_its_upper_bound() {
    let s = tiny_tank();
    let egg = egg([0.0, 0.1, 0.0]);
    let c = center(&egg);
    let mut ctrl = Controller::new(model(), s.clone(), &[egg]).unwrap();
    let mut prev = s.tank.initial_energy;
    closed_loop(
        &mut ctrl,
        q0(),
        4000,
        |_| hold_start(),
        |t, rho, _| {
            let k = (t / DT).round() as usize;
            (c - rho).normalize()
                * if (k / 50).is_multiple_of(2) {
                    150.0
                } else {
                    45.0
                }
        },
        |_, _| {},
        |k, cmd, _| {
            let r = &cmd.record;
            let allowed = s.tank.upper_bound.max(prev) + DT * r.p_d.max(0.0) + 1e-12;
            assert!(
                r.tank_energy <= allowed,
                "T = {} > {allowed} at step {k} (P_K = {}, P_D = {})",
                r.tank_energy,
                r.p_k,
                r.p_d
            );
            prev = r.tank_energy;
        },
    );
}

// ---------------------------------------------------------------------------------------------
// Time.
// ---------------------------------------------------------------------------------------------

/// Time stamps that repeat, go backwards, jump ahead (50 ms, 1 s, 10⁹ s), far back (−10⁹ s) or
/// barely move: the step is flagged time_irregular exactly when `|Δt − dt| > dt/2`, and
/// otherwise nothing changes — the controller integrates with its configured `dt`, so the
/// commands, records (but the flag) and tank are bit for bit those of the same inputs with
/// regular time stamps; the tank stays ≥ δ. After a NaN time (a fault), the next step is
/// flagged too.
#[test]
fn irregular_time_stamps_are_flagged_and_change_nothing_else() {
    let offsets: [f64; 16] = [
        0.0,
        1e-3,
        1e-3,
        0.5e-3,
        50.5e-3,
        51.5e-3,
        1.0515,
        1.051_501,
        1.052_901,
        1.054_501,
        1.055_101,
        1.055_501,
        -1e9,
        1e9,
        1e9 + 1e-3,
        1e9 + 2e-3,
    ];
    let mut a = Controller::new(model(), tiny_tank(), &[egg([0.0, 0.06, 0.0])]).unwrap();
    let mut b = a.clone();
    let mut g = Gen(11);
    let mut flagged = 0;
    for round in 0..20 {
        for (i, &t) in offsets.iter().enumerate() {
            let k = round * offsets.len() + i;
            let mut inp = valid_input(k as f64 * DT, &mut g, false);
            inp.external = ExternalEstimate::Wrench(Vec6::new(0.0, 60.0, 0.0, 0.0, 0.0, 0.0));
            let ca = a.step(&inp);
            let t_b = t + round as f64 * 3e9;
            let prev_b = if i > 0 {
                offsets[i - 1] + round as f64 * 3e9
            } else if round > 0 {
                offsets[offsets.len() - 1] + (round - 1) as f64 * 3e9
            } else {
                f64::NAN
            };
            let cb = b.step(&StepInput { time: t_b, ..inp });
            check_command(&b, &cb, &format!("t = {t_b}"));
            let regular = ((t_b - prev_b) - DT).abs() <= 0.5 * DT;
            let irregular = k > 0 && !regular;
            assert_eq!(
                cb.record.flags.contains(StepFlag::TimeIrregular),
                irregular,
                "t = {t_b} after {prev_b}"
            );
            flagged += irregular as usize;
            assert!(!ca.record.flags.contains(StepFlag::TimeIrregular) || k == 0);
            let mut rb = cb.record;
            rb.flags.remove(StepFlag::TimeIrregular);
            rb.time = ca.record.time;
            assert_eq!(ca.tau, cb.tau, "t = {t_b}");
            assert_eq!(ca.record, rb, "t = {t_b}");
            assert_eq!(a.tank_energy(), b.tank_energy());
        }
    }
    assert!(flagged > 20 * 8, "{flagged} flagged");
    // A NaN time is a fault; the step after it is flagged.
    let mut inp = valid_input(0.0, &mut g, false);
    inp.time = f64::NAN;
    let c = b.step(&inp);
    assert_eq!(
        c.record.status,
        StepStatus::Fault(FaultReason::NonFiniteInput)
    );
    inp.time = 1.0;
    let c = b.step(&inp);
    assert!(!is_fault(c.record.status) && c.record.flags.contains(StepFlag::TimeIrregular));
}

/// `dt` = 0, negative, non-finite or above 0.1 s is rejected by `validate()` (and so by
/// `Controller::new`), the error naming `dt` and the value.
#[test]
fn invalid_control_periods_are_rejected() {
    for dt in [
        0.0,
        -0.0,
        -1e-3,
        -1.0,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        0.2,
    ] {
        let s = Settings {
            dt,
            ..Settings::default()
        };
        let e = s.validate().expect_err(&format!("dt = {dt}")).to_string();
        assert!(e.contains("dt") && e.contains(&format!("{dt:?}")), "{e}");
        let e = Controller::new(model(), s, &[]).unwrap_err().to_string();
        assert!(e.contains("dt"), "{e}");
    }
    for dt in [1e-6, 1e-3, 0.1] {
        assert!(Settings {
            dt,
            ..Settings::default()
        }
        .validate()
        .is_ok());
    }
}

/// A subnormal `dt` (5e-324), with which `P_K = ½ Δξᵀ ΔK' Δξ / dt` would overflow and the tank
/// become +∞ within two steps, is rejected by `validate()` (control periods below 1 µs are), the
/// error naming `dt` and the value; so the controller is never built with it.
#[test]
fn a_subnormal_control_period_is_rejected_or_harmless() {
    let s = Settings {
        dt: 5e-324,
        ..Settings::default()
    };
    let e = s.validate().expect_err("a subnormal dt").to_string();
    assert!(e.contains("dt") && e.contains("5e-324"), "{e}");
    assert!(Controller::new(model(), s, &[]).is_err());
}
