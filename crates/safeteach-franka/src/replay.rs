//! Record and replay: the taught path as CSV (t, q and the tool pose at 1 kHz), and the
//! reference that plays it back under the same filter: a smooth approach from where the tool
//! stands to the path's first pose, then the path, optionally time-scaled.
//!
//! File format (one header line, then one row per control cycle):
//!
//! ```text
//! t,q1,…,qN,x,y,z,qx,qy,qz,qw
//! ```
//!
//! `t` in s from the start of the motion, `q` in rad, the tool position `x, y, z` in m (base
//! frame) and its orientation as a unit quaternion with the named fields `qx, qy, qz, qw`.

use crate::error::TeachError;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use safeteach::Reference;
use safeteach_dynamics::Vec6;
use safeteach_sim::trajectory::{Trajectory, Waypoint};
use std::io::Write;
use std::path::Path;

/// The header of a taught path with `dof` joints.
pub fn header(dof: usize) -> String {
    let mut c = vec!["t".to_string()];
    c.extend((1..=dof).map(|j| format!("q{j}")));
    c.extend(["x", "y", "z", "qx", "qy", "qz", "qw"].map(String::from));
    c.join(",")
}

/// Writes one row of a taught path.
pub fn write_row<W: Write>(
    w: &mut W,
    t: f64,
    q: &[f64],
    position: &[f64; 3],
    xyzw: &[f64; 4],
) -> std::io::Result<()> {
    write!(w, "{t}")?;
    for x in q.iter().chain(position).chain(xyzw) {
        write!(w, ",{x}")?;
    }
    writeln!(w)
}

/// One sample of a taught path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathSample {
    /// Time (s).
    pub time: f64,
    /// Tool position (m).
    pub position: Vector3<f64>,
    /// Tool orientation.
    pub orientation: UnitQuaternion<f64>,
}

/// A taught path read back.
#[derive(Clone, Debug, PartialEq)]
pub struct TaughtPath {
    /// The samples, times strictly increasing from 0.
    pub samples: Vec<PathSample>,
    /// Number of joint columns in the file.
    pub dof: usize,
}

/// Largest file read (bytes): an hour at 1 kHz of 7 joints is about 600 MB; a taught motion is
/// minutes.
pub const MAX_PATH_BYTES: u64 = 1 << 30;

impl TaughtPath {
    /// Reads a taught path.
    pub fn from_path(path: &Path) -> Result<Self, TeachError> {
        let text =
            safeteach_sim::scenario::read_bounded(path, MAX_PATH_BYTES).map_err(|reason| {
                TeachError::Recording {
                    file: path.display().to_string(),
                    reason,
                }
            })?;
        Self::from_str(&text, &path.display().to_string())
    }

    /// Parses the text of a taught path; `file` names it in errors.
    pub fn from_str(text: &str, file: &str) -> Result<Self, TeachError> {
        let err = |reason: String| TeachError::Recording {
            file: file.into(),
            reason,
        };
        let mut lines = text.lines();
        let head: Vec<&str> = lines
            .next()
            .ok_or_else(|| err("empty file (expected a header)".into()))?
            .split(',')
            .map(str::trim)
            .collect();
        let dof = head
            .iter()
            .filter(|c| c.starts_with('q') && c[1..].parse::<usize>().is_ok())
            .count();
        if head != header(dof).split(',').collect::<Vec<_>>() {
            return Err(err(format!(
                "line 1: the header must be `{}`, got `{}`",
                header(dof),
                head.join(",")
            )));
        }
        let mut samples = Vec::new();
        for (k, line) in lines.enumerate() {
            let n = k + 2;
            if line.trim().is_empty() {
                continue;
            }
            let mut v = Vec::with_capacity(head.len());
            for (c, field) in line.split(',').enumerate() {
                let x: f64 = field.trim().parse().map_err(|_| {
                    err(format!(
                        "line {n}, column `{}`: `{field}` is not a number",
                        head.get(c).unwrap_or(&"(extra)")
                    ))
                })?;
                if !x.is_finite() {
                    return Err(err(format!(
                        "line {n}, column `{}`: {x} is not finite",
                        head.get(c).unwrap_or(&"(extra)")
                    )));
                }
                v.push(x);
            }
            if v.len() != head.len() {
                return Err(err(format!(
                    "line {n}: {} values, the header has {}",
                    v.len(),
                    head.len()
                )));
            }
            let p = 1 + dof;
            let quat = Quaternion::new(v[p + 6], v[p + 3], v[p + 4], v[p + 5]);
            if (quat.norm() - 1.0).abs() > 1e-6 {
                return Err(err(format!(
                    "line {n}: the quaternion (qx, qy, qz, qw) has norm {}, not 1",
                    quat.norm()
                )));
            }
            let time = v[0];
            if let Some(last) = samples.last().map(|s: &PathSample| s.time) {
                if time <= last {
                    return Err(err(format!(
                        "line {n}, column `t`: {time} does not increase (after {last})"
                    )));
                }
            }
            samples.push(PathSample {
                time,
                position: Vector3::new(v[p], v[p + 1], v[p + 2]),
                orientation: UnitQuaternion::new_unchecked(quat),
            });
        }
        let Some(t0) = samples.first().map(|s| s.time) else {
            return Err(err("no samples after the header".into()));
        };
        for s in &mut samples {
            s.time -= t0;
        }
        Ok(Self { samples, dof })
    }

