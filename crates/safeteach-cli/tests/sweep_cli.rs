//! `safeteach sweep` end to end on a few short runs: exit codes, the files it writes, one row
//! per (draw, form) in `runs.csv`, both forms in `sweep.json`, and that a drawn run's seed is
//! accepted by `simulate --seed` (exact replay is checked in `safeteach-sim/tests/sweep.rs`);
//! `--shard K/N` and `sweep merge`: the merge of shards equals the single run, and the merge
//! refuses missing, duplicate and foreign shards.

use serde_json::Value;
use std::path::PathBuf;

mod common;
use common::safeteach;

fn tmp(name: &str) -> PathBuf {
    common::tmp("sweep_cli", name)
}

#[test]
fn a_small_sweep_writes_its_tables_and_replays() {
    let out = tmp("small");
    let o = safeteach(&[
        "sweep",
        "--runs",
        "4",
        "--duration",
        "3",
        "--forms",
        "exact,paper",
        "--no-plots",
        "--check",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "stderr: {err}");
    assert!(!err.contains("panicked"));
    let csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 8, "4 draws × 2 forms");
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
    };
    let (seed, form) = (col("seed"), col("form"));
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    let text = json.to_string();
    assert!(text.contains("exact") && text.contains("paper"), "{text}");
    // The first exact draw replays with `simulate --seed` (the sweep's seed column).
    let first = rows.iter().find(|r| r[form] == "exact").unwrap();
    let replay_out = tmp("replay");
    let o = safeteach(&[
        "simulate",
        "--seed",
        first[seed],
        "--no-figures",
        "--out",
        replay_out.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(replay_out.join("summary.json").exists());
}

#[test]
fn bad_sweep_arguments_exit_2_with_one_error_line() {
    for args in [
        vec!["sweep", "--runs", "0"],
        vec!["sweep", "--forms", "bogus", "--runs", "1"],
        vec!["sweep", "no/such/file.toml", "--runs", "1"],
    ] {
        let o = safeteach(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("error"), "{args:?}: {err}");
        assert!(
            !err.contains("panicked") && !err.contains("backtrace"),
            "{args:?}: {err}"
        );
    }
}

/// Runs `safeteach <args>` and asserts exit status 0.
fn ok(args: &[&str]) {
    let o = safeteach(args);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{args:?}: {}",
        common::text(&o.stderr)
    );
}

/// The options of the small sweep that the shard tests run whole and in shards.
const SMALL: [&str; 6] = ["--runs", "12", "--duration", "2", "--forms", "exact,paper"];

fn small_sweep(out: &std::path::Path, extra: &[&str]) {
    let mut args = vec!["sweep"];
    args.extend(SMALL);
    args.extend(extra);
    args.extend(["--out", out.to_str().unwrap()]);
    ok(&args);
}

/// `runs.csv` without the `wall_s` column (a wall-clock time, different in every run).
fn csv_without_wall_time(dir: &std::path::Path) -> Vec<Vec<String>> {
    let csv = std::fs::read_to_string(dir.join("runs.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let wall = header.iter().position(|h| *h == "wall_s").unwrap();
    csv.lines()
        .map(|l| {
            let mut cells: Vec<String> = l.split(',').map(String::from).collect();
            cells.remove(wall);
            cells
        })
        .collect()
}

/// `sweep.json` without the fields of the wall clock and of the process: `wall_s` and
/// `throughput_runs_per_s` (measured time; a merge's is the sum of its shards') and
/// `command_line` (the merge's command line is not the sweep's). `threads` stays in: every
/// process of the test runs on this machine with the same thread count.
fn json_without_wall_clock(dir: &std::path::Path) -> Value {
    let text = std::fs::read_to_string(dir.join("sweep.json")).unwrap();
    let mut v: Value = serde_json::from_str(&text).unwrap();
    for k in ["wall_s", "throughput_runs_per_s", "command_line"] {
        assert!(v.as_object_mut().unwrap().remove(k).is_some(), "no {k}");
    }
    v
}

/// The replay scenarios of a sweep, by file name, with the output directory (named in their
/// `# Replay:` line) replaced by `OUT`.
fn replays(dir: &std::path::Path) -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = std::fs::read_dir(dir.join("replay"))
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            let body = std::fs::read_to_string(&p).unwrap();
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, body.replace(dir.to_str().unwrap(), "OUT"))
        })
        .collect();
    v.sort();
    v
}

