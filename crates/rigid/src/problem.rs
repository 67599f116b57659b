//! The least-squares problem of one body (seed 001 eq. 5, squared): data, parameters,
//! residuals, analytic Jacobians and the damped normal equations (Schur and dense).

use crate::so3;
use asfm_types::geom::V3;
use asfm_types::{Camera, FrameIdx, PointIdx};
use nalgebra::{
    DMatrix, DVector, Matrix3, Matrix6, Matrix6x3, SMatrix, UnitQuaternion, Vector3, Vector6,
};

/// Smallest depth (model units) a point may have in front of a camera.
pub(crate) const MIN_DEPTH: f64 = 1e-6;

/// 2 × 3 matrix.
pub(crate) type M23 = SMatrix<f64, 2, 3>;
/// 2 × 6 matrix.
pub(crate) type M26 = SMatrix<f64, 2, 6>;

/// The known pinhole camera of one frame, in the form the residuals need.
#[derive(Debug, Clone)]
pub(crate) struct FrameCam {
    /// Rotation of `cam_from_w`.
    pub cam_from_w: Matrix3<f64>,
    /// Camera center `C_i` in w.
    pub center_in_w: V3,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl FrameCam {
    pub(crate) fn new(cam: &Camera) -> Self {
        let i = &cam.intrinsics;
        Self {
            cam_from_w: cam
                .w_from_cam
                .rotation
                .inverse()
                .to_rotation_matrix()
                .into_inner(),
            center_in_w: cam.w_from_cam.translation.vector,
            fx: i.fx,
            fy: i.fy,
            cx: i.cx,
            cy: i.cy,
        }
    }

    /// Pixel residual of a world point against a pixel and its Jacobian `∂e/∂p_in_w`, or `None`
    /// when the point is not in front of the camera.
    #[inline]
    pub(crate) fn residual(
        &self,
        p_in_w: &V3,
        uv: [f64; 2],
        min_depth: f64,
    ) -> Option<([f64; 2], M23)> {
        let y = self.cam_from_w * (p_in_w - self.center_in_w);
        if y.z.is_nan() || y.z <= min_depth {
            return None;
        }
        let iz = 1.0 / y.z;
        let e = [
            self.fx * y.x * iz + self.cx - uv[0],
            self.fy * y.y * iz + self.cy - uv[1],
        ];
        let de_dy = M23::new(
            self.fx * iz,
            0.0,
            -self.fx * y.x * iz * iz,
            0.0,
            self.fy * iz,
            -self.fy * y.y * iz * iz,
        );
        Some((e, de_dy * self.cam_from_w))
    }
}

/// One sighting of a body point.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sighting {
    /// Local frame index (into [`BodyData::frames`]).
    pub frame: usize,
    /// Local point index (into [`BodyData::points`]).
    pub point: usize,
    /// The pixel.
    pub uv: [f64; 2],
}

/// Everything fixed about one body's problem.
#[derive(Debug, Clone)]
pub(crate) struct BodyData {
    /// Global frame index per local frame, increasing.
    pub frames: Vec<FrameIdx>,
    /// Global point index per local point, increasing.
    pub points: Vec<PointIdx>,
    /// Camera per local frame.
    pub cams: Vec<FrameCam>,
    /// Sightings sorted by (point, frame).
    pub sightings: Vec<Sighting>,
    /// `sightings[point_start[p]..point_start[p + 1]]` are point p's.
    pub point_start: Vec<usize>,
    /// Poses pinned to identity (the main body): only the shape is solved.
    pub fixed_in_world: bool,
    /// A point nearer a camera than this (along its axis) counts as behind it, model units.
    pub min_depth: f64,
}

impl BodyData {
    /// Number of pose unknowns: 6 per frame plus 3 for the smoothness reference point, 0 for
    /// a body fixed in w.
    pub(crate) fn pose_dim(&self) -> usize {
        if self.fixed_in_world {
            0
        } else {
            6 * self.frames.len() + 3
        }
    }
}

/// The unknowns of one body: `w_from_body` per frame and the shape.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyParam {
    /// Rotation of `w_from_body` per local frame.
    pub rotations: Vec<UnitQuaternion<f64>>,
    /// Translation of `w_from_body` per local frame (the shape centroid in w).
    pub translations: Vec<V3>,
    /// Body-frame position per local point.
    pub shape: Vec<V3>,
    /// The smoothness reference point `d` in the body frame: the translation smoothness is that
    /// of `R_i d + T_i` (the seed's body origin `T_i`, eq. 6), free so that it settles where
    /// the body moves least (on a revolute joint's axis).
    pub origin_in_body: V3,
}

/// The problem the solver sees: data, which sightings and points take part, and λrb.
#[derive(Debug, Clone)]
pub struct BodyProblem<'a> {
    pub(crate) data: &'a BodyData,
    /// Per sighting (aligned with `data.sightings`): used in the cost.
    pub(crate) sighting_active: Vec<bool>,
    /// Per sighting: may be used at all (false when behind its camera at the start).
    pub(crate) sighting_usable: Vec<bool>,
    /// Per point: used (inlier); an inactive point is frozen and takes no part.
    pub(crate) point_active: Vec<bool>,
    /// λrb (ignored for a body fixed in w).
    pub(crate) lambda: f64,
    /// ρ: the smoothness reference point `d` is held within this distance of the body origin
    /// (the shape centroid) by the penalty `(F − 1) (‖d‖ − ρ)₊³ / ρ` added to the smoothness,
    /// model units; infinite for no bound. Set per round from the shape (ours, see
    /// [`crate::Params::reference_radius_factor`]).
    pub(crate) reference_radius: f64,
}

