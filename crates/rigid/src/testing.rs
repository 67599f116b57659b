//! Small constructed scenes and truth-derived inputs for the examples, tests and benches (not
//! part of the stage API).

use asfm_types::geom::{Iso3, P3, Rot3, V3};
use asfm_types::{
    Camera, GroundTruth, Intrinsics, Observations, PointRays, RaySpace, RayStatus, Segmentation,
    Sighting3, TrajectoryMatrix,
};
use nalgebra::{Matrix3, Rotation3, Translation3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A standard normal draw (Box-Muller).
pub fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A camera at `center` looking at `target`, +x along `travel`.
pub fn camera_looking_at(center: P3, target: P3, travel: V3, time_s: f64) -> Camera {
    let z = (target - center).normalize();
    let x = (travel - z * z.dot(&travel)).normalize();
    let y = z.cross(&x);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Camera {
        time_s,
        w_from_cam: Iso3::from_parts(
            Translation3::from(center.coords),
            Rot3::from_rotation_matrix(&r),
        ),
        intrinsics: Intrinsics {
            fx: 1800.0,
            fy: 1800.0,
            cx: 512.0,
            cy: 512.0,
            width: 1024,
            height: 1024,
        },
        sun_in_w: None,
        pose_prior: None,
    }
}

/// Cameras on a circle of radius 30 around the origin, a quarter turn over the frames.
pub fn orbit_cameras(frames: usize) -> Vec<Camera> {
    (0..frames)
        .map(|f| {
            let a = 1.6 * f as f64 / frames.max(1) as f64;
            let c = P3::new(30.0 * a.cos(), 30.0 * a.sin(), 6.0);
            let travel = V3::new(-a.sin(), a.cos(), 0.0);
            camera_looking_at(c, P3::origin(), travel, f as f64)
        })
        .collect()
}

/// Observations of points `shape` (body frame) moved by `w_from_body[f]`, with Gaussian pixel
/// noise `noise_px`; every point is seen in every frame where it is in front of the camera.
pub fn observe(
    cams: &[Camera],
    w_from_body: &[Iso3],
    shape: &[P3],
    noise_px: f64,
    seed: u64,
) -> Observations {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut tracks = TrajectoryMatrix::new(cams.len(), shape.len());
    for (f, cam) in cams.iter().enumerate() {
        for (p, x) in shape.iter().enumerate() {
            if let Some(uv) = cam.project(&(w_from_body[f] * x)) {
                let n = [noise_px * normal(&mut rng), noise_px * normal(&mut rng)];
                tracks.set(f, p, [uv[0] + n[0], uv[1] + n[1]]);
            }
        }
    }
    Observations {
        times_s: cams.iter().map(|c| c.time_s).collect(),
        cameras: Some(cams.to_vec()),
        tracks,
        point_ids: (0..shape.len() as u64).collect(),
        source: "rigid:testing".into(),
    }
}

/// A ray space built from known world positions `p_in_w(frame, point)` for every sighting,
/// with isotropic Gaussian noise `noise` (model units) on each estimate.
pub fn rayspace_from_positions(
    obs: &Observations,
    p_in_w: impl Fn(usize, usize) -> P3,
    stationary: impl Fn(usize) -> bool,
    noise: f64,
    seed: u64,
) -> RaySpace {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5157_0000);
    let points = (0..obs.points())
        .map(|p| {
            let track = obs.tracks.track(p);
            let estimates: Vec<Sighting3> = track
                .iter()
                .map(|(f, _)| {
                    let d = V3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng)) * noise;
                    Sighting3 {
                        frame: *f,
                        p_in_w: p_in_w(*f, p) + d,
                    }
                })
                .collect();
            let st = stationary(p) && !estimates.is_empty();
            let static_position = st.then(|| {
                let d = V3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng)) * noise;
                p_in_w(estimates[0].frame, p) + d
            });
            PointRays {
                status: if track.len() >= 2 {
                    RayStatus::Ok
                } else {
                    RayStatus::TooFewSightings
                },
                epipolar_score_px: None,
                behind_camera: false,
                stationary: st,
                static_position,
                estimates: if st {
                    estimates
                        .iter()
                        .map(|e| Sighting3 {
                            frame: e.frame,
                            p_in_w: static_position.unwrap_or(e.p_in_w),
                        })
                        .collect()
                } else {
                    estimates
                },
            }
        })
        .collect();
    RaySpace {
        points,
        gamma_s_px: 1.0,
        noise_px: 0.5,
        refinement: None,
    }
}

