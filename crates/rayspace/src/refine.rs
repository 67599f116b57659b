//! Camera refinement against the stationary main body (stage version 5).
//!
//! The main body is fixed in w and seen in every frame, so its points correct the given
//! camera poses. [`adjust`] is one robust bundle adjustment of the poses and the static points
//! with the given poses as priors:
//!
//! `E = Σ_(f,p) ρ(‖π(R_fᵀ (S_p − C_f)) − x_fp‖) / σ² + Σ_f x_fᵀ Λ_f x_f`,
//!
//! with `x_f = (log(R_f R_f,givenᵀ), C_f − C_f,given)` the pose's correction, `Λ_f` the
//! inverse of its prior covariance ([`asfm_types::PosePrior`]), σ the track noise and ρ
//! Huber's loss at `k` pixels (`ρ(r) = r²` up to k, `2kr − k²` beyond; iteratively reweighted).
//! Levenberg-Marquardt steps on the normal equations, the points eliminated by their Schur
//! complement: with `U` the block-diagonal pose blocks, `V_p` the 3 × 3 point blocks and `W`
//! their coupling, `(U − Σ_p W_p V_p⁻¹ W_pᵀ) Δc = −∇_c + Σ_p W_p V_p⁻¹ ∇_p` (a dense 6F × 6F
//! system; `W_p V_p⁻¹ W_pᵀ = B_p B_pᵀ` with `B_p = W_p L_p⁻ᵀ`, `V_p = L_p L_pᵀ`, formed as one
//! matrix product `G Gᵀ`), then `Δp = V_p⁻¹ (−∇_p − W_pᵀ Δc)`.
//!
//! The posterior covariance of each pose is the 6 × 6 diagonal block of the inverse reduced
//! system at the solution (the points marginalized; Huber weights held fixed). The gauge of
//! images alone (a similarity of all poses and points) is fixed by the priors.
//!
//! Jacobians of a sighting, with `q = S − C`, `p_cam = Rᵀ q` and the left perturbation
//! `R ← exp([ε]×) R`: `∂p_cam/∂ε = Rᵀ [q]×`, `∂p_cam/∂C = −Rᵀ`, `∂p_cam/∂S = Rᵀ`, times the
//! pinhole's `∂π/∂p_cam = [[fx/z, 0, −fx x/z²], [0, fy/z, −fy y/z²]]`.

use asfm_types::geom::{Iso3, P3, Rot3, V3};
use asfm_types::{Camera, PosePrior};
use nalgebra::{
    DMatrix, DVector, Matrix2x3, Matrix3, Matrix6, Matrix6x3, Vector2, Vector3, Vector6,
};
use rayon::prelude::*;

/// One static (main-body) point of the adjustment.
#[derive(Debug, Clone)]
pub struct StaticTrack {
    /// Frames of its sightings, increasing.
    pub frames: Vec<usize>,
    /// Its pixels.
    pub uvs: Vec<[f64; 2]>,
    /// Its starting position in w.
    pub p_in_w: P3,
}

/// Settings of one adjustment.
#[derive(Debug, Clone, Copy)]
pub struct AdjustParams {
    /// Track noise σ, pixels.
    pub noise_px: f64,
    /// Huber threshold k, pixels.
    pub huber_px: f64,
    /// Levenberg-Marquardt iterations at most (accepted or not).
    pub max_iterations: usize,
    /// Joint draws from the posterior to return ([`Adjusted::draws`]).
    pub draws: usize,
    /// The ChaCha8 seed of those draws (stream = draw).
    pub draw_seed: u64,
}

