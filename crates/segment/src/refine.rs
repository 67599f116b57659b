//! Step 5 of the stage (ours; the seed is silent): k-motions refinement of the spectral
//! labels with the 2D observations and the known cameras.
//!
//! The rigidity affinity sees the rayspace's per-sighting 3D estimates of moving points, whose
//! error (≈ 0.07 units on the default NMC, 0.25 on the fly-by) blurs adjacent arm parts; the
//! tracks themselves are good to the pixel noise. So, per segment `s`, a rigid motion
//! `w_from_s(f)` per frame is fitted (Procrustes on the rayspace estimates, then rounds of
//! triangulation, a joint smooth correction and resection on the reprojection error), and
//! every labelled point is
//! triangulated as a static point in each segment's moving frame (seed 001 eqs. 3-4 with the
//! cameras composed with the segment's motion, then Gauss-Newton on the reprojection error).
//! Its residual `E_s = Σ ‖π(cam_from_s(f) X) − u_f‖²` (pixels², `ν = 2n − 3` degrees of
//! freedom) decides. A point its own segment `o` explains (`E_o/σ² ≤ χ²_ν(1 − α)`) stays.
//! Otherwise, against each of its nearest other segments `c`, over the frames both are posed
//! in, `t_c = (E_o − E_c)/σ²`; it moves to the candidate of largest `t_c` when `t_c > z²`, `z`
//! the one-sided normal quantile of `α / m` (`m` candidates, Bonferroni). Why `z²`: if `o` is
//! right, `E_o − E_c` has mean `−a²σ²` and standard deviation `2aσ²` (`a σ` the norm of the
//! images' difference between the two fitted models), so
//! `P(t > z²) = Φ(−(z² + a²)/(2a)) ≤ Φ(−z)`, its largest value at `a = z`: at most `α / m` per
//! candidate whatever the models' difference. Ties stay.
//! The main body is a segment whose motion is the identity (nothing to fit). Joining it
//! compares an exact model with an estimated one, so there the own segment's residual scale
//! (the median `E/ν` of its members, at least σ²) replaces σ² in the own test and in `t`, and
//! the main body must explain the point (`E_0/σ² ≤ χ²_ν(1 − α)`). `σ` is the pixel noise per
//! coordinate, estimated from the main body's static residuals (median of `E/ν`), or from all
//! points' own residuals when there is no main body.

use asfm_types::stats::{chi2_median_ratio, chi2_quantile, normal_quantile_upper};
use asfm_types::{Camera, Observations, RaySpace};
use nalgebra::{Matrix2x3, Matrix3, Matrix6, Rotation3, Vector3, Vector6};
use rayon::prelude::*;

/// Frames in which a segment has fewer points (with a known body-frame position) get no pose:
/// three fix a rigid motion, the fourth removes the P3P ambiguity.
const MIN_POSE_POINTS: usize = 4;
/// Alternations of triangulation and resection in a segment's motion fit (from scratch; a
/// warm start after moves runs [`WARM_ROUNDS`]).
const FIT_ROUNDS: usize = 4;
/// Alternations after a segment's members changed.
const WARM_ROUNDS: usize = 2;
/// Generalized Procrustes sweeps of the initial motion.
const PROCRUSTES_SWEEPS: usize = 3;

/// A rigid transform `a_from_b`: `p_in_a = r p_in_b + t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pose {
    r: Matrix3<f64>,
    t: Vector3<f64>,
}

impl Pose {
    fn identity() -> Self {
        Self {
            r: Matrix3::identity(),
            t: Vector3::zeros(),
        }
    }

    fn from_iso(iso: &asfm_types::geom::Iso3) -> Self {
        Self {
            r: *iso.rotation.to_rotation_matrix().matrix(),
            t: iso.translation.vector,
        }
    }

    fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.r * p + self.t
    }

    /// `self ∘ other` (`a_from_b * b_from_c`).
    fn then(&self, other: &Pose) -> Pose {
        Pose {
            r: self.r * other.r,
            t: self.r * other.t + self.t,
        }
    }

    fn inverse(&self) -> Pose {
        let rt = self.r.transpose();
        Pose {
            r: rt,
            t: -(rt * self.t),
        }
    }
}

/// One camera seen from a segment's body frame in one frame.
#[derive(Debug, Clone, Copy)]
struct View {
    cam_from_body: Pose,
    /// The camera centre in the body frame.
    center_in_body: Vector3<f64>,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
}

impl View {
    fn new(cam: &Camera, w_from_body: &Pose) -> Self {
        let cam_from_w = Pose::from_iso(&cam.w_from_cam).inverse();
        let cam_from_body = cam_from_w.then(w_from_body);
        let k = &cam.intrinsics;
        Self {
            center_in_body: cam_from_body.inverse().t,
            cam_from_body,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
        }
    }

    /// The unit ray of a pixel in the body frame.
    fn ray_in_body(&self, uv: [f64; 2]) -> Vector3<f64> {
        let d = Vector3::new(
            (uv[0] - self.cx) / self.fx,
            (uv[1] - self.cy) / self.fy,
            1.0,
        );
        (self.cam_from_body.r.transpose() * d).normalize()
    }
}

