//! Monte-Carlo sweeps (`safeteach sweep`): many runs of one scenario with parameters drawn from the
//! distributions of its `[sweep]` table, in every requested dynamics form, in parallel.
//!
//! **Draws.** Run `i` of a sweep with base seed `S` has the seed `seed_i = `[`run_seed`]`(S, i)`.
//! Its parameters are drawn from ChaCha8 generators seeded with `seed_i`, one stream per
//! `[sweep]` key (the key's fixed stream number, [`ChaCha8Rng::set_stream`]), so adding or
//! removing a key does not change the values drawn for the others: the robustness sweep
//! (`scenarios/egg_robustness.toml`) draws the same geometry, operator and impulses as the base
//! sweep for the same seed, and only adds sensing errors and plant mismatch. The draw is applied
//! to a clone of the [`ScenarioFile`] ([`draw`]), so a drawn run is an ordinary scenario: its
//! `seed` is `seed_i` (the sensor-noise stream), its `[sweep]` table is removed, and
//! `toml::to_string` writes it back for `safeteach simulate drawn.toml` to replay exactly.
//!
//! **The `[sweep]` table.** Every key is optional; a key that is absent leaves the scenario's
//! value. Scalar distributions are `{ uniform = [lo, hi] }` or `{ choice = [a, b, …] }`; vector
//! distributions (m, rad, or a direction) are `{ uniform = [[lo x, lo y, lo z], [hi x, hi y, hi z]] }`
//! (each component independently), `{ choice = [[x, y, z], …] }` or `{ sphere = r }` (uniform on
//! the sphere of radius `r`). Integer keys (`delay_steps`, `impulses.count`) draw an integer
//! uniformly from `lo..=hi`, or from the choices.
//!
//! | key | unit | applied to |
//! |---|---|---|
//! | `obstacle_offset` | m (vector) | added to each obstacle's centre (drawn per obstacle) |
//! | `safety_distance` | m | replaces every obstacle's `D_s` |
//! | `target_offset` | m (vector) | added to `operator.hand.target.offset` |
//! | `force_limit` | N | `operator.hand.force_limit` |
//! | `hand_stiffness` | N/m | `operator.hand.stiffness` |
//! | `grasp` | s | `operator.hand.grasp` |
//! | `hold` | s | `operator.hand.release = grasp + hold` |
//! | `impulses.count` | – (integer) | number of half-sine impulses appended to `operator.forces` |
//! | `impulses.size` | N | each impulse's peak force |
//! | `impulses.direction` | vector, normalised | each impulse's direction (default `{ sphere = 1.0 }`) |
//! | `impulses.start` | s after grasp | each impulse's start (after `t = 0` without a hand) |
//! | `impulses.duration` | s | each impulse's duration (default 0.05 s) |
//! | `trajectory_end_offset` | m (vector) | added to the last waypoint's offset |
//! | `trajectory_end_rotation` | rad (vector) | added to the last waypoint's rotation vector |
//! | `q0_perturbation` | rad | added to each joint of `robot.q0` (drawn per joint) |
//! | `noise_std` | Nm | `sensors.noise_std` |
//! | `bias` | Nm | `sensors.bias` |
//! | `lowpass_hz` | Hz | `sensors.lowpass_hz` (0 = off) |
//! | `delay_steps` | control periods (integer) | `sensors.delay_steps` |
//! | `mass_scale_percent` | % | plant link `i`'s mass and inertia × (1 + p_i/100), drawn per link |
//! | `payload_mass` | kg | `plant.payload.mass` (at the tool centre unless the scenario gives a `com`) |
//!
//! **Violation.** A run violates safety when a step's true distance (forward kinematics of the
//! plant's state, not the controller's record) is below `D_s − 1 mm`
//! ([`VIOLATION_TOLERANCE_M`]), a command is non-finite, or the plant's integration fails.

use crate::operator::ForceProfile;
use crate::run::{run, RunOptions};
use crate::scenario::{PayloadSpec, Scenario, ScenarioError, ScenarioFile};
use crate::sensors::MAX_DELAY;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use safeteach::barrier::sphere::barrier_value;
use safeteach::{DynamicsForm, Obstacle, StepFlag, StepFlags, StepStatus};
use safeteach_dynamics::{forward_kinematics_velocity, Data};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// A step closer than `D_s − VIOLATION_TOLERANCE_M` to an obstacle's centre is a violation (m).
pub const VIOLATION_TOLERANCE_M: f64 = 1e-3;

/// Confidence level of the upper bounds of the violation rate in `sweep.json`.
pub const CONFIDENCE: f64 = 0.95;

/// Number of worst runs (smallest margin) kept per form.
pub const WORST_RUNS: usize = 5;

// -------------------------------------------------------------------------------------------------
// Distributions and the `[sweep]` table
// -------------------------------------------------------------------------------------------------

/// A distribution of one number.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Scalar {
    /// Uniform on `[lo, hi]` (integers: uniform on `lo..=hi`).
    Uniform([f64; 2]),
    /// One of the values, each equally likely.
    Choice(Vec<f64>),
}

/// A distribution of a 3-vector.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Vector {
    /// Each component uniform on `[lo[k], hi[k]]`: `[[lo x, lo y, lo z], [hi x, hi y, hi z]]`.
    Uniform([[f64; 3]; 2]),
    /// One of the vectors, each equally likely.
    Choice(Vec<[f64; 3]>),
    /// Uniform on the sphere of this radius (a direction, when the radius is 1).
    Sphere(f64),
}

/// `[sweep.impulses]`: half-sine force impulses added to the operator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImpulseSpec {
    /// How many (integer ≥ 0).
    pub count: Scalar,
    /// Peak force (N).
    pub size: Scalar,
    /// Direction (normalised after the draw); default uniform on the unit sphere.
    #[serde(default)]
    pub direction: Option<Vector>,
    /// Start, in seconds after the hand's grasp (after `t = 0` without a hand).
    pub start: Scalar,
    /// Duration (s, > 0); default 0.05 s.
    #[serde(default)]
    pub duration: Option<Scalar>,
}

/// The `[sweep]` table of a scenario, typed. See the module documentation for the keys.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SweepSpec {
    /// Added to each obstacle's centre (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub obstacle_offset: Option<Vector>,
    /// Every obstacle's `D_s` (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub safety_distance: Option<Scalar>,
    /// Added to the hand's target offset (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_offset: Option<Vector>,
    /// The hand's force limit (N).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub force_limit: Option<Scalar>,
    /// The hand's spring stiffness (N/m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hand_stiffness: Option<Scalar>,
    /// Grasp time (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grasp: Option<Scalar>,
    /// Hold duration, `release − grasp` (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hold: Option<Scalar>,
    /// Added impulses.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub impulses: Option<ImpulseSpec>,
    /// Added to the last waypoint's offset (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trajectory_end_offset: Option<Vector>,
    /// Added to the last waypoint's rotation vector (rad).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trajectory_end_rotation: Option<Vector>,
    /// Added to each joint of the start configuration (rad), per joint.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub q0_perturbation: Option<Scalar>,
    /// Sensor noise std (Nm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise_std: Option<Scalar>,
    /// Sensor bias (Nm).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bias: Option<Scalar>,
    /// Sensor low-pass cut-off (Hz; 0 = off).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lowpass_hz: Option<Scalar>,
    /// Sensor delay (control periods, integer).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub delay_steps: Option<Scalar>,
    /// Plant link mass and inertia change (%), per link.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mass_scale_percent: Option<Scalar>,
    /// Plant payload at the tool (kg).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub payload_mass: Option<Scalar>,
}

