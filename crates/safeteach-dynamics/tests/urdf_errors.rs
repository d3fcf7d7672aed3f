//! Bad URDF input gets a clear error naming the file, link, joint or field at fault, both in the
//! error's fields and in its `Display` text (what a user sees); good-but-unusual input (fingers
//! beyond the tool, base-parameter inertias, locked joints) is accepted and means what it says.
//!
//! Every URDF here is a small string built inline from one valid 2-DoF arm, [`ARM`], with one
//! thing changed.

use nalgebra::Vector3;
use safeteach_dynamics::*;
use std::f64::consts::FRAC_PI_2;

/// A valid arm: base → j1 (revolute about z) → l1 → j2 (revolute about y) → l2 → jt (fixed) →
/// tool.
const ARM: &str = r#"<?xml version="1.0"?>
<robot name="arm">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="10" velocity="1"/>
  </joint>
  <link name="l1">
    <inertial>
      <origin xyz="0.01 0 0.05" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="j2" type="revolute">
    <parent link="l1"/>
    <child link="l2"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="1"/>
  </joint>
  <link name="l2">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <joint name="jt" type="fixed">
    <parent link="l2"/>
    <child link="tool"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
"#;

const SOURCE: &str = "<inline arm>";

/// `ARM` with `from` replaced by `to` (which must occur exactly once).
fn arm_with(from: &str, to: &str) -> String {
    assert_eq!(
        ARM.matches(from).count(),
        1,
        "`{from}` must occur once in ARM"
    );
    ARM.replacen(from, to, 1)
}

/// `ARM` with extra elements before `</robot>`.
fn arm_plus(extra: &str) -> String {
    ARM.replacen("</robot>", &format!("{extra}\n</robot>"), 1)
}

fn load<const N: usize>(urdf: &str, options: &LoadOptions) -> Result<Model<N>, DynamicsError> {
    Model::<N>::from_urdf_str(urdf, SOURCE, options, &[])
}

fn load2(urdf: &str) -> Result<Model<2>, DynamicsError> {
    load::<2>(urdf, &LoadOptions::tool("tool"))
}

/// The error's `Display` text, checked to contain every `needle`.
fn says(err: &DynamicsError, needles: &[&str]) -> String {
    let text = err.to_string();
    for n in needles {
        assert!(
            text.contains(n),
            "error text {text:?} does not contain {n:?}"
        );
    }
    text
}

#[test]
fn the_base_arm_is_valid() {
    let m = load2(ARM).expect("ARM loads");
    assert_eq!(m.joint_names(), ["j1", "j2"]);
    assert_eq!(m.base_link(), "base");
    assert_eq!(m.tool_frame(), "tool");
}

#[test]
fn unreadable_file_is_io_with_the_path() {
    let path = "/nonexistent-safeteach-dir/arm.urdf";
    let err = Model::<2>::from_urdf_file(path, &LoadOptions::tool("tool"), &[]).unwrap_err();
    match &err {
        DynamicsError::Io { path: p, reason } => {
            assert_eq!(p, path);
            assert!(!reason.is_empty());
        }
        other => panic!("expected Io, got {other:?}"),
    }
    says(&err, &[path]);
}

#[test]
fn malformed_xml_is_malformed_with_the_source() {
    for text in [
        "<robot name=\"arm\"><link name=\"base\">",
        "this is not xml",
        // Valid XML, invalid URDF: a joint without its required child element.
        "<robot name=\"a\"><link name=\"b\"/><joint name=\"j\" type=\"fixed\"><parent link=\"b\"/></joint></robot>",
    ] {
        let err = load2(text).unwrap_err();
        match &err {
            DynamicsError::Malformed {
                source_name,
                reason,
            } => {
                assert_eq!(source_name, SOURCE);
                assert!(!reason.is_empty());
            }
            other => panic!("expected Malformed for {text:?}, got {other:?}"),
        }
        says(&err, &[SOURCE]);
    }
}

