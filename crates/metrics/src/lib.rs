//! # asfm-metrics: the evaluate stage, the oracles, and the test comparator library
//!
//! **Takes** whatever a run folder holds: the [`Observations`] always, and optionally the
//! [`GroundTruth`], [`RaySpace`], [`Segmentation`], [`RigidBodies`], [`Merged`],
//! [`KinematicChain`], [`ArticulatedModel`] and [`Factorization`], plus the stage timings.
//! **Gives** an [`Evaluation`]: every key of [`KEYS`] (and `timing_s.<stage>`), `None` where
//! the run does not have what the metric needs, with notes saying why and what was unmatched.
//!
//! **Implements** seed 001 "Evaluate results": the normalized reconstruction error E3D
//! (eq. 21, [`recon::e3d`]); the joint errors Eâ, EJ, Eφrange, Eφ̇ (eqs. 22-26,
//! [`joints::joint_errors`]); the workspace coverage Pwc, Pwoc, Pgc (eqs. 27-29,
//! [`workspace`]).
//!
//! **Our choices** (see `docs/method/metrics.md`):
//! - found parts are matched to true parts by a maximum-weight assignment on shared points
//!   (Kuhn-Munkres from the `pathfinding` crate, [`matching`]); every metric uses that one
//!   matching; a found joint is the joint of its child part, so joints are matched through
//!   their child parts; unmatched parts and joints are counted in the notes;
//! - segmentation scores beside the seed's: purity (always of the segmentation before
//!   merging), misclassification after matching, adjusted Rand index, parts found, main-body
//!   precision and recall (of the merged segmentation when there is one);
//! - rayspace scores: precision and recall of the stationary flag against the root part, and
//!   the median over points of the mean 3D error of the per-sighting estimates;
//! - E3D over the points recovered **and seen** in each frame; reprojection RMS measured anew
//!   from the observations for any source (model, merged or rigid bodies), skipping the
//!   truth's gross-outlier sightings;
//! - the recovered angle's sign is aligned with the truth's through the axis direction in w
//!   before rates are compared (a range does not depend on sign or offset);
//! - the workspace grid is fixed by the truth's swept volume, the sweep is the full product of
//!   a part's path joints in Y steps, hulls of neighbouring configurations ([`workspace`]);
//! - an affine factorization (`factor.asfm`) is scored by each segment's shape error after the
//!   best similarity, the better of the shape and its mirror (`factor.e3d`, [`factor`]).
//!
//! **Comparators** ([`compare`]): functions other crates' tests call; they return a
//! [`compare::Mismatch`] whose lines name the part or joint that is off and by how much.
//!
//! ```
//! use asfm_metrics::{oracle_model, oracle_segmentation, run, Input, Params};
//! let sim = asfm_sim::Params { frames: 8, points: 300, ..Default::default() };
//! let out = asfm_sim::run(&asfm_sim::Input::default(), &sim, &asfm_types::NoProgress).unwrap();
//! let (obs, truth) = (&out.observations, &out.truth);
//! let seg = oracle_segmentation(truth);
//! let model = oracle_model(truth).unwrap();
//! let timings = Default::default();
//! let input = Input {
//!     truth: Some(truth), segmentation: Some(&seg), model: Some(&model),
//!     ..Input::new(obs, &timings)
//! };
//! let params = Params { grid_m: 16, sweep_steps: 3, ..Params::default() };
//! let eval = run(&input, &params, &asfm_types::NoProgress).unwrap();
//! assert_eq!(eval.get("reconstruction.e3d"), Some(0.0));
//! assert_eq!(eval.get("workspace.pgc"), Some(1.0));
//! assert_eq!(eval.get("segmentation.ari"), Some(1.0));
//! ```
#![deny(missing_docs)]

pub mod compare;
pub mod factor;
pub mod joints;
pub mod matching;
pub mod oracle;
pub mod recon;
pub mod segmentation;
pub mod workspace;

