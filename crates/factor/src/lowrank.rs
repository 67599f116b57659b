//! Rank-r factorization with missing data: damped variable projection (Wiberg family) with a
//! ridge continuation.
//!
//! Minimize `f(U, V) = ‖W ⊙ (M − U Vᵀ)‖²` over `U` (m × r) and `V` (n × r). For a fixed `U`
//! the optimal `V` is a separate small least-squares problem per column j on its observed rows
//! `O_j`: `v_j = (U_jᵀ U_j)⁻¹ U_jᵀ m_j`. Variable projection eliminates V and minimizes the
//! reduced cost `φ(U) = Σ_j ‖P⊥_j m_j‖²` with `P⊥_j = I − U_j (U_jᵀ U_j)⁻¹ U_jᵀ`. We take
//! Gauss-Newton steps with the Kaufman (Ruhe-Wedin) approximation of the reduced Jacobian,
//! `J_j = −P⊥_j (S_j ⊗ v_jᵀ)`, so that `JᵀJ = Σ_j (S_jᵀ P⊥_j S_j) ⊗ (v_j v_jᵀ)` and
//! `Jᵀr = −((W ⊙ R) V)`, damped Levenberg-Marquardt style (`JᵀJ + λ I`), as in Hong &
//! Fitzgibbon's RW2 / Okatani & Deguchi's damped Wiberg. U stays orthonormal: the step is
//! confined to the horizontal space `Uᵀ Δ = 0` (the gradient is projected and
//! `s · (U Uᵀ ⊗ I)` is added to the system, s = mean diagonal of `JᵀJ`: Hong & Fitzgibbon's
//! projection constraint) and the trial point is the retraction `qf(U + Δ)` (thin QR).
//!
//! **Ridge continuation (issue 24).** On track-shaped masks (each column seen in one run of
//! consecutive frames) the plain method falls into wrong minima from 5-50 % of the
//! random starts. Each stage k minimizes the ridge-regularized reduced cost
//! `φ_μ(U) = Σ_j min_v ‖m_j − U_j v‖² + μ ‖v‖²`, `v_j = (U_jᵀ U_j + μ I)⁻¹ U_jᵀ m_j`, on
//! orthonormal U (there `μ ‖V‖² = μ ‖U Vᵀ‖²_F`), from the previous stage's U, with
//! `μ = ρ_k · fill`, `ρ_k = ρ₀ · decay^k`, and the plain `φ = φ_0` once `ρ_k < ρ_end`. The
//! ridge bounds `‖v_j‖` of the columns whose `U_j` is nearly singular, which dominate the plain
//! cost's landscape away from the optimum. It must stay moderate (ρ₀ = 2: μ about twice the mean
//! eigenvalue of `U_jᵀ U_j`): for large μ, `φ_μ` tends to the zero-filled PCA
//! (`max tr(Uᵀ Σ_j m̃_j m̃_jᵀ U)`), whose basin was a wrong minimum on one planted banded
//! problem (ρ₀ = 10 sent 12 of 20 starts there). The same RW2 approximation holds with
//! `P_j = I − U_j (U_jᵀ U_j + μ I)⁻¹ U_jᵀ` (the top-left block of the augmented projector of
//! `[U_j; √μ I]`). Every column is solved by Householder QR of `[U_j; √μ I]`, accurate when
//! `U_j` is ill-conditioned (the normal equations square its condition number and gave a
//! non-positive `JᵀJ`). A stage ends when a step lowers its cost by less than
//! `ridge_stage_tolerance`; the start stays random.
//!
//! Restarts: U from a standard normal per restart, each from ChaCha8 stream `restart` of
//! `seed`; run in parallel, reported in restart order. The report gives the best RMS over the
//! observed entries `sqrt(f / n_obs)` and the share of restarts within a relative `agree_tol`
//! of it.

use crate::Error;
use crate::measurement::MatrixWithMask;
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

