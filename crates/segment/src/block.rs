//! The largest eigenpairs of `M = D^{-1/2} W D^{-1/2}` by Chebyshev-filtered subspace
//! iteration (Zhou & Saad 2007) on a block of `b` vectors stored row by row, so that the
//! sparse product `M X` reads every edge once for all `b` columns (a sparse × dense
//! product: each edge `w_ij` scales the `b`-vector `x_j`, which the compiler vectorizes).
//!
//! One round: `Y = T_d((M − c)/e) X`, the Chebyshev polynomial of degree `d` that stays in
//! `[−1, 1]` on the damped interval `[−1, cut]` (`c`, `e` its centre and half width) and grows
//! as `cosh(d · acosh(x))` above it; `Y` orthonormalized by SVQB (Stathopoulos & Wu 2002:
//! `G = YᵀY = U Σ Uᵀ`, `Q = Y U Σ^{-1/2}`, twice); Rayleigh-Ritz on `span(Q)`: the eigenpairs
//! `(μ, S)` of `Qᵀ M Q`, Ritz vectors `X = Q S`, residuals `‖M x_j − μ_j x_j‖`. The cut of the
//! next round is the smallest Ritz value `μ_b` (Ritz values are below the eigenvalues, so
//! the wanted ones are never damped) and its degree the one at which the slowest wanted
//! residual reaches the tolerance, capped so that `T_d` at `θ = 1` stays below 1e6 (SVQB
//! then loses no digits). Every product and reduction runs in a fixed order (`Par::Seq`), so
//! the result does not depend on the thread count; the vectorized loops only reorder work
//! across columns, never a sum, so the result is also the scalar code's.
//!
//! Unlike single-vector Lanczos, a block method also finds exactly repeated eigenvalues.

use crate::Error;
use faer::{Mat, MatMut, MatRef, Par};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Eigenvalues and the eigenvectors as columns.
pub(crate) type Eigenpairs = (Vec<f64>, Mat<f64>);

/// `M = D^{-1/2} W D^{-1/2}` in compressed rows.
pub(crate) struct BlockOperator<'a> {
    pub(crate) row_ptr: &'a [usize],
    pub(crate) cols: &'a [usize],
    pub(crate) scaled: &'a [f64],
}

impl BlockOperator<'_> {
    pub(crate) fn nodes(&self) -> usize {
        self.row_ptr.len() - 1
    }

    /// `out = a (M x) + s x − prev` (`prev` optional) on `n × b` row-major blocks.
    pub(crate) fn apply(
        &self,
        b: usize,
        x: &[f64],
        a: f64,
        s: f64,
        prev: Option<&[f64]>,
        out: &mut [f64],
    ) {
        pulp::Arch::new().dispatch(Product {
            op: self,
            b,
            x,
            a,
            s,
            prev,
            out,
        });
    }
}

/// One [`BlockOperator::apply`], as a [`pulp::WithSimd`] so that its loops are compiled
/// for the widest vector instructions the processor has (chosen at run time).
struct Product<'a, 'b> {
    op: &'a BlockOperator<'b>,
    b: usize,
    x: &'a [f64],
    a: f64,
    s: f64,
    prev: Option<&'a [f64]>,
    out: &'a mut [f64],
}

impl pulp::WithSimd for Product<'_, '_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Self {
            op,
            b,
            x,
            a,
            s,
            prev,
            out,
        } = self;
        // Columns in chunks of 32, then 8, held in registers as four-wide lanes; every entry
        // is the same chain of fused multiply-adds in edge order (`mul_add` rounds once on
        // every processor).
        let mut acc = vec![0.0f64; b];
        for i in 0..op.nodes() {
            let r = op.row_ptr[i]..op.row_ptr[i + 1];
            let (cols, weights) = (&op.cols[r.clone()], &op.scaled[r]);
            let mut c0 = 0;
            while c0 + 32 <= b {
                let chunk = chunk_sum::<8>(cols, weights, x, b, c0);
                for (l, lane) in chunk.iter().enumerate() {
                    acc[c0 + 4 * l..c0 + 4 * l + 4].copy_from_slice(lane);
                }
                c0 += 32;
            }
            while c0 + 8 <= b {
                let chunk = chunk_sum::<2>(cols, weights, x, b, c0);
                for (l, lane) in chunk.iter().enumerate() {
                    acc[c0 + 4 * l..c0 + 4 * l + 4].copy_from_slice(lane);
                }
                c0 += 8;
            }
            if c0 < b {
                acc[c0..].fill(0.0);
                for (&j, &w) in cols.iter().zip(weights) {
                    let xj = &x[j * b + c0..(j + 1) * b];
                    for (u, &v) in acc[c0..].iter_mut().zip(xj) {
                        *u = w.mul_add(v, *u);
                    }
                }
            }
            let xi = &x[i * b..(i + 1) * b];
            let oi = &mut out[i * b..(i + 1) * b];
            match prev {
                Some(p) => {
                    let pi = &p[i * b..(i + 1) * b];
                    for (((o, &u), &v), &q) in oi.iter_mut().zip(&acc).zip(xi).zip(pi) {
                        *o = a * u + s * v - q;
                    }
                }
                None => {
                    for ((o, &u), &v) in oi.iter_mut().zip(&acc).zip(xi) {
                        *o = a * u + s * v;
                    }
                }
            }
        }
    }
}

