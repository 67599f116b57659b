//! asfm-rigid's preparation of one body's problem, copied from `crates/rigid/src` (lib.rs
//! `body_data`, `median_depth`, the start of `fit_body`; init.rs `initialize_moving`; the cost
//! of problem.rs) because the crate does not expose a solve from a given initial point: the
//! peers need the exact initial point `asfm_rigid::fit_body` starts its Levenberg-Marquardt
//! from. `main.rs` checks the copy: the cost of asfm's final parameters evaluated here equals
//! the cost `fit_body` reports. Keep it in step with the crate until it exposes
//! `fit_body_from(…, initial: BodyParam, …)`.

use asfm_factor::scaled_ortho::{OrthoFrame, OrthoSighting, ScaledOrtho};
use asfm_rigid::Params;
use asfm_rigid::problem::BodyParam;
use asfm_types::geom::V3;
use asfm_types::{Camera, FrameIdx, Observations, PointIdx, RaySpace, SegmentIdx};
use nalgebra::{Matrix3, UnitQuaternion};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// A failure while preparing the body (the rigid crate's `InvalidInput` / `Degenerate`).
#[derive(Debug)]
pub(crate) enum Error {
    /// Bad input.
    InvalidInput {
        /// What is wrong.
        problem: String,
    },
    /// The body cannot be determined.
    Degenerate {
        /// Why.
        reason: String,
    },
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::InvalidInput { problem } => write!(f, "rigid copy: bad input: {problem}"),
            Error::Degenerate { reason } => write!(f, "rigid copy: degenerate: {reason}"),
        }
    }
}

impl std::error::Error for Error {}

/// Smallest depth (model units) a point may have in front of a camera.
const MIN_DEPTH: f64 = 1e-6;

/// 2 × 3 matrix.
type M23 = nalgebra::SMatrix<f64, 2, 3>;

/// The known pinhole camera of one frame, in the form the residuals need.
#[derive(Debug, Clone)]
pub(crate) struct FrameCam {
    /// Rotation of `cam_from_w`.
    pub cam_from_w: Matrix3<f64>,
    /// Camera center `C_i` in w.
    pub center_in_w: V3,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl FrameCam {
    pub(crate) fn new(cam: &Camera) -> Self {
        let i = &cam.intrinsics;
        Self {
            cam_from_w: cam
                .w_from_cam
                .rotation
                .inverse()
                .to_rotation_matrix()
                .into_inner(),
            center_in_w: cam.w_from_cam.translation.vector,
            fx: i.fx,
            fy: i.fy,
            cx: i.cx,
            cy: i.cy,
        }
    }

    /// Pixel residual of a world point against a pixel and its Jacobian `∂e/∂p_in_w`, or `None`
    /// when the point is not in front of the camera.
    #[inline]
    pub(crate) fn residual(
        &self,
        p_in_w: &V3,
        uv: [f64; 2],
        min_depth: f64,
    ) -> Option<([f64; 2], M23)> {
        let y = self.cam_from_w * (p_in_w - self.center_in_w);
        if y.z.is_nan() || y.z <= min_depth {
            return None;
        }
        let iz = 1.0 / y.z;
        let e = [
            self.fx * y.x * iz + self.cx - uv[0],
            self.fy * y.y * iz + self.cy - uv[1],
        ];
        let de_dy = M23::new(
            self.fx * iz,
            0.0,
            -self.fx * y.x * iz * iz,
            0.0,
            self.fy * iz,
            -self.fy * y.y * iz * iz,
        );
        Some((e, de_dy * self.cam_from_w))
    }
}

/// One sighting of a body point.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sighting {
    /// Local frame index (into [`BodyData::frames`]).
    pub frame: usize,
    /// Local point index (into [`BodyData::points`]).
    pub point: usize,
    /// The pixel.
    pub uv: [f64; 2],
}

