//! The default seed-001 scenes: purity and main-body precision/recall against the truth.
mod common;
use asfm_segment::{Input, Params, SegmentCount, run};
use common::*;

/// Points seen in fewer frames than this are not scored (nobody can segment them).
const MIN_SEEN: usize = 5;

fn check(route: asfm_sim::Route, k: usize) {
    let sim = asfm_sim::Params {
        route,
        ..asfm_sim::Params::default()
    };
    let scene = sim_scene(&sim);
    let obs = &scene.observations;
    let seen = track_lengths(obs);
    let params = Params {
        k: SegmentCount::Fixed(k),
        ..Params::default()
    };
    // The stage alone: per-sighting 3D estimates = truth + 0.02 units of noise (1 px at range 30
    // is 0.017 units), stationary = main body.
    let truth_rs = truth_rayspace(obs, &scene.truth, 0.02, 7);
    let seg = run(
        &Input {
            observations: obs,
            rayspace: Some(&truth_rs),
        },
        &params,
        &asfm_types::NoProgress,
    )
    .expect("segment runs");
    asfm_types::Artifact::validate(&seg).expect("valid segmentation");
    let s = scores(
        &seg,
        &scene.truth.point_part,
        scene.truth.root_part,
        &seen,
        MIN_SEEN,
    );
    println!("{route:?} truth rayspace: {s:?}");
    assert!(
        s.purity >= 0.97,
        "{route:?}: purity {:.4} < 0.97 ({s:?})",
        s.purity
    );
    assert!(
        s.main_precision >= 0.99 && s.main_recall >= 0.99,
        "{route:?}: main body {s:?}"
    );
    // The refinement may empty a segment (its points all go to better ones), never add one.
    assert!(
        seg.segments <= k && seg.segments + 2 >= k,
        "{route:?}: {} segments for k = {k}",
        seg.segments
    );

    // The whole chain with the real rayspace stage and the refinement (step 5). Measured at
    // the default seeds (rayspace at HEAD, 14 Dec 00:00 UTC): NMC purity 0.9835, main body
    // 0.9935 / 0.9978; fly-by 0.9941, 0.9940 / 1.0000. Before the refinement the NMC purity
    // was 0.957 here. The main body's precision is bounded by the rayspace's stationary
    // flags (points the identity explains as well as their own part stay).
    let rs = rayspace(obs);
    let seg = run(
        &Input {
            observations: obs,
            rayspace: Some(&rs),
        },
        &params,
        &asfm_types::NoProgress,
    )
    .expect("segment runs");
    let s = scores(
        &seg,
        &scene.truth.point_part,
        scene.truth.root_part,
        &seen,
        MIN_SEEN,
    );
    println!("{route:?} asfm_rayspace: {s:?}");
    assert!(
        s.purity >= 0.98,
        "{route:?} with asfm_rayspace: purity {:.4} < 0.98 ({s:?})",
        s.purity
    );
    assert!(
        s.main_precision >= 0.99 && s.main_recall >= 0.99,
        "{route:?} with asfm_rayspace: main body {s:?}"
    );
}

#[test]
fn default_nmc_scene_is_segmented_with_purity_above_097() {
    check(asfm_sim::Route::Nmc, 22);
}

#[test]
fn default_flyby_scene_is_segmented_with_purity_above_097() {
    check(asfm_sim::Route::Flyby, 10);
}

#[test]
fn same_labels_on_one_and_two_threads() {
    let sim = asfm_sim::Params {
        points: 800,
        ..asfm_sim::Params::default()
    };
    let scene = sim_scene(&sim);
    let obs = &scene.observations;
    let rs = truth_rayspace(obs, &scene.truth, 0.02, 3);
    let run_on = |threads: usize, params: &Params| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                run(
                    &Input {
                        observations: obs,
                        rayspace: Some(&rs),
                    },
                    params,
                    &asfm_types::NoProgress,
                )
                .unwrap()
            })
    };
    for params in [
        Params {
            dense_eigen_max: 50,
            ..Params::default()
        }, // the iterative eigensolver
        Params {
            method: asfm_segment::Method::RecursiveNcut,
            k: SegmentCount::Fixed(8),
            ..Params::default()
        },
        Params {
            affinity: asfm_segment::AffinityKind::RangeVelocity,
            ..Params::default()
        },
    ] {
        let one = run_on(1, &params);
        let two = run_on(2, &params);
        assert_eq!(
            one, two,
            "labels differ between 1 and 2 threads for {params:?}"
        );
        assert!(one.segments > 1);
    }
}

#[test]
fn recursive_cuts_and_auto_k_segment_the_nmc_scene() {
    let sim = asfm_sim::Params {
        points: 1000,
        ..asfm_sim::Params::default()
    };
    let scene = sim_scene(&sim);
    let obs = &scene.observations;
    let seen = track_lengths(obs);
    let rs = truth_rayspace(obs, &scene.truth, 0.02, 3);
    for params in [
        Params {
            method: asfm_segment::Method::RecursiveNcut,
            ..Params::default()
        },
        Params {
            k: SegmentCount::AUTO,
            ..Params::default()
        },
    ] {
        let seg = run(
            &Input {
                observations: obs,
                rayspace: Some(&rs),
            },
            &params,
            &asfm_types::NoProgress,
        )
        .unwrap();
        let s = scores(
            &seg,
            &scene.truth.point_part,
            scene.truth.root_part,
            &seen,
            MIN_SEEN,
        );
        println!("{}: {} segments, {s:?}", seg.method, seg.segments);
        assert!(s.purity >= 0.9, "{}: {s:?}", seg.method);
        // 5 moving parts + the main body at least.
        assert!(
            seg.segments >= 6,
            "{}: {} segments",
            seg.method,
            seg.segments
        );
    }
}
