//! The summary of a simulation ([`Summary`], written as `summary.json`) with its three verdicts.
//!
//! The keys of `summary.json` are an interface: `docs/summary-keys.md` lists each with its type,
//! unit and meaning, and a test checks that the list and the serialised [`Summary`] agree. The
//! file's keys are sorted (it is written through a [`serde_json::Value`], whose maps are ordered
//! by key), whatever the order of the fields here. Numbers that do not exist (no obstacle, no
//! regular step) or are not finite are `null`, that is [`None`].

use crate::limits::{LimitSpec, LimitsBuilder};
use crate::output::{io_error, OutputError};
use crate::run::Sample;
use crate::scenario::Scenario;
use crate::simulate::Simulation;
use crate::truth::{expected_steps, Approach, RunTruth, Safety, Unsafe};
use safeteach::{DynamicsForm, Obstacle, StepFlag, StepFlags, StepRecord, StepStatus};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Tolerance of the `passive` verdict on the tank's lower bound (J), for rounding only.
pub const TANK_TOLERANCE_J: f64 = 1e-9;

/// A verdict: whether it holds, and one line saying why (or the first time it failed).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Verdict {
    /// Whether the verdict holds.
    pub value: bool,
    /// Why; for a failing verdict each failure with its first time, `; `-separated.
    pub reason: String,
}

/// Where the scenario came from.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScenarioInfo {
    /// The scenario's `name`.
    pub name: String,
    /// The file it was read from (or `built-in …`).
    pub source: String,
    /// Its one-line description.
    pub description: String,
}

/// The shape of an obstacle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// A sphere of radius `D_s` around a centre.
    Sphere,
    /// A half-space.
    Plane,
    /// A capsule.
    Capsule,
    /// A box.
    Box,
}

impl Shape {
    /// The shape of `o`.
    pub fn of(o: &Obstacle) -> Self {
        match o {
            Obstacle::Sphere(_) => Shape::Sphere,
            Obstacle::Plane(_) => Shape::Plane,
            Obstacle::Capsule(_) => Shape::Capsule,
            Obstacle::Cuboid(_) => Shape::Box,
        }
    }

    /// Its name in scenario files.
    pub fn as_str(self) -> &'static str {
        match self {
            Shape::Sphere => "sphere",
            Shape::Plane => "plane",
            Shape::Capsule => "capsule",
            Shape::Box => "box",
        }
    }
}

/// The smallest margin `‖Δρ‖ − D_s` and when (flattened into its parent's keys).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MinMargin {
    /// Smallest `‖ρ − ρ_o‖ − D_s` (m).
    pub min_margin_m: Option<f64>,
    /// Time of that step (s).
    pub min_margin_time_s: Option<f64>,
    /// The body that came closest (`tool`, or a protected sphere's name); absent when the tool
    /// is the only body.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_margin_body: Option<String>,
}

impl MinMargin {
    /// The margin of `a`, naming its body when the run has more than the tool.
    pub fn of(a: Option<Approach>, bodies: &[String]) -> Self {
        MinMargin {
            min_margin_m: a.and_then(|a| finite(a.margin_m)),
            min_margin_time_s: a.and_then(|a| finite(a.time_s)),
            min_margin_body: a
                .filter(|_| bodies.len() > 1)
                .and_then(|a| bodies.get(a.body).cloned()),
        }
    }
}

/// The closest approach of one body to one obstacle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BodyClearance {
    /// The body (`tool`, or a protected sphere's name).
    pub body: String,
    /// Its closest approach.
    #[serde(flatten)]
    pub closest: MinMargin,
}

/// One obstacle and the guided run's closest approach to it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObstacleSummary {
    /// Its shape.
    pub shape: Shape,
    /// Centre `ρ_o` (m, base frame): of a sphere or a box; the middle of a capsule's axis; a
    /// plane's point.
    pub center_m: [f64; 3],
    /// Safety distance `D_s` (25) (m) of a sphere; a capsule's radius; 0 for a plane or a box
    /// (the barrier keeps the tool outside the region itself).
    pub safety_distance_m: f64,
    /// The whole obstacle as the controller has it (the scenario's fields, resolved); absent in
    /// summaries written before obstacles had other shapes than spheres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geometry: Option<Obstacle>,
    /// Closest approach of the guided run to this obstacle.
    #[serde(flatten)]
    pub closest: MinMargin,
    /// Each body's closest approach to it, when the arm has protected spheres.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub per_body: Vec<BodyClearance>,
}

/// A run of consecutive constrained steps `[t0, t1]` (s): `t0` the first step's time, `t1` the
/// last step's time plus `dt`. In JSON a two-element array.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interval(pub f64, pub f64);

impl Interval {
    /// Start (s).
    pub fn start(&self) -> f64 {
        self.0
    }
    /// End (s).
    pub fn end(&self) -> f64 {
        self.1
    }
}

/// The range of the virtual stiffness `K'` and damping `D'` (translational diagonal) over the
/// steps that did not fault (flattened into the summary's keys).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StiffnessRange {
    /// Translational diagonal of the nominal `K` (N/m).
    pub k_nominal: [f64; 3],
    /// Smallest entry of `K'` (N/m).
    pub k_min: Option<f64>,
    /// Largest entry of `K'` (N/m).
    pub k_max: Option<f64>,
    /// Largest entry of `D'` (N·s/m).
    pub d_max: Option<f64>,
}

