//! The Goldfarb–Idnani dual active-set iteration on the factorisation `N = J₁R` of the
//! active normals (see the [module documentation](super)): the state [`Core`], adding a
//! violated row (full, partial and dual steps), dropping one, warm starts and reuse of the
//! last factorisation, and the Farkas certificate of contradicting rows.

use super::scaling::{row_safe, SAFE_ABS};
use super::{arr, QpStatus, DEP_TOL, FEAS_TOL, RTOL};
use nalgebra::SVector;

/// "No index" marker.
const NONE: usize = usize::MAX;

/// Rows from which the scans work on a column copy of the rows
/// ([`Core::load_columns`]). Measured with `examples/dump_qp`: on stage B's 44 rows the copy
/// pays; on stage A's 4 rows it made the solve slower (182 → 234–352 ns).
const COLUMNS_FROM: usize = 12;

/// Outcome of adding one violated row.
enum Add {
    Added,
    /// The row is linearly dependent on the active rows and satisfied on their affine set:
    /// its measured violation was rounding noise of `u`. `moved`: partial steps before that
    /// moved `u` along a step (it needs [`Core::refine`] before it is accepted).
    Skipped {
        moved: bool,
    },
    Infeasible,
    MaxIterations,
}

/// Outcome of [`Core::run`].
pub(super) enum Run {
    Done(QpStatus),
    /// Data outside the safe range (or non-finite): solve again on a scaled copy.
    Unsafe,
    /// An exactly zero row with `b < 0`.
    ZeroRow(usize),
}

/// Outcome of the first (validating) check.
enum First {
    Ok(Option<usize>),
    Unsafe,
    ZeroRow(usize),
}

/// The Goldfarb–Idnani state; the data (`rows`, `b`, `k`) are passed to every method.
#[derive(Clone, Debug)]
pub(super) struct Core<const NV: usize, const MAX: usize> {
    /// `‖aᵢ‖²`, valid where `n2ok` (computed, and the row validated, on first use).
    pub(super) n2: [f64; MAX],
    pub(super) n2ok: [bool; MAX],
    /// `A u − b`.
    pub(super) s: [f64; MAX],
    /// `max(0, maxᵢ sᵢ)`, kept by [`check`](Self::check) and [`compute_s`](Self::compute_s).
    pub(super) smax: f64,
    pub(super) is_act: [bool; MAX],
    /// Rows found implied by the current active rows (cleared when that set grows).
    pub(super) skip: [bool; MAX],
    /// Number of rows.
    pub(super) m: usize,
    /// `‖k‖₁`.
    pub(super) k1: f64,
    pub(super) u: [f64; NV],
    /// Columns of the orthogonal `J = [J₁ J₂]` with `N = J₁R`.
    pub(super) jm: [[f64; NV]; NV],
    pub(super) j_identity: bool,
    /// Columns of `R` (upper triangular `q × q`, zero below the diagonal; columns beyond `q`
    /// may be stale and are never read).
    pub(super) rm: [[f64; NV]; NV],
    /// Columns of `R⁻¹` (upper triangular), kept explicitly so that the triangular solves
    /// are matrix-vector products: at `NV = 6` the solves are latency-bound, and a product
    /// has a critical path of one dot product instead of `q` dependent steps.
    pub(super) ri: [[f64; NV]; NV],
    /// Row of each active position.
    pub(super) act: [usize; NV],
    pub(super) lam: [f64; NV],
    /// `a·k − b` of each active row.
    pub(super) cval: [f64; NV],
    pub(super) q: usize,
    /// Active rows (values) the current factorisation was built from, for reuse.
    pub(super) saved: [[f64; NV]; NV],
    /// `true` if `jm`, `rm`, `ri`, `act[..q]` and `saved[..q]` describe a factorisation.
    pub(super) saved_valid: bool,
    /// Farkas certificate, by row (valid after an infeasible solve).
    pub(super) cert: [f64; MAX],
    /// The rows by column (`cols[j][i]` = `rows[i][j]`), copied once per [`run`](Self::run)
    /// so that the scans compute `A u` across rows in vector lanes: the scans are most of a
    /// solve's time on the limits' 44 rows, and a row-wise 7-term dot product does not
    /// vectorise.
    cols: [[f64; MAX]; NV],
    /// Whether [`cols`](Self::cols) holds this solve's rows.
    cols_loaded: bool,
    pub(super) iters: usize,
    pub(super) max_iter: usize,
}