    /// Duration of the path (s).
    pub fn duration(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.time)
    }
}

/// Slowest approach speed to the path's start (m/s and rad/s, as minimum-jerk peak speeds).
pub const APPROACH_SPEED: (f64, f64) = (0.05, 0.25);
/// Shortest approach (s).
pub const MIN_APPROACH: f64 = 1.0;
/// Samples on each side of the current interval over which the replay's twist is the
/// difference quotient (10 at 1 kHz: a central secant over 21 ms).
pub const TWIST_WINDOW: usize = 10;

/// The reference that replays a taught path: a minimum-jerk approach from the tool's start pose
/// to the path's first pose, then the path at `speed` times its taught pace (linear in position,
/// spherical in orientation between samples; the twist is the difference quotient of the samples
/// [`TWIST_WINDOW`] before and after the current interval, times `speed`).
#[derive(Clone, Debug)]
pub struct ReplayReference {
    approach: Trajectory,
    approach_time: f64,
    speed: f64,
    samples: Vec<PathSample>,
}

impl ReplayReference {
    /// The reference from the tool's pose at the start; `speed` > 0 scales time (2: twice as
    /// fast).
    pub fn new(
        path: &TaughtPath,
        start_position: Vector3<f64>,
        start_orientation: UnitQuaternion<f64>,
        speed: f64,
    ) -> Self {
        let first = path.samples[0];
        let distance = (first.position - start_position).norm();
        let angle = first.orientation.angle_to(&start_orientation);
        // A minimum-jerk segment peaks at 1.875 × its mean speed.
        let approach_time = (1.875 * distance / APPROACH_SPEED.0)
            .max(1.875 * angle / APPROACH_SPEED.1)
            .max(MIN_APPROACH);
        let approach = Trajectory::new(vec![
            Waypoint {
                time: 0.0,
                position: start_position,
                orientation: start_orientation,
            },
            Waypoint {
                time: approach_time,
                position: first.position,
                orientation: first.orientation,
            },
        ]);
        Self {
            approach,
            approach_time,
            speed,
            samples: path.samples.clone(),
        }
    }

    /// Time of the approach (s).
    pub fn approach_time(&self) -> f64 {
        self.approach_time
    }

    /// Duration of the whole replay (s).
    pub fn duration(&self) -> f64 {
        self.approach_time + self.samples.last().map_or(0.0, |s| s.time) / self.speed
    }

    /// The reference at time `t` (s). Allocates nothing.
    pub fn at(&self, t: f64) -> Reference {
        if t < self.approach_time || self.samples.len() == 1 {
            return self.approach.at(t);
        }
        let s = (t - self.approach_time) * self.speed;
        let w = &self.samples;
        let last = w.len() - 1;
        if s >= w[last].time {
            return Reference {
                position: w[last].position,
                orientation: w[last].orientation,
                twist: Vec6::zeros(),
            };
        }
        let i = (w.partition_point(|p| p.time <= s) - 1).min(last - 1);
        let (a, b) = (&w[i], &w[i + 1]);
        let dt = b.time - a.time;
        let f = (s - a.time) / dt;
        let rel = (b.orientation * a.orientation.inverse()).scaled_axis();
        // The twist over the samples within TWIST_WINDOW of this interval: a recording's
        // positions carry the measurement's jitter, which a one-sample quotient would divide
        // by 1 ms and the damping would turn into torque chatter.
        let lo = i.saturating_sub(TWIST_WINDOW);
        let hi = (i + 1 + TWIST_WINDOW).min(last);
        let (c, d) = (&w[lo], &w[hi]);
        let span = d.time - c.time;
        let v = (d.position - c.position) * (self.speed / span);
        let omega = (d.orientation * c.orientation.inverse()).scaled_axis() * (self.speed / span);
        Reference {
            position: a.position + (b.position - a.position) * f,
            orientation: UnitQuaternion::from_scaled_axis(rel * f) * a.orientation,
            twist: Vec6::new(v.x, v.y, v.z, omega.x, omega.y, omega.z),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path_text() -> String {
        let mut out = Vec::new();
        writeln!(out, "{}", header(7)).unwrap();
        for k in 0..=1000 {
            let t = 2.0 + k as f64 * 1e-3;
            let q = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.5 * k as f64 * 1e-3));
            let c = q.coords;
            write_row(
                &mut out,
                t,
                &[0.1; 7],
                &[0.3, 0.1 * k as f64 * 1e-3, 0.5],
                &[c.x, c.y, c.z, c.w],
            )
            .unwrap();
        }
        String::from_utf8(out).unwrap()
    }

