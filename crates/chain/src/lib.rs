//! # asfm-chain: the kinematic tree over merged components (seed 001 "Build kinematic chain")
//!
//! **Takes** the observations and the merge artifact ([`asfm_types::Merged`]: components with
//! one rigid body each). **Gives** [`asfm_types::KinematicChain`] (`chain.asfm`): the parent of
//! every component, the tree edges in breadth-first order from the root, and the components
//! left out of the tree.
//!
//! **Implements** seed 001 "Build kinematic chain": a graph G with a node per component and
//! edges weighted by the average distance between the components over their common frames;
//! the kinematic chain is the minimum spanning tree of G (petgraph's Kruskal,
//! `petgraph::algo::min_spanning_tree`), rooted at the main body.
//!
//! **Our choices** where the seed is silent (docs/method/chain.md):
//! - the edge weight is the mean over the common frames (at most [`Params::max_frames`] of them,
//!   evenly spaced) of the **closest** distance between an inlier point of one component and
//!   one of the other, each placed in w by its body's pose × shape: touching parts weigh ~0
//!   whatever their size, which the centroid distance would not give;
//! - pairs with fewer than [`Params::min_common_frames`] common frames get no edge; a component
//!   with no edge, or one the root cannot reach, is listed in `isolated` with no parent, never
//!   linked at random;
//! - the root is the merged segmentation's main body, or (when there is none) the component with
//!   the most points, a choice the artifact's `root` records;
//! - ties in weight are broken by the component indices, so the tree is deterministic.
//!
//! ```
//! use asfm_types::geom::{Iso3, P3};
//! use asfm_types::{Merged, RigidBodies, RigidBody, Segmentation, NoProgress};
//! // Three bodies in a row along x, each a pair of points, still over 5 frames.
//! let body = |s: usize, x: f64| RigidBody {
//!     segment: s, frames: (0..5).collect(), w_from_body: vec![Iso3::translation(x, 0.0, 0.0); 5],
//!     points: vec![2 * s, 2 * s + 1], shape_in_body: vec![P3::origin(), P3::new(1.0, 0.0, 0.0)],
//!     inlier: vec![true; 2], point_rms_px: vec![0.0; 2], cost: 0.0,
//!     reprojection_rms_px: 0.0, smoothness_weight: 0.0, iterations: 0,
//!     rejected_sightings: vec![], residual_count: 0,
//! };
//! let merged = Merged {
//!     segmentation: Segmentation { labels: (0..6).map(|p| Some(p / 2)).collect(), segments: 3,
//!         main_body: Some(0), method: "example".into() },
//!     bodies: RigidBodies { bodies: vec![body(0, 0.0), body(1, 1.5), body(2, 3.0)], failures: vec![] },
//!     log: vec![],
//!     reassigned: Vec::new(),
//! };
//! let obs = asfm_types::Observations { times_s: vec![0.0; 5], cameras: None,
//!     tracks: asfm_types::TrajectoryMatrix::new(5, 6), point_ids: (0..6).collect(), source: "example".into() };
//! let chain = asfm_chain::run(&asfm_chain::Input { observations: &obs, merged: &merged },
//!     &asfm_chain::Params::default(), &NoProgress).unwrap();
//! assert_eq!(chain.parent, vec![None, Some(0), Some(1)]);
//! assert!((chain.edges[0].weight - 0.5).abs() < 1e-12);
//! ```
#![deny(missing_docs)]

use asfm_types::geom::P3;
use asfm_types::{ChainEdge, KinematicChain, Merged, Observations, Progress, RigidBody};
use petgraph::algo::min_spanning_tree;
use petgraph::data::Element;
use petgraph::graph::UnGraph;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Bump when the output changes for the same input.
pub const STAGE_VERSION: u32 = 1;

/// The artifacts chain reads.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    /// The tracks and cameras (their sizes are checked against the merged segmentation).
    pub observations: &'a Observations,
    /// The merged components with their rigid bodies.
    pub merged: &'a Merged,
}

/// Parameters of the chain stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Two components seen together in fewer frames get no edge, ≥ 1. Default 3.
    pub min_common_frames: usize,
    /// The closest distance is averaged over at most this many evenly spaced common frames,
    /// ≥ 1. Default 30 (the weight is a mean of a smooth quantity; 30 of 100 frames change it
    /// by far less than the gaps between the candidate edges).
    pub max_frames: usize,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            min_common_frames: 3,
            max_frames: 30,
        }
    }
}

