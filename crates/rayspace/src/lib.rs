//! # asfm-rayspace: epipolar scores, stationary points, triangulation, ray-space smoothing
//!
//! **Takes** the [`asfm_types::Observations`] with known cameras (the inspector's route) and
//! **gives** an [`asfm_types::RaySpace`]: for every point (column of the trajectory matrix)
//! its epipolar score, whether it is stationary in w (on the main body), the triangulated
//! position of a stationary point, and one 3D estimate per sighting.
//!
//! **Implements** seed 001 "Ray space optimization" (after Yücer et al.), eqs. 1-4:
//! - eq. 1, rays: every sighting `x_ip` of point p in frame i is the ray
//!   `S_ip = C_i + μ_ip D_ip` with `C_i` the camera center and `D_ip` the unit ray of the
//!   pixel ([`asfm_types::Camera::ray_in_w`]);
//! - the epipolar score: the mean pixel distance of each sighting from the epipolar line of
//!   the point's previous sighting ([`epipolar`]; the line comes from the two known cameras,
//!   with pure rotation and tiny baselines handled explicitly); a point whose score is below
//!   γs ([`Params::gamma_s_px`]) is stationary;
//! - eqs. 3-4, a stationary point: the linear least-squares triangulation over the frames in
//!   which it is seen, in closed form through the 3 × 3 reduced normal equations
//!   `Σ (I − D Dᵀ) S = Σ (I − D Dᵀ) C` ([`triangulate`]);
//! - eq. 2, a moving point: `min Σ ω_ip ‖S_ip − S_{i+1,p}‖²` over consecutive sightings, one
//!   tridiagonal linear system in the depths per point, solved by the Thomas algorithm
//!   ([`smooth`]).
//!
//! **Our choices** (the seed is silent; all are [`Params`], see `docs/method/rayspace.md`):
//! - the stationarity test ([`StationaryTest`]): the seed's rule (epipolar score below γs)
//!   **and**, by default, a χ² test of the static triangulation's reprojection residuals at the
//!   expected noise σ ([`Params::noise_px`], [`Params::reprojection_z`]). At the default
//!   σ = 0.5 px a moving point shifts only ≈ 0.3 px per frame across its epipolar line
//!   (median), so the mean consecutive-frame distance of moving and fixed points overlap
//!   (precision 0.31 on the NMC at full recall), while the residual of one fixed point over the
//!   whole track separates them far better (precision 0.90, recall 0.998); the seed itself
//!   warns that "a simple threshold may not be capable of segmenting points that are
//!   stationary" under noise;
//! - γs = 1.5 px = 3σ for the default σ = 0.5 px (the largest score of a main-body point on
//!   the default scenes is 0.9 px on the NMC and 1.3 px on the fly-by); scale γs and σ
//!   together for other noise;
//! - a point is stationary only when its triangulation is well conditioned and in front of
//!   every camera that saw it (a depth μ ≤ 0 sets [`asfm_types::PointRays::behind_camera`]);
//! - ω from the epipolar distance d of the link: `ω = 1 / (1 + (d / d_ω)²)` with
//!   d_ω = [`Params::weight_scale_px`], divided by the number of frames the link spans (a gap
//!   of g frames lets the point move g times as far, like a random walk's variance);
//! - the gauge of eq. 2: eq. 2 alone is nearly singular (a uniform scaling of the depths
//!   costs only ~ω θ² for consecutive rays θ apart, and nothing for parallel rays), so the
//!   depths are pulled toward a prior with the weight λ = [`Params::depth_prior_weight`]:
//!   the depth of the point's own static triangulation along each ray, or the median depth of
//!   the stationary points in that frame (the "scene depth") when that triangulation is
//!   degenerate or behind a camera ([`DepthPrior`]).
//!
//! **Limits** (measured on the default sim scenes, see `docs/method/rayspace.md`): at
//! σ = 0.5 px the stationary precision is 0.90 (NMC) and 0.71 (fly-by) at recall ≥ 0.998, since
//! a few per cent of the moving points (the arm's base yaws, so its points move nearly along
//! their epipolar lines; points near a hinge barely move) look fixed at that noise; precision
//! ≥ 0.99 holds up to σ ≈ 0.1 px (with γs and σ scaled). Moving-point paths are 2.6-4.5×
//! worse on the fly-by than on the NMC, for every part: the seed's warning that ray-space paths
//! are poor when the camera turns less than the parts holds.
//!
//! **Determinism.** Points are processed in parallel (rayon) and collected in column order; the
//! per-frame scene depths are medians (order-free). The output is identical for any thread
//! count.
//!
//! ```
//! use asfm_rayspace::{run, Input, Params};
//! let sim = asfm_sim::Params { frames: 20, points: 300, ..asfm_sim::Params::default() };
//! let scene = asfm_sim::run(&asfm_sim::Input::default(), &sim, &asfm_types::NoProgress).unwrap();
//! let input = Input { observations: &scene.observations };
//! let rays = run(&input, &Params::default(), &asfm_types::NoProgress).unwrap();
//! assert_eq!(rays.points.len(), 300);
//! let m = asfm_rayspace::stage_metrics(&rays, &scene.truth);
//! // Nearly every main-body point is found stationary and placed within 0.01 units.
//! assert!(m.stationary_recall.unwrap() > 0.9);
//! assert!(m.static_point_error_median.unwrap() < 0.01);
//! ```
#![deny(missing_docs)]

