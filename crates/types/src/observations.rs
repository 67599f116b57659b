//! What an inspector (or an imported data set) has: cameras and 2D tracks.

use crate::geom::{Iso3, P3, V3};
use crate::{Artifact, ArtifactKind, FrameIdx, PointIdx, ValidationError, ensure};
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics in pixels. A pixel `(u, v)` of a point `p_in_cam` with `z > 0` is
/// `u = fx x / z + cx`, `v = fy y / z + cy`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along image x, pixels (> 0).
    pub fx: f64,
    /// Focal length along image y, pixels (> 0).
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

impl Intrinsics {
    /// Projects a point in the camera frame; `None` when it is not in front of the camera.
    pub fn project(&self, p_in_cam: &P3) -> Option<[f64; 2]> {
        if p_in_cam.z <= 0.0 {
            return None;
        }
        Some([
            self.fx * p_in_cam.x / p_in_cam.z + self.cx,
            self.fy * p_in_cam.y / p_in_cam.z + self.cy,
        ])
    }

    /// The ray direction (not normalized, `z = 1`) of a pixel in the camera frame.
    pub fn ray_in_cam(&self, uv: [f64; 2]) -> V3 {
        V3::new(
            (uv[0] - self.cx) / self.fx,
            (uv[1] - self.cy) / self.fy,
            1.0,
        )
    }

    /// Whether a pixel lies inside the image `[0, width) × [0, height)`.
    pub fn contains(&self, uv: [f64; 2]) -> bool {
        uv[0] >= 0.0 && uv[1] >= 0.0 && uv[0] < self.width as f64 && uv[1] < self.height as f64
    }
}

/// The RMS per-axis standard deviations of a pose covariance: (`√(tr Σ_θθ / 3)` radians,
/// `√(tr Σ_CC / 3)` units).
fn rms_sigmas(c: &[[f64; 6]; 6]) -> (f64, f64) {
    let rms = |axes: std::ops::Range<usize>| (axes.map(|i| c[i][i]).sum::<f64>() / 3.0).sqrt();
    (rms(0..3), rms(3..6))
}

/// How well a camera pose is known: the covariance of its error, a 6 × 6 matrix over
/// (attitude error, position error). The attitude error is the rotation vector `δθ` (radians,
/// in w) with `R_true = exp([δθ]×) R_given` for `R = w_from_cam.rotation`; the position error
/// is `C_true − C_given` (units, in w). The order of rows and columns is (δθx, δθy, δθz, δCx,
/// δCy, δCz). An all-zero covariance says the pose is exact.
///
/// The error has two parts: one independent from frame to frame (`covariance`) and a drift,
/// a random walk started at the first frame that every later frame shares up to its own
/// time (`drift`: the covariance the walk has reached at this frame, non-decreasing over
/// the frames). Two frames' errors `f < g` then have the cross-covariance `drift_f`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PosePrior {
    /// The per-frame (independent) covariance, row-major; symmetric and positive
    /// semi-definite.
    pub covariance: [[f64; 6]; 6],
    /// The drift's covariance at this frame, row-major; symmetric and positive
    /// semi-definite; zero without a drift. Added in artifact format version 5.
    pub drift: [[f64; 6]; 6],
}

impl PosePrior {
    /// The attitude standard deviation documented for cameras that state none: 0.01°, the
    /// "few hundredths of a degree" of relative navigation at its best.
    pub const DEFAULT_ATTITUDE_DEG: f64 = 0.01;
    /// The position standard deviation documented for cameras that state none: 0.01 units.
    pub const DEFAULT_POSITION_UNITS: f64 = 0.01;

    /// Independent errors: `attitude_deg` degrees about each axis, `position_units` along
    /// each axis (both standard deviations, ≥ 0).
    pub fn isotropic(attitude_deg: f64, position_units: f64) -> Self {
        let a = attitude_deg.to_radians().powi(2);
        let c = position_units.powi(2);
        let mut covariance = [[0.0; 6]; 6];
        for (i, row) in covariance.iter_mut().enumerate() {
            row[i] = if i < 3 { a } else { c };
        }
        Self {
            covariance,
            drift: [[0.0; 6]; 6],
        }
    }

    /// A prior of per-frame covariance `covariance` and no drift.
    pub fn independent(covariance: [[f64; 6]; 6]) -> Self {
        Self {
            covariance,
            drift: [[0.0; 6]; 6],
        }
    }

