//! Exact, allocation-free projection QP of the 1 ms safety filter.
//!
//! [`QpWorkspace::solve`] computes the Euclidean projection of `k` onto a polyhedron,
//!
//! ```text
//!     min_u ½‖u − k‖²   subject to   A u ≤ b,      u, k ∈ ℝ^NV,  A ∈ ℝ^{m×NV},  0 ≤ m ≤ MAX,
//! ```
//!
//! together with multipliers `λ ≥ 0` of the optimality conditions `u = k − Aᵀλ`,
//! `A u ≤ b`, `λᵢ (A u − b)ᵢ = 0`.
//!
//! # Method
//!
//! The dual active-set method of Goldfarb and Idnani,
//!
//! * D. Goldfarb, A. Idnani, *A numerically stable dual method for solving strictly convex
//!   quadratic programs*, Mathematical Programming 27 (1983) 1–33,
//!
//! see also M. J. D. Powell, *On the quadratic programming algorithm of Goldfarb and
//! Idnani*, Mathematical Programming Study 25 (1985) 46–61. The Hessian is the identity, so
//! the Cholesky factor of the method is `I` and only the QR factorisation `N = J₁R` of the
//! active normals `N = [a_j]` is kept, with `J = [J₁ J₂]` orthogonal and `R` upper
//! triangular (G. H. Golub, C. F. Van Loan, *Matrix Computations*, 4th ed., §5.1 and
//! §6.5.2): adding a row costs one Householder reflection applied to `J`, removing one a
//! sequence of Givens rotations. `J` and `R⁻¹` are stored explicitly (`NV × NV`), so that
//! `Jᵀa`, `R⁻¹x` and `R⁻ᵀx` are matrix-vector products: at `NV = 6` the solver is bound
//! by latency, and a product has the critical path of a single dot product where a
//! substitution has `q` dependent steps.
//!
//! The iteration starts at the unconstrained minimum `u = k` (or at a warm-start active
//! set, see [`QpWorkspace::solve_warm`]) and adds one violated row at a time, the one
//! farthest from its half-space. For the new row `a_p`, `Jᵀa_p = (d₁, d₂)` splits it into
//! the part in the span of the active rows (`a_p = N r + z`, `r = R⁻¹d₁`) and the primal
//! step direction `z = J₂d₂`; the multiplier of `a_p` grows until `a_p·u = b_p` (full
//! step: `a_p` becomes active) or an active multiplier reaches zero first (partial step:
//! that row is dropped). If `‖d₂‖` vanishes (`a_p` linearly dependent on the active rows,
//! in particular when `NV` rows are active already) the step is purely dual and drops a
//! row; if no active multiplier decreases (`r ≤ 0`) the rows contradict each other and
//! `y = (1 at p, −r at the active rows) ≥ 0` is a Farkas certificate (`Aᵀy = 0`,
//! `bᵀy < 0`). The active normals are therefore always linearly independent and a
//! singular matrix is never factorised, however many rows touch the solution. A dependent
//! row whose violation, measured on the affine set of the active rows
//! (`s_p − Σ r_j (a_j·u − b_j)`, which cancels the rounding error of `u`), is only noise is
//! skipped until the active set grows: this is what keeps rows through an ill-conditioned
//! degenerate vertex from being swapped in and out forever. The dual objective grows
//! strictly at every full step, so the method is finite: the result is exact up to
//! rounding, not iterative-to-tolerance. After every full step `u` and `λ` are recomputed
//! from the factorisation (`Rᵀw = N_Aᵀk − b_A`, `u = k − J₁w`, `λ = R⁻¹w`), so rounding
//! errors do not accumulate along the iterations.
//!
//! Special cases: `m = 0` gives `u = k`; one row is solved in closed form,
//! `u = k − max(0, (a·k − b)/‖a‖²) a`.
//!
//! # Scaling and tolerances
//!
//! The tolerances ([`FEAS_TOL`], [`DEP_TOL`], [`RTOL`], justified where they are defined)
//! are multiples of `f64::EPSILON` relative to the data: row `i` is measured against
//! `|bᵢ| + ‖aᵢ‖(‖u‖₁ + ‖k‖₁)`, so they do not change when a row `(aᵢ, bᵢ)` or the whole
//! problem is scaled. The data are used in place when `|k_j| ≤ 2¹⁰⁰`, every `A u − b` met
//! is finite, and every row the method touches beyond that (candidates, active and
//! warm-start rows) has `‖aᵢ‖ ∈ [2⁻¹⁰⁰, 2¹⁰⁰]` (or `aᵢ = 0`) and `|bᵢ| ≤ 2¹⁰⁰`. Otherwise
//! the solve is restarted on a copy scaled by powers of two (each row so that
//! `max_j |a_ij| ∈ [1, 2)`, then `k` and `b` together so that they are below 1), which is
//! exact in binary floating point and rules out overflow for any finite data; non-finite
//! data are rejected there. An exactly zero row is redundant if `bᵢ ≥ 0` and makes the
//! problem infeasible if `bᵢ < 0`.
//!
//! # Real-time properties
//!
//! No heap allocation (all storage is in fixed-size arrays inside [`QpWorkspace`], built
//! once), no panics, no NaN in the output, and a bounded number of iterations
//! ([`QpWorkspace::set_max_iterations`]).
//!
//! # Files
//!
//! This file holds the API types and the entry points; `goldfarb_idnani.rs` the iteration and
//! its factorisation, `scaling.rs` the power-of-two scaling of data outside the safe range,
//! `kkt.rs` the conversion of the result (multipliers, KKT residuals, Farkas certificate) back
//! to the units of the original data, `priority.rs` the two priority levels (hard and safety
//! rows) with the lexicographic relaxation of a level that cannot hold.

