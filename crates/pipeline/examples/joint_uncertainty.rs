//! Prints, for run folders with a truth, every matched joint's error beside its reported
//! standard deviation (axis, location across the axis, range; the pose spread's share
//! apart), and the coverage over all of them:
//! `cargo run --release -p asfm-pipeline --example joint_uncertainty -- RUN_DIR...`.
//! A diagnostic for articulate's uncertainty (docs/method/articulate.md 4b); evaluate's
//! `joints.*_covered` are the same checks per run.

use asfm_types::{
    ArticulatedModel, GroundTruth, KinematicChain, Merged, Observations, RaySpace, Segmentation,
};
use std::collections::BTreeMap;
use std::path::Path;

fn main() -> anyhow::Result<()> {
    let dirs: Vec<String> = std::env::args().skip(1).collect();
    if dirs.is_empty() {
        anyhow::bail!("usage: joint_uncertainty RUN_DIR...");
    }
    println!(
        "{:<28} {:<14} {:>8} {:>8} {:>8} {:>9} {:>9} {:>9} {:>8} {:>8} {:>8}",
        "run", "joint", "Eâ °", "σâ °", "spread", "EJ", "σJ", "spread", "Eφr °", "σφr °", "LM σâ"
    );
    let (mut n, mut axis, mut loc, mut range) = (0usize, 0usize, 0usize, 0usize);
    for dir in &dirs {
        let d = Path::new(dir);
        let read = |name: &str| d.join(format!("{name}.asfm"));
        let (_, obs) = asfm_io::read_artifact::<Observations>(&read("observations"))?;
        let (_, truth) = asfm_io::read_artifact::<GroundTruth>(&read("truth"))?;
        let (_, model) = asfm_io::read_artifact::<ArticulatedModel>(&read("model"))?;
        let rayspace = asfm_io::read_artifact::<RaySpace>(&read("rayspace"))
            .ok()
            .map(|x| x.1);
        let seg = asfm_io::read_artifact::<Segmentation>(&read("segmentation"))
            .ok()
            .map(|x| x.1);
        let merged = asfm_io::read_artifact::<Merged>(&read("merged"))
            .ok()
            .map(|x| x.1);
        let chain = asfm_io::read_artifact::<KinematicChain>(&read("chain"))
            .ok()
            .map(|x| x.1);
        let timings = BTreeMap::new();
        let mut input = asfm_metrics::Input::new(&obs, &timings);
        input.truth = Some(&truth);
        input.rayspace = rayspace.as_ref();
        input.segmentation = seg.as_ref();
        input.merged = merged.as_ref();
        input.chain = chain.as_ref();
        input.model = Some(&model);
        let params = asfm_metrics::Params {
            workspace: false,
            ..asfm_metrics::Params::default()
        };
        let report = asfm_metrics::run_detailed(&input, &params, &asfm_types::NoProgress)?;
        let Some(je) = report.joints else { continue };
        let name = d
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        for e in &je.matched {
            let j = &model.joints[e.found];
            let deg = |x: Option<f64>| x.map_or(f64::NAN, f64::to_degrees);
            let spread = j.pose_spread;
            let sa = j.axis_std_rad;
            // The LM's own σ: the reported one without the spread (added in quadrature).
            let lm = sa.map(|s| {
                let p = spread.map_or(0.0, |p| p.axis_rad);
                (s * s - p * p).max(0.0).sqrt()
            });
            println!(
                "{:<28} {:<14} {:>8.4} {:>8.4} {:>8.4} {:>9.5} {:>9.5} {:>9.5} {:>8.4} {:>8.4} {:>8.4}",
                name,
                e.name,
                e.axis_error_deg,
                deg(sa),
                deg(spread.map(|p| p.axis_rad)),
                e.location_error,
                j.location_std.unwrap_or(f64::NAN),
                spread.map_or(f64::NAN, |p| p.location),
                e.angle_range_error_deg,
                deg(j.range_std),
                deg(lm),
            );
            n += 1;
            axis += usize::from(sa.is_some_and(|s| e.axis_error_deg <= s.to_degrees()));
            loc += usize::from(j.location_std.is_some_and(|s| e.location_error <= s));
            range += usize::from(
                j.range_std
                    .is_some_and(|s| e.angle_range_error_deg <= s.to_degrees()),
            );
        }
    }
    let share = |k: usize| 100.0 * k as f64 / n.max(1) as f64;
    println!(
        "covered over {n} joints: axis {axis} ({:.0} %), location {loc} ({:.0} %), range {range} ({:.0} %)",
        share(axis),
        share(loc),
        share(range)
    );
    Ok(())
}
