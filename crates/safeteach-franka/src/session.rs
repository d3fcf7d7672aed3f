//! A session on the robot: connect, compare the models, check the start (or move to it), set
//! the collision behaviour, run the 1 kHz torque loop, stop, and write the outputs.

use crate::error::{io_error, TeachError};
use crate::law::{Law, LawChoice};
use crate::model_check::ModelComparison;
use crate::plan::TeachScenario;
use crate::record::{CycleRecord, RING_CAPACITY};
use crate::replay::{ReplayReference, TaughtPath};
use crate::summary::{SessionFacts, StopReason, TeachSummary};
use crate::writer::{Truth, Writer, WriterStats};
use franka::{
    limit_rate_torques, motion_finished, FciVersion, RealtimeConfig, Robot, RobotState, Torques,
    DELTA_T, MAX_CUTOFF_FREQUENCY, MAX_TORQUE_RATE,
};
use safeteach::{Controller, Reference};
use safeteach_dynamics::JointVec;
use safeteach_sim::trajectory::Trajectory;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Collision thresholds (`setCollisionBehavior`, lower = upper, nominal = acceleration phase):
/// joint torques (Nm) and Cartesian forces/torques at the end effector (N, Nm). Above them the
/// robot stops with a reflex (`cartesian_reflex` / `joint_reflex`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollisionThresholds {
    /// Per joint (Nm).
    pub joint: [f64; 7],
    /// `[x, y, z, roll, pitch, yaw]` (N, Nm).
    pub cartesian: [f64; 6],
}

impl Default for CollisionThresholds {
    /// High enough that an operator guiding the tool (the paper's experiment pushes with up to
    /// 80 N) does not trip a reflex: 60 Nm on joints 1–4 and 10 Nm on joints 5–7 (69 % and 83 %
    /// of their torque limits, 87 and 12 Nm), 100 N and 30 Nm at the end effector. Lower them for a first
    /// run (docs/franka.md, safety checklist).
    fn default() -> Self {
        Self {
            joint: [60.0, 60.0, 60.0, 60.0, 10.0, 10.0, 10.0],
            cartesian: [100.0, 100.0, 100.0, 30.0, 30.0, 30.0],
        }
    }
}

/// Largest distance of `q` from `q0` at which the motion starts without `--move-to-start` (rad).
pub const DEFAULT_Q0_TOLERANCE: f64 = 0.05;
/// Peak joint speed of the motion to `q0` (rad/s).
pub const MOVE_TO_START_SPEED: f64 = 0.3;

/// What to run.
#[derive(Clone, Debug)]
pub enum Motion {
    /// The scenario's reference.
    Scenario,
    /// A taught path at `speed` times its pace.
    Replay {
        /// The path.
        path: TaughtPath,
        /// Time scale (> 0).
        speed: f64,
    },
}

/// How to run it.
#[derive(Clone, Debug)]
pub struct TeachOptions {
    /// `HOST` or `HOST:PORT` of the robot's FCI.
    pub address: String,
    /// Real-time scheduling: enforced (a `PREEMPT_RT` kernel) or ignored (`FRANKA_REALTIME=ignore`).
    pub realtime: RealtimeConfig,
    /// Length of the motion (s) [default: the scenario's duration, or the replay's].
    pub duration: Option<f64>,
    /// Move to `q0` first when the robot is not there.
    pub move_to_start: bool,
    /// Tolerance of the start check (rad).
    pub q0_tolerance: f64,
    /// Collision thresholds.
    pub collision: CollisionThresholds,
    /// Output directory (`log.csv`, `summary.json`, `report.html`).
    pub out: PathBuf,
    /// Where to write the taught path, if anywhere.
    pub record: Option<PathBuf>,
    /// Raised (by Ctrl-C) to end the motion cleanly.
    pub stop: Arc<AtomicBool>,
    /// The law run in the callback.
    #[doc(hidden)]
    pub law: LawChoice,
}

impl TeachOptions {
    /// Options with the defaults for a robot at `address`, output into `out`.
    pub fn new(address: &str, out: PathBuf) -> Self {
        Self {
            address: address.into(),
            realtime: realtime_from_env(),
            duration: None,
            move_to_start: false,
            q0_tolerance: DEFAULT_Q0_TOLERANCE,
            collision: CollisionThresholds::default(),
            out,
            record: None,
            stop: Arc::new(AtomicBool::new(false)),
            law: LawChoice::Controller,
        }
    }
}

