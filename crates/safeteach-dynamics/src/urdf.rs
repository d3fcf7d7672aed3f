//! URDF → serial chain: the path from a base link to a tool frame, fixed joints merged into their
//! moving parent, rigid payloads (fixed sub-trees, and sub-trees beyond the last degree of
//! freedom such as gripper fingers, frozen at their zero position) merged into the body that
//! carries them, joints optionally locked.

use crate::model::{Body, InertiaPolicy};
use crate::DynamicsError;
use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, Translation3, Unit, Vector3};
use std::collections::HashMap;
use std::path::Path;

/// Options for loading a URDF.
#[derive(Clone, Debug)]
pub struct LoadOptions {
    /// Name of the link whose frame is the tool frame.
    pub tool_frame: String,
    /// Base link; `None` takes the root of the URDF tree.
    pub base_link: Option<String>,
    /// How link inertias are checked.
    pub inertia_policy: InertiaPolicy,
    /// Gravity in the base frame (m/s²). Default `(0, 0, −9.81)`.
    pub gravity: Vector3<f64>,
}

impl LoadOptions {
    /// Options for a tool frame, everything else default.
    pub fn tool(tool_frame: &str) -> Self {
        Self {
            tool_frame: tool_frame.to_string(),
            base_link: None,
            inertia_policy: InertiaPolicy::Physical,
            gravity: Vector3::new(0.0, 0.0, -9.81),
        }
    }
}

/// One degree of freedom of a [`Chain`].
#[derive(Clone, Debug)]
pub struct ChainJoint {
    /// URDF joint name.
    pub name: String,
    /// Pose of the joint frame in the previous joint's moving frame (or the base frame).
    pub placement: IsometryMatrix3<f64>,
    /// Unit rotation axis in the joint frame.
    pub axis: Vector3<f64>,
    /// Lower position limit (rad), `−∞` for a continuous joint.
    pub lower: f64,
    /// Upper position limit (rad), `+∞` for a continuous joint.
    pub upper: f64,
    /// Velocity limit (rad/s), `+∞` if not given.
    pub velocity: f64,
    /// Effort limit (Nm), `+∞` if not given.
    pub effort: f64,
    /// Everything rigidly carried by this joint, in its moving frame.
    pub body: Body,
}

/// A link of the chain's path and where it sits: which degree of freedom carries it and its pose
/// in that joint's moving frame.
#[derive(Clone, Debug)]
pub struct ChainLink {
    /// URDF link name.
    pub name: String,
    /// Index in [`Chain::joints`] of the degree of freedom that carries the link; `None` for a
    /// link fixed to the base (the base itself and every link before the first moving joint).
    pub body: Option<usize>,
    /// Pose of the link frame in that joint's moving frame (or in the base frame).
    pub placement: IsometryMatrix3<f64>,
}

/// A serial chain read from a URDF, with a run-time number of degrees of freedom; joints can be
/// locked before it becomes a [`crate::Model`] of fixed size.
#[derive(Clone, Debug)]
pub struct Chain {
    /// Robot name.
    pub robot_name: String,
    /// File path or `<string>`.
    pub source_name: String,
    /// Base link.
    pub base_link: String,
    /// Tool frame link.
    pub tool_frame: String,
    /// Degrees of freedom, base to tool.
    pub joints: Vec<ChainJoint>,
    /// Tool frame pose in the last moving frame.
    pub tool_placement: IsometryMatrix3<f64>,
    /// Every link on the path from the base to the tool, base first (the tool frame last), with
    /// the body that carries it; kept up to date by [`Chain::lock`].
    pub links: Vec<ChainLink>,
    /// Gravity (m/s², base frame).
    pub gravity: Vector3<f64>,
    /// Joints locked so far, with values.
    pub locked: Vec<(String, f64)>,
}

