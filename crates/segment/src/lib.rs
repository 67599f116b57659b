//! # asfm-segment: spectral segmentation of feature tracks into rigid-motion groups
//!
//! **Takes** the [`Observations`] (F × P tracks with holes, cameras when known) and, when the
//! cameras are known, the [`RaySpace`] of the rayspace stage (stationary flags, a 3D estimate
//! per sighting). **Gives** a [`Segmentation`]: a label per point (`None` for points that
//! cannot be segmented), the number of segments and which one is the main body.
//!
//! **Implements** seed 001, "Segment points":
//! 1. *Main body first*: the points the rayspace flags stationary (epipolar score below γs)
//!    form segment 0 ([`MainBody`]).
//! 2. *Affinities over common frames* ([`AffinityKind`]): the seed's image range and 2D
//!    velocity; 3D rigidity, the standard deviation of the distance between the two points'
//!    rayspace estimates over their common frames (0 for two points of one rigid body; the
//!    default with cameras, the most discriminative); and the local subspace affinity (LSA,
//!    Yan & Pollefeys 2006) for affine tracks without cameras. Pairs with fewer than
//!    [`Params::min_common_frames`] common frames get no affinity.
//! 3. *Spectral clustering* on the normalized Laplacian `L = I − D^{-1/2} W D^{-1/2}`, per
//!    connected component of the affinity graph: the k smallest eigenvectors (faer's dense
//!    self-adjoint eigensolver for small components; for large ones block Lanczos with full
//!    re-orthogonalization on the sparse `D^{-1/2} W D^{-1/2}` through a Chebyshev filter,
//!    its Ritz vectors from the same faer eigensolver, Chebyshev-filtered subspace iteration
//!    as the fallback), rows
//!    normalized, k-means with greedy k-means++ starts and restarts ([`Method::Kmeans`]); or
//!    recursive 2-way normalized cuts ([`Method::RecursiveNcut`]), the alternative the seed
//!    also tried.
//! 4. *Over-segmentation*: `k` defaults to 22 (the seed's NMC value; the pipeline sets 10 for
//!    a fly-by); `k = "auto"` picks the eigengap. For tracks without cameras (RSIM) `auto`
//!    caps the count by the rank the tracks support at their measured noise and chooses it
//!    by the spectral score or, with [`CountMethod::Residual`], by the geometric AIC of the
//!    refined subspaces' residuals ([`affine_count_evidence`] shows the evidence).
//! 5. *Refinement by k-motions* (ours, [`Refine::Motions`], with cameras and a rayspace): a
//!    rigid motion per segment and frame is fitted (Procrustes on the rayspace estimates, then
//!    triangulation, a joint smooth correction and resection on the reprojection error), every
//!    point is triangulated as static in its own and its nearest segments' moving frames
//!    (eqs. 3-4 with the cameras composed with the motion), and a point its own segment does
//!    not explain (χ² test against the pixel noise, estimated from the main body) moves to the
//!    segment whose residual is lower by more than the noise allows (a margin `z²` with
//!    `P ≤ α` whatever the two models' difference); the main body's motion is the identity.
//!    Rounds of reassignment and refits until nothing moves ([`refine_labels`]).
//!
//! **Our choices** where the seed is silent (see `docs/method/segment.md`):
//! - The graph is sparse: the union of every point's [`Params::neighbours`] nearest lists.
//!   This keeps the eigenproblem O(P) in memory and lets points of one part that share no
//!   frame be linked through chains of points that do.
//! - Rigidity weights use local scaling `exp(−x²/(σ_p σ_q))` (Zelnik-Manor & Perona 2004),
//!   σ_p the dissimilarity to p's 7th neighbour, so no absolute noise level is needed.
//! - The main body is checked: a stationary-flagged point whose static position reprojects
//!   with an RMS above [`Params::main_body_max_rms_px`] over its whole track is sent to the
//!   spectral step ([`MainBody::Checked`]).
//! - `k` counts every segment, the main body included, and is shared among the connected
//!   components in proportion to their sizes (D'Hondt), at least one each; components with
//!   fewer than [`Params::min_segment_points`] points stay unlabeled.
//! - Rigidity neighbours are the most rigid among a point's 60 nearest (mean 3D distance):
//!   a short overlap far away, where little relative motion happens, would otherwise look as
//!   rigid as the point's own body.
//! - k-means is our own Lloyd with scikit-learn's greedy k-means++ starts, not
//!   linfa-clustering's `KMeans`: on the default NMC scene linfa took about 100 ms for 10
//!   restarts and reached a worse inertia (229.6 against 190.8 for scikit-learn's best of 10
//!   on the same embedding); ours takes about 4 ms and follows scikit-learn step for step,
//!   so that the peer benchmarks can run the same algorithm from the same starts
//!   ([`kmeans_restarts`] exposes them).
//! - LSA works on complete tracks; points with missing sightings stay unlabeled in LSA mode.
//!   The tracks are centred per row and lifted by a constant row, so that the image offset
//!   shared by all tracks is not a direction common to every body's subspace.
//! - The refinement exists because the rigidity affinity sees the rayspace's 3D estimates of
//!   moving points (median error 0.07 units on the default NMC, 0.25 on the fly-by), which
//!   blur adjacent arm parts, while the tracks are good to the pixel noise: over sim seeds 1–5
//!   × segment seeds 1–4 it raises the purity from 0.982 to 0.993 (NMC) and from 0.955 to
//!   0.988 (fly-by); see `docs/method/segment.md`, section 4.
//!
//! **The steps, public**: [`run`] is [`affinity_graph`] (main body and the sparse affinity
//! graph, an [`AffinityGraph`]) followed by [`spectral_labels`] (its [`Component`]s with their
//! shares of `k` and seeds from [`AffinityGraph::components`], each split by
//! [`split_component`]); [`spectral_embedding`] gives the eigenpairs one split clusters and
//! [`AffinityGraph::edges_within`] a component's affinity matrix, [`kmeans_restarts`] the
//! k-means restarts of one split with their starts. The peer benchmarks (`tools/peers`) hand
//! that matrix and those starts to scikit-learn and time [`split_component`] on it. With
//! cameras, [`refine_labels`] (step 5) follows [`spectral_labels`].
//!
//! **Determinism**: all randomness comes from [`Params::seed`] (ChaCha8 for the eigensolver
//! start and for every k-means restart, salted per component and restart); the affinity
//! pairs run on rayon, each pair computed once and bit-identical from either side, and the
//! neighbour sets are order-independent selections; eigensolvers run sequentially; k-means
//! restarts run in parallel and the first of lowest inertia wins; the refinement fits each
//! segment's motion inside one rayon task and decides every point from the same motions. The
//! labels are the same on any thread count.
//!
//! ```
//! use asfm_segment::{run, AffinityKind, Input, Params, SegmentCount};
//! let sim = asfm_sim::Params { frames: 12, points: 200, route: asfm_sim::Route::Flyby,
//!                              ..asfm_sim::Params::default() };
//! let scene = asfm_sim::run(&asfm_sim::Input::default(), &sim, &asfm_types::NoProgress).unwrap();
//! let params = Params { affinity: AffinityKind::RangeVelocity, k: SegmentCount::Fixed(4),
//!                       ..Params::default() };
//! let input = Input { observations: &scene.observations, rayspace: None };
//! let seg = run(&input, &params, &asfm_types::NoProgress).unwrap();
//! assert_eq!(seg.labels.len(), 200);
//! assert!(seg.segments <= 4 + 2);
//! assert!(seg.labels.iter().flatten().all(|&s| s < seg.segments));
//! ```
#![deny(missing_docs)]

