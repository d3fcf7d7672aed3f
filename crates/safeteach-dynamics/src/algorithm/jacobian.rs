//! Tool-frame Jacobian `J(q)` and its time variation `J̇(q, q̇)`, in the base frame at the
//! tool origin (Pinocchio's `LOCAL_WORLD_ALIGNED`), rows `[vx, vy, vz, wx, wy, wz]`.

use super::point::{classical_acceleration, jacobian_at};
use crate::spatial::{ang, join, lin};
use crate::{Data, Model};

/// `J` with columns `[zᵢ × (p_ee − pᵢ); zᵢ]`. Requires `forward_kinematics`; fills `jacobian`.
pub fn tool_jacobian<const N: usize>(_model: &Model<N>, data: &mut Data<N>) {
    let pe = data.o_t_ee.translation.vector;
    data.jacobian = jacobian_at(data, N, &pe);
}

/// `J̇ q̇`, the classical tool acceleration at `q̈ = 0` without gravity:
/// with `A = Σᵢ Ṡᵢ q̇ᵢ` the spatial bias acceleration of the last body,
/// `J̇ q̇ = [A_v + α × p_ee + ω × v_ee; α]`. Requires `forward_kinematics_velocity`;
/// fills `jdot_qd`.
pub fn tool_jacobian_dot_qd<const N: usize>(_model: &Model<N>, data: &mut Data<N>) {
    let pe = data.o_t_ee.translation.vector;
    data.jdot_qd = classical_acceleration(data, N, &pe, &data.tool_velocity);
}

/// The matrix `J̇`: column `i` is `d/dt [zᵢ × (p_ee − pᵢ); zᵢ]` with `żᵢ = ωᵢ × zᵢ`,
/// `ṗᵢ = vᵢ + ωᵢ × pᵢ`. Requires `forward_kinematics_velocity`; fills `jdot` and `jdot_qd`.
pub fn jacobian_time_variation<const N: usize>(model: &Model<N>, data: &mut Data<N>) {
    let pe = data.o_t_ee.translation.vector;
    let ve = lin(&data.tool_velocity);
    for i in 0..N {
        let (vi, wi) = (lin(&data.velocity[i]), ang(&data.velocity[i]));
        let z = data.joint_axis[i];
        let p = data.joint_origin[i];
        let zd = wi.cross(&z);
        let pd = vi + wi.cross(&p);
        let l = zd.cross(&(pe - p)) + z.cross(&(ve - pd));
        data.jdot.set_column(i, &join(&l, &zd));
    }
    tool_jacobian_dot_qd(model, data);
}
