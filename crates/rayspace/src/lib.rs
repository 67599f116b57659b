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
//! - **camera refinement** ([`Params::refine_cameras`], stage version 5, [`refine`]): the given
//!   poses are never exact, and a pose error moves every point of a frame together. When any
//!   camera states a pose prior that is not exact, rounds of (static points by each track's
//!   reprojection test with a per-frame variance widened by the pose's pixel equivalent, then a
//!   robust bundle adjustment of poses and those points with the given poses as priors) refine
//!   the cameras first; the classification below and every later stage use them
//!   ([`asfm_types::RaySpace::refinement`], with each pose's posterior covariance). A step of
//!   rayspace rather than a stage of its own because it needs the stationarity decision, and
//!   the decision needs the refined cameras. Since stage version 7 a drift the priors state
//!   ([`asfm_types::PosePrior::drift`]) makes the prior one dense `xᵀ Λ x` over all frames
//!   ([`refine::PriorInfo`]), and `refine_draws` joint draws from the posterior (`x = L⁻ᵀ n`,
//!   `S = L Lᵀ` the reduced system) travel in the artifact for articulate's pose samples;
//! - the stationarity test ([`StationaryTest`]): the seed's rule (epipolar score below γs)
//!   **and**, by default, a χ² test of the static triangulation's reprojection residuals at the
//!   expected noise σ ([`Params::noise_px`], [`Params::reprojection_z`]). At the default
//!   σ = 0.5 px a moving point shifts only ≈ 0.3 px per frame across its epipolar line
//!   (median), so the mean consecutive-frame distance of moving and fixed points overlap
//!   (precision 0.31 on the NMC at full recall), while the residual of one fixed point over the
//!   whole track separates them far better (precision 0.90, recall 0.998); the seed itself
//!   warns that "a simple threshold may not be capable of segmenting points that are
//!   stationary" under noise; then a likelihood-ratio test against a smooth (polynomial)
//!   motion of the track ([`motion::no_motion_detected`]);
//! - the **patch test** ([`Params::patch_test`], stage version 3): the main body is one rigid
//!   body, so a candidate is tested jointly with its k₃ nearest candidates in 3D against one
//!   common rigid motion ([`motion::RigidShare`]; small, consistent misfits of many points add
//!   up while the degrees of freedom stay 6d), and is moving when its patch moves and its own
//!   track leans toward its neighbours' motion; follow-up passes take in candidates whose own
//!   evidence along the motion of their moving neighbours is significant, and a candidate far
//!   outside the cloud of candidates (a short track's wrong triangulation) is not stationary;
//! - then the image **neighbour check** ([`neighbours`]): label propagation over "moves
//!   rigidly with" in the image (a χ² test of the image offset at the same level, stage
//!   version 4);
//! - then the **neighbourhood test** ([`Params::neighbourhood_test`], stage version 4),
//!   against every point with a triangulation (the moving ones too): a point amid moving
//!   points (most of its k₃ nearest move, and its nearest moving point is nearer than its
//!   nearest fixed one by more than twice z times its position's standard deviation) is
//!   moving unless its track says clearly otherwise ([`motion::FollowEvidence`]); the mirror
//!   test returns to stationary a point that only its neighbours had turned moving and that
//!   lies, by the same margin, among fixed points. The geometry decides what no track can
//!   (a point next to a hinge axis moves 1-2 px in all);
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
//! σ = 0.5 px the NMC reaches stationary precision and recall ≥ 0.99 on sim seeds 1-10
//! (0.991-1.000 / 0.995-1.000); the fly-by does on seeds 1, 4, 5 (and 6-8), with precision
//! 0.984 on seed 2 and 0.977 on seed 9 (short tracks placed units off, arm-base tracks that
//! mimic fixed points) and recall 0.988 on seed 3 and 0.983 on seed 10 (one or two main-body
//! points of ~175). Moving-point paths are 2.6-4.5× worse on the fly-by than on the NMC, for
//! every part: the seed's warning that ray-space paths are poor when the camera turns less
//! than the parts holds.
//!
//! **Determinism.** Points are processed in parallel (rayon) and collected in column order; the
//! per-frame scene depths are medians (order-free). The output is identical for any thread
//! count.
//!
//! ```
//! use asfm_rayspace::{run, Input, Params};
//! let sim = asfm_sim::Params { frames: 20, points: 300, ..asfm_sim::Params::default() };
//! let scene = asfm_sim::run(&asfm_sim::Input::default(), &sim, &asfm_types::NoProgress).unwrap();
//! let input = Input { observations: &scene.observations, noise_px: Some(0.5) };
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
pub mod refine;
pub mod smooth;
pub mod triangulate;

pub use metrics::{RaySpaceMetrics, stage_metrics};

use asfm_types::geom::{P3, V3};
use asfm_types::{
    Artifact, Camera, CameraRefinement, Observations, PointRays, PosePrior, Progress, PxLevel,
    RaySpace, RayStatus, Sighting3, ValidationError,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use triangulate::Triangulation;

/// Bump when the output changes for the same input and params.
pub const STAGE_VERSION: u32 = 7;

/// The artifacts rayspace reads.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    /// The tracks and the known cameras (required).
    pub observations: &'a Observations,
    /// The tracks' measured noise σ, pixels (the screen stage's; `None`: measured here by
    /// [`asfm_screen`] when a level is `auto`).
    pub noise_px: Option<f64>,
}

/// The params resolved against the input's noise (measured here when it carries none and a
/// level asks for it).
fn resolve(input: &Input<'_>, params: &Params) -> Result<Resolved, Error> {
    let sigma = match (params.noise_px, input.noise_px) {
        (PxLevel::Px(s), _) | (PxLevel::Auto, Some(s)) => s,
        (PxLevel::Auto, None) => {
            let screen = asfm_screen::run(
                &asfm_screen::Input {
                    observations: input.observations,
                },
                &asfm_screen::Params::default(),
                &asfm_types::NoProgress,
            )
            .map_err(|e| Error::Noise(e.to_string()))?;
            screen.noise.sigma_px
        }
    };
    let r = params.resolve(sigma);
    r.validate()?;
    Ok(r)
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

/// How the image neighbour check decides that a neighbour moves rigidly with a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ComovingTest {
    /// The RMS change of their image offset is below `neighbour_comoving_sigmas` × σ (stage
    /// versions 2-3).
    Rms,
    /// Their image offset is constant up to the noise at the level of `reprojection_z`: with n
    /// common frames, `Σ ‖o − ō‖² / (2σ²) < χ²_{1−α}(2(n − 1))` ([`neighbours::Comoving`]).
    /// Default (stage version 4): it asks more of long common stretches (≈ 2.3σ RMS over 100
    /// frames, 2.65σ over 20) than the fixed 3σ.
    #[default]
    Chi2,
}