mod affine;
mod affinity;
mod block;
mod block_lanczos;
mod graph;
mod kmeans;
mod lsa;
pub mod params;
mod refine;
mod spectral;

pub use affine::{CountEvidence, CountStep, NoiseRank};
pub use params::{
    AffinityKind, AutoWord, CountMethod, MainBody, Method, Params, Refine, SegmentCount,
};

use asfm_types::{Observations, Progress, RaySpace, RayStatus, Segmentation};
use rayon::prelude::*;
use spectral::Split;

/// Bump when the output changes for the same input (2: filtered Lanczos and our own k-means
/// replace the subspace iteration and linfa's k-means; 3: the fallback when Lanczos does not
/// converge is the block Chebyshev subspace iteration of `block.rs`; 4: the k-motions
/// refinement of the labels, [`Refine::Motions`]; 5: block Lanczos on a Chebyshev filter
/// replaces single-vector Lanczos: the eigenvectors agree to the 1e-8 residual tolerance, not
/// bit for bit, and the labels were unchanged on every scene `asfm-peers --fingerprint` checks;
/// 6: tracks without cameras are segmented by RSIM and k-subspaces refinement, not LSA;
/// 7: the main-body level from the measured noise; 8: `k = auto` without cameras caps the
/// counts and RSIM ranks by the rank the tracks support at their measured noise, and
/// [`CountMethod`] chooses between the spectral score and the residuals' geometric AIC).
pub const STAGE_VERSION: u32 = 8;

/// The artifacts the segment stage reads.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    /// Tracks (and cameras, when known).
    pub observations: &'a Observations,
    /// The rayspace stage's output; `None` for affine tracks without cameras (LSA mode).
    pub rayspace: Option<&'a RaySpace>,
}

/// What the stage gives: `segmentation.asfm`.
pub type Output = Segmentation;

