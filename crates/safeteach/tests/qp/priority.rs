//! The two priority levels (`QpWorkspace::solve_prioritized`) against Clarabel: random stacks
//! of the controller's rows, the relaxed case as two Clarabel problems, and edge cases.

use super::oracle::*;
use nalgebra::SMatrix;
use rand::seq::SliceRandom;
use safeteach::qp::{Prioritized, FEAS_TOL, RELAX_RTOL};

/// Capacity for the whole stack: 12 torque-box rows, up to 4 obstacle rows, 12 joint rows.
const PMAX: usize = 32;
type PWs = QpWorkspace<NV, PMAX>;
type PSol = QpSolution<NV, PMAX>;
type M6 = SMatrix<f64, NV, NV>;

/// The normalisation of a row's relaxation, as documented: `‖aᵢ‖`, 1 for a zero row.
fn row_norm(a: &V) -> f64 {
    let n = a.norm();
    if n > 0.0 {
        n
    } else {
        1.0
    }
}

/// `bᵢ + t‖aᵢ‖` with `t = t_hard` on rows `[0, n_hard)` and `t_safety` on the others.
fn relaxed(a: &[V], b: &[f64], n_hard: usize, t_hard: f64, t_safety: f64) -> Vec<f64> {
    a.iter()
        .zip(b)
        .enumerate()
        .map(|(i, (ai, bi))| bi + if i < n_hard { t_hard } else { t_safety } * row_norm(ai))
        .collect()
}

/// Clarabel's solution of one level's linear programme and what its own output certifies.
struct Lp {
    /// Clarabel's `t`.
    t: f64,
    /// `|t − t*| ≤ accuracy`, from Clarabel's primal and dual (see [`clarabel_relaxation`]).
    accuracy: f64,
    /// `‖z‖₁`, Clarabel's multipliers of the rows: the sensitivity of `t*` to their `b`.
    z1: f64,
    /// The tolerance of the Clarabel run used, and whether it converged (`Solved`).
    tol: f64,
    converged: bool,
}

/// Clarabel on the linear programme of one level,
/// `min t s.t. aᵢ·u ≤ bᵢ (rows above), aᵢ·u − ‖aᵢ‖t ≤ bᵢ (rows of the level), t ≥ 0`,
/// in `x = (u, t) ∈ ℝ⁷`.
///
/// Its accuracy is bounded from Clarabel's output `(x, z ≥ 0)` by the two sides of weak
/// duality, evaluated here and not taken from Clarabel's own report (so it holds whatever
/// Clarabel's status): `x` violates the rows by at most `v = max(0, A x − b)`, so it is
/// feasible for `b + v` and `t ≥ t* − zᵀv`; the dual objective `−bᵀz` of the multipliers,
/// whose dual residual is `r = q + Aᵀz`, is below `t* + ‖r‖‖x*‖`, so
/// `t − t* ≤ (t + bᵀz) + ‖r‖‖x*‖`. Both use Clarabel's `(x, z)` in place of the exact optimal
/// pair (the latter is not known), hence a factor 2, plus the rounding of the sums evaluated
/// here (`(m + NV)ε` times the sums of the magnitudes of their terms). The ladder goes on to
/// 1e-11 and 1e-10 (`RELAXED_TOLS`): with the hard rows relaxed to a slab of width ~1e-9,
/// Clarabel stalls at 1e-12 (`AlmostSolved`, seen in 1 of 300 stacks), and the accuracy bound
/// follows what the run used reached.
fn clarabel_relaxation(above: &[V], b_above: &[f64], level: &[V], b_level: &[f64]) -> Lp {
    let p = CscMatrix::<f64>::zeros((NV + 1, NV + 1));
    let mut q = vec![0.0; NV + 1];
    q[NV] = 1.0;
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut rhs = Vec::new();
    for (ai, bi) in above.iter().zip(b_above) {
        rows.push(ai.iter().copied().chain([0.0]).collect());
        rhs.push(*bi);
    }
    for (ai, bi) in level.iter().zip(b_level) {
        rows.push(ai.iter().copied().chain([-row_norm(ai)]).collect());
        rhs.push(*bi);
    }
    let mut t_row = vec![0.0; NV + 1];
    t_row[NV] = -1.0;
    rows.push(t_row);
    rhs.push(0.0);
    let (status, (x, z), tol) = clarabel_ladder_tols(&RELAXED_TOLS, |settings| {
        let (st, x, z) = clarabel_general(&p, &q, &rows, &rhs, settings);
        (st, (x, z))
    });
    // The bound below holds for any Clarabel output with z ≥ 0, converged or not: a run
    // that only reached its reduced tolerances (`AlmostSolved`) gives a wider bound, which
    // is what the comparison then uses.
    assert!(
        matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved)
            && z.iter().all(|z| *z >= 0.0),
        "Clarabel on the linear programme: {status:?}"
    );
    let t = x[NV];
    let mut v = 0.0f64;
    let mut r = q.clone();
    let mut gap = t;
    let mut z1 = 0.0;
    let mut magnitudes = t.abs();
    let x1: f64 = x.iter().map(|x| x.abs()).sum();
    for ((row, bi), zi) in rows.iter().zip(&rhs).zip(&z) {
        let ax: f64 = row.iter().zip(&x).map(|(a, x)| a * x).sum();
        v = v.max(ax - bi);
        for (rj, aj) in r.iter_mut().zip(row) {
            *rj += zi * aj;
        }
        gap += bi * zi;
        z1 += zi.abs();
        let row1: f64 = row.iter().map(|a| a.abs()).sum();
        magnitudes += (bi * zi).abs() + zi.abs() * row1 * (1.0 + x1);
    }
    let norm = |w: &[f64]| w.iter().map(|x| x * x).sum::<f64>().sqrt();
    let rounding = (rows.len() + NV) as f64 * f64::EPSILON * magnitudes;
    let accuracy = 2.0 * (z1 * v + gap.abs() + norm(&r) * (1.0 + norm(&x))) + rounding;
    Lp {
        t,
        accuracy,
        z1,
        tol,
        converged: status == SolverStatus::Solved,
    }
}

