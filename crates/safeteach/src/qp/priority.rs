//! Two priority levels of rows with a lexicographic relaxation.
//!
//! The rows `[0, n_hard)` are *hard* (the robot's torque and torque-rate limits), the rows
//! `[n_hard, m)` *safety* rows (the barriers). When all rows hold together the result is the
//! plain projection. Otherwise each level in turn is relaxed by the smallest uniform amount
//! that makes it feasible together with the levels above it, in the metric of the problem:
//!
//! ```text
//!   t_H = min { t ≥ 0 : a_i·u ≤ b_i + t‖a_i‖, i hard, for some u }                (0 if hard rows hold)
//!   t_S = min { t ≥ 0 : hard rows relaxed by t_H, a_i·u ≤ b_i + t‖a_i‖, i safety, for some u }
//!   u*  = argmin ½‖u − k‖²  over the rows relaxed by t_H and t_S.
//! ```
//!
//! `t‖a_i‖` is the relaxation of row `i` measured as a distance in `u` (the row's own scale
//! does not matter); a zero row is relaxed in the units of its `b`. `t` is the smallest
//! largest violation (an ℓ∞ relaxation, a linear programme in `(u, t)`), found by bracketing
//! on the feasibility of the projection QP (bisection, with probes at the roots of the
//! infeasible solves' Farkas certificates, see `relaxation`): the smallest `t` for which
//! Goldfarb–Idnani finds a solution that satisfies every row of the level and above to the
//! QP's feasibility tolerance ([`FEAS_TOL`], checked on every inactive row, including those
//! the iteration skips as dependent, see `rows_hold`). The upper end of the bracket is the
//! largest normalised violation of the level at the projection onto the levels above it
//! (feasible by construction), and the search stops when the bracket is below [`RELAX_RTOL`]
//! of it.
//! The `t` returned is the upper end of the last bracket raised by the tolerance that its
//! solution was accepted with (`FEAS_TOL (|bᵢ|/‖aᵢ‖ + 2(‖u‖₁ + ‖k‖₁))`, the largest over
//! the level's rows, a few 1e-11 for data of order 1): at that `t` the accepted solution
//! satisfies every row of the level exactly, so `t` is not below the exact minimum (to
//! rounding, and in the safety level to the tolerance that the hard rows hold to), and above
//! it by at most `RELAX_RTOL` of the upper bracket plus that raise; a little more where a
//! step just above the minimum ends at a degenerate vertex and the iteration skips a
//! dependent row there as noise, which `rows_hold` rejects (seen: 4·10⁻¹⁰ above the minimum,
//! for a bracket of 2·10⁻⁹). The result is the projection onto the rows relaxed by that `t`,
//! every row satisfied to `FEAS_TOL`; if it did not pass the same check (never seen), the
//! upper end of the bracket itself, whose solution did, is used.
//!
//! Hard rows are relaxed only if they contradict each other (for the controller: a Jacobian
//! so singular that `Jᵀ u` cannot reach the torque box); the controller then clamps the
//! torque itself, in joint space, where the box always has a point.

use super::{QpSolution, QpStatus, QpWorkspace, FEAS_TOL};
use nalgebra::SVector;

/// Relative width of the final bracket of a relaxation, `2⁻³⁰ ≈ 9.3e-10`: the relaxation is
/// within this fraction of its upper bracket (plus the raise by the feasibility tolerance, see
/// the module documentation) above the exact minimum (30 steps of a plain bisection; the
/// certificate probes usually close it in a few). Far below what a 1 ms step resolves, and
/// above the feasibility tolerance of the QP (`FEAS_TOL` ≈ 9e-13 relative), so that each
/// tested `t` has a definite answer.
pub const RELAX_RTOL: f64 = 1.0 / (1u64 << 30) as f64;

/// Most probes at a Farkas certificate's root in one relaxation (see `relaxation`): each costs
/// one solve, like a bisection step; after them the bisection goes on alone.
const ROOT_PROBES: usize = 8;

