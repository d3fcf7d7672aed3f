//! `safeteach simulate` end to end: the egg experiment with `--check` (every output file, the
//! documented log columns, the verdicts), `--form paper`, and malformed inputs (exit 2 with a
//! message naming the file and the field, never a panic).

use serde_json::Value;
use std::path::PathBuf;
use std::time::Instant;

mod common;
use common::{root, safeteach, text};

/// A fresh directory under Cargo's temporary directory for integration tests.
fn tmp(name: &str) -> PathBuf {
    common::tmp("simulate_cli", name)
}

/// The column names of the table in `docs/log-columns.md` (first cell of each row of the
/// `log.csv` table), with `x1`…`x6` expanded; per-obstacle names without suffix; the columns of
/// seven joints only left out.
fn documented_columns() -> Vec<String> {
    let doc = std::fs::read_to_string(root().join("docs/log-columns.md")).unwrap();
    let table = doc
        .split("## `log.csv`")
        .nth(1)
        .and_then(|s| s.split("## `summary.json`").next())
        .unwrap();
    let mut out = Vec::new();
    // The egg's arm has six joints: the rows documented as "seven joints only" are not in its log.
    let rows = table
        .lines()
        .filter(|l| l.starts_with("| `") && !l.contains("| seven joints only"));
    for line in rows {
        let cell = line.split('|').nth(1).unwrap();
        // The egg's arm has six joints: a column documented for seven only (`p_ns`) is absent.
        let meaning = line.split('|').nth(3).unwrap().trim();
        if meaning.starts_with("seven joints only") {
            continue;
        }
        let names: Vec<&str> = cell.split('`').skip(1).step_by(2).collect();
        if let [a, b] = names[..] {
            if let (Some(pa), Some(pb)) = (a.strip_suffix('1'), b.strip_suffix('6')) {
                if pa == pb && cell.contains('…') {
                    out.extend((1..=6).map(|j| format!("{pa}{j}")));
                    continue;
                }
            }
        }
        out.extend(names.iter().map(|s| s.to_string()));
    }
    out
}