/// Everything fixed about one body's problem.
#[derive(Debug, Clone)]
pub(crate) struct BodyData {
    /// Global frame index per local frame, increasing.
    pub frames: Vec<FrameIdx>,
    /// Global point index per local point, increasing.
    pub points: Vec<PointIdx>,
    /// Camera per local frame.
    pub cams: Vec<FrameCam>,
    /// Sightings sorted by (point, frame).
    pub sightings: Vec<Sighting>,
    /// `sightings[point_start[p]..point_start[p + 1]]` are point p's.
    pub point_start: Vec<usize>,
    /// Poses pinned to identity (the main body): only the shape is solved.
    pub fixed_in_world: bool,
    /// A point nearer a camera than this (along its axis) counts as behind it, model units.
    pub min_depth: f64,
}

/// Builds the body's fixed data from the tracks.
pub(crate) fn body_data(
    observations: &Observations,
    points: &[PointIdx],
    fixed_in_world: bool,
) -> Result<BodyData, Error> {
    let cams = observations
        .cameras
        .as_ref()
        .ok_or_else(|| Error::InvalidInput {
            problem: "the observations have no cameras".into(),
        })?;
    let np_all = observations.points();
    let mut pts: Vec<PointIdx> = points.to_vec();
    pts.sort_unstable();
    pts.dedup();
    if let Some(bad) = pts.iter().find(|&&p| p >= np_all) {
        return Err(Error::InvalidInput {
            problem: format!("point {bad} is not one of the {np_all} track columns"),
        });
    }
    let tracks = &observations.tracks;
    let nf_all = observations.frames();
    let frames: Vec<FrameIdx> = (0..nf_all)
        .filter(|&f| pts.iter().any(|&p| tracks.is_visible(f, p)))
        .collect();
    let mut local_frame = vec![usize::MAX; nf_all];
    for (i, &f) in frames.iter().enumerate() {
        local_frame[f] = i;
    }
    let mut sightings = vec![];
    let mut point_start = vec![0];
    for (lp, &p) in pts.iter().enumerate() {
        for &f in &frames {
            if let Some(uv) = tracks.get(f, p)
                && uv[0].is_finite()
                && uv[1].is_finite()
            {
                sightings.push(Sighting {
                    frame: local_frame[f],
                    point: lp,
                    uv,
                });
            }
        }
        point_start.push(sightings.len());
    }
    Ok(BodyData {
        cams: frames.iter().map(|&f| FrameCam::new(&cams[f])).collect(),
        frames,
        points: pts,
        sightings,
        point_start,
        fixed_in_world,
        min_depth: MIN_DEPTH,
    })
}

/// The median depth of the body's sightings in their cameras at `param` (1 when none).
pub(crate) fn median_depth(data: &BodyData, param: &BodyParam) -> f64 {
    let mut z: Vec<f64> = data
        .sightings
        .iter()
        .map(|s| {
            let q = if data.fixed_in_world {
                param.shape[s.point]
            } else {
                param.rotations[s.frame] * param.shape[s.point] + param.translations[s.frame]
            };
            let cam = &data.cams[s.frame];
            (cam.cam_from_w * (q - cam.center_in_w)).z
        })
        .filter(|z| z.is_finite() && *z > 0.0)
        .collect();
    if z.is_empty() {
        return 1.0;
    }
    z.sort_by(f64::total_cmp);
    z[z.len() / 2]
}

/// The rayspace estimate of a point at a frame (global indices).
fn estimate(rayspace: &RaySpace, point: usize, frame: usize) -> Option<V3> {
    let pr = rayspace.points.get(point)?;
    pr.estimates
        .binary_search_by_key(&frame, |e| e.frame)
        .ok()
        .map(|i| pr.estimates[i].p_in_w.coords)
}

