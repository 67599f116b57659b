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
//! - restarts in parallel (rayon), in one group per thread, each with its own ChaCha8 stream
//!   from `(seed, restart)`, the lowest inertia kept (the first on ties), so the result does
//!   not depend on the thread count (nor on the grouping, see below).
//!
//! The products are `X Cᵀ` (points × centres, one contiguous column per centre), so that the
//! arg-min runs over all points at once, centre by centre, and the k-means++ potentials are
//! summed in four fixed lanes; each group runs under `pulp`'s run-time dispatch, which
//! compiles those loops for the processor's vector unit. The order of every comparison and
//! sum is fixed, so the labels are the same on any processor. Exact savings (the same starts,
//! labels, inertias and iteration counts, bit for bit, as recomputing everything; the unit
//! tests check each against the plain computation, and `asfm-peers --fingerprint` checks the
//! stage on ten scenes × seeds):
//! - `X` is kept column-major for the products (faer packs a row-major left-hand side anew on
//!   every call: that packing was a fifth of the k-means time);
//! - every entry of faer's sequential product is the same whatever the other columns (one
//!   chain of fused multiply-adds over the depth per entry), so: a centre whose members did
//!   not change keeps its mean bit for bit (the same rows summed in the same order) and Lloyd
//!   recomputes only the moved centres' columns of `X Cᵀ`; its first assignment reuses the
//!   k-means++ products of the starts; and the k-means++ of a group's restarts runs in
//!   lockstep, all their candidates (10 × 5 on the default problem) in one product: faer's
//!   kernels take four columns at a time (1 302 × 21 times 21 × m: 8 µs for m = 5, 9 µs
//!   for m = 8, 24 µs for m = 21);
//! - a centre's column of `X Cᵀ` stays where it was computed (among the k-means++ products
//!   of the starts, or in the last product of the moved centres) until that place is needed
//!   again, instead of being copied into one n × k array each time (the copies and the zeroed
//!   n × k arrays per restart were 7 % of the time);
//! - a last single column of a product (five, nine, … columns, or one) is computed here
//!   ([`column_product`], the same chain of fused multiply-adds, tested against faer): faer's
//!   one-column product cost more than its four-column one;
//! - the arg-min goes through the points in chunks of 16 whose running minima and arg-minima
//!   stay in registers, the centres two at a time (half the chain of dependent compares),
//!   each value `‖c‖² − 2 x·c` one fused multiply-add (`2 x·c` is exact, so it rounds as the
//!   subtraction does); the k-means++ candidates share one pass over the rows, and the
//!   distances to the first start are summed four rows at a time, one row per lane;
//! - the M-step sums each moved centre's members from a list in row order (a counting sort of
//!   the labels, the counts kept up to date label by label), the row in registers: adding
//!   every row into its centre's sums in memory waited on the previous row's store.
//!
//! Measured on the default scene's largest component (1 302 nodes, k = 21, 10 restarts, one
//! thread, `examples/split_profile.rs`, minimum of 20 runs, same-time comparisons on the
//! shared 2-core machine): 5.9–6.2 ms before the lockstep k-means++, the kept places of the
//! columns, the own column product, the arg-min in registers and the member lists, 4.3 ms
//! after. Of that, the products take about 2.1 ms (k-means++ 1.0, Lloyd 1.1, near faer's best
//! rate of about 24 fused multiply-adds per ns on this machine), the arg-min 0.9, the
//! potentials 0.4, the M-step 0.35, the running sums and draws 0.2.
//!
//! Measured, and not kept: Hamerly's bounds in Lloyd and triangle-inequality pruning in
//! k-means++ (exact, but at d = k ≈ 20 the per-point bookkeeping costs as much as the matrix
//! products it saves); an own kernel for the whole product (bit for bit faer's, but with
//! pulp's x86-v3 it is AVX2 against faer's AVX-512 kernels: 17 against 24 multiply-adds per
//! ns); an incremental arg-min (a point whose centre did not move compares only the moved
//! centres, ties resolved on (value, centre): exact, but nearly every chunk of 16 points
//! holds a point of a moved centre, so nothing was skipped); keeping `‖c‖² − 2 X c` instead
//! of `X c` (the pass that converts the new columns costs what the arg-min saves); the
//! restarts' k-means++ running sums side by side (no gain); groups of 3 or 5 restarts (slower
//! than one of 10: the narrower product).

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

/// `out = X · B` as [`cross_products`], faster for the thin products of k-means: faer's kernels
/// take four columns at a time (their one-column product costs more than a four-column one),
/// so a last single column (of five, nine, …, or a lone one) is computed by [`column_product`]
/// instead, whose entries are the same bits (`column_products_are_faers_bit_for_bit`).
#[inline(always)]
fn products<S: pulp::Simd>(
    simd: S,
    x_cols: &[f64],
    n: usize,
    d: usize,
    b: &[f64],
    out: &mut [f64],
) {
    let m = b.len() / d.max(1);
    if m % 4 != 1 || d == 0 || d > COLUMN_PRODUCT_MAX_DEPTH {
        cross_products(x_cols, n, d, b, out);
        return;
    }
    if m > 1 {
        cross_products(x_cols, n, d, &b[..(m - 1) * d], &mut out[..(m - 1) * n]);
    }
    column_product(
        simd,
        x_cols,
        n,
        &b[(m - 1) * d..m * d],
        &mut out[(m - 1) * n..m * n],
    );
}