/// The image residual of a camera-frame point and its Jacobian with respect to the point;
/// `None` when the point is not in front of the camera.
fn residual_and_jacobian(
    view: &View,
    p_in_cam: &Vector3<f64>,
    uv: [f64; 2],
) -> Option<([f64; 2], Matrix2x3<f64>)> {
    let z = p_in_cam.z;
    if z <= 1e-9 {
        return None;
    }
    let (x, y) = (p_in_cam.x / z, p_in_cam.y / z);
    let r = [view.fx * x + view.cx - uv[0], view.fy * y + view.cy - uv[1]];
    let j = Matrix2x3::new(
        view.fx / z,
        0.0,
        -view.fx * x / z,
        0.0,
        view.fy / z,
        -view.fy * y / z,
    );
    Some((r, j))
}

/// A point triangulated as static in a segment's body frame.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PointFit {
    /// Its body-frame position.
    pub x: Vector3<f64>,
    /// Σ of squared image residuals over the used sightings, pixels².
    pub ssr: f64,
    /// Sightings used.
    pub n: usize,
}

impl PointFit {
    /// Degrees of freedom of the residual, `2n − 3`.
    pub fn dof(&self) -> usize {
        (2 * self.n).saturating_sub(3).max(1)
    }
}

/// Squared reprojection residual of `x` over the kept sightings; `None` if behind a camera.
fn point_ssr(
    track: &[(usize, [f64; 2])],
    views: &[Option<View>],
    keep: &impl Fn(usize) -> bool,
    x: &Vector3<f64>,
) -> Option<f64> {
    let mut ssr = 0.0;
    for &(f, uv) in track {
        let Some(view) = views.get(f).copied().flatten() else {
            continue;
        };
        if !keep(f) {
            continue;
        }
        let (r, _) = residual_and_jacobian(&view, &view.cam_from_body.apply(x), uv)?;
        ssr += r[0] * r[0] + r[1] * r[1];
    }
    Some(ssr)
}

/// Triangulates a track as a static point in a body frame over the sightings whose frame is
/// posed and kept: the closed-form least squares of the rays (seed 001 eqs. 3-4, cameras in the
/// body frame), then `gn_steps` Gauss-Newton steps on the reprojection error. `None` with
/// fewer than two sightings, parallel rays or a point behind a camera.
fn fit_point(
    track: &[(usize, [f64; 2])],
    views: &[Option<View>],
    keep: impl Fn(usize) -> bool,
    gn_steps: usize,
) -> Option<PointFit> {
    let mut a = Matrix3::<f64>::zeros();
    let mut b = Vector3::<f64>::zeros();
    let mut n = 0usize;
    for &(f, uv) in track {
        let Some(view) = views.get(f).copied().flatten() else {
            continue;
        };
        if !keep(f) {
            continue;
        }
        let d = view.ray_in_body(uv);
        let proj = Matrix3::identity() - d * d.transpose();
        a += proj;
        b += proj * view.center_in_body;
        n += 1;
    }
    if n < 2 {
        return None;
    }
    let mut x = a.cholesky()?.solve(&b);
    if !x.iter().all(|v| v.is_finite()) {
        return None;
    }
    let mut ssr = point_ssr(track, views, &keep, &x)?;
    for _ in 0..gn_steps {
        let mut h = Matrix3::<f64>::zeros();
        let mut g = Vector3::<f64>::zeros();
        for &(f, uv) in track {
            let Some(view) = views.get(f).copied().flatten() else {
                continue;
            };
            if !keep(f) {
                continue;
            }
            let (r, jp) = residual_and_jacobian(&view, &view.cam_from_body.apply(&x), uv)?;
            let j = jp * view.cam_from_body.r;
            h += j.transpose() * j;
            g += j.transpose() * nalgebra::Vector2::new(r[0], r[1]);
        }
        let damp = 1e-9 * h.trace().max(1e-300);
        let Some(chol) = (h + Matrix3::identity() * damp).cholesky() else {
            break;
        };
        let step = chol.solve(&(-g));
        let trial = x + step;
        match point_ssr(track, views, &keep, &trial) {
            Some(s) if s < ssr => {
                let converged = ssr - s <= 1e-12 * ssr;
                x = trial;
                ssr = s;
                if converged {
                    break;
                }
            }
            _ => break,
        }
    }
    Some(PointFit { x, ssr, n })
}

