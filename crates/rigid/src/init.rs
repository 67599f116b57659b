//! Initialization (seed 001 eqs. 7-10): the scaled orthographic model scored over many seeds
//! of a constant Euler axis with a linearly changing angle; translation from the ray space.

use crate::problem::{BodyData, BodyParam};
use crate::{Error, Params};
use asfm_factor::scaled_ortho::{OrthoFrame, OrthoSighting, ScaledOrtho};
use asfm_types::geom::V3;
use asfm_types::{RaySpace, SegmentIdx};
use nalgebra::{Matrix3, UnitQuaternion};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// The rayspace estimate of a point at a frame (global indices).
fn estimate(rayspace: &RaySpace, point: usize, frame: usize) -> Option<V3> {
    let pr = rayspace.points.get(point)?;
    pr.estimates
        .binary_search_by_key(&frame, |e| e.frame)
        .ok()
        .map(|i| pr.estimates[i].p_in_w.coords)
}

/// The per-frame ray-space centers `S̄_i` of the visible points, and for every local frame the
/// local points whose estimate entered the center. Frames without any estimate take the
/// center of the nearest frame that has one.
fn rayspace_centers(
    data: &BodyData,
    rayspace: &RaySpace,
    active: &[bool],
) -> Result<(Vec<V3>, Vec<Vec<usize>>), Error> {
    let nf = data.frames.len();
    let mut sum = vec![V3::zeros(); nf];
    let mut members: Vec<Vec<usize>> = vec![vec![]; nf];
    for (k, s) in data.sightings.iter().enumerate() {
        if !active[k] {
            continue;
        }
        if let Some(e) = estimate(rayspace, data.points[s.point], data.frames[s.frame]) {
            sum[s.frame] += e;
            members[s.frame].push(s.point);
        }
    }
    let known: Vec<usize> = (0..nf).filter(|&f| !members[f].is_empty()).collect();
    if known.is_empty() {
        return Err(Error::Degenerate {
            reason: "no ray-space estimate for any sighting of the body".into(),
        });
    }
    let mut centers = vec![V3::zeros(); nf];
    for f in 0..nf {
        let src = if members[f].is_empty() {
            // nearest frame with an estimate (ties: the earlier)
            *known
                .iter()
                .min_by_key(|&&g| (g as i64 - f as i64).unsigned_abs())
                .unwrap_or(&known[0])
        } else {
            f
        };
        centers[f] = sum[src] / members[src].len() as f64;
    }
    Ok((centers, members))
}

/// A unit axis drawn uniformly on the sphere.
fn random_axis(rng: &mut ChaCha8Rng) -> V3 {
    let z: f64 = rng.random_range(-1.0..=1.0);
    let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let r = (1.0 - z * z).max(0.0).sqrt();
    V3::new(r * a.cos(), r * a.sin(), z)
}

