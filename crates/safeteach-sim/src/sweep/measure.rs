//! Measuring one run: the ground truth of a sweep run, recomputed from the plant's state (forward
//! kinematics and the barrier per step), not from the controller's record.

use super::statuses::status_bit;
use crate::limits::{LimitSpec, LimitsBuilder};
use crate::run::{run, RunOptions};
use crate::scenario::Scenario;
use crate::truth::RunTruth;
use safeteach::{DynamicsForm, StepFlag, StepFlags};
use std::time::Instant;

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
    let dt = sc.file.controller.dt;
    let truth = RunTruth::measure(sc, &r);
    let mut c = RunRowCore {
        min_h: truth.min_h.map_or(f64::INFINITY, |b| b.h),
        min_margin: truth.closest.map_or(f64::INFINITY, |a| a.margin_m),
        min_margin_time: truth.closest.map_or(f64::NAN, |a| a.time_s),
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
        min_joint_margin: f64::INFINITY,
        max_speed_ratio: 0.0,
        passive: crate::summary::passivity(&r.samples, sc.file.controller.tank.lower_bound).value,
    };
    // The joints against the plant's limits, by the summary's accumulator (crate::limits).
    let spec = crate::with_arm!(&sc.arm, a => {
        LimitSpec::new(a.plant_model.limits(), sc.file.controller.torque_rate_limit)
    });
    let mut limits = LimitsBuilder::new(spec);
    for s in &r.samples {
        let rec = &s.record;
        if rec.active() {
            c.active_time += dt;
        }
        c.min_tank_energy = c.min_tank_energy.min(rec.tank_energy);
        if !s.tau.iter().all(|x| x.is_finite()) {
            c.non_finite_command = true;
        }
        c.max_tau = c.max_tau.max(s.tau.iter().fold(0.0, |m, x| m.max(x.abs())));
        c.max_torque_rate = c.max_torque_rate.max(rec.max_torque_rate);
        if rec.flags.contains(StepFlag::EffortLimit) {
            c.effort_limit_steps += 1;
        }
        c.statuses |= status_bit(rec.status);
        c.flags |= rec.flags;
        limits.push(rec.time, &s.q, &s.qd, &s.tau, rec.max_torque_rate);
    }
    c.min_joint_margin = limits.closest.map_or(f64::INFINITY, |m| m.0);
    c.max_speed_ratio = limits.max_speed_ratio.map_or(0.0, |m| m.0);
    c.max_effort_ratio = limits.max_effort_ratio.map_or(0.0, |m| m.0);
    // One definition of safe (crate::truth): an intrusion beyond the tolerance, a non-finite
    // state or command, a fault, a plant failure or a truncated run.
    c.violation = !truth.safety().is_safe();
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
    /// Smallest distance of a joint to its nearer position limit over the steps (rad; negative
    /// past it), from the plant's state.
    pub min_joint_margin: f64,
    /// Largest `|q̇_j| / q̇_max,j` over the steps (1 = at the velocity limit).
    pub max_speed_ratio: f64,
    /// The passivity verdict of the run ([`crate::summary::passivity`], as `simulate`'s).
    pub passive: bool,
}

#[cfg(test)]
mod tests {
    use super::measure;
    use crate::scenario::Scenario;
    use crate::simulate::simulate;
    use crate::summary::summary;
    use safeteach::DynamicsForm;

    /// A sweep run's joint-limit and passivity columns are the summary's numbers of the same run
    /// (one accumulator, `crate::limits`, and one verdict, `summary::passivity`, over the same
    /// steps).
    #[test]
    fn the_joint_columns_are_the_summarys() {
        let sc = Scenario::egg().unwrap();
        let row = measure(&sc, DynamicsForm::Exact).unwrap();
        let s = summary(&simulate(&sc, |_| {}).unwrap(), &sc);
        assert_eq!(Some(row.min_joint_margin), s.min_joint_margin_rad);
        assert_eq!(Some(row.max_speed_ratio), s.max_joint_speed_ratio);
        assert_eq!(row.passive, s.passive.value);
        assert!(
            row.min_joint_margin > 0.0 && row.max_speed_ratio < 1.0,
            "{row:?}"
        );
    }
}