pub mod epipolar;
pub mod metrics;
pub mod motion;
pub mod neighbours;
pub mod smooth;
pub mod triangulate;

pub use metrics::{RaySpaceMetrics, stage_metrics};

use asfm_types::geom::{P3, V3};
use asfm_types::{
    Artifact, Camera, Observations, PointRays, Progress, RaySpace, RayStatus, Sighting3,
    ValidationError,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use triangulate::Triangulation;

/// Bump when the output changes for the same input and params.
pub const STAGE_VERSION: u32 = 2;

/// The artifacts rayspace reads.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    /// The tracks and the known cameras (required).
    pub observations: &'a Observations,
}

/// Which depth the smoothing of a moving point is pulled toward (the gauge of eq. 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DepthPrior {
    /// The depth of the point's own static triangulation along each ray, when it is well
    /// conditioned and in front of every camera; otherwise the scene depth. Default.
    #[default]
    StaticTriangulation,
    /// Always the median depth of the stationary points in the sighting's frame.
    SceneDepth,
}

/// How a point is declared stationary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum StationaryTest {
    /// Seed 001 as written: the epipolar score is below γs.
    Epipolar,
    /// The epipolar score is below γs **and** the static triangulation passes a χ² test of its
    /// reprojection residuals at the expected noise (see [`Params::noise_px`]). Default: at
    /// σ = 0.5 px the epipolar score of a slowly moving point (≈ 0.3 px per frame) drowns in
    /// the noise, while the residual of one fixed point over the whole track does not.
    EpipolarAndReprojection,
    /// Both tests above **and** a likelihood-ratio test against a smooth motion: the point
    /// is refitted (linearized about its triangulation) as `S(t) = S + Σ_j c_j P_j(t)` with
    /// Legendre polynomials `P_1 … P_d` over its visible time span (`motion_degree` = d), and
    /// it is stationary only when the drop in `Σ ‖r‖² / σ²` stays below `χ²_{1−α}(3d)`.
    /// Default: the omnibus χ² test spreads its power over 2n − 3 directions, while a part's
    /// point moves along a smooth path that a few coefficients capture, so the same false
    /// alarm rate detects motions about three times smaller (see docs/method/rayspace.md).
    #[default]
    EpipolarReprojectionAndMotion,
}

