//! `asfm bench-pipeline`: the whole pipeline's wall time, per-stage time, peak memory and
//! sightings at a few scene sizes, as a table, a CSV and a log-log figure with the fitted
//! scaling exponent of every stage.
//!
//! Each run is a child process `asfm -q run --out DIR --no-report` in a fresh folder (so every
//! stage computes; no cache), measured by a second, hidden subcommand `asfm measure`, which
//! spawns the run, waits for it and reads its peak resident set size from
//! `getrusage(RUSAGE_CHILDREN)`. The measurer exists because `RUSAGE_CHILDREN` gives the
//! largest of *all* the children a process has waited for: a fresh measurer per run makes it
//! the peak of that one run. The stage times come from the run folder's manifest.json (each
//! stage's own wall time), the sightings (visible frame-point pairs) from its
//! observations.asfm. The measurer also stops a run past a time or memory limit, so that a
//! size too big for the machine becomes a row that says so instead of a swapping machine.

use anyhow::{Context, Result, bail};
use asfm_pipeline::{Manifest, StageName};
use asfm_types::Observations;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The run kinds of `just bench-pipeline`.
pub const DEFAULT_SIZES: &str = "default,flyby,8000x200,20000x500";

/// `asfm bench-pipeline`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Runs of each kind; the table holds the median of each column over them.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    pub runs: u16,
    /// The run kinds, comma-separated, in this order: `default` (the default NMC scene),
    /// `flyby` (the fly-by default, `sim.route=flyby`), `PxF` (the default NMC with P points
    /// and F frames, e.g. `8000x200`) or `flyby-PxF`.
    #[arg(long, value_delimiter = ',', default_value = DEFAULT_SIZES)]
    pub sizes: Vec<String>,
    /// Where README.md (the table), bench.csv and bench.png / .svg (the figure) go.
    #[arg(long, default_value = "docs/results/pipeline-bench")]
    pub out: PathBuf,
    /// Override a parameter of every run: stage.key=value (repeatable; a kind's own
    /// `sim.points`, `sim.frames`, `sim.route` win).
    #[arg(long = "set", value_name = "STAGE.KEY=VALUE")]
    pub sets: Vec<String>,
    /// Stop a run after this many seconds of wall time (its row says so).
    #[arg(long, default_value_t = 900.0)]
    pub time_limit_s: f64,
    /// Stop a run whose resident memory passes this many MiB (its row says so).
    #[arg(long, default_value_t = 8192)]
    pub rss_limit_mib: u64,
    /// Keep the run folders (OUT/runs/<kind>-<i>); by default each is deleted once read.
    #[arg(long)]
    pub keep_runs: bool,
}

/// `asfm measure` (hidden; what `bench-pipeline` runs each child through).
#[derive(Debug, clap::Args)]
pub struct MeasureArgs {
    /// Kill the command after this many seconds.
    #[arg(long)]
    pub time_limit_s: f64,
    /// Kill the command when its resident memory passes this many MiB.
    #[arg(long)]
    pub rss_limit_mib: u64,
    /// The command and its arguments.
    #[arg(required = true, last = true)]
    pub command: Vec<String>,
}

/// What the measurer prints: one JSON object.
#[derive(Debug, Clone, PartialEq)]
struct Measured {
    /// `ok`, `failed` (non-zero exit), `time_limit` or `rss_limit`.
    status: String,
    exit_code: Option<i32>,
    wall_s: f64,
    max_rss_kib: i64,
}

/// How often the measurer checks the child's memory (it wakes at once when the child ends).
const POLL: Duration = Duration::from_millis(100);

