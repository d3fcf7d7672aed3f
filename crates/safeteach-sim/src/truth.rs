//! Ground truth of a run: what the plant really did, recomputed from its state, and the one
//! definition of "safe".
//!
//! The controller's record says what the controller *believed*. The truth here is recomputed from
//! the plant's `(q, q̇)` of every step: forward kinematics of the plant's model gives the tool
//! position `ρ` and velocity `v`, and the centre of every protected sphere (`[[robot.protect]]`),
//! and from them the distance `‖ρ − ρ_o‖` to every obstacle and the barrier value `h` (31)
//! ([`barrier_value`]) of every body (the tool and each sphere). A step that faulted before evaluating the barrier
//! still counts. For a regular step both agree to rounding (the controller reads the same `q`,
//! `q̇`; only the plant's inertias may differ from the controller's model, not its kinematics).
//!
//! **Safe.** A run is safe ([`RunTruth::safety`]) iff none of [`Unsafe`] happened:
//! - no body (the tool or a protected sphere) came closer to an obstacle than
//!   `D_s − `[`SAFE_TOLERANCE_M`] (`‖Δρ‖ − D_s < −1 mm`; for a sphere of radius `r` on the arm,
//!   its surface: the signed distance of its centre minus `r`),
//! - every distance and barrier value is finite (a non-finite tool state is not safe),
//! - every commanded torque is finite,
//! - no step ended in a fault status (the controller fell back to its safe command, so the safety
//!   filter was not in force),
//! - the plant integrated to the end (all the scenario's steps were simulated).

use crate::run::{joint_vec, RunResult, Sample};
use crate::scenario::Scenario;
use nalgebra::Vector3;
use safeteach::barrier::shape::{shape_values, signed_distance};
use safeteach::barrier::sphere::barrier_value;
use safeteach::{Obstacle, StepStatus, MAX_OBSTACLES, MAX_PROTECTED};
use safeteach_dynamics::{forward_kinematics_velocity, point_kinematics, Data};
use std::fmt;

/// Tolerance of the safety verdict: a step closer than `D_s − SAFE_TOLERANCE_M` to an obstacle's
/// centre is unsafe (m). It absorbs the discretisation of the 1 ms loop (the barrier holds in
/// continuous time; the plant moves between two samples), not a modelling error.
pub const SAFE_TOLERANCE_M: f64 = 1e-3;

/// The true tool state of one step, from the plant's `(q, q̇)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToolState {
    /// Tool position `ρ` (m, base frame).
    pub rho: Vector3<f64>,
    /// Tool linear velocity `v` (m/s, base frame).
    pub v: Vector3<f64>,
    /// The distance per obstacle that the log keeps (m): `‖ρ − ρ_o‖` to a sphere's centre, to a
    /// capsule's axis, the signed distance to a plane or a box
    /// ([`safeteach::barrier::shape::SignedDistance::distance`]); entries past the number of
    /// obstacles are 0.
    pub distance: [f64; MAX_OBSTACLES],
    /// The margin per obstacle (m): the signed distance of the tool to the forbidden region
    /// (`‖ρ − ρ_o‖ − D_s` for a sphere); negative inside. Entries past the number of obstacles
    /// are 0.
    pub margin: [f64; MAX_OBSTACLES],
    /// `h` (31) per obstacle (m/s), the smallest over the bodies; entries past the number of
    /// obstacles are 0.
    pub h: [f64; MAX_OBSTACLES],
    /// Which body `margin` and `distance` belong to (0 the tool, `k` protected sphere `k − 1`):
    /// the one closest to the obstacle.
    pub body: [u8; MAX_OBSTACLES],
    /// The margin of every body to every obstacle, `body_margin[body][obstacle]` (m); `margin`
    /// is the smallest of each column. Rows past the number of bodies are 0.
    pub body_margin: [[f64; MAX_OBSTACLES]; MAX_BODIES],
}

/// Most bodies kept out of the obstacles: the tool and the protected spheres.
pub const MAX_BODIES: usize = MAX_PROTECTED + 1;

