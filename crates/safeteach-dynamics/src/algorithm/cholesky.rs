//! Cholesky factorization `M = L Lᵀ` of the joint-space inertia, and solves with it.

use crate::{Data, JointVec};
use nalgebra::SMatrix;

/// Factors `data.mass` into `data.mass_chol` (lower triangle; the strict upper triangle is zero)
/// and forms its inverse `data.mass_chol_inv`. Returns `false` (and sets `mass_chol_ok = false`)
/// if `M` is not numerically positive definite or not finite.
pub fn cholesky_factor<const N: usize>(data: &mut Data<N>) -> bool {
    data.mass_chol_ok = cholesky_in_place(&data.mass, &mut data.mass_chol);
    if data.mass_chol_ok {
        lower_inverse(&data.mass_chol, &mut data.mass_chol_inv);
    }
    data.mass_chol_ok
}

/// `L⁻¹` of a lower-triangular `L` with a non-zero diagonal, column by column by forward
/// substitution on the unit vectors, skipping the zeros above the diagonal.
pub fn lower_inverse<const N: usize>(l: &SMatrix<f64, N, N>, inv: &mut SMatrix<f64, N, N>) {
    inv.fill(0.0);
    for j in 0..N {
        inv[(j, j)] = 1.0 / l[(j, j)];
        for i in (j + 1)..N {
            let mut s = 0.0;
            for k in j..i {
                s -= l[(i, k)] * inv[(k, j)];
            }
            inv[(i, j)] = s / l[(i, i)];
        }
    }
}

/// `M⁻¹ B = L⁻ᵀ (L⁻¹ B)` with the inverse factor of [`cholesky_factor`] (which must have
/// returned `true`).
#[inline]
pub fn mass_inverse_times<const N: usize, const C: usize>(
    data: &Data<N>,
    b: &SMatrix<f64, N, C>,
) -> SMatrix<f64, N, C> {
    let li = &data.mass_chol_inv;
    li.tr_mul(&(li * b))
}

/// `L` with `A = L Lᵀ` for a symmetric `A` (only the lower triangle is read).
pub fn cholesky_in_place<const N: usize>(
    a: &SMatrix<f64, N, N>,
    l: &mut SMatrix<f64, N, N>,
) -> bool {
    l.fill(0.0);
    for j in 0..N {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if d.is_nan() || d <= 0.0 || !d.is_finite() {
            return false;
        }
        let dj = d.sqrt();
        l[(j, j)] = dj;
        for i in (j + 1)..N {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / dj;
        }
    }
    true
}

/// `L⁻¹ B` by forward substitution. Row by row over all columns of `B` at once: the columns are
/// independent, so their divisions overlap instead of forming one dependency chain (the same
/// operations in the same order per entry as column by column, hence the same result).
pub fn forward_substitute<const N: usize, const C: usize>(
    l: &SMatrix<f64, N, N>,
    b: &mut SMatrix<f64, N, C>,
) {
    for i in 0..N {
        for c in 0..C {
            let mut s = b[(i, c)];
            for k in 0..i {
                s -= l[(i, k)] * b[(k, c)];
            }
            b[(i, c)] = s / l[(i, i)];
        }
    }
}

/// `L⁻ᵀ B` by back substitution (as [`forward_substitute`], from the last row).
pub fn back_substitute<const N: usize, const C: usize>(
    l: &SMatrix<f64, N, N>,
    b: &mut SMatrix<f64, N, C>,
) {
    for i in (0..N).rev() {
        for c in 0..C {
            let mut s = b[(i, c)];
            for k in (i + 1)..N {
                s -= l[(k, i)] * b[(k, c)];
            }
            b[(i, c)] = s / l[(i, i)];
        }
    }
}

/// `M⁻¹ b` with the factor of [`cholesky_factor`] (which must have returned `true`).
pub fn cholesky_solve<const N: usize>(data: &Data<N>, b: &JointVec<N>) -> JointVec<N> {
    mass_inverse_times(data, b)
}