/// The result of [`adjust`].
#[derive(Debug, Clone)]
pub struct Adjusted {
    /// The refined cameras, `pose_prior` = the posterior covariance.
    pub cameras: Vec<Camera>,
    /// `(δθ, δC)` of every frame against the given pose.
    pub corrections: Vec<[f64; 6]>,
    /// The refined points.
    pub points: Vec<P3>,
    /// Sightings used.
    pub sightings: usize,
    /// Sightings with a residual above the Huber threshold at the solution.
    pub downweighted: usize,
    /// RMS reprojection error at the start and at the solution, pixels.
    pub rms_px: [f64; 2],
    /// The covariance of every pose with the points held at the solution (`U_f⁻¹`, the
    /// resection's uncertainty): how far the pose may move *relative to the main body*. The
    /// marginal covariance in the cameras also holds the gauge (a common motion of every pose
    /// and point that only the priors fix), which moves no pixel relative to the body.
    pub conditional: Vec<Matrix6<f64>>,
    /// Joint draws of the poses' error from the posterior, per draw per frame `(δθ, δC)`:
    /// `x = L⁻ᵀ n` with `S = L Lᵀ` the reduced system and `n` standard normal, so that
    /// `Cov x = S⁻¹`, cross-frame terms included.
    pub draws: Vec<Vec<[f64; 6]>>,
}

/// ε = (10⁻⁷ rad)² and (10⁻⁷ units)² keeps an exact (zero) prior invertible: such a pose is
/// held to 10⁻⁷.
const EXACT_VARIANCE: f64 = 1e-14;

fn symmetric(c: &[[f64; 6]; 6]) -> Matrix6<f64> {
    Matrix6::from_fn(|i, j| 0.5 * (c[i][j] + c[j][i]))
}

/// The prior information `Λ = (Σ + ε)⁻¹` of one frame's independent error.
pub fn prior_information(prior: &PosePrior) -> Matrix6<f64> {
    let mut s = symmetric(&prior.covariance);
    for i in 0..6 {
        s[(i, i)] += EXACT_VARIANCE;
    }
    s.try_inverse()
        .unwrap_or_else(|| Matrix6::identity() * 1e14)
}

/// The prior information of all the poses' errors `x = (x_0, …, x_{F−1})`: the energy is
/// `xᵀ Λ x`. Without a drift Λ is block-diagonal (each frame's `prior_information`). With one
/// ([`PosePrior::drift`]) the errors are a per-frame part plus a random walk shared by the
/// later frames, `K_fg = δ_fg (C_f + ε) + D_min(f,g)`, and `Λ = K⁻¹` is dense.
pub struct PriorInfo {
    /// `Λ_ff`, per frame.
    diag: Vec<Matrix6<f64>>,
    /// The whole `Λ` (6F × 6F) when the priors state a drift.
    dense: Option<DMatrix<f64>>,
}

impl PriorInfo {
    /// The information of `priors`; `None` when a drift's covariance cannot be inverted.
    pub fn new(priors: &[PosePrior]) -> Option<Self> {
        if !priors.iter().any(PosePrior::has_drift) {
            return Some(Self {
                diag: priors.iter().map(prior_information).collect(),
                dense: None,
            });
        }
        let nf = priors.len();
        let mut k = DMatrix::<f64>::zeros(6 * nf, 6 * nf);
        for f in 0..nf {
            for g in f..nf {
                // Cov(x_f, x_g) for f ≤ g: the walk as far as the earlier frame.
                let mut b = symmetric(&priors[f].drift);
                if f == g {
                    b += symmetric(&priors[f].covariance);
                    for i in 0..6 {
                        b[(i, i)] += EXACT_VARIANCE;
                    }
                }
                k.view_mut((6 * f, 6 * g), (6, 6)).copy_from(&b);
                k.view_mut((6 * g, 6 * f), (6, 6)).copy_from(&b.transpose());
            }
        }
        let lambda = k.cholesky()?.inverse();
        Some(Self {
            diag: (0..nf)
                .map(|f| lambda.fixed_view::<6, 6>(6 * f, 6 * f).into_owned())
                .collect(),
            dense: Some(lambda),
        })
    }

    /// `Λ_ff`.
    fn block(&self, f: usize) -> Matrix6<f64> {
        self.diag[f]
    }