fn finite3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn pose(
    p: &urdf_rs::Pose,
    element: &'static str,
    name: &str,
) -> Result<IsometryMatrix3<f64>, DynamicsError> {
    for (field, v) in [("origin.xyz", &p.xyz.0), ("origin.rpy", &p.rpy.0)] {
        if !finite3(v) {
            return Err(DynamicsError::BadValue {
                element,
                name: name.to_string(),
                field,
                value: format!("{v:?}"),
                reason: "not finite",
            });
        }
    }
    let r = Rotation3::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]);
    Ok(IsometryMatrix3::from_parts(
        Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]),
        r,
    ))
}

/// The body of a link's `<inertial>` in the link frame; `None` if the link has none (mass and
/// inertia all zero, which is how urdf-rs reports an absent element).
fn link_body(link: &urdf_rs::Link, policy: InertiaPolicy) -> Result<Option<Body>, DynamicsError> {
    let i = &link.inertial;
    let t = &i.inertia;
    let vals = [i.mass.value, t.ixx, t.ixy, t.ixz, t.iyy, t.iyz, t.izz];
    let bad = |reason: String| DynamicsError::BadInertia {
        link: link.name.clone(),
        reason,
    };
    if vals.iter().any(|v| !v.is_finite()) {
        return Err(bad(format!("non-finite inertial value in {vals:?}")));
    }
    if vals.iter().all(|v| *v == 0.0) {
        return Ok(None);
    }
    if i.mass.value <= 0.0 {
        return Err(bad(format!("mass {} kg is not positive", i.mass.value)));
    }
    let ic = Matrix3::new(
        t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz,
    );
    if policy == InertiaPolicy::Physical {
        let ev = ic.symmetric_eigenvalues();
        if ev.iter().any(|e| *e <= 0.0) {
            return Err(bad(format!(
                "rotational inertia is not positive definite (eigenvalues {:.3e}, {:.3e}, {:.3e} kg m²); \
                 load identified base parameters with InertiaPolicy::BaseParameters",
                ev[0], ev[1], ev[2]
            )));
        }
    }
    let frame = pose(&i.origin, "link", &link.name)?;
    let local = Body {
        mass: i.mass.value,
        com: Vector3::zeros(),
        inertia: ic,
    };
    Ok(Some(local.transformed(&frame)))
}

fn is_moving(j: &urdf_rs::Joint) -> bool {
    !matches!(j.joint_type, urdf_rs::JointType::Fixed)
}

fn kind(j: &urdf_rs::Joint) -> String {
    format!("{:?}", j.joint_type).to_lowercase()
}

fn axis_of(j: &urdf_rs::Joint) -> Result<Vector3<f64>, DynamicsError> {
    let a = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
    let n = a.norm();
    if !n.is_finite() || n < 1e-9 {
        return Err(DynamicsError::BadValue {
            element: "joint",
            name: j.name.clone(),
            field: "axis.xyz",
            value: format!("{:?}", j.axis.xyz.0),
            reason: "must be a finite non-zero vector",
        });
    }
    Ok(a / n)
}

/// Pose of a joint's child frame in its parent frame with the joint frozen at its rest value
/// (0 clamped into the limits) — used for rigid payloads.
fn frozen(j: &urdf_rs::Joint) -> Result<IsometryMatrix3<f64>, DynamicsError> {
    let origin = pose(&j.origin, "joint", &j.name)?;
    let rest = if j.limit.lower <= j.limit.upper {
        0.0f64.clamp(j.limit.lower, j.limit.upper)
    } else {
        0.0
    };
    let motion = match j.joint_type {
        urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
            IsometryMatrix3::from_parts(
                Translation3::identity(),
                Rotation3::from_axis_angle(&Unit::new_normalize(axis_of(j)?), rest),
            )
        }
        urdf_rs::JointType::Prismatic => {
            let a = axis_of(j)? * rest;
            IsometryMatrix3::from_parts(Translation3::new(a.x, a.y, a.z), Rotation3::identity())
        }
        _ => IsometryMatrix3::identity(),
    };
    Ok(origin * motion)
}

