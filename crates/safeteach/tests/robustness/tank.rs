//! A tank that would run dry, and its upper bound.

use super::helpers::*;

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
