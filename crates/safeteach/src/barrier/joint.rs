//! Joint position and velocity limits as barriers in joint space (`docs/math.md`, "Joint
//! limits in the QP").
//!
//! **Position.** The braking-distance barrier (31) written for one joint, with the braking
//! torque built up at the rate limit first. Braking with the deceleration `a` after a linear
//! ramp of duration `t_r` (the time the torque-rate limit needs to build the braking torque)
//! covers at most `v t_r + v²/(2a)` from the speed `v` toward the limit. The largest speed that
//! still stops within the distance `s` to the limit is therefore
//! `v*(s) = √(a² t_r² + 2 a s) − a t_r`, and the barrier is `h = v*(s) − v`: `h ≥ 0` says that a
//! rate-limited stop begun now ends before the limit. Unlike (31) its slope `a/√(a²t_r² + 2as)`
//! is finite at `s = 0` (`1/t_r`); beyond the limit (`s < 0`) it continues as its tangent
//! `h = s/t_r − v`, so the row stays defined and drives the joint back (`h < 0` demands
//! `ḣ ≥ γ|h|`).
//!
//! With `ḣ = h'(s) ṡ − v̇` the condition `ḣ ≥ −γ h` is a bound on the joint acceleration:
//! upper limit (`s = q_max − q`, `v = q̇`): `q̈ ≤ γ h − h'(s) q̇`;
//! lower limit (`s = q − q_min`, `v = −q̇`): `q̈ ≥ −γ h − h'(s) q̇`.
//! On the boundary `h = 0` the bound asks for the deceleration `a v/(v + a t_r)` (0 at rest, below
//! `a`, at most `v/t_r`), which decreases along the boundary; while the row is active with `h ≥ 0`
//! the deceleration it asks for rises at most at `(4/27 + γ t_r) a/t_r`, so for `γ t_r ≤ 23/27`
//! no faster than a ramp from 0 to `a` in `t_r`, whose torque grows at the rate limit (`t_r` is
//! built from it, see [`JointLimitModel`]): the braking torque never has to grow faster than the
//! rate limit allows (derivation in `docs/math.md`).
//!
//! **Velocity.** `h = v_max ∓ q̇`, relative degree one: `q̈ ≤ γ_v (v_max − q̇)` and
//! `q̈ ≥ −γ_v (v_max + q̇)`.
//!
//! Both bounds of a side act on the same row (`q̈_j` is affine in `u`), so each side of each
//! joint is one QP row with the tighter of the two bounds.

use super::robust::charged_margin;
use crate::settings::LimitSettings;
use safeteach_dynamics::{JointVec, Model};

/// Per-joint data of the limit rows, derived once from the model and the settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimitModel<const N: usize> {
    /// Lower position limit (rad), the model's plus `position_margin`.
    pub lower: JointVec<N>,
    /// Upper position limit (rad), the model's minus `position_margin`.
    pub upper: JointVec<N>,
    /// Velocity limit (rad/s), the model's times `1 − velocity_margin`.
    pub velocity: JointVec<N>,
    /// Braking deceleration `a_j` (rad/s²).
    pub deceleration: JointVec<N>,
    /// Ramp time `t_r,j` (s): how long the torque-rate limit needs to build the torque that
    /// brakes joint `j` at `a_j`.
    pub ramp_time: JointVec<N>,
    /// `γ` of the position barrier (1/s).
    pub position_gamma: f64,
    /// `γ_v` of the velocity barrier (1/s).
    pub velocity_gamma: f64,
}

/// Deterministic configurations inside the position limits at which the largest inertia
/// coupling `max_q |M_ij(q)|` is sampled: a Halton sequence (bases 2, 3, 5, 7, 11, 13, …) of
/// this many points.
pub const INERTIA_SAMPLES: usize = 256;

/// The deceleration used when the model gives no effort limits (rad/s²).
pub const UNLIMITED_DECELERATION: f64 = 100.0;

fn halton(mut i: usize, base: usize) -> f64 {
    let (mut f, mut r) = (1.0, 0.0);
    while i > 0 {
        f /= base as f64;
        r += f * (i % base) as f64;
        i /= base;
    }
    r
}

