//! `safeteach sweep merge DIR…`: merges the shards written by `safeteach sweep --shard K/N`
//! into the outputs of the single run (`safeteach_sim::sweep::shard::merge`), written by the
//! same [`crate::sweep::write_sweep`] as a single run.
//!
//! Exit status: 0; 2 when a shard cannot be read, the shards are not of one sweep, one is given
//! twice or one is missing (the error names the directory, the field and the values); 1 with
//! `--check` when the exact form has a violation.

use anyhow::{Context, Result};
use safeteach_sim::sweep::shard::merge_dirs;
use std::path::PathBuf;

/// Arguments of `safeteach sweep merge`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Every shard of the sweep must be given once (shell globs such as shards/* are \
                  fine). The merged runs.csv, sweep.json, plots and replay/ equal those of the \
                  single run with the same options, except the wall-clock fields: wall_s (the \
                  sum of the shards' wall times here), throughput_runs_per_s, threads and \
                  command_line in sweep.json, and the wall_s column of runs.csv.\n\n\
                  Example:\n  safeteach sweep merge shards/* --out cert --check"
)]
pub struct Args {
    /// Shard directories (each written by `safeteach sweep --shard K/N --out DIR`).
    #[arg(value_name = "DIR", required = true, num_args = 1..)]
    pub dirs: Vec<PathBuf>,
    /// Output directory.
    #[arg(long, value_name = "DIR", default_value = "out/sweep")]
    pub out: PathBuf,
    /// Exit with status 1 when the exact form has a violation.
    #[arg(long)]
    pub check: bool,
    /// Do not draw the plots.
    #[arg(long)]
    pub no_plots: bool,
}

/// Runs `safeteach sweep merge`.
pub fn run(args: &Args) -> Result<()> {
    let merged = merge_dirs(&args.dirs)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create the output directory {}", args.out.display()))?;
    crate::sweep::write_sweep(
        &merged.result,
        &merged.file,
        &args.out,
        args.check,
        !args.no_plots,
    )
}