/// Parameters of the rayspace stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// γs: a point is stationary only when its epipolar score (mean distance of each sighting
    /// from the previous sighting's epipolar line) is below this, pixels, > 0. Default 1.5
    /// (3σ for the default σ = 0.5 px: the largest score of a main-body point on the default
    /// NMC and fly-by is 0.9 and 1.3 px). Scale it with σ.
    pub gamma_s_px: f64,
    /// The stationarity test. Default `epipolar_and_reprojection`.
    pub stationary_test: StationaryTest,
    /// σ: the pixel noise (per coordinate) the reprojection test expects, pixels, > 0.
    /// Default 0.5 (the sim default).
    pub noise_px: f64,
    /// z: the one-sided normal quantile of the χ² test on the reprojection residuals
    /// (Wilson–Hilferty): a fixed point passes when `Σ ‖r‖² / σ² < χ²_{1−α}(2n − 3)`, with
    /// n sightings. Unitless, > 0. Default 3.09 (α = 0.001: one main-body point in a
    /// thousand is rejected).
    pub reprojection_z: f64,
    /// d_ω: the epipolar distance at which the smoothing weight ω = 1 / (1 + (d / d_ω)²) of a
    /// link halves, pixels, > 0. Default 1 (2σ at the default σ = 0.5 px: a link that moves
    /// less than the noise counts as still). On the default scenes 0.5-32 px change the
    /// moving-point error by under 25 %, with no value best on both routes; smaller values
    /// hold a momentarily still point closer to its static location.
    pub weight_scale_px: f64,
    /// The depth prior of moving points. Default `static_triangulation`.
    pub depth_prior: DepthPrior,
    /// d: the degree of the polynomial motion the likelihood-ratio test of
    /// `epipolar_reprojection_and_motion` fits (3d extra unknowns), 1 ..= 8. Default 3.
    pub motion_degree: usize,
    /// Whether a point that passes the stationarity test is also checked against its
    /// neighbours (see [`neighbours`]): it is moving when most of the neighbours that move
    /// rigidly with it are moving. Default true.
    pub neighbour_check: bool,
    /// k: how many nearest image neighbours the neighbour check looks at, ≥ 1. Default 8.
    pub neighbours: usize,
    /// τ / σ: a neighbour moves rigidly with the point when the RMS change of their image
    /// offset is below τ = this × `noise_px` (two fixed points alone give 2σ), > 0. Default 3.
    pub neighbour_comoving_sigmas: f64,
    /// The fewest frames a neighbour must share with the point to count, ≥ 2. Default 5.
    pub neighbour_min_common_frames: usize,
    /// λ: the weight of the depth prior against the links of eq. 2 (whose ω ≤ 1), unitless,
    /// must be positive (it fixes the gauge). Default 10⁻⁴: on the default scenes the
    /// moving-point error grows monotonically with λ from 10⁻⁴ (within 3 % of 10⁻⁷) to 1, so
    /// λ only needs to keep degenerate (parallel-ray) systems well posed.
    pub depth_prior_weight: f64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            gamma_s_px: 1.5,
            stationary_test: StationaryTest::EpipolarReprojectionAndMotion,
            noise_px: 0.5,
            reprojection_z: 3.09,
            weight_scale_px: 1.0,
            depth_prior: DepthPrior::StaticTriangulation,
            motion_degree: 2,
            neighbour_check: true,
            neighbours: 8,
            neighbour_comoving_sigmas: 3.0,
            neighbour_min_common_frames: 5,
            depth_prior_weight: 1e-4,
        }
    }
}

impl Params {
    /// Checks every field; the error names the bad one.
    pub fn validate(&self) -> Result<(), Error> {
        let positive = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::InvalidParam {
                    field: field.into(),
                    problem: format!("must be a finite number > 0, is {v}"),
                })
            }
        };
        positive("gamma_s_px", self.gamma_s_px)?;
        positive("noise_px", self.noise_px)?;
        positive("reprojection_z", self.reprojection_z)?;
        positive("weight_scale_px", self.weight_scale_px)?;
        positive("depth_prior_weight", self.depth_prior_weight)?;
        positive("neighbour_comoving_sigmas", self.neighbour_comoving_sigmas)?;
        if self.neighbours == 0 {
            return Err(Error::InvalidParam {
                field: "neighbours".into(),
                problem: "must be at least 1".into(),
            });
        }
        if self.neighbour_min_common_frames < 2 {
            return Err(Error::InvalidParam {
                field: "neighbour_min_common_frames".into(),
                problem: format!(
                    "must be at least 2, is {}",
                    self.neighbour_min_common_frames
                ),
            });
        }
        if !(1..=8).contains(&self.motion_degree) {
            return Err(Error::InvalidParam {
                field: "motion_degree".into(),
                problem: format!("must be 1 ..= 8, is {}", self.motion_degree),
            });
        }
        Ok(())
    }
}