/// Parameters of [`low_rank_missing`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LowRankParams {
    /// Number of random restarts (default 20; ≥ 1).
    pub restarts: usize,
    /// Maximum damped Gauss-Newton iterations per restart, over all stages of the ridge
    /// continuation (default 500; ≥ 1).
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction (default 1e-10).
    pub tolerance: f64,
    /// Relative tolerance for a restart to count as reaching the best RMS (default 1e-6).
    pub agree_tol: f64,
    /// Seed of the restarts (default 0).
    pub seed: u64,
    /// First ridge `ρ₀` of the continuation (default 2; ≥ 0, 0 = no continuation, the plain
    /// damped RW2 from the random start). The ridge on the eliminated side is
    /// `μ = ρ · fill`, `fill = n_obs / (m n)`: for orthonormal U that is the mean eigenvalue of
    /// a column's `U_jᵀ U_j`, so ρ is free of the data's units and of the matrix size.
    pub ridge_start: f64,
    /// Factor applied to ρ after each stage (default 0.1; in (0, 1)).
    pub ridge_decay: f64,
    /// Once ρ falls below this, the plain cost (μ = 0) is solved (default 1e-6; in (0, 1)).
    pub ridge_end: f64,
    /// A ridge stage ends when an accepted step lowers its cost by less than this fraction
    /// or no step lowers it (default 1e-4; in (0, 1)).
    pub ridge_stage_tolerance: f64,
}

impl Default for LowRankParams {
    fn default() -> Self {
        Self {
            restarts: 20,
            max_iterations: 500,
            tolerance: 1e-10,
            agree_tol: 1e-6,
            seed: 0,
            ridge_start: 2.0,
            ridge_decay: 0.1,
            ridge_end: 1e-6,
            ridge_stage_tolerance: 1e-4,
        }
    }
}

impl LowRankParams {
    /// Checks every field; names the bad one.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field: &str, problem: String| {
            Err(Error::InvalidParam {
                field: field.into(),
                problem,
            })
        };
        if self.restarts == 0 {
            return bad("restarts", "must be at least 1".into());
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", "must be at least 1".into());
        }
        if !(self.tolerance > 0.0 && self.tolerance < 1.0) {
            return bad(
                "tolerance",
                format!("must be in (0, 1), is {}", self.tolerance),
            );
        }
        if !(self.agree_tol > 0.0 && self.agree_tol < 1.0) {
            return bad(
                "agree_tol",
                format!("must be in (0, 1), is {}", self.agree_tol),
            );
        }
        if !(self.ridge_start >= 0.0 && self.ridge_start.is_finite()) {
            return bad(
                "ridge_start",
                format!("must be finite and ≥ 0, is {}", self.ridge_start),
            );
        }
        for (field, x) in [
            ("ridge_decay", self.ridge_decay),
            ("ridge_end", self.ridge_end),
            ("ridge_stage_tolerance", self.ridge_stage_tolerance),
        ] {
            if !(x > 0.0 && x < 1.0) {
                return bad(field, format!("must be in (0, 1), is {x}"));
            }
        }
        Ok(())
    }
}

/// One restart's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct RestartOutcome {
    /// RMS over the observed entries at the end.
    pub rms: f64,
    /// Iterations taken (accepted or not).
    pub iterations: usize,
    /// Whether it stopped by the tolerance (not by the iteration cap or a stuck damping).
    pub converged: bool,
}

/// What [`low_rank_missing`] reports.
#[derive(Debug, Clone, PartialEq)]
pub struct LowRankReport {
    /// The best RMS over observed entries, `sqrt(‖mask ⊙ (M − U Vᵀ)‖² / n_obs)`.
    pub best_rms: f64,
    /// Share of restarts whose RMS is within `agree_tol · best_rms` of the best.
    pub share_at_best: f64,
    /// Number of restarts.
    pub restarts: usize,
    /// Every restart, in order.
    pub outcomes: Vec<RestartOutcome>,
    /// `U` (m × r) of the best restart (orthonormal columns when m ≤ n; otherwise `V` is the
    /// orthonormal factor: the solver works on the transpose so that the shorter side is
    /// optimized and the longer one eliminated).
    pub u: DMatrix<f64>,
    /// `V` (n × r) of the best restart, so that `M ≈ U Vᵀ`.
    pub v: DMatrix<f64>,
    /// Number of observed entries.
    pub observed: usize,
}

impl LowRankReport {
    /// The completed matrix `U Vᵀ`.
    pub fn completed(&self) -> DMatrix<f64> {
        &self.u * self.v.transpose()
    }
}

