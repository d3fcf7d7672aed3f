//! The writer thread: drains the ring into `log.csv` (and the taught path with `--record`) and
//! keeps what the summary and the figures need. The columns are `simulate`'s (`log.csv`,
//! `docs/log-columns.md`) for seven joints, without the twin's columns and the simulated
//! operator's force, followed by what only the robot has (docs/franka.md, "log.csv"). As in
//! `simulate`, `rho`, `v`, `dist` and `h` are recomputed from each row's `(q, q̇)` with the
//! controller's model ([`Truth`]).

use crate::error::{io_error, TeachError};
use crate::record::CycleRecord;
use crate::replay;
use nalgebra::Vector3;
use safeteach::barrier::shape::{shape_values, signed_distance};
use safeteach::barrier::sphere::barrier_value;
use safeteach::{Obstacle, StepRecord, StepTiming, MAX_OBSTACLES};
use safeteach_dynamics::{forward_kinematics_velocity, Data, JointVec, Model};
use safeteach_sim::run::{Joints, Sample};
use safeteach_sim::truth::{ToolState, MAX_BODIES};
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
    /// The tool state at `(q, q̇)` and time `t`, as `simulate` computes it from its plant
    /// (`safeteach_sim::truth::tool_states`, the tool as the only body): forward kinematics,
    /// then the signed distance, the margin and `h` (31) to each obstacle where it is at `t`.
    pub fn tool_state(&self, data: &mut Data<7>, q: &[f64; 7], qd: &[f64; 7], t: f64) -> ToolState {
        forward_kinematics_velocity(
            &self.model,
            data,
            &JointVec::<7>::from(*q),
            &JointVec::<7>::from(*qd),
        );
        let rho = data.o_t_ee.translation.vector;
        let tv = data.tool_velocity;
        let v = Vector3::new(tv[0], tv[1], tv[2]);
        let mut st = ToolState {
            rho,
            v,
            distance: [0.0; MAX_OBSTACLES],
            margin: [0.0; MAX_OBSTACLES],
            h: [0.0; MAX_OBSTACLES],
            body: [0; MAX_OBSTACLES],
            body_margin: [[0.0; MAX_OBSTACLES]; MAX_BODIES],
        };
        for (i, o) in self.obstacles.iter().take(MAX_OBSTACLES).enumerate() {
            let vo = self
                .velocities
                .get(i)
                .copied()
                .unwrap_or_else(Vector3::zeros);
            let o = o.translated(&(vo * t));
            let rel = v - vo;
            let sd = signed_distance(&o, &rho);
            st.margin[i] = sd.phi;
            st.distance[i] = sd.distance;
            st.body_margin[0][i] = sd.phi;
            st.h[i] = match &o {
                Obstacle::Sphere(sp) => barrier_value(sp, self.a_br, &rho, &rel),
                other => shape_values(other, 0.0, self.a_br, &rho, &rel).0,
            };
        }
        st
    }
}

/// What the writer kept: every logged cycle as `simulate`'s [`Sample`] with its recomputed
/// [`ToolState`], and the robot's own numbers.
#[derive(Clone, Debug, Default)]
pub struct WriterStats {
    /// Rows written.
    pub rows: usize,
    /// The robot's clock at the first row (ms).
    pub first_ms: Option<u64>,
    /// The robot's clock at the last row (ms).
    pub last_ms: Option<u64>,
    /// Times (s) of the steps where `limit_rate` changed the command.
    pub rate_limited: Vec<f64>,
    /// Callback wall times (ns), one per row.
    pub callback_ns: Vec<u32>,
    /// Smallest `control_command_success_rate` seen.
    pub min_success_rate: Option<f64>,
    /// One sample per row: the controller's record (an empty one for the plumbing law), `q`,
    /// `q̇`, the torque with gravity, the nominal torque, and `F̂_ext` in place of the
    /// simulator's true wrench (which a robot does not know).
    pub samples: Vec<Sample>,
    /// The tool state of each row, from its `(q, q̇)`.
    pub tools: Vec<ToolState>,
    /// The reference position `ρ_d` of each row (m).
    pub reference: Vec<[f64; 3]>,
    /// Whether the rows have the controller's records (false: the plumbing law).
    pub controller: bool,
}