/// The keys of `[sweep]` with their fixed ChaCha8 stream numbers (never renumber: it would change
/// every recorded draw).
const KEYS: [(&str, u64); 17] = [
    ("obstacle_offset", 1),
    ("safety_distance", 2),
    ("target_offset", 3),
    ("force_limit", 4),
    ("hand_stiffness", 5),
    ("grasp", 6),
    ("hold", 7),
    ("impulses", 8),
    ("trajectory_end_offset", 9),
    ("trajectory_end_rotation", 10),
    ("q0_perturbation", 11),
    ("noise_std", 12),
    ("bias", 13),
    ("lowpass_hz", 14),
    ("delay_steps", 15),
    ("mass_scale_percent", 16),
    ("payload_mass", 17),
];

const IMPULSE_KEYS: [&str; 5] = ["count", "size", "direction", "start", "duration"];

fn stream(key: &str) -> u64 {
    KEYS.iter()
        .find(|(k, _)| *k == key)
        .map(|(_, s)| *s)
        .unwrap_or(0)
}

fn invalid(file: &str, key: &str, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        file: file.into(),
        field: format!("sweep.{key}"),
        reason: reason.into(),
    }
}

/// The message of a `toml` deserialisation error without its line/column decoration.
fn de_message(e: &toml::de::Error) -> String {
    e.message().trim().to_string()
}

impl Scalar {
    fn check(
        &self,
        file: &str,
        key: &str,
        lo_ok: impl Fn(f64) -> bool,
        what: &str,
    ) -> Result<(), ScenarioError> {
        let values: Vec<f64> = match self {
            Scalar::Uniform([lo, hi]) => {
                if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                    return Err(invalid(
                        file,
                        key,
                        format!("uniform needs finite lo ≤ hi, got [{lo}, {hi}]"),
                    ));
                }
                vec![*lo, *hi]
            }
            Scalar::Choice(v) => {
                if v.is_empty() {
                    return Err(invalid(file, key, "choice needs at least one value"));
                }
                if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                    return Err(invalid(
                        file,
                        key,
                        format!("choice values must be finite, got {x}"),
                    ));
                }
                v.clone()
            }
        };
        if let Some(x) = values.iter().find(|x| !lo_ok(**x)) {
            return Err(invalid(file, key, format!("{what}, got {x}")));
        }
        Ok(())
    }

    fn check_integer(&self, file: &str, key: &str, max: f64) -> Result<(), ScenarioError> {
        self.check(
            file,
            key,
            |x| x >= 0.0 && x <= max && x.fract() == 0.0,
            &format!("values must be integers in 0..={max}"),
        )
    }

    fn sample(&self, rng: &mut ChaCha8Rng) -> f64 {
        match self {
            Scalar::Uniform([lo, hi]) => {
                if lo == hi {
                    *lo
                } else {
                    rng.random_range(*lo..=*hi)
                }
            }
            Scalar::Choice(v) => v[rng.random_range(0..v.len())],
        }
    }

    fn sample_integer(&self, rng: &mut ChaCha8Rng) -> usize {
        match self {
            Scalar::Uniform([lo, hi]) => rng.random_range(*lo as usize..=*hi as usize),
            Scalar::Choice(v) => v[rng.random_range(0..v.len())] as usize,
        }
    }
}

impl Vector {
    fn check(&self, file: &str, key: &str) -> Result<(), ScenarioError> {
        match self {
            Vector::Uniform([lo, hi]) => {
                for k in 0..3 {
                    if !(lo[k].is_finite() && hi[k].is_finite() && lo[k] <= hi[k]) {
                        return Err(invalid(file, key, format!("uniform needs finite lo ≤ hi in every component, got {lo:?}, {hi:?}")));
                    }
                }
            }
            Vector::Choice(v) => {
                if v.is_empty() {
                    return Err(invalid(file, key, "choice needs at least one vector"));
                }
                if let Some(x) = v.iter().find(|x| !x.iter().all(|c| c.is_finite())) {
                    return Err(invalid(
                        file,
                        key,
                        format!("choice vectors must be finite, got {x:?}"),
                    ));
                }
            }
            Vector::Sphere(r) => {
                if !(r.is_finite() && *r >= 0.0) {
                    return Err(invalid(
                        file,
                        key,
                        format!("sphere radius must be finite and ≥ 0, got {r}"),
                    ));
                }
            }
        }
        Ok(())
    }

    fn sample(&self, rng: &mut ChaCha8Rng) -> Vector3<f64> {
        match self {
            Vector::Uniform([lo, hi]) => Vector3::from_fn(|k, _| {
                if lo[k] == hi[k] {
                    lo[k]
                } else {
                    rng.random_range(lo[k]..=hi[k])
                }
            }),
            Vector::Choice(v) => Vector3::from(v[rng.random_range(0..v.len())]),
            Vector::Sphere(r) => {
                // Uniform on the sphere: z uniform in [−1, 1], azimuth uniform (Archimedes).
                let z: f64 = rng.random_range(-1.0..=1.0);
                let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let s = (1.0 - z * z).max(0.0).sqrt();
                Vector3::new(s * phi.cos(), s * phi.sin(), z) * *r
            }
        }
    }
}

/// A scalar key with its range check: key, distribution, accepted values, what to say otherwise.
type ScalarCheck<'a> = (
    &'a str,
    &'a Option<Scalar>,
    &'a dyn Fn(f64) -> bool,
    &'a str,
);

