use crate::spatial::SpatialInertia;
use crate::urdf::{Chain, LoadOptions};
use crate::{Data, DynamicsError, JointVec};
use nalgebra::{IsometryMatrix3, Matrix3, Vector3};
use std::path::Path;

/// Rigid body carried by one joint, in that joint's (child) frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Body {
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the joint frame (m).
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass, joint-frame axes (kg m²).
    pub inertia: Matrix3<f64>,
}

impl Body {
    /// A body with no mass.
    pub fn massless() -> Self {
        Self {
            mass: 0.0,
            com: Vector3::zeros(),
            inertia: Matrix3::zeros(),
        }
    }

    /// Spatial inertia about the frame origin, in frame axes.
    pub fn spatial(&self) -> SpatialInertia {
        SpatialInertia::from_com(self.mass, &self.com, &self.inertia)
    }

    /// The same body seen from a frame in which this body's frame has pose `t`.
    pub fn transformed(&self, t: &IsometryMatrix3<f64>) -> Self {
        let r = t.rotation.matrix();
        Self {
            mass: self.mass,
            com: t.rotation * self.com + t.translation.vector,
            inertia: r * self.inertia * r.transpose(),
        }
    }

    /// Two bodies rigidly joined, both expressed in the same frame.
    pub fn merged(&self, other: &Self) -> Self {
        let mass = self.mass + other.mass;
        if mass <= 0.0 {
            return Self::massless();
        }
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let shift = |b: &Body| {
            let d = b.com - com;
            (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * b.mass
        };
        Self {
            mass,
            com,
            inertia: self.inertia + other.inertia + shift(self) + shift(other),
        }
    }
}

/// A frame rigidly attached to the arm, resolved once by [`Model::frame`]: the moving body that
/// carries it (or the fixed base) and its pose in that body's moving frame. `N` ties it to the
/// model type it came from, so its body index is always a valid degree of freedom; it is `Copy`
/// and holds no name, for use in the control step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameRef<const N: usize> {
    pub(crate) body: Option<usize>,
    pub(crate) placement: IsometryMatrix3<f64>,
}

impl<const N: usize> FrameRef<N> {
    /// Index of the degree of freedom whose moving frame carries this frame (`0..N`), or `None`
    /// for a frame fixed to the base (it never moves: zero velocity and Jacobian).
    pub fn body(&self) -> Option<usize> {
        self.body
    }
    /// Pose of the frame in the carrying joint's moving frame (or in the base frame).
    pub fn placement(&self) -> &IsometryMatrix3<f64> {
        &self.placement
    }
}

/// How strictly link inertias are checked when loading.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum InertiaPolicy {
    /// Every link with mass must have a positive mass and a positive-definite rotational inertia.
    #[default]
    Physical,
    /// Per-link inertias may be a base-parameter-equivalent set (identified parameters with
    /// negative principal moments, such as Franka's model library reproduces): only masses must
    /// be positive; the whole-arm mass matrix is checked positive definite at sample
    /// configurations instead (see [`Model::from_chain`]).
    BaseParameters,
}

/// Joint limits from the URDF `<limit>` element; infinite where the joint has none.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits<const N: usize> {
    /// Lower position limits (rad).
    pub lower: JointVec<N>,
    /// Upper position limits (rad).
    pub upper: JointVec<N>,
    /// Velocity limits (rad/s), positive.
    pub velocity: JointVec<N>,
    /// Effort limits (Nm), positive.
    pub effort: JointVec<N>,
}

/// Constant description of a fixed-base serial arm with `N` revolute joints. Built once (from a
/// URDF, [`Model::from_urdf_file`]), never mutated; every per-step quantity lives in [`Data`].
///
/// Joint `i` has a frame whose pose in joint `i−1`'s moving frame is `placements[i]` (for `i = 0`,
/// in the base frame); it rotates by `q_i` about the unit axis `axes[i]` of that frame, which gives
/// its moving frame, which carries `bodies[i]`. The tool frame has pose `tool_placement` in the last
/// moving frame.
#[derive(Clone, Debug)]
pub struct Model<const N: usize> {
    pub(crate) name: String,
    pub(crate) joint_names: Vec<String>,
    pub(crate) placements: [IsometryMatrix3<f64>; N],
    pub(crate) axes: [Vector3<f64>; N],
    pub(crate) bodies: [Body; N],
    pub(crate) tool_placement: IsometryMatrix3<f64>,
    pub(crate) limits: JointLimits<N>,
    pub(crate) gravity: Vector3<f64>,
    pub(crate) base_link: String,
    pub(crate) tool_frame: String,
    pub(crate) locked: Vec<(String, f64)>,
    /// Reflected rotor inertia of each joint (kg m²), added to `M`'s diagonal (Pinocchio's
    /// `armature`, MuJoCo's `dof_armature`); 0 unless set with [`Model::with_armature`].
    pub(crate) armature: JointVec<N>,
    /// Every link of the chain (base to tool) with the frame it resolves to.
    pub(crate) frames: Vec<(String, FrameRef<N>)>,
}

