//! Pairwise dissimilarities over common frames and the sparse k-nearest-neighbour graph.
//!
//! Every affinity is computed as a dissimilarity `x_pq ≥ 0` (0 = surely the same body) that is
//! symmetric bit for bit (the same sums in the same frame order from either side), so that the
//! graph does not depend on which side of a pair a rayon worker computed.

use crate::graph::Graph;
use rayon::prelude::*;

/// Per point, the set of frames it is seen in, as a bitset (64 frames a word).
#[derive(Debug, Clone)]
pub(crate) struct FrameSets {
    words: usize,
    bits: Vec<u64>,
}

impl FrameSets {
    /// Builds the sets from a visibility predicate.
    pub(crate) fn new(frames: usize, points: usize, seen: impl Fn(usize, usize) -> bool) -> Self {
        let words = frames.div_ceil(64).max(1);
        let mut bits = vec![0u64; words * points];
        for p in 0..points {
            for f in 0..frames {
                if seen(f, p) {
                    bits[p * words + f / 64] |= 1 << (f % 64);
                }
            }
        }
        Self { words, bits }
    }

    fn of(&self, p: usize) -> &[u64] {
        &self.bits[p * self.words..(p + 1) * self.words]
    }

    /// Number of frames both points are seen in.
    #[inline]
    pub(crate) fn common_count(&self, p: usize, q: usize) -> usize {
        self.of(p)
            .iter()
            .zip(self.of(q))
            .map(|(a, b)| (a & b).count_ones() as usize)
            .sum()
    }

    /// Calls `visit(f)` for every common frame, in increasing order.
    #[inline]
    pub(crate) fn for_each_common(&self, p: usize, q: usize, mut visit: impl FnMut(usize)) {
        for (w, (a, b)) in self.of(p).iter().zip(self.of(q)).enumerate() {
            let mut m = a & b;
            while m != 0 {
                let t = m.trailing_zeros() as usize;
                visit(w * 64 + t);
                m &= m - 1;
            }
        }
    }
}

/// Dense point-major storage of one value per (frame, point) with a visibility set (a
/// point's frames are contiguous, so a pair's loop over its common frames reads two short
/// runs of memory).
#[derive(Debug, Clone)]
pub(crate) struct PerSighting<const D: usize> {
    frames: usize,
    values: Vec<[f64; D]>,
    pub(crate) sets: FrameSets,
}

impl<const D: usize> PerSighting<D> {
    /// `get(f, p)` gives the value of a sighting or `None`.
    pub(crate) fn new(
        frames: usize,
        points: usize,
        get: impl Fn(usize, usize) -> Option<[f64; D]>,
    ) -> Self {
        let mut values = vec![[0.0; D]; frames * points];
        for f in 0..frames {
            for p in 0..points {
                if let Some(v) = get(f, p) {
                    values[p * frames + f] = v;
                }
            }
        }
        let sets = FrameSets::new(frames, points, |f, p| get(f, p).is_some());
        Self {
            frames,
            values,
            sets,
        }
    }

    #[inline]
    fn at(&self, f: usize, p: usize) -> &[f64; D] {
        &self.values[p * self.frames + f]
    }
}

