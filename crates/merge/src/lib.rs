//! # asfm-merge: combine over-segmented parts (seed 001 "Combine segments")
//!
//! **Takes** the observations, the ray space, the (deliberately over-) segmentation and one
//! rigid body per segment (`rigid.asfm`). **Gives** [`asfm_types::Merged`] (`merged.asfm`): the
//! merged segmentation (components), one rigid body per component and the merge log (every
//! pair tried, which adjacency matrix nominated it, the costs, the threshold and the decision).
//!
//! **Implements** seed 001 "Combine segments" (eq. 11 and the text around it): four N × N
//! adjacency matrices compare the bodies over their common frames ([`adjacency`]); for every
//! segment the two closest in each matrix are tried by rigid-body optimization of the union
//! (seed eq. 5, asfm-rigid called as a library); the seed merges a pair when the union's
//! normalized cost is below γc = 200 % of the mean of the two segments' costs (ours replaces
//! the fixed 200 % by levels derived from the data, below); the matrices are recomputed and
//! this repeats until no pair merges.
//!
//! **Our choices** where the seed is silent (docs/method/merge.md):
//! - the four matrices: spread of the relative rotation (mean squared geodesic distance to its
//!   chordal mean), spread of the other body's origin in the first body's frame, mean centroid
//!   distance, minimum inlier point distance (over at most `distance_frames` evenly spaced
//!   common frames); pairs with fewer than `min_common_frames` common frames are never tried;
//! - all nominated pairs of a round are fitted in parallel, then accepted in increasing order of
//!   `cost_union / threshold`, each component at most once per round (a passing pair whose
//!   partner merged elsewhere is logged `Superseded` and meets the union next round); this is
//!   the seed's "merge, recompute, repeat" batched for speed, and deterministic;
//! - a pair tried and not merged is cached by the input segments of both sides and never tried
//!   again unless one side changes;
//! - trials use a reduced-effort rigid parameter set ([`Params::trial_rigid`]); each union that
//!   survives is refitted once with the full set ([`Params::rigid`]) at the end;
//! - the compared cost ([`MergeCost`]) is per side by default: the median over a side's
//!   points of their mean squared reprojection error under the union, every sighting counted,
//!   over the same under the side's own body. Each side's level is derived from its counts of
//!   points, sightings and frames at significance α ([`level`]: the ratio expected of one
//!   rigid body from the leverage the side's own fit had, plus the median's spread); a union
//!   that fails the level but passes the seed's γc = 2 is refitted with full effort from each
//!   side's motion before it is judged;
//! - the union holding the main body is fitted with `fixed_in_world`;
//! - segments the rigid stage could not solve take no part: their points are unlabeled.
//!
//! The decision logic runs against the [`Fitter`] trait ([`merge_with`]), so it is testable
//! with any optimizer; [`run`] uses asfm-rigid.
//!
//! ```
//! use asfm_types::{NoProgress, Segmentation};
//! // A small fly-by; the true parts as segments, the main body cut in two interleaved halves.
//! let sim = asfm_sim::Params { route: asfm_sim::Route::Flyby, frames: 20, points: 400,
//!     ..asfm_sim::Params::default() };
//! let scene = asfm_sim::run(&asfm_sim::Input::default(), &sim, &NoProgress).unwrap();
//! let (obs, truth) = (&scene.observations, &scene.truth);
//! let parts = truth.parts.len();
//! let labels = (0..obs.points())
//!     .map(|p| match truth.point_part[p] {
//!         0 if p % 2 == 1 => Some(parts), // the second half of the main body
//!         part => Some(part),
//!     })
//!     .collect();
//! let seg = Segmentation { labels, segments: parts + 1, main_body: Some(0), method: "example".into() };
//! let rs = asfm_rayspace::run(&asfm_rayspace::Input { observations: obs, noise_px: Some(0.5) },
//!     &asfm_rayspace::Params::default(), &NoProgress).unwrap();
//! let rigid_params = asfm_rigid::Params { init_seeds: 200, ..asfm_rigid::Params::default() };
//! let rigid = asfm_rigid::run(&asfm_rigid::Input { observations: obs, rayspace: &rs,
//!     segmentation: &seg }, &rigid_params, &NoProgress).unwrap();
//! let params = asfm_merge::Params { rigid: rigid_params.clone(),
//!     trial_rigid: asfm_rigid::Params { max_rounds: 5, ..rigid_params },
//!     ..asfm_merge::Params::default() };
//! let merged = asfm_merge::run(&asfm_merge::Input { observations: obs, rayspace: &rs,
//!     segmentation: &seg, rigid: &rigid }, &params, &NoProgress).unwrap();
//! // The two halves of the main body are one rigid body: they merge.
//! let main = merged.segmentation.main_body.unwrap();
//! let halves: Vec<_> = (0..2).map(|p| merged.segmentation.labels[truth.point_part.iter()
//!     .enumerate().position(|(q, &part)| part == 0 && q % 2 == p).unwrap()]).collect();
//! assert_eq!(halves, vec![Some(main), Some(main)]);
//! assert!(merged.segmentation.segments < seg.segments);
//! ```
#![deny(missing_docs)]

