//! Ray-space smoothing of a moving point (seed 001 eq. 2) with a depth prior.
//!
//! For the n sightings k = 0 … n−1 of a point (in frame order; a gap in visibility simply
//! joins the sightings on either side) with rays `S_k = C_k + μ_k D_k` we minimize
//!
//! ```text
//! E(μ) = Σ_{k<n−1} w_k ‖S_k − S_{k+1}‖²  +  λ Σ_k (μ_k − μ̄_k)²
//! ```
//!
//! The first sum is eq. 2 with the weights `w_k` (from the epipolar distance, see the crate
//! docs); the second is our gauge: a weak pull of each depth toward a prior depth `μ̄_k`. Eq. 2
//! alone has the Hessian `H_kk = w_{k−1} + w_k`, `H_k,k+1 = −w_k D_k·D_{k+1}`, whose smallest
//! eigenvalue belongs to a near-uniform scaling of the depths and is only about
//! `w θ²` for consecutive rays at angle θ (a few 10⁻³ on our routes, exactly 0 for parallel
//! rays): the depth of a moving point is then set by the camera's path, not the point's
//! (the "shortest path" failure seed 001 reports). With λ > 0 the system is strictly
//! diagonally dominant and has a unique minimizer.
//!
//! Setting ∂E/∂μ_k = 0 gives one symmetric tridiagonal system, with `a_k = C_k − C_{k+1}`:
//!
//! ```text
//! (w_{k−1} + w_k + λ) μ_k − w_{k−1} (D_{k−1}·D_k) μ_{k−1} − w_k (D_k·D_{k+1}) μ_{k+1}
//!     = w_{k−1} D_k·a_{k−1} − w_k D_k·a_k + λ μ̄_k            (w_{−1} = w_{n−1} = 0).
//! ```

use asfm_types::geom::{P3, V3};

/// Why a tridiagonal solve failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingularPivot {
    /// The row whose pivot vanished.
    pub row: usize,
}

/// Solves the tridiagonal system `sub[k] x[k−1] + diag[k] x[k] + sup[k] x[k+1] = rhs[k]`
/// (`sub[0]` and `sup[n−1]` are ignored) by the Thomas algorithm, in place: on return `rhs`
/// holds `x`.
///
/// Why by hand: nalgebra has no banded solver and faer exposes none for a tridiagonal
/// matrix; a dense LU would cost O(n³) per point (n ≤ F = 100 sightings, for thousands of
/// points) where the Thomas algorithm is O(n) and allocation-free. It does not pivot, which is
/// stable for the strictly diagonally dominant systems ray-space smoothing produces when
/// λ > 0 (then every modified pivot stays ≥ λ); a pivot that still vanishes is reported.
pub fn solve_tridiagonal(
    sub: &[f64],
    diag: &[f64],
    sup: &[f64],
    rhs: &mut [f64],
    scratch: &mut Vec<f64>,
) -> Result<(), SingularPivot> {
    let n = diag.len();
    debug_assert!(sub.len() == n && sup.len() == n && rhs.len() == n);
    scratch.clear();
    scratch.resize(n, 0.0); // the modified super-diagonal c'_k
    for k in 0..n {
        let pivot = if k == 0 {
            diag[0]
        } else {
            diag[k] - sub[k] * scratch[k - 1]
        };
        if pivot.abs() <= f64::MIN_POSITIVE || !pivot.is_finite() {
            return Err(SingularPivot { row: k });
        }
        scratch[k] = if k + 1 < n { sup[k] / pivot } else { 0.0 };
        rhs[k] = if k == 0 {
            rhs[0] / pivot
        } else {
            (rhs[k] - sub[k] * rhs[k - 1]) / pivot
        };
    }
    for k in (0..n.saturating_sub(1)).rev() {
        rhs[k] -= scratch[k] * rhs[k + 1];
    }
    Ok(())
}

