//! Points fixed on the arm's links (the centres of protected spheres): position, velocity,
//! Jacobian and `J̇ q̇` of a point at `offset` in a link's frame, resolved once by
//! [`Model::frame`]. As for the tool: base-frame axes at the point (Pinocchio's
//! `LOCAL_WORLD_ALIGNED`), rows `[vx, vy, vz, wx, wy, wz]`.
//!
//! A point carried by body `b` (the moving frame of joint `b`) depends on joints `0..=b` only:
//! the Jacobian's columns beyond `b` are zero, and a point on the base has zero velocity,
//! Jacobian and acceleration. The tool functions of [`crate::algorithm::jacobian`] and the tool
//! twist of [`crate::forward_kinematics_velocity`] are the same formulas for the last body at the
//! tool origin (the helpers below are shared, so the results are the same to the bit).

use crate::spatial::{ang, join, lin};
use crate::{Data, FrameRef, Jacobian, Model, Vec6};
use nalgebra::{Point3, Vector3};

/// Position, velocity, Jacobian and `J̇ q̇` of one point, all in the base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointKinematics<const N: usize> {
    /// Position `p` of the point (m).
    pub position: Vector3<f64>,
    /// Twist at the point `[ṗ; ω]` `[m/s; rad/s]` (`J q̇`).
    pub velocity: Vec6,
    /// Jacobian `J` (6 × N) of the point: `[ṗ; ω] = J q̇`.
    pub jacobian: Jacobian<N>,
    /// `J̇ q̇`: classical acceleration of the point at `q̈ = 0`, without gravity `[m/s²; rad/s²]`.
    pub jdot_qd: Vec6,
}

/// The point in the carrying body's moving frame (or the base frame): `placement · offset`.
fn local_point<const N: usize>(frame: &FrameRef<N>, offset: &Vector3<f64>) -> Vector3<f64> {
    (frame.placement * Point3::from(*offset)).coords
}

/// Columns `[zᵢ × (p − pᵢ); zᵢ]` for the joints `i < count`, zero beyond (the Jacobian of a point
/// `p` carried by body `count − 1`). Requires `forward_kinematics`.
pub(crate) fn jacobian_at<const N: usize>(
    data: &Data<N>,
    count: usize,
    p: &Vector3<f64>,
) -> Jacobian<N> {
    let mut jac = Jacobian::<N>::zeros();
    for i in 0..count.min(N) {
        let z = data.joint_axis[i];
        let l = z.cross(&(p - data.joint_origin[i]));
        jac.set_column(i, &join(&l, &z));
    }
    jac
}

/// The twist `[v + ω × p; ω]` at `p` of a body with spatial velocity `[v; ω]` (about the base
/// origin).
pub(crate) fn twist_at(body_velocity: &Vec6, p: &Vector3<f64>) -> Vec6 {
    let w = ang(body_velocity);
    join(&(lin(body_velocity) + w.cross(p)), &w)
}

/// `J̇ q̇` at `p` of body `count − 1` with twist `[ṗ; ω]` at `p`: with `A = Σ_{i<count} Ṡᵢ q̇ᵢ`
/// the body's spatial acceleration at `q̈ = 0` (about the base origin),
/// `J̇ q̇ = [A_v + α × p + ω × ṗ; α]`. Requires `forward_kinematics_velocity`.
pub(crate) fn classical_acceleration<const N: usize>(
    data: &Data<N>,
    count: usize,
    p: &Vector3<f64>,
    twist: &Vec6,
) -> Vec6 {
    let mut a = Vec6::zeros();
    for i in 0..count.min(N) {
        a += data.bias[i];
    }
    let alpha = ang(&a);
    let w = ang(twist);
    let v = lin(twist);
    join(&(lin(&a) + alpha.cross(p) + w.cross(&v)), &alpha)
}

/// Position of the point at `offset` (m, in the frame's link frame), in the base frame:
/// `p = R_b (placement · offset) + p_b` for body `b`, `placement · offset` on the base.
/// Requires `forward_kinematics`.
pub fn point_position<const N: usize>(
    _model: &Model<N>,
    data: &Data<N>,
    frame: &FrameRef<N>,
    offset: &Vector3<f64>,
) -> Vector3<f64> {
    let local = local_point(frame, offset);
    match frame.body {
        Some(b) => data.joint_rotation[b] * local + data.joint_origin[b],
        None => local,
    }
}

/// Twist `[ṗ; ω]` at the point (`J q̇`, the body's spatial velocity moved to the point); zero on
/// the base. Requires `forward_kinematics_velocity`.
pub fn point_velocity<const N: usize>(
    model: &Model<N>,
    data: &Data<N>,
    frame: &FrameRef<N>,
    offset: &Vector3<f64>,
) -> Vec6 {
    match frame.body {
        Some(b) => twist_at(
            &data.velocity[b],
            &point_position(model, data, frame, offset),
        ),
        None => Vec6::zeros(),
    }
}

/// Jacobian (6 × N) of the point: columns `[zᵢ × (p − pᵢ); zᵢ]` for the joints `i ≤ b` that move
/// its body `b`, zero beyond; all zero on the base. Requires `forward_kinematics`.
pub fn point_jacobian<const N: usize>(
    model: &Model<N>,
    data: &Data<N>,
    frame: &FrameRef<N>,
    offset: &Vector3<f64>,
) -> Jacobian<N> {
    let count = frame.body.map_or(0, |b| b + 1);
    jacobian_at(data, count, &point_position(model, data, frame, offset))
}

/// `J̇ q̇` of the point: its classical acceleration at `q̈ = 0` without gravity,
/// `[A_v + α × p + ω × ṗ; α]` with `A = Σ_{i≤b} Ṡᵢ q̇ᵢ` (as [`crate::tool_jacobian_dot_qd`]
/// for the tool); zero on the base. Requires `forward_kinematics_velocity`.
pub fn point_jacobian_dot_qd<const N: usize>(
    model: &Model<N>,
    data: &Data<N>,
    frame: &FrameRef<N>,
    offset: &Vector3<f64>,
) -> Vec6 {
    point_kinematics(model, data, frame, offset).jdot_qd
}

/// Everything about the point at once (one position, one twist). Requires
/// `forward_kinematics_velocity`.
pub fn point_kinematics<const N: usize>(
    model: &Model<N>,
    data: &Data<N>,
    frame: &FrameRef<N>,
    offset: &Vector3<f64>,
) -> PointKinematics<N> {
    let position = point_position(model, data, frame, offset);
    let Some(b) = frame.body else {
        return PointKinematics {
            position,
            velocity: Vec6::zeros(),
            jacobian: Jacobian::zeros(),
            jdot_qd: Vec6::zeros(),
        };
    };
    let velocity = twist_at(&data.velocity[b], &position);
    PointKinematics {
        position,
        velocity,
        jacobian: jacobian_at(data, b + 1, &position),
        jdot_qd: classical_acceleration(data, b + 1, &position, &velocity),
    }
}