/// The true tool state of every sample of a run of `scenario`: forward kinematics of its plant's
/// model at the sample's `(q, q̇)`, and to the first [`MAX_OBSTACLES`] obstacles, each where it
/// was at the sample's time ([`Scenario::obstacle_at`]), the distance and the barrier value `h`
/// (31) of the tool's velocity relative to it, with the scenario's `a_br`.
pub fn tool_states(scenario: &Scenario, samples: &[Sample]) -> Vec<ToolState> {
    crate::with_arm!(&scenario.arm, a => tool_states_of(scenario, &a.plant_model, samples))
}

fn tool_states_of<const N: usize>(
    scenario: &Scenario,
    model: &safeteach_dynamics::Model<N>,
    samples: &[Sample],
) -> Vec<ToolState> {
    let a_br = scenario.file.controller.a_br;
    let mut data = Data::new(model);
    // The protected spheres on the plant's model (same links as the controller's: resolved
    // when the scenario was loaded).
    let spheres: Vec<_> = scenario
        .file
        .robot
        .protect
        .iter()
        .filter_map(|p| {
            let f = model.frame(&p.link).ok()?;
            Some((f, Vector3::from(p.offset), p.radius))
        })
        .collect();
    let m = scenario.obstacles.len().min(MAX_OBSTACLES);
    samples
        .iter()
        .map(|s| {
            body_states(
                model,
                &mut data,
                (&joint_vec::<N>(&s.q), &joint_vec::<N>(&s.qd)),
                &spheres,
                m,
                |i| {
                    (
                        scenario.obstacle_at(i, s.record.time),
                        scenario.obstacle_velocities[i],
                    )
                },
                a_br,
            )
        })
        .collect()
}

/// The [`ToolState`] of the arm at `(q, q̇)`: forward kinematics of `model`, then for each of
/// the first `obstacles` obstacles (`obstacle(i)`: its geometry now and its velocity) and every
/// body (the tool point, then `spheres`: frame, offset, radius) the signed distance minus the
/// body's radius, and `h` (31) of the body's velocity relative to the obstacle's with `a_br`;
/// each obstacle keeps its closest body (a NaN counts as the worst value, so that it reaches
/// the verdict). The one computation of the ground truth, for `simulate` and the robot's writer.
pub fn body_states<const N: usize>(
    model: &safeteach_dynamics::Model<N>,
    data: &mut Data<N>,
    (q, qd): (
        &safeteach_dynamics::JointVec<N>,
        &safeteach_dynamics::JointVec<N>,
    ),
    spheres: &[(safeteach_dynamics::FrameRef<N>, Vector3<f64>, f64)],
    obstacles: usize,
    obstacle: impl Fn(usize) -> (Obstacle, Vector3<f64>),
    a_br: f64,
) -> ToolState {
    forward_kinematics_velocity(model, data, q, qd);
    let rho = data.o_t_ee.translation.vector;
    let tv = data.tool_velocity;
    let v = Vector3::new(tv[0], tv[1], tv[2]);
    let mut st = ToolState {
        rho,
        v,
        distance: [0.0; MAX_OBSTACLES],
        margin: [0.0; MAX_OBSTACLES],
        h: [0.0; MAX_OBSTACLES],
        body: [0; MAX_OBSTACLES],
        body_margin: [[0.0; MAX_OBSTACLES]; MAX_BODIES],
    };
    let nb = (1 + spheres.len()).min(MAX_BODIES);
    let mut points = [(rho, v, 0.0); MAX_BODIES];
    for (k, (f, off, r)) in spheres.iter().take(MAX_BODIES - 1).enumerate() {
        let pk = point_kinematics(model, data, f, off);
        points[k + 1] = (pk.position, pk.velocity.fixed_rows::<3>(0).into_owned(), *r);
    }
    for i in 0..obstacles.min(MAX_OBSTACLES) {
        let (o, vo) = obstacle(i);
        st.margin[i] = f64::INFINITY;
        st.h[i] = f64::INFINITY;
        for (b, (p, pv, r)) in points.iter().take(nb).enumerate() {
            let v = pv - vo;
            let sd = signed_distance(&o, p);
            let margin = sd.phi - r;
            let h = match (&o, b) {
                (Obstacle::Sphere(sp), 0) => barrier_value(sp, a_br, p, &v),
                (other, _) => shape_values(other, *r, a_br, p, &v).0,
            };
            st.body_margin[b][i] = margin;
            if margin < st.margin[i] || margin.is_nan() {
                st.margin[i] = margin;
                st.distance[i] = sd.distance;
                st.body[i] = b as u8;
            }
            if h < st.h[i] || h.is_nan() {
                st.h[i] = h;
            }
        }
    }
    st
}

