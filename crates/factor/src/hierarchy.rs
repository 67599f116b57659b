//! Hierarchical factorization of a kinematic tree (seed 000 section 4) and joint angles.
//!
//! Each part is factorized on its own (Tomasi-Kanade with the weak-perspective metric upgrade;
//! the missing-data solver fills its holes first), root first and then layer by layer. The
//! rotation part `A_R` of every part comes from its own orthonormality constraints; the
//! translation part `a_t` does not come from the part's centroid but from the linked-ends
//! constraint (eqs. 21-25): the origin of a child (its joint) is where the parent's already
//! solved motion puts the joint, `t_c(f) = t_p(f) + P_p(f) T` (eq. 24, in the image, with
//! `T` the joint in the parent frame). The child's shape is then solved with that origin
//! (the `S = A⁻¹ Ŝ` of eq. 25 with the linked `a_t`).
//!
//! Every part shares the frame's weak-perspective scale: with the default
//! [`MetricFrom::Orthonormality`] the root's upgrade fixes `|i_0| = 1` and gives the scale
//! `s_f` of every frame, and every other part's upgrade uses `|i_f|² = |j_f|² = s_f²` as the
//! known right-hand side of the seed's eqs. 30-31 (three equations per frame instead of two).
//! Frames where a part shows fewer than four points (self-occlusion) are left out of its own
//! factorization and bridged: the nearest such frame's rotation relative to the parent, the
//! root's scale; the shape solve uses observed entries only. After the hierarchical solve the
//! articulated refinement of [`crate::refine`] (ours) fits every frame's whole tree to the
//! observed points (default on; [`crate::Refine::Off`] gives the seed's result alone).
//!
//! **Our choices** (the seed assumes a calibrated kinematic hand model without saying how it
//! enters): each part's anatomical frame is found by aligning its factorized shape to the
//! model's feature coordinates (similarity Procrustes, reflections allowed). That alignment
//! also undoes the depth reversal (Necker) ambiguity of each part's affine reconstruction:
//! with the model's (non-mirrored) shape the two camera rows fix the rotation. Relative
//! rotations `R_{p,c} = R_pᵀ R_c` give the joint angles: without projection a 2-DOF joint
//! reads the Z-Y-X Euler angles of `M = baseᵀ R_{p,c}` (abduction = Z, flexion = Y, the X
//! twist dropped) and a hinge reads `atan2(M₀₂, M₀₀)` (valid past 90°); with
//! projection (the seed's future work) as the closest rotation of the joint's model in the
//! Frobenius norm: `Ry(θ)` for a 1-DOF joint (closed form
//! `θ = atan2(M₀₂ − M₂₀, M₀₀ + M₂₂)`), `Rz(α) Ry(β)` for a 2-DOF joint (block coordinate
//! ascent, each block in closed form).

use crate::Error;
use crate::linalg::{rotation_from_rows, similarity_procrustes, thin_svd};
use crate::lowrank::{LowRankParams, fill_rigid};
use crate::measurement::{Layout, MatrixWithMask};
use crate::refine::{RefineParams, refine_articulated};
use crate::tk::{CameraModel, DEFAULT_RANK_TOL, tomasi_kanade, tomasi_kanade_known_scale};
use asfm_types::TrajectoryMatrix;
use asfm_types::geom::P3;
use nalgebra::{DMatrix, Matrix2x3, Matrix3, Vector2, Vector3};

/// The joint that links a part to its parent, as the kinematic model has it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointModel {
    /// The root: no joint.
    Root,
    /// One DOF: `parent_from_child = base · Ry(flexion)`.
    Hinge,
    /// Two DOF: `parent_from_child = base · Rz(abduction) · Ry(flexion)`.
    TwoAxis,
}

