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

/// Writes what a finished stage adds beside its artifacts.
pub(crate) fn after_stage(
    stage: StageName,
    _config: &Config,
    store: &mut Store,
) -> Result<(), Error> {
    let dir = store.dir().to_path_buf();
    let plot = |e: &dyn std::fmt::Display| Error::Stage {
        stage: format!("{stage} figures"),
        reason: e.to_string(),
    };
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
            for (name, fig) in asfm_plot::sim_figures(obs, truth).map_err(|e| plot(&e))? {
                write_figure(&dir, &name, &fig)?;
            }
        }
        StageName::Evaluate => {
            store.load::<Evaluation>("evaluation")?;
            let eval = store
                .peek::<Evaluation>("evaluation")
                .ok_or(Error::Internal("evaluation"))?;
            let mut json =
                serde_json::to_vec_pretty(&evaluation_json(eval)).map_err(|e| plot(&e))?;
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
                for (name, fig) in
                    asfm_plot::model_figures(obs, truth, model).map_err(|e| plot(&e))?
                {
                    write_figure(&dir, &name, &fig)?;
                }
            }
        }
        _ => {}
    }
    Ok(())
}

/// The evaluation as a nested JSON object: `{"segmentation": {"ari": 0.98, ...}, ...}`, with
/// `null` for what the run does not have.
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
                value.map_or(serde_json::Value::Null, |v| serde_json::json!(v)),
            );
        }
    }
    root.insert("notes".into(), serde_json::json!(eval.notes));
    serde_json::Value::Object(root)
}