/// Errors of the segment stage.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter is out of range.
    #[error("segment: invalid parameter `{field}`: {problem}")]
    InvalidParam {
        /// The field name, e.g. `k`.
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// The inputs disagree with each other (sizes) or lack what the chosen affinity needs.
    #[error("segment: bad input: {what}")]
    InvalidInput {
        /// What is wrong.
        what: String,
    },
    /// A numerical step failed (eigensolver, k-means).
    #[error("segment: numerical failure: {what}")]
    Numerical {
        /// Which step, on what size.
        what: String,
    },
}

/// The evidence behind `k = auto` for tracks without cameras: the noise and rank of the
/// complete core window, and for every candidate count `1..=k_cap` the refined subspaces'
/// residuals and description length (no early stop; [`run`] stops at the first count whose
/// successor does not lower it, with the same choice). For studies of the criterion
/// (`examples/auto_count.rs`).
pub fn affine_count_evidence(
    observations: &Observations,
    params: &Params,
) -> Result<CountEvidence, Error> {
    params.validate()?;
    affine::count_evidence(observations, params)
}

/// Runs the segment stage: [`affinity_graph`] (main body and affinity graph), then
/// [`spectral_labels`] (components, their shares of `k`, the spectral split of each).
pub fn run(input: &Input<'_>, params: &Params, progress: &dyn Progress) -> Result<Output, Error> {
    let affinity = checked_affinity(input, params)?;
    if affinity == AffinityKind::Rsim {
        progress.start("segment", 1);
        let out = affine::segment(input.observations, params)?;
        progress.advance(1);
        progress.finish();
        return Ok(out);
    }
    progress.start("segment", 3);
    let graph = build_affinity_graph(input, params, affinity)?;
    progress.advance(1);
    let labels = spectral_labels(&graph, params)?;
    progress.advance(1);
    let main = graph.has_main_body().then_some(0);
    let (labels, has_main) = match refine_step(input, params, &labels, main)? {
        Some(r) => (r.labels, r.has_main_body),
        None => (labels, graph.has_main_body()),
    };
    progress.advance(1);
    progress.finish();
    let method_name = match params.method {
        Method::Kmeans => "spectral_kmeans",
        Method::RecursiveNcut => "recursive_ncut",
    };
    let affinity_name = match affinity {
        AffinityKind::Rigidity | AffinityKind::Auto => "rigidity",
        AffinityKind::RangeVelocity => "range_velocity",
        AffinityKind::Lsa => "lsa",
        AffinityKind::Rsim => "rsim",
    };
    let k_name = match params.k {
        SegmentCount::Fixed(k) => k.to_string(),
        SegmentCount::Auto(_) => "auto".into(),
    };
    let refine_name = match (params.refine, input.observations.cameras.is_some()) {
        (Refine::Motions, true) if input.rayspace.is_some() => " refine=motions",
        _ => "",
    };
    Ok(Segmentation {
        segments: labels.iter().flatten().max().map_or(0, |m| m + 1),
        labels,
        main_body: has_main.then_some(0),
        method: format!("{method_name}:{affinity_name} k={k_name}{refine_name}"),
    })
}

/// What [`refine_labels`] did (step 5 of [`run`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Refinement {
    /// The refined labels, one per point: the main body 0 (when it keeps points), the other
    /// segments renumbered `1..` (or `0..`) by their smallest point, empty segments dropped.
    pub labels: Vec<Option<usize>>,
    /// Whether segment 0 of `labels` is the main body.
    pub has_main_body: bool,
    /// Points moved in each round of reassignment (the last is 0 when it converged).
    pub moves: Vec<usize>,
    /// The pixel noise per coordinate the test used (estimated from the main body's static
    /// residuals, or from every point's own residual without a main body), pixels.
    pub sigma_px: f64,
}

/// Step 5 of [`run`] ([`Refine::Motions`], ours): refines `labels` (one per point, segments
/// `0..`, `main_body` the main body's segment, whose motion is the identity) by k-motions
/// reassignment with the 2D tracks and the known cameras. Needs the cameras and the rayspace
/// (its estimates start the segments' motion fits); runs whatever [`Params::refine`] says.
pub fn refine_labels(
    input: &Input<'_>,
    params: &Params,
    labels: &[Option<usize>],
    main_body: Option<usize>,
) -> Result<Refinement, Error> {
    params.validate()?;
    let obs = input.observations;
    let (Some(cams), Some(rs)) = (obs.cameras.as_deref(), input.rayspace) else {
        return Err(Error::InvalidInput {
            what: "the refinement needs the cameras and the rayspace".into(),
        });
    };
    if labels.len() != obs.points() || rs.points.len() != obs.points() {
        return Err(Error::InvalidInput {
            what: format!(
                "{} labels and {} rayspace points for {} points",
                labels.len(),
                rs.points.len(),
                obs.points()
            ),
        });
    }
    if cams.len() != obs.frames() {
        return Err(Error::InvalidInput {
            what: format!("{} cameras for {} frames", cams.len(), obs.frames()),
        });
    }
    let segments = labels.iter().flatten().max().map_or(0, |m| m + 1);
    if let Some(m) = main_body
        && m >= segments
    {
        return Err(Error::InvalidInput {
            what: format!("main body segment {m} of {segments} segments"),
        });
    }
    let scene = refine::Scene::new(obs, cams, rs);
    let r = refine::refine(
        &scene,
        labels,
        main_body,
        params.refine_rounds,
        params.refine_alpha,
        params.min_common_frames,
        params.refine_candidates,
    );
    Ok(Refinement {
        labels: r.labels,
        has_main_body: r.has_main_body,
        moves: r.moves,
        sigma_px: r.sigma_px,
    })
}