/// Parameters of the rayspace stage. `L` is how its three pixel levels are held: as the
/// user gives them ([`PxLevel`]: `"auto"` or a number; the default) or resolved to pixels
/// against the measured noise ([`Resolved`], [`Params::resolve`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[serde(bound(
    serialize = "L: Serialize",
    deserialize = "L: Deserialize<'de>, Params<L>: Default"
))]
pub struct Params<L = PxLevel> {
    /// γs: a point is stationary only when its epipolar score (mean distance of each sighting
    /// from the previous sighting's epipolar line) is below this, pixels, > 0. Default
    /// `auto` = 3σ (at σ = 0.5 px the largest score of a main-body point on the default NMC
    /// and fly-by is 0.9 and 1.3 px).
    pub gamma_s_px: L,
    /// The per-track stationarity test. Default `epipolar_reprojection_and_motion`.
    pub stationary_test: StationaryTest,
    /// σ: the pixel noise (per coordinate) the reprojection test expects, pixels, > 0.
    /// Default `auto`: the screen stage's measured σ ([`Input::noise_px`]; measured here by
    /// [`asfm_screen`] when the input carries none).
    pub noise_px: L,
    /// z: the one-sided normal quantile of the χ² test on the reprojection residuals
    /// (Wilson–Hilferty): a fixed point passes when `Σ ‖r‖² / σ² < χ²_{1−α}(2n − 3)`, with
    /// n sightings. Unitless, > 0. Default 3.09 (α = 0.001: one main-body point in a
    /// thousand is rejected).
    pub reprojection_z: f64,
    /// d_ω: the epipolar distance at which the smoothing weight ω = 1 / (1 + (d / d_ω)²) of a
    /// link halves, pixels, > 0. Default `auto` = 2σ (a link that moves less than the noise
    /// counts as still). On the default scenes 0.5-32 px change the
    /// moving-point error by under 25 %, with no value best on both routes; smaller values
    /// hold a momentarily still point closer to its static location.
    pub weight_scale_px: L,
    /// The depth prior of moving points. Default `static_triangulation`.
    pub depth_prior: DepthPrior,
    /// d: the degree of the polynomial motion the likelihood-ratio test of
    /// `epipolar_reprojection_and_motion` fits (3d extra unknowns), and of the common rigid
    /// motion of the patch test (6d unknowns), 1 ..= 8. Default 2.
    pub motion_degree: usize,
    /// Whether a point that passes the stationarity test is also checked against its
    /// neighbours (see [`neighbours`]): it is moving when most of the neighbours that move
    /// rigidly with it are moving. Default true.
    pub neighbour_check: bool,
    /// Whether a candidate is also tested jointly with its `patch_neighbours` nearest
    /// candidates in 3D against one common rigid motion (see [`motion::RigidShare`]): moving
    /// when `Λ_patch ≥ χ²_{1−α}(rank ≤ 6d)` at the quantile `reprojection_z` and the degree
    /// `motion_degree`, and its own track prefers that motion to standing still. Default true.
    pub patch_test: bool,
    /// k₃: how many nearest candidates in 3D (by static triangulation) form a candidate's
    /// patch in the patch test, ≥ 1. Default 8.
    pub patch_neighbours: usize,
    /// z_f: the follow-up passes of the patch test turn a candidate moving when its own
    /// evidence along the motion of its moving patch neighbours (estimated from them alone,
    /// [`motion::follows`]), a standard normal variable for a fixed point, reaches this.
    /// Unitless, > 0. Default 1.645 (one-sided 5 %: it is only asked of candidates next to
    /// moving candidates).
    pub patch_follow_z: f64,
    /// c: a candidate whose k₃-th nearest candidate in 3D (see `patch_neighbours`) is more
    /// than c times the median of that distance over all candidates away is not stationary:
    /// the main body is one connected cloud, and a point far outside it is a short track's
    /// wrong triangulation (on the fly-by, wrist points seen 2-4 times, placed 1-8 units
    /// off). Unitless, > 0. Default 6 (5 lost main-body points on fly-by seed 4, 6 none on
    /// seeds 1-5; docs/method/rayspace.md).
    pub isolation_factor: f64,
    /// Whether the reprojection χ² test uses the residual of the maximum-likelihood static
    /// point (one Gauss-Newton step of the reprojection error from the linear triangulation,
    /// `Σ‖r‖² − rᵀJ(JᵀJ)⁻¹Jᵀr`) instead of the linear triangulation's own residual. The χ²(2n − 3)
    /// law holds for the former; the latter minimizes ray distances, not pixels, and is larger.
    /// Default true (stage version 4).
    pub reprojection_refined: bool,
    /// Whether the neighbourhood test runs last (stage version 4), over every point with a
    /// triangulation in front of its cameras (moving ones included, by their static
    /// triangulation). A point still stationary turns moving when most of its
    /// `patch_neighbours` nearest points in 3D are moving, its nearest moving point is nearer
    /// than its nearest fixed one by more than `2 z σ_x` (σ_x: the largest standard deviation
    /// of its own position, z = `reprojection_z`), and its track is consistent with the motion
    /// of those moving neighbours or rejects standing still (z ≥ `reprojection_z` along that
    /// motion); for points that move too little to tell from their tracks
    /// (next to a hinge axis) or whose motion mimics a fixed point's (the arm's base turning
    /// about z as the NMC camera does). The other direction: a point that passed every
    /// per-track test but was turned moving by the patch test, the follow-ups or the image
    /// neighbour check is stationary again when at most half of those nearest points are
    /// moving, its nearest fixed point is nearer by more than `2 z σ_x`, and its track does
    /// not reject "fixed" along its moving neighbours' motion (z < `reprojection_z`) or
    /// rejects that motion. Default true (docs/method/rayspace.md: NMC precision 0.983 →
    /// 0.993 and fly-by recall 0.988 → 1.000 on sim seed 1).
    pub neighbourhood_test: bool,
    /// k: how many nearest image neighbours the neighbour check looks at, ≥ 1. Default 8.
    pub neighbours: usize,
    /// How a neighbour is found to move rigidly with the point (see [`ComovingTest`]).
    /// Default `chi2`.
    pub neighbour_comoving_test: ComovingTest,
    /// τ / σ for `neighbour_comoving_test = rms`: a neighbour moves rigidly with the point
    /// when the RMS change of their image offset is below τ = this × `noise_px` (two fixed
    /// points alone give 2σ), > 0. Default 3.
    pub neighbour_comoving_sigmas: f64,
    /// The fewest frames a neighbour must share with the point to count in the neighbour
    /// check, ≥ 2. Default 20 (stage version 3; with 5, fixed and moving points seen together
    /// over a few frames counted as co-moving and the check cost the fly-by 2-6 % of its main
    /// body on sim seeds 2-5).
    pub neighbour_min_common_frames: usize,
    /// λ: the weight of the depth prior against the links of eq. 2 (whose ω ≤ 1), unitless,
    /// must be positive (it fixes the gauge). Default 10⁻⁴: on the default scenes the
    /// moving-point error grows monotonically with λ from 10⁻⁴ (within 3 % of 10⁻⁷) to 1, so
    /// λ only needs to keep degenerate (parallel-ray) systems well posed.
    pub depth_prior_weight: f64,
    /// Refine the cameras against the stationary main body before the final classification
    /// (stage version 5, [`refine`]): rounds of (stationarity decision at the track noise
    /// widened by the poses' pixel equivalent, robust bundle adjustment of poses and static
    /// points with the cameras' pose priors). Skipped when every camera states an exact pose
    /// (an all-zero [`asfm_types::PosePrior`]); a camera without a prior takes
    /// [`PosePrior::documented_default`]. Default true.
    pub refine_cameras: bool,
    /// Rounds of (decision, adjustment), ≥ 1. Default 3.
    pub refine_rounds: usize,
    /// Levenberg-Marquardt iterations per adjustment at most, ≥ 1. Default 10.
    pub refine_max_iterations: usize,
    /// Joint draws from the last adjustment's posterior kept in the artifact
    /// ([`asfm_types::CameraRefinement::posterior_draws`]): articulate re-fits with them to
    /// carry the poses' uncertainty, cross-frame terms included, into the joints'. ≥ 0;
    /// default 6 (articulate's `pose_samples`).
    pub refine_draws: usize,
    /// The ChaCha8 seed of those draws (stream = draw). Default 0.
    pub refine_draw_seed: u64,
}

