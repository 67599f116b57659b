//! The stage graph: names, order, and which artifacts each stage reads and writes.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A pipeline stage. The order of the variants is the order of the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StageName {
    /// Stage 0: simulate observations and truth.
    Sim,
    /// The alternative to `sim`: observations read from files (done by `asfm import`).
    Import,
    /// The tracks' noise level and their gross outliers (every later stage reads the
    /// screened tracks).
    Screen,
    /// Epipolar scores, stationary points, ray-space triangulation.
    Rayspace,
    /// Spectral segmentation.
    Segment,
    /// Per-segment rigid-body optimization.
    Rigid,
    /// Merging of over-segmented parts.
    Merge,
    /// Kinematic tree.
    Chain,
    /// Joints by Incremental Joint Addition.
    Articulate,
    /// Affine factorization (tracks without cameras).
    Factor,
    /// Metrics against the truth, and the figures.
    Evaluate,
}

/// An artifact file of the run folder (`<name>.asfm`).
pub type ArtifactName = &'static str;

impl StageName {
    /// Every stage.
    pub const ALL: [StageName; 11] = [
        StageName::Sim,
        StageName::Import,
        StageName::Screen,
        StageName::Rayspace,
        StageName::Segment,
        StageName::Rigid,
        StageName::Merge,
        StageName::Chain,
        StageName::Articulate,
        StageName::Factor,
        StageName::Evaluate,
    ];

    /// The stages of a run with known cameras, in order.
    pub const WITH_CAMERAS: [StageName; 8] = [
        StageName::Screen,
        StageName::Rayspace,
        StageName::Segment,
        StageName::Rigid,
        StageName::Merge,
        StageName::Chain,
        StageName::Articulate,
        StageName::Evaluate,
    ];

    /// The stages of a run on affine tracks (no cameras), in order.
    pub const WITHOUT_CAMERAS: [StageName; 4] = [
        StageName::Screen,
        StageName::Segment,
        StageName::Factor,
        StageName::Evaluate,
    ];

    /// The name used on the command line, in the manifest and in `--set` keys.
    pub fn as_str(self) -> &'static str {
        match self {
            StageName::Sim => "sim",
            StageName::Import => "import",
            StageName::Screen => "screen",
            StageName::Rayspace => "rayspace",
            StageName::Segment => "segment",
            StageName::Rigid => "rigid",
            StageName::Merge => "merge",
            StageName::Chain => "chain",
            StageName::Articulate => "articulate",
            StageName::Factor => "factor",
            StageName::Evaluate => "evaluate",
        }
    }

    /// The artifacts the stage writes.
    pub fn outputs(self) -> &'static [ArtifactName] {
        match self {
            StageName::Sim | StageName::Import => &["observations", "truth"],
            StageName::Screen => &["screen"],
            StageName::Rayspace => &["rayspace"],
            StageName::Segment => &["segmentation"],
            StageName::Rigid => &["rigid"],
            StageName::Merge => &["merged"],
            StageName::Chain => &["chain"],
            StageName::Articulate => &["model"],
            StageName::Factor => &["factor"],
            StageName::Evaluate => &["evaluation"],
        }
    }

    /// The artifacts the stage needs (evaluate reads whatever exists; see the runner).
    pub fn inputs(self, has_cameras: bool) -> &'static [ArtifactName] {
        match self {
            StageName::Sim | StageName::Import | StageName::Evaluate => &[],
            StageName::Screen => &["observations"],
            StageName::Rayspace => &["observations", "screen"],
            StageName::Segment if has_cameras => &["observations", "screen", "rayspace"],
            StageName::Segment => &["observations", "screen"],
            StageName::Rigid => &["observations", "screen", "rayspace", "segmentation"],
            StageName::Merge => &[
                "observations",
                "screen",
                "rayspace",
                "segmentation",
                "rigid",
            ],
            StageName::Chain => &["observations", "screen", "rayspace", "merged"],
            StageName::Articulate => &["observations", "screen", "rayspace", "merged", "chain"],
            StageName::Factor => &["observations", "screen", "segmentation"],
        }
    }

    /// Whether the stage needs known cameras.
    pub fn needs_cameras(self) -> bool {
        matches!(
            self,
            StageName::Rayspace
                | StageName::Rigid
                | StageName::Merge
                | StageName::Chain
                | StageName::Articulate
        )
    }

    /// Whether `--oracle` can replace this stage's output by one derived from the truth.
    pub fn has_oracle(self) -> bool {
        matches!(
            self,
            StageName::Rayspace
                | StageName::Segment
                | StageName::Rigid
                | StageName::Merge
                | StageName::Chain
                | StageName::Articulate
        )
    }
}

impl fmt::Display for StageName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for StageName {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        StageName::ALL
            .into_iter()
            .find(|n| n.as_str() == s)
            .ok_or_else(|| {
                let names: Vec<_> = StageName::ALL.iter().map(|n| n.as_str()).collect();
                format!("unknown stage `{s}`; the stages are {}", names.join(", "))
            })
    }
}
