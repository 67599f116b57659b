//! Every figure from a simulated run (truth and a perturbed oracle model), written to
//! `/tmp/asfm-figures/` for a person to look at, and checked for what a reader needs: a PNG of
//! the right size, and the title, axis labels and legend in the SVG text.

use asfm_metrics::{Input, Params, oracle_model, run_detailed};
use asfm_plot::artifacts::*;
use asfm_plot::{Figure, Series, contour, line_plot};
use asfm_types::NoProgress;
use asfm_types::geom::{Rot3, V3};
use nalgebra::Unit;
use std::collections::BTreeMap;

fn save(name: &str, fig: &Figure) {
    let dir = std::env::temp_dir().join("asfm-figures");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join(format!("{name}.png")), &fig.png).unwrap();
    std::fs::write(dir.join(format!("{name}.svg")), &fig.svg).unwrap();
}

fn check(name: &str, fig: &Figure, words: &[&str]) {
    assert!(
        fig.png.starts_with(b"\x89PNG\r\n\x1a\n"),
        "{name}: not a PNG"
    );
    assert!(
        fig.png.len() > 10_000,
        "{name}: PNG suspiciously small ({} B)",
        fig.png.len()
    );
    for w in words {
        assert!(fig.svg.contains(w), "{name}: the SVG lacks the text {w:?}");
    }
    save(name, fig);
}

#[test]
fn every_figure_of_a_run_renders_with_titles_labels_and_legends() {
    let p = asfm_sim::Params {
        frames: 40,
        points: 1200,
        ..Default::default()
    };
    let out = asfm_sim::run(&asfm_sim::Input::default(), &p, &NoProgress).unwrap();
    let (obs, truth) = (&out.observations, &out.truth);
    // A model that is the truth with one joint's axis tilted by 8° and its angles scaled, so the
    // figures show differences.
    let mut model = oracle_model(truth).unwrap();
    let a = model.joints[3].axis_in_parent;
    let perp = a.cross(&V3::x()).try_normalize(1e-9).unwrap_or(V3::y());
    model.joints[3].axis_in_parent =
        Rot3::from_axis_angle(&Unit::new_normalize(perp), 8f64.to_radians()) * a;
    model.joints[3].angles = model.joints[3]
        .angles
        .iter()
        .map(|x| 0.8 * x - 0.2)
        .collect();
    let n = model.joints[0].observed.len();
    for f in 0..n / 3 {
        model.joints[0].observed[f] = false;
    }
    let timings = BTreeMap::new();
    let input = Input {
        truth: Some(truth),
        model: Some(&model),
        ..Input::new(obs, &timings)
    };
    let report = run_detailed(&input, &Params::default(), &NoProgress).unwrap();

    check(
        "mask",
        &mask_figure(obs, Some(truth)).unwrap(),
        &["Trajectory matrix", "frame", "main_body"],
    );
    check(
        "route",
        &route_figure(obs).unwrap(),
        &["in-track", "radial", "Sun"],
    );
    check(
        "cloud",
        &truth_cloud_figure(truth, 10).unwrap(),
        &["panel_1", "cross-track"],
    );
    check(
        "fig5a_truth_vs_recovered",
        &truth_vs_recovered_figure(obs, truth, &model, 20).unwrap(),
        &["true position", "recovered position", "frame 20"],
    );
    check(
        "fig5b_parts",
        &parts_figure(&model, Some(truth), 20).unwrap(),
        &["joint axis", "kinematic chain", "J1"],
    );
    let ws = report.workspace.as_ref().expect("workspace");
    check(
        "fig5c_workspace",
        &workspace_figure(ws).unwrap(),
        &["only in the true workspace", "Pgc"],
    );
    check(
        "joint_angles",
        &joint_angles_figure(&model, truth).unwrap(),
        &["joint angle (deg)", "recovered", "joint_1"],
    );
    let s = vec![
        Series {
            name: "E3D".into(),
            points: (0..7)
                .map(|i| (i as f64 * 15.0, 0.02 + 0.001 * (i * i) as f64))
                .collect(),
        },
        Series {
            name: "axis error / 100 (deg)".into(),
            points: (0..7).map(|i| (i as f64 * 15.0, 0.01 * i as f64)).collect(),
        },
    ];
    check(
        "line",
        &line_plot(
            "Metrics against θ",
            "illumination offset θ (deg)",
            "metric",
            &s,
        )
        .unwrap(),
        &["θ", "E3D"],
    );
    let xs: Vec<f64> = (0..13).map(|i| -90.0 + 15.0 * i as f64).collect();
    let ys: Vec<f64> = (0..9).map(|i| 0.2 + 0.1 * i as f64).collect();
    let z: Vec<Vec<f64>> = ys
        .iter()
        .map(|y| {
            xs.iter()
                .map(|x| (x / 90.0f64).powi(2) + (y - 0.5f64).powi(2))
                .collect()
        })
        .collect();
    let samples = vec![(-60.0, 0.3, 0.5), (0.0, 0.5, 0.0), (45.0, 0.9, 0.4)];
    check(
        "contour",
        &contour(
            "Combined metric",
            "illumination offset θ (deg)",
            "NMC completion (fraction)",
            "combined metric",
            &xs,
            &ys,
            &z,
            &samples,
            6,
        )
        .unwrap(),
        &["NMC completion", "combined metric"],
    );
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let t = asfm_types::TrajectoryMatrix::new(0, 0);
    assert!(asfm_plot::trajectory_mask(&t, None, &[], "x").is_err());
    assert!(asfm_plot::workspace_grid(&[[0.0; 3]], &[true], &[], "x").is_err());
    assert!(asfm_plot::point_cloud(&[[0.0; 3]], &[], &[], "x").is_err());
    assert!(
        contour(
            "c",
            "x",
            "y",
            "z",
            &[0.0, 1.0],
            &[0.0],
            &[vec![1.0]],
            &[],
            3
        )
        .is_err()
    );
    assert!(line_plot("l", "x", "y", &[]).is_err());
}