/// The tolerances of the Clarabel runs on a relaxed problem: those of [`clarabel`], then
/// 1e-11 and 1e-10. At the relaxation found, the rows of a level leave a sliver of width
/// ~`RELAX_RTOL` (the last bisection bracket) around the programme's optimum, where Clarabel
/// often stalls at 1e-12 (`AlmostSolved`).
const RELAXED_TOLS: [f64; 5] = [1e-14, 1e-13, 1e-12, 1e-11, 1e-10];

/// Clarabel's projection onto the relaxed rows against ours.
///
/// The relaxed problem is nearly degenerate by construction: the sliver leaves an inactive
/// row with a slack of ~1e-9 (or an active one with a tiny multiplier). A Clarabel run that
/// converged at tolerance `τ` is held to `AGREE · max(1, τ/1e-12)`: `AGREE` is derived for
/// runs to 1e-12 (see there), and an interior-point error is proportional to the gap reached
/// (seen: 3e-9 at 1e-10, 5e-10 at 1e-11). Where no run converges, or one is further off on
/// such a sliver (smallest multiplier or slack below 1e-4 of the scale), our solution must
/// pass the independent SVD certificate of `svd_certificate` (to the tolerance derived
/// below) and lie within 1e-6 of Clarabel's last iterate, as `compare_clarabel` excuses
/// nearly degenerate instances; such stacks are counted.
fn compare_relaxed_projection(k: &V, a: &[V], rb: &[f64], sol: &PSol, what: &str, st: &mut Stats) {
    let (status, x, tol) = clarabel_ladder_tols(&RELAXED_TOLS, |s| clarabel_run(k, a, rb, s));
    let du = inf_norm(&(sol.u - x)) / (1.0 + inf_norm(&sol.u));
    st.qp_loose += usize::from(status != SolverStatus::Solved || tol > 1e-12);
    if status == SolverStatus::Solved && du <= AGREE * (tol / 1e-12).max(1.0) {
        st.du_relaxed = st.du_relaxed.max(du);
        if tol <= 1e-12 {
            st.du_relaxed_tight = st.du_relaxed_tight.max(du);
        }
        return;
    }
    let degeneracy = degeneracy(k, a, rb, sol);
    // Two backward-stable computations of the projection onto the affine set of the active
    // rows (ours from its QR factors, the certificate's from an SVD) each err by about
    // κ·ε of the scale, κ the condition number of the active rows (seen: 0.2κε at κ = 1e5,
    // in stacks with contradicting hard rows, whose rows but the obstacles' lie in the row
    // space of a singular J): the certificate allows 16κε, or its 1e-12 when that is more.
    let act = sol.active.as_slice();
    let sv = nalgebra::DMatrix::from_fn(act.len(), NV, |r, c| a[act[r]][c])
        .svd(false, false)
        .singular_values;
    let kappa = if act.is_empty() {
        1.0
    } else {
        sv.max() / sv.min()
    };
    assert!(
        kappa < 1e10,
        "{what}: active rows not independent: κ = {kappa:e}"
    );
    let certificate = svd_certificate_tol(k, a, rb, sol, (16.0 * kappa * f64::EPSILON).max(1e-12));
    assert!(
        du <= 1e-6 && degeneracy < 1e-4 && certificate.is_ok(),
        "{what}: Clarabel {status:?} at {tol:e} is {du:e} away (degeneracy {degeneracy:e}, \
         certificate {certificate:?})\nk={k:?}\na={a:?}\nb={rb:?}\nours={:?}\nclarabel={x:?}",
        sol.u
    );
    st.certified += 1;
    st.du_certified = st.du_certified.max(du);
}

