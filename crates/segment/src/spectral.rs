//! Spectral embedding of a connected graph and its splitting: k-means on the row-normalized
//! eigenvectors (Ng, Jordan & Weiss) or recursive 2-way normalized cuts (Shi & Malik).
//!
//! With `W` the affinity and `D = diag(Σ_j w_ij)`, the normalized Laplacian is
//! `L = I − D^{-1/2} W D^{-1/2}`, eigenvalues in `[0, 2]`, `L (D^{1/2} 1) = 0`. Its smallest
//! eigenvectors are the largest of `M = D^{-1/2} W D^{-1/2}` (eigenvalues `θ = 1 − λ`). Large
//! components use Lanczos with full re-orthogonalization on the filtered sparse operator
//! `p(M) = ((I + M)/2)^4` (monotone on `[−1, 1]`, so the same eigenvectors in the same order,
//! with the relative gaps at the top widened: about 80 Lanczos steps instead of 130 for the
//! default scene's 21 vectors). There is no restart: the basis grows until the wanted Ritz
//! pairs' residuals `β_m |s_{m,i}|` are small, checked with an O(m²) QL sweep of the
//! tridiagonal; the Ritz vectors come from faer's dense self-adjoint eigensolver on `T_m`,
//! and are accepted when their true residuals `‖M x − θ x‖` are below 1e-8. If that does not
//! converge within its basis cap, the block Chebyshev-filtered subspace iteration of
//! `block.rs` (Zhou & Saad 2007) takes over; small components use the dense solver on
//! `L`. (faer's Krylov-Schur `partial_self_adjoint_eigen` hung on these graphs: its
//! re-orthogonalization loop never ends when the Krylov space becomes invariant; our Lanczos
//! continues from a fresh random vector then.) Everything runs sequentially
//! (`Par::Seq`) or per-column/per-restart on rayon with fixed reductions, so the result does
//! not depend on the rayon thread count.
//!
//! Single-vector Lanczos cannot see more than one copy of an exactly repeated eigenvalue
//! before its Krylov space is exhausted; exact repeats of the wanted eigenvalues need exact
//! graph symmetries (disconnected pieces are split off before), which weighted affinities of
//! noisy data do not have.

use crate::Error;
use crate::block;
use crate::graph::Graph;
use crate::kmeans;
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
        let op = NormalizedAffinity::new(graph, &inv_sqrt_degree);
        if let Some(found) = lanczos_largest(&op, nev, seed)? {
            return Ok(found);
        }
        let block_op = block::BlockOperator {
            row_ptr: op.row_ptr,
            cols: op.cols,
            scaled: &op.scaled,
        };
        if let Some((theta, vecs)) = block::largest(&block_op, nev, seed, 1e-8)? {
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

/// `M = D^{-1/2} W D^{-1/2}` in compressed rows (the graph's pattern, scaled weights).
struct NormalizedAffinity<'a> {
    row_ptr: &'a [usize],
    cols: &'a [usize],
    scaled: Vec<f64>,
}

impl<'a> NormalizedAffinity<'a> {
    fn new(graph: &'a Graph, inv_sqrt_degree: &[f64]) -> Self {
        let (row_ptr, cols, weights) = graph.csr();
        let mut scaled = Vec::with_capacity(weights.len());
        for i in 0..graph.nodes() {
            for e in row_ptr[i]..row_ptr[i + 1] {
                scaled.push(weights[e] * inv_sqrt_degree[i] * inv_sqrt_degree[cols[e]]);
            }
        }
        Self {
            row_ptr,
            cols,
            scaled,
        }
    }

    fn nodes(&self) -> usize {
        self.row_ptr.len() - 1
    }