/// `FRANKA_REALTIME=ignore` → [`RealtimeConfig::Ignore`] (an ordinary kernel, e.g. against
/// franka-sim); anything else → [`RealtimeConfig::Enforce`], franka-rs's default.
pub fn realtime_from_env() -> RealtimeConfig {
    match std::env::var("FRANKA_REALTIME").as_deref() {
        Ok("ignore") => RealtimeConfig::Ignore,
        _ => RealtimeConfig::Enforce,
    }
}

/// The result of a session that reached the torque loop: the summary (also written to
/// `summary.json`), and the error that ended it, if one did (the outputs are complete either
/// way).
#[derive(Debug)]
pub struct Session {
    /// The summary.
    pub summary: TeachSummary,
    /// The writer's statistics.
    pub stats: WriterStats,
    /// The error that ended the motion.
    pub error: Option<TeachError>,
}

/// The reference of the loop.
enum Source {
    Trajectory(Trajectory),
    Replay(ReplayReference),
}

impl Source {
    fn at(&self, t: f64) -> Reference {
        match self {
            Self::Trajectory(tr) => tr.at(t),
            Self::Replay(r) => r.at(t),
        }
    }
}

fn jv(a: &[f64; 7]) -> JointVec<7> {
    JointVec::<7>::from_column_slice(a)
}

