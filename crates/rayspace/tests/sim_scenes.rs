//! The rayspace stage on simulated scenes, checked against the truth.
//!
//! Tolerances: the σ = 0 bounds come from the issue (≤ 1e-6 units; precision and recall
//! ≥ 0.99 once γs and σ are set for noise-free data); the default-σ bounds are the issue's
//! 0.01 units for the main body and its 0.99 for the classification, which stage version 4
//! reaches on sim seed 1 (NMC 0.993 / 0.996, fly-by 0.994 / 1.000; seeds 1-5 give NMC
//! 0.991-1.000 / 0.996-1.000 and fly-by 0.984-1.000 / 0.988-1.000, see
//! docs/method/rayspace.md).

use asfm_rayspace::{Input, Params, RaySpaceMetrics, run, stage_metrics};
use asfm_sim::Route;
use asfm_types::{Artifact, NoProgress, RaySpace};

fn scene(route: Route, noise_px: f64) -> asfm_sim::Output {
    let sim = asfm_sim::Params {
        route,
        noise_px,
        ..asfm_sim::Params::default()
    };
    asfm_sim::run(&asfm_sim::Input::default(), &sim, &NoProgress).expect("sim runs")
}

fn rayspace(scene: &asfm_sim::Output, params: &Params) -> (RaySpace, RaySpaceMetrics) {
    let rs = run(
        &Input {
            observations: &scene.observations,
            noise_px: Some(0.5),
        },
        params,
        &NoProgress,
    )
    .expect("rayspace runs");
    rs.validate().expect("a valid artifact");
    let m = stage_metrics(&rs, &scene.truth);
    (rs, m)
}

/// Params for noise-free tracks: γs and σ at 10⁻³ px.
fn noise_free() -> Params {
    Params {
        gamma_s_px: asfm_types::PxLevel::Px(1e-3),
        noise_px: asfm_types::PxLevel::Px(1e-3),
        ..Params::default()
    }
}

#[test]
fn nmc_noise_free_main_body_is_exact_and_classified() {
    let s = scene(Route::Nmc, 0.0);
    let (_, m) = rayspace(&s, &Params::default());
    let err = m.static_point_error_median.unwrap();
    assert!(err <= 1e-6, "median main-body error {err} units at σ = 0");
    let (_, m) = rayspace(&s, &noise_free());
    let (p, r) = (
        m.stationary_precision.unwrap(),
        m.stationary_recall.unwrap(),
    );
    assert!(
        p >= 0.99 && r >= 0.99,
        "NMC σ = 0: precision {p}, recall {r}"
    );
    assert!(m.static_point_error_median.unwrap() <= 1e-6);
}

#[test]
fn flyby_noise_free_is_classified() {
    let s = scene(Route::Flyby, 0.0);
    let (_, m) = rayspace(&s, &noise_free());
    let (p, r) = (
        m.stationary_precision.unwrap(),
        m.stationary_recall.unwrap(),
    );
    assert!(
        p >= 0.99 && r >= 0.99,
        "fly-by σ = 0: precision {p}, recall {r}"
    );
}

#[test]
fn nmc_default_noise_main_body_within_a_hundredth() {
    let s = scene(Route::Nmc, 0.5);
    let (rs, m) = rayspace(&s, &Params::default());
    let err = m.static_point_error_median.unwrap();
    assert!(
        err <= 0.01,
        "median main-body error {err} units at σ = 0.5 px"
    );
    let (p, r) = (
        m.stationary_precision.unwrap(),
        m.stationary_recall.unwrap(),
    );
    assert!(r >= 0.99, "NMC σ = 0.5: recall {r}");
    assert!(p >= 0.99, "NMC σ = 0.5: precision {p}");
    // Stationary points: every estimate is the static position.
    for pr in rs.points.iter().filter(|p| p.stationary) {
        let s0 = pr.static_position.unwrap();
        assert!(pr.estimates.iter().all(|e| e.p_in_w == s0));
    }
}

#[test]
fn flyby_default_noise_recall_and_precision() {
    let s = scene(Route::Flyby, 0.5);
    let (_, m) = rayspace(&s, &Params::default());
    let (p, r) = (
        m.stationary_precision.unwrap(),
        m.stationary_recall.unwrap(),
    );
    assert!(r >= 0.99, "fly-by σ = 0.5: recall {r}");
    assert!(p >= 0.99, "fly-by σ = 0.5: precision {p}");
    assert!(m.static_point_error_median.unwrap() <= 0.01);
}

