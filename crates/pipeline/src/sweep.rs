//! Parameter sweeps: a base configuration and axes of values, one normal run folder per point
//! of their cartesian product, a summary of every metric and the sweep's figures.
//!
//! A sweep folder holds
//!
//! ```text
//! DIR/sweep.toml         the sweep as run (its axes, base and extra --set overrides)
//! DIR/runs/<name>/       one normal run folder per run (config.toml, manifest.json, artifacts)
//! DIR/summary.csv|json   one row per run: axis values, status, pass, score, times, every metric
//! DIR/figures/           metrics against the swept parameters (with two or more numbers, slices
//!                        through the reference run); the score contour for two numbers
//! DIR/jobs.txt           (--emit-jobs) one self-contained `asfm run` command per run
//! ```
//!
//! A run's name comes from its axis values (`route=nmc+theta_deg=-90`), so adding a value to
//! an axis leaves every other run's folder and cache in place. Each run goes through
//! [`crate::run`], so a finished run is all cache hits and costs only reading its headers.
//!
//! The acceptance checks ([`THRESHOLDS`]) and the combined score ([`score`]) are defined here
//! once; docs/SWEEPS.md explains both.
//!
//! ```
//! use asfm_pipeline::sweep::Sweep;
//! let sweep = Sweep::parse(r#"
//! name = "tiny"
//! [base.sim]
//! points = 300
//! [[axis]]
//! key = "sim.route"
//! values = ["nmc", "flyby"]
//! [[axis]]
//! key = "sim.theta_deg"
//! values = [-45, 0, 45]
//! "#, "tiny.toml").unwrap();
//! let runs = sweep.plan().unwrap();
//! assert_eq!(runs.len(), 6);
//! assert_eq!(runs[0].name, "route=nmc+theta_deg=-45");
//! assert_eq!(runs[5].config.sim.theta_deg, 45.0);
//! // The fly-by's default k follows the route.
//! assert_eq!(runs[5].config.segment.k, asfm_segment::SegmentCount::Fixed(10));
//! ```

use crate::config::Config;
use crate::manifest::{Manifest, StageStatus};
use crate::{Error, RunOptions, Silent, evaluation_json};
use asfm_types::Evaluation;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// The built-in sweeps (`asfm sweep --preset NAME`).
pub const PRESETS: [&str; 5] = [
    "illumination",
    "nmc-completion",
    "pose-noise",
    "robustness",
    "generalization",
];

/// The satellite seeds of the `generalization` preset: 1-15 are the half parameters may be
/// chosen on, 16-30 the held-back half (reported apart).
pub const GENERALIZATION_SEEDS: std::ops::RangeInclusive<i64> = 1..=30;

/// One swept parameter: a config key (`sim.theta_deg`, `segment.k`, any key `--set` takes)
/// and its values, in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// The dotted config key, as `--set` takes it.
    pub key: String,
    /// The values (TOML scalars: strings, integers, floats, booleans).
    pub values: Vec<toml::Value>,
}

impl Axis {
    /// Whether every value is a number (the axis can be an x axis or a contour axis).
    pub fn is_numeric(&self) -> bool {
        self.values.iter().all(|v| number(v).is_some())
    }

    /// The last part of the key (`theta_deg` of `sim.theta_deg`).
    pub fn leaf(&self) -> &str {
        self.key.rsplit('.').next().unwrap_or(&self.key)
    }
}

/// A sweep: a base configuration and axes. Runs are the cartesian product of the axes, the
/// first axis varying slowest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sweep {
    /// The sweep's name (the default output folder is `sweeps/<name>`).
    pub name: String,
    /// What the sweep is for (free text).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// `stage.key=value` overrides applied to every run after the base and before the axis
    /// values (`asfm sweep --set` appends here).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sets: Vec<String>,
    /// The base configuration: any tables of a normal config.toml (`[base.segment] k = 22`).
    #[serde(default)]
    pub base: toml::Table,
    /// The swept parameters (`[[axis]]` tables).
    #[serde(rename = "axis")]
    pub axes: Vec<Axis>,
}

/// One run of a sweep, planned.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedRun {
    /// Position in the sweep (row of the summary).
    pub index: usize,
    /// The folder name under `DIR/runs/`, from the axis values.
    pub name: String,
    /// One value per axis.
    pub values: Vec<toml::Value>,
    /// The resolved configuration.
    pub config: Config,
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::Float(f) => Some(*f),
        _ => None,
    }
}

/// A value as text for names, tables and CSV (strings unquoted, `-90` not `-90.0`).
pub fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Integer(i) => i.to_string(),
        toml::Value::Float(f) => format!("{f}"),
        toml::Value::Boolean(b) => b.to_string(),
        other => other.to_string(),
    }
}

fn value_json(v: &toml::Value) -> serde_json::Value {
    match v {
        toml::Value::String(s) => serde_json::json!(s),
        toml::Value::Integer(i) => serde_json::json!(i),
        toml::Value::Float(f) => serde_json::json!(f),
        toml::Value::Boolean(b) => serde_json::json!(b),
        other => serde_json::json!(other.to_string()),
    }
}

/// Keeps letters, digits and `.-_`; anything else becomes `_`.
fn sanitize(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_') {
                c
            } else {
                '_'
            }
        })
        .collect()
}

fn config_error(source: &str, reason: impl Into<String>) -> Error {
    Error::Config {
        source_name: source.to_string(),
        reason: reason.into(),
    }
}

fn int_axis(key: &str, values: impl IntoIterator<Item = i64>) -> Axis {
    Axis {
        key: key.into(),
        values: values.into_iter().map(toml::Value::Integer).collect(),
    }
}

fn float_axis(key: &str, values: &[f64]) -> Axis {
    Axis {
        key: key.into(),
        values: values.iter().copied().map(toml::Value::Float).collect(),
    }
}

/// Both routes, NMC first.
fn route_axis() -> Axis {
    Axis {
        key: "sim.route".into(),
        values: vec!["nmc".into(), "flyby".into()],
    }
}

/// θ from −90° to 90° in 15° steps (13 values).
fn theta_axis() -> Axis {
    int_axis("sim.theta_deg", (-6..=6).map(|i| 15 * i))
}

impl Sweep {
    /// Parses a sweep file and checks it (every run's configuration must resolve).
    pub fn parse(text: &str, source: &str) -> Result<Sweep, Error> {
        let sweep: Sweep = toml::from_str(text).map_err(|e| config_error(source, e.to_string()))?;
        sweep.check(source)?;
        Ok(sweep)
    }

    /// A built-in sweep by name (see [`PRESETS`]).
    pub fn preset(name: &str) -> Result<Sweep, Error> {
        let nmc_base = || {
            let mut sim = toml::Table::new();
            sim.insert("route".into(), toml::Value::String("nmc".into()));
            let mut base = toml::Table::new();
            base.insert("sim".into(), toml::Value::Table(sim));
            base
        };
        let sweep = match name {
            "illumination" => Sweep {
                name: "illumination".into(),
                description: "Seed 001 section 3: NMC and fly-by at illumination offsets θ \
                              from -90° to 90° in 15° steps (26 runs)."
                    .into(),
                sets: vec![],
                base: toml::Table::new(),
                axes: vec![route_axis(), theta_axis()],
            },
            "nmc-completion" => Sweep {
                name: "nmc-completion".into(),
                description: "Seed 001 Fig. 9: NMC completion from 25 % to 100 % in steps of \
                              12.5 % against θ from -90° to 90° in 15° steps (91 runs); the \
                              frame count stays 100, so a shorter arc is sampled more densely."
                    .into(),
                sets: vec![],
                base: nmc_base(),
                axes: vec![
                    Axis {
                        key: "sim.completion".into(),
                        values: (2..=8)
                            .map(|i| toml::Value::Float(i as f64 * 0.125))
                            .collect(),
                    },
                    theta_axis(),
                ],
            },
            "pose-noise" => Sweep {
                name: "pose-noise".into(),
                description: "Issue 27: camera pose errors, attitude {0, 0.01, 0.05, 0.2}° × \
                              position {0, 0.01, 0.05} units per axis, as per-frame errors \
                              (random) and as a random walk reaching them at the last frame \
                              (drift), on both routes (48 runs); the cameras are refined \
                              against the main body (rayspace.refine_cameras)."
                    .into(),
                sets: vec![],
                base: toml::Table::new(),
                axes: vec![
                    route_axis(),
                    Axis {
                        key: "sim.pose_error_kind".into(),
                        values: vec!["random".into(), "drift".into()],
                    },
                    float_axis("sim.pose_noise_deg", &[0.0, 0.01, 0.05, 0.2]),
                    float_axis("sim.pose_noise_units", &[0.0, 0.01, 0.05]),
                ],
            },
            "robustness" => Sweep {
                name: "robustness".into(),
                description: "Issue 21: tracks as a real tracker gives them: pixel noise σ \
                              {0.25, 0.5, 1, 2} px × gross outliers {0, 5, 10, 20} % of the \
                              sightings × slid tracks {0, 5} %, on both routes (64 runs), \
                              with every other parameter at its default."
                    .into(),
                sets: vec![],
                base: toml::Table::new(),
                axes: vec![
                    route_axis(),
                    float_axis("sim.noise_px", &[0.25, 0.5, 1.0, 2.0]),
                    float_axis("sim.outlier_fraction", &[0.0, 0.05, 0.1, 0.2]),
                    float_axis("sim.slide_fraction", &[0.0, 0.05]),
                ],
            },
            "generalization" => {
                let mut sim = toml::Table::new();
                sim.insert("satellite".into(), toml::Value::String("random".into()));
                let mut base = toml::Table::new();
                base.insert("sim".into(), toml::Value::Table(sim));
                Sweep {
                    name: "generalization".into(),
                    description: "Issue 22: 30 random satellites (sim.satellite = \"random\", \
                                  satellite_seed 1-30; 1-15 the tuned half, 16-30 held back) \
                                  × NMC and fly-by × θ ∈ {0°, 30°} (120 runs), θ slowest so \
                                  that the θ = 0 runs come first."
                        .into(),
                    sets: vec![],
                    base,
                    axes: vec![
                        int_axis("sim.theta_deg", [0, 30]),
                        int_axis("sim.satellite_seed", GENERALIZATION_SEEDS),
                        route_axis(),
                    ],
                }
            }
            other => {
                return Err(Error::Usage(format!(
                    "no preset `{other}`; the presets are {}",
                    PRESETS.join(", ")
                )));
            }
        };
        sweep.check(name)?;
        Ok(sweep)
    }

    /// The sweep as TOML (the sweep file format), with a header comment.
    pub fn to_toml(&self) -> String {
        let body = toml::to_string(self)
            .unwrap_or_else(|e| format!("# could not serialize the sweep: {e}\n"));
        format!(
            "# asfm sweep file: a base configuration (any config.toml tables under [base]) and\n\
             # axes; one run per combination of axis values, the first axis varying slowest.\n\
             # Run it with `asfm sweep --file THIS.toml --out DIR`. See docs/SWEEPS.md.\n\n{body}"
        )
    }

    /// The axis values of every run, first axis slowest.
    pub fn product(&self) -> Vec<Vec<toml::Value>> {
        let mut out: Vec<Vec<toml::Value>> = vec![vec![]];
        for axis in &self.axes {
            out = out
                .iter()
                .flat_map(|prefix| {
                    axis.values.iter().map(move |v| {
                        let mut row = prefix.clone();
                        row.push(v.clone());
                        row
                    })
                })
                .collect();
        }
        out
    }

    /// The name part of each axis: its leaf (`theta_deg`), or the whole key when two axes
    /// share a leaf.
    fn name_parts(&self) -> Vec<String> {
        self.axes
            .iter()
            .map(|a| {
                let shared = self.axes.iter().filter(|b| b.leaf() == a.leaf()).count() > 1;
                sanitize(if shared { &a.key } else { a.leaf() })
            })
            .collect()
    }

