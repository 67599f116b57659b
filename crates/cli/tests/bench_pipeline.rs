//! `asfm bench-pipeline` through the real binary on two tiny scenes: the table, the CSV and
//! the figure are written, the numbers are those of the runs (positive times whose stage sum
//! fits in the wall time, a plausible peak memory, the sightings the observations hold), and
//! a run past its time limit is a row that says so rather than an error.

mod common;
use common::{fails, ok};

use std::collections::BTreeMap;
use std::path::Path;

/// Cheap stages: the benchmark machinery is under test, not the pipeline's results.
const CHEAP: [&str; 12] = [
    "--set",
    "segment.k=6",
    "--set",
    "rigid.init_seeds=200",
    "--set",
    "merge.rigid.init_seeds=200",
    "--set",
    "merge.trial_rigid.init_seeds=50",
    "--set",
    "evaluate.grid_m=10",
    "--set",
    "evaluate.sweep_steps=3",
];

/// bench.csv as one map per row.
fn csv_rows(path: &Path) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().expect("a header").split(',').collect();
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            assert!(cells.len() >= head.len(), "short row {l:?} for {head:?}");
            head.iter()
                .zip(cells)
                .map(|(h, c)| (h.to_string(), c.to_string()))
                .collect()
        })
        .collect()
}

fn num(row: &BTreeMap<String, String>, key: &str) -> f64 {
    row.get(key)
        .unwrap_or_else(|| panic!("no column {key} in {row:?}"))
        .parse()
        .unwrap_or_else(|e| panic!("{key} = {:?}: {e}", row[key]))
}

/// The visible sightings `asfm inspect` reports for an observations file.
fn inspected_sightings(obs: &Path) -> usize {
    let out = ok(&["inspect", "--json", obs.to_str().unwrap()]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let line = v["summary"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|l| l.as_str())
        .find_map(|l| l.strip_prefix("visible sightings: "))
        .unwrap_or_else(|| panic!("no sightings line in {v}"))
        .to_string();
    line.split_whitespace().next().unwrap().parse().unwrap()
}

#[test]
fn bench_pipeline_writes_the_table_csv_and_figure_of_its_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("bench");
    let mut args = vec![
        "-q",
        "bench-pipeline",
        "--sizes",
        "200x16,300x30",
        "--runs",
        "1",
        "--keep-runs",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(CHEAP);
    ok(&args);

    let rows = csv_rows(&out.join("bench.csv"));
    assert_eq!(rows.len(), 2, "one row per kind: {rows:?}");
    let stages = [
        "sim",
        "screen",
        "rayspace",
        "segment",
        "rigid",
        "merge",
        "chain",
        "articulate",
        "evaluate",
    ];
    let mut sightings = Vec::new();
    for (row, (kind, points, frames)) in rows.iter().zip([("200x16", 200, 16), ("300x30", 300, 30)])
    {
        assert_eq!(row["kind"], kind);
        assert_eq!(row["status"], "ok", "{row:?}");
        assert_eq!(num(row, "points"), points as f64);
        assert_eq!(num(row, "frames"), frames as f64);
        let wall = num(row, "wall_s");
        assert!(wall > 0.0, "{kind}: wall {wall}");
        let mut sum = 0.0;
        for s in stages {
            let t = num(row, &format!("{s}_s"));
            assert!(t > 0.0, "{kind}: stage {s} took {t} s");
            sum += t;
        }
        assert!(
            sum <= wall,
            "{kind}: the stages took {sum} s in all, more than the run's wall time {wall} s"
        );
        let rss = num(row, "max_rss_mib");
        assert!(
            (2.0..4096.0).contains(&rss),
            "{kind}: peak RSS {rss} MiB is not that of a small run"
        );
        let n = num(row, "sightings") as usize;
        let obs = out.join("runs").join(format!("{kind}-0/observations.asfm"));
        assert_eq!(n, inspected_sightings(&obs), "{kind}: sightings");
        assert!(n > 0 && n <= points * frames, "{kind}: {n} sightings");
        sightings.push(n);
    }
    assert!(sightings[1] > sightings[0], "{sightings:?}");

    let readme = std::fs::read_to_string(out.join("README.md")).unwrap();
    for needle in [
        "| run | points × frames | sightings |",
        "| 200x16 (nmc) | 200 × 16 |",
        "| 300x30 (nmc) | 300 × 30 |",
        "load average",
        "| merge | ",
        "| total (wall) | ",
        "![time against sightings, log-log](bench.png)",
    ] {
        assert!(
            readme.contains(needle),
            "README.md lacks {needle:?}:\n{readme}"
        );
    }
    // Two sizes: every stage has a fitted slope (a number, not the dash of one size).
    let total = readme
        .lines()
        .find(|l| l.starts_with("| total (wall) | "))
        .unwrap();
    let cells: Vec<&str> = total.split('|').map(str::trim).collect();
    let b: f64 = cells[2]
        .parse()
        .unwrap_or_else(|e| panic!("{total:?}: {e}"));
    assert!(b.is_finite(), "{total}");
    assert_eq!(
        cells[3], "2",
        "the total is fitted over both sizes: {total}"
    );
    let png = std::fs::read(out.join("bench.png")).expect("bench.png");
    assert!(png.starts_with(b"\x89PNG"), "bench.png is not a PNG");
    let svg = std::fs::read_to_string(out.join("bench.svg")).expect("bench.svg");
    assert!(svg.contains("slope"), "the legend gives the slopes");
}

#[test]
fn a_run_past_its_time_limit_is_a_stopped_row() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("bench");
    ok(&[
        "-q",
        "bench-pipeline",
        "--sizes",
        "default",
        "--runs",
        "3",
        "--time-limit-s",
        "0.3",
        "--out",
        out.to_str().unwrap(),
    ]);
    let rows = csv_rows(&out.join("bench.csv"));
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0]["status"], "time_limit", "{:?}", rows[0]);
    assert_eq!(num(&rows[0], "runs"), 1.0, "a stopped kind is not repeated");
    let wall = num(&rows[0], "wall_s");
    assert!((0.3..5.0).contains(&wall), "stopped after {wall} s");
    let readme = std::fs::read_to_string(out.join("README.md")).unwrap();
    assert!(readme.contains("time_limit: stopped after"), "{readme}");
    assert!(!out.join("runs").exists(), "the run folders are removed");
}

#[test]
fn a_bad_size_fails_before_anything_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("bench");
    let err = fails(&[
        "bench-pipeline",
        "--sizes",
        "default,8000",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(err.contains("--sizes 8000"), "{err}");
    let err = fails(&[
        "bench-pipeline",
        "--sizes",
        "default",
        "--set",
        "sim.nope=1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(err.contains("sim.nope"), "{err}");
    assert!(!out.join("bench.csv").exists());
}
