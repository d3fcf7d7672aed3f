//! Scenario files (TOML): robot, controller settings, obstacles, reference trajectory, operator,
//! sensors, plant perturbation, duration, seed. Defaults are the paper's experiment; unknown keys
//! are errors; every error names the file and the field (or TOML's line and column).

use crate::operator::{ForceProfile, Hand, Operator};
use crate::sensors::{SensorSettings, MAX_DELAY};
use crate::trajectory::{Trajectory, Waypoint};
use nalgebra::{UnitQuaternion, Vector3};
use safeteach::barrier::shape::signed_distance;
use safeteach::{
    Capsule, ControllerError, Cuboid, Obstacle, Plane, ProtectedSphere, Settings, Sphere,
};
use safeteach_dynamics::{
    forward_kinematics, fr3, panda, Body, Chain, Data, InertiaPolicy, JointVec, LoadOptions, Model,
};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The built-in default scenario: the paper's egg experiment.
pub const EGG_TOML: &str = include_str!("../../../scenarios/egg.toml");

/// How the built-in egg experiment ([`EGG_TOML`]) is named in errors and outputs.
pub const EGG_SOURCE: &str = "scenarios/egg.toml (built-in)";

/// What can be wrong with a scenario.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario {file}: {reason}")]
    Io {
        /// File.
        file: String,
        /// Reason.
        reason: String,
    },
    /// TOML syntax, unknown key or wrong type (the message has line and column).
    #[error("scenario {file}: {message}")]
    Parse {
        /// File.
        file: String,
        /// Parser message.
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("scenario {file}: `{field}`: {reason}")]
    Invalid {
        /// File.
        file: String,
        /// Field path.
        field: String,
        /// Reason.
        reason: String,
    },
}

/// `[robot]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotSpec {
    /// `panda6`, `panda7`, `fr3` (the FR3 with the Franka Hand), `fr3_nohand` (the FR3 up to
    /// its flange) or a URDF path (relative to the scenario file).
    pub model: String,
    /// Tool frame (default for the built-in robots: the hand's TCP, the flange for `fr3_nohand`).
    pub tool: Option<String>,
    /// Joints to lock, with values (rad).
    pub lock: BTreeMap<String, f64>,
    /// `physical` or `base-parameters` (for a URDF path).
    pub inertia: String,
    /// Start configuration (rad), one per joint of the arm (6 or 7).
    pub q0: Vec<f64>,
    /// Reflected rotor inertia of each joint (kg m², one value or one per joint), added to the
    /// mass matrix of the controller's model and of the plant (`Model::with_armature`).
    /// Default 0 (the URDF's links only).
    #[serde(skip_serializing_if = "is_zero_list")]
    pub armature: Vec<f64>,
    /// `[[robot.protect]]`: spheres on the arm's links that every obstacle must keep clear of,
    /// besides the tool point (which is always protected). Default: none (the tool alone, as in
    /// the paper). A recommended set for the Panda and the FR3: `scenarios/protect/`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub protect: Vec<ProtectedSphere>,
}

fn is_zero_list(v: &[f64]) -> bool {
    v.iter().all(|x| *x == 0.0)
}

impl Default for RobotSpec {
    fn default() -> Self {
        use std::f64::consts::PI;
        Self {
            model: "panda6".into(),
            tool: None,
            lock: BTreeMap::new(),
            inertia: "physical".into(),
            q0: vec![0.0, -PI / 4.0, 0.0, -3.0 * PI / 4.0, 0.0, PI / 2.0],
            armature: vec![0.0],
            protect: Vec::new(),
        }
    }
}

/// `[[obstacles]]`: one forbidden region. Positions are in the base frame, or relative to the
/// tool's start position with the `_from_start` names (base axes); give exactly one of each pair.
///
/// | `shape` | fields |
/// |---|---|
/// | `sphere` | `center` \| `center_from_start`, `radius` (`D_s` (25); `safety_distance` is its former name) |
/// | `capsule` | `a` \| `a_from_start`, `b` \| `b_from_start`, `radius` |
/// | `box` | `center` \| `center_from_start`, `half_extents`, `rotation = [roll, pitch, yaw]` (rad, `R = Rz·Ry·Rx`, default 0) |
/// | `plane` | `point` \| `point_from_start`, `normal` (towards the free side; normalised on load) |
///
/// Any shape may have `velocity = [vx, vy, vz]` (m/s): it translates at that velocity from
/// t = 0 (its position fields give it at t = 0).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// `sphere`, `capsule`, `box` or `plane`.
    pub shape: String,
    /// Centre of a sphere or a box (m, base frame).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center: Option<[f64; 3]>,
    /// Centre relative to the tool's start position (m, base axes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center_from_start: Option<[f64; 3]>,
    /// Radius of a sphere (its `D_s = r_rb + r_o` (25)) or a capsule (m).
    #[serde(
        default,
        alias = "safety_distance",
        skip_serializing_if = "Option::is_none"
    )]
    pub radius: Option<f64>,
    /// One end of a capsule's axis (m, base frame).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a: Option<[f64; 3]>,
    /// `a` relative to the tool's start position.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_from_start: Option<[f64; 3]>,
    /// The other end of a capsule's axis (m, base frame).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b: Option<[f64; 3]>,
    /// `b` relative to the tool's start position.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b_from_start: Option<[f64; 3]>,
    /// Half the edge lengths of a box along its own axes (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_extents: Option<[f64; 3]>,
    /// A box's `[roll, pitch, yaw]` (rad): `R = Rz(yaw)·Ry(pitch)·Rx(roll)` maps its axes to the
    /// base frame. Default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation: Option<[f64; 3]>,
    /// A point on a plane (m, base frame).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point: Option<[f64; 3]>,
    /// `point` relative to the tool's start position.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point_from_start: Option<[f64; 3]>,
    /// A plane's normal, towards the free side (any length > 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal: Option<[f64; 3]>,
    /// Any shape: translates at this constant velocity (m/s, base frame) from t = 0, and the
    /// controller is told its pose and velocity every period (`Controller::set_obstacle`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<[f64; 3]>,
}

