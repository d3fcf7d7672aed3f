//! Degenerate, extreme and infeasible instances, and warm starts.

use super::oracle::*;

#[test]
fn duplicate_and_parallel_copies_of_rows_change_nothing() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut ws = Ws::new();
    for t in 0..1000 {
        let (k, a, b) = random_instance_max(&mut rng, 10);
        let base = *ws.solve(&k, &a, &b);
        // Exact duplicates and positive multiples (same half-space).
        let mut extra = Vec::new();
        for _ in 0..rng.random_range(1..=MAX - a.len()) {
            let i = rng.random_range(0..a.len());
            let c = [1.0, 1.0, 3.0, 1e-3, 1e3, 0.7][rng.random_range(0..6)];
            extra.push((a[i] * c, b[i] * c));
        }
        let (a2, b2) = with_extra_rows(&mut rng, &a, &b, &extra);
        let sol = *ws.solve(&k, &a2, &b2);
        let what = format!("duplicates {t}");
        assert_kkt(&k, &a2, &b2, &sol, &what);
        assert!(
            same_u(&sol.u, &base.u, 1e-12),
            "{what}: {:?} vs {:?}",
            sol.u,
            base.u
        );
        compare_clarabel(&k, &a2, &b2, &sol, &what);
    }
    report_deviation("duplicate_and_parallel_copies_of_rows_change_nothing");
}

#[test]
fn parallel_rows_with_different_b_keep_the_tighter_one() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut ws = Ws::new();
    for t in 0..1000 {
        let (k, a, b) = random_instance_max(&mut rng, 8);
        // Row i tightened by a parallel copy c·a_i ≤ c·(b_i − δ), plus a looser one.
        let i = rng.random_range(0..a.len());
        let delta = rng.random_range(0.0..0.3) * a[i].norm();
        let c = 10f64.powf(rng.random_range(-2.0..2.0));
        let mut a_tight = a.clone();
        let mut b_tight = b.clone();
        b_tight[i] -= delta;
        let reference = *ws.solve(&k, &a_tight, &b_tight);
        let extra = [
            (a[i] * c, (b[i] - delta) * c),
            (a[i] * (1.0 / c), (b[i] + delta) / c),
        ];
        let (a2, b2) = with_extra_rows(&mut rng, &a, &b, &extra);
        let sol = *ws.solve(&k, &a2, &b2);
        let what = format!("parallel {t}");
        assert_kkt(&k, &a2, &b2, &sol, &what);
        assert!(same_u(&sol.u, &reference.u, 1e-11), "{what}");
        compare_clarabel(&k, &a2, &b2, &sol, &what);
        a_tight.clear();
        b_tight.clear();
    }
    report_deviation("parallel_rows_with_different_b_keep_the_tighter_one");
}

#[test]
fn zero_rows_are_redundant_or_infeasible() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut ws = Ws::new();
    for t in 0..500 {
        let (k, a, b) = random_instance_max(&mut rng, 12);
        let base = *ws.solve(&k, &a, &b);
        let extra: Vec<(V, f64)> = (0..rng.random_range(1..=3))
            .map(|_| (V::zeros(), [0.0, 1.0, 1e-300, 7.0][rng.random_range(0..4)]))
            .collect();
        let (a2, b2) = with_extra_rows(&mut rng, &a, &b, &extra);
        let sol = *ws.solve(&k, &a2, &b2);
        let what = format!("zero rows {t}");
        assert_kkt(&k, &a2, &b2, &sol, &what);
        assert!(same_u(&sol.u, &base.u, 1e-13), "{what}");
        for (i, ai) in a2.iter().enumerate() {
            if ai.norm() == 0.0 {
                assert_eq!(sol.lambda[i], 0.0);
            }
        }
        // A zero row with b < 0 makes the problem infeasible.
        let (a3, b3) = with_extra_rows(&mut rng, &a2, &b2, &[(V::zeros(), -1e-3)]);
        let zi = (0..a3.len())
            .find(|&i| a3[i].norm() == 0.0 && b3[i] < 0.0)
            .unwrap();
        let sol = *ws.solve(&k, &a3, &b3);
        assert_eq!(sol.status, QpStatus::Infeasible, "{what}");
        assert_eq!(sol.u, k);
        assert_eq!(sol.active.as_slice(), &[zi]);
        assert_eq!(sol.lambda[zi], 1.0);
        assert!(clarabel_infeasible(&k, &a3, &b3));
    }
    // Only zero rows.
    let k = V::from_fn(|i, _| i as f64);
    let sol = *ws.solve(&k, &[V::zeros(), V::zeros()], &[0.0, 2.0]);
    assert_eq!(
        (sol.status, sol.u, sol.active.len()),
        (QpStatus::Solved, k, 0)
    );
}