/// [`Params`] with every pixel level resolved (what the method runs on).
pub type Resolved = Params<f64>;

/// γs in units of σ when `gamma_s_px = "auto"`.
pub const GAMMA_S_SIGMAS: f64 = 3.0;
/// d_ω in units of σ when `weight_scale_px = "auto"`.
pub const WEIGHT_SCALE_SIGMAS: f64 = 2.0;

impl Params {
    /// The levels in pixels for the measured noise `sigma_px`: σ = `noise_px` or the measured
    /// one, γs = `gamma_s_px` or 3σ, d_ω = `weight_scale_px` or 2σ.
    pub fn resolve(&self, sigma_px: f64) -> Resolved {
        let sigma = self.noise_px.or(sigma_px);
        Params {
            gamma_s_px: self.gamma_s_px.or(GAMMA_S_SIGMAS * sigma),
            noise_px: sigma,
            weight_scale_px: self.weight_scale_px.or(WEIGHT_SCALE_SIGMAS * sigma),
            stationary_test: self.stationary_test,
            reprojection_z: self.reprojection_z,
            depth_prior: self.depth_prior,
            motion_degree: self.motion_degree,
            neighbour_check: self.neighbour_check,
            patch_test: self.patch_test,
            patch_neighbours: self.patch_neighbours,
            patch_follow_z: self.patch_follow_z,
            isolation_factor: self.isolation_factor,
            reprojection_refined: self.reprojection_refined,
            neighbourhood_test: self.neighbourhood_test,
            neighbours: self.neighbours,
            neighbour_comoving_test: self.neighbour_comoving_test,
            neighbour_comoving_sigmas: self.neighbour_comoving_sigmas,
            neighbour_min_common_frames: self.neighbour_min_common_frames,
            depth_prior_weight: self.depth_prior_weight,
            refine_cameras: self.refine_cameras,
            refine_rounds: self.refine_rounds,
            refine_max_iterations: self.refine_max_iterations,
            refine_draws: self.refine_draws,
            refine_draw_seed: self.refine_draw_seed,
        }
    }

    /// Checks every field; the error names the bad one.
    pub fn validate(&self) -> Result<(), Error> {
        for (field, level) in [
            ("gamma_s_px", self.gamma_s_px),
            ("noise_px", self.noise_px),
            ("weight_scale_px", self.weight_scale_px),
        ] {
            if let Some(problem) = level.problem() {
                return Err(Error::InvalidParam {
                    field: field.into(),
                    problem,
                });
            }
        }
        self.resolve(1.0).validate()
    }
}

impl Default for Resolved {
    /// The defaults resolved at the sim's default σ = 0.5 px.
    fn default() -> Self {
        Params::default().resolve(0.5)
    }
}

impl Default for Params {
    fn default() -> Self {
        Self {
            gamma_s_px: PxLevel::Auto,
            stationary_test: StationaryTest::EpipolarReprojectionAndMotion,
            noise_px: PxLevel::Auto,
            reprojection_z: 3.09,
            weight_scale_px: PxLevel::Auto,
            depth_prior: DepthPrior::StaticTriangulation,
            motion_degree: 2,
            neighbour_check: true,
            patch_test: true,
            patch_neighbours: 8,
            patch_follow_z: 1.645,
            isolation_factor: 6.0,
            reprojection_refined: true,
            neighbourhood_test: true,
            neighbours: 8,
            neighbour_comoving_test: ComovingTest::Chi2,
            neighbour_comoving_sigmas: 3.0,
            neighbour_min_common_frames: 20,
            depth_prior_weight: 1e-4,
            refine_cameras: true,
            refine_rounds: 3,
            refine_max_iterations: 10,
            refine_draws: 6,
            refine_draw_seed: 0,
        }
    }
}