/// Result of [`QpWorkspace::solve_prioritized`]; the solution itself is
/// [`QpWorkspace::solution`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prioritized {
    /// `Solved` (possibly with relaxed rows), or `InvalidInput` / `MaxIterations` of a solve.
    pub status: QpStatus,
    /// `t_H` (units of `u`): 0 unless the hard rows contradict each other.
    pub hard_relaxation: f64,
    /// `t_S` (units of `u`): 0 unless the safety rows contradict the (relaxed) hard rows.
    pub safety_relaxation: f64,
    /// QP solves this call made (1 when nothing is relaxed).
    pub solves: usize,
}

impl<const NV: usize, const MAX: usize> QpWorkspace<NV, MAX> {
    /// Solves the two-level problem of this file's documentation (rows `[0, n_hard)` hard,
    /// the rest safety rows), warm started when nothing needs relaxing. Allocation-free.
    pub fn solve_prioritized(
        &mut self,
        k: &SVector<f64, NV>,
        a: &[SVector<f64, NV>],
        b: &[f64],
        n_hard: usize,
    ) -> Prioritized {
        let m = a.len();
        let mut out = Prioritized {
            status: QpStatus::InvalidInput,
            hard_relaxation: 0.0,
            safety_relaxation: 0.0,
            solves: 1,
        };
        if m != b.len() || m > MAX || n_hard > m {
            self.sol = QpSolution::invalid();
            return out;
        }
        let status = self.solve_warm(k, a, b).status;
        let mut norm = [1.0; MAX];
        for (n, row) in norm.iter_mut().zip(a) {
            let r = row.norm();
            if r > 0.0 {
                *n = r;
            }
        }
        let mut rb = [0.0; MAX];
        rb[..m].copy_from_slice(b);
        // A `Solved` whose inactive rows do not all hold to the solver's own tolerance (a
        // dependent row skipped as noise at an ill-conditioned vertex) is not taken: the levels
        // are then relaxed like an infeasible problem, whose bisection checks every row.
        match status {
            QpStatus::Solved if self.rows_hold(k, a, &rb, &norm, m) => {
                out.status = status;
                return out;
            }
            QpStatus::Solved | QpStatus::Infeasible => {}
            _ => {
                out.status = status;
                return out;
            }
        }
        // Level 1: the hard rows alone.
        match self.relaxation(k, a, &mut rb, &norm, 0, n_hard, &mut out.solves) {
            Ok(t) => out.hard_relaxation = t,
            Err(s) => {
                out.status = s;
                return out;
            }
        }
        // Level 2: the safety rows below the (relaxed) hard rows.
        match self.relaxation(k, &a[..m], &mut rb, &norm, n_hard, m, &mut out.solves) {
            Ok(t) => out.safety_relaxation = t,
            Err(s) => {
                out.status = s;
                return out;
            }
        }
        // The last solve of the relaxations is the projection over all rows as relaxed.
        out.status = self.sol.status;
        out
    }