/// A margin `‖Δρ‖ − D_s` to one obstacle at one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Approach {
    /// `‖ρ − ρ_o‖ − D_s` (m); negative inside the `D_s` sphere.
    pub margin_m: f64,
    /// Index of the step.
    pub step: usize,
    /// Time of the step (s).
    pub time_s: f64,
    /// Index of the obstacle (as in the scenario).
    pub obstacle: usize,
    /// Its shape's name (`sphere`, `plane`, `capsule`, `box`).
    pub shape: &'static str,
    /// The body (0 the tool, `k` protected sphere `k − 1`).
    pub body: usize,
}

/// "the D_s sphere of obstacle 2" or "obstacle 2 (a box)"; `alone`: the only obstacle.
fn region_name(shape: &str, obstacle: usize, alone: bool) -> String {
    match (shape, alone) {
        ("sphere", true) => "the D_s sphere".into(),
        ("sphere", false) => format!("the D_s sphere of obstacle {obstacle}"),
        (s, true) => format!("the {s}"),
        (s, false) => format!("obstacle {obstacle} (a {s})"),
    }
}

/// A barrier value `h` (31) of one obstacle at one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarrierAt {
    /// `h` (m/s); negative outside the safe set.
    pub h: f64,
    /// Index of the step.
    pub step: usize,
    /// Time of the step (s).
    pub time_s: f64,
    /// Index of the obstacle.
    pub obstacle: usize,
}

/// A step and its time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepAt {
    /// Index of the step.
    pub step: usize,
    /// Time of the step (s).
    pub time_s: f64,
}

/// The measured ground truth of one run, everything the safety verdict is made of.
///
/// Minima take the first step (then the first obstacle) that attains them; a NaN is the worst
/// value (it is kept as the minimum from the first NaN on, and it makes the run unsafe).
#[derive(Clone, Debug, PartialEq)]
pub struct RunTruth {
    /// Steps simulated.
    pub steps: usize,
    /// Steps the scenario asked for (`round(duration / dt)`).
    pub expected_steps: usize,
    /// Number of obstacles measured (at most [`MAX_OBSTACLES`]).
    pub obstacles: usize,
    /// Smallest margin over steps and obstacles (`None` without obstacles or steps).
    pub closest: Option<Approach>,
    /// Smallest margin of each obstacle (empty without steps).
    pub closest_per_obstacle: Vec<Approach>,
    /// Smallest margin of each (body, obstacle) pair, body-major: `[body * obstacles + i]`
    /// (empty without steps).
    pub closest_per_pair: Vec<Approach>,
    /// The bodies' names (`tool` first; [`Scenario::bodies`]).
    pub bodies: Vec<String>,
    /// Smallest `h` over steps and obstacles.
    pub min_h: Option<BarrierAt>,
    /// First step (and the first obstacle at it) with margin `< −SAFE_TOLERANCE_M`.
    pub first_intrusion: Option<Approach>,
    /// First step with a non-finite distance or `h`.
    pub first_non_finite_state: Option<StepAt>,
    /// First step whose commanded torque is not finite.
    pub first_non_finite_command: Option<StepAt>,
    /// First step that ended in a fault status, and that status.
    pub first_fault: Option<(StepAt, StepStatus)>,
    /// Step at which the plant's integration failed (the run stopped after it).
    pub plant_failure: Option<StepAt>,
}