    /// A recording's jitter (±0.5 mm sample to sample on a 0.1 m/s line) stays out of the
    /// twist: the one-sample quotient would swing by ±1 m/s, the windowed one stays within
    /// 2 · 0.5 mm / 21 ms of the line's speed.
    #[test]
    fn the_twist_of_a_jittery_recording_is_smooth() {
        let mut out = Vec::new();
        writeln!(out, "{}", header(7)).unwrap();
        for k in 0..=1000 {
            let jitter = if k % 2 == 0 { 5e-4 } else { -5e-4 };
            let y = 0.1 * k as f64 * 1e-3 + jitter;
            write_row(
                &mut out,
                k as f64 * 1e-3,
                &[0.1; 7],
                &[0.3, y, 0.5],
                &[0.0, 0.0, 0.0, 1.0],
            )
            .unwrap();
        }
        let p = TaughtPath::from_str(&String::from_utf8(out).unwrap(), "p.csv").unwrap();
        let r = ReplayReference::new(&p, p.samples[0].position, p.samples[0].orientation, 1.0);
        for k in 0..1000usize {
            let t = r.approach_time() + (k as f64 + 0.5) * 1e-3;
            let v = r.at(t).twist[1];
            // 21 ms inside; near the ends the window is clamped at the first and last samples.
            let span = ((k + 11).min(1000) - k.saturating_sub(10)) as f64 * 1e-3;
            assert!((v - 0.1).abs() <= 2.0 * 5e-4 / span + 1e-9, "t {t}: {v}");
        }
    }

    #[test]
    fn a_written_path_reads_back_and_replays() {
        let p = TaughtPath::from_str(&path_text(), "p.csv").unwrap();
        assert_eq!(p.dof, 7);
        assert_eq!(p.samples.len(), 1001);
        assert_eq!(p.samples[0].time, 0.0);
        // 1.0 − 0.0 up to the rounding of 2.0 + 1000e-3 − 2.0.
        assert!((p.duration() - 1.0).abs() < 1e-12);
        let start = Vector3::new(0.3, -0.05, 0.5);
        let r = ReplayReference::new(&p, start, p.samples[0].orientation, 2.0);
        // 5 cm at 0.05 m/s peak: 1.875 s.
        assert!((r.approach_time() - 1.875).abs() < 1e-12);
        assert!((r.duration() - (1.875 + 0.5)).abs() < 1e-9);
        assert_eq!(r.at(0.0).position, start);
        // At twice the pace, path time 0.5 s is replay time approach + 0.25 s.
        let mid = r.at(r.approach_time() + 0.25);
        assert!((mid.position.y - 0.05).abs() < 1e-9, "{}", mid.position.y);
        // The twist: 0.1 m/s along y taught, 0.2 m/s at twice the speed; 0.5 rad/s → 1 rad/s.
        assert!((mid.twist[1] - 0.2).abs() < 1e-6);
        assert!((mid.twist[5] - 1.0).abs() < 1e-6);
        assert_eq!(r.at(100.0).twist, Vec6::zeros());
    }

    #[test]
    fn bad_files_name_line_and_column() {
        let text = path_text();
        let e = TaughtPath::from_str(&text.replacen("qw", "w", 1), "p.csv").unwrap_err();
        assert!(e.to_string().contains("line 1"), "{e}");
        let mut lines: Vec<String> = text.lines().map(String::from).collect();
        lines[3] = lines[3].replacen("0.1", "x", 1);
        let e = TaughtPath::from_str(&lines.join("\n"), "p.csv")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("p.csv") && e.contains("line 4") && e.contains("`q1`"),
            "{e}"
        );
        let mut lines: Vec<String> = text.lines().map(String::from).collect();
        lines.swap(3, 4);
        let e = TaughtPath::from_str(&lines.join("\n"), "p.csv")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 5") && e.contains("does not increase"),
            "{e}"
        );
        let e = TaughtPath::from_str(&header(7), "p.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no samples"), "{e}");
    }
}
