//! Shards of a sweep, for cluster job arrays: `safeteach sweep --shard K/N` runs only the draws
//! of shard `K` (0-based, `0 ≤ K < N`), and `safeteach sweep merge DIR…` merges the shards into
//! the outputs of the single run.
//!
//! **Partition.** Shard `K` of `N` of a sweep of `R` draws runs the contiguous draws
//! `⌊R·K/N⌋ .. ⌊R·(K+1)/N⌋` ([`Shard::draws`]). Draw `i` keeps the seed
//! [`super::run_seed`]`(base, i)` and its global index, so a shard's rows are exactly the single
//! run's rows for those draws.
//!
//! **A shard's directory** holds `runs.csv` (its rows, global draw indices), `replay/` (the
//! scenarios of its own worst, violating and faulted runs) and `shard.json`, the
//! [`ShardManifest`]: the scenario's text and its hash, the base seed, the runs, the forms, the
//! duration, `K/N`, the safeteach version, its invalid draws and its wall time.
//!
//! **The merge** ([`merge`]) checks that the shards belong to one sweep (same version, scenario
//! hash, seed, runs, forms, duration and `N`; each `K` once; every draw of each shard present in
//! every form) and builds the [`SweepResult`] from all rows with [`SweepResult::from_rows`]. A
//! single run is the merge of its one shard `0/1`, in memory: both go through the same
//! `from_rows` and [`super::write_outputs`], so the merge writes the single run's `runs.csv`,
//! `sweep.json`, plots and replays. Only the wall-clock fields differ: a merge's `wall_s` is the
//! sum of its shards' wall times (the compute time), `threads` the largest thread count of a shard.

use super::{
    check_options, run_draws, run_seed, InvalidDraw, RowError, RunRow, SweepError, SweepOptions,
    SweepResult,
};
use crate::scenario::{read_bounded, ScenarioFile, MAX_FILE_BYTES};
use safeteach::DynamicsForm;
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// The `format` of a [`ShardManifest`].
pub const MANIFEST_FORMAT: &str = "safeteach-sweep-shard/1";

/// The manifest's file name in a shard's directory.
pub const MANIFEST_FILE: &str = "shard.json";

/// Shard `index` of `count` (0-based).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// `K`, in `0..count`.
    pub index: usize,
    /// `N ≥ 1`.
    pub count: usize,
}

impl Shard {
    /// The whole sweep as one shard.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// The draws of this shard in a sweep of `runs` draws: `⌊runs·K/N⌋ .. ⌊runs·(K+1)/N⌋`.
    pub fn draws(&self, runs: usize) -> Range<usize> {
        let at = |k: usize| (runs as u128 * k as u128 / self.count as u128) as usize;
        at(self.index)..at(self.index + 1)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    /// `K/N` with `N ≥ 1` and `0 ≤ K < N`.
    fn from_str(s: &str) -> Result<Self, String> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| format!("`{s}` is not K/N (e.g. 0/100; K is 0-based)"))?;
        let int = |v: &str, what: &str| {
            v.trim()
                .parse::<usize>()
                .map_err(|e| format!("`{s}`: {what} `{v}` is not a non-negative integer: {e}"))
        };
        let (index, count) = (int(k, "K")?, int(n, "N")?);
        if count == 0 {
            return Err(format!("`{s}`: the number of shards N must be at least 1"));
        }
        if index >= count {
            return Err(format!(
                "`{s}`: K must be in 0..{count} (shards are numbered from 0), got {index}"
            ));
        }
        Ok(Shard { index, count })
    }
}

/// What a shard's `shard.json` holds: what the merge checks, and what it needs to write the
/// outputs (the scenario, for the `[sweep]` table and the replays).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardManifest {
    /// [`MANIFEST_FORMAT`].
    pub format: String,
    /// The version of safeteach that ran the shard.
    pub safeteach_version: String,
    /// The scenario's name.
    pub scenario: String,
    /// Where the scenario came from (its path, as given).
    pub source: String,
    /// [`scenario_hash`] of `scenario_toml`.
    pub scenario_hash: String,
    /// The scenario file's text.
    pub scenario_toml: String,
    /// The base seed of the draws.
    pub base_seed: u64,
    /// Draws of the whole sweep.
    pub runs: usize,
    /// Dynamics forms, in order.
    pub forms: Vec<String>,
    /// Override of the scenario's duration (s).
    pub duration_s: Option<f64>,
    /// `K`.
    pub shard: usize,
    /// `N`.
    pub shards: usize,
    /// The shard's draws `first_draw .. end_draw` ([`Shard::draws`]).
    pub first_draw: usize,
    /// End of the draws (exclusive).
    pub end_draw: usize,
    /// The shard's draws that could not be run.
    pub invalid_draws: Vec<InvalidDraw>,
    /// Wall time of the shard (s).
    pub wall_s: f64,
    /// Threads used.
    pub threads: usize,
}