    /// The runs with their resolved configurations.
    pub fn plan(&self) -> Result<Vec<PlannedRun>, Error> {
        let base_text = toml::to_string(&self.base)
            .map_err(|e| config_error(&format!("sweep {} [base]", self.name), e.to_string()))?;
        let parts = self.name_parts();
        let mut seen = BTreeMap::new();
        let mut runs = Vec::new();
        for (index, values) in self.product().into_iter().enumerate() {
            let name = parts
                .iter()
                .zip(&values)
                .map(|(p, v)| format!("{p}={}", sanitize(&value_text(v))))
                .collect::<Vec<_>>()
                .join("+");
            if let Some(first) = seen.insert(name.clone(), index) {
                return Err(Error::Usage(format!(
                    "sweep {}: runs {first} and {index} both get the folder name `{name}`; \
                     an axis repeats a value",
                    self.name
                )));
            }
            let mut sets = self.sets.clone();
            for (axis, v) in self.axes.iter().zip(&values) {
                sets.push(format!("{}={v}", axis.key));
            }
            let config = Config::resolve(
                Some(&base_text),
                &format!("sweep {} run {name}", self.name),
                &sets,
            )?;
            runs.push(PlannedRun {
                index,
                name,
                values,
                config,
            });
        }
        Ok(runs)
    }

    fn check(&self, source: &str) -> Result<(), Error> {
        if self.name.trim().is_empty() || sanitize(&self.name) != self.name {
            return Err(config_error(
                source,
                format!("name `{}`: use letters, digits and . - _ only", self.name),
            ));
        }
        if self.axes.is_empty() {
            return Err(config_error(source, "a sweep needs at least one [[axis]]"));
        }
        for (i, a) in self.axes.iter().enumerate() {
            if a.values.is_empty() {
                return Err(config_error(
                    source,
                    format!("axis `{}` has no values", a.key),
                ));
            }
            if self.axes[..i].iter().any(|b| b.key == a.key) {
                return Err(config_error(
                    source,
                    format!("axis `{}` appears twice", a.key),
                ));
            }
            if let Some(v) = a
                .values
                .iter()
                .find(|v| matches!(v, toml::Value::Array(_) | toml::Value::Table(_)))
            {
                return Err(config_error(
                    source,
                    format!("axis `{}`: value {v} is not a scalar", a.key),
                ));
            }
        }
        self.plan().map(|_| ())
    }
}

// ---------------------------------------------------------------- thresholds and the score

/// How a metric is checked against the issue's acceptance threshold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Check {
    /// value ≤ limit.
    AtMost(f64),
    /// value ≥ limit.
    AtLeast(f64),
    /// value ≤ max(limit, share × the metric named here): an absolute limit or a share of a
    /// size, whichever is larger (EJ: 0.1 units or 1 % of the satellite's size, issue 22).
    /// Without the named metric, the absolute limit.
    AtMostOrShare {
        /// The absolute limit.
        limit: f64,
        /// The share of the size.
        share: f64,
        /// The metric key of the size.
        of: &'static str,
    },
    /// value equals the metric named here (a count against the truth's count).
    Equals(&'static str),
    /// value is 1 (a yes/no metric).
    IsTrue,
}

/// One acceptance threshold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Threshold {
    /// The metric key of the evaluation.
    pub key: &'static str,
    /// A short label (the seed's symbol).
    pub label: &'static str,
    /// The unit, for figure axes ("" when none).
    pub unit: &'static str,
    /// The check.
    pub check: Check,
}

/// The acceptance thresholds of issue 11 (the default scene must meet every one). They are
/// also the metrics of the combined [`score`], each normalized as [`Threshold::score`] says.
pub const THRESHOLDS: [Threshold; 9] = [
    Threshold {
        key: "segmentation.misclassification",
        label: "misclassification",
        unit: "fraction",
        check: Check::AtMost(0.05),
    },
    Threshold {
        key: "segmentation.parts_found",
        label: "parts found",
        unit: "count",
        check: Check::Equals("segmentation.parts_truth"),
    },
    Threshold {
        key: "chain.joints_matched",
        label: "joints matched",
        unit: "count",
        check: Check::Equals("chain.joints_truth"),
    },
    Threshold {
        key: "chain.tree_correct",
        label: "tree correct",
        unit: "1 = yes",
        check: Check::IsTrue,
    },
    Threshold {
        key: "reconstruction.e3d",
        label: "E3D",
        unit: "fraction",
        check: Check::AtMost(0.02),
    },
    Threshold {
        key: "joints.axis_error_deg",
        label: "Eâ",
        unit: "deg",
        check: Check::AtMost(2.0),
    },
    Threshold {
        key: "joints.location_error",
        label: "EJ",
        unit: "model units",
        check: Check::AtMostOrShare {
            limit: 0.1,
            share: 0.01,
            of: "reconstruction.scene_size",
        },
    },
    Threshold {
        key: "joints.angle_range_error_deg",
        label: "Eφrange",
        unit: "deg",
        check: Check::AtMost(2.0),
    },
    Threshold {
        key: "workspace.pgc",
        label: "Pgc",
        unit: "fraction",
        check: Check::AtLeast(0.95),
    },
];

impl Threshold {
    /// Whether the evaluation meets the threshold (a missing metric does not).
    pub fn passes(&self, eval: &Evaluation) -> bool {
        let Some(v) = eval.get(self.key) else {
            return false;
        };
        match self.check {
            Check::AtMost(t) => v <= t,
            Check::AtMostOrShare { .. } => v <= self.limit_for(eval).unwrap_or(f64::INFINITY),
            Check::AtLeast(t) => v >= t,
            Check::Equals(other) => eval.get(other) == Some(v),
            Check::IsTrue => v == 1.0,
        }
    }

    /// The metric normalized to [0, 1], 1 = perfect, 0.5 at the threshold:
    /// - an error e with limit t (`AtMost`): t / (t + e);
    /// - a fraction v with limit t (`AtLeast`): the same on the shortfall e = 1 − v with
    ///   t = 1 − limit;
    /// - a count against the truth's (`Equals`): 1 / (1 + |found − truth|);
    /// - yes/no (`IsTrue`): the value, 1 or 0.
    ///
    /// A missing metric scores 0.
    pub fn score(&self, eval: &Evaluation) -> f64 {
        let Some(v) = eval.get(self.key) else {
            return 0.0;
        };
        let s = match self.check {
            Check::AtMost(t) => t / (t + v.max(0.0)),
            Check::AtMostOrShare { limit, .. } => {
                let t = self.limit_for(eval).unwrap_or(limit);
                t / (t + v.max(0.0))
            }
            Check::AtLeast(l) => {
                let t = 1.0 - l;
                t / (t + (1.0 - v).max(0.0))
            }
            Check::Equals(other) => match eval.get(other) {
                Some(truth) => 1.0 / (1.0 + (v - truth).abs()),
                None => 0.0,
            },
            Check::IsTrue => v,
        };
        if s.is_finite() {
            s.clamp(0.0, 1.0)
        } else {
            0.0
        }
    }

    /// The upper limit of an `AtMost` or `AtMostOrShare` check for this evaluation (the
    /// larger of the limit and the share of the size when the size is there).
    pub fn limit_for(&self, eval: &Evaluation) -> Option<f64> {
        match self.check {
            Check::AtMost(t) => Some(t),
            Check::AtMostOrShare { limit, share, of } => Some(
                eval.get(of)
                    .filter(|s| s.is_finite())
                    .map_or(limit, |s| limit.max(share * s)),
            ),
            _ => None,
        }
    }

    /// The threshold as a number for figures (`None` for counts against the truth).
    pub fn line(&self) -> Option<f64> {
        match self.check {
            Check::AtMost(t) | Check::AtLeast(t) => Some(t),
            Check::AtMostOrShare { limit, .. } => Some(limit),
            Check::Equals(_) => None,
            Check::IsTrue => Some(1.0),
        }
    }

    /// The check as text (`≤ 0.05`).
    pub fn describe(&self) -> String {
        match self.check {
            Check::AtMost(t) => format!("{} ≤ {t}", self.key),
            Check::AtMostOrShare { limit, share, of } => {
                format!("{} ≤ max({limit}, {share} × {of})", self.key)
            }
            Check::AtLeast(t) => format!("{} ≥ {t}", self.key),
            Check::Equals(o) => format!("{} = {o}", self.key),
            Check::IsTrue => format!("{} = 1", self.key),
        }
    }
}

/// The combined score of seed 001 Fig. 9: the equally weighted mean of the [`THRESHOLDS`]
/// metrics, each normalized by [`Threshold::score`]. 1 is perfect; a run that meets every
/// threshold exactly scores 0.5 (and better runs more).
pub fn score(eval: &Evaluation) -> f64 {
    THRESHOLDS.iter().map(|t| t.score(eval)).sum::<f64>() / THRESHOLDS.len() as f64
}

// ---------------------------------------------------------------- running

/// What became of one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// At least one stage was computed in this invocation.
    Ran,
    /// Every stage came from the cache.
    Cached,
    /// Read back by `--collect`.
    Collected,
    /// `--collect` found no evaluation in the run folder.
    Missing,
    /// `--collect` found a run folder made with another configuration.
    Stale,
    /// The run failed (the error is in the row).
    Failed,
}

impl RunStatus {
    /// The lowercase name of the summary's status column.
    pub fn as_str(self) -> &'static str {
        match self {
            RunStatus::Ran => "ran",
            RunStatus::Cached => "cached",
            RunStatus::Collected => "collected",
            RunStatus::Missing => "missing",
            RunStatus::Stale => "stale",
            RunStatus::Failed => "failed",
        }
    }
}

/// One row of the summary.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// Position in the sweep.
    pub index: usize,
    /// The run folder name under `DIR/runs/`.
    pub name: String,
    /// One value per axis.
    pub values: Vec<toml::Value>,
    /// What became of it.
    pub status: RunStatus,
    /// The evaluation (when the run has one).
    pub evaluation: Option<Evaluation>,
    /// Sum of the stages' wall times when they were computed (from manifest.json), seconds.
    pub run_time_s: Option<f64>,
    /// Wall time of this run in this invocation, seconds (`None` for `--collect`).
    pub wall_s: Option<f64>,
    /// The error of a failed run.
    pub error: Option<String>,
}

impl RunResult {
    /// The thresholds the run fails (`None` without an evaluation).
    pub fn failed_checks(&self) -> Option<Vec<&'static str>> {
        let e = self.evaluation.as_ref()?;
        Some(
            THRESHOLDS
                .iter()
                .filter(|t| !t.passes(e))
                .map(|t| t.key)
                .collect(),
        )
    }

    /// Whether every threshold holds (`None` without an evaluation).
    pub fn pass(&self) -> Option<bool> {
        self.failed_checks().map(|f| f.is_empty())
    }

    /// The combined score (`None` without an evaluation).
    pub fn score(&self) -> Option<f64> {
        self.evaluation.as_ref().map(score)
    }
}

/// How to run a sweep.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// The sweep folder.
    pub out: PathBuf,
    /// Runs at once (each run's own parallel work shares the global rayon pool), ≥ 1.
    pub jobs: usize,
}

/// The folder of a run.
pub fn run_dir(out: &Path, name: &str) -> PathBuf {
    out.join("runs").join(name)
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `DIR/sweep.toml`.
fn write_sweep_file(sweep: &Sweep, out: &Path) -> Result<(), Error> {
    std::fs::create_dir_all(out).map_err(io_error(out))?;
    asfm_io::atomic_write(&out.join("sweep.toml"), sweep.to_toml().as_bytes())?;
    Ok(())
}

/// The sum of a run folder's stage times (from manifest.json, in its order), seconds.
fn run_time(dir: &Path) -> Result<f64, Error> {
    let manifest = Manifest::load(&dir.join("manifest.json"))?;
    Ok(manifest.stages.values().map(|s| s.time_s).sum())
}

fn one_run(run: &PlannedRun, out: &Path) -> RunResult {
    let start = Instant::now();
    let options = RunOptions {
        out: run_dir(out, &run.name),
        ..Default::default()
    };
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        crate::run(&run.config, &options, &Silent)
    }));
    let wall_s = Some(start.elapsed().as_secs_f64());
    let mut row = RunResult {
        index: run.index,
        name: run.name.clone(),
        values: run.values.clone(),
        status: RunStatus::Failed,
        evaluation: None,
        run_time_s: None,
        wall_s,
        error: None,
    };
    match result {
        Ok(Ok(report)) => {
            let all_cached = report
                .outcomes
                .iter()
                .all(|o| o.status == StageStatus::Cached);
            row.status = if all_cached {
                RunStatus::Cached
            } else {
                RunStatus::Ran
            };
            row.run_time_s = run_time(&options.out).ok();
            if report.evaluation.is_none() {
                row.error = Some("the run produced no evaluation".into());
            }
            row.evaluation = report.evaluation;
            if let Err(e) = crate::report::write_run_report(&options.out) {
                row.error = Some(format!("report.html: {e}"));
            }
        }
        Ok(Err(e)) => row.error = Some(e.to_string()),
        Err(panic) => {
            let text = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into());
            row.error = Some(format!("the run panicked: {text}"));
        }
    }
    row
}

