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
pub(crate) fn residual_and_jacobian(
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

/// One candidate's share of the joint test of a patch against a common rigid motion.
///
/// A patch of points that all move with one part follows, to first order about their static
/// triangulations `S_i`, `S_i(t) = S_i + δ_i + a(t) × (S_i − c) + b(t)`, with `a`, `b`
/// polynomials `Σ_{j=1..d} P_j(x(t)) (a_j, b_j)` in the time `x(t)` mapped onto [−1, 1] over
/// the whole sequence (a polynomial of degree d restricted to a track's own span is one again,
/// so every point's share is computed once). Eliminating each point's own `δ_i` (its
/// Gauss-Newton correction as a fixed point) leaves `N_i = G_iᵀ Q_i G_i`, `b_i = G_iᵀ Q_i r_i`,
/// with `G_i` the 2n × 6d design of the common motion, `r_i` the reprojection residuals and
/// `Q_i` the projector off the columns of `J_i` (the 2n × 3 Jacobians). The patch's statistic
/// is `Λ = (Σ b_i)ᵀ (Σ N_i)⁺ (Σ b_i) / σ²`, χ² with rank(Σ N_i) ≤ 6d degrees of freedom when
/// all its points are fixed: small, consistent misfits of many points add up coherently
/// while the degrees of freedom stay those of one motion.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidShare {
    /// `G_iᵀ Q_i G_i`, 6d × 6d, pixels² per unit².
    pub normal: DMatrix<f64>,
    /// `G_iᵀ Q_i r_i`, 6d, pixels² per unit.
    pub rhs: DVector<f64>,
}

/// The share of one track `(frames, uvs)` triangulated at `p_in_w` in the rigid-motion test of
/// a patch (see [`RigidShare`]); `center` is the reference point c of the rotations (any fixed
/// point: the statistic does not depend on it; a nearby one keeps the system well scaled) and
/// `t_range` the time span of the whole sequence. `None` when a sighting is behind its camera.
#[allow(clippy::too_many_arguments)]
pub fn rigid_share(
    p_in_w: &P3,
    frames: &[usize],
    uvs: &[[f64; 2]],
    cams: &[Camera],
    times_s: &[f64],
    t_range: (f64, f64),
    degree: usize,
    center: &P3,
) -> Option<RigidShare> {
    let n = frames.len();
    let time = |f: usize| times_s.get(f).copied().unwrap_or(f as f64);
    let span = t_range.1 - t_range.0;
    let arm = p_in_w - center;
    // d(a × arm)/da = −[arm]×.
    let minus_cross = nalgebra::Matrix3::new(
        0.0, arm.z, -arm.y, //
        -arm.z, 0.0, arm.x, //
        arm.y, -arm.x, 0.0,
    );
    let mut residual = DVector::zeros(2 * n);
    let mut jac = DMatrix::zeros(2 * n, 3);
    let mut design = DMatrix::zeros(2 * n, 6 * degree);
    for (k, (&f, &uv)) in frames.iter().zip(uvs).enumerate() {
        let (r, jacobian) = residual_and_jacobian(&cams[f], p_in_w, uv)?;
        residual.rows_mut(2 * k, 2).copy_from(&r);
        jac.view_mut((2 * k, 0), (2, 3)).copy_from(&jacobian);
        let x = if span > 0.0 {
            2.0 * (time(f) - t_range.0) / span - 1.0
        } else {
            0.0
        };
        let j_rot = jacobian * minus_cross;
        for (j, p_j) in legendre(x, degree).into_iter().enumerate() {
            design
                .view_mut((2 * k, 6 * j), (2, 3))
                .copy_from(&(j_rot * p_j));
            design
                .view_mut((2 * k, 6 * j + 3), (2, 3))
                .copy_from(&(jacobian * p_j));
        }
    }
    // Q = I − J (JᵀJ)⁻¹ Jᵀ applied through the 3 × 3 normal matrix of J.
    let jtj = jac.transpose() * &jac;
    let jtj_inv = jtj.try_inverse()?;
    let jt_g = jac.transpose() * &design;
    let jt_r = jac.transpose() * &residual;
    let normal = design.transpose() * &design - jt_g.transpose() * &jtj_inv * &jt_g;
    let rhs = design.transpose() * &residual - jt_g.transpose() * &jtj_inv * &jt_r;
    Some(RigidShare { normal, rhs })
}

/// The joint statistic of a patch, `Λ = bᵀ N⁺ b / σ²` with `N = Σ N_i`, `b = Σ b_i`, and its
/// degrees of freedom (the numerical rank of N: eigenvalues above 10⁻⁹ of the largest).
pub fn patch_statistic(shares: &[&RigidShare], noise_px: f64) -> (f64, usize) {
    let Some((normal, rhs)) = pooled(shares) else {
        return (0.0, 0);
    };
    let eig = normal.symmetric_eigen();
    let largest = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
    if largest <= 0.0 {
        return (0.0, 0);
    }
    let mut statistic = 0.0;
    let mut rank = 0;
    for (i, &l) in eig.eigenvalues.iter().enumerate() {
        if l > 1e-9 * largest {
            let c = eig.eigenvectors.column(i).dot(&rhs);
            statistic += c * c / l;
            rank += 1;
        }
    }
    (statistic / (noise_px * noise_px), rank)
}

