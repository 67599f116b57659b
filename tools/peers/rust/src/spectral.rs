//! asfm-segment's spectral step on its rigidity affinity, copied from `crates/segment/src`
//! (graph.rs, affinity.rs, spectral.rs and the rigidity branch of lib.rs) because the segment
//! crate does not expose them: the affinity graph of the default scene is built here exactly as
//! `asfm_segment::run` builds it, and [`kmeans_fixed`] is its `kmeans_segments` with a fixed
//! k. `main.rs` checks that these labels equal the ones `asfm_segment::run` gives (ARI = 1), so
//! the copy is the stage's code. Only the bodies are copied; keep them in step with the crate
//! until it exposes `affinity_graph` and `kmeans_segments`.

use asfm_types::{RaySpace, RayStatus};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::{Mat, MatRef, Par};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// A numerical failure of the spectral step (the segment crate's `Error::Numerical`).
#[derive(Debug)]
pub(crate) enum Error {
    /// Which step failed, on what size.
    Numerical {
        /// What failed.
        what: String,
    },
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::Numerical { what } => write!(f, "spectral: {what}"),
        }
    }
}

impl std::error::Error for Error {}

/// The rigidity affinity graph of `asfm_segment::run` (its `AffinityKind::Rigidity` branch):
/// the active points (not main body, rayspace status Ok, enough estimates) and the graph over
/// all points. `main_body[p]` marks the main-body points (label 0 of the stage's output).
pub(crate) fn rigidity_graph(
    rs: &RaySpace,
    frames: usize,
    main_body: &[bool],
    params: &asfm_segment::Params,
) -> (Vec<usize>, Graph) {
    let n = rs.points.len();
    let min_common = params.min_common_frames;
    let keep = if params.neighbours == 0 {
        0
    } else {
        params.neighbours.max(params.scale_neighbour)
    };
    let est = rayspace_estimates(rs, frames);
    let active: Vec<usize> = (0..n)
        .filter(|&p| {
            !main_body[p]
                && rs.points[p].status == RayStatus::Ok
                && rs.points[p].estimates.len() >= min_common
        })
        .collect();
    let candidates = if keep == 0 {
        0
    } else {
        params.rigidity_candidates.max(keep)
    };
    let lists = nearest_local_lists(&active, candidates, keep, |p, q| {
        rigidity(&est, min_common, p, q)
    });
    let lists: Vec<Vec<(usize, f64)>> = if params.neighbours == 0 {
        lists
    } else {
        lists
            .into_iter()
            .map(|mut row| {
                row.truncate(params.neighbours);
                row
            })
            .collect()
    };
    let graph = build_graph(
        n,
        &active,
        &lists,
        Weighting::LocalScaling {
            scale_neighbour: params.scale_neighbour,
        },
    );
    (active, graph)
}

/// The rayspace estimates as a dense frame-major array (estimates in frames out of range are
/// skipped; the stage returns an error for them).
fn rayspace_estimates(rs: &RaySpace, frames: usize) -> PerSighting<3> {
    let n = rs.points.len();
    let mut table: Vec<Option<[f64; 3]>> = vec![None; frames * n];
    for (p, pr) in rs.points.iter().enumerate() {
        for e in &pr.estimates {
            let c = e.p_in_w.coords;
            if e.frame < frames && c.iter().all(|v| v.is_finite()) {
                table[e.frame * n + p] = Some([c.x, c.y, c.z]);
            }
        }
    }
    PerSighting::new(frames, n, |f, p| table[f * n + p])
}

/// `kmeans_segments` of the segment crate with `Split::Fixed(k)`: labels `0..k` of the nodes
/// of a connected graph by k-means on the row-normalized spectral embedding.
pub(crate) fn kmeans_fixed(
    graph: &Graph,
    k: usize,
    dense_max: usize,
    restarts: usize,
    max_iterations: u64,
    seed: u64,
) -> Result<Vec<usize>, Error> {
    let n = graph.nodes();
    let k = k.min(n);
    if n == 0 {
        return Ok(Vec::new());
    }
    if k == 1 || n == 1 {
        return Ok(vec![0; n]);
    }
    let (_, vecs) = smallest_eigen(graph, k, dense_max, seed)?;
    kmeans_labels(vecs.subcols(0, k), k, restarts, max_iterations, seed)
}