pub use oracle::{oracle_chain, oracle_merged, oracle_model, oracle_rigid, oracle_segmentation};

use asfm_types::{
    ArticulatedModel, Artifact, Evaluation, Factorization, GroundTruth, JointKind, KinematicChain,
    Merged, Observations, PointIdx, Progress, RaySpace, RayStatus, RigidBodies, Segmentation,
};
use std::collections::BTreeMap;

/// Bump when the output changes for the same input.
/// v5: parts more than three joints deep are swept at fewer steps per joint
/// (`workspace::steps_at_depth`).
pub const STAGE_VERSION: u32 = 6;

/// Every metric key evaluate writes (besides `timing_s.<stage>`), in table order.
pub const KEYS: &[&str] = &[
    "segmentation.points",
    "segmentation.purity",
    "segmentation.misclassification",
    "segmentation.ari",
    "segmentation.parts_found",
    "segmentation.parts_truth",
    "segmentation.main_body_precision",
    "segmentation.main_body_recall",
    "screen.noise_px",
    "screen.noise_ratio",
    "screen.rejected",
    "screen.outlier_precision",
    "screen.outlier_recall",
    "rayspace.stationary_precision",
    "rayspace.stationary_recall",
    "rayspace.static_point_error_median",
    "rayspace.moving_point_error_median",
    "cameras.given_attitude_error_deg",
    "cameras.refined_attitude_error_deg",
    "cameras.given_position_error",
    "cameras.refined_position_error",
    "cameras.given_pixel_error_px",
    "cameras.refined_pixel_error_px",
    "reconstruction.e3d",
    "reconstruction.reprojection_rms_px",
    "reconstruction.scene_size",
    "chain.joints_found",
    "chain.joints_truth",
    "chain.joints_matched",
    "chain.tree_correct",
    "joints.axis_error_deg",
    "joints.location_error",
    "joints.angle_range_error_deg",
    "joints.angle_rate_error_deg",
    "joints.axis_covered",
    "joints.location_covered",
    "joints.range_covered",
    "workspace.pwc",
    "workspace.pwoc",
    "workspace.pgc",
    "factor.segments",
    "factor.e3d",
    "factor.e3d_worst_segment",
    "factor.mirrored_segments",
    "factor.rms_px",
];

/// What a metric's value is, so that readers of `evaluation.json` get integers for counts and
/// booleans for flags (the [`Evaluation`] artifact stores every value as `f64`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MetricKind {
    /// A number of points, parts, joints or segments: a non-negative integer.
    Count,
    /// A yes/no result stored as 1.0 / 0.0.
    Flag,
    /// A real number (a fraction, an error, a time).
    Real,
}

/// The counts among [`KEYS`].
pub const COUNT_KEYS: &[&str] = &[
    "segmentation.points",
    "screen.rejected",
    "segmentation.parts_found",
    "segmentation.parts_truth",
    "chain.joints_found",
    "chain.joints_truth",
    "chain.joints_matched",
    "factor.segments",
    "factor.mirrored_segments",
];

/// The flags among [`KEYS`].
pub const FLAG_KEYS: &[&str] = &["chain.tree_correct"];

/// The kind of the metric `key` (any key not in [`COUNT_KEYS`] or [`FLAG_KEYS`] is real,
/// `timing_s.<stage>` included).
pub fn metric_kind(key: &str) -> MetricKind {
    if COUNT_KEYS.contains(&key) {
        MetricKind::Count
    } else if FLAG_KEYS.contains(&key) {
        MetricKind::Flag
    } else {
        MetricKind::Real
    }
}

