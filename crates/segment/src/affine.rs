//! Motion segmentation of affine tracks without cameras: the robust shape-interaction matrix
//! (RSIM, Ji, Salzmann & Li, ICCV 2015) for the initial labels, then k-subspaces refinement
//! with a χ² test at the measured noise.
//!
//! Under an affine camera the `2F`-vector of a point's image coordinates over the frames lies
//! in a subspace of dimension ≤ 4 that belongs to its rigid body (Costeira & Kanade), so a
//! trajectory matrix `W` (2F × P) of k bodies has rank ≤ 4k and its columns lie on a union of
//! k subspaces.
//!
//! **RSIM** (step 1, [`rsim_labels`]): with `W = U Σ Vᵀ`, for a candidate rank `r` the rows
//! `ṽ_p` of `V_r` (P × r) are normalized to unit length and the affinity is
//! `A_pq = |ṽ_pᵀ ṽ_q|^{2α}` (we use RSIM's α = 2, the fourth power). The plain shape
//! interaction matrix `V_r V_rᵀ` is block diagonal for independent noise-free subspaces; the
//! row normalization removes the bias toward long tracks and the power suppresses the small
//! cross-body values that noise leaves. The normalized Laplacian's k smallest eigenvectors,
//! rows normalized, are clustered by k-means (Ng, Jordan & Weiss). The rank is not known
//! (degenerate bodies have rank 2 or 3, articulated bodies share directions), so every
//! `r ∈ [k + 1, 4k]` is tried and the one with the lowest `Ncut_r / (λ_{k+1,r} − λ_{k,r})`
//! kept: a good rank gives a small normalized cut of its own clustering and a large eigengap
//! after the k-th eigenvalue of the normalized Laplacian (RSIM's criterion combines the same
//! two quantities).
//!
//! **The count** (`k = auto`, [`auto_count`]): the noise σ and the rank `r̂` the matrix
//! supports are measured from the singular values ([`NoiseRank`]; σ² the residual of the
//! rank-`r̂` approximation per degree of freedom, `r̂` the eigenvalues above the 1 %
//! Tracy–Widom edge of that noise); `k ≤ min(k_max, r̂ − 1)` and RSIM's ranks `≤ r̂`. With
//! [`CountMethod::Spectral`] (the default) the same spectral score is minimized over the counts
//! too; with [`CountMethod::Residual`] `k` grows while the geometric AIC of the refined
//! k-subspaces' residuals at σ falls (RSIM's labels and every split of the `k − 1` model as
//! starts). The second is right on synthetic affine scenes and over-counts on real video,
//! whose residuals are not white (`docs/method/segment.md`, section 6, "Auto count").
//!
//! **Refinement** (step 2, [`refine`]): k-subspaces. Each segment's subspace is fitted (its
//! leading 4 left singular vectors) and every labeled point goes to the segment that explains
//! it best, until nothing moves. The noise σ per coordinate is measured once, as the median of
//! the start points' own residuals per degree of freedom (divided by the median of `χ²_ν/ν`);
//! a point outside the start set is placed only when its best segment passes the χ² test at
//! level [`crate::Params::refine_alpha`] (Bonferroni over the segments).
//!
//! **Missing data** ([`segment`]): when the tracks have gaps, RSIM runs on the frame window
//! `[a, b)` (at least [`crate::Params::min_common_frames`] frames) that maximizes the number
//! of observed entries of the points seen in all of it (`points × frames`), the *core*; every
//! other point with enough sightings joins, in the refinement's first round, the segment whose
//! subspace explains its observed entries best, and from then on all points are refined
//! alike. A segment's subspace is fitted to its members' observed entries by alternating
//! least squares (the unobserved entries imputed from the current fit).

use crate::spectral::{dense_symmetric_eigen, kmeans_labels, smallest_eigen};
use crate::{CountMethod, Error, Params, SegmentCount, graph::Graph};
use asfm_types::stats::{chi2_median_ratio, chi2_quantile};
use asfm_types::{Observations, Segmentation};
use faer::Mat;
use rayon::prelude::*;

/// The power `2α` of the row-normalized shape interaction matrix (RSIM's α = 2).
pub(crate) const RSIM_POWER: i32 = 4;

/// Column-major tracks with a mask: `values[p * rows + i]`, `seen[p * rows + i]` (the `u` rows
/// `0..F`, then the `v` rows `F..2F`).
#[derive(Debug, Clone)]
pub(crate) struct Tracks {
    pub(crate) rows: usize,
    pub(crate) n: usize,
    pub(crate) values: Vec<f64>,
    pub(crate) seen: Vec<bool>,
}

impl Tracks {
    fn col(&self, p: usize) -> &[f64] {
        &self.values[p * self.rows..(p + 1) * self.rows]
    }
    fn mask(&self, p: usize) -> &[bool] {
        &self.seen[p * self.rows..(p + 1) * self.rows]
    }
}

/// What [`rsim_labels`] chose.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RsimChoice {
    /// Labels `0..k`, one per column.
    pub(crate) labels: Vec<usize>,
    /// The chosen rank of `V_r`.
    pub(crate) rank: usize,
    /// The number of segments (given, or chosen with `auto`).
    pub(crate) k: usize,
    /// The score `Ncut / (λ_{k+1} − λ_k)` of the choice.
    pub(crate) score: f64,
}

