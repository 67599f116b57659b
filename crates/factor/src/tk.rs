//! Tomasi-Kanade rigid factorization under orthography or weak perspective, with the metric
//! upgrade of seed 000's appendix (eqs. 26-36), and the homogeneous rank-4 form (eqs. 2-9).
//!
//! A rigid body seen by an affine camera gives `W = M S + t 1ᵀ` (W is 2F × P, interleaved:
//! row 2f is u of frame f, row 2f+1 its v). Registration subtracts the row means (the image
//! of the centroid, `t`); the registered `W̃` has rank 3 and its SVD gives `M̂ = U Σ^½`,
//! `Ŝ = Σ^½ Vᵀ`, unique up to a 3 × 3 `A`. With `L = A Aᵀ` (6 unknowns `l`), every frame
//! gives linear equations `g(m̂_a, m̂_b) l = b` (eq. 35): under orthography `|i_f|² = |j_f|² = 1`
//! and `i_f · j_f = 0` (eqs. 29-31); under weak perspective `|i_f|² − |j_f|² = 0`,
//! `i_f · j_f = 0`, and `|i_0|² = 1` fixes the overall scale. `l` is the least-squares solution
//! (eq. 36) and `A = V_L Λ_L^½` from the eigen-decomposition of `L`.

use crate::Error;
use crate::linalg::{numerical_rank, rotation_from_rows, thin_svd};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// The affine camera model behind the metric constraints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraModel {
    /// `|i_f| = |j_f| = 1`: pixels and shape units agree (unit scale).
    Orthographic,
    /// `|i_f| = |j_f| = s_f`, unknown per frame; shape in the units of frame 0's scale.
    #[default]
    WeakPerspective,
}

/// The smallest ratio `σ₃ / σ₁` of the registered matrix accepted as rank 3 (below it the
/// points are coplanar or the motion does not turn out of the image plane).
pub const DEFAULT_RANK_TOL: f64 = 1e-9;

/// A metric rigid factorization `W ≈ M S + t 1ᵀ`.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidFactorization {
    /// `2F × 3`: rows `i_f`, `j_f` (camera axes in the object frame, scaled by `s_f`).
    pub motion: DMatrix<f64>,
    /// `3 × P` centred shape in the object frame (gauge: frame 0's camera rows are x, y).
    pub shape: DMatrix<f64>,
    /// `2F`: the image of the centroid per row (the row means of W).
    pub translation: DVector<f64>,
    /// Singular values of the registered matrix (all of them).
    pub singular_values: Vec<f64>,
    /// RMS of `W − M S − t 1ᵀ` over all entries, in the units of W.
    pub rms: f64,
    /// `true` when `L` was not positive definite and its eigenvalues were clamped.
    pub metric_fallback: bool,
}

impl RigidFactorization {
    /// The rotation `cam_from_object` of frame f (rows `i_f`, `j_f`, `i_f × j_f`, made
    /// orthonormal) and the scale `s_f`.
    pub fn rotation(&self, f: usize) -> (Matrix3<f64>, f64) {
        let i = self.motion.row(2 * f).transpose();
        let j = self.motion.row(2 * f + 1).transpose();
        rotation_from_rows(
            &Vector3::new(i[0], i[1], i[2]),
            &Vector3::new(j[0], j[1], j[2]),
        )
    }
}

fn check_shape(w: &DMatrix<f64>, min_frames: usize) -> Result<usize, Error> {
    if !w.nrows().is_multiple_of(2) {
        return Err(Error::BadInput(format!(
            "a 2F × P measurement matrix needs an even row count, has {}",
            w.nrows()
        )));
    }
    let frames = w.nrows() / 2;
    if frames < min_frames {
        return Err(Error::Degenerate(format!(
            "{frames} frames; the metric upgrade needs at least {min_frames}"
        )));
    }
    if w.ncols() < 4 {
        return Err(Error::Degenerate(format!(
            "{} points; a rigid factorization needs at least four non-coplanar points",
            w.ncols()
        )));
    }
    if w.iter().any(|x| !x.is_finite()) {
        return Err(Error::BadInput(
            "measurement matrix holds a non-finite entry".into(),
        ));
    }
    Ok(frames)
}

