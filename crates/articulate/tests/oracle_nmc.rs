//! The default NMC scene with oracle inputs (true parts, rigid motions with small errors):
//! the accuracy bounds, IJA against the pairwise fits, and the merge of a still joint.
mod common;

use asfm_articulate::{EdgeDecision, Input, Params, run_with_report};
use asfm_types::{Artifact, JointKind, NoProgress};

#[test]
fn default_nmc_scene_meets_the_axis_location_and_range_bounds() {
    let (obs, truth) = common::scene(&asfm_sim::Params::default());
    let (merged, chain) = common::oracle(&obs, &truth, 11);
    let input = Input {
        observations: &obs,
        merged: &merged,
        chain: &chain,
        pose_draws: &[],
    };
    let (model, report) = run_with_report(&input, &Params::default(), &NoProgress).unwrap();
    model.validate().unwrap();
    assert_eq!(model.w_from_part.len(), obs.frames());
    let moving = truth.moving_joints().len();
    assert_eq!(
        model.joints.len(),
        moving,
        "one joint per moving true joint"
    );
    let errs = common::joint_errors(&model, &truth);
    assert_eq!(errs.len(), moving);
    for (j, e) in model.joints.iter().zip(&errs) {
        assert_eq!(j.kind, JointKind::Revolute);
        assert!(
            e.axis_rad.to_degrees() <= 0.5,
            "joint {}: axis error {:.4}° > 0.5°",
            e.truth_joint + 1,
            e.axis_rad.to_degrees()
        );
        assert!(
            e.location <= 0.05,
            "joint {}: location error {:.4} > 0.05 units",
            e.truth_joint + 1,
            e.location
        );
        assert!(
            e.range.to_degrees() <= 1.0,
            "joint {}: range error {:.4}° > 1°",
            e.truth_joint + 1,
            e.range.to_degrees()
        );
        assert!(j.axis_std_rad.is_some_and(|s| s > 0.0 && s < 0.01));
        assert!(j.location_std.is_some_and(|s| s > 0.0 && s < 0.05));
    }
    assert!(
        model.reprojection_rms_px < report.pairwise_reprojection_rms_px,
        "IJA {:.4} px did not improve on the pairwise model {:.4} px",
        model.reprojection_rms_px,
        report.pairwise_reprojection_rms_px
    );
    // σ = 0.5 px per coordinate: the per-sighting RMS of a converged model is about 0.5 √2.
    assert!(
        (model.reprojection_rms_px - 0.5 * 2f64.sqrt()).abs() < 0.05,
        "rms {}",
        model.reprojection_rms_px
    );
}

#[test]
fn a_still_joint_merges_its_child_into_its_parent() {
    // Split the main body's points into two components: the second is rigidly attached.
    let sim = asfm_sim::Params {
        frames: 30,
        points: 800,
        ..asfm_sim::Params::default()
    };
    let (obs, truth) = common::scene(&sim);
    let (mut merged, mut chain) = common::oracle(&obs, &truth, 3);
    let n = chain.components;
    let root = chain.root;
    let body_idx = merged
        .bodies
        .bodies
        .iter()
        .position(|b| b.segment == root)
        .unwrap();
    let mut split = merged.bodies.bodies[body_idx].clone();
    let half = split.points.len() / 2;
    {
        let b = &mut merged.bodies.bodies[body_idx];
        b.points.truncate(half);
        b.shape_in_body.truncate(half);
        b.inlier.truncate(half);
        b.point_rms_px.truncate(half);
    }
    split.segment = n;
    split.points.drain(..half);
    split.shape_in_body.drain(..half);
    split.inlier.drain(..half);
    split.point_rms_px.drain(..half);
    for &p in &split.points {
        merged.segmentation.labels[p] = Some(n);
    }
    merged.segmentation.segments = n + 1;
    merged.bodies.bodies.push(split);
    chain.components = n + 1;
    chain.parent.push(Some(root));
    chain.edges.insert(
        0,
        asfm_types::ChainEdge {
            parent: root,
            child: n,
            weight: 0.0,
        },
    );
    let input = Input {
        observations: &obs,
        merged: &merged,
        chain: &chain,
        pose_draws: &[],
    };
    let (model, report) = run_with_report(&input, &Params::default(), &NoProgress).unwrap();
    assert_eq!(
        report.edges[0].decision,
        EdgeDecision::Merged,
        "{:?}",
        report.edges[0]
    );
    assert!(report.edges[0].revolute_range_rad < Params::default().min_range_rad);
    assert_eq!(model.joints.len(), truth.moving_joints().len());
    assert!(report.part_components[0].contains(&n));
    let root_part = &model.parts[model.root];
    assert_eq!(
        root_part.points.len(),
        truth.point_part.iter().filter(|&&p| p == root).count()
    );
}