impl<const NV: usize, const MAX: usize> Core<NV, MAX> {
    pub(super) fn new() -> Self {
        Self {
            n2: [0.0; MAX],
            n2ok: [false; MAX],
            s: [0.0; MAX],
            smax: 0.0,
            is_act: [false; MAX],
            skip: [false; MAX],
            m: 0,
            k1: 0.0,
            u: [0.0; NV],
            jm: identity(),
            j_identity: true,
            rm: [[0.0; NV]; NV],
            ri: [[0.0; NV]; NV],
            act: [0; NV],
            lam: [0.0; NV],
            cval: [0.0; NV],
            q: 0,
            saved: [[0.0; NV]; NV],
            saved_valid: false,
            cert: [0.0; MAX],
            cols: [[0.0; MAX]; NV],
            cols_loaded: false,
            iters: 0,
            max_iter: 1,
        }
    }

    /// `s = A u − b` and the violated inactive row farthest (in Euclidean distance) from
    /// its half-space; also `smax`.
    #[inline]
    fn check(&mut self, rows: &[SVector<f64, NV>], b: &[f64]) -> First {
        self.scan::<false>(rows, b)
    }

    /// The first check of a solve: also validates the data. A row with a non-finite entry
    /// (or whose product with `u` overflows) makes its `s` non-finite; the rows that the
    /// method touches beyond `s` (candidates, warm-start and active rows) are validated
    /// when their `‖a‖²` is first computed ([`norm2`](Self::norm2)).
    fn check_first(&mut self, rows: &[SVector<f64, NV>], b: &[f64]) -> First {
        self.scan::<true>(rows, b)
    }

    /// `‖aᵢ‖²`, computed and the row validated on first use: `Err(Unsafe)` if the row is
    /// outside the safe range, `Err(ZeroRow)` if it is exactly zero with `bᵢ < 0`.
    #[inline]
    fn norm2(&mut self, rows: &[SVector<f64, NV>], b: &[f64], i: usize) -> Result<f64, First> {
        if self.n2ok[i] {
            return Ok(self.n2[i]);
        }
        let r = arr(&rows[i]);
        let n2 = dot(r, r);
        if !row_safe(n2, b[i]) {
            if !(n2 == 0.0 && r.iter().all(|x| *x == 0.0) && b[i].abs() <= SAFE_ABS) {
                return Err(First::Unsafe); // tiny (even underflowing), huge or non-finite
            }
            if b[i] < 0.0 {
                return Err(First::ZeroRow(i));
            }
        }
        self.n2[i] = n2;
        self.n2ok[i] = true;
        Ok(n2)
    }

    /// One pass over the rows for [`check`](Self::check) and
    /// [`check_first`](Self::check_first).
    #[inline(always)]
    fn scan<const VALIDATE: bool>(&mut self, rows: &[SVector<f64, NV>], b: &[f64]) -> First {
        let u = self.u;
        let u1: f64 = u.iter().map(|x| x.abs()).sum();
        let c = 2.0 * FEAS_TOL * (u1 + self.k1);
        let c2 = c * c;
        let mut best = NONE;
        let mut best_s2 = 0.0;
        let mut best_n2 = 1.0;
        let mut finite = true;
        let m = rows.len().min(MAX);
        let smax = self.slacks(m, rows, b);
        for (i, &bi) in b.iter().enumerate().take(m) {
            let si = self.s[i];
            if VALIDATE {
                finite &= si.is_finite();
            }
            // Cheap necessary condition first (`&`, not `&&`: one well-predicted branch on
            // the combined condition; the sign of `e` alone is noise on active rows); then
            // s − FEAS_TOL|b| > c‖a‖ without a sqrt.
            let e = si - FEAS_TOL * bi.abs();
            if (e > 0.0) & !self.is_act[i] & !self.skip[i] {
                let n2 = match self.norm2(rows, b, i) {
                    Ok(n2) => n2,
                    Err(f) => return f,
                };
                if e * e > c2 * n2 {
                    let s2 = si * si;
                    // s2 / n2 > best_s2 / best_n2, without divisions.
                    if best == NONE || s2 * best_n2 > best_s2 * n2 {
                        best = i;
                        best_s2 = s2;
                        best_n2 = n2;
                    }
                }
            }
        }
        self.smax = smax;
        if VALIDATE && !finite {
            return First::Unsafe;
        }
        First::Ok((best != NONE).then_some(best))
    }