#[test]
fn thirteen_rows_through_one_vertex() {
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let mut ws = Ws::new();
    let mut max_active = 0;
    for t in 0..1000 {
        let x0 = rand_vec(&mut rng, 1.0);
        let m = 13;
        let a: Vec<V> = (0..m)
            .map(|_| {
                let s = 10f64.powf(rng.random_range(-1.0..1.0));
                rand_vec(&mut rng, s)
            })
            .collect();
        let b: Vec<f64> = a.iter().map(|ai| ai.dot(&x0)).collect();
        // k = x0 + Σ c_i a_i with c ≥ 0 (some zero): x0 is the solution, all 13 rows touch it.
        let mut k = x0;
        for ai in &a {
            if rng.random_bool(0.7) {
                k += ai * rng.random_range(0.0..1.0);
            }
        }
        let sol = *ws.solve(&k, &a, &b);
        let what = format!("vertex {t}");
        assert_kkt(&k, &a, &b, &sol, &what);
        assert!(same_u(&sol.u, &x0, 1e-12), "{what}: {:?} vs {x0:?}", sol.u);
        max_active = max_active.max(sol.active.len());
        compare_clarabel(&k, &a, &b, &sol, &what);
        let sol_w = *ws.solve_warm(&k, &a, &b);
        assert!(same_u(&sol_w.u, &x0, 1e-12), "{what}: warm");
        // A generic k: the solution is somewhere on the cone of the 13 rows.
        let k2 = x0 + rand_vec(&mut rng, 3.0);
        let sol = *ws.solve(&k2, &a, &b);
        assert_kkt(&k2, &a, &b, &sol, &what);
        compare_clarabel(&k2, &a, &b, &sol, &what);
    }
    assert_eq!(max_active, NV);
    // Structured: ±e_i and sums of pairs, all through the origin; k in the normal cone.
    let mut a = Vec::new();
    for i in 0..NV {
        a.push(V::from_fn(|r, _| if r == i { 1.0 } else { 0.0 }));
    }
    for i in 0..NV {
        a.push(a[i] + a[(i + 1) % NV]);
    }
    a.push(V::from_element(1.0));
    let b = vec![0.0; a.len()];
    let k = V::from_element(2.0);
    let sol = *ws.solve(&k, &a, &b);
    assert_kkt(&k, &a, &b, &sol, "structured vertex");
    assert!(inf_norm(&sol.u) <= 1e-15);
    compare_clarabel(&k, &a, &b, &sol, "structured vertex");
    report_deviation("thirteen_rows_through_one_vertex");
}

#[test]
fn huge_and_tiny_row_norms() {
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let mut ws = Ws::new();
    for t in 0..2000 {
        let (k, a, b, _) = random_instance(&mut rng);
        let base = *ws.solve(&k, &a, &b);
        // Scaling a row (a_i, b_i) by s_i > 0 leaves the half-space, hence u, unchanged and
        // divides λ_i by s_i.
        let s: Vec<f64> = (0..a.len())
            .map(|_| 10f64.powf(rng.random_range(-6.0..6.0)))
            .collect();
        let a2: Vec<V> = a.iter().zip(&s).map(|(ai, si)| ai * *si).collect();
        let b2: Vec<f64> = b.iter().zip(&s).map(|(bi, si)| bi * si).collect();
        let sol = *ws.solve(&k, &a2, &b2);
        let what = format!("row norms {t}");
        assert_kkt(&k, &a2, &b2, &sol, &what);
        assert!(
            same_u(&sol.u, &base.u, 1e-11),
            "{what}: {:?} vs {:?}",
            sol.u,
            base.u
        );
        // λ is unique for a given (independent) active set; at degenerate vertices the two
        // solves may pick different subsets, then only u is comparable.
        if sol.active == base.active {
            for (i, si) in s.iter().enumerate() {
                let l = base.lambda[i] / si;
                assert!(
                    (sol.lambda[i] - l).abs() <= 1e-8 * l.abs(),
                    "{what}: λ_{i} {} vs {l}",
                    sol.lambda[i]
                );
            }
        }
        // Against Clarabel on the unscaled rows (the same polyhedron): on the rows scaled by
        // up to 1e±6 Clarabel's own error reaches ~1e-9 (measured), while ours does not move.
        compare_clarabel(&k, &a, &b, &sol, &what);
        // Also whole-problem scaling by powers of ten in k and b.
        let c = 10f64.powf(rng.random_range(-8.0..8.0));
        let b3: Vec<f64> = b.iter().map(|x| x * c).collect();
        let sol3 = *ws.solve(&(k * c), &a, &b3);
        assert_kkt(&(k * c), &a, &b3, &sol3, &what);
        assert!(same_u(&(sol3.u / c), &base.u, 1e-11), "{what}: scaled k, b");
    }
    report_deviation("huge_and_tiny_row_norms");
}

