//! Prints, for a run folder, how the truth's parts spread over the segments before and after
//! merging: `cargo run --release -p asfm-pipeline --example confusion -- RUN_DIR`.
//! A diagnostic for tuning segment and merge; the evaluation's metrics summarize the same.

use asfm_types::{GroundTruth, Merged, RaySpace, Segmentation};
use std::path::Path;

fn table(name: &str, seg: &Segmentation, truth: &GroundTruth) {
    println!(
        "{name}: {} segments, main body {:?}",
        seg.segments, seg.main_body
    );
    let parts = truth.parts.len();
    print!("{:>8}", "segment");
    for part in &truth.parts {
        print!("{:>12}", part.name);
    }
    println!("{:>12}", "unlabeled");
    let mut unlabeled = vec![0usize; parts];
    let mut counts = vec![vec![0usize; parts]; seg.segments];
    for (p, label) in seg.labels.iter().enumerate() {
        let part = truth.point_part[p];
        match label {
            Some(s) => counts[*s][part] += 1,
            None => unlabeled[part] += 1,
        }
    }
    for (s, row) in counts.iter().enumerate() {
        print!("{s:>8}");
        for c in row {
            print!("{c:>12}");
        }
        println!();
    }
    print!("{:>8}", "none");
    for c in &unlabeled {
        print!("{c:>12}");
    }
    println!();
}

fn main() -> anyhow::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "runs/default".into());
    let dir = Path::new(&dir);
    let (_, truth) = asfm_io::read_artifact::<GroundTruth>(&dir.join("truth.asfm"))?;
    if let Ok((_, rs)) = asfm_io::read_artifact::<RaySpace>(&dir.join("rayspace.asfm")) {
        println!("rayspace stationary / points per part:");
        for (i, part) in truth.parts.iter().enumerate() {
            let members: Vec<usize> = (0..rs.points.len())
                .filter(|&p| truth.point_part[p] == i)
                .collect();
            let flagged = members.iter().filter(|&&p| rs.points[p].stationary).count();
            let ok = members
                .iter()
                .filter(|&&p| rs.points[p].status == asfm_types::RayStatus::Ok)
                .count();
            println!(
                "  {:>12} {flagged:>5} / {:>5} ({ok} with rays)",
                part.name,
                members.len()
            );
        }
    }
    let (_, seg) = asfm_io::read_artifact::<Segmentation>(&dir.join("segmentation.asfm"))?;
    table("segmentation", &seg, &truth);
    if let Ok((_, merged)) = asfm_io::read_artifact::<Merged>(&dir.join("merged.asfm")) {
        table("merged", &merged.segmentation, &truth);
        if std::env::args().any(|a| a == "--log") {
            for t in &merged.log {
                println!(
                    "round {} {:?} + {:?} by {}: union {:.3} threshold {:.3} ({:.3}, {:.3}) {:?}",
                    t.round,
                    t.segments_a,
                    t.segments_b,
                    t.nominated_by,
                    t.cost_union,
                    t.threshold,
                    t.cost_a,
                    t.cost_b,
                    t.decision
                );
            }
        }
    }
    Ok(())
}
