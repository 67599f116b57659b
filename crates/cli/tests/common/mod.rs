//! What the CLI test files share: running the real binary and checking how it ended.
#![allow(dead_code)] // each test file uses its own subset

use std::process::{Command, Output};

/// Runs the asfm binary with `args` (logging at error level only).
pub fn asfm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_asfm"))
        .args(args)
        .env("RUST_LOG", "error")
        .output()
        .expect("the asfm binary runs")
}

/// Runs asfm expecting success; returns stdout.
pub fn ok(args: &[&str]) -> String {
    let out = asfm(args);
    assert!(
        out.status.success(),
        "asfm {args:?} failed ({:?}):\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs asfm expecting failure with exit code 1, no panic and an `error: ` message; returns
/// stderr.
pub fn fails(args: &[&str]) -> String {
    let out = asfm(args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(
        out.status.code(),
        Some(1),
        "asfm {args:?} should exit 1; stderr:\n{stderr}"
    );
    assert!(
        !stderr.contains("panicked"),
        "asfm {args:?} panicked:\n{stderr}"
    );
    assert!(
        stderr.starts_with("error: "),
        "asfm {args:?}: no error message:\n{stderr}"
    );
    stderr
}
