//! `safeteach teach` and `safeteach replay`: the controller on a Franka robot (or franka-sim)
//! through franka-rs. Writes `log.csv`, `summary.json` and `report.html` (as `simulate` does,
//! without the twin) and, with `--record`, the taught path.
//!
//! Exit status (docs/franka.md): 0 the motion ended as asked (duration or Ctrl-C); 1 the log
//! could not be written; 2 a bad scenario, recorded file or argument, or the robot not at `q0`;
//! 3 the robot aborted the motion (a reflex or another robot error, named); 4 the connection
//! was lost or could not be made.

use crate::ExitWith;
use anyhow::{Context, Result};
use safeteach_franka::law::LawChoice;
use safeteach_franka::replay::TaughtPath;
use safeteach_franka::session::{stop_on_signals, DEFAULT_Q0_TOLERANCE};
use safeteach_franka::summary::TeachSummary;
use safeteach_franka::{Motion, TeachError, TeachOptions, TeachScenario};
use std::path::{Path, PathBuf};

/// What `teach` and `replay` share.
#[derive(clap::Args, Debug)]
pub struct RobotArgs {
    /// The robot's FCI address, `HOST` or `HOST:PORT` (franka-sim: 127.0.0.1:PORT).
    #[arg(long, value_name = "HOST[:PORT]")]
    pub robot: Option<String>,
    /// Length of the motion (s) [default: the scenario's duration; for replay, the path's].
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Output directory [default: out/teach-<scenario name>].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Move to the scenario's q0 with a smooth joint motion when the robot is not there.
    #[arg(long)]
    pub move_to_start: bool,
    /// Largest joint distance from q0 (rad) at which the motion starts without --move-to-start.
    #[arg(long, value_name = "RAD", default_value_t = DEFAULT_Q0_TOLERANCE)]
    pub q0_tolerance: f64,
    /// Plumbing tests only: a joint damping (Nm s/rad) instead of the controller.
    #[arg(long, hide = true, value_name = "D")]
    pub plumbing_joint_damping: Option<f64>,
}

/// Arguments of `safeteach teach`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Exit status: 0 the motion ended as asked (duration or Ctrl-C); 1 the \
                        log could not be written; 2 a bad scenario or argument, or the robot not \
                        at q0; 3 the robot aborted the motion (a reflex or another robot error, \
                        named); 4 the connection was lost or could not be made.\n\n\
                        FRANKA_REALTIME=ignore runs on a kernel without PREEMPT_RT (franka-sim).\n\n\
                        Example:\n  safeteach teach scenarios/fr3_sphere.toml --robot 172.16.0.2 \
                        --record taught.csv"
)]
pub struct Args {
    /// Scenario file (TOML): robot (fr3, panda7 or a URDF), controller, obstacles, reference.
    #[arg(value_name = "SCENARIO")]
    pub scenario: PathBuf,
    /// Robot options.
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Write the taught path (t, q, tool pose at 1 kHz; CSV with a header) to FILE, and the
    /// scenario beside it as FILE.scenario.toml (what `replay` uses by default).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
}

/// Arguments of `safeteach replay`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Plays a taught path back as the reference under the filter of the \
                        scenario (default: FILE.scenario.toml, written by teach --record; \
                        obstacles may be added to it after teaching): a smooth approach to the \
                        path's start, then the path at --speed times its pace.\n\n\
                        Exit status: as teach."
)]
pub struct ReplayArgs {
    /// The taught path (CSV written by `teach --record`).
    #[arg(value_name = "FILE")]
    pub file: PathBuf,
    /// Time scale: 2 replays twice as fast.
    #[arg(long, value_name = "X", default_value_t = 1.0)]
    pub speed: f64,
    /// Scenario for the robot, the filter and the obstacles [default: FILE.scenario.toml].
    #[arg(long, value_name = "SCENARIO")]
    pub scenario: Option<PathBuf>,
    /// Robot options.
    #[command(flatten)]
    pub robot: RobotArgs,
}

/// Writes the taught path of a simulation's guided run (`simulate --record`): its `q` (the
/// arm's six or seven joints) and the tool pose of the controller's model at every step.
pub fn record_simulation(
    path: &Path,
    sim: &safeteach_sim::simulate::Simulation,
    arm: &safeteach_sim::scenario::Arm,
) -> Result<()> {
    fn write<const N: usize>(
        path: &Path,
        sim: &safeteach_sim::simulate::Simulation,
        model: &safeteach_dynamics::Model<N>,
    ) -> std::io::Result<()> {
        use std::io::Write;
        let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(w, "{}", safeteach_franka::replay::header(N))?;
        let mut data = safeteach_dynamics::Data::new(model);
        for s in &sim.guided.samples {
            let q = safeteach_sim::run::joint_vec::<N>(&s.q);
            safeteach_dynamics::forward_kinematics(model, &mut data, &q);
            let o = nalgebra::UnitQuaternion::from_rotation_matrix(&data.o_t_ee.rotation).coords;
            safeteach_franka::replay::write_row(
                &mut w,
                s.record.time,
                q.as_slice(),
                &data.o_t_ee.translation.vector.into(),
                &[o.x, o.y, o.z, o.w],
            )?;
        }
        w.flush()
    }
    safeteach_sim::with_arm!(arm, a => write(path, sim, &a.model))
        .with_context(|| format!("cannot write {}", path.display()))
}