/// Runs every run of the sweep (`options.jobs` at once), then writes the summary and the
/// figures. `on_done(row, finished, total)` is called as each run finishes, from the worker
/// thread that ran it. A failed run is a row with status `failed`, not an error of the sweep.
pub fn run_sweep(
    sweep: &Sweep,
    options: &SweepOptions,
    on_done: &(dyn Fn(&RunResult, usize, usize) + Sync),
) -> Result<Summary, Error> {
    let start = Instant::now();
    let runs = sweep.plan()?;
    write_sweep_file(sweep, &options.out)?;
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(0);
    let rows: Mutex<Vec<Option<RunResult>>> = Mutex::new(vec![None; runs.len()]);
    let jobs = options.jobs.clamp(1, runs.len().max(1));
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(run) = runs.get(i) else { break };
                    let row = one_run(run, &options.out);
                    let done = finished.fetch_add(1, Ordering::SeqCst) + 1;
                    on_done(&row, done, runs.len());
                    if let Ok(mut rows) = rows.lock() {
                        rows[i] = Some(row);
                    }
                }
            });
        }
    });
    let rows = rows
        .into_inner()
        .map_err(|_| Error::Internal("a sweep worker panicked"))?;
    let rows: Vec<RunResult> = rows.into_iter().flatten().collect();
    if rows.len() != runs.len() {
        return Err(Error::Internal("a sweep run produced no row"));
    }
    let summary = Summary {
        sweep: sweep.clone(),
        rows,
        wall_s: Some(start.elapsed().as_secs_f64()),
        jobs: Some(jobs),
    };
    summary.write(&options.out)?;
    Ok(summary)
}

/// Quotes a word for a POSIX shell when it needs it.
fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+=,:@".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// Writes `DIR/sweep.toml`, every run's `config.toml`, and `jobs_file` with one command per
/// run, `<asfm> --quiet run --out DIR/runs/<name> --config DIR/runs/<name>/config.toml`, with
/// absolute paths so that any host that sees the same file system can run any line. Returns
/// the number of commands.
pub fn emit_jobs(sweep: &Sweep, out: &Path, asfm: &str, jobs_file: &Path) -> Result<usize, Error> {
    let runs = sweep.plan()?;
    write_sweep_file(sweep, out)?;
    let abs = std::path::absolute(out).map_err(io_error(out))?;
    let mut lines = String::new();
    for run in &runs {
        let dir = run_dir(&abs, &run.name);
        std::fs::create_dir_all(&dir).map_err(io_error(&dir))?;
        let config = dir.join("config.toml");
        asfm_io::atomic_write(&config, run.config.to_commented_toml().as_bytes())?;
        lines.push_str(&format!(
            "{} --quiet run --out {} --config {}\n",
            shell_quote(asfm),
            shell_quote(&dir.to_string_lossy()),
            shell_quote(&config.to_string_lossy()),
        ));
    }
    if let Some(parent) = jobs_file.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(io_error(parent))?;
    }
    asfm_io::atomic_write(jobs_file, lines.as_bytes())?;
    Ok(runs.len())
}

/// Reads a sweep folder made by [`run_sweep`] or [`emit_jobs`] (its `sweep.toml` and the run
/// folders' evaluation artifacts) and writes the summary and figures.
pub fn collect(out: &Path) -> Result<Summary, Error> {
    let path = out.join("sweep.toml");
    let text = std::fs::read_to_string(&path).map_err(io_error(&path))?;
    let sweep = Sweep::parse(&text, &path.to_string_lossy())?;
    let mut rows = Vec::new();
    for run in sweep.plan()? {
        let dir = run_dir(out, &run.name);
        let mut row = RunResult {
            index: run.index,
            name: run.name.clone(),
            values: run.values.clone(),
            status: RunStatus::Missing,
            evaluation: None,
            run_time_s: None,
            wall_s: None,
            error: None,
        };
        let eval_path = crate::artifact_path(&dir, "evaluation");
        if eval_path.exists() {
            let config_path = dir.join("config.toml");
            let same = std::fs::read_to_string(&config_path)
                .ok()
                .and_then(|t| Config::resolve(Some(&t), "", &[]).ok())
                .is_some_and(|c| c == run.config);
            match asfm_io::read_artifact::<Evaluation>(&eval_path) {
                Ok((_, eval)) => {
                    row.status = if same {
                        RunStatus::Collected
                    } else {
                        RunStatus::Stale
                    };
                    if !same {
                        row.error = Some(format!(
                            "{}: made with another configuration than the sweep's",
                            config_path.display()
                        ));
                    }
                    row.evaluation = Some(eval);
                    row.run_time_s = Some(run_time(&dir)?);
                }
                Err(e) => {
                    row.status = RunStatus::Failed;
                    row.error = Some(e.to_string());
                }
            }
        }
        rows.push(row);
    }
    let summary = Summary {
        sweep,
        rows,
        wall_s: None,
        jobs: None,
    };
    summary.write(out)?;
    Ok(summary)
}

// ---------------------------------------------------------------- attribution

/// The stages that have an oracle (`--oracle`), in pipeline order: the order in which
/// [`attribute`] replaces them.
pub const ORACLE_STAGES: [crate::StageName; 6] = [
    crate::StageName::Rayspace,
    crate::StageName::Segment,
    crate::StageName::Rigid,
    crate::StageName::Merge,
    crate::StageName::Chain,
    crate::StageName::Articulate,
];

/// Why one failed run failed: the first stage whose replacement by its oracle makes the run
/// meet every threshold.
#[derive(Debug, Clone, PartialEq)]
pub struct Attribution {
    /// The run's folder name.
    pub run: String,
    /// The thresholds the run fails as it is.
    pub failed_checks: Vec<&'static str>,
    /// The oracle runs tried, in order: the stage replaced, and the thresholds still failed
    /// (`None` when that run gave no evaluation; its error then is in `errors`).
    pub tried: Vec<(crate::StageName, Option<Vec<&'static str>>)>,
    /// The earliest stage whose oracle makes the run pass; `None` when even the articulate
    /// oracle (the true model) does not.
    pub first_wrong: Option<crate::StageName>,
    /// Errors of oracle runs, one line each.
    pub errors: Vec<String>,
}

/// Copies the files of a run folder (not its figures or report) into `to`, so that an oracle
/// run there finds the upstream stages cached.
fn copy_run(from: &Path, to: &Path) -> Result<(), Error> {
    std::fs::create_dir_all(to).map_err(io_error(to))?;
    for entry in std::fs::read_dir(from).map_err(io_error(from))? {
        let entry = entry.map_err(io_error(from))?;
        let path = entry.path();
        if path.is_file() && path.file_name().is_some_and(|n| n != "report.html") {
            let dest = to.join(entry.file_name());
            std::fs::copy(&path, &dest).map_err(io_error(&dest))?;
        }
    }
    Ok(())
}

/// Attributes every failed run of a summary (a run with an evaluation that misses a
/// threshold): for each stage of [`ORACLE_STAGES`] in order, a copy of the run folder is rerun
/// with that stage replaced by its oracle (`DIR/attribution/<run>/oracle=<stage>/`, so the
/// stages before it come from the cache and a second call only reads the results), until the
/// run passes. `from` starts the order at a later stage (the oracles before it are not
/// tried: with `segment`, "is segment or a later stage the first wrong one when rayspace is
/// kept as it is"). `jobs` failed runs are attributed at once; `on_done(attribution, done,
/// total)` is called as each finishes. Writes `DIR/attribution.csv` (from rayspace) or
/// `DIR/attribution_from_<stage>.csv` and returns the attributions in summary order.
pub fn attribute(
    out: &Path,
    summary: &Summary,
    from: crate::StageName,
    jobs: usize,
    on_done: &(dyn Fn(&Attribution, usize, usize) + Sync),
) -> Result<Vec<Attribution>, Error> {
    let plans: BTreeMap<String, PlannedRun> = summary
        .sweep
        .plan()?
        .into_iter()
        .map(|r| (r.name.clone(), r))
        .collect();
    let failed: Vec<(&RunResult, &PlannedRun)> = summary
        .rows
        .iter()
        .filter(|r| r.pass() == Some(false))
        .filter_map(|r| plans.get(&r.name).map(|p| (r, p)))
        .collect();
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Attribution>>> = Mutex::new(vec![None; failed.len()]);
    let first_error: Mutex<Option<Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, failed.len().max(1)) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some((row, plan)) = failed.get(i) else {
                        break;
                    };
                    match attribute_one(out, row, plan, from) {
                        Ok(a) => {
                            let done = finished.fetch_add(1, Ordering::SeqCst) + 1;
                            on_done(&a, done, failed.len());
                            if let Ok(mut r) = results.lock() {
                                r[i] = Some(a);
                            }
                        }
                        Err(e) => {
                            if let Ok(mut f) = first_error.lock() {
                                f.get_or_insert(e);
                            }
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = first_error
        .into_inner()
        .map_err(|_| Error::Internal("an attribution worker panicked"))?
    {
        return Err(e);
    }
    let results: Vec<Attribution> = results
        .into_inner()
        .map_err(|_| Error::Internal("an attribution worker panicked"))?
        .into_iter()
        .flatten()
        .collect();
    let name = if from == ORACLE_STAGES[0] {
        "attribution.csv".to_string()
    } else {
        format!("attribution_from_{from}.csv")
    };
    asfm_io::atomic_write(&out.join(name), attribution_csv(&results).as_bytes())?;
    Ok(results)
}

fn attribute_one(
    out: &Path,
    row: &RunResult,
    plan: &PlannedRun,
    from: crate::StageName,
) -> Result<Attribution, Error> {
    let mut a = Attribution {
        run: row.name.clone(),
        failed_checks: row.failed_checks().unwrap_or_default(),
        tried: vec![],
        first_wrong: None,
        errors: vec![],
    };
    let source = run_dir(out, &row.name);
    for stage in ORACLE_STAGES.into_iter().filter(|s| *s >= from) {
        let dir = out
            .join("attribution")
            .join(&row.name)
            .join(format!("oracle={stage}"));
        if !dir.join("manifest.json").exists() {
            copy_run(&source, &dir)?;
        }
        let options = RunOptions {
            out: dir,
            oracles: vec![stage],
            ..Default::default()
        };
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            crate::run(&plan.config, &options, &Silent)
        }));
        let checks = match result {
            Ok(Ok(report)) => report.evaluation.map(|e| {
                THRESHOLDS
                    .iter()
                    .filter(|t| !t.passes(&e))
                    .map(|t| t.key)
                    .collect::<Vec<_>>()
            }),
            Ok(Err(e)) => {
                a.errors.push(format!("oracle {stage}: {e}"));
                None
            }
            Err(_) => {
                a.errors.push(format!("oracle {stage}: the run panicked"));
                None
            }
        };
        let pass = checks.as_ref().is_some_and(|c| c.is_empty());
        a.tried.push((stage, checks));
        if pass {
            a.first_wrong = Some(stage);
            break;
        }
    }
    Ok(a)
}

