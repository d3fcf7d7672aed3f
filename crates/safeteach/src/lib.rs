//! Safety-filtered Cartesian compliance control.
//!
//! The method of Salt Ducaju et al., "Robot Cartesian compliance variation for safe kinesthetic
//! teaching using safety control barrier functions": a Cartesian impedance (20)–(22) on the
//! operational-space dynamics (11)–(19), a braking-distance safety control barrier function
//! (25)–(44) enforced by a QP (45)–(47) every control period, and the stiffness/damping
//! variation (48)–(51) that the QP's correction implies, kept passive by an energy tank
//! (8)–(10), (57)–(67) and a strict Lyapunov function (52)–(54).
//!
//! [`Controller::step`] is the 1 ms step: it allocates nothing, never panics and never returns
//! a non-finite torque; it reports through [`StepStatus`] and [`StepFlags`].
//!
//! # API
//!
//! - [`Controller`] with its [`Settings`] (and [`DynamicsForm`], [`TankSettings`]) and
//!   [`Obstacle`]s: [`Controller::new`] validates, [`Controller::step`] runs one period.
//! - A step takes a [`StepInput`] ([`ExternalEstimate`], [`Reference`]) and gives a
//!   [`Command`]: the torques, the [`StepRecord`] of everything it computed (with
//!   [`StepStatus`], [`FaultReason`], [`StepFlags`] of [`StepFlag`]s, [`QpRecord`]) and the
//!   [`StepTiming`] beside it.
//! - [`qp`]: the allocation-free projection QP of the filter, a component of its own.
//! - [`barrier`]: the barrier functions (value `h`, its derivative, the QP row), e.g. to
//!   recompute `h` from a measured state.
//!
//! `examples/control_loop.rs` embeds the controller in a 1 kHz loop.

pub mod barrier;
mod controller;
mod eig;
mod error;
mod lyapunov;
mod pose_error;
pub mod qp;
mod settings;
mod status;
mod step_io;
mod tank;
mod variation;

pub use controller::{
    Controller, MAX_BARRIER_ROWS, MAX_JOINT_POSITION, MAX_OBSTACLES, MAX_PROTECTED,
    MAX_SPEED_FACTOR, QP_CAPACITY,
};

/// Most joints a controller handles: the Panda and FR3 with all seven joints
/// ([`Controller`]`<6>` and `<7>` are the supported sizes; per-joint arrays of the records have
/// this many entries, 0 beyond the arm's joints).
pub const MAX_JOINTS: usize = 7;
pub use error::{ControllerError, UnknownName};
pub use lyapunov::estimate_k_c;
pub use settings::{
    Capsule, Cuboid, DynamicsForm, LimitSettings, NullspaceSettings, Obstacle, PerJoint, Plane,
    ProtectedSphere, Settings, Sphere, TankSettings, DEFAULT_ROBUST_GAMMA,
};
pub use status::{FaultReason, QpRecord, StepFlag, StepFlags, StepStatus};
pub use step_io::{Command, ExternalEstimate, Reference, StepInput, StepRecord, StepTiming};

/// The stages of the compliance variation, reachable for the stage benchmark
/// (`benches/step.rs`, `stage/variation`) only, and the view of a step's QP instances
/// ([`Controller::last_qp`], `examples/dump_qp.rs`). Not API: they may change with the
/// controller.
#[doc(hidden)]
pub mod internal {
    pub use crate::controller::LastQp;
    pub use crate::lyapunov::choose_alpha;
    pub use crate::tank::{dissipated_power, stiffness_power, Tank};
    pub use crate::variation::stiffness_variation;
}