/// Kabsch: the rigid `a_from_b` minimizing `Σ ‖a_from_b p_b − p_a‖²` over the pairs
/// `(p_b, p_a)`; `None` with fewer than three pairs or a degenerate SVD.
fn kabsch(pairs: &[(Vector3<f64>, Vector3<f64>)]) -> Option<Pose> {
    if pairs.len() < 3 {
        return None;
    }
    let n = pairs.len() as f64;
    let mb = pairs.iter().map(|p| p.0).sum::<Vector3<f64>>() / n;
    let ma = pairs.iter().map(|p| p.1).sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::<f64>::zeros();
    for (pb, pa) in pairs {
        h += (pb - mb) * (pa - ma).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let v = vt.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    if !r.iter().all(|x| x.is_finite()) {
        return None;
    }
    Some(Pose { r, t: ma - r * mb })
}

/// Levenberg-Marquardt iterations of one [`resect`] (it starts from the frame's previous pose).
const RESECT_ITERATIONS: usize = 10;

/// Resection: refines `w_from_body` so that the body points reproject onto their pixels in
/// this camera (Levenberg-Marquardt on the 6 parameters of `cam_from_body`, left-multiplied
/// updates). `None` when the normal equations are singular at the start.
fn resect(cam: &Camera, init: &Pose, pts: &[(Vector3<f64>, [f64; 2])]) -> Option<Pose> {
    let w_from_cam = Pose::from_iso(&cam.w_from_cam);
    let view0 = View::new(cam, init);
    let mut view = view0;
    let cost = |v: &View| -> f64 {
        pts.iter()
            .map(|(x, uv)| {
                residual_and_jacobian(v, &v.cam_from_body.apply(x), *uv)
                    .map_or(1e12, |(r, _)| r[0] * r[0] + r[1] * r[1])
            })
            .sum()
    };
    let mut current = cost(&view);
    let mut lambda = 1e-4;
    for _ in 0..RESECT_ITERATIONS {
        let mut h = Matrix6::<f64>::zeros();
        let mut g = Vector6::<f64>::zeros();
        for (x, uv) in pts {
            let p = view.cam_from_body.apply(x);
            let Some((r, jp)) = residual_and_jacobian(&view, &p, *uv) else {
                continue;
            };
            // d p / d(ω, δ) = [−[p]×, I] for p' = exp(ω) p + δ.
            let mut jw = nalgebra::Matrix3x6::<f64>::zeros();
            jw.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&(-p.cross_matrix()));
            jw.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&Matrix3::identity());
            let j = jp * jw;
            h += j.transpose() * j;
            g += j.transpose() * nalgebra::Vector2::new(r[0], r[1]);
        }
        let mut improved = false;
        for _ in 0..6 {
            let mut hd = h;
            for i in 0..6 {
                hd[(i, i)] += lambda * h[(i, i)].max(1e-12);
            }
            let Some(chol) = hd.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let step = chol.solve(&(-g));
            let rot = Rotation3::new(Vector3::new(step[0], step[1], step[2]));
            let cam_from_body = Pose {
                r: rot.matrix() * view.cam_from_body.r,
                t: rot.matrix() * view.cam_from_body.t + Vector3::new(step[3], step[4], step[5]),
            };
            let trial = View {
                cam_from_body,
                center_in_body: cam_from_body.inverse().t,
                ..view
            };
            let c = cost(&trial);
            if c < current {
                let converged = current - c <= 1e-10 * current;
                view = trial;
                current = c;
                lambda = (lambda * 0.1).max(1e-9);
                improved = !converged;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let w_from_body = w_from_cam.then(&view.cam_from_body);
    w_from_body
        .r
        .iter()
        .chain(w_from_body.t.iter())
        .all(|v| v.is_finite())
        .then_some(w_from_body)
}

/// The data every fit reads.
pub(crate) struct Scene<'a> {
    /// The known cameras, one per frame.
    pub cameras: &'a [Camera],
    /// Per point, its sightings `(frame, pixel)` in frame order.
    pub tracks: Vec<Vec<(usize, [f64; 2])>>,
    /// Per point, its rayspace estimates `(frame, p_in_w)` in frame order.
    pub estimates: Vec<Vec<(usize, Vector3<f64>)>>,
}

impl<'a> Scene<'a> {
    /// Collects the tracks and the rayspace estimates.
    pub fn new(obs: &Observations, cameras: &'a [Camera], rs: &RaySpace) -> Self {
        let n = obs.points();
        let tracks = (0..n).map(|p| obs.tracks.track(p)).collect();
        let estimates = rs
            .points
            .iter()
            .map(|pr| {
                pr.estimates
                    .iter()
                    .map(|e| (e.frame, e.p_in_w.coords))
                    .filter(|(_, x)| x.iter().all(|v| v.is_finite()))
                    .collect()
            })
            .collect();
        Self {
            cameras,
            tracks,
            estimates,
        }
    }

    fn frames(&self) -> usize {
        self.cameras.len()
    }

    fn views(&self, motion: &[Option<Pose>]) -> Vec<Option<View>> {
        motion
            .iter()
            .zip(self.cameras)
            .map(|(m, cam)| m.as_ref().map(|m| View::new(cam, m)))
            .collect()
    }
}

/// The initial motion of a segment from the rayspace estimates: the frame with most members
/// seen is the body frame; frames outward from it are posed by Kabsch on the members already
/// placed, placing the new ones; then generalized Procrustes sweeps (body points as the mean of
/// their back-transformed estimates, poses by Kabsch).
fn initial_motion(scene: &Scene<'_>, members: &[usize]) -> Vec<Option<Pose>> {
    let frames = scene.frames();
    let mut buckets: Vec<Vec<(usize, Vector3<f64>)>> = vec![Vec::new(); frames];
    for (i, &p) in members.iter().enumerate() {
        for &(f, x) in &scene.estimates[p] {
            if f < frames {
                buckets[f].push((i, x));
            }
        }
    }
    let mut poses: Vec<Option<Pose>> = vec![None; frames];
    let Some(f0) = (0..frames).max_by_key(|&f| (buckets[f].len(), std::cmp::Reverse(f))) else {
        return poses;
    };
    if buckets[f0].len() < MIN_POSE_POINTS {
        return poses;
    }
    let mut shape: Vec<Option<Vector3<f64>>> = vec![None; members.len()];
    poses[f0] = Some(Pose::identity());
    for &(i, x) in &buckets[f0] {
        shape[i] = Some(x);
    }
    for f in (f0 + 1..frames).chain((0..f0).rev()) {
        let pairs: Vec<(Vector3<f64>, Vector3<f64>)> = buckets[f]
            .iter()
            .filter_map(|&(i, x)| shape[i].map(|s| (s, x)))
            .collect();
        if pairs.len() < MIN_POSE_POINTS {
            continue;
        }
        let Some(pose) = kabsch(&pairs) else {
            continue;
        };
        let inv = pose.inverse();
        for &(i, x) in &buckets[f] {
            if shape[i].is_none() {
                shape[i] = Some(inv.apply(&x));
            }
        }
        poses[f] = Some(pose);
    }
    for _ in 0..PROCRUSTES_SWEEPS {
        let mut sum = vec![(Vector3::<f64>::zeros(), 0usize); members.len()];
        for (f, bucket) in buckets.iter().enumerate() {
            let Some(pose) = poses[f] else { continue };
            let inv = pose.inverse();
            for &(i, x) in bucket {
                sum[i].0 += inv.apply(&x);
                sum[i].1 += 1;
            }
        }
        for (s, (v, c)) in shape.iter_mut().zip(&sum) {
            if *c > 0 {
                *s = Some(v / *c as f64);
            }
        }
        for (f, bucket) in buckets.iter().enumerate() {
            let pairs: Vec<(Vector3<f64>, Vector3<f64>)> = bucket
                .iter()
                .filter_map(|&(i, x)| shape[i].map(|s| (s, x)))
                .collect();
            poses[f] = if pairs.len() >= MIN_POSE_POINTS {
                kabsch(&pairs)
            } else {
                None
            };
        }
    }
    poses
}

/// Fits a segment's motion: from `start` (or the rayspace initial motion), `rounds` of
/// (triangulate every member in the body frame; a joint Levenberg-Marquardt step of a subset
/// of the members ([`coverage_subset`]) and a smooth correction of the motion,
/// [`smooth_step`]; triangulate again; resect every frame from all the members).
fn fit_motion(
    scene: &Scene<'_>,
    members: &[usize],
    start: Option<&[Option<Pose>]>,
    rounds: usize,
) -> Vec<Option<Pose>> {
    let frames = scene.frames();
    let mut poses = match start {
        Some(s) => s.to_vec(),
        None => initial_motion(scene, members),
    };
    let triangulate = |poses: &[Option<Pose>]| -> Vec<(usize, Vector3<f64>)> {
        let views = scene.views(poses);
        members
            .iter()
            .filter_map(|&p| fit_point(&scene.tracks[p], &views, |_| true, 2).map(|f| (p, f.x)))
            .collect()
    };
    for _ in 0..rounds {
        let kept = triangulate(&poses);
        if kept.is_empty() {
            return vec![None; frames];
        }
        let mut subset = coverage_subset(scene, &kept, SUBSET_COVERAGE);
        smooth_step(
            scene,
            &mut poses,
            &mut subset,
            SMOOTH_ITERATIONS,
            KNOT_SPACING,
        );
        let kept = triangulate(&poses);
        let mut buckets: Vec<Vec<(Vector3<f64>, [f64; 2])>> = vec![Vec::new(); frames];
        for &(p, x) in &kept {
            for &(f, uv) in &scene.tracks[p] {
                if f < frames {
                    buckets[f].push((x, uv));
                }
            }
        }
        poses = (0..frames)
            .map(|f| {
                if buckets[f].len() < MIN_POSE_POINTS {
                    return None;
                }
                // Start from this frame's pose, else the nearest posed frame's.
                let init = poses[f].or_else(|| {
                    (1..frames).find_map(|d| {
                        f.checked_sub(d)
                            .and_then(|g| poses[g])
                            .or_else(|| poses.get(f + d).copied().flatten())
                    })
                })?;
                resect(&scene.cameras[f], &init, &buckets[f])
            })
            .collect();
    }
    poses
}

/// The joint step of [`fit_motion`] runs on a subset of the members that sees every frame at
/// least this many times (where the members do): its cost grows with the members' number
/// and track lengths, and a few well-spread points fix the smooth correction.
const SUBSET_COVERAGE: usize = 8;

/// A subset of the kept members that still sees every frame `m` times where the members do:
/// members by decreasing track length (then index), each taken when one of its frames has
/// fewer than `m` taken.
fn coverage_subset(
    scene: &Scene<'_>,
    kept: &[(usize, Vector3<f64>)],
    m: usize,
) -> Vec<(usize, Vector3<f64>)> {
    let mut order: Vec<usize> = (0..kept.len()).collect();
    order.sort_by_key(|&i| (std::cmp::Reverse(scene.tracks[kept[i].0].len()), kept[i].0));
    let mut count = vec![0usize; scene.frames()];
    let mut take = vec![false; kept.len()];
    for i in order {
        let track = &scene.tracks[kept[i].0];
        if track
            .iter()
            .any(|&(f, _)| count.get(f).is_some_and(|&c| c < m))
        {
            take[i] = true;
            for &(f, _) in track {
                if let Some(c) = count.get_mut(f) {
                    *c += 1;
                }
            }
        }
    }
    kept.iter()
        .zip(&take)
        .filter_map(|(k, &t)| t.then_some(*k))
        .collect()
}

/// Frames between two knots of the smooth motion correction of [`smooth_step`].
const KNOT_SPACING: usize = 10;
/// Levenberg-Marquardt iterations of one [`smooth_step`].
const SMOOTH_ITERATIONS: usize = 3;

/// The knots and weights of frame `f` in the piecewise-linear correction with knots every
/// `h` frames: `(k, s)` for the weights `1 − s` on knot `k` and `s` on knot `k + 1`.
fn knot_weights(f: usize, h: usize) -> (usize, f64) {
    let k = f / h;
    (k, (f - k * h) as f64 / h as f64)
}

/// Adds `scale · block` to the 6 × 6 block `(a, b)` of the row-major `n × n` matrix `m`.
fn add_block(m: &mut [f64], n: usize, a: usize, b: usize, block: &Matrix6<f64>, scale: f64) {
    for i in 0..6 {
        let row = &mut m[(6 * a + i) * n + 6 * b..(6 * a + i) * n + 6 * b + 6];
        for (j, r) in row.iter_mut().enumerate() {
            *r += scale * block[(i, j)];
        }
    }
}

/// Joint Levenberg-Marquardt on the members' body-frame positions and a correction of the
/// motion that is piecewise linear in the frame index (knots every `h` frames):
/// `w_from_body(f) ← exp(ξ_f) w_from_body(f)`, `ξ_f = (1 − s) c_k + s c_{k+1}` (ω then δ, in
/// w: `p' = exp([ω]×) p + δ`). The points are eliminated (Schur complement, 3 × 3 blocks), so
/// the reduced system has `6 × knots` unknowns. Alternating resection and intersection moves
/// along the weakly observed directions (shape depth against pose) only slowly; this step
/// moves along them jointly. Only posed frames take part.
fn smooth_step(
    scene: &Scene<'_>,
    poses: &mut [Option<Pose>],
    kept: &mut [(usize, Vector3<f64>)],
    iterations: usize,
    h: usize,
) {
    use nalgebra::{DMatrix, DVector, Matrix6x3, SMatrix};
    type M2x6 = SMatrix<f64, 2, 6>;
    /// A point's normal-equation blocks: `U = Σ J_xᵀ J_x`, `Σ J_xᵀ r`, its first knot and
    /// `W = Σ J_cᵀ J_x` per knot from there.
    type PointBlock = (Matrix3<f64>, Vector3<f64>, usize, Vec<Matrix6x3<f64>>);
    let frames = scene.frames();
    if frames == 0 || kept.len() < MIN_POSE_POINTS || h == 0 {
        return;
    }
    let knots = frames / h + 2;
    let n = 6 * knots;
    let cams: Vec<Pose> = scene
        .cameras
        .iter()
        .map(|c| Pose::from_iso(&c.w_from_cam).inverse())
        .collect();
    let intr: Vec<[f64; 4]> = scene
        .cameras
        .iter()
        .map(|c| {
            let k = &c.intrinsics;
            [k.fx, k.fy, k.cx, k.cy]
        })
        .collect();
    let cost = |poses: &[Option<Pose>], kept: &[(usize, Vector3<f64>)]| -> f64 {
        let mut total = 0.0;
        for &(p, x) in kept {
            for &(f, uv) in &scene.tracks[p] {
                let Some(m) = poses.get(f).copied().flatten() else {
                    continue;
                };
                let pc = cams[f].apply(&m.apply(&x));
                if pc.z <= 1e-9 {
                    total += 1e12;
                    continue;
                }
                let [fx, fy, cx, cy] = intr[f];
                let du = fx * pc.x / pc.z + cx - uv[0];
                let dv = fy * pc.y / pc.z + cy - uv[1];
                total += du * du + dv * dv;
            }
        }
        total
    };
    let mut current = cost(poses, kept);
    let mut lambda = 1e-3;
    let mut s = vec![0.0f64; n * n];
    for _ in 0..iterations {
        // Normal equations, points eliminated.
        s.iter_mut().for_each(|v| *v = 0.0);
        let mut rhs = DVector::<f64>::zeros(n);
        // Per point: U (3 × 3), its gradient, its first knot and W = Σ J_cᵀ J_x per knot.
        let mut point_blocks: Vec<PointBlock> = Vec::with_capacity(kept.len());
        for &(p, x) in kept.iter() {
            let mut u = Matrix3::<f64>::zeros();
            let mut gx = Vector3::<f64>::zeros();
            let track = &scene.tracks[p];
            let Some(kmin) = track
                .iter()
                .find(|(f, _)| poses.get(*f).is_some_and(Option::is_some))
                .map(|(f, _)| knot_weights(*f, h).0)
            else {
                point_blocks.push((u, gx, 0, Vec::new()));
                continue;
            };
            let mut w: Vec<Matrix6x3<f64>> = Vec::new();
            for &(f, uv) in track {
                let Some(m) = poses.get(f).copied().flatten() else {
                    continue;
                };
                let pw = m.apply(&x);
                let pc = cams[f].apply(&pw);
                if pc.z <= 1e-9 {
                    continue;
                }
                let [fx, fy, cx, cy] = intr[f];
                let (xn, yn) = (pc.x / pc.z, pc.y / pc.z);
                let r = nalgebra::Vector2::new(fx * xn + cx - uv[0], fy * yn + cy - uv[1]);
                let jp = Matrix2x3::new(
                    fx / pc.z,
                    0.0,
                    -fx * xn / pc.z,
                    0.0,
                    fy / pc.z,
                    -fy * yn / pc.z,
                );
                let jpw = jp * cams[f].r; // d r / d p_w
                let jx = jpw * m.r;
                let mut jxi = M2x6::zeros();
                jxi.fixed_view_mut::<2, 3>(0, 0)
                    .copy_from(&(jpw * (-pw.cross_matrix())));
                jxi.fixed_view_mut::<2, 3>(0, 3).copy_from(&jpw);
                u += jx.transpose() * jx;
                gx += jx.transpose() * r;
                let (k, t) = knot_weights(f, h);
                let jtj: Matrix6<f64> = jxi.transpose() * jxi;
                let jtr = jxi.transpose() * r;
                let jtx = jxi.transpose() * jx;
                let both = [(k, 1.0 - t), (k + 1, t)];
                for (kk, wk) in both {
                    if wk == 0.0 {
                        continue;
                    }
                    let local = kk - kmin;
                    if w.len() <= local {
                        w.resize(local + 1, Matrix6x3::zeros());
                    }
                    w[local] += jtx * wk;
                    for i in 0..6 {
                        rhs[6 * kk + i] -= wk * jtr[i];
                    }
                    for (kl, wl) in both {
                        if wl != 0.0 {
                            add_block(&mut s, n, kk, kl, &jtj, wk * wl);
                        }
                    }
                }
            }
            point_blocks.push((u, gx, kmin, w));
        }
        let diag: Vec<f64> = (0..n).map(|i| s[i * n + i]).collect();
        let mut inv_blocks: Vec<Option<Matrix3<f64>>> = Vec::with_capacity(kept.len());
        for (u, gx, kmin, w) in &point_blocks {
            let mut ud = *u;
            for i in 0..3 {
                ud[(i, i)] += lambda * u[(i, i)].max(1e-12);
            }
            let Some(ui) = ud.try_inverse() else {
                inv_blocks.push(None);
                continue;
            };
            inv_blocks.push(Some(ui));
            let y: Vec<Matrix6x3<f64>> = w.iter().map(|wa| wa * ui).collect();
            for (a, ya) in y.iter().enumerate() {
                let ra = ya * gx;
                for i in 0..6 {
                    rhs[6 * (kmin + a) + i] += ra[i];
                }
                for (b, wb) in w.iter().enumerate().skip(a) {
                    let blk: Matrix6<f64> = ya * wb.transpose();
                    add_block(&mut s, n, kmin + a, kmin + b, &blk, -1.0);
                    if b != a {
                        let t = blk.transpose();
                        add_block(&mut s, n, kmin + b, kmin + a, &t, -1.0);
                    }
                }
            }
        }
        let mut accepted = false;
        for _ in 0..5 {
            let mut sd = DMatrix::<f64>::from_row_slice(n, n, &s);
            for (i, d) in diag.iter().enumerate() {
                sd[(i, i)] += lambda * d.max(1e-12) + 1e-12;
            }
            let Some(chol) = sd.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let dc = chol.solve(&rhs);
            let mut trial_poses = poses.to_vec();
            for (f, tp) in trial_poses.iter_mut().enumerate() {
                let Some(m) = tp else { continue };
                let (k, t) = knot_weights(f, h);
                let xi: Vector6<f64> = dc.fixed_rows::<6>(6 * k).into_owned() * (1.0 - t)
                    + dc.fixed_rows::<6>(6 * (k + 1)).into_owned() * t;
                let rot = *Rotation3::new(Vector3::new(xi[0], xi[1], xi[2])).matrix();
                *m = Pose {
                    r: rot * m.r,
                    t: rot * m.t + Vector3::new(xi[3], xi[4], xi[5]),
                };
            }
            let mut trial_kept = kept.to_vec();
            for (((_, x), (_, gx, kmin, w)), ui) in
                trial_kept.iter_mut().zip(&point_blocks).zip(&inv_blocks)
            {
                let Some(ui) = ui else { continue };
                let mut g = -*gx;
                for (a, wa) in w.iter().enumerate() {
                    g -= wa.transpose() * dc.fixed_rows::<6>(6 * (kmin + a));
                }
                *x += ui * g;
            }
            let c = cost(&trial_poses, &trial_kept);
            if c.is_finite() && c < current {
                poses.copy_from_slice(&trial_poses);
                kept.copy_from_slice(&trial_kept);
                accepted = current - c > 1e-9 * current;
                current = c;
                lambda = (lambda * 0.1).max(1e-9);
                break;
            }
            lambda *= 10.0;
        }
        if !accepted {
            break;
        }
    }
}

/// What [`refine`] did.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Refined {
    /// The refined labels (segments renumbered: the main body 0 when it stays, the others by
    /// their smallest point).
    pub labels: Vec<Option<usize>>,
    /// Whether segment 0 is the main body.
    pub has_main_body: bool,
    /// Points moved in each round.
    pub moves: Vec<usize>,
    /// The pixel noise σ per coordinate used by the test, pixels.
    pub sigma_px: f64,
}

