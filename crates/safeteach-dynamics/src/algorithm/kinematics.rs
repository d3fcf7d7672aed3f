//! Forward kinematics: every joint frame, the tool frame, and the spatial velocities.

use crate::spatial::{join, motion_cross, skew, SpatialInertia};
use crate::{Data, JointVec, Model, Vec6};
use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, Translation3, Unit, Vector3};

/// Poses of every joint frame and of the tool frame at `q`.
///
/// For joint `i`: `ᵒTᵢ = ᵒT_{i−1} · placementᵢ · Rot(axisᵢ, qᵢ)`; fills `q`, `joint_rotation`,
/// `joint_origin`, `joint_axis`, `motion_subspace` (`Sᵢ = [pᵢ × zᵢ; zᵢ]`), `body_inertia` and
/// `o_t_ee`.
///
/// The frames are composed on plain 3×3 matrices; a joint about its frame's z axis (the URDF
/// convention of most arms) rotates two columns instead of multiplying by a rotation matrix
/// (the same products and sums, without the terms with a zero factor), and every sine and cosine
/// is computed before the loop.
#[allow(clippy::needless_range_loop)] // i indexes the model, the data and the sines alike
pub fn forward_kinematics<const N: usize>(model: &Model<N>, data: &mut Data<N>, q: &JointVec<N>) {
    data.q = *q;
    // All sines and cosines first: the main loop then makes no calls (which would spill it).
    let sin_cos: [(f64, f64); N] = std::array::from_fn(|i| q[i].sin_cos());
    let mut r = Matrix3::<f64>::identity();
    let mut p = Vector3::<f64>::zeros();
    for i in 0..N {
        let placement = &model.placements[i];
        p += r * placement.translation.vector;
        r *= placement.rotation.matrix();
        let axis = model.axes[i];
        let z;
        if axis == Vector3::z() {
            z = r.column(2).into_owned();
            let (s, c) = sin_cos[i];
            let (c0, c1) = (r.column(0).into_owned(), r.column(1).into_owned());
            r.set_column(0, &(c0 * c + c1 * s));
            r.set_column(1, &(c1 * c - c0 * s));
        } else {
            z = r * axis;
            r *= Rotation3::from_axis_angle(&Unit::new_unchecked(axis), q[i]).matrix();
        }
        data.joint_rotation[i] = r;
        data.joint_origin[i] = p;
        data.joint_axis[i] = z;
        data.motion_subspace[i] = join(&p.cross(&z), &z);
        // The body in the base frame: c = R c_b + p, I_c = R I_b Rᵀ, I_O = I_c − m [c]×[c]×
        // (as `Body::transformed` then `Body::spatial`, operation for operation).
        let body = &model.bodies[i];
        let c = r * body.com + p;
        let ic = r * body.inertia * r.transpose();
        let cx = skew(&c);
        data.body_inertia[i] = SpatialInertia {
            mass: body.mass,
            h: c * body.mass,
            io: ic - cx * cx * body.mass,
        };
    }
    let tool = &model.tool_placement;
    data.o_t_ee = IsometryMatrix3::from_parts(
        Translation3::from(p + r * tool.translation.vector),
        Rotation3::from_matrix_unchecked(r * tool.rotation.matrix()),
    );
}

/// [`forward_kinematics`], then the spatial velocity of every body
/// `Vᵢ = Vᵢ₋₁ + Sᵢ q̇ᵢ`, the velocity-product terms `Ṡᵢ q̇ᵢ = Vᵢ × Sᵢ q̇ᵢ` and the tool twist
/// `ξ̇ = [v_ee; ω]` with `v_ee = v + ω × p_ee` (fills `qd`, `velocity`, `bias`, `tool_velocity`).
pub fn forward_kinematics_velocity<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &JointVec<N>,
    qd: &JointVec<N>,
) {
    forward_kinematics(model, data, q);
    data.qd = *qd;
    let mut v = Vec6::zeros();
    for i in 0..N {
        let sq = data.motion_subspace[i] * qd[i];
        v += sq;
        data.velocity[i] = v;
        data.bias[i] = motion_cross(&v, &sq);
    }
    data.tool_velocity = super::point::twist_at(&v, &data.o_t_ee.translation.vector);
}