/// `asfm measure`: runs the command, prints `{"status", "exit_code", "wall_s",
/// "max_rss_kib"}` on stdout. Exits 0 whenever it could measure, whatever the command did.
pub fn measure(args: MeasureArgs) -> Result<()> {
    use wait_timeout::ChildExt;
    let (program, rest) = args
        .command
        .split_first()
        .context("asfm measure: no command")?;
    let t0 = Instant::now();
    let mut child = Command::new(program)
        .args(rest)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .with_context(|| format!("cannot start {program}"))?;
    let limit = Duration::from_secs_f64(args.time_limit_s.max(0.0));
    let mut stopped: Option<&str> = None;
    let status = loop {
        if let Some(status) = child.wait_timeout(POLL)? {
            break status;
        }
        let over_time = t0.elapsed() > limit;
        let over_memory = resident_kib(child.id()).is_some_and(|k| k > args.rss_limit_mib * 1024);
        if over_time || over_memory {
            stopped = Some(if over_time { "time_limit" } else { "rss_limit" });
            // The child may have just ended; kill then reports nothing worth handling.
            let _ = child.kill();
            break child.wait()?;
        }
    };
    let wall_s = t0.elapsed().as_secs_f64();
    let usage = nix::sys::resource::getrusage(nix::sys::resource::UsageWho::RUSAGE_CHILDREN)
        .context("getrusage(RUSAGE_CHILDREN)")?;
    let result = json!({
        "status": stopped.unwrap_or(if status.success() { "ok" } else { "failed" }),
        "exit_code": status.code(),
        "wall_s": wall_s,
        // Linux reports ru_maxrss in KiB.
        "max_rss_kib": usage.max_rss(),
    });
    println!("{result}");
    Ok(())
}

/// The resident set size of a running process, KiB (`VmRSS` of /proc/PID/status).
fn resident_kib(pid: u32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = text.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

impl Measured {
    fn parse(text: &str) -> Result<Self> {
        let v: serde_json::Value =
            serde_json::from_str(text.trim()).context("the measurer's output is not JSON")?;
        Ok(Self {
            status: v["status"].as_str().context("no status")?.to_string(),
            exit_code: v["exit_code"].as_i64().map(|c| c as i32),
            wall_s: v["wall_s"].as_f64().context("no wall_s")?,
            max_rss_kib: v["max_rss_kib"].as_i64().context("no max_rss_kib")?,
        })
    }
}

/// A run kind: its label and the `--set`s that make it.
#[derive(Debug, Clone, PartialEq)]
struct Kind {
    label: String,
    route: &'static str,
    /// `None`: the default scene size.
    size: Option<(usize, usize)>,
}

impl Kind {
    fn parse(text: &str) -> Result<Self> {
        let label = text.trim().to_string();
        let (route, size) = match label.as_str() {
            "default" => ("nmc", None),
            "flyby" => ("flyby", None),
            other => {
                let (route, dims) = match other.strip_prefix("flyby-") {
                    Some(dims) => ("flyby", dims),
                    None => ("nmc", other),
                };
                let parsed = dims
                    .split_once('x')
                    .and_then(|(p, f)| Some((p.parse::<usize>().ok()?, f.parse::<usize>().ok()?)));
                match parsed {
                    Some((p, f)) if p > 0 && f > 0 => (route, Some((p, f))),
                    _ => bail!(
                        "--sizes {other}: not a run kind (default, flyby, POINTSxFRAMES such as \
                         8000x200, or flyby-POINTSxFRAMES)"
                    ),
                }
            }
        };
        Ok(Self { label, route, size })
    }

    fn sets(&self) -> Vec<String> {
        let mut sets = Vec::new();
        if self.route != "nmc" {
            sets.push(format!("sim.route={}", self.route));
        }
        if let Some((p, f)) = self.size {
            sets.push(format!("sim.points={p}"));
            sets.push(format!("sim.frames={f}"));
        }
        sets
    }
}

/// One run of one kind.
#[derive(Debug, Clone)]
struct Sample {
    status: String,
    wall_s: f64,
    max_rss_mib: f64,
    /// Per stage that ran, in pipeline order: (stage, seconds).
    stages: Vec<(StageName, f64)>,
    sightings: Option<usize>,
    points: Option<usize>,
    frames: Option<usize>,
    note: String,
}

/// A kind's row: the median of its samples.
#[derive(Debug, Clone)]
struct Row {
    kind: Kind,
    runs: usize,
    sample: Sample,
}

fn median(mut v: Vec<f64>) -> f64 {
    asfm_types::stats::median(&mut v).unwrap_or(f64::NAN)
}

/// The median of every column over the samples that completed (else the first sample).
fn combine(kind: Kind, samples: Vec<Sample>) -> Row {
    let ok: Vec<&Sample> = samples.iter().filter(|s| s.status == "ok").collect();
    if ok.is_empty() || ok.len() < samples.len() {
        // A stopped or failed run is reported as it was, not mixed into a median.
        let bad = samples
            .iter()
            .find(|s| s.status != "ok")
            .unwrap_or(&samples[0]);
        return Row {
            kind,
            runs: samples.len(),
            sample: bad.clone(),
        };
    }
    let stages = ok[0]
        .stages
        .iter()
        .map(|(stage, _)| {
            let times = ok
                .iter()
                .filter_map(|s| s.stages.iter().find(|(n, _)| n == stage).map(|x| x.1))
                .collect();
            (*stage, median(times))
        })
        .collect();
    Row {
        kind,
        runs: samples.len(),
        sample: Sample {
            status: "ok".into(),
            wall_s: median(ok.iter().map(|s| s.wall_s).collect()),
            max_rss_mib: median(ok.iter().map(|s| s.max_rss_mib).collect()),
            stages,
            sightings: ok[0].sightings,
            points: ok[0].points,
            frames: ok[0].frames,
            note: String::new(),
        },
    }
}

/// Least squares of log t on log s: the exponent b of t ∝ s^b, from the points with s, t > 0
/// (`None` with fewer than two distinct sightings counts).
fn slope(points: &[(f64, f64)]) -> Option<f64> {
    let logs: Vec<(f64, f64)> = points
        .iter()
        .filter(|(s, t)| *s > 0.0 && *t > 0.0 && s.is_finite() && t.is_finite())
        .map(|(s, t)| (s.ln(), t.ln()))
        .collect();
    let n = logs.len() as f64;
    if logs.len() < 2 {
        return None;
    }
    let (mx, my) = (
        logs.iter().map(|p| p.0).sum::<f64>() / n,
        logs.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = logs.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = logs.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 1e-12 * n).then(|| sxy / sxx)
}

/// A slope to two decimals (no `-0.00`).
fn fmt_slope(b: f64) -> String {
    let b = if b.abs() < 0.005 { 0.0 } else { b };
    format!("{b:.2}")
}

/// The machine's 1, 5 and 15 minute load averages (/proc/loadavg).
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .map(|t| t.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|| "unknown".into())
}

