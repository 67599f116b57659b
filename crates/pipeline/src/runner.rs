//! Runs the stage graph in a run folder with caching.

use crate::config::Config;
use crate::manifest::{Manifest, StageRecord, StageStatus};
use crate::stage::StageName;
use crate::{Error, figures, oracle};
use asfm_io::{Digest, Provenance, digest_hex};
use asfm_types::{Artifact, Evaluation, Observations, Progress};
use std::any::Any;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// The run folder.
    pub out: PathBuf,
    /// Stop after this stage (evaluate still scores what exists, unless this is `sim`).
    pub until: Option<StageName>,
    /// Recompute this stage and every later one even when cached.
    pub from: Option<StageName>,
    /// Recompute every stage.
    pub force: bool,
    /// Replace these stages' outputs by ones derived from the truth.
    pub oracles: Vec<StageName>,
    /// Run only this stage, from cached inputs (`asfm stage NAME`).
    pub only: Option<StageName>,
}

/// The outcome of one stage in this invocation.
#[derive(Debug, Clone, PartialEq)]
pub struct StageOutcome {
    /// The stage.
    pub stage: StageName,
    /// Ran, cached, oracle or imported.
    pub status: StageStatus,
    /// Wall time of the computation that made the outputs (from the manifest when cached).
    pub time_s: f64,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// The run folder.
    pub run_dir: PathBuf,
    /// Stage by stage, in order.
    pub outcomes: Vec<StageOutcome>,
    /// Stages left out and why (e.g. no cameras).
    pub skipped: Vec<(StageName, String)>,
    /// The evaluation, when evaluate ran or was cached.
    pub evaluation: Option<Evaluation>,
    /// The sim summary lines, when the observations were simulated.
    pub sim_summary: Option<Vec<String>>,
    /// What a stage could not do well enough to trust (e.g. a segmentation that labels fewer
    /// than half of the tracks), one line each, shown under the stage table.
    pub warnings: Vec<String>,
    /// What a stage measured that every later one uses (the screen's noise σ and its
    /// rejections), one line each, shown under the stage table.
    pub notes: Vec<String>,
}

/// Receives stage-level events; the CLI shows them as progress bars.
pub trait Reporter {
    /// The progress sink a stage reports into.
    fn progress(&self, stage: StageName) -> &dyn Progress;
    /// A stage finished (ran, cached or oracle).
    fn finished(&self, outcome: &StageOutcome) {
        let _ = outcome;
    }
}

/// A reporter that ignores everything.
#[derive(Debug, Default)]
pub struct Silent;

impl Reporter for Silent {
    fn progress(&self, _stage: StageName) -> &dyn Progress {
        &asfm_types::NoProgress
    }
}

/// The artifacts of a run folder, loaded on demand.
pub(crate) struct Store {
    dir: PathBuf,
    loaded: BTreeMap<&'static str, Box<dyn Any>>,
    digests: BTreeMap<&'static str, Digest>,
}

impl Store {
    pub(crate) fn dir(&self) -> &Path {
        &self.dir
    }

    fn path(&self, name: &str) -> PathBuf {
        artifact_path(&self.dir, name)
    }

    /// Whether the artifact exists (in memory or on disk).
    pub(crate) fn has(&self, name: &'static str) -> bool {
        self.loaded.contains_key(name) || self.path(name).exists()
    }

    /// The artifact's payload digest (reads only the header).
    pub(crate) fn digest(&mut self, name: &'static str) -> Result<Digest, Error> {
        if let Some(d) = self.digests.get(name) {
            return Ok(*d);
        }
        let header = asfm_io::read_header(&self.path(name))?;
        self.digests.insert(name, header.payload_digest);
        Ok(header.payload_digest)
    }