/// Nearest-rank percentiles of a duration (ns); all `None` with a `note` when not measured.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median.
    pub p50: Option<u32>,
    /// 99th percentile.
    pub p99: Option<u32>,
    /// Largest.
    pub max: Option<u32>,
    /// `not measured` when every value was 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

impl Percentiles {
    /// p50, p99 and max of a list of durations (nearest-rank percentiles); `None`s and a note if
    /// empty or all zero (not measured).
    pub fn of(mut v: Vec<u32>) -> Self {
        if v.iter().all(|x| *x == 0) {
            return Percentiles {
                p50: None,
                p99: None,
                max: None,
                note: Some("not measured".into()),
            };
        }
        v.sort_unstable();
        let rank = |p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Percentiles {
            p50: Some(rank(0.50)),
            p99: Some(rank(0.99)),
            max: Some(v[v.len() - 1]),
            note: None,
        }
    }
}

/// The unguided twin's numbers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TwinSummary {
    /// Its closest approach over steps and obstacles.
    #[serde(flatten)]
    pub closest: MinMargin,
    /// Its smallest `h` (m/s).
    pub min_h: Option<f64>,
    /// Time its constraint was active (s).
    pub active_time_s: f64,
}

/// The summary of a simulation; `summary.json` (keys in `docs/summary-keys.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The scenario's name.
    pub name: String,
    /// The scenario and where it came from.
    pub scenario: ScenarioInfo,
    /// Dynamics form of the safety constraint.
    pub form: DynamicsForm,
    /// Seed of the random streams.
    pub seed: u64,
    /// Control period (s).
    pub dt_s: f64,
    /// Number of steps simulated.
    pub steps: usize,
    /// Simulated time (s).
    pub duration_s: f64,
    /// The obstacles, with the closest approach to each.
    pub obstacles: Vec<ObstacleSummary>,
    /// Smallest `h` (31) over steps and obstacles (m/s).
    pub min_h: Option<f64>,
    /// Time of the smallest `h` (s).
    pub min_h_time_s: Option<f64>,
    /// Smallest margin over steps and obstacles.
    #[serde(flatten)]
    pub closest: MinMargin,
    /// Runs of consecutive constrained steps.
    pub active_intervals: Vec<Interval>,
    /// Number of constrained steps.
    pub active_steps: usize,
    /// `active_steps · dt` (s).
    pub active_time_s: f64,
    /// `K'` and `D'` ranges.
    #[serde(flatten)]
    pub stiffness: StiffnessRange,
    /// Smallest tank energy (J).
    pub min_tank_energy: Option<f64>,
    /// The tank's lower bound `δ` (J).
    pub delta: f64,
    /// Largest `|τ_j|` (Nm).
    pub max_abs_tau: Option<f64>,
    /// Largest `|τ̇_j|` (Nm/s).
    pub max_abs_tau_rate: Option<f64>,
    /// Steps flagged `effort_limit`.
    pub effort_limit_exceeded_steps: usize,
    /// Wall time of the QP per step (ns).
    pub qp_time_ns: Percentiles,
    /// Wall time of the controller step (ns).
    pub step_time_ns: Percentiles,
    /// Names of the flags set in at least one step.
    pub flags_seen: Vec<String>,
    /// Number of steps per status name.
    pub statuses_seen: BTreeMap<String, usize>,
    /// `k_C` of (54).
    pub k_c: Option<f64>,
    /// Wall time of the simulation (s).
    pub wall_s: f64,
    /// When the plant's integration failed (s).
    pub plant_failure_time_s: Option<f64>,
    /// The unguided twin.
    pub unguided: TwinSummary,
    /// The safety verdict ([`crate::truth::RunTruth::safety`]).
    pub safe: Verdict,
    /// The passivity verdict ([`passivity`]).
    pub passive: Verdict,
    /// The joint-limits verdict ([`crate::limits`]: positions, velocities, effort and torque
    /// rate on every step); absent (`None`) only in summaries written before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limits: Option<Verdict>,
    /// The smallest distance of a joint to its nearer position limit (rad; negative past it).
    #[serde(default)]
    pub min_joint_margin_rad: Option<f64>,
    /// The largest `|q̇_j| / velocity_j` (1 at the limit).
    #[serde(default)]
    pub max_joint_speed_ratio: Option<f64>,
}

impl Summary {
    /// Whether every verdict holds (an old summary without `limits` is judged on the two it
    /// has).
    pub fn verdicts_hold(&self) -> bool {
        self.verdicts().iter().all(|(_, v)| v.value)
    }

    /// The verdicts by name: `safe`, `passive`, then `limits` (when the summary has it).
    pub fn verdicts(&self) -> Vec<(&'static str, &Verdict)> {
        let mut v = vec![("safe", &self.safe), ("passive", &self.passive)];
        if let Some(l) = &self.limits {
            v.push(("limits", l));
        }
        v
    }

    /// The summary as a JSON value (maps ordered by key, non-finite numbers `null`).
    pub fn to_json(&self) -> Result<serde_json::Value, serde_json::Error> {
        serde_json::to_value(self)
    }
}