/// attribution.csv: run, failed_checks, first_wrong (`none` when even the true model fails),
/// then for each oracle tried the thresholds it still fails (`pass`, or `error`).
pub fn attribution_csv(results: &[Attribution]) -> String {
    let mut out = String::from("run,failed_checks,first_wrong");
    for s in ORACLE_STAGES {
        out.push_str(&format!(",oracle_{s}"));
    }
    out.push('\n');
    for a in results {
        let mut cells = vec![
            a.run.clone(),
            a.failed_checks.join(";"),
            a.first_wrong.map_or("none".into(), |s| s.to_string()),
        ];
        for s in ORACLE_STAGES {
            cells.push(match a.tried.iter().find(|(t, _)| *t == s) {
                None => String::new(),
                Some((_, None)) => "error".into(),
                Some((_, Some(c))) if c.is_empty() => "pass".into(),
                Some((_, Some(c))) => c.join(";"),
            });
        }
        out.push_str(
            &cells
                .iter()
                .map(|c| csv_field(c))
                .collect::<Vec<_>>()
                .join(","),
        );
        out.push('\n');
    }
    out
}

// ---------------------------------------------------------------- the summary

/// The result of a sweep: one row per run.
#[derive(Debug, Clone)]
pub struct Summary {
    /// The sweep.
    pub sweep: Sweep,
    /// One row per run, in sweep order.
    pub rows: Vec<RunResult>,
    /// The whole sweep's wall time, seconds (`None` for `--collect`).
    pub wall_s: Option<f64>,
    /// The runs at once (`None` for `--collect`).
    pub jobs: Option<usize>,
}

/// The fixed columns of summary.csv before the axis keys and the metrics.
const FIXED: [&str; 7] = [
    "status",
    "pass",
    "failed_checks",
    "score",
    "run_time_s",
    "wall_s",
    "error",
];

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x}"))
}

impl Summary {
    /// Every metric key of any row: the evaluation's keys in [`asfm_metrics::KEYS`] order,
    /// then the others (timings) sorted.
    pub fn metric_keys(&self) -> Vec<String> {
        let mut present = std::collections::BTreeSet::new();
        for e in self.rows.iter().filter_map(|r| r.evaluation.as_ref()) {
            present.extend(e.metrics.keys().cloned());
        }
        let mut keys: Vec<String> = asfm_metrics::KEYS
            .iter()
            .filter(|k| present.contains(**k))
            .map(|k| k.to_string())
            .collect();
        keys.extend(
            present
                .into_iter()
                .filter(|k| !asfm_metrics::KEYS.contains(&k.as_str())),
        );
        keys
    }

    /// summary.csv: `run`, the axis keys, status, pass, failed_checks (`;`-separated),
    /// score, run_time_s, wall_s, error, then every metric; empty cells for what a run lacks.
    pub fn csv(&self) -> String {
        let metrics = self.metric_keys();
        let mut header: Vec<String> = vec!["run".into()];
        header.extend(self.sweep.axes.iter().map(|a| a.key.clone()));
        header.extend(FIXED.iter().map(|s| s.to_string()));
        header.extend(metrics.iter().cloned());
        let mut out = header
            .iter()
            .map(|h| csv_field(h))
            .collect::<Vec<_>>()
            .join(",");
        out.push('\n');
        for r in &self.rows {
            let mut cells: Vec<String> = vec![r.name.clone()];
            cells.extend(r.values.iter().map(value_text));
            cells.push(r.status.as_str().into());
            cells.push(r.pass().map_or(String::new(), |p| p.to_string()));
            cells.push(r.failed_checks().map_or(String::new(), |f| f.join(";")));
            cells.push(opt(r.score()));
            cells.push(opt(r.run_time_s));
            cells.push(opt(r.wall_s));
            cells.push(r.error.clone().unwrap_or_default());
            for k in &metrics {
                cells.push(opt(r.evaluation.as_ref().and_then(|e| e.get(k))));
            }
            out.push_str(
                &cells
                    .iter()
                    .map(|c| csv_field(c))
                    .collect::<Vec<_>>()
                    .join(","),
            );
            out.push('\n');
        }
        out
    }