/// One part of the kinematic tree.
#[derive(Debug, Clone, PartialEq)]
pub struct ArticulatedPart {
    /// Name for messages.
    pub name: String,
    /// Parent part (must come earlier in the list), `None` for the root.
    pub parent: Option<usize>,
    /// The point columns of the tracks that lie on this part.
    pub columns: Vec<usize>,
    /// The calibrated model coordinates of those points in the part frame (same order).
    pub model_points: Vec<P3>,
    /// This part's origin (its joint) in the parent's frame (the `T` of eq. 22).
    pub joint_in_parent: P3,
    /// Fixed rotation of the joint in the parent frame.
    pub base: Matrix3<f64>,
    /// The joint's degrees of freedom.
    pub joint: JointModel,
}

/// How each part's affine reconstruction is upgraded to its anatomical (metric) frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MetricFrom {
    /// The orthonormality constraints (seed 000 appendix eqs. 26-36; the root with
    /// `|i_f| = |j_f|`, `|i_0| = 1`, every other part with the root's per-frame scale as the
    /// known right-hand side of eqs. 30-31), then a similarity Procrustes onto the model shape
    /// (rotation and reflection) for the anatomical frame. Default.
    #[default]
    Orthonormality,
    /// The calibrated model shape: the 3 × 3 affine `C` with `Ŝ ≈ C X_model` by least squares
    /// (no orthonormality constraints; less sensitive to noise on small parts).
    Model,
}

/// Parameters of [`hierarchical_factorization`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HierarchyParams {
    /// The affine camera model (default weak perspective).
    pub camera: CameraModel,
    /// The metric upgrade of every part (default [`MetricFrom::Orthonormality`]).
    pub metric: MetricFrom,
    /// The missing-data solver used to fill the holes of a part's matrix.
    pub missing: LowRankParams,
    /// The articulated refinement after the hierarchical solve (ours; default on over full
    /// joint rotations, see [`crate::refine`]).
    pub refine: RefineParams,
}

/// The recovered motion of one part.
#[derive(Debug, Clone, PartialEq)]
pub struct PartMotion {
    /// `cam_from_part` rotation per frame (anatomical part frame).
    pub cam_from_part: Vec<Matrix3<f64>>,
    /// Weak-perspective scale per frame, pixels per model unit.
    pub scale: Vec<f64>,
    /// Image of the part origin per frame: linked-ends for a child, centroid-based for the root.
    pub origin_image: Vec<[f64; 2]>,
    /// Image of the part origin from its own centroid (the traditional `a_t`), per frame.
    pub centroid_origin_image: Vec<[f64; 2]>,
    /// The shape solved with the linked-ends origin, in the part frame (model units).
    pub shape_in_part: Vec<P3>,
    /// Whether the factorized shape was the mirror image of the model (depth reversal).
    pub reflected: bool,
    /// RMS reprojection error over the observed entries, pixels.
    pub reprojection_rms_px: f64,
    /// RMS reprojection error of the hierarchical factorization itself (before any
    /// refinement), pixels.
    pub factorization_rms_px: f64,
    /// RMS distance between the linked-ends and the centroid-based origin images, pixels.
    pub link_gap_px: f64,
    /// Whether the part's matrix had holes filled by the missing-data solver.
    pub filled: bool,
    /// Whether the motion comes from the articulated refinement ([`crate::refine`]); then
    /// `shape_in_part` is the calibrated model shape the refinement held.
    pub refined: bool,
}

