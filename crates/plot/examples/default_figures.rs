//! Every figure on the default sim scene (NMC, 100 frames, 2 000 points) with the oracle
//! model, written as PNG and SVG into the folder given as the first argument (default
//! `/tmp/asfm-figures-default`):
//! `cargo run --release -p asfm-plot --example default_figures -- DIR`.

use asfm_metrics::{Input, Params, oracle_model, run_detailed};
use asfm_plot::Figure;
use asfm_plot::artifacts::*;
use asfm_types::NoProgress;
use std::collections::BTreeMap;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "/tmp/asfm-figures-default".into());
    std::fs::create_dir_all(&dir)?;
    let save = |name: &str, fig: Figure| -> std::io::Result<()> {
        std::fs::write(format!("{dir}/{name}.png"), &fig.png)?;
        std::fs::write(format!("{dir}/{name}.svg"), &fig.svg)
    };
    let out = asfm_sim::run(
        &asfm_sim::Input::default(),
        &asfm_sim::Params::default(),
        &NoProgress,
    )?;
    let (obs, truth) = (&out.observations, &out.truth);
    let model = oracle_model(truth)?;
    let timings = BTreeMap::new();
    let input = Input {
        truth: Some(truth),
        model: Some(&model),
        ..Input::new(obs, &timings)
    };
    let report = run_detailed(&input, &Params::default(), &NoProgress)?;
    print!("{}", asfm_metrics::table(&report.evaluation));
    let frame = obs.frames() / 2;
    save("mask", mask_figure(obs, Some(truth))?)?;
    save("route", route_figure(obs)?)?;
    save("cloud", truth_cloud_figure(truth, frame)?)?;
    save(
        "fig5a_truth_vs_recovered",
        truth_vs_recovered_figure(obs, truth, &model, frame)?,
    )?;
    save("fig5b_parts", parts_figure(&model, Some(truth), frame)?)?;
    if let Some(ws) = &report.workspace {
        save("fig5c_workspace", workspace_figure(ws)?)?;
    }
    save("joint_angles", joint_angles_figure(&model, truth)?)?;
    println!("figures in {dir}");
    Ok(())
}
