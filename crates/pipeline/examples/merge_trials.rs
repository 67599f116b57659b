//! Prints every merge trial of run folders with the truth: whether the two sides are one true
//! part, the per-side cost ratio, and the counts the derived threshold uses. A diagnostic for
//! the merge test: `cargo run --release -p asfm-pipeline --example merge_trials -- RUN_DIR...`.

use asfm_types::{GroundTruth, Merged, Observations, Segmentation};
use std::path::Path;

fn join(v: &[usize]) -> String {
    v.iter()
        .map(|s| s.to_string())
        .collect::<Vec<_>>()
        .join(" ")
}

fn main() -> anyhow::Result<()> {
    println!(
        "run,round,a,b,same,purity_a,purity_b,n_a,n_b,s_a,s_b,f_a,f_b,f_u,fixed_a,fixed_b,cost_a,cost_b,ratio,decision"
    );
    for dir in std::env::args().skip(1) {
        let dir = Path::new(&dir);
        let (_, truth) = asfm_io::read_artifact::<GroundTruth>(&dir.join("truth.asfm"))?;
        let (_, obs) = asfm_io::read_artifact::<Observations>(&dir.join("observations.asfm"))?;
        let (_, seg) = asfm_io::read_artifact::<Segmentation>(&dir.join("segmentation.asfm"))?;
        let (_, merged) = asfm_io::read_artifact::<Merged>(&dir.join("merged.asfm"))?;
        let parts = truth.parts.len();
        let side = |segs: &[usize]| {
            let pts: Vec<usize> = (0..seg.labels.len())
                .filter(|&p| seg.labels[p].is_some_and(|s| segs.contains(&s)))
                .collect();
            let mut count = vec![0usize; parts];
            for &p in &pts {
                count[truth.point_part[p]] += 1;
            }
            let (best, n) = count
                .iter()
                .enumerate()
                .max_by_key(|(_, c)| **c)
                .map(|(i, c)| (i, *c))
                .unwrap_or((0, 0));
            let mut frames = vec![false; obs.frames()];
            let mut s = 0;
            for &p in &pts {
                for (f, _) in obs.tracks.track(p) {
                    frames[f] = true;
                    s += 1;
                }
            }
            (pts, best, n as f64, s, frames)
        };
        for t in &merged.log {
            let (pa, ba, na, sa, fa) = side(&t.segments_a);
            let (pb, bb, nb, sb, fb) = side(&t.segments_b);
            let fu = fa.iter().zip(&fb).filter(|(x, y)| **x || **y).count();
            println!(
                "{},{},{},{},{},{:.3},{:.3},{},{},{},{},{},{},{},{},{},{:.4},{:.4},{:.4},{:?}",
                dir.display(),
                t.round,
                join(&t.segments_a),
                join(&t.segments_b),
                ba == bb,
                na / pa.len().max(1) as f64,
                nb / pb.len().max(1) as f64,
                pa.len(),
                pb.len(),
                sa,
                sb,
                fa.iter().filter(|x| **x).count(),
                fb.iter().filter(|x| **x).count(),
                fu,
                seg.main_body.is_some_and(|m| t.segments_a.contains(&m)),
                seg.main_body.is_some_and(|m| t.segments_b.contains(&m)),
                t.cost_a,
                t.cost_b,
                t.cost_union,
                t.decision
            );
        }
    }
    Ok(())
}
