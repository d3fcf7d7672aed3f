//! `runs.csv`: one row per run (draw and form), written by a sweep or a shard and read back by
//! `safeteach sweep merge` ([`read_rows`]). Every number is written in Rust's shortest
//! round-trip form (`nan`, `inf`, `-inf` for the non-finite ones), so that reading a row back
//! gives the same bits, and the merge of shards computes from exactly the values of the single
//! run. Only `wall_s` is rounded (to 0.1 ms; it is a wall-clock time).

use super::statuses::{status_bits, status_names};
use super::{RunRow, RunRowCore, SweepError, SweepResult};
use safeteach::{DynamicsForm, StepFlags};
use std::io::{BufWriter, Write};
use std::path::Path;

/// The columns of `runs.csv` before the drawn parameters.
pub const FIXED_COLUMNS: [&str; 21] = [
    "index",
    "seed",
    "form",
    "violation",
    "min_margin_m",
    "min_margin_time_s",
    "min_h",
    "active_time_s",
    "min_tank_energy_j",
    "max_abs_tau_nm",
    "max_effort_ratio",
    "max_abs_tau_rate_nm_s",
    "effort_limit_steps",
    "plant_failure_step",
    "non_finite_command",
    "statuses",
    "flags",
    "wall_s",
    "min_joint_margin_rad",
    "max_joint_speed_ratio",
    "passive",
];

/// A line of `runs.csv` that cannot be read back.
#[derive(Debug, thiserror::Error)]
#[error("{file}: line {line}, column `{column}`: {reason}")]
pub struct RowError {
    /// The file.
    pub file: String,
    /// Line number (1-based; the header is line 1).
    pub line: usize,
    /// Column name.
    pub column: String,
    /// Why.
    pub reason: String,
}

impl SweepResult {
    /// `runs.csv`: one row per run and form.
    pub fn write_csv(&self, path: &Path) -> Result<(), SweepError> {
        let werr = |e: std::io::Error| SweepError::Write {
            path: path.to_path_buf(),
            reason: e.to_string(),
        };
        let f = std::fs::File::create(path).map_err(werr)?;
        let mut w = BufWriter::new(f);
        let header = header(&self.parameter_names);
        writeln!(w, "{}", header.join(",")).map_err(werr)?;
        for r in &self.rows {
            let mut cols = vec![
                r.index.to_string(),
                r.seed.to_string(),
                r.form.as_str().to_string(),
                u8::from(r.violation).to_string(),
                num(r.min_margin),
                num(r.min_margin_time),
                num(r.min_h),
                num(r.active_time),
                num(r.min_tank_energy),
                num(r.max_tau),
                num(r.max_effort_ratio),
                num(r.max_torque_rate),
                r.effort_limit_steps.to_string(),
                r.plant_failure.map_or(String::new(), |k| k.to_string()),
                u8::from(r.non_finite_command).to_string(),
                status_names(r.statuses),
                r.flags.to_string(),
                format!("{:.4}", r.wall_s),
                num(r.min_joint_margin),
                num(r.max_speed_ratio),
                u8::from(r.passive).to_string(),
            ];
            cols.extend(r.params.iter().map(|x| num(*x)));
            writeln!(w, "{}", cols.join(",")).map_err(werr)?;
        }
        w.flush().map_err(werr)
    }
}

fn header(parameter_names: &[String]) -> Vec<String> {
    FIXED_COLUMNS
        .iter()
        .map(|c| c.to_string())
        .chain(parameter_names.iter().cloned())
        .collect()
}

/// A number as `runs.csv` writes it: Rust's shortest round-trip form, `nan`, `inf`, `-inf`.
pub(crate) fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else if x.is_nan() {
        "nan".into()
    } else if x > 0.0 {
        "inf".into()
    } else {
        "-inf".into()
    }
}

/// Reads the rows of a `runs.csv` written by [`SweepResult::write_csv`] whose drawn parameters
/// are `parameter_names` (the header must be exactly the one written for them). `file` names the
/// file in errors.
pub fn read_rows(
    text: &str,
    file: &str,
    parameter_names: &[String],
) -> Result<Vec<RunRow>, RowError> {
    let expected = header(parameter_names);
    let mut lines = text.lines();
    let got = lines.next().unwrap_or("");
    if got != expected.join(",") {
        return Err(RowError {
            file: file.into(),
            line: 1,
            column: "header".into(),
            reason: format!(
                "expected `{}`, found `{got}` (written by another version or another scenario?)",
                expected.join(",")
            ),
        });
    }
    lines
        .enumerate()
        .filter(|(_, l)| !l.is_empty())
        .map(|(k, l)| read_row(l, &expected, file, k + 2))
        .collect()
}

/// One cell, parsed, with an error naming the line and column.
struct Cells<'a> {
    cells: Vec<&'a str>,
    names: &'a [String],
    file: &'a str,
    line: usize,
}

impl Cells<'_> {
    fn err(&self, k: usize, reason: String) -> RowError {
        RowError {
            file: self.file.into(),
            line: self.line,
            column: self.names[k].clone(),
            reason,
        }
    }

    fn get<T: std::str::FromStr>(&self, k: usize) -> Result<T, RowError>
    where
        T::Err: std::fmt::Display,
    {
        self.cells[k]
            .parse()
            .map_err(|e: T::Err| self.err(k, format!("`{}`: {e}", self.cells[k])))
    }

    fn flag(&self, k: usize) -> Result<bool, RowError> {
        match self.cells[k] {
            "0" => Ok(false),
            "1" => Ok(true),
            v => Err(self.err(k, format!("`{v}`: expected 0 or 1"))),
        }
    }
}

