//! Closed-form linear least-squares triangulation of a fixed point (seed 001 eqs. 3-4).
//!
//! Eq. 3 stacks `S − μ_i D_i = C_i` for the F frames where the point is seen: 3F equations in
//! the F + 3 unknowns `x = (S, μ_1 … μ_F)` (eq. 4, `A x = b`). Its normal equations
//! `AᵀA x = Aᵀb` have the arrow structure
//!
//! ```text
//! [ F·I      −D_1 … −D_F ] [S]   [ Σ C_i    ]
//! [ −D_iᵀ        1        ] [μ] = [ −D_iᵀ C_i ]      (‖D_i‖ = 1)
//! ```
//!
//! so each row `i` gives `μ_i = D_iᵀ (S − C_i)`, and substituting into the first block row
//! leaves the 3 × 3 system
//!
//! ```text
//! Σ_i (I − D_i D_iᵀ) S = Σ_i (I − D_i D_iᵀ) C_i,
//! ```
//!
//! the point that minimizes the sum of squared distances to the rays. `M = Σ (I − D Dᵀ)` is
//! symmetric positive semi-definite; it is singular exactly when all rays are parallel (then
//! the depth along them is unobservable). We solve it by its symmetric eigendecomposition and
//! refuse it when the smallest eigenvalue is below [`MIN_RAY_SPREAD`] × F: that bound is the
//! eigenvalue of two rays about 10⁻⁵ rad apart, far below any usable parallax.

use asfm_types::geom::{P3, V3};
use nalgebra::Matrix3;

/// Smallest accepted eigenvalue of `Σ (I − D Dᵀ)` per ray (≈ θ² / 2 for two rays at angle θ).
pub const MIN_RAY_SPREAD: f64 = 1e-10;

/// The result of a triangulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Triangulation {
    /// The rays spread enough: the least-squares point and whether every depth `μ_i` is
    /// positive (in front of every camera).
    Point {
        /// The least-squares point in w.
        p_in_w: P3,
        /// The smallest depth `μ_i = D_iᵀ (S − C_i)` over the rays.
        min_depth: f64,
    },
    /// The rays are (nearly) parallel or fewer than two: no point.
    Degenerate,
}

/// Triangulates the point nearest to the rays `(C_i, D_i)` (unit `D_i`), eqs. 3-4 in closed
/// form. Fewer than two rays or (nearly) parallel rays give [`Triangulation::Degenerate`].
pub fn triangulate(rays: &[(P3, V3)]) -> Triangulation {
    if rays.len() < 2 {
        return Triangulation::Degenerate;
    }
    // Center the centers first: the system is then solved for a small offset, which keeps
    // the right-hand side well scaled when the cameras are far from the origin.
    let n = rays.len() as f64;
    let c_mean = rays.iter().fold(V3::zeros(), |acc, (c, _)| acc + c.coords) / n;
    let mut m = Matrix3::zeros();
    let mut rhs = V3::zeros();
    for (c, d) in rays {
        let proj = Matrix3::identity() - d * d.transpose();
        m += proj;
        rhs += proj * (c.coords - c_mean);
    }
    let eig = m.symmetric_eigen();
    let lambda_min = eig.eigenvalues.min();
    if !lambda_min.is_finite() || lambda_min < MIN_RAY_SPREAD * n {
        return Triangulation::Degenerate;
    }
    let q = eig.eigenvectors;
    let inv = q * Matrix3::from_diagonal(&eig.eigenvalues.map(|l| 1.0 / l)) * q.transpose();
    let p_in_w = P3::from(c_mean + inv * rhs);
    let min_depth = rays
        .iter()
        .map(|(c, d)| d.dot(&(p_in_w - c)))
        .fold(f64::INFINITY, f64::min);
    if !p_in_w.coords.iter().all(|x| x.is_finite()) {
        return Triangulation::Degenerate;
    }
    Triangulation::Point { p_in_w, min_depth }
}

