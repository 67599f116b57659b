//! Spectral embedding of a connected graph and its splitting: k-means on the row-normalized
//! eigenvectors (Ng, Jordan & Weiss) or recursive 2-way normalized cuts (Shi & Malik).
//!
//! With `W` the affinity and `D = diag(Σ_j w_ij)`, the normalized Laplacian is
//! `L = I − D^{-1/2} W D^{-1/2}`, eigenvalues in `[0, 2]`, `L (D^{1/2} 1) = 0`. Its smallest
//! eigenvectors are the largest of `M = D^{-1/2} W D^{-1/2}` (eigenvalues `θ = 1 − λ`). Large
//! components use block Lanczos on a Chebyshev-filtered `M` (`block_lanczos.rs`); if that does
//! not converge within its basis cap, the block Chebyshev-filtered subspace iteration of
//! `block.rs` (Zhou & Saad 2007) takes over; small components use the dense solver on `L`.
//! (faer's Krylov-Schur `partial_self_adjoint_eigen` hung on these graphs: its
//! re-orthogonalization loop never ends when the Krylov space becomes invariant; our Lanczos
//! continues from a fresh random vector then.) Everything runs sequentially (`Par::Seq`) or
//! per-column/per-restart on rayon with fixed reductions, so the result does not depend on the
//! rayon thread count.

use crate::Error;
use crate::block;
use crate::block_lanczos;
use crate::graph::Graph;
use crate::kmeans;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::{Mat, MatRef, Par};

/// The two sides of a cut (node lists, increasing) and its Ncut value.
type TwoWayCut = (Vec<usize>, Vec<usize>, f64);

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
        let (row_ptr, cols, weights) = graph.csr();
        let mut scaled = Vec::with_capacity(weights.len());
        for i in 0..n {
            for e in row_ptr[i]..row_ptr[i + 1] {
                scaled.push(weights[e] * inv_sqrt_degree[i] * inv_sqrt_degree[cols[e]]);
            }
        }
        let op = block::BlockOperator {
            row_ptr,
            cols,
            scaled: &scaled,
        };
        let found = match block_lanczos::largest(&op, nev, seed)? {
            Some(found) => Some(found),
            None => block::largest(&op, nev, seed, 1e-8)?,
        };
        if let Some((theta, vecs)) = found {
            let lambdas = theta.iter().map(|t| (1.0 - t).max(0.0)).collect();
            return Ok((lambdas, vecs));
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

/// `aᵀ b`, summed in order.
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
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

/// The eigengap choice: the `k` in `1..=k_max` maximizing `λ_{k+1} − λ_k` (eigenvalues
/// ascending, at least `k_max + 1` of them when available).
pub(crate) fn eigengap(lambdas: &[f64], k_max: usize) -> usize {
    let mut best = (1, f64::NEG_INFINITY);
    for k in 1..=k_max.min(lambdas.len().saturating_sub(1)) {
        let gap = lambdas[k] - lambdas[k - 1];
        if gap > best.1 {
            best = (k, gap);
        }
    }
    best.0
}

/// k-means on the rows of the row-normalized embedding (Ng, Jordan & Weiss): every restart's
/// run (greedy k-means++ starts, Lloyd; see [`crate::kmeans`]), in restart order. Empty for
/// `k ≤ 1` or fewer than two rows.
pub(crate) fn kmeans_embedding(
    embedding: MatRef<'_, f64>,
    k: usize,
    restarts: usize,
    max_iterations: u64,
    seed: u64,
) -> Result<Vec<kmeans::Run>, Error> {
    let n = embedding.nrows();
    if k <= 1 || n <= 1 {
        return Ok(Vec::new());
    }
    let k = k.min(n);
    let d = embedding.ncols();
    let mut records = vec![0.0f64; n * d];
    for i in 0..n {
        let row = &mut records[i * d..(i + 1) * d];
        for (j, x) in row.iter_mut().enumerate() {
            *x = embedding[(i, j)];
        }
        if !row.iter().all(|x| x.is_finite()) {
            return Err(Error::Numerical {
                what: format!("the spectral embedding of {n} points is not finite"),
            });
        }
        let norm = dot(row, row).sqrt();
        let inv = if norm > 0.0 { 1.0 / norm } else { 0.0 };
        row.iter_mut().for_each(|x| *x *= inv);
    }
    let rows = kmeans::Rows {
        data: &records,
        n,
        d,
    };
    let max_iterations = usize::try_from(max_iterations).unwrap_or(usize::MAX);
    Ok(kmeans::kmeans_runs(rows, k, restarts, max_iterations, seed))
}

/// Labels `0..k` for the rows of the row-normalized embedding, by k-means (greedy k-means++
/// starts, `restarts` of them, lowest inertia kept).
pub(crate) fn kmeans_labels(
    embedding: MatRef<'_, f64>,
    k: usize,
    restarts: usize,
    max_iterations: u64,
    seed: u64,
) -> Result<Vec<usize>, Error> {
    let runs = kmeans_embedding(embedding, k, restarts, max_iterations, seed)?;
    Ok(kmeans::best(runs).map_or_else(|| vec![0; embedding.nrows()], |r| r.labels))
}

/// The best sweep cut of the Fiedler vector of a graph: the split `(a, b)` of its nodes
/// minimizing `Ncut = cut/vol(a) + cut/vol(b)`, and that value. A disconnected graph splits
/// off its first component with Ncut 0. `None` when the graph has fewer than two nodes.
pub(crate) fn best_two_way_cut(
    graph: &Graph,
    dense_max: usize,
    seed: u64,
) -> Result<Option<TwoWayCut>, Error> {
    let n = graph.nodes();
    if n < 2 {
        return Ok(None);
    }
    let all: Vec<usize> = (0..n).collect();
    let comps = graph.components(&all);
    if comps.len() > 1 {
        let a = comps[0].clone();
        let mut b: Vec<usize> = comps[1..].iter().flatten().copied().collect();
        b.sort_unstable();
        return Ok(Some((a, b, 0.0)));
    }
    let (_, vecs) = smallest_eigen(graph, 2, dense_max, seed)?;
    let degree: Vec<f64> = (0..n).map(|i| graph.degree(i)).collect();
    // y = D^{-1/2} u₂ is Shi & Malik's relaxed indicator.
    let y: Vec<f64> = (0..n)
        .map(|i| vecs[(i, 1)] / degree[i].max(f64::MIN_POSITIVE).sqrt())
        .collect();
    let mut order: Vec<usize> = all;
    order.sort_by(|&i, &j| y[i].total_cmp(&y[j]).then(i.cmp(&j)));
    let total: f64 = degree.iter().sum();
    let mut in_a = vec![false; n];
    let (mut cut, mut vol_a) = (0.0, 0.0);
    let mut best = (f64::INFINITY, 0usize);
    for (pos, &v) in order.iter().enumerate().take(n - 1) {
        let (cols, w) = graph.row(v);
        for (j, wij) in cols.iter().zip(w) {
            if in_a[*j] {
                cut -= wij;
            } else {
                cut += wij;
            }
        }
        in_a[v] = true;
        vol_a += degree[v];
        let vol_b = total - vol_a;
        if vol_a > 0.0 && vol_b > 0.0 {
            let ncut = cut.max(0.0) / vol_a + cut.max(0.0) / vol_b;
            if ncut < best.0 {
                best = (ncut, pos + 1);
            }
        }
    }
    if !best.0.is_finite() {
        return Ok(None);
    }
    let mut a: Vec<usize> = order[..best.1].to_vec();
    let mut b: Vec<usize> = order[best.1..].to_vec();
    a.sort_unstable();
    b.sort_unstable();
    Ok(Some((a, b, best.0)))
}

/// How a connected graph is split.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Split {
    /// Exactly this many segments (at most the node count).
    Fixed(usize),
    /// Eigengap (k-means) or Ncut threshold (recursive cuts), with this upper bound.
    Auto { k_max: usize, ncut_max: f64 },
}