    /// Copies `rows` into [`cols`](Self::cols) when there are enough of them for the copy to
    /// pay ([`COLUMNS_FROM`]).
    fn load_columns(&mut self, rows: &[SVector<f64, NV>]) {
        self.cols_loaded = rows.len() >= COLUMNS_FROM;
        if !self.cols_loaded {
            return;
        }
        for (i, r) in rows.iter().enumerate().take(MAX) {
            for (col, x) in self.cols.iter_mut().zip(r.iter()) {
                col[i] = *x;
            }
        }
    }

    /// `s = A u − b` on the first `m` rows: from [`cols`](Self::cols) if they were loaded
    /// (in vector lanes across rows), else row by row. Both follow [`dot`]'s order of
    /// operations per row (two partial sums, over the even and the odd columns), so that
    /// each `sᵢ` is the row-wise product's bit for bit.
    #[inline(always)]
    fn columns_times_u(&mut self, m: usize, rows: &[SVector<f64, NV>], b: &[f64]) {
        let u = self.u;
        let b = &b[..m];
        if !self.cols_loaded {
            for ((si, r), bi) in self.s.iter_mut().zip(rows).zip(b) {
                *si = dot(arr(r), &u) - bi;
            }
            return;
        }
        let s = &mut self.s[..m];
        let cols: [&[f64]; NV] = std::array::from_fn(|j| &self.cols[j][..m]);
        // Row by row with the columns unrolled: the compiler puts neighbouring rows in
        // vector lanes, and each row's partial sums stay in registers.
        for (i, (si, bi)) in s.iter_mut().zip(b).enumerate() {
            let (mut e, mut o) = (0.0, 0.0);
            let mut j = 0;
            while j + 1 < NV {
                e += cols[j][i] * u[j];
                o += cols[j + 1][i] * u[j + 1];
                j += 2;
            }
            if j < NV {
                e += cols[j][i] * u[j];
            }
            *si = (e + o) - bi;
        }
    }

    /// `s = A u − b` only (and `smax`).
    pub(super) fn compute_s(&mut self, rows: &[SVector<f64, NV>], b: &[f64]) {
        self.smax = self.slacks(rows.len().min(MAX), rows, b);
    }

    /// `s = A u − b` on the first `m` rows; returns `max(0, maxᵢ sᵢ)` (a NaN is ignored here
    /// and caught by the validation), taken in four independent lanes: one running maximum
    /// would be a chain of dependent `max`es.
    #[inline(always)]
    fn slacks(&mut self, m: usize, rows: &[SVector<f64, NV>], b: &[f64]) -> f64 {
        self.columns_times_u(m, rows, b);
        let mut smax = 0.0f64;
        let mut lanes = [0.0f64; 4];
        let chunks = self.s[..m].chunks_exact(4);
        for x in chunks.remainder() {
            smax = if *x > smax { *x } else { smax };
        }
        for c in chunks {
            for (l, x) in lanes.iter_mut().zip(c) {
                *l = if *x > *l { *x } else { *l };
            }
        }
        for l in lanes {
            smax = if l > smax { l } else { smax };
        }
        smax
    }

    /// `Jᵀx`.
    #[inline(always)]
    fn jt_times(&self, x: &[f64; NV]) -> [f64; NV] {
        if self.j_identity {
            return *x;
        }
        let mut d = [0.0; NV];
        for (dc, col) in d.iter_mut().zip(&self.jm) {
            *dc = dot(col, x);
        }
        d
    }

    /// `R⁻¹x` on the first `q` coordinates (`x[q..]` ignored, result zero beyond `q`).
    #[inline(always)]
    fn r_solve(&self, x: [f64; NV]) -> [f64; NV] {
        let q = self.q;
        let mut r = [0.0; NV];
        for (j, (col, xj)) in self.ri.iter().zip(&x).enumerate() {
            let xj = if j < q { *xj } else { 0.0 };
            for (ri, c) in r.iter_mut().zip(col) {
                *ri += c * xj;
            }
        }
        r
    }

