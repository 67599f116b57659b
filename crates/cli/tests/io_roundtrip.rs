//! sim → `asfm export --format csv` → `asfm import` → `asfm run` gives the same evaluation as
//! the simulated run (issue 12), through the real binary on a reduced scene.

mod common;
use common::ok;

use std::path::Path;

/// Every numeric leaf of a JSON object, by dotted key.
fn leaves(v: &serde_json::Value, prefix: &str, out: &mut Vec<(String, Option<f64>)>) {
    if let Some(map) = v.as_object() {
        for (k, x) in map {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            if x.is_object() {
                leaves(x, &key, out);
            } else if x.is_number() || x.is_null() {
                out.push((key, x.as_f64()));
            }
        }
    }
}

/// Metrics that score against the truth's joints: a labels-only truth has none, so the
/// imported run reports 0 joints there by construction.
const NEED_TRUE_JOINTS: [&str; 3] = [
    "chain.joints_matched",
    "chain.joints_truth",
    "chain.tree_correct",
];

#[test]
fn sim_export_import_run_reproduces_the_simulated_evaluation() {
    let dir = tempfile::tempdir().unwrap();
    let d = |name: &str| dir.path().join(name).to_string_lossy().into_owned();
    let (sim, csv, imported) = (d("sim"), d("csv"), d("imported"));
    let small = ["--set", "sim.points=150", "--set", "sim.frames=20"];
    let sim_eval: serde_json::Value =
        serde_json::from_str(&ok(
            &[&["-q", "run", "--out", &sim, "--json"], &small[..]].concat()
        ))
        .unwrap();
    ok(&["export", "--run", &sim, "--format", "csv", "--out", &csv]);
    for f in ["tracks.csv", "cameras.csv", "labels.csv"] {
        assert!(Path::new(&csv).join(f).exists(), "{f} not exported");
    }
    let summary = ok(&[
        "import",
        "--tracks",
        &format!("{csv}/tracks.csv"),
        "--cameras",
        &format!("{csv}/cameras.csv"),
        "--labels",
        &format!("{csv}/labels.csv"),
        "--out",
        &imported,
    ]);
    assert!(summary.contains("20 frames × 150 points"), "{summary}");
    // Every stage after sim runs with the same (default) parameters in both folders.
    let imp_eval: serde_json::Value =
        serde_json::from_str(&ok(&["-q", "run", "--out", &imported, "--json"])).unwrap();

    let (mut a, mut b) = (vec![], vec![]);
    leaves(&sim_eval, "", &mut a);
    leaves(&imp_eval, "", &mut b);
    let sim_value = |k: &str| a.iter().find(|(key, _)| key == k).and_then(|(_, v)| *v);
    let mut compared = vec![];
    let mut max_diff = 0.0f64;
    for (key, value) in &b {
        if key.starts_with("timing_s.") || NEED_TRUE_JOINTS.contains(&key.as_str()) {
            continue;
        }
        let Some(value) = value else { continue };
        let Some(expected) = sim_value(key) else {
            panic!("{key} = {value} after import but absent from the simulated run");
        };
        let diff = (value - expected).abs();
        max_diff = max_diff.max(diff);
        assert!(
            diff <= 1e-9 * expected.abs().max(1.0),
            "{key}: simulated {expected}, after the round trip {value}"
        );
        compared.push(key.clone());
    }
    eprintln!(
        "round trip: {} metrics compared, max |difference| {max_diff:e}",
        compared.len()
    );
    for must in [
        "segmentation.misclassification",
        "segmentation.ari",
        "segmentation.purity",
        "rayspace.stationary_precision",
        "reconstruction.reprojection_rms_px",
        "chain.joints_found",
    ] {
        assert!(compared.iter().any(|k| k == must), "{must} not compared");
    }

    // Every stage recomputed on the imported observations made the same payload.
    for name in [
        "rayspace",
        "segmentation",
        "rigid",
        "merged",
        "chain",
        "model",
    ] {
        let h = |run: &str| {
            asfm_io::read_header(&Path::new(run).join(format!("{name}.asfm")))
                .unwrap()
                .payload_digest
        };
        assert_eq!(h(&sim), h(&imported), "{name} differs after the round trip");
    }
}
