//! Seeds and draws: run `i` of a sweep with base seed `B` has the seed [`run_seed`]`(B, i)`, and
//! its draw turns the scenario into an ordinary scenario ([`draw`], [`drawn_file`]).

use super::keys::Draw;
use super::spec::{invalid, spec_of, SweepSpec};
use crate::scenario::{ScenarioError, ScenarioFile};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use safeteach::DynamicsForm;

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

impl SweepSpec {
    /// Names of the drawn parameters, in the order of [`SweepSpec::apply`]'s values.
    pub fn parameter_names(&self, file: &ScenarioFile) -> Vec<String> {
        self.entries()
            .flat_map(|(key, _)| (key.columns)(key.name, file))
            .collect()
    }

    /// Applies the draw of seed `seed` to a clone of `file`: returns the drawn scenario and the
    /// drawn values (flattened, in the order of [`SweepSpec::parameter_names`]). Each key draws
    /// from its own ChaCha8 stream of `seed`, so a key's values do not depend on the other keys.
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
        let mut values = Vec::new();
        for (key, dist) in self.entries() {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(key.stream);
            let mut d = Draw {
                dist,
                rng,
                values: &mut values,
            };
            key.apply
                .run(&mut d, &mut f)
                .map_err(|reason| invalid(source, key.name, reason))?;
        }
        f.seed = seed;
        f.sweep = None;
        f.name = format!("{}-draw-{seed}", file.name);
        f.description = format!(
            "sweep draw of scenario `{}` with seed {seed}: {}",
            file.name, file.description
        );
        Ok((f, values))
    }
}

/// The sweep draw of seed `seed`: the scenario with the parameters of its `[sweep]` table drawn
/// (see [`crate::sweep`]). `safeteach simulate SCENARIO --seed S` runs `draw(file, S)`;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_seeds_differ_and_are_stable() {
        assert_ne!(run_seed(1, 0), run_seed(1, 1));
        assert_ne!(run_seed(1, 0), run_seed(2, 0));
        assert_eq!(run_seed(7, 3), run_seed(7, 3));
    }
}