/// [`refine_labels`] when [`Params::refine`] asks for it and the input allows it.
fn refine_step(
    input: &Input<'_>,
    params: &Params,
    labels: &[Option<usize>],
    main_body: Option<usize>,
) -> Result<Option<Refinement>, Error> {
    if params.refine == Refine::Off
        || input.rayspace.is_none()
        || input.observations.cameras.is_none()
        || labels.iter().all(Option::is_none)
    {
        return Ok(None);
    }
    refine_labels(input, params, labels, main_body).map(Some)
}

/// The affinity graph the stage clusters (steps 1-2 of [`run`]): which points are the main
/// body, which are *active* (not main body, usable, seen often enough for the affinity) and
/// the sparse weighted graph over all points (edges only between active points).
///
/// Built by [`affinity_graph`]; [`spectral_labels`] turns it into the stage's labels, and
/// [`AffinityGraph::components`] with [`split_component`] exposes the per-component spectral
/// problems (what the peer benchmarks of `tools/peers` hand to scikit-learn).
#[derive(Debug, Clone, PartialEq)]
pub struct AffinityGraph {
    main_body: Vec<bool>,
    active: Vec<usize>,
    graph: graph::Graph,
    affinity: AffinityKind,
}

impl AffinityGraph {
    /// Number of points (trajectory-matrix columns); the graph's nodes are `0..points()`.
    pub fn points(&self) -> usize {
        self.graph.nodes()
    }

    /// Per point: in the main body (label 0 of the stage's output).
    pub fn main_body(&self) -> &[bool] {
        &self.main_body
    }

    /// Whether any point is in the main body.
    pub fn has_main_body(&self) -> bool {
        self.main_body.iter().any(|&m| m)
    }

    /// The points the spectral step labels (increasing); the others stay unlabeled unless
    /// they are the main body.
    pub fn active(&self) -> &[usize] {
        &self.active
    }

    /// The affinity the graph was built with ([`AffinityKind::Auto`] resolved).
    pub fn affinity(&self) -> AffinityKind {
        self.affinity
    }

    /// Number of undirected edges.
    pub fn edge_count(&self) -> usize {
        self.graph.edge_count()
    }

    /// The neighbours of point `p` (increasing) and the edge weights in `(0, 1]`; `None` when
    /// `p` is not a point of the graph.
    pub fn neighbours(&self, p: usize) -> Option<(&[usize], &[f64])> {
        (p < self.points()).then(|| self.graph.row(p))
    }

    /// The edges among `nodes` (increasing point indices) as `(i, j, w)` triplets renumbered
    /// to positions in `nodes`, both directions, row-major order: the sparse symmetric
    /// affinity matrix of that subgraph (a dense matrix is `a[i][j] = w`, 0 elsewhere).
    pub fn edges_within(&self, nodes: &[usize]) -> Result<Vec<(usize, usize, f64)>, Error> {
        let sub = self.induced(nodes)?;
        let mut out = Vec::with_capacity(2 * sub.edge_count());
        for i in 0..sub.nodes() {
            let (cols, w) = sub.row(i);
            out.extend(cols.iter().zip(w).map(|(&j, &x)| (i, j, x)));
        }
        Ok(out)
    }

    /// The connected components of the active points that the stage splits (those with at
    /// least [`Params::min_segment_points`] points, ordered by their smallest point), each with
    /// its share of [`Params::k`] (the main body counts as one segment; the rest is shared in
    /// proportion to the component sizes, D'Hondt, at least one each) and the seed the stage
    /// gives it (from [`Params::seed`] and the component's position).
    pub fn components(&self, params: &Params) -> Vec<Component> {
        let components: Vec<Vec<usize>> = self
            .graph
            .components(&self.active)
            .into_iter()
            .filter(|c| c.len() >= params.min_segment_points.max(1))
            .collect();
        let shares: Vec<SegmentCount> = match params.k {
            SegmentCount::Fixed(k) => {
                let rest = k.saturating_sub(usize::from(self.has_main_body()));
                let sizes: Vec<usize> = components.iter().map(|c| c.len()).collect();
                dhondt(rest, &sizes)
                    .into_iter()
                    .map(SegmentCount::Fixed)
                    .collect()
            }
            SegmentCount::Auto(a) => vec![SegmentCount::Auto(a); components.len()],
        };
        components
            .into_iter()
            .zip(shares)
            .enumerate()
            .map(|(c, (points, k))| Component {
                points,
                k,
                seed: params
                    .seed
                    .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                    .wrapping_add(c as u64),
            })
            .collect()
    }