/// A ray space from the truth of a simulated scene (until the rayspace stage exists).
pub fn rayspace_from_truth(
    obs: &Observations,
    truth: &GroundTruth,
    noise: f64,
    seed: u64,
) -> RaySpace {
    rayspace_from_positions(
        obs,
        |f, p| truth.point_in_w(f, p).unwrap_or(P3::origin()),
        |p| truth.point_part[p] == truth.root_part,
        noise,
        seed,
    )
}

/// The oracle segmentation: one segment per true part, the root part as the main body.
pub fn segmentation_from_truth(truth: &GroundTruth) -> Segmentation {
    Segmentation {
        labels: truth.point_part.iter().map(|p| Some(*p)).collect(),
        segments: truth.parts.len(),
        main_body: Some(truth.root_part),
        method: "oracle".into(),
    }
}

/// The points of a 2 × 3 × 1.5 box (corners, edge midpoints and face centers): 26 points.
pub fn box_shape() -> Vec<P3> {
    let mut pts = vec![];
    for i in -1..=1 {
        for j in -1..=1 {
            for k in -1..=1 {
                if i == 0 && j == 0 && k == 0 {
                    continue;
                }
                pts.push(P3::new(
                    1.0 * i as f64,
                    1.5 * j as f64,
                    0.75 * k as f64 + 0.2 * i as f64,
                ));
            }
        }
    }
    pts
}

/// The true poses of a body turning at `rate` rad per frame about a fixed tilted hinge axis
/// through the point (1, 2.5, 0.5) of w, the body point (0, 3, 0) on it: a revolute part. (A
/// body that also drifts freely has no observable scale with one camera; only the smoothness
/// prior fixes it, see docs/method/rigid.md.)
pub fn turning_poses(frames: usize, rate: f64) -> Vec<Iso3> {
    let axis = nalgebra::Unit::new_normalize(V3::new(0.3, 0.5, 0.8));
    let hinge_in_w = V3::new(1.0, 2.5, 0.5);
    let hinge_in_body = V3::new(0.0, 3.0, 0.0);
    (0..frames)
        .map(|f| {
            let r = Rot3::from_axis_angle(&axis, 0.4 + rate * f as f64);
            Iso3::from_parts(Translation3::from(hinge_in_w - r * hinge_in_body), r)
        })
        .collect()
}

/// A one-segment scene: [`box_shape`] turning ([`turning_poses`]) in front of
/// [`orbit_cameras`], pixel noise `noise_px`, a ray space with 0.2-unit estimate noise.
pub fn cube_scene(
    frames: usize,
    rate: f64,
    noise_px: f64,
) -> (Observations, RaySpace, Segmentation) {
    let shape = box_shape();
    let poses = turning_poses(frames, rate);
    let cams = orbit_cameras(frames);
    let obs = observe(&cams, &poses, &shape, noise_px, 7);
    let rs = rayspace_from_positions(&obs, |f, p| poses[f] * shape[p], |_| false, 0.2, 3);
    let seg = Segmentation {
        labels: vec![Some(0); shape.len()],
        segments: 1,
        main_body: None,
        method: "testing".into(),
    };
    (obs, rs, seg)
}