/// Errors of the rayspace stage.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter is out of range.
    #[error("rayspace: invalid parameter `{field}`: {problem}")]
    InvalidParam {
        /// The field name.
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// The observations have no cameras: ray space needs the known route.
    #[error(
        "rayspace: the observations have no cameras (affine tracks); rayspace needs the known camera route"
    )]
    NoCameras,
    /// The observations are inconsistent (sizes, non-finite numbers).
    #[error("rayspace: invalid observations: {0}")]
    InvalidInput(#[from] ValidationError),
    /// A linear solve failed although its input was valid.
    #[error("rayspace: point {point}: numerical failure: {problem}")]
    Numerical {
        /// The point (column).
        point: usize,
        /// What failed.
        problem: String,
    },
}

/// What the first (per point) pass learns about a point seen at least twice.
struct Scored {
    /// Frames of the sightings, increasing.
    frames: Vec<usize>,
    /// The rays `(C_k, D_k)` of the sightings.
    rays: Vec<(P3, V3)>,
    /// Epipolar distance of sighting k + 1 from the line of sighting k, pixels (length n − 1).
    link_px: Vec<f64>,
    /// The mean of `link_px`.
    score_px: f64,
    /// The static triangulation.
    triangulation: Triangulation,
    /// Score below γs and a triangulation in front of every camera.
    stationary: bool,
}

/// The χ² quantile `χ²_{1−α}(dof)` by the Wilson–Hilferty cube-root approximation, with `z`
/// the one-sided normal quantile of α (at z = 3.09 3 % above the tables for dof = 1, 0.6 % for dof = 10, 0.1 % for dof = 50).
pub fn chi2_quantile(dof: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * dof);
    dof * (1.0 - a + z * a.sqrt()).powi(3).max(0.0)
}

/// Whether a triangulated point's reprojection residuals are those of a fixed point seen with
/// noise σ: `Σ ‖r_k‖² / σ² < χ²_{1−α}(2n − 3)` (2n residuals, 3 unknowns). A sighting that
/// reprojects behind its camera fails.
fn reprojection_passes(
    p_in_w: &P3,
    frames: &[usize],
    uvs: &[[f64; 2]],
    cams: &[Camera],
    params: &Params,
) -> bool {
    let mut sum_sq = 0.0;
    for (&f, uv) in frames.iter().zip(uvs) {
        let Some(q) = cams[f].project(p_in_w) else {
            return false;
        };
        sum_sq += (q[0] - uv[0]).powi(2) + (q[1] - uv[1]).powi(2);
    }
    let dof = (2 * frames.len() - 3) as f64;
    sum_sq / (params.noise_px * params.noise_px) < chi2_quantile(dof, params.reprojection_z)
}

fn score_point(obs: &Observations, cams: &[Camera], p: usize, params: &Params) -> Option<Scored> {
    let tracks = &obs.tracks;
    let mut frames = Vec::new();
    let mut uvs = Vec::new();
    for f in 0..tracks.frames() {
        if let Some(uv) = tracks.get(f, p) {
            frames.push(f);
            uvs.push(uv);
        }
    }
    if frames.len() < 2 {
        return None;
    }
    let rays: Vec<(P3, V3)> = frames
        .iter()
        .zip(&uvs)
        .map(|(&f, &uv)| (cams[f].center_in_w(), cams[f].ray_in_w(uv)))
        .collect();
    let link_px: Vec<f64> = (0..frames.len() - 1)
        .map(|k| {
            epipolar::epipolar_distance_px(
                &cams[frames[k]],
                &rays[k].1,
                &cams[frames[k + 1]],
                uvs[k + 1],
            )
        })
        .collect();
    let score_px = link_px.iter().sum::<f64>() / link_px.len() as f64;
    let triangulation = triangulate::triangulate(&rays);
    let stationary = match triangulation {
        Triangulation::Point { p_in_w, min_depth } if min_depth > 0.0 => {
            score_px < params.gamma_s_px
                && match params.stationary_test {
                    StationaryTest::Epipolar => true,
                    StationaryTest::EpipolarAndReprojection => {
                        reprojection_passes(&p_in_w, &frames, &uvs, cams, params)
                    }
                    StationaryTest::EpipolarReprojectionAndMotion => {
                        reprojection_passes(&p_in_w, &frames, &uvs, cams, params)
                            && motion::no_motion_detected(
                                &p_in_w,
                                &frames,
                                &uvs,
                                cams,
                                &obs.times_s,
                                params.motion_degree,
                                params.noise_px,
                                params.reprojection_z,
                            )
                    }
                }
        }
        _ => false,
    };
    Some(Scored {
        frames,
        rays,
        link_px,
        score_px,
        triangulation,
        stationary,
    })
}

