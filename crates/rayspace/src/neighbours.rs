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
//! Only neighbours sharing at least `neighbour_min_common_frames` (default 20) frames count:
//! over a few common frames a fixed point and a moving one barely drift apart, and with 5 the
//! check turned 2-6 % of the fly-by's main body moving (seeds 2-5).
//! Such a patch is often a whole stretch of a part (all its points mimic fixed points
//! together), which the repetition takes in from the edge where it touches the rest of its
//! part. Measured gains and what is left: docs/method/rayspace.md.

use asfm_types::TrajectoryMatrix;

/// The tracks by point: every point's pixels over its visible span `[first, last]` (frame
/// order; `None` where unseen), so that a pair only walks the frames both spans cover.
struct Columns {
    first: Vec<usize>,
    pixels: Vec<Vec<Option<[f64; 2]>>>,
    /// The pixel bounding box `[u_min, v_min, u_max, v_max]` of every track.
    boxes: Vec<[f64; 4]>,
}

impl Columns {
    fn new(tracks: &TrajectoryMatrix) -> Self {
        let (mut first, mut pixels) = (Vec::new(), Vec::new());
        for p in 0..tracks.points() {
            let seen: Vec<Option<[f64; 2]>> =
                (0..tracks.frames()).map(|f| tracks.get(f, p)).collect();
            let start = seen.iter().position(Option::is_some).unwrap_or(seen.len());
            let end = seen
                .iter()
                .rposition(Option::is_some)
                .map_or(start, |e| e + 1);
            first.push(start);
            pixels.push(seen[start..end].to_vec());
        }
        let boxes = pixels
            .iter()
            .map(|column| {
                column.iter().flatten().fold(
                    [
                        f64::INFINITY,
                        f64::INFINITY,
                        f64::NEG_INFINITY,
                        f64::NEG_INFINITY,
                    ],
                    |b, uv| {
                        [
                            b[0].min(uv[0]),
                            b[1].min(uv[1]),
                            b[2].max(uv[0]),
                            b[3].max(uv[1]),
                        ]
                    },
                )
            })
            .collect();
        Self {
            first,
            pixels,
            boxes,
        }
    }

    /// The mean image distance between points p and q over their common frames and the RMS
    /// change of their image offset (pixels), `None` with fewer than `min_common` common
    /// frames.
    /// Gives up (`None`) as soon as the mean distance is sure to exceed `bound`.
    fn offset_stats(
        &self,
        p: usize,
        q: usize,
        min_common: usize,
        bound: f64,
    ) -> Option<(f64, f64)> {
        let start = self.first[p].max(self.first[q]);
        let end = (self.first[p] + self.pixels[p].len()).min(self.first[q] + self.pixels[q].len());
        let min_common = min_common.max(2);
        if end < start + min_common {
            return None;
        }
        // Both points stay in their boxes: the distance of the boxes bounds every frame's.
        let (bp, bq) = (&self.boxes[p], &self.boxes[q]);
        let gap_u = (bp[0] - bq[2]).max(bq[0] - bp[2]).max(0.0);
        let gap_v = (bp[1] - bq[3]).max(bq[1] - bp[3]).max(0.0);
        if gap_u * gap_u + gap_v * gap_v > bound * bound {
            return None;
        }
        let (cp, cq) = (&self.pixels[p], &self.pixels[q]);
        let (mut n, mut sum, mut sum_sq, mut distance) = (0usize, [0.0, 0.0], 0.0, 0.0);
        // The mean over at most `end − start` frames is at least distance / (end − start).
        let give_up = bound * (end - start) as f64;
        for f in start..end {
            if let (Some(a), Some(b)) = (cp[f - self.first[p]], cq[f - self.first[q]]) {
                let o = [a[0] - b[0], a[1] - b[1]];
                let o_sq = o[0] * o[0] + o[1] * o[1];
                n += 1;
                sum = [sum[0] + o[0], sum[1] + o[1]];
                sum_sq += o_sq;
                distance += o_sq.sqrt();
                if distance > give_up {
                    return None;
                }
            }
        }
        if n < min_common {
            return None;
        }
        let n = n as f64;
        let mean = [sum[0] / n, sum[1] / n];
        let variance = (sum_sq / n - mean[0] * mean[0] - mean[1] * mean[1]).max(0.0);
        Some((distance / n, variance.sqrt()))
    }
}