#[test]
fn the_patch_test_removes_moving_points_that_mimic_fixed_ones() {
    // Without it (stage version 2) the NMC's precision was 0.938 at recall 0.993: arm-base
    // points whose tracks each fit a fixed point. Jointly with their 3D neighbours they show
    // the arm's motion; the main body's points do not.
    // Both without the neighbourhood test (stage version 4), which would otherwise take in
    // part of what the patch test finds (precision 0.950 with it alone, 0.993 with both).
    let s = scene(Route::Nmc, 0.5);
    let with_params = Params {
        neighbourhood_test: false,
        ..Params::default()
    };
    let (_, with) = rayspace(&s, &with_params);
    let without_params = Params {
        patch_test: false,
        ..with_params.clone()
    };
    let (_, without) = rayspace(&s, &without_params);
    let gain = with.stationary_precision.unwrap() - without.stationary_precision.unwrap();
    assert!(gain >= 0.02, "precision gain {gain}");
    let loss = without.stationary_recall.unwrap() - with.stationary_recall.unwrap();
    assert!(loss <= 0.005, "recall loss {loss}");
}

#[test]
fn the_neighbourhood_test_finds_hinge_and_arm_base_points_and_returns_main_body_ones() {
    // NMC: the panel points next to a hinge axis and the arm-base points that pass every test
    // of their own lie among moving points (v3 precision 0.983 on seed 1). Fly-by: main-body
    // points seen over all 100 frames that the patch test or its follow-ups turned moving lie
    // among fixed points (v3 recall 0.988).
    let without_params = Params {
        neighbourhood_test: false,
        ..Params::default()
    };
    let s = scene(Route::Nmc, 0.5);
    let (_, with) = rayspace(&s, &Params::default());
    let (_, without) = rayspace(&s, &without_params);
    let gain = with.stationary_precision.unwrap() - without.stationary_precision.unwrap();
    assert!(gain >= 0.005, "NMC precision gain {gain}");
    assert!(
        with.stationary_recall.unwrap() >= without.stationary_recall.unwrap(),
        "NMC recall {:?} vs {:?} without",
        with.stationary_recall,
        without.stationary_recall
    );
    let s = scene(Route::Flyby, 0.5);
    let (_, with) = rayspace(&s, &Params::default());
    let (_, without) = rayspace(&s, &without_params);
    let gain = with.stationary_recall.unwrap() - without.stationary_recall.unwrap();
    assert!(gain >= 0.005, "fly-by recall gain {gain}");
    assert!(
        with.stationary_precision.unwrap() >= without.stationary_precision.unwrap(),
        "fly-by precision {:?} vs {:?} without",
        with.stationary_precision,
        without.stationary_precision
    );
}

#[test]
fn verdicts_name_exactly_the_stationary_points() {
    let sim = asfm_sim::Params {
        points: 600,
        frames: 40,
        ..asfm_sim::Params::default()
    };
    let s = asfm_sim::run(&asfm_sim::Input::default(), &sim, &NoProgress).unwrap();
    let input = Input {
        observations: &s.observations,
        noise_px: Some(0.5),
    };
    let rs = run(&input, &Params::default(), &NoProgress).unwrap();
    let verdicts = asfm_rayspace::verdicts(&input, &Params::default()).unwrap();
    assert_eq!(verdicts.len(), rs.points.len());
    for (p, (v, r)) in verdicts.iter().zip(&rs.points).enumerate() {
        assert_eq!(
            *v == asfm_rayspace::Verdict::Stationary,
            r.stationary,
            "point {p}: {v:?}"
        );
        assert_eq!(
            *v == asfm_rayspace::Verdict::TooFewSightings,
            r.status == asfm_types::RayStatus::TooFewSightings,
            "point {p}: {v:?}"
        );
    }
}

#[test]
fn the_seed_literal_epipolar_test_cannot_separate_at_default_noise() {
    // Seed 001: "in the presence of noise, a simple threshold may not be capable of segmenting
    // points that are stationary". Pinned so that a change of the score shows up here.
    let s = scene(Route::Nmc, 0.5);
    let params = Params {
        stationary_test: asfm_rayspace::StationaryTest::Epipolar,
        patch_test: false,
        neighbour_check: false,
        neighbourhood_test: false,
        ..Params::default()
    };
    let (_, m) = rayspace(&s, &params);
    let (p, r) = (
        m.stationary_precision.unwrap(),
        m.stationary_recall.unwrap(),
    );
    assert!(r >= 0.99, "recall {r}");
    assert!(
        p < 0.6,
        "the epipolar score alone separated well: precision {p}"
    );
}