/// Index lists of the observed rows of every column.
struct Pattern {
    rows_of_col: Vec<Vec<usize>>,
}

/// Checks the problem is well posed: every row and column has at least `rank` observed
/// entries (so U and V are determined), finite observed values.
pub fn check_problem(m: &MatrixWithMask, rank: usize) -> Result<(), Error> {
    m.check()?;
    let (rows, cols) = (m.nrows(), m.ncols());
    if rank == 0 || rank > rows.min(cols) {
        return Err(Error::BadInput(format!(
            "rank {rank} is not in 1..={} for a {rows} × {cols} matrix",
            rows.min(cols)
        )));
    }
    for i in 0..rows {
        let n = (0..cols).filter(|&j| m.mask[(i, j)]).count();
        if n == 0 {
            return Err(Error::Degenerate(format!("row {i} is entirely missing")));
        }
        if n < rank {
            return Err(Error::Degenerate(format!(
                "row {i} has {n} observed entries, fewer than the rank {rank}"
            )));
        }
    }
    for j in 0..cols {
        let n = (0..rows).filter(|&i| m.mask[(i, j)]).count();
        if n == 0 {
            return Err(Error::Degenerate(format!("column {j} is entirely missing")));
        }
        if n < rank {
            return Err(Error::Degenerate(format!(
                "column {j} has {n} observed entries, fewer than the rank {rank}"
            )));
        }
    }
    Ok(())
}

/// The rank-r factorization of a matrix with missing entries, with random restarts.
pub fn low_rank_missing(
    m: &MatrixWithMask,
    rank: usize,
    params: &LowRankParams,
) -> Result<LowRankReport, Error> {
    params.validate()?;
    check_problem(m, rank)?;
    if m.nrows() > m.ncols() {
        // eliminate the longer side: the Gauss-Newton system is (short side × rank)²
        let t = MatrixWithMask {
            values: m.values.transpose(),
            mask: m.mask.transpose(),
        };
        let rep = solve_wide(&t, rank, params)?;
        return Ok(LowRankReport {
            u: rep.v,
            v: rep.u,
            ..rep
        });
    }
    solve_wide(m, rank, params)
}

fn solve_wide(
    m: &MatrixWithMask,
    rank: usize,
    params: &LowRankParams,
) -> Result<LowRankReport, Error> {
    solve_restarts(m, rank, params, false)
}

/// The affine form `M ≈ U' V'ᵀ + t 1ᵀ` with `rank` columns in `U'` (for a rigid body seen by
/// an affine camera, rank 3): the report's `u` is `[U' t]` and `v` is `[V' 1]`, so
/// [`LowRankReport::completed`] is the fit. Same solver, with the last entry of every `v_j`
/// fixed at 1. It works on the transpose: the point side `[V' 1]` (3 free numbers per point)
/// is optimized, the frame side `[U' t]` eliminated row by row.
pub fn low_rank_affine_missing(
    m: &MatrixWithMask,
    rank: usize,
    params: &LowRankParams,
) -> Result<LowRankReport, Error> {
    params.validate()?;
    check_problem(m, rank + 1)?;
    // optimize the point side `[V' 1]` (fixed ones), eliminate the frame side `[U' t]`
    let t = MatrixWithMask {
        values: m.values.transpose(),
        mask: m.mask.transpose(),
    };
    let rep = solve_restarts(&t, rank + 1, params, true)?;
    Ok(LowRankReport {
        u: rep.v,
        v: rep.u,
        ..rep
    })
}

