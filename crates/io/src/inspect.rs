//! `asfm inspect`: the header and a summary of any artifact.

use crate::container::{Error, Header, verified};
use asfm_types::{
    ArticulatedModel, Artifact, ArtifactKind, Evaluation, Factorization, GroundTruth,
    KinematicChain, Merged, Observations, RaySpace, RigidBodies, Segmentation,
};
use std::path::Path;

/// What `inspect` found.
#[derive(Debug, Clone)]
pub struct InspectReport {
    /// The checked header.
    pub header: Header,
    /// The artifact's own summary lines.
    pub summary: Vec<String>,
}

/// Reads any artifact file, checks it fully (header, checksums, decoding, validation) and
/// summarizes it. With `expected`, a file of another kind is an error.
pub fn inspect(path: &Path, expected: Option<ArtifactKind>) -> Result<InspectReport, Error> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        action: "reading",
        source,
    })?;
    let (header, _) = verified(&bytes, path)?;
    if let Some(kind) = expected.filter(|k| *k != header.kind) {
        return Err(Error::WrongKind {
            path: path.to_path_buf(),
            expected: kind,
            found: header.kind,
        });
    }
    fn sum<A: Artifact>(bytes: &[u8], path: &Path) -> Result<Vec<String>, Error> {
        crate::decode::<A>(bytes, path).map(|(_, a)| a.summary())
    }
    let summary = match header.kind {
        ArtifactKind::Observations => sum::<Observations>(&bytes, path)?,
        ArtifactKind::Truth => sum::<GroundTruth>(&bytes, path)?,
        ArtifactKind::RaySpace => sum::<RaySpace>(&bytes, path)?,
        ArtifactKind::Segmentation => sum::<Segmentation>(&bytes, path)?,
        ArtifactKind::Rigid => sum::<RigidBodies>(&bytes, path)?,
        ArtifactKind::Merged => sum::<Merged>(&bytes, path)?,
        ArtifactKind::Chain => sum::<KinematicChain>(&bytes, path)?,
        ArtifactKind::Model => sum::<ArticulatedModel>(&bytes, path)?,
        ArtifactKind::Evaluation => sum::<Evaluation>(&bytes, path)?,
        ArtifactKind::Factor => sum::<Factorization>(&bytes, path)?,
        ArtifactKind::Screen => sum::<asfm_types::TrackScreen>(&bytes, path)?,
    };
    Ok(InspectReport { header, summary })
}
