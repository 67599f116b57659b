//! Random params: valid ones always give self-consistent artifacts, invalid ones an error,
//! never a panic.

use asfm_sim::{Input, Params, Route, run};
use asfm_types::{Artifact, NoProgress};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn valid_params_give_valid_artifacts(
        flyby in any::<bool>(),
        theta in -180.0f64..=180.0,
        completion in 0.001f64..=1.0,
        frames in 1usize..6,
        points in 1usize..60,
        noise in 0.0f64..3.0,
        outliers in 0.0f64..=1.0,
        seed in any::<u64>(),
        cross in 0.0f64..20.0,
        semi in 0.5f64..100.0,
    ) {
        let params = Params {
            route: if flyby { Route::Flyby } else { Route::Nmc },
            theta_deg: theta,
            completion,
            frames,
            points,
            noise_px: noise,
            outlier_fraction: outliers,
            seed,
            cross_track: cross,
            nmc_semi_minor: semi,
            ..Params::default()
        };
        let out = run(&Input::default(), &params, &NoProgress).unwrap();
        prop_assert!(out.observations.validate().is_ok());
        prop_assert!(out.truth.validate().is_ok());
        prop_assert_eq!(out.observations.frames(), frames);
        prop_assert_eq!(out.truth.points(), points);
        prop_assert_eq!(out.counts.total() as usize, frames * points);
    }

    #[test]
    fn nonsense_params_give_an_error_not_a_panic(
        theta in prop_oneof![Just(f64::NAN), Just(f64::INFINITY), -1e9f64..1e9],
        completion in prop_oneof![Just(f64::NAN), -2.0f64..3.0],
        focal in prop_oneof![Just(f64::NAN), -10.0f64..10.0],
        fade in prop_oneof![Just(f64::NAN), -100.0f64..200.0],
        frames in 0usize..3,
    ) {
        let params = Params {
            theta_deg: theta,
            completion,
            focal_px: focal,
            fade_center_deg: fade,
            frames,
            points: 20,
            ..Params::default()
        };
        let valid = params.validate().is_ok();
        let ran = run(&Input::default(), &params, &NoProgress);
        prop_assert_eq!(valid, ran.is_ok());
    }
}
