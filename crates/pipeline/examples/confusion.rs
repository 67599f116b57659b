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
            for r in &merged.reassigned {
                println!(
                    "reassign round {}: point {} ({}) {} -> {}: {:.2} px -> {:.2} px",
                    r.round,
                    r.point,
                    truth.parts[truth.point_part[r.point]].name,
                    r.from,
                    r.to,
                    r.rms_from_px,
                    r.rms_to_px
                );
            }
        }
        if std::env::args().any(|a| a == "--frames") {
            let (_, obs) =
                asfm_io::read_artifact::<asfm_types::Observations>(&dir.join("observations.asfm"))?;
            println!("visible inlier points per component, every 4th frame:");
            for (c, body) in merged.bodies.bodies.iter().enumerate() {
                let counts: Vec<String> = (0..obs.frames())
                    .step_by(4)
                    .map(|f| {
                        body.points
                            .iter()
                            .zip(&body.inlier)
                            .filter(|(p, inl)| **inl && obs.tracks.is_visible(f, **p))
                            .count()
                            .to_string()
                    })
                    .collect();
                println!("  {c}: {}", counts.join(" "));
            }
        }
        if let (true, Some(w_from_part)) = (
            std::env::args().any(|a| a == "--poses"),
            truth.w_from_part.as_ref(),
        ) {
            println!(
                "rotation error (deg) of each component against its majority part, relative to frame 0, every 4th frame:"
            );
            for (c, body) in merged.bodies.bodies.iter().enumerate() {
                let mut votes = vec![0usize; truth.parts.len()];
                for p in &body.points {
                    votes[truth.point_part[*p]] += 1;
                }
                let part = (0..votes.len()).max_by_key(|&i| votes[i]).unwrap_or(0);
                let errs: Vec<String> = body
                    .frames
                    .iter()
                    .enumerate()
                    .step_by(4)
                    .map(|(i, &f)| {
                        let rb =
                            body.w_from_body[i].rotation * body.w_from_body[0].rotation.inverse();
                        let rp = w_from_part[f][part].rotation
                            * w_from_part[body.frames[0]][part].rotation.inverse();
                        format!("{:.1}", (rb * rp.inverse()).angle().to_degrees())
                    })
                    .collect();
                println!("  {c} ({}): {}", truth.parts[part].name, errs.join(" "));
            }
        }
        if std::env::args().any(|a| a == "--foreign") {
            let (_, obs) =
                asfm_io::read_artifact::<asfm_types::Observations>(&dir.join("observations.asfm"))?;
            let cameras = obs.cameras.clone().unwrap_or_default();
            let bodies = &merged.bodies.bodies;
            let majority: Vec<usize> = bodies
                .iter()
                .map(|b| {
                    let mut votes = vec![0usize; truth.parts.len()];
                    for p in &b.points {
                        votes[truth.point_part[*p]] += 1;
                    }
                    (0..votes.len()).max_by_key(|&i| votes[i]).unwrap_or(0)
                })
                .collect();
            println!("foreign points: reprojection RMS (px) under every component");
            for (c, b) in bodies.iter().enumerate() {
                for &p in &b.points {
                    if truth.point_part[p] == majority[c] && !std::env::args().any(|a| a == "--all")
                    {
                        continue;
                    }
                    let scores: Vec<String> = bodies
                        .iter()
                        .map(|o| {
                            asfm_merge::reassign::score_point(&obs, &cameras, o, p)
                                .map_or("-".into(), |s| format!("{:.2}", s.rms_px))
                        })
                        .collect();
                    println!(
                        "  point {p} ({}) in {c}: {}",
                        truth.parts[truth.point_part[p]].name,
                        scores.join(" ")
                    );
                }
            }
        }
        for (c, body) in merged.bodies.bodies.iter().enumerate() {
            println!(
                "component {c}: {} points, {} inliers, {} frames, rms {:.3} px, {} iterations",
                body.points.len(),
                body.inlier.iter().filter(|x| **x).count(),
                body.frames.len(),
                body.reprojection_rms_px,
                body.iterations
            );
        }
    }
    Ok(())
}