#[test]
fn the_merge_of_three_shards_equals_the_single_run() {
    let whole = tmp("whole");
    small_sweep(&whole, &[]);
    let shards: Vec<PathBuf> = (0..3).map(|k| tmp(&format!("shard{k}"))).collect();
    for (k, dir) in shards.iter().enumerate() {
        small_sweep(dir, &["--shard", &format!("{k}/3")]);
        assert!(dir.join("shard.json").exists() && dir.join("runs.csv").exists());
        // A shard holds exactly its draws (12 draws in 3 shards: 4 each), in both forms.
        assert_eq!(csv_without_wall_time(dir).len(), 1 + 4 * 2, "shard {k}");
    }
    let merged = tmp("merged");
    // Given out of order: the merge orders by draw.
    let dirs = [&shards[2], &shards[0], &shards[1]].map(|d| d.to_str().unwrap().to_string());
    let mut args = vec!["sweep", "merge"];
    args.extend(dirs.iter().map(String::as_str));
    args.extend(["--out", merged.to_str().unwrap()]);
    ok(&args);
    let single = csv_without_wall_time(&whole);
    assert_eq!(single.len(), 1 + 12 * 2);
    assert_eq!(csv_without_wall_time(&merged), single);
    // The shards' rows, concatenated in shard order, are the single run's rows.
    let mut concatenated = vec![single[0].clone()];
    for d in &shards {
        concatenated.extend(csv_without_wall_time(d).into_iter().skip(1));
    }
    assert_eq!(concatenated, single);
    assert_eq!(
        json_without_wall_clock(&merged),
        json_without_wall_clock(&whole)
    );
    for plot in [
        "margin_histogram.png",
        "margin_histogram.svg",
        "margin_vs_parameters.png",
        "margin_vs_parameters.svg",
    ] {
        let (a, b) = (whole.join(plot), merged.join(plot));
        assert!(
            std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
            "{plot} differs between the single run and the merge"
        );
    }
    assert_eq!(replays(&merged), replays(&whole));
}

/// Writes the shards `ks` of a 3-shard sweep of 6 draws with base seed `seed` (one form, 1 s,
/// no plots: only the manifests and rows matter to the merge's checks).
fn tiny_shards(name: &str, seed: &str, ks: &[usize]) -> Vec<String> {
    ks.iter()
        .map(|k| {
            let dir = tmp(&format!("{name}{k}"));
            let shard = format!("{k}/3");
            ok(&[
                "sweep",
                "--runs",
                "6",
                "--duration",
                "1",
                "--seed",
                seed,
                "--shard",
                &shard,
                "--no-plots",
                "--out",
                dir.to_str().unwrap(),
            ]);
            dir.to_str().unwrap().to_string()
        })
        .collect()
}

/// `safeteach sweep merge DIRS…`: asserts exit status 2 with one error line containing every
/// string of `needles`.
fn merge_fails(dirs: &[&str], needles: &[&str]) {
    let out = tmp("bad-merge");
    let mut args = vec!["sweep", "merge"];
    args.extend(dirs);
    args.extend(["--out", out.to_str().unwrap()]);
    let o = safeteach(&args);
    let err = common::text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    for n in needles {
        assert!(err.contains(n), "`{n}` not in: {err}");
    }
    assert!(
        !out.join("sweep.json").exists(),
        "a failed merge wrote outputs"
    );
}

#[test]
fn the_merge_rejects_missing_duplicate_and_foreign_shards() {
    let a = tiny_shards("a", "5", &[0, 1, 2]);
    let b = tiny_shards("b", "6", &[1]);
    // Shard 1 missing: named, with its draws (6 draws in 3 shards: 2..4).
    merge_fails(&[&a[0], &a[2]], &["shard 1 of 3 missing", "draws 2..4"]);
    // Shard 0 twice: both directories named.
    merge_fails(
        &[&a[0], &a[1], &a[2], &a[0]],
        &["shard 0/3 is given twice", &a[0]],
    );
    // A shard of another seed: its directory, the field and both values.
    merge_fails(&[&a[0], &b[0], &a[2]], &[&b[0], "base_seed is 6", "has 5"]);
    // A directory that is not a shard.
    let empty = tmp("not-a-shard");
    merge_fails(&[empty.to_str().unwrap()], &["shard.json"]);
}

#[test]
fn bad_shard_values_exit_2_naming_the_flag_and_the_value() {
    for (shard, needle) in [
        ("3/3", "K must be in 0..3"),
        ("0/0", "at least 1"),
        ("1", "not K/N"),
        ("x/3", "not a non-negative integer"),
    ] {
        let o = safeteach(&["sweep", "--runs", "3", "--shard", shard]);
        let err = common::text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{shard}: {err}");
        assert!(
            err.contains("--shard") && err.contains(shard),
            "{shard}: {err}"
        );
        assert!(err.contains(needle), "{shard}: {err}");
        assert!(!err.contains("panicked"), "{shard}: {err}");
    }
}
