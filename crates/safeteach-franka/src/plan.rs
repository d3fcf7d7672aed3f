//! A scenario for a 7-DoF Franka: the robot model, the controller settings, `q0` if the file
//! gives one, and, once the start pose is read from the robot, the obstacles and the reference
//! anchored at it (`*_from_start` obstacles and trajectory offsets are relative to the tool's
//! pose at the start, as in `simulate`).
//!
//! The file is the same TOML as `simulate`'s; its `[operator]`, `[sensors]`, `[plant]` and
//! `[sweep]` tables describe the simulation and are ignored here (the robot has a real operator,
//! real sensors and a real plant).

use crate::error::TeachError;
use nalgebra::{UnitQuaternion, Vector3};
use safeteach::Obstacle;
use safeteach_dynamics::{forward_kinematics, Data, JointVec, Model};
use safeteach_sim::scenario::{load_chain, resolve_obstacle, ScenarioError, ScenarioFile};
use safeteach_sim::trajectory::{Trajectory, Waypoint};
use std::path::Path;

/// The reflected rotor inertia given to every joint of the controller's model (kg m²): the value
/// of MuJoCo Menagerie's Panda and FR3 models (`dof_armature`), and of the franka-sim model the
/// loopback tests build. URDF inertias describe the links only; without the rotor, joint 7's
/// inertia (1.2e-4 kg m² at the FR3's flange) makes the rotational damping unstable at 1 ms
/// (docs/math.md, "Rotor inertia").
pub const FRANKA_ARMATURE: f64 = 0.1;

/// A scenario file read for the robot (not yet anchored at a start pose).
#[derive(Clone, Debug)]
pub struct TeachScenario {
    /// The parsed file.
    pub file: ScenarioFile,
    /// How the file is named in messages.
    pub source: String,
    /// The controller's model of the arm.
    pub model: Model<7>,
    /// `robot.q0` when the file gives it (rad).
    pub q0: Option<JointVec<7>>,
}

/// The obstacles and the reference anchored at the tool's start pose.
#[derive(Clone, Debug)]
pub struct Anchored {
    /// Tool position at the start (m, base frame).
    pub start_position: Vector3<f64>,
    /// Tool orientation at the start.
    pub start_orientation: UnitQuaternion<f64>,
    /// The obstacles (as given at t = 0).
    pub obstacles: Vec<Obstacle>,
    /// Each obstacle's velocity (m/s).
    pub obstacle_velocities: Vec<Vector3<f64>>,
    /// The reference.
    pub trajectory: Trajectory,
}

fn invalid(file: &str, field: &str, reason: String) -> TeachError {
    TeachError::Scenario(ScenarioError::Invalid {
        file: file.into(),
        field: field.into(),
        reason,
    })
}

/// The 7-DoF model named by `robot.model`, as `simulate` loads it
/// ([`safeteach_sim::scenario::load_chain`]): `fr3` (the built-in FR3 with the Franka Hand, tool
/// `hand_tcp`), `fr3_nohand` (the same arm without the hand, tool the flange `link8`), `panda7`
/// (the built-in Panda with the hand), or a URDF path relative to `base` (with `robot.tool`);
/// `robot.tool` names another tool frame. Every joint gets `robot.armature` when the file gives
/// it (one value or seven, kg m²), else [`FRANKA_ARMATURE`].
pub fn load_model(
    file: &ScenarioFile,
    source: &str,
    base: Option<&Path>,
    armature_given: bool,
) -> Result<Model<7>, TeachError> {
    let r = &file.robot;
    if !r.lock.is_empty() {
        return Err(invalid(
            source,
            "robot.lock",
            "the robot moves all 7 joints: no joint can be locked".into(),
        ));
    }
    if r.model == "panda6" {
        return Err(invalid(
            source,
            "robot.model",
            "`panda6` locks joint 7, which a Franka robot moves: use `panda7`, `fr3` or \
             `fr3_nohand`"
                .into(),
        ));
    }
    let armature = if armature_given {
        let a = &r.armature;
        let v = match a.len() {
            1 => JointVec::<7>::repeat(a[0]),
            7 => JointVec::<7>::from_column_slice(a),
            _ => JointVec::<7>::repeat(f64::NAN),
        };
        if !v.iter().all(|x| x.is_finite() && *x >= 0.0) {
            return Err(invalid(
                source,
                "robot.armature",
                format!("needs one value or 7, finite and ≥ 0 (kg m²), got {a:?}"),
            ));
        }
        v
    } else {
        JointVec::<7>::repeat(FRANKA_ARMATURE)
    };
    let chain = load_chain(r, source, base)?;
    Model::<7>::from_chain(&chain)
        .and_then(|m| m.with_armature(armature))
        .map_err(|e| invalid(source, "robot.model", e.to_string()))
}