/// Runs a session. `say` gets the messages for the user (warnings, progress) as they happen.
pub fn run(
    scenario: &TeachScenario,
    motion: &Motion,
    opts: &TeachOptions,
    say: &mut dyn FnMut(&str),
) -> Result<Session, TeachError> {
    let address = opts.address.as_str();
    let fr = |during: &'static str| move |e| TeachError::from_franka(address, during, e);
    std::fs::create_dir_all(&opts.out).map_err(io_error(&opts.out))?;
    let robot = Robot::new(address, opts.realtime).map_err(fr("connect"))?;
    let version = robot.fci_version();
    say(&format!("connected to {address} (FCI {version:?})"));

    // The robot's model against ours.
    let state = robot.read_once().map_err(fr("read state"))?;
    let mut warnings = Vec::new();
    let comparison = match robot.load_model() {
        Ok(m) => {
            let c = ModelComparison::new(
                &scenario.model,
                &jv(&state.q),
                &m.mass(&state),
                &m.gravity_q(
                    &state.q,
                    state.m_total,
                    &state.F_x_Ctotal,
                    &[0.0, 0.0, -9.81],
                ),
            );
            if !c.agrees() {
                warnings.push(format!(
                    "the robot's model and {}'s disagree at the start: {}",
                    scenario.file.robot.model,
                    c.describe()
                ));
            }
            Some(c)
        }
        Err(e) => {
            warnings.push(format!("the robot's model could not be loaded: {e}"));
            None
        }
    };
    for w in &warnings {
        say(&format!("warning: {w}"));
    }

    // The start.
    if let Some(q0) = scenario.q0 {
        if let Err(e) = not_at_start(scenario, &state, &q0, opts.q0_tolerance) {
            if !opts.move_to_start {
                return Err(e);
            }
            let dist = (jv(&state.q) - q0).amax();
            say(&format!("moving to q0 ({dist:.3} rad away at most)"));
            move_to(&robot, &state, &q0.into(), &opts.stop).map_err(fr("move to start"))?;
            let after = robot.read_once().map_err(fr("read state"))?;
            if !opts.stop.load(Ordering::Relaxed) {
                not_at_start(scenario, &after, &q0, opts.q0_tolerance)?;
            }
        }
    }
    let c = opts.collision;
    robot
        .set_collision_behavior_simple(c.joint, c.joint, c.cartesian, c.cartesian)
        .map_err(fr("set_collision_behavior"))?;

    // Anchor at the pose the robot stands in now.
    let state = robot.read_once().map_err(fr("read state"))?;
    let q_start = jv(&state.q);
    let anchored = scenario.anchor(&q_start)?;
    let (source, duration) = match motion {
        Motion::Scenario => (
            Source::Trajectory(anchored.trajectory.clone()),
            opts.duration.unwrap_or(scenario.file.duration),
        ),
        Motion::Replay { path, speed } => {
            let r = ReplayReference::new(
                path,
                anchored.start_position,
                anchored.start_orientation,
                *speed,
            );
            let d = opts.duration.unwrap_or(r.duration() + 0.5);
            (Source::Replay(r), d)
        }
    };
    let law = match Law::plumbing(opts.law, &scenario.model) {
        Some(plumbing) => plumbing,
        None => Law::Controller(Box::new(
            Controller::new(
                scenario.model.clone(),
                scenario.file.controller.clone(),
                &anchored.obstacles,
            )
            .map_err(|source| TeachError::Controller {
                file: scenario.source.clone(),
                source,
            })?,
        )),
    };

    let (producer, consumer) = rtrb::RingBuffer::<CycleRecord>::new(RING_CAPACITY);
    let writer = Writer {
        log: opts.out.join("log.csv"),
        record: opts.record.clone(),
        obstacles: anchored.obstacles.len(),
        truth: Truth {
            model: scenario.model.clone(),
            obstacles: anchored.obstacles.clone(),
            velocities: anchored.obstacle_velocities.clone(),
            a_br: scenario.file.controller.a_br,
        },
        dt: scenario.file.controller.dt,
        tank_lower_bound: scenario.file.controller.tank.lower_bound,
        torque_rate_limit: scenario.file.controller.torque_rate_limit,
    }
    .start(consumer)?;
    let k_c = match &law {
        Law::Controller(c) => Some(c.k_c()),
        Law::JointDamping { .. } => None,
    };
    let started = std::time::Instant::now();
    let dropped = Arc::new(AtomicU64::new(0));
    say(&format!("torque control for {duration} s (Ctrl-C stops)"));
    let mut cb = Callback {
        law,
        source,
        obstacles: anchored.obstacles.clone(),
        obstacle_velocities: anchored
            .obstacle_velocities
            .iter()
            .map(|v| [v.x, v.y, v.z])
            .collect(),
        producer,
        dropped: dropped.clone(),
        stop: opts.stop.clone(),
        duration,
        first_ms: None,
        f32_margin: version == FciVersion::V10,
        finished: None,
    };
    let result = robot.control_torques(|s, _| cb.cycle(s), true, MAX_CUTOFF_FREQUENCY);
    let finished = cb.finished;
    drop(cb); // the producer: the writer drains what is left and ends
    let stats = match writer.join() {
        Ok(r) => r?,
        Err(_) => {
            return Err(TeachError::Io {
                file: opts.out.join("log.csv").display().to_string(),
                source: std::io::Error::other("the writer thread panicked"),
            })
        }
    };
    let error = result.err().map(fr("torque loop"));
    let stop = match (&error, finished) {
        (Some(_), _) => StopReason::Error,
        (None, Some(FinishedBy::Stop)) => StopReason::CtrlC,
        (None, _) => StopReason::Duration,
    };
    let summary = TeachSummary::new(
        &stats,
        &SessionFacts {
            scenario,
            opts,
            version,
            comparison,
            warnings,
            obstacles: &anchored.obstacles,
            k_c,
            dropped: dropped.load(Ordering::Relaxed),
            stop,
            error: error.as_ref(),
            wall_s: started.elapsed().as_secs_f64(),
        },
    );
    let velocities: Vec<[f64; 3]> = anchored
        .obstacle_velocities
        .iter()
        .map(|v| [v.x, v.y, v.z])
        .collect();
    summary.write(&opts.out, &stats, &anchored.obstacles, &velocities)?;
    Ok(Session {
        summary,
        stats,
        error,
    })
}

/// A change of the command by `limit_rate` smaller than this (Nm) is its arithmetic's rounding
/// (it recomputes a command within the limit as `last + (command − last)`: changes of 1e-22 to
/// 1e-18 Nm were logged as rate limiting on franka-sim), not a limit at work; the controller's
/// own clamp uses the same threshold (`torque_clamped`).
const RATE_LIMITED_NM: f64 = 1e-9;

/// Why the callback ended the motion.
#[derive(Clone, Copy, Debug, PartialEq)]
enum FinishedBy {
    Duration,
    Stop,
}

/// The callback's state. [`Callback::cycle`] allocates nothing and does no I/O.
pub(crate) struct Callback {
    law: Law,
    source: Source,
    obstacles: Vec<safeteach::Obstacle>,
    obstacle_velocities: Vec<[f64; 3]>,
    producer: rtrb::Producer<CycleRecord>,
    dropped: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    duration: f64,
    first_ms: Option<u64>,
    f32_margin: bool,
    finished: Option<FinishedBy>,
}

