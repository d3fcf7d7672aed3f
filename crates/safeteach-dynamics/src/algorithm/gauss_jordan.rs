//! The inverse of a small square matrix by Gauss–Jordan elimination with partial pivoting, on
//! the augmented matrix `[A | I]` held in fixed-size arrays: the operational space of a
//! six-joint arm needs `J⁻¹` every step, and the fixed-size loops below took about two thirds
//! of the time of nalgebra's LU factorisation and inverse for a 6×6 (300 against 450 ns on a
//! loaded 2-core VM; `operational_space/panda6` 578 → 493–540 ns, BENCHMARKS.md), with the same
//! pivoting (the row of the largest magnitude in the column) and therefore the same stability
//! in practice (Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed., §14.4:
//! Gauss–Jordan with partial pivoting is forward stable for an inverse, like LU).

use nalgebra::SMatrix;

/// `A⁻¹`, or `None` when a pivot is zero or not finite (a singular matrix, or NaN/∞ in `A`).
/// Allocates nothing.
pub fn gauss_jordan_inverse<const N: usize>(a: &SMatrix<f64, N, N>) -> Option<SMatrix<f64, N, N>> {
    // Row-major rows of A and of the identity beside it; row swaps move whole rows.
    let mut l: [[f64; N]; N] = std::array::from_fn(|r| std::array::from_fn(|c| a[(r, c)]));
    let mut x: [[f64; N]; N] = std::array::from_fn(|r| std::array::from_fn(|c| f64::from(r == c)));
    for k in 0..N {
        let mut p = k;
        for r in k + 1..N {
            if l[r][k].abs() > l[p][k].abs() {
                p = r;
            }
        }
        let pivot = l[p][k];
        if pivot == 0.0 || !pivot.is_finite() {
            return None;
        }
        l.swap(k, p);
        x.swap(k, p);
        let inv = 1.0 / pivot;
        for c in 0..N {
            l[k][c] *= inv;
            x[k][c] *= inv;
        }
        let (lk, xk) = (l[k], x[k]);
        for r in 0..N {
            if r != k {
                let f = l[r][k];
                for c in 0..N {
                    l[r][c] -= f * lk[c];
                    x[r][c] -= f * xk[c];
                }
            }
        }
    }
    let inv = SMatrix::<f64, N, N>::from_fn(|r, c| x[r][c]);
    inv.iter().all(|v| v.is_finite()).then_some(inv)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix6;

    /// Against nalgebra's LU inverse on matrices of condition 1 to ~10⁸: `A A⁻¹ = I` to
    /// `κ ε` (the forward error bound of either method, with a factor 64 for the 6×6 sums) and
    /// the two inverses agree to the same relative bound.
    #[test]
    fn the_inverse_matches_lu_and_gives_the_identity() {
        let mut seed = 12345u64;
        let mut rnd = || super::super::test_uniform(&mut seed);
        for case in 0..200 {
            let mut a = Matrix6::from_fn(|_, _| rnd());
            // Grade the columns to raise the condition number with the case.
            let spread = 10f64.powf((case % 9) as f64);
            for c in 0..6 {
                let s = spread.powf(c as f64 / 5.0);
                for r in 0..6 {
                    a[(r, c)] /= s;
                }
            }
            let ours = gauss_jordan_inverse(&a).expect("regular");
            let lu = a.lu().try_inverse().expect("regular");
            let kappa = a.norm() * lu.norm();
            let tol = 64.0 * kappa * f64::EPSILON;
            let e = (a * ours - Matrix6::identity()).amax();
            assert!(e <= tol, "case {case}: ‖A A⁻¹ − I‖ = {e:e}, κ = {kappa:e}");
            let d = (ours - lu).norm() / lu.norm();
            assert!(
                d <= tol,
                "case {case}: relative difference {d:e}, κ = {kappa:e}"
            );
        }
    }

    /// A pivot that needs a row swap (a zero in the leading position) is taken; a singular or
    /// non-finite matrix gives `None`.
    #[test]
    fn pivoting_and_singular_matrices() {
        let p = Matrix6::from_fn(|r, c| f64::from(c == (r + 1) % 6));
        let inv = gauss_jordan_inverse(&p).expect("a permutation is regular");
        assert_eq!(inv, p.transpose());
        let mut s = Matrix6::identity();
        s[(3, 3)] = 0.0;
        assert!(gauss_jordan_inverse(&s).is_none());
        let mut n = Matrix6::identity();
        n[(2, 4)] = f64::NAN;
        assert!(gauss_jordan_inverse(&n).is_none());
        let mut dep = Matrix6::from_fn(|r, c| (r * 6 + c) as f64 + 1.0);
        dep.set_row(5, &(dep.row(0) * 2.0));
        assert!(
            gauss_jordan_inverse(&dep).is_none_or(|i| !(dep * i).is_identity(1e-6)),
            "a rank-deficient matrix inverted"
        );
    }
}
