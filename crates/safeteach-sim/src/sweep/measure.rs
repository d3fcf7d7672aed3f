//! Measuring one run: the ground truth of a sweep run, recomputed from the plant's state (forward
//! kinematics and the barrier per step), not from the controller's record.

use super::names::status_bit;
use crate::run::{run, RunOptions};
use crate::scenario::Scenario;
use nalgebra::Vector3;
use safeteach::barrier::sphere::barrier_value;
use safeteach::{DynamicsForm, Obstacle, StepFlags};
use safeteach_dynamics::{forward_kinematics_velocity, Data};
use std::time::Instant;

/// A step closer than `D_s − VIOLATION_TOLERANCE_M` to an obstacle's centre is a violation (m).
pub const VIOLATION_TOLERANCE_M: f64 = 1e-3;

/// Runs one resolved scenario in one form and measures it (the ground truth from the plant's
/// state). `Err` only when the controller cannot be built.
pub fn measure(
    sc: &Scenario,
    form: DynamicsForm,
) -> Result<RunRowCore, safeteach::ControllerError> {
    let t0 = Instant::now();
    let r = run(
        sc,
        &RunOptions {
            with_operator: true,
            with_filter: true,
            form: Some(form),
            time_steps: false,
        },
    )?;
    let a_br = sc.file.controller.a_br;
    let dt = sc.file.controller.dt;
    let spheres: Vec<safeteach::Sphere> = sc
        .obstacles
        .iter()
        .map(|o| match o {
            Obstacle::Sphere(s) => *s,
        })
        .collect();
    let model = &sc.plant_model;
    let eff = model.limits().effort;
    let mut data = Data::new(model);
    let mut c = RunRowCore {
        min_h: f64::INFINITY,
        min_margin: f64::INFINITY,
        min_margin_time: f64::NAN,
        active_time: 0.0,
        min_tank_energy: f64::INFINITY,
        max_tau: 0.0,
        max_effort_ratio: 0.0,
        max_torque_rate: 0.0,
        effort_limit_steps: 0,
        statuses: 0,
        flags: StepFlags::default(),
        non_finite_command: false,
        plant_failure: r.plant_failure,
        violation: false,
        wall_s: 0.0,
    };
    for s in &r.samples {
        forward_kinematics_velocity(model, &mut data, &s.q, &s.qd);
        let rho = data.o_t_ee.translation.vector;
        let v = Vector3::new(
            data.tool_velocity[0],
            data.tool_velocity[1],
            data.tool_velocity[2],
        );
        for sp in &spheres {
            let m = (rho - Vector3::from(sp.center)).norm() - sp.safety_distance;
            if m < c.min_margin || c.min_margin_time.is_nan() {
                c.min_margin = m;
                c.min_margin_time = s.record.time;
            }
            c.min_h = c.min_h.min(barrier_value(sp, a_br, &rho, &v));
        }
        let rec = &s.record;
        if rec.active() {
            c.active_time += dt;
        }
        c.min_tank_energy = c.min_tank_energy.min(rec.tank_energy);
        if !s.tau.iter().all(|x| x.is_finite()) {
            c.non_finite_command = true;
        }
        c.max_tau = c.max_tau.max(s.tau.amax());
        for i in 0..6 {
            if eff[i].is_finite() && eff[i] > 0.0 {
                c.max_effort_ratio = c.max_effort_ratio.max(s.tau[i].abs() / eff[i]);
            }
        }
        c.max_torque_rate = c.max_torque_rate.max(rec.max_torque_rate);
        if rec.flags.has(StepFlags::EFFORT_LIMIT) {
            c.effort_limit_steps += 1;
        }
        c.statuses |= status_bit(rec.status);
        c.flags.set(rec.flags.0);
    }
    c.violation = c.min_margin < -VIOLATION_TOLERANCE_M
        || c.min_margin.is_nan()
        || c.non_finite_command
        || c.plant_failure.is_some();
    c.wall_s = t0.elapsed().as_secs_f64();
    Ok(c)
}

/// The measured part of a [`super::RunRow`] (everything but the draw).
#[derive(Clone, Debug, PartialEq)]
pub struct RunRowCore {
    /// Smallest `h` (31) over steps and obstacles, from the plant's state (m/s).
    pub min_h: f64,
    /// Smallest `‖Δρ‖ − D_s` over steps and obstacles, from the plant's state (m).
    pub min_margin: f64,
    /// Time of the smallest margin (s).
    pub min_margin_time: f64,
    /// Time the safety constraint changed the command (s).
    pub active_time: f64,
    /// Smallest tank energy (J).
    pub min_tank_energy: f64,
    /// Largest `|τᵢ|` of the command (Nm).
    pub max_tau: f64,
    /// Largest `|τᵢ| / τ_max,i` (1 = at the effort limit).
    pub max_effort_ratio: f64,
    /// Largest `|τ̇ᵢ|` ([`safeteach::StepRecord::max_torque_rate`], Nm/s).
    pub max_torque_rate: f64,
    /// Steps flagged `effort_limit`.
    pub effort_limit_steps: usize,
    /// Bit set of the statuses seen ([`super::status_names`]).
    pub statuses: u32,
    /// Union of the flags seen.
    pub flags: StepFlags,
    /// Some command was not finite.
    pub non_finite_command: bool,
    /// The plant's integration failed (at this step).
    pub plant_failure: Option<usize>,
    /// The run violated safety (see the module documentation).
    pub violation: bool,
    /// Wall time of the run (s; in a [`super::RunRow`], resolving the drawn scenario included).
    pub wall_s: f64,
}
