//! Oracles: every stage's artifact built straight from the truth. The pipeline's `--oracle`
//! flag feeds these in place of a stage's output, and tests use them to check that the
//! metrics reach their ideal values (E3D 0, Pgc 1, errors 0).

use crate::Error;
use asfm_types::geom::Iso3;
use asfm_types::{
    ArticulatedModel, ChainEdge, GroundTruth, JointKind, KinematicChain, Merged, ModelJoint,
    ModelPart, Observations, RigidBodies, RigidBody, Segmentation,
};

fn need_3d(truth: &GroundTruth) -> Result<(&Vec<asfm_types::geom::P3>, &Vec<Vec<Iso3>>), Error> {
    match (&truth.points_in_part, &truth.w_from_part) {
        (Some(s), Some(w)) => Ok((s, w)),
        _ => Err(Error::BadInput(
            "the truth has no 3D shape or poses (labels only): no oracle".into(),
        )),
    }
}

/// The truth's effective parts as a segmentation (`method = "oracle"`).
pub fn oracle_segmentation(truth: &GroundTruth) -> Segmentation {
    Segmentation {
        labels: truth.point_part.iter().map(|&p| Some(p)).collect(),
        segments: truth.parts.len(),
        main_body: (truth.root_part < truth.parts.len()).then_some(truth.root_part),
        method: "oracle".into(),
    }
}

/// The truth's parts as rigid bodies: the true pose in every frame where a point of the part
/// is seen, the true shape, all points inliers, the reprojection RMS measured against the
/// observations.
pub fn oracle_rigid(
    truth: &GroundTruth,
    observations: &Observations,
) -> Result<RigidBodies, Error> {
    let (shape, poses) = need_3d(truth)?;
    let frames = observations.frames().min(poses.len());
    let cams = observations.cameras.as_ref();
    let mut bodies = Vec::new();
    for part in 0..truth.parts.len() {
        let points: Vec<usize> = (0..truth.points().min(observations.points()))
            .filter(|&p| truth.point_part[p] == part)
            .collect();
        let seen: Vec<usize> = (0..frames)
            .filter(|&f| points.iter().any(|&p| observations.tracks.is_visible(f, p)))
            .collect();
        let mut sq = vec![0.0; points.len()];
        let mut cnt = vec![0usize; points.len()];
        if let Some(cams) = cams {
            for &f in &seen {
                for (k, &p) in points.iter().enumerate() {
                    let (Some(uv), Some(px)) = (
                        observations.tracks.get(f, p),
                        cams[f].project(&(poses[f][part] * shape[p])),
                    ) else {
                        continue;
                    };
                    sq[k] += (uv[0] - px[0]).powi(2) + (uv[1] - px[1]).powi(2);
                    cnt[k] += 1;
                }
            }
        }
        let total: f64 = sq.iter().sum();
        let n: usize = cnt.iter().sum();
        bodies.push(RigidBody {
            segment: part,
            w_from_body: seen.iter().map(|&f| poses[f][part]).collect(),
            frames: seen,
            shape_in_body: points.iter().map(|&p| shape[p]).collect(),
            inlier: vec![true; points.len()],
            point_rms_px: sq
                .iter()
                .zip(&cnt)
                .map(|(s, &c)| if c > 0 { (s / c as f64).sqrt() } else { 0.0 })
                .collect(),
            points,
            cost: total,
            reprojection_rms_px: if n > 0 {
                (total / n as f64).sqrt()
            } else {
                0.0
            },
            smoothness_weight: 0.0,
            iterations: 0,
            rejected_sightings: Vec::new(),
            residual_count: 2 * n,
        });
    }
    Ok(RigidBodies {
        bodies,
        failures: Vec::new(),
    })
}

/// The merge artifact of the truth: the oracle segmentation and bodies, no trials.
pub fn oracle_merged(truth: &GroundTruth, observations: &Observations) -> Result<Merged, Error> {
    Ok(Merged {
        segmentation: oracle_segmentation(truth),
        bodies: oracle_rigid(truth, observations)?,
        log: Vec::new(),
        reassigned: Vec::new(),
    })
}

