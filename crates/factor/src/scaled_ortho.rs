//! The scaled-orthographic shape solve of seed 001 eqs. 7-10, with missing data.
//!
//! Near a distant camera the pinhole projection of a body point is well approximated by the
//! **scaled orthographic** model (seed eq. 7): in frame `i`, with `P_i` the first two rows of
//! `cam_from_w`'s rotation, `α_i = Z_i / f` the depth of the body's center over the focal length,
//! `T_i` the body's center in w and `C_i` the camera center,
//!
//! ```text
//!   m_ip − c  ≈  (1/α_i) · P_i (R_i X_p + T_i − C_i)
//!   W̃_ip := α_i (m_ip − c) − P_i (T_i − C_i)  =  P_i R_i X_p            (eq. 7)
//! ```
//!
//! Given the body rotations `R_i` (`w_from_body`), the shape `Ω = [X_p]` is the least-squares
//! solution `Ω = R† W̃` (eq. 8). With missing data (a point is seen only in some frames) the
//! pseudo-inverse splits into one 3 × 3 normal system per point:
//!
//! ```text
//!   A_p X_p = b_p,   A_p = Σ_i w_ip R_iᵀ Π_i R_i = Σ_i w_ip (I − u_i u_iᵀ),   u_i = R_iᵀ z_i,
//!                    b_p = Σ_i w_ip R_iᵀ g_ip,     g_ip = P_iᵀ W̃_ip  (the offset lifted to w),
//! ```
//!
//! where `z_i` is the camera's imaging axis in w and `Π_i = P_iᵀ P_i = I − z_i z_iᵀ`. The
//! weight `w_ip = 1/α_i²` makes the residual a pixel residual, so the error of eq. 10,
//! `E = Σ w_ip ‖g_ip − Π_i R_i X_p‖² = Σ w_ip ‖g_ip‖² − Σ_p b_pᵀ A_p⁻¹ b_p`, is in pixels² (the
//! reprojection error of eq. 9 under the scaled-orthographic camera). The seed-scoring loop of
//! the rigid stage evaluates `E` for thousands of candidate rotation sets, so [`ScaledOrtho::cost`]
//! does it without allocating: about 25 flops per sighting.
//!
//! Choices that are ours: a point whose `A_p` is singular (seen in one frame, or only along one
//! viewing direction relative to the body) gets the minimum-norm solution of a ridge-regularized
//! system (`A_p + ε tr(A_p) I`, `ε = 1e-9`): it lies on its rays nearest the body center. The
//! solve is exact linear algebra; it does not refine `R_i`, `T_i` or `α_i`.
//!
//! ```
//! use asfm_factor::scaled_ortho::{OrthoFrame, OrthoSighting, ScaledOrtho};
//! use nalgebra::{Matrix3, Rotation3, Vector3};
//! // Two cameras looking along +z and along +x at a body with identity rotation.
//! let frames = vec![
//!     OrthoFrame { axis_in_w: Vector3::z() },
//!     OrthoFrame { axis_in_w: Vector3::x() },
//! ];
//! let x = Vector3::new(1.0, 2.0, 3.0);
//! let lift = |axis: Vector3<f64>| x - axis * axis.dot(&x); // g = Π X for R = I
//! let sightings = vec![
//!     OrthoSighting { frame: 0, point: 0, g_in_w: lift(Vector3::z()), weight: 1.0 },
//!     OrthoSighting { frame: 1, point: 0, g_in_w: lift(Vector3::x()), weight: 1.0 },
//! ];
//! let ortho = ScaledOrtho::new(frames, 1, sightings).unwrap();
//! let solve = ortho.solve(&[Matrix3::identity(), Matrix3::identity()]);
//! assert!((solve.shape[0] - x).norm() < 1e-9);
//! assert!(solve.cost < 1e-12);
//! ```

use nalgebra::{Matrix3, Vector3};

/// Relative ridge added to a singular point system `A_p`.
const RIDGE: f64 = 1e-9;

/// What the solve knows about one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrthoFrame {
    /// The camera's imaging axis `z_i` (unit) in w.
    pub axis_in_w: Vector3<f64>,
}

/// One sighting of one point, already reduced by eq. 7.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrthoSighting {
    /// Index into the frames given to [`ScaledOrtho::new`].
    pub frame: usize,
    /// Index of the point, `0..points`.
    pub point: usize,
    /// `g_ip = P_iᵀ W̃_ip`: the scaled image offset of eq. 7 lifted into w (orthogonal to the
    /// frame's axis), model units.
    pub g_in_w: Vector3<f64>,
    /// `w_ip`, usually `(f / Z_i)²` so that the cost is in pixels²; 0 drops the sighting.
    pub weight: f64,
}