/// The patch decision for one candidate with share `own` and its neighbours' `others`:
/// moving when (1) the whole patch shows a common rigid motion, `Λ ≥ χ²_{1−α}(rank)`
/// ([`patch_statistic`]), and (2) its own track leans toward the motion the *others* show,
/// `m̂ = N₋⁺ b₋`: its evidence along it ([`follows`]) is positive. (2) keeps most fixed
/// points next to a moving patch fixed (their evidence along m̂ is noise around 0, while that of
/// a point moving with the patch is about `√(m̂ᵀ N_own m̂) / σ`). Measured against
/// alternatives (a positive drop of the residual sum, or evidence above 1-3): docs/method/rayspace.md.
pub fn moves_with_patch(own: &RigidShare, others: &[&RigidShare], noise_px: f64, z: f64) -> bool {
    let mut all = Vec::with_capacity(others.len() + 1);
    all.push(own);
    all.extend_from_slice(others);
    let (statistic, rank) = patch_statistic(&all, noise_px);
    if rank == 0 || statistic < chi2_quantile(rank as f64, z) {
        return false;
    }
    if others.is_empty() {
        return true;
    }
    follows(own, others, noise_px) > 0.0
}

/// How strongly the track of `own` follows the common motion of `others`: the motion
/// `m̂ = N₋⁺ b₋` is estimated from the others alone, and the statistic is own's evidence along
/// it, `m̂ᵀ b_own / (σ √(m̂ᵀ N_own m̂))`, standard normal when own is fixed (its noise is
/// independent of m̂), about `√(m̂ᵀ N_own m̂) / σ` when it moves with the others. 0 when
/// the motion does not reach own's track.
pub fn follows(own: &RigidShare, others: &[&RigidShare], noise_px: f64) -> f64 {
    follow_evidence(own, others, noise_px).z
}

/// Own's evidence along the motion of the others ([`follows`]) and what a point moving with
/// them would show.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowEvidence {
    /// `z = m̂ᵀ b_own / (σ √(m̂ᵀ N_own m̂))`: N(0, 1) when own is fixed.
    pub z: f64,
    /// `s = √(m̂ᵀ N_own m̂) / σ`: the mean of z when own moves exactly as m̂ says, i.e. how
    /// many σ the others' motion would show in own's track.
    pub s: f64,
    /// The standard deviation of z when own moves as the others do, `√(1 + v)`: m̂ is itself
    /// estimated (covariance `σ² N₋⁺`), which adds `v = wᵀ N₋⁺ w / (m̂ᵀ N_own m̂)` with
    /// `w = N_own m̂` to the unit variance of own's noise (first order). ≥ 1.
    pub spread: f64,
}

impl FollowEvidence {
    /// Whether own's track is consistent with moving as the others do: "moves with them"
    /// (z ~ N(s, spread²)) is not rejected at the one-sided normal quantile `z_alpha`,
    /// `z > s − z_alpha · spread`. A fixed point next to a patch whose motion it would show
    /// clearly (s well above 2 z_alpha · spread) fails it with probability ≈ 1; a point too
    /// little reached by the motion to tell (small s) passes.
    pub fn consistent_with_moving(&self, z_alpha: f64) -> bool {
        self.z > self.s - z_alpha * self.spread
    }

    /// Whether own's track is consistent with standing still: "fixed" (z ~ N(0, 1)) is not
    /// rejected at the one-sided normal quantile `z_alpha`, `z < z_alpha`.
    pub fn consistent_with_fixed(&self, z_alpha: f64) -> bool {
        self.z < z_alpha
    }
}

/// [`follows`] with the sensitivity `s` (see [`FollowEvidence`]); z = s = 0 when the motion
/// does not reach own's track.
pub fn follow_evidence(own: &RigidShare, others: &[&RigidShare], noise_px: f64) -> FollowEvidence {
    let none = FollowEvidence {
        z: 0.0,
        s: 0.0,
        spread: 1.0,
    };
    let Some((normal, rhs)) = pooled(others) else {
        return none;
    };
    let eig = normal.symmetric_eigen();
    let motion = pseudo_apply(&eig, &rhs);
    let reach = &own.normal * &motion;
    let sensitivity = reach.dot(&motion);
    if sensitivity <= 0.0 {
        return none;
    }
    FollowEvidence {
        z: motion.dot(&own.rhs) / (noise_px * sensitivity.sqrt()),
        s: sensitivity.sqrt() / noise_px,
        spread: (1.0 + reach.dot(&pseudo_apply(&eig, &reach)) / sensitivity).sqrt(),
    }
}

/// `N = Σ N_i` and `b = Σ b_i` of a group of shares, summed in order; `None` for no shares.
fn pooled(shares: &[&RigidShare]) -> Option<(DMatrix<f64>, DVector<f64>)> {
    let (first, rest) = shares.split_first()?;
    let mut normal = first.normal.clone();
    let mut rhs = first.rhs.clone();
    for s in rest {
        normal += &s.normal;
        rhs += &s.rhs;
    }
    Some((normal, rhs))
}

/// `N⁺ b` from the eigendecomposition of a symmetric positive semi-definite N (eigenvalues
/// below 10⁻⁹ of the largest dropped).
fn pseudo_apply(
    eig: &nalgebra::linalg::SymmetricEigen<f64, nalgebra::Dyn>,
    rhs: &DVector<f64>,
) -> DVector<f64> {
    let largest = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
    let mut out = DVector::zeros(rhs.len());
    if largest <= 0.0 {
        return out;
    }
    for (i, &l) in eig.eigenvalues.iter().enumerate() {
        if l > 1e-9 * largest {
            let v = eig.eigenvectors.column(i);
            out += v * (v.dot(rhs) / l);
        }
    }
    out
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
