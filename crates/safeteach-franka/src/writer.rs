//! The writer thread: drains the ring into `log.csv` (and the taught path with `--record`) and
//! keeps what the summary and the figures need ([`WriterStats`]). The columns are `simulate`'s
//! (`log.csv`, `docs/log-columns.md`) for seven joints, without the twin's columns and the
//! simulated operator's force, followed by what only the robot has (docs/franka.md, "log.csv").
//! As in `simulate`, `rho`, `v`, `dist` and `h` are recomputed from each row's `(q, q̇)` with
//! the controller's model ([`Truth`]).

use crate::error::{io_error, TeachError};
use crate::record::CycleRecord;
use crate::replay;
use nalgebra::Vector3;
use safeteach::{Obstacle, StepRecord, MAX_OBSTACLES};
use safeteach_dynamics::{Data, JointVec, Model};
use safeteach_sim::limits::{LimitSpec, LimitsBuilder};
use safeteach_sim::log::{number, numbers};
use safeteach_sim::summary::RecordStats;
use safeteach_sim::truth::{body_states, ToolState, TruthBuilder};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The columns of `simulate`'s `log.csv` that a robot has no value for: the unguided twin's
/// (`tau_un*`, `rho_un_*`) and the simulated operator's true wrench (`fext1`…`fext6`).
fn twin_or_operator(c: &str) -> bool {
    c.starts_with("tau_un")
        || c.starts_with("rho_un_")
        || c.strip_prefix("fext")
            .is_some_and(|r| r.parse::<u8>().is_ok())
}

/// The columns only the robot has, appended after `simulate`'s.
pub fn robot_columns() -> Vec<String> {
    let mut c = Vec::new();
    for p in ["tau_command", "tau_sent", "tau_ext"] {
        c.extend((1..=7).map(|j| format!("{p}{j}")));
    }
    c.extend(
        [
            "rate_limited",
            "success_rate",
            "robot_time_ms",
            "rho_d_x",
            "rho_d_y",
            "rho_d_z",
        ]
        .map(String::from),
    );
    c
}

/// The columns of the robot's `log.csv` for `obstacles` obstacles: `simulate`'s for seven
/// joints ([`safeteach_sim::log::log_columns`]) without the twin's and the operator's, then
/// [`robot_columns`].
pub fn log_columns(obstacles: usize) -> Vec<String> {
    let mut c: Vec<String> = safeteach_sim::log::log_columns(7, obstacles)
        .into_iter()
        .filter(|c| !twin_or_operator(c))
        .collect();
    c.extend(robot_columns());
    c
}

/// What the ground truth is recomputed with: the controller's model, the obstacles as anchored
/// at the start with their velocities, and `a_br`.
#[derive(Clone, Debug)]
pub struct Truth {
    /// The controller's model of the arm.
    pub model: Model<7>,
    /// The obstacles at t = 0.
    pub obstacles: Vec<Obstacle>,
    /// Their velocities (m/s).
    pub velocities: Vec<Vector3<f64>>,
    /// `a_br` of (31).
    pub a_br: f64,
}

impl Truth {
    /// The tool state at `(q, q̇)` and time `t`, by `simulate`'s own computation
    /// ([`body_states`], the tool as the only body) to each obstacle where it is at `t`.
    pub fn tool_state(&self, data: &mut Data<7>, q: &[f64; 7], qd: &[f64; 7], t: f64) -> ToolState {
        body_states(
            &self.model,
            data,
            (&JointVec::<7>::from(*q), &JointVec::<7>::from(*qd)),
            &[],
            self.obstacles.len(),
            |i| {
                let vo = self
                    .velocities
                    .get(i)
                    .copied()
                    .unwrap_or_else(Vector3::zeros);
                (self.obstacles[i].translated(&(vo * t)), vo)
            },
            self.a_br,
        )
    }
}

/// Rows of a [`Chunked`] store per chunk: each chunk is allocated once at this capacity and
/// never grows, so a store holds at most one partly filled chunk beyond its rows.
pub const CHUNK: usize = 1 << 13;

/// A growing sequence kept as fixed chunks of [`CHUNK`] elements instead of one `Vec` (whose
/// doubling would hold up to twice the memory of its elements, and copy them on each growth).
#[derive(Clone, Debug)]
pub struct Chunked<T> {
    chunks: Vec<Vec<T>>,
    len: usize,
}

