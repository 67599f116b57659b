//! Rank-r factorization with missing data: damped variable projection (Wiberg family).
//!
//! Minimize `f(U, V) = ‖W ⊙ (M − U Vᵀ)‖²` over `U` (m × r) and `V` (n × r). For a fixed `U`
//! the optimal `V` is a separate small least-squares problem per column j on its observed rows
//! `O_j`: `v_j = (U_jᵀ U_j)⁻¹ U_jᵀ m_j`. Variable projection eliminates V and minimizes the
//! reduced cost `φ(U) = Σ_j ‖P⊥_j m_j‖²` with `P⊥_j = I − U_j (U_jᵀ U_j)⁻¹ U_jᵀ`. We take
//! Gauss-Newton steps with the Kaufman (Ruhe-Wedin) approximation of the reduced Jacobian,
//! `J_j = −P⊥_j (S_j ⊗ v_jᵀ)`, so that `JᵀJ = Σ_j (S_jᵀ P⊥_j S_j) ⊗ (v_j v_jᵀ)` and
//! `Jᵀr = −((W ⊙ R) V)`, damped Levenberg-Marquardt style (`JᵀJ + λ I`), as in Hong &
//! Fitzgibbon's RW2 / Okatani & Deguchi's damped Wiberg. The gauge `U → U G` leaves φ
//! unchanged and lies in the null space of `JᵀJ`; damping keeps the step orthogonal to it
//! and we re-orthonormalize U (QR) after every accepted step.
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
    /// Maximum damped Gauss-Newton iterations per restart (default 300; ≥ 1).
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction (default 1e-10).
    pub tolerance: f64,
    /// Relative tolerance for a restart to count as reaching the best RMS (default 1e-6).
    pub agree_tol: f64,
    /// Seed of the restarts (default 0).
    pub seed: u64,
}

impl Default for LowRankParams {
    fn default() -> Self {
        Self {
            restarts: 20,
            max_iterations: 300,
            tolerance: 1e-10,
            agree_tol: 1e-6,
            seed: 0,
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

/// Optimal V for a given U and the cost `‖W ⊙ (M − U Vᵀ)‖²`; `None` if some `U_jᵀ U_j` is
/// singular.
fn solve_v(
    m: &MatrixWithMask,
    pat: &Pattern,
    u: &DMatrix<f64>,
    affine: bool,
) -> Option<(DMatrix<f64>, f64)> {
    let r = u.ncols();
    let rf = if affine { r - 1 } else { r };
    let mut v = DMatrix::zeros(m.ncols(), r);
    let mut cost = 0.0;
    for (j, rows) in pat.rows_of_col.iter().enumerate() {
        let mut gram = DMatrix::<f64>::zeros(rf, rf);
        let mut rhs = DVector::<f64>::zeros(rf);
        for &i in rows {
            let x = m.values[(i, j)] - if affine { u[(i, r - 1)] } else { 0.0 };
            for a in 0..rf {
                rhs[a] += u[(i, a)] * x;
                for b in a..rf {
                    gram[(a, b)] += u[(i, a)] * u[(i, b)];
                }
            }
        }
        for a in 0..rf {
            for b in 0..a {
                gram[(a, b)] = gram[(b, a)];
            }
        }
        let vf = gram.cholesky()?.solve(&rhs);
        let vj = DVector::from_fn(r, |a, _| if a < rf { vf[a] } else { 1.0 });
        for &i in rows {
            let mut e = m.values[(i, j)];
            for a in 0..r {
                e -= u[(i, a)] * vj[a];
            }
            cost += e * e;
        }
        v.row_mut(j).copy_from(&vj.transpose());
    }
    cost.is_finite().then_some((v, cost))
}

/// Orthonormal basis of the columns of U (thin QR).
fn orthonormalize(u: DMatrix<f64>, affine: bool) -> DMatrix<f64> {
    let r = u.ncols();
    let rf = if affine { r - 1 } else { r };
    let q = u.columns(0, rf).into_owned().qr().q();
    let mut out = u.clone();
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
    let mut u = if affine {
        u0
    } else {
        orthonormalize(u0, false)
    };
    let Some((mut v, mut cost)) = solve_v(m, pat, &u, false) else {
        return fail(0);
    };
    let mut lambda = 1e-3;
    let mut converged = false;
    let mut it = 0;
    while it < params.max_iterations {
        it += 1;
        // normal equations of the Kaufman-approximate reduced Jacobian
        let mut h = DMatrix::<f64>::zeros(nparam, nparam);
        let mut g = DVector::<f64>::zeros(nparam); // = −Jᵀr = (W ⊙ R) V
        for (j, orows) in pat.rows_of_col.iter().enumerate() {
            let k = orows.len();
            let uj = DMatrix::from_fn(k, r, |a, c| u[(orows[a], c)]);
            let gram = uj.transpose() * &uj;
            let Some(ch) = gram.cholesky() else {
                return fail(it);
            };
            // P⊥ = I − U_j G⁻¹ U_jᵀ
            let x = ch.solve(&uj.transpose()); // r × k
            let mut p_perp = -(&uj * x);
            for a in 0..k {
                p_perp[(a, a)] += 1.0;
            }
            let vj: Vec<f64> = (0..r).map(|c| v[(j, c)]).collect();
            let mut vv = vec![0.0; r * r];
            for c in 0..r {
                for d in 0..r {
                    vv[c * r + d] = vj[c] * vj[d];
                }
            }
            for (a, &ia) in orows.iter().enumerate() {
                let mut e = m.values[(ia, j)];
                for c in 0..r {
                    e -= u[(ia, c)] * vj[c];
                }
                for c in 0..rf {
                    g[ia * rf + c] += e * vj[c];
                }
                for (b, &ib) in orows.iter().enumerate() {
                    let pab = p_perp[(a, b)];
                    if pab == 0.0 {
                        continue;
                    }
                    for c in 0..rf {
                        let row = ia * rf + c;
                        for d in 0..rf {
                            h[(row, ib * rf + d)] += pab * vv[c * r + d];
                        }
                    }
                }
            }
        }
        let scale = (0..nparam).map(|i| h[(i, i)]).sum::<f64>() / nparam as f64;
        let scale = if scale > 0.0 { scale } else { 1.0 };
        // damped step, raising λ until the cost goes down
        let mut accepted = false;
        while lambda < 1e12 {
            let mut hd = h.clone();
            for i in 0..nparam {
                hd[(i, i)] += lambda * scale;
            }
            let Some(ch) = hd.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let delta = ch.solve(&g);
            let u_new =
                &u + DMatrix::from_fn(rows, r, |i, c| if c < rf { delta[i * rf + c] } else { 0.0 });
            if let Some((v_new, cost_new)) = solve_v(m, pat, &u_new, false)
                && cost_new < cost
            {
                let decrease = (cost - cost_new) / cost.max(f64::MIN_POSITIVE);
                u = if affine {
                    u_new
                } else {
                    orthonormalize(u_new, false)
                };
                // V for the orthonormalized U (same cost up to rounding)
                match solve_v(m, pat, &u, false) {
                    Some((v2, c2)) => {
                        v = v2;
                        cost = c2;
                    }
                    None => {
                        v = v_new;
                        cost = cost_new;
                    }
                }
                lambda = (lambda * 0.1).max(1e-12);
                accepted = true;
                if decrease < params.tolerance {
                    converged = true;
                }
                break;
            }
            lambda *= 10.0;
        }
        if !accepted {
            // no descent direction left at machine precision: a (local) minimum
            converged = true;
            break;
        }
        if converged || cost <= 1e-28 * observed as f64 {
            converged = true;
            break;
        }
    }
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
