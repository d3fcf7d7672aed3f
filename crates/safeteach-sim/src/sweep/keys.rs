//! The keys of the `[sweep]` table, each described once in `KEYS`: its name, its fixed ChaCha8
//! stream, the kind of distribution it takes, what the scenario must have for it, the columns it
//! adds to `runs.csv` and how its draw changes the scenario. Adding a key is adding one entry.
//!
//! Every key is optional; a key that is absent leaves the scenario's value. Scalar
//! distributions are `{ uniform = [lo, hi] }` or `{ choice = [a, b, …] }`; vector distributions
//! (m, rad, or a direction) are `{ uniform = [[lo x, lo y, lo z], [hi x, hi y, hi z]] }` (each
//! component independently), `{ choice = [[x, y, z], …] }` or `{ sphere = r }` (uniform on the
//! sphere of radius `r`). Integer keys (`delay_steps`, `impulses.count`) draw an integer uniformly
//! from `lo..=hi`, or from the choices.
//!
//! | key | unit | applied to |
//! |---|---|---|
//! | `obstacle_offset` | m (vector) | added to each obstacle's position: centre, capsule ends, plane point (drawn per obstacle) |
//! | `safety_distance` | m | replaces the radius of every sphere (`D_s`) and capsule |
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
//! | `bias` | Nm | `sensors.bias`, drawn per joint (columns `bias_1`…`bias_6`, or …`bias_7` on seven joints) |
//! | `lowpass_hz` | Hz | `sensors.lowpass_hz` (0 = off) |
//! | `delay_steps` | control periods (integer) | `sensors.delay_steps` |
//! | `mass_scale_percent` | % | plant link `i`'s mass and inertia × (1 + p_i/100), drawn per link |
//! | `payload_mass` | kg | `plant.payload.mass` (at the tool centre unless the scenario gives a `com`) |

use super::spec::{Dist, ImpulseSpec, Vector};
use crate::operator::ForceProfile;
use crate::scenario::{HandSpec, PayloadSpec, ScenarioFile};
use crate::sensors::MAX_DELAY;
use nalgebra::Vector3;
use rand_chacha::ChaCha8Rng;

/// One key of the `[sweep]` table.
#[derive(Debug)]
pub(crate) struct Key {
    /// Its name in the table.
    pub name: &'static str,
    /// Its ChaCha8 stream ([`rand_chacha::ChaCha8Rng::set_stream`]). Fixed for ever: a new number
    /// would change every recorded draw of the key.
    pub stream: u64,
    /// What distribution it takes, and which values are accepted.
    pub kind: Kind,
    /// What the scenario must have for the key to mean anything.
    pub needs: Needs,
    /// Names of its columns in `runs.csv` (one per value it records).
    pub columns: fn(&'static str, &ScenarioFile) -> Vec<String>,
    /// How its draw changes the scenario.
    pub apply: Apply,
}

/// How the draw of a key changes the scenario.
#[derive(Debug)]
pub(crate) enum Apply {
    /// One number is drawn, recorded, and set by the function.
    Number(fn(&mut ScenarioFile, f64)),
    /// One 3-vector is drawn, recorded (x, y, z), and applied by the function.
    Vector(fn(&mut ScenarioFile, Vector3<f64>)),
    /// The function draws what it needs from [`Draw`] (which records it) and changes the
    /// scenario; `Err` is the reason, for an error naming the key.
    Draws(fn(&mut Draw<'_>, &mut ScenarioFile) -> Result<(), String>),
}

impl Apply {
    /// Draws and applies.
    pub fn run(&self, d: &mut Draw<'_>, f: &mut ScenarioFile) -> Result<(), String> {
        match self {
            Apply::Number(set) => {
                let x = d.number()?;
                set(f, x);
                Ok(())
            }
            Apply::Vector(add) => {
                let v = d.vector()?;
                add(f, v);
                Ok(())
            }
            Apply::Draws(apply) => apply(d, f),
        }
    }
}

/// A key that draws one number (one `runs.csv` column named after the key) and sets it.
const fn number(
    name: &'static str,
    stream: u64,
    kind: Kind,
    needs: Needs,
    set: fn(&mut ScenarioFile, f64),
) -> Key {
    Key {
        name,
        stream,
        kind,
        needs,
        columns: one,
        apply: Apply::Number(set),
    }
}

/// The kind of distribution a key takes.
#[derive(Debug)]
pub(crate) enum Kind {
    /// A number ([`super::Scalar`]) whose every possible value passes `ok` (else: `what`).
    Number {
        /// Accepted values.
        ok: fn(f64) -> bool,
        /// What is said of a value that is not accepted.
        what: &'static str,
    },
    /// An integer in `0..=max` ([`super::Scalar`] of whole numbers).
    Integer {
        /// Largest accepted value.
        max: f64,
    },
    /// A 3-vector ([`Vector`]).
    Vector,
    /// The `[sweep.impulses]` sub-table ([`ImpulseSpec`]).
    Impulses,
}

/// What the scenario must have for a key (checked before any draw).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Needs {
    /// Nothing.
    Nothing,
    /// An `[operator.hand]`.
    Hand,
    /// Trajectory waypoints.
    Waypoints,
    /// Obstacles.
    Obstacles,
    /// Six or seven values in `robot.q0` (one per joint of the arm).
    Joints,
}

impl Needs {
    /// The needs in the order they are checked (the first unmet one names its first key).
    pub const CHECK_ORDER: [Needs; 4] = [
        Needs::Hand,
        Needs::Waypoints,
        Needs::Obstacles,
        Needs::Joints,
    ];

