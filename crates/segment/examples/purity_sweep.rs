//! Segmentation purity over simulation and segment seeds, as the pipeline evaluates it
//! (share of labelled points whose segment's majority part is their own):
//! `cargo run --release -p asfm-segment --example purity_sweep -- ROUTE K SIM_SEEDS SEG_SEEDS`
//! e.g. `nmc 22 1,2,3 1,2,3,4` or `flyby 10 1 1,2`. The environment variables `NB`, `CAND`,
//! `SCALE`, `MINC` override `neighbours`, `rigidity_candidates`, `scale_neighbour`,
//! `min_common_frames` (for parameter studies); `TRUTH_NOISE=σ` replaces the rayspace stage by
//! the truth's 3D points plus Gaussian noise of σ units per coordinate (moving points). Per run it prints the purity, the points off
//! their segment's majority part (those in the main-body segment apart) and the part counts of
//! every mixed segment.
#[path = "../tests/common/mod.rs"]
mod common;
use asfm_segment::{Input, Params, SegmentCount, run};

fn seeds(arg: Option<String>) -> Vec<u64> {
    arg.unwrap_or_else(|| "1".into())
        .split(',')
        .filter_map(|s| s.parse().ok())
        .collect()
}

fn main() {
    let mut args = std::env::args().skip(1);
    let route = match args.next().as_deref() {
        Some("flyby") => asfm_sim::Route::Flyby,
        _ => asfm_sim::Route::Nmc,
    };
    let k: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(22);
    let sim_seeds = seeds(args.next());
    let seg_seeds = seeds(args.next());
    let mut all = Vec::new();
    for &sim_seed in &sim_seeds {
        let sim = asfm_sim::Params {
            route,
            seed: sim_seed,
            ..asfm_sim::Params::default()
        };
        let scene =
            asfm_sim::run(&asfm_sim::Input::default(), &sim, &asfm_types::NoProgress).unwrap();
        let truth_noise = std::env::var("TRUTH_NOISE")
            .ok()
            .and_then(|v| v.parse::<f64>().ok());
        let rs = if let Some(sigma) = truth_noise {
            common::truth_rayspace(&scene.observations, &scene.truth, sigma, 7)
        } else {
            asfm_rayspace::run(
                &asfm_rayspace::Input {
                    observations: &scene.observations,
                },
                &asfm_rayspace::Params::default(),
                &asfm_types::NoProgress,
            )
            .unwrap()
        };
        let truth = &scene.truth.point_part;
        let parts = truth.iter().max().map_or(0, |m| m + 1);
        for &seg_seed in &seg_seeds {
            let params = Params {
                k: SegmentCount::Fixed(k),
                seed: seg_seed,
                ..Params::default()
            };
            let mut params = params;
            let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<usize>().ok());
            if let Some(v) = env("NB") {
                params.neighbours = v;
            }
            if let Some(v) = env("CAND") {
                params.rigidity_candidates = v;
            }
            if let Some(v) = env("SCALE") {
                params.scale_neighbour = v;
            }
            if let Some(v) = env("MINC") {
                params.min_common_frames = v;
            }
            let input = Input {
                observations: &scene.observations,
                rayspace: Some(&rs),
            };
            let seg = run(&input, &params, &asfm_types::NoProgress).unwrap();
            let mut table = vec![vec![0usize; parts]; seg.segments];
            for (p, l) in seg.labels.iter().enumerate() {
                if let Some(s) = l {
                    table[*s][truth[p]] += 1;
                }
            }
            let labelled: usize = table.iter().flatten().sum();
            let pure: usize = table
                .iter()
                .map(|r| r.iter().max().copied().unwrap_or(0))
                .sum();
            let main_impure = seg.main_body.map_or(0, |m| {
                table[m].iter().sum::<usize>() - table[m].iter().max().copied().unwrap_or(0)
            });
            let purity = pure as f64 / labelled as f64;
            let mixed: Vec<String> = table
                .iter()
                .enumerate()
                .filter(|(s, r)| {
                    Some(*s) != seg.main_body
                        && r.iter().sum::<usize>() - r.iter().max().copied().unwrap_or(0) > 0
                })
                .map(|(_, r)| format!("{r:?}"))
                .collect();
            println!(
                "sim {sim_seed} seg {seg_seed}: purity {purity:.4} ({} of {labelled} off; main body {main_impure}); mixed {}",
                labelled - pure,
                mixed.join(" ")
            );
            all.push(purity);
        }
    }
    let mean = all.iter().sum::<f64>() / all.len() as f64;
    let min = all.iter().copied().fold(f64::INFINITY, f64::min);
    println!("mean {mean:.4} min {min:.4} over {}", all.len());
}
