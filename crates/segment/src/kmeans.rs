//! k-means (Lloyd) with greedy k-means++ starts, written for the spectral embedding.
//!
//! Why not linfa-clustering's `KMeans` (the workspace's first choice): on the default NMC
//! scene's spectral problem (1 277 rows, k = 21) it took about 100 ms for 10 restarts and its
//! best of 10 had an inertia of 229.6, where scikit-learn's best of 10 was 190.8 on the same
//! embedding (linfa's k-means++ draws one candidate per centre; its assignment step is a
//! scalar distance loop). This version follows scikit-learn's `KMeans` step for step, so
//! that `tools/peers` can run the same algorithm from the same starts:
//! - greedy k-means++ (Arthur & Vassilvitskii 2007, with scikit-learn's
//!   `2 + ⌊ln k⌋` local trials per centre: of the sampled candidates, the one that lowers the
//!   potential most);
//! - Lloyd iterations with the squared distances `‖c‖² − 2 x·c` from one matrix product per
//!   iteration (faer, sequential), ties to the lower centre, until no label changes or the
//!   iteration cap; an empty cluster takes the point farthest from its centre;
//! - restarts in parallel (rayon), each with its own ChaCha8 stream from `(seed, restart)`,
//!   the lowest inertia kept (the first on ties), so the result does not depend on the
//!   thread count.
//!
//! The products are `X Cᵀ` (points × centres, one contiguous column per centre), so that the
//! arg-min runs over all points at once, centre by centre, and the k-means++ potentials are
//! summed in four fixed lanes; each restart runs under `pulp`'s run-time dispatch, which
//! compiles those loops for the processor's vector unit. The order of every comparison and
//! sum is fixed, so the labels are the same on any processor (and the same as before this
//! layout, bit for bit, on the default scene). Measured, and not kept: Hamerly's bounds in
//! Lloyd and triangle-inequality pruning in k-means++ (exact, but at d = k ≈ 20 the
//! per-point bookkeeping costs as much as the matrix products it saves).

use faer::{MatRef, Par};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// One k-means run: labels, inertia (sum of squared distances to the assigned centre), the
/// rows its k-means++ seeding picked as the first centres, and the Lloyd iterations it took.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Run {
    pub(crate) labels: Vec<usize>,
    pub(crate) inertia: f64,
    pub(crate) starts: Vec<usize>,
    pub(crate) iterations: usize,
}

/// The seed of restart `r`.
fn restart_seed(seed: u64, r: usize) -> u64 {
    seed.wrapping_mul(0xD1B5_4A32_D192_ED03)
        .wrapping_add((r as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// The rows of an n × d matrix, row-major.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Rows<'a> {
    pub(crate) data: &'a [f64],
    pub(crate) n: usize,
    pub(crate) d: usize,
}

impl Rows<'_> {
    #[inline(always)]
    fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.d..(i + 1) * self.d]
    }

    /// `‖x_i‖²` of every row.
    fn row_sq(&self) -> Vec<f64> {
        (0..self.n)
            .map(|i| self.row(i).iter().map(|v| v * v).sum())
            .collect()
    }

    /// `X` as an n × d matrix.
    fn matrix(&self) -> MatRef<'_, f64> {
        MatRef::from_row_major_slice(self.data, self.n, self.d)
    }
}

#[inline(always)]
fn dist_sq(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// `restarts` runs of k-means on the rows of `x` (in restart order). `k` must be in `1..=n`.
pub(crate) fn kmeans_runs(
    x: Rows<'_>,
    k: usize,
    restarts: usize,
    max_iterations: usize,
    seed: u64,
) -> Vec<Run> {
    let row_sq = x.row_sq();
    (0..restarts.max(1))
        .into_par_iter()
        .map(|r| {
            pulp::Arch::new().dispatch(Restart {
                x,
                row_sq: &row_sq,
                k,
                max_iterations,
                seed: restart_seed(seed, r),
            })
        })
        .collect()
}

/// One restart (k-means++, then Lloyd) as a [`pulp::WithSimd`]: its element-wise loops are
/// compiled for the processor's vector instructions, chosen at run time. Every loop keeps its
/// order of operations (the arg-min runs over the centres in order for each point, the sums
/// run in fixed lanes), so the result is the same on every instruction set.
struct Restart<'a> {
    x: Rows<'a>,
    row_sq: &'a [f64],
    k: usize,
    max_iterations: usize,
    seed: u64,
}

impl pulp::WithSimd for Restart<'_> {
    type Output = Run;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> Run {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let starts = plus_plus(self.x, self.row_sq, self.k, &mut rng);
        lloyd(self.x, self.row_sq, &starts, self.max_iterations)
    }
}

/// The run of lowest inertia (the first on ties).
pub(crate) fn best(runs: Vec<Run>) -> Option<Run> {
    runs.into_iter()
        .reduce(|a, b| if b.inertia < a.inertia { b } else { a })
}