impl Callback {
    pub(crate) fn cycle(&mut self, state: &RobotState) -> Torques {
        let started = Instant::now();
        let ms = state.time.as_millis();
        let t0 = *self.first_ms.get_or_insert(ms);
        let time = ms.saturating_sub(t0) as f64 * 1e-3;
        if let Law::Controller(c) = &mut self.law {
            // Moving obstacles: their pose at t and their velocity, every period.
            for (i, v) in self.obstacle_velocities.iter().enumerate() {
                if *v != [0.0; 3] {
                    let moved = self.obstacles[i].translated(&(nalgebra::Vector3::from(*v) * time));
                    let _ = c.set_obstacle(i, moved, *v);
                }
            }
        }
        let reference = self.source.at(time);
        if let Law::Controller(c) = &mut self.law {
            // The torque-rate rows start from what the robot last received (`tau_J_d`), which
            // its own rate check uses: after a lost or late packet it is not our last command.
            let _ = c.set_previous_command(&jv(&state.tau_J_d));
        }
        let out = self.law.step(
            time,
            &jv(&state.q),
            &jv(&state.dq),
            &jv(&state.tau_ext_hat_filtered),
            &reference,
        );
        let command: [f64; 7] = out.tau_without_gravity.into();
        // What franka-rs's limit_rate will make of it (the same function, the same f32 margin).
        let mut max_rate = MAX_TORQUE_RATE;
        if self.f32_margin {
            for (m, t) in max_rate.iter_mut().zip(state.tau_J_d) {
                *m -= f64::from(f32::EPSILON) * t.abs() / 2.0 / DELTA_T;
            }
        }
        let sent = limit_rate_torques(&max_rate, &command, &state.tau_J_d).unwrap_or(command);
        let finished = if self.stop.load(Ordering::Relaxed) {
            Some(FinishedBy::Stop)
        } else if time >= self.duration {
            Some(FinishedBy::Duration)
        } else {
            None
        };
        let (tool_position, tool_orientation_xyzw) = self.law.tool_pose();
        let record = CycleRecord {
            time,
            robot_time_ms: ms,
            q: state.q,
            dq: state.dq,
            tau_ext: state.tau_ext_hat_filtered,
            tau: out.tau.into(),
            tau_command: command,
            tau_sent: sent,
            tau_nominal: out.tau_nominal.into(),
            reference_position: reference.position.into(),
            rate_limited: sent
                .iter()
                .zip(&command)
                .any(|(s, c)| (s - c).abs() > RATE_LIMITED_NM),
            tool_position,
            tool_orientation_xyzw,
            success_rate: state.control_command_success_rate,
            qp_ns: out.qp_ns,
            callback_ns: u32::try_from(started.elapsed().as_nanos()).unwrap_or(u32::MAX),
            step: out.step,
        };
        if self.producer.push(record).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
        match finished {
            Some(by) => {
                self.finished = Some(by);
                motion_finished(Torques::new(command))
            }
            None => Torques::new(command),
        }
    }
}

/// `Err(NotAtStart)` when the robot's `q` is farther than `tolerance` from `q0` on any joint.
fn not_at_start(
    scenario: &TeachScenario,
    state: &RobotState,
    q0: &JointVec<7>,
    tolerance: f64,
) -> Result<(), TeachError> {
    let d = jv(&state.q) - q0;
    let j = d.iamax();
    if d[j].abs() <= tolerance {
        return Ok(());
    }
    Err(TeachError::NotAtStart {
        file: scenario.source.clone(),
        distance: d[j].abs(),
        joint: scenario.model.joint_names()[j].clone(),
        q: state.q[j],
        q0: q0[j],
        tolerance,
    })
}

/// Joint stiffness of the motion to `q0` (Nm/rad): libfranka's joint impedance example's.
pub const MOVE_TO_START_STIFFNESS: [f64; 7] = [600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0];
/// Its joint damping (Nm s/rad).
pub const MOVE_TO_START_DAMPING: [f64; 7] = [50.0, 50.0, 50.0, 20.0, 20.0, 20.0, 10.0];
/// How long the motion to `q0` holds the end point before it finishes (s).
pub const MOVE_TO_START_HOLD: f64 = 0.5;

