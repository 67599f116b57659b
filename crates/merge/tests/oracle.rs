//! Merge and chain on oracle inputs: the true parts over-segmented into spatial pieces, rigid
//! bodies from the true poses, and a rigid fitter on the true 3D points. These pin the
//! adjacency / nomination / decision logic independently of the rigid optimizer.

mod common;

use asfm_merge::{Params, run_with_fitter};
use asfm_types::{Artifact, MergeDecision, Merged, NoProgress, RaySpace};
use common::*;

fn empty_rayspace() -> RaySpace {
    RaySpace {
        points: Vec::new(),
        gamma_s_px: 0.0,
        noise_px: 0.5,
        refinement: None,
    }
}

fn merge_oracle(
    obs: &asfm_types::Observations,
    truth: &asfm_types::GroundTruth,
    pieces: usize,
) -> (asfm_types::Segmentation, Merged) {
    merge_oracle_with(obs, truth, pieces, &Params::default())
}

fn merge_oracle_with(
    obs: &asfm_types::Observations,
    truth: &asfm_types::GroundTruth,
    pieces: usize,
    params: &Params,
) -> (asfm_types::Segmentation, Merged) {
    let seg = oversegment(obs, truth, pieces);
    let rigid = oracle_bodies(obs, truth, &seg);
    let fitter = TruthFitter {
        obs,
        truth,
        floor: 1e-4,
    };
    let rs = empty_rayspace();
    let merged = run_with_fitter(
        &asfm_merge::Input {
            observations: obs,
            rayspace: &rs,
            segmentation: &seg,
            rigid: &rigid,
        },
        params,
        &fitter,
        &NoProgress,
    )
    .expect("merge runs");
    merged.validate().expect("valid artifact");
    (seg, merged)
}

fn chain_of(obs: &asfm_types::Observations, merged: &Merged) -> asfm_types::KinematicChain {
    asfm_chain::run(
        &asfm_chain::Input {
            observations: obs,
            merged,
        },
        &asfm_chain::Params::default(),
        &NoProgress,
    )
    .expect("chain runs")
}

fn check_recovers_the_nominal_satellite(route: asfm_sim::Route, pieces: usize) {
    let (obs, truth) = scene(&asfm_sim::Params {
        route,
        ..asfm_sim::Params::default()
    });
    let (seg, merged) = merge_oracle(&obs, &truth, pieces);
    let mis = misclassification(&merged.segmentation, &truth);
    let merges = merged
        .log
        .iter()
        .filter(|t| t.decision == MergeDecision::Merged)
        .count();
    eprintln!(
        "{route:?}: {} segments -> {} components ({} trials, {merges} merges), misclassification {mis:.4}",
        seg.segments,
        merged.segmentation.segments,
        merged.log.len()
    );
    assert_eq!(
        merged.segmentation.segments,
        truth.parts.len(),
        "{route:?}: components found vs true parts"
    );
    assert!(mis <= 0.03, "{route:?}: misclassification {mis}");
    let chain = chain_of(&obs, &merged);
    chain.validate().unwrap();
    let diffs = tree_differences(&chain, &merged.segmentation, &truth);
    assert!(diffs.is_empty(), "{route:?}: tree differs: {diffs:?}");
    assert_eq!(chain.root, merged.segmentation.main_body.unwrap());
    assert!(chain.isolated.is_empty());
}

#[test]
fn nmc_over_segmented_into_24_pieces_merges_back_to_the_six_parts() {
    check_recovers_the_nominal_satellite(asfm_sim::Route::Nmc, 4);
}

#[test]
fn flyby_over_segmented_into_12_pieces_merges_back_to_the_six_parts() {
    check_recovers_the_nominal_satellite(asfm_sim::Route::Flyby, 2);
}

