//! The `[sweep]` table of a scenario: its distributions ([`Scalar`], [`Vector`], [`ImpulseSpec`]),
//! parsed and checked into a [`SweepSpec`]. Every error names the file and the key
//! (`sweep.<key>` or `sweep.impulses.<key>`). The keys themselves are in [`super::keys`].

use super::keys::{self, Key, Kind, Needs, KEYS};
use crate::scenario::{ScenarioError, ScenarioFile};
use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::ser::SerializeMap;
use serde::{Deserialize, Serialize, Serializer};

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

/// The keys of `[sweep.impulses]` with whether each takes a [`Vector`] (else a [`Scalar`]).
const IMPULSE_KEYS: [(&str, bool); 5] = [
    ("count", false),
    ("size", false),
    ("direction", true),
    ("start", false),
    ("duration", false),
];

/// Largest accepted `impulses.count`.
const MAX_IMPULSES: f64 = 100.0;

/// The distribution of one `[sweep]` key, of the kind the key takes.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Dist {
    /// A number or an integer.
    Scalar(Scalar),
    /// A 3-vector.
    Vector(Vector),
    /// The impulses sub-table.
    Impulses(ImpulseSpec),
}

/// One key of the table with its distribution.
#[derive(Clone)]
struct Entry {
    key: &'static Key,
    dist: Dist,
}

impl PartialEq for Entry {
    fn eq(&self, other: &Self) -> bool {
        self.key.name == other.key.name && self.dist == other.dist
    }
}

impl std::fmt::Debug for Entry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} = {:?}", self.key.name, self.dist)
    }
}

/// The `[sweep]` table of a scenario, typed: the keys it gives, in the order of
/// `KEYS` of [`super::keys`] (the order they are drawn and applied). Serialises as a map from key to
/// distribution.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SweepSpec {
    entries: Vec<Entry>,
}

impl Serialize for SweepSpec {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.entries.len()))?;
        for e in &self.entries {
            m.serialize_entry(e.key.name, &e.dist)?;
        }
        m.end()
    }
}

