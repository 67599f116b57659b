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
//! sum is fixed, so the labels are the same on any processor. Exact savings (the same starts,
//! labels, inertias and iteration counts, bit for bit, as recomputing everything; the unit
//! tests check each against the plain computation, and `asfm-peers --fingerprint` checks the
//! stage on ten scenes × seeds):
//! - `X` is kept column-major for the products (faer packs a row-major left-hand side anew on
//!   every call: that packing was a fifth of the k-means time);
//! - a centre whose members did not change keeps its mean bit for bit (the same rows summed in
//!   the same order), so Lloyd recomputes only the moved centres' columns of `X Cᵀ`, and its
//!   first assignment reuses the k-means++ products of the starts (each entry of faer's
//!   sequential product is the same whatever the other columns);
//! - the arg-min goes through the points in chunks of 64 whose running minima stay in the L1
//!   cache, and the k-means++ candidates share one pass over the rows.
//!
//! Measured, and not kept: Hamerly's bounds in Lloyd and triangle-inequality pruning in
//! k-means++ (exact, but at d = k ≈ 20 the per-point bookkeeping costs as much as the matrix
//! products it saves).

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

    /// `X` row-major with every row padded with zeros to a multiple of four entries
    /// (`padded_width` of them), so that the M-step sums rows in whole four-lane chunks.
    fn padded(&self) -> Vec<f64> {
        let w = padded_width(self.d);
        let mut out = vec![0.0f64; self.n * w];
        for (dst, row) in out.chunks_exact_mut(w).zip(self.data.chunks_exact(self.d)) {
            dst[..self.d].copy_from_slice(row);
        }
        out
    }

    /// `X` stored column by column (n × d, column-major): faer's matrix product reads a
    /// column-major left-hand side in place, where it packs a row-major one on every call.
    fn column_major(&self) -> Vec<f64> {
        let mut out = vec![0.0f64; self.n * self.d];
        for (i, row) in self.data.chunks_exact(self.d).enumerate() {
            for (j, &v) in row.iter().enumerate() {
                out[j * self.n + i] = v;
            }
        }
        out
    }
}

/// `out = X · B` for the n × d matrix `X` (column-major `x_cols`) and the d × m matrix `B`
/// (column-major `b`): `out` is n × m, column-major. Every entry is faer's sequential product
/// of one row of `X` and one column of `B`, whatever the other columns (the same bits as one
/// product of all columns together; `products_do_not_depend_on_the_other_columns` checks it).
#[inline(always)]
fn cross_products(x_cols: &[f64], n: usize, d: usize, b: &[f64], out: &mut [f64]) {
    let m = b.len() / d.max(1);
    faer::linalg::matmul::matmul(
        faer::MatMut::from_column_major_slice_mut(&mut out[..n * m], n, m),
        faer::Accum::Replace,
        MatRef::from_column_major_slice(x_cols, n, d),
        MatRef::from_column_major_slice(b, d, m),
        1.0,
        Par::Seq,
    );
}

