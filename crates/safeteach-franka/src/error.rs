//! What can go wrong when teaching on a robot, and the exit status each case gives.

use franka::FrankaError;

/// The exit statuses of `safeteach teach` and `safeteach replay` (docs/franka.md, "Exit status").
pub mod exit {
    /// The motion ended as asked: the duration was reached, or Ctrl-C.
    pub const OK: u8 = 0;
    /// A failure that is not the input's or the robot's fault (the log could not be written).
    pub const RUNTIME: u8 = 1;
    /// A usage or input error: the scenario, the recorded file, the robot not at `q0`.
    pub const INPUT: u8 = 2;
    /// The robot aborted the motion: a reflex or another robot error (named in the message).
    pub const ROBOT_ERROR: u8 = 3;
    /// The connection to the robot was lost (or could not be made).
    pub const CONNECTION: u8 = 4;
}

/// Errors of a session on the robot. Every message names the file, field or robot command and
/// the value at fault.
#[derive(Debug, thiserror::Error)]
pub enum TeachError {
    /// The scenario could not be read or is not valid for the robot.
    #[error(transparent)]
    Scenario(#[from] safeteach_sim::scenario::ScenarioError),
    /// A recorded path could not be read.
    #[error("recorded path {file}: {reason}")]
    Recording {
        /// File.
        file: String,
        /// What is wrong (with the line and column).
        reason: String,
    },
    /// The controller refused the model, settings or obstacles.
    #[error("scenario {file}: `controller`: {source}")]
    Controller {
        /// Scenario file.
        file: String,
        /// The controller's error.
        source: safeteach::ControllerError,
    },
    /// The robot's `q` is farther from the scenario's `q0` than the tolerance.
    #[error(
        "scenario {file}: `robot.q0`: the robot stands {distance:.4} rad from q0 (largest on \
         {joint}: q = {q:.4} rad, q0 = {q0:.4} rad; tolerance {tolerance} rad): move the arm \
         there, or pass --move-to-start for a smooth joint motion to q0"
    )]
    NotAtStart {
        /// Scenario file.
        file: String,
        /// Largest joint distance (rad).
        distance: f64,
        /// Joint with the largest distance.
        joint: String,
        /// Its measured position (rad).
        q: f64,
        /// Its `q0` (rad).
        q0: f64,
        /// Tolerance (rad).
        tolerance: f64,
    },
    /// The robot could not be reached, or the connection broke.
    #[error("robot {address}: the connection failed during {during}: {message}")]
    Connection {
        /// Robot address.
        address: String,
        /// What was being done (`connect`, `torque loop`, …).
        during: &'static str,
        /// franka-rs's message.
        message: String,
    },
    /// The robot aborted the motion (a reflex or another robot error).
    #[error("robot {address}: {during} aborted by the robot: {errors} ({message})")]
    Robot {
        /// Robot address.
        address: String,
        /// What was being done.
        during: &'static str,
        /// The robot's error names (e.g. `joint_velocity_violation`), or `no error flag set`.
        errors: String,
        /// franka-rs's message.
        message: String,
    },
    /// A robot command (collision behaviour, model, …) failed.
    #[error("robot {address}: `{command}` failed: {message}")]
    Command {
        /// Robot address.
        address: String,
        /// The command.
        command: &'static str,
        /// franka-rs's message.
        message: String,
    },
    /// An output file could not be written.
    #[error("cannot write {file}: {source}")]
    Io {
        /// File.
        file: String,
        /// Cause.
        source: std::io::Error,
    },
}

impl TeachError {
    /// The exit status of this error ([`exit`]).
    pub fn exit_status(&self) -> u8 {
        match self {
            Self::Scenario(_) | Self::Recording { .. } | Self::Controller { .. } => exit::INPUT,
            Self::NotAtStart { .. } => exit::INPUT,
            Self::Connection { .. } => exit::CONNECTION,
            Self::Robot { .. } | Self::Command { .. } => exit::ROBOT_ERROR,
            Self::Io { .. } => exit::RUNTIME,
        }
    }

    /// Classifies an error of franka-rs raised while doing `during` on the robot at `address`:
    /// a lost or refused connection, a motion the robot aborted (with its error names), or a
    /// failed command.
    pub fn from_franka(address: &str, during: &'static str, e: FrankaError) -> Self {
        let address = address.to_string();
        match e {
            FrankaError::Network(message) => Self::Connection {
                address,
                during,
                message: one_line(&message),
            },
            FrankaError::Control(c) => {
                let names = c.last_motion_errors.names();
                Self::Robot {
                    address,
                    during,
                    errors: if names.is_empty() {
                        "no error flag set".into()
                    } else {
                        names.join(", ")
                    },
                    message: one_line(&c.message),
                }
            }
            other => Self::Command {
                address,
                command: during,
                message: one_line(&other.to_string()),
            },
        }
    }
}

/// franka-rs's message on one line (its reflex messages carry a second line, e.g.
/// `control_command_success_rate: 1`): the lines, trimmed, joined by `; `, so that the error
/// is the single `error: …` line on stderr that docs/franka.md promises.
fn one_line(message: &str) -> String {
    message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}

/// `io::Error` → [`TeachError::Io`] for `path`.
pub(crate) fn io_error(path: &std::path::Path) -> impl Fn(std::io::Error) -> TeachError + '_ {
    move |source| TeachError::Io {
        file: path.display().to_string(),
        source,
    }
}

#[cfg(test)]
mod tests {
    use super::one_line;

    /// A reflex message of franka-rs (two lines) becomes one; a one-line message is unchanged.
    #[test]
    fn robot_messages_are_one_line() {
        let m = "libfranka: Move command aborted: motion aborted by reflex! \
                 [\"joint_velocity_violation\"]\ncontrol_command_success_rate: 1\n";
        let one = one_line(m);
        assert!(!one.contains('\n'), "{one}");
        assert!(one.ends_with("[\"joint_velocity_violation\"]; control_command_success_rate: 1"));
        assert_eq!(one_line("connection refused"), "connection refused");
    }
}