    /// `R⁻ᵀx` on the first `q` coordinates (`x[q..]` ignored, result zero beyond `q`).
    #[inline(always)]
    fn rt_solve(&self, x: [f64; NV]) -> [f64; NV] {
        let q = self.q;
        let mut xm = [0.0; NV];
        for (j, (m, xj)) in xm.iter_mut().zip(&x).enumerate() {
            *m = if j < q { *xj } else { 0.0 };
        }
        let mut w = [0.0; NV];
        for (i, (wi, col)) in w.iter_mut().zip(&self.ri).enumerate() {
            *wi = if i < q { dot(col, &xm) } else { 0.0 };
        }
        w
    }

    /// Column `j` of `R⁻¹` from columns `..j` of `R⁻¹` and column `j` of `R`:
    /// `R⁻¹[.., j] = (−R⁻¹[..j, ..j] R[..j, j] / R_jj, 1 / R_jj)`.
    #[inline(always)]
    fn ri_column(&mut self, j: usize) {
        let rjj = self.rm[j][j];
        let inv = 1.0 / rjj;
        let mut col = [0.0; NV];
        for (t, c) in self.ri.iter().enumerate().take(j) {
            let f = self.rm[j][t] * inv;
            for (x, ct) in col.iter_mut().zip(c) {
                *x -= f * ct;
            }
        }
        col[j] = inv;
        self.ri[j] = col;
    }

    /// Appends row `p` (with `d = Jᵀa_p`, `z2 = ‖d[q..]‖² > 0`) to the active set: one
    /// Householder reflection `H` with `H d[q..] = β e₁`, `J ← J diag(I, H)`, and
    /// `R[.., q] = (d[..q], β)`.
    /// `cval = a_p·k − b_p`, `lam_p` its multiplier.
    /// `r = R⁻¹d[..q]` (as computed by [`r_solve`](Self::r_solve)) gives the new column of
    /// `R⁻¹`, `(−r/β, 1/β)`.
    fn push(&mut self, p: usize, d: &[f64; NV], r: &[f64; NV], z2: f64, lam_p: f64, cval: f64) {
        let q = self.q;
        let beta;
        if q + 1 == NV {
            beta = d[q];
        } else {
            let nrm = z2.sqrt();
            let alpha = d[q];
            beta = if alpha >= 0.0 { -nrm } else { nrm };
            let mut v = [0.0; NV];
            for (c, (vc, dc)) in v.iter_mut().zip(d).enumerate() {
                *vc = if c < q { 0.0 } else { *dc };
            }
            v[q] = alpha - beta;
            let f = 1.0 / (nrm * (nrm + alpha.abs())); // 2 / ‖v‖²
            if self.j_identity {
                // J = I, so J diag(I, H) = diag(I, H) = I − f v vᵀ.
                for (c, col) in self.jm.iter_mut().enumerate() {
                    let fc = f * v[c];
                    for (i, x) in col.iter_mut().enumerate() {
                        *x = if i == c { 1.0 } else { 0.0 } - fc * v[i];
                    }
                }
                self.j_identity = false;
            } else {
                // v[..q] = 0: all columns can be updated, the first q do not change.
                let mut y = [0.0; NV];
                for (col, vc) in self.jm.iter().zip(&v) {
                    for (yi, x) in y.iter_mut().zip(col) {
                        *yi += vc * x;
                    }
                }
                for (col, vc) in self.jm.iter_mut().zip(&v) {
                    let fc = f * vc;
                    for (x, yi) in col.iter_mut().zip(&y) {
                        *x -= fc * yi;
                    }
                }
            }
        }
        // Fixed-size masked writes (no variable-length copies, which become library calls).
        let inv = 1.0 / beta;
        for (i, ((x, y), (&di, &ri))) in self.rm[q]
            .iter_mut()
            .zip(self.ri[q].iter_mut())
            .zip(d.iter().zip(r))
            .enumerate()
        {
            (*x, *y) = if i < q {
                (di, -ri * inv)
            } else if i == q {
                (beta, inv)
            } else {
                (0.0, 0.0)
            };
        }
        self.act[q] = p;
        self.lam[q] = lam_p;
        self.cval[q] = cval;
        self.is_act[p] = true;
        self.q = q + 1;
    }