/// Segments of a connected graph by k-means on the spectral embedding: labels `0..k`.
pub(crate) fn kmeans_segments(
    graph: &Graph,
    split: Split,
    dense_max: usize,
    restarts: usize,
    max_iterations: u64,
    seed: u64,
) -> Result<Vec<usize>, Error> {
    let n = graph.nodes();
    let (k, nev) = match split {
        Split::Fixed(k) => (k.min(n), k.min(n)),
        Split::Auto { k_max, .. } => (0, (k_max + 1).min(n)),
    };
    if n == 0 {
        return Ok(Vec::new());
    }
    if k == 1 || n == 1 {
        return Ok(vec![0; n]);
    }
    let (lambdas, vecs) = smallest_eigen(graph, nev, dense_max, seed)?;
    let k = if let Split::Auto { k_max, .. } = split {
        eigengap(&lambdas, k_max)
    } else {
        k
    };
    if k <= 1 {
        return Ok(vec![0; n]);
    }
    kmeans_labels(vecs.subcols(0, k), k, restarts, max_iterations, seed)
}

/// Segments of a graph by recursive 2-way normalized cuts: repeatedly split the segment whose
/// best cut has the smallest Ncut; stop at `k` segments (or, for `auto`, when no cut is below
/// `ncut_max` or `k_max` is reached). Labels `0..k`.
pub(crate) fn recursive_cut_segments(
    graph: &Graph,
    split: Split,
    dense_max: usize,
    seed: u64,
) -> Result<Vec<usize>, Error> {
    let n = graph.nodes();
    let (target, ncut_max) = match split {
        Split::Fixed(k) => (k.min(n), f64::INFINITY),
        Split::Auto { k_max, ncut_max } => (k_max.min(n), ncut_max),
    };
    // Each segment (node list in graph numbering) with its best cut, computed once.
    type Cut = Option<TwoWayCut>;
    let cut_of = |nodes: &[usize], salt: u64| -> Result<Cut, Error> {
        let sub = graph.induced(nodes);
        Ok(
            best_two_way_cut(&sub, dense_max, seed ^ salt)?.map(|(a, b, v)| {
                (
                    a.iter().map(|&i| nodes[i]).collect(),
                    b.iter().map(|&i| nodes[i]).collect(),
                    v,
                )
            }),
        )
    };
    let all: Vec<usize> = (0..n).collect();
    let mut segments: Vec<(Vec<usize>, Cut)> = vec![(all.clone(), cut_of(&all, 0)?)];
    let mut salt = 1u64;
    while segments.len() < target {
        let best = segments
            .iter()
            .enumerate()
            .filter_map(|(i, (_, c))| c.as_ref().map(|c| (i, c.2)))
            .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        let Some((i, value)) = best else { break };
        if value > ncut_max {
            break;
        }
        let (_, cut) = segments.swap_remove(i);
        let Some((a, b, _)) = cut else { break };
        let ca = cut_of(&a, salt)?;
        let cb = cut_of(&b, salt + 1)?;
        salt += 2;
        segments.push((a, ca));
        segments.push((b, cb));
    }
    segments.sort_by_key(|(nodes, _)| nodes[0]);
    let mut labels = vec![0usize; n];
    for (s, (nodes, _)) in segments.iter().enumerate() {
        for &i in nodes {
            labels[i] = s;
        }
    }
    Ok(labels)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two cliques of `m` nodes joined by one weak edge.
    fn two_cliques(m: usize, weak: f64) -> Graph {
        let mut lists = vec![Vec::new(); 2 * m];
        for c in 0..2 {
            for i in 0..m {
                for j in 0..m {
                    if i != j {
                        lists[c * m + i].push((c * m + j, 1.0));
                    }
                }
            }
        }
        lists[0].push((m, weak));
        Graph::from_edge_lists(&lists)
    }

    #[test]
    fn dense_and_partial_eigensolvers_agree_on_the_smallest_eigenvalues() {
        let g = two_cliques(60, 0.01);
        let (dense, _) = smallest_eigen(&g, 3, 10_000, 1).unwrap();
        let (partial, vecs) = smallest_eigen(&g, 3, 10, 1).unwrap();
        for (d, p) in dense.iter().zip(&partial) {
            assert!((d - p).abs() < 1e-8, "dense {d} vs partial {p}");
        }
        assert!(dense[0].abs() < 1e-10, "λ₁ = {} should be 0", dense[0]);
        assert!(dense[1] < 1e-3 && dense[2] > 0.5, "{dense:?}");
        assert_eq!(vecs.ncols(), 3);
    }

    #[test]
    fn kmeans_and_recursive_cut_split_two_cliques() {
        let g = two_cliques(20, 0.01);
        for labels in [
            kmeans_segments(&g, Split::Fixed(2), 1000, 5, 100, 3).unwrap(),
            recursive_cut_segments(&g, Split::Fixed(2), 1000, 3).unwrap(),
            kmeans_segments(
                &g,
                Split::Auto {
                    k_max: 10,
                    ncut_max: 0.1,
                },
                1000,
                5,
                100,
                3,
            )
            .unwrap(),
        ] {
            assert!(labels[..20].iter().all(|&l| l == labels[0]), "{labels:?}");
            assert!(labels[20..].iter().all(|&l| l == labels[20]), "{labels:?}");
            assert_ne!(labels[0], labels[20]);
        }
    }

    #[test]
    fn eigengap_picks_the_largest_jump() {
        assert_eq!(eigengap(&[0.0, 0.01, 0.02, 0.9, 0.95], 4), 3);
        assert_eq!(eigengap(&[0.0], 4), 1);
    }

    /// `lhsᵀ rhs`.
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

    #[test]
    fn block_lanczos_matches_the_dense_solver_on_a_noisy_graph() {
        let g = crate::block::tests::noisy_ring(8, 60, 4);
        let nev = 10;
        let (dense, u) = smallest_eigen(&g, nev, 10_000, 1).unwrap();
        let (partial, v) = smallest_eigen(&g, nev, 10, 1).unwrap();
        for (d, p) in dense.iter().zip(&partial) {
            assert!((d - p).abs() < 1e-9, "dense {d} vs Lanczos {p}");
        }
        // the same invariant subspace: ‖Uᵀ V‖ singular values all ≈ 1
        let uv = gram(u.as_ref(), v.as_ref());
        let svd = uv.singular_values().unwrap();
        let smallest = svd.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(1.0 - smallest < 1e-8, "cos of the largest angle {smallest}");
        // the block Lanczos path was the one taken
        let (row_ptr, cols, w) = g.csr();
        let inv: Vec<f64> = (0..g.nodes()).map(|i| 1.0 / g.degree(i).sqrt()).collect();
        let scaled: Vec<f64> = (0..g.nodes())
            .flat_map(|i| (row_ptr[i]..row_ptr[i + 1]).map(move |e| (i, e)))
            .map(|(i, e)| w[e] * inv[i] * inv[cols[e]])
            .collect();
        let op = block::BlockOperator {
            row_ptr,
            cols,
            scaled: &scaled,
        };
        assert!(block_lanczos::largest(&op, nev, 1).unwrap().is_some());
    }
}
