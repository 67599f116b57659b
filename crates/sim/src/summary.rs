//! A short summary of a simulated scene, printed by `asfm run --until sim`.

use asfm_types::{GroundTruth, Observations};
use serde::{Deserialize, Serialize};

/// Visibility of one effective part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartVisibility {
    /// Part name (its first component's name).
    pub name: String,
    /// Number of points on the part.
    pub points: usize,
    /// Points seen in at least one frame.
    pub points_seen: usize,
    /// Fraction of the part's (frame, point) pairs that are visible.
    pub visible_fraction: f64,
    /// Mean number of visible points of the part per frame.
    pub mean_visible_per_frame: f64,
}

/// What `asfm run --until sim` prints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimSummary {
    /// Number of points P.
    pub points: usize,
    /// Number of frames F.
    pub frames: usize,
    /// Fraction of the F × P (frame, point) pairs that are visible.
    pub visible_fraction: f64,
    /// Mean track length in frames over the points seen at least once.
    pub mean_track_length: f64,
    /// Points never seen.
    pub points_never_seen: usize,
    /// Per effective part (truth order).
    pub parts: Vec<PartVisibility>,
}

/// Summarizes the tracks of `obs` per part of `truth`.
pub fn summary(obs: &Observations, truth: &GroundTruth) -> SimSummary {
    let f = obs.frames();
    let p = obs.points();
    let lens: Vec<usize> = (0..p).map(|i| obs.tracks.track_len(i)).collect();
    let seen: Vec<usize> = lens.iter().copied().filter(|&l| l > 0).collect();
    let total: usize = lens.iter().sum();
    let pairs = (f * p).max(1) as f64;
    let nparts = truth.parts.len();
    let mut count = vec![0usize; nparts];
    let mut count_seen = vec![0usize; nparts];
    let mut vis = vec![0usize; nparts];
    for (i, &l) in lens.iter().enumerate() {
        let Some(&part) = truth.point_part.get(i) else {
            continue;
        };
        if part >= nparts {
            continue;
        }
        count[part] += 1;
        vis[part] += l;
        if l > 0 {
            count_seen[part] += 1;
        }
    }
    let parts = truth
        .parts
        .iter()
        .enumerate()
        .map(|(k, pt)| PartVisibility {
            name: pt.name.clone(),
            points: count[k],
            points_seen: count_seen[k],
            visible_fraction: vis[k] as f64 / ((count[k] * f).max(1)) as f64,
            mean_visible_per_frame: vis[k] as f64 / f.max(1) as f64,
        })
        .collect();
    SimSummary {
        points: p,
        frames: f,
        visible_fraction: total as f64 / pairs,
        mean_track_length: if seen.is_empty() {
            0.0
        } else {
            seen.iter().sum::<usize>() as f64 / seen.len() as f64
        },
        points_never_seen: p - seen.len(),
        parts,
    }
}

impl std::fmt::Display for SimSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "points: {}, frames: {}", self.points, self.frames)?;
        writeln!(
            f,
            "visible (frame, point) pairs: {:.1} %",
            100.0 * self.visible_fraction
        )?;
        writeln!(
            f,
            "mean track length: {:.1} frames ({} points never seen)",
            self.mean_track_length, self.points_never_seen
        )?;
        writeln!(f, "per part:")?;
        for p in &self.parts {
            writeln!(
                f,
                "  {:<12} {:>5} points, {:>5} seen, {:5.1} % visible, {:6.1} per frame",
                p.name,
                p.points,
                p.points_seen,
                100.0 * p.visible_fraction,
                p.mean_visible_per_frame
            )?;
        }
        Ok(())
    }
}