#[test]
fn the_merge_log_explains_every_merge_and_no_pair_is_tried_twice() {
    let (obs, truth) = scene(&asfm_sim::Params {
        frames: 40,
        points: 800,
        ..asfm_sim::Params::default()
    });
    for cost in [
        asfm_merge::MergeCost::Normalized,
        asfm_merge::MergeCost::PerSide,
    ] {
        let params = Params {
            merge_cost: cost,
            ..Params::default()
        };
        let (seg, merged) = merge_oracle_with(&obs, &truth, 3, &params);
        check_merge_log(&seg, &merged, cost);
    }
}

fn check_merge_log(seg: &asfm_types::Segmentation, merged: &Merged, cost: asfm_merge::MergeCost) {
    let merges: Vec<_> = merged
        .log
        .iter()
        .filter(|t| t.decision == MergeDecision::Merged)
        .collect();
    // Every merge reduces the count by one.
    assert_eq!(seg.segments - merges.len(), merged.segmentation.segments);
    for t in &merged.log {
        match t.decision {
            MergeDecision::Merged | MergeDecision::Superseded => {
                assert!(t.cost_union < t.threshold, "{t:?}")
            }
            MergeDecision::Rejected => assert!(t.cost_union >= t.threshold, "{t:?}"),
            MergeDecision::Failed => {}
        }
        // γc = 2: the seed's threshold is γc × the mean of the two costs, the per-side
        // test's is γc itself (its cost is the larger of the two sides' ratios).
        let expected = match cost {
            asfm_merge::MergeCost::PerSide => 2.0,
            _ => 2.0 * 0.5 * (t.cost_a + t.cost_b),
        };
        assert!((t.threshold - expected).abs() < 1e-12, "{t:?}");
    }
    let mut keys: Vec<_> = merged
        .log
        .iter()
        .map(|t| (t.segments_a.clone(), t.segments_b.clone()))
        .collect();
    let n = keys.len();
    keys.sort();
    keys.dedup();
    assert_eq!(
        keys.len(),
        n,
        "a pair of unchanged components was tried twice"
    );
}

#[test]
fn the_result_does_not_depend_on_the_thread_count() {
    let (obs, truth) = scene(&asfm_sim::Params {
        frames: 30,
        points: 600,
        ..asfm_sim::Params::default()
    });
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| merge_oracle(&obs, &truth, 3).1);
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(|| merge_oracle(&obs, &truth, 3).1);
    assert_eq!(one, two);
}

#[test]
fn with_oracle_rigid_the_tree_is_right_for_20_scene_seeds() {
    let mut failures = Vec::new();
    for seed in 1..=20u64 {
        let route = if seed % 2 == 0 {
            asfm_sim::Route::Flyby
        } else {
            asfm_sim::Route::Nmc
        };
        let (obs, truth) = scene(&asfm_sim::Params {
            route,
            seed,
            frames: 40,
            points: 1000,
            ..asfm_sim::Params::default()
        });
        let (_, merged) = merge_oracle(&obs, &truth, 3);
        let chain = chain_of(&obs, &merged);
        let diffs = tree_differences(&chain, &merged.segmentation, &truth);
        if !diffs.is_empty() {
            failures.push((seed, diffs));
        }
    }
    assert!(failures.is_empty(), "seeds with a wrong tree: {failures:?}");
}

/// A panel held at a fixed angle is one rigid part with the main body; moving, it is its own.
fn panel_scene(moving: bool) -> (asfm_types::Observations, asfm_types::GroundTruth) {
    let mut params = asfm_sim::Params {
        frames: 50,
        points: 1200,
        ..asfm_sim::Params::default()
    };
    if !moving {
        let j = &mut params.satellite.joints[0];
        j.start_rad = 0.6;
        j.end_rad = 0.6;
    }
    scene(&params)
}

fn panel_1_components(merged: &Merged, truth: &asfm_types::GroundTruth) -> (usize, usize) {
    // The components holding panel_1's points and the main body's points.
    let seg = &merged.segmentation;
    let of = |component: usize| -> usize {
        let mut counts = vec![0usize; seg.segments];
        for (p, l) in seg.labels.iter().enumerate() {
            if let Some(s) = l
                && truth.point_component[p] == component
            {
                counts[*s] += 1;
            }
        }
        (0..seg.segments).max_by_key(|&s| counts[s]).unwrap()
    };
    (of(1), of(0))
}