/// The eigenvalues (descending, clamped at 0) and eigenvectors (column `rows − 1 − j` for the
/// j-th largest) of `W Wᵀ` of a complete `rows × n` matrix.
fn gram_eigen(t: &Tracks) -> Result<(Vec<f64>, Mat<f64>), Error> {
    let g = gram(&t.values, t.rows, t.n);
    let (vals, vecs) = dense_symmetric_eigen(g.as_ref())?;
    let desc = vals.iter().rev().map(|v| v.max(0.0)).collect();
    Ok((desc, vecs))
}

/// The leading right singular vectors of a complete `rows × n` matrix (n × m, column j for
/// the j-th largest singular value), `m ≤ max_rank`, dropping numerically null directions.
fn right_singular_vectors(t: &Tracks, eigen: &(Vec<f64>, Mat<f64>), max_rank: usize) -> Mat<f64> {
    let rows = t.rows;
    // W Wᵀ is rows × rows (2F × 2F, small); V = Wᵀ U Σ⁻¹.
    let (desc, vecs) = eigen;
    let top = desc.first().copied().unwrap_or(0.0);
    let tol = top * 1e-13 * rows.max(t.n) as f64;
    let m = desc
        .iter()
        .take(max_rank.min(t.n))
        .take_while(|&&v| v > tol && v > 0.0)
        .count();
    let mut v = Mat::<f64>::zeros(t.n, m);
    for j in 0..m {
        let col = rows - 1 - j;
        let s = desc[j].sqrt();
        for p in 0..t.n {
            let c = t.col(p);
            v[(p, j)] = (0..rows).map(|a| vecs[(a, col)] * c[a]).sum::<f64>() / s;
        }
    }
    v
}

/// The upper 1 % quantile of the Tracy–Widom law of order 1 (Johnstone 2001, table 1): the
/// largest eigenvalue of a white Wishart matrix exceeds `μ + 2.02 s` with probability 1 %.
const TRACY_WIDOM_1PCT: f64 = 2.02;

/// The noise of a complete matrix and the rank it supports at that noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseRank {
    /// σ per image coordinate, pixels: `√(Σ_{i>r} λ_i / ((rows − r)(n − r)))`, the residual of
    /// the best rank-`r` approximation per degree of freedom.
    pub sigma_px: f64,
    /// The number of eigenvalues of `W Wᵀ` above the largest one that noise of that σ gives at
    /// the 1 % level (Johnstone's centring and scale of the Tracy–Widom law on the
    /// `(rows − r) × (n − r)` complement).
    pub rank: usize,
}

/// The rank a complete `rows × n` matrix supports and its noise, from the eigenvalues of `W Wᵀ`
/// (descending). A fixed point from `r = 0`: σ² from the residual beyond `r`, then `r` = the
/// count of eigenvalues above the 1 % Tracy–Widom edge of noise of that σ on the complement,
/// until `r` stops growing (σ² only falls as `r` grows, so it ends).
fn noise_and_rank(desc: &[f64], rows: usize, n: usize) -> NoiseRank {
    let m = rows.min(n).min(desc.len());
    if m == 0 {
        return NoiseRank {
            sigma_px: 0.0,
            rank: 0,
        };
    }
    let tail = |r: usize| -> f64 {
        let s: f64 = desc[r..m].iter().sum();
        s / ((rows - r) * (n - r)).max(1) as f64
    };
    let edge = |r: usize, s2: f64| -> f64 {
        let a = ((n - r) as f64 - 1.0).max(1.0).sqrt();
        let b = ((rows - r) as f64).max(1.0).sqrt();
        s2 * ((a + b).powi(2) + TRACY_WIDOM_1PCT * (a + b) * (1.0 / a + 1.0 / b).cbrt())
    };
    let mut r = 0;
    while r + 1 < m {
        let s2 = tail(r);
        let above = desc[..m - 1]
            .iter()
            .take_while(|&&l| l > edge(r, s2))
            .count();
        if above <= r {
            break;
        }
        r = above;
    }
    NoiseRank {
        sigma_px: tail(r).sqrt(),
        rank: r,
    }
}

/// The RSIM affinity graph of the first `r` columns of `v` (rows normalized, `|cos|^4`), dense
/// (every pair) up to `dense_max_points` columns, else each point's `keep` strongest pairs.
fn rsim_graph(v: &Mat<f64>, r: usize, keep: usize, dense_max_points: usize) -> Graph {
    let n = v.nrows();
    let mut x = vec![0.0f64; n * r];
    for p in 0..n {
        let row = &mut x[p * r..(p + 1) * r];
        for (j, e) in row.iter_mut().enumerate() {
            *e = v[(p, j)];
        }
        let norm = row.iter().map(|e| e * e).sum::<f64>().sqrt();
        if norm > 0.0 {
            row.iter_mut().for_each(|e| *e /= norm);
        }
    }
    let weight = |p: usize, q: usize| -> f64 {
        let c: f64 = x[p * r..(p + 1) * r]
            .iter()
            .zip(&x[q * r..(q + 1) * r])
            .map(|(a, b)| a * b)
            .sum();
        c.abs().powi(RSIM_POWER)
    };
    if n <= dense_max_points {
        let rows: Vec<Vec<(usize, f64)>> = (0..n)
            .into_par_iter()
            .map(|p| {
                (0..n)
                    .filter(|&q| q != p)
                    .map(|q| (q, weight(p, q)))
                    .collect()
            })
            .collect();
        Graph::from_dense_rows(rows)
    } else {
        let lists: Vec<Vec<(usize, f64)>> = (0..n)
            .into_par_iter()
            .map(|p| {
                let mut row: Vec<(usize, f64)> = (0..n)
                    .filter(|&q| q != p)
                    .map(|q| (q, weight(p, q)))
                    .collect();
                let cmp =
                    |a: &(usize, f64), b: &(usize, f64)| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0));
                if row.len() > keep {
                    row.select_nth_unstable_by(keep - 1, cmp);
                    row.truncate(keep);
                }
                row
            })
            .collect();
        Graph::from_edge_lists(&lists)
    }
}