impl<const N: usize> Model<N> {
    /// Loads a URDF file, locks the listed joints at the given values (rad) and builds the model.
    pub fn from_urdf_file(
        path: impl AsRef<Path>,
        options: &LoadOptions,
        locks: &[(&str, f64)],
    ) -> Result<Self, DynamicsError> {
        let mut chain = Chain::from_urdf_file(path, options)?;
        for (joint, value) in locks {
            chain.lock(joint, *value)?;
        }
        Self::from_chain(&chain)
    }

    /// As [`Model::from_urdf_file`], from URDF text; `source_name` names it in errors.
    pub fn from_urdf_str(
        text: &str,
        source_name: &str,
        options: &LoadOptions,
        locks: &[(&str, f64)],
    ) -> Result<Self, DynamicsError> {
        let mut chain = Chain::from_urdf_str(text, source_name, options)?;
        for (joint, value) in locks {
            chain.lock(joint, *value)?;
        }
        Self::from_chain(&chain)
    }

    /// Builds the model from a chain whose number of moving joints is `N`, and checks that the
    /// whole-arm mass matrix is positive definite at the zero configuration (clamped into the
    /// limits) and at 32 deterministic configurations spread over the joint ranges.
    pub fn from_chain(chain: &Chain) -> Result<Self, DynamicsError> {
        if chain.joints.len() != N {
            return Err(DynamicsError::DofMismatch {
                expected: N,
                found: chain.joints.len(),
            });
        }
        let j = &chain.joints;
        let vec = |f: &dyn Fn(usize) -> f64| JointVec::<N>::from_fn(|i, _| f(i));
        let bodies: [Body; N] = std::array::from_fn(|i| j[i].body);
        let mut model = Self {
            name: chain.robot_name.clone(),
            joint_names: j.iter().map(|x| x.name.clone()).collect(),
            placements: std::array::from_fn(|i| j[i].placement),
            axes: std::array::from_fn(|i| j[i].axis),
            bodies,
            tool_placement: chain.tool_placement,
            limits: JointLimits {
                lower: vec(&|i| j[i].lower),
                upper: vec(&|i| j[i].upper),
                velocity: vec(&|i| j[i].velocity),
                effort: vec(&|i| j[i].effort),
            },
            gravity: chain.gravity,
            base_link: chain.base_link.clone(),
            tool_frame: chain.tool_frame.clone(),
            locked: chain.locked.clone(),
            armature: JointVec::zeros(),
            frames: Vec::with_capacity(chain.links.len()),
        };
        for l in &chain.links {
            if l.body.is_some_and(|b| b >= N) {
                return Err(DynamicsError::BadValue {
                    element: "link",
                    name: l.name.clone(),
                    field: "body",
                    value: format!("{:?}", l.body),
                    reason: "not a degree of freedom of the chain",
                });
            }
            let frame = FrameRef {
                body: l.body,
                placement: l.placement,
            };
            model.frames.push((l.name.clone(), frame));
        }
        model.check_mass_matrix()?;
        Ok(model)
    }

    fn check_mass_matrix(&self) -> Result<(), DynamicsError> {
        let mut data = Data::new(self);
        // A deterministic low-discrepancy (Weyl) sequence over the joint ranges.
        for k in 0..33 {
            let q = JointVec::<N>::from_fn(|i, _| {
                let (lo, hi) = (
                    self.limits.lower[i].max(-3.0),
                    self.limits.upper[i].min(3.0),
                );
                if k == 0 {
                    0.0f64.clamp(lo, hi)
                } else {
                    let s = ((k as f64) * (0.618_033_988_75 + 0.141_421_356 * i as f64)).fract();
                    lo + s * (hi - lo)
                }
            });
            crate::forward_kinematics(self, &mut data, &q);
            crate::mass_matrix(self, &mut data);
            if !crate::cholesky_factor(&mut data) {
                return Err(DynamicsError::MassNotPositiveDefinite {
                    q: q.iter().copied().collect(),
                });
            }
        }
        Ok(())
    }

