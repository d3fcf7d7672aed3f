//! Writing a result in the units of the original data: the solution and its multipliers
//! with their KKT residuals, or the Farkas certificate of an infeasible problem.

use super::goldfarb_idnani::Core;
use super::scaling::{exponent, ldexp};
use super::{arr, KktResiduals, QpSolution, QpStatus};
use nalgebra::SVector;

/// Writes a solved (or iteration-limited) result, converting back from the scaled units.
#[allow(clippy::too_many_arguments)]
pub(super) fn finish<const NV: usize, const MAX: usize>(
    sol: &mut QpSolution<NV, MAX>,
    core: &Core<NV, MAX>,
    rows: &[SVector<f64, NV>],
    k: &[f64; NV],
    rexp: &[i32; MAX],
    g: i32,
    scaled: bool,
    status: QpStatus,
) {
    sol.status = status;
    sol.iterations = core.iters;
    sol.lambda = [0.0; MAX];
    sol.active.clear();
    // Stationarity u − k + Σ λ a, complementarity.
    let mut gv = [0.0; NV];
    for ((gj, uj), kj) in gv.iter_mut().zip(&core.u).zip(k) {
        *gj = uj - kj;
    }
    let mut compl = 0.0f64;
    for pos in 0..core.q {
        let i = core.act[pos];
        let l = core.lam[pos];
        for (gj, aj) in gv.iter_mut().zip(arr(&rows[i])) {
            *gj += l * aj;
        }
        sol.lambda[i] = l;
        sol.active.insert_new(i);
        compl = compl.max((l * core.s[i]).abs());
    }
    let stat = gv.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let mut primal = 0.0f64;
    if scaled {
        for (i, &si) in core.s[..core.m].iter().enumerate() {
            if si > 0.0 {
                primal = primal.max(ldexp(si, g + rexp[i]));
            }
        }
        for (uj, &cj) in sol.u.iter_mut().zip(&core.u) {
            *uj = ldexp(cj, g);
        }
        for &i in sol.active.as_slice() {
            sol.lambda[i] = ldexp(sol.lambda[i], g - rexp[i]);
        }
        sol.residuals = KktResiduals {
            stationarity: ldexp(stat, g),
            primal,
            dual: 0.0,
            complementarity: ldexp(compl, 2 * g),
        };
        let finite = sol.u.iter().all(|x| x.is_finite())
            && sol.lambda.iter().all(|x| x.is_finite())
            && primal.is_finite();
        if !finite {
            *sol = QpSolution::invalid();
        }
    } else {
        primal = core.smax;
        sol.u = SVector::from(core.u);
        sol.residuals = KktResiduals {
            stationarity: stat,
            primal,
            dual: 0.0,
            complementarity: compl,
        };
    }
}

/// Writes an infeasible result: `u = k`, the certificate `core.cert` normalised so that its
/// largest entry lies in `[1, 2)`. `zero_b` is `b` of the certificate's zero row, if any
/// (`0` otherwise). Expects `core.s = A k − b` (scaled units).
#[allow(clippy::too_many_arguments)]
pub(super) fn finish_infeasible<const NV: usize, const MAX: usize>(
    sol: &mut QpSolution<NV, MAX>,
    core: &Core<NV, MAX>,
    rows: &[SVector<f64, NV>],
    k: &SVector<f64, NV>,
    rexp: &[i32; MAX],
    g: i32,
    scaled: bool,
    zero_b: f64,
) {
    let e = |i: usize| if scaled { rexp[i] } else { 0 };
    let g = if scaled { g } else { 0 };
    let m = core.m;
    // y_orig,i = y_i·2^(−e_i − M): largest entry in [1, 2).
    let mut mexp = i32::MIN;
    for i in 0..m {
        if core.cert[i] > 0.0 {
            mexp = mexp.max(exponent(core.cert[i]) - e(i));
        }
    }
    sol.status = QpStatus::Infeasible;
    sol.iterations = core.iters;
    sol.u = *k;
    sol.lambda = [0.0; MAX];
    sol.active.clear();
    let mut gv = [0.0; NV];
    let mut compl = 0.0f64;
    let mut primal = 0.0f64;
    for (i, row) in rows.iter().enumerate().take(m) {
        if row.iter().all(|x| *x == 0.0) {
            continue; // zero rows: only a zero row with b < 0 matters, see `zero_b`
        }
        let si = core.s[i];
        if si > 0.0 {
            primal = primal.max(ldexp(si, g + e(i)));
        }
        let y = core.cert[i];
        if y > 0.0 {
            for (gj, aj) in gv.iter_mut().zip(arr(row)) {
                *gj += y * aj;
            }
            sol.lambda[i] = ldexp(y, -e(i) - mexp);
            sol.active.insert(i);
            compl = compl.max(ldexp((y * si).abs(), g - mexp));
        }
    }
    if zero_b < 0.0 {
        // The zero row: certificate e_i, residual −b in original units (in the scaled copy
        // its b is only a sign).
        for i in 0..m {
            if core.cert[i] > 0.0 {
                sol.lambda[i] = 1.0;
                sol.active.insert(i);
            }
        }
        primal = primal.max(-zero_b);
        compl = compl.max(-zero_b);
    }
    let stat = gv.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    sol.residuals = KktResiduals {
        stationarity: ldexp(stat, -mexp),
        primal: if primal.is_finite() { primal } else { f64::MAX },
        dual: 0.0,
        complementarity: if compl.is_finite() { compl } else { f64::MAX },
    };
}
