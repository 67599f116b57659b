//! Spectral embedding of a connected graph and its splitting: k-means on the row-normalized
//! eigenvectors (Ng, Jordan & Weiss) or recursive 2-way normalized cuts (Shi & Malik).
//!
//! With `W` the affinity and `D = diag(Σ_j w_ij)`, the normalized Laplacian is
//! `L = I − D^{-1/2} W D^{-1/2}`, eigenvalues in `[0, 2]`, `L (D^{1/2} 1) = 0`. Its smallest
//! eigenvectors are the largest of `A = I + D^{-1/2} W D^{-1/2} = 2I − L` (eigenvalues
//! `μ = 2 − λ ≥ 0`, so "largest magnitude", what faer's Krylov-Schur solver finds, is
//! "smallest λ"). Large components use Chebyshev-filtered subspace iteration on the sparse
//! `A` (Zhou & Saad 2007) with a Rayleigh-Ritz step solved by faer's dense self-adjoint
//! eigensolver; small ones the dense solver on `L`. (faer's Krylov-Schur
//! `partial_self_adjoint_eigen` hung on these graphs: its re-orthogonalization loop never
//! ends when the Krylov space becomes invariant.) Everything runs with `Par::Seq` or
//! per-column rayon work, so the result does not depend on the rayon thread count.

use crate::Error;
use crate::graph::Graph;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::{Mat, MatRef, Par};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Eigenvalues (ascending) and the eigenvectors as columns.
type Eigenpairs = (Vec<f64>, Mat<f64>);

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
}
