//! Obstacles of every shape in scenario files and in closed loop: the schema's errors name the
//! field and the value, a start inside any shape is refused, and the egg experiment with the egg
//! replaced by a box, a capsule or a table (a plane) keeps the tool out while the operator
//! pushes toward it, checked from the logged joint states.

use nalgebra::Vector3;
use safeteach::barrier::shape::signed_distance;
use safeteach::{Obstacle, StepStatus};
use safeteach_dynamics::{forward_kinematics, Data};
mod common;
use common::{egg_edited_run, run_untimed};
use safeteach_sim::run::{joint_vec, RunResult};
use safeteach_sim::scenario::{Scenario, EGG_TOML};
use safeteach_sim::truth::SAFE_TOLERANCE_M;

const EGG_OBSTACLE: &str = "[[obstacles]]\nshape = \"sphere\"\ncenter_from_start = [-0.1, 0.2, 0.05]\nsafety_distance = 0.05\n";

/// The egg experiment with its obstacle replaced by `obstacles` (TOML).
fn egg_with(obstacles: &str) -> String {
    assert_eq!(EGG_TOML.matches(EGG_OBSTACLE).count(), 1);
    EGG_TOML.replace(EGG_OBSTACLE, obstacles)
}

fn error_of(obstacles: &str) -> String {
    match Scenario::from_str(&egg_with(obstacles), "cell.toml", None) {
        Ok(_) => panic!("accepted: {obstacles}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_obstacle_fields_name_the_field_and_the_value() {
    let cases: &[(&str, &[&str])] = &[
        (
            "[[obstacles]]\nshape = \"cone\"\ncenter = [0.0, 0.0, 0.0]\n",
            &["obstacles[0].shape", "cone"],
        ),
        (
            "[[obstacles]]\nshape = \"sphere\"\ncenter_from_start = [0.0, 0.3, 0.0]\n",
            &["obstacles[0].radius", "needs"],
        ),
        (
            "[[obstacles]]\nshape = \"sphere\"\ncenter_from_start = [0.0, 0.3, 0.0]\nradius = -0.05\n",
            &["obstacles[0].radius", "-0.05"],
        ),
        (
            "[[obstacles]]\nshape = \"sphere\"\ncenter = [0.0, 0.3, 0.0]\ncenter_from_start = [0.0, 0.3, 0.0]\nradius = 0.05\n",
            &["obstacles[0].center", "exactly one"],
        ),
        (
            "[[obstacles]]\nshape = \"capsule\"\na_from_start = [0.0, 0.3, 0.0]\nb_from_start = [0.0, 0.3, 0.0]\nradius = 0.05\n",
            &["obstacles[0].b", "equals `a`"],
        ),
        (
            "[[obstacles]]\nshape = \"capsule\"\na_from_start = [0.0, 0.3, 0.0]\nb_from_start = [0.1, 0.3, 0.0]\nradius = 0.0\n",
            &["obstacles[0].radius", "0"],
        ),
        (
            "[[obstacles]]\nshape = \"box\"\ncenter_from_start = [0.0, 0.3, 0.0]\nhalf_extents = [0.1, 0.0, 0.1]\n",
            &["obstacles[0].half_extents", "[0.1, 0.0, 0.1]"],
        ),
        (
            "[[obstacles]]\nshape = \"box\"\ncenter_from_start = [0.0, 0.3, 0.0]\nhalf_extents = [0.1, 0.1, 0.1]\nradius = 0.05\n",
            &["obstacles[0].radius", "does not apply to a box"],
        ),
        (
            "[[obstacles]]\nshape = \"plane\"\npoint_from_start = [0.0, 0.0, -0.1]\nnormal = [0.0, 0.0, 0.0]\n",
            &["obstacles[0].normal", "[0.0, 0.0, 0.0]"],
        ),
        (
            "[[obstacles]]\nshape = \"plane\"\npoint_from_start = [0.0, 0.0, -0.1]\n",
            &["obstacles[0].normal", "needs"],
        ),
        (
            "[[obstacles]]\nshape = \"plane\"\npoint_from_start = [0.0, 0.0, -0.1]\nnormal = [0.0, 0.0, 1.0]\nvelocity = [0.1, nan, 0.0]\n",
            &["obstacles[0].velocity"],
        ),
    ];
    for (toml, want) in cases {
        let e = error_of(toml);
        for w in *want {
            assert!(e.contains(w), "{toml}\n→ {e}\n(missing {w:?})");
        }
        assert!(e.contains("cell.toml"), "the file is named: {e}");
    }
}

#[test]
fn a_start_inside_any_shape_is_refused() {
    for (toml, field) in [
        (
            "[[obstacles]]\nshape = \"sphere\"\ncenter_from_start = [0.0, 0.0, 0.01]\nradius = 0.05\n",
            "obstacles[0].center",
        ),
        (
            "[[obstacles]]\nshape = \"capsule\"\na_from_start = [-0.1, 0.0, 0.0]\nb_from_start = [0.1, 0.0, 0.0]\nradius = 0.02\n",
            "obstacles[0].a",
        ),
        (
            "[[obstacles]]\nshape = \"box\"\ncenter_from_start = [0.0, 0.0, 0.05]\nhalf_extents = [0.1, 0.1, 0.1]\n",
            "obstacles[0].center",
        ),
        (
            "[[obstacles]]\nshape = \"plane\"\npoint_from_start = [0.0, 0.0, 0.1]\nnormal = [0.0, 0.0, 1.0]\n",
            "obstacles[0].point",
        ),
    ] {
        let e = error_of(toml);
        assert!(
            e.contains(field) && e.contains("contains the start pose"),
            "{toml}\n→ {e}"
        );
        // With allow_unsafe_start the same file loads (to test recovery).
        let text = egg_with(toml).replacen("name = ", "allow_unsafe_start = true\nname = ", 1);
        Scenario::from_str(&text, "cell.toml", None).expect("loads with allow_unsafe_start");
    }
}

/// `radius` and its former name `safety_distance` are the same field; a plane's normal is
/// normalised on load.
#[test]
fn radius_is_the_former_safety_distance_and_normals_are_normalised() {
    let a = Scenario::from_str(EGG_TOML, "egg.toml", None).unwrap();
    let b = Scenario::from_str(
        &egg_with("[[obstacles]]\nshape = \"sphere\"\ncenter_from_start = [-0.1, 0.2, 0.05]\nradius = 0.05\n"),
        "egg.toml",
        None,
    )
    .unwrap();
    assert_eq!(a.obstacles, b.obstacles);
    let p = Scenario::from_str(
        &egg_with("[[obstacles]]\nshape = \"plane\"\npoint_from_start = [0.0, 0.0, -0.1]\nnormal = [0.0, 0.0, 4.0]\n"),
        "t.toml",
        None,
    )
    .unwrap();
    let Obstacle::Plane(pl) = p.obstacles[0] else {
        panic!("a plane")
    };
    assert_eq!(pl.normal, [0.0, 0.0, 1.0]);
}

/// The closed-loop checks of a run: no step faulted, and the tool, by forward kinematics of
/// the logged `q`, was outside every obstacle (where it was at that step) within
/// `SAFE_TOLERANCE_M`. Returns the closest approach per obstacle (m) and the number of
/// constrained steps.
fn kept_out(name: &str, sc: &Scenario, r: &RunResult) -> (Vec<f64>, usize) {
    assert!(r.plant_failure.is_none(), "{name}: plant failure");
    let m = &sc.arm.six().expect("six joints").model;
    let mut d = Data::new(m);
    let mut closest = vec![f64::INFINITY; sc.obstacles.len()];
    let mut active = 0;
    for s in &r.samples {
        let t = s.record.time;
        assert!(
            !matches!(s.record.status, StepStatus::Fault(_)),
            "{name}: {} at t = {t}",
            s.record.status
        );
        if s.record.status == StepStatus::Constrained {
            active += 1;
        }
        forward_kinematics(m, &mut d, &joint_vec::<6>(&s.q));
        let rho: Vector3<f64> = d.o_t_ee.translation.vector;
        for (i, c) in closest.iter_mut().enumerate() {
            let phi = signed_distance(&sc.obstacle_at(i, t), &rho).phi;
            *c = c.min(phi);
            assert!(
                phi >= -SAFE_TOLERANCE_M,
                "{name}: {:.2} mm inside obstacle {i} at t = {t}",
                -phi * 1e3
            );
        }
    }
    (closest, active)
}

/// The egg experiment with the egg replaced by each shape: the operator pushes toward it
/// (`target = { obstacle = 0 }`, 80 N through a 400 N/m spring). No step faults, the barrier
/// row is active, and the tool's signed distance to the shape, by forward kinematics of the
/// logged `q`, stays above −1 mm (`SAFE_TOLERANCE_M`, the one definition of safe).
#[test]
fn every_shape_keeps_the_pushed_tool_out() {
    for (name, toml) in [
        (
            "box",
            "[[obstacles]]\nshape = \"box\"\ncenter_from_start = [-0.1, 0.2, 0.05]\nhalf_extents = [0.05, 0.04, 0.06]\nrotation = [0.3, 0.2, 0.5]\n",
        ),
        (
            "capsule",
            "[[obstacles]]\nshape = \"capsule\"\na_from_start = [-0.2, 0.2, 0.05]\nb_from_start = [0.0, 0.2, 0.1]\nradius = 0.04\n",
        ),
        (
            "table",
            "[[obstacles]]\nshape = \"plane\"\npoint_from_start = [0.0, 0.0, -0.08]\nnormal = [0.0, 0.0, 1.0]\n",
        ),
    ] {
        let (sc, r) = egg_edited_run(&[(EGG_OBSTACLE, toml)], name);
        let (closest, active) = kept_out(name, &sc, &r);
        let closest = closest[0];
        println!("{name}: closest {:+.2} mm, {active} constrained steps", closest * 1e3);
        assert!(active > 100, "{name}: the barrier was active on {active} steps only");
        // The push brought the tool near: the barrier, not the distance, kept it out.
        assert!(closest < 0.03, "{name}: never closer than {:.1} mm", closest * 1e3);
    }
}

/// `scenarios/cell.toml` with the tool as the only protected body: five obstacles of all four
/// shapes; the reference runs into the pole while the operator pushes toward the egg. Every
/// obstacle is kept out (from the logged `q`), no step faults, the run is passive, and the
/// pole's and the egg's rows were both active (the tool came within 30 mm of each). The cell
/// with its protected spheres: `tests/protect.rs`.
#[test]
fn the_cell_keeps_every_obstacle_out() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/cell.toml");
    let text = std::fs::read_to_string(path).unwrap();
    // Cut the [[robot.protect]] tables (they run up to the [controller] table).
    let (a, b) = (
        text.find("[[robot.protect]]")
            .expect("the cell protects spheres"),
        text.find("[controller]").unwrap(),
    );
    let tool_only = format!("{}{}", &text[..a], &text[b..]);
    let sc = Scenario::from_str(&tool_only, "cell.toml (tool only)", None).unwrap();
    assert!(sc.file.robot.protect.is_empty());
    assert_eq!(sc.obstacles.len(), 5);
    let r = run_untimed(&sc);
    let (closest, _) = kept_out("cell", &sc, &r);
    println!(
        "closest per obstacle (mm): {:?}",
        closest
            .iter()
            .map(|c| (c * 1e3).round())
            .collect::<Vec<_>>()
    );
    assert!(closest[0] < 0.03 && closest[4] < 0.03, "{closest:?}");
    let verdict =
        safeteach_sim::summary::passivity(&r.samples, sc.file.controller.tank.lower_bound);
    assert!(verdict.value, "{}", verdict.reason);
}

/// A moving obstacle from the scenario file: the egg (`velocity`) slides at 3 cm/s onto the
/// reference's path while the operator pulls the tool toward where it started. Checked at every
/// step against where the egg was then: no fault, the tool outside within 1 mm, the row active.
#[test]
fn a_moving_egg_from_the_scenario_file_is_kept_out() {
    let toml = "[[obstacles]]\nshape = \"sphere\"\ncenter_from_start = [-0.1, 0.2, 0.05]\nradius = 0.05\nvelocity = [0.03, 0.0, 0.0]\n";
    let (sc, r) = egg_edited_run(&[(EGG_OBSTACLE, toml)], "moving-egg");
    assert_eq!(sc.obstacle_velocities[0], Vector3::new(0.03, 0.0, 0.0));
    let (closest, active) = kept_out("moving egg", &sc, &r);
    let closest = closest[0];
    println!(
        "moving egg: closest {:+.2} mm, {active} constrained steps",
        closest * 1e3
    );
    assert!(
        active > 100 && closest < 0.03,
        "{active} steps, {closest} m"
    );
}