/// The upper end of the bisection bracket as documented, computed independently: the largest
/// normalised violation of the level's rows at Clarabel's projection of `k` onto the rows
/// above it (`k` itself when there are none).
fn upper_bracket(k: &V, above: &[V], b_above: &[f64], level: &[V], b_level: &[f64]) -> f64 {
    let u = if above.is_empty() {
        *k
    } else {
        // Only a scale for the bound on t (used with a factor 2): Clarabel's reduced
        // accuracy (`AlmostSolved`, ~1e-4) is good enough.
        let (st, x, _) =
            clarabel_ladder_tols(&RELAXED_TOLS, |s| clarabel_run(k, above, b_above, s));
        assert!(
            matches!(st, SolverStatus::Solved | SolverStatus::AlmostSolved),
            "projection onto the rows above: {st:?}"
        );
        x
    };
    level.iter().zip(b_level).fold(0.0f64, |m, (ai, bi)| {
        m.max((ai.dot(&u) - bi) / row_norm(ai))
    })
}

/// A stack of rows as the controller builds it.
struct Stack {
    k: V,
    a: Vec<V>,
    b: Vec<f64>,
    n_hard: usize,
    /// The hard rows were built to contradict each other.
    contradicting: bool,
}

fn orthogonal(rng: &mut ChaCha8Rng) -> M6 {
    M6::from_fn(|_, _| rng.random_range(-1.0..1.0)).qr().q()
}

fn log_uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    rng.random_range(lo.ln()..hi.ln()).exp()
}

/// `u` is the task-space command, `τ = Jᵀu` the joint torque, `q̈ = M⁻¹Jᵀu` the joint
/// acceleration. Hard rows: the torque box `lo ≤ Jᵀu ≤ hi` (12 rows; its centre need not be
/// 0, as with a rate limit around the last torque). Safety rows: 1–4 obstacle rows and the
/// acceleration box `±(M⁻¹Jᵀ)_j u ≤ c` (12 rows), in random order.
///
/// `J` has singular values in `[0.3, 3]`, so the torque box is always reachable, except in
/// 4 % of the stacks, where one column of `J` is an exact power-of-two multiple of another
/// (`τ_q = c τ_p` for every `u`, exactly also in floating point) and the boxes of the two
/// joints cannot both hold. The safety limits are placed relative to what the torque box
/// reaches: an obstacle row `a·u ≤ b` at `ρ` times the box's reach `r` beyond its centre
/// (`b = a·u_c + ρ r‖a‖`, `r = max (a/‖a‖)·(u_c − u)` over the box), `ρ ∈ [−1.2, 1.5]`, so
/// that `ρ < −1` cannot be met; each acceleration limit at `ρ` times the half-range of `q̈_j`
/// over the box beyond the centre's `q̈_j`, `ρ ∈ [0.2, 5]` (log-uniform), and in 5 % of the
/// limits a demand, `ρ ∈ [−1.5, 0]` (as a braking barrier outside a joint limit asks for),
/// which cannot be met below −1 and may contradict the other side.
fn stack(rng: &mut ChaCha8Rng) -> Stack {
    let s = SVector::<f64, NV>::from_fn(|_, _| log_uniform(rng, 0.3, 3.0));
    let mut jt: M6 = orthogonal(rng) * M6::from_diagonal(&s) * orthogonal(rng).transpose();
    let mut lo = [0.0; NV];
    let mut hi = [0.0; NV];
    for j in 0..NV {
        let c = rng.random_range(-2.0..2.0);
        let w = rng.random_range(0.1..2.0);
        (lo[j], hi[j]) = (c - w, c + w);
    }
    let tau_c = V::from_fn(|j, _| 0.5 * (lo[j] + hi[j]));
    let tau_w = V::from_fn(|j, _| 0.5 * (hi[j] - lo[j]));
    let jt_inv = jt.try_inverse().expect("singular values ≥ 0.3");
    let u_c = jt_inv * tau_c;
    let contradicting = rng.random_bool(0.04);
    if contradicting {
        let p = rng.random_range(0..NV);
        let q = (p + rng.random_range(1..NV)) % NV;
        let c = [-2.0, -1.0, -0.5, 0.5, 1.0, 2.0][rng.random_range(0..6)];
        let row = jt.row(p) * c;
        jt.set_row(q, &row);
        let (r0, r1) = if c > 0.0 {
            (c * lo[p], c * hi[p])
        } else {
            (c * hi[p], c * lo[p])
        };
        let gap = rng.random_range(0.05..1.0);
        let w = rng.random_range(0.1..2.0);
        if rng.random_bool(0.5) {
            lo[q] = r1 + gap;
            hi[q] = lo[q] + w;
        } else {
            hi[q] = r0 - gap;
            lo[q] = hi[q] - w;
        }
    }
    let mut a = Vec::new();
    let mut b = Vec::new();
    for j in 0..NV {
        let r: V = jt.row(j).transpose();
        a.extend([r, -r]);
        b.extend([hi[j], -lo[j]]);
    }
    let n_hard = a.len();
    let mut safety: Vec<(V, f64)> = Vec::new();
    for _ in 0..rng.random_range(1..=4) {
        let dir = rand_vec(rng, 1.0).normalize();
        // dir·u = g·τ with g = (Jᵀ)⁻ᵀdir: over the box τ_c ± τ_w it reaches Σ|g_j|w_j
        // below dir·u_c.
        let g = jt_inv.transpose() * dir;
        let reach = g.abs().dot(&tau_w);
        let row = dir * log_uniform(rng, 0.1, 10.0);
        let rho = rng.random_range(-1.2..1.5);
        safety.push((row, row.dot(&u_c) + rho * reach * row.norm()));
    }
    let qm = orthogonal(rng);
    let m_inv = qm
        * M6::from_diagonal(&V::from_fn(|_, _| 1.0 / log_uniform(rng, 0.05, 5.0)))
        * qm.transpose();
    let minv_jt = m_inv * jt;
    let qdd_c = m_inv * tau_c;
    let qdd_w = m_inv.abs() * tau_w;
    for j in 0..NV {
        let r: V = minv_jt.row(j).transpose();
        let mut rho = [log_uniform(rng, 0.2, 5.0), log_uniform(rng, 0.2, 5.0)];
        for x in &mut rho {
            if rng.random_bool(0.05) {
                *x = rng.random_range(-1.5..0.0);
            }
        }
        safety.extend([
            (r, qdd_c[j] + rho[0] * qdd_w[j]),
            (-r, -qdd_c[j] + rho[1] * qdd_w[j]),
        ]);
    }
    safety.shuffle(rng);
    for (r, c) in safety {
        a.push(r);
        b.push(c);
    }
    Stack {
        k: rand_vec(rng, 3.0),
        a,
        b,
        n_hard,
        contradicting,
    }
}

