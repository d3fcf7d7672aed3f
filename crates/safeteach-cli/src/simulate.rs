//! `safeteach simulate`: runs a scenario (by default the paper's egg experiment) with the
//! operator and its unperturbed twin, and writes `log.csv`, `summary.json`, Figs. 2–5 and
//! `report.html` into the output directory; prints a short summary with the three verdicts.
//!
//! Exit status: 0; 2 for a bad scenario or an unwritable output directory; 1 with `--check` when
//! a verdict fails (or for a failure that is not the input's fault).

use crate::common::{self, FormParser};
use crate::runtime_failure;
use anyhow::{Context, Result};
use indicatif::ProgressBar;
use safeteach::DynamicsForm;
use safeteach_sim::figures::FigureError;
use safeteach_sim::log::write_log_csv;
use safeteach_sim::output::{write_figures_and_report, OutputError};
use safeteach_sim::scenario::Scenario;
use safeteach_sim::simulate::simulate;
use safeteach_sim::summary::{summary, write_summary_json, Shape, Summary};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Arguments of `safeteach simulate`.
#[derive(clap::Args, Debug, Default)]
#[command(
    after_help = "Writes into the output directory: log.csv (one row per 1 ms control step, \
                  columns in docs/log-columns.md), summary.json, fig2_path, fig3_barrier, \
                  fig4_force_stiffness and fig5_torques (.png and .svg), and report.html \
                  (self-contained).\n\n\
                  Verdicts: safe = no protected body (the tool and every [[robot.protect]] \
                  sphere) came closer than 1 mm into an obstacle's forbidden region (D_s for a \
                  sphere), every command finite, no fault; passive = the energy tank never below \
                  δ and no step flagged tank_limit (the tank could not pay the step's booking); \
                  limits = every joint within its position, velocity and effort limits and the \
                  command without gravity within the torque-rate limit on every step.\n\n\
                  Exit status: 0; 1 with --check when a verdict fails; 2 for a bad scenario or \
                  an unwritable output directory.\n\n\
                  Examples:\n  safeteach simulate\n  \
                  safeteach simulate scenarios/egg.toml --form paper --out out/egg-paper --check"
)]
pub struct Args {
    /// Scenario file (TOML) [default: the built-in egg experiment, scenarios/egg.toml].
    #[arg(value_name = "SCENARIO")]
    pub scenario: Option<PathBuf>,
    /// Output directory [default: out/<scenario name>].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Dynamics form of the safety constraint [default: the scenario's].
    #[arg(long, value_parser = FormParser, value_name = "FORM")]
    pub form: Option<DynamicsForm>,
    /// With a [sweep] table in the scenario: run the sweep draw with this seed (the `seed` column
    /// of `safeteach sweep`'s runs.csv; parameters and sensor noise). Without: the seed of the
    /// random streams (sensor noise) [default: the scenario's].
    #[arg(long, value_name = "S")]
    pub seed: Option<u64>,
    /// Exit with status 1 when a verdict (safe, passive) fails.
    #[arg(long)]
    pub check: bool,
    /// Do not draw the figures (the report is still written, without them).
    #[arg(long)]
    pub no_figures: bool,
    /// Write the guided run's taught path (t, q and the tool pose at 1 kHz; CSV with a header,
    /// docs/franka.md) to FILE.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
}

/// A directory name from a scenario name: letters, digits, `-`, `_` and `.` kept, the rest `_`.
fn dir_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    match s.trim_matches('.') {
        "" => "unnamed".into(),
        t => t.into(),
    }
}

/// Input errors (exit 2) stay as they are; the others become runtime failures (exit 1).
fn classify(e: OutputError) -> anyhow::Error {
    match e {
        OutputError::Io { .. }
        | OutputError::Controller(_)
        | OutputError::Figures(
            FigureError::CreateDir { .. } | FigureError::Write { .. } | FigureError::Read { .. },
        ) => anyhow::Error::new(e),
        other => runtime_failure(other),
    }
}

fn progress_bar() -> ProgressBar {
    common::progress_bar(
        100,
        "{spinner} [{elapsed_precise}] [{bar:30.cyan/blue}] {percent:>3}% {msg}",
        Duration::from_millis(100),
    )
}

/// `x` formatted by `f`, `—` when absent.
fn fmt_or(x: Option<f64>, f: impl Fn(f64) -> String) -> String {
    x.map_or_else(|| "—".into(), f)
}

/// A number as JSON writes it (`250.0`, `0.1`): the nominal stiffness is shown as in the summary.
fn json_number(x: f64) -> String {
    serde_json::to_string(&x).unwrap_or_else(|_| x.to_string())
}