impl SweepSpec {
    /// Parses a `[sweep]` table; `file` names the scenario in errors. Every error names the
    /// offending key as `sweep.<key>` (or `sweep.impulses.<key>`).
    pub fn parse(table: &toml::Table, file: &str) -> Result<Self, ScenarioError> {
        let names: Vec<&str> = KEYS.iter().map(|(k, _)| *k).collect();
        for (key, value) in table {
            if !names.contains(&key.as_str()) {
                return Err(invalid(
                    file,
                    key,
                    format!("unknown key; expected one of: {}", names.join(", ")),
                ));
            }
            if key == "impulses" {
                let Some(sub) = value.as_table() else {
                    return Err(invalid(file, key, "must be a table with count, size, start (and optional direction, duration)"));
                };
                for (k, v) in sub {
                    let path = format!("impulses.{k}");
                    if !IMPULSE_KEYS.contains(&k.as_str()) {
                        return Err(invalid(
                            file,
                            &path,
                            format!("unknown key; expected one of: {}", IMPULSE_KEYS.join(", ")),
                        ));
                    }
                    let r = if k == "direction" {
                        v.clone().try_into::<Vector>().map(|_| ())
                    } else {
                        v.clone().try_into::<Scalar>().map(|_| ())
                    };
                    r.map_err(|e| invalid(file, &path, de_message(&e)))?;
                }
            }
            // Type-check this key alone, so that the error names it.
            let mut one = toml::Table::new();
            one.insert(key.clone(), value.clone());
            one.try_into::<SweepSpec>()
                .map_err(|e| invalid(file, key, de_message(&e)))?;
        }
        let spec: SweepSpec = table
            .clone()
            .try_into()
            .map_err(|e| invalid(file, "", de_message(&e)))?;
        spec.validate(file)?;
        Ok(spec)
    }

    /// Checks the ranges: every error names `sweep.<key>`.
    pub fn validate(&self, file: &str) -> Result<(), ScenarioError> {
        let any = |_: f64| true;
        let nonneg = |x: f64| x >= 0.0;
        let pos = |x: f64| x > 0.0;
        for (k, v) in [
            ("obstacle_offset", &self.obstacle_offset),
            ("target_offset", &self.target_offset),
            ("trajectory_end_offset", &self.trajectory_end_offset),
            ("trajectory_end_rotation", &self.trajectory_end_rotation),
        ] {
            if let Some(v) = v {
                v.check(file, k)?;
            }
        }
        let scalars: [ScalarCheck<'_>; 10] = [
            (
                "safety_distance",
                &self.safety_distance,
                &pos,
                "must be > 0",
            ),
            ("force_limit", &self.force_limit, &nonneg, "must be ≥ 0"),
            (
                "hand_stiffness",
                &self.hand_stiffness,
                &nonneg,
                "must be ≥ 0",
            ),
            ("grasp", &self.grasp, &any, ""),
            ("hold", &self.hold, &pos, "must be > 0"),
            ("q0_perturbation", &self.q0_perturbation, &any, ""),
            ("noise_std", &self.noise_std, &nonneg, "must be ≥ 0"),
            ("bias", &self.bias, &any, ""),
            ("lowpass_hz", &self.lowpass_hz, &nonneg, "must be ≥ 0"),
            ("payload_mass", &self.payload_mass, &nonneg, "must be ≥ 0"),
        ];
        for (k, v, ok, what) in scalars {
            if let Some(v) = v {
                v.check(file, k, ok, what)?;
            }
        }
        if let Some(m) = &self.mass_scale_percent {
            m.check(
                file,
                "mass_scale_percent",
                |x| x > -100.0,
                "must be > −100 %",
            )?;
        }
        if let Some(d) = &self.delay_steps {
            d.check_integer(file, "delay_steps", MAX_DELAY as f64)?;
        }
        if let Some(i) = &self.impulses {
            i.count.check_integer(file, "impulses.count", 100.0)?;
            i.size.check(file, "impulses.size", nonneg, "must be ≥ 0")?;
            i.start.check(file, "impulses.start", any, "")?;
            if let Some(d) = &i.direction {
                d.check(file, "impulses.direction")?;
            }
            if let Some(d) = &i.duration {
                d.check(file, "impulses.duration", pos, "must be > 0")?;
            }
        }
        Ok(())
    }

    /// Checks that the scenario has what the keys change (a hand, waypoints, obstacles).
    fn check_applicable(&self, file: &ScenarioFile, source: &str) -> Result<(), ScenarioError> {
        let hand_keys = [
            ("target_offset", self.target_offset.is_some()),
            ("force_limit", self.force_limit.is_some()),
            ("hand_stiffness", self.hand_stiffness.is_some()),
            ("grasp", self.grasp.is_some()),
            ("hold", self.hold.is_some()),
        ];
        if file.operator.hand.is_none() {
            if let Some((k, _)) = hand_keys.iter().find(|(_, present)| *present) {
                return Err(invalid(source, k, "the scenario has no [operator.hand]"));
            }
        }
        if file.trajectory.waypoints.is_empty() {
            for (k, p) in [
                (
                    "trajectory_end_offset",
                    self.trajectory_end_offset.is_some(),
                ),
                (
                    "trajectory_end_rotation",
                    self.trajectory_end_rotation.is_some(),
                ),
            ] {
                if p {
                    return Err(invalid(
                        source,
                        k,
                        "the scenario has no trajectory waypoints",
                    ));
                }
            }
        }
        if file.obstacles.is_empty() {
            for (k, p) in [
                ("obstacle_offset", self.obstacle_offset.is_some()),
                ("safety_distance", self.safety_distance.is_some()),
            ] {
                if p {
                    return Err(invalid(source, k, "the scenario has no obstacles"));
                }
            }
        }
        if self.q0_perturbation.is_some() && file.robot.q0.len() != 6 {
            return Err(invalid(
                source,
                "q0_perturbation",
                "robot.q0 needs 6 values",
            ));
        }
        Ok(())
    }

    /// Names of the drawn parameters, in the order of [`SweepSpec::apply`]'s values.
    pub fn parameter_names(&self, file: &ScenarioFile) -> Vec<String> {
        let mut n = Vec::new();
        let v3 = |n: &mut Vec<String>, p: &str| {
            for c in ["x", "y", "z"] {
                n.push(format!("{p}_{c}"));
            }
        };
        if self.obstacle_offset.is_some() {
            for i in 0..file.obstacles.len() {
                v3(
                    &mut n,
                    &if i == 0 {
                        "obstacle_offset".to_string()
                    } else {
                        format!("obstacle{i}_offset")
                    },
                );
            }
        }
        if self.safety_distance.is_some() {
            n.push("safety_distance".into());
        }
        if self.target_offset.is_some() {
            v3(&mut n, "target_offset");
        }
        for (k, p) in [
            ("force_limit", self.force_limit.is_some()),
            ("hand_stiffness", self.hand_stiffness.is_some()),
            ("grasp", self.grasp.is_some()),
            ("hold", self.hold.is_some()),
        ] {
            if p {
                n.push(k.into());
            }
        }
        if self.impulses.is_some() {
            for k in [
                "impulses_count",
                "impulses_max_peak",
                "impulses_max_toward_obstacle",
            ] {
                n.push(k.into());
            }
        }
        if self.trajectory_end_offset.is_some() {
            v3(&mut n, "trajectory_end_offset");
        }
        if self.trajectory_end_rotation.is_some() {
            v3(&mut n, "trajectory_end_rotation");
        }
        if self.q0_perturbation.is_some() {
            for j in 1..=6 {
                n.push(format!("q0_perturbation_{j}"));
            }
        }
        for (k, p) in [
            ("noise_std", self.noise_std.is_some()),
            ("bias", self.bias.is_some()),
            ("lowpass_hz", self.lowpass_hz.is_some()),
            ("delay_steps", self.delay_steps.is_some()),
        ] {
            if p {
                n.push(k.into());
            }
        }
        if self.mass_scale_percent.is_some() {
            for j in 1..=6 {
                n.push(format!("mass_scale_percent_{j}"));
            }
        }
        if self.payload_mass.is_some() {
            n.push("payload_mass".into());
        }
        n
    }

