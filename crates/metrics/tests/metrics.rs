//! The evaluate stage on simulated scenes with oracle inputs and hand-made perturbations whose
//! effect on each metric is known in closed form.

use asfm_metrics::compare::{JointTolerance, compare_model, compare_segmentation};
use asfm_metrics::matching::match_parts;
use asfm_metrics::{
    Input, Params, oracle_chain, oracle_merged, oracle_model, oracle_rigid, oracle_segmentation,
    run, run_detailed,
};
use asfm_types::geom::{Rot3, V3};
use asfm_types::{
    ArticulatedModel, ComponentTruth, Evaluation, GroundTruth, NoProgress, Observations, PartTruth,
    Segmentation,
};
use nalgebra::{Translation3, Unit};
use std::collections::BTreeMap;

fn scene() -> (Observations, GroundTruth) {
    let p = asfm_sim::Params {
        frames: 20,
        points: 600,
        ..asfm_sim::Params::default()
    };
    let out = asfm_sim::run(&asfm_sim::Input::default(), &p, &NoProgress).expect("sim");
    (out.observations, out.truth)
}

fn small() -> Params {
    Params {
        grid_m: 24,
        sweep_steps: 5,
        ..Params::default()
    }
}

fn eval_model(obs: &Observations, truth: &GroundTruth, model: &ArticulatedModel) -> Evaluation {
    let t = BTreeMap::new();
    let input = Input {
        truth: Some(truth),
        model: Some(model),
        ..Input::new(obs, &t)
    };
    run(&input, &small(), &NoProgress).expect("evaluate")
}

fn close(ev: &Evaluation, key: &str, want: f64, tol: f64) {
    let got = ev.get(key).unwrap_or_else(|| panic!("{key} is None"));
    assert!(
        (got - want).abs() <= tol,
        "{key}: {got} differs from {want} by more than {tol}"
    );
}

#[test]
fn all_oracles_give_ideal_metrics() {
    let (obs, truth) = scene();
    let seg = oracle_segmentation(&truth);
    let rigid = oracle_rigid(&truth, &obs).unwrap();
    let merged = oracle_merged(&truth, &obs).unwrap();
    let chain = oracle_chain(&truth);
    let model = oracle_model(&truth).unwrap();
    let mut timings = BTreeMap::new();
    timings.insert("sim".to_string(), 0.25);
    let input = Input {
        truth: Some(&truth),
        segmentation: Some(&seg),
        rigid: Some(&rigid),
        merged: Some(&merged),
        chain: Some(&chain),
        model: Some(&model),
        ..Input::new(&obs, &timings)
    };
    let ev = run(&input, &small(), &NoProgress).unwrap();
    for (key, want) in [
        ("segmentation.purity", 1.0),
        ("segmentation.misclassification", 0.0),
        ("segmentation.ari", 1.0),
        ("segmentation.main_body_precision", 1.0),
        ("segmentation.main_body_recall", 1.0),
        ("segmentation.parts_found", truth.parts.len() as f64),
        ("segmentation.parts_truth", truth.parts.len() as f64),
        ("reconstruction.e3d", 0.0),
        ("chain.tree_correct", 1.0),
        ("chain.joints_found", 5.0),
        ("chain.joints_truth", 5.0),
        ("chain.joints_matched", 5.0),
        ("joints.axis_error_deg", 0.0),
        ("joints.location_error", 0.0),
        ("joints.angle_range_error_deg", 0.0),
        ("joints.angle_rate_error_deg", 0.0),
        ("workspace.pwc", 1.0),
        ("workspace.pwoc", 0.0),
        ("workspace.pgc", 1.0),
        ("timing_s.sim", 0.25),
    ] {
        close(&ev, key, want, 1e-9);
    }
    // The sim's pixel noise is 0.5 px per coordinate: the 2D RMS of the truth is about
    // 0.5 √2 ≈ 0.71 px.
    close(
        &ev,
        "reconstruction.reprojection_rms_px",
        0.5 * 2f64.sqrt(),
        0.05,
    );
    assert_eq!(ev.get("segmentation.points"), Some(truth.points() as f64));
    use asfm_types::Artifact;
    ev.validate().unwrap();
    // The rigid bodies alone give E3D 0 too.
    let input = Input {
        truth: Some(&truth),
        rigid: Some(&rigid),
        ..Input::new(&obs, &timings)
    };
    let ev = run(&input, &small(), &NoProgress).unwrap();
    close(&ev, "reconstruction.e3d", 0.0, 1e-12);
    assert_eq!(ev.get("workspace.pgc"), None, "no model, no workspace");
}

