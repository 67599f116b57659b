//! # asfm-rigid: rigid-body optimization of every segment through the known camera
//!
//! **Takes** the [`Observations`] (tracks and the known pinhole cameras of the route), the
//! [`RaySpace`] (per-sighting 3D estimates, used for the translation init) and a
//! [`Segmentation`]. **Gives** [`RigidBodies`] (`rigid.asfm`): for every segment the pose
//! `w_from_body` in every frame in which it is seen, its body-frame shape, which points and
//! sightings are outliers, per-point residuals and the final cost.
//!
//! ## The method (seed 001 "Rigid body optimization", eqs. 5-10)
//! Per segment, with `R_i, T_i` the pose in frame `i` and `X_p` the shape, minimize (eq. 5,
//! **squared** for Levenberg-Marquardt)
//!
//! ```text
//!   Σ_ip ‖m_ip − π_i(R_i X_p + T_i)‖²  +  λrb Σ_i ( ‖log(R_i R_{i−1}ᵀ)‖² + ‖T_i − T_{i−1}‖² )
//! ```
//!
//! over the sightings `m_ip` (pixels) through the known cameras `π_i` and over consecutive
//! frames in which the segment is seen. The translation smoothness is that of a reference
//! point `d` of the body (`T_i` above stands for `T̃_i + R_i d`, the seed's body-origin
//! translation of eq. 6, while the reprojection uses the centroid pose `T̃_i`); `d` is a free
//! unknown, so it settles where the body moves least, on a revolute joint's axis. This matters:
//! a freely moving body seen by one camera has no observable scale (`X → sX`, `T̃_i → C_i +
//! s(T̃_i − C_i)` leaves every pixel unchanged), only the smoothness prior fixes it, and a
//! smoothness on the centroid would bias the scale toward the camera path. `d` is held within
//! κ × the body's radius by a penalty (ours, [`Params::reference_radius_factor`]): unbounded,
//! a far `d` turning with the body cancels the camera's path and the body collapses onto the
//! cameras with every pixel still fitted. The seed's smoothness terms are unsquared (the geodesic
//! angle `acos((tr(R_i R_{i−1}ᵀ) − 1)/2)` and `‖T_i − T_{i−1}‖`); we square them so the whole
//! cost is a sum of squares (the angle is `‖log(R_i R_{i−1}ᵀ)‖`). Squared steps penalize one big
//! jump more than several small ones and vanish smoothly at zero motion.
//!
//! - **Gauge.** The reprojection cost is unchanged by `(R_i G, T_i + R_i d, Gᵀ(X − d))`. We fix
//!   `d` by keeping the centroid of the inlier shape at the body origin (an exact linear
//!   constraint `Σ_p δX_p = 0` in every LM step, so `T_i` is the seed's `T̃_i` of eq. 6) and `G`
//!   by pinning the rotation of the first frame in which the body is seen to its initial value,
//!   the identity: the body frame is parallel to w in that frame.
//! - **Main body.** The segment `segmentation.main_body` is fixed in w: its poses are the
//!   identity in every frame, only its shape (`p_in_w`) is fitted, no smoothness, no gauge.
//! - **Init** (eqs. 7-10, [`asfm_factor::scaled_ortho`]): `init_seeds` (default 5 000) seeds of a
//!   constant random Euler axis with an angle linear in the frame index with a random slope
//!   (seed 0: no motion); for each, the shape from the scaled-orthographic least-squares solve
//!   with missing data and its error; the best seed wins. Seeds run in parallel (rayon), each
//!   with its own ChaCha8 stream from `(seed, segment, seed index)`. Translation from the
//!   ray-space centers `S̄_i` of the points seen in frame `i`, corrected by the mean of those
//!   points' shape (ours).
//! - **λrb** is set before the start and after every round of `round_iterations` (default 100)
//!   LM iterations so that the weighted smoothness is between 5 % and 25 % of the reprojection
//!   cost; when outside, it is set to the geometric middle of the band (11 %). It is set after
//!   the outlier test, from the cleaned cost (ours); before the start, the reprojection test
//!   is applied to the init's errors (sightings only, ours), so that gross outliers neither set
//!   λrb nor pull the first round into a poor minimum.
//! - **Outliers**, every round: a **sighting** whose pixel error exceeds γf × the mean over the
//!   used sightings (estimated robustly as 1.0645 × the median, the Rayleigh ratio) is rejected (per sighting, not per point: gross outliers hit single
//!   sightings, and one bad sighting should not cost a point its good ones); a **point** whose
//!   mean distance to the other points exceeds the mean of that quantity by γr standard
//!   deviations, or that keeps fewer than two sightings, is rejected. Sightings are judged anew
//!   every round (a good one rejected while the fit was poor comes back); point rejections are
//!   final. Both are kept in the artifact (`inlier = false`, [`RigidBody::rejected_sightings`]).
//! - **Solver**: Levenberg-Marquardt ([`solver::LevenbergMarquardt`]) as an argmin `Solver`
//!   driven by argmin's `Executor` (iteration limit per round, convergence, an observer whose
//!   record is forwarded to [`Progress`]). The damped normal equations eliminate the 3 × 3
//!   point blocks (Schur complement), fold the centroid constraint into the reduced pose system
//!   as a rank-3 update, and solve it with a dense Cholesky. Analytic Jacobians; the rotation is
//!   updated by a left perturbation `R ← exp([δ]×) R`. A dense KKT solve of the same step
//!   ([`LinearSolver::Dense`]) is kept for comparison.
//!
//! ## One body, step by step
//! [`fit_body`] and [`fit_body_from`] are [`prepare_body`] (data, init, cheirality depth,
//! unusable sightings, recentring, first λrb) followed by [`PreparedBody::fit`] (the rounds).
//! A [`PreparedBody`] also evaluates the cost of any state ([`PreparedBody::cost`]) and runs the
//! rounds from a given state ([`PreparedBody::fit_from`], which returns the final state with
//! the smoothness reference point `origin_in_body` the artifact does not record); the peer
//! benchmarks (`tools/peers`) export its start and time its LM against SciPy and Ceres.
//!
//! ## Degenerate segments
//! Seen in a single frame, or with fewer than `min_points` (default 3) points seen at least
//! twice, or fitted at a depth more than [`Params::max_depth_ratio`] (3) from that of its
//! ray-space estimates (the scale of a moving body rests on the smoothness prior alone and can
//! run off on a short arc): [`Error::Degenerate`] from [`fit_body`], a listed failure in
//! [`run`]. Coplanar points
//! are not degenerate with a known camera and give an ordinary result. Collinear points leave
//! the rotation about their line to the smoothness term (a documented degenerate result).
//!
//! ## Example
//! ```
//! use asfm_types::*;
//! # use asfm_types::geom::*;
//! // A small rigid cube turning slowly in front of a camera that orbits it.
//! let (obs, rayspace, seg) = asfm_rigid::testing::cube_scene(12, 0.02, 0.0);
//! let params = asfm_rigid::Params { init_seeds: 200, ..Default::default() };
//! let out = asfm_rigid::run(
//!     &asfm_rigid::Input { observations: &obs, rayspace: &rayspace, segmentation: &seg },
//!     &params,
//!     &NoProgress,
//! )
//! .unwrap();
//! assert_eq!(out.bodies.len(), 1);
//! assert!(out.bodies[0].reprojection_rms_px < 1e-3);
//! ```
#![deny(missing_docs)]

