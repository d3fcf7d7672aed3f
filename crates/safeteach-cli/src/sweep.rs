//! `safeteach sweep`: many runs of a scenario with parameters drawn from its `[sweep]` table
//! (see `safeteach_sim::sweep`), each in every requested dynamics form, in parallel on all cores;
//! writes `runs.csv`, `sweep.json`, the plots and the scenarios of the worst runs into the output
//! directory and prints a table per form.
//!
//! With `--shard K/N` it runs only the draws of shard `K` (0-based) and writes the shard's rows,
//! replays and `shard.json`; `safeteach sweep merge DIR…` ([`crate::sweep_merge`]) merges the
//! shards. The single run is the merge of its one shard `0/1`, in memory
//! (`safeteach_sim::sweep::shard`): both write their outputs through [`write_sweep`].
//!
//! Exit status: 0; 2 for a bad scenario, bad options or an unwritable output directory; 1 with
//! `--check` when the exact form has a violation.

use crate::common::{self, FormParser};
use crate::runtime_failure;
use crate::sweep_merge;
use anyhow::{Context, Result};
use indicatif::ProgressBar;
use safeteach::DynamicsForm;
use safeteach_sim::scenario::{Scenario, ScenarioFile, EGG_SOURCE, EGG_TOML};
use safeteach_sim::sweep::shard::{merge, sweep_shard, write_shard, Shard};
use safeteach_sim::sweep::{write_outputs, SweepOptions, SweepResult};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Arguments of `safeteach sweep`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Each run's parameters are drawn from the distributions of the scenario's [sweep] \
                  table with the seed seed_i = splitmix64(splitmix64(S) ^ i); \
                  `safeteach simulate SCENARIO --seed seed_i` replays run i (the seed column of \
                  runs.csv), and replay/*.toml holds the worst runs as ordinary scenarios.\n\n\
                  A violation is a step closer than D_s − 1 mm to an obstacle (true plant state), \
                  a non-finite command or a plant failure.\n\n\
                  Writes into the output directory: runs.csv (one row per run and form), \
                  sweep.json (per form: violations, rate and its one-sided 95 % Clopper–Pearson \
                  upper bound, margins, worst runs), margin_histogram and margin_vs_parameters \
                  (.png and .svg), replay/.\n\n\
                  Cluster runs: --shard K/N (K = 0..N−1) runs only the draws ⌊R·K/N⌋..⌊R·(K+1)/N⌋ \
                  of the R = --runs draws, with their global indices and seeds, and writes \
                  runs.csv, replay/ and shard.json; `safeteach sweep merge DIR… --out DIR` checks \
                  that the shards belong to one sweep and writes the single run's outputs \
                  (docs/cluster.md).\n\n\
                  Exit status: 0; 1 with --check when the exact form has a violation; 2 for a bad \
                  scenario or options.\n\n\
                  Examples:\n  safeteach sweep --runs 1000 --duration 5\n  \
                  safeteach sweep scenarios/egg_robustness.toml --runs 2000 --forms exact,paper --check\n  \
                  safeteach sweep --runs 1000000 --shard 7/100 --out shards/7\n  \
                  safeteach sweep merge shards/* --out cert"
)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct Args {
    /// `merge`: merge the outputs of `--shard` runs.
    #[command(subcommand)]
    pub action: Option<Action>,
    /// Scenario file (TOML) with a [sweep] table [default: the built-in egg experiment].
    #[arg(value_name = "SCENARIO")]
    pub scenario: Option<PathBuf>,
    /// Number of draws (each is run in every form); with --shard, of the whole sweep.
    #[arg(long, value_name = "N", required = true)]
    pub runs: Option<usize>,
    /// Base seed of the draws [default: the scenario's seed].
    #[arg(long, value_name = "S")]
    pub seed: Option<u64>,
    /// Output directory.
    #[arg(long, value_name = "DIR", default_value = "out/sweep")]
    pub out: PathBuf,
    /// Dynamics forms, comma-separated.
    #[arg(
        long,
        value_parser = FormParser,
        value_delimiter = ',',
        value_name = "FORMS",
        default_value = "exact"
    )]
    pub forms: Vec<DynamicsForm>,
    /// Simulated time of every run (s) [default: the scenario's duration].
    #[arg(long, value_name = "T")]
    pub duration: Option<f64>,
    /// Exit with status 1 when the exact form has a violation.
    #[arg(long)]
    pub check: bool,
    /// Do not draw the plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Run only shard K of N (0-based, 0 ≤ K < N) and write it for `safeteach sweep merge`.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<Shard>,
}

/// The subcommands of `safeteach sweep`.
#[derive(clap::Subcommand, Debug)]
pub enum Action {
    /// Merge the shards written by `safeteach sweep --shard K/N` into the single run's outputs.
    Merge(sweep_merge::Args),
}

fn progress_bar(total: u64) -> ProgressBar {
    common::progress_bar(
        total,
        "{spinner} [{elapsed_precise}] [{bar:30.cyan/blue}] {pos}/{len} runs ({per_sec}, ETA {eta}) {msg}",
        Duration::from_millis(200),
    )
}

fn mm(x: f64) -> String {
    if x.is_finite() {
        format!("{:+.2} mm", x * 1e3)
    } else {
        "–".into()
    }
}

fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:.3} %", x * 100.0)
    } else {
        "–".into()
    }
}

/// The table printed at the end (Markdown, so that it can be pasted into a document).
pub fn table(res: &SweepResult) -> String {
    let mut s = String::from(
        "| form | runs | violations | rate | 95 % upper bound | min margin | p5 margin | median margin |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for f in res.stats() {
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} |\n",
            f.form.as_str(),
            f.runs,
            f.violations,
            pct(f.rate),
            pct(f.rate_upper),
            mm(f.min_margin),
            mm(f.p5_margin),
            mm(f.median_margin)
        );
    }
    s
}

/// The scenario's text, its source (as named in errors and outputs) and its directory.
fn scenario_text(path: Option<&Path>) -> Result<(String, String, Option<PathBuf>)> {
    Ok(match path {
        Some(p) => (
            Scenario::read_text(p)?,
            p.display().to_string(),
            p.parent().map(Path::to_path_buf),
        ),
        None => (EGG_TOML.to_string(), EGG_SOURCE.to_string(), None),
    })
}

/// Runs `safeteach sweep`.
pub fn run(args: &Args) -> Result<()> {
    if let Some(Action::Merge(m)) = &args.action {
        return sweep_merge::run(m);
    }
    let (text, source, base) = scenario_text(args.scenario.as_deref())?;
    let sc = Scenario::from_str(&text, &source, base.as_deref())?;
    let runs = args.runs.unwrap_or(0);
    if runs == 0 {
        anyhow::bail!("--runs must be at least 1");
    }
    let mut forms: Vec<DynamicsForm> = Vec::new();
    for f in &args.forms {
        if !forms.contains(f) {
            forms.push(*f);
        }
    }
    if args.check && !forms.contains(&DynamicsForm::Exact) {
        anyhow::bail!("--check needs the exact form in --forms");
    }
    let opt = SweepOptions {
        runs,
        seed: args.seed.unwrap_or(sc.file.seed),
        forms,
        duration: args.duration,
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create the output directory {}", args.out.display()))?;
    let shard = args.shard.unwrap_or(Shard::WHOLE);
    let draws = shard.draws(opt.runs);
    let bar = progress_bar((draws.len() * opt.forms.len()) as u64);
    bar.set_message(format!("sweeping {}", sc.file.name));
    let res = sweep_shard(
        &sc.file,
        &text,
        &sc.source,
        base.as_deref(),
        &opt,
        shard,
        &|| bar.inc(1),
    );
    bar.finish_and_clear();
    let res = res?;
    if args.shard.is_none() {
        let merged = merge(vec![res], std::slice::from_ref(&args.out))?;
        return write_sweep(
            &merged.result,
            &merged.file,
            &args.out,
            args.check,
            !args.no_plots,
        );
    }
    let written = write_shard(&res, &args.out)?;
    let (part, _) = res.result(&args.out)?;
    print!("{}", table(&part));
    println!(
        "shard {shard}: draws {}..{} of {}: {} runs in {:.1} s on {} threads: {:.1} runs/s",
        draws.start,
        draws.end,
        opt.runs,
        part.rows.len(),
        part.wall_s,
        part.threads,
        part.throughput()
    );
    println!(
        "wrote {} files into {} (runs.csv, replay/, shard.json); merge the shards with \
         `safeteach sweep merge DIR… --out DIR`",
        written.len(),
        args.out.display()
    );
    check(&part, args.check)
}

/// Writes the outputs of a whole sweep (a single run or a merge) into `out` and prints its
/// table; with `check`, fails when the exact form has a violation.
pub fn write_sweep(
    res: &SweepResult,
    file: &ScenarioFile,
    out: &Path,
    check_exact: bool,
    plots: bool,
) -> Result<()> {
    let command_line = std::env::args().collect::<Vec<_>>().join(" ");
    let written = write_outputs(res, file, out, &command_line, plots)?;
    print!("{}", table(res));
    println!(
        "{} runs ({} draws × {} forms) in {:.1} s on {} threads: {:.1} runs/s",
        res.rows.len(),
        res.options.runs,
        res.options.forms.len(),
        res.wall_s,
        res.threads,
        res.throughput()
    );
    if !res.invalid.is_empty() {
        println!(
            "{} draws were not run (invalid scenario), e.g. seed {}: {}",
            res.invalid.len(),
            res.invalid[0].seed,
            res.invalid[0].reason
        );
    }
    for f in res.stats() {
        println!(
            "{}: passive in {} of {} runs; joints within their position limits in {} \
             (closest {:+.4} rad), within their velocity limits in {} (largest |q̇|/q̇_max {:.4})",
            f.form.as_str(),
            f.runs - f.not_passive_runs,
            f.runs,
            f.runs - f.position_limit_runs,
            f.min_joint_margin,
            f.runs - f.velocity_limit_runs,
            f.max_speed_ratio
        );
        if f.effort_limit_runs > 0 || f.torque_rate_runs > 0 || f.fault_runs > 0 {
            println!(
                "{}: {} runs above the effort limits (max |τ|/τ_max {:.2}), {} above the torque-rate limit (max {:.0} Nm/s), {} with a fault",
                f.form.as_str(),
                f.effort_limit_runs,
                f.max_effort_ratio,
                f.torque_rate_runs,
                f.max_torque_rate,
                f.fault_runs
            );
        }
    }
    println!(
        "wrote {} files into {} (runs.csv, sweep.json, plots, replay/)",
        written.len(),
        out.display()
    );
    check(res, check_exact)
}

/// With `check`: a runtime failure when the exact form of `res` has a violation.
fn check(res: &SweepResult, check: bool) -> Result<()> {
    let exact = res
        .stats()
        .into_iter()
        .find(|f| f.form == DynamicsForm::Exact);
    match exact {
        Some(f) if check && f.violations > 0 => Err(runtime_failure(format!(
            "--check: the exact form violated safety in {} of {} runs",
            f.violations, f.runs
        ))),
        _ => Ok(()),
    }
}
