//! The chain of the true parts of simulated scenes equals the truth's tree.

use asfm_types::{
    Artifact, GroundTruth, Merged, NoProgress, Observations, RigidBodies, RigidBody, Segmentation,
};

/// The merge artifact the truth would give: one component per true part, posed by the truth.
fn merged_from_truth(obs: &Observations, truth: &GroundTruth) -> Merged {
    let shape = truth.points_in_part.as_ref().unwrap();
    let poses = truth.w_from_part.as_ref().unwrap();
    let bodies = (0..truth.parts.len())
        .map(|part| {
            let points: Vec<usize> = (0..truth.points())
                .filter(|&p| truth.point_part[p] == part)
                .collect();
            let frames: Vec<usize> = (0..obs.frames())
                .filter(|&f| points.iter().any(|&p| obs.tracks.is_visible(f, p)))
                .collect();
            let n = points.len();
            RigidBody {
                segment: part,
                w_from_body: frames.iter().map(|&f| poses[f][part]).collect(),
                frames,
                shape_in_body: points.iter().map(|&p| shape[p]).collect(),
                points,
                inlier: vec![true; n],
                point_rms_px: vec![0.0; n],
                cost: 0.0,
                reprojection_rms_px: 0.0,
                smoothness_weight: 0.0,
                iterations: 0,
                rejected_sightings: Vec::new(),
                residual_count: 0,
            }
        })
        .collect();
    Merged {
        segmentation: Segmentation {
            labels: truth.point_part.iter().map(|&p| Some(p)).collect(),
            segments: truth.parts.len(),
            main_body: Some(truth.root_part),
            method: "truth".into(),
        },
        bodies: RigidBodies {
            bodies,
            failures: Vec::new(),
        },
        log: Vec::new(),
        reassigned: Vec::new(),
    }
}

fn check(route: asfm_sim::Route, seed: u64) {
    let sim = asfm_sim::Params {
        route,
        seed,
        frames: 50,
        points: 1200,
        ..asfm_sim::Params::default()
    };
    let out = asfm_sim::run(&asfm_sim::Input::default(), &sim, &NoProgress).unwrap();
    let (obs, truth) = (&out.observations, &out.truth);
    let merged = merged_from_truth(obs, truth);
    let chain = asfm_chain::run(
        &asfm_chain::Input {
            observations: obs,
            merged: &merged,
        },
        &asfm_chain::Params::default(),
        &NoProgress,
    )
    .unwrap();
    chain.validate().unwrap();
    let expected: Vec<Option<usize>> = truth.parts.iter().map(|p| p.parent).collect();
    assert_eq!(
        chain.parent, expected,
        "{route:?} seed {seed}: found parents vs true parents"
    );
    assert_eq!(chain.root, truth.root_part);
    assert_eq!(chain.edges.len(), truth.parts.len() - 1);
    assert!(chain.isolated.is_empty());
    // Every joint of the nominal satellite joins touching boxes: the weights are small.
    for e in &chain.edges {
        assert!(e.weight < 0.6, "{route:?} seed {seed}: edge {e:?} is long");
    }
}

#[test]
fn the_true_parts_of_the_nmc_scene_give_the_true_tree() {
    check(asfm_sim::Route::Nmc, 1);
    check(asfm_sim::Route::Nmc, 7);
}

#[test]
fn the_true_parts_of_the_flyby_scene_give_the_true_tree() {
    check(asfm_sim::Route::Flyby, 1);
    check(asfm_sim::Route::Flyby, 7);
}