/// The acceptance of row `i` by a `Solved` result, `FEAS_TOL(|bᵢ| + 2‖aᵢ‖(‖u‖₁ + ‖k‖₁))` (the
/// solver's own criterion), plus `NV·ε‖aᵢ‖‖u‖₁` for the rounding of this evaluation of `aᵢ·u`.
fn row_tol(k: &V, ai: &V, bi: f64, u: &V) -> f64 {
    let (u1, k1, n) = (u.abs().sum(), k.abs().sum(), ai.norm());
    FEAS_TOL * (bi.abs() + 2.0 * n * (u1 + k1)) + NV as f64 * f64::EPSILON * n * u1
}

/// Largest `(aᵢ·u − bᵢ) / row_tol` over `rows` (at most 1 when every row holds) and its row.
fn worst_row(k: &V, a: &[V], b: &[f64], u: &V, rows: std::ops::Range<usize>) -> (usize, f64) {
    rows.map(|i| (i, (a[i].dot(u) - b[i]) / row_tol(k, &a[i], b[i], u)))
        .fold((0, f64::NEG_INFINITY), |w, x| if x.1 > w.1 { x } else { w })
}

#[derive(Default)]
struct Stats {
    n: usize,
    relaxed: usize,
    hard_relaxed: usize,
    /// Largest `t* − t` (Clarabel's minus ours) and largest `(t − t*) / (RELAX_RTOL·t_up)`,
    /// the excess over Clarabel in units of the final bisection bracket.
    t_below: f64,
    t_bracket: f64,
    /// Largest Clarabel accuracy bound of a linear programme, and the loosest rung used.
    lp_accuracy: f64,
    lp_tol: f64,
    /// Linear programmes and relaxed projections where Clarabel converged only above 1e-12
    /// (or not at all).
    lp_loose: usize,
    qp_loose: usize,
    /// Largest row violation in units of `row_tol`: hard rows, safety rows (as relaxed).
    hard_rows: f64,
    safety_rows: f64,
    du_feasible: f64,
    /// Relaxed projections: largest deviation where Clarabel converged to 1e-12, and overall.
    du_relaxed_tight: f64,
    du_relaxed: f64,
    /// Relaxed projections confirmed by the SVD certificate instead, and their largest
    /// distance from Clarabel's iterate.
    certified: usize,
    du_certified: f64,
    solves: usize,
    max_solves: usize,
}