fn solve_restarts(
    m: &MatrixWithMask,
    rank: usize,
    params: &LowRankParams,
    affine: bool,
) -> Result<LowRankReport, Error> {
    let pattern = Pattern {
        rows_of_col: (0..m.ncols())
            .map(|j| (0..m.nrows()).filter(|&i| m.mask[(i, j)]).collect())
            .collect(),
    };
    let observed = m.observed();
    let runs: Vec<(RestartOutcome, DMatrix<f64>, DMatrix<f64>)> = (0..params.restarts)
        .into_par_iter()
        .map(|k| {
            let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
            rng.set_stream(k as u64);
            let u0 = DMatrix::from_fn(m.nrows(), rank, |_, _| StandardNormal.sample(&mut rng));
            solve_from(m, &pattern, u0, params, observed, affine)
        })
        .collect();
    let (best_k, best_rms) = runs.iter().enumerate().map(|(k, r)| (k, r.0.rms)).fold(
        (0, f64::INFINITY),
        |acc, (k, x)| {
            if x < acc.1 { (k, x) } else { acc }
        },
    );
    if !best_rms.is_finite() {
        return Err(Error::Numerical(
            "no restart reached a finite cost (the observed pattern does not determine a \
             rank-r factorization)"
                .into(),
        ));
    }
    let tol = params.agree_tol * best_rms.max(1e-300);
    let at_best = runs
        .iter()
        .filter(|r| (r.0.rms - best_rms).abs() <= tol.max(1e-14))
        .count();
    let outcomes: Vec<RestartOutcome> = runs.iter().map(|r| r.0.clone()).collect();
    let (_, u, v) = runs
        .into_iter()
        .nth(best_k)
        .unwrap_or_else(|| unreachable!());
    Ok(LowRankReport {
        best_rms,
        share_at_best: at_best as f64 / params.restarts as f64,
        restarts: params.restarts,
        outcomes,
        u,
        v,
        observed,
    })
}

/// Scratch of [`column_fit`], reused from column to column.
#[derive(Default)]
struct ColumnScratch {
    /// The augmented `[U_j; √μ E]`, column-major, overwritten by the Householder vectors.
    a: Vec<f64>,
    rhs: Vec<f64>,
    beta: Vec<f64>,
    diag: Vec<f64>,
    /// `v_j` (r).
    v: Vec<f64>,
    /// `Q_top` (k × r, row-major) when asked.
    q: Vec<f64>,
    y: Vec<f64>,
}

/// Column j's ridge least squares `min_v ‖m_j − U_j v‖² + μ ‖E v‖²` (`E` keeps the first
/// `rf` entries: those paired with U's orthonormal columns) by Householder QR of the
/// augmented `[U_j; √μ E] = Q R`, which stays accurate when `U_j` is ill-conditioned (the
/// normal equations `U_jᵀ U_j` square its condition number). Leaves `v_j` in `s.v` and, if
/// asked, `Q_top` (the rows of Q that belong to `U_j`, k × r) in `s.q`:
/// `P_j = I − Q_top Q_topᵀ = I − U_j (U_jᵀ U_j + μ EᵀE)⁻¹ U_jᵀ`. Returns the cost
/// `‖e_j‖² + μ ‖E v_j‖²`, or `None` when the augmented matrix is numerically rank deficient
/// (`|R_cc| ≤ 1e-10 max |R|`).
#[allow(clippy::too_many_arguments)]
fn column_fit(
    m: &MatrixWithMask,
    j: usize,
    rows: &[usize],
    u: &DMatrix<f64>,
    rf: usize,
    mu: f64,
    want_q: bool,
    s: &mut ColumnScratch,
) -> Option<f64> {
    let (k, r) = (rows.len(), u.ncols());
    let aug = if mu > 0.0 { rf } else { 0 };
    let n = k + aug;
    if n < r {
        return None;
    }
    let sm = mu.sqrt();
    s.a.clear();
    for c in 0..r {
        s.a.extend(rows.iter().map(|&i| u[(i, c)]));
        s.a.extend((0..aug).map(|a| if a == c { sm } else { 0.0 }));
    }
    s.rhs.clear();
    s.rhs.extend(rows.iter().map(|&i| m.values[(i, j)]));
    s.rhs.resize(n, 0.0);
    s.beta.clear();
    s.diag.clear();
    let a = &mut s.a;
    for c in 0..r {
        let col = &a[c * n + c..c * n + n];
        let norm = col.iter().map(|x| x * x).sum::<f64>().sqrt();
        let alpha = if col[0] > 0.0 { -norm } else { norm };
        a[c * n + c] -= alpha;
        let vtv: f64 = a[c * n + c..c * n + n].iter().map(|x| x * x).sum();
        let beta = if vtv > 0.0 { 2.0 / vtv } else { 0.0 };
        for d in c + 1..r {
            let dotv: f64 = (c..n).map(|t| a[c * n + t] * a[d * n + t]).sum();
            let f = beta * dotv;
            for t in c..n {
                a[d * n + t] -= f * a[c * n + t];
            }
        }
        let dotv: f64 = (c..n).map(|t| a[c * n + t] * s.rhs[t]).sum();
        let f = beta * dotv;
        for t in c..n {
            s.rhs[t] -= f * a[c * n + t];
        }
        s.beta.push(beta);
        s.diag.push(alpha);
    }
    let big = s.diag.iter().fold(0.0f64, |b, x| b.max(x.abs()));
    if big.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater)
        || s.diag.iter().any(|x| x.abs() <= 1e-10 * big)
    {
        return None;
    }
    // back substitution R v = (Qᵀ rhs)[..r]; R above the diagonal is left in `a`
    s.v.clear();
    s.v.resize(r, 0.0);
    for c in (0..r).rev() {
        let mut x = s.rhs[c];
        for d in c + 1..r {
            x -= a[d * n + c] * s.v[d];
        }
        s.v[c] = x / s.diag[c];
    }
    let mut cost = 0.0;
    for &i in rows {
        let mut e = m.values[(i, j)];
        for c in 0..r {
            e -= u[(i, c)] * s.v[c];
        }
        cost += e * e;
    }
    for c in 0..rf {
        cost += mu * s.v[c] * s.v[c];
    }
    if want_q {
        // Q [I_r; 0] = H_0 ⋯ H_{r−1} [I_r; 0], keeping the first k rows
        s.q.clear();
        s.q.resize(k * r, 0.0);
        for c in 0..r {
            s.y.clear();
            s.y.resize(n, 0.0);
            s.y[c] = 1.0;
            for t in (0..r).rev() {
                let dotv: f64 = (t..n).map(|x| a[t * n + x] * s.y[x]).sum();
                let f = s.beta[t] * dotv;
                for x in t..n {
                    s.y[x] -= f * a[t * n + x];
                }
            }
            for x in 0..k {
                s.q[x * r + c] = s.y[x];
            }
        }
    }
    cost.is_finite().then_some(cost)
}