/// The row `g(a, b)` of eq. 35 for a symmetric `L` of size n (upper triangle, row-major).
fn g_row(a: &[f64], b: &[f64]) -> Vec<f64> {
    let n = a.len();
    let mut g = Vec::with_capacity(n * (n + 1) / 2);
    for r in 0..n {
        for c in r..n {
            g.push(if r == c {
                a[r] * b[r]
            } else {
                a[r] * b[c] + a[c] * b[r]
            });
        }
    }
    g
}

fn unpack_sym(l: &[f64], n: usize) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(n, n);
    let mut k = 0;
    for r in 0..n {
        for c in r..n {
            m[(r, c)] = l[k];
            m[(c, r)] = l[k];
            k += 1;
        }
    }
    m
}

/// Solves `G l = b` (eqs. 32-36) for the symmetric `L = A Aᵀ` from the affine motion rows
/// `m̂` (`2F × n`, interleaved), returning `L` (n × n).
pub fn metric_l(m_hat: &DMatrix<f64>, camera: CameraModel) -> Result<DMatrix<f64>, Error> {
    metric_l_scaled(m_hat, camera, None)
}

/// [`metric_l`] with a known squared scale per frame: `|i_f|² = |j_f|² = scale_sq[f]`,
/// `i_f · j_f = 0` (seed 000 eqs. 29-31 with the right-hand side `(ζ / t_z,f)²` known, e.g.
/// from the root part, which shares the frame's weak-perspective scale with every part).
/// `camera` is ignored when `scale_sq` is given.
pub fn metric_l_scaled(
    m_hat: &DMatrix<f64>,
    camera: CameraModel,
    scale_sq: Option<&[f64]>,
) -> Result<DMatrix<f64>, Error> {
    let n = m_hat.ncols();
    if let Some(s) = scale_sq
        && (s.len() != m_hat.nrows() / 2 || s.iter().any(|x| !(x.is_finite() && *x > 0.0)))
    {
        return Err(Error::BadInput(format!(
            "known scales: need {} positive finite values, got {}",
            m_hat.nrows() / 2,
            s.len()
        )));
    }
    let frames = m_hat.nrows() / 2;
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut rhs: Vec<f64> = Vec::new();
    for f in 0..frames {
        let a: Vec<f64> = m_hat.row(2 * f).iter().copied().collect();
        let b: Vec<f64> = m_hat.row(2 * f + 1).iter().copied().collect();
        let (gaa, gbb, gab) = (g_row(&a, &a), g_row(&b, &b), g_row(&a, &b));
        if let Some(s) = scale_sq {
            rows.push(gaa);
            rhs.push(s[f]);
            rows.push(gbb);
            rhs.push(s[f]);
            rows.push(gab);
            rhs.push(0.0);
            continue;
        }
        match camera {
            CameraModel::Orthographic => {
                rows.push(gaa);
                rhs.push(1.0);
                rows.push(gbb);
                rhs.push(1.0);
            }
            CameraModel::WeakPerspective => {
                if f == 0 {
                    rows.push(gaa.clone());
                    rhs.push(1.0);
                }
                rows.push(gaa.iter().zip(&gbb).map(|(x, y)| x - y).collect());
                rhs.push(0.0);
            }
        }
        rows.push(gab);
        rhs.push(0.0);
    }
    let k = n * (n + 1) / 2;
    let g = DMatrix::from_fn(rows.len(), k, |r, c| rows[r][c]);
    let b = DVector::from_vec(rhs);
    // least squares through the SVD of G; a rank-deficient G means too little rotation
    let svd = thin_svd(&g)?;
    if numerical_rank(&svd.s, 1e-12) < k {
        return Err(Error::Degenerate(
            "the orthonormality constraints do not fix L: the motion has too little rotation"
                .into(),
        ));
    }
    let utb = svd.u.transpose() * &b;
    let mut l = DVector::zeros(k);
    for c in 0..k {
        l += svd.v.column(c) * (utb[c] / svd.s[c]);
    }
    Ok(unpack_sym(l.as_slice(), n))
}