/// `Σ_c cut(c)/vol(c)` of labels `0..k` on a graph.
fn ncut(graph: &Graph, labels: &[usize], k: usize) -> f64 {
    let mut cut = vec![0.0f64; k];
    let mut vol = vec![0.0f64; k];
    for i in 0..graph.nodes() {
        let (cols, w) = graph.row(i);
        for (j, wij) in cols.iter().zip(w) {
            vol[labels[i]] += wij;
            if labels[*j] != labels[i] {
                cut[labels[i]] += wij;
            }
        }
    }
    cut.iter()
        .zip(&vol)
        .map(|(c, v)| if *v > 0.0 { c / v } else { 1.0 })
        .sum()
}

/// RSIM labels for every `k ∈ [k_lo, k_hi]` (`k_lo ≥ 2`) over the given ranks of `v`: for each
/// `k` the lowest `Ncut / (λ_{k+1} − λ_k)` among the ranks `r ∈ [k + 1, 4k]` (or the only rank
/// there is). Indexed by `k`; `None` where no rank gave a connected graph.
fn rsim_per_k(
    v: &Mat<f64>,
    k_lo: usize,
    k_hi: usize,
    ranks: &[usize],
    params: &Params,
) -> Result<Vec<Option<RsimChoice>>, Error> {
    let n = v.nrows();
    let max_rank = v.ncols();
    let keep = params.neighbours.max(10 * k_hi).min(n - 1);
    let mut best: Vec<Option<RsimChoice>> = vec![None; k_hi + 1];
    for &r in ranks {
        let graph = rsim_graph(v, r, keep, AFFINE_DENSE_MAX_POINTS);
        if (0..n).any(|i| graph.degree(i) <= 0.0) {
            continue;
        }
        let nev = (k_hi + 1).min(n);
        let (lambdas, vecs) = smallest_eigen(&graph, nev, params.dense_eigen_max, params.seed)?;
        for kk in k_lo.max(2)..=k_hi {
            // every k whose rank range [k + 1, 4k] holds r (or the only rank there is)
            if kk >= lambdas.len() || (r < kk + 1 && r != max_rank) || r > 4 * kk {
                continue;
            }
            let labels = kmeans_labels(
                vecs.subcols(0, kk),
                kk,
                params.kmeans_restarts,
                params.kmeans_max_iterations,
                params.seed,
            )?;
            let gap = (lambdas[kk] - lambdas[kk - 1]).max(1e-12);
            let score = ncut(&graph, &labels, kk) / gap;
            if best[kk].as_ref().is_none_or(|b| score < b.score) {
                best[kk] = Some(RsimChoice {
                    labels,
                    rank: r,
                    k: kk,
                    score,
                });
            }
        }
    }
    Ok(best)
}

/// Step 1 with the count given: RSIM labels of the columns of a complete matrix, the rank
/// chosen by the lowest `Ncut / (λ_{k+1} − λ_k)` over `r ∈ [k + 1, 4k]`.
pub(crate) fn rsim_labels(t: &Tracks, k: usize, params: &Params) -> Result<RsimChoice, Error> {
    let n = t.n;
    let k = k.min(n);
    if n == 0 {
        return Ok(RsimChoice {
            labels: Vec::new(),
            rank: 0,
            k: 0,
            score: 0.0,
        });
    }
    if k <= 1 || n <= 2 {
        return Ok(RsimChoice {
            labels: vec![0; n],
            rank: 0,
            k: 1,
            score: 0.0,
        });
    }
    let eigen = gram_eigen(t)?;
    let v = right_singular_vectors(t, &eigen, 4 * k);
    let max_rank = v.ncols();
    if max_rank == 0 {
        return Err(Error::InvalidInput {
            what: "the trajectory matrix is zero".into(),
        });
    }
    let mut ranks: Vec<usize> = (k + 1..=(4 * k).min(max_rank)).collect();
    if ranks.is_empty() {
        ranks.push(max_rank);
    }
    rsim_per_k(&v, k, k, &ranks, params)?
        .pop()
        .flatten()
        .ok_or_else(|| Error::Numerical {
            what: format!("no rank gave a connected RSIM affinity graph on {n} tracks"),
        })
}

/// One candidate count of [`auto_count`]: the RSIM labels for `k`, refined by k-subspaces, and
/// the residuals of the refined subspaces.
#[derive(Debug, Clone, PartialEq)]
pub struct CountStep {
    /// The candidate count.
    pub k: usize,
    /// The RSIM rank for this `k` (0 for `k = 1`).
    pub rank: usize,
    /// The segments left after the refinement with more than 4 members (a subspace each).
    pub segments: usize,
    /// `Σ_p` of each point's squared residual to its segment's 4-dimensional subspace, px².
    pub rss: f64,
    /// The weakest separation between two of its segments: over the pairs, the median over
    /// the smaller segment's tracks of (residual to the pair's joint subspace)² / (residual to
    /// its own)²; infinite with fewer than two segments.
    pub separation: f64,
    /// Each track's squared residual to its segment's subspace, px².
    pub residuals: Vec<f64>,
    /// The RSIM labels `0..k` before the refinement, one per track.
    pub rsim_labels: Vec<usize>,
    /// The refined labels `0..k`, one per track.
    pub labels: Vec<usize>,
}

