//! "Nothing may panic or print a Rust backtrace to a user": the `safeteach` binary on bad input
//! (missing file, a directory or a device as a file, garbage, unwritable `--out`, bad flags of
//! `dynamics` and `simulate`) exits with code 2 and one clear `error:` line on stderr, never a
//! panic message or a backtrace — with `RUST_BACKTRACE=1` set, so that a panic would show one.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::{root, safeteach};

/// A fresh scratch directory for this test binary.
fn scratch(name: &str) -> PathBuf {
    common::tmp("clean-errors", name)
}

/// The checks of every bad-input case: exit code 2, nothing on stdout, stderr starting with
/// the one and only `error:` line, stderr containing every `needle`; no panic, no backtrace.
fn assert_clean_error(what: &str, o: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{what}: exit {:?}, stderr:\n{err}",
        o.status
    );
    assert!(
        o.stdout.is_empty(),
        "{what}: stdout: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    let error_lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert_eq!(error_lines.len(), 1, "{what}: stderr:\n{err}");
    assert!(err.starts_with("error: "), "{what}: stderr:\n{err}");
    assert!(
        error_lines[0].len() > "error: ".len() + 10,
        "{what}: an unclear error: {err}"
    );
    let lower = err.to_lowercase();
    for bad in [
        "panicked",
        "backtrace",
        "internal error",
        "stack backtrace",
        "note: run with",
    ] {
        assert!(!lower.contains(bad), "{what}: `{bad}` in stderr:\n{err}");
    }
    // The error line may be followed by its details (clap's usage, the TOML parser's excerpt
    // of the offending line): the needles may be anywhere in stderr, which stays short.
    for n in needles {
        assert!(err.contains(n), "{what}: `{n}` not in:\n{err}");
    }
    assert!(err.len() < 4096, "{what}: {} bytes of stderr", err.len());
}

fn case(what: &str, args: &[&str], needles: &[&str]) {
    assert_clean_error(what, &safeteach(args), needles);
}

/// A few KiB of deterministic garbage (SplitMix64 bytes).
fn garbage() -> Vec<u8> {
    let mut s = 0x1234_5678_u64;
    (0..4096)
        .map(|_| {
            s = s.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            (z ^ (z >> 31)) as u8
        })
        .collect()
}

const Q6: &str = "0.1,-0.785,0.2,-2.356,0.3,1.571";

/// A 2-DoF arm base → j1 → l1 → j2 → l2 with the parents of j1 and j2 as given.
fn arm_urdf(j1_parent: &str, j2_parent: &str) -> String {
    let inertial = "<inertial><mass value=\"1\"/><inertia ixx=\"0.01\" ixy=\"0\" ixz=\"0\" \
                    iyy=\"0.01\" iyz=\"0\" izz=\"0.01\"/></inertial>";
    format!(
        "<robot name=\"arm\"><link name=\"base\"/>\
         <joint name=\"j1\" type=\"revolute\"><parent link=\"{j1_parent}\"/><child link=\"l1\"/>\
         <axis xyz=\"0 0 1\"/><limit lower=\"-2\" upper=\"2\" effort=\"10\" velocity=\"1\"/></joint>\
         <link name=\"l1\">{inertial}</link>\
         <joint name=\"j2\" type=\"revolute\"><parent link=\"{j2_parent}\"/><child link=\"l2\"/>\
         <origin xyz=\"0 0 0.2\"/><axis xyz=\"0 1 0\"/>\
         <limit lower=\"-2\" upper=\"2\" effort=\"10\" velocity=\"1\"/></joint>\
         <link name=\"l2\">{inertial}</link></robot>"
    )
}

