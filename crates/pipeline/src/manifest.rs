//! `manifest.json`: what every stage of a run folder was made from.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// How a stage's outputs came to be in this run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StageStatus {
    /// Computed in this invocation.
    Ran,
    /// Its cache key matched: the artifacts on disk were reused untouched.
    Cached,
    /// Replaced by an output derived from the truth (`--oracle`).
    Oracle,
    /// Imported from files (`asfm import`).
    Imported,
}

impl StageStatus {
    /// The lowercase name used in manifests and tables (`ran`, `cached`, ...).
    pub fn as_str(self) -> &'static str {
        match self {
            StageStatus::Ran => "ran",
            StageStatus::Cached => "cached",
            StageStatus::Oracle => "oracle",
            StageStatus::Imported => "imported",
        }
    }
}

/// One stage's record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageRecord {
    /// blake3(stage, stage version, params, input digests), hex.
    pub key: String,
    /// The stage version that made the outputs.
    pub stage_version: u32,
    /// blake3 of the canonical params JSON, hex.
    pub params_digest: String,
    /// Input artifact payload digests, hex.
    pub inputs: BTreeMap<String, String>,
    /// Output artifact payload digests, hex.
    pub outputs: BTreeMap<String, String>,
    /// How the outputs got here in the latest invocation.
    pub status: StageStatus,
    /// Wall time of the computation that made the outputs, seconds.
    pub time_s: f64,
    /// What the stage could not do when it made its outputs (a figure it could not draw, no
    /// joint found), one line each; kept so that a cached stage reports them again. Absent in
    /// manifests written before it (read as none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

/// The manifest of a run folder.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Manifest {
    /// The asfm version that wrote it.
    pub asfm_version: String,
    /// `sim` or `import`: where the observations came from. An imported folder never has its
    /// observations replaced by a simulation.
    pub origin: String,
    /// Per stage.
    pub stages: BTreeMap<String, StageRecord>,
    /// The warnings of the latest `asfm run` in this folder (the run report's, shown under
    /// the stage table): figures skipped, stages that found nothing, a weak segmentation.
    /// Absent in manifests written before it (read as none).
    #[serde(default)]
    pub warnings: Vec<String>,
}

impl Manifest {
    /// Reads a manifest; a missing file is an empty manifest.
    pub fn load(path: &Path) -> Result<Self, crate::Error> {
        match std::fs::read(path) {
            Ok(bytes) => serde_json::from_slice(&bytes).map_err(|e| crate::Error::Manifest {
                path: path.to_path_buf(),
                reason: format!("{e}; delete it to recompute every stage"),
            }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Self::default()),
            Err(e) => Err(crate::Error::Io {
                path: path.to_path_buf(),
                source: e,
            }),
        }
    }

    /// Writes the manifest atomically.
    pub fn save(&self, path: &Path) -> Result<(), crate::Error> {
        let mut json = serde_json::to_vec_pretty(self).map_err(|e| crate::Error::Manifest {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        json.push(b'\n');
        asfm_io::atomic_write(path, &json)?;
        Ok(())
    }
}