    /// Applies the draw of seed `seed` to a clone of `file`: returns the drawn scenario and the
    /// drawn values (flattened, in the order of [`SweepSpec::parameter_names`]).
    ///
    /// `impulses_max_toward_obstacle` is the largest component of an impulse's peak force along
    /// the direction from the tool's start position to obstacle 0 (N), when obstacle 0 is given
    /// by `center_from_start`; NaN otherwise.
    pub fn apply(
        &self,
        file: &ScenarioFile,
        source: &str,
        seed: u64,
    ) -> Result<(ScenarioFile, Vec<f64>), ScenarioError> {
        self.check_applicable(file, source)?;
        let mut f = file.clone();
        let mut vals = Vec::new();
        let rng = |key: &str| {
            let mut r = ChaCha8Rng::seed_from_u64(seed);
            r.set_stream(stream(key));
            r
        };
        if let Some(d) = &self.obstacle_offset {
            let mut r = rng("obstacle_offset");
            for o in &mut f.obstacles {
                let off = d.sample(&mut r);
                vals.extend(off.iter());
                match (&mut o.center, &mut o.center_from_start) {
                    (Some(c), _) => *c = (Vector3::from(*c) + off).into(),
                    (None, Some(c)) => *c = (Vector3::from(*c) + off).into(),
                    (None, None) => {}
                }
            }
        }
        if let Some(d) = &self.safety_distance {
            let x = d.sample(&mut rng("safety_distance"));
            vals.push(x);
            for o in &mut f.obstacles {
                o.safety_distance = x;
            }
        }
        if let Some(d) = &self.target_offset {
            let off = d.sample(&mut rng("target_offset"));
            vals.extend(off.iter());
            if let Some(h) = &mut f.operator.hand {
                h.target.offset = (Vector3::from(h.target.offset) + off).into();
            }
        }
        if let Some(d) = &self.force_limit {
            let x = d.sample(&mut rng("force_limit"));
            vals.push(x);
            if let Some(h) = &mut f.operator.hand {
                h.force_limit = x;
            }
        }
        if let Some(d) = &self.hand_stiffness {
            let x = d.sample(&mut rng("hand_stiffness"));
            vals.push(x);
            if let Some(h) = &mut f.operator.hand {
                h.stiffness = x;
            }
        }
        if let Some(d) = &self.grasp {
            let x = d.sample(&mut rng("grasp"));
            vals.push(x);
            if let Some(h) = &mut f.operator.hand {
                let hold = h.release - h.grasp;
                h.grasp = x;
                h.release = x + hold;
            }
        }
        if let Some(d) = &self.hold {
            let x = d.sample(&mut rng("hold"));
            vals.push(x);
            if let Some(h) = &mut f.operator.hand {
                h.release = h.grasp + x;
            }
        }
        if let Some(imp) = &self.impulses {
            let mut r = rng("impulses");
            let count = imp.count.sample_integer(&mut r);
            let t0 = f.operator.hand.as_ref().map_or(0.0, |h| h.grasp);
            let toward = f
                .obstacles
                .first()
                .and_then(|o| o.center_from_start)
                .map(Vector3::from)
                .and_then(|c| c.try_normalize(1e-12));
            let (mut max_peak, mut max_toward) =
                (0.0f64, if toward.is_some() { 0.0 } else { f64::NAN });
            let default_dir = Vector::Sphere(1.0);
            for _ in 0..count {
                let size = imp.size.sample(&mut r);
                let dir = imp
                    .direction
                    .as_ref()
                    .unwrap_or(&default_dir)
                    .sample(&mut r);
                let dir = dir.try_normalize(1e-12).unwrap_or_else(Vector3::x);
                let start = t0 + imp.start.sample(&mut r);
                let duration = imp.duration.as_ref().map_or(0.05, |d| d.sample(&mut r));
                let force = dir * size;
                max_peak = max_peak.max(size);
                if let Some(u) = toward {
                    max_toward = max_toward.max(force.dot(&u));
                }
                f.operator.forces.push(ForceProfile::Impulse {
                    start,
                    duration,
                    force: force.into(),
                });
            }
            vals.extend([count as f64, max_peak, max_toward]);
        }
        if let Some(d) = &self.trajectory_end_offset {
            let off = d.sample(&mut rng("trajectory_end_offset"));
            vals.extend(off.iter());
            if let Some(w) = f.trajectory.waypoints.last_mut() {
                w.offset = (Vector3::from(w.offset) + off).into();
            }
        }
        if let Some(d) = &self.trajectory_end_rotation {
            let off = d.sample(&mut rng("trajectory_end_rotation"));
            vals.extend(off.iter());
            if let Some(w) = f.trajectory.waypoints.last_mut() {
                w.rotation = (Vector3::from(w.rotation) + off).into();
            }
        }
        if let Some(d) = &self.q0_perturbation {
            let mut r = rng("q0_perturbation");
            for q in &mut f.robot.q0 {
                let x = d.sample(&mut r);
                vals.push(x);
                *q += x;
            }
        }
        if let Some(d) = &self.noise_std {
            f.sensors.noise_std = d.sample(&mut rng("noise_std"));
            vals.push(f.sensors.noise_std);
        }
        if let Some(d) = &self.bias {
            f.sensors.bias = d.sample(&mut rng("bias"));
            vals.push(f.sensors.bias);
        }
        if let Some(d) = &self.lowpass_hz {
            f.sensors.lowpass_hz = d.sample(&mut rng("lowpass_hz"));
            vals.push(f.sensors.lowpass_hz);
        }
        if let Some(d) = &self.delay_steps {
            f.sensors.delay_steps = d.sample_integer(&mut rng("delay_steps"));
            vals.push(f.sensors.delay_steps as f64);
        }
        if let Some(d) = &self.mass_scale_percent {
            let mut r = rng("mass_scale_percent");
            let base: Vec<f64> = match f.plant.mass_scale.len() {
                6 => f.plant.mass_scale.clone(),
                1 => vec![f.plant.mass_scale[0]; 6],
                n => {
                    return Err(invalid(
                        source,
                        "mass_scale_percent",
                        format!("plant.mass_scale needs 1 or 6 values, got {n}"),
                    ))
                }
            };
            let mut scale = Vec::with_capacity(6);
            for b in base {
                let p = d.sample(&mut r);
                vals.push(p);
                scale.push(b * (1.0 + p / 100.0));
            }
            f.plant.mass_scale = scale;
        }
        if let Some(d) = &self.payload_mass {
            let m = d.sample(&mut rng("payload_mass"));
            vals.push(m);
            let com = f.plant.payload.as_ref().map_or([0.0; 3], |p| p.com);
            f.plant.payload = Some(PayloadSpec { mass: m, com });
        }
        f.seed = seed;
        f.sweep = None;
        f.name = format!("{}-draw-{seed}", file.name);
        f.description = format!(
            "sweep draw of scenario `{}` with seed {seed}: {}",
            file.name, file.description
        );
        Ok((f, vals))
    }
}