/// `Some(x)` for a finite `x`.
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// Merges the steps whose status is [`StepStatus::Constrained`] into intervals `[t0, t1]`: `t0` is
/// the time of the first step of a run of consecutive constrained steps, `t1` the time of its last
/// plus `dt` (its command holds until then), so the lengths add up to the active time.
pub fn active_intervals(samples: &[Sample], dt: f64) -> Vec<[f64; 2]> {
    let mut iv = ActiveIntervals::new(dt);
    for s in samples {
        iv.push(&s.record);
    }
    iv.intervals
}

/// The passivity verdict of a run: the tank never below `delta` (with [`TANK_TOLERANCE_J`]) and
/// no step flagged `tank_limit` (a step flagged `decomposition_failed` booked the correction's
/// power directly and is passive; the reason counts them).
pub fn passivity(s: &[Sample], delta: f64) -> Verdict {
    let mut p = Passivity::new(delta);
    for x in s {
        p.push(&x.record);
    }
    p.verdict()
}

/// The passivity verdict's reason for `count` steps flagged `tank_limit` from `t` (s), `held`
/// of them with a torque or torque-rate row active: there the command was held at the arm's
/// limits, and the tank is charged for what the limits took from the impedance; and the steps
/// flagged `beyond_strength` if there were any (docs/findings.md, "Forces beyond the arm's
/// strength").
pub fn tank_limit_reason(t: f64, count: usize, held: usize, beyond: &BeyondStrength) -> String {
    let held = match held {
        0 => String::new(),
        h => format!(
            "; on {h} of them a torque or torque-rate row was active (torque_limit_active): the \
             command was held at the arm's limits, and the tank pays for what they take from \
             the impedance"
        ),
    };
    format!(
        "the tank could not pay for the step's booking: first tank_limit at t = {t:.3} s \
         ({count} steps{held}){}",
        beyond.reason()
    )
}

/// The steps flagged `beyond_strength` (the estimated push more than the arm can hold within
/// its effort limits), one step at a time: how many, the first and the last (s).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BeyondStrength {
    /// Steps flagged.
    pub steps: usize,
    /// The first and the last flagged step's time (s).
    pub span: Option<(f64, f64)>,
}

impl BeyondStrength {
    /// The next step's record.
    pub fn push(&mut self, r: &StepRecord) {
        if r.flags.contains(StepFlag::BeyondStrength) {
            self.steps += 1;
            let span = self.span.get_or_insert((r.time, r.time));
            span.1 = r.time;
        }
    }

    /// What a verdict's reason adds: empty without such a step.
    pub fn reason(&self) -> String {
        match self.span {
            None => String::new(),
            Some((a, b)) => format!(
                "; the estimated push was more than the arm can hold within its effort limits \
                 on {} steps from t = {a:.3} s to {b:.3} s (beyond_strength): no command within \
                 the limits resists it, and nothing is guaranteed against it",
                self.steps
            ),
        }
    }
}

/// [`active_intervals`] one step at a time.
#[derive(Clone, Debug, PartialEq)]
pub struct ActiveIntervals {
    dt: f64,
    prev_active: bool,
    /// The intervals so far.
    pub intervals: Vec<[f64; 2]>,
}

impl ActiveIntervals {
    /// No step yet; control period `dt` (s).
    pub fn new(dt: f64) -> Self {
        ActiveIntervals {
            dt,
            prev_active: false,
            intervals: Vec::new(),
        }
    }

    /// The next step's record.
    pub fn push(&mut self, r: &StepRecord) {
        let a = r.active();
        let t = r.time;
        if a {
            match (self.prev_active, self.intervals.last_mut()) {
                (true, Some(iv)) => iv[1] = t + self.dt,
                _ => self.intervals.push([t, t + self.dt]),
            }
        }
        self.prev_active = a;
    }
}

/// [`passivity`] one step at a time: the tank's minimum and the first steps that fail it.
#[derive(Clone, Debug, PartialEq)]
pub struct Passivity {
    delta: f64,
    /// The first step's time (s): where the minimum is reported when no tank energy is smaller
    /// than infinity.
    first_time: Option<f64>,
    /// The smallest tank energy (J) and the time of the first step with it.
    tank_min: (f64, Option<f64>),
    /// The first step below `δ − TANK_TOLERANCE_J`: its time and energy.
    below: Option<(f64, f64)>,
    /// The first step flagged `tank_limit` (its time) and how many were.
    tank_limit: (Option<f64>, usize),
    /// Of those, the steps on which a torque or torque-rate row was active.
    tank_limit_at_torque_limits: usize,
    /// Steps flagged `decomposition_failed`.
    decomposition_failed: usize,
    /// Steps flagged `beyond_strength`.
    beyond_strength: BeyondStrength,
}

impl Passivity {
    /// No step yet; the tank's lower bound `delta` (J).
    pub fn new(delta: f64) -> Self {
        Passivity {
            delta,
            first_time: None,
            tank_min: (f64::INFINITY, None),
            below: None,
            tank_limit: (None, 0),
            tank_limit_at_torque_limits: 0,
            decomposition_failed: 0,
            beyond_strength: BeyondStrength::default(),
        }
    }