#[test]
fn missing_inputs_are_none_and_every_key_is_present() {
    let (obs, _) = scene();
    let t = BTreeMap::new();
    let ev = run(&Input::new(&obs, &t), &Params::default(), &NoProgress).unwrap();
    for k in asfm_metrics::KEYS {
        assert!(ev.metrics.contains_key(*k), "{k} missing");
        assert_eq!(ev.get(k), None, "{k} should be None without inputs");
    }
    assert!(ev.notes.iter().any(|n| n.contains("no truth")));
}

#[test]
fn e3d_of_a_known_offset_matches_the_closed_form() {
    let (obs, truth) = scene();
    let mut model = oracle_model(&truth).unwrap();
    let d = V3::new(0.3, -0.4, 0.0); // |d| = 0.5
    for row in &mut model.w_from_part {
        for pose in row.iter_mut() {
            *pose = Translation3::from(d) * *pose;
        }
    }
    // Every seen point moves by d: ‖S_true − S_calc‖ = √n_f |d| in frame f.
    let (mut num, mut den) = (0.0, 0.0);
    for f in 0..obs.frames() {
        let seen: Vec<usize> = (0..obs.points())
            .filter(|&p| obs.tracks.is_visible(f, p))
            .collect();
        num += (seen.len() as f64).sqrt() * 0.5;
        den += seen
            .iter()
            .map(|&p| truth.point_in_w(f, p).unwrap().coords.norm_squared())
            .sum::<f64>()
            .sqrt();
    }
    let ev = eval_model(&obs, &truth, &model);
    close(&ev, "reconstruction.e3d", num / den, 1e-12);
    // A translation of the whole model moves every joint location by d: for every joint the
    // error is |â × d| in w.
    assert!(ev.get("joints.location_error").unwrap() > 0.0);
    close(&ev, "joints.axis_error_deg", 0.0, 1e-9);
}

/// A unit vector perpendicular to `a`.
fn perpendicular(a: &V3) -> V3 {
    let t = if a.x.abs() < 0.9 { V3::x() } else { V3::y() };
    a.cross(&t).normalize()
}

#[test]
fn a_known_axis_tilt_gives_that_axis_error_on_that_joint_only() {
    let (obs, truth) = scene();
    let mut model = oracle_model(&truth).unwrap();
    let j = 2;
    let a = model.joints[j].axis_in_parent;
    let tilt = Rot3::from_axis_angle(&Unit::new_normalize(perpendicular(&a)), 5f64.to_radians());
    model.joints[j].axis_in_parent = tilt * a;
    let ev = eval_model(&obs, &truth, &model);
    // Five matched joints, one off by 5°: the mean is 1°.
    close(&ev, "joints.axis_error_deg", 1.0, 1e-9);
    close(&ev, "joints.location_error", 0.0, 1e-9);
    let err = compare_model(&model, &truth, &JointTolerance::default()).unwrap_err();
    let text = err.to_string();
    assert_eq!(err.lines.len(), 1, "{text}");
    assert!(
        text.contains(&truth.joints[ev_truth_joint(&model, &truth, j)].name)
            && text.contains("axis error 5.0000°"),
        "{text}"
    );
}

fn ev_truth_joint(model: &ArticulatedModel, truth: &GroundTruth, j: usize) -> usize {
    let child = model.joints[j].child;
    truth.parts[child].joint.unwrap()
}

#[test]
fn a_known_location_offset_across_the_axis_is_measured_and_along_it_is_free() {
    let (obs, truth) = scene();
    let mut model = oracle_model(&truth).unwrap();
    let a = model.joints[0].axis_in_parent;
    model.joints[0].location_in_parent += a * 0.7; // along the axis: still on the line
    let ev = eval_model(&obs, &truth, &model);
    close(&ev, "joints.location_error", 0.0, 1e-9);
    model.joints[0].location_in_parent += perpendicular(&a) * 0.25;
    let ev = eval_model(&obs, &truth, &model);
    close(&ev, "joints.location_error", 0.25 / 5.0, 1e-9);
}

