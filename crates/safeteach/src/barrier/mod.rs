//! Safety control barrier functions, one file per obstacle shape. Each turns the current state
//! into one row `a u ≤ b` of the QP (42) and reports the barrier value `h`; `form.rs` holds the
//! prediction of the tool acceleration that each dynamics form makes for the rows; `joint.rs`
//! the joint position and velocity limits as barriers in joint space.

mod form;
pub mod joint;
pub mod robust;
pub mod shape;
pub mod sphere;

pub use form::BarrierState;

use nalgebra::Vector3;
use safeteach_dynamics::Vec6;

/// One constraint row of the QP and the barrier quantities behind it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarrierRow {
    /// Barrier value `h` (31) (m/s); `h ≥ 0` is the safe set.
    pub h: f64,
    /// Distance `‖Δρ‖` between the tool and the obstacle centre (m).
    pub distance: f64,
    /// Margin `‖Δρ‖ − D_s` (m).
    pub margin: f64,
    /// Row `A_CBF` (43) (in the chosen dynamics form).
    pub a: Vec6,
    /// Right-hand side `b_CBF` (44) (in the chosen dynamics form).
    pub b: f64,
    /// The tool is at or inside the safety distance (the barrier's square root is clamped).
    pub at_boundary: bool,
    /// The row's coefficient on the tool's linear acceleration: `b − a u` changes by
    /// `c_v̇ᵀ δv̇` when the true `v̇` differs from the prediction by `δv̇` (m; `Δρ` for a sphere,
    /// the row being (41) multiplied by `‖Δρ‖`). The robust margin is built on it (`robust.rs`).
    pub vdot_coefficient: Vector3<f64>,
    /// The robust margin subtracted from `b` for the error of the external-torque estimate
    /// (`robust.rs`); 0 without a declared error.
    pub robust_margin: f64,
}

/// A barrier state with fixed, generic numbers for the rows' unit tests: the tool at `rho`
/// moving with `v`, a `W` with coupling between force and moment columns, non-zero biases.
#[cfg(test)]
pub(crate) fn test_state(rho: Vector3<f64>, v: Vector3<f64>) -> BarrierState {
    let mut w = nalgebra::SMatrix::<f64, 3, 6>::zeros();
    for i in 0..3 {
        w[(i, i)] = 0.5 + 0.1 * i as f64;
        w[(i, 3 + i)] = 0.8;
        w[(i, (i + 1) % 3)] = 0.05;
    }
    BarrierState {
        rho,
        v,
        w,
        c: Vector3::new(0.01, -0.02, 0.03),
        phi_v: Vector3::new(0.005, 0.0, 0.01),
        kd: Vec6::new(1.0, -2.0, 3.0, 0.3, -0.2, 0.5),
        lin_per_torque: nalgebra::SMatrix::<f64, 3, { crate::MAX_JOINTS }>::from_fn(|i, j| {
            0.1 * (i as f64 + 1.0) - 0.05 * j as f64
        }),
    }
}
