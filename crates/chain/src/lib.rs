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
//! - since stage version 2 the weight is the larger of that distance and the pair's relative
//!   motion that neither a hinge nor a slider between them explains ([`unexplained_motion`],
//!   units): a true joint leaves the rigid fits' noise, a pair with a moving part between
//!   them (a dish and the bus under its gimbal) leaves that part's motion times the lever
//!   arm, even where their points touch;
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
/// v2: the edge weight is the larger of the gap and the motion no joint explains.
pub const STAGE_VERSION: u32 = 2;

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
    /// What an edge weighs: `"joint"` (default, stage v2) the larger of the mean closest
    /// distance and the relative motion that neither a hinge nor a slider between the pair
    /// explains ([`unexplained_motion`]); `"distance"` the closest distance alone (seed 001,
    /// stage v1).
    pub weight: EdgeWeight,
}

/// What a chain edge weighs (see [`Params::weight`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EdgeWeight {
    /// The mean closest distance between the pair (seed 001).
    Distance,
    /// max(closest distance, the motion no single joint between the pair explains).
    Joint,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            min_common_frames: 3,
            max_frames: 30,
            weight: EdgeWeight::Joint,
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
/// of the closest inlier point distance, units, or with [`EdgeWeight::Joint`] the larger of
/// that and [`unexplained_motion`] over the same frames; `None` with fewer than `min_common_frames`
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
    let mut w = sum / frames.len() as f64;
    if params.weight == EdgeWeight::Joint {
        w = w.max(unexplained_motion(a, b, &frames, &sa, &sb));
    }
    w.is_finite().then_some(w)
}

/// At most this many shape points of each side measure the unexplained motion (evenly spaced
/// in the body's list; the residual is an RMS over a rigid shape, which 64 points pin).
const MOTION_POINTS: usize = 64;