/// The refinement: motions fitted per segment, then rounds of reassignment (every labelled
/// point in parallel against the same motions) and refits of the segments that changed, until
/// no point moves or `rounds` rounds.
pub(crate) fn refine(
    scene: &Scene<'_>,
    labels: &[Option<usize>],
    main_body: Option<usize>,
    rounds: usize,
    alpha: f64,
    min_frames: usize,
    candidates: usize,
) -> Refined {
    let segments = labels.iter().flatten().max().map_or(0, |m| m + 1);
    let frames = scene.frames();
    let mut labels = labels.to_vec();
    let members_of = |labels: &[Option<usize>]| {
        let mut m = vec![Vec::new(); segments];
        for (p, l) in labels.iter().enumerate() {
            if let Some(s) = l {
                m[*s].push(p);
            }
        }
        m
    };
    let identity = vec![Some(Pose::identity()); frames];
    let mut members = members_of(&labels);

    // σ from the main body's static residuals (exact model), else from every point's own.
    let sigma2_main = main_body.and_then(|m| {
        let views = scene.views(&identity);
        let scaled: Vec<f64> = members[m]
            .par_iter()
            .filter_map(|&p| fit_point(&scene.tracks[p], &views, |_| true, 2))
            .map(|f| f.ssr / f.dof() as f64 / chi2_median_ratio(f.dof()))
            .collect();
        median(scaled).filter(|_| members[m].len() >= 10)
    });
    let mut motions: Vec<Vec<Option<Pose>>> = (0..segments)
        .into_par_iter()
        .map(|s| {
            if Some(s) == main_body {
                identity.clone()
            } else {
                fit_motion(scene, &members[s], None, FIT_ROUNDS)
            }
        })
        .collect();
    let sigma2 = sigma2_main.unwrap_or_else(|| {
        let scaled: Vec<f64> = (0..labels.len())
            .into_par_iter()
            .filter_map(|p| {
                let s = labels[p]?;
                let views = scene.views(&motions[s]);
                fit_point(&scene.tracks[p], &views, |_| true, 2)
            })
            .map(|f| f.ssr / f.dof() as f64 / chi2_median_ratio(f.dof()))
            .collect();
        median(scaled).unwrap_or(1.0)
    });
    let sigma2 = sigma2.max(1e-12);

    let mut moves = Vec::new();
    for _ in 0..rounds {
        let views: Vec<Vec<Option<View>>> = motions.par_iter().map(|m| scene.views(m)).collect();
        let by_frame = labelled_estimates_by_frame(scene, &labels);
        let own: Vec<Option<PointFit>> = (0..labels.len())
            .into_par_iter()
            .map(|p| fit_point(&scene.tracks[p], &views[labels[p]?], |_| true, 2))
            .collect();
        let scale = segment_scales(&labels, &own, segments, sigma2);
        let decisions: Vec<Option<usize>> = (0..labels.len())
            .into_par_iter()
            .map(|p| {
                let o = labels[p]?;
                let near = || nearest_segments(scene, &by_frame, p, o, candidates);
                decide(
                    &scene.tracks[p],
                    o,
                    own[p],
                    near,
                    &views,
                    &scale,
                    alpha,
                    min_frames,
                    main_body,
                    sigma2,
                )
            })
            .collect();
        let mut changed = vec![false; segments];
        let mut moved = 0usize;
        for (p, d) in decisions.iter().enumerate() {
            if let (Some(c), Some(o)) = (*d, labels[p]) {
                labels[p] = Some(c);
                changed[o] = true;
                changed[c] = true;
                moved += 1;
            }
        }
        moves.push(moved);
        if moved == 0 {
            break;
        }
        members = members_of(&labels);
        let refit: Vec<(usize, Vec<Option<Pose>>)> = (0..segments)
            .into_par_iter()
            .filter(|&s| changed[s] && Some(s) != main_body)
            .map(|s| {
                let start = &motions[s];
                let fit = if start.iter().any(Option::is_some) {
                    fit_motion(scene, &members[s], Some(start), WARM_ROUNDS)
                } else {
                    fit_motion(scene, &members[s], None, FIT_ROUNDS)
                };
                (s, fit)
            })
            .collect();
        for (s, m) in refit {
            motions[s] = m;
        }
    }

    // Renumber: the main body first (when it keeps points), then by smallest point.
    members = members_of(&labels);
    let mut order: Vec<usize> = (0..segments)
        .filter(|&s| Some(s) != main_body && !members[s].is_empty())
        .collect();
    order.sort_by_key(|&s| members[s][0]);
    let has_main_body = main_body.is_some_and(|m| !members[m].is_empty());
    let mut new_index = vec![None; segments];
    if let (true, Some(m)) = (has_main_body, main_body) {
        new_index[m] = Some(0);
    }
    let offset = usize::from(has_main_body);
    for (i, &s) in order.iter().enumerate() {
        new_index[s] = Some(i + offset);
    }
    let labels = labels
        .iter()
        .map(|l| l.and_then(|s| new_index[s]))
        .collect();
    Refined {
        labels,
        has_main_body,
        moves,
        sigma_px: sigma2.sqrt(),
    }
}