fn check_parts(parts: &[ArticulatedPart], points: usize) -> Result<(), Error> {
    if parts.is_empty() {
        return Err(Error::BadInput("no parts".into()));
    }
    for (k, part) in parts.iter().enumerate() {
        match (k, part.parent) {
            (0, None) => {}
            (0, Some(_)) => {
                return Err(Error::BadInput(
                    "part 0 must be the root (no parent)".into(),
                ));
            }
            (_, None) => {
                return Err(Error::BadInput(format!(
                    "part {k} ({}) has no parent; only part 0 is the root",
                    part.name
                )));
            }
            (_, Some(p)) if p >= k => {
                return Err(Error::BadInput(format!(
                    "part {k} ({}) has parent {p}: parents must come first",
                    part.name
                )));
            }
            _ => {}
        }
        if part.columns.len() != part.model_points.len() {
            return Err(Error::BadInput(format!(
                "part {k} ({}): {} columns but {} model points",
                part.name,
                part.columns.len(),
                part.model_points.len()
            )));
        }
        if part.columns.len() < 4 {
            return Err(Error::Degenerate(format!(
                "part {k} ({}) has {} points; at least four non-coplanar are needed",
                part.name,
                part.columns.len()
            )));
        }
        if let Some(c) = part.columns.iter().find(|&&c| c >= points) {
            return Err(Error::BadInput(format!(
                "part {k} ({}): column {c} is out of range ({points} points)",
                part.name
            )));
        }
        let (xm, _) = centred(&part.model_points);
        let s = thin_svd(&xm)?.s;
        if s.len() < 3 || s[2] <= 1e-9 * s[0].max(f64::MIN_POSITIVE) {
            return Err(Error::Degenerate(format!(
                "part {k} ({}): its model points are coplanar",
                part.name
            )));
        }
    }
    Ok(())
}

/// The centred 3 × P matrix of points and their centroid.
fn centred(points: &[P3]) -> (DMatrix<f64>, Vector3<f64>) {
    let n = points.len().max(1) as f64;
    let c = points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    (
        DMatrix::from_fn(3, points.len(), |r, j| points[j].coords[r] - c[r]),
        c,
    )
}

