//! `safeteach`: the command-line tool of safeteach (safe kinesthetic teaching for torque-controlled
//! arms).
//!
//! This file only parses the command line and dispatches: each subcommand lives in its own module
//! with an `Args` struct (clap derive) and a `run(&Args) -> anyhow::Result<()>`. To add one:
//! `mod name;`, a variant in [`Command`], an arm in [`run`].
//!
//! Errors are printed as one line `error: <message>: <cause>: …` and never as a panic.
//! Exit codes: 0 success; 2 usage or input error (clap's own errors, and every error a command
//! returns unless marked otherwise); 1 a runtime failure, i.e. an error whose chain contains a
//! [`RuntimeFailure`] (see [`runtime_failure`]); `teach` and `replay` give their own statuses
//! through [`ExitWith`] (3 a robot error or reflex, 4 a lost connection; docs/franka.md).

mod common;
mod dynamics;
mod simulate;
mod sweep;
mod sweep_merge;
mod teach;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Safe kinesthetic teaching for torque-controlled robot arms.
#[derive(Parser, Debug)]
#[command(name = "safeteach", version, about, long_about = None)]
struct Cli {
    /// Without a command, runs `simulate` (the paper's experiment).
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print the rigid-body dynamics of a robot at one state (q, q̇[, τ]) as JSON.
    Dynamics(dynamics::Args),
    /// Run a scenario (default: the paper's egg experiment) and write the log, summary, figures
    /// and report.
    Simulate(simulate::Args),
    /// Monte-Carlo sweep: many runs with parameters drawn from the scenario's [sweep] table.
    Sweep(sweep::Args),
    /// Teach on a Franka robot (or franka-sim) through franka-rs: the scenario's filter in the
    /// 1 kHz torque loop; log, summary, report and, with --record, the taught path.
    Teach(teach::Args),
    /// Replay a taught path on the robot under the filter.
    Replay(teach::ReplayArgs),
}

/// The command run when none is given (`cargo run --release` with no arguments): the paper's
/// experiment, `simulate` with its defaults.
fn run_default() -> anyhow::Result<()> {
    eprintln!(
        "safeteach: no command given: running `safeteach simulate` (the paper's experiment); \
         see `safeteach --help`."
    );
    simulate::run(&simulate::Args::default())
}

fn run(command: Option<Command>) -> anyhow::Result<()> {
    match command {
        None => run_default(),
        Some(Command::Dynamics(args)) => dynamics::run(&args),
        Some(Command::Sweep(args)) => sweep::run(&args),
        Some(Command::Simulate(args)) => simulate::run(&args),
        Some(Command::Teach(args)) => teach::run(&args),
        Some(Command::Replay(args)) => teach::replay(&args),
    }
}

/// Marks an error as a runtime failure (exit code 1) rather than a usage or input error (2).
#[derive(Debug)]
pub struct RuntimeFailure;

impl std::fmt::Display for RuntimeFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("runtime failure")
    }
}

impl std::error::Error for RuntimeFailure {}

/// An error for a failure that is not the user's input's fault (exit code 1).
#[allow(dead_code)] // for the commands to come
pub fn runtime_failure(message: impl std::fmt::Display) -> anyhow::Error {
    anyhow::Error::new(RuntimeFailure).context(message.to_string())
}

/// Marks an error with its own exit status (`teach`, `replay`: docs/franka.md).
#[derive(Debug)]
pub struct ExitWith(pub u8);

impl std::fmt::Display for ExitWith {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "exit status {}", self.0)
    }
}

impl std::error::Error for ExitWith {}

/// Prints an error chain on one line, without the `RuntimeFailure` marker.
fn report(e: &anyhow::Error) -> String {
    let parts: Vec<String> = e
        .chain()
        .filter(|c| !c.is::<RuntimeFailure>() && !c.is::<ExitWith>())
        .map(|c| c.to_string())
        .collect();
    format!("error: {}", parts.join(": "))
}

fn main() -> ExitCode {
    // A bug must still end in one `error:` line, not a panic message or a backtrace.
    std::panic::set_hook(Box::new(|info| {
        let payload = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown cause".into());
        let at = info
            .location()
            .map(|l| format!(" ({}:{})", l.file(), l.line()))
            .unwrap_or_default();
        eprintln!("error: internal error in safeteach, please report it: {payload}{at}");
    }));
    // Usage errors: clap prints them and exits with code 2; --help and --version exit with 0.
    let cli = Cli::parse();
    match std::panic::catch_unwind(|| run(cli.command)) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            // Output cut short by a closed pipe (`| head`) is not an error.
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) {
                return ExitCode::SUCCESS;
            }
            eprintln!("{}", report(&e));
            if let Some(ExitWith(status)) = e.chain().find_map(|c| c.downcast_ref::<ExitWith>()) {
                ExitCode::from(*status)
            } else if e.chain().any(|c| c.is::<RuntimeFailure>()) {
                ExitCode::from(1)
            } else {
                ExitCode::from(2)
            }
        }
        Err(_) => ExitCode::from(101),
    }
}