/// Per frame, the rayspace estimates of the labelled points seen in it with their segments.
fn labelled_estimates_by_frame(
    scene: &Scene<'_>,
    labels: &[Option<usize>],
) -> Vec<Vec<(Vector3<f64>, usize)>> {
    let mut by_frame = vec![Vec::new(); scene.frames()];
    for (p, l) in labels.iter().enumerate() {
        let Some(s) = *l else { continue };
        for &(f, x) in &scene.estimates[p] {
            if let Some(b) = by_frame.get_mut(f) {
                b.push((x, s));
            }
        }
    }
    by_frame
}

/// The `k` segments other than `own` nearest to point `p`: the distance of a segment is the
/// smallest distance between `p`'s rayspace estimate and a member's in the same frame, over
/// `p`'s first, middle and last estimated frames. Increasing distance, ties by index.
fn nearest_segments(
    scene: &Scene<'_>,
    by_frame: &[Vec<(Vector3<f64>, usize)>],
    p: usize,
    own: usize,
    k: usize,
) -> Vec<usize> {
    let est = &scene.estimates[p];
    let Some(last) = est.len().checked_sub(1) else {
        return Vec::new();
    };
    let mut best: Vec<(f64, usize)> = Vec::new();
    let mut probe = [0, last / 2, last];
    probe.sort_unstable();
    let mut previous = None;
    for i in probe {
        if previous == Some(i) {
            continue;
        }
        previous = Some(i);
        let (f, x) = est[i];
        let Some(bucket) = by_frame.get(f) else {
            continue;
        };
        for &(y, s) in bucket {
            if s == own {
                continue;
            }
            let d = (x - y).norm_squared();
            match best.iter_mut().find(|b| b.1 == s) {
                Some(b) => b.0 = b.0.min(d),
                None => best.push((d, s)),
            }
        }
    }
    best.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    best.into_iter().take(k).map(|b| b.1).collect()
}