/// `a` replaces the minimum `best` if it is smaller, or NaN where `best` is not.
fn worse(a: f64, best: Option<f64>) -> bool {
    match best {
        None => true,
        Some(b) => a < b || (a.is_nan() && !b.is_nan()),
    }
}

impl RunTruth {
    /// Measures a run of `scenario` (its plant model, obstacles, `a_br` and duration): the tool
    /// states ([`tool_states`]) and then [`RunTruth::from_tools`]. This is the whole ground truth
    /// of a run for callers that do not keep the per-step tool states (the sweep).
    pub fn measure(scenario: &Scenario, run: &RunResult) -> RunTruth {
        let tools = tool_states(scenario, &run.samples);
        RunTruth::from_tools(
            &tools,
            &run.samples,
            &scenario.obstacles,
            &scenario.bodies,
            run.plant_failure,
            expected_steps(scenario),
        )
    }

    /// The ground truth from the tool states of a run (`tools[k]` of `samples[k]`), with the
    /// names of its bodies (`tool` first): every sample through a [`TruthBuilder`].
    pub fn from_tools(
        tools: &[ToolState],
        samples: &[Sample],
        obstacles: &[Obstacle],
        bodies: &[String],
        plant_failure: Option<usize>,
        expected_steps: usize,
    ) -> RunTruth {
        let mut b = TruthBuilder::new(obstacles, bodies);
        for (k, s) in samples.iter().enumerate() {
            b.push(tools.get(k), s.record.time, &s.tau, s.record.status);
        }
        let at = |step: usize| StepAt {
            step,
            time_s: samples.get(step).map_or(f64::NAN, |s| s.record.time),
        };
        b.finish(plant_failure.map(at), expected_steps)
    }

    /// The safety verdict: every reason the run is not safe, in the order of [`Unsafe`]'s
    /// variants (empty: safe).
    pub fn safety(&self) -> Safety {
        let mut failures = Vec::new();
        if let Some(a) = self.first_intrusion {
            failures.push(Unsafe::Intrusion(a));
        }
        if let Some(s) = self.first_non_finite_state {
            failures.push(Unsafe::NonFiniteState(s));
        }
        if let Some(s) = self.first_non_finite_command {
            failures.push(Unsafe::NonFiniteCommand(s));
        }
        if let Some((s, status)) = self.first_fault {
            failures.push(Unsafe::Fault(s, status));
        }
        if let Some(s) = self.plant_failure {
            failures.push(Unsafe::PlantFailure(s));
        } else if self.steps < self.expected_steps {
            failures.push(Unsafe::Truncated {
                steps: self.steps,
                expected: self.expected_steps,
            });
        }
        Safety {
            failures,
            closest: self.closest,
            obstacles: self.obstacles,
            steps: self.steps,
            bodies: self.bodies.clone(),
        }
    }
}

/// [`RunTruth`] one step at a time, for a run whose steps are not kept (the robot's writer
/// thread): [`TruthBuilder::push`] each step in order, then [`TruthBuilder::finish`]. It holds
/// the running minima and first occurrences only, so its size does not grow with the run;
/// [`RunTruth::from_tools`] is this over the slices.
#[derive(Clone, Debug)]
pub struct TruthBuilder {
    truth: RunTruth,
    shapes: Vec<&'static str>,
    per: Vec<Option<Approach>>,
    pairs: Vec<Option<Approach>>,
    nb: usize,
}

impl TruthBuilder {
    /// For the first [`MAX_OBSTACLES`] of `obstacles` and the bodies named `bodies` (`tool`
    /// first).
    pub fn new(obstacles: &[Obstacle], bodies: &[String]) -> Self {
        let m = obstacles.len().min(MAX_OBSTACLES);
        let nb = bodies.len().clamp(1, MAX_BODIES);
        TruthBuilder {
            truth: RunTruth {
                steps: 0,
                expected_steps: 0,
                obstacles: m,
                closest: None,
                closest_per_obstacle: Vec::new(),
                closest_per_pair: Vec::new(),
                bodies: bodies.to_vec(),
                min_h: None,
                first_intrusion: None,
                first_non_finite_state: None,
                first_non_finite_command: None,
                first_fault: None,
                plant_failure: None,
            },
            shapes: obstacles.iter().take(m).map(|o| o.shape_name()).collect(),
            per: vec![None; m],
            pairs: vec![None; nb * m],
            nb,
        }
    }

