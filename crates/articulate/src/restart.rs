//! Hinge restarts: starts for a revolute joint that do not use the child's own rigid motion.
//!
//! Why: the pairwise fit turns the parent's and the child's rigid motions into the joint's
//! start, so it is only as good as the child's rigid fit. Under weak camera rotation (the
//! fly-by passes the primary while turning little) a small part's rigid motion is ambiguous:
//! a wrong rotation sequence with a depth-mirrored shape reprojects as well as the true one
//! (seen on the fly-by's arm_link_3: 176° rotation error at 0.69 px). The hinge constraint
//! tells them apart, but only if IJA starts in the right basin.
//!
//! A restart keeps the child's shape as its rigid fit placed it in w at one frame `f0`, or
//! that shape mirrored in depth about its centroid along the ray (the twin the ambiguity
//! allows), and the parent's motion from the current model. For each candidate axis in the
//! parent's frame (a Fibonacci half sphere plus the pairwise axis), with the pivot at the
//! closest approach of the two point clouds at `f0`, it finds every frame's angle by a 1-D
//! search of the child's reprojection error (a 5° grid over the full turn, then a golden
//! section), interpolating frames where the child is unseen. The candidates are ranked by the
//! summed per-frame errors; IJA's LM then runs from the best few.

use crate::ija::{JointParam, Model, ModelState, Part};
use crate::lm;
use asfm_types::geom::{Iso3, P3, V3};
use asfm_types::{Camera, JointKind};
use nalgebra::Vector3;
use rayon::prelude::*;

/// Each sighting's squared error is capped at this many px² in the ranking, so a few points
/// that belong to another part cannot decide it.
const CAP_PX2: f64 = 2500.0;
/// Most points of the child used to rank the candidates (evenly spaced by index).
const RANK_POINTS: usize = 48;
/// Least angle between two axes kept for one start shape, radians.
const MIN_SEPARATION: f64 = std::f64::consts::PI / 6.0;
/// Grid step of the per-frame angle search, radians.
const GRID_STEP: f64 = std::f64::consts::PI / 36.0;

/// A sighting whose point, in the camera frame, is `a + b cos φ + c sin φ` at joint angle φ:
/// (a, b, c, pixel).
type CircleSighting = (Vector3<f64>, Vector3<f64>, Vector3<f64>, [f64; 2]);

/// A start for the child's joint and shape.
#[derive(Debug, Clone)]
pub struct Restart {
    /// The joint (axis and location in the parent's frame, angle per frame).
    pub joint: JointParam,
    /// The child's shape in its joint frame.
    pub shape: Vec<P3>,
    /// Summed capped squared reprojection error of the ranking points, px².
    pub score: f64,
}

/// A start after [`refine_with_parent_held`].
#[derive(Debug, Clone)]
pub struct Refined {
    /// The refined joint and shape (`score` is the ranking's).
    pub start: Restart,
    /// The two-part model's cost (reprojection plus the joint's smoothness), px².
    pub cost: f64,
    /// The part's reprojection RMS, pixels.
    pub rms_px: f64,
}

/// `n` unit vectors spread over the half sphere z ≥ 0 (an axis and its negative are the same
/// joint).
pub fn half_sphere(n: usize) -> Vec<V3> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let t = golden * i as f64;
            V3::new(r * t.cos(), r * t.sin(), z)
        })
        .collect()
}

/// The child's points at one frame: `f0` and the points in w, in the order of its shape.
pub struct Placement {
    /// The frame.
    pub frame: usize,
    /// The child's points in w at that frame.
    pub points_in_w: Vec<P3>,
}

/// Mirrors points in depth about their centroid along the ray from `eye` to it.
pub fn depth_mirror(points: &[P3], eye: &P3) -> Vec<P3> {
    if points.is_empty() {
        return Vec::new();
    }
    let c = points.iter().fold(V3::zeros(), |a, p| a + p.coords) / points.len() as f64;
    let v = c - eye.coords;
    let Some(v) = v.try_normalize(1e-12) else {
        return points.to_vec();
    };
    points
        .iter()
        .map(|p| p - v * (2.0 * (p.coords - c).dot(&v)))
        .collect()
}