mod goldfarb_idnani;
mod kkt;
mod priority;
mod scaling;

pub use priority::{Prioritized, RELAX_RTOL};

use goldfarb_idnani::{Core, Run};
use kkt::{finish, finish_infeasible};
use nalgebra::SVector;
use scaling::SAFE_ABS;

/// Relative primal feasibility tolerance, `2¹²·ε ≈ 9.1e-13`.
///
/// Row `i` counts as violated when
/// `aᵢ·u − bᵢ > FEAS_TOL · (|bᵢ| + 2‖aᵢ‖₂(‖u‖₁ + ‖k‖₁))`. The computed `aᵢ·u` carries a
/// rounding error below `NV·ε·‖aᵢ‖₂‖u‖₁`, and the `u` recomputed from the active
/// factorisation an error of about `κ·ε·(‖k‖₁ + ‖u‖₁)`, `κ` the condition number of the
/// active rows. `2¹²·ε` therefore accepts rounding amplified up to `κ ≈ 2¹¹/NV ≈ 300` as
/// "satisfied", so that rows through a degenerate vertex are not taken for violated
/// because of noise, while the violation it tolerates (`≲ 10⁻¹¹` relative to the data for
/// `NV = 6`) stays two orders of magnitude below the accuracy (1e-9) the filter needs.
pub const FEAS_TOL: f64 = 4096.0 * f64::EPSILON;

/// Relative linear-dependence tolerance, `2¹⁴·ε ≈ 3.6e-12`.
///
/// A new row `a_p` is linearly dependent on the active rows when the part of it orthogonal
/// to their span is short: `‖J₂ᵀa_p‖ ≤ DEP_TOL · ‖a_p‖`. `J` is orthogonal to working
/// precision, its error growing by a few `ε` per reflection or rotation applied (reset to
/// `I` at every cold start); for a row that lies *in* the span (an exact duplicate, a
/// parallel row, whose direction differs by an ulp, or a 7th row through a vertex in ℝ⁶)
/// the computed `‖J₂ᵀa_p‖/‖a_p‖` is below `~10²·ε` for moderately conditioned active rows
/// and the tens of updates seen in practice, so `2¹⁴·ε` leaves a safety factor of about
/// 100. Rows independent by less than this define vertices whose position is amplified by
/// more than `1/DEP_TOL ≈ 3·10¹¹` with respect to `b`, which `f64` data cannot pin down
/// anyway.
pub const DEP_TOL: f64 = 16384.0 * f64::EPSILON;

/// Relative threshold for a positive entry of `r = R⁻¹Q₁ᵀa_p` (the rates at which the
/// active multipliers decrease along a step, `a_p = Σ r_j a_j + z`), `2¹⁴·ε ≈ 3.6e-12`.
///
/// An entry with `‖r_j a_j‖ ≤ RTOL·‖a_p‖` is rounding noise of the triangular solve
/// (relative error `κ(R)·ε`); treating it as positive would hide an infeasibility
/// certificate behind a multiplier step of size `λ_j / r_j ~ 1/ε`.
pub const RTOL: f64 = 16384.0 * f64::EPSILON;