/// `out = X b` for one column `b` of length d (`X` n × d column-major): every entry is the
/// chain of fused multiply-adds `acc ← x_ip · b_p + acc` over `p = 0..d` in order from
/// `acc = +0`, which is what faer's sequential kernels compute for these products (one
/// accumulator per entry; the depth is not split below [`COLUMN_PRODUCT_MAX_DEPTH`]). Four
/// vectors of rows at a time: the cost is reading `X` once.
#[inline(always)]
fn column_product<S: pulp::Simd>(simd: S, x_cols: &[f64], n: usize, b: &[f64], out: &mut [f64]) {
    const R: usize = 4;
    let block = R * S::F64_LANES;
    let full_rows = n - n % block;
    let mut i0 = 0;
    while i0 < full_rows {
        let mut acc = [simd.splat_f64s(0.0); R];
        for (&bp, xp) in b.iter().zip(x_cols[i0..].chunks(n)) {
            let (xv, _) = S::as_simd_f64s(&xp[..block]);
            let bv = simd.splat_f64s(bp);
            for (a, &x) in acc.iter_mut().zip(xv) {
                *a = simd.mul_add_f64s(x, bv, *a);
            }
        }
        let (dst, _) = S::as_mut_simd_f64s(&mut out[i0..i0 + block]);
        dst.copy_from_slice(&acc);
        i0 += block;
    }
    for (i, o) in out.iter_mut().enumerate().skip(full_rows) {
        let mut acc = 0.0f64;
        for (p, &bp) in b.iter().enumerate() {
            acc = x_cols[p * n + i].mul_add(bp, acc);
        }
        *o = acc;
    }
}

/// The largest depth for which [`products`] uses [`column_product`] (faer's throughout beyond:
/// the equality with faer is tested up to here and a little further).
const COLUMN_PRODUCT_MAX_DEPTH: usize = 64;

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
    // The restarts in one group per thread (a group shares k-means++'s products, which are
    // the same bits in any group: the grouping only changes the speed), at most MAX_GROUP and
    // GROUP_BYTES of start products.
    let restarts = restarts.max(1);
    let start_bytes = (x.n * k * std::mem::size_of::<f64>()).max(1);
    let per_group = restarts
        .div_ceil(rayon::current_num_threads().max(1))
        .min(MAX_GROUP)
        .min(GROUP_BYTES / start_bytes)
        .max(1);
    let groups: Vec<Vec<Run>> = (0..restarts)
        .step_by(per_group)
        .collect::<Vec<_>>()
        .into_par_iter()
        .map(|r0| {
            pulp::Arch::new().dispatch(Group {
                x,
                x_cols: &x_cols,
                x_padded: &x_padded,
                row_sq: &row_sq,
                k,
                max_iterations,
                seeds: (r0..(r0 + per_group).min(restarts))
                    .map(|r| restart_seed(seed, r))
                    .collect(),
            })
        })
        .collect();
    groups.into_iter().flatten().collect()
}

/// The most restarts in one group of [`kmeans_runs`] (scikit-learn's default is 10 restarts:
/// one group on one thread).
const MAX_GROUP: usize = 16;

/// The most memory a group's k-means++ start products take (n × k per restart).
const GROUP_BYTES: usize = 1 << 25;

/// A group of restarts (k-means++ for all of them together, then Lloyd for each) as a
/// [`pulp::WithSimd`]: its element-wise loops are compiled for the processor's vector
/// instructions, chosen at run time. Every loop keeps its order of operations (the arg-min
/// runs over the centres in order for each point, the sums run in fixed lanes), so the result
/// is the same on every instruction set.
struct Group<'a> {
    x: Rows<'a>,
    x_cols: &'a [f64],
    x_padded: &'a [f64],
    row_sq: &'a [f64],
    k: usize,
    max_iterations: usize,
    /// One seed per restart of the group.
    seeds: Vec<u64>,
}

impl pulp::WithSimd for Group<'_> {
    type Output = Vec<Run>;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) -> Vec<Run> {
        let (n, k, g) = (self.x.n, self.k, self.seeds.len());
        let mut rngs: Vec<ChaCha8Rng> = self
            .seeds
            .iter()
            .map(|&s| ChaCha8Rng::seed_from_u64(s))
            .collect();
        // Every entry of these work arrays is written before it is read.
        let mut start_cols = Vec::with_capacity(k.saturating_sub(1) * g * n);
        let mut trial_cross = vec![0.0f64; n * g * plus_plus_trials(k)];
        let (mut cross, mut due_cross) = (vec![0.0f64; n * k], vec![0.0f64; n * k]);
        let starts = plus_plus(
            simd,
            self.x,
            self.x_cols,
            self.row_sq,
            k,
            &mut rngs,
            &mut start_cols,
            &mut trial_cross,
        );
        // A loop, not a closure: a closure would not inherit the instruction set.
        let mut runs = Vec::with_capacity(g);
        for (r, starts) in starts.iter().enumerate() {
            runs.push(lloyd(
                simd,
                self.x,
                self.x_cols,
                self.x_padded,
                self.row_sq,
                starts,
                StartColumns {
                    cols: &start_cols,
                    restarts: g,
                    r,
                },
                &mut cross,
                &mut due_cross,
                self.max_iterations,
            ));
        }
        runs
    }
}

/// The candidates k-means++ draws per centre: scikit-learn's `2 + ⌊ln k⌋`.
fn plus_plus_trials(k: usize) -> usize {
    2 + (k as f64).ln().floor() as usize
}

/// The run of lowest inertia (the first on ties).
pub(crate) fn best(runs: Vec<Run>) -> Option<Run> {
    runs.into_iter()
        .reduce(|a, b| if b.inertia < a.inertia { b } else { a })
}

