//! The energy tank that keeps the compliance variation passive, eqs. (8)–(10) and (57)–(67),
//! booked by the ports of the impedance (derivation: `docs/math.md`, "Passivity by ports").
//!
//! State `z` with energy `T = ½ z²` (9); `Ṫ = φ P_D − σ (P_K + P_u)` (10) with
//! - the dissipated power `P_D = ½ eᵀ D' e` (58) of the varied damper on the relative velocity
//!   `e = ξ̇ − ξ̇_d` that the impedance (22) damps (the paper writes `ξ̇ − αΔξ`, for a fixed
//!   reference; its `−αΔξ` would credit `½ α² Δξᵀ D' Δξ` to an arm held at rest, where no damper
//!   dissipates anything, so it is left out);
//! - the stiffness-variation power `P_K = ½ Δξᵀ K̇' Δξ` (59);
//! - the power `P_u = eᵀ Δu` of a correction booked directly, when no variation (51) that the
//!   tank can pay explains it (0 otherwise).
//!
//! `φ = 0` at or above `T̄` (storage off), else 1; `σ = 1` when `P_K + P_u > 0` (the step draws
//! energy, Sec. III-E), `σ = φ` otherwise. At `T̄` the step's own dissipation pays its draw
//! first, `Ṫ = min(0, P_D − P_K − P_u)`: the paper's switch drops `P_D` there and charges the
//! draw in full, which empties a full tank for work that the same step's damper more than
//! dissipated. Integrated over one control period with
//! `K̇' = (K'ₖ − K'ₖ₋₁)/dt`, so that the energy drawn in a step is exactly
//! `½ Δξᵀ (K'ₖ − K'ₖ₋₁) Δξ` (66).

use crate::settings::TankSettings;
use safeteach_dynamics::{Mat6, Vec6};

/// Dissipated power `P_D = ½ eᵀ D' e` (58) with the relative velocity `e = ξ̇ − ξ̇_d` (W).
pub fn dissipated_power(e: &Vec6, d: &Mat6) -> f64 {
    0.5 * e.dot(&(d * e))
}

/// Stiffness-variation power `P_K` (59) with `K̇' = (k_new − k_old)/dt` (W).
pub fn stiffness_power(dxi: &Vec6, k_new: &Mat6, k_old: &Mat6, dt: f64) -> f64 {
    0.5 * dxi.dot(&((k_new - k_old) * dxi)) / dt
}

/// Power `P_u = eᵀ Δu` that a correction `Δu` booked directly exchanges with the arm through the
/// impedance's port (W): what the tank pays when `Δu` is not explained by a variation (51).
pub fn correction_power(e: &Vec6, du: &Vec6) -> f64 {
    e.dot(du)
}

/// One prediction of the tank over a control period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TankUpdate {
    /// Storage switch `φ ∈ {0, 1}`.
    pub phi: f64,
    /// Extraction switch `σ ∈ {φ, 1}`.
    pub sigma: f64,
    /// `P_D` (W).
    pub p_d: f64,
    /// `P_K` (W).
    pub p_k: f64,
    /// `P_u` (W).
    pub p_u: f64,
    /// Energy after the period, before any clamp: `T + dt (φ P_D − σ (P_K + P_u))` (J).
    pub energy: f64,
}

/// The tank's state and bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tank {
    energy: f64,
    upper: f64,
    lower: f64,
}

impl Tank {
    /// A tank at its initial energy (settings assumed validated).
    pub fn new(s: &TankSettings) -> Self {
        Self {
            energy: s.initial_energy,
            upper: s.upper_bound,
            lower: s.lower_bound,
        }
    }

    /// Energy `T` (J).
    pub fn energy(&self) -> f64 {
        self.energy
    }

    /// State `z = √(2T)`.
    pub fn z(&self) -> f64 {
        (2.0 * self.energy).sqrt()
    }

    /// Lower bound `δ` (J).
    pub fn lower_bound(&self) -> f64 {
        self.lower
    }