    /// `None` when `file` has what is needed, else what it lacks.
    pub fn unmet(self, file: &ScenarioFile) -> Option<&'static str> {
        match self {
            Needs::Nothing => None,
            Needs::Hand => file
                .operator
                .hand
                .is_none()
                .then_some("the scenario has no [operator.hand]"),
            Needs::Waypoints => file
                .trajectory
                .waypoints
                .is_empty()
                .then_some("the scenario has no trajectory waypoints"),
            Needs::Obstacles => file
                .obstacles
                .is_empty()
                .then_some("the scenario has no obstacles"),
            Needs::Joints => {
                (!matches!(file.robot.q0.len(), 6 | 7)).then_some("robot.q0 needs 6 or 7 values")
            }
        }
    }
}

/// The draw of one key: its distribution, its generator and the values recorded so far.
pub(crate) struct Draw<'a> {
    /// The key's distribution.
    pub dist: &'a Dist,
    /// The key's generator (seeded with the run's seed, on the key's stream).
    pub rng: ChaCha8Rng,
    /// The run's recorded values (`runs.csv` columns), in [`KEYS`] order.
    pub values: &'a mut Vec<f64>,
}

impl Draw<'_> {
    /// Draws a number and records it.
    pub fn number(&mut self) -> Result<f64, String> {
        let Dist::Scalar(s) = self.dist else {
            return Err("expects a number distribution".into());
        };
        let x = s.sample(&mut self.rng);
        self.values.push(x);
        Ok(x)
    }

    /// Draws an integer and records it.
    pub fn integer(&mut self) -> Result<usize, String> {
        let Dist::Scalar(s) = self.dist else {
            return Err("expects an integer distribution".into());
        };
        let n = s.sample_integer(&mut self.rng);
        self.values.push(n as f64);
        Ok(n)
    }

    /// Draws a 3-vector and records its components.
    pub fn vector(&mut self) -> Result<Vector3<f64>, String> {
        let Dist::Vector(v) = self.dist else {
            return Err("expects a vector distribution".into());
        };
        let x = v.sample(&mut self.rng);
        self.values.extend(x.iter());
        Ok(x)
    }
}

