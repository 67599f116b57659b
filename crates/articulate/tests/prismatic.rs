//! Joint type selection: a panel made to slide is typed prismatic, the others revolute.
mod common;

use asfm_articulate::{EdgeDecision, Input, JointTypes, Params, run_with_report};
use asfm_types::geom::V3;
use asfm_types::{JointKind, NoProgress};

#[test]
fn a_sliding_part_is_typed_prismatic_and_the_nominal_joints_revolute() {
    let sim = asfm_sim::Params {
        frames: 60,
        points: 1200,
        ..asfm_sim::Params::default()
    };
    let (mut obs, mut truth) = common::scene(&sim);
    let panel = truth
        .parts
        .iter()
        .position(|p| p.name == "panel_1")
        .unwrap();
    common::make_prismatic(
        &mut obs,
        &mut truth,
        panel,
        V3::new(0.0, 1.0, 0.2),
        0.6,
        0.5,
    );
    let (merged, chain) = common::oracle(&obs, &truth, 5);
    let input = Input {
        observations: &obs,
        merged: &merged,
        chain: &chain,
        pose_draws: &[],
    };
    let params = Params {
        joint_types: JointTypes::Bic,
        ..Params::default()
    };
    let (model, report) = run_with_report(&input, &params, &NoProgress).unwrap();
    assert_eq!(model.joints.len(), truth.moving_joints().len());
    for j in &model.joints {
        let comp = model.parts[j.child].component;
        let want = if comp == panel {
            JointKind::Prismatic
        } else {
            JointKind::Revolute
        };
        assert_eq!(
            j.kind, want,
            "part {} ({}): {:?}",
            comp, truth.parts[comp].name, report.edges
        );
    }
    // The slide: axis direction and travel.
    let j = model
        .joints
        .iter()
        .find(|j| model.parts[j.child].component == panel)
        .unwrap();
    let a_true = V3::new(0.0, 1.0, 0.2).normalize();
    let pose = &model.w_from_part[0][j.parent];
    let a_w = pose.rotation * j.axis_in_parent;
    let err = a_w.dot(&a_true).abs().min(1.0).acos().to_degrees();
    assert!(err < 1.0, "slide axis off by {err:.3}°");
    assert!(
        (j.range - 1.2).abs() < 0.02,
        "travel {} units, want 1.2",
        j.range
    );
    // The seed's path (revolute only) keeps every edge revolute.
    let (model, report) = run_with_report(&input, &Params::default(), &NoProgress).unwrap();
    assert!(model.joints.iter().all(|j| j.kind == JointKind::Revolute));
    assert!(report.edges.iter().all(|e| e.bic.is_none()));
    assert!(
        report
            .edges
            .iter()
            .all(|e| !matches!(e.decision, EdgeDecision::Dropped(_)))
    );
}