/// Greedy k-means++: the rows picked as the `k` first centres. The squared distances to the
/// candidates come from one matrix product per centre (`‖x‖² + ‖c‖² − 2 x·c`, as in Lloyd).
#[inline(always)]
fn plus_plus(x: Rows<'_>, row_sq: &[f64], k: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let (n, d) = (x.n, x.d);
    let trials = 2 + (k as f64).ln().floor() as usize;
    let first = rng.random_range(0..n);
    let mut starts = vec![first];
    let mut closest: Vec<f64> = (0..n).map(|i| dist_sq(x.row(i), x.row(first))).collect();
    let mut cumulative = vec![0.0; n];
    let mut candidates = vec![0usize; trials];
    let mut centres = vec![0.0f64; trials * d];
    // n × trials, column-major: the cross products of all rows with one candidate in a column.
    let mut cross = vec![0.0f64; n * trials];
    while starts.len() < k {
        let mut acc = 0.0;
        for (c, d) in cumulative.iter_mut().zip(&closest) {
            acc += d;
            *c = acc;
        }
        let potential = acc;
        for (t, cand) in candidates.iter_mut().enumerate() {
            let target = rng.random::<f64>() * potential;
            *cand = cumulative.partition_point(|&c| c < target).min(n - 1);
            centres[t * d..(t + 1) * d].copy_from_slice(x.row(*cand));
        }
        faer::linalg::matmul::matmul(
            faer::MatMut::from_column_major_slice_mut(&mut cross, n, trials),
            faer::Accum::Replace,
            x.matrix(),
            MatRef::from_column_major_slice(&centres, d, trials),
            1.0,
            Par::Seq,
        );
        let mut best: Option<(f64, usize)> = None;
        for (t, &cand) in candidates.iter().enumerate() {
            let col = &cross[t * n..(t + 1) * n];
            let pot = candidate_potential(row_sq, col, &closest, row_sq[cand]);
            if best.is_none_or(|(p, _)| pot < p) {
                best = Some((pot, t));
            }
        }
        let Some((_, t)) = best else { break };
        let cand = candidates[t];
        let c_sq = row_sq[cand];
        let col = &cross[t * n..(t + 1) * n];
        for ((cl, r), x) in closest.iter_mut().zip(row_sq).zip(col) {
            *cl = (r + c_sq - 2.0 * x).max(0.0).min(*cl);
        }
        starts.push(cand);
    }
    starts
}

