//! The camera refinement (stage version 5) on scenes with known pose errors.

use asfm_rayspace::{Input, Params, run};
use asfm_types::NoProgress;
use asfm_types::geom::Iso3;

fn scene(pose_noise_deg: f64, pose_noise_units: f64, drift_deg: f64) -> asfm_sim::Output {
    let params = asfm_sim::Params {
        frames: 40,
        points: 800,
        pose_noise_deg,
        pose_noise_units,
        pose_drift_deg: drift_deg,
        ..asfm_sim::Params::default()
    };
    asfm_sim::run(&Default::default(), &params, &NoProgress).unwrap()
}

/// The rayspace of `obs` at the track noise the sim used (0.5 px).
fn rayspace_of(obs: &asfm_types::Observations, params: &Params) -> asfm_types::RaySpace {
    run(
        &Input {
            observations: obs,
            noise_px: Some(0.5),
        },
        params,
        &NoProgress,
    )
    .unwrap()
}

/// RMS attitude (degrees) and position (units) error of `est` against `truth`.
fn errors(est: &[Iso3], truth: &[Iso3]) -> (f64, f64) {
    let n = est.len() as f64;
    let (mut a, mut c) = (0.0, 0.0);
    for (e, t) in est.iter().zip(truth) {
        a += (t.rotation * e.rotation.inverse())
            .angle()
            .to_degrees()
            .powi(2);
        c += (t.translation.vector - e.translation.vector).norm_squared();
    }
    ((a / n).sqrt(), (c / n).sqrt())
}