impl ObstacleSpec {
    /// Every position of the spec that a sweep's `obstacle_offset` moves (centre, axis ends,
    /// the plane's point), whichever of the pair is given.
    pub fn positions_mut(&mut self) -> impl Iterator<Item = &mut [f64; 3]> {
        [
            &mut self.center,
            &mut self.center_from_start,
            &mut self.a,
            &mut self.a_from_start,
            &mut self.b,
            &mut self.b_from_start,
            &mut self.point,
            &mut self.point_from_start,
        ]
        .into_iter()
        .filter_map(|p| p.as_mut())
    }
}

/// A waypoint relative to the start pose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointSpec {
    /// Time (s).
    pub time: f64,
    /// Position offset from the start position (m, base axes).
    #[serde(default)]
    pub offset: [f64; 3],
    /// Rotation vector applied to the start orientation (rad, base axes).
    #[serde(default)]
    pub rotation: [f64; 3],
}

/// `[trajectory]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrajectorySpec {
    /// Waypoints (the start pose at t = 0 is implied if absent).
    pub waypoints: Vec<WaypointSpec>,
}

/// The hand's target.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TargetSpec {
    /// Pull toward this obstacle's centre.
    pub obstacle: Option<usize>,
    /// Or toward the start position plus this offset (m).
    pub from_start: Option<[f64; 3]>,
    /// Added offset (m).
    pub offset: [f64; 3],
    /// Target velocity after grasp (m/s).
    pub velocity: [f64; 3],
}

/// `[operator.hand]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HandSpec {
    /// N/m.
    pub stiffness: f64,
    /// N s/m.
    pub damping: f64,
    /// N.
    pub force_limit: f64,
    /// s.
    pub grasp: f64,
    /// s.
    pub release: f64,
    /// s.
    pub ramp: f64,
    /// Target.
    pub target: TargetSpec,
}

impl Default for HandSpec {
    fn default() -> Self {
        Self {
            stiffness: 400.0,
            damping: 20.0,
            force_limit: 80.0,
            grasp: 2.0,
            release: 4.0,
            ramp: 0.2,
            target: TargetSpec {
                obstacle: Some(0),
                ..Default::default()
            },
        }
    }
}

/// `[operator]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OperatorSpec {
    /// The hand.
    pub hand: Option<HandSpec>,
    /// Force profiles.
    pub forces: Vec<ForceProfile>,
}

/// A payload added to the plant's last body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadSpec {
    /// kg.
    pub mass: f64,
    /// Centre of mass in the tool frame (m).
    #[serde(default)]
    pub com: [f64; 3],
}

/// `[plant]`: the simulated robot, possibly different from the controller's model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlantSpec {
    /// RK4 sub-steps per control period. One step of 1 ms is accurate here: the fastest closed-loop
    /// motion (K' ≈ 4000 N/m on ≈ 1 kg) has ω h ≈ 0.06, and the energy of the free arm drifts by
    /// 2.5e-4 J in 10 s (`tests/plant.rs`); raise it for stiffer scenarios.
    pub substeps: usize,
    /// Viscous joint friction (Nm s/rad): one value for all joints or one per joint.
    pub joint_friction: Vec<f64>,
    /// Scale of each body's mass and inertia (one value, or one per joint).
    pub mass_scale: Vec<f64>,
    /// Payload on the last body.
    pub payload: Option<PayloadSpec>,
}

impl Default for PlantSpec {
    fn default() -> Self {
        Self {
            substeps: 1,
            joint_friction: vec![0.0],
            mass_scale: vec![1.0],
            payload: None,
        }
    }
}

/// A scenario file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScenarioFile {
    /// Name.
    pub name: String,
    /// One-line description.
    pub description: String,
    /// Simulated time (s).
    pub duration: f64,
    /// Seed of every random stream (a TOML integer, or a string for seeds above 2⁶³ − 1, which
    /// TOML integers cannot hold).
    #[serde(with = "seed_format")]
    pub seed: u64,
    /// Allow a start pose inside an obstacle (to test recovery).
    pub allow_unsafe_start: bool,
    /// Robot.
    pub robot: RobotSpec,
    /// Controller settings (the paper's defaults).
    pub controller: Settings,
    /// Obstacles.
    pub obstacles: Vec<ObstacleSpec>,
    /// Reference trajectory.
    pub trajectory: TrajectorySpec,
    /// Operator.
    pub operator: OperatorSpec,
    /// Sensors.
    pub sensors: SensorSettings,
    /// Plant.
    pub plant: PlantSpec,
    /// Distributions for `safeteach sweep` (read by the sweep command).
    pub sweep: Option<toml::Table>,
}

impl Default for ScenarioFile {
    fn default() -> Self {
        Self {
            name: "unnamed".into(),
            description: String::new(),
            duration: 6.0,
            seed: 1,
            allow_unsafe_start: false,
            robot: RobotSpec::default(),
            controller: Settings::default(),
            obstacles: Vec::new(),
            trajectory: TrajectorySpec::default(),
            operator: OperatorSpec::default(),
            sensors: SensorSettings::default(),
            plant: PlantSpec::default(),
            sweep: None,
        }
    }
}