    /// `Λ x` per frame.
    fn times(&self, x: &[Vector6<f64>]) -> Vec<Vector6<f64>> {
        match &self.dense {
            None => self.diag.iter().zip(x).map(|(l, x)| l * x).collect(),
            Some(l) => {
                let v =
                    DVector::from_iterator(6 * x.len(), x.iter().flat_map(|x| x.iter().copied()));
                let y = l * v;
                (0..x.len())
                    .map(|f| y.fixed_rows::<6>(6 * f).into_owned())
                    .collect()
            }
        }
    }

    /// `xᵀ Λ x`.
    fn energy(&self, x: &[Vector6<f64>]) -> f64 {
        match &self.dense {
            None => self
                .diag
                .iter()
                .zip(x)
                .map(|(l, x)| (x.transpose() * l * x)[(0, 0)])
                .sum(),
            Some(_) => self.times(x).iter().zip(x).map(|(y, x)| y.dot(x)).sum(),
        }
    }

    /// Adds the off-diagonal blocks `Λ_fg`, f ≠ g, to `s` (nothing without a drift).
    fn add_coupling(&self, s: &mut DMatrix<f64>) {
        if let Some(l) = &self.dense {
            let nf = self.diag.len();
            for f in 0..nf {
                for g in 0..nf {
                    if f != g {
                        let mut v = s.view_mut((6 * f, 6 * g), (6, 6));
                        v += l.view((6 * f, 6 * g), (6, 6));
                    }
                }
            }
        }
    }
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The residual of a sighting and its Jacobians (pose 2 × 6 as (ε, C), point 2 × 3); `None`
/// when the point is not in front of the camera.
fn sighting(
    rot: &Rot3,
    center: &V3,
    cam: &Camera,
    s: &P3,
    uv: [f64; 2],
) -> Option<(Vector2<f64>, nalgebra::Matrix2x6<f64>, Matrix2x3<f64>)> {
    let q = s.coords - center;
    let rt = rot.to_rotation_matrix().matrix().transpose();
    let pc = rt * q;
    if pc.z <= 1e-9 {
        return None;
    }
    let k = &cam.intrinsics;
    let r = Vector2::new(
        k.fx * pc.x / pc.z + k.cx - uv[0],
        k.fy * pc.y / pc.z + k.cy - uv[1],
    );
    let jpi = Matrix2x3::new(
        k.fx / pc.z,
        0.0,
        -k.fx * pc.x / (pc.z * pc.z),
        0.0,
        k.fy / pc.z,
        -k.fy * pc.y / (pc.z * pc.z),
    );
    let j_s = jpi * rt;
    let j_theta = j_s * skew(&q);
    let mut j_c = nalgebra::Matrix2x6::zeros();
    j_c.fixed_view_mut::<2, 3>(0, 0).copy_from(&j_theta);
    j_c.fixed_view_mut::<2, 3>(0, 3).copy_from(&(-j_s));
    Some((r, j_c, j_s))
}

/// The pixel equivalent of a pose covariance: the largest `√(tr(J Σ Jᵀ) / 2)` (per image
/// coordinate) over five probe points at `depth` along the optical axis and 250 px off it in
/// ±u, ±v, with J the 2 × 6 Jacobian of their pixels in the pose. A rotation across the line of
/// sight and a shift of the center that cancel it in the image (the near-ambiguity of a small,
/// distant object) count as what they are: almost no pixels.
pub fn pixel_sigma(cam: &Camera, prior: &PosePrior, depth: f64) -> f64 {
    let m = prior.marginal();
    let cov = Matrix6::from_fn(|i, j| 0.5 * (m[i][j] + m[j][i]));
    let k = &cam.intrinsics;
    let rot = cam.w_from_cam.rotation;
    let center = cam.w_from_cam.translation.vector;
    [
        (0.0, 0.0),
        (250.0, 0.0),
        (-250.0, 0.0),
        (0.0, 250.0),
        (0.0, -250.0),
    ]
    .iter()
    .filter_map(|(du, dv)| {
        let pc = V3::new(du / k.fx * depth, dv / k.fy * depth, depth);
        let s = P3::from(center + rot * pc);
        let uv = [k.cx + du, k.cy + dv];
        let (_, j, _) = sighting(&rot, &center, cam, &s, uv)?;
        Some(((j * cov * j.transpose()).trace() / 2.0).max(0.0).sqrt())
    })
    .fold(0.0, f64::max)
}

fn huber(r: f64, k: f64) -> (f64, f64) {
    if r <= k {
        (r * r, 1.0)
    } else {
        (2.0 * k * r - k * k, k / r)
    }
}

struct State {
    rot: Vec<Rot3>,
    center: Vec<V3>,
    points: Vec<P3>,
}

impl State {
    fn correction(&self, given: &[Camera], f: usize) -> Vector6<f64> {
        let d = self.rot[f] * given[f].w_from_cam.rotation.inverse();
        let a = d.scaled_axis();
        let c = self.center[f] - given[f].w_from_cam.translation.vector;
        Vector6::new(a.x, a.y, a.z, c.x, c.y, c.z)
    }
}

/// Robust cost, number of sightings used, sum of squared pixels, downweighted count.
fn cost(
    state: &State,
    given: &[Camera],
    info: &PriorInfo,
    tracks: &[StaticTrack],
    p: &AdjustParams,
) -> (f64, usize, f64, usize) {
    let per: Vec<(f64, usize, f64, usize)> = tracks
        .par_iter()
        .enumerate()
        .map(|(i, t)| {
            let mut acc = (0.0, 0, 0.0, 0);
            for (&f, uv) in t.frames.iter().zip(&t.uvs) {
                if let Some((r, _, _)) = sighting(
                    &state.rot[f],
                    &state.center[f],
                    &given[f],
                    &state.points[i],
                    *uv,
                ) {
                    let n = r.norm();
                    let (rho, w) = huber(n, p.huber_px);
                    acc.0 += rho / (p.noise_px * p.noise_px);
                    acc.1 += 1;
                    acc.2 += n * n;
                    acc.3 += usize::from(w < 1.0);
                }
            }
            acc
        })
        .collect();
    let mut total = per.iter().fold((0.0, 0, 0.0, 0), |a, b| {
        (a.0 + b.0, a.1 + b.1, a.2 + b.2, a.3 + b.3)
    });
    let x: Vec<Vector6<f64>> = (0..given.len())
        .map(|f| state.correction(given, f))
        .collect();
    total.0 += info.energy(&x);
    total
}

/// Per point: `L_p⁻¹` factors and the blocks needed for the reduced system.
struct PointBlocks {
    /// `(frame, W_fp)` per sighting.
    w: Vec<(usize, Matrix6x3<f64>)>,
    /// `(frame, J_cᵀ J_c w, J_cᵀ r w)` per sighting: its share of the pose block and gradient.
    pose: Vec<(usize, Matrix6<f64>, Vector6<f64>)>,
    /// `V_p` (damped).
    v: Matrix3<f64>,
    /// `∇_p`.
    grad: Vector3<f64>,
}

/// One robust bundle adjustment of poses and static points, the poses starting at `start`
/// with priors of information `info` ([`PriorInfo::new`], built once for every round)
/// centred on `given`. `None` when the reduced system cannot be factored.
pub fn adjust(
    given: &[Camera],
    start: &[Camera],
    info: &PriorInfo,
    tracks: &[StaticTrack],
    p: &AdjustParams,
) -> Option<Adjusted> {
    let nf = given.len();
    let mut state = State {
        rot: start.iter().map(|c| c.w_from_cam.rotation).collect(),
        center: start
            .iter()
            .map(|c| c.w_from_cam.translation.vector)
            .collect(),
        points: tracks.iter().map(|t| t.p_in_w).collect(),
    };
    let (mut e, n0, ss0, _) = cost(&state, given, info, tracks, p);
    let rms0 = (ss0 / n0.max(1) as f64).sqrt();
    let mut lambda = 1e-4;
    let inv_var = 1.0 / (p.noise_px * p.noise_px);
    for _ in 0..p.max_iterations {
        // Normal equations at the current state (IRLS weights from the current residuals).
        let mut u: Vec<Matrix6<f64>> = (0..nf).map(|f| info.block(f)).collect();
        let x: Vec<Vector6<f64>> = (0..nf).map(|f| state.correction(given, f)).collect();
        let mut grad_c: Vec<Vector6<f64>> = info.times(&x);
        let blocks: Vec<PointBlocks> = tracks
            .par_iter()
            .enumerate()
            .map(|(i, t)| {
                let mut b = PointBlocks {
                    w: Vec::with_capacity(t.frames.len()),
                    pose: Vec::with_capacity(t.frames.len()),
                    v: Matrix3::zeros(),
                    grad: Vector3::zeros(),
                };
                for (&f, uv) in t.frames.iter().zip(&t.uvs) {
                    if let Some((r, jc, js)) = sighting(
                        &state.rot[f],
                        &state.center[f],
                        &given[f],
                        &state.points[i],
                        *uv,
                    ) {
                        let (_, w) = huber(r.norm(), p.huber_px);
                        let w = w * inv_var;
                        b.w.push((f, jc.transpose() * js * w));
                        b.pose
                            .push((f, jc.transpose() * jc * w, jc.transpose() * r * w));
                        b.v += js.transpose() * js * w;
                        b.grad += js.transpose() * r * w;
                    }
                }
                b
            })
            .collect();
        // Pose blocks and gradients, summed in track and frame order (deterministic sums).
        for b in &blocks {
            for (f, jtj, jtr) in &b.pose {
                u[*f] += jtj;
                grad_c[*f] += jtr;
            }
        }
        let solve = |lambda: f64| -> Option<(DVector<f64>, Vec<Vector3<f64>>)> {
            let n = 6 * nf;
            let mut s = DMatrix::<f64>::zeros(n, n);
            let mut rhs = DVector::<f64>::zeros(n);
            for f in 0..nf {
                let mut uf = u[f];
                for k in 0..6 {
                    uf[(k, k)] *= 1.0 + lambda;
                }
                s.view_mut((6 * f, 6 * f), (6, 6)).copy_from(&uf);
                rhs.rows_mut(6 * f, 6).copy_from(&(-grad_c[f]));
            }
            info.add_coupling(&mut s);
            let mut g = DMatrix::<f64>::zeros(n, 3 * blocks.len());
            let mut vinv = Vec::with_capacity(blocks.len());
            for (i, b) in blocks.iter().enumerate() {
                let mut v = b.v;
                for k in 0..3 {
                    v[(k, k)] *= 1.0 + lambda;
                }
                let Some(ch) = v.cholesky() else {
                    vinv.push(None);
                    continue;
                };
                let l_inv = ch.l().try_inverse()?;
                let y = l_inv * b.grad;
                for (f, w) in &b.w {
                    let bk = w * l_inv.transpose();
                    g.view_mut((6 * f, 3 * i), (6, 3)).copy_from(&bk);
                    let add = bk * y;
                    for k in 0..6 {
                        rhs[6 * f + k] += add[k];
                    }
                }
                vinv.push(Some(ch.inverse()));
            }
            s -= &g * g.transpose();
            let ch = s.cholesky()?;
            let dc = ch.solve(&rhs);
            let dp = blocks
                .iter()
                .zip(&vinv)
                .map(|(b, vi)| match vi {
                    None => Vector3::zeros(),
                    Some(vi) => {
                        let mut wdc = Vector3::zeros();
                        for (f, w) in &b.w {
                            wdc += w.transpose() * dc.rows(6 * f, 6);
                        }
                        vi * (-b.grad - wdc)
                    }
                })
                .collect();
            Some((dc, dp))
        };
        let Some((dc, dp)) = solve(lambda) else {
            lambda *= 10.0;
            continue;
        };
        let trial = State {
            rot: (0..nf)
                .map(|f| {
                    Rot3::from_scaled_axis(V3::new(dc[6 * f], dc[6 * f + 1], dc[6 * f + 2]))
                        * state.rot[f]
                })
                .collect(),
            center: (0..nf)
                .map(|f| state.center[f] + V3::new(dc[6 * f + 3], dc[6 * f + 4], dc[6 * f + 5]))
                .collect(),
            points: state.points.iter().zip(&dp).map(|(s, d)| s + d).collect(),
        };
        let (e_trial, ..) = cost(&trial, given, info, tracks, p);
        let step = dc.amax();
        if e_trial <= e {
            let done = (e - e_trial) <= 1e-10 * e.max(1.0) || step < 1e-10;
            state = trial;
            e = e_trial;
            lambda = (lambda * 0.1).max(1e-9);
            if done {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e6 {
                break;
            }
        }
    }
    // The posterior: the undamped reduced system at the solution.
    let (_, n1, ss1, down) = cost(&state, given, info, tracks, p);
    let post = posterior(&state, given, info, tracks, p)?;
    let (covariance, conditional) = (post.marginal, post.conditional);
    let cameras = (0..nf)
        .map(|f| {
            let mut c = given[f].clone();
            c.w_from_cam = Iso3::from_parts(state.center[f].into(), state.rot[f]);
            let mut cov = [[0.0; 6]; 6];
            for (i, row) in cov.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = 0.5 * (covariance[f][(i, j)] + covariance[f][(j, i)]);
                }
            }
            c.pose_prior = Some(PosePrior::independent(cov));
            c
        })
        .collect();
    let corrections = (0..nf)
        .map(|f| {
            let x = state.correction(given, f);
            [x[0], x[1], x[2], x[3], x[4], x[5]]
        })
        .collect();
    Some(Adjusted {
        cameras,
        corrections,
        points: state.points,
        sightings: n1,
        downweighted: down,
        rms_px: [rms0, (ss1 / n1.max(1) as f64).sqrt()],
        conditional,
        draws: post.draws,
    })
}

