//! The closed loop: plant → sensors → controller step → plant, every control period, and the
//! unperturbed twin run.

use crate::plant::Plant;
use crate::scenario::{ArmParts, Scenario};
use crate::sensors::TorqueSensor;
use nalgebra::Vector3;
use safeteach::{
    Controller, ControllerError, DynamicsForm, ExternalEstimate, StepInput, StepRecord, StepTiming,
    MAX_JOINTS,
};
use safeteach_dynamics::{JointVec, Vec6};
use std::time::Instant;

/// Options of one run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunOptions {
    /// Include the operator (false: the unperturbed twin).
    pub with_operator: bool,
    /// Apply the safety filter (false: the nominal impedance only, to show what the operator
    /// would do without it).
    pub with_filter: bool,
    /// Override the scenario's dynamics form.
    pub form: Option<DynamicsForm>,
    /// Measure the wall time of every step.
    pub time_steps: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            with_operator: true,
            with_filter: true,
            form: None,
            time_steps: true,
        }
    }
}

/// One control period of a run.
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    /// The controller's record.
    pub record: StepRecord,
    /// The controller's wall-clock measurements of the step.
    pub timing: StepTiming,
    /// Joint positions (rad; entries beyond the arm's joints 0, as in every joint array here).
    pub q: Joints,
    /// Joint velocities (rad/s).
    pub qd: Joints,
    /// Commanded torque (Nm).
    pub tau: Joints,
    /// Torque of the nominal impedance at this state ([`safeteach::Controller::nominal_torque`]:
    /// `Jᵀ(k^d − F̂_ext) + G`, plus the null-space posture torque on seven joints) (Nm).
    pub tau_nominal: Joints,
    /// True external wrench at the tool `[N; Nm]`.
    pub fext: Vec6,
    /// Wall time of the controller step (ns), 0 if not measured.
    pub step_ns: u32,
}

/// Joint values of any supported arm: the first `dof` entries are the arm's, the rest 0.
pub type Joints = [f64; MAX_JOINTS];

/// `v` padded with zeros to [`Joints`].
pub fn joints<const N: usize>(v: &JointVec<N>) -> Joints {
    std::array::from_fn(|j| if j < N { v[j] } else { 0.0 })
}

/// The first `N` entries of `v` as a joint vector.
pub fn joint_vec<const N: usize>(v: &Joints) -> JointVec<N> {
    JointVec::<N>::from_fn(|j, _| v[j])
}

/// A whole run.
#[derive(Clone, Debug)]
pub struct RunResult {
    /// Number of joints of the arm.
    pub dof: usize,
    /// One sample per control period.
    pub samples: Vec<Sample>,
    /// The `k_C` the controller used.
    pub k_c: f64,
    /// Wall time of the loop (s).
    pub wall_s: f64,
    /// Set when the plant integration failed (index of the step).
    pub plant_failure: Option<usize>,
}

/// Runs a scenario.
pub fn run(sc: &Scenario, opt: &RunOptions) -> Result<RunResult, ControllerError> {
    crate::with_arm!(&sc.arm, a => run_arm(sc, a, opt))
}

/// `k_C` (54) of a controller model as [`Controller::new`] would estimate it
/// ([`safeteach::estimate_k_c`]), computed once per model and process: the estimate evaluates
/// the dynamics at 1792 states (about 2 ms, a twentieth of a whole 6 s run), and a simulation
/// runs the same model twice (the guided run and its twin), a sweep thousands of times. The
/// model's `Debug` text is the key (it prints every number to the bit). `None` for an estimate
/// that `Settings::validate` would refuse (not positive and finite): the controller then
/// estimates it itself, as without this.
fn k_c_of<const N: usize>(model: &safeteach_dynamics::Model<N>) -> Option<f64> {
    static CACHE: std::sync::Mutex<Vec<(String, f64)>> = std::sync::Mutex::new(Vec::new());
    let key = format!("{model:?}");
    let cached = |c: &[(String, f64)]| c.iter().find(|(k, _)| *k == key).map(|(_, v)| *v);
    if let Some(v) = CACHE.lock().ok().and_then(|c| cached(&c)) {
        return Some(v);
    }
    let v = safeteach::estimate_k_c(model);
    if !(v.is_finite() && v > 0.0) {
        return None;
    }
    if let Ok(mut c) = CACHE.lock() {
        if cached(&c).is_none() {
            c.push((key, v));
        }
    }
    Some(v)
}