impl Params {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        for (field, v) in [
            ("min_common_frames", self.min_common_frames),
            ("max_frames", self.max_frames),
        ] {
            if v == 0 {
                return Err(Error::InvalidParam {
                    field: field.into(),
                    problem: "must be at least 1, is 0".into(),
                });
            }
        }
        Ok(())
    }
}

/// Errors of the chain stage.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter makes no sense.
    #[error("chain: invalid parameter `{field}`: {problem}")]
    InvalidParam {
        /// The field name.
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// The merge artifact is inconsistent (or disagrees with the observations).
    #[error("chain: bad input: {0}")]
    BadInput(String),
}

/// The frames both bodies are seen in, with the index of each in either body's lists.
pub fn common_frames(a: &RigidBody, b: &RigidBody) -> Vec<(usize, usize, usize)> {
    a.common_frames(b)
}

fn evenly_spaced<T: Copy>(items: &[T], max: usize) -> Vec<T> {
    let n = items.len();
    if n <= max || max == 0 {
        return items.to_vec();
    }
    if max == 1 {
        return vec![items[0]];
    }
    (0..max)
        .map(|k| items[(k * (n - 1) + (max - 1) / 2) / (max - 1)])
        .collect()
}

fn inlier_shape(body: &RigidBody) -> Vec<P3> {
    body.shape_in_body
        .iter()
        .zip(&body.inlier)
        .filter(|(_, ok)| **ok)
        .map(|(p, _)| *p)
        .collect()
}

/// The closest distance between two point sets (+∞ when one is empty).
pub fn closest_distance(a: &[P3], b: &[P3]) -> f64 {
    let mut best = f64::INFINITY;
    for p in a {
        for q in b {
            best = best.min((p - q).norm_squared());
        }
    }
    best.sqrt()
}

/// The edge weight of a pair: the mean over (at most `max_frames` evenly spaced) common frames
/// of the closest inlier point distance, units; `None` with fewer than `min_common_frames`
/// common frames or no inlier point.
pub fn edge_weight(a: &RigidBody, b: &RigidBody, params: &Params) -> Option<f64> {
    let (sa, sb) = (inlier_shape(a), inlier_shape(b));
    let cf = common_frames(a, b);
    if cf.len() < params.min_common_frames || sa.is_empty() || sb.is_empty() {
        return None;
    }
    let frames = evenly_spaced(&cf, params.max_frames);
    let sum: f64 = frames
        .iter()
        .map(|&(_, ia, ib)| {
            let pa: Vec<P3> = sa.iter().map(|p| a.w_from_body[ia] * p).collect();
            let pb: Vec<P3> = sb.iter().map(|p| b.w_from_body[ib] * p).collect();
            closest_distance(&pa, &pb)
        })
        .sum();
    let w = sum / frames.len() as f64;
    w.is_finite().then_some(w)
}

