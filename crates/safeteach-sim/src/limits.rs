//! The `limits` verdict: whether the arm stayed within its joint limits (the model's, i.e. the
//! URDF's `<limit>`), measured on every step:
//!
//! - positions: the plant's `q` (the robot's measured `q` in `teach`) within `[lower, upper]`,
//!   with no tolerance (the controller's joint-limit barrier keeps its own margin inside them);
//! - velocities: `|q̇_j| ≤ velocity_j`, also without tolerance;
//! - effort: the commanded `|τ_j| ≤ effort_j` (gravity included, as the joint must deliver it);
//! - torque rate: the change of the command without gravity from the previous step,
//!   `max_j |τ_j,k − G_j,k − (τ_j,k−1 − G_j,k−1)| / dt` (the controller's
//!   [`safeteach::StepRecord::max_torque_rate`]; a Franka's 1000 Nm/s applies to it, since the
//!   robot adds gravity itself), at most the controller's `torque_rate_limit`.
//!
//! Non-finite states are not judged here: they already make the run unsafe
//! ([`crate::truth::Unsafe::NonFiniteState`]). Like [`crate::truth::TruthBuilder`],
//! [`LimitsBuilder`] takes one step at a time and keeps a bounded state, so the robot's writer
//! thread uses it as the simulator does.

use crate::summary::Verdict;
use safeteach_dynamics::JointLimits;

/// The worst excursion of one kind past a limit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Excess {
    /// The joint (0-based) of the worst step.
    pub joint: usize,
    /// How far past: rad for a position, the ratio to the limit for a velocity or an effort,
    /// Nm/s for the torque rate.
    pub value: f64,
    /// For a position, whether it was the upper limit.
    pub upper: bool,
    /// Time of the worst step (s).
    pub time_s: f64,
    /// Time of the first step past the limit (s).
    pub first_time_s: f64,
    /// Steps past the limit.
    pub steps: usize,
}

impl Excess {
    fn push(slot: &mut Option<Excess>, joint: usize, value: f64, upper: bool, time_s: f64) {
        match slot {
            None => {
                *slot = Some(Excess {
                    joint,
                    value,
                    upper,
                    time_s,
                    first_time_s: time_s,
                    steps: 1,
                })
            }
            Some(e) => {
                e.steps += 1;
                if value > e.value {
                    (e.joint, e.value, e.upper, e.time_s) = (joint, value, upper, time_s);
                }
            }
        }
    }
}

/// The limits of the joints that the verdict checks.
#[derive(Clone, Debug, PartialEq)]
pub struct LimitSpec {
    /// Lower position limits (rad).
    pub lower: Vec<f64>,
    /// Upper position limits (rad).
    pub upper: Vec<f64>,
    /// Velocity limits (rad/s).
    pub velocity: Vec<f64>,
    /// Effort limits (Nm).
    pub effort: Vec<f64>,
    /// Torque-rate limit of the command without gravity (Nm/s).
    pub torque_rate: f64,
}

impl LimitSpec {
    /// A model's joint limits with the controller's torque-rate limit (Nm/s).
    pub fn new<const N: usize>(limits: &JointLimits<N>, torque_rate: f64) -> Self {
        LimitSpec {
            lower: limits.lower.iter().copied().collect(),
            upper: limits.upper.iter().copied().collect(),
            velocity: limits.velocity.iter().copied().collect(),
            effort: limits.effort.iter().copied().collect(),
            torque_rate,
        }
    }
}

/// The limits verdict, one step at a time: [`LimitsBuilder::push`] each step, then
/// [`LimitsBuilder::verdict`].
#[derive(Clone, Debug, PartialEq)]
pub struct LimitsBuilder {
    spec: LimitSpec,
    /// Per joint, its worst position past a limit (rad).
    pub position: Vec<Option<Excess>>,
    /// Per joint, its worst `|q̇_j| / velocity_j` above 1.
    pub velocity: Vec<Option<Excess>>,
    /// Per joint, its worst `|τ_j| / effort_j` above 1.
    pub effort: Vec<Option<Excess>>,
    /// The worst rate of the command without gravity above the limit (Nm/s).
    pub rate: Option<Excess>,
    /// The smallest distance of a joint to its nearer position limit (rad; negative past it),
    /// its joint, whether the upper, and its time (s).
    pub closest: Option<(f64, usize, bool, f64)>,
    /// The largest `|q̇_j| / velocity_j`, and its joint.
    pub max_speed_ratio: Option<(f64, usize)>,
    /// The largest `|τ_j| / effort_j`, and its joint.
    pub max_effort_ratio: Option<(f64, usize)>,
    /// The largest rate of the command without gravity (Nm/s).
    pub max_rate: f64,
}

impl LimitsBuilder {
    /// No step yet.
    pub fn new(spec: LimitSpec) -> Self {
        let n = spec.lower.len();
        LimitsBuilder {
            spec,
            position: vec![None; n],
            velocity: vec![None; n],
            effort: vec![None; n],
            rate: None,
            closest: None,
            max_speed_ratio: None,
            max_effort_ratio: None,
            max_rate: 0.0,
        }
    }