/// Parses the `[sweep]` table of `file` (an error naming `sweep` if there is none).
pub fn spec_of(file: &ScenarioFile, source: &str) -> Result<SweepSpec, ScenarioError> {
    match &file.sweep {
        Some(t) => SweepSpec::parse(t, source),
        None => Err(ScenarioError::Invalid {
            file: source.into(),
            field: "sweep".into(),
            reason: "the scenario has no [sweep] table of distributions".into(),
        }),
    }
}

/// The sweep draw of seed `seed`: the scenario with the parameters of its `[sweep]` table drawn
/// (see the module documentation). `safeteach simulate SCENARIO --seed S` runs `draw(file, S)`;
/// the seed of run `i` of a sweep with base seed `B` is [`run_seed`]`(B, i)`.
pub fn draw(file: &ScenarioFile, seed: u64) -> Result<ScenarioFile, ScenarioError> {
    draw_named(file, &file.name, seed)
}

/// [`draw`], with `source` (e.g. the file's path) naming the scenario in errors.
pub fn draw_named(
    file: &ScenarioFile,
    source: &str,
    seed: u64,
) -> Result<ScenarioFile, ScenarioError> {
    let spec = spec_of(file, source)?;
    spec.apply(file, source, seed).map(|(f, _)| f)
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of run `i` of a sweep with base seed `base`: `splitmix64(splitmix64(base) ^ i)`.
pub fn run_seed(base: u64, i: u64) -> u64 {
    splitmix64(splitmix64(base) ^ i)
}

// -------------------------------------------------------------------------------------------------
// Running a sweep
// -------------------------------------------------------------------------------------------------

/// Options of a sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepOptions {
    /// Number of draws (each run in every form).
    pub runs: usize,
    /// Base seed (`run_seed(seed, i)` for draw `i`).
    pub seed: u64,
    /// Dynamics forms.
    pub forms: Vec<DynamicsForm>,
    /// Override of the scenario's duration (s).
    pub duration: Option<f64>,
}

/// `|`-separated names of the statuses in a bit set of [`RunRow::statuses`].
pub fn status_names(bits: u32) -> String {
    StepStatus::ALL
        .iter()
        .enumerate()
        .filter(|(i, _)| bits & (1 << i) != 0)
        .map(|(_, s)| s.as_str())
        .collect::<Vec<_>>()
        .join("|")
}

/// What one run (one draw in one form) gave.
#[derive(Clone, Debug, PartialEq)]
pub struct RunRow {
    /// Draw index `i`.
    pub index: usize,
    /// `run_seed(base, i)`: `safeteach simulate SCENARIO --seed <seed>` replays the draw.
    pub seed: u64,
    /// Dynamics form.
    pub form: DynamicsForm,
    /// Drawn parameters, aligned with [`SweepResult::parameter_names`].
    pub params: Vec<f64>,
    /// What was measured (its fields read through `RunRow` by `Deref`).
    pub measured: RunRowCore,
}

impl std::ops::Deref for RunRow {
    type Target = RunRowCore;
    fn deref(&self) -> &RunRowCore {
        &self.measured
    }
}

impl std::ops::DerefMut for RunRow {
    fn deref_mut(&mut self) -> &mut RunRowCore {
        &mut self.measured
    }
}

/// A draw that could not be run (its scenario is invalid, e.g. a start inside an obstacle).
#[derive(Clone, Debug, PartialEq)]
pub struct InvalidDraw {
    /// Draw index.
    pub index: usize,
    /// Its seed.
    pub seed: u64,
    /// Why.
    pub reason: String,
}

/// A whole sweep.
#[derive(Clone, Debug)]
pub struct SweepResult {
    /// Scenario name.
    pub scenario: String,
    /// Where it came from.
    pub source: String,
    /// The options.
    pub options: SweepOptions,
    /// The `[sweep]` table, typed.
    pub spec: SweepSpec,
    /// Names of the drawn parameters.
    pub parameter_names: Vec<String>,
    /// One row per (draw, form), ordered by draw then form.
    pub rows: Vec<RunRow>,
    /// Draws that could not be run.
    pub invalid: Vec<InvalidDraw>,
    /// Wall time of the whole sweep (s).
    pub wall_s: f64,
    /// Threads used.
    pub threads: usize,
}

/// What can go wrong in a sweep.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The scenario or its `[sweep]` table is wrong.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// Nothing to do.
    #[error("{0}")]
    Options(String),
    /// The controller could not be built for a drawn scenario.
    #[error(
        "draw {index} (seed {seed}), form {form}: the controller could not be built: {reason}"
    )]
    Controller {
        /// Draw index.
        index: usize,
        /// Seed.
        seed: u64,
        /// Form.
        form: &'static str,
        /// The controller's error.
        reason: String,
    },
    /// An output could not be written.
    #[error("cannot write {}: {reason}", path.display())]
    Write {
        /// The path.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

/// Draw `index` of a sweep as a scenario file, with the sweep's duration and the given form: the
/// exact scenario that run was. `toml::to_string` of it replays with `safeteach simulate`.
pub fn drawn_file(
    file: &ScenarioFile,
    spec: &SweepSpec,
    source: &str,
    seed: u64,
    duration: Option<f64>,
    form: Option<DynamicsForm>,
) -> Result<(ScenarioFile, Vec<f64>), ScenarioError> {
    let (mut f, vals) = spec.apply(file, source, seed)?;
    if let Some(d) = duration {
        f.duration = d;
    }
    if let Some(form) = form {
        f.controller.form = form;
    }
    Ok((f, vals))
}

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
        if rec.flags.contains(StepFlag::EffortLimit) {
            c.effort_limit_steps += 1;
        }
        let status = StepStatus::ALL.iter().position(|x| *x == rec.status);
        c.statuses |= 1 << status.unwrap_or(0);
        c.flags |= rec.flags;
    }
    c.violation = c.min_margin < -VIOLATION_TOLERANCE_M
        || c.min_margin.is_nan()
        || c.non_finite_command
        || c.plant_failure.is_some();
    c.wall_s = t0.elapsed().as_secs_f64();
    Ok(c)
}

/// The measured part of a [`RunRow`] (everything but the draw).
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
    /// Bit set of the statuses seen: bit `i` is `StepStatus::ALL[i]` ([`status_names`]).
    pub statuses: u32,
    /// Union of the flags seen.
    pub flags: StepFlags,
    /// Some command was not finite.
    pub non_finite_command: bool,
    /// The plant's integration failed (at this step).
    pub plant_failure: Option<usize>,
    /// The run violated safety (see the module documentation).
    pub violation: bool,
    /// Wall time of the run (s; in a [`RunRow`], resolving the drawn scenario included).
    pub wall_s: f64,
}

