//! End-to-end tests through the real binary, in temporary run folders.

mod common;
use common::{asfm, fails, ok};

use std::path::{Path, PathBuf};

/// A reduced scene: fast enough for a test, large enough for every stage to have work.
const SMALL: [&str; 4] = ["--set", "sim.points=400", "--set", "sim.frames=30"];

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap()
}

fn status(dir: &Path, stage: &str) -> String {
    manifest(dir)["stages"][stage]["status"]
        .as_str()
        .unwrap_or("absent")
        .to_string()
}

fn artifacts(dir: &Path) -> Vec<(PathBuf, Vec<u8>, std::time::SystemTime)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "asfm"))
        .map(|p| {
            let bytes = std::fs::read(&p).unwrap();
            let mtime = std::fs::metadata(&p).unwrap().modified().unwrap();
            (p, bytes, mtime)
        })
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

#[test]
fn usage_errors_exit_2() {
    assert_eq!(asfm(&["frobnicate"]).status.code(), Some(2));
    assert_eq!(
        asfm(&["run", "--until", "nosuchstage"]).status.code(),
        Some(2)
    );
}

#[test]
fn default_config_is_commented_toml_that_resolves_back() {
    let text = ok(&["config", "--default"]);
    assert!(
        text.contains("# [sim]") && text.contains("noise_px"),
        "{text}"
    );
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("c.toml");
    std::fs::write(&file, &text).unwrap();
    assert_eq!(ok(&["config", "--config", file.to_str().unwrap()]), text);
    let e = fails(&["config", "--default", "--set", "sim.frames=0"]);
    assert!(e.contains("frames"), "{e}");
    let e = fails(&["config", "--default", "--set", "sim.no_such_key=1"]);
    assert!(e.contains("sim.no_such_key"), "{e}");
}

#[test]
fn second_run_is_cached_and_a_set_reruns_only_that_stage_and_later() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let out_s = out.to_str().unwrap();
    let mut args = vec!["run", "--out", out_s, "--until", "segment"];
    args.extend(SMALL);
    ok(&args);
    for stage in ["sim", "rayspace", "segment", "evaluate"] {
        assert_eq!(status(&out, stage), "ran", "{stage} on the first run");
    }
    let before = artifacts(&out);
    assert!(
        before.len() >= 5,
        "expected observations, truth, rayspace, segmentation, evaluation"
    );

    ok(&args);
    for stage in ["sim", "rayspace", "segment", "evaluate"] {
        assert_eq!(status(&out, stage), "cached", "{stage} on the second run");
    }
    assert_eq!(
        artifacts(&out),
        before,
        "a cached run must leave every artifact's bytes and mtime alone"
    );

    // A rayspace parameter: sim stays cached, rayspace and everything after it rerun.
    let mut changed = args.clone();
    changed.extend(["--set", "rayspace.gamma_s_px=50"]);
    ok(&changed);
    assert_eq!(status(&out, "sim"), "cached");
    assert_eq!(status(&out, "rayspace"), "ran");
    assert_eq!(status(&out, "segment"), "ran");
    assert_eq!(status(&out, "evaluate"), "ran");

    // `asfm stage` reruns one stage alone: the other stages' records stay as they were.
    let before = manifest(&out);
    ok(&["stage", "segment", "--run", out_s]);
    let after = manifest(&out);
    assert_eq!(status(&out, "segment"), "ran");
    for stage in ["sim", "rayspace", "evaluate"] {
        assert_eq!(
            before["stages"][stage], after["stages"][stage],
            "`asfm stage segment` touched {stage}"
        );
    }
}

#[test]
fn inspect_names_every_damage_and_never_panics() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut args = vec!["run", "--out", out.to_str().unwrap(), "--until", "sim"];
    args.extend(SMALL);
    let printed = ok(&args);
    assert!(
        printed.contains("visible"),
        "the sim summary is printed:\n{printed}"
    );
    let good = std::fs::read(out.join("observations.asfm")).unwrap();
    let text = ok(&["inspect", out.join("observations.asfm").to_str().unwrap()]);
    assert!(text.contains("kind:           observations"), "{text}");
    let json: serde_json::Value = serde_json::from_str(&ok(&[
        "inspect",
        "--json",
        out.join("truth.asfm").to_str().unwrap(),
    ]))
    .unwrap();
    assert_eq!(json["kind"], "truth");

    let write = |name: &str, bytes: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let truncated = write("truncated.asfm", &good[..good.len() / 2]);
    assert!(fails(&["inspect", truncated.to_str().unwrap()]).contains("truncated"));
    let mut flipped = good.clone();
    let at = good.len() - 100;
    flipped[at] ^= 0x20;
    let flipped = write("flipped.asfm", &flipped);
    assert!(fails(&["inspect", flipped.to_str().unwrap()]).contains("checksum"));
    let other = out.join("truth.asfm");
    let e = fails(&["inspect", "--kind", "observations", other.to_str().unwrap()]);
    assert!(e.contains("`truth`") && e.contains("`observations`"), "{e}");
    let random = write(
        "random.bin",
        &(0..4096u32)
            .map(|i| (i * 7919 % 251) as u8)
            .collect::<Vec<_>>(),
    );
    assert!(fails(&["inspect", random.to_str().unwrap()]).contains("not an asfm"));
    let mut newer = good.clone();
    newer[4] = 9;
    let newer = write("newer.asfm", &newer);
    assert!(fails(&["inspect", newer.to_str().unwrap()]).contains("newer"));
    let e = fails(&["inspect", dir.path().join("absent.asfm").to_str().unwrap()]);
    assert!(e.contains("absent.asfm"), "{e}");
}
