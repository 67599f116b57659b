//! The camera-less path through the real binary: a simulated satellite without cameras, the
//! "success on nothing" guard, and `asfm hopkins`.

mod common;
use common::{fails, ok};
use std::path::Path;

#[test]
fn a_simulated_satellite_without_cameras_runs_the_cameraless_stages() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("cl").to_string_lossy().into_owned();
    let out = ok(&[
        "-q",
        "run",
        "--out",
        &run,
        "--set",
        "sim.camera=unknown",
        "--set",
        "sim.projection=affine",
        "--set",
        "sim.points=300",
        "--set",
        "sim.frames=30",
        "--until",
        "segment",
        "--json",
    ]);
    let eval: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(eval["segmentation"]["points"].is_number(), "{eval}");
    assert!(eval["timing_s"].get("rayspace").is_none(), "{eval}");
    let inspect = ok(&["inspect", &format!("{run}/segmentation.asfm")]);
    assert!(inspect.contains("rsim"), "{inspect}");
    let obs = ok(&["inspect", &format!("{run}/observations.asfm")]);
    assert!(obs.contains("camera=unknown"), "{obs}");
}

#[test]
fn a_segmentation_of_nothing_is_an_error_that_names_why() {
    // Four frames: every track is shorter than segment.min_common_frames = 5, so the stage
    // labels no track and the run must not report success. The tracks are also too short to
    // measure their noise: screen says so first, and with σ given segment is reached.
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("nothing").to_string_lossy().into_owned();
    let args = [
        "-q",
        "run",
        "--out",
        &run,
        "--set",
        "sim.camera=unknown",
        "--set",
        "sim.points=200",
        "--set",
        "sim.frames=4",
    ];
    let err = fails(&args);
    assert!(
        err.contains("cannot measure the noise") && err.contains("screen.noise_px"),
        "{err}"
    );
    let mut given = args.to_vec();
    given.extend(["--set", "screen.noise_px=0.5"]);
    let err = fails(&given);
    assert!(
        err.contains("segment did nothing") && err.contains("labeled 0 of 200 tracks"),
        "{err}"
    );
}

#[test]
fn hopkins_command_prints_the_table_and_the_published_figures() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("two_body");
    std::fs::create_dir_all(&seq).unwrap();
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/hopkins_two_body.mat"),
        seq.join("two_body_truth.mat"),
    )
    .unwrap();
    let out = ok(&["hopkins", &dir.path().to_string_lossy()]);
    assert!(out.contains("two_body"), "{out}");
    assert!(out.contains("RSIM (Ji, Salzmann & Li 2015)"), "{out}");
    assert!(out.contains("motion count found: 1 of 1"), "{out}");
    let line = out.lines().find(|l| l.starts_with("two_body")).unwrap();
    assert!(
        line.contains(" 0.00 %"),
        "two independent affine bodies: {line}"
    );
    let auto = ok(&["hopkins", &dir.path().to_string_lossy(), "--k", "auto"]);
    assert!(auto.contains("k = auto"), "{auto}");
    let err = fails(&["hopkins", &dir.path().join("nope").to_string_lossy()]);
    assert!(err.contains("cannot read the folder"), "{err}");
}
