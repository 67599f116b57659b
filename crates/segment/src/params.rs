//! The parameters of the segment stage (`[segment]` in a run's `config.toml`).

use crate::Error;
use serde::{Deserialize, Serialize};

/// The main-body RMS level in units of the tracks' σ when `main_body_max_rms_px = "auto"`:
/// 1.2 px at σ = 0.5 px, the level of segment versions ≤ 6.
pub const MAIN_BODY_RMS_SIGMAS: f64 = 2.4;

/// The word `auto` in a config file (the untagged half of [`SegmentCount`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AutoWord {
    /// Chosen from the data.
    Auto,
}

/// How many segments to make: an integer or `auto` (`k = 22` or `k = "auto"` in TOML).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum SegmentCount {
    /// Exactly this many segments in total, the main-body segment included (fewer only when
    /// there are fewer labelable points; more only when the affinity graph has more connected
    /// components than that, since every component gets at least one segment).
    Fixed(usize),
    /// Per connected component, the largest eigengap of the normalized Laplacian among the
    /// first [`Params::k_max`] eigenvalues (for recursive cuts: split while the best cut's
    /// normalized-cut value is below [`Params::ncut_max`]).
    /// Without cameras ([`AffinityKind::Rsim`]): by [`Params::count`], among the counts up to
    /// `min(k_max, r̂ − 1)`, `r̂` the rank the tracks support at their measured noise.
    Auto(AutoWord),
}

impl SegmentCount {
    /// `auto`.
    pub const AUTO: SegmentCount = SegmentCount::Auto(AutoWord::Auto);
}

/// How `k = auto` chooses the number of motions of tracks without cameras
/// ([`AffinityKind::Rsim`]; see `docs/method/segment.md`, section 6, "Auto count").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CountMethod {
    /// The RSIM spectral score `Ncut / (λ_{k+1} − λ_k)`, minimized over the counts and ranks
    /// the matrix supports at its measured noise (ranks ≤ the rank above the noise, counts
    /// below it).
    Spectral,
    /// Model selection on the refined subspaces' residuals: the geometric AIC
    /// `RSS / σ² + 2 · 4 (2F − 4) · segments` (Kanatani) at the noise σ measured from the
    /// singular values, `k` increased while it falls. Right when the tracks are affine at
    /// white noise; it over-counts on real video, whose residuals are not.
    Residual,
}

/// Which pairwise affinity builds the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AffinityKind {
    /// [`AffinityKind::Rigidity`] when a rayspace is given, [`AffinityKind::Rsim`] otherwise.
    Auto,
    /// 3D rigidity: the standard deviation, over the common frames, of the distance between
    /// the two points' per-sighting rayspace estimates (zero for two points of one rigid
    /// body), turned into a weight by local scaling. Needs the rayspace.
    Rigidity,
    /// Seed 001's choice: image range and 2D velocity over the common frames,
    /// `w = exp(−(r/range_scale_px)² − (v/velocity_scale_px)²)`.
    RangeVelocity,
    /// Local subspace affinity (Yan & Pollefeys 2006) on complete affine tracks; needs no
    /// camera. Points with missing sightings are left unlabeled.
    Lsa,
    /// The robust shape-interaction matrix (Ji, Salzmann & Li 2015) of affine tracks without
    /// cameras, its rank chosen by `Ncut / (λ_{k+1} − λ_k)`, then k-subspaces refinement at the
    /// measured noise (see `docs/method/segment.md`, section 6). Tracks with gaps are
    /// segmented on the longest well-filled frame window first; every point with at least
    /// [`Params::min_common_frames`] sightings is then assigned by its observed entries.
    Rsim,
}

/// How the embedding is split into segments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// k smallest eigenvectors of the normalized Laplacian, rows normalized, k-means
    /// (Ng, Jordan & Weiss 2001), the seed's choice.
    Kmeans,
    /// Recursive 2-way normalized cuts (Shi & Malik 2000): split the segment whose best
    /// Fiedler-vector sweep cut has the smallest Ncut, until k segments.
    RecursiveNcut,
}

/// How the main body (the stationary points) is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MainBody {
    /// The points the rayspace flags stationary form segment 0, kept only when their static
    /// position reprojects through the known cameras with an RMS below
    /// [`Params::main_body_max_rms_px`] over their whole track (a point close to a joint axis
    /// moves too little between consecutive frames for the epipolar score but drifts over
    /// the route). Without cameras: the flags alone.
    Checked,
    /// The rayspace's stationary flags alone.
    Stationary,
    /// No main-body segment: every point goes through the spectral step.
    Off,
}

/// Whether the spectral labels are refined with the 2D observations (step 5 of the stage;
/// ours, the seed is silent).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Refine {
    /// k-motions reassignment when the cameras and the rayspace are known (skipped
    /// otherwise): a rigid motion per segment and frame, every point triangulated as static in
    /// each segment's moving frame, moved to the segment whose reprojection residual is lower
    /// by more than the pixel noise allows (see `docs/method/segment.md`).
    Motions,
    /// The spectral labels as they are.
    Off,
}