impl Resolved {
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
        positive("patch_follow_z", self.patch_follow_z)?;
        positive("isolation_factor", self.isolation_factor)?;
        if self.patch_neighbours == 0 {
            return Err(Error::InvalidParam {
                field: "patch_neighbours".into(),
                problem: "must be at least 1".into(),
            });
        }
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
        if self.refine_rounds == 0 || self.refine_max_iterations == 0 {
            return Err(Error::InvalidParam {
                field: if self.refine_rounds == 0 {
                    "refine_rounds".into()
                } else {
                    "refine_max_iterations".into()
                },
                problem: "must be at least 1".into(),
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
    /// The noise could not be measured (and was not given).
    #[error("rayspace: {0}")]
    Noise(String),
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
    /// The pixels of the sightings.
    uvs: Vec<[f64; 2]>,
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
    params: &Resolved,
) -> bool {
    let mut sum_sq = 0.0;
    let mut jtj = nalgebra::Matrix3::zeros();
    let mut jtr = nalgebra::Vector3::zeros();
    for (&f, uv) in frames.iter().zip(uvs) {
        let Some((r, jacobian)) = motion::residual_and_jacobian(&cams[f], p_in_w, *uv) else {
            return false;
        };
        sum_sq += r.norm_squared();
        jtj += jacobian.transpose() * jacobian;
        jtr += jacobian.transpose() * r;
    }
    if params.reprojection_refined {
        // The first-order residual of the ML point: RSS − (Jᵀr)ᵀ (JᵀJ)⁻¹ Jᵀr.
        if let Some(chol) = jtj.cholesky() {
            sum_sq = (sum_sq - jtr.dot(&chol.solve(&jtr))).max(0.0);
        }
    }
    let dof = (2 * frames.len() - 3) as f64;
    sum_sq / (params.noise_px * params.noise_px) < chi2_quantile(dof, params.reprojection_z)
}

/// The reprojection test of [`reprojection_passes`] with a variance per sighting,
/// `σ² + frame_px[f]²`, on the track's static triangulation (refined by one Gauss-Newton
/// step): the first decision of the camera refinement.
fn reprojection_passes_widened(
    s: &Scored,
    cams: &[Camera],
    frame_px: &[f64],
    params: &Resolved,
) -> bool {
    let Triangulation::Point { p_in_w, min_depth } = s.triangulation else {
        return false;
    };
    if min_depth <= 0.0 || s.frames.len() < 2 {
        return false;
    }
    let mut sum_sq = 0.0;
    let mut jtj = nalgebra::Matrix3::zeros();
    let mut jtr = nalgebra::Vector3::zeros();
    for (&f, uv) in s.frames.iter().zip(&s.uvs) {
        let Some((r, jacobian)) = motion::residual_and_jacobian(&cams[f], &p_in_w, *uv) else {
            return false;
        };
        let w = 1.0 / (params.noise_px.powi(2) + frame_px[f].powi(2));
        sum_sq += w * r.norm_squared();
        jtj += w * jacobian.transpose() * jacobian;
        jtr += w * jacobian.transpose() * r;
    }
    if let Some(chol) = jtj.cholesky() {
        sum_sq = (sum_sq - jtr.dot(&chol.solve(&jtr))).max(0.0);
    }
    let dof = (2 * s.frames.len() - 3) as f64;
    sum_sq < chi2_quantile(dof, params.reprojection_z)
}

fn score_point(obs: &Observations, cams: &[Camera], p: usize, params: &Resolved) -> Option<Scored> {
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
        uvs,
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
    params: &Resolved,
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

/// The patch test (see [`motion::RigidShare`]) over the candidates (points that passed the
/// per-track tests), each with its patch: its k₃ nearest candidates in 3D, by static
/// triangulation. Returns three flags per point (true = moving): isolated (1), moving by its
/// patch (2), and moving after the follow-ups (3, which includes 1 and 2):
/// 1. a candidate far outside the cloud of candidates (its k₃-th neighbour more than
///    `isolation_factor` × the median of that distance away) is moving;
/// 2. a candidate is moving when its patch, itself included, shows a common rigid motion,
///    `Λ ≥ χ²_{1−α}(rank)`, and its own track leans toward the motion of the others
///    ([`motion::moves_with_patch`]);
/// 3. follow-up passes until nothing changes: a candidate whose evidence along the motion of
///    its moving patch neighbours (estimated from them alone) reaches `patch_follow_z` is
///    moving ([`motion::follows`]).
fn patch_moving(
    obs: &Observations,
    cams: &[Camera],
    scored: &[Option<Scored>],
    candidates: &[bool],
    params: &Resolved,
) -> (Vec<bool>, Vec<bool>, Vec<bool>) {
    let positions: Vec<Option<P3>> = scored
        .iter()
        .zip(candidates)
        .map(|(s, &c)| match s.as_ref().map(|s| s.triangulation) {
            Some(Triangulation::Point { p_in_w, .. }) if c => Some(p_in_w),
            _ => None,
        })
        .collect();
    let count = positions.iter().flatten().count();
    if count == 0 {
        let none = vec![false; scored.len()];
        return (none.clone(), none.clone(), none);
    }
    let center = P3::from(
        positions
            .iter()
            .flatten()
            .fold(V3::zeros(), |acc, p| acc + p.coords)
            / count as f64,
    );
    let t_range = (0..obs.frames()).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), f| {
        let t = obs.times_s.get(f).copied().unwrap_or(f as f64);
        (lo.min(t), hi.max(t))
    });
    let shares: Vec<Option<motion::RigidShare>> = scored
        .par_iter()
        .zip(&positions)
        .map(|(s, p)| {
            let (s, p) = (s.as_ref()?, p.as_ref()?);
            motion::rigid_share(
                p,
                &s.frames,
                &s.uvs,
                cams,
                &obs.times_s,
                t_range,
                params.motion_degree,
                &center,
            )
        })
        .collect();
    let members: Vec<(usize, P3)> = positions
        .iter()
        .enumerate()
        .filter(|&(p, _)| shares[p].is_some())
        .filter_map(|(p, x)| Some((p, (*x)?)))
        .collect();
    // The k₃ nearest members of every candidate, nearest first.
    let patches: Vec<Vec<usize>> = (0..scored.len())
        .into_par_iter()
        .map(|p| {
            let Some(x) = positions[p].filter(|_| candidates[p] && shares[p].is_some()) else {
                return Vec::new();
            };
            let mut by_distance: Vec<(f64, usize)> = members
                .iter()
                .filter(|&&(q, _)| q != p)
                .map(|&(q, y)| ((y - x).norm_squared(), q))
                .collect();
            let k = params.patch_neighbours.min(by_distance.len());
            if k == 0 {
                return Vec::new();
            }
            let order =
                |a: &(f64, usize), b: &(f64, usize)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
            by_distance.select_nth_unstable_by(k - 1, order);
            by_distance.truncate(k);
            by_distance.sort_by(order);
            by_distance.into_iter().map(|(_, q)| q).collect()
        })
        .collect();
    let kth: Vec<Option<f64>> = (0..scored.len())
        .map(|p| {
            let x = positions[p]?;
            let q = *patches[p].last()?;
            Some((positions[q]? - x).norm())
        })
        .collect();
    let mut kth_all: Vec<f64> = kth.iter().flatten().copied().collect();
    let kth_median = median(&mut kth_all).unwrap_or(f64::INFINITY);
    let isolated: Vec<bool> = kth
        .iter()
        .map(|d| d.is_some_and(|d| d > params.isolation_factor * kth_median))
        .collect();
    let mut moving: Vec<bool> = (0..scored.len())
        .into_par_iter()
        .map(|p| {
            let Some(own) = shares[p].as_ref() else {
                return false;
            };
            if isolated[p] || patches[p].is_empty() {
                return false;
            }
            let others: Vec<&motion::RigidShare> = patches[p]
                .iter()
                .filter_map(|&q| shares[q].as_ref())
                .collect();
            motion::moves_with_patch(own, &others, params.noise_px, params.reprojection_z)
        })
        .collect();
    let by_patch = moving.clone();
    for (m, &i) in moving.iter_mut().zip(&isolated) {
        *m |= i;
    }
    // Follow-up passes: a candidate whose own track follows the motion of its moving
    // neighbours (estimated from them alone) is moving too.
    for _pass in 0..scored.len() {
        let flips: Vec<usize> = (0..scored.len())
            .into_par_iter()
            .filter(|&p| !moving[p] && shares[p].is_some() && !patches[p].is_empty())
            .filter(|&p| {
                let others: Vec<&motion::RigidShare> = patches[p]
                    .iter()
                    .filter(|&&q| moving[q])
                    .filter_map(|&q| shares[q].as_ref())
                    .collect();
                !others.is_empty()
                    && shares[p].as_ref().is_some_and(|own| {
                        motion::follows(own, &others, params.noise_px) >= params.patch_follow_z
                    })
            })
            .collect();
        if flips.is_empty() {
            break;
        }
        for p in flips {
            moving[p] = true;
        }
    }
    (isolated, by_patch, moving)
}

/// Why a point ends up stationary or not: the first test that turned it moving, in the order
/// the stage applies them ([`verdicts`] gives it per point, for reports and diagnostics).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Seen in fewer than two frames: not classified.
    TooFewSightings,
    /// Stationary: it passed every test.
    Stationary,
    /// Failed a per-track test: the epipolar score, the reprojection χ² or the motion test
    /// ([`StationaryTest`]), or its triangulation is degenerate or behind a camera.
    Track,
    /// Far outside the cloud of candidates ([`Params::isolation_factor`]).
    Isolated,
    /// Its patch shows a common rigid motion that its own track leans toward
    /// ([`motion::moves_with_patch`]).
    Patch,
    /// A follow-up pass of the patch test: its track follows the motion of its moving patch
    /// neighbours ([`Params::patch_follow_z`]).
    FollowUp,
    /// The image neighbour check ([`neighbours`]).
    Neighbour,
    /// The neighbourhood test ([`Params::neighbourhood_test`]): it lies among moving points,
    /// significantly nearer to a moving point than to a fixed one, and its track does not say
    /// otherwise. (The same test's other direction turns points that only their neighbours
    /// had turned moving back to [`Verdict::Stationary`].)
    Neighbourhood,
}

/// Turns the stationary points flagged in `flags` moving, for the reason `why`.
fn turn_moving(
    scored: &mut [Option<Scored>],
    verdicts: &mut [Verdict],
    flags: &[bool],
    why: Verdict,
) {
    for ((s, v), &flag) in scored.iter_mut().zip(verdicts.iter_mut()).zip(flags) {
        if let Some(s) = s.as_mut().filter(|s| flag && s.stationary) {
            s.stationary = false;
            *v = why;
        }
    }
}

/// Classifies every scored point, clearing `stationary` of those found moving; returns the
/// verdict per point.
fn classify(
    obs: &Observations,
    cams: &[Camera],
    scored: &mut [Option<Scored>],
    params: &Resolved,
) -> Vec<Verdict> {
    let npts = scored.len();
    let mut verdicts: Vec<Verdict> = scored
        .iter()
        .map(|s| match s {
            None => Verdict::TooFewSightings,
            Some(s) if s.stationary => Verdict::Stationary,
            Some(_) => Verdict::Track,
        })
        .collect();
    if !(params.neighbour_check || params.patch_test || params.neighbourhood_test) {
        return verdicts;
    }
    let candidates: Vec<bool> = scored
        .iter()
        .map(|s| s.as_ref().is_some_and(|s| s.stationary))
        .collect();
    // The co-moving image neighbours are those of the per-track candidates (before the patch
    // test), as in stage version 3.
    let neighbours = if params.neighbour_check {
        neighbours::comoving_neighbours(
            &obs.tracks,
            &candidates,
            &vec![true; npts],
            params.neighbours,
            params.neighbour_min_common_frames,
            match params.neighbour_comoving_test {
                ComovingTest::Rms => neighbours::Comoving::RmsBelowPx(
                    params.neighbour_comoving_sigmas * params.noise_px,
                ),
                ComovingTest::Chi2 => neighbours::Comoving::Chi2 {
                    noise_px: params.noise_px,
                    z: params.reprojection_z,
                },
            },
        )
    } else {
        Vec::new()
    };
    if params.patch_test {
        let (isolated, patch, follow_up) = patch_moving(obs, cams, scored, &candidates, params);
        turn_moving(scored, &mut verdicts, &isolated, Verdict::Isolated);
        turn_moving(scored, &mut verdicts, &patch, Verdict::Patch);
        turn_moving(scored, &mut verdicts, &follow_up, Verdict::FollowUp);
    }
    if params.neighbour_check {
        let stationary: Vec<bool> = scored
            .iter()
            .map(|s| s.as_ref().is_some_and(|s| s.stationary))
            .collect();
        let moves = neighbours::moves_with_neighbours(&stationary, &neighbours);
        turn_moving(scored, &mut verdicts, &moves, Verdict::Neighbour);
    }
    if params.neighbourhood_test {
        // One pass (repeating it until nothing changes cost the NMC main-body points on
        // seed 1: recall 0.996 → 0.993).
        let (moving, fixed) = neighbourhood_tests(obs, cams, scored, &verdicts, params);
        turn_moving(scored, &mut verdicts, &moving, Verdict::Neighbourhood);
        for ((s, v), back) in scored.iter_mut().zip(verdicts.iter_mut()).zip(fixed) {
            if let Some(s) = s.as_mut().filter(|_| back) {
                s.stationary = true;
                *v = Verdict::Stationary;
            }
        }
    }
    verdicts
}

/// The neighbourhood test (stage version 4) over the points still stationary, against
/// every point with a triangulation in front of its cameras (the rejected, moving ones too,
/// placed by their static triangulation). A stationary point p at `x` turns moving when
/// 1. most of its k₃ nearest points (`patch_neighbours`) are moving (a k-NN vote; with
///    fewer than k₃ other points the test does not apply);
/// 2. its nearest moving point is nearer than its nearest fixed point by more than
///    `2 z σ_x`, with σ_x the largest standard deviation of its own position
///    ([`triangulate::position_covariance`]) and z = `reprojection_z`: the difference of two
///    distances changes by at most twice the displacement of x, so the sign holds at the
///    one-sided level α for the true position too;
/// 3. its track does not overrule the geometry: it is consistent with the motion of its
///    moving k₃ nearest points ([`motion::FollowEvidence::consistent_with_moving`] at the same
///    z) or it rejects standing still (`z ≥ z`): a main-body point next to a moving part that
///    would show the part's motion clearly, does not, and fits a fixed point stays.
///
/// Its mirror turns a point that passed every per-track test but was turned moving by its
/// neighbours (the patch test, the follow-ups or the image neighbour check) back to
/// stationary when
/// 1. at most half of its k₃ nearest points are moving;
/// 2. its nearest fixed point is nearer than its nearest moving point by more than `2 z σ_x`;
/// 3. its track does not overrule the geometry: it is consistent with standing still
///    (`z < z`, [`motion::FollowEvidence::consistent_with_fixed`]) or it rejects the motion of
///    its moving k₃ nearest points (there must be at least one).
///
/// One pass over the labels as they are (both directions see the same labels); returns the
/// flags per point (moving now, stationary again).
fn neighbourhood_tests(
    obs: &Observations,
    cams: &[Camera],
    scored: &[Option<Scored>],
    verdicts: &[Verdict],
    params: &Resolved,
) -> (Vec<bool>, Vec<bool>) {
    let n = scored.len();
    let located: Vec<Option<P3>> = scored
        .iter()
        .map(|s| match s.as_ref()?.triangulation {
            Triangulation::Point { p_in_w, min_depth } if min_depth > 0.0 => Some(p_in_w),
            _ => None,
        })
        .collect();
    let fixed: Vec<bool> = scored
        .iter()
        .map(|s| s.as_ref().is_some_and(|s| s.stationary))
        .collect();
    let members: Vec<(usize, P3)> = located
        .iter()
        .enumerate()
        .filter_map(|(p, x)| Some((p, (*x)?)))
        .collect();
    if members.is_empty() {
        return (vec![false; n], vec![false; n]);
    }
    let center = P3::from(
        members
            .iter()
            .fold(V3::zeros(), |acc, (_, x)| acc + x.coords)
            / members.len() as f64,
    );
    let t_range = (0..obs.frames()).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), f| {
        let t = obs.times_s.get(f).copied().unwrap_or(f as f64);
        (lo.min(t), hi.max(t))
    });
    let z = params.reprojection_z;
    // Whether a point may be turned back: it passed the per-track tests (and is not isolated).
    let by_neighbours: Vec<bool> = verdicts
        .iter()
        .map(|v| matches!(v, Verdict::Patch | Verdict::FollowUp | Verdict::Neighbour))
        .collect();
    // Conditions 1 and 2 of either test: the moving ones among the k₃ nearest of the points
    // that meet them.
    let geometric: Vec<Option<Vec<usize>>> = (0..n)
        .into_par_iter()
        .map(|p| {
            if !fixed[p] && !by_neighbours[p] {
                return None;
            }
            let (x, s) = (located[p]?, scored[p].as_ref()?);
            let mut by_distance: Vec<(f64, usize)> = members
                .iter()
                .filter(|&&(q, _)| q != p)
                .map(|&(q, y)| ((y - x).norm(), q))
                .collect();
            let nearest = |moving: bool| {
                by_distance
                    .iter()
                    .filter(|d| fixed[d.1] != moving)
                    .map(|d| d.0)
                    .fold(f64::INFINITY, f64::min)
            };
            let (d_moving, d_fixed) = (nearest(true), nearest(false));
            // The margin by which the point is nearer to its own kind's opposite.
            let margin = if fixed[p] {
                d_fixed - d_moving
            } else {
                d_moving - d_fixed
            };
            // (NaN when neither kind exists; +∞ when only the other kind does.)
            if margin.is_nan() || margin <= 0.0 {
                return None;
            }
            // The vote needs a whole neighbourhood.
            let k = params.patch_neighbours;
            if by_distance.len() < k {
                return None;
            }
            let order =
                |a: &(f64, usize), b: &(f64, usize)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
            by_distance.select_nth_unstable_by(k - 1, order);
            let moving: Vec<usize> = by_distance[..k]
                .iter()
                .filter(|d| !fixed[d.1])
                .map(|d| d.1)
                .collect();
            let mostly_moving = 2 * moving.len() > k;
            if mostly_moving != fixed[p] || moving.is_empty() {
                return None;
            }
            let covariance =
                triangulate::position_covariance(&x, &s.frames, cams, params.noise_px)?;
            let sigma = covariance
                .symmetric_eigen()
                .eigenvalues
                .max()
                .max(0.0)
                .sqrt();
            (margin > 2.0 * z * sigma).then_some(moving)
        })
        .collect();
    let mut needed = vec![false; n];
    for (p, g) in geometric.iter().enumerate() {
        if let Some(moving) = g {
            needed[p] = true;
            for &q in moving {
                needed[q] = true;
            }
        }
    }
    let shares: Vec<Option<motion::RigidShare>> = (0..n)
        .into_par_iter()
        .map(|p| {
            if !needed[p] {
                return None;
            }
            let (x, s) = (located[p]?, scored[p].as_ref()?);
            motion::rigid_share(
                &x,
                &s.frames,
                &s.uvs,
                cams,
                &obs.times_s,
                t_range,
                params.motion_degree,
                &center,
            )
        })
        .collect();
    // Condition 3: whether the track agrees with what the geometry says, for the points that
    // meet 1 and 2.
    let agrees: Vec<bool> = (0..n)
        .into_par_iter()
        .map(|p| {
            let (Some(moving), Some(own)) = (geometric[p].as_ref(), shares[p].as_ref()) else {
                return false;
            };
            let others: Vec<&motion::RigidShare> =
                moving.iter().filter_map(|&q| shares[q].as_ref()).collect();
            if others.is_empty() {
                return false;
            }
            let evidence = motion::follow_evidence(own, &others, params.noise_px);
            let (moving_fits, fixed_fits) = (
                evidence.consistent_with_moving(z),
                evidence.consistent_with_fixed(z),
            );
            // The track overrules the geometry only when it rejects the geometry's side and
            // is consistent with the other.
            if fixed[p] {
                moving_fits || !fixed_fits
            } else {
                fixed_fits || !moving_fits
            }
        })
        .collect();
    let turn_moving = (0..n).map(|p| fixed[p] && agrees[p]).collect();
    let turn_fixed = (0..n).map(|p| !fixed[p] && agrees[p]).collect();
    (turn_moving, turn_fixed)
}

