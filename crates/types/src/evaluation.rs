//! Output of the evaluate stage: named metrics, `None` where the run does not have them yet.

use crate::{Artifact, ArtifactKind, ValidationError, ensure};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Metrics by dotted name (`segmentation.ari`, `joints.axis_error_deg`, `timing_s.rigid`, ...).
/// Fractions are in [0, 1]. `None` means "not available in this run".
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Evaluation {
    /// The metrics.
    pub metrics: BTreeMap<String, Option<f64>>,
    /// Free-text remarks (unmatched joints, skipped metrics and why).
    pub notes: Vec<String>,
}

impl Evaluation {
    /// Sets a metric.
    pub fn set(&mut self, key: &str, value: Option<f64>) {
        self.metrics.insert(key.to_string(), value);
    }

    /// Reads a metric (`None` when absent or unavailable).
    pub fn get(&self, key: &str) -> Option<f64> {
        self.metrics.get(key).copied().flatten()
    }
}

impl Artifact for Evaluation {
    const KIND: ArtifactKind = ArtifactKind::Evaluation;

    fn validate(&self) -> Result<(), ValidationError> {
        for (k, v) in &self.metrics {
            if let Some(v) = v {
                ensure(
                    !v.is_nan(),
                    Self::KIND,
                    || format!("metrics.{k}"),
                    || "is NaN; use None for unavailable".into(),
                )?;
            }
        }
        Ok(())
    }

    fn summary(&self) -> Vec<String> {
        self.metrics
            .iter()
            .map(|(k, v)| format!("{k}: {}", v.map_or("-".to_string(), |x| format!("{x:.6}"))))
            .collect()
    }
}
