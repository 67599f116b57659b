//! # asfm-types: the data every stage shares
//!
//! asfm recovers an articulated model (rigid parts, their shapes, the kinematic tree and every
//! joint's axis, location and angle over time) from 2D feature tracks. Its stages are separate
//! crates joined only by the plain data defined here, in the spirit of OpenMVG's `sfm_data`:
//!
//! | artifact (file)          | type                  | made by      |
//! |--------------------------|-----------------------|--------------|
//! | `observations.asfm`      | [`Observations`]      | sim, import  |
//! | `truth.asfm`             | [`GroundTruth`]       | sim, import  |
//! | `screen.asfm`            | [`TrackScreen`]       | screen       |
//! | `rayspace.asfm`          | [`RaySpace`]          | rayspace     |
//! | `segmentation.asfm`      | [`Segmentation`]      | segment      |
//! | `rigid.asfm`             | [`RigidBodies`]       | rigid        |
//! | `merged.asfm`            | [`Merged`]            | merge        |
//! | `chain.asfm`             | [`KinematicChain`]    | chain        |
//! | `model.asfm`             | [`ArticulatedModel`]  | articulate   |
//! | `factor.asfm`            | [`Factorization`]     | factor       |
//! | `evaluation.asfm`        | [`Evaluation`]        | evaluate     |
//!
//! Design decisions:
//! - **No I/O and no algorithms.** The container format lives in `asfm-io`; this crate only
//!   says what the data is and checks that it is self-consistent ([`Artifact::validate`]).
//! - **Ordered containers only** (`Vec`, `BTreeMap`), so that serializing the same value
//!   always gives the same bytes and artifacts can be compared by digest.
//! - **Indices, not pointers.** Frames, points, parts and joints are addressed by contiguous
//!   indices (`*_idx`, see [`ids`]); every cross-reference is checked by `validate()`.
//! - **Frames and names** follow `docs/CONVENTIONS.md`: transforms are `a_from_b`, points
//!   `p_in_w`; the world frame `w` is the Hill frame of the primary.
//!
//! ```
//! use asfm_types::{TrajectoryMatrix, Artifact};
//! let mut tracks = TrajectoryMatrix::new(2, 3);
//! tracks.set(0, 1, [10.0, 20.0]);
//! assert_eq!(tracks.get(0, 1), Some([10.0, 20.0]));
//! assert_eq!(tracks.get(1, 1), None);
//! assert_eq!(tracks.visible_count(), 1);
//! ```
#![deny(missing_docs)]

pub mod chain;
pub mod evaluation;
pub mod factor;
pub mod ids;
pub mod model;
pub mod observations;
pub mod progress;
pub mod rayspace;
pub mod rigid;
pub mod screen;
pub mod segmentation;
pub mod stats;
pub mod truth;

pub use chain::{
    ChainEdge, KinematicChain, MergeDecision, MergeTrial, Merged, Reassignment, TrialBasis,
};
pub use evaluation::Evaluation;
pub use factor::{Factorization, SegmentFactorization};
pub use ids::{FrameIdx, JointIdx, PartIdx, PointIdx, SegmentIdx};
pub use model::{ArticulatedModel, JointKind, ModelJoint, ModelPart, PoseSpread};
pub use observations::{Camera, Intrinsics, Observations, PosePrior, TrajectoryMatrix};
pub use progress::{NoProgress, Progress};
pub use rayspace::{CameraRefinement, PointRays, RaySpace, RayStatus, Sighting3};
pub use rigid::{RigidBodies, RigidBody};
pub use screen::{
    NoiseEstimate, NoiseMethod, PxLevel, RejectReason, RejectedSighting, TrackScreen,
};
pub use segmentation::Segmentation;
pub use truth::{ComponentTruth, GroundTruth, JointTruth, PartTruth, Slide};

/// Geometry aliases used throughout asfm (f64 everywhere).
pub mod geom {
    /// A rigid transform `a_from_b` (rotation then translation).
    pub type Iso3 = nalgebra::Isometry3<f64>;
    /// A 3D point.
    pub type P3 = nalgebra::Point3<f64>;
    /// A 3D vector.
    pub type V3 = nalgebra::Vector3<f64>;
    /// A unit 3D vector (axis).
    pub type Axis3 = nalgebra::Unit<nalgebra::Vector3<f64>>;
    /// A unit quaternion rotation.
    pub type Rot3 = nalgebra::UnitQuaternion<f64>;

    /// The chordal L2 mean of rotations (quaternions sign-aligned to the first, averaged,
    /// normalized). `None` for an empty list.
    pub fn mean_rotation(rs: &[Rot3]) -> Option<Rot3> {
        let first = rs.first()?;
        let mut acc = nalgebra::Vector4::zeros();
        for r in rs {
            let c = r.coords;
            let s = if c.dot(&first.coords) < 0.0 {
                -1.0
            } else {
                1.0
            };
            acc += c * s;
        }
        if acc.norm() < 1e-12 {
            return Some(*first);
        }
        Some(nalgebra::UnitQuaternion::from_quaternion(
            nalgebra::Quaternion::from(acc),
        ))
    }