/// `Σ_i min(closest_i, ‖x_i − c‖²)` with `‖x_i − c‖² = ‖x_i‖² + ‖c‖² − 2 x_i·c` (clamped at 0),
/// summed in four interleaved lanes `(s₀ + s₁) + (s₂ + s₃)` and then the tail: a fixed order
/// that does not wait on one chain of additions.
#[inline(always)]
fn candidate_potential(row_sq: &[f64], cross: &[f64], closest: &[f64], c_sq: f64) -> f64 {
    let mut acc = [0.0f64; 4];
    let (r4, x4, c4) = (
        row_sq.chunks_exact(4),
        cross.chunks_exact(4),
        closest.chunks_exact(4),
    );
    let tail: f64 = r4
        .remainder()
        .iter()
        .zip(x4.remainder())
        .zip(c4.remainder())
        .map(|((r, x), cl)| (r + c_sq - 2.0 * x).max(0.0).min(*cl))
        .sum();
    for ((r, x), cl) in r4.zip(x4).zip(c4) {
        for l in 0..4 {
            acc[l] += (r[l] + c_sq - 2.0 * x[l]).max(0.0).min(cl[l]);
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Lloyd iterations from the centres `x[starts]`.
#[inline(always)]
fn lloyd(x: Rows<'_>, row_sq: &[f64], starts: &[usize], max_iterations: usize) -> Run {
    let (n, d, k) = (x.n, x.d, starts.len());
    let mut centres: Vec<f64> = starts.iter().flat_map(|&s| x.row(s).to_vec()).collect();
    let mut labels = vec![usize::MAX; n];
    let mut dist = vec![0.0f64; n];
    // n × k, column-major: the cross products of all rows with one centre in a column.
    let mut cross = vec![0.0f64; n * k];
    let mut best = vec![0usize; n];
    let mut centre_sq = vec![0.0f64; k];
    let mut count = vec![0usize; k];
    let mut iterations = 0;
    loop {
        // E-step: cross = X Cᵀ, d²(i, c) = ‖x_i‖² + ‖c‖² − 2 x_i·c; per point the first
        // centre of the smallest distance (the centres in order, strict comparison), run over
        // all points at once, centre by centre.
        for (c, sq) in centre_sq.iter_mut().enumerate() {
            *sq = centres[c * d..(c + 1) * d].iter().map(|v| v * v).sum();
        }
        faer::linalg::matmul::matmul(
            faer::MatMut::from_column_major_slice_mut(&mut cross, n, k),
            faer::Accum::Replace,
            x.matrix(),
            MatRef::from_column_major_slice(&centres, d, k),
            1.0,
            Par::Seq,
        );
        dist.fill(f64::INFINITY);
        best.fill(0);
        for (c, &sq) in centre_sq.iter().enumerate() {
            let col = &cross[c * n..(c + 1) * n];
            for ((bd, b), &xc) in dist.iter_mut().zip(best.iter_mut()).zip(col) {
                let v = sq - 2.0 * xc;
                let closer = v < *bd;
                *bd = if closer { v } else { *bd };
                *b = if closer { c } else { *b };
            }
        }
        let mut changed = false;
        for i in 0..n {
            dist[i] = (dist[i] + row_sq[i]).max(0.0);
            if labels[i] != best[i] {
                labels[i] = best[i];
                changed = true;
            }
        }
        if !changed || iterations >= max_iterations {
            break;
        }
        iterations += 1;
        // M-step: means of the members, in row order; empty clusters take far points.
        count.fill(0);
        for &l in &labels {
            count[l] += 1;
        }
        if count.contains(&0) {
            relocate_empty(&mut labels, &mut count, &mut dist);
        }
        centres.fill(0.0);
        for (i, &l) in labels.iter().enumerate() {
            for (c, v) in centres[l * d..(l + 1) * d].iter_mut().zip(x.row(i)) {
                *c += v;
            }
        }
        for (c, &m) in count.iter().enumerate() {
            let inv = 1.0 / m.max(1) as f64;
            for v in &mut centres[c * d..(c + 1) * d] {
                *v *= inv;
            }
        }
    }
    Run {
        inertia: dist.iter().sum(),
        labels,
        starts: starts.to_vec(),
        iterations,
    }
}

/// Gives every empty cluster the point farthest from its centre (among clusters that keep at
/// least one point), farthest first, ties to the lower index.
fn relocate_empty(labels: &mut [usize], count: &mut [usize], dist: &mut [f64]) {
    let mut order: Vec<usize> = (0..labels.len()).collect();
    order.sort_by(|&a, &b| dist[b].total_cmp(&dist[a]).then(a.cmp(&b)));
    let mut next = order.into_iter();
    for c in 0..count.len() {
        if count[c] > 0 {
            continue;
        }
        for i in next.by_ref() {
            if count[labels[i]] > 1 {
                count[labels[i]] -= 1;
                labels[i] = c;
                count[c] = 1;
                dist[i] = 0.0;
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three tight blobs on a circle, 30 points each (row-major 90 × 2).
    fn blobs() -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        (0..180)
            .map(|e| {
                let (i, j) = (e / 2, e % 2);
                let a = (i / 30) as f64 * 2.1;
                let c = if j == 0 { a.cos() } else { a.sin() };
                c + 0.05 * (rng.random::<f64>() - 0.5)
            })
            .collect()
    }

    fn rows(x: &[f64]) -> Rows<'_> {
        Rows {
            data: x,
            n: x.len() / 2,
            d: 2,
        }
    }

    #[test]
    fn finds_three_blobs_and_reports_the_inertia_of_its_labels() {
        let x = blobs();
        let run = best(kmeans_runs(rows(&x), 3, 4, 100, 1)).unwrap();
        for b in 0..3 {
            let l = run.labels[30 * b];
            assert!(run.labels[30 * b..30 * b + 30].iter().all(|&m| m == l));
        }
        let mut inertia = 0.0;
        for c in 0..3 {
            let members: Vec<usize> = (0..90).filter(|&i| run.labels[i] == c).collect();
            for j in 0..2 {
                let mean =
                    members.iter().map(|&i| x[2 * i + j]).sum::<f64>() / members.len() as f64;
                inertia += members
                    .iter()
                    .map(|&i| (x[2 * i + j] - mean).powi(2))
                    .sum::<f64>();
            }
        }
        assert!((run.inertia - inertia).abs() < 1e-9 * inertia.max(1e-12) + 1e-12);
        assert_eq!(run.starts.len(), 3);
        let distinct: std::collections::BTreeSet<usize> =
            run.starts.iter().map(|&s| s / 30).collect();
        assert_eq!(
            distinct.len(),
            3,
            "k-means++ starts in every blob: {:?}",
            run.starts
        );
    }

    #[test]
    fn an_empty_cluster_takes_the_farthest_point() {
        let mut labels = vec![0, 0, 0, 1];
        let mut count = vec![3, 1, 0];
        let mut dist = vec![0.1, 0.9, 0.2, 5.0];
        relocate_empty(&mut labels, &mut count, &mut dist);
        // point 3 is farthest but alone in cluster 1; point 1 moves
        assert_eq!(labels, vec![0, 2, 0, 1]);
        assert_eq!(count, vec![2, 1, 1]);
    }

    #[test]
    fn runs_do_not_depend_on_the_thread_count() {
        let x = blobs();
        let on = |t: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .unwrap()
                .install(|| kmeans_runs(rows(&x), 5, 6, 100, 3))
        };
        assert_eq!(on(1), on(2));
    }
}
