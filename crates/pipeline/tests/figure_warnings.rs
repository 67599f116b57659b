//! A run never dies on a figure (issue 21): a model with no joint runs to the end, the figures
//! that cannot be drawn are skipped with a warning in the run report and manifest.json, and
//! evaluation.json is written.

use asfm_pipeline::{Config, Manifest, RunOptions, Silent, StageName, run};

/// A small scene whose joints are all fixed: one effective part, so chain and articulate find
/// no joint and the joint-angle figure has nothing to draw.
fn jointless() -> Config {
    let mut config = Config::default();
    config.sim.points = 300;
    config.sim.frames = 20;
    for j in &mut config.sim.satellite.joints {
        j.start_rad = 0.0;
        j.end_rad = 0.0;
    }
    config
}

#[test]
fn a_model_with_no_joints_runs_to_the_end_with_warnings() {
    let dir = tempfile::tempdir().unwrap();
    let options = RunOptions {
        out: dir.path().join("run"),
        // The stages before chain from the truth (one part), so the test is quick; chain,
        // articulate and evaluate run for real.
        oracles: vec![
            StageName::Rayspace,
            StageName::Segment,
            StageName::Rigid,
            StageName::Merge,
        ],
        ..Default::default()
    };
    let report = run(&jointless(), &options, &Silent).expect("the run ends without error");
    assert!(report.evaluation.is_some());
    let has = |words: &str| report.warnings.iter().any(|w| w.contains(words));
    assert!(
        has("articulate: the model has no joint"),
        "{:?}",
        report.warnings
    );
    assert!(
        has("evaluate: figure joint_angles skipped"),
        "{:?}",
        report.warnings
    );
    let out = &options.out;
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("evaluation.json")).unwrap()).unwrap();
    assert_eq!(json["chain"]["joints_found"], 0, "{json}");
    let manifest = Manifest::load(&out.join("manifest.json")).unwrap();
    assert_eq!(manifest.warnings, report.warnings);
    assert!(!out.join("figures/joint_angles.png").exists());
    assert!(out.join("figures/fig5b_parts.png").exists());

    // A second run is all cache hits and reports the same warnings (kept per stage).
    let again = run(&jointless(), &options, &Silent).unwrap();
    assert!(
        again
            .outcomes
            .iter()
            .all(|o| o.status == asfm_pipeline::StageStatus::Cached)
    );
    assert_eq!(again.warnings, report.warnings);
}

#[test]
fn manifests_written_before_warnings_still_load() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("manifest.json");
    std::fs::write(
        &path,
        r#"{"asfm_version":"0.1.0","origin":"sim","stages":{"sim":{"key":"k","stage_version":1,
        "params_digest":"d","inputs":{},"outputs":{},"status":"ran","time_s":1.0}}}"#,
    )
    .unwrap();
    let m = Manifest::load(&path).unwrap();
    assert!(m.warnings.is_empty());
    assert!(m.stages["sim"].warnings.is_empty());
}
