//! What computes the command in the callback: the safety-filtered controller, or (for the
//! plumbing tests of the connection, ring and writer only) a plain joint damping.

use safeteach::{Controller, ExternalEstimate, Reference, StepInput, StepRecord};
use safeteach_dynamics::{forward_kinematics, gravity, Data, JointVec, Model};

/// Which law the callback runs.
#[doc(hidden)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum LawChoice {
    /// The safety-filtered Cartesian impedance controller (the only choice of the command line).
    #[default]
    Controller,
    /// `τ − G = −d q̇` (Nm s/rad): the robot holds the arm against gravity and the joints are
    /// damped. Not a teaching controller: it exercises the loop without `Controller<7>`.
    JointDamping(f64),
    /// `τ − G = −d q̇` on every joint but `joint` (0-based), which gets the constant `torque`
    /// (Nm) instead: nothing stops that joint, so it speeds up until the robot's safety
    /// controller aborts the motion (`joint_velocity_violation`). Only for the loopback test
    /// that a reflex ends the session with exit status 3; no command-line option selects it.
    ConstantTorque {
        /// The driven joint (0-based).
        joint: usize,
        /// Its torque without gravity (Nm).
        torque: f64,
        /// The other joints' damping `d` (Nm s/rad).
        damping: f64,
    },
}

impl LawChoice {
    /// The name `summary.json` gives the law (`robot.law`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Controller => "controller",
            Self::JointDamping(_) => "joint_damping",
            Self::ConstantTorque { .. } => "constant_torque",
        }
    }
}

/// One cycle's output of a law.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LawOutput {
    pub tau: JointVec<7>,
    pub tau_without_gravity: JointVec<7>,
    pub step: Option<StepRecord>,
    pub qp_ns: u32,
    /// The nominal impedance's torque at this state, `Jᵀ(k^d − F̂_ext) + G` and the null-space
    /// posture torque (`Controller::nominal_torque`: what `K' = K` would command; `simulate`'s
    /// `tau_nom`); NaN for the plumbing law.
    pub tau_nominal: JointVec<7>,
}

/// The law with its state.
pub(crate) enum Law {
    Controller(Box<Controller<7>>),
    /// The plumbing laws: joint damping, and with `push` one joint driven by a constant
    /// torque (joint, Nm) instead.
    JointDamping {
        model: Box<Model<7>>,
        data: Box<Data<7>>,
        damping: f64,
        push: Option<(usize, f64)>,
    },
}

impl Law {
    /// One cycle. Allocates nothing.
    pub fn step(
        &mut self,
        time: f64,
        q: &JointVec<7>,
        qd: &JointVec<7>,
        tau_ext: &JointVec<7>,
        reference: &Reference,
    ) -> LawOutput {
        match self {
            Self::Controller(c) => {
                let cmd = c.step(&StepInput {
                    time,
                    q: *q,
                    qd: *qd,
                    external: ExternalEstimate::JointTorque(*tau_ext),
                    reference: *reference,
                });
                LawOutput {
                    tau: cmd.tau,
                    tau_without_gravity: cmd.tau_without_gravity,
                    step: Some(cmd.record),
                    qp_ns: cmd.timing.qp_ns,
                    tau_nominal: c.nominal_torque(&cmd.record),
                }
            }
            Self::JointDamping {
                model,
                data,
                damping,
                push,
            } => {
                forward_kinematics(model, data, q);
                gravity(model, data);
                let mut tau_ng = -*damping * qd;
                if let Some((j, torque)) = *push {
                    tau_ng[j] = torque;
                }
                LawOutput {
                    tau: tau_ng + data.gravity,
                    tau_without_gravity: tau_ng,
                    step: None,
                    qp_ns: 0,
                    tau_nominal: JointVec::<7>::repeat(f64::NAN),
                }
            }
        }
    }

    /// The plumbing law of `choice` (`None` for the controller) on `model`.
    pub fn plumbing(choice: LawChoice, model: &Model<7>) -> Option<Self> {
        let (damping, push) = match choice {
            LawChoice::Controller => return None,
            LawChoice::JointDamping(d) => (d, None),
            LawChoice::ConstantTorque {
                joint,
                torque,
                damping,
            } => (damping, Some((joint.min(6), torque))),
        };
        Some(Self::JointDamping {
            model: Box::new(model.clone()),
            data: Box::new(Data::new(model)),
            damping,
            push,
        })
    }

    /// The tool pose at the last step's `q` (position, quaternion `[x, y, z, w]`).
    pub fn tool_pose(&self) -> ([f64; 3], [f64; 4]) {
        let t = match self {
            Self::Controller(c) => &c.data().o_t_ee,
            Self::JointDamping { data, .. } => &data.o_t_ee,
        };
        let q = nalgebra::UnitQuaternion::from_rotation_matrix(&t.rotation).coords;
        (t.translation.vector.into(), [q.x, q.y, q.z, q.w])
    }
}