mod init;
pub mod problem;
mod so3;
pub mod solver;
#[doc(hidden)]
pub mod testing;

use argmin::core::observers::ObserverMode;
use argmin::core::{Executor, State};
use asfm_types::geom::{Iso3, P3, V3};
use asfm_types::{
    FrameIdx, Observations, PointIdx, Progress, RaySpace, RigidBodies, RigidBody, SegmentIdx,
    Segmentation,
};
use nalgebra::{Translation3, UnitQuaternion};
use problem::{BodyData, BodyParam, BodyProblem, FrameCam, Sighting};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
pub use solver::LinearSolver;
use solver::{CostTrace, LevenbergMarquardt};

/// Bump when the output changes for the same input (4: the Schur fill is summed tile by
/// tile, which changes the last digits).
pub const STAGE_VERSION: u32 = 4;

/// The artifacts the rigid stage reads.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    /// Tracks and the known cameras.
    pub observations: &'a Observations,
    /// Ray-space estimates (translation init, main-body shape init).
    pub rayspace: &'a RaySpace,
    /// The segments to fit.
    pub segmentation: &'a Segmentation,
}

/// Parameters of the rigid stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Number of init seeds (constant axis, linear angle), ≥ 1. Default 5 000 (seed 001).
    pub init_seeds: usize,
    /// Largest |slope| of a seed's angle, radians per frame, in [0, π]. Default 0.05.
    pub init_max_rate_rad_per_frame: f64,
    /// Seeds are scored on at most this many evenly spaced points of the body (the winner's
    /// shape is then solved on all), ≥ 1. Default 64.
    pub init_score_points: usize,
    /// Seed of the init's random draws. Default 1.
    pub seed: u64,
    /// Initial λrb (pixels² per rad² or per unit²), > 0; used as is when adaptation is off.
    /// Default 1.
    pub smoothness_weight_init: f64,
    /// Adapt λrb before the start and every round. Default true (seed 001).
    pub adapt_smoothness: bool,
    /// Lower end of the band for λrb × smoothness / reprojection, in (0, max]. Default 0.05.
    pub smoothness_min_ratio: f64,
    /// Upper end of that band, in [min, 10]. Default 0.25.
    pub smoothness_max_ratio: f64,
    /// Reject outliers every round. Default true.
    pub reject_outliers: bool,
    /// γf: a sighting whose pixel error exceeds γf × the mean is an outlier, > 1. Default 3.
    pub gamma_f: f64,
    /// γr: a point whose mean distance to the others exceeds the median of that quantity by γr
    /// robust standard deviations (1.4826 × the median absolute deviation) is an outlier, > 0.
    /// Default 3.
    pub gamma_r: f64,
    /// LM iterations per round (between λrb updates and outlier rejections), ≥ 1. Default 100.
    pub round_iterations: u64,
    /// Most rounds, ≥ 1. Default 20.
    pub max_rounds: usize,
    /// A round ends when an accepted LM step lowers the cost by less than this fraction,
    /// in (0, 1). Default 1e-7.
    pub cost_tolerance: f64,
    /// Linear solver of the LM step: `schur` (default) or `dense` (reference).
    pub linear_solver: LinearSolver,
    /// Fewest points (each seen at least twice) a moving body needs, ≥ 3. Default 3.
    pub min_points: usize,
    /// κ: the smoothness reference point `d` is held within κ × the body's radius (the largest
    /// distance of an inlier point from the centroid) by a penalty in the smoothness term; in
    /// [1, 1000]. Default 4. Ours: unbounded, `d` can run off to infinity together with a
    /// collapsing scale (a far reference point turning with the body cancels the camera's
    /// path), a minimum with every pixel fitted and the body placed at the camera.
    pub reference_radius_factor: f64,
    /// A moving body whose fitted median depth differs from that of its ray-space estimates by
    /// more than this factor (either way) is reported as [`Error::Degenerate`], and a point of
    /// a moving body so far off its own ray-space depths is an outlier; in [1, 1e9].
    /// Default 3. Ours: the scale of a moving body seen by one camera rests on the smoothness
    /// prior alone and can run off on a short arc.
    pub max_depth_ratio: f64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            init_seeds: 5000,
            init_max_rate_rad_per_frame: 0.05,
            init_score_points: 64,
            seed: 1,
            smoothness_weight_init: 1.0,
            adapt_smoothness: true,
            smoothness_min_ratio: 0.05,
            smoothness_max_ratio: 0.25,
            reject_outliers: true,
            gamma_f: 3.0,
            gamma_r: 3.0,
            round_iterations: 100,
            max_rounds: 20,
            cost_tolerance: 1e-7,
            linear_solver: LinearSolver::Schur,
            min_points: 3,
            reference_radius_factor: 4.0,
            max_depth_ratio: 3.0,
        }
    }
}

fn bad(field: &'static str, problem: String) -> Error {
    Error::InvalidParam { field, problem }
}

