//! Prints seed 000's Table 2 for the simulated hand:
//! `cargo run -p asfm-factor --example hand_table -- [noise_px] [points_per_part] [seed]
//! [index angle to list per frame | -] [occlusion 0/1] [orthonormality 0/1]`.
use asfm_factor::hand::hand_experiment_params;
use asfm_factor::{HierarchyParams, MetricFrom};
use asfm_sim::hand::HandParams;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |i: usize, d: f64| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let params = HandParams {
        noise_px: arg(1, 0.5),
        points_per_part: arg(2, 8.0) as usize,
        seed: arg(3, 0.0) as u64,
        self_occlusion: arg(5, 0.0) > 0.0,
        ..HandParams::default()
    };
    let hp = HierarchyParams {
        metric: if arg(6, 0.0) > 0.0 {
            MetricFrom::Orthonormality
        } else {
            MetricFrom::Model
        },
        ..HierarchyParams::default()
    };
    println!(
        "metric upgrade: {:?}, self-occlusion: {}",
        hp.metric, params.self_occlusion
    );
    for project in [false, true] {
        match hand_experiment_params(&params, &hp, project) {
            Ok(rep) => {
                println!(
                    "σ = {} px, {} points/part, seed {}, project_dof = {project}: reprojection {:.3} px",
                    params.noise_px, params.points_per_part, params.seed, rep.reprojection_rms_px
                );
                println!(
                    "{:8} {:14} {:>8} {:>8} {:>8} {:>8}",
                    "finger", "angle", "RMSE", "std", "ROM", "rrmse"
                );
                for a in &rep.angles {
                    println!(
                        "{:8} {:14} {:8.3} {:8.3} {:8.2} {:7.2}%",
                        a.finger,
                        a.angle,
                        a.rmse_deg,
                        a.std_deg,
                        a.rom_deg,
                        100.0 * a.rrmse
                    );
                }
            }
            Err(e) => println!("error: {e}"),
        }
        if let (Ok(rep), Some(name)) = (hand_experiment_params(&params, &hp, project), args.get(4))
            && let Some(a) = rep.get("index", name)
        {
            for (t, r) in a.truth_deg.iter().zip(&a.recovered_deg) {
                println!("  {t:8.3} {r:8.3}");
            }
        }
    }
}