#[test]
fn egg_with_check_passes_and_writes_every_output() {
    let out = tmp("egg");
    let t0 = Instant::now();
    let o = safeteach(&["simulate", "--check", "--out", out.to_str().unwrap()]);
    let secs = t0.elapsed().as_secs_f64();
    eprintln!("safeteach simulate --check (egg, 6 s simulated): {secs:.2} s");
    let (stdout, stderr) = (text(&o.stdout), text(&o.stderr));
    assert_eq!(
        o.status.code(),
        Some(0),
        "stdout:\n{stdout}\nstderr:\n{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    for key in [
        "min margin",
        "min h",
        "active",
        "K'",
        "min tank",
        "safe",
        "passive",
    ] {
        assert!(stdout.contains(key), "`{key}` missing from:\n{stdout}");
    }
    assert!(stdout.contains("report.html"), "{stdout}");
    assert!(stdout.contains("wall time"), "{stdout}");

    // log.csv: the documented header, 6000 rows of 105 fields.
    let log = std::fs::read_to_string(out.join("log.csv")).unwrap();
    let mut lines = log.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 105);
    assert_eq!(
        header,
        documented_columns(),
        "header differs from docs/log-columns.md"
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 6000);
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r.split(',').count(), 105, "row {k}: {r}");
    }
    let last: Vec<&str> = rows[5999].split(',').collect();
    assert!((last[0].parse::<f64>().unwrap() - 5.999).abs() < 1e-9);
    assert!(rows.iter().any(|r| r.contains(",1,constrained,")));

    // summary.json: both verdicts hold, and the fields are consistent.
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["safe"]["value"], true, "{s:#}");
    assert_eq!(s["passive"]["value"], true, "{s:#}");
    assert_eq!(s["steps"], 6000);
    assert_eq!(s["scenario"]["name"], "egg");
    assert_eq!(s["form"], "exact");
    assert!(s["min_margin_m"].as_f64().unwrap() >= -1e-3);
    assert!(s["min_h"].as_f64().unwrap() >= 0.0);
    assert!(s["active_time_s"].as_f64().unwrap() > 0.0);
    assert!(!s["active_intervals"].as_array().unwrap().is_empty());
    assert!(s["k_max"].as_f64().unwrap() > 250.0);
    assert!(s["unguided"]["min_margin_m"].as_f64().unwrap() > s["min_margin_m"].as_f64().unwrap());
    let constrained = rows.iter().filter(|r| r.contains(",constrained,")).count();
    assert_eq!(s["statuses_seen"]["constrained"], constrained);

    // Figures and the report.
    for stem in [
        "fig2_path",
        "fig3_barrier",
        "fig4_force_stiffness",
        "fig5_torques",
    ] {
        let png = std::fs::read(out.join(format!("{stem}.png"))).unwrap();
        assert!(
            png.starts_with(b"\x89PNG\r\n\x1a\n"),
            "{stem}.png is not a PNG"
        );
        let svg = std::fs::read_to_string(out.join(format!("{stem}.svg"))).unwrap();
        assert!(svg.contains("<svg"), "{stem}.svg is not an SVG");
    }
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("data:image/png;base64,"));
    assert!(html.contains("verdict-safe") && html.contains("verdict-passive"));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn paper_form_runs_and_no_figures_skips_them() {
    let out = tmp("paper");
    let o = safeteach(&[
        "simulate",
        "--form",
        "paper",
        "--check",
        "--no-figures",
        "--seed",
        "7",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = text(&o.stderr);
    assert!(matches!(o.status.code(), Some(0 | 1)), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    if o.status.code() == Some(1) {
        assert!(stderr.contains("error: --check:"), "{stderr}");
    }
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["form"], "paper");
    assert_eq!(s["seed"], 7);
    assert_eq!(
        o.status.code() == Some(0),
        s["safe"]["value"] == true && s["passive"]["value"] == true
    );
    assert!(out.join("log.csv").exists() && out.join("report.html").exists());
    assert!(!out.join("fig2_path.png").exists());
    let _ = std::fs::remove_dir_all(&out);
}

/// Writes `toml` to a file, runs `simulate` on it and checks: exit 2, one `error:` line naming the
/// file and every one of `needles`, no panic, nothing on stdout.
fn rejects(name: &str, toml: &str, needles: &[&str]) {
    let dir = tmp(name);
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(&file, toml).unwrap();
    let o = safeteach(&[
        "simulate",
        file.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
    ]);
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{name}: {stderr}");
    assert!(stderr.starts_with("error: "), "{name}: {stderr}");
    assert!(
        !stderr.contains("panicked") && !stderr.contains("backtrace"),
        "{stderr}"
    );
    assert!(
        stderr.contains(file.to_str().unwrap()),
        "{name}: file not named: {stderr}"
    );
    for n in needles {
        assert!(stderr.contains(n), "{name}: `{n}` missing from: {stderr}");
    }
    assert!(o.stdout.is_empty(), "{name}: {}", text(&o.stdout));
    assert!(!dir.join("out").join("log.csv").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn malformed_scenarios_exit_2_naming_file_and_field() {
    rejects(
        "unknown_key",
        "name = \"x\"\nduration = 1.0\nfrobnicate = 3\n",
        &["frobnicate", "line 3"],
    );
    rejects(
        "wrong_type",
        "name = \"x\"\nduration = \"six\"\n",
        &["duration", "line 2", "invalid type"],
    );
    rejects("syntax", "name = \"x\n[robot]\n", &["line 1"]);
    rejects(
        "nested_unknown_key",
        "[controller]\ngamma = 1.0\nzeta = 3\n",
        &["zeta", "line 3"],
    );
    rejects(
        "even_z",
        "[controller]\nz = 2\n",
        &["controller", "z", "odd"],
    );
    rejects(
        "obstacle_contains_start",
        "[[obstacles]]\nshape = \"sphere\"\ncenter_from_start = [0.0, 0.0, 0.01]\nsafety_distance = 0.05\n",
        &["obstacles[0].center", "contains the start pose"],
    );
    rejects(
        "waypoints_not_increasing",
        "[trajectory]\nwaypoints = [{ time = 0.0 }, { time = 2.0 }, { time = 1.0 }]\n",
        &["trajectory.waypoints[2].time", "strictly increasing"],
    );
    rejects(
        "grasp_after_release",
        "[operator.hand]\ngrasp = 3.0\nrelease = 2.0\n",
        &["operator.hand.release", "grasp < release"],
    );
}

#[test]
fn missing_scenario_and_unwritable_output_exit_2() {
    let dir = tmp("io");
    let missing = dir.join("no-such-scenario.toml");
    let o = safeteach(&["simulate", missing.to_str().unwrap()]);
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("cannot read scenario") && stderr.contains("no-such-scenario.toml"));

    // An output "directory" below a regular file cannot be created (even as root).
    let file = dir.join("a-file");
    std::fs::write(&file, "x").unwrap();
    let bad = file.join("out");
    let o = safeteach(&["simulate", "--out", bad.to_str().unwrap()]);
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("cannot create the output directory"),
        "{stderr}"
    );
    assert!(stderr.contains(bad.to_str().unwrap()), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");

    let o = safeteach(&["simulate", "--form", "bogus"]);
    assert_eq!(o.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}