impl<T> Default for Chunked<T> {
    fn default() -> Self {
        Self {
            chunks: Vec::new(),
            len: 0,
        }
    }
}

impl<T: Copy> Chunked<T> {
    /// Appends `x`.
    pub fn push(&mut self, x: T) {
        match self.chunks.last_mut() {
            Some(c) if c.len() < CHUNK => c.push(x),
            _ => {
                let mut c = Vec::with_capacity(CHUNK);
                c.push(x);
                self.chunks.push(c);
            }
        }
        self.len += 1;
    }

    /// Elements pushed.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether none was pushed.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Element `i` (panics past the end).
    pub fn get(&self, i: usize) -> T {
        self.chunks[i / CHUNK][i % CHUNK]
    }

    /// The elements in order.
    pub fn iter(&self) -> impl Iterator<Item = &T> + '_ {
        self.chunks.iter().flatten()
    }

    /// Bytes of heap the store holds: its chunks' capacities and the list of chunks.
    pub fn heap_bytes(&self) -> usize {
        self.chunks
            .iter()
            .map(|c| c.capacity() * std::mem::size_of::<T>())
            .sum::<usize>()
            + self.chunks.capacity() * std::mem::size_of::<Vec<T>>()
    }
}

/// What Figs. 2–5 draw of one cycle (the tool's `ρ` and `h` are in [`FigureSeries`]): the
/// translational parts of `F̂_ext` and of `K'`'s diagonal (the only ones Fig. 4 draws), the
/// torques of Fig. 5 and the reference `ρ_d` (Fig. 2's dashed path) as `f32`, which is far
/// below a pixel (relative 6·10⁻⁸); the time and the tool's position as `f64`, so that the
/// closest approach and the minimum of `h` that the figures print are the full-precision ones.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FigureRow {
    /// Time (s).
    pub t: f64,
    /// Tool position `ρ` (m), recomputed from `q`.
    pub rho: [f64; 3],
    /// Reference position `ρ_d` (m).
    pub rho_d: [f32; 3],
    /// `F̂_ext` x, y, z (N).
    pub fext: [f32; 3],
    /// `K'` x, y, z (N/m).
    pub k: [f32; 3],
    /// Torque with gravity (Nm).
    pub tau: [f32; 7],
    /// Nominal torque (Nm).
    pub tau_nominal: [f32; 7],
}

/// Every cycle's [`FigureRow`] and `h` to each obstacle (`f64`), in [`Chunked`] stores.
#[derive(Clone, Debug, Default)]
pub struct FigureSeries {
    /// Obstacles with an `h` per cycle.
    pub obstacles: usize,
    /// One row per cycle.
    pub rows: Chunked<FigureRow>,
    /// `h[cycle * obstacles + i]` (m/s).
    pub h: Chunked<f64>,
}

impl FigureSeries {
    /// `h` of cycle `k` to obstacle `i`.
    pub fn h(&self, k: usize, i: usize) -> f64 {
        self.h.get(k * self.obstacles + i)
    }
}

/// Most times of rate-limited steps that the writer keeps (the summary lists the first 20).
pub const RATE_LIMITED_TIMES: usize = 20;