#[test]
fn a_known_angle_ramp_gives_the_closed_form_range_and_rate_errors() {
    let (obs, truth) = scene();
    let mut model = oracle_model(&truth).unwrap();
    let j = 0;
    let tj = ev_truth_joint(&model, &truth, j);
    let phi = truth.joints[tj].angles.clone();
    // φ_calc = 1.2 φ_true + 0.3: Δ_calc = 1.2 Δ_true; φ̇_calc = 1.2 φ̇_true.
    model.joints[j].angles = phi.iter().map(|x| 1.2 * x + 0.3).collect();
    let range =
        phi.iter().cloned().fold(f64::MIN, f64::max) - phi.iter().cloned().fold(f64::MAX, f64::min);
    let rate: f64 =
        phi.windows(2).map(|w| (w[0] - w[1]).abs()).sum::<f64>() / (phi.len() - 1) as f64;
    let ev = eval_model(&obs, &truth, &model);
    close(
        &ev,
        "joints.angle_range_error_deg",
        (0.2 * range).to_degrees() / 5.0,
        1e-9,
    );
    close(
        &ev,
        "joints.angle_rate_error_deg",
        (0.2 * rate).to_degrees() / 5.0,
        1e-9,
    );
}

#[test]
fn a_flipped_axis_with_a_negated_angle_is_the_same_joint() {
    let (obs, truth) = scene();
    let mut model = oracle_model(&truth).unwrap();
    for j in &mut model.joints {
        j.axis_in_parent = -j.axis_in_parent;
        j.axis_in_child = -j.axis_in_child;
        j.angles = j.angles.iter().map(|x| 0.1 - x).collect();
    }
    let ev = eval_model(&obs, &truth, &model);
    close(&ev, "joints.axis_error_deg", 0.0, 1e-9);
    close(&ev, "joints.angle_range_error_deg", 0.0, 1e-9);
    close(&ev, "joints.angle_rate_error_deg", 0.0, 1e-9);
    close(&ev, "workspace.pgc", 1.0, 1e-12);
    // Without the sign alignment the rate error would be 2 |φ̇|, far from 0: check that the
    // unaligned value is indeed large so the test can fail.
    let phi = &truth.joints[truth.parts[model.joints[0].child].joint.unwrap()].angles;
    assert!((phi[1] - phi[0]).abs() > 1e-3);
}

#[test]
fn a_halved_joint_range_loses_workspace_and_adds_none() {
    let (obs, truth) = scene();
    let mut model = oracle_model(&truth).unwrap();
    // Panel joint 0 sweeps only the first half of its frames: the model reaches less.
    let n = model.joints[0].observed.len();
    for f in n / 2..n {
        model.joints[0].observed[f] = false;
    }
    let ev = eval_model(&obs, &truth, &model);
    let pwc = ev.get("workspace.pwc").unwrap();
    assert!(pwc < 0.97 && pwc > 0.5, "pwc {pwc}");
    // The half sweep's hulls are chords of a finer angular step, so they poke out of the full
    // sweep's chords by a sliver only.
    close(&ev, "workspace.pwoc", 0.0, 0.01);
    assert!(ev.get("workspace.pgc").unwrap() < 1.0);
}

/// A labels-only truth of parts `point_part` (part 0 the root, the rest its children).
fn labels_truth(point_part: &[usize]) -> GroundTruth {
    let n = point_part.iter().max().map_or(0, |m| m + 1);
    GroundTruth {
        components: (0..n)
            .map(|i| ComponentTruth {
                name: format!("c{i}"),
                parent: (i > 0).then_some(0),
                joint: None,
                part: i,
            })
            .collect(),
        joints: vec![],
        parts: (0..n)
            .map(|i| PartTruth {
                name: format!("part{i}"),
                components: vec![i],
                parent: (i > 0).then_some(0),
                joint: None,
            })
            .collect(),
        root_part: 0,
        point_component: point_part.to_vec(),
        point_part: point_part.to_vec(),
        point_face: vec![],
        point_normal_in_part: vec![],
        points_in_part: None,
        w_from_part: None,
        outliers: vec![],
        noise_px: None,
        w_from_cam: None,
        slides: vec![],
        drifting: vec![],
        redetected: vec![],
    }
}

