//! A likelihood-ratio test of "fixed" against "moving smoothly" for one track.
//!
//! Under the fixed hypothesis a point is `S`; under the alternative it follows
//! `S(t) = S + Σ_{j=1..d} c_j P_j(x(t))`, with `P_j` the Legendre polynomials and `x(t)` the
//! visible time span mapped onto [−1, 1]. Both are fitted by one Gauss-Newton step about the
//! static triangulation `S₀` (the residuals of a point that passes the other tests are a few
//! pixels at most, where the projection is linear to far below the noise): with `r_k` the
//! reprojection residual of sighting k and `J_k` the 2 × 3 Jacobian of its projection at `S₀`,
//! the fixed fit solves for `δ` in `r_k ≈ J_k δ` and the moving fit for `(δ, c_1 … c_d)` in
//! `r_k ≈ J_k (δ + Σ_j P_j(x_k) c_j)`. Their residual sums differ by
//! `Λ = (RSS_fixed − RSS_moving) / σ²`, which for a fixed point with Gaussian noise σ is
//! χ²(3d): the point counts as moving when `Λ ≥ χ²_{1−α}(3d)`.
//!
//! Why a polynomial: a part's point turns about a hinge at a few degrees per frame, a path
//! that a low-degree polynomial in time follows closely, so the test's power goes to the few
//! directions where such motions live instead of the 2n − 3 of the omnibus test.

use crate::chi2_quantile;
use asfm_types::Camera;
use asfm_types::geom::P3;
use nalgebra::{DMatrix, DVector, Matrix2x3, Vector2};

/// Legendre polynomials `P_1 … P_degree` at `x`.
fn legendre(x: f64, degree: usize) -> Vec<f64> {
    let mut values = Vec::with_capacity(degree);
    let (mut previous, mut current) = (1.0, x);
    for n in 1..=degree {
        values.push(current);
        let next = ((2 * n + 1) as f64 * x * current - n as f64 * previous) / (n + 1) as f64;
        previous = current;
        current = next;
    }
    values
}

/// The residual `uv − π(p)` and the Jacobian `∂π/∂p` of one sighting; `None` behind the
/// camera.
fn residual_and_jacobian(
    cam: &Camera,
    p_in_w: &P3,
    uv: [f64; 2],
) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
    let cam_from_w = cam.w_from_cam.inverse();
    let p_in_cam = cam_from_w * p_in_w;
    if p_in_cam.z <= 0.0 {
        return None;
    }
    let k = &cam.intrinsics;
    let (x, y, z) = (p_in_cam.x, p_in_cam.y, p_in_cam.z);
    let projected = Vector2::new(k.fx * x / z + k.cx, k.fy * y / z + k.cy);
    let d_proj_d_cam = Matrix2x3::new(
        k.fx / z,
        0.0,
        -k.fx * x / (z * z),
        0.0,
        k.fy / z,
        -k.fy * y / (z * z),
    );
    let rotation = cam_from_w.rotation.to_rotation_matrix();
    Some((
        Vector2::new(uv[0], uv[1]) - projected,
        d_proj_d_cam * rotation.matrix(),
    ))
}

/// The part of `‖r‖²` that the columns of `design` explain: `rᵀ A (AᵀA)⁻¹ Aᵀ r`, with a
/// ridge of 10⁻¹² of the trace so that a rank-deficient design (all sightings at one time)
/// stays solvable; the ridge changes the result far below the noise.
fn explained(design: &DMatrix<f64>, residual: &DVector<f64>) -> f64 {
    let mut normal = design.transpose() * design;
    let ridge = 1e-12 * normal.trace().max(f64::MIN_POSITIVE);
    for i in 0..normal.nrows() {
        normal[(i, i)] += ridge;
    }
    let rhs = design.transpose() * residual;
    match normal.cholesky() {
        Some(chol) => rhs.dot(&chol.solve(&rhs)),
        None => 0.0,
    }
}

/// Whether the track `(frames, uvs)` of a point triangulated at `p_in_w` shows no smooth
/// motion at noise σ (`noise_px`) and normal quantile z: `Λ < χ²_{1−α}(3d)`. The degree is
/// lowered for short tracks so that the moving fit keeps residual degrees of freedom
/// (`2n > 3(d + 1)`); a track too short for degree 1 passes (the other tests decide it).
#[allow(clippy::too_many_arguments)]
pub fn no_motion_detected(
    p_in_w: &P3,
    frames: &[usize],
    uvs: &[[f64; 2]],
    cams: &[Camera],
    times_s: &[f64],
    degree: usize,
    noise_px: f64,
    z: f64,
) -> bool {
    let n = frames.len();
    let max_degree = (2 * n).saturating_sub(1) / 3;
    let degree = degree.min(max_degree.saturating_sub(1));
    if degree == 0 {
        return true;
    }
    let time = |f: usize| times_s.get(f).copied().unwrap_or(f as f64);
    let (t_first, t_last) = (time(frames[0]), time(frames[n - 1]));
    let span = t_last - t_first;
    let mut residual = DVector::zeros(2 * n);
    let mut design = DMatrix::zeros(2 * n, 3 * (degree + 1));
    for (k, (&f, &uv)) in frames.iter().zip(uvs).enumerate() {
        let Some((r, jacobian)) = residual_and_jacobian(&cams[f], p_in_w, uv) else {
            return false;
        };
        residual.rows_mut(2 * k, 2).copy_from(&r);
        let x = if span > 0.0 {
            2.0 * (time(f) - t_first) / span - 1.0
        } else {
            0.0
        };
        design.view_mut((2 * k, 0), (2, 3)).copy_from(&jacobian);
        for (j, p_j) in legendre(x, degree).into_iter().enumerate() {
            design
                .view_mut((2 * k, 3 * (j + 1)), (2, 3))
                .copy_from(&(jacobian * p_j));
        }
    }
    let fixed = explained(&design.columns(0, 3).into_owned(), &residual);
    let moving = explained(&design, &residual);
    let statistic = (moving - fixed).max(0.0) / (noise_px * noise_px);
    statistic < chi2_quantile((3 * degree) as f64, z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn legendre_matches_closed_forms() {
        for x in [-1.0, -0.3, 0.0, 0.5, 1.0] {
            let p = legendre(x, 3);
            assert!((p[0] - x).abs() < 1e-15);
            assert!((p[1] - (3.0 * x * x - 1.0) / 2.0).abs() < 1e-15);
            assert!((p[2] - (5.0 * x * x * x - 3.0 * x) / 2.0).abs() < 1e-15);
        }
    }
}
