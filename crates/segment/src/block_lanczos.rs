//! The largest eigenpairs of `M = D^{-1/2} W D^{-1/2}` by block Lanczos (four vectors at a
//! time) with full re-orthogonalization on a Chebyshev-filtered operator.
//!
//! **The filter.** Lanczos runs on `p(M)`, `p(θ) = T_q((θ − c)/e) / T_q((1 − c)/e)` with
//! `q = 6`: the Chebyshev polynomial that stays within `±1/T_q((1 − c)/e)` on the damped interval
//! `[−1, CUT]` (`c`, `e` its centre and half-width; `CUT = 0.5`) and grows faster than any other
//! polynomial of its degree above it. The bulk of the spectrum is squeezed into a sliver, so the
//! Krylov space resolves the top in fewer vectors (default scene, k = 21: 60 columns, against 84
//! for `((1 + θ)/2)^8` and 116 for `((1 + θ)/2)^4`), and the basis, its re-orthogonalization
//! (`∝ m²`) and the Ritz problems (`∝ m²`, `m³` once) shrink with it. `p` is increasing above the
//! cut and every damped eigenvalue maps below every undamped one, so when all the `nev` pairs
//! found lie above the cut they are the `nev` largest of `M`; otherwise (a graph whose wanted
//! eigenvalues reach below 0.5: the stage's graphs have θ_k ≥ 0.7 for k ≤ 22) the run is
//! repeated with `((1 + θ)/2)^8`, increasing on all of `[−1, 1]`, which needs no knowledge of the
//! spectrum. Such a run is cut short: Ritz values bound the eigenvalues of `p(M)` from below, so
//! when a basis of `2 nev + 16` vectors still has fewer than `nev` Ritz values above the damped
//! level, the wanted ones reach into the damped interval (whose crowded image Lanczos would
//! resolve only slowly) and the power filter takes over at once. Why 0.5: the cut should sit well inside the unwanted spectrum (near θ_{2k} on the
//! default scene: cuts 0.5–0.6 need 56–60 columns, 0.0 needs 72–80, 0.75, just below θ_{25},
//! 68–80); a cut estimated per call from a short unfiltered Lanczos probe cost more (1.3 ms for
//! 52 vectors, whose Ritz values still put it at 0.2) than it saved.
//!
//! **Why a block of four.** Single-vector Lanczos spent three quarters of its time in the sparse
//! product, bound by loads (an edge's column, weight and gathered `x_j`: three loads for one
//! multiply-add). With the block stored row by row, an edge's column and weight are read once
//! for four vectors and `x_j` is one contiguous 32-byte load (an AVX2 register, `pulp`'s run-time
//! dispatch compiling the loops for the processor); the `n × 4` block (42 kB at 1 300 nodes)
//! stays in the L1 cache; each row's edges are summed in four interleaved chains so that
//! consecutive multiply-adds do not wait on each other. Per vector a product costs about a
//! quarter of a single-vector one (20 µs for four vectors against 19 µs for one, 34 800 stored
//! edges); the basis grows four columns per step, so the re-orthogonalization is a product with
//! four columns (faer's matrix-matrix kernels) instead of a matrix-vector one.
//!
//! **One step**, `V_j` the current block, `V` all blocks so far: `Y = p(M) V_j`;
//! `Y −= V_{j−1} B_{j−1}ᵀ`, `A_j = V_jᵀ Y`, `Y −= V_j A_j` (the three-term recurrence, in
//! four-wide row loops); then `Y −= V (Vᵀ Y)` against the whole basis (classical Gram-Schmidt,
//! faer; a second pass when the first left less than 1/√2 of a column's norm, Daniel, Gragg,
//! Kaufman & Stewart), what it removes along `V_j` added to `A_j`; `Y = V_{j+1} B_j` by Cholesky
//! QR, twice (Yamamoto et al. 2015), or by modified Gram-Schmidt when `Y` is ill-conditioned or a
//! column vanished (an invariant direction: replaced by a random vector orthogonal to the basis).
//! The projected `T = Vᵀ p(M) V` is banded (half-bandwidth 4: `A_j` on the diagonal, the upper
//! triangular `B_j` beside it). Convergence is checked where the last two checks' residuals
//! extrapolate to the tolerance: Givens rotations reduce `T_m` to tridiagonal form (each bulge
//! chased down the band, Schwarz 1968) carrying the last four rows of their product, and the
//! tridiagonal QL iteration rotates those rows along, which gives every Ritz value and the last
//! four components `y_last` of its vector in `O(m² · 4)`; the residual of `(θ, V y)` is
//! `‖B_{m−1} y_last‖`. Once the wanted ones are below the tolerance, the Ritz vectors come from
//! faer's dense eigensolver on `T_m` (once), their Rayleigh quotients `θ = xᵀ M x` and true
//! residuals `‖M x − θ x‖` are computed, and accepted below 1e-8 (otherwise the filtered
//! tolerance is tightened and the iteration goes on). Every product and sum runs in a fixed order
//! (`Par::Seq`; the four SIMD lanes are the four vectors, never parts of one sum), so the result
//! depends neither on the thread count nor on the processor's vector width. A block method also
//! finds up to four copies of an exactly repeated eigenvalue (unit test on a ring).

use crate::Error;
use crate::block::{BlockOperator, Eigenpairs};
use crate::spectral::{dense_symmetric_eigen, dot};
use faer::{Mat, MatMut, MatRef, Par};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The block width: the vectors one sparse product carries.
const WIDTH: usize = 4;

