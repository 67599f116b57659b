//! Issue 26 through the real binary on the reduced nominal satellite of e2e.rs: `asfm run`
//! writes a self-contained report.html (every section and figure, no external reference) and
//! `--no-report` does not; `asfm export --format gltf` writes a .glb whose animated joint
//! angles equal model.asfm's to 1e-6.
//!
//! The browser and validator checks need Node.js, Debian's chromium and the npm packages of
//! tools/report-check; without them these parts print why they are skipped, unless
//! `ASFM_REQUIRE_BROWSER=1` (set by .ci/run, which installs them), where they must run.

mod common;
use common::ok;

use asfm_types::{ArticulatedModel, JointKind};
use std::path::{Path, PathBuf};
use std::process::Command;

fn tools_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/report-check")
}

/// Node.js with the report-check packages and a chromium, or why not.
fn browser_tools() -> Result<(), String> {
    let node = Command::new("node").arg("--version").output();
    if !node.is_ok_and(|o| o.status.success()) {
        return Err("no `node` on PATH".into());
    }
    if !tools_dir().join("node_modules/playwright-core").is_dir() {
        return Err("tools/report-check has no node_modules (npm ci there)".into());
    }
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    if !Path::new(&chromium).exists() {
        return Err(format!("no chromium at {chromium}"));
    }
    Ok(())
}

/// Whether the browser checks can run; panics when they are required and cannot.
fn browser_or_skip(what: &str) -> bool {
    match browser_tools() {
        Ok(()) => true,
        Err(why) if std::env::var("ASFM_REQUIRE_BROWSER").is_ok_and(|v| v == "1") => {
            panic!("{what}: required by ASFM_REQUIRE_BROWSER=1 but {why}")
        }
        Err(why) => {
            eprintln!("skipping {what}: {why}");
            false
        }
    }
}

fn node(script: &str, args: &[&Path]) -> (bool, String) {
    let out = Command::new("node")
        .arg(tools_dir().join(script))
        .args(args)
        .output()
        .expect("node runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

#[test]
fn run_writes_a_self_contained_report_and_exports_an_animated_gltf() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let run_s = run.to_str().unwrap();
    let mut args = vec!["-q", "run", "--out", run_s];
    args.extend(common::REDUCED_SCENE);
    ok(&args);
    common::valid_evaluation(&run.join("evaluation.json"));

    // The report: every section, every figure inline, nothing fetched from outside.
    let html = std::fs::read_to_string(run.join("report.html")).expect("report.html written");
    for id in [
        "evaluation",
        "stages",
        "warnings",
        "tree",
        "angles",
        "view3d",
        "figures",
    ] {
        assert!(
            html.contains(&format!("<section id=\"{id}\">")),
            "no {id} section"
        );
    }
    let figures: Vec<String> = std::fs::read_dir(run.join("figures"))
        .unwrap()
        .filter_map(|e| {
            let p = e.ok()?.path();
            let stem = p.file_stem()?.to_string_lossy().into_owned();
            (p.extension()? == "png").then_some(stem)
        })
        .collect();
    assert!(figures.len() >= 5, "figures: {figures:?}");
    for f in &figures {
        assert!(
            html.contains(&format!("<img alt=\"{f}\" src=\"data:image/png;base64,")),
            "figure {f} is not inlined"
        );
    }
    for external in ["src=\"http", "href=\"http", "src=\"//", "<link "] {
        assert!(
            !html.contains(external),
            "the page refers outside: {external}"
        );
    }
    assert_eq!(
        html.matches("<model-viewer ").count(),
        2,
        "recovered and truth views"
    );
    assert!(html.contains("misclassification") && html.contains("tree correct"));

    // --no-report leaves no page.
    let quiet = dir.path().join("quiet");
    let mut args = vec!["-q", "run", "--no-report", "--out", quiet.to_str().unwrap()];
    args.extend(["--until", "sim"]);
    ok(&args);
    assert!(
        !quiet.join("report.html").exists(),
        "--no-report wrote a page"
    );
    // `asfm report` writes it on demand.
    std::fs::remove_file(run.join("report.html")).unwrap();
    let said = ok(&["report", "--run", run_s]);
    assert!(said.contains("report.html") && run.join("report.html").exists());

    // The glTF export: the animated angles are the model's.
    let glb = dir.path().join("model.glb");
    ok(&[
        "export",
        "--run",
        run_s,
        "--format",
        "gltf",
        "--out",
        glb.to_str().unwrap(),
    ]);
    let bytes = std::fs::read(&glb).unwrap();
    let (_, model): (_, ArticulatedModel) =
        asfm_io::read_artifact(&run.join("model.asfm")).unwrap();
    let angles = asfm_io::glb::revolute_angles(&bytes).expect("the glb parses back");
    let revolute = model
        .joints
        .iter()
        .filter(|j| j.kind == JointKind::Revolute)
        .count();
    assert_eq!(
        angles.len(),
        revolute,
        "one animated joint per revolute joint"
    );
    assert!(revolute >= 5, "the model has {revolute} revolute joints");
    let tau = std::f64::consts::TAU;
    let mut worst = 0.0f64;
    for (j, a) in &angles {
        let truth = &model.joints[*j].angles;
        assert_eq!(a.len(), truth.len(), "joint {j}: one key per frame");
        for (x, y) in a.iter().zip(truth) {
            let d = x - y;
            worst = worst.max((d - tau * (d / tau).round()).abs());
        }
    }
    assert!(
        worst < 1e-6,
        "animated angles differ from the model's by {worst} rad"
    );

    if browser_or_skip("the Khronos glTF validator") {
        let (passed, text) = node("validate-glb.mjs", &[&glb]);
        assert!(passed, "gltf-validator rejects the export:\n{text}");
        assert!(text.contains(": 0 errors"), "{text}");
    }
    if browser_or_skip("the headless Chromium report check") {
        let shot = dir.path().join("report-3d.png");
        let (passed, text) = node("check-report.mjs", &[&run, &shot]);
        assert!(passed, "the report fails in Chromium:\n{text}");
        if let Ok(keep) = std::env::var("ASFM_REPORT_SCREENSHOT") {
            std::fs::copy(&shot, keep).unwrap();
        }
    }
}