/// What evaluate reads: everything optional but the observations.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    /// The tracks and cameras.
    pub observations: &'a Observations,
    /// The truth (without it only counts and timings are filled).
    pub truth: Option<&'a GroundTruth>,
    /// Screen output: the noise estimate and the rejected sightings (the model is scored
    /// against the tracks without them).
    pub screen: Option<&'a asfm_types::TrackScreen>,
    /// Rayspace output.
    pub rayspace: Option<&'a RaySpace>,
    /// Segment output (before merging).
    pub segmentation: Option<&'a Segmentation>,
    /// Rigid output.
    pub rigid: Option<&'a RigidBodies>,
    /// Merge output.
    pub merged: Option<&'a Merged>,
    /// Chain output (over the merged components, or the segments when there is no merge).
    pub chain: Option<&'a KinematicChain>,
    /// Articulate output.
    pub model: Option<&'a ArticulatedModel>,
    /// Factor output (affine path): each segment's shape error after the best similarity
    /// ([`factor`]).
    pub factor: Option<&'a Factorization>,
    /// Wall time of each stage, seconds, by stage name.
    pub timings_s: &'a BTreeMap<String, f64>,
}

impl<'a> Input<'a> {
    /// An input with only the observations and timings (the rest `None`).
    pub fn new(observations: &'a Observations, timings_s: &'a BTreeMap<String, f64>) -> Self {
        Self {
            observations,
            truth: None,
            screen: None,
            rayspace: None,
            segmentation: None,
            rigid: None,
            merged: None,
            chain: None,
            model: None,
            factor: None,
            timings_s,
        }
    }
}

/// Parameters of evaluate.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Workspace grid points per axis m (M = m³), in [2, 200]. Default 40 (seed 001 names m,
    /// not its value).
    pub grid_m: usize,
    /// Steps Y through each joint's range in the workspace sweep, in [1, 60]. Default 10 (the
    /// seed does not give Y).
    pub sweep_steps: usize,
    /// Padding of the workspace grid around the truth's swept volume, as a fraction of its
    /// largest extent on every side, in [0, 1]. Default 0.1.
    pub grid_padding: f64,
    /// Whether to compute the workspace metrics at all (they cost about a second). Default
    /// true.
    pub workspace: bool,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            grid_m: 40,
            sweep_steps: 10,
            grid_padding: 0.1,
            workspace: true,
        }
    }
}

impl Params {
    /// Checks every field's range; the error names the bad field.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field: &str, problem: String| {
            Err(Error::InvalidParam {
                field: field.into(),
                problem,
            })
        };
        if !(2..=200).contains(&self.grid_m) {
            return bad("grid_m", format!("must be in [2, 200], is {}", self.grid_m));
        }
        if !(1..=60).contains(&self.sweep_steps) {
            return bad(
                "sweep_steps",
                format!("must be in [1, 60], is {}", self.sweep_steps),
            );
        }
        if !(0.0..=1.0).contains(&self.grid_padding) {
            return bad(
                "grid_padding",
                format!("must be in [0, 1], is {}", self.grid_padding),
            );
        }
        Ok(())
    }
}

/// Errors of evaluate.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter is out of range.
    #[error("evaluate: invalid parameter `{field}`: {problem}")]
    InvalidParam {
        /// The field.
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// The artifacts disagree with each other (sizes) or lack what is asked of them.
    #[error("evaluate: bad input: {0}")]
    BadInput(String),
}

/// Everything evaluate computed, beyond the flat metrics: the matchings, per-joint errors and
/// the workspace grids (for figures and for the comparators).
#[derive(Debug, Clone)]
pub struct Report {
    /// The metrics artifact.
    pub evaluation: Evaluation,
    /// Scores of the segmentation used (merged when present).
    pub segmentation: Option<segmentation::SegmentationScores>,
    /// Per-joint errors of the model.
    pub joints: Option<joints::JointErrors>,
    /// The workspace grids and scores.
    pub workspace: Option<workspace::Workspace>,
}

/// Runs evaluate: fills every key of [`KEYS`] (`None` when the input is missing).
pub fn run(
    input: &Input<'_>,
    params: &Params,
    progress: &dyn Progress,
) -> Result<Evaluation, Error> {
    run_detailed(input, params, progress).map(|r| r.evaluation)
}

