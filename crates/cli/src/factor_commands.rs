//! `asfm factor` and `asfm hand` (seed 000).

use anyhow::{Result, bail};
use std::path::PathBuf;

/// Row order of the measurement matrix.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum RowLayout {
    /// Row 2f is u of frame f, row 2f+1 its v.
    Interleaved,
    /// All u rows, then all v rows (seed 000 eq. 1).
    Stacked,
}

/// `asfm factor`.
#[derive(Debug, clap::Args)]
pub struct FactorArgs {
    /// The matrix: CSV (one row per line, empty or NaN = missing) or .npy (NaN = missing).
    #[arg(long)]
    pub matrix: PathBuf,
    /// The rank r of the factorization.
    #[arg(long)]
    pub rank: usize,
    /// Random restarts.
    #[arg(long, default_value_t = 20)]
    pub restarts: usize,
    /// Seed of the restarts.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Row layout (the rank-r fit does not depend on it; it is checked and recorded).
    #[arg(long, value_enum, default_value = "interleaved")]
    pub layout: RowLayout,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `asfm factor`: rank-r factorization with missing data.
pub fn factor(args: FactorArgs) -> Result<()> {
    let m = asfm_io::read_matrix(&args.matrix)?;
    if m.rows == 0 || m.cols == 0 {
        bail!("{}: the matrix is empty", args.matrix.display());
    }
    let dense = nalgebra::DMatrix::from_row_slice(m.rows, m.cols, &m.values);
    let mut matrix = asfm_factor::MatrixWithMask::from_nan(&dense)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.matrix.display()))?;
    if let RowLayout::Stacked = args.layout {
        matrix = matrix
            .to_interleaved(asfm_factor::Layout::Stacked)
            .map_err(|e| anyhow::anyhow!("--layout stacked: {e}"))?;
    }
    let params = asfm_factor::LowRankParams {
        restarts: args.restarts,
        seed: args.seed,
        ..Default::default()
    };
    let start = std::time::Instant::now();
    let report = asfm_factor::low_rank_missing(&matrix, args.rank, &params)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.matrix.display()))?;
    let time_s = start.elapsed().as_secs_f64();
    if args.json {
        let v = serde_json::json!({
            "best_rms": report.best_rms,
            "share_at_best": report.share_at_best,
            "restarts": report.restarts,
            "time_s": time_s,
        });
        println!("{v}");
    } else {
        println!(
            "matrix {} × {}, {} observed ({:.1} % missing), rank {}",
            m.rows,
            m.cols,
            report.observed,
            100.0 * (1.0 - report.observed as f64 / (m.rows * m.cols) as f64),
            args.rank
        );
        println!("best rms:       {:.6}", report.best_rms);
        println!(
            "share at best:  {:.3} of {} restarts (within 1e-6)",
            report.share_at_best, report.restarts
        );
        println!(
            "time:           {time_s:.3} s ({:.3} s per restart)",
            time_s / report.restarts.max(1) as f64
        );
    }
    Ok(())
}

/// `asfm hand`.
#[derive(Debug, clap::Args)]
pub struct HandArgs {
    /// Pixel noise σ.
    #[arg(long, default_value_t = 0.5)]
    pub noise: f64,
    /// Frames.
    #[arg(long, default_value_t = 38)]
    pub frames: usize,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Read angles without projecting each joint's rotation onto its 1 or 2 axes.
    #[arg(long)]
    pub no_projection: bool,
    /// Metric upgrade of every part: the seed's orthonormality constraints (with the root's
    /// per-frame scale shared by all parts), or an affine alignment to the calibrated model.
    #[arg(long, value_enum, default_value = "orthonormality")]
    pub metric: HandMetric,
    /// Articulated refinement after the hierarchical factorization (ours): off (the seed's
    /// result alone), over every joint's full rotation, or over the joint angles.
    #[arg(long, value_enum, default_value = "rotations")]
    pub refine: HandRefine,
    /// Back-face self-occlusion of the feature points (holes filled by the missing-data solver).
    #[arg(long)]
    pub occlusion: bool,
    /// Feature points per part (≥ 4).
    #[arg(long, default_value_t = 12)]
    pub points_per_part: usize,
    /// Write hand.json and the Fig. 6 plot here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `asfm hand --metric`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum HandMetric {
    /// Seed 000 appendix eqs. 26-36.
    Orthonormality,
    /// Affine alignment of each part's shape to the calibrated model.
    Model,
}