    /// summary.json: the sweep, the thresholds, the wall time and one object per run with its
    /// axis values, status, checks, score, normalized scores, times and nested metrics (as
    /// evaluation.json).
    pub fn json(&self) -> serde_json::Value {
        let runs: Vec<serde_json::Value> = self
            .rows
            .iter()
            .map(|r| {
                let axes: serde_json::Map<String, serde_json::Value> = self
                    .sweep
                    .axes
                    .iter()
                    .zip(&r.values)
                    .map(|(a, v)| (a.key.clone(), value_json(v)))
                    .collect();
                let scores: Option<serde_json::Map<String, serde_json::Value>> =
                    r.evaluation.as_ref().map(|e| {
                        THRESHOLDS
                            .iter()
                            .map(|t| (t.key.to_string(), serde_json::json!(t.score(e))))
                            .collect()
                    });
                serde_json::json!({
                    "run": r.name,
                    "dir": format!("runs/{}", r.name),
                    "axes": axes,
                    "status": r.status.as_str(),
                    "pass": r.pass(),
                    "failed_checks": r.failed_checks(),
                    "score": r.score(),
                    "scores": scores,
                    "run_time_s": r.run_time_s,
                    "wall_s": r.wall_s,
                    "error": r.error,
                    "metrics": r.evaluation.as_ref().map(evaluation_json),
                })
            })
            .collect();
        serde_json::json!({
            "name": self.sweep.name,
            "description": self.sweep.description,
            "axes": self.sweep.axes.iter().map(|a| serde_json::json!({
                "key": a.key,
                "values": a.values.iter().map(value_json).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
            "sets": self.sweep.sets,
            "thresholds": THRESHOLDS.iter().map(|t| serde_json::json!({
                "key": t.key, "label": t.label, "check": t.describe(),
            })).collect::<Vec<_>>(),
            "wall_s": self.wall_s,
            "jobs": self.jobs,
            "runs": runs,
        })
    }

    /// Writes summary.csv, summary.json, figures/ and index.html (the summary table linking to
    /// each run's report.html, and the figures) into the sweep folder; returns the figure
    /// files written.
    pub fn write(&self, out: &Path) -> Result<Vec<PathBuf>, Error> {
        std::fs::create_dir_all(out).map_err(io_error(out))?;
        asfm_io::atomic_write(&out.join("summary.csv"), self.csv().as_bytes())?;
        let mut json = serde_json::to_vec_pretty(&self.json())
            .map_err(|_| Error::Internal("the summary does not serialize"))?;
        json.push(b'\n');
        asfm_io::atomic_write(&out.join("summary.json"), &json)?;
        if let Some(csv) = self.per_value_csv("sim.satellite_seed") {
            asfm_io::atomic_write(&out.join("per_satellite.csv"), csv.as_bytes())?;
        }
        let figures = self.figures()?;
        let dir = out.join("figures");
        let mut written = Vec::new();
        if !figures.is_empty() {
            std::fs::create_dir_all(&dir).map_err(io_error(&dir))?;
        }
        for (name, fig) in figures {
            let png = dir.join(format!("{name}.png"));
            asfm_io::atomic_write(&png, &fig.png)?;
            asfm_io::atomic_write(&dir.join(format!("{name}.svg")), fig.svg.as_bytes())?;
            written.push(png);
        }
        let index = crate::report::sweep_index_html(self, &written)?;
        asfm_io::atomic_write(&out.join("index.html"), index.as_bytes())?;
        Ok(written)
    }

    /// One CSV line per value of the axis `key` (`sim.satellite_seed`: the score per
    /// satellite): the value, its runs, how many have an evaluation and pass, the mean and the
    /// least score, and the truth's parts and moving joints (of its first evaluated run).
    /// `None` when no axis has that key.
    pub fn per_value_csv(&self, key: &str) -> Option<String> {
        let axis = self.sweep.axes.iter().position(|a| a.key == key)?;
        let mut out = format!(
            "{},runs,evaluated,passed,mean_score,min_score,parts_truth,joints_truth\n",
            self.sweep.axes[axis].leaf()
        );
        for v in &self.sweep.axes[axis].values {
            let rows: Vec<&RunResult> = self
                .rows
                .iter()
                .filter(|r| r.values.get(axis) == Some(v))
                .collect();
            let scores: Vec<f64> = rows.iter().filter_map(|r| r.score()).collect();
            let passed = rows.iter().filter(|r| r.pass() == Some(true)).count();
            let first = rows.iter().find_map(|r| r.evaluation.as_ref());
            let mean =
                (!scores.is_empty()).then(|| scores.iter().sum::<f64>() / scores.len() as f64);
            let min = scores.iter().copied().reduce(f64::min);
            out.push_str(&format!(
                "{},{},{},{passed},{},{},{},{}\n",
                csv_field(&value_text(v)),
                rows.len(),
                scores.len(),
                mean.map_or(String::new(), |m| format!("{m:.4}")),
                min.map_or(String::new(), |m| format!("{m:.4}")),
                opt(first.and_then(|e| e.get("segmentation.parts_truth"))),
                opt(first.and_then(|e| e.get("chain.joints_truth"))),
            ));
        }
        Some(out)
    }

    /// The runs that pass, and the number with an evaluation.
    pub fn passing(&self) -> (usize, usize) {
        let evaluated = self.rows.iter().filter(|r| r.evaluation.is_some()).count();
        let pass = self.rows.iter().filter(|r| r.pass() == Some(true)).count();
        (pass, evaluated)
    }

    /// A text table: one line per run with its axis values, status, pass, score and time.
    pub fn table(&self) -> String {
        let mut header: Vec<String> = self.sweep.axes.iter().map(|a| a.key.clone()).collect();
        header.extend(
            ["status", "pass", "score", "time_s", "fails"]
                .iter()
                .map(|s| s.to_string()),
        );
        let mut rows: Vec<Vec<String>> = vec![header];
        for r in &self.rows {
            let mut cells: Vec<String> = r.values.iter().map(value_text).collect();
            cells.push(r.status.as_str().into());
            cells.push(
                r.pass()
                    .map_or("-".into(), |p| if p { "yes" } else { "no" }.into()),
            );
            cells.push(r.score().map_or("-".into(), |s| format!("{s:.3}")));
            cells.push(r.run_time_s.map_or("-".into(), |t| format!("{t:.1}")));
            let fails = match (&r.error, r.failed_checks()) {
                (Some(e), _) if r.evaluation.is_none() => e.clone(),
                (_, Some(f)) => THRESHOLDS
                    .iter()
                    .filter(|t| f.contains(&t.key))
                    .map(|t| t.label)
                    .collect::<Vec<_>>()
                    .join(", "),
                _ => String::new(),
            };
            cells.push(fails);
            rows.push(cells);
        }
        let cols = rows[0].len();
        let width: Vec<usize> = (0..cols)
            .map(|c| rows.iter().map(|r| r[c].chars().count()).max().unwrap_or(0))
            .collect();
        let mut out = String::new();
        for r in &rows {
            let line: Vec<String> = r
                .iter()
                .enumerate()
                .map(|(c, s)| {
                    let pad = width[c] - s.chars().count();
                    if c + 1 == cols {
                        s.clone()
                    } else {
                        format!("{s}{}", " ".repeat(pad))
                    }
                })
                .collect();
            out.push_str(line.join("  ").trim_end());
            out.push('\n');
        }
        out
    }

    /// The line of a threshold in the figures: its limit, or for a count against the truth the
    /// true count when every run has the same.
    fn line(&self, t: &Threshold) -> Option<f64> {
        if let Check::Equals(other) = t.check {
            let truths: Vec<Option<f64>> = self
                .rows
                .iter()
                .filter_map(|r| r.evaluation.as_ref().map(|e| e.get(other)))
                .collect();
            return match truths.first() {
                Some(Some(v)) if truths.iter().all(|x| *x == Some(*v)) => Some(*v),
                _ => None,
            };
        }
        t.line()
    }

    /// The numeric axes with two or more values, in sweep order.
    fn numeric_axes(&self) -> Vec<usize> {
        let axes = &self.sweep.axes;
        (0..axes.len())
            .filter(|&i| axes[i].is_numeric() && axes[i].values.len() >= 2)
            .collect()
    }

    /// The x axis of the figures: the last numeric axis (other than `not`) with three or
    /// more values, else the last with two. With `not` the x axis, the contour's y axis.
    fn x_axis(&self, not: Option<usize>) -> Option<usize> {
        let candidates = || self.numeric_axes().into_iter().filter(|&i| Some(i) != not);
        candidates()
            .rfind(|&i| self.sweep.axes[i].values.len() >= 3)
            .or_else(|| candidates().next_back())
    }

    /// Per axis, the index of the value at which the slice figures hold it: the value a run
    /// gets when the axis is not swept (from the base, the sets, else the default) when it is
    /// one of the axis' values, else the first value. For the robustness preset: σ = 0.5 px
    /// (the default), no outliers, no slides.
    fn reference_values(&self) -> Vec<usize> {
        let resolved = toml::to_string(&self.sweep.base)
            .ok()
            .and_then(|base| Config::resolve(Some(&base), "reference", &self.sweep.sets).ok())
            .and_then(|c| toml::Table::try_from(c).ok());
        self.sweep
            .axes
            .iter()
            .map(|a| {
                let Some(default) = resolved.as_ref().and_then(|t| lookup(t, &a.key)) else {
                    return 0;
                };
                a.values
                    .iter()
                    .position(|v| match (number(v), number(default)) {
                        (Some(x), Some(d)) => x == d,
                        _ => v == default,
                    })
                    .unwrap_or(0)
            })
            .collect()
    }

    /// `rows` grouped by their values of the axes `by`, in sweep order, each group named by
    /// the axes of `by` with more than one value (`nmc`, `outlier_fraction=0.1`; the sweep's
    /// name when none has).
    fn series<'a>(
        &self,
        rows: impl IntoIterator<Item = &'a RunResult>,
        by: &[usize],
    ) -> Vec<(String, Vec<&'a RunResult>)> {
        let axes = &self.sweep.axes;
        let mut groups: Vec<(Vec<String>, Vec<&RunResult>)> = Vec::new();
        for r in rows {
            let k: Vec<String> = by.iter().map(|&i| value_text(&r.values[i])).collect();
            match groups.iter_mut().find(|g| g.0 == k) {
                Some(g) => g.1.push(r),
                None => groups.push((k, vec![r])),
            }
        }
        let varying: Vec<usize> = (0..by.len())
            .filter(|&pos| axes[by[pos]].values.len() > 1)
            .collect();
        let name = |k: &[String]| -> String {
            if varying.is_empty() {
                return self.sweep.name.clone();
            }
            varying
                .iter()
                .map(|&pos| {
                    let a = &axes[by[pos]];
                    if a.is_numeric() {
                        format!("{}={}", a.leaf(), k[pos])
                    } else {
                        k[pos].clone()
                    }
                })
                .collect::<Vec<_>>()
                .join(", ")
        };
        groups
            .into_iter()
            .map(|(k, rows)| (name(&k), rows))
            .collect()
    }

    /// The combined score and every threshold metric against axis `xi`, one panel each, one
    /// line per group.
    fn threshold_panels(
        &self,
        groups: &[(String, Vec<&RunResult>)],
        xi: usize,
    ) -> Vec<asfm_plot::Panel> {
        let mut panels = vec![score_panel(
            "combined score (1 = perfect, 0.5 = every threshold just met)".into(),
            groups,
            xi,
        )];
        for t in &THRESHOLDS {
            let key = t.key.to_string();
            panels.push(panel(
                format!("{} ({})", t.label, t.describe()),
                t.key,
                format!("{} ({})", t.key, t.unit),
                self.line(t),
                groups,
                xi,
                &|r: &RunResult| r.evaluation.as_ref().and_then(|e| e.get(&key)),
            ));
        }
        panels
    }

    /// The slice figures of a sweep with two or more numeric axes, for each numeric axis a
    /// with three or more values, the other numeric axes at their reference value
    /// ([`Summary::reference_values`]):
    ///
    /// - `overview_vs_<a>`: the score and every threshold metric against a, one line per
    ///   combination of the non-numeric axes (the route);
    /// - `score_vs_<a>_by_<b>` for each other numeric axis b: the score against a, one line
    ///   per value of b, one panel per combination of the non-numeric axes (the remaining
    ///   numeric axes at their reference).
    fn slice_figures(&self) -> Vec<PanelFigure> {
        let axes = &self.sweep.axes;
        let numeric = self.numeric_axes();
        if numeric.len() < 2 {
            return vec![];
        }
        let xi = self.x_axis(None);
        let reference = self.reference_values();
        let parts = self.sweep.name_parts();
        // Every numeric axis but `free` at its reference value.
        let at_reference = |r: &RunResult, free: &[usize]| {
            numeric
                .iter()
                .filter(|i| !free.contains(i))
                .all(|&i| r.values[i] == axes[i].values[reference[i]])
        };
        let held = |free: &[usize]| -> String {
            numeric
                .iter()
                .filter(|i| !free.contains(i))
                .map(|&i| {
                    format!(
                        "{}={}",
                        axes[i].leaf(),
                        value_text(&axes[i].values[reference[i]])
                    )
                })
                .collect::<Vec<_>>()
                .join(", ")
        };
        let by: Vec<usize> = (0..axes.len()).filter(|i| !numeric.contains(i)).collect();
        let mut out = Vec::new();
        for &a in numeric.iter().filter(|&&i| axes[i].values.len() >= 3) {
            let x_label = axis_label(&axes[a]);
            let rows = self.rows.iter().filter(|r| at_reference(r, &[a]));
            let groups = self.series(rows, &by);
            out.push(PanelFigure {
                name: format!("overview_vs_{}", parts[a]),
                title: format!(
                    "sweep {}: threshold metrics against {} ({})",
                    self.sweep.name,
                    axes[a].key,
                    held(&[a])
                ),
                x_label: x_label.clone(),
                panels: self.threshold_panels(&groups, a),
                columns: 4,
            });
            for &b in numeric.iter().filter(|&&i| i != a) {
                // With nothing else varying, this is the `score` figure again.
                if Some(a) == xi
                    && (0..axes.len()).all(|i| i == a || i == b || axes[i].values.len() < 2)
                {
                    continue;
                }
                let rows = self.rows.iter().filter(|r| at_reference(r, &[a, b]));
                let held_ab = held(&[a, b]);
                let title = if held_ab.is_empty() {
                    format!(
                        "combined score against {}, one line per {}",
                        axes[a].leaf(),
                        axes[b].leaf()
                    )
                } else {
                    format!(
                        "combined score against {}, one line per {} ({held_ab})",
                        axes[a].leaf(),
                        axes[b].leaf()
                    )
                };
                let panels: Vec<asfm_plot::Panel> = self
                    .series(rows, &by)
                    .into_iter()
                    .map(|(name, rows)| {
                        let lines = self.series(rows, &[b]);
                        let panel_title = if by.iter().any(|&i| axes[i].values.len() > 1) {
                            format!("combined score, {name}")
                        } else {
                            title.clone()
                        };
                        // Side by side on one scale.
                        asfm_plot::Panel {
                            y_range: Some((0.0, 1.0)),
                            ..score_panel(panel_title, &lines, a)
                        }
                    })
                    .collect();
                out.push(PanelFigure {
                    name: format!("score_vs_{}_by_{}", parts[a], parts[b]),
                    title: format!("sweep {}: {title}", self.sweep.name),
                    x_label: x_label.clone(),
                    columns: panels.len().min(2),
                    panels,
                });
            }
        }
        out
    }

    /// The sweep's figures as (file stem, figure). With a numeric axis x (the last one with
    /// three or more values, else the last one with two): `overview` (the score and every
    /// threshold metric in panels) and one figure per metric against x, one line per
    /// combination of the other axes' values. With two or more numeric axes, the slices
    /// through the reference run (`overview_vs_<axis>`, `score_vs_<axis>_by_<other>`, see
    /// docs/SWEEPS.md).
    /// With a second numeric axis y (chosen as x is, among the others): `score_contour` over
    /// (x, y) (one per combination of the remaining axes). Nothing when no axis is numeric.
    pub fn figures(&self) -> Result<Vec<(String, asfm_plot::Figure)>, Error> {
        let axes = &self.sweep.axes;
        let Some(xi) = self.x_axis(None) else {
            return Ok(vec![]);
        };
        let plot_err = |e: asfm_plot::Error| Error::Stage {
            stage: "sweep figures".into(),
            reason: e.to_string(),
        };
        let x_label = axis_label(&axes[xi]);
        // Series: the other axes' value combinations, in sweep order.
        let others: Vec<usize> = (0..axes.len()).filter(|&i| i != xi).collect();
        let groups = self.series(&self.rows, &others);
        let x_of = |r: &RunResult| number(&r.values[xi]).unwrap_or(f64::NAN);
        let panels = self.threshold_panels(&groups, xi);
        let score_panel = panels[0].clone();
        let mut figures = vec![(
            "overview".to_string(),
            asfm_plot::metric_panels(
                &format!(
                    "sweep {}: threshold metrics against {}",
                    self.sweep.name, axes[xi].key
                ),
                &x_label,
                &panels,
                4,
            )
            .map_err(plot_err)?,
        )];
        figures.push((
            "score".into(),
            asfm_plot::metric_panels("", &x_label, &[score_panel], 1).map_err(plot_err)?,
        ));
        for f in self.slice_figures() {
            let figure = asfm_plot::metric_panels(&f.title, &f.x_label, &f.panels, f.columns)
                .map_err(plot_err)?;
            figures.push((f.name, figure));
        }
        let mut keys: Vec<String> = self.metric_keys();
        keys.push("run_time_s".into());
        for key in keys {
            let threshold = THRESHOLDS.iter().find(|t| t.key == key);
            let value: MetricOf = if key == "run_time_s" {
                Box::new(|r: &RunResult| r.run_time_s)
            } else {
                let key = key.clone();
                Box::new(move |r: &RunResult| r.evaluation.as_ref().and_then(|e| e.get(&key)))
            };
            if !self
                .rows
                .iter()
                .any(|r| value(r).is_some_and(f64::is_finite))
            {
                continue;
            }
            let title = match threshold {
                Some(t) => format!("{} against {} ({})", t.label, axes[xi].leaf(), t.describe()),
                None => format!("{key} against {}", axes[xi].leaf()),
            };
            let y_label = match threshold {
                Some(t) => format!("{key} ({})", t.unit),
                None if key.ends_with("_s") || key.starts_with("timing_s.") => format!("{key} (s)"),
                None => key.clone(),
            };
            let panel = panel(
                title,
                &key,
                y_label,
                threshold.and_then(|t| self.line(t)),
                &groups,
                xi,
                &*value,
            );
            figures.push((
                sanitize(&key).replace('.', "_"),
                asfm_plot::metric_panels("", &x_label, &[panel], 1).map_err(plot_err)?,
            ));
        }
        // The contour of the score over two numeric axes.
        if let Some(yi) = self.x_axis(Some(xi)) {
            let xs: Vec<f64> = axes[xi].values.iter().filter_map(number).collect();
            let ys: Vec<f64> = axes[yi].values.iter().filter_map(number).collect();
            let rest: Vec<usize> = (0..axes.len()).filter(|&i| i != xi && i != yi).collect();
            let mut combos: Vec<Vec<String>> = Vec::new();
            for r in &self.rows {
                let k: Vec<String> = rest.iter().map(|&i| value_text(&r.values[i])).collect();
                if !combos.contains(&k) {
                    combos.push(k);
                }
            }
            for combo in combos {
                let rows: Vec<&RunResult> = self
                    .rows
                    .iter()
                    .filter(|r| {
                        rest.iter()
                            .zip(&combo)
                            .all(|(&i, v)| value_text(&r.values[i]) == *v)
                    })
                    .collect();
                let mut z = vec![vec![f64::NAN; xs.len()]; ys.len()];
                let mut samples = Vec::new();
                for r in rows {
                    let (x, y) = (x_of(r), number(&r.values[yi]).unwrap_or(f64::NAN));
                    let s = r.score().unwrap_or(f64::NAN);
                    if let (Some(ix), Some(iy)) = (
                        xs.iter().position(|v| *v == x),
                        ys.iter().position(|v| *v == y),
                    ) {
                        z[iy][ix] = s;
                    }
                    if s.is_finite() {
                        samples.push((x, y, s));
                    }
                }
                let suffix: String = rest
                    .iter()
                    .zip(&combo)
                    .filter(|(i, _)| axes[**i].values.len() > 1)
                    .map(|(&i, v)| format!("_{}={}", sanitize(axes[i].leaf()), sanitize(v)))
                    .collect();
                let others: Vec<String> = rest
                    .iter()
                    .zip(&combo)
                    .filter(|(i, _)| axes[**i].values.len() > 1)
                    .map(|(&i, v)| format!("{}={v}", axes[i].leaf()))
                    .collect();
                let over = if others.is_empty() {
                    format!("{} and {}", axes[xi].leaf(), axes[yi].leaf())
                } else {
                    format!(
                        "{} and {}, {}",
                        axes[xi].leaf(),
                        axes[yi].leaf(),
                        others.join(", ")
                    )
                };
                let y_label = axis_label(&axes[yi]);
                let draw = |title: &str, xs: &[f64], ys: &[f64], z: &[Vec<f64>]| {
                    asfm_plot::contour(
                        title,
                        &x_label,
                        &y_label,
                        "combined score",
                        xs,
                        ys,
                        z,
                        &samples,
                        4,
                    )
                    .map_err(plot_err)
                };
                let grid = draw(
                    &format!("combined score of each run over {over}"),
                    &xs,
                    &ys,
                    &z,
                )?;
                // The seed's Fig. 9: a 4th-order polynomial fit, the runs as dots.
                let fitted = match asfm_plot::polynomial_surface(&samples, 4, 61) {
                    Some(mut fit) => {
                        for v in fit.z.iter_mut().flatten() {
                            *v = v.clamp(0.0, 1.0);
                        }
                        let order = match fit.degree {
                            1 => "1st".to_string(),
                            2 => "2nd".to_string(),
                            3 => "3rd".to_string(),
                            d => format!("{d}th"),
                        };
                        draw(
                            &format!("combined score over {over} ({order}-order fit; dots: runs)"),
                            &fit.xs,
                            &fit.ys,
                            &fit.z,
                        )?
                    }
                    None => grid.clone(),
                };
                figures.push((format!("score_contour{suffix}"), fitted));
                figures.push((format!("score_grid{suffix}"), grid));
            }
        }
        Ok(figures)
    }
}

/// A panel figure before it is drawn (so that tests can read its series).
#[derive(Debug, Clone)]
struct PanelFigure {
    /// The file stem.
    name: String,
    /// The figure's title.
    title: String,
    /// The x axis label.
    x_label: String,
    /// The panels, drawn in a grid of `columns`.
    panels: Vec<asfm_plot::Panel>,
    columns: usize,
}

/// One panel: `value` of each group's rows against axis `xi`, one line per group; a run
/// without the value (a failed run, a missing metric) is a NaN, which breaks the line.
fn panel(
    title: String,
    key: &str,
    y_label: String,
    threshold: Option<f64>,
    groups: &[(String, Vec<&RunResult>)],
    xi: usize,
    value: &dyn Fn(&RunResult) -> Option<f64>,
) -> asfm_plot::Panel {
    asfm_plot::Panel {
        title,
        y_label,
        threshold,
        integer: is_count(key),
        y_range: None,
        series: groups
            .iter()
            .map(|(name, rows)| asfm_plot::Series {
                name: name.clone(),
                points: rows
                    .iter()
                    .map(|r| {
                        (
                            number(&r.values[xi]).unwrap_or(f64::NAN),
                            value(r).unwrap_or(f64::NAN),
                        )
                    })
                    .collect(),
            })
            .collect(),
    }
}

/// The combined score against axis `xi`, the threshold line at 0.5.
fn score_panel(title: String, groups: &[(String, Vec<&RunResult>)], xi: usize) -> asfm_plot::Panel {
    panel(
        title,
        "score",
        "score".into(),
        Some(0.5),
        groups,
        xi,
        &|r: &RunResult| r.score(),
    )
}

/// The value at a dotted key (`sim.noise_px`) of a configuration table.
fn lookup<'a>(table: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    match key.split_once('.') {
        Some((head, rest)) => lookup(table.get(head)?.as_table()?, rest),
        None => table.get(key),
    }
}