/// The screen's figures: σ̂ (and its ratio to the truth's σ), the rejected count, and the
/// rejections' precision and recall against the truth's gross outliers (when it has any).
pub fn screen_metrics(
    ev: &mut Evaluation,
    sc: &asfm_types::TrackScreen,
    truth: Option<&GroundTruth>,
) {
    ev.set("screen.noise_px", Some(sc.noise.sigma_px));
    ev.set("screen.rejected", count(sc.rejected.len()));
    let Some(t) = truth else { return };
    ev.set(
        "screen.noise_ratio",
        t.noise_px
            .filter(|s| *s > 0.0)
            .map(|s| sc.noise.sigma_px / s),
    );
    let outliers: std::collections::BTreeSet<(usize, usize)> = t.outliers.iter().copied().collect();
    let hits = sc
        .rejected
        .iter()
        .filter(|r| outliers.contains(&(r.frame, r.point)))
        .count();
    if !outliers.is_empty() {
        ev.set(
            "screen.outlier_recall",
            Some(hits as f64 / outliers.len() as f64),
        );
        ev.set(
            "screen.outlier_precision",
            (!sc.rejected.is_empty()).then(|| hits as f64 / sc.rejected.len() as f64),
        );
    }
}

/// RMS over the frames of the attitude error (the angle of `R_true R_est⁻¹`, degrees) and of
/// the camera-center error (units); `None` when the lengths differ or there is no frame.
pub fn pose_errors(
    est: &[asfm_types::geom::Iso3],
    truth: &[asfm_types::geom::Iso3],
) -> (Option<f64>, Option<f64>) {
    if est.len() != truth.len() || est.is_empty() {
        return (None, None);
    }
    let n = est.len() as f64;
    let (mut a2, mut c2) = (0.0, 0.0);
    for (e, t) in est.iter().zip(truth) {
        a2 += (t.rotation * e.rotation.inverse())
            .angle()
            .to_degrees()
            .powi(2);
        c2 += (t.translation.vector - e.translation.vector).norm_squared();
    }
    (Some((a2 / n).sqrt()), Some((c2 / n).sqrt()))
}

