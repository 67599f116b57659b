//! The values evaluate reports for this stage (`rayspace.*` keys), scored against the truth.
//!
//! - `stationary_precision`: of the points flagged stationary, the fraction on the truth's
//!   root part (the main body);
//! - `stationary_recall`: of the root-part points seen at least twice, the fraction flagged
//!   stationary (a point seen fewer than twice cannot be classified and is left out of both);
//! - `static_point_error_median`: over root-part points seen at least twice, the median of
//!   each point's mean distance ‖S_ip − S_ip^true‖ over its sightings, units;
//! - `moving_point_error_median`: the same over points of the other (moving) parts.
//!
//! A value is `None` when its set is empty or the truth has no 3D positions.

use crate::median;
use asfm_types::{GroundTruth, RaySpace, RayStatus};
use std::collections::BTreeMap;

/// Stage metrics of a [`RaySpace`] against a [`GroundTruth`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RaySpaceMetrics {
    /// Fraction of flagged-stationary points that are on the root part.
    pub stationary_precision: Option<f64>,
    /// Fraction of root-part points (seen ≥ 2 times) that are flagged stationary.
    pub stationary_recall: Option<f64>,
    /// Median over root-part points of the mean 3D error of their estimates, units.
    pub static_point_error_median: Option<f64>,
    /// Median over moving-part points of the mean 3D error of their estimates, units.
    pub moving_point_error_median: Option<f64>,
    /// The moving-point error median of each non-root part, by the part's name, units.
    pub moving_point_error_median_by_part: BTreeMap<String, Option<f64>>,
    /// Number of points flagged stationary.
    pub flagged_stationary: usize,
    /// Number of root-part points seen at least twice.
    pub root_points: usize,
}

impl RaySpaceMetrics {
    /// The metrics as `(key, value)` pairs with the `rayspace.` prefix evaluate uses.
    pub fn keyed(&self) -> Vec<(String, Option<f64>)> {
        let mut out = vec![
            (
                "rayspace.stationary_precision".to_string(),
                self.stationary_precision,
            ),
            (
                "rayspace.stationary_recall".to_string(),
                self.stationary_recall,
            ),
            (
                "rayspace.static_point_error_median".to_string(),
                self.static_point_error_median,
            ),
            (
                "rayspace.moving_point_error_median".to_string(),
                self.moving_point_error_median,
            ),
        ];
        for (name, v) in &self.moving_point_error_median_by_part {
            out.push((format!("rayspace.moving_point_error_median.{name}"), *v));
        }
        out
    }
}

fn ratio(num: usize, den: usize) -> Option<f64> {
    (den > 0).then(|| num as f64 / den as f64)
}

/// Scores a rayspace artifact against the truth (stationary = on the truth's root part; errors
/// in model units against [`GroundTruth::point_in_w`]). Points beyond the truth's size are
/// ignored.
pub fn stage_metrics(rayspace: &RaySpace, truth: &GroundTruth) -> RaySpaceMetrics {
    let root = truth.root_part;
    let has_3d = truth.points_in_part.is_some() && truth.w_from_part.is_some();
    let frames = truth.frames().unwrap_or(0);
    let mut flagged = 0usize;
    let mut flagged_root = 0usize;
    let mut root_points = 0usize;
    let mut static_err = Vec::new();
    let mut moving_err = Vec::new();
    let mut by_part: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    for (p, r) in rayspace.points.iter().enumerate().take(truth.points()) {
        if r.status != RayStatus::Ok {
            continue;
        }
        let on_root = truth.point_part[p] == root;
        if r.stationary {
            flagged += 1;
            flagged_root += usize::from(on_root);
        }
        root_points += usize::from(on_root);
        if !has_3d || r.estimates.is_empty() {
            continue;
        }
        let errs: Vec<f64> = r
            .estimates
            .iter()
            .filter(|e| e.frame < frames)
            .filter_map(|e| truth.point_in_w(e.frame, p).map(|t| (e.p_in_w - t).norm()))
            .collect();
        if errs.is_empty() {
            continue;
        }
        let mean = errs.iter().sum::<f64>() / errs.len() as f64;
        if on_root {
            static_err.push(mean);
        } else {
            moving_err.push(mean);
            by_part.entry(truth.point_part[p]).or_default().push(mean);
        }
    }
    let moving_point_error_median_by_part = truth
        .parts
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != root)
        .map(|(i, part)| {
            let v = by_part.get_mut(&i).and_then(|v| median(v));
            (part.name.clone(), v)
        })
        .collect();
    RaySpaceMetrics {
        stationary_precision: ratio(flagged_root, flagged),
        stationary_recall: ratio(flagged_root, root_points),
        static_point_error_median: median(&mut static_err),
        moving_point_error_median: median(&mut moving_err),
        moving_point_error_median_by_part,
        flagged_stationary: flagged,
        root_points,
    }
}