#[test]
fn dynamics_bad_inputs_give_one_error_line_and_exit_2() {
    let dir = scratch("dynamics");
    let missing = dir.join("no_such_robot.urdf");
    let garbage_file = dir.join("garbage.urdf");
    std::fs::write(&garbage_file, garbage()).unwrap();
    let empty = dir.join("empty.urdf");
    std::fs::write(&empty, "").unwrap();
    let (missing, garbage_file, empty, d) = (
        missing.to_str().unwrap(),
        garbage_file.to_str().unwrap(),
        empty.to_str().unwrap(),
        dir.to_str().unwrap(),
    );
    // Files.
    case(
        "missing URDF",
        &["dynamics", "--robot", missing, "--tool", "t", "--q", "0"],
        &["no_such_robot.urdf"],
    );
    case(
        "a directory as the URDF",
        &["dynamics", "--robot", d, "--tool", "t", "--q", "0"],
        &[d],
    );
    case(
        "garbage URDF",
        &[
            "dynamics",
            "--robot",
            garbage_file,
            "--tool",
            "t",
            "--q",
            "0",
        ],
        &["garbage.urdf"],
    );
    case(
        "empty URDF",
        &["dynamics", "--robot", empty, "--tool", "t", "--q", "0"],
        &["empty.urdf"],
    );
    case(
        "a device as the URDF",
        &[
            "dynamics",
            "--robot",
            "/dev/zero",
            "--tool",
            "t",
            "--q",
            "0",
        ],
        &["/dev/zero"],
    );
    // Broken chains (the loader's own tests: crates/safeteach-dynamics/tests/urdf_errors.rs).
    let ghost = dir.join("ghost_parent.urdf");
    std::fs::write(&ghost, arm_urdf("base", "ghost")).unwrap();
    let cycle = dir.join("cycle.urdf");
    std::fs::write(&cycle, arm_urdf("l2", "l1")).unwrap();
    case(
        "a joint whose parent link is not defined",
        &[
            "dynamics",
            "--robot",
            ghost.to_str().unwrap(),
            "--tool",
            "l2",
            "--q",
            "0,0",
        ],
        &["ghost_parent.urdf", "not a tree", "`ghost`"],
    );
    case(
        "a cycle in the URDF",
        &[
            "dynamics",
            "--robot",
            cycle.to_str().unwrap(),
            "--tool",
            "l2",
            "--q",
            "0,0",
        ],
        &["cycle.urdf", "not a tree"],
    );
    // Flags.
    case("no flags", &["dynamics"], &["required"]);
    case("no --q", &["dynamics", "--robot", "panda6"], &["--q"]);
    case(
        "--q not numbers",
        &["dynamics", "--robot", "panda6", "--q", "abc"],
        &["abc"],
    );
    case(
        "--q NaN",
        &["dynamics", "--robot", "panda6", "--q", "NaN,0,0,-1,0,1"],
        &["NaN"],
    );
    case(
        "--q of the wrong length",
        &["dynamics", "--robot", "panda6", "--q", "0,0"],
        &["--q has 2 values"],
    );
    case(
        "unknown flag",
        &["dynamics", "--robot", "panda6", "--q", Q6, "--frobnicate"],
        &["--frobnicate"],
    );
    case(
        "bad --inertia",
        &[
            "dynamics",
            "--robot",
            "panda6",
            "--q",
            Q6,
            "--inertia",
            "bogus",
        ],
        &["bogus"],
    );
    case(
        "bad --lock",
        &["dynamics", "--robot", "panda7", "--q", Q6, "--lock", "=1"],
        &["--lock"],
    );
    case(
        "unknown robot",
        &["dynamics", "--robot", "", "--q", Q6],
        &["neither a built-in robot"],
    );
    case("unknown command", &["frobnicate"], &["frobnicate"]);
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        let bad = std::ffi::OsStr::from_bytes(b"panda\xff6");
        let o = safeteach(&[
            std::ffi::OsStr::new("dynamics"),
            std::ffi::OsStr::new("--robot"),
            bad,
            std::ffi::OsStr::new("--q"),
            std::ffi::OsStr::new(Q6),
        ]);
        assert_clean_error("a non-UTF-8 argument", &o, &["UTF-8"]);
    }
}

