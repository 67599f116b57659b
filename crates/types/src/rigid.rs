//! Output of the rigid stage (seed 001 eq. 5): motion and shape of every segment.

use crate::geom::{Iso3, P3};
use crate::{Artifact, ArtifactKind, FrameIdx, PointIdx, SegmentIdx, ValidationError, ensure};
use serde::{Deserialize, Serialize};

/// One segment's rigid-body solution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigidBody {
    /// The segment (or merged component) this body explains.
    pub segment: SegmentIdx,
    /// The frames in which the body is seen, increasing.
    pub frames: Vec<FrameIdx>,
    /// Pose per entry of `frames`: `p_in_w = w_from_body[i] * p_in_body`.
    pub w_from_body: Vec<Iso3>,
    /// The body's points (trajectory-matrix columns), increasing.
    pub points: Vec<PointIdx>,
    /// Body-frame position per entry of `points`.
    pub shape_in_body: Vec<P3>,
    /// Whether each point is an inlier; outliers keep their last shape estimate.
    pub inlier: Vec<bool>,
    /// RMS reprojection error of each point over its sightings, pixels.
    pub point_rms_px: Vec<f64>,
    /// Final total cost (reprojection + λrb × smoothness), pixels².
    pub cost: f64,
    /// Reprojection RMS over inlier sightings, pixels.
    pub reprojection_rms_px: f64,
    /// The final smoothness weight λrb.
    pub smoothness_weight: f64,
    /// Solver iterations.
    pub iterations: u64,
    /// Sightings `(frame, point)` rejected as gross outliers by the per-sighting reprojection
    /// test (error above γf × the mean), sorted. They take no part in `cost`. Sightings of a point
    /// whose `inlier` is false are not listed here (the whole point is out). Added by the rigid
    /// stage (issue 6).
    #[serde(default)]
    pub rejected_sightings: Vec<(FrameIdx, PointIdx)>,
    /// Number of scalar residuals in `cost`: 2 per used sighting plus 6 per smoothness step
    /// between consecutive frames (0 for a body fixed in w). `cost / residual_count` is the
    /// normalized cost of `asfm_rigid::normalized_cost`. Added by the rigid stage (issue 6).
    #[serde(default)]
    pub residual_count: usize,
}

impl RigidBody {
    /// The frames this body and `other` are both seen in, as `(frame, index in self.frames,
    /// index in other.frames)`, increasing (both frame lists are increasing).
    pub fn common_frames(&self, other: &RigidBody) -> Vec<(FrameIdx, usize, usize)> {
        let (mut i, mut j) = (0, 0);
        let mut out = Vec::new();
        while i < self.frames.len() && j < other.frames.len() {
            match self.frames[i].cmp(&other.frames[j]) {
                std::cmp::Ordering::Less => i += 1,
                std::cmp::Ordering::Greater => j += 1,
                std::cmp::Ordering::Equal => {
                    out.push((self.frames[i], i, j));
                    i += 1;
                    j += 1;
                }
            }
        }
        out
    }

    /// The pose at frame `f`, if the body is seen then.
    pub fn pose_at(&self, f: FrameIdx) -> Option<&Iso3> {
        self.frames
            .binary_search(&f)
            .ok()
            .map(|i| &self.w_from_body[i])
    }
}

/// Every segment's rigid body; segments that could not be solved are listed with the reason.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigidBodies {
    /// Solved bodies, in segment order.
    pub bodies: Vec<RigidBody>,
    /// Segments left out and why (too few points, seen in one frame, ...).
    pub failures: Vec<(SegmentIdx, String)>,
}

impl Artifact for RigidBodies {
    const KIND: ArtifactKind = ArtifactKind::Rigid;

    fn validate(&self) -> Result<(), ValidationError> {
        let k = Self::KIND;
        for (i, b) in self.bodies.iter().enumerate() {
            ensure(
                b.frames.len() == b.w_from_body.len(),
                k,
                || format!("bodies[{i}].w_from_body"),
                || "needs one pose per frame".into(),
            )?;
            ensure(
                b.frames.windows(2).all(|w| w[0] < w[1]),
                k,
                || format!("bodies[{i}].frames"),
                || "must increase".into(),
            )?;
            let n = b.points.len();
            ensure(
                b.shape_in_body.len() == n && b.inlier.len() == n && b.point_rms_px.len() == n,
                k,
                || format!("bodies[{i}]"),
                || "shape_in_body, inlier and point_rms_px need one entry per point".into(),
            )?;
            ensure(
                b.points.windows(2).all(|w| w[0] < w[1]),
                k,
                || format!("bodies[{i}].points"),
                || "must increase".into(),
            )?;
        }
        Ok(())
    }

    fn summary(&self) -> Vec<String> {
        let mut lines = vec![format!(
            "bodies: {}, failures: {}",
            self.bodies.len(),
            self.failures.len()
        )];
        for b in &self.bodies {
            let out = b.inlier.iter().filter(|x| !**x).count();
            lines.push(format!(
                "  segment {}: {} points ({out} outliers), {} frames, rms {:.3} px, cost {:.4e}",
                b.segment,
                b.points.len(),
                b.frames.len(),
                b.reprojection_rms_px,
                b.cost
            ));
        }
        for (s, why) in &self.failures {
            lines.push(format!("  segment {s}: not solved: {why}"));
        }
        lines
    }
}