/// The generator of seed `s` of body `segment`: `(params.seed, segment)` picks the key and `s`
/// the stream, so every seed is reproducible alone and independent of the thread count.
fn seed_rng(seed: u64, segment: SegmentIdx, s: usize) -> ChaCha8Rng {
    let key = seed ^ (segment as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let mut rng = ChaCha8Rng::seed_from_u64(key);
    rng.set_stream(s as u64);
    rng
}

/// The rotations of seed `s`: `R_i = exp(φ_i a)`, `φ_i = slope · (frame_i − frame_0)`. Seed 0
/// is the static body (slope 0), so a body that barely moves is always among the candidates.
fn seed_rotations(
    data: &BodyData,
    params: &Params,
    segment: SegmentIdx,
    s: usize,
) -> Vec<Matrix3<f64>> {
    let (axis, slope) = if s == 0 {
        (V3::z(), 0.0)
    } else {
        let mut rng = seed_rng(params.seed, segment, s);
        let axis = random_axis(&mut rng);
        let max = params.init_max_rate_rad_per_frame;
        let slope: f64 = if max > 0.0 {
            rng.random_range(-max..=max)
        } else {
            0.0
        };
        (axis, slope)
    };
    let f0 = data.frames[0] as f64;
    data.frames
        .iter()
        .map(|&f| {
            let phi = slope * (f as f64 - f0);
            *UnitQuaternion::from_scaled_axis(axis * phi)
                .to_rotation_matrix()
                .matrix()
        })
        .collect()
}

/// The frames and sightings of the scaled-orthographic problem of eq. 7 for the given local
/// points (all when `subset` is `None`, numbered in `subset`'s order), with centers `T_i`.
fn ortho_sightings(
    data: &BodyData,
    centers: &[V3],
    active: &[bool],
    subset: Option<&[usize]>,
) -> (Vec<OrthoFrame>, Vec<OrthoSighting>, Vec<usize>) {
    let pts: Vec<usize> = match subset {
        Some(s) => s.to_vec(),
        None => (0..data.points.len()).collect(),
    };
    let mut local = vec![usize::MAX; data.points.len()];
    for (i, &p) in pts.iter().enumerate() {
        local[p] = i;
    }
    let frames: Vec<OrthoFrame> = data
        .cams
        .iter()
        .map(|c| OrthoFrame {
            axis_in_w: c.cam_from_w.row(2).transpose(),
        })
        .collect();
    let mut sightings = vec![];
    for (k, s) in data.sightings.iter().enumerate() {
        if !active[k] || local[s.point] == usize::MAX {
            continue;
        }
        let cam = &data.cams[s.frame];
        let rel = cam.cam_from_w * (centers[s.frame] - cam.center_in_w);
        let z = rel.z;
        if z.is_nan() || z <= 0.0 {
            continue;
        }
        let x_axis = cam.cam_from_w.row(0).transpose();
        let y_axis = cam.cam_from_w.row(1).transpose();
        // W̃ = α (m − c) − P (T − C), lifted: g = Pᵀ W̃.
        let wu = z * (s.uv[0] - cam.cx) / cam.fx - rel.x;
        let wv = z * (s.uv[1] - cam.cy) / cam.fy - rel.y;
        let f = (cam.fx * cam.fy).sqrt();
        sightings.push(OrthoSighting {
            frame: s.frame,
            point: local[s.point],
            g_in_w: x_axis * wu + y_axis * wv,
            weight: (f / z) * (f / z),
        });
    }
    (frames, sightings, pts)
}

/// The scaled-orthographic problem of eq. 7 for the given local points, with centers `T_i`.
fn ortho_problem(
    data: &BodyData,
    centers: &[V3],
    active: &[bool],
    subset: Option<&[usize]>,
) -> Result<(ScaledOrtho, Vec<usize>), Error> {
    let (frames, sightings, pts) = ortho_sightings(data, centers, active, subset);
    let ortho = ScaledOrtho::new(frames, pts.len(), sightings).map_err(|e| Error::Degenerate {
        reason: format!("scaled-orthographic init: {e}"),
    })?;
    Ok((ortho, pts))
}

/// Eq. 10's error of a seed's rotations on a few points, the scoring of the seeds. The same
/// quantity as [`ScaledOrtho::cost`], summed point by point (`Σ_p (Σ w‖g‖² − bᵀx)_p`, each
/// term clamped at 0) so that a seed can be abandoned as soon as its partial sum exceeds the
/// best complete score found so far: the terms are non-negative, so an abandoned seed is
/// certainly worse than that one, and the winner (lowest score, lowest index on ties) is
/// always scored to the end. The winner and its score do not depend on the order or the
/// thread count in which the seeds are scored, only the work saved does.
struct SeedScorer {
    /// Camera axis per frame in w.
    axes: Vec<V3>,
    /// Per point: its sightings `sightings[start[p]..start[p + 1]]` as `(frame, w, w g)`.
    sightings: Vec<(usize, f64, V3)>,
    start: Vec<usize>,
    /// Per point: `Σ w` and `Σ w ‖g‖²`.
    weight: Vec<f64>,
    constant: Vec<f64>,
}

impl SeedScorer {
    fn new(frames: &[OrthoFrame], points: usize, sightings: &[OrthoSighting]) -> Self {
        let mut sorted: Vec<&OrthoSighting> =
            sightings.iter().filter(|s| s.point < points).collect();
        sorted.sort_by_key(|s| (s.point, s.frame));
        let mut start = vec![0; points + 1];
        let mut weight = vec![0.0; points];
        let mut constant = vec![0.0; points];
        for s in &sorted {
            start[s.point + 1] += 1;
            weight[s.point] += s.weight;
            constant[s.point] += s.weight * s.g_in_w.norm_squared();
        }
        for p in 0..points {
            start[p + 1] += start[p];
        }
        Self {
            axes: frames.iter().map(|f| f.axis_in_w).collect(),
            sightings: sorted
                .iter()
                .map(|s| (s.frame, s.weight, s.g_in_w * s.weight))
                .collect(),
            start,
            weight,
            constant,
        }
    }

    /// The score of `w_from_body`, or `None` once the partial sum exceeds `bound`.
    fn score(&self, w_from_body: &[Matrix3<f64>], bound: f64) -> Option<f64> {
        let u: Vec<V3> = self
            .axes
            .iter()
            .zip(w_from_body)
            .map(|(z, r)| r.tr_mul(z))
            .collect();
        let mut total = 0.0;
        for p in 0..self.weight.len() {
            let mut a = Matrix3::identity() * self.weight[p];
            let mut b = V3::zeros();
            for &(f, w, wg) in &self.sightings[self.start[p]..self.start[p + 1]] {
                let uf = u[f];
                a -= (w * uf) * uf.transpose();
                b += w_from_body[f].tr_mul(&wg);
            }
            let x = solve3(&a, &b);
            total += (self.constant[p] - b.dot(&x)).max(0.0);
            if total > bound {
                return None;
            }
        }
        Some(total)
    }
}

/// Solves the symmetric positive semi-definite 3 × 3 system, ridge-regularized (1e-9 of the
/// trace) when singular, as [`ScaledOrtho`] does.
fn solve3(a: &Matrix3<f64>, b: &V3) -> V3 {
    let tr = a.trace();
    if tr.is_nan() || tr <= 0.0 {
        return V3::zeros();
    }
    if let Some(ch) = a.cholesky() {
        let x = ch.solve(b);
        if x.iter().all(|v| v.is_finite()) && a.determinant() > 1e-12 * tr * tr * tr {
            return x;
        }
    }
    let reg = a + Matrix3::identity() * (1e-9 * tr);
    reg.cholesky()
        .map(|ch| ch.solve(b))
        .unwrap_or_else(V3::zeros)
}

/// The initial parameters of a moving body and the index of the winning seed.
pub(crate) fn initialize_moving(
    data: &BodyData,
    rayspace: &RaySpace,
    params: &Params,
    segment: SegmentIdx,
    active: &[bool],
    point_active: &[bool],
) -> Result<(BodyParam, usize), Error> {
    let (centers, members) = rayspace_centers(data, rayspace, active)?;
    let used: Vec<usize> = (0..data.points.len())
        .filter(|&p| point_active[p])
        .collect();
    // Score the seeds on an evenly spaced subset of the points (all when few).
    let m = params.init_score_points.max(1);
    let subset: Vec<usize> = if used.len() <= m {
        used.clone()
    } else {
        (0..m).map(|i| used[i * used.len() / m]).collect()
    };
    let (frames, sightings, _) = ortho_sightings(data, &centers, active, Some(&subset));
    let scorer = SeedScorer::new(&frames, subset.len(), &sightings);
    // The best complete score so far (non-negative floats order like their bits).
    let bound = AtomicU64::new(f64::INFINITY.to_bits());
    let costs: Vec<Option<f64>> = (0..params.init_seeds.max(1))
        .into_par_iter()
        .with_min_len(16)
        .map(|s| {
            let b = f64::from_bits(bound.load(Ordering::Relaxed));
            let c = scorer.score(&seed_rotations(data, params, segment, s), b)?;
            bound.fetch_min(c.to_bits(), Ordering::Relaxed);
            Some(c)
        })
        .collect();
    let mut best: Option<(usize, f64)> = None;
    for (s, c) in costs.iter().enumerate() {
        if let Some(c) = *c
            && best.is_none_or(|(_, b)| c < b)
        {
            best = Some((s, c));
        }
    }
    let best = best.map_or(0, |(s, _)| s);
    let rotations = seed_rotations(data, params, segment, best);
    let (full, pts) = ortho_problem(data, &centers, active, Some(&used))?;
    let solve = full.solve(&rotations);
    let mut shape = vec![V3::zeros(); data.points.len()];
    for (i, &p) in pts.iter().enumerate() {
        shape[p] = solve.shape[i];
    }
    // Gauge: the centroid of the used points at the body origin.
    let centroid = used.iter().map(|&p| shape[p]).sum::<V3>() / used.len().max(1) as f64;
    for x in &mut shape {
        *x -= centroid;
    }
    // T_i = S̄_i − R_i X̄_vis(i): the ray-space center of the points seen in frame i, corrected
    // for which points those are (ours; the seed takes T_i = S̄_i).
    let translations: Vec<V3> = (0..data.frames.len())
        .map(|f| {
            let vis = &members[f];
            let xbar = if vis.is_empty() {
                V3::zeros()
            } else {
                vis.iter().map(|&p| shape[p]).sum::<V3>() / vis.len() as f64
            };
            centers[f] - rotations[f] * xbar
        })
        .collect();
    let rotations = rotations.iter().map(UnitQuaternion::from_matrix).collect();
    Ok((
        BodyParam {
            rotations,
            translations,
            shape,
            origin_in_body: V3::zeros(),
        },
        best,
    ))
}

/// The initial shape of a body fixed in w: each point's stationary triangulation, else the
/// mean of its ray-space estimates; `None` for a point with neither.
pub(crate) fn initialize_fixed(data: &BodyData, rayspace: &RaySpace) -> Vec<Option<V3>> {
    data.points
        .iter()
        .map(|&p| {
            let pr = rayspace.points.get(p)?;
            if let Some(s) = pr.static_position {
                return Some(s.coords);
            }
            if pr.estimates.is_empty() {
                return None;
            }
            Some(
                pr.estimates.iter().map(|e| e.p_in_w.coords).sum::<V3>()
                    / pr.estimates.len() as f64,
            )
        })
        .collect()
}

/// The pose of `body` at global frame `frame`: its own where it is seen, else interpolated
/// between the nearest frames it is seen in on either side (slerp and lerp), else the
/// nearest one's.
fn pose_near(body: &asfm_types::RigidBody, frame: usize) -> Option<asfm_types::geom::Iso3> {
    let after = body.frames.partition_point(|&f| f < frame);
    match (after.checked_sub(1), body.frames.get(after)) {
        (_, Some(&f)) if f == frame => body.w_from_body.get(after).copied(),
        (Some(before), Some(&f_after)) => {
            let f_before = body.frames[before];
            let s = (frame - f_before) as f64 / (f_after - f_before) as f64;
            let a = body.w_from_body[before];
            let b = body.w_from_body[after];
            let rotation = a
                .rotation
                .try_slerp(&b.rotation, s, 1e-12)
                .unwrap_or(a.rotation);
            let translation = a.translation.vector.lerp(&b.translation.vector, s);
            Some(asfm_types::geom::Iso3::from_parts(
                translation.into(),
                rotation,
            ))
        }
        (Some(before), None) => body.w_from_body.get(before).copied(),
        (None, Some(_)) => body.w_from_body.first().copied(),
        (None, None) => None,
    }
}

/// The body-frame point nearest (least squares) to the sightings' rays under fixed poses;
/// `None` with fewer than two sightings or (nearly) parallel rays.
fn triangulate_in_body(
    data: &BodyData,
    point: usize,
    rotations: &[UnitQuaternion<f64>],
    translations: &[V3],
) -> Option<V3> {
    let range = data.point_start[point]..data.point_start[point + 1];
    if range.len() < 2 {
        return None;
    }
    let mut m = Matrix3::zeros();
    let mut rhs = V3::zeros();
    for sighting in &data.sightings[range.clone()] {
        let cam = &data.cams[sighting.frame];
        let ray_in_cam = V3::new(
            (sighting.uv[0] - cam.cx) / cam.fx,
            (sighting.uv[1] - cam.cy) / cam.fy,
            1.0,
        )
        .normalize();
        let body_from_w = rotations[sighting.frame].inverse();
        let ray = body_from_w * (cam.cam_from_w.transpose() * ray_in_cam);
        let center = body_from_w * (cam.center_in_w - translations[sighting.frame]);
        let projector = Matrix3::identity() - ray * ray.transpose();
        m += projector;
        rhs += projector * center;
    }
    let eigen = m.symmetric_eigen();
    if eigen.eigenvalues.min() < 1e-10 * range.len() as f64 {
        return None;
    }
    m.try_inverse().map(|inverse| inverse * rhs)
}

/// Warm starts from already fitted bodies: for each `start`, its poses over `data`'s frames
/// (interpolated where it is not seen) and every point triangulated in its body frame; the
/// start whose reprojection error (sightings behind a camera count 10⁶ px²) is lowest wins.
/// Returns the parameters and which points could be triangulated.
pub(crate) fn initialize_from_bodies(
    data: &BodyData,
    starts: &[&asfm_types::RigidBody],
) -> Option<(BodyParam, Vec<bool>)> {
    let mut best: Option<(f64, BodyParam, Vec<bool>)> = None;
    for start in starts {
        let Some(poses) = data
            .frames
            .iter()
            .map(|&f| pose_near(start, f))
            .collect::<Option<Vec<_>>>()
        else {
            continue;
        };
        let rotations: Vec<UnitQuaternion<f64>> = poses.iter().map(|p| p.rotation).collect();
        let translations: Vec<V3> = poses.iter().map(|p| p.translation.vector).collect();
        let shape: Vec<Option<V3>> = (0..data.points.len())
            .map(|p| triangulate_in_body(data, p, &rotations, &translations))
            .collect();
        let mut cost = 0.0;
        for sighting in &data.sightings {
            let Some(x) = shape[sighting.point] else {
                continue;
            };
            let p_in_w = rotations[sighting.frame] * x + translations[sighting.frame];
            cost += match data.cams[sighting.frame].residual(&p_in_w, sighting.uv, data.min_depth) {
                Some((e, _)) => e[0] * e[0] + e[1] * e[1],
                None => 1e6,
            };
        }
        if best.as_ref().is_none_or(|(c, _, _)| cost < *c) {
            let active = shape.iter().map(Option::is_some).collect();
            let param = BodyParam {
                rotations,
                translations,
                shape: shape
                    .into_iter()
                    .map(|x| x.unwrap_or_else(V3::zeros))
                    .collect(),
                origin_in_body: V3::zeros(),
            };
            best = Some((cost, param, active));
        }
    }
    best.map(|(_, param, active)| (param, active))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing;

    /// The pruned seed scoring picks the seed the full eq. 10 error of
    /// [`ScaledOrtho::cost`] picks, with the same score, and a pruned seed is never better.
    #[test]
    fn pruned_seed_scoring_finds_the_full_argmin() {
        let (obs, rs, _) = testing::cube_scene(12, 0.04, 0.5);
        let pts: Vec<usize> = (0..obs.points()).collect();
        let data = crate::body_data(&obs, &pts, false).unwrap();
        let active = vec![true; data.sightings.len()];
        let (centers, _) = rayspace_centers(&data, &rs, &active).unwrap();
        let subset: Vec<usize> = (0..data.points.len()).collect();
        let (frames, sightings, _) = ortho_sightings(&data, &centers, &active, Some(&subset));
        let scorer = SeedScorer::new(&frames, subset.len(), &sightings);
        let (full, _) = ortho_problem(&data, &centers, &active, Some(&subset)).unwrap();
        let params = Params::default();
        let mut best = (0, f64::INFINITY);
        let mut bound = f64::INFINITY;
        let mut pruned = 0;
        for s in 0..300 {
            let rotations = seed_rotations(&data, &params, 0, s);
            let exact = full.cost(&rotations);
            match scorer.score(&rotations, bound) {
                Some(c) => {
                    assert!(
                        (c - exact).abs() <= 1e-9 * exact.max(1.0),
                        "seed {s}: pruned scoring {c} vs full {exact}"
                    );
                    bound = bound.min(c);
                }
                None => {
                    pruned += 1;
                    assert!(exact > bound, "seed {s} pruned at {exact} ≤ bound {bound}");
                }
            }
            if exact < best.1 {
                best = (s, exact);
            }
        }
        assert!(pruned > 100, "only {pruned} of 300 seeds pruned");
        assert!((bound - best.1).abs() <= 1e-9 * best.1.max(1.0));
    }
}