/// `d` rounded up to a multiple of four.
fn padded_width(d: usize) -> usize {
    d.div_ceil(4) * 4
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
    let x_cols = x.column_major();
    let x_padded = x.padded();
    (0..restarts.max(1))
        .into_par_iter()
        .map(|r| {
            pulp::Arch::new().dispatch(Restart {
                x,
                x_cols: &x_cols,
                x_padded: &x_padded,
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
    x_cols: &'a [f64],
    x_padded: &'a [f64],
    row_sq: &'a [f64],
    k: usize,
    max_iterations: usize,
    seed: u64,
}

impl pulp::WithSimd for Restart<'_> {
    type Output = Run;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) -> Run {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let (starts, start_cross) =
            plus_plus(simd, self.x, self.x_cols, self.row_sq, self.k, &mut rng);
        lloyd(
            simd,
            self.x,
            self.x_cols,
            self.x_padded,
            self.row_sq,
            &starts,
            start_cross,
            self.max_iterations,
        )
    }
}

/// The run of lowest inertia (the first on ties).
pub(crate) fn best(runs: Vec<Run>) -> Option<Run> {
    runs.into_iter()
        .reduce(|a, b| if b.inertia < a.inertia { b } else { a })
}

/// Greedy k-means++: the rows picked as the `k` first centres, and the products `X x_s` of
/// every picked start but the first (n × k, column-major, column `c` for start `c`; column 0
/// is left for Lloyd to compute), which Lloyd's first assignment reuses. The squared
/// distances to the candidates come from one matrix product per centre
/// (`‖x‖² + ‖c‖² − 2 x·c`, as in Lloyd).
#[inline(always)]
fn plus_plus<S: pulp::Simd>(
    simd: S,
    x: Rows<'_>,
    x_cols: &[f64],
    row_sq: &[f64],
    k: usize,
    rng: &mut ChaCha8Rng,
) -> (Vec<usize>, Vec<f64>) {
    let (n, d) = (x.n, x.d);
    let trials = 2 + (k as f64).ln().floor() as usize;
    let first = rng.random_range(0..n);
    let mut starts = Vec::with_capacity(k);
    starts.push(first);
    let mut start_cross = vec![0.0f64; n * k];
    let mut closest: Vec<f64> = (0..n).map(|i| dist_sq(x.row(i), x.row(first))).collect();
    let mut cumulative = vec![0.0; n];
    let mut candidates = vec![0usize; trials];
    let mut centres = vec![0.0f64; trials * d];
    // n × trials, column-major: the cross products of all rows with one candidate in a column.
    let mut cross = vec![0.0f64; n * trials];
    let mut cand_sq = vec![0.0f64; trials];
    let mut potentials = vec![0.0f64; trials];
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
        cross_products(x_cols, n, d, &centres, &mut cross);
        for (sq, &cand) in cand_sq.iter_mut().zip(&candidates) {
            *sq = row_sq[cand];
        }
        candidate_potentials(simd, row_sq, &cross, &closest, &cand_sq, &mut potentials);
        let mut best: Option<(f64, usize)> = None;
        for (t, &pot) in potentials.iter().enumerate() {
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
        let s = starts.len();
        start_cross[s * n..(s + 1) * n].copy_from_slice(col);
        starts.push(cand);
    }
    (starts, start_cross)
}

/// The potential of every candidate `t` (column `t` of `cross`, n × trials, its `‖c‖²` in
/// `c_sq[t]`): see [`potentials`]; up to four candidates at a time, in one pass over the rows.
#[inline(always)]
fn candidate_potentials<S: pulp::Simd>(
    simd: S,
    row_sq: &[f64],
    cross: &[f64],
    closest: &[f64],
    c_sq: &[f64],
    out: &mut [f64],
) {
    let n = row_sq.len();
    let col = |t: usize| &cross[t * n..(t + 1) * n];
    let mut t = 0;
    while t < c_sq.len() {
        match c_sq.len() - t {
            1 => {
                out[t..t + 1].copy_from_slice(&potentials::<1, S>(
                    simd,
                    row_sq,
                    [col(t)],
                    closest,
                    [c_sq[t]],
                ));
                t += 1;
            }
            2 => {
                out[t..t + 2].copy_from_slice(&potentials::<2, S>(
                    simd,
                    row_sq,
                    [col(t), col(t + 1)],
                    closest,
                    [c_sq[t], c_sq[t + 1]],
                ));
                t += 2;
            }
            3 => {
                out[t..t + 3].copy_from_slice(&potentials::<3, S>(
                    simd,
                    row_sq,
                    [col(t), col(t + 1), col(t + 2)],
                    closest,
                    [c_sq[t], c_sq[t + 1], c_sq[t + 2]],
                ));
                t += 3;
            }
            _ => {
                out[t..t + 4].copy_from_slice(&potentials::<4, S>(
                    simd,
                    row_sq,
                    [col(t), col(t + 1), col(t + 2), col(t + 3)],
                    closest,
                    [c_sq[t], c_sq[t + 1], c_sq[t + 2], c_sq[t + 3]],
                ));
                t += 4;
            }
        }
    }
}

/// For each of `G` candidates `c`: `Σ_i min(closest_i, ‖x_i − c‖²)` with
/// `‖x_i − c‖² = ‖x_i‖² + ‖c‖² − 2 x_i·c` (clamped at 0), summed in four interleaved lanes
/// `(s₀ + s₁) + (s₂ + s₃)` and then the tail: a fixed order that does not wait on one chain of
/// additions (and the same for every `G`: the candidates only share the pass over the rows).
#[inline(always)]
fn potentials<const G: usize, S: pulp::Simd>(
    simd: S,
    row_sq: &[f64],
    cross: [&[f64]; G],
    closest: &[f64],
    c_sq: [f64; G],
) -> [f64; G] {
    let n = row_sq.len();
    let n4 = n - n % 4;
    let mut acc = [[0.0f64; 4]; G];
    if S::F64_LANES == 4 {
        // The four lanes as one vector: lane l sums the rows i ≡ l (mod 4), as below.
        let (r_v, _) = S::as_simd_f64s(&row_sq[..n4]);
        let (cl_v, _) = S::as_simd_f64s(&closest[..n4]);
        let zero = simd.splat_f64s(0.0);
        let two = simd.splat_f64s(2.0);
        for g in 0..G {
            let (x_v, _) = S::as_simd_f64s(&cross[g][..n4]);
            let c_v = simd.splat_f64s(c_sq[g]);
            let mut a = zero;
            for ((&r, &x), &cl) in r_v.iter().zip(x_v).zip(cl_v) {
                // (r + c) − 2x, then max(·, 0) (0 for NaN, as f64::max) and min(·, closest)
                let v = simd.sub_f64s(simd.add_f64s(r, c_v), simd.mul_f64s(two, x));
                let v = simd.max_f64s(v, zero);
                a = simd.add_f64s(a, simd.min_f64s(v, cl));
            }
            let (lanes, _) = S::as_mut_simd_f64s(&mut acc[g]);
            lanes[0] = a;
        }
    }
    let mut i = if S::F64_LANES == 4 { n4 } else { 0 };
    while i < n4 {
        let r: &[f64; 4] = row_sq[i..i + 4].try_into().unwrap();
        let cl: &[f64; 4] = closest[i..i + 4].try_into().unwrap();
        for g in 0..G {
            let x: &[f64; 4] = cross[g][i..i + 4].try_into().unwrap();
            for l in 0..4 {
                acc[g][l] += (r[l] + c_sq[g] - 2.0 * x[l]).max(0.0).min(cl[l]);
            }
        }
        i += 4;
    }
    let mut out = [0.0f64; G];
    for g in 0..G {
        let tail: f64 = row_sq[n4..]
            .iter()
            .zip(&cross[g][n4..n])
            .zip(&closest[n4..])
            .map(|((r, x), cl)| (r + c_sq[g] - 2.0 * x).max(0.0).min(*cl))
            .sum();
        let a = &acc[g];
        out[g] = (a[0] + a[1]) + (a[2] + a[3]) + tail;
    }
    out
}

/// Per point the first centre of the smallest `‖c‖² − 2 x_i·c` (the centres in order, strict
/// comparison; `cross` n × k column-major) into `best[i]` and that value into `dist[i]`. The
/// points go in chunks of [`ARGMIN_CHUNK`], their running minima in a small array that stays
/// in the L1 cache while every centre's column chunk streams past; each point's comparisons
/// are its own lane's, so the result does not depend on the vector width.
#[inline(always)]
fn nearest_centres<S: pulp::Simd>(
    simd: S,
    cross: &[f64],
    n: usize,
    centre_sq: &[f64],
    dist: &mut [f64],
    best: &mut [usize],
) {
    const CH: usize = ARGMIN_CHUNK;
    let chunks = n / CH;
    let two = simd.splat_f64s(2.0);
    for ch in 0..chunks {
        let i0 = ch * CH;
        let mut bd = [f64::INFINITY; CH];
        let mut bc = [0.0f64; CH];
        {
            let (bd_v, _) = S::as_mut_simd_f64s(&mut bd);
            let (bc_v, _) = S::as_mut_simd_f64s(&mut bc);
            for (c, &sq) in centre_sq.iter().enumerate() {
                let (col, _) = S::as_simd_f64s(&cross[c * n + i0..c * n + i0 + CH]);
                let sq_v = simd.splat_f64s(sq);
                let c_v = simd.splat_f64s(c as f64);
                for ((d, b), &x) in bd_v.iter_mut().zip(bc_v.iter_mut()).zip(col) {
                    let v = simd.sub_f64s(sq_v, simd.mul_f64s(two, x));
                    let closer = simd.less_than_f64s(v, *d);
                    *d = simd.select_f64s(closer, v, *d);
                    *b = simd.select_f64s(closer, c_v, *b);
                }
            }
        }
        dist[i0..i0 + CH].copy_from_slice(&bd);
        for (b, &c) in best[i0..i0 + CH].iter_mut().zip(&bc) {
            *b = c as usize;
        }
    }
    for i in chunks * CH..n {
        let (mut bd, mut bc) = (f64::INFINITY, 0usize);
        for (c, &sq) in centre_sq.iter().enumerate() {
            let v = sq - 2.0 * cross[c * n + i];
            if v < bd {
                (bd, bc) = (v, c);
            }
        }
        dist[i] = bd;
        best[i] = bc;
    }
}

/// Points per chunk of the arg-min in [`nearest_centres`] (a multiple of every vector width).
const ARGMIN_CHUNK: usize = 64;

/// Lloyd iterations from the centres `x[starts]`; `cross` (n × k, column-major) holds the
/// products `X x_s` of the starts `1..k` (from k-means++). A centre whose members did not
/// change keeps its mean, bit for bit (the same rows summed in the same order), so its
/// column of `X Cᵀ` and its `‖c‖²` are kept: only the moved centres' columns are recomputed.
#[inline(always)]
fn lloyd<S: pulp::Simd>(
    simd: S,
    x: Rows<'_>,
    x_cols: &[f64],
    x_padded: &[f64],
    row_sq: &[f64],
    starts: &[usize],
    mut cross: Vec<f64>,
    max_iterations: usize,
) -> Run {
    let (n, d, k) = (x.n, x.d, starts.len());
    let mut centres: Vec<f64> = starts.iter().flat_map(|&s| x.row(s).to_vec()).collect();
    let mut labels = vec![usize::MAX; n];
    let mut dist = vec![0.0f64; n];
    let mut best = vec![0usize; n];
    let mut centre_sq = vec![0.0f64; k];
    let mut count = vec![0usize; k];
    // Per centre: moved since its column of `cross` and its ‖c‖² were computed. At the start
    // every ‖c‖² is due; the columns of the starts 1..k came from k-means++.
    let mut moved = vec![true; k];
    for (c, sq) in centre_sq.iter_mut().enumerate() {
        *sq = centres[c * d..(c + 1) * d].iter().map(|v| v * v).sum();
    }
    let mut column_due = vec![false; k];
    column_due[0] = true;
    let mut due: Vec<usize> = Vec::with_capacity(k);
    let mut due_centres = vec![0.0f64; d * k];
    let mut due_cross = vec![0.0f64; n * k];
    // The members' sums of the moved centres (k × w, rows padded as in `x_padded`).
    let w = padded_width(d);
    let mut sums = vec![0.0f64; k * w];
    let mut iterations = 0;
    loop {
        // E-step: cross = X Cᵀ (the moved centres' columns), d²(i, c) = ‖x_i‖² + ‖c‖² − 2 x_i·c;
        // per point the first centre of the smallest distance (the centres in order, strict
        // comparison).
        due.clear();
        due.extend((0..k).filter(|&c| column_due[c]));
        if due.len() == k {
            cross_products(x_cols, n, d, &centres, &mut cross);
        } else if !due.is_empty() {
            for (j, &c) in due.iter().enumerate() {
                due_centres[j * d..(j + 1) * d].copy_from_slice(&centres[c * d..(c + 1) * d]);
            }
            let m = due.len();
            cross_products(x_cols, n, d, &due_centres[..m * d], &mut due_cross);
            for (j, &c) in due.iter().enumerate() {
                cross[c * n..(c + 1) * n].copy_from_slice(&due_cross[j * n..(j + 1) * n]);
            }
        }
        nearest_centres(simd, &cross, n, &centre_sq, &mut dist, &mut best);
        moved.fill(false);
        let mut changed = false;
        for i in 0..n {
            dist[i] = (dist[i] + row_sq[i]).max(0.0);
            if labels[i] != best[i] {
                if let Some(m) = moved.get_mut(labels[i]) {
                    *m = true;
                }
                moved[best[i]] = true;
                labels[i] = best[i];
                changed = true;
            }
        }
        if !changed || iterations >= max_iterations {
            break;
        }
        iterations += 1;
        // M-step: means of the members, in row order; empty clusters take far points. Only the
        // moved centres are recomputed.
        count.fill(0);
        for &l in &labels {
            count[l] += 1;
        }
        if count.contains(&0) {
            relocate_empty(&mut labels, &mut count, &mut dist);
            moved.fill(true);
        }
        for c in 0..k {
            if moved[c] {
                sums[c * w..(c + 1) * w].fill(0.0);
            }
        }
        for (i, &l) in labels.iter().enumerate() {
            if moved[l] {
                let row = &x_padded[i * w..(i + 1) * w];
                for (s4, r4) in sums[l * w..(l + 1) * w]
                    .chunks_exact_mut(4)
                    .zip(row.chunks_exact(4))
                {
                    for j in 0..4 {
                        s4[j] += r4[j];
                    }
                }
            }
        }
        for (c, &m) in count.iter().enumerate() {
            if !moved[c] {
                continue;
            }
            let inv = 1.0 / m.max(1) as f64;
            for (v, s) in centres[c * d..(c + 1) * d].iter_mut().zip(&sums[c * w..]) {
                *v = s * inv;
            }
            centre_sq[c] = centres[c * d..(c + 1) * d].iter().map(|v| v * v).sum();
        }
        column_due.copy_from_slice(&moved);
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

    /// Random rows of unit norm, like the row-normalized embedding (n × d, row-major).
    fn unit_rows(n: usize, d: usize, seed: u64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut x: Vec<f64> = (0..n * d).map(|_| rng.random::<f64>() - 0.5).collect();
        for row in x.chunks_exact_mut(d) {
            let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
            row.iter_mut().for_each(|v| *v /= norm);
        }
        x
    }

    #[test]
    fn products_do_not_depend_on_the_other_columns() {
        for (n, d) in [(1297, 21), (203, 9), (50, 3)] {
            let x = unit_rows(n, d, n as u64);
            let rows = Rows { data: &x, n, d };
            let x_cols = rows.column_major();
            let b = unit_rows(d, d, 7); // d columns of length d, column-major
            // the row-major product of all columns (what Lloyd computed before)
            let mut full = vec![0.0f64; n * d];
            faer::linalg::matmul::matmul(
                faer::MatMut::from_column_major_slice_mut(&mut full, n, d),
                faer::Accum::Replace,
                MatRef::from_row_major_slice(&x, n, d),
                MatRef::from_column_major_slice(&b, d, d),
                1.0,
                Par::Seq,
            );
            for m in 1..=d {
                for first in [0, d - m] {
                    let mut out = vec![0.0f64; n * m];
                    cross_products(&x_cols, n, d, &b[first * d..(first + m) * d], &mut out);
                    for (o, f) in out.iter().zip(&full[first * n..(first + m) * n]) {
                        assert_eq!(o.to_bits(), f.to_bits(), "n {n} d {d} m {m} first {first}");
                    }
                }
            }
        }
    }

    /// [`lloyd`] under the run-time dispatch, 100 iterations at most.
    struct FastLloyd<'a> {
        x: Rows<'a>,
        x_cols: &'a [f64],
        x_padded: &'a [f64],
        row_sq: &'a [f64],
        starts: &'a [usize],
        cross: Vec<f64>,
    }

    impl pulp::WithSimd for FastLloyd<'_> {
        type Output = Run;
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, simd: S) -> Run {
            lloyd(
                simd,
                self.x,
                self.x_cols,
                self.x_padded,
                self.row_sq,
                self.starts,
                self.cross,
                100,
            )
        }
    }

    /// [`candidate_potentials`] under the run-time dispatch.
    struct Potentials<'a> {
        row_sq: &'a [f64],
        cross: &'a [f64],
        closest: &'a [f64],
        c_sq: &'a [f64],
        out: &'a mut [f64],
    }

    impl pulp::WithSimd for Potentials<'_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, simd: S) {
            candidate_potentials(
                simd,
                self.row_sq,
                self.cross,
                self.closest,
                self.c_sq,
                self.out,
            );
        }
    }

    /// [`nearest_centres`] under the run-time dispatch.
    struct Nearest<'a> {
        cross: &'a [f64],
        n: usize,
        sq: &'a [f64],
        dist: &'a mut [f64],
        best: &'a mut [usize],
    }

    impl pulp::WithSimd for Nearest<'_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, simd: S) {
            nearest_centres(simd, self.cross, self.n, self.sq, self.dist, self.best);
        }
    }

    /// Lloyd as it was before the kept columns: every column recomputed in every iteration.
    fn lloyd_plain(x: Rows<'_>, row_sq: &[f64], starts: &[usize], max_iterations: usize) -> Run {
        let (n, d, k) = (x.n, x.d, starts.len());
        let mut centres: Vec<f64> = starts.iter().flat_map(|&s| x.row(s).to_vec()).collect();
        let mut labels = vec![usize::MAX; n];
        let mut dist = vec![0.0f64; n];
        let mut cross = vec![0.0f64; n * k];
        let mut count = vec![0usize; k];
        let mut iterations = 0;
        loop {
            faer::linalg::matmul::matmul(
                faer::MatMut::from_column_major_slice_mut(&mut cross, n, k),
                faer::Accum::Replace,
                MatRef::from_row_major_slice(x.data, n, d),
                MatRef::from_column_major_slice(&centres, d, k),
                1.0,
                Par::Seq,
            );
            let mut changed = false;
            for i in 0..n {
                let (mut bd, mut b) = (f64::INFINITY, 0);
                for c in 0..k {
                    let sq: f64 = centres[c * d..(c + 1) * d].iter().map(|v| v * v).sum();
                    let v = sq - 2.0 * cross[c * n + i];
                    if v < bd {
                        (bd, b) = (v, c);
                    }
                }
                dist[i] = (bd + row_sq[i]).max(0.0);
                if labels[i] != b {
                    labels[i] = b;
                    changed = true;
                }
            }
            if !changed || iterations >= max_iterations {
                break;
            }
            iterations += 1;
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

    #[test]
    fn lloyd_with_kept_columns_is_plain_lloyd_bit_for_bit() {
        for (n, d, k, seed) in [(600, 8, 8, 1), (900, 12, 12, 2), (400, 5, 9, 3)] {
            let x = unit_rows(n, d, seed);
            let rows = Rows { data: &x, n, d };
            let (row_sq, x_cols, x_padded) = (rows.row_sq(), rows.column_major(), rows.padded());
            for r in 0..4 {
                let mut rng = ChaCha8Rng::seed_from_u64(restart_seed(seed, r));
                let (starts, start_cross) =
                    plus_plus(pulp::Scalar::new(), rows, &x_cols, &row_sq, k, &mut rng);
                let fast = pulp::Arch::new().dispatch(FastLloyd {
                    x: rows,
                    x_cols: &x_cols,
                    x_padded: &x_padded,
                    row_sq: &row_sq,
                    starts: &starts,
                    cross: start_cross,
                });
                let plain = lloyd_plain(rows, &row_sq, &starts, 100);
                assert_eq!(fast.labels, plain.labels);
                assert_eq!(fast.iterations, plain.iterations);
                assert_eq!(fast.inertia.to_bits(), plain.inertia.to_bits());
                assert!(fast.iterations > 2, "a test with kept columns");
            }
        }
    }

    /// The potential of one candidate as k-means++ summed it before the grouped pass.
    fn potential_plain(row_sq: &[f64], cross: &[f64], closest: &[f64], c_sq: f64) -> f64 {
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

    #[test]
    fn grouped_potentials_and_blocked_arg_min_are_the_plain_ones() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for n in [1, 3, 4, 7, 8, 9, 61, 64, 65, 200, 1297] {
            let row_sq: Vec<f64> = (0..n).map(|_| 0.5 + rng.random::<f64>()).collect();
            let closest: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
            for trials in 1..=7 {
                let cross: Vec<f64> = (0..n * trials).map(|_| rng.random::<f64>()).collect();
                let c_sq: Vec<f64> = (0..trials).map(|_| 0.5 + rng.random::<f64>()).collect();
                let mut out = vec![0.0; trials];
                pulp::Arch::new().dispatch(Potentials {
                    row_sq: &row_sq,
                    cross: &cross,
                    closest: &closest,
                    c_sq: &c_sq,
                    out: &mut out,
                });
                let mut scalar = vec![0.0; trials];
                candidate_potentials(
                    pulp::Scalar::new(),
                    &row_sq,
                    &cross,
                    &closest,
                    &c_sq,
                    &mut scalar,
                );
                assert_eq!(out, scalar);
                for t in 0..trials {
                    let plain =
                        potential_plain(&row_sq, &cross[t * n..(t + 1) * n], &closest, c_sq[t]);
                    assert_eq!(out[t].to_bits(), plain.to_bits(), "n {n} trials {trials}");
                }
                // the arg-min over `trials` centres, ties included
                let mut tied = cross.clone();
                if trials > 1 {
                    tied[n..2 * n].copy_from_slice(&cross[..n]);
                }
                let sq: Vec<f64> = if trials > 1 {
                    let mut v = c_sq.clone();
                    v[1] = v[0];
                    v
                } else {
                    c_sq.clone()
                };
                let (mut dist, mut best) = (vec![0.0; n], vec![0usize; n]);
                pulp::Arch::new().dispatch(Nearest {
                    cross: &tied,
                    n,
                    sq: &sq,
                    dist: &mut dist,
                    best: &mut best,
                });
                for i in 0..n {
                    let (mut bd, mut bc) = (f64::INFINITY, 0);
                    for c in 0..trials {
                        let v = sq[c] - 2.0 * tied[c * n + i];
                        if v < bd {
                            (bd, bc) = (v, c);
                        }
                    }
                    assert_eq!((dist[i].to_bits(), best[i]), (bd.to_bits(), bc));
                    assert_ne!(best[i], 1, "ties go to the lower centre");
                }
            }
        }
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