/// The Chebyshev filter damps `[−1, CUT]` of `M`'s spectrum; see [`solve`].
const CUT: f64 = 0.5;

/// Degree of the Chebyshev filter.
const CHEBYSHEV_DEGREE: usize = 6;

/// Degree of the fallback filter `((1 + θ)/2)^q`.
const POWER_DEGREE: usize = 8;

/// Ritz pairs are accepted when their true residuals `‖M x − θ x‖` are below this (‖M‖ ≤ 1).
const TOL: f64 = 1e-8;

/// A column whose norm after orthogonalization is below this has vanished.
const VANISHED: f64 = 1e-10;

/// One row of an `n × WIDTH` block: the four vectors' entries at one node.
type Row = [f64; WIDTH];

/// A `WIDTH × WIDTH` matrix, row-major.
type Small = [[f64; WIDTH]; WIDTH];

/// `acc + w x`, lane by lane, each rounded once.
#[inline(always)]
fn fma(w: f64, x: &Row, acc: Row) -> Row {
    std::array::from_fn(|t| w.mul_add(x[t], acc[t]))
}

/// `dst = a (M src) + s src − prev` on row-major blocks (`prev` optional). Each row's edges
/// are summed in four interleaved chains (edge `e` into chain `e mod 4`, then
/// `(c0 + c1) + (c2 + c3)`), so that consecutive multiply-adds do not wait on each other; the
/// order is fixed.
#[inline(always)]
fn product(
    op: &BlockOperator<'_>,
    cols: &[u32],
    src: &[Row],
    prev: Option<&[Row]>,
    (a, s): (f64, f64),
    dst: &mut [Row],
) {
    for (i, out) in dst.iter_mut().enumerate() {
        let r = op.row_ptr[i]..op.row_ptr[i + 1];
        let (cols, weights) = (&cols[r.clone()], &op.scaled[r]);
        let mut c0 = [0.0f64; WIDTH];
        let mut c1 = [0.0f64; WIDTH];
        let mut c2 = [0.0f64; WIDTH];
        let mut c3 = [0.0f64; WIDTH];
        let (cols4, cols_rest) = cols.as_chunks::<4>();
        let (weights4, weights_rest) = weights.as_chunks::<4>();
        for (c, w) in cols4.iter().zip(weights4) {
            c0 = fma(w[0], &src[c[0] as usize], c0);
            c1 = fma(w[1], &src[c[1] as usize], c1);
            c2 = fma(w[2], &src[c[2] as usize], c2);
            c3 = fma(w[3], &src[c[3] as usize], c3);
        }
        let tail = [&mut c0, &mut c1, &mut c2, &mut c3];
        for (l, (&c, &w)) in cols_rest.iter().zip(weights_rest).enumerate() {
            *tail[l] = fma(w, &src[c as usize], *tail[l]);
        }
        let own = &src[i];
        let mx: Row = std::array::from_fn(|t| (c0[t] + c1[t]) + (c2[t] + c3[t]));
        *out = match prev {
            Some(p) => std::array::from_fn(|t| a * mx[t] + s * own[t] - p[i][t]),
            None => std::array::from_fn(|t| a * mx[t] + s * own[t]),
        };
    }
}

/// The filter polynomial `p` Lanczos runs on (`p(M)` has `M`'s eigenvectors; the `nev`
/// largest of `p(M)` are those of `M` when `p` is increasing over them and below them
/// elsewhere).
#[derive(Debug, Clone, Copy)]
enum Poly {
    /// `((1 + θ)/2)^q`: increasing on all of `[−1, 1]`, needs no knowledge of the spectrum.
    Power(usize),
    /// `T_q((θ − c)/e) / T_q((1 − c)/e)`, the Chebyshev polynomial that stays within
    /// `±1/T_q((1 − c)/e)` on the damped interval `[−1, cut]` (centre `c`, half-width `e`) and
    /// grows as fast as any polynomial of its degree above it.
    Chebyshev {
        centre: f64,
        half_width: f64,
        degree: usize,
        scale: f64,
    },
}

impl Poly {
    fn chebyshev(cut: f64, degree: usize) -> Self {
        let (centre, half_width) = (0.5 * (cut - 1.0), 0.5 * (cut + 1.0));
        let top = (1.0 - centre) / half_width;
        Self::Chebyshev {
            centre,
            half_width,
            degree,
            scale: 1.0 / (degree as f64 * top.acosh()).cosh(),
        }
    }

    /// The largest `|p|` on the damped interval (`None` for the power filter, which damps
    /// nothing).
    fn damped_level(self) -> Option<f64> {
        match self {
            Self::Power(_) => None,
            Self::Chebyshev { scale, .. } => Some(scale),
        }
    }

