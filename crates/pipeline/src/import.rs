//! Making a run folder from imported observations (`asfm import`).

use crate::Error;
use crate::manifest::{Manifest, StageRecord, StageStatus};
use asfm_io::{Provenance, digest_hex};
use asfm_types::{Artifact, GroundTruth, Observations};
use std::collections::BTreeMap;
use std::path::Path;

/// Writes `observations.asfm` (and `truth.asfm` when labels were given) into `dir` and marks
/// the folder as imported: `asfm run` there starts after import and never simulates. Both
/// values are validated before anything is written, so a failed import writes nothing. When
/// `dir` already holds a run, its other artifacts (`*.asfm`), `evaluation.json` and
/// `report.html` are removed so that nothing computed from earlier observations survives (its
/// `config.toml` is kept).
pub fn import(
    dir: &Path,
    observations: Observations,
    truth: Option<GroundTruth>,
    time_s: f64,
) -> Result<(), Error> {
    let invalid = |e: asfm_types::ValidationError| {
        Error::Usage(format!("the imported data is inconsistent: {e}"))
    };
    observations.validate().map_err(invalid)?;
    if let Some(t) = &truth {
        t.validate().map_err(invalid)?;
        if t.points() != observations.points() {
            return Err(Error::Usage(format!(
                "the labels cover {} points but the tracks have {}",
                t.points(),
                observations.points()
            )));
        }
    }
    std::fs::create_dir_all(dir).map_err(|source| Error::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    remove_stale(dir)?;
    let provenance = Provenance::new("import", 1);
    let mut outputs = BTreeMap::new();
    let h = asfm_io::write_artifact(&dir.join("observations.asfm"), &observations, &provenance)?;
    outputs.insert("observations".to_string(), digest_hex(&h.payload_digest));
    let truth_path = dir.join("truth.asfm");
    match &truth {
        Some(t) => {
            let h = asfm_io::write_artifact(&truth_path, t, &provenance)?;
            outputs.insert("truth".to_string(), digest_hex(&h.payload_digest));
        }
        None if truth_path.exists() => {
            std::fs::remove_file(&truth_path).map_err(|source| Error::Io {
                path: truth_path.clone(),
                source,
            })?;
        }
        None => {}
    }
    let manifest = Manifest {
        asfm_version: env!("CARGO_PKG_VERSION").to_string(),
        origin: "import".into(),
        stages: BTreeMap::from([(
            "import".to_string(),
            StageRecord {
                key: String::new(),
                stage_version: 1,
                params_digest: digest_hex(&provenance.params_digest),
                inputs: BTreeMap::new(),
                outputs,
                status: StageStatus::Imported,
                time_s,
                warnings: vec![],
            },
        )]),
        warnings: vec![],
    };
    manifest.save(&dir.join("manifest.json"))
}

/// Removes the artifacts of an earlier run in `dir`, except the two the import rewrites.
fn remove_stale(dir: &Path) -> Result<(), Error> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| Error::Io { path, source }
    };
    for entry in std::fs::read_dir(dir).map_err(io(dir))? {
        let path = entry.map_err(io(dir))?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let stale =
            (name.ends_with(".asfm") && name != "observations.asfm" && name != "truth.asfm")
                || name == "evaluation.json"
                || name == "report.html";
        if stale && path.is_file() {
            std::fs::remove_file(&path).map_err(io(&path))?;
        }
    }
    Ok(())
}