#[test]
fn missing_tool_and_base_links_are_named() {
    let err = load::<2>(ARM, &LoadOptions::tool("gripper")).unwrap_err();
    match &err {
        DynamicsError::LinkNotFound {
            source_name,
            role,
            link,
        } => {
            assert_eq!(
                (source_name.as_str(), *role, link.as_str()),
                (SOURCE, "tool", "gripper")
            );
        }
        other => panic!("expected LinkNotFound, got {other:?}"),
    }
    says(&err, &["tool", "`gripper`", SOURCE]);

    let options = LoadOptions {
        base_link: Some("world".into()),
        ..LoadOptions::tool("tool")
    };
    let err = load::<2>(ARM, &options).unwrap_err();
    match &err {
        DynamicsError::LinkNotFound { role, link, .. } => {
            assert_eq!((*role, link.as_str()), ("base", "world"));
        }
        other => panic!("expected LinkNotFound, got {other:?}"),
    }
    says(&err, &["base", "`world`"]);
}

#[test]
fn tool_not_below_base_is_not_connected() {
    // The tool above the base.
    let options = LoadOptions {
        base_link: Some("l2".into()),
        ..LoadOptions::tool("l1")
    };
    let err = load::<2>(ARM, &options).unwrap_err();
    match &err {
        DynamicsError::NotConnected { base, tool } => {
            assert_eq!((base.as_str(), tool.as_str()), ("l2", "l1"));
        }
        other => panic!("expected NotConnected, got {other:?}"),
    }
    says(&err, &["`l1`", "`l2`"]);

    // The tool on another branch.
    let urdf = arm_plus(
        r#"  <link name="side"/>
  <joint name="side_joint" type="fixed">
    <parent link="base"/>
    <child link="side"/>
  </joint>"#,
    );
    let options = LoadOptions {
        base_link: Some("l1".into()),
        ..LoadOptions::tool("side")
    };
    let err = load::<1>(&urdf, &options).unwrap_err();
    assert!(
        matches!(&err, DynamicsError::NotConnected { base, tool } if base == "l1" && tool == "side"),
        "{err:?}"
    );
}

#[test]
fn a_link_with_two_parents_is_not_a_tree() {
    let urdf = arm_plus(
        r#"  <joint name="j_extra" type="fixed">
    <parent link="base"/>
    <child link="l2"/>
  </joint>"#,
    );
    let err = load2(&urdf).unwrap_err();
    match &err {
        DynamicsError::NotATree { link, reason } => {
            assert_eq!(link, "l2");
            assert!(reason.contains("j_extra"), "{reason}");
        }
        other => panic!("expected NotATree, got {other:?}"),
    }
    says(&err, &["`l2`", "two parent", "j_extra"]);
}

#[test]
fn a_prismatic_joint_on_the_chain_is_unsupported() {
    let urdf = arm_with(
        r#"<joint name="j2" type="revolute">"#,
        r#"<joint name="j2" type="prismatic">"#,
    );
    let err = load2(&urdf).unwrap_err();
    match &err {
        DynamicsError::UnsupportedJoint { joint, kind } => {
            assert_eq!((joint.as_str(), kind.as_str()), ("j2", "prismatic"));
        }
        other => panic!("expected UnsupportedJoint, got {other:?}"),
    }
    says(&err, &["`j2`", "prismatic"]);
}