/// `FILE.scenario.toml` beside a taught path.
fn scenario_beside(file: &Path) -> PathBuf {
    let mut s = file.as_os_str().to_owned();
    s.push(".scenario.toml");
    PathBuf::from(s)
}

fn human(s: &TeachSummary, out: &Path) -> String {
    let mm = |x: Option<f64>| x.map_or("—".into(), |m| format!("{:+.2} mm", m * 1e3));
    let (run, r) = (&s.run, &s.robot);
    let verdict = |v: &safeteach_sim::summary::Verdict| if v.value { "yes" } else { "NO" };
    let mut lines = vec![
        format!(
            "scenario     {} ({}), robot {} (FCI {})",
            run.scenario.name, run.scenario.source, r.address, r.fci
        ),
        format!(
            "cycles       {} logged of {} ({:.2} %), {} dropped, {:.3} s",
            r.logged,
            r.cycles,
            r.logged_share * 100.0,
            r.dropped,
            r.duration_s
        ),
        format!(
            "min margin   {} (at t = {} s)",
            mm(run.closest.min_margin_m),
            run.closest
                .min_margin_time_s
                .map_or("—".into(), |t| format!("{t:.3}"))
        ),
        format!(
            "active       {} steps in {} intervals",
            run.active_steps,
            run.active_intervals.len()
        ),
        format!("safe         {}: {}", verdict(&run.safe), run.safe.reason),
        format!(
            "passive      {}: {}",
            verdict(&run.passive),
            run.passive.reason
        ),
    ];
    if let Some(l) = &run.limits {
        lines.push(format!("limits       {}: {}", verdict(l), l.reason));
    }
    lines.extend([
        format!(
            "limit_rate   changed the command in {} steps",
            r.rate_limited_steps
        ),
        format!(
            "callback     p50 {} ns, p99.9 {} ns, max {} ns",
            r.callback_ns.p50, r.callback_ns.p999, r.callback_ns.max
        ),
        format!(
            "stop         {:?}{}",
            r.stop,
            r.error.as_ref().map_or(String::new(), |e| format!(": {e}"))
        ),
        format!(
            "outputs      log.csv, summary.json, report.html, figures in {}",
            out.display()
        ),
    ]);
    lines.join("\n")
}

/// An error with its exit status.
fn fail(e: TeachError) -> anyhow::Error {
    let status = e.exit_status();
    anyhow::Error::new(ExitWith(status)).context(e.to_string())
}

fn session(
    scenario: &TeachScenario,
    motion: &Motion,
    args: &RobotArgs,
    record: Option<PathBuf>,
) -> Result<()> {
    let Some(robot) = &args.robot else {
        anyhow::bail!(
            "--robot HOST[:PORT] is needed (a Franka's FCI address, or franka-sim's 127.0.0.1:PORT)"
        );
    };
    if let Some(d) = args.duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration must be > 0 s, got {d}"
        );
    }
    anyhow::ensure!(
        args.q0_tolerance.is_finite() && args.q0_tolerance >= 0.0,
        "--q0-tolerance must be ≥ 0 rad, got {}",
        args.q0_tolerance
    );
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from("out").join(format!(
            "teach-{}",
            scenario.file.name.replace(['/', '\\'], "_")
        ))
    });
    let mut opts = TeachOptions::new(robot, out.clone());
    opts.duration = args.duration;
    opts.move_to_start = args.move_to_start;
    opts.q0_tolerance = args.q0_tolerance;
    opts.record = record;
    opts.stop = stop_on_signals().context("cannot install the Ctrl-C handler")?;
    if let Some(d) = args.plumbing_joint_damping {
        opts.law = LawChoice::JointDamping(d);
    }
    let s = safeteach_franka::run(scenario, motion, &opts, &mut |m| {
        eprintln!("safeteach: {m}")
    })
    .map_err(fail)?;
    println!("{}", human(&s.summary, &out));
    match s.error {
        Some(e) => Err(fail(e)),
        None => Ok(()),
    }
}

/// Runs `safeteach teach`.
pub fn run(args: &Args) -> Result<()> {
    let scenario = TeachScenario::from_path(&args.scenario).map_err(fail)?;
    if let Some(r) = &args.record {
        let beside = scenario_beside(r);
        std::fs::copy(&args.scenario, &beside)
            .with_context(|| format!("cannot write {}", beside.display()))?;
    }
    session(
        &scenario,
        &Motion::Scenario,
        &args.robot,
        args.record.clone(),
    )
}

/// Runs `safeteach replay`.
pub fn replay(args: &ReplayArgs) -> Result<()> {
    anyhow::ensure!(
        args.speed.is_finite() && args.speed > 0.0,
        "--speed must be > 0, got {}",
        args.speed
    );
    let path = TaughtPath::from_path(&args.file).map_err(fail)?;
    let scenario_file = args
        .scenario
        .clone()
        .unwrap_or_else(|| scenario_beside(&args.file));
    let scenario = TeachScenario::from_path(&scenario_file).map_err(fail)?;
    session(
        &scenario,
        &Motion::Replay {
            path,
            speed: args.speed,
        },
        &args.robot,
        None,
    )
}
