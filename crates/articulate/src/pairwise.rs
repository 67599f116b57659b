//! Pairwise joint fits of one tree edge from the two rigid bodies' poses.
//!
//! * [`fit_revolute`]: the revolute model `R_i^{p,c} ≈ M_i = Rot(â_p, φ_i) R_0` (the child's
//!   axis `â_c = R_0ᵀ â_p` is aligned to the parent's, then turned by φ_i), fitted by
//!   Levenberg-Marquardt to `Σ ‖R_i − M_i‖²_F + λ Σ (φ_{i+1} − 2φ_i + φ_{i−1})²` over every frame
//!   (frames without both bodies only feel the constant-rate prior, so their angles are
//!   interpolated and extrapolated linearly). Initialized from the logarithms of the relative
//!   rotations with respect to a reference frame: `log(R_i R_refᵀ) = (φ_i − φ_ref) â_p`, so the
//!   axis is the dominant eigenvector of `Σ v_i v_iᵀ` and `φ_i = v_i · â_p`.
//! * [`joint_location`]: seed 001 eq. 20 with a ridge:
//!   `min Σ ‖(R_i^p J_p + T_i^p) − (R_i^c J_c + T_i^c)‖² + λb (‖J_p‖² + ‖J_c‖²)`, a 6 × 6 linear
//!   solve.
//! * [`fit_prismatic`] and [`fit_rigid`]: constant rotation with a translation along one axis,
//!   or constant relative pose, in closed form; [`bic`] scores the three (Sturm et al. 2011).

use crate::lm::{LeastSquares, minimize};
use crate::so3::{d_rot_d_axis, exp, log, mean_rotation, rot_about, skew, tangent_basis};
use asfm_types::geom::{Iso3, Rot3, V3};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, SMatrix, Vector6};

/// The two bodies' poses over their common frames.
#[derive(Debug, Clone)]
pub struct EdgeData {
    /// Common frames, increasing.
    pub frames: Vec<usize>,
    /// `w_from_parent` at each common frame.
    pub w_from_parent: Vec<Iso3>,
    /// `w_from_child` at each common frame.
    pub w_from_child: Vec<Iso3>,
    /// Total number of frames F.
    pub total_frames: usize,
}

impl EdgeData {
    /// The relative poses `parent_from_child` at the common frames.
    pub fn relative(&self) -> Vec<Iso3> {
        self.w_from_parent
            .iter()
            .zip(&self.w_from_child)
            .map(|(p, c)| p.inverse() * c)
            .collect()
    }
}

/// A fitted revolute joint in the two bodies' frames.
#[derive(Debug, Clone)]
pub struct RevoluteFit {
    /// Unit axis in the parent body frame.
    pub axis_in_parent: V3,
    /// The rotation at φ = 0: `M(φ) = Rot(axis_in_parent, φ) r0`.
    pub r0: Rot3,
    /// Angle at every frame (radians, φ = 0 at the reference frame).
    pub angles: Vec<f64>,
    /// The frame where φ = 0.
    pub ref_frame: usize,
    /// Joint location `J_p` in the parent body frame (eq. 20).
    pub location_in_parent: V3,
    /// Joint location `J_c` in the child body frame (eq. 20).
    pub location_in_child: V3,
    /// max − min of the angles at the common frames.
    pub range: f64,
}

/// A fitted prismatic joint: `parent_from_child_i = T(t0 + d_i a) R0`.
#[derive(Debug, Clone)]
pub struct PrismaticFit {
    /// Unit axis in the parent body frame.
    pub axis_in_parent: V3,
    /// Constant relative rotation.
    pub r0: Rot3,
    /// Relative translation at d = 0.
    pub t0: V3,
    /// Displacement at every frame (units, 0 at the reference frame).
    pub displacements: Vec<f64>,
    /// The frame where d = 0.
    pub ref_frame: usize,
    /// max − min of the displacements at the common frames.
    pub range: f64,
}

/// A fitted rigid link: constant `parent_from_child`.
#[derive(Debug, Clone)]
pub struct RigidFit {
    /// The mean relative pose.
    pub parent_from_child: Iso3,
}

/// Param of the revolute fit problem: axis, R0, angles at every frame.
#[derive(Debug, Clone)]
struct RevParam {
    axis: V3,
    r0: Rot3,
    angles: Vec<f64>,
}

struct RevProblem {
    /// (frame, R^{p,c}) at the common frames.
    rel: Vec<(usize, Matrix3<f64>)>,
    frames: usize,
    sqrt_lambda: f64,
}

