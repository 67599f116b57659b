//! The whole pipeline through the real binary on a reduced nominal satellite, checked against
//! the truth (issue 11: "an end-to-end CLI test on a reduced scene that checks the metrics
//! against stated tolerances").
//!
//! The scene: 800 points, 50 frames of the NMC at θ = 0, seed 1, `segment.k = 12` (22 segments
//! over-split a scene of 800 points into pieces too small to fit). Measured on it (release,
//! 3 s, session 4): misclassification 0.017, 6 / 6 parts, 5 / 5 joints, tree correct,
//! E3D 0.0022, Eâ 0.085°, EJ 0.0021, Eφrange 0.13°, Pgc 0.997. The tolerances are the issue's
//! thresholds for the full scene (misclassification was held to 8 % until rayspace v3 cleaned
//! the main body; it is now the 5 %).
mod common;

#[test]
fn reduced_nominal_satellite_is_recovered_within_tolerances() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let out = dir.path().join("run");
    let out_arg = out.to_string_lossy();
    let mut args = vec!["run", "-q", "--out", &out_arg];
    args.extend(common::REDUCED_SCENE);
    common::ok(&args);
    let e = common::valid_evaluation(&out.join("evaluation.json"));
    let metric = |table: &str, key: &str| -> f64 {
        e[table][key]
            .as_f64()
            .unwrap_or_else(|| panic!("evaluation.json has no number {table}.{key}:\n{e:#}"))
    };
    let checks: [(&str, &str, f64, bool); 9] = [
        // (table, key, bound, true = upper bound)
        ("segmentation", "misclassification", 0.05, true),
        ("reconstruction", "e3d", 0.02, true),
        ("joints", "axis_error_deg", 2.0, true),
        ("joints", "location_error", 0.1, true),
        ("joints", "angle_range_error_deg", 2.0, true),
        ("workspace", "pgc", 0.95, false),
        ("segmentation", "parts_found", 6.0, true),
        ("segmentation", "parts_found", 6.0, false),
        ("chain", "joints_matched", 5.0, false),
    ];
    let failures: Vec<String> = checks
        .iter()
        .filter_map(|&(table, key, bound, upper)| {
            let v = metric(table, key);
            let ok = if upper { v <= bound } else { v >= bound };
            (!ok).then(|| {
                format!(
                    "{table}.{key} = {v} (must be {} {bound})",
                    if upper { "≤" } else { "≥" }
                )
            })
        })
        .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert_eq!(
        e["chain"]["tree_correct"], true,
        "the tree is wrong:\n{e:#}"
    );
    // Counts are integers in evaluation.json (issue 26), not 6.0.
    assert_eq!(e["segmentation"]["parts_truth"], 6, "{e:#}");
    assert_eq!(e["segmentation"]["parts_found"].as_u64(), Some(6), "{e:#}");
    assert_eq!(e["chain"]["joints_truth"], 5, "{e:#}");
}

/// The reduced scene with a tracker's gross errors and twice the noise, defaults only: the
/// screen measures σ and removes the outliers, and the model survives them. Measured (release,
/// session 8): σ̂ 1.014 px for 1, outlier recall 0.996 (precision 0.59: at 50 frames a pass
/// the arm's fast tracks lose good sightings too), misclassification 0.069, 6 / 6 parts, tree
/// correct, Eâ 0.32°, Eφrange 0.35°. Without the screen (before stage version 1), 5 % outliers
/// on the full scene gave 56 % misclassified and 15 parts.
#[test]
fn reduced_satellite_with_gross_outliers_and_unknown_noise() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let out = dir.path().join("run");
    let out_arg = out.to_string_lossy();
    let mut args = vec!["run", "-q", "--no-report", "--out", &out_arg];
    args.extend(common::REDUCED_SCENE);
    args.extend([
        "--set",
        "sim.noise_px=1",
        "--set",
        "sim.outlier_fraction=0.1",
    ]);
    common::ok(&args);
    let e = common::valid_evaluation(&out.join("evaluation.json"));
    let f = |table: &str, key: &str| e[table][key].as_f64().unwrap_or(f64::NAN);
    assert!((f("screen", "noise_ratio") - 1.0).abs() < 0.05, "{e:#}");
    assert!(f("screen", "outlier_recall") >= 0.95, "{e:#}");
    assert!(f("segmentation", "misclassification") <= 0.1, "{e:#}");
    assert_eq!(e["segmentation"]["parts_found"], 6, "{e:#}");
    assert_eq!(e["chain"]["tree_correct"], true, "{e:#}");
    assert!(f("joints", "axis_error_deg") <= 2.0, "{e:#}");
    assert!(f("joints", "angle_range_error_deg") <= 2.0, "{e:#}");
}

/// One reduced random satellite end to end (issue 22): `sim.satellite = "random"`, seed 3 (a
/// bus and a four-link arm, one joint fixed: 4 parts, 3 moving joints, no panel), the reduced
/// scene's 800 points and 50 frames. The method is not tuned on the family yet, so this pins
/// that the family runs through every stage to a complete evaluation scored against its own
/// truth (the generated satellite's parts, joints and size), not the thresholds.
#[test]
fn a_reduced_random_satellite_runs_end_to_end() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let out = dir.path().join("run");
    let out_arg = out.to_string_lossy();
    let mut args = vec!["run", "-q", "--out", &out_arg];
    args.extend(common::REDUCED_SCENE);
    args.extend([
        "--set",
        "sim.satellite=random",
        "--set",
        "sim.satellite_seed=3",
    ]);
    common::ok(&args);
    let e = common::valid_evaluation(&out.join("evaluation.json"));
    assert_eq!(e["segmentation"]["parts_truth"], 4, "{e:#}");
    assert_eq!(e["chain"]["joints_truth"], 3, "{e:#}");
    let size = e["reconstruction"]["scene_size"].as_f64().unwrap_or(0.0);
    assert!((5.0..12.0).contains(&size), "scene size {size}:\n{e:#}");
    for (table, key) in [
        ("segmentation", "misclassification"),
        ("reconstruction", "e3d"),
        ("workspace", "pgc"),
    ] {
        assert!(e[table][key].is_number(), "{table}.{key} missing:\n{e:#}");
    }
    // The run folder's config holds the drawn satellite, so it reruns without the generator.
    let config = std::fs::read_to_string(out.join("config.toml")).expect("config.toml");
    assert!(config.contains("arm_link_1") && config.contains("satellite_seed = 3"));
}