/// The verdict of the stage's classification for every point (column order): stationary, or
/// the first test that turned it moving. The same classification as [`run`], without the
/// smoothing.
pub fn verdicts(input: &Input<'_>, params: &Params) -> Result<Vec<Verdict>, Error> {
    params.validate()?;
    let obs = input.observations;
    obs.validate()?;
    let given = obs.cameras.as_deref().ok_or(Error::NoCameras)?;
    let params = &resolve(input, params)?;
    let refined = refine_cameras(obs, given, params, &asfm_types::NoProgress);
    let (cams, params) = final_cameras(given, &refined, params);
    let mut scored: Vec<Option<Scored>> = (0..obs.points())
        .into_par_iter()
        .map(|p| score_point(obs, cams, p, &params))
        .collect();
    Ok(classify(obs, cams, &mut scored, &params))
}

/// The params of a decision when the cameras' poses are known to `pose_px` pixels (the
/// largest pixel equivalent over the frames): σ' = √(σ² + pose_px²), γs scaled by σ'/σ.
fn widened(params: &Resolved, pose_px: f64) -> Resolved {
    let noise = (params.noise_px.powi(2) + pose_px.powi(2)).sqrt();
    Params {
        noise_px: noise,
        gamma_s_px: params.gamma_s_px * noise / params.noise_px,
        ..params.clone()
    }
}

