//! Protected spheres in scenarios (`[[robot.protect]]`): the shipped cells (a table, a wall, a
//! box, a pole that the reference runs into, the egg that the operator pushes toward, and the
//! Panda's recommended protected set) on six and seven joints keep every body clear of every
//! obstacle, recomputed independently from the logged `q` (the spheres' centres by the model's
//! point kinematics, their distance to each obstacle by parry3d-f64's point projection, not by
//! the project's signed distance); without the filter the same runs collide; bad spheres are
//! refused naming the field.

use nalgebra::Vector3;
use parry3d_f64::na as pna;
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape as ps;
use safeteach::{Obstacle, StepStatus};
use safeteach_dynamics::{forward_kinematics, point_kinematics, Data, JointVec, Model};
use safeteach_sim::run::{run, RunOptions, RunResult};
use safeteach_sim::scenario::{Arm, Scenario};
use safeteach_sim::simulate::simulate;
use safeteach_sim::summary::summary;
use std::path::Path;

fn scenario(name: &str) -> Scenario {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(name);
    Scenario::from_path(&p).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn p3(v: [f64; 3]) -> pna::Point3<f64> {
    pna::Point3::new(v[0], v[1], v[2])
}

/// parry's signed distance from `x` to obstacle `o` (negative inside), with the box's rotation
/// built from its three elementary rotations `Rz(yaw)·Ry(pitch)·Rx(roll)`.
fn parry_distance(o: &Obstacle, x: &Vector3<f64>) -> f64 {
    let (shape, iso): (Box<dyn PointQuery>, pna::Isometry3<f64>) = match o {
        Obstacle::Sphere(s) => (
            Box::new(ps::Ball::new(s.safety_distance)),
            pna::Isometry3::translation(s.center[0], s.center[1], s.center[2]),
        ),
        Obstacle::Capsule(c) => (
            Box::new(ps::Capsule::new(p3(c.a), p3(c.b), c.radius)),
            pna::Isometry3::identity(),
        ),
        Obstacle::Cuboid(b) => {
            let [r, p, y] = b.rotation;
            let rot = pna::UnitQuaternion::from_axis_angle(&pna::Vector3::z_axis(), y)
                * pna::UnitQuaternion::from_axis_angle(&pna::Vector3::y_axis(), p)
                * pna::UnitQuaternion::from_axis_angle(&pna::Vector3::x_axis(), r);
            let e = b.half_extents;
            (
                Box::new(ps::Cuboid::new(pna::Vector3::new(e[0], e[1], e[2]))),
                pna::Isometry3::from_parts(
                    pna::Translation3::new(b.center[0], b.center[1], b.center[2]),
                    rot,
                ),
            )
        }
        Obstacle::Plane(pl) => {
            let n = pna::Vector3::new(pl.normal[0], pl.normal[1], pl.normal[2]);
            // parry's half-space is the solid side: the normal points out of it.
            (
                Box::new(ps::HalfSpace::new(pna::Unit::new_normalize(n))),
                pna::Isometry3::translation(pl.point[0], pl.point[1], pl.point[2]),
            )
        }
    };
    let p = pna::Point3::new(x.x, x.y, x.z);
    let proj = shape.project_point(&iso, &p, false);
    let d = (p - proj.point).norm();
    if proj.is_inside {
        -d
    } else {
        d
    }
}

/// The smallest clearance of every (body, obstacle) pair over a run (m), body 0 the tool point,
/// then the scenario's protected spheres, from the logged `q` alone.
fn clearances<const N: usize>(sc: &Scenario, model: &Model<N>, r: &RunResult) -> Vec<Vec<f64>> {
    let spheres = &sc.file.robot.protect;
    let mut d = Data::new(model);
    let mut out = vec![vec![f64::INFINITY; sc.obstacles.len()]; 1 + spheres.len()];
    for s in &r.samples {
        let q = JointVec::<N>::from_fn(|i, _| s.q[i]);
        forward_kinematics(model, &mut d, &q);
        let mut bodies = vec![(d.o_t_ee.translation.vector, 0.0)];
        for p in spheres {
            let f = model.frame(&p.link).unwrap();
            let pk = point_kinematics(model, &d, &f, &Vector3::from(p.offset));
            bodies.push((pk.position, p.radius));
        }
        for (i, _) in sc.obstacles.iter().enumerate() {
            let o = sc.obstacle_at(i, s.record.time);
            for (b, (x, radius)) in bodies.iter().enumerate() {
                let c = parry_distance(&o, x) - radius;
                out[b][i] = out[b][i].min(c);
            }
        }
    }
    out
}

fn check_cell(name: &str) {
    let sc = scenario(name);
    assert_eq!(
        sc.file.robot.protect.len(),
        5,
        "{name}: the recommended set"
    );
    let filtered = run(&sc, &RunOptions::default()).unwrap();
    let unfiltered = run(
        &sc,
        &RunOptions {
            with_filter: false,
            ..RunOptions::default()
        },
    )
    .unwrap();
    let (with, without) = match &sc.arm {
        Arm::Six(a) => (
            clearances(&sc, &a.model, &filtered),
            clearances(&sc, &a.model, &unfiltered),
        ),
        Arm::Seven(a) => (
            clearances(&sc, &a.model, &filtered),
            clearances(&sc, &a.model, &unfiltered),
        ),
    };
    for (b, row) in with.iter().enumerate() {
        println!(
            "{name} body {b}: filtered {:?} mm, unfiltered {:?} mm",
            row.iter()
                .map(|x| (x * 1e4).round() / 10.0)
                .collect::<Vec<_>>(),
            without[b]
                .iter()
                .map(|x| (x * 1e4).round() / 10.0)
                .collect::<Vec<_>>()
        );
    }
    // 1 mm: the safety verdict's tolerance for the 1 ms sampling (the barrier holds in
    // continuous time, the plant moves between two samples).
    let worst = with.iter().flatten().fold(f64::INFINITY, |a, b| a.min(*b));
    assert!(
        worst > -1e-3,
        "{name}: a body entered an obstacle by {:.2} mm",
        -worst * 1e3
    );
    // Without the filter bodies other than the tool collide: the protected rows are what keeps
    // them out.
    let sphere_worst = without[1..]
        .iter()
        .flatten()
        .fold(f64::INFINITY, |a, b| a.min(*b));
    assert!(
        sphere_worst < -0.01,
        "{name}: unfiltered, the spheres stay clear ({sphere_worst})"
    );
    // No step faults, the constraints are active, and a protected sphere is the closest body
    // to some obstacle in the record.
    assert!(filtered
        .samples
        .iter()
        .all(|s| !matches!(s.record.status, StepStatus::Fault(_))));
    let active = filtered
        .samples
        .iter()
        .filter(|s| s.record.active())
        .count();
    assert!(
        active > 1000,
        "{name}: constraints active in {active} steps"
    );
    assert!(filtered
        .samples
        .iter()
        .any(|s| s.record.closest_point[..sc.obstacles.len()]
            .iter()
            .any(|p| *p > 0)));
    // The verdicts of the whole simulation agree, and name the body.
    let sim = simulate(&sc, |_| {}).unwrap();
    let s = summary(&sim, &sc);
    assert!(s.safe.value, "{name}: {}", s.safe.reason);
    assert!(s.passive.value, "{name}: {}", s.passive.reason);
    let body = s
        .closest
        .min_margin_body
        .clone()
        .expect("the closest body is named");
    assert!(sc.bodies.contains(&body), "{body}");
    assert_eq!(s.obstacles[0].per_body.len(), 6);
    // The summary's per-body minima are those recomputed here (to the 1 µm the two distance
    // implementations agree to, far tighter than needed).
    for (i, o) in s.obstacles.iter().enumerate() {
        for (b, pb) in o.per_body.iter().enumerate() {
            let m = pb.closest.min_margin_m.unwrap();
            assert!(
                (m - with[b][i]).abs() < 1e-6,
                "{name} body {b} obstacle {i}: {m} vs {}",
                with[b][i]
            );
        }
    }
}

#[test]
fn the_cell_keeps_every_body_clear_on_six_joints() {
    check_cell("cell.toml");
}

#[test]
fn the_cell_keeps_every_body_clear_on_seven_joints() {
    check_cell("cell_panda7.toml");
}

#[test]
fn bad_protected_spheres_name_the_field() {
    let base = |protect: &str| {
        format!(
            "name = \"t\"\n[[obstacles]]\nshape = \"sphere\"\ncenter_from_start = [-0.1, 0.2, 0.05]\nradius = 0.05\n{protect}"
        )
    };
    let err = |protect: &str| {
        Scenario::from_str(&base(protect), "t.toml", None)
            .unwrap_err()
            .to_string()
    };
    let e = err("[[robot.protect]]\nlink = \"panda_link99\"\nradius = 0.1\n");
    assert!(
        e.contains("t.toml")
            && e.contains("robot.protect[0].link")
            && e.contains("panda_link99")
            && e.contains("panda_link4"),
        "{e}"
    );
    let e = err("[[robot.protect]]\nlink = \"panda_link4\"\nradius = -0.1\n");
    assert!(
        e.contains("robot.protect[0].radius") && e.contains("-0.1"),
        "{e}"
    );
    let e =
        err("[[robot.protect]]\nlink = \"panda_link4\"\nradius = 0.1\noffset = [0.0, nan, 0.0]\n");
    assert!(e.contains("robot.protect[0].offset"), "{e}");
    let e = err("[[robot.protect]]\nlink = \"panda_link4\"\nradius = 0.1\ncolour = \"red\"\n");
    assert!(e.contains("colour"), "{e}");
    // The hand sphere, blown up to reach the egg 0.23 m away: starts inside it (refused, or
    // allowed to test recovery).
    let inside =
        "[[robot.protect]]\nlink = \"panda_hand\"\noffset = [0.0, -0.002, 0.025]\nradius = 0.25\n";
    let e = err(inside);
    assert!(
        e.contains("robot.protect[0]") && e.contains("starts inside obstacles[0]"),
        "{e}"
    );
    let ok = Scenario::from_str(
        &format!("allow_unsafe_start = true\n{}", base(inside)),
        "t.toml",
        None,
    );
    assert!(ok.is_ok());
    // Named and unnamed spheres, two on one link: the names the reports use.
    let sc = Scenario::from_str(
        &base("[[robot.protect]]\nname = \"elbow\"\nlink = \"panda_link4\"\nradius = 0.1\n[[robot.protect]]\nlink = \"panda_link5\"\nradius = 0.05\n[[robot.protect]]\nlink = \"panda_link5\"\noffset = [0.0, 0.06, 0.0]\nradius = 0.05\n"),
        "t.toml",
        None,
    )
    .unwrap();
    assert_eq!(
        sc.bodies,
        ["tool", "elbow", "panda_link5 #1", "panda_link5 #2"]
    );
}