    /// The smallest uniform relaxation `t` of rows `[lo, hi)` (normalised by `norm`) such that
    /// rows `[0, hi)` with `rb` are feasible, `rb[lo..hi]` already at `b`; on return
    /// `rb[lo..hi]` holds the relaxed right-hand sides and (for `lo < hi`) the workspace's
    /// solution is the projection over rows `[0, hi)` with them. `Err` carries a failed solve's
    /// status.
    #[allow(clippy::too_many_arguments)]
    fn relaxation(
        &mut self,
        k: &SVector<f64, NV>,
        a: &[SVector<f64, NV>],
        rb: &mut [f64; MAX],
        norm: &[f64; MAX],
        lo: usize,
        hi: usize,
        solves: &mut usize,
    ) -> Result<f64, QpStatus> {
        if lo == hi {
            return Ok(0.0);
        }
        *solves += 1;
        let first = self.solve(k, &a[..hi], &rb[..hi]).status;
        match first {
            QpStatus::Solved if self.rows_hold(k, a, rb, norm, hi) => return Ok(0.0),
            QpStatus::Solved | QpStatus::Infeasible => {}
            s => return Err(s),
        }
        // The root of the infeasible solve's Farkas certificate: where the bisection probes
        // first (see the loop below).
        let mut root = self.certificate_root(rb, norm, lo, hi, 0.0);
        // Upper bracket: the largest normalised violation at the projection onto the rows
        // above this level (which are feasible: level 1 has none, level 2 the relaxed hard
        // rows).
        *solves += 1;
        let above = self.solve(k, &a[..lo], &rb[..lo]);
        if above.status != QpStatus::Solved {
            return Err(if above.status == QpStatus::Infeasible {
                QpStatus::InvalidInput
            } else {
                above.status
            });
        }
        let u = above.u;
        let base: [f64; MAX] = *rb;
        let mut t_hi = 0.0f64;
        for i in lo..hi {
            t_hi = t_hi.max((a[i].dot(&u) - base[i]) / norm[i]);
        }
        // The violation is measured at a point that satisfies the level relaxed by it, up to
        // the rounding of `a·u`: widen by the QP's own feasibility scale so that `t_hi` tests
        // feasible.
        let scale = (0..hi).fold(0.0f64, |s, i| s.max(base[i].abs() / norm[i])) + u.abs().sum();
        t_hi = t_hi.max(0.0) * (1.0 + 1e-12) + 64.0 * f64::EPSILON * scale;
        let set = |rb: &mut [f64; MAX], t: f64| {
            for i in lo..hi {
                rb[i] = base[i] + t * norm[i];
            }
        };
        let (mut t_lo, width) = (0.0, t_hi * RELAX_RTOL);
        // ‖u‖₁ of the solution accepted at t_hi; at the top, the projection above, which
        // satisfies the level as relaxed by t_hi exactly.
        let mut u1 = u.abs().sum();
        // The bracket keeps `t_lo` infeasible and `t_hi` feasible, each as a solve found it;
        // only the probes' places differ from a plain bisection. An infeasible solve's Farkas
        // certificate `y ≥ 0` (`Aᵀy ≈ 0`, `yᵀb(t) < 0`) stays a certificate for every `t` with
        // `yᵀb(t) < 0`, and `yᵀb(t)` is affine in `t`: its root `t_c` is a lower bound on the
        // minimum, and the minimum itself when `y` is the programme's optimal dual (LP duality).
        // So the loop probes `t_c + w/4`, and if that holds, `t_c − w/4`: two feasible-then-
        // infeasible answers close the bracket to `w/2` at once. An infeasible probe gives the
        // next certificate (a cutting-plane step on the dual); a feasible one below the root
        // (`Aᵀy` only ≈ 0) falls back to the midpoint. At most `ROOT_PROBES` such probes, then
        // plain bisection, so that the worst case stays that of the bisection plus those.
        let quarter = 0.25 * width;
        let mut below: Option<f64> = None;
        let mut budget = ROOT_PROBES;
        while t_hi - t_lo > width {
            let (mid, at_root) = if let Some(t) = below.take() {
                (t, false)
            } else if let Some(tc) = root
                .take()
                .filter(|tc| budget > 0 && tc - quarter > t_lo && tc + quarter < t_hi)
            {
                budget -= 1;
                (tc + quarter, true)
            } else {
                (0.5 * (t_lo + t_hi), false)
            };
            set(rb, mid);
            *solves += 1;
            let status = self.solve(k, &a[..hi], &rb[..hi]).status;
            match status {
                QpStatus::Solved if self.rows_hold(k, a, rb, norm, hi) => {
                    t_hi = mid;
                    u1 = self.sol.u.abs().sum();
                    if at_root {
                        below = Some(mid - 2.0 * quarter);
                    }
                }
                QpStatus::Solved | QpStatus::Infeasible => {
                    t_lo = mid;
                    root = self.certificate_root(rb, norm, lo, hi, mid);
                }
                s => return Err(s),
            }
        }
        // Raise t_hi by the largest violation of a level row that `rows_hold` accepted (in
        // units of t), so that the rows as relaxed hold exactly at the accepted solution.
        let c = 2.0 * (u1 + k.abs().sum());
        let raise = (lo..hi).fold(0.0f64, |r, i| {
            r.max(FEAS_TOL * ((base[i] + t_hi * norm[i]).abs() / norm[i] + c))
        });
        let t = t_hi + raise;
        set(rb, t);
        *solves += 1;
        let status = self.solve(k, &a[..hi], &rb[..hi]).status;
        if status == QpStatus::Solved && self.rows_hold(k, a, rb, norm, hi) {
            return Ok(t);
        }
        set(rb, t_hi);
        *solves += 1;
        self.solve(k, &a[..hi], &rb[..hi]);
        Ok(t_hi)
    }

