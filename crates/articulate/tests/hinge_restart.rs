//! A child whose rigid motion is the depth-reversed (Necker) twin of the truth, as rigid fits
//! of small parts give under the fly-by's weak camera rotation: the pairwise start is then
//! useless, and the hinge restart must find the joint from the parent's motion and the tracks.
mod common;

use asfm_articulate::{Params, run_with_report};
use asfm_types::geom::{Iso3, P3, V3};
use asfm_types::{GroundTruth, Merged, Observations};
use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion};

fn flyby() -> (Observations, GroundTruth) {
    common::scene(&asfm_sim::Params {
        route: asfm_sim::Route::Flyby,
        points: 1200,
        frames: 60,
        ..asfm_sim::Params::default()
    })
}

/// Replaces component `c`'s motion and shape by the twin that mirrors every frame's placement
/// in depth about its centroid along the ray from the camera (a proper rotation per frame: two
/// reflections around the true one).
fn necker_twin(merged: &mut Merged, obs: &Observations, c: usize) {
    let cams = obs.cameras.as_ref().expect("cameras");
    let body = &mut merged.bodies.bodies[c];
    let centroid = body
        .shape_in_body
        .iter()
        .fold(V3::zeros(), |a, p| a + p.coords)
        / body.shape_in_body.len() as f64;
    let reflect = |n: &V3| Matrix3::identity() - 2.0 * n * n.transpose();
    // The shape is reflected once, in the body frame, across a plane through its centroid.
    let h_body = reflect(&V3::z());
    for x in body.shape_in_body.iter_mut() {
        *x = P3::from(centroid + h_body * (x.coords - centroid));
    }
    for (f, pose) in body.frames.iter().zip(body.w_from_body.iter_mut()) {
        let c_w = *pose * P3::from(centroid);
        let ray = (c_w.coords - cams[*f].w_from_cam.translation.vector).normalize();
        let r = reflect(&ray) * pose.rotation.to_rotation_matrix().into_inner() * h_body;
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        // Keep the centroid where it was: c_w = rot * centroid + t.
        let t = c_w.coords - rot * centroid;
        *pose = Iso3::from_parts(Translation3::from(t), rot);
    }
}

fn axis_and_range_errors(hinge_restarts: bool) -> (f64, f64, usize) {
    let (obs, truth) = flyby();
    let (mut merged, chain) = common::oracle(&obs, &truth, 3);
    let c = truth
        .parts
        .iter()
        .position(|p| p.name == "arm_link_3")
        .expect("the nominal arm has arm_link_3");
    necker_twin(&mut merged, &obs, c);
    let input = asfm_articulate::Input {
        observations: &obs,
        merged: &merged,
        chain: &chain,
        pose_draws: &[],
    };
    let params = Params {
        hinge_restarts,
        ..Params::default()
    };
    let (model, report) =
        run_with_report(&input, &params, &asfm_types::NoProgress).expect("articulate runs");
    let errs = common::joint_errors(&model, &truth);
    let tj = truth.parts[c].joint.expect("arm_link_3 has a joint");
    let e = errs
        .iter()
        .find(|e| e.truth_joint == tj)
        .expect("arm_link_3's joint is in the model");
    let won = report.restarts.iter().filter(|r| r.hinge_start_won).count();
    println!(
        "hinge restarts {hinge_restarts}: axis error {:.3}°, range error {:.3}°, restarts {:?}",
        e.axis_rad.to_degrees(),
        e.range.to_degrees(),
        report.restarts
    );
    (e.axis_rad.to_degrees(), e.range.to_degrees(), won)
}

#[test]
fn the_hinge_restart_recovers_a_joint_whose_child_has_the_twin_motion() {
    let (axis_deg, range_deg, won) = axis_and_range_errors(true);
    // The bounds on Eâ and Eφrange (2° each); measured 0.7° and 0.2°.
    assert!(won >= 1, "no hinge start won");
    assert!(axis_deg < 2.0, "axis error {axis_deg}°");
    assert!(range_deg < 2.0, "range error {range_deg}°");
}

#[test]
fn without_the_restart_the_twin_motion_ruins_the_joint() {
    // The control: the scene is hard for the pairwise start, so the test above measures the
    // restart and not an easy case.
    let (axis_deg, range_deg, won) = axis_and_range_errors(false);
    assert_eq!(won, 0);
    assert!(
        axis_deg > 5.0 || range_deg > 10.0,
        "axis {axis_deg}°, range {range_deg}°"
    );
}