/// What the writer keeps of the cycles: a bounded amount per cycle, not the cycles.
///
/// Every number of `summary.json` is computed from every cycle as it arrives, by `simulate`'s
/// own accumulators: the ground truth of the safety verdict (minima, first intrusion, first
/// non-finite value, first fault) by [`TruthBuilder`] from each cycle's recomputed
/// [`ToolState`], the per-record statistics (active steps and intervals, `K'`/`D'` range,
/// tank minimum, `max |τ|`, `max |τ̇|`, flags, statuses, the passivity verdict) by
/// [`RecordStats`]; their state does not grow with the run (except one entry per active
/// interval). What does grow, per cycle: the QP's and the callback's wall times (`u32` each,
/// for exact nearest-rank percentiles) and what the figures draw ([`FigureSeries`]:
/// [`FigureRow`] and one `f64` `h` per obstacle), all in [`Chunked`] stores:
/// [`WriterStats::BYTES_PER_CYCLE`] plus 8 bytes per obstacle, about 8.6 MB per minute of
/// 1 kHz cycles with one obstacle (the full [`safeteach_sim::run::Sample`] and [`ToolState`]
/// kept before were about 3.1 kB a cycle, 186 MB a minute).
#[derive(Clone, Debug)]
pub struct WriterStats {
    /// Rows written.
    pub rows: usize,
    /// The robot's clock at the first row (ms).
    pub first_ms: Option<u64>,
    /// The robot's clock at the last row (ms).
    pub last_ms: Option<u64>,
    /// Steps where `limit_rate` changed the command.
    pub rate_limited_steps: usize,
    /// The first [`RATE_LIMITED_TIMES`] of their times (s).
    pub rate_limited_times: Vec<f64>,
    /// Smallest `control_command_success_rate` seen.
    pub min_success_rate: Option<f64>,
    /// Whether the rows have the controller's records (false: the plumbing law).
    pub controller: bool,
    /// The time of the last row (s).
    pub last_time: Option<f64>,
    /// The statistics of the controller's records (an empty one for the plumbing law).
    pub records: RecordStats,
    /// The ground truth of the safety verdict so far (the tool as the only body).
    pub truth: TruthBuilder,
    /// The measured joints and the commands against the model's joint limits.
    pub limits: LimitsBuilder,
    /// The QP's wall time of each row (ns).
    pub qp_ns: Chunked<u32>,
    /// The callback's wall time of each row (ns).
    pub callback_ns: Chunked<u32>,
    /// What the figures draw.
    pub figures: FigureSeries,
}

impl WriterStats {
    /// Bytes the writer keeps per cycle besides `h` (8 per obstacle): a [`FigureRow`] and two
    /// wall times.
    pub const BYTES_PER_CYCLE: usize =
        std::mem::size_of::<FigureRow>() + 2 * std::mem::size_of::<u32>();

    /// Nothing yet, for `obstacles` (the first [`MAX_OBSTACLES`] count), control period `dt`
    /// (s), the tank's lower bound `delta` (J) and the joint limits `limits`.
    pub fn new(obstacles: &[Obstacle], dt: f64, delta: f64, limits: LimitSpec) -> Self {
        Self {
            rows: 0,
            first_ms: None,
            last_ms: None,
            rate_limited_steps: 0,
            rate_limited_times: Vec::new(),
            min_success_rate: None,
            controller: false,
            last_time: None,
            records: RecordStats::new(dt, delta),
            truth: TruthBuilder::new(obstacles, &["tool".to_string()]),
            limits: LimitsBuilder::new(limits),
            qp_ns: Chunked::default(),
            callback_ns: Chunked::default(),
            figures: FigureSeries {
                obstacles: obstacles.len().min(MAX_OBSTACLES),
                ..FigureSeries::default()
            },
        }
    }

    /// Bytes of heap the per-cycle stores hold (what grows with the run).
    pub fn heap_bytes(&self) -> usize {
        self.qp_ns.heap_bytes()
            + self.callback_ns.heap_bytes()
            + self.figures.rows.heap_bytes()
            + self.figures.h.heap_bytes()
    }

    /// Takes in one cycle with its recomputed tool state.
    pub fn add(&mut self, r: &CycleRecord, tool: &ToolState) {
        self.rows += 1;
        self.first_ms.get_or_insert(r.robot_time_ms);
        self.last_ms = Some(r.robot_time_ms);
        if r.rate_limited {
            self.rate_limited_steps += 1;
            if self.rate_limited_times.len() < RATE_LIMITED_TIMES {
                self.rate_limited_times.push(r.time);
            }
        }
        self.min_success_rate = Some(
            self.min_success_rate
                .map_or(r.success_rate, |m| m.min(r.success_rate)),
        );
        self.controller |= r.step.is_some();
        let empty;
        let record = match &r.step {
            Some(s) => s,
            None => {
                empty = StepRecord::empty(r.time);
                &empty
            }
        };
        self.last_time = Some(record.time);
        self.records.push(record, &r.tau);
        self.truth
            .push(Some(tool), record.time, &r.tau, record.status);
        self.limits
            .push(record.time, &r.q, &r.dq, &r.tau, record.max_torque_rate);
        self.qp_ns.push(r.qp_ns);
        self.callback_ns.push(r.callback_ns);
        let f32s = |v: &[f64]| -> [f32; 3] { std::array::from_fn(|i| v[i] as f32) };
        let f7 = |v: &[f64; 7]| -> [f32; 7] { v.map(|x| x as f32) };
        self.figures.rows.push(FigureRow {
            t: record.time,
            rho: [tool.rho.x, tool.rho.y, tool.rho.z],
            rho_d: f32s(&r.reference_position),
            fext: f32s(record.fext_hat.as_slice()),
            k: std::array::from_fn(|i| record.k_prime[(i, i)] as f32),
            tau: f7(&r.tau),
            tau_nominal: f7(&r.tau_nominal),
        });
        for i in 0..self.figures.obstacles {
            self.figures.h.push(tool.h[i]);
        }
    }
}

