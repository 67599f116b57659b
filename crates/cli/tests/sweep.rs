//! `asfm sweep` end to end through the real binary: a 2 × 2 sweep of a reduced scene with
//! `--jobs 2`, its resumption from the cache, `--emit-jobs` and `--collect`.

mod common;
use common::{asfm, json, ok, s};

use std::path::Path;
use std::process::Command;

const RUNS: [&str; 4] = [
    "route=nmc+theta_deg=0",
    "route=nmc+theta_deg=30",
    "route=flyby+theta_deg=0",
    "route=flyby+theta_deg=30",
];

/// The summary rows without what depends on the invocation (status, wall time).
fn stable_rows(summary: &serde_json::Value) -> Vec<serde_json::Value> {
    summary["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let mut r = r.clone();
            let o = r.as_object_mut().unwrap();
            o.remove("status");
            o.remove("wall_s");
            r
        })
        .collect()
}

fn stage_statuses(run: &Path) -> Vec<String> {
    let m = json(&run.join("manifest.json"));
    m["stages"]
        .as_object()
        .unwrap()
        .values()
        .map(|s| s["status"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn a_sweep_runs_resumes_emits_jobs_and_collects() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("tiny.toml");
    std::fs::write(&file, common::tiny_sweep("tiny")).unwrap();
    let out = tmp.path().join("sweep");

    // 1. The sweep, two runs at once.
    ok(&["sweep", "--file", s(&file), "--out", s(&out), "--jobs", "2"]);
    let first = json(&out.join("summary.json"));
    let runs = first["runs"].as_array().unwrap();
    let names: Vec<&str> = runs.iter().map(|r| r["run"].as_str().unwrap()).collect();
    assert_eq!(names, RUNS, "one row per run, first axis slowest");
    // index.html (issue 26): the summary table links to every run's own report.html.
    let index = std::fs::read_to_string(out.join("index.html")).expect("index.html");
    for name in RUNS {
        let link = format!("runs/{name}/report.html");
        assert!(
            index.contains(&format!("href=\"{link}\"")),
            "no link to {link}"
        );
        assert!(out.join(&link).exists(), "{link} was not written");
    }
    assert!(
        index.contains("data:image/png;base64,"),
        "the sweep figures are not inlined"
    );
    let expected_axes = [("nmc", 0), ("nmc", 30), ("flyby", 0), ("flyby", 30)];
    for (r, (route, theta)) in runs.iter().zip(expected_axes) {
        assert_eq!(r["axes"]["sim.route"], route, "{r}");
        assert_eq!(r["axes"]["sim.theta_deg"], theta, "{r}");
        assert_eq!(r["status"], "ran", "{r}");
        assert!(
            r["score"]
                .as_f64()
                .is_some_and(|x| (0.0..=1.0).contains(&x))
        );
        assert!(r["pass"].is_boolean());
        assert!(r["run_time_s"].as_f64().is_some_and(|t| t > 0.0));
        // Every metric of the run's own evaluation is in its row.
        let dir = out.join("runs").join(r["run"].as_str().unwrap());
        let eval = common::valid_evaluation(&dir.join("evaluation.json"));
        assert_eq!(r["metrics"], eval, "{}", dir.display());
        // Each run folder holds the configuration its axis values make.
        let config = std::fs::read_to_string(dir.join("config.toml")).unwrap();
        assert!(config.contains(&format!("route = \"{route}\"")), "{config}");
        assert!(
            config.contains(&format!("theta_deg = {theta}.0")),
            "{config}"
        );
        assert!(config.contains("points = 200"), "{config}");
    }
    assert!(first["wall_s"].as_f64().is_some_and(|t| t > 0.0));
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 5, "{csv}");
    let header: Vec<&str> = lines[0].split(',').collect();
    for col in [
        "run",
        "sim.route",
        "sim.theta_deg",
        "status",
        "pass",
        "score",
        "run_time_s",
        "reconstruction.e3d",
        "workspace.pgc",
    ] {
        assert!(
            header.contains(&col),
            "summary.csv has no column {col}: {header:?}"
        );
    }
    assert!(
        lines[3].starts_with("route=flyby+theta_deg=0,flyby,0,ran,"),
        "{}",
        lines[3]
    );
    for fig in ["overview", "score", "reconstruction_e3d"] {
        let png = std::fs::read(out.join("figures").join(format!("{fig}.png"))).unwrap();
        assert!(png.starts_with(b"\x89PNG"), "{fig}.png");
        assert!(out.join("figures").join(format!("{fig}.svg")).exists());
    }

    // 2. Again: every run comes from the cache, the results are the same.
    let evaluation = out.join("runs").join(RUNS[0]).join("evaluation.asfm");
    let made = std::fs::metadata(&evaluation).unwrap().modified().unwrap();
    ok(&["sweep", "--file", s(&file), "--out", s(&out), "--jobs", "2"]);
    let second = json(&out.join("summary.json"));
    for r in second["runs"].as_array().unwrap() {
        assert_eq!(r["status"], "cached", "{r}");
        let dir = out.join("runs").join(r["run"].as_str().unwrap());
        assert!(
            stage_statuses(&dir).iter().all(|s| s == "cached"),
            "{}: {:?}",
            dir.display(),
            stage_statuses(&dir)
        );
    }
    assert_eq!(
        std::fs::metadata(&evaluation).unwrap().modified().unwrap(),
        made
    );
    assert_eq!(stable_rows(&first), stable_rows(&second));

    // 3. --collect rebuilds the same summary from the run folders.
    std::fs::remove_file(out.join("summary.json")).unwrap();
    std::fs::remove_file(out.join("summary.csv")).unwrap();
    ok(&["sweep", "--collect", s(&out)]);
    let collected = json(&out.join("summary.json"));
    assert!(
        collected["runs"]
            .as_array()
            .unwrap()
            .iter()
            .all(|r| r["status"] == "collected")
    );
    assert_eq!(stable_rows(&first), stable_rows(&collected));
    assert!(out.join("summary.csv").exists());

    // 4. --emit-jobs into a fresh folder: one command per run; running one reproduces that
    //    run of the sweep exactly.
    let cluster = tmp.path().join("cluster");
    let jobs = tmp.path().join("jobs.txt");
    ok(&[
        "sweep",
        "--file",
        s(&file),
        "--out",
        s(&cluster),
        "--emit-jobs",
        s(&jobs),
    ]);
    let commands = std::fs::read_to_string(&jobs).unwrap();
    let commands: Vec<&str> = commands.lines().collect();
    assert_eq!(commands.len(), RUNS.len(), "{commands:?}");
    for (c, name) in commands.iter().zip(RUNS) {
        assert!(c.contains(" run --out ") && c.contains(name), "{c}");
        let config = cluster.join("runs").join(name).join("config.toml");
        assert!(config.exists(), "{} was not written", config.display());
    }
    assert!(
        !cluster
            .join("runs")
            .join(RUNS[3])
            .join("manifest.json")
            .exists()
    );
    let line = commands[3];
    let status = Command::new("sh")
        .args(["-c", line])
        .current_dir(tmp.path().parent().unwrap())
        .env("RUST_LOG", "error")
        .status()
        .unwrap();
    assert!(status.success(), "{line}");
    // Every metric but the stage wall times.
    let metrics = |dir: &Path| {
        let mut e = json(&dir.join("runs").join(RUNS[3]).join("evaluation.json"));
        e.as_object_mut().unwrap().remove("timing_s");
        e
    };
    let (reproduced, original) = (metrics(&cluster), metrics(&out));
    assert!(original["reconstruction"]["e3d"].is_number(), "{original}");
    assert_eq!(
        reproduced, original,
        "the emitted command reproduces the run"
    );

    // Collecting the partly run cluster folder: one row collected, three missing, exit 1.
    let partial = asfm(&["sweep", "--collect", s(&cluster)]);
    assert_eq!(partial.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&partial.stderr).contains("3 of 4 runs have no evaluation"));
    let summary = json(&cluster.join("summary.json"));
    let statuses: Vec<&str> = summary["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["status"].as_str().unwrap())
        .collect();
    assert_eq!(statuses, ["missing", "missing", "missing", "collected"]);
}

#[test]
fn presets_print_as_editable_sweep_files() {
    let text = ok(&["sweep", "--preset", "illumination", "--print"]);
    assert!(text.contains("name = \"illumination\""), "{text}");
    assert!(text.contains("key = \"sim.route\"") && text.contains("key = \"sim.theta_deg\""));
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("illum.toml");
    std::fs::write(&file, &text).unwrap();
    let again = ok(&["sweep", "--file", s(&file), "--print"]);
    assert_eq!(
        text, again,
        "the printed preset reads back as the same sweep"
    );
    let completion = ok(&["sweep", "--preset", "nmc-completion", "--print"]);
    assert!(completion.contains("0.375") && completion.contains("route = \"nmc\""));
    let bad = asfm(&["sweep", "--preset", "nope", "--print"]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("illumination"));
    let bad_set = asfm(&[
        "sweep",
        "--preset",
        "illumination",
        "--set",
        "sim.nope=1",
        "--print",
    ]);
    assert_eq!(bad_set.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad_set.stderr).contains("sim.nope"));
}
