//! The four N × N adjacency matrices of seed 001 "Combine segments", over common frames.
//!
//! For two bodies n1, n2 seen together in the common frames CF (the frames where both have a
//! pose), with `w_from_n[i] = (R_i^n, T_i^n)`:
//!
//! - **rotation**: the relative rotation R_i^{n1,n2} = (R_i^n1)ᵀ R_i^n2 (seed eq. 11) is constant
//!   when n1 and n2 are one rigid body. Its spread is the mean squared geodesic angle to its
//!   chordal L2 mean R̄ (the rotation nearest to the mean of the matrices):
//!   `(1/|CF|) Σ_i ∠(R̄ᵀ R_i^{n1,n2})²`, rad².
//! - **translation**: the position of n2's origin in n1's frame, t_i = (R_i^n1)ᵀ (T_i^n2 − T_i^n1),
//!   is constant for one rigid body; its spread is `(1/|CF|) Σ_i ‖t_i − t̄‖²`, units².
//! - **centroid**: the mean over CF of the distance between the two bodies' inlier centroids in
//!   w, units.
//! - **min_distance**: the smallest distance between an inlier point of n1 and one of n2 over
//!   (up to `max_frames` evenly spaced) common frames, units.
//!
//! A pair with fewer than `min_common_frames` common frames has no entry (`None`): it is never
//! nominated for a merge.

use asfm_types::geom::{Iso3, P3};
use asfm_types::{FrameIdx, RigidBody};
use nalgebra::{Matrix3, Rotation3};
use rayon::prelude::*;

/// The four matrices, in the order the merge log names them.
pub const MATRIX_NAMES: [&str; 4] = ["rotation", "translation", "centroid", "min_distance"];

/// The four adjacency values of one pair of bodies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairAdjacency {
    /// Number of common frames.
    pub common_frames: usize,
    /// Mean squared geodesic distance of the relative rotation to its chordal mean, rad².
    pub rotation_var: f64,
    /// Variance of n2's origin in n1's frame, units².
    pub translation_var: f64,
    /// Mean distance of the inlier centroids, units.
    pub centroid_distance: f64,
    /// Minimum inlier point distance over the sampled common frames, units.
    pub min_distance: f64,
}

impl PairAdjacency {
    /// The value of matrix `m` (index into [`MATRIX_NAMES`]).
    pub fn value(&self, m: usize) -> f64 {
        match m {
            0 => self.rotation_var,
            1 => self.translation_var,
            2 => self.centroid_distance,
            _ => self.min_distance,
        }
    }
}

/// The adjacency of every pair of a list of bodies: a symmetric N × N table with `None` on the
/// diagonal and for pairs without enough common frames.
#[derive(Debug, Clone, PartialEq)]
pub struct Adjacency {
    n: usize,
    entries: Vec<Option<PairAdjacency>>,
}

impl Adjacency {
    /// Number of bodies N.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether there are no bodies.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The entry of the pair (a, b), symmetric.
    pub fn get(&self, a: usize, b: usize) -> Option<&PairAdjacency> {
        self.entries[a * self.n + b].as_ref()
    }

    /// The `count` nearest bodies of `a` in matrix `m` (ascending value, ties by index), among
    /// the pairs that have an entry and whose value is finite.
    pub fn nearest(&self, a: usize, m: usize, count: usize) -> Vec<usize> {
        let mut row: Vec<(f64, usize)> = (0..self.n)
            .filter_map(|b| self.get(a, b).map(|e| (e.value(m), b)))
            .filter(|(v, _)| v.is_finite())
            .collect();
        row.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        row.into_iter().take(count).map(|(_, b)| b).collect()
    }
}

/// The frames both bodies are seen in, with the index of each in either body's lists.
pub fn common_frames(a: &RigidBody, b: &RigidBody) -> Vec<(FrameIdx, usize, usize)> {
    a.common_frames(b)
}

/// At most `max` entries of `items`, evenly spaced, first and last included.
pub fn evenly_spaced<T: Copy>(items: &[T], max: usize) -> Vec<T> {
    let n = items.len();
    if n <= max || max == 0 {
        return items.to_vec();
    }
    if max == 1 {
        return vec![items[0]];
    }
    (0..max)
        .map(|k| items[(k * (n - 1) + (max - 1) / 2) / (max - 1)])
        .collect()
}