/// The median of a list (NaN-free input); `None` when empty.
pub(crate) fn median(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_unstable_by(f64::total_cmp);
    let n = values.len();
    Some(if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    })
}

/// The median depth of the stationary points in every frame (the scene depth), falling back
/// to the median over all frames, then to the median depth of any triangulation in front of its
/// cameras, then to 1 unit.
fn scene_depths(frames: usize, scored: &[Option<Scored>]) -> Vec<f64> {
    let mut per_frame: Vec<Vec<f64>> = vec![Vec::new(); frames];
    let mut any_in_front = Vec::new();
    for s in scored.iter().flatten() {
        let Triangulation::Point { p_in_w, min_depth } = s.triangulation else {
            continue;
        };
        if min_depth <= 0.0 {
            continue;
        }
        for (&f, (c, d)) in s.frames.iter().zip(&s.rays) {
            let depth = d.dot(&(p_in_w - c));
            if s.stationary {
                per_frame[f].push(depth);
            }
            any_in_front.push(depth);
        }
    }
    let mut all: Vec<f64> = per_frame.iter().flatten().copied().collect();
    let fallback = median(&mut all)
        .or_else(|| median(&mut any_in_front))
        .unwrap_or(1.0);
    per_frame
        .iter_mut()
        .map(|v| median(v).unwrap_or(fallback))
        .collect()
}

fn smooth_point(
    p: usize,
    s: &Scored,
    scene_depth: &[f64],
    params: &Params,
) -> Result<PointRays, Error> {
    let behind_static =
        matches!(s.triangulation, Triangulation::Point { min_depth, .. } if min_depth <= 0.0);
    if s.stationary {
        let Triangulation::Point { p_in_w, .. } = s.triangulation else {
            return Err(Error::Numerical {
                point: p,
                problem: "a stationary point without a triangulation".into(),
            });
        };
        return Ok(PointRays {
            status: RayStatus::Ok,
            epipolar_score_px: Some(s.score_px),
            stationary: true,
            static_position: Some(p_in_w),
            estimates: s
                .frames
                .iter()
                .map(|&frame| Sighting3 { frame, p_in_w })
                .collect(),
            behind_camera: false,
        });
    }
    let prior: Vec<f64> = match (params.depth_prior, s.triangulation) {
        (DepthPrior::StaticTriangulation, Triangulation::Point { p_in_w, min_depth })
            if min_depth > 0.0 =>
        {
            s.rays.iter().map(|(c, d)| d.dot(&(p_in_w - c))).collect()
        }
        _ => s.frames.iter().map(|&f| scene_depth[f]).collect(),
    };
    let weights: Vec<f64> = s
        .link_px
        .iter()
        .enumerate()
        .map(|(k, d)| {
            let gap = (s.frames[k + 1] - s.frames[k]) as f64;
            1.0 / (1.0 + (d / params.weight_scale_px).powi(2)) / gap
        })
        .collect();
    let mut depths = smooth::smooth_depths(&s.rays, &weights, &prior, params.depth_prior_weight)
        .map_err(|e| Error::Numerical {
            point: p,
            problem: format!("zero pivot in row {} of the tridiagonal solve", e.row),
        })?;
    let mut behind_camera = behind_static;
    for (k, m) in depths.iter_mut().enumerate() {
        if !m.is_finite() {
            return Err(Error::Numerical {
                point: p,
                problem: format!("non-finite depth at sighting {k}"),
            });
        }
        if *m <= 0.0 {
            *m = scene_depth[s.frames[k]];
            behind_camera = true;
        }
    }
    Ok(PointRays {
        status: RayStatus::Ok,
        epipolar_score_px: Some(s.score_px),
        stationary: false,
        static_position: None,
        estimates: s
            .frames
            .iter()
            .zip(&s.rays)
            .zip(&depths)
            .map(|((&frame, (c, d)), m)| Sighting3 {
                frame,
                p_in_w: c + d * *m,
            })
            .collect(),
        behind_camera,
    })
}