#[test]
fn an_adjacent_panel_stays_apart_when_it_moves_and_merges_when_its_joint_is_fixed() {
    let (obs, truth) = panel_scene(true);
    let (_, merged) = merge_oracle(&obs, &truth, 3);
    let (panel, body) = panel_1_components(&merged, &truth);
    assert_ne!(panel, body, "a moving panel merged into the main body");
    assert_eq!(merged.segmentation.segments, 6);

    let (obs, truth) = panel_scene(false);
    assert_eq!(
        truth.parts.len(),
        5,
        "the fixed panel is part of the main body"
    );
    let (_, merged) = merge_oracle(&obs, &truth, 3);
    let (panel, body) = panel_1_components(&merged, &truth);
    assert_eq!(panel, body, "a fixed panel stayed apart from the main body");
    assert_eq!(merged.segmentation.segments, 5);
    assert_eq!(merged.segmentation.main_body, Some(body));
}

#[test]
fn the_per_side_test_also_merges_the_pieces_back_to_the_six_parts() {
    let (obs, truth) = scene(&asfm_sim::Params {
        route: asfm_sim::Route::Flyby,
        frames: 50,
        points: 1200,
        ..asfm_sim::Params::default()
    });
    let params = Params {
        merge_cost: asfm_merge::MergeCost::PerSide,
        ..Params::default()
    };
    let (_, merged) = merge_oracle_with(&obs, &truth, 3, &params);
    assert_eq!(merged.segmentation.segments, truth.parts.len());
    let mis = misclassification(&merged.segmentation, &truth);
    assert!(mis <= 0.03, "misclassification {mis}");
    let chain = chain_of(&obs, &merged);
    let diffs = tree_differences(&chain, &merged.segmentation, &truth);
    assert!(diffs.is_empty(), "tree differs: {diffs:?}");
}

/// A 50-frame, 1 200-point NMC scene, panel_1's part index, and `count` of its points seen
/// in at least 10 frames, every `step`-th one.
fn scene_with_panel_points(
    step: usize,
    count: usize,
) -> (
    asfm_types::Observations,
    asfm_types::GroundTruth,
    usize,
    Vec<usize>,
) {
    let (obs, truth) = scene(&asfm_sim::Params {
        frames: 50,
        points: 1200,
        ..asfm_sim::Params::default()
    });
    let panel = truth
        .parts
        .iter()
        .position(|p| p.name == "panel_1")
        .unwrap();
    let chosen: Vec<usize> = (0..obs.points())
        .filter(|&p| truth.point_part[p] == panel && obs.tracks.track_len(p) >= 10)
        .step_by(step)
        .take(count)
        .collect();
    assert_eq!(chosen.len(), count);
    (obs, truth, panel, chosen)
}

/// Merge over oracle bodies of `seg` with the truth fitter.
fn merge_segmentation(
    obs: &asfm_types::Observations,
    truth: &asfm_types::GroundTruth,
    seg: &asfm_types::Segmentation,
    params: &Params,
) -> Merged {
    let rigid = oracle_bodies(obs, truth, seg);
    let fitter = TruthFitter {
        obs,
        truth,
        floor: 1e-4,
    };
    let rs = empty_rayspace();
    let input = asfm_merge::Input {
        observations: obs,
        rayspace: &rs,
        segmentation: seg,
        rigid: &rigid,
    };
    let merged = run_with_fitter(&input, params, &fitter, &NoProgress).unwrap();
    merged.validate().unwrap();
    merged
}