    /// `y = p(M) x`; `work` and `spare` are scratch blocks of the same size.
    #[inline(always)]
    fn apply(
        self,
        op: &BlockOperator<'_>,
        cols: &[u32],
        x: &[Row],
        y: &mut Vec<Row>,
        work: &mut Vec<Row>,
        spare: &mut Vec<Row>,
    ) {
        match self {
            Self::Power(q) => {
                product(op, cols, x, None, (0.5, 0.5), y);
                for _ in 1..q {
                    product(op, cols, y, None, (0.5, 0.5), work);
                    std::mem::swap(y, work);
                }
            }
            Self::Chebyshev {
                centre,
                half_width,
                degree,
                scale,
            } => {
                // T_0 = x, T_1 = (M − c) x / e, T_{k+1} = 2 (M − c) T_k / e − T_{k−1}.
                let (a, s) = (1.0 / half_width, -centre / half_width);
                spare.copy_from_slice(x);
                product(op, cols, spare, None, (a, s), y);
                for _ in 1..degree {
                    product(op, cols, y, Some(spare), (2.0 * a, 2.0 * s), work);
                    std::mem::swap(spare, y);
                    std::mem::swap(y, work);
                }
                for row in y.iter_mut() {
                    *row = std::array::from_fn(|t| scale * row[t]);
                }
            }
        }
    }
}

/// `aᵀ b` of two row-major blocks.
#[inline(always)]
fn gram(a: &[Row], b: &[Row]) -> Small {
    let mut g = [[0.0f64; WIDTH]; WIDTH];
    for (ar, br) in a.iter().zip(b) {
        for (c, gc) in g.iter_mut().enumerate() {
            *gc = fma(ar[c], br, *gc);
        }
    }
    g
}

/// `y ← y − x c` (`c` row-major: `y_r −= Σ_k x_r[k] c[k]`).
#[inline(always)]
fn sub_product(y: &mut [Row], x: &[Row], c: &Small) {
    for (yr, xr) in y.iter_mut().zip(x) {
        let mut acc = [0.0f64; WIDTH];
        for (k, ck) in c.iter().enumerate() {
            acc = fma(xr[k], ck, acc);
        }
        *yr = std::array::from_fn(|t| yr[t] - acc[t]);
    }
}

/// `out = x c`.
#[inline(always)]
fn product_into(out: &mut [Row], x: &[Row], c: &Small) {
    for (o, xr) in out.iter_mut().zip(x) {
        let mut acc = [0.0f64; WIDTH];
        for (k, ck) in c.iter().enumerate() {
            acc = fma(xr[k], ck, acc);
        }
        *o = acc;
    }
}

/// The transpose of a small matrix.
fn transpose(c: &Small) -> Small {
    std::array::from_fn(|i| std::array::from_fn(|j| c[j][i]))
}

/// Cholesky QR, twice (Yamamoto, Nakatsukasa, Yanagisawa & Fukaya 2015) on the row-major
/// block `y`: `G = yᵀy = RᵀR`, `y ← y R⁻¹`. Returns `R` with `y_before = y_after R` (upper
/// triangular). `None` (and `y` untouched) when a column's norm falls below [`VANISHED`] or
/// the block's condition number may exceed 1e6 (the second pass would then no longer restore
/// orthogonality to rounding); the caller falls back to [`orthonormalize_block`].
#[inline(always)]
fn cholesky_qr(y: &mut [Row], tmp: &mut [Row]) -> Option<Small> {
    let mut total: Small = std::array::from_fn(|i| std::array::from_fn(|j| f64::from(i == j)));
    for pass in 0..2 {
        let g = gram(y, y);
        let mut r = [[0.0f64; WIDTH]; WIDTH];
        for i in 0..WIDTH {
            for j in i..WIDTH {
                let s = g[i][j] - (0..i).map(|k| r[k][i] * r[k][j]).sum::<f64>();
                if i == j {
                    if s.partial_cmp(&(VANISHED * VANISHED)) != Some(std::cmp::Ordering::Greater) {
                        if pass > 0 {
                            // tmp holds y as it came in
                            y.copy_from_slice(tmp);
                        }
                        return None;
                    }
                    r[i][i] = s.sqrt();
                } else {
                    r[i][j] = s / r[i][i];
                }
            }
        }
        let (lo, hi) = (0..WIDTH).fold((f64::INFINITY, 0.0f64), |(lo, hi), i| {
            (lo.min(r[i][i]), hi.max(r[i][i]))
        });
        if pass == 0 && lo < 1e-6 * hi {
            return None;
        }
        // R⁻¹ by back substitution.
        let mut inv = [[0.0f64; WIDTH]; WIDTH];
        for c in 0..WIDTH {
            for i in (0..=c).rev() {
                let rhs = f64::from(i == c);
                let s = rhs - (i + 1..=c).map(|k| r[i][k] * inv[k][c]).sum::<f64>();
                inv[i][c] = s / r[i][i];
            }
        }
        tmp.copy_from_slice(y);
        product_into(y, tmp, &inv);
        // y_before = y_pass R_pass ⋯ R_first.
        total = std::array::from_fn(|i| {
            std::array::from_fn(|j| (0..WIDTH).map(|k| r[i][k] * total[k][j]).sum())
        });
    }
    Some(total)
}

/// `w ← w − V h`, `h = Vᵀ w`, for the `n × k` column-major block `w` and the columns
/// `c0..c1` of the column-major basis `v`; `h` (`(c1 − c0) × k`, column-major) is returned in
/// `coef`.
fn project_once(
    v: &[f64],
    n: usize,
    c0: usize,
    c1: usize,
    w: &mut [f64],
    k: usize,
    coef: &mut Vec<f64>,
) {
    use faer::linalg::matmul::matmul;
    let cols = c1 - c0;
    coef.clear();
    coef.resize(cols * k, 0.0);
    if cols == 0 {
        return;
    }
    let basis = MatRef::from_column_major_slice(&v[n * c0..n * c1], n, cols);
    matmul(
        MatMut::from_column_major_slice_mut(coef, cols, k),
        faer::Accum::Replace,
        basis.transpose(),
        MatRef::from_column_major_slice(w, n, k),
        1.0,
        Par::Seq,
    );
    matmul(
        MatMut::from_column_major_slice_mut(w, n, k),
        faer::Accum::Add,
        basis,
        MatRef::from_column_major_slice(coef, cols, k),
        -1.0,
        Par::Seq,
    );
}