/// The new segment of a point labelled `o`, or `None` to stay (see the module docs). `own` is
/// its fit in `o` over all its sightings, `scale[s]` the residual scale of segment `s`
/// (pixels² per degree of freedom, at least σ²).
#[allow(clippy::too_many_arguments)]
fn decide(
    track: &[(usize, [f64; 2])],
    o: usize,
    own: Option<PointFit>,
    near: impl FnOnce() -> Vec<usize>,
    views: &[Vec<Option<View>>],
    scale: &[f64],
    alpha: f64,
    min_frames: usize,
    main_body: Option<usize>,
    sigma2: f64,
) -> Option<usize> {
    if track.len() < min_frames.max(2) {
        return None;
    }
    // A point its own segment explains (χ² bound at level α) stays.
    let rejected = |scale: f64| {
        own.is_none_or(|own| {
            own.n < min_frames || own.ssr / scale > chi2_quantile(own.dof(), alpha)
        })
    };
    if !rejected(sigma2) {
        return None;
    }
    let posed = |s: usize, f: usize| views[s].get(f).is_some_and(Option::is_some);
    let mut tested = 0usize;
    let mut best: Option<(f64, usize)> = None;
    for c in near() {
        if c == o {
            continue;
        }
        let common = track
            .iter()
            .filter(|&&(f, _)| posed(o, f) && posed(c, f))
            .count();
        let posed_c = track.iter().filter(|&&(f, _)| posed(c, f)).count();
        if posed_c < min_frames {
            continue;
        }
        // Joining the main body compares an exact model (the identity) with an estimated
        // one: the own segment's residual scale counts, and the main body must explain the
        // point.
        let joins_main = Some(c) == main_body;
        if joins_main && !rejected(scale[o]) {
            continue;
        }
        tested += 1;
        let Some(fit_c) = fit_point(track, &views[c], |_| true, 2) else {
            continue;
        };
        if joins_main && fit_c.ssr / sigma2 > chi2_quantile(fit_c.dof(), alpha) {
            continue;
        }
        let unit = if joins_main { scale[o] } else { sigma2 };
        let t = match own {
            Some(own) if common >= min_frames => {
                let in_both = |f: usize| posed(o, f) && posed(c, f);
                let e_o = if own.n == common {
                    Some(own.ssr)
                } else {
                    fit_point(track, &views[o], in_both, 2).map(|f| f.ssr)
                };
                let e_c = if fit_c.n == common {
                    Some(fit_c.ssr)
                } else {
                    fit_point(track, &views[c], in_both, 2).map(|f| f.ssr)
                };
                match (e_o, e_c) {
                    (Some(e_o), Some(e_c)) => (e_o - e_c) / unit,
                    (None, Some(_)) => f64::INFINITY,
                    _ => continue,
                }
            }
            // The own segment cannot place the point (or not on enough common frames): the
            // candidate's χ² acceptance decides.
            _ => f64::INFINITY,
        };
        if best.is_none_or(|(bt, _)| t > bt) {
            best = Some((t, c));
        }
    }
    let (t, c) = best?;
    let z = normal_quantile_upper(alpha / tested.max(1) as f64);
    (t > z * z).then_some(c)
}