/// The parts of the cost at one parameter value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CostParts {
    /// Σ ‖e‖² over the used sightings, pixels².
    pub reprojection: f64,
    /// Unweighted smoothness Σ (‖log(R_b R_aᵀ)‖² + ‖t_b − t_a‖²), plus the reference point's
    /// bound `(F − 1)(‖d‖ − ρ)₊³ / ρ` (zero while `d` is within ρ).
    pub smoothness: f64,
    /// Number of used sightings.
    pub sightings: usize,
}

/// The damped normal equations' blocks at one parameter value (`g = Jᵀ e`, `H = Jᵀ J`).
pub(crate) struct Normal {
    /// Pose diagonal blocks, one per local frame.
    pub u: Vec<Matrix6<f64>>,
    /// Pose off-diagonal blocks `(k, k + 1)` from the smoothness term.
    pub u_next: Vec<Matrix6<f64>>,
    pub g_pose: Vec<Vector6<f64>>,
    /// Blocks of the reference point `d`: with every frame, with itself, its gradient.
    pub u_fd: Vec<Matrix6x3<f64>>,
    pub u_dd: Matrix3<f64>,
    pub g_d: Vector3<f64>,
    /// Point blocks.
    pub v: Vec<Matrix3<f64>>,
    pub g_point: Vec<Vector3<f64>>,
    /// `W = J_poseᵀ J_point` per sighting (zero for unused ones).
    pub w: Vec<Matrix6x3<f64>>,
}