/// A metric of a summary row.
type MetricOf = Box<dyn Fn(&RunResult) -> Option<f64>>;

/// Whether a metric is a count or a yes/no (integer ticks in the figures).
fn is_count(key: &str) -> bool {
    [
        "_found",
        "_truth",
        "_matched",
        "tree_correct",
        "segmentation.points",
    ]
    .iter()
    .any(|s| key.ends_with(s))
}

/// The axis label of a swept key, with its unit when the key names one.
fn axis_label(axis: &Axis) -> String {
    match axis.key.as_str() {
        "sim.theta_deg" => "illumination offset θ (deg)".into(),
        "sim.completion" => "NMC completion (fraction of the ellipse)".into(),
        "sim.noise_px" => "image noise σ (px)".into(),
        "sim.outlier_fraction" => "gross outliers (fraction of sightings)".into(),
        "sim.slide_fraction" => "sliding tracks (fraction of tracks)".into(),
        k if k.ends_with("_deg") => format!("{k} (deg)"),
        k if k.ends_with("_px") => format!("{k} (px)"),
        k if k.ends_with("_s") => format!("{k} (s)"),
        k => k.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TINY: &str = r#"
name = "tiny"
sets = ["sim.frames=20"]
[base.sim]
points = 300
[base.segment]
k = 7
[[axis]]
key = "sim.seed"
values = [1, 2]
[[axis]]
key = "sim.theta_deg"
values = [-30, 0.5, 30]
"#;

    #[test]
    fn product_is_cartesian_first_axis_slowest() {
        let s = Sweep::parse(TINY, "tiny").unwrap();
        let p = s.product();
        assert_eq!(p.len(), 6);
        let text: Vec<String> = p
            .iter()
            .map(|r| r.iter().map(value_text).collect::<Vec<_>>().join(" "))
            .collect();
        assert_eq!(text, ["1 -30", "1 0.5", "1 30", "2 -30", "2 0.5", "2 30"]);
    }

    #[test]
    fn plan_applies_base_sets_and_axis_values() {
        let runs = Sweep::parse(TINY, "tiny").unwrap().plan().unwrap();
        assert_eq!(runs[4].name, "seed=2+theta_deg=0.5");
        let c = &runs[4].config;
        assert_eq!((c.sim.seed, c.sim.theta_deg), (2, 0.5));
        assert_eq!((c.sim.points, c.sim.frames), (300, 20));
        assert_eq!(c.segment.k, asfm_segment::SegmentCount::Fixed(7));
        // Nothing else differs from the defaults.
        let mut d = Config::resolve(None, "d", &["segment.k=7".into()]).unwrap();
        d.sim.seed = 2;
        d.sim.theta_deg = 0.5;
        d.sim.points = 300;
        d.sim.frames = 20;
        assert_eq!(*c, d);
    }

    #[test]
    fn round_trips_through_its_toml() {
        for s in [Sweep::parse(TINY, "tiny").unwrap()]
            .into_iter()
            .chain(PRESETS.iter().map(|p| Sweep::preset(p).unwrap()))
        {
            let again = Sweep::parse(&s.to_toml(), "again").unwrap();
            assert_eq!(s, again);
        }
    }

    #[test]
    fn presets_have_the_seeds_runs() {
        use asfm_segment::SegmentCount::Fixed;
        let illum = Sweep::preset("illumination").unwrap().plan().unwrap();
        assert_eq!(illum.len(), 26);
        assert_eq!(illum[0].name, "route=nmc+theta_deg=-90");
        assert_eq!(illum[25].name, "route=flyby+theta_deg=90");
        assert_eq!(illum[0].config.segment.k, Fixed(22));
        assert_eq!(illum[25].config.segment.k, Fixed(10));
        let compl = Sweep::preset("nmc-completion").unwrap().plan().unwrap();
        assert_eq!(compl.len(), 7 * 13);
        assert_eq!(compl[0].config.sim.completion, 0.25);
        assert_eq!(compl[90].config.sim.completion, 1.0);
        assert_eq!(compl[90].config.sim.theta_deg, 90.0);
        let pose = Sweep::preset("pose-noise").unwrap().plan().unwrap();
        assert_eq!(pose.len(), 2 * 2 * 4 * 3);
        assert_eq!(
            pose[47].name,
            "route=flyby+pose_error_kind=drift+pose_noise_deg=0.2+pose_noise_units=0.05"
        );
        let last = &pose[47].config.sim;
        assert_eq!(last.pose_error_kind, asfm_sim::PoseErrorKind::Drift);
        assert_eq!((last.pose_noise_deg, last.pose_noise_units), (0.2, 0.05));
        assert_eq!(pose[0].config.sim.pose_noise_deg, 0.0);
        assert!(
            Sweep::preset("nope")
                .unwrap_err()
                .to_string()
                .contains("illumination")
        );
    }

    #[test]
    fn the_robustness_preset_has_its_64_runs() {
        let runs = Sweep::preset("robustness").unwrap().plan().unwrap();
        assert_eq!(runs.len(), 2 * 4 * 4 * 2);
        let mut seen = std::collections::BTreeSet::new();
        for r in &runs {
            let s = &r.config.sim;
            assert!([0.25, 0.5, 1.0, 2.0].contains(&s.noise_px), "{}", r.name);
            assert!(
                [0.0, 0.05, 0.1, 0.2].contains(&s.outlier_fraction),
                "{}",
                r.name
            );
            assert!([0.0, 0.05].contains(&s.slide_fraction), "{}", r.name);
            // Nothing else of the defaults moves.
            let d = asfm_sim::Params {
                route: s.route,
                noise_px: s.noise_px,
                outlier_fraction: s.outlier_fraction,
                slide_fraction: s.slide_fraction,
                ..Default::default()
            };
            assert_eq!(*s, d, "{}", r.name);
            seen.insert(format!(
                "{}/{}/{}/{}",
                s.route.name(),
                s.noise_px,
                s.outlier_fraction,
                s.slide_fraction
            ));
        }
        assert_eq!(seen.len(), 64, "every combination once");
        assert_eq!(
            runs[0].name,
            "route=nmc+noise_px=0.25+outlier_fraction=0+slide_fraction=0"
        );
        assert_eq!(
            runs[1].name,
            "route=nmc+noise_px=0.25+outlier_fraction=0+slide_fraction=0.05"
        );
        let last = &runs[63].config.sim;
        assert_eq!(last.route, asfm_sim::Route::Flyby);
        assert_eq!(
            (last.noise_px, last.outlier_fraction, last.slide_fraction),
            (2.0, 0.2, 0.05)
        );
        assert_eq!(
            runs[63].config.segment.k,
            asfm_segment::SegmentCount::Fixed(10)
        );
    }

    /// The robustness preset's first two rows (NMC, σ = 0.25 px, no outliers, without and
    /// with 5 % slides) on a reduced scene, through the sweep runner: both run to an
    /// evaluation and the summary has their rows.
    #[test]
    #[ignore = "a minute or more; run with --release -- --ignored"]
    fn the_robustness_preset_first_rows_run() {
        let mut sweep = Sweep::preset("robustness").unwrap();
        for axis in sweep.axes.iter_mut() {
            if axis.key != "sim.slide_fraction" {
                axis.values.truncate(1);
            }
        }
        sweep.sets = vec!["sim.points=600".into(), "sim.frames=40".into()];
        let planned = sweep.plan().unwrap();
        let full = Sweep::preset("robustness").unwrap().plan().unwrap();
        assert_eq!(planned.len(), 2);
        for (a, b) in planned.iter().zip(&full) {
            assert_eq!(a.name, b.name);
        }
        let dir = tempfile::tempdir().unwrap();
        let options = SweepOptions {
            out: dir.path().join("robustness"),
            jobs: 1,
        };
        let summary = run_sweep(&sweep, &options, &|_, _, _| {}).unwrap();
        assert_eq!(summary.rows.len(), 2);
        for row in &summary.rows {
            assert_eq!(row.status, RunStatus::Ran, "{}: {:?}", row.name, row.error);
            assert!(row.evaluation.is_some(), "{}", row.name);
            assert!(row.score().is_some_and(|s| (0.0..=1.0).contains(&s)));
        }
        let table = summary.table();
        assert!(table.contains("slide_fraction"), "{table}");
        assert!(options.out.join("summary.csv").exists());
    }

    #[test]
    fn the_generalization_preset_has_its_120_runs_theta_slowest() {
        let runs = Sweep::preset("generalization").unwrap().plan().unwrap();
        assert_eq!(runs.len(), 2 * 30 * 2);
        let mut seen = std::collections::BTreeSet::new();
        for r in &runs {
            let s = &r.config.sim;
            assert!([0.0, 30.0].contains(&s.theta_deg), "{}", r.name);
            assert!((1..=30).contains(&s.satellite_seed), "{}", r.name);
            // The satellite is the seed's random one, everything else the defaults.
            let mut d = asfm_sim::Params {
                route: s.route,
                theta_deg: s.theta_deg,
                satellite_seed: s.satellite_seed,
                ..Default::default()
            };
            d.satellite = asfm_sim::generator::random_satellite(&d).unwrap();
            assert_eq!(*s, d, "{}", r.name);
            assert_ne!(s.satellite, asfm_sim::Satellite::nominal(), "{}", r.name);
            seen.insert((s.route.name(), s.satellite_seed, s.theta_deg as i64));
        }
        assert_eq!(seen.len(), 120, "every combination once");
        assert_eq!(runs[0].name, "theta_deg=0+satellite_seed=1+route=nmc");
        assert_eq!(runs[1].name, "theta_deg=0+satellite_seed=1+route=flyby");
        // The θ = 0 half comes first, seeds 1-15 (the tuned half) first within it.
        assert!(runs[..60].iter().all(|r| r.config.sim.theta_deg == 0.0));
        assert!(runs[..30].iter().all(|r| r.config.sim.satellite_seed <= 15));
        assert_eq!(runs[119].name, "theta_deg=30+satellite_seed=30+route=flyby");
        assert_eq!(
            runs[119].config.segment.k,
            asfm_segment::SegmentCount::Fixed(10)
        );
    }

    /// The generalization preset's first two rows (random satellite 1 on both routes at
    /// θ = 0) on a reduced scene, through the sweep runner, with the per-satellite table.
    #[test]
    #[ignore = "a minute or more; run with --release -- --ignored"]
    fn the_generalization_preset_first_rows_run() {
        let mut sweep = Sweep::preset("generalization").unwrap();
        for axis in sweep.axes.iter_mut() {
            if axis.key != "sim.route" {
                axis.values.truncate(1);
            }
        }
        sweep.sets = vec!["sim.points=800".into(), "sim.frames=40".into()];
        let planned = sweep.plan().unwrap();
        let full = Sweep::preset("generalization").unwrap().plan().unwrap();
        assert_eq!(planned.len(), 2);
        for (a, b) in planned.iter().zip(&full) {
            assert_eq!(a.name, b.name);
            assert_eq!(a.config.sim.satellite, b.config.sim.satellite);
        }
        let dir = tempfile::tempdir().unwrap();
        let options = SweepOptions {
            out: dir.path().join("generalization"),
            jobs: 1,
        };
        let summary = run_sweep(&sweep, &options, &|_, _, _| {}).unwrap();
        assert_eq!(summary.rows.len(), 2);
        for row in &summary.rows {
            assert_eq!(row.status, RunStatus::Ran, "{}: {:?}", row.name, row.error);
            let e = row.evaluation.as_ref().unwrap();
            assert!(e.get("reconstruction.scene_size").is_some_and(|s| s > 3.0));
        }
        let per = std::fs::read_to_string(options.out.join("per_satellite.csv")).unwrap();
        assert!(
            per.starts_with("satellite_seed,runs,evaluated,passed"),
            "{per}"
        );
        assert!(per.lines().nth(1).unwrap().starts_with("1,2,2,"), "{per}");
    }

    #[test]
    fn ej_passes_at_the_larger_of_its_limit_and_one_percent_of_the_size() {
        let ej = THRESHOLDS
            .iter()
            .find(|t| t.key == "joints.location_error")
            .unwrap();
        let with = |e: f64, size: Option<f64>| {
            let mut pairs = vec![("joints.location_error", e)];
            if let Some(s) = size {
                pairs.push(("reconstruction.scene_size", s));
            }
            eval(&pairs)
        };
        // The nominal satellite (size 10): 0.1 either way.
        assert!(ej.passes(&with(0.1, Some(10.0))) && !ej.passes(&with(0.11, Some(10.0))));
        // A 15-unit satellite passes up to 0.15; a small one still at 0.1.
        assert!(ej.passes(&with(0.149, Some(15.0))) && !ej.passes(&with(0.151, Some(15.0))));
        assert!(ej.passes(&with(0.1, Some(4.0))) && !ej.passes(&with(0.101, Some(4.0))));
        assert!(ej.passes(&with(0.1, None)) && !ej.passes(&with(0.101, None)));
        assert!((ej.score(&with(0.15, Some(15.0))) - 0.5).abs() < 1e-12);
        assert!(
            ej.describe()
                .contains("max(0.1, 0.01 × reconstruction.scene_size)")
        );
    }

    #[test]
    fn the_attribution_csv_names_the_first_wrong_stage() {
        use crate::StageName::*;
        let a = Attribution {
            run: "r".into(),
            failed_checks: vec!["segmentation.parts_found"],
            tried: vec![
                (Rayspace, Some(vec!["segmentation.parts_found"])),
                (Segment, Some(vec![])),
            ],
            first_wrong: Some(Segment),
            errors: vec![],
        };
        let b = Attribution {
            run: "s".into(),
            failed_checks: vec!["workspace.pgc"],
            tried: ORACLE_STAGES.iter().map(|&s| (s, None)).collect(),
            first_wrong: None,
            errors: vec!["x".into()],
        };
        let csv = attribution_csv(&[a, b]);
        let lines: Vec<&str> = csv.lines().collect();
        assert!(
            lines[0].starts_with("run,failed_checks,first_wrong,oracle_rayspace,oracle_segment")
        );
        assert_eq!(
            lines[1],
            "r,segmentation.parts_found,segment,segmentation.parts_found,pass,,,,"
        );
        assert_eq!(
            lines[2],
            "s,workspace.pgc,none,error,error,error,error,error,error"
        );
    }

    #[test]
    fn bad_sweeps_name_the_problem() {
        let e = |t: &str| Sweep::parse(t, "f.toml").unwrap_err().to_string();
        assert!(
            e("name = \"x\"\n[[axis]]\nkey = \"sim.nope\"\nvalues = [1]\n").contains("sim.nope")
        );
        assert!(
            e("name = \"x\"\n[[axis]]\nkey = \"sim.seed\"\nvalues = []\n").contains("no values")
        );
        assert!(e("name = \"x\"\naxis = []\n").contains("at least one"));
        assert!(
            e("name = \"x\"\n[[axis]]\nkey = \"sim.frames\"\nvalues = [0]\n").contains("frames")
        );
        assert!(
            e("name = \"x\"\n[[axis]]\nkey = \"sim.seed\"\nvalues = [1, 1]\n").contains("repeats")
        );
        assert!(e("name = \"x y\"\n[[axis]]\nkey = \"sim.seed\"\nvalues = [1]\n").contains("name"));
        assert!(
            e("name = \"x\"\nbogus = 1\n[[axis]]\nkey = \"sim.seed\"\nvalues = [1]\n")
                .contains("bogus")
        );
        assert!(e("name = \"x\"\n[base.sim]\npoints = \"many\"\n[[axis]]\nkey = \"sim.seed\"\nvalues = [1]\n").contains("points"));
    }

    fn eval(pairs: &[(&str, f64)]) -> Evaluation {
        let mut e = Evaluation::default();
        for (k, v) in pairs {
            e.set(k, Some(*v));
        }
        e
    }

    fn perfect() -> Vec<(&'static str, f64)> {
        vec![
            ("segmentation.misclassification", 0.0),
            ("segmentation.parts_found", 6.0),
            ("segmentation.parts_truth", 6.0),
            ("chain.joints_matched", 5.0),
            ("chain.joints_truth", 5.0),
            ("chain.tree_correct", 1.0),
            ("reconstruction.e3d", 0.0),
            ("joints.axis_error_deg", 0.0),
            ("joints.location_error", 0.0),
            ("joints.angle_range_error_deg", 0.0),
            ("workspace.pgc", 1.0),
        ]
    }

    #[test]
    fn score_is_one_when_perfect_and_half_at_every_threshold() {
        assert_eq!(score(&eval(&perfect())), 1.0);
        assert!(THRESHOLDS.iter().all(|t| t.passes(&eval(&perfect()))));
        let at = [
            ("segmentation.misclassification", 0.05),
            ("reconstruction.e3d", 0.02),
            ("joints.axis_error_deg", 2.0),
            ("joints.location_error", 0.1),
            ("joints.angle_range_error_deg", 2.0),
            ("workspace.pgc", 0.95),
        ];
        let mut p = perfect();
        p.retain(|(k, _)| !at.iter().any(|(a, _)| a == k));
        p.extend(at);
        let e = eval(&p);
        for t in THRESHOLDS
            .iter()
            .filter(|t| at.iter().any(|(k, _)| *k == t.key))
        {
            assert!(
                (t.score(&e) - 0.5).abs() < 1e-12,
                "{}: {}",
                t.key,
                t.score(&e)
            );
            assert!(t.passes(&e), "{} at its threshold passes", t.key);
        }
        // One part too many: that check fails and scores 1/2; a missing metric scores 0.
        let mut p = perfect();
        p[1].1 = 7.0;
        p.retain(|(k, _)| *k != "workspace.pgc");
        let e = eval(&p);
        let failed: Vec<_> = THRESHOLDS
            .iter()
            .filter(|t| !t.passes(&e))
            .map(|t| t.key)
            .collect();
        assert_eq!(failed, ["segmentation.parts_found", "workspace.pgc"]);
        assert!((score(&e) - (7.0 + 0.5) / 9.0).abs() < 1e-12);
    }

    #[test]
    fn names_use_full_keys_when_leaves_collide_and_quote_for_the_shell() {
        let s = Sweep::parse(
            "name = \"x\"\n[[axis]]\nkey = \"sim.seed\"\nvalues = [1]\n[[axis]]\nkey = \"segment.seed\"\nvalues = [3]\n",
            "x",
        )
        .unwrap();
        assert_eq!(s.plan().unwrap()[0].name, "sim.seed=1+segment.seed=3");
        assert_eq!(shell_quote("/a/b=c+d"), "/a/b=c+d");
        assert_eq!(shell_quote("/a b/it's"), r"'/a b/it'\''s'");
    }
}

#[cfg(test)]
mod figure_tests {
    use super::*;

    /// A summary of `sweep` without running anything: each row's evaluation is `eval(values)`
    /// (`None` makes a failed row).
    pub(super) fn fake_summary(
        sweep: &str,
        eval: &dyn Fn(&[toml::Value]) -> Option<Evaluation>,
    ) -> Summary {
        let sweep = Sweep::parse(sweep, "fake").unwrap();
        let rows = sweep
            .plan()
            .unwrap()
            .into_iter()
            .map(|p| {
                let evaluation = eval(&p.values);
                RunResult {
                    index: p.index,
                    name: p.name,
                    values: p.values,
                    status: if evaluation.is_some() {
                        RunStatus::Ran
                    } else {
                        RunStatus::Failed
                    },
                    error: evaluation.is_none().then(|| "it failed".to_string()),
                    run_time_s: evaluation.as_ref().map(|_| 12.5),
                    evaluation,
                    wall_s: None,
                }
            })
            .collect();
        Summary {
            sweep,
            rows,
            wall_s: None,
            jobs: None,
        }
    }

    /// An evaluation whose errors grow with `bad` (0 = perfect).
    pub(super) fn graded(bad: f64) -> Evaluation {
        let mut e = Evaluation::default();
        for (k, v) in [
            ("segmentation.misclassification", 0.01 * bad),
            ("segmentation.parts_found", 6.0 + (bad / 2.0).floor()),
            ("segmentation.parts_truth", 6.0),
            ("chain.joints_matched", 5.0 - (bad / 3.0).floor().min(5.0)),
            ("chain.joints_truth", 5.0),
            ("chain.tree_correct", if bad < 2.0 { 1.0 } else { 0.0 }),
            ("reconstruction.e3d", 0.005 * bad),
            ("joints.axis_error_deg", 0.5 * bad),
            ("joints.location_error", 0.02 * bad),
            ("workspace.pgc", 1.0 - 0.01 * bad),
            ("timing_s.rigid", 3.0 + bad),
        ] {
            e.set(k, Some(v));
        }
        // Eφrange missing at the worst runs: a NaN in its panels.
        if bad < 4.0 {
            e.set("joints.angle_range_error_deg", Some(0.4 * bad));
        }
        e
    }

    pub(super) fn num(v: &toml::Value) -> f64 {
        number(v).unwrap()
    }

    pub(super) const ILLUMINATION: &str = r#"
name = "illumination"
[[axis]]
key = "sim.route"
values = ["nmc", "flyby"]
[[axis]]
key = "sim.theta_deg"
values = [-90, -45, 0, 45, 90]
"#;

    pub(super) const COMPLETION: &str = r#"
name = "nmc-completion"
[base.sim]
route = "nmc"
[[axis]]
key = "sim.completion"
values = [0.25, 0.5, 0.75, 1.0]
[[axis]]
key = "sim.theta_deg"
values = [-90, -45, 0, 45, 90]
"#;

    pub(super) fn illumination() -> Summary {
        fake_summary(ILLUMINATION, &|v| {
            let theta = num(&v[1]);
            (theta != 45.0 || value_text(&v[0]) == "flyby").then(|| {
                graded(theta.abs() / 15.0 + if value_text(&v[0]) == "nmc" { 0.0 } else { 1.0 })
            })
        })
    }

    pub(super) fn completion() -> Summary {
        fake_summary(COMPLETION, &|v| {
            Some(graded(num(&v[1]).abs() / 15.0 + 4.0 * (1.0 - num(&v[0]))))
        })
    }

    const ROBUST: &str = r#"
name = "robust"
[[axis]]
key = "sim.route"
values = ["nmc", "flyby"]
[[axis]]
key = "sim.noise_px"
values = [0.25, 0.5, 1.0, 2.0]
[[axis]]
key = "sim.outlier_fraction"
values = [0.0, 0.1, 0.2]
[[axis]]
key = "sim.slide_fraction"
values = [0.0, 0.05]
"#;

    /// How bad a fake robustness run is: σ, outliers and slides add up, the fly-by is worse.
    fn badness(v: &[toml::Value]) -> f64 {
        let flyby = if value_text(&v[0]) == "flyby" {
            0.5
        } else {
            0.0
        };
        2.0 * num(&v[1]) + 10.0 * num(&v[2]) + 20.0 * num(&v[3]) + flyby
    }

    /// The NMC at σ = 1 px without outliers or slides failed.
    fn robust() -> Summary {
        fake_summary(ROBUST, &|v| {
            let failed = value_text(&v[0]) == "nmc"
                && num(&v[1]) == 1.0
                && num(&v[2]) == 0.0
                && num(&v[3]) == 0.0;
            (!failed).then(|| graded(badness(v)))
        })
    }

    fn same(got: &[(f64, f64)], want: &[(f64, f64)]) -> bool {
        got.len() == want.len()
            && got.iter().zip(want).all(|(g, w)| {
                g.0 == w.0 && ((g.1 - w.1).abs() < 1e-12 || (g.1.is_nan() && w.1.is_nan()))
            })
    }

    fn names(series: &[asfm_plot::Series]) -> Vec<&str> {
        series.iter().map(|s| s.name.as_str()).collect()
    }

    #[test]
    fn two_numeric_axes_get_the_metrics_against_each_through_the_reference_run() {
        let s = robust();
        let slices = s.slice_figures();
        let stems: Vec<&str> = slices.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(
            stems,
            [
                "overview_vs_noise_px",
                "score_vs_noise_px_by_outlier_fraction",
                "score_vs_noise_px_by_slide_fraction",
                "overview_vs_outlier_fraction",
                "score_vs_outlier_fraction_by_noise_px",
                "score_vs_outlier_fraction_by_slide_fraction",
            ],
            "slide_fraction has two values: no figure against it"
        );
        let score_at = |route: &str, sigma: f64, outliers: f64, slides: f64| {
            let v: Vec<toml::Value> =
                vec![route.into(), sigma.into(), outliers.into(), slides.into()];
            score(&graded(badness(&v)))
        };

        // Against σ: outliers and slides at 0 (their defaults), one line per route; the
        // failed run is a NaN, not a missing point.
        let vs_sigma = &slices[0];
        assert!(
            vs_sigma
                .title
                .contains("(outlier_fraction=0, slide_fraction=0)"),
            "{}",
            vs_sigma.title
        );
        assert_eq!(vs_sigma.x_label, "image noise σ (px)");
        assert_eq!(vs_sigma.panels.len(), 1 + THRESHOLDS.len());
        for p in &vs_sigma.panels {
            assert_eq!(names(&p.series), ["nmc", "flyby"], "{}", p.title);
            for line in &p.series {
                let xs: Vec<f64> = line.points.iter().map(|p| p.0).collect();
                assert_eq!(xs, [0.25, 0.5, 1.0, 2.0], "{} {}", p.title, line.name);
            }
        }
        let sigmas = [0.25, 0.5, 1.0, 2.0];
        let want = |route: &str| -> Vec<(f64, f64)> {
            sigmas
                .iter()
                .map(|&x| {
                    let failed = route == "nmc" && x == 1.0;
                    (
                        x,
                        if failed {
                            f64::NAN
                        } else {
                            score_at(route, x, 0.0, 0.0)
                        },
                    )
                })
                .collect()
        };
        let score_panel = &vs_sigma.panels[0];
        assert_eq!(score_panel.threshold, Some(0.5));
        assert!(
            same(&score_panel.series[0].points, &want("nmc")),
            "{:?}",
            score_panel.series[0]
        );
        assert!(
            same(&score_panel.series[1].points, &want("flyby")),
            "{:?}",
            score_panel.series[1]
        );
        let e3d = vs_sigma
            .panels
            .iter()
            .find(|p| p.title.starts_with("E3D"))
            .unwrap();
        assert_eq!(e3d.threshold, Some(0.02));
        let e3d_flyby: Vec<(f64, f64)> = sigmas
            .iter()
            .map(|&x| (x, 0.005 * (2.0 * x + 0.5)))
            .collect();
        assert!(
            same(&e3d.series[1].points, &e3d_flyby),
            "{:?}",
            e3d.series[1]
        );
        // Eφrange is missing where the run is bad (σ = 2 px): a NaN.
        let range = vs_sigma
            .panels
            .iter()
            .find(|p| p.title.starts_with("Eφrange"))
            .unwrap();
        assert!(range.series[1].points[3].1.is_nan());
        assert!(range.series[1].points[2].1.is_finite());

        // Against the outlier share: σ at its default 0.5 px, slides at 0.
        let vs_outliers = &slices[3];
        assert!(
            vs_outliers
                .title
                .contains("(noise_px=0.5, slide_fraction=0)"),
            "{}",
            vs_outliers.title
        );
        let shares = [0.0, 0.1, 0.2];
        let want: Vec<(f64, f64)> = shares
            .iter()
            .map(|&o| (o, score_at("nmc", 0.5, o, 0.0)))
            .collect();
        assert!(same(&vs_outliers.panels[0].series[0].points, &want));

        // The score against σ, one panel per route, one line per outlier share.
        let by = &slices[1];
        let titles: Vec<&str> = by.panels.iter().map(|p| p.title.as_str()).collect();
        assert_eq!(titles, ["combined score, nmc", "combined score, flyby"]);
        assert!(by.title.contains("(slide_fraction=0)"), "{}", by.title);
        for p in &by.panels {
            assert_eq!(
                p.y_range,
                Some((0.0, 1.0)),
                "the route panels share a scale"
            );
            assert_eq!(
                names(&p.series),
                [
                    "outlier_fraction=0",
                    "outlier_fraction=0.1",
                    "outlier_fraction=0.2"
                ]
            );
        }
        let want: Vec<(f64, f64)> = sigmas
            .iter()
            .map(|&x| (x, score_at("flyby", x, 0.2, 0.0)))
            .collect();
        assert!(same(&by.panels[1].series[2].points, &want));
        let by_slides = &slices[2];
        assert_eq!(
            names(&by_slides.panels[0].series),
            ["slide_fraction=0", "slide_fraction=0.05"]
        );
        assert!(by_slides.title.contains("(outlier_fraction=0)"));

        // Every figure draws, the failed run and the missing metric notwithstanding; the
        // per-metric figures are against the outlier share (the last axis with ≥ 3 values).
        let figures = s.figures().unwrap();
        let all: Vec<&str> = figures.iter().map(|f| f.0.as_str()).collect();
        for stem in stems
            .iter()
            .chain(&["overview", "score", "reconstruction_e3d"])
        {
            assert!(all.contains(stem), "no {stem} in {all:?}");
        }
        assert!(
            all.contains(&"score_contour_route=nmc_slide_fraction=0"),
            "{all:?}"
        );
        let overview = &figures.iter().find(|f| f.0 == "overview").unwrap().1;
        assert!(overview.svg.contains("against sim.outlier_fraction"));
        let slice = &figures
            .iter()
            .find(|f| f.0 == "overview_vs_noise_px")
            .unwrap()
            .1;
        assert!(slice.png.starts_with(b"\x89PNG") && slice.svg.contains("flyby"));
    }

    #[test]
    fn the_reference_value_is_the_runs_default_when_swept_else_the_first() {
        let text = ROBUST.replace("[0.25, 0.5, 1.0, 2.0]", "[1.0, 2.0, 4.0]");
        let s = fake_summary(&text, &|v| Some(graded(badness(v))));
        let vs_outliers = s
            .slice_figures()
            .into_iter()
            .find(|f| f.name == "overview_vs_outlier_fraction")
            .unwrap();
        assert!(
            vs_outliers.title.contains("(noise_px=1, "),
            "{}",
            vs_outliers.title
        );
        // The sweep's sets move the default.
        let text = text.replace(
            "name = \"robust\"",
            "name = \"robust\"\nsets = [\"sim.noise_px=2\"]",
        );
        let s = fake_summary(&text, &|v| Some(graded(badness(v))));
        assert_eq!(s.reference_values(), [0, 1, 0, 0]);
    }

    #[test]
    fn one_numeric_axis_gets_no_slice_figures() {
        let s = illumination();
        assert!(s.slice_figures().is_empty());
        let stems: Vec<String> = s.figures().unwrap().into_iter().map(|f| f.0).collect();
        assert_eq!(&stems[..2], ["overview", "score"]);
        assert!(stems.iter().all(|s| !s.contains("_vs_")), "{stems:?}");
        assert_eq!(stems.last().map(String::as_str), Some("run_time_s"));
        // θ against completion but not again the `score` figure (nothing else varies).
        let stems: Vec<String> = completion()
            .figures()
            .unwrap()
            .into_iter()
            .map(|f| f.0)
            .collect();
        for stem in [
            "overview_vs_completion",
            "overview_vs_theta_deg",
            "score_vs_completion_by_theta_deg",
        ] {
            assert!(stems.iter().any(|s| s == stem), "no {stem} in {stems:?}");
        }
        assert!(
            !stems
                .iter()
                .any(|s| s == "score_vs_theta_deg_by_completion")
        );
    }

    /// Writes the figures of the fake illumination and completion sweeps into
    /// $ASFM_FIGURE_DUMP (to compare the figures before and after a change byte for byte).
    #[test]
    #[ignore = "a tool: ASFM_FIGURE_DUMP=DIR cargo test -p asfm-pipeline dump -- --ignored"]
    fn dump_fake_sweep_figures() {
        let dir = PathBuf::from(std::env::var("ASFM_FIGURE_DUMP").unwrap());
        for (name, s) in [
            ("illumination", illumination()),
            ("completion", completion()),
        ] {
            s.write(&dir.join(name)).unwrap();
        }
    }
}