/// RMS over frames and the truth's main-body points of the pixel displacement between the
/// true camera and the estimated one (the intrinsics of `cams`): what a pose error does to
/// the image of the body. `None` without 3D truth.
pub fn pose_pixel_error(
    cams: &[asfm_types::Camera],
    est: &[asfm_types::geom::Iso3],
    truth_poses: &[asfm_types::geom::Iso3],
    truth: &GroundTruth,
) -> Option<f64> {
    truth.points_in_part.as_ref()?;
    let (mut sum, mut n) = (0.0, 0usize);
    for (f, ((cam, e), t)) in cams.iter().zip(est).zip(truth_poses).enumerate() {
        let cam_t = asfm_types::Camera {
            w_from_cam: *t,
            ..cam.clone()
        };
        let cam_e = asfm_types::Camera {
            w_from_cam: *e,
            ..cam.clone()
        };
        for p in 0..truth.points() {
            if truth.point_part[p] != truth.root_part {
                continue;
            }
            let Some(s) = truth.point_in_w(f, p) else {
                continue;
            };
            if let (Some(a), Some(b)) = (cam_t.project(&s), cam_e.project(&s)) {
                sum += (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
                n += 1;
            }
        }
    }
    (n > 0).then(|| (sum / n as f64).sqrt())
}

fn count(x: usize) -> Option<f64> {
    Some(x as f64)
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// Found parts (point groups), their parents, and where they came from.
type FoundTree = (Vec<Vec<PointIdx>>, Vec<Option<usize>>, &'static str);

/// The found parts (point groups) and their parents, from the model or else the chain over
/// the merged (else raw) segmentation.
fn found_tree(input: &Input<'_>) -> Option<FoundTree> {
    if let Some(m) = input.model {
        return Some((
            m.parts.iter().map(|p| p.points.clone()).collect(),
            m.parts.iter().map(|p| p.parent).collect(),
            "model",
        ));
    }
    let chain = input.chain?;
    let seg = input
        .merged
        .map(|m| &m.segmentation)
        .or(input.segmentation)?;
    let mut groups = segmentation::groups(seg);
    groups.resize(chain.components.max(groups.len()), Vec::new());
    let mut parents = chain.parent.clone();
    parents.resize(groups.len(), None);
    Some((groups, parents, "chain"))
}

/// Runs evaluate and keeps the details (matchings, joint errors, workspace grids).
pub fn run_detailed(
    input: &Input<'_>,
    params: &Params,
    progress: &dyn Progress,
) -> Result<Report, Error> {
    params.validate()?;
    let mut obs = input.observations;
    if let Some(t) = input.truth
        && t.points() != obs.points()
    {
        return Err(Error::BadInput(format!(
            "the truth has {} points, the observations {}",
            t.points(),
            obs.points()
        )));
    }
    // Every artifact is checked for internal consistency first, so that no index below can
    // fall outside its vectors (the artifacts may come from files).
    let bad = |e: asfm_types::ValidationError| Error::BadInput(e.to_string());
    obs.validate().map_err(bad)?;
    for v in [
        input.truth.map(|a| a.validate()),
        input.screen.map(|a| a.validate()),
        input.rayspace.map(|a| a.validate()),
        input.segmentation.map(|a| a.validate()),
        input.rigid.map(|a| a.validate()),
        input.merged.map(|a| a.validate()),
        input.chain.map(|a| a.validate()),
        input.model.map(|a| a.validate()),
    ]
    .into_iter()
    .flatten()
    {
        v.map_err(bad)?;
    }
    if let Some(m) = input.model
        && let Some(t) = input.truth.and_then(|t| t.frames())
        && !m.w_from_part.is_empty()
        && m.w_from_part.len() != t
    {
        return Err(Error::BadInput(format!(
            "the model has {} frames, the truth {t}",
            m.w_from_part.len()
        )));
    }
    // The stages after screen saw the tracks without its rejections; the model is scored
    // against those.
    let screened_obs;
    if let Some(sc) = input.screen {
        screened_obs = sc.apply(obs);
        obs = &screened_obs;
    }
    // A model fitted to refined cameras is scored with them.
    let refined_obs;
    if let Some(r) = input.rayspace.and_then(|r| r.refinement.as_ref())
        && obs.has_cameras()
    {
        if r.cameras.len() != obs.frames() {
            return Err(Error::BadInput(format!(
                "the rayspace's refined cameras are {}, the observations have {} frames",
                r.cameras.len(),
                obs.frames()
            )));
        }
        refined_obs = Observations {
            cameras: Some(r.cameras.clone()),
            ..obs.clone()
        };
        obs = &refined_obs;
    }
    progress.start("evaluate", 5);
    let mut ev = Evaluation::default();
    for k in KEYS {
        ev.set(k, None);
    }
    for (stage, t) in input.timings_s {
        ev.set(&format!("timing_s.{stage}"), Some(*t));
    }
    let truth = input.truth;
    if truth.is_none() {
        ev.notes
            .push("no truth: only counts and timings are available".into());
    }
    if let Some(fac) = input.factor {
        ev.set("factor.segments", count(fac.segments.len()));
        match truth.and_then(|t| factor::score(fac, t)) {
            Some(s) => {
                ev.set("factor.e3d", Some(s.e3d));
                ev.set("factor.e3d_worst_segment", Some(s.e3d_worst_segment));
                ev.set("factor.mirrored_segments", count(s.mirrored_segments));
                ev.set("factor.rms_px", Some(s.rms_px));
                ev.notes.push(format!(
                    "factor: shape error after the best similarity, the better of each shape \
                     and its mirror (depth reversal); mirrored in {} of {} segments",
                    s.mirrored_segments,
                    s.segments.len()
                ));
            }
            None => ev.notes.push(
                "factor: shapes not scored (the truth has no 3D or no segment has three points)"
                    .into(),
            ),
        }
    }
    if let Some(sc) = input.screen {
        screen_metrics(&mut ev, sc, truth);
    }
    let seen: Vec<bool> = (0..obs.points())
        .map(|p| obs.tracks.track_len(p) > 0)
        .collect();

    // Segmentation.
    let seg_used = input.merged.map(|m| &m.segmentation).or(input.segmentation);
    let mut seg_scores = None;
    if let Some(seg) = seg_used {
        ev.set(
            "segmentation.parts_found",
            count(
                segmentation::groups(seg)
                    .iter()
                    .filter(|g| !g.is_empty())
                    .count(),
            ),
        );
        ev.set(
            "segmentation.points",
            count(seg.labels.iter().flatten().count()),
        );
    }
    if let Some(t) = truth {
        ev.set("segmentation.parts_truth", count(t.parts.len()));
        // A slid track is scored as the part of the majority of its sightings.
        let scored;
        let t = if t.slides.is_empty() {
            t
        } else {
            scored = GroundTruth {
                point_part: t.scored_parts(&obs.tracks),
                ..t.clone()
            };
            &scored
        };
        if let Some(raw) = input.segmentation.or(seg_used) {
            ev.set("segmentation.purity", segmentation::purity(raw, t));
        }
        if let Some(seg) = seg_used {
            let s = segmentation::scores(seg, t, &seen);
            ev.set("segmentation.misclassification", Some(s.misclassification));
            ev.set("segmentation.ari", Some(s.ari));
            ev.set("segmentation.main_body_precision", s.main_body_precision);
            ev.set("segmentation.main_body_recall", s.main_body_recall);
            let uf = s.matching.unmatched_found();
            let ut = s.matching.unmatched_truth();
            if !uf.is_empty() || !ut.is_empty() {
                ev.notes.push(format!(
                    "segmentation: unmatched found segments {uf:?}, unmatched true parts {:?}",
                    ut.iter()
                        .map(|&i| t.parts[i].name.as_str())
                        .collect::<Vec<_>>()
                ));
            }
            seg_scores = Some(s);
        }
    }
    progress.advance(1);

    // Rayspace.
    if let (Some(rs), Some(t)) = (input.rayspace, truth) {
        rayspace_metrics(&mut ev, rs, t);
    }
    // Cameras: the given and the refined poses against the true ones.
    if let (Some(cams), Some(true_poses)) = (
        input.observations.cameras.as_ref(),
        truth.and_then(|t| t.w_from_cam.as_ref()),
    ) {
        let given: Vec<_> = cams.iter().map(|c| c.w_from_cam).collect();
        let (a, c) = pose_errors(&given, true_poses);
        ev.set("cameras.given_attitude_error_deg", a);
        ev.set("cameras.given_position_error", c);
        let refined: Vec<_> = obs.cameras.iter().flatten().map(|c| c.w_from_cam).collect();
        let (a, c) = pose_errors(&refined, true_poses);
        ev.set("cameras.refined_attitude_error_deg", a);
        ev.set("cameras.refined_position_error", c);
        if let Some(t) = truth {
            ev.set(
                "cameras.given_pixel_error_px",
                pose_pixel_error(cams, &given, true_poses, t),
            );
            ev.set(
                "cameras.refined_pixel_error_px",
                pose_pixel_error(cams, &refined, true_poses, t),
            );
        }
    }
    progress.advance(1);

    // Reconstruction.
    ev.set(
        "reconstruction.scene_size",
        truth.and_then(recon::scene_size),
    );
    let recon = if let Some(m) = input.model {
        Some(recon::Reconstruction::from_model(m, obs.points()))
    } else if let Some(m) = input.merged {
        Some(recon::Reconstruction::from_bodies(&m.bodies, obs.points()))
    } else {
        input
            .rigid
            .map(|r| recon::Reconstruction::from_bodies(r, obs.points()))
    };
    if let Some(r) = &recon {
        ev.set(
            "reconstruction.reprojection_rms_px",
            recon::reprojection_rms_px(r, obs, truth),
        );
        if let Some(t) = truth {
            ev.set("reconstruction.e3d", recon::e3d(r, t, obs));
        }
        ev.notes.push(format!(
            "reconstruction metrics from the {}{}",
            if input.model.is_some() {
                "model"
            } else if input.merged.is_some() {
                "merged "
            } else {
                "rigid "
            },
            if input.model.is_some() {
                ""
            } else {
                r.source_name()
            }
        ));
    }
    progress.advance(1);

    // Chain and joints.
    let mut joint_errs = None;
    if let Some(t) = truth {
        ev.set("chain.joints_truth", count(t.moving_joints().len()));
    }
    if let Some(m) = input.model {
        ev.set(
            "chain.joints_found",
            count(
                m.joints
                    .iter()
                    .filter(|j| j.kind != JointKind::Rigid)
                    .count(),
            ),
        );
    } else if let Some(c) = input.chain {
        ev.set("chain.joints_found", count(c.edges.len()));
    }
    if let (Some(t), Some((groups, parents, _))) = (truth, found_tree(input)) {
        let pm = matching::match_parts(&groups, t);
        let all_matched = groups.len() == t.parts.len() && pm.matched() == t.parts.len();
        let tree_ok = all_matched
            && (0..groups.len()).all(|i| {
                let ti = pm.found_to_truth[i];
                let tp = parents[i].and_then(|p| pm.found_to_truth.get(p).copied().flatten());
                ti.is_some_and(|ti| t.parts[ti].parent == tp)
            });
        ev.set("chain.tree_correct", Some(if tree_ok { 1.0 } else { 0.0 }));
        if let Some(m) = input.model {
            let je = joints::joint_errors(m, t, &pm);
            ev.set("chain.joints_matched", count(je.matched.len()));
            ev.set("joints.axis_error_deg", je.mean(|j| Some(j.axis_error_deg)));
            ev.set("joints.location_error", je.mean(|j| Some(j.location_error)));
            ev.set(
                "joints.angle_range_error_deg",
                je.mean(|j| Some(j.angle_range_error_deg)),
            );
            ev.set(
                "joints.angle_rate_error_deg",
                je.mean(|j| j.angle_rate_error_deg),
            );
            // How often the reported standard deviation covers the error (a calibrated RMS
            // of a 2-D error covers it in 63-68 % of joints, a 1-D one in 68 %).
            let covered =
                |f: &dyn Fn(&joints::JointError, &asfm_types::ModelJoint) -> Option<bool>| {
                    let v: Vec<bool> = je
                        .matched
                        .iter()
                        .filter_map(|e| f(e, &m.joints[e.found]))
                        .collect();
                    (!v.is_empty())
                        .then(|| v.iter().filter(|x| **x).count() as f64 / v.len() as f64)
                };
            ev.set(
                "joints.axis_covered",
                covered(&|e, j| j.axis_std_rad.map(|s| e.axis_error_deg <= s.to_degrees())),
            );
            ev.set(
                "joints.location_covered",
                covered(&|e, j| j.location_std.map(|s| e.location_error <= s)),
            );
            ev.set(
                "joints.range_covered",
                covered(&|e, j| {
                    j.range_std
                        .map(|s| e.angle_range_error_deg <= s.to_degrees())
                }),
            );
            if !je.unmatched_found.is_empty() || !je.unmatched_truth.is_empty() {
                ev.notes.push(format!(
                    "joints: unmatched model joints {:?}, unmatched true joints {:?}",
                    je.unmatched_found
                        .iter()
                        .filter(|&&j| m.joints[j].kind != JointKind::Rigid)
                        .collect::<Vec<_>>(),
                    je.unmatched_truth
                        .iter()
                        .map(|&j| t.joints[j].name.as_str())
                        .collect::<Vec<_>>()
                ));
            }
            joint_errs = Some(je);
        }
    }
    progress.advance(1);

    // Workspace.
    let mut ws = None;
    if let (Some(t), Some(m), true) = (truth, input.model, params.workspace) {
        match workspace::workspace(t, m, params.grid_m, params.sweep_steps, params.grid_padding) {
            Ok(w) => {
                ev.set("workspace.pwc", Some(w.pwc));
                ev.set("workspace.pwoc", Some(w.pwoc));
                ev.set("workspace.pgc", Some(w.pgc));
                if w.calc_outside_fraction > 0.0 {
                    ev.notes.push(format!(
                        "workspace: {:.1} % of the model's swept vertices lie outside the grid",
                        100.0 * w.calc_outside_fraction
                    ));
                }
                ws = Some(w);
            }
            Err(why) => ev.notes.push(format!("workspace: not computed: {why}")),
        }
    }
    progress.advance(1);
    progress.finish();
    Ok(Report {
        evaluation: ev,
        segmentation: seg_scores,
        joints: joint_errs,
        workspace: ws,
    })
}

/// Rayspace scores: stationary flag against the root part, and the 3D error of the estimates.
fn rayspace_metrics(ev: &mut Evaluation, rs: &RaySpace, t: &GroundTruth) {
    let n = rs.points.len().min(t.points());
    let root = t.root_part;
    let flagged = (0..n).filter(|&p| rs.points[p].stationary).count();
    let flagged_root = (0..n)
        .filter(|&p| rs.points[p].stationary && t.point_part[p] == root)
        .count();
    let root_ok = (0..n)
        .filter(|&p| rs.points[p].status == RayStatus::Ok && t.point_part[p] == root)
        .count();
    ev.set(
        "rayspace.stationary_precision",
        (flagged > 0).then(|| flagged_root as f64 / flagged as f64),
    );
    ev.set(
        "rayspace.stationary_recall",
        (root_ok > 0).then(|| flagged_root as f64 / root_ok as f64),
    );
    let mut stat = Vec::new();
    let mut moving = Vec::new();
    for p in 0..n {
        let pr = &rs.points[p];
        if pr.status != RayStatus::Ok {
            continue;
        }
        let errs: Vec<f64> = pr
            .estimates
            .iter()
            .filter_map(|e| t.point_in_w(e.frame, p).map(|x| (x - e.p_in_w).norm()))
            .collect();
        if errs.is_empty() {
            continue;
        }
        let mean = errs.iter().sum::<f64>() / errs.len() as f64;
        if pr.stationary {
            &mut stat
        } else {
            &mut moving
        }
        .push(mean);
    }
    ev.set("rayspace.static_point_error_median", median(stat));
    ev.set("rayspace.moving_point_error_median", median(moving));
}

/// The table `asfm run` prints at the end: one metric per line, `-` for unavailable.
pub fn table(eval: &Evaluation) -> String {
    let width = eval
        .metrics
        .keys()
        .map(|k| k.len())
        .max()
        .unwrap_or(6)
        .max(6);
    let mut out = format!("{:<width$}  value\n", "metric");
    let mut keys: Vec<&str> = KEYS.to_vec();
    keys.extend(
        eval.metrics
            .keys()
            .map(|k| k.as_str())
            .filter(|k| !KEYS.contains(k)),
    );
    for k in keys {
        let Some(v) = eval.metrics.get(k) else {
            continue;
        };
        let s = match v {
            None => "-".to_string(),
            Some(x) => match metric_kind(k) {
                MetricKind::Count => format!("{x:.0}"),
                MetricKind::Flag => (if *x != 0.0 { "yes" } else { "no" }).to_string(),
                MetricKind::Real => format!("{x:.4}"),
            },
        };
        out.push_str(&format!("{k:<width$}  {s}\n"));
    }
    for n in &eval.notes {
        out.push_str(&format!("note: {n}\n"));
    }
    out
}