struct Tree<'a> {
    robot: &'a urdf_rs::Robot,
    links: HashMap<&'a str, &'a urdf_rs::Link>,
    parent: HashMap<&'a str, &'a urdf_rs::Joint>,
    children: HashMap<&'a str, Vec<&'a urdf_rs::Joint>>,
}

impl<'a> Tree<'a> {
    fn new(robot: &'a urdf_rs::Robot) -> Result<Self, DynamicsError> {
        let mut links = HashMap::new();
        for l in &robot.links {
            if links.insert(l.name.as_str(), l).is_some() {
                return Err(DynamicsError::NotATree {
                    link: l.name.clone(),
                    reason: "link defined twice".into(),
                });
            }
        }
        let mut parent = HashMap::new();
        let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
        for j in &robot.joints {
            for (role, l) in [("parent", &j.parent.link), ("child", &j.child.link)] {
                if !links.contains_key(l.as_str()) {
                    return Err(DynamicsError::NotATree {
                        link: l.clone(),
                        reason: format!(
                            "joint `{}` names {role} link `{l}`, which is not defined",
                            j.name
                        ),
                    });
                }
            }
            if parent.insert(j.child.link.as_str(), j).is_some() {
                return Err(DynamicsError::NotATree {
                    link: j.child.link.clone(),
                    reason: format!("link has two parent joints (second: `{}`)", j.name),
                });
            }
            children.entry(j.parent.link.as_str()).or_default().push(j);
        }
        Ok(Self {
            robot,
            links,
            parent,
            children,
        })
    }

    fn root(&self, source: &str) -> Result<&'a str, DynamicsError> {
        let roots: Vec<&str> = self
            .robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|l| !self.parent.contains_key(l))
            .collect();
        match roots.as_slice() {
            [r] => Ok(r),
            [] => Err(DynamicsError::NotATree {
                link: source.to_string(),
                reason: "no root link (a cycle)".into(),
            }),
            _ => Err(DynamicsError::NotATree {
                link: roots[1].to_string(),
                reason: format!(
                    "several root links ({}); name the base link",
                    roots.join(", ")
                ),
            }),
        }
    }

    /// All inertia of the sub-tree below joint `j` (included), frozen, in `j`'s parent frame.
    /// `moving` is set when the sub-tree contains a non-fixed joint.
    fn subtree(
        &self,
        j: &urdf_rs::Joint,
        policy: InertiaPolicy,
        moving: &mut Option<String>,
        depth: usize,
    ) -> Result<Body, DynamicsError> {
        if depth > self.robot.joints.len() {
            return Err(DynamicsError::NotATree {
                link: j.child.link.clone(),
                reason: "cycle".into(),
            });
        }
        if is_moving(j) && moving.is_none() {
            *moving = Some(j.name.clone());
        }
        let t = frozen(j)?;
        let link = self.links[j.child.link.as_str()];
        let mut body = link_body(link, policy)?.unwrap_or(Body::massless());
        for c in self.children.get(link.name.as_str()).into_iter().flatten() {
            body = body.merged(&self.subtree(c, policy, moving, depth + 1)?);
        }
        Ok(body.transformed(&t))
    }
}

impl Chain {
    /// Reads a URDF file.
    pub fn from_urdf_file(
        path: impl AsRef<Path>,
        options: &LoadOptions,
    ) -> Result<Self, DynamicsError> {
        let path = path.as_ref();
        // A regular file of at most 64 MiB: a device or a wrong path must not exhaust memory.
        const MAX_BYTES: u64 = 64 << 20;
        let io = |reason: String| DynamicsError::Io {
            path: path.display().to_string(),
            reason,
        };
        let meta = std::fs::metadata(path).map_err(|e| io(e.to_string()))?;
        if !meta.is_file() {
            return Err(io("not a regular file".into()));
        }
        if meta.len() > MAX_BYTES {
            return Err(io(format!(
                "{} bytes, more than the {MAX_BYTES} a URDF may have",
                meta.len()
            )));
        }
        let text = std::fs::read_to_string(path).map_err(|e| io(e.to_string()))?;
        Self::from_urdf_str(&text, &path.display().to_string(), options)
    }