/// The inlier shape points of a body (all points when none is flagged inlier).
pub fn inlier_shape(body: &RigidBody) -> Vec<P3> {
    let inl: Vec<P3> = body
        .shape_in_body
        .iter()
        .zip(&body.inlier)
        .filter(|(_, ok)| **ok)
        .map(|(p, _)| *p)
        .collect();
    if inl.is_empty() {
        body.shape_in_body.clone()
    } else {
        inl
    }
}

fn centroid(points: &[P3]) -> P3 {
    let n = points.len().max(1) as f64;
    P3::from(
        points
            .iter()
            .fold(nalgebra::Vector3::zeros(), |s, p| s + p.coords)
            / n,
    )
}

/// The closest distance between two point sets (brute force; +∞ when one is empty).
pub fn closest_distance(a: &[P3], b: &[P3]) -> f64 {
    let mut best = f64::INFINITY;
    for p in a {
        for q in b {
            let d2 = (p - q).norm_squared();
            if d2 < best {
                best = d2;
            }
        }
    }
    best.sqrt()
}

/// The typical spacing of the bodies' points: the median over every inlier point of the
/// distance to its nearest neighbour in its own body's shape, units (`None` without any body
/// of two points or more).
pub fn point_spacing(bodies: &[&RigidBody]) -> Option<f64> {
    let mut nearest: Vec<f64> = Vec::new();
    for body in bodies {
        let shape = inlier_shape(body);
        for (i, p) in shape.iter().enumerate() {
            let d2 = shape
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, q)| (p - q).norm_squared())
                .fold(f64::INFINITY, f64::min);
            if d2.is_finite() {
                nearest.push(d2.sqrt());
            }
        }
    }
    if nearest.is_empty() {
        return None;
    }
    nearest.sort_by(f64::total_cmp);
    Some(nearest[nearest.len() / 2])
}

/// The rotation nearest (Frobenius) to a 3 × 3 matrix: U Vᵀ with the sign of the last singular
/// vector flipped when needed. `None` for a non-finite or degenerate matrix.
pub fn nearest_rotation(m: &Matrix3<f64>) -> Option<Rotation3<f64>> {
    if !m.iter().all(|x| x.is_finite()) {
        return None;
    }
    let svd = m.svd(true, true);
    let u = svd.u?;
    let v_t = svd.v_t?;
    let mut r = u * v_t;
    if r.determinant() < 0.0 {
        let mut u2 = u;
        u2.column_mut(2).neg_mut();
        r = u2 * v_t;
    }
    Some(Rotation3::from_matrix_unchecked(r))
}

/// The rotation angle of `r` in [0, π], accurate near 0 and π: atan2 of the skew part's norm
/// and the trace, never NaN.
pub fn geodesic_angle(r: &Rotation3<f64>) -> f64 {
    let m = r.matrix();
    let skew = nalgebra::Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    );
    (0.5 * skew.norm()).atan2(0.5 * (m.trace() - 1.0))
}