fn read_row(line: &str, names: &[String], file: &str, n: usize) -> Result<RunRow, RowError> {
    let c = Cells {
        cells: line.split(',').collect(),
        names,
        file,
        line: n,
    };
    if c.cells.len() != names.len() {
        return Err(RowError {
            file: file.into(),
            line: n,
            column: "*".into(),
            reason: format!("{} columns, expected {}", c.cells.len(), names.len()),
        });
    }
    let plant_failure = match c.cells[13] {
        "" => None,
        _ => Some(c.get::<usize>(13)?),
    };
    let statuses = status_bits(c.cells[15])
        .ok_or_else(|| c.err(15, format!("`{}`: unknown status", c.cells[15])))?;
    let measured = RunRowCore {
        violation: c.flag(3)?,
        min_margin: c.get(4)?,
        min_margin_time: c.get(5)?,
        min_h: c.get(6)?,
        active_time: c.get(7)?,
        min_tank_energy: c.get(8)?,
        max_tau: c.get(9)?,
        max_effort_ratio: c.get(10)?,
        max_torque_rate: c.get(11)?,
        effort_limit_steps: c.get(12)?,
        plant_failure,
        non_finite_command: c.flag(14)?,
        statuses,
        flags: c.get::<StepFlags>(16)?,
        wall_s: c.get(17)?,
        min_joint_margin: c.get(18)?,
        max_speed_ratio: c.get(19)?,
        passive: c.flag(20)?,
    };
    Ok(RunRow {
        index: c.get(0)?,
        seed: c.get(1)?,
        form: c.get::<DynamicsForm>(2)?,
        params: (FIXED_COLUMNS.len()..names.len())
            .map(|k| c.get(k))
            .collect::<Result<_, _>>()?,
        measured,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;
    use crate::sweep::SweepOptions;

    /// Rows with values that a shortened or rounded format would change, and non-finite ones.
    #[test]
    fn rows_read_back_bit_for_bit() {
        let file = Scenario::egg().unwrap().file;
        let names = crate::sweep::spec_of(&file, "egg")
            .unwrap()
            .parameter_names(&file);
        let values = [
            0.1 + 0.2,
            -0.0,
            1e-300,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        let row = |index: usize, form: DynamicsForm, k: usize| {
            let x = |j: usize| values[(k + j) % values.len()];
            RunRow {
                index,
                seed: u64::MAX - index as u64,
                form,
                params: (0..names.len()).map(x).collect(),
                measured: RunRowCore {
                    min_h: x(0),
                    min_margin: x(1),
                    min_margin_time: x(2),
                    active_time: x(3),
                    min_tank_energy: x(4),
                    max_tau: x(5),
                    max_effort_ratio: x(6),
                    max_torque_rate: 1.0 / 3.0,
                    effort_limit_steps: k,
                    statuses: (1 << k) | 1,
                    flags: safeteach::StepFlag::ALL.into_iter().take(k).collect(),
                    non_finite_command: k % 2 == 1,
                    plant_failure: k.is_multiple_of(2).then_some(k * 1000),
                    violation: k.is_multiple_of(3),
                    wall_s: 0.25,
                    min_joint_margin: x(3) - 0.5,
                    max_speed_ratio: x(5),
                    passive: k.is_multiple_of(2),
                },
            }
        };
        let rows: Vec<RunRow> = (0..4)
            .map(|k| row(k / 2, [DynamicsForm::Exact, DynamicsForm::Paper][k % 2], k))
            .collect();
        let opt = SweepOptions {
            runs: 2,
            seed: 1,
            forms: vec![DynamicsForm::Exact, DynamicsForm::Paper],
            duration: None,
        };
        let res = SweepResult::from_rows(&file, "egg", opt, rows.clone(), vec![], 1.0, 1).unwrap();
        let dir = std::env::temp_dir().join(format!("safeteach-runs-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("runs.csv");
        res.write_csv(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let back = read_rows(&text, "runs.csv", &names).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(back.len(), rows.len());
        for (a, b) in back.iter().zip(&rows) {
            // Bits, so that NaN and −0 count.
            let bits = |r: &RunRow| {
                let m = &r.measured;
                let mut v: Vec<u64> = [
                    m.min_h,
                    m.min_margin,
                    m.min_margin_time,
                    m.active_time,
                    m.min_tank_energy,
                    m.max_tau,
                    m.max_effort_ratio,
                    m.max_torque_rate,
                    m.wall_s,
                    m.min_joint_margin,
                    m.max_speed_ratio,
                ]
                .iter()
                .chain(&r.params)
                .map(|x| x.to_bits())
                .collect();
                v.extend([
                    r.index as u64,
                    r.seed,
                    m.effort_limit_steps as u64,
                    u64::from(m.statuses),
                ]);
                v
            };
            assert_eq!(bits(a), bits(b));
            assert_eq!(
                (
                    a.form,
                    a.plant_failure,
                    a.non_finite_command,
                    a.violation,
                    a.flags,
                    a.passive
                ),
                (
                    b.form,
                    b.plant_failure,
                    b.non_finite_command,
                    b.violation,
                    b.flags,
                    b.passive
                )
            );
        }
        // A header of other parameters is refused, naming the file and the line.
        let e = read_rows(&text, "runs.csv", &names[1..]).unwrap_err();
        assert_eq!((e.file.as_str(), e.line), ("runs.csv", 1));
    }
}