/// Runs one sample of one kind.
fn run_once(args: &BenchArgs, exe: &Path, kind: &Kind, dir: &Path) -> Result<Sample> {
    if dir.exists() {
        std::fs::remove_dir_all(dir)
            .with_context(|| format!("{}: cannot clear the run folder", dir.display()))?;
    }
    let mut run: Vec<String> = vec![
        exe.display().to_string(),
        "-q".into(),
        "run".into(),
        "--out".into(),
        dir.display().to_string(),
        "--no-report".into(),
    ];
    for s in args.sets.iter().chain(kind.sets().iter()) {
        run.push("--set".into());
        run.push(s.clone());
    }
    let out = Command::new(exe)
        .arg("measure")
        .arg("--time-limit-s")
        .arg(args.time_limit_s.to_string())
        .arg("--rss-limit-mib")
        .arg(args.rss_limit_mib.to_string())
        .arg("--")
        .args(&run)
        .env("RUST_LOG", "error")
        .stdin(Stdio::null())
        .output()
        .with_context(|| format!("cannot start {} measure", exe.display()))?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        bail!("asfm measure failed: {}", stderr.trim());
    }
    let m = Measured::parse(&String::from_utf8_lossy(&out.stdout))?;
    let mut sample = Sample {
        status: m.status.clone(),
        wall_s: m.wall_s,
        max_rss_mib: m.max_rss_kib as f64 / 1024.0,
        stages: Vec::new(),
        sightings: None,
        points: None,
        frames: None,
        note: match m.status.as_str() {
            "ok" => String::new(),
            "time_limit" => format!(
                "stopped after {:.1} s (the limit, --time-limit-s)",
                m.wall_s
            ),
            "rss_limit" => format!(
                "stopped at {} MiB resident (the limit, --rss-limit-mib) after {:.1} s",
                args.rss_limit_mib, m.wall_s
            ),
            _ => format!(
                "exit code {:?}: {}",
                m.exit_code,
                stderr.lines().last().unwrap_or("").trim()
            ),
        },
    };
    // What the run got to: the stages it finished and the sightings of its observations.
    let manifest = Manifest::load(&dir.join("manifest.json"))?;
    for stage in StageName::ALL {
        if let Some(rec) = manifest.stages.get(stage.as_str()) {
            sample.stages.push((stage, rec.time_s));
        }
    }
    let obs_path = dir.join("observations.asfm");
    if obs_path.exists() {
        let (_, obs) = asfm_io::read_artifact::<Observations>(&obs_path)?;
        sample.sightings = Some(obs.tracks.visible_count());
        sample.points = Some(obs.points());
        sample.frames = Some(obs.frames());
    }
    if sample.status == "ok" && sample.sightings.is_none() {
        bail!("{}: the run wrote no observations.asfm", dir.display());
    }
    Ok(sample)
}

