//! Making a run folder from imported observations (`asfm import`).

use crate::Error;
use crate::manifest::{Manifest, StageRecord, StageStatus};
use asfm_io::{Provenance, digest_hex};
use asfm_types::{Artifact, GroundTruth, Observations};
use std::collections::BTreeMap;
use std::path::Path;

/// Writes `observations.asfm` (and `truth.asfm` when labels were given) into `dir` and marks
/// the folder as imported: `asfm run` there starts after import and never simulates. Both
/// values are validated before anything is written, so a failed import writes nothing.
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
            },
        )]),
    };
    manifest.save(&dir.join("manifest.json"))
}