/// One 6 × 6 covariance per frame.
type Covariances = Vec<Matrix6<f64>>;

/// The posterior of the poses at a solution, the points marginalized.
struct Posterior {
    /// The 6 × 6 marginal covariance of every pose (diagonal blocks of `S⁻¹`).
    marginal: Covariances,
    /// The covariance of every pose given the points (`U_f⁻¹`).
    conditional: Covariances,
    /// `AdjustParams::draws` joint draws from `N(0, S⁻¹)`.
    draws: Vec<Vec<[f64; 6]>>,
}

/// The posterior at `state` from the undamped reduced system `S`.
fn posterior(
    state: &State,
    given: &[Camera],
    info: &PriorInfo,
    tracks: &[StaticTrack],
    p: &AdjustParams,
) -> Option<Posterior> {
    let nf = given.len();
    let n = 6 * nf;
    let inv_var = 1.0 / (p.noise_px * p.noise_px);
    let mut s = DMatrix::<f64>::zeros(n, n);
    for f in 0..nf {
        s.view_mut((6 * f, 6 * f), (6, 6)).copy_from(&info.block(f));
    }
    let mut g = DMatrix::<f64>::zeros(n, 3 * tracks.len());
    for (i, t) in tracks.iter().enumerate() {
        let mut v = Matrix3::zeros();
        let mut ws = Vec::new();
        for (&f, uv) in t.frames.iter().zip(&t.uvs) {
            if let Some((r, jc, js)) = sighting(
                &state.rot[f],
                &state.center[f],
                &given[f],
                &state.points[i],
                *uv,
            ) {
                let (_, w) = huber(r.norm(), p.huber_px);
                let w = w * inv_var;
                let mut uf: Matrix6<f64> = s.fixed_view::<6, 6>(6 * f, 6 * f).into_owned();
                uf += jc.transpose() * jc * w;
                s.view_mut((6 * f, 6 * f), (6, 6)).copy_from(&uf);
                v += js.transpose() * js * w;
                ws.push((f, jc.transpose() * js * w));
            }
        }
        let Some(ch) = v.cholesky() else { continue };
        let l_inv_t = ch.l().try_inverse()?.transpose();
        for (f, w) in ws {
            g.view_mut((6 * f, 3 * i), (6, 3)).copy_from(&(w * l_inv_t));
        }
    }
    let conditional = (0..nf)
        .map(|f| {
            let u: Matrix6<f64> = s.fixed_view::<6, 6>(6 * f, 6 * f).into_owned();
            u.try_inverse().unwrap_or_else(Matrix6::zeros)
        })
        .collect();
    info.add_coupling(&mut s);
    s -= &g * g.transpose();
    let ch = s.cholesky()?;
    let draws = (0..p.draws)
        .map(|d| {
            use rand::SeedableRng;
            use rand_distr::Distribution;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(p.draw_seed);
            rng.set_stream(d as u64);
            let z = DVector::from_fn(n, |_, _| rand_distr::StandardNormal.sample(&mut rng));
            // Lᵀ x = z: Cov x = L⁻ᵀ L⁻¹ = S⁻¹.
            let x = ch.l_dirty().tr_solve_lower_triangular(&z)?;
            Some(
                (0..nf)
                    .map(|f| std::array::from_fn(|k| x[6 * f + k]))
                    .collect(),
            )
        })
        .collect::<Option<Vec<_>>>()?;
    let inv = ch.inverse();
    Some(Posterior {
        marginal: (0..nf)
            .map(|f| inv.fixed_view::<6, 6>(6 * f, 6 * f).into_owned())
            .collect(),
        conditional,
        draws,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use asfm_types::Intrinsics;

    fn camera(center: V3, rot: Rot3) -> Camera {
        Camera {
            time_s: 0.0,
            w_from_cam: Iso3::from_parts(center.into(), rot),
            intrinsics: Intrinsics {
                fx: 1000.0,
                fy: 1000.0,
                cx: 500.0,
                cy: 500.0,
                width: 1000,
                height: 1000,
            },
            sun_in_w: None,
            pose_prior: None,
        }
    }

    #[test]
    fn sighting_jacobians_match_finite_differences() {
        let rot = Rot3::from_euler_angles(0.3, -0.2, 0.1);
        let center = V3::new(0.5, -0.3, -8.0);
        let cam = camera(center, rot);
        let s = P3::new(0.4, 0.2, 1.0);
        let uv = [510.0, 490.0];
        let (r0, jc, js) = sighting(&rot, &center, &cam, &s, uv).unwrap();
        let h = 1e-6;
        for k in 0..6 {
            let mut d = V3::zeros();
            d[k % 3] = h;
            let (rot2, c2) = if k < 3 {
                (Rot3::from_scaled_axis(d) * rot, center)
            } else {
                (rot, center + d)
            };
            let (r1, ..) = sighting(&rot2, &c2, &cam, &s, uv).unwrap();
            let num = (r1 - r0) / h;
            let err = (num - jc.column(k)).norm();
            assert!(
                err < 1e-3 * (1.0 + num.norm()),
                "pose column {k}: {num} vs {}",
                jc.column(k)
            );
        }
        for k in 0..3 {
            let mut d = V3::zeros();
            d[k] = h;
            let (r1, ..) = sighting(&rot, &center, &cam, &(s + d), uv).unwrap();
            let num = (r1 - r0) / h;
            assert!((num - js.column(k)).norm() < 1e-3 * (1.0 + num.norm()));
        }
    }
}
