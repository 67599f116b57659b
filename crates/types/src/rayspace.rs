//! Output of the rayspace stage (seed 001 eqs. 1-4).

use crate::geom::P3;
use crate::{Artifact, ArtifactKind, FrameIdx, ValidationError, ensure};
use serde::{Deserialize, Serialize};

/// Whether a point's rays could be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RayStatus {
    /// Seen in at least two frames: score and estimates are meaningful.
    Ok,
    /// Seen in fewer than two frames: no epipolar score, no triangulation.
    TooFewSightings,
}

/// The 3D estimate of one sighting.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sighting3 {
    /// The frame of the sighting.
    pub frame: FrameIdx,
    /// The estimate `S_ip = C_i + μ_ip D_ip` in w.
    pub p_in_w: P3,
}

/// Ray-space results for one point (one column of the trajectory matrix).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointRays {
    /// Whether the point had enough sightings.
    pub status: RayStatus,
    /// Mean pixel distance of each sighting from the epipolar line of the previous one.
    pub epipolar_score_px: Option<f64>,
    /// Score below γs: the point is taken as fixed in w (on the main body).
    pub stationary: bool,
    /// For stationary points, the triangulated position (eqs. 3-4).
    pub static_position: Option<P3>,
    /// One estimate per sighting, in frame order (for stationary points all equal to
    /// `static_position`).
    pub estimates: Vec<Sighting3>,
    /// Whether the rays put the point behind one of its cameras (a depth μ ≤ 0): the static
    /// triangulation did, so the point is never taken as stationary, or the smoothed path did,
    /// so those depths were replaced by the frame's scene depth. Such a point is suspect (an
    /// outlier track or a near-degenerate ray geometry). Added by the rayspace stage (v1).
    #[serde(default)]
    pub behind_camera: bool,
}

/// The rayspace artifact: one entry per point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RaySpace {
    /// Per point, in column order.
    pub points: Vec<PointRays>,
    /// The stationarity threshold γs used, pixels.
    pub gamma_s_px: f64,
}

impl Artifact for RaySpace {
    const KIND: ArtifactKind = ArtifactKind::RaySpace;

    fn validate(&self) -> Result<(), ValidationError> {
        let k = Self::KIND;
        for (i, p) in self.points.iter().enumerate() {
            ensure(
                !(p.stationary && p.static_position.is_none()),
                k,
                || format!("points[{i}].static_position"),
                || "is missing for a stationary point".into(),
            )?;
            ensure(
                p.estimates.windows(2).all(|w| w[0].frame < w[1].frame),
                k,
                || format!("points[{i}].estimates"),
                || "frames must increase".into(),
            )?;
            ensure(
                p.estimates
                    .iter()
                    .all(|e| e.p_in_w.coords.iter().all(|x| x.is_finite())),
                k,
                || format!("points[{i}].estimates"),
                || "holds a non-finite position".into(),
            )?;
        }
        Ok(())
    }

    fn summary(&self) -> Vec<String> {
        let stationary = self.points.iter().filter(|p| p.stationary).count();
        let few = self
            .points
            .iter()
            .filter(|p| p.status == RayStatus::TooFewSightings)
            .count();
        vec![
            format!("points: {}", self.points.len()),
            format!("stationary: {stationary} (γs = {} px)", self.gamma_s_px),
            format!("seen in fewer than two frames: {few}"),
        ]
    }
}
