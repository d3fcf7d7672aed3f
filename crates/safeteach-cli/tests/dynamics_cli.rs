//! `safeteach dynamics` end to end: the JSON it prints (keys, shapes, values equal to the library
//! called directly) and its errors (non-zero exit, a message naming the problem, no panic).

use nalgebra::SMatrix;
use safeteach_dynamics::{compute_all_terms, forward_dynamics, fr3, panda, Data, JointVec, Model};
use serde_json::Value;
use std::path::Path;
use std::process::Output;

mod common;
use common::{root, safeteach, text};

const Q6: &str = "0.1,-0.785,0.2,-2.356,0.3,1.571";
const Q7: &str = "0.1,-0.785,0.2,-2.356,0.3,1.571,0.785";

fn stderr(o: &Output) -> String {
    text(&o.stderr)
}

/// `safeteach dynamics <args>`, which must succeed; its JSON and its stderr.
fn dynamics(args: &[&str]) -> (Value, String) {
    let mut all = vec!["dynamics"];
    all.extend_from_slice(args);
    let o = safeteach(&all);
    assert!(
        o.status.success(),
        "safeteach {all:?} failed: {}",
        stderr(&o)
    );
    let v: Value = serde_json::from_slice(&o.stdout).expect("stdout is not JSON");
    assert!(v.is_object());
    (v, stderr(&o))
}

/// `safeteach dynamics <args>`, which must fail with exit code 2, a one-line `error:` naming
/// every `expect` fragment, and no panic or backtrace. Returns stderr.
fn dynamics_error(args: &[&str], expect: &[&str]) -> String {
    let mut all = vec!["dynamics"];
    all.extend_from_slice(args);
    let o = safeteach(&all);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{all:?}: stderr {err}");
    assert!(o.stdout.is_empty(), "{all:?} printed to stdout");
    assert!(err.starts_with("error: "), "{all:?}: {err}");
    for e in expect {
        assert!(err.contains(e), "{all:?}: `{e}` not in: {err}");
    }
    for bad in ["panicked", "backtrace", "RUST_BACKTRACE", "stack"] {
        assert!(!err.contains(bad), "{all:?}: {err}");
    }
    err
}

fn vector(v: &Value, key: &str, n: usize) -> Vec<f64> {
    let a = v[key]
        .as_array()
        .unwrap_or_else(|| panic!("`{key}` missing or not an array"));
    assert_eq!(a.len(), n, "`{key}` length");
    a.iter()
        .map(|x| {
            x.as_f64()
                .unwrap_or_else(|| panic!("`{key}`: {x} not a number"))
        })
        .collect()
}

fn matrix(v: &Value, key: &str, r: usize, c: usize) -> Vec<Vec<f64>> {
    let a = v[key]
        .as_array()
        .unwrap_or_else(|| panic!("`{key}` missing or not an array"));
    assert_eq!(a.len(), r, "`{key}` rows");
    a.iter()
        .map(|row| {
            let row = row.as_array().expect("row not an array");
            assert_eq!(row.len(), c, "`{key}` columns");
            row.iter()
                .map(|x| x.as_f64().expect("not a number"))
                .collect()
        })
        .collect()
}

/// The JSON matrix `key` equals `m` bit for bit.
fn same<const R: usize, const C: usize>(v: &Value, key: &str, m: &SMatrix<f64, R, C>) {
    let rows = matrix(v, key, R, C);
    for (r, row) in rows.iter().enumerate() {
        for (c, x) in row.iter().enumerate() {
            assert_eq!(*x, m[(r, c)], "{key}[{r},{c}]");
        }
    }
}

fn parse(list: &str) -> Vec<f64> {
    list.split(',').map(|s| s.parse().unwrap()).collect()
}

