//! For a run folder: every point whose merged component is not its true part's majority
//! component, with its score under its own component and under each other one. A diagnostic
//! for merge's reassignment: `cargo run --release -p asfm-pipeline --example point_scores -- RUN_DIR`.
//! With a part name after the folder, every point of that true part is listed instead.

use asfm_types::{GroundTruth, Merged, Observations};
use std::path::Path;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "runs/default".into());
    let only_part = std::env::args().nth(2);
    let dir = Path::new(&dir);
    let (_, truth) = asfm_io::read_artifact::<GroundTruth>(&dir.join("truth.asfm"))?;
    let (_, obs) = asfm_io::read_artifact::<Observations>(&dir.join("observations.asfm"))?;
    let (_, merged) = asfm_io::read_artifact::<Merged>(&dir.join("merged.asfm"))?;
    let cameras = obs.cameras.as_deref().unwrap_or(&[]);
    let seg = &merged.segmentation;
    let parts = truth.parts.len();
    let mut count = vec![vec![0usize; seg.segments]; parts];
    for (p, l) in seg.labels.iter().enumerate() {
        if let Some(c) = l {
            count[truth.point_part[p]][*c] += 1;
        }
    }
    let home: Vec<usize> = count
        .iter()
        .map(|row| (0..row.len()).max_by_key(|&c| row[c]).unwrap_or(0))
        .collect();
    for (p, l) in seg.labels.iter().enumerate() {
        let Some(c) = *l else { continue };
        let part = truth.point_part[p];
        match &only_part {
            Some(name) if truth.parts[part].name != *name => continue,
            None if home[part] == c => continue,
            _ => {}
        }
        let scores: Vec<String> = merged
            .bodies
            .bodies
            .iter()
            .enumerate()
            .map(|(i, b)| {
                asfm_merge::reassign::score_point(&obs, cameras, b, p).map_or(
                    format!("{i}: -"),
                    |s| {
                        format!(
                            "{i}: {:.3} ({} sightings, cover {:.2})",
                            s.rms_px, s.sightings, s.coverage
                        )
                    },
                )
            })
            .collect();
        println!(
            "point {p} ({}) in {c}, home {}: {}",
            truth.parts[part].name,
            home[part],
            scores.join(", ")
        );
    }
    Ok(())
}