pub mod adjacency;
pub mod fitter;
pub mod level;
mod process;
pub mod reassign;

pub use fitter::{Effort, Fitter};
pub use process::merge_with;

use asfm_types::{Merged, Observations, Progress, PxLevel, RaySpace, RigidBodies, Segmentation};
use serde::{Deserialize, Serialize};

/// Bump when the output changes for the same input (11: a dissolved component's point goes to
/// a moving component that explains it before the fixed main body; 12: the dissolving test
/// compares with the component's own residuals corrected for its motion's degrees of freedom;
/// 13: the per-side test's level is derived from each side's counts, γc = "auto"; 14: a pair
/// is decided at a start, by a probe, or by the trial, whichever settles it first, and the
/// undecided band is refitted with trial effort instead of full effort; 15: a point whose
/// motion fits several components equally goes to the one whose confidently assigned points
/// lie nearest; 16: a pair whose sides hold the sides of a pair rejected clearly between
/// two bodies fitted at the noise level is rejected without a fit).
pub const STAGE_VERSION: u32 = 16;

/// The rigid-body optimizer's parameters (asfm-rigid's `Params`).
#[cfg(feature = "rigid")]
pub use asfm_rigid::Params as RigidParams;

/// Placeholder for asfm-rigid's `Params` while that crate is not built in (feature `rigid`).
#[cfg(not(feature = "rigid"))]
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RigidParams {}

/// The reduced-effort rigid parameters of the merge trials.
#[cfg(not(feature = "rigid"))]
fn trial_rigid_default() -> RigidParams {
    RigidParams {}
}

/// The reduced-effort rigid parameters of the merge trials: asfm-rigid's defaults with 500
/// instead of 5 000 initialization seeds (used only when a warm start is off or fails), at
/// most 5 instead of 20 rounds of 30 instead of 100 Levenberg-Marquardt iterations, and a
/// relative cost tolerance of 10⁻⁶ instead of 10⁻⁹ (λrb adaptation and outlier rejection
/// unchanged). A union that is one rigid body converges from the warm start in 15-50
/// iterations; one that is not used to spend up to 500 iterations (6-37 s) proving it. The
/// rounds matter more than their length: with 3 rounds a sparse scene (800 points, 50
/// frames) left a panel in two pieces, because the λrb adaptation and the outlier decisions
/// of the later rounds are what let a true union's rejected sightings back in.
#[cfg(feature = "rigid")]
pub fn trial_rigid_default() -> RigidParams {
    RigidParams {
        init_seeds: 500,
        max_rounds: 5,
        round_iterations: 30,
        cost_tolerance: 1e-6,
        ..RigidParams::default()
    }
}

/// Which cost of a fitted body the merge test compares (γc × the mean of the two).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MergeCost {
    /// The default (stage version 6): each side must stay explained. With `c(X on S)` the
    /// median over the points S of body X's per-point mean squared reprojection error (every
    /// sighting in X's frames, stage version 13), the pair merges when both
    /// `c(union on a) / c(a on a)` and `c(union on b) / c(b on b)` are below their levels
    /// (derived per side under `gamma_c = "auto"`, [`level`]). The log's `cost_a`, `cost_b`
    /// are `c(a on a)`, `c(b on b)`, `cost_union` and `threshold` the ratio and level of the
    /// side closer to failing. Medians ignore a segment's own few foreign points; a small segment a
    /// wrong union rejects as outliers makes its own side's ratio large. Why the default: the
    /// seed's test compares the union with the mean of the two costs, so a side that is not
    /// rigid (a segment mixing two parts) raises its own threshold and merges anywhere; on
    /// the fly-by (k = 10) such a segment took the arm base into the main body (5 of 6 parts,
    /// misclassification 21 %), with this test 6 / 6 parts, the true tree and 4.8 %; with
    /// k = 22 the fly-by meets every threshold of issue 11 (docs/method/merge.md). NMC seeds
    /// 1-5 give the same merges either way.
    PerSide,
    /// The mean over all points, outliers included, of the squared per-point reprojection RMS
    /// (pixels²). Experimental: the rigid optimizer rejects the points a wrong union cannot
    /// explain as outliers, which hides them from its own cost; counting them keeps a small
    /// moving segment from being swallowed by a large one.
    AllPoints,
    /// Seed 001 as written: `asfm_rigid::normalized_cost`, total cost (inliers only) per
    /// scalar residual, compared with γc × the mean of the two.
    Normalized,
}