/// Errors of the scaled-orthographic solve (bad input only: the solve itself cannot fail).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScaledOrthoError {
    /// A sighting names a frame or point that does not exist.
    #[error(
        "scaled-ortho: sighting {index} names frame {frame} / point {point} outside the problem"
    )]
    OutOfRange {
        /// Position of the sighting in the input list.
        index: usize,
        /// Its frame.
        frame: usize,
        /// Its point.
        point: usize,
    },
    /// A number is not finite or a weight is negative.
    #[error("scaled-ortho: sighting {index} holds a non-finite value or a negative weight")]
    NotFinite {
        /// Position of the sighting in the input list.
        index: usize,
    },
    /// A frame axis is not a finite unit vector.
    #[error("scaled-ortho: frame {frame}'s axis is not a unit vector")]
    BadAxis {
        /// The frame.
        frame: usize,
    },
}

/// The result of one solve.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeSolve {
    /// `X_p` per point in the body frame (the eq. 8 solution), model units.
    pub shape: Vec<Vector3<f64>>,
    /// Eq. 10's error `Σ w_ip ‖g_ip − Π_i R_i X_p‖²` (pixels² with the usual weights).
    pub cost: f64,
}

/// A scaled-orthographic shape problem, with its sightings sorted by point.
#[derive(Debug, Clone)]
pub struct ScaledOrtho {
    frames: Vec<OrthoFrame>,
    points: usize,
    /// Sightings grouped by point: `sightings[start[p]..start[p + 1]]`.
    sightings: Vec<OrthoSighting>,
    start: Vec<usize>,
    /// `Σ w ‖g‖²`, the constant part of the cost.
    constant: f64,
}

impl ScaledOrtho {
    /// Builds the problem from the frames, the number of points and the sightings (any order).
    pub fn new(
        frames: Vec<OrthoFrame>,
        points: usize,
        sightings: Vec<OrthoSighting>,
    ) -> Result<Self, ScaledOrthoError> {
        for (f, fr) in frames.iter().enumerate() {
            let n = fr.axis_in_w.norm();
            if !n.is_finite() || (n - 1.0).abs() > 1e-6 {
                return Err(ScaledOrthoError::BadAxis { frame: f });
            }
        }
        for (index, s) in sightings.iter().enumerate() {
            if s.frame >= frames.len() || s.point >= points {
                return Err(ScaledOrthoError::OutOfRange {
                    index,
                    frame: s.frame,
                    point: s.point,
                });
            }
            if !(s.weight.is_finite() && s.weight >= 0.0 && s.g_in_w.iter().all(|x| x.is_finite()))
            {
                return Err(ScaledOrthoError::NotFinite { index });
            }
        }
        let mut sightings = sightings;
        sightings.sort_by_key(|s| (s.point, s.frame));
        let mut start = vec![0; points + 1];
        for s in &sightings {
            start[s.point + 1] += 1;
        }
        for p in 0..points {
            start[p + 1] += start[p];
        }
        let constant = sightings
            .iter()
            .map(|s| s.weight * s.g_in_w.norm_squared())
            .sum();
        Ok(Self {
            frames,
            points,
            sightings,
            start,
            constant,
        })
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.frames.len()
    }

    /// Number of points.
    pub fn points(&self) -> usize {
        self.points
    }

    /// Eq. 10's error for the rotations `w_from_body[i]` (one per frame), without the shape.
    /// Returns `f64::INFINITY` when the number of rotations is wrong.
    pub fn cost(&self, w_from_body: &[Matrix3<f64>]) -> f64 {
        if w_from_body.len() != self.frames.len() {
            return f64::INFINITY;
        }
        let u = self.body_axes(w_from_body);
        let mut explained = 0.0;
        for p in 0..self.points {
            let (a, b) = self.normal_system(p, w_from_body, &u);
            let x = solve3(&a, &b);
            explained += b.dot(&x);
        }
        (self.constant - explained).max(0.0)
    }

    /// The shape of eq. 8 and the error of eq. 10 for the rotations `w_from_body[i]`.
    pub fn solve(&self, w_from_body: &[Matrix3<f64>]) -> ShapeSolve {
        if w_from_body.len() != self.frames.len() {
            return ShapeSolve {
                shape: vec![Vector3::zeros(); self.points],
                cost: f64::INFINITY,
            };
        }
        let u = self.body_axes(w_from_body);
        let mut explained = 0.0;
        let shape = (0..self.points)
            .map(|p| {
                let (a, b) = self.normal_system(p, w_from_body, &u);
                let x = solve3(&a, &b);
                explained += b.dot(&x);
                x
            })
            .collect();
        ShapeSolve {
            shape,
            cost: (self.constant - explained).max(0.0),
        }
    }

    /// `u_i = R_iᵀ z_i`: every camera axis in the body frame.
    fn body_axes(&self, w_from_body: &[Matrix3<f64>]) -> Vec<Vector3<f64>> {
        self.frames
            .iter()
            .zip(w_from_body)
            .map(|(f, r)| r.tr_mul(&f.axis_in_w))
            .collect()
    }

    fn normal_system(
        &self,
        p: usize,
        w_from_body: &[Matrix3<f64>],
        u: &[Vector3<f64>],
    ) -> (Matrix3<f64>, Vector3<f64>) {
        let mut a = Matrix3::zeros();
        let mut b = Vector3::zeros();
        for s in &self.sightings[self.start[p]..self.start[p + 1]] {
            let ui = u[s.frame];
            a -= (s.weight * ui) * ui.transpose();
            a[(0, 0)] += s.weight;
            a[(1, 1)] += s.weight;
            a[(2, 2)] += s.weight;
            b += s.weight * w_from_body[s.frame].tr_mul(&s.g_in_w);
        }
        (a, b)
    }
}