/// Greedy k-means++ for a group of restarts at once (restart `r` draws from `rngs[r]`): per
/// restart the rows picked as the `k` first centres, and appended to `start_cols` the
/// products `X x_s` of every picked start but the first (see [`StartColumns`]), which Lloyd's
/// first assignment reuses.
/// The squared distances to the candidates (`‖x‖² + ‖c‖² − 2 x·c`, as in Lloyd) come from one
/// matrix product per centre for all the group's candidates together, into `cross`
/// (n × (restarts · trials)): a wider product runs faster per column, and each entry is the
/// same whatever the other columns, so the group changes nothing in the result.
#[inline(always)]
fn plus_plus<S: pulp::Simd>(
    simd: S,
    x: Rows<'_>,
    x_cols: &[f64],
    row_sq: &[f64],
    k: usize,
    rngs: &mut [ChaCha8Rng],
    start_cols: &mut Vec<f64>,
    cross: &mut [f64],
) -> Vec<Vec<usize>> {
    let (n, d, g) = (x.n, x.d, rngs.len());
    let trials = plus_plus_trials(k);
    let mut starts: Vec<Vec<usize>> = rngs
        .iter_mut()
        .map(|rng| {
            let mut s = Vec::with_capacity(k);
            s.push(rng.random_range(0..n));
            s
        })
        .collect();
    let mut closest = vec![0.0f64; g * n];
    for (r, starts) in starts.iter().enumerate() {
        first_distances(simd, x, x_cols, starts[0], &mut closest[r * n..(r + 1) * n]);
    }
    let mut cumulative = vec![0.0; n];
    let mut candidates = vec![0usize; g * trials];
    let mut centres = vec![0.0f64; g * trials * d];
    let mut cand_sq = vec![0.0f64; trials];
    let mut potentials = vec![0.0f64; trials];
    for _ in 1..k {
        for (r, rng) in rngs.iter_mut().enumerate() {
            let mut acc = 0.0;
            for (c, d) in cumulative.iter_mut().zip(&closest[r * n..(r + 1) * n]) {
                acc += d;
                *c = acc;
            }
            let potential = acc;
            for t in 0..trials {
                let target = rng.random::<f64>() * potential;
                let cand = cumulative.partition_point(|&c| c < target).min(n - 1);
                candidates[r * trials + t] = cand;
                let j = r * trials + t;
                centres[j * d..(j + 1) * d].copy_from_slice(x.row(cand));
            }
        }
        products(simd, x_cols, n, d, &centres, cross);
        for (r, starts) in starts.iter_mut().enumerate() {
            let cands = &candidates[r * trials..(r + 1) * trials];
            let cross_r = &cross[r * trials * n..(r + 1) * trials * n];
            let closest = &mut closest[r * n..(r + 1) * n];
            for (sq, &cand) in cand_sq.iter_mut().zip(cands) {
                *sq = row_sq[cand];
            }
            candidate_potentials(simd, row_sq, cross_r, closest, &cand_sq, &mut potentials);
            // the first candidate of the lowest potential
            let mut t = 0;
            for (j, &pot) in potentials.iter().enumerate() {
                if pot < potentials[t] {
                    t = j;
                }
            }
            let cand = cands[t];
            let c_sq = row_sq[cand];
            let col = &cross_r[t * n..(t + 1) * n];
            for ((cl, rs), x) in closest.iter_mut().zip(row_sq).zip(col) {
                *cl = (rs + c_sq - 2.0 * x).max(0.0).min(*cl);
            }
            start_cols.extend_from_slice(col);
            starts.push(cand);
        }
    }
    starts
}

/// `out[i] = ‖x_i − x_first‖²`, as [`dist_sq`] sums it (the squares of the differences added
/// in coordinate order), four rows at a time in the lanes of a vector (`x_cols` column-major).
#[inline(always)]
fn first_distances<S: pulp::Simd>(
    simd: S,
    x: Rows<'_>,
    x_cols: &[f64],
    first: usize,
    out: &mut [f64],
) {
    let (n, lanes) = (x.n, S::F64_LANES);
    let full_rows = n - n % lanes;
    let c = x.row(first);
    let mut i0 = 0;
    while i0 < full_rows {
        let mut acc = simd.splat_f64s(0.0);
        for (&cp, col) in c.iter().zip(x_cols.chunks_exact(n)) {
            let (xv, _) = S::as_simd_f64s(&col[i0..i0 + lanes]);
            let diff = simd.sub_f64s(xv[0], simd.splat_f64s(cp));
            acc = simd.add_f64s(acc, simd.mul_f64s(diff, diff));
        }
        let (dst, _) = S::as_mut_simd_f64s(&mut out[i0..i0 + lanes]);
        dst[0] = acc;
        i0 += lanes;
    }
    for (i, o) in out.iter_mut().enumerate().skip(full_rows) {
        *o = dist_sq(x.row(i), c);
    }
}

/// The products `X x_s` of one restart's k-means++ starts `s = 1..k` in the group's
/// `cols`: start `s` of restart `r` (of `restarts`) in column `(s − 1)·restarts + r` (the
/// order k-means++ finds them in).
#[derive(Clone, Copy)]
struct StartColumns<'a> {
    cols: &'a [f64],
    restarts: usize,
    r: usize,
}