fn too_few() -> PointRays {
    PointRays {
        status: RayStatus::TooFewSightings,
        epipolar_score_px: None,
        stationary: false,
        static_position: None,
        estimates: Vec::new(),
        behind_camera: false,
    }
}

/// Runs the rayspace stage: scores, classifies, triangulates and smooths every point.
pub fn run(input: &Input<'_>, params: &Params, progress: &dyn Progress) -> Result<RaySpace, Error> {
    params.validate()?;
    let obs = input.observations;
    obs.validate()?;
    let cams = obs.cameras.as_deref().ok_or(Error::NoCameras)?;
    let npts = obs.points();

    progress.start("rayspace: epipolar scores and triangulation", npts as u64);
    let mut scored: Vec<Option<Scored>> = (0..npts)
        .into_par_iter()
        .map(|p| {
            let s = score_point(obs, cams, p, params);
            progress.advance(1);
            s
        })
        .collect();
    progress.finish();

    if params.neighbour_check {
        let stationary: Vec<bool> = scored
            .iter()
            .map(|s| s.as_ref().is_some_and(|s| s.stationary))
            .collect();
        let moves = neighbours::moves_with_neighbours(
            &obs.tracks,
            &stationary,
            params.neighbours,
            params.neighbour_min_common_frames,
            params.neighbour_comoving_sigmas * params.noise_px,
        );
        for (s, moves) in scored.iter_mut().zip(moves) {
            if let Some(s) = s.as_mut().filter(|_| moves) {
                s.stationary = false;
            }
        }
    }

    let scene_depth = scene_depths(obs.frames(), &scored);

    progress.start("rayspace: ray-space smoothing", npts as u64);
    let points: Result<Vec<PointRays>, Error> = scored
        .par_iter()
        .enumerate()
        .map(|(p, s)| {
            let r = match s {
                None => Ok(too_few()),
                Some(s) => smooth_point(p, s, &scene_depth, params),
            };
            progress.advance(1);
            r
        })
        .collect();
    progress.finish();
    Ok(RaySpace {
        points: points?,
        gamma_s_px: params.gamma_s_px,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use asfm_types::geom::{Iso3, Rot3};
    use asfm_types::{Intrinsics, NoProgress, TrajectoryMatrix};

    fn intr() -> Intrinsics {
        Intrinsics {
            fx: 1000.0,
            fy: 1000.0,
            cx: 500.0,
            cy: 500.0,
            width: 1000,
            height: 1000,
        }
    }

    /// A camera at `center` whose +z looks along `forward`.
    fn camera(center: P3, forward: V3) -> Camera {
        let z = forward.normalize();
        let up = if z.z.abs() < 0.9 { V3::z() } else { V3::x() };
        let x = up.cross(&z).normalize();
        let y = z.cross(&x);
        let rot = nalgebra::Rotation3::from_basis_unchecked(&[x, y, z]);
        Camera {
            time_s: 0.0,
            w_from_cam: Iso3::from_parts(center.coords.into(), Rot3::from_rotation_matrix(&rot)),
            intrinsics: intr(),
            sun_in_w: None,
        }
    }

    /// Observations of `cams` with the pixels given per point (`None` = not seen).
    fn observations(cams: Vec<Camera>, pixels: Vec<Vec<Option<[f64; 2]>>>) -> Observations {
        let frames = cams.len();
        let mut tracks = TrajectoryMatrix::new(frames, pixels.len());
        for (p, col) in pixels.iter().enumerate() {
            for (f, uv) in col.iter().enumerate() {
                if let Some(uv) = uv {
                    tracks.set(f, p, *uv);
                }
            }
        }
        Observations {
            times_s: (0..frames).map(|f| f as f64).collect(),
            cameras: Some(cams),
            point_ids: (0..pixels.len() as u64).collect(),
            tracks,
            source: "test".into(),
        }
    }

    fn orbit(n: usize, radius: f64, arc: f64) -> Vec<Camera> {
        (0..n)
            .map(|i| {
                let a = arc * i as f64 / (n.max(2) - 1) as f64;
                let c = P3::new(-radius * a.cos(), radius * a.sin(), 0.5);
                camera(c, P3::origin() - c)
            })
            .collect()
    }

    fn run_default(obs: &Observations) -> RaySpace {
        run(
            &Input { observations: obs },
            &Params::default(),
            &NoProgress,
        )
        .unwrap()
    }

    #[test]
    fn a_fixed_point_in_two_views_is_stationary_and_exact() {
        let cams = orbit(2, 20.0, 0.4);
        let p = P3::new(0.5, -1.0, 1.5);
        let px = cams.iter().map(|c| c.project(&p)).collect();
        let rs = run_default(&observations(cams, vec![px]));
        let r = &rs.points[0];
        assert_eq!(r.status, RayStatus::Ok);
        assert!(r.stationary, "score {:?}", r.epipolar_score_px);
        let err = (r.static_position.unwrap() - p).norm();
        assert!(err < 1e-10, "two-view error {err}");
        assert_eq!(r.estimates.len(), 2);
    }

    #[test]
    fn fixed_and_moving_points_in_many_views() {
        let cams = orbit(40, 25.0, 1.5);
        let fixed = P3::new(1.0, 0.5, -0.5);
        // A point on a 2-unit arm turning about z by 1.2 rad over the route: moving.
        let moving: Vec<P3> = (0..40)
            .map(|i| {
                let t = 1.2 * i as f64 / 39.0;
                P3::new(2.0 * t.cos(), 2.0 * t.sin(), 1.0 + 0.5 * t)
            })
            .collect();
        let px_fixed = cams.iter().map(|c| c.project(&fixed)).collect();
        let px_moving = cams
            .iter()
            .zip(&moving)
            .map(|(c, p)| c.project(p))
            .collect();
        let rs = run_default(&observations(cams, vec![px_fixed, px_moving]));
        assert!(rs.points[0].stationary);
        assert!((rs.points[0].static_position.unwrap() - fixed).norm() < 1e-9);
        let m = &rs.points[1];
        assert!(
            !m.stationary,
            "moving point flagged, score {:?}",
            m.epipolar_score_px
        );
        assert_eq!(m.estimates.len(), 40);
        // Every estimate lies on its ray (S = C + μ D): it reprojects onto its own pixel.
        let obs_cams = orbit(40, 25.0, 1.5);
        for (e, p) in m.estimates.iter().zip(&moving) {
            let uv_est = obs_cams[e.frame].project(&e.p_in_w).unwrap();
            let uv_true = obs_cams[e.frame].project(p).unwrap();
            let d = (uv_est[0] - uv_true[0]).hypot(uv_est[1] - uv_true[1]);
            assert!(d < 1e-6, "estimate off its ray by {d} px");
        }
        let mean_err = m
            .estimates
            .iter()
            .zip(&moving)
            .map(|(e, p)| (e.p_in_w - p).norm())
            .sum::<f64>()
            / 40.0;
        assert!(mean_err < 0.5, "mean path error {mean_err} on a 2-unit arm");
    }

    #[test]
    fn a_momentarily_still_point_sits_at_its_static_location() {
        // Moves on a rising arc for 20 frames (≈ 3 px per frame), stays still for 20 frames,
        // moves again for 20.
        let n = 60;
        let cams = orbit(n, 25.0, 2.0);
        let path: Vec<P3> = (0..n)
            .map(|i| {
                let t = 1.5 * (i.min(20) + i.saturating_sub(40)) as f64 / 40.0;
                P3::new(2.0 * t.cos(), 2.0 * t.sin(), 1.0 + t)
            })
            .collect();
        let px = cams.iter().zip(&path).map(|(c, p)| c.project(p)).collect();
        let obs = observations(cams, vec![px]);
        let still_error = |weight_scale_px: f64| {
            let params = Params {
                weight_scale_px,
                ..Params::default()
            };
            let rs = run(&Input { observations: &obs }, &params, &NoProgress).unwrap();
            assert!(!rs.points[0].stationary);
            let e = &rs.points[0].estimates;
            (22..38)
                .map(|f| (e[f].p_in_w - path[f]).norm())
                .sum::<f64>()
                / 16.0
        };
        let sharp = still_error(0.5);
        let default = still_error(Params::default().weight_scale_px);
        let flat = still_error(1e6);
        // ω is what holds it: near-uniform weights let the still stretch drift.
        assert!(
            sharp < 0.05,
            "still stretch off by {sharp} units with d_ω = 0.5 px"
        );
        assert!(
            default < 0.1,
            "still stretch off by {default} units with the default d_ω"
        );
        assert!(
            sharp < 0.5 * flat,
            "d_ω = 0.5 px: {sharp}, uniform ω: {flat}"
        );
    }

    #[test]
    fn parallel_rays_are_never_stationary_and_stay_finite() {
        // Cameras translate along x, all looking along +y; the point sits at the image center
        // of every camera: the rays are parallel (a point at infinity).
        let cams: Vec<Camera> = (0..5)
            .map(|i| camera(P3::new(i as f64, 0.0, 0.0), V3::y()))
            .collect();
        let px = vec![Some([500.0, 500.0]); 5];
        let rs = run_default(&observations(cams, vec![px]));
        let r = &rs.points[0];
        assert_eq!(r.status, RayStatus::Ok);
        assert!(!r.stationary);
        assert!(r.static_position.is_none());
        assert_eq!(r.estimates.len(), 5);
        assert!(
            r.estimates
                .iter()
                .all(|e| e.p_in_w.coords.iter().all(|x| x.is_finite()))
        );
    }

    #[test]
    fn a_point_behind_a_camera_is_flagged_not_stationary() {
        // Camera 0 looks at the origin; camera 1 looks away from it, and its sighting is the
        // ray whose backward extension passes through the origin (μ < 0).
        let c1 = P3::new(10.0, 1.0, 0.0);
        let away = c1.coords.normalize();
        let cams = vec![camera(P3::new(-10.0, 0.0, 0.0), V3::x()), camera(c1, away)];
        let uv0 = cams[0].project(&P3::origin());
        let uv1 = cams[1].project(&(c1 + away * 5.0));
        let rs = run_default(&observations(cams, vec![vec![uv0, uv1]]));
        let r = &rs.points[0];
        assert!(r.behind_camera);
        assert!(!r.stationary);
        assert!(
            r.estimates
                .iter()
                .all(|e| e.p_in_w.coords.iter().all(|x| x.is_finite()))
        );
    }

    #[test]
    fn points_seen_fewer_than_twice_are_marked() {
        let cams = orbit(3, 20.0, 0.5);
        let once = vec![cams[1].project(&P3::origin()), None, None];
        let never = vec![None, None, None];
        let rs = run_default(&observations(cams, vec![once, never]));
        for r in &rs.points {
            assert_eq!(r.status, RayStatus::TooFewSightings);
            assert!(r.epipolar_score_px.is_none() && r.estimates.is_empty() && !r.stationary);
        }
    }

    #[test]
    fn missing_cameras_and_bad_params_are_errors() {
        let mut obs = observations(orbit(2, 20.0, 0.5), vec![vec![None, None]]);
        let bad = Params {
            depth_prior_weight: 0.0,
            ..Params::default()
        };
        match run(&Input { observations: &obs }, &bad, &NoProgress) {
            Err(Error::InvalidParam { field, .. }) => assert_eq!(field, "depth_prior_weight"),
            other => panic!("expected InvalidParam, got {other:?}"),
        }
        obs.cameras = None;
        assert!(matches!(
            run(
                &Input { observations: &obs },
                &Params::default(),
                &NoProgress
            ),
            Err(Error::NoCameras)
        ));
    }

    #[test]
    fn params_round_trip_with_defaults_filled_in() {
        let p: Params = serde_json_like_default();
        assert_eq!(p, Params::default());
    }

    /// Deserializing an empty map gives the defaults (`#[serde(default)]`).
    fn serde_json_like_default() -> Params {
        use serde::de::value::{Error as DeError, MapDeserializer};
        let empty: Vec<(String, String)> = Vec::new();
        Params::deserialize(MapDeserializer::<_, DeError>::new(empty.into_iter())).unwrap()
    }

    #[test]
    fn chi2_quantile_matches_tables() {
        // χ²_{0.999}: dof 1 → 10.83, dof 10 → 29.59, dof 50 → 86.66.
        for (dof, q) in [(1.0, 10.83), (10.0, 29.59), (50.0, 86.66)] {
            let approx = chi2_quantile(dof, 3.09);
            assert!((approx - q).abs() / q < 0.04, "dof {dof}: {approx} vs {q}");
        }
    }
}