    /// The next step's record.
    pub fn push(&mut self, r: &StepRecord) {
        self.first_time.get_or_insert(r.time);
        if r.tank_energy < self.tank_min.0 {
            self.tank_min = (r.tank_energy, Some(r.time));
        }
        if self.below.is_none() && r.tank_energy < self.delta - TANK_TOLERANCE_J {
            self.below = Some((r.time, r.tank_energy));
        }
        if r.flags.contains(StepFlag::TankLimit) {
            self.tank_limit.0.get_or_insert(r.time);
            self.tank_limit.1 += 1;
            self.tank_limit_at_torque_limits +=
                usize::from(r.flags.contains(StepFlag::TorqueLimitActive));
        }
        if r.flags.contains(StepFlag::DecompositionFailed) {
            self.decomposition_failed += 1;
        }
        self.beyond_strength.push(r);
    }

    /// The verdict of the steps pushed.
    pub fn verdict(&self) -> Verdict {
        let delta = self.delta;
        let mut reasons = Vec::new();
        if let Some((t, e)) = self.below {
            reasons.push(format!(
                "the tank fell below δ = {delta} J at t = {t:.3} s ({e} J)"
            ));
        }
        if let (Some(t), count) = self.tank_limit {
            reasons.push(tank_limit_reason(
                t,
                count,
                self.tank_limit_at_torque_limits,
                &self.beyond_strength,
            ));
        }
        if !reasons.is_empty() {
            return Verdict {
                value: false,
                reason: reasons.join("; "),
            };
        }
        let direct = match self.decomposition_failed {
            0 => String::new(),
            count => format!(
                " ({count} steps without a variation (51) booked the correction's power directly)"
            ),
        };
        let (tank_min, at) = self.tank_min;
        Verdict {
            value: true,
            reason: format!(
                "tank ≥ δ = {delta} J throughout (min {tank_min:.4} J at t = {:.3} s); no step \
                 flagged tank_limit{direct}",
                at.or(self.first_time).unwrap_or(0.0)
            ),
        }
    }
}

/// The statistics of a run's controller records that `summary.json` reports, accumulated one
/// step at a time (the simulator's summary and the robot's share them): the active steps and
/// intervals, the range of `K'` and `D'` over the steps that did not fault (a fault's record
/// holds zeros), the smallest tank energy, the largest `|τ_j|` and `|τ̇_j|`, the flags and
/// statuses seen, the steps flagged `effort_limit`, and the passivity verdict.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordStats {
    /// Steps pushed.
    pub steps: usize,
    /// Constrained steps.
    pub active_steps: usize,
    /// The active intervals.
    pub intervals: ActiveIntervals,
    k_min: f64,
    k_max: f64,
    d_max: f64,
    tank_min: f64,
    max_abs_tau: f64,
    max_rate: f64,
    /// The flags set in at least one step.
    pub flags: StepFlags,
    /// Steps per status name.
    pub statuses: BTreeMap<&'static str, usize>,
    /// Steps flagged `effort_limit`.
    pub effort_limit_steps: usize,
    /// Steps flagged `obstacle_relaxed` (no command within the hard rows met the obstacle
    /// rows), and the time of the first (s).
    pub obstacle_relaxed: (usize, Option<f64>),
    /// The passivity verdict's state.
    pub passivity: Passivity,
}

impl RecordStats {
    /// No step yet: control period `dt` (s), the tank's lower bound `delta` (J).
    pub fn new(dt: f64, delta: f64) -> Self {
        RecordStats {
            steps: 0,
            active_steps: 0,
            intervals: ActiveIntervals::new(dt),
            k_min: f64::INFINITY,
            k_max: f64::NEG_INFINITY,
            d_max: f64::NEG_INFINITY,
            tank_min: f64::INFINITY,
            max_abs_tau: 0.0,
            max_rate: 0.0,
            flags: StepFlags::default(),
            statuses: BTreeMap::new(),
            effort_limit_steps: 0,
            obstacle_relaxed: (0, None),
            passivity: Passivity::new(delta),
        }
    }

    /// The next step: its record and its commanded torque (Nm).
    pub fn push(&mut self, r: &StepRecord, tau: &[f64]) {
        self.steps += 1;
        self.active_steps += usize::from(r.active());
        self.intervals.push(r);
        if !matches!(r.status, StepStatus::Fault(_)) {
            for i in 0..3 {
                self.k_min = self.k_min.min(r.k_prime[(i, i)]);
                self.k_max = self.k_max.max(r.k_prime[(i, i)]);
                self.d_max = self.d_max.max(r.d_prime[(i, i)]);
            }
        }
        if r.tank_energy < self.tank_min {
            self.tank_min = r.tank_energy;
        }
        self.max_abs_tau = tau.iter().fold(self.max_abs_tau, |m, x| m.max(x.abs()));
        self.max_rate = self.max_rate.max(r.max_torque_rate);
        self.flags |= r.flags;
        *self.statuses.entry(r.status.as_str()).or_default() += 1;
        self.effort_limit_steps += usize::from(r.flags.contains(StepFlag::EffortLimit));
        if r.flags.contains(StepFlag::ObstacleRelaxed) {
            self.obstacle_relaxed.0 += 1;
            self.obstacle_relaxed.1.get_or_insert(r.time);
        }
        self.passivity.push(r);
    }

    /// The records of `samples` with their torques.
    pub fn of(samples: &[Sample], dt: f64, delta: f64) -> Self {
        let mut st = RecordStats::new(dt, delta);
        for s in samples {
            st.push(&s.record, &s.tau);
        }
        st
    }

