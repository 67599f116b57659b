//! The screen against the simulation's truth: σ̂, the gross outliers, the given-σ path, the
//! errors, and determinism.

use asfm_screen::{Error, Input, Params, run};
use asfm_types::{NoProgress, NoiseMethod, PxLevel};
use std::collections::BTreeSet;

fn scene(route: &str, noise: f64, outliers: f64, frames: usize) -> asfm_sim::Output {
    let sim: asfm_sim::Params = serde_json::from_value(serde_json::json!({
        "route": route, "noise_px": noise, "outlier_fraction": outliers,
        "frames": frames, "points": 800, "seed": 4
    }))
    .expect("sim params");
    asfm_sim::run(&asfm_sim::Input::default(), &sim, &NoProgress).expect("sim runs")
}

/// The screen of `s`'s tracks with `params`.
fn screen(s: &asfm_sim::Output, params: &Params) -> Result<asfm_types::TrackScreen, Error> {
    let input = Input {
        observations: &s.observations,
    };
    run(&input, params, &NoProgress)
}

#[test]
fn the_noise_is_measured_within_five_percent_on_both_routes() {
    for route in ["nmc", "flyby"] {
        for sigma in [0.5, 2.0] {
            let s = scene(route, sigma, 0.0, 100);
            let out = screen(&s, &Params::default()).unwrap();
            let ratio = out.noise.sigma_px / sigma;
            assert!(
                (ratio - 1.0).abs() < 0.05,
                "{route} σ = {sigma}: measured {}",
                out.noise.sigma_px
            );
            assert!(matches!(
                out.noise.method,
                NoiseMethod::TrackSmoothness { .. }
            ));
            // Clean tracks lose about α of their sightings, not more than 1 % (at 100 frames a
            // pass; at 60 the NMC's fast parts lose 5 %: docs/method/screen.md).
            assert!(
                (out.rejected.len() as f64) < 0.01 * out.tested as f64,
                "{route} σ = {sigma}: {} of {} rejected",
                out.rejected.len(),
                out.tested
            );
        }
    }
}

#[test]
fn gross_outliers_are_found_and_sigma_survives_them() {
    let s = scene("flyby", 0.5, 0.1, 60);
    let out = screen(&s, &Params::default()).unwrap();
    let truth: BTreeSet<(usize, usize)> = s.truth.outliers.iter().copied().collect();
    let flagged: BTreeSet<(usize, usize)> =
        out.rejected.iter().map(|r| (r.frame, r.point)).collect();
    let hits = flagged.intersection(&truth).count();
    let recall = hits as f64 / truth.len() as f64;
    let precision = hits as f64 / flagged.len() as f64;
    assert!(truth.len() > 500, "{} outliers", truth.len());
    assert!(recall > 0.95, "recall {recall}");
    assert!(precision > 0.95, "precision {precision}");
    assert!(
        (out.noise.sigma_px / 0.5 - 1.0).abs() < 0.05,
        "σ̂ {}",
        out.noise.sigma_px
    );
    // The rejected sightings are gone from what later stages read.
    let screened = out.apply(&s.observations);
    assert_eq!(
        s.observations.tracks.visible_count() - screened.tracks.visible_count(),
        out.rejected.len()
    );
    // Sorted by (point, frame): the artifact validates.
    use asfm_types::Artifact;
    out.validate().unwrap();
}

#[test]
fn a_given_sigma_is_used_as_is() {
    let s = scene("nmc", 1.0, 0.05, 40);
    let p = Params {
        noise_px: PxLevel::Px(1.0),
        ..Params::default()
    };
    let out = screen(&s, &p).unwrap();
    assert_eq!(out.noise.sigma_px, 1.0);
    assert_eq!(out.noise.method, NoiseMethod::Given);
    assert!(out.rejected.len() > s.truth.outliers.len() / 2);
}

#[test]
fn too_short_tracks_and_bad_params_are_clear_errors() {
    let s = scene("nmc", 0.5, 0.0, 3);
    match screen(&s, &Params::default()) {
        Err(Error::TooFewSightings { .. }) => {}
        other => panic!("expected TooFewSightings, got {other:?}"),
    }
    let bad = Params {
        alpha: 0.7,
        ..Params::default()
    };
    match screen(&s, &bad) {
        Err(Error::InvalidParam { field, .. }) => assert_eq!(field, "alpha"),
        other => panic!("expected InvalidParam, got {other:?}"),
    }
    let bad = Params {
        noise_px: PxLevel::Px(-1.0),
        ..Params::default()
    };
    assert!(matches!(screen(&s, &bad), Err(Error::InvalidParam { .. })));
}

#[test]
fn the_output_is_the_same_on_one_and_two_threads() {
    let s = scene("nmc", 0.5, 0.1, 40);
    let go = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| screen(&s, &Params::default()).unwrap())
    };
    assert_eq!(go(1), go(2));
}