/// The arm of a scenario with its number of joints: the controller's model, the plant's model
/// (with the file's perturbations), the start configuration and the plant's joint friction.
#[derive(Clone, Debug)]
pub struct ArmParts<const N: usize> {
    /// The controller's model.
    pub model: Model<N>,
    /// The plant's model.
    pub plant_model: Model<N>,
    /// Start configuration (rad).
    pub q0: JointVec<N>,
    /// Plant joint friction (Nm s/rad).
    pub friction: JointVec<N>,
}

/// The arms the controller supports: six joints (the paper's, joint 7 locked) or seven. (One
/// scenario holds one arm: the variants' sizes differ by a joint's worth, not worth a box.)
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Arm {
    /// Six joints.
    Six(ArmParts<6>),
    /// Seven joints.
    Seven(ArmParts<7>),
}

/// Calls a generic expression on the [`ArmParts`] of an [`Arm`], whatever its size:
/// `with_arm!(&sc.arm, a => f(a))`.
#[macro_export]
macro_rules! with_arm {
    ($arm:expr, $a:ident => $body:expr) => {
        match $arm {
            $crate::scenario::Arm::Six($a) => $body,
            $crate::scenario::Arm::Seven($a) => $body,
        }
    };
}

impl Arm {
    /// Number of joints.
    pub fn dof(&self) -> usize {
        match self {
            Arm::Six(_) => 6,
            Arm::Seven(_) => 7,
        }
    }
    /// The six-joint parts, if the arm has six joints.
    pub fn six(&self) -> Option<&ArmParts<6>> {
        match self {
            Arm::Six(a) => Some(a),
            Arm::Seven(_) => None,
        }
    }
    /// The seven-joint parts, if the arm has seven joints.
    pub fn seven(&self) -> Option<&ArmParts<7>> {
        match self {
            Arm::Seven(a) => Some(a),
            Arm::Six(_) => None,
        }
    }
    /// The joint names, base to tool.
    pub fn joint_names(&self) -> &[String] {
        with_arm!(self, a => a.model.joint_names())
    }
}

/// A scenario resolved into runnable parts.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// The file as parsed.
    pub file: ScenarioFile,
    /// Where it came from.
    pub source: String,
    /// The arm (six or seven joints).
    pub arm: Arm,
    /// Tool start position (m).
    pub start_position: Vector3<f64>,
    /// Tool start orientation.
    pub start_orientation: UnitQuaternion<f64>,
    /// Obstacles, at t = 0.
    pub obstacles: Vec<Obstacle>,
    /// Each obstacle's velocity (m/s, base frame; 0 for a fixed one): obstacle `i` at time `t`
    /// is `obstacles[i].translated(&(obstacle_velocities[i] * t))`.
    pub obstacle_velocities: Vec<Vector3<f64>>,
    /// Reference trajectory.
    pub trajectory: Trajectory,
    /// Operator.
    pub operator: Operator,
    /// The names of the points kept out of the obstacles: `tool`, then each protected sphere's
    /// (its `name`, or its link's with `#k` where a link carries several).
    pub bodies: Vec<String>,
}

fn finite(file: &str, field: &str, v: &[f64]) -> Result<(), ScenarioError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(ScenarioError::Invalid {
            file: file.into(),
            field: field.into(),
            reason: format!("must be finite, got {v:?}"),
        })
    }
}