/// Outcome of a solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum QpStatus {
    /// The projection was found: `u` is optimal, `lambda` are its multipliers.
    Solved,
    /// The rows contradict each other (`{u : A u ≤ b}` is empty).
    ///
    /// Then `u = k` (the unfiltered input, returned unchanged: the caller must apply its
    /// own fallback), and `lambda` holds a Farkas certificate `y ≥ 0` with `Aᵀy ≈ 0` and
    /// `bᵀy < 0`, scaled so that its largest entry lies in `[1, 2)`; `active` is its support.
    Infeasible,
    /// Non-finite data, `a.len() != b.len()`, `m > MAX`, or (only for data spanning more
    /// than ~600 orders of magnitude) a result that is not representable in `f64`.
    ///
    /// Then `u = 0`, `lambda = 0`, `active` is empty and all residuals are `+∞`.
    InvalidInput,
    /// The iteration bound was reached (not observed in practice: Goldfarb–Idnani is finite).
    ///
    /// Then `u` is the last iterate: finite, but it may violate rows; the residuals tell by
    /// how much.
    MaxIterations,
}

/// KKT residuals of the returned `(u, λ)`, in the units of the original data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KktResiduals {
    /// Stationarity `‖u − k + Aᵀλ‖∞`.
    ///
    /// For [`QpStatus::Infeasible`] (`u = k`, `λ = y`) this is `‖Aᵀy‖∞`, the residual of the
    /// Farkas certificate.
    pub stationarity: f64,
    /// Primal infeasibility `max(0, maxᵢ (A u − b)ᵢ)`.
    pub primal: f64,
    /// Dual infeasibility `max(0, −minᵢ λᵢ)`: zero, as the returned `λ` is never negative.
    pub dual: f64,
    /// Complementarity `maxᵢ |λᵢ (A u − b)ᵢ|`.
    pub complementarity: f64,
}

impl KktResiduals {
    const INFINITE: Self = Self {
        stationarity: f64::INFINITY,
        primal: f64::INFINITY,
        dual: f64::INFINITY,
        complementarity: f64::INFINITY,
    };
}

/// A set of row indices (at most `MAX`), kept in increasing order, without allocation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ActiveSet<const MAX: usize> {
    idx: [usize; MAX],
    len: usize,
}

impl<const MAX: usize> ActiveSet<MAX> {
    /// The empty set.
    pub const fn new() -> Self {
        Self {
            idx: [0; MAX],
            len: 0,
        }
    }

    /// Number of indices.
    pub const fn len(&self) -> usize {
        self.len
    }

    /// `true` if the set is empty.
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The indices, in increasing order.
    pub fn as_slice(&self) -> &[usize] {
        &self.idx[..self.len]
    }

    /// `true` if row `i` is in the set.
    pub fn contains(&self, i: usize) -> bool {
        self.as_slice().contains(&i)
    }

    /// Removes all indices.
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// Inserts `i`, keeping the order; returns `false` (and does nothing) if the set is
    /// full or already contains `i`.
    pub fn insert(&mut self, i: usize) -> bool {
        if self.len >= MAX || self.contains(i) {
            return false;
        }
        self.insert_new(i);
        true
    }

    /// Inserts `i`, known not to be in the set, into a set that is not full.
    #[inline]
    fn insert_new(&mut self, i: usize) {
        let mut pos = self.len;
        while pos > 0 && self.idx[pos - 1] > i {
            self.idx[pos] = self.idx[pos - 1];
            pos -= 1;
        }
        self.idx[pos] = i;
        self.len += 1;
    }
}

impl<const MAX: usize> Default for ActiveSet<MAX> {
    fn default() -> Self {
        Self::new()
    }
}