impl<'a> StartColumns<'a> {
    /// The products of start `s ≥ 1` (n of them).
    #[inline(always)]
    fn column(self, s: usize, n: usize) -> &'a [f64] {
        let at = ((s - 1) * self.restarts + self.r) * n;
        &self.cols[at..at + n]
    }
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
        let minus_two = simd.splat_f64s(-2.0);
        for g in 0..G {
            let (x_v, _) = S::as_simd_f64s(&cross[g][..n4]);
            let c_v = simd.splat_f64s(c_sq[g]);
            let mut a = zero;
            for ((&r, &x), &cl) in r_v.iter().zip(x_v).zip(cl_v) {
                // (r + c) − 2x, then max(·, 0) (0 for NaN, as f64::max) and min(·, closest)
                // (r + c) − 2x as one fused multiply-add: 2x is exact, so both round once
                let v = simd.mul_add_f64s(minus_two, x, simd.add_f64s(r, c_v));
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

/// Points per chunk of the assignment in [`assign`]: their running minima and arg-minima stay
/// in vector registers (four vectors each at four lanes) while the centres' column chunks
/// stream past.
const CHUNK: usize = 16;

/// The assignment of every point: `near[i]` the smallest `‖c‖² − 2 x_i·c` over the centres,
/// `near_c[i]` the first centre that has it (as an `f64`, for the vector compares), `labels[i]`
/// (and its copy `label_f[i]` as `f64`) the point's cluster, `count[c]` the points of cluster
/// `c` (kept up to date label by label).
struct Assignment {
    near: Vec<f64>,
    near_c: Vec<f64>,
    labels: Vec<usize>,
    label_f: Vec<f64>,
    count: Vec<usize>,
}

/// One assignment step: per point the first centre of the smallest `‖c‖² − 2 x_i·c` (the
/// centres in order, strict comparison; `cols[c]` the n products `X c`, `centre_sq[c] = ‖c‖²`),
/// then the label update: `moved[c]` marks the centres that lost or gained a point; returns
/// whether any label changed. The points go in chunks of [`CHUNK`] whose running minima and
/// arg-minima stay in registers; each point's comparisons are its own lane's, so the result
/// does not depend on the vector width.
#[inline(always)]
fn assign<S: pulp::Simd>(
    simd: S,
    cols: &[&[f64]],
    n: usize,
    centre_sq: &[f64],
    a: &mut Assignment,
    moved: &mut [bool],
) -> bool {
    let chunks = if CHUNK.is_multiple_of(S::F64_LANES) {
        n / CHUNK
    } else {
        0
    };
    // ‖c‖² − 2x as one fused multiply-add: 2x is exact, so both round once, to the same bits
    let minus_two = simd.splat_f64s(-2.0);
    let mut changed = false;
    for ch in 0..chunks {
        let i0 = ch * CHUNK;
        let mut bd = [f64::INFINITY; CHUNK];
        let mut bc = [0.0f64; CHUNK];
        {
            let (bd_v, _) = S::as_mut_simd_f64s(&mut bd);
            let (bc_v, _) = S::as_mut_simd_f64s(&mut bc);
            // The centres two at a time: the pair's winner (the second only if strictly
            // smaller), then the running minimum against it (the pair only if strictly
            // smaller), which is the first centre of the smallest value, as one by one, with
            // half the chain of dependent comparisons. `min(v, d)` is `v < d ? v : d` on every
            // instruction set for the values that occur here (no NaN, no −0).
            let k = centre_sq.len();
            let mut c = 0;
            while c + 1 < k {
                let (col0, _) = S::as_simd_f64s(&cols[c][i0..i0 + CHUNK]);
                let (col1, _) = S::as_simd_f64s(&cols[c + 1][i0..i0 + CHUNK]);
                let (sq0, sq1) = (
                    simd.splat_f64s(centre_sq[c]),
                    simd.splat_f64s(centre_sq[c + 1]),
                );
                let (c0, c1) = (simd.splat_f64s(c as f64), simd.splat_f64s((c + 1) as f64));
                for (((d, b), &x0), &x1) in bd_v.iter_mut().zip(bc_v.iter_mut()).zip(col0).zip(col1)
                {
                    let v0 = simd.mul_add_f64s(minus_two, x0, sq0);
                    let v1 = simd.mul_add_f64s(minus_two, x1, sq1);
                    let second = simd.less_than_f64s(v1, v0);
                    let v = simd.min_f64s(v1, v0);
                    let pc = simd.select_f64s(second, c1, c0);
                    let closer = simd.less_than_f64s(v, *d);
                    *d = simd.min_f64s(v, *d);
                    *b = simd.select_f64s(closer, pc, *b);
                }
                c += 2;
            }
            if c < k {
                let (col, _) = S::as_simd_f64s(&cols[c][i0..i0 + CHUNK]);
                let sq_v = simd.splat_f64s(centre_sq[c]);
                let c_v = simd.splat_f64s(c as f64);
                for ((d, b), &x) in bd_v.iter_mut().zip(bc_v.iter_mut()).zip(col) {
                    let v = simd.mul_add_f64s(minus_two, x, sq_v);
                    let closer = simd.less_than_f64s(v, *d);
                    *d = simd.min_f64s(v, *d);
                    *b = simd.select_f64s(closer, c_v, *b);
                }
            }
        }
        a.near[i0..i0 + CHUNK].copy_from_slice(&bd);
        a.near_c[i0..i0 + CHUNK].copy_from_slice(&bc);
        for (j, &b) in bc.iter().enumerate() {
            if b != a.label_f[i0 + j] {
                relabel(a, i0 + j, moved);
                changed = true;
            }
        }
    }
    for i in chunks * CHUNK..n {
        let (mut bd, mut bc) = (f64::INFINITY, 0usize);
        for (c, &sq) in centre_sq.iter().enumerate() {
            let v = sq - 2.0 * cols[c][i];
            if v < bd {
                (bd, bc) = (v, c);
            }
        }
        a.near[i] = bd;
        a.near_c[i] = bc as f64;
        if bc as f64 != a.label_f[i] {
            relabel(a, i, moved);
            changed = true;
        }
    }
    changed
}

/// Point `i` takes its arg-minimum's cluster; its old and new clusters have moved.
#[inline(always)]
fn relabel(a: &mut Assignment, i: usize, moved: &mut [bool]) {
    let b = a.near_c[i] as usize;
    if let Some(m) = moved.get_mut(a.labels[i]) {
        *m = true;
        a.count[a.labels[i]] -= 1;
    }
    moved[b] = true;
    a.count[b] += 1;
    a.labels[i] = b;
    a.label_f[i] = a.near_c[i];
}

/// `out[j] = Σ_{i ∈ members} x_padded[i][j]` for `j < w` (the rows padded to `w` entries,
/// row-major), summed in the order of `members` from `+0`, up to eight vectors of the row at a
/// time in registers.
#[inline(always)]
fn sum_rows<S: pulp::Simd>(
    simd: S,
    x_padded: &[f64],
    w: usize,
    members: &[usize],
    out: &mut [f64],
) {
    let lanes = S::F64_LANES;
    if !w.is_multiple_of(lanes) {
        out.fill(0.0);
        for &i in members {
            let row = &x_padded[i * w..(i + 1) * w];
            for (s, r) in out.iter_mut().zip(row) {
                *s += r;
            }
        }
        return;
    }
    let vectors = w / lanes;
    let mut v0 = 0;
    while v0 < vectors {
        let left = vectors - v0;
        let off = v0 * lanes;
        match left {
            1 => sum_block::<1, S>(simd, x_padded, w, off, members, out),
            2 => sum_block::<2, S>(simd, x_padded, w, off, members, out),
            3 => sum_block::<3, S>(simd, x_padded, w, off, members, out),
            4 => sum_block::<4, S>(simd, x_padded, w, off, members, out),
            5 => sum_block::<5, S>(simd, x_padded, w, off, members, out),
            6 => sum_block::<6, S>(simd, x_padded, w, off, members, out),
            7 => sum_block::<7, S>(simd, x_padded, w, off, members, out),
            _ => sum_block::<8, S>(simd, x_padded, w, off, members, out),
        }
        v0 += left.min(8);
    }
}

/// [`sum_rows`] for the `V` vectors of the rows from entry `off`.
#[inline(always)]
fn sum_block<const V: usize, S: pulp::Simd>(
    simd: S,
    x_padded: &[f64],
    w: usize,
    off: usize,
    members: &[usize],
    out: &mut [f64],
) {
    let lanes = S::F64_LANES;
    let mut acc = [simd.splat_f64s(0.0); V];
    for &i in members {
        let start = i * w + off;
        let (row, _) = S::as_simd_f64s(&x_padded[start..start + V * lanes]);
        for (a, &r) in acc.iter_mut().zip(row) {
            *a = simd.add_f64s(*a, r);
        }
    }
    let (dst, _) = S::as_mut_simd_f64s(&mut out[off..off + V * lanes]);
    dst.copy_from_slice(&acc);
}

/// Lloyd iterations from the centres `x[starts]`; `start` holds the products `X x_s` of the
/// starts `1..k` (from k-means++). A centre whose members did not change keeps its mean, bit
/// for bit (the same rows summed in the same order), so its column of `X Cᵀ` and its `‖c‖²`
/// are kept: only the moved centres' columns are recomputed. A centre's column stays where it
/// was computed ([`Column`]) until that place is needed again. `cross` and `due_cross`
/// (n × k each) are work arrays: every entry is written before it is read.
#[inline(always)]
fn lloyd<S: pulp::Simd>(
    simd: S,
    x: Rows<'_>,
    x_cols: &[f64],
    x_padded: &[f64],
    row_sq: &[f64],
    starts: &[usize],
    start: StartColumns<'_>,
    cross: &mut [f64],
    due_cross: &mut [f64],
    max_iterations: usize,
) -> Run {
    let (n, d, k) = (x.n, x.d, starts.len());
    let mut centres: Vec<f64> = starts.iter().flat_map(|&s| x.row(s).to_vec()).collect();
    let mut a = Assignment {
        near: vec![0.0; n],
        near_c: vec![0.0; n],
        labels: vec![usize::MAX; n],
        label_f: vec![-1.0; n],
        count: vec![0; k],
    };
    let mut dist = vec![0.0f64; n];
    let mut centre_sq = vec![0.0f64; k];
    let mut moved = vec![true; k];
    for (c, sq) in centre_sq.iter_mut().enumerate() {
        *sq = centres[c * d..(c + 1) * d].iter().map(|v| v * v).sum();
    }
    // Per centre: where its column of `X Cᵀ` is, and whether it moved since (the columns of
    // the starts 1..k came from k-means++).
    // (column 0 is computed in the first iteration, before it is read)
    let mut column: Vec<Column> = (0..k)
        .map(|c| if c == 0 { Column::Own } else { Column::Start })
        .collect();
    let mut column_due = vec![false; k];
    column_due[0] = true;
    let mut due: Vec<usize> = Vec::with_capacity(k);
    let mut due_centres = vec![0.0f64; d * k];
    // The members of every centre, centre by centre, in row order.
    let mut members = vec![0usize; n];
    let mut member_start = vec![0usize; k + 1];
    let mut fill = vec![0usize; k];
    // The members' sums of one moved centre (rows padded as in `x_padded`).
    let w = padded_width(d);
    let mut sums = vec![0.0f64; w];
    let mut iterations = 0;
    loop {
        // E-step: cross = X Cᵀ (the moved centres' columns), d²(i, c) = ‖x_i‖² + ‖c‖² − 2 x_i·c;
        // per point the first centre of the smallest distance (the centres in order, strict
        // comparison).
        due.clear();
        due.extend((0..k).filter(|&c| column_due[c]));
        if due.len() == k {
            products(simd, x_cols, n, d, &centres, cross);
            column.fill(Column::Own);
        } else if !due.is_empty() {
            // the columns still in `due_cross` that are kept move to their own place first
            for c in 0..k {
                if let (Column::Due(j), false) = (column[c], column_due[c]) {
                    cross[c * n..(c + 1) * n].copy_from_slice(&due_cross[j * n..(j + 1) * n]);
                    column[c] = Column::Own;
                }
            }
            for (j, &c) in due.iter().enumerate() {
                due_centres[j * d..(j + 1) * d].copy_from_slice(&centres[c * d..(c + 1) * d]);
                column[c] = Column::Due(j);
            }
            let m = due.len();
            products(simd, x_cols, n, d, &due_centres[..m * d], due_cross);
        }
        moved.fill(false);
        let cols: Vec<&[f64]> = (0..k)
            .map(|c| match column[c] {
                Column::Start => start.column(c, n),
                Column::Own => &cross[c * n..(c + 1) * n],
                Column::Due(j) => &due_cross[j * n..(j + 1) * n],
            })
            .collect();
        let changed = assign(simd, &cols, n, &centre_sq, &mut a, &mut moved);
        if !changed || iterations >= max_iterations {
            break;
        }
        iterations += 1;
        // M-step: means of the members, in row order; empty clusters take far points. Only the
        // moved centres are recomputed.
        if a.count.contains(&0) {
            for ((di, &near), r) in dist.iter_mut().zip(&a.near).zip(row_sq) {
                *di = (near + r).max(0.0);
            }
            relocate_empty(&mut a.labels, &mut a.count, &mut dist);
            for (f, &l) in a.label_f.iter_mut().zip(&a.labels) {
                *f = l as f64;
            }
            moved.fill(true);
        }
        // every cluster's members (no test per point: cheaper than skipping the unmoved)
        member_start[0] = 0;
        for c in 0..k {
            member_start[c + 1] = member_start[c] + a.count[c];
        }
        fill.copy_from_slice(&member_start[..k]);
        for (i, &l) in a.labels.iter().enumerate() {
            members[fill[l]] = i;
            fill[l] += 1;
        }
        for (c, &m) in a.count.iter().enumerate() {
            if !moved[c] {
                continue;
            }
            sum_rows(
                simd,
                x_padded,
                w,
                &members[member_start[c]..member_start[c + 1]],
                &mut sums,
            );
            let inv = 1.0 / m.max(1) as f64;
            for (v, s) in centres[c * d..(c + 1) * d].iter_mut().zip(&sums) {
                *v = s * inv;
            }
            centre_sq[c] = centres[c * d..(c + 1) * d].iter().map(|v| v * v).sum();
        }
        column_due.copy_from_slice(&moved);
    }
    for ((di, &near), r) in dist.iter_mut().zip(&a.near).zip(row_sq) {
        *di = (near + r).max(0.0);
    }
    Run {
        inertia: dist.iter().sum(),
        labels: a.labels,
        starts: starts.to_vec(),
        iterations,
    }
}

/// Where Lloyd keeps a centre's column of `X Cᵀ`: among the k-means++ products of the starts,
/// in its own column of the work array, or in a column of the last product of the moved
/// centres.
#[derive(Clone, Copy)]
enum Column {
    Start,
    Own,
    Due(usize),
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

    /// [`products`] under the run-time dispatch.
    struct Products<'a> {
        x_cols: &'a [f64],
        n: usize,
        d: usize,
        b: &'a [f64],
        out: &'a mut [f64],
    }

    impl pulp::WithSimd for Products<'_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, simd: S) {
            products(simd, self.x_cols, self.n, self.d, self.b, self.out);
        }
    }

    #[test]
    fn column_products_are_faers_bit_for_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        for d in 1..=COLUMN_PRODUCT_MAX_DEPTH + 16 {
            for (n, m) in [(1302, 5), (1302, 1), (61, 9), (16, 13), (3, 1), (97, 2)] {
                // values of many magnitudes and both signs, so that another order of the sums
                // would show in the last bits
                let value = |rng: &mut ChaCha8Rng| {
                    (rng.random::<f64>() - 0.5) * 2f64.powi(rng.random_range(-8..8))
                };
                let x_cols: Vec<f64> = (0..n * d).map(|_| value(&mut rng)).collect();
                let b: Vec<f64> = (0..d * m).map(|_| value(&mut rng)).collect();
                let mut want = vec![0.0f64; n * m];
                cross_products(&x_cols, n, d, &b, &mut want);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                let mut got = vec![f64::NAN; n * m];
                pulp::Arch::new().dispatch(Products {
                    x_cols: &x_cols,
                    n,
                    d,
                    b: &b,
                    out: &mut got,
                });
                assert_eq!(bits(&got), bits(&want), "n {n} d {d} m {m}");
                for j in 0..m {
                    let mut own = vec![f64::NAN; n];
                    column_product(
                        pulp::Scalar::new(),
                        &x_cols,
                        n,
                        &b[j * d..(j + 1) * d],
                        &mut own,
                    );
                    assert_eq!(
                        bits(&own),
                        bits(&want[j * n..(j + 1) * n]),
                        "scalar n {n} d {d}"
                    );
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
        start_cols: &'a [f64],
    }

    impl pulp::WithSimd for FastLloyd<'_> {
        type Output = Run;
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, simd: S) -> Run {
            // work arrays full of NaN: every entry must be written before it is read
            let nk = self.x.n * self.starts.len();
            lloyd(
                simd,
                self.x,
                self.x_cols,
                self.x_padded,
                self.row_sq,
                self.starts,
                StartColumns {
                    cols: self.start_cols,
                    restarts: 1,
                    r: 0,
                },
                &mut vec![f64::NAN; nk],
                &mut vec![f64::NAN; nk],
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

    /// [`assign`] under the run-time dispatch.
    struct Assign<'a> {
        cols: &'a [&'a [f64]],
        n: usize,
        sq: &'a [f64],
        a: &'a mut Assignment,
        moved: &'a mut [bool],
    }

    impl pulp::WithSimd for Assign<'_> {
        type Output = bool;
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, simd: S) -> bool {
            assign(simd, self.cols, self.n, self.sq, self.a, self.moved)
        }
    }

    /// [`sum_rows`] under the run-time dispatch.
    struct SumRows<'a> {
        x_padded: &'a [f64],
        w: usize,
        members: &'a [usize],
        out: &'a mut [f64],
    }

    impl pulp::WithSimd for SumRows<'_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, simd: S) {
            sum_rows(simd, self.x_padded, self.w, self.members, self.out);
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

    /// Restart `r`'s k-means++ starts and Lloyd from them, by the kept-columns Lloyd and by
    /// plain Lloyd: asserts the same labels, iterations and inertia bits, returns both.
    fn fast_and_plain_lloyd(rows: Rows<'_>, k: usize, seed: u64, r: usize) -> (Vec<usize>, Run) {
        let n = rows.n;
        let (row_sq, x_cols, x_padded) = (rows.row_sq(), rows.column_major(), rows.padded());
        let mut rng = [ChaCha8Rng::seed_from_u64(restart_seed(seed, r))];
        let mut start_cols = Vec::new();
        let mut trial_cross = vec![f64::NAN; n * plus_plus_trials(k)];
        let starts = plus_plus(
            pulp::Scalar::new(),
            rows,
            &x_cols,
            &row_sq,
            k,
            &mut rng,
            &mut start_cols,
            &mut trial_cross,
        )
        .remove(0);
        let fast = pulp::Arch::new().dispatch(FastLloyd {
            x: rows,
            x_cols: &x_cols,
            x_padded: &x_padded,
            row_sq: &row_sq,
            starts: &starts,
            start_cols: &start_cols,
        });
        let plain = lloyd_plain(rows, &row_sq, &starts, 100);
        assert_eq!(fast.labels, plain.labels);
        assert_eq!(fast.iterations, plain.iterations);
        assert_eq!(fast.inertia.to_bits(), plain.inertia.to_bits());
        (starts, fast)
    }

    #[test]
    fn lloyd_with_kept_columns_is_plain_lloyd_bit_for_bit() {
        for (n, d, k, seed) in [(600, 8, 8, 1), (900, 12, 12, 2), (400, 5, 9, 3)] {
            let x = unit_rows(n, d, seed);
            let rows = Rows { data: &x, n, d };
            for r in 0..4 {
                let (_, fast) = fast_and_plain_lloyd(rows, k, seed, r);
                assert!(fast.iterations > 2, "a test with kept columns");
            }
        }
    }

    #[test]
    fn lloyd_relocating_empty_clusters_is_plain_lloyd_bit_for_bit() {
        // 80 rows at 4 places and 6 clusters: k-means++ repeats a place, one of two equal
        // centres is left empty and takes a far point
        let (n, d, k) = (80, 3, 6);
        let places = unit_rows(4, d, 5);
        let x: Vec<f64> = (0..n)
            .flat_map(|i| places[(i * 7 % 4) * d..(i * 7 % 4 + 1) * d].to_vec())
            .collect();
        let rows = Rows { data: &x, n, d };
        for r in 0..3 {
            let (starts, fast) = fast_and_plain_lloyd(rows, k, 8, r);
            // the repeated starts leave two clusters empty in every assignment; each takes a
            // point in every M-step, so Lloyd relocates up to the iteration cap
            assert_eq!(starts[4..], [0, 0], "k-means++ repeats a place: {starts:?}");
            assert_eq!(fast.iterations, 100);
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
    fn grouped_potentials_are_the_plain_ones() {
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
            }
        }
    }

    /// The plain arg-min: per point the first centre of the smallest `sq[c] − 2 cross[c][i]`.
    fn arg_min_plain(cross: &[f64], n: usize, sq: &[f64], i: usize) -> (f64, usize) {
        let (mut bd, mut bc) = (f64::INFINITY, 0);
        for (c, &s) in sq.iter().enumerate() {
            let v = s - 2.0 * cross[c * n + i];
            if v < bd {
                (bd, bc) = (v, c);
            }
        }
        (bd, bc)
    }

    #[test]
    fn assignment_is_the_plain_arg_min() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        // values on a coarse grid, so that ties between centres are common
        let grid = |rng: &mut ChaCha8Rng| (rng.random_range(0..6u32) as f64) * 0.25;
        for n in [1, 5, 15, 16, 17, 33, 64, 100, 1302] {
            for k in [1, 2, 3, 7, 21] {
                let mut cross: Vec<f64> = (0..n * k).map(|_| grid(&mut rng)).collect();
                let mut sq: Vec<f64> = (0..k).map(|_| grid(&mut rng)).collect();
                let mut a = Assignment {
                    near: vec![0.0; n],
                    near_c: vec![0.0; n],
                    labels: vec![usize::MAX; n],
                    label_f: vec![-1.0; n],
                    count: vec![0; k],
                };
                for step in 0..4 {
                    let before = a.labels.clone();
                    let mut moved = vec![false; k];
                    let cols: Vec<&[f64]> = cross.chunks_exact(n).collect();
                    let changed = pulp::Arch::new().dispatch(Assign {
                        cols: &cols,
                        n,
                        sq: &sq,
                        a: &mut a,
                        moved: &mut moved,
                    });
                    let mut want_moved = vec![false; k];
                    for i in 0..n {
                        let (bd, bc) = arg_min_plain(&cross, n, &sq, i);
                        assert_eq!(
                            (a.near[i].to_bits(), a.labels[i], a.near_c[i], a.label_f[i]),
                            (bd.to_bits(), bc, bc as f64, bc as f64),
                            "n {n} k {k} step {step} point {i}"
                        );
                        if before[i] != bc {
                            if before[i] < k {
                                want_moved[before[i]] = true;
                            }
                            want_moved[bc] = true;
                        }
                    }
                    assert_eq!(moved, want_moved);
                    assert_eq!(changed, before != a.labels);
                    let mut count = vec![0; k];
                    a.labels.iter().for_each(|&l| count[l] += 1);
                    assert_eq!(a.count, count);
                    // new values for some centres
                    for c in 0..k {
                        if rng.random_range(0..3u32) == 0 {
                            sq[c] = grid(&mut rng);
                            for v in &mut cross[c * n..(c + 1) * n] {
                                *v = grid(&mut rng);
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn member_sums_are_the_plain_sums_in_row_order() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        for w in [4, 8, 12, 24, 32, 36, 64] {
            let n = 50;
            let x: Vec<f64> = (0..n * w).map(|_| rng.random::<f64>() - 0.5).collect();
            let members: Vec<usize> = (0..n).filter(|_| rng.random::<f64>() < 0.6).collect();
            let mut out = vec![f64::NAN; w];
            pulp::Arch::new().dispatch(SumRows {
                x_padded: &x,
                w,
                members: &members,
                out: &mut out,
            });
            let mut plain = vec![0.0f64; w];
            for &i in &members {
                for j in 0..w {
                    plain[j] += x[i * w + j];
                }
            }
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&out), bits(&plain), "w {w}");
            let mut scalar = vec![f64::NAN; w];
            sum_rows(pulp::Scalar::new(), &x, w, &members, &mut scalar);
            assert_eq!(bits(&scalar), bits(&plain), "w {w}");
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
        let one = on(1);
        assert_eq!(one, on(2));
        assert_eq!(one, on(4));
    }

    /// [`first_distances`] under the run-time dispatch.
    struct FirstDistances<'a> {
        x: Rows<'a>,
        x_cols: &'a [f64],
        first: usize,
        out: &'a mut [f64],
    }

    impl pulp::WithSimd for FirstDistances<'_> {
        type Output = ();
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, simd: S) {
            first_distances(simd, self.x, self.x_cols, self.first, self.out);
        }
    }

    #[test]
    fn first_distances_are_the_plain_ones() {
        for (n, d) in [(1, 3), (7, 21), (64, 5), (1302, 21)] {
            let x = unit_rows(n, d, n as u64 + 3);
            let rows = Rows { data: &x, n, d };
            let x_cols = rows.column_major();
            for first in [0, n / 2, n - 1] {
                let mut out = vec![f64::NAN; n];
                pulp::Arch::new().dispatch(FirstDistances {
                    x: rows,
                    x_cols: &x_cols,
                    first,
                    out: &mut out,
                });
                for (i, o) in out.iter().enumerate() {
                    let plain = dist_sq(rows.row(i), rows.row(first));
                    assert_eq!(o.to_bits(), plain.to_bits(), "n {n} d {d} row {i}");
                }
            }
        }
    }

    #[test]
    fn plus_plus_for_a_group_is_plus_plus_for_each() {
        // five candidates per centre: alone, faer's product of four and the own column
        // product of the fifth; in the group, faer's product of twenty
        let (n, d, k) = (300, 21, 21);
        let x = unit_rows(n, d, 21);
        let rows = Rows { data: &x, n, d };
        let (row_sq, x_cols) = (rows.row_sq(), rows.column_major());
        let trials = plus_plus_trials(k);
        let rng = |r: usize| ChaCha8Rng::seed_from_u64(restart_seed(4, r));
        let g = 4;
        let mut rngs: Vec<ChaCha8Rng> = (0..g).map(rng).collect();
        let mut group_cols = Vec::new();
        let mut trial_cross = vec![f64::NAN; n * g * trials];
        let group = plus_plus(
            pulp::Scalar::new(),
            rows,
            &x_cols,
            &row_sq,
            k,
            &mut rngs,
            &mut group_cols,
            &mut trial_cross,
        );
        for r in 0..g {
            let mut start_cols = Vec::new();
            let mut trial_cross = vec![f64::NAN; n * trials];
            let alone = plus_plus(
                pulp::Scalar::new(),
                rows,
                &x_cols,
                &row_sq,
                k,
                &mut [rng(r)],
                &mut start_cols,
                &mut trial_cross,
            );
            assert_eq!(alone[0], group[r]);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let (alone, group) = (
                StartColumns {
                    cols: &start_cols,
                    restarts: 1,
                    r: 0,
                },
                StartColumns {
                    cols: &group_cols,
                    restarts: g,
                    r,
                },
            );
            for s in 1..k {
                assert_eq!(
                    bits(alone.column(s, n)),
                    bits(group.column(s, n)),
                    "start {s}"
                );
            }
        }
    }
}