/// One `[[obstacles]]` entry as the controller's [`Obstacle`], every field checked: the error
/// names `obstacles[i].<field>` and the value.
pub fn resolve_obstacle(
    src: &str,
    i: usize,
    o: &ObstacleSpec,
    start: &Vector3<f64>,
) -> Result<Obstacle, ScenarioError> {
    let f = |n: &str| format!("obstacles[{i}].{n}");
    let inv = |field: &str, reason: String| ScenarioError::Invalid {
        file: src.into(),
        field: field.into(),
        reason,
    };
    // Which fields each shape takes; any other given field is an error.
    let given: [(&str, bool); 12] = [
        ("center", o.center.is_some()),
        ("center_from_start", o.center_from_start.is_some()),
        ("radius", o.radius.is_some()),
        ("a", o.a.is_some()),
        ("a_from_start", o.a_from_start.is_some()),
        ("b", o.b.is_some()),
        ("b_from_start", o.b_from_start.is_some()),
        ("half_extents", o.half_extents.is_some()),
        ("rotation", o.rotation.is_some()),
        ("point", o.point.is_some()),
        ("point_from_start", o.point_from_start.is_some()),
        ("normal", o.normal.is_some()),
    ];
    let takes: &[&str] = match o.shape.as_str() {
        "sphere" => &["center", "center_from_start", "radius"],
        "capsule" => &["a", "a_from_start", "b", "b_from_start", "radius"],
        "box" => &["center", "center_from_start", "half_extents", "rotation"],
        "plane" => &["point", "point_from_start", "normal"],
        other => {
            return Err(inv(
                &f("shape"),
                format!("`{other}`: expected one of sphere, capsule, box, plane"),
            ))
        }
    };
    for (name, is) in given {
        if is && !takes.contains(&name) {
            return Err(inv(
                &f(name),
                format!(
                    "does not apply to a {} (it takes {}{}, and any shape `velocity`)",
                    o.shape,
                    takes.join(", "),
                    if o.shape == "sphere" {
                        " or its former name safety_distance"
                    } else {
                        ""
                    }
                ),
            ));
        }
    }
    // A position given absolutely or relative to the start, exactly one of the two.
    let pos = |name: &str, abs: Option<[f64; 3]>, rel: Option<[f64; 3]>| {
        let p = match (abs, rel) {
            (Some(c), None) => Vector3::from(c),
            (None, Some(c)) => start + Vector3::from(c),
            _ => {
                return Err(inv(
                    &f(name),
                    format!("give exactly one of `{name}` and `{name}_from_start`"),
                ))
            }
        };
        finite(src, &f(name), p.as_slice())?;
        Ok(p)
    };
    let required = |name: &str, v: Option<f64>| {
        v.ok_or_else(|| inv(&f(name), format!("a {} needs `{name}`", o.shape)))
    };
    let ob = match o.shape.as_str() {
        "sphere" => Obstacle::Sphere(Sphere {
            center: pos("center", o.center, o.center_from_start)?.into(),
            safety_distance: required("radius", o.radius)?,
        }),
        "capsule" => Obstacle::Capsule(Capsule {
            a: pos("a", o.a, o.a_from_start)?.into(),
            b: pos("b", o.b, o.b_from_start)?.into(),
            radius: required("radius", o.radius)?,
        }),
        "box" => Obstacle::Cuboid(Cuboid {
            center: pos("center", o.center, o.center_from_start)?.into(),
            half_extents: o
                .half_extents
                .ok_or_else(|| inv(&f("half_extents"), "a box needs `half_extents`".into()))?,
            rotation: o.rotation.unwrap_or([0.0; 3]),
        }),
        _ => Obstacle::Plane(Plane {
            point: pos("point", o.point, o.point_from_start)?.into(),
            normal: o
                .normal
                .ok_or_else(|| inv(&f("normal"), "a plane needs `normal`".into()))?,
        }),
    };
    // Sizes, the capsule's length, the normal: the controller's own checks, with the field
    // named as in the file (a sphere's `safety_distance` is the file's `radius`).
    if let Err(e) = ob.validate(i) {
        return Err(match e {
            ControllerError::InvalidObstacle {
                field,
                value,
                reason,
                ..
            } => {
                let field = if field == "safety_distance" {
                    "radius"
                } else {
                    field
                };
                inv(&f(field), format!("{reason}, got {value}"))
            }
            other => inv(&f("shape"), other.to_string()),
        });
    }
    Ok(match ob {
        Obstacle::Plane(p) => Obstacle::Plane(Plane {
            normal: Vector3::from(p.normal).normalize().into(),
            ..p
        }),
        other => other,
    })
}

