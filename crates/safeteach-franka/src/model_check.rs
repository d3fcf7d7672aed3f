//! At the start: the mass matrix and gravity of franka-rs's model of the robot (the model the
//! robot serves) against the project's model, with a warning beyond the tolerance. franka-rs's
//! model is the links' rigid-body model, so the project's is compared without its armature.

use safeteach_dynamics::{forward_kinematics, gravity, mass_matrix, Data, JointVec, Model};

/// Relative tolerance on the mass matrix, `‖M_robot − M‖_F ≤ 5 % ‖M_robot‖_F`: the difference
/// between identified and CAD inertials of the same arm is of this order, a different arm or a
/// missing hand (0.73 kg at the flange) is well beyond it.
pub const MASS_TOLERANCE: f64 = 0.05;
/// Tolerance on gravity, `max_j |G_robot,j − G_j| ≤ 0.5 Nm + 5 % max_j |G_robot,j|` (the
/// absolute part: the robot's torque estimate has offsets of a few tenths of a Nm at rest).
pub const GRAVITY_TOLERANCE: (f64, f64) = (0.5, 0.05);

/// The comparison at one configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelComparison {
    /// `‖M_robot − M‖_F / ‖M_robot‖_F`.
    pub mass_relative: f64,
    /// `max_j |G_robot,j − G_j|` (Nm).
    pub gravity_abs: f64,
    /// `max_j |G_robot,j|` (Nm).
    pub gravity_scale: f64,
}

impl ModelComparison {
    /// Compares the robot's `mass` (column-major 7×7) and `gravity` at `q` with `model`'s.
    pub fn new(model: &Model<7>, q: &JointVec<7>, mass: &[f64; 49], grav: &[f64; 7]) -> Self {
        let links = model.with_armature(JointVec::<7>::zeros());
        let model = links.as_ref().unwrap_or(model);
        let mut data = Data::new(model);
        forward_kinematics(model, &mut data, q);
        mass_matrix(model, &mut data);
        gravity(model, &mut data);
        let m_robot = nalgebra::SMatrix::<f64, 7, 7>::from_column_slice(mass);
        let g_robot = JointVec::<7>::from_column_slice(grav);
        Self {
            mass_relative: (m_robot - data.mass).norm() / m_robot.norm(),
            gravity_abs: (g_robot - data.gravity).amax(),
            gravity_scale: g_robot.amax(),
        }
    }

    /// Whether the two models agree within [`MASS_TOLERANCE`] and [`GRAVITY_TOLERANCE`].
    pub fn agrees(&self) -> bool {
        let (abs, rel) = GRAVITY_TOLERANCE;
        self.mass_relative <= MASS_TOLERANCE && self.gravity_abs <= abs + rel * self.gravity_scale
    }

    /// One line for the user.
    pub fn describe(&self) -> String {
        let (abs, rel) = GRAVITY_TOLERANCE;
        format!(
            "mass matrix differs by {:.1} % (tolerance {:.0} %), gravity by {:.3} Nm \
             (tolerance {:.3} Nm)",
            self.mass_relative * 100.0,
            MASS_TOLERANCE * 100.0,
            self.gravity_abs,
            abs + rel * self.gravity_scale
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use safeteach_dynamics::fr3;

    /// The robot's numbers from a model (column-major M, G at `q`).
    fn robot_terms(m: &Model<7>, q: &JointVec<7>) -> ([f64; 49], [f64; 7]) {
        let mut d = Data::new(m);
        forward_kinematics(m, &mut d, q);
        mass_matrix(m, &mut d);
        gravity(m, &mut d);
        let mut mass = [0.0; 49];
        mass.copy_from_slice(d.mass.as_slice());
        (mass, d.gravity.into())
    }

    /// A missing hand is a warning: the hand-less FR3 (what franka-sim serves, m_total = 0)
    /// against the scenario's FR3 with the hand, and back; the same model agrees, also with
    /// the armature (compared without it).
    #[test]
    fn a_missing_hand_disagrees_the_same_arm_agrees() {
        let q = JointVec::<7>::from([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]);
        let bare = fr3::fr3_without_hand().unwrap();
        let hand = fr3::fr3().unwrap();
        let (m, g) = robot_terms(&bare, &q);
        let c = ModelComparison::new(&hand, &q, &m, &g);
        eprintln!("hand missing: {}", c.describe());
        assert!(!c.agrees(), "{}", c.describe());
        let (m, g) = robot_terms(&hand, &q);
        assert!(!ModelComparison::new(&bare, &q, &m, &g).agrees());
        let with_rotor = bare.with_armature(JointVec::<7>::repeat(0.1)).unwrap();
        let (m, g) = robot_terms(&bare, &q);
        let c = ModelComparison::new(&with_rotor, &q, &m, &g);
        assert!(c.agrees() && c.mass_relative == 0.0, "{}", c.describe());
    }
}