/// `max_q |M_ij(q)|` over [`INERTIA_SAMPLES`] configurations inside the limits (kg m²).
pub fn max_inertia_coupling<const N: usize>(model: &Model<N>) -> [[f64; N]; N] {
    const PRIMES: [usize; 12] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37];
    let lim = model.limits();
    let mut data = safeteach_dynamics::Data::new(model);
    let mut out = [[0.0f64; N]; N];
    for s in 1..=INERTIA_SAMPLES {
        let q = JointVec::<N>::from_fn(|j, _| {
            let (lo, hi) = (lim.lower[j], lim.upper[j]);
            let x = halton(s, PRIMES[j % PRIMES.len()]);
            if lo.is_finite() && hi.is_finite() {
                lo + x * (hi - lo)
            } else {
                (x - 0.5) * 2.0 * std::f64::consts::PI
            }
        });
        safeteach_dynamics::forward_kinematics(model, &mut data, &q);
        safeteach_dynamics::mass_matrix(model, &mut data);
        for (i, row) in out.iter_mut().enumerate() {
            for (j, m) in row.iter_mut().enumerate() {
                *m = f64::max(*m, data.mass[(i, j)].abs());
            }
        }
    }
    out
}

impl<const N: usize> JointLimitModel<N> {
    /// The limit data of `model` under `settings` and the torque-rate limit `rate` (Nm/s).
    ///
    /// Deceleration, unless given: the largest `a_j` for which braking joint `j` alone
    /// (`q̈ = −a_j e_j`, torque `M e_j a_j`) needs at most `braking_torque_share` of every
    /// joint's effort limit at every sampled configuration,
    /// `a_j = share · min_i (τ_max,i / max_q |M_ij(q)|)`. Ramp time: that torque built at the
    /// rate limit, `t_r,j = a_j · max_i max_q |M_ij(q)| / τ̇_max`.
    pub fn new(model: &Model<N>, settings: &LimitSettings, rate: f64) -> Self {
        let lim = model.limits();
        let coupling = max_inertia_coupling(model);
        let margin = settings.position_margin;
        let mut deceleration = JointVec::<N>::zeros();
        let mut ramp_time = JointVec::<N>::zeros();
        for j in 0..N {
            let derived = (0..N)
                .map(|i| settings.braking_torque_share * lim.effort[i] / coupling[i][j])
                .fold(f64::INFINITY, f64::min);
            let a = match &settings.joint_deceleration {
                Some(pj) => pj.get(j),
                // A model without effort limits: a deceleration no arm reaches.
                None if !derived.is_finite() => UNLIMITED_DECELERATION,
                None => derived,
            };
            let peak = (0..N).map(|i| coupling[i][j]).fold(0.0, f64::max) * a;
            deceleration[j] = a;
            ramp_time[j] = peak / rate;
        }
        Self {
            lower: lim.lower.add_scalar(margin),
            upper: lim.upper.add_scalar(-margin),
            velocity: lim.velocity * (1.0 - settings.velocity_margin),
            deceleration,
            ramp_time,
            position_gamma: settings.position_gamma,
            velocity_gamma: settings.velocity_gamma,
        }
    }