    /// Steps pushed.
    pub fn steps(&self) -> usize {
        self.truth.steps
    }

    /// The next step: its tool state (`None`: the step has none, its margins do not count),
    /// its time (s), its commanded torque and its status.
    pub fn push(&mut self, tool: Option<&ToolState>, time_s: f64, tau: &[f64], status: StepStatus) {
        let k = self.truth.steps;
        self.truth.steps += 1;
        let at = StepAt { step: k, time_s };
        let truth = &mut self.truth;
        let m = self.per.len();
        let nb = self.nb;
        if let Some(t) = tool {
            for (i, best) in self.per.iter_mut().enumerate() {
                let a = Approach {
                    margin_m: t.margin[i],
                    step: k,
                    time_s,
                    obstacle: i,
                    shape: self.shapes[i],
                    body: t.body[i] as usize,
                };
                for b in 0..nb {
                    let pa = Approach {
                        margin_m: if nb == 1 {
                            t.margin[i]
                        } else {
                            t.body_margin[b][i]
                        },
                        body: b,
                        ..a
                    };
                    let slot = &mut self.pairs[b * m + i];
                    if worse(pa.margin_m, slot.map(|c| c.margin_m)) {
                        *slot = Some(pa);
                    }
                }
                if worse(a.margin_m, truth.closest.map(|c| c.margin_m)) {
                    truth.closest = Some(a);
                }
                if worse(a.margin_m, best.map(|c| c.margin_m)) {
                    *best = Some(a);
                }
                if worse(t.h[i], truth.min_h.map(|b| b.h)) {
                    truth.min_h = Some(BarrierAt {
                        h: t.h[i],
                        step: k,
                        time_s,
                        obstacle: i,
                    });
                }
                if truth.first_intrusion.is_none() && a.margin_m < -SAFE_TOLERANCE_M {
                    truth.first_intrusion = Some(a);
                }
                if truth.first_non_finite_state.is_none()
                    && !(t.margin[i].is_finite() && t.h[i].is_finite())
                {
                    truth.first_non_finite_state = Some(at);
                }
            }
        }
        if truth.first_non_finite_command.is_none() && !tau.iter().all(|x| x.is_finite()) {
            truth.first_non_finite_command = Some(at);
        }
        if truth.first_fault.is_none() && matches!(status, StepStatus::Fault(_)) {
            truth.first_fault = Some((at, status));
        }
    }

    /// The ground truth of the steps pushed, with the step where the plant failed (the robot:
    /// where an error ended the motion) and the steps the run should have had.
    pub fn finish(self, plant_failure: Option<StepAt>, expected_steps: usize) -> RunTruth {
        RunTruth {
            expected_steps,
            plant_failure,
            closest_per_obstacle: self.per.into_iter().flatten().collect(),
            closest_per_pair: self.pairs.into_iter().flatten().collect(),
            ..self.truth
        }
    }
}

/// The number of control steps a run of `scenario` simulates when nothing stops it early.
pub fn expected_steps(scenario: &Scenario) -> usize {
    (scenario.file.duration / scenario.file.controller.dt).round() as usize
}

/// Why a run is not safe (each the first occurrence).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Unsafe {
    /// The tool came closer than `D_s − SAFE_TOLERANCE_M` to an obstacle.
    Intrusion(Approach),
    /// A distance or barrier value was not finite.
    NonFiniteState(StepAt),
    /// A commanded torque was not finite.
    NonFiniteCommand(StepAt),
    /// A step ended in a fault status.
    Fault(StepAt, StepStatus),
    /// The plant's integration failed; the run stopped there.
    PlantFailure(StepAt),
    /// Fewer steps than the scenario's were simulated (without a plant failure).
    Truncated {
        /// Steps simulated.
        steps: usize,
        /// Steps the scenario asked for.
        expected: usize,
    },
}