    /// Removes active position `l`: shift the columns of `R` after it left and rotate the
    /// resulting Hessenberg matrix back to triangular form (Givens rotations, applied to
    /// the columns of `J` as well).
    fn drop(&mut self, l: usize) {
        let q = self.q;
        self.is_act[self.act[l]] = false;
        for c in l..q - 1 {
            self.rm[c] = self.rm[c + 1];
            self.act[c] = self.act[c + 1];
            self.lam[c] = self.lam[c + 1];
            self.cval[c] = self.cval[c + 1];
        }
        for c in l..q - 1 {
            let x = self.rm[c][c];
            let y = self.rm[c][c + 1];
            let h = (x * x + y * y).sqrt();
            let (g, s) = (x / h, y / h);
            self.rm[c][c] = h;
            self.rm[c][c + 1] = 0.0;
            for col in &mut self.rm[c + 1..q - 1] {
                let (r1, r2) = (col[c], col[c + 1]);
                col[c] = g * r1 + s * r2;
                col[c + 1] = g * r2 - s * r1;
            }
            let (lo, hi) = self.jm.split_at_mut(c + 1);
            for (j1, j2) in lo[c].iter_mut().zip(hi[0].iter_mut()) {
                let (a1, a2) = (*j1, *j2);
                *j1 = g * a1 + s * a2;
                *j2 = g * a2 - s * a1;
            }
            self.j_identity = false;
        }
        self.rm[q - 1] = [0.0; NV];
        self.ri[q - 1] = [0.0; NV];
        for c in l..q - 1 {
            self.ri_column(c);
        }
        self.q = q - 1;
    }

    /// Recomputes `u = k − J₁w` and `λ = R⁻¹w` (unclamped) from `Rᵀw = N_Aᵀk − b_A`;
    /// returns `(min λ, argmin)`.
    fn refine(&mut self, k: &[f64; NV]) -> (f64, usize) {
        let q = self.q;
        let w = self.rt_solve(self.cval);
        let lam = self.r_solve(w);
        let mut u = *k;
        for (col, wc) in self.jm.iter().zip(&w) {
            // w[q..] = 0
            for (ui, x) in u.iter_mut().zip(col) {
                *ui -= wc * x;
            }
        }
        self.u = u;
        let mut lmin = f64::INFINITY;
        let mut pos = 0;
        for (i, &li) in lam.iter().enumerate().take(q) {
            if li < lmin {
                lmin = li;
                pos = i;
            }
        }
        self.lam = lam; // zero beyond q
        (lmin, pos)
    }

    fn clamp_lambda(&mut self) {
        for l in &mut self.lam[..self.q] {
            *l = l.max(0.0);
        }
    }

    /// Resets to the empty active set, `u = k`.
    fn reset(&mut self, k: &[f64; NV]) {
        self.q = 0;
        if !self.j_identity {
            self.jm = identity();
            self.j_identity = true;
        }
        self.u = *k;
    }

    /// One row: closed form (with the validation of that row).
    pub(super) fn closed_form(
        &mut self,
        rows: &[SVector<f64, NV>],
        b: &[f64],
        k: &[f64; NV],
    ) -> Run {
        self.saved_valid = false;
        self.cols_loaded = false;
        let a = arr(&rows[0]);
        let n2 = dot(a, a);
        self.n2[0] = n2;
        let mut u = *k;
        self.q = 0;
        let s = dot(a, &u) - b[0];
        if !row_safe(n2, b[0]) {
            if n2 == 0.0 && a.iter().all(|x| *x == 0.0) && b[0].abs() <= SAFE_ABS {
                if b[0] < 0.0 {
                    return Run::ZeroRow(0);
                }
            } else {
                return Run::Unsafe;
            }
        }
        let e = s - FEAS_TOL * b[0].abs();
        let c = 4.0 * FEAS_TOL * self.k1;
        if e > 0.0 && e * e > c * c * n2 {
            let l = s / n2;
            for (ui, ai) in u.iter_mut().zip(a) {
                *ui -= l * ai;
            }
            self.act[0] = 0;
            self.lam[0] = l;
            self.q = 1;
            self.iters = 1;
        }
        self.s[0] = dot(a, &u) - b[0];
        self.smax = self.s[0].max(0.0);
        self.u = u;
        Run::Done(QpStatus::Solved)
    }