/// The pixel equivalent of the pose uncertainty, the RMS over the frames of
/// [`refine::pixel_sigma`] at each frame's median scene depth (the extra noise a track seen
/// across the frames carries). Not the largest: a frame with few main-body points keeps
/// nearly its prior, and widening every track's test by it let the moving points in.
fn pose_pixels(cams: &[Camera], priors: &[PosePrior], depth: &[f64]) -> f64 {
    cams.iter()
        .zip(priors)
        .zip(depth)
        .map(|((c, p), d)| refine::pixel_sigma(c, p, *d).powi(2))
        .sum::<f64>()
        .sqrt()
        / (cams.len().max(1) as f64).sqrt()
}

/// The median depth per frame of every triangulation in front of its cameras (fallback: the
/// median over all frames, then 1).
fn triangulation_depths(frames: usize, scored: &[Option<Scored>]) -> Vec<f64> {
    let mut per_frame: Vec<Vec<f64>> = vec![Vec::new(); frames];
    for s in scored.iter().flatten() {
        if let Triangulation::Point { p_in_w, min_depth } = s.triangulation
            && min_depth > 0.0
        {
            for (&f, (c, d)) in s.frames.iter().zip(&s.rays) {
                per_frame[f].push(d.dot(&(p_in_w - c)));
            }
        }
    }
    let mut all: Vec<f64> = per_frame.iter().flatten().copied().collect();
    let fallback = median(&mut all).unwrap_or(1.0);
    per_frame
        .iter_mut()
        .map(|v| median(v).unwrap_or(fallback))
        .collect()
}

