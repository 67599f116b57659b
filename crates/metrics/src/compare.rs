//! Comparators for other crates' tests: each checks one stage's artifact against the truth
//! within named tolerances and, when it fails, says which part or joint is off and by how
//! much. Use them as `compare_model(&model, &truth, &tol).unwrap()`: the panic message lists
//! every offending part or joint, one per line.

use crate::joints::{JointErrors, joint_errors};
use crate::matching::match_parts;
use crate::recon::Reconstruction;
use crate::segmentation::{SegmentationScores, groups, scores};
use asfm_types::{
    ArticulatedModel, GroundTruth, KinematicChain, Observations, RaySpace, RigidBodies,
    Segmentation,
};

/// What is off, one line per part or joint.
#[derive(Clone, PartialEq)]
pub struct Mismatch {
    /// The offending items, each with the measured value and the tolerance.
    pub lines: Vec<String>,
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "{} mismatch(es) against the truth:", self.lines.len())?;
        for l in &self.lines {
            writeln!(f, "  - {l}")?;
        }
        Ok(())
    }
}

// Debug prints the readable list, so that `.unwrap()` in a test shows it as it is.
impl std::fmt::Debug for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Display::fmt(self, f)
    }
}

impl std::error::Error for Mismatch {}

fn check<T>(value: T, lines: Vec<String>) -> Result<T, Mismatch> {
    if lines.is_empty() {
        Ok(value)
    } else {
        Err(Mismatch { lines })
    }
}

/// Checks a segmentation: at most `max_misclassification` of the labelled points outside
/// their matched true part. On failure, names every true part that lost points, where they
/// went, and every segment that holds foreign points.
pub fn compare_segmentation(
    seg: &Segmentation,
    truth: &GroundTruth,
    max_misclassification: f64,
) -> Result<SegmentationScores, Mismatch> {
    let s = scores(seg, truth, &[]);
    let mut lines = Vec::new();
    if s.misclassification > max_misclassification {
        lines.push(format!(
            "misclassification {:.4} > {max_misclassification} over {} labelled points \
             ({} segments for {} true parts)",
            s.misclassification, s.points, s.parts_found, s.parts_truth
        ));
        for (t, part) in truth.parts.iter().enumerate() {
            let total: usize = s.matching.shared.iter().map(|r| r[t]).sum();
            let kept = s.matching.truth_to_found[t].map_or(0, |f| s.matching.shared[f][t]);
            if kept < total {
                let elsewhere: Vec<String> = s
                    .matching
                    .shared
                    .iter()
                    .enumerate()
                    .filter(|(f, r)| r[t] > 0 && Some(*f) != s.matching.truth_to_found[t])
                    .map(|(f, r)| format!("{} in segment {f}", r[t]))
                    .collect();
                lines.push(format!(
                    "true part `{}`: matched segment {:?} holds {kept} of its {total} labelled \
                     points; the rest: {}",
                    part.name,
                    s.matching.truth_to_found[t],
                    elsewhere.join(", ")
                ));
            }
        }
        for (f, row) in s.matching.shared.iter().enumerate() {
            let own = s.matching.found_to_truth[f].map_or(0, |t| row[t]);
            let total: usize = row.iter().sum();
            if total > own {
                let name = s.matching.found_to_truth[f].map_or("unmatched".to_string(), |t| {
                    format!("`{}`", truth.parts[t].name)
                });
                lines.push(format!(
                    "segment {f} (matched to {name}) holds {} foreign points of {total}",
                    total - own
                ));
            }
        }
    }
    check(s, lines)
}

/// Checks rigid bodies: every body's E3D (eq. 21 over its own points, the frames they are
/// seen) at most `max_e3d`. On failure, names the body, its matched true part, its E3D and
/// its worst frame.
pub fn compare_rigid(
    bodies: &RigidBodies,
    truth: &GroundTruth,
    obs: &Observations,
    max_e3d: f64,
) -> Result<(), Mismatch> {
    let recon = Reconstruction::from_bodies(bodies, obs.points());
    let found: Vec<Vec<usize>> = bodies.bodies.iter().map(|b| b.points.clone()).collect();
    let pm = match_parts(&found, truth);
    let mut lines = Vec::new();
    for (bi, b) in bodies.bodies.iter().enumerate() {
        let (mut num, mut den, mut worst) = (0.0, 0.0, (0usize, 0.0f64));
        for &f in &b.frames {
            let (mut d2, mut t2, mut n) = (0.0, 0.0, 0usize);
            for &p in &b.points {
                if !obs.tracks.is_visible(f, p) {
                    continue;
                }
                let (Some(c), Some(t)) = (recon.point_in_w(f, p), truth.point_in_w(f, p)) else {
                    continue;
                };
                d2 += (t - c).norm_squared();
                t2 += t.coords.norm_squared();
                n += 1;
            }
            num += d2.sqrt();
            den += t2.sqrt();
            if n > 0 && (d2 / n as f64).sqrt() > worst.1 {
                worst = (f, (d2 / n as f64).sqrt());
            }
        }
        let e = if den > 0.0 { num / den } else { 0.0 };
        if e > max_e3d {
            let name = pm.found_to_truth[bi].map_or("no true part".to_string(), |t| {
                format!("`{}`", truth.parts[t].name)
            });
            lines.push(format!(
                "body {bi} (segment {}, matched to {name}): E3D {e:.4} > {max_e3d}; worst frame \
                 {} with RMS point error {:.4} units",
                b.segment, worst.0, worst.1
            ));
        }
    }
    for t in pm.unmatched_truth() {
        lines.push(format!("true part `{}` has no body", truth.parts[t].name));
    }
    check((), lines)
}