    /// The safety verdict of `safety` with these records: for a run with an intrusion, the
    /// reason also says when the obstacle rows had to be relaxed (`obstacle_relaxed`: no
    /// command within the effort and rate rows met them, i.e. the arm could not resist what
    /// pushed it there), since that, not the filter, is then the cause.
    pub fn safety_verdict(&self, safety: &Safety) -> Verdict {
        let mut reason = safety.reason();
        let intrusion = safety
            .failures
            .iter()
            .any(|u| matches!(u, Unsafe::Intrusion(_)));
        if let (true, (n, Some(t))) = (intrusion, self.obstacle_relaxed) {
            reason += &format!(
                "; the obstacle rows were relaxed on {n} steps from t = {t:.3} s \
                 (obstacle_relaxed): no command within the effort and rate limits could \
                 meet them: what pushed the arm there exceeded what it can resist within \
                 those limits"
            );
        }
        if intrusion {
            reason += &self.passivity.beyond_strength.reason();
        }
        Verdict {
            value: safety.is_safe(),
            reason,
        }
    }

    /// The range of `K'` and `D'` with the nominal `K` (translational diagonal, N/m).
    pub fn stiffness(&self, k_nominal: [f64; 3]) -> StiffnessRange {
        StiffnessRange {
            k_nominal,
            k_min: finite(self.k_min),
            k_max: finite(self.k_max),
            d_max: finite(self.d_max),
        }
    }

    /// The smallest tank energy (J).
    pub fn min_tank_energy(&self) -> Option<f64> {
        finite(self.tank_min)
    }

    /// The largest `|τ_j|` (Nm).
    pub fn max_abs_tau(&self) -> Option<f64> {
        finite(self.max_abs_tau)
    }

    /// The largest `|τ̇_j|` (Nm/s).
    pub fn max_abs_tau_rate(&self) -> Option<f64> {
        finite(self.max_rate)
    }

    /// The active intervals as `summary.json` has them.
    pub fn active_intervals(&self) -> Vec<Interval> {
        self.intervals
            .intervals
            .iter()
            .map(|&[a, b]| Interval(a, b))
            .collect()
    }

    /// The names of the flags seen.
    pub fn flags_seen(&self) -> Vec<String> {
        self.flags.iter().map(|f| f.as_str().to_string()).collect()
    }

    /// Steps per status name.
    pub fn statuses_seen(&self) -> BTreeMap<String, usize> {
        self.statuses
            .iter()
            .map(|(k, v)| (k.to_string(), *v))
            .collect()
    }
}

/// Each obstacle with the run's closest approach to it and, when the arm has protected spheres,
/// every body's (`truth` from [`RunTruth::from_tools`] with the run's bodies).
pub fn obstacle_summaries(obstacles: &[Obstacle], truth: &RunTruth) -> Vec<ObstacleSummary> {
    obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let (center_m, safety_distance_m) = match o {
                Obstacle::Sphere(sp) => (sp.center, sp.safety_distance),
                Obstacle::Capsule(c) => {
                    (std::array::from_fn(|k| 0.5 * (c.a[k] + c.b[k])), c.radius)
                }
                Obstacle::Cuboid(b) => (b.center, 0.0),
                Obstacle::Plane(p) => (p.point, 0.0),
            };
            ObstacleSummary {
                shape: Shape::of(o),
                center_m,
                safety_distance_m,
                geometry: Some(*o),
                closest: MinMargin::of(truth.closest_per_obstacle.get(i).copied(), &truth.bodies),
                per_body: if truth.bodies.len() > 1 {
                    truth
                        .closest_per_pair
                        .iter()
                        .filter(|a| a.obstacle == i)
                        .map(|a| BodyClearance {
                            body: truth.bodies[a.body].clone(),
                            closest: MinMargin {
                                min_margin_body: None,
                                ..MinMargin::of(Some(*a), &truth.bodies)
                            },
                        })
                        .collect()
                } else {
                    Vec::new()
                },
            }
        })
        .collect()
}

/// The summary of a simulation, with the verdicts:
/// - `safe`: [`crate::truth::RunTruth::safety`] of the guided run (no step with
///   `‖Δρ‖ < D_s − 1 mm`, every distance and command finite, no fault, the plant integrated to the
///   end);
/// - `passive`: [`passivity`] (the tank never below `δ`, no step flagged `tank_limit`);
/// - `limits`: [`crate::limits`] of the plant's `q`, `q̇` and the commands against the plant
///   model's joint limits.
pub fn summary(sim: &Simulation, scenario: &Scenario) -> Summary {
    let s = &sim.guided.samples;
    let dt = sim.settings.dt;
    let expected = expected_steps(scenario);
    let truth = RunTruth::from_tools(
        &sim.guided_tool,
        s,
        &sim.obstacles,
        &scenario.bodies,
        sim.guided.plant_failure,
        expected,
    );
    let twin = RunTruth::from_tools(
        &sim.unguided_tool,
        &sim.unguided.samples,
        &sim.obstacles,
        &scenario.bodies,
        sim.unguided.plant_failure,
        expected,
    );
    let rs = RecordStats::of(s, dt, sim.settings.tank.lower_bound);
    let spec = crate::with_arm!(&scenario.arm, a => {
        LimitSpec::new(a.plant_model.limits(), sim.settings.torque_rate_limit)
    });
    let mut limits = LimitsBuilder::new(spec);
    for x in s {
        limits.push(x.record.time, &x.q, &x.qd, &x.tau, x.record.max_torque_rate);
    }
    let mut summary = Summary::of_run(RunParts {
        file: &scenario.file,
        source: &scenario.source,
        settings: &sim.settings,
        obstacles: &sim.obstacles,
        truth: &truth,
        records: &rs,
        limits: &limits,
        steps: s.len(),
        qp_time_ns: Percentiles::of(s.iter().map(|x| x.timing.qp_ns).collect()),
        step_time_ns: Percentiles::of(s.iter().map(|x| x.step_ns).collect()),
        k_c: finite(sim.guided.k_c),
        wall_s: sim.wall_s,
    });
    summary.unguided = TwinSummary {
        closest: MinMargin::of(twin.closest, &twin.bodies),
        min_h: twin.min_h.and_then(|b| finite(b.h)),
        active_time_s: sim
            .unguided
            .samples
            .iter()
            .filter(|x| x.record.active())
            .count() as f64
            * dt,
    };
    summary
}