/// Parameters of the segment stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Number of segments `k` (the main body included): an integer ≥ 1 or `auto`.
    /// Default 22, seed 001's over-segmentation for the NMC; the pipeline sets 10 for a
    /// fly-by (the stage cannot know the route).
    pub k: SegmentCount,
    /// Upper bound of k per connected component for `k = auto` (eigengap search; without
    /// cameras also capped by the rank the tracks support). Default 30, range ≥ 1.
    pub k_max: usize,
    /// How `k = auto` counts the motions of tracks without cameras. Default `spectral`.
    pub count: CountMethod,
    /// The pairwise affinity. Default `auto` (rigidity with a rayspace, LSA without).
    pub affinity: AffinityKind,
    /// How the embedding is split. Default `kmeans`.
    pub method: Method,
    /// How the main body is found. Default `checked`.
    pub main_body: MainBody,
    /// Static-reprojection RMS above which a stationary-flagged point is not main body,
    /// pixels: `"auto"` (default) = [`MAIN_BODY_RMS_SIGMAS`] × the rayspace's σ (1.7 × the
    /// √2 σ RMS of a static point), or a number > 0.
    pub main_body_max_rms_px: asfm_types::PxLevel,
    /// Pairs seeing fewer common frames get no affinity (range and rigidity). Default 5,
    /// range ≥ 2.
    pub min_common_frames: usize,
    /// Neighbours kept per point in the sparse affinity graph (the graph is the union of the
    /// k-nearest-neighbour lists, so degrees are ≥ this). 0 keeps every pair (dense graph,
    /// O(P²) memory). Default 20.
    pub neighbours: usize,
    /// Rigidity: a point's neighbours are the most rigid among its this many nearest points
    /// (mean 3D distance over the common frames), so that short overlaps far away, where
    /// little relative motion happens, cannot outrank the point's own surroundings.
    /// Default 60, range ≥ 1 (raised to `neighbours` when smaller).
    pub rigidity_candidates: usize,
    /// The neighbour whose dissimilarity sets a point's local scale σ_p in the rigidity
    /// weight `exp(−x²/(σ_p σ_q))` (Zelnik-Manor & Perona 2004). Default 7, range ≥ 1.
    pub scale_neighbour: usize,
    /// Range scale of the range-and-velocity affinity, pixels. Default 60, range > 0.
    pub range_scale_px: f64,
    /// Velocity scale of the range-and-velocity affinity, pixels per frame. Default 1.0,
    /// range > 0.
    pub velocity_scale_px: f64,
    /// LSA: nearest neighbours (by angle) that span each track's local subspace. Default 8,
    /// range ≥ 1.
    pub lsa_neighbours: usize,
    /// LSA: dimension of each local subspace (4 for an affine camera and a rigid body).
    /// Default 4, range ≥ 1.
    pub lsa_subspace_dim: usize,
    /// LSA: the model-selection weight κ for the projection rank when `k = auto`
    /// (r = argmin λ²_{r+1}/Σ_{i≤r} λ²_i + κ r). With an integer k the rank is 4k. Default 1e-6,
    /// range ≥ 0.
    pub lsa_kappa: f64,
    /// Connected components of the affinity graph with fewer points are left unlabeled: no
    /// rigid motion can be fit to them. Default 3, range ≥ 1.
    pub min_segment_points: usize,
    /// k-means restarts (greedy k-means++ initialisations, run in parallel); the lowest
    /// inertia wins. Default 10, range ≥ 1.
    pub kmeans_restarts: usize,
    /// k-means iteration cap per restart. Default 100, range ≥ 1.
    pub kmeans_max_iterations: u64,
    /// Recursive cuts with `k = auto`: stop when the best cut has a normalized-cut value above
    /// this. Default 0.1, range (0, 2].
    pub ncut_max: f64,
    /// Components up to this many points use faer's dense self-adjoint eigensolver; larger
    /// ones Lanczos on the sparse operator (Chebyshev-filtered subspace iteration if Lanczos
    /// does not converge). Default 400, range ≥ 1.
    pub dense_eigen_max: usize,
    /// Refinement of the spectral labels by the points' reprojection errors under each
    /// segment's fitted motion. Default `motions` (it runs only with cameras and a rayspace).
    pub refine: Refine,
    /// Refinement: at most this many rounds of reassignment (each followed by refits of the
    /// segments that changed); stops earlier when no point moves. Default 5, range ≥ 1.
    pub refine_rounds: usize,
    /// Refinement: the probability, per point and round, that a point of a segment moves to
    /// another one by chance (the pixel noise alone), whatever the difference of the two
    /// segments' motions; shared among the candidate segments (Bonferroni). Default 1e-3,
    /// range (0, 0.5).
    pub refine_alpha: f64,
    /// Refinement: a point is tested against this many other segments, the nearest to it
    /// (smallest distance between its rayspace estimate and a member's in one frame, at its
    /// first, middle and last sightings). Default 3, range ≥ 1.
    pub refine_candidates: usize,
    /// Tracks without cameras ([`AffinityKind::Rsim`]): at most this many rounds of the
    /// k-subspaces refinement (it stops earlier when no point moves). Each round costs one
    /// subspace fit per segment and a residual per point and segment, far less than a round
    /// of the camera path's k-motions, so it runs to convergence. Default 50, range ≥ 1.
    pub subspace_rounds: usize,
    /// Seed of the k-means restarts and of the partial eigensolver's start vector. Default 1.
    pub seed: u64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            k: SegmentCount::Fixed(22),
            k_max: 30,
            count: CountMethod::Spectral,
            affinity: AffinityKind::Auto,
            method: Method::Kmeans,
            main_body: MainBody::Checked,
            main_body_max_rms_px: asfm_types::PxLevel::Auto,
            min_common_frames: 5,
            neighbours: 20,
            rigidity_candidates: 60,
            scale_neighbour: 7,
            range_scale_px: 60.0,
            velocity_scale_px: 1.0,
            lsa_neighbours: 8,
            lsa_subspace_dim: 4,
            lsa_kappa: 1e-6,
            min_segment_points: 3,
            kmeans_restarts: 10,
            kmeans_max_iterations: 100,
            ncut_max: 0.1,
            dense_eigen_max: 400,
            refine: Refine::Motions,
            refine_rounds: 5,
            refine_alpha: 1e-3,
            refine_candidates: 3,
            subspace_rounds: 50,
            seed: 1,
        }
    }
}