    /// Loads an artifact into memory (once); [`Store::peek`] then borrows it.
    pub(crate) fn load<A: Artifact + 'static>(&mut self, name: &'static str) -> Result<(), Error> {
        if !self.loaded.contains_key(name) {
            let (header, value) = asfm_io::read_artifact::<A>(&self.path(name))?;
            self.digests.insert(name, header.payload_digest);
            self.loaded.insert(name, Box::new(value));
        }
        if self.loaded[name].downcast_ref::<A>().is_none() {
            return Err(Error::Internal("artifact stored under the wrong type"));
        }
        Ok(())
    }

    /// Loads an artifact if it exists; returns whether it does.
    pub(crate) fn load_opt<A: Artifact + 'static>(
        &mut self,
        name: &'static str,
    ) -> Result<bool, Error> {
        if self.has(name) {
            self.load::<A>(name)?;
            Ok(true)
        } else {
            Ok(false)
        }
    }

    /// A loaded artifact (`None` when [`Store::load`] was not called or it does not exist).
    pub(crate) fn peek<A: Artifact + 'static>(&self, name: &'static str) -> Option<&A> {
        self.loaded.get(name).and_then(|b| b.downcast_ref::<A>())
    }

    /// Loads and borrows an artifact.
    pub(crate) fn get<A: Artifact + 'static>(&mut self, name: &'static str) -> Result<&A, Error> {
        self.load::<A>(name)?;
        self.peek::<A>(name)
            .ok_or(Error::Internal("artifact stored under the wrong type"))
    }

    /// Writes an artifact and keeps it in memory.
    pub(crate) fn put<A: Artifact + 'static>(
        &mut self,
        name: &'static str,
        value: A,
        provenance: &Provenance,
    ) -> Result<Digest, Error> {
        let header = asfm_io::write_artifact(&self.path(name), &value, provenance)?;
        self.digests.insert(name, header.payload_digest);
        self.loaded.insert(name, Box::new(value));
        Ok(header.payload_digest)
    }
}

/// The cache key of a stage: blake3 over its name, version, the versions of the other stages'
/// code it calls (`called`: merge runs rigid's optimizer), canonical params and the payload
/// digests of its inputs (in a fixed order), and the oracle flag.
pub fn cache_key(
    stage: StageName,
    version: u32,
    called: &[(StageName, u32)],
    params_json: &[u8],
    inputs: &[(String, Digest)],
    oracle: bool,
) -> Digest {
    let mut h = blake3::Hasher::new();
    h.update(b"asfm-cache-key-v1\0");
    h.update(stage.as_str().as_bytes());
    h.update(&[0]);
    h.update(&version.to_le_bytes());
    for (other, v) in called {
        h.update(other.as_str().as_bytes());
        h.update(&[0]);
        h.update(&v.to_le_bytes());
    }
    h.update(&(params_json.len() as u64).to_le_bytes());
    h.update(params_json);
    for (name, d) in inputs {
        h.update(name.as_bytes());
        h.update(&[0]);
        h.update(d);
    }
    h.update(&[oracle as u8]);
    *h.finalize().as_bytes()
}