/// `asfm bench-pipeline`.
pub fn bench_pipeline(args: BenchArgs, quiet: bool) -> Result<()> {
    let kinds: Vec<Kind> = args
        .sizes
        .iter()
        .map(|s| Kind::parse(s))
        .collect::<Result<_>>()?;
    if kinds.is_empty() {
        bail!("--sizes: no run kind");
    }
    // Resolve every kind's configuration before anything runs (a bad --set fails at once).
    for kind in &kinds {
        let sets: Vec<String> = args
            .sets
            .iter()
            .chain(kind.sets().iter())
            .cloned()
            .collect();
        asfm_pipeline::Config::resolve(None, "the default configuration", &sets)
            .with_context(|| format!("run kind {}", kind.label))?;
    }
    let exe = std::env::current_exe().context("cannot find this binary's path")?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create", args.out.display()))?;
    let load_before = load_average();
    let t0 = Instant::now();
    let mut rows = Vec::new();
    for kind in &kinds {
        let mut samples = Vec::new();
        for i in 0..usize::from(args.runs) {
            let dir = args.out.join("runs").join(format!("{}-{i}", kind.label));
            let sample = run_once(&args, &exe, kind, &dir)?;
            if !quiet {
                eprintln!(
                    "[{} {}/{}] {}: {:.1} s wall, {:.0} MiB peak, {} sightings{}",
                    kind.label,
                    i + 1,
                    args.runs,
                    sample.status,
                    sample.wall_s,
                    sample.max_rss_mib,
                    sample.sightings.map_or("?".into(), |s| s.to_string()),
                    if sample.note.is_empty() {
                        String::new()
                    } else {
                        format!(" ({})", sample.note)
                    }
                );
            }
            if !args.keep_runs {
                std::fs::remove_dir_all(&dir)
                    .with_context(|| format!("{}: cannot remove", dir.display()))?;
            }
            let stop = sample.status != "ok";
            samples.push(sample);
            if stop {
                // Repeating a run that hit a limit or failed measures nothing new.
                break;
            }
        }
        rows.push(combine(kind.clone(), samples));
    }
    if !args.keep_runs {
        let _ = std::fs::remove_dir(args.out.join("runs"));
    }
    let bench = Bench {
        rows,
        load_before,
        load_after: load_average(),
        total_s: t0.elapsed().as_secs_f64(),
        args: &args,
    };
    bench.write(&args.out)?;
    if !quiet {
        print!("{}", bench.table());
        println!("\n{}", bench.slopes_table());
        println!(
            "written: {}, {}, {}",
            args.out.join("README.md").display(),
            args.out.join("bench.csv").display(),
            args.out.join("bench.png").display()
        );
    }
    let failed: Vec<&Row> = bench
        .rows
        .iter()
        .filter(|r| r.sample.status == "failed")
        .collect();
    if let Some(r) = failed.first() {
        bail!(
            "{} of {} run kinds failed (first: {}: {})",
            failed.len(),
            bench.rows.len(),
            r.kind.label,
            r.sample.note
        );
    }
    Ok(())
}