/// What a run's [`Summary`] is made of, whoever ran it (`simulate`, or `teach` on a robot):
/// the scenario and the controller's settings, the obstacles, the ground truth and the records'
/// statistics of its steps, and its timings.
pub struct RunParts<'a> {
    /// The scenario file run.
    pub file: &'a crate::scenario::ScenarioFile,
    /// Where it was read from (or `built-in …`).
    pub source: &'a str,
    /// The controller's settings.
    pub settings: &'a safeteach::Settings,
    /// The obstacles at t = 0.
    pub obstacles: &'a [Obstacle],
    /// The ground truth of the steps.
    pub truth: &'a RunTruth,
    /// The statistics of the controller's records.
    pub records: &'a RecordStats,
    /// The joints against their limits.
    pub limits: &'a LimitsBuilder,
    /// Steps run.
    pub steps: usize,
    /// The QP's wall times (ns).
    pub qp_time_ns: Percentiles,
    /// The step's (or the robot's callback's) wall times (ns).
    pub step_time_ns: Percentiles,
    /// `k_C` of the tank's initial energy, if it is finite.
    pub k_c: Option<f64>,
    /// Wall time of the run (s).
    pub wall_s: f64,
}

impl Summary {
    /// The summary of a run from its parts, without a twin (`unguided` is empty): the safety
    /// verdict from the truth and the records ([`RecordStats::safety_verdict`]), the passivity
    /// verdict from the records.
    pub fn of_run(p: RunParts<'_>) -> Summary {
        let (file, settings, truth, rs) = (p.file, p.settings, p.truth, p.records);
        let dt = settings.dt;
        Summary {
            name: file.name.clone(),
            scenario: ScenarioInfo {
                name: file.name.clone(),
                source: p.source.to_string(),
                description: file.description.clone(),
            },
            form: settings.form,
            seed: file.seed,
            dt_s: dt,
            steps: p.steps,
            duration_s: p.steps as f64 * dt,
            obstacles: obstacle_summaries(p.obstacles, truth),
            min_h: truth.min_h.and_then(|b| finite(b.h)),
            min_h_time_s: truth.min_h.and_then(|b| finite(b.time_s)),
            closest: MinMargin::of(truth.closest, &truth.bodies),
            active_intervals: rs.active_intervals(),
            active_steps: rs.active_steps,
            active_time_s: rs.active_steps as f64 * dt,
            stiffness: rs.stiffness([
                settings.stiffness[0],
                settings.stiffness[1],
                settings.stiffness[2],
            ]),
            min_tank_energy: rs.min_tank_energy(),
            delta: settings.tank.lower_bound,
            max_abs_tau: rs.max_abs_tau(),
            max_abs_tau_rate: rs.max_abs_tau_rate(),
            effort_limit_exceeded_steps: rs.effort_limit_steps,
            qp_time_ns: p.qp_time_ns,
            step_time_ns: p.step_time_ns,
            flags_seen: rs.flags_seen(),
            statuses_seen: rs.statuses_seen(),
            k_c: p.k_c,
            wall_s: p.wall_s,
            plant_failure_time_s: truth.plant_failure.and_then(|x| finite(x.time_s)),
            unguided: TwinSummary {
                closest: MinMargin::default(),
                min_h: None,
                active_time_s: 0.0,
            },
            safe: rs.safety_verdict(&truth.safety()),
            passive: rs.passivity.verdict(),
            limits: Some(p.limits.verdict()),
            min_joint_margin_rad: p.limits.closest.and_then(|c| finite(c.0)),
            max_joint_speed_ratio: p.limits.max_speed_ratio.and_then(|c| finite(c.0)),
        }
    }
}

/// Writes the summary as pretty JSON (keys sorted), with a final newline.
pub fn write_summary_json(path: &Path, summary: &Summary) -> Result<(), OutputError> {
    let mut text = summary
        .to_json()
        .and_then(|v| serde_json::to_string_pretty(&v))
        .map_err(|e| OutputError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(e),
        })?;
    text.push('\n');
    std::fs::write(path, text).map_err(io_error(path))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::output::figure_data;
    use crate::simulate::simulate;
    use crate::truth::SAFE_TOLERANCE_M;

    /// 0.5 s: the hand grasps at once and pulls the tool toward a sphere 10 cm beside its start
    /// (5 cm margin).
    pub(crate) const SHORT: &str = r#"