    /// The subgraph induced by `nodes`, which must increase and be points of the graph.
    fn induced(&self, nodes: &[usize]) -> Result<graph::Graph, Error> {
        if !nodes.windows(2).all(|w| w[0] < w[1]) {
            return Err(Error::InvalidInput {
                what: "the nodes of a subgraph must increase".into(),
            });
        }
        if let Some(&p) = nodes.last()
            && p >= self.points()
        {
            return Err(Error::InvalidInput {
                what: format!("node {p} is not one of the {} points", self.points()),
            });
        }
        Ok(self.graph.induced(nodes))
    }
}

/// One connected component of an [`AffinityGraph`] as the stage splits it (see
/// [`AffinityGraph::components`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Component {
    /// Its points, increasing.
    pub points: Vec<usize>,
    /// How many segments to split it into: its share of `k`, or `auto` (eigengap up to
    /// [`Params::k_max`]; for recursive cuts the Ncut threshold [`Params::ncut_max`]).
    pub k: SegmentCount,
    /// The seed of its eigensolver start and its k-means.
    pub seed: u64,
}

/// Steps 1-2 of [`run`]: checks the input and the parameters, finds the main body and builds
/// the affinity graph of the other points exactly as the stage does.
pub fn affinity_graph(input: &Input<'_>, params: &Params) -> Result<AffinityGraph, Error> {
    let affinity = checked_affinity(input, params)?;
    build_affinity_graph(input, params, affinity)
}

/// Step 3 of [`run`] for one component: its local labels `0..k` (aligned with
/// `component.points`) by [`Params::method`]: the smallest eigenvectors of the component's
/// normalized Laplacian, rows normalized, k-means ([`Method::Kmeans`]); or recursive 2-way
/// normalized cuts ([`Method::RecursiveNcut`]).
pub fn split_component(
    graph: &AffinityGraph,
    component: &Component,
    params: &Params,
) -> Result<Vec<usize>, Error> {
    params.validate()?;
    let sub = graph.induced(&component.points)?;
    let split = match component.k {
        SegmentCount::Fixed(k) => Split::Fixed(k),
        SegmentCount::Auto(_) => Split::Auto {
            k_max: params.k_max,
            ncut_max: params.ncut_max,
        },
    };
    match params.method {
        Method::Kmeans => spectral::kmeans_segments(
            &sub,
            split,
            params.dense_eigen_max,
            params.kmeans_restarts,
            params.kmeans_max_iterations,
            component.seed,
        ),
        Method::RecursiveNcut => {
            spectral::recursive_cut_segments(&sub, split, params.dense_eigen_max, component.seed)
        }
    }
}

/// The spectral embedding [`split_component`] clusters with [`Method::Kmeans`]: the `nev`
/// smallest eigenvalues (ascending) of the component's normalized Laplacian
/// `L = I − D^{-1/2} W D^{-1/2}` and their eigenvectors as the columns of a
/// `component.points.len() × nev` matrix (before the row normalization), by the same solver
/// and seed.
pub fn spectral_embedding(
    graph: &AffinityGraph,
    component: &Component,
    nev: usize,
    params: &Params,
) -> Result<(Vec<f64>, faer::Mat<f64>), Error> {
    params.validate()?;
    let sub = graph.induced(&component.points)?;
    spectral::smallest_eigen(&sub, nev, params.dense_eigen_max, component.seed)
}

/// One restart of the k-means step of [`split_component`] ([`Method::Kmeans`]), as
/// [`kmeans_restarts`] gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct KmeansRun {
    /// The rows (positions in the component) its greedy k-means++ seeding picked as the first
    /// centres, in pick order.
    pub starts: Vec<usize>,
    /// Labels `0..k` of the component's rows after Lloyd's iterations.
    pub labels: Vec<usize>,
    /// Sum of squared distances of the row-normalized embedding rows to their centres.
    pub inertia: f64,
    /// Lloyd iterations (centre updates) until no label changed or
    /// [`Params::kmeans_max_iterations`].
    pub iterations: usize,
}

