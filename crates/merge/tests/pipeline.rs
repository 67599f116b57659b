//! End to end on simulated scenes through the real stages: sim -> rayspace -> segment ->
//! rigid -> merge -> chain, checked against the truth (issue 7 "Must show"). They take minutes
//! in a debug build, so they are ignored by default; run them with
//! `cargo test --release -p asfm-merge --test pipeline -- --ignored --nocapture`.
#![cfg(feature = "rigid")]

mod common;

use asfm_types::{Artifact, MergeDecision, NoProgress};
use common::*;

struct Outcome {
    segments: usize,
    purity_mis: f64,
    components: usize,
    misclassification: f64,
    tree: Vec<String>,
    trials: usize,
    merges: usize,
}

fn pipeline(
    route: asfm_sim::Route,
    k: usize,
    joint_1_fixed: bool,
) -> (Outcome, asfm_types::GroundTruth) {
    let sim = asfm_sim::Params {
        route,
        ..asfm_sim::Params::default()
    };
    pipeline_with(sim, k, joint_1_fixed, &asfm_merge::Params::default())
}

fn pipeline_with(
    mut sim: asfm_sim::Params,
    k: usize,
    joint_1_fixed: bool,
    merge_params: &asfm_merge::Params,
) -> (Outcome, asfm_types::GroundTruth) {
    let route = sim.route;
    let clock = std::time::Instant::now();
    if joint_1_fixed {
        sim.satellite.joints[0].start_rad = 0.6;
        sim.satellite.joints[0].end_rad = 0.6;
    }
    let (obs, truth) = scene(&sim);
    let rs = asfm_rayspace::run(
        &asfm_rayspace::Input {
            observations: &obs,
            noise_px: Some(0.5),
        },
        &asfm_rayspace::Params::default(),
        &NoProgress,
    )
    .expect("rayspace");
    let seg = asfm_segment::run(
        &asfm_segment::Input {
            observations: &obs,
            rayspace: Some(&rs),
        },
        &asfm_segment::Params {
            k: asfm_segment::SegmentCount::Fixed(k),
            ..asfm_segment::Params::default()
        },
        &NoProgress,
    )
    .expect("segment");
    let major = majority_parts(&seg, &truth);
    let sizes = seg.sizes();
    for s in 0..seg.segments {
        eprintln!(
            "  segment {s}: {} points, mostly {:?}",
            sizes[s],
            major[s].map(|p| truth.parts[p].name.clone())
        );
    }
    let rigid = asfm_rigid::run(
        &asfm_rigid::Input {
            observations: &obs,
            rayspace: &rs,
            segmentation: &seg,
        },
        &asfm_rigid::Params::default(),
        &NoProgress,
    )
    .expect("rigid");
    eprintln!("sim..rigid: {:.1} s", clock.elapsed().as_secs_f64());
    let merged = asfm_merge::run(
        &asfm_merge::Input {
            observations: &obs,
            rayspace: &rs,
            segmentation: &seg,
            rigid: &rigid,
        },
        merge_params,
        &NoProgress,
    )
    .expect("merge");
    eprintln!("merge done: {:.1} s", clock.elapsed().as_secs_f64());
    merged.validate().expect("valid merged artifact");
    let chain = asfm_chain::run(
        &asfm_chain::Input {
            observations: &obs,
            merged: &merged,
        },
        &asfm_chain::Params::default(),
        &NoProgress,
    )
    .expect("chain");
    let out = Outcome {
        segments: seg.segments,
        purity_mis: misclassification(&seg, &truth),
        components: merged.segmentation.segments,
        misclassification: misclassification(&merged.segmentation, &truth),
        tree: tree_differences(&chain, &merged.segmentation, &truth),
        trials: merged.log.len(),
        merges: merged
            .log
            .iter()
            .filter(|t| t.decision == MergeDecision::Merged)
            .count(),
    };
    eprintln!(
        "{route:?} k={k} joint_1_fixed={joint_1_fixed}: {} segments (impurity {:.4}) -> {} components \
         ({} trials, {} merges), misclassification {:.4}, tree differences {:?}",
        out.segments,
        out.purity_mis,
        out.components,
        out.trials,
        out.merges,
        out.misclassification,
        out.tree
    );
    for line in merged.summary() {
        eprintln!("{line}");
    }
    (out, truth)
}

fn check(route: asfm_sim::Route, k: usize) {
    let (out, truth) = pipeline(route, k, false);
    assert_eq!(out.components, truth.parts.len(), "{route:?}: parts found");
    assert!(
        out.misclassification <= 0.03,
        "{route:?}: misclassification {}",
        out.misclassification
    );
    assert!(
        out.tree.is_empty(),
        "{route:?}: tree differs: {:?}",
        out.tree
    );
}

#[test]
#[ignore = "minutes in a debug build; run with --release -- --ignored"]
fn default_nmc_k22_finds_the_six_parts_and_the_true_tree() {
    check(asfm_sim::Route::Nmc, 22);
}

#[test]
#[ignore = "minutes in a debug build; run with --release -- --ignored"]
fn default_flyby_k10_finds_the_six_parts_and_the_true_tree() {
    check(asfm_sim::Route::Flyby, 10);
}

#[test]
#[ignore = "minutes in a debug build; run with --release -- --ignored"]
fn with_the_real_optimizer_a_fixed_panel_merges_into_the_main_body() {
    let (out, truth) = pipeline(asfm_sim::Route::Nmc, 22, true);
    assert_eq!(truth.parts.len(), 5);
    assert_eq!(out.components, 5, "parts found with panel 1 fixed");
    assert!(
        out.misclassification <= 0.03,
        "misclassification {}",
        out.misclassification
    );
}

#[test]
#[ignore = "minutes in a debug build; run with --release -- --ignored"]
fn small_nmc_k22_with_light_per_side_trials_finds_the_six_parts_and_the_true_tree() {
    let sim = asfm_sim::Params {
        frames: 50,
        points: 1000,
        ..asfm_sim::Params::default()
    };
    let params = asfm_merge::Params {
        trial_rigid: asfm_rigid::Params {
            init_seeds: 200,
            max_rounds: 3,
            ..asfm_rigid::Params::default()
        },
        merge_cost: asfm_merge::MergeCost::PerSide,
        ..asfm_merge::Params::default()
    };
    let (out, truth) = pipeline_with(sim, 22, false, &params);
    assert_eq!(out.components, truth.parts.len(), "parts found");
    assert!(
        out.misclassification <= 0.03,
        "misclassification {}",
        out.misclassification
    );
    assert!(out.tree.is_empty(), "tree differs: {:?}", out.tree);
}