/// Runs the chain stage.
pub fn run(
    input: &Input<'_>,
    params: &Params,
    progress: &dyn Progress,
) -> Result<KinematicChain, Error> {
    params.validate()?;
    let merged = input.merged;
    let seg = &merged.segmentation;
    let n = seg.segments;
    if seg.labels.len() != input.observations.points() {
        return Err(Error::BadInput(format!(
            "the merged segmentation labels {} points but the observations hold {}",
            seg.labels.len(),
            input.observations.points()
        )));
    }
    // One body per component, by its segment index.
    let mut body_of: Vec<Option<&RigidBody>> = vec![None; n];
    for (i, b) in merged.bodies.bodies.iter().enumerate() {
        if b.segment >= n {
            return Err(Error::BadInput(format!(
                "bodies[{i}] names component {} of {n}",
                b.segment
            )));
        }
        if body_of[b.segment].is_some() {
            return Err(Error::BadInput(format!(
                "component {} has two rigid bodies",
                b.segment
            )));
        }
        if b.frames.len() != b.w_from_body.len()
            || b.shape_in_body.len() != b.inlier.len()
            || !b.frames.windows(2).all(|w| w[0] < w[1])
        {
            return Err(Error::BadInput(format!(
                "bodies[{i}]: needs increasing frames with one pose each and one inlier flag per shape point"
            )));
        }
        body_of[b.segment] = Some(b);
    }
    let root = match seg.main_body {
        Some(m) if m < n => m,
        Some(m) => {
            return Err(Error::BadInput(format!(
                "main body {m} is not one of the {n} components"
            )));
        }
        None => {
            let sizes = seg.sizes();
            (0..n)
                .max_by(|&a, &b| sizes[a].cmp(&sizes[b]).then(b.cmp(&a)))
                .unwrap_or(0)
        }
    };
    if n == 0 {
        return Ok(KinematicChain {
            components: 0,
            root: 0,
            parent: Vec::new(),
            edges: Vec::new(),
            isolated: Vec::new(),
        });
    }

    // Edge weights of every pair, in parallel, collected in a fixed order.
    let pairs: Vec<(usize, usize)> = (0..n)
        .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
        .collect();
    progress.start("chain: distances", pairs.len() as u64);
    let weights: Vec<Option<f64>> = pairs
        .par_iter()
        .map(|&(a, b)| {
            let w = match (body_of[a], body_of[b]) {
                (Some(ba), Some(bb)) => edge_weight(ba, bb, params),
                _ => None,
            };
            progress.advance(1);
            w
        })
        .collect();
    progress.finish();

    // Minimum spanning forest; the weight carries the indices so ties break the same way always.
    let mut graph: UnGraph<usize, (f64, usize, usize)> = UnGraph::with_capacity(n, pairs.len());
    let nodes: Vec<_> = (0..n).map(|c| graph.add_node(c)).collect();
    for (&(a, b), w) in pairs.iter().zip(&weights) {
        if let Some(w) = w {
            graph.add_edge(nodes[a], nodes[b], (*w, a, b));
        }
    }
    let mut adjacent: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for element in min_spanning_tree(&graph) {
        if let Element::Edge {
            source,
            target,
            weight,
        } = element
        {
            adjacent[source].push((target, weight.0));
            adjacent[target].push((source, weight.0));
        }
    }
    for list in &mut adjacent {
        list.sort_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)));
    }

    // Breadth-first from the root: parents and edges in order.
    let mut parent = vec![None; n];
    let mut seen = vec![false; n];
    let mut edges = Vec::new();
    let mut queue = VecDeque::from([root]);
    seen[root] = true;
    while let Some(c) = queue.pop_front() {
        for &(d, w) in &adjacent[c] {
            if !seen[d] {
                seen[d] = true;
                parent[d] = Some(c);
                edges.push(ChainEdge {
                    parent: c,
                    child: d,
                    weight: w,
                });
                queue.push_back(d);
            }
        }
    }
    let isolated = (0..n).filter(|&c| !seen[c]).collect();
    Ok(KinematicChain {
        components: n,
        root,
        parent,
        edges,
        isolated,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use asfm_types::geom::Iso3;
    use asfm_types::{Artifact, RigidBodies, Segmentation, TrajectoryMatrix};

    fn body(s: usize, frames: Vec<usize>, x: f64) -> RigidBody {
        let nf = frames.len();
        RigidBody {
            segment: s,
            frames,
            w_from_body: vec![Iso3::translation(x, 0.0, 0.0); nf],
            points: vec![s],
            shape_in_body: vec![P3::origin()],
            inlier: vec![true],
            point_rms_px: vec![0.0],
            cost: 0.0,
            reprojection_rms_px: 0.0,
            smoothness_weight: 0.0,
            iterations: 0,
            rejected_sightings: Vec::new(),
            residual_count: 0,
        }
    }

    fn merged(bodies: Vec<RigidBody>, main: Option<usize>) -> (Observations, Merged) {
        let n = bodies.len();
        let obs = Observations {
            times_s: vec![0.0; 10],
            cameras: None,
            tracks: TrajectoryMatrix::new(10, n),
            point_ids: (0..n as u64).collect(),
            source: "test".into(),
        };
        let m = Merged {
            segmentation: Segmentation {
                labels: (0..n).map(Some).collect(),
                segments: n,
                main_body: main,
                method: "test".into(),
            },
            bodies: RigidBodies {
                bodies,
                failures: vec![],
            },
            log: vec![],
            reassigned: Vec::new(),
        };
        (obs, m)
    }

    fn chain_of(bodies: Vec<RigidBody>, main: Option<usize>) -> KinematicChain {
        let (obs, m) = merged(bodies, main);
        let c = run(
            &Input {
                observations: &obs,
                merged: &m,
            },
            &Params::default(),
            &asfm_types::NoProgress,
        )
        .unwrap();
        c.validate().unwrap();
        c
    }

    #[test]
    fn a_star_is_rooted_at_the_main_body() {
        // Main body at 0; three parts at 1, −1 and 0.5 + far: 3 -> nearest is 1.
        let f: Vec<usize> = (0..10).collect();
        let c = chain_of(
            vec![
                body(0, f.clone(), 0.0),
                body(1, f.clone(), 1.0),
                body(2, f.clone(), -1.2),
                body(3, f.clone(), 1.8),
            ],
            Some(0),
        );
        assert_eq!(c.root, 0);
        assert_eq!(c.parent, vec![None, Some(0), Some(0), Some(1)]);
        // Breadth-first: the root's children first, lighter edge first.
        let order: Vec<(usize, usize)> = c.edges.iter().map(|e| (e.parent, e.child)).collect();
        assert_eq!(order, vec![(0, 1), (0, 2), (1, 3)]);
        assert!(c.isolated.is_empty());
    }

    #[test]
    fn the_root_need_not_be_component_zero() {
        let f: Vec<usize> = (0..10).collect();
        let c = chain_of(
            vec![
                body(0, f.clone(), 2.0),
                body(1, f.clone(), 1.0),
                body(2, f.clone(), 0.0),
            ],
            Some(2),
        );
        assert_eq!(c.parent, vec![Some(1), Some(2), None]);
        assert_eq!(c.edges[0].parent, 2);
    }

    #[test]
    fn components_without_common_frames_are_isolated_not_linked() {
        let c = chain_of(
            vec![
                body(0, (0..10).collect(), 0.0),
                body(1, (0..10).collect(), 1.0),
                // Seen only in frames 0-1: fewer than 3 common frames with anyone.
                body(2, vec![0, 1], 0.5),
                // 3 and 4 see each other but not the root's group.
                body(3, vec![], 0.0),
            ],
            Some(0),
        );
        assert_eq!(c.parent, vec![None, Some(0), None, None]);
        assert_eq!(c.isolated, vec![2, 3]);
    }

    #[test]
    fn weight_is_the_mean_closest_distance_over_common_frames() {
        // b moves away along x by 0.1 per frame: closest distance 1 + 0.1 f, mean over 0..9 = 1.45.
        let a = body(0, (0..10).collect(), 0.0);
        let mut b = body(1, (0..10).collect(), 0.0);
        b.w_from_body = (0..10)
            .map(|f| Iso3::translation(1.0 + 0.1 * f as f64, 0.0, 0.0))
            .collect();
        let p = Params {
            max_frames: 100,
            ..Params::default()
        };
        let w = edge_weight(&a, &b, &p).unwrap();
        assert!((w - 1.45).abs() < 1e-12, "weight {w}");
    }

    #[test]
    fn no_main_body_roots_at_the_largest_component() {
        let f: Vec<usize> = (0..10).collect();
        let (obs, mut m) = merged(vec![body(0, f.clone(), 0.0), body(1, f.clone(), 1.0)], None);
        m.segmentation.labels = vec![Some(1), Some(1)];
        let c = run(
            &Input {
                observations: &obs,
                merged: &m,
            },
            &Params::default(),
            &asfm_types::NoProgress,
        )
        .unwrap();
        assert_eq!(c.root, 1);
        assert_eq!(c.parent, vec![Some(1), None]);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let f: Vec<usize> = (0..10).collect();
        let (obs, mut m) = merged(vec![body(0, f.clone(), 0.0), body(1, f, 1.0)], Some(0));
        m.bodies.bodies[1].segment = 7;
        let e = run(
            &Input {
                observations: &obs,
                merged: &m,
            },
            &Params::default(),
            &asfm_types::NoProgress,
        );
        assert!(matches!(e, Err(Error::BadInput(_))));
        m.bodies.bodies[1].segment = 1;
        m.segmentation.main_body = Some(5);
        assert!(matches!(
            run(
                &Input {
                    observations: &obs,
                    merged: &m
                },
                &Params::default(),
                &asfm_types::NoProgress
            ),
            Err(Error::BadInput(_))
        ));
        let p = Params {
            max_frames: 0,
            ..Params::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("max_frames"));
    }
}
