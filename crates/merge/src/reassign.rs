//! Point reassignment after merging (ours; the seed stops at the merge).
//!
//! A segment that mixes two parts keeps its foreign points through the merge: the union test
//! asks whether two segments move together, not whether every point of a segment moves with
//! it. Once the components are fitted, every point can be asked the question directly: under
//! which component's motion does its track reproject best? A point is triangulated in each
//! candidate body's frame from its sightings (the linear ray-distance solve of seed 001 eqs.
//! 3-4, written in the body frame through the body's per-frame pose, then reweighted once by
//! depth so it approximates the image error), and its reprojection RMS under that body is the
//! score. It moves only when it is poorly explained by its own component (residual scale above
//! `outlier_factor` × the component's median) and another component explains it clearly better
//! (below `ratio` × its own); points near a joint, which both sides explain, and points seen
//! too few times to tell, stay where they are.

use asfm_types::geom::{P3, V3};
use asfm_types::{Camera, FrameIdx, Observations, PointIdx, RigidBody};
use nalgebra::Matrix3;

/// A point's reprojection error under one body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointScore {
    /// The residual scale over the sightings the body has a pose for, pixels:
    /// `sqrt(SSR / (2n − 3))` for `n` sightings (3 of the 2n residuals are spent on the
    /// triangulated point, so a point seen twice is not scored as perfect).
    pub rms_px: f64,
    /// The share of the point's sightings the body has a pose for, in [0, 1].
    pub coverage: f64,
    /// How many sightings were scored.
    pub sightings: usize,
    /// The triangulated position in the body's frame.
    pub position: P3,
    /// The variance of that position along its least certain direction (the depth, for a
    /// short baseline) per pixel² of image noise, units² / px²: the largest eigenvalue of
    /// `A⁻¹ / f²` for the depth-weighted ray normal matrix `A` and the mean focal length `f`.
    pub position_var_per_px2: f64,
}

/// Triangulates track `p` as a point fixed in `body` and returns its reprojection RMS; `None`
/// when fewer than two sightings fall in the body's frames, the rays are parallel, or the
/// point lands behind a camera.
pub fn score_point(
    observations: &Observations,
    cameras: &[Camera],
    body: &RigidBody,
    p: PointIdx,
) -> Option<PointScore> {
    let track = observations.tracks.track(p);
    if track.is_empty() {
        return None;
    }
    let covered: Vec<(FrameIdx, [f64; 2])> = track
        .iter()
        .copied()
        .filter(|(f, _)| *f < cameras.len() && body.pose_at(*f).is_some())
        .collect();
    if covered.len() < 2 {
        return None;
    }
    // Rays in the body frame: origin o_f = body_from_w · C_f, direction d_f.
    let rays: Vec<(P3, V3)> = covered
        .iter()
        .filter_map(|(f, uv)| {
            let body_from_w = body.pose_at(*f)?.inverse();
            let cam = &cameras[*f];
            Some((
                body_from_w * cam.center_in_w(),
                body_from_w.rotation * cam.ray_in_w(*uv),
            ))
        })
        .collect();
    let solve = |weights: &[f64]| -> Option<(P3, Matrix3<f64>)> {
        let mut a = Matrix3::zeros();
        let mut b = V3::zeros();
        for ((o, d), w) in rays.iter().zip(weights) {
            let proj = Matrix3::identity() - d * d.transpose();
            a += *w * proj;
            b += *w * (proj * o.coords);
        }
        a.try_inverse().map(|inv| (P3::from(inv * b), inv))
    };
    let (mut x, _) = solve(&vec![1.0; rays.len()])?;
    // One reweighting by inverse squared depth turns the ray distance into an angle.
    let weights: Vec<f64> = rays
        .iter()
        .map(|(o, d)| {
            let depth = (x - o).dot(d);
            if depth > 0.0 {
                1.0 / (depth * depth)
            } else {
                0.0
            }
        })
        .collect();
    if weights.iter().all(|w| *w == 0.0) {
        return None;
    }
    let (xw, a_inv) = solve(&weights)?;
    x = xw;
    // With weights 1/depth² the ray distances are angles, whose noise is σ/f per pixel σ.
    let focal = covered
        .iter()
        .map(|(f, _)| 0.5 * (cameras[*f].intrinsics.fx + cameras[*f].intrinsics.fy))
        .sum::<f64>()
        / covered.len() as f64;
    let a_inv = 0.5 * (a_inv + a_inv.transpose());
    let position_var_per_px2 = a_inv.symmetric_eigen().eigenvalues.max().max(0.0) / (focal * focal);
    let mut sum = 0.0;
    for (f, uv) in &covered {
        let w_from_body = body.pose_at(*f)?;
        let seen = cameras[*f].project(&(w_from_body * x))?;
        sum += (seen[0] - uv[0]).powi(2) + (seen[1] - uv[1]).powi(2);
    }
    Some(PointScore {
        rms_px: (sum / (2 * covered.len() - 3) as f64).sqrt(),
        coverage: covered.len() as f64 / track.len() as f64,
        sightings: covered.len(),
        position: x,
        position_var_per_px2,
    })
}