/// What [`auto_count`] measured and chose.
#[derive(Debug, Clone, PartialEq)]
pub struct CountEvidence {
    /// Rows (`2F`) and columns (tracks) of the complete matrix the count is chosen on.
    pub rows: usize,
    /// Tracks of the complete matrix.
    pub tracks: usize,
    /// The noise and the rank the matrix supports at it.
    pub noise: NoiseRank,
    /// The count the spectral score `Ncut / (λ_{k+1} − λ_k)` chooses among `2..=k_cap` (1 when
    /// there is no candidate).
    pub spectral: usize,
    /// The largest count considered: `min(k_max, rank − 1, tracks / 5)`, at least 1.
    pub k_cap: usize,
    /// The candidates evaluated, `k = 1, 2, …` in order.
    pub steps: Vec<CountStep>,
    /// The chosen count (`steps[chosen − 1]`).
    pub chosen: usize,
}

impl CountEvidence {
    /// One line for the segmentation's method text: the noise, the rank, the cap and each
    /// candidate's description length relative to `k = 1`.
    pub fn summary(&self) -> String {
        let base = self.steps.first().map_or(0.0, |s| self.gaic(s));
        let steps: Vec<String> = self
            .steps
            .iter()
            .map(|s| format!("{}:{:.0}", s.k, self.gaic(s) - base))
            .collect();
        format!(
            " auto: noise={:.3}px rank={} k_cap={} spectral={} gaic=[{}] chosen={}",
            self.noise.sigma_px,
            self.noise.rank,
            self.k_cap,
            self.spectral,
            steps.join(" "),
            self.chosen
        )
    }

    /// The parameters of one segment's subspace: a 4-dimensional subspace of `R^{2F}` has
    /// `4 (2F − 4)` (its point on the Grassmannian).
    pub fn subspace_parameters(&self) -> f64 {
        (BODY_DIM * self.rows.saturating_sub(BODY_DIM)) as f64
    }

    /// The description length of a step in units of `σ²`, up to a constant:
    /// `RSS / σ² + m ln(2F · P)` with `m` the parameters of its subspaces (BIC, the
    /// two-part MDL code; the per-point coefficients are the same for every `k`).
    pub fn bic(&self, step: &CountStep) -> f64 {
        self.penalized(step, ((self.rows * self.tracks).max(2) as f64).ln())
    }

    /// The geometric AIC of a step (Kanatani 1998; for subspace separation, Kanatani 2001):
    /// `RSS / σ² + 2 m`, `m` the parameters of its subspaces. The criterion of
    /// [`crate::CountMethod::Residual`].
    pub fn gaic(&self, step: &CountStep) -> f64 {
        self.penalized(step, 2.0)
    }

    /// `RSS / σ² + m · per_parameter`.
    fn penalized(&self, step: &CountStep, per_parameter: f64) -> f64 {
        let s2 = (self.noise.sigma_px * self.noise.sigma_px).max(f64::MIN_POSITIVE);
        let m = step.segments.max(1) as f64 * self.subspace_parameters();
        step.rss / s2 + m * per_parameter
    }
}

/// Step 1 with `k = auto`: the count by model selection on the refined subspaces' residuals.
/// The noise σ and the rank `r̂` the matrix supports are measured once ([`noise_and_rank`]);
/// `k` runs over `1..=min(k_max, r̂ − 1)`, each with its RSIM labels (ranks `k + 1..=min(4k,
/// r̂)`) refined by k-subspaces, and the first `k` whose successor does not lower the
/// geometric AIC ([`CountEvidence::gaic`]) is kept. With `all` every candidate is
/// evaluated (the study in `examples/auto_count.rs`); the choice is the same.
pub(crate) fn auto_count(t: &Tracks, params: &Params, all: bool) -> Result<CountEvidence, Error> {
    let n = t.n;
    let eigen = gram_eigen(t)?;
    let noise = noise_and_rank(&eigen.0, t.rows, n);
    let k_cap = params
        .k_max
        .min(noise.rank.saturating_sub(1))
        .min(n / (BODY_DIM + 1))
        .max(1);
    let mut evidence = CountEvidence {
        rows: t.rows,
        tracks: n,
        noise,
        spectral: 1,
        k_cap,
        steps: Vec::new(),
        chosen: 1,
    };
    let one = count_step(t, vec![0; n], 1, 0, params)?;
    evidence.steps.push(one);
    if k_cap < 2 || n <= 2 {
        return Ok(evidence);
    }
    let v = right_singular_vectors(t, &eigen, noise.rank.min(4 * k_cap).max(3));
    let ranks: Vec<usize> = (3..=v.ncols()).collect();
    let rsim = rsim_per_k(&v, 2, k_cap, &ranks, params)?;
    let spectral = rsim
        .iter()
        .flatten()
        .min_by(|a, b| a.score.total_cmp(&b.score).then(a.k.cmp(&b.k)))
        .cloned();
    evidence.spectral = spectral.as_ref().map_or(1, |c| c.k);
    if params.count == CountMethod::Spectral && !all {
        if let Some(choice) = spectral {
            let k = choice.k;
            let step = count_step(t, choice.labels, k, choice.rank, params)?;
            evidence.steps.push(step);
            evidence.chosen = k;
        }
        return Ok(evidence);
    }
    let mut best = evidence.gaic(&evidence.steps[0]);
    let mut prev = evidence.steps[0].clone();
    let mut stopped = false;
    for (k, choice) in rsim.into_iter().enumerate().skip(2) {
        // The k-subspaces optimum for this k from several starts: RSIM's labels for k, and
        // every segment of the k − 1 model split in two by RSIM; the lowest RSS is kept.
        let mut starts: Vec<(Vec<usize>, usize)> = Vec::new();
        if let Some(choice) = choice {
            starts.push((choice.labels, choice.rank));
        }
        starts.extend(split_starts(t, &prev, k, params)?);
        let mut step: Option<CountStep> = None;
        for (labels, rank) in starts {
            let candidate = count_step(t, labels, k, rank, params)?;
            if step.as_ref().is_none_or(|s| candidate.rss < s.rss) {
                step = Some(candidate);
            }
        }
        let Some(step) = step else { break };
        let score = evidence.gaic(&step);
        if !stopped && score < best {
            best = score;
            evidence.chosen = k;
            prev = step.clone();
        } else {
            stopped = true;
        }
        evidence.steps.push(step);
        if stopped && !all {
            break;
        }
    }
    if params.count == CountMethod::Spectral {
        // `all` with the spectral count: every candidate evaluated, the spectral one chosen.
        evidence.chosen = evidence.spectral;
    }
    Ok(evidence)
}

