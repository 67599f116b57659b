//! Small rotation helpers: skew matrices, axis tangent bases, the derivative of a rotation
//! about a moving axis, and averages of rotations and poses.

use asfm_types::geom::{Iso3, Rot3, V3};
use nalgebra::{Matrix3, Translation3, UnitQuaternion};

/// The skew matrix `[v]×` with `[v]× w = v × w`.
pub fn skew(v: &V3) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Two unit vectors `b1, b2` with `(b1, b2, a)` orthonormal: the tangent basis used to perturb a
/// unit axis `a` (`a ← normalize(a + δ1 b1 + δ2 b2)`) and a point across it. Deterministic in `a`.
pub fn tangent_basis(a: &V3) -> [V3; 2] {
    let helper = if a.x.abs() < 0.6 {
        V3::x()
    } else if a.y.abs() < 0.6 {
        V3::y()
    } else {
        V3::z()
    };
    let b1 = a.cross(&helper).normalize();
    let b2 = a.cross(&b1);
    [b1, b2]
}

/// The rotation by `phi` about the unit axis `a` (Rodrigues).
pub fn rot_about(a: &V3, phi: f64) -> Matrix3<f64> {
    let k = skew(a);
    Matrix3::identity() + k * phi.sin() + k * k * (1.0 - phi.cos())
}

/// d Rot(a, φ) / d a in the direction `b` (with `b ⊥ a`):
/// `sin φ [b]× + (1 − cos φ)([b]×[a]× + [a]×[b]×)`.
pub fn d_rot_d_axis(a: &V3, b: &V3, phi: f64) -> Matrix3<f64> {
    let ka = skew(a);
    let kb = skew(b);
    kb * phi.sin() + (kb * ka + ka * kb) * (1.0 - phi.cos())
}

/// `exp([ω]×)` as a unit quaternion.
pub fn exp(omega: &V3) -> Rot3 {
    UnitQuaternion::from_scaled_axis(*omega)
}

/// The rotation vector of `r` (angle in [0, π]).
pub fn log(r: &Rot3) -> V3 {
    r.scaled_axis()
}

/// The chordal L2 mean of rotations (shared with the chain stage's joint evidence).
pub use asfm_types::geom::mean_rotation;

/// The mean of poses: mean rotation and mean translation. `None` for an empty list.
pub fn mean_pose(poses: &[Iso3]) -> Option<Iso3> {
    let rs: Vec<Rot3> = poses.iter().map(|p| p.rotation).collect();
    let r = mean_rotation(&rs)?;
    let t = poses
        .iter()
        .fold(V3::zeros(), |acc, p| acc + p.translation.vector)
        / poses.len() as f64;
    Some(Iso3::from_parts(Translation3::from(t), r))
}

/// A rotation matrix as a unit quaternion.
pub fn rot3(m: &Matrix3<f64>) -> Rot3 {
    UnitQuaternion::from_matrix(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tangent_basis_is_orthonormal_with_the_axis() {
        for a in [
            V3::x(),
            V3::y(),
            V3::z(),
            V3::new(1.0, 2.0, -3.0).normalize(),
        ] {
            let [b1, b2] = tangent_basis(&a);
            assert!(b1.dot(&a).abs() < 1e-12 && b2.dot(&a).abs() < 1e-12);
            assert!(b1.dot(&b2).abs() < 1e-12);
            assert!((b1.norm() - 1.0).abs() < 1e-12 && (b2.norm() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn rodrigues_matches_nalgebra_and_axis_derivative_matches_finite_differences() {
        let a = V3::new(0.3, -0.5, 0.8).normalize();
        let phi = 0.9;
        let r = rot_about(&a, phi);
        let q = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(a), phi);
        assert!((r - q.to_rotation_matrix().into_inner()).norm() < 1e-12);
        let [b1, _] = tangent_basis(&a);
        let h = 1e-6;
        let fd = (rot_about(&(a + b1 * h).normalize(), phi)
            - rot_about(&(a - b1 * h).normalize(), phi))
            / (2.0 * h);
        assert!((fd - d_rot_d_axis(&a, &b1, phi)).norm() < 1e-7);
    }
}
