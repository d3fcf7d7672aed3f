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

pub mod barrier;
pub mod controller;
pub mod eig;
mod error;
pub mod lyapunov;
pub mod pose_error;
pub mod qp;
pub mod settings;
pub mod status;
pub mod step_io;
pub mod tank;
pub mod variation;

pub use controller::{Controller, MAX_OBSTACLES, QP_CAPACITY};
pub use error::{ControllerError, UnknownName};
pub use settings::{DynamicsForm, Obstacle, Settings, Sphere, TankSettings};
pub use status::{FaultReason, StepFlag, StepFlags, StepStatus};
pub use step_io::{Command, ExternalEstimate, Reference, StepInput, StepRecord, StepTiming};