    /// `y = M x`, row by row in a fixed order (four partial sums per row, for speed; the
    /// order is the same on every call and thread count).
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        for (i, yi) in y.iter_mut().enumerate() {
            let r = self.row_ptr[i]..self.row_ptr[i + 1];
            let cols = &self.cols[r.clone()];
            let w = &self.scaled[r];
            let mut acc = [0.0f64; 4];
            let mut c4 = cols.chunks_exact(4);
            let mut w4 = w.chunks_exact(4);
            for (c, w) in c4.by_ref().zip(w4.by_ref()) {
                for l in 0..4 {
                    acc[l] += w[l] * x[c[l]];
                }
            }
            let mut tail = 0.0;
            for (&j, &wj) in c4.remainder().iter().zip(w4.remainder()) {
                tail += wj * x[j];
            }
            *yi = (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail;
        }
    }
}

impl NormalizedAffinity<'_> {
    /// `y = p(M) x` with the filter `p(θ) = ((1 + θ)/2)^q`, `q` = [`FILTER_DEGREE`]: monotone
    /// on the spectrum `[−1, 1]` of `M` (so it keeps the order of the eigenvalues and the
    /// eigenvectors), it squeezes the unwanted lower part towards 0 and widens the relative
    /// gaps at the top, which Lanczos converges on in about `1/√q` as many steps.
    fn apply_filter(&self, x: &[f64], y: &mut [f64], scratch: &mut [f64]) {
        y.copy_from_slice(x);
        for _ in 0..FILTER_DEGREE {
            self.apply(y, scratch);
            for (yi, si) in y.iter_mut().zip(scratch.iter()) {
                *yi = 0.5 * (*yi + si);
            }
        }
    }
}

/// Degree of the Lanczos filter polynomial `((1 + θ)/2)^q`.
const FILTER_DEGREE: usize = 4;

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `w ← (I − V Vᵀ) w` by classical Gram-Schmidt, repeated once when the first pass left less
/// than 1/√2 of the norm (Daniel, Gragg, Kaufman & Stewart's criterion), `V` the first `cols`
/// columns of the column-major basis `v` (n rows); `h` is scratch of length ≥ cols. Returns
/// `‖w‖²` of the result (`dot(w, w)`, computed once: the callers need it next).
fn orthogonalize_against(v: &[f64], n: usize, cols: usize, w: &mut [f64], h: &mut [f64]) -> f64 {
    use faer::linalg::matmul::matmul;
    if cols == 0 {
        return dot(w, w);
    }
    let basis = MatRef::from_column_major_slice(&v[..n * cols], n, cols);
    let mut norm_sq = dot(w, w);
    for _ in 0..2 {
        {
            let wr = MatRef::from_column_major_slice(w, n, 1);
            let hm = faer::MatMut::from_column_major_slice_mut(&mut h[..cols], cols, 1);
            matmul(
                hm,
                faer::Accum::Replace,
                basis.transpose(),
                wr,
                1.0,
                Par::Seq,
            );
        }
        let hr = MatRef::from_column_major_slice(&h[..cols], cols, 1);
        let wm = faer::MatMut::from_column_major_slice_mut(w, n, 1);
        matmul(wm, faer::Accum::Add, basis, hr, -1.0, Par::Seq);
        let after = dot(w, w);
        if after > 0.5 * norm_sq {
            return after;
        }
        norm_sq = after;
    }
    norm_sq
}

