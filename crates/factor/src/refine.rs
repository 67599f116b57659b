//! Articulated refinement (ours, not in seed 000): a weak-perspective bundle adjustment of the
//! whole kinematic tree after the hierarchical factorization.
//!
//! The hierarchical factorization solves every part on its own and links a child to its
//! parent through the parent's already solved (noisy) motion (eq. 24): the error of the root
//! propagates down every finger, amplified by the lever arm of each joint (a distal phalanx's
//! origin sits at the end of a chain of three or four noisy motions, up to 9 cm ≈ 500 px from
//! the root's centroid). Its reprojection error is therefore well above the noise. This step
//! fits all parts of one frame together under the constraints the seed's model states but its
//! solve does not enforce: one weak-perspective scale `s_f` and one camera for every part, and
//! every child's origin exactly at its joint,
//!
//! `u_fp = s_f Π (O_k,f + R_k,f X_p) + o_f`,  `R_k = R_parent Q_k`,
//! `O_k = O_parent + R_parent T_k`, `O_root = 0`,
//!
//! with `X_p` the calibrated model coordinates of point p in its part's frame (seed 000
//! assumes a calibrated kinematic hand model: bone lengths `T_k` and feature coordinates) and
//! `Π` the first two rows. The unknowns per frame are the root rotation, `s_f`, the image
//! `o_f` of the root origin, and either every joint's full relative rotation `Q_k` (3 DOF,
//! [`Refine::Rotations`]; the 1-/2-DOF projection then still has work to do) or only the
//! joint's own angles (`base · Rz(a) · Ry(b)` or `base · Ry(b)`, [`Refine::JointAngles`]).
//! With the model shape held, frames are independent: each is a small dense
//! Levenberg-Marquardt problem (6 + 3 × 15 or 6 + 21 unknowns for the hand) with the analytic
//! Jacobian `∂P/∂θ = (R_j a) × (P − O_j)` for a rotation about axis `a` of joint j, solved in
//! parallel over frames (deterministic: each frame alone, results in frame order). Only
//! observed entries enter the cost, so self-occluded points need no fill here. No truth enters:
//! the start is the factorization's motion, the shape is the calibrated model.

use crate::Error;
use crate::hierarchy::{ArticulatedPart, JointModel, PartMotion, project_hinge, project_two_axis};
use asfm_types::TrajectoryMatrix;
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector2, Vector3};
use rayon::prelude::*;

/// Whether and how the articulated refinement runs after the hierarchical factorization.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Refine {
    /// No refinement: the hierarchical factorization's motion as the seed computes it.
    Off,
    /// Bundle adjustment over every joint's full relative rotation (3 DOF per joint), the
    /// root pose, the shared scale and the root's image origin. Default.
    #[default]
    Rotations,
    /// Bundle adjustment over the joint angles of the kinematic model (1 or 2 per joint).
    JointAngles,
}

/// Parameters of [`refine_articulated`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RefineParams {
    /// The mode (default [`Refine::Rotations`]).
    pub mode: Refine,
    /// Levenberg-Marquardt iterations per frame (default 100; ≥ 1).
    pub max_iterations: usize,
    /// Stop when a step lowers the frame's cost by less than this fraction (default 1e-12;
    /// in (0, 1)).
    pub tolerance: f64,
}

impl Default for RefineParams {
    fn default() -> Self {
        Self {
            mode: Refine::Rotations,
            max_iterations: 100,
            tolerance: 1e-12,
        }
    }
}

impl RefineParams {
    /// Checks every field; names the bad one.
    pub fn validate(&self) -> Result<(), Error> {
        if self.max_iterations == 0 {
            return Err(Error::InvalidParam {
                field: "refine.max_iterations".into(),
                problem: "must be at least 1".into(),
            });
        }
        if !(self.tolerance > 0.0 && self.tolerance < 1.0) {
            return Err(Error::InvalidParam {
                field: "refine.tolerance".into(),
                problem: format!("must be in (0, 1), is {}", self.tolerance),
            });
        }
        Ok(())
    }
}

fn rz(a: f64) -> Matrix3<f64> {
    Rotation3::from_axis_angle(&Vector3::z_axis(), a).into_inner()
}
fn ry(a: f64) -> Matrix3<f64> {
    Rotation3::from_axis_angle(&Vector3::y_axis(), a).into_inner()
}

