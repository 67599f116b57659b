//! The reported standard deviations against the true errors over 20 seeds.
//!
//! "Covers" means: the joint's mean error (axis angle, distance of the location to the true
//! axis line) is at most the reported standard deviation (the RMS of the across-axis error).
//! A calibrated RMS covers a 2-D Gaussian error with probability 63 % (isotropic) to 68 %
//! (one-dimensional), so the bound of 60 % asks for calibration, not for a loose bound.
mod common;

use asfm_articulate::{Input, Params, run};
use asfm_types::NoProgress;

#[test]
fn reported_uncertainty_covers_the_true_error_in_most_joints_over_20_seeds() {
    let (mut n, mut axis, mut loc) = (0usize, 0usize, 0usize);
    for seed in 1..=20u64 {
        let sim = asfm_sim::Params {
            seed,
            frames: 60,
            points: 1200,
            ..asfm_sim::Params::default()
        };
        let (obs, truth) = common::scene(&sim);
        let (merged, chain) = common::oracle(&obs, &truth, seed + 1000);
        let input = Input {
            observations: &obs,
            merged: &merged,
            chain: &chain,
            pose_draws: &[],
        };
        let model = run(&input, &Params::default(), &NoProgress).unwrap();
        for e in common::joint_errors(&model, &truth) {
            n += 1;
            axis += (e.axis_rad <= e.axis_std.unwrap()) as usize;
            loc += (e.location <= e.location_std.unwrap()) as usize;
        }
    }
    assert_eq!(n, 100, "5 joints per scene");
    let (fa, fl) = (axis as f64 / n as f64, loc as f64 / n as f64);
    assert!(fa >= 0.6, "axis std covers {:.0} % of joints", 100.0 * fa);
    assert!(
        fl >= 0.6,
        "location std covers {:.0} % of joints",
        100.0 * fl
    );
    // Not a loose bound either: a std ten times too large would cover everything.
    assert!(
        fa < 0.95 && fl < 0.95,
        "axis {fa}, location {fl}: std too large"
    );
}