/// The level of one point's `q = (own score / other score)²` for a point seen `sightings`
/// times: two residual scales with `k = 2 n − 3` degrees of freedom each make `ln q` about
/// normal with variance `4 / k`, so under "the other explains it no better" `q` exceeds
/// `exp(z_α √(4 / k))` with probability α. +∞ for a point seen fewer than twice.
pub fn point_level(sightings: usize, alpha: f64) -> f64 {
    let dof = 2.0 * sightings as f64 - 3.0;
    if dof <= 0.0 {
        return f64::INFINITY;
    }
    (asfm_types::stats::normal_quantile_upper(alpha) * (4.0 / dof).sqrt()).exp()
}

/// The decision rule for one point, given its score under its own component (`own_rms_px`,
/// already corrected for the own fit's motion degrees of freedom; +∞ when it has none), the
/// noise level `noise_px` (the median score) and its scores under the others
/// (`(component, score)`): the component it should move to, if any. It moves to the
/// best-scoring other component that covers at least `min_coverage` of its sightings when
/// that one explains it significantly better, `(own / other)²` above [`point_level`] at
/// significance `alpha`, or when its own component fails to explain it at the noise level
/// and the other does: `k s² / σ² > χ²_k(α)` for own, `≤` for the other, `k = 2 n − 3`
/// (stage version 13; before, fixed factors: own above 1.5 × the noise level and the other
/// below 0.6 × own).
pub fn best_move(
    own_rms_px: f64,
    sightings: usize,
    noise_px: f64,
    others: &[(usize, PointScore)],
    alpha: f64,
    min_coverage: f64,
) -> Option<usize> {
    let best = others
        .iter()
        .filter(|(_, s)| s.coverage >= min_coverage && s.rms_px.is_finite())
        .min_by(|x, y| x.1.rms_px.total_cmp(&y.1.rms_px).then(x.0.cmp(&y.0)))?;
    if !own_rms_px.is_finite() {
        return Some(best.0);
    }
    if best.1.rms_px >= own_rms_px {
        return None;
    }
    let better = (own_rms_px / best.1.rms_px).powi(2) > point_level(sightings, alpha);
    let explained = |rms: f64| explained(rms, sightings, noise_px, alpha);
    (better || (!explained(own_rms_px) && explained(best.1.rms_px))).then_some(best.0)
}

/// Whether a residual scale `rms_px` over `sightings` sightings is the noise `noise_px` at
/// significance `alpha`: `k s² / σ² ≤ χ²_k(α)`, `k = 2 n − 3`.
pub fn explained(rms_px: f64, sightings: usize, noise_px: f64, alpha: f64) -> bool {
    let dof = (2 * sightings).saturating_sub(3);
    dof > 0
        && noise_px > 0.0
        && rms_px.is_finite()
        && dof as f64 * (rms_px / noise_px).powi(2) <= asfm_types::stats::chi2_quantile(dof, alpha)
}

/// The other components that explain a point as well as its own does, when the motion cannot
/// tell them apart: its own score is the noise ([`explained`]), and so is each returned
/// other's, which covers at least `min_coverage` of its sightings and is not significantly
/// worse, `(other / own)²` at most [`point_level`]. Empty for a point the motion assigns
/// (its own component is the only one that explains it) or one its own does not explain.
pub fn equally_explained(
    own: &PointScore,
    noise_px: f64,
    others: &[(usize, PointScore)],
    alpha: f64,
    min_coverage: f64,
) -> Vec<usize> {
    if !explained(own.rms_px, own.sightings, noise_px, alpha) {
        return Vec::new();
    }
    let level = point_level(own.sightings, alpha);
    others
        .iter()
        .filter(|(_, s)| {
            s.coverage >= min_coverage
                && explained(s.rms_px, s.sightings, noise_px, alpha)
                && (s.rms_px / own.rms_px.max(1e-12)).powi(2) <= level
        })
        .map(|(c, _)| *c)
        .collect()
}

