//! The `--oracle segment` setting: true parts, motions recovered by asfm-rigid, then articulate.
//! `cargo run --release -p asfm-articulate --features rigid --example rigid_nmc [seed]`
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
    let (obs, truth) = common::scene(&sim);
    let rays = asfm_rigid::testing::rayspace_from_truth(&obs, &truth, 0.05, seed);
    let segmentation = asfm_rigid::testing::segmentation_from_truth(&truth);
    let t0 = std::time::Instant::now();
    let bodies = asfm_rigid::run(
        &asfm_rigid::Input {
            observations: &obs,
            rayspace: &rays,
            segmentation: &segmentation,
        },
        &asfm_rigid::Params::default(),
        &asfm_types::NoProgress,
    )
    .expect("rigid runs");
    println!(
        "rigid: {:.2} s, {} bodies, failures {:?}",
        t0.elapsed().as_secs_f64(),
        bodies.bodies.len(),
        bodies.failures
    );
    for b in &bodies.bodies {
        println!(
            "  body {}: {} frames, rms {:.3} px",
            b.segment,
            b.frames.len(),
            b.reprojection_rms_px
        );
    }
    let (_, chain) = common::oracle(&obs, &truth, seed);
    let merged = asfm_types::Merged {
        segmentation,
        bodies,
        log: Vec::new(),
        reassigned: Vec::new(),
    };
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
        "reprojection rms: pairwise {:.4} px -> IJA {:.4} px (steps {:?})",
        report.pairwise_reprojection_rms_px,
        model.reprojection_rms_px,
        report.step_reprojection_rms_px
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