/// Ranks the hinge starts of part `k` (revolute, its parent already in the model) and returns
/// up to `per_start` of them per start shape, best first. `placements` are the child's shapes
/// in w to start from (each is also tried mirrored in depth); `axes` is the size of the axis
/// grid.
pub fn hinge_restarts(
    model: &Model<'_>,
    st: &ModelState,
    k: usize,
    placements: &[Placement],
    axes: usize,
    per_start: usize,
) -> Vec<Restart> {
    let Some(parent) = model.parts.get(k).and_then(|p| p.parent) else {
        return Vec::new();
    };
    let frames = model.frames;
    let w_from_parent: Vec<Iso3> = (0..frames).map(|f| model.poses_at(st, f)[parent]).collect();
    let cam_from_parent: Vec<Iso3> = (0..frames)
        .map(|f| model.cameras[f].w_from_cam.inverse() * w_from_parent[f])
        .collect();
    let sightings = &model.parts[k].sightings;
    let npts = sightings.len();
    let stride = npts.div_ceil(RANK_POINTS).max(1);
    let mut by_frame: Vec<Vec<(usize, [f64; 2])>> = vec![Vec::new(); frames];
    for (i, track) in sightings.iter().enumerate().step_by(stride) {
        for &(f, uv) in track {
            if f < frames {
                by_frame[f].push((i, uv));
            }
        }
    }
    let parent_shape = &st.shapes[parent];

    let mut axis_set = half_sphere(axes);
    if let Some(j) = st.joints.get(k) {
        axis_set.push(j.axis.normalize());
    }
    // (placement, mirrored): the child's points in the parent's frame and the pivot.
    let mut starts: Vec<(Vec<P3>, V3)> = Vec::new();
    for pl in placements {
        let eye = P3::from(model.cameras[pl.frame].w_from_cam.translation.vector);
        for pts in [pl.points_in_w.clone(), depth_mirror(&pl.points_in_w, &eye)] {
            let in_parent: Vec<P3> = pts
                .iter()
                .map(|p| w_from_parent[pl.frame].inverse_transform_point(p))
                .collect();
            let pivot = closest_approach(&in_parent, parent_shape);
            starts.push((in_parent, pivot));
        }
    }
    let jobs: Vec<(usize, usize)> = (0..starts.len())
        .flat_map(|s| (0..axis_set.len()).map(move |a| (s, a)))
        .collect();
    let mut ranked: Vec<(f64, usize, usize, Vec<f64>)> = jobs
        .par_iter()
        .map(|&(s, a)| {
            let (in_parent, pivot) = &starts[s];
            let axis = axis_set[a];
            let x: Vec<V3> = in_parent.iter().map(|p| p.coords - pivot).collect();
            let (score, q) = angles_by_search(model, &cam_from_parent, &by_frame, &axis, pivot, &x);
            (score, s, a, q)
        })
        .collect();
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    // Per start, the best axes at least MIN_SEPARATION apart (an axis and its negative are
    // one joint), so that the few starts kept are not one basin many times.
    let mut chosen: Vec<(f64, usize, usize, Vec<f64>)> = Vec::new();
    for cand in ranked {
        let (_, s, a, _) = &cand;
        let same_start: Vec<&(f64, usize, usize, Vec<f64>)> =
            chosen.iter().filter(|c| c.1 == *s).collect();
        if same_start.len() >= per_start
            || same_start
                .iter()
                .any(|c| axis_set[c.2].dot(&axis_set[*a]).abs() > MIN_SEPARATION.cos())
        {
            continue;
        }
        chosen.push(cand);
    }
    chosen.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    chosen
        .into_iter()
        .map(|(score, s, a, q)| {
            let (in_parent, pivot) = &starts[s];
            Restart {
                joint: JointParam {
                    axis: axis_set[a],
                    location: *pivot,
                    q,
                },
                shape: in_parent
                    .iter()
                    .map(|p| P3::from(p.coords - pivot))
                    .collect(),
                score,
            }
        })
        .collect()
}