/// The point of an obstacle that an operator's `target = { obstacle = i }` aims at: a sphere's
/// or a box's centre, the point of a capsule's axis closest to `from`, and the foot of `from`
/// on a plane.
pub fn target_point(o: &Obstacle, from: &Vector3<f64>) -> Vector3<f64> {
    match o {
        Obstacle::Sphere(s) => Vector3::from(s.center),
        Obstacle::Cuboid(b) => Vector3::from(b.center),
        Obstacle::Capsule(c) => {
            let a = Vector3::from(c.a);
            let ab = Vector3::from(c.b) - a;
            a + ab * ((from - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
        }
        Obstacle::Plane(p) => {
            let n = Vector3::from(p.normal);
            from - n * n.dot(&(from - Vector3::from(p.point)))
        }
    }
}

fn per_joint<const N: usize>(
    file: &str,
    field: &str,
    v: &[f64],
) -> Result<JointVec<N>, ScenarioError> {
    finite(file, field, v)?;
    match v.len() {
        1 => Ok(JointVec::<N>::repeat(v[0])),
        n if n == N => Ok(JointVec::<N>::from_column_slice(v)),
        n => Err(ScenarioError::Invalid {
            file: file.into(),
            field: field.into(),
            reason: format!("needs 1 or {N} values (one per joint), got {n}"),
        }),
    }
}

/// Largest scenario file read (bytes): far above any real scenario, small enough that a device
/// or a wrong path cannot exhaust memory.
pub const MAX_FILE_BYTES: u64 = 16 << 20;
/// Most waypoints of a reference trajectory.
pub const MAX_WAYPOINTS: usize = 10_000;
/// Most force profiles of an operator.
pub const MAX_FORCE_PROFILES: usize = 1_000;

/// Reads a regular file of at most `limit` bytes as UTF-8 text.
pub fn read_bounded(path: &Path, limit: u64) -> Result<String, String> {
    use std::io::Read;
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err("not a regular file".into());
    }
    if meta.len() > limit {
        return Err(format!(
            "{} bytes, more than the {limit} a scenario may have",
            meta.len()
        ));
    }
    let mut text = String::new();
    std::fs::File::open(path)
        .map_err(|e| e.to_string())?
        .take(limit + 1)
        .read_to_string(&mut text)
        .map_err(|e| e.to_string())?;
    if text.len() as u64 > limit {
        return Err(format!("more than the {limit} bytes a scenario may have"));
    }
    Ok(text)
}

/// Every array in `raw` (the text) must have the length of the same array in `typed` (what was
/// deserialized); returns the path of the first that does not, with both lengths.
fn check_array_lengths(
    raw: &toml::Table,
    typed: &toml::Table,
    prefix: &str,
) -> Result<(), (String, usize, usize)> {
    fn walk(
        raw: &toml::Value,
        typed: &toml::Value,
        path: String,
    ) -> Result<(), (String, usize, usize)> {
        match (raw, typed) {
            (toml::Value::Array(a), toml::Value::Array(b)) => {
                if a.len() != b.len() {
                    return Err((path, a.len(), b.len()));
                }
                for (i, (x, y)) in a.iter().zip(b).enumerate() {
                    walk(x, y, format!("{path}[{i}]"))?;
                }
                Ok(())
            }
            (toml::Value::Table(a), toml::Value::Table(b)) => check_array_lengths(a, b, &path),
            _ => Ok(()),
        }
    }
    for (k, v) in raw {
        if let Some(t) = typed.get(k) {
            let path = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            walk(v, t, path)?;
        }
    }
    Ok(())
}

impl Scenario {
    /// Obstacle `i` at time `t` (s): moved by its velocity times `t`.
    pub fn obstacle_at(&self, i: usize, t: f64) -> Obstacle {
        self.obstacles[i].translated(&(self.obstacle_velocities[i] * t))
    }

    /// The built-in egg experiment.
    pub fn egg() -> Result<Self, ScenarioError> {
        Self::from_str(EGG_TOML, EGG_SOURCE, None)
    }

    /// Reads a scenario file.
    pub fn from_path(path: &Path) -> Result<Self, ScenarioError> {
        let text = Self::read_text(path)?;
        Self::from_str(&text, &path.display().to_string(), path.parent())
    }

    /// The text of a scenario file (at most [`MAX_FILE_BYTES`]).
    pub fn read_text(path: &Path) -> Result<String, ScenarioError> {
        read_bounded(path, MAX_FILE_BYTES).map_err(|reason| ScenarioError::Io {
            file: path.display().to_string(),
            reason,
        })
    }

    /// Parses and resolves scenario text; `base` resolves relative URDF paths.
    pub fn from_str(text: &str, source: &str, base: Option<&Path>) -> Result<Self, ScenarioError> {
        let parse_error = |e: toml::de::Error| ScenarioError::Parse {
            file: source.into(),
            message: e.to_string().trim_end().to_string(),
        };
        let file: ScenarioFile = toml::from_str(text).map_err(parse_error)?;
        // toml fills a fixed-size array from its first values and drops the rest without a
        // word; compare every array of the text with what was read.
        let raw: toml::Table = toml::from_str(text).map_err(parse_error)?;
        let typed = toml::Table::try_from(&file).map_err(|e| ScenarioError::Parse {
            file: source.into(),
            message: e.to_string(),
        })?;
        check_array_lengths(&raw, &typed, "").map_err(|(field, given, used)| {
            ScenarioError::Invalid {
                file: source.into(),
                field,
                reason: format!("{given} values given, {used} expected"),
            }
        })?;
        Self::resolve(file, source, base)
    }

    /// Resolves a parsed file: loads the robot, checks every value, builds the parts.
    pub fn resolve(
        file: ScenarioFile,
        source: &str,
        base: Option<&Path>,
    ) -> Result<Self, ScenarioError> {
        let src = source.to_string();
        let inv = |field: &str, reason: String| ScenarioError::Invalid {
            file: src.clone(),
            field: field.into(),
            reason,
        };
        if !(file.duration.is_finite() && file.duration > 0.0 && file.duration <= 3600.0) {
            return Err(inv(
                "duration",
                format!("must be in (0, 3600] s, got {}", file.duration),
            ));
        }
        file.controller
            .validate()
            .map_err(|e| inv("controller", e.to_string()))?;
        // Robot.
        let chain = load_chain(&file.robot, &src, base)?;
        let (arm, start_position, start_orientation, sphere_starts) = match chain.dof() {
            6 => {
                let (a, p, r, c) = arm_parts::<6>(&chain, &file, &src)?;
                (Arm::Six(a), p, r, c)
            }
            7 => {
                let (a, p, r, c) = arm_parts::<7>(&chain, &file, &src)?;
                (Arm::Seven(a), p, r, c)
            }
            n => {
                return Err(inv(
                    "robot.model",
                    format!(
                        "the arm has {n} joints; the controller takes 6 or 7: lock joints \
                         with robot.lock"
                    ),
                ))
            }
        };
        // Obstacles.
        if file.obstacles.len() > safeteach::MAX_OBSTACLES {
            return Err(inv(
                "obstacles",
                format!(
                    "{} obstacles, at most {}",
                    file.obstacles.len(),
                    safeteach::MAX_OBSTACLES
                ),
            ));
        }
        let mut obstacles = Vec::new();
        let mut obstacle_velocities = Vec::new();
        for (i, o) in file.obstacles.iter().enumerate() {
            let ob = resolve_obstacle(&src, i, o, &start_position)?;
            let vel = o.velocity.unwrap_or([0.0; 3]);
            finite(&src, &format!("obstacles[{i}].velocity"), &vel)?;
            obstacle_velocities.push(Vector3::from(vel));
            let sd = signed_distance(&ob, &start_position);
            if sd.phi <= 0.0 && !file.allow_unsafe_start {
                let what = match ob {
                    Obstacle::Sphere(s) => format!(
                        "tool {:.4} m from its centre, D_s = {} m",
                        sd.distance, s.safety_distance
                    ),
                    _ => format!("signed distance {:.4} m", sd.phi),
                };
                let field = match ob {
                    Obstacle::Sphere(_) | Obstacle::Cuboid(_) => "center",
                    Obstacle::Capsule(_) => "a",
                    Obstacle::Plane(_) => "point",
                };
                return Err(inv(&format!("obstacles[{i}].{field}"), format!("the obstacle contains the start pose ({what}); set allow_unsafe_start = true to test recovery")));
            }
            for (k, c) in sphere_starts.iter().enumerate() {
                let ps = &file.robot.protect[k];
                let gap = signed_distance(&ob, c).phi - ps.radius;
                if gap <= 0.0 && !file.allow_unsafe_start {
                    return Err(inv(
                        &format!("robot.protect[{k}]"),
                        format!(
                            "the sphere on {} (radius {} m) starts inside obstacles[{i}] (a {}; \
                             {:.4} m deep); move the obstacle, or set allow_unsafe_start = true \
                             to test recovery",
                            ps.link,
                            ps.radius,
                            ob.shape_name(),
                            -gap
                        ),
                    ));
                }
            }
            obstacles.push(ob);
        }
        // Trajectory.
        let mut waypoints = Vec::new();
        let mut last_t = f64::NEG_INFINITY;
        if file.trajectory.waypoints.len() > MAX_WAYPOINTS {
            return Err(inv(
                "trajectory.waypoints",
                format!(
                    "{} waypoints, at most {MAX_WAYPOINTS}",
                    file.trajectory.waypoints.len()
                ),
            ));
        }
        for (i, w) in file.trajectory.waypoints.iter().enumerate() {
            let f = |n: &str| format!("trajectory.waypoints[{i}].{n}");
            finite(&src, &f("offset"), &w.offset)?;
            finite(&src, &f("rotation"), &w.rotation)?;
            if !(w.time.is_finite() && w.time >= 0.0 && w.time > last_t) {
                return Err(inv(
                    &f("time"),
                    format!(
                        "times must be ≥ 0 and strictly increasing, got {} after {}",
                        w.time, last_t
                    ),
                ));
            }
            last_t = w.time;
            waypoints.push(Waypoint {
                time: w.time,
                position: start_position + Vector3::from(w.offset),
                orientation: UnitQuaternion::from_scaled_axis(Vector3::from(w.rotation))
                    * start_orientation,
            });
        }
        if waypoints.first().is_none_or(|w| w.time > 0.0) {
            waypoints.insert(
                0,
                Waypoint {
                    time: 0.0,
                    position: start_position,
                    orientation: start_orientation,
                },
            );
        }
        // Operator.
        let hand = match &file.operator.hand {
            None => None,
            Some(h) => {
                let f = |n: &str| format!("operator.hand.{n}");
                for (n, v) in [
                    ("stiffness", h.stiffness),
                    ("damping", h.damping),
                    ("force_limit", h.force_limit),
                    ("ramp", h.ramp),
                ] {
                    if !(v.is_finite() && v >= 0.0) {
                        return Err(inv(&f(n), format!("must be finite and ≥ 0, got {v}")));
                    }
                }
                if !(h.grasp.is_finite() && h.release.is_finite() && h.grasp < h.release) {
                    return Err(inv(
                        &f("release"),
                        format!(
                            "needs grasp < release, got grasp {} and release {}",
                            h.grasp, h.release
                        ),
                    ));
                }
                finite(&src, &f("target.offset"), &h.target.offset)?;
                finite(&src, &f("target.velocity"), &h.target.velocity)?;
                let anchor = match (h.target.obstacle, h.target.from_start) {
                    (Some(i), None) => match obstacles.get(i) {
                        Some(o) => target_point(o, &start_position),
                        None => {
                            return Err(inv(
                                &f("target.obstacle"),
                                format!("obstacle {i} does not exist ({} given)", obstacles.len()),
                            ))
                        }
                    },
                    (None, Some(p)) => {
                        finite(&src, &f("target.from_start"), &p)?;
                        start_position + Vector3::from(p)
                    }
                    _ => {
                        return Err(inv(
                            &f("target"),
                            "give exactly one of `obstacle` and `from_start`".into(),
                        ))
                    }
                };
                Some(Hand {
                    stiffness: h.stiffness,
                    damping: h.damping,
                    force_limit: h.force_limit,
                    grasp: h.grasp,
                    release: h.release,
                    ramp: h.ramp,
                    target_start: anchor + Vector3::from(h.target.offset),
                    target_velocity: Vector3::from(h.target.velocity),
                })
            }
        };
        if file.operator.forces.len() > MAX_FORCE_PROFILES {
            return Err(inv(
                "operator.forces",
                format!(
                    "{} force profiles, at most {MAX_FORCE_PROFILES}",
                    file.operator.forces.len()
                ),
            ));
        }
        for (i, p) in file.operator.forces.iter().enumerate() {
            let (start, duration, force) = match *p {
                ForceProfile::Ramp {
                    start,
                    duration,
                    force,
                }
                | ForceProfile::Step {
                    start,
                    duration,
                    force,
                }
                | ForceProfile::Impulse {
                    start,
                    duration,
                    force,
                } => (start, duration, force),
            };
            if !(start.is_finite() && duration.is_finite() && duration > 0.0) {
                return Err(inv(&format!("operator.forces[{i}]"), format!("needs finite start and duration > 0, got start {start}, duration {duration}")));
            }
            finite(&src, &format!("operator.forces[{i}].force"), &force)?;
        }
        let operator = Operator {
            hand,
            profiles: file.operator.forces.clone(),
        };
        // Sensors.
        let s = &file.sensors;
        for (n, v) in [("noise_std", s.noise_std), ("lowpass_hz", s.lowpass_hz)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(inv(
                    &format!("sensors.{n}"),
                    format!("must be finite and ≥ 0, got {v}"),
                ));
            }
        }
        finite(&src, "sensors.bias", &s.bias.values())?;
        if let Some(b) = s.noise_bound {
            if !(b.is_finite() && b >= 0.0) {
                return Err(inv(
                    "sensors.noise_bound",
                    format!("must be finite and ≥ 0, got {b}"),
                ));
            }
        }
        if s.delay_steps > MAX_DELAY {
            return Err(inv(
                "sensors.delay_steps",
                format!("at most {MAX_DELAY}, got {}", s.delay_steps),
            ));
        }
        // Plant.
        let p = &file.plant;
        if p.substeps == 0 || p.substeps > 1000 {
            return Err(inv(
                "plant.substeps",
                format!("must be in 1..=1000, got {}", p.substeps),
            ));
        }
        Ok(Self {
            source: src,
            arm,
            start_position,
            start_orientation,
            obstacles,
            obstacle_velocities,
            trajectory: Trajectory::new(waypoints),
            operator,
            bodies: body_names(&file.robot.protect),
            file,
        })
    }
}

