//! `asfm sweep`: run a preset or a sweep file, emit its jobs for a cluster, or collect the
//! summary of a sweep folder. The machinery is `asfm_pipeline::sweep`.

use anyhow::{Context, Result, bail};
use asfm_pipeline::sweep::{self, PRESETS, RunResult, Sweep, SweepOptions};
use std::io::Write;
use std::path::PathBuf;

/// `asfm sweep`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("what").args(["preset", "file", "collect"]).required(true)))]
pub struct SweepArgs {
    /// A built-in sweep: illumination (NMC and fly-by × θ, 26 runs), nmc-completion
    /// (completion × θ, 91 runs), pose-noise (route × random/drift × attitude × position
    /// pose errors, 48 runs), robustness (route × noise × gross outliers × slides, 64 runs) or
    /// generalization (θ 0°, 30° × 30 random satellites × route, 120 runs).
    #[arg(long)]
    pub preset: Option<String>,
    /// A sweep file (TOML: name, [base], [[axis]] key + values; see docs/SWEEPS.md).
    #[arg(long)]
    pub file: Option<PathBuf>,
    /// Build summary.csv, summary.json and figures/ of a sweep folder from its run folders
    /// (after the jobs of --emit-jobs ran elsewhere).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["out", "emit_jobs", "sets", "print"])]
    pub collect: Option<PathBuf>,
    /// After the summary, attribute every failed run: rerun a copy of it with each oracle
    /// stage in pipeline order (rayspace, segment, rigid, merge, chain, articulate) until it
    /// passes; the first such stage is the first whose output is wrong. Writes
    /// DIR/attribution.csv; --jobs runs at once.
    #[arg(long, conflicts_with_all = ["emit_jobs", "print"])]
    pub attribute: bool,
    /// With --attribute: start the oracle order at this stage (segment, rigid, merge, chain
    /// or articulate), keeping the earlier stages as they ran. Writes
    /// DIR/attribution_from_<stage>.csv.
    #[arg(long, value_name = "STAGE", requires = "attribute")]
    pub attribute_from: Option<String>,
    /// The sweep folder. Default: sweeps/<name>.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Runs at once.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    pub jobs: u16,
    /// Override a parameter of every run: stage.key=value (repeatable; the axes win).
    #[arg(long = "set", value_name = "STAGE.KEY=VALUE")]
    pub sets: Vec<String>,
    /// Do not run: write each run's config.toml and FILE with one `asfm run` command per line
    /// (for a Slurm job array or GNU parallel), then `asfm sweep --collect DIR`.
    #[arg(long, value_name = "FILE")]
    pub emit_jobs: Option<PathBuf>,
    /// The asfm binary the emitted commands call. Default: this binary's absolute path.
    #[arg(long, value_name = "PATH", requires = "emit_jobs")]
    pub asfm: Option<String>,
    /// Print the sweep as a sweep file (TOML) and exit: copy a preset and edit it.
    #[arg(long)]
    pub print: bool,
}

