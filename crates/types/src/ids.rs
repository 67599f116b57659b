//! Index conventions.
//!
//! asfm addresses everything by contiguous indices into the `Vec`s of an artifact (COLMAP's
//! `*_idx`): a frame index is a row of the trajectory matrix, a point index a column, a part or
//! joint index a position in the model's lists. They are plain `usize` aliases rather than
//! newtypes because every stage does index arithmetic on them in tight loops; the alias names
//! keep signatures readable. Imported files may use sparse ids; the importer maps them to
//! indices and keeps the original ids in [`crate::Observations::point_ids`].

/// Row of the trajectory matrix (0-based image number).
pub type FrameIdx = usize;
/// Column of the trajectory matrix (0-based feature point number).
pub type PointIdx = usize;
/// A segment of a segmentation (0-based).
pub type SegmentIdx = usize;
/// A rigid part of a model or of the truth (0-based).
pub type PartIdx = usize;
/// A joint of a model or of the truth (0-based).
pub type JointIdx = usize;
