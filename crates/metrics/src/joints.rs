//! Joint errors (seed 001 eqs. 22-26) of a recovered model against the truth, joint by
//! matched joint.
//!
//! A found joint is matched to the true joint of the true part its **child** part is matched
//! to (one Hungarian matching of parts on shared points, [`crate::matching`]), so the joint
//! matching is one-to-one and agrees with every part metric.

use crate::matching::PartMatching;
use asfm_types::geom::{Rot3, V3};
use asfm_types::{ArticulatedModel, GroundTruth, JointIdx};
use nalgebra::Unit;

/// The errors of one matched joint.
#[derive(Debug, Clone, PartialEq)]
pub struct JointError {
    /// The model's joint index.
    pub found: JointIdx,
    /// The truth's joint index.
    pub truth: JointIdx,
    /// The truth's joint name.
    pub name: String,
    /// Frames with data used (the model's observed frames).
    pub frames: usize,
    /// Mean over frames of `acos|â_true · â_calc|` in w, degrees (eq. 22, first line).
    pub axis_error_deg: f64,
    /// Mean over frames of `‖â_true × (J_calc − J_true)‖` in w, model units (eq. 22).
    pub location_error: f64,
    /// `|Δ_true − Δ_calc|`, `Δ = max φ − min φ` over the frames with data, degrees (eqs. 23-24).
    pub angle_range_error_deg: f64,
    /// Mean `|φ̇_true − s φ̇_calc|` over consecutive frames with data, `φ̇_i = φ_{i−1} − φ_i`,
    /// degrees per frame (eqs. 25-26); `None` with fewer than two consecutive frames.
    pub angle_rate_error_deg: Option<f64>,
    /// The sign `s` that turns the recovered angle into the angle about the true axis: the
    /// model's own handedness ([`handedness`]) times the alignment of the recovered axis with
    /// the true one in w (a flipped axis turns the angle the other way).
    pub sign: f64,
}

/// The joint matching and per-joint errors of a model.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointErrors {
    /// One entry per matched joint, in model joint order.
    pub matched: Vec<JointError>,
    /// Model joints with no true counterpart.
    pub unmatched_found: Vec<JointIdx>,
    /// Moving true joints with no found counterpart.
    pub unmatched_truth: Vec<JointIdx>,
}

impl JointErrors {
    /// Mean of a per-joint quantity over the matched joints (`None` when none).
    pub fn mean(&self, f: impl Fn(&JointError) -> Option<f64>) -> Option<f64> {
        let v: Vec<f64> = self.matched.iter().filter_map(f).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    }
}

fn unit(v: V3) -> Option<V3> {
    let n = v.norm();
    (n > 1e-300 && n.is_finite()).then(|| v / n)
}

/// +1 when the model's poses turn joint `ji`'s child by +φ right-handed about
/// `axis_in_parent` (as the truth does), −1 when by −φ: read from the relative pose at the
/// observed frame farthest in angle from the first one. +1 when the angle hardly moves.
pub fn handedness(model: &ArticulatedModel, ji: JointIdx, frames: &[usize]) -> f64 {
    let j = &model.joints[ji];
    let (Some(&f0), Some(axis)) = (frames.first(), Unit::try_new(j.axis_in_parent, 1e-12)) else {
        return 1.0;
    };
    let phi = |f: usize| j.angles.get(f).copied().unwrap_or(0.0);
    let far = frames
        .iter()
        .copied()
        .max_by(|&a, &b| {
            (phi(a) - phi(f0))
                .abs()
                .total_cmp(&(phi(b) - phi(f0)).abs())
        })
        .unwrap_or(f0);
    let d = phi(far) - phi(f0);
    let rel = |f: usize| {
        let row = model.w_from_part.get(f)?;
        Some(row.get(j.parent)?.rotation.inverse() * row.get(j.child)?.rotation)
    };
    let (Some(r0), Some(r1)) = (rel(f0), rel(far)) else {
        return 1.0;
    };
    if d.abs() < 1e-6 {
        return 1.0;
    }
    let gap = |s: f64| (Rot3::from_axis_angle(&axis, s * d) * r0).angle_to(&r1);
    if gap(-1.0) < gap(1.0) { -1.0 } else { 1.0 }
}