impl BodyProblem<'_> {
    fn active(&self, k: usize) -> bool {
        self.sighting_active[k] && self.point_active[self.data.sightings[k].point]
    }

    fn uses_smoothness(&self) -> bool {
        !self.data.fixed_in_world && self.data.frames.len() > 1
    }

    /// Number of scalar residuals of the cost.
    pub(crate) fn residual_count(&self) -> usize {
        let s = (0..self.data.sightings.len())
            .filter(|&k| self.active(k))
            .count();
        let smooth = if self.uses_smoothness() {
            6 * (self.data.frames.len() - 1)
        } else {
            0
        };
        2 * s + smooth
    }

    /// The world point of sighting k's point at its frame.
    #[inline]
    fn world_point(&self, p: &BodyParam, s: &Sighting) -> V3 {
        if self.data.fixed_in_world {
            p.shape[s.point]
        } else {
            p.rotations[s.frame] * p.shape[s.point] + p.translations[s.frame]
        }
    }

    /// Pixel error norm of every sighting (`None` when behind the camera).
    pub(crate) fn sighting_errors(&self, p: &BodyParam) -> Vec<Option<f64>> {
        self.data
            .sightings
            .iter()
            .map(|s| {
                let q = self.world_point(p, s);
                self.data.cams[s.frame]
                    .residual(&q, s.uv, self.data.min_depth)
                    .map(|(e, _)| (e[0] * e[0] + e[1] * e[1]).sqrt())
            })
            .collect()
    }

    /// Cost parts; `None` when a used sighting falls behind its camera.
    pub(crate) fn cost_parts(&self, p: &BodyParam) -> Option<CostParts> {
        let mut reprojection = 0.0;
        let mut sightings = 0;
        for (k, s) in self.data.sightings.iter().enumerate() {
            if !self.active(k) {
                continue;
            }
            let q = self.world_point(p, s);
            let (e, _) = self.data.cams[s.frame].residual(&q, s.uv, self.data.min_depth)?;
            reprojection += e[0] * e[0] + e[1] * e[1];
            sightings += 1;
        }
        let mut smoothness = 0.0;
        if self.uses_smoothness() {
            for k in 0..self.data.frames.len() - 1 {
                let rel = p.rotations[k + 1] * p.rotations[k].inverse();
                smoothness += so3::log(&rel).norm_squared();
                smoothness += (p.translations[k + 1] + p.rotations[k + 1] * p.origin_in_body
                    - p.translations[k]
                    - p.rotations[k] * p.origin_in_body)
                    .norm_squared();
            }
            let excess = (p.origin_in_body.norm() - self.reference_radius).max(0.0);
            if excess > 0.0 {
                smoothness +=
                    (self.data.frames.len() - 1) as f64 * excess.powi(3) / self.reference_radius;
            }
        }
        Some(CostParts {
            reprojection,
            smoothness,
            sightings,
        })
    }

    /// The total cost `Σ ‖e‖² + λrb · smoothness` (infinite when a point is behind a camera).
    pub(crate) fn cost(&self, p: &BodyParam) -> f64 {
        match self.cost_parts(p) {
            Some(c) if self.uses_smoothness() => c.reprojection + self.lambda * c.smoothness,
            Some(c) => c.reprojection,
            None => f64::INFINITY,
        }
    }

    /// Visits every residual block with its Jacobian blocks:
    /// `reproj(k, e, J_pose (2×6, rotation then translation), J_point (2×3))` and
    /// `smooth(a, e (3), J_a (3×6), J_b (3×6), J_d (3×3))` for consecutive frames `a, b = a + 1`
    /// (`J_d` with respect to the reference point `d`).
    /// Unused sightings and sightings behind their camera are skipped.
    pub(crate) fn visit(
        &self,
        p: &BodyParam,
        mut reproj: impl FnMut(usize, [f64; 2], &M26, &M23),
        mut smooth: impl FnMut(
            usize,
            Vector3<f64>,
            &SMatrix<f64, 3, 6>,
            &SMatrix<f64, 3, 6>,
            &Matrix3<f64>,
        ),
    ) {
        let fixed = self.data.fixed_in_world;
        for (k, s) in self.data.sightings.iter().enumerate() {
            if !self.active(k) {
                continue;
            }
            let cam = &self.data.cams[s.frame];
            if fixed {
                let q = p.shape[s.point];
                let Some((e, de_dq)) = cam.residual(&q, s.uv, self.data.min_depth) else {
                    continue;
                };
                reproj(k, e, &M26::zeros(), &de_dq);
            } else {
                let rot = p.rotations[s.frame].to_rotation_matrix().into_inner();
                let rx = rot * p.shape[s.point];
                let q = rx + p.translations[s.frame];
                let Some((e, de_dq)) = cam.residual(&q, s.uv, self.data.min_depth) else {
                    continue;
                };
                let mut jp = M26::zeros();
                jp.fixed_view_mut::<2, 3>(0, 0)
                    .copy_from(&(de_dq * (-so3::skew(&rx))));
                jp.fixed_view_mut::<2, 3>(0, 3).copy_from(&de_dq);
                reproj(k, e, &jp, &(de_dq * rot));
            }
        }
        if self.uses_smoothness() {
            let sq = self.lambda.max(0.0).sqrt();
            for a in 0..self.data.frames.len() - 1 {
                let b = a + 1;
                let rel = p.rotations[b] * p.rotations[a].inverse();
                let phi = so3::log(&rel);
                let jl = so3::left_jacobian_inverse(&phi);
                let mut ja = SMatrix::<f64, 3, 6>::zeros();
                let mut jb = SMatrix::<f64, 3, 6>::zeros();
                ja.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&(-sq * jl.transpose()));
                jb.fixed_view_mut::<3, 3>(0, 0).copy_from(&(sq * jl));
                smooth(a, sq * phi, &ja, &jb, &Matrix3::zeros());
                // e = √λ (T_b + R_b d − T_a − R_a d)
                let rd_a = p.rotations[a] * p.origin_in_body;
                let rd_b = p.rotations[b] * p.origin_in_body;
                let mut ta = SMatrix::<f64, 3, 6>::zeros();
                let mut tb = SMatrix::<f64, 3, 6>::zeros();
                ta.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&(sq * so3::skew(&rd_a)));
                ta.fixed_view_mut::<3, 3>(0, 3)
                    .copy_from(&(-sq * Matrix3::identity()));
                tb.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&(-sq * so3::skew(&rd_b)));
                tb.fixed_view_mut::<3, 3>(0, 3)
                    .copy_from(&(sq * Matrix3::identity()));
                let jd = sq
                    * (p.rotations[b].to_rotation_matrix().into_inner()
                        - p.rotations[a].to_rotation_matrix().into_inner());
                smooth(
                    a,
                    sq * (p.translations[b] + rd_b - p.translations[a] - rd_a),
                    &ta,
                    &tb,
                    &jd,
                );
            }
            // The reference point's bound: with x = ‖d‖ − ρ > 0 outside the ball of radius ρ,
            // e = √(λ (F − 1)/ρ) x^{3/2} d̂ (‖e‖² = λ (F − 1) x³/ρ; its Jacobian is continuous
            // at the wall, so the linear model does not jump when d crosses it), reported as a
            // block of frames 0, 1 with zero pose Jacobians.
            let d = p.origin_in_body;
            let norm = d.norm();
            if norm > self.reference_radius {
                let rho = self.reference_radius;
                let w = sq * ((self.data.frames.len() - 1) as f64 / rho).sqrt();
                let x = norm - rho;
                let dh = d / norm;
                let g = x * x.sqrt();
                let e = w * g * dh;
                let outer = dh * dh.transpose();
                let jd = w * (1.5 * x.sqrt() * outer + (g / norm) * (Matrix3::identity() - outer));
                let zero = SMatrix::<f64, 3, 6>::zeros();
                smooth(0, e, &zero, &zero, &jd);
            }
        }
    }

    /// The normal-equation blocks `H = JᵀJ`, `g = Jᵀe` (undamped).
    pub(crate) fn normal(&self, p: &BodyParam) -> Normal {
        let nf = self.data.frames.len();
        let np = self.data.points.len();
        let mut n = Normal {
            u: vec![Matrix6::zeros(); nf],
            u_next: vec![Matrix6::zeros(); nf.saturating_sub(1)],
            g_pose: vec![Vector6::zeros(); nf],
            u_fd: vec![Matrix6x3::zeros(); nf],
            u_dd: Matrix3::zeros(),
            g_d: Vector3::zeros(),
            v: vec![Matrix3::zeros(); np],
            g_point: vec![Vector3::zeros(); np],
            w: vec![Matrix6x3::zeros(); self.data.sightings.len()],
        };
        let fixed = self.data.fixed_in_world;
        let sightings = &self.data.sightings;
        // Split borrows: the closures write disjoint blocks.
        let (u, u_next, g_pose, v, g_point, w, u_fd, u_dd, g_d) = (
            &mut n.u,
            &mut n.u_next,
            &mut n.g_pose,
            &mut n.v,
            &mut n.g_point,
            &mut n.w,
            &mut n.u_fd,
            &mut n.u_dd,
            &mut n.g_d,
        );
        let cell = std::cell::RefCell::new((u, g_pose));
        self.visit(
            p,
            |k, e, jp, jx| {
                let s = &sightings[k];
                let ev = nalgebra::Vector2::new(e[0], e[1]);
                v[s.point] += jx.transpose() * jx;
                g_point[s.point] += jx.transpose() * ev;
                if !fixed {
                    let mut c = cell.borrow_mut();
                    c.0[s.frame] += jp.transpose() * jp;
                    c.1[s.frame] += jp.transpose() * ev;
                    w[k] = jp.transpose() * jx;
                }
            },
            |a, e, ja, jb, jd| {
                let mut c = cell.borrow_mut();
                c.0[a] += ja.transpose() * ja;
                c.0[a + 1] += jb.transpose() * jb;
                c.1[a] += ja.transpose() * e;
                c.1[a + 1] += jb.transpose() * e;
                u_next[a] += ja.transpose() * jb;
                u_fd[a] += ja.transpose() * jd;
                u_fd[a + 1] += jb.transpose() * jd;
                *u_dd += jd.transpose() * jd;
                *g_d += jd.transpose() * e;
            },
        );
        n
    }

    /// Applies the step `δ` (poses: 6 per frame, rotation then translation; the reference
    /// point; points: 3 each).
    pub(crate) fn retract(&self, p: &BodyParam, step: &Step) -> BodyParam {
        let (pose, point) = (&step.pose, &step.point);
        let mut q = p.clone();
        if !self.data.fixed_in_world {
            q.origin_in_body += step.origin;
            for (f, d) in pose.iter().enumerate() {
                let dr = Vector3::new(d[0], d[1], d[2]);
                q.rotations[f] = so3::exp(&dr) * q.rotations[f];
                q.rotations[f].renormalize();
                q.translations[f] += Vector3::new(d[3], d[4], d[5]);
            }
        }
        for (x, d) in q.shape.iter_mut().zip(point) {
            *x += d;
        }
        q
    }

    /// The gauge and activity pattern of the linear system: whether the shape centroid
    /// constraint applies (moving bodies) and which pose coordinates are pinned (the first
    /// frame's rotation).
    fn centroid_constrained(&self) -> bool {
        !self.data.fixed_in_world && self.point_active.iter().any(|a| *a)
    }

    /// Marquardt scaling `D = diag(H)` clamped away from zero.
    fn damp(h: f64, mu: f64) -> f64 {
        h + mu * h.max(1e-9)
    }

    /// Solves the damped constrained step by eliminating the point blocks (Schur complement)
    /// and a dense Cholesky of the reduced pose system. Returns `(pose steps, point steps,
    /// predicted decrease)` or `None` when the reduced system is not positive definite.
    pub(crate) fn step_schur(&self, n: &Normal, mu: f64) -> Option<Step> {
        let nf = self.data.frames.len();
        let np = self.data.points.len();
        let fixed = self.data.fixed_in_world;
        // Damped, inverted point blocks (inactive points: zero step).
        let mut v_inv = vec![Matrix3::zeros(); np];
        for pt in 0..np {
            if !self.point_active[pt] {
                continue;
            }
            let mut vd = n.v[pt];
            for i in 0..3 {
                vd[(i, i)] = Self::damp(vd[(i, i)], mu);
            }
            v_inv[pt] = vd.try_inverse()?;
        }
        if fixed {
            let dx: Vec<V3> = (0..np).map(|pt| -(v_inv[pt] * n.g_point[pt])).collect();
            let mut st = Step {
                pose: vec![],
                origin: V3::zeros(),
                point: dx,
                predicted: 0.0,
            };
            st.predicted = self.predicted(n, &st);
            return Some(st);
        }
        let dim = 6 * nf + 3;
        let od = 6 * nf;
        // The reduced system, column-major, only its lower triangle is filled and read
        // (`s[c * dim + r]`, r ≥ c); a diagonal 6 × 6 block is filled whole.
        let mut s = ReducedBuffer::lower_zeroed(dim);
        let mut rhs = vec![0.0f64; dim];
        // Constraint coupling B = Σ W_p V_p⁻¹ (dim × 3, column-major), A = Σ V_p⁻¹,
        // h = Σ V_p⁻¹ g_p.
        let constrained = self.centroid_constrained();
        let mut b = vec![0.0f64; 3 * dim];
        let mut a = Matrix3::<f64>::zeros();
        let mut h = V3::zeros();
        let sightings = &self.data.sightings;
        // Per point: Q_k = W_k L_p for each used sighting k, with V_p⁻¹ = L_p L_pᵀ, so the
        // point's fill −Σ W_j V_p⁻¹ W_iᵀ is −Q Qᵀ ([`schur_fill`]); the right-hand side and
        // the constraint coupling are summed per sighting.
        let mut fill = FillRows::default();
        for pt in 0..np {
            if !self.point_active[pt] {
                continue;
            }
            let vi = v_inv[pt];
            let l = vi.cholesky()?.l();
            let gp = n.g_point[pt];
            fill.begin_point();
            for k in self.data.point_start[pt]..self.data.point_start[pt + 1] {
                if !self.sighting_active[k] {
                    continue;
                }
                let w = &n.w[k];
                let y = w * vi;
                let fi = sightings[k].frame;
                fill.push(fi, &(w * l));
                // rhs_i += Y_i g_p   (b = −g_c + Σ W V⁻¹ g_p), B_i += Y_i
                let t = y * gp;
                for r in 0..6 {
                    rhs[6 * fi + r] += t[r];
                }
                if constrained {
                    for c in 0..3 {
                        for r in 0..6 {
                            b[c * dim + 6 * fi + r] += y[(r, c)];
                        }
                    }
                }
            }
            if constrained {
                a += vi;
                h += vi * gp;
            }
        }
        schur_fill(&fill, nf, &mut s, dim);
        // The pose blocks: damped U on the diagonal, the smoothness coupling below it, the
        // reference point's row.
        let add_block = |s: &mut [f64],
                         row: usize,
                         col: usize,
                         m: &dyn Fn(usize, usize) -> f64,
                         rows: usize,
                         cols: usize| {
            for c in 0..cols {
                for r in 0..rows {
                    s[(col + c) * dim + row + r] += m(r, c);
                }
            }
        };
        for f in 0..nf {
            let mut uf = n.u[f];
            for i in 0..6 {
                uf[(i, i)] = Self::damp(uf[(i, i)], mu);
            }
            add_block(&mut s, 6 * f, 6 * f, &|r, c| uf[(r, c)], 6, 6);
            if f + 1 < nf {
                let un = &n.u_next[f];
                add_block(&mut s, 6 * (f + 1), 6 * f, &|r, c| un[(c, r)], 6, 6);
            }
            let ufd = &n.u_fd[f];
            add_block(&mut s, od, 6 * f, &|r, c| ufd[(c, r)], 3, 6);
            for r in 0..6 {
                rhs[6 * f + r] -= n.g_pose[f][r];
            }
        }
        let mut udd = n.u_dd;
        for i in 0..3 {
            udd[(i, i)] = Self::damp(udd[(i, i)], mu);
        }
        add_block(&mut s, od, od, &|r, c| udd[(r, c)], 3, 3);
        for r in 0..3 {
            rhs[od + r] -= n.g_d[r];
        }
        let mut a_inv = Matrix3::zeros();
        if constrained {
            a_inv = a.try_inverse()?;
            // (S + B A⁻¹ Bᵀ) c = b − B A⁻¹ h  (lower triangle of the rank-3 update)
            let mut bai = vec![0.0f64; 3 * dim];
            for c in 0..3 {
                for j in 0..3 {
                    let v = a_inv[(j, c)];
                    for r in 0..dim {
                        bai[c * dim + r] += b[j * dim + r] * v;
                    }
                }
            }
            for c in 0..dim {
                let (b0, b1, b2) = (b[c], b[dim + c], b[2 * dim + c]);
                let col = &mut s[c * dim..(c + 1) * dim];
                for r in c..dim {
                    col[r] += bai[r] * b0 + bai[dim + r] * b1 + bai[2 * dim + r] * b2;
                }
            }
            for r in 0..dim {
                rhs[r] -= bai[r] * h[0] + bai[dim + r] * h[1] + bai[2 * dim + r] * h[2];
            }
        }
        // Rotation gauge: the first frame's rotation is pinned (rows and columns 0..3 of the
        // lower triangle are those columns' entries).
        for c in 0..3 {
            s[c * dim..(c + 1) * dim].fill(0.0);
            s[c * dim + c] = 1.0;
            rhs[c] = 0.0;
        }
        let c = cholesky_solve_lower(&mut s, rhs)?;
        let dc: Vec<Vector6<f64>> = (0..nf)
            .map(|f| Vector6::from_column_slice(&c[6 * f..6 * f + 6]))
            .collect();
        // ν = −A⁻¹ (Bᵀ c + h)
        let nu = if constrained {
            let btc = V3::from_fn(|k, _| (0..dim).map(|r| b[k * dim + r] * c[r]).sum::<f64>());
            -(a_inv * (btc + h))
        } else {
            V3::zeros()
        };
        let mut dx = vec![V3::zeros(); np];
        for pt in 0..np {
            if !self.point_active[pt] {
                continue;
            }
            let mut acc = n.g_point[pt] + nu;
            for k in self.data.point_start[pt]..self.data.point_start[pt + 1] {
                if self.sighting_active[k] {
                    acc += n.w[k].transpose() * dc[sightings[k].frame];
                }
            }
            dx[pt] = -(v_inv[pt] * acc);
        }
        let mut st = Step {
            pose: dc,
            origin: V3::new(c[od], c[od + 1], c[od + 2]),
            point: dx,
            predicted: 0.0,
        };
        st.predicted = self.predicted(n, &st);
        Some(st)
    }

    /// Solves the same damped constrained step with the full dense KKT system (LU), for
    /// comparison with [`Self::step_schur`].
    pub(crate) fn step_dense(&self, n: &Normal, mu: f64) -> Option<Step> {
        let nf = self.data.frames.len();
        let np = self.data.points.len();
        let pd = self.data.pose_dim();
        let constrained = self.centroid_constrained();
        let dim = pd + 3 * np + if constrained { 3 } else { 0 };
        let mut h = DMatrix::<f64>::zeros(dim, dim);
        let mut rhs = DVector::<f64>::zeros(dim);
        if pd > 0 {
            let od = 6 * nf;
            let mut udd = n.u_dd;
            for i in 0..3 {
                udd[(i, i)] = Self::damp(udd[(i, i)], mu);
            }
            h.fixed_view_mut::<3, 3>(od, od).copy_from(&udd);
            rhs.fixed_rows_mut::<3>(od).copy_from(&(-n.g_d));
            for f in 0..nf {
                h.fixed_view_mut::<6, 3>(6 * f, od).copy_from(&n.u_fd[f]);
                h.fixed_view_mut::<3, 6>(od, 6 * f)
                    .copy_from(&n.u_fd[f].transpose());
            }
            for f in 0..nf {
                let mut uf = n.u[f];
                for i in 0..6 {
                    uf[(i, i)] = Self::damp(uf[(i, i)], mu);
                }
                h.fixed_view_mut::<6, 6>(6 * f, 6 * f).copy_from(&uf);
                rhs.fixed_rows_mut::<6>(6 * f).copy_from(&(-n.g_pose[f]));
                if f + 1 < nf {
                    h.fixed_view_mut::<6, 6>(6 * f, 6 * (f + 1))
                        .copy_from(&n.u_next[f]);
                    h.fixed_view_mut::<6, 6>(6 * (f + 1), 6 * f)
                        .copy_from(&n.u_next[f].transpose());
                }
            }
        }
        for pt in 0..np {
            let o = pd + 3 * pt;
            if !self.point_active[pt] {
                for i in 0..3 {
                    h[(o + i, o + i)] = 1.0;
                }
                continue;
            }
            let mut vd = n.v[pt];
            for i in 0..3 {
                vd[(i, i)] = Self::damp(vd[(i, i)], mu);
            }
            h.fixed_view_mut::<3, 3>(o, o).copy_from(&vd);
            rhs.fixed_rows_mut::<3>(o).copy_from(&(-n.g_point[pt]));
            if pd > 0 {
                for k in self.data.point_start[pt]..self.data.point_start[pt + 1] {
                    if !self.sighting_active[k] {
                        continue;
                    }
                    let f = self.data.sightings[k].frame;
                    let mut hv = h.fixed_view_mut::<6, 3>(6 * f, o);
                    hv += n.w[k];
                    let mut hv = h.fixed_view_mut::<3, 6>(o, 6 * f);
                    hv += n.w[k].transpose();
                }
            }
            if constrained {
                for i in 0..3 {
                    h[(dim - 3 + i, o + i)] = 1.0;
                    h[(o + i, dim - 3 + i)] = 1.0;
                }
            }
        }
        if pd > 0 {
            for r in 0..3 {
                h.row_mut(r).fill(0.0);
                h.column_mut(r).fill(0.0);
                h[(r, r)] = 1.0;
                rhs[r] = 0.0;
            }
        }
        let sol = h.lu().solve(&rhs)?;
        if !sol.iter().all(|x| x.is_finite()) {
            return None;
        }
        let dc: Vec<Vector6<f64>> = (0..if pd > 0 { nf } else { 0 })
            .map(|f| Vector6::from_iterator(sol.rows(6 * f, 6).iter().copied()))
            .collect();
        let dx: Vec<V3> = (0..np)
            .map(|pt| V3::from_iterator(sol.rows(pd + 3 * pt, 3).iter().copied()))
            .collect();
        let origin = if pd > 0 {
            V3::new(sol[6 * nf], sol[6 * nf + 1], sol[6 * nf + 2])
        } else {
            V3::zeros()
        };
        let mut st = Step {
            pose: dc,
            origin,
            point: dx,
            predicted: 0.0,
        };
        st.predicted = self.predicted(n, &st);
        Some(st)
    }

    /// Predicted decrease of the linear model `‖e + Jδ‖²`: `−2 gᵀδ − δᵀ H δ`.
    fn predicted(&self, n: &Normal, st: &Step) -> f64 {
        let (dc, dx, dd) = (&st.pose, &st.point, &st.origin);
        let mut gd = n.g_d.dot(dd);
        let mut quad = dd.dot(&(n.u_dd * dd));
        for (f, d) in dc.iter().enumerate() {
            gd += n.g_pose[f].dot(d);
            quad += d.dot(&(n.u[f] * d));
            quad += 2.0 * d.dot(&(n.u_fd[f] * dd));
            if f + 1 < dc.len() {
                quad += 2.0 * d.dot(&(n.u_next[f] * dc[f + 1]));
            }
        }
        for (pt, d) in dx.iter().enumerate() {
            if !self.point_active[pt] {
                continue;
            }
            gd += n.g_point[pt].dot(d);
            quad += d.dot(&(n.v[pt] * d));
        }
        if !dc.is_empty() {
            for (k, s) in self.data.sightings.iter().enumerate() {
                if self.sighting_active[k] && self.point_active[s.point] {
                    quad += 2.0 * dc[s.frame].dot(&(n.w[k] * dx[s.point]));
                }
            }
        }
        -2.0 * gd - quad
    }

    /// The full residual vector and dense Jacobian (columns: 6 per frame, then 3 per point),
    /// for tests and the finite-difference check.
    #[cfg(test)]
    pub(crate) fn dense_jacobian(&self, p: &BodyParam) -> (DVector<f64>, DMatrix<f64>) {
        let pd = self.data.pose_dim();
        let np = self.data.points.len();
        let mut rows: Vec<(Vec<f64>, Vec<Vec<f64>>)> = vec![];
        let cols = pd + 3 * np;
        let sightings = &self.data.sightings;
        let cell = std::cell::RefCell::new(&mut rows);
        self.visit(
            p,
            |k, e, jp, jx| {
                let s = &sightings[k];
                let mut jr = vec![vec![0.0; cols]; 2];
                for r in 0..2 {
                    if pd > 0 {
                        for c in 0..6 {
                            jr[r][6 * s.frame + c] = jp[(r, c)];
                        }
                    }
                    for c in 0..3 {
                        jr[r][pd + 3 * s.point + c] = jx[(r, c)];
                    }
                }
                cell.borrow_mut().push((e.to_vec(), jr));
            },
            |a, e, ja, jb, jd| {
                let mut jr = vec![vec![0.0; cols]; 3];
                let od = pd - 3;
                for r in 0..3 {
                    for c in 0..6 {
                        jr[r][6 * a + c] = ja[(r, c)];
                        jr[r][6 * (a + 1) + c] = jb[(r, c)];
                    }
                    for c in 0..3 {
                        jr[r][od + c] = jd[(r, c)];
                    }
                }
                cell.borrow_mut().push((e.iter().copied().collect(), jr));
            },
        );
        let m: usize = rows.iter().map(|r| r.0.len()).sum();
        let mut e = DVector::zeros(m);
        let mut j = DMatrix::zeros(m, cols);
        let mut i = 0;
        for (res, jr) in rows {
            for (r, v) in res.iter().enumerate() {
                e[i] = *v;
                for c in 0..cols {
                    j[(i, c)] = jr[r][c];
                }
                i += 1;
            }
        }
        (e, j)
    }
}

