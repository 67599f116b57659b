//! Prints the index-finger rows of seed 000's Table 2 for the simulated hand over the metric
//! upgrades and refinement modes:
//! `cargo run --release -p asfm-factor --example hand_table -- [noise_px] [seed] [occlusion 0/1]
//! [points_per_part]`.
use asfm_factor::hand::hand_experiment_params;
use asfm_factor::{HierarchyParams, MetricFrom, Refine, RefineParams};
use asfm_sim::hand::HandParams;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |i: usize, d: f64| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let params = HandParams {
        noise_px: arg(1, 0.5),
        seed: arg(2, 0.0) as u64,
        self_occlusion: arg(3, 0.0) > 0.0,
        points_per_part: arg(4, 12.0) as usize,
        ..HandParams::default()
    };
    println!(
        "σ = {} px, seed {}, self-occlusion {}, {} points/part",
        params.noise_px, params.seed, params.self_occlusion, params.points_per_part
    );
    println!(
        "{:15} {:12} {:7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>9}",
        "metric",
        "refine",
        "project",
        "MCPA",
        "MCPF",
        "PIPF",
        "DIPF",
        "all21",
        "rms",
        "fact",
        "expected"
    );
    for metric in [MetricFrom::Orthonormality, MetricFrom::Model] {
        for mode in [Refine::Off, Refine::Rotations, Refine::JointAngles] {
            let hp = HierarchyParams {
                metric,
                refine: RefineParams {
                    mode,
                    ..RefineParams::default()
                },
                missing: asfm_factor::LowRankParams {
                    restarts: 5,
                    seed: params.seed,
                    ..Default::default()
                },
                ..HierarchyParams::default()
            };
            for project in [false, true] {
                match hand_experiment_params(&params, &hp, project) {
                    Ok(rep) => {
                        let get = |a: &str| rep.get("index", a).map_or(f64::NAN, |x| x.rmse_deg);
                        let all = rep.angles.iter().map(|a| a.rmse_deg).fold(0.0, f64::max);
                        println!(
                            "{:15} {:12} {:7} {:7.3} {:7.3} {:7.3} {:7.3} {:7.3} {:7.3} {:7.3} {:>9}",
                            format!("{metric:?}"),
                            format!("{mode:?}"),
                            project,
                            get("mcp_abduction"),
                            get("mcp_flexion"),
                            get("pip_flexion"),
                            get("dip_flexion"),
                            all,
                            rep.reprojection_rms_px,
                            rep.factorization_rms_px,
                            rep.expected_rms_px
                                .map_or("-".into(), |e| format!("{e:.3}"))
                        );
                    }
                    Err(e) => println!("{metric:?} {mode:?} {project}: error: {e}"),
                }
            }
        }
    }
}