/// Refines each start of part `k`'s joint and shape with its parent's motion held, by IJA's
/// LM on a two-part model in the parent's frame (the cameras expressed in it, so the parent
/// is a fixed root), and returns them refined, best (lowest cost) first.
pub fn refine_with_parent_held(
    model: &Model<'_>,
    st: &ModelState,
    k: usize,
    starts: Vec<Restart>,
    max_iterations: u64,
    tolerance: f64,
) -> Result<Vec<Refined>, String> {
    let Some(parent) = model.parts.get(k).and_then(|p| p.parent) else {
        return Ok(Vec::new());
    };
    let cameras: Vec<Camera> = (0..model.frames)
        .map(|f| {
            let w_from_parent = model.poses_at(st, f)[parent];
            let cam = &model.cameras[f];
            Camera {
                w_from_cam: w_from_parent.inverse() * cam.w_from_cam,
                ..cam.clone()
            }
        })
        .collect();
    let child = &model.parts[k];
    let parts = vec![
        Part {
            parent: None,
            kind: JointKind::Rigid,
            ref_frame: 0,
            sightings: Vec::new(),
        },
        Part {
            parent: Some(0),
            kind: JointKind::Revolute,
            ref_frame: child.ref_frame,
            sightings: child.sightings.clone(),
        },
    ];
    let pair = Model::new(
        &cameras,
        model.frames,
        Iso3::identity(),
        parts,
        model.smooth_rad,
        model.smooth_unit,
    );
    let unused = JointParam {
        axis: V3::z(),
        location: V3::zeros(),
        q: vec![0.0; model.frames],
    };
    let mut out = Vec::with_capacity(starts.len());
    for start in starts {
        let x0 = ModelState {
            joints: vec![unused.clone(), start.joint.clone()],
            shapes: vec![Vec::new(), start.shape.clone()],
        };
        let (mut x, cost, _) = lm::minimize(&pair, x0, max_iterations, tolerance)?;
        let (ssr, n) = pair.part_reprojection(&x, 1);
        let (Some(joint), Some(shape)) = (x.joints.pop(), x.shapes.pop()) else {
            continue;
        };
        out.push(Refined {
            start: Restart {
                joint,
                shape,
                score: start.score,
            },
            cost,
            rms_px: if n > 0 { (ssr / n as f64).sqrt() } else { 0.0 },
        });
    }
    out.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    Ok(out)
}

/// The midpoint of the closest pair between two point sets (the first set's centroid when the
/// second is empty).
fn closest_approach(a: &[P3], b: &[P3]) -> V3 {
    let mut best = (f64::INFINITY, V3::zeros());
    for p in a {
        for q in b {
            let d = (p - q).norm_squared();
            if d < best.0 {
                best = (d, (p.coords + q.coords) * 0.5);
            }
        }
    }
    if best.0.is_finite() {
        best.1
    } else if a.is_empty() {
        V3::zeros()
    } else {
        a.iter().fold(V3::zeros(), |s, p| s + p.coords) / a.len() as f64
    }
}

/// Per frame, the angle about `axis` through `pivot` (parent frame) that best reprojects the
/// child's points `x` (relative to the pivot at angle 0). Returns the summed capped error and
/// the angles (frames without sightings interpolated).
fn angles_by_search(
    model: &Model<'_>,
    cam_from_parent: &[Iso3],
    by_frame: &[Vec<(usize, [f64; 2])>],
    axis: &V3,
    pivot: &V3,
    x: &[V3],
) -> (f64, Vec<f64>) {
    let frames = by_frame.len();
    let along: Vec<V3> = x.iter().map(|v| axis * axis.dot(v)).collect();
    let across: Vec<V3> = x.iter().zip(&along).map(|(v, a)| v - a).collect();
    let turned: Vec<V3> = x.iter().map(|v| axis.cross(v)).collect();
    let mut q = vec![f64::NAN; frames];
    let mut total = 0.0;
    let steps = (2.0 * std::f64::consts::PI / GRID_STEP).round() as usize;
    for f in 0..frames {
        if by_frame[f].is_empty() {
            continue;
        }
        let m = &cam_from_parent[f];
        let rot = m.rotation;
        let k = &model.cameras[f].intrinsics;
        // p_c(φ) = a + b cos φ + c sin φ per sighting.
        let terms: Vec<CircleSighting> = by_frame[f]
            .iter()
            .map(|&(i, uv)| {
                let a = (m * P3::from(pivot + along[i])).coords;
                (a, rot * across[i], rot * turned[i], uv)
            })
            .collect();
        let cost = |phi: f64| -> f64 {
            let (s, c) = phi.sin_cos();
            terms
                .iter()
                .map(|(a, b, cc, uv)| {
                    let p = a + b * c + cc * s;
                    if p.z <= 1e-9 {
                        return CAP_PX2;
                    }
                    let du = k.fx * p.x / p.z + k.cx - uv[0];
                    let dv = k.fy * p.y / p.z + k.cy - uv[1];
                    (du * du + dv * dv).min(CAP_PX2)
                })
                .sum()
        };
        let mut best = (f64::INFINITY, 0.0);
        for j in 0..steps {
            let phi = -std::f64::consts::PI + j as f64 * GRID_STEP;
            let c = cost(phi);
            if c < best.0 {
                best = (c, phi);
            }
        }
        let (phi, c) = golden(&cost, best.1 - GRID_STEP, best.1 + GRID_STEP, 20);
        let (phi, c) = if c < best.0 {
            (phi, c)
        } else {
            (best.1, best.0)
        };
        q[f] = phi;
        total += c;
    }
    unwrap_and_fill(&mut q);
    (total, q)
}

