//! What the CLI test files share: running the real binary and checking how it ended.
#![allow(dead_code)] // each test file uses its own subset

use std::process::{Command, Output};

/// The reduced nominal scene of the end-to-end tests: 800 points, 50 frames of the NMC,
/// `segment.k = 12` (22 segments over-split so small a scene).
pub const REDUCED_SCENE: [&str; 6] = [
    "--set",
    "sim.points=800",
    "--set",
    "sim.frames=50",
    "--set",
    "segment.k=12",
];

/// A sweep file of 2 × 2 runs (both routes × θ ∈ {0°, 30°}) on a reduced scene with cheap
/// stages, named `name`: for tests of the sweep machinery, not of the metrics.
pub fn tiny_sweep(name: &str) -> String {
    format!("name = \"{name}\"\n{}", TINY_SWEEP_BODY)
}

const TINY_SWEEP_BODY: &str = r#"[base.sim]
points = 200
frames = 16
[base.segment]
k = 6
[base.rigid]
init_seeds = 200
[base.merge.rigid]
init_seeds = 200
[base.merge.trial_rigid]
init_seeds = 50
[base.evaluate]
grid_m = 10
sweep_steps = 3
[[axis]]
key = "sim.route"
values = ["nmc", "flyby"]
[[axis]]
key = "sim.theta_deg"
values = [0, 30]
"#;

/// A JSON file's value (panics naming the file when it cannot be read).
pub fn json(path: &std::path::Path) -> serde_json::Value {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_slice(&bytes).unwrap()
}

/// A path as an argument.
pub fn s(p: &std::path::Path) -> &str {
    p.to_str().unwrap()
}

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

/// The JSON Schema of evaluation.json (docs/evaluation.schema.json).
pub fn evaluation_schema() -> serde_json::Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../docs/evaluation.schema.json"
    );
    let text = std::fs::read_to_string(path).expect("docs/evaluation.schema.json");
    serde_json::from_str(&text).expect("the schema is JSON")
}

/// Reads a run's evaluation.json, checks it against docs/evaluation.schema.json (panicking with
/// every violation and where it is) and returns it.
pub fn valid_evaluation(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{} cannot be read: {e}", path.display()));
    let value: serde_json::Value = serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("{} is not JSON: {e}", path.display()));
    let validator = jsonschema::validator_for(&evaluation_schema()).expect("a valid JSON Schema");
    let errors: Vec<String> = validator
        .iter_errors(&value)
        .map(|e| format!("{} at {}", e, e.instance_path()))
        .collect();
    assert!(
        errors.is_empty(),
        "{} does not follow docs/evaluation.schema.json:\n{}\n{text}",
        path.display(),
        errors.join("\n")
    );
    value
}
