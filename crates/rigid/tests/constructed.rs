//! The rigid stage on small constructed scenes: exact recovery, degenerate segments, and the
//! Schur LM against the dense LM.

use asfm_rigid::{Error, LinearSolver, Params, fit_body, testing};
use asfm_types::geom::P3;
use asfm_types::{NoProgress, RigidBody};

fn quick() -> Params {
    Params {
        init_seeds: 300,
        ..Default::default()
    }
}

/// Mean 3D error of a body against known poses and shape, relative to the mean distance
/// from the origin (the E3D of seed eq. 21).
fn e3d(body: &RigidBody, truth: impl Fn(usize, usize) -> P3) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for (i, &f) in body.frames.iter().enumerate() {
        for (j, &p) in body.points.iter().enumerate() {
            if !body.inlier[j] {
                continue;
            }
            let calc = body.w_from_body[i] * body.shape_in_body[j];
            let t = truth(f, p);
            num += (t - calc).norm();
            den += t.coords.norm();
        }
    }
    num / den
}

#[test]
fn recovers_a_turning_box_within_the_noise() {
    let frames = 20;
    let (obs, rs, _) = testing::cube_scene(frames, 0.03, 0.5);
    let shape = testing::box_shape();
    let poses = testing::turning_poses(frames, 0.03);
    let pts: Vec<usize> = (0..shape.len()).collect();
    let body = fit_body(&obs, &rs, 0, &pts, false, &quick(), &NoProgress).unwrap();
    let err = e3d(&body, |f, p| poses[f] * shape[p]);
    // 26 points 30 units away, 0.5 px noise, 20 frames over a 0.8 rad arc: about 0.02 units
    // of error per point on a box ~3 units from the origin (E3D divides by that distance).
    assert!(err < 1e-2, "E3D {err} of a 26-point box with 0.5 px noise");
    assert!(
        // the RMS of the error norm is √2 σ, a little less after the fit's degrees of freedom
        (body.reprojection_rms_px - 0.5 * 2f64.sqrt()).abs() < 0.15 * 0.5 * 2f64.sqrt(),
        "reprojection RMS {} px for σ = 0.5 px",
        body.reprojection_rms_px
    );
    // The gauge: shape centroid at the origin, the first rotation the identity.
    let c: nalgebra::Vector3<f64> = body
        .shape_in_body
        .iter()
        .map(|p| p.coords)
        .sum::<nalgebra::Vector3<f64>>()
        / body.shape_in_body.len() as f64;
    assert!(c.norm() < 1e-9, "shape centroid at {c:?}");
    assert!(body.w_from_body[0].rotation.angle() < 1e-12);
    assert!(body.smoothness_weight > 0.0);
    assert_eq!(
        body.residual_count,
        2 * shape.len() * frames + 6 * (frames - 1) - 2 * body.rejected_sightings.len()
    );
    let nc = asfm_rigid::normalized_cost(&body);
    assert!(
        nc > 0.05 && nc < 0.5,
        "normalized cost {nc} px² for σ² = 0.25"
    );
}

#[test]
fn a_body_fixed_in_world_keeps_identity_poses() {
    let frames = 10;
    let shape = testing::box_shape();
    let cams = testing::orbit_cameras(frames);
    let id = vec![asfm_types::geom::Iso3::identity(); frames];
    let obs = testing::observe(&cams, &id, &shape, 0.3, 5);
    let rs = testing::rayspace_from_positions(&obs, |_, p| shape[p], |_| true, 0.3, 9);
    let pts: Vec<usize> = (0..shape.len()).collect();
    let body = fit_body(&obs, &rs, 0, &pts, true, &quick(), &NoProgress).unwrap();
    assert!(
        body.w_from_body
            .iter()
            .all(|p| *p == asfm_types::geom::Iso3::identity())
    );
    let worst = body
        .shape_in_body
        .iter()
        .zip(&shape)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    assert!(worst < 0.05, "main-body point off by {worst}");
    assert_eq!(
        body.residual_count,
        2 * shape.len() * frames - 2 * body.rejected_sightings.len()
    );
}

#[test]
fn a_segment_seen_in_one_frame_is_a_clear_error() {
    let (obs, rs, _) = testing::cube_scene(1, 0.0, 0.0);
    let pts: Vec<usize> = (0..obs.points()).collect();
    match fit_body(&obs, &rs, 4, &pts, false, &quick(), &NoProgress) {
        Err(Error::Degenerate { reason }) => assert!(reason.contains("1 frame"), "{reason}"),
        other => panic!("expected a degenerate-body error, got {other:?}"),
    }
}