#[test]
fn segmentation_scores_on_a_hand_counted_case() {
    // Truth: points 0-2 root, 3-5 part 1. Found: {0, 1} main body, {2, 3, 4, 5}.
    let truth = labels_truth(&[0, 0, 0, 1, 1, 1]);
    let seg = Segmentation {
        labels: vec![Some(0), Some(0), Some(1), Some(1), Some(1), Some(1)],
        segments: 2,
        main_body: Some(0),
        method: "hand".into(),
    };
    let s = asfm_metrics::segmentation::scores(&seg, &truth, &[true; 6]);
    assert_eq!(s.misclassification, 1.0 / 6.0); // point 2
    assert_eq!(s.main_body_precision, Some(1.0));
    assert_eq!(s.main_body_recall, Some(2.0 / 3.0));
    assert_eq!(
        asfm_metrics::segmentation::purity(&seg, &truth),
        Some(5.0 / 6.0)
    );
    // ARI by hand: table {(0,0):2, (1,0):1, (1,1):3}: Σ C(nij,2) = 1 + 0 + 3 = 4;
    // rows (2, 4): 1 + 6 = 7; cols (3, 3): 3 + 3 = 6; C(6,2) = 15; E = 42/15 = 2.8;
    // max = 6.5; ARI = (4 − 2.8) / (6.5 − 2.8) = 1.2 / 3.7.
    assert!((s.ari - 1.2 / 3.7).abs() < 1e-12, "ari {}", s.ari);
    let m = match_parts(&[vec![0, 1], vec![2, 3, 4, 5]], &truth);
    assert_eq!(m.found_to_truth, vec![Some(0), Some(1)]);
    // The comparator names the part that lost a point and where it went.
    let err = compare_segmentation(&seg, &truth, 0.1)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("true part `part0`") && err.contains("1 in segment 1"),
        "{err}"
    );
    assert!(compare_segmentation(&seg, &truth, 0.2).is_ok());
}

#[test]
fn over_segmentation_leaves_a_segment_unmatched_and_the_tree_wrong() {
    let (obs, truth) = scene();
    // Split the root part's points into two segments.
    let mut seg = oracle_segmentation(&truth);
    let extra = truth.parts.len();
    let mut flip = false;
    for (p, l) in seg.labels.iter_mut().enumerate() {
        if truth.point_part[p] == truth.root_part {
            if flip {
                *l = Some(extra);
            }
            flip = !flip;
        }
    }
    seg.segments += 1;
    let mut chain = oracle_chain(&truth);
    chain.components += 1;
    chain.parent.push(Some(truth.root_part));
    let t = BTreeMap::new();
    let input = Input {
        truth: Some(&truth),
        segmentation: Some(&seg),
        chain: Some(&chain),
        ..Input::new(&obs, &t)
    };
    let r = run_detailed(&input, &small(), &NoProgress).unwrap();
    let ev = &r.evaluation;
    close(ev, "segmentation.purity", 1.0, 0.0);
    close(ev, "chain.tree_correct", 0.0, 0.0);
    close(
        ev,
        "segmentation.parts_found",
        truth.parts.len() as f64 + 1.0,
        0.0,
    );
    let root_pts = truth
        .point_part
        .iter()
        .filter(|&&p| p == truth.root_part)
        .count();
    let lost = root_pts / 2; // every second root point moved
    close(
        ev,
        "segmentation.misclassification",
        lost as f64 / truth.points() as f64,
        1e-12,
    );
    assert!(
        ev.notes
            .iter()
            .any(|n| n.contains("unmatched found segments"))
    );
}

/// A rayspace artifact from the truth: every point seen twice is `Ok`, root points are
/// stationary at their true position, moving points' estimates are offset by `offset`.
fn truth_rayspace(obs: &Observations, truth: &GroundTruth, offset: V3) -> asfm_types::RaySpace {
    use asfm_types::{PointRays, RayStatus, Sighting3};
    let points = (0..obs.points())
        .map(|p| {
            let track = obs.tracks.track(p);
            let root = truth.point_part[p] == truth.root_part;
            let ok = track.len() >= 2;
            let estimates: Vec<Sighting3> = track
                .iter()
                .map(|&(f, _)| Sighting3 {
                    frame: f,
                    p_in_w: truth.point_in_w(f, p).unwrap()
                        + if root { V3::zeros() } else { offset },
                })
                .collect();
            PointRays {
                status: if ok {
                    RayStatus::Ok
                } else {
                    RayStatus::TooFewSightings
                },
                epipolar_score_px: None,
                stationary: ok && root,
                static_position: (ok && root).then(|| estimates[0].p_in_w),
                estimates,
                behind_camera: false,
            }
        })
        .collect();
    asfm_types::RaySpace {
        points,
        gamma_s_px: 1.0,
        noise_px: 0.5,
        refinement: None,
    }
}