/// Checks one level's relaxation `t` against Clarabel's linear programme of that level.
///
/// Below: the returned `u` satisfies every row of the programme to `row_tol` (checked
/// before), so `(u, t)` is feasible for the right-hand sides raised by those tolerances and
/// `t ≥ t* − zᵀtol` (`z`, Clarabel's multipliers, standing for the exact ones: factor 2).
/// Above: the bisection ends within `RELAX_RTOL` of its upper bracket above the smallest `t`
/// it found feasible (this file's `upper_bracket` computes that bracket independently,
/// through Clarabel's projection, to 1e-4 relative at worst: factor `1 + 1e-3`), and then
/// raises `t` by the feasibility tolerance of a level row in units of `t`,
/// `FEAS_TOL(|bᵢ|/‖aᵢ‖ + 2(‖u‖₁ + ‖k‖₁))` (evaluated here at the final `u`, whose norm
/// differs from the accepted solution's by far less than a factor 2). The solver's
/// feasibility verdicts are exact to that tolerance too, which is the second `raise`, except
/// just above `t*` at a degenerate vertex, where the iteration may skip a dependent row as
/// rounding noise and return a solution that violates it by more (`rows_hold` in
/// `priority.rs` then takes the step as infeasible): for these data that zone is a few 1e-10
/// wide (seen: 4.4e-10 above `t*`, in a stack whose rows all but the obstacles lie in the
/// 5-dimensional row space of a singular `J`), below one bracket width (~1e-9 `t_up`), so a
/// second bracket is allowed for it.
fn check_relaxation(
    t: f64,
    lp: &Lp,
    t_up: f64,
    max_tol: f64,
    raise: f64,
    what: &str,
    st: &mut Stats,
) {
    let below = lp.t - t;
    let allowed_below = lp.accuracy + 2.0 * lp.z1 * max_tol;
    assert!(
        below <= allowed_below,
        "{what}: t = {t:e} below the programme's minimum {:e} by {below:e} > {allowed_below:e}",
        lp.t
    );
    let bracket = RELAX_RTOL * t_up * (1.0 + 1e-3);
    let allowed_above = 2.0 * bracket + 2.0 * 2.0 * raise + lp.accuracy;
    assert!(
        -below <= allowed_above,
        "{what}: t = {t:e} above the programme's minimum {:e} by {:e} > {allowed_above:e}",
        lp.t,
        -below
    );
    st.t_below = st.t_below.max(below);
    if bracket > 0.0 {
        st.t_bracket = st.t_bracket.max(-below / bracket);
    }
    st.lp_accuracy = st.lp_accuracy.max(lp.accuracy);
    st.lp_tol = st.lp_tol.max(lp.tol);
    st.lp_loose += usize::from(lp.tol > 1e-12 || !lp.converged);
}

fn check_stack(s: &Stack, p: &Prioritized, sol: &PSol, what: &str, st: &mut Stats) {
    let (k, a, b, nh) = (&s.k, &s.a[..], &s.b[..], s.n_hard);
    let m = a.len();
    assert_eq!(p.status, QpStatus::Solved, "{what}: {p:?}");
    assert_eq!(sol.status, QpStatus::Solved, "{what}: {sol:?}");
    let (th, ts) = (p.hard_relaxation, p.safety_relaxation);
    assert!(
        th.is_finite() && th >= 0.0 && ts.is_finite() && ts >= 0.0,
        "{what}: {p:?}"
    );
    // The torque box is reachable exactly when it was built to be.
    assert_eq!(th > 0.0, s.contradicting, "{what}: {p:?}");
    let rb = relaxed(a, b, nh, th, ts);
    assert_kkt(k, a, &rb, sol, what);
    // Every hard row holds (as given: t_H = 0 unless they contradict), every safety row
    // holds relaxed by t_S.
    let (i, hard) = worst_row(k, a, &rb, &sol.u, 0..nh);
    assert!(
        hard <= 1.0,
        "{what}: hard row {i} violated by {hard} tolerances: {p:?}"
    );
    let (i, safety) = worst_row(k, a, &rb, &sol.u, nh..m);
    assert!(
        safety <= 1.0,
        "{what}: safety row {i} violated by {safety} tolerances: {p:?}"
    );
    st.hard_rows = st.hard_rows.max(hard);
    st.safety_rows = st.safety_rows.max(safety);
    st.n += 1;
    st.solves += p.solves;
    st.max_solves = st.max_solves.max(p.solves);
    if th == 0.0 && ts == 0.0 {
        // All rows hold together: the plain projection, one solve.
        assert_eq!(p.solves, 1, "{what}: {p:?}");
        let (du, _) = compare_clarabel(k, a, b, sol, what);
        st.du_feasible = st.du_feasible.max(du);
        return;
    }
    st.relaxed += 1;
    let max_tol = |rows: std::ops::Range<usize>| {
        rows.map(|i| row_tol(k, &a[i], rb[i], &sol.u))
            .fold(0.0f64, f64::max)
    };
    let c = 2.0 * (sol.u.abs().sum() + k.abs().sum());
    let raise = |rows: std::ops::Range<usize>| {
        rows.map(|i| FEAS_TOL * (rb[i].abs() / row_norm(&a[i]) + c))
            .fold(0.0f64, f64::max)
    };
    if th > 0.0 {
        st.hard_relaxed += 1;
        let lp = clarabel_relaxation(&[], &[], &a[..nh], &b[..nh]);
        let t_up = upper_bracket(k, &[], &[], &a[..nh], &b[..nh]);
        check_relaxation(th, &lp, t_up, max_tol(0..nh), raise(0..nh), what, st);
    }
    // The safety level below the hard rows as relaxed by our t_H, so that Clarabel solves the
    // same programme (t_S depends on t_H).
    let lp = clarabel_relaxation(&a[..nh], &rb[..nh], &a[nh..], &b[nh..]);
    let t_up = upper_bracket(k, &a[..nh], &rb[..nh], &a[nh..], &b[nh..]);
    check_relaxation(ts, &lp, t_up, max_tol(0..m), raise(nh..m), what, st);
    // The projection onto the rows as relaxed by our t_H and t_S.
    compare_relaxed_projection(k, a, &rb, sol, what, st);
}

