//! Oracle inputs from a simulated truth: the [`Merged`] and [`KinematicChain`] that perfect
//! segment, rigid, merge and chain stages would give, with controlled noise on the rigid poses
//! and shapes. Used by the tests, the doc example and benchmarks (`--oracle segment` runs).
//!
//! Each true part becomes one component. Its rigid body is seen in the frames where at least
//! three of its points are tracked; its body frame is the part frame moved to the shape's
//! centroid and turned by a random rotation (rigid's gauge is arbitrary too); every pose gets
//! an independent small rotation and translation error, every shape point a position error.

use asfm_types::geom::{Iso3, P3, V3};
use asfm_types::{
    ChainEdge, GroundTruth, KinematicChain, Merged, Observations, RigidBodies, RigidBody,
    Segmentation,
};
use nalgebra::Translation3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Noise put on the oracle rigid bodies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OracleNoise {
    /// Standard deviation of each pose's rotation error per axis, radians.
    pub rotation_rad: f64,
    /// Standard deviation of each pose's translation error per axis, units.
    pub translation: f64,
    /// Standard deviation of each shape point's error per axis, units.
    pub shape: f64,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for OracleNoise {
    fn default() -> Self {
        Self {
            rotation_rad: 2e-3,
            translation: 5e-3,
            shape: 5e-3,
            seed: 7,
        }
    }
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    // Box-Muller from two uniforms (rand_distr is not needed for this).
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn gauss3(rng: &mut ChaCha8Rng, s: f64) -> V3 {
    V3::new(gauss(rng) * s, gauss(rng) * s, gauss(rng) * s)
}

/// Builds the oracle merged components and chain from a truth with 3D. `None` when the truth
/// has no poses or shapes.
pub fn from_truth(
    observations: &Observations,
    truth: &GroundTruth,
    noise: &OracleNoise,
) -> Option<(Merged, KinematicChain)> {
    let poses = truth.w_from_part.as_ref()?;
    let shape = truth.points_in_part.as_ref()?;
    let nparts = truth.parts.len();
    let frames = observations.frames();
    let mut rng = ChaCha8Rng::seed_from_u64(noise.seed);
    let labels: Vec<Option<usize>> = truth.point_part.iter().map(|&p| Some(p)).collect();
    let segmentation = Segmentation {
        labels,
        segments: nparts,
        main_body: Some(truth.root_part),
        method: "oracle".into(),
    };
    let mut bodies = Vec::new();
    for k in 0..nparts {
        let points = segmentation.members(k);
        if points.is_empty() {
            continue;
        }
        let centroid =
            points.iter().fold(V3::zeros(), |a, &p| a + shape[p].coords) / points.len() as f64;
        let part_from_body = Iso3::from_parts(
            Translation3::from(centroid),
            crate::so3::exp(&gauss3(&mut rng, 1.0)),
        );
        let body_from_part = part_from_body.inverse();
        let mut fs = Vec::new();
        let mut w_from_body = Vec::new();
        for f in 0..frames.min(poses.len()) {
            let seen = points
                .iter()
                .filter(|&&p| observations.tracks.is_visible(f, p))
                .count();
            if seen < 3 {
                continue;
            }
            let err = Iso3::from_parts(
                Translation3::from(gauss3(&mut rng, noise.translation)),
                crate::so3::exp(&gauss3(&mut rng, noise.rotation_rad)),
            );
            fs.push(f);
            w_from_body.push(err * poses[f][k] * part_from_body);
        }
        let shape_in_body: Vec<P3> = points
            .iter()
            .map(|&p| body_from_part * shape[p] + gauss3(&mut rng, noise.shape))
            .collect();
        let n = points.len();
        bodies.push(RigidBody {
            segment: k,
            frames: fs,
            w_from_body,
            points,
            shape_in_body,
            inlier: vec![true; n],
            point_rms_px: vec![0.0; n],
            cost: 0.0,
            reprojection_rms_px: 0.0,
            smoothness_weight: 0.0,
            iterations: 0,
            rejected_sightings: Vec::new(),
            residual_count: 0,
        });
    }
    let parent: Vec<Option<usize>> = truth.parts.iter().map(|p| p.parent).collect();
    let mut edges = Vec::new();
    let mut queue = std::collections::VecDeque::from([truth.root_part]);
    while let Some(p) = queue.pop_front() {
        for (c, par) in parent.iter().enumerate() {
            if *par == Some(p) {
                edges.push(ChainEdge {
                    parent: p,
                    child: c,
                    weight: 0.0,
                });
                queue.push_back(c);
            }
        }
    }
    let chain = KinematicChain {
        components: nparts,
        root: truth.root_part,
        parent,
        edges,
        isolated: Vec::new(),
    };
    let merged = Merged {
        segmentation,
        bodies: RigidBodies {
            bodies,
            failures: Vec::new(),
        },
        log: Vec::new(),
        reassigned: Vec::new(),
    };
    Some((merged, chain))
}