/// `Σ_e w_e x_{j_e}[c0 .. c0 + 4 L]` over one row's edges, as `L` four-wide lanes.
#[inline(always)]
fn chunk_sum<const L: usize>(
    cols: &[usize],
    weights: &[f64],
    x: &[f64],
    b: usize,
    c0: usize,
) -> [[f64; 4]; L] {
    let mut lanes = [[0.0f64; 4]; L];
    for (&j, &w) in cols.iter().zip(weights) {
        let xj = &x[j * b + c0..j * b + c0 + 4 * L];
        for (l, lane) in lanes.iter_mut().enumerate() {
            *lane = [
                w.mul_add(xj[4 * l], lane[0]),
                w.mul_add(xj[4 * l + 1], lane[1]),
                w.mul_add(xj[4 * l + 2], lane[2]),
                w.mul_add(xj[4 * l + 3], lane[3]),
            ];
        }
    }
    lanes
}

fn view(x: &[f64], n: usize, b: usize) -> MatRef<'_, f64> {
    MatRef::from_row_major_slice(x, n, b)
}

fn view_mut(x: &mut [f64], n: usize, b: usize) -> MatMut<'_, f64> {
    MatMut::from_row_major_slice_mut(x, n, b)
}

/// `out = lhs · rhs` (sequential faer product).
fn mul(out: MatMut<'_, f64>, lhs: MatRef<'_, f64>, rhs: MatRef<'_, f64>) {
    faer::linalg::matmul::matmul(out, faer::Accum::Replace, lhs, rhs, 1.0, Par::Seq);
}

/// Orthonormalizes the columns of the row-major `n × b` block in place by SVQB, twice;
/// directions whose Gram eigenvalue is below 1e-28 of the largest are replaced by random
/// ones and the pass repeated (at most three times).
fn svqb(y: &mut [f64], n: usize, b: usize, rng: &mut ChaCha8Rng) -> Result<(), Error> {
    let mut tmp = vec![0.0f64; n * b];
    let mut pass = 0;
    let mut refills = 0;
    while pass < 2 {
        let mut g = Mat::<f64>::zeros(b, b);
        mul(g.as_mut(), view(y, n, b).transpose(), view(y, n, b));
        // Scale to unit diagonal first (the D of SVQB), for the conditioning.
        let d: Vec<f64> = (0..b).map(|j| g[(j, j)].max(0.0).sqrt()).collect();
        let dmax = d.iter().copied().fold(0.0, f64::max);
        let inv_d: Vec<f64> = d
            .iter()
            .map(|&v| {
                if v > 1e-300 * dmax.max(1e-300) {
                    1.0 / v
                } else {
                    0.0
                }
            })
            .collect();
        for r in 0..b {
            for c in 0..b {
                g[(r, c)] *= inv_d[r] * inv_d[c];
            }
        }
        let (vals, u) = crate::spectral::dense_symmetric_eigen(g.as_ref())?;
        let top = vals.last().copied().unwrap_or(0.0).max(0.0);
        // Directions the block has numerically lost (Gram eigenvalue at most 1e-28 of the
        // largest, or NaN) and columns that vanished.
        let weak = (0..b)
            .filter(|&j| vals[j].partial_cmp(&(1e-28 * top)) != Some(std::cmp::Ordering::Greater))
            .count();
        let zero_columns: Vec<usize> = (0..b).filter(|&j| inv_d[j] == 0.0).collect();
        if (weak > 0 || !zero_columns.is_empty()) && refills < 3 {
            // Replace as many columns as there are lost directions (the vanished ones first,
            // then the last ones) by random vectors, and start over.
            let mut replace = zero_columns.clone();
            for j in (0..b).rev() {
                if replace.len() >= weak.max(zero_columns.len()) {
                    break;
                }
                if !replace.contains(&j) {
                    replace.push(j);
                }
            }
            for &j in &replace {
                for r in 0..n {
                    y[r * b + j] = rng.random::<f64>() - 0.5;
                }
            }
            refills += 1;
            pass = 0;
            continue;
        }
        // Q = Y D^{-1} U Σ^{-1/2}
        let t = Mat::<f64>::from_fn(b, b, |r, c| {
            let s = vals[c].max(1e-300 * top.max(1e-300));
            inv_d[r] * u[(r, c)] / s.sqrt()
        });
        mul(view_mut(&mut tmp, n, b), view(y, n, b), t.as_ref());
        y.copy_from_slice(&tmp);
        pass += 1;
    }
    Ok(())
}