/// Starts for `k` segments from the `k − 1` model `prev`: each of its segments with at least
/// `2 (4 + 1)` members split in two by RSIM on its own tracks (the second half gets the
/// label `k − 1`).
fn split_starts(
    t: &Tracks,
    prev: &CountStep,
    k: usize,
    params: &Params,
) -> Result<Vec<(Vec<usize>, usize)>, Error> {
    let mut out = Vec::new();
    for c in 0..k - 1 {
        let members: Vec<usize> = (0..t.n).filter(|&p| prev.labels[p] == c).collect();
        if members.len() < 2 * (BODY_DIM + 1) {
            continue;
        }
        let sub = subset(t, &members);
        let halves = rsim_labels(&sub, 2, params)?;
        if halves.k < 2 {
            continue;
        }
        let mut labels = prev.labels.clone();
        for (&p, &h) in members.iter().zip(&halves.labels) {
            if h == 1 {
                labels[p] = k - 1;
            }
        }
        out.push((labels, halves.rank));
    }
    Ok(out)
}

/// The columns `members` of `t`.
fn subset(t: &Tracks, members: &[usize]) -> Tracks {
    let mut values = Vec::with_capacity(members.len() * t.rows);
    let mut seen = Vec::with_capacity(members.len() * t.rows);
    for &p in members {
        values.extend_from_slice(t.col(p));
        seen.extend_from_slice(t.mask(p));
    }
    Tracks {
        rows: t.rows,
        n: members.len(),
        values,
        seen,
    }
}

/// Refine `labels` (`0..k`) by k-subspaces and measure the refined subspaces' residuals.
fn count_step(
    t: &Tracks,
    labels: Vec<usize>,
    k: usize,
    rank: usize,
    params: &Params,
) -> Result<CountStep, Error> {
    let start: Vec<Option<usize>> = labels.iter().copied().map(Some).collect();
    let refined = refine(t, &start, k, params)?;
    let rsim_labels = labels;
    let labels: Vec<usize> = refined.labels.iter().map(|l| l.unwrap_or(0)).collect();
    let members: Vec<Vec<usize>> = (0..k)
        .map(|c| (0..t.n).filter(|&p| labels[p] == c).collect())
        .collect();
    let bases: Vec<Option<Vec<f64>>> = members
        .par_iter()
        .map(|m| {
            if m.len() <= BODY_DIM {
                return Ok(None);
            }
            fit_subspace(t, m, BODY_DIM).map(Some)
        })
        .collect::<Result<_, Error>>()?;
    let segments = bases.iter().filter(|b| b.is_some()).count();
    // Each point against its own subspace, or the best one where its own has too few members.
    let r2: Vec<f64> = (0..t.n)
        .into_par_iter()
        .map(|p| {
            let res = |b: &Vec<f64>| residual(b, t.rows, BODY_DIM, t.col(p), t.mask(p)).0;
            match &bases[labels[p]] {
                Some(b) => res(b),
                None => bases
                    .iter()
                    .flatten()
                    .map(res)
                    .fold(f64::INFINITY, f64::min),
            }
        })
        .collect();
    let rss = r2.iter().sum();
    let mut separation = f64::INFINITY;
    for a in 0..k {
        for b in a + 1..k {
            if bases[a].is_none() || bases[b].is_none() {
                continue;
            }
            let union: Vec<usize> = members[a].iter().chain(&members[b]).copied().collect();
            let joint = fit_subspace(t, &union, BODY_DIM)?;
            let small = if members[a].len() <= members[b].len() {
                a
            } else {
                b
            };
            let mut ratios: Vec<f64> = members[small]
                .iter()
                .map(|&p| {
                    let j = residual(&joint, t.rows, BODY_DIM, t.col(p), t.mask(p)).0;
                    j / r2[p].max(f64::MIN_POSITIVE)
                })
                .collect();
            ratios.sort_by(f64::total_cmp);
            separation = separation.min(ratios[ratios.len() / 2]);
        }
    }
    Ok(CountStep {
        k,
        rank,
        segments,
        rss,
        separation,
        residuals: r2,
        rsim_labels,
        labels,
    })
}

/// Up to this many tracks the RSIM graph keeps every pair (16 bytes an edge: 2 000 tracks take
/// 64 MB); above, every track keeps its strongest pairs only (memory, not quality: at the
/// fourth power the dropped weights are small).
pub(crate) const AFFINE_DENSE_MAX_POINTS: usize = 3000;

