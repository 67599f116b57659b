//! The `factor` pipeline stage: each segment's metric factorization from affine tracks.

use crate::Error;
use crate::linalg::{numerical_rank, thin_svd};
use crate::lowrank::{LowRankParams, fill_rigid};
use crate::measurement::{Layout, MatrixWithMask};
use crate::tk::{CameraModel, tomasi_kanade_tol};
use asfm_types::geom::P3;
use asfm_types::{Factorization, Observations, Progress, SegmentFactorization, Segmentation};
use nalgebra::DMatrix;

/// Bump when the output changes for the same input.
///
/// 2: the missing-data fill (issue 24) runs the ridge continuation of [`crate::lowrank`],
/// with 500 iterations per restart by default (was 200).
pub const STAGE_VERSION: u32 = 2;

/// The artifacts the factor stage reads.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    /// The tracks (cameras, if any, are not used).
    pub observations: &'a Observations,
    /// The segments to factorize (e.g. from the LSA segmentation).
    pub segmentation: &'a Segmentation,
}

/// Parameters of the factor stage.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Affine camera model of the metric upgrade (default `weak_perspective`).
    pub camera: CameraModel,
    /// Fewest points a segment needs, and a frame needs of the segment to be used (default 4;
    /// ≥ 4).
    pub min_points: usize,
    /// Fewest frames a point needs in the segment's frames to be used (default 3; ≥ 2).
    pub min_track_frames: usize,
    /// Relative singular value threshold `σ_i / σ_1` of the numerical rank (default 1e-6;
    /// in (0, 1)).
    pub rank_tol: f64,
    /// Restarts of the missing-data solver for segments with holes (default 5; ≥ 1).
    pub restarts: usize,
    /// Iterations per restart of the missing-data solver (default 500; ≥ 1).
    pub max_iterations: usize,
    /// Seed of the restarts (default 0).
    pub seed: u64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            camera: CameraModel::WeakPerspective,
            min_points: 4,
            min_track_frames: 3,
            rank_tol: 1e-6,
            restarts: 5,
            max_iterations: 500,
            seed: 0,
        }
    }
}

impl Params {
    /// Checks every field; names the bad one.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field: &str, problem: String| {
            Err(Error::InvalidParam {
                field: field.into(),
                problem,
            })
        };
        if self.min_points < 4 {
            return bad(
                "min_points",
                format!("must be at least 4, is {}", self.min_points),
            );
        }
        if self.min_track_frames < 2 {
            return bad(
                "min_track_frames",
                format!("must be at least 2, is {}", self.min_track_frames),
            );
        }
        if !(self.rank_tol > 0.0 && self.rank_tol < 1.0) {
            return bad(
                "rank_tol",
                format!("must be in (0, 1), is {}", self.rank_tol),
            );
        }
        self.low_rank().validate()
    }

    fn low_rank(&self) -> LowRankParams {
        LowRankParams {
            restarts: self.restarts,
            max_iterations: self.max_iterations,
            seed: self.seed,
            ..LowRankParams::default()
        }
    }
}