    /// What one period with powers `p_d ≥ 0`, `p_k`, `p_u` would do: (10) integrated over `dt`.
    pub fn predict(&self, p_d: f64, p_k: f64, p_u: f64, dt: f64) -> TankUpdate {
        let phi = if self.energy < self.upper { 1.0 } else { 0.0 };
        let draw = p_k + p_u;
        let sigma = if draw > 0.0 { 1.0 } else { phi };
        // At T̄ (φ = 0) the step's own dissipation still pays its draw; only the surplus is
        // dropped: `min(0, P_D − draw)` (the balance of `docs/math.md`, "Passivity by ports",
        // holds for both since `P_D ≤ eᵀD'e`, and `T` never rises above T̄).
        let rate = if phi > 0.0 {
            p_d - sigma * draw
        } else {
            (p_d - draw).min(0.0)
        };
        TankUpdate {
            phi,
            sigma,
            p_d,
            p_k,
            p_u,
            energy: self.energy + dt * rate,
        }
    }

    /// Whether an update keeps `T ≥ δ`.
    pub fn admits(&self, u: &TankUpdate) -> bool {
        u.energy >= self.lower
    }

    /// Applies an update. The energy is never set below `δ` (an update that would go below is
    /// the caller's to reject or to flag `tank_limit`: the clamp is then not a booking), nor above `T̄`: storage is off
    /// there (`φ = 0`), and a stiffness refund that would overshoot `T̄` in one period is dropped,
    /// i.e. dissipated, which can only help passivity.
    pub fn commit(&mut self, u: &TankUpdate) {
        let e = if u.energy.is_finite() {
            u.energy
        } else {
            self.energy
        };
        self.energy = e.min(self.upper.max(self.energy)).max(self.lower);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn switches_follow_the_paper() {
        let t = Tank::new(&TankSettings {
            initial_energy: 1.0,
            upper_bound: 2.0,
            lower_bound: 0.1,
        });
        let u = t.predict(3.0, 5.0, 0.0, 0.1);
        assert_eq!((u.phi, u.sigma), (1.0, 1.0));
        assert!((u.energy - (1.0 + 0.1 * (3.0 - 5.0))).abs() < 1e-15);
        let u = t.predict(3.0, -5.0, 0.0, 0.1);
        assert_eq!((u.phi, u.sigma), (1.0, 1.0));
        let full = Tank::new(&TankSettings {
            initial_energy: 2.0,
            upper_bound: 2.0,
            lower_bound: 0.1,
        });
        let u = full.predict(3.0, -5.0, 0.0, 0.1);
        assert_eq!(
            (u.phi, u.sigma),
            (0.0, 0.0),
            "full tank stores nothing, returned energy is lost"
        );
        let u = full.predict(3.0, 5.0, 0.0, 0.1);
        assert_eq!((u.phi, u.sigma), (0.0, 1.0), "a draw is always booked");
        // ... net of the same step's dissipation: 0.1 s × (3 − 5) W.
        assert!((u.energy - (2.0 - 0.1 * 2.0)).abs() < 1e-15, "{}", u.energy);
        // A draw that the step's dissipation covers leaves a full tank full, not above T̄.
        let u = full.predict(3.0, 2.0, 0.0, 0.1);
        assert_eq!(u.energy, 2.0);
        assert!(!Tank::new(&TankSettings {
            initial_energy: 0.2,
            upper_bound: 2.0,
            lower_bound: 0.1
        })
        .admits(&t.predict(0.0, 20.0, 0.0, 0.1)));
        // A correction booked directly draws like a stiffening, and a refund of one offsets it.
        let u = t.predict(0.0, -2.0, 5.0, 0.1);
        assert_eq!((u.phi, u.sigma), (1.0, 1.0));
        assert!((u.energy - (1.0 - 0.1 * 3.0)).abs() < 1e-15);
        let u = full.predict(0.0, 2.0, -5.0, 0.1);
        assert_eq!(
            (u.sigma, u.energy),
            (0.0, 2.0),
            "a full tank drops a net refund"
        );
    }

    #[test]
    fn dissipated_power_is_nonnegative_and_zero_without_relative_motion() {
        let d = Mat6::from_diagonal(&Vec6::new(31.6, 31.6, 31.6, 6.3, 6.3, 6.3));
        for k in 0..100 {
            let e = Vec6::from_fn(|i, _| ((i * 31 + k * 17) % 13) as f64 - 6.0);
            assert!(dissipated_power(&e, &d) >= 0.0);
        }
        // Arm moving with its reference (or both at rest): no damper dissipates, nothing is
        // credited, whatever the pose error (the paper's −αΔξ would credit ½α²ΔξᵀD'Δξ here).
        assert_eq!(dissipated_power(&Vec6::zeros(), &d), 0.0);
    }
}