name = "short"
duration = 0.5
[[obstacles]]
shape = "sphere"
center_from_start = [0.0, 0.1, 0.0]
safety_distance = 0.05
[operator.hand]
grasp = 0.0
release = 0.5
ramp = 0.1
target = { obstacle = 0 }
"#;

    #[test]
    fn short_run_summary() {
        let sc = Scenario::from_str(SHORT, "short.toml", None).unwrap();
        let mut seen = Vec::new();
        let sim = simulate(&sc, |p| seen.push(p)).unwrap();
        assert_eq!(seen, [0.0, 0.5, 1.0]);
        assert_eq!(sim.guided.samples.len(), 500);
        assert_eq!(sim.unguided.samples.len(), 500);

        let v = summary(&sim, &sc);
        assert_eq!(v.steps, 500);
        assert_eq!(v.form, DynamicsForm::Exact);
        assert_eq!(v.scenario.name, "short");
        assert!((v.duration_s - 0.5).abs() < 1e-12);
        // The push is stopped: constrained steps, a stiffened spring, and no intrusion.
        let active = v.active_time_s;
        assert!(active > 0.0, "{v:#?}");
        let total: f64 = v
            .active_intervals
            .iter()
            .map(|iv| iv.end() - iv.start())
            .sum();
        assert!((total - active).abs() < 1e-9);
        let margin = v.closest.min_margin_m.unwrap();
        assert!(margin > -SAFE_TOLERANCE_M);
        // One obstacle: its closest approach is the run's.
        assert_eq!(v.obstacles[0].closest, v.closest);
        assert!(v.stiffness.k_max.unwrap() > 250.0);
        // K' stays positive definite (it may soften an axis as well as stiffen one).
        let k_min = v.stiffness.k_min.unwrap();
        assert!(k_min > 0.0 && k_min <= 250.0);
        assert!(v.safe.value, "{v:#?}");
        assert!(v.passive.value, "{v:#?}");
        assert!(v.verdicts_hold());
        // Without the push the tool stays farther away.
        assert!(v.unguided.closest.min_margin_m.unwrap() > margin);
        assert_eq!(v.statuses_seen["constrained"], v.active_steps);
        let st = &v.step_time_ns;
        assert!(st.p50.unwrap() <= st.p99.unwrap());
        assert!(st.p99.unwrap() <= st.max.unwrap());

        // The JSON reads back to the same summary.
        let text = serde_json::to_string(&v.to_json().unwrap()).unwrap();
        let back: Summary = serde_json::from_str(&text).unwrap();
        assert_eq!(back, v);

        let fd = figure_data(&sim);
        fd.validate().unwrap();
        let s = &sim.guided.samples[100];
        assert_eq!(fd.tau_un[2][100], s.tau_nominal[2]);
    }

    #[test]
    fn intervals_merge_consecutive_steps() {
        let sc = Scenario::from_str(SHORT, "short.toml", None).unwrap();
        let sim = simulate(&sc, |_| {}).unwrap();
        let mut samples: Vec<Sample> = sim.guided.samples[..6].to_vec();
        for (k, s) in samples.iter_mut().enumerate() {
            s.record.time = k as f64 * 0.001;
            s.record.status = if [1, 2, 4].contains(&k) {
                StepStatus::Constrained
            } else {
                StepStatus::Nominal
            };
        }
        let iv = active_intervals(&samples, 0.001);
        assert_eq!(iv.len(), 2);
        assert!((iv[0][0] - 0.001).abs() < 1e-15 && (iv[0][1] - 0.003).abs() < 1e-15);
        assert!((iv[1][0] - 0.004).abs() < 1e-15 && (iv[1][1] - 0.005).abs() < 1e-15);
    }

    #[test]
    fn verdicts_fail_with_reasons() {
        let sc = Scenario::from_str(SHORT, "short.toml", None).unwrap();
        let mut sim = simulate(&sc, |_| {}).unwrap();
        // An intrusion of 2 mm at step 300 and a tank_limit flag at step 200.
        sim.guided_tool[300].margin[0] = -0.002;
        sim.guided.samples[200]
            .record
            .flags
            .insert(StepFlag::TankLimit);
        let v = summary(&sim, &sc);
        assert!(!v.safe.value);
        let r = &v.safe.reason;
        assert!(
            r.contains("t = 0.300 s") && r.contains("2.00 mm inside"),
            "{r}"
        );
        assert!(!v.passive.value);
        let r = &v.passive.reason;
        assert!(r.contains("tank_limit at t = 0.200 s"), "{r}");
        assert!(!r.contains("torque_limit_active"), "{r}");
        assert!(!v.verdicts_hold());
        // Two more tank_limit steps, one of them (and step 200) at the torque limits: counted.
        for k in [201, 202] {
            sim.guided.samples[k]
                .record
                .flags
                .insert(StepFlag::TankLimit);
        }
        for k in [200, 202] {
            sim.guided.samples[k]
                .record
                .flags
                .insert(StepFlag::TorqueLimitActive);
        }
        let r = summary(&sim, &sc).passive.reason;
        assert!(
            r.contains("(3 steps; on 2 of them a torque or torque-rate row was active"),
            "{r}"
        );
    }

    /// Every key of a serialised summary, as `a.b` paths (array elements as `a[]`).
    fn keys(v: &serde_json::Value, prefix: &str, out: &mut std::collections::BTreeSet<String>) {
        match v {
            serde_json::Value::Object(m) => {
                for (k, sub) in m {
                    let p = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    out.insert(p.clone());
                    // `statuses_seen` maps status names to counts: its keys are data.
                    if p != "statuses_seen" {
                        keys(sub, &p, out);
                    }
                }
            }
            serde_json::Value::Array(a) => {
                for sub in a {
                    keys(sub, &format!("{prefix}[]"), out);
                }
            }
            _ => {}
        }
    }

    /// The limits verdict of a whole simulation against a direct recomputation from its
    /// samples: an instant 55 N push toward joint 6's lower limit, statically within the arm's
    /// strength but faster than the 1000 Nm/s torque rate can answer, takes the joint past the
    /// limit (a documented limitation, docs/robustness.md); the egg stays within every limit.
    #[test]
    fn the_limits_verdict_is_the_samples_distance_to_the_joint_limits() {
        let text = r#"
name = "push_to_q6"
duration = 0.6
[robot]
model = "panda6"
q0 = [0.0, -0.785, 0.0, -2.356, 0.0, 0.25]
[trajectory]
waypoints = [ { time = 0.0 }, { time = 0.5, offset = [-0.0456, 0.0, 0.1496], rotation = [0.0, 0.7, 0.0] } ]
[operator.hand]
stiffness = 5000.0
damping = 0.0
force_limit = 55.0
grasp = 0.3
release = 2.5
ramp = 0.0
target = { from_start = [-0.0593, 0.0, 0.1945] }
"#;
        for (sc, within) in [
            (Scenario::from_str(text, "push.toml", None).unwrap(), false),
            (Scenario::egg().unwrap(), true),
        ] {
            let sim = simulate(&sc, |_| {}).unwrap();
            let v = summary(&sim, &sc);
            let lim = *sc.arm.six().unwrap().plant_model.limits();
            let mut margin = f64::INFINITY;
            let mut speed: f64 = 0.0;
            for x in &sim.guided.samples {
                for j in 0..6 {
                    margin = margin.min(x.q[j] - lim.lower[j]).min(lim.upper[j] - x.q[j]);
                    speed = speed.max(x.qd[j].abs() / lim.velocity[j]);
                }
            }
            assert_eq!(v.min_joint_margin_rad, Some(margin));
            assert_eq!(v.max_joint_speed_ratio, Some(speed));
            let l = v.limits.clone().unwrap();
            assert_eq!(l.value, within, "{}", l.reason);
            assert_eq!(v.verdicts_hold(), within && v.safe.value && v.passive.value);
            if !within {
                assert!(margin < 0.0);
                assert!(
                    l.reason.starts_with(&format!(
                        "joint 6 was {:.4} rad past its lower position limit",
                        -margin
                    )),
                    "{}",
                    l.reason
                );
            }
        }
    }

    /// The keys listed in `docs/summary-keys.md`: the first cell of each table row, in backticks.
    fn documented_keys() -> std::collections::BTreeSet<String> {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/summary-keys.md");
        let doc = std::fs::read_to_string(path).unwrap();
        doc.lines()
            .filter(|l| l.starts_with("| `"))
            .map(|l| l.split('`').nth(1).unwrap().to_string())
            .collect()
    }

    #[test]
    fn documented_keys_are_the_serialised_keys() {
        let sc = Scenario::from_str(SHORT, "short.toml", None).unwrap();
        let sim = simulate(&sc, |_| {}).unwrap();
        let mut v = summary(&sim, &sc);
        let mut found = std::collections::BTreeSet::new();
        keys(&v.to_json().unwrap(), "", &mut found);
        // `note` appears only when a duration was not measured.
        v.qp_time_ns = Percentiles::of(vec![0; 3]);
        v.step_time_ns = Percentiles::of(Vec::new());
        keys(&v.to_json().unwrap(), "", &mut found);
        // The keys of every obstacle shape.
        let sc = Scenario::from_str(SHAPES, "shapes.toml", None).unwrap();
        let sim = simulate(&sc, |_| {}).unwrap();
        keys(&summary(&sim, &sc).to_json().unwrap(), "", &mut found);
        // The per-body keys of an arm with protected spheres.
        let protected = format!(
            "{SHAPES}\n[[robot.protect]]\nlink = \"panda_link4\"\noffset = [0.0, 0.0, 0.0]\n\
             radius = 0.05\n"
        );
        let sc = Scenario::from_str(&protected, "protected.toml", None).unwrap();
        let sim = simulate(&sc, |_| {}).unwrap();
        keys(&summary(&sim, &sc).to_json().unwrap(), "", &mut found);
        assert_eq!(found, documented_keys());
    }

    /// One obstacle of each shape around the default start pose.
    pub(crate) const SHAPES: &str = r#"
name = "shapes"
duration = 0.3
[[obstacles]]
shape = "sphere"
center_from_start = [0.0, 0.1, 0.0]
radius = 0.05
[[obstacles]]
shape = "capsule"
a_from_start = [0.1, -0.1, -0.1]
b_from_start = [0.1, 0.1, -0.1]
radius = 0.03
[[obstacles]]
shape = "box"
center_from_start = [-0.2, 0.0, 0.0]
half_extents = [0.05, 0.1, 0.1]
rotation = [0.0, 0.0, 0.3]
[[obstacles]]
shape = "plane"
point_from_start = [0.0, 0.0, -0.3]
normal = [0.0, 0.0, 2.0]
"#;
}