/// Optimal V for a given U and ridge μ, and the cost `f_μ(U) = Σ_j ‖e_j‖² + μ ‖E v_j‖²`;
/// `None` if some column's fit is singular.
fn solve_v(
    m: &MatrixWithMask,
    pat: &Pattern,
    u: &DMatrix<f64>,
    rf: usize,
    mu: f64,
) -> Option<(DMatrix<f64>, f64)> {
    let r = u.ncols();
    let mut v = DMatrix::zeros(m.ncols(), r);
    let mut cost = 0.0;
    let mut s = ColumnScratch::default();
    for (j, rows) in pat.rows_of_col.iter().enumerate() {
        cost += column_fit(m, j, rows, u, rf, mu, false, &mut s)?;
        for c in 0..r {
            v[(j, c)] = s.v[c];
        }
    }
    cost.is_finite().then_some((v, cost))
}

/// `(H, g, V, cost)` of [`normal_equations`].
type NormalEquations = (DMatrix<f64>, DVector<f64>, DMatrix<f64>, f64);

/// The Kaufman (RW2) normal equations at U: `H = Σ_j (S_jᵀ P_j S_j) ⊗ (v_j v_jᵀ)` over U's
/// free columns and `g = −Jᵀr = Σ_j S_jᵀ e_j v_jᵀ`, with V and the cost; `None` if some
/// column's fit is singular.
fn normal_equations(
    m: &MatrixWithMask,
    pat: &Pattern,
    u: &DMatrix<f64>,
    rf: usize,
    mu: f64,
) -> Option<NormalEquations> {
    let (rows, r) = (u.nrows(), u.ncols());
    let nparam = rows * rf;
    let mut h = DMatrix::<f64>::zeros(nparam, nparam);
    let mut g = DVector::<f64>::zeros(nparam);
    let mut v = DMatrix::zeros(m.ncols(), r);
    let mut cost = 0.0;
    let mut vv = vec![0.0; rf * rf];
    let mut s = ColumnScratch::default();
    for (j, orows) in pat.rows_of_col.iter().enumerate() {
        cost += column_fit(m, j, orows, u, rf, mu, true, &mut s)?;
        let vj = &s.v;
        for c in 0..r {
            v[(j, c)] = vj[c];
        }
        for c in 0..rf {
            for d in 0..rf {
                vv[c * rf + d] = vj[c] * vj[d];
            }
        }
        let q = &s.q;
        for (a, &ia) in orows.iter().enumerate() {
            let mut e = m.values[(ia, j)];
            for c in 0..r {
                e -= u[(ia, c)] * vj[c];
            }
            for c in 0..rf {
                g[ia * rf + c] += e * vj[c];
            }
            // the lower block triangle only (rows are sorted: b ≤ a means ib ≤ ia), mirrored
            // below
            for (b, &ib) in orows.iter().enumerate().take(a + 1) {
                // (P_j)_ab = δ_ab − (Q_top Q_topᵀ)_ab
                let qq: f64 = (0..r).map(|c| q[a * r + c] * q[b * r + c]).sum();
                let pab = if a == b { 1.0 } else { 0.0 } - qq;
                for c in 0..rf {
                    let row = ia * rf + c;
                    for d in 0..rf {
                        h[(row, ib * rf + d)] += pab * vv[c * rf + d];
                    }
                }
            }
        }
    }
    // the diagonal blocks were filled whole; mirror the strictly lower blocks
    for i in 0..rows {
        for i2 in 0..i {
            for c in 0..rf {
                for d in 0..rf {
                    h[(i2 * rf + d, i * rf + c)] = h[(i * rf + c, i2 * rf + d)];
                }
            }
        }
    }
    cost.is_finite().then_some((h, g, v, cost))
}