/// Squared norms of the `k` columns of the column-major `n × k` block `w`.
fn column_norms_sq(w: &[f64], n: usize, k: usize) -> Vec<f64> {
    (0..k)
        .map(|c| dot(&w[c * n..(c + 1) * n], &w[c * n..(c + 1) * n]))
        .collect()
}

/// `w ← (I − V Vᵀ) w` against the basis' first `cols` columns by classical Gram-Schmidt,
/// the pass repeated when it left less than 1/√2 of some column's norm (Daniel, Gragg,
/// Kaufman & Stewart's criterion); each pass' coefficients `h = Vᵀ w` (`cols × k`,
/// column-major, in `h`) are handed to `on_pass`.
fn reorthogonalize(
    v: &[f64],
    n: usize,
    cols: usize,
    w: &mut [f64],
    k: usize,
    h: &mut Vec<f64>,
    mut on_pass: impl FnMut(&[f64]),
) {
    for _ in 0..2 {
        let before = column_norms_sq(w, n, k);
        project_once(v, n, 0, cols, w, k, h);
        on_pass(h);
        let after = column_norms_sq(w, n, k);
        if after.iter().zip(&before).all(|(a, b)| *a > 0.5 * b) {
            return;
        }
    }
}

/// Orthonormalizes the `WIDTH` columns of `w` (column-major, already orthogonal to the basis'
/// first `cols` columns) among themselves by modified Gram-Schmidt, twice, and returns `R`
/// (`w_before = w_after R`, row-major `WIDTH × WIDTH`, upper triangular). A column whose norm
/// falls below [`VANISHED`] is replaced by a random unit vector orthogonal to the basis and to
/// the block's earlier columns, its column of `R` below the diagonal kept and its diagonal 0.
/// `None` when no such vector can be found (the basis spans everything).
fn orthonormalize_block(
    v: &[f64],
    n: usize,
    cols: usize,
    w: &mut [f64],
    rng: &mut ChaCha8Rng,
) -> Option<[[f64; WIDTH]; WIDTH]> {
    let mut r = [[0.0f64; WIDTH]; WIDTH];
    let mut h = Vec::new();
    for c in 0..WIDTH {
        let (done, rest) = w.split_at_mut(c * n);
        let col = &mut rest[..n];
        for _ in 0..2 {
            for p in 0..c {
                let q = &done[p * n..(p + 1) * n];
                let h = dot(q, col);
                r[p][c] += h;
                for (x, qv) in col.iter_mut().zip(q) {
                    *x -= h * qv;
                }
            }
        }
        let norm = dot(col, col).sqrt();
        if norm > VANISHED {
            r[c][c] = norm;
            col.iter_mut().for_each(|x| *x /= norm);
            continue;
        }
        // Vanished: a fresh random direction, orthogonal to the basis and the block so far.
        let mut found = false;
        for _ in 0..3 {
            for x in col.iter_mut() {
                *x = rng.random::<f64>() - 0.5;
            }
            reorthogonalize(v, n, cols, col, 1, &mut h, |_| {});
            for _ in 0..2 {
                for p in 0..c {
                    let q = &done[p * n..(p + 1) * n];
                    let h = dot(q, col);
                    for (x, qv) in col.iter_mut().zip(q) {
                        *x -= h * qv;
                    }
                }
            }
            let norm = dot(col, col).sqrt();
            if norm > 1e-8 {
                col.iter_mut().for_each(|x| *x /= norm);
                found = true;
                break;
            }
        }
        if !found {
            return None;
        }
    }
    Some(r)
}