/// An undirected graph with positive edge weights, stored as compressed rows: the neighbours
/// of node `i` are `cols[row_ptr[i]..row_ptr[i + 1]]` (increasing) with weights `weights[..]`.
/// Every edge appears in both rows with the same weight; there are no self loops.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Graph {
    row_ptr: Vec<usize>,
    cols: Vec<usize>,
    weights: Vec<f64>,
}

impl Graph {
    /// Builds the graph from directed edge lists: `edges[i]` holds `(j, w)` pairs. The result
    /// is the union of both directions; when an edge is listed both ways, the larger weight
    /// is kept (they are equal for symmetric affinities). Non-positive, non-finite weights and
    /// self loops are dropped.
    pub(crate) fn from_edge_lists(edges: &[Vec<(usize, f64)>]) -> Self {
        let n = edges.len();
        let mut all: Vec<(usize, usize, f64)> = Vec::new();
        for (i, row) in edges.iter().enumerate() {
            for &(j, w) in row {
                if j != i && j < n && w > 0.0 && w.is_finite() {
                    all.push((i, j, w));
                    all.push((j, i, w));
                }
            }
        }
        all.sort_by(|a, b| (a.0, a.1).cmp(&(b.0, b.1)).then(b.2.total_cmp(&a.2)));
        all.dedup_by(|b, a| a.0 == b.0 && a.1 == b.1);
        let mut row_ptr = vec![0usize; n + 1];
        for &(i, _, _) in &all {
            row_ptr[i + 1] += 1;
        }
        for i in 0..n {
            row_ptr[i + 1] += row_ptr[i];
        }
        Self {
            row_ptr,
            cols: all.iter().map(|e| e.1).collect(),
            weights: all.iter().map(|e| e.2).collect(),
        }
    }

    /// Number of nodes.
    pub(crate) fn nodes(&self) -> usize {
        self.row_ptr.len() - 1
    }

    /// Number of undirected edges.
    pub(crate) fn edge_count(&self) -> usize {
        self.cols.len() / 2
    }

    /// The neighbours of `i` and the edge weights.
    pub(crate) fn row(&self, i: usize) -> (&[usize], &[f64]) {
        let r = self.row_ptr[i]..self.row_ptr[i + 1];
        (&self.cols[r.clone()], &self.weights[r])
    }

    /// The degree `d_i = Σ_j w_ij`.
    pub(crate) fn degree(&self, i: usize) -> f64 {
        self.row(i).1.iter().sum()
    }

    /// The connected components among `nodes` (edges to nodes outside are ignored), each in
    /// increasing node order, ordered by their smallest node.
    pub(crate) fn components(&self, nodes: &[usize]) -> Vec<Vec<usize>> {
        let n = self.nodes();
        let mut inside = vec![false; n];
        for &i in nodes {
            inside[i] = true;
        }
        let mut seen = vec![false; n];
        let mut sorted = nodes.to_vec();
        sorted.sort_unstable();
        let mut out = Vec::new();
        for &start in &sorted {
            if seen[start] {
                continue;
            }
            seen[start] = true;
            let mut comp = vec![start];
            let mut head = 0;
            while head < comp.len() {
                let i = comp[head];
                head += 1;
                for &j in self.row(i).0 {
                    if inside[j] && !seen[j] {
                        seen[j] = true;
                        comp.push(j);
                    }
                }
            }
            comp.sort_unstable();
            out.push(comp);
        }
        out
    }

    /// The subgraph induced by `nodes` (increasing), with nodes renumbered `0..nodes.len()`.
    pub(crate) fn induced(&self, nodes: &[usize]) -> Graph {
        let mut local = vec![usize::MAX; self.nodes()];
        for (l, &g) in nodes.iter().enumerate() {
            local[g] = l;
        }
        let mut row_ptr = Vec::with_capacity(nodes.len() + 1);
        row_ptr.push(0);
        let mut cols = Vec::new();
        let mut weights = Vec::new();
        for &g in nodes {
            let (c, w) = self.row(g);
            let mut row: Vec<(usize, f64)> = c
                .iter()
                .zip(w)
                .filter(|(j, _)| local[**j] != usize::MAX)
                .map(|(j, w)| (local[*j], *w))
                .collect();
            row.sort_by_key(|e| e.0);
            cols.extend(row.iter().map(|e| e.0));
            weights.extend(row.iter().map(|e| e.1));
            row_ptr.push(cols.len());
        }
        Graph {
            row_ptr,
            cols,
            weights,
        }
    }
}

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

