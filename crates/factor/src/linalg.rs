//! Small linear-algebra helpers: the thin SVD through faer, rotations from camera rows.

use crate::Error;
use nalgebra::{DMatrix, Matrix3, Vector3};

/// A thin SVD `A = U diag(s) Vᵀ` with singular values in non-increasing order.
#[derive(Debug, Clone)]
pub struct Svd {
    /// Left singular vectors, `m × k` with `k = min(m, n)`.
    pub u: DMatrix<f64>,
    /// Singular values, non-increasing (length k).
    pub s: Vec<f64>,
    /// Right singular vectors, `n × k`.
    pub v: DMatrix<f64>,
}

/// The thin SVD of `a`, computed by faer (copied column by column both ways).
pub fn thin_svd(a: &DMatrix<f64>) -> Result<Svd, Error> {
    if a.iter().any(|x| !x.is_finite()) {
        return Err(Error::BadInput("matrix holds a non-finite entry".into()));
    }
    let m = faer::Mat::<f64>::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)]);
    let svd = m
        .thin_svd()
        .map_err(|e| Error::Numerical(format!("SVD did not converge: {e:?}")))?;
    let (u, v) = (svd.U(), svd.V());
    let s = svd.S().column_vector();
    let k = a.nrows().min(a.ncols());
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&x, &y| s[y].total_cmp(&s[x]));
    Ok(Svd {
        u: DMatrix::from_fn(a.nrows(), k, |i, c| u[(i, order[c])]),
        s: order.iter().map(|&c| s[c]).collect(),
        v: DMatrix::from_fn(a.ncols(), k, |i, c| v[(i, order[c])]),
    })
}

/// Number of singular values above `rel_tol × s[0]`.
pub fn numerical_rank(s: &[f64], rel_tol: f64) -> usize {
    match s.first() {
        Some(&s0) if s0 > 0.0 => s.iter().filter(|&&x| x > rel_tol * s0).count(),
        _ => 0,
    }
}

/// The rotation whose first two rows are the orthonormalized (polar) pair closest to `i`, `j`
/// and whose third row is their cross product; also returns the mean row norm (the scale).
pub fn rotation_from_rows(i: &Vector3<f64>, j: &Vector3<f64>) -> (Matrix3<f64>, f64) {
    let scale = 0.5 * (i.norm() + j.norm());
    // the closest orthonormal pair: polar factor of the 2 × 3 matrix [i; j]
    let p = nalgebra::Matrix2x3::from_rows(&[i.transpose(), j.transpose()]);
    let svd = p.svd(true, true);
    let q = match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) => u * vt,
        _ => p / scale.max(f64::MIN_POSITIVE),
    };
    let r0 = q.row(0).transpose();
    let r1 = q.row(1).transpose();
    let r2 = r0.cross(&r1);
    (
        Matrix3::from_rows(&[r0.transpose(), r1.transpose(), r2.transpose()]),
        scale,
    )
}

/// Orthogonal Procrustes with scale, reflections allowed: `c`, `B ∈ O(3)` minimizing
/// `‖X − c B Y‖` for centred `3 × P` matrices.
pub fn similarity_procrustes(x: &DMatrix<f64>, y: &DMatrix<f64>) -> (f64, Matrix3<f64>) {
    let mut cov = Matrix3::zeros();
    for p in 0..x.ncols() {
        let xp = Vector3::new(x[(0, p)], x[(1, p)], x[(2, p)]);
        let yp = Vector3::new(y[(0, p)], y[(1, p)], y[(2, p)]);
        cov += xp * yp.transpose();
    }
    let svd = cov.svd(true, true);
    let b = match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) => u * vt,
        _ => Matrix3::identity(),
    };
    let yy = y.norm_squared();
    let c = if yy > 0.0 {
        svd.singular_values.sum() / yy
    } else {
        0.0
    };
    (c, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faer_svd_reconstructs_and_sorts() {
        let a = DMatrix::from_fn(7, 4, |i, j| {
            ((i * 5 + j * 3) % 7) as f64 - 2.0 + 0.1 * j as f64
        });
        let svd = thin_svd(&a).unwrap();
        let r = &svd.u
            * DMatrix::from_diagonal(&nalgebra::DVector::from_vec(svd.s.clone()))
            * svd.v.transpose();
        assert!((r - &a).norm() < 1e-12 * a.norm() * 10.0);
        assert!(svd.s.windows(2).all(|w| w[0] >= w[1]));
    }
}