/// The state of one frame.
#[derive(Debug, Clone)]
struct FrameState {
    root: Matrix3<f64>,
    scale: f64,
    origin: Vector2<f64>,
    /// `parent_from_child` of every part (identity for the root), Rotations mode.
    rel: Vec<Matrix3<f64>>,
    /// (abduction, flexion) of every part, JointAngles mode.
    angles: Vec<(f64, f64)>,
}

/// Forward kinematics: rotation and origin (camera frame, root origin at 0) of every part.
fn forward(
    parts: &[ArticulatedPart],
    st: &FrameState,
    mode: Refine,
) -> (Vec<Matrix3<f64>>, Vec<Vector3<f64>>) {
    let mut rots: Vec<Matrix3<f64>> = Vec::with_capacity(parts.len());
    let mut origins: Vec<Vector3<f64>> = Vec::with_capacity(parts.len());
    for (k, part) in parts.iter().enumerate() {
        match part.parent {
            None => {
                rots.push(st.root);
                origins.push(Vector3::zeros());
            }
            Some(p) => {
                let q = match mode {
                    Refine::JointAngles => {
                        let (a, b) = st.angles[k];
                        match part.joint {
                            JointModel::TwoAxis => part.base * rz(a) * ry(b),
                            _ => part.base * ry(b),
                        }
                    }
                    _ => st.rel[k],
                };
                origins.push(origins[p] + rots[p] * part.joint_in_parent.coords);
                rots.push(rots[p] * q);
            }
        }
    }
    (rots, origins)
}

/// The rotational parameters: (part whose origin is the centre, axis in the camera frame).
fn axes(
    parts: &[ArticulatedPart],
    st: &FrameState,
    rots: &[Matrix3<f64>],
    mode: Refine,
) -> Vec<(usize, Vector3<f64>)> {
    let mut out = Vec::new();
    for (k, part) in parts.iter().enumerate() {
        let full = |out: &mut Vec<(usize, Vector3<f64>)>| {
            for i in 0..3 {
                out.push((k, rots[k].column(i).into_owned()));
            }
        };
        match (part.parent, mode) {
            (None, _) | (Some(_), Refine::Rotations) | (Some(_), Refine::Off) => full(&mut out),
            (Some(p), Refine::JointAngles) => {
                if part.joint == JointModel::TwoAxis {
                    let (a, _) = st.angles[k];
                    out.push((k, rots[p] * part.base * rz(a) * Vector3::z()));
                }
                out.push((k, rots[k] * Vector3::y()));
            }
        }
    }
    out
}

/// The observed points of one frame: (part, model point, observation).
type FramePoints = Vec<(usize, Vector3<f64>, Vector2<f64>)>;

fn cost(parts: &[ArticulatedPart], st: &FrameState, pts: &FramePoints, mode: Refine) -> f64 {
    let (rots, origins) = forward(parts, st, mode);
    pts.iter()
        .map(|(k, x, uv)| {
            let p = origins[*k] + rots[*k] * x;
            (uv - (st.scale * Vector2::new(p.x, p.y) + st.origin)).norm_squared()
        })
        .sum()
}

/// Applies the step `delta` (ordered as [`axes`], then scale, then the two origin entries).
fn step(
    parts: &[ArticulatedPart],
    st: &FrameState,
    delta: &DVector<f64>,
    mode: Refine,
) -> FrameState {
    let mut out = st.clone();
    let mut i = 0;
    for (k, part) in parts.iter().enumerate() {
        match (part.parent, mode) {
            (None, _) => {
                let d = Vector3::new(delta[i], delta[i + 1], delta[i + 2]);
                out.root = st.root * Rotation3::new(d).into_inner();
                i += 3;
            }
            (Some(_), Refine::JointAngles) => {
                if part.joint == JointModel::TwoAxis {
                    out.angles[k].0 += delta[i];
                    i += 1;
                }
                out.angles[k].1 += delta[i];
                i += 1;
            }
            (Some(_), _) => {
                let d = Vector3::new(delta[i], delta[i + 1], delta[i + 2]);
                out.rel[k] = st.rel[k] * Rotation3::new(d).into_inner();
                i += 3;
            }
        }
    }
    out.scale += delta[i];
    out.origin += Vector2::new(delta[i + 1], delta[i + 2]);
    out
}

/// The ancestors of every part, itself included.
fn ancestors(parts: &[ArticulatedPart]) -> Vec<Vec<bool>> {
    let n = parts.len();
    let mut out = vec![vec![false; n]; n];
    for k in 0..n {
        let mut j = Some(k);
        while let Some(a) = j {
            out[k][a] = true;
            j = parts[a].parent;
        }
    }
    out
}