    /// The unit eigenvector of the largest eigenvalue (the first of equal ones) of a symmetric
    /// 3 × 3 matrix, such as a scatter `Σ v vᵀ`; `None` when the eigensolver gives no finite
    /// vector.
    pub fn principal_direction(m: &nalgebra::Matrix3<f64>) -> Option<V3> {
        let e = m.symmetric_eigen();
        let mut best = 0;
        for i in 1..3 {
            if e.eigenvalues[i] > e.eigenvalues[best] {
                best = i;
            }
        }
        let a = e.eigenvectors.column(best).into_owned();
        (a.norm() > 0.5).then(|| a.normalize())
    }
}

/// The kind of an artifact file: the header records it and a reader checks it.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[repr(u16)]
pub enum ArtifactKind {
    /// [`Observations`]: what an inspector has (cameras, tracks).
    Observations = 1,
    /// [`GroundTruth`]: what only a simulation (or labels) knows.
    Truth = 2,
    /// [`RaySpace`]: per-point stationary flag and 3D estimates.
    RaySpace = 3,
    /// [`Segmentation`]: a label per point.
    Segmentation = 4,
    /// [`RigidBodies`]: per-segment motion and shape.
    Rigid = 5,
    /// [`Merged`]: segments after merging, with their rigid bodies and the merge log.
    Merged = 6,
    /// [`KinematicChain`]: the tree over merged components.
    Chain = 7,
    /// [`ArticulatedModel`]: parts, joints, angles.
    Model = 8,
    /// [`Evaluation`]: metrics against the truth.
    Evaluation = 9,
    /// [`Factorization`]: affine factorization per segment.
    Factor = 10,
    /// [`TrackScreen`]: the measured noise and the rejected sightings.
    Screen = 11,
}

impl ArtifactKind {
    /// Every kind, in numeric order.
    pub const ALL: [ArtifactKind; 11] = [
        ArtifactKind::Observations,
        ArtifactKind::Truth,
        ArtifactKind::RaySpace,
        ArtifactKind::Segmentation,
        ArtifactKind::Rigid,
        ArtifactKind::Merged,
        ArtifactKind::Chain,
        ArtifactKind::Model,
        ArtifactKind::Evaluation,
        ArtifactKind::Factor,
        ArtifactKind::Screen,
    ];

    /// The numeric code stored in a file header.
    pub fn code(self) -> u16 {
        self as u16
    }

    /// The kind for a header code, if it is one.
    pub fn from_code(code: u16) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.code() == code)
    }

    /// The kind whose [`ArtifactKind::name`] is `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The lowercase name used in file names and messages (`observations`, `truth`, ...).
    pub fn name(self) -> &'static str {
        match self {
            ArtifactKind::Observations => "observations",
            ArtifactKind::Truth => "truth",
            ArtifactKind::RaySpace => "rayspace",
            ArtifactKind::Segmentation => "segmentation",
            ArtifactKind::Rigid => "rigid",
            ArtifactKind::Merged => "merged",
            ArtifactKind::Chain => "chain",
            ArtifactKind::Model => "model",
            ArtifactKind::Evaluation => "evaluation",
            ArtifactKind::Factor => "factor",
            ArtifactKind::Screen => "screen",
        }
    }
}

impl std::fmt::Display for ArtifactKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A cross-reference or shape inconsistency found by [`Artifact::validate`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{artifact}: field `{field}`: {problem}")]
pub struct ValidationError {
    /// The artifact kind that failed.
    pub artifact: ArtifactKind,
    /// The field path, e.g. `cameras[3].intrinsics.fx`.
    pub field: String,
    /// What is wrong, phrased so that the fix is evident.
    pub problem: String,
}

impl ValidationError {
    /// Builds an error for `field` of `artifact`.
    pub fn new(
        artifact: ArtifactKind,
        field: impl Into<String>,
        problem: impl Into<String>,
    ) -> Self {
        Self {
            artifact,
            field: field.into(),
            problem: problem.into(),
        }
    }
}

/// Data that can be stored as an artifact file.
pub trait Artifact: serde::Serialize + serde::de::DeserializeOwned {
    /// The kind written into the header.
    const KIND: ArtifactKind;
    /// Checks internal consistency (sizes, cross-references, finite numbers).
    fn validate(&self) -> Result<(), ValidationError>;
    /// A few human-readable lines for `asfm inspect`.
    fn summary(&self) -> Vec<String>;
}

/// Helper for `validate()` implementations: fails unless `cond` holds.
pub(crate) fn ensure(
    cond: bool,
    artifact: ArtifactKind,
    field: impl FnOnce() -> String,
    problem: impl FnOnce() -> String,
) -> Result<(), ValidationError> {
    if cond {
        Ok(())
    } else {
        Err(ValidationError::new(artifact, field(), problem()))
    }
}
