//! Test oracles shared by the merge tests: simulated scenes, an over-segmentation of the true
//! parts, rigid bodies from the truth, a rigid "optimizer" that fits the true 3D points, and
//! the tree comparison.
#![allow(dead_code)]

use asfm_merge::adjacency::nearest_rotation;
use asfm_merge::{Effort, Fitter};
use asfm_types::geom::{Iso3, P3, V3};
use asfm_types::{
    GroundTruth, KinematicChain, Observations, PointIdx, Progress, RigidBodies, RigidBody,
    Segmentation,
};
use nalgebra::{Matrix3, Translation3, UnitQuaternion};

/// A simulated scene.
pub fn scene(params: &asfm_sim::Params) -> (Observations, GroundTruth) {
    let out = asfm_sim::run(&asfm_sim::Input::default(), params, &asfm_types::NoProgress)
        .expect("sim runs");
    (out.observations, out.truth)
}

/// Splits every true part's points (those seen in at least 2 frames) into `pieces` spatially
/// contiguous pieces of equal count, along the part's axis of largest spread. The first piece of
/// the root part is the main body.
pub fn oversegment(obs: &Observations, truth: &GroundTruth, pieces: usize) -> Segmentation {
    let shape = truth.points_in_part.as_ref().expect("3D truth");
    let mut labels = vec![None; truth.points()];
    let mut next = 0;
    let mut main_body = None;
    for part in 0..truth.parts.len() {
        let pts: Vec<usize> = (0..truth.points())
            .filter(|&p| truth.point_part[p] == part && obs.tracks.track_len(p) >= 2)
            .collect();
        if pts.is_empty() {
            continue;
        }
        let mean = pts.iter().fold(V3::zeros(), |s, &p| s + shape[p].coords) / pts.len() as f64;
        let cov = pts.iter().fold(Matrix3::zeros(), |s, &p| {
            let d = shape[p].coords - mean;
            s + d * d.transpose()
        });
        let eig = cov.symmetric_eigen();
        let k = eig.eigenvalues.imax();
        let axis = eig.eigenvectors.column(k).into_owned();
        let mut sorted = pts.clone();
        sorted.sort_by(|&a, &b| {
            axis.dot(&shape[a].coords)
                .total_cmp(&axis.dot(&shape[b].coords))
                .then(a.cmp(&b))
        });
        let n = pieces.min(sorted.len()).max(1);
        for (i, &p) in sorted.iter().enumerate() {
            labels[p] = Some(next + i * n / sorted.len());
        }
        if part == truth.root_part {
            main_body = Some(next);
        }
        next += n;
    }
    Segmentation {
        labels,
        segments: next,
        main_body,
        method: format!("oracle over-segmentation ({pieces} per part)"),
    }
}

/// The majority true part of every segment (`None` for an empty one).
pub fn majority_parts(seg: &Segmentation, truth: &GroundTruth) -> Vec<Option<usize>> {
    let mut counts = vec![vec![0usize; truth.parts.len()]; seg.segments];
    for (p, l) in seg.labels.iter().enumerate() {
        if let Some(s) = l {
            counts[*s][truth.point_part[p]] += 1;
        }
    }
    counts
        .iter()
        .map(|c| {
            let best = (0..c.len()).max_by_key(|&k| (c[k], std::cmp::Reverse(k)))?;
            (c[best] > 0).then_some(best)
        })
        .collect()
}

/// Rigid bodies straight from the truth: every segment moves with its majority part.
pub fn oracle_bodies(obs: &Observations, truth: &GroundTruth, seg: &Segmentation) -> RigidBodies {
    let shape = truth.points_in_part.as_ref().expect("3D truth");
    let poses = truth.w_from_part.as_ref().expect("3D truth");
    let major = majority_parts(seg, truth);
    let bodies = (0..seg.segments)
        .filter_map(|s| {
            let part = major[s]?;
            let points = seg.members(s);
            let frames: Vec<usize> = (0..obs.frames())
                .filter(|&f| points.iter().any(|&p| obs.tracks.is_visible(f, p)))
                .collect();
            let n = points.len();
            Some(RigidBody {
                segment: s,
                w_from_body: frames.iter().map(|&f| poses[f][part]).collect(),
                frames,
                shape_in_body: points.iter().map(|&p| shape[p]).collect(),
                points,
                inlier: vec![true; n],
                // A perfect fit at the noise floor of `TruthFitter { floor: 1e-4 }`.
                point_rms_px: vec![0.01; n],
                cost: 0.0,
                reprojection_rms_px: 0.0,
                smoothness_weight: 0.0,
                iterations: 0,
                rejected_sightings: Vec::new(),
                residual_count: 0,
            })
        })
        .collect();
    RigidBodies {
        bodies,
        failures: Vec::new(),
    }
}

/// A rigid "optimizer" on the true 3D points: the body's shape is the points at its first
/// frame, its pose per frame the best rigid fit (Procrustes) to the true positions; its
/// normalized cost is `floor` plus the mean squared 3D residual over the visible sightings
/// (units²), so one rigid part costs `floor` and a union of two moving parts much more.
pub struct TruthFitter<'a> {
    /// The tracks (visibility).
    pub obs: &'a Observations,
    /// The truth.
    pub truth: &'a GroundTruth,
    /// Cost of a perfect fit, units² (stands in for the noise floor of a real optimizer).
    pub floor: f64,
}