/// The k-means step of [`split_component`] on a component's embedding (the first `k` columns
/// of [`spectral_embedding`]'s eigenvectors, before the row normalization, which this does):
/// all [`Params::kmeans_restarts`] restarts in order, each seeded from `component.seed` and its
/// position; [`split_component`] keeps the first one of lowest inertia. Empty when `k ≤ 1` or
/// the embedding has fewer than two rows.
pub fn kmeans_restarts(
    embedding: faer::MatRef<'_, f64>,
    k: usize,
    component: &Component,
    params: &Params,
) -> Result<Vec<KmeansRun>, Error> {
    params.validate()?;
    if embedding.ncols() < k.min(embedding.nrows()) {
        return Err(Error::InvalidInput {
            what: format!(
                "an embedding of {} columns cannot hold k = {k} clusters",
                embedding.ncols()
            ),
        });
    }
    let runs = spectral::kmeans_embedding(
        embedding.subcols(0, k.min(embedding.ncols())),
        k,
        params.kmeans_restarts,
        params.kmeans_max_iterations,
        component.seed,
    )?;
    Ok(runs
        .into_iter()
        .map(|r| KmeansRun {
            starts: r.starts,
            labels: r.labels,
            inertia: r.inertia,
            iterations: r.iterations,
        })
        .collect())
}

/// Steps 3-4 of [`run`]: every component of [`AffinityGraph::components`] split by
/// [`split_component`] (in parallel), then the global labels: the main body 0, the segments
/// `1..` (or `0..` without a main body) ordered by their smallest point, `None` for the
/// points no segment takes. One entry per point of the graph.
pub fn spectral_labels(
    graph: &AffinityGraph,
    params: &Params,
) -> Result<Vec<Option<usize>>, Error> {
    params.validate()?;
    let components = graph.components(params);
    let per_component: Vec<Vec<usize>> = components
        .par_iter()
        .map(|c| split_component(graph, c, params))
        .collect::<Result<_, _>>()?;
    let mut labels: Vec<Option<usize>> = graph.main_body.iter().map(|&m| m.then_some(0)).collect();
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for (component, local) in components.iter().zip(&per_component) {
        let k_local = local.iter().copied().max().map_or(0, |m| m + 1);
        let mut members = vec![Vec::new(); k_local];
        for (&p, &l) in component.points.iter().zip(local) {
            members[l].push(p);
        }
        groups.extend(members.into_iter().filter(|m| !m.is_empty()));
    }
    groups.sort_by_key(|g| g[0]);
    let offset = usize::from(graph.has_main_body());
    for (s, g) in groups.iter().enumerate() {
        for &p in g {
            labels[p] = Some(s + offset);
        }
    }
    Ok(labels)
}

/// Validates the parameters and the input and resolves [`AffinityKind::Auto`].
fn checked_affinity(input: &Input<'_>, params: &Params) -> Result<AffinityKind, Error> {
    params.validate()?;
    let obs = input.observations;
    asfm_types::Artifact::validate(obs).map_err(|e| Error::InvalidInput {
        what: e.to_string(),
    })?;
    if let Some(rs) = input.rayspace {
        asfm_types::Artifact::validate(rs).map_err(|e| Error::InvalidInput {
            what: e.to_string(),
        })?;
    }
    let n = obs.points();
    if let Some(rs) = input.rayspace
        && rs.points.len() != n
    {
        return Err(Error::InvalidInput {
            what: format!(
                "the rayspace has {} points but the observations have {n}",
                rs.points.len()
            ),
        });
    }
    match (params.affinity, input.rayspace) {
        (AffinityKind::Auto, Some(_)) => Ok(AffinityKind::Rigidity),
        (AffinityKind::Auto, None) => Ok(AffinityKind::Rsim),
        (AffinityKind::Rsim, Some(_)) => Err(Error::InvalidInput {
            what: "affinity `rsim` is for tracks without cameras; with a rayspace use \
                   `rigidity` (or `auto`)"
                .into(),
        }),
        (AffinityKind::Rigidity, None) => Err(Error::InvalidInput {
            what: "affinity `rigidity` needs the rayspace (3D estimates); use `lsa` or \
                   `range_velocity` for tracks without cameras"
                .into(),
        }),
        (a, _) => Ok(a),
    }
}