/// 10 000 random stacks (fixed seed) against Clarabel: the projection when every row holds,
/// otherwise each level's linear programme and then the projection onto the relaxed rows.
///
/// Environment overrides for exploring beyond the fixed run: `QP_SEED`, `QP_N`.
#[test]
fn agrees_with_clarabel_on_random_stacks() {
    let mut rng = ChaCha8Rng::seed_from_u64(
        std::env::var("QP_SEED")
            .map(|s| s.parse().unwrap())
            .unwrap_or(0x9e1a_5a7e),
    );
    let n: usize = std::env::var("QP_N")
        .map(|s| s.parse().unwrap())
        .unwrap_or(10_000);
    let mut ws = PWs::new();
    let mut st = Stats::default();
    for t in 0..n {
        let s = stack(&mut rng);
        let p = ws.solve_prioritized(&s.k, &s.a, &s.b, s.n_hard);
        let sol = *ws.solution();
        check_stack(&s, &p, &sol, &format!("stack {t}"), &mut st);
    }
    eprintln!(
        "{} stacks: {} relaxed ({} with contradicting hard rows); t vs Clarabel's t*: at most \
         {:.2e} below, {:.3} final brackets above (Clarabel's accuracy bound at most {:.1e}, \
         loosest tolerance reached {:.0e}, {} programmes above 1e-12 or unconverged); rows: \
         hard {:.3}, safety {:.3} of their tolerance; max |u − u_clarabel| {:.2e} feasible, relaxed {:.2e} (Clarabel to 1e-12), {:.2e} \
         (all; {} converged above 1e-12 only), \
         {:.2e} in {} relaxed stacks certified instead; {} solves, at most {} per stack",
        st.n,
        st.relaxed,
        st.hard_relaxed,
        st.t_below,
        st.t_bracket,
        st.lp_accuracy,
        st.lp_tol,
        st.lp_loose,
        st.hard_rows,
        st.safety_rows,
        st.du_feasible,
        st.du_relaxed_tight,
        st.du_relaxed,
        st.qp_loose,
        st.du_certified,
        st.certified,
        st.solves,
        st.max_solves
    );
    report_deviation("agrees_with_clarabel_on_random_stacks");
    // The mix exercises both branches and both levels.
    assert!(st.relaxed * 10 >= st.n * 3, "fewer than 30 % relaxed");
    assert!(
        st.hard_relaxed * 100 >= st.n,
        "fewer than 1 % contradicting hard rows"
    );
    assert!(
        (st.n - st.relaxed) * 10 >= st.n * 3,
        "fewer than 30 % feasible"
    );
    // The certificate stands in for Clarabel only on the rare slivers where Clarabel does
    // not converge or is further off (seen: at most 10 of 10 000 over seeds 0 to 5).
    assert!(
        st.certified * 250 <= st.n,
        "{} relaxed stacks certified",
        st.certified
    );
    // The relaxations probe at their Farkas certificates' roots (`priority.rs`): 8.0 solves
    // per relaxed stack on these 10 000 stacks (at most 15), against 36.9 (at most 69) for the
    // plain bisection to 2⁻³⁰ of its bracket that they replace. A bound between the two
    // fails if the probes stop closing the bracket.
    let feasible = st.n - st.relaxed;
    let per_relaxed = (st.solves - feasible) as f64 / st.relaxed as f64;
    assert!(
        per_relaxed <= 16.0,
        "{per_relaxed:.1} solves per relaxed stack: the certificate probes did not close the bracket"
    );
}

/// Unit vector `e_i`.
fn e(i: usize) -> V {
    V::from_fn(|r, _| if r == i { 1.0 } else { 0.0 })
}

