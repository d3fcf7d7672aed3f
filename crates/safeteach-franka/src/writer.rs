//! The writer thread: drains the ring into `log.csv` (and the taught path with `--record`) and
//! gathers what the summary needs. The columns follow `simulate`'s `log.csv`
//! (`docs/log-columns.md`) for seven joints, without the twin's columns and the simulated
//! operator's force, plus what the robot adds (docs/franka.md, "log.csv").

use crate::error::{io_error, TeachError};
use crate::record::CycleRecord;
use crate::replay;
use safeteach::MAX_OBSTACLES;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The columns of the robot's `log.csv` for `obstacles` obstacles.
pub fn log_columns(obstacles: usize) -> Vec<String> {
    let mut c: Vec<String> = vec!["t".into()];
    let n = |c: &mut Vec<String>, p: &str, k: usize| c.extend((1..=k).map(|j| format!("{p}{j}")));
    for p in ["q", "qd", "tau", "tau_command", "tau_sent"] {
        n(&mut c, p, 7);
    }
    for p in ["rho", "v"] {
        c.extend(["x", "y", "z"].iter().map(|a| format!("{p}_{a}")));
    }
    for i in 0..obstacles {
        let sfx = if obstacles > 1 {
            format!("_{i}")
        } else {
            String::new()
        };
        for name in ["dist", "h", "b_cbf"] {
            c.push(format!("{name}{sfx}"));
        }
        c.extend((1..=6).map(|j| format!("a_cbf{j}{sfx}")));
    }
    for p in ["kd", "u", "du", "k", "d"] {
        n(&mut c, p, 6);
    }
    for name in [
        "stiffness_share",
        "tank_energy",
        "p_d",
        "p_k",
        "p_u",
        "p_limits",
        "alpha",
        "lyapunov_v",
        "lyapunov_h",
    ] {
        c.push(name.into());
    }
    n(&mut c, "tau_ext", 7);
    n(&mut c, "fext_hat", 6);
    for name in [
        "active",
        "status",
        "flags",
        "qp_time_ns",
        "step_time_ns",
        "rate_limited",
        "success_rate",
        "robot_time_ms",
    ] {
        c.push(name.into());
    }
    c
}

/// What the writer saw.
#[derive(Clone, Debug, Default)]
pub struct WriterStats {
    /// Rows written.
    pub rows: usize,
    /// The robot's clock at the first and the last row (ms).
    pub first_ms: Option<u64>,
    /// The robot's clock at the last row (ms).
    pub last_ms: Option<u64>,
    /// Steps where `limit_rate` changed the command, and their times (s).
    pub rate_limited: Vec<f64>,
    /// Callback wall times (ns), one per row.
    pub callback_ns: Vec<u32>,
    /// Smallest margin to an obstacle (m) and its time (s).
    pub min_margin: Option<(f64, f64)>,
    /// Steps where the constraint changed the command.
    pub active_steps: usize,
    /// Intervals (s) in which it did.
    pub active_intervals: Vec<(f64, f64)>,
    /// Steps by status name.
    pub statuses: std::collections::BTreeMap<String, usize>,
    /// Smallest tank energy (J).
    pub min_tank: Option<f64>,
    /// Smallest `control_command_success_rate` seen.
    pub min_success_rate: Option<f64>,
}

/// Writes `,x` for each number.
fn nums<W: Write>(w: &mut W, xs: &[f64]) -> std::io::Result<()> {
    for x in xs {
        write!(w, ",{x}")?;
    }
    Ok(())
}

fn write_row<W: Write>(w: &mut W, r: &CycleRecord, obstacles: usize) -> std::io::Result<()> {
    let nan6 = [f64::NAN; 6];
    write!(w, "{}", r.time)?;
    for v in [&r.q, &r.dq, &r.tau, &r.tau_command, &r.tau_sent] {
        nums(w, v)?;
    }
    nums(w, &r.tool_position)?;
    match &r.step {
        Some(s) => {
            nums(w, &s.xid.as_slice()[..3])?;
            for i in 0..obstacles {
                if i < s.obstacles {
                    nums(w, &[s.distance[i], s.h[i], s.b_cbf[i]])?;
                    nums(w, s.a_cbf[i].as_slice())?;
                } else {
                    nums(w, &[f64::NAN; 9])?;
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
                    s.alpha,
                    s.lyapunov_v,
                    s.lyapunov_h,
                ],
            )?;
            nums(w, &r.tau_ext)?;
            nums(w, s.fext_hat.as_slice())?;
            write!(
                w,
                ",{},{},{}",
                u8::from(s.active()),
                s.status.as_str(),
                s.flags
            )?;
            write!(w, ",{}", r.qp_ns)?;
        }
        None => {
            nums(w, &[f64::NAN; 3])?;
            for _ in 0..obstacles {
                nums(w, &[f64::NAN; 9])?;
            }
            for _ in 0..5 {
                nums(w, &nan6)?;
            }
            nums(w, &[f64::NAN; 9])?;
            nums(w, &r.tau_ext)?;
            nums(w, &nan6)?;
            write!(w, ",0,joint_damping,,0")?;
        }
    }
    writeln!(
        w,
        ",{},{},{},{}",
        r.callback_ns,
        u8::from(r.rate_limited),
        r.success_rate,
        r.robot_time_ms
    )
}

impl WriterStats {
    fn add(&mut self, r: &CycleRecord) {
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
        let Some(s) = &r.step else {
            *self.statuses.entry("joint_damping".into()).or_default() += 1;
            return;
        };
        *self.statuses.entry(s.status.as_str().into()).or_default() += 1;
        let m = s.min_margin();
        if m.is_finite() && self.min_margin.is_none_or(|(best, _)| m < best) {
            self.min_margin = Some((m, r.time));
        }
        self.min_tank = Some(
            self.min_tank
                .map_or(s.tank_energy, |t| t.min(s.tank_energy)),
        );
        if s.active() {
            self.active_steps += 1;
            match self.active_intervals.last_mut() {
                Some((_, end)) if r.time - *end < 1.5e-3 => *end = r.time,
                _ => self.active_intervals.push((r.time, r.time)),
            }
        }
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
        Ok(std::thread::spawn(move || {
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
                    write_row(&mut log, &r, obstacles).map_err(&log_err)?;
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
                    stats.add(&r);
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
