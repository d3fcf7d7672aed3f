//! Scaling by powers of two (see "Scaling and tolerances" in the [module documentation](super)):
//! the range in which data are used in place, the exactly scaled copy of data outside it,
//! and the exponent arithmetic (`2^e`, `x·2^e`, `⌊log₂ x⌋`) that converts back.

use super::QpWorkspace;
use nalgebra::SVector;

/// Data with `‖aᵢ‖² ∈ [SAFE_N2_LO, SAFE_N2_HI]` (or zero) and `|bᵢ|, |kⱼ| ≤ SAFE_ABS` are used
/// without scaling: all intermediate quantities then stay far from overflow and underflow
/// (`|u| ≲ 2²⁰⁰`, `|aᵢ·u| ≲ 2³⁰⁰`, multipliers `≲ 2⁶⁰⁰`).
const SAFE_N2_LO: f64 = 6.223015277861142e-61; // 2^-200
const SAFE_N2_HI: f64 = 1.6069380442589903e60; // 2^200
pub(super) const SAFE_ABS: f64 = 1.2676506002282294e30; // 2^100

/// Is a row with squared norm `n2` and right-hand side `b` usable in place?
#[inline(always)]
pub(super) fn row_safe(n2: f64, b: f64) -> bool {
    (SAFE_N2_LO..=SAFE_N2_HI).contains(&n2) && b.abs() <= SAFE_ABS
}

impl<const NV: usize, const MAX: usize> QpWorkspace<NV, MAX> {
    /// Checks finiteness and scales the data by powers of two into the workspace.
    pub(super) fn load_scaled(
        &mut self,
        k: &SVector<f64, NV>,
        a: &[SVector<f64, NV>],
        b: &[f64],
    ) -> bool {
        let finite = k.iter().all(|x| x.is_finite())
            && b.iter().all(|x| x.is_finite())
            && a.iter().all(|r| r.iter().all(|x| x.is_finite()));
        if !finite {
            return false;
        }
        let kmax = k.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        // Largest exponent of |k| and of |bᵢ| after the row scaling.
        let mut emax = if kmax > 0.0 { exponent(kmax) } else { i32::MIN };
        for (i, (r, &bi)) in a.iter().zip(b).enumerate() {
            let mx = r.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let e = if mx > 0.0 { exponent(mx) } else { 0 };
            self.rexp[i] = e;
            for (sj, rj) in self.srows[i].iter_mut().zip(r.iter()) {
                *sj = ldexp(*rj, -e);
            }
            if bi != 0.0 && mx > 0.0 {
                emax = emax.max(exponent(bi.abs()) - e);
            }
        }
        let g = if emax == i32::MIN { 0 } else { emax + 1 };
        self.gexp = g;
        for (i, &bi) in b.iter().enumerate() {
            // Zero rows keep the sign of b (all that matters for them), scaled into [-1, 1].
            self.sb[i] = if self.srows[i].iter().all(|x| *x == 0.0) {
                bi.signum() * (bi != 0.0) as i32 as f64
            } else {
                ldexp(bi, -self.rexp[i] - g)
            };
        }
        for (sj, kj) in self.sk.iter_mut().zip(k.iter()) {
            *sj = ldexp(*kj, -g);
        }
        true
    }
}

/// `2^e` for `e ∈ [−1022, 1023]`.
#[inline(always)]
fn pow2(e: i32) -> f64 {
    f64::from_bits(((e + 1023) as u64) << 52)
}

/// `x·2^e`, exact unless the result over- or underflows.
#[inline]
pub(super) fn ldexp(mut x: f64, e: i32) -> f64 {
    if (-1022..=1023).contains(&e) {
        return x * pow2(e);
    }
    let mut e = e.clamp(-4400, 4400);
    while e > 1023 {
        x *= pow2(1023);
        e -= 1023;
    }
    while e < -1022 {
        x *= pow2(-1022);
        e += 1022;
    }
    x * pow2(e)
}

/// `⌊log₂ x⌋` for finite `x > 0`.
#[inline]
pub(super) fn exponent(x: f64) -> i32 {
    let be = ((x.to_bits() >> 52) & 0x7ff) as i32;
    if be == 0 {
        let y = x * pow2(64);
        ((y.to_bits() >> 52) & 0x7ff) as i32 - 1023 - 64
    } else {
        be - 1023
    }
}