/// The artifacts merge reads.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    /// The tracks and cameras.
    pub observations: &'a Observations,
    /// Ray-space estimates (the rigid optimizer's translation init).
    pub rayspace: &'a RaySpace,
    /// The over-segmentation.
    pub segmentation: &'a Segmentation,
    /// One rigid body per segment.
    pub rigid: &'a RigidBodies,
}

/// Parameters of the merge stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// γc, the level of the cost ratio below which a pair merges: `"auto"` (default) or a
    /// number > 0 (seed 001: 2.0, 200 %). With the default `per_side` cost, `"auto"` derives
    /// each side's level from its counts of points, sightings and frames at significance
    /// [`Params::merge_alpha`] ([`level`]); with the other costs it is the seed's 2.
    pub gamma_c: PxLevel,
    /// A union that fails the derived level with a cost ratio below this is fitted again
    /// with the trial parameters, once from each side's motion alone, before it is judged
    /// (the trial starts from the better-looking side and can stop in a wrong minimum). Above it a trial's failure
    /// is taken as final. A bound on work, not a test: > 1. Default 4 (docs/method/merge.md
    /// has its measured sensitivity).
    pub refit_below: f64,
    /// α of the derived per-side level: the chance that a side that truly moves with the
    /// other fails the test, in (0, 1). Default 10⁻³.
    pub merge_alpha: f64,
    /// How many closest components per adjacency matrix each component tries, ≥ 1. Default 2
    /// (seed 001).
    pub nearest_per_matrix: usize,
    /// Pairs seen together in fewer frames have no adjacency and are never tried, ≥ 1.
    /// Default 3.
    pub min_common_frames: usize,
    /// The minimum-point-distance matrix looks at this many evenly spaced common frames at
    /// most, ≥ 1. Default 20.
    pub distance_frames: usize,
    /// Upper bound on the merge rounds, ≥ 1. Default 100 (one round usually merges several
    /// pairs; 22 segments need far fewer).
    pub max_rounds: usize,
    /// Refit every merged component once with [`Params::rigid`] at the end. Default true.
    pub refit_merged: bool,
    /// The cost the test compares: `per_side` (default), the seed's `normalized`, or the
    /// experimental `all_points`; see [`MergeCost`].
    pub merge_cost: MergeCost,
    /// Two components are tried only when their closest points (over the sampled common
    /// frames) are at most this many point spacings apart (the spacing: the median distance
    /// of a point to its nearest neighbour in its own segment). Unitless, > 0; `inf` tries
    /// every nominated pair as the seed does. Default 4: segments of one part touch (their gap
    /// is about one spacing), while two panels turned by one drive move as one rigid body
    /// and would merge by cost alone.
    pub max_gap_spacings: f64,
    /// Start every union fit from the two sides' fitted motions (and the final refit from
    /// the trial's union) instead of asfm-rigid's scaled-orthographic seeds. Default true:
    /// the question a trial asks is "does b move with a?", and a start at a's (or b's)
    /// motion answers it in a few iterations (docs/method/merge.md has the timings).
    pub warm_start: bool,
    /// Rounds of point reassignment after merging ([`reassign`]): every point that another
    /// component's motion explains significantly better (at [`Params::merge_alpha`],
    /// [`reassign::point_level`]) moves there, and the changed components are refitted. 0
    /// turns it off. Default 3.
    pub reassign_rounds: usize,
    /// The noise level of the dissolving test: a point is explained at the noise level when
    /// its residual scale ([`reassign::PointScore`]) is at most this many times the median
    /// scale over every component's own points. Unitless, > 0. Default 1.5.
    pub reassign_outlier_factor: f64,
    /// Points with fewer sightings are never moved (their residual scale says too little),
    /// ≥ 2. Default 6.
    pub reassign_min_sightings: usize,
    /// ... over at least this share of its sightings (the frames the other component has a
    /// pose for), in (0, 1]. Default 0.9.
    pub reassign_min_coverage: f64,
    /// The full rigid-body parameters (final refits). Default: asfm-rigid's defaults.
    pub rigid: RigidParams,
    /// The reduced-effort rigid-body parameters of the merge trials. Default: asfm-rigid's
    /// defaults with fewer initialization seeds and iterations (docs/method/merge.md).
    pub trial_rigid: RigidParams,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            gamma_c: PxLevel::Auto,
            merge_alpha: 1e-3,
            refit_below: 4.0,
            nearest_per_matrix: 2,
            min_common_frames: 3,
            distance_frames: 20,
            max_rounds: 100,
            refit_merged: true,
            merge_cost: MergeCost::PerSide,
            warm_start: true,
            max_gap_spacings: 4.0,
            reassign_rounds: 3,
            reassign_outlier_factor: 1.5,
            reassign_min_sightings: 6,
            reassign_min_coverage: 0.9,
            rigid: RigidParams::default(),
            trial_rigid: trial_rigid_default(),
        }
    }
}