/// The covariance of a static point's maximum-likelihood position from its sightings in
/// `frames` at pixel noise σ (`noise_px`): `σ² (Σ_k J_kᵀ J_k)⁻¹`, with `J_k` the 2 × 3
/// Jacobian of the projection into camera k at `p_in_w` (units²). `None` when a sighting is
/// behind its camera or the normal matrix is singular.
pub fn position_covariance(
    p_in_w: &P3,
    frames: &[usize],
    cams: &[asfm_types::Camera],
    noise_px: f64,
) -> Option<Matrix3<f64>> {
    let mut normal = Matrix3::zeros();
    for &f in frames {
        let (_, jacobian) = crate::motion::residual_and_jacobian(cams.get(f)?, p_in_w, [0.0; 2])?;
        normal += jacobian.transpose() * jacobian;
    }
    normal.try_inverse().map(|inv| inv * (noise_px * noise_px))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray_to(c: P3, p: &P3) -> (P3, V3) {
        (c, (p - c).normalize())
    }

    #[test]
    fn two_views_meet_at_the_point() {
        let p = P3::new(0.4, -1.2, 2.0);
        let rays = [
            ray_to(P3::new(-10.0, 0.0, 0.0), &p),
            ray_to(P3::new(0.0, -10.0, 1.0), &p),
        ];
        let Triangulation::Point { p_in_w, min_depth } = triangulate(&rays) else {
            panic!("two crossing rays were called degenerate");
        };
        assert!((p_in_w - p).norm() < 1e-12, "error {}", (p_in_w - p).norm());
        assert!((min_depth - (p - P3::new(0.0, -10.0, 1.0)).norm()).abs() < 1e-9);
    }

    #[test]
    fn many_views_on_a_far_arc_are_exact() {
        let p = P3::new(1.0, 2.0, 3.0);
        let rays: Vec<_> = (0..100)
            .map(|i| {
                let a = i as f64 * 0.03;
                ray_to(P3::new(1e4 + 40.0 * a.cos(), 80.0 * a.sin(), 0.5), &p)
            })
            .collect();
        let Triangulation::Point { p_in_w, .. } = triangulate(&rays) else {
            panic!("an arc of cameras was called degenerate");
        };
        // Rays 10⁴ away crossing at ~0.016 rad: rounding of ~1e-16 × 10⁴ grows by ~1/θ².
        assert!((p_in_w - p).norm() < 1e-6, "error {}", (p_in_w - p).norm());
    }

    #[test]
    fn many_noisy_views_are_the_least_squares_point() {
        // Rays through points scattered around p: the solution must zero the gradient
        // Σ (I − D Dᵀ)(S − C) = 0 of the sum of squared ray distances.
        let p = P3::new(0.0, 0.0, 1.0);
        let rays: Vec<_> = (0..7)
            .map(|i| {
                let a = i as f64;
                let c = P3::new(-10.0 * a.cos(), -10.0 * a.sin(), 0.3 * a);
                let off = V3::new(0.01 * (3.0 * a).sin(), 0.02 * (5.0 * a).cos(), -0.01 * a);
                ray_to(c, &(p + off))
            })
            .collect();
        let Triangulation::Point { p_in_w, .. } = triangulate(&rays) else {
            panic!("degenerate");
        };
        let grad = rays.iter().fold(V3::zeros(), |g, (c, d)| {
            g + (Matrix3::identity() - d * d.transpose()) * (p_in_w - c)
        });
        assert!(grad.norm() < 1e-10, "gradient {}", grad.norm());
        assert!((p_in_w - p).norm() < 0.05);
    }

    #[test]
    fn parallel_rays_are_degenerate() {
        let d = V3::new(1.0, 0.2, 0.0).normalize();
        let rays = [
            (P3::new(0.0, 0.0, 0.0), d),
            (P3::new(0.0, 1.0, 0.0), d),
            (P3::new(0.0, 0.0, 1.0), d),
        ];
        assert_eq!(triangulate(&rays), Triangulation::Degenerate);
        assert_eq!(triangulate(&rays[..1]), Triangulation::Degenerate);
        assert_eq!(triangulate(&[]), Triangulation::Degenerate);
    }

    #[test]
    fn a_point_behind_a_camera_has_a_negative_depth() {
        // Camera 2 looks away from the intersection: its ray is the backward line.
        let p = P3::new(0.0, 0.0, 0.0);
        let c2 = P3::new(0.0, -5.0, 0.0);
        let rays = [
            ray_to(P3::new(-5.0, 0.0, 0.0), &p),
            (c2, -(p - c2).normalize()),
        ];
        let Triangulation::Point { p_in_w, min_depth } = triangulate(&rays) else {
            panic!("degenerate");
        };
        assert!((p_in_w - p).norm() < 1e-12);
        assert!((min_depth + 5.0).abs() < 1e-9, "depth {min_depth}");
    }
}