/// An orthonormal basis (rows × d, column-major) of a segment's subspace fitted to the observed
/// entries of its members: complete data by the leading left singular vectors; with gaps by
/// alternating least squares from that start (the members' unobserved entries filled by the
/// current fit).
fn fit_subspace(t: &Tracks, members: &[usize], dim: usize) -> Result<Vec<f64>, Error> {
    let rows = t.rows;
    let d = dim.min(members.len()).max(1);
    // Filled columns: unobserved entries start at the member mean of that row.
    let mut filled: Vec<f64> = Vec::with_capacity(rows * members.len());
    let mut row_mean = vec![0.0f64; rows];
    let mut row_count = vec![0usize; rows];
    for &p in members {
        for (i, (&x, &s)) in t.col(p).iter().zip(t.mask(p)).enumerate() {
            if s {
                row_mean[i] += x;
                row_count[i] += 1;
            }
        }
    }
    for i in 0..rows {
        row_mean[i] /= row_count[i].max(1) as f64;
    }
    for &p in members {
        for (i, (&x, &s)) in t.col(p).iter().zip(t.mask(p)).enumerate() {
            filled.push(if s { x } else { row_mean[i] });
        }
    }
    let any_missing = members.iter().any(|&p| t.mask(p).iter().any(|s| !s));
    let iterations = if any_missing { 30 } else { 1 };
    let mut basis = Vec::new();
    for _ in 0..iterations {
        basis = leading_left(&filled, rows, members.len(), d)?;
        if !any_missing {
            break;
        }
        // Refill the unobserved entries from each member's projection on its observed rows.
        for (c, &p) in members.iter().enumerate() {
            let coef = observed_coefficients(&basis, rows, d, t.col(p), t.mask(p));
            let col = &mut filled[c * rows..(c + 1) * rows];
            for i in 0..rows {
                if !t.mask(p)[i] {
                    col[i] = (0..d).map(|j| basis[j * rows + i] * coef[j]).sum();
                }
            }
        }
    }
    Ok(basis)
}

/// `W Wᵀ` of a `rows × n` column-major matrix (`w[c * rows + row]`), each entry summed over
/// the columns in order (rows run in parallel; the sums do not depend on the thread count).
pub(crate) fn gram(w: &[f64], rows: usize, n: usize) -> Mat<f64> {
    let lower: Vec<f64> = (0..rows)
        .into_par_iter()
        .flat_map_iter(|a| {
            (0..=a).map(move |b| {
                (0..n)
                    .map(|c| w[c * rows + a] * w[c * rows + b])
                    .sum::<f64>()
            })
        })
        .collect();
    let mut g = Mat::<f64>::zeros(rows, rows);
    let mut idx = 0;
    for a in 0..rows {
        for b in 0..=a {
            g[(a, b)] = lower[idx];
            g[(b, a)] = lower[idx];
            idx += 1;
        }
    }
    g
}

/// The `d` leading left singular vectors of a `rows × n` column-major matrix.
fn leading_left(w: &[f64], rows: usize, n: usize, d: usize) -> Result<Vec<f64>, Error> {
    let (_, vecs) = dense_symmetric_eigen(gram(w, rows, n).as_ref())?;
    let mut basis = vec![0.0f64; rows * d];
    for j in 0..d {
        for i in 0..rows {
            basis[j * rows + i] = vecs[(i, rows - 1 - j)];
        }
    }
    Ok(basis)
}

/// The least-squares coefficients of a column on a basis over its observed rows.
fn observed_coefficients(
    basis: &[f64],
    rows: usize,
    d: usize,
    x: &[f64],
    seen: &[bool],
) -> Vec<f64> {
    let mut ata = nalgebra::DMatrix::<f64>::zeros(d, d);
    let mut atb = nalgebra::DVector::<f64>::zeros(d);
    for i in (0..rows).filter(|&i| seen[i]) {
        for a in 0..d {
            let ba = basis[a * rows + i];
            atb[a] += ba * x[i];
            for b in 0..=a {
                ata[(a, b)] += ba * basis[b * rows + i];
            }
        }
    }
    for a in 0..d {
        for b in 0..a {
            ata[(b, a)] = ata[(a, b)];
        }
        ata[(a, a)] += 1e-12;
    }
    ata.cholesky()
        .map(|c| c.solve(&atb).iter().copied().collect())
        .unwrap_or_else(|| vec![0.0; d])
}

/// The squared residual of a column against a basis over its observed rows, and the count of
/// observed rows.
fn residual(basis: &[f64], rows: usize, d: usize, x: &[f64], seen: &[bool]) -> (f64, usize) {
    let coef = observed_coefficients(basis, rows, d, x, seen);
    let mut r2 = 0.0;
    let mut m = 0;
    for i in (0..rows).filter(|&i| seen[i]) {
        let fit: f64 = (0..d).map(|j| basis[j * rows + i] * coef[j]).sum();
        r2 += (x[i] - fit) * (x[i] - fit);
        m += 1;
    }
    (r2, m)
}

/// What [`refine`] did.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct AffineRefinement {
    /// The refined labels `0..k`, `None` for a point no segment explains at the measured
    /// noise (segments that lost every point keep their number; the caller renumbers).
    pub(crate) labels: Vec<Option<usize>>,
    /// Labeled points moved per round.
    pub(crate) moves: Vec<usize>,
    /// The measured noise per image coordinate, pixels.
    pub(crate) sigma_px: f64,
}

/// The subspace dimension of a rigid body under an affine camera.
const BODY_DIM: usize = 4;