/// The main body and the affinity graph for a checked input and a resolved affinity.
fn build_affinity_graph(
    input: &Input<'_>,
    params: &Params,
    affinity: AffinityKind,
) -> Result<AffinityGraph, Error> {
    let obs = input.observations;
    let n = obs.points();
    let frames = obs.frames();
    // 1. Main body.
    let main_body = main_body_points(obs, input.rayspace, params);

    // 2. Affinity graph over the other points.
    let min_common = params.min_common_frames;
    let keep = if params.neighbours == 0 {
        0
    } else {
        params.neighbours.max(params.scale_neighbour)
    };
    let usable = |p: usize| -> bool {
        !main_body[p]
            && input
                .rayspace
                .is_none_or(|rs| rs.points[p].status == RayStatus::Ok)
    };
    let (active, graph) = match affinity {
        AffinityKind::Rsim => {
            return Err(Error::InvalidInput {
                what: "affinity `rsim` builds no pairwise graph: run the stage with `run`".into(),
            });
        }
        AffinityKind::Rigidity | AffinityKind::Auto => {
            let rs = input.rayspace.ok_or_else(|| Error::InvalidInput {
                what: "rigidity needs the rayspace".into(),
            })?;
            let est = rayspace_estimates(rs, frames)?;
            let active: Vec<usize> = (0..n)
                .filter(|&p| usable(p) && rs.points[p].estimates.len() >= min_common)
                .collect();
            let candidates = if keep == 0 {
                0
            } else {
                params.rigidity_candidates.max(keep)
            };
            let lists = affinity::nearest_local_lists(&active, candidates, keep, |p, q| {
                affinity::rigidity(&est, min_common, p, q)
            });
            let graph = affinity::build_graph(
                n,
                &active,
                &trim(lists, params.neighbours),
                affinity::Weighting::LocalScaling {
                    scale_neighbour: params.scale_neighbour,
                },
            );
            (active, graph)
        }
        AffinityKind::RangeVelocity => {
            let uv = affinity::PerSighting::<2>::new(frames, n, |f, p| obs.tracks.get(f, p));
            let active: Vec<usize> = (0..n)
                .filter(|&p| usable(p) && obs.tracks.track_len(p) >= min_common)
                .collect();
            let lists = affinity::nearest_lists(&active, params.neighbours, |p, q| {
                affinity::range_velocity(
                    &uv,
                    min_common,
                    params.range_scale_px,
                    params.velocity_scale_px,
                    p,
                    q,
                )
            });
            let graph = affinity::build_graph(n, &active, &lists, affinity::Weighting::Exp);
            (active, graph)
        }
        AffinityKind::Lsa => {
            let active: Vec<usize> = (0..n)
                .filter(|&p| usable(p) && frames > 0 && obs.tracks.track_len(p) == frames)
                .collect();
            let rows = 2 * frames;
            let mut w = vec![0.0f64; rows * active.len()];
            for (i, &p) in active.iter().enumerate() {
                for f in 0..frames {
                    if let Some(uv) = obs.tracks.get(f, p) {
                        w[i * rows + f] = uv[0];
                        w[i * rows + frames + f] = uv[1];
                    }
                }
            }
            // Centre every row over the tracks (the image offset shared by all tracks would
            // otherwise be a direction common to every body's subspace) and append one
            // constant row of the median column norm: the centred affine subspaces, lifted,
            // stay linearly independent (centring alone makes the columns sum to zero).
            let (w, rows) = lift_centred(&w, rows, active.len());
            let rank = match params.k {
                SegmentCount::Fixed(k) => Some(4 * k),
                SegmentCount::Auto(_) => None,
            };
            let graph = if active.len() >= 2 {
                let subspaces = lsa::local_subspaces(
                    &w,
                    rows,
                    active.len(),
                    rank,
                    params.lsa_kappa,
                    params.lsa_neighbours,
                    params.lsa_subspace_dim,
                )?;
                let local: Vec<usize> = (0..active.len()).collect();
                let lists = affinity::nearest_lists(&local, params.neighbours, |i, j| {
                    Some(subspaces.dissimilarity(i, j))
                });
                // Back to point indices.
                let lists: Vec<Vec<(usize, f64)>> = lists
                    .into_iter()
                    .map(|row| row.into_iter().map(|(j, x)| (active[j], x)).collect())
                    .collect();
                affinity::build_graph(n, &active, &lists, affinity::Weighting::Exp)
            } else {
                graph::Graph::from_edge_lists(&vec![Vec::new(); n])
            };
            (active, graph)
        }
    };
    Ok(AffinityGraph {
        main_body,
        active,
        graph,
        affinity,
    })
}

/// The columns of `w` (rows × n) centred over the columns, with one more row holding the
/// median centred column norm.
fn lift_centred(w: &[f64], rows: usize, n: usize) -> (Vec<f64>, usize) {
    let mut out = vec![0.0f64; (rows + 1) * n];
    for row in 0..rows {
        let mean = (0..n).map(|i| w[i * rows + row]).sum::<f64>() / n.max(1) as f64;
        for i in 0..n {
            out[i * (rows + 1) + row] = w[i * rows + row] - mean;
        }
    }
    let mut norms: Vec<f64> = (0..n)
        .map(|i| {
            out[i * (rows + 1)..i * (rows + 1) + rows]
                .iter()
                .map(|v| v * v)
                .sum::<f64>()
                .sqrt()
        })
        .collect();
    norms.sort_by(f64::total_cmp);
    let lift = norms.get(n / 2).copied().unwrap_or(1.0).max(1e-12);
    for i in 0..n {
        out[i * (rows + 1) + rows] = lift;
    }
    (out, rows + 1)
}