/// `tool`, then each protected sphere's name: its `name`, or its link's, with `#k` (k from 1)
/// where a link carries several unnamed spheres.
pub fn body_names(protect: &[ProtectedSphere]) -> Vec<String> {
    let mut out = vec!["tool".to_string()];
    for (i, p) in protect.iter().enumerate() {
        if let Some(n) = &p.name {
            out.push(n.clone());
            continue;
        }
        let same: Vec<usize> = protect
            .iter()
            .enumerate()
            .filter(|(_, q)| q.name.is_none() && q.link == p.link)
            .map(|(j, _)| j)
            .collect();
        if same.len() > 1 {
            let k = same.iter().position(|j| *j == i).unwrap_or(0) + 1;
            out.push(format!("{} #{k}", p.link));
        } else {
            out.push(p.link.clone());
        }
    }
    out
}

/// The chain of `[robot]`: the built-in Panda (`panda6` locks joint 7 at −π/2 unless the file
/// locks it itself), the built-in FR3 with the Franka Hand (`fr3`, tool `hand_tcp`) or without
/// it (`fr3_nohand`, tool the flange `link8`), or a URDF file relative to `base`, with the
/// file's locks.
pub fn load_chain(r: &RobotSpec, src: &str, base: Option<&Path>) -> Result<Chain, ScenarioError> {
    let inv = |field: &str, reason: String| ScenarioError::Invalid {
        file: src.into(),
        field: field.into(),
        reason,
    };
    let mut chain = match r.model.as_str() {
        "panda6" | "panda7" => {
            let mut chain = Chain::from_urdf_str(
                panda::PANDA_URDF,
                "models/panda/panda.urdf",
                &LoadOptions {
                    tool_frame: r.tool.clone().unwrap_or(panda::TOOL_FRAME.into()),
                    ..panda::load_options()
                },
            )
            .map_err(|e| inv("robot.model", e.to_string()))?;
            if r.model == "panda6" && !r.lock.contains_key(panda::LOCKED_JOINT) {
                chain
                    .lock(panda::LOCKED_JOINT, panda::LOCKED_VALUE)
                    .map_err(|e| inv("robot.lock", e.to_string()))?;
            }
            chain
        }
        "fr3" | "fr3_nohand" => {
            let (text, name, tool) = if r.model == "fr3" {
                (
                    std::borrow::Cow::Borrowed(fr3::FR3_URDF),
                    "models/fr3/fr3.urdf",
                    fr3::TOOL_FRAME,
                )
            } else {
                (
                    std::borrow::Cow::Owned(fr3::urdf_without_hand()),
                    "models/fr3/fr3.urdf (without the hand)",
                    fr3::FLANGE_FRAME,
                )
            };
            Chain::from_urdf_str(
                &text,
                name,
                &LoadOptions {
                    tool_frame: r.tool.clone().unwrap_or(tool.into()),
                    ..fr3::load_options()
                },
            )
            .map_err(|e| inv("robot.model", e.to_string()))?
        }
        path => {
            let p = base.map_or_else(|| Path::new(path).to_path_buf(), |b| b.join(path));
            let Some(tool) = r.tool.clone() else {
                return Err(inv(
                    "robot.tool",
                    format!("a URDF robot ({path}) needs its tool frame"),
                ));
            };
            let policy = match r.inertia.as_str() {
                "physical" => InertiaPolicy::Physical,
                "base-parameters" => InertiaPolicy::BaseParameters,
                other => {
                    return Err(inv(
                        "robot.inertia",
                        format!("`{other}`: expected `physical` or `base-parameters`"),
                    ))
                }
            };
            Chain::from_urdf_file(
                &p,
                &LoadOptions {
                    inertia_policy: policy,
                    ..LoadOptions::tool(&tool)
                },
            )
            .map_err(|e| inv("robot.model", e.to_string()))?
        }
    };
    for (j, v) in &r.lock {
        chain
            .lock(j, *v)
            .map_err(|e| inv("robot.lock", e.to_string()))?;
    }
    Ok(chain)
}