impl Params {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        if self.init_seeds == 0 || self.init_seeds > 10_000_000 {
            return Err(bad(
                "init_seeds",
                format!("must be in [1, 1e7], is {}", self.init_seeds),
            ));
        }
        let r = self.init_max_rate_rad_per_frame;
        if !(r.is_finite() && (0.0..=std::f64::consts::PI).contains(&r)) {
            return Err(bad(
                "init_max_rate_rad_per_frame",
                format!("must be in [0, π], is {r}"),
            ));
        }
        if self.init_score_points == 0 {
            return Err(bad("init_score_points", "must be at least 1, is 0".into()));
        }
        let w = self.smoothness_weight_init;
        if !(w.is_finite() && w > 0.0) {
            return Err(bad(
                "smoothness_weight_init",
                format!("must be positive, is {w}"),
            ));
        }
        let (lo, hi) = (self.smoothness_min_ratio, self.smoothness_max_ratio);
        if !(lo.is_finite() && lo > 0.0) {
            return Err(bad(
                "smoothness_min_ratio",
                format!("must be positive, is {lo}"),
            ));
        }
        if !(hi.is_finite() && hi >= lo && hi <= 10.0) {
            return Err(bad(
                "smoothness_max_ratio",
                format!("must be in [min ratio, 10], is {hi}"),
            ));
        }
        if !(self.gamma_f.is_finite() && self.gamma_f > 1.0) {
            return Err(bad("gamma_f", format!("must be > 1, is {}", self.gamma_f)));
        }
        if !(self.gamma_r.is_finite() && self.gamma_r > 0.0) {
            return Err(bad("gamma_r", format!("must be > 0, is {}", self.gamma_r)));
        }
        if self.round_iterations == 0 {
            return Err(bad("round_iterations", "must be at least 1, is 0".into()));
        }
        if self.max_rounds == 0 {
            return Err(bad("max_rounds", "must be at least 1, is 0".into()));
        }
        let t = self.cost_tolerance;
        if !(t.is_finite() && t > 0.0 && t < 1.0) {
            return Err(bad("cost_tolerance", format!("must be in (0, 1), is {t}")));
        }
        let k = self.reference_radius_factor;
        if !(k.is_finite() && (1.0..=1000.0).contains(&k)) {
            return Err(bad(
                "reference_radius_factor",
                format!("must be in [1, 1000], is {k}"),
            ));
        }
        let m = self.max_depth_ratio;
        if !(m.is_finite() && (1.0..=1e9).contains(&m)) {
            return Err(bad(
                "max_depth_ratio",
                format!("must be in [1, 1e9], is {m}"),
            ));
        }
        if self.min_points < 3 {
            return Err(bad(
                "min_points",
                format!("must be at least 3, is {}", self.min_points),
            ));
        }
        Ok(())
    }
}

/// Errors of the rigid stage.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter makes no sense.
    #[error("rigid: invalid parameter `{field}`: {problem}")]
    InvalidParam {
        /// The field.
        field: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// The input artifacts do not fit together (no cameras, sizes disagree, bad indices).
    #[error("rigid: bad input: {problem}")]
    InvalidInput {
        /// What is wrong.
        problem: String,
    },
    /// The body cannot be determined from its data (one frame, too few points, ...).
    #[error("rigid: degenerate body: {reason}")]
    Degenerate {
        /// Why.
        reason: String,
    },
    /// The optimizer failed.
    #[error("rigid: numerical failure: {reason}")]
    Numerical {
        /// Why.
        reason: String,
    },
}

/// The cost the merge test compares (seed 001 γc): the final total cost (reprojection plus
/// λrb × smoothness) divided by the number of scalar residuals ([`RigidBody::residual_count`]),
/// pixels² per residual, comparable between bodies of different sizes; about σ² for a
/// correct body with pixel noise σ. Infinite for a body with no residuals.
pub fn normalized_cost(body: &RigidBody) -> f64 {
    if body.residual_count == 0 {
        f64::INFINITY
    } else {
        body.cost / body.residual_count as f64
    }
}

/// Runs the stage: one [`fit_body`] per segment (in parallel), the main body fixed in w.
/// Segments that cannot be solved are listed in [`RigidBodies::failures`].
pub fn run(
    input: &Input<'_>,
    params: &Params,
    progress: &dyn Progress,
) -> Result<RigidBodies, Error> {
    params.validate()?;
    let obs = input.observations;
    let p = obs.points();
    if obs.cameras.is_none() {
        return Err(Error::InvalidInput {
            problem: "the observations have no cameras (the rigid stage needs the known route)"
                .into(),
        });
    }
    if input.rayspace.points.len() != p {
        return Err(Error::InvalidInput {
            problem: format!(
                "the ray space has {} points, the tracks {p}",
                input.rayspace.points.len()
            ),
        });
    }
    let seg = input.segmentation;
    if seg.labels.len() != p {
        return Err(Error::InvalidInput {
            problem: format!(
                "the segmentation labels {} points, the tracks have {p}",
                seg.labels.len()
            ),
        });
    }
    if let Some(l) = seg.labels.iter().flatten().find(|l| **l >= seg.segments) {
        return Err(Error::InvalidInput {
            problem: format!("label {l} is not below the {} segments", seg.segments),
        });
    }
    progress.start("rigid: segments", seg.segments as u64);
    let results: Vec<Result<RigidBody, Error>> = (0..seg.segments)
        .into_par_iter()
        .map(|s| {
            let members = seg.members(s);
            let fixed = seg.main_body == Some(s);
            let r = fit_body(
                obs,
                input.rayspace,
                s,
                &members,
                fixed,
                params,
                &asfm_types::NoProgress,
            );
            progress.advance(1);
            r
        })
        .collect();
    progress.finish();
    let mut out = RigidBodies {
        bodies: vec![],
        failures: vec![],
    };
    for (s, r) in results.into_iter().enumerate() {
        match r {
            Ok(b) => out.bodies.push(b),
            Err(e @ (Error::Degenerate { .. } | Error::Numerical { .. })) => {
                out.failures.push((s, e.to_string()))
            }
            Err(e) => return Err(e),
        }
    }
    Ok(out)
}

/// Builds the body's fixed data from the tracks.
fn body_data(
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
        min_depth: problem::MIN_DEPTH,
    })
}

/// Sets λrb so that λrb × smoothness is inside the band; returns whether it changed.
fn adapt_lambda(pb: &mut BodyProblem<'_>, param: &BodyParam, params: &Params) -> bool {
    let Some(c) = pb.cost_parts(param) else {
        return false;
    };
    if !(c.smoothness > 0.0 && c.reprojection > 0.0) {
        return false;
    }
    let ratio = pb.lambda * c.smoothness / c.reprojection;
    if ratio >= params.smoothness_min_ratio && ratio <= params.smoothness_max_ratio {
        return false;
    }
    let target = (params.smoothness_min_ratio * params.smoothness_max_ratio).sqrt();
    pb.lambda = target * c.reprojection / c.smoothness;
    true
}

/// The robust mean pixel error of the used sightings and every sighting's error at `param`:
/// for Gaussian pixel noise the error norm is Rayleigh, whose mean is 1.0645 × its median; the
/// plain mean (the seed's word) is inflated by the very outliers it should expose and needs
/// many rounds to shrink, so the smaller of the two is used. `None` with no used sighting.
fn robust_mean_error(pb: &BodyProblem<'_>, param: &BodyParam) -> Option<(f64, Vec<Option<f64>>)> {
    let data = pb.data;
    let errors = pb.sighting_errors(param);
    let used: Vec<usize> = (0..data.sightings.len())
        .filter(|&k| pb.sighting_active[k] && pb.point_active[data.sightings[k].point])
        .collect();
    if used.is_empty() {
        return None;
    }
    let mut sorted: Vec<f64> = used
        .iter()
        .map(|&k| errors[k].unwrap_or(f64::INFINITY))
        .collect();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let plain = used.iter().filter_map(|&k| errors[k]).sum::<f64>() / used.len() as f64;
    let mean = if median.is_finite() {
        (1.0645 * median).min(plain)
    } else {
        plain
    };
    Some((mean, errors))
}

