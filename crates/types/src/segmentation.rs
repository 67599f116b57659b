//! Output of the segment stage: a label per point.

use crate::{Artifact, ArtifactKind, SegmentIdx, ValidationError, ensure};
use serde::{Deserialize, Serialize};

/// A segmentation of the points into rigid-motion groups.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Segmentation {
    /// Label of every point (length P); `None` for points that could not be segmented (seen
    /// in too few frames, no affinity to anything).
    pub labels: Vec<Option<SegmentIdx>>,
    /// Number of segments; labels are `0..segments`.
    pub segments: usize,
    /// The segment formed by the stationary points (the main body), when there is one.
    pub main_body: Option<SegmentIdx>,
    /// How it was made (`spectral:rigidity k=22`, `lsa`, `oracle`, ...).
    pub method: String,
}

impl Segmentation {
    /// Number of points in every segment.
    pub fn sizes(&self) -> Vec<usize> {
        let mut sizes = vec![0; self.segments];
        for s in self.labels.iter().flatten() {
            sizes[*s] += 1;
        }
        sizes
    }

    /// The points of segment `s`, in increasing order.
    pub fn members(&self, s: SegmentIdx) -> Vec<usize> {
        self.labels
            .iter()
            .enumerate()
            .filter(|(_, l)| **l == Some(s))
            .map(|(i, _)| i)
            .collect()
    }
}

impl Artifact for Segmentation {
    const KIND: ArtifactKind = ArtifactKind::Segmentation;

    fn validate(&self) -> Result<(), ValidationError> {
        let k = Self::KIND;
        for (i, l) in self.labels.iter().enumerate() {
            if let Some(s) = l {
                ensure(
                    *s < self.segments,
                    k,
                    || format!("labels[{i}]"),
                    || format!("is {s} but there are {} segments", self.segments),
                )?;
            }
        }
        if let Some(m) = self.main_body {
            ensure(
                m < self.segments,
                k,
                || "main_body".into(),
                || format!("is {m} but there are {} segments", self.segments),
            )?;
        }
        Ok(())
    }

    fn summary(&self) -> Vec<String> {
        let unlabeled = self.labels.iter().filter(|l| l.is_none()).count();
        vec![
            format!("method: {}", self.method),
            format!(
                "points: {} ({unlabeled} unlabeled), segments: {}",
                self.labels.len(),
                self.segments
            ),
            format!("sizes: {:?}", self.sizes()),
            format!("main body segment: {:?}", self.main_body),
        ]
    }
}