/// The arm's parts for `N` joints: the controller's model (with the armature), the start
/// configuration within the limits and the tool's start pose, the plant's model with the
/// file's mass scale and payload, and its friction.
fn arm_parts<const N: usize>(
    chain: &Chain,
    file: &ScenarioFile,
    src: &str,
) -> Result<ArmResolved<N>, ScenarioError> {
    let inv = |field: &str, reason: String| ScenarioError::Invalid {
        file: src.into(),
        field: field.into(),
        reason,
    };
    let r = &file.robot;
    let armature = per_joint::<N>(src, "robot.armature", &r.armature)?;
    if armature.iter().any(|x| *x < 0.0) {
        return Err(inv(
            "robot.armature",
            format!("must be ≥ 0 (kg m²), got {:?}", armature.as_slice()),
        ));
    }
    let model = Model::<N>::from_chain(chain)
        .and_then(|m| m.with_armature(armature))
        .map_err(|e| inv("robot.model", e.to_string()))?;
    if r.q0.len() != N {
        return Err(inv(
            "robot.q0",
            format!(
                "needs {N} values (the arm's degrees of freedom: {}), got {}",
                model.joint_names().join(", "),
                r.q0.len()
            ),
        ));
    }
    finite(src, "robot.q0", &r.q0)?;
    let q0 = JointVec::<N>::from_column_slice(&r.q0);
    let l = model.limits();
    for i in 0..N {
        if q0[i] < l.lower[i] || q0[i] > l.upper[i] {
            return Err(inv(
                "robot.q0",
                format!(
                    "joint {} = {} rad is outside its limits [{}, {}]",
                    model.joint_names()[i],
                    q0[i],
                    l.lower[i],
                    l.upper[i]
                ),
            ));
        }
    }
    let mut data = Data::new(&model);
    forward_kinematics(&model, &mut data, &q0);
    let start_position = data.o_t_ee.translation.vector;
    let start_orientation = UnitQuaternion::from_rotation_matrix(&data.o_t_ee.rotation);
    // Protected spheres: their links on this arm, their values, their centres at q0.
    if r.protect.len() > safeteach::MAX_PROTECTED {
        return Err(inv(
            "robot.protect",
            format!(
                "{} spheres, at most {}",
                r.protect.len(),
                safeteach::MAX_PROTECTED
            ),
        ));
    }
    let mut sphere_starts = Vec::new();
    for (k, ps) in r.protect.iter().enumerate() {
        let frame = model.frame(&ps.link).map_err(|e| {
            inv(
                &format!("robot.protect[{k}].link"),
                format!(
                    "{e}; the links of this arm are: {}",
                    model.link_names().collect::<Vec<_>>().join(", ")
                ),
            )
        })?;
        finite(src, &format!("robot.protect[{k}].offset"), &ps.offset)?;
        if !(ps.radius.is_finite() && ps.radius >= 0.0) {
            return Err(inv(
                &format!("robot.protect[{k}].radius"),
                format!("must be finite and ≥ 0 (m), got {}", ps.radius),
            ));
        }
        let pk =
            safeteach_dynamics::point_kinematics(&model, &data, &frame, &Vector3::from(ps.offset));
        sphere_starts.push(pk.position);
    }
    // The plant: friction, mass scale, payload.
    let p = &file.plant;
    let friction = per_joint::<N>(src, "plant.joint_friction", &p.joint_friction)?;
    if friction.iter().any(|x| *x < 0.0) {
        return Err(inv("plant.joint_friction", "must be ≥ 0".into()));
    }
    let scale = per_joint::<N>(src, "plant.mass_scale", &p.mass_scale)?;
    if scale.iter().any(|x| *x <= 0.0) {
        return Err(inv(
            "plant.mass_scale",
            format!("must be > 0, got {:?}", scale.as_slice()),
        ));
    }
    let mut bodies: [Body; N] = *model.bodies();
    for (i, b) in bodies.iter_mut().enumerate() {
        b.mass *= scale[i];
        b.inertia *= scale[i];
    }
    if let Some(pl) = &p.payload {
        finite(src, "plant.payload.com", &pl.com)?;
        if !(pl.mass.is_finite() && pl.mass >= 0.0) {
            return Err(inv(
                "plant.payload.mass",
                format!("must be ≥ 0, got {}", pl.mass),
            ));
        }
        let com = model.tool_placement() * nalgebra::Point3::from(Vector3::from(pl.com));
        let point = Body {
            mass: pl.mass,
            com: com.coords,
            inertia: nalgebra::Matrix3::zeros(),
        };
        bodies[N - 1] = bodies[N - 1].merged(&point);
    }
    let plant_model = model
        .with_bodies(bodies)
        .map_err(|e| inv("plant", e.to_string()))?;
    Ok((
        ArmParts {
            model,
            plant_model,
            q0,
            friction,
        },
        start_position,
        start_orientation,
        sphere_starts,
    ))
}