/// The outlier test at the start, before any Levenberg-Marquardt iteration (ours): the
/// reprojection test of [`reject`] on the init's errors, but no point is rejected — a point
/// that would keep fewer than two sightings keeps them all. (A looser bound, 9 × the robust
/// mean, let enough outliers into the first round to cost 3 % of the good sightings.) Gross outliers (hundreds of
/// pixels) would otherwise dominate the first round's squared cost and the first λrb, and pull
/// the fit into a minimum in which good sightings look bad. A good sighting that fails this
/// test on the rough init comes back at the first round's test. Returns the number rejected.
fn reject_at_start(pb: &mut BodyProblem<'_>, param: &BodyParam, params: &Params) -> usize {
    let Some((mean, errors)) = robust_mean_error(pb, param) else {
        return 0;
    };
    let data = pb.data;
    let limit = params.gamma_f * mean;
    let mut newly = 0;
    for pt in 0..data.points.len() {
        if !pb.point_active[pt] {
            continue;
        }
        let range = data.point_start[pt]..data.point_start[pt + 1];
        let keep = range
            .clone()
            .filter(|&k| pb.sighting_active[k] && matches!(errors[k], Some(e) if e <= limit))
            .count();
        if keep < 2 {
            continue;
        }
        for k in range {
            if pb.sighting_active[k] && !matches!(errors[k], Some(e) if e <= limit) {
                pb.sighting_active[k] = false;
                newly += 1;
            }
        }
    }
    newly
}

/// One outlier pass; returns the number of newly rejected sightings and points.
fn reject(
    pb: &mut BodyProblem<'_>,
    param: &mut BodyParam,
    params: &Params,
    min_points: usize,
    range_limit: &mut Option<f64>,
    rayspace_depth: &[Option<f64>],
) -> usize {
    let data = pb.data;
    let Some((mean, errors)) = robust_mean_error(pb, param) else {
        return 0;
    };
    // Every sighting of a used point is judged anew, so a good sighting rejected while the fit
    // was still poor comes back once the fit improves (ours; the seed does not say).
    let mut newly = 0;
    for (k, s) in data.sightings.iter().enumerate() {
        if !pb.point_active[s.point] || !pb.sighting_usable[k] {
            continue;
        }
        let keep = matches!(errors[k], Some(e) if e <= params.gamma_f * mean);
        if keep != pb.sighting_active[k] {
            pb.sighting_active[k] = keep;
            newly += 1;
        }
    }
    // Points left with fewer than two sightings.
    for pt in 0..data.points.len() {
        if !pb.point_active[pt] {
            continue;
        }
        let n = (data.point_start[pt]..data.point_start[pt + 1])
            .filter(|&k| pb.sighting_active[k])
            .count();
        if n < 2 {
            pb.point_active[pt] = false;
            newly += 1;
        }
    }
    // Range test, against the threshold of the first pass (recomputing it every round would
    // peel the tail of a sound body off layer by layer).
    let act: Vec<usize> = (0..data.points.len())
        .filter(|&p| pb.point_active[p])
        .collect();
    if act.len() > min_points.max(3) {
        let m: Vec<f64> = act
            .iter()
            .map(|&p| {
                act.iter()
                    .filter(|&&q| q != p)
                    .map(|&q| (param.shape[p] - param.shape[q]).norm())
                    .sum::<f64>()
                    / (act.len() - 1) as f64
            })
            .collect();
        // Robust location and scale (ours): the median and 1.4826 × the median absolute
        // deviation. The plain mean and standard deviation are inflated by the very points
        // they should expose: one point at near-infinite depth (rays nearly parallel over a
        // short arc) among twenty put the limit beyond it.
        let limit = *range_limit.get_or_insert_with(|| {
            let mut sorted = m.clone();
            sorted.sort_by(f64::total_cmp);
            let median = sorted[sorted.len() / 2];
            let mut dev: Vec<f64> = sorted.iter().map(|x| (x - median).abs()).collect();
            dev.sort_by(f64::total_cmp);
            median + params.gamma_r * 1.4826 * dev[dev.len() / 2]
        });
        let out: Vec<usize> = act
            .iter()
            .zip(&m)
            .filter(|(_, x)| **x > limit)
            .map(|(p, _)| *p)
            .collect();
        if act.len() - out.len() >= min_points {
            for p in out {
                pb.point_active[p] = false;
                newly += 1;
            }
        }
    }
    // Depth test (ours): a point whose median fitted depth in its cameras is off its ray-space
    // estimates' median depth by more than `max_depth_ratio` either way (a point along nearly
    // parallel rays, placed far out or at the camera) is rejected. Only points with ray-space
    // depths for at least two used sightings are judged.
    if !rayspace_depth.is_empty() && !data.fixed_in_world {
        let max = params.max_depth_ratio;
        let mut out = vec![];
        for pt in 0..data.points.len() {
            if !pb.point_active[pt] {
                continue;
            }
            let (mut fit, mut rs) = (vec![], vec![]);
            for k in data.point_start[pt]..data.point_start[pt + 1] {
                let Some(Some(z_rs)) = rayspace_depth.get(k) else {
                    continue;
                };
                if !pb.sighting_active[k] {
                    continue;
                }
                let sg = &data.sightings[k];
                let q = param.rotations[sg.frame] * param.shape[pt] + param.translations[sg.frame];
                let cam = &data.cams[sg.frame];
                fit.push((cam.cam_from_w * (q - cam.center_in_w)).z);
                rs.push(*z_rs);
            }
            if fit.len() < 2 {
                continue;
            }
            fit.sort_by(f64::total_cmp);
            rs.sort_by(f64::total_cmp);
            let ratio = fit[fit.len() / 2] / rs[rs.len() / 2];
            if !(ratio.is_finite() && ratio <= max && ratio >= 1.0 / max) {
                out.push(pt);
            }
        }
        let left = pb.point_active.iter().filter(|a| **a).count();
        if left - out.len() >= min_points {
            for p in out {
                pb.point_active[p] = false;
                newly += 1;
            }
        }
    }
    if newly > 0 {
        recenter(pb, param);
    }
    newly
}