fn bad(field: &str, problem: impl Into<String>) -> Error {
    Error::InvalidParam {
        field: field.into(),
        problem: problem.into(),
    }
}

impl Params {
    /// Checks every field's range; the error names the bad field.
    pub fn validate(&self) -> Result<(), Error> {
        if self.k == SegmentCount::Fixed(0) {
            return Err(bad("k", "must be at least 1 or `auto`"));
        }
        if self.k_max == 0 {
            return Err(bad("k_max", "must be at least 1"));
        }
        if let Some(problem) = self.main_body_max_rms_px.problem() {
            return Err(bad("main_body_max_rms_px", problem));
        }
        if self.min_common_frames < 2 {
            return Err(bad("min_common_frames", "must be at least 2"));
        }
        if self.rigidity_candidates == 0 {
            return Err(bad("rigidity_candidates", "must be at least 1"));
        }
        if self.scale_neighbour == 0 {
            return Err(bad("scale_neighbour", "must be at least 1"));
        }
        for (field, v) in [
            ("range_scale_px", self.range_scale_px),
            ("velocity_scale_px", self.velocity_scale_px),
        ] {
            if v.is_nan() || v <= 0.0 || v.is_infinite() {
                return Err(bad(field, format!("must be a positive number, is {v}")));
            }
        }
        if self.lsa_neighbours == 0 {
            return Err(bad("lsa_neighbours", "must be at least 1"));
        }
        if self.lsa_subspace_dim == 0 {
            return Err(bad("lsa_subspace_dim", "must be at least 1"));
        }
        if self.lsa_kappa.is_nan() || self.lsa_kappa < 0.0 || self.lsa_kappa.is_infinite() {
            return Err(bad(
                "lsa_kappa",
                format!("must be ≥ 0, is {}", self.lsa_kappa),
            ));
        }
        if self.min_segment_points == 0 {
            return Err(bad("min_segment_points", "must be at least 1"));
        }
        if self.kmeans_restarts == 0 {
            return Err(bad("kmeans_restarts", "must be at least 1"));
        }
        if self.kmeans_max_iterations == 0 {
            return Err(bad("kmeans_max_iterations", "must be at least 1"));
        }
        if self.ncut_max.is_nan() || self.ncut_max <= 0.0 || self.ncut_max > 2.0 {
            return Err(bad(
                "ncut_max",
                format!("must be in (0, 2], is {}", self.ncut_max),
            ));
        }
        if self.dense_eigen_max == 0 {
            return Err(bad("dense_eigen_max", "must be at least 1"));
        }
        if self.refine_candidates == 0 {
            return Err(bad("refine_candidates", "must be at least 1"));
        }
        if self.refine_rounds == 0 {
            return Err(bad("refine_rounds", "must be at least 1"));
        }
        if self.subspace_rounds == 0 {
            return Err(bad("subspace_rounds", "must be at least 1"));
        }
        if !(self.refine_alpha > 0.0 && self.refine_alpha < 0.5) {
            return Err(bad(
                "refine_alpha",
                format!("must be in (0, 0.5), is {}", self.refine_alpha),
            ));
        }
        Ok(())
    }
}