/// Eigenvalues (ascending) of the symmetric band matrix `t` (`m × m`, half-bandwidth
/// [`WIDTH`]) and the last [`WIDTH`] components of each unit eigenvector, in O(m² · WIDTH):
/// Givens rotations reduce `t` to tridiagonal form (each zeroed entry's bulge chased down the
/// band, Schwarz 1968), their product's last rows are carried along, and the tridiagonal QL
/// iteration ([`tridiagonal_eigen_rows`]) rotates those rows with it. `None` if the QL
/// iteration does not converge. The convergence checks need only these components, not the
/// `O(m³)` dense eigenvectors.
fn band_eigen_bottom(t: MatRef<'_, f64>) -> Option<(Vec<f64>, Vec<[f64; WIDTH]>)> {
    let m = t.nrows();
    let b = WIDTH;
    // Row-major copy (the rotations touch rows and columns alike; m ≤ a few hundred).
    let mut a: Vec<f64> = (0..m * m).map(|e| t[(e / m, e % m)]).collect();
    // rows[r] = row (m − WIDTH + r) of the accumulated rotations (starts as the identity's).
    let mut rows: Vec<Vec<f64>> = (0..b)
        .map(|r| {
            let mut row = vec![0.0f64; m];
            if m >= b {
                row[m - b + r] = 1.0;
            }
            row
        })
        .collect();
    // A ← G A Gᵀ with G rotating (p, p + 1) so that A[p + 1][k] becomes 0; the same rotation
    // applied to the carried rows' columns. Only the band and its bulge can be non-zero, so
    // the rotation touches columns p − b − 1 ..= p + b + 2 only.
    let rotate = |a: &mut [f64], rows: &mut [Vec<f64>], p: usize, k: usize| {
        let q = p + 1;
        let (x, y) = (a[p * m + k], a[q * m + k]);
        if y == 0.0 {
            return;
        }
        // (the entries are O(‖T‖) ≤ O(1): no overflow to guard against)
        let r = (x * x + y * y).sqrt();
        let (c, s) = (x / r, y / r);
        let lo = p.saturating_sub(b + 1);
        let hi = (q + b + 2).min(m);
        let (upper, lower) = a.split_at_mut(q * m);
        let (row_p, row_q) = (&mut upper[p * m + lo..p * m + hi], &mut lower[lo..hi]);
        for (u, v) in row_p.iter_mut().zip(row_q.iter_mut()) {
            let (up, vq) = (*u, *v);
            *u = c * up + s * vq;
            *v = c * vq - s * up;
        }
        for j in lo..hi {
            let (u, v) = (a[j * m + p], a[j * m + q]);
            a[j * m + p] = c * u + s * v;
            a[j * m + q] = c * v - s * u;
        }
        a[q * m + k] = 0.0;
        a[k * m + q] = 0.0;
        for row in rows.iter_mut() {
            let (u, v) = (row[p], row[q]);
            row[p] = c * u + s * v;
            row[q] = c * v - s * u;
        }
    };
    for k in 0..m.saturating_sub(2) {
        for i in (k + 2..(k + b + 1).min(m)).rev() {
            rotate(&mut a, &mut rows, i - 1, k);
            // The rotation of (i − 1, i) filled (i − 1 + b + 1, i − 1): chase it down.
            let (mut col, mut row) = (i - 1, i + b);
            while row < m {
                rotate(&mut a, &mut rows, row - 1, col);
                col = row - 1;
                row += b;
            }
        }
    }
    let diag: Vec<f64> = (0..m).map(|i| a[i * m + i]).collect();
    let off: Vec<f64> = (0..m.saturating_sub(1))
        .map(|i| a[(i + 1) * m + i])
        .collect();
    let (theta, rows) = tridiagonal_eigen_rows(&diag, &off, rows)?;
    let bottom = (0..m)
        .map(|e| std::array::from_fn(|r| rows[r][e]))
        .collect();
    Some((theta, bottom))
}

/// Eigenvalues (ascending) of the symmetric tridiagonal matrix with diagonal `diag` and
/// off-diagonal `off` (`off[i]` couples `i` and `i + 1`), and the given rows `R` of a matrix
/// times its eigenvectors, `R Z` (`rows[r][e]` for eigenvalue `e`): implicit QL with Wilkinson
/// shifts (the EISPACK `tql2` iteration), its rotations applied to `R` only. `None` if an
/// eigenvalue needs more than 60 iterations.
fn tridiagonal_eigen_rows(
    diag: &[f64],
    off: &[f64],
    mut rows: Vec<Vec<f64>>,
) -> Option<(Vec<f64>, Vec<Vec<f64>>)> {
    let m = diag.len();
    let mut d = diag.to_vec();
    let mut e = vec![0.0f64; m];
    e[..m.saturating_sub(1)].copy_from_slice(&off[..m.saturating_sub(1)]);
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
                for z in rows.iter_mut() {
                    let zf = z[i + 1];
                    z[i + 1] = s * z[i] + c * zf;
                    z[i] = c * z[i] - s * zf;
                }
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
    let theta = order.iter().map(|&i| d[i]).collect();
    let rows = rows
        .iter()
        .map(|z| order.iter().map(|&i| z[i]).collect())
        .collect();
    Some((theta, rows))
}

/// The `nev` largest eigenpairs of `M` (θ descending) by block Lanczos on `p(M)`, residuals
/// `‖M x − θ x‖ ≤ 1e-8`; `None` when that is not reached within the basis-size cap (the caller
/// falls back to the subspace iteration of `block.rs`).
pub(crate) fn largest(
    op: &BlockOperator<'_>,
    nev: usize,
    seed: u64,
) -> Result<Option<Eigenpairs>, Error> {
    pulp::Arch::new().dispatch(Solve { op, nev, seed })
}

/// [`largest`] as a [`pulp::WithSimd`], so that the four-wide row loops it inlines are compiled
/// for the processor's vector unit.
struct Solve<'a, 'b> {
    op: &'a BlockOperator<'b>,
    nev: usize,
    seed: u64,
}

impl pulp::WithSimd for Solve<'_, '_> {
    type Output = Result<Option<Eigenpairs>, Error>;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> Self::Output {
        solve(self.op, self.nev, self.seed)
    }
}

/// Appends the row-major block's columns to the column-major basis.
fn append_columns(v: &mut Vec<f64>, block: &[Row]) {
    for c in 0..WIDTH {
        v.extend(block.iter().map(|row| row[c]));
    }
}

/// [`orthonormalize_block`] on a row-major block (the rare path: a vanished or nearly
/// dependent column).
fn orthonormalize_rows(
    v: &[f64],
    n: usize,
    cols: usize,
    y: &mut [Row],
    rng: &mut ChaCha8Rng,
) -> Option<Small> {
    let mut w: Vec<f64> = Vec::with_capacity(n * WIDTH);
    append_columns(&mut w, y);
    let r = orthonormalize_block(v, n, cols, &mut w, rng)?;
    for (i, row) in y.iter_mut().enumerate() {
        *row = std::array::from_fn(|c| w[c * n + i]);
    }
    Some(r)
}