impl RevProblem {
    fn model(x: &RevParam, f: usize) -> Matrix3<f64> {
        rot_about(&x.axis, x.angles[f]) * x.r0.to_rotation_matrix().into_inner()
    }
}

impl LeastSquares for RevProblem {
    type Param = RevParam;
    type Linear = (DMatrix<f64>, DVector<f64>);

    fn cost(&self, x: &RevParam) -> f64 {
        let data: f64 = self
            .rel
            .iter()
            .map(|(f, r)| (r - Self::model(x, *f)).norm_squared())
            .sum();
        let smooth: f64 = (1..self.frames.saturating_sub(1))
            .map(|i| {
                (self.sqrt_lambda * (x.angles[i + 1] - 2.0 * x.angles[i] + x.angles[i - 1])).powi(2)
            })
            .sum();
        data + smooth
    }

    fn linearize(&self, x: &RevParam) -> Self::Linear {
        let n = 4 + self.frames;
        let mut h = DMatrix::zeros(n, n);
        let mut g = DVector::zeros(n);
        let b = tangent_basis(&x.axis);
        let r0 = x.r0.to_rotation_matrix().into_inner();
        let ka = skew(&x.axis);
        for (f, r) in &self.rel {
            let phi = x.angles[*f];
            let rot = rot_about(&x.axis, phi);
            let m = rot * r0;
            let res = r - m;
            // Columns: d(residual) = −dM.
            let cols: [Matrix3<f64>; 5] = [
                -(d_rot_d_axis(&x.axis, &b[0], phi) * r0),
                -(d_rot_d_axis(&x.axis, &b[1], phi) * r0),
                -(rot * skew(&b[0]) * r0),
                -(rot * skew(&b[1]) * r0),
                -(ka * m),
            ];
            let idx = [0, 1, 2, 3, 4 + f];
            for a in 0..5 {
                g[idx[a]] += cols[a].dot(&res);
                for c in 0..5 {
                    h[(idx[a], idx[c])] += cols[a].dot(&cols[c]);
                }
            }
        }
        let s = self.sqrt_lambda;
        for i in 1..self.frames.saturating_sub(1) {
            let idx = [4 + i - 1, 4 + i, 4 + i + 1];
            let coef = [s, -2.0 * s, s];
            let res = s * (x.angles[i + 1] - 2.0 * x.angles[i] + x.angles[i - 1]);
            for a in 0..3 {
                g[idx[a]] += coef[a] * res;
                for c in 0..3 {
                    h[(idx[a], idx[c])] += coef[a] * coef[c];
                }
            }
        }
        (h, g)
    }

    fn solve(&self, x: &RevParam, lin: &Self::Linear, mu: f64) -> Option<RevParam> {
        let (h, g) = lin;
        let mut hd = h.clone();
        for i in 0..hd.nrows() {
            hd[(i, i)] += mu * h[(i, i)].max(1e-9);
        }
        let d = hd.cholesky()?.solve(&(-g));
        let b = tangent_basis(&x.axis);
        let axis = (x.axis + b[0] * d[0] + b[1] * d[1]).normalize();
        let r0 = exp(&(b[0] * d[2] + b[1] * d[3])) * x.r0;
        let angles = x
            .angles
            .iter()
            .enumerate()
            .map(|(i, a)| a + d[4 + i])
            .collect();
        Some(RevParam { axis, r0, angles })
    }
}

/// Linear interpolation of values known at `frames` onto `0..total`, extrapolated with the
/// first-to-last slope.
fn fill_frames(frames: &[usize], values: &[f64], total: usize) -> Vec<f64> {
    let mut out = vec![0.0; total];
    let (Some(&f0), Some(&f1)) = (frames.first(), frames.last()) else {
        return out;
    };
    let v0 = values[0];
    let v1 = values[values.len() - 1];
    let slope = if f1 > f0 {
        (v1 - v0) / (f1 - f0) as f64
    } else {
        0.0
    };
    let mut k = 0;
    for (f, o) in out.iter_mut().enumerate() {
        if f <= f0 {
            *o = v0 + slope * (f as f64 - f0 as f64);
        } else if f >= f1 {
            *o = v1 + slope * (f as f64 - f1 as f64);
        } else {
            while frames[k + 1] < f {
                k += 1;
            }
            let (fa, fb) = (frames[k], frames[k + 1]);
            let t = (f - fa) as f64 / (fb - fa) as f64;
            *o = values[k] + t * (values[k + 1] - values[k]);
        }
    }
    out
}