fn solve_frame(
    parts: &[ArticulatedPart],
    anc: &[Vec<bool>],
    mut st: FrameState,
    pts: &FramePoints,
    params: &RefineParams,
) -> (FrameState, f64) {
    let mode = params.mode;
    let mut c = cost(parts, &st, pts, mode);
    let mut lambda = 1e-4;
    for _ in 0..params.max_iterations {
        let (rots, origins) = forward(parts, &st, mode);
        let ax = axes(parts, &st, &rots, mode);
        let n = ax.len() + 3;
        let mut h = DMatrix::<f64>::zeros(n, n);
        let mut g = DVector::<f64>::zeros(n);
        let mut jrow = vec![[0.0f64; 2]; n];
        for (k, x, uv) in pts {
            let p = origins[*k] + rots[*k] * x;
            let r = uv - (st.scale * Vector2::new(p.x, p.y) + st.origin);
            for (i, (j, a)) in ax.iter().enumerate() {
                if anc[*k][*j] {
                    let d = a.cross(&(p - origins[*j])) * st.scale;
                    jrow[i] = [d.x, d.y];
                } else {
                    jrow[i] = [0.0, 0.0];
                }
            }
            jrow[n - 3] = [p.x, p.y];
            jrow[n - 2] = [1.0, 0.0];
            jrow[n - 1] = [0.0, 1.0];
            for a in 0..n {
                let ja = jrow[a];
                if ja == [0.0, 0.0] {
                    continue;
                }
                g[a] += ja[0] * r.x + ja[1] * r.y;
                for b in a..n {
                    h[(a, b)] += ja[0] * jrow[b][0] + ja[1] * jrow[b][1];
                }
            }
        }
        for a in 0..n {
            for b in 0..a {
                h[(a, b)] = h[(b, a)];
            }
        }
        let mean_diag = (0..n).map(|i| h[(i, i)]).sum::<f64>() / n as f64;
        let floor = 1e-9 * mean_diag.max(f64::MIN_POSITIVE);
        let mut accepted = false;
        let mut done = false;
        while lambda < 1e10 {
            let mut hd = h.clone();
            for i in 0..n {
                hd[(i, i)] += lambda * (h[(i, i)] + floor) + floor;
            }
            let Some(ch) = hd.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let delta = ch.solve(&g);
            let cand = step(parts, &st, &delta, mode);
            let cc = cost(parts, &cand, pts, mode);
            if cc.is_finite() && cc < c {
                let decrease = (c - cc) / c.max(f64::MIN_POSITIVE);
                st = cand;
                c = cc;
                lambda = (lambda * 0.1).max(1e-12);
                accepted = true;
                done = decrease < params.tolerance;
                break;
            }
            lambda *= 10.0;
        }
        if !accepted || done || c <= 1e-26 * pts.len().max(1) as f64 {
            break;
        }
    }
    (st, c)
}