fn write_row<W: Write>(
    w: &mut W,
    r: &CycleRecord,
    tool: &ToolState,
    obstacles: usize,
) -> std::io::Result<()> {
    let nan6 = [f64::NAN; 6];
    number(w, r.time)?;
    for v in [&r.q, &r.dq, &r.tau, &r.tau_nominal] {
        numbers(w, v)?;
    }
    numbers(w, tool.rho.as_slice())?;
    numbers(w, tool.v.as_slice())?;
    match &r.step {
        Some(s) => {
            for i in 0..obstacles {
                numbers(w, &[tool.distance[i], tool.h[i]])?;
                if i < s.obstacles {
                    numbers(w, &[s.b_cbf[i]])?;
                    numbers(w, s.a_cbf[i].as_slice())?;
                } else {
                    numbers(w, &[f64::NAN; 7])?;
                }
            }
            for v in [&s.kd, &s.u, &s.du] {
                numbers(w, v.as_slice())?;
            }
            numbers(w, s.k_prime.diagonal().as_slice())?;
            numbers(w, s.d_prime.diagonal().as_slice())?;
            numbers(
                w,
                &[
                    s.stiffness_share,
                    s.tank_energy,
                    s.p_d,
                    s.p_k,
                    s.p_u,
                    s.p_limits,
                    s.p_nullspace,
                    s.alpha,
                    s.lyapunov_v,
                    s.lyapunov_h,
                ],
            )?;
            numbers(w, s.fext_hat.as_slice())?;
            write!(
                w,
                ",{},{},{}",
                u8::from(s.active()),
                s.status.as_str(),
                s.flags
            )?;
        }
        None => {
            for i in 0..obstacles {
                numbers(w, &[tool.distance[i], tool.h[i]])?;
                numbers(w, &[f64::NAN; 7])?;
            }
            for _ in 0..5 {
                numbers(w, &nan6)?;
            }
            numbers(w, &[f64::NAN; 10])?;
            numbers(w, &nan6)?;
            write!(w, ",0,joint_damping,")?;
        }
    }
    write!(w, ",{},{}", r.qp_ns, r.callback_ns)?;
    for v in [&r.tau_command, &r.tau_sent, &r.tau_ext] {
        numbers(w, v)?;
    }
    write!(w, ",{}", u8::from(r.rate_limited))?;
    numbers(w, &[r.success_rate])?;
    write!(w, ",{}", r.robot_time_ms)?;
    numbers(w, &r.reference_position)?;
    writeln!(w)
}

/// The writer: where it writes and how many obstacle columns the log has.
pub struct Writer {
    /// `log.csv`.
    pub log: PathBuf,
    /// The taught path (`--record`).
    pub record: Option<PathBuf>,
    /// Obstacles in the log's columns.
    pub obstacles: usize,
    /// What `rho`, `v`, `dist` and `h` are recomputed with.
    pub truth: Truth,
    /// The control period (s).
    pub dt: f64,
    /// The tank's lower bound `δ` (J), for the passivity verdict.
    pub tank_lower_bound: f64,
    /// The controller's torque-rate limit (Nm/s), for the limits verdict.
    pub torque_rate_limit: f64,
}

