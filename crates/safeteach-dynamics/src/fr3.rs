//! The built-in Franka Research 3 (`models/fr3/fr3.urdf`): 7 DoF, the Franka Hand as a rigid
//! payload. Tool frame: the hand's TCP, as for the Panda ([`crate::panda`]).

use crate::{DynamicsError, InertiaPolicy, LoadOptions, Model};

/// The built-in URDF text (the file is compiled into the library).
pub const FR3_URDF: &str = include_str!("../../../models/fr3/fr3.urdf");
/// Tool frame of the built-in model: the Franka Hand's TCP, 0.1034 m beyond the hand frame.
pub const TOOL_FRAME: &str = "hand_tcp";

/// Load options of the built-in model. The FR3's inertials (franka_description's) are
/// physical per-link inertias, so they are checked as such.
pub fn load_options() -> LoadOptions {
    LoadOptions {
        inertia_policy: InertiaPolicy::Physical,
        ..LoadOptions::tool(TOOL_FRAME)
    }
}

/// The 7-DoF FR3 with the hand.
pub fn fr3() -> Result<Model<7>, DynamicsError> {
    Model::from_urdf_str(FR3_URDF, "models/fr3/fr3.urdf", &load_options(), &[])
}