    /// The root in `t` of the last solve's Farkas certificate `y` (when it was infeasible):
    /// with the level's rows `[lo, hi)` at `rb(t')` = `rb + (t' − t) norm`, `yᵀ rb(t')` is
    /// affine with slope `Σ_level yᵢ ‖aᵢ‖ > 0`, and negative (a certificate) below the root.
    /// `None` without a certificate, or when it does not involve the level.
    fn certificate_root(
        &self,
        rb: &[f64; MAX],
        norm: &[f64; MAX],
        lo: usize,
        hi: usize,
        t: f64,
    ) -> Option<f64> {
        if self.sol.status != QpStatus::Infeasible {
            return None;
        }
        let y = &self.sol.lambda;
        let s: f64 = (0..hi).map(|i| y[i] * rb[i]).sum();
        let d: f64 = (lo..hi).map(|i| y[i] * norm[i]).sum();
        let root = t - s / d;
        (s < 0.0 && d > 0.0 && root.is_finite()).then_some(root)
    }

    /// Whether the last solution satisfies every inactive row of `[0, hi)` to the solver's
    /// own acceptance, `aᵢ·u − bᵢ ≤ FEAS_TOL (|bᵢ| + 2‖aᵢ‖(‖u‖₁ + ‖k‖₁))` (a zero row is
    /// measured with `‖aᵢ‖ = 1`; it reaches here only with `bᵢ ≥ 0`, where it holds anyway).
    ///
    /// The iteration itself checks this for every row except the active ones (equalities
    /// of the factorisation) and a dependent row whose violation on the affine set of the
    /// active rows it takes for rounding noise: that allowance grows with the multipliers
    /// `r` of `a_p = Σ r_j a_j`, i.e. with the condition of the vertex. Near the exact
    /// minimum of a relaxation, `NV + 1` rows pass through almost one point, which is
    /// exactly that case: accepting it would let the bisection settle below the minimum,
    /// with a row of the level violated by up to that allowance (seen: `t` 2·10⁻¹⁰ below
    /// the minimum, a row violated by 27 times its tolerance). A bisection step counts as
    /// feasible only when this holds.
    fn rows_hold(
        &self,
        k: &SVector<f64, NV>,
        a: &[SVector<f64, NV>],
        rb: &[f64; MAX],
        norm: &[f64; MAX],
        hi: usize,
    ) -> bool {
        let sol = &self.sol;
        let c = 2.0 * (sol.u.abs().sum() + k.abs().sum());
        // The inequality first: it holds for almost every row, and the search of the active
        // set (up to NV entries) is then not needed.
        (0..hi).all(|i| {
            a[i].dot(&sol.u) - rb[i] <= FEAS_TOL * (rb[i].abs() + c * norm[i])
                || sol.active.contains(i)
        })
    }
}
