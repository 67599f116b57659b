//! # asfm-factor: factorization for affine cameras (seed 000, Tomasi-Kanade, Costeira-Kanade)
//!
//! **Takes** 2D tracks without known cameras (a 2F × P measurement matrix, possibly with
//! holes), and for the articulated case a kinematic tree with each part's points.
//! **Gives** metric motion and shape per rigid body, the multibody shape interaction matrix
//! with its grouping and ranks, rank-r completions of matrices with missing entries, and for
//! a kinematic tree every part's motion linked at its joints and the joint angles. The
//! pipeline stage [`stage::run`] turns `Observations` + `Segmentation` into a
//! [`asfm_types::Factorization`] (`factor.asfm`).
//!
//! | module | what | equations |
//! |---|---|---|
//! | [`tk`] | Tomasi-Kanade: registration, rank-3 SVD (faer), metric upgrade `G l = b`, `L = A Aᵀ`; the homogeneous rank-4 form | seed 000 eqs. 2-11, 26-36 |
//! | [`multibody`] | shape interaction matrix `Q = V Vᵀ`, grouping, rank per body | seed 000 eqs. 2, 13; Costeira-Kanade |
//! | [`lowrank`] | rank-r factorization with missing data: damped variable projection with a ridge continuation, restarts | Wiberg family (Okatani-Deguchi, Hong-Fitzgibbon) |
//! | [`planted`] | planted missing-data problems with track-shaped (banded) masks, for tests and benches | — |
//! | [`hierarchy`] | hierarchical factorization of a kinematic tree, linked-ends `a_t`, joint angles, 1-/2-DOF projection | seed 000 sec. 4, eqs. 14-25 |
//! | [`refine`] | articulated weak-perspective bundle adjustment after the hierarchy (ours) | — |
//! | [`hand`] | the seed 000 hand experiment (Table 2, Fig. 6) | seed 000 sec. 5 |
//! | [`stage`] | the `factor` pipeline stage | — |
//! | `scaled_ortho` | seed 001 eqs. 7-10 (owned by the rigid work) | seed 001 |
//!
//! **Conventions.** A 2F × P matrix is interleaved (row 2f = u of frame f, row 2f+1 = v);
//! [`Layout::Stacked`] converts seed 000's u-block-then-v-block order. Missing entries are a
//! mask ([`MatrixWithMask`]); a dense matrix with NaN converts with
//! [`MatrixWithMask::from_nan`].
//!
//! **Our choices** (the seeds are silent): the weak-perspective metric upgrade uses
//! `|i|² − |j|² = 0`, `i·j = 0` and fixes `|i₀| = 1`; when `L` is not positive definite its
//! eigenvalues below `1e-9 λ_max` are clamped (flagged in the result); the gauge puts frame 0's
//! camera rows on x and y. Multibody grouping is by connected components of `|Q| > τ max|Q|`
//! (exact on noise-free data; noisy data is the segment stage's job). The missing-data solver
//! uses the Kaufman-approximate VarPro Jacobian with Levenberg-Marquardt damping, horizontal
//! steps on orthonormal U and a ridge continuation `μ ‖V‖²`, μ → 0, from every random start
//! (which takes track-shaped masks from about 60-90 % of random starts at the best optimum to
//! all of them; see [`lowrank`]). The hand's
//! anatomical frames come from the calibrated hand model (see [`hierarchy`]); in the
//! hierarchy every part's orthonormality upgrade takes the root's per-frame scale as the known
//! right-hand side of seed 000 eqs. 30-31 (all parts share the frame's weak-perspective scale);
//! frames where a part shows fewer than four points are bridged from its nearest good frame;
//! and the articulated refinement of [`refine`] (default on) refits every frame's tree with
//! the calibrated model shapes held, which brings the reprojection error from about 2σ (the
//! linked-ends origins carry the parents' errors) to `σ·sqrt((n − d)/n)`.
//!
//! **Errors**: [`Error::BadInput`] (shapes, non-finite), [`Error::Degenerate`] (fewer than four
//! points, coplanar points, rank-deficient data, an all-missing row), [`Error::Numerical`];
//! never a panic on data.
//!
//! ```
//! use asfm_factor::stage::{run, Input, Params};
//! use asfm_sim::hand::{simulate, HandParams};
//! use asfm_types::{NoProgress, Segmentation};
//! // affine tracks of the simulated hand, segmented by the truth (an oracle)
//! let sim = simulate(&HandParams { frames: 12, ..HandParams::default() }).unwrap();
//! let labels = sim.truth.point_part.iter().map(|&k| Some(k)).collect();
//! let seg = Segmentation { labels, segments: 16, main_body: Some(0), method: "oracle".into() };
//! let input = Input { observations: &sim.observations, segmentation: &seg };
//! let out = run(&input, &Params::default(), &NoProgress).unwrap();
//! assert_eq!(out.segments.len(), 16);
//! assert!(out.segments.iter().all(|s| s.rms_px < 1e-6 && s.rank == 3));
//! ```
#![deny(missing_docs)]

pub mod hand;
pub mod hierarchy;
pub mod linalg;
pub mod lowrank;
pub mod measurement;
pub mod multibody;
pub mod planted;
pub mod refine;
pub mod scaled_ortho;
pub mod stage;
pub mod tk;

pub use hand::{AngleReport, HandReport, hand_experiment, hand_experiment_with};
pub use hierarchy::{
    ArticulatedPart, HierarchyParams, JointAngles, JointModel, MetricFrom, PartMotion,
    hierarchical_factorization, joint_angles,
};
pub use lowrank::{LowRankParams, LowRankReport, RestartOutcome, low_rank_missing};
pub use measurement::{Layout, MatrixWithMask};
pub use multibody::{MultibodyParams, MultibodyReport, multibody, shape_interaction};
pub use refine::{Refine, RefineParams, refine_articulated};
pub use tk::{
    CameraModel, HomogeneousFactorization, RigidFactorization, homogeneous_rank4, tomasi_kanade,
};

/// Errors of the factor crate: bad input, degenerate data, numerical failure kept apart.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter makes no sense.
    #[error("factor: invalid parameter `{field}`: {problem}")]
    InvalidParam {
        /// The field name.
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// The input is malformed (shapes, non-finite values).
    #[error("factor: bad input: {0}")]
    BadInput(String),
    /// The input is well formed but does not determine the answer (too few points, coplanar
    /// points, rank-deficient data, an all-missing row).
    #[error("factor: degenerate data: {0}")]
    Degenerate(String),
    /// A numerical method failed on data that looked well posed.
    #[error("factor: numerical failure: {0}")]
    Numerical(String),
}