fn any(_: f64) -> bool {
    true
}
fn nonneg(x: f64) -> bool {
    x >= 0.0
}
fn pos(x: f64) -> bool {
    x > 0.0
}

const ANY: Kind = Kind::Number { ok: any, what: "" };
const NONNEG: Kind = Kind::Number {
    ok: nonneg,
    what: "must be ≥ 0",
};
const POS: Kind = Kind::Number {
    ok: pos,
    what: "must be > 0",
};

/// A key that draws one 3-vector (columns `<key>_x`, `<key>_y`, `<key>_z`) and applies it.
const fn vector(
    name: &'static str,
    stream: u64,
    needs: Needs,
    add: fn(&mut ScenarioFile, Vector3<f64>),
) -> Key {
    Key {
        name,
        stream,
        kind: Kind::Vector,
        needs,
        columns: xyz,
        apply: Apply::Vector(add),
    }
}

/// `a + b`.
fn plus(a: [f64; 3], b: Vector3<f64>) -> [f64; 3] {
    (Vector3::from(a) + b).into()
}

/// One column named after the key.
fn one(key: &'static str, _: &ScenarioFile) -> Vec<String> {
    vec![key.into()]
}

/// `<key>_x`, `<key>_y`, `<key>_z`.
fn xyz(key: &'static str, _: &ScenarioFile) -> Vec<String> {
    xyz_of(key)
}

fn xyz_of(prefix: &str) -> Vec<String> {
    ["x", "y", "z"]
        .iter()
        .map(|c| format!("{prefix}_{c}"))
        .collect()
}

/// `<key>_1` … `<key>_6`.
fn per_joint(key: &'static str, f: &ScenarioFile) -> Vec<String> {
    (1..=joints(f)).map(|j| format!("{key}_{j}")).collect()
}

/// The arm's joints as the file gives them (`robot.q0`: 6 or 7; 6 when it is neither, which the
/// scenario's own check then refuses).
fn joints(f: &ScenarioFile) -> usize {
    match f.robot.q0.len() {
        7 => 7,
        _ => 6,
    }
}

/// The hand (present: [`Needs::Hand`] is checked before any draw).
fn with_hand(f: &mut ScenarioFile, change: impl FnOnce(&mut HandSpec)) {
    if let Some(h) = &mut f.operator.hand {
        change(h);
    }
}

