//! The figures of a run, made straight from its artifacts (what the pipeline writes into
//! `figures/`). Each is a thin adapter onto the plain-data functions of the crate.

use crate::{
    Error, Figure, JointGlyph, JointSeries, Labelled, joint_angles, parts_and_joints, point_cloud,
    route, trajectory_mask, truth_vs_recovered, workspace_grid,
};
use asfm_metrics::joints::joint_errors;
use asfm_metrics::matching::match_parts;
use asfm_metrics::workspace::Workspace;
use asfm_types::{ArticulatedModel, FrameIdx, GroundTruth, Observations};

fn arr(p: &asfm_types::geom::P3) -> [f64; 3] {
    [p.x, p.y, p.z]
}

/// The trajectory-matrix mask of the observations, grouped and coloured by the true
/// component when a truth is given.
pub fn mask_figure(obs: &Observations, truth: Option<&GroundTruth>) -> Result<Figure, Error> {
    let names: Vec<String> = truth
        .map(|t| t.components.iter().map(|c| c.name.clone()).collect())
        .unwrap_or_default();
    trajectory_mask(
        &obs.tracks,
        truth.map(|t| t.point_component.as_slice()),
        &names,
        &format!(
            "Trajectory matrix: {} frames × {} points ({})",
            obs.frames(),
            obs.points(),
            obs.source
        ),
    )
}

/// The camera route with the Sun directions.
pub fn route_figure(obs: &Observations) -> Result<Figure, Error> {
    let cams = obs
        .cameras
        .as_ref()
        .ok_or_else(|| Error::BadInput("the observations have no cameras".into()))?;
    route(
        cams,
        &format!("Inspection route in the Hill frame ({})", obs.source),
    )
}

/// The true point cloud at `frame`, coloured by true component.
pub fn truth_cloud_figure(truth: &GroundTruth, frame: FrameIdx) -> Result<Figure, Error> {
    let pts: Vec<[f64; 3]> = (0..truth.points())
        .filter_map(|p| truth.point_in_w(frame, p).map(|x| arr(&x)))
        .collect();
    if pts.len() != truth.points() {
        return Err(Error::BadInput(format!(
            "the truth has no 3D at frame {frame}"
        )));
    }
    let names: Vec<String> = truth.components.iter().map(|c| c.name.clone()).collect();
    point_cloud(
        &pts,
        &truth.point_component,
        &names,
        &format!("True point cloud by component, frame {frame}"),
    )
}

/// Fig. 5a: true and recovered positions of the model's points seen in `frame`.
pub fn truth_vs_recovered_figure(
    obs: &Observations,
    truth: &GroundTruth,
    model: &ArticulatedModel,
    frame: FrameIdx,
) -> Result<Figure, Error> {
    let mut t = Vec::new();
    let mut r = Vec::new();
    for part in &model.parts {
        for &p in &part.points {
            if frame >= obs.frames() || p >= obs.points() || !obs.tracks.is_visible(frame, p) {
                continue;
            }
            if let (Some(a), Some(b)) = (truth.point_in_w(frame, p), model.point_in_w(frame, p)) {
                t.push(arr(&a));
                r.push(arr(&b));
            }
        }
    }
    truth_vs_recovered(
        &t,
        &r,
        &format!(
            "True and recovered 3D points, frame {frame} ({} points)",
            t.len()
        ),
    )
}

/// Fig. 5b: the model's parts, chain, joint locations and axes at `frame`. With a truth, each
/// part's legend names the true part it is matched to.
pub fn parts_figure(
    model: &ArticulatedModel,
    truth: Option<&GroundTruth>,
    frame: FrameIdx,
) -> Result<Figure, Error> {
    let poses = model
        .w_from_part
        .get(frame)
        .ok_or_else(|| Error::BadInput(format!("the model has no frame {frame}")))?;
    let matching = truth.map(|t| {
        let found: Vec<Vec<usize>> = model.parts.iter().map(|p| p.points.clone()).collect();
        (t, match_parts(&found, t))
    });
    let parts: Vec<Labelled> = model
        .parts
        .iter()
        .enumerate()
        .map(|(i, part)| {
            let name = match &matching {
                Some((t, m)) => match m.found_to_truth[i] {
                    Some(tp) => format!("part {i} ≈ {}", t.parts[tp].name),
                    None => format!("part {i} (unmatched)"),
                },
                None => format!("part {i}"),
            };
            Labelled {
                name,
                points: part
                    .shape_in_part
                    .iter()
                    .map(|s| arr(&(poses[i] * s)))
                    .collect(),
            }
        })
        .collect();
    let joints: Vec<JointGlyph> = model
        .joints
        .iter()
        .filter(|j| j.kind != asfm_types::JointKind::Rigid && j.parent < poses.len())
        .map(|j| {
            let pose = &poses[j.parent];
            let a = (pose.rotation * j.axis_in_parent).normalize();
            JointGlyph {
                parent: j.parent,
                child: j.child,
                location: arr(&(pose * j.location_in_parent)),
                axis: [a.x, a.y, a.z],
            }
        })
        .collect();
    parts_and_joints(
        &parts,
        &joints,
        &format!("Recovered parts, kinematic chain, joints and axes, frame {frame}"),
    )
}

