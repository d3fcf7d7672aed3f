//! `safeteach sweep` end to end on a few short runs: exit codes, the files it writes, one row
//! per (draw, form) in `runs.csv`, both forms in `sweep.json`, and that a drawn run's seed is
//! accepted by `simulate --seed` (exact replay is checked in `safeteach-sim/tests/sweep.rs`).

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
