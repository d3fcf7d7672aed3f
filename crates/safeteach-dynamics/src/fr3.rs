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

/// Tool frame of the arm without the hand: the flange.
pub const FLANGE_FRAME: &str = "link8";

/// Where the hand begins in [`FR3_URDF`]: everything from here to `</robot>` is the hand the
/// built-in file appends after `joint8` (models/fr3/README.md).
const HAND_MARKER: &str = "  <!-- Added for safeteach";

/// The built-in URDF without the hand: [`FR3_URDF`] with the links `hand`, `hand_tcp` and their
/// fixed joints removed, which is franka-rs's `tests/data/fr3.urdf` (the arm up to the flange)
/// but for the header comment.
pub fn urdf_without_hand() -> String {
    let start = FR3_URDF
        .find(HAND_MARKER)
        .expect("models/fr3/fr3.urdf marks where the hand begins");
    let end = FR3_URDF
        .rfind("</robot>")
        .expect("models/fr3/fr3.urdf ends with </robot>");
    format!("{}{}", &FR3_URDF[..start], &FR3_URDF[end..])
}

/// The 7-DoF FR3 without a hand (tool frame the flange, [`FLANGE_FRAME`]): for an arm with no
/// end effector, or one whose end effector is given to the robot as a load.
pub fn fr3_without_hand() -> Result<Model<7>, DynamicsError> {
    Model::from_urdf_str(
        &urdf_without_hand(),
        "models/fr3/fr3.urdf (without the hand)",
        &LoadOptions {
            inertia_policy: InertiaPolicy::Physical,
            ..LoadOptions::tool(FLANGE_FRAME)
        },
        &[],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_the_hand_the_file_ends_at_the_flange() {
        let text = urdf_without_hand();
        assert!(!text.contains("<link name=\"hand\"") && !text.contains("hand_tcp"));
        assert!(text.contains("<joint name=\"joint8\"") && text.trim_end().ends_with("</robot>"));
        // The arm is the same; the hand's 0.73 kg is what the two models' masses differ by.
        let with = fr3().unwrap();
        let without = fr3_without_hand().unwrap();
        assert_eq!(with.joint_names(), without.joint_names());
        let mass = |m: &Model<7>| m.bodies().iter().map(|b| b.mass).sum::<f64>();
        assert!((mass(&with) - mass(&without) - 0.73).abs() < 1e-12);
    }
}
