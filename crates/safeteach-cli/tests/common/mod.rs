//! Helpers shared by the integration tests of the `safeteach` binary: where the repository is,
//! fresh scratch directories, and running the binary.
//!
//! Each test file includes this module with `mod common;`; not every file uses every helper.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root (the binary runs from here, so relative scenario paths resolve).
pub fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

/// A fresh, empty directory `<CARGO_TARGET_TMPDIR>/<group>-<pid>-<name>`: `group` names the test
/// file, the process id keeps concurrent runs of the same test apart.
pub fn tmp(group: &str, name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("{group}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `safeteach <args>` from the repository root and waits for it. `RUST_BACKTRACE` and
/// `RUST_LIB_BACKTRACE` are set, so that a panic or a captured backtrace would show on stderr.
pub fn safeteach<S: AsRef<OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_safeteach"))
        .args(args)
        .current_dir(root())
        .env("RUST_BACKTRACE", "1")
        .env("RUST_LIB_BACKTRACE", "1")
        .output()
        .expect("cannot run the safeteach binary")
}

/// Bytes of stdout or stderr as text (lossy).
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}