    /// The Goldfarb–Idnani iteration.
    pub(super) fn run(
        &mut self,
        rows: &[SVector<f64, NV>],
        b: &[f64],
        k: &[f64; NV],
        warm: Option<&[usize]>,
    ) -> Run {
        self.is_act = [false; MAX];
        self.skip = [false; MAX];
        self.n2ok = [false; MAX];
        self.load_columns(rows);
        let reused = warm.is_some() && self.reuse(rows, b, k);
        if !reused {
            self.reset(k);
            if let Some(w) = warm {
                self.warm_start(rows, b, k, w);
            }
        }
        self.saved_valid = false;
        let mut next = match self.check_first(rows, b) {
            First::Ok(p) => p,
            First::Unsafe => return Run::Unsafe,
            First::ZeroRow(i) => return Run::ZeroRow(i),
        };
        // `u` was last moved along a (partial) step rather than recomputed by `refine`.
        let mut stepped = false;
        let status = loop {
            let Some(p) = next else {
                if stepped {
                    // Recompute u and λ from the factorisation and check again: the result
                    // is accepted only as refined.
                    stepped = false;
                    self.refine(k);
                    self.clamp_lambda();
                    next = match self.check(rows, b) {
                        First::Ok(p) => p,
                        First::Unsafe => return Run::Unsafe,
                        First::ZeroRow(i) => return Run::ZeroRow(i),
                    };
                    continue;
                }
                break QpStatus::Solved;
            };
            match self.add(rows, b, k, p) {
                Add::Added => {
                    self.skip = [false; MAX];
                    stepped = false;
                }
                Add::Skipped { moved } => stepped |= moved,
                Add::Infeasible => break QpStatus::Infeasible,
                Add::MaxIterations => break QpStatus::MaxIterations,
            }
            next = match self.check(rows, b) {
                First::Ok(p) => p,
                First::Unsafe => return Run::Unsafe,
                First::ZeroRow(i) => return Run::ZeroRow(i),
            };
        };
        if status == QpStatus::Solved {
            // (A reused factorisation that no step changed has its rows saved already.)
            if !(reused && self.iters == 0) {
                for j in 0..self.q {
                    self.saved[j] = *arr(&rows[self.act[j]]);
                }
            }
            self.saved_valid = true;
        }
        Run::Done(status)
    }

    /// Reuses the factorisation of the last solve if its active rows are unchanged
    /// (bit for bit): then only `u` and `λ` need recomputing.
    fn reuse(&mut self, rows: &[SVector<f64, NV>], b: &[f64], k: &[f64; NV]) -> bool {
        if !self.saved_valid || self.q == 0 {
            return false;
        }
        for j in 0..self.q {
            let p = self.act[j];
            if p >= self.m || !same(arr(&rows[p]), &self.saved[j]) {
                return false;
            }
        }
        for j in 0..self.q {
            let p = self.act[j];
            self.cval[j] = dot(arr(&rows[p]), k) - b[p];
            self.is_act[p] = true;
            self.n2ok[p] = true; // same row as when it was validated
        }
        self.make_dual_feasible(k);
        true
    }

    /// Builds a Goldfarb–Idnani starting pair from a guessed active set (its independent
    /// rows).
    fn warm_start(&mut self, rows: &[SVector<f64, NV>], b: &[f64], k: &[f64; NV], warm: &[usize]) {
        for &p in warm {
            if self.q >= NV || self.iters >= self.max_iter {
                break;
            }
            if p >= self.m {
                continue;
            }
            let r = arr(&rows[p]);
            let n2 = dot(r, r);
            if !row_safe(n2, b[p]) {
                continue; // left to the checks
            }
            self.n2[p] = n2;
            self.n2ok[p] = true;
            let d = self.jt_times(r);
            let z2: f64 = d[self.q..].iter().map(|v| v * v).sum();
            if z2 <= DEP_TOL * DEP_TOL * self.n2[p] {
                continue;
            }
            let cval = dot(arr(&rows[p]), k) - b[p];
            let r = self.r_solve(d);
            self.push(p, &d, &r, z2, 0.0, cval);
            self.iters += 1;
        }
        self.make_dual_feasible(k);
    }

    /// Drops rows with negative multipliers until `u` minimises `½‖u − k‖²` on the affine
    /// set of the active rows with `λ ≥ 0`: a valid Goldfarb–Idnani starting pair.
    fn make_dual_feasible(&mut self, k: &[f64; NV]) {
        while self.q > 0 {
            let (lmin, pos) = self.refine(k);
            if lmin >= 0.0 || self.iters >= self.max_iter {
                break;
            }
            self.drop(pos);
            self.iters += 1;
            if self.q == 0 {
                self.u = *k;
            }
        }
        self.clamp_lambda();
    }