#[test]
fn simulate_bad_inputs_give_one_error_line_and_exit_2() {
    let dir = scratch("simulate");
    let out = dir.join("out");
    let missing = dir.join("no_such_scenario.toml");
    let garbage_file = dir.join("garbage.toml");
    std::fs::write(&garbage_file, garbage()).unwrap();
    let egg = std::fs::read_to_string(root().join("scenarios/egg.toml")).unwrap();
    let truncated = dir.join("truncated.toml");
    let cut = egg.find("[[obstacles]]").unwrap() + 5;
    std::fs::write(&truncated, &egg[..cut]).unwrap();
    let unknown_key = dir.join("unknown_key.toml");
    std::fs::write(
        &unknown_key,
        format!("{egg}\n[plant]\nsubsteps = 4\nwobble = 1\n"),
    )
    .unwrap();
    let wrong_type = dir.join("wrong_type.toml");
    std::fs::write(
        &wrong_type,
        egg.replace("duration = 6.0", "duration = \"six\""),
    )
    .unwrap();
    let invalid = dir.join("invalid.toml");
    std::fs::write(&invalid, egg.replace("dt = 0.001", "dt = -0.001")).unwrap();
    let bad_urdf = dir.join("bad_urdf.toml");
    std::fs::write(
        &bad_urdf,
        format!(
            "[robot]\nmodel = \"{}\"\ntool = \"t\"\n",
            garbage_file.display()
        ),
    )
    .unwrap();
    let a_file = dir.join("a_file");
    std::fs::write(&a_file, "not a directory").unwrap();
    let o = out.to_str().unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let under_file = s(&a_file.join("out"));
    let cases: Vec<(&str, Vec<String>, Vec<String>)> = vec![
        (
            "missing scenario",
            vec![s(&missing)],
            vec!["no_such_scenario.toml".into()],
        ),
        ("a directory as the scenario", vec![s(&dir)], vec![s(&dir)]),
        (
            "garbage scenario",
            vec![s(&garbage_file)],
            vec!["garbage.toml".into()],
        ),
        (
            "truncated scenario",
            vec![s(&truncated)],
            vec!["truncated.toml".into()],
        ),
        (
            "unknown key",
            vec![s(&unknown_key)],
            vec!["unknown_key.toml".into(), "wobble".into()],
        ),
        (
            "wrong type",
            vec![s(&wrong_type)],
            vec!["wrong_type.toml".into(), "duration".into()],
        ),
        (
            "invalid value",
            vec![s(&invalid)],
            vec!["invalid.toml".into(), "dt".into()],
        ),
        (
            "garbage URDF in the scenario",
            vec![s(&bad_urdf)],
            vec!["bad_urdf.toml".into(), "robot.model".into()],
        ),
        (
            "--out under a regular file",
            vec!["--out".into(), under_file.clone()],
            vec![under_file.clone()],
        ),
        (
            "--out is a regular file",
            vec!["--out".into(), s(&a_file)],
            vec![s(&a_file)],
        ),
        (
            "--out in /proc (not writable, even for root)",
            vec!["--out".into(), "/proc/safeteach-out".into()],
            vec!["/proc/safeteach-out".into()],
        ),
        (
            "--form bogus",
            vec!["--form".into(), "bogus".into()],
            vec!["bogus".into()],
        ),
        (
            "--seed -1",
            vec!["--seed".into(), "-1".into()],
            vec!["-1".into()],
        ),
        (
            "--seed abc",
            vec!["--seed".into(), "abc".into()],
            vec!["abc".into()],
        ),
        (
            "--out without a value",
            vec!["--out".into()],
            vec!["--out".into()],
        ),
        (
            "unknown flag",
            vec!["--frobnicate".into()],
            vec!["--frobnicate".into()],
        ),
        (
            "two scenarios",
            vec![s(&invalid), s(&wrong_type)],
            vec!["unexpected argument".into()],
        ),
    ];
    for (what, extra, needles) in cases {
        let mut args = vec!["simulate".to_string()];
        args.extend(extra);
        if !args.iter().any(|a| a == "--out") {
            args.extend(["--out".into(), o.into()]);
        }
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let needles: Vec<&str> = needles.iter().map(String::as_str).collect();
        case(what, &args, &needles);
    }
}

/// `log.csv` cannot be written (a directory of that name is in the way) after a short run:
/// exit 2 naming the file, no panic.
#[test]
fn simulate_with_an_unwritable_log_gives_one_error_line() {
    let dir = scratch("unwritable_log");
    let out = dir.join("out");
    std::fs::create_dir_all(out.join("log.csv")).unwrap();
    let egg = std::fs::read_to_string(root().join("scenarios/egg.toml")).unwrap();
    let short = dir.join("short.toml");
    std::fs::write(&short, egg.replace("duration = 6.0", "duration = 0.01")).unwrap();
    case(
        "log.csv is a directory",
        &[
            "simulate",
            short.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--no-figures",
        ],
        &["log.csv"],
    );
}

/// A device that never ends as the scenario, or as the URDF a scenario names: both are read
/// whole, so without a memory limit they are read until the machine's memory runs out (open
/// finding in docs/robustness.md). Under `ulimit -v` (1.5 GB) the read fails cleanly: exit 2,
/// one error line naming the file.
#[cfg(target_os = "linux")]
#[test]
fn endless_devices_fail_cleanly_under_a_memory_limit() {
    let dir = scratch("devices");
    let scenario = dir.join("dev_zero_robot.toml");
    std::fs::write(&scenario, "[robot]\nmodel = \"/dev/zero\"\ntool = \"t\"\n").unwrap();
    let out = dir.join("out");
    for (what, target, needle) in [
        (
            "/dev/zero as the scenario",
            "/dev/zero".to_string(),
            "/dev/zero",
        ),
        (
            "/dev/zero as the URDF of a scenario",
            scenario.display().to_string(),
            "/dev/zero",
        ),
    ] {
        let o = Command::new("sh")
            .arg("-c")
            .arg("ulimit -v 1500000 && exec \"$0\" simulate \"$1\" --out \"$2\" --no-figures")
            .arg(env!("CARGO_BIN_EXE_safeteach"))
            .arg(&target)
            .arg(&out)
            .env("RUST_BACKTRACE", "1")
            .output()
            .unwrap();
        assert_clean_error(what, &o, &[needle]);
    }
}