#[test]
fn a_segment_of_two_points_is_a_clear_error() {
    let (obs, rs, _) = testing::cube_scene(8, 0.02, 0.0);
    match fit_body(&obs, &rs, 2, &[0, 1], false, &quick(), &NoProgress) {
        Err(Error::Degenerate { reason }) => assert!(reason.contains("2 point"), "{reason}"),
        other => panic!("expected a degenerate-body error, got {other:?}"),
    }
    // Bad indices and empty segments are errors too, never panics.
    assert!(matches!(
        fit_body(&obs, &rs, 2, &[0, 10_000], false, &quick(), &NoProgress),
        Err(Error::InvalidInput { .. })
    ));
    assert!(matches!(
        fit_body(&obs, &rs, 2, &[], false, &quick(), &NoProgress),
        Err(Error::Degenerate { .. })
    ));
}

#[test]
fn coplanar_points_give_an_ordinary_result() {
    let frames = 15;
    let shape: Vec<P3> = (0..25)
        .map(|i| P3::new((i % 5) as f64 - 2.0, 0.8 * (i / 5) as f64 - 1.6, 0.0))
        .collect();
    let poses = testing::turning_poses(frames, 0.03);
    let cams = testing::orbit_cameras(frames);
    let obs = testing::observe(&cams, &poses, &shape, 0.3, 11);
    let rs = testing::rayspace_from_positions(&obs, |f, p| poses[f] * shape[p], |_| false, 0.2, 4);
    let pts: Vec<usize> = (0..shape.len()).collect();
    let body = fit_body(&obs, &rs, 0, &pts, false, &quick(), &NoProgress).unwrap();
    let err = e3d(&body, |f, p| poses[f] * shape[p]);
    assert!(err < 5e-3, "E3D {err} for a plane of points");
    assert!(
        body.reprojection_rms_px < 0.5,
        "rms {}",
        body.reprojection_rms_px
    );
}

#[test]
fn run_lists_degenerate_segments_as_failures() {
    let (obs, rs, mut seg) = testing::cube_scene(8, 0.02, 0.2);
    // segment 1: two points; segment 2: empty
    seg.segments = 3;
    seg.labels[0] = Some(1);
    seg.labels[1] = Some(1);
    let out = asfm_rigid::run(
        &asfm_rigid::Input {
            observations: &obs,
            rayspace: &rs,
            segmentation: &seg,
        },
        &quick(),
        &NoProgress,
    )
    .unwrap();
    assert_eq!(out.bodies.len(), 1);
    assert_eq!(
        out.failures.iter().map(|f| f.0).collect::<Vec<_>>(),
        vec![1, 2]
    );
    use asfm_types::Artifact;
    out.validate().unwrap();
}

#[test]
fn schur_and_dense_lm_reach_the_same_cost() {
    let (obs, rs, _) = testing::cube_scene(15, 0.03, 0.5);
    let pts: Vec<usize> = (0..obs.points()).collect();
    let base = Params {
        init_seeds: 200,
        adapt_smoothness: false,
        reject_outliers: false,
        smoothness_weight_init: 50.0,
        cost_tolerance: 1e-14,
        max_rounds: 1,
        round_iterations: 200,
        ..Default::default()
    };
    let schur = fit_body(&obs, &rs, 0, &pts, false, &base, &NoProgress).unwrap();
    let dense = fit_body(
        &obs,
        &rs,
        0,
        &pts,
        false,
        &Params {
            linear_solver: LinearSolver::Dense,
            ..base.clone()
        },
        &NoProgress,
    )
    .unwrap();
    let rel = (schur.cost - dense.cost).abs() / dense.cost;
    assert!(
        rel <= 1e-8,
        "Schur cost {} vs dense {} (relative {rel})",
        schur.cost,
        dense.cost
    );
}

/// Collinear points leave the rotation about their line free: no panic, and either a clear
/// degenerate-body error or a result that fits the pixels (the documented degenerate result).
#[test]
fn collinear_points_never_panic() {
    let frames = 10;
    let shape: Vec<P3> = (0..8)
        .map(|i| P3::new(0.5 * i as f64 - 2.0, 0.0, 0.0))
        .collect();
    let poses = testing::turning_poses(frames, 0.03);
    let cams = testing::orbit_cameras(frames);
    let obs = testing::observe(&cams, &poses, &shape, 0.3, 13);
    let rs = testing::rayspace_from_positions(&obs, |f, p| poses[f] * shape[p], |_| false, 0.2, 5);
    let pts: Vec<usize> = (0..shape.len()).collect();
    match fit_body(&obs, &rs, 0, &pts, false, &quick(), &NoProgress) {
        Ok(body) => assert!(
            body.reprojection_rms_px < 1.0,
            "collinear body fitted at {} px",
            body.reprojection_rms_px
        ),
        Err(Error::Degenerate { .. }) => {}
        Err(e) => panic!("expected a fit or a degenerate-body error, got {e}"),
    }
}