/// The human summary printed on stdout.
fn human_summary(s: &Summary, out: &Path, report: &Path, wall: f64) -> String {
    let mut lines = Vec::new();
    lines.push(format!(
        "scenario     {} ({}), form {}, {} steps ({:.3} s)",
        s.scenario.name,
        s.scenario.source,
        s.form.as_str(),
        s.steps,
        s.duration_s
    ));
    let mm = |x: f64| format!("{:+.2} mm", x * 1e3);
    let spheres_only = s.obstacles.iter().all(|o| o.shape == Shape::Sphere);
    lines.push(format!(
        "min margin   {} ({}, at t = {} s; unguided twin {})",
        fmt_or(s.closest.min_margin_m, mm),
        if spheres_only {
            "‖Δρ‖ − D_s"
        } else {
            "signed distance to the obstacles"
        },
        fmt_or(s.closest.min_margin_time_s, |x| format!("{x:.3}")),
        fmt_or(s.unguided.closest.min_margin_m, mm),
    ));
    lines.push(format!(
        "min h        {} (at t = {} s)",
        fmt_or(s.min_h, |x| format!("{x:.4} m/s")),
        fmt_or(s.min_h_time_s, |x| format!("{x:.3}"))
    ));
    let intervals = &s.active_intervals;
    let shown: Vec<String> = intervals
        .iter()
        .take(4)
        .map(|iv| format!("{:.3}–{:.3} s", iv.start(), iv.end()))
        .collect();
    let more = if intervals.len() > 4 { ", …" } else { "" };
    lines.push(if intervals.is_empty() {
        "active       never (the constraint did not change the command)".into()
    } else {
        format!(
            "active       {}{more} ({} interval{}, {:.3} s in all)",
            shown.join(", "),
            intervals.len(),
            if intervals.len() == 1 { "" } else { "s" },
            s.active_time_s
        )
    });
    let k: Vec<String> = s
        .stiffness
        .k_nominal
        .iter()
        .map(|x| json_number(*x))
        .collect();
    lines.push(format!(
        "K'           {} … {} N/m (translational diagonal; K = {} N/m)",
        fmt_or(s.stiffness.k_min, |x| format!("{x:.1}")),
        fmt_or(s.stiffness.k_max, |x| format!("{x:.1}")),
        if k.windows(2).all(|w| w[0] == w[1]) {
            k[0].clone()
        } else {
            k.join("/")
        },
    ));
    lines.push(format!(
        "min tank     {} (δ = {} J)",
        fmt_or(s.min_tank_energy, |x| format!("{x:.4} J")),
        s.delta
    ));
    for (name, v) in s.verdicts() {
        let word = if v.value { "yes" } else { "NO" };
        lines.push(format!("{name:<12} {word}: {}", v.reason));
    }
    lines.push(format!(
        "report       {} (with log.csv, summary.json in {})",
        report.display(),
        out.display()
    ));
    lines.push(format!(
        "wall time    {wall:.2} s (simulation {:.2} s)",
        s.wall_s
    ));
    lines.join("\n")
}