fn dist<const D: usize>(a: &[f64; D], b: &[f64; D]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// 3D rigidity: `(mean, standard deviation)` over the common frames of `‖S_fp − S_fq‖`.
pub(crate) fn rigidity(
    est: &PerSighting<3>,
    min_common: usize,
    p: usize,
    q: usize,
) -> Option<(f64, f64)> {
    if est.sets.common_count(p, q) < min_common {
        return None;
    }
    let (mut n, mut s, mut s2) = (0usize, 0.0, 0.0);
    // Shift by the first distance for a well-conditioned variance.
    let mut shift = None;
    est.sets.for_each_common(p, q, |f| {
        let d = dist(est.at(f, p), est.at(f, q));
        let c = *shift.get_or_insert(d);
        let e = d - c;
        n += 1;
        s += e;
        s2 += e * e;
    });
    let n = n as f64;
    let mean = shift.unwrap_or(0.0) + s / n;
    Some((mean, ((s2 - s * s / n) / n).max(0.0).sqrt()))
}

/// Seed 001's range and 2D velocity: `(r/range_scale)² + (v/velocity_scale)²` with `r` the
/// mean image distance over the common frames and `v` the mean difference of the image
/// velocities over consecutive common frames.
pub(crate) fn range_velocity(
    uv: &PerSighting<2>,
    min_common: usize,
    range_scale: f64,
    velocity_scale: f64,
    p: usize,
    q: usize,
) -> Option<f64> {
    if uv.sets.common_count(p, q) < min_common {
        return None;
    }
    let (mut nr, mut r) = (0usize, 0.0);
    let (mut nv, mut v) = (0usize, 0.0);
    let mut prev: Option<usize> = None;
    uv.sets.for_each_common(p, q, |f| {
        let (a, b) = (uv.at(f, p), uv.at(f, q));
        r += dist(a, b);
        nr += 1;
        if let Some(g) = prev
            && g + 1 == f
        {
            let (a0, b0) = (uv.at(g, p), uv.at(g, q));
            let dv = [
                (a[0] - a0[0]) - (b[0] - b0[0]),
                (a[1] - a0[1]) - (b[1] - b0[1]),
            ];
            v += (dv[0] * dv[0] + dv[1] * dv[1]).sqrt();
            nv += 1;
        }
        prev = Some(f);
    });
    if nv == 0 {
        return None;
    }
    let r = r / nr as f64 / range_scale;
    let v = v / nv as f64 / velocity_scale;
    Some(r * r + v * v)
}

/// For every node in `active` (increasing), its `keep` nearest others in `active` by the
/// dissimilarity (all of them when `keep == 0`), sorted by `(x, q)`. Rows run in parallel;
/// the result does not depend on the thread count.
pub(crate) fn nearest_lists<F>(active: &[usize], keep: usize, dissim: F) -> Vec<Vec<(usize, f64)>>
where
    F: Fn(usize, usize) -> Option<f64> + Sync,
{
    active
        .par_iter()
        .map(|&p| {
            let mut row: Vec<(usize, f64)> = active
                .iter()
                .filter(|&&q| q != p)
                .filter_map(|&q| dissim(p, q).filter(|x| x.is_finite()).map(|x| (q, x)))
                .collect();
            let cmp = |a: &(usize, f64), b: &(usize, f64)| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0));
            if keep > 0 && row.len() > keep {
                row.select_nth_unstable_by(keep - 1, cmp);
                row.truncate(keep);
            }
            row.sort_by(cmp);
            row
        })
        .collect()
}