#[test]
fn a_moving_branch_before_the_last_dof_is_refused() {
    // Directly on l1, which j2 (the last degree of freedom) follows.
    let direct = arm_plus(
        r#"  <link name="side"><inertial><mass value="0.2"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
  <joint name="side_joint" type="revolute">
    <parent link="l1"/>
    <child link="side"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>"#,
    );
    // Behind a fixed mount on l1.
    let nested = arm_plus(
        r#"  <link name="mount"/>
  <joint name="mount_joint" type="fixed">
    <parent link="l1"/>
    <child link="mount"/>
  </joint>
  <link name="side"/>
  <joint name="side_joint" type="continuous">
    <parent link="mount"/>
    <child link="side"/>
    <axis xyz="1 0 0"/>
  </joint>"#,
    );
    for urdf in [direct, nested] {
        let err = load2(&urdf).unwrap_err();
        match &err {
            DynamicsError::Branch { link, joint } => {
                assert_eq!((link.as_str(), joint.as_str()), ("l1", "side_joint"));
            }
            other => panic!("expected Branch, got {other:?}"),
        }
        says(&err, &["`side_joint`", "`l1`"]);
    }
    // A *fixed* branch there is a rigid payload of l1, and fine.
    let fixed = arm_plus(
        r#"  <link name="side"><inertial><mass value="0.2"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
  <joint name="side_joint" type="fixed">
    <parent link="l1"/>
    <child link="side"/>
    <origin xyz="0.1 0 0"/>
  </joint>"#,
    );
    let m = load2(&fixed).expect("a fixed branch is a payload");
    assert!((m.bodies()[0].mass - 1.2).abs() < 1e-15);
}

/// A hand on `parent` with two prismatic fingers (the second mimicking the first) with joint
/// type `kind`, lower limit `lower` and the finger origins shifted by `shift` along their axes.
fn hand(parent: &str, kind: &str, lower: f64, shift: f64) -> String {
    let finger = |name: &str, y: f64, axis: f64| {
        format!(
            r#"  <link name="{name}">
    <inertial>
      <origin xyz="0 {:?} 0.02" rpy="0.1 0 0"/>
      <mass value="0.015"/>
      <inertia ixx="2.4e-6" ixy="1e-7" ixz="0" iyy="2.4e-6" iyz="0" izz="1.0e-6"/>
    </inertial>
  </link>
  <joint name="{name}_joint" type="{kind}">
    <parent link="hand"/>
    <child link="{name}"/>
    <origin xyz="0 {:?} 0.058" rpy="0 0 0"/>
    <axis xyz="0 {axis:?} 0"/>
    <limit lower="{lower:?}" upper="0.04" effort="20" velocity="0.2"/>
    {}
  </joint>"#,
            0.01 * axis,
            y + axis * shift,
            if name == "finger2" {
                r#"<mimic joint="finger1_joint"/>"#
            } else {
                ""
            }
        )
    };
    format!(
        r#"  <link name="hand">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="0.7"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="hand_joint" type="fixed">
    <parent link="{parent}"/>
    <child link="hand"/>
    <origin xyz="0 0 0.05" rpy="0 0 -0.7853981633974483"/>
  </joint>
{}
{}"#,
        finger("finger1", 0.0, 1.0),
        finger("finger2", 0.0, -1.0)
    )
}

