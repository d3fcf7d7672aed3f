//! Rigid-body dynamics of fixed-base serial arms with revolute joints, loaded from URDF, for the
//! 1 ms control step of safeteach.
//!
//! The design follows Pinocchio's split between a constant [`Model`] (built once from a URDF, never
//! mutated) and a per-step [`Data`] (every result and scratch buffer). Every algorithm has the form
//! `fn name(model: &Model<N>, data: &mut Data<N>, …)`, fills documented fields of `Data`, and
//! allocates nothing. `N` is the number of degrees of freedom as a const generic, so the paper's
//! 6-DoF Panda (joint 7 locked), the 7-DoF Panda and small test arms share one code path on
//! fixed-size, stack-allocated nalgebra types.
//!
//! Conventions (see `docs/conventions.md`): SI units; the base frame is the world frame; spatial
//! vectors are ordered `[linear; angular]`; the tool-frame Jacobian is expressed in the base frame
//! at the tool-frame origin (Pinocchio's `LOCAL_WORLD_ALIGNED`).
//!
//! Internally all spatial quantities are expressed in the base frame about the base origin
//! (Featherstone 2008, ch. 2, "spatial vectors in a fixed frame"): every recursion then needs no
//! coordinate transform between bodies, which is what makes the step short.

pub mod algorithm;
mod data;
mod error;
pub mod fr3;
mod model;
pub mod panda;
pub mod spatial;
mod urdf;

pub use algorithm::aba::{forward_dynamics, forward_dynamics_from_kinematics};
pub use algorithm::cholesky::{
    cholesky_factor, cholesky_solve, gram, lower_gram, lower_inverse, lower_mul, lower_tr_mul,
    mass_inverse_times,
};
pub use algorithm::coriolis::coriolis_matrix;
pub use algorithm::crba::mass_matrix;
pub use algorithm::jacobian::{jacobian_time_variation, tool_jacobian, tool_jacobian_dot_qd};
pub use algorithm::kinematics::{forward_kinematics, forward_kinematics_velocity};
pub use algorithm::operational_space::{damped_inverse, operational_space, OperationalSpaceStatus};
pub use algorithm::point::{
    point_jacobian, point_jacobian_dot_qd, point_kinematics, point_position, point_velocity,
    PointKinematics,
};
pub use algorithm::rnea::{coriolis_qd, gravity, inverse_dynamics, nonlinear_effects};
pub use algorithm::{compute_all_terms, compute_control_terms};
pub use data::Data;
pub use error::DynamicsError;
pub use model::{Body, FrameRef, InertiaPolicy, JointLimits, Model};
pub use urdf::{Chain, ChainJoint, ChainLink, LoadOptions};

use nalgebra::{SMatrix, SVector};

/// A spatial vector `[linear; angular]` (twist, acceleration, wrench).
pub type Vec6 = SVector<f64, 6>;
/// A 6×6 matrix (operational-space inertia, spatial inertia, …).
pub type Mat6 = SMatrix<f64, 6, 6>;
/// A vector with one entry per degree of freedom (q, q̇, τ, …).
pub type JointVec<const N: usize> = SVector<f64, N>;
/// An `N × N` joint-space matrix (M, C, …).
pub type JointMat<const N: usize> = SMatrix<f64, N, N>;
/// A `6 × N` Jacobian, rows `[vx, vy, vz, wx, wy, wz]`.
pub type Jacobian<const N: usize> = SMatrix<f64, 6, N>;