enum Outcome {
    Row(RunRow),
    Invalid(InvalidDraw),
}

/// Runs a sweep of `file` (resolved against `base` for relative URDF paths; `source` names it in
/// errors): `opt.runs` draws, each in every form of `opt.forms`, in parallel on rayon's pool.
/// `progress` is called after each finished run (from any thread).
pub fn sweep(
    file: &ScenarioFile,
    source: &str,
    base: Option<&Path>,
    opt: &SweepOptions,
    progress: &(dyn Fn() + Sync),
) -> Result<SweepResult, SweepError> {
    if opt.forms.is_empty() {
        return Err(SweepError::Options("no dynamics form to sweep".into()));
    }
    if let Some(d) = opt.duration {
        if !(d.is_finite() && d > 0.0 && d <= 3600.0) {
            return Err(SweepError::Options(format!(
                "--duration must be in (0, 3600] s, got {d}"
            )));
        }
    }
    let spec = spec_of(file, source)?;
    spec.check_applicable(file, source)?;
    let names = spec.parameter_names(file);
    let start = Instant::now();
    let jobs: Vec<(usize, DynamicsForm)> = (0..opt.runs)
        .flat_map(|i| opt.forms.iter().map(move |f| (i, *f)))
        .collect();
    let done = AtomicUsize::new(0);
    let outcomes: Vec<Result<Outcome, SweepError>> = jobs
        .par_iter()
        .map(|&(i, form)| {
            let seed = run_seed(opt.seed, i as u64);
            let t0 = Instant::now();
            let (f, params) = drawn_file(file, &spec, source, seed, opt.duration, Some(form))?;
            let label = format!("{source} (draw {i}, seed {seed})");
            let out = match Scenario::resolve(f, &label, base) {
                Err(e) => Ok(Outcome::Invalid(InvalidDraw {
                    index: i,
                    seed,
                    reason: e.to_string(),
                })),
                Ok(sc) => {
                    let mut measured = measure(&sc, form).map_err(|e| SweepError::Controller {
                        index: i,
                        seed,
                        form: form.as_str(),
                        reason: e.to_string(),
                    })?;
                    measured.wall_s = t0.elapsed().as_secs_f64();
                    Ok(Outcome::Row(RunRow {
                        index: i,
                        seed,
                        form,
                        params,
                        measured,
                    }))
                }
            };
            done.fetch_add(1, Ordering::Relaxed);
            progress();
            out
        })
        .collect();
    let mut rows = Vec::with_capacity(outcomes.len());
    let mut invalid: Vec<InvalidDraw> = Vec::new();
    for o in outcomes {
        match o? {
            Outcome::Row(r) => rows.push(r),
            Outcome::Invalid(d) => {
                if invalid.last().is_none_or(|l| l.index != d.index) {
                    invalid.push(d);
                }
            }
        }
    }
    Ok(SweepResult {
        scenario: file.name.clone(),
        source: source.into(),
        options: opt.clone(),
        spec,
        parameter_names: names,
        rows,
        invalid,
        wall_s: start.elapsed().as_secs_f64(),
        threads: rayon::current_num_threads(),
    })
}

// -------------------------------------------------------------------------------------------------
// Statistics
// -------------------------------------------------------------------------------------------------

/// `ln P(X ≤ x)` for `X ~ Binomial(n, p)`, summed in log space.
fn ln_binomial_cdf(x: usize, n: usize, p: f64) -> f64 {
    if p <= 0.0 {
        return 0.0;
    }
    if p >= 1.0 {
        return if x >= n { 0.0 } else { f64::NEG_INFINITY };
    }
    let (lp, lq) = (p.ln(), (-p).ln_1p());
    // ln pmf(k) by recurrence from ln pmf(0) = n ln(1 − p).
    let mut ln_pmf = n as f64 * lq;
    let mut acc = ln_pmf;
    for k in 0..x.min(n) {
        ln_pmf += ((n - k) as f64).ln() - ((k + 1) as f64).ln() + lp - lq;
        let (a, b) = if acc > ln_pmf {
            (acc, ln_pmf)
        } else {
            (ln_pmf, acc)
        };
        acc = a + (b - a).exp().ln_1p();
    }
    acc
}

/// One-sided Clopper–Pearson upper bound of a binomial rate at `confidence` for `x` events in
/// `n` trials: the `p` with `P(X ≤ x; n, p) = 1 − confidence` (`1 − (1 − confidence)^(1/n)` for
/// `x = 0`, ≈ 3/n at 95 %). 1 when `x = n`; NaN when `n = 0`.
pub fn clopper_pearson_upper(x: usize, n: usize, confidence: f64) -> f64 {
    if n == 0 {
        return f64::NAN;
    }
    if x >= n {
        return 1.0;
    }
    let alpha = 1.0 - confidence;
    if x == 0 {
        return 1.0 - alpha.powf(1.0 / n as f64);
    }
    let target = alpha.ln();
    let (mut lo, mut hi) = (x as f64 / n as f64, 1.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if ln_binomial_cdf(x, n, mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The `q`-quantile (0..=1) of sorted finite values by linear interpolation; NaN if empty.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (i, frac) = (pos.floor() as usize, pos.fract());
    if i + 1 < sorted.len() {
        sorted[i] + (sorted[i + 1] - sorted[i]) * frac
    } else {
        sorted[i]
    }
}

/// Ranks (1-based, ties averaged).
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for k in i..=j {
            r[idx[k]] = avg;
        }
        i = j + 1;
    }
    r
}

/// Spearman's rank correlation of `x` and `y` over the pairs where both are finite; NaN when
/// fewer than 3 pairs or one side is constant.
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    let (xs, ys): (Vec<f64>, Vec<f64>) = x
        .iter()
        .zip(y)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| (*a, *b))
        .unzip();
    if xs.len() < 3 {
        return f64::NAN;
    }
    let (rx, ry) = (ranks(&xs), ranks(&ys));
    let n = rx.len() as f64;
    let (mx, my) = (rx.iter().sum::<f64>() / n, ry.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in rx.iter().zip(&ry) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    if sxx <= 0.0 || syy <= 0.0 {
        return f64::NAN;
    }
    sxy / (sxx * syy).sqrt()
}

