//! Output of the factor stage: affine factorization of each segment.

use crate::geom::P3;
use crate::{Artifact, ArtifactKind, PointIdx, SegmentIdx, ValidationError, ensure};
use serde::{Deserialize, Serialize};

/// One segment's metric factorization `W ≈ M S + t`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentFactorization {
    /// The segment.
    pub segment: SegmentIdx,
    /// Its points.
    pub points: Vec<PointIdx>,
    /// Motion per frame: the two rows of the (scaled) affine camera, `[[r1], [r2]]` (length F).
    pub motion: Vec<[[f64; 3]; 2]>,
    /// Image translation per frame (length F).
    pub translation: Vec<[f64; 2]>,
    /// Shape per point (metric up to a rotation and, under weak perspective, a scale).
    pub shape: Vec<P3>,
    /// RMS over observed entries, pixels.
    pub rms_px: f64,
    /// Numerical rank of the segment's centred measurement matrix.
    pub rank: usize,
}

/// The factorization artifact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Factorization {
    /// Per segment.
    pub segments: Vec<SegmentFactorization>,
    /// Singular values of the whole measurement matrix (the multibody rank report).
    pub singular_values: Vec<f64>,
    /// The estimated total rank.
    pub total_rank: usize,
}

impl Artifact for Factorization {
    const KIND: ArtifactKind = ArtifactKind::Factor;

    fn validate(&self) -> Result<(), ValidationError> {
        for (i, s) in self.segments.iter().enumerate() {
            ensure(
                s.points.len() == s.shape.len(),
                Self::KIND,
                || format!("segments[{i}].shape"),
                || "needs one entry per point".into(),
            )?;
            ensure(
                s.motion.len() == s.translation.len(),
                Self::KIND,
                || format!("segments[{i}].translation"),
                || "needs one entry per frame".into(),
            )?;
        }
        Ok(())
    }

    fn summary(&self) -> Vec<String> {
        let mut lines = vec![format!(
            "segments: {}, total rank: {}",
            self.segments.len(),
            self.total_rank
        )];
        for s in &self.segments {
            lines.push(format!(
                "  segment {}: {} points, rank {}, rms {:.3} px",
                s.segment,
                s.points.len(),
                s.rank,
                s.rms_px
            ));
        }
        lines
    }
}