    /// Whether the prior states a drift (a non-zero `drift`).
    pub fn has_drift(&self) -> bool {
        self.drift.iter().flatten().any(|v| *v != 0.0)
    }

    /// The marginal covariance of this frame's error: `covariance + drift`.
    pub fn marginal(&self) -> [[f64; 6]; 6] {
        std::array::from_fn(|i| std::array::from_fn(|j| self.covariance[i][j] + self.drift[i][j]))
    }

    /// The documented default when a camera states no prior
    /// ([`Self::DEFAULT_ATTITUDE_DEG`], [`Self::DEFAULT_POSITION_UNITS`]).
    pub fn documented_default() -> Self {
        Self::isotropic(Self::DEFAULT_ATTITUDE_DEG, Self::DEFAULT_POSITION_UNITS)
    }

    /// Whether the pose is stated exact (both covariances are zero).
    pub fn is_exact(&self) -> bool {
        self.covariance.iter().flatten().all(|v| *v == 0.0) && !self.has_drift()
    }

    /// The RMS attitude standard deviation per axis of the marginal error, radians
    /// (`√(tr Σ_θθ / 3)`, Σ = covariance + drift).
    pub fn attitude_sigma_rad(&self) -> f64 {
        rms_sigmas(&self.marginal()).0
    }

    /// The RMS position standard deviation per axis of the marginal error, units
    /// (`√(tr Σ_CC / 3)`).
    pub fn position_sigma(&self) -> f64 {
        rms_sigmas(&self.marginal()).1
    }

    /// The RMS per-axis standard deviations of the per-frame part alone: (attitude radians,
    /// position units).
    pub fn independent_sigmas(&self) -> (f64, f64) {
        rms_sigmas(&self.covariance)
    }

    /// The RMS per-axis standard deviations of the drift at this frame: (attitude radians,
    /// position units).
    pub fn drift_sigmas(&self) -> (f64, f64) {
        rms_sigmas(&self.drift)
    }

    /// `None` when both covariances are finite, symmetric (to 10⁻⁹ relative) and positive
    /// semi-definite (every eigenvalue ≥ −10⁻¹² of the largest); otherwise what is wrong.
    pub fn problem(&self) -> Option<String> {
        Self::matrix_problem(&self.covariance)
            .or_else(|| Self::matrix_problem(&self.drift).map(|p| format!("(drift) {p}")))
    }

    fn matrix_problem(c: &[[f64; 6]; 6]) -> Option<String> {
        if !c.iter().flatten().all(|v| v.is_finite()) {
            return Some("holds a non-finite number".into());
        }
        let scale = c.iter().flatten().fold(0.0_f64, |m, v| m.max(v.abs()));
        for i in 0..6 {
            for j in 0..i {
                if (c[i][j] - c[j][i]).abs() > 1e-9 * scale {
                    return Some(format!("is not symmetric at ({i}, {j})"));
                }
            }
        }
        let m = nalgebra::Matrix6::from_fn(|i, j| 0.5 * (c[i][j] + c[j][i]));
        let min = m.symmetric_eigenvalues().min();
        if min < -1e-12 * scale.max(f64::MIN_POSITIVE) {
            return Some(format!(
                "is not positive semi-definite (smallest eigenvalue {min:e})"
            ));
        }
        None
    }
}

/// One camera of the known route: where it was, where it looked, when, and the Sun.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Time of the image, seconds from the start of the route.
    pub time_s: f64,
    /// Pose of the camera in the world (Hill) frame: `p_in_w = w_from_cam * p_in_cam`. The
    /// translation is the camera center `C_i` of seed 001 eq. 1.
    pub w_from_cam: Iso3,
    /// Pinhole intrinsics of this image.
    pub intrinsics: Intrinsics,
    /// Unit vector from the primary toward the Sun in w, when known.
    pub sun_in_w: Option<V3>,
    /// How well the pose is known, when stated; `None` takes the consumer's documented
    /// default ([`PosePrior::documented_default`]). Added in artifact format version 2.
    pub pose_prior: Option<PosePrior>,
}

impl Camera {
    /// The camera center `C_i` in w.
    pub fn center_in_w(&self) -> P3 {
        P3::from(self.w_from_cam.translation.vector)
    }