#[test]
fn encoded_equalities_are_feasible() {
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let mut ws = Ws::new();
    for t in 0..500 {
        let (k, mut a, mut b) = random_instance_max(&mut rng, 12);
        // a·u = c as the pair a·u ≤ c, −a·u ≤ −c, through a feasible point of the rest.
        let x0 = {
            let s = *ws.solve(&V::zeros(), &a, &b);
            s.u
        };
        let e = rand_vec(&mut rng, 1.0);
        let c = e.dot(&x0);
        a.push(e);
        b.push(c);
        a.push(-e);
        b.push(-c);
        let sol = *ws.solve(&k, &a, &b);
        let what = format!("equality pair {t}");
        assert_kkt(&k, &a, &b, &sol, &what);
        compare_clarabel(&k, &a, &b, &sol, &what);
    }
    report_deviation("encoded_equalities_are_feasible");
}

/// Checks a Farkas certificate `y = λ ≥ 0`, `Aᵀy = 0`, `bᵀy < 0`.
fn assert_certificate(k: &V, a: &[V], b: &[f64], sol: &Sol, what: &str) {
    assert_eq!(sol.status, QpStatus::Infeasible, "{what}: {sol:?}");
    assert_eq!(sol.u, *k, "{what}");
    let mut g = V::zeros();
    let mut scale = 0.0;
    let mut by = 0.0;
    let mut bscale = 0.0;
    for (i, ai) in a.iter().enumerate() {
        let y = sol.lambda[i];
        assert!(y >= 0.0 && y.is_finite(), "{what}");
        assert!(y == 0.0 || sol.active.contains(i), "{what}");
        g += ai * y;
        scale += y * inf_norm(ai);
        by += b[i] * y;
        bscale += (b[i] * y).abs();
    }
    assert!(scale > 0.0, "{what}: empty certificate");
    assert!(
        inf_norm(&g) <= 1e-10 * scale,
        "{what}: ‖Aᵀy‖ = {:e}",
        inf_norm(&g)
    );
    assert!(by < -1e-12 * bscale, "{what}: bᵀy = {by:e}");
    let r = &sol.residuals;
    assert!(r.stationarity.is_finite() && r.primal.is_finite() && r.complementarity.is_finite());
}

#[test]
fn contradicting_rows_are_infeasible() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let mut ws = Ws::new();
    for t in 0..1000 {
        let (k, a, b) = random_instance_max(&mut rng, 13);
        let what = format!("infeasible pair {t}");
        // a·u ≤ −1 and −a·u ≤ −1.
        let sc = 10f64.powf(rng.random_range(-3.0..3.0));
        let e = rand_vec(&mut rng, sc);
        let (a2, b2) = with_extra_rows(&mut rng, &a, &b, &[(e, -1.0), (-e, -1.0)]);
        let sol = *ws.solve(&k, &a2, &b2);
        assert_certificate(&k, &a2, &b2, &sol, &what);
        assert!(clarabel_infeasible(&k, &a2, &b2), "{what}");
        let sol = *ws.solve_warm(&k, &a2, &b2);
        assert_certificate(&k, &a2, &b2, &sol, &what);

        // A random certificate: y ≥ 0 on a subset, last row = −Σ y_i a_i / y_last, bᵀy < 0.
        let what = format!("infeasible combination {t}");
        let n = rng.random_range(2..=8.min(MAX - a.len()).max(2));
        let mut rows: Vec<V> = (0..n - 1).map(|_| rand_vec(&mut rng, 1.0)).collect();
        let y: Vec<f64> = (0..n).map(|_| rng.random_range(0.1..1.0)).collect();
        let mut last = V::zeros();
        for (r, yi) in rows.iter().zip(&y) {
            last -= r * *yi;
        }
        rows.push(last / y[n - 1]);
        let mut bs: Vec<f64> = (0..n - 1).map(|_| rng.random_range(-1.0..1.0)).collect();
        let sum: f64 = bs.iter().zip(&y).map(|(bi, yi)| bi * yi).sum();
        bs.push((-rng.random_range(0.01..1.0) - sum) / y[n - 1]);
        let extra: Vec<(V, f64)> = rows.into_iter().zip(bs).collect();
        let (a3, b3) = if a.len() + n <= MAX {
            with_extra_rows(&mut rng, &a, &b, &extra)
        } else {
            extra.into_iter().unzip()
        };
        let sol = *ws.solve(&k, &a3, &b3);
        assert_certificate(&k, &a3, &b3, &sol, &what);
        assert!(clarabel_infeasible(&k, &a3, &b3), "{what}");
    }
}

