//! Embedding the controller in a 1 kHz control loop, without the simulator.
//!
//! The robot here is a stand-in: the model's own forward dynamics, integrated in small
//! sub-steps, which (like a Franka arm) adds its gravity compensation itself. A person pushes
//! the tool with up to 15 N towards a spherical obstacle for a second; the safety filter keeps the tool
//! out of it, and the tool springs back to the reference once the push stops.
//!
//! Run with `cargo run -p safeteach --example control_loop --release`.

use nalgebra::{UnitQuaternion, Vector3};
use safeteach::{
    Controller, ExternalEstimate, Obstacle, Reference, Settings, Sphere, StepFlag, StepInput,
    StepStatus,
};
use safeteach_dynamics::{
    forward_dynamics, forward_kinematics, gravity, panda, tool_jacobian, Data, JointVec, Model,
    Vec6,
};
use std::error::Error;

/// The stand-in robot: joint state, integrated with semi-implicit Euler on the model's forward
/// dynamics (`SUBSTEPS` per control period).
struct Robot {
    model: Model<6>,
    data: Data<6>,
    q: JointVec<6>,
    qd: JointVec<6>,
}

impl Robot {
    const SUBSTEPS: usize = 10;

    /// The joint torque that an external wrench `[N; Nm]` at the tool causes, `Jᵀ F`.
    fn external_torque(&mut self, wrench: &Vec6) -> JointVec<6> {
        forward_kinematics(&self.model, &mut self.data, &self.q);
        tool_jacobian(&self.model, &mut self.data);
        self.data.jacobian.tr_mul(wrench)
    }

    /// Applies the commanded torque (without gravity, as a Franka takes it) plus the external
    /// joint torque for one control period `dt`.
    fn apply(&mut self, tau_without_gravity: &JointVec<6>, tau_ext: &JointVec<6>, dt: f64) {
        let h = dt / Self::SUBSTEPS as f64;
        for _ in 0..Self::SUBSTEPS {
            // The robot compensates its own gravity, as Franka's controller does.
            forward_kinematics(&self.model, &mut self.data, &self.q);
            gravity(&self.model, &mut self.data);
            let tau = tau_without_gravity + self.data.gravity + tau_ext;
            let qdd = forward_dynamics(&self.model, &mut self.data, &self.q, &self.qd, &tau)
                .expect("the Panda's mass matrix is positive definite");
            self.qd += qdd * h;
            self.q += self.qd * h;
        }
    }
}

fn main() -> Result<(), Box<dyn Error>> {
    use std::f64::consts::PI;
    // Built once, before the loop: the model, the settings (the paper's defaults) and the
    // obstacles. This is the only place that may allocate or fail.
    let model = panda::panda6()?;
    let settings = Settings::default();
    let dt = settings.dt; // 1 ms
    let q0 = JointVec::<6>::new(0.0, -PI / 4.0, 0.0, -3.0 * PI / 4.0, 0.0, PI / 2.0);

    // Hold the start pose; an obstacle 12 cm to the side of the tool, 5 cm safety distance.
    let mut data = Data::new(&model);
    forward_kinematics(&model, &mut data, &q0);
    let tool = data.o_t_ee.translation.vector;
    let reference = Reference {
        position: tool,
        orientation: UnitQuaternion::from_rotation_matrix(&data.o_t_ee.rotation),
        twist: Vec6::zeros(),
    };
    let obstacle = Obstacle::Sphere(Sphere {
        center: (tool + Vector3::new(0.0, 0.12, 0.0)).into(),
        safety_distance: 0.05,
    });
    let mut controller = Controller::new(model.clone(), settings, &[obstacle])?;
    let mut robot = Robot {
        model,
        data,
        q: q0,
        qd: JointVec::zeros(),
    };

    let (mut constrained, mut faults, mut min_margin) = (0usize, 0usize, f64::INFINITY);
    for k in 0..2000 {
        let time = k as f64 * dt;
        // The person pushes the tool towards the obstacle from 0.2 s to 1.2 s (ramped over
        // 0.1 s: a hand does not apply a force step).
        let push = 15.0 * ((time - 0.2).min(1.2 - time) / 0.1).clamp(0.0, 1.0);
        let tau_ext = robot.external_torque(&Vec6::new(0.0, push, 0.0, 0.0, 0.0, 0.0));

        // One step: the measured joint state, the external-force estimate (here the exact
        // external joint torque; on a Franka, `O_F_ext_hat_K` or `tau_ext_hat_filtered`) and
        // the reference. `step` never allocates, never panics and always returns a finite
        // torque.
        let cmd = controller.step(&StepInput {
            time,
            q: robot.q,
            qd: robot.qd,
            external: ExternalEstimate::JointTorque(tau_ext),
            reference,
        });

        // What the step reports: a status and flags.
        let rec = &cmd.record;
        match rec.status {
            StepStatus::Nominal => {}
            StepStatus::Constrained => constrained += 1,
            // The safe command (gravity compensation and joint damping) was sent.
            StepStatus::Fault(reason) => {
                faults += 1;
                eprintln!("t = {time:.3} s: fault {reason}");
            }
        }
        if rec.flags.contains(StepFlag::TankLimit) {
            eprintln!("t = {time:.3} s: passivity not certified this step");
        }
        min_margin = min_margin.min(rec.min_margin());
        if k % 200 == 0 {
            println!(
                "t = {time:.1} s  {:<11}  margin {:+6.1} mm  tank {:.3} J  flags [{}]",
                rec.status,
                rec.min_margin() * 1e3,
                rec.tank_energy,
                rec.flags
            );
        }

        // A Franka takes the torque without gravity (`tau_without_gravity`); a robot that does
        // not compensate gravity itself takes `cmd.tau`.
        robot.apply(&cmd.tau_without_gravity, &tau_ext, dt);
    }
    println!(
        "2000 steps: {constrained} constrained, {faults} faults, closest approach {:+.1} mm \
         beyond the safety distance",
        min_margin * 1e3
    );
    Ok(())
}