    /// Adds violated row `p` (Goldfarb–Idnani steps 2 and 3 for one row).
    fn add(&mut self, rows: &[SVector<f64, NV>], b: &[f64], k: &[f64; NV], p: usize) -> Add {
        let ap = arr(&rows[p]);
        let n2p = self.n2[p];
        let dep2 = DEP_TOL * DEP_TOL * n2p;
        let rthr2 = RTOL * RTOL * n2p;
        let mut lam_p = 0.0;
        let mut moved = false;
        loop {
            if self.iters >= self.max_iter {
                return Add::MaxIterations;
            }
            self.iters += 1;
            let q = self.q;
            let d = self.jt_times(ap);
            let mut d1 = [0.0; NV];
            let mut z2 = 0.0;
            for (c, &dc) in d.iter().enumerate() {
                if c < q {
                    d1[c] = dc;
                } else {
                    z2 += dc * dc;
                }
            }
            // r = R⁻¹d₁: a_p = N r + z.
            let r = self.r_solve(d1);
            // Largest dual step keeping the active multipliers non-negative, over the
            // r_i > 0 that are not rounding noise: ‖r_i a_i‖ > RTOL ‖a_p‖ (relative to
            // each row's own norm, so that rows of very different norms are treated alike).
            let mut t1 = f64::INFINITY;
            let mut l = NONE;
            for (i, &ri) in r.iter().enumerate().take(q) {
                if ri > 0.0 && ri * ri * self.n2[self.act[i]] > rthr2 {
                    let t = self.lam[i] / ri;
                    if t < t1 {
                        t1 = t;
                        l = i;
                    }
                }
            }
            if z2 <= dep2 {
                // a_p is in the span of the active rows (a_p ≈ N r). On their affine set
                // its violation is r·b_A − b_p whatever u is: recompute it as
                // s_p − Σ r_j (a_j·u − b_j), which cancels the rounding error of u (large at
                // ill-conditioned vertices), and skip p if it is only noise.
                if self.implied(rows, b, k, p, &r) {
                    self.skip[p] = true;
                    return Add::Skipped { moved };
                }
                // Otherwise a pure dual step, or a Farkas certificate if no multiplier
                // decreases.
                if l == NONE {
                    self.store_certificate(p, &r);
                    return Add::Infeasible;
                }
                self.dual_step(t1, &r, l);
                lam_p += t1;
                self.drop(l);
                continue;
            }
            let sp = dot(ap, &self.u) - b[p];
            let t2 = (sp / z2).max(0.0);
            if t1 < t2 {
                // Partial step: move until active row `l` loses its multiplier, drop it.
                let mut u = self.u;
                for (c, (col, dc)) in self.jm.iter().zip(&d).enumerate() {
                    let f = if c < q { 0.0 } else { t1 * dc };
                    for (ui, x) in u.iter_mut().zip(col) {
                        *ui -= f * x;
                    }
                }
                self.u = u;
                moved = true;
                self.dual_step(t1, &r, l);
                lam_p += t1;
                self.drop(l);
                continue;
            }
            // Full step: p becomes active, and u and λ are recomputed from the factorisation
            // (`refine`) rather than updated along the step as in Goldfarb–Idnani: u is then
            // the exact minimiser on the active rows' affine set, and the scan after the last
            // full step is the final one (an update along the step needed a refinement and a
            // second scan before it could be accepted: with ~3 steps on the limits' 44 rows,
            // one scan more per solve than a refinement per step costs).
            self.push(p, &d, &r, z2, lam_p + t2, dot(ap, k) - b[p]);
            self.refine(k);
            self.clamp_lambda();
            return Add::Added;
        }
    }

    /// For `a_p ≈ N r` (dependent on the active rows): is row `p` satisfied, to rounding,
    /// on the affine set of the active rows?
    fn implied(
        &self,
        rows: &[SVector<f64, NV>],
        b: &[f64],
        k: &[f64; NV],
        p: usize,
        r: &[f64; NV],
    ) -> bool {
        let u = &self.u;
        let uk: f64 = u.iter().chain(k).map(|x| x.abs()).sum();
        let np = self.n2[p].sqrt();
        let mut sh = dot(arr(&rows[p]), u) - b[p];
        let mut scale = b[p].abs() + np * uk;
        for (j, rj) in r.iter().enumerate().take(self.q) {
            let i = self.act[j];
            let rho = dot(arr(&rows[i]), u) - b[i];
            sh -= rj * rho;
            scale += rj.abs() * (b[i].abs() + self.n2[i].sqrt() * uk);
        }
        // Rounding of the sums (FEAS_TOL, as for any row) plus the neglected z·u with
        // ‖z‖ ≤ DEP_TOL‖a_p‖.
        sh <= 2.0 * FEAS_TOL * scale + DEP_TOL * np * uk
    }