/// The per-frame ray-space centers `S̄_i` of the visible points, and for every local frame the
/// local points whose estimate entered the center. Frames without any estimate take the
/// center of the nearest frame that has one.
fn rayspace_centers(
    data: &BodyData,
    rayspace: &RaySpace,
    active: &[bool],
) -> Result<(Vec<V3>, Vec<Vec<usize>>), Error> {
    let nf = data.frames.len();
    let mut sum = vec![V3::zeros(); nf];
    let mut members: Vec<Vec<usize>> = vec![vec![]; nf];
    for (k, s) in data.sightings.iter().enumerate() {
        if !active[k] {
            continue;
        }
        if let Some(e) = estimate(rayspace, data.points[s.point], data.frames[s.frame]) {
            sum[s.frame] += e;
            members[s.frame].push(s.point);
        }
    }
    let known: Vec<usize> = (0..nf).filter(|&f| !members[f].is_empty()).collect();
    if known.is_empty() {
        return Err(Error::Degenerate {
            reason: "no ray-space estimate for any sighting of the body".into(),
        });
    }
    let mut centers = vec![V3::zeros(); nf];
    for f in 0..nf {
        let src = if members[f].is_empty() {
            // nearest frame with an estimate (ties: the earlier)
            *known
                .iter()
                .min_by_key(|&&g| (g as i64 - f as i64).unsigned_abs())
                .unwrap_or(&known[0])
        } else {
            f
        };
        centers[f] = sum[src] / members[src].len() as f64;
    }
    Ok((centers, members))
}

/// A unit axis drawn uniformly on the sphere.
fn random_axis(rng: &mut ChaCha8Rng) -> V3 {
    let z: f64 = rng.random_range(-1.0..=1.0);
    let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let r = (1.0 - z * z).max(0.0).sqrt();
    V3::new(r * a.cos(), r * a.sin(), z)
}

