//! The neighbour check: does a point that passed the stationarity tests move with the fixed
//! points or with the moving points around it?
//!
//! A point on a part that turns about an axis can trace, over the short stretch in which it
//! is seen, image positions that a fixed point elsewhere on its rays would also give: no test
//! on its own track can tell them apart (on the default NMC, arm points that travel 5-8 px
//! pass every per-track test with a static location 0.1 units off). Its neighbours can: two
//! nearby points of one rigid part keep an almost constant image offset, while a fixed point
//! and a moving one drift apart by the motion. So every candidate takes its k nearest image
//! neighbours (mean image distance over at least m common frames), keeps those whose offset
//! `x_p − x_q` changes by less than τ RMS over the common frames (they move rigidly with it),
//! and becomes moving when most of those are moving; the passes repeat until nothing changes.
//! Such a patch is often a whole stretch of a part (all its points mimic fixed points
//! together), which the repetition takes in from the edge where it touches the rest of its
//! part. Measured gains and what is left: docs/method/rayspace.md.

use asfm_types::TrajectoryMatrix;

/// The mean image distance between points p and q over their common frames and the RMS
/// change of their image offset (pixels), `None` with fewer than `min_common` common frames.
fn offset_stats(
    tracks: &TrajectoryMatrix,
    p: usize,
    q: usize,
    min_common: usize,
) -> Option<(f64, f64)> {
    let mut offsets = Vec::new();
    for f in 0..tracks.frames() {
        if let (Some(a), Some(b)) = (tracks.get(f, p), tracks.get(f, q)) {
            offsets.push([a[0] - b[0], a[1] - b[1]]);
        }
    }
    if offsets.len() < min_common.max(2) {
        return None;
    }
    let n = offsets.len() as f64;
    let mean = offsets
        .iter()
        .fold([0.0, 0.0], |m, o| [m[0] + o[0] / n, m[1] + o[1] / n]);
    let sum_sq: f64 = offsets
        .iter()
        .map(|o| (o[0] - mean[0]).powi(2) + (o[1] - mean[1]).powi(2))
        .sum();
    let distance = offsets.iter().map(|o| o[0].hypot(o[1])).sum::<f64>() / n;
    Some((distance, (sum_sq / n).sqrt()))
}

/// A candidate turns moving only with at least this many co-moving moving neighbours: one
/// alone (a slowly moving point next to a hinge) flipped 0.6 % of the NMC's main body.
const MIN_MOVING_NEIGHBOURS: usize = 2;

/// The `k` points nearest to `p` (by mean image distance over at least `min_common` common
/// frames) and the RMS change of their offset to `p`, pixels.
fn nearest(tracks: &TrajectoryMatrix, p: usize, k: usize, min_common: usize) -> Vec<(usize, f64)> {
    let mut by_distance: Vec<(f64, f64, usize)> = (0..tracks.points())
        .filter(|&q| q != p)
        .filter_map(|q| {
            let (distance, change) = offset_stats(tracks, p, q, min_common)?;
            Some((distance, change, q))
        })
        .collect();
    by_distance.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.2.cmp(&b.2)));
    by_distance.iter().take(k).map(|c| (c.2, c.1)).collect()
}

/// Which of the points flagged in `stationary` move with moving points: label propagation
/// over the "moves rigidly with" relation. Each candidate looks at its `k` nearest image
/// neighbours; those whose offset to it changes by less than `comoving_px` (RMS) move
/// with it. A candidate most of whose co-moving neighbours (and at least two) are flagged
/// moving becomes moving, and the passes repeat until nothing changes, so a patch of a part that mimics a
/// fixed point as a whole is taken in from its edges, where it touches the rest of its part.
/// Returns the final flag per point (true = moves).
pub fn moves_with_neighbours(
    tracks: &TrajectoryMatrix,
    stationary: &[bool],
    k: usize,
    min_common: usize,
    comoving_px: f64,
) -> Vec<bool> {
    use rayon::prelude::*;
    let neighbours: Vec<Vec<usize>> = (0..stationary.len())
        .into_par_iter()
        .map(|p| {
            if !stationary[p] {
                return Vec::new();
            }
            nearest(tracks, p, k, min_common)
                .into_iter()
                .filter(|&(_, change)| change < comoving_px)
                .map(|(q, _)| q)
                .collect()
        })
        .collect();
    let mut fixed = stationary.to_vec();
    for _pass in 0..stationary.len() {
        let flips: Vec<usize> = (0..fixed.len())
            .filter(|&p| fixed[p])
            .filter(|&p| {
                let moving = neighbours[p].iter().filter(|&&q| !fixed[q]).count();
                2 * moving > neighbours[p].len() && moving >= MIN_MOVING_NEIGHBOURS
            })
            .collect();
        if flips.is_empty() {
            break;
        }
        for p in flips {
            fixed[p] = false;
        }
    }
    stationary
        .iter()
        .zip(&fixed)
        .map(|(&was, &is)| was && !is)
        .collect()
}