impl Fitter for TruthFitter<'_> {
    fn fit(
        &self,
        component: usize,
        points: &[PointIdx],
        fixed_in_world: bool,
        _effort: Effort,
        _progress: &dyn Progress,
    ) -> Result<RigidBody, String> {
        if points.len() < 3 {
            return Err(format!("{} points: too few", points.len()));
        }
        let frames: Vec<usize> = (0..self.obs.frames())
            .filter(|&f| points.iter().any(|&p| self.obs.tracks.is_visible(f, p)))
            .collect();
        if frames.len() < 2 {
            return Err("seen in fewer than two frames".into());
        }
        let at = |f: usize| -> Vec<P3> {
            points
                .iter()
                .map(|&p| self.truth.point_in_w(f, p).expect("3D truth"))
                .collect()
        };
        let n = points.len() as f64;
        let (w_from_body, shape_in_body) = if fixed_in_world {
            let mut mean = vec![V3::zeros(); points.len()];
            for &f in &frames {
                for (m, p) in mean.iter_mut().zip(at(f)) {
                    *m += p.coords / frames.len() as f64;
                }
            }
            (
                vec![Iso3::identity(); frames.len()],
                mean.into_iter().map(P3::from).collect::<Vec<_>>(),
            )
        } else {
            let reference = at(frames[0]);
            let c0 = reference.iter().fold(V3::zeros(), |s, p| s + p.coords) / n;
            let shape: Vec<P3> = reference.iter().map(|p| P3::from(p.coords - c0)).collect();
            let poses = frames
                .iter()
                .map(|&f| {
                    let cur = at(f);
                    let c = cur.iter().fold(V3::zeros(), |s, p| s + p.coords) / n;
                    let m = cur.iter().zip(&shape).fold(Matrix3::zeros(), |s, (q, r)| {
                        s + (q.coords - c) * r.coords.transpose()
                    });
                    let rot = nearest_rotation(&m).ok_or("degenerate fit")?;
                    Ok(Iso3::from_parts(
                        Translation3::from(c),
                        UnitQuaternion::from_rotation_matrix(&rot),
                    ))
                })
                .collect::<Result<Vec<_>, String>>()?;
            (poses, shape)
        };
        let k = points.len();
        let mut body = RigidBody {
            segment: component,
            frames,
            w_from_body,
            points: points.to_vec(),
            shape_in_body,
            inlier: vec![true; k],
            point_rms_px: vec![0.0; k],
            cost: 0.0,
            reprojection_rms_px: 0.0,
            smoothness_weight: 0.0,
            iterations: 1,
            rejected_sightings: Vec::new(),
            residual_count: 0,
        };
        body.cost = self.normalized_cost(&body);
        // Per-point RMS (3D, units) with the floor, for the per-side merge test.
        for (i, &p) in body.points.iter().enumerate() {
            let (mut s, mut n) = (0.0, 0usize);
            for (k, &f) in body.frames.iter().enumerate() {
                if self.obs.tracks.is_visible(f, p) {
                    let t = self.truth.point_in_w(f, p).expect("3D truth");
                    s += (body.w_from_body[k] * body.shape_in_body[i] - t).norm_squared();
                    n += 1;
                }
            }
            body.point_rms_px[i] = (self.floor + s / n.max(1) as f64).sqrt();
        }
        Ok(body)
    }

    fn score_point(
        &self,
        body: &RigidBody,
        p: PointIdx,
    ) -> Option<asfm_merge::reassign::PointScore> {
        asfm_merge::reassign::score_point(self.obs, self.obs.cameras.as_deref()?, body, p)
    }

    fn normalized_cost(&self, body: &RigidBody) -> f64 {
        let mut sum = 0.0;
        let mut count = 0usize;
        for (k, &f) in body.frames.iter().enumerate() {
            for (i, &p) in body.points.iter().enumerate() {
                if self.obs.tracks.is_visible(f, p) {
                    let truth = self.truth.point_in_w(f, p).expect("3D truth");
                    sum += (body.w_from_body[k] * body.shape_in_body[i] - truth).norm_squared();
                    count += 1;
                }
            }
        }
        self.floor + sum / count.max(1) as f64
    }
}

/// The share of labeled points whose component's majority part is not their own part.
pub fn misclassification(seg: &Segmentation, truth: &GroundTruth) -> f64 {
    let major = majority_parts(seg, truth);
    let mut wrong = 0usize;
    let mut labeled = 0usize;
    for (p, l) in seg.labels.iter().enumerate() {
        if let Some(s) = l {
            labeled += 1;
            if major[*s] != Some(truth.point_part[p]) {
                wrong += 1;
            }
        }
    }
    wrong as f64 / labeled.max(1) as f64
}

/// Whether the found tree equals the truth's: the components map one to one onto the true
/// parts (by majority) and every component's parent is the component holding its true
/// parent's points (the root's parent is none). Returns what differs when it does not.
pub fn tree_differences(
    chain: &KinematicChain,
    seg: &Segmentation,
    truth: &GroundTruth,
) -> Vec<String> {
    let mut diffs = Vec::new();
    let major = majority_parts(seg, truth);
    if seg.segments != truth.parts.len() {
        diffs.push(format!(
            "{} components for {} true parts",
            seg.segments,
            truth.parts.len()
        ));
    }
    let mut holder = vec![None; truth.parts.len()];
    for (c, m) in major.iter().enumerate() {
        match m {
            Some(part) if holder[*part].is_none() => holder[*part] = Some(c),
            Some(part) => diffs.push(format!(
                "components {:?} and {c} both hold mostly part {}",
                holder[*part], truth.parts[*part].name
            )),
            None => diffs.push(format!("component {c} is empty")),
        }
    }
    for (c, m) in major.iter().enumerate() {
        let Some(part) = m else { continue };
        let expected = truth.parts[*part].parent.and_then(|q| holder[q]);
        if chain.parent.get(c).copied().flatten() != expected {
            diffs.push(format!(
                "component {c} ({}): parent {:?}, truth says {:?}",
                truth.parts[*part].name,
                chain.parent.get(c).copied().flatten(),
                expected
            ));
        }
    }
    diffs
}
