//! Time: irregular time stamps and invalid control periods.

use super::helpers::*;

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
    // A NaN time is only a time stamp: flagged, filtered as usual; the step after it is
    // flagged too.
    let mut inp = valid_input(0.0, &mut g, false);
    inp.time = f64::NAN;
    let c = b.step(&inp);
    assert!(!is_fault(c.record.status) && c.record.flags.contains(StepFlag::TimeIrregular));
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