/// Statistics of one form.
#[derive(Clone, Debug, PartialEq)]
pub struct FormStats {
    /// The form.
    pub form: DynamicsForm,
    /// Runs.
    pub runs: usize,
    /// Runs with a violation.
    pub violations: usize,
    /// `violations / runs`.
    pub rate: f64,
    /// One-sided Clopper–Pearson upper bound at [`CONFIDENCE`].
    pub rate_upper: f64,
    /// Smallest, 5th percentile and median of the runs' min margin (m).
    pub min_margin: f64,
    /// 5th percentile (m).
    pub p5_margin: f64,
    /// Median (m).
    pub median_margin: f64,
    /// Largest `|τ|` over the runs (Nm).
    pub max_tau: f64,
    /// Largest `|τ|/τ_max` over the runs.
    pub max_effort_ratio: f64,
    /// Runs with at least one `effort_limit` step.
    pub effort_limit_runs: usize,
    /// Largest `|τ̇|` over the runs (Nm/s).
    pub max_torque_rate: f64,
    /// Runs with at least one `torque_rate_limit` step.
    pub torque_rate_runs: usize,
    /// Runs with a fault status.
    pub fault_runs: usize,
    /// Union of the flags seen.
    pub flags: StepFlags,
    /// Indices into [`SweepResult::rows`] of the [`WORST_RUNS`] runs with the smallest margin.
    pub worst: Vec<usize>,
}

impl SweepResult {
    /// Statistics per form, in the order of `options.forms`.
    pub fn stats(&self) -> Vec<FormStats> {
        self.options
            .forms
            .iter()
            .map(|&form| {
                let idx: Vec<usize> = (0..self.rows.len())
                    .filter(|&i| self.rows[i].form == form)
                    .collect();
                let rows: Vec<&RunRow> = idx.iter().map(|&i| &self.rows[i]).collect();
                let n = rows.len();
                let violations = rows.iter().filter(|r| r.violation).count();
                let mut m: Vec<f64> = rows
                    .iter()
                    .map(|r| r.min_margin)
                    .filter(|x| x.is_finite())
                    .collect();
                m.sort_by(f64::total_cmp);
                let mut worst = idx.clone();
                worst.sort_by(|&a, &b| self.rows[a].min_margin.total_cmp(&self.rows[b].min_margin));
                worst.truncate(WORST_RUNS);
                let fault_bits = !0b11u32;
                FormStats {
                    form,
                    runs: n,
                    violations,
                    rate: if n > 0 {
                        violations as f64 / n as f64
                    } else {
                        f64::NAN
                    },
                    rate_upper: clopper_pearson_upper(violations, n, CONFIDENCE),
                    min_margin: m.first().copied().unwrap_or(f64::NAN),
                    p5_margin: quantile(&m, 0.05),
                    median_margin: quantile(&m, 0.5),
                    max_tau: rows.iter().map(|r| r.max_tau).fold(0.0, f64::max),
                    max_effort_ratio: rows.iter().map(|r| r.max_effort_ratio).fold(0.0, f64::max),
                    effort_limit_runs: rows.iter().filter(|r| r.effort_limit_steps > 0).count(),
                    max_torque_rate: rows.iter().map(|r| r.max_torque_rate).fold(0.0, f64::max),
                    torque_rate_runs: rows
                        .iter()
                        .filter(|r| r.flags.contains(StepFlag::TorqueRateLimit))
                        .count(),
                    fault_runs: rows.iter().filter(|r| r.statuses & fault_bits != 0).count(),
                    flags: rows.iter().fold(StepFlags::default(), |a, r| a | r.flags),
                    worst,
                }
            })
            .collect()
    }

    /// Spearman correlation of each drawn parameter with the min margin, over the runs of
    /// `form`, sorted by decreasing absolute value (parameters that never vary are left out).
    pub fn correlations(&self, form: DynamicsForm) -> Vec<(String, f64)> {
        let rows: Vec<&RunRow> = self.rows.iter().filter(|r| r.form == form).collect();
        let y: Vec<f64> = rows.iter().map(|r| r.min_margin).collect();
        let mut c: Vec<(String, f64)> = self
            .parameter_names
            .iter()
            .enumerate()
            .map(|(k, n)| {
                let x: Vec<f64> = rows.iter().map(|r| r.params[k]).collect();
                (n.clone(), spearman(&x, &y))
            })
            .filter(|(_, r)| r.is_finite())
            .collect();
        c.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
        c
    }

    /// Throughput: runs per second of wall time.
    pub fn throughput(&self) -> f64 {
        self.rows.len() as f64 / self.wall_s.max(1e-12)
    }

    /// `runs.csv`: one row per run and form.
    pub fn write_csv(&self, path: &Path) -> Result<(), SweepError> {
        let werr = |e: std::io::Error| SweepError::Write {
            path: path.to_path_buf(),
            reason: e.to_string(),
        };
        let f = std::fs::File::create(path).map_err(werr)?;
        let mut w = BufWriter::new(f);
        let mut header = vec![
            "index",
            "seed",
            "form",
            "violation",
            "min_margin_m",
            "min_margin_time_s",
            "min_h",
            "active_time_s",
            "min_tank_energy_j",
            "max_abs_tau_nm",
            "max_effort_ratio",
            "max_abs_tau_rate_nm_s",
            "effort_limit_steps",
            "plant_failure_step",
            "non_finite_command",
            "statuses",
            "flags",
            "wall_s",
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
        header.extend(self.parameter_names.iter().cloned());
        writeln!(w, "{}", header.join(",")).map_err(werr)?;
        for r in &self.rows {
            let mut cols = vec![
                r.index.to_string(),
                r.seed.to_string(),
                r.form.as_str().to_string(),
                u8::from(r.violation).to_string(),
                num(r.min_margin),
                num(r.min_margin_time),
                num(r.min_h),
                num(r.active_time),
                num(r.min_tank_energy),
                num(r.max_tau),
                num(r.max_effort_ratio),
                num(r.max_torque_rate),
                r.effort_limit_steps.to_string(),
                r.plant_failure.map_or(String::new(), |k| k.to_string()),
                u8::from(r.non_finite_command).to_string(),
                status_names(r.statuses),
                r.flags.to_string(),
                format!("{:.4}", r.wall_s),
            ];
            cols.extend(r.params.iter().map(|x| num(*x)));
            writeln!(w, "{}", cols.join(",")).map_err(werr)?;
        }
        w.flush().map_err(werr)
    }

    /// The content of `sweep.json`.
    pub fn summary_json(&self, command_line: &str) -> Value {
        let stats = self.stats();
        let forms: Vec<Value> = stats
            .iter()
            .map(|s| {
                let worst: Vec<Value> = s
                    .worst
                    .iter()
                    .map(|&i| {
                        let r = &self.rows[i];
                        json!({
                            "index": r.index,
                            "seed": r.seed,
                            "min_margin_m": fin(r.min_margin),
                            "min_margin_time_s": fin(r.min_margin_time),
                            "min_h": fin(r.min_h),
                            "violation": r.violation,
                            "max_abs_tau_nm": fin(r.max_tau),
                            "flags": r.flags.to_string(),
                            "replay": replay_name(r),
                        })
                    })
                    .collect();
                json!({
                    "form": s.form.as_str(),
                    "runs": s.runs,
                    "violations": s.violations,
                    "violation_rate": fin(s.rate),
                    "violation_rate_upper_95": fin(s.rate_upper),
                    "min_margin_m": { "min": fin(s.min_margin), "p5": fin(s.p5_margin), "median": fin(s.median_margin) },
                    "max_abs_tau_nm": fin(s.max_tau),
                    "max_effort_ratio": fin(s.max_effort_ratio),
                    "effort_limit_runs": s.effort_limit_runs,
                    "max_abs_tau_rate_nm_s": fin(s.max_torque_rate),
                    "torque_rate_limit_runs": s.torque_rate_runs,
                    "fault_runs": s.fault_runs,
                    "flags_seen": s.flags.to_string(),
                    "worst": worst,
                })
            })
            .collect();
        let first = self.options.forms[0];
        let corr: Vec<Value> = self
            .correlations(first)
            .into_iter()
            .map(|(n, r)| json!({ "parameter": n, "spearman": r }))
            .collect();
        json!({
            "scenario": self.scenario,
            "source": self.source,
            "command_line": command_line,
            "runs": self.options.runs,
            "base_seed": self.options.seed,
            "seed_rule": "seed_i = splitmix64(splitmix64(base_seed) ^ i); `safeteach simulate SCENARIO --seed seed_i` replays draw i",
            "duration_s": self.options.duration,
            "forms": forms,
            "invalid_draws": self.invalid.iter().map(|d| json!({"index": d.index, "seed": d.seed, "reason": d.reason})).collect::<Vec<_>>(),
            "violation_definition": format!("a step with ‖Δρ‖ < D_s − {} mm (true plant state), a non-finite command, or a plant failure", VIOLATION_TOLERANCE_M * 1e3),
            "spearman_with_min_margin": { "form": first.as_str(), "parameters": corr },
            "throughput_runs_per_s": self.throughput(),
            "wall_s": self.wall_s,
            "threads": self.threads,
            "sweep_spec": serde_json::to_value(&self.spec).unwrap_or(Value::Null),
        })
    }
}

fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else if x.is_nan() {
        "nan".into()
    } else if x > 0.0 {
        "inf".into()
    } else {
        "-inf".into()
    }
}