    /// The next step: its time (s), the joint positions (rad) and velocities (rad/s), the
    /// commanded torque with gravity (Nm) and the rate of the command without gravity (Nm/s;
    /// 0 on the first step). Joints beyond the spec's are ignored.
    pub fn push(&mut self, time_s: f64, q: &[f64], qd: &[f64], tau: &[f64], tau_rate: f64) {
        let s = &self.spec;
        for (j, ((&qj, &lower), &upper)) in q.iter().zip(&s.lower).zip(&s.upper).enumerate() {
            let (lo, hi) = (qj - lower, upper - qj);
            if !(lo.is_finite() && hi.is_finite()) {
                continue;
            }
            let (m, upper) = if hi < lo { (hi, true) } else { (lo, false) };
            if self.closest.is_none_or(|c| m < c.0) {
                self.closest = Some((m, j, upper, time_s));
            }
            if m < 0.0 {
                Excess::push(&mut self.position[j], j, -m, upper, time_s);
            }
        }
        ratios(
            qd,
            &s.velocity,
            &mut self.max_speed_ratio,
            &mut self.velocity,
            time_s,
        );
        ratios(
            tau,
            &s.effort,
            &mut self.max_effort_ratio,
            &mut self.effort,
            time_s,
        );
        if tau_rate.is_finite() {
            self.max_rate = self.max_rate.max(tau_rate);
            if tau_rate > s.torque_rate {
                Excess::push(&mut self.rate, 0, tau_rate, false, time_s);
            }
        }
    }

    /// The verdict: it holds when no step was past any limit; the reason gives every kind of
    /// excursion with its worst value, joint (1-based, as the log's columns) and times, or for
    /// a run within the limits how close it came.
    pub fn verdict(&self) -> Verdict {
        let mut failures = Vec::new();
        if let Some((e, also)) = worst_and_others(&self.position) {
            failures.push(format!(
                "joint {} was {:.4} rad past its {} position limit at t = {:.3} s (outside {}{also})",
                e.joint + 1,
                e.value,
                if e.upper { "upper" } else { "lower" },
                e.time_s,
                steps(&e)
            ));
        }
        if let Some((e, also)) = worst_and_others(&self.velocity) {
            failures.push(format!(
                "joint {} moved at {:.4}× its velocity limit at t = {:.3} s (above it {}{also})",
                e.joint + 1,
                e.value,
                e.time_s,
                steps(&e)
            ));
        }
        if let Some((e, also)) = worst_and_others(&self.effort) {
            failures.push(format!(
                "the torque of joint {} reached {:.4}× its effort limit at t = {:.3} s (above it \
                 {}{also})",
                e.joint + 1,
                e.value,
                e.time_s,
                steps(&e)
            ));
        }
        if let Some(e) = &self.rate {
            failures.push(format!(
                "the command without gravity changed at {:.0} Nm/s at t = {:.3} s (above {} Nm/s \
                 {})",
                e.value,
                e.time_s,
                self.spec.torque_rate,
                steps(e)
            ));
        }
        if !failures.is_empty() {
            return Verdict {
                value: false,
                reason: failures.join("; "),
            };
        }
        let Some((m, j, upper, t)) = self.closest else {
            return Verdict {
                value: true,
                reason: "no step".into(),
            };
        };
        let pct = |x: Option<(f64, usize)>| {
            x.map_or("—".into(), |(r, j)| {
                format!("{:.0} % (joint {})", r * 100.0, j + 1)
            })
        };
        Verdict {
            value: true,
            reason: format!(
                "q within the position limits throughout (closest: joint {} {:.4} rad from its \
                 {} limit at t = {t:.3} s); largest |q̇| {} and |τ| {} of the limit; the command \
                 without gravity at most {:.0} Nm/s (limit {} Nm/s)",
                j + 1,
                m,
                if upper { "upper" } else { "lower" },
                pct(self.max_speed_ratio),
                pct(self.max_effort_ratio),
                self.max_rate,
                self.spec.torque_rate
            ),
        }
    }
}

/// Raises the running maximum `max` of the finite `|x_j| / limit_j` and books every joint above 1
/// in `past`.
fn ratios(
    x: &[f64],
    limit: &[f64],
    max: &mut Option<(f64, usize)>,
    past: &mut [Option<Excess>],
    time_s: f64,
) {
    for (j, ((&v, &lim), slot)) in x.iter().zip(limit).zip(past).enumerate() {
        let r = v.abs() / lim;
        if r.is_finite() {
            if max.is_none_or(|m| r > m.0) {
                *max = Some((r, j));
            }
            if r > 1.0 {
                Excess::push(slot, j, r, false, time_s);
            }
        }
    }
}

