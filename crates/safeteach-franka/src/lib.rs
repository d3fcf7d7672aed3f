//! safeteach on a Franka robot (FR3 over FCI v10, Panda over v5) through the `franka-rs` crate.
//!
//! - [`plan::TeachScenario`]: a scenario file for a 7-DoF arm (`fr3`, `panda7` or a URDF),
//!   anchored at the pose the robot stands in at the start.
//! - [`session::run`]: connect, compare franka-rs's model with the project's
//!   ([`model_check`]), check the start against `q0` (or move there), set the collision
//!   behaviour, and run the 1 kHz torque loop. Its callback calls
//!   [`safeteach::Controller::step`], allocates nothing and does no I/O: every cycle's
//!   [`record::CycleRecord`] goes through a preallocated single-producer single-consumer ring
//!   to a writer thread ([`writer`]). τ̂_ext comes from the robot state, the command is the
//!   torque without gravity, franka-rs's `limit_rate` stays on as a last net and every step
//!   where it changed the command is logged. Ctrl-C (a flag) ends the motion with
//!   `motion_finished`; a robot error, a reflex or a lost connection is named in a
//!   [`error::TeachError`] with its exit status ([`error::exit`]), after the log is flushed.
//! - [`replay`]: the taught path (`--record`) and the reference that replays it.
//!
//! `docs/franka.md` has the network setup, the real-time kernel, the safety checklist, the
//! exit statuses and the loopback tests against franka-sim.

pub mod error;
pub mod franka_sim;
pub mod law;
pub mod model_check;
pub mod plan;
pub mod record;
pub mod replay;
pub mod session;
pub mod summary;
pub mod writer;

pub use error::{exit, TeachError};
pub use plan::TeachScenario;
pub use session::{run, Motion, Session, TeachOptions};