#[test]
fn moving_points_are_better_on_the_nmc_than_on_the_flyby() {
    // The seed's warning: ray-space paths are poor when the camera turns less than the parts.
    // The NMC camera turns 360°, the fly-by's line of sight 126°; the panels turn 144°.
    let nmc = rayspace(&scene(Route::Nmc, 0.5), &Params::default()).1;
    let fly = rayspace(&scene(Route::Flyby, 0.5), &Params::default()).1;
    let (en, ef) = (
        nmc.moving_point_error_median.unwrap(),
        fly.moving_point_error_median.unwrap(),
    );
    assert!(en < 0.1, "NMC moving-point median error {en} units");
    assert!(ef > 2.0 * en, "fly-by {ef} vs NMC {en}");
    for part in ["panel_1", "panel_2", "arm_link_1", "arm_link_3"] {
        let n = nmc.moving_point_error_median_by_part[part].unwrap();
        let f = fly.moving_point_error_median_by_part[part].unwrap();
        assert!(n < f, "{part}: NMC {n} vs fly-by {f}");
    }
}

#[test]
fn output_is_identical_for_any_thread_count() {
    let sim = asfm_sim::Params {
        points: 400,
        frames: 40,
        ..asfm_sim::Params::default()
    };
    let s = asfm_sim::run(&asfm_sim::Input::default(), &sim, &NoProgress).unwrap();
    let input = Input {
        observations: &s.observations,
        noise_px: Some(0.5),
    };
    let in_pool = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run(&input, &Params::default(), &NoProgress).unwrap())
    };
    assert_eq!(in_pool(1), in_pool(3));
}

#[test]
fn stage_metrics_count_and_measure_what_they_say() {
    use asfm_types::geom::V3;
    use asfm_types::{PointRays, RayStatus, Sighting3};
    let sim = asfm_sim::Params {
        points: 300,
        frames: 12,
        ..asfm_sim::Params::default()
    };
    let s = asfm_sim::run(&asfm_sim::Input::default(), &sim, &NoProgress).unwrap();
    let truth = &s.truth;
    let tracks = &s.observations.tracks;
    // Flag every point seen twice; root points placed exactly, moving ones 0.25 units off.
    let offset = V3::new(0.0, 0.15, 0.2);
    let points: Vec<PointRays> = (0..tracks.points())
        .map(|p| {
            let track = tracks.track(p);
            let on_root = truth.point_part[p] == truth.root_part;
            let estimates = track
                .iter()
                .map(|&(frame, _)| Sighting3 {
                    frame,
                    p_in_w: truth.point_in_w(frame, p).unwrap()
                        + if on_root { V3::zeros() } else { offset },
                })
                .collect();
            PointRays {
                status: if track.len() >= 2 {
                    RayStatus::Ok
                } else {
                    RayStatus::TooFewSightings
                },
                epipolar_score_px: None,
                stationary: track.len() >= 2,
                static_position: truth.point_in_w(0, p),
                estimates,
                behind_camera: false,
            }
        })
        .collect();
    let rs = RaySpace {
        points,
        gamma_s_px: 1.0,
        noise_px: 0.5,
        refinement: None,
    };
    let seen: Vec<usize> = (0..tracks.points())
        .filter(|&p| tracks.track_len(p) >= 2)
        .collect();
    let root = seen
        .iter()
        .filter(|&&p| truth.point_part[p] == truth.root_part)
        .count();
    let m = stage_metrics(&rs, truth);
    assert_eq!(m.flagged_stationary, seen.len());
    assert_eq!(m.root_points, root);
    assert_eq!(m.stationary_recall, Some(1.0));
    let expected_precision = root as f64 / seen.len() as f64;
    assert!((m.stationary_precision.unwrap() - expected_precision).abs() < 1e-15);
    assert!(m.static_point_error_median.unwrap() < 1e-12);
    assert!((m.moving_point_error_median.unwrap() - 0.25).abs() < 1e-12);
    for (part, v) in &m.moving_point_error_median_by_part {
        if let Some(v) = v {
            assert!((v - 0.25).abs() < 1e-12, "{part}: {v}");
        }
    }
    assert!(
        m.keyed()
            .iter()
            .any(|(k, v)| k == "rayspace.stationary_recall" && *v == Some(1.0))
    );
}