fn check_shapes(v: &Value, n: usize, names: &[&str]) {
    assert_eq!(v["dof"].as_u64(), Some(n as u64));
    let got: Vec<&str> = v["joint_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap())
        .collect();
    assert_eq!(got, names);
    let pose = matrix(v, "pose", 4, 4);
    assert_eq!(pose[3], vec![0.0, 0.0, 0.0, 1.0]);
    matrix(v, "jacobian", 6, n);
    vector(v, "jdot_qd", 6);
    let m = matrix(v, "mass", n, n);
    for (i, row) in m.iter().enumerate() {
        assert!(row[i] > 0.0);
        for (j, x) in row.iter().enumerate() {
            assert_eq!(*x, m[j][i], "M symmetric");
        }
    }
    matrix(v, "coriolis", n, n);
    vector(v, "coriolis_qd", n);
    vector(v, "gravity", n);
}

#[test]
fn panda6_prints_every_key_with_its_shape() {
    let names = &[
        "panda_joint1",
        "panda_joint2",
        "panda_joint3",
        "panda_joint4",
        "panda_joint5",
        "panda_joint6",
    ];
    let (v, err) = dynamics(&[
        "--robot",
        "panda6",
        "--q",
        Q6,
        "--qd",
        "0.1,-0.2,0.3,-0.4,0.5,-0.6",
        "--tau",
        "1,2,3,4,0.5,0.6",
    ]);
    assert!(err.is_empty(), "unexpected stderr: {err}");
    assert_eq!(v["robot"], "panda6");
    assert_eq!(v["tool_frame"], "panda_hand_tcp");
    check_shapes(&v, 6, names);
    vector(&v, "qdd", 6);
    for k in ["mxi", "mxi_inv", "cxi"] {
        matrix(&v, k, 6, 6);
    }
    vector(&v, "gxi", 6);
    assert!(v["jacobian_condition"].as_f64().unwrap() >= 1.0);
    assert_eq!(v["operational_space_status"], "regular");
    assert_eq!(v["locked"][0]["joint"], "panda_joint7");
}

#[test]
fn panda7_prints_every_key_with_its_shape() {
    let names: Vec<String> = (1..=7).map(|i| format!("panda_joint{i}")).collect();
    let names: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
    let (v, _) = dynamics(&["--robot", "panda7", "--q", Q7, "--tau", "0,0,0,0,0,0,0"]);
    check_shapes(&v, 7, &names);
    vector(&v, "qdd", 7);
    // Operational-space terms only for a square Jacobian.
    for k in [
        "mxi",
        "mxi_inv",
        "cxi",
        "gxi",
        "jacobian_condition",
        "operational_space_status",
    ] {
        assert!(v.get(k).is_none(), "`{k}` present for 7 DoF");
    }
}

#[test]
fn without_tau_there_is_no_qdd_and_qd_defaults_to_zero() {
    let (v, _) = dynamics(&["--robot", "panda6", "--q", Q6]);
    assert!(v.get("qdd").is_none());
    assert_eq!(vector(&v, "qd", 6), vec![0.0; 6]);
    // q̇ = 0: no Coriolis terms.
    assert!(vector(&v, "coriolis_qd", 6).iter().all(|x| *x == 0.0));
    assert!(vector(&v, "jdot_qd", 6).iter().all(|x| *x == 0.0));
}

#[test]
fn values_equal_the_library_called_directly() {
    fn check<const N: usize>(model: &Model<N>, robot: &str, q: &str, qd: &str, tau: &str) {
        let (v, _) = dynamics(&["--robot", robot, "--q", q, "--qd", qd, "--tau", tau]);
        let (q, qd, tau) = (
            JointVec::<N>::from_vec(parse(q)),
            JointVec::<N>::from_vec(parse(qd)),
            JointVec::<N>::from_vec(parse(tau)),
        );
        let mut d = Data::new(model);
        compute_all_terms(model, &mut d, &q, &qd);
        same(&v, "mass", &d.mass);
        same(&v, "jacobian", &d.jacobian);
        same(&v, "pose", &d.tool_pose_matrix());
        same(&v, "coriolis", &d.coriolis);
        assert_eq!(
            vector(&v, "gravity", N),
            d.gravity.iter().copied().collect::<Vec<_>>()
        );
        assert_eq!(
            vector(&v, "coriolis_qd", N),
            d.coriolis_qd.iter().copied().collect::<Vec<_>>()
        );
        if N == 6 {
            same(&v, "mxi", &d.mxi);
            same(&v, "mxi_inv", &d.mxi_inv);
        }
        let qdd = forward_dynamics(model, &mut Data::new(model), &q, &qd, &tau).unwrap();
        assert_eq!(
            vector(&v, "qdd", N),
            qdd.iter().copied().collect::<Vec<_>>()
        );
    }
    check(
        &panda::panda6().unwrap(),
        "panda6",
        Q6,
        "0.1,-0.2,0.3,-0.4,0.5,-0.6",
        "1,-2,3,-4,0.5,-0.6",
    );
    check(
        &panda::panda7().unwrap(),
        "panda7",
        Q7,
        "0.1,-0.2,0.3,-0.4,0.5,-0.6,0.7",
        "1,-2,3,-4,0.5,-0.6,0.7",
    );
    // The FR3: joint 6 of Q7 (1.571) is inside its range 0.54–4.52 rad.
    check(
        &fr3::fr3().unwrap(),
        "fr3",
        Q7,
        "0.1,-0.2,0.3,-0.4,0.5,-0.6,0.7",
        "1,-2,3,-4,0.5,-0.6,0.7",
    );
    check(
        &fr3::fr3_without_hand().unwrap(),
        "fr3_nohand",
        Q7,
        "0.1,-0.2,0.3,-0.4,0.5,-0.6,0.7",
        "1,-2,3,-4,0.5,-0.6,0.7",
    );
}

#[test]
fn ur5_from_a_urdf_file_with_tool0() {
    let (v, _) = dynamics(&[
        "--robot",
        "models/ur5/ur5.urdf",
        "--tool",
        "tool0",
        "--q=-0.1,-1.57,1.57,-0.5,1.2,0.3",
        "--qd",
        "-0.1,0.2,0,0,0,0.1",
    ]);
    check_shapes(
        &v,
        6,
        &[
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint",
        ],
    );
    assert_eq!(v["tool_frame"], "tool0");
    assert_eq!(v["base_link"], "base_link");
    matrix(&v, "mxi", 6, 6);
    let model: Model<6> = Model::from_urdf_file(
        root().join("models/ur5/ur5.urdf"),
        &safeteach_dynamics::LoadOptions::tool("tool0"),
        &[],
    )
    .unwrap();
    let mut d = Data::new(&model);
    let q = JointVec::<6>::from_vec(parse("-0.1,-1.57,1.57,-0.5,1.2,0.3"));
    let qd = JointVec::<6>::from_vec(parse("-0.1,0.2,0,0,0,0.1"));
    compute_all_terms(&model, &mut d, &q, &qd);
    let g = vector(&v, "gravity", 6);
    assert_eq!(g, d.gravity.iter().copied().collect::<Vec<_>>());
}

#[test]
fn lock_base_and_tool_change_the_chain() {
    // panda7 with joint 7 locked at −π/2 is panda6.
    let (a, _) = dynamics(&[
        "--robot",
        "panda7",
        "--lock",
        "panda_joint7=-1.5707963267948966",
        "--q",
        Q6,
    ]);
    let (b, _) = dynamics(&["--robot", "panda6", "--q", Q6]);
    assert_eq!(a["mass"], b["mass"]);
    assert_eq!(a["gravity"], b["gravity"]);
    // A 2-DoF sub-chain and a 5-DoF lock.
    let (c, _) = dynamics(&[
        "--robot",
        "panda7",
        "--base",
        "panda_link2",
        "--tool",
        "panda_link4",
        "--q",
        "0.3,-1.0",
    ]);
    check_shapes(&c, 2, &["panda_joint3", "panda_joint4"]);
    let (d, _) = dynamics(&[
        "--robot",
        "panda6",
        "--lock",
        "panda_joint1=0.5",
        "--q",
        "-0.785,0.2,-2.356,0.3,1.571",
    ]);
    check_shapes(
        &d,
        5,
        &[
            "panda_joint2",
            "panda_joint3",
            "panda_joint4",
            "panda_joint5",
            "panda_joint6",
        ],
    );
}

#[test]
fn q_outside_the_limits_warns_but_computes() {
    let (v, err) = dynamics(&["--robot", "panda6", "--q", "0.1,-0.785,0.2,0.5,0.3,1.571"]);
    assert!(err.starts_with("warning: "), "{err}");
    for e in ["panda_joint4", "0.5", "-3.0718", "-0.0698"] {
        assert!(err.contains(e), "`{e}` not in {err}");
    }
    vector(&v, "gravity", 6);
}

#[test]
fn wrong_lengths_are_errors_naming_the_joints() {
    dynamics_error(
        &["--robot", "panda6", "--q", "0,1,2,3,4"],
        &[
            "--q has 5 values",
            "6 degrees of freedom",
            "panda_joint1",
            "panda_joint6",
        ],
    );
    dynamics_error(
        &["--robot", "panda7", "--q", Q6],
        &["--q has 6 values", "7 degrees of freedom", "panda_joint7"],
    );
    dynamics_error(
        &["--robot", "panda6", "--q", Q6, "--qd", "0,0,0"],
        &["--qd has 3 values", "6 degrees of freedom"],
    );
    dynamics_error(
        &["--robot", "panda6", "--q", Q6, "--tau", Q7],
        &["--tau has 7 values", "6 degrees of freedom"],
    );
}

#[test]
fn non_numbers_and_non_finite_values_are_errors() {
    dynamics_error(
        &["--robot", "panda6", "--q", Q6, "--qd", "0,0,abc,0,0,0"],
        &["--qd value 3: `abc` is not a number"],
    );
    dynamics_error(
        &["--robot", "panda6", "--q", "0,,0,-1,0,1"],
        &["--q value 2: `` is not a number"],
    );
    dynamics_error(
        &["--robot", "panda6", "--q", "0,0,NaN,-1,0,1"],
        &["--q value 3", "NaN", "not a finite number"],
    );
    dynamics_error(
        &["--robot", "panda6", "--q", Q6, "--tau", "0,0,0,0,0,inf"],
        &["--tau value 6", "inf", "not a finite number"],
    );
    dynamics_error(
        &["--robot", "panda7", "--lock", "panda_joint7=x", "--q", Q6],
        &["--lock panda_joint7", "`x` is not a number"],
    );
}

#[test]
fn bad_locks_are_errors() {
    dynamics_error(
        &["--robot", "panda6", "--lock", "elbow=0.3", "--q", Q6],
        &["`elbow` is not a joint of the chain", "panda_joint1"],
    );
    dynamics_error(
        &["--robot", "panda6", "--lock", "panda_joint7=0", "--q", Q6],
        &["`panda_joint7` is already locked"],
    );
    dynamics_error(
        &["--robot", "panda7", "--lock", "panda_joint7", "--q", Q6],
        &["expected JOINT=VALUE"],
    );
    dynamics_error(
        &["--robot", "panda7", "--lock", "panda_joint4=0.5", "--q", Q6],
        &["panda_joint4", "outside its limits", "-3.0718"],
    );
}

#[test]
fn bad_robots_and_frames_are_errors() {
    dynamics_error(
        &["--robot", "models/ur5/ur5.urdf", "--q", Q6],
        &["--tool FRAME is required", "URDF file"],
    );
    dynamics_error(
        &["--robot", "panda8", "--q", Q6],
        &[
            "`panda8`",
            "neither a built-in robot",
            "nor an existing URDF file",
        ],
    );
    dynamics_error(
        &[
            "--robot",
            "models/ur5/ur5.urdf",
            "--tool",
            "gripper",
            "--q",
            Q6,
        ],
        &["tool link `gripper` not found"],
    );
    dynamics_error(
        &["--robot", "panda6", "--base", "nowhere", "--q", Q6],
        &["base link `nowhere` not found"],
    );
    dynamics_error(
        &["--robot", "panda6", "--tool", "panda_link4", "--q", "0,0,0"],
        &["panda_joint7", "not on the chain", "panda7"],
    );
    dynamics_error(
        &["--robot", "panda6", "--inertia", "physical", "--q", Q6],
        &["not positive definite", "--inertia base-parameters"],
    );
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let bad = tmp.join("not_xml.urdf");
    std::fs::write(&bad, "this is not a URDF").unwrap();
    dynamics_error(
        &[
            "--robot",
            bad.to_str().unwrap(),
            "--tool",
            "tool",
            "--q",
            "0",
        ],
        &["malformed URDF"],
    );
}

/// A planar chain of `n` revolute joints with physical inertias.
fn chain_urdf(n: usize) -> String {
    let mut s = String::from("<robot name=\"chain\">\n<link name=\"l0\"/>\n");
    for i in 1..=n {
        s += &format!(
            "<joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{}\"/><child link=\"l{i}\"/>\
             <origin xyz=\"0 0 0.1\" rpy=\"0 0 0\"/><axis xyz=\"0 1 0\"/>\
             <limit lower=\"-3\" upper=\"3\" effort=\"10\" velocity=\"2\"/></joint>\n\
             <link name=\"l{i}\"><inertial><origin xyz=\"0 0 0.05\" rpy=\"0 0 0\"/><mass value=\"1\"/>\
             <inertia ixx=\"0.01\" ixy=\"0\" ixz=\"0\" iyy=\"0.01\" iyz=\"0\" izz=\"0.01\"/></inertial></link>\n",
            i - 1
        );
    }
    s + "</robot>\n"
}

#[test]
fn more_than_seven_degrees_of_freedom_is_an_error_unless_locked() {
    let path = Path::new(env!("CARGO_TARGET_TMPDIR")).join("chain8.urdf");
    std::fs::write(&path, chain_urdf(8)).unwrap();
    let p = path.to_str().unwrap();
    dynamics_error(
        &["--robot", p, "--tool", "l8", "--q", "0,0,0,0,0,0,0,0"],
        &["8 degrees of freedom", "at most 7", "--lock"],
    );
    let (v, _) = dynamics(&[
        "--robot",
        p,
        "--tool",
        "l8",
        "--lock",
        "j8=0.2",
        "--q",
        "0,0,0,0,0,0,0.1",
    ]);
    assert_eq!(v["dof"], 7);
    let (v, _) = dynamics(&["--robot", p, "--tool", "l1", "--q", "0.3"]);
    check_shapes(&v, 1, &["j1"]);
    dynamics_error(
        &["--robot", p, "--tool", "l1", "--lock", "j1=0", "--q", "0"],
        &["no degree of freedom"],
    );
}

#[test]
fn usage_errors_exit_with_2() {
    let o = safeteach(&["dynamics", "--robot", "panda6"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--q"));
    let o = safeteach(&["dynamics", "--robot", "panda6", "--q", Q6, "--inertia", "x"]);
    assert_eq!(o.status.code(), Some(2));
    let o = safeteach(&["frobnicate"]);
    assert_eq!(o.status.code(), Some(2));
    let o = safeteach(&["dynamics", "--help"]);
    assert_eq!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stdout).contains("--robot"));
    // (No command runs the `simulate` experiment, which writes its report: its own tests cover it.)
}