/// The closest distance from `x` to a point of `shape` (+∞ for an empty one).
pub fn nearest_distance(x: &P3, shape: &[P3]) -> f64 {
    shape
        .iter()
        .map(|q| (q - x).norm_squared())
        .fold(f64::INFINITY, f64::min)
        .sqrt()
}

/// The point spacing of a set of shapes: the median over every point of the distance to its
/// nearest neighbour in the same shape; `None` when no shape has two points.
pub fn point_spacing(shapes: &[Vec<P3>]) -> Option<f64> {
    let mut nearest: Vec<f64> = Vec::new();
    for shape in shapes {
        if shape.len() < 2 {
            continue;
        }
        for (i, x) in shape.iter().enumerate() {
            let d = shape
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, q)| (q - x).norm_squared())
                .fold(f64::INFINITY, f64::min);
            nearest.push(d.sqrt());
        }
    }
    let s = asfm_types::stats::median(&mut nearest)?;
    (s.is_finite() && s > 0.0).then_some(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn score(rms_px: f64) -> PointScore {
        PointScore {
            rms_px,
            coverage: 1.0,
            sightings: 20,
            position: P3::origin(),
            position_var_per_px2: 0.0,
        }
    }

    #[test]
    fn a_well_explained_point_stays() {
        // 20 sightings: the level is exp(3.09 √(4/37)) = 2.76 in q, 1.66 in rms.
        assert_eq!(
            best_move(0.55, 20, 0.5, &[(1, score(0.45))], 1e-3, 0.9),
            None
        );
    }

    #[test]
    fn a_poorly_explained_point_moves_to_the_clearly_better_body() {
        let others = [(1, score(3.0)), (2, score(0.6)), (3, score(0.6))];
        assert_eq!(best_move(4.0, 20, 0.5, &others, 1e-3, 0.9), Some(2));
        // Not clearly better, and neither explains it at the noise level: stays.
        assert_eq!(best_move(4.0, 20, 0.5, &[(1, score(2.5))], 1e-3, 0.9), None);
        // Own fails at the noise level, the other explains it: moves, even when the ratio
        // alone is not significant (a short track: q = 3.7 against a level of 3.9).
        assert_eq!(
            best_move(1.1, 12, 0.5, &[(1, score(0.57))], 1e-3, 0.9),
            Some(1)
        );
        // Better, but seen by that body in too few of its frames: stays.
        let thin = PointScore {
            rms_px: 0.5,
            coverage: 0.5,
            sightings: 10,
            position: P3::origin(),
            position_var_per_px2: 0.0,
        };
        assert_eq!(best_move(4.0, 20, 0.5, &[(1, thin)], 1e-3, 0.9), None);
        // A point its own component cannot score goes to the best one that covers it.
        assert_eq!(
            best_move(f64::INFINITY, 20, 0.5, &others, 1e-3, 0.9),
            Some(2)
        );
    }

    #[test]
    fn only_bodies_that_explain_a_point_as_well_as_its_own_are_equal() {
        let own = score(0.5);
        let others = [(1, score(0.52)), (2, score(3.0)), (3, score(0.49))];
        assert_eq!(equally_explained(&own, 0.5, &others, 1e-3, 0.9), vec![1, 3]);
        // Its own body does not explain it: the motion decides, not the neighbours.
        assert!(equally_explained(&score(3.0), 0.5, &others, 1e-3, 0.9).is_empty());
        // Explained, but over too few of its sightings.
        let thin = PointScore {
            coverage: 0.5,
            ..score(0.5)
        };
        assert!(equally_explained(&own, 0.5, &[(1, thin)], 1e-3, 0.9).is_empty());
        assert!(
            (nearest_distance(
                &P3::new(1.0, 0.0, 0.0),
                &[P3::origin(), P3::new(3.0, 0.0, 0.0)]
            ) - 1.0)
                .abs()
                < 1e-12
        );
        // Spacings 1, 1, 2 (the third point's nearest is 2 away) and 0.5, 0.5: median 1.
        let line = vec![P3::origin(), P3::new(1.0, 0.0, 0.0), P3::new(3.0, 0.0, 0.0)];
        let pair = vec![P3::origin(), P3::new(0.0, 0.5, 0.0)];
        assert_eq!(point_spacing(&[line, pair, vec![P3::origin()]]), Some(1.0));
        assert_eq!(point_spacing(&[vec![P3::origin()]]), None);
    }

    #[test]
    fn the_point_level_narrows_with_sightings() {
        assert!(point_level(100, 1e-3) < point_level(10, 1e-3));
        assert!(point_level(1, 1e-3).is_infinite());
        assert!((point_level(20, 1e-3) - 2.76).abs() < 0.01);
    }
}
