//! Poisoned inputs: every field, several at once, long sequences, sensor dropouts, huge finite values.

use super::helpers::*;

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
                let flags = cmd.record.flags;
                if field < 12 {
                    // q or q̇ not finite, or beyond any arm's (|v| ≥ 10⁶): the one fault.
                    assert_eq!(
                        status,
                        StepStatus::Fault(FaultReason::InvalidState),
                        "{what}"
                    );
                } else {
                    assert!(!is_fault(status), "{what}: {}", status.as_str());
                    let expected = match field {
                        12..=17 => StepFlag::EstimateClamped,
                        18..=30 => StepFlag::ReferenceHeld,
                        _ => StepFlag::TimeIrregular,
                    };
                    // A non-finite or huge estimate is held or clamped; a non-finite, non-unit,
                    // far (≥ 10⁶ m) or fast reference is held; a poisoned time is irregular.
                    if field != 31 || !v.is_finite() || v.abs() > 1.0 {
                        assert!(flags.contains(expected), "{what}: flags {flags}");
                    }
                    if (12..=17).contains(&field) {
                        huge_accepted.insert(field_name(field));
                    }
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
    // Every field of the estimate was poisoned and handled without a fault.
    assert_eq!(huge_accepted.len(), 6, "{huge_accepted:?}");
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
    // Only the joint state (fields 0..12) can fault: every poison value is non-finite or
    // beyond any arm's (|v| ≥ 10⁶).
    if last.keys().any(|f| *f < 12) {
        assert_eq!(
            cmd.record.status,
            StepStatus::Fault(FaultReason::InvalidState),
            "{what}"
        );
    } else {
        assert!(
            !is_fault(cmd.record.status),
            "{what}: {}",
            cmd.record.status.as_str()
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
    let mut nan_state = 0;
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
            if inp.q.iter().chain(inp.qd.iter()).any(|x| x.is_nan()) {
                nan_state += 1;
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
    // Only a NaN joint state faults (a NaN elsewhere is held, flagged or clamped; a speed spike
    // above the velocity limit is driven back by the limit rows).
    assert!(nan_state > 30, "{nan_state}");
    assert_eq!(faults, nan_state);
    assert!(constrained > 500);
    // The filter lets the pushed tool settle on the boundary (h → 0 with s → 0⁺); sampling
    // and the 1 ms fault steps leave it within a micrometre of it (measured: −2.8·10⁻⁷ m).
    assert!(
        min_margin >= -1e-5,
        "the tool entered the egg: margin {min_margin}"
    );
}

/// A huge but finite input (a speed spike, a huge estimate, which the step clamps) never charges
/// the tank above `T̄` plus one period's storage, which would void the passivity budget for the
/// rest of the run (it used to: docs/robustness.md).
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