/// The joint with the worst excursion of one kind, and the others that had one, as "(joint 3
/// on 12 steps from t = … s, joint 5 on 1 step)".
fn worst_and_others(per: &[Option<Excess>]) -> Option<(Excess, String)> {
    let worst = per
        .iter()
        .flatten()
        .copied()
        .reduce(|a, b| if b.value > a.value { b } else { a })?;
    let others: Vec<String> = per
        .iter()
        .flatten()
        .filter(|e| e.joint != worst.joint)
        .map(|e| format!("joint {} {}", e.joint + 1, steps(e)))
        .collect();
    let also = if others.is_empty() {
        String::new()
    } else {
        format!("; also {}", others.join(", "))
    };
    Some((worst, also))
}

/// "on 1 step" or "on N steps from t = … s".
fn steps(e: &Excess) -> String {
    if e.steps == 1 {
        format!("on 1 step at t = {:.3} s", e.first_time_s)
    } else {
        format!("on {} steps from t = {:.3} s", e.steps, e.first_time_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> LimitSpec {
        LimitSpec {
            lower: vec![-1.0, 0.0],
            upper: vec![1.0, 2.0],
            velocity: vec![2.0, 1.0],
            effort: vec![10.0, 5.0],
            torque_rate: 1000.0,
        }
    }

    #[test]
    fn a_run_within_the_limits_holds_and_says_how_close_it_came() {
        let mut b = LimitsBuilder::new(spec());
        b.push(0.0, &[0.0, 1.0], &[0.0, 0.0], &[1.0, 1.0], 0.0);
        b.push(0.001, &[0.9, 1.0], &[1.0, 0.5], &[9.0, 1.0], 500.0);
        // Exactly at a limit is within it.
        b.push(0.002, &[0.95, 2.0], &[2.0, 1.0], &[10.0, 5.0], 1000.0);
        let v = b.verdict();
        assert!(v.value, "{}", v.reason);
        assert!(
            v.reason
                .contains("closest: joint 2 0.0000 rad from its upper limit at t = 0.002 s"),
            "{}",
            v.reason
        );
        assert!(v.reason.contains("|q̇| 100 % (joint 1)"), "{}", v.reason);
        assert!(v.reason.contains("at most 1000 Nm/s"), "{}", v.reason);
    }

    #[test]
    fn every_kind_of_excursion_fails_the_verdict_with_its_worst_step() {
        let mut b = LimitsBuilder::new(spec());
        b.push(0.0, &[0.0, 1.0], &[0.0, 0.0], &[0.0, 0.0], 0.0);
        b.push(0.001, &[0.0, -0.01], &[0.0, 0.0], &[0.0, 0.0], 0.0);
        b.push(0.002, &[0.0, -0.03], &[0.0, 0.0], &[0.0, 0.0], 0.0);
        // Joint 1 past its upper limit on one step, by less than joint 2's worst.
        b.push(0.003, &[1.02, 1.0], &[0.0, 0.0], &[0.0, 0.0], 0.0);
        let v = b.verdict();
        assert!(!v.value);
        let p = b.position[1].unwrap();
        assert_eq!(
            (p.joint, p.upper, p.steps, p.time_s, p.first_time_s),
            (1, false, 2, 0.002, 0.001)
        );
        assert!((p.value - 0.03).abs() < 1e-15, "{p:?}");
        let p0 = b.position[0].unwrap();
        assert_eq!((p0.joint, p0.upper, p0.steps), (0, true, 1));
        // Each joint's own steps and first time, the worst joint first.
        assert_eq!(
            v.reason,
            "joint 2 was 0.0300 rad past its lower position limit at t = 0.002 s (outside on 2 \
             steps from t = 0.001 s; also joint 1 on 1 step at t = 0.003 s)"
        );

        let mut b = LimitsBuilder::new(spec());
        b.push(0.0, &[0.0, 1.0], &[-2.5, 1.2], &[0.0, -6.0], 1500.0);
        let v = b.verdict();
        assert!(!v.value);
        // Velocity: joint 1 at 1.25×, joint 2 at 1.2×: the worse is joint 1.
        assert!(
            v.reason.contains(
                "joint 1 moved at 1.2500× its velocity limit at t = 0.000 s (above it on 1 step \
                 at t = 0.000 s; also joint 2 on 1 step at t = 0.000 s)"
            ),
            "{}",
            v.reason
        );
        assert!(
            v.reason
                .contains("the torque of joint 2 reached 1.2000× its effort limit"),
            "{}",
            v.reason
        );
        assert!(
            v.reason.contains(
                "changed at 1500 Nm/s at t = 0.000 s (above 1000 Nm/s on 1 step at t = 0.000 s)"
            ),
            "{}",
            v.reason
        );
    }

    #[test]
    fn non_finite_values_are_left_to_the_safety_verdict() {
        let mut b = LimitsBuilder::new(spec());
        b.push(
            0.0,
            &[f64::NAN, 1.0],
            &[f64::INFINITY, 0.0],
            &[f64::NAN, 0.0],
            f64::NAN,
        );
        let v = b.verdict();
        assert!(v.value, "{}", v.reason);
        assert_eq!(b.closest.map(|c| c.1), Some(1));
    }
}