/// The median depth of the body's sightings in their cameras at `param` (1 when none).
fn median_depth(data: &BodyData, param: &BodyParam) -> f64 {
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

/// ρ = κ × the largest distance of a used point from the body origin at `param` (the bound
/// on the smoothness reference point, fixed during a round); infinite for a body fixed in w.
fn reference_radius(pb: &BodyProblem<'_>, param: &BodyParam, params: &Params) -> f64 {
    if pb.data.fixed_in_world {
        return f64::INFINITY;
    }
    let r = (0..pb.data.points.len())
        .filter(|&p| pb.point_active[p])
        .map(|p| param.shape[p].norm())
        .fold(0.0, f64::max);
    if r.is_finite() && r > 0.0 {
        params.reference_radius_factor * r
    } else {
        f64::INFINITY
    }
}

/// Moves the body origin to the centroid of the used points (a moving body's gauge).
fn recenter(pb: &BodyProblem<'_>, param: &mut BodyParam) {
    if pb.data.fixed_in_world {
        return;
    }
    let act: Vec<usize> = (0..pb.data.points.len())
        .filter(|&p| pb.point_active[p])
        .collect();
    if act.is_empty() {
        return;
    }
    let c = act.iter().map(|&p| param.shape[p]).sum::<V3>() / act.len() as f64;
    for x in &mut param.shape {
        *x -= c;
    }
    param.origin_in_body -= c;
    for (t, r) in param.translations.iter_mut().zip(&param.rotations) {
        *t += r * c;
    }
}

/// Fits one rigid body to `points` (trajectory-matrix columns) and records it as `segment`.
///
/// `fixed_in_world` pins the body to w (the main body): identity poses, only the shape is
/// fitted. The merge stage calls this as a library; the signature is stable.
pub fn fit_body(
    observations: &Observations,
    rayspace: &RaySpace,
    segment: SegmentIdx,
    points: &[PointIdx],
    fixed_in_world: bool,
    params: &Params,
    progress: &dyn Progress,
) -> Result<RigidBody, Error> {
    fit_body_from(
        observations,
        rayspace,
        segment,
        points,
        fixed_in_world,
        &[],
        params,
        progress,
    )
}

/// [`fit_body`] started from already fitted bodies instead of the scaled-orthographic seeds:
/// the union of two segments is tried with the motion of either (poses interpolated over the
/// frames a body is not seen in, every point triangulated in its body frame) and the better
/// start by reprojection error is refined as usual. This is how the merge stage tests "b
/// moves with a": if it does, the start is already near the minimum. With no usable start
/// (none seen near the union's frames) it falls back to the seeds. A body fixed in w ignores
/// `starts` (it has no motion).
#[allow(clippy::too_many_arguments)]
pub fn fit_body_from(
    observations: &Observations,
    rayspace: &RaySpace,
    segment: SegmentIdx,
    points: &[PointIdx],
    fixed_in_world: bool,
    starts: &[&RigidBody],
    params: &Params,
    progress: &dyn Progress,
) -> Result<RigidBody, Error> {
    prepare_body(
        observations,
        rayspace,
        segment,
        points,
        fixed_in_world,
        starts,
        params,
    )?
    .fit(progress)
}

/// The start of [`fit_body_from`] (and so of [`fit_body`]): the body's data, the init (the
/// warm `starts` or the scaled-orthographic seeds; for a body fixed in w the rayspace
/// positions), the cheirality depth, the sightings unusable at the start, the recentring and,
/// when [`Params::adapt_smoothness`] is on, the first λrb. [`PreparedBody::fit`] then runs the
/// Levenberg-Marquardt rounds; `prepare_body(..)?.fit(progress)` is `fit_body_from(..)`.
pub fn prepare_body(
    observations: &Observations,
    rayspace: &RaySpace,
    segment: SegmentIdx,
    points: &[PointIdx],
    fixed_in_world: bool,
    starts: &[&RigidBody],
    params: &Params,
) -> Result<PreparedBody, Error> {
    params.validate()?;
    if rayspace.points.len() != observations.points() {
        return Err(Error::InvalidInput {
            problem: format!(
                "the ray space has {} points, the tracks {}",
                rayspace.points.len(),
                observations.points()
            ),
        });
    }
    let data = body_data(observations, points, fixed_in_world)?;
    if data.points.is_empty() {
        return Err(Error::Degenerate {
            reason: format!("segment {segment} has no points"),
        });
    }
    let np = data.points.len();
    let mut point_active: Vec<bool> = (0..np)
        .map(|p| data.point_start[p + 1] - data.point_start[p] >= 2)
        .collect();
    let good = point_active.iter().filter(|a| **a).count();
    let sighting_active = vec![true; data.sightings.len()];
    let mut warm_started = false;
    let (mut param, init_seed) = if fixed_in_world {
        if good == 0 {
            return Err(Error::Degenerate {
                reason: format!("segment {segment}: no point is seen in two frames"),
            });
        }
        let init = init::initialize_fixed(&data, rayspace);
        let mut shape = vec![V3::zeros(); np];
        for p in 0..np {
            match init[p] {
                Some(x) => shape[p] = x,
                None => point_active[p] = false,
            }
        }
        let nf = data.frames.len();
        (
            BodyParam {
                rotations: vec![UnitQuaternion::identity(); nf],
                translations: vec![V3::zeros(); nf],
                shape,
                origin_in_body: V3::zeros(),
            },
            0,
        )
    } else {
        if data.frames.len() < 2 {
            return Err(Error::Degenerate {
                reason: format!(
                    "segment {segment} is seen in {} frame(s): its motion is not determined",
                    data.frames.len()
                ),
            });
        }
        if good < params.min_points {
            return Err(Error::Degenerate {
                reason: format!(
                    "segment {segment} has {good} point(s) seen in two frames or more, needs {}: \
                     the rotation is not determined",
                    params.min_points
                ),
            });
        }
        match init::initialize_from_bodies(&data, starts) {
            Some((param, triangulated))
                if point_active
                    .iter()
                    .zip(&triangulated)
                    .filter(|(a, t)| **a && **t)
                    .count()
                    >= params.min_points =>
            {
                for (a, t) in point_active.iter_mut().zip(triangulated) {
                    *a &= t;
                }
                warm_started = true;
                (param, 0)
            }
            _ => init::initialize_moving(
                &data,
                rayspace,
                params,
                segment,
                &sighting_active,
                &point_active,
            )?,
        }
    };
    let _ = init_seed;
    // Cheirality guard: a point closer to a camera than 5 % of the body's median depth counts
    // as behind it (otherwise a bad sighting can be "explained" by a point at the camera).
    let mut data = data;
    data.min_depth = 0.05 * median_depth(&data, &param);
    let mut pb = BodyProblem {
        data: &data,
        sighting_usable: sighting_active.clone(),
        sighting_active,
        point_active,
        lambda: params.smoothness_weight_init,
        reference_radius: f64::INFINITY,
    };
    // Sightings behind their camera at the start cannot be used: rejected.
    for (k, e) in pb.sighting_errors(&param).iter().enumerate() {
        if e.is_none() {
            pb.sighting_active[k] = false;
            pb.sighting_usable[k] = false;
        }
    }
    if pb.point_active.iter().all(|a| !a) {
        return Err(Error::Degenerate {
            reason: format!("segment {segment}: no usable point after the init"),
        });
    }
    recenter(&pb, &mut param);
    // Not on a warm start: a union started at one side's motion misfits the other side until
    // the first iterations, and rejecting those sightings there made the merge's guard
    // (share of a side's sightings the union rejects) turn down true unions.
    if params.reject_outliers && !warm_started {
        reject_at_start(&mut pb, &param, params);
    }
    if params.adapt_smoothness && !fixed_in_world {
        adapt_lambda(&mut pb, &param, params);
    }
    let rayspace_depth = if fixed_in_world {
        vec![]
    } else {
        rayspace_depths(&data, rayspace)
    };
    Ok(PreparedBody {
        sighting_active: pb.sighting_active,
        sighting_usable: pb.sighting_usable,
        point_active: pb.point_active,
        lambda: pb.lambda,
        data,
        initial: param,
        segment,
        params: params.clone(),
        rayspace_depth,
    })
}

/// Per sighting: the depth, in its camera, of the point's ray-space estimate at that frame
/// (`None` when there is none, or it is not in front of the camera).
fn rayspace_depths(data: &BodyData, rayspace: &RaySpace) -> Vec<Option<f64>> {
    data.sightings
        .iter()
        .map(|s| {
            let pr = rayspace.points.get(data.points[s.point])?;
            let frame = data.frames[s.frame];
            let i = pr
                .estimates
                .binary_search_by_key(&frame, |e| e.frame)
                .ok()?;
            let cam = &data.cams[s.frame];
            let z = (cam.cam_from_w * (pr.estimates[i].p_in_w.coords - cam.center_in_w)).z;
            (z.is_finite() && z > 0.0).then_some(z)
        })
        .collect()
}

/// The fitted and the ray-space median depths of the used sightings that have both (`None`
/// when none has).
fn used_depths(
    pb: &BodyProblem<'_>,
    param: &BodyParam,
    rayspace_depth: &[Option<f64>],
) -> Option<(f64, f64)> {
    let data = pb.data;
    let (mut fit, mut rs) = (vec![], vec![]);
    for (k, s) in data.sightings.iter().enumerate() {
        if !(pb.sighting_active[k] && pb.point_active[s.point]) {
            continue;
        }
        let Some(Some(z_rs)) = rayspace_depth.get(k) else {
            continue;
        };
        let q = param.rotations[s.frame] * param.shape[s.point] + param.translations[s.frame];
        let cam = &data.cams[s.frame];
        fit.push((cam.cam_from_w * (q - cam.center_in_w)).z);
        rs.push(*z_rs);
    }
    if fit.is_empty() {
        return None;
    }
    fit.sort_by(f64::total_cmp);
    rs.sort_by(f64::total_cmp);
    Some((fit[fit.len() / 2], rs[rs.len() / 2]))
}

/// One body's problem set up by [`prepare_body`]: the data (cameras, sightings, the
/// cheirality depth), which sightings and points take part, λrb and the initial state. It
/// evaluates the cost of any state ([`PreparedBody::cost`]) and runs the stage's
/// Levenberg-Marquardt rounds from the initial state or a given one.
#[derive(Debug, Clone)]
pub struct PreparedBody {
    data: BodyData,
    initial: BodyParam,
    sighting_active: Vec<bool>,
    sighting_usable: Vec<bool>,
    point_active: Vec<bool>,
    lambda: f64,
    segment: SegmentIdx,
    params: Params,
    /// Per sighting, the depth of its ray-space estimate (moving bodies; empty for a body
    /// fixed in w), for the scale check.
    rayspace_depth: Vec<Option<f64>>,
}

/// One sighting of a [`PreparedBody`], in its local numbering.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodySighting {
    /// Local frame: an index into [`PreparedBody::frames`].
    pub frame: usize,
    /// Local point: an index into [`PreparedBody::points`].
    pub point: usize,
    /// The pixel.
    pub uv: [f64; 2],
    /// Whether it takes part in the cost (usable at the start and its point used).
    pub used: bool,
}