/// One LM step: per-frame pose steps (rotation then translation), the reference point's step,
/// per-point steps, and the decrease the linear model predicts.
#[derive(Debug, Clone)]
pub(crate) struct Step {
    pub pose: Vec<Vector6<f64>>,
    pub origin: V3,
    pub point: Vec<V3>,
    pub predicted: f64,
}

/// The rows `Q_k = W_k L_p` (6 × 3, column-major) of every point's used sightings, with their
/// frames, point by point ([`schur_fill`]).
#[derive(Debug, Default)]
pub(crate) struct FillRows {
    /// 18 values per sighting.
    q: Vec<f64>,
    /// The frame of each sighting.
    frame: Vec<usize>,
    /// Where each point's sightings start in `frame` (one entry per point, plus the end).
    start: Vec<usize>,
}

impl FillRows {
    fn begin_point(&mut self) {
        self.start.push(self.frame.len());
    }

    fn push(&mut self, frame: usize, q: &nalgebra::Matrix6x3<f64>) {
        self.frame.push(frame);
        self.q.extend_from_slice(q.as_slice());
    }

    fn points(&self) -> usize {
        self.start.len()
    }

    fn range(&self, p: usize) -> std::ops::Range<usize> {
        self.start[p]..self.start.get(p + 1).copied().unwrap_or(self.frame.len())
    }
}