/// A minimum-jerk joint motion from the robot's `q` to `q0` (peak speed
/// [`MOVE_TO_START_SPEED`], at least 1 s), tracked by a joint impedance in torque mode (the robot
/// compensates gravity; `limit_rate` on), then held for [`MOVE_TO_START_HOLD`]. Torque mode keeps
/// a late or lost packet from becoming a motion-generator discontinuity (the robot holds the
/// last torque), which a joint position generator under load is not safe from.
fn move_to(
    robot: &Robot,
    state: &RobotState,
    q0: &[f64; 7],
    stop: &AtomicBool,
) -> franka::FrankaResult<()> {
    let from = state.q;
    let dmax = from
        .iter()
        .zip(q0)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let total = (1.875 * dmax / MOVE_TO_START_SPEED).max(1.0);
    let mut first_ms = None;
    robot.control_torques(
        |s, _| {
            let ms = s.time.as_millis();
            let t = ms.saturating_sub(*first_ms.get_or_insert(ms)) as f64 * 1e-3;
            let x = (t / total).clamp(0.0, 1.0);
            let p = x.powi(3) * (10.0 - 15.0 * x + 6.0 * x * x);
            let dp = 30.0 * x * x * (1.0 - x) * (1.0 - x) / total;
            let tau: [f64; 7] = std::array::from_fn(|j| {
                let (q_d, dq_d) = (from[j] + (q0[j] - from[j]) * p, (q0[j] - from[j]) * dp);
                MOVE_TO_START_STIFFNESS[j] * (q_d - s.q[j])
                    + MOVE_TO_START_DAMPING[j] * (dq_d - s.dq[j])
            });
            if t >= total + MOVE_TO_START_HOLD || stop.load(Ordering::Relaxed) {
                motion_finished(Torques::new(tau))
            } else {
                Torques::new(tau)
            }
        },
        true,
        MAX_CUTOFF_FREQUENCY,
    )
}

/// A flag raised by SIGINT (Ctrl-C) and SIGTERM, for [`TeachOptions::stop`]. The handler only
/// stores to the flag (signal-hook's `flag::register`); the callback reads it every cycle.
pub fn stop_on_signals() -> std::io::Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone())?;
    }
    Ok(stop)
}

/// The callback on recorded-like states without a robot, for its allocation test and its
/// timing (`examples/callback_time.rs`). Not API.
#[doc(hidden)]
pub mod bench {
    use super::*;

    /// A sphere 10 mm from the tool at the start, a reference through it, a second sphere that
    /// moves: the constrained path, the QP and `set_obstacle` all run in the measured cycles.
    pub(crate) const NEAR: &str = r#"
name = "near"
duration = 3.0
[robot]
model = "fr3"
[[obstacles]]
shape = "sphere"
center_from_start = [0.0, 0.06, 0.0]
radius = 0.05
[[obstacles]]
shape = "sphere"
center_from_start = [0.3, 0.0, 0.0]
radius = 0.05
velocity = [-0.01, 0.0, 0.0]
[[trajectory.waypoints]]
time = 2.0
offset = [0.0, 0.2, 0.0]
"#;

    pub(crate) const READY: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

    pub(crate) fn callback(law: LawChoice) -> (Callback, rtrb::Consumer<CycleRecord>) {
        let sc = TeachScenario::from_str(NEAR, "near.toml", None).unwrap();
        let a = sc.anchor(&JointVec::<7>::from(READY)).unwrap();
        let law = match law {
            LawChoice::Controller => Law::Controller(Box::new(
                Controller::new(sc.model.clone(), sc.file.controller.clone(), &a.obstacles)
                    .unwrap(),
            )),
            plumbing => Law::plumbing(plumbing, &sc.model).unwrap(),
        };
        let (producer, consumer) = rtrb::RingBuffer::new(RING_CAPACITY);
        let cb = Callback {
            law,
            source: Source::Trajectory(a.trajectory.clone()),
            obstacles: a.obstacles.clone(),
            obstacle_velocities: a
                .obstacle_velocities
                .iter()
                .map(|v| [v.x, v.y, v.z])
                .collect(),
            producer,
            dropped: Arc::new(AtomicU64::new(0)),
            stop: Arc::new(AtomicBool::new(false)),
            duration: 100.0,
            first_ms: None,
            f32_margin: true,
            finished: None,
        };
        (cb, consumer)
    }

