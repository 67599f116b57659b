//! The hand experiment of seed 000 section 5 (Table 2, Fig. 6) on the simulated hand of
//! [`asfm_sim::hand`].

use crate::Error;
use crate::hierarchy::{
    ArticulatedPart, HierarchyParams, JointModel, MetricFrom, hierarchical_factorization,
    tree_joint_angles,
};
use crate::refine::{Refine, unknowns_per_frame};
/// The hand simulation's parameters (re-exported so that callers need not depend on asfm-sim).
pub use asfm_sim::hand::HandParams;
use asfm_sim::hand::{AngleKind, JointDof, simulate};

/// One joint angle's comparison with the truth (a row of seed 000 Table 2).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AngleReport {
    /// `index`, `middle`, `ring`, `little`, `thumb`.
    pub finger: String,
    /// `mcp_abduction`, `mcp_flexion`, `pip_flexion`, `dip_flexion`, `tm_abduction`, ...
    pub angle: String,
    /// Root mean square error over the frames, degrees.
    pub rmse_deg: f64,
    /// Standard deviation of the absolute difference over the frames, degrees.
    pub std_deg: f64,
    /// Range of motion of the true angle (max − min over the frames), degrees.
    pub rom_deg: f64,
    /// `rmse_deg / rom_deg`.
    pub rrmse: f64,
    /// True angle per frame, degrees (Fig. 6, blue).
    pub truth_deg: Vec<f64>,
    /// Recovered angle per frame, degrees (Fig. 6, red).
    pub recovered_deg: Vec<f64>,
}

/// The result of [`hand_experiment`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HandReport {
    /// Pixel noise σ.
    pub noise_px: f64,
    /// Frames.
    pub frames: usize,
    /// Seed.
    pub seed: u64,
    /// Whether relative rotations were projected onto the joints' DOF before reading angles.
    pub project_dof: bool,
    /// Whether self-occlusion was on (holes filled by the missing-data solver).
    pub self_occlusion: bool,
    /// The metric upgrade of every part.
    pub metric: MetricFrom,
    /// The articulated refinement after the hierarchical solve.
    pub refine: Refine,
    /// Observed image coordinates (2 per sighting).
    pub observed_coordinates: usize,
    /// Every angle, fingers in the order index, middle, ring, little, thumb.
    pub angles: Vec<AngleReport>,
    /// RMS reprojection error over every observed coordinate of the final motion, pixels.
    pub reprojection_rms_px: f64,
    /// The same for the hierarchical factorization before the refinement, pixels.
    pub factorization_rms_px: f64,
    /// What a correct model fitted by least squares leaves at this noise:
    /// `σ · sqrt((n − d) / n)` with n observed coordinates and d unknowns (refined fits only:
    /// d = frames × unknowns per frame; `None` without refinement).
    pub expected_rms_px: Option<f64>,
    /// Mean over child parts of the gap between linked-ends and centroid origins, pixels.
    pub link_gap_px: f64,
}

impl HandReport {
    /// The report of one finger's angle, e.g. `("index", "pip_flexion")`.
    pub fn get(&self, finger: &str, angle: &str) -> Option<&AngleReport> {
        self.angles
            .iter()
            .find(|a| a.finger == finger && a.angle == angle)
    }
}

/// The kinematic model of a simulated hand as [`hierarchical_factorization`] takes it: per
/// part its point columns, calibrated model points, joint location, base rotation and DOF.
pub fn articulated_parts(truth: &asfm_sim::hand::HandTruth) -> Vec<ArticulatedPart> {
    truth
        .parts
        .iter()
        .enumerate()
        .map(|(k, hp)| {
            let columns: Vec<usize> = (0..truth.point_part.len())
                .filter(|&p| truth.point_part[p] == k)
                .collect();
            ArticulatedPart {
                name: hp.name.clone(),
                parent: hp.parent,
                model_points: columns.iter().map(|&p| truth.points_in_part[p]).collect(),
                columns,
                joint_in_parent: hp.joint_in_parent,
                base: hp.base.to_rotation_matrix().into_inner(),
                joint: match hp.dof {
                    JointDof::Root => JointModel::Root,
                    JointDof::One => JointModel::Hinge,
                    JointDof::Two => JointModel::TwoAxis,
                },
            }
        })
        .collect()
}

/// Runs seed 000's experiment: simulate the hand (`frames` frames, pixel noise `noise_px`,
/// `seed`), recover it with the hierarchical factorization, and compare every joint angle.
pub fn hand_experiment(
    noise_px: f64,
    frames: usize,
    seed: u64,
    project_dof: bool,
) -> Result<HandReport, Error> {
    let params = HandParams {
        noise_px,
        frames,
        seed,
        ..HandParams::default()
    };
    hand_experiment_with(&params, project_dof)
}