/// Frames per tile of [`schur_fill`].
const FILL_TILE_FRAMES: usize = 8;

/// Subtracts every point's fill `Q Qᵀ` from the lower triangle of the reduced pose system
/// `s` (column-major, `dim` × `dim`, the poses first). Each point's contribution is a rank-3
/// product; done point by point, every product writes its whole (6m)² block for 3 multiply-adds
/// per entry, and the writes, not the arithmetic, take the time. So the frames are cut into
/// tiles of [`FILL_TILE_FRAMES`], and for every pair of tiles the points seen in both are
/// gathered into two panels (the tile's 6 rows per frame × 3 columns per point) and
/// multiplied at once: the same arithmetic, one write per entry per tile pair. The points are
/// summed in a fixed order, so the result does not depend on the thread count.
fn schur_fill(rows: &FillRows, nf: usize, s: &mut [f64], dim: usize) {
    use faer::linalg::matmul::triangular::{BlockStructure, matmul};
    use faer::{Accum, MatMut, MatRef, Par};
    let tiles = nf.div_ceil(FILL_TILE_FRAMES);
    // Per point, the runs of its sightings by tile: (tile, first, end) in `rows`.
    let mut by_pair: Vec<Vec<(usize, usize, usize, usize)>> = vec![Vec::new(); tiles * tiles];
    let mut spans: Vec<(usize, usize, usize)> = Vec::new();
    for p in 0..rows.points() {
        spans.clear();
        for k in rows.range(p) {
            let t = rows.frame[k] / FILL_TILE_FRAMES;
            match spans.last_mut() {
                Some((tile, _, end)) if *tile == t => *end = k + 1,
                _ => spans.push((t, k, k + 1)),
            }
        }
        for (ia, &(ti, ai, ae)) in spans.iter().enumerate() {
            for &(tj, bj, be) in &spans[..=ia] {
                by_pair[ti * tiles + tj].push((ai, ae, bj, be));
            }
        }
    }
    let mut sm = MatMut::from_column_major_slice_mut(s, dim, dim);
    // Two panels, column-major, reused across tile pairs (written through plain slices: an
    // indexed write per value cost more than the products).
    let (mut pi, mut pj): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    let gather = |panel: &mut Vec<f64>,
                  height: usize,
                  f0: usize,
                  points: usize,
                  ranges: &mut dyn Iterator<Item = (usize, usize)>| {
        panel.clear();
        panel.resize(height * 3 * points, 0.0);
        for (c, (start, end)) in ranges.enumerate() {
            for k in start..end {
                let r0 = 6 * (rows.frame[k] - f0);
                let q = &rows.q[18 * k..18 * k + 18];
                for cc in 0..3 {
                    let col = (3 * c + cc) * height + r0;
                    panel[col..col + 6].copy_from_slice(&q[6 * cc..6 * cc + 6]);
                }
            }
        }
    };
    for ti in 0..tiles {
        let fi0 = ti * FILL_TILE_FRAMES;
        let rows_i = 6 * (FILL_TILE_FRAMES.min(nf - fi0));
        for tj in 0..=ti {
            let list = &by_pair[ti * tiles + tj];
            if list.is_empty() {
                continue;
            }
            let fj0 = tj * FILL_TILE_FRAMES;
            let rows_j = 6 * (FILL_TILE_FRAMES.min(nf - fj0));
            let cols = 3 * list.len();
            gather(
                &mut pi,
                rows_i,
                fi0,
                list.len(),
                &mut list.iter().map(|e| (e.0, e.1)),
            );
            gather(
                &mut pj,
                rows_j,
                fj0,
                list.len(),
                &mut list.iter().map(|e| (e.2, e.3)),
            );
            let dst = sm.as_mut().submatrix_mut(6 * fi0, 6 * fj0, rows_i, rows_j);
            let structure = if ti == tj {
                BlockStructure::TriangularLower
            } else {
                BlockStructure::Rectangular
            };
            matmul(
                dst,
                structure,
                Accum::Add,
                MatRef::from_column_major_slice(&pi, rows_i, cols),
                BlockStructure::Rectangular,
                MatRef::from_column_major_slice(&pj, rows_j, cols).transpose(),
                BlockStructure::Rectangular,
                -1.0,
                Par::Seq,
            );
        }
    }
}