/// Step 2: k-subspaces refinement of `start` (`0..k`, `None` for the points to place). A
/// labeled point goes to the segment whose subspace explains it best (the maximum-likelihood
/// assignment under equal noise); an unlabeled point joins the segment that explains it best
/// when that one passes the χ² test at the noise measured once on the start labels, and stays
/// unlabeled otherwise.
pub(crate) fn refine(
    t: &Tracks,
    start: &[Option<usize>],
    k: usize,
    params: &Params,
) -> Result<AffineRefinement, Error> {
    let mut labels: Vec<Option<usize>> = start.to_vec();
    let mut moves = Vec::new();
    let mut sigma_px = f64::NAN;
    let alpha = params.refine_alpha / k.max(1) as f64;
    for _ in 0..params.subspace_rounds {
        let members: Vec<Vec<usize>> = (0..k)
            .map(|c| (0..t.n).filter(|&p| labels[p] == Some(c)).collect())
            .collect();
        let bases: Vec<Option<Vec<f64>>> = members
            .par_iter()
            .map(|m| {
                if m.len() <= BODY_DIM {
                    return Ok(None);
                }
                fit_subspace(t, m, BODY_DIM).map(Some)
            })
            .collect::<Result<_, Error>>()?;
        // Every point against every segment (k is small).
        let res: Vec<Vec<(f64, usize)>> = (0..t.n)
            .into_par_iter()
            .map(|p| {
                bases
                    .iter()
                    .map(|b| match b {
                        Some(basis) => residual(basis, t.rows, BODY_DIM, t.col(p), t.mask(p)),
                        None => (f64::INFINITY, 0),
                    })
                    .collect()
            })
            .collect();
        // σ² from every labeled point's own residual per degree of freedom.
        let mut ratios: Vec<f64> = (0..t.n)
            .filter_map(|p| {
                let (r2, m) = res[p][labels[p]?];
                let dof = m.saturating_sub(BODY_DIM);
                (r2.is_finite() && dof > 0).then(|| r2 / dof as f64 / chi2_median_ratio(dof))
            })
            .collect();
        if ratios.is_empty() {
            break;
        }
        // The noise is the tracker's, not the labeling's: measured once, on the start labels
        // (the core), so that points joining later cannot loosen the test that admits them.
        if sigma_px.is_nan() {
            ratios.sort_by(f64::total_cmp);
            sigma_px = ratios[ratios.len() / 2].max(f64::MIN_POSITIVE).sqrt();
        }
        let sigma2 = sigma_px * sigma_px;
        let passes = |p: usize, c: usize| {
            let (r2, m) = res[p][c];
            let dof = m.saturating_sub(BODY_DIM).max(1);
            r2.is_finite() && r2 / sigma2 <= chi2_quantile(dof, alpha)
        };
        let new: Vec<Option<usize>> = (0..t.n)
            .map(|p| {
                let best = (0..k)
                    .min_by(|&a, &b| res[p][a].0.total_cmp(&res[p][b].0).then(a.cmp(&b)))
                    .unwrap_or(0);
                match labels[p] {
                    None => passes(p, best).then_some(best),
                    // k-subspaces: the maximum-likelihood segment under equal noise.
                    Some(own) => Some(if res[p][best].0 < res[p][own].0 {
                        best
                    } else {
                        own
                    }),
                }
            })
            .collect();
        let moved = new.iter().zip(&labels).filter(|(a, b)| a != b).count();
        moves.push(moved);
        labels = new;
        if moved == 0 {
            break;
        }
    }
    Ok(AffineRefinement {
        labels,
        moves,
        sigma_px,
    })
}

/// The frame window `[a, b)` (at least `min_frames` long) maximizing `points complete in it ×
/// its length`, and those points. `seen(f, p)` is the visibility of the active points.
fn core_window(
    frames: usize,
    n: usize,
    min_frames: usize,
    seen: impl Fn(usize, usize) -> bool + Sync,
) -> (usize, usize, Vec<usize>) {
    // Per point, its first frame and the end of the run of consecutive sightings from every
    // frame: run_end[p][f] = first unseen frame at or after f.
    let run_end: Vec<Vec<usize>> = (0..n)
        .into_par_iter()
        .map(|p| {
            let mut end = vec![0usize; frames + 1];
            end[frames] = frames;
            for f in (0..frames).rev() {
                end[f] = if seen(f, p) { end[f + 1] } else { f };
            }
            end
        })
        .collect();
    let min_frames = min_frames.clamp(1, frames.max(1));
    let mut best = (0usize, 0usize, min_frames.min(frames), 0usize);
    for a in 0..frames {
        // count[len] of points whose run from a reaches a + len
        let mut ends: Vec<usize> = run_end.iter().map(|e| e[a]).collect();
        ends.sort_unstable();
        // For b = a + len, points complete: those with end ≥ b.
        let mut idx = 0;
        for b in a + min_frames..=frames {
            while idx < ends.len() && ends[idx] < b {
                idx += 1;
            }
            let count = ends.len() - idx;
            let score = count * (b - a);
            if score > best.0 {
                best = (score, a, b, count);
            }
        }
    }
    let (_, a, b, _) = best;
    let core = (0..n).filter(|&p| run_end[p][a] >= b).collect();
    (a, b, core)
}