impl fmt::Display for Unsafe {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Unsafe::Intrusion(a) => {
                let who = match a.body {
                    0 => "the tool".to_string(),
                    k => format!("protected sphere {}", k - 1),
                };
                intrusion(f, a, &who)
            }
            Unsafe::NonFiniteState(s) => write!(
                f,
                "non-finite tool distance or barrier value at t = {:.3} s",
                s.time_s
            ),
            Unsafe::NonFiniteCommand(s) => {
                write!(f, "non-finite torque commanded at t = {:.3} s", s.time_s)
            }
            Unsafe::Fault(s, status) => write!(
                f,
                "step at t = {:.3} s ended in status {}",
                s.time_s,
                status.as_str()
            ),
            Unsafe::PlantFailure(s) => write!(
                f,
                "the plant integration failed at t = {:.3} s; the run stopped there",
                s.time_s
            ),
            Unsafe::Truncated { steps, expected } => {
                write!(f, "only {steps} of {expected} steps were simulated")
            }
        }
    }
}

/// "at t = … s WHO was … mm inside …".
fn intrusion(f: &mut fmt::Formatter<'_>, a: &Approach, who: &str) -> fmt::Result {
    write!(
        f,
        "at t = {:.3} s {who} was {:.2} mm inside {} (tolerance {} mm)",
        a.time_s,
        -a.margin_m * 1e3,
        region_name(a.shape, a.obstacle, false),
        SAFE_TOLERANCE_M * 1e3
    )
}

/// "the tool", "the elbow" (a body's name from the scenario), or "protected sphere k".
pub fn body_label(bodies: &[String], body: usize) -> String {
    match bodies.get(body) {
        Some(n) => format!("the {n}"),
        None if body == 0 => "the tool".into(),
        None => format!("protected sphere {}", body - 1),
    }
}

/// An intrusion with its body's name.
struct Named<'a>(&'a Approach, &'a [String]);

impl fmt::Display for Named<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        intrusion(f, self.0, &body_label(self.1, self.0.body))
    }
}

/// The safety verdict of a run ([`RunTruth::safety`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Safety {
    /// Every reason the run is not safe; empty when it is.
    pub failures: Vec<Unsafe>,
    /// The closest approach (for the reason of a safe run).
    pub closest: Option<Approach>,
    /// Number of obstacles.
    pub obstacles: usize,
    /// Steps simulated.
    pub steps: usize,
    /// The bodies' names (`tool` first).
    pub bodies: Vec<String>,
}

impl Safety {
    /// Whether the run is safe.
    pub fn is_safe(&self) -> bool {
        self.failures.is_empty()
    }