/// The points a merge moved ended, all but at most one in ten, in the component whose
/// majority is their true part. The motion's moves are all right here; a point that fits
/// several components equally is placed by its neighbours, a decision under uncertainty (a
/// track seen twice has a poorly known depth).
fn assert_moves_go_home(merged: &Merged, truth: &asfm_types::GroundTruth) {
    let majority = majority_parts(&merged.segmentation, truth);
    let away: Vec<_> = merged
        .reassigned
        .iter()
        .filter(|r| {
            merged.segmentation.labels[r.point]
                .is_some_and(|c| majority[c] != Some(truth.point_part[r.point]))
        })
        .collect();
    assert!(
        away.len() * 10 <= merged.reassigned.len(),
        "{} of {} moves took a point away from its part: {away:?}",
        away.len(),
        merged.reassigned.len()
    );
}

#[test]
fn points_of_another_part_inside_a_segment_move_back_to_their_part() {
    let (obs, truth, panel, foreign) = scene_with_panel_points(7, 12);
    // Twelve panel_1 points labeled as the main body's first piece: a mixed segment.
    let mut seg = oversegment(&obs, &truth, 2);
    let main_piece = seg.main_body.unwrap();
    for &p in &foreign {
        seg.labels[p] = Some(main_piece);
    }
    let before = misclassification(&seg, &truth);
    let merged = merge_segmentation(&obs, &truth, &seg, &Params::default());
    let labels = &merged.segmentation.labels;
    let panel_component = majority_parts(&merged.segmentation, &truth)
        .iter()
        .position(|m| *m == Some(panel))
        .expect("a panel_1 component");
    for &p in &foreign {
        assert_eq!(labels[p], Some(panel_component), "point {p} stayed foreign");
        assert!(
            merged
                .reassigned
                .iter()
                .any(|r| r.point == p && r.to == panel_component),
            "point {p}: no reassignment logged"
        );
    }
    // Every other logged move (points that fit both motions, decided by their neighbours)
    // takes a point to the component of its true part, never away from it.
    assert_moves_go_home(&merged, &truth);
    let after = misclassification(&merged.segmentation, &truth);
    assert!(after < before, "misclassification {before} -> {after}");

    // Turned off, the mixed segment keeps them.
    let off = Params {
        reassign_rounds: 0,
        ..Params::default()
    };
    let kept = merge_segmentation(&obs, &truth, &seg, &off);
    assert!(kept.reassigned.is_empty());
    assert!(
        foreign
            .iter()
            .all(|&p| kept.segmentation.labels[p] != Some(panel_component))
    );
}

#[test]
fn a_component_no_point_needs_is_dissolved_into_its_part() {
    let (obs, truth, panel, patch) = scene_with_panel_points(5, 10);
    // A patch of ten panel_1 points as a segment of its own, and no merge trials at all (the
    // touching gate closed): only the reassignment can put the patch back.
    let mut seg = oversegment(&obs, &truth, 1);
    for &p in &patch {
        seg.labels[p] = Some(seg.segments);
    }
    seg.segments += 1;
    let params = Params {
        max_gap_spacings: 1e-9,
        ..Params::default()
    };
    let merged = merge_segmentation(&obs, &truth, &seg, &params);
    assert!(merged.log.is_empty(), "no pair should have been tried");
    assert_eq!(merged.segmentation.segments, truth.parts.len());
    let panel_component = merged.segmentation.labels[(0..obs.points())
        .find(|&p| truth.point_part[p] == panel && !patch.contains(&p) && seg.labels[p].is_some())
        .unwrap()];
    for &p in &patch {
        assert_eq!(merged.segmentation.labels[p], panel_component, "point {p}");
    }
    assert!(merged.reassigned.len() >= patch.len());
    assert_moves_go_home(&merged, &truth);
    // At most one point in a thousand wrong: one at the panel's hinge that both motions fit
    // (0.49 px under the bus, 0.36 px under the panel) goes with the panel's neighbours.
    let after = misclassification(&merged.segmentation, &truth);
    assert!(after < 1e-3, "misclassification {after}");

    let off = Params {
        reassign_rounds: 0,
        ..params
    };
    let kept = merge_segmentation(&obs, &truth, &seg, &off);
    assert_eq!(kept.segmentation.segments, truth.parts.len() + 1);
}
