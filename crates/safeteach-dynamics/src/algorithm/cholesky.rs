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
    lower_tr_mul(li, &lower_mul(li, b))
}

/// `L B` for a lower-triangular `L` (the zeros above its diagonal are not read): N(N+1)/2
/// multiply-adds per column of `B` instead of N².
#[inline]
pub fn lower_mul<const N: usize, const C: usize>(
    l: &SMatrix<f64, N, N>,
    b: &SMatrix<f64, N, C>,
) -> SMatrix<f64, N, C> {
    let mut out = SMatrix::<f64, N, C>::zeros();
    for c in 0..C {
        for k in 0..N {
            let bkc = b[(k, c)];
            for i in k..N {
                out[(i, c)] += l[(i, k)] * bkc;
            }
        }
    }
    out
}

/// `Lᵀ B` for a lower-triangular `L` (the zeros above its diagonal are not read).
#[inline]
pub fn lower_tr_mul<const N: usize, const C: usize>(
    l: &SMatrix<f64, N, N>,
    b: &SMatrix<f64, N, C>,
) -> SMatrix<f64, N, C> {
    let mut out = SMatrix::<f64, N, C>::zeros();
    for c in 0..C {
        for i in 0..N {
            let mut acc = 0.0;
            for k in i..N {
                acc += l[(k, i)] * b[(k, c)];
            }
            out[(i, c)] = acc;
        }
    }
    out
}

/// `Lᵀ L` for a lower-triangular `L` (the zeros above its diagonal are not read), one triangle
/// formed and mirrored: `M⁻¹ = L⁻ᵀ L⁻¹` from the inverse factor, symmetric to the bit.
#[inline]
pub fn lower_gram<const N: usize>(l: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    let mut out = SMatrix::<f64, N, N>::zeros();
    for c in 0..N {
        for r in 0..=c {
            let mut acc = 0.0;
            for k in c..N {
                acc += l[(k, r)] * l[(k, c)];
            }
            out[(r, c)] = acc;
            out[(c, r)] = acc;
        }
    }
    out
}

/// The Gram matrix `Xᵀ X`, one triangle formed and mirrored: symmetric to the bit.
#[inline]
pub fn gram<const N: usize, const C: usize>(x: &SMatrix<f64, N, C>) -> SMatrix<f64, C, C> {
    let mut out = SMatrix::<f64, C, C>::zeros();
    for c in 0..C {
        for r in 0..=c {
            let mut acc = 0.0;
            for k in 0..N {
                acc += x[(k, r)] * x[(k, c)];
            }
            out[(r, c)] = acc;
            out[(c, r)] = acc;
        }
    }
    out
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

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SMatrix;

    use super::super::test_uniform as rng;

    /// A lower-triangular matrix with garbage above the diagonal, which the products must not
    /// read: the reference products use the same matrix with that triangle zeroed.
    fn lower_with_garbage<const N: usize>(
        seed: &mut u64,
    ) -> (SMatrix<f64, N, N>, SMatrix<f64, N, N>) {
        let l = SMatrix::<f64, N, N>::from_fn(|r, c| if r >= c { rng(seed) } else { 0.0 });
        let garbage = SMatrix::from_fn(|r, c| if r >= c { l[(r, c)] } else { f64::NAN });
        (garbage, l)
    }

    fn check<const N: usize, const C: usize>(seed: &mut u64) {
        let (lg, l) = lower_with_garbage::<N>(seed);
        let b = SMatrix::<f64, N, C>::from_fn(|_, _| rng(seed));
        // Each entry is a sum of at most N products of numbers in [−1, 1]: the two summation
        // orders differ by at most N ε per entry (|Σ| ≤ N), so 2 N² ε bounds the difference.
        let tol = 2.0 * (N * N) as f64 * f64::EPSILON;
        assert!((lower_mul(&lg, &b) - l * b).amax() <= tol);
        assert!((lower_tr_mul(&lg, &b) - l.transpose() * b).amax() <= tol);
        let g = gram(&b);
        assert!((g - b.transpose() * b).amax() <= tol);
        assert_eq!(g, g.transpose(), "symmetric to the bit");
        let lgr = lower_gram(&lg);
        assert!((lgr - l.transpose() * l).amax() <= tol);
        assert_eq!(lgr, lgr.transpose(), "symmetric to the bit");
    }

    /// The triangular and Gram products equal nalgebra's full products to rounding, for the
    /// shapes the controller uses (N = 6 and 7, one to six columns), and never read the upper
    /// triangle of `L` (NaN there would show).
    #[test]
    fn the_triangular_products_equal_the_full_ones() {
        let mut seed = 99u64;
        for _ in 0..50 {
            check::<6, 1>(&mut seed);
            check::<6, 3>(&mut seed);
            check::<6, 6>(&mut seed);
            check::<7, 1>(&mut seed);
            check::<7, 3>(&mut seed);
            check::<7, 6>(&mut seed);
            check::<7, 7>(&mut seed);
        }
    }
}