impl Writer {
    /// Creates the files (so that an unwritable path fails before the motion starts) and
    /// returns the thread's body: it drains `ring` until the producer is gone and the ring is
    /// empty, flushing every 100 ms of idle time.
    pub fn start(
        self,
        mut ring: rtrb::Consumer<CycleRecord>,
    ) -> Result<std::thread::JoinHandle<Result<WriterStats, TeachError>>, TeachError> {
        let open = |p: &Path| {
            File::create(p)
                .map(|f| BufWriter::with_capacity(1 << 20, f))
                .map_err(io_error(p))
        };
        let mut log = open(&self.log)?;
        let mut record = self.record.as_deref().map(open).transpose()?;
        let obstacles = self.obstacles.min(MAX_OBSTACLES);
        let log_path = self.log.clone();
        let record_path = self.record.clone();
        let truth = self.truth;
        let mut stats = WriterStats::new(
            &truth.obstacles,
            self.dt,
            self.tank_lower_bound,
            LimitSpec::new(truth.model.limits(), self.torque_rate_limit),
        );
        Ok(std::thread::spawn(move || {
            let mut data = Data::new(&truth.model);
            let log_err = io_error(&log_path);
            writeln!(log, "{}", log_columns(obstacles).join(",")).map_err(&log_err)?;
            if let (Some(w), Some(p)) = (record.as_mut(), &record_path) {
                writeln!(w, "{}", replay::header(7)).map_err(io_error(p))?;
            }
            loop {
                let mut drained = false;
                while let Ok(r) = ring.pop() {
                    drained = true;
                    let tool = truth.tool_state(&mut data, &r.q, &r.dq, r.time);
                    write_row(&mut log, &r, &tool, obstacles).map_err(&log_err)?;
                    if let (Some(w), Some(p)) = (record.as_mut(), &record_path) {
                        replay::write_row(
                            w,
                            r.time,
                            &r.q,
                            &r.tool_position,
                            &r.tool_orientation_xyzw,
                        )
                        .map_err(io_error(p))?;
                    }
                    stats.add(&r, &tool);
                }
                if ring.is_abandoned() && ring.is_empty() {
                    break;
                }
                if !drained {
                    log.flush().map_err(&log_err)?;
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
            log.flush().map_err(&log_err)?;
            if let (Some(w), Some(p)) = (record.as_mut(), &record_path) {
                w.flush().map_err(io_error(p))?;
            }
            Ok(stats)
        }))
    }
}

/// The joint positions `q1…q7` of every row of a robot `log.csv` (for checks that recompute
/// the tool's path from the measured `q`). `Err` names the line that does not parse.
pub fn read_logged_q(log: &Path) -> Result<Vec<[f64; 7]>, String> {
    let text = std::fs::read_to_string(log).map_err(|e| format!("{}: {e}", log.display()))?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let q1 = head
        .iter()
        .position(|c| *c == "q1")
        .ok_or_else(|| format!("{}: no column q1", log.display()))?;
    lines
        .enumerate()
        .map(|(k, l)| {
            let v: Vec<f64> = l
                .split(',')
                .skip(q1)
                .take(7)
                .map(|x| {
                    x.parse()
                        .map_err(|_| format!("{}: line {}: `{x}`", log.display(), k + 2))
                })
                .collect::<Result<_, _>>()?;
            v.try_into()
                .map_err(|_| format!("{}: line {}: fewer than 7 joints", log.display(), k + 2))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::{log_columns, robot_columns};

    /// The robot's columns are `simulate`'s for seven joints, in their order, less the twin's
    /// and the operator's, then the robot's; several obstacles get `simulate`'s suffixes.
    #[test]
    fn columns_are_simulates_without_the_twin() {
        for m in [0, 1, 3] {
            let sim = safeteach_sim::log::log_columns(7, m);
            let ours = log_columns(m);
            let absent: Vec<&String> = sim.iter().filter(|c| !ours.contains(c)).collect();
            let mut want: Vec<String> = (1..=7).map(|j| format!("tau_un{j}")).collect();
            want.extend(["rho_un_x", "rho_un_y", "rho_un_z"].map(String::from));
            want.extend((1..=6).map(|j| format!("fext{j}")));
            let mut absent: Vec<String> = absent.into_iter().cloned().collect();
            absent.sort();
            want.sort();
            assert_eq!(absent, want, "{m} obstacles");
            let kept: Vec<&String> = sim.iter().filter(|c| ours.contains(c)).collect();
            assert_eq!(
                ours[..kept.len()].iter().collect::<Vec<_>>(),
                kept,
                "{m} obstacles: order"
            );
            assert_eq!(ours[kept.len()..], robot_columns()[..]);
            assert!(ours.contains(&"fext_hat1".to_string()) && ours.contains(&"p_ns".to_string()));
        }
    }
}