/// The refined cameras and the pixel equivalent of their posterior, or `None` when there is
/// nothing to refine (refinement off, every pose exact, no static point).
fn refine_cameras(
    obs: &Observations,
    given: &[Camera],
    params: &Resolved,
    progress: &dyn Progress,
) -> Option<(CameraRefinement, f64)> {
    if !params.refine_cameras {
        return None;
    }
    let priors: Vec<PosePrior> = given
        .iter()
        .map(|c| c.pose_prior.unwrap_or_else(PosePrior::documented_default))
        .collect();
    if priors.iter().all(PosePrior::is_exact) {
        return None;
    }
    let npts = obs.points();
    progress.start("rayspace: camera refinement", params.refine_rounds as u64);
    let first: Vec<Option<Scored>> = (0..npts)
        .into_par_iter()
        .map(|p| score_point(obs, given, p, params))
        .collect();
    let depth = triangulation_depths(obs.frames(), &first);
    // Each frame's pixel equivalent of its prior, for the first decision.
    let mut frame_px: Vec<f64> = given
        .iter()
        .zip(&priors)
        .zip(&depth)
        .map(|((c, p), d)| refine::pixel_sigma(c, p, *d))
        .collect();
    let mut pose_px = pose_pixels(given, &priors, &depth);
    let adjust = refine::AdjustParams {
        noise_px: params.noise_px,
        huber_px: chi2_quantile(2.0, params.reprojection_z).sqrt() * params.noise_px,
        max_iterations: params.refine_max_iterations,
        draws: params.refine_draws,
        draw_seed: params.refine_draw_seed,
    };
    let static_track = |s: &Scored| match s.triangulation {
        Triangulation::Point { p_in_w, min_depth } if min_depth > 0.0 && s.frames.len() >= 3 => {
            Some(refine::StaticTrack {
                frames: s.frames.clone(),
                uvs: s.uvs.clone(),
                p_in_w,
            })
        }
        _ => None,
    };
    // The priors' information, dense over the frames when they state a drift: once for
    // every round.
    let Some(info) = refine::PriorInfo::new(&priors) else {
        progress.finish();
        return None;
    };
    let mut cams = given.to_vec();
    let mut last = None;
    for round in 0..params.refine_rounds {
        // Every decision of the refinement takes its candidates by the track's reprojection
        // test, each sighting with its frame's variance σ² + s_f², s_f the pixel equivalent
        // of the frame's pose uncertainty: the prior's in the first round, the refined pose's
        // relative to the main body after. With one noise level for all frames, a frame whose
        // pose is still poor (the late frames of a drift) would lose its points and stay
        // poor; the motion test would take a drift for motion. In the first round that test
        // decides alone, and in every round but the last: the tests of a common motion
        // (patch, image neighbours, neighbourhood) would take the pose errors, which move
        // every point of a frame together, for motion of the main body (a frame still poor
        // after one round would lose its points to them). In the last round the poses are
        // refined and those tests run on the candidates (at σ widened by the RMS of s_f), or
        // the moving points that no track test sees (near a hinge, the arm's base) bias the
        // poses.
        let mut scored: Vec<Option<Scored>>;
        let last_round = round + 1 == params.refine_rounds && round > 0;
        let tracks: Vec<refine::StaticTrack> = if !last_round {
            let source = if round == 0 {
                &first
            } else {
                scored = (0..npts)
                    .into_par_iter()
                    .map(|p| score_point(obs, &cams, p, params))
                    .collect();
                &scored
            };
            source
                .iter()
                .flatten()
                .filter(|s| reprojection_passes_widened(s, &cams, &frame_px, params))
                .filter_map(static_track)
                .collect()
        } else {
            let decide = widened(params, pose_px);
            scored = (0..npts)
                .into_par_iter()
                .map(|p| score_point(obs, &cams, p, &decide))
                .collect();
            for s in scored.iter_mut().flatten() {
                s.stationary = s.score_px < decide.gamma_s_px
                    && reprojection_passes_widened(s, &cams, &frame_px, params);
            }
            let _ = classify(obs, &cams, &mut scored, &decide);
            scored
                .iter()
                .flatten()
                .filter(|s| s.stationary)
                .filter_map(static_track)
                .collect()
        };
        progress.advance(1);
        if tracks.is_empty() {
            break;
        }
        let Some(adj) = refine::adjust(given, &cams, &info, &tracks, &adjust) else {
            break;
        };
        cams.clone_from(&adj.cameras);
        // The next decision re-triangulates every point on these cameras, so what widens its
        // noise is the poses' uncertainty relative to the main body (the conditional one).
        let relative: Vec<PosePrior> = adj
            .conditional
            .iter()
            .map(|c| {
                PosePrior::independent(std::array::from_fn(|i| std::array::from_fn(|j| c[(i, j)])))
            })
            .collect();
        pose_px = pose_pixels(&cams, &relative, &depth);
        frame_px = cams
            .iter()
            .zip(&relative)
            .zip(&depth)
            .map(|((c, p), d)| refine::pixel_sigma(c, p, *d))
            .collect();
        last = Some((adj, tracks.len(), round + 1));
    }
    progress.finish();
    let (adj, static_points, rounds) = last?;
    Some((
        CameraRefinement {
            cameras: adj.cameras,
            corrections: adj.corrections,
            rounds,
            static_points,
            sightings: adj.sightings,
            downweighted: adj.downweighted,
            rms_px: adj.rms_px,
            posterior_draws: adj.draws,
        },
        pose_px,
    ))
}

