//! Outputs of the merge and chain stages.

use crate::{Artifact, ArtifactKind, RigidBodies, Segmentation, ValidationError, ensure};
use serde::{Deserialize, Serialize};

/// The outcome of one merge trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MergeDecision {
    /// The union's normalized cost was below γc × the mean of the two: merged.
    Merged,
    /// Rejected: the union does not move rigidly.
    Rejected,
    /// The union could not be optimized (no common frames, too few points).
    Failed,
    /// The union passed the test, but one of the two merged with a better partner (lower
    /// cost ratio) in the same round; the pair is retried against that union in the next round.
    Superseded,
}

/// Which union state a merge trial was judged on (merge stage version 14).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum TrialBasis {
    /// One side's fitted motion with the other side's points triangulated under it, no
    /// optimization: a rigid motion under which both sides pass.
    Start,
    /// The first round of the union's rigid fit.
    Probe,
    /// The whole reduced-effort trial fit.
    #[default]
    Trial,
    /// The trial continued from each side's motion in turn, the better kept.
    Refit,
    /// Not fitted: one side contains one side and the other the other side of a pair
    /// rejected clearly before (merge stage version 16), whose ratio and level are logged. A
    /// subset of a rigid body is rigid, so this union cannot be. Added in artifact format
    /// version 6.
    Inherited,
}

/// One pair tried by the merge stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MergeTrial {
    /// Merge round (0-based).
    pub round: u32,
    /// First component (index in that round's segmentation).
    pub a: usize,
    /// Second component.
    pub b: usize,
    /// The input segments that form component `a` (increasing).
    pub segments_a: Vec<usize>,
    /// The input segments that form component `b` (increasing).
    pub segments_b: Vec<usize>,
    /// Which adjacency matrix nominated the pair (`rotation`, `translation`, `centroid`, `min_distance`).
    pub nominated_by: String,
    /// Normalized cost of `a` alone.
    pub cost_a: f64,
    /// Normalized cost of `b` alone.
    pub cost_b: f64,
    /// Normalized cost of the union (NaN when it failed).
    pub cost_union: f64,
    /// The threshold γc × mean(cost_a, cost_b).
    pub threshold: f64,
    /// What was decided.
    pub decision: MergeDecision,
    /// The union state the costs were measured on.
    pub basis: TrialBasis,
}

/// The merge artifact: the merged segmentation, its rigid bodies and the log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Merged {
    /// Labels after merging (components).
    pub segmentation: Segmentation,
    /// One rigid body per component.
    pub bodies: RigidBodies,
    /// Every trial, in order.
    pub log: Vec<MergeTrial>,
    /// The points moved between components after merging, in order.
    #[serde(default)]
    pub reassigned: Vec<Reassignment>,
}

/// One point moved by the reassignment after merging: it reprojected poorly under its own
/// component's motion and clearly better under another's, or its component was dissolved
/// because another component explains each of its points. Component indices are those of the
/// round's component list (a dissolved component is removed after its round).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Reassignment {
    /// Reassignment round (0-based).
    pub round: u32,
    /// The track (trajectory-matrix column).
    pub point: usize,
    /// The component it left.
    pub from: usize,
    /// The component it joined.
    pub to: usize,
    /// Its reprojection RMS under `from`'s motion, pixels.
    pub rms_from_px: f64,
    /// Its reprojection RMS under `to`'s motion, pixels.
    pub rms_to_px: f64,
}

impl Artifact for Merged {
    const KIND: ArtifactKind = ArtifactKind::Merged;

    fn validate(&self) -> Result<(), ValidationError> {
        self.segmentation.validate().map_err(|e| {
            ValidationError::new(Self::KIND, format!("segmentation.{}", e.field), e.problem)
        })?;
        self.bodies
            .validate()
            .map_err(|e| ValidationError::new(Self::KIND, format!("bodies.{}", e.field), e.problem))
    }

    fn summary(&self) -> Vec<String> {
        let merged = self
            .log
            .iter()
            .filter(|t| t.decision == MergeDecision::Merged)
            .count();
        let mut lines = self.segmentation.summary();
        lines.push(format!(
            "merge trials: {}, merges: {merged}",
            self.log.len()
        ));
        lines.extend(self.log.iter().map(|t| {
            format!(
                "  round {} {:?} + {:?} ({}): cost {:.3} / {:.3}, union {:.3}, threshold {:.3} ({:?}): {:?}",
                t.round,
                t.segments_a,
                t.segments_b,
                t.nominated_by,
                t.cost_a,
                t.cost_b,
                t.cost_union,
                t.threshold,
                t.basis,
                t.decision
            )
        }));
        lines
    }
}

/// One edge of the kinematic tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChainEdge {
    /// Parent component.
    pub parent: usize,
    /// Child component.
    pub child: usize,
    /// The edge's weight in the spanning tree, units: the mean closest distance between the
    /// two over common frames, or (chain v2's default) the larger of that and their relative
    /// motion that no single joint explains.
    pub weight: f64,
}

/// The kinematic tree over merged components (minimum spanning tree rooted at the main body).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KinematicChain {
    /// Number of components (merged segments).
    pub components: usize,
    /// The root component (main body).
    pub root: usize,
    /// Parent of every component; `None` for the root and for isolated components.
    pub parent: Vec<Option<usize>>,
    /// Tree edges, parent before child, in breadth-first order from the root.
    pub edges: Vec<ChainEdge>,
    /// Components left out of the tree: those that share no frame with any other, and any
    /// other component the root cannot reach through common frames (never linked at random).
    pub isolated: Vec<usize>,
}

impl Artifact for KinematicChain {
    const KIND: ArtifactKind = ArtifactKind::Chain;

    fn validate(&self) -> Result<(), ValidationError> {
        let k = Self::KIND;
        let n = self.components;
        ensure(
            self.parent.len() == n,
            k,
            || "parent".into(),
            || format!("has {} entries for {n} components", self.parent.len()),
        )?;
        ensure(
            self.root < n.max(1),
            k,
            || "root".into(),
            || format!("is {} of {n}", self.root),
        )?;
        for (i, e) in self.edges.iter().enumerate() {
            ensure(
                e.parent < n && e.child < n && e.parent != e.child,
                k,
                || format!("edges[{i}]"),
                || "names a component that does not exist".into(),
            )?;
            ensure(
                self.parent[e.child] == Some(e.parent),
                k,
                || format!("edges[{i}]"),
                || "disagrees with `parent`".into(),
            )?;
        }
        Ok(())
    }

    fn summary(&self) -> Vec<String> {
        let mut lines = vec![format!(
            "components: {}, root: {}, joints: {}, isolated: {:?}",
            self.components,
            self.root,
            self.edges.len(),
            self.isolated
        )];
        for e in &self.edges {
            lines.push(format!(
                "  {} -> {} (weight {:.3})",
                e.parent, e.child, e.weight
            ));
        }
        lines
    }
}