/// The breadth-first order of the truth's part tree from the root (parents first).
fn bfs_parts(truth: &GroundTruth) -> Vec<usize> {
    let n = truth.parts.len();
    let mut order = Vec::with_capacity(n);
    let mut seen = vec![false; n];
    if truth.root_part < n {
        order.push(truth.root_part);
        seen[truth.root_part] = true;
    }
    let mut i = 0;
    while i < order.len() {
        let p = order[i];
        for c in 0..n {
            if !seen[c] && truth.parts[c].parent == Some(p) {
                seen[c] = true;
                order.push(c);
            }
        }
        i += 1;
    }
    order
}

/// The truth's part tree as a kinematic chain over the oracle segmentation's components
/// (component = true part). Edge weights are 0 (not measured).
pub fn oracle_chain(truth: &GroundTruth) -> KinematicChain {
    let n = truth.parts.len();
    let order = bfs_parts(truth);
    let in_tree: Vec<bool> = (0..n).map(|p| order.contains(&p)).collect();
    KinematicChain {
        components: n,
        root: truth.root_part.min(n.saturating_sub(1)),
        parent: (0..n)
            .map(|p| truth.parts[p].parent.filter(|_| in_tree[p]))
            .collect(),
        edges: order
            .iter()
            .filter_map(|&c| {
                truth.parts[c].parent.map(|p| ChainEdge {
                    parent: p,
                    child: c,
                    weight: 0.0,
                })
            })
            .collect(),
        isolated: (0..n).filter(|&p| !in_tree[p]).collect(),
    }
}

/// The truth as an articulated model: parts = true parts (same indices), one revolute model
/// joint per moving true joint in breadth-first order, the true axes, locations, angles and
/// poses. `reprojection_rms_px` is 0 (evaluate measures it from the observations).
pub fn oracle_model(truth: &GroundTruth) -> Result<ArticulatedModel, Error> {
    let (shape, poses) = need_3d(truth)?;
    let n = truth.parts.len();
    let frames = poses.len();
    let mut parts: Vec<ModelPart> = (0..n)
        .map(|t| {
            let points: Vec<usize> = (0..truth.points())
                .filter(|&p| truth.point_part[p] == t)
                .collect();
            ModelPart {
                component: t,
                shape_in_part: points.iter().map(|&p| shape[p]).collect(),
                points,
                parent: truth.parts[t].parent,
                joint: None,
            }
        })
        .collect();
    let mut joints = Vec::new();
    for c in bfs_parts(truth) {
        let (Some(p), Some(tj)) = (truth.parts[c].parent, truth.parts[c].joint) else {
            continue;
        };
        let Some(j) = truth.joints.get(tj) else {
            continue;
        };
        let child_from_parent = poses
            .first()
            .map_or(Iso3::identity(), |w| w[c].inverse() * w[p]);
        let range = j.angles.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - j.angles.iter().copied().fold(f64::INFINITY, f64::min);
        parts[c].joint = Some(joints.len());
        joints.push(ModelJoint {
            parent: p,
            child: c,
            kind: j.kind,
            axis_in_parent: j.axis_in_parent,
            axis_in_child: child_from_parent.rotation * j.axis_in_parent,
            location_in_parent: j.location_in_parent,
            location_in_child: child_from_parent * j.location_in_parent,
            angles: j.angles.clone(),
            observed: vec![true; frames],
            range: if range.is_finite() { range } else { 0.0 },
            axis_std_rad: None,
            location_std: None,
            pose_spread: None,
            range_std: None,
        });
    }
    // A rigid attachment (a part with a parent but no moving joint) gets a rigid joint so
    // that every non-root part has one.
    for c in 0..n {
        if let (Some(p), None) = (parts[c].parent, parts[c].joint) {
            parts[c].joint = Some(joints.len());
            let cfp = poses
                .first()
                .map_or(Iso3::identity(), |w| w[c].inverse() * w[p]);
            joints.push(ModelJoint {
                parent: p,
                child: c,
                kind: JointKind::Rigid,
                axis_in_parent: asfm_types::geom::V3::z(),
                axis_in_child: cfp.rotation * asfm_types::geom::V3::z(),
                location_in_parent: asfm_types::geom::P3::origin(),
                location_in_child: cfp * asfm_types::geom::P3::origin(),
                angles: vec![0.0; frames],
                observed: vec![true; frames],
                range: 0.0,
                axis_std_rad: None,
                location_std: None,
                pose_spread: None,
                range_std: None,
            });
        }
    }
    Ok(ArticulatedModel {
        parts,
        joints,
        root: truth.root_part,
        w_from_part: poses.clone(),
        reprojection_rms_px: 0.0,
    })
}