/// Runs the pipeline in `options.out` with `config`.
pub fn run(
    config: &Config,
    options: &RunOptions,
    reporter: &dyn Reporter,
) -> Result<RunReport, Error> {
    let dir = options.out.clone();
    std::fs::create_dir_all(&dir).map_err(|source| Error::Io {
        path: dir.clone(),
        source,
    })?;
    let manifest_path = dir.join("manifest.json");
    let mut manifest = Manifest::load(&manifest_path)?;
    manifest.asfm_version = env!("CARGO_PKG_VERSION").to_string();
    let imported = manifest.origin == "import";
    if manifest.origin.is_empty() {
        manifest.origin = "sim".into();
    }
    asfm_io::atomic_write(
        &dir.join("config.toml"),
        config.to_commented_toml().as_bytes(),
    )?;
    for o in &options.oracles {
        if !o.has_oracle() {
            return Err(Error::Usage(format!(
                "stage `{o}` has no oracle; oracles exist for rayspace, segment, rigid, merge, chain, articulate"
            )));
        }
    }

    let mut store = Store {
        dir: dir.clone(),
        loaded: BTreeMap::new(),
        digests: BTreeMap::new(),
    };
    let mut report = RunReport {
        run_dir: dir.clone(),
        outcomes: vec![],
        skipped: vec![],
        evaluation: None,
        sim_summary: None,
        warnings: vec![],
        notes: vec![],
    };

    // Stage 0: the observations.
    let source = if imported {
        StageName::Import
    } else {
        StageName::Sim
    };
    if options.only == Some(StageName::Sim) && imported {
        return Err(Error::Usage(format!(
            "{}: this run folder was made by `asfm import`; its observations are never replaced by a simulation",
            dir.display()
        )));
    }
    let mut forced = options.force;
    let plan = |s: StageName| options.only.is_none_or(|o| o == s);
    if source == StageName::Sim && plan(StageName::Sim) {
        if options.from == Some(StageName::Sim) {
            forced = true;
        }
        let outcome = run_stage(
            StageName::Sim,
            config,
            options,
            &mut store,
            &mut manifest,
            forced || options.only.is_some(),
            reporter,
        )?;
        report
            .warnings
            .extend(stage_warnings(&manifest, StageName::Sim));
        report.outcomes.push(outcome);
    } else if source == StageName::Import {
        let rec = manifest.stages.get("import").cloned();
        report.outcomes.push(StageOutcome {
            stage: StageName::Import,
            status: StageStatus::Imported,
            time_s: rec.map_or(0.0, |r| r.time_s),
        });
    }
    if !store.has("observations") {
        return Err(Error::MissingArtifact {
            path: store.path("observations"),
            hint: "run `asfm run` (simulate) or `asfm import` first".into(),
        });
    }
    let has_cameras = store.get::<Observations>("observations")?.has_cameras();
    if source == StageName::Sim {
        let (obs, truth) = (
            store.get::<Observations>("observations")?.clone(),
            store.get::<asfm_types::GroundTruth>("truth")?.clone(),
        );
        report.sim_summary = Some(
            asfm_sim::summary(&obs, &truth)
                .to_string()
                .lines()
                .map(String::from)
                .collect(),
        );
    }
    let until_source = matches!(options.until, Some(StageName::Sim | StageName::Import));

    let stages: &[StageName] = if has_cameras {
        &StageName::WITH_CAMERAS
    } else {
        &StageName::WITHOUT_CAMERAS
    };
    if !has_cameras {
        for s in StageName::WITH_CAMERAS.iter().filter(|s| s.needs_cameras()) {
            report.skipped.push((
                *s,
                "the observations carry no camera poses (affine tracks)".into(),
            ));
        }
    }
    if let Some(only) = options.only
        && !stages.contains(&only)
        && only != StageName::Sim
    {
        return Err(Error::Usage(format!(
            "stage `{only}` does not run on these observations ({})",
            if has_cameras {
                "they have cameras"
            } else {
                "they have no cameras"
            }
        )));
    }
    let mut stop = until_source;
    for &stage in stages {
        if stop && (until_source || stage != StageName::Evaluate) {
            continue;
        }
        if options.from == Some(stage) {
            forced = true;
        }
        if !plan(stage) {
            continue;
        }
        let outcome = run_stage(
            stage,
            config,
            options,
            &mut store,
            &mut manifest,
            forced || options.only.is_some(),
            reporter,
        )?;
        report.warnings.extend(stage_warnings(&manifest, stage));
        if stage == StageName::Evaluate {
            report.evaluation = Some(store.get::<Evaluation>("evaluation")?.clone());
        }
        if stage == StageName::Screen && store.has("screen") {
            report
                .notes
                .push(screen_note(store.get::<asfm_types::TrackScreen>("screen")?));
        }
        if stage == StageName::Segment && store.has("segmentation") {
            let tracks = store.get::<Observations>("observations")?.points();
            let seg = store.get::<asfm_types::Segmentation>("segmentation")?;
            if let Some(w) = segmentation_warning(seg, tracks) {
                manifest.save(&manifest_path)?;
                if seg.labels.iter().all(|l| l.is_none()) {
                    return Err(Error::NothingDone {
                        stage: StageName::Segment,
                        why: w,
                    });
                }
                report.warnings.push(w);
            }
        }
        report.outcomes.push(outcome);
        manifest.save(&manifest_path)?;
        if options.until == Some(stage) {
            stop = true;
        }
    }
    manifest.warnings = report.warnings.clone();
    manifest.save(&manifest_path)?;
    if report.evaluation.is_none() && store.has("evaluation") {
        report.evaluation = Some(store.get::<Evaluation>("evaluation")?.clone());
    }
    Ok(report)
}

