//! Rotation helpers: exponential and logarithm maps of SO(3) and the inverse left Jacobian.
//!
//! Rotations are updated by a left perturbation `R ← exp([δ]×) R` (δ in w), so the rotation
//! part of every Jacobian is with respect to δ.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// `[v]×`, the cross-product matrix: `[v]× w = v × w`.
pub(crate) fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// `exp([δ]×)` as a unit quaternion.
pub(crate) fn exp(delta: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*delta)
}

/// `log(R)`: the rotation vector (axis × angle, angle in [0, π]).
pub(crate) fn log(r: &UnitQuaternion<f64>) -> Vector3<f64> {
    r.scaled_axis()
}

/// The inverse left Jacobian `J_l⁻¹(φ)`: `log(exp(δ) exp(φ)) ≈ φ + J_l⁻¹(φ) δ`.
/// The inverse right Jacobian is its transpose.
pub(crate) fn left_jacobian_inverse(phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = phi.norm_squared();
    let k = skew(phi);
    let c = if theta2 < 1e-8 {
        1.0 / 12.0 + theta2 / 720.0
    } else {
        let theta = theta2.sqrt();
        1.0 / theta2 - (1.0 + theta.cos()) / (2.0 * theta * theta.sin())
    };
    Matrix3::identity() - 0.5 * k + c * k * k
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_left_jacobian_matches_finite_differences() {
        for phi in [
            Vector3::new(0.3, -0.2, 0.5),
            Vector3::new(1e-6, 2e-6, -1e-6),
            Vector3::new(-2.0, 1.0, 0.5),
        ] {
            let j = left_jacobian_inverse(&phi);
            let h = 1e-6;
            for c in 0..3 {
                let mut d = Vector3::zeros();
                d[c] = h;
                let plus = log(&(exp(&d) * exp(&phi)));
                let minus = log(&(exp(&(-d)) * exp(&phi)));
                let fd = (plus - minus) / (2.0 * h);
                let err = (fd - j.column(c)).norm();
                assert!(err < 1e-6, "column {c} of J_l^-1({phi:?}) off by {err}");
            }
        }
    }
}
