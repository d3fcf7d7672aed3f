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
use safeteach_dynamics::{
    forward_kinematics, panda, Data, InertiaPolicy, JointVec, LoadOptions, Model,
};
use safeteach_sim::scenario::{resolve_obstacle, ScenarioError, ScenarioFile};
use safeteach_sim::trajectory::{Trajectory, Waypoint};
use std::path::Path;

/// The tool frame of the built-in `fr3` (the flange, `link8`, of the hand-less FR3 URDF).
pub const FR3_TOOL_FRAME: &str = "link8";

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

/// The 7-DoF model named by `robot.model` (with [`FRANKA_ARMATURE`] on every joint): `fr3` (the FR3 URDF that franka-rs bundles, tool
/// `link8` unless `robot.tool` names another frame), `panda7` (the built-in Panda with the hand),
/// or a URDF path relative to `base` (with `robot.tool`).
pub fn load_model(
    file: &ScenarioFile,
    source: &str,
    base: Option<&Path>,
) -> Result<Model<7>, TeachError> {
    let r = &file.robot;
    if !r.lock.is_empty() {
        return Err(invalid(
            source,
            "robot.lock",
            "the robot moves all 7 joints: no joint can be locked".into(),
        ));
    }
    let policy = match r.inertia.as_str() {
        "physical" => InertiaPolicy::Physical,
        "base-parameters" => InertiaPolicy::BaseParameters,
        other => {
            return Err(invalid(
                source,
                "robot.inertia",
                format!("`{other}`: expected `physical` or `base-parameters`"),
            ))
        }
    };
    let model = match r.model.as_str() {
        "fr3" => Model::from_urdf_str(
            franka::model::FR3_URDF,
            "fr3.urdf (franka-rs)",
            &LoadOptions {
                inertia_policy: policy,
                ..LoadOptions::tool(r.tool.as_deref().unwrap_or(FR3_TOOL_FRAME))
            },
            &[],
        ),
        "panda7" => Model::from_urdf_str(
            panda::PANDA_URDF,
            "models/panda/panda.urdf",
            &LoadOptions {
                tool_frame: r.tool.clone().unwrap_or(panda::TOOL_FRAME.into()),
                ..panda::load_options()
            },
            &[],
        ),
        "panda6" => {
            return Err(invalid(
                source,
                "robot.model",
                "`panda6` locks joint 7, which a Franka robot moves: use `panda7` or `fr3`".into(),
            ))
        }
        path => {
            let p = base.map_or_else(|| Path::new(path).to_path_buf(), |b| b.join(path));
            let Some(tool) = r.tool.as_deref() else {
                return Err(invalid(
                    source,
                    "robot.tool",
                    format!("a URDF robot ({path}) needs its tool frame"),
                ));
            };
            Model::from_urdf_file(
                &p,
                &LoadOptions {
                    inertia_policy: policy,
                    ..LoadOptions::tool(tool)
                },
                &[],
            )
        }
    };
    model
        .and_then(|m| m.with_armature(JointVec::<7>::repeat(FRANKA_ARMATURE)))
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
        let q0_given = raw
            .get("robot")
            .and_then(|r| r.as_table())
            .is_some_and(|r| r.contains_key("q0"));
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
        let model = load_model(&file, source, base)?;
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