impl PreparedBody {
    /// The global frames the body is seen in, increasing (the local frames of a state).
    pub fn frames(&self) -> &[FrameIdx] {
        &self.data.frames
    }

    /// The body's points (trajectory-matrix columns), increasing (the local points).
    pub fn points(&self) -> &[PointIdx] {
        &self.data.points
    }

    /// Per local point: used (seen in two frames or more and initialized).
    pub fn point_used(&self) -> &[bool] {
        &self.point_active
    }

    /// Every sighting, sorted by (point, frame).
    pub fn sightings(&self) -> Vec<BodySighting> {
        self.data
            .sightings
            .iter()
            .enumerate()
            .map(|(k, s)| BodySighting {
                frame: s.frame,
                point: s.point,
                uv: s.uv,
                used: self.sighting_active[k] && self.point_active[s.point],
            })
            .collect()
    }

    /// A point nearer a camera than this along its axis counts as behind it, model units
    /// (5 % of the median depth at the init).
    pub fn min_depth(&self) -> f64 {
        self.data.min_depth
    }

    /// Whether the body is fixed in w (identity poses, only the shape is fitted).
    pub fn fixed_in_world(&self) -> bool {
        self.data.fixed_in_world
    }

    /// λrb at the start (after the first adaptation when that is on).
    pub fn smoothness_weight(&self) -> f64 {
        self.lambda
    }

    /// The state the Levenberg-Marquardt starts from.
    pub fn initial(&self) -> &BodyParam {
        &self.initial
    }

    /// The total cost of `state` with the start's sightings, points and λrb:
    /// `Σ ‖e‖² + λrb · smoothness` (no smoothness for a body fixed in w), pixels²; infinite
    /// when a used sighting is behind its camera. Fails when `state` has the wrong sizes.
    pub fn cost(&self, state: &BodyParam) -> Result<f64, Error> {
        self.check_state(state)?;
        let mut pb = self.problem();
        pb.reference_radius = reference_radius(&pb, state, &self.params);
        Ok(pb.cost(state))
    }