    /// Projects a world point; `None` when behind the camera.
    pub fn project(&self, p_in_w: &P3) -> Option<[f64; 2]> {
        self.intrinsics
            .project(&self.w_from_cam.inverse_transform_point(p_in_w))
    }

    /// The unit ray direction `D_ip` in w through a pixel (seed 001 eq. 1).
    pub fn ray_in_w(&self, uv: [f64; 2]) -> V3 {
        (self.w_from_cam.rotation * self.intrinsics.ray_in_cam(uv)).normalize()
    }
}

/// The trajectory matrix of seed 001 stored as F × P sightings with a visibility mask
/// (frame-major: entry `(f, p)` is at `f * points + p`), not as a dense 2F × P with sentinels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryMatrix {
    frames: usize,
    points: usize,
    uv: Vec<[f64; 2]>,
    visible: Vec<bool>,
}

impl TrajectoryMatrix {
    /// An empty (nothing visible) matrix of `frames` × `points`.
    pub fn new(frames: usize, points: usize) -> Self {
        Self {
            frames,
            points,
            uv: vec![[0.0, 0.0]; frames * points],
            visible: vec![false; frames * points],
        }
    }

    /// Number of frames F (rows of image pairs).
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Number of points P (columns).
    pub fn points(&self) -> usize {
        self.points
    }

    /// The pixel of point `p` in frame `f`, if it was seen.
    #[inline]
    pub fn get(&self, f: FrameIdx, p: PointIdx) -> Option<[f64; 2]> {
        let i = f * self.points + p;
        if self.visible[i] {
            Some(self.uv[i])
        } else {
            None
        }
    }

    /// Whether point `p` was seen in frame `f`.
    #[inline]
    pub fn is_visible(&self, f: FrameIdx, p: PointIdx) -> bool {
        self.visible[f * self.points + p]
    }

    /// Records a sighting.
    #[inline]
    pub fn set(&mut self, f: FrameIdx, p: PointIdx, uv: [f64; 2]) {
        let i = f * self.points + p;
        self.uv[i] = uv;
        self.visible[i] = true;
    }

    /// Removes a sighting.
    pub fn clear(&mut self, f: FrameIdx, p: PointIdx) {
        let i = f * self.points + p;
        self.uv[i] = [0.0, 0.0];
        self.visible[i] = false;
    }

    /// Number of visible (frame, point) pairs.
    pub fn visible_count(&self) -> usize {
        self.visible.iter().filter(|v| **v).count()
    }

    /// The frames in which point `p` is seen, in increasing order, with its pixels.
    pub fn track(&self, p: PointIdx) -> Vec<(FrameIdx, [f64; 2])> {
        (0..self.frames)
            .filter_map(|f| self.get(f, p).map(|uv| (f, uv)))
            .collect()
    }

    /// The points seen in frame `f`, in increasing order, with their pixels.
    pub fn frame(&self, f: FrameIdx) -> Vec<(PointIdx, [f64; 2])> {
        (0..self.points)
            .filter_map(|p| self.get(f, p).map(|uv| (p, uv)))
            .collect()
    }

    /// Number of frames in which point `p` is seen.
    pub fn track_len(&self, p: PointIdx) -> usize {
        (0..self.frames).filter(|&f| self.is_visible(f, p)).count()
    }

    /// The visibility mask row of frame `f` (length P).
    pub fn mask_row(&self, f: FrameIdx) -> &[bool] {
        &self.visible[f * self.points..(f + 1) * self.points]
    }

    /// The pixel row of frame `f` (length P; entries not visible are `[0, 0]`).
    pub fn uv_row(&self, f: FrameIdx) -> &[[f64; 2]] {
        &self.uv[f * self.points..(f + 1) * self.points]
    }

    /// Builds a matrix from raw parts; fails when the lengths disagree with `frames × points`.
    pub fn from_parts(
        frames: usize,
        points: usize,
        uv: Vec<[f64; 2]>,
        visible: Vec<bool>,
    ) -> Option<Self> {
        (uv.len() == frames * points && visible.len() == frames * points).then_some(Self {
            frames,
            points,
            uv,
            visible,
        })
    }
}

