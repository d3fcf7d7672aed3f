//! Random feasible instances against Clarabel.

use super::oracle::*;

/// 10 000 random feasible instances (fixed seed) against Clarabel, with KKT checks, known
/// solutions where the construction gives one, and warm starts from the previous instance.
///
/// Environment overrides for exploring beyond the fixed run: `QP_SEED` (seed), `QP_N`
/// (number of instances), `QP_DEBUG=t` (print instance `t` row by row, ours and Clarabel's).
/// Seeds 1 to 6 with 30 000 instances each pass as well (checked while writing this test).
#[test]
pub(crate) fn agrees_with_clarabel_on_random_feasible_instances() {
    let mut rng = ChaCha8Rng::seed_from_u64(
        std::env::var("QP_SEED")
            .map(|s| s.parse().unwrap())
            .unwrap_or(0x5afe_7eac),
    );
    let mut ws = Ws::new();
    let mut ws_warm = Ws::new();
    let n: usize = std::env::var("QP_N")
        .map(|s| s.parse().unwrap())
        .unwrap_or(10_000);
    let (mut max_du, mut max_df) = (0.0f64, 0.0f64);
    let mut active_hist = [0usize; NV + 1];
    let mut max_iters = 0;
    let mut max_known = 0.0f64;
    for t in 0..n {
        let (k, a, b, known) = random_instance(&mut rng);
        let sol = *ws.solve(&k, &a, &b);
        let what = format!("instance {t}");
        assert_kkt(&k, &a, &b, &sol, &what);
        if let Some(x) = known {
            let d = inf_norm(&(sol.u - x)) / (1.0 + inf_norm(&x));
            // b = a·x0 is itself rounded (ε‖a‖‖x0‖), and at a vertex that rounding is
            // amplified by the conditioning of the active rows (up to ~1e3 here).
            assert!(d <= 1e-10, "{what}: known solution missed by {d:e}");
            max_known = max_known.max(d);
        }
        if std::env::var("QP_DEBUG")
            .map(|d| d.parse::<usize>().unwrap() == t)
            .unwrap_or(false)
        {
            let (st, x) = clarabel(&k, &a, &b);
            eprintln!(
                "DEBUG {what}\nk={k:?}\na={a:?}\nb={b:?}\nours={sol:?}\nclarabel {st:?} x={x:?}"
            );
            for (i, ai) in a.iter().enumerate() {
                eprintln!(
                    "row {i}: ours s={:e} lam={:e}  clarabel s={:e}",
                    ai.dot(&sol.u) - b[i],
                    sol.lambda[i],
                    ai.dot(&x) - b[i]
                );
            }
            eprintln!("kkt ours {:?}", kkt(&k, &a, &b, &sol));
        }
        let (du, df) = compare_clarabel(&k, &a, &b, &sol, &what);
        max_du = max_du.max(du);
        max_df = max_df.max(df);
        active_hist[sol.active.len()] += 1;
        max_iters = max_iters.max(sol.iterations);
        // Warm start from the previous instance's active set gives the same answer.
        let wsol = *ws_warm.solve_warm(&k, &a, &b);
        assert_kkt(&k, &a, &b, &wsol, &what);
        // Two exact solves along different paths (the factorisation built in another
        // order) agree to rounding amplified by the conditioning of the active rows.
        assert!(
            inf_norm(&(wsol.u - sol.u)) <= 1e-10 * (1.0 + inf_norm(&sol.u)),
            "{what}: warm {:?} vs cold {:?}",
            wsol.u,
            sol.u
        );
    }
    eprintln!(
        "{n} instances: max |u - u_clarabel| = {max_du:e}, max |f - f_clarabel| = {max_df:e}, \
         max |u - known solution| = {max_known:e}, active-set sizes {active_hist:?}, max iterations {max_iters}"
    );
    report_deviation("agrees_with_clarabel_on_random_feasible_instances");
    let degenerate = DEVIATION.with(|d| d.get().3);
    assert!(
        degenerate <= n / 1000,
        "{degenerate} nearly degenerate instances"
    );
    // The mix must exercise many active rows, not only easy instances.
    assert!(active_hist[0] > n / 10 && active_hist[3..].iter().sum::<usize>() > n / 10);
}
