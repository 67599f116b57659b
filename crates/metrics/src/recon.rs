//! Reconstruction errors: the normalized 3D error E3D (seed 001 eq. 21) and the reprojection
//! RMS, for a recovered model or, before articulation, for rigid bodies.

use asfm_types::geom::P3;
use asfm_types::{ArticulatedModel, FrameIdx, GroundTruth, Observations, PointIdx, RigidBodies};

/// Where recovered 3D points come from.
#[derive(Debug, Clone, Copy)]
enum Source<'a> {
    Model(&'a ArticulatedModel),
    Bodies(&'a RigidBodies),
}

/// A recovered point cloud over time: the point of column `p` at frame `f` in w, when the
/// reconstruction has it. Built once, then looked up in O(1).
#[derive(Debug, Clone)]
pub struct Reconstruction<'a> {
    source: Source<'a>,
    /// For every point: (part or body index, index in its shape).
    point_at: Vec<Option<(usize, usize)>>,
}

impl<'a> Reconstruction<'a> {
    /// The points of an articulated model (every part has a pose in every frame).
    pub fn from_model(model: &'a ArticulatedModel, points: usize) -> Self {
        let mut point_at = vec![None; points];
        for (pi, part) in model.parts.iter().enumerate() {
            for (k, &p) in part.points.iter().enumerate() {
                if p < points && point_at[p].is_none() {
                    point_at[p] = Some((pi, k));
                }
            }
        }
        Self {
            source: Source::Model(model),
            point_at,
        }
    }

    /// The points of rigid bodies (a body has a pose only in the frames it is seen).
    pub fn from_bodies(bodies: &'a RigidBodies, points: usize) -> Self {
        let mut point_at = vec![None; points];
        for (bi, b) in bodies.bodies.iter().enumerate() {
            for (k, &p) in b.points.iter().enumerate() {
                if p < points && point_at[p].is_none() {
                    point_at[p] = Some((bi, k));
                }
            }
        }
        Self {
            source: Source::Bodies(bodies),
            point_at,
        }
    }

    /// Which artifact the points come from (`model` or `bodies`).
    pub fn source_name(&self) -> &'static str {
        match self.source {
            Source::Model(_) => "model",
            Source::Bodies(_) => "bodies",
        }
    }

    /// The recovered position of point `p` at frame `f` in w.
    pub fn point_in_w(&self, f: FrameIdx, p: PointIdx) -> Option<P3> {
        let (i, k) = (*self.point_at.get(p)?)?;
        match self.source {
            Source::Model(m) => {
                let pose = m.w_from_part.get(f)?.get(i)?;
                Some(pose * m.parts[i].shape_in_part.get(k)?)
            }
            Source::Bodies(b) => {
                let body = &b.bodies[i];
                Some(body.pose_at(f)? * body.shape_in_body.get(k)?)
            }
        }
    }

    /// Whether point `p` is in the reconstruction.
    pub fn has_point(&self, p: PointIdx) -> bool {
        self.point_at.get(p).is_some_and(|x| x.is_some())
    }
}

/// E3D (seed 001 eq. 21): `Σ_i ‖S_i^true − S_i^calc‖ / Σ_i ‖S_i^true‖`, where `S_i` stacks the
/// points recovered **and seen** in frame `i` (Frobenius norm of the 3 × n stack). `None`
/// when the truth has no 3D or nothing is comparable.
pub fn e3d(recon: &Reconstruction<'_>, truth: &GroundTruth, obs: &Observations) -> Option<f64> {
    let frames = obs.frames().min(truth.frames()?);
    let points = obs.points().min(truth.points());
    let mut num = 0.0;
    let mut den = 0.0;
    for f in 0..frames {
        let mut d2 = 0.0;
        let mut t2 = 0.0;
        for p in 0..points {
            if !obs.tracks.is_visible(f, p) {
                continue;
            }
            let (Some(c), Some(t)) = (recon.point_in_w(f, p), truth.point_in_w(f, p)) else {
                continue;
            };
            d2 += (t - c).norm_squared();
            t2 += t.coords.norm_squared();
        }
        num += d2.sqrt();
        den += t2.sqrt();
    }
    (den > 0.0).then(|| num / den)
}

/// Reprojection RMS in pixels, `sqrt(mean ‖uv − π(S)‖²)` over every sighting of a recovered
/// point, except the sightings the truth marks as gross outliers (when a truth is given). The
/// same measure for a model and for rigid bodies, independent of each stage's own inlier
/// decisions. `None` without cameras or sightings.
pub fn reprojection_rms_px(
    recon: &Reconstruction<'_>,
    obs: &Observations,
    truth: Option<&GroundTruth>,
) -> Option<f64> {
    let cams = obs.cameras.as_ref()?;
    let outliers: std::collections::BTreeSet<(usize, usize)> = truth
        .map(|t| t.outliers.iter().copied().collect())
        .unwrap_or_default();
    let mut sum = 0.0;
    let mut n = 0usize;
    for (f, cam) in cams.iter().enumerate().take(obs.frames()) {
        for (p, uv) in obs.tracks.frame(f) {
            if outliers.contains(&(f, p)) {
                continue;
            }
            let Some(s) = recon.point_in_w(f, p) else {
                continue;
            };
            let Some(px) = cam.project(&s) else {
                continue;
            };
            sum += (px[0] - uv[0]).powi(2) + (px[1] - uv[1]).powi(2);
            n += 1;
        }
    }
    (n > 0).then(|| (sum / n as f64).sqrt())
}

/// The satellite's size: the largest side of the axis-aligned box around the truth's points
/// in w at the first frame, model units (`None` without 3D truth or points). The nominal
/// satellite's is 10 (its panels span y from −5 to 5). The sweeps pass EJ at 1 % of it
/// when that is more than 0.1 units (issue 22).
pub fn scene_size(truth: &GroundTruth) -> Option<f64> {
    truth.w_from_part.as_ref()?.first()?;
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in 0..truth.points() {
        let q = truth.point_in_w(0, p)?;
        for k in 0..3 {
            lo[k] = lo[k].min(q[k]);
            hi[k] = hi[k].max(q[k]);
        }
    }
    let size = (0..3)
        .map(|k| hi[k] - lo[k])
        .fold(f64::NEG_INFINITY, f64::max);
    size.is_finite().then_some(size)
}