/// The `nev` largest eigenpairs of `M = D^{-1/2} W D^{-1/2}` by Lanczos with full
/// re-orthogonalization (no restart) on the filtered `p(M) = ((I + M)/2)^4`, returned as the
/// smallest of `L = I − M` (ascending). The Ritz pairs of the tridiagonal `T_m` are checked at
/// growing `m` (where the last two checks' residuals extrapolate to the tolerance, at most
/// 25 % on); when their residuals `β_m |s_{m,i}|` are below the tolerance, the Ritz vectors'
/// Rayleigh quotients `θ = xᵀ M x` and true residuals `‖M x − θ x‖` are computed, and
/// accepted below 1e-8 (‖M‖ ≤ 1; otherwise the filtered tolerance is tightened and Lanczos
/// goes on).
/// An invariant Krylov space (`β ≈ 0`) continues from a fresh random vector orthogonal to it.
/// `None` when it has not converged at the basis-size cap.
fn lanczos_largest(
    op: &NormalizedAffinity<'_>,
    nev: usize,
    seed: u64,
) -> Result<Option<Eigenpairs>, Error> {
    const TOL: f64 = 1e-8;
    let n = op.nodes();
    let m_max = n.min((12 * nev + 100).max(300));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // The basis grows a column per step (reserved for all m_max + 1, filled as it grows: the
    // steps taken are usually far fewer than the cap, and untouched memory is never zeroed).
    let mut v: Vec<f64> = Vec::with_capacity(n * (m_max + 1));
    v.resize(n, 0.0);
    let mut h = vec![0.0f64; m_max + 1];
    let random_unit = |v: &mut [f64], cols: usize, h: &mut [f64], rng: &mut ChaCha8Rng| -> bool {
        let (basis, rest) = v.split_at_mut(n * cols);
        let w = &mut rest[..n];
        for x in w.iter_mut() {
            *x = rng.random::<f64>() - 0.5;
        }
        let norm = orthogonalize_against(basis, n, cols, w, h).sqrt();
        if norm <= 1e-8 {
            return false;
        }
        w.iter_mut().for_each(|x| *x /= norm);
        true
    };
    if !random_unit(&mut v, 0, &mut h, &mut rng) {
        return Ok(None);
    }
    let mut alpha: Vec<f64> = Vec::with_capacity(m_max);
    let mut beta: Vec<f64> = Vec::with_capacity(m_max);
    let mut w = vec![0.0f64; n];
    let mut scratch = vec![0.0f64; n];
    let mut tol_filtered = TOL;
    let mut next_check = (nev + nev / 2 + 10).min(m_max);
    let mut previous_check: Option<(usize, f64)> = None;
    for j in 0..m_max {
        op.apply_filter(&v[j * n..(j + 1) * n], &mut w, &mut scratch);
        let a = dot(&v[j * n..(j + 1) * n], &w);
        alpha.push(a);
        for (x, vj) in w.iter_mut().zip(&v[j * n..(j + 1) * n]) {
            *x -= a * vj;
        }
        if j > 0 {
            let b = beta[j - 1];
            for (x, vp) in w.iter_mut().zip(&v[(j - 1) * n..j * n]) {
                *x -= b * vp;
            }
        }
        let b = orthogonalize_against(&v, n, j + 1, &mut w, &mut h).sqrt();
        v.resize((j + 2) * n, 0.0);
        let exhausted = if b > 1e-10 {
            beta.push(b);
            for (dst, x) in v[(j + 1) * n..(j + 2) * n].iter_mut().zip(&w) {
                *dst = x / b;
            }
            false
        } else {
            beta.push(0.0);
            !random_unit(&mut v, j + 1, &mut h, &mut rng)
        };
        let m = j + 1;
        if m < nev || (m < next_check && m < m_max && !exhausted) {
            continue;
        }
        // Ritz values of T_m and the last components of their vectors (QL, O(m²)); the wanted
        // ones are the nev largest.
        let last = beta[m - 1];
        let Some((theta, bottom)) = tridiagonal_eigen_bottom(&alpha, &beta[..m - 1]) else {
            return Ok(None);
        };
        let worst = (0..nev)
            .map(|i| (last * bottom[m - 1 - i]).abs())
            .fold(0.0, f64::max);
        let converged = worst <= tol_filtered;
        if !converged && !exhausted {
            // The residuals fall about geometrically in m: aim the next check at the m where
            // the last two checks extrapolate to TOL, 4 to m/4 steps on.
            let step = match previous_check {
                Some((m0, r0)) if worst < r0 && m > m0 => {
                    let rate = (worst / r0).ln() / (m - m0) as f64;
                    ((tol_filtered / worst).ln() / rate).ceil() as usize
                }
                _ => m / 4,
            };
            previous_check = Some((m, worst));
            next_check = m + step.clamp(4, (m / 4).max(4));
            continue;
        }
        if !converged {
            return Ok(None);
        }
        // The Ritz vectors: T_m's eigenvectors (dense solver, once) mapped through V_m.
        let t = Mat::<f64>::from_fn(m, m, |r, c| {
            if r == c {
                alpha[r]
            } else if r + 1 == c {
                beta[r]
            } else if c + 1 == r {
                beta[c]
            } else {
                0.0
            }
        });
        let (theta_dense, s) = dense_symmetric_eigen(t.as_ref())?;
        debug_assert!((theta_dense[m - 1] - theta[m - 1]).abs() < 1e-8);
        let top = Mat::<f64>::from_fn(m, nev, |r, c| s[(r, m - 1 - c)]);
        let mut x = Mat::<f64>::zeros(n, nev);
        faer::linalg::matmul::matmul(
            x.as_mut(),
            faer::Accum::Replace,
            MatRef::from_column_major_slice(&v[..n * m], n, m),
            top.as_ref(),
            1.0,
            Par::Seq,
        );
        // Back to M: Rayleigh quotients θ_i = x_iᵀ M x_i and the true residuals; when the
        // filtered tolerance was not tight enough, tighten it and go on.
        let mut theta_m = Vec::with_capacity(nev);
        let mut worst_m = 0.0f64;
        for c in 0..nev {
            let xc: Vec<f64> = (0..n).map(|r| x[(r, c)]).collect();
            op.apply(&xc, &mut scratch);
            let rq = dot(&xc, &scratch);
            let res = scratch
                .iter()
                .zip(&xc)
                .map(|(mx, xi)| (mx - rq * xi).powi(2))
                .sum::<f64>()
                .sqrt();
            worst_m = worst_m.max(res);
            theta_m.push(rq);
        }
        if worst_m > TOL && !exhausted && m < m_max && tol_filtered > 1e-14 {
            tol_filtered = (tol_filtered * 0.5 * TOL / worst_m).max(1e-15);
            next_check = m + 4;
            continue;
        }
        if worst_m > TOL {
            return Ok(None);
        }
        let mut order: Vec<usize> = (0..nev).collect();
        order.sort_by(|&a, &b| theta_m[b].total_cmp(&theta_m[a]).then(a.cmp(&b)));
        let lambdas = order.iter().map(|&i| (1.0 - theta_m[i]).max(0.0)).collect();
        let x = Mat::<f64>::from_fn(n, nev, |r, c| x[(r, order[c])]);
        return Ok(Some((lambdas, x)));
    }
    Ok(None)
}