thread_local! {
    /// The reduced system's storage, kept between the steps this thread computes: at 100
    /// frames it is a 603 × 603 square (2.9 MB), and allocating it afresh for every step (every
    /// damping trial of every merge trial) cost a page fault per 4 KiB, about 7 % of the merge
    /// stage. Reusing it changes no value (what is read is zeroed before use).
    static REDUCED_STORAGE: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// A zeroed `f64` buffer borrowed from this thread's [`REDUCED_STORAGE`] and given back when
/// dropped (a nested step on the same thread, while rayon waits, gets a fresh one).
struct ReducedBuffer(Vec<f64>);

impl ReducedBuffer {
    /// A `dim × dim` column-major buffer whose lower triangle and diagonal 6 × 6 blocks (all
    /// that the reduced system writes and its Cholesky reads) are zero; the entries above
    /// them keep whatever an earlier step left (a fresh buffer is zero throughout).
    fn lower_zeroed(dim: usize) -> Self {
        let mut v = REDUCED_STORAGE.with(|b| std::mem::take(&mut *b.borrow_mut()));
        if v.len() == dim * dim {
            for c in 0..dim {
                v[c * dim + 6 * (c / 6)..(c + 1) * dim].fill(0.0);
            }
        } else {
            v.clear();
            v.resize(dim * dim, 0.0);
        }
        Self(v)
    }
}

impl Drop for ReducedBuffer {
    fn drop(&mut self) {
        let v = std::mem::take(&mut self.0);
        REDUCED_STORAGE.with(|b| {
            let mut b = b.borrow_mut();
            if b.capacity() < v.capacity() {
                *b = v;
            }
        });
    }
}

impl std::ops::Deref for ReducedBuffer {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        &self.0
    }
}