/// Hierarchical factorization: every part's motion, root first, children linked at joints.
/// Points seen in fewer than three frames are left out of their part (`shape_in_part` then
/// lists the kept points only, in order).
pub fn hierarchical_factorization(
    tracks: &TrajectoryMatrix,
    parts: &[ArticulatedPart],
    params: &HierarchyParams,
) -> Result<Vec<PartMotion>, Error> {
    params.missing.validate()?;
    params.refine.validate()?;
    check_parts(parts, tracks.points())?;
    let frames = tracks.frames();
    let mut out: Vec<PartMotion> = Vec::with_capacity(parts.len());
    // the anatomical 2 × 3 projection P_f = s_f [r1; r2] of every solved part
    let mut projections: Vec<Vec<Matrix2x3<f64>>> = Vec::with_capacity(parts.len());
    // points seen in fewer than three frames carry no motion: drop them (self-occlusion)
    let parts: Vec<ArticulatedPart> = parts
        .iter()
        .map(|part| {
            let keep: Vec<usize> = (0..part.columns.len())
                .filter(|&j| tracks.track_len(part.columns[j]) >= 3)
                .collect();
            ArticulatedPart {
                columns: keep.iter().map(|&j| part.columns[j]).collect(),
                model_points: keep.iter().map(|&j| part.model_points[j]).collect(),
                ..part.clone()
            }
        })
        .collect();
    check_parts(&parts, tracks.points())?;
    let mut root_scale: Option<Vec<f64>> = None;
    for (k, part) in parts.iter().enumerate() {
        let ctx = |e: Error| match e {
            Error::Degenerate(m) => Error::Degenerate(format!("part {k} ({}): {m}", part.name)),
            Error::Numerical(m) => Error::Numerical(format!("part {k} ({}): {m}", part.name)),
            other => other,
        };
        let observed = MatrixWithMask::from_tracks(tracks, &part.columns, Layout::Interleaved);
        // frames where the part shows at least four points enter its factorization; the
        // others (self-occlusion) are bridged from the nearest such frame below
        let good: Vec<usize> = (0..frames)
            .filter(|&f| {
                part.columns
                    .iter()
                    .filter(|&&c| tracks.is_visible(f, c))
                    .count()
                    >= 4
            })
            .collect();
        if good.len() < 3 {
            return Err(ctx(Error::Degenerate(format!(
                "the part shows at least four of its points in only {} frames; its own \
                 factorization needs three such frames",
                good.len()
            ))));
        }
        let rows: Vec<usize> = good.iter().flat_map(|&f| [2 * f, 2 * f + 1]).collect();
        // points seen in at least three of those frames enter the factorization (the others
        // still enter the shape solve below)
        let fcols: Vec<usize> = (0..part.columns.len())
            .filter(|&j| {
                rows.iter()
                    .step_by(2)
                    .filter(|&&r| observed.mask[(r, j)])
                    .count()
                    >= 3
            })
            .collect();
        if fcols.len() < 4 {
            return Err(ctx(Error::Degenerate(format!(
                "only {} of its points are seen in three of the frames that show four; a \
                 rigid factorization needs four",
                fcols.len()
            ))));
        }
        let sub = MatrixWithMask {
            values: DMatrix::from_fn(rows.len(), fcols.len(), |i, j| {
                observed.values[(rows[i], fcols[j])]
            }),
            mask: DMatrix::from_fn(rows.len(), fcols.len(), |i, j| {
                observed.mask[(rows[i], fcols[j])]
            }),
        };
        let filled = !observed.is_full();
        let w = fill_rigid(&sub, &params.missing).map_err(ctx)?;
        // the seed's eqs. 30-31 with the frame's scale known: every part shares the root's
        // weak-perspective scale, so a child's upgrade uses |i_f| = |j_f| = s_f (root)
        let rf = match (&root_scale, params.metric, params.camera) {
            (Some(s), MetricFrom::Orthonormality, CameraModel::WeakPerspective) => {
                let s_good: Vec<f64> = good.iter().map(|&f| s[f]).collect();
                tomasi_kanade_known_scale(&w, &s_good, DEFAULT_RANK_TOL).map_err(ctx)?
            }
            _ => tomasi_kanade(&w, params.camera).map_err(ctx)?,
        };
        let fmodel: Vec<P3> = fcols.iter().map(|&j| part.model_points[j]).collect();
        let (xm, xm_bar) = centred(&fmodel);
        let (c, b) = similarity_procrustes(&rf.shape, &xm);
        if c.is_nan() || c <= 0.0 {
            return Err(ctx(Error::Degenerate(
                "the factorized shape is a point".into(),
            )));
        }
        let reflected = b.determinant() < 0.0;
        let cb = match params.metric {
            MetricFrom::Orthonormality => b * c,
            MetricFrom::Model => affine_alignment(&rf.shape, &xm).ok_or_else(|| {
                ctx(Error::Degenerate(
                    "the model shape does not fix the affine frame".into(),
                ))
            })?,
        };
        let mut proj = vec![Matrix2x3::zeros(); frames];
        let mut rots = vec![Matrix3::identity(); frames];
        let mut scales = vec![0.0; frames];
        let mut centroid_origin = vec![[0.0; 2]; frames];
        for (gi, &f) in good.iter().enumerate() {
            let m2 = Matrix2x3::from_fn(|r, col| rf.motion[(2 * gi + r, col)]);
            let pf = m2 * cb;
            let (rot, s) = rotation_from_rows(
                &pf.row(0).transpose().into_owned(),
                &pf.row(1).transpose().into_owned(),
            );
            let t = Vector2::new(rf.translation[2 * gi], rf.translation[2 * gi + 1]);
            let o = t - pf * xm_bar;
            proj[f] = pf;
            rots[f] = rot;
            scales[f] = s;
            centroid_origin[f] = [o[0], o[1]];
        }
        // bridged frames: the nearest good frame's rotation relative to the parent (the
        // root: its rotation), the scale following the root's, the nearest centroid origin
        for f in 0..frames {
            if good.binary_search(&f).is_ok() {
                continue;
            }
            let g = *good
                .iter()
                .min_by_key(|&&g| (g.abs_diff(f), g))
                .unwrap_or(&good[0]);
            let (rot, s) = match (part.parent, &root_scale) {
                (Some(p), Some(rs)) => (
                    out[p].cam_from_part[f] * out[p].cam_from_part[g].transpose() * rots[g],
                    scales[g] * rs[f] / rs[g],
                ),
                _ => (rots[g], scales[g]),
            };
            rots[f] = rot;
            scales[f] = s;
            proj[f] = Matrix2x3::from_fn(|r, col| s * rot[(r, col)]);
            centroid_origin[f] = centroid_origin[g];
        }
        if root_scale.is_none() {
            root_scale = Some(scales.clone());
        }
        // a_t: the root keeps its model origin; a child takes its origin from the
        // linked-ends constraint with the parent's solved motion (eq. 24)
        let origin: Vec<[f64; 2]> = match part.parent {
            None => centroid_origin.clone(),
            Some(p) => (0..frames)
                .map(|f| {
                    let o = Vector2::new(out[p].origin_image[f][0], out[p].origin_image[f][1])
                        + projections[p][f] * part.joint_in_parent.coords;
                    [o[0], o[1]]
                })
                .collect(),
        };
        // shape with that origin, per point over its observed frames:
        // X_p = (Σ P_fᵀ P_f)⁻¹ Σ P_fᵀ (w_fp − o_f)
        let mut shape = Vec::with_capacity(part.columns.len());
        let mut sq = 0.0;
        let mut n_obs = 0usize;
        for &col in &part.columns {
            let mut ptp = Matrix3::zeros();
            let mut rhs = Vector3::zeros();
            let seen: Vec<(usize, Vector2<f64>)> = (0..frames)
                .filter_map(|f| tracks.get(f, col).map(|uv| (f, Vector2::new(uv[0], uv[1]))))
                .collect();
            for (f, wf) in &seen {
                ptp += proj[*f].transpose() * proj[*f];
                rhs += proj[*f].transpose() * (wf - Vector2::new(origin[*f][0], origin[*f][1]));
            }
            let x = ptp.try_inverse().map(|inv| inv * rhs).ok_or_else(|| {
                ctx(Error::Degenerate(format!(
                    "the motion does not determine point {col} (seen in {} frames)",
                    seen.len()
                )))
            })?;
            for (f, wf) in &seen {
                let e = wf - Vector2::new(origin[*f][0], origin[*f][1]) - proj[*f] * x;
                sq += e.norm_squared();
                n_obs += 1;
            }
            shape.push(P3::from(x));
        }
        let gap = good
            .iter()
            .map(|&f| {
                (Vector2::new(origin[f][0], origin[f][1])
                    - Vector2::new(centroid_origin[f][0], centroid_origin[f][1]))
                .norm_squared()
            })
            .sum::<f64>()
            / good.len().max(1) as f64;
        projections.push(proj);
        out.push(PartMotion {
            cam_from_part: rots,
            scale: scales,
            origin_image: origin,
            centroid_origin_image: centroid_origin,
            shape_in_part: shape,
            reflected,
            reprojection_rms_px: (sq / (2 * n_obs.max(1)) as f64).sqrt(),
            factorization_rms_px: (sq / (2 * n_obs.max(1)) as f64).sqrt(),
            link_gap_px: gap.sqrt(),
            filled,
            refined: false,
        });
    }
    refine_articulated(tracks, &parts, &out, &params.refine)
}