/// Matches the model's joints to the truth's moving joints through `parts` (the matching of
/// the model's parts, in model part order) and computes eqs. 22-26 for every matched joint.
pub fn joint_errors(
    model: &ArticulatedModel,
    truth: &GroundTruth,
    parts: &PartMatching,
) -> JointErrors {
    let mut out = JointErrors::default();
    let moving = truth.moving_joints();
    let mut truth_used = vec![false; truth.joints.len()];
    let frames = model.w_from_part.len().min(truth.frames().unwrap_or(0));
    for (ji, joint) in model.joints.iter().enumerate() {
        let tj = parts
            .found_to_truth
            .get(joint.child)
            .copied()
            .flatten()
            .and_then(|t| truth.parts.get(t))
            .and_then(|tp| tp.joint)
            .filter(|&j| j < truth.joints.len() && !truth_used[j]);
        let Some(tj) = tj else {
            out.unmatched_found.push(ji);
            continue;
        };
        let data: Vec<usize> = (0..frames)
            .filter(|&f| joint.observed.get(f).copied().unwrap_or(false))
            .filter(|&f| joint.angles.get(f).is_some_and(|a| a.is_finite()))
            .collect();
        if data.is_empty() || joint.parent >= model.parts.len() {
            out.unmatched_found.push(ji);
            continue;
        }
        truth_used[tj] = true;
        let tjoint = &truth.joints[tj];
        let (mut axis_sum, mut loc_sum, mut dot_sum, mut n) = (0.0, 0.0, 0.0, 0usize);
        for &f in &data {
            let Some(pose) = model.w_from_part[f].get(joint.parent) else {
                continue;
            };
            let (Some(a_t), Some(j_t)) = (
                truth.joint_axis_in_w(tj, f).and_then(unit),
                truth.joint_location_in_w(tj, f),
            ) else {
                continue;
            };
            let Some(a_c) = unit(pose.rotation * joint.axis_in_parent) else {
                continue;
            };
            let j_c = pose * joint.location_in_parent;
            let dot = a_t.dot(&a_c);
            axis_sum += dot.abs().min(1.0).acos();
            loc_sum += a_t.cross(&(j_c - j_t)).norm();
            dot_sum += dot;
            n += 1;
        }
        if n == 0 {
            out.unmatched_found.push(ji);
            truth_used[tj] = false;
            continue;
        }
        // The sign that turns the recovered angle into the angle about the true axis: the
        // model's own handedness (does +φ turn the child right-handed about its axis in the
        // model's poses?) times the axis alignment in w.
        let axis_sign = if dot_sum >= 0.0 { 1.0 } else { -1.0 };
        let sign = handedness(model, ji, &data) * axis_sign;
        let range = |a: &dyn Fn(usize) -> f64| {
            let (lo, hi) = data
                .iter()
                .map(|&f| a(f))
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                    (lo.min(x), hi.max(x))
                });
            hi - lo
        };
        let phi_t = |f: usize| tjoint.angles.get(f).copied().unwrap_or(0.0);
        let phi_c = |f: usize| joint.angles[f];
        let range_err = (range(&phi_t) - range(&phi_c)).abs();
        let rates: Vec<f64> = data
            .windows(2)
            .filter(|w| w[1] == w[0] + 1)
            .map(|w| {
                let rt = phi_t(w[0]) - phi_t(w[1]);
                let rc = sign * (phi_c(w[0]) - phi_c(w[1]));
                (rt - rc).abs()
            })
            .collect();
        out.matched.push(JointError {
            found: ji,
            truth: tj,
            name: tjoint.name.clone(),
            frames: n,
            axis_error_deg: (axis_sum / n as f64).to_degrees(),
            location_error: loc_sum / n as f64,
            angle_range_error_deg: range_err.to_degrees(),
            angle_rate_error_deg: (!rates.is_empty())
                .then(|| (rates.iter().sum::<f64>() / rates.len() as f64).to_degrees()),
            sign,
        });
    }
    out.unmatched_truth = moving.into_iter().filter(|&j| !truth_used[j]).collect();
    out
}