#[test]
fn prismatic_fingers_beyond_the_tool_frame_are_a_rigid_payload() {
    // Both the hand on the tool link itself (fingers below the tool frame) and on the last
    // moving link (fingers beside the tool frame, as on the Panda). Fingers frozen at 0 (their
    // lower limit) or at 0.01 (lower limit 0.01: 0 clamped into the limits): the same as the
    // fingers made fixed at that position. Tolerance: the two loads compose the same transforms
    // and merge the same bodies, the prismatic one with an extra exact translation by 0·axis
    // or a 0.01 m shift, so they agree to round-off of numbers ≤ 1, ≲ 1e-15; 1e-12 is ample.
    let mut worst = 0.0f64;
    for parent in ["tool", "l2"] {
        for (lower, shift) in [(0.0, 0.0), (0.01, 0.01)] {
            let moving = arm_plus(&hand(parent, "prismatic", lower, 0.0));
            let fixed = arm_plus(&hand(parent, "fixed", lower, shift));
            let a = load2(&moving).expect("fingers beyond the last DoF are a payload");
            let b = load2(&fixed).expect("fixed fingers load");
            assert!((a.bodies()[1].mass - (0.5 + 0.7 + 0.03)).abs() < 1e-14);
            let (mut da, mut db) = (Data::new(&a), Data::new(&b));
            for q in [[0.0, 0.0], [0.7, -1.2], [-1.9, 1.5], [1.3, 0.4]] {
                let q = JointVec::<2>::from(q);
                for (m, d) in [(&a, &mut da), (&b, &mut db)] {
                    forward_kinematics(m, d, &q);
                    mass_matrix(m, d);
                    gravity(m, d);
                }
                let e = (da.mass - db.mass)
                    .abs()
                    .max()
                    .max((da.gravity - db.gravity).abs().max());
                assert!(e <= 1e-12, "hand on {parent}, lower {lower}: {e:.3e}");
                worst = worst.max(e);
            }
        }
    }
    // And the fingers do change the mass matrix, so the comparison is not vacuous: without
    // their inertials (an all-zero <inertial> is an absent one) M differs by ~1e-3.
    let massless_fingers = hand("tool", "prismatic", 0.0, 0.0)
        .replace(r#"<mass value="0.015"/>"#, r#"<mass value="0"/>"#)
        .replace(
            r#"<inertia ixx="2.4e-6" ixy="1e-7" ixz="0" iyy="2.4e-6" iyz="0" izz="1.0e-6"/>"#,
            r#"<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>"#,
        );
    let with = load2(&arm_plus(&hand("tool", "prismatic", 0.0, 0.0))).unwrap();
    let without = load2(&arm_plus(&massless_fingers)).unwrap();
    let (mut dw, mut dn) = (Data::new(&with), Data::new(&without));
    let q = JointVec::<2>::new(0.3, 0.8);
    forward_kinematics(&with, &mut dw, &q);
    forward_kinematics(&without, &mut dn, &q);
    mass_matrix(&with, &mut dw);
    mass_matrix(&without, &mut dn);
    assert!((dw.mass - dn.mass).abs().max() > 1e-4);
    println!("fingers prismatic vs fixed: max |ΔM|, |ΔG| = {worst:.3e}");
}

#[test]
fn dof_mismatch_names_both_numbers() {
    let err = load::<3>(ARM, &LoadOptions::tool("tool")).unwrap_err();
    match &err {
        DynamicsError::DofMismatch { expected, found } => {
            assert_eq!((*expected, *found), (3, 2));
        }
        other => panic!("expected DofMismatch, got {other:?}"),
    }
    says(&err, &["has 2 degrees of freedom", "needs 3"]);
    let err = load::<1>(ARM, &LoadOptions::tool("tool")).unwrap_err();
    assert!(matches!(
        err,
        DynamicsError::DofMismatch {
            expected: 1,
            found: 2
        }
    ));
}

#[test]
fn non_positive_mass_is_bad_inertia_naming_the_link() {
    for mass in ["0", "-1"] {
        let urdf = arm_with(
            r#"<mass value="1"/>"#,
            &format!(r#"<mass value="{mass}"/>"#),
        );
        for policy in [InertiaPolicy::Physical, InertiaPolicy::BaseParameters] {
            let options = LoadOptions {
                inertia_policy: policy,
                ..LoadOptions::tool("tool")
            };
            let err = load::<2>(&urdf, &options).unwrap_err();
            match &err {
                DynamicsError::BadInertia { link, reason } => {
                    assert_eq!(link, "l1");
                    assert!(reason.contains("mass"), "{reason}");
                }
                other => panic!("expected BadInertia, got {other:?}"),
            }
            says(&err, &["`l1`", "mass", mass]);
        }
    }
    // Non-finite inertial values.
    let urdf = arm_with(r#"<mass value="0.5"/>"#, r#"<mass value="NaN"/>"#);
    let err = load2(&urdf).unwrap_err();
    assert!(
        matches!(&err, DynamicsError::BadInertia { link, .. } if link == "l2"),
        "{err:?}"
    );
    says(&err, &["`l2`"]);
}

#[test]
fn non_positive_definite_inertia_is_refused_unless_base_parameters() {
    let urdf = arm_with(
        r#"<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>"#,
        r#"<inertia ixx="0.01" ixy="0" ixz="0" iyy="-0.001" iyz="0" izz="0.01"/>"#,
    );
    let err = load2(&urdf).unwrap_err();
    match &err {
        DynamicsError::BadInertia { link, reason } => {
            assert_eq!(link, "l1");
            assert!(reason.contains("positive definite"), "{reason}");
        }
        other => panic!("expected BadInertia, got {other:?}"),
    }
    says(&err, &["`l1`", "positive definite", "BaseParameters"]);

    // The same numbers as identified base parameters: accepted (the whole-arm mass matrix is
    // positive definite), and used as given.
    let options = LoadOptions {
        inertia_policy: InertiaPolicy::BaseParameters,
        ..LoadOptions::tool("tool")
    };
    let m = load::<2>(&urdf, &options).expect("BaseParameters accepts a non-physical link");
    assert_eq!(m.bodies()[0].inertia[(1, 1)], -0.001);

    // But not a whole-arm mass matrix that is not positive definite.
    let bad = arm_with(
        r#"<inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.001"/>"#,
        r#"<inertia ixx="0.004" ixy="0" ixz="0" iyy="-0.01" iyz="0" izz="0.001"/>"#,
    );
    let err = load::<2>(&bad, &options).unwrap_err();
    assert!(
        matches!(err, DynamicsError::MassNotPositiveDefinite { .. }),
        "{err:?}"
    );
}

/// The `BadValue` of `urdf`, checked to name `element` `name` and `field`, in its fields and its
/// text.
fn expect_bad_value(urdf: &str, element: &str, name: &str, field: &str) {
    let err = load2(urdf).unwrap_err();
    match &err {
        DynamicsError::BadValue {
            element: e,
            name: n,
            field: f,
            ..
        } => {
            assert_eq!((*e, n.as_str(), *f), (element, name, field), "{err}");
        }
        other => panic!("expected BadValue {element} {name} {field}, got {other:?}"),
    }
    says(&err, &[&format!("`{name}`"), &format!("`{field}`")]);
}

#[test]
fn non_finite_numbers_are_bad_values_naming_joint_and_field() {
    let origin = r#"<origin xyz="0 0 0.2" rpy="0 0 0"/>"#;
    for v in ["NaN", "inf", "-inf"] {
        expect_bad_value(
            &arm_with(origin, &format!(r#"<origin xyz="0 {v} 0.2" rpy="0 0 0"/>"#)),
            "joint",
            "j2",
            "origin.xyz",
        );
        expect_bad_value(
            &arm_with(origin, &format!(r#"<origin xyz="0 0 0.2" rpy="0 {v} 0"/>"#)),
            "joint",
            "j2",
            "origin.rpy",
        );
        expect_bad_value(
            &arm_with(
                r#"<axis xyz="0 1 0"/>"#,
                &format!(r#"<axis xyz="0 {v} 0"/>"#),
            ),
            "joint",
            "j2",
            "axis.xyz",
        );
    }
    // On a fixed joint of the chain, and in a link's inertial origin.
    expect_bad_value(
        &arm_with(
            r#"<origin xyz="0 0 0.3" rpy="0 0 0"/>"#,
            r#"<origin xyz="0 0 NaN" rpy="0 0 0"/>"#,
        ),
        "joint",
        "jt",
        "origin.xyz",
    );
    expect_bad_value(
        &arm_with(
            r#"<origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="0.5"/>"#,
            r#"<origin xyz="0 0 inf" rpy="0 0 0"/>
      <mass value="0.5"/>"#,
        ),
        "link",
        "l2",
        "origin.xyz",
    );

    // Limits of j2.
    let limit = r#"<limit lower="-2" upper="2" effort="10" velocity="1"/>
  </joint>
  <link name="l2">"#;
    let with_limit = |l: &str| arm_with(limit, &format!("{l}\n  </joint>\n  <link name=\"l2\">"));
    for (l, field) in [
        (
            r#"<limit lower="NaN" upper="2" effort="10" velocity="1"/>"#,
            "limit.lower",
        ),
        (
            r#"<limit lower="-2" upper="NaN" effort="10" velocity="1"/>"#,
            "limit.upper",
        ),
        (
            r#"<limit lower="inf" upper="2" effort="10" velocity="1"/>"#,
            "limit.lower",
        ),
        (
            r#"<limit lower="-2" upper="-inf" effort="10" velocity="1"/>"#,
            "limit.upper",
        ),
        (
            r#"<limit lower="-2" upper="2" effort="NaN" velocity="1"/>"#,
            "limit.effort",
        ),
        (
            r#"<limit lower="-2" upper="2" effort="10" velocity="NaN"/>"#,
            "limit.velocity",
        ),
        (
            r#"<limit lower="-2" upper="2" effort="-10" velocity="1"/>"#,
            "limit.effort",
        ),
        (
            r#"<limit lower="2" upper="-2" effort="10" velocity="1"/>"#,
            "limit.upper",
        ),
    ] {
        expect_bad_value(&with_limit(l), "joint", "j2", field);
    }
    // Infinite *magnitude* limits are "no limit" (URDF 1.2's meaning of an omitted limit).
    let m = load2(&with_limit(
        r#"<limit lower="-inf" upper="inf" effort="inf" velocity="inf"/>"#,
    ))
    .expect("unlimited joint");
    assert_eq!(m.limits().lower[1], f64::NEG_INFINITY);
    assert_eq!(m.limits().velocity[1], f64::INFINITY);
}

#[test]
fn zero_axis_is_a_bad_value() {
    expect_bad_value(
        &arm_with(r#"<axis xyz="0 1 0"/>"#, r#"<axis xyz="0 0 0"/>"#),
        "joint",
        "j2",
        "axis.xyz",
    );
    // A non-unit axis is normalized, not refused.
    let m = load2(&arm_with(
        r#"<axis xyz="0 1 0"/>"#,
        r#"<axis xyz="0 3 0"/>"#,
    ))
    .unwrap();
    let mut d = Data::new(&m);
    forward_kinematics(&m, &mut d, &JointVec::<2>::zeros());
    assert!((d.joint_axis[1] - Vector3::y()).norm() < 1e-15);
}

#[test]
fn locks_of_unknown_joints_and_outside_the_limits_are_refused() {
    let options = LoadOptions::tool("tool");
    for name in ["nope", "jt"] {
        // "jt" exists but is fixed: not a degree of freedom that could be locked.
        let err = Model::<1>::from_urdf_str(ARM, SOURCE, &options, &[(name, 0.0)]).unwrap_err();
        match &err {
            DynamicsError::UnknownJoint { joint } => assert_eq!(joint, name),
            other => panic!("expected UnknownJoint, got {other:?}"),
        }
        says(&err, &[&format!("`{name}`")]);
    }
    for value in [2.5, -2.0001, f64::NAN] {
        let err = Model::<1>::from_urdf_str(ARM, SOURCE, &options, &[("j2", value)]).unwrap_err();
        match &err {
            DynamicsError::LockOutsideLimits {
                joint,
                value: v,
                lower,
                upper,
            } => {
                assert_eq!(joint, "j2");
                assert!(v.to_bits() == value.to_bits());
                assert_eq!((*lower, *upper), (-2.0, 2.0));
            }
            other => panic!("expected LockOutsideLimits, got {other:?}"),
        }
        says(&err, &["`j2`", &value.to_string(), "-2", "2]"]);
    }
    // At a limit is inside.
    let m = Model::<1>::from_urdf_str(ARM, SOURCE, &options, &[("j2", 2.0)]).unwrap();
    assert_eq!(m.locked(), [("j2".to_string(), 2.0)]);
}

#[test]
fn panda_with_joint7_locked_is_the_7dof_panda_at_q7() {
    // The 6-DoF model (panda_joint7 locked at −π/2) must be the 7-DoF one restricted to
    // q₇ = −π/2, q̇₇ = 0: M is the leading 6×6 block, G, C q̇ and the pose and J's first six
    // columns are the same. Both are evaluated by the same recursions from different body
    // groupings (joint 7's body merged into joint 6's by the lock), so they agree to round-off:
    // entries ≤ ~60 Nm (gravity), a few hundred operations, ≲ 60 · 300 · 2.2e-16 ≈ 4e-12 in
    // the worst case, ~1e-14 in practice. Relative to max(1, |entry|): 1e-12.
    use rand::{Rng, SeedableRng};
    let p6 = panda::panda6().unwrap();
    let p7 = panda::panda7().unwrap();
    assert_eq!(p6.locked(), [("panda_joint7".to_string(), -FRAC_PI_2)]);
    assert_eq!(p6.joint_names(), &p7.joint_names()[..6]);
    assert_eq!(p6.tool_frame(), p7.tool_frame());
    let (mut d6, mut d7) = (Data::new(&p6), Data::new(&p7));
    let lim = *p7.limits();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(67);
    let mut worst = [0.0f64; 5];
    let names = ["M", "G", "C q̇", "pose", "J"];
    for _ in 0..50 {
        let q7 = JointVec::<7>::from_fn(|i, _| {
            if i == 6 {
                -FRAC_PI_2
            } else {
                rng.random_range(lim.lower[i]..=lim.upper[i])
            }
        });
        let qd7 = JointVec::<7>::from_fn(|i, _| {
            if i == 6 {
                0.0
            } else {
                rng.random_range(-lim.velocity[i]..=lim.velocity[i])
            }
        });
        let q6 = q7.fixed_rows::<6>(0).into_owned();
        let qd6 = qd7.fixed_rows::<6>(0).into_owned();
        compute_all_terms(&p6, &mut d6, &q6, &qd6);
        compute_all_terms(&p7, &mut d7, &q7, &qd7);
        let rel = |a: &[f64], b: &[f64]| {
            let scale = b.iter().fold(1.0f64, |s, x| s.max(x.abs()));
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
                / scale
        };
        let m7 = d7.mass.fixed_view::<6, 6>(0, 0).into_owned();
        let j7 = d7.jacobian.fixed_view::<6, 6>(0, 0).into_owned();
        let errs = [
            rel(d6.mass.as_slice(), m7.as_slice()),
            rel(d6.gravity.as_slice(), &d7.gravity.as_slice()[..6]),
            rel(d6.coriolis_qd.as_slice(), &d7.coriolis_qd.as_slice()[..6]),
            rel(
                d6.o_t_ee.to_homogeneous().as_slice(),
                d7.o_t_ee.to_homogeneous().as_slice(),
            ),
            rel(d6.jacobian.as_slice(), j7.as_slice()),
        ];
        for (k, e) in errs.iter().enumerate() {
            assert!(*e <= 1e-12, "{}: {e:.3e} at q = {q7:?}", names[k]);
            worst[k] = worst[k].max(*e);
        }
    }
    for (n, w) in names.iter().zip(worst) {
        println!("panda6 vs panda7 at q7 = -pi/2, {n}: max relative error {w:.3e}");
    }
}

/// A negative or non-finite armature is refused naming the joint and the value.
#[test]
fn armature_is_validated() {
    let m = safeteach_dynamics::panda::panda6().unwrap();
    let mut a = safeteach_dynamics::JointVec::<6>::repeat(0.1);
    a[2] = -0.5;
    let e = m.with_armature(a).unwrap_err().to_string();
    assert!(e.contains("panda_joint3") && e.contains("-0.5"), "{e}");
    a[2] = f64::NAN;
    assert!(m.with_armature(a).is_err());
}