impl TeachScenario {
    /// Reads a scenario file.
    pub fn from_path(path: &Path) -> Result<Self, TeachError> {
        let text = safeteach_sim::scenario::Scenario::read_text(path)?;
        Self::from_str(&text, &path.display().to_string(), path.parent())
    }

    /// Parses scenario text; `base` resolves a relative URDF path.
    pub fn from_str(text: &str, source: &str, base: Option<&Path>) -> Result<Self, TeachError> {
        let parse = |message: String| {
            TeachError::Scenario(ScenarioError::Parse {
                file: source.into(),
                message,
            })
        };
        let file: ScenarioFile =
            toml::from_str(text).map_err(|e| parse(e.to_string().trim_end().to_string()))?;
        // `robot.q0` has a default in the file's type; here only a q0 the file gives counts.
        let raw: toml::Table = toml::from_str(text).map_err(|e| parse(e.to_string()))?;
        let given = |key: &str| {
            raw.get("robot")
                .and_then(|r| r.as_table())
                .is_some_and(|r| r.contains_key(key))
        };
        let q0_given = given("q0");
        if !(file.duration.is_finite() && file.duration > 0.0 && file.duration <= 3600.0) {
            return Err(invalid(
                source,
                "duration",
                format!("must be in (0, 3600] s, got {}", file.duration),
            ));
        }
        file.controller
            .validate()
            .map_err(|e| invalid(source, "controller", e.to_string()))?;
        let model = load_model(&file, source, base, given("armature"))?;
        let q0 = if q0_given {
            let q = &file.robot.q0;
            if q.len() != 7 || !q.iter().all(|x| x.is_finite()) {
                return Err(invalid(
                    source,
                    "robot.q0",
                    format!("needs 7 finite values (rad), got {q:?}"),
                ));
            }
            let q0 = JointVec::<7>::from_column_slice(q);
            if !model.within_limits(&q0, 0.0) {
                return Err(invalid(
                    source,
                    "robot.q0",
                    format!(
                        "{q:?} is outside the joint limits [{:?}, {:?}]",
                        model.limits().lower.as_slice(),
                        model.limits().upper.as_slice()
                    ),
                ));
            }
            Some(q0)
        } else {
            None
        };
        Ok(Self {
            file,
            source: source.into(),
            model,
            q0,
        })
    }

