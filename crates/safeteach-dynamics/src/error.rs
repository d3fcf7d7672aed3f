use thiserror::Error;

/// Everything that can go wrong while building a [`crate::Model`]. Each variant names the file,
/// link, joint or field at fault, so that a user can fix the description without a debugger.
#[derive(Debug, Error)]
pub enum DynamicsError {
    /// A joint's armature (reflected rotor inertia) is negative or not finite.
    #[error("joint `{joint}`: armature {value} kg m² must be finite and ≥ 0")]
    InvalidArmature {
        /// Joint name.
        joint: String,
        /// The value given (kg m²).
        value: f64,
    },
    /// The URDF file could not be read.
    #[error("cannot read URDF file {path}: {reason}")]
    Io {
        /// File path.
        path: String,
        /// Operating-system reason.
        reason: String,
    },
    /// The URDF text is not valid URDF/XML.
    #[error("malformed URDF {source_name}: {reason}")]
    Malformed {
        /// File path or `<string>`.
        source_name: String,
        /// Parser message.
        reason: String,
    },
    /// A link that was asked for does not exist.
    #[error("{role} link `{link}` not found in URDF {source_name}")]
    LinkNotFound {
        /// File path or `<string>`.
        source_name: String,
        /// "tool" or "base".
        role: &'static str,
        /// The name asked for.
        link: String,
    },
    /// The tool link is not below the base link.
    #[error("tool link `{tool}` is not a descendant of base link `{base}`")]
    NotConnected {
        /// Base link.
        base: String,
        /// Tool link.
        tool: String,
    },
    /// Two joints name the same child link, or a link is its own ancestor.
    #[error("URDF is not a tree at link `{link}`: {reason}")]
    NotATree {
        /// The link at fault.
        link: String,
        /// What is wrong.
        reason: String,
    },
    /// A joint on the chain is of a type the chain does not support.
    #[error("joint `{joint}` on the chain has unsupported type {kind} (only revolute, continuous and fixed)")]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// A moving joint branches off the chain before the last degree of freedom.
    #[error("moving joint `{joint}` branches off the chain at link `{link}`, before the last degree of freedom: a serial chain is needed")]
    Branch {
        /// The link where the branch starts.
        link: String,
        /// The moving joint of the branch.
        joint: String,
    },
    /// The number of degrees of freedom is not the `N` of the model type.
    #[error(
        "the chain has {found} degrees of freedom after locking, the model type needs {expected}"
    )]
    DofMismatch {
        /// `N`.
        expected: usize,
        /// Degrees of freedom found.
        found: usize,
    },
    /// A joint that was asked to be locked is not a moving joint of the chain.
    #[error("cannot lock joint `{joint}`: not a revolute or continuous joint of the chain")]
    UnknownJoint {
        /// Joint name.
        joint: String,
    },
    /// A link that is not a frame of the model (not on the chain from the base to the tool).
    #[error("link `{link}` is not on the chain of robot `{robot}`; its links are: {}", known.join(", "))]
    UnknownLink {
        /// The name asked for.
        link: String,
        /// Robot name (from the URDF).
        robot: String,
        /// The links of the chain, base to tool.
        known: Vec<String>,
    },
    /// A lock value outside the joint's limits.
    #[error("lock value {value} rad for joint `{joint}` is outside its limits [{lower}, {upper}]")]
    LockOutsideLimits {
        /// Joint name.
        joint: String,
        /// Requested value.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// A bad inertial element.
    #[error("link `{link}`: {reason}")]
    BadInertia {
        /// Link name.
        link: String,
        /// What is wrong (non-positive mass, inertia not positive definite, …).
        reason: String,
    },
    /// A non-finite or otherwise invalid number in a field.
    #[error("{element} `{name}`: field `{field}` has invalid value {value}: {reason}")]
    BadValue {
        /// "joint", "link", "model".
        element: &'static str,
        /// Its name.
        name: String,
        /// Field name (e.g. `origin.xyz`, `axis`, `limit.lower`).
        field: &'static str,
        /// Offending value, printed.
        value: String,
        /// Why it is invalid.
        reason: &'static str,
    },
    /// The whole-arm mass matrix is not positive definite at a check configuration.
    #[error("mass matrix not positive definite at q = {q:?} (inertial parameters inconsistent)")]
    MassNotPositiveDefinite {
        /// The configuration.
        q: Vec<f64>,
    },
}