    /// `λ ← λ − t r`, with `λ_l = 0` exactly.
    #[inline]
    fn dual_step(&mut self, t: f64, r: &[f64; NV], l: usize) {
        for (li, ri) in self.lam[..self.q].iter_mut().zip(r) {
            *li = (*li - t * ri).max(0.0);
        }
        self.lam[l] = 0.0;
    }

    /// Farkas certificate from `a_p = N r`, `r ≤ 0`: `y_p = 1`, `y_act = −r`.
    fn store_certificate(&mut self, p: usize, r: &[f64; NV]) {
        self.cert[..self.m].fill(0.0);
        self.cert[p] = 1.0;
        for (&i, &ri) in self.act.iter().zip(r).take(self.q) {
            if ri < 0.0 {
                self.cert[i] = -ri;
            }
        }
    }
}

/// `x·y`.
#[inline(always)]
fn dot<const N: usize>(x: &[f64; N], y: &[f64; N]) -> f64 {
    // Two interleaved partial sums: pairs of lanes vectorise, and the dependency chain of the
    // additions is half as long.
    let (mut even, mut odd) = (0.0, 0.0);
    let mut i = 0;
    while i + 1 < N {
        even += x[i] * y[i];
        odd += x[i + 1] * y[i + 1];
        i += 2;
    }
    if i < N {
        even += x[i] * y[i];
    }
    even + odd
}

/// `x == y` element-wise (without the out-of-line slice comparison `!=` compiles to).
#[inline(always)]
fn same<const N: usize>(x: &[f64; N], y: &[f64; N]) -> bool {
    let mut eq = true;
    for (a, b) in x.iter().zip(y) {
        eq &= a == b;
    }
    eq
}

/// Columns of the `N × N` identity.
fn identity<const N: usize>() -> [[f64; N]; N] {
    let mut m = [[0.0; N]; N];
    for (i, col) in m.iter_mut().enumerate() {
        col[i] = 1.0;
    }
    m
}

#[cfg(test)]
mod tests {
    use super::{dot, Core, COLUMNS_FROM};
    use crate::qp::arr;
    use nalgebra::SVector;

    /// A small deterministic generator (xorshift64*), so that the test needs no dependency.
    fn next(state: &mut u64) -> f64 {
        *state ^= *state >> 12;
        *state ^= *state << 25;
        *state ^= *state >> 27;
        let x = state.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    /// The column-wise `A u − b` of the scans equals the row-wise dot product bit for bit,
    /// below and above [`COLUMNS_FROM`], for 7 and 6 variables, with entries spread over
    /// twelve decades (where a different order of the additions would round differently).
    #[test]
    fn columns_give_the_row_products_bit_for_bit() {
        fn case<const NV: usize>(state: &mut u64) {
            for m in [2, COLUMNS_FROM - 1, COLUMNS_FROM, 44, 60] {
                let mut core = Core::<NV, 60>::new();
                let rows: Vec<SVector<f64, NV>> = (0..m)
                    .map(|_| SVector::from_fn(|_, _| next(state) * 10f64.powf(6.0 * next(state))))
                    .collect();
                let b: Vec<f64> = (0..m).map(|_| next(state)).collect();
                core.u = std::array::from_fn(|_| next(state) * 10f64.powf(6.0 * next(state)));
                core.load_columns(&rows);
                assert_eq!(core.cols_loaded, m >= COLUMNS_FROM);
                core.columns_times_u(m, &rows, &b);
                for i in 0..m {
                    let want = dot(arr(&rows[i]), &core.u) - b[i];
                    assert_eq!(
                        core.s[i].to_bits(),
                        want.to_bits(),
                        "NV {NV}, m {m}, row {i}"
                    );
                }
            }
        }
        let mut state = 0x9E37_79B9_7F4A_7C15;
        for _ in 0..50 {
            case::<7>(&mut state);
            case::<6>(&mut state);
        }
    }
}