#[test]
fn the_run_figure_sets_have_their_names() {
    let p = asfm_sim::Params {
        frames: 12,
        points: 400,
        ..Default::default()
    };
    let out = asfm_sim::run(&asfm_sim::Input::default(), &p, &NoProgress).unwrap();
    let model = oracle_model(&out.truth).unwrap();
    let names = |v: Vec<asfm_plot::NamedFigure>| {
        v.into_iter()
            .map(|(n, f)| {
                f.unwrap_or_else(|e| panic!("{n}: {e}"));
                n
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(
        names(asfm_plot::sim_figures(&out.observations, &out.truth)),
        ["trajectory_mask", "route", "truth_cloud"]
    );
    assert_eq!(
        names(asfm_plot::model_figures(
            &out.observations,
            &out.truth,
            &model
        )),
        [
            "fig5a_truth_vs_recovered",
            "fig5b_parts",
            "fig5c_workspace",
            "joint_angles"
        ]
    );
}

#[test]
fn a_model_without_joints_or_points_gives_per_figure_errors_not_one() {
    let p = asfm_sim::Params {
        frames: 12,
        points: 400,
        ..Default::default()
    };
    let out = asfm_sim::run(&asfm_sim::Input::default(), &p, &NoProgress).unwrap();
    let mut model = oracle_model(&out.truth).unwrap();
    model.joints.clear();
    for part in &mut model.parts {
        part.points.clear();
    }
    let figs = asfm_plot::model_figures(&out.observations, &out.truth, &model);
    let failed: Vec<&str> = figs
        .iter()
        .filter(|(_, f)| f.is_err())
        .map(|(n, _)| n.as_str())
        .collect();
    // No point of the model is seen, no joint is matched: those two cannot be drawn, the
    // parts (their shapes) still can.
    assert!(failed.contains(&"fig5a_truth_vs_recovered"), "{failed:?}");
    assert!(failed.contains(&"joint_angles"), "{failed:?}");
    assert!(
        figs.iter().any(|(n, f)| n == "fig5b_parts" && f.is_ok()),
        "{failed:?}"
    );
}