/// Golden-section search of a unimodal function on [lo, hi].
fn golden(f: &dyn Fn(f64) -> f64, mut lo: f64, mut hi: f64, iters: usize) -> (f64, f64) {
    let r = (5f64.sqrt() - 1.0) / 2.0;
    let mut x1 = hi - r * (hi - lo);
    let mut x2 = lo + r * (hi - lo);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..iters {
        if f1 < f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - r * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + r * (hi - lo);
            f2 = f(x2);
        }
    }
    if f1 < f2 { (x1, f1) } else { (x2, f2) }
}

/// Makes the angles continuous (no 2π jumps between consecutive found frames) and fills the
/// frames without an angle: linearly between found ones, constant beyond the ends; all zero
/// when none was found.
fn unwrap_and_fill(q: &mut [f64]) {
    let two_pi = 2.0 * std::f64::consts::PI;
    let found: Vec<usize> = (0..q.len()).filter(|&f| q[f].is_finite()).collect();
    if found.is_empty() {
        q.iter_mut().for_each(|v| *v = 0.0);
        return;
    }
    for w in found.windows(2) {
        let (a, b) = (w[0], w[1]);
        let d = q[b] - q[a];
        q[b] -= two_pi * (d / two_pi).round();
    }
    for w in found.windows(2) {
        let (a, b) = (w[0], w[1]);
        for f in a + 1..b {
            let t = (f - a) as f64 / (b - a) as f64;
            q[f] = q[a] + t * (q[b] - q[a]);
        }
    }
    let (first, last) = (found[0], found[found.len() - 1]);
    for f in 0..first {
        q[f] = q[first];
    }
    for f in last + 1..q.len() {
        q[f] = q[last];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_sphere_directions_are_unit_and_spread() {
        let d = half_sphere(60);
        assert_eq!(d.len(), 60);
        assert!(
            d.iter()
                .all(|v| (v.norm() - 1.0).abs() < 1e-12 && v.z >= 0.0)
        );
        // Every direction of the half sphere is within 20° of one of them (up to sign).
        for probe in half_sphere(997) {
            let best = d.iter().map(|v| v.dot(&probe).abs()).fold(0.0, f64::max);
            assert!(best > 20f64.to_radians().cos(), "{probe:?}: {best}");
        }
    }

    #[test]
    fn depth_mirror_reflects_along_the_ray_and_keeps_the_centroid() {
        let pts = vec![P3::new(0.0, 0.0, 9.0), P3::new(1.0, 0.0, 11.0)];
        let m = depth_mirror(&pts, &P3::origin());
        // Centroid (0.5, 0, 10); the ray is nearly z, so z offsets flip.
        let c = (m[0].coords + m[1].coords) / 2.0;
        assert!((c - V3::new(0.5, 0.0, 10.0)).norm() < 1e-12);
        let v = V3::new(0.5, 0.0, 10.0).normalize();
        for (a, b) in pts.iter().zip(&m) {
            let da = (a.coords - c).dot(&v);
            let db = (b.coords - c).dot(&v);
            assert!((da + db).abs() < 1e-12);
        }
    }

    #[test]
    fn unwrap_and_fill_removes_turns_and_interpolates() {
        let pi = std::f64::consts::PI;
        let mut q = vec![f64::NAN, 3.0, f64::NAN, 3.2 - 2.0 * pi, f64::NAN];
        unwrap_and_fill(&mut q);
        assert!((q[3] - 3.2).abs() < 1e-12);
        assert!((q[2] - 3.1).abs() < 1e-12);
        assert_eq!(q[0], 3.0);
        assert!((q[4] - 3.2).abs() < 1e-12);
    }
}