    /// Bounds `lo ≤ q̈_j ≤ hi` (rad/s²) of joint `j` at `(q, q̇)` and the smaller of its two
    /// position-barrier values `h` (rad/s). `margin` (rad/s², ≥ 0) tightens the position
    /// barrier's bounds only (the robust margin of the estimate error, `barrier/robust.rs`):
    /// a torque error of 0.5 Nm moves a light wrist joint by ~10² rad/s², more than the whole
    /// range `2 γ_v v_max` of the velocity rows at rest, so tightening those would leave no
    /// acceleration at all; the position barrier, whose bound grows with the distance to the
    /// limit, can carry it. Each side is charged [`charged_margin`] of `margin` at its own `h`
    /// with the slope `lambda` (1/s): in full at the limit, nothing from `h = margin/λ` on.
    pub fn acceleration_bounds(
        &self,
        j: usize,
        q: f64,
        qd: f64,
        margin: f64,
        lambda: f64,
    ) -> (f64, f64, f64) {
        let (a, tr) = (self.deceleration[j], self.ramp_time[j]);
        let (gp, gv, vmax) = (self.position_gamma, self.velocity_gamma, self.velocity[j]);
        // Upper: s = q_max − q, v = q̇.
        let (hu, du) = braking_barrier(self.upper[j] - q, qd, a, tr);
        let hi =
            (gp * hu - du * qd - charged_margin(margin, hu, 1.0, lambda)).min(gv * (vmax - qd));
        // Lower: s = q − q_min, v = −q̇.
        let (hl, dl) = braking_barrier(q - self.lower[j], -qd, a, tr);
        let lo =
            (-gp * hl - dl * qd + charged_margin(margin, hl, 1.0, lambda)).max(-gv * (vmax + qd));
        (lo, hi, hu.min(hl))
    }
}

/// `h = v*(s) − v` and its slope `h'(s)` for the distance `s` to a limit and the speed `v`
/// toward it (this file's documentation).
pub fn braking_barrier(s: f64, v: f64, a: f64, tr: f64) -> (f64, f64) {
    if s >= 0.0 {
        let at = a * tr;
        let root = (at * at + 2.0 * a * s).sqrt();
        if root > 0.0 {
            (root - at - v, a / root)
        } else {
            // tr = 0 and s = 0: the slope of (31) is infinite there; bounded by the step.
            (-v, f64::MAX.sqrt())
        }
    } else if tr > 0.0 {
        (s / tr - v, 1.0 / tr)
    } else {
        (-(2.0 * a * -s).sqrt() - v, f64::MAX.sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `h'(s)` is the derivative of `h(s)`: central differences on both sides of the limit and
    /// across it (the tangent extension makes `h` C¹ at `s = 0`, not C²). Step δ = 1e-6 rad: away
    /// from 0 the error is the truncation `|h'''|δ²/6` plus the rounding `ε/δ ≈ 2e-10`; across 0,
    /// where `h''` jumps from 0 to `−1/(a t_r³)`, the difference is off by up to `|h''|δ/2`.
    #[test]
    fn slope_is_the_derivative_and_continuous_at_the_limit() {
        let (a, tr) = (12.0, 0.04);
        let d = 1e-6;
        let curvature = 1.0 / (a * tr * tr * tr);
        for s in [-0.3, -1e-3, 0.0, 1e-4, 0.01, 0.5, 2.0] {
            let fd = (braking_barrier(s + d, 0.0, a, tr).0 - braking_barrier(s - d, 0.0, a, tr).0)
                / (2.0 * d);
            let (_, slope) = braking_barrier(s, 0.0, a, tr);
            let tol = 1e-6 * slope.max(1.0)
                + if s.abs() < d {
                    curvature * d / 2.0
                } else {
                    0.0
                };
            assert!((fd - slope).abs() < tol, "s={s}: {fd} vs {slope}");
        }
        assert_eq!(braking_barrier(0.0, 0.0, a, tr).1, 1.0 / tr);
    }

    /// `h ≥ 0` exactly when a stop with a linear torque ramp of `t_r` and then the deceleration
    /// `a` ends within `s`: simulated in closed form (distance of the ramp at constant speed,
    /// which bounds the ramp's true distance from above, then v²/2a).
    #[test]
    fn zero_barrier_is_the_rate_limited_stopping_distance() {
        let (a, tr) = (8.0, 0.03);
        for v in [0.1, 0.5, 1.0, 2.0] {
            let stop = v * tr + v * v / (2.0 * a);
            let (h, _) = braking_barrier(stop, v, a, tr);
            // h(stop) = 0 up to the rounding of the square root of O(1) numbers.
            assert!(h.abs() < 1e-12, "v={v}: h={h}");
            assert!(braking_barrier(stop * 0.99, v, a, tr).0 < 0.0);
            assert!(braking_barrier(stop * 1.01, v, a, tr).0 > 0.0);
        }
    }
}