/// The scale about the cameras (`P_k → C_k + s (P_k − C_k)`, the one direction a moving body's
/// pixels cannot see) that the stage's translation smoothness prefers on a given motion:
/// `argmin_s min_d Σ_k ‖ΔP_k(s, d)‖²` with `P_k = R_k d + T_k` the path of a free reference
/// point `d` of the body, over consecutive entries of `w_from_body` with camera centers
/// `centers`. A linear least-squares problem in `(s, s d)`. 1 for a motion with a motionless
/// point (a part on one revolute joint); `None` with fewer than 5 poses or a singular system.
/// Evaluated on the true motion it is the scale the rigid stage must end at (docs/method/rigid.md).
pub fn prior_preferred_scale(w_from_body: &[Iso3], centers: &[P3]) -> Option<f64> {
    use nalgebra::{Matrix3x4, Matrix4, Vector4};
    if w_from_body.len() != centers.len() || w_from_body.len() < 5 {
        return None;
    }
    let (mut a, mut b) = (Matrix4::<f64>::zeros(), Vector4::<f64>::zeros());
    for k in 0..w_from_body.len() - 1 {
        let (p0, p1) = (&w_from_body[k], &w_from_body[k + 1]);
        let dr = p1.rotation.to_rotation_matrix().into_inner()
            - p0.rotation.to_rotation_matrix().into_inner();
        let dt = p1.translation.vector - p0.translation.vector;
        let dc = centers[k + 1] - centers[k];
        // ΔP(s, e = s d) = ΔC + s (ΔT − ΔC) + ΔR e
        let mut j = Matrix3x4::<f64>::zeros();
        j.fixed_view_mut::<3, 1>(0, 0).copy_from(&(dt - dc));
        j.fixed_view_mut::<3, 3>(0, 1).copy_from(&dr);
        a += j.transpose() * j;
        b -= j.transpose() * dc;
    }
    a.lu().solve(&b).map(|x| x[0]).filter(|s| s.is_finite())
}

/// The scale about the cameras that best maps a fitted body onto the truth:
/// `argmin_s Σ ‖(t − C) − s (x − C)‖²` over the inlier points seen in each of its frames, with
/// `x` fitted, `t` true and `C` the frame's camera center. The fitted body is `s` times too
/// near the cameras when `s > 1`.
pub fn best_scale_about_cameras(
    body: &asfm_types::RigidBody,
    obs: &Observations,
    truth: &GroundTruth,
) -> Option<f64> {
    let cams = obs.cameras.as_ref()?;
    let (mut num, mut den) = (0.0, 0.0);
    for (i, &f) in body.frames.iter().enumerate() {
        let c = cams.get(f)?.center_in_w();
        for (j, &p) in body.points.iter().enumerate() {
            if !body.inlier[j] || !obs.tracks.is_visible(f, p) {
                continue;
            }
            let t = truth.point_in_w(f, p)? - c;
            let x = body.w_from_body[i] * body.shape_in_body[j] - c;
            num += t.dot(&x);
            den += x.norm_squared();
        }
    }
    (den > 0.0).then(|| num / den)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A body turning about a fixed axis has a motionless point: the prior prefers the true
    /// scale. A body that also drifts has none: the prior shrinks it toward the cameras.
    #[test]
    fn the_prior_prefers_the_true_scale_only_with_a_motionless_point() {
        let frames = 30;
        let cams = orbit_cameras(frames);
        let centers: Vec<P3> = cams.iter().map(|c| c.center_in_w()).collect();
        let turning = turning_poses(frames, 0.03);
        let s = prior_preferred_scale(&turning, &centers).unwrap();
        assert!((s - 1.0).abs() < 1e-9, "turning about a fixed axis: {s}");
        let drifting: Vec<Iso3> = turning
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let drift = V3::new(0.05 * k as f64, 0.0, 0.0);
                Iso3::from_parts(Translation3::from(p.translation.vector + drift), p.rotation)
            })
            .collect();
        let s = prior_preferred_scale(&drifting, &centers).unwrap();
        assert!((s - 1.0).abs() > 1e-4, "a drifting body: {s}");
        assert!(prior_preferred_scale(&turning[..3], &centers[..3]).is_none());
    }
}