fn fin(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}

/// File name of the replay scenario of a run (under `replay/` of the output directory).
pub fn replay_name(r: &RunRow) -> String {
    format!("replay/{}-seed-{}.toml", r.form.as_str(), r.seed)
}

/// Writes `runs.csv`, `sweep.json`, the scenarios of the worst runs, of the violating runs and of
/// the runs with a fault status (at most 100 of each) under `replay/`, and the plots ([`crate::sweep_plots`]) into `dir`. Returns the
/// paths written.
pub fn write_outputs(
    res: &SweepResult,
    file: &ScenarioFile,
    dir: &Path,
    command_line: &str,
    plots: bool,
) -> Result<Vec<PathBuf>, SweepError> {
    let werr = |p: &Path| {
        let p = p.to_path_buf();
        move |e: std::io::Error| SweepError::Write {
            path: p,
            reason: e.to_string(),
        }
    };
    std::fs::create_dir_all(dir.join("replay")).map_err(werr(dir))?;
    let mut out = Vec::new();
    let csv = dir.join("runs.csv");
    res.write_csv(&csv)?;
    out.push(csv);
    let json_path = dir.join("sweep.json");
    let text = serde_json::to_string_pretty(&res.summary_json(command_line)).unwrap_or_default();
    std::fs::write(&json_path, text + "\n").map_err(werr(&json_path))?;
    out.push(json_path);
    let mut replay: Vec<usize> = res.stats().iter().flat_map(|s| s.worst.clone()).collect();
    replay.extend(
        (0..res.rows.len())
            .filter(|&i| res.rows[i].violation)
            .take(100),
    );
    replay.extend(
        (0..res.rows.len())
            .filter(|&i| res.rows[i].statuses & !0b11 != 0)
            .take(100),
    );
    replay.sort_unstable();
    replay.dedup();
    for i in replay {
        let r = &res.rows[i];
        let (f, _) = drawn_file(
            file,
            &res.spec,
            &res.source,
            r.seed,
            res.options.duration,
            Some(r.form),
        )?;
        let body = toml::to_string(&f).map_err(|e| SweepError::Write {
            path: dir.join(replay_name(r)),
            reason: e.to_string(),
        })?;
        let p = dir.join(replay_name(r));
        let head = format!(
            "# Draw {} (seed {}) of the sweep of `{}`, form {}: min margin {:.5} m at t = {:.3} s{}{}.\n\
             # Replay: safeteach simulate {}\n",
            r.index,
            r.seed,
            res.scenario,
            r.form.as_str(),
            r.min_margin,
            r.min_margin_time,
            if r.violation { ", VIOLATION" } else { "" },
            if r.statuses & !0b11 != 0 { format!(", statuses {}", status_names(r.statuses)) } else { String::new() },
            p.display()
        );
        std::fs::write(&p, head + &body).map_err(werr(&p))?;
        out.push(p);
    }
    if plots {
        let paths = crate::sweep_plots::write_plots(res, dir).map_err(|e| SweepError::Write {
            path: dir.to_path_buf(),
            reason: e.to_string(),
        })?;
        out.extend(paths);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clopper_pearson_matches_closed_forms() {
        // x = 0: 1 − 0.05^(1/n).
        let u = clopper_pearson_upper(0, 10_000, 0.95);
        assert!((u - (1.0 - 0.05f64.powf(1e-4))).abs() < 1e-15);
        assert!((u * 10_000.0 - 2.9953).abs() < 1e-3);
        // x = n − 1 of n: P(X ≤ n−1) = 1 − p^n = 0.05 → p = 0.95^(1/n).
        let u = clopper_pearson_upper(9, 10, 0.95);
        assert!((u - 0.95f64.powf(0.1)).abs() < 1e-9, "{u}");
        // A known value: x = 1, n = 10 → 0.3942 (one-sided 95 %).
        let u = clopper_pearson_upper(1, 10, 0.95);
        assert!((u - 0.39416).abs() < 1e-4, "{u}");
        assert_eq!(clopper_pearson_upper(10, 10, 0.95), 1.0);
    }

    #[test]
    fn spearman_and_quantiles() {
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert!((spearman(&x, &[2.0, 4.0, 8.0, 16.0, 32.0]) - 1.0).abs() < 1e-12);
        assert!((spearman(&x, &[5.0, 4.0, 3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        assert!(spearman(&x, &[1.0; 5]).is_nan());
        assert_eq!(quantile(&[1.0, 2.0, 3.0], 0.5), 2.0);
        assert_eq!(quantile(&[1.0, 2.0], 0.25), 1.25);
    }

    #[test]
    fn run_seeds_differ_and_are_stable() {
        assert_ne!(run_seed(1, 0), run_seed(1, 1));
        assert_ne!(run_seed(1, 0), run_seed(2, 0));
        assert_eq!(run_seed(7, 3), run_seed(7, 3));
    }
}