/// The cameras and params of the final decision: the refined cameras with the noise widened by
/// their posterior's pixel equivalent, or the given ones and `params`.
fn final_cameras<'a>(
    given: &'a [Camera],
    refined: &'a Option<(CameraRefinement, f64)>,
    params: &Resolved,
) -> (&'a [Camera], Resolved) {
    match refined {
        Some((r, pose_px)) => (&r.cameras, widened(params, *pose_px)),
        None => (given, params.clone()),
    }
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
    let params = &resolve(input, params)?;
    let track_noise_px = params.noise_px;
    let given = obs.cameras.as_deref().ok_or(Error::NoCameras)?;
    let npts = obs.points();
    let refined = refine_cameras(obs, given, params, progress);
    let (cams, final_params) = final_cameras(given, &refined, params);
    let params = &final_params;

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

    let _ = classify(obs, cams, &mut scored, params);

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
        noise_px: track_noise_px,
        refinement: refined.map(|(r, _)| r),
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
            pose_prior: None,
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
            &Input {
                observations: obs,
                noise_px: Some(0.5),
            },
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
                weight_scale_px: PxLevel::Px(weight_scale_px),
                ..Params::default()
            };
            let rs = run(
                &Input {
                    observations: &obs,
                    noise_px: Some(0.5),
                },
                &params,
                &NoProgress,
            )
            .unwrap();
            assert!(!rs.points[0].stationary);
            let e = &rs.points[0].estimates;
            (22..38)
                .map(|f| (e[f].p_in_w - path[f]).norm())
                .sum::<f64>()
                / 16.0
        };
        let sharp = still_error(0.5);
        let default = still_error(Resolved::default().weight_scale_px);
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
        match run(
            &Input {
                observations: &obs,
                noise_px: Some(0.5),
            },
            &bad,
            &NoProgress,
        ) {
            Err(Error::InvalidParam { field, .. }) => assert_eq!(field, "depth_prior_weight"),
            other => panic!("expected InvalidParam, got {other:?}"),
        }
        obs.cameras = None;
        assert!(matches!(
            run(
                &Input {
                    observations: &obs,
                    noise_px: Some(0.5)
                },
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

    /// A 3 × 3 plate of points about (0.3, 0.2, 1) seen by 40 orbit cameras, noise-free, turning
    /// about the z axis by `total_rad` over the route; its shares in the rigid-motion test and
    /// their single-point statistics at σ = 0.5 px.
    fn plate_shares(total_rad: f64) -> Vec<motion::RigidShare> {
        let n = 40;
        let cams = orbit(n, 25.0, 1.5);
        let times: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let frames: Vec<usize> = (0..n).collect();
        let mut shares = Vec::new();
        for a in 0..3 {
            for b in 0..3 {
                let p0 = P3::new(0.3 + 0.3 * a as f64, 0.2 + 0.3 * b as f64, 1.0);
                let uvs: Vec<[f64; 2]> = (0..n)
                    .map(|f| {
                        let angle = total_rad * f as f64 / (n - 1) as f64;
                        let rot = Rot3::from_axis_angle(&V3::z_axis(), angle);
                        cams[f].project(&(rot * p0)).unwrap()
                    })
                    .collect();
                let rays: Vec<(P3, V3)> = frames
                    .iter()
                    .zip(&uvs)
                    .map(|(&f, &uv)| (cams[f].center_in_w(), cams[f].ray_in_w(uv)))
                    .collect();
                let Triangulation::Point { p_in_w, .. } = triangulate::triangulate(&rays) else {
                    panic!("the plate triangulates");
                };
                shares.push(
                    motion::rigid_share(
                        &p_in_w,
                        &frames,
                        &uvs,
                        &cams,
                        &times,
                        (0.0, (n - 1) as f64),
                        2,
                        &P3::origin(),
                    )
                    .unwrap(),
                );
            }
        }
        shares
    }

    #[test]
    fn a_fixed_patch_shows_no_rigid_motion() {
        let shares = plate_shares(0.0);
        let all: Vec<&motion::RigidShare> = shares.iter().collect();
        let (statistic, rank) = motion::patch_statistic(&all, 0.5);
        assert!(statistic < 1e-9, "noise-free fixed patch: Λ = {statistic}");
        assert_eq!(
            rank, 12,
            "a 3 × 3 plate determines a rigid motion of degree 2"
        );
        let (single, single_rank) = motion::patch_statistic(&all[..1], 0.5);
        assert!(single < 1e-9);
        assert_eq!(
            single_rank, 6,
            "one point determines only its own 3d coefficients"
        );
    }

    #[test]
    fn a_slowly_turning_patch_adds_up_coherently() {
        // 0.05 rad over 40 frames: each point moves ≈ 0.05 units, a tenth of a pixel per
        // frame. The patch statistic gathers (nearly) every point's signal into 12 dof.
        let shares = plate_shares(0.05);
        let all: Vec<&motion::RigidShare> = shares.iter().collect();
        let singles: Vec<f64> = all
            .iter()
            .map(|s| motion::patch_statistic(&[*s], 0.5).0)
            .collect();
        let sum: f64 = singles.iter().sum();
        let max = singles.iter().copied().fold(0.0, f64::max);
        let (joint, rank) = motion::patch_statistic(&all, 0.5);
        assert_eq!(rank, 12);
        assert!(
            joint > 0.9 * sum && joint <= sum * (1.0 + 1e-6),
            "joint {joint} vs the sum of singles {sum}"
        );
        assert!(joint > 3.0 * max, "joint {joint}, largest single {max}");
        // At σ = 0.5 px no point alone reaches its χ²(6) quantile, the patch passes χ²(12).
        let z = Resolved::default().reprojection_z;
        eprintln!(
            "singles {singles:?} joint {joint} q6 {} q12 {}",
            chi2_quantile(6.0, z),
            chi2_quantile(12.0, z)
        );
        assert!(max < chi2_quantile(6.0, z), "largest single {max}");
        assert!(joint >= chi2_quantile(12.0, z), "joint {joint}");
        assert!(motion::moves_with_patch(all[0], &all[1..], 0.5, z));
        // Its own track follows the others' motion, with about its whole signal.
        let follow = motion::follows(all[4], &[all[0], all[1], all[2], all[6], all[8]], 0.5);
        assert!(follow > 0.0);
        assert!(
            follow * follow <= singles[4] * (1.0 + 1e-6) && follow * follow > 0.8 * singles[4],
            "z² = {} vs the point's own Λ {}",
            follow * follow,
            singles[4]
        );
    }

    #[test]
    fn a_fixed_point_does_not_follow_a_moving_patch() {
        let moving = plate_shares(0.05);
        let fixed = plate_shares(0.0);
        let others: Vec<&motion::RigidShare> = moving[1..].iter().collect();
        let z = motion::follows(&fixed[0], &others, 0.5);
        assert!(z.abs() < 1e-6, "noise-free fixed point: z = {z}");
    }

    #[test]
    fn follow_evidence_tells_a_point_moving_with_the_plate_from_a_fixed_one() {
        let moving = plate_shares(0.3);
        let fixed = plate_shares(0.0);
        let others: Vec<&motion::RigidShare> = moving
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != 4)
            .map(|(_, s)| s)
            .collect();
        let z = Resolved::default().reprojection_z;
        let along = motion::follow_evidence(&moving[4], &others, 0.5);
        assert!(along.spread >= 1.0, "{along:?}");
        assert!(along.s > 2.0 * z * along.spread, "{along:?}");
        // Noise-free, it shows about all of the motion its neighbours predict.
        assert!((along.z - along.s).abs() < 0.2 * along.s, "{along:?}");
        assert!(along.consistent_with_moving(z) && !along.consistent_with_fixed(z));
        let still = motion::follow_evidence(&fixed[4], &others, 0.5);
        assert!(still.z.abs() < 1e-6, "{still:?}");
        assert!(
            still.consistent_with_fixed(z) && !still.consistent_with_moving(z),
            "{still:?}"
        );
    }

    #[test]
    fn position_covariance_shrinks_with_the_views_and_scales_with_the_noise() {
        let cams = orbit(40, 25.0, 1.5);
        let p = P3::new(0.5, -0.3, 1.0);
        let few: Vec<usize> = (0..5).collect();
        let many: Vec<usize> = (0..40).collect();
        let c_few = triangulate::position_covariance(&p, &few, &cams, 0.5).unwrap();
        let c_many = triangulate::position_covariance(&p, &many, &cams, 0.5).unwrap();
        let c_noisier = triangulate::position_covariance(&p, &many, &cams, 1.0).unwrap();
        assert!((c_noisier - c_many * 4.0).norm() < 1e-9 * c_noisier.norm());
        let (e_few, e_many) = (c_few.symmetric_eigen(), c_many.symmetric_eigen());
        assert!(e_many.eigenvalues.min() > 0.0);
        // Five views over 0.15 rad hardly fix the depth; forty over 1.5 rad do.
        assert!(e_many.eigenvalues.max() < 0.01 * e_few.eigenvalues.max());
        // Across the rays: σ × range / f / √n.
        let lateral = 0.5 * 25.0 / 1000.0 / 40f64.sqrt();
        let smallest = e_many.eigenvalues.min().sqrt();
        assert!(
            smallest > 0.3 * lateral && smallest < 3.0 * lateral,
            "{smallest} vs {lateral}"
        );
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