/// `A` with `A Aᵀ ≈ L` from the `rank` largest eigenpairs; eigenvalues ≤ 0 among them are
/// clamped to `1e-9 ×` the largest (the fallback, reported by the flag).
pub fn a_from_l(l: &DMatrix<f64>, rank: usize) -> Result<(DMatrix<f64>, bool), Error> {
    let eig = nalgebra::SymmetricEigen::new(l.clone());
    let mut order: Vec<usize> = (0..l.nrows()).collect();
    order.sort_by(|&x, &y| eig.eigenvalues[y].total_cmp(&eig.eigenvalues[x]));
    let top = eig.eigenvalues[order[0]];
    if top.is_nan() || top <= 0.0 {
        return Err(Error::Numerical(
            "L = A Aᵀ has no positive eigenvalue: the data is not an affine rigid motion".into(),
        ));
    }
    let mut fallback = false;
    let mut a = DMatrix::zeros(l.nrows(), rank);
    for (c, &e) in order.iter().take(rank).enumerate() {
        let mut lam = eig.eigenvalues[e];
        if lam <= 1e-9 * top {
            lam = 1e-9 * top;
            fallback = true;
        }
        a.set_column(c, &(eig.eigenvectors.column(e) * lam.sqrt()));
    }
    Ok((a, fallback))
}

/// Tomasi-Kanade on a fully observed 2F × P (interleaved) matrix.
pub fn tomasi_kanade(w: &DMatrix<f64>, camera: CameraModel) -> Result<RigidFactorization, Error> {
    tomasi_kanade_tol(w, camera, DEFAULT_RANK_TOL)
}

/// [`tomasi_kanade`] with an explicit rank tolerance `σ₃/σ₁ > rank_tol`.
pub fn tomasi_kanade_tol(
    w: &DMatrix<f64>,
    camera: CameraModel,
    rank_tol: f64,
) -> Result<RigidFactorization, Error> {
    tomasi_kanade_scaled(w, camera, rank_tol, None)
}

/// Tomasi-Kanade with a known weak-perspective scale per frame (`scale[f]`, in the units the
/// shape should come out in): the metric upgrade uses `|i_f| = |j_f| = scale[f]` instead of
/// only `|i_f| = |j_f|`. The hierarchical factorization passes the root part's scales, so
/// every part's shape comes out in the same units.
pub fn tomasi_kanade_known_scale(
    w: &DMatrix<f64>,
    scale: &[f64],
    rank_tol: f64,
) -> Result<RigidFactorization, Error> {
    let sq: Vec<f64> = scale.iter().map(|s| s * s).collect();
    tomasi_kanade_scaled(w, CameraModel::WeakPerspective, rank_tol, Some(&sq))
}

fn tomasi_kanade_scaled(
    w: &DMatrix<f64>,
    camera: CameraModel,
    rank_tol: f64,
    scale_sq: Option<&[f64]>,
) -> Result<RigidFactorization, Error> {
    let min_frames = match camera {
        CameraModel::Orthographic => 2,
        CameraModel::WeakPerspective => 3,
    };
    let frames = check_shape(w, min_frames)?;
    let p = w.ncols();
    let t = DVector::from_fn(w.nrows(), |r, _| w.row(r).sum() / p as f64);
    let mut wr = w.clone();
    for r in 0..w.nrows() {
        for c in 0..p {
            wr[(r, c)] -= t[r];
        }
    }
    let svd = thin_svd(&wr)?;
    let s1 = svd.s.first().copied().unwrap_or(0.0);
    if s1.is_nan() || s1 <= 0.0 || svd.s.len() < 3 || svd.s[2] <= rank_tol * s1 {
        return Err(Error::Degenerate(format!(
            "the registered measurement matrix has rank < 3 (σ₃/σ₁ = {:.2e}): the points are \
             coplanar or collinear, or the motion does not rotate",
            if s1 > 0.0 && svd.s.len() >= 3 {
                svd.s[2] / s1
            } else {
                0.0
            }
        )));
    }
    let sq: Vec<f64> = svd.s.iter().take(3).map(|x| x.sqrt()).collect();
    let m_hat = DMatrix::from_fn(w.nrows(), 3, |r, c| svd.u[(r, c)] * sq[c]);
    let s_hat = DMatrix::from_fn(3, p, |r, c| svd.v[(c, r)] * sq[r]);
    let l = metric_l_scaled(&m_hat, camera, scale_sq)?;
    let (a, fallback) = a_from_l(&l, 3)?;
    let a_inv = a
        .clone()
        .try_inverse()
        .ok_or_else(|| Error::Numerical("the metric upgrade A is singular".into()))?;
    let mut motion = &m_hat * &a;
    let mut shape = &a_inv * &s_hat;
    // gauge: frame 0's camera rows become the x and y axes
    let i0 = Vector3::new(motion[(0, 0)], motion[(0, 1)], motion[(0, 2)]);
    let j0 = Vector3::new(motion[(1, 0)], motion[(1, 1)], motion[(1, 2)]);
    let (r0, _) = rotation_from_rows(&i0, &j0);
    let r0d = DMatrix::from_fn(3, 3, |r, c| r0[(r, c)]);
    motion *= r0d.transpose();
    shape = r0d * shape;
    let resid = &wr - &motion * &shape;
    let rms = (resid.norm_squared() / (w.nrows() * p) as f64).sqrt();
    let _ = frames;
    Ok(RigidFactorization {
        motion,
        shape,
        translation: t,
        singular_values: svd.s,
        rms,
        metric_fallback: fallback,
    })
}