impl std::ops::DerefMut for ReducedBuffer {
    fn deref_mut(&mut self) -> &mut [f64] {
        &mut self.0
    }
}

/// Solves the symmetric positive definite system `S x = b` in place by a dense Cholesky
/// (faer's blocked factorization, sequential so the result does not depend on the thread
/// count). `s` is `n × n` column-major of which only the lower triangle is read (and
/// overwritten by the factor). `None` when `S` is not positive definite.
pub(crate) fn cholesky_solve_lower(s: &mut [f64], b: Vec<f64>) -> Option<Vec<f64>> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::cholesky::llt::{factor, solve};
    use faer::{Conj, MatMut, Par};
    let n = b.len();
    if n == 0 {
        return Some(b);
    }
    if s.len() != n * n {
        return None;
    }
    let mut a = MatMut::from_column_major_slice_mut(s, n, n);
    let mut buf = MemBuffer::new(factor::cholesky_in_place_scratch::<f64>(
        n,
        Par::Seq,
        Default::default(),
    ));
    factor::cholesky_in_place(
        a.as_mut(),
        Default::default(),
        Par::Seq,
        MemStack::new(&mut buf),
        Default::default(),
    )
    .ok()?;
    let mut x = b;
    let mut buf2 = MemBuffer::new(solve::solve_in_place_scratch::<f64>(n, 1, Par::Seq));
    solve::solve_in_place_with_conj(
        a.as_ref(),
        Conj::No,
        MatMut::from_column_major_slice_mut(&mut x, n, 1),
        Par::Seq,
        MemStack::new(&mut buf2),
    );
    x.iter().all(|v| v.is_finite()).then_some(x)
}