/// Result of a solve; see [`QpStatus`] for what the fields hold in each case.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpSolution<const NV: usize, const MAX: usize> {
    /// Outcome.
    pub status: QpStatus,
    /// The projection (for [`QpStatus::Solved`]).
    pub u: SVector<f64, NV>,
    /// Multipliers `λᵢ ≥ 0`, indexed by row; zero for inactive rows and beyond `m`.
    pub lambda: [f64; MAX],
    /// Active rows: those carrying a multiplier in the final factorisation, increasing.
    ///
    /// At most `NV` rows and linearly independent: when more rows touch the solution
    /// (duplicates, a degenerate vertex) the others are satisfied with equality but have
    /// `λᵢ = 0`.
    pub active: ActiveSet<MAX>,
    /// Number of Goldfarb–Idnani steps (factorisation updates: additions, and partial or
    /// dual steps that drop a row; warm-start rows count as additions, a reused
    /// factorisation as none).
    pub iterations: usize,
    /// KKT residuals of `(u, lambda)`.
    pub residuals: KktResiduals,
}

impl<const NV: usize, const MAX: usize> QpSolution<NV, MAX> {
    fn invalid() -> Self {
        Self {
            status: QpStatus::InvalidInput,
            u: SVector::zeros(),
            lambda: [0.0; MAX],
            active: ActiveSet::new(),
            iterations: 0,
            residuals: KktResiduals::INFINITE,
        }
    }
}

/// `&[f64; N]` view of a column vector.
#[inline(always)]
fn arr<const N: usize>(v: &SVector<f64, N>) -> &[f64; N] {
    &v.data.0[0]
}

/// Preallocated solver for problems with `NV` variables and at most `MAX` rows.
///
/// Build it once (`QpWorkspace::new()`: a few kilobytes, no heap) and call
/// [`solve`](Self::solve) or [`solve_warm`](Self::solve_warm) every control cycle; neither
/// allocates.
#[derive(Clone, Debug)]
pub struct QpWorkspace<const NV: usize, const MAX: usize> {
    core: Core<NV, MAX>,
    /// Power-of-two scaled copy of data outside the safe range.
    srows: [SVector<f64, NV>; MAX],
    sb: [f64; MAX],
    sk: SVector<f64, NV>,
    /// `ŝcaled row i = 2^(−rexp[i]) · row i`, `b̂ᵢ = 2^(−rexp[i]−gexp) bᵢ`, `k̂ = 2^(−gexp) k`.
    rexp: [i32; MAX],
    gexp: i32,
    /// Active rows of the last solved problem, for warm starts: `warm[..warm_len]`.
    warm: [usize; NV],
    warm_len: usize,
    max_iter: usize,
    sol: QpSolution<NV, MAX>,
}

impl<const NV: usize, const MAX: usize> Default for QpWorkspace<NV, MAX> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const NV: usize, const MAX: usize> QpWorkspace<NV, MAX> {
    /// Default bound on Goldfarb–Idnani steps per solve, `8·(MAX + NV) + 16`.
    pub const DEFAULT_MAX_ITERATIONS: usize = 8 * (MAX + NV) + 16;

    /// A workspace with no previous solution.
    pub fn new() -> Self {
        Self {
            core: Core::new(),
            srows: [SVector::zeros(); MAX],
            sb: [0.0; MAX],
            sk: SVector::zeros(),
            rexp: [0; MAX],
            gexp: 0,
            warm: [0; NV],
            warm_len: 0,
            max_iter: Self::DEFAULT_MAX_ITERATIONS,
            sol: QpSolution::invalid(),
        }
    }

    /// Sets the bound on Goldfarb–Idnani steps per solve (at least 1).
    pub fn set_max_iterations(&mut self, n: usize) {
        self.max_iter = n.max(1);
    }

    /// The bound on Goldfarb–Idnani steps per solve.
    pub fn max_iterations(&self) -> usize {
        self.max_iter
    }

    /// The result of the last solve.
    pub fn solution(&self) -> &QpSolution<NV, MAX> {
        &self.sol
    }

    /// Forgets the active set remembered for [`solve_warm`](Self::solve_warm).
    pub fn reset_warm_start(&mut self) {
        self.warm_len = 0;
    }

    /// Solves `min ½‖u − k‖² s.t. a[i]·u ≤ b[i]` from a cold start (`u = k`, no active row).
    ///
    /// `a` holds the rows of `A`; `a.len() == b.len() ≤ MAX` is required.
    pub fn solve(
        &mut self,
        k: &SVector<f64, NV>,
        a: &[SVector<f64, NV>],
        b: &[f64],
    ) -> &QpSolution<NV, MAX> {
        self.solve_impl(k, a, b, false);
        &self.sol
    }