/// The homogeneous rank-4 factorization of seed 000 (eqs. 2-9): `W = M S` with
/// `M = [R | t]` (2F × 4) and `S = [X; 1]` (4 × P), without registration.
#[derive(Debug, Clone, PartialEq)]
pub struct HomogeneousFactorization {
    /// `2F × 4`: rotation rows and, in the fourth column, the image of the object origin.
    pub motion: DMatrix<f64>,
    /// `4 × P` homogeneous shape (last row ≈ 1).
    pub shape: DMatrix<f64>,
    /// The 4 × 4 `A = [A_R | a_t]` with `M = M̂ A`, `S = A⁻¹ Ŝ` (eq. 19).
    pub a: DMatrix<f64>,
    /// Singular values of W.
    pub singular_values: Vec<f64>,
    /// RMS of `W − M S` over all entries.
    pub rms: f64,
}

/// `a_t = M̂⁺ t = Σ^{-½} Uᵀ t` (eq. 25): the fourth column of `A` that makes the fourth
/// column of `M̂ A` the given origin images `t` (2F).
pub fn a_t_from_origin(u4: &DMatrix<f64>, s4: &[f64], t: &DVector<f64>) -> DVector<f64> {
    let ut = u4.transpose() * t;
    DVector::from_fn(4, |r, _| ut[r] / s4[r].sqrt())
}

/// The rank-4 form: `A_R` from a 4 × 4 `L` of rank 3 (the eqs. 29-36 constraints on 4-vector
/// rows), `a_t` from the centroid (eq. 20's `w̄`) through eq. 25.
pub fn homogeneous_rank4(
    w: &DMatrix<f64>,
    camera: CameraModel,
) -> Result<HomogeneousFactorization, Error> {
    let min_frames = match camera {
        CameraModel::Orthographic => 4,
        CameraModel::WeakPerspective => 5,
    };
    check_shape(w, min_frames)?;
    let p = w.ncols();
    let svd = thin_svd(w)?;
    let s1 = svd.s.first().copied().unwrap_or(0.0);
    if s1.is_nan() || s1 <= 0.0 || svd.s.len() < 4 || svd.s[3] <= DEFAULT_RANK_TOL * s1 {
        return Err(Error::Degenerate(
            "W has rank < 4: coplanar points, no rotation or a constant translation".into(),
        ));
    }
    let s4: Vec<f64> = svd.s[..4].to_vec();
    let u4 = svd.u.columns(0, 4).into_owned();
    let m_hat = DMatrix::from_fn(w.nrows(), 4, |r, c| u4[(r, c)] * s4[c].sqrt());
    let s_hat = DMatrix::from_fn(4, p, |r, c| svd.v[(c, r)] * s4[r].sqrt());
    let l = metric_l(&m_hat, camera)?;
    let (a_r, _) = a_from_l(&l, 3)?;
    let w_bar = DVector::from_fn(w.nrows(), |r, _| w.row(r).sum() / p as f64);
    let a_t = a_t_from_origin(&u4, &s4, &w_bar);
    let mut a = DMatrix::zeros(4, 4);
    a.columns_mut(0, 3).copy_from(&a_r);
    a.set_column(3, &a_t);
    let a_inv = a
        .clone()
        .try_inverse()
        .ok_or_else(|| Error::Numerical("A = [A_R a_t] is singular".into()))?;
    let motion = &m_hat * &a;
    let shape = &a_inv * &s_hat;
    let rms = ((w - &motion * &shape).norm_squared() / (w.nrows() * p) as f64).sqrt();
    Ok(HomogeneousFactorization {
        motion,
        shape,
        a,
        singular_values: svd.s,
        rms,
    })
}