/// Like [`nearest_lists`] for a dissimilarity that comes with a proximity: among the
/// `candidates` nearest others by proximity, the `keep` smallest by dissimilarity (all
/// candidates when `keep == 0`). `dissim` must be symmetric bit for bit
/// (`dissim(p, q) == dissim(q, p)`): with a candidate cap, every unordered pair is computed
/// once and offered to both rows' bounded candidate sets (the set of the `candidates`
/// smallest `(proximity, q)` is unique, so the result is that of the row-by-row scan, on any
/// thread count).
pub(crate) fn nearest_local_lists<F>(
    active: &[usize],
    candidates: usize,
    keep: usize,
    dissim: F,
) -> Vec<Vec<(usize, f64)>>
where
    F: Fn(usize, usize) -> Option<(f64, f64)> + Sync,
{
    let by_proximity =
        |a: &(usize, f64, f64), b: &(usize, f64, f64)| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0));
    let finish = |row: Vec<(usize, f64, f64)>| -> Vec<(usize, f64)> {
        let mut row: Vec<(usize, f64)> = row.into_iter().map(|(q, _, x)| (q, x)).collect();
        let cmp = |a: &(usize, f64), b: &(usize, f64)| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0));
        if keep > 0 && row.len() > keep {
            row.select_nth_unstable_by(keep - 1, cmp);
            row.truncate(keep);
        }
        row.sort_by(cmp);
        row
    };
    let pair = |p: usize, q: usize| {
        dissim(p, q)
            .filter(|(a, x)| a.is_finite() && x.is_finite())
            .map(|(a, x)| (q, a, x))
    };
    let n = active.len();
    if candidates == 0 || candidates >= n {
        return active
            .par_iter()
            .map(|&p| {
                let row: Vec<(usize, f64, f64)> = active
                    .iter()
                    .filter(|&&q| q != p)
                    .filter_map(|&q| pair(p, q))
                    .collect();
                finish(row)
            })
            .collect();
    }
    // Every pair (i < j) once: row i's pairs go to chunk (i mod 2T folded), so that the
    // chunks have about the same number of pairs; each chunk keeps its own bounded sets.
    let chunks = rayon::current_num_threads().max(1);
    let per_chunk: Vec<Vec<Bounded>> = (0..chunks)
        .into_par_iter()
        .map(|t| {
            let mut sets: Vec<Bounded> = (0..n).map(|_| Bounded::new(candidates)).collect();
            for i in (0..n).filter(|i| {
                let r = i % (2 * chunks);
                r == t || r == 2 * chunks - 1 - t
            }) {
                let p = active[i];
                for (j, &q) in active.iter().enumerate().skip(i + 1) {
                    if let Some((_, a, x)) = pair(p, q) {
                        sets[i].offer((q, a, x));
                        sets[j].offer((p, a, x));
                    }
                }
            }
            sets
        })
        .collect();
    let mut merged: Vec<Vec<(usize, f64, f64)>> = vec![Vec::new(); n];
    for sets in per_chunk {
        for (row, set) in merged.iter_mut().zip(sets) {
            row.extend(set.items);
        }
    }
    merged
        .into_par_iter()
        .map(|mut row| {
            if row.len() > candidates {
                row.select_nth_unstable_by(candidates - 1, by_proximity);
                row.truncate(candidates);
            }
            finish(row)
        })
        .collect()
}

/// The `cap` smallest `(q, proximity, x)` entries by `(proximity, q)` offered so far (a
/// max-heap on that order).
struct Bounded {
    cap: usize,
    items: Vec<(usize, f64, f64)>,
}

impl Bounded {
    fn new(cap: usize) -> Self {
        Self {
            cap,
            items: Vec::new(),
        }
    }

    #[inline]
    fn greater(a: &(usize, f64, f64), b: &(usize, f64, f64)) -> bool {
        a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)).is_gt()
    }

    #[inline]
    fn offer(&mut self, e: (usize, f64, f64)) {
        if self.items.len() < self.cap {
            self.items.push(e);
            // sift up
            let mut c = self.items.len() - 1;
            while c > 0 {
                let parent = (c - 1) / 2;
                if Self::greater(&self.items[c], &self.items[parent]) {
                    self.items.swap(c, parent);
                    c = parent;
                } else {
                    break;
                }
            }
        } else if Self::greater(&self.items[0], &e) {
            self.items[0] = e;
            // sift down
            let len = self.items.len();
            let mut c = 0;
            loop {
                let (l, r) = (2 * c + 1, 2 * c + 2);
                let mut largest = c;
                if l < len && Self::greater(&self.items[l], &self.items[largest]) {
                    largest = l;
                }
                if r < len && Self::greater(&self.items[r], &self.items[largest]) {
                    largest = r;
                }
                if largest == c {
                    break;
                }
                self.items.swap(c, largest);
                c = largest;
            }
        }
    }
}

/// How a dissimilarity becomes a weight.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Weighting {
    /// `w = exp(−x² / (σ_p σ_q))`, σ_p the dissimilarity to p's `scale_neighbour`-th
    /// neighbour (Zelnik-Manor & Perona's local scaling).
    LocalScaling { scale_neighbour: usize },
    /// `w = exp(−x)`.
    Exp,
}

