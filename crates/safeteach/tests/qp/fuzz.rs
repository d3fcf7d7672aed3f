//! Invalid input, the iteration bound, and property tests on wild values.

use super::oracle::*;
use proptest::prelude::*;

#[test]
fn invalid_input_is_reported() {
    let mut ws = Ws::new();
    let k = V::from_element(1.0);
    let a = [V::from_element(1.0); MAX + 1];
    let b = [1.0; MAX + 1];
    let sol = *ws.solve(&k, &a, &b);
    assert_eq!(sol.status, QpStatus::InvalidInput);
    assert_eq!(sol.u, V::zeros());
    let sol = *ws.solve(&k, &a[..3], &b[..2]);
    assert_eq!(sol.status, QpStatus::InvalidInput);
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut kk = k;
        kk[3] = bad;
        assert_eq!(
            ws.solve(&kk, &a[..2], &b[..2]).status,
            QpStatus::InvalidInput
        );
        let mut aa = a;
        aa[1][2] = bad;
        assert_eq!(
            ws.solve(&k, &aa[..2], &b[..2]).status,
            QpStatus::InvalidInput
        );
        let mut bb = b;
        bb[0] = bad;
        assert_eq!(
            ws.solve(&k, &a[..2], &bb[..2]).status,
            QpStatus::InvalidInput
        );
    }
    // After an invalid call the workspace still solves correctly.
    let sol = *ws.solve(&k, &a[..1], &b[..1]);
    assert_eq!(sol.status, QpStatus::Solved);
    assert!(same_u(&sol.u, &V::from_element(1.0 / 6.0), 1e-15));
}

#[test]
fn iteration_bound_is_respected() {
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    let mut ws = Ws::new();
    ws.set_max_iterations(2);
    let mut hit = 0;
    for _ in 0..500 {
        let (k, a, b, _) = random_instance(&mut rng);
        let sol = *ws.solve(&k, &a, &b);
        assert!(sol.iterations <= 2);
        match sol.status {
            QpStatus::MaxIterations => {
                hit += 1;
                assert!(sol.u.iter().all(|x| x.is_finite()));
                assert!(sol.residuals.primal.is_finite());
            }
            QpStatus::Solved => assert_kkt(&k, &a, &b, &sol, "small bound"),
            s => panic!("{s:?}"),
        }
    }
    assert!(hit > 0);
}

/// f64 values of every class: NaN, ±∞, huge, subnormal, zero and ordinary.
fn wild_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -10.0..10.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
        1 => Just(f64::MAX),
        1 => Just(-f64::MAX),
        1 => Just(f64::MIN_POSITIVE),
        1 => Just(5e-324),
        2 => (-300i32..300, -1.0..1.0f64).prop_map(|(e, m)| m * 10f64.powi(e)),
        1 => proptest::num::f64::ANY,
    ]
}

/// Ordinary finite values with extreme magnitudes (no NaN or ∞).
fn finite_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => -10.0..10.0f64,
        1 => Just(0.0),
        2 => (-300i32..300, -1.0..1.0f64).prop_map(|(e, m)| m * 10f64.powi(e)),
        1 => proptest::num::f64::NORMAL | proptest::num::f64::SUBNORMAL
            | proptest::num::f64::POSITIVE | proptest::num::f64::NEGATIVE,
    ]
}

fn check_robust(k: &V, a: &[V], b: &[f64], sol: &Sol) -> Result<(), TestCaseError> {
    let finite_data = k
        .iter()
        .chain(a.iter().flat_map(|r| r.iter()))
        .chain(b)
        .all(|x| x.is_finite());
    if !finite_data || a.len() != b.len() || a.len() > MAX {
        prop_assert_eq!(sol.status, QpStatus::InvalidInput);
    }
    prop_assert!(sol.u.iter().all(|x| x.is_finite()));
    prop_assert!(sol.lambda.iter().all(|x| x.is_finite() && *x >= 0.0));
    let r = &sol.residuals;
    for x in [r.stationarity, r.primal, r.dual, r.complementarity] {
        prop_assert!(!x.is_nan() && x >= 0.0);
    }
    match sol.status {
        QpStatus::InvalidInput => {
            prop_assert_eq!(sol.u, V::zeros());
            prop_assert!(sol.active.is_empty());
        }
        QpStatus::Infeasible => prop_assert_eq!(&sol.u, k),
        QpStatus::Solved | QpStatus::MaxIterations => {}
    }
    Ok(())
}

fn pt_config(cases: u32, seed: u64) -> PtConfig {
    PtConfig {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: None,
        ..PtConfig::default()
    }
}

proptest! {
    #![proptest_config(pt_config(4000, 0x5afe))]

    #[test]
    fn never_panics_never_nan(
        k in prop::array::uniform6(wild_f64()),
        rows in prop::collection::vec((prop::array::uniform6(wild_f64()), wild_f64()), 0..=MAX + 1),
        cut in 0usize..3,
    ) {
        let k = V::from(k);
        let a: Vec<V> = rows.iter().map(|(r, _)| V::from(*r)).collect();
        let mut b: Vec<f64> = rows.iter().map(|(_, b)| *b).collect();
        if cut == 0 && !b.is_empty() {
            b.pop(); // mismatched lengths
        }
        let mut ws = Ws::new();
        let sol = *ws.solve(&k, &a, &b);
        check_robust(&k, &a, &b, &sol)?;
        let sol = *ws.solve_warm(&k, &a, &b);
        check_robust(&k, &a, &b, &sol)?;
    }

    #[test]
    fn finite_extreme_data_gives_finite_output(
        k in prop::array::uniform6(finite_f64()),
        rows in prop::collection::vec((prop::array::uniform6(finite_f64()), finite_f64()), 0..=MAX),
    ) {
        let k = V::from(k);
        let a: Vec<V> = rows.iter().map(|(r, _)| V::from(*r)).collect();
        let b: Vec<f64> = rows.iter().map(|(_, b)| *b).collect();
        let mut ws = Ws::new();
        let sol = *ws.solve(&k, &a, &b);
        check_robust(&k, &a, &b, &sol)?;
        prop_assert!(sol.status != QpStatus::MaxIterations);
        let sol = *ws.solve_warm(&k, &a, &b);
        check_robust(&k, &a, &b, &sol)?;
    }
}
