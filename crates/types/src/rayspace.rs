//! Output of the rayspace stage (seed 001 eqs. 1-4).

use crate::geom::P3;
use crate::{Artifact, ArtifactKind, Camera, FrameIdx, ValidationError, ensure};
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

/// The cameras refined against the stationary main body (rayspace stage version 5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraRefinement {
    /// The refined camera of every frame (length F). Its `pose_prior` holds the posterior
    /// covariance of the refined pose (same convention as [`crate::PosePrior`]). Every stage
    /// after rayspace uses these cameras instead of the observations'.
    pub cameras: Vec<Camera>,
    /// The correction of every frame: (δθ, δC) with `R_refined = exp([δθ]×) R_given`
    /// (radians, in w) and `C_refined = C_given + δC` (units, in w).
    pub corrections: Vec<[f64; 6]>,
    /// Rounds of (stationarity decision, bundle adjustment) run.
    pub rounds: usize,
    /// Main-body points in the last bundle adjustment.
    pub static_points: usize,
    /// Sightings in the last bundle adjustment.
    pub sightings: usize,
    /// Sightings of the last bundle adjustment its robust loss weighted down (residual above
    /// the Huber threshold).
    pub downweighted: usize,
    /// RMS reprojection error of the static points before (given cameras, points
    /// triangulated from them) and after the last adjustment, pixels.
    pub rms_px: [f64; 2],
    /// Joint draws of every frame's pose error from the last adjustment's posterior (the
    /// points marginalized), so that later stages can propagate the poses' uncertainty with
    /// its cross-frame terms: the common (gauge) motion and the shared main-body structure
    /// move every frame together. Per draw, per frame, `(δθ, δC)` in the convention of
    /// [`crate::PosePrior`]: the drawn camera is `R = exp([δθ]×) R_refined`,
    /// `C = C_refined + δC`. Added in artifact format version 5.
    pub posterior_draws: Vec<Vec<[f64; 6]>>,
}

/// The rayspace artifact: one entry per point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RaySpace {
    /// Per point, in column order.
    pub points: Vec<PointRays>,
    /// The stationarity threshold γs used, pixels.
    pub gamma_s_px: f64,
    /// The track noise σ the stage's tests used (measured or given), pixels per coordinate;
    /// later stages derive their levels from it. Added in artifact format version 3.
    pub noise_px: f64,
    /// The refined cameras, when the stage refined them (`rayspace.refine_cameras` and a pose
    /// prior that is not exact); `None` when later stages use the observations' cameras.
    /// Added in artifact format version 2.
    pub refinement: Option<CameraRefinement>,
}

impl RaySpace {
    /// The cameras later stages use: the refined ones when there are, else `given`.
    pub fn cameras<'a>(&'a self, given: &'a [Camera]) -> &'a [Camera] {
        self.refinement
            .as_ref()
            .map_or(given, |r| r.cameras.as_slice())
    }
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
        if let Some(r) = &self.refinement {
            ensure(
                r.corrections.len() == r.cameras.len(),
                k,
                || "refinement.corrections".into(),
                || "needs one entry per refined camera".into(),
            )?;
            for (i, c) in r.cameras.iter().enumerate() {
                let t = c.w_from_cam.translation.vector;
                let q = c.w_from_cam.rotation.coords;
                ensure(
                    t.iter().chain(q.iter()).all(|x| x.is_finite()),
                    k,
                    || format!("refinement.cameras[{i}].w_from_cam"),
                    || "holds a non-finite number".into(),
                )?;
            }
            for (d, draw) in r.posterior_draws.iter().enumerate() {
                ensure(
                    draw.len() == r.cameras.len(),
                    k,
                    || format!("refinement.posterior_draws[{d}]"),
                    || "needs one entry per refined camera".into(),
                )?;
                ensure(
                    draw.iter().flatten().all(|x| x.is_finite()),
                    k,
                    || format!("refinement.posterior_draws[{d}]"),
                    || "holds a non-finite number".into(),
                )?;
            }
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
        let mut lines = vec![
            format!("points: {}", self.points.len()),
            format!("stationary: {stationary} (γs = {} px)", self.gamma_s_px),
            format!("seen in fewer than two frames: {few}"),
        ];
        match &self.refinement {
            None => lines.push("cameras: as given (not refined)".into()),
            Some(r) => {
                let rms = |k0: usize| {
                    (r.corrections
                        .iter()
                        .map(|c| c[k0].powi(2) + c[k0 + 1].powi(2) + c[k0 + 2].powi(2))
                        .sum::<f64>()
                        / r.corrections.len().max(1) as f64)
                        .sqrt()
                };
                lines.push(format!(
                    "cameras: refined in {} rounds on {} static points ({} sightings, {} downweighted), \
                     RMS {:.3} -> {:.3} px; corrections RMS {:.4}° and {:.4} units",
                    r.rounds,
                    r.static_points,
                    r.sightings,
                    r.downweighted,
                    r.rms_px[0],
                    r.rms_px[1],
                    rms(0).to_degrees(),
                    rms(3)
                ));
                lines.push(format!(
                    "posterior draws of the poses: {}",
                    r.posterior_draws.len()
                ));
            }
        }
        lines
    }
}