fn bad(field: &str, problem: String) -> Error {
    Error::InvalidParam {
        field: field.into(),
        problem,
    }
}

impl Params {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        if self.max_gap_spacings.is_nan() || self.max_gap_spacings <= 0.0 {
            return Err(bad(
                "max_gap_spacings",
                format!(
                    "must be > 0 (inf to try every pair), is {}",
                    self.max_gap_spacings
                ),
            ));
        }
        if !(self.reassign_outlier_factor.is_finite() && self.reassign_outlier_factor > 0.0) {
            return Err(bad(
                "reassign_outlier_factor",
                format!(
                    "must be a positive finite factor, is {}",
                    self.reassign_outlier_factor
                ),
            ));
        }
        let v = self.reassign_min_coverage;
        if !(v > 0.0 && v <= 1.0) {
            return Err(bad(
                "reassign_min_coverage",
                format!("must be in (0, 1], is {v}"),
            ));
        }
        if self.reassign_min_sightings < 2 {
            return Err(bad(
                "reassign_min_sightings",
                format!("must be at least 2, is {}", self.reassign_min_sightings),
            ));
        }
        if let Some(problem) = self.gamma_c.problem() {
            return Err(bad("gamma_c", problem));
        }
        if self.refit_below.is_nan() || self.refit_below <= 1.0 {
            return Err(bad(
                "refit_below",
                format!("must be a ratio > 1, is {}", self.refit_below),
            ));
        }
        if !(self.merge_alpha > 0.0 && self.merge_alpha < 1.0) {
            return Err(bad(
                "merge_alpha",
                format!("must be in (0, 1), is {}", self.merge_alpha),
            ));
        }
        #[cfg(feature = "rigid")]
        {
            self.rigid
                .validate()
                .map_err(|e| bad("rigid", e.to_string()))?;
            self.trial_rigid
                .validate()
                .map_err(|e| bad("trial_rigid", e.to_string()))?;
        }
        for (field, v) in [
            ("nearest_per_matrix", self.nearest_per_matrix),
            ("min_common_frames", self.min_common_frames),
            ("distance_frames", self.distance_frames),
            ("max_rounds", self.max_rounds),
        ] {
            if v == 0 {
                return Err(bad(field, "must be at least 1, is 0".into()));
            }
        }
        Ok(())
    }
}

/// Errors of the merge stage.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter makes no sense.
    #[error("merge: invalid parameter `{field}`: {problem}")]
    InvalidParam {
        /// The field name.
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// The input artifacts disagree with each other.
    #[error("merge: bad input: {0}")]
    BadInput(String),
}

/// Runs the merge stage with the asfm-rigid optimizer.
#[cfg(feature = "rigid")]
pub fn run(input: &Input<'_>, params: &Params, progress: &dyn Progress) -> Result<Merged, Error> {
    let fitter = fitter::RigidFitter {
        observations: input.observations,
        rayspace: input.rayspace,
        full: &params.rigid,
        trial: &params.trial_rigid,
        probe: asfm_rigid::Params {
            max_rounds: 1,
            ..params.trial_rigid.clone()
        },
        rest: asfm_rigid::Params {
            max_rounds: params.trial_rigid.max_rounds.saturating_sub(1).max(1),
            ..params.trial_rigid.clone()
        },
        cost: params.merge_cost,
    };
    merge_with(
        input.observations.points(),
        input.segmentation,
        input.rigid,
        params,
        &fitter,
        progress,
    )
}

/// Runs the merge stage with any [`Fitter`] (the form tests use).
pub fn run_with_fitter(
    input: &Input<'_>,
    params: &Params,
    fitter: &dyn Fitter,
    progress: &dyn Progress,
) -> Result<Merged, Error> {
    merge_with(
        input.observations.points(),
        input.segmentation,
        input.rigid,
        params,
        fitter,
        progress,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validate_names_the_bad_field() {
        let p = Params {
            gamma_c: PxLevel::Px(-1.0),
            ..Params::default()
        };
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("gamma_c"), "{e}");
        let p = Params {
            distance_frames: 0,
            ..Params::default()
        };
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .contains("distance_frames")
        );
        assert!(Params::default().validate().is_ok());
    }
}