/// Fig. 5c: the workspace grids computed by `asfm_metrics::workspace`.
pub fn workspace_figure(ws: &Workspace) -> Result<Figure, Error> {
    let pts: Vec<[f64; 3]> = (0..ws.grid.len()).map(|i| arr(&ws.grid.point(i))).collect();
    workspace_grid(
        &pts,
        &ws.truth,
        &ws.calc,
        &format!(
            "Workspace on a {m}×{m}×{m} grid: Pwc {:.3}, Pwoc {:.3}, Pgc {:.3}",
            ws.pwc,
            ws.pwoc,
            ws.pgc,
            m = ws.grid.m
        ),
    )
}

/// True against recovered joint angles over the frames, one panel per matched joint (joints
/// matched as by evaluate). The recovered angle is shown after aligning its sign (through the
/// axis direction) and its offset (the mean difference over the observed frames), since a
/// model's zero angle is arbitrary.
pub fn joint_angles_figure(model: &ArticulatedModel, truth: &GroundTruth) -> Result<Figure, Error> {
    let found: Vec<Vec<usize>> = model.parts.iter().map(|p| p.points.clone()).collect();
    let je = joint_errors(model, truth, &match_parts(&found, truth));
    let series: Vec<JointSeries> = je
        .matched
        .iter()
        .map(|e| {
            let j = &model.joints[e.found];
            let t = &truth.joints[e.truth].angles;
            let obs: Vec<usize> = (0..j.angles.len().min(t.len()))
                .filter(|&f| j.observed.get(f).copied().unwrap_or(false))
                .collect();
            let offset = if obs.is_empty() {
                0.0
            } else {
                obs.iter()
                    .map(|&f| t[f] - e.sign * j.angles[f])
                    .sum::<f64>()
                    / obs.len() as f64
            };
            JointSeries {
                name: format!(
                    "{} (model joint {}): axis error {:.2}°",
                    e.name, e.found, e.axis_error_deg
                ),
                truth: t.clone(),
                recovered: (0..j.angles.len())
                    .map(|f| {
                        j.observed
                            .get(f)
                            .copied()
                            .unwrap_or(false)
                            .then(|| e.sign * j.angles[f] + offset)
                    })
                    .collect(),
            }
        })
        .collect();
    joint_angles(&series, "True and recovered joint angles")
}

/// One figure of a run's set: its name (`figures/<name>.png|svg`) and the figure, or why it
/// cannot be drawn (the pipeline skips it with a warning).
pub type NamedFigure = (String, Result<Figure, Error>);

/// The figures of the sim stage, named for `figures/<name>.png|svg`: `trajectory_mask`,
/// `route` (when the cameras are known) and `truth_cloud` (middle frame, when the truth has
/// 3D). Each comes with its own result, so one that cannot be drawn does not stop the others.
pub fn sim_figures(obs: &Observations, truth: &GroundTruth) -> Vec<NamedFigure> {
    let mut out = vec![("trajectory_mask".to_string(), mask_figure(obs, Some(truth)))];
    if obs.cameras.is_some() {
        out.push(("route".into(), route_figure(obs)));
    }
    if let Some(f) = truth.frames().filter(|&f| f > 0) {
        out.push(("truth_cloud".into(), truth_cloud_figure(truth, f / 2)));
    }
    out
}

/// The figures of the evaluate stage, named for `figures/<name>.png|svg`, at the middle frame:
/// `fig5b_parts` and, when the truth has motion (not a labels-only truth),
/// `fig5a_truth_vs_recovered`, `fig5c_workspace` (the workspace recomputed with evaluate's
/// default parameters) and `joint_angles` (the matched joints). Each comes with its own
/// result: a figure that cannot be drawn (no points, no joint matched, ...) is an `Err` entry
/// and does not stop the others.
pub fn model_figures(
    obs: &Observations,
    truth: &GroundTruth,
    model: &ArticulatedModel,
) -> Vec<NamedFigure> {
    let frame = model.w_from_part.len() / 2;
    let mut out = Vec::new();
    let motion = truth.frames().is_some();
    if motion {
        out.push((
            "fig5a_truth_vs_recovered".to_string(),
            truth_vs_recovered_figure(obs, truth, model, frame),
        ));
    }
    out.push((
        "fig5b_parts".into(),
        parts_figure(model, Some(truth), frame),
    ));
    if motion {
        let p = asfm_metrics::Params::default();
        let ws = asfm_metrics::workspace::workspace(
            truth,
            model,
            p.grid_m,
            p.sweep_steps,
            p.grid_padding,
        )
        .map_err(|e| Error::BadInput(format!("no workspace: {e}")))
        .and_then(|ws| workspace_figure(&ws));
        out.push(("fig5c_workspace".into(), ws));
        out.push(("joint_angles".into(), joint_angles_figure(model, truth)));
    }
    out
}
