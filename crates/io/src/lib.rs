//! # asfm-io: artifact files
//!
//! Every stage's output is stored as one artifact file: a small binary **header** followed by
//! the **payload**, the artifact value encoded with bincode 2 (serde). This crate is the only
//! place that knows the byte layout, so the encoding can be swapped (bincode is marked
//! unmaintained, RUSTSEC-2025-0141) by bumping [`FORMAT_VERSION`] and adding a reader for the
//! old version.
//!
//! ## Header layout (little endian)
//!
//! | bytes | field |
//! |-------|-------|
//! | 4     | magic `ASFM` |
//! | 2     | format version ([`FORMAT_VERSION`], 6) |
//! | 2     | artifact kind code ([`asfm_types::ArtifactKind::code`]) |
//! | 4     | header length in bytes, including this prefix and the header checksum |
//! | 2 + n | producing stage name (u16 length, UTF-8) |
//! | 4     | producing stage version |
//! | 32    | params digest (blake3 of the stage's canonical params JSON) |
//! | 2     | number of inputs, then per input: 2 + n name, 32 digest |
//! | 8     | payload length |
//! | 32    | payload blake3 |
//! | 8     | header checksum: the first 8 bytes of blake3 of every header byte before it |
//!
//! A reader checks, in this order: the magic (else "not an asfm file"), the format version
//! (newer or older than this build), the header length and checksum, the kind, the payload
//! length (truncated or trailing bytes), the payload checksum, then decodes and runs the
//! artifact's own `validate()`. Each failure is its own [`Error`] variant naming the file.
//!
//! Writes go to a temporary file in the same folder, are fsynced, then renamed over the
//! destination, so a reader sees the old file or the new one, never a partial one.
//!
//! The crate also reads and writes the files of other tools (docs/FORMATS.md, "Import
//! formats"): [`import`] reads tracks, cameras and labels CSV (streamed) and measurement
//! matrices, [`mat`] reads the numeric subset of MAT v5 (zlib-compressed elements included)
//! for Hopkins155-style files ([`import_mat`]), [`export`] writes CSV, npy, PLY, URDF, joint
//! CSV and JSON, and [`glb`] writes the articulated model as an animated glTF 2.0 binary (one
//! node per part in the kinematic tree, its points and convex hull, the joint angles per frame
//! as animation channels) with the gltf-rs crates, so that it plays in any glTF viewer.
//!
//! ```
//! use asfm_io::{Provenance, decode, encode};
//! use asfm_types::{Evaluation, Artifact};
//! let mut eval = Evaluation::default();
//! eval.set("reconstruction.e3d", Some(0.01));
//! let bytes = encode(&eval, &Provenance::new("evaluate", 1)).unwrap();
//! let (header, back): (_, Evaluation) = decode(&bytes, "memory".as_ref()).unwrap();
//! assert_eq!(header.kind, asfm_types::ArtifactKind::Evaluation);
//! assert_eq!(back, eval);
//! ```
#![deny(missing_docs)]

mod container;
pub mod export;
pub mod glb;
pub mod import;
mod inspect;
pub mod mat;

pub use container::{
    Digest, Error, FORMAT_VERSION, Header, MAGIC, Provenance, atomic_write, decode, digest_hex,
    encode, parse_header, read_artifact, read_header, write_artifact,
};
pub use import::{
    CsvImport, DenseMatrix, ImportError, MatImport, POSE_AXES, Place, import_csv, import_csv_noted,
    import_mat, pose_covariance_column, read_matrix, read_pose_covariances,
};
pub use inspect::{InspectReport, inspect};
pub use mat::{MatError, MatFile, MatVariable, read_mat};