#[test]
fn rayspace_scores_on_a_truth_built_artifact_with_one_wrong_flag() {
    let (obs, truth) = scene();
    let mut rs = truth_rayspace(&obs, &truth, V3::new(0.0, 0.3, 0.4)); // |offset| = 0.5
    let t = BTreeMap::new();
    let input = Input {
        truth: Some(&truth),
        rayspace: Some(&rs),
        ..Input::new(&obs, &t)
    };
    let ev = run(&input, &small(), &NoProgress).unwrap();
    close(&ev, "rayspace.stationary_precision", 1.0, 0.0);
    close(&ev, "rayspace.stationary_recall", 1.0, 0.0);
    close(&ev, "rayspace.static_point_error_median", 0.0, 1e-12);
    close(&ev, "rayspace.moving_point_error_median", 0.5, 1e-12);
    // Flag one moving point as stationary: precision = R / (R + 1).
    let r = rs.points.iter().filter(|p| p.stationary).count() as f64;
    let wrong = (0..obs.points())
        .find(|&p| {
            truth.point_part[p] != truth.root_part
                && rs.points[p].status == asfm_types::RayStatus::Ok
        })
        .unwrap();
    rs.points[wrong].stationary = true;
    rs.points[wrong].static_position = Some(rs.points[wrong].estimates[0].p_in_w);
    let input = Input {
        truth: Some(&truth),
        rayspace: Some(&rs),
        ..Input::new(&obs, &t)
    };
    let ev = run(&input, &small(), &NoProgress).unwrap();
    close(&ev, "rayspace.stationary_precision", r / (r + 1.0), 1e-12);
    close(&ev, "rayspace.stationary_recall", 1.0, 0.0);
    assert!(asfm_metrics::compare::compare_rayspace(&rs, &truth, 0.999, 0.1).is_err());
    assert!(asfm_metrics::compare::compare_rayspace(&rs, &truth, 0.9, 0.1).is_ok());
}

#[test]
fn the_swept_mechanism_reproduces_the_true_poses_at_the_true_angles() {
    // The workspace sweeps a mechanism rebuilt from per-frame poses; at the truth's own joint
    // angles of a frame it must give that frame's true pose of every part, or the swept
    // volume would be the wrong one.
    let (_, truth) = scene();
    let mech = asfm_metrics::workspace::Mechanism::from_truth(&truth).unwrap();
    let poses = truth.w_from_part.as_ref().unwrap();
    for f in [5, 13, 19] {
        for part in 0..truth.parts.len() {
            // The sim turns a child by +φ about its axis, so δ = φ_f − φ_0 with no sign flip.
            let delta = |q: usize| {
                let a = &truth.joints[truth.parts[q].joint.unwrap()].angles;
                a[f] - a[0]
            };
            let got = mech.pose_with(part, &delta).unwrap();
            let want = poses[f][part];
            let dr = got.rotation.angle_to(&want.rotation);
            let dt = (got.translation.vector - want.translation.vector).norm();
            assert!(
                dr < 1e-9 && dt < 1e-9,
                "frame {f} part {part}: off by {dr} rad, {dt} units"
            );
        }
    }
}

#[test]
fn a_left_handed_angle_convention_is_read_from_the_model_poses() {
    // A model whose angles are the negated truth's, with the truth's poses and axes: its
    // convention turns the child by −φ about the axis. Evaluate must read that from the poses:
    // rates and workspace as ideal.
    let (obs, truth) = scene();
    let mut model = oracle_model(&truth).unwrap();
    for j in &mut model.joints {
        j.angles = j.angles.iter().map(|x| -x + 0.5).collect();
    }
    let ev = eval_model(&obs, &truth, &model);
    close(&ev, "joints.angle_rate_error_deg", 0.0, 1e-9);
    close(&ev, "joints.angle_range_error_deg", 0.0, 1e-9);
    close(&ev, "workspace.pgc", 1.0, 1e-12);
}