/// `t` is the exact minimum `t_star` of its level (known by construction) up to what the
/// bisection guarantees: at most one final bracket `RELAX_RTOL · t_up` above, plus the raise
/// by the feasibility tolerance (`FEAS_TOL(|b|/‖a‖ + 2(‖u‖₁ + ‖k‖₁))`, bounded here with
/// `b_max`, the largest `|bᵢ|/‖aᵢ‖` of the relaxed rows, and a factor 2), and not below it.
fn assert_exact_min(t: f64, t_star: f64, t_up: f64, b_max: f64, k: &V, u: &V, what: &str) {
    let raise = FEAS_TOL * (b_max + 2.0 * (u.abs().sum() + k.abs().sum()));
    let above = RELAX_RTOL * t_up + 2.0 * raise;
    assert!(
        t >= t_star && t - t_star <= above,
        "{what}: t = {t:e}, exact minimum {t_star:e}, allowed above {above:e}"
    );
}

/// Two opposite rows `u₀ ≤ −1`, `u₀ ≥ 1` and `2u₁ ≤ 2`: the smallest uniform relaxation is
/// `t = 1` (`u₀ ≤ t − 1`, `u₀ ≥ 1 − t`), and the projection of `k` onto the rows relaxed by
/// `t` is `(t − 1, 1 + t, k₂, …)` (`k₀ = 0.3 > t − 1`, `k₁ = 5 > 1 + t`). The upper bracket is
/// the largest normalised violation at `k`, `(2·5 − 2)/2 = 4`.
fn opposite_rows() -> (V, Vec<V>, Vec<f64>) {
    let k = V::from_column_slice(&[0.3, 5.0, 1.0, -1.0, 2.0, 0.5]);
    (k, vec![e(0), -e(0), e(1) * 2.0], vec![-1.0, -1.0, 2.0])
}

fn assert_opposite_rows_solution(t: f64, u: &V, k: &V, what: &str) {
    let want = V::from_column_slice(&[t - 1.0, 1.0 + t, k[2], k[3], k[4], k[5]]);
    // The projection is exact to rounding of `1 + t` and `(2 + 2t)/2`.
    assert!(
        same_u(u, &want, 4.0 * f64::EPSILON),
        "{what}: u = {u:?}, want {want:?}"
    );
}

/// With `n_hard = 0` only the safety level is relaxed, with `n_hard = m` only the hard level.
#[test]
fn with_one_level_only_that_level_is_relaxed() {
    let (k, a, b) = opposite_rows();
    for (n_hard, what) in [(0, "n_hard = 0"), (a.len(), "n_hard = m")] {
        let mut ws = PWs::new();
        let p = ws.solve_prioritized(&k, &a, &b, n_hard);
        assert_eq!(p.status, QpStatus::Solved, "{what}: {p:?}");
        let (t, other) = if n_hard == 0 {
            (p.safety_relaxation, p.hard_relaxation)
        } else {
            (p.hard_relaxation, p.safety_relaxation)
        };
        assert_eq!(other, 0.0, "{what}: {p:?}");
        let u = ws.solution().u;
        assert_exact_min(t, 1.0, 4.0, 1.0, &k, &u, what);
        assert_opposite_rows_solution(t, &u, &k, what);
    }
}

/// Contradicting hard rows are relaxed first; the safety level is then relaxed against the
/// relaxed hard rows: hard `u₀ ≤ −1`, `u₀ ≥ 1` (`t_H = 1`, so `u₀ ≥ 1 − t_H ≈ 0`), safety
/// `u₀ ≤ −0.5` (`t_S = 0.5 + (1 − t_H)`, exactly, against the hard rows as relaxed) and
/// `u₁ ≤ 2` (relaxed to `2 + t_S`).
#[test]
fn the_safety_level_is_relaxed_below_the_relaxed_hard_rows() {
    let k = V::from_column_slice(&[0.3, 5.0, 1.0, -1.0, 2.0, 0.5]);
    let a = [e(0), -e(0), e(0), e(1)];
    let b = [-1.0, -1.0, -0.5, 2.0];
    let mut ws = PWs::new();
    let p = ws.solve_prioritized(&k, &a, &b, 2);
    assert_eq!(p.status, QpStatus::Solved, "{p:?}");
    let u = ws.solution().u;
    // Upper brackets: 1.3 at k for the hard rows; at the projection onto them, u₀ ≈ 0,
    // the safety rows are violated by 0.5 and 3.
    let th = p.hard_relaxation;
    assert_exact_min(th, 1.0, 1.3, 1.0, &k, &u, "hard");
    assert_exact_min(p.safety_relaxation, 1.5 - th, 3.0, 2.0, &k, &u, "safety");
    // u₀ lies between 1 − t_H and min(t_H − 1, t_S − 0.5): |u₀| is at most 3 brackets of
    // 2⁻³⁰ plus the raises (~1e-11).
    assert!(u[0].abs() <= 4.0 * RELAX_RTOL, "u = {u:?}");
    assert!(
        (u[1] - (2.0 + p.safety_relaxation)).abs() <= 8.0 * f64::EPSILON,
        "u = {u:?}"
    );
}