/// Dense frame-major storage of one value per (frame, point) with a visibility set.
#[derive(Debug, Clone)]
pub(crate) struct PerSighting<const D: usize> {
    points: usize,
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
                    values[f * points + p] = v;
                }
            }
        }
        let sets = FrameSets::new(frames, points, |f, p| get(f, p).is_some());
        Self {
            points,
            values,
            sets,
        }
    }

    #[inline]
    fn at(&self, f: usize, p: usize) -> &[f64; D] {
        &self.values[f * self.points + p]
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

/// For every node in `active` (increasing), for a dissimilarity that comes with a proximity: among the
/// `candidates` nearest others by proximity, the `keep` smallest by dissimilarity (all
/// candidates when `keep == 0`).
pub(crate) fn nearest_local_lists<F>(
    active: &[usize],
    candidates: usize,
    keep: usize,
    dissim: F,
) -> Vec<Vec<(usize, f64)>>
where
    F: Fn(usize, usize) -> Option<(f64, f64)> + Sync,
{
    active
        .par_iter()
        .map(|&p| {
            let mut row: Vec<(usize, f64, f64)> = active
                .iter()
                .filter(|&&q| q != p)
                .filter_map(|&q| {
                    dissim(p, q)
                        .filter(|(a, x)| a.is_finite() && x.is_finite())
                        .map(|(a, x)| (q, a, x))
                })
                .collect();
            let by_proximity = |a: &(usize, f64, f64), b: &(usize, f64, f64)| {
                a.1.total_cmp(&b.1).then(a.0.cmp(&b.0))
            };
            if candidates > 0 && row.len() > candidates {
                row.select_nth_unstable_by(candidates - 1, by_proximity);
                row.truncate(candidates);
            }
            let mut row: Vec<(usize, f64)> = row.into_iter().map(|(q, _, x)| (q, x)).collect();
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

/// How a dissimilarity becomes a weight.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Weighting {
    /// `w = exp(−x² / (σ_p σ_q))`, σ_p the dissimilarity to p's `scale_neighbour`-th
    /// neighbour (Zelnik-Manor & Perona's local scaling).
    LocalScaling { scale_neighbour: usize },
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

/// Eigenvalues (ascending) and the eigenvectors as columns.
type Eigenpairs = (Vec<f64>, Mat<f64>);

/// The `nev` smallest eigenvalues of the normalized Laplacian (ascending) and their
/// eigenvectors (n × nev, column j for eigenvalue j). The graph must have no isolated node.
pub(crate) fn smallest_eigen(
    graph: &Graph,
    nev: usize,
    dense_max: usize,
    seed: u64,
) -> Result<(Vec<f64>, Mat<f64>), Error> {
    let n = graph.nodes();
    let nev = nev.min(n);
    let inv_sqrt_degree: Vec<f64> = (0..n)
        .map(|i| {
            let d = graph.degree(i);
            if d > 0.0 { 1.0 / d.sqrt() } else { 0.0 }
        })
        .collect();
    if nev == 0 {
        return Ok((Vec::new(), Mat::zeros(n, 0)));
    }
    if n > dense_max && n > 2 * nev + 16 {
        if let Some(found) = filtered_subspace_iteration(graph, &inv_sqrt_degree, nev, seed)? {
            return Ok(found);
        }
        // Not converged: fall back to the dense solver below while it is affordable.
        if n > 4 * dense_max.max(1000) {
            return Err(Error::Numerical {
                what: format!(
                    "the subspace iteration did not converge on {nev} eigenvectors of a \
                     {n}-node graph"
                ),
            });
        }
    }
    // Dense: L = I − D^{-1/2} W D^{-1/2}, ascending eigenvalues.
    let mut l = Mat::<f64>::zeros(n, n);
    for i in 0..n {
        l[(i, i)] = 1.0;
        let (cols, w) = graph.row(i);
        for (j, wij) in cols.iter().zip(w) {
            l[(i, *j)] -= wij * inv_sqrt_degree[i] * inv_sqrt_degree[*j];
        }
    }
    let (vals, vecs) = dense_symmetric_eigen(l.as_ref())?;
    let lambdas = (0..nev).map(|j| vals[j].max(0.0)).collect();
    Ok((lambdas, vecs.subcols(0, nev).to_owned()))
}

/// `out = A x` for `A = I + D^{-1/2} W D^{-1/2}`, column by column (in parallel; every entry is
/// the same sum in the same order on any thread count).
fn apply_shifted(graph: &Graph, inv_sqrt_degree: &[f64], x: MatRef<'_, f64>) -> Mat<f64> {
    use rayon::prelude::*;
    let n = graph.nodes();
    let cols: Vec<Vec<f64>> = (0..x.ncols())
        .into_par_iter()
        .map(|c| {
            (0..n)
                .map(|i| {
                    let (nb, w) = graph.row(i);
                    let mut acc = 0.0;
                    for (j, wij) in nb.iter().zip(w) {
                        acc += wij * inv_sqrt_degree[*j] * x[(*j, c)];
                    }
                    x[(i, c)] + inv_sqrt_degree[i] * acc
                })
                .collect()
        })
        .collect();
    Mat::from_fn(n, x.ncols(), |i, c| cols[c][i])
}

/// `lhsᵀ rhs`, sequentially.
fn gram(lhs: MatRef<'_, f64>, rhs: MatRef<'_, f64>) -> Mat<f64> {
    let mut out = Mat::<f64>::zeros(lhs.ncols(), rhs.ncols());
    faer::linalg::matmul::matmul(
        out.as_mut(),
        faer::Accum::Replace,
        lhs.transpose(),
        rhs,
        1.0,
        Par::Seq,
    );
    out
}

/// `lhs rhs`, sequentially.
fn product(lhs: MatRef<'_, f64>, rhs: MatRef<'_, f64>) -> Mat<f64> {
    let mut out = Mat::<f64>::zeros(lhs.nrows(), rhs.ncols());
    faer::linalg::matmul::matmul(out.as_mut(), faer::Accum::Replace, lhs, rhs, 1.0, Par::Seq);
    out
}

/// Orthonormalizes the columns in place (modified Gram-Schmidt, two passes); a column that
/// vanishes is replaced by a fixed pseudo-random one and orthonormalized again.
fn orthonormalize(x: &mut Mat<f64>, rng: &mut ChaCha8Rng) {
    let (n, b) = (x.nrows(), x.ncols());
    for j in 0..b {
        for attempt in 0..3 {
            for _ in 0..2 {
                for i in 0..j {
                    let dot: f64 = (0..n).map(|r| x[(r, i)] * x[(r, j)]).sum();
                    for r in 0..n {
                        let v = x[(r, i)];
                        x[(r, j)] -= dot * v;
                    }
                }
            }
            let norm = (0..n).map(|r| x[(r, j)] * x[(r, j)]).sum::<f64>().sqrt();
            if norm > 1e-10 || attempt == 2 {
                let inv = if norm > 0.0 { 1.0 / norm } else { 0.0 };
                for r in 0..n {
                    x[(r, j)] *= inv;
                }
                break;
            }
            for r in 0..n {
                x[(r, j)] = rng.random::<f64>() - 0.5;
            }
        }
    }
}

/// The `nev` largest eigenpairs of `A = I + D^{-1/2} W D^{-1/2}` by Chebyshev-filtered
/// subspace iteration with Rayleigh-Ritz, returned as the smallest of `L = 2I − A`
/// (ascending). `None` when it does not converge to a residual of 1e-8 in 400 rounds.
fn filtered_subspace_iteration(
    graph: &Graph,
    inv_sqrt_degree: &[f64],
    nev: usize,
    seed: u64,
) -> Result<Option<Eigenpairs>, Error> {
    const DEGREE: usize = 8;
    const ROUNDS: usize = 400;
    const TOL: f64 = 1e-6;
    let n = graph.nodes();
    let b = (nev + nev.max(8)).min(n);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = Mat::<f64>::from_fn(n, b, |_, _| rng.random::<f64>() - 0.5);
    orthonormalize(&mut x, &mut rng);
    for _ in 0..ROUNDS {
        // Rayleigh-Ritz on span(X).
        let ax = apply_shifted(graph, inv_sqrt_degree, x.as_ref());
        let mut h = gram(x.as_ref(), ax.as_ref());
        for i in 0..b {
            for j in 0..i {
                let s = 0.5 * (h[(i, j)] + h[(j, i)]);
                h[(i, j)] = s;
                h[(j, i)] = s;
            }
        }
        let (vals, q) = dense_symmetric_eigen(h.as_ref())?;
        // Descending Ritz values μ and vectors.
        let q = Mat::<f64>::from_fn(b, b, |i, j| q[(i, b - 1 - j)]);
        let mu: Vec<f64> = (0..b).map(|j| vals[b - 1 - j]).collect();
        x = product(x.as_ref(), q.as_ref());
        let ax = product(ax.as_ref(), q.as_ref());
        let residual = (0..nev)
            .map(|j| {
                (0..n)
                    .map(|r| (ax[(r, j)] - mu[j] * x[(r, j)]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .fold(0.0, f64::max);
        if residual <= TOL {
            let lambdas = mu[..nev].iter().map(|m| (2.0 - m).max(0.0)).collect();
            return Ok(Some((lambdas, x.subcols(0, nev).to_owned())));
        }
        // Chebyshev filter damping [0, μ_b] (A ⪰ 0), amplifying the wanted top of the spectrum.
        let cut = mu[b - 1].max(1e-3);
        let (c, e) = (0.5 * cut, 0.5 * cut);
        let mut y_prev = x.clone();
        let mut y = apply_shifted(graph, inv_sqrt_degree, x.as_ref());
        for r in 0..n {
            for j in 0..b {
                y[(r, j)] = (y[(r, j)] - c * x[(r, j)]) / e;
            }
        }
        for _ in 2..=DEGREE {
            let ay = apply_shifted(graph, inv_sqrt_degree, y.as_ref());
            let mut y_next = Mat::<f64>::zeros(n, b);
            for r in 0..n {
                for j in 0..b {
                    y_next[(r, j)] = 2.0 * (ay[(r, j)] - c * y[(r, j)]) / e - y_prev[(r, j)];
                }
            }
            y_prev = y;
            y = y_next;
        }
        x = y;
        orthonormalize(&mut x, &mut rng);
    }
    Ok(None)
}

/// All eigenvalues (ascending) and eigenvectors of a symmetric matrix, sequentially.
pub(crate) fn dense_symmetric_eigen(a: MatRef<'_, f64>) -> Result<(Vec<f64>, Mat<f64>), Error> {
    use faer::linalg::evd::{ComputeEigenvectors, self_adjoint_evd, self_adjoint_evd_scratch};
    let n = a.nrows();
    let mut s = faer::diag::Diag::<f64>::zeros(n);
    let mut u = Mat::<f64>::zeros(n, n);
    let mut mem = MemBuffer::new(self_adjoint_evd_scratch::<f64>(
        n,
        ComputeEigenvectors::Yes,
        Par::Seq,
        Default::default(),
    ));
    self_adjoint_evd(
        a,
        s.as_mut(),
        Some(u.as_mut()),
        Par::Seq,
        MemStack::new(&mut mem),
        Default::default(),
    )
    .map_err(|e| Error::Numerical {
        what: format!("dense self-adjoint eigendecomposition of size {n}: {e:?}"),
    })?;
    let vals = (0..n).map(|i| s[i]).collect();
    Ok((vals, u))
}

/// Labels `0..k` for the rows of the row-normalized embedding, by k-means (k-means++ starts,
/// `restarts` of them, lowest inertia kept).
pub(crate) fn kmeans_labels(
    embedding: MatRef<'_, f64>,
    k: usize,
    restarts: usize,
    max_iterations: u64,
    seed: u64,
) -> Result<Vec<usize>, Error> {
    use linfa::prelude::{Fit, Predict};
    use linfa_clustering::KMeans;
    use rand_xoshiro_06::Xoshiro256Plus;
    use rand_xoshiro_06::rand_core::SeedableRng as _;
    let n = embedding.nrows();
    if k <= 1 || n <= 1 {
        return Ok(vec![0; n]);
    }
    let k = k.min(n);
    let d = embedding.ncols();
    for i in 0..n {
        for j in 0..d {
            if !embedding[(i, j)].is_finite() {
                return Err(Error::Numerical {
                    what: format!("the spectral embedding of {n} points is not finite"),
                });
            }
        }
    }
    let mut records = ndarray::Array2::<f64>::zeros((n, d));
    for i in 0..n {
        let norm = (0..d)
            .map(|j| embedding[(i, j)] * embedding[(i, j)])
            .sum::<f64>()
            .sqrt();
        for j in 0..d {
            records[(i, j)] = if norm > 0.0 {
                embedding[(i, j)] / norm
            } else {
                0.0
            };
        }
    }
    let dataset = linfa::DatasetBase::from(records);
    let model = KMeans::params_with_rng(k, Xoshiro256Plus::seed_from_u64(seed))
        .n_runs(restarts)
        .max_n_iterations(max_iterations)
        .tolerance(1e-5)
        .fit(&dataset)
        .map_err(|e| Error::Numerical {
            what: format!("k-means with k = {k} on {n} points: {e}"),
        })?;
    let labels = model.predict(dataset.records());
    Ok(labels.iter().copied().collect())
}