    /// States along a motion toward the sphere (the arm's q drifts, q̇ consistent with it);
    /// `tau_J_d` is the last command, as the robot reports it.
    pub(crate) fn states(n: usize) -> Vec<RobotState> {
        (0..n)
            .map(|k| {
                let t = k as f64 * 1e-3;
                let mut s = RobotState {
                    time: franka::Duration::from_millis(1000 + k as u64),
                    ..Default::default()
                };
                for (j, ready) in READY.iter().enumerate() {
                    s.q[j] = ready + 0.05 * (t * (1.0 + j as f64 * 0.3)).sin();
                    s.dq[j] = 0.05 * (1.0 + j as f64 * 0.3) * (t * (1.0 + j as f64 * 0.3)).cos();
                    s.tau_ext_hat_filtered[j] = 0.2 * (j as f64 - 3.0);
                }
                s
            })
            .collect()
    }

    /// Wall time of each of `n` cycles of the controller's callback (ns).
    pub fn cycle_times(n: usize) -> Vec<u32> {
        let (mut cb, mut consumer) = callback(LawChoice::Controller);
        let mut last = [0.0; 7];
        states(n)
            .into_iter()
            .map(|mut s| {
                s.tau_J_d = last;
                let t = Instant::now();
                last = cb.cycle(&s).tau_J;
                let ns = t.elapsed().as_nanos() as u32;
                let _ = consumer.pop();
                ns
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use super::bench::{callback, states};

    /// The callback allocates nothing: 3000 cycles of the controller (constrained, with a
    /// moving obstacle) and of the plumbing laws, under a counting allocator that is shown to
    /// count.
    #[test]
    fn the_callback_allocates_nothing() {
        let live = allocation_counter::measure(|| {
            std::hint::black_box(vec![1u8; 16]);
        });
        assert_eq!(live.count_total, 1, "the counting allocator is not active");
        let st = states(3000);
        for law in [
            LawChoice::Controller,
            LawChoice::JointDamping(2.0),
            LawChoice::ConstantTorque {
                joint: 5,
                torque: 3.0,
                damping: 2.0,
            },
        ] {
            let (mut cb, mut consumer) = callback(law);
            let mut last = [0.0; 7];
            let info = allocation_counter::measure(|| {
                for s in &st {
                    let mut s = *s;
                    s.tau_J_d = last;
                    last = cb.cycle(&s).tau_J;
                }
            });
            assert_eq!(info.count_total, 0, "{law:?}: the callback allocated");
            let mut constrained = 0;
            let mut rows = 0;
            while let Ok(r) = consumer.pop() {
                rows += 1;
                constrained += usize::from(r.step.is_some_and(|s| s.active()));
            }
            assert_eq!(rows, 3000);
            if law == LawChoice::Controller {
                assert!(
                    constrained > 100,
                    "the sphere constrained {constrained} steps only"
                );
            }
        }
    }

    /// The stop flag and the duration end the motion with `motion_finished`, and `limit_rate`
    /// detection flags exactly the steps whose command rises faster than 1000 Nm/s.
    #[test]
    fn stop_duration_and_rate_detection() {
        let (mut cb, mut consumer) = callback(LawChoice::JointDamping(2.0));
        let mut s = RobotState {
            time: franka::Duration::from_millis(5),
            dq: [0.1; 7],
            ..Default::default()
        };
        // −0.2 Nm against tau_J_d = 0: 200 Nm/s, within the limit.
        let t = cb.cycle(&s);
        assert!(!t.motion_finished);
        assert!(!consumer.pop().unwrap().rate_limited);
        // −2 Nm in one period: 2000 Nm/s, limited.
        s.time = franka::Duration::from_millis(6);
        s.dq = [1.0; 7];
        cb.cycle(&s);
        let r = consumer.pop().unwrap();
        assert!(r.rate_limited);
        assert!((r.tau_sent[0] - (-1.0)).abs() < 1e-5, "{:?}", r.tau_sent);
        cb.stop.store(true, Ordering::Relaxed);
        s.time = franka::Duration::from_millis(7);
        assert!(cb.cycle(&s).motion_finished);
        assert_eq!(cb.finished, Some(FinishedBy::Stop));
        let (mut cb, _c) = callback(LawChoice::JointDamping(2.0));
        cb.duration = 0.002;
        for (k, done) in [(10, false), (11, false), (12, true)] {
            s.time = franka::Duration::from_millis(k);
            assert_eq!(cb.cycle(&s).motion_finished, done, "at {k} ms");
        }
        assert_eq!(cb.finished, Some(FinishedBy::Duration));
    }
}