    /// One line: for a safe run the closest approach, else every failure (`; `-separated).
    pub fn reason(&self) -> String {
        if !self.is_safe() {
            return self
                .failures
                .iter()
                .map(|u| match u {
                    Unsafe::Intrusion(a) => {
                        let mut t = Named(a, &self.bodies).to_string();
                        // The first crossing of the tolerance is rarely the deepest point.
                        if let Some(d) = self.closest.filter(|d| d.margin_m < a.margin_m) {
                            t += &format!(
                                ", deepest {:.2} mm inside {}{} at t = {:.3} s",
                                -d.margin_m * 1e3,
                                region_name(d.shape, d.obstacle, false),
                                if self.bodies.len() > 1 {
                                    format!(" ({})", body_label(&self.bodies, d.body))
                                } else {
                                    String::new()
                                },
                                d.time_s
                            );
                        }
                        t
                    }
                    other => other.to_string(),
                })
                .collect::<Vec<_>>()
                .join("; ");
        }
        let closest = match self.closest {
            Some(a) => format!(
                "closest approach {:+.2} mm from {}{} at t = {:.3} s",
                a.margin_m * 1e3,
                region_name(a.shape, a.obstacle, self.obstacles <= 1),
                if self.bodies.len() > 1 {
                    format!(" ({})", body_label(&self.bodies, a.body))
                } else {
                    String::new()
                },
                a.time_s
            ),
            None => "no obstacles".into(),
        };
        format!(
            "{closest} (limit −{} mm); all {} commands finite; no fault",
            SAFE_TOLERANCE_M * 1e3,
            self.steps
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use safeteach::{FaultReason, Sphere};

    /// `n` samples 1 ms apart from a real run (nominal status, finite torques); the tool states
    /// are made up by each test.
    fn samples(n: usize) -> Vec<Sample> {
        let toml = format!("name = \"tiny\"\nduration = {}\n", n as f64 * 1e-3);
        let sc = Scenario::from_str(&toml, "tiny.toml", None).unwrap();
        let r = crate::run::run(&sc, &crate::run::RunOptions::default()).unwrap();
        assert_eq!(r.samples.len(), n);
        let mut s = r.samples;
        for x in &mut s {
            x.record.status = StepStatus::Nominal;
        }
        s
    }

    /// Tool states whose distance to the one obstacle is `d[k]` (h = 1).
    fn tools(d: &[f64]) -> Vec<ToolState> {
        d.iter()
            .map(|&x| {
                let mut distance = [0.0; MAX_OBSTACLES];
                let mut margin = [0.0; MAX_OBSTACLES];
                let mut h = [0.0; MAX_OBSTACLES];
                distance[0] = x;
                margin[0] = x - DS;
                h[0] = 1.0;
                let mut body_margin = [[0.0; MAX_OBSTACLES]; MAX_BODIES];
                body_margin[0] = margin;
                ToolState {
                    rho: Vector3::zeros(),
                    v: Vector3::zeros(),
                    distance,
                    margin,
                    h,
                    body: [0; MAX_OBSTACLES],
                    body_margin,
                }
            })
            .collect()
    }

    const DS: f64 = 0.05;

    fn tool() -> Vec<String> {
        vec!["tool".into()]
    }

    fn obstacle() -> Vec<Obstacle> {
        vec![Obstacle::Sphere(Sphere {
            center: [0.0; 3],
            safety_distance: DS,
        })]
    }

    fn truth(d: &[f64], s: &[Sample]) -> RunTruth {
        RunTruth::from_tools(&tools(d), s, &obstacle(), &tool(), None, s.len())
    }

    #[test]
    fn tolerance_edge() {
        let s = samples(3);
        // 0.9 mm inside D_s: within the tolerance, safe; the closest approach is reported.
        let t = truth(&[0.1, DS - 0.9e-3, 0.1], &s);
        let v = t.safety();
        assert!(v.is_safe(), "{v:?}");
        let c = t.closest.unwrap();
        assert_eq!((c.step, c.obstacle), (1, 0));
        assert!((c.margin_m + 0.9e-3).abs() < 1e-15);
        assert!(
            v.reason().starts_with("closest approach -0.90 mm"),
            "{}",
            v.reason()
        );
        // 1.1 mm inside: unsafe, at that step.
        let t = truth(&[0.1, 0.1, DS - 1.1e-3], &s);
        let v = t.safety();
        assert!(!v.is_safe());
        assert!(matches!(v.failures[..], [Unsafe::Intrusion(a)] if a.step == 2));
        assert!(v.reason().contains("1.10 mm inside"), "{}", v.reason());
    }

    /// The reason of an intrusion gives the first crossing of the tolerance and, when the tool
    /// went deeper later, the deepest point; the relaxed obstacle rows are named as the cause
    /// when the records have them.
    #[test]
    fn an_intrusion_names_its_deepest_point_and_the_relaxed_rows() {
        let mut s = samples(5);
        let t = truth(&[0.1, DS - 1.5e-3, DS - 7.25e-3, DS - 3e-3, 0.1], &s);
        let v = t.safety();
        let r = v.reason();
        assert!(
            r.starts_with("at t = 0.001 s the tool was 1.50 mm inside")
                && r.contains("deepest 7.25 mm inside")
                && r.ends_with("at t = 0.002 s"),
            "{r}"
        );
        // A single crossing that is also the deepest point is not repeated.
        let t1 = truth(&[0.1, DS - 2e-3, 0.1, 0.1, 0.1], &s);
        assert!(!t1.safety().reason().contains("deepest"));
        // No relaxed step: the safety verdict is the reason alone.
        let dt = 1e-3;
        let rs = crate::summary::RecordStats::of(&s, dt, 0.1);
        assert_eq!(rs.safety_verdict(&v).reason, r);
        // Relaxed obstacle rows from step 1: named, with their count and first time.
        for x in &mut s[1..3] {
            x.record.flags.insert(safeteach::StepFlag::ObstacleRelaxed);
        }
        let rs = crate::summary::RecordStats::of(&s, dt, 0.1);
        let sv = rs.safety_verdict(&v);
        assert!(!sv.value);
        assert!(
            sv.reason.starts_with(&r)
                && sv
                    .reason
                    .contains("relaxed on 2 steps from t = 0.001 s (obstacle_relaxed)"),
            "{}",
            sv.reason
        );
        // A safe run with relaxed rows keeps its reason.
        let safe = truth(&[0.1; 5], &s).safety();
        assert_eq!(rs.safety_verdict(&safe).reason, safe.reason());
    }

    #[test]
    fn a_fault_is_not_safe() {
        let mut s = samples(4);
        s[2].record.status = StepStatus::Fault(FaultReason::Qp);
        // Far from the obstacle, every command finite: unsafe only because of the fault.
        let v = truth(&[0.2; 4], &s).safety();
        assert!(!v.is_safe());
        assert!(matches!(v.failures[..], [Unsafe::Fault(at, _)] if at.step == 2));
        assert_eq!(v.reason(), "step at t = 0.002 s ended in status fault:qp");
    }

    #[test]
    fn non_finite_commands_states_and_short_runs_are_not_safe() {
        let mut s = samples(4);
        s[1].tau[3] = f64::NAN;
        let v = truth(&[0.2; 4], &s).safety();
        assert!(matches!(v.failures[..], [Unsafe::NonFiniteCommand(at)] if at.step == 1));

        let s = samples(4);
        let t = truth(&[0.2, f64::NAN, 0.1, 0.2], &s);
        // A NaN is the worst margin and stays the minimum.
        assert!(t.closest.unwrap().margin_m.is_nan() && t.closest.unwrap().step == 1);
        assert!(matches!(t.safety().failures[..], [Unsafe::NonFiniteState(at)] if at.step == 1));

        let s = samples(3);
        let t = RunTruth::from_tools(&tools(&[0.2; 3]), &s, &obstacle(), &tool(), None, 5);
        assert!(matches!(
            t.safety().failures[..],
            [Unsafe::Truncated {
                steps: 3,
                expected: 5
            }]
        ));
        let t = RunTruth::from_tools(&tools(&[0.2; 3]), &s, &obstacle(), &tool(), Some(2), 5);
        assert!(matches!(t.safety().failures[..], [Unsafe::PlantFailure(at)] if at.step == 2));
    }

    #[test]
    fn minima_take_the_first_step_that_attains_them() {
        let s = samples(4);
        let t = truth(&[0.2, 0.1, 0.1, 0.3], &s);
        assert_eq!(t.closest.unwrap().step, 1);
        assert_eq!(t.closest_per_obstacle.len(), 1);
        assert_eq!(t.min_h.unwrap().step, 0);
        let none = RunTruth::from_tools(&tools(&[0.2; 4]), &s, &[], &tool(), None, 4);
        assert!(none.closest.is_none() && none.min_h.is_none());
        assert_eq!(
            none.safety().reason(),
            "no obstacles (limit −1 mm); all 4 commands finite; no fault"
        );
    }
}