/// The 3 × 3 `C` minimizing `‖X − C Y‖` (centred 3 × P matrices).
fn affine_alignment(x: &DMatrix<f64>, y: &DMatrix<f64>) -> Option<Matrix3<f64>> {
    let xy = x * y.transpose();
    let yy = y * y.transpose();
    let yy3 = Matrix3::from_fn(|r, c| yy[(r, c)]);
    let inv = yy3.try_inverse()?;
    Some(Matrix3::from_fn(|r, c| xy[(r, c)]) * inv)
}

/// Abduction and flexion of a joint, radians (abduction is 0 for a hinge).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointAngles {
    /// Rotation about the joint's z axis.
    pub abduction: f64,
    /// Rotation about the joint's y axis.
    pub flexion: f64,
}

fn rz(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}
fn ry(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// The closest `Ry(θ)` to `m` in the Frobenius norm.
pub fn project_hinge(m: &Matrix3<f64>) -> f64 {
    (m[(0, 2)] - m[(2, 0)]).atan2(m[(0, 0)] + m[(2, 2)])
}

/// The closest `Rz(α) Ry(β)` to `m` in the Frobenius norm (block coordinate ascent from the
/// Z-Y-X Euler angles; each block is the closed-form 1-DOF projection).
pub fn project_two_axis(m: &Matrix3<f64>) -> (f64, f64) {
    let (mut a, mut b, _) = euler_zyx(m);
    for _ in 0..100 {
        let n = rz(a).transpose() * m; // ≈ Ry(b)
        let b_new = project_hinge(&n);
        let k = m * ry(b_new).transpose(); // ≈ Rz(a)
        let a_new = (k[(1, 0)] - k[(0, 1)]).atan2(k[(0, 0)] + k[(1, 1)]);
        let done = (a_new - a).abs() < 1e-14 && (b_new - b).abs() < 1e-14;
        a = a_new;
        b = b_new;
        if done {
            break;
        }
    }
    (a, b)
}

/// Z-Y-X Euler angles `(z, y, x)` with `m = Rz(z) Ry(y) Rx(x)`.
pub fn euler_zyx(m: &Matrix3<f64>) -> (f64, f64, f64) {
    let z = m[(1, 0)].atan2(m[(0, 0)]);
    let y = (-m[(2, 0)]).atan2((m[(2, 1)].powi(2) + m[(2, 2)].powi(2)).sqrt());
    let x = m[(2, 1)].atan2(m[(2, 2)]);
    (z, y, x)
}

/// The joint angles of a relative rotation `parent_from_child`, with or without projecting it
/// onto the joint's degrees of freedom first.
pub fn joint_angles(
    parent_from_child: &Matrix3<f64>,
    base: &Matrix3<f64>,
    joint: JointModel,
    project: bool,
) -> JointAngles {
    let m = base.transpose() * parent_from_child;
    match (joint, project) {
        (JointModel::Root, _) => JointAngles {
            abduction: 0.0,
            flexion: 0.0,
        },
        (JointModel::Hinge, true) => JointAngles {
            abduction: 0.0,
            flexion: project_hinge(&m),
        },
        (JointModel::TwoAxis, true) => {
            let (a, b) = project_two_axis(&m);
            JointAngles {
                abduction: a,
                flexion: b,
            }
        }
        (JointModel::Hinge, false) => JointAngles {
            abduction: 0.0,
            flexion: m[(0, 2)].atan2(m[(0, 0)]),
        },
        (JointModel::TwoAxis, false) => {
            let (a, b, _) = euler_zyx(&m);
            JointAngles {
                abduction: a,
                flexion: b,
            }
        }
    }
}

/// Joint angles of every non-root part in every frame (`[part][frame]`, the root's empty).
pub fn tree_joint_angles(
    parts: &[ArticulatedPart],
    motions: &[PartMotion],
    project: bool,
) -> Vec<Vec<JointAngles>> {
    parts
        .iter()
        .zip(motions)
        .map(|(part, m)| match part.parent {
            None => Vec::new(),
            Some(p) => m
                .cam_from_part
                .iter()
                .zip(&motions[p].cam_from_part)
                .map(|(rc, rp)| {
                    joint_angles(&(rp.transpose() * rc), &part.base, part.joint, project)
                })
                .collect(),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projections_recover_exact_joint_rotations_and_ignore_a_twist() {
        let m = rz(0.3) * ry(-0.7);
        let (a, b) = project_two_axis(&m);
        assert!(
            (a - 0.3).abs() < 1e-12 && (b + 0.7).abs() < 1e-12,
            "{a} {b}"
        );
        assert!((project_hinge(&ry(1.1)) - 1.1).abs() < 1e-12);
        // a small twist about x: the projection still reads close angles
        let twisted = ry(0.5) * nalgebra::Rotation3::from_euler_angles(0.02, 0.0, 0.0).into_inner();
        assert!((project_hinge(&twisted) - 0.5).abs() < 1e-3);
    }
}