/// The warnings a stage's record keeps (figures skipped, nothing found), for the run report.
fn stage_warnings(manifest: &Manifest, stage: StageName) -> Vec<String> {
    manifest
        .stages
        .get(stage.as_str())
        .map(|r| r.warnings.clone())
        .unwrap_or_default()
}

/// The run table's line for the screen: σ and how it was obtained, and the rejections.
pub fn screen_note(sc: &asfm_types::TrackScreen) -> String {
    let how = match sc.noise.method {
        asfm_types::NoiseMethod::Given => "given".to_string(),
        asfm_types::NoiseMethod::Oracle => "from the truth".to_string(),
        asfm_types::NoiseMethod::TrackSmoothness { .. } => {
            format!("measured on {} sightings", sc.noise.samples)
        }
    };
    format!(
        "screen: noise σ = {:.3} px ({how}); {} of {} judged sightings rejected as off their track (α = {})",
        sc.noise.sigma_px,
        sc.rejected.len(),
        sc.tested,
        sc.alpha
    )
}

/// The warning for a segmentation that labels fewer than half of the `tracks` (`None` when it
/// labels at least half).
pub fn segmentation_warning(seg: &asfm_types::Segmentation, tracks: usize) -> Option<String> {
    let labeled = seg.labels.iter().filter(|l| l.is_some()).count();
    (tracks > 0 && 2 * labeled < tracks).then(|| {
        format!(
            "segment labeled {labeled} of {tracks} tracks (fewer than half; {}); later stages \
             see only those",
            seg.method
        )
    })
}

/// The canonical params JSON of a stage (the params digest and cache key hash it).
fn params_json(stage: StageName, config: &Config) -> Vec<u8> {
    let v = match stage {
        StageName::Sim => serde_json::to_vec(&config.sim),
        StageName::Import => Ok(vec![]),
        StageName::Screen => serde_json::to_vec(&config.screen),
        StageName::Rayspace => serde_json::to_vec(&config.rayspace),
        StageName::Segment => serde_json::to_vec(&config.segment),
        StageName::Rigid => serde_json::to_vec(&config.rigid),
        StageName::Merge => serde_json::to_vec(&config.merge),
        StageName::Chain => serde_json::to_vec(&config.chain),
        StageName::Articulate => serde_json::to_vec(&config.articulate),
        StageName::Factor => serde_json::to_vec(&config.factor),
        StageName::Evaluate => serde_json::to_vec(&config.evaluate),
    };
    v.unwrap_or_default()
}

fn stage_version(stage: StageName) -> u32 {
    match stage {
        StageName::Sim => asfm_sim::STAGE_VERSION,
        StageName::Import => 1,
        StageName::Screen => asfm_screen::STAGE_VERSION,
        StageName::Rayspace => asfm_rayspace::STAGE_VERSION,
        StageName::Segment => asfm_segment::STAGE_VERSION,
        StageName::Rigid => asfm_rigid::STAGE_VERSION,
        StageName::Merge => asfm_merge::STAGE_VERSION,
        StageName::Chain => asfm_chain::STAGE_VERSION,
        StageName::Articulate => asfm_articulate::STAGE_VERSION,
        StageName::Factor => asfm_factor::stage::STAGE_VERSION,
        StageName::Evaluate => asfm_metrics::STAGE_VERSION,
    }
}

/// The versions of other stages' code a stage runs, so that a change there reruns it too.
fn called_versions(stage: StageName) -> Vec<(StageName, u32)> {
    match stage {
        // Every merge trial and refit is a rigid-body fit.
        StageName::Merge => vec![(StageName::Rigid, asfm_rigid::STAGE_VERSION)],
        _ => Vec::new(),
    }
}

/// The artifacts evaluate scores: everything of the run that exists.
const EVALUATED: [&str; 10] = [
    "observations",
    "truth",
    "screen",
    "rayspace",
    "segmentation",
    "rigid",
    "merged",
    "chain",
    "model",
    "factor",
];