/// Warm starts on the same rows with changing `k` and `b` (the factorisation of the last
/// solve is reused when its active rows are unchanged) agree with cold solves; so do warm
/// starts whose rows change underneath.
#[test]
fn warm_starts_agree_with_cold_solves() {
    let mut rng = ChaCha8Rng::seed_from_u64(20);
    let mut cold = Ws::new();
    let mut warm = Ws::new();
    let mut reused = 0;
    for t in 0..300 {
        let (k0, a, b0, _) = random_instance(&mut rng);
        let x0 = cold.solve(&k0, &a, &b0).u;
        // A trajectory of slowly (or suddenly) changing k and b on fixed rows.
        let mut k = k0;
        let mut b = b0.clone();
        for step in 0..20 {
            let jump = if step % 7 == 6 { 1.0 } else { 0.02 };
            k += rand_vec(&mut rng, jump);
            for (bi, ai) in b.iter_mut().zip(&a) {
                // Keep x0 feasible so that every instance is feasible.
                *bi = (*bi + jump * rng.random_range(-1.0..1.0)).max(ai.dot(&x0));
            }
            let c = *cold.solve(&k, &a, &b);
            let w = *warm.solve_warm(&k, &a, &b);
            let what = format!("trajectory {t} step {step}");
            assert_kkt(&k, &a, &b, &w, &what);
            assert!(same_u(&w.u, &c.u, 1e-11), "{what}: {:?} vs {:?}", w.u, c.u);
            if w.iterations == 0 && !w.active.is_empty() {
                reused += 1;
            }
        }
        // Rows changing underneath the remembered active set.
        let (k2, a2, b2, _) = random_instance(&mut rng);
        let c = *cold.solve(&k2, &a2, &b2);
        let w = *warm.solve_warm(&k2, &a2, &b2);
        assert!(same_u(&w.u, &c.u, 1e-11), "new rows {t}");
    }
    eprintln!("{reused} warm solves reused the previous factorisation unchanged");
    assert!(reused > 100);
}

#[test]
fn empty_and_single_row_problems() {
    let mut ws = Ws::new();
    let k = V::from_fn(|i, _| 1.0 + i as f64);
    let sol = *ws.solve(&k, &[], &[]);
    assert_eq!(
        (sol.status, sol.u, sol.iterations),
        (QpStatus::Solved, k, 0)
    );
    assert_eq!(sol.residuals.stationarity, 0.0);
    let mut rng = ChaCha8Rng::seed_from_u64(18);
    for t in 0..2000 {
        let sc = 10f64.powf(rng.random_range(-6.0..6.0));
        let a = rand_vec(&mut rng, sc);
        let b = rng.random_range(-2.0..2.0) * a.norm();
        let k = rand_vec(&mut rng, 2.0);
        let sol = *ws.solve(&k, &[a], &[b]);
        let what = format!("single row {t}");
        assert_kkt(&k, &[a], &[b], &sol, &what);
        let l = ((a.dot(&k) - b) / a.norm_squared()).max(0.0);
        assert!(same_u(&sol.u, &(k - a * l), 1e-14), "{what}");
        compare_clarabel(&k, &[a], &[b], &sol, &what);
    }
    report_deviation("empty_and_single_row_problems");
}