/// `asfm hand --refine`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum HandRefine {
    /// No refinement.
    Off,
    /// Over every joint's full relative rotation.
    Rotations,
    /// Over the joint angles of the kinematic model.
    JointAngles,
}

/// `asfm hand`: the seed 000 experiment and its Table 2.
pub fn hand(args: HandArgs) -> Result<()> {
    let params = asfm_factor::hand::HandParams {
        noise_px: args.noise,
        frames: args.frames,
        seed: args.seed,
        self_occlusion: args.occlusion,
        points_per_part: args.points_per_part,
        ..Default::default()
    };
    let hp = asfm_factor::HierarchyParams {
        metric: match args.metric {
            HandMetric::Orthonormality => asfm_factor::MetricFrom::Orthonormality,
            HandMetric::Model => asfm_factor::MetricFrom::Model,
        },
        refine: asfm_factor::RefineParams {
            mode: match args.refine {
                HandRefine::Off => asfm_factor::Refine::Off,
                HandRefine::Rotations => asfm_factor::Refine::Rotations,
                HandRefine::JointAngles => asfm_factor::Refine::JointAngles,
            },
            ..Default::default()
        },
        missing: asfm_factor::LowRankParams {
            restarts: 5,
            seed: args.seed,
            ..Default::default()
        },
        ..Default::default()
    };
    let report = asfm_factor::hand::hand_experiment_params(&params, &hp, !args.no_projection)?;
    println!(
        "hand: σ = {} px, {} frames, seed {}, {} points/part, self-occlusion {}, metric {:?}, \
         refine {:?}, DOF projection {}",
        args.noise,
        args.frames,
        args.seed,
        args.points_per_part,
        if args.occlusion { "on" } else { "off" },
        report.metric,
        report.refine,
        if args.no_projection { "off" } else { "on" }
    );
    println!(
        "{:<8} {:<16} {:>9} {:>9} {:>9} {:>9}",
        "finger", "angle", "RMSE °", "std °", "ROM °", "RMSE/ROM"
    );
    for a in &report.angles {
        println!(
            "{:<8} {:<16} {:>9.3} {:>9.3} {:>9.1} {:>9.4}",
            a.finger, a.angle, a.rmse_deg, a.std_deg, a.rom_deg, a.rrmse
        );
    }
    println!(
        "reprojection rms: {:.3} px (hierarchical factorization alone: {:.3} px{})",
        report.reprojection_rms_px,
        report.factorization_rms_px,
        report.expected_rms_px.map_or(String::new(), |e| format!(
            "; σ·sqrt((n − d)/n) for the refined model: {e:.3} px"
        ))
    );
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir)?;
        let mut fingers = serde_json::Map::new();
        for a in &report.angles {
            let entry = fingers
                .entry(a.finger.clone())
                .or_insert_with(|| serde_json::json!({}));
            entry[a.angle.as_str()] = serde_json::json!({"rmse_deg": a.rmse_deg, "std_deg": a.std_deg, "rom_deg": a.rom_deg, "rrmse": a.rrmse});
        }
        fingers.insert(
            "run".into(),
            serde_json::json!({
                "noise_px": report.noise_px,
                "frames": report.frames,
                "seed": report.seed,
                "project_dof": report.project_dof,
                "self_occlusion": report.self_occlusion,
                "metric": report.metric,
                "refine": report.refine,
                "reprojection_rms_px": report.reprojection_rms_px,
                "factorization_rms_px": report.factorization_rms_px,
                "expected_rms_px": report.expected_rms_px,
            }),
        );
        asfm_io::atomic_write(
            &dir.join("hand.json"),
            serde_json::to_string_pretty(&fingers)?.as_bytes(),
        )?;
        let series: Vec<asfm_plot::JointSeries> = report
            .angles
            .iter()
            .filter(|a| a.finger == "index")
            .map(|a| asfm_plot::JointSeries {
                name: format!("index {}", a.angle),
                truth: a.truth_deg.iter().map(|d| d.to_radians()).collect(),
                recovered: a
                    .recovered_deg
                    .iter()
                    .map(|d| Some(d.to_radians()))
                    .collect(),
            })
            .collect();
        let fig =
            asfm_plot::joint_angles(&series, "Seed 000 Fig. 6: index finger, true vs recovered")?;
        asfm_io::atomic_write(&dir.join("fig6_index_angles.png"), &fig.png)?;
        asfm_io::atomic_write(&dir.join("fig6_index_angles.svg"), fig.svg.as_bytes())?;
        println!("wrote {}", dir.display());
    }
    Ok(())
}