/// Runs the stage: every segment with enough points and frames gets its metric factorization
/// (the missing-data solver fills its holes first); segments that are too small or degenerate
/// are left out (reported through `progress`). The rank report is over the points seen in
/// every frame.
pub fn run(
    input: &Input<'_>,
    params: &Params,
    progress: &dyn Progress,
) -> Result<Factorization, Error> {
    params.validate()?;
    let tracks = &input.observations.tracks;
    let seg = input.segmentation;
    if seg.labels.len() != tracks.points() {
        return Err(Error::BadInput(format!(
            "segmentation has {} labels but the tracks have {} points",
            seg.labels.len(),
            tracks.points()
        )));
    }
    let frames = tracks.frames();
    progress.start("factor: segments", seg.segments as u64);
    let mut segments = Vec::new();
    for s in 0..seg.segments {
        progress.advance(1);
        match factor_segment(tracks, &seg.members(s), params) {
            Ok(Some((points, sf))) => segments.push(SegmentFactorization {
                segment: s,
                points,
                ..sf
            }),
            Ok(None) => progress.message(&format!("factor: segment {s} too small, skipped")),
            Err(Error::Degenerate(m)) | Err(Error::Numerical(m)) => {
                progress.message(&format!("factor: segment {s} skipped: {m}"));
            }
            Err(e) => return Err(e),
        }
    }
    progress.finish();
    // multibody rank report on the complete columns
    let complete: Vec<usize> = (0..tracks.points())
        .filter(|&p| tracks.track_len(p) == frames)
        .collect();
    let (singular_values, total_rank) = if complete.len() >= 2 && frames >= 1 {
        let w = MatrixWithMask::from_tracks(tracks, &complete, Layout::Interleaved);
        let s = thin_svd(&w.values)?.s;
        let r = numerical_rank(&s, params.rank_tol);
        (s, r)
    } else {
        (Vec::new(), 0)
    };
    Ok(Factorization {
        segments,
        singular_values,
        total_rank,
    })
}

type SegmentResult = Option<(Vec<usize>, SegmentFactorization)>;

fn factor_segment(
    tracks: &asfm_types::TrajectoryMatrix,
    members: &[usize],
    params: &Params,
) -> Result<SegmentResult, Error> {
    let frames = tracks.frames();
    // frames where the segment shows enough points, then points seen often enough there
    let used_frames: Vec<usize> = (0..frames)
        .filter(|&f| {
            members.iter().filter(|&&p| tracks.is_visible(f, p)).count() >= params.min_points
        })
        .collect();
    let points: Vec<usize> = members
        .iter()
        .copied()
        .filter(|&p| {
            used_frames
                .iter()
                .filter(|&&f| tracks.is_visible(f, p))
                .count()
                >= params.min_track_frames
        })
        .collect();
    if points.len() < params.min_points || used_frames.len() < 3 {
        return Ok(None);
    }
    let full = MatrixWithMask::from_tracks(tracks, &points, Layout::Interleaved);
    let rows: Vec<usize> = used_frames
        .iter()
        .flat_map(|&f| [2 * f, 2 * f + 1])
        .collect();
    let observed = MatrixWithMask {
        values: DMatrix::from_fn(rows.len(), points.len(), |i, j| full.values[(rows[i], j)]),
        mask: DMatrix::from_fn(rows.len(), points.len(), |i, j| full.mask[(rows[i], j)]),
    };
    let w = fill_rigid(&observed, &params.low_rank())?;
    let rf = tomasi_kanade_tol(&w, params.camera, params.rank_tol)?;
    let model = &rf.motion * &rf.shape;
    let mut sq = 0.0;
    let mut n = 0usize;
    for j in 0..w.ncols() {
        for i in 0..w.nrows() {
            if observed.mask[(i, j)] {
                sq += (w[(i, j)] - model[(i, j)] - rf.translation[i]).powi(2);
                n += 1;
            }
        }
    }
    let mut motion = vec![[[0.0; 3]; 2]; frames];
    let mut translation = vec![[0.0; 2]; frames];
    for (k, &f) in used_frames.iter().enumerate() {
        for r in 0..2 {
            for c in 0..3 {
                motion[f][r][c] = rf.motion[(2 * k + r, c)];
            }
            translation[f][r] = rf.translation[2 * k + r];
        }
    }
    let shape = (0..points.len())
        .map(|j| P3::new(rf.shape[(0, j)], rf.shape[(1, j)], rf.shape[(2, j)]))
        .collect();
    let rank = numerical_rank(&rf.singular_values, params.rank_tol);
    Ok(Some((
        points.clone(),
        SegmentFactorization {
            segment: 0,
            points,
            motion,
            translation,
            shape,
            rms_px: (sq / n.max(1) as f64).sqrt(),
            rank,
        },
    )))
}