    /// The tool pose of the model at `q`.
    pub fn tool_pose(&self, q: &JointVec<7>) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let mut data = Data::new(&self.model);
        forward_kinematics(&self.model, &mut data, q);
        (
            data.o_t_ee.translation.vector,
            UnitQuaternion::from_rotation_matrix(&data.o_t_ee.rotation),
        )
    }

    /// The obstacles and the reference anchored at the tool pose at `q_start` (the robot's `q`
    /// read at the start). Refuses a start pose inside an obstacle unless the file allows it.
    pub fn anchor(&self, q_start: &JointVec<7>) -> Result<Anchored, TeachError> {
        let src = &self.source;
        let (start_position, start_orientation) = self.tool_pose(q_start);
        let mut obstacles = Vec::new();
        let mut obstacle_velocities = Vec::new();
        for (i, o) in self.file.obstacles.iter().enumerate() {
            let ob = resolve_obstacle(src, i, o, &start_position)?;
            let v = o.velocity.unwrap_or([0.0; 3]);
            if !v.iter().all(|x| x.is_finite()) {
                return Err(invalid(
                    src,
                    &format!("obstacles[{i}].velocity"),
                    format!("must be finite, got {v:?}"),
                ));
            }
            let phi = safeteach::barrier::shape::signed_distance(&ob, &start_position).phi;
            if phi <= 0.0 && !self.file.allow_unsafe_start {
                return Err(invalid(
                    src,
                    &format!("obstacles[{i}]"),
                    format!(
                        "the obstacle contains the tool's start position (signed distance \
                         {phi:.4} m); set allow_unsafe_start = true to test recovery"
                    ),
                ));
            }
            obstacles.push(ob);
            obstacle_velocities.push(Vector3::from(v));
        }
        let mut waypoints = vec![Waypoint {
            time: 0.0,
            position: start_position,
            orientation: start_orientation,
        }];
        for (i, w) in self.file.trajectory.waypoints.iter().enumerate() {
            let field = format!("trajectory.waypoints[{i}]");
            let last = waypoints.last().map_or(f64::NEG_INFINITY, |p| p.time);
            let finite = w.offset.iter().chain(&w.rotation).all(|x| x.is_finite());
            if !finite || !(w.time.is_finite() && (w.time > last || (i == 0 && w.time == 0.0))) {
                return Err(invalid(
                    src,
                    &field,
                    format!(
                        "needs finite offset and rotation and times ≥ 0, strictly increasing; \
                         got time {} after {last}",
                        w.time
                    ),
                ));
            }
            let p = Waypoint {
                time: w.time,
                position: start_position + Vector3::from(w.offset),
                orientation: UnitQuaternion::from_scaled_axis(Vector3::from(w.rotation))
                    * start_orientation,
            };
            if w.time == 0.0 {
                waypoints[0] = p;
            } else {
                waypoints.push(p);
            }
        }
        Ok(Anchored {
            start_position,
            start_orientation,
            obstacles,
            obstacle_velocities,
            trajectory: Trajectory::new(waypoints),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FR3: &str = r#"
name = "through"
duration = 3.0
[robot]
model = "fr3"
[[obstacles]]
shape = "sphere"
center_from_start = [0.0, 0.15, 0.0]
radius = 0.05
[[trajectory.waypoints]]
time = 2.0
offset = [0.0, 0.3, 0.0]
"#;

    #[test]
    fn fr3_without_q0_anchors_at_the_start_pose() {
        let sc = TeachScenario::from_str(FR3, "t.toml", None).unwrap();
        assert!(sc.q0.is_none());
        assert_eq!(sc.model.joint_names().len(), 7);
        let q = JointVec::<7>::from([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785]);
        let a = sc.anchor(&q).unwrap();
        let (p, _) = sc.tool_pose(&q);
        assert_eq!(a.start_position, p);
        match a.obstacles[0] {
            Obstacle::Sphere(s) => {
                assert_eq!(Vector3::from(s.center), p + Vector3::new(0.0, 0.15, 0.0))
            }
            _ => panic!("a sphere"),
        }
        assert_eq!(
            a.trajectory.at(2.0).position,
            p + Vector3::new(0.0, 0.3, 0.0)
        );
        assert_eq!(a.trajectory.at(0.0).position, p);
    }

    /// `fr3_nohand` is franka-rs's FR3 URDF (the model the robot and franka-sim serve): the
    /// built-in file without the hand loads to the same chain, term for term.
    #[test]
    fn fr3_nohand_is_the_urdf_franka_rs_bundles() {
        use safeteach_dynamics::{gravity, mass_matrix, LoadOptions};
        let sc = TeachScenario::from_str(
            &FR3.replace(
                "model = \"fr3\"",
                "model = \"fr3_nohand\"\narmature = [0.0]",
            ),
            "t.toml",
            None,
        )
        .unwrap();
        let franka_rs = Model::<7>::from_urdf_str(
            franka::model::FR3_URDF,
            "fr3.urdf (franka-rs)",
            &LoadOptions::tool("link8"),
            &[],
        )
        .unwrap();
        assert_eq!(sc.model.joint_names(), franka_rs.joint_names());
        for q in [
            [0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785],
            [0.3, -0.5, 0.4, -2.0, -0.6, 2.2, -1.0],
        ] {
            let q = JointVec::<7>::from(q);
            let (mut a, mut b) = (Data::new(&sc.model), Data::new(&franka_rs));
            for (m, d) in [(&sc.model, &mut a), (&franka_rs, &mut b)] {
                forward_kinematics(m, d, &q);
                mass_matrix(m, d);
                gravity(m, d);
            }
            assert_eq!(a.o_t_ee, b.o_t_ee);
            assert_eq!(a.mass, b.mass);
            assert_eq!(a.gravity, b.gravity);
        }
        // `fr3` is the same arm with the hand: 0.73 kg more, the tool 0.1034 m beyond the flange.
        let with_hand = TeachScenario::from_str(FR3, "t.toml", None).unwrap();
        let q = JointVec::<7>::from([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785]);
        let (p_hand, _) = with_hand.tool_pose(&q);
        let (p_flange, _) = sc.tool_pose(&q);
        assert!(((p_hand - p_flange).norm() - 0.1034).abs() < 1e-12);
    }

    #[test]
    fn bad_inputs_name_the_field() {
        let e = TeachScenario::from_str(
            &FR3.replace("model = \"fr3\"", "model = \"fr3\"\nq0 = [0.0, 1.0]"),
            "t.toml",
            None,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("t.toml") && e.contains("robot.q0") && e.contains("[0.0, 1.0]"),
            "{e}"
        );
        let e = TeachScenario::from_str(&FR3.replace("fr3", "panda6"), "t.toml", None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("robot.model") && e.contains("panda6"), "{e}");
        let e = TeachScenario::from_str(
            &FR3.replace("radius = 0.05", "radius = 0.3"),
            "t.toml",
            None,
        )
        .unwrap()
        .anchor(&JointVec::<7>::from([
            0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785,
        ]))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("obstacles[0]") && e.contains("start position"),
            "{e}"
        );
    }
}