/// The `nev` largest eigenpairs of `M` (descending θ) by Chebyshev-filtered subspace
/// iteration, residuals `‖M x − θ x‖ ≤ tol`; `None` when that is not reached in 60 rounds.
pub(crate) fn largest(
    op: &BlockOperator<'_>,
    nev: usize,
    seed: u64,
    tol: f64,
) -> Result<Option<Eigenpairs>, Error> {
    const ROUNDS: usize = 60;
    /// The largest growth `T_d(x(θ = 1))` of one round's filter.
    const GROWTH_MAX: f64 = 1e6;
    let n = op.nodes();
    // Block size: the wanted ones plus a margin, rounded up to a multiple of 8 (the vector
    // width the sparse product is vectorized for).
    let b = (nev + (nev / 2).max(8)).div_ceil(8) * 8;
    let b = b.min(n);
    if nev == 0 || nev > b {
        return Ok(None);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x: Vec<f64> = (0..n * b).map(|_| rng.random::<f64>() - 0.5).collect();
    let mut prev = vec![0.0f64; n * b];
    let mut next = vec![0.0f64; n * b];
    // The first round damps [−1, 0] (half the spectrum of M) with degree 8.
    let mut cut = 0.0f64;
    let mut degree = 8usize;
    for _ in 0..ROUNDS {
        // Y = T_d((M − c)/e) X by the three-term recurrence.
        let lo = -1.0;
        let (c, e) = (0.5 * (cut + lo), 0.5 * (cut - lo));
        prev.copy_from_slice(&x);
        op.apply(b, &prev, 1.0 / e, -c / e, None, &mut x);
        for _ in 1..degree {
            op.apply(b, &x, 2.0 / e, -2.0 * c / e, Some(&prev), &mut next);
            std::mem::swap(&mut prev, &mut x);
            std::mem::swap(&mut x, &mut next);
        }
        svqb(&mut x, n, b, &mut rng)?;
        // Rayleigh-Ritz.
        op.apply(b, &x, 1.0, 0.0, None, &mut next);
        let mut h = Mat::<f64>::zeros(b, b);
        mul(h.as_mut(), view(&x, n, b).transpose(), view(&next, n, b));
        for i in 0..b {
            for j in 0..i {
                let s = 0.5 * (h[(i, j)] + h[(j, i)]);
                h[(i, j)] = s;
                h[(j, i)] = s;
            }
        }
        let (vals, s) = crate::spectral::dense_symmetric_eigen(h.as_ref())?;
        // Descending.
        let s = Mat::<f64>::from_fn(b, b, |r, c| s[(r, b - 1 - c)]);
        let mu: Vec<f64> = (0..b).map(|j| vals[b - 1 - j]).collect();
        mul(view_mut(&mut prev, n, b), view(&x, n, b), s.as_ref());
        std::mem::swap(&mut x, &mut prev);
        mul(view_mut(&mut prev, n, b), view(&next, n, b), s.as_ref());
        // prev = M X now; residuals of the wanted columns.
        let mut res = vec![0.0f64; nev];
        for r in 0..n {
            for (j, rj) in res.iter_mut().enumerate() {
                let v = prev[r * b + j] - mu[j] * x[r * b + j];
                *rj += v * v;
            }
        }
        let res: Vec<f64> = res.into_iter().map(f64::sqrt).collect();
        let worst = res.iter().copied().fold(0.0, f64::max);
        if worst <= tol {
            let vecs = Mat::<f64>::from_fn(n, nev, |r, c| x[r * b + c]);
            return Ok(Some((mu[..nev].to_vec(), vecs)));
        }
        // Next round: damp up to the smallest Ritz value; the degree where the slowest
        // wanted residual reaches tol (T_d(x) ≈ e^{d acosh x} / 2), capped.
        cut = mu[b - 1].clamp(-0.9, 0.99);
        let (c, e) = (0.5 * (cut + lo), 0.5 * (cut - lo));
        let rate = |theta: f64| ((theta - c) / e).max(1.0 + 1e-12).acosh();
        let needed = (0..nev)
            .filter(|&j| res[j] > tol)
            .map(|j| ((2.0 * res[j] / tol).ln() / rate(mu[j])).ceil())
            .fold(1.0, f64::max);
        let cap = ((2.0 * GROWTH_MAX).ln() / rate(1.0)).floor().max(2.0);
        degree = needed.clamp(2.0, cap.min(40.0)) as usize;
    }
    Ok(None)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::graph::Graph;

    /// `M`'s compressed rows for a graph (row pointers, columns, scaled weights).
    pub(crate) fn operator_parts(g: &Graph) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
        let (row_ptr, cols, w) = g.csr();
        let inv: Vec<f64> = (0..g.nodes()).map(|i| 1.0 / g.degree(i).sqrt()).collect();
        let mut scaled = Vec::with_capacity(w.len());
        for i in 0..g.nodes() {
            for e in row_ptr[i]..row_ptr[i + 1] {
                scaled.push(w[e] * inv[i] * inv[cols[e]]);
            }
        }
        (row_ptr.to_vec(), cols.to_vec(), scaled)
    }

    /// The largest eigenvalues of M by the dense solver, descending.
    pub(crate) fn dense_top(g: &Graph, nev: usize) -> Vec<f64> {
        let (row_ptr, cols, scaled) = operator_parts(g);
        let n = g.nodes();
        let mut m = Mat::<f64>::zeros(n, n);
        for i in 0..n {
            for e in row_ptr[i]..row_ptr[i + 1] {
                m[(i, cols[e])] = scaled[e];
            }
        }
        let (vals, _) = crate::spectral::dense_symmetric_eigen(m.as_ref()).unwrap();
        vals.iter().rev().take(nev).copied().collect()
    }

    /// Asserts that `(theta, x)` are the `nev` largest eigenpairs of the graph's `M`: the
    /// eigenvalues within 1e-10 of the dense solver's, the residuals `‖M x − θ x‖ ≤ 1e-8` and
    /// `XᵀX = I` within 1e-10.
    pub(crate) fn assert_largest_eigenpairs(g: &Graph, nev: usize, theta: &[f64], x: &Mat<f64>) {
        let (row_ptr, cols, scaled) = operator_parts(g);
        let op = BlockOperator {
            row_ptr: &row_ptr,
            cols: &cols,
            scaled: &scaled,
        };
        let dense = dense_top(g, nev);
        assert_eq!(theta.len(), nev);
        for (j, (t, d)) in theta.iter().zip(&dense).enumerate() {
            assert!((t - d).abs() < 1e-10, "θ_{j}: {t} vs dense {d}");
        }
        let n = g.nodes();
        let xr: Vec<f64> = (0..n * nev).map(|e| x[(e / nev, e % nev)]).collect();
        let mut mx = vec![0.0; n * nev];
        op.apply(nev, &xr, 1.0, 0.0, None, &mut mx);
        for j in 0..nev {
            let r: f64 = (0..n)
                .map(|i| (mx[i * nev + j] - theta[j] * xr[i * nev + j]).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(r <= 1e-8, "residual of vector {j}: {r}");
        }
        let mut g_ = Mat::<f64>::zeros(nev, nev);
        mul(g_.as_mut(), x.as_ref().transpose(), x.as_ref());
        for r in 0..nev {
            for c in 0..nev {
                let want = if r == c { 1.0 } else { 0.0 };
                assert!(
                    (g_[(r, c)] - want).abs() < 1e-10,
                    "XᵀX[{r},{c}] = {}",
                    g_[(r, c)]
                );
            }
        }
    }

    fn check(g: &Graph, nev: usize) {
        let (row_ptr, cols, scaled) = operator_parts(g);
        let op = BlockOperator {
            row_ptr: &row_ptr,
            cols: &cols,
            scaled: &scaled,
        };
        let (theta, x) = largest(&op, nev, 3, 1e-8).unwrap().expect("converged");
        assert_largest_eigenpairs(g, nev, &theta, &x);
    }

    /// Clusters of `per` nodes with 8 random strong edges each and one weak edge to the next
    /// cluster of a ring: connected, no symmetries, the wanted eigenvalues well above 0.5.
    pub(crate) fn noisy_ring(groups: usize, per: usize, seed: u64) -> Graph {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut lists = vec![Vec::new(); groups * per];
        for (i, list) in lists.iter_mut().enumerate() {
            for _ in 0..8 {
                list.push((
                    (i / per) * per + rng.random_range(0..per),
                    0.5 + rng.random::<f64>(),
                ));
            }
            let next = ((i / per + 1) % groups) * per + rng.random_range(0..per);
            list.push((next, 0.05 * rng.random::<f64>()));
        }
        Graph::from_edge_lists(&lists)
    }

    #[test]
    fn matches_the_dense_solver_on_a_noisy_graph() {
        check(&noisy_ring(8, 60, 4), 10);
    }

    #[test]
    fn finds_both_copies_of_repeated_eigenvalues() {
        // A ring of 200 equal edges: θ_j = cos(2πj/200), every j ≠ 0, 100 twice.
        let n = 200;
        let lists: Vec<Vec<(usize, f64)>> = (0..n).map(|i| vec![((i + 1) % n, 1.0)]).collect();
        check(&Graph::from_edge_lists(&lists), 5);
    }
}