/// Solves the symmetric positive semi-definite 3 × 3 system, ridge-regularized when singular.
fn solve3(a: &Matrix3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
    let tr = a.trace();
    if tr.is_nan() || tr <= 0.0 {
        return Vector3::zeros();
    }
    if let Some(ch) = a.cholesky() {
        let x = ch.solve(b);
        // Cholesky of a nearly singular system succeeds with a huge solution; fall back.
        if x.iter().all(|v| v.is_finite()) && a.determinant() > 1e-12 * tr * tr * tr {
            return x;
        }
    }
    let reg = a + Matrix3::identity() * (RIDGE * tr);
    reg.cholesky()
        .map(|ch| ch.solve(b))
        .unwrap_or_else(Vector3::zeros)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    /// Random-ish but fixed rotation set and shape; the solve must recover the shape exactly.
    #[test]
    fn recovers_the_shape_from_exact_scaled_orthographic_data() {
        let frames: Vec<OrthoFrame> = (0..6)
            .map(|i| {
                let t = i as f64 * 0.4;
                OrthoFrame {
                    axis_in_w: Vector3::new(t.cos(), t.sin(), 0.3).normalize(),
                }
            })
            .collect();
        let rots: Vec<Matrix3<f64>> = (0..6)
            .map(|i| *Rotation3::from_axis_angle(&Vector3::y_axis(), 0.1 * i as f64).matrix())
            .collect();
        let shape: Vec<Vector3<f64>> = (0..5)
            .map(|p| Vector3::new(p as f64, (p * p) as f64 * 0.3 - 1.0, 2.0 - p as f64 * 0.7))
            .collect();
        let mut sightings = vec![];
        for (p, x) in shape.iter().enumerate() {
            for (f, fr) in frames.iter().enumerate() {
                if (p + f) % 3 == 0 {
                    continue; // missing data
                }
                let q = rots[f] * x;
                let g = q - fr.axis_in_w * fr.axis_in_w.dot(&q);
                sightings.push(OrthoSighting {
                    frame: f,
                    point: p,
                    g_in_w: g,
                    weight: 4.0,
                });
            }
        }
        let ortho = ScaledOrtho::new(frames, shape.len(), sightings).unwrap();
        let s = ortho.solve(&rots);
        for (p, x) in shape.iter().enumerate() {
            assert!(
                (s.shape[p] - x).norm() < 1e-8,
                "point {p}: {:?} vs {x:?}",
                s.shape[p]
            );
        }
        assert!(s.cost < 1e-9, "cost {}", s.cost);
        assert!((ortho.cost(&rots) - s.cost).abs() < 1e-9);
        // A wrong rotation set explains the data worse.
        let wrong: Vec<Matrix3<f64>> = (0..6)
            .map(|i| *Rotation3::from_axis_angle(&Vector3::x_axis(), 0.2 * i as f64).matrix())
            .collect();
        assert!(ortho.cost(&wrong) > 1e-3);
    }

    #[test]
    fn a_point_seen_once_lies_on_its_ray_nearest_the_center() {
        let frames = vec![OrthoFrame {
            axis_in_w: Vector3::z(),
        }];
        let sightings = vec![OrthoSighting {
            frame: 0,
            point: 0,
            g_in_w: Vector3::new(1.0, -2.0, 0.0),
            weight: 1.0,
        }];
        let ortho = ScaledOrtho::new(frames, 1, sightings).unwrap();
        let s = ortho.solve(&[Matrix3::identity()]);
        assert!((s.shape[0] - Vector3::new(1.0, -2.0, 0.0)).norm() < 1e-6);
        assert!(s.cost.is_finite());
    }

    #[test]
    fn bad_input_is_an_error() {
        let frames = vec![OrthoFrame {
            axis_in_w: Vector3::z(),
        }];
        let s = OrthoSighting {
            frame: 1,
            point: 0,
            g_in_w: Vector3::zeros(),
            weight: 1.0,
        };
        assert!(matches!(
            ScaledOrtho::new(frames.clone(), 1, vec![s]),
            Err(ScaledOrthoError::OutOfRange { .. })
        ));
        let s = OrthoSighting {
            frame: 0,
            point: 0,
            g_in_w: Vector3::new(f64::NAN, 0.0, 0.0),
            weight: 1.0,
        };
        assert!(matches!(
            ScaledOrtho::new(frames, 1, vec![s]),
            Err(ScaledOrthoError::NotFinite { .. })
        ));
        let bad = vec![OrthoFrame {
            axis_in_w: Vector3::new(0.0, 0.0, 2.0),
        }];
        assert!(matches!(
            ScaledOrtho::new(bad, 0, vec![]),
            Err(ScaledOrthoError::BadAxis { .. })
        ));
    }
}