/// Writes one number as `simulate`'s log does: `{}`, or `{:e}` below 1e-5 and from 1e16 in
/// magnitude.
fn number<W: Write>(w: &mut W, x: f64) -> std::io::Result<()> {
    let a = x.abs();
    if a == 0.0 || !a.is_finite() || (1e-5..1e16).contains(&a) {
        write!(w, "{x}")
    } else {
        write!(w, "{x:e}")
    }
}

/// Writes `,x` for each number.
fn nums<W: Write>(w: &mut W, xs: &[f64]) -> std::io::Result<()> {
    for x in xs {
        w.write_all(b",")?;
        number(w, *x)?;
    }
    Ok(())
}

fn joints(v: &[f64; 7]) -> Joints {
    std::array::from_fn(|j| if j < 7 { v[j] } else { 0.0 })
}

/// The sample of a cycle.
fn sample(r: &CycleRecord) -> Sample {
    let record = r.step.unwrap_or_else(|| StepRecord::empty(r.time));
    Sample {
        record,
        timing: StepTiming { qp_ns: r.qp_ns },
        q: joints(&r.q),
        qd: joints(&r.dq),
        tau: joints(&r.tau),
        tau_nominal: joints(&r.tau_nominal),
        fext: record.fext_hat,
        step_ns: r.callback_ns,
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
        nums(w, v)?;
    }
    nums(w, tool.rho.as_slice())?;
    nums(w, tool.v.as_slice())?;
    match &r.step {
        Some(s) => {
            for i in 0..obstacles {
                nums(w, &[tool.distance[i], tool.h[i]])?;
                if i < s.obstacles {
                    nums(w, &[s.b_cbf[i]])?;
                    nums(w, s.a_cbf[i].as_slice())?;
                } else {
                    nums(w, &[f64::NAN; 7])?;
                }
            }
            for v in [&s.kd, &s.u, &s.du] {
                nums(w, v.as_slice())?;
            }
            nums(w, s.k_prime.diagonal().as_slice())?;
            nums(w, s.d_prime.diagonal().as_slice())?;
            nums(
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
            nums(w, s.fext_hat.as_slice())?;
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
                nums(w, &[tool.distance[i], tool.h[i]])?;
                nums(w, &[f64::NAN; 7])?;
            }
            for _ in 0..5 {
                nums(w, &nan6)?;
            }
            nums(w, &[f64::NAN; 10])?;
            nums(w, &nan6)?;
            write!(w, ",0,joint_damping,")?;
        }
    }
    write!(w, ",{},{}", r.qp_ns, r.callback_ns)?;
    for v in [&r.tau_command, &r.tau_sent, &r.tau_ext] {
        nums(w, v)?;
    }
    write!(w, ",{}", u8::from(r.rate_limited))?;
    nums(w, &[r.success_rate])?;
    write!(w, ",{}", r.robot_time_ms)?;
    nums(w, &r.reference_position)?;
    writeln!(w)
}

impl WriterStats {
    fn add(&mut self, r: &CycleRecord, tool: ToolState) {
        self.rows += 1;
        self.first_ms.get_or_insert(r.robot_time_ms);
        self.last_ms = Some(r.robot_time_ms);
        if r.rate_limited {
            self.rate_limited.push(r.time);
        }
        self.callback_ns.push(r.callback_ns);
        self.min_success_rate = Some(
            self.min_success_rate
                .map_or(r.success_rate, |m| m.min(r.success_rate)),
        );
        self.controller |= r.step.is_some();
        self.samples.push(sample(r));
        self.tools.push(tool);
        self.reference.push(r.reference_position);
    }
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
        Ok(std::thread::spawn(move || {
            let mut data = Data::new(&truth.model);
            let log_err = io_error(&log_path);
            writeln!(log, "{}", log_columns(obstacles).join(",")).map_err(&log_err)?;
            if let (Some(w), Some(p)) = (record.as_mut(), &record_path) {
                writeln!(w, "{}", replay::header(7)).map_err(io_error(p))?;
            }
            let mut stats = WriterStats::default();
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
                    stats.add(&r, tool);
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