/// Everything downstream stages may read about the scene: the tracks and, when known, the
/// cameras. This is what a real inspector would have; the truth is kept apart in
/// [`crate::GroundTruth`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Observations {
    /// Time of every frame, seconds from the start (length F).
    pub times_s: Vec<f64>,
    /// The known camera of every frame (length F), or `None` for affine / unknown-camera
    /// tracks (then only the camera-free stages run).
    pub cameras: Option<Vec<Camera>>,
    /// The 2D tracks: F × P pixels with a visibility mask.
    pub tracks: TrajectoryMatrix,
    /// The original id of every point column (length P): its index for simulated data, the
    /// id from the tracks file for imported data.
    pub point_ids: Vec<u64>,
    /// Where the observations came from (`sim:nmc`, `import:tracks.csv`, ...), for reports.
    pub source: String,
}

impl Observations {
    /// Number of frames F.
    pub fn frames(&self) -> usize {
        self.tracks.frames()
    }

    /// Number of points P.
    pub fn points(&self) -> usize {
        self.tracks.points()
    }

    /// Whether the cameras are known (the default inspection case).
    pub fn has_cameras(&self) -> bool {
        self.cameras.is_some()
    }
}

impl Artifact for Observations {
    const KIND: ArtifactKind = ArtifactKind::Observations;

    fn validate(&self) -> Result<(), ValidationError> {
        let k = Self::KIND;
        let f = self.tracks.frames();
        let p = self.tracks.points();
        ensure(
            self.times_s.len() == f,
            k,
            || "times_s".into(),
            || {
                format!(
                    "has {} entries but the tracks have {f} frames",
                    self.times_s.len()
                )
            },
        )?;
        ensure(
            self.point_ids.len() == p,
            k,
            || "point_ids".into(),
            || {
                format!(
                    "has {} entries but the tracks have {p} points",
                    self.point_ids.len()
                )
            },
        )?;
        for (i, t) in self.times_s.iter().enumerate() {
            ensure(
                t.is_finite(),
                k,
                || format!("times_s[{i}]"),
                || "is not finite".into(),
            )?;
        }
        let mut ids = self.point_ids.clone();
        ids.sort_unstable();
        ids.dedup();
        ensure(
            ids.len() == p,
            k,
            || "point_ids".into(),
            || "holds a duplicate id".into(),
        )?;
        if let Some(cams) = &self.cameras {
            ensure(
                cams.len() == f,
                k,
                || "cameras".into(),
                || format!("has {} cameras but the tracks have {f} frames", cams.len()),
            )?;
            for (i, c) in cams.iter().enumerate() {
                let ix = &c.intrinsics;
                ensure(
                    ix.fx > 0.0 && ix.fx.is_finite(),
                    k,
                    || format!("cameras[{i}].intrinsics.fx"),
                    || format!("must be a positive focal length in pixels, is {}", ix.fx),
                )?;
                ensure(
                    ix.fy > 0.0 && ix.fy.is_finite(),
                    k,
                    || format!("cameras[{i}].intrinsics.fy"),
                    || format!("must be a positive focal length in pixels, is {}", ix.fy),
                )?;
                let t = c.w_from_cam.translation.vector;
                let q = c.w_from_cam.rotation.coords;
                ensure(
                    t.iter().chain(q.iter()).all(|x| x.is_finite()),
                    k,
                    || format!("cameras[{i}].w_from_cam"),
                    || "holds a non-finite number".into(),
                )?;
                if let Some(problem) = c.pose_prior.as_ref().and_then(PosePrior::problem) {
                    ensure(
                        false,
                        k,
                        || format!("cameras[{i}].pose_prior.covariance"),
                        || problem.clone(),
                    )?;
                }
            }
        }
        for fi in 0..f {
            for (pi, uv) in self.tracks.frame(fi) {
                ensure(
                    uv[0].is_finite() && uv[1].is_finite(),
                    k,
                    || format!("tracks[{fi}, {pi}]"),
                    || "is a visible sighting with a non-finite pixel".into(),
                )?;
            }
        }
        Ok(())
    }

    fn summary(&self) -> Vec<String> {
        let f = self.frames();
        let p = self.points();
        let vis = self.tracks.visible_count();
        vec![
            format!("source: {}", self.source),
            format!("frames: {f}, points: {p}"),
            format!(
                "visible sightings: {vis} ({:.1} % of frame-point pairs)",
                if f * p > 0 {
                    100.0 * vis as f64 / (f * p) as f64
                } else {
                    0.0
                }
            ),
            format!(
                "cameras: {}",
                if self.has_cameras() {
                    "known"
                } else {
                    "unknown (affine tracks)"
                }
            ),
        ]
    }
}