/// The depths `μ_k` minimizing `E(μ)` above for rays `(C_k, D_k)` (unit `D_k`), link weights
/// `w_k` (length n − 1, ≥ 0), prior depths `μ̄_k` (length n) and prior weight `λ > 0`.
pub fn smooth_depths(
    rays: &[(P3, V3)],
    link_weights: &[f64],
    prior_depths: &[f64],
    lambda: f64,
) -> Result<Vec<f64>, SingularPivot> {
    let n = rays.len();
    debug_assert!(link_weights.len() + 1 == n.max(1) && prior_depths.len() == n);
    let mut sub = vec![0.0; n];
    let mut diag = vec![lambda; n];
    let mut sup = vec![0.0; n];
    let mut rhs: Vec<f64> = prior_depths.iter().map(|m| lambda * m).collect();
    for k in 0..n.saturating_sub(1) {
        let w = link_weights[k];
        let (c_k, d_k) = &rays[k];
        let (c_next, d_next) = &rays[k + 1];
        let a_k = c_k - c_next;
        let cos = d_k.dot(d_next);
        diag[k] += w;
        diag[k + 1] += w;
        sup[k] = -w * cos;
        sub[k + 1] = -w * cos;
        rhs[k] -= w * d_k.dot(&a_k);
        rhs[k + 1] += w * d_next.dot(&a_k);
    }
    let mut scratch = Vec::with_capacity(n);
    solve_tridiagonal(&sub, &diag, &sup, &mut rhs, &mut scratch)?;
    Ok(rhs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    #[test]
    fn thomas_matches_a_dense_solve() {
        let n = 9;
        let sub: Vec<f64> = (0..n).map(|k| -0.3 - 0.05 * k as f64).collect();
        let sup: Vec<f64> = (0..n).map(|k| 0.2 * (k as f64).sin()).collect();
        let diag: Vec<f64> = (0..n).map(|k| 2.0 + 0.1 * k as f64).collect();
        let b: Vec<f64> = (0..n).map(|k| (k as f64 * 0.7).cos()).collect();
        let mut a = DMatrix::zeros(n, n);
        for k in 0..n {
            a[(k, k)] = diag[k];
            if k > 0 {
                a[(k, k - 1)] = sub[k];
            }
            if k + 1 < n {
                a[(k, k + 1)] = sup[k];
            }
        }
        let x_dense = a.lu().solve(&DVector::from_vec(b.clone())).unwrap();
        let mut x = b;
        solve_tridiagonal(&sub, &diag, &sup, &mut x, &mut Vec::new()).unwrap();
        for k in 0..n {
            assert!(
                (x[k] - x_dense[k]).abs() < 1e-13,
                "row {k}: {} vs {}",
                x[k],
                x_dense[k]
            );
        }
    }

    #[test]
    fn thomas_reports_a_zero_pivot() {
        let mut rhs = vec![1.0, 1.0];
        let r = solve_tridiagonal(
            &[0.0, 1.0],
            &[1.0, 1.0],
            &[1.0, 0.0],
            &mut rhs,
            &mut Vec::new(),
        );
        assert_eq!(r, Err(SingularPivot { row: 1 }));
        let mut one = vec![3.0];
        solve_tridiagonal(&[0.0], &[2.0], &[0.0], &mut one, &mut Vec::new()).unwrap();
        assert_eq!(one, vec![1.5]);
    }

    /// Brute-force gradient of E at μ (central differences are exact for a quadratic).
    fn energy(rays: &[(P3, V3)], w: &[f64], prior: &[f64], lambda: f64, mu: &[f64]) -> f64 {
        let s: Vec<P3> = rays.iter().zip(mu).map(|((c, d), m)| c + d * *m).collect();
        let data: f64 = (0..rays.len() - 1)
            .map(|k| w[k] * (s[k] - s[k + 1]).norm_squared())
            .sum();
        let reg: f64 = mu.iter().zip(prior).map(|(m, p)| (m - p).powi(2)).sum();
        data + lambda * reg
    }

    #[test]
    fn smoothed_depths_zero_the_gradient_of_the_energy() {
        // A point on a circle seen from cameras on a wider circle.
        let rays: Vec<(P3, V3)> = (0..12)
            .map(|i| {
                let t = i as f64 * 0.1;
                let c = P3::new(-20.0 * (0.3 * t).cos(), 20.0 * (0.3 * t).sin(), 0.0);
                let p = P3::new(2.0 * t.cos(), 0.0, 2.0 * t.sin());
                (c, (p - c).normalize())
            })
            .collect();
        let w: Vec<f64> = (0..11).map(|k| 0.5 + 0.04 * k as f64).collect();
        let prior = vec![20.0; 12];
        let lambda = 1e-2;
        let mu = smooth_depths(&rays, &w, &prior, lambda).unwrap();
        for k in 0..mu.len() {
            let h = 1e-4;
            let mut plus = mu.clone();
            plus[k] += h;
            let mut minus = mu.clone();
            minus[k] -= h;
            let g = (energy(&rays, &w, &prior, lambda, &plus)
                - energy(&rays, &w, &prior, lambda, &minus))
                / (2.0 * h);
            assert!(g.abs() < 1e-7, "dE/dmu_{k} = {g}");
        }
    }

    #[test]
    fn a_fixed_point_is_recovered_when_the_prior_agrees() {
        let p = P3::new(0.5, 1.0, -0.5);
        let rays: Vec<(P3, V3)> = (0..20)
            .map(|i| {
                let a = i as f64 * 0.05;
                let c = P3::new(-25.0 * a.cos(), 50.0 * a.sin(), 0.0);
                (c, (p - c).normalize())
            })
            .collect();
        let truth: Vec<f64> = rays.iter().map(|(c, _)| (p - c).norm()).collect();
        let mu = smooth_depths(&rays, &[1.0; 19], &truth, 1e-3).unwrap();
        for (m, t) in mu.iter().zip(&truth) {
            assert!((m - t).abs() < 1e-9, "{m} vs {t}");
        }
    }

    #[test]
    fn parallel_rays_fall_back_to_the_prior() {
        // Rays all parallel: eq. 2 alone is singular along the common depth; the prior fixes it.
        let d = V3::x();
        let rays: Vec<(P3, V3)> = (0..5).map(|i| (P3::new(0.0, i as f64, 0.0), d)).collect();
        let mu = smooth_depths(&rays, &[1.0; 4], &[7.0; 5], 1e-3).unwrap();
        for m in &mu {
            assert!((m - 7.0).abs() < 1e-9, "depth {m}");
        }
    }
}
