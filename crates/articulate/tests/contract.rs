//! The stage contract: errors on bad input, and the same output for any thread count.
mod common;

use asfm_articulate::{Error, Input, Params, run};
use asfm_types::NoProgress;

fn small() -> (asfm_types::Observations, asfm_types::GroundTruth) {
    common::scene(&asfm_sim::Params {
        frames: 20,
        points: 600,
        ..asfm_sim::Params::default()
    })
}

#[test]
fn output_is_identical_on_one_and_two_threads() {
    let (obs, truth) = small();
    let (merged, chain) = common::oracle(&obs, &truth, 1);
    let input = Input {
        observations: &obs,
        merged: &merged,
        chain: &chain,
        pose_draws: &[],
    };
    let go = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run(&input, &Params::default(), &NoProgress).unwrap())
    };
    assert_eq!(go(1), go(2));
}

#[test]
fn missing_cameras_and_a_missing_root_body_are_bad_input() {
    let (mut obs, truth) = small();
    let (mut merged, chain) = common::oracle(&obs, &truth, 1);
    let cams = obs.cameras.take();
    let err = run(
        &Input {
            observations: &obs,
            merged: &merged,
            chain: &chain,
            pose_draws: &[],
        },
        &Params::default(),
        &NoProgress,
    )
    .unwrap_err();
    assert!(
        matches!(&err, Error::BadInput { field, .. } if field == "observations.cameras"),
        "{err}"
    );
    obs.cameras = cams;
    merged.bodies.bodies.retain(|b| b.segment != chain.root);
    let err = run(
        &Input {
            observations: &obs,
            merged: &merged,
            chain: &chain,
            pose_draws: &[],
        },
        &Params::default(),
        &NoProgress,
    )
    .unwrap_err();
    assert!(matches!(err, Error::BadInput { .. }), "{err}");
}

#[test]
fn a_body_naming_a_frame_beyond_the_tracks_is_bad_input() {
    let (obs, truth) = small();
    let (mut merged, chain) = common::oracle(&obs, &truth, 1);
    let b = &mut merged.bodies.bodies[1];
    b.frames.push(obs.frames() + 5);
    b.w_from_body.push(asfm_types::geom::Iso3::identity());
    let err = run(
        &Input {
            observations: &obs,
            merged: &merged,
            chain: &chain,
            pose_draws: &[],
        },
        &Params::default(),
        &NoProgress,
    )
    .unwrap_err();
    assert!(matches!(err, Error::BadInput { .. }), "{err}");
}

#[test]
fn an_unfittable_child_is_left_out_and_its_children_hang_from_its_parent() {
    let (obs, truth) = small();
    let (mut merged, chain) = common::oracle(&obs, &truth, 1);
    // arm link 1 (the parent of link 3) loses its body.
    let link1 = truth
        .parts
        .iter()
        .position(|p| p.name == "arm_link_1")
        .unwrap();
    merged.bodies.bodies.retain(|b| b.segment != link1);
    let (model, report) = asfm_articulate::run_with_report(
        &Input {
            observations: &obs,
            merged: &merged,
            chain: &chain,
            pose_draws: &[],
        },
        &Params::default(),
        &NoProgress,
    )
    .unwrap();
    assert!(report.edges.iter().any(|e| e.child_component == link1
        && matches!(e.decision, asfm_articulate::EdgeDecision::Dropped(_))));
    assert_eq!(model.joints.len(), truth.moving_joints().len() - 1);
    assert!(model.parts.iter().all(|p| p.component != link1));
}
