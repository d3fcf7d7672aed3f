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
//! largest violation (an ℓ∞ relaxation, a linear programme in `(u, t)`), found by bisection
//! on the feasibility of the projection QP: the smallest `t` for which Goldfarb–Idnani finds
//! no Farkas certificate. The upper end of the bracket is the largest normalised violation of
//! the level at the projection onto the levels above it (feasible by construction), and the
//! bisection stops when the bracket is below [`RELAX_RTOL`] of it, so `t` is larger than the
//! exact minimum by at most that fraction: the relaxed rows are never tighter than the
//! programme's optimum allows, and the result is always feasible for the rows as relaxed.
//!
//! Hard rows are relaxed only if they contradict each other (for the controller: a Jacobian
//! so singular that `Jᵀ u` cannot reach the torque box); the controller then clamps the
//! torque itself, in joint space, where the box always has a point.

use super::{QpSolution, QpStatus, QpWorkspace};
use nalgebra::SVector;

/// Relative width of the final bisection bracket of a relaxation, `2⁻³⁰ ≈ 9.3e-10`: the
/// relaxation is within this fraction of its upper bracket above the exact minimum (30
/// bisection steps). Far below what a 1 ms step resolves, and above the feasibility
/// tolerance of the QP (`FEAS_TOL` ≈ 9e-13 relative), so that each tested `t` has a
/// definite answer.
pub const RELAX_RTOL: f64 = 1.0 / (1u64 << 30) as f64;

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
        if status != QpStatus::Infeasible {
            out.status = status;
            return out;
        }
        let mut norm = [1.0; MAX];
        for (n, row) in norm.iter_mut().zip(a) {
            let r = row.norm();
            if r > 0.0 {
                *n = r;
            }
        }
        let mut rb = [0.0; MAX];
        rb[..m].copy_from_slice(b);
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
        out.solves += 1;
        out.status = self.solve(k, a, &rb[..m]).status;
        out
    }

    /// The smallest uniform relaxation `t` of rows `[lo, hi)` (normalised by `norm`) such that
    /// rows `[0, hi)` with `rb` are feasible, `rb[lo..hi]` already at `b`; on return
    /// `rb[lo..hi]` holds the relaxed right-hand sides. `Err` carries a failed solve's status.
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
        match self.solve(k, &a[..hi], &rb[..hi]).status {
            QpStatus::Solved => return Ok(0.0),
            QpStatus::Infeasible => {}
            s => return Err(s),
        }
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
        while t_hi - t_lo > width {
            let mid = 0.5 * (t_lo + t_hi);
            set(rb, mid);
            *solves += 1;
            match self.solve(k, &a[..hi], &rb[..hi]).status {
                QpStatus::Solved => t_hi = mid,
                QpStatus::Infeasible => t_lo = mid,
                s => return Err(s),
            }
        }
        set(rb, t_hi);
        Ok(t_hi)
    }
}