/// The affinity graph over `n` nodes from the nearest lists of the `active` nodes.
pub(crate) fn build_graph(
    n: usize,
    active: &[usize],
    lists: &[Vec<(usize, f64)>],
    weighting: Weighting,
) -> Graph {
    let mut edges: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    match weighting {
        Weighting::Exp => {
            for (&p, row) in active.iter().zip(lists) {
                edges[p] = row.iter().map(|&(q, x)| (q, (-x).exp())).collect();
            }
        }
        Weighting::LocalScaling { scale_neighbour } => {
            let mut sigma = vec![0.0f64; n];
            let mut all_sigmas = Vec::new();
            for (&p, row) in active.iter().zip(lists) {
                if let Some(last) = row.get(scale_neighbour.min(row.len()).saturating_sub(1)) {
                    sigma[p] = last.1;
                    all_sigmas.push(last.1);
                }
            }
            // A floor keeps noise-free data (x = 0 within a body) away from 0/0.
            all_sigmas.sort_by(f64::total_cmp);
            let median = all_sigmas.get(all_sigmas.len() / 2).copied().unwrap_or(0.0);
            let floor = (1e-9 * median).max(1e-12);
            for (&p, row) in active.iter().zip(lists) {
                edges[p] = row
                    .iter()
                    .map(|&(q, x)| {
                        // IEEE multiplication commutes: the weight is the same from both sides.
                        let s2 = sigma[p].max(floor) * sigma[q].max(floor);
                        (q, (-(x * x) / s2).exp().max(1e-300))
                    })
                    .collect();
            }
        }
    }
    Graph::from_edge_lists(&edges)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rigidity_is_zero_for_a_rigid_pair_and_positive_for_a_moving_one() {
        // Point 0 and 1 on a body translating along x; point 2 fixed.
        let frames = 10;
        let est = PerSighting::<3>::new(frames, 3, |f, p| {
            let t = f as f64;
            Some(match p {
                0 => [t, 0.0, 0.0],
                1 => [t, 1.0, 0.0],
                _ => [0.0, 0.0, 5.0],
            })
        });
        assert!(rigidity(&est, 5, 0, 1).unwrap().1 < 1e-12);
        assert!((rigidity(&est, 5, 0, 1).unwrap().0 - 1.0).abs() < 1e-12);
        assert!(rigidity(&est, 5, 0, 2).unwrap().1 > 1.0);
        assert_eq!(
            rigidity(&est, 5, 0, 2).unwrap().1.to_bits(),
            rigidity(&est, 5, 2, 0).unwrap().1.to_bits()
        );
        assert!(rigidity(&est, 11, 0, 1).is_none(), "needs 11 common frames");
    }

    #[test]
    fn common_frames_cross_word_boundaries() {
        let sets = FrameSets::new(130, 2, |f, p| f % 2 == p % 2 || f == 129);
        assert_eq!(sets.common_count(0, 1), 1);
        let mut seen = Vec::new();
        sets.for_each_common(0, 0, |f| seen.push(f));
        assert_eq!(seen.len(), 66);
        assert_eq!(*seen.last().unwrap(), 129);
    }

    #[test]
    fn pairwise_once_lists_equal_the_row_by_row_scan() {
        // A symmetric dissimilarity with ties in the proximity.
        let active: Vec<usize> = (0..57).map(|i| 2 * i + 1).collect();
        let dissim = |p: usize, q: usize| {
            if (p + q).is_multiple_of(13) {
                return None;
            }
            let a = ((p as f64 - q as f64).abs() / 7.0).floor();
            let x = ((p * q) % 17) as f64 * 0.25;
            Some((a, x))
        };
        let scan = |candidates: usize, keep: usize| -> Vec<Vec<(usize, f64)>> {
            active
                .iter()
                .map(|&p| {
                    let mut row: Vec<(usize, f64, f64)> = active
                        .iter()
                        .filter(|&&q| q != p)
                        .filter_map(|&q| dissim(p, q).map(|(a, x)| (q, a, x)))
                        .collect();
                    row.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
                    row.truncate(candidates);
                    let mut row: Vec<(usize, f64)> =
                        row.into_iter().map(|(q, _, x)| (q, x)).collect();
                    row.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
                    row.truncate(keep);
                    row
                })
                .collect()
        };
        for threads in [1, 2, 3] {
            let got = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| nearest_local_lists(&active, 12, 5, dissim));
            assert_eq!(got, scan(12, 5), "{threads} threads");
        }
    }
}