fn dominant_direction(vs: &[V3]) -> V3 {
    let mut s = Matrix3::zeros();
    for v in vs {
        s += v * v.transpose();
    }
    asfm_types::geom::principal_direction(&s).unwrap_or_else(V3::z)
}

/// Range (max − min) of `values` at `frames`.
pub fn range_at(values: &[f64], frames: &[usize]) -> f64 {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for &f in frames {
        lo = lo.min(values[f]);
        hi = hi.max(values[f]);
    }
    if hi >= lo { hi - lo } else { 0.0 }
}

/// Fits the revolute model to an edge (needs ≥ 2 common frames). `lambda` weights the
/// constant-rate prior, `ridge` is λb per common frame of eq. 20.
pub fn fit_revolute(
    data: &EdgeData,
    lambda: f64,
    ridge: f64,
    max_iters: u64,
    tolerance: f64,
) -> Result<RevoluteFit, String> {
    let n = data.frames.len();
    if n < 2 {
        return Err(format!("{n} common frames; the revolute fit needs 2"));
    }
    let rel = data.relative();
    let mid = n / 2;
    let r_ref = rel[mid].rotation;
    let logs: Vec<V3> = rel
        .iter()
        .map(|r| log(&(r.rotation * r_ref.inverse())))
        .collect();
    let mut axis = dominant_direction(&logs);
    let mut phis: Vec<f64> = logs.iter().map(|v| v.dot(&axis)).collect();
    if phis[n - 1] < phis[0] {
        axis = -axis;
        phis.iter_mut().for_each(|p| *p = -*p);
    }
    let x0 = RevParam {
        axis,
        r0: r_ref,
        angles: fill_frames(&data.frames, &phis, data.total_frames),
    };
    let problem = RevProblem {
        rel: data
            .frames
            .iter()
            .zip(&rel)
            .map(|(f, r)| (*f, r.rotation.to_rotation_matrix().into_inner()))
            .collect(),
        frames: data.total_frames,
        sqrt_lambda: lambda.sqrt(),
    };
    let (x, _, _) = minimize(&problem, x0, max_iters, tolerance)?;
    // Re-anchor φ = 0 at the reference frame (the prior leaves the offset free).
    let ref_frame = data.frames[mid];
    let offset = x.angles[ref_frame];
    let axis_q = nalgebra::Unit::new_normalize(x.axis);
    let r0 = Rot3::from_axis_angle(&axis_q, offset) * x.r0;
    let angles: Vec<f64> = x.angles.iter().map(|a| a - offset).collect();
    let (jp, jc) = joint_location(data, ridge);
    Ok(RevoluteFit {
        axis_in_parent: x.axis,
        r0,
        range: range_at(&angles, &data.frames),
        angles,
        ref_frame,
        location_in_parent: jp,
        location_in_child: jc,
    })
}

/// Seed 001 eq. 20 with a ridge `λb (‖J_p‖² + ‖J_c‖²)`, `λb = ridge × common frames`:
/// the joint location in the parent and child body frames.
pub fn joint_location(data: &EdgeData, ridge: f64) -> (V3, V3) {
    let mut h = Matrix6::<f64>::zeros();
    let mut g = Vector6::<f64>::zeros();
    for (p, c) in data.w_from_parent.iter().zip(&data.w_from_child) {
        let mut a = SMatrix::<f64, 3, 6>::zeros();
        a.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&p.rotation.to_rotation_matrix().into_inner());
        a.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(-c.rotation.to_rotation_matrix().into_inner()));
        let b = c.translation.vector - p.translation.vector;
        h += a.transpose() * a;
        g += a.transpose() * b;
    }
    let lb = ridge * data.frames.len() as f64;
    for i in 0..6 {
        h[(i, i)] += lb.max(1e-12);
    }
    let x = h
        .cholesky()
        .map(|c| c.solve(&g))
        .unwrap_or_else(Vector6::zeros);
    (V3::new(x[0], x[1], x[2]), V3::new(x[3], x[4], x[5]))
}