/// Runs a scenario on its arm of `N` joints.
fn run_arm<const N: usize>(
    sc: &Scenario,
    arm: &ArmParts<N>,
    opt: &RunOptions,
) -> Result<RunResult, ControllerError> {
    let mut settings = sc.file.controller.clone();
    if let Some(f) = opt.form {
        settings.form = f;
    }
    if settings.k_c.is_none() {
        settings.k_c = k_c_of(&arm.model);
    }
    let dt = settings.dt;
    let obstacles = if opt.with_filter {
        sc.obstacles.clone()
    } else {
        Vec::new()
    };
    let protect: &[safeteach::ProtectedSphere] = if opt.with_filter {
        &sc.file.robot.protect
    } else {
        &[]
    };
    let mut ctrl = Controller::new(arm.model.clone(), settings, &obstacles)?.protect(protect)?;
    let mut plant = Plant::new(arm.plant_model.clone(), arm.q0, sc.file.plant.substeps);
    plant.friction = arm.friction;
    let mut sensor =
        TorqueSensor::<N>::new(sc.file.sensors.clone(), dt, sc.file.seed ^ 0x5e45_0a11);
    let steps = (sc.file.duration / dt).round() as usize;
    let mut samples = Vec::with_capacity(steps);
    let start = Instant::now();
    let mut plant_failure = None;
    for k in 0..steps {
        let t = k as f64 * dt;
        let reference = sc.trajectory.at(t);
        // Moving obstacles: their pose and velocity now.
        if opt.with_filter {
            for (i, v) in sc.obstacle_velocities.iter().enumerate() {
                if *v != Vector3::zeros() {
                    ctrl.set_obstacle(i, sc.obstacle_at(i, t), (*v).into())?;
                }
            }
        }
        // The operator acts on the plant's true tool.
        let (q, qd) = (plant.q, plant.qd);
        let (rho, v, jac) = plant.tool_kinematics();
        let f = if opt.with_operator {
            sc.operator.force(t, &rho, &v)
        } else {
            Vector3::zeros()
        };
        let fext = Vec6::new(f.x, f.y, f.z, 0.0, 0.0, 0.0);
        let tau_ext = jac.tr_mul(&fext);
        let tau_hat = sensor.measure(&tau_ext);
        let input = StepInput {
            time: t,
            q,
            qd,
            external: ExternalEstimate::JointTorque(tau_hat),
            reference,
        };
        let t0 = opt.time_steps.then(Instant::now);
        let cmd = ctrl.step(&input);
        let step_ns = t0.map_or(0, |t0| t0.elapsed().as_nanos().min(u32::MAX as u128) as u32);
        let rec = cmd.record;
        let tau_nominal = ctrl.nominal_torque(&rec);
        samples.push(Sample {
            record: rec,
            timing: cmd.timing,
            q: joints(&q),
            qd: joints(&qd),
            tau: joints(&cmd.tau),
            tau_nominal: joints(&tau_nominal),
            fext,
            step_ns,
        });
        if plant.step(&(cmd.tau + tau_ext), dt).is_err() {
            plant_failure = Some(k);
            break;
        }
    }
    Ok(RunResult {
        dof: N,
        samples,
        k_c: ctrl.k_c(),
        wall_s: start.elapsed().as_secs_f64(),
        plant_failure,
    })
}

#[cfg(test)]
mod tests {
    use super::k_c_of;
    use crate::scenario::Scenario;

    /// The memo gives what the controller would estimate, per model: the six-joint Panda, the
    /// seven-joint one and a six-joint one with a changed link mass each get their own value,
    /// asked twice in turn.
    #[test]
    fn the_memo_is_the_estimate_of_each_model() {
        let six = Scenario::egg().unwrap().arm.six().unwrap().model.clone();
        let seven = safeteach_dynamics::panda::panda7().unwrap();
        let mut bodies = *six.bodies();
        bodies[2].mass *= 1.5;
        let heavier = six.with_bodies(bodies).unwrap();
        for _ in 0..2 {
            for (m6, m7) in [
                (Some(&six), None),
                (None, Some(&seven)),
                (Some(&heavier), None),
            ] {
                let (memo, direct) = match (m6, m7) {
                    (Some(m), _) => (k_c_of(m), safeteach::estimate_k_c(m)),
                    (_, Some(m)) => (k_c_of(m), safeteach::estimate_k_c(m)),
                    _ => unreachable!(),
                };
                assert_eq!(memo, Some(direct));
            }
        }
        assert_ne!(
            safeteach::estimate_k_c(&six),
            safeteach::estimate_k_c(&heavier)
        );
    }
}