/// RMS over frames and main-body points of the pixel displacement between the true camera
/// and `est`, the frames' differences from their mean taken out (the gauge: a common motion
/// of every pose that the images cannot see).
fn pixel_error(est: &[Iso3], out: &asfm_sim::Output) -> f64 {
    let truth = out.truth.w_from_cam.as_ref().unwrap();
    let cams = out.observations.cameras.as_ref().unwrap();
    let shape = out.truth.points_in_part.as_ref().unwrap();
    let (mut sum, mut n) = (0.0, 0usize);
    for (e, t) in est.iter().zip(truth) {
        for (p, s) in shape.iter().enumerate() {
            if out.truth.point_part[p] != out.truth.root_part {
                continue;
            }
            let cam_t = asfm_types::Camera {
                w_from_cam: *t,
                ..cams[0].clone()
            };
            let cam_e = asfm_types::Camera {
                w_from_cam: *e,
                ..cams[0].clone()
            };
            if let (Some(a), Some(b)) = (cam_t.project(s), cam_e.project(s)) {
                sum += (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
                n += 1;
            }
        }
    }
    (sum / n as f64).sqrt()
}

#[test]
fn refinement_against_the_main_body_removes_most_of_the_pose_error() {
    let out = scene(0.05, 0.05, 0.0);
    let obs = &out.observations;
    let truth = out.truth.w_from_cam.as_ref().unwrap();
    let rays = rayspace_of(obs, &Params::default());
    let r = rays.refinement.as_ref().expect("noisy poses are refined");
    let given: Vec<Iso3> = obs
        .cameras
        .as_ref()
        .unwrap()
        .iter()
        .map(|c| c.w_from_cam)
        .collect();
    let refined: Vec<Iso3> = r.cameras.iter().map(|c| c.w_from_cam).collect();
    let (ga, gc) = errors(&given, truth);
    let (ra, rc) = errors(&refined, truth);
    let gp = pixel_error(&given, &out);
    let rp = pixel_error(&refined, &out);
    eprintln!("pixel error given {gp:.4} refined {rp:.4}");
    eprintln!(
        "given {ga:.4}° {gc:.4}, refined {ra:.4}° {rc:.4}; rounds {} static {} sightings {} down {} rms {:?}",
        r.rounds, r.static_points, r.sightings, r.downweighted, r.rms_px
    );
    // In pixels (what the later stages see) most of the error is gone. Attitude and position
    // apart improve less: for a small body far away a turn across the line of sight and a
    // shift of the center nearly cancel in the image, and the priors split that combination.
    assert!(
        rp < 0.25 * gp,
        "pixel error {rp:.3} px after, {gp:.3} px before"
    );
    assert!(ra < ga, "attitude error {ra:.4}° after, {ga:.4}° before");
    assert!(rc < gc, "position error {rc:.4} after, {gc:.4} before");
    // The 2D residual of σ = 0.5 px per coordinate has an RMS norm of √2 σ ≈ 0.71 px.
    assert!(
        r.rms_px[1] < 0.8,
        "reprojection RMS after {:.3} px",
        r.rms_px[1]
    );
    assert!(r.static_points > 100, "{} static points", r.static_points);
    // The corrections are what moved the poses.
    for ((c, g), x) in r.cameras.iter().zip(&given).zip(&r.corrections) {
        let d = c.w_from_cam.translation.vector - g.translation.vector;
        assert!((d - nalgebra::Vector3::new(x[3], x[4], x[5])).norm() < 1e-9);
    }
    // The posterior is no wider than the prior and covers the remaining error: the mean over
    // frames of the normalized squared pose error (δθ, δC) is near its expectation 6.
    let mut nees = 0.0;
    for (c, t) in r.cameras.iter().zip(truth) {
        let p = c.pose_prior.unwrap();
        assert!(p.position_sigma() <= 0.05 && p.attitude_sigma_rad() <= 0.05f64.to_radians());
        let cov = nalgebra::Matrix6::from_fn(|i, j| p.covariance[i][j]);
        let a = (t.rotation * c.w_from_cam.rotation.inverse()).scaled_axis();
        let e = t.translation.vector - c.w_from_cam.translation.vector;
        let x = nalgebra::Vector6::new(a.x, a.y, a.z, e.x, e.y, e.z);
        nees += (x.transpose() * cov.try_inverse().unwrap() * x)[(0, 0)];
    }
    nees /= r.cameras.len() as f64;
    eprintln!("nees {nees:.3}");
    assert!(
        (2.0..18.0).contains(&nees),
        "mean normalized squared pose error {nees:.2} (6 expected)"
    );
    // The main body is still found: the stationary recall on the refined cameras.
    let m = asfm_rayspace::stage_metrics(&rays, &out.truth);
    assert!(m.stationary_recall.unwrap() > 0.95, "{m:?}");
    assert!(m.stationary_precision.unwrap() > 0.95, "{m:?}");
}

#[test]
fn exact_poses_and_refinement_off_leave_the_cameras_alone() {
    let exact = scene(0.0, 0.0, 0.0);
    let rays = rayspace_of(&exact.observations, &Params::default());
    assert!(rays.refinement.is_none(), "exact poses are not refined");
    let noisy = scene(0.05, 0.0, 0.0);
    let off = Params {
        refine_cameras: false,
        ..Params::default()
    };
    let rays = rayspace_of(&noisy.observations, &off);
    assert!(rays.refinement.is_none());
}

#[test]
fn posterior_draws_have_the_refined_poses_covariance() {
    let out = scene(0.05, 0.05, 0.0);
    let obs = &out.observations;
    let params = Params {
        refine_draws: 300,
        ..Params::default()
    };
    let rays = rayspace_of(obs, &params);
    let r = rays.refinement.as_ref().expect("noisy poses are refined");
    assert_eq!(r.posterior_draws.len(), 300);
    assert!(r.posterior_draws.iter().all(|d| d.len() == r.cameras.len()));
    // Per frame, the draws' covariance is the stated marginal posterior: the mean over frames
    // of tr(Σ_f⁻¹ C_f) / 6 is 1 (C_f the draws' second moment; 300 draws give it to ~5 %).
    // Drawing x = L n instead of L⁻ᵀ n would give S, not S⁻¹, off by orders of magnitude.
    let mut ratio = 0.0;
    for (f, cam) in r.cameras.iter().enumerate() {
        let p = cam.pose_prior.unwrap();
        let sigma = nalgebra::Matrix6::from_fn(|i, j| p.covariance[i][j]);
        let mut c = nalgebra::Matrix6::<f64>::zeros();
        for d in &r.posterior_draws {
            let x = nalgebra::Vector6::from_row_slice(&d[f]);
            c += x * x.transpose();
        }
        c /= r.posterior_draws.len() as f64;
        ratio += (sigma.try_inverse().unwrap() * c).trace() / 6.0;
    }
    ratio /= r.cameras.len() as f64;
    assert!(
        (0.85..1.15).contains(&ratio),
        "draws / posterior {ratio:.3}"
    );
    // The draws come from the seed: the same seed gives the same draws, another seed others.
    let again = rayspace_of(obs, &params);
    assert_eq!(
        again.refinement.as_ref().unwrap().posterior_draws,
        r.posterior_draws
    );
    let other = rayspace_of(
        obs,
        &Params {
            refine_draw_seed: 1,
            ..params.clone()
        },
    );
    assert_ne!(other.refinement.unwrap().posterior_draws, r.posterior_draws);
}

#[test]
fn a_stated_drift_is_used_as_one_and_beats_its_per_frame_marginal() {
    // A drift reaching 0.2° at the last frame; the sim states it as a drift (a walk shared by
    // the later frames). The same cameras with the drift folded into each frame's own
    // variance (what stage version 6 saw) lose the walk's correlation.
    let out = scene(0.0, 0.0, 0.2);
    let truth = out.truth.w_from_cam.as_ref().unwrap();
    let cams = out.observations.cameras.as_ref().unwrap();
    assert!(
        cams.iter()
            .skip(1)
            .all(|c| c.pose_prior.unwrap().has_drift())
    );
    let mut folded = out.observations.clone();
    for c in folded.cameras.as_mut().unwrap() {
        let p = c.pose_prior.unwrap();
        c.pose_prior = Some(asfm_types::PosePrior::independent(p.marginal()));
    }
    let refine = |obs: &asfm_types::Observations| {
        let rays = rayspace_of(obs, &Params::default());
        let r = rays.refinement.expect("drifting poses are refined");
        let refined: Vec<Iso3> = r.cameras.iter().map(|c| c.w_from_cam).collect();
        (errors(&refined, truth).0, pixel_error(&refined, &out))
    };
    let given: Vec<Iso3> = cams.iter().map(|c| c.w_from_cam).collect();
    let (given_att, _) = errors(&given, truth);
    let given_px = pixel_error(&given, &out);
    let (walk_att, walk_px) = refine(&out.observations);
    let (fold_att, fold_px) = refine(&folded);
    eprintln!(
        "attitude given {given_att:.4}°, drift prior {walk_att:.4}°, folded {fold_att:.4}°; \
         pixels given {given_px:.3}, drift prior {walk_px:.3}, folded {fold_px:.3}"
    );
    assert!(
        walk_px < 0.25 * given_px,
        "{walk_px} px vs {given_px} px given"
    );
    assert!(
        walk_att < fold_att,
        "the drift prior leaves {walk_att:.4}°, its marginal alone {fold_att:.4}°"
    );
}