/// Orthonormal basis of the first `rf` columns of U (thin QR); the others are kept.
fn orthonormalize(u: DMatrix<f64>, rf: usize) -> DMatrix<f64> {
    let q = u.columns(0, rf).into_owned().qr().q();
    let mut out = u;
    out.columns_mut(0, rf).copy_from(&q.columns(0, rf));
    out
}

fn solve_from(
    m: &MatrixWithMask,
    pat: &Pattern,
    u0: DMatrix<f64>,
    params: &LowRankParams,
    observed: usize,
    affine: bool,
) -> (RestartOutcome, DMatrix<f64>, DMatrix<f64>) {
    // `affine`: U's last column is fixed at 1 and not optimized (the ones of `[V' 1]` after
    // the caller's transposition); everything is eliminated per column as usual
    let rows = m.nrows();
    let r = u0.ncols();
    let rf = if affine { r - 1 } else { r };
    let mut u0 = u0;
    if affine {
        u0.column_mut(r - 1).fill(1.0);
    }
    let nparam = rows * rf;
    let fail = |it| {
        (
            RestartOutcome {
                rms: f64::INFINITY,
                iterations: it,
                converged: false,
            },
            DMatrix::zeros(rows, r),
            DMatrix::zeros(m.ncols(), r),
        )
    };
    let mut u = orthonormalize(u0, rf);
    // the damped system, reused from trial to trial (a fresh 288² allocation per trial cost
    // 7 % of the time in page faults)
    let mut hd = faer::Mat::<f64>::zeros(nparam, nparam);
    // ridge continuation: μ = ρ · fill, ρ from `ridge_start` down by `ridge_decay` per stage
    // until below `ridge_end`, then the plain cost (μ = 0)
    let fill = observed as f64 / (m.nrows() * m.ncols()) as f64;
    let mut rho = params.ridge_start;
    let mut mu = rho * fill;
    let mut lambda = 1e-3;
    let mut converged = false;
    let mut it = 0;
    while it < params.max_iterations {
        it += 1;
        let Some((mut h, g, _, cost)) = normal_equations(m, pat, &u, rf, mu) else {
            return fail(it);
        };
        let scale = (0..nparam).map(|i| h[(i, i)]).sum::<f64>() / nparam as f64;
        let scale = if scale > 0.0 && scale.is_finite() {
            scale
        } else {
            1.0
        };
        // the step is confined to the horizontal space (Δ ⊥ span of U's free columns): the
        // gradient is projected and `scale · (U_f U_fᵀ ⊗ I)` penalizes the vertical part
        let uf = u.columns(0, rf).into_owned();
        let gm = DMatrix::from_fn(rows, rf, |i, c| g[i * rf + c]);
        let gm = &gm - &uf * (uf.transpose() * &gm);
        let g = DVector::from_fn(nparam, |p, _| gm[(p / rf, p % rf)]);
        let uut = &uf * uf.transpose();
        for i in 0..rows {
            for i2 in 0..rows {
                let x = scale * uut[(i, i2)];
                for c in 0..rf {
                    h[(i * rf + c, i2 * rf + c)] += x;
                }
            }
        }
        // damped step, raising λ until the cost goes down
        let mut accepted = None;
        while lambda < 1e12 {
            for c in 0..nparam {
                hd.col_as_slice_mut(c)
                    .copy_from_slice(&h.as_slice()[c * nparam..(c + 1) * nparam]);
                hd[(c, c)] += lambda * scale;
            }
            let Some(delta) = cholesky_solve(&mut hd, g.as_slice()) else {
                lambda *= 10.0;
                continue;
            };
            let u_new = orthonormalize(
                &u + DMatrix::from_fn(rows, r, |i, c| if c < rf { delta[i * rf + c] } else { 0.0 }),
                rf,
            );
            if let Some((_, cost_new)) = solve_v(m, pat, &u_new, rf, mu)
                && cost_new < cost
            {
                accepted = Some((
                    u_new,
                    (cost - cost_new) / cost.max(f64::MIN_POSITIVE),
                    cost_new,
                ));
                lambda = (lambda * 0.1).max(1e-12);
                break;
            }
            lambda *= 10.0;
        }
        let small = match accepted {
            Some((u_new, decrease, cost_new)) => {
                u = u_new;
                decrease
                    < if mu > 0.0 {
                        params.ridge_stage_tolerance
                    } else {
                        params.tolerance
                    }
                    || cost_new <= 1e-28 * observed as f64
            }
            None => true, // no descent direction at machine precision: a (local) minimum
        };
        if small {
            if mu > 0.0 {
                rho *= params.ridge_decay;
                mu = if rho < params.ridge_end {
                    0.0
                } else {
                    rho * fill
                };
            } else {
                converged = true;
                break;
            }
        }
    }
    let Some((v, cost)) = solve_v(m, pat, &u, rf, 0.0) else {
        return fail(it);
    };
    let rms = (cost / observed as f64).sqrt();
    (
        RestartOutcome {
            rms,
            iterations: it,
            converged,
        },
        u,
        v,
    )
}

