//! `safeteach sweep`: many runs of a scenario with parameters drawn from its `[sweep]` table
//! (see `safeteach_sim::sweep`), each in every requested dynamics form, in parallel on all cores;
//! writes `runs.csv`, `sweep.json`, the plots and the scenarios of the worst runs into the output
//! directory and prints a table per form.
//!
//! Exit status: 0; 2 for a bad scenario, bad options or an unwritable output directory; 1 with
//! `--check` when the exact form has a violation.

use crate::common::{self, FormParser};
use crate::runtime_failure;
use anyhow::{Context, Result};
use indicatif::ProgressBar;
use safeteach::DynamicsForm;
use safeteach_sim::scenario::Scenario;
use safeteach_sim::sweep::{sweep, write_outputs, SweepOptions, SweepResult};
use std::path::PathBuf;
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
                  Exit status: 0; 1 with --check when the exact form has a violation; 2 for a bad \
                  scenario or options.\n\n\
                  Examples:\n  safeteach sweep --runs 1000 --duration 5\n  \
                  safeteach sweep scenarios/egg_robustness.toml --runs 2000 --forms exact,paper --check"
)]
pub struct Args {
    /// Scenario file (TOML) with a [sweep] table [default: the built-in egg experiment].
    #[arg(value_name = "SCENARIO")]
    pub scenario: Option<PathBuf>,
    /// Number of draws (each is run in every form).
    #[arg(long, value_name = "N")]
    pub runs: usize,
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

/// Runs `safeteach sweep`.
pub fn run(args: &Args) -> Result<()> {
    let (sc, base) = match &args.scenario {
        Some(p) => (Scenario::from_path(p)?, p.parent().map(|b| b.to_path_buf())),
        None => (Scenario::egg()?, None),
    };
    if args.runs == 0 {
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
        runs: args.runs,
        seed: args.seed.unwrap_or(sc.file.seed),
        forms,
        duration: args.duration,
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create the output directory {}", args.out.display()))?;
    let total = (opt.runs * opt.forms.len()) as u64;
    let bar = progress_bar(total);
    bar.set_message(format!("sweeping {}", sc.file.name));
    let res = sweep(&sc.file, &sc.source, base.as_deref(), &opt, &|| bar.inc(1));
    bar.finish_and_clear();
    let res = res?;
    let command_line = std::env::args().collect::<Vec<_>>().join(" ");
    let written = write_outputs(&res, &sc.file, &args.out, &command_line, !args.no_plots)?;
    print!("{}", table(&res));
    println!(
        "{} runs ({} draws × {} forms) in {:.1} s on {} threads: {:.1} runs/s",
        res.rows.len(),
        opt.runs,
        opt.forms.len(),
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
        args.out.display()
    );
    if args.check {
        let exact = res
            .stats()
            .into_iter()
            .find(|f| f.form == DynamicsForm::Exact)
            .map_or(0, |f| f.violations);
        if exact > 0 {
            return Err(runtime_failure(format!(
                "--check: the exact form violated safety in {exact} of {} runs",
                opt.runs
            )));
        }
    }
    Ok(())
}