/// Checks a kinematic chain over `seg`'s components (the merged segmentation): every matched
/// component's parent must map to its true part's parent. On failure, names each wrong edge.
pub fn compare_chain(
    chain: &KinematicChain,
    seg: &Segmentation,
    truth: &GroundTruth,
) -> Result<(), Mismatch> {
    let g = groups(seg);
    let pm = match_parts(&g, truth);
    let name = |c: Option<usize>| {
        c.and_then(|c| pm.found_to_truth.get(c).copied().flatten())
            .map_or("-".to_string(), |t| truth.parts[t].name.clone())
    };
    let mut lines = Vec::new();
    for c in 0..chain.components {
        let Some(t) = pm.found_to_truth.get(c).copied().flatten() else {
            continue;
        };
        let parent = chain.parent.get(c).copied().flatten();
        let mapped = parent.and_then(|p| pm.found_to_truth.get(p).copied().flatten());
        if mapped != truth.parts[t].parent {
            lines.push(format!(
                "component {c} (`{}`): parent is component {parent:?} (`{}`), the truth's parent \
                 is `{}`",
                truth.parts[t].name,
                name(parent),
                truth.parts[t]
                    .parent
                    .map_or("-".to_string(), |p| truth.parts[p].name.clone())
            ));
        }
    }
    for t in pm.unmatched_truth() {
        lines.push(format!(
            "true part `{}` has no component",
            truth.parts[t].name
        ));
    }
    check((), lines)
}

/// Tolerances for [`compare_model`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointTolerance {
    /// Largest mean axis error, degrees.
    pub axis_deg: f64,
    /// Largest mean distance of the joint location from the true axis line, model units.
    pub location: f64,
    /// Largest error of the angle range, degrees.
    pub angle_range_deg: f64,
    /// Largest mean error of the angle rate, degrees per frame.
    pub angle_rate_deg: f64,
}

impl Default for JointTolerance {
    fn default() -> Self {
        Self {
            axis_deg: 2.0,
            location: 0.2,
            angle_range_deg: 3.0,
            angle_rate_deg: 0.5,
        }
    }
}

/// Checks a model's joints: every moving true joint matched, every matched joint within
/// `tol`. On failure, one line per joint and quantity that is off.
pub fn compare_model(
    model: &ArticulatedModel,
    truth: &GroundTruth,
    tol: &JointTolerance,
) -> Result<JointErrors, Mismatch> {
    let found: Vec<Vec<usize>> = model.parts.iter().map(|p| p.points.clone()).collect();
    let pm = match_parts(&found, truth);
    let je = joint_errors(model, truth, &pm);
    let mut lines = Vec::new();
    for j in &je.matched {
        let mut off = |what: &str, v: f64, t: f64, unit: &str| {
            if v.is_nan() || v > t {
                lines.push(format!(
                    "joint `{}` (model joint {}): {what} {v:.4}{unit} > {t}{unit}",
                    j.name, j.found
                ));
            }
        };
        off("axis error", j.axis_error_deg, tol.axis_deg, "°");
        off("location error", j.location_error, tol.location, " units");
        off(
            "angle range error",
            j.angle_range_error_deg,
            tol.angle_range_deg,
            "°",
        );
        if let Some(r) = j.angle_rate_error_deg {
            off("angle rate error", r, tol.angle_rate_deg, "°/frame");
        }
    }
    for &t in &je.unmatched_truth {
        lines.push(format!(
            "true joint `{}` has no model joint",
            truth.joints[t].name
        ));
    }
    for &f in &je.unmatched_found {
        if model.joints[f].kind != asfm_types::JointKind::Rigid {
            lines.push(format!(
                "model joint {f} ({} -> {}) matches no true joint",
                model.joints[f].parent, model.joints[f].child
            ));
        }
    }
    check(je, lines)
}

/// Checks a rayspace artifact: stationary precision and recall (against the root part) at
/// least `min_fraction`, and the median 3D error of the static points at most
/// `max_static_error` units. On failure, names the worst points.
pub fn compare_rayspace(
    rs: &RaySpace,
    truth: &GroundTruth,
    min_fraction: f64,
    max_static_error: f64,
) -> Result<(), Mismatch> {
    let mut ev = asfm_types::Evaluation::default();
    crate::rayspace_metrics(&mut ev, rs, truth);
    let mut lines = Vec::new();
    for key in [
        "rayspace.stationary_precision",
        "rayspace.stationary_recall",
    ] {
        match ev.get(key) {
            Some(v) if v >= min_fraction => {}
            v => lines.push(format!("{key} {v:?} < {min_fraction}")),
        }
    }
    if let Some(e) = ev.get("rayspace.static_point_error_median")
        && e > max_static_error
    {
        let mut worst: Vec<(usize, f64)> = rs
            .points
            .iter()
            .enumerate()
            .filter_map(|(p, pr)| {
                let s = pr.static_position?;
                let t = truth.point_in_w(pr.estimates.first()?.frame, p)?;
                Some((p, (s - t).norm()))
            })
            .collect();
        worst.sort_by(|a, b| b.1.total_cmp(&a.1));
        worst.truncate(5);
        lines.push(format!(
            "static point error median {e:.4} > {max_static_error} units; worst points \
             (point, error): {worst:.3?}"
        ));
    }
    check((), lines)
}
