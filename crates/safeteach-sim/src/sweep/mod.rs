//! Monte-Carlo sweeps (`safeteach sweep`): many runs of one scenario with parameters drawn from the
//! distributions of its `[sweep]` table, in every requested dynamics form, in parallel.
//!
//! **Draws.** Run `i` of a sweep with base seed `S` has the seed `seed_i = `[`run_seed`]`(S, i)`.
//! Its parameters are drawn from ChaCha8 generators seeded with `seed_i`, one stream per
//! `[sweep]` key (the key's fixed stream number, [`rand_chacha::ChaCha8Rng::set_stream`]), so
//! adding or removing a key does not change the values drawn for the others: the robustness sweep
//! (`scenarios/egg_robustness.toml`) draws the same geometry, operator and impulses as the base
//! sweep for the same seed and only adds errors of the estimate inside its declared bound; the
//! mismatch sweep (`scenarios/egg_mismatch.toml`) adds the same errors plus a low-pass, a delay and
//! plant mismatch. The draw is applied
//! to a clone of the [`ScenarioFile`] ([`draw`]), so a drawn run is an ordinary scenario: its
//! `seed` is `seed_i` (the sensor-noise stream), its `[sweep]` table is removed, and
//! `toml::to_string` writes it back for `safeteach simulate drawn.toml` to replay exactly.
//!
//! **The `[sweep]` table.** Its keys, their units and what they change are listed in
//! [`keys`]; each is one entry of its table.
//!
//! **Violation.** A run violates safety when a step's true distance (forward kinematics of the
//! plant's state, not the controller's record) is below `D_s − 1 mm`
//! ([`crate::truth::SAFE_TOLERANCE_M`]), a state or command is non-finite, a step faults, the
//! plant's integration fails or the run stops early: the one definition of
//! [`crate::truth::RunTruth::safety`], shared with `safeteach simulate`.
//!
//! | file | holds |
//! |---|---|
//! | `spec.rs` | the distributions and the typed `[sweep]` table, parsed and checked |
//! | `keys.rs` | the table of keys: name, stream, kind, what it needs, columns, how it is applied |
//! | `draw.rs` | seeds, and a draw as an ordinary scenario |
//! | `measure.rs` | the ground truth of one run |
//! | `stats.rs` | rates, bounds, quantiles, correlations per form |
//! | `runs_csv.rs` | `runs.csv`, written and read back |
//! | `output.rs` | `sweep.json`, replay scenarios |
//! | `shard.rs` | shards of a sweep (`--shard K/N`), their manifest, and their merge |
//! | `plots.rs` | the margin histogram and scatter plots |
//! | `names.rs` | names of forms and statuses as the sweep writes them |

mod draw;
pub mod keys;
mod measure;
mod output;
pub mod plots;
mod runs_csv;
pub mod shard;
mod spec;
mod stats;
mod statuses;

pub use draw::{draw, draw_named, drawn_file, run_seed};
pub use measure::{measure, RunRowCore};
pub use output::{replay_name, write_outputs, write_rows_and_replays};
pub use runs_csv::{read_rows, RowError, FIXED_COLUMNS};
pub use spec::{spec_of, Dist, ImpulseSpec, Scalar, SweepSpec, Vector};
pub use stats::{clopper_pearson_upper, quantile, spearman, FormStats, CONFIDENCE, WORST_RUNS};
pub use statuses::status_names;

use crate::scenario::{Scenario, ScenarioError, ScenarioFile};
use rayon::prelude::*;
use safeteach::DynamicsForm;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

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
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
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

/// What one job of a sweep gave.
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
    let d = run_draws(file, source, base, opt, 0..opt.runs, progress)?;
    SweepResult::from_rows(
        file,
        source,
        opt.clone(),
        d.rows,
        d.invalid,
        d.wall_s,
        d.threads,
    )
}

/// What running some draws of a sweep gave.
pub(crate) struct Draws {
    /// One row per (draw, form), ordered by draw then form.
    pub rows: Vec<RunRow>,
    /// The draws that could not be run, by index.
    pub invalid: Vec<InvalidDraw>,
    /// Wall time (s).
    pub wall_s: f64,
    /// Threads used.
    pub threads: usize,
}

/// Checks the options of a sweep.
pub(crate) fn check_options(opt: &SweepOptions) -> Result<(), SweepError> {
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
    Ok(())
}

/// Runs the draws `draws` of the sweep `opt` of `file` (see [`sweep`]); draw `i` has the seed
/// `run_seed(opt.seed, i)` whichever draws are run.
pub(crate) fn run_draws(
    file: &ScenarioFile,
    source: &str,
    base: Option<&Path>,
    opt: &SweepOptions,
    draws: Range<usize>,
    progress: &(dyn Fn() + Sync),
) -> Result<Draws, SweepError> {
    check_options(opt)?;
    let spec = spec_of(file, source)?;
    spec.check_applicable(file, source)?;
    let start = Instant::now();
    let jobs: Vec<(usize, DynamicsForm)> = draws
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
    Ok(Draws {
        rows,
        invalid,
        wall_s: start.elapsed().as_secs_f64(),
        threads: rayon::current_num_threads(),
    })
}

impl SweepResult {
    /// A sweep assembled from its rows: those of one run of all draws, or those of its shards
    /// ([`shard::merge`]), in any order. The rows are ordered by draw, then by the order of
    /// `options.forms`; the invalid draws by index, one entry per draw. The `[sweep]` table and
    /// the parameter names come from `file`.
    pub fn from_rows(
        file: &ScenarioFile,
        source: &str,
        options: SweepOptions,
        mut rows: Vec<RunRow>,
        mut invalid: Vec<InvalidDraw>,
        wall_s: f64,
        threads: usize,
    ) -> Result<Self, SweepError> {
        let spec = spec_of(file, source)?;
        let form_pos = |f: DynamicsForm| options.forms.iter().position(|x| *x == f);
        rows.sort_by_key(|r| (r.index, form_pos(r.form)));
        invalid.sort_by_key(|d| d.index);
        invalid.dedup_by_key(|d| d.index);
        Ok(SweepResult {
            scenario: file.name.clone(),
            source: source.into(),
            parameter_names: spec.parameter_names(file),
            spec,
            options,
            rows,
            invalid,
            wall_s,
            threads,
        })
    }
}
