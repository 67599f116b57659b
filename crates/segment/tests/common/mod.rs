//! Scenes and scores shared by the integration tests.
#![allow(dead_code)]

use asfm_types::geom::P3;
use asfm_types::{
    GroundTruth, NoProgress, Observations, PointRays, RaySpace, RayStatus, Sighting3,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// A simulated scene of seed 001.
pub fn sim_scene(params: &asfm_sim::Params) -> asfm_sim::Output {
    asfm_sim::run(&asfm_sim::Input::default(), params, &NoProgress).expect("sim runs")
}

/// The real rayspace stage on the observations.
pub fn rayspace(obs: &Observations) -> RaySpace {
    asfm_rayspace::run(
        &asfm_rayspace::Input {
            observations: obs,
            noise_px: Some(0.5),
        },
        &asfm_rayspace::Params::default(),
        &NoProgress,
    )
    .expect("rayspace runs")
}

/// A rayspace built from the truth: every sighting's estimate is the true position plus
/// isotropic Gaussian noise of `sigma` units; stationary = on the root part.
pub fn truth_rayspace(obs: &Observations, truth: &GroundTruth, sigma: f64, seed: u64) -> RaySpace {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let points = (0..obs.points())
        .map(|p| {
            let track = obs.tracks.track(p);
            let stationary = truth.point_part[p] == truth.root_part && track.len() >= 2;
            let static_position = stationary.then(|| truth.point_in_w(0, p).unwrap());
            let estimates = track
                .iter()
                .map(|&(f, _)| {
                    let x = truth.point_in_w(f, p).unwrap();
                    let mut n = || -> f64 { StandardNormal.sample(&mut rng) };
                    let noisy = if stationary {
                        static_position.unwrap()
                    } else {
                        P3::new(x.x + sigma * n(), x.y + sigma * n(), x.z + sigma * n())
                    };
                    Sighting3 {
                        frame: f,
                        p_in_w: noisy,
                    }
                })
                .collect();
            PointRays {
                status: if track.len() >= 2 {
                    RayStatus::Ok
                } else {
                    RayStatus::TooFewSightings
                },
                epipolar_score_px: None,
                stationary,
                static_position,
                estimates,
                ..empty_rays()
            }
        })
        .collect();
    RaySpace {
        points,
        gamma_s_px: 0.0,
        noise_px: 0.5,
        refinement: None,
    }
}

/// Scores of a segmentation against the truth's parts.
#[derive(Debug, Clone, Copy)]
pub struct Scores {
    /// Share of all points whose segment's majority part is their own part (unlabeled points
    /// count as wrong).
    pub purity: f64,
    /// Same over the labeled points only.
    pub purity_labeled: f64,
    /// Share of points left unlabeled.
    pub unlabeled: f64,
    /// Main-body segment: share of its points on the root part.
    pub main_precision: f64,
    /// Share of the root part's points in the main-body segment.
    pub main_recall: f64,
}

/// Scores over the points seen in at least `min_seen` frames (the others cannot be
/// segmented by anyone); `seen[p]` is the track length.
pub fn scores(
    seg: &asfm_types::Segmentation,
    part: &[usize],
    root: usize,
    seen: &[usize],
    min_seen: usize,
) -> Scores {
    let keep: Vec<usize> = (0..part.len()).filter(|&p| seen[p] >= min_seen).collect();
    let seg = asfm_types::Segmentation {
        labels: keep.iter().map(|&p| seg.labels[p]).collect(),
        ..seg.clone()
    };
    let part: Vec<usize> = keep.iter().map(|&p| part[p]).collect();
    let seg = &seg;
    let part = &part[..];
    let n = part.len();
    let nparts = part.iter().max().map_or(0, |m| m + 1);
    let mut table = vec![vec![0usize; nparts]; seg.segments];
    for (l, &t) in seg.labels.iter().zip(part) {
        if let Some(s) = l {
            table[*s][t] += 1;
        }
    }
    let correct: usize = table
        .iter()
        .map(|row| row.iter().max().copied().unwrap_or(0))
        .sum();
    let labeled = seg.labels.iter().filter(|l| l.is_some()).count();
    let (mut mp, mut mr) = (1.0, 1.0);
    let root_total = part.iter().filter(|&&t| t == root).count();
    if let Some(m) = seg.main_body {
        let size: usize = table[m].iter().sum();
        mp = table[m][root] as f64 / size.max(1) as f64;
        mr = table[m][root] as f64 / root_total.max(1) as f64;
    } else if root_total > 0 {
        mr = 0.0;
    }
    Scores {
        purity: correct as f64 / n.max(1) as f64,
        purity_labeled: correct as f64 / labeled.max(1) as f64,
        unlabeled: (n - labeled) as f64 / n.max(1) as f64,
        main_precision: mp,
        main_recall: mr,
    }
}

/// A `PointRays` with every field empty (so that fields added later default here).
fn empty_rays() -> PointRays {
    PointRays {
        status: RayStatus::TooFewSightings,
        epipolar_score_px: None,
        stationary: false,
        static_position: None,
        estimates: Vec::new(),
        behind_camera: false,
    }
}

/// Track length of every point.
pub fn track_lengths(obs: &Observations) -> Vec<usize> {
    (0..obs.points()).map(|p| obs.tracks.track_len(p)).collect()
}