/// A zero row with `b < 0` is relaxed in the units of its `b` (norm 1): `0 ≤ −0.5 + t`
/// needs `t = 0.5`; the other safety row `u₁ ≤ 2` is then relaxed to `2.5`, and a zero row
/// with `b ≥ 0` changes nothing. The same rows in the hard level give `t_H = 0.5`.
#[test]
fn a_zero_row_with_negative_b_is_relaxed_by_its_b() {
    let k = V::from_column_slice(&[3.0, 3.0, 0.0, 0.0, 0.0, 0.0]);
    let a = [e(0), V::zeros(), e(1), V::zeros()];
    let b = [1.0, -0.5, 2.0, 0.25];
    for (n_hard, what) in [(1, "zero row in the safety level"), (0, "no hard rows")] {
        let mut ws = PWs::new();
        let p = ws.solve_prioritized(&k, &a, &b, n_hard);
        assert_eq!(p.status, QpStatus::Solved, "{what}: {p:?}");
        assert_eq!(p.hard_relaxation, 0.0, "{what}");
        let u = ws.solution().u;
        // Upper bracket: at the projection onto the hard row (u₀ = 1) or at k, the largest
        // normalised violation is that of u₀ ≤ 1 (2, without hard rows) or of u₁ ≤ 2 (1).
        let t_up = if n_hard == 1 { 1.0 } else { 2.0 };
        let t = p.safety_relaxation;
        assert_exact_min(t, 0.5, t_up, 2.0, &k, &u, what);
        let u0 = if n_hard == 1 { 1.0 } else { 1.0 + t };
        let want = V::from_column_slice(&[u0, 2.0 + t, 0.0, 0.0, 0.0, 0.0]);
        assert!(same_u(&u, &want, 4.0 * f64::EPSILON), "{what}: u = {u:?}");
    }
    // In the hard level: t_H = 0.5 relaxes u₀ ≤ 1 to 1.5 as well; the safety row holds.
    let mut ws = PWs::new();
    let p = ws.solve_prioritized(&k, &a, &b, 2);
    assert_eq!(p.status, QpStatus::Solved, "{p:?}");
    assert_eq!(p.safety_relaxation, 0.0);
    let u = ws.solution().u;
    assert_exact_min(
        p.hard_relaxation,
        0.5,
        2.0,
        1.0,
        &k,
        &u,
        "zero row in the hard level",
    );
    let want = V::from_column_slice(&[1.0 + p.hard_relaxation, 2.0, 0.0, 0.0, 0.0, 0.0]);
    assert!(same_u(&u, &want, 4.0 * f64::EPSILON), "u = {u:?}");
}

/// When every row holds, `solve_prioritized` is `solve_warm`, bit for bit, over a sequence
/// (so that the warm starts agree too): the random stacks whose rows all hold (checked on a
/// third workspace first) and the random feasible instances of `oracle.rs` with random
/// `n_hard`.
#[test]
fn all_feasible_is_bit_identical_to_solve_warm() {
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let (mut prioritized, mut warm, mut probe) = (PWs::new(), PWs::new(), PWs::new());
    let mut compared = 0;
    for t in 0..1000 {
        let (k, a, b, n_hard) = if t % 2 == 0 {
            let s = stack(&mut rng);
            (s.k, s.a, s.b, s.n_hard)
        } else {
            let (k, a, b, _) = random_instance(&mut rng);
            let n_hard = rng.random_range(0..=a.len());
            (k, a, b, n_hard)
        };
        if probe.solve(&k, &a, &b).status != QpStatus::Solved {
            continue;
        }
        let p = prioritized.solve_prioritized(&k, &a, &b, n_hard);
        let w = *warm.solve_warm(&k, &a, &b);
        let want = Prioritized {
            status: QpStatus::Solved,
            hard_relaxation: 0.0,
            safety_relaxation: 0.0,
            solves: 1,
        };
        assert_eq!(p, want, "case {t}");
        // `{:?}` prints every f64 so that it reads back to the same bits (and −0 as −0).
        assert_eq!(
            format!("{:?}", prioritized.solution()),
            format!("{w:?}"),
            "case {t}"
        );
        compared += 1;
    }
    assert!(compared > 600, "{compared} feasible cases");
}

#[test]
fn invalid_input_is_reported() {
    let (k, a, b) = opposite_rows();
    let mut ws = PWs::new();
    assert_eq!(
        ws.solve_prioritized(&k, &a, &b, 4).status,
        QpStatus::InvalidInput
    );
    assert_eq!(
        ws.solve_prioritized(&k, &a, &b[..2], 0).status,
        QpStatus::InvalidInput
    );
    let many = vec![e(0); PMAX + 1];
    let bm = vec![1.0; PMAX + 1];
    assert_eq!(
        ws.solve_prioritized(&k, &many, &bm, 0).status,
        QpStatus::InvalidInput
    );
    let mut bad = b.clone();
    bad[2] = f64::NAN;
    assert_eq!(
        ws.solve_prioritized(&k, &a, &bad, 1).status,
        QpStatus::InvalidInput
    );
}