/// Solves `A x = b` for a symmetric positive definite `A` by a dense Cholesky factorization
/// `A = L Lᵀ` in place (faer, sequential: the same rounding on any number of threads; the
/// lower triangle is read); `None` when `A` is not numerically positive definite. nalgebra's
/// column-oriented factorization took 40 % of a restart's time at 288 unknowns.
fn cholesky_solve(a: &mut faer::Mat<f64>, b: &[f64]) -> Option<Vec<f64>> {
    use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
    use faer::linalg::cholesky::llt::{factor, solve};
    let n = b.len();
    let mut buf = MemBuffer::new(factor::cholesky_in_place_scratch::<f64>(
        n,
        faer::Par::Seq,
        Default::default(),
    ));
    factor::cholesky_in_place(
        a.as_mut(),
        Default::default(),
        faer::Par::Seq,
        MemStack::new(&mut buf),
        Default::default(),
    )
    .ok()?;
    let mut x = faer::Mat::<f64>::from_fn(n, 1, |i, _| b[i]);
    let mut buf = MemBuffer::new(StackReq::empty());
    solve::solve_in_place(
        a.as_ref(),
        x.as_mut(),
        faer::Par::Seq,
        MemStack::new(&mut buf),
    );
    Some(x.col_as_slice(0).to_vec())
}