    /// Robot name from the URDF.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Names of the `N` degrees of freedom, base to tool.
    pub fn joint_names(&self) -> &[String] {
        &self.joint_names
    }
    /// Index of a degree of freedom by joint name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joint_names.iter().position(|n| n == name)
    }
    /// Joint limits.
    pub fn limits(&self) -> &JointLimits<N> {
        &self.limits
    }
    /// Gravity acceleration in the base frame (m/s²).
    pub fn gravity(&self) -> Vector3<f64> {
        self.gravity
    }
    /// A copy of the model with another gravity vector (m/s², base frame).
    pub fn with_gravity(&self, g: Vector3<f64>) -> Self {
        Self {
            gravity: g,
            ..self.clone()
        }
    }
    /// Bodies carried by the joints (joint frames).
    pub fn bodies(&self) -> &[Body; N] {
        &self.bodies
    }
    /// A copy of the model with other bodies (e.g. a perturbed plant); re-checks the mass matrix.
    pub fn with_bodies(&self, bodies: [Body; N]) -> Result<Self, DynamicsError> {
        let m = Self {
            bodies,
            ..self.clone()
        };
        m.check_mass_matrix()?;
        Ok(m)
    }
    /// Pose of the tool frame in the last joint's moving frame.
    pub fn tool_placement(&self) -> &IsometryMatrix3<f64> {
        &self.tool_placement
    }
    /// Base link name.
    pub fn base_link(&self) -> &str {
        &self.base_link
    }
    /// Tool frame (link) name.
    pub fn tool_frame(&self) -> &str {
        &self.tool_frame
    }
    /// Reflected rotor inertia of each joint (kg m²): `M(q) + diag(armature)` is the mass
    /// matrix of every algorithm.
    pub fn armature(&self) -> &JointVec<N> {
        &self.armature
    }
    /// The model with the joints' reflected rotor inertias `armature` (kg m², finite, ≥ 0): a
    /// geared motor adds `k² I_rotor` to its joint's diagonal of `M` (URDF inertias describe the
    /// links only). Refused, naming the joint, for a negative or non-finite value.
    pub fn with_armature(&self, armature: JointVec<N>) -> Result<Self, DynamicsError> {
        if let Some(j) = (0..N).find(|&j| !(armature[j].is_finite() && armature[j] >= 0.0)) {
            return Err(DynamicsError::InvalidArmature {
                joint: self.joint_names[j].clone(),
                value: armature[j],
            });
        }
        let mut m = self.clone();
        m.armature = armature;
        Ok(m)
    }
    /// The frame of a URDF link of the chain from the base to the tool: links merged into a
    /// moving body by fixed joints (`panda_link8`, `panda_hand`), links of locked joints (in
    /// `panda6`, `panda_link7` rides on `panda_joint6`'s body) and links before the first moving
    /// joint (the base: fixed). Errors name the link, the robot and every link that is known.
    pub fn frame(&self, link: &str) -> Result<FrameRef<N>, DynamicsError> {
        match self.frames.iter().find(|(name, _)| name == link) {
            Some((_, frame)) => Ok(*frame),
            None => Err(DynamicsError::UnknownLink {
                link: link.to_string(),
                robot: self.name.clone(),
                known: self.link_names().map(str::to_string).collect(),
            }),
        }
    }
    /// Names of the links [`Model::frame`] resolves, base to tool.
    pub fn link_names(&self) -> impl Iterator<Item = &str> {
        self.frames.iter().map(|(name, _)| name.as_str())
    }
    /// The tool frame as a [`FrameRef`] (the last moving body and [`Model::tool_placement`]).
    pub fn tool_frame_ref(&self) -> FrameRef<N> {
        FrameRef {
            body: N.checked_sub(1),
            placement: self.tool_placement,
        }
    }
    /// Joints locked when the model was built, with their values (rad).
    pub fn locked(&self) -> &[(String, f64)] {
        &self.locked
    }
    /// Whether `q` is finite and within the position limits widened by `margin` (rad).
    pub fn within_limits(&self, q: &JointVec<N>, margin: f64) -> bool {
        (0..N).all(|i| {
            q[i].is_finite()
                && q[i] >= self.limits.lower[i] - margin
                && q[i] <= self.limits.upper[i] + margin
        })
    }
}