/// The relative motion between two bodies that no single joint explains, units: the RMS over
/// the common `frames` and (at most [`MOTION_POINTS`]) shape points of either side of the
/// displacement between where the other body's pose puts a point and where the best joint
/// model between the two puts it, the smaller of two models:
/// - *hinge*: `a_from_b(i) = Rot(â, φ_i) R_0` about a point `J_a = R_i J_b + t_i`: the axis is
///   the principal direction of `log(R_i R_refᵀ)`, `R_0` and the φ_i refined twice
///   (chordal mean, projection on the axis), the point the least squares of
///   `J_a − R_i J_b = t_i` (a ridge of 1e-3 per frame fixes its slide along the axis);
/// - *slider*: a constant rotation (the chordal mean) and translations on a line (their
///   principal direction).
///
/// Parts joined by a joint leave the rigid fits' noise (hundredths of a unit); a pair with a
/// moving part between them (a dish and the bus under its azimuth-elevation gimbal, links two
/// apart) leaves the middle joint's motion times the lever arm, tenths of a unit or more, so
/// the tree prefers the true neighbour even where the pair's points touch.
pub fn unexplained_motion(
    a: &RigidBody,
    b: &RigidBody,
    frames: &[(usize, usize, usize)],
    shape_a: &[P3],
    shape_b: &[P3],
) -> f64 {
    use asfm_types::geom::{Rot3, V3, principal_direction};
    use nalgebra::{Matrix3, Matrix6, UnitQuaternion, Vector6};
    if frames.is_empty() || shape_a.is_empty() || shape_b.is_empty() {
        return f64::INFINITY;
    }
    let sample = |s: &[P3]| -> Vec<V3> {
        evenly_spaced(&(0..s.len()).collect::<Vec<_>>(), MOTION_POINTS)
            .into_iter()
            .map(|k| s[k].coords)
            .collect()
    };
    let (xa, xb) = (sample(shape_a), sample(shape_b));
    // a_from_b per frame.
    let rel: Vec<(Rot3, V3)> = frames
        .iter()
        .map(|&(_, ia, ib)| {
            let p = a.w_from_body[ia].inverse() * b.w_from_body[ib];
            (p.rotation, p.translation.vector)
        })
        .collect();
    let n = rel.len() as f64;
    let chordal_mean = |rs: Vec<Rot3>| -> Rot3 {
        asfm_types::geom::mean_rotation(&rs).unwrap_or_else(Rot3::identity)
    };
    // The RMS displacement of both sides' points between the measured relative poses and the
    // model's (model rotation `m`, translation `mt` per frame), each side in the other's frame.
    let rms = |model: &dyn Fn(usize) -> (Matrix3<f64>, V3)| -> f64 {
        let mut sum = 0.0;
        let mut count = 0usize;
        for (i, (r, t)) in rel.iter().enumerate() {
            let (m, mt) = model(i);
            let r = r.to_rotation_matrix().into_inner();
            let d = r - m;
            let dt = t - mt;
            for x in &xb {
                sum += (d * x + dt).norm_squared();
            }
            // a's points in b's frame: rᵀ(x − t) against mᵀ(x − mt).
            let (rt, mtt) = (r.transpose(), m.transpose());
            for x in &xa {
                sum += (rt * (x - t) - mtt * (x - mt)).norm_squared();
            }
            count += xa.len() + xb.len();
        }
        (sum / count as f64).sqrt()
    };

    // Slider: constant rotation, translations on a line.
    let r0 = chordal_mean(rel.iter().map(|(r, _)| *r).collect());
    let t_mean = rel.iter().fold(V3::zeros(), |acc, (_, t)| acc + t) / n;
    let mut scatter = Matrix3::zeros();
    for (_, t) in &rel {
        let d = t - t_mean;
        scatter += d * d.transpose();
    }
    let dir = principal_direction(&scatter).unwrap_or_else(V3::x);
    let m0 = r0.to_rotation_matrix().into_inner();
    let slider = rms(&|i| {
        let t = rel[i].1;
        (m0, t_mean + dir * (t - t_mean).dot(&dir))
    });

    // Hinge: rotations about one axis (in a's frame), through one point.
    let reference = rel[rel.len() / 2].0;
    let mut scatter = Matrix3::zeros();
    for (r, _) in &rel {
        let v = (r * reference.inverse()).scaled_axis();
        scatter += v * v.transpose();
    }
    let axis = principal_direction(&scatter).unwrap_or_else(V3::x);
    let mut base = reference;
    let mut phi = vec![0.0; rel.len()];
    for _ in 0..2 {
        for (k, (r, _)) in rel.iter().enumerate() {
            phi[k] = (r * base.inverse()).scaled_axis().dot(&axis);
        }
        base = chordal_mean(
            rel.iter()
                .zip(&phi)
                .map(|((r, _), &p)| UnitQuaternion::from_scaled_axis(-axis * p) * r)
                .collect(),
        );
    }
    for (k, (r, _)) in rel.iter().enumerate() {
        phi[k] = (r * base.inverse()).scaled_axis().dot(&axis);
    }
    let rot: Vec<Matrix3<f64>> = phi
        .iter()
        .map(|&p| {
            (UnitQuaternion::from_scaled_axis(axis * p) * base)
                .to_rotation_matrix()
                .into_inner()
        })
        .collect();
    // J_a − M_i J_b = t_i in the least-squares sense, with a small ridge.
    let mut normal = Matrix6::<f64>::identity() * (1e-3 * n);
    let mut rhs = Vector6::<f64>::zeros();
    for ((_, t), m) in rel.iter().zip(&rot) {
        let mut jac = nalgebra::Matrix3x6::<f64>::zeros();
        jac.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&Matrix3::identity());
        jac.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-m));
        normal += jac.transpose() * jac;
        rhs += jac.transpose() * t;
    }
    let hinge = match normal.cholesky() {
        Some(ch) => {
            let j = ch.solve(&rhs);
            let (ja, jb) = (
                j.fixed_rows::<3>(0).into_owned(),
                j.fixed_rows::<3>(3).into_owned(),
            );
            rms(&|i| (rot[i], ja - rot[i] * jb))
        }
        None => f64::INFINITY,
    };
    slider.min(hinge)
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

    /// A gimbal: B (a housing at the origin) turns about z on A (fixed), C (a dish) about x
    /// through the origin on B; C's points touch A's (0.07 apart on average) more closely than
    /// B's (0.11).
    fn gimbal() -> Vec<RigidBody> {
        use asfm_types::geom::{Rot3, V3};
        let frames: Vec<usize> = (0..20).collect();
        let grid = |c: P3| -> Vec<P3> {
            (0..27)
                .map(|k| {
                    c + V3::new(
                        (k % 3) as f64 * 0.1,
                        ((k / 3) % 3) as f64 * 0.1,
                        (k / 9) as f64 * 0.1,
                    )
                })
                .collect()
        };
        let make = |s: usize, shape: Vec<P3>, pose: &dyn Fn(f64) -> Iso3| {
            let n = shape.len();
            RigidBody {
                segment: s,
                frames: frames.clone(),
                w_from_body: frames.iter().map(|&f| pose(f as f64 / 19.0)).collect(),
                points: (0..n).collect(),
                shape_in_body: shape,
                inlier: vec![true; n],
                point_rms_px: vec![0.5; n],
                cost: 0.0,
                reprojection_rms_px: 0.5,
                smoothness_weight: 0.0,
                iterations: 0,
                rejected_sightings: Vec::new(),
                residual_count: 0,
            }
        };
        let yaw = |t: f64| Rot3::from_axis_angle(&V3::z_axis(), 0.8 * t);
        // The elevation swings back and forth while the azimuth turns on: no single axis
        // carries the two (two joints at constant rates would nearly make one, their
        // commutator is second order).
        let pitch =
            |t: f64| Rot3::from_axis_angle(&V3::x_axis(), (std::f64::consts::TAU * t).sin());
        let mut dish = grid(P3::new(-0.25, -0.2, -0.1));
        dish.extend((0..20).map(|k| P3::new(-0.15, -0.4 - 0.1 * k as f64, 0.0)));
        vec![
            make(0, grid(P3::new(-0.5, -0.1, -0.1)), &|_| Iso3::identity()),
            make(1, grid(P3::new(-0.2, 0.15, -0.1)), &|t| {
                Iso3::from_parts(V3::zeros().into(), yaw(t))
            }),
            // The dish: a patch touching the bus and a reflector reaching 2 units out.
            make(2, dish, &|t| {
                Iso3::from_parts(V3::zeros().into(), yaw(t) * pitch(t))
            }),
        ]
    }

    #[test]
    fn the_unexplained_motion_separates_a_joint_from_a_pair_two_joints_apart() {
        let bodies = gimbal();
        let all = |a: &RigidBody, b: &RigidBody| {
            let cf = common_frames(a, b);
            unexplained_motion(a, b, &cf, &inlier_shape(a), &inlier_shape(b))
        };
        assert!(
            all(&bodies[0], &bodies[1]) < 1e-9,
            "{}",
            all(&bodies[0], &bodies[1])
        );
        assert!(
            all(&bodies[1], &bodies[2]) < 1e-9,
            "{}",
            all(&bodies[1], &bodies[2])
        );
        // Two joints apart: the yaw and the pitch together are no single axis.
        assert!(
            all(&bodies[0], &bodies[2]) > 0.05,
            "{}",
            all(&bodies[0], &bodies[2])
        );
        // A slider is a joint too.
        let mut slide = bodies[1].clone();
        slide.w_from_body = (0..20)
            .map(|f| Iso3::translation(0.05 * f as f64, 0.02 * f as f64, 0.0))
            .collect();
        assert!(all(&bodies[0], &slide) < 1e-9);
    }

    #[test]
    fn the_tree_hangs_a_gimbal_s_dish_from_its_housing_not_the_bus_it_touches() {
        let c = chain_of(gimbal(), Some(0));
        assert_eq!(c.parent, vec![None, Some(0), Some(1)]);
        let (obs, m) = merged(gimbal(), Some(0));
        let seed = run(
            &Input {
                observations: &obs,
                merged: &m,
            },
            &Params {
                weight: EdgeWeight::Distance,
                ..Params::default()
            },
            &asfm_types::NoProgress,
        )
        .unwrap();
        // The seed's distance alone hangs the dish from the bus it touches.
        assert_eq!(seed.parent[2], Some(0));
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