    /// Runs the rounds of [`fit_body`] from [`PreparedBody::initial`]: the same result as
    /// [`fit_body_from`] with the same arguments.
    pub fn fit(&self, progress: &dyn Progress) -> Result<RigidBody, Error> {
        self.fit_rounds(self.initial.clone(), progress)
            .map(|(body, _)| body)
    }

    /// Runs the rounds of [`fit_body`] (λrb adaptation, outlier rejection and the
    /// Levenberg-Marquardt per the parameters) from `start` instead of the init, with the
    /// prepared sightings, points, cheirality depth and λrb. The first rotation stays pinned
    /// to `start`'s and the centroid of the used points where `start` has it. Returns the body
    /// and its final state (which holds the smoothness reference point `origin_in_body` the
    /// artifact does not record).
    pub fn fit_from(
        &self,
        start: &BodyParam,
        progress: &dyn Progress,
    ) -> Result<(RigidBody, BodyParam), Error> {
        self.check_state(start)?;
        if !self.problem().cost(start).is_finite() {
            return Err(Error::InvalidInput {
                problem: format!(
                    "segment {}: the start puts a used sighting behind its camera",
                    self.segment
                ),
            });
        }
        self.fit_rounds(start.clone(), progress)
    }

    fn problem(&self) -> BodyProblem<'_> {
        BodyProblem {
            data: &self.data,
            sighting_active: self.sighting_active.clone(),
            sighting_usable: self.sighting_usable.clone(),
            point_active: self.point_active.clone(),
            lambda: self.lambda,
            reference_radius: f64::INFINITY,
        }
    }

    fn check_state(&self, state: &BodyParam) -> Result<(), Error> {
        let (nf, np) = (self.data.frames.len(), self.data.points.len());
        let finite = state
            .rotations
            .iter()
            .all(|q| q.coords.iter().all(|v| v.is_finite()))
            && state
                .translations
                .iter()
                .all(|t| t.iter().all(|v| v.is_finite()))
            && state.shape.iter().all(|x| x.iter().all(|v| v.is_finite()))
            && state.origin_in_body.iter().all(|v| v.is_finite());
        if state.rotations.len() != nf
            || state.translations.len() != nf
            || state.shape.len() != np
            || !finite
        {
            return Err(Error::InvalidInput {
                problem: format!(
                    "segment {}: a state needs {nf} finite poses and {np} finite points, has \
                     {} rotations, {} translations, {} points",
                    self.segment,
                    state.rotations.len(),
                    state.translations.len(),
                    state.shape.len()
                ),
            });
        }
        Ok(())
    }

    fn fit_rounds(
        &self,
        mut param: BodyParam,
        progress: &dyn Progress,
    ) -> Result<(RigidBody, BodyParam), Error> {
        let params = &self.params;
        let segment = self.segment;
        let fixed_in_world = self.data.fixed_in_world;
        let mut pb = self.problem();
        let trace = CostTrace::default();
        let mut iterations = 0u64;
        let mut range_limit = None;
        progress.start(
            &format!("rigid: segment {segment}"),
            params.max_rounds as u64,
        );
        for round in 0..params.max_rounds {
            pb.reference_radius = reference_radius(&pb, &param, params);
            let solver = LevenbergMarquardt::new(params.linear_solver, params.cost_tolerance);
            let start = param.clone();
            let res = Executor::new(pb, solver)
                .configure(|s| s.param(start).max_iters(params.round_iterations))
                .add_observer(trace.clone(), ObserverMode::Always)
                .run()
                .map_err(|e| Error::Numerical {
                    reason: format!("segment {segment}, round {round}: {e}"),
                })?;
            let mut state = res.state;
            iterations += state.get_iter();
            let converged = res.solver.converged();
            let trials = res.solver.trials();
            pb = res.problem.problem.ok_or_else(|| Error::Numerical {
                reason: "the executor lost the problem".into(),
            })?;
            param = state
                .take_best_param()
                .or_else(|| state.take_param())
                .ok_or_else(|| Error::Numerical {
                    reason: "the executor returned no parameters".into(),
                })?;
            let last = trace.0.lock().ok().and_then(|mut t| {
                let last = t.last().copied();
                t.clear();
                last
            });
            progress.advance(1);
            // Outliers first, then λrb on the cleaned reprojection cost (ours: the other order
            // sets λrb from a cost that still holds the outliers just found).
            let mut changed = false;
            let mut outliers_changed = 0;
            if params.reject_outliers {
                outliers_changed = reject(
                    &mut pb,
                    &mut param,
                    params,
                    params.min_points,
                    &mut range_limit,
                    &self.rayspace_depth,
                );
                changed |= outliers_changed > 0;
            }
            let lambda_before = pb.lambda;
            if params.adapt_smoothness && !fixed_in_world {
                changed |= adapt_lambda(&mut pb, &param, params);
            }
            if let Some((it, c)) = last {
                progress.message(&format!(
                    "segment {segment}: round {round}, iteration {it}, cost {c:.4e}, {trials} \
                     damping trials, converged {converged}, {outliers_changed} outlier \
                     decisions changed, λrb {lambda_before:.3e} -> {:.3e}",
                    pb.lambda
                ));
            }
            if !changed && converged {
                break;
            }
        }
        progress.finish();
        // Scale check (ours): a moving body's scale is fixed only by the smoothness prior; on a
        // short arc, or with few points left, it can run off (toward the cameras or to
        // infinity) with every pixel still fitted. Such a body is reported as degenerate
        // instead of being passed on.
        if let Some((z_fit, z_rs)) = used_depths(&pb, &param, &self.rayspace_depth) {
            let ratio = z_fit / z_rs;
            let max = params.max_depth_ratio;
            if !(ratio.is_finite() && ratio <= max && ratio >= 1.0 / max) {
                return Err(Error::Degenerate {
                    reason: format!(
                        "segment {segment}: the fit puts the body at {ratio:.3} × the ray-space \
                         depth (allowed 1/{max} to {max}): its scale is not determined by the \
                         data (a short arc or too few points)"
                    ),
                });
            }
        }
        let body = finish_body(&pb, &param, segment, iterations)?;
        Ok((body, param))
    }
}

