//! `asfm import --mat` on the Hopkins-style fixtures, then `asfm run` (segment in LSA mode,
//! then factor), and failed imports that write nothing.

mod common;
use common::{fails, ok};

use std::path::{Path, PathBuf};

fn fixture(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

#[test]
fn import_mat_then_run_segments_the_two_bodies() {
    let dir = tempfile::tempdir().unwrap();
    for file in ["hopkins_two_body.mat", "hopkins_two_body_compressed.mat"] {
        let run = dir.path().join(file).to_string_lossy().into_owned();
        let summary = ok(&["import", "--mat", &fixture(file), "--out", &run]);
        assert!(
            summary.contains("12 frames × 44 points") && summary.contains("labels given"),
            "{summary}"
        );
        if file == "hopkins_two_body.mat" {
            assert!(summary.contains("`K`"), "K not reported: {summary}");
        }
        // Hopkins benchmarks give the number of motions: two bodies, k = 2.
        let eval: serde_json::Value = serde_json::from_str(&ok(&[
            "-q",
            "run",
            "--out",
            &run,
            "--set",
            "segment.k=2",
            "--json",
        ]))
        .unwrap();
        // The file in the run folder says the same and follows the schema.
        let written = common::valid_evaluation(&Path::new(&run).join("evaluation.json"));
        assert_eq!(written, eval, "--json and evaluation.json differ");
        let seg = &eval["segmentation"];
        let miss = seg["misclassification"]
            .as_f64()
            .unwrap_or_else(|| panic!("no misclassification reported: {eval}"));
        assert_eq!(seg["points"], 44, "{eval}");
        assert_eq!(seg["parts_truth"], 2, "{eval}");
        // Two independent affine motions, 0.2 px noise: LSA separates them.
        assert!(miss <= 0.05, "misclassification {miss}: {eval}");
        // Camera stages are skipped, the affine factorization runs.
        assert!(eval["timing_s"]["factor"].is_number(), "{eval}");
        assert!(eval["timing_s"].get("rayspace").is_none(), "{eval}");
    }
}

fn entries(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .map(|r| r.filter_map(|e| e.ok()).map(|e| e.path()).collect())
        .unwrap_or_default()
}

#[test]
fn a_failed_import_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let out_s = out.to_string_lossy().into_owned();
    let bytes = std::fs::read(fixture("hopkins_two_body_compressed.mat")).unwrap();
    let cut = dir.path().join("cut.mat");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = fails(&["import", "--mat", &cut.to_string_lossy(), "--out", &out_s]);
    assert!(
        e.contains("cut.mat") && e.contains("variable `y`") && e.contains("truncated"),
        "{e}"
    );
    assert!(!out.exists(), "a failed import created {}", out.display());

    let tracks = dir.path().join("tracks.csv");
    std::fs::write(&tracks, "frame,point,u,v\n0,1,2,3\n0,1,4,5\n").unwrap();
    let e = fails(&[
        "import",
        "--tracks",
        &tracks.to_string_lossy(),
        "--out",
        &out_s,
    ]);
    assert!(
        e.contains("tracks.csv:2") && e.contains("(line 3)") && e.contains("duplicate"),
        "{e}"
    );
    assert!(!out.exists());

    // Into an existing folder: nothing is added or replaced either.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "x").unwrap();
    fails(&["import", "--mat", &cut.to_string_lossy(), "--out", &out_s]);
    assert_eq!(entries(&out), vec![out.join("keep.txt")]);
}

#[test]
fn importing_over_an_earlier_run_removes_its_results() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    std::fs::create_dir_all(&out).unwrap();
    for stale in [
        "model.asfm",
        "segmentation.asfm",
        "evaluation.json",
        "report.html",
    ] {
        std::fs::write(out.join(stale), "from an earlier run").unwrap();
    }
    std::fs::write(out.join("notes.txt"), "the user's").unwrap();
    ok(&[
        "import",
        "--mat",
        &fixture("hopkins_two_body.mat"),
        "--out",
        &out.to_string_lossy(),
    ]);
    let mut names: Vec<String> = entries(&out)
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "manifest.json",
            "notes.txt",
            "observations.asfm",
            "truth.asfm"
        ]
    );
}