/// `asfm sweep`.
pub fn sweep(args: SweepArgs, quiet: bool) -> Result<()> {
    if let Some(dir) = &args.collect {
        let summary = sweep::collect(dir)
            .with_context(|| format!("{}: cannot collect the sweep", dir.display()))?;
        if args.attribute {
            attribute(&summary, dir, &args, quiet)?;
        }
        return report(&summary, dir, quiet);
    }
    let mut spec = match (&args.preset, &args.file) {
        (Some(name), _) => Sweep::preset(name)?,
        (None, Some(path)) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("{}: cannot read the sweep file", path.display()))?;
            Sweep::parse(&text, &path.display().to_string())?
        }
        (None, None) => bail!(
            "say what to sweep: --preset ({}), --file FILE or --collect DIR",
            PRESETS.join(", ")
        ),
    };
    if !args.sets.is_empty() {
        spec.sets.extend(args.sets.iter().cloned());
        // Check the overrides at once (every run's configuration must resolve).
        spec.plan()?;
    }
    if args.print {
        print!("{}", spec.to_toml());
        return Ok(());
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("sweeps").join(&spec.name));
    if let Some(jobs_file) = &args.emit_jobs {
        let exe = match &args.asfm {
            Some(p) => p.clone(),
            None => std::env::current_exe()
                .context("cannot find this binary's path; give --asfm PATH")?
                .display()
                .to_string(),
        };
        let n = sweep::emit_jobs(&spec, &out, &exe, jobs_file)?;
        if !quiet {
            println!(
                "{n} commands in {}; run folders and configs under {}",
                jobs_file.display(),
                out.join("runs").display()
            );
            println!("then: asfm sweep --collect {}", out.display());
        }
        return Ok(());
    }
    let total = spec.product().len();
    if !quiet {
        eprintln!(
            "sweep {}: {total} runs, {} at once, into {}",
            spec.name,
            args.jobs,
            out.display()
        );
    }
    let progress = |row: &RunResult, done: usize, total: usize| {
        if quiet {
            return;
        }
        let what = match (&row.error, row.score()) {
            (Some(e), None) => format!("FAILED: {e}"),
            (_, Some(s)) => format!(
                "score {s:.3}, {}",
                if row.pass() == Some(true) {
                    "pass"
                } else {
                    "fail"
                }
            ),
            _ => String::new(),
        };
        let mut err = std::io::stderr().lock();
        let _ = writeln!(
            err,
            "[{done}/{total}] {}: {} in {:.1} s, {what}",
            row.name,
            row.status.as_str(),
            row.wall_s.unwrap_or(0.0),
        );
    };
    let options = SweepOptions {
        out: out.clone(),
        jobs: usize::from(args.jobs),
    };
    let summary = sweep::run_sweep(&spec, &options, &progress)?;
    if args.attribute {
        attribute(&summary, &out, &args, quiet)?;
    }
    report(&summary, &out, quiet)
}

/// `--attribute`: the first wrong stage of every failed run, and a count by cause.
fn attribute(
    summary: &sweep::Summary,
    out: &std::path::Path,
    args: &SweepArgs,
    quiet: bool,
) -> Result<()> {
    let from = match &args.attribute_from {
        None => sweep::ORACLE_STAGES[0],
        Some(name) => *sweep::ORACLE_STAGES
            .iter()
            .find(|s| s.to_string() == *name)
            .with_context(|| {
                format!(
                    "--attribute-from {name}: not a stage with an oracle ({})",
                    sweep::ORACLE_STAGES.map(|s| s.to_string()).join(", ")
                )
            })?,
    };
    let jobs = usize::from(args.jobs);
    let progress = |a: &sweep::Attribution, done: usize, total: usize| {
        if quiet {
            return;
        }
        let mut err = std::io::stderr().lock();
        let _ = writeln!(
            err,
            "[attribution {done}/{total}] {}: fails {}; first wrong stage: {}",
            a.run,
            a.failed_checks.join(", "),
            a.first_wrong
                .map_or("none (even the true model fails)".into(), |s| s.to_string()),
        );
    };
    let results = sweep::attribute(out, summary, from, jobs, &progress)?;
    if !quiet {
        let mut by: std::collections::BTreeMap<String, usize> = Default::default();
        for a in &results {
            *by.entry(a.first_wrong.map_or("none".into(), |s| s.to_string()))
                .or_default() += 1;
        }
        println!("first wrong stage of the {} failed runs:", results.len());
        for (stage, n) in by {
            println!("  {stage}: {n}");
        }
        println!("attribution: {}", out.display());
    }
    Ok(())
}

fn report(summary: &sweep::Summary, out: &std::path::Path, quiet: bool) -> Result<()> {
    let failed: Vec<&RunResult> = summary
        .rows
        .iter()
        .filter(|r| r.evaluation.is_none())
        .collect();
    if !quiet {
        print!("{}", summary.table());
        let (pass, evaluated) = summary.passing();
        println!(
            "\n{pass} of {evaluated} evaluated runs meet every threshold; {} of {} runs without an evaluation",
            failed.len(),
            summary.rows.len()
        );
        if let Some(w) = summary.wall_s {
            println!("sweep wall time: {w:.1} s");
        }
        println!(
            "summary: {} and {}; figures in {}; page: {}",
            out.join("summary.csv").display(),
            out.join("summary.json").display(),
            out.join("figures").display(),
            out.join("index.html").display()
        );
    }
    if let Some(first) = failed.first() {
        bail!(
            "{} of {} runs have no evaluation (first: {}: {})",
            failed.len(),
            summary.rows.len(),
            first.name,
            first.error.as_deref().unwrap_or(first.status.as_str())
        );
    }
    Ok(())
}
