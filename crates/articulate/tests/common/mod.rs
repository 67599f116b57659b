//! Shared helpers of the integration tests: scenes, oracle inputs and joint errors.
#![allow(dead_code)]

use asfm_articulate::oracle::{OracleNoise, from_truth};
use asfm_types::geom::{Iso3, V3};
use asfm_types::{ArticulatedModel, GroundTruth, KinematicChain, Merged, Observations};

/// A simulated NMC scene.
pub fn scene(params: &asfm_sim::Params) -> (Observations, GroundTruth) {
    let out = asfm_sim::run(&asfm_sim::Input::default(), params, &asfm_types::NoProgress)
        .expect("sim runs");
    (out.observations, out.truth)
}

/// Oracle merged components and chain.
pub fn oracle(obs: &Observations, truth: &GroundTruth, seed: u64) -> (Merged, KinematicChain) {
    from_truth(
        obs,
        truth,
        &OracleNoise {
            seed,
            ..OracleNoise::default()
        },
    )
    .expect("truth has 3D")
}

/// Errors of one recovered joint against its true joint, in w over the observed frames.
#[derive(Debug, Clone)]
pub struct JointErrors {
    /// Index of the true joint.
    pub truth_joint: usize,
    /// Mean axis angle error, radians.
    pub axis_rad: f64,
    /// Mean distance of the location to the true axis line, units.
    pub location: f64,
    /// |Δ_true − Δ_calc| over the observed frames, radians.
    pub range: f64,
    /// Reported axis std, radians.
    pub axis_std: Option<f64>,
    /// Reported location std, units.
    pub location_std: Option<f64>,
}

/// Matches model joints to truth joints through the oracle components (component = true part)
/// and measures the seed's errors (eqs. 22-24).
pub fn joint_errors(model: &ArticulatedModel, truth: &GroundTruth) -> Vec<JointErrors> {
    let mut out = Vec::new();
    for j in &model.joints {
        let child_part = model.parts[j.child].component;
        let Some(tj) = truth.parts[child_part].joint else {
            continue;
        };
        let frames: Vec<usize> = (0..j.observed.len()).filter(|&f| j.observed[f]).collect();
        let mut ea = 0.0;
        let mut el = 0.0;
        for &f in &frames {
            let a_true = truth.joint_axis_in_w(tj, f).unwrap().normalize();
            let j_true = truth.joint_location_in_w(tj, f).unwrap();
            let pose_p: &Iso3 = &model.w_from_part[f][j.parent];
            let a_calc: V3 = (pose_p.rotation * j.axis_in_parent).normalize();
            let j_calc = pose_p * j.location_in_parent;
            ea += a_true.dot(&a_calc).abs().min(1.0).acos();
            el += a_true.cross(&(j_calc - j_true)).norm();
        }
        let n = frames.len().max(1) as f64;
        let range_of = |v: &[f64]| {
            let lo = frames.iter().map(|&f| v[f]).fold(f64::INFINITY, f64::min);
            let hi = frames
                .iter()
                .map(|&f| v[f])
                .fold(f64::NEG_INFINITY, f64::max);
            hi - lo
        };
        out.push(JointErrors {
            truth_joint: tj,
            axis_rad: ea / n,
            location: el / n,
            range: (range_of(&truth.joints[tj].angles) - range_of(&j.angles)).abs(),
            axis_std: j.axis_std_rad,
            location_std: j.location_std,
        });
    }
    out
}

/// Replaces part `part`'s motion by a slide along `axis_in_parent` (in its parent's frame) from
/// −`half` to +`half` units over the frames, and re-projects its points through the cameras
/// (same visibility mask, fresh noise of `noise_px` from a fixed pattern).
pub fn make_prismatic(
    obs: &mut Observations,
    truth: &mut GroundTruth,
    part: usize,
    axis_in_parent: V3,
    half: f64,
    noise_px: f64,
) {
    let frames = obs.frames();
    let parent = truth.parts[part].parent.expect("not the root");
    let poses = truth.w_from_part.as_mut().expect("3D truth");
    let a = axis_in_parent.normalize();
    for f in 0..frames {
        let s = if frames > 1 {
            f as f64 / (frames - 1) as f64
        } else {
            0.5
        };
        let d = -half + 2.0 * half * s;
        // The home relation parent_from_part at angle 0 is identity-like in the sim (all
        // frames coincide with w at home), so the slid pose is parent ∘ T(d a).
        poses[f][part] = poses[f][parent] * Iso3::translation(d * a.x, d * a.y, d * a.z);
    }
    let shape = truth.points_in_part.clone().expect("3D truth");
    let cams = obs.cameras.clone().expect("cameras");
    for p in 0..obs.points() {
        if truth.point_part[p] != part {
            continue;
        }
        for f in 0..frames {
            if !obs.tracks.is_visible(f, p) {
                continue;
            }
            let p_w = poses[f][part] * shape[p];
            match cams[f].project(&p_w) {
                Some(uv) => {
                    let k = (f * 7919 + p * 104729) as f64;
                    let du = noise_px * (k * 0.618).sin();
                    let dv = noise_px * (k * 0.414).cos();
                    obs.tracks.set(f, p, [uv[0] + du, uv[1] + dv]);
                }
                None => obs.tracks.clear(f, p),
            }
        }
    }
    // Children of the slid part follow it.
    let children: Vec<usize> = (0..truth.parts.len())
        .filter(|&c| truth.parts[c].parent == Some(part))
        .collect();
    assert!(children.is_empty(), "make_prismatic expects a leaf part");
    if let Some(j) = truth.parts[part].joint {
        truth.joints[j].kind = asfm_types::JointKind::Prismatic;
    }
}
