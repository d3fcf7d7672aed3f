use thiserror::Error;

/// Errors of building a controller: invalid settings or obstacles. The real-time step never
/// returns an error; it reports through [`crate::StepStatus`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ControllerError {
    /// A setting has an invalid value.
    #[error("setting `{field}` = {value}: {reason}")]
    InvalidSetting {
        /// Field path, e.g. `tank.lower_bound`.
        field: String,
        /// The value, printed.
        value: String,
        /// What is required.
        reason: String,
    },
    /// An obstacle is invalid.
    #[error("obstacle {index}: field `{field}` = {value}: {reason}")]
    InvalidObstacle {
        /// Index in the obstacle list.
        index: usize,
        /// Field name.
        field: &'static str,
        /// The value, printed.
        value: String,
        /// What is required.
        reason: &'static str,
    },
    /// More obstacles than the QP's fixed capacity.
    #[error("{count} obstacles given, at most {max} are supported")]
    TooManyObstacles {
        /// Given.
        count: usize,
        /// Capacity.
        max: usize,
    },
    /// A protected sphere is invalid: its link is not on the arm, a value is out of range, or
    /// there are more rows than the QP holds.
    #[error("robot.protect[{index}].{field} = {value}: {reason}")]
    InvalidProtected {
        /// Index in the list of protected spheres.
        index: usize,
        /// Field name.
        field: &'static str,
        /// The value, printed.
        value: String,
        /// What is required.
        reason: String,
    },
    /// The controller handles six or seven joints.
    #[error(
        "the controller needs an arm of 6 or 7 joints; this model has {dof} degrees of freedom"
    )]
    UnsupportedDof {
        /// Degrees of freedom.
        dof: usize,
    },
}

/// A name that none of an enum's values has (parsing a form, status or flag by name).
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[error("unknown {kind} `{value}`; expected one of: {}", accepted.join(", "))]
pub struct UnknownName {
    /// What was parsed, e.g. `dynamics form`.
    pub kind: &'static str,
    /// The rejected text.
    pub value: String,
    /// The accepted names, in the enum's `ALL` order.
    pub accepted: Vec<&'static str>,
}

/// The value of `all` whose `name` is `s`, or an [`UnknownName`] listing the accepted names.
pub(crate) fn parse_name<T: Copy>(
    kind: &'static str,
    s: &str,
    all: &[T],
    name: impl Fn(T) -> &'static str,
) -> Result<T, UnknownName> {
    all.iter()
        .copied()
        .find(|&x| name(x) == s)
        .ok_or_else(|| UnknownName {
            kind,
            value: s.to_string(),
            accepted: all.iter().map(|&x| name(x)).collect(),
        })
}