/// Fits the prismatic model in closed form (mean rotation; translation line by PCA).
pub fn fit_prismatic(data: &EdgeData) -> Result<PrismaticFit, String> {
    let n = data.frames.len();
    if n < 2 {
        return Err(format!("{n} common frames; the prismatic fit needs 2"));
    }
    let rel = data.relative();
    let rots: Vec<Rot3> = rel.iter().map(|r| r.rotation).collect();
    let r0 = mean_rotation(&rots).ok_or("no rotations")?;
    let ts: Vec<V3> = rel.iter().map(|r| r.translation.vector).collect();
    let mid = n / 2;
    let mean = ts.iter().fold(V3::zeros(), |a, t| a + t) / n as f64;
    let centered: Vec<V3> = ts.iter().map(|t| t - mean).collect();
    let mut axis = dominant_direction(&centered);
    let mut d: Vec<f64> = centered.iter().map(|v| v.dot(&axis)).collect();
    if d[n - 1] < d[0] {
        axis = -axis;
        d.iter_mut().for_each(|x| *x = -*x);
    }
    let dref = d[mid];
    d.iter_mut().for_each(|x| *x -= dref);
    let t0 = mean + axis * dref;
    let displacements = fill_frames(&data.frames, &d, data.total_frames);
    Ok(PrismaticFit {
        axis_in_parent: axis,
        r0,
        t0,
        range: range_at(&displacements, &data.frames),
        displacements,
        ref_frame: data.frames[mid],
    })
}

/// Fits the rigid model (mean relative pose).
pub fn fit_rigid(data: &EdgeData) -> Result<RigidFit, String> {
    let rel = data.relative();
    let parent_from_child = crate::so3::mean_pose(&rel).ok_or("no common frames")?;
    Ok(RigidFit { parent_from_child })
}

/// The scores of the three joint types on one edge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BicScores {
    /// Rigid.
    pub rigid: f64,
    /// Revolute.
    pub revolute: f64,
    /// Prismatic.
    pub prismatic: f64,
    /// Noise of the relative rotation, radians (from third differences).
    pub sigma_rot: f64,
    /// Noise of the relative translation, units.
    pub sigma_trans: f64,
}

/// Noise of a sequence of relative poses from third differences over runs of four
/// consecutive frames (a third difference of white noise has variance 20 σ²; smooth motion
/// contributes almost nothing). Floors keep noise-free data finite.
pub fn pose_noise(data: &EdgeData, floor_rot: f64, floor_trans: f64) -> (f64, f64) {
    let rel = data.relative();
    let f = &data.frames;
    let (mut sr, mut st, mut k) = (0.0, 0.0, 0usize);
    for i in 0..rel.len().saturating_sub(3) {
        if f[i + 3] != f[i] + 3 {
            continue;
        }
        let w: Vec<V3> = (0..3)
            .map(|j| log(&(rel[i + j + 1].rotation * rel[i + j].rotation.inverse())))
            .collect();
        sr += (w[2] - w[1] * 2.0 + w[0]).norm_squared();
        let t: Vec<V3> = (0..4).map(|j| rel[i + j].translation.vector).collect();
        st += (t[3] - t[2] * 3.0 + t[1] * 3.0 - t[0]).norm_squared();
        k += 1;
    }
    if k == 0 {
        return (floor_rot, floor_trans);
    }
    let d = 60.0 * k as f64;
    (
        (sr / d).sqrt().max(floor_rot),
        (st / d).sqrt().max(floor_trans),
    )
}