/// The `[sweep]` keys in the order they are drawn and applied (a key may read what an earlier
/// one changed: `hold` the drawn `grasp`, `impulses` the grasp and obstacle 0), which is also the
/// order of their columns in `runs.csv`.
pub(crate) const KEYS: [Key; 17] = [
    Key {
        name: "obstacle_offset",
        stream: 1,
        kind: Kind::Vector,
        needs: Needs::Obstacles,
        // Obstacle 0 is `obstacle_offset_*`, obstacle i > 0 `obstacle<i>_offset_*`.
        columns: |_, f| {
            (0..f.obstacles.len())
                .flat_map(|i| match i {
                    0 => xyz_of("obstacle_offset"),
                    i => xyz_of(&format!("obstacle{i}_offset")),
                })
                .collect()
        },
        apply: Apply::Draws(|d, f| {
            for o in &mut f.obstacles {
                let off = d.vector()?;
                for c in o.positions_mut() {
                    *c = plus(*c, off);
                }
            }
            Ok(())
        }),
    },
    number("safety_distance", 2, POS, Needs::Obstacles, |f, x| {
        for o in &mut f.obstacles.iter_mut().filter(|o| o.radius.is_some()) {
            o.radius = Some(x);
        }
    }),
    vector("target_offset", 3, Needs::Hand, |f, off| {
        with_hand(f, |h| h.target.offset = plus(h.target.offset, off))
    }),
    number("force_limit", 4, NONNEG, Needs::Hand, |f, x| {
        with_hand(f, |h| h.force_limit = x)
    }),
    number("hand_stiffness", 5, NONNEG, Needs::Hand, |f, x| {
        with_hand(f, |h| h.stiffness = x)
    }),
    number("grasp", 6, ANY, Needs::Hand, |f, x| {
        // The hold (release − grasp) is kept.
        with_hand(f, |h| {
            let hold = h.release - h.grasp;
            h.grasp = x;
            h.release = x + hold;
        })
    }),
    number("hold", 7, POS, Needs::Hand, |f, x| {
        with_hand(f, |h| h.release = h.grasp + x)
    }),
    Key {
        name: "impulses",
        stream: 8,
        kind: Kind::Impulses,
        needs: Needs::Nothing,
        columns: |_, _| {
            [
                "impulses_count",
                "impulses_max_peak",
                "impulses_max_toward_obstacle",
            ]
            .map(String::from)
            .into()
        },
        apply: Apply::Draws(apply_impulses),
    },
    vector("trajectory_end_offset", 9, Needs::Waypoints, |f, off| {
        if let Some(w) = f.trajectory.waypoints.last_mut() {
            w.offset = plus(w.offset, off);
        }
    }),
    vector("trajectory_end_rotation", 10, Needs::Waypoints, |f, off| {
        if let Some(w) = f.trajectory.waypoints.last_mut() {
            w.rotation = plus(w.rotation, off);
        }
    }),
    Key {
        name: "q0_perturbation",
        stream: 11,
        kind: ANY,
        needs: Needs::Joints,
        columns: per_joint,
        apply: Apply::Draws(|d, f| {
            for q in &mut f.robot.q0 {
                *q += d.number()?;
            }
            Ok(())
        }),
    },
    number("noise_std", 12, NONNEG, Needs::Nothing, |f, x| {
        f.sensors.noise_std = x
    }),
    // One draw per joint from the key's stream, joint 1 first (joint 1 is the one value the key
    // drew when the bias was one number for all joints; joints 2–7 are new draws).
    Key {
        name: "bias",
        stream: 13,
        kind: ANY,
        needs: Needs::Nothing,
        columns: per_joint,
        apply: Apply::Draws(|d, f| {
            let mut b = vec![0.0; joints(f)];
            for x in &mut b {
                *x = d.number()?;
            }
            f.sensors.bias = safeteach::PerJoint::Each(b);
            Ok(())
        }),
    },
    number("lowpass_hz", 14, NONNEG, Needs::Nothing, |f, x| {
        f.sensors.lowpass_hz = x
    }),
    Key {
        name: "delay_steps",
        stream: 15,
        kind: Kind::Integer {
            max: MAX_DELAY as f64,
        },
        needs: Needs::Nothing,
        columns: one,
        apply: Apply::Draws(|d, f| {
            f.sensors.delay_steps = d.integer()?;
            Ok(())
        }),
    },
    Key {
        name: "mass_scale_percent",
        stream: 16,
        kind: Kind::Number {
            ok: |x| x > -100.0,
            what: "must be > −100 %",
        },
        needs: Needs::Nothing,
        columns: per_joint,
        // Link i's scale × (1 + p_i/100), from the scenario's one (all links) or per-joint
        // scales.
        apply: Apply::Draws(|d, f| {
            let n = joints(f);
            let base: Vec<f64> = match f.plant.mass_scale.len() {
                k if k == n => f.plant.mass_scale.clone(),
                1 => vec![f.plant.mass_scale[0]; n],
                k => return Err(format!("plant.mass_scale needs 1 or {n} values, got {k}")),
            };
            let mut scale = Vec::with_capacity(n);
            for b in base {
                scale.push(b * (1.0 + d.number()? / 100.0));
            }
            f.plant.mass_scale = scale;
            Ok(())
        }),
    },
    number("payload_mass", 17, NONNEG, Needs::Nothing, |f, mass| {
        let com = f.plant.payload.as_ref().map_or([0.0; 3], |p| p.com);
        f.plant.payload = Some(PayloadSpec { mass, com });
    }),
];