struct Bench<'a> {
    rows: Vec<Row>,
    load_before: String,
    load_after: String,
    total_s: f64,
    args: &'a BenchArgs,
}

/// The stage columns: every stage any row ran, in pipeline order.
fn stage_columns(rows: &[Row]) -> Vec<StageName> {
    StageName::ALL
        .into_iter()
        .filter(|s| {
            rows.iter()
                .any(|r| r.sample.stages.iter().any(|x| x.0 == *s))
        })
        .collect()
}

/// (sightings, seconds) of one stage over every row that finished it, by sightings.
fn stage_points(rows: &[Row], stage: StageName) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|r| Some((r.sample.sightings? as f64, stage_time(r, stage)?)))
        .filter(|(_, t)| *t > 0.0)
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    pts
}

/// (sightings, wall seconds) of the completed rows, by sightings.
fn total_points(rows: &[Row]) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.sample.status == "ok")
        .filter_map(|r| Some((r.sample.sightings? as f64, r.sample.wall_s)))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    pts
}

fn stage_time(row: &Row, stage: StageName) -> Option<f64> {
    row.sample.stages.iter().find(|x| x.0 == stage).map(|x| x.1)
}

impl Bench<'_> {
    /// (label, slope, number of sizes fitted) of every stage and of the total wall time. A
    /// stage's fit takes every run that finished that stage, a stopped run's finished stages
    /// included (their times are complete); the total's takes the completed runs only.
    fn slopes(&self) -> Vec<(String, Option<f64>, usize)> {
        let mut out: Vec<(String, Option<f64>, usize)> = stage_columns(&self.rows)
            .into_iter()
            .map(|stage| {
                let pts = stage_points(&self.rows, stage);
                (stage.as_str().to_string(), slope(&pts), pts.len())
            })
            .collect();
        let total = total_points(&self.rows);
        out.push(("total (wall)".into(), slope(&total), total.len()));
        out
    }

    fn table(&self) -> String {
        let stages = stage_columns(&self.rows);
        let mut head = vec![
            "run".to_string(),
            "points × frames".into(),
            "sightings".into(),
            "runs".into(),
            "wall (s)".into(),
            "peak RSS (MiB)".into(),
        ];
        head.extend(stages.iter().map(|s| format!("{} (s)", s.as_str())));
        head.push("status".into());
        let mut out = format!("| {} |\n", head.join(" | "));
        out.push_str(&format!("|{}\n", " --- |".repeat(head.len())));
        for r in &self.rows {
            let s = &r.sample;
            let size = match (s.points, s.frames) {
                (Some(p), Some(f)) => format!("{p} × {f}"),
                _ => r
                    .kind
                    .size
                    .map_or("?".into(), |(p, f)| format!("{p} × {f}")),
            };
            let mut cells = vec![
                format!("{} ({})", r.kind.label, r.kind.route),
                size,
                s.sightings.map_or("?".into(), |n| n.to_string()),
                r.runs.to_string(),
                format!("{:.2}", s.wall_s),
                format!("{:.0}", s.max_rss_mib),
            ];
            cells.extend(
                stages
                    .iter()
                    .map(|st| stage_time(r, *st).map_or("—".into(), |t| format!("{t:.3}"))),
            );
            cells.push(if s.note.is_empty() {
                s.status.clone()
            } else {
                format!("{}: {}", s.status, s.note)
            });
            out.push_str(&format!("| {} |\n", cells.join(" | ")));
        }
        out
    }

    fn slopes_table(&self) -> String {
        let mut out = String::from(
            "| stage | slope b (t ∝ sightings^b) | sizes fitted |\n| --- | --- | --- |\n",
        );
        for (name, b, n) in self.slopes() {
            out.push_str(&format!(
                "| {name} | {} | {n} |\n",
                b.map_or("— (fewer than two sizes)".into(), fmt_slope)
            ));
        }
        out
    }

    fn csv(&self) -> String {
        let stages = stage_columns(&self.rows);
        let mut head = vec![
            "kind",
            "route",
            "points",
            "frames",
            "sightings",
            "runs",
            "status",
            "wall_s",
            "max_rss_mib",
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
        head.extend(stages.iter().map(|s| format!("{}_s", s.as_str())));
        head.push("note".into());
        let mut out = head.join(",") + "\n";
        let opt = |v: Option<usize>| v.map_or(String::new(), |n| n.to_string());
        for r in &self.rows {
            let s = &r.sample;
            let mut cells = vec![
                r.kind.label.clone(),
                r.kind.route.to_string(),
                opt(s.points),
                opt(s.frames),
                opt(s.sightings),
                r.runs.to_string(),
                s.status.clone(),
                format!("{:.4}", s.wall_s),
                format!("{:.1}", s.max_rss_mib),
            ];
            cells.extend(
                stages
                    .iter()
                    .map(|st| stage_time(r, *st).map_or(String::new(), |t| format!("{t:.4}"))),
            );
            cells.push(format!("\"{}\"", s.note.replace('"', "'")));
            out.push_str(&(cells.join(",") + "\n"));
        }
        out
    }

    fn figure(&self) -> Result<Option<asfm_plot::Figure>> {
        let log = |pts: Vec<(f64, f64)>| -> Vec<(f64, f64)> {
            pts.into_iter()
                .map(|(s, t)| (s.log10(), t.log10()))
                .collect()
        };
        let label = |name: &str, b: Option<f64>| match b {
            Some(b) => format!("{name}: slope {}", fmt_slope(b)),
            None => name.to_string(),
        };
        let slopes = self.slopes();
        let mut series: Vec<asfm_plot::Series> = stage_columns(&self.rows)
            .into_iter()
            .zip(&slopes)
            .map(|(stage, (_, b, _))| asfm_plot::Series {
                name: label(stage.as_str(), *b),
                points: log(stage_points(&self.rows, stage)),
            })
            .collect();
        series.push(asfm_plot::Series {
            name: label("total (wall)", slopes.last().and_then(|x| x.1)),
            points: log(total_points(&self.rows)),
        });
        if series.iter().all(|s| s.points.is_empty()) {
            return Ok(None);
        }
        let fig = asfm_plot::line_plot(
            "pipeline time against sightings (slope: least squares of log t on log sightings)",
            "log10 sightings (visible frame-point pairs)",
            "log10 time (s)",
            &series,
        )?;
        Ok(Some(fig))
    }

    fn readme(&self) -> String {
        let a = self.args;
        let mut cmd = format!(
            "asfm bench-pipeline --sizes {} --runs {}",
            a.sizes.join(","),
            a.runs
        );
        for s in &a.sets {
            cmd.push_str(&format!(" --set {s}"));
        }
        let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
        let mut out = String::from("# Pipeline benchmark\n\n");
        out.push_str(&format!(
            "Written by `{cmd}` (`just bench-pipeline`; crates/cli/src/bench_commands.rs), \
             asfm {}, release build.\n\n",
            env!("CARGO_PKG_VERSION")
        ));
        out.push_str(
            "Each run is `asfm -q run --out DIR --no-report` in a fresh folder (every stage \
             computes), one at a time. Wall time and peak resident memory are the child \
             process's (`getrusage(RUSAGE_CHILDREN)` in a fresh measuring process); the stage \
             times are the run's own (its manifest.json); sightings are the visible \
             frame-point pairs of its observations.asfm. With several runs per kind every \
             column is the median.\n\n",
        );
        out.push_str(&format!(
            "Machine: {cores} cores; load average (1, 5, 15 min) {} before, {} after; \
             {:.0} s in all; limits {:.0} s and {} MiB per run.\n\n",
            self.load_before, self.load_after, self.total_s, a.time_limit_s, a.rss_limit_mib
        ));
        out.push_str(&self.table());
        out.push_str(
            "\nThe scaling exponent of each stage: the slope of the least-squares line of \
             log time on log sightings (bench.png). A stage's fit takes every run that \
             finished the stage, including the finished stages of a run stopped at a limit; \
             the total's takes the completed runs only.\n\n",
        );
        out.push_str(&self.slopes_table());
        out.push_str("\n![time against sightings, log-log](bench.png)\n");
        out
    }

    fn write(&self, out: &Path) -> Result<()> {
        let put = |name: &str, bytes: &[u8]| {
            let path = out.join(name);
            std::fs::write(&path, bytes)
                .with_context(|| format!("{}: cannot write", path.display()))
        };
        put("bench.csv", self.csv().as_bytes())?;
        put("README.md", self.readme().as_bytes())?;
        if let Some(fig) = self.figure()? {
            put("bench.png", &fig.png)?;
            put("bench.svg", fig.svg.as_bytes())?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_parse_and_make_their_sets() {
        assert_eq!(Kind::parse("default").unwrap().sets(), Vec::<String>::new());
        assert_eq!(Kind::parse("flyby").unwrap().sets(), ["sim.route=flyby"]);
        assert_eq!(
            Kind::parse("8000x200").unwrap().sets(),
            ["sim.points=8000", "sim.frames=200"]
        );
        assert_eq!(
            Kind::parse("flyby-300x30").unwrap().sets(),
            ["sim.route=flyby", "sim.points=300", "sim.frames=30"]
        );
        for bad in ["", "8000", "0x10", "axb", "nmc"] {
            assert!(Kind::parse(bad).is_err(), "{bad:?} parsed");
        }
    }

    #[test]
    fn slope_recovers_the_exponent_of_a_power_law() {
        let pts: Vec<(f64, f64)> = [1e3, 1e4, 3e4, 1e5]
            .iter()
            .map(|&s: &f64| (s, 2e-5 * s.powf(1.5)))
            .collect();
        let b = slope(&pts).unwrap();
        assert!((b - 1.5).abs() < 1e-9, "slope {b}, expected 1.5");
        assert_eq!(slope(&pts[..1]), None, "one point has no slope");
        assert_eq!(
            slope(&[(10.0, 1.0), (10.0, 2.0)]),
            None,
            "one size has no slope"
        );
    }

    fn row(label: &str, status: &str, sightings: usize, wall_s: f64, rigid_s: f64) -> Row {
        Row {
            kind: Kind::parse(label).unwrap(),
            runs: 1,
            sample: Sample {
                status: status.into(),
                wall_s,
                max_rss_mib: 10.0,
                stages: vec![(StageName::Sim, 0.1), (StageName::Rigid, rigid_s)],
                sightings: Some(sightings),
                points: None,
                frames: None,
                note: String::new(),
            },
        }
    }

    #[test]
    fn a_stopped_run_counts_in_the_fits_of_the_stages_it_finished_only() {
        let rows = vec![
            row("20000x500", "time_limit", 9000, 900.0, 400.0),
            row("default", "ok", 100, 2.0, 1.0),
            row("8000x200", "ok", 1000, 20.0, 10.0),
        ];
        assert_eq!(
            stage_points(&rows, StageName::Rigid),
            [(100.0, 1.0), (1000.0, 10.0), (9000.0, 400.0)],
            "by sightings, the stopped run's finished rigid included"
        );
        assert_eq!(
            total_points(&rows),
            [(100.0, 2.0), (1000.0, 20.0)],
            "the total of a stopped run is not a run's time"
        );
        assert!(stage_points(&rows, StageName::Merge).is_empty());
    }

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(Vec::new()).is_nan());
    }

    #[test]
    fn the_measurer_output_parses() {
        let m = Measured::parse(r#"{"status":"ok","exit_code":0,"wall_s":1.5,"max_rss_kib":2048}"#)
            .unwrap();
        assert_eq!(m.status, "ok");
        assert_eq!(m.exit_code, Some(0));
        assert_eq!(m.max_rss_kib, 2048);
        assert!(Measured::parse("not json").is_err());
    }
}