/// What [`arm_parts`] resolves: the arm, the tool's start pose and the protected spheres'
/// centres at the start.
type ArmResolved<const N: usize> = (
    ArmParts<N>,
    Vector3<f64>,
    UnitQuaternion<f64>,
    Vec<Vector3<f64>>,
);

/// A `u64` seed in TOML, whose integers are `i64`: written as an integer up to `i64::MAX` and as
/// a decimal string above; read from either.
mod seed_format {
    use serde::de::Error;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &u64, s: S) -> Result<S::Ok, S::Error> {
        match i64::try_from(*v) {
            Ok(i) => s.serialize_i64(i),
            Err(_) => s.serialize_str(&v.to_string()),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Int(u64),
            Text(String),
        }
        match Raw::deserialize(d)? {
            Raw::Int(n) => Ok(n),
            Raw::Text(t) => t.parse().map_err(|e| {
                D::Error::custom(format!("seed {t:?} is not an integer in 0..2^64: {e}"))
            }),
        }
    }
}

#[cfg(test)]
mod seed_tests {
    use super::ScenarioFile;

    /// A sweep's per-run seeds span all of `u64`; a replay file must read back the seed it
    /// was written with, above `i64::MAX` too (where a TOML integer cannot hold it).
    #[test]
    fn seeds_above_the_toml_integer_range_round_trip() {
        for seed in [0, 1, i64::MAX as u64, i64::MAX as u64 + 1, u64::MAX] {
            let f = ScenarioFile {
                seed,
                ..ScenarioFile::default()
            };
            let text = toml::to_string(&f).unwrap();
            let back: ScenarioFile = toml::from_str(&text).unwrap();
            assert_eq!(back.seed, seed, "{text}");
        }
        let bad = toml::from_str::<ScenarioFile>("seed = \"12x\"").unwrap_err();
        assert!(bad.to_string().contains("12x"), "{bad}");
    }
}