fn run_stage(
    stage: StageName,
    config: &Config,
    options: &RunOptions,
    store: &mut Store,
    manifest: &mut Manifest,
    forced: bool,
    reporter: &dyn Reporter,
) -> Result<StageOutcome, Error> {
    let oracle = options.oracles.contains(&stage);
    let has_cameras =
        stage == StageName::Sim || store.get::<Observations>("observations")?.has_cameras();
    let input_names: Vec<&'static str> = if stage == StageName::Evaluate {
        EVALUATED.iter().copied().filter(|n| store.has(n)).collect()
    } else if oracle {
        vec!["observations", "truth"]
    } else {
        stage.inputs(has_cameras).to_vec()
    };
    let mut inputs = Vec::with_capacity(input_names.len());
    for name in &input_names {
        if !store.has(name) {
            return Err(Error::MissingArtifact {
                path: store.path(name),
                hint: format!(
                    "stage `{stage}` needs it; run the stages before it (`asfm run --until {stage}`)"
                ),
            });
        }
        inputs.push((name.to_string(), store.digest(name)?));
    }
    let version = stage_version(stage);
    let params = params_json(stage, config);
    let key = digest_hex(&cache_key(
        stage,
        version,
        &called_versions(stage),
        &params,
        &inputs,
        oracle,
    ));
    let outputs_intact = |store: &mut Store, rec: &StageRecord| -> bool {
        stage.outputs().iter().all(|o| match rec.outputs.get(*o) {
            Some(d) => {
                store.has(o)
                    && store
                        .digest(o)
                        .map(|x| digest_hex(&x) == *d)
                        .unwrap_or(false)
            }
            None => !store.has(o),
        })
    };
    if !forced
        && let Some(rec) = manifest.stages.get(stage.as_str()).cloned()
        && rec.key == key
        && outputs_intact(store, &rec)
    {
        let outcome = StageOutcome {
            stage,
            status: StageStatus::Cached,
            time_s: rec.time_s,
        };
        manifest.stages.insert(
            stage.as_str().into(),
            StageRecord {
                status: StageStatus::Cached,
                ..rec
            },
        );
        reporter.finished(&outcome);
        return Ok(outcome);
    }
    let provenance = Provenance {
        stage: stage.as_str().to_string(),
        stage_version: version,
        params_digest: *blake3::hash(&params).as_bytes(),
        inputs: inputs.clone(),
    };
    let progress = reporter.progress(stage);
    let start = Instant::now();
    let outputs = if oracle {
        oracle::produce(stage, store, &provenance)?
    } else {
        crate::dispatch::produce(
            stage,
            config,
            store,
            &provenance,
            progress,
            &timings(manifest),
        )?
    };
    let time_s = start.elapsed().as_secs_f64();
    let status = if oracle {
        StageStatus::Oracle
    } else {
        StageStatus::Ran
    };
    let warnings = figures::after_stage(stage, config, store)?;
    manifest.stages.insert(
        stage.as_str().into(),
        StageRecord {
            key,
            stage_version: version,
            params_digest: digest_hex(&provenance.params_digest),
            inputs: inputs
                .iter()
                .map(|(n, d)| (n.clone(), digest_hex(d)))
                .collect(),
            outputs: outputs
                .iter()
                .map(|(n, d)| (n.to_string(), digest_hex(d)))
                .collect(),
            status,
            time_s,
            warnings,
        },
    );
    let outcome = StageOutcome {
        stage,
        status,
        time_s,
    };
    reporter.finished(&outcome);
    Ok(outcome)
}

fn timings(manifest: &Manifest) -> BTreeMap<String, f64> {
    manifest
        .stages
        .iter()
        .filter(|(n, _)| n.as_str() != "evaluate")
        .map(|(n, r)| (n.clone(), r.time_s))
        .collect()
}

/// The path of an artifact in a run folder.
pub fn artifact_path(run_dir: &Path, name: &str) -> PathBuf {
    run_dir.join(format!("{name}.asfm"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merge_cache_key_follows_the_rigid_optimizer_version() {
        let key = |rigid: u32| {
            cache_key(
                StageName::Merge,
                asfm_merge::STAGE_VERSION,
                &[(StageName::Rigid, rigid)],
                b"{}",
                &[],
                false,
            )
        };
        assert_ne!(key(3), key(4));
        assert_eq!(
            called_versions(StageName::Merge),
            vec![(StageName::Rigid, asfm_rigid::STAGE_VERSION)]
        );
        // Stages that call no other stage's code keep the key they had.
        assert!(called_versions(StageName::Chain).is_empty());
    }
}