    /// Reads URDF text; `source_name` names it in errors.
    pub fn from_urdf_str(
        text: &str,
        source_name: &str,
        options: &LoadOptions,
    ) -> Result<Self, DynamicsError> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| DynamicsError::Malformed {
            source_name: source_name.to_string(),
            reason: e.to_string(),
        })?;
        if !finite3(&[options.gravity.x, options.gravity.y, options.gravity.z]) {
            return Err(DynamicsError::BadValue {
                element: "model",
                name: source_name.to_string(),
                field: "gravity",
                value: format!("{:?}", options.gravity),
                reason: "not finite",
            });
        }
        let tree = Tree::new(&robot)?;
        let base = match &options.base_link {
            Some(b) if tree.links.contains_key(b.as_str()) => b.as_str(),
            Some(b) => {
                return Err(DynamicsError::LinkNotFound {
                    source_name: source_name.into(),
                    role: "base",
                    link: b.clone(),
                })
            }
            None => tree.root(source_name)?,
        };
        let tool = options.tool_frame.as_str();
        if !tree.links.contains_key(tool) {
            return Err(DynamicsError::LinkNotFound {
                source_name: source_name.into(),
                role: "tool",
                link: tool.into(),
            });
        }
        // Path of joints from base to tool.
        let mut path = Vec::new();
        let mut at = tool;
        while at != base {
            let Some(j) = tree.parent.get(at) else {
                return Err(DynamicsError::NotConnected {
                    base: base.into(),
                    tool: tool.into(),
                });
            };
            if path.len() > robot.joints.len() {
                return Err(DynamicsError::NotATree {
                    link: at.into(),
                    reason: "cycle".into(),
                });
            }
            path.push(*j);
            at = j.parent.link.as_str();
        }
        path.reverse();
        for j in &path {
            if !matches!(
                j.joint_type,
                urdf_rs::JointType::Fixed
                    | urdf_rs::JointType::Revolute
                    | urdf_rs::JointType::Continuous
            ) {
                return Err(DynamicsError::UnsupportedJoint {
                    joint: j.name.clone(),
                    kind: kind(j),
                });
            }
        }
        let last_moving = path.iter().rposition(|j| is_moving(j));
        let policy = options.inertia_policy;

        let mut joints: Vec<ChainJoint> = Vec::new();
        let mut links: Vec<ChainLink> = Vec::with_capacity(path.len() + 1);
        let mut t = IsometryMatrix3::identity(); // current link frame in the current moving frame
        let mut links_on_path = vec![base];
        links_on_path.extend(path.iter().map(|j| j.child.link.as_str()));
        for (k, link_name) in links_on_path.iter().enumerate() {
            // links_on_path[k] is the child of path[k-1].
            if k > 0 {
                let j = path[k - 1];
                let origin = pose(&j.origin, "joint", &j.name)?;
                if is_moving(j) {
                    let (lower, upper, velocity, effort) = limits(j)?;
                    joints.push(ChainJoint {
                        name: j.name.clone(),
                        placement: t * origin,
                        axis: axis_of(j)?,
                        lower,
                        upper,
                        velocity,
                        effort,
                        body: Body::massless(),
                    });
                    t = IsometryMatrix3::identity();
                } else {
                    t *= origin;
                }
            }
            links.push(ChainLink {
                name: link_name.to_string(),
                body: joints.len().checked_sub(1),
                placement: t,
            });
            let Some(owner) = joints.last_mut() else {
                continue;
            }; // base: fixed, carries nothing
            let link = tree.links[link_name];
            if let Some(b) = link_body(link, policy)? {
                owner.body = owner.body.merged(&b.transformed(&t));
            }
            let next = path.get(k).map(|j| j.name.as_str());
            for c in tree.children.get(link_name).into_iter().flatten() {
                if Some(c.name.as_str()) == next {
                    continue;
                }
                let mut moving = None;
                let b = tree.subtree(c, policy, &mut moving, 0)?;
                if let Some(mj) = moving {
                    // Beyond the last degree of freedom a moving sub-tree (fingers) is a payload.
                    if last_moving.is_some_and(|lm| k < lm + 1) {
                        return Err(DynamicsError::Branch {
                            link: link_name.to_string(),
                            joint: mj,
                        });
                    }
                }
                owner.body = owner.body.merged(&b.transformed(&t));
            }
        }
        Ok(Self {
            robot_name: robot.name.clone(),
            source_name: source_name.to_string(),
            base_link: base.to_string(),
            tool_frame: tool.to_string(),
            joints,
            tool_placement: t,
            links,
            gravity: options.gravity,
            locked: Vec::new(),
        })
    }

    /// Number of degrees of freedom.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Locks a joint at `value` (rad): its moving frame becomes fixed to its parent, its body
    /// joins the parent's body (or the base), and the chain loses one degree of freedom.
    pub fn lock(&mut self, joint: &str, value: f64) -> Result<(), DynamicsError> {
        let Some(i) = self.joints.iter().position(|j| j.name == joint) else {
            return Err(DynamicsError::UnknownJoint {
                joint: joint.to_string(),
            });
        };
        let j = self.joints.remove(i);
        if !value.is_finite() || value < j.lower || value > j.upper {
            self.joints.insert(i, j.clone());
            return Err(DynamicsError::LockOutsideLimits {
                joint: joint.into(),
                value,
                lower: j.lower,
                upper: j.upper,
            });
        }
        let t = j.placement * Rotation3::from_axis_angle(&Unit::new_unchecked(j.axis), value);
        if i > 0 {
            let p = &mut self.joints[i - 1];
            p.body = p.body.merged(&j.body.transformed(&t));
        }
        match self.joints.get_mut(i) {
            Some(next) => next.placement = t * next.placement,
            None => self.tool_placement = t * self.tool_placement,
        }
        // The links the locked joint carried now ride on its parent (or the base), the same
        // way as the tool; those beyond it keep their body, one index lower.
        for link in &mut self.links {
            match link.body {
                Some(b) if b == i => {
                    link.body = i.checked_sub(1);
                    link.placement = t * link.placement;
                }
                Some(b) if b > i => link.body = Some(b - 1),
                _ => {}
            }
        }
        self.locked.push((joint.to_string(), value));
        Ok(())
    }
}