/// The tracks of `points` (indices into the observations) over frames `a..b`, u rows then v.
fn gather(obs: &Observations, points: &[usize], a: usize, b: usize) -> Tracks {
    let f = b - a;
    let rows = 2 * f;
    let mut values = vec![0.0f64; rows * points.len()];
    let mut seen = vec![false; rows * points.len()];
    for (c, &p) in points.iter().enumerate() {
        for (i, frame) in (a..b).enumerate() {
            if let Some(uv) = obs.tracks.get(frame, p) {
                values[c * rows + i] = uv[0];
                values[c * rows + f + i] = uv[1];
                seen[c * rows + i] = true;
                seen[c * rows + f + i] = true;
            }
        }
    }
    Tracks {
        rows,
        n: points.len(),
        values,
        seen,
    }
}

/// The whole affine path: RSIM on the core window, then the refinement of every point with
/// at least [`Params::min_common_frames`] sightings. Labels `0..k` ordered by smallest point.
pub(crate) fn segment(obs: &Observations, params: &Params) -> Result<Segmentation, Error> {
    let frames = obs.frames();
    let n_all = obs.points();
    let active = active_tracks(obs, params);
    let mut labels_out: Vec<Option<usize>> = vec![None; n_all];
    if active.len() < 2 || frames < 2 {
        return Ok(Segmentation {
            labels: labels_out,
            segments: 0,
            main_body: None,
            method: format!(
                "rsim: nothing to segment ({} tracks with ≥ {} sightings, {frames} frames)",
                active.len(),
                params.min_common_frames
            ),
        });
    }
    let (a, b, core, core_tracks) = core_tracks(obs, &active, params);
    let (choice, count_note) = match params.k {
        SegmentCount::Fixed(k) => (rsim_labels(&core_tracks, k, params)?, String::new()),
        SegmentCount::Auto(_) => {
            let ev = auto_count(&core_tracks, params, false)?;
            let note = ev.summary();
            let step = ev
                .steps
                .iter()
                .find(|s| s.k == ev.chosen)
                .unwrap_or(&ev.steps[0]);
            let labels = match params.refine {
                crate::Refine::Motions => step.labels.clone(),
                crate::Refine::Off => step.rsim_labels.clone(),
            };
            let choice = RsimChoice {
                labels,
                rank: step.rank,
                k: step.k,
                score: f64::NAN,
            };
            (choice, note)
        }
    };
    let all = gather(obs, &active, 0, frames);
    let mut start: Vec<Option<usize>> = vec![None; active.len()];
    for (&i, &l) in core.iter().zip(&choice.labels) {
        start[i] = Some(l);
    }
    let (labels, refine_note) = match params.refine {
        crate::Refine::Motions if choice.k > 1 => {
            let r = refine(&all, &start, choice.k, params)?;
            let note = format!(" sigma={:.3}px moves={:?}", r.sigma_px, r.moves);
            (r.labels, note)
        }
        _ if choice.k > 1 && start.iter().any(|l| l.is_none()) => {
            // Without the refinement the points outside the core still need a segment: one
            // round of it, of which only the placement of those points is kept.
            let once = Params {
                subspace_rounds: 1,
                ..params.clone()
            };
            let r = refine(&all, &start, choice.k, &once)?;
            let labels = start.iter().zip(&r.labels).map(|(s, r)| s.or(*r)).collect();
            (labels, String::new())
        }
        _ => (start.iter().map(|l| l.or(Some(0))).collect(), String::new()),
    };
    // Renumber by smallest point.
    let mut map = vec![usize::MAX; choice.k.max(1)];
    let mut next = 0;
    for &l in labels.iter().flatten() {
        if l < map.len() && map[l] == usize::MAX {
            map[l] = next;
            next += 1;
        }
    }
    for (&p, l) in active.iter().zip(&labels) {
        if let Some(l) = *l
            && l < map.len()
        {
            labels_out[p] = Some(map[l]);
        }
    }
    Ok(Segmentation {
        labels: labels_out,
        segments: next,
        main_body: None,
        method: format!(
            "rsim r={} k={} core={} tracks x frames {a}..{b}{refine_note}{count_note}",
            choice.rank,
            choice.k,
            core.len()
        ),
    })
}

/// The count evidence of [`auto_count`] on the core window of `obs` with every candidate
/// evaluated (no early stop), for studies of the criterion.
pub(crate) fn count_evidence(obs: &Observations, params: &Params) -> Result<CountEvidence, Error> {
    let frames = obs.frames();
    let active = active_tracks(obs, params);
    if active.len() < 2 || frames < 2 {
        return Err(Error::InvalidInput {
            what: format!(
                "{} tracks with ≥ {} sightings over {frames} frames: no count to choose",
                active.len(),
                params.min_common_frames
            ),
        });
    }
    let (_, _, _, tracks) = core_tracks(obs, &active, params);
    auto_count(&tracks, params, true)
}

/// The tracks with at least `min_common_frames` sightings, the only ones segmented.
fn active_tracks(obs: &Observations, params: &Params) -> Vec<usize> {
    (0..obs.points())
        .filter(|&p| obs.tracks.track_len(p) >= params.min_common_frames)
        .collect()
}

/// The core window `[a, b)` over the `active` tracks ([`core_window`]), the indices into
/// `active` of the tracks seen in all of it, and those tracks over the window.
fn core_tracks(
    obs: &Observations,
    active: &[usize],
    params: &Params,
) -> (usize, usize, Vec<usize>, Tracks) {
    let (a, b, core) = core_window(
        obs.frames(),
        active.len(),
        params.min_common_frames,
        |f, i| obs.tracks.is_visible(f, active[i]),
    );
    let points: Vec<usize> = core.iter().map(|&i| active[i]).collect();
    let tracks = gather(obs, &points, a, b);
    (a, b, core, tracks)
}