/// The generator of seed `s` of body `segment`: `(params.seed, segment)` picks the key and `s`
/// the stream, so every seed is reproducible alone and independent of the thread count.
fn seed_rng(seed: u64, segment: SegmentIdx, s: usize) -> ChaCha8Rng {
    let key = seed ^ (segment as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let mut rng = ChaCha8Rng::seed_from_u64(key);
    rng.set_stream(s as u64);
    rng
}

/// The rotations of seed `s`: `R_i = exp(φ_i a)`, `φ_i = slope · (frame_i − frame_0)`. Seed 0
/// is the static body (slope 0), so a body that barely moves is always among the candidates.
fn seed_rotations(
    data: &BodyData,
    params: &Params,
    segment: SegmentIdx,
    s: usize,
) -> Vec<Matrix3<f64>> {
    let (axis, slope) = if s == 0 {
        (V3::z(), 0.0)
    } else {
        let mut rng = seed_rng(params.seed, segment, s);
        let axis = random_axis(&mut rng);
        let max = params.init_max_rate_rad_per_frame;
        let slope: f64 = if max > 0.0 {
            rng.random_range(-max..=max)
        } else {
            0.0
        };
        (axis, slope)
    };
    let f0 = data.frames[0] as f64;
    data.frames
        .iter()
        .map(|&f| {
            let phi = slope * (f as f64 - f0);
            *UnitQuaternion::from_scaled_axis(axis * phi)
                .to_rotation_matrix()
                .matrix()
        })
        .collect()
}

/// The scaled-orthographic problem of eq. 7 for the given local points (all when `subset` is
/// `None`), with centers `T_i`.
fn ortho_problem(
    data: &BodyData,
    centers: &[V3],
    active: &[bool],
    subset: Option<&[usize]>,
) -> Result<(ScaledOrtho, Vec<usize>), Error> {
    let pts: Vec<usize> = match subset {
        Some(s) => s.to_vec(),
        None => (0..data.points.len()).collect(),
    };
    let mut local = vec![usize::MAX; data.points.len()];
    for (i, &p) in pts.iter().enumerate() {
        local[p] = i;
    }
    let frames: Vec<OrthoFrame> = data
        .cams
        .iter()
        .map(|c| OrthoFrame {
            axis_in_w: c.cam_from_w.row(2).transpose(),
        })
        .collect();
    let mut sightings = vec![];
    for (k, s) in data.sightings.iter().enumerate() {
        if !active[k] || local[s.point] == usize::MAX {
            continue;
        }
        let cam = &data.cams[s.frame];
        let rel = cam.cam_from_w * (centers[s.frame] - cam.center_in_w);
        let z = rel.z;
        if z.is_nan() || z <= 0.0 {
            continue;
        }
        let x_axis = cam.cam_from_w.row(0).transpose();
        let y_axis = cam.cam_from_w.row(1).transpose();
        // W̃ = α (m − c) − P (T − C), lifted: g = Pᵀ W̃.
        let wu = z * (s.uv[0] - cam.cx) / cam.fx - rel.x;
        let wv = z * (s.uv[1] - cam.cy) / cam.fy - rel.y;
        let f = (cam.fx * cam.fy).sqrt();
        sightings.push(OrthoSighting {
            frame: s.frame,
            point: local[s.point],
            g_in_w: x_axis * wu + y_axis * wv,
            weight: (f / z) * (f / z),
        });
    }
    let ortho = ScaledOrtho::new(frames, pts.len(), sightings).map_err(|e| Error::Degenerate {
        reason: format!("scaled-orthographic init: {e}"),
    })?;
    Ok((ortho, pts))
}

/// The initial parameters of a moving body and the index of the winning seed.
pub(crate) fn initialize_moving(
    data: &BodyData,
    rayspace: &RaySpace,
    params: &Params,
    segment: SegmentIdx,
    active: &[bool],
    point_active: &[bool],
) -> Result<(BodyParam, usize), Error> {
    let (centers, members) = rayspace_centers(data, rayspace, active)?;
    let used: Vec<usize> = (0..data.points.len())
        .filter(|&p| point_active[p])
        .collect();
    // Score the seeds on an evenly spaced subset of the points (all when few).
    let m = params.init_score_points.max(1);
    let subset: Vec<usize> = if used.len() <= m {
        used.clone()
    } else {
        (0..m).map(|i| used[i * used.len() / m]).collect()
    };
    let (score, _) = ortho_problem(data, &centers, active, Some(&subset))?;
    let costs: Vec<f64> = (0..params.init_seeds.max(1))
        .into_par_iter()
        .map(|s| score.cost(&seed_rotations(data, params, segment, s)))
        .collect();
    let mut best = 0;
    for (s, c) in costs.iter().enumerate() {
        if c < &costs[best] {
            best = s;
        }
    }
    let rotations = seed_rotations(data, params, segment, best);
    let (full, pts) = ortho_problem(data, &centers, active, Some(&used))?;
    let solve = full.solve(&rotations);
    let mut shape = vec![V3::zeros(); data.points.len()];
    for (i, &p) in pts.iter().enumerate() {
        shape[p] = solve.shape[i];
    }
    // Gauge: the centroid of the used points at the body origin.
    let centroid = used.iter().map(|&p| shape[p]).sum::<V3>() / used.len().max(1) as f64;
    for x in &mut shape {
        *x -= centroid;
    }
    // T_i = S̄_i − R_i X̄_vis(i): the ray-space center of the points seen in frame i, corrected
    // for which points those are (ours; the seed takes T_i = S̄_i).
    let translations: Vec<V3> = (0..data.frames.len())
        .map(|f| {
            let vis = &members[f];
            let xbar = if vis.is_empty() {
                V3::zeros()
            } else {
                vis.iter().map(|&p| shape[p]).sum::<V3>() / vis.len() as f64
            };
            centers[f] - rotations[f] * xbar
        })
        .collect();
    let rotations = rotations.iter().map(UnitQuaternion::from_matrix).collect();
    Ok((
        BodyParam {
            rotations,
            translations,
            shape,
            origin_in_body: V3::zeros(),
        },
        best,
    ))
}

/// One body's problem at the point where `fit_body` starts its first LM round.
#[derive(Debug, Clone)]
pub(crate) struct Prepared {
    /// The body's data (cameras, sightings, the cheirality depth).
    pub data: BodyData,
    /// The initial parameters.
    pub param: BodyParam,
    /// Per sighting: used.
    pub sighting_active: Vec<bool>,
    /// Per point: used.
    pub point_active: Vec<bool>,
}

/// The start of `fit_body` for a moving body: data, init, cheirality depth, unusable
/// sightings, recentring.
pub(crate) fn prepare(
    obs: &Observations,
    rayspace: &RaySpace,
    segment: SegmentIdx,
    points: &[PointIdx],
    params: &Params,
) -> Result<Prepared, Error> {
    let mut data = body_data(obs, points, false)?;
    let np = data.points.len();
    let point_active: Vec<bool> = (0..np)
        .map(|p| data.point_start[p + 1] - data.point_start[p] >= 2)
        .collect();
    let good = point_active.iter().filter(|a| **a).count();
    if data.frames.len() < 2 || good < params.min_points {
        return Err(Error::Degenerate {
            reason: format!(
                "segment {segment}: {} frames, {good} points seen twice",
                data.frames.len()
            ),
        });
    }
    let mut sighting_active = vec![true; data.sightings.len()];
    let (mut param, _) = initialize_moving(
        &data,
        rayspace,
        params,
        segment,
        &sighting_active,
        &point_active,
    )?;
    data.min_depth = 0.05 * median_depth(&data, &param);
    for (k, s) in data.sightings.iter().enumerate() {
        let q = param.rotations[s.frame] * param.shape[s.point] + param.translations[s.frame];
        if data.cams[s.frame]
            .residual(&q, s.uv, data.min_depth)
            .is_none()
        {
            sighting_active[k] = false;
        }
    }
    // recenter
    let act: Vec<usize> = (0..np).filter(|&p| point_active[p]).collect();
    let c = act.iter().map(|&p| param.shape[p]).sum::<V3>() / act.len() as f64;
    for x in &mut param.shape {
        *x -= c;
    }
    param.origin_in_body -= c;
    for (t, r) in param.translations.iter_mut().zip(&param.rotations) {
        *t += r * c;
    }
    Ok(Prepared {
        data,
        param,
        sighting_active,
        point_active,
    })
}

/// `(reprojection Σ‖e‖², unweighted smoothness, used sightings)` of problem.rs `cost_parts`;
/// `None` when a used sighting is behind its camera.
pub(crate) fn cost_parts(pr: &Prepared, p: &BodyParam) -> Option<(f64, f64, usize)> {
    let data = &pr.data;
    let mut reprojection = 0.0;
    let mut used = 0;
    for (k, s) in data.sightings.iter().enumerate() {
        if !(pr.sighting_active[k] && pr.point_active[s.point]) {
            continue;
        }
        let q = p.rotations[s.frame] * p.shape[s.point] + p.translations[s.frame];
        let (e, _) = data.cams[s.frame].residual(&q, s.uv, data.min_depth)?;
        reprojection += e[0] * e[0] + e[1] * e[1];
        used += 1;
    }
    let mut smoothness = 0.0;
    for k in 0..data.frames.len() - 1 {
        let rel = p.rotations[k + 1] * p.rotations[k].inverse();
        smoothness += rel.scaled_axis().norm_squared();
        smoothness += (p.translations[k + 1] + p.rotations[k + 1] * p.origin_in_body
            - p.translations[k]
            - p.rotations[k] * p.origin_in_body)
            .norm_squared();
    }
    Some((reprojection, smoothness, used))
}

/// The smoothness reference point `d` minimizing `Σ ‖T_b − T_a + (R_b − R_a) d‖²` for given
/// poses (the rigid artifact does not record `d`; at a minimum of the full cost it is this).
pub(crate) fn optimal_origin(rotations: &[UnitQuaternion<f64>], translations: &[V3]) -> V3 {
    let mut a = Matrix3::zeros();
    let mut b = V3::zeros();
    for k in 0..rotations.len().saturating_sub(1) {
        let dr = rotations[k + 1].to_rotation_matrix().into_inner()
            - rotations[k].to_rotation_matrix().into_inner();
        let dt = translations[k + 1] - translations[k];
        a += dr.transpose() * dr;
        b -= dr.transpose() * dt;
    }
    a.try_inverse().map_or(V3::zeros(), |ai| ai * b)
}