/// BIC = χ² + k ln n of the three models on the relative poses, with χ² from the rotation
/// (log) and translation residuals scaled by the noise of [`pose_noise`], n = 6 × common
/// frames, and k = 6 (rigid), 9 + n_f (revolute), 7 + n_f (prismatic) with n_f common frames.
pub fn bic(
    data: &EdgeData,
    rev: &RevoluteFit,
    pri: &PrismaticFit,
    rig: &RigidFit,
    floor_rot: f64,
    floor_trans: f64,
) -> BicScores {
    let (sr, st) = pose_noise(data, floor_rot, floor_trans);
    let rel = data.relative();
    let nf = data.frames.len() as f64;
    let ln_n = (6.0 * nf).ln();
    let chi = |er: V3, et: V3| er.norm_squared() / (sr * sr) + et.norm_squared() / (st * st);
    let mut c_rig = 0.0;
    let mut c_rev = 0.0;
    let mut c_pri = 0.0;
    let axis_q = nalgebra::Unit::new_normalize(rev.axis_in_parent);
    for (k, r) in rel.iter().enumerate() {
        let f = data.frames[k];
        let t = r.translation.vector;
        let g = &rig.parent_from_child;
        c_rig += chi(
            log(&(g.rotation.inverse() * r.rotation)),
            t - g.translation.vector,
        );
        let m = Rot3::from_axis_angle(&axis_q, rev.angles[f]) * rev.r0;
        let t_rev = rev.location_in_parent - m * rev.location_in_child;
        c_rev += chi(log(&(m.inverse() * r.rotation)), t - t_rev);
        let t_pri = pri.t0 + pri.axis_in_parent * pri.displacements[f];
        c_pri += chi(log(&(pri.r0.inverse() * r.rotation)), t - t_pri);
    }
    BicScores {
        rigid: c_rig + 6.0 * ln_n,
        revolute: c_rev + (9.0 + nf) * ln_n,
        prismatic: c_pri + (7.0 + nf) * ln_n,
        sigma_rot: sr,
        sigma_trans: st,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, Unit};

    fn revolute_edge(noise: f64) -> (EdgeData, V3, V3, V3) {
        let axis_p = V3::new(0.2, 1.0, 0.1).normalize();
        let jp = V3::new(0.5, 1.5, -0.2);
        let jc = V3::new(-0.3, -1.0, 0.4);
        let r0 = exp(&V3::new(0.3, -0.2, 0.5));
        let frames: Vec<usize> = (0..40).filter(|f| f % 7 != 3).collect();
        let mut wp = Vec::new();
        let mut wc = Vec::new();
        for &f in &frames {
            let phi = -1.0 + 0.05 * f as f64;
            let w_from_p = Iso3::from_parts(
                Translation3::new(1.0, 2.0, 3.0 + 0.01 * f as f64),
                exp(&V3::new(0.01 * f as f64, 0.1, -0.2)),
            );
            let p_from_c = Translation3::from(jp)
                * Rot3::from_axis_angle(&Unit::new_normalize(axis_p), phi)
                * r0
                * Translation3::from(-jc);
            let n = exp(&V3::new(
                noise * ((f * 7) % 5) as f64 - 2.0 * noise,
                0.0,
                noise,
            ));
            wp.push(w_from_p);
            wc.push(w_from_p * p_from_c * Iso3::from_parts(Translation3::identity(), n));
        }
        let data = EdgeData {
            frames,
            w_from_parent: wp,
            w_from_child: wc,
            total_frames: 40,
        };
        (data, axis_p, jp, jc)
    }

    #[test]
    fn revolute_fit_recovers_axis_angles_and_location_line() {
        let (data, axis, jp, _) = revolute_edge(0.0);
        let fit = fit_revolute(&data, 1.0, 1e-6, 100, 1e-14).unwrap();
        let err = fit.axis_in_parent.dot(&axis).clamp(-1.0, 1.0).acos();
        assert!(err < 1e-6, "axis error {err} rad");
        // Rate 0.05 rad per frame, also in frames 3, 10, ... that no body saw.
        for f in 1..40 {
            let rate = fit.angles[f] - fit.angles[f - 1];
            assert!((rate - 0.05).abs() < 1e-5, "frame {f}: rate {rate}");
        }
        let off = fit.location_in_parent - jp;
        let dist = (off - axis * off.dot(&axis)).norm();
        assert!(dist < 1e-4, "location {dist} units off the axis line");
    }

    #[test]
    fn bic_prefers_revolute_for_a_turning_edge_and_rigid_for_a_still_one() {
        let (data, ..) = revolute_edge(1e-4);
        let rev = fit_revolute(&data, 1.0, 1e-6, 100, 1e-12).unwrap();
        let pri = fit_prismatic(&data).unwrap();
        let rig = fit_rigid(&data).unwrap();
        let s = bic(&data, &rev, &pri, &rig, 1e-5, 1e-5);
        assert!(s.revolute < s.prismatic && s.revolute < s.rigid, "{s:?}");
        // A still edge with noise.
        let mut still = data.clone();
        for (k, c) in still.w_from_child.iter_mut().enumerate() {
            let n = exp(&V3::new(
                1e-3 * (k as f64 * 1.7).sin(),
                1e-3 * (k as f64 * 2.3).cos(),
                0.0,
            ));
            *c = still.w_from_parent[k] * Iso3::from_parts(Translation3::new(0.0, 1.0, 0.0), n);
        }
        let rev = fit_revolute(&still, 1.0, 1e-6, 100, 1e-12).unwrap();
        let pri = fit_prismatic(&still).unwrap();
        let rig = fit_rigid(&still).unwrap();
        let s = bic(&still, &rev, &pri, &rig, 1e-5, 1e-5);
        assert!(s.rigid < s.revolute && s.rigid < s.prismatic, "{s:?}");
    }
}