/// [`hand_experiment`] with every hand parameter (points per part, self-occlusion, ...).
pub fn hand_experiment_with(params: &HandParams, project_dof: bool) -> Result<HandReport, Error> {
    let hp = HierarchyParams {
        missing: crate::lowrank::LowRankParams {
            restarts: 5,
            seed: params.seed,
            ..Default::default()
        },
        ..HierarchyParams::default()
    };
    hand_experiment_params(params, &hp, project_dof)
}

/// [`hand_experiment_with`] with explicit hierarchy parameters (metric upgrade, solver).
pub fn hand_experiment_params(
    params: &HandParams,
    hp: &HierarchyParams,
    project_dof: bool,
) -> Result<HandReport, Error> {
    let sim = simulate(params).map_err(|e| Error::InvalidParam {
        field: "hand".into(),
        problem: e.to_string(),
    })?;
    let truth = &sim.truth;
    let parts = articulated_parts(truth);
    let motions = hierarchical_factorization(&sim.observations.tracks, &parts, hp)?;
    let recovered = tree_joint_angles(&parts, &motions, project_dof);
    let mut angles = Vec::new();
    for ta in &truth.angles {
        let part = &truth.parts[ta.part];
        let kind = match ta.kind {
            AngleKind::Abduction => "abduction",
            AngleKind::Flexion => "flexion",
        };
        let rec: Vec<f64> = recovered[ta.part]
            .iter()
            .map(|ja| match ta.kind {
                AngleKind::Abduction => ja.abduction,
                AngleKind::Flexion => ja.flexion,
            })
            .map(f64::to_degrees)
            .collect();
        let tru: Vec<f64> = ta.values.iter().map(|v| v.to_degrees()).collect();
        let n = tru.len().max(1) as f64;
        let diffs: Vec<f64> = tru.iter().zip(&rec).map(|(t, r)| (t - r).abs()).collect();
        let rmse = (diffs.iter().map(|d| d * d).sum::<f64>() / n).sqrt();
        let mean_abs = diffs.iter().sum::<f64>() / n;
        let std = (diffs.iter().map(|d| (d - mean_abs).powi(2)).sum::<f64>() / n).sqrt();
        let rom = tru.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - tru.iter().cloned().fold(f64::INFINITY, f64::min);
        angles.push(AngleReport {
            finger: part.finger.clone(),
            angle: format!("{}_{kind}", part.joint_name),
            rmse_deg: rmse,
            std_deg: std,
            rom_deg: rom,
            rrmse: if rom > 0.0 { rmse / rom } else { f64::INFINITY },
            truth_deg: tru,
            recovered_deg: rec,
        });
    }
    let n_children = motions.len().saturating_sub(1).max(1) as f64;
    // pooled rms over every observed coordinate (parts weighted by their sightings)
    let sightings: Vec<usize> = parts
        .iter()
        .map(|p| {
            p.columns
                .iter()
                .map(|&c| sim.observations.tracks.track_len(c))
                .sum()
        })
        .collect();
    let n_coords = 2 * sightings.iter().sum::<usize>();
    let pooled = |rms: &dyn Fn(&crate::hierarchy::PartMotion) -> f64| {
        let sq: f64 = motions
            .iter()
            .zip(&sightings)
            .map(|(m, &n)| rms(m).powi(2) * 2.0 * n as f64)
            .sum();
        (sq / n_coords.max(1) as f64).sqrt()
    };
    let refined = motions.first().is_some_and(|m| m.refined);
    let dof = params.frames * unknowns_per_frame(&parts, hp.refine.mode);
    let expected = (refined && n_coords > dof)
        .then(|| params.noise_px * ((n_coords - dof) as f64 / n_coords as f64).sqrt());
    Ok(HandReport {
        noise_px: params.noise_px,
        frames: params.frames,
        seed: params.seed,
        project_dof,
        self_occlusion: params.self_occlusion,
        metric: hp.metric,
        refine: if refined { hp.refine.mode } else { Refine::Off },
        observed_coordinates: n_coords,
        angles,
        reprojection_rms_px: pooled(&|m| m.reprojection_rms_px),
        factorization_rms_px: pooled(&|m| m.factorization_rms_px),
        expected_rms_px: expected,
        link_gap_px: motions.iter().skip(1).map(|m| m.link_gap_px).sum::<f64>() / n_children,
    })
}