/// The adjacency of one pair of bodies with precomputed inlier shapes.
pub fn pair_adjacency(
    a: &RigidBody,
    shape_a: &[P3],
    b: &RigidBody,
    shape_b: &[P3],
    min_common_frames: usize,
    max_frames: usize,
) -> Option<PairAdjacency> {
    let cf = common_frames(a, b);
    if cf.len() < min_common_frames.max(1) || shape_a.is_empty() || shape_b.is_empty() {
        return None;
    }
    let n = cf.len() as f64;
    let pose = |body: &RigidBody, k: usize| -> Iso3 { body.w_from_body[k] };
    // Relative rotations and n2's origin in n1's frame.
    let rel: Vec<(Rotation3<f64>, nalgebra::Vector3<f64>)> = cf
        .iter()
        .map(|&(_, ia, ib)| {
            let (pa, pb) = (pose(a, ia), pose(b, ib));
            let a_from_b = pa.inverse() * pb;
            (
                a_from_b.rotation.to_rotation_matrix(),
                a_from_b.translation.vector,
            )
        })
        .collect();
    let sum = rel
        .iter()
        .fold(Matrix3::zeros(), |s, (r, _)| s + r.matrix());
    let mean_rot = nearest_rotation(&(sum / n))?;
    let rotation_var = rel
        .iter()
        .map(|(r, _)| geodesic_angle(&(mean_rot.inverse() * r)).powi(2))
        .sum::<f64>()
        / n;
    let mean_t = rel
        .iter()
        .fold(nalgebra::Vector3::zeros(), |s, (_, t)| s + t)
        / n;
    let translation_var = rel
        .iter()
        .map(|(_, t)| (t - mean_t).norm_squared())
        .sum::<f64>()
        / n;
    let (ca, cb) = (centroid(shape_a), centroid(shape_b));
    let centroid_distance = cf
        .iter()
        .map(|&(_, ia, ib)| (pose(a, ia) * ca - pose(b, ib) * cb).norm())
        .sum::<f64>()
        / n;
    let min_distance = evenly_spaced(&cf, max_frames)
        .iter()
        .map(|&(_, ia, ib)| {
            let pa: Vec<P3> = shape_a.iter().map(|p| pose(a, ia) * p).collect();
            let pb: Vec<P3> = shape_b.iter().map(|p| pose(b, ib) * p).collect();
            closest_distance(&pa, &pb)
        })
        .fold(f64::INFINITY, f64::min);
    let out = PairAdjacency {
        common_frames: cf.len(),
        rotation_var,
        translation_var,
        centroid_distance,
        min_distance,
    };
    [
        out.rotation_var,
        out.translation_var,
        out.centroid_distance,
        out.min_distance,
    ]
    .iter()
    .all(|x| x.is_finite())
    .then_some(out)
}

/// The adjacency of every pair of `bodies` (pairs computed in parallel, stored in a fixed
/// order, so the result does not depend on the thread count).
pub fn adjacency(bodies: &[&RigidBody], min_common_frames: usize, max_frames: usize) -> Adjacency {
    let n = bodies.len();
    let shapes: Vec<Vec<P3>> = bodies.iter().map(|b| inlier_shape(b)).collect();
    let pairs: Vec<(usize, usize)> = (0..n)
        .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
        .collect();
    let values: Vec<Option<PairAdjacency>> = pairs
        .par_iter()
        .map(|&(a, b)| {
            pair_adjacency(
                bodies[a],
                &shapes[a],
                bodies[b],
                &shapes[b],
                min_common_frames,
                max_frames,
            )
        })
        .collect();
    let mut entries = vec![None; n * n];
    for (&(a, b), v) in pairs.iter().zip(values) {
        entries[a * n + b] = v;
        entries[b * n + a] = v;
    }
    Adjacency { n, entries }
}

#[cfg(test)]
mod tests {
    use super::*;
    use asfm_types::geom::{Rot3, V3};
    use nalgebra::Translation3;

    fn body(frames: Vec<usize>, poses: Vec<Iso3>, shape: Vec<P3>) -> RigidBody {
        let n = shape.len();
        RigidBody {
            segment: 0,
            frames,
            w_from_body: poses,
            points: (0..n).collect(),
            shape_in_body: shape,
            inlier: vec![true; n],
            point_rms_px: vec![0.0; n],
            cost: 0.0,
            reprojection_rms_px: 0.0,
            smoothness_weight: 0.0,
            iterations: 0,
            rejected_sightings: Vec::new(),
            residual_count: 0,
        }
    }

    fn spin(f: usize, rate: f64) -> Iso3 {
        Iso3::from_parts(
            Translation3::new(f as f64 * 0.1, 0.0, 0.0),
            Rot3::from_axis_angle(&V3::z_axis(), rate * f as f64),
        )
    }

    #[test]
    fn one_rigid_body_in_two_frames_of_reference_has_zero_spread() {
        // Body b is body a seen through a constant offset a_from_b: relative motion constant.
        let a_from_b = Iso3::from_parts(
            Translation3::new(1.0, 2.0, -0.5),
            Rot3::from_axis_angle(&V3::x_axis(), 0.7),
        );
        let frames: Vec<usize> = (0..10).collect();
        let pa: Vec<Iso3> = frames.iter().map(|&f| spin(f, 0.2)).collect();
        let pb: Vec<Iso3> = pa.iter().map(|p| p * a_from_b).collect();
        let a = body(
            frames.clone(),
            pa,
            vec![P3::origin(), P3::new(1.0, 0.0, 0.0)],
        );
        let b = body(frames, pb, vec![P3::new(0.0, 0.0, 1.0)]);
        let e = pair_adjacency(&a, &a.shape_in_body, &b, &b.shape_in_body, 2, 100).unwrap();
        assert!(e.rotation_var < 1e-20, "rotation spread {}", e.rotation_var);
        assert!(
            e.translation_var < 1e-20,
            "translation spread {}",
            e.translation_var
        );
        assert_eq!(e.common_frames, 10);
    }