/// Runs `safeteach simulate`.
pub fn run(args: &Args) -> Result<()> {
    let start = Instant::now();
    let mut sc = match &args.scenario {
        Some(p) => Scenario::from_path(p)?,
        None => Scenario::egg()?,
    };
    if let Some(seed) = args.seed {
        if sc.file.sweep.is_some() {
            // The sweep draw with this seed (the `seed` column of `safeteach sweep`'s runs.csv).
            let drawn = safeteach_sim::sweep::draw_named(&sc.file, &sc.source, seed)?;
            let base = args.scenario.as_deref().and_then(Path::parent);
            sc = Scenario::resolve(drawn, &sc.source, base)?;
        } else {
            sc.file.seed = seed;
        }
    }
    if let Some(f) = args.form {
        sc.file.controller.form = f;
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(dir_name(&sc.file.name)));
    std::fs::create_dir_all(&out)
        .with_context(|| format!("cannot create the output directory {}", out.display()))?;

    let bar = progress_bar();
    bar.set_message(format!(
        "simulating {} ({} s, guided run and unperturbed twin)",
        sc.file.name, sc.file.duration
    ));
    let sim = simulate(&sc, |p| bar.set_position((p * 70.0).round() as u64)).map_err(classify);
    let sim = match sim {
        Ok(s) => s,
        Err(e) => {
            bar.finish_and_clear();
            return Err(e);
        }
    };
    let written = (|| -> Result<_> {
        bar.set_message("writing log.csv");
        write_log_csv(&out.join("log.csv"), &sim).map_err(classify)?;
        bar.set_position(80);
        let s = summary(&sim, &sc);
        write_summary_json(&out.join("summary.json"), &s).map_err(classify)?;
        bar.set_message(if args.no_figures {
            "writing report.html"
        } else {
            "drawing figures and writing report.html"
        });
        let (_, report) =
            write_figures_and_report(&out, &sim, &s, !args.no_figures).map_err(classify)?;
        if let Some(r) = &args.record {
            crate::teach::record_simulation(r, &sim, &sc.arm)?;
        }
        bar.set_position(100);
        Ok((s, report))
    })();
    bar.finish_and_clear();
    let (s, report) = written?;
    println!(
        "{}",
        human_summary(&s, &out, &report, start.elapsed().as_secs_f64())
    );
    if args.check && !s.verdicts_hold() {
        let failed: Vec<String> = s
            .verdicts()
            .iter()
            .filter(|(_, v)| !v.value)
            .map(|(k, v)| format!("`{k}` failed ({})", v.reason))
            .collect();
        return Err(runtime_failure(format!("--check: {}", failed.join("; "))));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{dir_name, human_summary};
    use safeteach_sim::summary::Summary;
    use std::path::Path;

    /// The egg experiment's `summary.json` as the previous (untyped) implementation wrote it.
    const EGG_SUMMARY: &str = r#"{"active_intervals":[[2.5380000000000003,3.523]],"active_steps":985,"active_time_s":0.985,"d_max":31.622776601683793,"delta":0.1,"dt_s":0.001,"duration_s":6.0,"effort_limit_exceeded_steps":0,"flags_seen":[],"form":"exact","k_c":12880.803130935637,"k_max":3633.74704362621,"k_min":138.14493073698878,"k_nominal":[250.0,250.0,250.0],"max_abs_tau":23.37925847717134,"max_abs_tau_rate":143.8536159632253,"min_h":0.6230983135788408,"min_h_time_s":3.524,"min_margin_m":0.020353785947242548,"min_margin_time_s":3.539,"min_tank_energy":5.0,"name":"egg","obstacles":[{"center_m":[0.20689056659294117,0.19999999999999993,0.5368820523028393],"safety_distance_m":0.05,"shape":"sphere"}],"passive":{"reason":"tank ≥ δ = 0.1 J throughout (min 5.0000 J at t = 0.000 s); no step flagged tank_limit or decomposition_failed","value":true},"plant_failure_time_s":null,"qp_time_ns":{"max":933,"p50":40,"p99":99},"safe":{"reason":"closest approach +20.35 mm from the D_s sphere at t = 3.539 s (limit −1 mm); all 6000 commands finite; no fault","value":true},"scenario":{"description":"Kinesthetic teaching near an egg (Salt Ducaju et al., Sec. IV-B)","name":"egg","source":"scenarios/egg.toml"},"seed":1,"statuses_seen":{"constrained":985,"nominal":5015},"step_time_ns":{"max":167161,"p50":1522,"p99":1900},"steps":6000,"unguided":{"active_time_s":0.0,"min_h":1.102333763176594,"min_margin_m":0.06121813011884576,"min_margin_time_s":3.5220000000000002},"wall_s":0.037469113}"#;

    /// The typed summary reads the previous `summary.json`, and the human summary prints the
    /// lines the previous implementation printed for it.
    #[test]
    fn human_summary_prints_what_it_printed() {
        let s: Summary = serde_json::from_str(EGG_SUMMARY).unwrap();
        let text = human_summary(
            &s,
            Path::new("/tmp/x"),
            Path::new("/tmp/x/report.html"),
            0.14,
        );
        let expected = [
        "scenario     egg (scenarios/egg.toml), form exact, 6000 steps (6.000 s)",
        "min margin   +20.35 mm (‖Δρ‖ − D_s, at t = 3.539 s; unguided twin +61.22 mm)",
        "min h        0.6231 m/s (at t = 3.524 s)",
        "active       2.538–3.523 s (1 interval, 0.985 s in all)",
        "K'           138.1 … 3633.7 N/m (translational diagonal; K = 250.0 N/m)",
        "min tank     5.0000 J (δ = 0.1 J)",
        "safe         yes: closest approach +20.35 mm from the D_s sphere at t = 3.539 s (limit −1 mm); all 6000 commands finite; no fault",
        "passive      yes: tank ≥ δ = 0.1 J throughout (min 5.0000 J at t = 0.000 s); no step flagged tank_limit or decomposition_failed",
        "report       /tmp/x/report.html (with log.csv, summary.json in /tmp/x)",
        "wall time    0.14 s (simulation 0.04 s)",
        ];
        assert_eq!(text.lines().collect::<Vec<_>>(), expected);
    }

    #[test]
    fn directory_names_are_safe() {
        assert_eq!(dir_name("egg"), "egg");
        assert_eq!(dir_name("../../etc"), "_.._etc");
        assert_eq!(dir_name("a b/c"), "a_b_c");
        assert_eq!(dir_name(""), "unnamed");
        assert_eq!(dir_name(".."), "unnamed");
    }
}