/// Keeps the first `neighbours` entries of every sorted list (all when 0).
fn trim(lists: Vec<Vec<(usize, f64)>>, neighbours: usize) -> Vec<Vec<(usize, f64)>> {
    if neighbours == 0 {
        return lists;
    }
    lists
        .into_iter()
        .map(|mut row| {
            row.truncate(neighbours);
            row
        })
        .collect()
}

/// Shares `k` segments among components of the given sizes in proportion to their sizes
/// (D'Hondt's highest averages), at least one each and at most its size.
fn dhondt(k: usize, sizes: &[usize]) -> Vec<usize> {
    let mut share = vec![1usize; sizes.len()];
    let mut left = k.saturating_sub(sizes.len());
    while left > 0 {
        let best = (0..sizes.len())
            .filter(|&c| share[c] < sizes[c])
            .max_by(|&a, &b| {
                let qa = sizes[a] as f64 / (share[a] + 1) as f64;
                let qb = sizes[b] as f64 / (share[b] + 1) as f64;
                qa.total_cmp(&qb).then(b.cmp(&a))
            });
        let Some(c) = best else { break };
        share[c] += 1;
        left -= 1;
    }
    share
}

/// The main-body flag of every point.
fn main_body_points(obs: &Observations, rayspace: Option<&RaySpace>, params: &Params) -> Vec<bool> {
    let n = obs.points();
    let Some(rs) = rayspace else {
        return vec![false; n];
    };
    if params.main_body == MainBody::Off {
        return vec![false; n];
    }
    (0..n)
        .into_par_iter()
        .map(|p| {
            let pr = &rs.points[p];
            if !pr.stationary {
                return false;
            }
            let max_rms = params
                .main_body_max_rms_px
                .or(crate::params::MAIN_BODY_RMS_SIGMAS * rs.noise_px);
            let (MainBody::Checked, Some(cams), Some(x)) =
                (params.main_body, obs.cameras.as_ref(), pr.static_position)
            else {
                return true;
            };
            static_rms_px(obs, cams, p, &x).is_some_and(|rms| rms <= max_rms)
        })
        .collect()
}

/// RMS reprojection error of a fixed world point over the track of point `p`, pixels
/// (`None` when it falls behind a camera or the track is empty).
fn static_rms_px(
    obs: &Observations,
    cams: &[asfm_types::Camera],
    p: usize,
    x: &asfm_types::geom::P3,
) -> Option<f64> {
    let mut sum = 0.0;
    let mut count = 0usize;
    for (f, uv) in obs.tracks.track(p) {
        let proj = cams.get(f)?.project(x)?;
        sum += (proj[0] - uv[0]).powi(2) + (proj[1] - uv[1]).powi(2);
        count += 1;
    }
    (count > 0).then(|| (sum / count as f64).sqrt())
}

/// The rayspace estimates as a dense frame-major array; fails on a frame out of range.
fn rayspace_estimates(rs: &RaySpace, frames: usize) -> Result<affinity::PerSighting<3>, Error> {
    let n = rs.points.len();
    let mut table: Vec<Option<[f64; 3]>> = vec![None; frames * n];
    for (p, pr) in rs.points.iter().enumerate() {
        for e in &pr.estimates {
            if e.frame >= frames {
                return Err(Error::InvalidInput {
                    what: format!(
                        "rayspace point {p} has an estimate in frame {} of {frames}",
                        e.frame
                    ),
                });
            }
            let c = e.p_in_w.coords;
            if c.iter().all(|v| v.is_finite()) {
                table[e.frame * n + p] = Some([c.x, c.y, c.z]);
            }
        }
    }
    Ok(affinity::PerSighting::new(frames, n, |f, p| {
        table[f * n + p]
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dhondt_is_proportional_and_bounded() {
        assert_eq!(dhondt(10, &[100, 100]), vec![5, 5]);
        assert_eq!(dhondt(4, &[300, 100]), vec![3, 1]);
        assert_eq!(dhondt(1, &[5, 5, 5]), vec![1, 1, 1]);
        assert_eq!(dhondt(10, &[2, 3]), vec![2, 3]);
    }

    #[test]
    fn params_round_trip_through_toml_words() {
        let p = Params {
            k: SegmentCount::AUTO,
            ..Params::default()
        };
        p.validate().unwrap();
        let bad = Params {
            k: SegmentCount::Fixed(0),
            ..Params::default()
        };
        assert!(matches!(bad.validate(), Err(Error::InvalidParam { field, .. }) if field == "k"));
    }
}