/// Eigenvalues (ascending) of the symmetric tridiagonal matrix with diagonal `diag` and
/// off-diagonal `off` (`off[i]` couples `i` and `i + 1`), and the last component of each
/// unit eigenvector: implicit QL with Wilkinson shifts (the EISPACK `tql2` iteration, its
/// rotations applied to the last row of the eigenvector matrix only). `None` if an eigenvalue
/// needs more than 60 iterations.
fn tridiagonal_eigen_bottom(diag: &[f64], off: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
    let m = diag.len();
    let mut d = diag.to_vec();
    let mut e = vec![0.0f64; m];
    e[..m.saturating_sub(1)].copy_from_slice(&off[..m.saturating_sub(1)]);
    let mut z = vec![0.0f64; m];
    if m == 0 {
        return Some((d, z));
    }
    z[m - 1] = 1.0;
    for l in 0..m {
        let mut iterations = 0;
        loop {
            let mut mm = l;
            while mm + 1 < m {
                let dd = d[mm].abs() + d[mm + 1].abs();
                if e[mm].abs() <= f64::EPSILON * dd {
                    break;
                }
                mm += 1;
            }
            if mm == l {
                break;
            }
            iterations += 1;
            if iterations > 60 {
                return None;
            }
            let mut g = (d[l + 1] - d[l]) / (2.0 * e[l]);
            let mut r = (g * g + 1.0).sqrt();
            g = d[mm] - d[l] + e[l] / (g + r.copysign(g));
            let (mut s, mut c, mut p) = (1.0f64, 1.0f64, 0.0f64);
            let mut underflow = false;
            for i in (l..mm).rev() {
                let f = s * e[i];
                let b = c * e[i];
                r = (f * f + g * g).sqrt();
                e[i + 1] = r;
                if r == 0.0 {
                    d[i + 1] -= p;
                    e[mm] = 0.0;
                    underflow = true;
                    break;
                }
                s = f / r;
                c = g / r;
                g = d[i + 1] - p;
                r = (d[i] - g) * s + 2.0 * c * b;
                p = s * r;
                d[i + 1] = g + p;
                g = c * r - b;
                let zf = z[i + 1];
                z[i + 1] = s * z[i] + c * zf;
                z[i] = c * z[i] - s * zf;
            }
            if underflow {
                continue;
            }
            d[l] -= p;
            e[l] = g;
            e[mm] = 0.0;
        }
    }
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| d[a].total_cmp(&d[b]).then(a.cmp(&b)));
    Some((
        order.iter().map(|&i| d[i]).collect(),
        order.iter().map(|&i| z[i]).collect(),
    ))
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

    #[test]
    fn tridiagonal_ql_gives_the_dense_eigenvalues_and_last_components() {
        let m = 40;
        let diag: Vec<f64> = (0..m).map(|i| ((i * 7) % 11) as f64 * 0.1 - 0.3).collect();
        let off: Vec<f64> = (0..m - 1)
            .map(|i| 0.05 + ((i * 3) % 5) as f64 * 0.07)
            .collect();
        let t = Mat::<f64>::from_fn(m, m, |r, c| {
            if r == c {
                diag[r]
            } else if r + 1 == c {
                off[r]
            } else if c + 1 == r {
                off[c]
            } else {
                0.0
            }
        });
        let (vals, vecs) = dense_symmetric_eigen(t.as_ref()).unwrap();
        let (theta, bottom) = tridiagonal_eigen_bottom(&diag, &off).unwrap();
        for i in 0..m {
            assert!(
                (vals[i] - theta[i]).abs() < 1e-12,
                "{i}: {} vs {}",
                vals[i],
                theta[i]
            );
            assert!(
                (vecs[(m - 1, i)].abs() - bottom[i].abs()).abs() < 1e-9,
                "{i}: {} vs {}",
                vecs[(m - 1, i)],
                bottom[i]
            );
        }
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

    /// A noisy ring of `groups` clusters: a connected graph without symmetries.
    fn noisy_ring(groups: usize, per: usize) -> Graph {
        let n = groups * per;
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut lists = vec![Vec::new(); n];
        for i in 0..n {
            for _ in 0..8 {
                let j = (i / per) * per + rng.random_range(0..per);
                lists[i].push((j, 0.5 + rng.random::<f64>()));
            }
            let next = ((i / per + 1) % groups) * per + rng.random_range(0..per);
            lists[i].push((next, 0.05 * rng.random::<f64>()));
        }
        Graph::from_edge_lists(&lists)
    }

    #[test]
    fn lanczos_matches_the_dense_solver_on_a_noisy_graph() {
        let g = noisy_ring(8, 60);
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
        // the Lanczos path was the one taken
        let inv: Vec<f64> = (0..g.nodes()).map(|i| 1.0 / g.degree(i).sqrt()).collect();
        assert!(
            lanczos_largest(&NormalizedAffinity::new(&g, &inv), nev, 1)
                .unwrap()
                .is_some()
        );
    }
}