/// A candidate turns moving only with at least this many co-moving moving neighbours: one
/// alone (a slowly moving point next to a hinge) flipped 0.6 % of the NMC's main body.
const MIN_MOVING_NEIGHBOURS: usize = 2;

/// The `k` points of `among` nearest to `p` (by mean image distance over at least
/// `min_common` common frames) and the RMS change of their offset to `p`, pixels.
fn nearest(
    columns: &Columns,
    p: usize,
    among: &[bool],
    k: usize,
    min_common: usize,
) -> Vec<(usize, f64)> {
    // The k best so far by (distance, index), kept sorted; a pair that is sure to be farther
    // than the k-th is dropped early, which changes nothing in the result.
    // The order only makes the bound tight early: first the 2k points nearest in the middle
    // frame of p's span, then everyone.
    let points = columns.first.len();
    let middle = columns.first[p] + columns.pixels[p].len() / 2;
    let at_middle = |q: usize| {
        let f = middle.checked_sub(columns.first[q])?;
        columns.pixels[q].get(f).copied().flatten()
    };
    let mut order: Vec<(f64, usize)> = Vec::new();
    if let Some(a) = at_middle(p) {
        order = (0..points)
            .filter_map(|q| {
                let b = at_middle(q)?;
                Some(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2), q))
            })
            .collect();
        let first = (2 * k).min(order.len());
        if first > 0 && first < order.len() {
            order.select_nth_unstable_by(first - 1, |x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        }
        order.truncate(first);
    }
    let mut best: Vec<(f64, usize, f64)> = Vec::with_capacity(k + 1);
    let mut tried = vec![false; points];
    for q in order.iter().map(|o| o.1).chain(0..points) {
        if q == p || tried[q] || !among.get(q).copied().unwrap_or(false) {
            continue;
        }
        tried[q] = true;
        let bound = if best.len() == k {
            best[k - 1].0
        } else {
            f64::INFINITY
        };
        let Some((distance, change)) = columns.offset_stats(p, q, min_common, bound) else {
            continue;
        };
        let at = best.partition_point(|b| (b.0, b.1) < (distance, q));
        if at < k {
            best.insert(at, (distance, q, change));
            best.truncate(k);
        }
    }
    best.into_iter().map(|(_, q, change)| (q, change)).collect()
}

/// The co-moving neighbours of every point flagged in `stationary` (empty lists for the
/// others): of its `k` nearest image neighbours among the points flagged in `among`, those whose offset to it changes by less
/// than `comoving_px` (RMS) over their common frames.
pub fn comoving_neighbours(
    tracks: &TrajectoryMatrix,
    stationary: &[bool],
    among: &[bool],
    k: usize,
    min_common: usize,
    comoving_px: f64,
) -> Vec<Vec<usize>> {
    use rayon::prelude::*;
    let columns = Columns::new(tracks);
    (0..stationary.len())
        .into_par_iter()
        .map(|p| {
            if !stationary[p] {
                return Vec::new();
            }
            nearest(&columns, p, among, k, min_common)
                .into_iter()
                .filter(|&(_, change)| change < comoving_px)
                .map(|(q, _)| q)
                .collect()
        })
        .collect()
}

/// Which of the points flagged in `stationary` move with moving points: label propagation
/// over the "moves rigidly with" relation given by `neighbours` (from
/// [`comoving_neighbours`]). A candidate most of whose co-moving neighbours (and at least two)
/// are flagged moving becomes moving, and the passes repeat until nothing changes, so a patch
/// of a part that mimics a fixed point as a whole is taken in from its edges, where it touches
/// the rest of its part. Returns the final flag per point (true = moves).
pub fn moves_with_neighbours(stationary: &[bool], neighbours: &[Vec<usize>]) -> Vec<bool> {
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