    #[test]
    fn relative_spin_gives_the_variance_of_a_uniform_angle_ramp() {
        // b spins at 0.1 rad/frame relative to a over 11 frames: angles −0.5..0.5 around the
        // mean, so the mean squared deviation is 0.1² × Σ k² / 11 for k = −5..5 = 0.1.
        let frames: Vec<usize> = (0..11).collect();
        let pa: Vec<Iso3> = frames.iter().map(|_| Iso3::identity()).collect();
        let pb: Vec<Iso3> = frames
            .iter()
            .map(|&f| {
                Iso3::from_parts(
                    Translation3::identity(),
                    Rot3::from_axis_angle(&V3::y_axis(), 0.1 * f as f64),
                )
            })
            .collect();
        let a = body(frames.clone(), pa, vec![P3::origin()]);
        let b = body(frames, pb, vec![P3::new(3.0, 4.0, 0.0)]);
        let e = pair_adjacency(&a, &a.shape_in_body, &b, &b.shape_in_body, 2, 100).unwrap();
        let expected = 0.01 * (2.0 * (1..=5).map(|k| (k * k) as f64).sum::<f64>()) / 11.0;
        assert!(
            (e.rotation_var - expected).abs() < 1e-9,
            "rotation spread {} vs {expected}",
            e.rotation_var
        );
        // The shapes are a single point each, 5 units apart while b spins about y through the
        // origin: |(3 cos φ, 4, −3 sin φ)| = 5 always.
        assert!((e.centroid_distance - 5.0).abs() < 1e-12);
        assert!((e.min_distance - 5.0).abs() < 1e-12);
    }

    #[test]
    fn pairs_without_enough_common_frames_have_no_entry() {
        let a = body(vec![0, 1, 2], vec![Iso3::identity(); 3], vec![P3::origin()]);
        let b = body(vec![2, 3, 4], vec![Iso3::identity(); 3], vec![P3::origin()]);
        assert!(pair_adjacency(&a, &a.shape_in_body, &b, &b.shape_in_body, 2, 10).is_none());
        assert!(pair_adjacency(&a, &a.shape_in_body, &b, &b.shape_in_body, 1, 10).is_some());
        let adj = adjacency(&[&a, &b], 2, 10);
        assert!(adj.get(0, 1).is_none());
        assert!(adj.nearest(0, 0, 2).is_empty());
    }

    #[test]
    fn nearest_orders_by_value_then_index() {
        let frames: Vec<usize> = (0..4).collect();
        let mk = |x: f64| {
            body(
                frames.clone(),
                vec![Iso3::translation(x, 0.0, 0.0); 4],
                vec![P3::origin()],
            )
        };
        let bodies = [mk(0.0), mk(3.0), mk(-1.0), mk(1.0)];
        let refs: Vec<&RigidBody> = bodies.iter().collect();
        let adj = adjacency(&refs, 2, 10);
        // Centroid distances from body 0: 3, 1, 1 -> nearest two: 2 then 3 (tie by index).
        assert_eq!(adj.nearest(0, 2, 2), vec![2, 3]);
        assert_eq!(adj.nearest(1, 3, 1), vec![3]);
    }

    #[test]
    fn evenly_spaced_keeps_the_ends() {
        let v: Vec<usize> = (0..10).collect();
        assert_eq!(evenly_spaced(&v, 3), vec![0, 5, 9]);
        assert_eq!(evenly_spaced(&v, 20), v);
        assert_eq!(evenly_spaced(&v, 2), vec![0, 9]);
    }

    #[test]
    fn nearest_rotation_of_a_rotation_is_itself() {
        let r = Rotation3::from_axis_angle(&V3::x_axis(), 0.3);
        let back = nearest_rotation(r.matrix()).unwrap();
        assert!((back.matrix() - r.matrix()).norm() < 1e-12);
        assert!(nearest_rotation(&Matrix3::from_element(f64::NAN)).is_none());
    }
}
