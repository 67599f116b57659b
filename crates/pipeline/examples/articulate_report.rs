//! Reruns articulate on a run folder's observations, merged components and chain, and prints
//! its report (the pairwise model's and each IJA step's reprojection RMS, every edge's
//! decision) and each model part's rotation error against the truth part most of its points
//! belong to.
//!
//! `cargo run --release -p asfm-pipeline --example articulate_report -- RUN_DIR [--edges N] [--no-restarts]`
use asfm_types::{GroundTruth, KinematicChain, Merged, NoProgress, Observations};

fn main() -> anyhow::Result<()> {
    let dir = std::path::PathBuf::from(
        std::env::args()
            .nth(1)
            .ok_or_else(|| anyhow::anyhow!("usage: articulate_report RUN_DIR"))?,
    );
    let (_, obs) = asfm_io::read_artifact::<Observations>(&dir.join("observations.asfm"))?;
    let (_, truth) = asfm_io::read_artifact::<GroundTruth>(&dir.join("truth.asfm"))?;
    let (_, merged) = asfm_io::read_artifact::<Merged>(&dir.join("merged.asfm"))?;
    let (_, mut chain) = asfm_io::read_artifact::<KinematicChain>(&dir.join("chain.asfm"))?;
    // `--edges N` keeps the chain's first N edges: the model as IJA step N leaves it.
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--edges") {
        let n: usize = args
            .get(i + 1)
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| anyhow::anyhow!("--edges takes a count"))?;
        chain.edges.truncate(n);
    }
    let input = asfm_articulate::Input {
        observations: &obs,
        merged: &merged,
        chain: &chain,
        pose_draws: &[],
    };
    let t0 = std::time::Instant::now();
    // `--no-restarts` turns articulate's hinge restarts off.
    let params = asfm_articulate::Params {
        hinge_restarts: !args.iter().any(|a| a == "--no-restarts"),
        ..asfm_articulate::Params::default()
    };
    let (model, report) = asfm_articulate::run_with_report(&input, &params, &NoProgress)?;
    println!("articulate: {:.2} s", t0.elapsed().as_secs_f64());
    println!(
        "pairwise model rms {:.3} px; IJA steps {:?} px in {:?} iterations; model {:.3} px",
        report.pairwise_reprojection_rms_px,
        report
            .step_reprojection_rms_px
            .iter()
            .map(|x| (x * 1000.0).round() / 1000.0)
            .collect::<Vec<_>>(),
        report.step_iterations,
        model.reprojection_rms_px
    );
    for (s, r) in report.step_part_rms_px.iter().enumerate() {
        let r: Vec<String> = r.iter().map(|x| format!("{x:.3}")).collect();
        println!("  step {}: part rms {}", s + 1, r.join(" "));
    }
    for r in &report.restarts {
        println!("  restart: {r:?}");
    }
    for e in &report.edges {
        println!(
            "  edge {} -> {}: {:?}, pairwise range {:.1}°",
            e.parent_component,
            e.child_component,
            e.decision,
            e.revolute_range_rad.to_degrees()
        );
    }
    let Some(w_from_truth_part) = truth.w_from_part.as_ref() else {
        return Ok(());
    };
    println!(
        "rotation error (deg) of each model part against its majority truth part, every 10th frame:"
    );
    for (k, part) in model.parts.iter().enumerate() {
        let mut votes = vec![0usize; truth.parts.len()];
        for p in &part.points {
            votes[truth.point_part[*p]] += 1;
        }
        let t = (0..votes.len()).max_by_key(|&i| votes[i]).unwrap_or(0);
        let errs: Vec<String> = (0..obs.frames())
            .step_by(10)
            .map(|f| {
                let rm =
                    model.w_from_part[f][k].rotation * model.w_from_part[0][k].rotation.inverse();
                let rt =
                    w_from_truth_part[f][t].rotation * w_from_truth_part[0][t].rotation.inverse();
                format!("{:.1}", (rm * rt.inverse()).angle().to_degrees())
            })
            .collect();
        println!("  part {k} ({}): {}", truth.parts[t].name, errs.join(" "));
    }
    Ok(())
}