fn limits(j: &urdf_rs::Joint) -> Result<(f64, f64, f64, f64), DynamicsError> {
    let l = &j.limit;
    let bad = |field: &'static str, value: f64, reason: &'static str| DynamicsError::BadValue {
        element: "joint",
        name: j.name.clone(),
        field,
        value: value.to_string(),
        reason,
    };
    let positive_or_inf = |field, v: f64| -> Result<f64, DynamicsError> {
        if v.is_nan() || v < 0.0 {
            Err(bad(field, v, "must be positive"))
        } else if v == 0.0 {
            Ok(f64::INFINITY) // absent in the URDF
        } else {
            Ok(v)
        }
    };
    let velocity = positive_or_inf("limit.velocity", l.velocity)?;
    let effort = positive_or_inf("limit.effort", l.effort)?;
    if matches!(j.joint_type, urdf_rs::JointType::Continuous) {
        return Ok((f64::NEG_INFINITY, f64::INFINITY, velocity, effort));
    }
    for (field, v) in [("limit.lower", l.lower), ("limit.upper", l.upper)] {
        if v.is_nan() {
            return Err(bad(field, v, "not a number"));
        }
    }
    if l.lower == f64::INFINITY {
        return Err(bad("limit.lower", l.lower, "a lower limit cannot be +inf"));
    }
    if l.upper == f64::NEG_INFINITY {
        return Err(bad("limit.upper", l.upper, "an upper limit cannot be -inf"));
    }
    if l.lower >= l.upper {
        return Err(bad(
            "limit.upper",
            l.upper,
            "a revolute joint needs <limit> with lower < upper",
        ));
    }
    Ok((l.lower, l.upper, velocity, effort))
}