/// Fills the holes of one rigid body's 2F × P matrix (interleaved u/v rows) with the affine
/// rigid model `W = M S + t 1ᵀ` fitted to the observed entries by
/// [`low_rank_affine_missing`] (rank 3 plus translation; a plain rank-4 completion need not
/// keep `1ᵀ` in its row space). A short alternating imputation (registered rank 3 plus the
/// row means, at most 200 rounds) then polishes the fill. Observed entries are never changed.
pub fn fill_rigid(
    observed: &MatrixWithMask,
    params: &LowRankParams,
) -> Result<DMatrix<f64>, Error> {
    if observed.is_full() {
        return Ok(observed.values.clone());
    }
    let rep = low_rank_affine_missing(observed, 3, params)?;
    let completed = rep.completed();
    let (rows, cols) = (observed.nrows(), observed.ncols());
    let mut w = DMatrix::from_fn(rows, cols, |i, j| {
        if observed.mask[(i, j)] {
            observed.values[(i, j)]
        } else {
            completed[(i, j)]
        }
    });
    if cols < 4 {
        return Ok(w);
    }
    let scale = w.abs().max().max(1.0);
    for _ in 0..200 {
        let t: Vec<f64> = (0..rows).map(|i| w.row(i).sum() / cols as f64).collect();
        let wr = DMatrix::from_fn(rows, cols, |i, j| w[(i, j)] - t[i]);
        let svd = crate::linalg::thin_svd(&wr)?;
        let k = 3.min(svd.s.len());
        let mut change = 0.0f64;
        for j in 0..cols {
            for i in 0..rows {
                if !observed.mask[(i, j)] {
                    let mut x = t[i];
                    for c in 0..k {
                        x += svd.u[(i, c)] * svd.s[c] * svd.v[(j, c)];
                    }
                    change = change.max((x - w[(i, j)]).abs());
                    w[(i, j)] = x;
                }
            }
        }
        if change < 1e-12 * scale {
            break;
        }
    }
    Ok(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_missing_row_and_too_sparse_column_are_errors() {
        let mut m = MatrixWithMask::full(DMatrix::from_fn(6, 5, |i, j| (i + j) as f64));
        m.mask[(2, 0)] = false;
        for j in 0..5 {
            m.mask[(3, j)] = false;
        }
        let e = low_rank_missing(&m, 2, &LowRankParams::default()).unwrap_err();
        assert!(e.to_string().contains("row 3 is entirely missing"), "{e}");
        let mut m2 = MatrixWithMask::full(DMatrix::from_fn(6, 5, |i, j| (i * j) as f64));
        for i in 0..5 {
            m2.mask[(i, 4)] = false;
        }
        let e = low_rank_missing(&m2, 2, &LowRankParams::default()).unwrap_err();
        assert!(e.to_string().contains("column 4"), "{e}");
    }

    #[test]
    fn bad_ridge_params_are_named() {
        for (p, field) in [
            (
                LowRankParams {
                    ridge_start: -1.0,
                    ..LowRankParams::default()
                },
                "ridge_start",
            ),
            (
                LowRankParams {
                    ridge_decay: 1.0,
                    ..LowRankParams::default()
                },
                "ridge_decay",
            ),
            (
                LowRankParams {
                    ridge_end: 0.0,
                    ..LowRankParams::default()
                },
                "ridge_end",
            ),
            (
                LowRankParams {
                    ridge_stage_tolerance: f64::NAN,
                    ..LowRankParams::default()
                },
                "ridge_stage_tolerance",
            ),
        ] {
            let e = p.validate().unwrap_err();
            assert!(e.to_string().contains(field), "{e}");
        }
    }

    #[test]
    fn exact_low_rank_with_holes_is_recovered() {
        let u = DMatrix::from_fn(12, 2, |i, c| ((i * 7 + c * 3) % 5) as f64 - 1.5);
        let v = DMatrix::from_fn(9, 2, |j, c| ((j * 2 + c * 5) % 7) as f64 - 2.0);
        let full = &u * v.transpose();
        let mut m = MatrixWithMask::full(full.clone());
        for (i, j) in [(0, 0), (3, 4), (5, 1), (7, 8), (11, 2), (2, 6)] {
            m.mask[(i, j)] = false;
            m.values[(i, j)] = 0.0;
        }
        let p = LowRankParams {
            restarts: 4,
            ..LowRankParams::default()
        };
        let rep = low_rank_missing(&m, 2, &p).unwrap();
        assert!(rep.best_rms < 1e-9, "rms {}", rep.best_rms);
        let err = (rep.completed() - full).abs().max();
        assert!(err < 1e-7, "completion error {err}");
    }
}