/// The key named `name`.
pub(crate) fn key(name: &str) -> Option<&'static Key> {
    KEYS.iter().find(|k| k.name == name)
}

/// The names of all keys, comma-separated (for errors).
pub(crate) fn key_list() -> String {
    KEYS.iter().map(|k| k.name).collect::<Vec<_>>().join(", ")
}

/// `impulses`: `count` half-sine impulses appended to the operator's forces, each with a drawn
/// size, direction, start (after the grasp, or `t = 0` without a hand) and duration, drawn in that
/// order from the one generator of the key. Records the count, the largest peak and the largest
/// component of a peak force along the direction from the tool's start to obstacle 0 (N; NaN
/// unless obstacle 0 is given by `center_from_start`).
fn apply_impulses(d: &mut Draw<'_>, f: &mut ScenarioFile) -> Result<(), String> {
    let Dist::Impulses(imp) = d.dist else {
        return Err("expects an impulses table".into());
    };
    let imp: &ImpulseSpec = imp;
    let r = &mut d.rng;
    let count = imp.count.sample_integer(r);
    let t0 = f.operator.hand.as_ref().map_or(0.0, |h| h.grasp);
    let toward = f
        .obstacles
        .first()
        .and_then(|o| o.center_from_start)
        .map(Vector3::from)
        .and_then(|c| c.try_normalize(1e-12));
    let (mut max_peak, mut max_toward) = (0.0f64, if toward.is_some() { 0.0 } else { f64::NAN });
    let default_dir = Vector::Sphere(1.0);
    for _ in 0..count {
        let size = imp.size.sample(r);
        let dir = imp.direction.as_ref().unwrap_or(&default_dir).sample(r);
        let dir = dir.try_normalize(1e-12).unwrap_or_else(Vector3::x);
        let start = t0 + imp.start.sample(r);
        let duration = imp.duration.as_ref().map_or(0.05, |s| s.sample(r));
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
    d.values.extend([count as f64, max_peak, max_toward]);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::spec::Scalar;

    #[test]
    fn streams_are_distinct_and_never_the_unseeded_stream_0() {
        let mut s: Vec<u64> = KEYS.iter().map(|k| k.stream).collect();
        assert!(s.iter().all(|&x| x != 0));
        s.sort_unstable();
        s.dedup();
        assert_eq!(s.len(), KEYS.len());
        let mut names: Vec<&str> = KEYS.iter().map(|k| k.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), KEYS.len());
    }

    /// A distribution of `kind` whose values every check accepts.
    fn dist_of(kind: &Kind) -> Dist {
        let one = Scalar::Uniform([1.0, 2.0]);
        match kind {
            Kind::Number { .. } | Kind::Integer { .. } => Dist::Scalar(one),
            Kind::Vector => Dist::Vector(Vector::Sphere(0.01)),
            Kind::Impulses => Dist::Impulses(ImpulseSpec {
                count: Scalar::Choice(vec![2.0]),
                size: one.clone(),
                direction: None,
                start: one.clone(),
                duration: None,
            }),
        }
    }

    #[test]
    fn every_key_records_one_value_per_column_with_a_distribution_of_its_kind() {
        let file = crate::scenario::Scenario::egg().expect("egg").file;
        for key in &KEYS {
            let mut f = file.clone();
            let dist = dist_of(&key.kind);
            let mut values = Vec::new();
            let mut d = Draw {
                dist: &dist,
                rng: rand::SeedableRng::seed_from_u64(1),
                values: &mut values,
            };
            key.apply
                .run(&mut d, &mut f)
                .unwrap_or_else(|e| panic!("{}: {e}", key.name));
            assert_eq!(
                values.len(),
                (key.columns)(key.name, &file).len(),
                "{}",
                key.name
            );
            assert_ne!(f, file, "{} changed nothing", key.name);
        }
    }
}
