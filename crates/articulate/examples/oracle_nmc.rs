//! Runs articulate on the default NMC scene with oracle inputs and prints the joint errors.
//! `cargo run --release -p asfm-articulate --example oracle_nmc [seed]`
#[path = "../tests/common/mod.rs"]
mod common;

fn main() {
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let sim = asfm_sim::Params {
        seed,
        ..asfm_sim::Params::default()
    };
    let t0 = std::time::Instant::now();
    let (obs, truth) = common::scene(&sim);
    let (merged, chain) = common::oracle(&obs, &truth, seed);
    println!(
        "sim + oracle: {:.2} s, sightings {}",
        t0.elapsed().as_secs_f64(),
        obs.tracks.visible_count()
    );
    let input = asfm_articulate::Input {
        observations: &obs,
        merged: &merged,
        chain: &chain,
        pose_draws: &[],
    };
    let t1 = std::time::Instant::now();
    let (model, report) = asfm_articulate::run_with_report(
        &input,
        &asfm_articulate::Params::default(),
        &asfm_types::NoProgress,
    )
    .expect("articulate runs");
    println!("articulate: {:.2} s", t1.elapsed().as_secs_f64());
    println!(
        "reprojection rms: pairwise {:.4} px -> IJA {:.4} px (steps {:?}, iterations {:?}), sigma {:.4}",
        report.pairwise_reprojection_rms_px,
        model.reprojection_rms_px,
        report.step_reprojection_rms_px,
        report.step_iterations,
        report.sigma_px
    );
    for e in &report.edges {
        println!(
            "edge {} -> {}: {:?}, pairwise range {:.2} deg",
            e.parent_component,
            e.child_component,
            e.decision,
            e.revolute_range_rad.to_degrees()
        );
    }
    for e in common::joint_errors(&model, &truth) {
        println!(
            "joint {}: axis {:.4} deg (std {:.4}), location {:.5} (std {:.5}), range error {:.4} deg",
            e.truth_joint + 1,
            e.axis_rad.to_degrees(),
            e.axis_std.unwrap_or(f64::NAN).to_degrees(),
            e.location,
            e.location_std.unwrap_or(f64::NAN),
            e.range.to_degrees()
        );
    }
}
