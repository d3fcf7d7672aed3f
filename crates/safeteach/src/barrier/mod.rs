//! Safety control barrier functions, one file per obstacle shape. Each turns the current state
//! into one row `a u ≤ b` of the QP (42) and reports the barrier value `h`; `form.rs` holds the
//! prediction of the tool acceleration that each dynamics form makes for the rows; `joint.rs`
//! the joint position and velocity limits as barriers in joint space.

mod form;
pub mod joint;
pub mod robust;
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
