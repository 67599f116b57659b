//! Side outputs of a stage in the run folder: `figures/*.png|svg` and `evaluation.json`.

use crate::Error;
use crate::config::Config;
use crate::runner::Store;
use crate::stage::StageName;
use asfm_types::*;
use std::path::Path;

fn write_figure(dir: &Path, name: &str, figure: &asfm_plot::Figure) -> Result<(), Error> {
    let figures = dir.join("figures");
    std::fs::create_dir_all(&figures).map_err(|source| Error::Io {
        path: figures.clone(),
        source,
    })?;
    asfm_io::atomic_write(&figures.join(format!("{name}.png")), &figure.png)?;
    asfm_io::atomic_write(&figures.join(format!("{name}.svg")), figure.svg.as_bytes())?;
    Ok(())
}

/// Writes every figure of a set that could be drawn; one that could not is skipped with a
/// warning (`figure NAME skipped: WHY`) instead of failing the stage.
fn write_figures(
    dir: &Path,
    stage: StageName,
    set: Vec<asfm_plot::NamedFigure>,
    warnings: &mut Vec<String>,
) -> Result<(), Error> {
    for (name, fig) in set {
        match fig {
            Ok(fig) => write_figure(dir, &name, &fig)?,
            Err(e) => warnings.push(format!("{stage}: figure {name} skipped: {e}")),
        }
    }
    Ok(())
}

/// Writes what a finished stage adds beside its artifacts and returns its warnings: the
/// figures that could not be drawn, and a stage that found nothing (chain or articulate with
/// no joint). Only a failure to write a file is an error: a run never dies on a figure, and
/// `evaluation.json` is written before any figure is tried.
pub(crate) fn after_stage(
    stage: StageName,
    _config: &Config,
    store: &mut Store,
) -> Result<Vec<String>, Error> {
    let dir = store.dir().to_path_buf();
    let mut warnings = Vec::new();
    match stage {
        StageName::Sim => {
            store.load::<Observations>("observations")?;
            store.load::<GroundTruth>("truth")?;
            let obs = store
                .peek::<Observations>("observations")
                .ok_or(Error::Internal("observations"))?;
            let truth = store
                .peek::<GroundTruth>("truth")
                .ok_or(Error::Internal("truth"))?;
            write_figures(
                &dir,
                stage,
                asfm_plot::sim_figures(obs, truth),
                &mut warnings,
            )?;
        }
        StageName::Chain => {
            let chain = store.get::<KinematicChain>("chain")?;
            if chain.edges.is_empty() && chain.components > 1 {
                warnings.push(format!(
                    "chain: no joint found: none of the {} other components is linked to the                      root (isolated: {:?})",
                    chain.components - 1,
                    chain.isolated
                ));
            }
        }
        StageName::Articulate => {
            let model = store.get::<ArticulatedModel>("model")?;
            if model.joints.is_empty() {
                warnings.push(format!(
                    "articulate: the model has no joint ({} part{})",
                    model.parts.len(),
                    if model.parts.len() == 1 { "" } else { "s" }
                ));
            }
        }
        StageName::Evaluate => {
            store.load::<Evaluation>("evaluation")?;
            let eval = store
                .peek::<Evaluation>("evaluation")
                .ok_or(Error::Internal("evaluation"))?;
            let mut json =
                serde_json::to_vec_pretty(&evaluation_json(eval)).map_err(|e| Error::Stage {
                    stage: format!("{stage}"),
                    reason: format!("evaluation.json: {e}"),
                })?;
            json.push(b'\n');
            asfm_io::atomic_write(&dir.join("evaluation.json"), &json)?;
            store.load::<Observations>("observations")?;
            store.load_opt::<GroundTruth>("truth")?;
            store.load_opt::<ArticulatedModel>("model")?;
            store.load_opt::<KinematicChain>("chain")?;
            let obs = store
                .peek::<Observations>("observations")
                .ok_or(Error::Internal("observations"))?;
            if let (Some(truth), Some(model)) = (
                store.peek::<GroundTruth>("truth"),
                store.peek::<ArticulatedModel>("model"),
            ) {
                write_figures(
                    &dir,
                    stage,
                    asfm_plot::model_figures(obs, truth, model),
                    &mut warnings,
                )?;
            }
        }
        _ => {}
    }
    Ok(warnings)
}

/// One metric's value as users read it: counts as integers, flags as booleans, the rest as
/// numbers ([`asfm_metrics::metric_kind`]). A count that is not a non-negative integer (it
/// cannot be, by construction) stays a number rather than being rounded silently.
fn metric_json(key: &str, v: f64) -> serde_json::Value {
    match asfm_metrics::metric_kind(key) {
        asfm_metrics::MetricKind::Count if v >= 0.0 && v.fract() == 0.0 && v <= u64::MAX as f64 => {
            serde_json::json!(v as u64)
        }
        asfm_metrics::MetricKind::Flag => serde_json::json!(v != 0.0),
        _ => serde_json::json!(v),
    }
}

/// The evaluation as a nested JSON object: `{"segmentation": {"ari": 0.98, "parts_found": 6,
/// ...}, "chain": {"tree_correct": true, ...}, ...}`, with `null` for what the run does not
/// have; the schema is docs/evaluation.schema.json.
pub fn evaluation_json(eval: &Evaluation) -> serde_json::Value {
    let mut root = serde_json::Map::new();
    for (key, value) in &eval.metrics {
        let (group, name) = key.split_once('.').unwrap_or(("other", key));
        let entry = root
            .entry(group.to_string())
            .or_insert_with(|| serde_json::Value::Object(Default::default()));
        if let Some(obj) = entry.as_object_mut() {
            obj.insert(
                name.to_string(),
                value.map_or(serde_json::Value::Null, |v| metric_json(key, v)),
            );
        }
    }
    root.insert("notes".into(), serde_json::json!(eval.notes));
    serde_json::Value::Object(root)
}