/// Refines the hierarchical factorization's motions (same parts, same order): every frame's
/// root pose, shared scale, root image origin and joint rotations by Levenberg-Marquardt on
/// the reprojection error of the observed entries, with each part's shape held at its
/// calibrated model points. Returns the refined motions (`shape_in_part` = the model points,
/// `reprojection_rms_px` of the refined fit, `origin_image` the joints' images).
pub fn refine_articulated(
    tracks: &TrajectoryMatrix,
    parts: &[ArticulatedPart],
    motions: &[PartMotion],
    params: &RefineParams,
) -> Result<Vec<PartMotion>, Error> {
    params.validate()?;
    if params.mode == Refine::Off {
        return Ok(motions.to_vec());
    }
    if motions.len() != parts.len() || parts.is_empty() {
        return Err(Error::BadInput(format!(
            "refine: {} motions for {} parts",
            motions.len(),
            parts.len()
        )));
    }
    let frames = tracks.frames();
    if motions.iter().any(|m| {
        m.cam_from_part.len() != frames || m.scale.len() != frames || m.origin_image.len() != frames
    }) {
        return Err(Error::BadInput(
            "refine: every motion needs one entry per frame".into(),
        ));
    }
    let anc = ancestors(parts);
    let solved: Vec<(FrameState, f64, usize)> = (0..frames)
        .into_par_iter()
        .map(|f| {
            let rel: Vec<Matrix3<f64>> = parts
                .iter()
                .enumerate()
                .map(|(k, part)| match part.parent {
                    None => Matrix3::identity(),
                    Some(p) => {
                        motions[p].cam_from_part[f].transpose() * motions[k].cam_from_part[f]
                    }
                })
                .collect();
            let angles = parts
                .iter()
                .zip(&rel)
                .map(|(part, q)| {
                    let m = part.base.transpose() * q;
                    match part.joint {
                        JointModel::TwoAxis => project_two_axis(&m),
                        JointModel::Hinge => (0.0, project_hinge(&m)),
                        JointModel::Root => (0.0, 0.0),
                    }
                })
                .collect();
            let st = FrameState {
                root: motions[0].cam_from_part[f],
                scale: motions[0].scale[f],
                origin: Vector2::new(motions[0].origin_image[f][0], motions[0].origin_image[f][1]),
                rel,
                angles,
            };
            let mut pts: FramePoints = Vec::new();
            for (k, part) in parts.iter().enumerate() {
                for (&c, x) in part.columns.iter().zip(&part.model_points) {
                    if let Some(uv) = tracks.get(f, c) {
                        pts.push((k, x.coords, Vector2::new(uv[0], uv[1])));
                    }
                }
            }
            let n = pts.len();
            let (st, c) = solve_frame(parts, &anc, st, &pts, params);
            (st, c, n)
        })
        .collect();
    if solved
        .iter()
        .any(|(st, c, _)| !c.is_finite() || !st.scale.is_finite())
    {
        return Err(Error::Numerical(
            "refine: the articulated bundle adjustment diverged".into(),
        ));
    }
    let mut out: Vec<PartMotion> = motions.to_vec();
    let mut sq = vec![0.0; parts.len()];
    let mut cnt = vec![0usize; parts.len()];
    for (f, (st, _, _)) in solved.iter().enumerate() {
        let (rots, origins) = forward(parts, st, params.mode);
        for (k, part) in parts.iter().enumerate() {
            let o = st.scale * Vector2::new(origins[k].x, origins[k].y) + st.origin;
            out[k].cam_from_part[f] = rots[k];
            out[k].scale[f] = st.scale;
            out[k].origin_image[f] = [o.x, o.y];
            for (&c, x) in part.columns.iter().zip(&part.model_points) {
                if let Some(uv) = tracks.get(f, c) {
                    let p = origins[k] + rots[k] * x.coords;
                    let e = Vector2::new(uv[0], uv[1])
                        - (st.scale * Vector2::new(p.x, p.y) + st.origin);
                    sq[k] += e.norm_squared();
                    cnt[k] += 1;
                }
            }
        }
    }
    for (k, part) in parts.iter().enumerate() {
        out[k].shape_in_part = part.model_points.clone();
        out[k].reprojection_rms_px = (sq[k] / (2 * cnt[k].max(1)) as f64).sqrt();
        out[k].refined = true;
    }
    Ok(out)
}

/// The unknowns per frame of the refinement for a tree: 6 (root rotation, scale, image
/// origin) plus 3 per joint ([`Refine::Rotations`]) or 1-2 per joint ([`Refine::JointAngles`]).
pub fn unknowns_per_frame(parts: &[ArticulatedPart], mode: Refine) -> usize {
    6 + parts
        .iter()
        .filter(|p| p.parent.is_some())
        .map(|p| match (mode, p.joint) {
            (Refine::JointAngles, JointModel::TwoAxis) => 2,
            (Refine::JointAngles, _) => 1,
            _ => 3,
        })
        .sum::<usize>()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_refine_params_are_named_and_unknowns_are_counted() {
        let p = RefineParams {
            max_iterations: 0,
            ..RefineParams::default()
        };
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .contains("max_iterations")
        );
        let p = RefineParams {
            tolerance: 2.0,
            ..RefineParams::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("tolerance"));
        let part = |parent, joint| ArticulatedPart {
            name: String::new(),
            parent,
            columns: Vec::new(),
            model_points: Vec::new(),
            joint_in_parent: asfm_types::geom::P3::origin(),
            base: Matrix3::identity(),
            joint,
        };
        let tree = [
            part(None, JointModel::Root),
            part(Some(0), JointModel::TwoAxis),
            part(Some(1), JointModel::Hinge),
        ];
        assert_eq!(unknowns_per_frame(&tree, Refine::Rotations), 6 + 3 + 3);
        assert_eq!(unknowns_per_frame(&tree, Refine::JointAngles), 6 + 2 + 1);
    }
}