/// Assembles the artifact entry from the final state.
fn finish_body(
    pb: &BodyProblem<'_>,
    param: &BodyParam,
    segment: SegmentIdx,
    iterations: u64,
) -> Result<RigidBody, Error> {
    let data = pb.data;
    let parts = pb.cost_parts(param).ok_or_else(|| Error::Numerical {
        reason: format!("segment {segment}: a used sighting ended behind its camera"),
    })?;
    let cost = pb.cost(param);
    let errors = pb.sighting_errors(param);
    let np = data.points.len();
    let mut point_rms_px = vec![0.0; np];
    let mut rejected_sightings = vec![];
    for pt in 0..np {
        let range = data.point_start[pt]..data.point_start[pt + 1];
        let use_all = !pb.point_active[pt];
        let (mut s, mut n) = (0.0, 0usize);
        for k in range {
            if !pb.sighting_active[k] && pb.point_active[pt] {
                let sg = &data.sightings[k];
                rejected_sightings.push((data.frames[sg.frame], data.points[pt]));
            }
            if (use_all || pb.sighting_active[k])
                && let Some(e) = errors[k]
            {
                s += e * e;
                n += 1;
            }
        }
        point_rms_px[pt] = if n > 0 {
            (s / n as f64).sqrt()
        } else {
            f64::NAN
        };
    }
    rejected_sightings.sort_unstable();
    let w_from_body: Vec<Iso3> = (0..data.frames.len())
        .map(|f| {
            if data.fixed_in_world {
                Iso3::identity()
            } else {
                Iso3::from_parts(
                    Translation3::from(param.translations[f]),
                    param.rotations[f],
                )
            }
        })
        .collect();
    let reprojection_rms_px = if parts.sightings > 0 {
        (parts.reprojection / parts.sightings as f64).sqrt()
    } else {
        f64::NAN
    };
    Ok(RigidBody {
        segment,
        frames: data.frames.clone(),
        w_from_body,
        points: data.points.clone(),
        shape_in_body: param.shape.iter().map(|x| P3::from(*x)).collect(),
        inlier: pb.point_active.clone(),
        point_rms_px,
        cost,
        reprojection_rms_px,
        smoothness_weight: if data.fixed_in_world { 0.0 } else { pb.lambda },
        iterations,
        rejected_sightings,
        residual_count: pb.residual_count(),
    })
}

#[cfg(test)]
mod tests;

#[cfg(test)]
mod prepared_tests {
    use super::*;

    fn small_params() -> Params {
        Params {
            init_seeds: 200,
            ..Params::default()
        }
    }

    /// `prepare_body` + `fit` is `fit_body` (adaptation and outlier rounds on), and the cost
    /// of the final state is the cost the body reports.
    #[test]
    fn prepared_fit_is_fit_body() {
        let (obs, rs, seg) = testing::cube_scene(12, 0.02, 0.5);
        let points = seg.members(0);
        let params = small_params();
        let pre = prepare_body(&obs, &rs, 0, &points, false, &[], &params).unwrap();
        assert_eq!(pre.points(), &points[..]);
        assert_eq!(pre.frames().len(), 12);
        assert!(pre.min_depth() > 0.0 && !pre.fixed_in_world());
        let body = pre.fit(&asfm_types::NoProgress).unwrap();
        let direct = fit_body(
            &obs,
            &rs,
            0,
            &points,
            false,
            &params,
            &asfm_types::NoProgress,
        )
        .unwrap();
        // bit-exact, NaN RMS of a point without sightings included
        assert_eq!(format!("{body:?}"), format!("{direct:?}"));
        let fixed = Params {
            adapt_smoothness: false,
            reject_outliers: false,
            ..params
        };
        let pre = prepare_body(&obs, &rs, 0, &points, false, &[], &fixed).unwrap();
        assert_eq!(pre.smoothness_weight(), fixed.smoothness_weight_init);
        let (body, state) = pre
            .fit_from(pre.initial(), &asfm_types::NoProgress)
            .unwrap();
        let cost = pre.cost(&state).unwrap();
        assert!(
            (cost - body.cost).abs() <= 1e-12 * body.cost,
            "{cost} vs {}",
            body.cost
        );
        assert!(pre.cost(pre.initial()).unwrap() > body.cost);
        let used = pre.sightings().iter().filter(|s| s.used).count();
        assert_eq!(2 * used + 6 * 11, body.residual_count);
    }

    /// A body whose fitted scale runs off (here: a start scaled ×10 about the cameras, which
    /// leaves every pixel unchanged, and one LM iteration) is reported as degenerate, not
    /// passed on; the same start within the allowed depth ratio is an ordinary result.
    #[test]
    fn a_body_at_the_wrong_scale_is_degenerate() {
        let (obs, rs, seg) = testing::cube_scene(12, 0.02, 0.5);
        let points = seg.members(0);
        let params = Params {
            adapt_smoothness: false,
            reject_outliers: false,
            round_iterations: 1,
            max_rounds: 1,
            ..small_params()
        };
        let pre = prepare_body(&obs, &rs, 0, &points, false, &[], &params).unwrap();
        let cams = obs.cameras.as_ref().unwrap();
        let scaled = |s: f64| {
            let mut st = pre.initial().clone();
            for (t, &f) in st.translations.iter_mut().zip(pre.frames()) {
                let c = cams[f].center_in_w().coords;
                *t = c + s * (*t - c);
            }
            for x in &mut st.shape {
                *x *= s;
            }
            st.origin_in_body *= s;
            st
        };
        match pre.fit_from(&scaled(10.0), &asfm_types::NoProgress) {
            Err(Error::Degenerate { reason }) => {
                assert!(reason.contains("ray-space depth"), "{reason}")
            }
            other => panic!("expected a degenerate body, got {other:?}"),
        }
        assert!(pre.fit_from(&scaled(1.5), &asfm_types::NoProgress).is_ok());
    }

    /// From a start other than the init (the init with the shape scaled about its centroid,
    /// which no longer fits the pixels), the LM comes back to the same minimum.
    #[test]
    fn fit_from_another_start_reaches_the_same_minimum() {
        let (obs, rs, seg) = testing::cube_scene(12, 0.02, 0.5);
        let points = seg.members(0);
        let params = Params {
            adapt_smoothness: false,
            reject_outliers: false,
            round_iterations: 500,
            ..small_params()
        };
        let pre = prepare_body(&obs, &rs, 0, &points, false, &[], &params).unwrap();
        let (from_init, _) = pre
            .fit_from(pre.initial(), &asfm_types::NoProgress)
            .unwrap();
        let mut start = pre.initial().clone();
        for x in &mut start.shape {
            *x *= 0.9;
        }
        let c0 = pre.cost(&start).unwrap();
        assert!(c0 > pre.cost(pre.initial()).unwrap());
        let (body, _) = pre.fit_from(&start, &asfm_types::NoProgress).unwrap();
        let rel = (body.cost - from_init.cost).abs() / from_init.cost;
        assert!(rel < 1e-6, "{} vs {}", body.cost, from_init.cost);
        let mut short = start.clone();
        short.shape.pop();
        assert!(matches!(pre.cost(&short), Err(Error::InvalidInput { .. })));
        assert!(pre.fit_from(&short, &asfm_types::NoProgress).is_err());
    }
}