    /// Like [`solve`](Self::solve), but starts from the active set of the last
    /// [`QpStatus::Solved`] result of this workspace (row indices are taken to mean the
    /// same rows).
    ///
    /// The guess only shortens the work, it never changes the answer: rows of it that are
    /// out of range or linearly dependent are skipped, rows with negative multipliers are
    /// dropped until the guess is a valid Goldfarb–Idnani starting point, and the method
    /// then runs to the exact optimum as from a cold start. If the guessed rows are
    /// unchanged bit for bit since that solve, its factorisation is reused as it is (only
    /// `u` and `λ` are recomputed for the new `k` and `b`).
    pub fn solve_warm(
        &mut self,
        k: &SVector<f64, NV>,
        a: &[SVector<f64, NV>],
        b: &[f64],
    ) -> &QpSolution<NV, MAX> {
        self.solve_impl(k, a, b, true);
        &self.sol
    }

    fn solve_impl(&mut self, k: &SVector<f64, NV>, a: &[SVector<f64, NV>], b: &[f64], warm: bool) {
        let m = a.len();
        if m != b.len() || m > MAX {
            self.sol = QpSolution::invalid();
            return;
        }
        // In place if k is in the safe range and the rows turn out to be (checked on the
        // way, by the first pass over them); otherwise on a scaled copy.
        if k.iter().all(|x| x.abs() <= SAFE_ABS) && self.solve_on(k, a, b, warm, false) {
            return;
        }
        if !self.load_scaled(k, a, b) {
            self.sol = QpSolution::invalid();
            return;
        }
        let done = self.solve_on(k, a, b, warm, true);
        debug_assert!(done, "scaled data are always in the safe range");
        if !done {
            self.sol = QpSolution::invalid();
        }
    }

    /// Solves on the data in place (`scaled = false`) or on the scaled copy; `false` if
    /// the data are outside the safe range (only possible in place).
    fn solve_on(
        &mut self,
        k: &SVector<f64, NV>,
        a: &[SVector<f64, NV>],
        b: &[f64],
        warm: bool,
        scaled: bool,
    ) -> bool {
        let m = a.len();
        let (rows, bb, kk): (&[SVector<f64, NV>], &[f64], &SVector<f64, NV>) = if scaled {
            (&self.srows[..m], &self.sb[..m], &self.sk)
        } else {
            (a, b, k)
        };
        let kk = arr(kk);
        let core = &mut self.core;
        core.m = m;
        core.iters = 0;
        core.max_iter = self.max_iter;
        core.k1 = kk.iter().map(|x| x.abs()).sum();
        let run = match m {
            0 => {
                core.saved_valid = false;
                core.q = 0;
                core.u = *kk;
                core.smax = 0.0;
                Run::Done(QpStatus::Solved)
            }
            1 => core.closed_form(rows, bb, kk),
            _ => core.run(rows, bb, kk, warm.then_some(&self.warm[..self.warm_len])),
        };
        let (rexp, gexp) = (&self.rexp, self.gexp);
        match run {
            Run::Unsafe => return false,
            Run::ZeroRow(i) => {
                core.saved_valid = false;
                core.u = *kk;
                core.compute_s(rows, bb);
                core.cert[..m].fill(0.0);
                core.cert[i] = 1.0;
                finish_infeasible(&mut self.sol, core, rows, k, rexp, gexp, scaled, b[i]);
            }
            Run::Done(QpStatus::Infeasible) => {
                core.u = *kk;
                core.compute_s(rows, bb);
                finish_infeasible(&mut self.sol, core, rows, k, rexp, gexp, scaled, 0.0);
            }
            Run::Done(status) => {
                if status == QpStatus::MaxIterations {
                    core.compute_s(rows, bb);
                }
                finish(&mut self.sol, core, rows, kk, rexp, gexp, scaled, status);
                if status == QpStatus::Solved && self.sol.status == QpStatus::Solved {
                    // Copied from the factorisation's list, not from `sol.active`, which was
                    // just written element-wise: re-reading it in wide loads would stall on
                    // store forwarding (measured: 14 ns of a 116 ns solve).
                    self.warm = core.act;
                    self.warm_len = core.q;
                }
            }
        }
        true
    }
}