/// Per segment, the median residual per degree of freedom `E/ν` of its members, at least
/// `sigma2` (σ² when it has no fitted member): how well its motion explains its points.
fn segment_scales(
    labels: &[Option<usize>],
    own: &[Option<PointFit>],
    segments: usize,
    sigma2: f64,
) -> Vec<f64> {
    let mut per: Vec<Vec<f64>> = vec![Vec::new(); segments];
    for (l, f) in labels.iter().zip(own) {
        if let (Some(s), Some(f)) = (l, f) {
            per[*s].push(f.ssr / f.dof() as f64 / chi2_median_ratio(f.dof()));
        }
    }
    per.into_iter()
        .map(|v| median(v).map_or(sigma2, |m| m.max(sigma2)))
        .collect()
}

/// The median of the values (`None` when empty).
fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kabsch_recovers_a_rigid_motion() {
        let truth = Pose {
            r: *Rotation3::new(Vector3::new(0.3, -0.2, 0.5)).matrix(),
            t: Vector3::new(1.0, 2.0, -3.0),
        };
        let pts = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 2.0, 0.0),
            Vector3::new(0.0, 0.0, 3.0),
            Vector3::new(1.0, 1.0, 1.0),
        ];
        let pairs: Vec<_> = pts.iter().map(|p| (*p, truth.apply(p))).collect();
        let got = kabsch(&pairs).unwrap();
        assert!((got.r - truth.r).norm() < 1e-12 && (got.t - truth.t).norm() < 1e-12);
    }
}