/// An error naming `sweep.<key>` of `file`.
pub(crate) fn invalid(file: &str, key: &str, reason: impl Into<String>) -> ScenarioError {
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

/// Deserialises one value of the table, naming `sweep.<key>` on failure.
fn typed<T: serde::de::DeserializeOwned>(
    value: &toml::Value,
    file: &str,
    key: &str,
) -> Result<T, ScenarioError> {
    value
        .clone()
        .try_into::<T>()
        .map_err(|e| invalid(file, key, de_message(&e)))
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

    /// Draws a number.
    pub(crate) fn sample(&self, rng: &mut ChaCha8Rng) -> f64 {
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

    /// Draws an integer (of a distribution checked to hold whole numbers ≥ 0).
    pub(crate) fn sample_integer(&self, rng: &mut ChaCha8Rng) -> usize {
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

    /// Draws a vector.
    pub(crate) fn sample(&self, rng: &mut ChaCha8Rng) -> Vector3<f64> {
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

impl ImpulseSpec {
    /// Parses `[sweep.impulses]`, naming `sweep.impulses.<key>` (or `sweep.impulses` for a
    /// missing key) in errors.
    fn parse(value: &toml::Value, file: &str) -> Result<Self, ScenarioError> {
        let Some(sub) = value.as_table() else {
            return Err(invalid(
                file,
                "impulses",
                "must be a table with count, size, start (and optional direction, duration)",
            ));
        };
        for (k, v) in sub {
            let path = format!("impulses.{k}");
            match IMPULSE_KEYS.iter().find(|(name, _)| name == k) {
                None => {
                    let names: Vec<&str> = IMPULSE_KEYS.iter().map(|(n, _)| *n).collect();
                    return Err(invalid(
                        file,
                        &path,
                        format!("unknown key; expected one of: {}", names.join(", ")),
                    ));
                }
                Some((_, true)) => typed::<Vector>(v, file, &path).map(|_| ())?,
                Some((_, false)) => typed::<Scalar>(v, file, &path).map(|_| ())?,
            }
        }
        typed(value, file, "impulses")
    }

    fn check(&self, file: &str) -> Result<(), ScenarioError> {
        self.count
            .check_integer(file, "impulses.count", MAX_IMPULSES)?;
        self.size
            .check(file, "impulses.size", |x| x >= 0.0, "must be ≥ 0")?;
        self.start.check(file, "impulses.start", |_| true, "")?;
        if let Some(d) = &self.direction {
            d.check(file, "impulses.direction")?;
        }
        if let Some(d) = &self.duration {
            d.check(file, "impulses.duration", |x| x > 0.0, "must be > 0")?;
        }
        Ok(())
    }
}

impl Kind {
    /// Parses a value of this kind, naming `sweep.<key>` in errors.
    fn parse(&self, value: &toml::Value, file: &str, key: &str) -> Result<Dist, ScenarioError> {
        Ok(match self {
            Kind::Number { .. } | Kind::Integer { .. } => Dist::Scalar(typed(value, file, key)?),
            Kind::Vector => Dist::Vector(typed(value, file, key)?),
            Kind::Impulses => Dist::Impulses(ImpulseSpec::parse(value, file)?),
        })
    }

    /// Checks the ranges of a distribution of this kind.
    fn check(&self, dist: &Dist, file: &str, key: &str) -> Result<(), ScenarioError> {
        match (self, dist) {
            (Kind::Number { ok, what }, Dist::Scalar(s)) => s.check(file, key, ok, what),
            (Kind::Integer { max }, Dist::Scalar(s)) => s.check_integer(file, key, *max),
            (Kind::Vector, Dist::Vector(v)) => v.check(file, key),
            (Kind::Impulses, Dist::Impulses(i)) => i.check(file),
            _ => Err(invalid(file, key, "a distribution of the wrong kind")),
        }
    }
}

impl SweepSpec {
    /// Parses a `[sweep]` table; `file` names the scenario in errors. Every error names the
    /// offending key as `sweep.<key>` (or `sweep.impulses.<key>`); an unknown key is an error
    /// that lists the known ones.
    pub fn parse(table: &toml::Table, file: &str) -> Result<Self, ScenarioError> {
        if let Some(name) = table.keys().find(|k| keys::key(k).is_none()) {
            return Err(invalid(
                file,
                name,
                format!("unknown key; expected one of: {}", keys::key_list()),
            ));
        }
        let mut entries = Vec::with_capacity(table.len());
        for key in &KEYS {
            if let Some(value) = table.get(key.name) {
                let dist = key.kind.parse(value, file, key.name)?;
                entries.push(Entry { key, dist });
            }
        }
        let spec = SweepSpec { entries };
        spec.validate(file)?;
        Ok(spec)
    }

    /// Checks the ranges: every error names `sweep.<key>`.
    pub fn validate(&self, file: &str) -> Result<(), ScenarioError> {
        self.entries
            .iter()
            .try_for_each(|e| e.key.kind.check(&e.dist, file, e.key.name))
    }

    /// The distribution of `key`, if the table gives it.
    pub fn get(&self, key: &str) -> Option<&Dist> {
        self.entries
            .iter()
            .find(|e| e.key.name == key)
            .map(|e| &e.dist)
    }

    /// The keys given with their distributions, in the order they are drawn and applied.
    pub(crate) fn entries(&self) -> impl Iterator<Item = (&'static Key, &Dist)> {
        self.entries.iter().map(|e| (e.key, &e.dist))
    }

    /// Checks that the scenario has what the keys change (a hand, waypoints, obstacles, six
    /// joints).
    pub(crate) fn check_applicable(
        &self,
        file: &ScenarioFile,
        source: &str,
    ) -> Result<(), ScenarioError> {
        for need in Needs::CHECK_ORDER {
            if let Some(reason) = need.unmet(file) {
                if let Some(e) = self.entries.iter().find(|e| e.key.needs == need) {
                    return Err(invalid(source, e.key.name, reason));
                }
            }
        }
        Ok(())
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
