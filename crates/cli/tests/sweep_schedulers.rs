//! A sweep's emitted jobs run by GNU parallel give the same summary as the sweep run by
//! asfm itself: `asfm sweep --emit-jobs FILE`, `parallel --jobs 2 < FILE`, `asfm sweep
//! --collect DIR`, compared with `asfm sweep --file ... --jobs 1` row by row (everything but
//! the timings, the status and the run folder's path).
//!
//! Needs GNU parallel (Debian `parallel`); without it the test prints why it is skipped,
//! unless `ASFM_REQUIRE_PARALLEL=1` (set by .ci/run, which installs it), where it fails.
//! Slurm is checked by hand, not here (tools/slurm/run.sh, docs/SWEEPS.md).

mod common;
use common::{json, ok, s};

use std::path::Path;
use std::process::{Command, Stdio};

/// GNU parallel's version line, or why it cannot be used.
fn gnu_parallel() -> Result<String, String> {
    let out = Command::new("parallel")
        .arg("--version")
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("no `parallel` on PATH ({e}); apt-get install parallel"))?;
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let first = text.lines().next().unwrap_or("").to_string();
    if !out.status.success() || !first.starts_with("GNU parallel") {
        return Err(format!(
            "`parallel --version` does not say GNU parallel (moreutils' parallel?): {first:?}"
        ));
    }
    Ok(first)
}

/// Whether GNU parallel can run; panics when it is required and cannot.
fn parallel_or_skip(what: &str) -> bool {
    match gnu_parallel() {
        Ok(_) => true,
        Err(why) if std::env::var("ASFM_REQUIRE_PARALLEL").is_ok_and(|v| v == "1") => {
            panic!("{what}: required by ASFM_REQUIRE_PARALLEL=1 but {why}")
        }
        Err(why) => {
            eprintln!("skipping {what}: {why}");
            false
        }
    }
}

/// summary.json's rows without what depends on where and how the runs were made: the status
/// (`ran` / `collected`), the wall times, the stage times and the run folder's path.
fn stable_rows(summary: &serde_json::Value) -> Vec<serde_json::Value> {
    summary["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let mut r = r.clone();
            let o = r.as_object_mut().unwrap();
            for key in ["status", "wall_s", "run_time_s", "dir"] {
                o.remove(key);
            }
            if let Some(m) = o.get_mut("metrics").and_then(|m| m.as_object_mut()) {
                m.remove("timing_s");
            }
            r
        })
        .collect()
}

/// summary.csv without the timing and status columns, one map per row.
fn stable_csv(path: &Path) -> Vec<Vec<(String, String)>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let keep = |h: &str| {
        !(h == "status" || h == "wall_s" || h == "run_time_s" || h.starts_with("timing_s."))
    };
    lines
        .map(|l| {
            head.iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .filter(|(h, _)| keep(h))
                .collect()
        })
        .collect()
}

#[test]
fn gnu_parallel_runs_the_emitted_jobs_to_the_same_summary_as_a_local_sweep() {
    if !parallel_or_skip("the GNU parallel sweep test") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("tiny.toml");
    std::fs::write(&file, common::tiny_sweep("tiny-parallel")).unwrap();

    // Emit the jobs and run them with GNU parallel, two at once.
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
    let lines = std::fs::read_to_string(&jobs).unwrap().lines().count();
    assert_eq!(lines, 4, "one command per run");
    let joblog = tmp.path().join("joblog.txt");
    let out = Command::new("parallel")
        .args([
            "--will-cite",
            "--jobs",
            "2",
            "--halt",
            "now,fail=1",
            "--joblog",
        ])
        .arg(&joblog)
        .stdin(std::fs::File::open(&jobs).unwrap())
        .env("RUST_LOG", "error")
        .output()
        .expect("parallel runs");
    assert!(
        out.status.success(),
        "parallel --jobs 2 < jobs.txt failed ({:?}):\n{}{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    // The job log: a header and one line per job, every exit value 0.
    let log = std::fs::read_to_string(&joblog).unwrap();
    let exit_values: Vec<&str> = log
        .lines()
        .skip(1)
        .map(|l| l.split('\t').nth(6).unwrap_or("?"))
        .collect();
    assert_eq!(exit_values, ["0"; 4], "parallel's job log:\n{log}");
    ok(&["sweep", "--collect", s(&cluster)]);
    let collected = json(&cluster.join("summary.json"));
    assert!(
        collected["runs"]
            .as_array()
            .unwrap()
            .iter()
            .all(|r| r["status"] == "collected"),
        "{collected}"
    );

    // The same sweep run by asfm itself.
    let local = tmp.path().join("local");
    ok(&[
        "sweep",
        "--file",
        s(&file),
        "--out",
        s(&local),
        "--jobs",
        "1",
    ]);
    let direct = json(&local.join("summary.json"));

    let (a, b) = (stable_rows(&collected), stable_rows(&direct));
    assert_eq!(a.len(), 4);
    assert!(
        a.iter()
            .all(|r| r["metrics"]["reconstruction"]["e3d"].is_number()),
        "every collected run has an evaluation: {a:?}"
    );
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x, y, "run {}: collected and local rows differ", x["run"]);
    }
    let (ca, cb) = (
        stable_csv(&cluster.join("summary.csv")),
        stable_csv(&local.join("summary.csv")),
    );
    assert_eq!(ca.len(), 4);
    assert_eq!(ca, cb, "summary.csv differs beyond the timing columns");
}