/// A shard: its manifest and its rows.
#[derive(Clone, Debug)]
pub struct ShardRun {
    /// The manifest.
    pub manifest: ShardManifest,
    /// One row per (draw, form) of its draws.
    pub rows: Vec<RunRow>,
}

/// What the merge of shards gives: the sweep and its scenario (for the replays).
#[derive(Clone, Debug)]
pub struct Merged {
    /// The sweep, as the single run gives it.
    pub result: SweepResult,
    /// The scenario.
    pub file: ScenarioFile,
}

/// Why shards cannot be read or merged.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// No directory given.
    #[error("no shard directory given")]
    Empty,
    /// A file cannot be read or parsed.
    #[error("{}: {reason}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A line of `runs.csv`.
    #[error(transparent)]
    Row(#[from] RowError),
    /// A shard of another sweep.
    #[error(
        "{}: {field} is {value}, but {} has {expected}: the shards are not of one sweep",
        dir.display(),
        reference.display()
    )]
    Mismatch {
        /// The shard's directory.
        dir: PathBuf,
        /// The field of `shard.json`.
        field: &'static str,
        /// Its value there.
        value: String,
        /// The directory compared with (the first given).
        reference: PathBuf,
        /// Its value there.
        expected: String,
    },
    /// The same shard twice.
    #[error("shard {shard} is given twice: {} and {}", first.display(), second.display())]
    Duplicate {
        /// `K/N`.
        shard: Shard,
        /// One directory.
        first: PathBuf,
        /// The other.
        second: PathBuf,
    },
    /// Shards missing.
    #[error("shard{} {} of {count} missing (draws {}): give every shard's directory", if missing.len() > 1 { "s" } else { "" }, list(missing), draws)]
    Missing {
        /// The missing `K`s.
        missing: Vec<usize>,
        /// `N`.
        count: usize,
        /// The draws of the first missing shard.
        draws: String,
    },
    /// A shard whose rows do not match its manifest.
    #[error("{}: {reason}", dir.display())]
    Inconsistent {
        /// The shard's directory.
        dir: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The scenario or an output.
    #[error(transparent)]
    Sweep(#[from] SweepError),
}

fn list(v: &[usize]) -> String {
    v.iter()
        .map(|k| k.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The hash that identifies a scenario's text in a manifest: `fnv1a64:` and 16 hex digits (a
/// check that shards ran the same file, not a cryptographic digest).
pub fn scenario_hash(text: &str) -> String {
    let h = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    });
    format!("fnv1a64:{h:016x}")
}

/// Runs shard `shard` of the sweep `opt` of the scenario `file`, whose text is `text` (see
/// [`super::sweep`] for `source`, `base` and `progress`).
pub fn sweep_shard(
    file: &ScenarioFile,
    text: &str,
    source: &str,
    base: Option<&Path>,
    opt: &SweepOptions,
    shard: Shard,
    progress: &(dyn Fn() + Sync),
) -> Result<ShardRun, SweepError> {
    check_options(opt)?;
    let draws = shard.draws(opt.runs);
    let d = run_draws(file, source, base, opt, draws.clone(), progress)?;
    let manifest = ShardManifest {
        format: MANIFEST_FORMAT.into(),
        safeteach_version: env!("CARGO_PKG_VERSION").into(),
        scenario: file.name.clone(),
        source: source.into(),
        scenario_hash: scenario_hash(text),
        scenario_toml: text.into(),
        base_seed: opt.seed,
        runs: opt.runs,
        forms: opt.forms.iter().map(|f| f.as_str().into()).collect(),
        duration_s: opt.duration,
        shard: shard.index,
        shards: shard.count,
        first_draw: draws.start,
        end_draw: draws.end,
        invalid_draws: d.invalid,
        wall_s: d.wall_s,
        threads: d.threads,
    };
    Ok(ShardRun {
        manifest,
        rows: d.rows,
    })
}

impl ShardManifest {
    /// The scenario, parsed from its text.
    pub fn scenario_file(&self, dir: &Path) -> Result<ScenarioFile, MergeError> {
        toml::from_str(&self.scenario_toml).map_err(|e| MergeError::Read {
            path: dir.join(MANIFEST_FILE),
            reason: format!("scenario_toml: {}", e.to_string().trim_end()),
        })
    }

    /// The sweep's options.
    pub fn options(&self, dir: &Path) -> Result<SweepOptions, MergeError> {
        let forms = self
            .forms
            .iter()
            .map(|f| {
                f.parse::<DynamicsForm>().map_err(|e| MergeError::Read {
                    path: dir.join(MANIFEST_FILE),
                    reason: format!("forms: {e}"),
                })
            })
            .collect::<Result<_, _>>()?;
        Ok(SweepOptions {
            runs: self.runs,
            seed: self.base_seed,
            forms,
            duration: self.duration_s,
        })
    }

    /// The fields that must be equal in every shard of one sweep, as (name, value).
    fn identity(&self) -> [(&'static str, String); 8] {
        [
            ("format", self.format.clone()),
            ("safeteach_version", self.safeteach_version.clone()),
            ("scenario_hash", self.scenario_hash.clone()),
            ("base_seed", self.base_seed.to_string()),
            ("runs", self.runs.to_string()),
            ("forms", self.forms.join(",")),
            ("duration_s", format!("{:?}", self.duration_s)),
            ("shards", self.shards.to_string()),
        ]
    }
}

impl ShardRun {
    /// The sweep of this shard alone (its statistics, its `runs.csv` and replays) and its
    /// scenario; `dir` names the shard in errors.
    pub fn result(&self, dir: &Path) -> Result<(SweepResult, ScenarioFile), MergeError> {
        let m = &self.manifest;
        let file = m.scenario_file(dir)?;
        let res = SweepResult::from_rows(
            &file,
            &m.source,
            m.options(dir)?,
            self.rows.clone(),
            m.invalid_draws.clone(),
            m.wall_s,
            m.threads,
        )?;
        Ok((res, file))
    }
}

/// Writes a shard into `dir`: `runs.csv`, `replay/` and `shard.json`. Returns the paths written.
pub fn write_shard(run: &ShardRun, dir: &Path) -> Result<Vec<PathBuf>, MergeError> {
    let (res, file) = run.result(dir)?;
    let mut out = super::output::write_rows_and_replays(&res, &file, dir)?;
    let path = dir.join(MANIFEST_FILE);
    let text = serde_json::to_string_pretty(&run.manifest).unwrap_or_default();
    std::fs::write(&path, text + "\n").map_err(|e| SweepError::Write {
        path: path.clone(),
        reason: e.to_string(),
    })?;
    out.push(path);
    Ok(out)
}

/// Reads the shard written into `dir` by [`write_shard`].
pub fn read_shard(dir: &Path) -> Result<ShardRun, MergeError> {
    let read = |name: &str| {
        let path = dir.join(name);
        read_bounded(&path, MAX_FILE_BYTES.max(1 << 30))
            .map_err(|reason| MergeError::Read { path, reason })
    };
    let text = read(MANIFEST_FILE)?;
    let manifest: ShardManifest = serde_json::from_str(&text).map_err(|e| MergeError::Read {
        path: dir.join(MANIFEST_FILE),
        reason: e.to_string(),
    })?;
    let file = manifest.scenario_file(dir)?;
    let names = super::spec_of(&file, &manifest.source)
        .map_err(SweepError::from)?
        .parameter_names(&file);
    let csv = dir.join("runs.csv");
    let rows = super::read_rows(&read("runs.csv")?, &csv.display().to_string(), &names)?;
    Ok(ShardRun { manifest, rows })
}

/// Checks that a shard's rows are those of its draws: in its range, the seed of their index,
/// every form once per draw (fewer only for an invalid draw).
fn check_rows(run: &ShardRun, opt: &SweepOptions, dir: &Path) -> Result<(), MergeError> {
    let m = &run.manifest;
    let bad = |reason: String| MergeError::Inconsistent {
        dir: dir.to_path_buf(),
        reason,
    };
    let expected = Shard {
        index: m.shard,
        count: m.shards,
    }
    .draws(m.runs);
    if (m.first_draw..m.end_draw) != expected {
        return Err(bad(format!(
            "draws {}..{} in {MANIFEST_FILE}, but shard {}/{} of {} runs has draws {expected:?}",
            m.first_draw, m.end_draw, m.shard, m.shards, m.runs
        )));
    }
    let mut per_draw = vec![Vec::new(); expected.len()];
    for r in &run.rows {
        if !expected.contains(&r.index) {
            return Err(bad(format!(
                "a row of draw {} outside {expected:?}",
                r.index
            )));
        }
        if r.seed != run_seed(m.base_seed, r.index as u64) {
            return Err(bad(format!(
                "draw {} has seed {}, not run_seed({}, {})",
                r.index, r.seed, m.base_seed, r.index
            )));
        }
        per_draw[r.index - expected.start].push(r.form);
    }
    for (k, forms) in per_draw.iter_mut().enumerate() {
        let i = expected.start + k;
        let invalid = m.invalid_draws.iter().any(|d| d.index == i);
        let n = forms.len();
        forms.sort_by_key(|f| opt.forms.iter().position(|x| x == f));
        forms.dedup();
        if forms.len() != n || (!invalid && n != opt.forms.len()) {
            return Err(bad(format!(
                "draw {i} has {n} rows, expected one per form ({})",
                m.forms.join(",")
            )));
        }
    }
    Ok(())
}

/// Merges the shards `runs`, read from the directories `dirs` (same order; they name the shards
/// in errors), into the single run's sweep.
pub fn merge(runs: Vec<ShardRun>, dirs: &[PathBuf]) -> Result<Merged, MergeError> {
    let (first, ref_dir) = match (runs.first(), dirs.first()) {
        (Some(r), Some(d)) => (r.manifest.clone(), d.clone()),
        _ => return Err(MergeError::Empty),
    };
    let opt = first.options(&ref_dir)?;
    let mut by_index: Vec<Option<&Path>> = vec![None; first.shards];
    for (run, dir) in runs.iter().zip(dirs) {
        let ours = run.manifest.identity();
        for ((field, value), (_, expected)) in ours.into_iter().zip(first.identity()) {
            if value != expected {
                return Err(MergeError::Mismatch {
                    dir: dir.clone(),
                    field,
                    value,
                    reference: ref_dir.clone(),
                    expected,
                });
            }
        }
        let k = run.manifest.shard;
        let shard = Shard {
            index: k,
            count: first.shards,
        };
        match by_index.get(k) {
            None => {
                return Err(MergeError::Inconsistent {
                    dir: dir.clone(),
                    reason: format!("shard {k} is not in 0..{}", first.shards),
                })
            }
            Some(Some(other)) => {
                return Err(MergeError::Duplicate {
                    shard,
                    first: other.to_path_buf(),
                    second: dir.clone(),
                })
            }
            Some(None) => by_index[k] = Some(dir),
        }
        check_rows(run, &opt, dir)?;
    }
    let missing: Vec<usize> = (0..first.shards)
        .filter(|&k| by_index[k].is_none())
        .collect();
    if let Some(&k) = missing.first() {
        let d = Shard {
            index: k,
            count: first.shards,
        }
        .draws(first.runs);
        return Err(MergeError::Missing {
            draws: format!("{}..{}", d.start, d.end),
            missing,
            count: first.shards,
        });
    }
    let file = first.scenario_file(&ref_dir)?;
    // The source (a path, as given to the shard) of shard 0 names the scenario in sweep.json.
    let source = runs
        .iter()
        .find(|r| r.manifest.shard == 0)
        .map_or(first.source.clone(), |r| r.manifest.source.clone());
    let wall_s = runs.iter().map(|r| r.manifest.wall_s).sum();
    let threads = runs.iter().map(|r| r.manifest.threads).max().unwrap_or(1);
    let invalid = runs
        .iter()
        .flat_map(|r| r.manifest.invalid_draws.iter().cloned())
        .collect();
    let rows = runs.into_iter().flat_map(|r| r.rows).collect();
    let result = SweepResult::from_rows(&file, &source, opt, rows, invalid, wall_s, threads)?;
    Ok(Merged { result, file })
}

/// Reads the shards in `dirs` and merges them ([`merge`]).
pub fn merge_dirs(dirs: &[PathBuf]) -> Result<Merged, MergeError> {
    let runs = dirs
        .iter()
        .map(|d| read_shard(d))
        .collect::<Result<Vec<_>, _>>()?;
    merge(runs, dirs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shards_partition_the_draws() {
        for runs in [0, 1, 2, 7, 12, 100, 1_000_001] {
            for count in [1, 2, 3, 7, 100] {
                let mut next = 0;
                for index in 0..count {
                    let d = Shard { index, count }.draws(runs);
                    assert_eq!(d.start, next, "{index}/{count} of {runs}");
                    // Balanced: sizes differ by at most one draw.
                    assert!(d.len() == runs / count || d.len() == runs / count + 1);
                    next = d.end;
                }
                assert_eq!(next, runs, "{count} shards of {runs}");
            }
        }
    }

    #[test]
    fn shard_values_parse_and_are_checked() {
        assert_eq!(
            "7/100".parse(),
            Ok(Shard {
                index: 7,
                count: 100
            })
        );
        assert_eq!("0/1".parse(), Ok(Shard::WHOLE));
        assert_eq!(
            Shard {
                index: 7,
                count: 100
            }
            .to_string(),
            "7/100"
        );
        for bad in ["3/3", "0/0", "1", "x/3", "1/", "-1/3", ""] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn the_scenario_hash_tells_texts_apart() {
        assert_eq!(scenario_hash("a = 1"), scenario_hash("a = 1"));
        assert_ne!(scenario_hash("a = 1"), scenario_hash("a = 2"));
        // FNV-1a 64 of the empty string is its offset basis.
        assert_eq!(scenario_hash(""), "fnv1a64:cbf29ce484222325");
    }
}