#[inline(always)]
fn solve(op: &BlockOperator<'_>, nev: usize, seed: u64) -> Result<Option<Eigenpairs>, Error> {
    // 32-bit columns: a third less to load per edge in the sparse products.
    let Ok(cols32) = op
        .cols
        .iter()
        .map(|&c| u32::try_from(c))
        .collect::<Result<Vec<u32>, _>>()
    else {
        return Ok(None);
    };
    let chebyshev = Poly::chebyshev(CUT, CHEBYSHEV_DEGREE);
    if let Run::Converged(found) = run(op, &cols32, nev, seed, chebyshev)? {
        // All found above the cut: then they are the nev largest (p is increasing there and
        // above every damped eigenvalue); otherwise the spectrum-agnostic filter decides.
        if found.0.iter().all(|&theta| theta > CUT) {
            return Ok(Some(found));
        }
    }
    match run(op, &cols32, nev, seed, Poly::Power(POWER_DEGREE))? {
        Run::Converged(found) => Ok(Some(found)),
        Run::Failed => Ok(None),
    }
}

/// The block tridiagonal `T = Vᵀ p(M) V`: `A_j` (symmetric) on the diagonal, `B_j` (upper
/// triangular) below it and `B_jᵀ` above.
#[derive(Default)]
struct Banded {
    diagonal: Vec<Small>,
    below: Vec<Small>,
}

impl Banded {
    /// Its leading `m × m` part, dense.
    fn dense(&self, m: usize) -> Mat<f64> {
        let mut t = Mat::<f64>::zeros(m, m);
        for (j, (a, b)) in self.diagonal.iter().zip(&self.below).enumerate() {
            let o = j * WIDTH;
            for r in 0..WIDTH {
                for c in 0..WIDTH {
                    if o + r < m && o + c < m {
                        t[(o + r, o + c)] = a[r][c];
                    }
                    if o + WIDTH + r < m && o + c < m {
                        t[(o + WIDTH + r, o + c)] = b[r][c];
                        t[(o + c, o + WIDTH + r)] = b[r][c];
                    }
                }
            }
        }
        t
    }
}

/// What one block Lanczos run ends with.
enum Run {
    /// The wanted eigenpairs, θ descending.
    Converged(Eigenpairs),
    /// Not converged within the basis cap, or the basis could not be extended.
    Failed,
}

