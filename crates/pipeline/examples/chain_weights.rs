//! Prints, for a run folder, every pair of merged components' chain-edge terms: the mean
//! closest distance, the relative motion no single joint explains, and the weight, with the
//! truth's part of each component when the folder has a truth:
//! `cargo run --release -p asfm-pipeline --example chain_weights -- RUN_DIR`.
//! A diagnostic for the chain stage's edge weight (docs/method/chain.md).

use asfm_chain::{EdgeWeight, Params};
use asfm_types::{GroundTruth, Merged, RigidBody};
use std::path::Path;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .ok_or_else(|| anyhow::anyhow!("usage: chain_weights RUN_DIR"))?;
    let dir = Path::new(&dir);
    let (_, merged) = asfm_io::read_artifact::<Merged>(&dir.join("merged.asfm"))?;
    let truth = asfm_io::read_artifact::<GroundTruth>(&dir.join("truth.asfm"))
        .ok()
        .map(|(_, t)| t);
    let n = merged.segmentation.segments;
    let mut body_of: Vec<Option<&RigidBody>> = vec![None; n];
    for b in &merged.bodies.bodies {
        if b.segment < n {
            body_of[b.segment] = Some(b);
        }
    }
    // The truth's majority part per component.
    let part_of = |c: usize| -> String {
        let Some(t) = &truth else {
            return String::new();
        };
        let mut counts = vec![0usize; t.parts.len()];
        for (p, l) in merged.segmentation.labels.iter().enumerate() {
            if *l == Some(c) {
                counts[t.point_part[p]] += 1;
            }
        }
        let best = (0..counts.len()).max_by_key(|&k| counts[k]).unwrap_or(0);
        t.parts
            .get(best)
            .map(|p| p.name.clone())
            .unwrap_or_default()
    };
    let distance = Params {
        weight: EdgeWeight::Distance,
        ..Params::default()
    };
    let joint = Params::default();
    println!(
        "{:>3} {:>3} {:>14} {:>14} {:>9} {:>9}",
        "a", "b", "part a", "part b", "distance", "weight"
    );
    for a in 0..n {
        for b in a + 1..n {
            let (Some(ba), Some(bb)) = (body_of[a], body_of[b]) else {
                continue;
            };
            let d = asfm_chain::edge_weight(ba, bb, &distance);
            let w = asfm_chain::edge_weight(ba, bb, &joint);
            if let (Some(d), Some(w)) = (d, w) {
                println!(
                    "{a:>3} {b:>3} {:>14} {:>14} {d:>9.3} {w:>9.3}",
                    part_of(a),
                    part_of(b)
                );
            }
        }
    }
    Ok(())
}