#[inline(always)]
fn run(
    op: &BlockOperator<'_>,
    cols32: &[u32],
    nev: usize,
    seed: u64,
    poly: Poly,
) -> Result<Run, Error> {
    use faer::linalg::matmul::matmul;
    let n = op.nodes();
    let cap = (n.saturating_sub(WIDTH).min((12 * nev + 100).max(300)) / WIDTH) * WIDTH;
    if nev == 0 || cap < nev + 2 * WIDTH {
        return Ok(Run::Failed);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let zero = [0.0f64; WIDTH];
    let mut x: Vec<Row> = (0..n)
        .map(|_| std::array::from_fn(|_| rng.random::<f64>() - 0.5))
        .collect();
    let (mut y, mut y2, mut y3, mut tmp, mut prev) = (
        vec![zero; n],
        vec![zero; n],
        vec![zero; n],
        vec![zero; n],
        vec![zero; n],
    );
    if cholesky_qr(&mut x, &mut tmp).is_none()
        && orthonormalize_rows(&[], n, 0, &mut x, &mut rng).is_none()
    {
        return Ok(Run::Failed);
    }
    // The basis, column-major, grows a block per step (reserved for all of it; the steps taken
    // are usually far fewer than the cap, and untouched memory is never zeroed).
    let mut v: Vec<f64> = Vec::with_capacity(n * (cap + WIDTH));
    append_columns(&mut v, &x);
    // T = Vᵀ p(M) V: its diagonal blocks A_j and the B_j below them.
    let mut t = Banded::default();
    let mut b_prev = [[0.0f64; WIDTH]; WIDTH];
    let mut h = Vec::with_capacity((cap + WIDTH) * WIDTH);
    let mut w: Vec<f64> = Vec::with_capacity(n * WIDTH);
    let mut tol_filtered = TOL;
    let mut next_check = (nev + nev / 2 + 10).div_ceil(WIDTH) * WIDTH;
    let mut previous_check: Option<(usize, f64)> = None;
    let mut j = 0;
    loop {
        let cols = (j + 1) * WIDTH;
        // y = p(M) V_j.
        poly.apply(op, cols32, &x, &mut y, &mut y2, &mut y3);
        // The three-term recurrence: y −= V_{j−1} B_{j−1}ᵀ, A_j = V_jᵀ y, y −= V_j A_j.
        if j > 0 {
            sub_product(&mut y, &prev, &transpose(&b_prev));
        }
        let mut a = gram(&x, &y);
        for r in 0..WIDTH {
            for c in 0..r {
                let s = 0.5 * (a[r][c] + a[c][r]);
                a[r][c] = s;
                a[c][r] = s;
            }
        }
        sub_product(&mut y, &x, &a);
        // Full re-orthogonalization against the basis (classical Gram-Schmidt; a second pass
        // when the first left less than 1/√2 of a column's norm: Daniel, Gragg, Kaufman &
        // Stewart); what it removes from V_j's direction corrects A_j.
        // (faer's products want the block column-major: it packs a row-major one anew.)
        w.clear();
        append_columns(&mut w, &y);
        reorthogonalize(&v, n, cols, &mut w, WIDTH, &mut h, |h| {
            for (r, ar) in a.iter_mut().enumerate() {
                for (c, arc) in ar.iter_mut().enumerate() {
                    *arc += 0.5 * (h[c * cols + j * WIDTH + r] + h[r * cols + j * WIDTH + c]);
                }
            }
        });
        for (i, row) in y.iter_mut().enumerate() {
            *row = std::array::from_fn(|c| w[c * n + i]);
        }
        t.diagonal.push(a);
        // y = V_{j+1} B_j.
        let r = match cholesky_qr(&mut y, &mut tmp) {
            Some(r) => r,
            None => match orthonormalize_rows(&v, n, cols, &mut y, &mut rng) {
                Some(r) => r,
                None => return Ok(Run::Failed),
            },
        };
        t.below.push(r);
        append_columns(&mut v, &y);
        std::mem::swap(&mut prev, &mut x);
        std::mem::swap(&mut x, &mut y);
        b_prev = r;
        j += 1;
        let m = cols;
        if m < next_check && m < cap {
            continue;
        }
        // Ritz pairs of T_m; the residual of (θ, V y) is ‖B_j y_last‖.
        let Some((mu, bottom)) = band_eigen_bottom(t.dense(m).as_ref()) else {
            return Ok(Run::Failed);
        };
        // Ritz values bound the eigenvalues of p(M) from below, so nev of them above the
        // damped level prove the nev largest θ above the cut. Fewer once the basis holds twice
        // the wanted number: the wanted ones reach into the damped interval, whose crowded
        // image Lanczos would resolve only slowly; the caller's power filter takes over.
        if let Some(level) = poly.damped_level() {
            let undamped = mu.iter().filter(|&&u| u > level).count();
            if undamped < nev && m >= 2 * nev + 4 * WIDTH {
                return Ok(Run::Failed);
            }
        }
        let residual = |i: usize| -> f64 {
            let y_last = &bottom[m - 1 - i];
            r.iter()
                .map(|ra| {
                    ra.iter()
                        .zip(y_last)
                        .map(|(p, q)| p * q)
                        .sum::<f64>()
                        .powi(2)
                })
                .sum::<f64>()
                .sqrt()
        };
        let worst = (0..nev).map(residual).fold(0.0, f64::max);
        if worst > tol_filtered {
            if m >= cap {
                return Ok(Run::Failed);
            }
            // The residuals fall about geometrically in m: aim the next check at the m where
            // the last two checks extrapolate to the tolerance, one block to m/4 on.
            let step = match previous_check {
                Some((m0, r0)) if worst < r0 && m > m0 => {
                    let rate = (worst / r0).ln() / (m - m0) as f64;
                    ((tol_filtered / worst).ln() / rate).ceil() as usize
                }
                _ => m / 4,
            };
            previous_check = Some((m, worst));
            next_check = (m + step.clamp(WIDTH, (m / 4).max(WIDTH))).div_ceil(WIDTH) * WIDTH;
            continue;
        }
        // The Ritz vectors X = V_m Y (n × nev, row-major for the product with M), from T_m's
        // eigenvectors (faer's dense solver, once).
        let (_, s) = dense_symmetric_eigen(t.dense(m).as_ref())?;
        let top = Mat::<f64>::from_fn(m, nev, |r, c| s[(r, m - 1 - c)]);
        let mut xs = vec![0.0f64; n * nev];
        matmul(
            MatMut::from_row_major_slice_mut(&mut xs, n, nev),
            faer::Accum::Replace,
            MatRef::from_column_major_slice(&v[..n * m], n, m),
            top.as_ref(),
            1.0,
            Par::Seq,
        );
        // Back to M: Rayleigh quotients θ_i = x_iᵀ M x_i and the true residuals; when the
        // filtered tolerance was not tight enough, tighten it and go on.
        let mut mx = vec![0.0f64; n * nev];
        op.apply(nev, &xs, 1.0, 0.0, None, &mut mx);
        let mut theta = vec![0.0f64; nev];
        for (xr, mr) in xs.chunks_exact(nev).zip(mx.chunks_exact(nev)) {
            for c in 0..nev {
                theta[c] += xr[c] * mr[c];
            }
        }
        let mut res_sq = vec![0.0f64; nev];
        for (xr, mr) in xs.chunks_exact(nev).zip(mx.chunks_exact(nev)) {
            for c in 0..nev {
                res_sq[c] += (mr[c] - theta[c] * xr[c]).powi(2);
            }
        }
        let worst_m = res_sq.iter().map(|r| r.sqrt()).fold(0.0, f64::max);
        if worst_m > TOL {
            if m >= cap || tol_filtered <= 1e-14 {
                return Ok(Run::Failed);
            }
            tol_filtered = (tol_filtered * 0.5 * TOL / worst_m).max(1e-15);
            next_check = m + WIDTH;
            continue;
        }
        let mut order: Vec<usize> = (0..nev).collect();
        order.sort_by(|&a, &b| theta[b].total_cmp(&theta[a]).then(a.cmp(&b)));
        let vecs = Mat::<f64>::from_fn(n, nev, |r, c| xs[r * nev + order[c]]);
        return Ok(Run::Converged((
            order.iter().map(|&i| theta[i]).collect(),
            vecs,
        )));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::block::tests::{assert_largest_eigenpairs, dense_top, noisy_ring, operator_parts};
    use crate::graph::Graph;

    /// All eigenvalues of `M`, descending, by the dense solver.
    fn dense_descending(g: &Graph) -> Vec<f64> {
        dense_top(g, g.nodes())
    }

    /// Runs `largest` and checks its pairs against the dense solver.
    fn check_against_dense(g: &Graph, nev: usize) {
        let (row_ptr, cols, scaled) = operator_parts(g);
        let op = BlockOperator {
            row_ptr: &row_ptr,
            cols: &cols,
            scaled: &scaled,
        };
        let (theta, x) = largest(&op, nev, 7).unwrap().expect("converged");
        assert_largest_eigenpairs(g, nev, &theta, &x);
    }

    #[test]
    fn matches_the_dense_solver_on_a_clustered_graph() {
        check_against_dense(&noisy_ring(12, 50, 4), 14);
    }

    #[test]
    fn falls_back_to_the_power_filter_when_wanted_eigenvalues_lie_below_the_cut() {
        // A random graph of degree about 24: an expander, θ_2 ≈ 2√23/24 ≈ 0.4.
        let n = 400;
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let lists: Vec<Vec<(usize, f64)>> = (0..n)
            .map(|_| (0..12).map(|_| (rng.random_range(0..n), 1.0)).collect())
            .collect();
        let g = Graph::from_edge_lists(&lists);
        let dense = dense_descending(&g);
        assert!(
            dense[5] < CUT,
            "the test needs θ_6 < {CUT}, got {}",
            dense[5]
        );
        // the Chebyshev run alone does not give the six largest here
        let (row_ptr, cols, scaled) = operator_parts(&g);
        let op = BlockOperator {
            row_ptr: &row_ptr,
            cols: &cols,
            scaled: &scaled,
        };
        let cols32: Vec<u32> = cols.iter().map(|&c| c as u32).collect();
        if let Run::Converged((theta, _)) =
            run(&op, &cols32, 6, 7, Poly::chebyshev(CUT, CHEBYSHEV_DEGREE)).unwrap()
        {
            assert!(theta.iter().any(|&t| t <= CUT));
        }
        check_against_dense(&g, 6);
    }

    #[test]
    fn finds_repeated_eigenvalues() {
        // A ring of 300 equal edges: θ_j = cos(2πj/300), every j ≠ 0 twice.
        let n = 300;
        let lists: Vec<Vec<(usize, f64)>> = (0..n).map(|i| vec![((i + 1) % n, 1.0)]).collect();
        check_against_dense(&Graph::from_edge_lists(&lists), 7);
    }

    #[test]
    fn band_reduction_gives_the_dense_eigenvalues_and_last_components() {
        let m = 37;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut t = Mat::<f64>::zeros(m, m);
        for i in 0..m {
            for j in i..(i + WIDTH + 1).min(m) {
                let v = rng.random::<f64>() - 0.5;
                t[(i, j)] = v;
                t[(j, i)] = v;
            }
        }
        let (vals, vecs) = dense_symmetric_eigen(t.as_ref()).unwrap();
        let (theta, bottom) = band_eigen_bottom(t.as_ref()).unwrap();
        for e in 0..m {
            assert!(
                (vals[e] - theta[e]).abs() < 1e-12,
                "{e}: {} vs {}",
                vals[e],
                theta[e]
            );
            // the same unit vector up to its sign: compare the last WIDTH components
            let dense_last: Vec<f64> = (m - WIDTH..m).map(|r| vecs[(r, e)]).collect();
            let sign = if dense_last
                .iter()
                .zip(&bottom[e])
                .map(|(a, b)| a * b)
                .sum::<f64>()
                < 0.0
            {
                -1.0
            } else {
                1.0
            };
            for (a, b) in dense_last.iter().zip(&bottom[e]) {
                assert!((a - sign * b).abs() < 1e-9, "{e}: {a} vs {}", sign * b);
            }
        }
    }

    #[test]
    fn cholesky_qr_orthonormalizes_and_returns_the_triangular_factor() {
        let n = 200;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let y0: Vec<Row> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.random::<f64>() - 0.5))
            .collect();
        let mut y = y0.clone();
        let mut tmp = vec![[0.0; WIDTH]; n];
        let r = cholesky_qr(&mut y, &mut tmp).expect("well conditioned");
        let g = gram(&y, &y);
        for (a, ga) in g.iter().enumerate() {
            for (b, &gab) in ga.iter().enumerate() {
                let want = if a == b { 1.0 } else { 0.0 };
                assert!((gab - want).abs() < 1e-13, "QᵀQ[{a},{b}] = {gab}");
            }
        }
        for (yr, y0r) in y.iter().zip(&y0) {
            for c in 0..WIDTH {
                let back: f64 = (0..WIDTH).map(|k| yr[k] * r[k][c]).sum();
                assert!((back - y0r[c]).abs() < 1e-13);
            }
        }
        // a dependent block is refused (the caller's modified Gram-Schmidt handles it)
        let mut dependent: Vec<Row> = y0.iter().map(|r| [r[0], r[1], r[2], r[0] + r[1]]).collect();
        assert!(cholesky_qr(&mut dependent, &mut tmp).is_none());
    }
}
